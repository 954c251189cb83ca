//! Pipe casting's GPU passes, recorded into submissions: trace (the walk
//! with its records and joint insertions) and sort (records grouped by
//! joint) in one; level 0's terms (each record's edge gathered into sorted
//! order) in the next; the sweeps of the levels above over a graph's
//! segments, and the resolve of each segment.

use super::batch::{BatchBuffers, BlockSums};
use super::graph::{Films, Own, Segment, SegmentView};
use super::joints::Joints;
use super::kernels::Kernels;
use crate::gpu::{Buffer, Recording};
use crate::render::contract::{
    GraphParams, Params, SortParams, SweepParams, FOLD_WINDOW, RADIX_BITS, RADIX_DIGITS, SORT_CHUNK, SWEEP_BLOCK,
};
use crate::render::gpu_scene::GpuScene;
use anyhow::Result;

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
    r.zero(&b.dropped);
    let mut bindings = job.scene.bindings(&k.trace);
    bindings.extend([
        ("pixel_records", &b.pixel_records),
        ("vertex_records", &b.vertex_records),
        ("record_joints", &b.record_joints[0]),
        ("table", &joints.table),
        ("status", &b.status),
        ("graph", &b.graph),
        ("path_film", &b.path_film),
        ("dropped", &b.dropped),
    ]);
    r.dispatch(&k.trace, &bindings, job.params, job.paths)?;
    r.pass("sort");
    sort_records(r, k, b, joints, job.record_slots)
}

/// Sorts the batch's records by joint (stably), marks each joint's run,
/// lists the runs and finds the longest.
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
    let list = [("ranges", &joints.ranges), ("status", &b.status), ("runs", &joints.runs)];
    r.dispatch(&k.list_runs, &list, &slots, slots.count)?;
    Ok(sorted)
}

/// What sweeping and resolving a graph needs beyond its buffers.
pub(super) struct GraphShape<'a> {
    pub scene: &'a GpuScene,
    /// The graph's parameters (the table's fields set where they are used).
    pub graph: GraphParams,
    pub levels: u32,
    pub per_vertex: bool,
    pub gather: bool,
    pub pixels: u64,
}

/// The fold's windows for runs of at most `longest_run` records.
fn fold_windows(longest_run: u32) -> u32 {
    longest_run.div_ceil(SWEEP_BLOCK).div_ceil(FOLD_WINDOW).max(1)
}

/// Records level 0 of a batch just traced and sorted (`seg`: the batch's
/// own arrays): each run's sum of D and N_j folded into the joints, and
/// each record's edge gathered into sorted order for the levels above.
pub(super) fn record_first_level(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    seg: &SegmentView,
) -> Result<()> {
    let chunks = seg.records.div_ceil(SWEEP_BLOCK);
    let mut p = SweepParams { window_len: FOLD_WINDOW, records: seg.records, count: chunks, ..SweepParams::default() };
    r.pass("sweep");
    let terms = [
        ("ranges", &joints.ranges),
        ("sorted_joints", &b.record_joints[seg.sorted]),
        ("record_order", &b.record_order[seg.sorted]),
        ("vertex_records", &b.vertex_records),
        ("sorted_edges", seg.sorted_edges),
        ("chunk_spans", seg.chunk_spans),
        ("run_sums", &b.run_sums),
        ("run_unknown", &b.run_unknown),
        ("record_values", &b.record_values[0]),
    ];
    r.dispatch(&k.terms_first, &terms, &p, chunks)?;
    let fold = [
        ("runs", seg.run_list),
        ("run_sums", &b.run_sums),
        ("run_unknown", &b.run_unknown),
        ("joint_d", &joints.joint_d),
    ];
    p.count = seg.runs;
    for window in 0..fold_windows(seg.longest_run) {
        p.window_start = window * FOLD_WINDOW;
        r.dispatch(&k.fold_first, &fold, &p, p.count)?;
    }
    Ok(())
}

/// Records the count of each sweep chunk's edges (records with a
/// destination) and run starts, of a batch whose first level is recorded,
/// into `offsets` (two words a chunk; the host makes them offsets).
pub(super) fn record_edge_counts(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    seg: &SegmentView,
    offsets: &Buffer,
) -> Result<()> {
    let chunks = seg.records.div_ceil(SWEEP_BLOCK);
    let p = SweepParams { records: seg.records, count: chunks, ..SweepParams::default() };
    let counts = [
        ("sorted_edges", seg.sorted_edges),
        ("sorted_joints", &b.record_joints[seg.sorted]),
        ("edge_offsets", offsets),
    ];
    r.dispatch(&k.count_edges, &counts, &p, chunks)
}

/// Records the keeping of a batch's edges, runs and dropped paths in its
/// segment `kept` (`seg`: the batch's own arrays, `offsets` the chunks'
/// edge offsets).
pub(super) fn record_keep(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    seg: &SegmentView,
    offsets: &Buffer,
    kept: &Segment,
) -> Result<()> {
    r.pass("sweep");
    let chunks = seg.records.div_ceil(SWEEP_BLOCK);
    let mut p = SweepParams { records: seg.records, count: chunks, ..SweepParams::default() };
    let edges = [
        ("sorted_edges", seg.sorted_edges),
        ("sorted_joints", &b.record_joints[seg.sorted]),
        ("ranges", &joints.ranges),
        ("edge_offsets", offsets),
        ("kept_edges", &kept.sorted_edges),
        ("kept_runs", &kept.run_list),
    ];
    r.dispatch(&k.keep_edges, &edges, &p, chunks)?;
    p.records = kept.records;
    p.count = kept.records.div_ceil(SWEEP_BLOCK);
    let spans = [("kept_edges", &kept.sorted_edges), ("kept_spans", &kept.chunk_spans)];
    r.dispatch(&k.keep_spans, &spans, &p, p.count)?;
    r.copy(&b.dropped, &kept.dropped, seg.paths.div_ceil(32) as u64 * 4);
    Ok(())
}

