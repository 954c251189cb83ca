//! Every compute kernel pipecast ships, and how its WGSL module is put
//! together: the prelude generated from the Rust contract (`contract.rs`
//! and `scene::wide_bvh`: structs and constants), the shared library pieces the
//! kernel names, then its own file. Each kernel file holds one or more
//! named entry points, each compiled to a pipeline of its own.

use super::contract;
use crate::gpu::shader::{self, Spirv};
use crate::gpu::{Gpu, Kernel};
use crate::scene::wide_bvh;
use crate::wgsl::StructLayout;
use anyhow::Result;

/// Shared WGSL pieces.
const SCENE: (&str, &str) = ("lib/scene.wgsl", include_str!("../../shaders/lib/scene.wgsl"));
const RNG: (&str, &str) = ("lib/rng.wgsl", include_str!("../../shaders/lib/rng.wgsl"));
const SAMPLING: (&str, &str) = ("lib/sampling.wgsl", include_str!("../../shaders/lib/sampling.wgsl"));
const BVH: (&str, &str) = ("lib/bvh.wgsl", include_str!("../../shaders/lib/bvh.wgsl"));
const TEXTURES: (&str, &str) = ("lib/textures.wgsl", include_str!("../../shaders/lib/textures.wgsl"));
const ENVIRONMENT: (&str, &str) = ("lib/environment.wgsl", include_str!("../../shaders/lib/environment.wgsl"));
const MICROFACET: (&str, &str) = ("lib/microfacet.wgsl", include_str!("../../shaders/lib/microfacet.wgsl"));
const SHADING: (&str, &str) = ("lib/shading.wgsl", include_str!("../../shaders/lib/shading.wgsl"));
const WALK: (&str, &str) = ("lib/walk.wgsl", include_str!("../../shaders/lib/walk.wgsl"));
const HASH: (&str, &str) = ("lib/hash.wgsl", include_str!("../../shaders/lib/hash.wgsl"));
const FILM: (&str, &str) = ("lib/film.wgsl", include_str!("../../shaders/lib/film.wgsl"));
const DISPATCH: (&str, &str) = ("lib/dispatch.wgsl", include_str!("../../shaders/lib/dispatch.wgsl"));
const JOINTS: (&str, &str) = ("lib/joints.wgsl", include_str!("../../shaders/lib/joints.wgsl"));

/// The structs that Rust and WGSL share, as Rust lays them out.
pub fn shared_structs() -> Vec<StructLayout> {
    let mut all = contract::structs();
    all.extend(wide_bvh::structs());
    all
}

/// The WGSL every kernel starts with.
pub fn prelude() -> String {
    let mut s = String::from(
        "// ---- prelude, generated from src/render/contract.rs, src/scene/wide_bvh.rs and src/render/gpu_scene.rs\n",
    );
    s += &contract::constants();
    s += &wide_bvh::constants();
    s += &super::gpu_scene::overrides();
    for layout in shared_structs() {
        s += &layout.declaration;
    }
    s
}

/// A WGSL file of kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelSource {
    PathTrace,
    BvhProbe,
    BsdfProbe,
    PipeTrace,
    RadixSort,
    PipeSweep,
    PipeResolve,
    PipeHash,
    Accumulate,
}

impl KernelSource {
    pub const ALL: [KernelSource; 9] = [
        KernelSource::PathTrace,
        KernelSource::BvhProbe,
        KernelSource::BsdfProbe,
        KernelSource::PipeTrace,
        KernelSource::RadixSort,
        KernelSource::PipeSweep,
        KernelSource::PipeResolve,
        KernelSource::PipeHash,
        KernelSource::Accumulate,
    ];

