//! Pipe casting (Ricks 2010, chapters 4 and 5): the path tracer's paths,
//! recorded at joints of a spatial hash and reused through depth-ordered
//! sweeps. docs/pipe-casting.md gives the estimator; the kernels are
//! `pipe_trace.wgsl` (graph building, on the walk of lib/walk.wgsl),
//! `radix_sort.wgsl` (records grouped by joint), `pipe_sweep.wgsl` (sweeps
//! and resolve) and `pipe_hash.wgsl` (table growth). This module is the
//! render loop; `run` its steps, `settings` and `stats` its settings and
//! figures, `joints` the table, `batch` the batch buffers, `memory` the
//! budget, `graph` and `compact` the graph's segments and their merge,
//! `kernels` the compiled kernels, `passes` the recorded GPU passes.
//!
//! A render is a sequence of batches of camera samples, each as large as the
//! memory budget and the device's binding limits allow, traced into one
//! graph: each batch inserts its joints, sorts its records and keeps a
//! segment of the graph (`graph.rs`); once every batch is traced the levels
//! are swept over every segment and every path resolved from the final
//! values, so the image does not depend on how the samples were batched.
//! Where the graph does not fit the budget (or with `--graph batches`,
//! `--gather` or short segments, whose per-record arrays a segment does not
//! keep), the batches from there on are swept and resolved one at a time
//! against the joints so far: each batch's terms and pixels then use the
//! values of its own sweep, a lag that fades as batches accumulate.

mod batch;
mod compact;
mod graph;
mod joints;
mod kernels;
mod memory;
mod passes;
mod run;
mod settings;
mod stats;

pub use joints::{cell_key, insert_keys, pack_cell_keys, tagged_key, Insertion, Key};
pub use settings::{
    auto_camera_samples, auto_cell_pixels, auto_grid, Grid, PipeSettings, MAX_CAMERA_SAMPLES, MAX_CELL_PIXELS,
    MAX_SHORT_SEGMENTS, MIN_CELL_PIXELS,
};
pub use stats::PipeStats;

use super::contract::{GraphParams, STATUS_NONFINITE_JOINTS};
use super::film::Accumulator;
use super::gpu_scene::GpuScene;
use super::stop::Stopper;
use super::{Progress, RenderSettings, RenderStats};
use crate::gpu::Gpu;
use crate::image::Image;
use crate::scene::Camera;
use anyhow::Result;
use batch::BatchBuffers;
use graph::{Segment, SegmentView};
use joints::Joints;
use kernels::Kernels;
use memory::MAX_LOAD;
use passes::GraphShape;
use run::Run;
use std::time::Instant;

/// Longest probe sequence before a table counts as full.
const MAX_PROBE: u32 = 4096;
const SMALLEST_TABLE: u64 = 1 << 12;

/// Pipe casting's kernels, compiled for one scene, for any number of renders.
pub struct PipeCaster {
    kernels: Kernels,
}

impl PipeCaster {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<PipeCaster> {
        Ok(PipeCaster { kernels: Kernels::new(gpu, scene)? })
    }

