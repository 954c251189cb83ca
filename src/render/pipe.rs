//! Pipe casting (Ricks 2010, chapters 4 and 5): the path tracer's paths,
//! recorded at joints of a spatial hash and reused through depth-ordered
//! sweeps. docs/pipe-casting.md gives the estimator; the kernels are
//! `pipe_trace.wgsl` (graph building), `radix_sort.wgsl` (records grouped
//! by joint), `pipe_sweep.wgsl` (sweeps and resolve) and `pipe_hash.wgsl`
//! (table growth).
//!
//! A render is a sequence of batches of camera samples, each as large as the
//! memory budget and the device's binding limits allow. Joints persist
//! across batches (their record counts, sums of D, and per level the sums of
//! T L(dest) with the values of the batch that recorded them); each batch
//! inserts, sorts, sweeps every level and resolves its own samples. So the
//! first batches see noisier joint values than the last (a lag that fades as
//! batches accumulate); one batch means none.

use super::film::{Accumulator, Params};
use super::gpu_scene::GpuScene;
use super::{RenderSettings, RenderStats};
use crate::gpu::shader::{compile, KernelSource};
use crate::gpu::{Buffer, Gpu, Kernel};
use crate::image::Image;
use crate::scene::Camera;
use anyhow::{bail, Result};
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

/// How vertices map to joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    /// Cells per axis of the cube around the scene's bounds.
    Cells(u32),
    /// Every vertex a joint of its own: no sharing, the path tracer's image.
    PerVertex,
    /// Cells per axis chosen from the render's size (`auto_grid`).
    Auto,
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

/// The thesis's joint grid: 256 cells per axis.
pub const DEFAULT_GRID: u32 = 256;
/// Default device-memory budget.
pub const DEFAULT_MEMORY: u64 = 1 << 30;

#[derive(Clone, Debug)]
pub struct PipeSettings {
    pub grid: Grid,
    /// Split cells by the normal's dominant axis and sign (6 joints a cell).
    pub joint_normals: bool,
    /// Resolve pixels from their first vertex's own record (final gather).
    pub gather: bool,
    /// Device memory the render may use, scene included.
    pub memory: u64,
    /// Table slots to start from (rounded up to a power of two); None sizes
    /// the table from the scene's surface.
    pub initial_slots: Option<u32>,
}

