//! The commands behind the command line: render a scene to EXR and PNG,
//! compare two EXRs, list devices.

use crate::gpu::{Gpu, GpuOptions};
use crate::image::{read_exr, read_placement, write_exr, write_exr_with, write_png, Errors, Image, Placement};
use crate::piece;
use crate::render::gpu_scene::GpuScene;
use crate::render::{auto, Crop, Method, RenderSettings};
use crate::scene::budget::LoadBudget;
use crate::scene::{load, Environment, Scene};
use anyhow::{bail, Context as _, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// The method of a render: one the user named, or `--method auto`'s choice.
#[derive(Clone, Debug)]
pub enum JobMethod {
    Fixed(Method),
    Auto,
}

/// Everything `pipecast render` takes.
#[derive(Clone, Debug)]
pub struct RenderJob {
    pub method: JobMethod,
    /// None renders the built-in Cornell box.
    pub scene: Option<PathBuf>,
    pub camera: Option<usize>,
    pub spp: u32,
    pub depth: u32,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub seed: u32,
    pub background: Vec3,
    /// An equirectangular environment (`--env`), its turn about +y in
    /// degrees and its strength.
    pub env: Option<PathBuf>,
    pub env_rotate: f32,
    pub env_strength: f32,
    pub russian_roulette: Option<u32>,
    pub batch: Option<u32>,
    /// Stop after this many seconds of rendering (`--time`).
    pub time: Option<f64>,
    /// Stop at this estimated relative MSE (`--target-error`).
    pub target_error: Option<f64>,
    pub exr: PathBuf,
    /// None: the EXR's path with a .png extension.
    pub png: Option<PathBuf>,
    pub no_png: bool,
    pub exposure: f32,
    pub device: Option<String>,
    pub quiet: bool,
    /// Print the render's statistics.
    pub stats: bool,
    /// An EXR of the same size to measure the render's error against.
    pub reference: Option<PathBuf>,
    /// An EXR or PNG rewritten with the image so far as the render goes.
    pub progress_image: Option<PathBuf>,
    /// The device memory the render stays within, and the scene's share
    /// of it (`--memory`, `--max-triangles`).
    pub budget: LoadBudget,
    /// The first sample and the whole render's samples of a piece
    /// (`--sample-offset`, `--total-spp`).
    pub sample_offset: u32,
    pub total_spp: Option<u32>,
    /// The window of the image to render (`--crop`).
    pub crop: Option<Crop>,
}

/// `PIPECAST_VALIDATION=1` turns on the Khronos validation layer.
pub fn validation_requested() -> bool {
    std::env::var("PIPECAST_VALIDATION").is_ok_and(|v| !v.is_empty() && v != "0")
}

/// The scene file at `path` (the built-in Cornell box for None) within the
/// default load budget.
pub fn load_scene(path: Option<&Path>, camera: Option<usize>) -> Result<Scene> {
    load_scene_within(path, camera, &LoadBudget::default())
}

/// The scene file at `path` within `budget`.
pub fn load_scene_within(path: Option<&Path>, camera: Option<usize>, budget: &LoadBudget) -> Result<Scene> {
    match path {
        Some(p) => load::load_file_within(p, camera, budget),
        None => load::load_slice_within(crate::DEFAULT_SCENE, crate::DEFAULT_SCENE_NAME, None, camera, budget),
    }
}

/// Reads an environment image whose decoded texels and sampling tables
/// (20 bytes a texel on the device) fit `budget`.
pub fn read_environment(path: &Path, budget: &LoadBudget) -> Result<crate::image::Image> {
    let what = format!("{}: the environment", path.display());
    let mut check = |w: u32, h: u32| budget.check_image(&what, w as u64, h as u64, w as u64 * h as u64 * 20, 0);
    crate::image::read_environment(path, &mut check)
}

/// The `--env` image with its rotation and strength, checked against the
/// other flags.
fn load_environment(path: &Path, job: &RenderJob) -> Result<Environment> {
    if job.background != Vec3::ZERO {
        bail!("--background and --env both give the radiance of rays that leave the scene: give one");
    }
    if !(job.env_strength.is_finite() && job.env_strength >= 0.0) {
        bail!("--env-strength {} must be finite and not negative", job.env_strength);
    }
    if !job.env_rotate.is_finite() {
        bail!("--env-rotate {} must be finite", job.env_rotate);
    }
    let image = read_environment(path, &job.budget)?;
    Ok(Environment { image, rotation: job.env_rotate.to_radians(), strength: job.env_strength })
}

/// Whether `path` names a PNG (by its extension, in any case).
fn is_png(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

fn check_output(path: &Path, ext: &str, flag: &str) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) != Some(ext.into()) {
        bail!("{flag} {}: the file name must end in .{ext}", path.display());
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            bail!("{flag} {}: the folder {} does not exist", path.display(), dir.display());
        }
    }
    Ok(())
}

