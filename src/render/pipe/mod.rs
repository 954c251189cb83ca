//! Pipe casting (Ricks 2010, chapters 4 and 5): the path tracer's paths,
//! recorded at joints of a spatial hash and reused through depth-ordered
//! sweeps. docs/pipe-casting.md gives the estimator; the kernels are
//! `pipe_trace.wgsl` (graph building, on the walk of lib/walk.wgsl),
//! `radix_sort.wgsl` (records grouped by joint), `pipe_sweep.wgsl` (sweeps
//! and resolve) and `pipe_hash.wgsl` (table growth). This module is the
//! render loop; `joints` holds the table, `batch` the batch buffers and the
//! memory budget, `passes` the recorded GPU passes.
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
mod passes;

pub use joints::{cell_key, insert_keys, pack_cell_keys, tagged_key, Insertion, Key};
use passes::Kernels;

use super::contract::{
    GraphParams, DEST_MASK, MAX_GRID, STATUS_EDGES, STATUS_JOINTS, STATUS_LONGEST_PROBE, STATUS_LONGEST_RUN,
    STATUS_NONFINITE_JOINTS, STATUS_RECORDS, STATUS_RUNS, STATUS_SHORT_EDGES, STATUS_TABLE_FULL, SWEEP_BLOCK,
};
use super::estimate::estimate;
use super::film::{tracing_params, Accumulator};
use super::gpu_scene::GpuScene;
use super::stop::Stopper;
use super::{MethodStats, Progress, RenderSettings, RenderStats};
use crate::gpu::Gpu;
use crate::image::Image;
use crate::scene::Camera;
use anyhow::{bail, Result};
use batch::{BatchBuffers, Budget};
use graph::{segment_bytes, Segment, SegmentView};
use joints::Joints;
use passes::{GraphShape, TraceJob};
use std::time::Instant;

/// How vertices map to joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    /// Cells per axis of the cube around the scene's bounds.
    Cells(u32),
    /// Every vertex a joint of its own: no sharing, the path tracer's image.
    PerVertex,
    /// Cells per axis chosen from the render's size (`auto_grid`), which the
    /// benchmark suite measured faster than the thesis's 256
    /// (bench/results/lavapipe-llvmpipe-grid-auto*).
    Auto,
    /// Cells sized by each vertex's footprint (lib/joints.wgsl): the
    /// default, which beat `Auto` on the suite by both metrics
    /// (bench/results/lavapipe-llvmpipe-adaptive-camera-auto/).
    Adaptive,
}

/// The grid `Grid::Auto` picks for a render of `records` potential vertex
/// records (pixels x spp x (depth - 1)). A cell of side h biases a joint's
/// value by O(h) and holds O(records h^2) records, so the error
/// bias^2 + variance ~ a h^2 + b / (records h^2) is least for
/// h ~ records^(-1/4): the grid grows as the fourth root of the records.
/// The constant is the benchmark suite's (bench/results/lavapipe-llvmpipe):
/// at 128x128, 16 spp, depth 8 (1.8 M records) the fixed-time sweep's best
/// grids were 16 to 64, 32 the most common.
pub fn auto_grid(records: u64, max: u32) -> u32 {
    let g = 32.0 * (records.max(1) as f64 / 1.84e6).powf(0.25);
    (g.round() as u32).clamp(4, max.min(512))
}

/// The pixels a first-vertex cell spans at `--cell-pixels auto`, for a
/// render of `pixels` pixels at `spp` samples per pixel. The argument of
/// `auto_grid`, in pixels: a joint at the first vertex holds about
/// spp x c^2 records of a cell c pixels wide, and biases it by O(c / W)
/// of the view on a W-pixel-wide image, so the error
/// a (c / W)^2 + b / (spp c^2) is least for c ~ (pixels / spp)^(1/4).
/// The constant: at 128x128 and 16 spp, cells of about 3 pixels at the
/// scene's centre did about as well as the automatic grid on the suite (a
/// screen of 1.5, 2, 2.5, 3, 4 and 6 pixels, one seed, docs/performance.md).
pub fn auto_cell_pixels(pixels: u64, spp: u32) -> f32 {
    (3.0 * (pixels.max(1) as f64 / spp.max(1) as f64 / 1024.0).powf(0.25)) as f32
}

/// Camera samples per path at `--camera-samples auto` for light depth
/// `depth`: 2 x depth, at most 16, so that the K - 1 extra camera rays are
/// at most the 2 depth - 1 rays of a path that runs its whole depth (a
/// bounce and a shadow ray per segment but the last): camera samples pay
/// where a path is dear and a camera ray cheap. Of 1, 4 and 16 on the
/// benchmark suite at `--grid auto`, 16 reached path tracing's L2 RGB
/// fastest on 10 of the 11 scenes of light depth 6 to 12 (not scene 7);
/// on the depth-2 scene, where a path is three rays, 1 was fastest at
/// `--grid auto` and 4 on the adaptive grid
/// (bench/results/lavapipe-llvmpipe-{grid-auto-camera-*,
/// adaptive-scene-11-camera-*, adaptive-camera-16}).
pub fn auto_camera_samples(depth: u32) -> u32 {
    depth.saturating_mul(2).clamp(1, 16)
}
/// Most camera samples per path (each invocation of the resolve traces
/// them one after another, within llvmpipe's loop limit).
pub const MAX_CAMERA_SAMPLES: u32 = 64;
/// Longest short segment, in cell sides (`--short-segments`).
pub const MAX_SHORT_SEGMENTS: f32 = 64.0;
/// Default device-memory budget.
pub const DEFAULT_MEMORY: u64 = 1 << 30;