impl Default for PipeSettings {
    fn default() -> PipeSettings {
        PipeSettings {
            grid: Grid::Cells(DEFAULT_GRID),
            joint_normals: true,
            gather: false,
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

    /// The finest grid 32-bit joint keys address: 1 + cells^3 * buckets < 2^32.
    pub fn max_grid(&self) -> u32 {
        let cells = (u32::MAX - 1) as f64 / self.normal_buckets() as f64;
        let mut g = cells.cbrt() as u64;
        while (g + 1).pow(3) * (self.normal_buckets() as u64) < u32::MAX as u64 {
            g += 1;
        }
        while g.pow(3) * (self.normal_buckets() as u64) >= u32::MAX as u64 {
            g -= 1;
        }
        g as u32
    }

    pub fn validate(&self) -> Result<()> {
        if let Grid::Cells(g) = self.grid {
            let max = self.max_grid();
            if g == 0 || g > max {
                bail!(
                    "--grid {g} is out of range: joint keys are 32 bits, which address 1 to {max} cells per axis{}",
                    if self.joint_normals { " with --joint-normals on" } else { "" }
                );
            }
        }
        if self.memory < 16 << 20 {
            bail!("--memory {} is too small: pipe casting needs at least 16 MiB", self.memory);
        }
        Ok(())
    }
}

/// Figures of a pipe-casting render (`--stats`, EXR metadata).
#[derive(Clone, Debug, Default)]
pub struct PipeStats {
    pub joints: u64,
    /// Vertex records (diffuse vertices) and the edges among them.
    pub records: u64,
    pub edges: u64,
    pub table_slots: u64,
    pub longest_probe: u32,
    /// Most records of one joint in one batch.
    pub longest_run: u32,
    /// The grid used (cells per axis; 1 for one joint per vertex).
    pub grid: u32,
    /// Light paths the pixel estimates average over (the thesis's paths
    /// represented by the graph), to compare with the rays cast.
    pub paths: f64,
    pub batches: u32,
    pub paths_per_batch: u32,
    /// Joint values that overflowed to a non-finite number (dropped, counted).
    pub nonfinite_joints: u64,
    /// Batches traced again after the table filled, and table growths.
    pub retraced: u32,
    pub growths: u32,
    pub dispatches: u32,
    /// GPU seconds per pass.
    pub trace_seconds: f64,
    pub sort_seconds: f64,
    pub sweep_seconds: f64,
    pub resolve_seconds: f64,
}

impl PipeStats {
    pub fn load_factor(&self) -> f64 {
        self.joints as f64 / self.table_slots.max(1) as f64
    }
}

/// `GraphParams` of pipe_trace.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GraphParams {
    grid_lo: [f32; 4],
    grid_scale: f32,
    grid_n: u32,
    normal_buckets: u32,
    per_vertex: u32,
    table_mask: u32,
    max_probe: u32,
    vertex_slots: u32,
    invalid_key: u32,
}

/// `SortParams` of radix_sort.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Default)]
struct SortParams {
    count: u32,
    shift: u32,
    chunks: u32,
    first: u32,
    hist_len: u32,
    blocks: u32,
    invalid_key: u32,
}

/// `SweepParams` of pipe_sweep.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Default)]
struct SweepParams {
    count: u32,
    pass_start: u32,
    pass_len: u32,
    level: u32,
    gather: u32,
    vertex_slots: u32,
    partial_is_known: u32,
    records: u32,
}

/// `HashParams` of pipe_hash.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct HashParams {
    count: u32,
    mask: u32,
    max_probe: u32,
}

/// Indices of the status counters (lib/graph.wgsl).
const STATUS_TABLE_FULL: usize = 0;
const STATUS_LONGEST_PROBE: usize = 1;
const STATUS_LONGEST_RUN: usize = 2;
const STATUS_JOINTS: usize = 3;
const STATUS_RECORDS: usize = 4;
const STATUS_EDGES: usize = 5;
const STATUS_NONFINITE_JOINTS: usize = 6;
const STATUS_WORDS: u64 = 8;

/// Records per chunk of the radix sort (radix_sort.wgsl's CHUNK).
const SORT_CHUNK: u64 = 1024;
/// Sorted records per chunk of the sweeps' TERMS step (pipe_sweep.wgsl).
const SWEEP_CHUNK: u32 = 32;
/// Chunks of one joint's records that one FOLD invocation adds per pass.
const PASS_LEN: u32 = 8192;
/// Longest probe sequence before a table counts as full.
const MAX_PROBE: u32 = 4096;
/// The table grows when joints fill more than this share of it.
const MAX_LOAD: f64 = 0.5;
const SMALLEST_TABLE: u64 = 1 << 12;
/// Fewest paths a batch may hold before the budget counts as too small.
const MIN_BATCH_PATHS: u64 = 64;

/// The kernels, one per `STEP` of each multi-step source.
struct Kernels {
    trace: Kernel,
    sort: Vec<Kernel>,
    sweep: Vec<Kernel>,
    hash: Vec<Kernel>,
}

