// Pipe casting's resolve: each path's film sample from the joints' values
// after the last sweep (docs/pipe-casting.md, "The pixel estimate"). One
// invocation per path of the batch. With G = 1 (or 2 with the final
// gather) the G-th diffuse vertex of a camera sample is the one whose
// joint it reads, and a camera sample's estimate is
//   E + T L(j(x_G))
// where E is what the sample collects before x_G (the emission its
// camera chain reaches; with the gather also x_1's next-event sample and
// the emission x_1's BSDF ray reaches) and T its throughput to x_G, albedo
// included. The path's own camera sample comes from its records. With
// graph.camera_samples = K > 1 the invocation also traces K - 1 more
// camera samples of the same pixel, through the same walk (lib/walk.wgsl)
// up to x_G, and looks up, without inserting, the joint x_G falls in; a
// sample whose joint is not in the table or has no estimate is left out
// of the mean (as an unknown edge is left out of a joint's mean). The film
// sample is the mean over the kept camera samples, the path's own always
// kept.
//
// A graph's kept segments keep no pixel records (graph.own_retraced = 1):
// the path's own camera sample is then traced again from its seed by the
// same walk (the random streams are indexed by pixel and sample, and the
// walk up to x_1 draws the same numbers as the trace's), which gives the
// same E_0 and T_0, and j(x_1) is found by its key; a path the trace
// dropped (non-finite) is marked in `dropped`. Its trace's rays and its
// path-tracer estimate are counted by the host as each batch is traced, so
// the bias film holds the own sample's estimate alone then.

// Per path, two entries: (E_0 bits, j(x_1)) and (T_0 bits, rays | flags).
@group(0) @binding(16) var<storage, read> pixel_records: array<PixelRecord>;
// Per vertex record, two entries: (D bits, destination joint) and (T bits,
// SHORT_EDGE | SHORT_TARGET flags).
@group(0) @binding(17) var<storage, read> vertex_records: array<VertexRecord>;
// The joint values the pixels read (w: paths represented, 0 = no estimate).
@group(0) @binding(18) var<storage, read> values_prev: array<vec4<f32>>;
@group(0) @binding(19) var<storage, read_write> table: array<atomic<u32>>;
@group(0) @binding(20) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(21) var<storage, read> graph: GraphParams;
// Per path: the radiance (f32 bits) and, in w, the rays traced with the FLAG_* flags.
@group(0) @binding(22) var<storage, read_write> film: array<vec4<u32>>;
// Per path, how many light paths its estimate averages over (the thesis's
// paths represented by the graph; w of the joint values counts them).
@group(0) @binding(23) var<storage, read_write> represented: array<f32>;
// Per record slot, for SHORT_TARGET records: V at the level the pixels
// read (pipe_sweep.wgsl), for the final gather's short first edges.
@group(0) @binding(24) var<storage, read> record_values_prev: array<vec4<f32>>;
// Per path: the path tracer's estimate of the path (f32 bits, from the
// trace); and the path's own camera sample's estimate less it, whose mean
// is pipe casting's bias (src/render/estimate.rs).
@group(0) @binding(25) var<storage, read> path_film: array<vec4<u32>>;
@group(0) @binding(26) var<storage, read_write> bias_film: array<vec4<u32>>;
// With graph.own_retraced: one bit per path of the segment, set for paths
// the trace dropped as non-finite (pipe_trace.wgsl).
@group(0) @binding(27) var<storage, read> dropped: array<u32>;

// The walk of one extra camera sample, kept by the walk's hooks: what it
// has collected, its throughput, the diffuse vertices it has passed, and
// x_G once reached.
var<private> collected: vec3<f32>;
var<private> chain: vec3<f32>;
var<private> diffuse_vertices: u32;
var<private> reached: bool;
var<private> x_g: SurfacePoint;
// x_G was reached by the last segment the light depth allows: nothing
// leaves it, so the sample reads no joint (as the path's own, whose trace
// leaves j(x_1) out then).
var<private> x_g_last: bool;

fn walk_escaped(le: vec3<f32>) {
    collected += chain * le;
}

fn walk_emission(le: vec3<f32>) {
    collected += chain * le;
}

fn walk_roulette(q: f32) {
    chain /= q;
}

fn walk_chain(factor: vec3<f32>) {
    chain *= factor;
}

fn walk_light(l: vec3<f32>) {
    collected += chain * l;
}

fn walk_diffuse(sp: SurfacePoint, m: Material, albedo: vec3<f32>, dir: vec3<f32>, last: bool, rng: ptr<function, Rng>) {
    chain *= albedo;
    diffuse_vertices += 1u;
    if diffuse_vertices == 1u + graph.gather {
        reached = true;
        x_g = sp;
        x_g_last = last;
    } else if !last && HAS_EMITTERS && params.emitter_count > 0u {
        collected += chain * sample_direct(sp, m, LOBE_DIFFUSE, dir, rng);
    }
}

fn walk_done() -> bool {
    return reached;
}

