//! The benchmark's outputs, in one folder per run: `results.json` (every
//! point and the analysis), `points.csv`, `summary.md` (the thesis's Table
//! 6.1, computed its way) and SVG plots (`plots/`: error against time and
//! against spp for each scene and metric, pipe casting green and path
//! tracing red as in Appendix A; `grid-sweep.svg`).

use super::analysis::{
    bias_floor, bounded_ratios, error_at, mean, median, std_dev, time_ratios, CurvePoint, Floor, Ratio,
};
use super::{BenchConfig, Metrics, Point, SceneRun};
use anyhow::{Context as _, Result};
use serde::Serialize;
use std::fmt::Write as _;

/// A method's mean curve at each ladder spp, over the repeats.
#[derive(Clone, Debug, Serialize)]
pub struct CurveStat {
    pub spp: u32,
    pub seconds: f64,
    pub seconds_std: f64,
    /// Per metric (Metrics::NAMES order): mean, min and max over repeats.
    pub mean: Vec<f64>,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

fn curve_stats(points: &[&Point]) -> Vec<CurveStat> {
    let mut spps: Vec<u32> = points.iter().map(|p| p.spp).collect();
    spps.sort_unstable();
    spps.dedup();
    spps.iter()
        .map(|&spp| {
            let at: Vec<&&Point> = points.iter().filter(|p| p.spp == spp).collect();
            let secs: Vec<f64> = at.iter().map(|p| p.seconds).collect();
            let per = |f: &dyn Fn(&[f64]) -> f64| {
                Metrics::NAMES
                    .iter()
                    .map(|m| f(&at.iter().map(|p| p.errors.get(m)).collect::<Vec<_>>()))
                    .collect::<Vec<_>>()
            };
            CurveStat {
                spp,
                seconds: secs.iter().sum::<f64>() / secs.len() as f64,
                seconds_std: std_dev(&secs),
                mean: per(&|v| v.iter().sum::<f64>() / v.len() as f64),
                min: per(&|v| v.iter().copied().fold(f64::INFINITY, f64::min)),
                max: per(&|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
            }
        })
        .collect()
}

const L2_RGB: usize = 3;
const REL_MSE: usize = 5;

fn curve(stats: &[CurveStat], metric: usize) -> Vec<CurvePoint> {
    stats.iter().map(|c| CurvePoint { seconds: c.seconds, error: c.mean[metric] }).collect()
}

/// A scene's analysis.
#[derive(Clone, Debug, Serialize)]
pub struct SceneAnalysis {
    pub path: Vec<CurveStat>,
    pub pipe: Vec<CurveStat>,
    /// Per path-tracing spp: pipe casting's time to the same L2 RGB over
    /// path tracing's (None where pipe casting's curve does not bracket it).
    pub ratios: Vec<Option<f64>>,
    /// The same with the points pipe casting does not bracket as bounds.
    pub bounded: Vec<Option<Ratio>>,
    /// The same ratios for relative MSE, with bounds, and their mean over
    /// the bracketed points.
    pub rel_mse_bounded: Vec<Option<Ratio>>,
    pub rel_mse_ratio: Option<f64>,
    /// The per-scene mean of the defined ratios, and its spread: the
    /// standard deviation of the same mean computed repeat by repeat.
    pub ratio: Option<f64>,
    pub ratio_spread: f64,
    pub floor: Floor,
    /// Grid sweep: (grid, L2 RGB at the time budget), and the best grid.
    pub sweep: Vec<(u32, f64)>,
    pub best_grid: Option<u32>,
    pub pipe_peak_memory: u64,
    pub path_seconds_per_spp: f64,
    pub pipe_seconds_per_spp: f64,
}

pub fn analyse(run: &SceneRun) -> SceneAnalysis {
    let ladder =
        |method: &str| -> Vec<&Point> { run.points.iter().filter(|p| p.method == method && !p.sweep).collect() };
    let (path_points, pipe_points) = (ladder("path"), ladder("pipe"));
    let (path, pipe) = (curve_stats(&path_points), curve_stats(&pipe_points));
    let bounded = bounded_ratios(&curve(&path, L2_RGB), &curve(&pipe, L2_RGB));
    let ratios: Vec<Option<f64>> = bounded.iter().map(|r| r.and_then(Ratio::exact)).collect();
    let ratio = mean(ratios.iter().flatten().copied());
    let rel_mse_bounded = bounded_ratios(&curve(&path, REL_MSE), &curve(&pipe, REL_MSE));
    let rel_mse_ratio = mean(rel_mse_bounded.iter().filter_map(|r| r.and_then(Ratio::exact)));
    let repeats: Vec<u32> = {
        let mut r: Vec<u32> = path_points.iter().map(|p| p.repeat).collect();
        r.sort_unstable();
        r.dedup();
        r
    };
    let per_repeat: Vec<f64> = repeats
        .iter()
        .filter_map(|&r| {
            let of = |pts: &[&Point]| -> Vec<CurvePoint> {
                pts.iter()
                    .filter(|p| p.repeat == r)
                    .map(|p| CurvePoint { seconds: p.seconds, error: p.errors.pixel.l2_rgb })
                    .collect()
            };
            mean(time_ratios(&of(&path_points), &of(&pipe_points)).into_iter().flatten())
        })
        .collect();
    let floor = bias_floor(&curve(&path, L2_RGB), &ratios);
    let mut sweep = Vec::new();
    if let Some(budget) = run.sweep_seconds {
        let mut grids: Vec<u32> = run.points.iter().filter(|p| p.sweep).filter_map(|p| p.grid).collect();
        grids.dedup();
        for g in grids {
            let pts: Vec<CurvePoint> = run
                .points
                .iter()
                .filter(|p| p.sweep && p.grid == Some(g))
                .map(|p| CurvePoint { seconds: p.seconds, error: p.errors.pixel.l2_rgb })
                .collect();
            if let Some(e) = error_at(&pts, budget) {
                sweep.push((g, e));
            }
        }
    }
    let best_grid = sweep.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map(|s| s.0);
    let per_spp = |pts: &[&Point]| mean(pts.iter().map(|p| p.seconds / p.spp as f64)).unwrap_or(0.0);
    SceneAnalysis {
        ratios,
        bounded,
        rel_mse_bounded,
        rel_mse_ratio,
        ratio,
        ratio_spread: std_dev(&per_repeat),
        floor,
        sweep,
        best_grid,
        pipe_peak_memory: pipe_points.iter().map(|p| p.peak_memory).max().unwrap_or(0),
        path_seconds_per_spp: per_spp(&path_points),
        pipe_seconds_per_spp: per_spp(&pipe_points),
        path,
        pipe,
    }
}

#[derive(Serialize)]
struct Results<'a> {
    command: &'a str,
    /// What built the binary (`src/build.rs`).
    commit: &'a str,
    dirty: &'a str,
    profile: &'a str,
    source_hash: &'a str,
    device: &'a str,
    width: u32,
    height: u32,
    ladder: &'a [u32],
    repeats: u32,
    reference_spp: u32,
    grid_sweep: &'a [u32],
    sweep_spp: u32,
    suite_mean_ratio: Option<f64>,
    suite_median_ratio: Option<f64>,
    suite_mean_rel_mse_ratio: Option<f64>,
    suite_median_rel_mse_ratio: Option<f64>,
    scenes: Vec<SceneResult<'a>>,
}

#[derive(Serialize)]
struct SceneResult<'a> {
    #[serde(flatten)]
    run: &'a SceneRun,
    analysis: SceneAnalysis,
}