impl Kernels {
    fn new(gpu: &Gpu, scene: &GpuScene) -> Result<Kernels> {
        let steps = |source: KernelSource, name: &str, bindings: u32, push: usize| -> Result<Vec<Kernel>> {
            (0..source.steps())
                .map(|step| {
                    let spirv = compile(source, &[("STEP", step as f64)])?;
                    gpu.kernel(&format!("{name} step {step}"), &spirv, bindings, push as u32)
                })
                .collect()
        };
        let spirv = compile(KernelSource::PipeTrace, &scene.features.overrides())?;
        Ok(Kernels {
            trace: gpu.kernel("pipe_trace", &spirv, 14, std::mem::size_of::<Params>() as u32)?,
            sort: steps(KernelSource::RadixSort, "radix_sort", 7, std::mem::size_of::<SortParams>())?,
            sweep: steps(KernelSource::PipeSweep, "pipe_sweep", 16, std::mem::size_of::<SweepParams>())?,
            hash: steps(KernelSource::PipeHash, "pipe_hash", 8, std::mem::size_of::<HashParams>())?,
        })
    }
}

/// The joints: the hash table and, per slot, what persists across batches
/// (N_j and the sum of D; per level d >= 1 the sum S_d) and what each batch
/// recomputes (two levels of values, the batch's record ranges).
struct Joints {
    slots: u64,
    table: Buffer,
    d: Buffer,
    s: Vec<Buffer>,
    /// Per level d >= 1, the sum of the paths represented beyond each joint.
    p: Vec<Buffer>,
    l: [Buffer; 2],
    ranges: Buffer,
}

impl Joints {
    /// Device bytes per slot for `levels` levels.
    fn bytes_per_slot(levels: u32) -> u64 {
        4 + 16 + 20 * levels.saturating_sub(1) as u64 + 32 + 8
    }

    fn new(gpu: &Gpu, slots: u64, levels: u32) -> Result<Joints> {
        let vec4s = |what: &str| gpu.buffer(slots * 16, what);
        Ok(Joints {
            slots,
            table: gpu.buffer(slots * 4, "the joint table")?,
            d: vec4s("the joints' sums")?,
            s: (1..levels).map(|_| vec4s("the joints' per-level sums")).collect::<Result<_>>()?,
            p: (1..levels).map(|_| gpu.buffer(slots * 4, "the joints' path counts")).collect::<Result<_>>()?,
            l: [vec4s("the joint values")?, vec4s("the joint values")?],
            ranges: gpu.buffer(slots * 8, "the joints' record ranges")?,
        })
    }

    /// Rehashes every key into a table of `slots` slots and moves each
    /// joint's persistent sums along.
    fn grow(&mut self, gpu: &Gpu, kernels: &Kernels, slots: u64, levels: u32) -> Result<f64> {
        let mut next = Joints::new(gpu, slots, levels)?;
        let map = gpu.buffer(self.slots * 4, "the table's rehash map")?;
        let status = gpu.readback_buffer(STATUS_WORDS * 4, "the pipe-casting counters")?;
        let params = HashParams { count: self.slots as u32, mask: (slots - 1) as u32, max_probe: MAX_PROBE };
        let push = bytemuck::bytes_of(&params);
        let n = self.slots as u32;
        let u = &self.ranges;
        let mut seconds =
            gpu.dispatch(&kernels.hash[0], &[&self.table, &next.table, &map, &status, u, u, u, u], push, n)?;
        if gpu.download_as::<u32>(&status)?[STATUS_TABLE_FULL] > 0 {
            bail!("internal error: a joint table of {slots} slots could not take {} slots' keys", self.slots);
        }
        let vec4s = std::iter::once((&self.d, &next.d)).chain(self.s.iter().zip(&next.s));
        for (from, to) in vec4s {
            let bindings = [&self.table, &next.table, &map, &status, from, to, u, &next.ranges];
            seconds += gpu.dispatch(&kernels.hash[1], &bindings, push, n)?;
        }
        for (from, to) in self.p.iter().zip(&next.p) {
            let bindings = [&self.table, &next.table, &map, &status, u, &next.ranges, from, to];
            seconds += gpu.dispatch(&kernels.hash[2], &bindings, push, n)?;
        }
        std::mem::swap(self, &mut next);
        Ok(seconds)
    }
}