#[derive(Clone, Debug)]
pub struct PipeSettings {
    pub grid: Grid,
    /// Split cells by the normal's dominant axis and sign (6 joints a cell).
    pub joint_normals: bool,
    /// Resolve pixels from their first vertex's own record (final gather).
    pub gather: bool,
    /// Offset each vertex by up to half a cell per axis before quantising it.
    pub jitter: bool,
    /// The adaptive grid: the pixels a first-vertex cell spans (None:
    /// `auto_cell_pixels`), and the factor cells grow by per diffuse vertex.
    pub cell_pixels: Option<f32>,
    pub cell_growth: f32,
    /// Camera samples per traced path: the path's own and K - 1 more, each
    /// read from the joint it reaches (None: `auto_camera_samples`, 1 with
    /// one joint per vertex).
    pub camera_samples: Option<u32>,
    /// Short segments: an edge whose next vertex lies within this many
    /// cell sides of its own takes its value from the path, not from the
    /// destination joint (0: off).
    pub short_segments: f32,
    /// Trace every batch into one graph, swept and resolved once (`false`:
    /// sweep and resolve each batch on its own, `--graph batches`).
    pub whole_graph: bool,
    /// Device memory the render may use, scene included.
    pub memory: u64,
    /// Table slots to start from (rounded up to a power of two); None sizes
    /// the table from the scene's surface.
    pub initial_slots: Option<u32>,
}

impl Default for PipeSettings {
    fn default() -> PipeSettings {
        PipeSettings {
            grid: Grid::Adaptive,
            joint_normals: true,
            gather: false,
            jitter: false,
            cell_pixels: None,
            cell_growth: 1.0,
            camera_samples: None,
            short_segments: 0.0,
            whole_graph: true,
            memory: DEFAULT_MEMORY,
            initial_slots: None,
        }
    }
}

impl PipeSettings {
    fn normal_buckets(&self) -> u32 {
        if self.joint_normals {
            6
        } else {
            1
        }
    }

    /// The camera samples per path of a render at light depth `depth`.
    pub fn camera_samples_at(&self, depth: u32) -> u32 {
        match (self.camera_samples, self.grid) {
            (Some(k), _) => k,
            (None, Grid::PerVertex) => 1,
            (None, _) => auto_camera_samples(depth),
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.validate_as("--")
    }

    /// `validate`, naming each flag as `{flags}grid`, `{flags}cell-pixels`,
    /// ...: "--" for `render`, "--pipe-" for `bench`.
    pub fn validate_as(&self, flags: &str) -> Result<()> {
        if let Grid::Cells(g) = self.grid {
            if g == 0 || g > MAX_GRID {
                bail!("{flags}grid {g} is out of range: 1 to {MAX_GRID} cells per axis");
            }
        }
        if let Some(c) = self.cell_pixels {
            if !(c.is_finite() && (1.0 / 64.0..=4096.0).contains(&c)) {
                bail!("{flags}cell-pixels {c} is out of range: 1/64 to 4096 pixels");
            }
        }
        if !(self.cell_growth.is_finite() && (1.0..=16.0).contains(&self.cell_growth)) {
            bail!("{flags}cell-growth {} is out of range: 1 to 16", self.cell_growth);
        }
        if self.grid != Grid::Adaptive && (self.cell_pixels.is_some() || self.cell_growth != 1.0) {
            bail!("{flags}cell-pixels and {flags}cell-growth size the adaptive grid's cells: add {flags}grid adaptive");
        }
        if let Some(k) = self.camera_samples {
            if k == 0 || k > MAX_CAMERA_SAMPLES {
                bail!("{flags}camera-samples {k} is out of range: 1 to {MAX_CAMERA_SAMPLES}");
            }
            if k > 1 && self.grid == Grid::PerVertex {
                bail!("{flags}camera-samples {k} needs shared joints: with {flags}grid vertex no other camera sample has a joint to read");
            }
        }
        let s = self.short_segments;
        if !(s.is_finite() && (0.0..=MAX_SHORT_SEGMENTS).contains(&s)) {
            bail!("{flags}short-segments {s} is out of range: 0 (off) to {MAX_SHORT_SEGMENTS} cell sides");
        }
        if s > 0.0 && self.grid == Grid::PerVertex {
            bail!("{flags}short-segments needs shared joints: with {flags}grid vertex every edge already takes its value from the path");
        }
        if self.memory < 16 << 20 {
            bail!("{flags}memory {} is too small: pipe casting needs at least 16 MiB", self.memory);
        }
        Ok(())
    }
}

/// Figures of a pipe-casting render (`--stats`, EXR metadata).
#[derive(Clone, Debug, Default)]
pub struct PipeStats {
    /// The settings rendered with.
    pub settings: PipeSettings,
    pub joints: u64,
    /// Vertex records (diffuse vertices) and the edges among them.
    pub records: u64,
    pub edges: u64,
    /// Edges that took their value from the path (`short_segments`).
    pub short_edges: u64,
    pub table_slots: u64,
    pub longest_probe: u32,
    /// Most records of one joint in one batch.
    pub longest_run: u32,
    /// The grid used (cells per axis; 1 for one joint per vertex, 0 for
    /// the adaptive grid, whose first-vertex cells span `cell_pixels`).
    pub grid: u32,
    pub cell_pixels: f32,
    /// Camera samples per path.
    pub camera_samples: u32,
    /// Light paths the pixel estimates average over (the thesis's paths
    /// represented by the graph), to compare with the rays cast.
    pub paths: f64,
    pub batches: u32,
    pub paths_per_batch: u32,
    /// Batches traced into the one graph of all samples (all of them unless
    /// the graph did not fit, or `whole_graph` was off), its segments'
    /// largest device footprint, and why the rest were swept one by one.
    pub graph_batches: u32,
    pub graph_bytes: u64,
    pub batches_because: Option<String>,
    /// Joint runs folded per level (one per joint of each segment).
    pub runs: u64,
    /// Joint values that overflowed to a non-finite number (dropped, counted).
    pub nonfinite_joints: u64,
    /// Batches traced again after the table filled, and table growths
    /// (of them, those under kept segments of the graph, whose slot
    /// numbers the growth renamed).
    pub retraced: u32,
    pub growths: u32,
    pub graph_growths: u32,
    /// Merges of the graph's runs across its segments (compact.rs), their
    /// host time, and the runs the graph's sweeps fold per level at the end.
    pub compactions: u32,
    pub compaction_seconds: f64,
    /// Times the batch buffers were halved (or more) to keep the graph.
    pub batch_shrinks: u32,
    pub graph_runs: u64,
}

impl PipeStats {
    pub fn load_factor(&self) -> f64 {
        self.joints as f64 / self.table_slots.max(1) as f64
    }

