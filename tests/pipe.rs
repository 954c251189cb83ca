//! Pipe casting: its ties to the path tracer and to analytic answers, the
//! joint hash, convergence in the grid, and determinism.

mod common;

use common::*;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::RenderSettings;

/// Largest relative difference between two images' pixels (with a floor).
fn max_rel_diff(a: &pipecast::image::Image, b: &pipecast::image::Image) -> f64 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| {
            (0..3).map(move |c| ((p[c] - q[c]).abs() as f64) / (p[c].abs().max(q[c].abs()) as f64).max(1e-3))
        })
        .fold(0.0, f64::max)
}

/// A furnace pixel's largest deviation: a joint's value is the mean of its
/// records' noisy next-event and emission samples (exact in expectation),
/// and at fine grids a joint holds few records, fewer still since each half
/// of the samples builds its own joints (render/estimate.rs); the image's
/// mean is held to 0.5%.
const FURNACE_PIXEL_TOL: f64 = 0.08;

#[test]
fn one_joint_per_vertex_reproduces_the_path_tracer() {
    let load = |f: &str| pipecast::scene::load::load_file(std::path::Path::new(f), None).unwrap();
    let mirror_glass = load("scenes/mirror-glass.gltf");
    // Rough metals and layered dielectrics: microfacet vertices fold into
    // the edges like mirrors, with their next-event samples.
    let material_grid = load("scenes/material-grid.gltf");
    // Textures (base colour, metallic-roughness, emissive).
    let textured = load("scenes/textured.gltf");
    let cases = [
        (cornell(), 1, None),
        (cornell(), 2, None),
        (cornell(), 3, None),
        (cornell(), 8, None),
        (cornell(), 12, Some(3)),
        (mirror_glass, 8, None),
        (material_grid.clone(), 2, None),
        (material_grid, 8, Some(3)),
        (textured, 8, None),
    ];
    for (scene, depth, rr) in cases {
        let mut s = settings(32, 4, depth);
        s.russian_roulette = rr;
        s.background = glam::Vec3::new(0.2, 0.3, 0.4);
        let (pt, pt_stats) = render(&scene, &s);
        let p = PipeSettings { grid: Grid::PerVertex, camera_samples: Some(1), ..PipeSettings::default() };
        let (pc, pc_stats) = render_pipe(&scene, &s, &p);
        let diff = max_rel_diff(&pt, &pc);
        eprintln!("depth {depth}: max rel diff {diff:e}, rays {} vs {}", pt_stats.rays, pc_stats.rays);
        assert_eq!(pt_stats.rays, pc_stats.rays, "the same paths, ray for ray");
        assert!(
            diff < 1e-6,
            "depth {depth}: pipe casting with per-vertex joints differs from the path tracer by {diff}"
        );
    }
}

#[test]
fn short_segments_everywhere_with_the_gather_reproduce_the_path_tracer() {
    // With every edge short (64 cell sides, at the coarsest grids), each
    // record takes its edge's value from its own path's next record; with
    // the final gather and one camera sample each pixel sample is then its
    // own path's estimate, at any grid, roulette and escapes included.
    // (Only where depth is exact: past a specular chain, levels count
    // diffuse vertices and the path tracer segments, docs/pipe-casting.md.)
    // Without short segments the same grids are far from it.
    for (scene, depth, rr) in [(cornell(), 3, None), (cornell(), 8, None), (cornell(), 12, Some(3))] {
        let mut s = settings(32, 4, depth);
        s.russian_roulette = rr;
        s.background = glam::Vec3::new(0.2, 0.3, 0.4);
        let (pt, pt_stats) = render(&scene, &s);
        for grid in [Grid::Cells(1), Grid::Cells(4), Grid::Adaptive] {
            let p = PipeSettings {
                grid,
                gather: true,
                camera_samples: Some(1),
                short_segments: 64.0,
                jitter: grid == Grid::Cells(4),
                ..PipeSettings::default()
            };
            let (pc, pc_stats) = render_pipe(&scene, &s, &p);
            let diff = max_rel_diff(&pt, &pc);
            let ps = pc_stats.pipe().unwrap();
            eprintln!("depth {depth}, {grid:?}: max rel diff {diff:e}, short edges {} of {}", ps.short_edges, ps.edges);
            assert_eq!(pt_stats.rays, pc_stats.rays, "the same paths, ray for ray");
            assert!(ps.short_edges > 0, "depth {depth}, {grid:?}: no short edge");
            // Measured: at most 4.4e-7 (docs/pipe-casting.md).
            assert!(diff < 1e-6, "depth {depth}, {grid:?}: differs from the path tracer by {diff}");
            if depth >= 8 && grid == Grid::Cells(1) {
                let shared = PipeSettings { short_segments: 0.0, ..p };
                let diff = max_rel_diff(&pt, &render_pipe(&scene, &s, &shared).0);
                assert!(diff > 0.1, "depth {depth}: without short segments grid 1 differs by only {diff}");
            }
        }
    }
}

