//! The renderers: `path`, the unbiased reference path tracer, and `pipe`,
//! pipe casting, behind one interface (`Renderer`). Both read the scene
//! through `GpuScene`, share the Rust–WGSL contract (`contract`, assembled
//! into kernels by `kernels`) and return their samples through `film`.

pub mod auto;
pub mod contract;
pub mod device_film;
pub mod estimate;
pub mod film;
pub mod gpu_scene;
pub mod kernels;
pub mod path;
pub mod pipe;
pub mod probe;
pub mod stop;
pub mod traversal;

use crate::gpu::{Gpu, PassTimes};
use crate::image::Image;
use crate::scene::{Camera, Scene};
use anyhow::{bail, Result};
use estimate::ErrorEstimate;
use glam::Vec3;
use gpu_scene::GpuScene;
use path::PathTracer;
use pipe::{PipeCaster, PipeSettings, PipeStats};
use stop::StopReason;

/// The light transport algorithm of a render.
#[derive(Clone, Debug)]
pub enum Method {
    /// The unbiased path tracer (the reference).
    Path,
    /// Pipe casting with its settings.
    Pipe(PipeSettings),
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Method::Path => "path",
            Method::Pipe(_) => "pipe",
        }
    }

    pub fn title(&self) -> &'static str {
        match self {
            Method::Path => "path tracing",
            Method::Pipe(_) => "pipe casting",
        }
    }

    /// The kernel files the method runs, for `--stats`.
    pub fn kernel_files(&self) -> &'static str {
        match self {
            Method::Path => "path_trace",
            Method::Pipe(_) => "pipe_trace, radix_sort, pipe_sweep, pipe_hash",
        }
    }
}

/// A method's kernels, compiled for one scene, with the method's settings.
enum Kernels {
    Path(Box<PathTracer>),
    Pipe(Box<PipeCaster>, PipeSettings),
}

/// One scene on one device, ready to render with one method, as many times
/// as asked: compiling happens in `new` (and in `set_method` when the
/// method's kind changes), so renders time the rendering alone.
pub struct Renderer<'a> {
    gpu: &'a Gpu,
    scene: &'a GpuScene,
    kernels: Kernels,
    /// WGSL to SPIR-V and pipeline creation, in seconds.
    pub compile_seconds: f64,
}

impl<'a> Renderer<'a> {
    pub fn new(gpu: &'a Gpu, scene: &'a GpuScene, method: Method) -> Result<Renderer<'a>> {
        let start = std::time::Instant::now();
        let kernels = match method {
            Method::Path => Kernels::Path(Box::new(PathTracer::new(gpu, scene)?)),
            Method::Pipe(p) => {
                p.validate()?;
                Kernels::Pipe(Box::new(PipeCaster::new(gpu, scene)?), p)
            }
        };
        Ok(Renderer { gpu, scene, kernels, compile_seconds: start.elapsed().as_secs_f64() })
    }

    /// Renders with `method` from now on, compiling only if its kind differs.
    pub fn set_method(&mut self, method: Method) -> Result<()> {
        match (&mut self.kernels, method) {
            (Kernels::Path(_), Method::Path) => {}
            (Kernels::Pipe(_, settings), Method::Pipe(p)) => {
                p.validate()?;
                *settings = p;
            }
            (_, method) => *self = Renderer::new(self.gpu, self.scene, method)?,
        }
        Ok(())
    }

    /// Renders `settings.spp` samples per pixel through `camera`. `progress`
    /// is called as samples complete (`Progress`).
    pub fn render(
        &self,
        camera: &Camera,
        settings: &RenderSettings,
        progress: impl FnMut(&Progress),
    ) -> Result<(Image, RenderStats)> {
        settings.validate()?;
        let (gpu, scene) = (self.gpu, self.scene);
        if scene.features.traversal_stats {
            gpu.zero(&scene.bvh_stats)?;
        }
        let (submissions, dispatches) = (gpu.submissions(), gpu.dispatches());
        let (image, mut stats) = match &self.kernels {
            Kernels::Path(t) => t.render(gpu, scene, camera, settings, progress)?,
            Kernels::Pipe(c, p) => c.render(gpu, scene, camera, settings, p, progress)?,
        };
        stats.submissions = gpu.submissions() - submissions;
        stats.dispatches = gpu.dispatches() - dispatches;
        stats.gpu_seconds = stats.passes.total();
        if scene.features.traversal_stats {
            stats.traversal = Some(traversal::TraversalStats::read(gpu, &scene.bvh_stats)?);
        }
        Ok((image, stats))
    }
}

/// Compiles `method` for `scene` and renders once, the compile time counted
/// into the render's (the one-off renders of the command line and tests).
pub fn render(
    gpu: &Gpu,
    scene: &GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
    method: &Method,
    progress: impl FnMut(&Progress),
) -> Result<(Image, RenderStats)> {
    settings.validate()?;
    let renderer = Renderer::new(gpu, scene, method.clone())?;
    let (image, mut stats) = renderer.render(camera, settings, progress)?;
    stats.compile_seconds = renderer.compile_seconds;
    stats.seconds += renderer.compile_seconds;
    Ok((image, stats))
}

