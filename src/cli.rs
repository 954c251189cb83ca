//! The command line: `pipecast render`, `merge`, `bench`, `compare` and `devices`; with no command
//! it renders the built-in Cornell box. `docs/cli.md` is its help, generated
//! by `reference` (a unit test keeps the two the same).

use crate::app::{self, JobMethod, RenderJob};
use crate::bench::{BenchConfig, ReferenceSource};
use crate::render::contract::MAX_GRID;
use crate::render::pipe::{
    Grid, PipeSettings, MAX_CAMERA_SAMPLES, MAX_CELL_PIXELS, MAX_SHORT_SEGMENTS, MIN_CELL_PIXELS,
};
use crate::render::{Crop, Method, DEFAULT_MEMORY, MAX_DEPTH, MAX_SIDE, MIN_MEMORY};
use crate::scene::budget::{LoadBudget, OverBudget};
use clap::{Parser, Subcommand};
use glam::Vec3;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "pipecast", version, about = "Headless GPU-compute global illumination on Vulkan")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Render a glTF scene (the built-in Cornell box when none is given) to EXR and PNG.
    Render(RenderArgs),
    /// List Vulkan devices and their key limits.
    Devices,
    /// Benchmark pipe casting against path tracing over the scene suite (the thesis's Table 6.1)
    Bench(BenchArgs),
    /// Add up the pieces of one render (`render --sample-offset`, `--crop`) into one EXR
    ///
    /// The pieces must be of one render (the same scene, size, depth, method and settings, seed,
    /// total samples and build) and hold no sample twice; sample ranges of a window are summed,
    /// windows (tiles) are placed by their EXR data windows, and the tiles must hold the same
    /// samples, not overlap and together cover a rectangle (the whole image, or a crop of it). The
    /// merged file says what it is made of, its error estimate comes from the merged sums, and it
    /// is itself a piece that merges again.
    Merge {
        /// The merged EXR.
        output: PathBuf,
        /// The pieces' EXRs.
        #[arg(required = true)]
        pieces: Vec<PathBuf>,
    },
    /// Print the error metrics of an EXR against a reference EXR
    ///
    /// The thesis's L1 and L2 sums (grey and RGB), RMSE and relative MSE.
    Compare {
        /// The image to measure.
        image: PathBuf,
        /// The reference (for example a high-spp render).
        reference: PathBuf,
    },
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A .gltf or .glb scene file.
    scene: Option<PathBuf>,
    /// Samples per pixel.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    spp: u32,
    /// Light depth: the most rays in a path, camera ray included (1 = emitters only, 2 = direct light).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=MAX_DEPTH as i64))]
    depth: u32,
    /// Image width (default: 512, or from --height and the camera's aspect).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SIDE as i64))]
    width: Option<u32>,
    /// Image height (default: from the width and the camera's aspect).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SIDE as i64))]
    height: Option<u32>,
    /// Random seed; the same seed gives the same image
    ///
    /// Bit for bit with the same flags, --target-error included; not where --time or --method auto
    /// decide by the clock how many samples to take or which method to run.
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Radiance of rays that leave the scene, as R,G,B.
    #[arg(long, default_value = "0,0,0", value_parser = parse_rgb)]
    background: Vec3,
    /// An equirectangular environment image (.exr or .hdr) lighting the scene
    ///
    /// Its radiance arrives from every direction the scene leaves open (instead of --background),
    /// importance-sampled by next-event estimation with MIS; Mitsuba's mapping: the image's centre
    /// looks along +z, its top along +y (docs/materials.md).
    #[arg(long, value_name = "FILE")]
    env: Option<PathBuf>,
    /// Turn the environment about the up (+y) axis by this many degrees [default: 0]
    #[arg(long, value_name = "DEGREES", allow_hyphen_values = true)]
    env_rotate: Option<f32>,
    /// Scale the environment's radiance by this factor [default: 1]
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    env_strength: Option<f32>,
    /// Use the N-th perspective camera of the scene (0-based) instead of the first.
    #[arg(long)]
    camera: Option<usize>,
    /// Russian roulette from this segment on (off by default).
    #[arg(long, value_name = "SEGMENT", value_parser = clap::value_parser!(u32).range(1..))]
    rr: Option<u32>,
    /// Samples per pixel in one GPU dispatch (default: chosen from the image size)
    ///
    /// The path tracer's image does not depend on it, nor (to 1e-6 relative) pipe casting's in one
    /// graph.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    batch: Option<u32>,
    /// Stop when the next samples would not fit in this many seconds of rendering
    ///
    /// Counted from the render's start, after loading and compiling; --spp stays the most taken.
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true, value_parser = positive)]
    time: Option<f64>,
    /// Stop when the render's own estimate of its relative MSE is at most this
    ///
    /// The estimate is the one every render prints (docs/error-estimate.md); --spp stays the most
    /// taken.
    #[arg(long, value_name = "RELMSE", allow_hyphen_values = true, value_parser = positive)]
    target_error: Option<f64>,
    /// Render samples S.. of the render --seed defines: a piece for `pipecast merge` [default: 0]
    ///
    /// Even. The render takes samples S to S + --spp - 1 of the render of --total-spp samples that
    /// the other flags define, and its EXR keeps the exact per-pixel sums beside the image (60 bytes
    /// a pixel for the path tracer, 120 for pipe casting, before compression), so that `pipecast
    /// merge` adds the pieces up: the path tracer's merged pieces are the single render's image bit
    /// for bit; pipe casting's pieces are renders of their own, each with its own graph.
    #[arg(long, value_name = "S", value_parser = even)]
    sample_offset: Option<u32>,
    /// The whole render's samples per pixel, of which this render is a piece [default: --sample-offset + --spp]
    ///
    /// Give it to every piece, the first included: pipe casting numbers its further camera samples
    /// after all of the whole render's paths and sizes its cells for the whole render's samples, and
    /// `pipecast merge` merges only pieces of one total.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    total_spp: Option<u32>,
    /// Render only the window X0,Y0,X1,Y1 of the image (pixels; X1 and Y1 exclusive): a tile for `pipecast merge`
    ///
    /// The window's pixels take the same samples as in the render of the whole image. Its EXR is the
    /// window (OpenEXR's data window) inside the whole image (the display window), with the exact
    /// sums that `pipecast merge` places; the PNG preview is the window alone. Pipe casting's crop
    /// traces only the window's paths, so its joints see only them.
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_crop)]
    crop: Option<Crop>,
    /// Rewrite this EXR or PNG with the image so far, at most once a second
    #[arg(long, value_name = "FILE")]
    progress_image: Option<PathBuf>,
    /// Output EXR (linear RGB, float32).
    #[arg(short = 'o', long = "output", default_value = "render.exr")]
    output: PathBuf,
    /// Output PNG preview (default: the EXR's name with .png).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Write no PNG preview.
    #[arg(long, conflicts_with = "png")]
    no_png: bool,
    /// Exposure of the PNG preview in stops.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    exposure: f32,
    /// Use the Vulkan device whose name contains this text (see `pipecast devices`).
    #[arg(long)]
    device: Option<String>,
    /// Print nothing but warnings and errors.
    #[arg(short, long)]
    quiet: bool,
    /// Print the render's statistics
    ///
    /// Scene and BVH, kernel variant, submissions and dispatches, rays, GPU time per pass, peak
    /// device memory, the method's own figures, and node visits and triangle tests per camera,
    /// bounce and shadow ray (counted by a specialisation of the kernels, whose times these are).
    #[arg(long)]
    stats: bool,
    /// Measure the render's error against this EXR (same size) and report it.
    #[arg(long, value_name = "EXR")]
    reference: Option<PathBuf>,
    /// Light transport: `path` (unbiased path tracing), `pipe` (pipe casting) or `auto`
    ///
    /// `auto` needs --time or --target-error (and --spp at least 8): it pilots the path tracer and
    /// pipe casting at two cell sizes, then spends the rest of the budget on the one whose own error
    /// estimate reaches the target first or is lowest in the time (docs/error-estimate.md).
    #[arg(long, value_enum, default_value_t = MethodArg::Path)]
    method: MethodArg,
    #[command(flatten)]
    pipe: PipeArgs,
    #[command(flatten)]
    memory: MemoryArgs,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// The suite manifest.
    #[arg(long, default_value = "scenes/suite/suite.json")]
    suite: PathBuf,
    /// Scene numbers to run, e.g. 1,3,9 (default: all).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<usize>,
    /// Image width [default: 128; 16 with --quick].
    #[arg(long)]
    width: Option<u32>,
    /// Image height [default: the width].
    #[arg(long)]
    height: Option<u32>,
    /// Samples per pixel of the ladder, increasing [default: 1,2,4,...,256; 1,2,4 with --quick].
    #[arg(long, value_delimiter = ',')]
    spp_ladder: Vec<u32>,
    /// Runs of each point, with seeds 1, 2, ... [default: 3; 2 with --quick].
    #[arg(long)]
    repeats: Option<u32>,
    /// Samples per pixel of the path-traced references [default: 4096; 64 with --quick].
    #[arg(long)]
    reference_spp: Option<u32>,
    /// Grid resolutions of the fixed-time sweep [default: 4,8,...,4096; 4,16 with --quick]; 0 skips it.
    #[arg(long, value_delimiter = ',')]
    grid_sweep: Vec<u32>,
    /// The sweep's time budget: path tracing's time for this many spp [default: 16; 2 with --quick].
    #[arg(long)]
    sweep_spp: Option<u32>,
    /// `--method auto` at path tracing's measured relative MSE at this spp of the ladder [default: 256; 4 with --quick]
    ///
    /// On each scene (mean over repeats); 0 skips it.
    #[arg(long, value_name = "SPP")]
    auto_spp: Option<u32>,
    /// Output folder [default: bench/runs/<date>-<time>].
    #[arg(short = 'o', long = "output")]
    output: Option<PathBuf>,
    /// Where path-traced references are kept and reused
    ///
    /// Each is named by its scene and a hash of the scene file, the environment, the command that
    /// renders it and the renderer's sources, so a change to any renders it again; a new reference
    /// removes the scene's older ones.
    #[arg(long, default_value = "bench/references")]
    references: PathBuf,
    /// Use this EXR as scene N's reference: N=FILE (repeatable).
    #[arg(long, value_parser = parse_numbered)]
    reference_file: Vec<(usize, PathBuf)>,
    /// Whose converged images to measure against: `mitsuba` or `path` [default: mitsuba]
    ///
    /// Mitsuba 3's are committed in tests/data/NAME for a manifest NAME.json (tests/data/suite
    /// at 128x128, tests/data/heldout at 256x256), for the scenes and sizes that
    /// scripts/mitsuba_reference.py translates; the other scenes, and `path`, take the path
    /// tracer's.
    #[arg(long, value_name = "mitsuba|path", value_parser = parse_reference_source)]
    reference_source: Option<ReferenceSource>,
    /// Render this glTF instead of suite scene N: N=FILE (repeatable)
    #[arg(long, value_parser = parse_numbered)]
    scene_file: Vec<(usize, PathBuf)>,
    #[command(flatten)]
    pipe: PipeArgs,
    #[command(flatten)]
    memory: MemoryArgs,
    /// The whole pipeline on tiny images with a short ladder (seconds, not hours).
    #[arg(long)]
    quick: bool,
    /// Use the Vulkan device whose name contains this text.
    #[arg(long)]
    device: Option<String>,
    /// No progress display.
    #[arg(short, long)]
    quiet: bool,
}

