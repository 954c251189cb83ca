//! What the tracing kernels share on the host side: their immediate block
//! (`contract::Params`) and the film, whose per-sample entries the host
//! adds up exactly (in fixed point), so an image is the same, bit for bit,
//! whatever the batch size or the pieces it was rendered in, and its mean
//! stays exact to float rounding at any sample count.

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
    let window = settings.window();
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
        window_origin: window.y0 * settings.width + window.x0,
        window_width: window.width(),
        ..Params::default()
    }
}

/// Per-pixel sums of film samples: of every sample exactly, in fixed point
/// (`Fixed`), and of the odd-numbered samples (sample index odd) in f32,
/// the two halves whose difference estimates the image's variance
/// (`estimate.rs`). Integer sums are the same in any order, so an image is
/// the same, bit for bit, whatever the batches, and the sums of renders of
/// disjoint sample ranges add up to the sums of one render of them all
/// (`pipecast merge`).
pub struct Accumulator {
    sum: Vec<[Fixed; 3]>,
    odd: Vec<[f32; 3]>,
}

impl std::fmt::Debug for Accumulator {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "Accumulator({} pixels)", self.sum.len())
    }
}

/// A render's exact sums, which `pipecast merge` adds up with those of the
/// other pieces of one render: its film's, and for pipe casting its
/// differences from the path tracer's estimate of the same paths (the
/// bias estimate's).
#[derive(Debug)]
pub struct Sums {
    pub film: Accumulator,
    pub bias: Option<Accumulator>,
}

/// Fails a render in which `count` samples came near llvmpipe's loop limit.
pub fn check_loop_limit(count: u64) -> Result<()> {
    if count > 0 {
        bail!(
            "{count} path(s) came near the device's shader loop limit (llvmpipe silently ends loops after {LOOP_LIMIT} iterations); lower the depth (or pipe casting's camera samples) or enable Russian roulette"
        );
    }
    Ok(())
}

/// A sum of samples in units of 2^-64: every bit of a sample at or above
/// 2^-64 (5.4e-20) is kept, the bits below are dropped (so a sample is
/// exact from 2^-41, 4.5e-13, up), and sums saturate at 2^63 (9.2e18).
pub type Fixed = i128;

/// The fixed-point value of a sample (`Fixed`), exact from its bits.
pub fn fixed(v: f32) -> Fixed {
    let bits = v.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32;
    let mantissa = (bits & 0x7f_ffff) as i128 | if exponent > 0 { 1 << 23 } else { 0 };
    // v = mantissa * 2^(max(exponent, 1) - 150), so in units of 2^-64:
    let shift = exponent.max(1) - 150 + 64;
    let magnitude = if exponent == 0xff || shift > 127 - 24 - 1 {
        i128::MAX >> 1
    } else if shift >= 0 {
        mantissa << shift
    } else if shift > -32 {
        mantissa >> -shift
    } else {
        0
    };
    if bits >> 31 == 1 {
        -magnitude
    } else {
        magnitude
    }
}

/// A fixed-point sum as a float.
pub fn float(sum: Fixed) -> f64 {
    sum as f64 * (-64f64).exp2()
}

