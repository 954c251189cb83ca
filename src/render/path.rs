//! The reference path tracer (`shaders/path_trace.wgsl` holds its estimator,
//! `shaders/lib/walk.wgsl` the random walk it shares with pipe casting).
//!
//! Each dispatch covers a tile (a range of pixels) and a batch of samples,
//! one invocation per (pixel, sample), sized so that its film fits one
//! binding and its work stays bounded; each batch is one submission, in
//! which every tile's dispatch is followed by the addition of its film to
//! the sums kept on the device (`device_film.rs`). The host reads the sums,
//! and the rays counted with them, only when it needs an image or an
//! estimate, so the progress reports no rays.

use super::device_film::{DeviceFilm, FilmKernel};
use super::estimate::estimate;
use super::film::{tracing_params, Sums};
use super::gpu_scene::GpuScene;
use super::kernels::KernelSource;
use super::stop::Stopper;
use super::{MethodStats, Progress, RenderSettings, RenderStats};
use crate::gpu::{Gpu, Kernel};
use crate::image::Image;
use crate::scene::Camera;
use anyhow::Result;
use std::time::Instant;

/// Most invocations in one dispatch: the film (16 bytes each) stays within 16 MiB.
const MAX_INVOCATIONS: u64 = 1 << 20;
/// Path segments aimed at per dispatch, bounding each submission's time.
const SEGMENTS_PER_DISPATCH: u64 = 1 << 24;

/// (pixels per tile, samples per pixel per dispatch) for an image of
/// `pixels` pixels; `batch` overrides the samples.
pub fn schedule(pixels: u64, depth: u32, spp: u32, batch: Option<u32>) -> (u32, u32) {
    let cap = (SEGMENTS_PER_DISPATCH / depth.max(1) as u64).clamp(1 << 12, MAX_INVOCATIONS);
    let tile = pixels.min(cap);
    let samples = batch.unwrap_or((cap / tile) as u32).clamp(1, spp);
    let samples = samples.min((MAX_INVOCATIONS / tile) as u32).max(1);
    (tile as u32, samples)
}

/// The path tracer's own figures.
#[derive(Clone, Debug, Default)]
pub struct PathStats {
    /// Pixels and samples per pixel of one dispatch.
    pub tile_pixels: u32,
    pub samples_per_dispatch: u32,
}

impl PathStats {
    pub fn pairs(&self) -> Vec<(String, String)> {
        vec![("dispatch".into(), format!("{} pixels x {} samples", self.tile_pixels, self.samples_per_dispatch))]
    }
}

/// The path tracer's kernel, compiled for one scene, for any number of renders.
pub struct PathTracer {
    kernel: Kernel,
    accumulate: FilmKernel,
}

impl PathTracer {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<PathTracer> {
        let spirv = KernelSource::PathTrace.compile("main", &scene.features.overrides())?;
        Ok(PathTracer { kernel: gpu.kernel(&spirv)?, accumulate: FilmKernel::new(gpu)? })
    }

    /// Renders up to `settings.spp` samples per pixel (fewer when its time
    /// or target error stops it first). `progress` is called after each
    /// batch (`Progress`).
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        mut progress: impl FnMut(&Progress),
    ) -> Result<(Image, RenderStats)> {
        let start = Instant::now();
        gpu.reset_peak_memory();
        let window = settings.window();
        let pixels = window.pixels();
        let (tile, batch) = schedule(pixels, settings.depth, settings.spp, settings.batch);
        let film = gpu.buffer(tile as u64 * batch as u64 * 16, "the film")?;
        let sums = DeviceFilm::new(gpu, pixels, tile)?;
        let mut params = tracing_params(scene, camera, settings);
        let mut stats = RenderStats {
            method: MethodStats::Path(PathStats { tile_pixels: tile, samples_per_dispatch: batch }),
            ..RenderStats::default()
        };
        let mut bindings = scene.bindings(&self.kernel);
        bindings.push(("film", &film));
        let mut stop = Stopper::new(settings, start);
        let mut done = 0u32;
        let width = window.width();
        loop {
            let estimated = match stop.wants_estimate(done) {
                true => estimate(&sums.download(gpu)?.0, None, done, width),
                false => None,
            };
            let Some(count) = stop.next(done, batch, || estimated) else {
                break;
            };
            let times = gpu.record(|r| {
                for offset in (0..pixels).step_by(tile as usize) {
                    let n = (pixels - offset).min(tile as u64) as u32;
                    params.pixel_offset = offset as u32;
                    params.pixel_count = n;
                    params.sample_start = settings.sample_offset + done;
                    params.sample_count = count;
                    r.pass("trace");
                    r.dispatch(&self.kernel, &bindings, &params, n * count)?;
                    r.pass("accumulate");
                    sums.record_add(r, &self.accumulate, &film, (offset, n), (params.sample_start, count))?;
                }
                Ok(())
            })?;
            stats.passes.merge(&times);
            sums.check(gpu)?;
            done += count;
            // A preview that cannot be read back is skipped (the final read reports the error).
            let image = || Some(sums.download(gpu).ok()?.0.image(width, window.height(), done));
            progress(&Progress { spp: done, rays: 0, image: &image });
        }
        let (sum, counts) = sums.into_sums(gpu)?;
        (stats.rays, stats.nonfinite) = (counts.rays, counts.nonfinite);
        stats.seconds = start.elapsed().as_secs_f64();
        stats.peak_memory = gpu.peak_memory();
        stats.spp = done;
        stats.stopped = stop.reason;
        stats.estimate = estimate(&sum, None, done, width);
        let image = sum.image(width, window.height(), done);
        if settings.is_piece() {
            stats.sums = Some(std::sync::Arc::new(Sums { film: sum, bias: None }));
        }
        Ok((image, stats))
    }
}
