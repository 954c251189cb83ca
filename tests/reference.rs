//! The bundled scenes agree with an independent renderer: Mitsuba 3's
//! converged images of the same scenes (tests/data/*-mitsuba-64.exr, made
//! by scripts/mitsuba_reference.py with the commands in its docstring).

mod common;
use common::*;
use pipecast::app::load_scene;
use pipecast::image::{read_exr, Errors, Image};
use std::path::Path;

fn reference(name: &str) -> Image {
    read_exr(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)).unwrap()
}

/// Per-channel image means within `mean_tol` and `b` x `b` block means
/// within `block_tol` (relative) of the reference; returns the per-pixel
/// relative differences of the channel sums, sorted.
fn compare(img: &Image, reference: &Image, mean_tol: f64, b: u32, block_tol: f64) -> Vec<f64> {
    let (m, r) = (img.mean(), reference.mean());
    for c in 0..3 {
        assert!((m[c] - r[c]).abs() <= mean_tol * r[c], "channel {c}: mean {} vs Mitsuba {}", m[c], r[c]);
    }
    for (i, (a, b)) in blocks(img, b).iter().zip(blocks(reference, b)).enumerate() {
        for c in 0..3 {
            let tol = block_tol * b[c] + 1e-4;
            assert!((a[c] - b[c]).abs() <= tol, "block {i} channel {c}: {} vs Mitsuba {}", a[c], b[c]);
        }
    }
    let mut rel: Vec<f64> = img
        .pixels
        .iter()
        .zip(&reference.pixels)
        .map(|(p, q)| {
            let (a, b) = (p.iter().sum::<f32>() as f64, q.iter().sum::<f32>() as f64);
            (a - b).abs() / b.max(0.05)
        })
        .collect();
    rel.sort_by(f64::total_cmp);
    rel
}

#[test]
fn cornell_box_matches_mitsuba() {
    let scene = load_scene(None, None).unwrap();
    let (img, stats) = render(&scene, &settings(64, 1024, 8));
    assert_eq!(stats.nonfinite, 0);
    // 8x8 blocks hold 65536 of our samples each: within 3% of Mitsuba's.
    let rel = compare(&img, &reference("cornell-box-mitsuba-64.exr"), 0.005, 8, 0.03);
    // Per pixel (1024 samples): the relative RMS difference stays at the noise level.
    let rms = (rel.iter().map(|r| r * r).sum::<f64>() / rel.len() as f64).sqrt();
    let worst = rel[rel.len() - 1];
    eprintln!("relative RMS per-pixel difference {rms:.4}, worst {worst:.4}");
    assert!(rms < 0.06, "per-pixel relative RMS difference {rms}");
    assert!(worst < 0.5, "a pixel differs by {worst} (relative)");
}