/// What inserting a list of keys into an empty table left (`insert_keys`).
pub struct Insertion {
    /// The slot of each key (`NO_SLOT` for key 0 or a full table).
    pub slots: Vec<u32>,
    /// The table afterwards (0 = empty).
    pub table: Vec<u32>,
    /// Keys that found no slot, distinct keys inserted, longest probe.
    pub full: u32,
    pub inserted: u32,
    pub longest_probe: u32,
}

/// A slot index that is no slot (lib/hash.wgsl).
pub const NO_SLOT: u32 = u32::MAX;

/// Inserts `keys` (0 = none) into an empty joint table of `slots` slots (a
/// power of two) with the renderer's hash kernel, all keys at once: the
/// tests' view of the table under contention.
pub fn insert_keys(gpu: &Gpu, keys: &[u32], slots: u32) -> Result<Insertion> {
    if !slots.is_power_of_two() {
        bail!("a joint table has a power-of-two size, not {slots}");
    }
    let spirv = compile(KernelSource::PipeHash, &[("STEP", 0.0)])?;
    let kernel = gpu.kernel("pipe_hash insert", &spirv, 8, std::mem::size_of::<HashParams>() as u32)?;
    let input = gpu.buffer_with(keys, "the keys")?;
    let table = gpu.buffer(slots as u64 * 4, "the joint table")?;
    let out = gpu.readback_buffer(keys.len() as u64 * 4, "the slots")?;
    let status = gpu.readback_buffer(STATUS_WORDS * 4, "the pipe-casting counters")?;
    let unused = gpu.buffer(16, "an unused binding")?;
    let params = HashParams { count: keys.len() as u32, mask: slots - 1, max_probe: MAX_PROBE.min(slots) };
    let u = &unused;
    gpu.dispatch(&kernel, &[&input, &table, &out, &status, u, u, u, u], bytemuck::bytes_of(&params), params.count)?;
    let s: Vec<u32> = gpu.download_as(&status)?;
    let mut slots_out: Vec<u32> = gpu.download_as(&out)?;
    slots_out.truncate(keys.len());
    Ok(Insertion {
        slots: slots_out,
        table: gpu.download_as(&table)?,
        full: s[STATUS_TABLE_FULL],
        inserted: s[STATUS_JOINTS],
        longest_probe: s[STATUS_LONGEST_PROBE],
    })
}

/// The buffers of one batch of paths.
struct BatchBuffers {
    graph: Buffer,
    status: Buffer,
    pixel_records: Buffer,
    vertex_records: Buffer,
    keys: [Buffer; 2],
    vals: [Buffer; 2],
    hist: Buffer,
    partials: Buffer,
    /// The sweeps' per-run partial sums.
    run_sums: Buffer,
    run_unknown: Buffer,
    sorted_edges: Buffer,
    film: Buffer,
    represented: Buffer,
    unused: Buffer,
}

impl BatchBuffers {
    /// Device bytes per path with `slots` vertex records each.
    fn bytes_per_path(slots: u32) -> u64 {
        32 + 16 + 4 + slots as u64 * (32 + 16 + 20 + 16 + 256 * 4 / SORT_CHUNK)
    }

    fn new(gpu: &Gpu, paths: u64, slots: u32) -> Result<BatchBuffers> {
        let records = paths * slots as u64;
        let chunks = records.div_ceil(SORT_CHUNK);
        let u32s = |n: u64, what: &str| gpu.buffer(n * 4, what);
        Ok(BatchBuffers {
            graph: gpu.buffer(std::mem::size_of::<GraphParams>() as u64, "the graph parameters")?,
            status: gpu.readback_buffer(STATUS_WORDS * 4, "the pipe-casting counters")?,
            pixel_records: gpu.buffer(paths * 32, "the pixel records")?,
            vertex_records: gpu.buffer(records * 32, "the vertex records")?,
            keys: [u32s(records, "the records' joints")?, u32s(records, "the records' joints")?],
            vals: [u32s(records, "the sorted records")?, u32s(records, "the sorted records")?],
            hist: u32s(256 * chunks, "the sort histograms")?,
            partials: u32s(chunks, "the sort scan")?,
            run_sums: gpu.buffer(records * 16, "the sweeps' partial sums")?,
            run_unknown: u32s(records, "the sweeps' partial counts")?,
            sorted_edges: gpu.buffer(records * 16, "the sorted edges")?,
            film: gpu.readback_buffer(paths * 16, "the film")?,
            represented: gpu.readback_buffer(paths * 4, "the path counts")?,
            unused: gpu.buffer(16, "an unused binding")?,
        })
    }
}