#[test]
fn short_segments_keep_the_furnace_exact() {
    // Uniform radiance: a path's own continuation has the joints' value too.
    let scene = furnace(1.0, 0.6);
    for (grid, short, gather, jitter, k, depth) in [
        (Grid::Cells(4), 1.0, false, false, 1, 3),
        (Grid::Cells(4), 64.0, false, false, 1, 8),
        (Grid::Cells(16), 0.5, true, false, 1, 6),
        (Grid::Cells(16), 4.0, false, true, 4, 64),
        (Grid::Adaptive, 1.0, false, false, 4, 2),
        (Grid::Adaptive, 2.0, true, true, 4, 8),
    ] {
        let p = PipeSettings {
            grid,
            short_segments: short,
            gather,
            jitter,
            camera_samples: Some(k),
            ..PipeSettings::default()
        };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        let what = format!("{grid:?}, short {short}, gather {gather}, jitter {jitter}, K {k}, depth {depth}");
        check_uniform(&img, furnace_value(1.0, 0.6, depth), 0.005, FURNACE_PIXEL_TOL, &what);
        let ps = stats.pipe().unwrap();
        assert_eq!(stats.nonfinite, 0, "{what}");
        assert_eq!(ps.short_edges > 0, depth > 2, "{what}: {} short edges", ps.short_edges);
    }
}

#[test]
fn closed_furnace_is_exact_at_any_grid() {
    // Uniform radiance has no spatial bias: every joint sees the same value.
    let scene = furnace(1.0, 0.6);
    for (grid, normals, gather, depth) in [
        (1, true, false, 6),
        (1, false, false, 6),
        (4, true, true, 6),
        (64, true, false, 3),
        (256, true, false, 8),
        (16, true, false, 1),
        (16, true, true, 2),
        (16, true, false, 2),
    ] {
        let p = PipeSettings { grid: Grid::Cells(grid), joint_normals: normals, gather, ..PipeSettings::default() };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        let what = format!("grid {grid}, normals {normals}, gather {gather}, depth {depth}");
        check_uniform(&img, furnace_value(1.0, 0.6, depth), 0.005, FURNACE_PIXEL_TOL, &what);
        let ps = stats.pipe().unwrap();
        assert_eq!(stats.nonfinite, 0, "{what}");
        // Depth 1 sees emitters only: no diffuse vertex records anything.
        assert_eq!(ps.records > 0, depth > 1, "{what}");
    }
}

#[test]
fn jittered_cells_keep_the_furnace_exact_and_the_bits() {
    // A vertex moved by up to half a cell may land in a neighbouring cell:
    // uniform radiance still gives every joint the same value.
    let scene = furnace(1.0, 0.6);
    for (grid, depth) in [(4, 1), (4, 3), (4, 8), (64, 3), (16, 8), (16, 64)] {
        let p = PipeSettings { grid: Grid::Cells(grid), jitter: true, ..PipeSettings::default() };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        let what = format!("grid {grid}, depth {depth}, jitter");
        check_uniform(&img, furnace_value(1.0, 0.6, depth), 0.005, FURNACE_PIXEL_TOL, &what);
        assert_eq!(stats.nonfinite, 0, "{what}");
    }
    // On the Cornell box it changes the image, the same way for a seed.
    let s = settings(32, 8, 6);
    let p = PipeSettings { grid: Grid::Cells(16), ..PipeSettings::default() };
    let jittered = PipeSettings { jitter: true, ..p.clone() };
    let (plain, _) = render_pipe(&cornell(), &s, &p);
    let (a, _) = render_pipe(&cornell(), &s, &jittered);
    assert!(render_pipe(&cornell(), &s, &jittered).0.pixels == a.pixels);
    let differing = a.pixels.iter().zip(&plain.pixels).filter(|(x, y)| x != y).count();
    assert!(differing > a.pixels.len() / 2, "jitter changed only {differing} pixels");
    // One joint per vertex ignores it: still the path tracer's image.
    let vertex =
        PipeSettings { grid: Grid::PerVertex, jitter: true, camera_samples: Some(1), ..PipeSettings::default() };
    assert!(max_rel_diff(&render(&cornell(), &s).0, &render_pipe(&cornell(), &s, &vertex).0) < 1e-6);
}

#[test]
fn the_adaptive_grid_and_the_finest_uniform_grid_keep_the_furnace_exact() {
    // Footprint cells of every size (far below a pixel to the whole scene),
    // growing along the path or not, jittered or not, with camera samples:
    // uniform radiance gives every joint, at every level, the same value.
    let scene = furnace(1.0, 0.6);
    for (cell_pixels, growth, jitter, depth) in [
        (Some(1.0 / 64.0), 1.0, false, 3),
        (Some(0.5), 2.0, true, 8),
        (None, 1.0, false, 1),
        (None, 1.0, false, 2),
        (None, 1.5, true, 64),
        (Some(3.0), 16.0, false, 8),
        (Some(4096.0), 1.0, true, 8),
    ] {
        let p = PipeSettings {
            grid: Grid::Adaptive,
            cell_pixels,
            cell_growth: growth,
            jitter,
            camera_samples: Some(4),
            ..PipeSettings::default()
        };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        let what = format!("adaptive, cell pixels {cell_pixels:?}, growth {growth}, jitter {jitter}, depth {depth}");
        check_uniform(&img, furnace_value(1.0, 0.6, depth), 0.005, FURNACE_PIXEL_TOL, &what);
        assert_eq!(stats.nonfinite, 0, "{what}");
        assert_eq!(stats.pipe().unwrap().records > 0, depth > 1, "{what}");
    }
    // The thesis's finest grid, 4096 cells per axis, which 32-bit keys
    // could not address.
    for (jitter, depth) in [(false, 3), (true, 8)] {
        let p = PipeSettings { grid: Grid::Cells(4096), jitter, ..PipeSettings::default() };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        check_uniform(
            &img,
            furnace_value(1.0, 0.6, depth),
            0.005,
            FURNACE_PIXEL_TOL,
            &format!("grid 4096, depth {depth}"),
        );
        let ps = stats.pipe().unwrap();
        assert!(ps.joints as f64 > 0.9 * ps.records as f64, "grid 4096 shares few cells: {} joints", ps.joints);
    }
}

