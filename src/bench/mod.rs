//! `pipecast bench`: both methods over a scene suite and a ladder of sample
//! counts, every point timed and measured against a converged reference,
//! repeated with different seeds; then the thesis's equal-error time ratio
//! (`analysis`) and the outputs (`report`).

pub mod analysis;
pub mod report;

use crate::gpu::{Gpu, GpuOptions};
use crate::image::{flip, read_exr, write_exr, Errors, Image};
use crate::render::contract::MAX_GRID;
use crate::render::gpu_scene::GpuScene;
use crate::render::pipe::{Grid, PipeSettings};
use crate::render::{auto, Method, RenderSettings, RenderStats, Renderer};
use crate::scene::budget::LoadBudget;
use crate::scene::{load, Scene};
use anyhow::{anyhow, bail, Context as _, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything `pipecast bench` takes.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// The suite manifest (scenes/suite/suite.json).
    pub suite: PathBuf,
    /// 1-based scene numbers to run; all when empty.
    pub scenes: Vec<usize>,
    pub width: u32,
    pub height: u32,
    pub ladder: Vec<u32>,
    pub repeats: u32,
    pub reference_spp: u32,
    /// Grid resolutions of the sweep, at the time path tracing takes for
    /// `sweep_spp` samples per pixel; empty skips the sweep.
    pub grid_sweep: Vec<u32>,
    pub sweep_spp: u32,
    /// `--method auto`'s target error on each scene: path tracing's
    /// measured relative MSE at this ladder spp; 0 skips it.
    pub auto_spp: u32,
    pub out: PathBuf,
    pub references: PathBuf,
    /// (scene number, EXR) references given by the user.
    pub reference_files: Vec<(usize, PathBuf)>,
    /// (scene number, glTF) replacements for suite scenes.
    pub scene_files: Vec<(usize, PathBuf)>,
    pub device: Option<String>,
    pub quiet: bool,
    /// Pipe casting's settings on the ladder (the sweep changes the grid).
    pub pipe: PipeSettings,
    /// The device memory each render stays within, and the scenes' share.
    pub budget: LoadBudget,
    /// Whose converged images the errors are measured against.
    pub reference_source: ReferenceSource,
    /// The command line, recorded in the outputs.
    pub command: String,
}

impl BenchConfig {
    /// The defaults of the full run.
    pub fn full(out: PathBuf) -> BenchConfig {
        BenchConfig {
            suite: PathBuf::from("scenes/suite/suite.json"),
            scenes: Vec::new(),
            width: 128,
            height: 128,
            ladder: (0..9).map(|k| 1 << k).collect(),
            repeats: 3,
            reference_spp: 4096,
            grid_sweep: vec![4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096],
            sweep_spp: 16,
            auto_spp: 256,
            out,
            references: PathBuf::from("bench/references"),
            reference_files: Vec::new(),
            scene_files: Vec::new(),
            device: None,
            quiet: false,
            pipe: PipeSettings::default(),
            budget: LoadBudget::default(),
            reference_source: ReferenceSource::Mitsuba,
            command: String::new(),
        }
    }

    /// `--quick`: the whole pipeline on tiny images with a short ladder.
    pub fn quick(out: PathBuf) -> BenchConfig {
        BenchConfig {
            width: 16,
            height: 16,
            ladder: vec![1, 2, 4],
            repeats: 2,
            reference_spp: 64,
            grid_sweep: vec![4, 16],
            sweep_spp: 2,
            auto_spp: 4,
            ..BenchConfig::full(out)
        }
    }

    /// Pipe casting's settings on the ladder (`grid` = `pipe.grid`) or at
    /// one grid of the sweep (where the adaptive grid's cell settings drop).
    pub fn pipe_settings(&self, grid: Grid) -> PipeSettings {
        let adaptive = grid == Grid::Adaptive;
        PipeSettings {
            grid,
            cell_pixels: if adaptive { self.pipe.cell_pixels } else { None },
            cell_growth: if adaptive { self.pipe.cell_growth } else { 1.0 },
            ..self.pipe.clone()
        }
    }

