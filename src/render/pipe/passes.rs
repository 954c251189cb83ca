//! Pipe casting's GPU passes, recorded into submissions: trace (the walk
//! with its records and joint insertions) and sort (records grouped by
//! joint) in one; the sweeps of every level and the resolve in the next.

use super::batch::BatchBuffers;
use super::joints::Joints;
use crate::gpu::{Buffer, Gpu, Kernel, Recording};
use crate::render::contract::{Params, SortParams, SweepParams, RADIX_BITS, RADIX_DIGITS, SORT_CHUNK, SWEEP_BLOCK};
use crate::render::gpu_scene::GpuScene;
use crate::render::kernels::KernelSource;
use anyhow::{anyhow, Result};

/// Blocks of one joint's run that one `fold` invocation adds per dispatch,
/// which bounds its loop far below llvmpipe's 65535 iterations.
const FOLD_WINDOW: u32 = 8192;

/// Every entry point pipe casting runs, compiled for one scene.
pub struct Kernels {
    pub trace: Kernel,
    pub count: Kernel,
    pub scan_reduce: Kernel,
    pub scan_top: Kernel,
    pub scan_apply: Kernel,
    pub scatter: Kernel,
    pub mark_runs: Kernel,
    pub longest_run: Kernel,
    pub terms_first: Kernel,
    pub terms: Kernel,
    pub fold_first: Kernel,
    pub fold: Kernel,
    pub resolve: Kernel,
    pub insert: Kernel,
    pub move_vec4: Kernel,
    pub move_scalar: Kernel,
}

fn take<const N: usize>(source: KernelSource, gpu: &Gpu) -> Result<[Kernel; N]> {
    source.kernels(gpu, &[])?.try_into().map_err(|_| anyhow!("{}: unexpected entry points", source.file()))
}

impl Kernels {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<Kernels> {
        let trace = gpu.kernel(&KernelSource::PipeTrace.compile("main", &scene.features.overrides())?)?;
        let [count, scan_reduce, scan_top, scan_apply, scatter, mark_runs, longest_run] =
            take(KernelSource::RadixSort, gpu)?;
        let [terms_first, terms, fold_first, fold] = take(KernelSource::PipeSweep, gpu)?;
        let resolve = gpu.kernel(&KernelSource::PipeResolve.compile("main", &scene.features.overrides())?)?;
        let [insert, move_vec4, move_scalar] = take(KernelSource::PipeHash, gpu)?;
        Ok(Kernels {
            trace,
            count,
            scan_reduce,
            scan_top,
            scan_apply,
            scatter,
            mark_runs,
            longest_run,
            terms_first,
            terms,
            fold_first,
            fold,
            resolve,
            insert,
            move_vec4,
            move_scalar,
        })
    }
}

/// What the trace of one batch needs beyond its buffers.
pub(super) struct TraceJob<'a> {
    pub scene: &'a GpuScene,
    pub params: &'a Params,
    pub graph: &'a [u8],
    pub paths: u32,
    pub record_slots: u64,
}

/// Records the trace and the sort of one batch. Returns which of the
/// ping-pong buffers holds the sorted order.
pub(super) fn record_trace_and_sort(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    job: &TraceJob,
) -> Result<usize> {
    r.pass("trace");
    r.write(&b.graph, job.graph);
    r.zero(&b.status);
    let mut bindings = job.scene.bindings(&k.trace);
    bindings.extend([
        ("pixel_records", &b.pixel_records),
        ("vertex_records", &b.vertex_records),
        ("record_joints", &b.record_joints[0]),
        ("table", &joints.table),
        ("status", &b.status),
        ("graph", &b.graph),
        ("bias_film", &b.bias_film),
    ]);
    r.dispatch(&k.trace, &bindings, job.params, job.paths)?;
    r.pass("sort");
    sort_records(r, k, b, joints, job.record_slots)
}

