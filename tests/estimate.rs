//! The renderers' estimates of their own error (src/render/estimate.rs,
//! docs/error-estimate.md) against the truth: the spread over seeds, a
//! converged reference; and the stopping rules built on them (`--time`,
//! `--target-error`).

mod common;
use common::*;
use pipecast::image::{read_exr, Errors, Image};
use pipecast::render::gpu_scene::GpuScene;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::stop::StopReason;
use pipecast::render::{auto, Method, RenderSettings, RenderStats, Renderer};
use pipecast::scene::Scene;
use std::path::Path;

/// Renders `scene` with seeds 1..=n on one validated device.
fn seeds(scene: &Scene, s: &RenderSettings, method: Method, n: u32) -> Vec<(Image, RenderStats)> {
    let gpu = gpu();
    let gs = GpuScene::upload(&gpu, scene).unwrap();
    let renderer = Renderer::new(&gpu, &gs, method).unwrap();
    let out = (1..=n)
        .map(|seed| renderer.render(&scene.camera, &RenderSettings { seed, ..s.clone() }, |_| {}).unwrap())
        .collect();
    drop(renderer);
    drop(gs);
    assert_clean(&gpu);
    out
}

/// The sum over pixels and channels of the sample variance of `images`.
fn spread(images: &[&Image]) -> f64 {
    let n = images.len() as f64;
    let values = images[0].pixels.len() * 3;
    let value = |img: &Image, i: usize| img.pixels[i / 3][i % 3] as f64;
    (0..values)
        .map(|i| {
            let mean = images.iter().map(|img| value(img, i)).sum::<f64>() / n;
            images.iter().map(|img| (value(img, i) - mean).powi(2)).sum::<f64>() / (n - 1.0)
        })
        .sum()
}

/// The spread of `images` and its jackknife standard error.
fn spread_with_error(images: &[Image]) -> (f64, f64) {
    let all: Vec<&Image> = images.iter().collect();
    let n = images.len() as f64;
    let leave_one_out: Vec<f64> = (0..images.len())
        .map(|i| spread(&all.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, img)| *img).collect::<Vec<_>>()))
        .collect();
    let mean = leave_one_out.iter().sum::<f64>() / n;
    let se = ((n - 1.0) / n * leave_one_out.iter().map(|v| (v - mean).powi(2)).sum::<f64>()).sqrt();
    (spread(&all), se)
}

/// Mean and standard error of `values`.
fn mean_with_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The estimated variance (L2 RGB, summed over pixels and channels) of each
/// render agrees, on average over 32 seeds, with the spread of the 32
/// images, within the two figures' standard errors.
fn check_variance(what: &str, runs: &[(Image, RenderStats)]) {
    let estimates: Vec<f64> = runs.iter().map(|(_, s)| s.estimate.expect("an estimate").l2_rgb_variance).collect();
    let (est, est_se) = mean_with_error(&estimates);
    let images: Vec<Image> = runs.iter().map(|(img, _)| img.clone()).collect();
    let (truth, truth_se) = spread_with_error(&images);
    let se = (est_se * est_se + truth_se * truth_se).sqrt();
    eprintln!("{what}: estimated variance {est:.4e} +- {est_se:.1e}, spread over seeds {truth:.4e} +- {truth_se:.1e} (ratio {:.3})", est / truth);
    assert!((est - truth).abs() <= 3.0 * se, "{what}: estimate {est:e} vs spread {truth:e}, standard error {se:e}");
}

#[test]
fn the_path_tracers_variance_estimate_matches_the_spread_over_seeds() {
    let runs = seeds(&cornell(), &settings(16, 8, 4), Method::Path, 32);
    for (_, s) in &runs {
        let e = s.estimate.unwrap();
        assert_eq!((e.rel_mse_bias, e.l2_rgb_bias), (0.0, 0.0), "the path tracer has no bias term");
        assert_eq!(e.spp, 8);
    }
    check_variance("path tracer, Cornell box 16x16, 8 spp", &runs);
    // Odd sample counts: halves of 4 and 3 samples.
    let runs = seeds(&cornell(), &settings(16, 7, 4), Method::Path, 32);
    check_variance("path tracer, 7 spp", &runs);
}