#[test]
fn footprint_cells_far_below_a_pixel_reproduce_the_path_tracer() {
    // Cells of 1/64 pixel (the grid's finest, 4096 cells per axis: about
    // 1/128 of a pixel here) share almost nothing, so each joint is one
    // vertex's record and the image is the path tracer's, as with one joint
    // per vertex; the few vertices that do share a cell change their pixels.
    // (Measured: 15,725 joints for 14,734 records, the joints that only
    // edges past the depth budget reach included; 1015 of 1024 pixels the
    // path tracer's.)
    let s = settings(32, 4, 8);
    let (pt, _) = render(&cornell(), &s);
    let p = PipeSettings {
        grid: Grid::Adaptive,
        cell_pixels: Some(1.0 / 64.0),
        camera_samples: Some(1),
        ..PipeSettings::default()
    };
    let (pc, stats) = render_pipe(&cornell(), &s, &p);
    let ps = stats.pipe().unwrap();
    let same = pt
        .pixels
        .iter()
        .zip(&pc.pixels)
        .filter(|(a, b)| (0..3).all(|c| (a[c] - b[c]).abs() <= 1e-6 * a[c].abs().max(b[c].abs()).max(1e-3)))
        .count();
    eprintln!(
        "{} joints for {} records (longest run {}); {same} of {} pixels the path tracer's",
        ps.joints,
        ps.records,
        ps.longest_run,
        pt.pixels.len()
    );
    assert!(ps.joints as f64 > 0.99 * ps.records as f64, "{} joints for {} records", ps.joints, ps.records);
    assert!(same as f64 > 0.95 * pt.pixels.len() as f64, "only {same} pixels are the path tracer's");
    let e = pipecast::image::Errors::between(&pc, &pt).unwrap();
    assert!(e.rel_mse < 1e-3, "relative MSE {:e} against the path tracer", e.rel_mse);
}

#[test]
fn more_camera_samples_keep_the_furnace_exact_and_the_bits() {
    // Every camera sample of uniform radiance reads the same value, whether
    // it reads x_1's joint or, with the final gather, x_2's.
    let scene = furnace(1.0, 0.6);
    for (grid, gather, jitter, depth) in [
        (1, false, false, 1),
        (4, false, false, 2),
        (16, false, true, 8),
        (64, false, false, 3),
        (16, true, false, 2),
        (4, true, true, 6),
    ] {
        let p = PipeSettings {
            grid: Grid::Cells(grid),
            gather,
            jitter,
            camera_samples: Some(4),
            ..PipeSettings::default()
        };
        let (img, stats) = render_pipe(&scene, &settings(16, 32, depth), &p);
        let what = format!("grid {grid}, gather {gather}, jitter {jitter}, depth {depth}, 4 camera samples");
        check_uniform(&img, furnace_value(1.0, 0.6, depth), 0.005, FURNACE_PIXEL_TOL, &what);
        assert_eq!(stats.nonfinite, 0, "{what}");
    }
    // On the Cornell box: the same bits for a seed, a different image from
    // one camera sample, and at least one more ray per extra camera sample.
    let s = settings(32, 4, 6);
    let one = PipeSettings { grid: Grid::Cells(16), camera_samples: Some(1), ..PipeSettings::default() };
    let four = PipeSettings { camera_samples: Some(4), ..one.clone() };
    let (a, a_stats) = render_pipe(&cornell(), &s, &four);
    assert!(render_pipe(&cornell(), &s, &four).0.pixels == a.pixels);
    let (b, b_stats) = render_pipe(&cornell(), &s, &one);
    assert!(a.pixels != b.pixels);
    let extra = 3 * 32 * 32 * 4;
    assert!(
        a_stats.rays >= b_stats.rays + extra,
        "{} rays with 4 camera samples, {} with 1",
        a_stats.rays,
        b_stats.rays
    );
}

/// Mitsuba 3's converged 64x64 Cornell box (tests/data).
fn mitsuba_cornell_box() -> pipecast::image::Image {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell-box-mitsuba-64.exr");
    pipecast::image::read_exr(&path).unwrap()
}

