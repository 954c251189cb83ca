//! Both methods at the extremes: deep paths, blinding and faint lights,
//! planted non-finite values, degenerate cameras and geometry, tiny and
//! thin images.

mod common;
use common::*;
use glam::Vec3;
use pipecast::app::load_scene;
use pipecast::image::tonemap;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::RenderSettings;
use pipecast::scene::{Material, Scene, Triangle};

#[test]
fn deep_furnace_with_albedo_099_stays_on_its_value() {
    // 64 segments: sum of 0.99^k for k < 64, about 47.4. Roulette at this
    // albedo (survival capped at 0.95) is unbiased but noisy: over seeds the
    // image mean spreads by +-1.5% at 256 spp and +-1.4% at 1024 spp (for
    // pipe casting as for path tracing: the same paths), so it gets 4096 spp
    // and a 2% tolerance (about 3 sigma).
    let exact = furnace_value(1.0, 0.99, 64);
    for (rr, spp, tol) in [(None, 256, 0.01), (Some(4), 4096, 0.02)] {
        let mut s = settings(8, spp, 64);
        s.russian_roulette = rr;
        let (img, stats) = render(&furnace(1.0, 0.99), &s);
        let m = img.mean()[0];
        assert!((m - exact).abs() < tol * exact, "roulette {rr:?}: {m} vs {exact}");
        assert_eq!(stats.nonfinite, 0);
        // Pipe casting: 63 levels of sweeps over joints that mix records
        // of every depth.
        let p = PipeSettings { grid: Grid::Cells(8), ..PipeSettings::default() };
        let (img, stats) = render_pipe(&furnace(1.0, 0.99), &s, &p);
        let m = img.mean()[0];
        assert!((m - exact).abs() < tol * exact, "pipe casting, roulette {rr:?}: {m} vs {exact}");
        assert_eq!(stats.nonfinite, 0);
        assert_eq!(stats.pipe().unwrap().nonfinite_joints, 0);
    }
}

/// Pipe casting at the default grid.
fn pipe(
    scene: &Scene,
    s: &pipecast::render::RenderSettings,
) -> (pipecast::image::Image, pipecast::render::RenderStats) {
    render_pipe(scene, s, &PipeSettings::default())
}

#[test]
fn emitter_strength_from_1e_minus_6_to_1e8_gives_the_same_tone_mapped_image() {
    let base = load_scene(None, None).unwrap();
    let s = settings(32, 16, 8);
    for method in [render, pipe] {
        let reference = tonemap(&method(&base, &s).0, 0.0);
        for (scale, ev) in [(1e-6f32, 6.0 * 10f32.log2()), (1e8, -8.0 * 10f32.log2())] {
            let mut scene = base.clone();
            scene.materials.iter_mut().for_each(|m| m.emission *= scale);
            let (img, stats) = method(&scene, &s);
            assert_eq!(stats.nonfinite, 0);
            assert_eq!(stats.pipe().map_or(0, |p| p.nonfinite_joints), 0);
            assert!(img.pixels.iter().flatten().all(|v| v.is_finite()));
            let toned = tonemap(&img, ev);
            let off = reference.iter().zip(&toned).filter(|(a, b)| a.abs_diff(**b) > 1).count();
            assert!(
                off <= reference.len() / 1000,
                "scale {scale}: {off} of {} 8-bit values differ by more than 1",
                reference.len()
            );
        }
    }
}

#[test]
fn a_planted_nan_is_counted_and_contained() {
    // One emitter radiates NaN: every sample that sees it is dropped and
    // counted; no pixel becomes NaN.
    let mut scene = load_scene(None, None).unwrap();
    let light = scene.materials.iter().position(|m| m.is_emitter()).unwrap();
    scene.materials[light].emission = Vec3::new(f32::NAN, 1.0, 1.0);
    let (img, stats) = render(&scene, &settings(16, 4, 4));
    assert!(stats.nonfinite > 0);
    assert!(img.pixels.iter().flatten().all(|v| v.is_finite()));
    // Pipe casting drops a non-finite path whole, before any of its records
    // reaches a joint: even one joint for the whole scene (grid 1), shared by
    // every path, stays finite, and so does every pixel.
    for grid in [Grid::Cells(1), Grid::Cells(64)] {
        let p = PipeSettings { grid, ..PipeSettings::default() };
        let (pipe, stats) = render_pipe(&scene, &settings(16, 4, 4), &p);
        assert!(stats.nonfinite > 0, "{grid:?}");
        assert!(stats.pipe().unwrap().records > 0, "{grid:?}: the finite paths still record");
        assert!(pipe.pixels.iter().flatten().all(|v| v.is_finite()), "{grid:?}");
        // In a graph of four batches, whose kept segments trace each path's
        // camera sample again and mark the dropped paths in bits of their
        // own, the same paths are dropped and the image is the one batch's.
        let four = RenderSettings { batch: Some(1), ..settings(16, 4, 4) };
        let (kept, kept_stats) = render_pipe(&scene, &four, &p);
        assert_eq!(kept_stats.pipe().unwrap().graph_batches, 4, "{grid:?}");
        assert_eq!(kept_stats.nonfinite, stats.nonfinite, "{grid:?}");
        let worst = worst_relative(&kept, &pipe);
        assert!(worst < 1e-6, "{grid:?}: {worst}");
    }
}

fn one_triangle(p: [Vec3; 3], camera_at: Vec3, look_at: Vec3) -> Scene {
    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
    let mut m = Material::diffuse("lit", Vec3::splat(0.5));
    m.emission = Vec3::ONE;
    m.double_sided = true;
    Scene {
        triangles: vec![Triangle { p, n: [n; 3], material: 0 }],
        materials: vec![m],
        camera: camera(camera_at, look_at, 60.0),
        lights: vec![],
        environment: None,
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    }
}

#[test]
fn degenerate_views_and_geometry_render_finite_images() {
    let tri = [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
    let huge = [Vec3::new(-1e7, -1e7, 0.0), Vec3::new(1e7, -1e7, 0.0), Vec3::new(0.0, 1e7, 0.0)];
    let cases = [
        ("camera exactly on the surface", one_triangle(tri, Vec3::new(0.0, -0.5, 0.0), Vec3::new(0.0, -0.5, -1.0))),
        ("grazing view along the plane", one_triangle(tri, Vec3::new(0.0, -3.0, 1e-4), Vec3::new(0.0, 1.0, 0.0))),
        ("one huge triangle", one_triangle(huge, Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO)),
        ("camera inside a closed box", furnace(1.0, 0.5)),
    ];
    for (what, scene) in cases {
        for method in [render, pipe] {
            let (img, stats) = method(&scene, &settings(16, 4, 4));
            assert_eq!(stats.nonfinite, 0, "{what}");
            assert!(img.pixels.iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "{what}");
        }
    }
    // Facing the huge emitter head-on, every pixel sees its front: Le = 1 at
    // depth 1.
    let (img, _) = render(&one_triangle(huge, Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO), &settings(8, 1, 1));
    assert!(img.pixels.iter().flatten().all(|&v| v == 1.0));
}

#[test]
fn one_pixel_and_extreme_aspect_ratios() {
    let scene = load_scene(None, None).unwrap();
    for (w, h) in [(1, 1), (1024, 1), (1, 1024)] {
        let mut s = settings(1, 4, 4);
        (s.width, s.height) = (w, h);
        for method in [render, pipe] {
            let (img, _) = method(&scene, &s);
            assert_eq!(img.pixels.len(), (w * h) as usize);
            assert!(img.pixels.iter().flatten().all(|v| v.is_finite()));
        }
    }
}
