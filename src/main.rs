//! The command line: `pipecast render`, `bench`, `compare` and `devices`; with no command
//! it renders the built-in Cornell box.

use clap::{Parser, Subcommand};
use glam::Vec3;
use pipecast::app::{self, JobMethod, RenderJob};
use pipecast::bench::BenchConfig;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::Method;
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
    /// Benchmark pipe casting against path tracing over the scene suite: time against error, as the thesis's Table 6.1.
    Bench(BenchArgs),
    /// Print the error metrics (the thesis's L1/L2, RMSE, relative MSE) of an EXR against a reference EXR.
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
    #[arg(long, default_value_t = 64)]
    spp: u32,
    /// Light depth: the most rays in a path, camera ray included (1 = emitters only, 2 = direct light).
    #[arg(long, default_value_t = 8)]
    depth: u32,
    /// Image width (default: 512, or from --height and the camera's aspect).
    #[arg(long)]
    width: Option<u32>,
    /// Image height (default: from the width and the camera's aspect).
    #[arg(long)]
    height: Option<u32>,
    /// Random seed; the same seed gives the same image.
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Radiance of rays that leave the scene, as R,G,B.
    #[arg(long, default_value = "0,0,0", value_parser = parse_rgb)]
    background: Vec3,
    /// An equirectangular environment image (.exr or .hdr) whose radiance arrives from every direction the scene leaves open, importance-sampled by next-event estimation (instead of --background)
    #[arg(long, value_name = "FILE")]
    env: Option<PathBuf>,
    /// Turn the environment about the up (+y) axis by this many degrees
    #[arg(long, value_name = "DEGREES", allow_hyphen_values = true)]
    env_rotate: Option<f32>,
    /// Scale the environment's radiance by this factor [default: 1]
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    env_strength: Option<f32>,
    /// Use the N-th perspective camera of the scene (0-based) instead of the first.
    #[arg(long)]
    camera: Option<usize>,
    /// Russian roulette from this segment on (off by default).
    #[arg(long, value_name = "SEGMENT")]
    rr: Option<u32>,
    /// Samples per pixel in one GPU dispatch (default: chosen from the image size).
    #[arg(long)]
    batch: Option<u32>,
    /// Stop when the next sample per pixel would not fit in this many seconds of rendering (--spp stays the most taken).
    #[arg(long, value_name = "SECONDS")]
    time: Option<f64>,
    /// Stop when the render's own estimate of its relative MSE is at most this (--spp stays the most taken).
    #[arg(long, value_name = "RELMSE")]
    target_error: Option<f64>,
    /// Rewrite this EXR or PNG with the image so far as the render goes (at most once a second).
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
    /// Print the render's statistics (scene, kernel, dispatches, rays, GPU time, memory).
    #[arg(long)]
    stats: bool,
    /// Measure the render's error against this EXR (same size) and report it.
    #[arg(long, value_name = "EXR")]
    reference: Option<PathBuf>,
    /// Light transport algorithm: `path` (unbiased path tracing, the reference), `pipe` (pipe casting) or `auto` (pilots both, with --time or --target-error, and renders with the one that reaches the error first or is most accurate in the time).
    #[arg(long, value_enum, default_value_t = MethodArg::Path)]
    method: MethodArg,
    /// Pipe casting: joint cells per axis of the scene's bounding cube (1 to 4096; 256: the thesis's grid), `auto` (from the image size, spp and depth), `adaptive` (cells sized by each vertex's footprint) or `vertex` for one joint per path vertex [default: adaptive].
    #[arg(long, value_name = "N|auto|adaptive|vertex", value_parser = parse_grid)]
    grid: Option<Grid>,
    /// Pipe casting with --grid adaptive: the pixels a cell at a camera ray's first vertex spans, or `auto` (from the image size and spp) [default: auto].
    #[arg(long, value_name = "P|auto", value_parser = parse_cell_pixels)]
    cell_pixels: Option<CellPixels>,
    /// Pipe casting with --grid adaptive: the factor cells grow by at each diffuse vertex after the first (1 to 16) [default: 1].
    #[arg(long, value_name = "F")]
    cell_growth: Option<f32>,
    /// Pipe casting: split joints by the normal's dominant axis and sign (`off`: the thesis's position-only cells) [default: on].
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    joint_normals: Option<bool>,
    /// Pipe casting: resolve each pixel from its first vertex's own record and the joints beyond it (a final gather).
    #[arg(long)]
    gather: bool,
    /// Pipe casting: offset each vertex by up to half a cell per axis, from a hash of its path and the seed, before quantising it (jittered cells) [default: off].
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    jitter: Option<bool>,
    /// Pipe casting: camera samples per traced path, each resolved from the joint its ray reaches (K - 1 extra primary rays per path; 1 to 64), or `auto`: 2 x the light depth, at most 16 (1 with --grid vertex) [default: auto].
    #[arg(long, value_name = "K|auto", value_parser = parse_camera_samples)]
    camera_samples: Option<CameraSamples>,
    /// Pipe casting: an edge whose next vertex lies within S cell sides of its own takes its value from the path (the next vertex's own record), not from the joint it reaches (0 to 64; 0: off) [default: 0].
    #[arg(long, value_name = "S")]
    short_segments: Option<f32>,
    /// Pipe casting: device memory to stay within, in bytes (suffixes K, M, G) [default: 1G].
    #[arg(long, value_name = "BYTES", value_parser = parse_bytes)]
    memory: Option<u64>,
    /// Pipe casting: `whole` traces every batch into one graph, swept and resolved once (no batch sees other joint values than the rest); `batches` sweeps and resolves each batch on its own against the joints so far (less memory; early batches see noisier joints). A graph that outgrows --memory goes on in batches [default: whole].
    #[arg(long, value_name = "whole|batches", value_parser = parse_graph)]
    graph: Option<bool>,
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
    /// Grid resolutions of the fixed-time sweep [default: 4,8,...,512; 4,16 with --quick]; 0 skips it.
    #[arg(long, value_delimiter = ',')]
    grid_sweep: Vec<u32>,
    /// The sweep's time budget: path tracing's time for this many spp [default: 16; 2 with --quick].
    #[arg(long)]
    sweep_spp: Option<u32>,
    /// `--method auto`'s target on each scene: path tracing's measured relative MSE at this spp of the ladder (mean over repeats); 0 skips it [default: 256; 4 with --quick].
    #[arg(long, value_name = "SPP")]
    auto_spp: Option<u32>,
    /// Output folder [default: bench/runs/<date>-<time>].
    #[arg(short = 'o', long = "output")]
    output: Option<PathBuf>,
    /// Where path-traced references are kept and reused.
    #[arg(long, default_value = "bench/references")]
    references: PathBuf,
    /// Use this EXR as scene N's reference: N=FILE (repeatable).
    #[arg(long, value_parser = parse_numbered)]
    reference_file: Vec<(usize, PathBuf)>,
    /// Render this glTF instead of suite scene N (e.g. the real Stanford dragon for 9): N=FILE (repeatable).
    #[arg(long, value_parser = parse_numbered)]
    scene_file: Vec<(usize, PathBuf)>,
    /// Pipe casting's grid on the ladder: cells per axis, `auto` or `adaptive` [default: adaptive].
    #[arg(long, value_name = "N|auto|adaptive", value_parser = parse_grid)]
    pipe_grid: Option<Grid>,
    /// Pipe casting's first-vertex cell size with `--pipe-grid adaptive` (as `render --cell-pixels`) [default: auto].
    #[arg(long, value_name = "P|auto", value_parser = parse_cell_pixels)]
    pipe_cell_pixels: Option<CellPixels>,
    /// Pipe casting's cell growth per diffuse vertex with `--pipe-grid adaptive` (as `render --cell-growth`) [default: 1].
    #[arg(long, value_name = "F")]
    pipe_cell_growth: Option<f32>,
    /// Pipe casting's jittered cells (as `render --jitter`) [default: off].
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    pipe_jitter: Option<bool>,
    /// Pipe casting's final gather (as `render --gather`) [default: off].
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    pipe_gather: Option<bool>,
    /// Pipe casting's camera samples per path (as `render --camera-samples`) [default: auto].
    #[arg(long, value_name = "K|auto", value_parser = parse_camera_samples)]
    pipe_camera_samples: Option<CameraSamples>,
    /// Pipe casting's short segments (as `render --short-segments`) [default: 0].
    #[arg(long, value_name = "S")]
    pipe_short_segments: Option<f32>,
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
    c.scene_files = a.scene_file;
    c.device = a.device;
    c.quiet = a.quiet;
    if let Some(g) = a.pipe_grid {
        if g == Grid::PerVertex {
            anyhow::bail!("--pipe-grid vertex shares nothing: it is the path tracer, timed twice");
        }
        c.pipe_grid = g;
    }
    c.pipe_jitter = a.pipe_jitter.unwrap_or(c.pipe_jitter);
    c.pipe_cell_pixels = a.pipe_cell_pixels.map_or(c.pipe_cell_pixels, |p| p.0);
    c.pipe_cell_growth = a.pipe_cell_growth.unwrap_or(c.pipe_cell_growth);
    c.pipe_camera_samples = a.pipe_camera_samples.map_or(c.pipe_camera_samples, |k| k.0);
    c.pipe_short_segments = a.pipe_short_segments.unwrap_or(c.pipe_short_segments);
    c.pipe_gather = a.pipe_gather.unwrap_or(c.pipe_gather);
    c.command = std::iter::once("pipecast".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" ");
    let summary = pipecast::bench::run(&c)?;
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
        Ok(n) if n > 0 => Ok(Grid::Cells(n)),
        _ => Err(format!("'{s}': expected a number of cells per axis (at least 1), `auto`, `adaptive` or `vertex`")),
    }
}

