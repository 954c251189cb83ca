// Textures of glTF materials (src/scene/texture.rs): a material's base
// colour (sRGB), metallic-roughness (blue: metallic, green: roughness,
// linear), emissive (sRGB) and KHR_materials_specular (alpha: weight;
// sRGB colour) textures scale its factors at the hit point,
// read at the corners' TEXCOORD set interpolated by the hit's barycentrics
// and mapped by KHR_texture_transform; texels are decoded (sRGB to linear)
// before bilinear filtering, or the nearest is taken when the sampler's
// magnification filter says so; wrap modes per axis. No mip-mapping: many
// samples a pixel average what a footprint would.

fn srgb_decode(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3<f32>(2.4)), c / 12.92, c <= vec3<f32>(0.04045));
}

// In float arithmetic: integer remainders are a loop over the lanes on
// lavapipe (no vector division), and the four bilinear taps take eight.
// Exact for |i| below 2^24 (where floats hold every integer); clamped besides.
fn wrap_texel(i: i32, n: i32, mode: u32) -> i32 {
    if mode == TEX_WRAP_CLAMP {
        return clamp(i, 0, n - 1);
    }
    let period = select(n, 2 * n, mode == TEX_WRAP_MIRROR);
    let fi = f32(i);
    let fp = f32(period);
    let p = clamp(i32(fi - fp * floor(fi / fp)), 0, period - 1);
    return select(p, period - 1 - p, p >= n);
}

fn fetch_texel(info: vec4<u32>, x: i32, y: i32, srgb: bool) -> vec4<f32> {
    let w = i32(info.y);
    let h = i32(info.z);
    let tx = wrap_texel(x, w, info.w & 3u);
    let ty = wrap_texel(y, h, (info.w >> 2u) & 3u);
    let c = unpack4x8unorm(tex_texels[info.x + u32(ty * w + tx)]);
    return select(c, vec4<f32>(srgb_decode(c.xyz), c.w), srgb);
}

fn sample_texture(t: u32, uv: vec2<f32>, srgb: bool) -> vec4<f32> {
    let info = tex_info[t];
    let size = vec2<f32>(f32(info.y), f32(info.z));
    if (info.w & TEX_NEAREST) != 0u {
        let p = vec2<i32>(floor(uv * size));
        return fetch_texel(info, p.x, p.y, srgb);
    }
    let f = uv * size - 0.5;
    let p = vec2<i32>(floor(f));
    let a = f - floor(f);
    let c00 = fetch_texel(info, p.x, p.y, srgb);
    let c10 = fetch_texel(info, p.x + 1, p.y, srgb);
    let c01 = fetch_texel(info, p.x, p.y + 1, srgb);
    let c11 = fetch_texel(info, p.x + 1, p.y + 1, srgb);
    return mix(mix(c00, c10, a.x), mix(c01, c11, a.x), a.y);
}

fn has_texture(slot: array<vec4<f32>, 2>) -> bool {
    return bitcast<u32>(slot[0].x) != NO_TEXTURE;
}

// Both TEXCOORD sets, (u0, v0, u1, v1), at barycentrics b of triangle
// `tri` (GPU order).
fn texcoords(tri: u32, b: vec2<f32>) -> vec4<f32> {
    let w = 1.0 - b.x - b.y;
    return w * tri_uvs[3u * tri] + b.x * tri_uvs[3u * tri + 1u] + b.y * tri_uvs[3u * tri + 2u];
}

// A texture slot's value at texture coordinates `uvs` (texcoords), or
// w < 0 where the slot has no texture.
fn texture_slot(slot: array<vec4<f32>, 2>, uvs: vec4<f32>, srgb: bool) -> vec4<f32> {
    if !has_texture(slot) {
        return vec4<f32>(-1.0);
    }
    let uv = select(uvs.xy, uvs.zw, bitcast<u32>(slot[0].y) == 1u);
    let m0 = slot[0].zw;
    let m1 = slot[1];
    let st = vec2<f32>(m0.x * uv.x + m0.y * uv.y + m1.x, m1.y * uv.x + m1.z * uv.y + m1.w);
    return sample_texture(bitcast<u32>(slot[0].x), st, srgb);
}