/// Renders `job`, writes its files, and returns the summary line.
pub fn render(job: &RenderJob) -> Result<String> {
    let png = check_outputs(job)?;
    let mut scene = load_scene_within(job.scene.as_deref(), job.camera, &job.budget)?;
    if let Some(path) = &job.env {
        scene.environment = Some(load_environment(path, job)?);
    }
    for w in &scene.warnings {
        eprintln!("pipecast: warning: {w}");
    }
    let settings = settings_for(job, &scene)?;
    let reference = read_reference(job, &settings)?;
    let gpu = Gpu::new(&GpuOptions { device: job.device.clone(), validation: validation_requested(), staged: false })?;
    let mut gpu_scene = GpuScene::upload(&gpu, &scene)?;
    // --stats renders with the kernels' traversal-counting specialisation.
    gpu_scene.features.traversal_stats = job.stats;
    if !job.quiet {
        eprintln!(
            "pipecast: {} triangles, 8-wide BVH of {} nodes (depth {}) built in {:.3} s; device {}",
            gpu_scene.triangles, gpu_scene.bvh_nodes, gpu_scene.bvh_depth, gpu_scene.bvh_seconds, gpu.info.name
        );
    }
    let mut shown = Shown::new(job, settings.spp);
    let context = Context { gpu: &gpu, gpu_scene: &gpu_scene, scene: &scene, settings: &settings };
    let rendered = run_method(job, &context, |p| shown.report(p))?;
    shown.finish()?;
    let (image, stats) = (&rendered.image, &rendered.stats);
    if gpu.validation_errors() > 0 {
        bail!("Vulkan validation reported {} error(s); no output written", gpu.validation_errors());
    }
    warn_after(job, stats);
    let errors = reference.as_ref().map(|r| Errors::between(image, r)).transpose()?;
    let mut metadata = metadata(job, &settings, &rendered, &gpu, errors.as_ref());
    let mut extra = Vec::new();
    if let Some(sums) = &stats.sums {
        let first = settings.sample_offset;
        let samples = piece::Samples { ranges: vec![(first, first + stats.spp)], total: settings.total_spp() };
        metadata.extend(piece::metadata(render_key(job, &settings)?, &samples));
        extra = piece::channels(sums);
    }
    let window = settings.window();
    let placement = Placement { x: window.x0, y: window.y0, full_width: settings.width, full_height: settings.height };
    write_exr_with(&job.exr, image, &placement, &metadata, extra)?;
    let mut outputs = job.exr.display().to_string();
    if let Some(p) = &png {
        write_png(p, image, job.exposure)?;
        outputs += &format!(", {}", p.display());
    }
    let mut summary = summary(&settings, &rendered, &outputs);
    if let Some(e) = errors {
        summary += &format!("\n{}", format_errors(&e));
    }
    if job.stats {
        summary += &statistics(&settings, &rendered, &gpu_scene);
    }
    Ok(summary)
}

/// The fingerprint of the render a piece belongs to: the scene's and the
/// environment's bytes, the settings that define its samples (size, depth,
/// seed, camera, background, environment's turn and strength, Russian
/// roulette, the whole render's samples, the method and its settings) and
/// the renderer's sources.
fn render_key(job: &RenderJob, settings: &RenderSettings) -> Result<u64> {
    let read = |p: &Path| std::fs::read(p).with_context(|| format!("cannot read {}", p.display()));
    let scene = match &job.scene {
        Some(p) => read(p)?,
        None => crate::DEFAULT_SCENE.to_vec(),
    };
    let env = job.env.as_deref().map(read).transpose()?.unwrap_or_default();
    let method = match &job.method {
        JobMethod::Fixed(m) => format!("{m:?}"),
        JobMethod::Auto => {
            bail!("--method auto chooses each render's method by the clock: a piece needs --method path or pipe")
        }
    };
    let defining = format!(
        "{}x{} depth {} seed {} camera {:?} background {:?} env {} {} rr {:?} total {} {method} sources {}",
        settings.width,
        settings.height,
        settings.depth,
        settings.seed,
        job.camera,
        settings.background,
        job.env_rotate,
        job.env_strength,
        settings.russian_roulette,
        settings.total_spp(),
        crate::build::SOURCE_HASH
    );
    Ok(crate::fingerprint(&[&scene, &env, defining.as_bytes()]))
}

