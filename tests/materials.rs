//! glTF's metallic-roughness BRDF (docs/materials.md) against its directional
//! albedo, integrated here on the CPU by quadrature from the specification's
//! formulas (Appendix B: D, V_GGX, Schlick, fresnel_mix): a flat sample seen
//! at a fixed angle through a narrow camera, lit by a uniform white
//! surround, renders its albedo at that angle, rho(v) = int f(v, l) cos dl,
//! with single-scattering GGX's energy loss included. The surround is the
//! background (every light path found by BSDF sampling), an emissive cube
//! (next-event estimation and MIS as well) or a uniform environment (its
//! importance sampling). Both methods, at depth 2.

mod common;

use common::*;
use glam::{DVec3, Vec3};
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::scene::{Material, Scene, Triangle};
use std::f64::consts::PI;

/// The specification's V_GGX = G2 / (4 |n.l| |n.v|), height-correlated Smith.
fn v_ggx(nl: f64, nv: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    0.5 / (nl * (nv * nv * (1.0 - a2) + a2).sqrt() + nv * (nl * nl * (1.0 - a2) + a2).sqrt())
}

fn schlick(f0: f64, c: f64) -> f64 {
    f0 + (1.0 - f0) * (1.0 - c.abs()).powi(5)
}

/// The exact Fresnel reflectance of a dielectric interface at cosine `c`
/// for relative IOR `eta`, and the refracted cosine (0 past the critical angle).
fn fresnel_dielectric(c: f64, eta: f64) -> (f64, f64) {
    let sin2_t = (1.0 - c * c) / (eta * eta);
    if sin2_t >= 1.0 {
        return (1.0, 0.0);
    }
    let ct = (1.0 - sin2_t).sqrt();
    let rs = (c - eta * ct) / (c + eta * ct);
    let rp = (eta * c - ct) / (eta * c + ct);
    (0.5 * (rs * rs + rp * rp), ct)
}

/// Height-correlated Smith G2 for GGX at cosines `a`, `b` (> 0).
fn smith_g2(a: f64, b: f64, alpha: f64) -> f64 {
    let lambda = |c: f64| 0.5 * ((1.0 + alpha * alpha * (1.0 - c * c) / (c * c)).sqrt() - 1.0);
    1.0 / (1.0 + lambda(a) + lambda(b))
}

