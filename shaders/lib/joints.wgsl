// The joint a diffuse vertex belongs to: its cell of the graph's grid and
// its normal bucket (docs/pipe-casting.md, "The graph"). Kernels that
// include this declare `graph` (GraphParams).

// A vertex's offset in cells, uniform in [-1/2, 1/2)^3, from a hash of its
// path, its index along the path and the seed: deterministic per seed, and
// apart from the walk's random stream, so the paths stay the path tracer's.
fn cell_jitter(path: u32, vertex: u32) -> vec3<f32> {
    let h = pcg_hash(path ^ pcg_hash(vertex ^ pcg_hash(graph.seed ^ 0x6a09e667u)));
    let u = vec3<u32>(h, pcg_hash(h), pcg_hash(h ^ 0x85ebca6bu)) >> vec3<u32>(8u);
    return vec3<f32>(u) * (1.0 / 16777216.0) - 0.5;
}

// The joint key of a diffuse vertex: 1 + its cell and normal bucket, or in
// per-vertex mode 1 + its global vertex number (`vertex` counts from 0 along
// the path, including the one past the depth budget).
fn joint_key(sp: SurfacePoint, path: u32, vertex: u32) -> u32 {
    if graph.per_vertex != 0u {
        return 1u + path * (graph.vertex_slots + 1u) + vertex;
    }
    let g = graph.grid_n;
    var q = (sp.p - graph.grid_lo.xyz) * graph.grid_scale;
    if graph.jitter != 0u {
        q += cell_jitter(path, vertex);
    }
    let c = vec3<u32>(clamp(floor(q), vec3<f32>(0.0), vec3<f32>(f32(g - 1u))));
    var bucket = 0u;
    if graph.normal_buckets > 1u {
        let a = abs(sp.ng);
        let axis = select(select(2u, 1u, a.y >= a.z), 0u, a.x >= a.y && a.x >= a.z);
        bucket = 2u * axis + select(0u, 1u, sp.ng[axis] < 0.0);
    }
    return 1u + ((c.x * g + c.y) * g + c.z) * graph.normal_buckets + bucket;
}