    pub fn file(self) -> &'static str {
        match self {
            KernelSource::PathTrace => "path_trace.wgsl",
            KernelSource::BvhProbe => "bvh_probe.wgsl",
            KernelSource::BsdfProbe => "bsdf_probe.wgsl",
            KernelSource::PipeTrace => "pipe_trace.wgsl",
            KernelSource::RadixSort => "radix_sort.wgsl",
            KernelSource::PipeSweep => "pipe_sweep.wgsl",
            KernelSource::PipeResolve => "pipe_resolve.wgsl",
            KernelSource::PipeHash => "pipe_hash.wgsl",
            KernelSource::Accumulate => "accumulate.wgsl",
        }
    }

    fn text(self) -> &'static str {
        match self {
            KernelSource::PathTrace => include_str!("../../shaders/path_trace.wgsl"),
            KernelSource::BvhProbe => include_str!("../../shaders/bvh_probe.wgsl"),
            KernelSource::BsdfProbe => include_str!("../../shaders/bsdf_probe.wgsl"),
            KernelSource::PipeTrace => include_str!("../../shaders/pipe_trace.wgsl"),
            KernelSource::RadixSort => include_str!("../../shaders/radix_sort.wgsl"),
            KernelSource::PipeSweep => include_str!("../../shaders/pipe_sweep.wgsl"),
            KernelSource::PipeResolve => include_str!("../../shaders/pipe_resolve.wgsl"),
            KernelSource::PipeHash => include_str!("../../shaders/pipe_hash.wgsl"),
            KernelSource::Accumulate => include_str!("../../shaders/accumulate.wgsl"),
        }
    }

    /// True for kernels that read the scene and take `SceneFeatures` overrides.
    pub fn traces(self) -> bool {
        matches!(self, KernelSource::PathTrace | KernelSource::PipeTrace | KernelSource::PipeResolve)
    }

    /// The library pieces the kernel uses, in dependency order.
    fn libraries(self) -> &'static [(&'static str, &'static str)] {
        match self {
            KernelSource::PathTrace => {
                &[DISPATCH, SCENE, RNG, SAMPLING, BVH, FILM, TEXTURES, ENVIRONMENT, MICROFACET, SHADING, WALK]
            }
            KernelSource::BvhProbe => &[DISPATCH, SCENE, RNG, SAMPLING, TEXTURES, BVH],
            KernelSource::BsdfProbe => {
                &[DISPATCH, SCENE, RNG, SAMPLING, BVH, FILM, TEXTURES, ENVIRONMENT, MICROFACET, SHADING]
            }
            KernelSource::PipeTrace | KernelSource::PipeResolve => &[
                DISPATCH,
                SCENE,
                RNG,
                SAMPLING,
                BVH,
                FILM,
                TEXTURES,
                ENVIRONMENT,
                MICROFACET,
                SHADING,
                WALK,
                HASH,
                JOINTS,
            ],
            KernelSource::RadixSort => &[DISPATCH],
            KernelSource::PipeSweep => &[DISPATCH, FILM],
            KernelSource::PipeHash => &[DISPATCH, RNG, HASH],
            KernelSource::Accumulate => &[DISPATCH],
        }
    }

    /// The full WGSL module: the prelude, library pieces, then the kernel.
    pub fn source(self) -> String {
        let mut s = prelude();
        for (name, text) in self.libraries() {
            s.push_str(&format!("// ---- {name}\n{text}\n"));
        }
        s.push_str(&format!("// ---- {}\n{}", self.file(), self.text()));
        s
    }

    /// Parses and validates the module.
    pub fn parse(self) -> Result<(naga::Module, naga::valid::ModuleInfo)> {
        shader::parse(self.file(), &self.source())
    }

    /// Compiles entry point `entry` with `overrides` (name, value).
    pub fn compile(self, entry: &str, overrides: &[(&str, f64)]) -> Result<Spirv> {
        shader::compile(self.file(), &self.parse()?, entry, overrides)
    }

    /// The file parsed once, for pipelines of its entry points taken by name.
    pub fn kernels<'g>(self, gpu: &'g Gpu, overrides: &[(&str, f64)]) -> Result<KernelSet<'g>> {
        let overrides = overrides.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        Ok(KernelSet { source: self, gpu, parsed: self.parse()?, overrides })
    }
}

/// A kernel file, parsed and validated once, whose entry points are
/// compiled to pipelines as they are asked for by name.
pub struct KernelSet<'g> {
    source: KernelSource,
    gpu: &'g Gpu,
    parsed: (naga::Module, naga::valid::ModuleInfo),
    overrides: Vec<(String, f64)>,
}

impl KernelSet<'_> {
    /// The pipeline of entry point `entry` (an error names the file and
    /// the entry point it lacks).
    pub fn take(&self, entry: &str) -> Result<Kernel> {
        let overrides: Vec<(&str, f64)> = self.overrides.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        self.gpu.kernel(&shader::compile(self.source.file(), &self.parsed, entry, &overrides)?)
    }
}
