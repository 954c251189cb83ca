//! Scenes with known answers: the closed furnace, and specular objects in a
//! uniform background.

mod common;
use common::*;
use glam::Vec3;
use pipecast::image::Image;
use pipecast::scene::{Material, Scene};

#[test]
fn closed_furnace_matches_the_geometric_series() {
    for (albedo, depth) in [(0.5f32, 1u32), (0.5, 2), (0.5, 8), (0.8, 5), (0.0, 4)] {
        let (img, stats) = render(&furnace(1.0, albedo), &settings(16, 64, depth));
        let exact = furnace_value(1.0, albedo as f64, depth);
        check_uniform(&img, exact, 0.005, 0.06, &format!("albedo {albedo}, depth {depth}"));
        assert_eq!(stats.nonfinite, 0);
    }
}

#[test]
fn closed_furnace_with_russian_roulette_stays_unbiased() {
    let mut s = settings(16, 256, 12);
    s.russian_roulette = Some(2);
    let (img, _) = render(&furnace(1.0, 0.7), &s);
    check_uniform(&img, furnace_value(1.0, 0.7, 12), 0.01, 0.25, "roulette from segment 2");
}

fn in_background(material: Material, smooth: bool, spp: u32, depth: u32) -> Image {
    let scene = Scene {
        triangles: sphere(Vec3::ZERO, 1.0, 48, 96, smooth, 0),
        materials: vec![material],
        camera: camera(Vec3::new(0.0, 0.3, 3.0), Vec3::ZERO, 50.0),
        lights: vec![],
        environment: None,
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    };
    let mut s = settings(24, spp, depth);
    s.background = Vec3::splat(0.75);
    render(&scene, &s).0
}

#[test]
fn perfect_mirror_in_a_uniform_background_renders_the_background() {
    let mut mirror = Material::diffuse("mirror", Vec3::ONE);
    mirror.w_dielectric = 0.0;
    mirror.w_metal = 1.0;
    mirror.roughness = 0.0;
    // A convex mirror reflects each camera ray once: exact at any depth >= 2.
    check_uniform(&in_background(mirror.clone(), false, 4, 2), 0.75, 1e-5, 1e-5, "flat-shaded mirror sphere");
    // Smooth shading normals can send a reflection below the geometric
    // surface; such paths end (as in Mitsuba), a loss only at grazing angles.
    check_uniform(&in_background(mirror, true, 16, 8), 0.75, 1e-3, 0.07, "smooth mirror sphere");
}

#[test]
fn glass_sphere_in_a_uniform_background_renders_the_background() {
    for ior in [1.01f32, 1.5, 2.4] {
        let mut glass = Material::diffuse("glass", Vec3::ONE);
        glass.w_dielectric = 0.0;
        glass.w_glass = 1.0;
        glass.roughness = 0.0;
        glass.ior = ior;
        // Paths still inside after the last segment are lost: with smooth
        // normals (a sphere) almost none are at depth 64 (about a dozen of
        // the 36,864 grazing internal-reflection chains).
        check_uniform(&in_background(glass.clone(), true, 64, 64), 0.75, 5e-4, 0.05, &format!("glass, IOR {ior}"));
        // A faceted sphere traps some light by internal reflection, so the
        // image brightens towards the background as the depth grows.
        let means: Vec<f64> =
            [4, 16, 64].iter().map(|&d| in_background(glass.clone(), false, 16, d).mean()[0]).collect();
        assert!(
            means[0] < means[1] && means[1] < means[2] && means[2] <= 0.75 + 1e-6,
            "faceted glass, IOR {ior}: {means:?}"
        );
    }
}

#[test]
fn depth_one_sees_emitters_only() {
    let (img, _) = render(&furnace(2.0, 0.9), &settings(8, 4, 1));
    check_uniform(&img, 2.0, 1e-6, 1e-6, "depth 1");
}

/// Each face of the furnace split into an n x n grid: 12 n^2 triangles.
fn subdivided_furnace(n: u32) -> Scene {
    let mut scene = furnace(1.0, 0.5);
    let mut tris = Vec::with_capacity(12 * (n * n) as usize);
    for t in scene.triangles.chunks_exact(2) {
        // Each face is two triangles sharing the diagonal a-c.
        let shared: Vec<Vec3> = t[0].p.iter().filter(|p| t[1].p.contains(p)).copied().collect();
        let b = *t[0].p.iter().find(|p| !t[1].p.contains(p)).unwrap();
        let d = *t[1].p.iter().find(|p| !t[0].p.contains(p)).unwrap();
        let (a, c) = (shared[0], shared[1]);
        let at = |i: u32, j: u32| {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            a.lerp(b, u).lerp(d.lerp(c, u), v)
        };
        for i in 0..n {
            for j in 0..n {
                let q = common::quad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), 0);
                tris.extend(q.iter().map(common::facing_origin));
            }
        }
    }
    scene.triangles = tris;
    scene
}

#[test]
fn two_million_triangle_furnace_stays_exact() {
    let scene = subdivided_furnace(409);
    assert!(scene.triangles.len() >= 2_000_000);
    let (img, _) = render(&scene, &settings(16, 16, 4));
    check_uniform(&img, furnace_value(1.0, 0.5, 4), 0.01, 0.2, "2M-triangle furnace");
}

#[test]
fn furnace_stays_exact_at_2_pow_20_spp() {
    // 2^20 samples of each of 4 pixels, in batches: the host accumulates in
    // f64, and pipe casting's joint sums (f32, one per joint over 4 million
    // records at grid 1) add chunk sums of 32 records, so neither drifts
    // beyond the estimate's own noise (about 3e-4 per pixel here).
    let s = settings(2, 1 << 20, 2);
    let exact = furnace_value(1.0, 0.5, 2);
    let (img, _) = render(&furnace(1.0, 0.5), &s);
    check_uniform(&img, exact, 1e-3, 2e-3, "path tracing, 2^20 spp");
    let p = pipecast::render::pipe::PipeSettings { grid: pipecast::render::pipe::Grid::Cells(1), ..Default::default() };
    let s = pipecast::render::RenderSettings { memory: 64 << 20, ..s };
    let (img, stats) = render_pipe(&furnace(1.0, 0.5), &s, &p);
    check_uniform(&img, exact, 1e-3, 2e-3, "pipe casting, 2^20 spp");
    assert!(stats.pipe().unwrap().batches > 1);
}
