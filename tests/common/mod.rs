//! Helpers shared by the integration tests: a validated GPU, small scenes
//! built in code, and a GLB writer for loader tests.
#![allow(dead_code)]

use glam::Vec3;
use pipecast::gpu::{Gpu, GpuOptions};
use pipecast::image::Image;
use pipecast::render::gpu_scene::GpuScene;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::{auto, Method, RenderSettings, RenderStats};
use pipecast::scene::{Camera, Material, Scene, Triangle};

/// A device with the Khronos validation layer on; every test that uses it
/// ends with `assert_clean`.
pub fn gpu() -> Gpu {
    Gpu::new(&GpuOptions { validation: true, ..GpuOptions::default() })
        .expect("a Vulkan device with VK_LAYER_KHRONOS_validation")
}

pub fn assert_clean(gpu: &Gpu) {
    assert_eq!(gpu.validation_errors(), 0, "validation errors: {:#?}", gpu.validation_messages());
}

pub fn settings(size: u32, spp: u32, depth: u32) -> RenderSettings {
    RenderSettings { width: size, height: size, spp, depth, seed: 1, ..RenderSettings::default() }
}

/// Path-traces `scene` on a fresh validated device.
pub fn render(scene: &Scene, s: &RenderSettings) -> (Image, RenderStats) {
    let gpu = gpu();
    let gs = GpuScene::upload(&gpu, scene).expect("upload");
    let out = pipecast::render::render(&gpu, &gs, &scene.camera, s, &Method::Path, |_| {}).expect("render");
    drop(gs);
    assert_clean(&gpu);
    out
}

/// `--method auto` on `scene` on a fresh validated device: the pilots'
/// choice (printed) and what the render after them did.
pub fn render_auto(scene: &Scene, s: &RenderSettings) -> (auto::Choice, auto::Outcome) {
    let gpu = gpu();
    let gs = GpuScene::upload(&gpu, scene).unwrap();
    let (tracer, mut caster) = auto::renderers(&gpu, &gs, &scene.camera, s).unwrap();
    let choice = auto::pilot(&tracer, &mut caster, &scene.camera, s).unwrap();
    eprintln!("{}", choice.describe(s));
    let outcome = auto::render(&tracer, &mut caster, &scene.camera, &choice, |_| {}).unwrap();
    drop(tracer);
    drop(caster);
    drop(gs);
    assert_clean(&gpu);
    (choice, outcome)
}

/// Renders `scene` with pipe casting on a fresh validated device.
pub fn render_pipe(scene: &Scene, s: &RenderSettings, p: &PipeSettings) -> (Image, RenderStats) {
    let gpu = gpu();
    let gs = GpuScene::upload(&gpu, scene).expect("upload");
    let method = Method::Pipe(p.clone());
    let out = pipecast::render::render(&gpu, &gs, &scene.camera, s, &method, |_| {}).expect("pipe render");
    drop(gs);
    assert_clean(&gpu);
    out
}

/// Asserts that pipe casting with one joint per vertex (and one camera
/// sample) traces the path tracer's rays and renders its image `img` to
/// 1e-6 relative, on `scene` with `s`.
pub fn assert_vertex_pipe_is_path(scene: &Scene, s: &RenderSettings, img: &Image, stats: &RenderStats, what: &str) {
    let vertex = PipeSettings { grid: Grid::PerVertex, camera_samples: Some(1), ..PipeSettings::default() };
    let (pv, pv_stats) = render_pipe(scene, s, &vertex);
    assert_eq!(pv_stats.rays, stats.rays, "{what}: the same rays");
    let same = img
        .pixels
        .iter()
        .zip(&pv.pixels)
        .all(|(p, q)| (0..3).all(|c| (p[c] - q[c]).abs() <= 1e-6 * p[c].abs().max(1e-3)));
    assert!(same, "{what}: pipe casting at --grid vertex differs from the path tracer");
}

/// The bundled Cornell box.
pub fn cornell() -> Scene {
    pipecast::scene::load::load_slice(pipecast::DEFAULT_SCENE, pipecast::DEFAULT_SCENE_NAME, None, None).unwrap()
}

/// Two triangles a-b-c, a-c-d, front face counter-clockwise.
pub fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3, material: u32) -> [Triangle; 2] {
    let n = (b - a).cross(c - a).normalize();
    [Triangle { p: [a, b, c], n: [n; 3], material }, Triangle { p: [a, c, d], n: [n; 3], material }]
}

/// The six faces of the cube [-h, h]^3, facing inwards.
pub fn inward_cube(h: f32, material: u32) -> Vec<Triangle> {
    let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z) * h;
    let faces = [
        quad(v(-1., -1., -1.), v(1., -1., -1.), v(1., -1., 1.), v(-1., -1., 1.), material), // floor, up
        quad(v(-1., 1., 1.), v(1., 1., 1.), v(1., 1., -1.), v(-1., 1., -1.), material),     // ceiling, down
        quad(v(-1., -1., -1.), v(-1., 1., -1.), v(1., 1., -1.), v(1., -1., -1.), material), // back, +z
        quad(v(-1., -1., 1.), v(1., -1., 1.), v(1., 1., 1.), v(-1., 1., 1.), material),     // front, -z
        quad(v(-1., -1., 1.), v(-1., 1., 1.), v(-1., 1., -1.), v(-1., -1., -1.), material), // left, +x
        quad(v(1., -1., -1.), v(1., 1., -1.), v(1., 1., 1.), v(1., -1., 1.), material),     // right, -x
    ];
    faces.iter().flatten().map(facing_origin).collect()
}

