//! The reference path tracer (`shaders/path_trace.wgsl` holds its estimator,
//! `shaders/lib/walk.wgsl` the random walk it shares with pipe casting).
//!
//! Each dispatch covers a tile (a range of pixels) and a batch of samples,
//! one invocation per (pixel, sample), sized so that its film fits one
//! binding and its work stays bounded; the film returns each sample's
//! radiance to the host's accumulator (`film.rs`).

use super::estimate::estimate;
use super::film::{tracing_params, Accumulator, Sums};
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
}

impl PathTracer {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<PathTracer> {
        let spirv = KernelSource::PathTrace.compile("main", &scene.features.overrides())?;
        Ok(PathTracer { kernel: gpu.kernel(&spirv)? })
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
        let film = gpu.readback_buffer(tile as u64 * batch as u64 * 16, "the film")?;
        let mut params = tracing_params(scene, camera, settings);
        let mut sum = Accumulator::new(pixels)?;
        let mut stats = RenderStats {
            method: MethodStats::Path(PathStats { tile_pixels: tile, samples_per_dispatch: batch }),
            ..RenderStats::default()
        };
        let mut bindings = scene.bindings(&self.kernel);
        bindings.push(("film", &film));
        let mut stop = Stopper::new(settings, start);
        let mut done = 0u32;
        while let Some(count) = stop.next(done, batch, || estimate(&sum, None, done, window.width())) {
            let mut offset = 0u64;
            while offset < pixels {
                let n = (pixels - offset).min(tile as u64) as u32;
                params.pixel_offset = offset as u32;
                params.pixel_count = n;
                params.sample_start = settings.sample_offset + done;
                params.sample_count = count;
                let times = gpu.record(|r| {
                    r.pass("trace");
                    r.dispatch(&self.kernel, &bindings, &params, n * count)
                })?;
                stats.passes.merge(&times);
                sum.add(&gpu.download_as(&film)?, offset, n, (params.sample_start, count), &mut stats)?;
                offset += n as u64;
            }
            done += count;
            let image = || sum.image(window.width(), window.height(), done);
            progress(&Progress { spp: done, rays: stats.rays, image: &|| Some(image()) });
        }
        stats.seconds = start.elapsed().as_secs_f64();
        stats.peak_memory = gpu.peak_memory();
        stats.spp = done;
        stats.stopped = stop.reason;
        stats.estimate = estimate(&sum, None, done, window.width());
        let image = sum.image(window.width(), window.height(), done);
        if settings.is_piece() {
            stats.sums = Some(std::sync::Arc::new(Sums { film: sum, bias: None }));
        }
        Ok((image, stats))
    }
}
