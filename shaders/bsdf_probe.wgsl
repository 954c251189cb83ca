// Test kernel: one lobe choice and bounce (lib/shading.wgsl) per query, and
// the lobe evaluation the query names, at a surface whose normal is +z,
// for the sampling tests (tests/materials.rs: chi-square of each lobe's
// samples against its own density, and each sample's weight against
// f cos / pdf). Every HAS_* feature keeps its default (on).

@group(0) @binding(16) var<storage, read> bsdf_queries: array<BsdfQuery>;
// Per query, three entries: the sampled direction and pdf (f32 bits); its
// weight (f32 bits) and the lobe chosen, with BOUNCE_OK (prelude) set when the path
// goes on; lobe_eval at the query's direction (f cos / p(lobe), pdf).
@group(0) @binding(17) var<storage, read_write> bsdf_samples: array<vec4<u32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= arrayLength(&bsdf_queries) {
        return;
    }
    let q = bsdf_queries[i];
    let m = Material(q.base_color, q.emission, q.lobes, q.specular);
    let n = vec3<f32>(0.0, 0.0, 1.0);
    let sp = SurfacePoint(vec3<f32>(0.0), n, n, true, 0u, 0.0);
    var rng = rng_new(i, bitcast<u32>(q.v.w), 0u);
    let lobe = choose_lobe(m, q.v.z, rng_next(&rng));
    let b = bounce(sp, m, lobe, base_albedo(m, q.v.z), -q.v.xyz, &rng);
    let e = lobe_eval(sp, m, bitcast<u32>(q.l.w), q.v.xyz, q.l.xyz);
    bsdf_samples[3u * i] = bitcast<vec4<u32>>(vec4<f32>(b.dir, b.pdf));
    bsdf_samples[3u * i + 1u] = vec4<u32>(bitcast<vec3<u32>>(b.weight), lobe | select(0u, BOUNCE_OK, b.ok));
    bsdf_samples[3u * i + 2u] = bitcast<vec4<u32>>(e);
}