/// What one sweep of every level covers: the graph's `segments`, where
/// their blocks' sums go, and whether S_d and P_d start from zero
/// (`reset`: a graph swept again as it grows) or keep the sums of the
/// batches swept before (one batch at a time, `--graph batches`), unless
/// the joints sum one level at a time (a whole graph's, whose one batch is
/// swept on its own: nothing before it to keep).
pub(super) struct Sweep<'a> {
    pub segments: &'a [SegmentView<'a>],
    pub sums: BlockSums<'a>,
    pub reset: bool,
    /// The levels to record, in order (all: 0 .. the shape's levels, at least 1).
    pub levels: std::ops::Range<u32>,
}

/// Records the sweeps of the levels `sweep.levels` of 0 ..= `levels - 1`
/// over a graph's segments, every segment of a level against the values
/// of the level below.
pub(super) fn record_sweeps(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    sweep: &Sweep,
    shape: &GraphShape,
) -> Result<()> {
    let Sweep { segments, sums, reset, .. } = sweep;
    let levels = shape.levels;
    let values = |level: u32| &joints.values[level as usize % 2];
    let record_values = |level: u32| &b.record_values[level as usize % 2];
    let mut p = SweepParams { window_len: FOLD_WINDOW, per_vertex: shape.per_vertex as u32, ..SweepParams::default() };
    r.pass("sweep");
    for level in sweep.levels.clone() {
        if level == 0 {
            p.count = joints.slots as u32;
            let finish = [("joint_d", &joints.joint_d), ("values", values(0)), ("status", &b.status)];
            r.dispatch(&k.finish_first, &finish, &p, p.count)?;
            continue;
        }
        p.level = level;
        let d = (level as usize - 1) % joints.joint_s.len();
        let (joint_s, joint_p) = (("joint_s", &joints.joint_s[d]), ("joint_p", &joints.joint_p[d]));
        if *reset || joints.joint_s.len() < levels as usize - 1 {
            r.zero(joint_s.1);
            r.zero(joint_p.1);
        }
        for seg in segments.iter().filter(|s| s.records > 0) {
            let (run_sums, run_unknown) = (("run_sums", sums.run_sums), ("run_unknown", sums.run_unknown));
            let terms = [
                ("sorted_edges", seg.sorted_edges),
                ("chunk_spans", seg.chunk_spans),
                ("values_prev", values(level + 1)),
                run_sums,
                run_unknown,
                ("record_order", &b.record_order[seg.sorted]),
                ("vertex_records", &b.vertex_records),
                ("record_values_prev", record_values(level + 1)),
                ("record_values", record_values(level)),
            ];
            p.records = seg.records;
            p.count = seg.records.div_ceil(SWEEP_BLOCK);
            r.dispatch(&k.terms, &terms, &p, p.count)?;
            // A kept segment's runs are (slot, start) in sorted order.
            let (fold, runs) = if seg.kept() { (&k.fold_kept, "kept_runs") } else { (&k.fold, "runs") };
            let bindings = [(runs, seg.run_list), run_sums, run_unknown, joint_s, joint_p];
            p.count = seg.runs;
            for window in 0..fold_windows(seg.longest_run) {
                p.window_start = window * FOLD_WINDOW;
                r.dispatch(fold, &bindings, &p, p.count)?;
            }
        }
        p.count = joints.slots as u32;
        let finish = [("joint_d", &joints.joint_d), joint_s, joint_p, ("values", values(level)), ("status", &b.status)];
        r.dispatch(&k.finish, &finish, &p, p.count)?;
    }
    Ok(())
}

/// Records the resolve of one segment's paths into the batch's films from
/// the last level's values (`levels` levels swept).
pub(super) fn record_resolve(
    r: &mut Recording,
    k: &Kernels,
    b: &BatchBuffers,
    joints: &Joints,
    shape: &GraphShape,
    seg: &SegmentView,
    out: &Films,
) -> Result<()> {
    // The pixel reads x_1's joint at the last level, or with a final gather
    // x_2's joint at the level before.
    r.pass("resolve");
    let levels = shape.levels.max(1);
    let read = if shape.gather { levels } else { levels - 1 };
    // A kept segment's resolve reads no pixel records nor path estimates:
    // the batch's stand in for their bindings.
    let (pixel_records, path_film, dropped) = match seg.own {
        Own::Records { pixel_records, path_film } => (pixel_records, path_film, &b.dropped),
        Own::Retraced { dropped } => (&b.pixel_records, &b.path_film, dropped),
    };
    let mut bindings = shape.scene.bindings(&k.resolve);
    bindings.extend([
        ("pixel_records", pixel_records),
        ("vertex_records", &b.vertex_records),
        ("values_prev", &joints.values[read as usize % 2]),
        ("record_values_prev", &b.record_values[read as usize % 2]),
        ("table", &joints.table),
        ("graph", &b.graph),
        ("film", out.film),
        ("represented", out.represented),
        ("path_film", path_film),
        ("bias_film", out.bias_film),
        ("dropped", dropped),
    ]);
    r.dispatch(&k.resolve, &bindings, seg.params, seg.paths)
}