/// Sorts the batch's records by joint (stably), marks each joint's run and
/// finds the longest.
fn sort_records(r: &mut Recording, k: &Kernels, b: &BatchBuffers, joints: &Joints, records: u64) -> Result<usize> {
    let chunks = records.div_ceil(SORT_CHUNK as u64) as u32;
    let bits = 64 - joints.slots.leading_zeros();
    let rounds = bits.div_ceil(RADIX_BITS);
    let mut p = SortParams {
        count: records as u32,
        chunks,
        hist_len: RADIX_DIGITS * chunks,
        blocks: chunks,
        invalid_key: joints.slots as u32,
        ..SortParams::default()
    };
    for round in 0..rounds {
        let (from, to) = ((round % 2) as usize, (1 - round % 2) as usize);
        p.shift = RADIX_BITS * round;
        p.first = (round == 0) as u32;
        let keys_in: (&str, &Buffer) = ("keys_in", &b.record_joints[from]);
        let hist: (&str, &Buffer) = ("hist", &b.hist);
        let scan: (&str, &Buffer) = ("scan", &b.scan);
        r.dispatch(&k.count, &[keys_in, hist], &p, chunks)?;
        r.dispatch(&k.scan_reduce, &[hist, scan], &p, chunks)?;
        r.dispatch(&k.scan_top, &[scan], &p, 1)?;
        r.dispatch(&k.scan_apply, &[hist, scan], &p, chunks)?;
        let scatter = [
            keys_in,
            ("vals_in", &b.record_order[from]),
            ("keys_out", &b.record_joints[to]),
            ("vals_out", &b.record_order[to]),
            hist,
        ];
        r.dispatch(&k.scatter, &scatter, &p, chunks)?;
    }
    let sorted = (rounds % 2) as usize;
    r.zero(&joints.ranges);
    r.dispatch(&k.mark_runs, &[("keys_in", &b.record_joints[sorted]), ("ranges", &joints.ranges)], &p, p.count)?;
    let slots = SortParams { count: joints.slots as u32, ..p };
    r.dispatch(&k.longest_run, &[("ranges", &joints.ranges), ("status", &b.status)], &slots, slots.count)?;
    Ok(sorted)
}

/// What the sweeps need to know of a batch.
pub(super) struct SweepJob {
    /// Which ping-pong buffers hold the sorted records.
    pub sorted: usize,
    /// Records that belong to a joint (they sort before the unused slots).
    pub records: u32,
    /// The most records of one joint.
    pub longest_run: u32,
    pub levels: u32,
    pub gather: bool,
    pub per_vertex: bool,
}

/// Records the sweeps that fold the batch into the joints level by level,
/// then the resolve of its samples (`trace`'s paths) into the film.
pub(super) fn record_sweeps_and_resolve(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    job: &SweepJob,
    trace: &TraceJob,
) -> Result<()> {
    let chunks = job.records.div_ceil(SWEEP_BLOCK);
    let windows = job.longest_run.div_ceil(SWEEP_BLOCK).div_ceil(FOLD_WINDOW).max(1);
    let mut p = SweepParams {
        window_len: FOLD_WINDOW,
        per_vertex: job.per_vertex as u32,
        records: job.records,
        ..SweepParams::default()
    };
    let levels = job.levels.max(1);
    let values = |level: u32| &joints.values[level as usize % 2];
    let record_values = |level: u32| &b.record_values[level as usize % 2];
    r.pass("sweep");
    for level in 0..levels {
        p.level = level;
        let ranges = ("ranges", &joints.ranges);
        let (run_sums, run_unknown) = (("run_sums", &b.run_sums), ("run_unknown", &b.run_unknown));
        let (spans, edges) = (("chunk_spans", &b.chunk_spans), ("sorted_edges", &b.sorted_edges));
        p.count = chunks;
        if level == 0 {
            let terms = [
                ranges,
                ("sorted_joints", &b.record_joints[job.sorted]),
                ("record_order", &b.record_order[job.sorted]),
                ("vertex_records", &b.vertex_records),
                edges,
                spans,
                run_sums,
                run_unknown,
                ("record_values", record_values(level)),
            ];
            r.dispatch(&k.terms_first, &terms, &p, chunks)?;
        } else {
            let terms = [
                edges,
                spans,
                ("values_prev", values(level + 1)),
                run_sums,
                run_unknown,
                ("record_order", &b.record_order[job.sorted]),
                ("vertex_records", &b.vertex_records),
                ("record_values_prev", record_values(level + 1)),
                ("record_values", record_values(level)),
            ];
            r.dispatch(&k.terms, &terms, &p, chunks)?;
        }
        let mut fold = vec![ranges, run_sums, run_unknown, ("joint_d", &joints.joint_d), ("values", values(level))];
        fold.push(("status", &b.status));
        let kernel = match level {
            0 => &k.fold_first,
            d => {
                let d = d as usize - 1;
                fold.extend([("joint_s", &joints.joint_s[d]), ("joint_p", &joints.joint_p[d])]);
                &k.fold
            }
        };
        p.count = joints.slots as u32;
        for window in 0..windows {
            p.window_start = window * FOLD_WINDOW;
            r.dispatch(kernel, &fold, &p, p.count)?;
        }
    }
    // The pixel reads x_1's joint at the last level, or with a final gather
    // x_2's joint at the level before.
    r.pass("resolve");
    let read = if job.gather { levels } else { levels - 1 };
    let mut bindings = trace.scene.bindings(&k.resolve);
    bindings.extend([
        ("pixel_records", &b.pixel_records),
        ("vertex_records", &b.vertex_records),
        ("values_prev", values(read)),
        ("record_values_prev", record_values(read)),
        ("table", &joints.table),
        ("graph", &b.graph),
        ("film", &b.film),
        ("represented", &b.represented),
        ("bias_film", &b.bias_film),
    ]);
    r.dispatch(&k.resolve, &bindings, trace.params, trace.paths)
}