    fn validate(&self) -> Result<()> {
        if self.ladder.is_empty() || self.ladder.contains(&0) {
            bail!("--spp-ladder needs sample counts of at least 1");
        }
        if self.ladder.windows(2).any(|w| w[0] >= w[1]) {
            bail!("--spp-ladder must increase");
        }
        if self.repeats == 0 {
            bail!("--repeats must be at least 1");
        }
        if self.reference_spp == 0 || self.sweep_spp == 0 {
            bail!("--reference-spp and --sweep-spp must be at least 1");
        }
        if self.auto_spp > 0 && !self.ladder.contains(&self.auto_spp) {
            bail!(
                "--auto-spp {} is not on the ladder {:?}: the target is path tracing's error there",
                self.auto_spp,
                self.ladder
            );
        }
        if let Some(g) = self.grid_sweep.iter().find(|&&g| g == 0 || g > MAX_GRID) {
            bail!("--grid-sweep {g}: grids run from 1 to {MAX_GRID} cells per axis");
        }
        if self.pipe.grid == Grid::PerVertex {
            bail!("--grid vertex shares nothing: it is the path tracer, timed twice");
        }
        self.pipe.validate()?;
        Ok(())
    }
}

/// One scene of the suite manifest: a glTF file, its light depth and
/// preview exposure, what it stands for, and optionally an environment
/// (an `--env` image, relative to the manifest, turned by `env_rotate`
/// degrees as `--env-rotate` does).
#[derive(Clone, Debug, Deserialize, Serialize)]
pub struct SuiteScene {
    pub file: PathBuf,
    pub depth: u32,
    pub exposure: f32,
    pub thesis: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env: Option<PathBuf>,
    #[serde(default)]
    pub env_rotate: f32,
}

#[derive(Deserialize)]
struct Manifest {
    scenes: Vec<SuiteScene>,
}

pub fn read_suite(path: &Path) -> Result<Vec<SuiteScene>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the suite {}", path.display()))?;
    let m: Manifest =
        serde_json::from_str(&text).map_err(|e| anyhow!("{}: not a suite manifest: {e}", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    Ok(m.scenes
        .into_iter()
        .map(|s| SuiteScene { file: base.join(&s.file), env: s.env.as_ref().map(|e| base.join(e)), ..s })
        .collect())
}

/// The errors of one image against its reference: the thesis's four and
/// the normalised two (`Errors`), plus mean FLIP.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Metrics {
    #[serde(flatten)]
    pub pixel: Errors,
    pub flip: f64,
}

impl Metrics {
    pub const NAMES: [&'static str; 7] = ["l1_gray", "l2_gray", "l1_rgb", "l2_rgb", "rmse", "rel_mse", "flip"];

    fn measure(image: &Image, reference: &Image, exposure: f32) -> Result<Metrics> {
        Ok(Metrics { pixel: Errors::between(image, reference)?, flip: flip(image, reference, exposure)? })
    }

    pub fn get(&self, name: &str) -> f64 {
        self.pixel.named().iter().find(|(n, _)| *n == name).map_or(self.flip, |(_, v)| *v)
    }
}

/// One timed render.
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    pub scene: usize,
    pub method: &'static str,
    /// Pipe casting's grid (None for path tracing).
    pub grid: Option<u32>,
    pub spp: u32,
    pub repeat: u32,
    pub seed: u32,
    /// True for the grid sweep's points, false for the ladder's.
    pub sweep: bool,
    pub seconds: f64,
    pub gpu_seconds: f64,
    pub gpu_trace: f64,
    pub gpu_sort: f64,
    pub gpu_sweep: f64,
    pub gpu_resolve: f64,
    pub rays: u64,
    pub peak_memory: u64,
    /// Pipe casting's batches (None for path tracing): each batch reads the
    /// joint values known when it runs, so they change the image.
    pub batches: Option<u32>,
    pub errors: Metrics,
    /// The render's own estimate of its relative MSE, and its squared-bias
    /// part (None below 2 spp).
    pub estimated_rel_mse: Option<f64>,
    pub estimated_rel_mse_bias: Option<f64>,
}

/// What a scene's run produced.
#[derive(Clone, Debug, Serialize)]
pub struct SceneRun {
    pub number: usize,
    pub name: String,
    pub file: PathBuf,
    pub thesis: String,
    pub depth: u32,
    pub exposure: f32,
    pub triangles: usize,
    pub reference: PathBuf,
    pub reference_command: String,
    /// Who made the reference ("mitsuba", "path" or "file") and with how
    /// many samples per pixel (0: not known).
    pub reference_source: String,
    pub reference_spp: u32,
    pub points: Vec<Point>,
    /// The time budget of the grid sweep (path tracing at sweep_spp).
    pub sweep_seconds: Option<f64>,
    /// `--method auto` at path tracing's error at `auto_spp` (None: skipped).
    pub auto: Option<AutoRun>,
}

