//! One pipe-casting render's state between its batches, and the steps of
//! `PipeCaster::render`'s loop: the plan (grid, table, budget), each
//! batch's trace and sort, keeping it in the graph or sweeping it on its
//! own, the table's growth, the fallback from one graph to batches, and the
//! graph's final sweep and resolve.

use super::batch::BatchBuffers;
use super::graph::{self, Segment};
use super::joints::Joints;
use super::memory::{Budget, GraphSize, Room, MAX_LOAD, MIN_BATCH_PATHS};
use super::passes::{self, GraphShape, TraceJob};
use super::settings::{auto_cell_pixels, auto_grid, Grid, PipeSettings};
use super::stats::PipeStats;
use super::{add_films, set_table, PipeCaster, SMALLEST_TABLE};
use crate::gpu::{Gpu, PassTimes};
use crate::image::Image;
use crate::render::contract::{
    GraphParams, Params, DEST_MASK, MAX_GRID, STATUS_EDGES, STATUS_JOINTS, STATUS_LONGEST_PROBE, STATUS_LONGEST_RUN,
    STATUS_NONFINITE_JOINTS, STATUS_RECORDS, STATUS_RUNS, STATUS_SHORT_EDGES, STATUS_TABLE_FULL, SWEEP_BLOCK,
};
use crate::render::estimate::estimate;
use crate::render::film::{tracing_params, Accumulator, Sums};
use crate::render::gpu_scene::GpuScene;
use crate::render::stop::{StopReason, Stopper};
use crate::render::{MethodStats, Progress, RenderSettings, RenderStats};
use crate::scene::Camera;
use anyhow::{bail, Result};
use std::time::Instant;

/// A batch just traced and sorted: whether the table filled (the batch is
/// then traced again), and otherwise its counts (records, runs, longest
/// run), its edges and which ping-pong buffer holds its sorted order.
pub(super) struct Traced {
    pub full: bool,
    pub counts: Option<(u32, u32, u32)>,
    pub edges: u32,
    pub sorted: usize,
}

pub(super) struct Run<'a> {
    caster: &'a PipeCaster,
    gpu: &'a Gpu,
    scene: &'a GpuScene,
    settings: &'a RenderSettings,
    pub pixels: u64,
    pub total_paths: u64,
    /// Bounce levels (light depth - 1) and record slots per path.
    levels: u32,
    vertex_slots: u32,
    short: bool,
    /// Every batch goes into one graph (until the budget says otherwise).
    pub whole: bool,
    budget: Budget,
    graph: GraphParams,
    sweep: GraphShape<'a>,
    params: Params,
    pub joints: Joints,
    batch: Option<BatchBuffers>,
    batch_paths: u64,
    /// The paths of the largest step so far (the batch buffers hold no more).
    step_paths: u64,
    least_batch: u64,
    pub segments: Vec<Segment>,
    size: GraphSize,
    sum: Accumulator,
    bias_sum: Accumulator,
    /// The path tracer's estimates of the graph's kept paths, summed as
    /// they are traced (the bias film is their resolved estimates less these).
    traced_sum: Accumulator,
    stats: RenderStats,
    pub ps: PipeStats,
    /// The next path to trace.
    pub next: u64,
    /// The samples of the last preview of the graph.
    previewed: u32,
}