/// Pipe casting's flags: the same for `render --method pipe` and `bench`.
#[derive(clap::Args)]
#[command(next_help_heading = "Pipe casting")]
struct PipeArgs {
    /// Joint cells per axis (1 to 4096), `auto`, `adaptive` or `vertex` [default: adaptive]
    ///
    /// N cells per axis of the scene's bounding cube (256 is the thesis's grid); `auto` picks N from
    /// the render's size, samples and depth; `adaptive` sizes each vertex's cell by its footprint
    /// in the image (--cell-pixels, --cell-growth); `vertex` gives every path vertex a joint of its
    /// own, which shares nothing and renders the path tracer's image (docs/pipe-casting.md).
    #[arg(long, value_name = "N|auto|adaptive|vertex", value_parser = parse_grid)]
    grid: Option<Grid>,
    /// Adaptive grid: the pixels a cell spans at the first vertex, or `auto` [default: auto]
    ///
    /// 1/64 to 4096 pixels; `auto` is 3 x (pixels / (1024 x spp))^(1/4).
    #[arg(long, value_name = "P|auto", value_parser = parse_cell_pixels)]
    cell_pixels: Option<CellPixels>,
    /// Adaptive grid: the factor cells grow by at each later diffuse vertex [default: 1]
    ///
    /// 1 to 16.
    #[arg(long, value_name = "F", value_parser = number_in(1.0f32, 16.0, ""))]
    cell_growth: Option<f32>,
    /// Split joints by the normal's dominant axis and sign [default: on]
    ///
    /// So the two sides of a wall never share a joint; `off` is the thesis's position-only cell.
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    joint_normals: Option<bool>,
    /// Resolve each pixel from its first vertex's own record (a final gather)
    ///
    /// The joints are read from the second vertex on.
    #[arg(long)]
    gather: bool,
    /// Jitter each vertex by up to half a cell before it picks its cell [default: off]
    ///
    /// The offset is a hash of its path, its index and the seed, so a cell's blocky bias becomes
    /// noise.
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    jitter: Option<bool>,
    /// Camera samples per traced path (1 to 64), or `auto` [default: auto]
    ///
    /// The path's own and K - 1 more, each resolved from the joint its ray reaches, so edges are
    /// antialiased over K x spp camera rays for K - 1 rays a path; `auto` is 2 x the light depth, at
    /// most 16 (1 with --grid vertex).
    #[arg(long, value_name = "K|auto", value_parser = parse_camera_samples)]
    camera_samples: Option<CameraSamples>,
    /// Edges shorter than S cell sides read the path, not the joint (0 to 64) [default: 0]
    ///
    /// Such an edge takes its value from the next vertex's own record instead of the joint it
    /// reaches (for corners and contact shadows); 0 turns it off.
    #[arg(long, value_name = "S", allow_hyphen_values = true, value_parser = number_in(0.0f32, MAX_SHORT_SEGMENTS, " cell sides"))]
    short_segments: Option<f32>,
    /// One graph of all samples (`whole`) or one per batch (`batches`) [default: whole]
    ///
    /// `whole` traces every batch into one graph, swept and resolved once, so the image does not
    /// depend on the batching; `batches` sweeps and resolves each batch against the joints so far
    /// (less memory; early batches see noisier joints). A graph that outgrows --memory, and renders
    /// stopped by --time or --target-error or with --gather or --short-segments, go in batches.
    #[arg(long, value_name = "whole|batches", value_parser = parse_graph)]
    graph: Option<bool>,
}