/// One `--method auto` render with a target error (seed 1), pilots
/// included, for the comparison with the best fixed choice in hindsight.
#[derive(Clone, Debug, Serialize)]
pub struct AutoRun {
    /// The target relative MSE: path tracing's measured at `target_spp`.
    pub target: f64,
    pub target_spp: u32,
    /// `--spp`: the most samples the render may take.
    pub spp_limit: u32,
    /// The candidate chosen, the pipe-casting race abandoned for the path
    /// tracer (if any), the pilots' time, and every candidate's pilot.
    pub choice: String,
    pub abandoned: Option<String>,
    pub pilot_seconds: f64,
    pub pilots: Vec<String>,
    /// Pilots, race and the final render together.
    pub seconds: f64,
    pub spp: u32,
    pub stopped_by: &'static str,
    pub errors: Metrics,
    pub estimated_rel_mse: Option<f64>,
    /// Each fixed method with the same `--target-error` (pipe casting at
    /// the ladder's settings): what a user who picked it would have got.
    pub fixed: Vec<FixedRun>,
}

/// A fixed method's render with the auto run's target error.
#[derive(Clone, Debug, Serialize)]
pub struct FixedRun {
    pub method: &'static str,
    pub seconds: f64,
    pub spp: u32,
    pub stopped_by: &'static str,
    pub rel_mse: f64,
}

/// Runs the benchmark and writes its outputs; returns the summary's path.
pub fn run(config: &BenchConfig) -> Result<PathBuf> {
    config.validate()?;
    let suite = read_suite(&config.suite)?;
    let numbers: Vec<usize> =
        if config.scenes.is_empty() { (1..=suite.len()).collect() } else { config.scenes.clone() };
    if let Some(n) = numbers.iter().find(|&&n| n == 0 || n > suite.len()) {
        bail!("--scenes {n}: the suite {} has scenes 1 to {}", config.suite.display(), suite.len());
    }
    for (n, _) in config.scene_files.iter().chain(&config.reference_files) {
        if !numbers.contains(n) {
            bail!("scene {n} is given a file but is not among the scenes to run");
        }
    }
    std::fs::create_dir_all(&config.out).with_context(|| format!("cannot create {}", config.out.display()))?;
    let validation = crate::app::validation_requested();
    let gpu = Gpu::new(&GpuOptions { device: config.device.clone(), validation, staged: false })?;
    let renders_per_scene = 2 * config.ladder.len() as u64 * config.repeats as u64
        + config.grid_sweep.len() as u64 * config.ladder.len() as u64 / 2
        + 1
        + 3 * (config.auto_spp > 0) as u64;
    let bar = if config.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(renders_per_scene * numbers.len() as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} renders  {msg}  ETA {eta}")
            .expect("static template"),
    );
    let mut runs = Vec::new();
    for &n in &numbers {
        let entry = &suite[n - 1];
        let file = config.scene_files.iter().find(|(k, _)| *k == n).map_or(entry.file.clone(), |(_, f)| f.clone());
        let run = run_scene(&gpu, config, n, entry, &file, &bar)?;
        if gpu.validation_errors() > 0 {
            bail!("Vulkan validation reported {} error(s) in scene {n}", gpu.validation_errors());
        }
        runs.push(run);
        // Written after every scene, so that a long run leaves its results so far.
        report::write(config, &gpu.info.name, &runs)?;
    }
    bar.finish_and_clear();
    Ok(config.out.join("summary.md"))
}

fn settings(config: &BenchConfig, depth: u32, spp: u32, seed: u32) -> RenderSettings {
    RenderSettings {
        width: config.width,
        height: config.height,
        spp,
        depth,
        seed,
        background: Vec3::ZERO,
        russian_roulette: None,
        batch: None,
        time: None,
        target_error: None,
        memory: config.budget.bytes,
        ..RenderSettings::default()
    }
}

/// Seed of the reference renders, apart from the ladder's seeds 1, 2, ...
const REFERENCE_SEED: u32 = 0x5eed_0000;