/// A render's progress, after each batch of whole samples per pixel.
pub struct Progress<'a> {
    /// Samples per pixel done, and the rays traced so far.
    pub spp: u32,
    pub rays: u64,
    /// The image so far (the mean of the samples done; computed on call),
    /// or None where this point makes none: pipe casting's graph of all
    /// samples is swept and resolved for an image only as its samples
    /// at least double, so that its previews cost less than two more sweeps
    /// and resolves of the whole graph.
    pub image: &'a dyn Fn() -> Option<Image>,
}

/// What to render, independent of the algorithm.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel: the render's, or with `time` or `target_error`
    /// the most it may take.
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
    /// Stop once this many seconds of rendering are spent (`--time`).
    pub time: Option<f64>,
    /// Stop once the estimated relative MSE is at most this (`--target-error`).
    pub target_error: Option<f64>,
    /// The fewest samples per pixel `time` or `target_error` may stop at
    /// (`--method auto`'s pilots, which need two steps to time a sample).
    pub min_spp: u32,
    /// Asked between steps, with the samples done, the seconds spent and
    /// the error estimate: true abandons the render (`--method auto`'s
    /// race of pipe casting against the path tracer's forecast).
    pub abort: Option<Abort>,
    /// Device memory the render stays within, the scene included (pipe
    /// casting sizes its graph and batches by it; the loader's budget).
    pub memory: u64,
    /// The first sample (`--sample-offset`): the render takes samples
    /// `sample_offset .. sample_offset + spp` of the render `seed` defines,
    /// a piece of it that `pipecast merge` puts together with the others.
    /// Even, so that each piece's samples pair up into the two halves of
    /// the error estimate as one render's do.
    pub sample_offset: u32,
    /// The whole render's samples per pixel when this render is a piece of
    /// it (`--total-spp`; None: `sample_offset + spp`). Pipe casting numbers
    /// its further camera samples after all of the whole render's paths, so
    /// that no two pieces share one, and sizes its cells for the whole
    /// render's samples.
    pub total_spp: Option<u32>,
    /// The window of the image to render (`--crop`; None: all of it), with
    /// the same samples per pixel as the whole image's render: the image
    /// returned is the window's, a piece that `pipecast merge` places.
    pub crop: Option<Crop>,
}

/// A window of an image's pixels: columns x0 .. x1 and rows y0 .. y1,
/// half-open, so that abutting windows share an edge, not a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crop {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Crop {
    /// The whole of a `width` x `height` image.
    pub fn whole(width: u32, height: u32) -> Crop {
        Crop { x0: 0, y0: 0, x1: width, y1: height }
    }

    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    pub fn pixels(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// As the command line writes it: `x0,y0,x1,y1`.
    pub fn describe(&self) -> String {
        format!("{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }

    /// As the EXR's `crop` metadata writes it: `x0,y0,x1,y1 of WxH` (its
    /// data and display windows say the same).
    pub fn describe_in(&self, width: u32, height: u32) -> String {
        format!("{} of {width}x{height}", self.describe())
    }
}

impl Default for RenderSettings {
    /// `pipecast render`'s defaults.
    fn default() -> RenderSettings {
        RenderSettings {
            width: 512,
            height: 512,
            spp: 64,
            depth: 8,
            seed: 0,
            background: Vec3::ZERO,
            russian_roulette: None,
            batch: None,
            time: None,
            target_error: None,
            min_spp: 0,
            abort: None,
            memory: DEFAULT_MEMORY,
            sample_offset: 0,
            total_spp: None,
            crop: None,
        }
    }
}

/// `RenderSettings::abort`'s test: (samples done, seconds spent, the
/// error estimate) to abandon.
pub type AbortTest = dyn Fn(u32, f64, Option<&ErrorEstimate>) -> bool + Send + Sync;

/// `RenderSettings::abort`'s test, shared.
#[derive(Clone)]
pub struct Abort(pub std::sync::Arc<AbortTest>);

impl std::fmt::Debug for Abort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Abort")
    }
}

/// Largest image side accepted.
pub const MAX_SIDE: u32 = 65536;
/// Most pixels in one image: the path tracer keeps 80 bytes of sums a
/// pixel on the device (20 GiB at this size) and 60 on the host once read
/// back (`device_film.rs`); pipe casting 60 on the host for each of its
/// three films (`film.rs`).
pub const MAX_PIXELS: u64 = 1 << 28;
/// Largest light depth accepted.
pub const MAX_DEPTH: u32 = 1024;
/// The smallest device-memory budget accepted.
pub const MIN_MEMORY: u64 = 16 << 20;
pub use crate::scene::budget::DEFAULT_MEMORY;