/// Checks the output files' names and folders and the preview's
/// exposure; returns the PNG's path (None with --no-png).
fn check_outputs(job: &RenderJob) -> Result<Option<PathBuf>> {
    check_output(&job.exr, "exr", "-o")?;
    let png = if job.no_png { None } else { Some(job.png.clone().unwrap_or_else(|| job.exr.with_extension("png"))) };
    if let Some(p) = &png {
        check_output(p, "png", "--png")?;
    }
    if let Some(p) = &job.progress_image {
        check_output(p, if is_png(p) { "png" } else { "exr" }, "--progress-image")?;
    }
    if !job.exposure.is_finite() {
        bail!("--exposure must be a finite number of stops");
    }
    Ok(png)
}

/// The render's settings, checked (for `--method auto` too).
fn settings_for(job: &RenderJob, scene: &Scene) -> Result<RenderSettings> {
    let (width, height) = RenderSettings::resolve_size(scene, job.width, job.height);
    let settings = RenderSettings {
        width,
        height,
        spp: job.spp,
        depth: job.depth,
        seed: job.seed,
        background: job.background,
        russian_roulette: job.russian_roulette,
        batch: job.batch,
        time: job.time,
        target_error: job.target_error,
        memory: job.budget.bytes,
        sample_offset: job.sample_offset,
        total_spp: job.total_spp,
        crop: job.crop,
        ..RenderSettings::default()
    };
    settings.validate()?;
    if let JobMethod::Auto = job.method {
        auto::validate(&settings)?;
    }
    Ok(settings)
}

/// The `--reference` image, of the render's size (a crop's window of it).
fn read_reference(job: &RenderJob, settings: &RenderSettings) -> Result<Option<Image>> {
    let Some(path) = &job.reference else {
        return Ok(None);
    };
    let r = read_exr(path)?;
    let (width, height) = (settings.width, settings.height);
    if (r.width, r.height) != (width, height) {
        bail!("--reference {}: it is {}x{}, the render {width}x{height}", path.display(), r.width, r.height);
    }
    let w = settings.window();
    Ok(Some(r.window((w.x0, w.y0), w.width(), w.height())))
}

/// What a render shows as it goes: the progress bar and the progress image.
struct Shown<'a> {
    job: &'a RenderJob,
    bar: indicatif::ProgressBar,
    start: std::time::Instant,
    /// When the progress image was last written (at most once a second;
    /// each write goes to a temporary name first, so a viewer never reads
    /// half a file), and the first error writing it.
    written: Option<std::time::Instant>,
    error: Option<anyhow::Error>,
}

impl<'a> Shown<'a> {
    fn new(job: &'a RenderJob, spp: u32) -> Shown<'a> {
        let bar = if job.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(spp as u64) };
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} spp  {msg}  ETA {eta}")
                .expect("static template"),
        );
        Shown { job, bar, start: std::time::Instant::now(), written: None, error: None }
    }

    fn report(&mut self, p: &crate::render::Progress) {
        self.bar.set_position(p.spp as u64);
        // Rays are known as a render goes only where pipe casting sweeps
        // batch by batch: its one graph counts them as it resolves, and the
        // path tracer with its sums on the device, both at the end.
        if p.rays > 0 {
            let rate = p.rays as f64 / self.start.elapsed().as_secs_f64().max(1e-9) / 1e6;
            self.bar.set_message(format!("{rate:.1} Mrays/s"));
        }
        let Some(path) = &self.job.progress_image else {
            return;
        };
        if self.error.is_none() && self.written.is_none_or(|w| w.elapsed().as_secs_f64() >= 1.0) {
            if let Some(image) = (p.image)() {
                let spp = [("spp".to_string(), p.spp.to_string())];
                let result = if is_png(path) {
                    write_png(path, &image, self.job.exposure)
                } else {
                    write_exr(path, &image, &spp)
                };
                self.written = Some(std::time::Instant::now());
                self.error = result.err();
            }
        }
    }

    fn finish(self) -> Result<()> {
        self.bar.finish_and_clear();
        match self.error {
            Some(e) => bail!("--progress-image: {e:#}"),
            None => Ok(()),
        }
    }
}

