// Scene data shared by every kernel that traces rays: triangles in BVH
// order, their shading data, BVH nodes, materials, the emitter table, the
// punctual lights, the environment and the textures
// (src/render/gpu_scene.rs binds them by these names; `Material`, `Emitter`,
// `Light` and `BvhNode` come from the prelude).

// Arrays that can outgrow one binding (maxStorageBufferRange: 128 MiB on
// lavapipe) come in two halves; SPLIT_* says whether the second is in use and
// *_SPLIT is the index of its first element. A scene that fits one binding
// is specialised with SPLIT_* = false, which folds the test away.
override SPLIT_VERTS: bool = false;
override VERTS_SPLIT: u32 = 0u;
override SPLIT_SHADING: bool = false;
override SHADING_SPLIT: u32 = 0u;
override SPLIT_NODES: bool = false;
override NODES_SPLIT: u32 = 0u;

// Per triangle, three entries: p0, e1 = p1 - p0, e2 = p2 - p0 (xyz); w of
// the first holds its flags (bits): TRI_ALPHA where its material may let
// rays through.
@group(0) @binding(0) var<storage, read> tri_verts_a: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> tri_verts_b: array<vec4<f32>>;
// Per triangle, three entries: the vertex normals (xyz); w of the first
// holds the material index (bits), w of the second the emitter sampling
// density per unit area (p(select) / area, 0 when not in the emitter table).
@group(0) @binding(2) var<storage, read> tri_shading_a: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> tri_shading_b: array<vec4<f32>>;
// Two entries per node: a `BvhNode` (src/scene/bvh.rs) read as two vec4s
// by `bvh_node` in lib/bvh.wgsl.
@group(0) @binding(4) var<storage, read> bvh_nodes_a: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> bvh_nodes_b: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> materials: array<Material>;
// Emissive triangles and punctual lights, chosen by power (an entry whose
// `tri` has LIGHT_EMITTER set is light `tri & ~LIGHT_EMITTER`).
@group(0) @binding(7) var<storage, read> emitters: array<Emitter>;
@group(0) @binding(8) var<storage, read> lights: array<Light>;
// The environment (lib/environment.wgsl): its texels, rows top to bottom.
@group(0) @binding(9) var<storage, read> env_texels: array<vec4<f32>>;
// Its header (size, rotation, selection probability) and sampling tables.
@group(0) @binding(10) var<storage, read> env_cdf: array<f32>;
// Textures (lib/textures.wgsl): per triangle three entries, its corners'
// (u0, v0, u1, v1) of TEXCOORD_0 and _1; every texel, RGBA8; per texture
// (first texel, width, height, wrap and filter flags); per material its
// `MaterialTextures` (also its alpha mode).
@group(0) @binding(11) var<storage, read> tri_uvs: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read> tex_texels: array<u32>;
@group(0) @binding(13) var<storage, read> tex_info: array<vec4<u32>>;
@group(0) @binding(14) var<storage, read> material_textures: array<MaterialTextures>;
// Normal maps: per triangle three entries, its corners' unit tangents (xyz)
// and bitangent signs (w), glTF's TANGENT (src/scene/tangents.rs).
@group(0) @binding(15) var<storage, read> tri_tangents: array<vec4<f32>>;

fn tri_vert(i: u32) -> vec4<f32> {
    if SPLIT_VERTS && i >= VERTS_SPLIT {
        return tri_verts_b[i - VERTS_SPLIT];
    }
    return tri_verts_a[i];
}

fn tri_shading(i: u32) -> vec4<f32> {
    if SPLIT_SHADING && i >= SHADING_SPLIT {
        return tri_shading_b[i - SHADING_SPLIT];
    }
    return tri_shading_a[i];
}

fn bvh_word(i: u32) -> vec4<f32> {
    if SPLIT_NODES && i >= NODES_SPLIT {
        return bvh_nodes_b[i - NODES_SPLIT];
    }
    return bvh_nodes_a[i];
}