impl<'a> Run<'a> {
    pub fn new(
        caster: &'a PipeCaster,
        gpu: &'a Gpu,
        scene: &'a GpuScene,
        camera: &Camera,
        settings: &'a RenderSettings,
        pipe: &PipeSettings,
    ) -> Result<Run<'a>> {
        let scene_bytes = gpu.peak_memory();
        // The window's pixels: its paths are the render's.
        let pixels = settings.window().pixels();
        let total_paths = pixels * settings.spp as u64;
        // Levels 0 ..= depth - 2; records at the vertices of segments 1 .. depth - 1.
        let levels = settings.depth - 1;
        let vertex_slots = levels.max(1);
        let per_vertex = pipe.grid == Grid::PerVertex;
        let short = pipe.short_segments > 0.0;
        // Paths are numbered by sample and image pixel, the offset's included.
        let image_pixels = settings.width as u64 * settings.height as u64;
        let numbered = image_pixels * (settings.sample_offset as u64 + settings.spp as u64);
        if per_vertex && numbered > u32::MAX as u64 {
            bail!("grid vertex numbers every path with 32 bits: lower spp or the image size");
        }
        let (graph, cell_pixels, extent) = graph_params(scene, camera, settings, pipe);
        // Within one binding, and within DEST_MASK (a sorted edge's
        // destination word holds slot + 1 below its flags).
        let table_limit = (gpu.info.max_storage_buffer_range / 16).min(DEST_MASK as u64 + 1);
        let vertices = total_paths * (vertex_slots as u64 + 1);
        let slots = first_slots(scene, pipe, &graph, (pixels, vertices, cell_pixels, extent), table_limit);
        // A render stopped by time or target takes its samples in steps
        // (stop.rs), the first of two: its batch buffers hold the largest
        // step so far, grown as steps grow, not the whole --spp (at
        // 128x128 and --spp 512, 392 MiB whose setup took 0.1 to 0.2 s).
        let stepped = settings.time.is_some() || settings.target_error.is_some();
        let why = batches_because(pipe, stepped);
        let whole = pipe.whole_graph && why.is_none();
        // Within the budget, and within the device's memory where it is smaller.
        let heap = gpu.info.device_local_heap;
        let budget = Budget {
            memory: if heap > 0 { settings.memory.min(heap - heap / 8) } else { settings.memory },
            vertex_slots: vertex_slots as u64,
            total_paths,
            sums_staged: false,
            fixed: scene_bytes,
            per_slot: Joints::bytes_per_slot(levels, if whole { 1 } else { levels }).into(),
            per_path: BatchBuffers::bytes_per_path(vertex_slots, short),
            paths_cap: (gpu.info.max_storage_buffer_range / (32 * vertex_slots as u64)).min(1 << 22),
            table_limit,
        };
        let ps = PipeStats {
            settings: pipe.clone(),
            grid: graph.grid_n,
            cell_pixels,
            camera_samples: graph.camera_samples,
            batches_because: (pipe.whole_graph && !whole).then(|| why.map(String::from)).flatten(),
            memory_budget: budget.memory,
            ..PipeStats::default()
        };
        let step_paths = if stepped { (2 * pixels).min(total_paths) } else { total_paths };
        let mut run = Run {
            caster,
            gpu,
            scene,
            settings,
            pixels,
            total_paths,
            levels,
            vertex_slots,
            short,
            whole,
            budget,
            graph,
            sweep: GraphShape { scene, graph, levels, per_vertex, gather: pipe.gather, pixels },
            params: tracing_params(scene, camera, settings),
            joints: Joints::new(gpu, slots, levels, if whole { 1 } else { levels })?,
            batch: None,
            batch_paths: 0,
            step_paths,
            least_batch: 0,
            segments: Vec::new(),
            size: GraphSize::default(),
            sum: Accumulator::new(pixels)?,
            bias_sum: Accumulator::new(pixels)?,
            traced_sum: Accumulator::new(pixels)?,
            stats: RenderStats::default(),
            ps,
            next: 0,
            previewed: 0,
        };
        run.budget.sums_staged = !run.joints.joint_d.is_mapped();
        run.batch_paths = run.used(run.budget.batch_paths(slots, run.budget.reserve(whole, slots, 0))?.min(step_paths));
        run.batch = Some(BatchBuffers::new(gpu, run.batch_paths, vertex_slots, short)?);
        run.least_batch = (run.batch_paths / 64).max(MIN_BATCH_PATHS);
        Ok(run)
    }

    /// Samples per batch that `paths` batch paths hold (within --batch).
    fn rows_in(&self, paths: u64) -> u32 {
        let rows = if paths >= self.pixels { (paths / self.pixels) as u32 } else { 1 };
        self.settings.batch.unwrap_or(rows).min(rows)
    }

    /// The paths that batches use of buffers for `paths`: whole samples of
    /// every pixel, or part of one (the rest would be memory the graph can use).
    fn used(&self, paths: u64) -> u64 {
        if paths >= self.pixels {
            self.rows_in(paths) as u64 * self.pixels
        } else {
            paths
        }
    }

    /// Batch paths beside the table and the graph, within the step.
    fn batch_paths_now(&self, slots: u64) -> Result<u64> {
        let reserve = self.budget.reserve(self.whole, slots, self.size.kept);
        Ok(self.used(self.budget.batch_paths(slots, reserve)?.min(self.step_paths)))
    }

    /// Batch buffers for `paths` paths in place of the ones before.
    fn new_batch(&mut self, paths: u64) -> Result<()> {
        drop(self.batch.take());
        self.batch_paths = paths;
        self.batch = Some(BatchBuffers::new(self.gpu, paths, self.vertex_slots, self.short)?);
        Ok(())
    }

    fn batch(&self) -> &BatchBuffers {
        self.batch.as_ref().expect("batch buffers between growths")
    }

    /// At a whole `sample`: the samples the stopper allows next (None: it
    /// stops here), with the batch buffers grown where the step outgrew them.
    pub fn next_step(&mut self, stop: &mut Stopper, sample: u32) -> Result<Option<u32>> {
        let error = || estimate(&self.sum, Some(&self.bias_sum), sample, self.settings.window().width());
        // A step as large as the budget allows, whatever the buffers hold now.
        let slots = self.joints.slots;
        let reserve = self.budget.reserve(self.whole, slots, self.size.kept);
        let most = self.rows_in(self.budget.batch_paths(slots, reserve)?.min(self.total_paths));
        let Some(count) = stop.next(sample, most, error) else {
            return Ok(None);
        };
        let wanted = count as u64 * self.pixels;
        if wanted > self.step_paths {
            self.step_paths = wanted.max(2 * self.step_paths).min(self.total_paths);
            let grown = self.batch_paths_now(slots)?;
            if grown > self.batch_paths {
                self.new_batch(grown)?;
            }
        }
        Ok(Some(count))
    }

    /// Sets the next batch's pixels and samples (from `pixel` of `sample`,
    /// samples before `allowed`); returns its paths.
    pub fn next_batch(&mut self, pixel: u64, sample: u32, allowed: u32) -> u32 {
        let rows = self.rows_in(self.batch_paths);
        let (n, count) = if pixel == 0 && self.batch_paths >= self.pixels {
            (self.pixels as u32, rows.min(allowed - sample))
        } else {
            ((self.pixels - pixel).min(self.batch_paths) as u32, 1)
        };
        if self.ps.batches == 0 {
            self.ps.paths_per_batch = n * count;
        }
        self.params.pixel_offset = pixel as u32;
        self.params.pixel_count = n;
        self.params.sample_start = self.settings.sample_offset + sample;
        self.params.sample_count = count;
        n * count
    }

    /// Makes room in the budget for the next batch's segment of the graph
    /// (`memory.rs`): merges the graph's runs, makes the batches smaller
    /// (false: ask for the batch again), or falls back to batches swept one
    /// by one.
    pub fn make_room(&mut self, paths: u32) -> Result<bool> {
        let (slots, paths) = (self.joints.slots, paths as u64);
        self.size.runs = self.segments.iter().map(|s| s.runs as u64).sum();
        self.size.segment_edges = self.segments.iter().map(|s| s.records as u64).sum();
        self.size.joints = self.ps.joints;
        let mut frees = Budget::merge_frees(&self.size);
        if self.budget.merge_first(&self.size, slots, paths, self.batch_paths) {
            self.merge()?;
            frees = 0;
        }
        let (rest, least) = (self.total_paths - self.next, self.least_batch);
        match self.budget.room(&self.size, slots, (paths, self.batch_paths), frees, rest, least, |p| self.used(p)) {
            Room::Fits => Ok(true),
            Room::Shrink(smaller) => {
                self.new_batch(smaller)?;
                self.ps.batch_shrinks += 1;
                Ok(false)
            }
            Room::Merge => {
                self.merge()?;
                Ok(false)
            }
            Room::FallBack => {
                self.fall_back()?;
                Ok(true)
            }
        }
    }

    /// Merges the graph's runs across its segments (`graph::compact`).
    fn merge(&mut self) -> Result<()> {
        let merging = Instant::now();
        let slice = self.size.slice() as u32;
        self.size.kept = graph::compact(self.gpu, &mut self.segments, self.joints.slots, slice)?;
        self.ps.compactions += 1;
        self.ps.compaction_seconds += merging.elapsed().as_secs_f64();
        Ok(())
    }

    /// The graph so far is swept and resolved, and the batches from here
    /// on add to every level's sums: the graph's are read back level by
    /// level as it is swept (the joints hold one level's), and once its
    /// segments are freed, given to the joints' every level.
    fn fall_back(&mut self) -> Result<()> {
        let gpu = self.gpu;
        drop(self.batch.take());
        let graph_batches = self.segments.iter().filter(|s| s.paths > 0).count();
        let small = BatchBuffers::new(gpu, MIN_BATCH_PATHS, self.vertex_slots, self.short)?;
        let mut level_sums = Vec::new();
        let sources = (&self.joints, &self.segments[..]);
        let g = self.caster.resolve_graph(gpu, &self.sweep, &small, sources, &mut self.stats, Some(&mut level_sums))?;
        drop(small);
        self.segments.clear();
        self.joints.sum_every_level(gpu, self.levels)?;
        for (d, (s, p)) in level_sums.iter().enumerate() {
            gpu.upload(&self.joints.joint_s[d], s)?;
            gpu.upload(&self.joints.joint_p[d], p)?;
        }
        self.budget.per_slot.set(Joints::bytes_per_slot(self.levels, self.levels));
        (self.sum, self.bias_sum) = (g.sum, g.bias_sum);
        self.bias_sum.subtract(&self.traced_sum);
        (self.ps.paths, self.ps.nonfinite_joints) = (g.paths, g.nonfinite);
        self.ps.batches_because = Some(format!(
            "the graph of {} batches ({} MiB) and the next would pass the memory budget of {} MiB",
            graph_batches,
            self.size.kept >> 20,
            self.budget.memory >> 20
        ));
        self.size.kept = 0;
        self.whole = false;
        // The next batches may take what the graph held.
        let paths = self.batch_paths_now(self.joints.slots)?;
        self.new_batch(paths)
    }

    /// Traces the batch set by `next_batch` and sorts its records by joint.
    pub fn trace_and_sort(&mut self, paths: u32) -> Result<Traced> {
        let b = self.batch.as_ref().expect("batch buffers between growths");
        set_table(&mut self.graph, self.joints.slots);
        let trace = TraceJob {
            scene: self.scene,
            params: &self.params,
            graph: bytemuck::bytes_of(&self.graph),
            paths,
            record_slots: paths as u64 * self.vertex_slots as u64,
        };
        let mut sorted = 0;
        let times = self.gpu.record(|r| {
            sorted = passes::record_trace_and_sort(r, &self.caster.kernels, b, &self.joints, &trace)?;
            Ok(())
        })?;
        self.stats.passes.merge(&times);
        let status: Vec<u32> = self.gpu.download_as(&b.status)?;
        let counter = |i: u32| status[i as usize];
        let ps = &mut self.ps;
        ps.joints += counter(STATUS_JOINTS) as u64;
        ps.longest_probe = ps.longest_probe.max(counter(STATUS_LONGEST_PROBE));
        let full = counter(STATUS_TABLE_FULL) > 0;
        let edges = counter(STATUS_EDGES);
        if full {
            return Ok(Traced { full, counts: None, edges, sorted });
        }
        ps.records += counter(STATUS_RECORDS) as u64;
        ps.edges += edges as u64;
        ps.short_edges += counter(STATUS_SHORT_EDGES) as u64;
        ps.longest_run = ps.longest_run.max(counter(STATUS_LONGEST_RUN));
        ps.runs += counter(STATUS_RUNS) as u64;
        let counts = (counter(STATUS_RECORDS), counter(STATUS_RUNS), counter(STATUS_LONGEST_RUN));
        Ok(Traced { full, counts: Some(counts), edges, sorted })
    }

    /// Keeps the batch just traced as a segment of the graph: level 0, and
    /// the batch's edges counted per chunk; then the segment keeps the
    /// edges alone.
    pub fn keep(&mut self, paths: u32, traced: &Traced) -> Result<()> {
        let (counts, sorted) = (traced.counts.expect("a batch that did not fill the table"), traced.sorted);
        let (gpu, kernels) = (self.gpu, &self.caster.kernels);
        let b = self.batch.as_ref().expect("batch buffers between growths");
        let view = graph::batch_view(b, &self.joints.runs, &self.params, paths, counts, sorted);
        let chunks = counts.0.div_ceil(SWEEP_BLOCK) as usize;
        let offsets = gpu.readback_buffer(8 * (chunks as u64 + 1), "the kept edges' offsets")?;
        let recorded = gpu.record(|r| {
            passes::record_first_level(r, kernels, b, &self.joints, &view)?;
            passes::record_edge_counts(r, kernels, b, &view, &offsets)
        });
        self.stats.passes.merge(&recorded?);
        let mut words: Vec<[u32; 2]> = gpu.download_as(&offsets)?;
        let (mut edges, mut runs) = (0u32, 0u32);
        for w in &mut words[..chunks] {
            (*w, edges, runs) = ([edges, runs], edges + w[0], runs + w[1]);
        }
        words[chunks] = [edges, runs];
        if edges != traced.edges || runs != counts.1 {
            bail!(
                "internal error: a batch's sorted order holds {edges} edges and {runs} runs, its trace made {} and {}",
                traced.edges,
                counts.1
            );
        }
        gpu.upload(&offsets, bytemuck::cast_slice(&words[..=chunks]))?;
        let seg = Segment::new(gpu, self.params, paths, edges, counts.1, counts.2)?;
        let recorded = gpu.record(|r| passes::record_keep(r, kernels, b, &self.joints, &view, &offsets, &seg));
        self.stats.passes.merge(&recorded?);
        let p = &self.params;
        let rows = (p.sample_start, p.sample_count);
        let film = gpu.download_as(&b.path_film)?;
        self.traced_sum.add(&film, p.pixel_offset as u64, p.pixel_count, rows, &mut self.stats)?;
        let size = &mut self.size;
        size.kept += seg.bytes();
        (size.most_paths, size.most_edges) = (size.most_paths.max(paths as u64), size.most_edges.max(edges as u64));
        (size.paths, size.edges) = (size.paths + paths as u64, size.edges + edges as u64);
        self.ps.graph_bytes = self.ps.graph_bytes.max(size.kept);
        self.ps.graph_batches += 1;
        self.segments.push(seg);
        Ok(())
    }

    /// Sweeps the batch just traced on its own and resolves its pixels
    /// against the joints so far (`alone`: the batch is the whole graph).
    pub fn sweep_and_resolve(&mut self, paths: u32, counts: (u32, u32, u32), sorted: usize, alone: bool) -> Result<()> {
        let (gpu, kernels) = (self.gpu, &self.caster.kernels);
        let b = self.batch.as_ref().expect("batch buffers between growths");
        let view = graph::batch_view(b, &self.joints.runs, &self.params, paths, counts, sorted);
        let recorded = gpu.record(|r| {
            passes::record_first_level(r, kernels, b, &self.joints, &view)?;
            let one =
                passes::Sweep { segments: &[view], sums: b.block_sums(), reset: false, levels: 0..self.levels.max(1) };
            passes::record_sweeps(r, kernels, b, &self.joints, &one, &self.sweep)?;
            passes::record_resolve(r, kernels, b, &self.joints, &self.sweep, &view, &b.films())
        });
        self.stats.passes.merge(&recorded?);
        let nonfinite = gpu.download_as::<u32>(&b.status)?[STATUS_NONFINITE_JOINTS as usize] as u64;
        self.ps.nonfinite_joints += nonfinite;
        self.ps.paths += add_films(gpu, &b.films(), &view, (&mut self.sum, &mut self.bias_sum), &mut self.stats)?;
        if alone {
            self.ps.graph_batches = 1;
            self.whole = false;
        }
        Ok(())
    }

    /// Calls `progress` at a whole sample; the graph so far is swept and
    /// resolved only if the image is asked for and the samples have
    /// doubled since the last (its GPU time counted, its rays not: the
    /// final resolve counts them).
    pub fn report(&mut self, progress: &mut impl FnMut(&Progress)) {
        let done = (self.next / self.pixels) as u32;
        let previewed = std::cell::Cell::new(self.previewed);
        let passes = std::cell::RefCell::new(PassTimes::default());
        let this = &*self;
        let image = || {
            let (w, h) = (this.settings.window().width(), this.settings.window().height());
            if !this.whole {
                return Some(this.sum.image(w, h, done));
            }
            if done < 2 * previewed.get() {
                return None;
            }
            previewed.set(done);
            let mut scratch = RenderStats::default();
            let sources = (&this.joints, &this.segments[..]);
            let g = this.caster.resolve_graph(this.gpu, &this.sweep, this.batch(), sources, &mut scratch, None);
            passes.borrow_mut().merge(&scratch.passes);
            g.ok().map(|g| g.sum.image(w, h, done))
        };
        progress(&Progress { spp: done, rays: this.stats.rays, image: &image });
        self.previewed = previewed.get();
        self.stats.passes.merge(&passes.take());
    }

    /// Doubles the table (or more) with the batch buffers dropped, then
    /// sizes them to what is left.
    pub fn grow_table(&mut self) -> Result<()> {
        let slots = self.budget.grown(self.joints.slots, self.ps.joints, self.size.kept)?;
        drop(self.batch.take());
        let times = self.joints.grow(self.gpu, &self.caster.kernels, slots, self.levels, &self.segments)?;
        self.stats.passes.merge(&times);
        self.ps.growths += 1;
        self.ps.graph_growths += !self.segments.is_empty() as u32;
        let paths = self.batch_paths_now(slots)?;
        self.new_batch(paths)
    }

    /// Sweeps and resolves the graph (where it was kept): the image and
    /// the render's figures.
    pub fn finish(mut self, start: Instant, stopped: StopReason) -> Result<(Image, RenderStats)> {
        if self.whole {
            self.ps.graph_runs = self.segments.iter().map(|s| s.runs as u64).sum();
            let b = self.batch.as_ref().expect("batch buffers between growths");
            let sources = (&self.joints, &self.segments[..]);
            let g = self.caster.resolve_graph(self.gpu, &self.sweep, b, sources, &mut self.stats, None)?;
            (self.sum, self.bias_sum) = (g.sum, g.bias_sum);
            self.bias_sum.subtract(&self.traced_sum);
            (self.ps.paths, self.ps.nonfinite_joints) = (g.paths, g.nonfinite);
        }
        self.ps.table_slots = self.joints.slots;
        let done = (self.next / self.pixels) as u32;
        let (width, height) = (self.settings.window().width(), self.settings.window().height());
        let mut stats = self.stats;
        stats.seconds = start.elapsed().as_secs_f64();
        stats.peak_memory = self.gpu.peak_memory();
        stats.spp = done;
        stats.stopped = stopped;
        stats.estimate = estimate(&self.sum, Some(&self.bias_sum), done, width);
        stats.method = MethodStats::Pipe(Box::new(self.ps));
        let image = self.sum.image(width, height, done);
        if self.settings.is_piece() {
            stats.sums = Some(std::sync::Arc::new(Sums { film: self.sum, bias: Some(self.bias_sum) }));
        }
        Ok((image, stats))
    }
}

