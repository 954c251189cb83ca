// Unidirectional path tracer: one invocation per (pixel, sample), writing
// that sample's radiance to the film. One path per invocation also keeps each
// invocation's loop iterations far below llvmpipe's per-invocation limit of
// 65535 (past which it silently ends loops); a flag reports any invocation
// that came near it. No atomics: each invocation's counts travel with its
// film entry, and the host adds them up.
//
// Estimator (light depth D = most segments per path, camera ray included,
// as Mitsuba's max_depth): for segments k = 1..D the path x0 (camera),
// x1, ..., xk is extended by sampling one BSDF lobe at each vertex, the lobe
// chosen with probability equal to its weight, so throughput picks up
// f cos / pdf = the lobe's reflectance. Emission reached by segment k is
// added with throughput; after a diffuse vertex it is weighted by the power
// heuristic against next-event estimation. At each diffuse vertex x_j with
// j < D, next-event estimation samples an emitter point y (triangle chosen by
// emitted power, point uniform on it) and adds
//     beta * albedo/pi * Le(y) * cos_x * cos_y / |x - y|^2 / p_A(y) * w_light,
// a path of j + 1 segments. So D = 1 sees emitters only, D = 2 adds direct
// light, and each further unit one more bounce. Escaping rays collect the
// constant background radiance (with MIS weight 1: it is never light-sampled).
// Specular (mirror, glass) vertices get no next-event sample and pass the
// emission that their ray reaches with weight 1; a specular direction below
// the geometric surface (possible with shading normals) ends the path.
// Russian roulette (off unless rr_depth > 0), from segment rr_depth on,
// continues with probability q = min(max(beta), 0.95) and divides beta by q.

override HAS_MIRROR: bool = true;
override HAS_GLASS: bool = true;
override HAS_EMITTERS: bool = true;

struct Params {
    cam_origin: vec4<f32>,
    // Scaled so that a pixel's film position (sx, sy) in [-1, 1] maps to the
    // direction forward + sx * right + sy * up.
    cam_right: vec4<f32>,
    cam_up: vec4<f32>,
    cam_forward: vec4<f32>,
    background: vec4<f32>,
    width: u32,
    height: u32,
    // This dispatch covers pixels [pixel_offset, pixel_offset + pixel_count)
    // and samples [sample_start, sample_start + sample_count).
    pixel_offset: u32,
    pixel_count: u32,
    sample_start: u32,
    sample_count: u32,
    seed: u32,
    max_depth: u32,
    emitter_count: u32,
    // First segment at which Russian roulette may end a path; 0 = never.
    rr_depth: u32,
    scene_eps: f32,
}

var<immediate> params: Params;

// Per invocation: the radiance (f32 bits) and, in w, the rays it traced
// (low 24 bits) with the flags below.
@group(0) @binding(8) var<storage, read_write> film: array<vec4<u32>>;

const FLAG_NONFINITE: u32 = 0x40000000u;
const FLAG_LOOP_LIMIT: u32 = 0x80000000u;
const LOOP_GUARD: u32 = 60000u;

var<private> rays_traced: u32;
// Loop iterations this invocation ran (BVH steps and path segments).
var<private> loop_iterations: u32;

struct SurfacePoint {
    p: vec3<f32>,
    // Geometric and shading normals, both on the side the ray came from.
    ng: vec3<f32>,
    ns: vec3<f32>,
    // True when the ray hit the triangle's front face.
    front: bool,
    material: u32,
    emitter_pdf_area: f32,
}

fn surface_point(hit: Hit, org: vec3<f32>, dir: vec3<f32>) -> SurfacePoint {
    let p0 = tri_vert(3u * hit.tri).xyz;
    let e1 = tri_vert(3u * hit.tri + 1u).xyz;
    let e2 = tri_vert(3u * hit.tri + 2u).xyz;
    let n0 = tri_shading(3u * hit.tri);
    let n1 = tri_shading(3u * hit.tri + 1u);
    let n2 = tri_shading(3u * hit.tri + 2u);
    let w = 1.0 - hit.u - hit.v;
    var ng = normalize(cross(e1, e2));
    var ns = normalize(w * n0.xyz + hit.u * n1.xyz + hit.v * n2.xyz);
    if dot(ns, ng) < 0.0 {
        ns = -ns;
    }
    let front = dot(dir, ng) < 0.0;
    if !front {
        ng = -ng;
        ns = -ns;
    }
    let p = p0 + hit.u * e1 + hit.v * e2;
    return SurfacePoint(p, ng, ns, front, bitcast<u32>(n0.w), n1.w);
}

