// Pipe casting, pass 1 (graph building): the path tracer's paths for the
// same seed (the same camera rays, lobe choices, next-event samples and
// Russian roulette), but where the path tracer adds each contribution to the
// pixel, this kernel records it at the joint of the diffuse vertex it
// belongs to. docs/pipe-casting.md derives the estimator; in its terms, for
// the diffuse vertices x_1 .. x_m of a path and the specular chains between
// them:
//   pixel record:  E_0 (what the camera's chain collects before x_1),
//                  T_0 = S_0 a_1 and j(x_1);
//   vertex x_k:    D_k = its next-event sample (per unit albedo, power
//                  heuristic) + the emission its BSDF ray reaches through
//                  the following specular chain (BSDF-side MIS weight), and
//                  an edge to j(x_(k+1)) with T_k = S_k a_(k+1),
// S_k being the chain's throughput (mirror colours, glass factors, Russian
// roulette's 1/q). Mirrors and glass never get joints. x_k records only
// while a next-event sample is allowed (segment < light depth), but the
// ray of the last segment is cast anyway, so the edge to the vertex it
// reaches is kept: other paths may have records at that joint.
//
// A path's records sit at fixed slots (path * VERTEX_SLOTS + k - 1), so the
// later passes can sum every joint's records in a fixed order.

// Per path, two entries: (E_0 bits, j(x_1)) and (T_0 bits, rays | flags).
@group(0) @binding(8) var<storage, read_write> pixel_records: array<vec4<u32>>;
// Per vertex record, two entries: (D bits, destination joint) and (T bits, 0).
@group(0) @binding(9) var<storage, read_write> vertex_records: array<vec4<u32>>;
// Per vertex record: its joint (the sort key); graph.invalid_key when unused.
@group(0) @binding(10) var<storage, read_write> record_joints: array<u32>;
@group(0) @binding(11) var<storage, read_write> table: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> status: array<atomic<u32>>;

struct GraphParams {
    // The joint grid: cell = floor((p - grid_lo) * grid_scale), grid_n per axis.
    grid_lo: vec4<f32>,
    grid_scale: f32,
    grid_n: u32,
    // 6 (dominant axis and sign of the normal) or 1 (position only).
    normal_buckets: u32,
    // 1: every vertex is a joint of its own (keys from its path and index).
    per_vertex: u32,
    table_mask: u32,
    max_probe: u32,
    // Record slots per path: light depth - 1 (at least 1).
    vertex_slots: u32,
    invalid_key: u32,
}

@group(0) @binding(13) var<storage, read> graph: GraphParams;


// The joint key of a diffuse vertex: 1 + its cell and normal bucket, or in
// per-vertex mode 1 + its global vertex number (`vertex` counts from 0 along
// the path, including the one past the depth budget).
fn joint_key(sp: SurfacePoint, path: u32, vertex: u32) -> u32 {
    if graph.per_vertex != 0u {
        return 1u + path * (graph.vertex_slots + 1u) + vertex;
    }
    let g = graph.grid_n;
    let c = vec3<u32>(clamp(floor((sp.p - graph.grid_lo.xyz) * graph.grid_scale), vec3<f32>(0.0), vec3<f32>(f32(g - 1u))));
    var bucket = 0u;
    if graph.normal_buckets > 1u {
        let a = abs(sp.ng);
        let axis = select(select(2u, 1u, a.y >= a.z), 0u, a.x >= a.y && a.x >= a.z);
        bucket = 2u * axis + select(0u, 1u, sp.ng[axis] < 0.0);
    }
    return 1u + ((c.x * g + c.y) * g + c.z) * graph.normal_buckets + bucket;
}

