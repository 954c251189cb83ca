//! Every entry point pipe casting runs, compiled for one scene and taken
//! by name from its file (`KernelSource::kernels`).

use crate::gpu::{Gpu, Kernel};
use crate::render::gpu_scene::GpuScene;
use crate::render::kernels::KernelSource;
use anyhow::Result;

/// Every entry point pipe casting runs, compiled for one scene.
pub struct Kernels {
    pub trace: Kernel,
    pub count: Kernel,
    pub scan_reduce: Kernel,
    pub scan_top: Kernel,
    pub scan_apply: Kernel,
    pub scatter: Kernel,
    pub mark_runs: Kernel,
    pub list_runs: Kernel,
    pub terms_first: Kernel,
    pub terms: Kernel,
    pub fold_first: Kernel,
    pub fold: Kernel,
    pub finish_first: Kernel,
    pub finish: Kernel,
    pub count_edges: Kernel,
    pub keep_edges: Kernel,
    pub keep_spans: Kernel,
    pub fold_kept: Kernel,
    pub resolve: Kernel,
    pub insert: Kernel,
    pub move_vec4: Kernel,
    pub move_scalar: Kernel,
    pub remap_edges: Kernel,
    pub remap_runs: Kernel,
}

impl Kernels {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<Kernels> {
        let overrides = scene.features.overrides();
        let trace = KernelSource::PipeTrace.kernels(gpu, &overrides)?;
        let resolve = KernelSource::PipeResolve.kernels(gpu, &overrides)?;
        let sort = KernelSource::RadixSort.kernels(gpu, &[])?;
        let sweep = KernelSource::PipeSweep.kernels(gpu, &[])?;
        let hash = KernelSource::PipeHash.kernels(gpu, &[])?;
        Ok(Kernels {
            trace: trace.take("main")?,
            count: sort.take("count")?,
            scan_reduce: sort.take("scan_reduce")?,
            scan_top: sort.take("scan_top")?,
            scan_apply: sort.take("scan_apply")?,
            scatter: sort.take("scatter")?,
            mark_runs: sort.take("mark_runs")?,
            list_runs: sort.take("list_runs")?,
            terms_first: sweep.take("terms_first")?,
            terms: sweep.take("terms")?,
            fold_first: sweep.take("fold_first")?,
            fold: sweep.take("fold")?,
            finish_first: sweep.take("finish_first")?,
            finish: sweep.take("finish")?,
            count_edges: sweep.take("count_edges")?,
            keep_edges: sweep.take("keep_edges")?,
            keep_spans: sweep.take("keep_spans")?,
            fold_kept: sweep.take("fold_kept")?,
            resolve: resolve.take("main")?,
            insert: hash.take("insert")?,
            move_vec4: hash.take("move_vec4")?,
            move_scalar: hash.take("move_scalar")?,
            remap_edges: hash.take("remap_edges")?,
            remap_runs: hash.take("remap_runs")?,
        })
    }
}