#[test]
fn pipe_castings_variance_estimate_matches_the_spread_over_seeds() {
    // The halves build separate joints, so they are independent even where
    // every pixel reads the same few joints (grid 4) and with camera samples.
    for (grid, k) in [(Grid::Cells(4), 1), (Grid::Adaptive, 8)] {
        let p = PipeSettings { grid, camera_samples: Some(k), ..PipeSettings::default() };
        let runs = seeds(&cornell(), &settings(16, 8, 4), Method::Pipe(p), 32);
        check_variance(&format!("pipe casting, {grid:?}, {k} camera samples"), &runs);
    }
}

/// A converged path-traced image of `scene`.
fn converged(scene: &Scene, size: u32, depth: u32, spp: u32) -> Image {
    render(scene, &RenderSettings { seed: 1000, ..settings(size, spp, depth) }).0
}

#[test]
fn pipe_castings_bias_estimate_is_nil_where_it_is_unbiased_and_measures_a_coarse_grids() {
    let scene = cornell();
    let s = settings(16, 8, 4);
    // One joint per vertex: pipe casting is the path tracer, no bias.
    let p = PipeSettings { grid: Grid::PerVertex, ..PipeSettings::default() };
    let runs = seeds(&scene, &s, Method::Pipe(p), 16);
    let bias: Vec<f64> = runs.iter().map(|(_, s)| s.estimate.unwrap().l2_rgb_bias).collect();
    let variance = runs.iter().map(|(_, s)| s.estimate.unwrap().l2_rgb_variance).sum::<f64>() / 16.0;
    let (b, se) = mean_with_error(&bias);
    eprintln!("grid vertex: estimated squared bias {b:.3e} +- {se:.1e} (variance {variance:.3e})");
    // Pipe casting is the path tracer there, to float rounding.
    assert!(b.abs() <= 1e-9 * variance, "grid vertex: squared bias {b:e} +- {se:e} should be nil");
    // Grid 2, one camera sample: each wall is one joint, a blocky bias. The
    // measured squared bias: the squared difference of the mean over seeds
    // from the converged image, less that mean's variance (at 64 spp, so
    // that the variance of the mean of 16 seeds is well below the bias).
    let p = PipeSettings { grid: Grid::Cells(2), camera_samples: Some(1), ..PipeSettings::default() };
    let runs = seeds(&scene, &settings(16, 64, 4), Method::Pipe(p), 16);
    let reference = converged(&scene, 16, 4, 4096);
    let images: Vec<Image> = runs.iter().map(|(img, _)| img.clone()).collect();
    let n = images.len() as f64;
    let mut measured = -spread(&images.iter().collect::<Vec<_>>()) / n;
    for i in 0..reference.pixels.len() * 3 {
        let mean = images.iter().map(|img| img.pixels[i / 3][i % 3] as f64).sum::<f64>() / n;
        measured += (mean - reference.pixels[i / 3][i % 3] as f64).powi(2);
    }
    let bias: Vec<f64> = runs.iter().map(|(_, s)| s.estimate.unwrap().l2_rgb_bias).collect();
    let (b, se) = mean_with_error(&bias);
    eprintln!(
        "grid 2: estimated squared bias {b:.4e} +- {se:.1e}, measured {measured:.4e} (ratio {:.3})",
        b / measured
    );
    assert!(b > 10.0 * se, "grid 2: the squared bias {b:e} +- {se:e} should stand out of its noise");
    assert!((b / measured - 1.0).abs() < 0.2, "grid 2: estimated squared bias {b:e}, measured {measured:e}");
}

