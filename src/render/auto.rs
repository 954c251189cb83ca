//! `--method auto`: pipecast chooses the method, and pipe casting's cells,
//! for the user's `--time` or `--target-error`. A short pilot of each
//! candidate measures its time per sample and its own error estimate
//! (`estimate.rs`: a variance part falling as 1/spp and, for pipe casting,
//! a squared-bias part); each candidate's error after t seconds is then
//! modelled as
//!
//!   error(t) = bias^2 + v tau / t,
//!
//! with tau its seconds per sample and v its variance part times the
//! pilot's spp (one sample's variance). A pilot's few samples overstate
//! pipe casting's bias (its sparse joints are biased, and the estimate is
//! the path tracer's noise more than anything), so the pilots choose with
//! the variance alone: the candidate that reaches the target first (or,
//! with no target or none that reaches it, whose modelled error is least
//! at the time budget or at `--spp`), pipe casting's forecast taken at
//! `PIPE_MARGIN` times (its variance-only forecast is optimistic). A
//! pipe-casting choice then renders
//! as a race: between its steps it forecasts again from its own estimate,
//! bias included once it stands out of its noise, and it is abandoned for
//! the path tracer as soon as the path tracer would finish first (or, with
//! `--time` alone, end more accurate). docs/error-estimate.md gives the
//! rule and its measured record.

use super::estimate::ErrorEstimate;
use super::gpu_scene::GpuScene;
use super::pipe::{auto_cell_pixels, Grid, PipeSettings};
use super::stop::StopReason;
use super::{Abort, Method, Progress, RenderSettings, RenderStats, Renderer};
use crate::gpu::Gpu;
use crate::image::Image;
use crate::scene::Camera;
use anyhow::{bail, Result};

/// Each candidate's pilot: this share of the budget (`--time`, or the path
/// tracer's predicted time to `--target-error`; three candidates: a tenth
/// of it in all). A pilot takes at least two samples.
pub const PILOT_SHARE: f64 = 0.03;
/// The path tracer's pilot with `--target-error` alone, in samples per
/// pixel: it sets the other pilots' budget.
pub const PILOT_SPP: u32 = 4;
/// The fewest samples of any pilot: a first step of two (the fewest an
/// error estimate needs) and two more (steps keep the halves equal), whose
/// time is the time per sample without the render's setup (`Timing`).
pub const PILOT_MIN_SPP: u32 = 4;
/// The fewest `--spp` auto accepts: two pilots' worth.
pub const MIN_SPP: u32 = 2 * PILOT_SPP;
/// The standard errors a pilot's squared-bias estimate must exceed to count.
pub const BIAS_SIGNIFICANCE: f64 = 2.0;
/// The share of the path tracer's forecast time a pipe-casting race runs
/// before it may be abandoned. Pipe casting's bias falls with its samples
/// at first (sparse joints are biased: on suite scene 2's ladder its
/// squared-bias estimate was 1.2e-3 to 1.8e-3 at 2 to 8 spp and 6e-5 to
/// 3.1e-4 from 16 spp on: the `--method auto` run of docs/results.md), and a
/// development build that judged the race from the start gave scene 2 up
/// at 8 spp on a target (5.9e-4) that the race, with the grace, reaches at
/// 42 spp: 6.5 s with the pilots, against 9.9 s for the path tracer given
/// the same target (same run). The price: where pipe casting does lose,
/// auto takes up to this much longer than the path tracer alone, pilots
/// apart.
pub const RACE_GRACE: f64 = 0.25;
/// The factor by which the choice inflates pipe casting's forecast time
/// (and, with `--time` alone, its forecast error) against the path
/// tracer's. The variance-only forecast leaves out the bias pipe casting
/// shows as its joints fill, and its per-step graph passes: on the suite
/// at 128x128 (the `--method auto` runs at commits 534f7e4 and 6ea941f,
/// docs/results.md), the chosen pipe candidate's render took 1.14 to 3.42 times
/// its forecast, median 1.86.
/// Chosen on the suite; the held-out run at 256x256 is its check.
pub const PIPE_MARGIN: f64 = 2.0;
/// A second pipe-casting candidate is piloted only when its cells differ
/// from the first's by more than this factor.
pub const CELL_STEP: f32 = 1.2;