#[derive(clap::Args)]
#[command(next_help_heading = "Memory")]
struct MemoryArgs {
    /// Device memory to stay within, in bytes (suffixes K, M, G) [default: 1G]
    ///
    /// The scene included, at most 7/8 of the device's memory heap. A scene file that instances more
    /// triangles, nodes or image texels than it holds is refused before they are allocated (at
    /// 112 bytes a triangle, 160 textured, 208 normal-mapped). Pipe casting's graph near it merges
    /// each joint's runs across batches and takes smaller last batches; one that outgrows it goes on
    /// in batches, with a note.
    #[arg(long, value_name = "BYTES", value_parser = parse_memory)]
    memory: Option<u64>,
    /// Most triangles a scene may instance [default: what --memory holds]
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    max_triangles: Option<u64>,
}

impl MemoryArgs {
    fn memory(&self) -> u64 {
        self.memory.unwrap_or(DEFAULT_MEMORY)
    }

    fn budget(&self) -> LoadBudget {
        LoadBudget { bytes: self.memory(), max_triangles: self.max_triangles }
    }
}

impl PipeArgs {
    /// The first pipe-casting flag given, if any.
    fn given(&self) -> Option<&'static str> {
        [
            ("--grid", self.grid.is_some()),
            ("--joint-normals", self.joint_normals.is_some()),
            ("--gather", self.gather),
            ("--jitter", self.jitter.is_some()),
            ("--cell-pixels", self.cell_pixels.is_some()),
            ("--cell-growth", self.cell_growth.is_some()),
            ("--camera-samples", self.camera_samples.is_some()),
            ("--short-segments", self.short_segments.is_some()),
            ("--graph", self.graph.is_some()),
        ]
        .iter()
        .find(|(_, given)| *given)
        .map(|(flag, _)| *flag)
    }

    /// The settings these flags give, the defaults for the rest.
    fn settings(&self) -> PipeSettings {
        let d = PipeSettings::default();
        PipeSettings {
            grid: self.grid.unwrap_or(d.grid),
            joint_normals: self.joint_normals.unwrap_or(d.joint_normals),
            gather: self.gather,
            jitter: self.jitter.unwrap_or(d.jitter),
            cell_pixels: self.cell_pixels.map_or(d.cell_pixels, |p| p.0),
            cell_growth: self.cell_growth.unwrap_or(d.cell_growth),
            camera_samples: self.camera_samples.map_or(d.camera_samples, |k| k.0),
            short_segments: self.short_segments.unwrap_or(d.short_segments),
            whole_graph: self.graph.unwrap_or(d.whole_graph),
            initial_slots: None,
        }
    }
}