#[test]
fn automatic_cells_converge_where_fixed_cells_stop_at_their_bias() {
    // Issue 28's consistency test. On the Cornell box at 32x32 against
    // Mitsuba's converged image (its 64x64 reference's 2x2 means: a box-
    // filtered pixel of the smaller image is the mean of the four it
    // covers), cells of `--cell-pixels auto` shrink with the samples
    // (3 (pixels / (1024 spp))^(1/4): 1.06 pixels at 64 spp, 0.53 at 1024)
    // and the relative MSE keeps falling (measured, seed 1: 5.8e-4 at 64
    // spp, 5.6e-5 at 1024), while cells fixed at 2 pixels stop at their
    // bias (7.1e-4 at 1024; 7.5e-4 at 256 with seed 0). The estimate follows
    // the error: within 1.5x at 64 spp (1.26), as the ladder checks it up to
    // 256; at 1024 spp it underestimates (0.67 with seed 1, 0.98 with seed
    // 0), so the bound there is 2x.
    let full = mitsuba_cornell_box();
    let mut reference = pipecast::image::Image::new(32, 32);
    for (i, p) in reference.pixels.iter_mut().enumerate() {
        let (x, y) = (2 * (i as u32 % 32), 2 * (i as u32 / 32));
        let four = [full.at(x, y), full.at(x + 1, y), full.at(x, y + 1), full.at(x + 1, y + 1)];
        *p = [0, 1, 2].map(|c| four.iter().map(|q| q[c]).sum::<f32>() / 4.0);
    }
    let scene = cornell();
    let run = |spp: u32, cell_pixels: Option<f32>| {
        let p = PipeSettings { cell_pixels, ..PipeSettings::default() };
        let (image, stats) = render_pipe(&scene, &settings(32, spp, 8), &p);
        let measured = pipecast::image::Errors::between(&image, &reference).unwrap().rel_mse;
        let estimated = stats.estimate.expect("an estimate").rel_mse();
        eprintln!("{spp} spp, cells {cell_pixels:?}: relative MSE {measured:.3e}, estimated {estimated:.3e}");
        (measured, estimated)
    };
    let (low, low_estimate) = run(64, None);
    let (high, high_estimate) = run(1024, None);
    let (fixed, _) = run(1024, Some(2.0));
    assert!(high < 1.0e-4 && fixed > 5.0e-4, "automatic cells {high:.3e}, fixed cells {fixed:.3e} at 1024 spp");
    assert!(high < 0.2 * low, "from 64 to 1024 spp: {low:.3e} to {high:.3e}");
    for (e, est, factor) in [(low, low_estimate, 1.5), (high, high_estimate, 2.0)] {
        assert!((1.0 / factor..=factor).contains(&(est / e)), "estimated {est:.3e}, measured {e:.3e}");
    }
}

