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

// Per invocation: the radiance (f32 bits) and, in w, the rays it traced
// (low 24 bits) with the flags of lib/film.wgsl.
@group(0) @binding(8) var<storage, read_write> film: array<vec4<u32>>;

fn radiance(org0: vec3<f32>, dir0: vec3<f32>, rng: ptr<function, Rng>) -> vec3<f32> {
    var l = vec3<f32>(0.0);
    var beta = vec3<f32>(1.0);
    var org = org0;
    var dir = dir0;
    // The solid-angle pdf of the last BSDF sample; 0 after a specular event.
    var bsdf_pdf = 0.0;
    for (var segment = 1u; segment <= params.max_depth; segment++) {
        let a = arrive(org, dir, bsdf_pdf);
        if a.hit.tri == NO_HIT {
            l += beta * params.background.xyz;
            break;
        }
        let sp = a.sp;
        let m = a.m;
        l += beta * a.le;
        if segment == params.max_depth {
            break;
        }
        let q = survival(segment, beta);
        if q < 1.0 {
            if rng_next(rng) >= q {
                break;
            }
            beta /= q;
        }
        let lobe = choose_lobe(m, rng_next(rng));
        if lobe == LOBE_DIFFUSE && HAS_EMITTERS && params.emitter_count > 0u {
            l += beta * m.base_color.xyz * sample_direct(sp, rng);
        }
        let b = bounce(sp, m, lobe, dir, rng);
        if !b.ok {
            break;
        }
        beta *= b.weight;
        dir = b.dir;
        org = b.org;
        bsdf_pdf = b.pdf;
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
    var rng = rng_new(pixel, sample, params.seed);
    let dir = camera_ray(pixel, sample);
    var l = radiance(params.cam_origin.xyz, dir, &rng);
    // Non-finite samples are counted and dropped, never accumulated.
    var w = min(rays_traced, RAYS_MASK);
    if !finite(l) {
        w |= FLAG_NONFINITE;
        l = vec3<f32>(0.0);
    }
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    film[index] = vec4<u32>(bitcast<vec3<u32>>(l), w);
}