/// A finished render: the method that made it (`--method auto`'s choice),
/// the choice's own figures, the image and the render's figures.
struct Rendered {
    method: Method,
    auto_pairs: Vec<(String, String)>,
    image: Image,
    stats: crate::render::RenderStats,
}

/// What a render runs on: the device, the scene there and on the host,
/// and the settings.
#[derive(Clone, Copy)]
struct Context<'a> {
    gpu: &'a Gpu,
    gpu_scene: &'a GpuScene,
    scene: &'a Scene,
    settings: &'a RenderSettings,
}

/// Renders with the job's method, or pilots both and renders with the one
/// `--method auto` chooses.
fn run_method(job: &RenderJob, c: &Context, report: impl FnMut(&crate::render::Progress)) -> Result<Rendered> {
    let Context { gpu, gpu_scene, scene, settings } = *c;
    let method = match &job.method {
        JobMethod::Fixed(method) => method,
        JobMethod::Auto => return run_auto(job, c, report),
    };
    let (image, stats) = crate::render::render(gpu, gpu_scene, &scene.camera, settings, method, report)?;
    Ok(Rendered { method: method.clone(), auto_pairs: Vec::new(), image, stats })
}

fn run_auto(job: &RenderJob, c: &Context, report: impl FnMut(&crate::render::Progress)) -> Result<Rendered> {
    let Context { gpu, gpu_scene, scene, settings } = *c;
    // Both methods' kernels, compiled and warmed up before the pilots
    // (which, as a render's --time, count from the first sample; --stats
    // reports the compile time apart).
    let start = std::time::Instant::now();
    let (tracer, mut caster) = auto::renderers(gpu, gpu_scene, &scene.camera, settings)?;
    let compile_seconds = start.elapsed().as_secs_f64();
    if !job.quiet {
        eprintln!("pipecast: --method auto: piloting path tracing and pipe casting");
    }
    let choice = auto::pilot(&tracer, &mut caster, &scene.camera, settings)?;
    if !job.quiet {
        eprintln!("{}", choice.describe(settings));
    }
    let outcome = auto::render(&tracer, &mut caster, &scene.camera, &choice, report)?;
    if let (Some(a), false) = (&outcome.abandoned, job.quiet) {
        eprintln!("pipecast: --method auto: abandoned {} for the path tracer", a.describe());
    }
    let mut auto_pairs = choice.pairs();
    auto_pairs.push(("auto_abandoned".into(), outcome.abandoned.as_ref().map_or("none".into(), |a| a.describe())));
    // The render's time is the pilots', the race's and the rest's; the
    // compile time is reported apart, as for a one-off render.
    let race = outcome.race_seconds();
    let mut stats = outcome.stats;
    stats.seconds += choice.pilot_seconds + race + compile_seconds;
    stats.compile_seconds = compile_seconds;
    Ok(Rendered { method: outcome.method, auto_pairs, image: outcome.image, stats })
}

/// The warnings and notes a finished render gives.
fn warn_after(job: &RenderJob, stats: &crate::render::RenderStats) {
    if stats.nonfinite > 0 {
        eprintln!("pipecast: warning: {} non-finite sample(s) were dropped", stats.nonfinite);
    }
    if let Some(n) = stats.pipe().map(|p| p.nonfinite_joints).filter(|&n| n > 0) {
        eprintln!("pipecast: warning: {n} joint value(s) overflowed and were dropped");
    }
    if let Some(p) = stats.pipe().filter(|p| p.settings.whole_graph && !job.quiet) {
        if let Some(why) = &p.batches_because {
            let (whole, all) = (p.graph_batches, p.batches);
            eprintln!("pipecast: note: pipe casting swept {} of {all} batches one by one (not in one graph of all samples): {why}", all - whole);
        }
    }
}