/// `--camera-samples`: a count, or None for `auto`.
#[derive(Clone, Copy)]
struct CameraSamples(Option<u32>);

fn parse_camera_samples(s: &str) -> Result<CameraSamples, String> {
    if s == "auto" {
        return Ok(CameraSamples(None));
    }
    s.parse::<u32>()
        .map(|k| CameraSamples(Some(k)))
        .map_err(|_| format!("'{s}': expected a number of camera samples or `auto`"))
}

/// `--cell-pixels`: a number of pixels, or None for `auto`.
#[derive(Clone, Copy)]
struct CellPixels(Option<f32>);

fn parse_cell_pixels(s: &str) -> Result<CellPixels, String> {
    if s == "auto" {
        return Ok(CellPixels(None));
    }
    match s.parse::<f32>() {
        Ok(p) if p.is_finite() && p > 0.0 => Ok(CellPixels(Some(p))),
        _ => Err(format!("'{s}': expected a positive number of pixels or `auto`")),
    }
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("'{s}': expected on or off")),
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Devices) => app::devices().map(|s| print!("{s}")),
        Some(Command::Compare { image, reference }) => app::compare(&image, &reference).map(|s| print!("{s}")),
        Some(Command::Render(a)) => render(a),
        Some(Command::Bench(a)) => bench(a),
        None => render(RenderArgs::parse_from(["render"])),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pipecast: error: {}", format!("{e:#}").replace('\n', " "));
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
    let pipe_only = [
        ("--grid", a.grid.is_some()),
        ("--joint-normals", a.joint_normals.is_some()),
        ("--gather", a.gather),
        ("--jitter", a.jitter.is_some()),
        ("--cell-pixels", a.cell_pixels.is_some()),
        ("--cell-growth", a.cell_growth.is_some()),
        ("--camera-samples", a.camera_samples.is_some()),
        ("--short-segments", a.short_segments.is_some()),
        ("--memory", a.memory.is_some()),
        ("--graph", a.graph.is_some()),
    ];
    let pipe_flag = pipe_only.iter().find(|(_, given)| *given).map(|(flag, _)| flag);
    let method = match a.method {
        MethodArg::Pipe => {
            let d = PipeSettings::default();
            JobMethod::Fixed(Method::Pipe(PipeSettings {
                grid: a.grid.unwrap_or(d.grid),
                joint_normals: a.joint_normals.unwrap_or(d.joint_normals),
                gather: a.gather,
                jitter: a.jitter.unwrap_or(d.jitter),
                cell_pixels: a.cell_pixels.map_or(d.cell_pixels, |p| p.0),
                cell_growth: a.cell_growth.unwrap_or(d.cell_growth),
                camera_samples: a.camera_samples.map_or(d.camera_samples, |k| k.0),
                short_segments: a.short_segments.unwrap_or(d.short_segments),
                whole_graph: a.graph.unwrap_or(d.whole_graph),
                memory: a.memory.unwrap_or(d.memory),
                initial_slots: None,
            }))
        }
        MethodArg::Path => match pipe_flag {
            Some(flag) => anyhow::bail!("{flag} applies to pipe casting only: add --method pipe"),
            None => JobMethod::Fixed(Method::Path),
        },
        MethodArg::Auto => match pipe_flag {
            Some(flag) => anyhow::bail!(
                "{flag} applies to pipe casting only, whose settings --method auto chooses: use --method pipe to set them"
            ),
            None => JobMethod::Auto,
        },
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
    };
    let summary = app::render(&job)?;
    if !job.quiet {
        eprintln!("{summary}");
    }
    Ok(())
}