/// Renders `settings.spp` samples per pixel with pipe casting. `progress` is
/// called after each batch with the samples per pixel done and rays traced.
pub fn render(
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    pipe: &PipeSettings,
    progress: impl FnMut(u32, u64),
) -> Result<(Image, RenderStats)> {
    super::with_compile(|| PipeCaster::new(gpu, scene), |c| c.render(gpu, scene, camera, settings, pipe, progress))
}

/// Pipe casting's kernels, compiled for one scene, for any number of renders.
pub struct PipeCaster {
    kernels: Kernels,
}

impl PipeCaster {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<PipeCaster> {
        Ok(PipeCaster { kernels: Kernels::new(gpu, scene)? })
    }

    /// As `render`, without compiling.
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        pipe: &PipeSettings,
        progress: impl FnMut(u32, u64),
    ) -> Result<(Image, RenderStats)> {
        render_with(&self.kernels, gpu, scene, camera, settings, pipe, progress)
    }
}

fn render_with(
    kernels: &Kernels,
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    pipe: &PipeSettings,
    mut progress: impl FnMut(u32, u64),
) -> Result<(Image, RenderStats)> {
    settings.validate()?;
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
    let vertices = total_paths * (vertex_slots as u64 + 1);
    if per_vertex && vertices >= u32::MAX as u64 {
        bail!("--grid vertex numbers every path vertex with a 32-bit key: lower --spp, --depth or the image size");
    }
    // The cube around the bounds, so that cells are cubes.
    let (lo, hi) = scene.bounds;
    let extent = (hi - lo).max_element().max(scene.scene_eps * 1e3);
    let grid_n = match pipe.grid {
        Grid::Cells(g) => g,
        Grid::PerVertex => 1,
        Grid::Auto => auto_grid(total_paths * levels.max(1) as u64, pipe.max_grid()),
    };
    let mut graph = GraphParams {
        grid_lo: [lo.x, lo.y, lo.z, 0.0],
        grid_scale: (grid_n as f64 / extent as f64) as f32,
        grid_n,
        normal_buckets: pipe.normal_buckets(),
        per_vertex: per_vertex as u32,
        table_mask: 0,
        max_probe: 0,
        vertex_slots,
        invalid_key: 0,
    };
    let estimate = if per_vertex {
        vertices
    } else {
        // Cells that the surfaces cross: one per cell area, plus their edges.
        let cell = extent as f64 / grid_n as f64;
        let cells = scene.area / (cell * cell) + 0.5 * scene.perimeter / cell + 64.0;
        (cells as u64).min(vertices)
    };
    let table_limit = gpu.info.max_storage_buffer_range / 16;
    let slots = match pipe.initial_slots {
        Some(s) => (s.max(1) as u64).next_power_of_two(),
        None => ((estimate as f64 / MAX_LOAD) as u64).next_power_of_two().clamp(SMALLEST_TABLE, table_limit),
    };
    // Within the budget, and within the device's memory where it is smaller.
    let heap = gpu.info.device_local_heap;
    let budget = Budget {
        memory: if heap > 0 { pipe.memory.min(heap - heap / 8) } else { pipe.memory },
        fixed: scene_bytes,
        per_slot: Joints::bytes_per_slot(levels),
        per_path: BatchBuffers::bytes_per_path(vertex_slots),
        paths_cap: (gpu.info.max_storage_buffer_range / (32 * vertex_slots as u64)).min(1 << 22),
        table_limit,
    };
    let mut batch_paths = budget.batch_paths(slots)?.min(total_paths);
    let mut batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots)?);
    let mut joints = Joints::new(gpu, slots, levels)?;
    let mut params = Params::new(scene, camera, settings);
    let mut sum = Accumulator::new(pixels)?;
    let mut stats = RenderStats::default();
    let mut ps = PipeStats::default();
    // Paths in sample-major order: path g is pixel g % pixels of sample g / pixels.
    let mut next = 0u64;
    while next < total_paths {
        let (pixel, sample) = (next % pixels, (next / pixels) as u32);
        let (n, count) = if pixel == 0 && batch_paths >= pixels {
            let rows = (batch_paths / pixels) as u32;
            (pixels as u32, settings.batch.unwrap_or(rows).min(rows).min(settings.spp - sample))
        } else {
            ((pixels - pixel).min(batch_paths) as u32, 1)
        };
        if ps.batches == 0 {
            (stats.tile_pixels, stats.samples_per_dispatch) = (n, count);
            ps.paths_per_batch = n * count;
        }
        params.pixel_offset = pixel as u32;
        params.pixel_count = n;
        params.sample_start = sample;
        params.sample_count = count;
        let paths = n * count;
        let b = batch.as_ref().expect("batch buffers between growths");
        graph.table_mask = (joints.slots - 1) as u32;
        graph.max_probe = MAX_PROBE.min(joints.slots as u32);
        graph.invalid_key = joints.slots as u32;
        gpu.upload(&b.graph, bytemuck::bytes_of(&graph))?;
        gpu.zero(&b.status)?;
        let [b0, b1, b2, b3, b4, b5, b6, b7] = &scene.buffers;
        let bindings = [
            b0,
            b1,
            b2,
            b3,
            b4,
            b5,
            b6,
            b7,
            &b.pixel_records,
            &b.vertex_records,
            &b.keys[0],
            &joints.table,
            &b.status,
            &b.graph,
        ];
        ps.trace_seconds += gpu.dispatch(&kernels.trace, &bindings, bytemuck::bytes_of(&params), paths)?;
        ps.dispatches += 1;
        let status: Vec<u32> = gpu.download_as(&b.status)?;
        ps.joints += status[STATUS_JOINTS] as u64;
        ps.longest_probe = ps.longest_probe.max(status[STATUS_LONGEST_PROBE]);
        let full = status[STATUS_TABLE_FULL] > 0;
        if !full {
            ps.records += status[STATUS_RECORDS] as u64;
            ps.edges += status[STATUS_EDGES] as u64;
            let records = paths as u64 * vertex_slots as u64;
            let sorted = sort_records(gpu, kernels, b, &joints, records, &mut ps)?;
            let job = SweepJob {
                sorted,
                records: status[STATUS_RECORDS],
                levels,
                paths,
                vertex_slots,
                gather: pipe.gather,
                per_vertex,
            };
            sweep(gpu, kernels, b, &joints, &job, &mut ps)?;
            ps.nonfinite_joints += gpu.download_as::<u32>(&b.status)?[STATUS_NONFINITE_JOINTS] as u64;
            sum.add(&gpu.download_as(&b.film)?, pixel, n, count, &mut stats)?;
            let represented: Vec<f32> = gpu.download_as(&b.represented)?;
            ps.paths += represented[..paths as usize].iter().map(|&p| p as f64).sum::<f64>();
            ps.batches += 1;
            next += paths as u64;
            if next.is_multiple_of(pixels) {
                progress((next / pixels) as u32, stats.rays);
            }
        } else {
            ps.retraced += 1;
        }
        if full || ps.joints as f64 > MAX_LOAD * joints.slots as f64 {
            // Grow with the batch buffers dropped, then size them to what is left.
            let slots = budget.grown(joints.slots, ps.joints)?;
            drop(batch.take());
            ps.sort_seconds += joints.grow(gpu, kernels, slots, levels)?;
            ps.growths += 1;
            batch_paths = budget.batch_paths(slots)?.min(total_paths);
            batch = Some(BatchBuffers::new(gpu, batch_paths, vertex_slots)?);
        }
    }
    ps.table_slots = joints.slots;
    ps.grid = grid_n;
    stats.dispatches = ps.dispatches;
    stats.gpu_seconds = ps.trace_seconds + ps.sort_seconds + ps.sweep_seconds + ps.resolve_seconds;
    stats.seconds = start.elapsed().as_secs_f64();
    stats.peak_memory = gpu.peak_memory();
    stats.pipe = Some(ps);
    Ok((sum.image(settings.width, settings.height, settings.spp), stats))
}

