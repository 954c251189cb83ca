//! When a render stops: at `--spp` samples per pixel, when its wall-clock
//! budget (`--time`) is spent, or when its own error estimate
//! (`estimate.rs`) falls below `--target-error`, whichever comes first.
//! Renders take samples in batches and ask `Stopper::next` before each how
//! many to take; they stop only between whole samples of every pixel.

use super::estimate::ErrorEstimate;
use super::{Abort, RenderSettings};
use std::time::Instant;

/// What ended a render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StopReason {
    /// It took `--spp` samples per pixel.
    #[default]
    Samples,
    /// The next sample would not have fitted in `--time`.
    Time,
    /// The estimated relative MSE reached `--target-error`.
    TargetError,
    /// `RenderSettings::abort` said so (`--method auto`'s race).
    Abandoned,
}

impl StopReason {
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Samples => "spp",
            StopReason::Time => "time",
            StopReason::TargetError => "target-error",
            StopReason::Abandoned => "abandoned",
        }
    }
}

pub struct Stopper {
    start: Instant,
    /// When the last step began, and the samples done then.
    step: (f64, u32),
    spp: u32,
    min_spp: u32,
    time: Option<f64>,
    target: Option<f64>,
    abort: Option<Abort>,
    pub reason: StopReason,
}

impl Stopper {
    /// A stopper whose `--time` counts from `start` (the render's).
    pub fn new(settings: &RenderSettings, start: Instant) -> Stopper {
        Stopper {
            start,
            step: (0.0, 0),
            spp: settings.spp,
            min_spp: settings.min_spp.min(settings.spp),
            time: settings.time,
            target: settings.target_error,
            abort: settings.abort.clone(),
            reason: StopReason::Samples,
        }
    }

    /// Whether `next` asks for an estimate with `done` samples taken.
    pub fn wants_estimate(&self, done: u32) -> bool {
        done < self.spp && (self.target.is_some() || self.abort.is_some())
    }

    /// The samples per pixel to take next, at most `batch`, with `done`
    /// taken and `estimate` their error estimate (asked for only with a
    /// target or an abort test); None: stop, with `reason` set. With a time budget the first
    /// step is two samples (the fewest an error estimate needs, so that a
    /// render stopped by time always has one) and each later one what
    /// fits in half of what is left (all of it once that is under two
    /// samples) at the slower of the mean time per sample and the last
    /// step's: a 1.5 s budget once overran by 17% when one step took all
    /// that was left and the machine slowed during it. With a target error
    /// the first is two samples (an estimate needs both halves) and each
    /// later one what the estimate's variance part, falling as 1/spp, says
    /// is still needed, at most half the samples done (so a render stops
    /// within a factor of 1.5 of the target where its error falls as 1/spp,
    /// whatever the estimate's early misjudgements). Neither stops a render
    /// before `min_spp` samples. Either way the steps keep the samples even
    /// (below). `RenderSettings::abort`, when given, is asked first, after
    /// every step.
    pub fn next(&mut self, done: u32, batch: u32, estimate: impl FnOnce() -> Option<ErrorEstimate>) -> Option<u32> {
        let elapsed = self.start.elapsed().as_secs_f64();
        let (step_start, step_done) = std::mem::replace(&mut self.step, (elapsed, done));
        if done >= self.spp {
            self.reason = StopReason::Samples;
            return None;
        }
        let mut count = batch.clamp(1, self.spp - done);
        let may_stop = done >= self.min_spp;
        let mut time_limited = false;
        let estimate = if self.wants_estimate(done) { estimate() } else { None };
        if let Some(abort) = self.abort.as_ref().filter(|_| done > 0) {
            if (abort.0)(done, elapsed, estimate.as_ref()) {
                self.reason = StopReason::Abandoned;
                return None;
            }
        }
        if let Some(target) = self.target {
            match estimate {
                Some(e) if e.rel_mse() <= target && may_stop => {
                    self.reason = StopReason::TargetError;
                    return None;
                }
                Some(e) => {
                    let bias = e.rel_mse_bias.max(0.0);
                    let needed = if target > bias {
                        (done as f64 * e.rel_mse_variance / (target - bias)).ceil()
                    } else {
                        f64::INFINITY
                    };
                    let more = (needed - done as f64).clamp(1.0, (done / 2).max(1) as f64);
                    count = count.min(more as u32);
                }
                None => count = count.min(2u32.saturating_sub(done).max(1)),
            }
        }
        if let Some(budget) = self.time {
            if done == 0 {
                count = count.min(2);
            } else {
                let mean = elapsed / done as f64;
                let last = (elapsed - step_start) / (done - step_done).max(1) as f64;
                // Half of what is left while that is two samples or more
                // (so a slow step near the end overruns by a share of a
                // shrinking step), then all of it.
                let per = mean.max(last);
                let half = (0.5 * (budget - elapsed) / per).floor();
                let fit = if half >= 2.0 { half } else { ((budget - elapsed) / per).floor() };
                if fit >= 1.0 {
                    let fits = fit.min(u32::MAX as f64) as u32;
                    time_limited = fits <= count;
                    count = count.min(fits);
                } else if may_stop {
                    self.reason = StopReason::Time;
                    return None;
                } else {
                    count = count.min(self.min_spp - done);
                }
            }
        }
        // Whole pairs of samples, so that the halves stay equal: pipe
        // casting's halves build joints of their own, so at an odd count
        // they are different estimators (the odd half's joints sparser) and
        // its bias estimate is off (docs/error-estimate.md); the variance
        // formula is exact only for an even count. Not with `--batch 1`,
        // nor at `--spp` itself.
        let paired = (self.target.is_some() || self.time.is_some()) && batch >= 2 && done.is_multiple_of(2);
        if paired && (done + count) % 2 == 1 && done + count < self.spp {
            if count >= 2 {
                count -= 1;
            } else if time_limited && may_stop {
                self.reason = StopReason::Time;
                return None;
            } else {
                count = 2;
            }
        }
        Some(count)
    }
}