/// One method and its settings, tried by a pilot.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub method: Method,
    /// How the choice names it: "path", "pipe (cells 1.50 px)".
    pub label: String,
}

impl Candidate {
    pub fn path() -> Candidate {
        Candidate { method: Method::Path, label: "path".into() }
    }

    /// Pipe casting's adaptive grid with first-vertex cells sized, as
    /// `--cell-pixels auto` sizes them, for a render of `spp` samples per
    /// pixel of `settings`' image (its defaults otherwise).
    pub fn pipe_for(settings: &RenderSettings, spp: u32) -> Candidate {
        let c = auto_cell_pixels(settings.width as u64 * settings.height as u64, spp.max(1));
        Candidate {
            method: Method::Pipe(PipeSettings {
                grid: Grid::Adaptive,
                cell_pixels: Some(c),
                ..PipeSettings::default()
            }),
            label: format!("pipe (cells {c:.2} px)"),
        }
    }

    fn cell_pixels(&self) -> Option<f32> {
        match &self.method {
            Method::Pipe(p) => p.cell_pixels,
            Method::Path => None,
        }
    }
}

/// What a pilot measured, and what the model predicts from it for the rest
/// of the budget.
#[derive(Clone, Debug)]
pub struct Pilot {
    pub candidate: Candidate,
    pub spp: u32,
    pub seconds: f64,
    pub estimate: ErrorEstimate,
    pub prediction: Prediction,
}

/// A candidate's time: `setup` seconds (buffers, tables) and `per_spp` a
/// sample, from the pilot's steps: the time per sample over all but the
/// first step, the setup what the first step took beyond it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    pub setup: f64,
    pub per_spp: f64,
}

impl Timing {
    /// From (spp done, seconds since the render began) after each step;
    /// with one step, all of its time per sample.
    pub fn from_steps(steps: &[(u32, f64)]) -> Option<Timing> {
        let (&(n0, t0), &(n1, t1)) = (steps.first()?, steps.last()?);
        if n1 > n0 {
            let per_spp = (t1 - t0).max(0.0) / (n1 - n0) as f64;
            Some(Timing { setup: (t0 - per_spp * n0 as f64).max(0.0), per_spp })
        } else {
            Some(Timing { setup: 0.0, per_spp: t1 / n1.max(1) as f64 })
        }
    }
}

impl Pilot {
    /// The pilot's figures and forecast, in one line.
    pub fn summary(&self) -> String {
        let f = &self.prediction;
        format!(
            "{} spp in {:.6} s; {:.6} s + {:.6} s/spp; variance {:.6e}/spp; bias^2 {:.6e} +- {:.1e}; predicted by variance {:.6e} at {} spp in {:.3} s",
            self.spp,
            self.seconds,
            f.timing.setup,
            f.timing.per_spp,
            f.variance,
            self.estimate.rel_mse_bias,
            self.estimate.rel_mse_bias_error,
            f.error,
            f.spp,
            f.seconds
        )
    }
}

/// The model's forecast for one candidate given the rest of the budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    pub timing: Timing,
    /// One sample's relative-MSE variance (the pilot's variance part times
    /// its spp) and the squared bias (at least 0).
    pub variance: f64,
    pub bias: f64,
    /// The samples the rest of the budget would take, their time and their
    /// modelled relative MSE; whether that reaches the target.
    pub spp: u32,
    pub seconds: f64,
    pub error: f64,
    pub reaches_target: bool,
}