fn parse_numbered(s: &str) -> Result<(usize, PathBuf), String> {
    let (n, f) = s.split_once('=').ok_or_else(|| format!("'{s}': expected N=FILE"))?;
    let n: usize = n.trim().parse().map_err(|_| format!("'{s}': {n} is not a scene number"))?;
    Ok((n, PathBuf::from(f)))
}

/// The UTC date and time as YYYYMMDD-HHMMSS.
fn timestamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86400) as i64, secs % 86400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let out = a.output.unwrap_or_else(|| PathBuf::from("bench/runs").join(timestamp()));
    let mut c = if a.quick { BenchConfig::quick(out) } else { BenchConfig::full(out) };
    c.suite = a.suite;
    c.scenes = a.scenes;
    if let Some(w) = a.width {
        c.width = w;
        c.height = w;
    }
    if let Some(h) = a.height {
        c.height = h;
    }
    if !a.spp_ladder.is_empty() {
        c.ladder = a.spp_ladder;
    }
    c.repeats = a.repeats.unwrap_or(c.repeats);
    c.reference_spp = a.reference_spp.unwrap_or(c.reference_spp);
    if !a.grid_sweep.is_empty() {
        c.grid_sweep = a.grid_sweep.into_iter().filter(|&g| g != 0).collect();
    }
    c.sweep_spp = a.sweep_spp.unwrap_or(c.sweep_spp);
    c.auto_spp = a.auto_spp.unwrap_or(c.auto_spp);
    c.references = a.references;
    c.reference_files = a.reference_file;
    c.reference_source = a.reference_source.unwrap_or(c.reference_source);
    c.scene_files = a.scene_file;
    c.device = a.device;
    c.quiet = a.quiet;
    c.pipe = a.pipe.settings();
    c.budget = a.memory.budget();
    c.command = std::iter::once("pipecast".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" ");
    let summary = crate::bench::run(&c)?;
    if !c.quiet {
        eprintln!("pipecast: bench results in {} (summary: {})", c.out.display(), summary.display());
    }
    Ok(())
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MethodArg {
    Path,
    Pipe,
    Auto,
}

