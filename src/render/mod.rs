//! The renderers: `path`, the unbiased reference path tracer, and `pipe`,
//! pipe casting. Both read the scene through `GpuScene` and return their
//! samples through `film`.

pub mod film;
pub mod gpu_scene;
pub mod path;
pub mod pipe;
pub mod probe;

use crate::scene::Scene;
use anyhow::{bail, Result};
use glam::Vec3;

/// What to render, independent of the algorithm.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    /// Light depth: the most segments in a path, camera ray included.
    pub depth: u32,
    pub seed: u32,
    /// Radiance of rays that leave the scene.
    pub background: Vec3,
    /// Segment from which Russian roulette may end paths; None = off.
    pub russian_roulette: Option<u32>,
    /// Samples per pixel in one dispatch; None = chosen from the image size.
    pub batch: Option<u32>,
}

/// Largest image side accepted.
pub const MAX_SIDE: u32 = 65536;
/// Most pixels in one image: the host keeps 24 bytes of f64 sums per
/// pixel, 6 GiB at this size.
pub const MAX_PIXELS: u64 = 1 << 28;
/// Largest light depth accepted.
pub const MAX_DEPTH: u32 = 1024;

impl RenderSettings {
    pub fn validate(&self) -> Result<()> {
        if self.spp == 0 {
            bail!("--spp must be at least 1");
        }
        if self.depth == 0 || self.depth > MAX_DEPTH {
            bail!("--depth must be between 1 and {MAX_DEPTH} (light depth: segments per path, camera ray included)");
        }
        if self.width == 0 || self.height == 0 || self.width > MAX_SIDE || self.height > MAX_SIDE {
            bail!("image size {}x{} is out of range (1 to {MAX_SIDE} per side)", self.width, self.height);
        }
        let pixels = self.width as u64 * self.height as u64;
        if pixels > MAX_PIXELS {
            bail!(
                "image size {}x{} is {pixels} pixels, more than the {MAX_PIXELS} pipecast renders",
                self.width,
                self.height
            );
        }
        if !(self.background.is_finite() && self.background.min_element() >= 0.0) {
            bail!("--background must be three finite non-negative numbers");
        }
        if self.russian_roulette == Some(0) {
            bail!("--rr must be at least 1 (the first segment at which paths may end)");
        }
        if self.batch == Some(0) {
            bail!("--batch must be at least 1");
        }
        Ok(())
    }

    /// Image size from the camera's aspect when only one side (or none) is given.
    pub fn resolve_size(scene: &Scene, width: Option<u32>, height: Option<u32>) -> (u32, u32) {
        let aspect = scene.camera.aspect.unwrap_or(1.0);
        let other = |v: f32| (v.round() as u32).max(1);
        match (width, height) {
            (Some(w), Some(h)) => (w, h),
            (Some(w), None) => (w, other(w as f32 / aspect)),
            (None, Some(h)) => (other(h as f32 * aspect), h),
            (None, None) => (512, other(512.0 / aspect)),
        }
    }
}

/// Figures of one render.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    pub seconds: f64,
    pub gpu_seconds: f64,
    /// Rays traced: path segments plus shadow rays.
    pub rays: u64,
    /// Samples dropped for being NaN or infinite.
    pub nonfinite: u64,
    pub dispatches: u32,
    /// Pixels and samples per pixel of one dispatch.
    pub tile_pixels: u32,
    pub samples_per_dispatch: u32,
    /// WGSL to SPIR-V and pipeline creation.
    pub compile_seconds: f64,
    pub peak_memory: u64,
    /// Pipe casting's graph figures (None for the path tracer).
    pub pipe: Option<pipe::PipeStats>,
}

/// Runs `render` with what `compile` made, counting the compile time into
/// the render's statistics (the one-off renders of `path::render` and
/// `pipe::render`; the benchmark compiles once and times renders alone).
pub(crate) fn with_compile<K>(
    compile: impl FnOnce() -> Result<K>,
    render: impl FnOnce(&K) -> Result<(crate::image::Image, RenderStats)>,
) -> Result<(crate::image::Image, RenderStats)> {
    let start = std::time::Instant::now();
    let kernels = compile()?;
    let compile_seconds = start.elapsed().as_secs_f64();
    let (image, mut stats) = render(&kernels)?;
    stats.compile_seconds = compile_seconds;
    stats.seconds += compile_seconds;
    Ok((image, stats))
}