/// Writes every output for the scenes run so far.
pub fn write(config: &BenchConfig, device: &str, runs: &[SceneRun]) -> Result<()> {
    let analyses: Vec<SceneAnalysis> = runs.iter().map(analyse).collect();
    let ratios: Vec<f64> = analyses.iter().filter_map(|a| a.ratio).collect();
    let rel_mse_ratios: Vec<f64> = analyses.iter().filter_map(|a| a.rel_mse_ratio).collect();
    let results = Results {
        command: &config.command,
        commit: crate::build::COMMIT,
        dirty: crate::build::DIRTY,
        profile: crate::build::PROFILE,
        source_hash: crate::build::SOURCE_HASH,
        device,
        width: config.width,
        height: config.height,
        ladder: &config.ladder,
        repeats: config.repeats,
        reference_spp: config.reference_spp,
        grid_sweep: &config.grid_sweep,
        sweep_spp: config.sweep_spp,
        suite_mean_ratio: mean(ratios.iter().copied()),
        suite_median_ratio: median(ratios.iter().copied()),
        suite_mean_rel_mse_ratio: mean(rel_mse_ratios.iter().copied()),
        suite_median_rel_mse_ratio: median(rel_mse_ratios.iter().copied()),
        scenes: runs.iter().zip(&analyses).map(|(run, a)| SceneResult { run, analysis: a.clone() }).collect(),
    };
    let out = &config.out;
    let save = |name: &str, text: String| {
        std::fs::write(out.join(name), text).with_context(|| format!("cannot write {}", out.join(name).display()))
    };
    save("results.json", serde_json::to_string_pretty(&results)?)?;
    save("points.csv", csv(runs))?;
    save("summary.md", summary(config, device, runs, &analyses, &results))?;
    std::fs::create_dir_all(out.join("plots"))?;
    for (run, a) in runs.iter().zip(&analyses) {
        save(
            &format!(
                "plots/{:02}-{}.svg",
                run.number,
                run.name.trim_start_matches(|c: char| c.is_ascii_digit() || c == '-')
            ),
            scene_plot(run, a),
        )?;
    }
    save("plots/grid-sweep.svg", sweep_plot(runs, &analyses))?;
    Ok(())
}

