// Pipe casting's sweeps: the depth-ordered sweeps of Algorithm 9, without
// recursion, one level at a time, every joint's value cached per level
// (docs/pipe-casting.md). With N_j the records of joint j over every batch
// so far and r its records:
//   L_0(j) = (1/N_j) sum_r D_r
//   L_d(j) = (1/N_j) sum_r D_r + (1/K_j) sum_(r known) T_r L_(d-1)(dest_r)
// where the K_j "known" records are those whose edge ends the path or leads
// to a joint with an estimate at level d - 1 (see `terms`).
// The graph is made of segments, one per batch traced into it
// (src/render/pipe/graph.rs): each holds its records' edges in sorted order
// and its runs, one per joint it has records of. A level is `terms_first`
// (level 0, once per segment, as its batch is traced) or `terms` (level d),
// which sums each run of a segment in blocks of SWEEP_BLOCK records counted
// from the run's start, each block in record order, into `run_sums` at the
// block's first position (one invocation takes the blocks that start in its
// SWEEP_BLOCK positions); then `fold_first` or `fold`, one invocation per
// run, which adds the run's block sums in order to its joint's sums (the
// sum of D and N_j at level 0, S_d and P_d at level d); and, once every
// segment of the level is folded, `finish_first` or `finish`, one
// invocation per table slot, which writes L_d. Blocks start where the run
// starts, wherever the run lies in the sorted order (which depends on the
// slots the joints won in the hash table), so a joint's sums are the same,
// bit for bit, for the same seed. A graph of all the render's samples
// sweeps every segment against the same values of the level below; when
// batches are swept one by one (`--graph batches`), a batch's terms use the
// values of its own sweep and S_d keeps the sums of the batches before.
// pipe_resolve.wgsl turns the last level's values into film samples.
//
// Short segments (docs/pipe-casting.md): a record r whose edge is flagged
// SHORT_EDGE takes its edge's value from the path's next record r + 1
// instead of its destination joint,
//   T_r V_(d-1)(r + 1),   V_0(r) = D_r,   V_d(r) = D_r + (r's edge term at d),
// V_d known when r's edge term is; the records flagged SHORT_TARGET keep
// V_d per level in `record_values`.

var<immediate> sweep: SweepParams;

// Per joint: [start, end) of its sorted records in this batch.
@group(0) @binding(0) var<storage, read> ranges: array<vec2<u32>>;
// Per joint the batch has records of: (slot, start, end, 0) of its run.
@group(0) @binding(19) var<storage, read> runs: array<vec4<u32>>;
// Record indices in sorted order, and their joints.
@group(0) @binding(1) var<storage, read> record_order: array<u32>;
@group(0) @binding(2) var<storage, read> sorted_joints: array<u32>;
@group(0) @binding(3) var<storage, read> vertex_records: array<VertexRecord>;
// Per joint: (sum of D, N_j as u32 bits), over every batch so far.
@group(0) @binding(4) var<storage, read_write> joint_d: array<vec4<f32>>;
// Per joint: S_d, the sum of T L_(d-1)(dest) over every batch so far, and
// in w (u32 bits) how many of its records were not known.
@group(0) @binding(5) var<storage, read_write> joint_s: array<vec4<f32>>;
// Per joint: the sum of P_(d-1)(dest) over every batch so far, where the
// paths a joint's value represents are P_0(j) = N_j and
// P_d(j) = N_j + sum_r P_(d-1)(dest_r), 0 for a joint without an estimate.
@group(0) @binding(6) var<storage, read_write> joint_p: array<f32>;
// The joint values of the previous level and of this one (w: paths represented).
@group(0) @binding(7) var<storage, read> values_prev: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> values: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> status: array<atomic<u32>>;
// Per sorted position that starts a block: the block's sum (rgb, paths in w)
// and its records that were not known.
@group(0) @binding(13) var<storage, read_write> run_sums: array<vec4<f32>>;
@group(0) @binding(14) var<storage, read_write> run_unknown: array<u32>;
// Per sorted position: the record's edge (T bits, destination joint + 1
// with BLOCK_END), gathered into sorted order at level 0 so that later
// levels read one contiguous entry a record (llvmpipe fetches storage lane
// by lane).
@group(0) @binding(15) var<storage, read_write> sorted_edges: array<vec4<u32>>;
// Per chunk of `terms`: the positions its blocks cover.
@group(0) @binding(16) var<storage, read_write> chunk_spans: array<vec2<u32>>;
// Per record slot, for SHORT_TARGET records: V at the previous level and at
// this one (rgb, and in w the paths it represents; 0 = not known).
@group(0) @binding(17) var<storage, read> record_values_prev: array<vec4<f32>>;
@group(0) @binding(18) var<storage, read_write> record_values: array<vec4<f32>>;