/// The directional albedo of `m` for a view at cosine `cos_v`, per
/// channel, by midpoint quadrature: the microfacet parts over half vectors
/// distributed as D cos (l = reflect(v, h), dl = 4 v.h dh; for rough glass
/// also l refracted about h, f_t cos dl = (1 - F) D G2 v.h / (v.z eta^2)
/// dh, Walter et al. 2007, seen from outside: eta = the IOR), the diffuse
/// part over cosine-distributed directions.
fn albedo(m: &Material, cos_v: f64) -> [f64; 3] {
    const N: usize = 1024;
    let v = DVec3::new((1.0 - cos_v * cos_v).sqrt(), 0.0, cos_v);
    let c = m.base_color.as_dvec3();
    let alpha = (m.roughness as f64).powi(2);
    let f0 = ((m.ior as f64 - 1.0) / (m.ior as f64 + 1.0)).powi(2);
    let s = m.specular as f64;
    let (metal, dielectric, glass) = (m.w_metal as f64, m.w_dielectric as f64, m.w_glass as f64);
    // The layer's Fresnel per channel (KHR_materials_specular: F0 times the
    // specular colour, at most 1; the base loses its largest channel).
    let tint = m.specular_color.as_dvec3();
    let layer_f = |x: f64| {
        let f0c = (f0 * tint).min(DVec3::ONE);
        DVec3::new(schlick(f0c.x, x), schlick(f0c.y, x), schlick(f0c.z, x))
    };
    let mut total = DVec3::ZERO;
    for i in 0..N {
        let xi = (i as f64 + 0.5) / N as f64;
        for j in 0..N {
            let phi = 2.0 * PI * (j as f64 + 0.5) / N as f64;
            // Half vector with density D(h) cos(theta_h).
            let ch = ((1.0 - xi) / (1.0 + (alpha * alpha - 1.0) * xi)).sqrt();
            let sh = (1.0 - ch * ch).max(0.0).sqrt();
            let h = DVec3::new(sh * phi.cos(), sh * phi.sin(), ch);
            let vh = v.dot(h);
            let l = 2.0 * vh * h - v;
            if l.z > 0.0 && vh > 0.0 {
                // f cos / (D cos_h) dl/dh with f = F V D.
                let w = v_ggx(l.z, cos_v, alpha) * l.z * 4.0 * vh / ch;
                let fm = DVec3::new(schlick(c.x, vh), schlick(c.y, vh), schlick(c.z, vh));
                total += (metal * fm + dielectric * s * layer_f(vh)) * w;
            }
            if glass > 0.0 && vh > 0.0 {
                let eta = m.ior as f64;
                let (f, ct) = fresnel_dielectric(vh, eta);
                if l.z > 0.0 {
                    total += DVec3::splat(glass * f * smith_g2(l.z, cos_v, alpha) * vh / (cos_v * ch));
                }
                let t = -v / eta + (vh / eta - ct) * h;
                if f < 1.0 && t.z < 0.0 {
                    let g = smith_g2(-t.z, cos_v, alpha);
                    total += glass * c * ((1.0 - f) * g * vh / (cos_v * ch * eta * eta));
                }
            }
            // Diffuse: cosine-distributed l, f cos / pdf = (1 - s F(v.h)) c.
            let r = xi.sqrt();
            let l = DVec3::new(r * phi.cos(), r * phi.sin(), (1.0 - xi).sqrt());
            let hv = (v + l).normalize();
            total += dielectric * (1.0 - s * layer_f(v.dot(hv)).max_element()) * c;
        }
    }
    (total / (N * N) as f64).to_array()
}

/// The uniform white surround of a furnace: the constant background (BSDF
/// sampling alone), an emissive cube (next-event estimation and MIS on
/// triangles) or a uniform environment image (its importance sampling).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Surround {
    Background,
    Cube,
    Environment,
}

/// A 2 x 2 square of `material` through the origin, its normal tilted from
/// +z (towards the camera) by `theta` about x, seen from 10 units along z
/// with a 2 degree field of view, in `surround`.
fn sample_scene(material: Material, theta: f64, surround: Surround) -> Scene {
    let (s, c) = (theta.sin() as f32, theta.cos() as f32);
    let p = |x: f32, y: f32| Vec3::new(x, y * c, -y * s);
    let mut triangles: Vec<Triangle> = quad(p(-1., -1.), p(1., -1.), p(1., 1.), p(-1., 1.), 0).to_vec();
    let mut wall = Material::diffuse("surround", Vec3::ZERO);
    wall.emission = Vec3::ONE;
    if surround == Surround::Cube {
        triangles.extend(inward_cube(40.0, 1));
    }
    let white = pipecast::image::Image { width: 8, height: 4, pixels: vec![[1.0; 3]; 32] };
    Scene {
        triangles,
        materials: vec![material, wall],
        camera: camera(Vec3::new(0.0, 0.0, 10.0), Vec3::ZERO, 2.0),
        lights: vec![],
        environment: (surround == Surround::Environment).then_some(pipecast::scene::Environment {
            image: white,
            rotation: 0.0,
            strength: 1.0,
        }),
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    }
}

fn metal(color: Vec3, roughness: f32) -> Material {
    let mut m = Material::diffuse("metal", color);
    m.w_dielectric = 0.0;
    m.w_metal = 1.0;
    m.roughness = roughness;
    m
}

fn rough_glass(color: Vec3, roughness: f32, ior: f32) -> Material {
    let mut m = Material::diffuse("glass", color);
    m.w_dielectric = 0.0;
    m.w_glass = 1.0;
    m.transmission = 1.0;
    m.roughness = roughness;
    m.ior = ior;
    m
}

fn layered(color: Vec3, roughness: f32, specular: f32, ior: f32) -> Material {
    let mut m = Material::diffuse("layered", color);
    m.roughness = roughness;
    m.specular = specular;
    m.ior = ior;
    m
}