fn parse_grid(s: &str) -> Result<Grid, String> {
    if s == "vertex" {
        return Ok(Grid::PerVertex);
    }
    if s == "auto" {
        return Ok(Grid::Auto);
    }
    if s == "adaptive" {
        return Ok(Grid::Adaptive);
    }
    match s.parse::<u32>() {
        Ok(n) if (1..=MAX_GRID).contains(&n) => Ok(Grid::Cells(n)),
        _ => Err(format!("expected 1 to {MAX_GRID} cells per axis, `auto`, `adaptive` or `vertex`")),
    }
}

/// `--camera-samples`: a count, or None for `auto`.
#[derive(Clone, Copy)]
struct CameraSamples(Option<u32>);

fn parse_camera_samples(s: &str) -> Result<CameraSamples, String> {
    if s == "auto" {
        return Ok(CameraSamples(None));
    }
    match s.parse::<u32>() {
        Ok(k) if (1..=MAX_CAMERA_SAMPLES).contains(&k) => Ok(CameraSamples(Some(k))),
        _ => Err(format!("expected 1 to {MAX_CAMERA_SAMPLES} camera samples or `auto`")),
    }
}

/// `--cell-pixels`: a number of pixels, or None for `auto`.
#[derive(Clone, Copy)]
struct CellPixels(Option<f32>);

fn parse_cell_pixels(s: &str) -> Result<CellPixels, String> {
    if s == "auto" {
        return Ok(CellPixels(None));
    }
    match number_in(MIN_CELL_PIXELS, MAX_CELL_PIXELS, " pixels")(s) {
        Ok(p) => Ok(CellPixels(Some(p))),
        Err(e) => Err(format!("{e} or `auto`")),
    }
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("'{s}': expected on or off")),
    }
}

/// A window `x0,y0,x1,y1` (`--crop`), its bounds checked against the image later.
fn parse_crop(s: &str) -> Result<Crop, String> {
    let v: Vec<u32> =
        s.split(',').map(|p| p.trim().parse::<u32>()).collect::<Result<_, _>>().map_err(|e| format!("{e}"))?;
    let [x0, y0, x1, y1] = v[..] else {
        return Err(format!("'{s}': expected four pixel numbers X0,Y0,X1,Y1"));
    };
    if x0 >= x1 || y0 >= y1 {
        return Err(format!("'{s}': an empty window: it needs X0 < X1 and Y0 < Y1 (X1 and Y1 exclusive)"));
    }
    Ok(Crop { x0, y0, x1, y1 })
}

