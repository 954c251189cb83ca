// Pipe casting, pass 2: the depth-ordered sweeps of Algorithm 9, without
// recursion, one level at a time, every joint's value cached per level
// (docs/pipe-casting.md). With N_j the records of joint j over every batch
// so far and r its records:
//   L_0(j) = (1/N_j) sum_r D_r
//   L_d(j) = (1/N_j) sum_r D_r + (1/K_j) sum_(r known) T_r L_(d-1)(dest_r)
// where the K_j "known" records are those whose edge ends the path or leads
// to a joint with an estimate at level d - 1 (see TERMS).
// Each level is two dispatches. TERMS: one invocation per chunk of CHUNK
// sorted records (the same trip count on every lane, so SIMD lanes do not
// wait on the joint with the most records) sums each run of one joint's
// records inside its chunk, in record order, into `partials` at the run's
// first position. FOLD: one invocation per joint adds its runs' partials, in
// order, to the joint's persistent sums (the sum of D and N_j at level 0,
// S_d at level d; past batches' terms were evaluated with the values of
// their own batch) and writes L_d. RESOLVE turns each path's pixel record
// into a film sample, as the path tracer's film. So a joint's sums are the
// same, bit for bit, for the same seed.

override STEP: u32 = 0u;
const STEP_TERMS: u32 = 0u;
const STEP_FOLD: u32 = 1u;
const STEP_RESOLVE: u32 = 2u;

const CHUNK: u32 = 32u;
// In a sorted edge's destination word: the last record of its joint's run.
const RUN_END: u32 = 0x80000000u;

struct SweepParams {
    // Chunks (TERMS), table slots (FOLD) or paths (RESOLVE) to process.
    count: u32,
    // FOLD: this pass covers chunks [pass_start, pass_start + pass_len) of each run.
    pass_start: u32,
    pass_len: u32,
    // The level being computed; RESOLVE: levels computed (light depth - 1).
    level: u32,
    gather: u32,
    vertex_slots: u32,
    // 1: a joint whose records all lead to joints without an estimate still
    // counts as known (one joint per vertex).
    partial_is_known: u32,
    // Records in this batch that belong to a joint (they sort first).
    records: u32,
}

var<immediate> sw: SweepParams;

@group(0) @binding(0) var<storage, read> ranges: array<vec2<u32>>;
// Record indices in sorted order, and their joints.
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> vertex_records: array<vec4<u32>>;
// Per joint: (sum of D, N_j as u32 bits), over every batch so far.
@group(0) @binding(3) var<storage, read_write> joint_d: array<vec4<f32>>;
// Per joint: S_d, the sum of T L_(d-1)(dest) over every batch so far, and
// in w (u32 bits) how many of its records were not known.
@group(0) @binding(4) var<storage, read_write> joint_s: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> l_prev: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> l_cur: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> pixel_records: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read_write> film: array<vec4<u32>>;
@group(0) @binding(9) var<storage, read_write> status: array<atomic<u32>>;
// RESOLVE: per path, how many light paths its estimate averages over (the
// thesis's paths represented by the graph; w of the joint values counts
// them: P_0(j) = N_j, P_d(j) = N_j + sum_r P_(d-1)(dest_r), 0 for a joint
// without an estimate).
@group(0) @binding(10) var<storage, read_write> represented: array<f32>;
// Per joint: the sum of P_(d-1)(dest) over every batch so far.
@group(0) @binding(11) var<storage, read_write> joint_p: array<f32>;
@group(0) @binding(12) var<storage, read> sorted_joints: array<u32>;
// Per sorted position that starts a run inside its chunk: the run's sum
// (rgb, paths in w) and its records that were not known.
@group(0) @binding(13) var<storage, read_write> partials: array<vec4<f32>>;
@group(0) @binding(14) var<storage, read_write> partial_unknown: array<u32>;
// Per sorted position: the record's edge (T bits, destination joint + 1
// with RUN_END), gathered into sorted order at level 0 so that later levels
// read one contiguous entry a record (llvmpipe fetches storage lane by lane).
@group(0) @binding(15) var<storage, read_write> sorted_edges: array<vec4<u32>>;


// Writes joint j's value at this level; a value that overflowed (sums of
// finite records can, at absurd radiance) is counted and becomes "no
// estimate", so it never reaches another joint or a pixel.
fn store_value(j: u32, value: vec3<f32>, represented: f32) {
    if finite(value) {
        l_cur[j] = vec4<f32>(value, represented);
    } else {
        atomicAdd(&status[STATUS_NONFINITE_JOINTS], 1u);
        l_cur[j] = vec4<f32>(0.0);
    }
}

// The previous level's value at `j` (w: paths represented), 0 for no joint.
fn joint_value(j: u32) -> vec4<f32> {
    if j == NO_JOINT {
        return vec4<f32>(0.0);
    }
    return l_prev[j];
}

fn mean(sum: vec3<f32>, n: u32) -> vec3<f32> {
    return select(vec3<f32>(0.0), sum / f32(n), n > 0u);
}