/// Renders the sample with both methods in both surrounds and holds each
/// image's mean, per channel, to `tol` (relative) of the quadrature.
fn check(material: Material, theta_deg: f64, tol: f64, what: &str) {
    let theta = theta_deg.to_radians();
    let expect = albedo(&material, theta.cos());
    for surround in [Surround::Background, Surround::Cube, Surround::Environment] {
        let scene = sample_scene(material.clone(), theta, surround);
        let mut s = settings(16, 1024, 2);
        if surround == Surround::Background {
            s.background = Vec3::ONE;
        }
        let pipe = PipeSettings { grid: Grid::Cells(16), ..PipeSettings::default() };
        for (method, img) in [("path", render(&scene, &s).0), ("pipe", render_pipe(&scene, &s, &pipe).0)] {
            let got = img.mean();
            eprintln!("{what} at {theta_deg} deg, {surround:?}, {method}: {got:?} vs {expect:?}");
            for ch in 0..3 {
                let rel = (got[ch] - expect[ch]).abs() / expect[ch];
                assert!(
                    rel <= tol,
                    "{what} at {theta_deg} deg ({surround:?}, {method}), channel {ch}: {} vs albedo {} ({rel:.2e} off)",
                    got[ch],
                    expect[ch]
                );
            }
        }
    }
}

#[test]
fn quadrature_of_the_lambertian_and_smooth_cases_is_exact() {
    // The quadrature itself: a Lambertian base integrates to its colour,
    // and a white metal of tiny roughness to 1.
    let a = albedo(&Material::diffuse("l", Vec3::new(0.5, 0.25, 1.0)), 0.6);
    assert!((a[0] - 0.5).abs() < 1e-9 && (a[1] - 0.25).abs() < 1e-9 && (a[2] - 1.0).abs() < 1e-9, "{a:?}");
    let m = albedo(&metal(Vec3::ONE, 0.01), 0.6);
    assert!((m[0] - 1.0).abs() < 1e-4, "{m:?}");
}

#[test]
fn white_rough_metal_renders_its_single_scattering_albedo() {
    // Single-scattering GGX loses what would reflect again off other
    // microfacets. At 30 degrees the albedo is 0.9949, 0.9041, 0.6280 and
    // 0.3352 at roughness 0.25, 0.5, 0.75 and 1 (alpha = roughness^2); at
    // roughness 1 (alpha = 1: D = 1/pi, V = 1 / (2 (n.l + n.v))) it is
    // exactly 1 - mu ln((1 + mu) / mu), mu = cos 30 degrees.
    let mu = 30f64.to_radians().cos();
    let exact = 1.0 - mu * ((1.0 + mu) / mu).ln();
    for (r, stated) in [(0.25f32, 0.9949), (0.5, 0.9041), (0.75, 0.6280), (1.0, 0.3352)] {
        let a = albedo(&metal(Vec3::ONE, r), mu)[0];
        eprintln!("roughness {r}: albedo {a:.6}");
        assert!((a - stated).abs() < 1e-4, "roughness {r}: albedo {a}, stated {stated}");
        if r == 1.0 {
            assert!((a - exact).abs() < 1e-6, "roughness 1: quadrature {a} vs closed form {exact}");
        }
        check(metal(Vec3::ONE, r), 30.0, 5e-3, &format!("white metal, roughness {r}"));
    }
}

#[test]
fn coloured_rough_metal_follows_schlick_at_grazing_views() {
    // Schlick's Fresnel from the base colour brightens the darker channels
    // towards white as the view grazes.
    let copper = Vec3::new(0.955, 0.638, 0.538);
    for theta in [0.0, 60.0, 75.0] {
        check(metal(copper, 0.5), theta, 5e-3, "copper, roughness 0.5");
    }
}