/// An even sample number (`--sample-offset`).
fn even(s: &str) -> Result<u32, String> {
    let n: u32 = s.parse().map_err(|e| format!("{e}"))?;
    if n % 2 == 1 {
        return Err(format!("{n} is odd: a piece starts at an even sample, so that its samples pair up into the error estimate's halves as the whole render's do"));
    }
    Ok(n)
}

fn parse_reference_source(s: &str) -> Result<ReferenceSource, String> {
    match s {
        "mitsuba" => Ok(ReferenceSource::Mitsuba),
        "path" => Ok(ReferenceSource::Path),
        _ => Err(format!("'{s}': expected mitsuba or path")),
    }
}

fn parse_graph(s: &str) -> Result<bool, String> {
    match s {
        "whole" => Ok(true),
        "batches" => Ok(false),
        _ => Err(format!("'{s}': expected whole or batches")),
    }
}

fn parse_bytes(s: &str) -> Result<u64, String> {
    let (digits, unit) = match s.trim().to_ascii_uppercase() {
        t if t.ends_with('K') => (t[..t.len() - 1].to_string(), 1u64 << 10),
        t if t.ends_with('M') => (t[..t.len() - 1].to_string(), 1 << 20),
        t if t.ends_with('G') => (t[..t.len() - 1].to_string(), 1 << 30),
        t => (t, 1),
    };
    digits
        .parse::<u64>()
        .ok()
        .and_then(|v| v.checked_mul(unit))
        .ok_or_else(|| format!("'{s}': expected a number of bytes, optionally with K, M or G"))
}

fn parse_memory(s: &str) -> Result<u64, String> {
    match parse_bytes(s)? {
        m if m < MIN_MEMORY => Err(format!("a render needs at least {} MiB", MIN_MEMORY >> 20)),
        m => Ok(m),
    }
}

/// A parser of a number from `lo` to `hi` (clap's own ranges are for
/// integers); NaN is out of every range.
fn number_in<T>(lo: T, hi: T, unit: &'static str) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync
where
    T: std::str::FromStr + PartialOrd + std::fmt::Display + Copy + Send + Sync,
{
    move |s: &str| match s.trim().parse::<T>() {
        Ok(v) if lo <= v && v <= hi => Ok(v),
        _ => Err(format!("expected {lo} to {hi}{unit}")),
    }
}

fn positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("expected a positive number".to_string()),
    }
}

fn parse_rgb(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> =
        s.split(',').map(|x| x.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|e| format!("'{s}': {e}"))?;
    match v[..] {
        [r, g, b] if v.iter().all(|x| x.is_finite() && *x >= 0.0) => Ok(Vec3::new(r, g, b)),
        [_, _, _] => Err(format!("'{s}': components must be finite and non-negative")),
        [x] if x.is_finite() && x >= 0.0 => Ok(Vec3::splat(x)),
        _ => Err(format!("'{s}': expected R,G,B")),
    }
}

/// Runs the command line's command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Devices) => app::devices().map(|s| print!("{s}")),
        Some(Command::Compare { image, reference }) => app::compare(&image, &reference).map(|s| print!("{s}")),
        Some(Command::Render(a)) => render(a),
        Some(Command::Merge { output, pieces }) => crate::piece::merge(&output, &pieces).map(|s| eprintln!("{s}")),
        Some(Command::Bench(a)) => bench(a),
        None => render(RenderArgs::parse_from(["render"])),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let hint =
                if e.downcast_ref::<OverBudget>().is_some() { " (--memory and --max-triangles set it)" } else { "" };
            eprintln!("pipecast: error: {}{hint}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}

impl RenderArgs {
    fn parse_from(args: [&str; 1]) -> RenderArgs {
        #[derive(Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: RenderArgs,
        }
        Wrapper::parse_from(args).args
    }
}