impl RenderSettings {
    pub fn validate(&self) -> Result<()> {
        if self.spp == 0 {
            bail!("spp must be at least 1");
        }
        if self.depth == 0 || self.depth > MAX_DEPTH {
            bail!("depth must be between 1 and {MAX_DEPTH} (light depth: segments per path, camera ray included)");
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
            bail!("background must be three finite non-negative numbers");
        }
        if self.russian_roulette == Some(0) {
            bail!("russian_roulette must be at least 1 (the first segment at which paths may end)");
        }
        if self.batch == Some(0) {
            bail!("batch must be at least 1");
        }
        if let Some(t) = self.time.filter(|t| !(t.is_finite() && *t > 0.0)) {
            bail!("time {t} must be a positive number of seconds");
        }
        if let Some(e) = self.target_error.filter(|e| !(e.is_finite() && *e > 0.0)) {
            bail!("target_error {e} must be a positive relative MSE");
        }
        if self.sample_offset % 2 == 1 {
            bail!(
                "sample_offset {} must be even: a piece's samples pair up into the halves of the error estimate as the whole render's do",
                self.sample_offset
            );
        }
        let end = self.sample_offset as u64 + self.spp as u64;
        if end > self.total_spp() as u64 {
            bail!(
                "samples {} to {} lie beyond the whole render's {} (total_spp)",
                self.sample_offset,
                end - 1,
                self.total_spp()
            );
        }
        if let Some(c) = self.crop {
            if c.x0 >= c.x1 || c.y0 >= c.y1 || c.x1 > self.width || c.y1 > self.height {
                bail!(
                    "crop {} is not a window of the {}x{} image: it needs x0 < x1 <= {} and y0 < y1 <= {} (x1 and y1 exclusive)",
                    c.describe(),
                    self.width,
                    self.height,
                    self.width,
                    self.height
                );
            }
        }
        if self.memory < MIN_MEMORY {
            bail!("memory {} is too small: a render needs at least {} MiB", self.memory, MIN_MEMORY >> 20);
        }
        Ok(())
    }

    /// Whether this render is a piece of a larger one (a sample offset, a
    /// total or a crop given), whose exact sums its output keeps for
    /// `pipecast merge`.
    pub fn is_piece(&self) -> bool {
        self.sample_offset > 0 || self.total_spp.is_some() || self.crop.is_some()
    }

    /// The pixels the render computes: its crop, or the whole image.
    pub fn window(&self) -> Crop {
        self.crop.unwrap_or(Crop::whole(self.width, self.height))
    }

    /// The whole render's samples per pixel (`total_spp`).
    pub fn total_spp(&self) -> u32 {
        self.total_spp.unwrap_or(self.sample_offset.saturating_add(self.spp))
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

/// Figures of one render, whatever the method.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    pub seconds: f64,
    pub gpu_seconds: f64,
    /// GPU seconds per named pass (the path tracer's "trace"; pipe
    /// casting's "trace", "sort", "sweep", "resolve", "grow").
    pub passes: PassTimes,
    /// Rays traced: path segments plus shadow rays.
    pub rays: u64,
    /// Samples dropped for being NaN or infinite.
    pub nonfinite: u64,
    /// Queue submissions and kernel dispatches.
    pub submissions: u64,
    pub dispatches: u64,
    /// WGSL to SPIR-V and pipeline creation (one-off renders).
    pub compile_seconds: f64,
    pub peak_memory: u64,
    /// Samples per pixel taken, and why the render stopped there.
    pub spp: u32,
    pub stopped: StopReason,
    /// The render's estimate of its own error (None below 2 spp).
    pub estimate: Option<ErrorEstimate>,
    /// The method's own figures.
    pub method: MethodStats,
    /// Node visits and triangle tests per ray kind, where the scene's
    /// kernels count them (`SceneFeatures::traversal_stats`).
    pub traversal: Option<traversal::TraversalStats>,
    /// The exact per-pixel sums, kept for a piece of a render
    /// (`RenderSettings::is_piece`) for `pipecast merge`.
    pub sums: Option<std::sync::Arc<film::Sums>>,
}

impl RenderStats {
    /// Pipe casting's figures (None for the path tracer).
    pub fn pipe(&self) -> Option<&PipeStats> {
        match &self.method {
            MethodStats::Pipe(p) => Some(p),
            MethodStats::Path(_) => None,
        }
    }
}

/// What only one method reports.
#[derive(Clone, Debug)]
pub enum MethodStats {
    Path(path::PathStats),
    Pipe(Box<PipeStats>),
}

impl Default for MethodStats {
    fn default() -> MethodStats {
        MethodStats::Path(path::PathStats::default())
    }
}

impl MethodStats {
    /// (name, value) pairs for `--stats` and the EXR's metadata.
    pub fn pairs(&self, stats: &RenderStats) -> Vec<(String, String)> {
        match self {
            MethodStats::Path(p) => p.pairs(),
            MethodStats::Pipe(p) => p.pairs(stats),
        }
    }
}