// Walks camera sample `sample` of `pixel` up to x_G (the walk's hooks
// keep what it collects and its throughput); returns the table slot of
// x_G's joint, NO_SLOT when x_G is not reached, sends nothing on (the last
// segment reached it) or its key is not in the table (NO_SLOT is NO_JOINT).
fn walk_camera(pixel: u32, sample: u32, half: u32) -> u32 {
    var rng = rng_new(pixel, sample, params.seed);
    collected = vec3<f32>(0.0);
    chain = vec3<f32>(1.0);
    diffuse_vertices = 0u;
    reached = false;
    random_walk(pixel, sample, &rng);
    if !reached || x_g_last {
        return NO_SLOT;
    }
    let key = joint_key(x_g, sample * params.width * params.height + pixel, graph.gather, half);
    return find_key(key, graph.table_mask, graph.max_probe);
}

// Whether pixels read a joint at all: x_G's joint has a value only when
// the light depth allows a segment past it.
fn reads_joints() -> bool {
    return params.max_depth >= 2u + graph.gather;
}

// The path's own camera sample's estimate from its pixel record and the
// paths it represents.
fn own_estimate(i: u32, p: PixelRecord) -> vec4<f32> {
    var l = p.e0;
    var paths = 1.0;
    if graph.gather != 0u {
        // The first vertex's own record, then joints from x_2 on.
        if (p.flags & FLAG_FIRST_RECORD) != 0u {
            let record = i * graph.vertex_slots;
            let v = vertex_records[record];
            var below = v.d;
            if reads_joints() && v.joint != NO_JOINT {
                // A short first edge reads the path's next record (V), as
                // the sweeps do.
                var next: vec4<f32>;
                if (v.flags & SHORT_EDGE) != 0u {
                    next = record_values_prev[record + 1u];
                } else {
                    next = values_prev[v.joint];
                }
                below += v.t * next.xyz;
                paths += next.w;
            }
            l += p.t0 * below;
        }
    } else if p.joint != NO_JOINT {
        let v = values_prev[p.joint];
        l += p.t0 * v.xyz;
        paths = max(v.w, 1.0);
    }
    return vec4<f32>(l, paths);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = task(gid, groups);
    if !t.valid {
        return;
    }
    let i = t.index;
    // The path's own camera sample: from its pixel record, or traced again
    // as the first of the walks below (one call of the walk, so that the
    // kernel holds one copy of it).
    let retraced = u32(graph.own_retraced != 0u);
    var own = vec4<f32>(0.0);
    var flags = 0u;
    if retraced == 0u {
        let p = pixel_records[i];
        own = own_estimate(i, p);
        flags = p.flags;
    }
    var l = own.xyz;
    // The pixel's further camera samples, numbered after every path's and
    // in the path's own half (lib/shading.wgsl: the even and the odd
    // numbers are two independent camera sequences): path sample s, half
    // h = s % 2 (0 without halves), takes numbers 2 m + h for
    // m = ceil(spp / 2) + (s / 2) (K - 1) + k, so that with an even spp the
    // K spp camera samples of a pixel are its numbers 0 .. K spp - 1.
    var kept = 1u;
    let extra = graph.camera_samples - 1u;
    let half = sample_half(t.sample);
    let first = (graph.spp + 1u) / 2u + (t.sample >> 1u) * extra;
    for (var k = 0u; k < extra + retraced; k++) {
        let is_own = retraced != 0u && k == 0u;
        var sample = t.sample;
        if !is_own {
            sample = 2u * (first + k - retraced) + half;
        }
        let j = walk_camera(t.pixel, sample, half);
        if is_own {
            // E_0, j(x_1) and T_0 as the trace found them; the trace's rays
            // are counted by the host, its dropped paths marked in
            // `dropped` (and flagged here, as their pixel records are).
            var p = PixelRecord(collected, j, chain, 0u);
            if ((dropped[i / 32u] >> (i % 32u)) & 1u) != 0u {
                p = PixelRecord(vec3<f32>(0.0), NO_JOINT, chain, FLAG_NONFINITE);
            }
            flags = p.flags;
            own = own_estimate(i, p);
            l = own.xyz;
            continue;
        }
        var s = collected;
        if j != NO_SLOT {
            let v = values_prev[j];
            if v.w == 0.0 {
                continue;
            }
            s += chain * v.xyz;
        } else if reached && !x_g_last {
            continue;
        }
        l += s;
        kept += 1u;
    }
    l /= f32(kept);
    represented[i] = own.w;
    var w = min((flags & RAYS_MASK) + rays_traced, RAYS_MASK) | (flags & FLAG_LOOP_LIMIT);
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    var difference = own.xyz;
    if retraced == 0u {
        difference -= bitcast<vec3<f32>>(path_film[i].xyz);
    }
    if (flags & FLAG_NONFINITE) != 0u || !finite(l) {
        w |= FLAG_NONFINITE;
        l = vec3<f32>(0.0);
    }
    if (flags & FLAG_NONFINITE) != 0u || !finite(difference) {
        difference = vec3<f32>(0.0);
    }
    film[i] = vec4<u32>(bitcast<vec3<u32>>(l), w);
    bias_film[i] = vec4<u32>(bitcast<vec3<u32>>(difference), 0u);
    flush_bvh_stats();
}