/// The EXR's metadata: the settings, the figures, the error estimate and
/// the errors against `--reference`.
fn metadata(
    job: &RenderJob,
    settings: &RenderSettings,
    rendered: &Rendered,
    gpu: &Gpu,
    errors: Option<&Errors>,
) -> Vec<(String, String)> {
    let stats = &rendered.stats;
    let scene_name =
        job.scene.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| crate::DEFAULT_SCENE_NAME.into());
    let mut metadata = vec![
        ("method".to_string(), rendered.method.name().to_string()),
        ("scene".into(), scene_name),
        ("spp".into(), stats.spp.to_string()),
        ("spp_limit".into(), settings.spp.to_string()),
        ("stopped_by".into(), stats.stopped.name().to_string()),
        ("depth".into(), settings.depth.to_string()),
        ("seed".into(), settings.seed.to_string()),
        ("russian_roulette".into(), settings.russian_roulette.map_or("off".into(), |d| format!("from segment {d}"))),
        ("background".into(), format!("{},{},{}", job.background.x, job.background.y, job.background.z)),
        (
            "environment".into(),
            job.env.as_ref().map_or_else(
                || "none".into(),
                |p| format!("{} (rotate {} degrees, strength {})", p.display(), job.env_rotate, job.env_strength),
            ),
        ),
        ("render_seconds".into(), format!("{:.6}", stats.seconds)),
        ("gpu_seconds".into(), format!("{:.6}", stats.gpu_seconds)),
        ("rays".into(), stats.rays.to_string()),
        ("dispatches".into(), stats.dispatches.to_string()),
        ("submissions".into(), stats.submissions.to_string()),
        ("nonfinite_samples".into(), stats.nonfinite.to_string()),
        ("peak_device_bytes".into(), stats.peak_memory.to_string()),
        ("device".into(), format!("{} ({})", gpu.info.name, gpu.info.driver)),
        ("version".into(), env!("CARGO_PKG_VERSION").into()),
        ("build".into(), crate::build::describe()),
    ];
    if let Some(c) = settings.crop {
        metadata.push(("crop".into(), c.describe_in(settings.width, settings.height)));
    }
    metadata.extend(stats.passes.0.iter().map(|(pass, s)| (format!("gpu_seconds_{pass}"), format!("{s:.6}"))));
    metadata.extend(stats.estimate.iter().flat_map(|e| e.pairs()));
    metadata.extend(stats.method.pairs(stats));
    metadata.extend(stats.traversal.iter().flat_map(|t| t.pairs()));
    metadata.extend(rendered.auto_pairs.iter().cloned());
    if let (Some(e), Some(path)) = (errors, &job.reference) {
        metadata.push(("reference".into(), path.display().to_string()));
        metadata.extend(e.named().iter().map(|(k, v)| (format!("error_{k}"), format!("{v:.6e}"))));
    }
    metadata
}

/// The closing lines: time, rate, outputs, why it stopped, its error estimate.
fn summary(settings: &RenderSettings, rendered: &Rendered, outputs: &str) -> String {
    let (method, stats) = (&rendered.method, &rendered.stats);
    let crop = settings.crop.map_or(String::new(), |c| format!(" (crop {})", c.describe()));
    let mut summary = format!(
        "pipecast: {} {}x{}{crop}, {} spp, depth {} in {:.2} s ({:.4} s/spp, {:.1} Mrays/s, GPU {:.2} s, {:.1} MiB device memory) -> {}",
        method.name(),
        settings.width,
        settings.height,
        stats.spp,
        settings.depth,
        stats.seconds,
        stats.seconds / stats.spp.max(1) as f64,
        stats.rays as f64 / stats.seconds / 1e6,
        stats.gpu_seconds,
        stats.peak_memory as f64 / (1 << 20) as f64,
        outputs
    );
    if stats.stopped != crate::render::stop::StopReason::Samples {
        summary += &format!(
            "\npipecast: stopped by --{} at {} of at most {} spp",
            stats.stopped.name(),
            stats.spp,
            settings.spp
        );
    }
    if let Some(e) = &stats.estimate {
        // The path tracer is unbiased: its estimate is all variance.
        let parts = match method {
            Method::Path => "variance".to_string(),
            Method::Pipe(_) => format!(
                "variance {:.6e}, bias {:.6e} +- {:.1e}",
                e.rel_mse_variance, e.rel_mse_bias, e.rel_mse_bias_error
            ),
        };
        summary +=
            &format!("\npipecast: estimated error: rel_mse {:.6e} ({parts}), l2_rgb {:.6e}", e.rel_mse(), e.l2_rgb());
    }
    summary
}