/// One suite scene's measurements: the reference, the ladder of both
/// methods, `--method auto` at a target, and the grid sweep at fixed time.
fn run_scene(
    gpu: &Gpu,
    config: &BenchConfig,
    number: usize,
    entry: &SuiteScene,
    file: &Path,
    bar: &indicatif::ProgressBar,
) -> Result<SceneRun> {
    let name = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    bar.set_message(format!("{number} {name}"));
    let (scene, env_bytes) = load_suite_scene(entry, file, &config.budget)?;
    let gpu_scene = GpuScene::upload(gpu, &scene)?;
    let tracer = Renderer::new(gpu, &gpu_scene, Method::Path)?;
    let mut caster = Renderer::new(gpu, &gpu_scene, Method::Pipe(config.pipe_settings(config.pipe.grid)))?;
    let command = reference_command(config, entry, file);
    let made = |spp| tracer.render(&scene.camera, &settings(config, entry.depth, spp, REFERENCE_SEED), |_| {});
    let (reference_path, reference, command) =
        reference_image(config, (number, &name, entry, file), (&command, &env_bytes), bar, made, gpu)?;
    bar.inc(1);
    bar.set_message(format!("{number} {name}"));
    let scene_bench = SceneBench { config, number, entry, camera: &scene.camera, reference: &reference };
    // Warm up both pipelines (lavapipe compiles further at a kernel's first
    // dispatch), so that no timed point pays for it.
    scene_bench.render(&tracer, 1, 0)?;
    scene_bench.render(&caster, 1, 0)?;
    let mut points = scene_bench.ladder(&tracer, &caster, bar)?;
    let auto = if config.auto_spp > 0 {
        bar.set_message(format!("{number} {name}: --method auto"));
        let run = scene_bench.auto(&tracer, &mut caster, &points)?;
        bar.inc(3);
        bar.set_message(format!("{number} {name}"));
        Some(run)
    } else {
        None
    };
    let sweep_seconds = scene_bench.grid_sweep(&tracer, &mut caster, &mut points, bar)?;
    Ok(SceneRun {
        number,
        name,
        file: file.to_path_buf(),
        thesis: entry.thesis.clone(),
        depth: entry.depth,
        exposure: entry.exposure,
        triangles: gpu_scene.triangles,
        reference_source: reference_source(config, &reference_path).into(),
        reference_spp: command_spp(&command),
        reference: reference_path,
        reference_command: command,
        points,
        sweep_seconds,
        auto,
    })
}

/// A suite scene and the bytes of its environment (empty without one).
pub fn load_suite_scene(entry: &SuiteScene, file: &Path, budget: &LoadBudget) -> Result<(Scene, Vec<u8>)> {
    let mut scene: Scene = load::load_file_within(file, None, budget)?;
    let mut env_bytes = Vec::new();
    if let Some(env) = &entry.env {
        let image = crate::app::read_environment(env, budget)?;
        scene.environment =
            Some(crate::scene::Environment { image, rotation: entry.env_rotate.to_radians(), strength: 1.0 });
        env_bytes = std::fs::read(env).with_context(|| format!("cannot read {}", env.display()))?;
    }
    Ok((scene, env_bytes))
}

/// The command that renders a scene's path-traced reference.
fn reference_command(config: &BenchConfig, entry: &SuiteScene, file: &Path) -> String {
    let mut command = format!(
        "pipecast render {} --width {} --height {} --spp {} --depth {} --seed {} --method path",
        file.display(),
        config.width,
        config.height,
        config.reference_spp,
        entry.depth,
        REFERENCE_SEED
    );
    if let Some(env) = &entry.env {
        command += &format!(" --env {} --env-rotate {}", env.display(), entry.env_rotate);
    }
    command
}

/// Where the committed references another renderer made are kept:
/// `tests/data/MANIFEST/NN-NAME-WxH.exr`, named by the suite manifest's
/// file stem (`scenes/suite/suite.json`: `tests/data/suite`;
/// `bench/heldout.json`: `tests/data/heldout`), with the command that made
/// each beside it (`.txt`).
pub fn mitsuba_references(suite: &Path) -> PathBuf {
    let stem = suite.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Path::new("tests/data").join(stem)
}

/// Whose converged images the errors are measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceSource {
    /// Mitsuba 3's, where one of the scene at the bench's size is
    /// committed (`MITSUBA_REFERENCES`); the path tracer's for the rest.
    Mitsuba,
    /// The path tracer's, at `reference_spp`.
    Path,
}