/// The triangle, re-wound (normals too) so that its front faces the origin.
pub fn facing_origin(t: &Triangle) -> Triangle {
    let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]);
    if n.dot(-t.centroid()) < 0.0 {
        let n = -n.normalize();
        Triangle { p: [t.p[0], t.p[2], t.p[1]], n: [n; 3], material: t.material }
    } else {
        *t
    }
}

/// A UV sphere facing outwards, with exact vertex normals when `smooth`
/// (else flat: an exactly convex polyhedron).
pub fn sphere(center: Vec3, radius: f32, rings: u32, segments: u32, smooth: bool, material: u32) -> Vec<Triangle> {
    let point = |i: u32, j: u32| {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        let ph = 2.0 * std::f32::consts::PI * j as f32 / segments as f32;
        Vec3::new(th.sin() * ph.cos(), th.cos(), -th.sin() * ph.sin())
    };
    let mut out = Vec::new();
    for i in 0..rings {
        for j in 0..segments {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            for tri in [[a, b, c], [a, c, d]] {
                let p = tri.map(|n| center + n * radius);
                let face = (p[1] - p[0]).cross(p[2] - p[0]);
                if face.length_squared() > 1e-12 {
                    let n = if smooth { tri } else { [face.normalize(); 3] };
                    out.push(Triangle { p, n, material });
                }
            }
        }
    }
    out
}

/// A camera at `origin` looking at `target`.
pub fn camera(origin: Vec3, target: Vec3, yfov_deg: f32) -> Camera {
    let forward = (target - origin).normalize();
    let up = (Vec3::Y - forward * Vec3::Y.dot(forward)).normalize();
    Camera { origin, forward, up, yfov: yfov_deg.to_radians(), aspect: None }
}

/// The closed furnace: a camera inside a cube whose walls all emit `le`
/// and reflect diffusely with albedo `albedo`.
pub fn furnace(le: f32, albedo: f32) -> Scene {
    let mut wall = Material::diffuse("wall", Vec3::splat(albedo));
    wall.emission = Vec3::splat(le);
    Scene::new(inward_cube(1.0, 0), vec![wall], camera(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.5, 0.1, -1.0), 60.0))
}

/// The furnace's exact radiance at light depth `depth`: le (1 + a + ... + a^(D-1)).
pub fn furnace_value(le: f64, albedo: f64, depth: u32) -> f64 {
    (0..depth).map(|k| le * albedo.powi(k as i32)).sum()
}

/// Writes a binary glTF (GLB) with `json` (its one buffer = `bin`).
pub fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut j = json.to_string().into_bytes();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b);
    out
}

/// A one-mesh glTF: `positions` as triangles (indexed 0..n), one material
/// that emits `emission`, and a camera at z = 3 looking down -z. Returns the
/// JSON (buffer 0 is `bin`, unnamed: pass both to `glb`) and the buffer.
pub fn triangle_gltf(positions: &[[f32; 3]], emission: [f32; 3]) -> (serde_json::Value, Vec<u8>) {
    let mut bin = Vec::new();
    for p in positions {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"camera": 0, "translation": [0.0, 0.0, 3.0]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01, "aspectRatio": 1.0}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0.0}, "emissiveFactor": emission}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": bin.len()}],
        "buffers": [{"byteLength": bin.len()}]
    });
    (json, bin)
}

/// Per-channel image mean and the largest relative deviation of a pixel.
pub fn check_uniform(img: &Image, expect: f64, mean_tol: f64, pixel_tol: f64, what: &str) {
    let m = img.mean();
    for (c, mc) in m.iter().enumerate() {
        assert!((mc - expect).abs() <= mean_tol * expect, "{what}: channel {c} mean {mc} vs exact {expect}");
    }
    let worst =
        img.pixels.iter().flat_map(|p| p.iter()).map(|&v| (v as f64 - expect).abs() / expect).fold(0.0, f64::max);
    assert!(worst <= pixel_tol, "{what}: a pixel is {worst:.4} off (relative) the exact {expect}");
}

/// The bundled mirror-and-glass scene (scenes/mirror-glass.gltf).
pub fn mirror_glass() -> Scene {
    pipecast::app::load_scene(
        Some(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/mirror-glass.gltf")),
        None,
    )
    .unwrap()
}

/// Largest |a - b| / (|b| + 1e-3) over every pixel and channel.
pub fn worst_relative(a: &Image, b: &Image) -> f32 {
    a.pixels
        .iter()
        .flatten()
        .zip(b.pixels.iter().flatten())
        .map(|(x, y)| (x - y).abs() / (y.abs() + 1e-3))
        .fold(0.0, f32::max)
}

/// Mean of each `b` x `b` block, per channel.
pub fn blocks(img: &Image, b: u32) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for by in 0..img.height / b {
        for bx in 0..img.width / b {
            let mut m = [0.0f64; 3];
            for y in by * b..(by + 1) * b {
                for x in bx * b..(bx + 1) * b {
                    let p = img.at(x, y);
                    (0..3).for_each(|c| m[c] += p[c] as f64 / (b * b) as f64);
                }
            }
            out.push(m);
        }
    }
    out
}