fn render(a: RenderArgs) -> anyhow::Result<()> {
    let method = match (a.method, a.pipe.given()) {
        (MethodArg::Pipe, _) => JobMethod::Fixed(Method::Pipe(a.pipe.settings())),
        (MethodArg::Path, None) => JobMethod::Fixed(Method::Path),
        (MethodArg::Path, Some(flag)) => anyhow::bail!("{flag} applies to pipe casting only: add --method pipe"),
        (MethodArg::Auto, _) if a.time.is_none() && a.target_error.is_none() => anyhow::bail!(
            "--method auto needs --time or --target-error: it chooses the method that reaches the error first or is most accurate in the time"
        ),
        (MethodArg::Auto, _) if a.sample_offset.is_some() || a.total_spp.is_some() || a.crop.is_some() => anyhow::bail!(
            "--sample-offset, --total-spp and --crop render a piece of one render: --method auto may choose another method for each piece, so give --method path or pipe"
        ),
        (MethodArg::Auto, None) => JobMethod::Auto,
        (MethodArg::Auto, Some(flag)) => anyhow::bail!(
            "{flag} applies to pipe casting only, whose settings --method auto chooses: use --method pipe to set them"
        ),
    };
    if a.env.is_none() {
        if let Some(flag) = [("--env-rotate", a.env_rotate.is_some()), ("--env-strength", a.env_strength.is_some())]
            .iter()
            .find(|(_, given)| *given)
            .map(|(f, _)| f)
        {
            anyhow::bail!("{flag} applies to an environment: add --env FILE");
        }
    }
    let job = RenderJob {
        method,
        scene: a.scene,
        camera: a.camera,
        spp: a.spp,
        depth: a.depth,
        width: a.width,
        height: a.height,
        seed: a.seed,
        background: a.background,
        env: a.env,
        env_rotate: a.env_rotate.unwrap_or(0.0),
        env_strength: a.env_strength.unwrap_or(1.0),
        russian_roulette: a.rr,
        batch: a.batch,
        time: a.time,
        target_error: a.target_error,
        exr: a.output,
        png: a.png,
        no_png: a.no_png,
        exposure: a.exposure,
        device: a.device,
        quiet: a.quiet,
        reference: a.reference,
        stats: a.stats,
        progress_image: a.progress_image,
        budget: a.memory.budget(),
        sample_offset: a.sample_offset.unwrap_or(0),
        total_spp: a.total_spp,
        crop: a.crop,
    };
    let summary = app::render(&job)?;
    if !job.quiet {
        eprintln!("{summary}");
    }
    Ok(())
}

