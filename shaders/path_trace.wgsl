// Unidirectional path tracer: one invocation per (pixel, sample), writing
// that sample's radiance to the film. One path per invocation also keeps each
// invocation's loop iterations far below llvmpipe's per-invocation limit of
// 65535 (past which it silently ends loops); a flag reports any invocation
// that came near it. No atomics: each invocation's counts travel with its
// film entry, and accumulate.wgsl adds them up.
//
// Estimator (light depth D = most segments per path, camera ray included,
// as Mitsuba's max_depth): for segments k = 1..D the path x0 (camera),
// x1, ..., xk is extended by sampling one BSDF lobe at each vertex
// (choose_lobe; docs/materials.md), so throughput picks up f cos / (p(lobe)
// pdf). Emission reached by segment k is added with throughput; after a
// lobe with a density (a Lambertian base, a rough metal or layer) it is
// weighted by the power heuristic against next-event estimation, with that
// lobe's density. At each such vertex x_j with j < D, next-event estimation
// samples an emitter point y (triangle chosen by emitted power, point
// uniform on it) and adds
//     beta * f_l cos_x / p(l) * Le(y) * cos_y / |x - y|^2 / p_A(y) * w_light,
// (f_l / p(l) = albedo k / pi at the base), a path of j + 1 segments. So
// D = 1 sees emitters only, D = 2 adds direct light, and each further unit
// one more bounce. Escaping rays collect the constant background radiance
// (with MIS weight 1: it is never light-sampled). Delta vertices (mirrors,
// smooth layers, glass) get no next-event sample and pass the emission
// that their ray reaches with weight 1; a sampled direction below the
// geometric surface (possible with shading normals) ends the path.
// Russian roulette (off unless rr_depth > 0), from segment rr_depth on,
// continues with probability q = min(max(beta), 0.95) and divides beta by q.

// Per invocation: the radiance (f32 bits) and, in w, the rays it traced
// (RAYS_MASK) with the FLAG_* flags.
@group(0) @binding(16) var<storage, read_write> film: array<vec4<u32>>;

// The sample's radiance so far.
var<private> radiance: vec3<f32>;

fn walk_escaped(le: vec3<f32>) {
    radiance += throughput * le;
}

fn walk_emission(le: vec3<f32>) {
    radiance += throughput * le;
}

fn walk_roulette(q: f32) {}

fn walk_diffuse(sp: SurfacePoint, m: Material, albedo: vec3<f32>, dir: vec3<f32>, last: bool, rng: ptr<function, Rng>) {
    if !last && HAS_EMITTERS && params.emitter_count > 0u {
        radiance += throughput * albedo * sample_direct(sp, m, LOBE_DIFFUSE, dir, rng);
    }
}

fn walk_light(l: vec3<f32>) {
    radiance += throughput * l;
}

fn walk_done() -> bool {
    return false;
}

fn walk_chain(factor: vec3<f32>) {}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = task(gid, groups);
    if !t.valid {
        return;
    }
    var rng = rng_new(t.pixel, t.sample, params.seed);
    random_walk(t.pixel, t.sample, &rng);
    var l = radiance;
    // Non-finite samples are counted and dropped, never accumulated.
    var w = min(rays_traced, RAYS_MASK);
    if !finite(l) {
        w |= FLAG_NONFINITE;
        l = vec3<f32>(0.0);
    }
    if loop_iterations > LOOP_GUARD {
        w |= FLAG_LOOP_LIMIT;
    }
    film[t.index] = vec4<u32>(bitcast<vec3<u32>>(l), w);
    flush_bvh_stats();
}
