//! What the tracing kernels share on the host side: their immediate block
//! (`contract::Params`) and the film, whose per-sample entries the host
//! adds up in f64 in sample order, so an image is the same, bit for bit,
//! whatever the batch size, and its mean stays exact to float rounding at
//! any sample count.

use super::contract::{Params, FLAG_LOOP_LIMIT, FLAG_NONFINITE, LOOP_LIMIT, RAYS_MASK};
use super::gpu_scene::GpuScene;
use super::{RenderSettings, RenderStats};
use crate::image::Image;
use crate::scene::Camera;
use anyhow::{anyhow, bail, Result};

/// The tracing kernels' parameters for a render (the dispatch fields zero).
pub fn tracing_params(scene: &GpuScene, camera: &Camera, settings: &RenderSettings) -> Params {
    let tan_half = (0.5 * camera.yfov).tan();
    let aspect = settings.width as f32 / settings.height as f32;
    let right = camera.forward.cross(camera.up).normalize() * tan_half * aspect;
    let up = camera.up * tan_half;
    let bg = settings.background;
    Params {
        cam_origin: camera.origin.extend(0.0).into(),
        cam_right: right.extend(0.0).into(),
        cam_up: up.extend(0.0).into(),
        cam_forward: camera.forward.extend(0.0).into(),
        background: [bg.x, bg.y, bg.z, 0.0],
        width: settings.width,
        height: settings.height,
        seed: settings.seed,
        max_depth: settings.depth,
        emitter_count: scene.emitter_count,
        rr_depth: settings.russian_roulette.unwrap_or(0),
        scene_eps: scene.scene_eps,
        ..Params::default()
    }
}

/// Per-pixel sums of film samples: of every sample in f64, and of the
/// odd-numbered samples (sample index odd) in f32, the two halves whose
/// difference estimates the image's variance (`estimate.rs`).
pub struct Accumulator {
    sum: Vec<[f64; 3]>,
    odd: Vec<[f32; 3]>,
}

impl Accumulator {
    pub fn new(pixels: u64) -> Result<Accumulator> {
        let too_big = || anyhow!("cannot allocate the {} MiB accumulator for {pixels} pixels", (pixels * 36) >> 20);
        let mut sum: Vec<[f64; 3]> = Vec::new();
        sum.try_reserve_exact(pixels as usize).map_err(|_| too_big())?;
        sum.resize(pixels as usize, [0.0; 3]);
        let mut odd: Vec<[f32; 3]> = Vec::new();
        odd.try_reserve_exact(pixels as usize).map_err(|_| too_big())?;
        odd.resize(pixels as usize, [0.0; 3]);
        Ok(Accumulator { sum, odd })
    }

    /// Adds a dispatch's film: `count` rows of samples `first_sample`,
    /// `first_sample + 1`, ..., each of the `n` pixels from `offset`,
    /// counting rays and dropped samples into `stats`.
    pub fn add(
        &mut self,
        film: &[[u32; 4]],
        offset: u64,
        n: u32,
        (first_sample, count): (u32, u32),
        stats: &mut RenderStats,
    ) -> Result<()> {
        let range = offset as usize..offset as usize + n as usize;
        let mut near_loop_limit = 0u64;
        for (row, sample) in film.chunks_exact(n as usize).take(count as usize).zip(first_sample..) {
            let odd = sample % 2 == 1;
            for ((acc, half), s) in self.sum[range.clone()].iter_mut().zip(&mut self.odd[range.clone()]).zip(row) {
                for c in 0..3 {
                    let v = f32::from_bits(s[c]);
                    acc[c] += v as f64;
                    if odd {
                        half[c] += v;
                    }
                }
                stats.rays += (s[3] & RAYS_MASK) as u64;
                stats.nonfinite += (s[3] & FLAG_NONFINITE != 0) as u64;
                near_loop_limit += (s[3] & FLAG_LOOP_LIMIT != 0) as u64;
            }
        }
        if near_loop_limit > 0 {
            bail!(
                "{near_loop_limit} path(s) came near the device's shader loop limit (llvmpipe silently ends loops after {LOOP_LIMIT} iterations); lower the depth (or pipe casting's camera samples) or enable Russian roulette"
            );
        }
        Ok(())
    }

    /// Takes another accumulator's sums from these.
    pub fn subtract(&mut self, other: &Accumulator) {
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            *a = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        }
        for (a, b) in self.odd.iter_mut().zip(&other.odd) {
            *a = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        }
    }

    /// Pixel `i`'s sums: of every sample, and of the odd-numbered ones.
    pub fn sums(&self, i: usize) -> ([f64; 3], [f64; 3]) {
        (self.sum[i], self.odd[i].map(|v| v as f64))
    }

    pub fn pixels(&self) -> usize {
        self.sum.len()
    }

    /// The mean of `spp` samples per pixel.
    pub fn image(&self, width: u32, height: u32, spp: u32) -> Image {
        let inv = 1.0 / spp as f64;
        Image { width, height, pixels: self.sum.iter().map(|s| s.map(|v| (v * inv) as f32)).collect() }
    }
}