/// The model (module docs) for a candidate whose pilot made `estimate`
/// at `timing`, given at most `spp_limit` samples, `seconds_left` of a time
/// budget and `target`.
pub fn predict(
    estimate: &ErrorEstimate,
    timing: Timing,
    spp_limit: u32,
    seconds_left: Option<f64>,
    target: Option<f64>,
) -> Prediction {
    let variance = estimate.rel_mse_variance.max(0.0) * estimate.spp as f64;
    // A pilot's squared bias is mostly the path tracer's noise (on the
    // Cornell box at 2 to 6 spp its spread over seeds is 2 to 4.5 times the
    // bias itself): it counts only where it is more than BIAS_SIGNIFICANCE
    // standard errors, so that noise alone never rules pipe casting out.
    let significant = estimate.rel_mse_bias > BIAS_SIGNIFICANCE * estimate.rel_mse_bias_error;
    let bias = if significant { estimate.rel_mse_bias } else { 0.0 };
    let by_time =
        seconds_left.map_or(f64::INFINITY, |s| ((s - timing.setup) / timing.per_spp.max(1e-12)).floor().max(1.0));
    let affordable = by_time.min(spp_limit as f64);
    let needed = target.map(|e| if e > bias { (variance / (e - bias)).ceil().max(1.0) } else { f64::INFINITY });
    let spp = needed.map_or(affordable, |n| n.min(affordable)).max(1.0);
    Prediction {
        timing,
        variance,
        bias,
        spp: spp.min(u32::MAX as f64) as u32,
        seconds: timing.setup + spp * timing.per_spp,
        error: bias + variance / spp,
        reaches_target: needed.is_some_and(|n| n <= affordable),
    }
}

/// The candidate to render with: of those that reach the target, the
/// quickest; else the least modelled error (None for no predictions).
pub fn choose(predictions: &[Prediction]) -> Option<usize> {
    let quickest = (0..predictions.len())
        .filter(|&i| predictions[i].reaches_target)
        .min_by(|&a, &b| predictions[a].seconds.total_cmp(&predictions[b].seconds));
    quickest.or_else(|| (0..predictions.len()).min_by(|&a, &b| predictions[a].error.total_cmp(&predictions[b].error)))
}

/// The pilots, the choice, and how to render the rest.
#[derive(Clone, Debug)]
pub struct Choice {
    pub pilots: Vec<Pilot>,
    pub chosen: usize,
    /// The pilots' rendering time in all (kernels compiled apart).
    pub pilot_seconds: f64,
    /// The settings of the rest of the render: the user's, with what is
    /// left of `--time`.
    pub settings: RenderSettings,
    /// The chosen candidate's pilot, when it already met the target: the
    /// render (`pilot_seconds` then counts the other pilots alone).
    pub finished: Option<(Image, RenderStats)>,
}

/// Checks that `settings` suit `--method auto`.
pub fn validate(settings: &RenderSettings) -> Result<()> {
    settings.validate()?;
    if settings.time.is_none() && settings.target_error.is_none() {
        bail!("the automatic method needs a time or a target_error: it chooses the method that reaches the error first or is most accurate in the time");
    }
    if settings.spp < MIN_SPP {
        bail!("the automatic method needs spp of at least {MIN_SPP} (it is the most samples the render may take; the pilots take {PILOT_SPP} or more)");
    }
    Ok(())
}

/// Both methods' renderers for `pilot` (the path tracer, and pipe casting
/// at its defaults until a candidate sets it), each warmed up on one
/// sample of an 8x8 image so that no pilot pays for what a driver compiles
/// at a kernel's first dispatch (lavapipe does), which would make the
/// first pilot's method look slower.
pub fn renderers<'a>(
    gpu: &'a Gpu,
    scene: &'a GpuScene,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<(Renderer<'a>, Renderer<'a>)> {
    let tracer = Renderer::new(gpu, scene, Method::Path)?;
    let caster = Renderer::new(gpu, scene, Method::Pipe(PipeSettings::default()))?;
    let tiny = RenderSettings { width: 8, height: 8, spp: 1, time: None, target_error: None, ..settings.clone() };
    for r in [&tracer, &caster] {
        r.render(camera, &tiny, |_| {})?;
    }
    Ok((tracer, caster))
}