/// `--stats`: the scene, the kernels, the submissions, rays, GPU time and
/// memory, the method's own figures and the traversal's counts.
fn statistics(settings: &RenderSettings, rendered: &Rendered, gpu_scene: &GpuScene) -> String {
    let (method, stats) = (&rendered.method, &rendered.stats);
    let f = gpu_scene.features;
    let emitters = gpu_scene.emitter_count;
    let passes: Vec<String> = stats.passes.0.iter().map(|(p, s)| format!("{p} {s:.3} s")).collect();
    let mut out = format!(
        "\npipecast: statistics\n  scene: {} triangles ({emitters} emissive), 8-wide BVH of {} nodes, depth {}, built in {:.3} s\n  kernels: {} for mirror {}, glass {}, specular layer {}, GGX {}, emitters {}, punctual lights {}, environment {}, textures {}; compiled in {:.3} s (lavapipe compiles further at the first dispatch)\n  submissions: {}, dispatches: {}\n  rays: {} ({:.2} per sample: path segments and shadow rays)\n  GPU time: {:.3} s of {:.3} s ({})\n  non-finite samples dropped: {}\n  peak device memory: {:.1} MiB\n  {}:",
        gpu_scene.triangles,
        gpu_scene.bvh_nodes,
        gpu_scene.bvh_depth,
        gpu_scene.bvh_seconds,
        method.kernel_files(),
        f.mirror,
        f.glass,
        f.coat,
        f.microfacets,
        f.emitters,
        f.lights,
        f.environment,
        f.textures,
        stats.compile_seconds,
        stats.submissions,
        stats.dispatches,
        stats.rays,
        stats.rays as f64 / (settings.width as f64 * settings.height as f64 * stats.spp.max(1) as f64),
        stats.gpu_seconds,
        stats.seconds,
        passes.join(", "),
        stats.nonfinite,
        stats.peak_memory as f64 / (1 << 20) as f64,
        method.title(),
    );
    for (k, v) in stats.method.pairs(stats) {
        out += &format!("\n    {k}: {v}");
    }
    if let Some(t) = &stats.traversal {
        out += "\n  traversal (node visits and triangle tests per ray):";
        for (kind, (rays, nodes, tris)) in crate::render::traversal::RAY_KINDS.iter().zip(t.per_ray()) {
            out += &format!("\n    {kind}: {rays} rays, {nodes:.2} nodes, {tris:.2} triangles");
        }
    }
    out
}

fn format_errors(e: &Errors) -> String {
    let parts: Vec<String> = e.named().iter().map(|(k, v)| format!("{k} {v:.6e}")).collect();
    format!("pipecast: error against the reference: {}", parts.join(", "))
}

/// `pipecast compare IMAGE REFERENCE`: the error metrics of one EXR against another.
/// A crop (an EXR whose data window is part of its display window) is
/// compared with its window of a reference of the whole image.
pub fn compare(image: &Path, reference: &Path) -> Result<String> {
    let (a, p, mut b) = (read_exr(image)?, read_placement(image)?, read_exr(reference)?);
    if (a.width, a.height) != (b.width, b.height) && (p.full_width, p.full_height) == (b.width, b.height) {
        b = b.window((p.x, p.y), a.width, a.height);
    }
    let e = Errors::between(&a, &b)
        .map_err(|err| anyhow::anyhow!("{} vs {}: {err}", image.display(), reference.display()))?;
    let mut out = format!("{} vs {} ({}x{})\n", image.display(), reference.display(), a.width, a.height);
    for (k, v) in e.named() {
        out += &format!("{k:>8}  {v:.6e}\n");
    }
    Ok(out)
}

/// `pipecast devices`: one block per Vulkan device.
pub fn devices() -> Result<String> {
    let mut out = String::new();
    for d in crate::gpu::list_devices()? {
        out += &format!(
            "{}: {} ({})\n  driver: {}\n  Vulkan {}; maxStorageBufferRange {} MiB; maxMemoryAllocationSize {} MiB; device-local heap {} MiB; timestamps {}\n",
            d.index,
            d.name,
            d.kind,
            d.driver,
            d.api,
            d.max_storage_buffer_range >> 20,
            d.max_allocation >> 20,
            d.device_local_heap >> 20,
            if d.timestamps { "yes" } else { "no" }
        );
    }
    if out.is_empty() {
        bail!("no Vulkan devices found (install mesa-vulkan-drivers for lavapipe)");
    }
    Ok(out)
}
