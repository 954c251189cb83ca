//! The Cornell box agrees with an independent renderer: Mitsuba 3's
//! converged image of the same scene (tests/data/cornell-box-mitsuba-64.exr,
//! made by scripts/mitsuba_reference.py with the command in its docstring).

mod common;
use common::*;
use pipecast::app::load_scene;
use pipecast::image::{read_exr, Image};
use std::path::Path;

/// Mean of each `b` x `b` block, per channel.
fn blocks(img: &Image, b: u32) -> Vec<[f64; 3]> {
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