/// Who made the reference at `path`.
fn reference_source(config: &BenchConfig, path: &Path) -> &'static str {
    if path.starts_with(mitsuba_references(&config.suite)) {
        "mitsuba"
    } else if path.starts_with(&config.references) {
        "path"
    } else {
        "file"
    }
}

/// The samples per pixel a reference's command asks for (`--spp N`), 0
/// where it gives none.
fn command_spp(command: &str) -> u32 {
    let words: Vec<&str> = command.split_whitespace().collect();
    words.windows(2).find(|w| w[0] == "--spp").and_then(|w| w[1].parse().ok()).unwrap_or(0)
}

/// A suite scene's name with its number (two entries may share a file):
/// `NN-NAME`, as the suite's own files are named.
fn numbered(number: usize, name: &str) -> String {
    let prefix = format!("{number:02}-");
    if name.starts_with(&prefix) {
        name.to_string()
    } else {
        format!("{prefix}{name}")
    }
}

/// The committed Mitsuba reference of scene `number` at the bench's size,
/// with its command, if there is one.
fn mitsuba_reference(config: &BenchConfig, number: usize, name: &str) -> Result<Option<(PathBuf, Image, String)>> {
    let stem = numbered(number, name);
    let path = mitsuba_references(&config.suite).join(format!("{stem}-{}x{}.exr", config.width, config.height));
    if !path.exists() {
        return Ok(None);
    }
    let command = std::fs::read_to_string(path.with_extension("txt"))
        .with_context(|| format!("{}: the command that made it is missing", path.display()))?;
    Ok(Some((path.clone(), read_exr(&path)?, command.trim().to_string())))
}

/// The scene's reference and the command that made it: the user's
/// (`--reference-file`), Mitsuba's where committed (`--reference-source
/// mitsuba`), or a converged path-traced image (`made`), reused from
/// `config.references` while the scene file, the settings and the
/// renderer's sources that made it are unchanged.
fn reference_image(
    config: &BenchConfig,
    (number, name, entry, file): (usize, &str, &SuiteScene, &Path),
    (command, env_bytes): (&str, &[u8]),
    bar: &indicatif::ProgressBar,
    made: impl Fn(u32) -> Result<(Image, RenderStats)>,
    gpu: &Gpu,
) -> Result<(PathBuf, Image, String)> {
    if let Some((_, exr)) = config.reference_files.iter().find(|(k, _)| *k == number) {
        let r = read_exr(exr)?;
        if (r.width, r.height) != (config.width, config.height) {
            bail!(
                "--reference-file {}: it is {}x{}, the bench renders {}x{}",
                exr.display(),
                r.width,
                r.height,
                config.width,
                config.height
            );
        }
        return Ok((exr.clone(), r, format!("--reference-file {}", exr.display())));
    }
    if config.reference_source == ReferenceSource::Mitsuba {
        if let Some(found) = mitsuba_reference(config, number, name)? {
            return Ok(found);
        }
    }
    // The environment's bytes only where there is one, so that the other
    // scenes' cached references keep their names.
    let bytes = std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
    let mut parts: Vec<&[u8]> = vec![&bytes, command.as_bytes(), crate::build::SOURCE_HASH.as_bytes()];
    if entry.env.is_some() {
        parts.insert(1, env_bytes);
    }
    let key = crate::fingerprint(&parts);
    let name = numbered(number, name);
    let path = config.references.join(format!("{name}-{:016x}.exr", key));
    if let Ok(r) = read_exr(&path) {
        return Ok((path, r, command.to_string()));
    }
    std::fs::create_dir_all(&config.references)
        .with_context(|| format!("cannot create {}", config.references.display()))?;
    bar.set_message(format!("{number} {name}: reference, {} spp", config.reference_spp));
    let (image, stats) = made(config.reference_spp)?;
    let meta = vec![
        ("command".to_string(), command.to_string()),
        ("render_seconds".into(), format!("{:.3}", stats.seconds)),
        ("device".into(), gpu.info.name.clone()),
    ];
    write_exr(&path, &image, &meta)?;
    std::fs::write(path.with_extension("txt"), format!("{command}\n"))?;
    remove_stale_references(&config.references, &name, &path);
    Ok((path, image, command.to_string()))
}