/// How the memory budget splits between the joints and a batch of paths.
struct Budget {
    memory: u64,
    /// The scene's buffers.
    fixed: u64,
    per_slot: u64,
    per_path: u64,
    /// Most paths a batch's arrays fit in one binding each.
    paths_cap: u64,
    table_limit: u64,
}

impl Budget {
    /// Paths per batch beside a table of `slots` slots.
    fn batch_paths(&self, slots: u64) -> Result<u64> {
        if slots > self.table_limit {
            bail!(
                "a joint table of {slots} slots is more than one binding of this device holds ({})",
                self.table_limit
            );
        }
        let taken = self.fixed + self.per_slot * slots;
        let paths = self.memory.saturating_sub(taken) / self.per_path;
        if paths < MIN_BATCH_PATHS {
            bail!(
                "--memory {} MiB is too small: the scene and a table of {slots} joint slots take {} MiB; lower --grid or raise --memory",
                self.memory >> 20,
                taken >> 20
            );
        }
        Ok(paths.min(self.paths_cap))
    }

    /// The table size after `slots` for `joints` joints: doubled until under
    /// the load limit, within one binding and (old and new side by side
    /// while rehashing) within the budget.
    fn grown(&self, slots: u64, joints: u64) -> Result<u64> {
        let mut next = slots * 2;
        while joints as f64 > MAX_LOAD * next as f64 {
            next *= 2;
        }
        if next > self.table_limit {
            bail!(
                "pipe casting needs more than {} joint slots (one binding of this device) for {joints}+ joints; lower --grid",
                self.table_limit
            );
        }
        let need = self.fixed + self.per_slot * (slots + next);
        if need + MIN_BATCH_PATHS * self.per_path > self.memory {
            bail!(
                "pipe casting needs {} MiB for {joints}+ joints, more than --memory {} MiB; lower --grid or raise --memory",
                need >> 20,
                self.memory >> 20
            );
        }
        Ok(next)
    }
}