#[test]
fn layered_dielectric_renders_its_fresnel_mix() {
    // The Lambertian base under a GGX (and a smooth) specular layer, F0 =
    // 0.04 at IOR 1.5; a half-weight layer; and a high IOR.
    let red = Vec3::new(0.6, 0.06, 0.05);
    for (m, theta, what) in [
        (layered(red, 0.5, 1.0, 1.5), 30.0, "red plastic, roughness 0.5"),
        (layered(red, 0.5, 1.0, 1.5), 70.0, "red plastic, roughness 0.5"),
        (layered(red, 0.2, 0.5, 2.0), 45.0, "half layer, IOR 2, roughness 0.2"),
        (layered(Vec3::splat(0.8), 1.0, 1.0, 1.5), 60.0, "white plastic, roughness 1"),
        (layered(red, 0.0, 1.0, 1.5), 60.0, "red plastic, smooth layer"),
        (tinted(0.4), 30.0, "tinted layer (specular colour), roughness 0.4"),
        (tinted(0.4), 75.0, "tinted layer (specular colour), roughness 0.4"),
        (tinted(0.0), 45.0, "tinted smooth layer"),
    ] {
        check(m, theta, 5e-3, what);
    }
}

/// A grey dielectric whose layer KHR_materials_specular tints: F0 = 0.04 x
/// (4, 1.5, 0.5), the red channel's 0.16 the largest, which the base loses.
fn tinted(roughness: f32) -> Material {
    let mut m = layered(Vec3::splat(0.3), roughness, 1.0, 1.5);
    m.specular_color = Vec3::new(4.0, 1.5, 0.5);
    m
}

/// The dielectric's layer weight s F(n.v) at a view of cosine `cos_v`, and
/// the layer's share of its samples: s F(n.v) against the base's
/// (1 - s F(n.v)) mean(base colour).
fn layer_share(m: &Material, cos_v: f32) -> (f64, f64) {
    let f0 = ((m.ior as f64 - 1.0) / (m.ior as f64 + 1.0)).powi(2);
    let f0c = (f0 * m.specular_color.as_dvec3()).min(DVec3::ONE);
    let f = m.specular as f64 * schlick(f0c.max_element(), cos_v as f64);
    (f, f / (f + (1.0 - f) * m.base_color.element_sum() as f64 / 3.0))
}

const THETA_BINS: usize = 24;
const PHI_BINS: usize = 48;
/// Midpoint quadrature points per bin and axis for the expected counts.
const SUB: usize = 10;

/// The bin (uniform in cos theta and in phi) of a direction, over the
/// upper hemisphere (`z_span` 1) or the sphere (2: a lobe that transmits).
fn bin_of(d: Vec3, z_span: f32) -> usize {
    let t = (((1.0 - d.z) / z_span * THETA_BINS as f32) as usize).min(THETA_BINS - 1);
    let phi = d.y.atan2(d.x).rem_euclid(std::f32::consts::TAU);
    let p = ((phi / std::f32::consts::TAU * PHI_BINS as f32) as usize).min(PHI_BINS - 1);
    t * PHI_BINS + p
}