/// Removes the scene's references that older sources or settings made:
/// `NAME-KEY.exr` (and its `.txt`) for every KEY but `kept`'s.
fn remove_stale_references(dir: &Path, name: &str, kept: &Path) {
    let stale = |p: &Path| {
        let file = p.file_name().and_then(|f| f.to_str()).unwrap_or("");
        let key = file.strip_prefix(name).and_then(|r| r.strip_prefix('-')).and_then(|r| r.strip_suffix(".exr"));
        key.is_some_and(|k| k.len() == 16 && k.bytes().all(|b| b.is_ascii_hexdigit())) && p != kept
    };
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = entry.path();
        if stale(&p) {
            let _ = std::fs::remove_file(p.with_extension("txt"));
            let _ = std::fs::remove_file(&p);
        }
    }
}

/// What every measurement of one scene shares.
struct SceneBench<'a> {
    config: &'a BenchConfig,
    number: usize,
    entry: &'a SuiteScene,
    camera: &'a crate::scene::Camera,
    reference: &'a Image,
}

impl SceneBench<'_> {
    fn render(&self, r: &Renderer, spp: u32, seed: u32) -> Result<(Image, RenderStats)> {
        r.render(self.camera, &settings(self.config, self.entry.depth, spp, seed), |_| {})
    }

    /// A render's point: its times, rays, memory and errors.
    fn measure(
        &self,
        method: &'static str,
        (spp, repeat): (u32, u32),
        sweep: bool,
        out: (Image, RenderStats),
    ) -> Result<Point> {
        let (image, stats) = out;
        let (grid, batches) = (stats.pipe().map(|p| p.grid), stats.pipe().map(|p| p.batches));
        Ok(Point {
            scene: self.number,
            method,
            grid,
            spp,
            repeat,
            seed: repeat + 1,
            sweep,
            seconds: stats.seconds,
            gpu_seconds: stats.gpu_seconds,
            gpu_trace: stats.passes.get("trace"),
            gpu_sort: stats.passes.get("sort") + stats.passes.get("grow"),
            gpu_sweep: stats.passes.get("sweep"),
            gpu_resolve: stats.passes.get("resolve"),
            rays: stats.rays,
            peak_memory: stats.peak_memory,
            batches,
            errors: Metrics::measure(&image, self.reference, self.entry.exposure)?,
            estimated_rel_mse: stats.estimate.map(|e| e.rel_mse()),
            estimated_rel_mse_bias: stats.estimate.map(|e| e.rel_mse_bias),
        })
    }

    /// Both methods at every spp of the ladder, each repeated with seeds 1, 2, ...
    fn ladder(&self, tracer: &Renderer, caster: &Renderer, bar: &indicatif::ProgressBar) -> Result<Vec<Point>> {
        let mut points = Vec::new();
        for &spp in &self.config.ladder {
            for repeat in 0..self.config.repeats {
                let seed = repeat + 1;
                points.push(self.measure("path", (spp, repeat), false, self.render(tracer, spp, seed)?)?);
                bar.inc(1);
                points.push(self.measure("pipe", (spp, repeat), false, self.render(caster, spp, seed)?)?);
                bar.inc(1);
            }
        }
        Ok(points)
    }

    /// `--method auto` at path tracing's measured relative MSE at
    /// `auto_spp`, against both fixed methods given the same target.
    fn auto<'r>(&self, tracer: &Renderer<'r>, caster: &mut Renderer<'r>, points: &[Point]) -> Result<AutoRun> {
        let config = self.config;
        let at: Vec<f64> = points
            .iter()
            .filter(|p| p.method == "path" && p.spp == config.auto_spp)
            .map(|p| p.errors.pixel.rel_mse)
            .collect();
        let target = at.iter().sum::<f64>() / at.len() as f64;
        // Room above the ladder's top, where the target may lie.
        let spp_limit = 2 * config.ladder.iter().copied().max().unwrap_or(0).max(auto::MIN_SPP);
        let s = RenderSettings { target_error: Some(target), ..settings(config, self.entry.depth, spp_limit, 1) };
        let choice = auto::pilot(tracer, caster, self.camera, &s)?;
        let outcome = auto::render(tracer, caster, self.camera, &choice, |_| {})?;
        let (image, stats) = (&outcome.image, &outcome.stats);
        caster.set_method(Method::Pipe(config.pipe_settings(config.pipe.grid)))?;
        let mut fixed = Vec::new();
        for (method, renderer) in [("path", tracer), ("pipe", &*caster)] {
            let (image, stats) = renderer.render(self.camera, &s, |_| {})?;
            let rel_mse = Errors::between(&image, self.reference)?.rel_mse;
            fixed.push(FixedRun {
                method,
                seconds: stats.seconds,
                spp: stats.spp,
                stopped_by: stats.stopped.name(),
                rel_mse,
            });
        }
        Ok(AutoRun {
            target,
            target_spp: config.auto_spp,
            spp_limit,
            choice: choice.pilots[choice.chosen].candidate.label.clone(),
            abandoned: outcome.abandoned.as_ref().map(|a| a.describe()),
            pilot_seconds: choice.pilot_seconds,
            pilots: choice.pilots.iter().map(|p| format!("{}: {}", p.candidate.label, p.summary())).collect(),
            seconds: choice.pilot_seconds + outcome.race_seconds() + stats.seconds,
            spp: stats.spp,
            stopped_by: stats.stopped.name(),
            errors: Metrics::measure(image, self.reference, self.entry.exposure)?,
            estimated_rel_mse: stats.estimate.map(|e| e.rel_mse()),
            fixed,
        })
    }

    /// The grid sweep at fixed time: each grid up the ladder until it has
    /// used path tracing's time for sweep_spp (one seed); returns that time.
    fn grid_sweep<'r>(
        &self,
        tracer: &Renderer<'r>,
        caster: &mut Renderer<'r>,
        points: &mut Vec<Point>,
        bar: &indicatif::ProgressBar,
    ) -> Result<Option<f64>> {
        if self.config.grid_sweep.is_empty() {
            return Ok(None);
        }
        let budget = self.render(tracer, self.config.sweep_spp, 1)?.1.seconds;
        for &grid in &self.config.grid_sweep {
            caster.set_method(Method::Pipe(self.config.pipe_settings(Grid::Cells(grid))))?;
            for &spp in &self.config.ladder {
                let point = self.measure("pipe", (spp, 0), true, self.render(caster, spp, 1)?)?;
                bar.inc(1);
                let done = point.seconds >= budget;
                points.push(point);
                if done {
                    break;
                }
            }
        }
        Ok(Some(budget))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_mitsuba_references_are_found_by_scene_and_size() {
        let config = BenchConfig::full(PathBuf::from("unused"));
        let (path, image, command) = mitsuba_reference(&config, 1, "01-red-room-mirror").unwrap().unwrap();
        assert_eq!((image.width, image.height), (128, 128));
        assert_eq!(reference_source(&config, &path), "mitsuba");
        assert!(command.starts_with("python3 scripts/mitsuba_reference.py scenes/suite/01-red-room-mirror.gltf"));
        assert_eq!(command_spp(&command), 16384);
        // Suite entries named by another file, and the scene it cannot translate.
        assert!(mitsuba_reference(&config, 16, "material-grid").unwrap().is_some());
        assert!(mitsuba_reference(&config, 14, "punctual-lights").unwrap().is_none());
        let quick = BenchConfig::quick(PathBuf::from("unused"));
        assert!(mitsuba_reference(&quick, 1, "01-red-room-mirror").unwrap().is_none());
        assert_eq!(reference_source(&config, Path::new("bench/references/x.exr")), "path");
        // The held-out set's, by its manifest's name.
        let heldout = BenchConfig { suite: PathBuf::from("bench/heldout.json"), width: 256, height: 256, ..config };
        let (path, image, command) = mitsuba_reference(&heldout, 3, "03-corridor").unwrap().unwrap();
        assert_eq!((image.width, image.height), (256, 256));
        assert_eq!(reference_source(&heldout, &path), "mitsuba");
        assert!(command.starts_with("python3 scripts/mitsuba_reference.py scenes/heldout/03-corridor.gltf"));
    }

    #[test]
    fn a_new_reference_removes_the_scene_s_stale_ones() {
        let dir = std::env::temp_dir().join(format!("pipecast-stale-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = [
            "01-cornell-00000000000000aa.exr",
            "01-cornell-00000000000000aa.txt",
            "01-cornell-00000000000000bb.exr",
            "01-cornell-00000000000000bb.txt",
            "01-cornell-box-00000000000000cc.exr",
            "02-room-00000000000000dd.exr",
        ];
        for f in files {
            std::fs::write(dir.join(f), b"").unwrap();
        }
        remove_stale_references(&dir, "01-cornell", &dir.join("01-cornell-00000000000000bb.exr"));
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        assert_eq!(left, &files[2..]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
