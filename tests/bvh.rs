//! The GPU's traversal of the wide BVH agrees hit for hit with a
//! brute-force CPU intersector, on random and degenerate triangles, for
//! 8-, 4- and 2-wide nodes (the last deep enough that the traversal stack
//! outgrows its registers); its statistics count what is known by hand.

mod common;
use common::*;
use glam::Vec3;
use pipecast::render::gpu_scene::{GpuScene, Layout, Split};
use pipecast::render::probe::{closest_hits, counted_closest_hits, ProbeHit, ProbeRay};
use pipecast::scene::wide_bvh::BVH_STACK_REGS;
use pipecast::scene::{Material, Scene, Triangle};

/// A small deterministic generator (SplitMix64), so the test needs no crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn vec(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.next(), self.next(), self.next()) * (hi - lo) + Vec3::splat(lo)
    }

    fn dir(&mut self) -> Vec3 {
        loop {
            let v = self.vec(-1.0, 1.0);
            if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// The same Moller-Trumbore test as `shaders/lib/bvh.wgsl`, in f32.
fn intersect(t: &Triangle, o: Vec3, d: Vec3) -> Option<(f32, f32, f32)> {
    let e1 = t.p[1] - t.p[0];
    let e2 = t.p[2] - t.p[0];
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    let inv = 1.0 / det;
    let tv = o - t.p[0];
    let u = tv.dot(pv) * inv;
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    let dist = e2.dot(qv) * inv;
    (det != 0.0 && u >= 0.0 && v >= 0.0 && u + v <= 1.0 && dist > 0.0).then_some((dist, u, v))
}

fn brute_force(tris: &[Triangle], r: &ProbeRay) -> Option<ProbeHit> {
    let mut best: Option<ProbeHit> = None;
    for (i, t) in tris.iter().enumerate() {
        if let Some((dist, u, v)) = intersect(t, r.origin, r.dir) {
            if dist < r.t_max && best.is_none_or(|b| dist < b.t) {
                best = Some(ProbeHit { t: dist, triangle: i as u32, u, v });
            }
        }
    }
    best
}

/// How close a hit lies to its triangle's edges, in barycentric units.
fn edge_margin(h: &ProbeHit) -> f32 {
    h.u.min(h.v).min(1.0 - h.u - h.v)
}

fn triangles(rng: &mut Rng) -> Vec<Triangle> {
    let mut out = Vec::new();
    let mut add = |p: [Vec3; 3]| {
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or(Vec3::Z);
        out.push(Triangle { p, n: [n; 3], material: 0 });
    };
    for _ in 0..3000 {
        let c = rng.vec(-1.0, 1.0);
        let s = 0.02 + 0.3 * rng.next();
        add([c + rng.vec(-s, s), c + rng.vec(-s, s), c + rng.vec(-s, s)]);
    }
    for _ in 0..100 {
        let a = rng.vec(-1.0, 1.0);
        let b = rng.vec(-1.0, 1.0);
        add([a, a, b]); // repeated vertex: zero area
        add([a, 0.5 * (a + b), b]); // collinear: zero area
        add([a, b, b + rng.vec(-1e-6, 1e-6)]); // sliver
        add([a, a + rng.vec(-1e-4, 1e-4), a + rng.dir() * 2.0]); // needle
    }
    // Coincident (z-fighting) pairs and one huge triangle.
    for _ in 0..50 {
        let c = rng.vec(-1.0, 1.0);
        let p = [c, c + rng.vec(-0.2, 0.2), c + rng.vec(-0.2, 0.2)];
        add(p);
        add(p);
    }
    add([Vec3::new(-1e4, -3.0, -1e4), Vec3::new(1e4, -3.0, -1e4), Vec3::new(0.0, -3.0, 1e4)]);
    out
}

fn rays(rng: &mut Rng) -> Vec<ProbeRay> {
    let mut out = Vec::new();
    for i in 0..20000 {
        let origin = rng.vec(-2.0, 2.0);
        let mut dir = rng.dir();
        if i % 10 == 0 {
            // Axis-aligned directions exercise the zero-component slab test.
            dir = [Vec3::X, -Vec3::Y, Vec3::Z, -Vec3::X][i / 10 % 4];
        }
        let t_max = if i % 3 == 0 { 0.5 + rng.next() } else { f32::MAX };
        out.push(ProbeRay { origin, dir, t_max });
    }
    out
}

/// A scene of `tris` under one diffuse material.
fn soup_scene(tris: Vec<Triangle>) -> Scene {
    Scene {
        triangles: tris,
        materials: vec![Material::diffuse("m", Vec3::ONE)],
        camera: camera(Vec3::Z, Vec3::ZERO, 40.0),
        lights: vec![],
        environment: None,
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    }
}

/// One triangle in the plane z = 0, across (-1, -1) to (1, 1).
fn one_triangle() -> Scene {
    soup_scene(vec![Triangle {
        p: [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
        n: [Vec3::Z; 3],
        material: 0,
    }])
}

fn layout(gpu: &pipecast::gpu::Gpu, bvh_width: usize) -> Layout {
    Layout { binding_limit: gpu.info.max_storage_buffer_range, bvh_width }
}

#[test]
fn gpu_traversal_matches_brute_force() {
    let mut rng = Rng(7);
    let tris = triangles(&mut rng);
    let rays = rays(&mut rng);
    let scene = soup_scene(tris.clone());
    let cpu: Vec<Option<ProbeHit>> = rays.iter().map(|r| brute_force(&tris, r)).collect();
    let total_hits = cpu.iter().filter(|h| h.is_some()).count();
    assert!(total_hits > 5000, "the test must exercise hits ({total_hits})");
    let gpu = gpu();
    for width in [8, 4, 2] {
        let gs = GpuScene::upload_with(&gpu, &scene, &layout(&gpu, width)).unwrap();
        if width == 2 {
            assert!(gs.bvh_depth > BVH_STACK_REGS as usize + 1, "depth {}: the stack must spill", gs.bvh_depth);
        }
        let hits = closest_hits(&gpu, &gs, &rays).unwrap();
        let (mut same, mut ties, mut edges) = (0, 0, 0);
        for ((r, gpu_hit), cpu_hit) in rays.iter().zip(&hits).zip(&cpu) {
            match (gpu_hit, cpu_hit) {
                (None, None) => same += 1,
                (Some(g), Some(c)) if g.triangle == c.triangle => {
                    assert!((g.t - c.t).abs() <= 1e-5 * c.t.max(1.0), "{r:?}: t {} vs {}", g.t, c.t);
                    same += 1;
                }
                (Some(g), Some(c)) if (g.t - c.t).abs() <= 1e-5 * c.t.max(1.0) => ties += 1,
                (g, c) => {
                    let near_edge = |h: &Option<ProbeHit>| h.as_ref().is_some_and(|h| edge_margin(h) < 1e-4);
                    assert!(near_edge(g) || near_edge(c), "width {width}, {r:?}: GPU {g:?} vs CPU {c:?}");
                    edges += 1;
                }
            }
        }
        assert!(edges <= rays.len() / 1000, "width {width}: {edges} disagreements on edges");
        eprintln!(
            "width {width} ({} nodes, depth {}): {same} identical, {ties} ties, {edges} edge cases, {total_hits} hits",
            gs.bvh_nodes, gs.bvh_depth
        );
    }
    assert_clean(&gpu);
}

#[test]
fn traversal_statistics_count_what_is_known_by_hand() {
    // One triangle: the root alone, with one leaf. Every ray visits the
    // root (the traversal tests its children's boxes, never its own box);
    // only a ray that enters the leaf's box tests the triangle.
    let gpu = gpu();
    let mut gs = GpuScene::upload(&gpu, &one_triangle()).unwrap();
    assert_eq!((gs.bvh_nodes, gs.bvh_depth), (1, 1));
    gs.features.traversal_stats = true;
    let ray = |o: Vec3, d: Vec3| ProbeRay { origin: o, dir: d, t_max: f32::MAX };
    let by_hand = [
        ray(Vec3::new(0.0, 0.0, 2.0), -Vec3::Z), // hits
        ray(Vec3::new(5.0, 0.0, 2.0), -Vec3::Z), // misses the leaf's box
        ray(Vec3::new(0.0, 0.0, 2.0), Vec3::Z),  // points away from it
        ray(Vec3::new(0.9, 0.9, 2.0), -Vec3::Z), // in the box, beside the triangle
    ];
    let (hits, stats) = counted_closest_hits(&gpu, &gs, &by_hand).unwrap();
    assert!(hits[0].is_some() && hits[1..].iter().all(|h| h.is_none()), "{hits:?}");
    assert_eq!(stats.rays, [4, 0, 0], "probe rays count as camera rays");
    assert_eq!(stats.nodes, [4, 0, 0], "one visit a ray: the root");
    assert_eq!(stats.tris, [2, 0, 0], "the two rays that enter the leaf's box");
    // Counting changes no hit, on a scene of many levels.
    let mut rng = Rng(3);
    let tris = triangles(&mut rng);
    let rays = rays(&mut rng);
    let mut gs = GpuScene::upload_with(&gpu, &soup_scene(tris), &layout(&gpu, 4)).unwrap();
    let plain = closest_hits(&gpu, &gs, &rays).unwrap();
    gs.features.traversal_stats = true;
    let (counted, stats) = counted_closest_hits(&gpu, &gs, &rays).unwrap();
    assert_eq!(plain, counted);
    assert_eq!(stats.rays[0], rays.len() as u64);
    assert!(stats.nodes[0] >= rays.len() as u64 && stats.tris[0] > 0, "{stats:?}");
    drop(gs);
    assert_clean(&gpu);
}

#[test]
fn single_triangle_and_empty_misses() {
    let scene = one_triangle();
    let gpu = gpu();
    let gs = GpuScene::upload(&gpu, &scene).unwrap();
    let rays = [
        ProbeRay { origin: Vec3::new(0.0, 0.0, 2.0), dir: -Vec3::Z, t_max: f32::MAX },
        ProbeRay { origin: Vec3::new(0.0, 0.0, 2.0), dir: Vec3::Z, t_max: f32::MAX },
        ProbeRay { origin: Vec3::new(0.0, 0.0, 2.0), dir: -Vec3::Z, t_max: 1.5 },
        ProbeRay { origin: Vec3::new(5.0, 0.0, 2.0), dir: -Vec3::Z, t_max: f32::MAX },
    ];
    let hits = closest_hits(&gpu, &gs, &rays).unwrap();
    assert!((hits[0].unwrap().t - 2.0).abs() < 1e-6);
    assert_eq!(&hits[1..], &[None, None, None]);
    drop(gs);
    assert_clean(&gpu);
}

#[test]
fn arrays_split_over_several_bindings_give_the_same_image_and_hits() {
    // Small binding limits force the Cornell box's vertex and shading arrays
    // (1728 bytes each) into two and four bindings.
    let scene = pipecast::app::load_scene(None, None).unwrap();
    let s = settings(16, 4, 6);
    let gpu = gpu();
    let whole = GpuScene::upload(&gpu, &scene).unwrap();
    assert!(whole.features.splits.iter().all(|s| *s == Split::WHOLE));
    let render = |gs: &GpuScene| {
        pipecast::render::render(&gpu, gs, &scene.camera, &s, &pipecast::render::Method::Path, |_| {}).unwrap().0
    };
    let image = render(&whole);
    for (limit, parts) in [(1024, 2), (512, 4)] {
        let split = GpuScene::upload_with(&gpu, &scene, &Layout { binding_limit: limit, bvh_width: 8 }).unwrap();
        let f = split.features.splits;
        assert_eq!([f[0].parts, f[1].parts, f[2].parts], [parts, parts, 1], "{f:?}");
        assert!(render(&split).pixels == image.pixels, "{parts} parts");
    }
    // And the nodes over two, with the others over four (random triangles).
    let mut rng = Rng(5);
    let soup = soup_scene(triangles(&mut rng));
    let rays = rays(&mut rng);
    let whole = GpuScene::upload(&gpu, &soup).unwrap();
    let limit = (whole.bvh_nodes as u64 * 80).div_ceil(2).max(soup.triangles.len() as u64 * 48 / 4 + 16);
    let split = GpuScene::upload_with(&gpu, &soup, &Layout { binding_limit: limit, bvh_width: 8 }).unwrap();
    let f = split.features.splits;
    assert_eq!([f[0].parts, f[1].parts, f[2].parts], [4, 4, 2], "{f:?} at {limit} bytes");
    assert_eq!(closest_hits(&gpu, &whole, &rays).unwrap(), closest_hits(&gpu, &split, &rays).unwrap());
    // More than the bindings pipecast gives an array is a clear error.
    let layout = Layout { binding_limit: 256, bvh_width: 8 };
    let err = GpuScene::upload_with(&gpu, &scene, &layout).err().expect("too small a limit");
    assert!(err.to_string().contains("maxStorageBufferRange"), "{err}");
    drop((whole, split));
    assert_clean(&gpu);
}

#[test]
fn parallel_build_gives_the_sequential_tree() {
    let mut rng = Rng(11);
    let mut tris = Vec::new();
    while tris.len() < 200_000 {
        tris.extend(triangles(&mut rng));
    }
    let one = pipecast::scene::bvh::Bvh::build_on(&tris, 1);
    let four = pipecast::scene::bvh::Bvh::build_on(&tris, 4);
    assert_eq!(one.order, four.order);
    assert_eq!(bytemuck::cast_slice::<_, u8>(&one.nodes), bytemuck::cast_slice::<_, u8>(&four.nodes));
    assert_eq!(one.depth, four.depth);
}
