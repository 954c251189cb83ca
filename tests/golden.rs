//! Images written with the command in each test (tests/data/golden-*.exr,
//! last rewritten by the commit that gave each half of a pixel's samples
//! its own camera sequence and pipe casting's halves their own joints,
//! docs/error-estimate.md, which changes every image): the path tracer's
//! are the same bit for bit, and pipe casting's, swept a batch at a time
//! (`--graph batches`, as every render was then), within 1e-6 relative.
//! Pipe casting's image is also the same, bit for bit, run after run and
//! whatever the table's size, at a coarse grid with 4 batches in one graph
//! (the table grows under its kept segments), where every joint sums
//! hundreds of records a batch.

mod common;
use common::*;
use pipecast::image::{read_exr, Image};
use pipecast::render::pipe::{Grid, PipeSettings};
use std::path::Path;

fn golden(name: &str) -> Image {
    read_exr(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)).unwrap()
}

/// `pipecast render [SCENE] --width 32 --height 32 --spp 8 --depth 8 --seed 1`.
fn settings32() -> pipecast::render::RenderSettings {
    settings(32, 8, 8)
}

#[test]
fn the_path_tracer_is_bit_identical_to_before() {
    // pipecast render --width 32 --height 32 --spp 8 --depth 8 --seed 1
    let (img, _) = render(&cornell(), &settings32());
    assert!(img.pixels == golden("golden-path-cornell-32.exr").pixels, "Cornell box");
    // pipecast render scenes/mirror-glass.gltf ... --rr 3
    let s = pipecast::render::RenderSettings { russian_roulette: Some(3), ..settings32() };
    let (img, _) = render(&mirror_glass(), &s);
    assert!(img.pixels == golden("golden-path-mirror-glass-32.exr").pixels, "mirror and glass, roulette");
}

#[test]
fn pipe_casting_agrees_with_before_to_float_rounding() {
    // pipecast render --method pipe --grid 8 --batch 2 --graph batches ...
    // (4 batches, each swept and resolved on its own as every render was
    // when the images were written)
    let mut s = settings32();
    s.batch = Some(2);
    let batches = PipeSettings { whole_graph: false, ..PipeSettings::default() };
    let p = PipeSettings { grid: Grid::Cells(8), camera_samples: Some(1), ..batches.clone() };
    let (img, stats) = render_pipe(&cornell(), &s, &p);
    assert_eq!(stats.pipe().unwrap().batches, 4);
    let e = worst_relative(&img, &golden("golden-pipe-cornell-32.exr"));
    eprintln!("Cornell box, grid 8: worst relative difference {e:e}");
    assert!(e < 1e-6, "Cornell box, grid 8: worst relative difference {e:e}");
    // scenes/mirror-glass.gltf --method pipe --grid 16 --batch 2 --graph batches --rr 3
    s.russian_roulette = Some(3);
    let p = PipeSettings { grid: Grid::Cells(16), camera_samples: Some(1), ..batches };
    let (img, _) = render_pipe(&mirror_glass(), &s, &p);
    let e = worst_relative(&img, &golden("golden-pipe-mirror-glass-32.exr"));
    eprintln!("mirror and glass, grid 16: worst relative difference {e:e}");
    assert!(e < 1e-6, "mirror and glass, grid 16: worst relative difference {e:e}");
}

#[test]
fn pipe_casting_is_bit_identical_run_to_run_and_whatever_the_table_size() {
    // Grid 4: every joint sums hundreds of records in each of 4 batches, so
    // the order in which joints win their slots (a race between
    // invocations) would show in the last bits if it reached the sums.
    let scene = cornell();
    let mut s = settings(48, 16, 6);
    s.batch = Some(4);
    let p = PipeSettings { grid: Grid::Cells(4), ..PipeSettings::default() };
    let (a, stats) = render_pipe(&scene, &s, &p);
    let ps = stats.pipe().unwrap();
    assert!(ps.batches == 4 && ps.longest_run > 256, "{} batches, longest run {}", ps.batches, ps.longest_run);
    for run in 0..3 {
        assert!(render_pipe(&scene, &s, &p).0.pixels == a.pixels, "run {run}");
    }
    let small = PipeSettings { initial_slots: Some(16), ..p };
    let (grown, stats) = render_pipe(&scene, &s, &small);
    assert!(stats.pipe().unwrap().growths >= 2);
    assert!(grown.pixels == a.pixels, "a table grown from 16 slots");
}

#[test]
fn pipe_casting_repeats_its_bits_at_grids_4_16_and_64() {
    // The setting the race between slot claims showed in (issue 10, item 5):
    // two renders of the same seed, and at each grid a third whose table
    // starts at 16 slots and grows, so that the joints win other slots.
    let scene = cornell();
    let mut s = settings(64, 16, 8);
    s.seed = 7;
    for grid in [4, 16, 64] {
        let p = PipeSettings { grid: Grid::Cells(grid), ..PipeSettings::default() };
        let (a, _) = render_pipe(&scene, &s, &p);
        assert!(render_pipe(&scene, &s, &p).0.pixels == a.pixels, "grid {grid}: a second run");
        let small = PipeSettings { initial_slots: Some(16), ..p };
        let (grown, stats) = render_pipe(&scene, &s, &small);
        assert!(stats.pipe().unwrap().growths >= 2, "grid {grid}");
        assert!(grown.pixels == a.pixels, "grid {grid}: a table grown from 16 slots");
    }
}
