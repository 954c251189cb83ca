//! The command line: `pipecast render`, `pipecast devices`; with no command
//! it renders the built-in Cornell box.

use clap::{Parser, Subcommand};
use glam::Vec3;
use pipecast::app::{self, RenderJob};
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
    /// Use the N-th perspective camera of the scene (0-based) instead of the first.
    #[arg(long)]
    camera: Option<usize>,
    /// Russian roulette from this segment on (off by default).
    #[arg(long, value_name = "SEGMENT")]
    rr: Option<u32>,
    /// Samples per pixel in one GPU dispatch (default: chosen from the image size).
    #[arg(long)]
    batch: Option<u32>,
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
    let job = RenderJob {
        scene: a.scene,
        camera: a.camera,
        spp: a.spp,
        depth: a.depth,
        width: a.width,
        height: a.height,
        seed: a.seed,
        background: a.background,
        russian_roulette: a.rr,
        batch: a.batch,
        exr: a.output,
        png: a.png,
        no_png: a.no_png,
        exposure: a.exposure,
        device: a.device,
        quiet: a.quiet,
        reference: a.reference,
        stats: a.stats,
    };
    let summary = app::render(&job)?;
    if !job.quiet {
        eprintln!("{summary}");
    }
    Ok(())
}