fn mitsuba_cornell_box() -> Image {
    read_exr(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell-box-mitsuba-64.exr")).unwrap()
}

#[test]
fn a_target_error_stops_at_that_error_for_both_methods() {
    let reference = mitsuba_cornell_box();
    let target = 2e-3;
    let s = RenderSettings { target_error: Some(target), ..settings(64, 1024, 8) };
    for method in [Method::Path, Method::Pipe(PipeSettings::default())] {
        let (img, stats) = seeds(&cornell(), &s, method.clone(), 1).remove(0);
        let measured = Errors::between(&img, &reference).unwrap().rel_mse;
        let estimated = stats.estimate.unwrap().rel_mse();
        eprintln!(
            "{}: stopped by {:?} at {} spp, estimated relative MSE {estimated:.3e}, measured {measured:.3e} (target {target:e})",
            method.name(),
            stats.stopped,
            stats.spp
        );
        assert_eq!(stats.stopped, StopReason::TargetError, "{}", method.name());
        assert!(estimated <= target);
        assert!(measured / target < 1.5 && target / measured < 1.5, "{}: measured {measured:e}", method.name());
    }
}

#[test]
fn a_render_stopped_by_its_target_holds_buffers_for_its_steps_not_its_spp_cap() {
    // Pipe casting's batch buffers grow with the steps of a render stopped
    // by time or target, so --spp (the most it may take) costs no device
    // memory: the peak stays within a fixed render of the samples taken.
    let p = PipeSettings { cell_pixels: Some(2.0), ..PipeSettings::default() };
    let stepped = RenderSettings { target_error: Some(2e-3), ..settings(64, 4096, 8) };
    let (_, s) = seeds(&cornell(), &stepped, Method::Pipe(p.clone()), 1).remove(0);
    let (_, fixed) = seeds(&cornell(), &settings(64, s.spp, 8), Method::Pipe(p), 1).remove(0);
    let mib = |b: u64| b as f64 / (1 << 20) as f64;
    eprintln!(
        "stopped at {} of 4096 spp: peak {:.1} MiB; a fixed render of {} spp: {:.1} MiB",
        s.spp,
        mib(s.peak_memory),
        fixed.spp,
        mib(fixed.peak_memory)
    );
    assert!(s.peak_memory <= fixed.peak_memory, "{:.1} MiB against {:.1}", mib(s.peak_memory), mib(fixed.peak_memory));
}

#[test]
fn auto_with_a_target_error_stops_at_that_error_whatever_it_chooses() {
    // Which method wins the pilots depends on their timing, so the test
    // holds for either: the render ends at the target by its own estimate
    // and within 1.5x of it by Mitsuba's image, and says what it chose.
    let reference = mitsuba_cornell_box();
    let target = 2e-3;
    let scene = cornell();
    let s = RenderSettings { target_error: Some(target), ..settings(64, 256, 8) };
    let (choice, outcome) = render_auto(&scene, &s);
    // Three pilots, or fewer where one already met the target.
    match choice.finished {
        Some(_) => assert_eq!(choice.chosen, choice.pilots.len() - 1, "the pilot that met the target"),
        None => assert_eq!(choice.pilots.len(), 3),
    }
    for p in &choice.pilots {
        assert!(p.spp >= auto::PILOT_MIN_SPP && p.prediction.timing.per_spp > 0.0, "{}", p.summary());
    }
    let (img, stats) = (outcome.image, outcome.stats);
    let measured = Errors::between(&img, &reference).unwrap().rel_mse;
    let estimated = stats.estimate.unwrap().rel_mse();
    eprintln!(
        "auto chose {} (abandoned: {:?}): stopped by {:?} at {} spp, estimated {estimated:.3e}, measured {measured:.3e} (target {target:e})",
        choice.pilots[choice.chosen].candidate.label,
        outcome.abandoned.map(|a| a.describe()),
        stats.stopped,
        stats.spp
    );
    assert_eq!(stats.stopped, StopReason::TargetError);
    assert!(estimated <= target);
    assert!(measured / target < 1.5 && target / measured < 1.5, "measured {measured:e}");
}