    /// Submissions per batch of the render whose figures these are.
    pub fn submissions_per_batch(&self, stats: &RenderStats) -> f64 {
        stats.submissions as f64 / self.batches.max(1) as f64
    }

    /// The settings and graph figures, as (name, value) pairs.
    pub fn pairs(&self, stats: &RenderStats) -> Vec<(String, String)> {
        let p = &self.settings;
        let grid = match p.grid {
            Grid::Cells(n) => n.to_string(),
            Grid::PerVertex => "vertex".into(),
            Grid::Auto => format!("auto ({})", self.grid),
            Grid::Adaptive => "adaptive".into(),
        };
        let on_off = |b: bool| if b { "on" } else { "off" }.to_string();
        // The graph's bytes per record, where every batch went into it.
        let per_record = if self.graph_batches == self.batches && self.records > 0 {
            format!("{:.1}", self.graph_bytes as f64 / self.records as f64)
        } else {
            "-".into()
        };
        let pairs = [
            ("grid", grid),
            ("joint_normals", on_off(p.joint_normals)),
            ("gather", on_off(p.gather)),
            ("jitter", on_off(p.jitter)),
            ("camera_samples", self.camera_samples.to_string()),
            ("cell_pixels", if p.grid == Grid::Adaptive { format!("{:.3}", self.cell_pixels) } else { "-".into() }),
            ("cell_growth", if p.grid == Grid::Adaptive { p.cell_growth.to_string() } else { "-".into() }),
            ("short_segments", if p.short_segments > 0.0 { p.short_segments.to_string() } else { "off".into() }),
            ("memory_budget_bytes", p.memory.to_string()),
            ("joints", self.joints.to_string()),
            ("records", self.records.to_string()),
            ("edges", self.edges.to_string()),
            ("short_edges", self.short_edges.to_string()),
            ("table_slots", self.table_slots.to_string()),
            ("load_factor", format!("{:.3}", self.load_factor())),
            ("longest_probe", self.longest_probe.to_string()),
            ("longest_joint_run", self.longest_run.to_string()),
            ("paths_represented", format!("{:.4e}", self.paths)),
            ("paths_per_ray", format!("{:.3}", self.paths / stats.rays.max(1) as f64)),
            ("nonfinite_joint_values", self.nonfinite_joints.to_string()),
            ("graph", if p.whole_graph { "whole" } else { "batches" }.into()),
            ("batches", self.batches.to_string()),
            ("graph_batches", self.graph_batches.to_string()),
            ("graph_segment_bytes", self.graph_bytes.to_string()),
            ("graph_bytes_per_record", per_record),
            ("edges_per_record", format!("{:.3}", self.edges as f64 / self.records.max(1) as f64)),
            ("swept_one_by_one_because", self.batches_because.clone().unwrap_or_else(|| "-".into())),
            ("joint_runs_per_level", self.runs.to_string()),
            ("graph_runs", self.graph_runs.to_string()),
            ("graph_compactions", self.compactions.to_string()),
            ("graph_compaction_seconds", format!("{:.3}", self.compaction_seconds)),
            ("batch_shrinks", self.batch_shrinks.to_string()),
            ("paths_per_batch", self.paths_per_batch.to_string()),
            ("submissions_per_batch", format!("{:.2}", self.submissions_per_batch(stats))),
            ("table_growths", self.growths.to_string()),
            ("table_growths_under_the_graph", self.graph_growths.to_string()),
            ("batches_retraced", self.retraced.to_string()),
        ];
        pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }
}

/// Longest probe sequence before a table counts as full.
const MAX_PROBE: u32 = 4096;
/// The table grows when joints fill more than this share of it.
const MAX_LOAD: f64 = 0.5;
const SMALLEST_TABLE: u64 = 1 << 12;
/// Fewest paths a batch may hold before the budget counts as too small.
const MIN_BATCH_PATHS: u64 = 64;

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
    /// (`Progress`). Each batch is two submissions: trace and sort, then (unless
    /// the table filled, when the table grows and the batch is traced
    /// again) the sweeps and the resolve.
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        pipe: &PipeSettings,
        mut progress: impl FnMut(&Progress),
    ) -> Result<(Image, RenderStats)> {
        let kernels = &self.kernels;
        pipe.validate()?;
        let start = Instant::now();
        gpu.reset_peak_memory();
        let scene_bytes = gpu.peak_memory();
        let pixels = settings.width as u64 * settings.height as u64;
        let total_paths = pixels * settings.spp as u64;
        // Levels 0 ..= depth - 2; records at the vertices of segments 1 .. depth - 1.
        let levels = settings.depth - 1;
        let vertex_slots = levels.max(1);
        let per_vertex = pipe.grid == Grid::PerVertex;
        let short = pipe.short_segments > 0.0;
        let vertices = total_paths * (vertex_slots as u64 + 1);
        if per_vertex && total_paths > u32::MAX as u64 {
            bail!("--grid vertex numbers every path with 32 bits: lower --spp or the image size");
        }
        // The cube around the bounds, so that cells are cubes.
        let (lo, hi) = scene.bounds;
        let extent = (hi - lo).max_element().max(scene.scene_eps * 1e3);
        let grid_n = match pipe.grid {
            Grid::Cells(g) => g,
            Grid::PerVertex => 1,
            Grid::Auto => auto_grid(total_paths * levels.max(1) as u64, MAX_GRID),
            Grid::Adaptive => 0,
        };
        let cell_pixels = pipe.cell_pixels.unwrap_or_else(|| auto_cell_pixels(pixels, settings.spp));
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
        let mut graph = GraphParams {
            grid_lo: [lo.x, lo.y, lo.z, 0.0],
            grid_scale: (grid_n.max(1) as f64 / extent as f64) as f32,
            grid_n,
            normal_buckets: pipe.normal_buckets(),
            per_vertex: per_vertex as u32,
            vertex_slots,
            jitter: pipe.jitter as u32,
            seed: settings.seed,
            camera_samples: pipe.camera_samples_at(settings.depth),
            spp: settings.spp,
            gather: pipe.gather as u32,
            footprint: footprint as f32,
            growth: pipe.cell_growth,
            reference_footprint: reference_footprint as f32,
            short_segments: pipe.short_segments,
            halves: (settings.spp >= 2) as u32,
            ..GraphParams::default()
        };
        // Each half of the samples has joints of its own.
        let halves = 1 + graph.halves as u64;
        let joints_estimate = if per_vertex {
            vertices
        } else if pipe.grid == Grid::Adaptive {
            // First-vertex cells of cell_pixels^2 pixels, and three times as
            // many deeper (3.4 and 3.5 times on the Cornell box and the
            // suite's diffuse spheres at 16 spp).
            ((halves as f64 * 4.0 * pixels as f64 / (cell_pixels as f64).powi(2).max(1.0)) as u64 + 64).min(vertices)
        } else {
            // Cells that the surfaces cross: one per cell area, plus their edges.
            let cell = extent as f64 / grid_n as f64;
            let cells = scene.area / (cell * cell) + 0.5 * scene.perimeter / cell + 64.0;
            (halves * cells as u64).min(vertices)
        };
        // Within one binding, and within DEST_MASK (a sorted edge's
        // destination word holds slot + 1 below its flags).
        let table_limit = (gpu.info.max_storage_buffer_range / 16).min(DEST_MASK as u64 + 1);
        let slots = match pipe.initial_slots {
            Some(s) => (s.max(1) as u64).next_power_of_two(),
            None => ((joints_estimate as f64 / MAX_LOAD) as u64).next_power_of_two().clamp(SMALLEST_TABLE, table_limit),
        };
        // A render stopped by time or target takes its samples in steps
        // (stop.rs), the first of two: its batch buffers hold the largest
        // step so far, grown as steps grow, not the whole --spp (at
        // 128x128 and --spp 512, 392 MiB whose setup took 0.1 to 0.2 s).
        let stepped = settings.time.is_some() || settings.target_error.is_some();
        // One graph of every sample, unless asked otherwise; unless the
        // final gather or short segments would need the per-record arrays
        // that a segment does not keep; and unless the render stops on its
        // time or error, which it weighs on each step's image (sweeping
        // and resolving the whole graph again at every step took 60 spp in
        // 3.1 s where steps swept one by one took 78 and 86 in 2.3 s: 64x64,
        // --time 2, bench/results/lavapipe-llvmpipe-one-graph/).
        let mut whole = pipe.whole_graph;
        let why = if pipe.gather || short {
            Some("--gather and --short-segments read per-record arrays the graph does not keep")
        } else if stepped {
            Some("--time and --target-error weigh each step's image as the step ends")
        } else {
            None
        };
        if whole && why.is_some() {
            whole = false;
        }
        // Within the budget, and within the device's memory where it is smaller.
        let heap = gpu.info.device_local_heap;
        let budget = Budget {
            memory: if heap > 0 { pipe.memory.min(heap - heap / 8) } else { pipe.memory },
            fixed: scene_bytes,
            per_slot: Joints::bytes_per_slot(levels, if whole { 1 } else { levels }).into(),
            per_path: BatchBuffers::bytes_per_path(vertex_slots, short),
            paths_cap: (gpu.info.max_storage_buffer_range / (32 * vertex_slots as u64)).min(1 << 22),
            table_limit,
        };
        let mut ps = PipeStats {
            settings: pipe.clone(),
            grid: grid_n,
            cell_pixels,
            camera_samples: graph.camera_samples,
            batches_because: (pipe.whole_graph && !whole).then(|| why.map(String::from)).flatten(),
            ..PipeStats::default()
        };
        let record_slots = |paths: u64| paths * vertex_slots as u64;
        // A segment of `paths` paths at most: every record slot an edge, and
        // a run per record slot or table slot.
        let worst_segment =
            |paths: u64, slots: u64| segment_bytes(paths, record_slots(paths), record_slots(paths).min(slots));
        // What the graph's resolve allocates for its segments of at most
        // `paths` paths and `records` edges: films, and block sums (where
        // the batch's are shorter).
        let resolve_scratch =
            |paths: u64, records: u64| graph::FilmBuffers::bytes(paths) + graph::BlockSumBuffers::bytes(records);
        // Room for the graph beside the batch buffers: what its segments
        // hold and, while it is kept, the render's worst case, at most seven
        // eighths of what the table leaves (a batch is then no larger than
        // the next, whose sizes the graph's films and block sums follow);
        // none where one batch holds the whole render (a graph of one batch
        // keeps nothing).
        let reserve = |whole: bool, slots: u64, kept: u64| {
            let left = budget.memory.saturating_sub(budget.fixed + budget.per_slot.get() * slots);
            let one_batch = budget.batch_paths(slots, 0).is_ok_and(|p| p >= total_paths);
            if whole && !one_batch {
                kept.max(worst_segment(total_paths, slots).min(left / 8 * 7))
            } else {
                kept
            }
        };
        // Samples per batch that `paths` batch paths hold (within --batch).
        let rows_in = |paths: u64| {
            let rows = if paths >= pixels { (paths / pixels) as u32 } else { 1 };
            settings.batch.unwrap_or(rows).min(rows)
        };
        // The paths that batches use of buffers for `paths`: whole samples
        // of every pixel, or part of one (the rest would be memory the
        // graph can use).
        let used = |paths: u64| if paths >= pixels { rows_in(paths) as u64 * pixels } else { paths };
        let mut step_paths = if stepped { (2 * pixels).min(total_paths) } else { total_paths };
        let mut batch_paths = used(budget.batch_paths(slots, reserve(whole, slots, 0))?.min(step_paths));
        let mut batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots, short)?);
        let least_batch = (batch_paths / 64).max(MIN_BATCH_PATHS);
        let mut joints = Joints::new(gpu, slots, levels, if whole { 1 } else { levels })?;
        let mut params = tracing_params(scene, camera, settings);
        let mut sum = Accumulator::new(pixels)?;
        let mut bias_sum = Accumulator::new(pixels)?;
        // The path tracer's estimates of the graph's kept paths, summed as
        // they are traced (the bias film is their resolved estimates less these).
        let mut traced_sum = Accumulator::new(pixels)?;
        let mut stats = RenderStats::default();
        // The graph's segments, and the device bytes they hold.
        let mut segments: Vec<Segment> = Vec::new();
        let mut kept = 0u64;
        // The paths and edges traced into the graph.
        let (mut graph_paths, mut graph_edges) = (0u64, 0u64);
        // The largest segment's paths and edges.
        let (mut most_paths, mut most_edges) = (0u64, 0u64);
        // The samples of the last preview of the graph, and its GPU time.
        let previewed = std::cell::Cell::new(0u32);
        let preview_passes = std::cell::RefCell::new(crate::gpu::PassTimes::default());
        let sweep = GraphShape { scene, graph, levels, per_vertex, gather: pipe.gather, pixels };
        // Paths in sample-major order: path g is pixel g % pixels of sample
        // g / pixels. The stopper is asked at each whole sample how many
        // more it allows.
        let mut stop = Stopper::new(settings, start);
        let mut allowed = 0u32;
        let mut next = 0u64;
        loop {
            let (pixel, sample) = (next % pixels, (next / pixels) as u32);
            if pixel == 0 && sample == allowed {
                let error = || estimate(&sum, Some(&bias_sum), sample, settings.width);
                // A step as large as the budget allows, whatever the buffers hold now.
                let most =
                    rows_in(budget.batch_paths(joints.slots, reserve(whole, joints.slots, kept))?.min(total_paths));
                match stop.next(sample, most, error) {
                    Some(c) => allowed = sample + c,
                    None => break,
                }
                let wanted = (allowed - sample) as u64 * pixels;
                if wanted > step_paths {
                    step_paths = wanted.max(2 * step_paths).min(total_paths);
                    let grown =
                        used(budget.batch_paths(joints.slots, reserve(whole, joints.slots, kept))?.min(step_paths));
                    grow_batch(gpu, &mut batch, &mut batch_paths, grown, vertex_slots, short)?;
                }
            }
            let rows = rows_in(batch_paths);
            let (n, count) = if pixel == 0 && batch_paths >= pixels {
                (pixels as u32, rows.min(allowed - sample))
            } else {
                ((pixels - pixel).min(batch_paths) as u32, 1)
            };
            if ps.batches == 0 {
                ps.paths_per_batch = n * count;
            }
            params.pixel_offset = pixel as u32;
            params.pixel_count = n;
            params.sample_start = sample;
            params.sample_count = count;
            let paths = n * count;
            if whole {
                // Does the graph take this batch too? Its segment, and the
                // films and block sums of the graph's resolve, must fit
                // beside the table and the batch buffers; and, those freed
                // for a fallback, beside the staging of its sums' readback:
                // `over_for` is what a graph of `kept` bytes needs past the
                // budget for a next segment of `paths` paths beside batch
                // buffers for `buffers`.
                let over_for = |kept: u64, paths: u64, buffers: u64| {
                    let scratch = resolve_scratch(most_paths.max(paths), most_edges.max(record_slots(paths)));
                    let next = worst_segment(paths, joints.slots) + scratch;
                    // (no staging where the host reads the sums in place)
                    let staging = if joints.joint_d.is_mapped() { 0 } else { 16 * joints.slots };
                    let falling_back = staging + budget.per_path * MIN_BATCH_PATHS;
                    let table = budget.per_slot.get() * joints.slots;
                    let with_batch = (budget.per_path * buffers).max(falling_back);
                    (budget.fixed + kept + next + table + with_batch).saturating_sub(budget.memory)
                };
                let over = |kept: u64| over_for(kept, paths as u64, batch_paths);
                if over(kept) > 0 {
                    // Merging the graph's runs across its segments leaves
                    // about one a joint (compact.rs): done where that makes
                    // room, and frees a sixteenth of the graph at least (each
                    // merge reads the whole graph back).
                    let runs: u64 = segments.iter().map(|s| s.runs as u64).sum();
                    let edges: u64 = segments.iter().map(|s| s.records as u64).sum();
                    let slice = most_edges.max(SWEEP_BLOCK as u64);
                    let mut frees = segment_bytes(0, 0, runs.saturating_sub(ps.joints + edges.div_ceil(slice)));
                    if frees >= over(kept).max(kept / 16) {
                        kept = merge_runs(gpu, &mut segments, joints.slots, slice as u32, &mut ps)?;
                        frees = 0;
                    }
                    // Smaller batches, down to a 64th of the first: the
                    // largest halving with which the graph goes on (the rest
                    // of the render then takes more, smaller segments), where
                    // the rest's edges, at the graph's edges per path so far,
                    // would fit beside the graph with its runs merged (else
                    // many small batches would only put the fallback off).
                    let rest = total_paths - next;
                    let rest_edges = (graph_edges as f64 / graph_paths.max(1) as f64 * rest as f64) as u64;
                    let merged = kept - frees.min(kept);
                    let may_finish =
                        over_for(merged + segment_bytes(rest, rest_edges, 0), least_batch, least_batch) == 0;
                    if over(kept) > 0 && may_finish {
                        let mut smaller = used(batch_paths / 2);
                        while smaller >= least_batch && over_for(kept, smaller, smaller) > 0 {
                            smaller = used(smaller / 2);
                        }
                        if smaller >= least_batch {
                            drop(batch.take());
                            batch_paths = smaller;
                            batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots, short)?);
                            ps.batch_shrinks += 1;
                            continue;
                        }
                        // Batches as small as they go: merged runs, however
                        // few, are the last resort before the fallback (the
                        // estimate of what a merge frees errs low, so this is
                        // not repeated for nothing).
                        if frees >= over(kept) {
                            kept = merge_runs(gpu, &mut segments, joints.slots, slice as u32, &mut ps)?;
                            continue;
                        }
                    }
                }
                if over(kept) > 0 {
                    // The batches from here on add to every level's sums:
                    // the graph's are read back level by level as it is
                    // swept (the joints hold one level's), and once its
                    // segments are freed, given to the joints' every level.
                    drop(batch.take());
                    let graph_batches = segments.iter().filter(|s| s.paths > 0).count();
                    let small = BatchBuffers::new(gpu, MIN_BATCH_PATHS, vertex_slots, short)?;
                    let mut level_sums = Vec::new();
                    let g = self.resolve_graph(
                        gpu,
                        &sweep,
                        &small,
                        (&joints, &segments),
                        &mut stats,
                        Some(&mut level_sums),
                    )?;
                    drop(small);
                    segments.clear();
                    joints.sum_every_level(gpu, levels)?;
                    for (d, (s, p)) in level_sums.iter().enumerate() {
                        gpu.upload(&joints.joint_s[d], s)?;
                        gpu.upload(&joints.joint_p[d], p)?;
                    }
                    budget.per_slot.set(Joints::bytes_per_slot(levels, levels));
                    (sum, bias_sum) = (g.sum, g.bias_sum);
                    bias_sum.subtract(&traced_sum);
                    (ps.paths, ps.nonfinite_joints) = (g.paths, g.nonfinite);
                    ps.batches_because = Some(format!(
                        "the graph of {} batches ({} MiB) and the next would pass --memory {} MiB",
                        graph_batches,
                        kept >> 20,
                        budget.memory >> 20
                    ));
                    kept = 0;
                    whole = false;
                    // The next batches may take what the graph held.
                    batch_paths = used(budget.batch_paths(joints.slots, 0)?.min(step_paths));
                    batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots, short)?);
                }
            }
            let b = batch.as_ref().expect("batch buffers between growths");
            set_table(&mut graph, joints.slots);
            let trace = TraceJob {
                scene,
                params: &params,
                graph: bytemuck::bytes_of(&graph),
                paths,
                record_slots: record_slots(paths as u64),
            };
            let mut sorted = 0;
            let times = gpu.record(|r| {
                sorted = passes::record_trace_and_sort(r, kernels, b, &joints, &trace)?;
                Ok(())
            })?;
            stats.passes.merge(&times);
            let status: Vec<u32> = gpu.download_as(&b.status)?;
            let counter = |i: u32| status[i as usize];
            ps.joints += counter(STATUS_JOINTS) as u64;
            ps.longest_probe = ps.longest_probe.max(counter(STATUS_LONGEST_PROBE));
            let full = counter(STATUS_TABLE_FULL) > 0;
            if !full {
                ps.records += counter(STATUS_RECORDS) as u64;
                ps.edges += counter(STATUS_EDGES) as u64;
                ps.short_edges += counter(STATUS_SHORT_EDGES) as u64;
                ps.longest_run = ps.longest_run.max(counter(STATUS_LONGEST_RUN));
                ps.runs += counter(STATUS_RUNS) as u64;
                let counts = (counter(STATUS_RECORDS), counter(STATUS_RUNS), counter(STATUS_LONGEST_RUN));
                let view = graph::batch_view(b, &joints, &params, paths, counts, sorted);
                // A graph of one batch is swept and resolved from the batch's
                // own buffers, as a batch on its own is (nothing to keep).
                let alone = whole && segments.is_empty() && next + paths as u64 == total_paths;
                if whole && !alone {
                    // Level 0, and the batch's edges counted per chunk;
                    // then the segment keeps the edges alone.
                    let chunks = counts.0.div_ceil(SWEEP_BLOCK) as usize;
                    let offsets = gpu.readback_buffer(8 * (chunks as u64 + 1), "the kept edges' offsets")?;
                    let recorded = gpu.record(|r| {
                        passes::record_first_level(r, kernels, b, &joints, &view)?;
                        passes::record_edge_counts(r, kernels, b, &view, &offsets)
                    });
                    stats.passes.merge(&recorded?);
                    let mut words: Vec<[u32; 2]> = gpu.download_as(&offsets)?;
                    let (mut edges, mut runs) = (0u32, 0u32);
                    for w in &mut words[..chunks] {
                        (*w, edges, runs) = ([edges, runs], edges + w[0], runs + w[1]);
                    }
                    words[chunks] = [edges, runs];
                    if edges != counter(STATUS_EDGES) || runs != counts.1 {
                        bail!(
                            "internal error: a batch's sorted order holds {edges} edges and {runs} runs, its trace made {} and {}",
                            counter(STATUS_EDGES),
                            counts.1
                        );
                    }
                    gpu.upload(&offsets, bytemuck::cast_slice(&words[..=chunks]))?;
                    let seg = Segment::new(gpu, params, paths, edges, counts.1, counts.2)?;
                    let recorded = gpu.record(|r| passes::record_keep(r, kernels, b, &joints, &view, &offsets, &seg));
                    stats.passes.merge(&recorded?);
                    let rows = (params.sample_start, params.sample_count);
                    traced_sum.add(&gpu.download_as(&b.path_film)?, params.pixel_offset as u64, n, rows, &mut stats)?;
                    kept += seg.bytes();
                    (most_paths, most_edges) = (most_paths.max(paths as u64), most_edges.max(edges as u64));
                    ps.graph_bytes = ps.graph_bytes.max(kept);
                    ps.graph_batches += 1;
                    (graph_paths, graph_edges) = (graph_paths + paths as u64, graph_edges + edges as u64);
                    segments.push(seg);
                } else {
                    let recorded = gpu.record(|r| {
                        passes::record_first_level(r, kernels, b, &joints, &view)?;
                        let one = passes::Sweep {
                            segments: &[view],
                            sums: b.block_sums(),
                            reset: false,
                            levels: 0..levels.max(1),
                        };
                        passes::record_sweeps(r, kernels, b, &joints, &one, &sweep)?;
                        passes::record_resolve(r, kernels, b, &joints, &sweep, &view, &b.films())
                    });
                    stats.passes.merge(&recorded?);
                    ps.nonfinite_joints += gpu.download_as::<u32>(&b.status)?[STATUS_NONFINITE_JOINTS as usize] as u64;
                    ps.paths += add_films(gpu, &b.films(), &view, (&mut sum, &mut bias_sum), &mut stats)?;
                    if alone {
                        ps.graph_batches = 1;
                        whole = false;
                    }
                }
                ps.batches += 1;
                next += paths as u64;
                if next.is_multiple_of(pixels) {
                    let done = (next / pixels) as u32;
                    // The graph so far, swept and resolved only if the image
                    // is asked for and the samples have doubled since the
                    // last (its GPU time counted, its rays not: the final
                    // resolve counts them).
                    let image = || {
                        if !whole {
                            return Some(sum.image(settings.width, settings.height, done));
                        }
                        if done < 2 * previewed.get() {
                            return None;
                        }
                        previewed.set(done);
                        let mut scratch = RenderStats::default();
                        let g = self.resolve_graph(gpu, &sweep, b, (&joints, &segments), &mut scratch, None);
                        preview_passes.borrow_mut().merge(&scratch.passes);
                        g.ok().map(|g| g.sum.image(settings.width, settings.height, done))
                    };
                    progress(&Progress { spp: done, rays: stats.rays, image: &image });
                    stats.passes.merge(&preview_passes.take());
                }
            } else {
                ps.retraced += 1;
            }
            if full || ps.joints as f64 > MAX_LOAD * joints.slots as f64 {
                // Grow with the batch buffers dropped, then size them to what is left.
                let slots = budget.grown(joints.slots, ps.joints, kept)?;
                drop(batch.take());
                stats.passes.merge(&joints.grow(gpu, kernels, slots, levels, &segments)?);
                ps.growths += 1;
                ps.graph_growths += !segments.is_empty() as u32;
                batch_paths = used(budget.batch_paths(slots, reserve(whole, slots, kept))?.min(step_paths));
                batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots, short)?);
            }
        }
        if whole {
            ps.graph_runs = segments.iter().map(|s| s.runs as u64).sum();
            let b = batch.as_ref().expect("batch buffers between growths");
            let g = self.resolve_graph(gpu, &sweep, b, (&joints, &segments), &mut stats, None)?;
            (sum, bias_sum) = (g.sum, g.bias_sum);
            bias_sum.subtract(&traced_sum);
            (ps.paths, ps.nonfinite_joints) = (g.paths, g.nonfinite);
        }
        ps.table_slots = joints.slots;
        let done = (next / pixels) as u32;
        stats.seconds = start.elapsed().as_secs_f64();
        stats.peak_memory = gpu.peak_memory();
        stats.spp = done;
        stats.stopped = stop.reason;
        stats.estimate = estimate(&sum, Some(&bias_sum), done, settings.width);
        stats.method = MethodStats::Pipe(Box::new(ps));
        Ok((sum.image(settings.width, settings.height, done), stats))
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