/// Pilots every candidate on `tracer` (the path tracer's kernels) and
/// `caster` (pipe casting's, whose settings each pipe candidate sets) and
/// chooses among them. Each pilot runs for `PILOT_SHARE` of a budget (at
/// least `PILOT_MIN_SPP` samples): of `--time`, or with `--target-error` alone of the
/// time the path tracer, piloted first for `PILOT_SPP` samples, is
/// predicted to take. The pilots render with the render's seed and `--spp`
/// (their images are dropped).
pub fn pilot<'a>(
    tracer: &Renderer<'a>,
    caster: &mut Renderer<'a>,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<Choice> {
    validate(settings)?;
    let mut measured: Vec<(Candidate, u32, f64, ErrorEstimate, Timing)> = Vec::new();
    let mut finished = None;
    let mut budget = settings.time;
    // The path tracer first; then pipe casting with cells sized for the
    // samples the path tracer is forecast to take (more than pipe casting
    // will need), then for those the first pipe pilot forecasts for
    // itself, unless its cells would be within CELL_STEP of the first's.
    let mut next = Some(Candidate::path());
    while let Some(candidate) = next.take() {
        // Steps of two samples, then what fits in the pilot's share (with
        // none, the path tracer's PILOT_SPP).
        let (time, min_spp) = match budget {
            Some(t) => (PILOT_SHARE * t, PILOT_MIN_SPP),
            None => (0.0, PILOT_SPP),
        };
        let pilot_settings =
            RenderSettings { time: Some(time.max(1e-9)), target_error: None, min_spp, ..settings.clone() };
        let renderer = select(tracer, caster, &candidate.method)?;
        let start = std::time::Instant::now();
        let mut steps = Vec::new();
        let (image, mut stats) =
            renderer.render(camera, &pilot_settings, |p| steps.push((p.spp, start.elapsed().as_secs_f64())))?;
        let (Some(estimate), Some(timing)) = (stats.estimate, Timing::from_steps(&steps)) else {
            bail!(
                "the automatic method's {} pilot took {} spp, too few for an error estimate",
                candidate.label,
                stats.spp
            );
        };
        let variance_only = ErrorEstimate { rel_mse_bias: 0.0, ..estimate };
        let forecast = predict(&variance_only, timing, settings.spp, settings.time, settings.target_error);
        budget = budget.or(Some(forecast.seconds));
        next = match measured.len() {
            0 => Some(Candidate::pipe_for(settings, forecast.spp)),
            1 => {
                let second = Candidate::pipe_for(settings, forecast.spp);
                let (a, b) = (candidate.cell_pixels().unwrap_or(1.0), second.cell_pixels().unwrap_or(1.0));
                (a.max(b) > CELL_STEP * a.min(b)).then_some(second)
            }
            _ => None,
        };
        measured.push((candidate, stats.spp, stats.seconds, estimate, timing));
        // A pilot that meets the target is the render: no other candidate
        // could take less time than has been spent.
        if settings.target_error.is_some_and(|t| estimate.rel_mse() <= t) {
            stats.stopped = StopReason::TargetError;
            finished = Some((image, stats));
            break;
        }
    }
    let finishing = finished.as_ref().map_or(0.0, |(_, s)| s.seconds);
    let pilot_seconds: f64 = measured.iter().map(|m| m.2).sum::<f64>() - finishing;
    let seconds_left = settings.time.map(|t| (t - pilot_seconds).max(0.0));
    // The choice by variance alone (the module's docs): the bias is the
    // race's to judge.
    let pilots: Vec<Pilot> = measured
        .into_iter()
        .map(|(candidate, spp, seconds, estimate, timing)| {
            let variance_only = ErrorEstimate { rel_mse_bias: 0.0, ..estimate };
            let prediction = predict(&variance_only, timing, settings.spp, seconds_left, settings.target_error);
            Pilot { candidate, spp, seconds, estimate, prediction }
        })
        .collect();
    // Pipe casting's forecasts, judged with PIPE_MARGIN.
    let predictions: Vec<Prediction> = pilots
        .iter()
        .map(|p| match p.candidate.method {
            Method::Path => p.prediction,
            Method::Pipe(_) => Prediction {
                seconds: PIPE_MARGIN * p.prediction.seconds,
                error: PIPE_MARGIN * p.prediction.error,
                ..p.prediction
            },
        })
        .collect();
    let chosen = if finished.is_some() { pilots.len() - 1 } else { choose(&predictions).expect("a candidate") };
    // What is left of the budget; a budget the pilots spent still gets the
    // chosen method's first step.
    let time = seconds_left.map(|s| s.max(1e-3));
    Ok(Choice { pilots, chosen, pilot_seconds, settings: RenderSettings { time, ..settings.clone() }, finished })
}

/// The renderer of `method`: `tracer`, or `caster` set to its settings.
fn select<'r, 'a>(tracer: &'r Renderer<'a>, caster: &'r mut Renderer<'a>, method: &Method) -> Result<&'r Renderer<'a>> {
    match method {
        Method::Path => Ok(tracer),
        Method::Pipe(_) => {
            caster.set_method(method.clone())?;
            Ok(caster)
        }
    }
}