fn csv(runs: &[SceneRun]) -> String {
    let mut s = String::from(
        "scene,name,method,grid,sweep,spp,repeat,seed,seconds,gpu_seconds,gpu_trace,gpu_sort,gpu_sweep,gpu_resolve,rays,peak_memory,batches",
    );
    for m in Metrics::NAMES {
        s += &format!(",{m}");
    }
    s += ",estimated_rel_mse,estimated_rel_mse_bias";
    s.push('\n');
    for run in runs {
        for p in &run.points {
            let _ = write!(
                s,
                "{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{}",
                p.scene,
                run.name,
                p.method,
                p.grid.map_or(String::new(), |g| g.to_string()),
                p.sweep,
                p.spp,
                p.repeat,
                p.seed,
                p.seconds,
                p.gpu_seconds,
                p.gpu_trace,
                p.gpu_sort,
                p.gpu_sweep,
                p.gpu_resolve,
                p.rays,
                p.peak_memory,
                p.batches.map_or(String::new(), |b| b.to_string())
            );
            for m in Metrics::NAMES {
                let _ = write!(s, ",{:.6e}", p.errors.get(m));
            }
            let e = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6e}"));
            let _ = write!(s, ",{},{}", e(p.estimated_rel_mse), e(p.estimated_rel_mse_bias));
            s.push('\n');
        }
    }
    s
}

