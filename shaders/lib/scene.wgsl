// Scene data shared by every kernel that traces rays: triangles in BVH
// order, their shading data, BVH nodes, materials, the emitter table, the
// punctual lights, the environment and the textures
// (src/render/gpu_scene.rs binds them by these names; `Material`, `Emitter`,
// `Light` and `WideNode` come from the prelude).

// Arrays that can outgrow one binding (maxStorageBufferRange: 128 MiB on
// lavapipe) come in up to four parts (the nodes in up to two): *_PARTS says
// how many are in use and *_AT_k is the index of part k's first element. A
// scene that fits one binding is specialised with *_PARTS = 1, which folds
// the tests away (lavapipe runs both sides of a branch, so each part in use
// costs a load). The overrides are declared in the prelude, from
// src/render/gpu_scene.rs.

// Per triangle, three entries: p0, e1 = p1 - p0, e2 = p2 - p0 (xyz); w of
// the first holds its flags (bits): TRI_ALPHA where its material may let
// rays through.
@group(0) @binding(0) var<storage, read> tri_verts_0: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> tri_verts_1: array<vec4<f32>>;
@group(0) @binding(32) var<storage, read> tri_verts_2: array<vec4<f32>>;
@group(0) @binding(33) var<storage, read> tri_verts_3: array<vec4<f32>>;
// Per triangle, three entries: the vertex normals (xyz); w of the first
// holds the material index (bits), w of the second the emitter sampling
// density per unit area (p(select) / area, 0 when not in the emitter table).
@group(0) @binding(2) var<storage, read> tri_shading_0: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> tri_shading_1: array<vec4<f32>>;
@group(0) @binding(34) var<storage, read> tri_shading_2: array<vec4<f32>>;
@group(0) @binding(35) var<storage, read> tri_shading_3: array<vec4<f32>>;
// Five entries per node: a `WideNode` (src/scene/wide_bvh.rs) read as five
// vec4s by `wide_node` in lib/bvh.wgsl.
@group(0) @binding(4) var<storage, read> bvh_nodes_0: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> bvh_nodes_1: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> materials: array<Material>;
// Emissive triangles and punctual lights, chosen by power (an entry whose
// `tri` has LIGHT_EMITTER set is light `tri & ~LIGHT_EMITTER`).
@group(0) @binding(7) var<storage, read> emitters: array<Emitter>;
@group(0) @binding(8) var<storage, read> lights: array<Light>;
// The environment (lib/environment.wgsl): its texels, rows top to bottom.
@group(0) @binding(9) var<storage, read> env_texels: array<vec4<f32>>;
// Its header (size, rotation, selection probability) and sampling tables.
struct EnvironmentTable {
    header: EnvironmentHeader,
    cdf: array<f32>,
}
@group(0) @binding(10) var<storage, read> env_table: EnvironmentTable;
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
    if VERTS_PARTS > 3u && i >= VERTS_AT_3 {
        return tri_verts_3[i - VERTS_AT_3];
    }
    if VERTS_PARTS > 2u && i >= VERTS_AT_2 {
        return tri_verts_2[i - VERTS_AT_2];
    }
    if VERTS_PARTS > 1u && i >= VERTS_AT_1 {
        return tri_verts_1[i - VERTS_AT_1];
    }
    return tri_verts_0[i];
}

fn tri_shading(i: u32) -> vec4<f32> {
    if SHADING_PARTS > 3u && i >= SHADING_AT_3 {
        return tri_shading_3[i - SHADING_AT_3];
    }
    if SHADING_PARTS > 2u && i >= SHADING_AT_2 {
        return tri_shading_2[i - SHADING_AT_2];
    }
    if SHADING_PARTS > 1u && i >= SHADING_AT_1 {
        return tri_shading_1[i - SHADING_AT_1];
    }
    return tri_shading_0[i];
}

fn bvh_word(i: u32) -> vec4<f32> {
    if NODES_PARTS > 1u && i >= NODES_AT_1 {
        return bvh_nodes_1[i - NODES_AT_1];
    }
    return bvh_nodes_0[i];
}
