// Shading shared by the path tracer and pipe casting's tracing pass: the
// camera, surface points, next-event estimation and BSDF lobe sampling, so
// that both algorithms trace the same paths for the same seed. The
// estimator that combines them is documented in path_trace.wgsl. The HAS_*
// overrides that specialise it to a scene's materials and emitters are
// declared in the prelude, from src/render/gpu_scene.rs.

// `Params` comes from the prelude (src/render/contract.rs).
var<immediate> params: Params;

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

// The shading normal of `sp` (surface_point) bent by material `index`'s
// normal map at barycentrics b of `tri`: the texel's tangent-space normal
// (2 rgb - 1, x and y times the map's scale) in the frame of the
// interpolated tangent t (made orthogonal to the interpolated normal n),
// bitangent w cross(n, t), and n; turned to the side sp.ns faces. glTF's
// convention: +x along u, +y up the image (along -v).
fn normal_mapped(sp: SurfacePoint, index: u32, tri: u32, b: vec2<f32>) -> SurfacePoint {
    let t = material_textures[index];
    if !has_texture(t.normal) {
        return sp;
    }
    let c = texture_slot(t.normal, texcoords(tri, b), false);
    let tn = normalize(vec3<f32>((2.0 * c.xy - 1.0) * t.factors.w, 2.0 * c.z - 1.0));
    let w = 1.0 - b.x - b.y;
    let n = normalize(w * tri_shading(3u * tri).xyz + b.x * tri_shading(3u * tri + 1u).xyz + b.y * tri_shading(3u * tri + 2u).xyz);
    let tw = w * tri_tangents[3u * tri] + b.x * tri_tangents[3u * tri + 1u] + b.y * tri_tangents[3u * tri + 2u];
    var tangent = tw.xyz - n * dot(n, tw.xyz);
    if dot(tangent, tangent) < 1e-12 {
        tangent = basis(n)[0];
    }
    tangent = normalize(tangent);
    let bitangent = cross(n, tangent) * select(1.0, -1.0, tri_tangents[3u * tri].w < 0.0);
    let bent = normalize(tn.x * tangent + tn.y * bitangent + tn.z * n);
    var out = sp;
    out.ns = select(bent, -bent, dot(sp.ns, n) < 0.0);
    return out;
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

// The lobe's f cos / p(lobe) and pdf (lobe_eval) towards a light sample in
// direction wi, or zero where the lobe sends nothing there or the shadow
// ray from `org` meets something before t_max.
fn unshadowed_lobe(sp: SurfacePoint, m: Material, lobe: u32, dir: vec3<f32>, wi: vec3<f32>, org: vec3<f32>, t_max: f32) -> vec4<f32> {
    let f = lobe_eval(sp, m, lobe, -dir, wi);
    if all(f.xyz == vec3<f32>(0.0)) {
        return vec4<f32>(0.0);
    }
    rays_traced += 1u;
    if trace(org, wi, t_max, true, &loop_iterations).tri != NO_HIT {
        return vec4<f32>(0.0);
    }
    return f;
}

// Next-event estimation of the environment: a direction from its own
// distribution (lib/environment.wgsl), weighted by the power heuristic
// against the lobe's sampling, after a shadow ray to infinity.
fn env_direct(sp: SurfacePoint, m: Material, lobe: u32, dir: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    let s = env_sample(u1, u2);
    let wi = s.xyz;
    let pdf_light = env_select() * s.w;
    if pdf_light <= 0.0 || !lit_side(sp, lobe, wi) {
        return vec3<f32>(0.0);
    }
    let f = unshadowed_lobe(sp, m, lobe, dir, wi, offset_origin(sp.p, shadow_side(sp, lobe, wi), SCENE_EPS), 3.0e38);
    if all(f.xyz == vec3<f32>(0.0)) {
        return vec3<f32>(0.0);
    }
    return env_radiance(wi) * (f.xyz / pdf_light) * power_heuristic(pdf_light, f.w);
}

// What a ray that leaves the scene along `dir` sees: the constant
// background, or the environment weighted by MIS against its next-event
// sampling (`bsdf_pdf`: the density that sampled `dir`, 0 after a delta
// lobe or for a camera ray).
fn sky(dir: vec3<f32>, bsdf_pdf: f32) -> vec3<f32> {
    if !HAS_ENV {
        return params.background.xyz;
    }
    let l = env_radiance(dir);
    if bsdf_pdf > 0.0 {
        return l * power_heuristic(bsdf_pdf, env_select() * env_pdf(dir));
    }
    return l;
}

// Next-event estimation of a punctual light, a delta (no MIS: BSDF
// sampling never reaches it): radiant intensity I at distance r gives the
// irradiance I / r^2 across the direction to it (a spot's times its cone,
// clamp(cos scale + offset, 0, 1)^2), a directional light its irradiance
// E; times the lobe's f cos / p(lobe), over the light's selection
// probability.
fn light_direct(sp: SurfacePoint, m: Material, lobe: u32, dir: vec3<f32>, light: Light) -> vec3<f32> {
    let kind = bitcast<u32>(light.position.w);
    let towards = select(light.position.xyz - sp.p, -light.direction.xyz, kind == LIGHT_DIRECTIONAL);
    let org = offset_origin(sp.p, shadow_side(sp, lobe, towards), SCENE_EPS);
    var wi = -light.direction.xyz;
    var t_max = 3.0e38;
    var e = light.intensity.xyz;
    if kind != LIGHT_DIRECTIONAL {
        let to_light = light.position.xyz - org;
        let d2 = dot(to_light, to_light);
        t_max = sqrt(d2);
        wi = to_light / t_max;
        e /= d2;
        if kind == LIGHT_SPOT {
            let a = clamp(dot(light.direction.xyz, -wi) * light.cone.x + light.cone.y, 0.0, 1.0);
            e *= a * a;
        }
    }
    if !lit_side(sp, lobe, wi) || all(e == vec3<f32>(0.0)) {
        return vec3<f32>(0.0);
    }
    return e * unshadowed_lobe(sp, m, lobe, dir, wi, org, t_max).xyz / light.direction.w;
}

// Next-event estimation at a vertex whose chosen lobe is `lobe` (diffuse
// or microfacet) for a ray arriving along `dir`: the radiance arriving
// from one emitter sample times the lobe's f cos / p(lobe) (lobe_eval) and
// the power heuristic against the lobe's own sampling; per unit albedo at
// a diffuse vertex.
fn sample_direct(sp: SurfacePoint, m: Material, lobe: u32, dir: vec3<f32>, rng: ptr<function, Rng>) -> vec3<f32> {
    let e = emitters[pick_emitter(rng_next(rng))];
    let u1 = rng_next(rng);
    let u2 = rng_next(rng);
    if HAS_ENV && e.tri == ENV_EMITTER {
        return env_direct(sp, m, lobe, dir, u1, u2);
    }
    if HAS_LIGHTS && (e.tri & LIGHT_EMITTER) != 0u {
        return light_direct(sp, m, lobe, dir, lights[e.tri & ~LIGHT_EMITTER]);
    }
    let b = sample_triangle(u1, u2);
    let q0 = tri_vert(3u * e.tri).xyz;
    let f1 = tri_vert(3u * e.tri + 1u).xyz;
    let f2 = tri_vert(3u * e.tri + 2u).xyz;
    let y = q0 + b.x * f1 + b.y * f2;
    let nl = normalize(cross(f1, f2));
    // Only the fields needed: each load is a loop over the lanes on lavapipe.
    let mi = bitcast<u32>(tri_shading(3u * e.tri).w);
    var emission = materials[mi].emission;
    if HAS_TEXTURES {
        let slot = material_textures[mi].emissive;
        if has_texture(slot) {
            emission = vec4<f32>(emission.xyz * texture_slot(slot, texcoords(e.tri, b), true).xyz, emission.w);
        }
    }
    if HAS_ALPHA {
        // Where the emitter is cut out it emits nothing; where it is partly
        // there, the fraction a BSDF-sampled ray would hit.
        emission = vec4<f32>(emission.xyz * opacity(mi, e.tri, b), emission.w);
    }
    let emitter_pdf_area = tri_shading(3u * e.tri + 1u).w;
    let org = offset_origin(sp.p, shadow_side(sp, lobe, y - sp.p), SCENE_EPS);
    let to_light = y - org;
    let dist2 = dot(to_light, to_light);
    let dist = sqrt(dist2);
    let wi = to_light / dist;
    let cos_l = dot(nl, -wi);
    let le = emitted(emission, cos_l > 0.0);
    if !lit_side(sp, lobe, wi) || cos_l == 0.0 || all(le == vec3<f32>(0.0)) {
        return vec3<f32>(0.0);
    }
    // Stop short of the emitter by the same relative margin as the origin.
    let y_off = offset_origin(y, select(-nl, nl, cos_l > 0.0), SCENE_EPS);
    let f = unshadowed_lobe(sp, m, lobe, dir, wi, org, length(y_off - org));
    if all(f.xyz == vec3<f32>(0.0)) {
        return vec3<f32>(0.0);
    }
    let pdf_light = emitter_pdf_area * dist2 / abs(cos_l);
    return le * (f.xyz / pdf_light) * power_heuristic(pdf_light, f.w);
}

// The camera ray through a point of pixel `pixel` (box filter) for its
// sample `sample`; y grows downwards. The even- and the odd-numbered
// samples of a pixel each follow the R2 sequence (Roberts 2018:
// n * (1/phi2, 1/phi2^2) mod 1, phi2 the plastic number, n = sample / 2)
// shifted by a random offset per pixel, seed and half (a Cranley-Patterson
// rotation): each point is uniform in the pixel, so the estimate stays
// unbiased, while any number of them covers the pixel evenly, which cuts
// the noise of pixels that straddle an edge (a light's outline above all);
// and the two halves are independent, so their difference estimates the
// image's variance (src/render/estimate.rs; one sequence for both halves
// made the halves agree more closely than independent renders do: the
// estimate came out at 0.77 of the spread over 32 seeds).
// Fixed point in u32, so the sequence keeps its 24 bits at any sample count.
fn camera_ray(pixel: u32, sample: u32) -> vec3<f32> {
    bounce_ray = false;
    let px = pixel % params.width;
    let py = pixel / params.width;
    let h = pcg_hash(pixel ^ pcg_hash(params.seed ^ 0x9e3779b9u ^ ((sample & 1u) * 0x6a09e667u)));
    let n = sample >> 1u;
    let jx = (pcg_hash(h) + n * 3242174889u) >> 8u;
    let jy = (pcg_hash(h ^ 0x85ebca6bu) + n * 2447445413u) >> 8u;
    let fx = (f32(px) + f32(jx) * (1.0 / 16777216.0)) / f32(params.width) * 2.0 - 1.0;
    let fy = 1.0 - (f32(py) + f32(jy) * (1.0 / 16777216.0)) / f32(params.height) * 2.0;
    return normalize(params.cam_forward.xyz + fx * params.cam_right.xyz + fy * params.cam_up.xyz);
}

// The MIS weight of emission `le` reached by a BSDF-sampled ray (solid-angle
// pdf `bsdf_pdf`, 0 after a specular event) against next-event estimation.
fn emission_weight(sp: SurfacePoint, hit: Hit, dir: vec3<f32>, bsdf_pdf: f32) -> f32 {
    if HAS_EMITTERS && bsdf_pdf > 0.0 && sp.emitter_pdf_area > 0.0 {
        let cos_l = abs(dot(sp.ng, dir));
        let pdf_light = sp.emitter_pdf_area * hit.t * hit.t / cos_l;
        return power_heuristic(bsdf_pdf, pdf_light);
    }
    return 1.0;
}

// Where a path segment from `org` along `dir` arrives (`hit.tri` is NO_HIT
// when it leaves the scene, and `le` what it sees there: sky), and the
// emission it sees there weighted by MIS against next-event estimation (`bsdf_pdf`: the solid-angle pdf that
// sampled `dir`, 0 after a specular event).
struct Arrival {
    hit: Hit,
    sp: SurfacePoint,
    m: Material,
    le: vec3<f32>,
}

fn arrive(org: vec3<f32>, dir: vec3<f32>, bsdf_pdf: f32) -> Arrival {
    loop_iterations += 1u;
    var a: Arrival;
    a.hit = trace(org, dir, 3.0e38, false, &loop_iterations);
    rays_traced += 1u;
    if a.hit.tri == NO_HIT {
        a.le = sky(dir, bsdf_pdf);
        return a;
    }
    a.sp = surface_point(a.hit, org, dir);
    a.m = materials[a.sp.material];
    if HAS_TEXTURES {
        a.m = textured(a.m, a.sp.material, a.hit.tri, vec2<f32>(a.hit.u, a.hit.v));
        if HAS_NORMAL_MAPS {
            let ns = a.sp.ns;
            a.sp = normal_mapped(a.sp, a.sp.material, a.hit.tri, vec2<f32>(a.hit.u, a.hit.v));
            // Where the view is below the bent normal the surface reflects
            // nothing, as in Mitsuba and pbrt (their BSDFs vanish for a
            // view below the shading frame); its emission stays.
            if any(a.sp.ns != ns) && dot(a.sp.ns, dir) >= 0.0 {
                a.m.base_color = vec4<f32>(0.0);
                a.m.lobes = vec4<f32>(0.0, 0.0, a.m.lobes.z, 0.0);
            }
        }
    }
    let le = emitted(a.m.emission, a.sp.front);
    if any(le != vec3<f32>(0.0)) {
        a.le = le * emission_weight(a.sp, a.hit, dir, bsdf_pdf);
    }
    return a;
}

// Russian roulette at segment `segment`: the survival probability, or 1 when
// roulette is off there; the caller ends the path when rng >= q.
fn survival(segment: u32, beta: vec3<f32>) -> f32 {
    if params.rr_depth != 0u && segment >= params.rr_depth {
        return min(max(beta.x, max(beta.y, beta.z)), 0.95);
    }
    return 1.0;
}

// The lobes (LOBE_*) come from the prelude: the Lambertian base, a smooth
// metal (a perfect mirror of reflectance base colour), smooth glass, a
// rough metal (GGX, Schlick's Fresnel from the base colour), a dielectric's
// specular layer, smooth (a mirror) or rough (GGX), and rough glass (GGX
// reflection and transmission, rough_glass_eval).

// The lobes sampled with a density (next-event estimation and MIS apply).
fn is_microfacet(lobe: u32) -> bool {
    return HAS_GGX && (lobe == LOBE_METAL || lobe == LOBE_LAYER || lobe == LOBE_ROUGH_GLASS);
}

// True when light arriving from wi can reach the viewer through `lobe`:
// from above the surface (shading and geometric normal agreeing), or for
// rough glass from below it too.
fn lit_side(sp: SurfacePoint, lobe: u32, wi: vec3<f32>) -> bool {
    let s = dot(sp.ns, wi);
    let g = dot(sp.ng, wi);
    if HAS_GGX && HAS_GLASS && lobe == LOBE_ROUGH_GLASS {
        return s * g > 0.0;
    }
    return s > 0.0 && g > 0.0;
}

// The side normal a shadow ray towards `towards` leaves from: below the
// surface for rough glass transmitting light from there.
fn shadow_side(sp: SurfacePoint, lobe: u32, towards: vec3<f32>) -> vec3<f32> {
    let below = HAS_GGX && HAS_GLASS && lobe == LOBE_ROUGH_GLASS && dot(towards, sp.ng) < 0.0;
    return select(sp.ng, -sp.ng, below);
}

// The dielectric's layer weight times its Fresnel reflectance at cosine c,
// per channel: the specification's fresnel_mix weight s F(c), with F0 =
// min(F0(IOR) x the specular colour, 1) (KHR_materials_specular; white by
// default, where every channel is the same).
fn layer_fresnel(m: Material, c: f32) -> vec3<f32> {
    let r = (m.lobes.z - 1.0) / (m.lobes.z + 1.0);
    return m.lobes.w * schlick(min(vec3<f32>(r * r) * m.specular.xyz, vec3<f32>(1.0)), c);
}

// What the layer takes from the base: the largest channel of its weight
// (KHR_materials_specular's max_value, so that no channel gains energy).
fn layer_max(m: Material, c: f32) -> f32 {
    let f = layer_fresnel(m, c);
    return max(f.x, max(f.y, f.z));
}

// The layer's share of the dielectric's samples for a view at cosine
// cos_v, in proportion to the two lobes' reflectance estimates there
// (Mitsuba's roughplastic does the same): s F(n.v) for the layer,
// (1 - s F(n.v)) mean(base colour) for the base (F's largest channel).
fn layer_share(m: Material, cos_v: f32) -> f32 {
    let f = layer_max(m, cos_v);
    let base = (1.0 - f) * (m.base_color.x + m.base_color.y + m.base_color.z) * (1.0 / 3.0);
    return select(0.0, f / (f + base), f > 0.0);
}

// One lobe for a ray arriving at cosine `cos_v` to the shading normal: the
// metal and the glass with probability equal to their weights; the
// dielectric's weight split between its layer (layer_share) and its
// Lambertian base.
fn choose_lobe(m: Material, cos_v: f32, u: f32) -> u32 {
    if (HAS_MIRROR || HAS_GGX) && u < m.lobes.x {
        return select(LOBE_MIRROR, LOBE_METAL, HAS_GGX && m.base_color.w > 0.0);
    }
    if HAS_GLASS && u < m.lobes.x + m.lobes.y {
        // At IOR 1 the interface is not there (pbrt's rule): smooth glass
        // passes the ray straight on.
        return select(LOBE_GLASS, LOBE_ROUGH_GLASS, HAS_GGX && m.base_color.w > 0.0 && m.lobes.z != 1.0);
    }
    if HAS_COAT && u < m.lobes.x + m.lobes.y + (1.0 - m.lobes.x - m.lobes.y) * layer_share(m, cos_v) {
        return select(LOBE_LAYER_MIRROR, LOBE_LAYER, HAS_GGX && m.base_color.w > 0.0);
    }
    return LOBE_DIFFUSE;
}

// The Lambertian base's weight f_base cos / (p(base) cos / pi) is
// a k: a = base colour (1 - s F(n.v)) / (1 - layer share), which depends
// on the view alone (pipe casting puts it on the vertex's incoming edge, as
// the albedo), and k = (1 - s F(v.h)) / (1 - s F(n.v)), near 1 (in the
// vertex's records; base_factor).
fn base_albedo(m: Material, cos_v: f32) -> vec3<f32> {
    if !HAS_COAT {
        return m.base_color.xyz;
    }
    return m.base_color.xyz * ((1.0 - layer_max(m, cos_v)) / max(1.0 - layer_share(m, cos_v), 1e-7));
}

fn base_factor(m: Material, v: vec3<f32>, l: vec3<f32>, ns: vec3<f32>) -> f32 {
    if !HAS_COAT {
        return 1.0;
    }
    let h = normalize(v + l);
    return (1.0 - layer_max(m, dot(v, h))) / max(1.0 - layer_max(m, dot(v, ns)), 1e-7);
}

// A microfacet lobe's Fresnel factor over its selection probability's
// share: Schlick from the base colour for the metal; s F(v.h) / layer
// share for the layer (smooth or rough: the smooth one has h = n).
fn microfacet_fresnel(m: Material, lobe: u32, cos_vh: f32, cos_v: f32) -> vec3<f32> {
    if lobe == LOBE_METAL {
        return schlick(m.base_color.xyz, cos_vh);
    }
    return layer_fresnel(m, cos_vh) / max(layer_share(m, cos_v), 1e-30);
}

// The chosen lobe at (v, l) for next-event estimation: rgb = f cos / p(lobe)
// (per unit albedo for the diffuse base), w = the lobe's solid-angle pdf.
fn lobe_eval(sp: SurfacePoint, m: Material, lobe: u32, v: vec3<f32>, l: vec3<f32>) -> vec4<f32> {
    let cos_l = dot(sp.ns, l);
    if HAS_GLASS && lobe == LOBE_ROUGH_GLASS {
        let frame = basis(sp.ns);
        return rough_glass_eval(m, select(1.0 / m.lobes.z, m.lobes.z, sp.front), v * frame, l * frame);
    }
    if is_microfacet(lobe) {
        let frame = basis(sp.ns);
        let lv = v * frame;
        let ll = l * frame;
        if lv.z <= 0.0 || ll.z <= 0.0 {
            return vec4<f32>(0.0);
        }
        let e = ggx_eval(lv, ll, m.base_color.w);
        let f = microfacet_fresnel(m, lobe, dot(lv, normalize(lv + ll)), lv.z);
        return vec4<f32>(f * e.x, e.y);
    }
    return vec4<f32>(vec3<f32>(INV_PI * cos_l * base_factor(m, v, l, sp.ns)), cos_l * INV_PI);
}

// Rough glass (Walter et al. 2007) at (v, l) in the shading frame, v
// above, for relative IOR eta = eta_t / eta_i of the side v is on: rgb =
// f cos_l, w = the density bounce samples l with (visible normals, then
// reflection with probability F(v.h), else refraction). Reflection (l
// above): F D G2 / (4 v.z), pdf F G1(v) D / (4 v.z). Transmission (l below,
// h = normalize(v + eta l) turned up): (1 - F) D G2 |l.h| (v.h) / (v.z
// denom eta^2) times the tint (radiance compressed into the denser side's
// solid angle, as for smooth glass), denom = (l.h + v.h / eta)^2, pdf
// (1 - F) G1(v) D (v.h) |l.h| / (v.z denom). Microfacets facing away from
// either direction contribute nothing.
fn rough_glass_eval(m: Material, eta: f32, v: vec3<f32>, l: vec3<f32>) -> vec4<f32> {
    let alpha = m.base_color.w;
    if v.z <= 0.0 || l.z == 0.0 {
        return vec4<f32>(0.0);
    }
    if l.z > 0.0 {
        let h = normalize(v + l);
        let f = fresnel_dielectric(dot(v, h), eta).x;
        let e = ggx_eval(v, l, alpha);
        return vec4<f32>(vec3<f32>(f * e.x), f * e.y);
    }
    var h = normalize(v + eta * l);
    h = select(h, -h, h.z < 0.0);
    let vh = dot(v, h);
    let lh = dot(l, h);
    if vh <= 0.0 || lh >= 0.0 {
        return vec4<f32>(0.0);
    }
    let a2 = alpha * alpha;
    let d = ggx_d(h.z, a2);
    let lv = ggx_lambda(v.z, a2);
    let ll = ggx_lambda(-l.z, a2);
    let t = 1.0 - fresnel_dielectric(vh, eta).x;
    let root = lh + vh / eta;
    let denom = root * root;
    let q = t * d * vh * -lh / (v.z * denom);
    return vec4<f32>(m.base_color.xyz * (q / ((1.0 + lv + ll) * eta * eta)), q / (1.0 + lv));
}

// A sampled continuation: direction, origin, throughput factor (f cos / pdf
// divided by the lobe's selection probability), the part of it that pipe
// casting's chain takes (all of it but at a diffuse vertex, whose albedo
// a (base_albedo) its incoming edge carries: there k), and solid-angle pdf
// (0 for specular). `ok` is false when the path ends here.
struct Bounce {
    dir: vec3<f32>,
    org: vec3<f32>,
    weight: vec3<f32>,
    chain: vec3<f32>,
    pdf: f32,
    ok: bool,
}

// Samples `lobe` at `sp` for a ray arriving along `dir`; `albedo` is the
// base's (base_albedo, which the caller has for its own use). A direction
// on the wrong side of the geometric surface (possible with shading
// normals) ends the path, as in Mitsuba.
fn bounce(sp: SurfacePoint, m: Material, lobe: u32, albedo: vec3<f32>, dir: vec3<f32>, rng: ptr<function, Rng>) -> Bounce {
    let up = offset_origin(sp.p, sp.ng, SCENE_EPS);
    if lobe == LOBE_MIRROR || lobe == LOBE_LAYER_MIRROR {
        // The smooth layer reflects s F(n.v) of the light, chosen with its share.
        let r = reflect(dir, sp.ns);
        var w = m.base_color.xyz;
        if HAS_COAT && lobe == LOBE_LAYER_MIRROR {
            let c = dot(-dir, sp.ns);
            w = microfacet_fresnel(m, lobe, c, c);
        }
        return Bounce(r, up, w, w, 0.0, dot(r, sp.ng) > 0.0);
    }
    if lobe == LOBE_GLASS {
        // Relative IOR eta = eta_t / eta_i of the side the ray enters.
        let eta = select(1.0 / m.lobes.z, m.lobes.z, sp.front);
        let cos_i = dot(-dir, sp.ns);
        let f = fresnel_dielectric(cos_i, eta);
        if rng_next(rng) < f.x {
            let r = reflect(dir, sp.ns);
            return Bounce(r, up, vec3<f32>(1.0), vec3<f32>(1.0), 0.0, dot(r, sp.ng) > 0.0);
        }
        let t = normalize(dir / eta + (cos_i / eta - f.y) * sp.ns);
        // Radiance is compressed into the denser medium's solid angle.
        let down = offset_origin(sp.p, -sp.ng, SCENE_EPS);
        let w = m.base_color.xyz / (eta * eta);
        return Bounce(t, down, w, w, 0.0, dot(t, sp.ng) < 0.0);
    }
    if HAS_GLASS && lobe == LOBE_ROUGH_GLASS {
        // A visible normal, then Fresnel's choice about it: either way
        // f cos / pdf = G2 / G1(v) (over eta^2, times the tint, refracted),
        // the evaluation's f cos over its density.
        let eta = select(1.0 / m.lobes.z, m.lobes.z, sp.front);
        let frame = basis(sp.ns);
        let v = -dir * frame;
        let h = ggx_sample_visible(v, m.base_color.w, rng_next(rng), rng_next(rng));
        let cos_i = dot(v, h);
        let f = fresnel_dielectric(cos_i, eta);
        let above = rng_next(rng) < f.x;
        var l = -v / eta + (cos_i / eta - f.y) * h;
        if above {
            l = reflect(-v, h);
        }
        let e = rough_glass_eval(m, eta, v, l);
        let r = frame * l;
        // A reflection below the surface or a refraction above it is
        // shadowed by the microfacets themselves: the path ends.
        let side = select(l.z < 0.0 && dot(r, sp.ng) < 0.0, l.z > 0.0 && dot(r, sp.ng) > 0.0, above);
        let ok = v.z > 0.0 && e.w > 0.0 && side;
        let w = select(vec3<f32>(0.0), e.xyz / e.w, e.w > 0.0);
        let down = offset_origin(sp.p, -sp.ng, SCENE_EPS);
        return Bounce(r, select(down, up, above), w, w, e.w, ok);
    }
    if is_microfacet(lobe) {
        // f cos / pdf = F G2 / G1(v) for visible-normal sampling.
        let frame = basis(sp.ns);
        let v = -dir * frame;
        let h = ggx_sample_visible(v, m.base_color.w, rng_next(rng), rng_next(rng));
        let l = reflect(-v, h);
        let r = frame * l;
        let e = ggx_eval(v, l, m.base_color.w);
        let w = microfacet_fresnel(m, lobe, dot(v, h), v.z) * (e.x / e.y);
        return Bounce(r, up, w, w, e.y, v.z > 0.0 && l.z > 0.0 && dot(r, sp.ng) > 0.0);
    }
    // Diffuse: albedo = f * cos / pdf for cosine sampling.
    let d = sample_cosine(sp.ns, rng_next(rng), rng_next(rng));
    let cos_o = dot(d, sp.ns);
    let k = base_factor(m, -dir, d, sp.ns);
    return Bounce(d, up, albedo * k, vec3<f32>(k), cos_o * INV_PI, dot(d, sp.ng) > 0.0 && cos_o > 0.0);
}