/// The ratio at every path-tracing point: "<= x%" where pipe casting's
/// cheapest point already had less error (its time there bounds the
/// equal-error time from above), ">= x%" where its most expensive point
/// still had more (a bound from below).
/// Each scene's ratios at every path-tracing point (`ratios` picks a metric's).
fn ladder_table(
    config: &BenchConfig,
    runs: &[SceneRun],
    analyses: &[SceneAnalysis],
    metric: &str,
    ratios: impl Fn(&SceneAnalysis) -> &[Option<Ratio>],
) -> String {
    let mut s = format!("{metric} ratio at each path-tracing point of the ladder (spp), the points pipe casting's curve does not bracket as bounds:\n\n| # | scene |");
    for spp in &config.ladder {
        let _ = write!(s, " {spp} |");
    }
    s += "\n| --- | --- |";
    s += &" --- |".repeat(config.ladder.len());
    s.push('\n');
    for (run, a) in runs.iter().zip(analyses) {
        let _ = write!(s, "| {} | {} |", run.number, run.name);
        for spp in &config.ladder {
            let cell = a.path.iter().position(|c| c.spp == *spp).and_then(|i| ratios(a)[i]);
            let text = match cell {
                Some(Ratio::Exact(r)) => format!("{:.0}%", 100.0 * r),
                Some(Ratio::AtMost(r)) => format!("<= {:.0}%", 100.0 * r),
                Some(Ratio::AtLeast(r)) => format!(">= {:.0}%", 100.0 * r),
                None => "-".into(),
            };
            let _ = write!(s, " {text} |");
        }
        s.push('\n');
    }
    s.push('\n');
    s
}

/// Each render's own relative-MSE estimate (render/estimate.rs) over its
/// measured relative MSE, per method, scene and spp (the mean over
/// repeats of each). The measured error includes the reference's own
/// variance, which the table takes out, from the measured errors alone: at
/// n spp the path tracer's is V / n + V / N for a reference of N spp, so
/// the reference's V / N is its error times n / (N + n), taken as the mean
/// over the path tracer's points from 16 spp on.
fn estimate_table(config: &BenchConfig, runs: &[SceneRun]) -> String {
    let ladder: Vec<u32> = config.ladder.iter().copied().filter(|&spp| spp >= 2).collect();
    let mut s = String::from("The renderers' own error estimates: estimated relative MSE over measured (less the reference's own variance, from the path tracer's measured errors), mean over repeats:\n\n| method | # | scene |");
    for spp in &ladder {
        let _ = write!(s, " {spp} |");
    }
    s += "\n| --- | --- | --- |";
    s += &" --- |".repeat(ladder.len());
    s.push('\n');
    let mut ratios = Vec::new();
    for method in ["path", "pipe"] {
        for run in runs {
            let n_ref = run.reference_spp.max(1) as f64;
            let at = |method: &str, spp: u32| -> Vec<&Point> {
                run.points.iter().filter(|p| !p.sweep && p.method == method && p.spp == spp).collect()
            };
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
            let shares: Vec<f64> = run
                .points
                .iter()
                .filter(|p| !p.sweep && p.method == "path" && p.spp >= 16)
                .map(|p| p.errors.pixel.rel_mse * p.spp as f64 / (n_ref + p.spp as f64))
                .collect();
            let reference_variance = mean(&shares);
            let _ = write!(s, "| {method} | {} | {} |", run.number, run.name);
            for &spp in &ladder {
                let points = at(method, spp);
                let estimated: Vec<f64> = points.iter().filter_map(|p| p.estimated_rel_mse).collect();
                let measured: Vec<f64> = points.iter().map(|p| p.errors.pixel.rel_mse - reference_variance).collect();
                if estimated.is_empty() || mean(&measured) <= 0.0 {
                    s += " - |";
                    continue;
                }
                let r = mean(&estimated) / mean(&measured);
                ratios.push((method, r));
                let _ = write!(s, " {r:.2} |");
            }
            s.push('\n');
        }
    }
    for method in ["path", "pipe"] {
        let mut r: Vec<f64> = ratios.iter().filter(|(m, _)| *m == method).map(|(_, r)| *r).collect();
        r.sort_by(f64::total_cmp);
        let within = r.iter().filter(|&&x| (1.0 / 1.5..=1.5).contains(&x)).count();
        if let (Some(lo), Some(hi)) = (r.first(), r.last()) {
            let _ = write!(
                s,
                "\n{method}: {within} of {} within a factor of 1.5; median {:.2}, range {lo:.2} to {hi:.2}.",
                r.len(),
                r[r.len() / 2]
            );
        }
    }
    s += "\n\n";
    s
}

