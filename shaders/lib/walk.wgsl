// The random walk both tracing kernels take, written once so that the path
// tracer and pipe casting trace the same paths for the same seed by
// construction: the camera ray, then per segment the arrival (emission
// weighted by MIS against next-event estimation), Russian roulette, one
// BSDF lobe chosen by its weight, and the bounce. The estimator is in
// path_trace.wgsl; what each kernel makes of the walk is in its hooks,
// which it defines:
//   walk_escaped(le)               the segment left the scene and sees le
//                                  (the background or the environment, MIS-weighted)
//   walk_emission(le)              emission the segment reached (MIS-weighted)
//   walk_roulette(q)               the path survived roulette with probability q
//   walk_diffuse(sp, m, albedo, dir, last, rng)
//                                  the segment (along `dir`) reached a vertex
//                                  whose chosen lobe is diffuse, of albedo
//                                  `albedo` (base_albedo); `last` when the
//                                  light depth allows no further segment
//   walk_light(l)                  a microfacet vertex's next-event sample
//                                  (f cos / p(lobe) included)
//   walk_chain(factor)             a bounce's throughput factor but the
//                                  albedo of a diffuse vertex (Bounce.chain)
//   walk_done() -> bool            after walk_diffuse: true ends the walk there
// `throughput` is the path's throughput up to the current vertex.

var<private> throughput: vec3<f32>;

fn random_walk(pixel: u32, sample: u32, rng: ptr<function, Rng>) {
    var dir = camera_ray(pixel, sample);
    var org = params.cam_origin.xyz;
    throughput = vec3<f32>(1.0);
    // The solid-angle pdf of the last BSDF sample; 0 after a specular event.
    var bsdf_pdf = 0.0;
    for (var segment = 1u; segment <= params.max_depth; segment++) {
        let a = arrive(org, dir, bsdf_pdf);
        if a.hit.tri == NO_HIT {
            walk_escaped(a.le);
            break;
        }
        walk_emission(a.le);
        let last = segment == params.max_depth;
        if !last {
            let q = survival(segment, throughput);
            if q < 1.0 {
                if rng_next(rng) >= q {
                    break;
                }
                throughput /= q;
                walk_roulette(q);
            }
        }
        let cos_v = dot(a.sp.ns, -dir);
        let lobe = choose_lobe(a.m, cos_v, rng_next(rng));
        // The base's albedo, for its hook and its bounce (only they use it).
        var albedo = vec3<f32>(0.0);
        if lobe == LOBE_DIFFUSE {
            albedo = base_albedo(a.m, cos_v);
            walk_diffuse(a.sp, a.m, albedo, dir, last, rng);
        } else if is_microfacet(lobe) && !last && HAS_EMITTERS && params.emitter_count > 0u {
            walk_light(sample_direct(a.sp, a.m, lobe, dir, rng));
        }
        if last || walk_done() {
            break;
        }
        let b = bounce(a.sp, a.m, lobe, albedo, dir, rng);
        if !b.ok {
            break;
        }
        throughput *= b.weight;
        if lobe != LOBE_DIFFUSE || HAS_COAT {
            walk_chain(b.chain);
        }
        dir = b.dir;
        org = b.org;
        bsdf_pdf = b.pdf;
        if all(throughput == vec3<f32>(0.0)) {
            break;
        }
    }
}

// The invocation's (pixel, sample) of a dispatch over pixel_count pixels
// of the render's window and sample_count samples, or false past its end.
// `pixel` is the image's pixel (y * width + x), whatever the window, so a
// crop's samples are the whole render's.
struct Task {
    index: u32,
    pixel: u32,
    sample: u32,
    valid: bool,
}

fn task(gid: vec3<u32>, groups: vec3<u32>) -> Task {
    let index = invocation(gid, groups);
    let valid = index < params.pixel_count * params.sample_count;
    let local = params.pixel_offset + index % max(params.pixel_count, 1u);
    let row = local / max(params.window_width, 1u);
    let pixel = params.window_origin + row * params.width + (local - row * params.window_width);
    let sample = params.sample_start + index / max(params.pixel_count, 1u);
    return Task(index, pixel, sample, valid);
}