/// Merges the graph's runs across its segments (`graph::compact`), counted
/// and timed in `ps`; returns the graph's device bytes after.
fn merge_runs(gpu: &Gpu, segments: &mut Vec<Segment>, slots: u64, slice: u32, ps: &mut PipeStats) -> Result<u64> {
    let merging = Instant::now();
    let kept = graph::compact(gpu, segments, slots, slice)?;
    ps.compactions += 1;
    ps.compaction_seconds += merging.elapsed().as_secs_f64();
    Ok(kept)
}

/// Batch buffers for `paths` paths in place of smaller ones.
fn grow_batch(
    gpu: &Gpu,
    batch: &mut Option<BatchBuffers>,
    batch_paths: &mut u64,
    paths: u64,
    vertex_slots: u32,
    short: bool,
) -> Result<()> {
    if paths > *batch_paths {
        drop(batch.take());
        *batch_paths = paths;
        *batch = Some(BatchBuffers::new(gpu, paths, vertex_slots, short)?);
    }
    Ok(())
}

/// The table's size in the graph parameters (the trace inserts into it,
/// the resolve looks camera samples' joints up in it).
fn set_table(graph: &mut GraphParams, slots: u64) {
    graph.table_mask = (slots - 1) as u32;
    graph.max_probe = MAX_PROBE.min(slots as u32);
    graph.invalid_key = slots as u32;
}
