//! WGSL to SPIR-V through naga. A kernel's source is the shared library
//! pieces it names followed by its own file; pipeline-overridable constants
//! specialise it to what a scene contains.

use anyhow::{anyhow, Result};

/// Shared WGSL pieces, in dependency order.
const LIB: &[(&str, &str)] = &[
    ("lib/scene.wgsl", include_str!("../../shaders/lib/scene.wgsl")),
    ("lib/rng.wgsl", include_str!("../../shaders/lib/rng.wgsl")),
    ("lib/sampling.wgsl", include_str!("../../shaders/lib/sampling.wgsl")),
    ("lib/bvh.wgsl", include_str!("../../shaders/lib/bvh.wgsl")),
];

/// Every compute kernel pipecast ships.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelSource {
    PathTrace,
    BvhProbe,
}

impl KernelSource {
    pub const ALL: [KernelSource; 2] = [KernelSource::PathTrace, KernelSource::BvhProbe];

    pub fn file(self) -> &'static str {
        match self {
            KernelSource::PathTrace => "path_trace.wgsl",
            KernelSource::BvhProbe => "bvh_probe.wgsl",
        }
    }

    fn text(self) -> &'static str {
        match self {
            KernelSource::PathTrace => include_str!("../../shaders/path_trace.wgsl"),
            KernelSource::BvhProbe => include_str!("../../shaders/bvh_probe.wgsl"),
        }
    }

    /// The full WGSL module: library pieces, then the kernel.
    pub fn source(self) -> String {
        let mut s = String::new();
        for (name, text) in LIB {
            s.push_str(&format!("// ---- {name}\n{text}\n"));
        }
        s.push_str(&format!("// ---- {}\n{}", self.file(), self.text()));
        s
    }
}

/// Compiles `kernel` with `overrides` (name, value) to validated SPIR-V.
pub fn compile(kernel: KernelSource, overrides: &[(&str, f64)]) -> Result<Vec<u32>> {
    let source = kernel.source();
    let module = naga::front::wgsl::parse_str(&source)
        .map_err(|e| anyhow!("WGSL error in {}:\n{}", kernel.file(), e.emit_to_string(&source)))?;
    let mut validator =
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::IMMEDIATES);
    let info = validator
        .validate(&module)
        .map_err(|e| anyhow!("WGSL validation error in {}:\n{}", kernel.file(), e.emit_to_string(&source)))?;
    let mut constants = naga::back::PipelineConstants::default();
    for (name, value) in overrides {
        constants.insert((*name).to_string(), *value);
    }
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, "main")),
        &constants,
    )
    .map_err(|e| anyhow!("cannot specialise {}: {e}", kernel.file()))?;
    let options = naga::back::spv::Options {
        lang_version: (1, 3),
        force_loop_bounding: false,
        emit_int_div_checks: false,
        flags: naga::back::spv::WriterFlags::empty(),
        ..Default::default()
    };
    let pipeline =
        naga::back::spv::PipelineOptions { shader_stage: naga::ShaderStage::Compute, entry_point: "main".into() };
    naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline))
        .map_err(|e| anyhow!("SPIR-V generation failed for {}: {e}", kernel.file()))
}