// GGX alpha of a roughness (gpu_scene::ggx_alpha).
fn roughness_alpha(r: f32) -> f32 {
    return select(0.0, max(r * r, ALPHA_MIN), r > 0.0);
}

// Material `index` with its textures applied at barycentrics b of `tri`.
fn textured(m: Material, index: u32, tri: u32, b: vec2<f32>) -> Material {
    let t = material_textures[index];
    if !(has_texture(t.base_color) || has_texture(t.metallic_roughness) || has_texture(t.emissive)
        || has_texture(t.specular) || has_texture(t.specular_color)) {
        return m;
    }
    let uvs = texcoords(tri, b);
    var out = m;
    let base = texture_slot(t.base_color, uvs, true);
    if base.w >= 0.0 {
        out.base_color = vec4<f32>(m.base_color.xyz * base.xyz, m.base_color.w);
    }
    let mr = texture_slot(t.metallic_roughness, uvs, false);
    if mr.w >= 0.0 {
        let metallic = t.factors.x * mr.z;
        out.base_color.w = roughness_alpha(t.factors.y * mr.y);
        out.lobes.x = metallic;
        out.lobes.y = (1.0 - metallic) * t.factors.z;
    }
    let e = texture_slot(t.emissive, uvs, true);
    if e.w >= 0.0 {
        out.emission = vec4<f32>(m.emission.xyz * e.xyz, m.emission.w);
    }
    // KHR_materials_specular: the layer's weight times the alpha of
    // specularTexture, its colour times specularColorTexture (sRGB).
    let s = texture_slot(t.specular, uvs, false);
    if s.w >= 0.0 {
        out.lobes.w = m.lobes.w * s.w;
    }
    let sc = texture_slot(t.specular_color, uvs, true);
    if sc.w >= 0.0 {
        out.specular = vec4<f32>(m.specular.xyz * sc.xyz, m.specular.w);
    }
    return out;
}

// The opacity of material `index` at barycentrics b of `tri`: its base
// colour factor's alpha times the base colour texture's; a MASK material
// is 1 at or above its cutoff and 0 below it.
fn opacity(index: u32, tri: u32, b: vec2<f32>) -> f32 {
    let t = material_textures[index];
    let mode = bitcast<u32>(t.alpha.x);
    if mode == ALPHA_OPAQUE {
        return 1.0;
    }
    var a = t.alpha.z;
    if has_texture(t.base_color) {
        // Alpha is linear: no sRGB decode.
        a *= texture_slot(t.base_color, texcoords(tri, b), false).w;
    }
    if mode == ALPHA_MASK {
        return select(0.0, 1.0, a >= t.alpha.y);
    }
    return a;
}

// True when a ray from `org` along `dir` passes through triangle `tri` at
// barycentrics b (a cut-out): a MASK material where its alpha is below
// the cutoff, a BLEND material with probability 1 - alpha, decided by a
// hash of the ray and the triangle (stochastic transparency: the same ray
// always decides the same way, as pipe casting's retraced camera segments
// need, and different rays independently).
fn cut_out(tri: u32, b: vec2<f32>, org: vec3<f32>, dir: vec3<f32>) -> bool {
    let index = bitcast<u32>(tri_shading(3u * tri).w);
    let a = opacity(index, tri, b);
    if a >= 1.0 {
        return false;
    }
    let o = bitcast<vec3<u32>>(org);
    let d = bitcast<vec3<u32>>(dir);
    let h = pcg_hash(tri ^ pcg_hash(d.x ^ pcg_hash(d.y ^ pcg_hash(d.z ^ pcg_hash(o.x ^ pcg_hash(o.y ^ pcg_hash(o.z)))))));
    return f32(h >> 8u) * (1.0 / 16777216.0) >= a;
}