// Writes joint j's value at this level; a value that overflowed (sums of
// finite records can, at absurd radiance) is counted and becomes "no
// estimate", so it never reaches another joint or a pixel.
fn store_value(j: u32, value: vec3<f32>, represented: f32) {
    if finite(value) {
        values[j] = vec4<f32>(value, represented);
    } else {
        atomicAdd(&status[STATUS_NONFINITE_JOINTS], 1u);
        values[j] = vec4<f32>(0.0);
    }
}

fn mean(sum: vec3<f32>, n: u32) -> vec3<f32> {
    return select(vec3<f32>(0.0), sum / f32(n), n > 0u);
}

// Level 0, chunk c (sweep.count chunks): the blocks that start in sorted
// positions [c * SWEEP_BLOCK, (c + 1) * SWEEP_BLOCK), their sums of D; and,
// for the levels above, each record's edge gathered into sorted order (its
// destination stored as slot + 1, 0 for none, with BLOCK_END on a block's
// last record) and the chunk's span of positions, so that they read one
// entry a record, in one loop.
@compute @workgroup_size(WORKGROUP_SIZE)
fn terms_first(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = invocation(gid, groups);
    if c >= sweep.count {
        return;
    }
    let chunk_start = c * SWEEP_BLOCK;
    let chunk_end = min(sweep.records, chunk_start + SWEEP_BLOCK);
    // The first block start at or after chunk_start: in the run holding
    // chunk_start, or the next run's start.
    let run = ranges[sorted_joints[chunk_start]];
    var k = min(run.x + (chunk_start - run.x + SWEEP_BLOCK - 1u) / SWEEP_BLOCK * SWEEP_BLOCK, run.y);
    let span_start = k;
    while k < chunk_end {
        let block_start = k;
        var sum = vec4<f32>(0.0);
        loop {
            var last_of_joint = k + 1u == sweep.records;
            if !last_of_joint {
                last_of_joint = sorted_joints[k + 1u] != sorted_joints[k];
            }
            let block_ends = last_of_joint || k + 1u == block_start + SWEEP_BLOCK;
            let record = record_order[k];
            let v = vertex_records[record];
            sum += vec4<f32>(v.d, 0.0);
            let dest = (v.joint + 1u) | select(0u, BLOCK_END, block_ends) | (v.flags & (SHORT_EDGE | SHORT_TARGET));
            sorted_edges[k] = vec4<u32>(bitcast<vec3<u32>>(v.t), dest);
            if (v.flags & SHORT_TARGET) != 0u {
                record_values[record] = vec4<f32>(v.d, 1.0);
            }
            k += 1u;
            if block_ends {
                break;
            }
        }
        run_sums[block_start] = sum;
        run_unknown[block_start] = 0u;
    }
    chunk_spans[c] = vec2<u32>(span_start, max(k, span_start));
}

// Level d >= 1, chunk c: the blocks that start in the chunk, their sums of
// T L_(d-1)(dest). An edge into a joint with no estimate at level d - 1 (no
// records: a joint only ever reached past some path's depth budget; or only
// records whose own edges lead to such joints) says nothing of what lies
// beyond: it is left out of the edge term's mean instead of counting as
// darkness. Records without an edge (the path escaped, was absorbed or
// ended by roulette) count, with nothing beyond. A short edge's value is
// T V_(d-1) of the path's next record, known when that is; a SHORT_TARGET
// record keeps its own V_d for the level above.
@compute @workgroup_size(WORKGROUP_SIZE)
fn terms(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = invocation(gid, groups);
    if c >= sweep.count {
        return;
    }
    let span = chunk_spans[c];
    var block_start = span.x;
    var sum = vec4<f32>(0.0);
    var unknown = 0u;
    for (var k = span.x; k < span.y; k++) {
        let e = sorted_edges[k];
        let dest = e.w & DEST_MASK;
        // The record's index, needed only by the short-segment flags.
        var record = 0u;
        if (e.w & (SHORT_EDGE | SHORT_TARGET)) != 0u {
            record = record_order[k];
        }
        var term = vec4<f32>(0.0);
        var known = true;
        if dest != 0u {
            var v: vec4<f32>;
            if (e.w & SHORT_EDGE) != 0u {
                v = record_values_prev[record + 1u];
            } else {
                v = values_prev[dest - 1u];
            }
            known = v.w > 0.0;
            if known {
                term = vec4<f32>(bitcast<vec3<f32>>(e.xyz) * v.xyz, v.w);
            }
        }
        if known {
            sum += term;
        } else {
            unknown += 1u;
        }
        if (e.w & SHORT_TARGET) != 0u {
            let d = vertex_records[record].d;
            record_values[record] = select(vec4<f32>(0.0), vec4<f32>(d + term.xyz, 1.0 + term.w), known);
        }
        if (e.w & BLOCK_END) != 0u {
            run_sums[block_start] = sum;
            run_unknown[block_start] = unknown;
            block_start = k + 1u;
            sum = vec4<f32>(0.0);
            unknown = 0u;
        }
    }
}