// `emission` is a material's emission field (rgb radiance, w = two-sided).
fn emitted(emission: vec4<f32>, front: bool) -> vec3<f32> {
    return select(vec3<f32>(0.0), emission.xyz, front || emission.w > 0.5);
}

// Chooses an emitter triangle by its cumulative table.
fn pick_emitter(u: f32) -> u32 {
    var lo = 0u;
    var hi = params.emitter_count - 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if emitters[mid].cdf <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// Next-event estimation from a diffuse point: the radiance arriving from one
// emitter sample times the BRDF's cosine term and MIS weight, per albedo.
fn sample_direct(sp: SurfacePoint, rng: ptr<function, Rng>) -> vec3<f32> {
    let e = emitters[pick_emitter(rng_next(rng))];
    let b = sample_triangle(rng_next(rng), rng_next(rng));
    let q0 = tri_vert(3u * e.tri).xyz;
    let f1 = tri_vert(3u * e.tri + 1u).xyz;
    let f2 = tri_vert(3u * e.tri + 2u).xyz;
    let y = q0 + b.x * f1 + b.y * f2;
    let nl = normalize(cross(f1, f2));
    // Only the fields needed: each load is a loop over the lanes on lavapipe.
    let emission = materials[bitcast<u32>(tri_shading(3u * e.tri).w)].emission;
    let emitter_pdf_area = tri_shading(3u * e.tri + 1u).w;
    let org = offset_origin(sp.p, sp.ng, params.scene_eps);
    let to_light = y - org;
    let dist2 = dot(to_light, to_light);
    let dist = sqrt(dist2);
    let wi = to_light / dist;
    let cos_x = dot(sp.ns, wi);
    let cos_l = dot(nl, -wi);
    let le = emitted(emission, cos_l > 0.0);
    if cos_x <= 0.0 || dot(sp.ng, wi) <= 0.0 || cos_l == 0.0 || all(le == vec3<f32>(0.0)) {
        return vec3<f32>(0.0);
    }
    // Stop short of the emitter by the same relative margin as the origin.
    let y_off = offset_origin(y, select(-nl, nl, cos_l > 0.0), params.scene_eps);
    let t_max = length(y_off - org);
    rays_traced += 1u;
    if trace(org, wi, t_max, true, &loop_iterations).tri != NO_HIT {
        return vec3<f32>(0.0);
    }
    let pdf_light = emitter_pdf_area * dist2 / abs(cos_l);
    let pdf_bsdf = cos_x * INV_PI;
    return le * (INV_PI * cos_x / pdf_light) * power_heuristic(pdf_light, pdf_bsdf);
}

fn radiance(org0: vec3<f32>, dir0: vec3<f32>, rng: ptr<function, Rng>) -> vec3<f32> {
    var l = vec3<f32>(0.0);
    var beta = vec3<f32>(1.0);
    var org = org0;
    var dir = dir0;
    // The solid-angle pdf of the last BSDF sample; 0 after a specular event.
    var bsdf_pdf = 0.0;
    for (var segment = 1u; segment <= params.max_depth; segment++) {
        loop_iterations += 1u;
        let hit = trace(org, dir, 3.0e38, false, &loop_iterations);
        rays_traced += 1u;
        if hit.tri == NO_HIT {
            l += beta * params.background.xyz;
            break;
        }
        let sp = surface_point(hit, org, dir);
        let m = materials[sp.material];
        let le = emitted(m.emission, sp.front);
        if any(le != vec3<f32>(0.0)) {
            var w = 1.0;
            if HAS_EMITTERS && bsdf_pdf > 0.0 && sp.emitter_pdf_area > 0.0 {
                let cos_l = abs(dot(sp.ng, dir));
                let pdf_light = sp.emitter_pdf_area * hit.t * hit.t / cos_l;
                w = power_heuristic(bsdf_pdf, pdf_light);
            }
            l += beta * le * w;
        }
        if segment == params.max_depth {
            break;
        }
        if params.rr_depth != 0u && segment >= params.rr_depth {
            let q = min(max(beta.x, max(beta.y, beta.z)), 0.95);
            if rng_next(rng) >= q {
                break;
            }
            beta /= q;
        }
        let u_lobe = rng_next(rng);
        // A specular direction on the wrong side of the geometric surface
        // (possible with shading normals) ends the path, as in Mitsuba.
        if HAS_MIRROR && u_lobe < m.lobes.x {
            dir = reflect(dir, sp.ns);
            if dot(dir, sp.ng) <= 0.0 {
                break;
            }
            beta *= m.base_color.xyz;
            org = offset_origin(sp.p, sp.ng, params.scene_eps);
            bsdf_pdf = 0.0;
        } else if HAS_GLASS && u_lobe < m.lobes.x + m.lobes.y {
            // Relative IOR eta = eta_t / eta_i of the side the ray enters.
            let eta = select(1.0 / m.lobes.z, m.lobes.z, sp.front);
            let cos_i = dot(-dir, sp.ns);
            let f = fresnel_dielectric(cos_i, eta);
            if rng_next(rng) < f.x {
                dir = reflect(dir, sp.ns);
                if dot(dir, sp.ng) <= 0.0 {
                    break;
                }
                org = offset_origin(sp.p, sp.ng, params.scene_eps);
            } else {
                dir = normalize(dir / eta + (cos_i / eta - f.y) * sp.ns);
                if dot(dir, sp.ng) >= 0.0 {
                    break;
                }
                // Radiance is compressed into the denser medium's solid angle.
                beta *= m.base_color.xyz / (eta * eta);
                org = offset_origin(sp.p, -sp.ng, params.scene_eps);
            }
            bsdf_pdf = 0.0;
        } else {
            // Diffuse: albedo = f * cos / pdf for cosine sampling.
            let albedo = m.base_color.xyz;
            if HAS_EMITTERS && params.emitter_count > 0u {
                l += beta * albedo * sample_direct(sp, rng);
            }
            dir = sample_cosine(sp.ns, rng_next(rng), rng_next(rng));
            let cos_o = dot(dir, sp.ns);
            if dot(dir, sp.ng) <= 0.0 || cos_o <= 0.0 {
                break;
            }
            beta *= albedo;
            bsdf_pdf = cos_o * INV_PI;
            org = offset_origin(sp.p, sp.ng, params.scene_eps);
        }
        if all(beta == vec3<f32>(0.0)) {
            break;
        }
    }
    return l;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = gid.x + gid.y * groups.x * 64u;
    if index >= params.pixel_count * params.sample_count {
        return;
    }
    let pixel = params.pixel_offset + index % params.pixel_count;
    let sample = params.sample_start + index / params.pixel_count;
    let px = pixel % params.width;
    let py = pixel / params.width;
    var rng = rng_new(pixel, sample, params.seed);
    // Box filter: a uniform point in the pixel; y grows downwards.
    let fx = (f32(px) + rng_next(&rng)) / f32(params.width) * 2.0 - 1.0;
    let fy = 1.0 - (f32(py) + rng_next(&rng)) / f32(params.height) * 2.0;
    let dir = normalize(params.cam_forward.xyz + fx * params.cam_right.xyz + fy * params.cam_up.xyz);
    var l = radiance(params.cam_origin.xyz, dir, &rng);
    // Non-finite samples are counted and dropped, never accumulated.
    var w = min(rays_traced, 0xffffffu);
    if !all(abs(l) <= vec3<f32>(3.0e38)) {
        w |= FLAG_NONFINITE;
        l = vec3<f32>(0.0);
    }
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    film[index] = vec4<u32>(bitcast<vec3<u32>>(l), w);
}
