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

// A vertex's cells on the adaptive grid: the side (a share of the cube's)
// of cells that match the vertex's footprint, graph.footprint x (its
// distance from the camera) x growth^vertex, within a factor of two:
// graph.reference_footprint (the footprint at the scene's centre, within
// 1 / MAX_GRID and 1) times 2^level_offset, level_offset the nearest
// integer (within -8 ..= 7, and no finer than MAX_GRID cells per axis), so
// that a view at one distance gets the cells it asks for exactly. A
// point's level depends on where it is (and, with growth above 1, on its
// index along the path), not on the path that reached it, so records from
// paths of any length share its joints.
struct Level {
    offset: i32,
    side: f32,
}

fn footprint_level(p: vec3<f32>, vertex: u32) -> Level {
    let f = graph.footprint * distance(p, params.cam_origin.xyz) * pow(graph.growth, f32(vertex));
    let r = graph.reference_footprint;
    let finest = ceil(log2(1.0 / (f32(MAX_GRID) * r)));
    let offset = clamp(round(log2(max(f, 1e-30) / r)), max(-8.0, finest), 7.0);
    return Level(i32(offset), r * exp2(offset));
}

// The cells a vertex at p falls in (`vertex` its index along the path, as
// for `joint_key`): the key's kind and level, cells per axis, and the scale
// from scene units to cells (1 / scale is a cell's side).
struct Cells {
    kind: u32,
    level: u32,
    n: u32,
    scale: f32,
}

fn vertex_cells(p: vec3<f32>, vertex: u32) -> Cells {
    if graph.footprint > 0.0 {
        let l = footprint_level(p, vertex);
        let n = min(u32(ceil(1.0 / l.side)), MAX_GRID);
        return Cells(KEY_KIND_ADAPTIVE, u32(l.offset + 8), n, graph.grid_scale / l.side);
    }
    return Cells(KEY_KIND_UNIFORM, 0u, graph.grid_n, graph.grid_scale);
}

// The joint key of a diffuse vertex: its cell and normal bucket, and the
// half of the samples its path belongs to (`half`: 0 or 1, the sample's
// parity with graph.halves; KEY_HALF in the key), or in per-vertex mode its
// path and index (`vertex` counts from 0 along the path, including the one
// past the depth budget).
fn joint_key(sp: SurfacePoint, path: u32, vertex: u32, half: u32) -> vec2<u32> {
    return joint_key_in(sp, path, vertex, half, vertex_cells(sp.p, vertex));
}

// The half of the samples sample `sample`'s path belongs to.
fn sample_half(sample: u32) -> u32 {
    return select(0u, sample & 1u, graph.halves != 0u);
}

// `joint_key` with the vertex's cells already known.
fn joint_key_in(sp: SurfacePoint, path: u32, vertex: u32, half: u32, cells: Cells) -> vec2<u32> {
    if graph.per_vertex != 0u {
        let high = (KEY_KIND_VERTEX << KEY_KIND_SHIFT) | (path >> 20u);
        return tagged_key(high, ((path & 0xfffffu) << 11u) | vertex);
    }
    var q = (sp.p - graph.grid_lo.xyz) * cells.scale;
    if graph.jitter != 0u {
        q += cell_jitter(path, vertex);
    }
    let c = vec3<u32>(clamp(floor(q), vec3<f32>(0.0), vec3<f32>(f32(cells.n - 1u))));
    var bucket = 0u;
    if graph.normal_buckets > 1u {
        let a = abs(sp.ng);
        let axis = select(select(2u, 1u, a.y >= a.z), 0u, a.x >= a.y && a.x >= a.z);
        bucket = 2u * axis + select(0u, 1u, sp.ng[axis] < 0.0);
    }
    return cell_key(cells.kind, cells.level, c, bucket) | vec2<u32>(half * KEY_HALF, 0u);
}