// The sums of a run's blocks in window [window_start, window_start +
// window_len): rgb and paths, and the records that were not known.
struct WindowSum {
    sum: vec4<f32>,
    unknown: u32,
    records: u32,
}

fn window_sum(run: vec4<u32>) -> WindowSum {
    var w = WindowSum(vec4<f32>(0.0), 0u, run.z - run.y);
    let blocks = (w.records + SWEEP_BLOCK - 1u) / SWEEP_BLOCK;
    let last = min(blocks, sweep.window_start + sweep.window_len);
    for (var b = sweep.window_start; b < last; b++) {
        let at = run.y + b * SWEEP_BLOCK;
        w.sum += run_sums[at];
        w.unknown += run_unknown[at];
    }
    return w;
}

// Level 0, run i of the batch (sweep.count = its runs): the joint's sum of
// D and N_j.
@compute @workgroup_size(WORKGROUP_SIZE)
fn fold_first(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sweep.count {
        return;
    }
    let run = runs[i];
    let w = window_sum(run);
    let jd = joint_d[run.x];
    let n = bitcast<u32>(jd.w) + select(0u, w.records, sweep.window_start == 0u);
    joint_d[run.x] = vec4<f32>(jd.xyz + w.sum.xyz, bitcast<f32>(n));
}

// Level d >= 1, run i of the batch: the joint's S_d, its unknown records
// and the paths its known records represent.
@compute @workgroup_size(WORKGROUP_SIZE)
fn fold(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sweep.count {
        return;
    }
    fold_run(runs[i]);
}

// Adds a run's (slot, start, end, 0) block sums to its joint's S_d, unknown
// count and P_d.
fn fold_run(run: vec4<u32>) {
    let j = run.x;
    let w = window_sum(run);
    let s = joint_s[j];
    joint_s[j] = vec4<f32>(s.xyz + w.sum.xyz, bitcast<f32>(bitcast<u32>(s.w) + w.unknown));
    joint_p[j] += w.sum.w;
}

// Joint j's value at level 0 (sweep.count = table slots): the mean of D.
@compute @workgroup_size(WORKGROUP_SIZE)
fn finish_first(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = invocation(gid, groups);
    if j >= sweep.count {
        return;
    }
    let jd = joint_d[j];
    let n = bitcast<u32>(jd.w);
    store_value(j, mean(jd.xyz, n), f32(n));
}

// Joint j's value at level d >= 1 (sweep.count = table slots).
@compute @workgroup_size(WORKGROUP_SIZE)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = invocation(gid, groups);
    if j >= sweep.count {
        return;
    }
    let jd = joint_d[j];
    let s = joint_s[j];
    let n = bitcast<u32>(jd.w);
    let known = n - bitcast<u32>(s.w);
    // A joint left with no known record has no estimate at this level
    // either (w = 0), unless one joint per vertex: then nothing is shared,
    // and a joint whose one record ran out of depth keeps what it has, as
    // the path tracer does.
    let has_estimate = n > 0u && (known > 0u || sweep.per_vertex != 0u);
    let value = mean(jd.xyz, n) + mean(s.xyz, known);
    store_value(j, value, select(0.0, min(f32(n) + joint_p[j], 3.0e38), has_estimate));
}