// TERMS for chunk `c`.
fn terms(c: u32) {
    let end = min(sw.records, (c + 1u) * CHUNK);
    var run_start = c * CHUNK;
    var sum = vec4<f32>(0.0);
    var unknown = 0u;
    for (var k = c * CHUNK; k < end; k++) {
        var run_ends = k + 1u == end;
        if sw.level == 0u {
            // Gather the edge into sorted order, its destination stored as
            // slot + 1 (0: none) with bit 31 set on the last record of a
            // joint's run, so that later levels read one entry a record.
            let key = sorted_joints[k];
            var last_of_joint = true;
            if k + 1u < sw.records {
                last_of_joint = sorted_joints[k + 1u] != key;
            }
            run_ends = run_ends || last_of_joint;
            let r = 2u * order[k];
            let v = vertex_records[r];
            sum += vec4<f32>(bitcast<vec3<f32>>(v.xyz), 0.0);
            let dest = (v.w + 1u) | select(0u, RUN_END, last_of_joint);
            sorted_edges[k] = vec4<u32>(vertex_records[r + 1u].xyz, dest);
        } else {
            // An edge into a joint with no estimate at level d - 1 (no
            // records: a joint only ever reached past some path's depth
            // budget; or only records whose own edges lead to such joints)
            // says nothing of what lies beyond: it is left out of the edge
            // term's mean instead of counting as darkness. Records without
            // an edge (the path escaped, was absorbed or ended by roulette)
            // count, with nothing beyond.
            let e = sorted_edges[k];
            run_ends = run_ends || (e.w & RUN_END) != 0u;
            let dest = e.w & ~RUN_END;
            if dest != 0u {
                let v = l_prev[dest - 1u];
                if v.w > 0.0 {
                    sum += vec4<f32>(bitcast<vec3<f32>>(e.xyz) * v.xyz, v.w);
                } else {
                    unknown += 1u;
                }
            }
        }
        if run_ends {
            partials[run_start] = sum;
            partial_unknown[run_start] = unknown;
            run_start = k + 1u;
            sum = vec4<f32>(0.0);
            unknown = 0u;
        }
    }
}

// FOLD for joint `j`.
fn fold(j: u32) {
    let run = ranges[j];
    if sw.pass_start == 0u && sw.level == 0u {
        atomicMax(&status[STATUS_LONGEST_RUN], run.y - run.x);
    }
    var sum = vec4<f32>(0.0);
    var unknown = 0u;
    if run.y > run.x {
        let first = run.x / CHUNK + sw.pass_start;
        let last = min((run.y - 1u) / CHUNK + 1u, first + sw.pass_len);
        for (var c = first; c < last; c++) {
            let at = max(run.x, c * CHUNK);
            sum += partials[at];
            unknown += partial_unknown[at];
        }
    }
    var jd = joint_d[j];
    if sw.level == 0u {
        let first_pass = sw.pass_start == 0u;
        let n = bitcast<u32>(jd.w) + select(0u, run.y - run.x, first_pass);
        jd = vec4<f32>(jd.xyz + sum.xyz, bitcast<f32>(n));
        if run.y > run.x {
            joint_d[j] = jd;
        }
        store_value(j, mean(jd.xyz, n), f32(n));
        return;
    }
    var s = joint_s[j];
    var joint_paths = joint_p[j];
    if run.y > run.x {
        s = vec4<f32>(s.xyz + sum.xyz, bitcast<f32>(bitcast<u32>(s.w) + unknown));
        joint_s[j] = s;
        joint_paths += sum.w;
        joint_p[j] = joint_paths;
    }
    let n = bitcast<u32>(jd.w);
    let known = n - bitcast<u32>(s.w);
    // A joint left with no known record has no estimate at this level
    // either (w = 0), unless one joint per vertex: then nothing is shared,
    // and a joint whose one record ran out of depth keeps what it has, as
    // the path tracer does.
    let has_estimate = n > 0u && (known > 0u || sw.partial_is_known != 0u);
    let value = mean(jd.xyz, n) + mean(s.xyz, known);
    store_value(j, value, select(0.0, min(f32(n) + joint_paths, 3.0e38), has_estimate));
}

fn resolve(i: u32) {
    let a = pixel_records[2u * i];
    let b = pixel_records[2u * i + 1u];
    let j1 = a.w;
    var l = bitcast<vec3<f32>>(a.xyz);
    let t0 = bitcast<vec3<f32>>(b.xyz);
    var paths = 1.0;
    if sw.gather != 0u {
        // The first vertex's own record, then joints from x_2 on.
        if (b.w & FLAG_FIRST_RECORD) != 0u {
            let r = 2u * i * sw.vertex_slots;
            let v = vertex_records[r];
            var below = bitcast<vec3<f32>>(v.xyz);
            if sw.level >= 2u {
                let next = joint_value(v.w);
                below += bitcast<vec3<f32>>(vertex_records[r + 1u].xyz) * next.xyz;
                paths += next.w;
            }
            l += t0 * below;
        }
    } else if sw.level >= 1u && j1 != NO_JOINT {
        let v = l_cur[j1];
        l += t0 * v.xyz;
        paths = max(v.w, 1.0);
    }
    represented[i] = paths;
    var w = b.w & (RAYS_MASK | FLAG_LOOP_LIMIT);
    if (b.w & FLAG_NONFINITE) != 0u || !finite(l) {
        w |= FLAG_NONFINITE;
        l = vec3<f32>(0.0);
    }
    film[i] = vec4<u32>(bitcast<vec3<u32>>(l), w);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if i >= sw.count {
        return;
    }
    if STEP == STEP_TERMS {
        terms(i);
    } else if STEP == STEP_FOLD {
        fold(i);
    } else {
        resolve(i);
    }
}
