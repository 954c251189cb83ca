//! The Cornell box agrees with an independent renderer: Mitsuba 3's
//! converged image of the same scene (tests/data/cornell-box-mitsuba-64.exr,
//! made by scripts/mitsuba_reference.py with the command in its docstring).

mod common;
use common::*;
use pipecast::app::load_scene;
use pipecast::image::{read_exr, Errors, Image};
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