/// `--method auto` at a target error against the best fixed choice in
/// hindsight (of the ladder's two curves, path tracing's and pipe casting's
/// at the ladder's settings, the one whose mean relative MSE reaches the
/// target first, by the thesis's interpolation; a bound where the curve
/// does not bracket it) and against each fixed method given the same
/// `--target-error`. Auto's time includes its pilots and any race.
fn auto_table(runs: &[SceneRun], analyses: &[SceneAnalysis]) -> String {
    let Some(first) = runs.iter().find_map(|r| r.auto.as_ref()) else {
        return String::new();
    };
    let mut s = format!(
        "`--method auto` with `--target-error` at path tracing's measured relative MSE at {} spp (seed 1, `--spp {}`), its time (pilots included) against the best fixed choice in hindsight (the ladder's curve that reaches the target first; `<=`/`>=` where a curve does not bracket it) and against each fixed method given the same `--target-error` (seconds, and measured error over the target):\n\n",
        first.target_spp, first.spp_limit
    );
    s += "| # | scene | target | auto's choice | pilots s | auto s | spp, stopped by | measured / target | ladder: path s | ladder: pipe s | best | auto / best | `--target-error`: path s | pipe s | auto / better of them |\n";
    s += "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
    let (mut ratios, mut fixed_ratios) = (Vec::new(), Vec::new());
    let (mut within, mut total) = (0, 0);
    let bound = |r: Option<Ratio>, f: &dyn Fn(f64) -> String| match r {
        Some(Ratio::Exact(t)) => f(t),
        Some(Ratio::AtMost(t)) => format!("<= {}", f(t)),
        Some(Ratio::AtLeast(t)) => format!(">= {}", f(t)),
        None => "-".into(),
    };
    for (run, a) in runs.iter().zip(analyses) {
        let Some(auto) = &run.auto else { continue };
        let reach =
            |c: &[CurveStat]| bounded_ratios(&[CurvePoint { seconds: 1.0, error: auto.target }], &curve(c, REL_MSE))[0];
        let value = |r: Ratio| match r {
            Ratio::Exact(t) | Ratio::AtMost(t) | Ratio::AtLeast(t) => t,
        };
        let (path, pipe) = (reach(&a.path), reach(&a.pipe));
        let best = [("path", path), ("pipe", pipe)]
            .into_iter()
            .filter_map(|(m, r)| r.map(|r| (m, r)))
            .min_by(|x, y| value(x.1).total_cmp(&value(y.1)));
        // A bound on the best time is the opposite bound on auto over it.
        let ratio = best.map(|(_, r)| match r {
            Ratio::Exact(t) => Ratio::Exact(auto.seconds / t),
            Ratio::AtMost(t) => Ratio::AtLeast(auto.seconds / t),
            Ratio::AtLeast(t) => Ratio::AtMost(auto.seconds / t),
        });
        if let Some(Ratio::Exact(r)) = ratio {
            ratios.push(r);
        }
        let fixed = |m: &str| {
            auto.fixed
                .iter()
                .find(|f| f.method == m)
                .map_or("-".into(), |f| format!("{:.3} ({:.2})", f.seconds, f.rel_mse / auto.target))
        };
        let better = auto.fixed.iter().map(|f| f.seconds).fold(f64::INFINITY, f64::min);
        if better.is_finite() {
            fixed_ratios.push(auto.seconds / better);
        }
        let measured = auto.errors.pixel.rel_mse / auto.target;
        total += 1;
        within += (measured <= 1.5) as usize;
        let _ = writeln!(
            s,
            "| {} | {} | {:.3e} | {} | {:.3} | {:.3} | {}, {} | {measured:.2} | {} | {} | {} | {} | {} | {} | {} |",
            run.number,
            run.name,
            auto.target,
            match &auto.abandoned {
                Some(a) => format!("path (abandoned {a})"),
                None => auto.choice.clone(),
            },
            auto.pilot_seconds,
            auto.seconds,
            auto.spp,
            auto.stopped_by,
            bound(path, &|t| format!("{t:.3}")),
            bound(pipe, &|t| format!("{t:.3}")),
            best.map_or("-", |b| b.0),
            bound(ratio, &|r| format!("{:.0}%", 100.0 * r)),
            fixed("path"),
            fixed("pipe"),
            if better.is_finite() { format!("{:.0}%", 100.0 * auto.seconds / better) } else { "-".into() }
        );
    }
    let _ = writeln!(
        s,
        "\nAuto over the best fixed choice in hindsight: mean {}, median {} over the {} scenes where both are exact; over the better fixed method given the same `--target-error`: mean {}, median {}; auto's measured error within 1.5x of the target on {within} of {total}.\n",
        percent(mean(ratios.iter().copied())),
        percent(median(ratios.iter().copied())),
        ratios.len(),
        percent(mean(fixed_ratios.iter().copied())),
        percent(median(fixed_ratios.iter().copied())),
    );
    s
}

