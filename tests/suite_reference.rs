//! The path tracer agrees with Mitsuba 3's converged images of the
//! benchmark's scenes, the references `pipecast bench` measures against
//! by default (each made by scripts/mitsuba_reference.py with the command
//! beside it): the suite's at the suite's size (tests/data/suite), and the
//! held-out set's (tests/data/heldout, 256x256) at 128x128 against their
//! 2x2 pixel means (a box-filtered pixel of the smaller image is the mean
//! of the four it covers). Each channel's image mean within 0.5% and
//! 16x16 blocks within 5%.

mod common;
use common::blocks;
use pipecast::bench::{load_suite_scene, mitsuba_references, read_suite};
use pipecast::gpu::{Gpu, GpuOptions};
use pipecast::image::{read_exr, Image};
use pipecast::render::gpu_scene::GpuScene;
use pipecast::render::{Method, RenderSettings};
use pipecast::scene::budget::LoadBudget;
use std::path::Path;

/// Samples per pixel of the path tracer's image of suite scene `number`:
/// a 16x16 block holds 65,536 samples at 256, the Cornell box test's
/// (tests/reference.rs). The scenes whose caustics are fireflies at that
/// count (3, 4 and 10: at 256 spp their noisiest blocks are 4.4% to 4.7%
/// from Mitsuba's) take 512, and scene 12, whose light is seen only
/// through a slit, 1024 (at 256 its noisiest block is 9.6% off, at 1024
/// 2.6%).
fn suite_spp(number: usize) -> u32 {
    match number {
        3 | 4 | 10 => 512,
        12 => 1024,
        _ => 256,
    }
}

#[test]
fn the_path_tracer_matches_mitsuba_on_the_suite() {
    let worst = compare("scenes/suite/suite.json", 15, 1, suite_spp);
    check(&worst);
}

#[test]
fn the_path_tracer_matches_mitsuba_on_the_held_out_scenes() {
    // The corridor, lit from 18 m away, at 512: at 256 its noisiest block
    // was 4.2% from Mitsuba's.
    let worst = compare("bench/heldout.json", 4, 2, |n| if n == 3 { 512 } else { 256 });
    check(&worst);
}

/// Each committed Mitsuba reference of the manifest's scenes (at least
/// `count`), `shrink` times the size the path tracer renders, against the
/// path tracer's image at `spp(number)`: each scene's largest relative
/// difference of a channel's mean and of a 16x16 block's.
fn compare(manifest: &str, count: usize, shrink: u32, spp: fn(usize) -> u32) -> Vec<(String, f64, f64)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = Path::new(manifest);
    let suite = read_suite(&root.join(manifest)).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(root.join(mitsuba_references(manifest)))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "exr"))
        .collect();
    files.sort();
    assert!(files.len() >= count, "{} references of {}", files.len(), manifest.display());
    let gpu = Gpu::new(&GpuOptions::default()).unwrap();
    let mut worst = Vec::new();
    for path in files {
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        let number: usize = stem[..2].parse().unwrap();
        assert!(path.with_extension("txt").exists(), "{stem}: the command that made it");
        let entry = &suite[number - 1];
        let reference = shrunk(&read_exr(&path).unwrap(), shrink);
        let (scene, _) = load_suite_scene(entry, &entry.file, &LoadBudget::default()).unwrap();
        let gs = GpuScene::upload(&gpu, &scene).unwrap();
        let settings = RenderSettings {
            width: reference.width,
            height: reference.height,
            spp: spp(number),
            depth: entry.depth,
            seed: 1,
            ..RenderSettings::default()
        };
        let (img, stats) =
            pipecast::render::render(&gpu, &gs, &scene.camera, &settings, &Method::Path, |_| {}).unwrap();
        assert_eq!(stats.nonfinite, 0, "{stem}");
        let (m, r) = (img.mean(), reference.mean());
        let mean_off = (0..3).map(|c| (m[c] - r[c]).abs() / r[c]).fold(0.0, f64::max);
        let mut block_off = 0.0f64;
        for (a, b) in blocks(&img, 16).iter().zip(blocks(&reference, 16)) {
            for c in 0..3 {
                block_off = block_off.max((a[c] - b[c]).abs() / (b[c] + 1e-3));
            }
        }
        eprintln!("{stem}: means within {:.2}%, 16x16 blocks within {:.2}%", 100.0 * mean_off, 100.0 * block_off);
        worst.push((stem, mean_off, block_off));
    }
    worst
}

fn check(worst: &[(String, f64, f64)]) {
    for (stem, mean_off, block_off) in worst {
        assert!(*mean_off <= 0.005, "{stem}: a channel's mean is {:.2}% from Mitsuba's", 100.0 * mean_off);
        assert!(*block_off <= 0.05, "{stem}: a 16x16 block is {:.2}% from Mitsuba's", 100.0 * block_off);
    }
}

/// The image whose pixels are the means of `k` x `k` pixels of `image`.
fn shrunk(image: &Image, k: u32) -> Image {
    let mut out = Image::new(image.width / k, image.height / k);
    for y in 0..out.height {
        for x in 0..out.width {
            let mut sum = [0.0f32; 3];
            for (dx, dy) in (0..k).flat_map(|dx| (0..k).map(move |dy| (dx, dy))) {
                let p = image.pixels[((y * k + dy) * image.width + x * k + dx) as usize];
                (0..3).for_each(|c| sum[c] += p[c]);
            }
            out.pixels[(y * out.width + x) as usize] = sum.map(|v| v / (k * k) as f32);
        }
    }
    out
}