/// What the render after the pilots did.
pub struct Outcome {
    pub image: Image,
    /// The method that made the image, and that render's figures (add
    /// `Choice::pilot_seconds` and the abandoned race's seconds for the
    /// whole).
    pub method: Method,
    pub stats: RenderStats,
    pub abandoned: Option<Abandoned>,
}

/// A pipe-casting race abandoned for the path tracer.
#[derive(Clone, Debug)]
pub struct Abandoned {
    pub label: String,
    pub spp: u32,
    pub seconds: f64,
}

impl Abandoned {
    pub fn describe(&self) -> String {
        format!("{} at {} spp after {:.2} s", self.label, self.spp, self.seconds)
    }
}

impl Outcome {
    /// The seconds of the race abandoned, if any.
    pub fn race_seconds(&self) -> f64 {
        self.abandoned.as_ref().map_or(0.0, |a| a.seconds)
    }
}

/// Renders the rest of the budget with the chosen candidate on `pilot`'s
/// renderers (or returns the pilot that met the target). A pipe-casting
/// candidate races: it is abandoned for the path tracer, with what is left
/// of `--time`, once its own forecast loses to the path tracer's.
pub fn render<'a>(
    tracer: &Renderer<'a>,
    caster: &mut Renderer<'a>,
    camera: &Camera,
    choice: &Choice,
    mut progress: impl FnMut(&Progress),
) -> Result<Outcome> {
    let chosen = &choice.pilots[choice.chosen];
    let method = chosen.candidate.method.clone();
    if let Some((image, stats)) = &choice.finished {
        return Ok(Outcome { image: image.clone(), method, stats: stats.clone(), abandoned: None });
    }
    let Method::Pipe(_) = method else {
        let (image, stats) = tracer.render(camera, &choice.settings, &mut progress)?;
        return Ok(Outcome { image, method, stats, abandoned: None });
    };
    let path = choice.pilots.iter().find(|p| matches!(p.candidate.method, Method::Path)).expect("a path pilot");
    let abort = race_abort(chosen, path, &choice.settings);
    let settings = RenderSettings { abort: Some(abort), ..choice.settings.clone() };
    let (image, stats) = select(tracer, caster, &chosen.candidate.method)?.render(camera, &settings, &mut progress)?;
    if stats.stopped != StopReason::Abandoned {
        return Ok(Outcome { image, method, stats, abandoned: None });
    }
    let time = choice.settings.time.map(|t| (t - stats.seconds).max(1e-3));
    let rest = RenderSettings { time, ..choice.settings.clone() };
    let (image, path_stats) = tracer.render(camera, &rest, &mut progress)?;
    let abandoned = Abandoned { label: chosen.candidate.label.clone(), spp: stats.spp, seconds: stats.seconds };
    Ok(Outcome { image, method: Method::Path, stats: path_stats, abandoned: Some(abandoned) })
}

/// The race's test, after a grace of RACE_GRACE of the path tracer's
/// forecast time (or of what is left of `--time`, if less): with a target, abandon pipe casting when the samples
/// its own estimate says it still needs (bias counted once it exceeds
/// BIAS_SIGNIFICANCE standard errors) would take longer than the path
/// tracer's whole forecast render; with `--time` alone, when the path
/// tracer rendering what is left of the budget is forecast to end with
/// less error than pipe casting continuing.
fn race_abort(pipe: &Pilot, path: &Pilot, settings: &RenderSettings) -> Abort {
    let (timing, path_timing) = (pipe.prediction.timing, path.prediction.timing);
    let (path_seconds, path_variance) = (path.prediction.seconds, path.prediction.variance);
    let (spp_limit, target, time) = (settings.spp, settings.target_error, settings.time);
    let grace = RACE_GRACE * time.unwrap_or(f64::INFINITY).min(path_seconds);
    Abort(std::sync::Arc::new(move |done: u32, elapsed: f64, estimate: Option<&ErrorEstimate>| {
        let Some(e) = estimate.filter(|_| elapsed >= grace) else { return false };
        // What is left of the budget, plus the time of the samples done:
        // the forecast counts all the render's samples.
        let left = time.map(|t| (t - elapsed).max(0.0));
        let with_done = left.map(|l| l + done as f64 * timing.per_spp);
        let f = predict(e, Timing { setup: 0.0, ..timing }, spp_limit, with_done, target);
        match target {
            Some(_) => {
                let remaining =
                    if f.reaches_target { (f.spp - done.min(f.spp)) as f64 * timing.per_spp } else { f64::INFINITY };
                remaining > path_seconds
            }
            None => {
                let Some(left) = left else { return false };
                let path_spp =
                    ((left - path_timing.setup) / path_timing.per_spp.max(1e-12)).floor().min(spp_limit as f64);
                path_spp >= 1.0 && path_variance / path_spp < f.error
            }
        }
    }))
}