/// Sorts the batch's records by joint (stably) and marks each joint's run.
/// Returns which of the key/value buffers holds the sorted order.
fn sort_records(
    gpu: &Gpu,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    records: u64,
    ps: &mut PipeStats,
) -> Result<usize> {
    let chunks = records.div_ceil(SORT_CHUNK) as u32;
    let bits = 64 - joints.slots.leading_zeros();
    let passes = bits.div_ceil(8);
    let mut p = SortParams {
        count: records as u32,
        chunks,
        hist_len: 256 * chunks,
        blocks: chunks,
        invalid_key: joints.slots as u32,
        ..SortParams::default()
    };
    for pass in 0..passes {
        let (from, to) = ((pass % 2) as usize, (1 - pass % 2) as usize);
        p.shift = 8 * pass;
        p.first = (pass == 0) as u32;
        let bindings = [&b.keys[from], &b.vals[from], &b.keys[to], &b.vals[to], &b.hist, &b.partials, &joints.ranges];
        for (step, invocations) in [(0, chunks), (1, chunks), (2, 1), (3, chunks), (4, chunks)] {
            ps.sort_seconds += gpu.dispatch(&k.sort[step], &bindings, bytemuck::bytes_of(&p), invocations)?;
            ps.dispatches += 1;
        }
    }
    let sorted = (passes % 2) as usize;
    gpu.zero(&joints.ranges)?;
    let bindings = [
        &b.keys[sorted],
        &b.vals[sorted],
        &b.keys[1 - sorted],
        &b.vals[1 - sorted],
        &b.hist,
        &b.partials,
        &joints.ranges,
    ];
    ps.sort_seconds += gpu.dispatch(&k.sort[5], &bindings, bytemuck::bytes_of(&p), records as u32)?;
    ps.dispatches += 1;
    Ok(sorted)
}