// A full table (NO_SLOT) is counted in `status`; the host then grows the
// table and traces the batch again, so such records are never used.
fn joint_of(sp: SurfacePoint, path: u32, vertex: u32) -> u32 {
    return insert_key(joint_key(sp, path, vertex), graph.table_mask, graph.max_probe, &loop_iterations);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = gid.x + gid.y * groups.x * 64u;
    if index >= params.pixel_count * params.sample_count {
        return;
    }
    let pixel = params.pixel_offset + index % params.pixel_count;
    let sample = params.sample_start + index / params.pixel_count;
    let path = sample * params.width * params.height + pixel;
    let first_record = index * graph.vertex_slots;
    var rng = rng_new(pixel, sample, params.seed);
    var dir = camera_ray(pixel, sample);
    var org = params.cam_origin.xyz;
    var beta = vec3<f32>(1.0);
    // Throughput since the open vertex (the camera first), and what that
    // vertex has collected so far.
    var chain = vec3<f32>(1.0);
    var acc = vec3<f32>(0.0);
    // Diffuse vertices opened so far; the open one is the last (0 = camera).
    var vertices = 0u;
    var open = true;
    var j1 = NO_JOINT;
    var t0 = vec3<f32>(0.0);
    var e0 = vec3<f32>(0.0);
    var finite_path = true;
    var edges = 0u;
    var bsdf_pdf = 0.0;
    for (var segment = 1u; segment <= params.max_depth; segment++) {
        let a = arrive(org, dir, bsdf_pdf);
        if a.hit.tri == NO_HIT {
            acc += chain * params.background.xyz;
            break;
        }
        let sp = a.sp;
        let m = a.m;
        acc += chain * a.le;
        let last = segment == params.max_depth;
        if !last {
            let q = survival(segment, beta);
            if q < 1.0 {
                if rng_next(&rng) >= q {
                    break;
                }
                beta /= q;
                chain /= q;
            }
        }
        let lobe = choose_lobe(m, rng_next(&rng));
        if lobe == LOBE_DIFFUSE {
            // Close the open vertex with an edge to this one's joint.
            let j = joint_of(sp, path, vertices);
            let t = chain * m.base_color.xyz;
            finite_path = finite_path && finite(acc) && finite(t);
            if vertices == 0u {
                e0 = acc;
                t0 = t;
                j1 = j;
            } else {
                edges += 1u;
                let r = 2u * (first_record + vertices - 1u);
                vertex_records[r] = vec4<u32>(bitcast<vec3<u32>>(acc), j);
                vertex_records[r + 1u] = vec4<u32>(bitcast<vec3<u32>>(t), 0u);
            }
            open = false;
            if last {
                break;
            }
            vertices += 1u;
            record_joints[first_record + vertices - 1u] = j;
            open = true;
            chain = vec3<f32>(1.0);
            acc = vec3<f32>(0.0);
            if HAS_EMITTERS && params.emitter_count > 0u {
                acc = sample_direct(sp, &rng);
            }
        }
        if last {
            break;
        }
        let b = bounce(sp, m, lobe, dir, &rng);
        if !b.ok {
            break;
        }
        beta *= b.weight;
        if lobe != LOBE_DIFFUSE {
            chain *= b.weight;
        }
        dir = b.dir;
        org = b.org;
        bsdf_pdf = b.pdf;
        if all(beta == vec3<f32>(0.0)) {
            break;
        }
    }
    // The open vertex ends without an edge.
    if open {
        finite_path = finite_path && finite(acc);
        if vertices == 0u {
            e0 = acc;
        } else {
            let r = 2u * (first_record + vertices - 1u);
            vertex_records[r] = vec4<u32>(bitcast<vec3<u32>>(acc), NO_JOINT);
            vertex_records[r + 1u] = vec4<u32>(0u);
        }
    }
    // Non-finite paths are counted and dropped whole: none of their records
    // reaches a joint.
    var w = min(rays_traced, RAYS_MASK);
    var used = vertices;
    if !finite_path {
        w |= FLAG_NONFINITE;
        used = 0u;
        e0 = vec3<f32>(0.0);
        j1 = NO_JOINT;
    }
    for (var k = used; k < graph.vertex_slots; k++) {
        record_joints[first_record + k] = graph.invalid_key;
    }
    if used > 0u {
        w |= FLAG_FIRST_RECORD;
        atomicAdd(&status[STATUS_RECORDS], used);
        atomicAdd(&status[STATUS_EDGES], edges);
    }
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    flush_probe_length();
    pixel_records[2u * index] = vec4<u32>(bitcast<vec3<u32>>(e0), j1);
    pixel_records[2u * index + 1u] = vec4<u32>(bitcast<vec3<u32>>(t0), w);
}