impl Choice {
    /// The pilots' figures and the choice, one line each, for the terminal.
    pub fn describe(&self, settings: &RenderSettings) -> String {
        let goal = match (settings.target_error, settings.time) {
            (Some(e), _) => format!("reach rel_mse {e:.2e}"),
            (None, Some(t)) => format!("least rel_mse in {t} s"),
            (None, None) => unreachable!("validate requires a time or a target_error"),
        };
        let mut out = format!(
            "pipecast: method auto: pilots of {} candidates in {:.2} s, to {goal} within {} spp:",
            self.pilots.len(),
            self.pilot_seconds,
            settings.spp
        );
        for (i, p) in self.pilots.iter().enumerate() {
            let f = &p.prediction;
            let outcome = match settings.target_error {
                Some(_) if f.reaches_target => format!("reaches it in {:.2} s ({} spp)", f.seconds, f.spp),
                Some(_) => format!("does not reach it: {:.2e} at {} spp", f.error, f.spp),
                None => format!("{:.2e} at {} spp", f.error, f.spp),
            };
            out += &format!(
                "\n  {} {:<22} {} spp in {:.2} s: {:.2} s + {:.4} s/spp, variance {:.2e}/spp, bias^2 {:.2e} +- {:.1e} (left to the race); {outcome}",
                if i == self.chosen { "*" } else { " " },
                p.candidate.label,
                p.spp,
                p.seconds,
                f.timing.setup,
                f.timing.per_spp,
                f.variance,
                p.estimate.rel_mse_bias,
                p.estimate.rel_mse_bias_error,
            );
        }
        let label = &self.pilots[self.chosen].candidate.label;
        out + &match self.finished {
            Some(_) => format!("\npipecast: method auto: the {label} pilot met the target; its image is the render"),
            None => {
                format!("\npipecast: method auto chose {label} (pipe casting's forecasts counted at {PIPE_MARGIN}x)")
            }
        }
    }

