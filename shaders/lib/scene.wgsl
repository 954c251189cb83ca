// Scene data shared by every kernel: triangles in BVH order, their shading
// data, BVH nodes, materials and the emitter table. Bindings 0..4 of every
// kernel that traces rays.


struct TriShading {
    // Vertex normals; n0.w holds the material index (bits), n1.w the
    // emitter sampling density per unit area (p(select) / area, 0 when the
    // triangle is not in the emitter table).
    n0: vec4<f32>,
    n1: vec4<f32>,
    n2: vec4<f32>,
}

struct Material {
    // rgb: baseColorFactor; w: diffuse lobe weight.
    base_color: vec4<f32>,
    // rgb: emitted radiance; w: 1 when emitting from both faces.
    emission: vec4<f32>,
    // x: mirror lobe weight, y: glass lobe weight, z: IOR.
    lobes: vec4<f32>,
}

struct Emitter {
    tri: u32,
    // Inclusive cumulative selection probability.
    cdf: f32,
}

// Per triangle: p0, e1 = p1 - p0, e2 = p2 - p0 (xyz).
@group(0) @binding(0) var<storage, read> tri_verts: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> tri_shading: array<TriShading>;
// Two vec4 per node (src/scene/bvh.rs, GpuNode): (lo.xyz, miss bits) and
// (hi.xyz, leaf bits). `miss` is the next node when this one is missed or
// finished (END after the last); `leaf` is 0 for an interior node (its
// first child is the next node), else first_triangle << 4 | count.
@group(0) @binding(2) var<storage, read> bvh_nodes: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> materials: array<Material>;
@group(0) @binding(4) var<storage, read> emitters: array<Emitter>;