/// Pearson's chi-square of `lobe`'s samples at a view of cosine `cos_v`
/// against its own density (`lobe_eval`'s pdf, integrated over each bin),
/// bins expecting under 5 samples pooled, as a Wilson-Hilferty normal
/// deviate (about 4.3 at p = 1e-5). Also checks that the lobe is chosen
/// with probability `p_lobe`, and that every sample's pdf and weight are
/// the evaluation's density and f cos / pdf at its direction.
/// The density is `density`'s, `m`'s unless a test asks for a wrong one.
fn lobe_chi_square(
    gpu: &pipecast::gpu::Gpu,
    m: &Material,
    density: &Material,
    cos_v: f32,
    lobe: u32,
    p_lobe: f64,
) -> f64 {
    use pipecast::render::probe::{bsdf_samples, BsdfProbe};
    let n = 1 << 20;
    let v = Vec3::new((1.0 - cos_v * cos_v).sqrt(), 0.0, cos_v);
    let samples = bsdf_samples(gpu, m, &vec![BsdfProbe { v, l: Vec3::Z, lobe }; n], 1).unwrap();
    let chosen: Vec<_> = samples.iter().filter(|s| s.lobe == lobe).collect();
    let share = chosen.len() as f64 / n as f64;
    let sd = (p_lobe * (1.0 - p_lobe) / n as f64).sqrt();
    assert!((share - p_lobe).abs() <= 5.0 * sd + 1e-9, "lobe {lobe} chosen {share}, expected {p_lobe}");
    let z_span = if lobe == pipecast::render::contract::LOBE_ROUGH_GLASS { 2.0 } else { 1.0 };
    let mut observed = vec![0f64; THETA_BINS * PHI_BINS];
    for s in chosen.iter().filter(|s| s.ok) {
        observed[bin_of(s.dir, z_span)] += 1.0;
    }
    // Each sample's pdf and weight against the evaluation at its direction.
    let kept: Vec<_> = chosen.iter().filter(|s| s.ok).take(4096).collect();
    let at: Vec<BsdfProbe> = kept.iter().map(|s| BsdfProbe { v, l: s.dir, lobe }).collect();
    for (s, e) in kept.iter().zip(bsdf_samples(gpu, m, &at, 2).unwrap()) {
        assert!((s.pdf - e.eval_pdf).abs() <= 1e-3 * e.eval_pdf, "pdf {} vs {}", s.pdf, e.eval_pdf);
        // The diffuse base's evaluation is per unit albedo: the base colour
        // times (1 - s F(n.v)) / (1 - layer share).
        let albedo = if lobe == pipecast::render::contract::LOBE_DIFFUSE {
            let (f, share) = layer_share(m, cos_v);
            m.base_color * ((1.0 - f) / (1.0 - share)) as f32
        } else {
            Vec3::ONE
        };
        let w = albedo * e.eval / e.eval_pdf;
        assert!((s.weight - w).abs().max_element() <= 1e-3 * w.max_element(), "weight {} vs {w}", s.weight);
    }
    // Expected counts from the density by midpoint quadrature in (cos theta, phi).
    let mut points = Vec::with_capacity(THETA_BINS * PHI_BINS * SUB * SUB);
    for t in 0..THETA_BINS {
        for p in 0..PHI_BINS {
            for a in 0..SUB {
                for b in 0..SUB {
                    let z = 1.0 - z_span * (t as f32 + (a as f32 + 0.5) / SUB as f32) / THETA_BINS as f32;
                    let phi = std::f32::consts::TAU * (p as f32 + (b as f32 + 0.5) / SUB as f32) / PHI_BINS as f32;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    points.push(BsdfProbe { v, l: Vec3::new(r * phi.cos(), r * phi.sin(), z), lobe });
                }
            }
        }
    }
    let d_omega = (z_span as f64 / THETA_BINS as f64) * (2.0 * PI / PHI_BINS as f64) / (SUB * SUB) as f64;
    let mut expected = vec![0f64; THETA_BINS * PHI_BINS];
    for (i, e) in bsdf_samples(gpu, density, &points, 3).unwrap().iter().enumerate() {
        expected[i / (SUB * SUB)] += e.eval_pdf as f64 * d_omega * chosen.len() as f64;
    }
    let (mut chi2, mut cells, mut pooled_o, mut pooled_e) = (0.0, 0usize, 0.0, 0.0);
    for (o, e) in observed.iter().zip(&expected) {
        if *e < 5.0 {
            pooled_o += o;
            pooled_e += e;
        } else {
            chi2 += (o - e).powi(2) / e;
            cells += 1;
        }
    }
    if pooled_e > 0.0 {
        chi2 += (pooled_o - pooled_e).powi(2) / pooled_e.max(5.0);
        cells += 1;
    }
    let k = (cells - 1) as f64;
    let z = ((chi2 / k).powf(1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    eprintln!("lobe {lobe}, cos_v {cos_v}: chi2 {chi2:.1} over {cells} cells, z {z:.2}");
    z
}

#[test]
fn each_lobe_samples_its_own_density() {
    use pipecast::render::contract::{LOBE_DIFFUSE, LOBE_LAYER, LOBE_METAL, LOBE_ROUGH_GLASS};
    let gpu = gpu();
    let red = Vec3::new(0.6, 0.06, 0.05);
    let share = |s: f32, cos: f32| layer_share(&layered(red, 0.5, s, 1.5), cos).1;
    for (m, cos_v, lobe, p) in [
        (metal(Vec3::ONE, 0.5), 0.8, LOBE_METAL, 1.0),
        (metal(Vec3::new(0.955, 0.638, 0.538), 0.3), 0.3, LOBE_METAL, 1.0),
        (metal(Vec3::ONE, 1.0), 0.95, LOBE_METAL, 1.0),
        (layered(red, 0.6, 1.0, 1.5), 0.5, LOBE_LAYER, share(1.0, 0.5)),
        (layered(red, 0.6, 1.0, 1.5), 0.5, LOBE_DIFFUSE, 1.0 - share(1.0, 0.5)),
        (layered(red, 0.4, 0.5, 1.5), 0.15, LOBE_LAYER, share(0.5, 0.15)),
        (tinted(0.5), 0.6, LOBE_LAYER, layer_share(&tinted(0.5), 0.6).1),
        (tinted(0.5), 0.6, LOBE_DIFFUSE, 1.0 - layer_share(&tinted(0.5), 0.6).1),
        (rough_glass(Vec3::ONE, 0.5, 1.5), 0.7, LOBE_ROUGH_GLASS, 1.0),
        (rough_glass(Vec3::new(0.9, 0.6, 0.3), 0.3, 1.33), 0.2, LOBE_ROUGH_GLASS, 1.0),
        // Seen from inside (relative IOR below 1), past the critical angle too.
        (rough_glass(Vec3::ONE, 0.6, 1.0 / 1.5), 0.5, LOBE_ROUGH_GLASS, 1.0),
    ] {
        let z = lobe_chi_square(&gpu, &m, &m, cos_v, lobe, p);
        assert!(z < 4.3, "lobe {lobe} of {m:?} at cos_v {cos_v}: chi-square deviate {z:.2} (p < 1e-5)");
    }
    // The test sees a density 10% too narrow or too wide.
    for r in [0.45, 0.55] {
        let z = lobe_chi_square(&gpu, &metal(Vec3::ONE, 0.5), &metal(Vec3::ONE, r), 0.8, LOBE_METAL, 1.0);
        assert!(z > 10.0, "roughness 0.5 sampled, roughness {r}'s density: deviate only {z:.2}");
    }
    assert_clean(&gpu);
}

#[test]
fn rough_glass_renders_its_reflection_and_transmission() {
    // Seen from outside, a rough interface in a uniform white surround
    // reflects F and transmits (1 - F) / eta^2 of it (radiance compressed
    // into the glass's solid angle), less single-scattering GGX's loss.
    // The quadrature at a tiny roughness is the smooth closed form.
    let mu = 30f64.to_radians().cos();
    let (f, _) = fresnel_dielectric(mu, 1.5);
    let smooth = albedo(&rough_glass(Vec3::ONE, 0.01, 1.5), mu)[0];
    assert!((smooth - (f + (1.0 - f) / 2.25)).abs() < 1e-3, "{smooth} vs {}", f + (1.0 - f) / 2.25);
    for (m, theta, what) in [
        (rough_glass(Vec3::ONE, 0.3, 1.5), 30.0f64, "rough glass 0.3"),
        (rough_glass(Vec3::ONE, 0.7, 1.5), 30.0, "rough glass 0.7"),
        (rough_glass(Vec3::new(0.9, 0.6, 0.3), 0.5, 1.33), 60.0, "tinted rough glass, IOR 1.33"),
    ] {
        eprintln!("{what}: albedo {:?}", albedo(&m, theta.to_radians().cos()));
        check(m, theta, 5e-3, what);
    }
    // At IOR 1 the interface is not there: the surround itself, exactly.
    let scene = sample_scene(rough_glass(Vec3::ONE, 0.5, 1.0), 0.5, Surround::Background);
    let mut s = settings(16, 64, 2);
    s.background = Vec3::ONE;
    let (img, _) = render(&scene, &s);
    assert!(img.pixels.iter().all(|p| p.iter().all(|&c| (c - 1.0).abs() < 1e-6)), "{:?}", img.mean());
}