    /// (name, value) pairs for the EXR's metadata.
    pub fn pairs(&self) -> Vec<(String, String)> {
        let mut pairs = vec![
            ("auto_choice".to_string(), self.pilots[self.chosen].candidate.label.clone()),
            ("auto_pilot_seconds".into(), format!("{:.6}", self.pilot_seconds)),
        ];
        pairs.extend(self.pilots.iter().map(|p| (format!("auto_pilot {}", p.candidate.label), p.summary())));
        pairs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(spp: u32, variance: f64, bias: f64) -> ErrorEstimate {
        ErrorEstimate {
            spp,
            rel_mse_variance: variance,
            rel_mse_bias: bias,
            rel_mse_bias_error: bias.abs() / 4.0,
            ..ErrorEstimate::default()
        }
    }

    #[test]
    fn the_model_falls_as_one_over_time_to_the_bias() {
        // 4 spp in 2 s with a variance of 1e-2 at 4 spp: 4e-2 per sample.
        let e = estimate(4, 1e-2, 0.0);
        let half = Timing { setup: 0.0, per_spp: 0.5 };
        let p = predict(&e, half, 1000, None, Some(1e-3));
        assert_eq!((p.spp, p.reaches_target), (40, true));
        assert!((p.variance - 4e-2).abs() < 1e-15 && (p.error - 1e-3).abs() < 1e-15);
        assert_eq!(p.seconds, 20.0);
        // A bias of 5e-4 doubles the samples the variance must fall to.
        let p = predict(&estimate(4, 1e-2, 5e-4), half, 1000, None, Some(1e-3));
        assert_eq!(p.spp, 80);
        // A bias above the target never reaches it: the error at --spp.
        let p = predict(&estimate(4, 1e-2, 2e-3), half, 1000, None, Some(1e-3));
        assert!(!p.reaches_target && p.spp == 1000);
        assert!((p.error - (2e-3 + 4e-5)).abs() < 1e-15);
        // A time budget: 10 s left at 0.5 s/spp is 20 spp; the target
        // needs 40, so it is not reached; without a target it is the error
        // at 20 spp.
        let p = predict(&e, half, 1000, Some(10.0), Some(1e-3));
        assert!(!p.reaches_target && p.spp == 20);
        let p = predict(&e, half, 1000, Some(10.0), None);
        assert!(!p.reaches_target && p.spp == 20 && (p.error - 2e-3).abs() < 1e-15);
        // A setup of 4 s leaves 6 s of the 10: 12 spp, and 10 s in all.
        let p = predict(&e, Timing { setup: 4.0, per_spp: 0.5 }, 1000, Some(10.0), None);
        assert_eq!((p.spp, p.seconds), (12, 10.0));
        // A bias within two standard errors of nil counts as none.
        let noisy = ErrorEstimate { rel_mse_bias_error: 1e-3, ..estimate(4, 1e-2, 1.5e-3) };
        assert_eq!(predict(&noisy, half, 1000, None, Some(1e-3)).bias, 0.0);
        // --spp caps the samples whatever the time.
        assert_eq!(predict(&e, half, 8, Some(100.0), None).spp, 8);
        // A negative squared bias (an estimate's noise) counts as none.
        assert_eq!(predict(&estimate(4, 1e-2, -1e-3), half, 1000, None, Some(1e-3)).bias, 0.0);
    }

    #[test]
    fn the_timing_leaves_the_first_step_setup_out() {
        // Steps at 2 spp after 3 s and at 6 spp after 5 s: 0.5 s a sample
        // and 2 s of setup.
        assert_eq!(Timing::from_steps(&[(2, 3.0), (4, 4.0), (6, 5.0)]), Some(Timing { setup: 2.0, per_spp: 0.5 }));
        assert_eq!(Timing::from_steps(&[(2, 3.0)]), Some(Timing { setup: 0.0, per_spp: 1.5 }));
        assert_eq!(Timing::from_steps(&[]), None);
    }

    #[test]
    fn the_choice_is_the_quickest_to_the_target_else_the_most_accurate() {
        let at = |seconds: f64, error: f64, reaches_target: bool| Prediction {
            timing: Timing { setup: 0.0, per_spp: 1.0 },
            variance: 1.0,
            bias: 0.0,
            spp: 1,
            seconds,
            error,
            reaches_target,
        };
        assert_eq!(choose(&[at(10.0, 1e-3, true), at(4.0, 1e-3, true), at(1.0, 5e-3, false)]), Some(1));
        assert_eq!(choose(&[at(10.0, 3e-3, false), at(4.0, 2e-3, false)]), Some(1));
        assert_eq!(choose(&[at(10.0, 1e-3, true), at(4.0, 1e-4, false)]), Some(0));
        assert_eq!(choose(&[]), None);
    }

    #[test]
    fn pipe_candidates_size_their_cells_for_the_samples_forecast() {
        let s = RenderSettings { width: 128, height: 128, spp: 256, time: Some(10.0), ..RenderSettings::default() };
        for spp in [1, 16, 256] {
            let c = Candidate::pipe_for(&s, spp);
            assert_eq!(c.cell_pixels(), Some(auto_cell_pixels(128 * 128, spp)));
            assert!(c.label.starts_with("pipe (cells "));
        }
        assert_eq!(Candidate::path().cell_pixels(), None);
        assert!(validate(&s).is_ok());
        let untimed = RenderSettings { time: None, ..s.clone() };
        assert!(validate(&untimed).unwrap_err().to_string().contains("needs a time or a target_error"));
        let few = RenderSettings { spp: MIN_SPP - 1, ..s };
        assert!(validate(&few).unwrap_err().to_string().contains("spp of at least"));
    }
}