fn percent(r: Option<f64>) -> String {
    r.map_or("n/a".into(), |r| format!("{:.0}%", 100.0 * r))
}

fn summary(
    config: &BenchConfig,
    device: &str,
    runs: &[SceneRun],
    analyses: &[SceneAnalysis],
    results: &Results,
) -> String {
    let mut s = String::from("# pipecast bench: pipe casting against path tracing\n\n");
    let _ = writeln!(s, "- command: `{}`", config.command);
    let _ = writeln!(s, "- build: {}", crate::build::describe());
    let _ = writeln!(s, "- device: {device}");
    let by = |source: &str| -> Vec<usize> {
        runs.iter().filter(|r| r.reference_source == source).map(|r| r.number).collect()
    };
    let _ = writeln!(
        s,
        "- images {}x{}, spp ladder {:?}, {} repeat(s) with seeds 1..{}; references: Mitsuba 3's for scenes {:?}, path-traced at {} spp for {:?}, given for {:?}",
        config.width,
        config.height,
        config.ladder,
        config.repeats,
        config.repeats,
        by("mitsuba"),
        config.reference_spp,
        by("path"),
        by("file")
    );
    let _ = writeln!(
        s,
        "- pipe casting on the ladder at grid {}, joint normals {}, jittered cells {}, {} camera sample(s) per path, final gather {}, short segments {}; grid sweep {:?} at the time path tracing takes for {} spp\n",
        match config.pipe.grid {
            crate::render::pipe::Grid::Cells(g) => g.to_string(),
            crate::render::pipe::Grid::Adaptive => format!(
                "adaptive (first-vertex cells of {} pixels, growth {} per vertex)",
                config.pipe.cell_pixels.map_or("auto".to_string(), |p| p.to_string()),
                config.pipe.cell_growth
            ),
            _ => "auto (from the image size, spp and depth)".into(),
        },
        if config.pipe.joint_normals { "on" } else { "off" },
        if config.pipe.jitter { "on" } else { "off" },
        config.pipe.camera_samples.map_or("auto (2 x the light depth, at most 16)".to_string(), |k| k.to_string()),
        if config.pipe.gather { "on" } else { "off" },
        if config.pipe.short_segments > 0.0 {
            format!("within {} cell sides", config.pipe.short_segments)
        } else {
            "off".to_string()
        },
        config.grid_sweep,
        config.sweep_spp
    );
    s += "The ratio is the thesis's (section 6.1): for each path-tracing point of the ladder (the mean over repeats), the time pipe casting needs for the same L2 RGB error, by linear interpolation between its two bracketing points, over path tracing's time; then the mean over the points pipe casting brackets. Below 100% pipe casting is faster. The spread is the standard deviation of the same mean taken repeat by repeat. \"Wins down to\" is the lowest path-tracing L2 RGB at which pipe casting is still faster; \"loses from\" the highest at which it is not (its bias floor shows as path-tracing points it cannot bracket).\n\n";
    s += "The relative-MSE ratio is the same construction on relative MSE (each pixel's squared error over its reference value squared, which weighs dark regions as much as bright ones, where L2 RGB is dominated by the brightest pixels and edges).\n\n";
    s += "| # | scene | depth | ratio (L2 RGB) | spread | points | ratio (rel MSE) | points (rel MSE) | wins down to | loses from | best grid | pipe peak MiB | path s/spp | pipe s/spp |\n";
    s += "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
    for (run, a) in runs.iter().zip(analyses) {
        let defined = a.ratios.iter().flatten().count();
        let rel_defined = a.rel_mse_bounded.iter().filter(|r| matches!(r, Some(Ratio::Exact(_)))).count();
        let e = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3e}"));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.0}% | {}/{} | {} | {}/{} | {} | {} | {} | {:.0} | {:.4} | {:.4} |",
            run.number,
            run.name,
            run.depth,
            percent(a.ratio),
            100.0 * a.ratio_spread,
            defined,
            a.ratios.len(),
            percent(a.rel_mse_ratio),
            rel_defined,
            a.rel_mse_bounded.len(),
            e(a.floor.wins_down_to),
            e(a.floor.loses_from),
            a.best_grid.map_or("-".into(), |g| g.to_string()),
            a.pipe_peak_memory as f64 / (1 << 20) as f64,
            a.path_seconds_per_spp,
            a.pipe_seconds_per_spp
        );
    }
    let unbracketed = |of: &dyn Fn(&SceneAnalysis) -> &[Option<Ratio>]| {
        analyses.iter().flat_map(of).filter(|r| !matches!(r, Some(Ratio::Exact(_)))).count()
    };
    let dropped = unbracketed(&|a| &a.bounded);
    let rel_dropped = unbracketed(&|a| &a.rel_mse_bounded);
    let total: usize = analyses.iter().map(|a| a.bounded.len()).sum();
    let _ = writeln!(
        s,
        "\nSuite: mean ratio {}, median {} over the bracketed points (thesis: 52% mean, 34% to 77%; the project's target: at most 15% mean, no scene above 50%, by both metrics); {dropped} of {total} path-tracing points are not bracketed and appear below as bounds.\n",
        percent(results.suite_mean_ratio),
        percent(results.suite_median_ratio)
    );
    let _ = writeln!(
        s,
        "Relative MSE: suite mean ratio {}, median {} over the bracketed points; {rel_dropped} of {total} points are not bracketed and appear below as bounds.\n",
        percent(results.suite_mean_rel_mse_ratio),
        percent(results.suite_median_rel_mse_ratio)
    );
    s += &ladder_table(config, runs, analyses, "L2 RGB", |a| &a.bounded);
    s += &ladder_table(config, runs, analyses, "Relative-MSE", |a| &a.rel_mse_bounded);
    s += &estimate_table(config, runs);
    s += &auto_table(runs, analyses);
    s += "Files: `results.json` (every point and this analysis), `points.csv`, `plots/NN-*.svg` (each metric against time and against spp; pipe casting green, path tracing red; bars span the repeats), `plots/grid-sweep.svg`.\n";
    s
}