#[test]
fn at_depth_2_the_gather_with_k_camera_samples_is_the_path_tracer_at_k_times_the_samples() {
    // At depth 2 the gather reads no joint: each camera sample is the path
    // tracer's sample (emission, next-event sample and the emission its
    // bounce reaches), and the K - 1 extra samples of path sample s are
    // numbers spp + s (K - 1) .. of the pixel's sequence and streams, so
    // spp x K camera samples are the path tracer's first spp x K samples.
    for scene in [
        cornell(),
        pipecast::app::load_scene(
            Some(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/mirror-glass.gltf")),
            None,
        )
        .unwrap(),
    ] {
        let p =
            PipeSettings { grid: Grid::Cells(16), gather: true, camera_samples: Some(4), ..PipeSettings::default() };
        let (pipe, stats) = render_pipe(&scene, &settings(32, 2, 2), &p);
        let (path, path_stats) = render(&scene, &settings(32, 8, 2));
        let diff = max_rel_diff(&pipe, &path);
        eprintln!("max relative difference {diff:e}; rays {} and {}", stats.rays, path_stats.rays);
        assert!(diff < 1e-6, "{diff}");
        assert_eq!(stats.rays, path_stats.rays, "ray for ray");
    }
}

#[test]
fn more_camera_samples_take_the_outline_noise_out_of_l2_rgb() {
    // Against Mitsuba 3's converged Cornell box (tests/data, 64x64) at 16
    // spp and --grid auto: L2 RGB, which the antialiasing noise of the
    // light's outline dominates, falls more than tenfold with 16 camera
    // samples a path (measured: 47 with one, 0.92 with 16), and relative
    // MSE, which the cells' bias dominates, does not rise (measured 1.67e-3
    // and 1.41e-3).
    let scene = cornell();
    let reference = mitsuba_cornell_box();
    let s = settings(64, 16, 8);
    let errors = |k: u32| {
        let p = PipeSettings { grid: Grid::Auto, camera_samples: Some(k), ..PipeSettings::default() };
        pipecast::image::Errors::between(&render_pipe(&scene, &s, &p).0, &reference).unwrap()
    };
    let (one, many) = (errors(1), errors(16));
    eprintln!(
        "L2 RGB {:.3} -> {:.3}, relative MSE {:.3e} -> {:.3e}",
        one.l2_rgb, many.l2_rgb, one.rel_mse, many.rel_mse
    );
    assert!(many.l2_rgb < 0.1 * one.l2_rgb);
    assert!(many.rel_mse < one.rel_mse);
}

#[test]
fn the_automatic_grid_grows_as_the_fourth_root_of_the_records() {
    use pipecast::render::pipe::auto_grid;
    assert_eq!(auto_grid(1_840_000, 4096), 32);
    assert_eq!(auto_grid(16 * 1_840_000, 4096), 64);
    assert_eq!(auto_grid(1, 4096), 4);
    assert_eq!(auto_grid(u64::MAX, 4096), 512);
    assert_eq!(auto_grid(u64::MAX, 100), 100);
    // A render with it is still exact on the furnace, and reports its grid.
    let p = PipeSettings { grid: Grid::Auto, ..PipeSettings::default() };
    let (img, stats) = render_pipe(&furnace(1.0, 0.6), &settings(16, 32, 5), &p);
    check_uniform(&img, furnace_value(1.0, 0.6, 5), 0.005, FURNACE_PIXEL_TOL, "grid auto");
    assert_eq!(stats.pipe().unwrap().grid, auto_grid(16 * 16 * 32 * 4, 4096));
}

#[test]
fn automatic_camera_samples_follow_the_light_depth() {
    use pipecast::render::pipe::auto_camera_samples;
    assert_eq!([1, 2, 6, 8, 12, 1024].map(auto_camera_samples), [2, 4, 12, 16, 16, 16]);
    let auto = PipeSettings::default();
    assert_eq!(auto.camera_samples_at(2), 4);
    assert_eq!(PipeSettings { grid: Grid::PerVertex, ..auto.clone() }.camera_samples_at(8), 1);
    assert_eq!(PipeSettings { camera_samples: Some(3), ..auto }.camera_samples_at(8), 3);
    // A render reports the count it used.
    let (_, stats) = render_pipe(&cornell(), &settings(8, 1, 3), &PipeSettings::default());
    assert_eq!(stats.pipe().unwrap().camera_samples, 6);
}

#[test]
fn the_hash_finds_every_distinct_cell_exactly_once_under_contention() {
    use pipecast::render::pipe::{insert_keys, tagged_key, Key};
    let gpu = gpu();
    // Few cells, each inserted by thousands of threads at once; then many
    // cells, each twice; then a table filled to the last slot; then keys
    // that differ only in their high word, and keys that share their high
    // word and differ in the low one, all at once (the two words of a slot
    // are claimed one after the other).
    let key = |k: u64| tagged_key(k);
    let few: Vec<Key> = (0..200_000u64).map(|i| key(1 + (i * 7919) % 13)).collect();
    let many: Vec<Key> = (0..300_000u64).map(|i| key(1 + (i / 2).wrapping_mul(2_654_435_761) % 100_000_000)).collect();
    let full: Vec<Key> = (1..=1024u64).map(|i| key(i * 977)).collect();
    let high: Vec<Key> = (0..100_000u64).map(|i| key(((i % 500) << 31) | 7)).collect();
    let shared: Vec<Key> = (0..100_000u64).map(|i| key((((i % 7) + 1) << 31) | (i % 300))).collect();
    for (keys, slots) in [(&few, 64u32), (&many, 1 << 19), (&full, 1024), (&high, 1024), (&shared, 4096)] {
        let ins = insert_keys(&gpu, keys, slots).unwrap();
        let distinct: std::collections::HashSet<Key> = keys.iter().copied().collect();
        let stored: Vec<Key> = ins.table.iter().copied().filter(|k| k[0] != 0).collect();
        let stored_set: std::collections::HashSet<Key> = stored.iter().copied().collect();
        assert_eq!(ins.full, 0);
        assert_eq!(stored.len(), distinct.len(), "each distinct key stored once");
        assert_eq!(stored_set, distinct);
        assert_eq!(ins.inserted as usize, distinct.len());
        for (k, s) in keys.iter().zip(&ins.slots) {
            assert_eq!(ins.table[*s as usize], *k, "a key's slot holds that key");
        }
    }
    // One key more than the table holds: exactly that one finds no slot.
    let mut over = full.clone();
    over.push(key(5));
    let ins = insert_keys(&gpu, &over, 1024).unwrap();
    assert_eq!(ins.full, 1);
    assert_eq!(ins.slots.iter().filter(|&&s| s == pipecast::render::contract::NO_SLOT).count(), 1);
    assert_clean(&gpu);
}

#[test]
fn the_gpu_packs_cell_keys_as_the_cpu_model_does_and_no_two_cells_share_a_key() {
    use pipecast::render::contract::{KEY_KIND_ADAPTIVE, KEY_KIND_UNIFORM, MAX_GRID};
    use pipecast::render::pipe::{cell_key, pack_cell_keys};
    let gpu = gpu();
    // The corners and edges of the largest grid, every level and bucket,
    // both kinds, and cells that differ in one coordinate by one.
    let edge = [0, 1, 2047, 2048, MAX_GRID - 2, MAX_GRID - 1];
    let mut cells = Vec::new();
    for kind in [KEY_KIND_UNIFORM, KEY_KIND_ADAPTIVE] {
        for level in [0, 1, 8, 15] {
            for bucket in 0..6 {
                for &x in &edge {
                    for &y in &edge {
                        for &z in &edge {
                            cells.push([x, y, z, kind << 8 | level << 4 | bucket]);
                        }
                    }
                }
            }
        }
    }
    let gpu_keys = pack_cell_keys(&gpu, &cells).unwrap();
    let cpu_keys: Vec<_> =
        cells.iter().map(|c| cell_key(c[3] >> 8, (c[3] >> 4) & 15, [c[0], c[1], c[2]], c[3] & 15)).collect();
    assert_eq!(gpu_keys, cpu_keys);
    let distinct: std::collections::HashSet<_> = cpu_keys.iter().collect();
    assert_eq!(distinct.len(), cells.len(), "distinct cells, distinct keys");
    assert!(cpu_keys.iter().all(|k| k[0] != 0 && k[1] != 0), "no cell's key is the empty slot");
    assert_clean(&gpu);
}

#[test]
fn a_tiny_table_grows_and_the_image_stays_the_same() {
    // A joint's sums run over its records in record order, whatever its
    // slot: so a table that starts at 16 slots and grows (retracing the
    // batches that filled it) gives the same image, bit for bit.
    let scene = cornell();
    let s = settings(24, 4, 5);
    let (big, big_stats) = render_pipe(&scene, &s, &PipeSettings::default());
    let small = PipeSettings { initial_slots: Some(16), ..PipeSettings::default() };
    let (grown, stats) = render_pipe(&scene, &s, &small);
    let ps = stats.pipe().unwrap();
    assert!(ps.growths >= 3 && ps.retraced >= 1, "growths {}, retraced {}", ps.growths, ps.retraced);
    assert!(ps.load_factor() <= 0.5);
    assert_eq!(ps.joints, big_stats.pipe().unwrap().joints);
    assert_eq!(big.pixels, grown.pixels);
}

#[test]
fn same_seed_same_image_bit_for_bit_and_batches_agree() {
    let scene = cornell();
    let mut s = settings(32, 8, 6);
    let p = PipeSettings::default();
    let (a, _) = render_pipe(&scene, &s, &p);
    let (b, _) = render_pipe(&scene, &s, &p);
    assert_eq!(a.pixels, b.pixels);
    // Short segments keep their next records' values per record slot: the
    // same bits again, and not the image without them.
    let short = PipeSettings { short_segments: 1.0, grid: Grid::Cells(8), ..PipeSettings::default() };
    let (e, stats) = render_pipe(&scene, &s, &short);
    assert!(stats.pipe().unwrap().short_edges > 0);
    assert_eq!(e.pixels, render_pipe(&scene, &s, &short).0.pixels, "short segments, same seed");
    assert_ne!(e.pixels, render_pipe(&scene, &s, &PipeSettings { short_segments: 0.0, ..short }).0.pixels);
    // One sample per batch, each swept and resolved on its own
    // (`--graph batches`): joints persist across the 8 batches, the early
    // ones evaluated against fewer records, so the image differs a little.
    s.batch = Some(1);
    let lagged = PipeSettings { whole_graph: false, ..p.clone() };
    let (c, stats) = render_pipe(&scene, &s, &lagged);
    assert_eq!(stats.pipe().unwrap().batches, 8);
    let (ma, mc) = (a.mean(), c.mean());
    for ch in 0..3 {
        assert!((ma[ch] - mc[ch]).abs() < 0.02 * ma[ch], "channel {ch}: {} vs {}", ma[ch], mc[ch]);
    }
    let rel = pipecast::image::Errors::between(&c, &a).unwrap().rel_mse;
    // Measured: 1.8e-3 (docs/pipe-casting.md, "Batches and memory").
    eprintln!("8 batches of one sample against one graph: relative MSE {rel:e}");
    assert!(rel > 0.0 && rel < 6e-3, "batched vs whole relative MSE {rel}");
}

#[test]
fn one_graph_gives_the_same_image_whatever_the_batches() {
    // Every batch traced into one graph, swept once and resolved from the
    // final values: 1, 4 and 16 batches give the same image to float
    // rounding (each batch's sums of D and of the edge terms are added to
    // the joints' a batch at a time, so their last bits depend on the
    // batching), on the Cornell box and the mirror-and-glass scene with
    // roulette, at grids 4, 16 and 64 and on the adaptive grid.
    let mut worst = 0.0f32;
    for (name, scene, rr) in [("Cornell box", cornell(), None), ("mirror and glass", mirror_glass(), Some(3))] {
        for grid in [Grid::Cells(4), Grid::Cells(16), Grid::Cells(64), Grid::Adaptive] {
            let mut s = settings(32, 16, 8);
            s.russian_roulette = rr;
            let p = PipeSettings { grid, ..PipeSettings::default() };
            let (one, stats) = render_pipe(&scene, &s, &p);
            assert_eq!(stats.pipe().unwrap().batches, 1);
            for (rows, batches) in [(4, 4), (1, 16)] {
                s.batch = Some(rows);
                let (img, stats) = render_pipe(&scene, &s, &p);
                let ps = stats.pipe().unwrap();
                assert_eq!((ps.batches, ps.graph_batches), (batches, batches), "{name}, {grid:?}");
                let e = worst_relative(&img, &one);
                worst = worst.max(e);
                assert!(e < 1e-6, "{name}, {grid:?}, {batches} batches: worst relative difference {e:e}");
            }
        }
    }
    eprintln!("one graph, 4 and 16 batches against 1: worst relative difference {worst:e}");
}

#[test]
fn a_table_grown_under_the_graph_renames_its_slots_and_keeps_the_bits() {
    // 16 batches of one sample at grid 64: later batches reach cells the
    // first did not, so a table sized for the first batch grows while the
    // graph holds segments, whose destinations and runs the growth renames
    // (the resolve finds the pixels' first joints by their keys). The image
    // is the big table's, bit for bit.
    let scene = cornell();
    let mut s = settings(32, 16, 8);
    s.batch = Some(1);
    let p = PipeSettings { grid: Grid::Cells(64), ..PipeSettings::default() };
    let (big, _) = render_pipe(&scene, &s, &p);
    let mut renamed = 0;
    for slots in [256, 512, 1024, 2048] {
        let small = PipeSettings { initial_slots: Some(slots), ..p.clone() };
        let (img, stats) = render_pipe(&scene, &s, &small);
        let ps = stats.pipe().unwrap();
        assert_eq!(ps.graph_batches, 16);
        renamed += ps.graph_growths;
        assert!(img.pixels == big.pixels, "a table from {slots} slots ({} growths under the graph)", ps.graph_growths);
    }
    assert!(renamed > 0, "no table grew under the graph");
}

#[test]
fn a_graph_larger_than_the_budget_goes_on_in_batches() {
    // 16 MiB holds the batch buffers and the graph of most batches of the
    // 64x64, 128-spp render, not of all, even with its runs merged: the
    // batches from there on are swept one by one, the render says why, and
    // its image stays close.
    let scene = cornell();
    let s = settings(64, 128, 8);
    let p = PipeSettings::default();
    let (whole, stats) = render_pipe(&scene, &s, &p);
    assert_eq!(stats.pipe().unwrap().graph_batches, 1);
    let tight = RenderSettings { memory: 16 << 20, ..s.clone() };
    let (img, stats) = render_pipe(&scene, &tight, &p);
    let ps = stats.pipe().unwrap();
    eprintln!("16 MiB: {} of {} batches in the graph; {:?}", ps.graph_batches, ps.batches, ps.batches_because);
    assert!(ps.graph_batches >= 1 && ps.graph_batches < ps.batches, "{} of {}", ps.graph_batches, ps.batches);
    assert!(
        ps.batches_because.as_deref().is_some_and(|w| w.contains("memory budget of 16 MiB")),
        "{:?}",
        ps.batches_because
    );
    assert!(stats.peak_memory <= 16 << 20, "peak {} bytes", stats.peak_memory);
    let (ma, mi) = (whole.mean(), img.mean());
    for ch in 0..3 {
        assert!((ma[ch] - mi[ch]).abs() < 0.02 * ma[ch], "channel {ch}: {} vs {}", ma[ch], mi[ch]);
    }
    // The batches after the graph add to every level's sums of the graph,
    // read back as it was swept: they lag less than batches swept one by
    // one from the start (a level's sums lost or swapped would lag more).
    let batches = PipeSettings { whole_graph: false, ..p };
    let (one_by_one, _) = render_pipe(&scene, &tight, &batches);
    let lag = |img: &pipecast::image::Image| pipecast::image::Errors::between(img, &whole).unwrap().rel_mse;
    let (fallback, from_start) = (lag(&img), lag(&one_by_one));
    eprintln!("against one graph: relative MSE {fallback:e} after the fallback, {from_start:e} in batches");
    assert!(fallback < from_start, "{fallback:e} against {from_start:e}");
}

#[test]
fn a_graph_whose_runs_are_merged_keeps_every_batch_and_the_image() {
    // At grid 32 each of the 64x64, 64-spp render's batches has a run for
    // most joints, so its runs are much of the graph: in 17 MiB the graph
    // fits only once its runs are merged across the segments (one a joint,
    // or one per slice of the merged edges) and its last batches are made
    // smaller. Every batch stays in the one graph, the runs fall to a
    // fraction, the peak stays within the budget, and the image is the
    // one-batch render's to float rounding (each joint's terms summed in
    // other blocks).
    let scene = cornell();
    let s = settings(64, 64, 8);
    let p = PipeSettings { grid: Grid::Cells(32), ..PipeSettings::default() };
    let (one, stats) = render_pipe(&scene, &s, &p);
    assert_eq!(stats.pipe().unwrap().batches, 1);
    let tight = RenderSettings { memory: 17 << 20, ..s.clone() };
    let (img, stats) = render_pipe(&scene, &tight, &p);
    let ps = stats.pipe().unwrap();
    eprintln!(
        "17 MiB: {} of {} batches in the graph, {} merges, {} smaller batches, runs {} of {}",
        ps.graph_batches, ps.batches, ps.compactions, ps.batch_shrinks, ps.graph_runs, ps.runs
    );
    assert!(ps.compactions >= 1 && ps.batch_shrinks >= 1, "{} merges, {} shrinks", ps.compactions, ps.batch_shrinks);
    assert_eq!((ps.graph_batches, ps.batches_because.as_deref()), (ps.batches, None));
    assert!(ps.graph_runs > 0 && ps.graph_runs * 2 < ps.runs, "{} runs of {}", ps.graph_runs, ps.runs);
    assert!(stats.peak_memory <= 17 << 20, "peak {} bytes", stats.peak_memory);
    let e = worst_relative(&img, &one);
    assert!(e < 1e-6, "worst relative difference {e:e}");
    // The same through staging copies, as on a discrete GPU: each merge
    // reads every segment back through a staging buffer and uploads each
    // slice through one, within the budget.
    use pipecast::gpu::{Gpu, GpuOptions};
    let gpu = Gpu::new(&GpuOptions { validation: true, staged: true, ..GpuOptions::default() }).unwrap();
    let gs = pipecast::render::gpu_scene::GpuScene::upload(&gpu, &scene).unwrap();
    let method = pipecast::render::Method::Pipe(p.clone());
    let (staged, stats) = pipecast::render::render(&gpu, &gs, &scene.camera, &tight, &method, |_| {}).unwrap();
    drop(gs);
    assert_clean(&gpu);
    let ps = stats.pipe().unwrap();
    eprintln!(
        "staged: {} of {} batches, {} merges, peak {} bytes",
        ps.graph_batches, ps.batches, ps.compactions, stats.peak_memory
    );
    assert!(
        ps.compactions >= 1 && ps.graph_batches == ps.batches,
        "{} merges, {} of {}",
        ps.compactions,
        ps.graph_batches,
        ps.batches
    );
    assert!(stats.peak_memory <= 17 << 20, "staged: peak {} bytes", stats.peak_memory);
    let e = worst_relative(&staged, &one);
    assert!(e < 1e-6, "staged: worst relative difference {e:e}");
}

#[test]
fn error_shrinks_as_the_grid_refines_and_beats_path_tracing_at_equal_spp() {
    // Against Mitsuba 3's converged Cornell box (tests/data, 64x64): at 64
    // spp, coarse grids are dominated by the bias of their cells, which
    // falls as they refine; at the default grid, sharing joints leaves less
    // error than path tracing the same samples.
    let scene = cornell();
    let reference = mitsuba_cornell_box();
    let mut s = settings(64, 64, 8);
    s.seed = 3;
    let error = |img: &pipecast::image::Image| pipecast::image::Errors::between(img, &reference).unwrap().rel_mse;
    let (path, _) = render(&scene, &s);
    let path_error = error(&path);
    let mut previous = f64::INFINITY;
    for grid in [4, 8, 16] {
        let p = PipeSettings { grid: Grid::Cells(grid), ..PipeSettings::default() };
        let e = error(&render_pipe(&scene, &s, &p).0);
        eprintln!("grid {grid}: relative MSE {e:.3e} (path tracing {path_error:.3e})");
        assert!(e < 0.7 * previous, "grid {grid}: relative MSE {e:.3e} after {previous:.3e} at the coarser grid");
        previous = e;
    }
    let e = error(&render_pipe(&scene, &s, &PipeSettings::default()).0);
    eprintln!("default grid: relative MSE {e:.3e}");
    assert!(e < 0.8 * path_error, "pipe casting {e:.3e} vs path tracing {path_error:.3e} at 64 spp");
}

#[test]
fn the_default_footprint_cells_converge_below_the_path_tracers_1024_spp_error() {
    // Against Mitsuba 3's converged 64x64 Cornell box: the defaults'
    // error falls as the samples rise, its bias floor lies below the path
    // tracer's error at 1024 spp, and at 64 spp its relative MSE is below
    // `--grid auto`'s (measured: L2 RGB 0.747, 0.236, 0.139 at 16, 64, 256
    // spp against the path tracer's 0.171 at 1024; relative MSE at 64 spp
    // 4.39e-4 against 4.59e-4, while L2 RGB ties, 0.2358 against 0.2351).
    let scene = cornell();
    let reference = mitsuba_cornell_box();
    let errors = |img: &pipecast::image::Image| pipecast::image::Errors::between(img, &reference).unwrap();
    let pipe = |spp: u32, grid: Grid| {
        errors(&render_pipe(&scene, &settings(64, spp, 8), &PipeSettings { grid, ..PipeSettings::default() }).0)
    };
    let [e16, e64, e256] = [16, 64, 256].map(|spp| pipe(spp, Grid::Adaptive));
    let path = errors(&render(&scene, &settings(64, 1024, 8)).0);
    let auto = pipe(64, Grid::Auto);
    eprintln!(
        "L2 RGB {:.3} {:.3} {:.3}, path tracer at 1024 spp {:.3}; relative MSE at 64 spp {:.3e}, --grid auto {:.3e}",
        e16.l2_rgb, e64.l2_rgb, e256.l2_rgb, path.l2_rgb, e64.rel_mse, auto.rel_mse
    );
    assert!(e16.l2_rgb > e64.l2_rgb && e64.l2_rgb > e256.l2_rgb);
    assert!(e16.rel_mse > e64.rel_mse && e64.rel_mse > e256.rel_mse);
    assert!(e256.l2_rgb < path.l2_rgb && e256.rel_mse < path.rel_mse);
    assert!(e64.rel_mse < auto.rel_mse);
}
