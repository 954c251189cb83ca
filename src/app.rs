//! The commands behind the command line: render a scene to EXR and PNG,
//! compare two EXRs, list devices.

use crate::gpu::{Gpu, GpuOptions};
use crate::image::{read_exr, write_exr, write_png, Errors, Image};
use crate::render::gpu_scene::GpuScene;
use crate::render::{auto, Method, RenderSettings};
use crate::scene::{load, Environment, Scene};
use anyhow::{bail, Result};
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
}

/// `PIPECAST_VALIDATION=1` turns on the Khronos validation layer.
pub fn validation_requested() -> bool {
    std::env::var("PIPECAST_VALIDATION").is_ok_and(|v| !v.is_empty() && v != "0")
}

pub fn load_scene(path: Option<&Path>, camera: Option<usize>) -> Result<Scene> {
    match path {
        Some(p) => load::load_file(p, camera),
        None => load::load_slice(crate::DEFAULT_SCENE, crate::DEFAULT_SCENE_NAME, None, camera),
    }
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
    let image = crate::image::read_environment(path)?;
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
    let mut scene = load_scene(job.scene.as_deref(), job.camera)?;
    if let Some(path) = &job.env {
        scene.environment = Some(load_environment(path, job)?);
    }
    for w in &scene.warnings {
        eprintln!("pipecast: warning: {w}");
    }
    let (width, height) = RenderSettings::resolve_size(&scene, job.width, job.height);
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
        min_spp: 0,
        abort: None,
    };
    settings.validate()?;
    if let JobMethod::Auto = job.method {
        auto::validate(&settings)?;
    }
    let reference = match &job.reference {
        Some(path) => {
            let r = read_exr(path)?;
            if (r.width, r.height) != (width, height) {
                bail!("--reference {}: it is {}x{}, the render {width}x{height}", path.display(), r.width, r.height);
            }
            Some(r)
        }
        None => None,
    };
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
    let bar =
        if job.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(settings.spp as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} spp  {msg}  ETA {eta}").expect("static template"),
    );
    let t0 = std::time::Instant::now();
    // The progress image is rewritten at most once a second (each write
    // goes to a temporary name first, so a viewer never reads half a file).
    let mut written = None::<std::time::Instant>;
    let mut progress_error = None;
    let report = |p: &crate::render::Progress| {
        bar.set_position(p.spp as u64);
        // Pipe casting's one graph counts its rays as it resolves, at the end.
        if p.rays > 0 {
            bar.set_message(format!("{:.1} Mrays/s", p.rays as f64 / t0.elapsed().as_secs_f64().max(1e-9) / 1e6));
        }
        if let Some(path) = &job.progress_image {
            if progress_error.is_none() && written.is_none_or(|w| w.elapsed().as_secs_f64() >= 1.0) {
                if let Some(image) = (p.image)() {
                    let spp = [("spp".to_string(), p.spp.to_string())];
                    let result = if is_png(path) {
                        write_png(path, &image, job.exposure)
                    } else {
                        write_exr(path, &image, &spp)
                    };
                    written = Some(std::time::Instant::now());
                    progress_error = result.err();
                }
            }
        }
    };
    let (method, auto_pairs, image, stats) = match &job.method {
        JobMethod::Fixed(method) => {
            let (image, stats) = crate::render::render(&gpu, &gpu_scene, &scene.camera, &settings, method, report)?;
            (method.clone(), Vec::new(), image, stats)
        }
        JobMethod::Auto => {
            // Both methods' kernels, compiled and warmed up before the
            // pilots (which, as a render's --time, count from the first
            // sample; --stats reports the compile time apart).
            let start = std::time::Instant::now();
            let (tracer, mut caster) = auto::renderers(&gpu, &gpu_scene, &scene.camera, &settings)?;
            let compile_seconds = start.elapsed().as_secs_f64();
            if !job.quiet {
                eprintln!("pipecast: --method auto: piloting path tracing and pipe casting");
            }
            let choice = auto::pilot(&tracer, &mut caster, &scene.camera, &settings)?;
            if !job.quiet {
                eprintln!("{}", choice.describe(&settings));
            }
            let outcome = auto::render(&tracer, &mut caster, &scene.camera, &choice, report)?;
            if let (Some(a), false) = (&outcome.abandoned, job.quiet) {
                eprintln!("pipecast: --method auto: abandoned {} for the path tracer", a.describe());
            }
            let mut pairs = choice.pairs();
            pairs.push(("auto_abandoned".into(), outcome.abandoned.as_ref().map_or("none".into(), |a| a.describe())));
            // The render's time is the pilots', the race's and the rest's;
            // the compile time is reported apart, as for a one-off render.
            let race = outcome.race_seconds();
            let mut stats = outcome.stats;
            stats.seconds += choice.pilot_seconds + race + compile_seconds;
            stats.compile_seconds = compile_seconds;
            (outcome.method, pairs, outcome.image, stats)
        }
    };
    bar.finish_and_clear();
    if let Some(e) = progress_error {
        bail!("--progress-image: {e:#}");
    }
    if gpu.validation_errors() > 0 {
        bail!("Vulkan validation reported {} error(s); no output written", gpu.validation_errors());
    }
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
    let errors = reference.as_ref().map(|r| Errors::between(&image, r)).transpose()?;
    let scene_name =
        job.scene.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| crate::DEFAULT_SCENE_NAME.into());
    let mut metadata = vec![
        ("method".to_string(), method.name().to_string()),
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
    ];
    metadata.extend(stats.passes.0.iter().map(|(pass, s)| (format!("gpu_seconds_{pass}"), format!("{s:.6}"))));
    metadata.extend(stats.estimate.iter().flat_map(|e| e.pairs()));
    metadata.extend(stats.method.pairs(&stats));
    metadata.extend(stats.traversal.iter().flat_map(|t| t.pairs()));
    metadata.extend(auto_pairs);
    if let (Some(e), Some(path)) = (&errors, &job.reference) {
        metadata.push(("reference".into(), path.display().to_string()));
        metadata.extend(e.named().iter().map(|(k, v)| (format!("error_{k}"), format!("{v:.6e}"))));
    }
    write_exr(&job.exr, &image, &metadata)?;
    let mut outputs = job.exr.display().to_string();
    if let Some(p) = &png {
        write_png(p, &image, job.exposure)?;
        outputs += &format!(", {}", p.display());
    }
    let mut summary = format!(
        "pipecast: {} {}x{}, {} spp, depth {} in {:.2} s ({:.4} s/spp, {:.1} Mrays/s, GPU {:.2} s, {:.1} MiB device memory) -> {}",
        method.name(),
        width,
        height,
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
    if let Some(e) = errors {
        summary += &format!("\n{}", format_errors(&e));
    }
    if job.stats {
        let f = gpu_scene.features;
        let emitters = gpu_scene.emitter_count;
        let passes: Vec<String> = stats.passes.0.iter().map(|(p, s)| format!("{p} {s:.3} s")).collect();
        summary += &format!(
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
            stats.rays as f64 / (width as f64 * height as f64 * stats.spp.max(1) as f64),
            stats.gpu_seconds,
            stats.seconds,
            passes.join(", "),
            stats.nonfinite,
            stats.peak_memory as f64 / (1 << 20) as f64,
            method.title(),
        );
        for (k, v) in stats.method.pairs(&stats) {
            summary += &format!("\n    {k}: {v}");
        }
        if let Some(t) = &stats.traversal {
            summary += "\n  traversal (node visits and triangle tests per ray):";
            for (kind, (rays, nodes, tris)) in crate::render::traversal::RAY_KINDS.iter().zip(t.per_ray()) {
                summary += &format!("\n    {kind}: {rays} rays, {nodes:.2} nodes, {tris:.2} triangles");
            }
        }
    }
    Ok(summary)
}

fn format_errors(e: &Errors) -> String {
    let parts: Vec<String> = e.named().iter().map(|(k, v)| format!("{k} {v:.6e}")).collect();
    format!("pipecast: error against the reference: {}", parts.join(", "))
}

/// `pipecast compare IMAGE REFERENCE`: the error metrics of one EXR against another.
pub fn compare(image: &Path, reference: &Path) -> Result<String> {
    let (a, b): (Image, Image) = (read_exr(image)?, read_exr(reference)?);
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
