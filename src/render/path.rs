//! The reference path tracer (`shaders/path_trace.wgsl` holds its estimator).
//!
//! Each dispatch covers a tile (a range of pixels) and a batch of samples,
//! one invocation per (pixel, sample), sized so that its film fits one
//! binding and its work stays bounded. The film returns each sample's
//! radiance; the host adds them in f64 in sample order, so the image is the
//! same, bit for bit, whatever the batch size, and the mean stays exact to
//! float rounding at any sample count.

use super::gpu_scene::GpuScene;
use super::{RenderSettings, RenderStats};
use crate::gpu::shader::{compile, KernelSource};
use crate::gpu::Gpu;
use crate::image::Image;
use crate::scene::Camera;
use anyhow::{bail, Result};
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

/// Push constants of `path_trace.wgsl` (`Params`), 128 bytes.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    cam_origin: [f32; 4],
    cam_right: [f32; 4],
    cam_up: [f32; 4],
    cam_forward: [f32; 4],
    background: [f32; 4],
    width: u32,
    height: u32,
    pixel_offset: u32,
    pixel_count: u32,
    sample_start: u32,
    sample_count: u32,
    seed: u32,
    max_depth: u32,
    emitter_count: u32,
    rr_depth: u32,
    scene_eps: f32,
    _pad: u32,
}

/// The `w` word of a film entry (path_trace.wgsl): rays traced and flags.
const RAYS_MASK: u32 = 0x00ff_ffff;
const FLAG_NONFINITE: u32 = 0x4000_0000;
const FLAG_LOOP_LIMIT: u32 = 0x8000_0000;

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

/// Camera vectors scaled for the kernel's film mapping.
fn camera_vectors(camera: &Camera, width: u32, height: u32) -> ([f32; 4], [f32; 4], [f32; 4]) {
    let tan_half = (0.5 * camera.yfov).tan();
    let aspect = width as f32 / height as f32;
    let right = camera.forward.cross(camera.up).normalize() * tan_half * aspect;
    let up = camera.up * tan_half;
    (right.extend(0.0).into(), up.extend(0.0).into(), camera.forward.extend(0.0).into())
}

/// Renders `settings.spp` samples per pixel. `progress` is called after each
/// batch with the samples per pixel done so far.
pub fn render(
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    mut progress: impl FnMut(u32, u64),
) -> Result<(Image, RenderStats)> {
    settings.validate()?;
    let start = Instant::now();
    let spirv = compile(KernelSource::PathTrace, &scene.features.overrides())?;
    let kernel = gpu.kernel("path_trace", &spirv, 9, std::mem::size_of::<Params>() as u32)?;
    let pixels = settings.width as u64 * settings.height as u64;
    let (tile, batch) = schedule(pixels, settings.depth, settings.spp, settings.batch);
    let film = gpu.readback_buffer(tile as u64 * batch as u64 * 16, "the film")?;
    let (right, up, forward) = camera_vectors(camera, settings.width, settings.height);
    let bg = settings.background;
    let mut params = Params {
        cam_origin: camera.origin.extend(0.0).into(),
        cam_right: right,
        cam_up: up,
        cam_forward: forward,
        background: [bg.x, bg.y, bg.z, 0.0],
        width: settings.width,
        height: settings.height,
        pixel_offset: 0,
        pixel_count: 0,
        sample_start: 0,
        sample_count: 0,
        seed: settings.seed,
        max_depth: settings.depth,
        emitter_count: scene.emitter_count,
        rr_depth: settings.russian_roulette.unwrap_or(0),
        scene_eps: scene.scene_eps,
        _pad: 0,
    };
    let mut sum: Vec<[f64; 3]> = Vec::new();
    sum.try_reserve_exact(pixels as usize).map_err(|_| {
        anyhow::anyhow!("cannot allocate the {} MiB accumulator for {pixels} pixels", (pixels * 24) >> 20)
    })?;
    sum.resize(pixels as usize, [0.0; 3]);
    let mut stats = RenderStats {
        tile_pixels: tile,
        samples_per_dispatch: batch,
        compile_seconds: start.elapsed().as_secs_f64(),
        ..RenderStats::default()
    };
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
            stats.gpu_seconds += gpu.dispatch(&kernel, &buffers, bytemuck::bytes_of(&params), n * count)?;
            stats.dispatches += 1;
            let samples: Vec<[u32; 4]> = gpu.download_as(&film)?;
            let tile_sum = &mut sum[offset as usize..offset as usize + n as usize];
            let mut near_loop_limit = 0u64;
            for batch_samples in samples.chunks_exact(n as usize).take(count as usize) {
                for (acc, s) in tile_sum.iter_mut().zip(batch_samples) {
                    for c in 0..3 {
                        acc[c] += f32::from_bits(s[c]) as f64;
                    }
                    stats.rays += (s[3] & RAYS_MASK) as u64;
                    stats.nonfinite += (s[3] & FLAG_NONFINITE != 0) as u64;
                    near_loop_limit += (s[3] & FLAG_LOOP_LIMIT != 0) as u64;
                }
            }
            if near_loop_limit > 0 {
                bail!(
                    "{near_loop_limit} path(s) came near the device's shader loop limit (llvmpipe silently ends loops after 65535 iterations); lower --depth or enable --rr"
                );
            }
            offset += n as u64;
        }
        done += count;
        progress(done, stats.rays);
    }
    let inv = 1.0 / settings.spp as f64;
    let image = Image {
        width: settings.width,
        height: settings.height,
        pixels: sum.iter().map(|s| s.map(|v| (v * inv) as f32)).collect(),
    };
    stats.seconds = start.elapsed().as_secs_f64();
    stats.peak_memory = gpu.peak_memory();
    Ok((image, stats))
}
