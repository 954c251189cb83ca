//! Punctual lights (`KHR_lights_punctual`): a Lambertian plane lit by a
//! point, a spot or a directional light renders the analytic radiance
//! albedo / pi x I cos(theta) / r^2 (the spot's cone falloff included;
//! E cos(theta) for the directional light) at every pixel at depth 2, with
//! both methods; and the loader reads the lights as the specification
//! places them.

mod common;

use common::*;
use glam::Vec3;
use pipecast::image::Image;
use pipecast::render::pipe::PipeSettings;
use pipecast::scene::load::load_slice;
use pipecast::scene::{Light, LightKind, Material, Scene};
use serde_json::json;

const ALBEDO: f32 = 0.5;

/// A 6 x 6 Lambertian square in the plane z = 0, facing +z, lit by `light`
/// alone, seen from z = 3 with a 60 degree field of view.
fn plane(light: Light) -> Scene {
    let s = 3.0;
    Scene {
        triangles: quad(Vec3::new(-s, -s, 0.0), Vec3::new(s, -s, 0.0), Vec3::new(s, s, 0.0), Vec3::new(-s, s, 0.0), 0)
            .to_vec(),
        materials: vec![Material::diffuse("plane", Vec3::splat(ALBEDO))],
        camera: camera(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 60.0),
        lights: vec![light],
        environment: None,
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    }
}

/// The exact radiance of the plane at `p`.
fn radiance(light: &Light, p: Vec3) -> Vec3 {
    let n = Vec3::Z;
    let e = match light.kind {
        LightKind::Directional => light.intensity * n.dot(-light.direction).max(0.0),
        _ => {
            let to = light.position - p;
            let r2 = to.length_squared();
            let wi = to / r2.sqrt();
            let mut e = light.intensity * n.dot(wi).max(0.0) / r2;
            if let LightKind::Spot { inner, outer } = light.kind {
                let a = ((light.direction.dot(-wi) - outer.cos()) / (inner.cos() - outer.cos())).clamp(0.0, 1.0);
                e *= a * a;
            }
            e
        }
    };
    e * ALBEDO / std::f32::consts::PI
}

/// The analytic image: each pixel the mean over 8 x 8 points of its area
/// (the renderers' box filter) of the radiance where the camera ray meets
/// the plane.
fn exact(scene: &Scene, size: u32) -> Image {
    let cam = &scene.camera;
    let tan_half = (0.5 * cam.yfov).tan();
    let right = cam.forward.cross(cam.up).normalize() * tan_half;
    let up = cam.up * tan_half;
    let mut img = Image::new(size, size);
    for y in 0..size {
        for x in 0..size {
            let mut sum = Vec3::ZERO;
            for k in 0..64 {
                let fx = (x as f32 + (k % 8) as f32 / 8.0 + 1.0 / 16.0) / size as f32 * 2.0 - 1.0;
                let fy = 1.0 - (y as f32 + (k / 8) as f32 / 8.0 + 1.0 / 16.0) / size as f32 * 2.0;
                let dir = cam.forward + fx * right + fy * up;
                let p = cam.origin + dir * (-cam.origin.z / dir.z);
                sum += radiance(&scene.lights[0], p);
            }
            img.pixels[(y * size + x) as usize] = (sum / 64.0).to_array();
        }
    }
    img
}

/// Largest per-pixel deviation relative to the image's peak, and the
/// per-channel relative difference of the means.
fn differences(img: &Image, exact: &Image) -> (f64, f64) {
    let peak = exact.pixels.iter().flat_map(|p| p.iter()).fold(0.0f32, |a, &b| a.max(b)) as f64;
    let worst = img
        .pixels
        .iter()
        .zip(&exact.pixels)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] - q[c]).abs() as f64))
        .fold(0.0, f64::max);
    let (m, e) = (img.mean(), exact.mean());
    let mean = (0..3).map(|c| (m[c] - e[c]).abs() / e[c]).fold(0.0, f64::max);
    (worst / peak, mean)
}

fn lights() -> Vec<(&'static str, Light)> {
    let intensity = Vec3::new(2.0, 1.0, 0.5);
    vec![
        (
            "point",
            Light { kind: LightKind::Point, position: Vec3::new(0.3, -0.2, 1.0), direction: -Vec3::Z, intensity },
        ),
        (
            "spot",
            Light {
                kind: LightKind::Spot { inner: 20f32.to_radians(), outer: 40f32.to_radians() },
                position: Vec3::new(-0.2, 0.1, 1.2),
                direction: Vec3::new(0.2, 0.1, -1.0).normalize(),
                intensity,
            },
        ),
        (
            "directional",
            Light {
                kind: LightKind::Directional,
                position: Vec3::ZERO,
                direction: Vec3::new(0.3, -0.2, -1.0).normalize(),
                intensity,
            },
        ),
    ]
}

