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

#[test]
fn cornell_box_matches_mitsuba() {
    let reference = read_exr(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/cornell-box-mitsuba-64.exr"
    )))
    .unwrap();
    let scene = load_scene(None, None).unwrap();
    let (img, stats) = render(&scene, &settings(64, 1024, 8));
    assert_eq!(stats.nonfinite, 0);
    let (m, r) = (img.mean(), reference.mean());
    for c in 0..3 {
        assert!(
            (m[c] - r[c]).abs() <= 0.005 * r[c],
            "channel {c}: mean {} vs Mitsuba {}",
            m[c],
            r[c]
        );
    }
    // 8x8 blocks hold 65536 of our samples each: within 3% of Mitsuba's.
    for (i, (a, b)) in blocks(&img, 8)
        .iter()
        .zip(blocks(&reference, 8))
        .enumerate()
    {
        for c in 0..3 {
            let tol = 0.03 * b[c] + 1e-4;
            assert!(
                (a[c] - b[c]).abs() <= tol,
                "block {i} channel {c}: {} vs Mitsuba {}",
                a[c],
                b[c]
            );
        }
    }
    // Per pixel (1024 samples): the relative RMS difference stays at the noise level.
    let mut worst = 0.0f64;
    let mut sq = 0.0f64;
    for (p, q) in img.pixels.iter().zip(&reference.pixels) {
        let (a, b) = (p.iter().sum::<f32>() as f64, q.iter().sum::<f32>() as f64);
        let rel = (a - b).abs() / b.max(0.05);
        worst = worst.max(rel);
        sq += rel * rel;
    }
    let rms = (sq / img.pixels.len() as f64).sqrt();
    eprintln!("relative RMS per-pixel difference {rms:.4}, worst {worst:.4}");
    assert!(rms < 0.06, "per-pixel relative RMS difference {rms}");
    assert!(worst < 0.5, "a pixel differs by {worst} (relative)");
}