    /// Renders up to `settings.spp` samples per pixel with pipe casting
    /// (fewer when its time or target error stops it first). `progress` is
    /// called after each batch that completes a sample of every pixel
    /// (`Progress`). Paths go in sample-major order (path g is pixel g %
    /// pixels of sample g / pixels), a batch at a time: each batch is traced
    /// and sorted, then kept as a segment of the graph, or swept and
    /// resolved on its own; a table that filled grows and the batch is
    /// traced again. The graph is swept and resolved once at the end.
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        pipe: &PipeSettings,
        mut progress: impl FnMut(&Progress),
    ) -> Result<(Image, RenderStats)> {
        pipe.validate()?;
        let start = Instant::now();
        gpu.reset_peak_memory();
        let mut run = Run::new(self, gpu, scene, camera, settings, pipe)?;
        // The stopper is asked at each whole sample how many more it allows.
        let mut stop = Stopper::new(settings, start);
        let mut allowed = 0u32;
        loop {
            let (pixel, sample) = (run.next % run.pixels, (run.next / run.pixels) as u32);
            if pixel == 0 && sample == allowed {
                match run.next_step(&mut stop, sample)? {
                    Some(c) => allowed = sample + c,
                    None => break,
                }
            }
            let paths = run.next_batch(pixel, sample, allowed);
            if run.whole && !run.make_room(paths)? {
                continue;
            }
            let traced = run.trace_and_sort(paths)?;
            if let Some(counts) = traced.counts {
                // A graph of one batch is swept and resolved from the
                // batch's own buffers, as a batch on its own is.
                let alone = run.whole && run.segments.is_empty() && run.next + paths as u64 == run.total_paths;
                if run.whole && !alone {
                    run.keep(paths, &traced)?;
                } else {
                    run.sweep_and_resolve(paths, counts, traced.sorted, alone)?;
                }
                run.ps.batches += 1;
                run.next += paths as u64;
                if run.next.is_multiple_of(run.pixels) {
                    run.report(&mut progress);
                }
            } else {
                run.ps.retraced += 1;
            }
            if traced.full || run.ps.joints as f64 > MAX_LOAD * run.joints.slots as f64 {
                run.grow_table()?;
            }
        }
        run.finish(start, stop.reason)
    }

    /// Sweeps every level over the graph (its joints and `segments`), from sums of zero,
    /// and resolves every segment's paths: the image of the graph so far,
    /// its rays and dropped samples counted into `stats`. With `levels_out`,
    /// each level's S_d and P_d (the joints hold one level's) are read back
    /// into it as the level is swept, one submission a level.
    fn resolve_graph(
        &self,
        gpu: &Gpu,
        sweep: &GraphShape,
        b: &BatchBuffers,
        (joints, segments): (&Joints, &[Segment]),
        stats: &mut RenderStats,
        levels_out: Option<&mut Vec<(Vec<u8>, Vec<u8>)>>,
    ) -> Result<Resolved> {
        let kernels = &self.kernels;
        let mut graph = GraphParams { own_retraced: 1, ..sweep.graph };
        set_table(&mut graph, joints.slots);
        let views: Vec<SegmentView> = segments.iter().map(Segment::view).collect();
        let most = segments.iter().map(|s| s.paths as u64).max().unwrap_or(0);
        let out = graph::FilmBuffers::new(gpu, most)?;
        let longest = segments.iter().map(|s| s.records as u64).max().unwrap_or(0);
        let own_sums = (longest > b.records).then(|| graph::BlockSumBuffers::new(gpu, longest)).transpose()?;
        let sums = own_sums.as_ref().map_or_else(|| b.block_sums(), |s| s.bind());
        let all = 0..sweep.levels.max(1);
        let steps: Vec<std::ops::Range<u32>> =
            if levels_out.is_some() { all.clone().map(|l| l..l + 1).collect() } else { vec![all] };
        let mut levels_out = levels_out;
        for levels in steps {
            let level = levels.start;
            let times = gpu.record(|r| {
                r.pass("sweep");
                if level == 0 {
                    r.write(&b.graph, bytemuck::bytes_of(&graph));
                    r.zero(&b.status);
                }
                let these = passes::Sweep { segments: &views, sums, reset: true, levels };
                passes::record_sweeps(r, kernels, b, joints, &these, sweep)
            })?;
            stats.passes.merge(&times);
            if let (Some(out), true) = (levels_out.as_deref_mut(), level > 0) {
                out.push((gpu.download_as(&joints.joint_s[0])?, gpu.download_as(&joints.joint_p[0])?));
            }
        }
        let nonfinite = gpu.download_as::<u32>(&b.status)?[STATUS_NONFINITE_JOINTS as usize] as u64;
        let mut g = Resolved {
            sum: Accumulator::new(sweep.pixels)?,
            bias_sum: Accumulator::new(sweep.pixels)?,
            paths: 0.0,
            nonfinite,
        };
        let films = out.bind();
        for view in views.iter().filter(|v| v.paths > 0) {
            let times = gpu.record(|r| passes::record_resolve(r, kernels, b, joints, sweep, view, &films))?;
            stats.passes.merge(&times);
            g.paths += add_films(gpu, &films, view, (&mut g.sum, &mut g.bias_sum), stats)?;
        }
        Ok(g)
    }
}

/// A graph's image: its film sums, the paths its pixels represent, and its
/// joint values that overflowed.
struct Resolved {
    sum: Accumulator,
    bias_sum: Accumulator,
    paths: f64,
    nonfinite: u64,
}

/// Adds a resolved segment's films to the film sums (rays and dropped
/// samples counted into `stats`); returns the paths its pixels represent.
fn add_films(
    gpu: &Gpu,
    films: &graph::Films,
    seg: &SegmentView,
    (sum, bias_sum): (&mut Accumulator, &mut Accumulator),
    stats: &mut RenderStats,
) -> Result<f64> {
    let p = seg.params;
    let (offset, rows) = (p.pixel_offset as u64, (p.sample_start, p.sample_count));
    sum.add(&gpu.download_as(films.film)?, offset, p.pixel_count, rows, stats)?;
    bias_sum.add(&gpu.download_as(films.bias_film)?, offset, p.pixel_count, rows, stats)?;
    let represented: Vec<f32> = gpu.download_as(films.represented)?;
    Ok(represented[..seg.paths as usize].iter().map(|&p| p as f64).sum())
}

/// The table's size in the graph parameters (the trace inserts into it,
/// the resolve looks camera samples' joints up in it).
fn set_table(graph: &mut GraphParams, slots: u64) {
    graph.table_mask = (slots - 1) as u32;
    graph.max_probe = MAX_PROBE.min(slots as u32);
    graph.invalid_key = slots as u32;
}