// Keeping a batch's edges in its graph segment (src/render/pipe/graph.rs):
// the records without an edge add nothing to any level above 0 (their
// term is zero and they are known), so a kept segment holds only the
// records with an edge, in the same order, each run's blocks counted from
// its first kept record, and its runs in sorted order as (slot, first kept
// position), each ending where the next begins. `count_edges` counts each
// chunk's edges and run starts, the host turns the counts into offsets
// (`edge_offsets`, exclusive, its last entry the totals), `keep_edges`
// writes each edge at its rank with the blocks' BLOCK_END flags set anew
// and each run at its rank, and `keep_spans` the kept chunks' spans;
// `fold_kept` is `fold` over a kept segment's runs.
// Per chunk of the batch's sorted order: its edges and run starts, then
// (from the host) those before it; one entry more, the batch's totals.
@group(0) @binding(20) var<storage, read_write> edge_offsets: array<vec2<u32>>;
// The segment's edges, runs and chunk spans.
@group(0) @binding(21) var<storage, read_write> kept_edges: array<vec4<u32>>;
@group(0) @binding(22) var<storage, read_write> kept_runs: array<vec2<u32>>;
@group(0) @binding(23) var<storage, read_write> kept_spans: array<vec2<u32>>;

fn has_edge(k: u32) -> bool {
    return (sorted_edges[k].w & DEST_MASK) != 0u;
}

fn starts_run(k: u32) -> bool {
    return k == 0u || sorted_joints[k - 1u] != sorted_joints[k];
}

// The edges before sorted position p (p <= sweep.records).
fn rank_at(p: u32) -> u32 {
    let c = p / SWEEP_BLOCK;
    var rank = edge_offsets[c].x;
    for (var q = c * SWEEP_BLOCK; q < p; q++) {
        rank += u32(has_edge(q));
    }
    return rank;
}

// Chunk c of the batch's sorted order (sweep.count chunks, sweep.records positions).
@compute @workgroup_size(WORKGROUP_SIZE)
fn count_edges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = invocation(gid, groups);
    if c >= sweep.count {
        return;
    }
    var n = vec2<u32>(0u);
    for (var k = c * SWEEP_BLOCK; k < min(sweep.records, (c + 1u) * SWEEP_BLOCK); k++) {
        n += vec2<u32>(u32(has_edge(k)), u32(starts_run(k)));
    }
    edge_offsets[c] = n;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn keep_edges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = invocation(gid, groups);
    if c >= sweep.count {
        return;
    }
    var rank = edge_offsets[c].x;
    var run = edge_offsets[c].y;
    // The kept positions [start, end) of the run of the last position.
    var run_slot = NO_SLOT;
    var start = 0u;
    var end = 0u;
    for (var k = c * SWEEP_BLOCK; k < min(sweep.records, (c + 1u) * SWEEP_BLOCK); k++) {
        let slot = sorted_joints[k];
        if starts_run(k) {
            kept_runs[run] = vec2<u32>(slot, rank);
            run += 1u;
        }
        if slot != run_slot {
            let r = ranges[slot];
            start = rank_at(r.x);
            end = rank_at(r.y);
            run_slot = slot;
        }
        let e = sorted_edges[k];
        if (e.w & DEST_MASK) == 0u {
            continue;
        }
        let block_ends = (rank - start) % SWEEP_BLOCK == SWEEP_BLOCK - 1u || rank + 1u == end;
        kept_edges[rank] = vec4<u32>(e.xyz, (e.w & ~BLOCK_END) | select(0u, BLOCK_END, block_ends));
        rank += 1u;
    }
}

// The first block start at or after kept position p (sweep.records: the kept edges).
fn kept_block_start(p: u32) -> u32 {
    var q = p;
    while q > 0u && q < sweep.records && (kept_edges[q - 1u].w & BLOCK_END) == 0u {
        q += 1u;
    }
    return min(q, sweep.records);
}

// Kept chunk c (sweep.count chunks of the kept edges): the positions of
// the blocks that start in it, as `terms_first` gives a batch's.
@compute @workgroup_size(WORKGROUP_SIZE)
fn keep_spans(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = invocation(gid, groups);
    if c >= sweep.count {
        return;
    }
    let first = kept_block_start(c * SWEEP_BLOCK);
    kept_spans[c] = vec2<u32>(first, max(first, kept_block_start((c + 1u) * SWEEP_BLOCK)));
}

// Run i of a kept segment (sweep.count runs, sweep.records edges).
@compute @workgroup_size(WORKGROUP_SIZE)
fn fold_kept(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sweep.count {
        return;
    }
    let run = kept_runs[i];
    var end = sweep.records;
    if i + 1u < sweep.count {
        end = kept_runs[i + 1u].y;
    }
    fold_run(vec4<u32>(run.x, run.y, end, 0u));
}