/// The graph's parameters for a render (the table's fields set where they
/// are used), the adaptive grid's first-vertex cell size, and the side of
/// the cube around the scene's bounds (so that cells are cubes).
fn graph_params(
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    pipe: &PipeSettings,
) -> (GraphParams, f32, f32) {
    // The whole image's pixels, whatever the window.
    let pixels = settings.width as u64 * settings.height as u64;
    // Cells are sized for the whole render when this one is a piece of it,
    // so that merged pieces make nearly the single render (docs/pieces.md:
    // sized for each piece's own samples, 8 pieces of a 64-spp Cornell box
    // had 29% more L2 RGB error than one render, sized for the whole 4%).
    let total_paths = pixels * settings.total_spp() as u64;
    let levels = settings.depth - 1;
    let (lo, hi) = scene.bounds;
    let extent = (hi - lo).max_element().max(scene.features.scene_eps * 1e3);
    let grid_n = match pipe.grid {
        Grid::Cells(g) => g,
        Grid::PerVertex => 1,
        Grid::Auto => auto_grid(total_paths * levels.max(1) as u64, MAX_GRID),
        Grid::Adaptive => 0,
    };
    let cell_pixels = pipe.cell_pixels.unwrap_or_else(|| auto_cell_pixels(pixels, settings.total_spp()));
    // A pixel's angle at the image's centre, times the pixels a cell spans.
    let pixel_angle = 2.0 * (0.5 * camera.yfov as f64).tan() / settings.height as f64;
    let footprint = match pipe.grid {
        Grid::Adaptive => pixel_angle * cell_pixels as f64 / extent as f64,
        _ => 0.0,
    };
    // The footprint at the scene's centre (at least half the cube's side
    // away, for a camera inside the scene) sets the levels' sides, within
    // the finest and the coarsest grid.
    let centre = camera.origin.distance(0.5 * (lo + hi)).max(0.5 * extent) as f64;
    let reference_footprint = (footprint * centre).clamp(1.0 / MAX_GRID as f64, 1.0);
    let graph = GraphParams {
        grid_lo: [lo.x, lo.y, lo.z, 0.0],
        grid_scale: (grid_n.max(1) as f64 / extent as f64) as f32,
        grid_n,
        normal_buckets: pipe.normal_buckets(),
        per_vertex: (pipe.grid == Grid::PerVertex) as u32,
        vertex_slots: levels.max(1),
        jitter: pipe.jitter as u32,
        seed: settings.seed,
        camera_samples: pipe.camera_samples_at(settings.depth),
        spp: settings.total_spp(),
        gather: pipe.gather as u32,
        footprint: footprint as f32,
        growth: pipe.cell_growth,
        reference_footprint: reference_footprint as f32,
        short_segments: pipe.short_segments,
        halves: (settings.spp >= 2) as u32,
        ..GraphParams::default()
    };
    (graph, cell_pixels, extent)
}