/// Axis range over positive values, in log10.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v.log10());
        hi = hi.max(v.log10());
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A plotted point: x, y, and the ends of its bar.
type Plotted = (f64, f64, f64, f64);

/// One log-log panel at (x, y) of `series`: (colour, points).
fn panel(x: f64, y: f64, title: &str, xlabel: &str, series: &[(&str, Vec<Plotted>)]) -> String {
    let (w, h, m) = (300.0, 200.0, 40.0);
    let (x0, x1) = log_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let (y0, y1) = log_range(series.iter().flat_map(|s| s.1.iter().flat_map(|p| [p.2, p.3])));
    let px = |v: f64| x + m + (v.max(1e-300).log10() - x0) / (x1 - x0) * (w - 1.5 * m);
    let py = |v: f64| y + h - m + (v.max(1e-300).log10() - y0) / (y1 - y0) * (-(h - 1.5 * m));
    let mut s = format!(
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#999"/>"##,
        x + m,
        y + 0.5 * m,
        w - 1.5 * m,
        h - 1.5 * m
    );
    let _ = write!(s, r#"<text x="{:.1}" y="{:.1}" font-size="12">{title}</text>"#, x + m, y + 0.4 * m);
    let _ = write!(s, r#"<text x="{:.1}" y="{:.1}" font-size="10">{xlabel} (log)</text>"#, x + m, y + h - 0.25 * m);
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-size="9">{:.2e}</text><text x="{:.1}" y="{:.1}" font-size="9">{:.2e}</text>"#,
        x + 2.0,
        y + 0.5 * m + 9.0,
        10f64.powf(y1),
        x + 2.0,
        y + h - m,
        10f64.powf(y0)
    );
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-size="9">{:.3}</text><text x="{:.1}" y="{:.1}" font-size="9" text-anchor="end">{:.3}</text>"#,
        x + m,
        y + h - m + 11.0,
        10f64.powf(x0),
        x + w - 0.5 * m,
        y + h - m + 11.0,
        10f64.powf(x1)
    );
    for (color, pts) in series {
        let line: Vec<String> = pts.iter().map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1))).collect();
        let _ = write!(s, r#"<polyline fill="none" stroke="{color}" stroke-width="1.5" points="{}"/>"#, line.join(" "));
        for p in pts {
            let _ = write!(
                s,
                r#"<line x1="{0:.1}" x2="{0:.1}" y1="{1:.1}" y2="{2:.1}" stroke="{color}"/><circle cx="{0:.1}" cy="{3:.1}" r="2" fill="{color}"/>"#,
                px(p.0),
                py(p.2),
                py(p.3),
                py(p.1)
            );
        }
    }
    s
}

