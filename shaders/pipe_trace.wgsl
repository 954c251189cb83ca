// Pipe casting's trace (graph building): the path tracer's paths for the
// same seed (lib/walk.wgsl: the same camera rays, lobe choices, next-event
// samples and Russian roulette), but where the path tracer adds each contribution to the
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
// S_k being the chain's throughput (mirror colours, glass factors, glossy
// lobes' weights, Russian roulette's 1/q; a_k is the base's albedo). Mirrors,
// glass and glossy vertices never get joints: a glossy vertex's next-event
// sample joins what the open vertex collects (walk_light). x_k records only
// while a next-event sample is allowed (segment < light depth), but the
// ray of the last segment is cast anyway, so the edge to the vertex it
// reaches is kept: other paths may have records at that joint.
//
// A path's records sit at fixed slots (path * VERTEX_SLOTS + k - 1), so the
// later passes can sum every joint's records in a fixed order. With short
// segments on (graph.short_segments > 0), an edge whose next vertex has a
// record of its own and lies within graph.short_segments cell sides of x_k
// (the side of x_k's cell) is flagged SHORT_EDGE, and that next record
// SHORT_TARGET: the sweeps then take the edge's value from the path's next
// record instead of its joint (pipe_sweep.wgsl).

// Per path, two entries: (E_0 bits, j(x_1)) and (T_0 bits, rays | flags).
@group(0) @binding(16) var<storage, read_write> pixel_records: array<PixelRecord>;
// Per vertex record, two entries: (D bits, destination joint) and (T bits,
// SHORT_EDGE | SHORT_TARGET flags).
@group(0) @binding(17) var<storage, read_write> vertex_records: array<VertexRecord>;
// Per vertex record: its joint (the sort key); graph.invalid_key when unused.
@group(0) @binding(18) var<storage, read_write> record_joints: array<u32>;
// Two words per slot (lib/hash.wgsl).
@group(0) @binding(19) var<storage, read_write> table: array<atomic<u32>>;
@group(0) @binding(20) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(21) var<storage, read> graph: GraphParams;
// Per path: the path tracer's estimate of this very path (f32 bits; w the
// rays and the loop-limit flag of the pixel record), E_0 + sum_k (T_0 ... T_(k-1)) D_k,
// unbiased, which the resolve turns into the bias estimate's film
// (pipe_resolve.wgsl), or which the host takes from the bias film of a
// graph's kept segments.
@group(0) @binding(22) var<storage, read_write> path_film: array<vec4<u32>>;
// One bit per path of the batch (zeroed before the trace): set for a path
// dropped as non-finite, for the resolve of a kept segment, which traces
// the path's camera sample again instead of reading its pixel record.
@group(0) @binding(23) var<storage, read_write> dropped: array<atomic<u32>>;

// A full table (NO_SLOT) is counted in `status`; the host then grows the
// table and traces the batch again, so such records are never used. Once
// any invocation has found the table full, the others stop probing it
// (each probe of a full table walks up to `max_probe` slots).
fn joint_of(sp: SurfacePoint, vertex: u32, cells: Cells) -> u32 {
    if atomicLoad(&status[STATUS_TABLE_FULL]) != 0u {
        return NO_SLOT;
    }
    return insert_key(joint_key_in(sp, path, vertex, half, cells), graph.table_mask, graph.max_probe, &loop_iterations);
}

// The path's bookkeeping, kept by the walk's hooks.
// Its global number, the half of the samples it belongs to, and its
// first record slot.
var<private> path: u32;
var<private> half: u32;
var<private> first_record: u32;
// Throughput since the open vertex (the camera first), and what that
// vertex has collected so far.
var<private> chain: vec3<f32>;
var<private> acc: vec3<f32>;
// Diffuse vertices opened so far; the open one is the last (0 = camera).
var<private> vertices: u32;
var<private> open: bool;
// The pixel record: x_1's joint, T_0 and E_0.
var<private> j1: u32;
var<private> t0: vec3<f32>;
var<private> e0: vec3<f32>;
var<private> finite_path: bool;
// The throughput from the camera to the open vertex (T_0 ... T_(k-1)) and
// the path tracer's sum so far.
var<private> beta: vec3<f32>;
var<private> l_path: vec3<f32>;
var<private> edges: u32;
var<private> short_edges: u32;
// The open vertex's position and cell side (for short segments), and
// whether it is the next vertex of a short edge.
var<private> open_p: vec3<f32>;
var<private> open_side: f32;
var<private> short_target: bool;

