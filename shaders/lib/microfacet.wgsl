// The GGX (Trowbridge-Reitz) microfacet lobe of glTF's metallic-roughness
// BRDF (glTF 2.0, Appendix B): the distribution D with alpha = roughness^2,
// Smith's height-correlated masking-shadowing G2 (the specification's
// V_GGX = G2 / (4 |n.l| |n.v|)), Schlick's Fresnel, and sampling of the
// visible normals (Heitz 2018), so that a sample's weight f cos / pdf is
// F G2 / G1(v). Directions are in the shading frame (z along the normal).
// docs/materials.md derives the estimator; tests/materials.rs checks it
// against a quadrature of the specification's formulas and chi-squares
// its sampling through shaders/bsdf_probe.wgsl.

fn ggx_d(cos_h: f32, a2: f32) -> f32 {
    let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * t * t);
}

// Smith's Lambda of a direction at cosine `c` (> 0) to the normal.
fn ggx_lambda(c: f32, a2: f32) -> f32 {
    let c2 = c * c;
    return 0.5 * (sqrt(1.0 + a2 * max(0.0, 1.0 - c2) / c2) - 1.0);
}

// Schlick's Fresnel with reflectance f0 at normal incidence.
fn schlick(f0: vec3<f32>, c: f32) -> vec3<f32> {
    let m = 1.0 - clamp(c, 0.0, 1.0);
    let m2 = m * m;
    return f0 + (1.0 - f0) * (m2 * m2 * m);
}

// A microfacet normal distributed as the normals visible from `v`
// (v.z > 0), D_v(h) = G1(v) max(0, v.h) D(h) / v.z.
fn ggx_sample_visible(v: vec3<f32>, alpha: f32, u1: f32, u2: f32) -> vec3<f32> {
    let vh = normalize(vec3<f32>(alpha * v.x, alpha * v.y, v.z));
    let len2 = vh.x * vh.x + vh.y * vh.y;
    let t1 = select(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(-vh.y, vh.x, 0.0) * inverseSqrt(max(len2, 1e-30)), len2 > 0.0);
    let t2 = cross(vh, t1);
    let r = sqrt(u1);
    let phi = 2.0 * PI * u2;
    let p1 = r * cos(phi);
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * sqrt(max(0.0, 1.0 - p1 * p1)) + s * r * sin(phi);
    let nh = p1 * t1 + p2 * t2 + sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2)) * vh;
    return normalize(vec3<f32>(alpha * nh.x, alpha * nh.y, max(1e-7, nh.z)));
}

// The lobe at (v, l), both above the surface: (D G2 / (4 v.z), pdf) where
// the first times the Fresnel factor is f cos_l, and pdf = G1(v) D / (4 v.z)
// is the solid-angle density of l = reflect(-v, h) for h sampled by
// ggx_sample_visible.
fn ggx_eval(v: vec3<f32>, l: vec3<f32>, alpha: f32) -> vec2<f32> {
    let h = normalize(v + l);
    let a2 = alpha * alpha;
    let d = ggx_d(h.z, a2);
    let lv = ggx_lambda(v.z, a2);
    let ll = ggx_lambda(l.z, a2);
    let q = d / (4.0 * v.z);
    return vec2<f32>(q / (1.0 + lv + ll), q / (1.0 + lv));
}