impl Accumulator {
    pub fn new(pixels: u64) -> Result<Accumulator> {
        let too_big = || anyhow!("cannot allocate the {} MiB accumulator for {pixels} pixels", (pixels * 60) >> 20);
        let mut sum: Vec<[Fixed; 3]> = Vec::new();
        sum.try_reserve_exact(pixels as usize).map_err(|_| too_big())?;
        sum.resize(pixels as usize, [0; 3]);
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
                    acc[c] = acc[c].saturating_add(fixed(v));
                    if odd {
                        half[c] += v;
                    }
                }
                stats.rays += (s[3] & RAYS_MASK) as u64;
                stats.nonfinite += (s[3] & FLAG_NONFINITE != 0) as u64;
                near_loop_limit += (s[3] & FLAG_LOOP_LIMIT != 0) as u64;
            }
        }
        check_loop_limit(near_loop_limit)
    }

    /// An accumulator holding these per-pixel sums (a piece's, read back).
    pub fn from_sums(sum: Vec<[Fixed; 3]>, odd: Vec<[f32; 3]>) -> Result<Accumulator> {
        if sum.len() != odd.len() {
            bail!("{} pixel sums against {} odd-half sums", sum.len(), odd.len());
        }
        Ok(Accumulator { sum, odd })
    }

    /// The per-pixel sums: of every sample (`Fixed`), and of the odd ones.
    pub fn fixed_sums(&self) -> (&[[Fixed; 3]], &[[f32; 3]]) {
        (&self.sum, &self.odd)
    }

    /// Adds another accumulator's sums (of other samples) to these.
    pub fn merge(&mut self, other: &Accumulator) {
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            *a = [0, 1, 2].map(|c| a[c].saturating_add(b[c]));
        }
        for (a, b) in self.odd.iter_mut().zip(&other.odd) {
            *a = [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
        }
    }

    /// Puts a tile's sums (a `tile_width`-wide window's) at column x, row y
    /// of this `width`-wide image's.
    pub fn place(&mut self, tile: &Accumulator, tile_width: u32, (x, y): (u32, u32), width: u32) {
        let rows = tile.sum.chunks_exact(tile_width as usize).zip(tile.odd.chunks_exact(tile_width as usize));
        for ((sum, odd), row) in rows.zip(y as usize..) {
            let start = row * width as usize + x as usize;
            self.sum[start..start + sum.len()].copy_from_slice(sum);
            self.odd[start..start + odd.len()].copy_from_slice(odd);
        }
    }

    /// Takes another accumulator's sums from these.
    pub fn subtract(&mut self, other: &Accumulator) {
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            *a = [0, 1, 2].map(|c| a[c].saturating_sub(b[c]));
        }
        for (a, b) in self.odd.iter_mut().zip(&other.odd) {
            *a = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        }
    }

    /// Pixel `i`'s sums: of every sample, and of the odd-numbered ones.
    pub fn sums(&self, i: usize) -> ([f64; 3], [f64; 3]) {
        (self.sum[i].map(float), self.odd[i].map(|v| v as f64))
    }

    pub fn pixels(&self) -> usize {
        self.sum.len()
    }

    /// The mean of `spp` samples per pixel.
    pub fn image(&self, width: u32, height: u32, spp: u32) -> Image {
        let inv = 1.0 / spp as f64;
        Image { width, height, pixels: self.sum.iter().map(|s| s.map(|v| (float(v) * inv) as f32)).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_point_is_exact_and_any_order_gives_the_same_sum() {
        for v in [1.0f32, 0.1, 3.5e-7, 1e-12, 123456.78, 1e18] {
            assert_eq!(float(fixed(v)), v as f64, "{v}");
            assert_eq!(fixed(-v), -fixed(v));
        }
        assert_eq!(fixed(1e-30), 0, "below 2^-64");
        assert_eq!(fixed(f32::MIN_POSITIVE), 0);
        assert_eq!(fixed(f32::INFINITY), i128::MAX >> 1);
        // A firefly among small samples: f64 in this order loses the small ones' low bits.
        let samples = [3.1e4f32, 1.7e-6, 2.3e-7, 9.9e-6, 4.4e-7, 5.0e3];
        let forward: Fixed = samples.iter().map(|&v| fixed(v)).sum();
        let backward: Fixed = samples.iter().rev().map(|&v| fixed(v)).sum();
        let pieces = samples[..2].iter().map(|&v| fixed(v)).sum::<Fixed>()
            + samples[2..].iter().map(|&v| fixed(v)).sum::<Fixed>();
        assert_eq!(forward, backward);
        assert_eq!(forward, pieces);
    }
}