fn walk_escaped(le: vec3<f32>) {
    acc += chain * le;
}

fn walk_emission(le: vec3<f32>) {
    acc += chain * le;
}

fn walk_roulette(q: f32) {
    chain /= q;
}

fn walk_done() -> bool {
    return false;
}

fn walk_chain(factor: vec3<f32>) {
    chain *= factor;
}

fn walk_light(l: vec3<f32>) {
    acc += chain * l;
}

// Closes the open vertex with an edge to this one's joint, then (unless the
// depth allows no further segment) opens this one with its next-event sample.
fn walk_diffuse(sp: SurfacePoint, m: Material, albedo: vec3<f32>, dir: vec3<f32>, last: bool, rng: ptr<function, Rng>) {
    let cells = vertex_cells(sp.p, vertices);
    let j = joint_of(sp, vertices, cells);
    let t = chain * albedo;
    finite_path = finite_path && finite(acc) && finite(t);
    // Short: this vertex gets a record of its own and lies within
    // graph.short_segments cell sides of the open one.
    let short = vertices > 0u && !last && graph.short_segments > 0.0
        && distance(sp.p, open_p) < graph.short_segments * open_side;
    if vertices == 0u {
        e0 = acc;
        t0 = t;
        // Reached by the last segment (after a specular chain), x_1 sends
        // nothing on within the light depth: the pixel reads no joint.
        j1 = select(j, NO_JOINT, last);
        l_path = acc;
    } else {
        l_path += beta * acc;
        edges += 1u;
        short_edges += u32(short);
        let flags = select(0u, SHORT_EDGE, short) | select(0u, SHORT_TARGET, short_target);
        vertex_records[first_record + vertices - 1u] = VertexRecord(acc, j, t, flags);
    }
    beta = select(t, beta * t, vertices > 0u);
    open = false;
    if last {
        return;
    }
    short_target = short;
    if graph.short_segments > 0.0 {
        open_p = sp.p;
        open_side = 1.0 / cells.scale;
    }
    vertices += 1u;
    record_joints[first_record + vertices - 1u] = j;
    open = true;
    chain = vec3<f32>(1.0);
    acc = vec3<f32>(0.0);
    if HAS_EMITTERS && params.emitter_count > 0u {
        acc = sample_direct(sp, m, LOBE_DIFFUSE, dir, rng);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = task(gid, groups);
    if !t.valid {
        return;
    }
    let index = t.index;
    path = t.sample * params.width * params.height + t.pixel;
    half = sample_half(t.sample);
    first_record = index * graph.vertex_slots;
    chain = vec3<f32>(1.0);
    open = true;
    j1 = NO_JOINT;
    finite_path = true;
    short_target = false;
    var rng = rng_new(t.pixel, t.sample, params.seed);
    random_walk(t.pixel, t.sample, &rng);
    // The open vertex ends without an edge.
    if open {
        finite_path = finite_path && finite(acc);
        if vertices == 0u {
            e0 = acc;
            l_path = acc;
        } else {
            l_path += beta * acc;
            let flags = select(0u, SHORT_TARGET, short_target);
            vertex_records[first_record + vertices - 1u] = VertexRecord(acc, NO_JOINT, vec3<f32>(0.0), flags);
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
        atomicOr(&dropped[index / 32u], 1u << (index % 32u));
    }
    if !finite_path || !finite(l_path) {
        l_path = vec3<f32>(0.0);
    }
    for (var k = used; k < graph.vertex_slots; k++) {
        record_joints[first_record + k] = graph.invalid_key;
    }
    if used > 0u {
        w |= FLAG_FIRST_RECORD;
        atomicAdd(&status[STATUS_RECORDS], used);
        atomicAdd(&status[STATUS_EDGES], edges);
        if short_edges > 0u {
            atomicAdd(&status[STATUS_SHORT_EDGES], short_edges);
        }
    }
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    flush_probe_length();
    flush_bvh_stats();
    pixel_records[index] = PixelRecord(e0, j1, t0, w);
    path_film[index] = vec4<u32>(bitcast<vec3<u32>>(l_path), w & ~FLAG_NONFINITE);
}