/// Folds the batch into the joints level by level and resolves its samples
/// into the film.
fn sweep(gpu: &Gpu, k: &Kernels, b: &BatchBuffers, joints: &Joints, job: &SweepJob, ps: &mut PipeStats) -> Result<()> {
    let chunks = job.records.div_ceil(SWEEP_CHUNK);
    let mut p = SweepParams {
        pass_len: PASS_LEN,
        gather: job.gather as u32,
        vertex_slots: job.vertex_slots,
        partial_is_known: job.per_vertex as u32,
        records: job.records,
        ..SweepParams::default()
    };
    let (order, sorted_joints) = (&b.vals[job.sorted], &b.keys[job.sorted]);
    let u = &b.unused;
    // Level 0 into l[0]; level d from l[(d - 1) % 2] into l[d % 2].
    let mut longest_chunks = 0;
    // pipe_sweep.wgsl's bindings for level `level`'s values (`cur`) from
    // the previous level's (`prev`), with that level's sums (`s`, `paths`).
    let bindings = |level: u32, s, paths| {
        let (prev, cur) = (&joints.l[(level as usize + 1) % 2], &joints.l[level as usize % 2]);
        [
            &joints.ranges,
            order,
            &b.vertex_records,
            &joints.d,
            s,
            prev,
            cur,
            &b.pixel_records,
            &b.film,
            &b.status,
            &b.represented,
            paths,
            sorted_joints,
            &b.run_sums,
            &b.run_unknown,
            &b.sorted_edges,
        ]
    };
    for level in 0..job.levels.max(1) {
        let bindings = match level {
            0 => bindings(0, u, u),
            d => bindings(d, &joints.s[d as usize - 1], &joints.p[d as usize - 1]),
        };
        p.level = level;
        p.count = chunks;
        p.pass_start = 0;
        ps.sweep_seconds += gpu.dispatch(&k.sweep[0], &bindings, bytemuck::bytes_of(&p), chunks)?;
        ps.dispatches += 1;
        p.count = joints.slots as u32;
        loop {
            ps.sweep_seconds += gpu.dispatch(&k.sweep[1], &bindings, bytemuck::bytes_of(&p), p.count)?;
            ps.dispatches += 1;
            if level == 0 && p.pass_start == 0 {
                let run = gpu.download_as::<u32>(&b.status)?[STATUS_LONGEST_RUN];
                ps.longest_run = ps.longest_run.max(run);
                longest_chunks = run / SWEEP_CHUNK + 2;
            }
            p.pass_start += PASS_LEN;
            if p.pass_start >= longest_chunks {
                break;
            }
        }
    }
    let bindings = bindings(job.levels.max(1) - 1, u, u);
    p.level = job.levels;
    p.count = job.paths;
    ps.resolve_seconds += gpu.dispatch(&k.sweep[2], &bindings, bytemuck::bytes_of(&p), job.paths)?;
    ps.dispatches += 1;
    Ok(())
}

/// What `sweep` needs to know of a batch.
struct SweepJob {
    /// Which key/value buffers hold the sorted records.
    sorted: usize,
    /// Records that belong to a joint (they sort before the unused slots).
    records: u32,
    levels: u32,
    paths: u32,
    vertex_slots: u32,
    gather: bool,
    per_vertex: bool,
}
