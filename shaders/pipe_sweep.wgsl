// Pipe casting, pass 2: the depth-ordered sweeps of Algorithm 9, without
// recursion, one dispatch per level, every joint's value cached per level
// (docs/pipe-casting.md). With N_j the records of joint j over every batch
// so far and r its records:
//   L_0(j) = (1/N_j) sum_r D_r
//   L_d(j) = (1/N_j) sum_r [D_r + T_r L_(d-1)(dest_r)]
// ACCUMULATE adds this batch's records to the persistent sum of D and N_j
// and writes L_0; SWEEP at level d adds this batch's T_r L_(d-1)(dest_r) to
// the persistent sum S_d(j) (past batches' terms were evaluated with the
// values of their own batch) and writes L_d, the edge term averaged over
// the records whose destination has an estimate (see SWEEP); RESOLVE turns each path's pixel
// record into a film sample, as the path tracer's film.
// A joint's records are summed in sorted order (record order), in passes of
// at most pass_len records (llvmpipe ends loops after 65535 iterations per
// invocation), each pass adding to the persistent sums in order.

override STEP: u32 = 0u;
const STEP_ACCUMULATE: u32 = 0u;
const STEP_SWEEP: u32 = 1u;
const STEP_RESOLVE: u32 = 2u;

const NO_JOINT: u32 = 0xffffffffu;
const FLAG_NONFINITE: u32 = 0x40000000u;
const FLAG_FIRST_RECORD: u32 = 0x20000000u;
const RAYS_AND_LOOP_FLAG: u32 = 0x80ffffffu;

struct SweepParams {
    // Table slots (ACCUMULATE, SWEEP) or paths (RESOLVE) to process.
    count: u32,
    // This pass covers records [start + pass_start, start + pass_start + pass_len) of each run.
    pass_start: u32,
    pass_len: u32,
    // RESOLVE: levels computed (light depth - 1); 1 = the first-vertex gather.
    levels: u32,
    gather: u32,
    vertex_slots: u32,
    // 1: a joint whose records all lead to joints without an estimate still
    // counts as known (one joint per vertex).
    partial_is_known: u32,
}

var<immediate> sw: SweepParams;

@group(0) @binding(0) var<storage, read> ranges: array<vec2<u32>>;
// Record indices in sorted order.
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> vertex_records: array<vec4<u32>>;
// Per joint: (sum of D, N_j as u32 bits), over every batch so far.
@group(0) @binding(3) var<storage, read_write> joint_d: array<vec4<f32>>;
// Per joint: S_d, the sum of T L_(d-1)(dest) over every batch so far, and
// in w (u32 bits) how many of its records had an edge into a joint that had
// no records yet (see SWEEP).
@group(0) @binding(4) var<storage, read_write> joint_s: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> l_prev: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> l_cur: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> pixel_records: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read_write> film: array<vec4<u32>>;
@group(0) @binding(9) var<storage, read_write> status: array<atomic<u32>>;
// RESOLVE: per path, how many light paths its estimate averages over (the
// thesis's paths represented by the graph; w of the joint values counts
// them: P_0(j) = N_j, P_d(j) = N_j + sum_r P_(d-1)(dest_r)).
@group(0) @binding(10) var<storage, read_write> represented: array<f32>;
// Per joint: the sum of P_(d-1)(dest) over every batch so far.
@group(0) @binding(11) var<storage, read_write> joint_p: array<f32>;

const STATUS_LONGEST_RUN: u32 = 2u;

// The previous level's value at `j` (w: paths represented), 0 for no joint.
fn joint_value(j: u32) -> vec4<f32> {
    if j == NO_JOINT {
        return vec4<f32>(0.0);
    }
    return l_prev[j];
}

// This pass's records of the run `r`.
fn pass_range(r: vec2<u32>) -> vec2<u32> {
    let a = min(r.y, r.x + sw.pass_start);
    return vec2<u32>(a, min(r.y, a + sw.pass_len));
}

fn mean(sum: vec3<f32>, n: u32) -> vec3<f32> {
    return select(vec3<f32>(0.0), sum / f32(n), n > 0u);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if i >= sw.count {
        return;
    }
    if STEP == STEP_ACCUMULATE {
        let run = ranges[i];
        if sw.pass_start == 0u {
            atomicMax(&status[STATUS_LONGEST_RUN], run.y - run.x);
        }
        let p = pass_range(run);
        var jd = joint_d[i];
        var sum = vec3<f32>(0.0);
        for (var k = p.x; k < p.y; k++) {
            sum += bitcast<vec3<f32>>(vertex_records[2u * order[k]].xyz);
        }
        let n = bitcast<u32>(jd.w) + p.y - p.x;
        jd = vec4<f32>(jd.xyz + sum, bitcast<f32>(n));
        if p.y > p.x {
            joint_d[i] = jd;
        }
        l_cur[i] = vec4<f32>(mean(jd.xyz, n), f32(n));
    } else if STEP == STEP_SWEEP {
        // An edge into a joint with no estimate at level d - 1 (no records:
        // a joint only ever reached past some path's depth budget; or only
        // records whose own edges lead to such joints) says nothing of what
        // lies beyond: it is left out of the edge term's mean instead of
        // counting as darkness, and a joint left with no other records has
        // no estimate at level d either (w = 0). With one joint per vertex
        // (partial_is_known) nothing is shared, and a joint whose one record
        // ran out of depth keeps what it has, as the path tracer does. Records without an edge
        // (the path escaped, was absorbed or ended by roulette) count, with
        // nothing beyond.
        let p = pass_range(ranges[i]);
        var s = joint_s[i];
        var sum = vec3<f32>(0.0);
        var paths = 0.0;
        var unknown = 0u;
        for (var k = p.x; k < p.y; k++) {
            let r = 2u * order[k];
            let dest = vertex_records[r].w;
            let v = joint_value(dest);
            if v.w > 0.0 {
                sum += bitcast<vec3<f32>>(vertex_records[r + 1u].xyz) * v.xyz;
                paths += v.w;
            } else if dest != NO_JOINT {
                unknown += 1u;
            }
        }
        var joint_paths = joint_p[i];
        if p.y > p.x {
            s = vec4<f32>(s.xyz + sum, bitcast<f32>(bitcast<u32>(s.w) + unknown));
            joint_s[i] = s;
            joint_paths += paths;
            joint_p[i] = joint_paths;
        }
        let jd = joint_d[i];
        let n = bitcast<u32>(jd.w);
        let known = n - bitcast<u32>(s.w);
        let represented = select(0.0, min(f32(n) + joint_paths, 3.0e38), known > 0u || sw.partial_is_known != 0u);
        l_cur[i] = vec4<f32>(mean(jd.xyz, n) + mean(s.xyz, known), represented);
    } else {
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
                if sw.levels >= 2u {
                    let next = joint_value(v.w);
                    below += bitcast<vec3<f32>>(vertex_records[r + 1u].xyz) * next.xyz;
                    paths += next.w;
                }
                l += t0 * below;
            }
        } else if sw.levels >= 1u && j1 != NO_JOINT {
            let v = l_cur[j1];
            l += t0 * v.xyz;
            paths = max(v.w, 1.0);
        }
        represented[i] = paths;
        var w = b.w & RAYS_AND_LOOP_FLAG;
        if (b.w & FLAG_NONFINITE) != 0u || !all(abs(l) <= vec3<f32>(3.0e38)) {
            w |= FLAG_NONFINITE;
            l = vec3<f32>(0.0);
        }
        film[i] = vec4<u32>(bitcast<vec3<u32>>(l), w);
    }
}