/// The joint table's first size: twice the joints expected, within
/// `table_limit` (or `pipe.initial_slots`).
fn first_slots(
    scene: &GpuScene,
    pipe: &PipeSettings,
    graph: &GraphParams,
    (pixels, vertices, cell_pixels, extent): (u64, u64, f32, f32),
    table_limit: u64,
) -> u64 {
    // Each half of the samples has joints of its own.
    let halves = 1 + graph.halves as u64;
    let joints_estimate = if pipe.grid == Grid::PerVertex {
        vertices
    } else if pipe.grid == Grid::Adaptive {
        // First-vertex cells of cell_pixels^2 pixels, and three times as
        // many deeper (3.4 and 3.5 times on the Cornell box and the
        // suite's diffuse spheres at 16 spp).
        ((halves as f64 * 4.0 * pixels as f64 / (cell_pixels as f64).powi(2).max(1.0)) as u64 + 64).min(vertices)
    } else {
        // Cells that the surfaces cross: one per cell area, plus their edges.
        let cell = extent as f64 / graph.grid_n as f64;
        let cells = scene.area / (cell * cell) + 0.5 * scene.perimeter / cell + 64.0;
        (halves * cells as u64).min(vertices)
    };
    match pipe.initial_slots {
        Some(s) => (s.max(1) as u64).next_power_of_two(),
        None => ((joints_estimate as f64 / MAX_LOAD) as u64).next_power_of_two().clamp(SMALLEST_TABLE, table_limit),
    }
}

/// Why a render's batches are swept one by one rather than kept in one
/// graph, where the settings say so: the final gather and short segments
/// need the per-record arrays that a segment does not keep; a render that
/// stops on its time or error weighs each step's image (sweeping and
/// resolving the whole graph again at every step took 60 spp in 3.1 s
/// where steps swept one by one took 78 and 86 in 2.3 s: 64x64, --time 2,
/// measured at commit 07d4aeb; docs/performance.md).
fn batches_because(pipe: &PipeSettings, stepped: bool) -> Option<&'static str> {
    if pipe.gather || pipe.short_segments > 0.0 {
        Some("the final gather and short segments read per-record arrays the graph does not keep")
    } else if stepped {
        Some("a time or target_error weighs each step's image as the step ends")
    } else {
        None
    }
}