const PATH_RED: &str = "#d62728";
const PIPE_GREEN: &str = "#2ca02c";

fn scene_plot(run: &SceneRun, a: &SceneAnalysis) -> String {
    let (w, h) = (600.0, 200.0 * Metrics::NAMES.len() as f64 + 30.0);
    let mut s =
        format!(r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif">"#);
    let _ = write!(
        s,
        r#"<text x="10" y="18" font-size="14">{} {}: error against time and spp; path tracing red, pipe casting green (ratio {})</text>"#,
        run.number,
        run.name,
        percent(a.ratio)
    );
    for (i, name) in Metrics::NAMES.iter().enumerate() {
        let y = 30.0 + 200.0 * i as f64;
        let series = |c: &[CurveStat], by_time: bool| -> Vec<Plotted> {
            c.iter().map(|p| (if by_time { p.seconds } else { p.spp as f64 }, p.mean[i], p.min[i], p.max[i])).collect()
        };
        s += &panel(
            0.0,
            y,
            &format!("{name} vs time"),
            "seconds",
            &[(PATH_RED, series(&a.path, true)), (PIPE_GREEN, series(&a.pipe, true))],
        );
        s += &panel(
            300.0,
            y,
            &format!("{name} vs spp"),
            "spp",
            &[(PATH_RED, series(&a.path, false)), (PIPE_GREEN, series(&a.pipe, false))],
        );
    }
    s + "</svg>\n"
}

fn sweep_plot(runs: &[SceneRun], analyses: &[SceneAnalysis]) -> String {
    let cols = 3usize;
    let rows = runs.len().div_ceil(cols).max(1);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif">"#,
        300 * cols,
        200 * rows + 30
    );
    s += r#"<text x="10" y="18" font-size="14">Pipe casting's L2 RGB at fixed time against the grid (cells per axis)</text>"#;
    for (k, (run, a)) in runs.iter().zip(analyses).enumerate() {
        let pts: Vec<Plotted> = a.sweep.iter().map(|&(g, e)| (g as f64, e, e, e)).collect();
        let (x, y) = (300.0 * (k % cols) as f64, 30.0 + 200.0 * (k / cols) as f64);
        s += &panel(x, y, &format!("{} {}", run.number, run.name), "grid", &[(PIPE_GREEN, pts)]);
    }
    s + "</svg>\n"
}
