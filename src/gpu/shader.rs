//! WGSL to SPIR-V through naga. A kernel's source is the shared library
//! pieces it names followed by its own file; pipeline-overridable constants
//! specialise it to what a scene contains.

use anyhow::{anyhow, Result};

/// Shared WGSL pieces.
const SCENE: (&str, &str) = ("lib/scene.wgsl", include_str!("../../shaders/lib/scene.wgsl"));
const RNG: (&str, &str) = ("lib/rng.wgsl", include_str!("../../shaders/lib/rng.wgsl"));
const SAMPLING: (&str, &str) = ("lib/sampling.wgsl", include_str!("../../shaders/lib/sampling.wgsl"));
const BVH: (&str, &str) = ("lib/bvh.wgsl", include_str!("../../shaders/lib/bvh.wgsl"));
const SHADING: (&str, &str) = ("lib/shading.wgsl", include_str!("../../shaders/lib/shading.wgsl"));
const HASH: (&str, &str) = ("lib/hash.wgsl", include_str!("../../shaders/lib/hash.wgsl"));
const FILM: (&str, &str) = ("lib/film.wgsl", include_str!("../../shaders/lib/film.wgsl"));
const GRAPH: (&str, &str) = ("lib/graph.wgsl", include_str!("../../shaders/lib/graph.wgsl"));

/// Every compute kernel pipecast ships.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelSource {
    PathTrace,
    BvhProbe,
    PipeTrace,
    RadixSort,
    PipeSweep,
    PipeHash,
}

impl KernelSource {
    pub const ALL: [KernelSource; 6] = [
        KernelSource::PathTrace,
        KernelSource::BvhProbe,
        KernelSource::PipeTrace,
        KernelSource::RadixSort,
        KernelSource::PipeSweep,
        KernelSource::PipeHash,
    ];

    pub fn file(self) -> &'static str {
        match self {
            KernelSource::PathTrace => "path_trace.wgsl",
            KernelSource::BvhProbe => "bvh_probe.wgsl",
            KernelSource::PipeTrace => "pipe_trace.wgsl",
            KernelSource::RadixSort => "radix_sort.wgsl",
            KernelSource::PipeSweep => "pipe_sweep.wgsl",
            KernelSource::PipeHash => "pipe_hash.wgsl",
        }
    }

    fn text(self) -> &'static str {
        match self {
            KernelSource::PathTrace => include_str!("../../shaders/path_trace.wgsl"),
            KernelSource::BvhProbe => include_str!("../../shaders/bvh_probe.wgsl"),
            KernelSource::PipeTrace => include_str!("../../shaders/pipe_trace.wgsl"),
            KernelSource::RadixSort => include_str!("../../shaders/radix_sort.wgsl"),
            KernelSource::PipeSweep => include_str!("../../shaders/pipe_sweep.wgsl"),
            KernelSource::PipeHash => include_str!("../../shaders/pipe_hash.wgsl"),
        }
    }

    /// How many values the kernel's `STEP` override takes (each one a
    /// kernel of its own); 0 for kernels without one.
    pub fn steps(self) -> u32 {
        match self {
            KernelSource::RadixSort => 6,
            KernelSource::PipeSweep => 3,
            KernelSource::PipeHash => 3,
            _ => 0,
        }
    }

    /// True for kernels that read the scene and take `SceneFeatures` overrides.
    pub fn traces(self) -> bool {
        matches!(self, KernelSource::PathTrace | KernelSource::PipeTrace)
    }

    /// The library pieces the kernel uses, in dependency order.
    fn libraries(self) -> &'static [(&'static str, &'static str)] {
        match self {
            KernelSource::PathTrace => &[SCENE, RNG, SAMPLING, BVH, FILM, SHADING],
            KernelSource::BvhProbe => &[SCENE, SAMPLING, BVH],
            KernelSource::PipeTrace => &[SCENE, RNG, SAMPLING, BVH, FILM, SHADING, GRAPH, HASH],
            KernelSource::RadixSort => &[],
            KernelSource::PipeSweep => &[FILM, GRAPH],
            KernelSource::PipeHash => &[RNG, GRAPH, HASH],
        }
    }

    /// The full WGSL module: library pieces, then the kernel.
    pub fn source(self) -> String {
        let mut s = String::new();
        for (name, text) in self.libraries() {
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
