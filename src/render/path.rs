//! The reference path tracer (`shaders/path_trace.wgsl` holds its estimator).
//!
//! Each dispatch covers a tile (a range of pixels) and a batch of samples,
//! one invocation per (pixel, sample), sized so that its film fits one
//! binding and its work stays bounded; the film returns each sample's
//! radiance to the host's accumulator (`film.rs`).

use super::film::{Accumulator, Params};
use super::gpu_scene::GpuScene;
use super::{RenderSettings, RenderStats};
use crate::gpu::shader::{compile, KernelSource};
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

/// Renders `settings.spp` samples per pixel. `progress` is called after each
/// batch with the samples per pixel done so far and the rays traced.
pub fn render(
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    progress: impl FnMut(u32, u64),
) -> Result<(Image, RenderStats)> {
    super::with_compile(|| PathTracer::new(gpu, scene), |t| t.render(gpu, scene, camera, settings, progress))
}

/// The path tracer's kernel, compiled for one scene, for any number of renders.
pub struct PathTracer {
    kernel: Kernel,
}

impl PathTracer {
    pub fn new(gpu: &Gpu, scene: &GpuScene) -> Result<PathTracer> {
        let spirv = compile(KernelSource::PathTrace, &scene.features.overrides())?;
        Ok(PathTracer { kernel: gpu.kernel("path_trace", &spirv, 9, std::mem::size_of::<Params>() as u32)? })
    }

    /// As `render`, without compiling.
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &GpuScene,
        camera: &Camera,
        settings: &RenderSettings,
        progress: impl FnMut(u32, u64),
    ) -> Result<(Image, RenderStats)> {
        render_with(&self.kernel, gpu, scene, camera, settings, progress)
    }
}

fn render_with(
    kernel: &Kernel,
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    mut progress: impl FnMut(u32, u64),
) -> Result<(Image, RenderStats)> {
    settings.validate()?;
    let start = Instant::now();
    gpu.reset_peak_memory();
    let pixels = settings.width as u64 * settings.height as u64;
    let (tile, batch) = schedule(pixels, settings.depth, settings.spp, settings.batch);
    let film = gpu.readback_buffer(tile as u64 * batch as u64 * 16, "the film")?;
    let mut params = Params::new(scene, camera, settings);
    let mut sum = Accumulator::new(pixels)?;
    let mut stats = RenderStats { tile_pixels: tile, samples_per_dispatch: batch, ..RenderStats::default() };
    let mut done = 0u32;
    while done < settings.spp {
        let count = batch.min(settings.spp - done);
        let mut offset = 0u64;
        while offset < pixels {
            let n = (pixels - offset).min(tile as u64) as u32;
            params.pixel_offset = offset as u32;
            params.pixel_count = n;
            params.sample_start = done;
            params.sample_count = count;
            let [b0, b1, b2, b3, b4, b5, b6, b7] = &scene.buffers;
            let buffers = [b0, b1, b2, b3, b4, b5, b6, b7, &film];
            stats.gpu_seconds += gpu.dispatch(kernel, &buffers, bytemuck::bytes_of(&params), n * count)?;
            stats.dispatches += 1;
            sum.add(&gpu.download_as(&film)?, offset, n, count, &mut stats)?;
            offset += n as u64;
        }
        done += count;
        progress(done, stats.rays);
    }
    stats.seconds = start.elapsed().as_secs_f64();
    stats.peak_memory = gpu.peak_memory();
    Ok((sum.image(settings.width, settings.height, settings.spp), stats))
}
