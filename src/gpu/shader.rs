//! WGSL to SPIR-V through naga, one entry point at a time, with what naga
//! knows of it: the storage buffers it uses (name and binding), the size of
//! its immediate (push-constant) block and its workgroup size. The GPU layer
//! builds a kernel's layout from that, and binds buffers by name.

use anyhow::{anyhow, bail, Result};

/// One storage buffer an entry point uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Binding {
    pub name: String,
    pub binding: u32,
}

/// A compiled entry point.
#[derive(Clone, Debug)]
pub struct Spirv {
    /// `file::entry`, for messages.
    pub name: String,
    pub entry: String,
    pub words: Vec<u32>,
    /// The storage buffers the entry point uses, by binding number.
    pub bindings: Vec<Binding>,
    /// Bytes of its immediate block (0 without one).
    pub immediate_size: u32,
    pub workgroup_size: [u32; 3],
}

/// Parses and validates `source` (named `file` in messages).
pub fn parse(file: &str, source: &str) -> Result<(naga::Module, naga::valid::ModuleInfo)> {
    let module = naga::front::wgsl::parse_str(source)
        .map_err(|e| anyhow!("WGSL error in {file}:\n{}", e.emit_to_string(source)))?;
    let info = validator()
        .validate(&module)
        .map_err(|e| anyhow!("WGSL validation error in {file}:\n{}", e.emit_to_string(source)))?;
    Ok((module, info))
}

fn validator() -> naga::valid::Validator {
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::IMMEDIATES)
}

/// The module's compute entry points, in declaration order.
pub fn entry_points(module: &naga::Module) -> Vec<String> {
    module.entry_points.iter().filter(|e| e.stage == naga::ShaderStage::Compute).map(|e| e.name.clone()).collect()
}

/// Compiles the compute entry point `entry` of a parsed module with
/// `overrides` (name, value) to validated SPIR-V, and reflects it.
pub fn compile(
    file: &str,
    parsed: &(naga::Module, naga::valid::ModuleInfo),
    entry: &str,
    overrides: &[(&str, f64)],
) -> Result<Spirv> {
    let name = format!("{}::{entry}", file.trim_end_matches(".wgsl"));
    let (module, info) = parsed;
    if !module.entry_points.iter().any(|e| e.name == entry && e.stage == naga::ShaderStage::Compute) {
        bail!("{file} has no compute entry point `{entry}`");
    }
    let mut constants = naga::back::PipelineConstants::default();
    for (k, v) in overrides {
        constants.insert((*k).to_string(), *v);
    }
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        module,
        info,
        Some((naga::ShaderStage::Compute, entry)),
        &constants,
    )
    .map_err(|e| anyhow!("cannot specialise {name}: {e}"))?;
    let index = module.entry_points.iter().position(|e| e.name == entry).expect("checked above");
    let uses = info.get_entry_point(index);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).map_err(|e| anyhow!("cannot lay out {name}: {e}"))?;
    let mut bindings = Vec::new();
    let mut immediate_size = 0;
    for (handle, var) in module.global_variables.iter() {
        if uses[handle].is_empty() {
            continue;
        }
        let var_name = var.name.clone().unwrap_or_default();
        match (var.space, &var.binding) {
            (naga::AddressSpace::Storage { .. }, Some(rb)) => {
                if rb.group != 0 {
                    bail!("{name}: `{var_name}` is in group {}; pipecast kernels use group 0 only", rb.group);
                }
                bindings.push(Binding { name: var_name, binding: rb.binding });
            }
            (naga::AddressSpace::Immediate, _) => immediate_size = layouter[var.ty].size,
            (naga::AddressSpace::Private | naga::AddressSpace::WorkGroup, _) => {}
            (space, _) => bail!("{name}: `{var_name}` is in the {space:?} address space, which pipecast does not bind"),
        }
    }
    bindings.sort_by_key(|b| b.binding);
    let options = naga::back::spv::Options {
        lang_version: (1, 3),
        force_loop_bounding: false,
        emit_int_div_checks: false,
        flags: naga::back::spv::WriterFlags::empty(),
        ..Default::default()
    };
    let pipeline =
        naga::back::spv::PipelineOptions { shader_stage: naga::ShaderStage::Compute, entry_point: entry.into() };
    let words = naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline))
        .map_err(|e| anyhow!("SPIR-V generation failed for {name}: {e}"))?;
    Ok(Spirv {
        name,
        entry: entry.to_string(),
        words,
        bindings,
        immediate_size,
        workgroup_size: module.entry_points[index].workgroup_size,
    })
}
