// Sampling routines and small geometric helpers.

const PI: f32 = 3.14159265358979;
const INV_PI: f32 = 0.318309886183791;

// An orthonormal basis around n (Duff et al. 2017).
fn basis(n: vec3<f32>) -> mat3x3<f32> {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    let t = vec3<f32>(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    let bt = vec3<f32>(b, s + n.y * n.y * a, -n.y);
    return mat3x3<f32>(t, bt, n);
}

// Cosine-weighted hemisphere around n; pdf = cos / pi.
fn sample_cosine(n: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    let r = sqrt(u1);
    let phi = 2.0 * PI * u2;
    let z = sqrt(max(0.0, 1.0 - u1));
    return basis(n) * vec3<f32>(r * cos(phi), r * sin(phi), z);
}

// Uniform point on a triangle, as barycentrics (b1, b2).
fn sample_triangle(u1: f32, u2: f32) -> vec2<f32> {
    let su = sqrt(u1);
    return vec2<f32>(1.0 - su, u2 * su);
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let a2 = a * a;
    return a2 / (a2 + b * b);
}

// Unpolarised Fresnel reflectance of a smooth dielectric; `eta` = eta_t / eta_i.
// Returns (F, cos_t), cos_t = 0 under total internal reflection.
fn fresnel_dielectric(cos_i: f32, eta: f32) -> vec2<f32> {
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return vec2<f32>(1.0, 0.0);
    }
    let cos_t = sqrt(1.0 - sin2_t);
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    return vec2<f32>(0.5 * (rs * rs + rp * rp), cos_t);
}

// Moves a ray origin off a surface, along the side normal `n`, by an amount
// relative to the point's magnitude (a few ulps) plus the scene's own scale,
// so that no absolute epsilon ties the renderer to one scene size.
fn offset_origin(p: vec3<f32>, n: vec3<f32>, scene_eps: f32) -> vec3<f32> {
    let m = max(max(abs(p.x), abs(p.y)), abs(p.z));
    return p + n * (m * 2.0e-6 + scene_eps);
}