#[test]
fn mirror_and_glass_match_mitsuba() {
    let scene =
        load_scene(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/mirror-glass.gltf")), None).unwrap();
    let (img, stats) = render(&scene, &settings(64, 512, 8));
    assert_eq!(stats.nonfinite, 0);
    // Caustics make single pixels noisy (fireflies), so blocks of 16x16
    // pixels and the median pixel carry the per-pixel comparison.
    let rel = compare(&img, &reference("mirror-glass-mitsuba-64.exr"), 0.01, 16, 0.03);
    let median = rel[rel.len() / 2];
    eprintln!("median relative per-pixel difference {median:.4}");
    // The noise alone puts the median near 0.065 at 512 spp; a flipped or
    // shifted image would be far above this bound.
    assert!(median < 0.1, "median per-pixel relative difference {median}");
}

/// Per-channel means over the pixels whose centre's camera ray passes
/// within `inner` of each sphere's angular radius from its centre, for the
/// spheres of the materials named `prefix...`, in material order.
fn sphere_means(scene: &pipecast::scene::Scene, img: &Image, prefix: &str, inner: f32) -> Vec<(String, [f64; 3])> {
    let cam = &scene.camera;
    let tan_half = (0.5 * cam.yfov).tan();
    let right = cam.forward.cross(cam.up).normalize() * tan_half * img.width as f32 / img.height as f32;
    let up = cam.up * tan_half;
    let mut out = Vec::new();
    for (index, m) in scene.materials.iter().enumerate().filter(|(_, m)| m.name.starts_with(prefix)) {
        let points: Vec<glam::Vec3> =
            scene.triangles.iter().filter(|t| t.material == index as u32).flat_map(|t| t.p).collect();
        let center = points.iter().copied().sum::<glam::Vec3>() / points.len() as f32;
        let radius = points.iter().map(|p| p.distance(center)).fold(0.0, f32::max);
        let to = center - cam.origin;
        let limit = inner * (radius / to.length()).asin();
        let (mut sum, mut n) = ([0.0f64; 3], 0);
        for y in 0..img.height {
            for x in 0..img.width {
                let fx = (x as f32 + 0.5) / img.width as f32 * 2.0 - 1.0;
                let fy = 1.0 - (y as f32 + 0.5) / img.height as f32 * 2.0;
                let dir = (cam.forward + fx * right + fy * up).normalize();
                if dir.angle_between(to) < limit {
                    let p = img.at(x, y);
                    (0..3).for_each(|c| sum[c] += p[c] as f64);
                    n += 1;
                }
            }
        }
        assert!(n >= 12, "{}: only {n} pixels", m.name);
        out.push((m.name.clone(), sum.map(|s| s / n as f64)));
    }
    out
}

/// The material grid against Mitsuba, sphere by sphere: image means within
/// 0.5%, `block` x `block` blocks within 3%, each sphere's inner disk (its
/// silhouette left out) within `sphere_tol(name)` per channel.
fn material_grid_against(
    scene: &pipecast::scene::Scene,
    reference_name: &str,
    block: u32,
    sphere_tol: impl Fn(&str) -> f64,
) {
    let mut s = settings(64, 1024, 8);
    s.width = 96;
    let (img, stats) = render(scene, &s);
    assert_eq!(stats.nonfinite, 0);
    let reference = reference(reference_name);
    let rel = compare(&img, &reference, 0.005, block, 0.03);
    let median = rel[rel.len() / 2];
    eprintln!("median relative per-pixel difference {median:.4}");
    assert!(median < 0.05, "median per-pixel relative difference {median}");
    for prefix in ["metal", "dielectric"] {
        let ours = sphere_means(scene, &img, prefix, 0.7);
        let theirs = sphere_means(scene, &reference, prefix, 0.7);
        for ((name, a), (_, b)) in ours.iter().zip(&theirs) {
            let worst = (0..3).map(|c| (a[c] - b[c]).abs() / b[c]).fold(0.0, f64::max);
            eprintln!("{name}: {a:.4?} vs Mitsuba {b:.4?}, worst channel {worst:.4}");
            assert!(worst < sphere_tol(name), "{name}: {a:?} vs Mitsuba {b:?}");
        }
    }
}

fn material_grid() -> pipecast::scene::Scene {
    load_scene(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/material-grid.gltf")), None).unwrap()
}

#[test]
fn material_grid_matches_mitsuba() {
    // Rough metals and layered dielectrics (glTF's metallic-roughness BRDF)
    // against Mitsuba 3 rendering the specification's formulas with its own
    // sampling (scripts/mitsuba_reference.py's `gltf` BSDF).
    material_grid_against(&material_grid(), "material-grid-mitsuba-64.exr", 8, |_| 0.02);
}

#[test]
fn material_grid_under_the_sky_matches_mitsuba() {
    // The same under scenes/sky.hdr turned by 30 degrees: Mitsuba's
    // `envmap`, with the same mapping and its own sampling, against the
    // environment's importance sampling and MIS. The sun's glints in the
    // smooth spheres are found by camera rays alone (a delta reflection of
    // a small, bright source), so 16x16 blocks carry the per-block bound,
    // as for the caustics of the mirror-and-glass scene (one 8x8 block
    // over a glint differed by 8% in green), and the smooth spheres, whose
    // inner disks hold glints, are held to 8% (the smooth dielectric: 6.5%
    // at 1024 spp; 2.3% at 4096 in a development run: noise, falling as it
    // should).
    let mut scene = material_grid();
    let image = pipecast::app::read_environment(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sky.hdr"),
        &pipecast::scene::budget::LoadBudget::default(),
    )
    .unwrap();
    scene.environment = Some(pipecast::scene::Environment { image, rotation: 30f32.to_radians(), strength: 1.0 });
    material_grid_against(&scene, "material-grid-sky-mitsuba-64.exr", 16, |name| {
        if name.ends_with("r0.0") {
            0.08
        } else {
            0.02
        }
    });
}

#[test]
fn textured_scene_matches_mitsuba() {
    // scenes/textured.gltf: base-colour textures (sRGB; nearest on the
    // floor, bilinear and scaled by KHR_texture_transform on the striped
    // sphere), a metallic-roughness texture on the banded metal (the `gltf`
    // BSDF reading the same texture in Mitsuba), an emissive texture, the
    // floor's normal map (pipecast's MikkTSpace tangents against Mitsuba's
    // frame from dp/du, with its 3.7.1 flipping and terminator shadowing
    // off) and an alpha-MASK screen (Mitsuba's `mask` under `volpath`, so
    // that shadow rays pass its holes too), against Mitsuba 3's bitmap
    // textures: image means within 0.5%, 8x8 blocks within 5% (the dark
    // corners carry 1024 spp of glossy and emissive noise: 4% in one).
    let scene = load_scene(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/textured.gltf")), None).unwrap();
    against_mitsuba_64(&scene, "textured-mitsuba-64.exr", 0.06);
}

/// `scene` at 64x64, 1024 spp, depth 8 against a Mitsuba reference: image
/// means within 0.5%, 8x8 blocks within 5%, the median per-pixel relative
/// difference below `median_tol`.
fn against_mitsuba_64(scene: &pipecast::scene::Scene, reference_name: &str, median_tol: f64) {
    let (img, stats) = render(scene, &settings(64, 1024, 8));
    assert_eq!(stats.nonfinite, 0);
    let reference = reference(reference_name);
    let (m, r) = (img.mean(), reference.mean());
    eprintln!("image means over Mitsuba's: {:.4} {:.4} {:.4}", m[0] / r[0], m[1] / r[1], m[2] / r[2]);
    let rel = compare(&img, &reference, 0.005, 8, 0.05);
    let median = rel[rel.len() / 2];
    eprintln!("median relative per-pixel difference {median:.4}");
    assert!(median < median_tol, "median per-pixel relative difference {median}");
}

#[test]
fn point_light_room_matches_mitsuba() {
    // scenes/punctual-lights.gltf without its spot light (glTF's cone
    // falloff is not Mitsuba's): the Cornell room lit only by its
    // KHR_lights_punctual point light, against Mitsuba's `point` emitter of
    // the same radiant intensity (tests/lights.rs holds the spot to the
    // analytic radiance instead). Image means within 0.5%, 8x8 blocks
    // within 5% (the room is dim and lit indirectly in most blocks).
    let mut scene =
        load_scene(Some(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/punctual-lights.gltf")), None).unwrap();
    let spots = scene.lights.len();
    scene.lights.retain(|l| !matches!(l.kind, pipecast::scene::LightKind::Spot { .. }));
    assert_eq!((spots, scene.lights.len()), (2, 1));
    against_mitsuba_64(&scene, "punctual-point-mitsuba-64.exr", 0.05);
}

#[test]
fn error_against_mitsuba_falls_as_one_over_spp() {
    // L2 is a sum of squared errors: the variance part falls as 1/spp, so
    // 16x the samples should cut it by close to 16x while the bias is nil.
    let scene = load_scene(None, None).unwrap();
    let reference = reference("cornell-box-mitsuba-64.exr");
    let l2 = |spp| Errors::between(&render(&scene, &settings(64, spp, 8)).0, &reference).unwrap().l2_rgb;
    let (coarse, fine) = (l2(16), l2(256));
    assert!(fine < coarse / 10.0, "L2 RGB at 16 spp {coarse}, at 256 spp {fine}");
}

#[test]
fn error_metrics_follow_their_definitions() {
    let reference = Image { width: 2, height: 1, pixels: vec![[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]] };
    let image = Image { width: 2, height: 1, pixels: vec![[1.5, 1.0, 1.0], [0.0, 0.0, -2.0]] };
    let e = Errors::between(&image, &reference).unwrap();
    assert!((e.l1_rgb - 2.5).abs() < 1e-12 && (e.l2_rgb - 4.25).abs() < 1e-12);
    let gray = 0.2126 * 0.5 + 0.0722 * 2.0;
    assert!((e.l1_gray - gray).abs() < 1e-9, "{}", e.l1_gray);
    assert!((e.l2_gray - (0.2126f64 * 0.5).powi(2) - (0.0722f64 * 2.0).powi(2)).abs() < 1e-9);
    assert!((e.rmse - (4.25f64 / 6.0).sqrt()).abs() < 1e-12);
    assert!((e.rel_mse - (0.25 / 1.01 + 4.0 / 0.01) / 6.0).abs() < 1e-9);
    assert!(Errors::between(&image, &Image::new(1, 1)).is_err());
}