/// The command line's reference, `docs/cli.md`: each command's `--help`.
pub fn reference() -> String {
    use clap::CommandFactory;
    let mut cli = Cli::command().term_width(100);
    cli.build();
    let mut out = String::from(
        "# Command-line reference\n\n\
         Every command's `--help`, generated from `src/cli.rs` (a unit test fails when\n\
         this page is out of date; `PIPECAST_WRITE_DOCS=1 cargo test --lib cli` rewrites\n\
         it). The README's quick start shows the common cases.\n",
    );
    let mut section = |title: String, cmd: &mut clap::Command| {
        let help = cmd.render_long_help().to_string();
        let help: Vec<&str> = help.lines().map(str::trim_end).collect();
        out.push_str(&format!("\n## `{title}`\n\n```text\n{}\n```\n", help.join("\n").trim_end()));
    };
    section("pipecast".into(), &mut cli);
    let names: Vec<String> =
        cli.get_subcommands().filter(|c| c.get_name() != "help").map(|c| c.get_name().to_string()).collect();
    for name in names {
        let cmd = cli.find_subcommand_mut(&name).expect("listed above");
        section(format!("pipecast {name}"), cmd);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// The long flags of `pipecast NAME`.
    fn flags(name: &str) -> Vec<String> {
        let cli = Cli::command();
        let cmd = cli.get_subcommands().find(|c| c.get_name() == name).expect("a command");
        let mut flags: Vec<String> =
            cmd.get_arguments().filter_map(|a| a.get_long()).map(|l| format!("--{l}")).collect();
        flags.sort();
        flags
    }

    /// The flags the first column of the README's table under `heading` names.
    fn readme_flags(heading: &str) -> Vec<String> {
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
        let section = readme.split(heading).nth(1).expect("the README's section");
        let table = section.lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|'));
        let mut flags: Vec<String> = table
            .flat_map(|row| {
                let first = row.split('|').nth(1).unwrap_or("").to_string();
                first
                    .split(['`', ',', ' '])
                    .filter(|w| w.len() > 2 && w.starts_with("--") && !w.starts_with("---"))
                    .map(str::to_string)
                    .collect::<Vec<_>>()
            })
            .collect();
        flags.sort();
        flags
    }

    /// Every flag of `render` and `bench` has its line in the README.
    #[test]
    fn the_readme_lists_every_flag() {
        assert_eq!(readme_flags("### `pipecast render`"), flags("render"));
        assert_eq!(readme_flags("### `pipecast bench`"), flags("bench"));
    }

    #[test]
    fn values_parse_as_the_help_says() {
        assert_eq!(parse_bytes("1G"), Ok(1 << 30));
        assert_eq!(parse_bytes("16m"), Ok(16 << 20));
        assert_eq!(parse_bytes("4096"), Ok(4096));
        assert!(parse_bytes("1T").is_err() && parse_bytes("99999999999G").is_err());
        assert_eq!(parse_grid("64"), Ok(Grid::Cells(64)));
        assert_eq!(parse_grid("adaptive"), Ok(Grid::Adaptive));
        assert!(parse_grid("0").is_err() && parse_grid("fine").is_err());
        assert_eq!(parse_rgb("0.5"), Ok(Vec3::splat(0.5)));
        assert_eq!(parse_rgb("1,2,3"), Ok(Vec3::new(1.0, 2.0, 3.0)));
        assert!(parse_rgb("1,-2,3").is_err() && parse_rgb("1,2").is_err() && parse_rgb("nan").is_err());
        assert!(parse_cell_pixels("0").is_err() && parse_cell_pixels("auto").is_ok_and(|c| c.0.is_none()));
        assert_eq!(parse_on_off("on"), Ok(true));
        assert!(parse_on_off("yes").is_err());
        assert_eq!(parse_numbered("3=x.exr"), Ok((3, PathBuf::from("x.exr"))));
    }

    /// The flags' own range checks accept exactly what the settings do:
    /// each bound is accepted (and passes `validate`), and the value past
    /// it is refused by clap, naming the flag.
    #[test]
    fn flag_ranges_are_the_settings_ranges() {
        let parse =
            |extra: &[&str]| Cli::try_parse_from(["pipecast", "render", "--method", "pipe"].iter().chain(extra));
        for (flag, inside, outside) in [
            ("--grid", ["1", "4096"], ["0", "4097"]),
            ("--cell-pixels", ["0.015625", "4096"], ["0.015", "4097"]),
            ("--cell-growth", ["1", "16"], ["0.99", "16.5"]),
            ("--camera-samples", ["1", "64"], ["0", "65"]),
            ("--short-segments", ["0", "64"], ["-0.1", "64.5"]),
            ("--memory", ["16M", "64G"], ["15M", "nan"]),
            ("--spp", ["1", "4096"], ["0", "-1"]),
            ("--depth", ["1", "1024"], ["0", "1025"]),
            ("--time", ["1e-3", "1e9"], ["0", "inf"]),
            ("--sample-offset", ["0", "4294967294"], ["3", "-2"]),
            ("--total-spp", ["1", "4294967295"], ["0", "-1"]),
        ] {
            for v in inside {
                let grid = if flag.starts_with("--cell") { "adaptive" } else { "auto" };
                let extra = if flag == "--grid" { vec![flag, v] } else { vec![flag, v, "--grid", grid] };
                let Some(Command::Render(a)) = parse(&extra).unwrap_or_else(|e| panic!("{flag} {v}: {e}")).command
                else {
                    unreachable!()
                };
                assert!(a.pipe.settings().validate().is_ok(), "{flag} {v}");
            }
            for v in outside {
                let e = parse(&[&format!("{flag}={v}")]).err().unwrap_or_else(|| panic!("{flag} {v} was accepted"));
                assert!(e.to_string().contains(&format!("'{v}' for '{flag}")), "{flag} {v}: {e}");
            }
        }
    }

    /// A pipe-casting flag without `--method pipe` is an error that names it.
    #[test]
    fn pipe_flags_need_pipe_casting() {
        let args = |extra: &[&str]| {
            let cli = Cli::try_parse_from(["pipecast", "render"].iter().chain(extra)).unwrap();
            match cli.command {
                Some(Command::Render(a)) => a,
                _ => unreachable!(),
            }
        };
        assert_eq!(args(&["--grid", "8"]).pipe.given(), Some("--grid"));
        assert_eq!(args(&["--gather"]).pipe.given(), Some("--gather"));
        assert_eq!(args(&[]).pipe.given(), None);
        let a = args(&["--method", "pipe", "--grid", "8", "--memory", "64M"]);
        assert_eq!((a.pipe.settings().grid, a.pipe.settings().joint_normals), (Grid::Cells(8), true));
        assert_eq!(a.memory.budget(), LoadBudget { bytes: 64 << 20, max_triangles: None });
    }

    /// docs/cli.md is the help as it is now.
    #[test]
    fn the_cli_reference_is_current() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/cli.md");
        let now = reference();
        if std::env::var_os("PIPECAST_WRITE_DOCS").is_some() {
            std::fs::write(path, &now).unwrap();
        }
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == now,
            "docs/cli.md differs from the command line's help: run PIPECAST_WRITE_DOCS=1 cargo test --lib cli"
        );
    }
}