#[test]
fn a_lambertian_plane_renders_each_lights_analytic_radiance() {
    for (what, light) in lights() {
        let scene = plane(light);
        let s = settings(32, 256, 2);
        let exact = exact(&scene, 32);
        let (img, stats) = render(&scene, &s);
        let (worst, mean) = differences(&img, &exact);
        eprintln!("{what}: path tracer: worst pixel {worst:.2e} of the peak, mean {mean:.2e}");
        // One light, always chosen, and a delta: the only noise is where
        // in its pixel a sample falls.
        assert!(worst < 5e-3 && mean < 1e-3, "{what}: path tracer off by {worst} (pixel), {mean} (mean)");
        assert_eq!(stats.nonfinite, 0);
        // Pipe casting: one joint per vertex is the path tracer, ray for
        // ray; its default grid averages the next-event samples over each
        // joint's cell (most where a cell straddles the spot's cone edge:
        // 2.9% of the peak, last run).
        assert_vertex_pipe_is_path(&scene, &s, &img, &stats, what);
        let (pipe, _) = render_pipe(&scene, &s, &PipeSettings::default());
        let (worst, mean) = differences(&pipe, &exact);
        eprintln!("{what}: pipe casting, default grid: worst pixel {worst:.2e} of the peak, mean {mean:.2e}");
        assert!(worst < 0.05 && mean < 5e-3, "{what}: pipe casting off by {worst} (pixel), {mean} (mean)");
    }
}

#[test]
fn lights_and_emissive_triangles_share_next_event_estimation() {
    // A point light and an emissive square above the plane: the image is
    // the sum of the two lit alone, whatever share of samples each gets.
    let point = lights()[0].1;
    let mut lamp = Material::diffuse("lamp", Vec3::ZERO);
    lamp.emission = Vec3::new(1.0, 2.0, 3.0);
    // Out of the camera's view (which reaches 0.87 from the axis at its
    // height), facing down.
    let lamp_quad =
        quad(Vec3::new(1.2, 0.0, 1.5), Vec3::new(1.2, 0.5, 1.5), Vec3::new(1.7, 0.5, 1.5), Vec3::new(1.7, 0.0, 1.5), 1);
    let with = |lights: Vec<Light>, lamp_on: bool| {
        let mut scene = plane(point);
        scene.lights = lights;
        scene.materials.push(lamp.clone());
        if lamp_on {
            scene.triangles.extend(lamp_quad);
        }
        render(&scene, &settings(24, 1024, 2)).0
    };
    let both = with(vec![point], true);
    let light_only = with(vec![point], false);
    let lamp_only = with(vec![], true);
    let (b, l, q) = (both.mean(), light_only.mean(), lamp_only.mean());
    for c in 0..3 {
        let sum = l[c] + q[c];
        assert!((b[c] - sum).abs() < 5e-3 * sum, "channel {c}: both {} vs light {} + lamp {}", b[c], l[c], q[c]);
    }
}

#[test]
fn the_loader_places_punctual_lights_as_the_specification_says() {
    let (mut doc, bin) = triangle_gltf(&[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]], [0.0; 3]);
    doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
    doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
        {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 8.0, "range": 10.0},
        {"type": "spot", "intensity": 2.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}},
        {"type": "directional", "intensity": 3.0},
        {"type": "spot", "intensity": 1.0, "spot": {"innerConeAngle": 1.0, "outerConeAngle": 0.5}},
        {"name": "dark", "type": "point", "intensity": -1.0}
    ]}});
    // Nodes 0 and 1 are the mesh and the camera; the lights' nodes follow,
    // turned a quarter about +x (the spot: -z to +y) and about -x (the
    // directional light: -z to -y).
    let quarter = std::f32::consts::FRAC_1_SQRT_2;
    let nodes = doc["nodes"].as_array_mut().unwrap();
    for (light, node) in [
        (0, json!({"translation": [1.0, 2.0, 3.0]})),
        (1, json!({"translation": [0.0, 1.0, 0.0], "rotation": [quarter, 0.0, 0.0, quarter]})),
        (2, json!({"rotation": [-quarter, 0.0, 0.0, quarter]})),
        (3, json!({})),
        (4, json!({})),
    ] {
        let mut node = node;
        node["extensions"] = json!({"KHR_lights_punctual": {"light": light}});
        nodes.push(node);
    }
    doc["scenes"] = json!([{"nodes": [0, 1, 2, 3, 4, 5, 6]}]);
    let scene = load_slice(&glb(&doc, &bin), "l.glb", None, None).unwrap();
    let all = scene.warnings.join("\n");
    assert_eq!(scene.lights.len(), 4, "the dark light is skipped: {all}");
    // The loader centres the scene on its triangles' bounds (centre (0, 0, 0) here).
    let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
    let [point, spot, sun, clamped] = [scene.lights[0], scene.lights[1], scene.lights[2], scene.lights[3]];
    assert_eq!(point.kind, LightKind::Point);
    assert!(close(point.position, Vec3::new(1.0, 2.0, 3.0)), "{point:?}");
    assert!(close(point.intensity, Vec3::new(8.0, 4.0, 2.0)), "{point:?}");
    assert_eq!(spot.kind, LightKind::Spot { inner: 0.2, outer: 0.6 });
    // A quarter turn about +x takes -z to +y.
    assert!(close(spot.direction, Vec3::Y) && close(spot.position, Vec3::Y), "{spot:?}");
    assert_eq!(sun.kind, LightKind::Directional);
    assert!(close(sun.direction, -Vec3::Y) && close(sun.intensity, Vec3::splat(3.0)), "{sun:?}");
    match clamped.kind {
        LightKind::Spot { inner, outer } => assert!(inner < outer && outer == 0.5, "{clamped:?}"),
        k => panic!("{k:?}"),
    }
    for needle in ["range is not modelled", "outside 0 <= inner < outer", "light 'dark'"] {
        assert_eq!(
            scene.warnings.iter().filter(|w| w.contains(needle)).count(),
            1,
            "one warning about {needle}: {all}"
        );
    }
    assert!(!all.contains("no emissive"), "lights light the scene: {all}");
}
