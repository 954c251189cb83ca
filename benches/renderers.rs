//! `cargo bench`: the speed of both methods on the Cornell box target of the
//! developers' guide (256x256, depth 8) and on the mirror-and-glass scene:
//! the path tracer, and pipe casting at the default grid and `--grid auto`.
//! Prints seconds per sample and rays per second for each of `REPEATS`
//! runs, then the median, so run-to-run noise is visible (the kernels are
//! compiled and warmed up first). `PIPECAST_BENCH_SPP` sets the samples per
//! pixel (default 64). Speed only: `pipecast bench` measures speed against
//! error.

use pipecast::app::load_scene;
use pipecast::gpu::{Gpu, GpuOptions};
use pipecast::render::gpu_scene::GpuScene;
use pipecast::render::pipe::{Grid, PipeSettings};
use pipecast::render::{Method, RenderSettings, Renderer};
use std::path::Path;

const REPEATS: usize = 5;

fn main() -> anyhow::Result<()> {
    let spp = std::env::var("PIPECAST_BENCH_SPP").ok().and_then(|v| v.parse().ok()).unwrap_or(64);
    let gpu = Gpu::new(&GpuOptions::default())?;
    println!("device: {} ({})", gpu.info.name, gpu.info.driver);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, file) in [("cornell-box", None), ("mirror-glass", Some(root.join("scenes/mirror-glass.gltf")))] {
        let scene = load_scene(file.as_deref(), None)?;
        let gs = GpuScene::upload(&gpu, &scene)?;
        let settings = RenderSettings { width: 256, height: 256, spp, depth: 8, ..RenderSettings::default() };
        let pipe =
            |grid, camera_samples| Method::Pipe(PipeSettings { grid, camera_samples, ..PipeSettings::default() });
        let methods = [
            ("path", Method::Path),
            ("pipe grid 256", pipe(Grid::Cells(256), Some(1))),
            ("pipe grid auto", pipe(Grid::Auto, Some(1))),
            ("pipe default (grid adaptive, 16 camera samples at depth 8)", Method::Pipe(PipeSettings::default())),
        ];
        for (method, m) in methods {
            let renderer = Renderer::new(&gpu, &gs, m)?;
            let render = |spp: u32| -> anyhow::Result<pipecast::render::RenderStats> {
                Ok(renderer.render(&scene.camera, &RenderSettings { spp, ..settings.clone() }, |_| {})?.1)
            };
            render(1)?;
            let mut per_spp = Vec::new();
            for run in 0..REPEATS {
                let stats = render(spp)?;
                let s = stats.seconds / spp as f64;
                println!(
                    "{name} 256x256 depth 8, {method}, {spp} spp, run {run}: {s:.4} s/spp, {:.2} Mrays/s",
                    stats.rays as f64 / stats.seconds / 1e6
                );
                per_spp.push(s);
            }
            per_spp.sort_by(f64::total_cmp);
            println!(
                "{name}, {method}: median {:.4} s/spp (min {:.4}, max {:.4})",
                per_spp[REPEATS / 2],
                per_spp[0],
                per_spp[REPEATS - 1]
            );
        }
    }
    Ok(())
}
