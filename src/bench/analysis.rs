//! The arithmetic of the speed-accuracy comparison, on plain curves so that
//! tests can check it on synthetic data: the thesis's equal-error time ratio
//! (section 6.1: for each path-tracing point, the pipe-casting time that
//! reaches the same L2 RGB error, by linear interpolation between pipe
//! casting's two nearest points), its summaries, and pipe casting's bias
//! floor.

use serde::Serialize;

/// One point of a curve: time in seconds and error (any metric).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CurvePoint {
    pub seconds: f64,
    pub error: f64,
}

/// The time at which `curve` (points in order of increasing time) first
/// reaches `error`, by linear interpolation between the two consecutive
/// points whose errors bracket it; None when no segment brackets it (the
/// curve never gets that low, or its first point is already lower).
pub fn time_to_reach(curve: &[CurvePoint], error: f64) -> Option<f64> {
    curve.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        let (lo, hi) = (a.error.min(b.error), a.error.max(b.error));
        if !(lo <= error && error <= hi) {
            return None;
        }
        if a.error == b.error {
            return Some(a.seconds);
        }
        Some(a.seconds + (error - a.error) / (b.error - a.error) * (b.seconds - a.seconds))
    })
}

/// For each point of the reference method's curve, the other method's time
/// to reach its error divided by its time (None where not bracketed).
pub fn time_ratios(reference: &[CurvePoint], other: &[CurvePoint]) -> Vec<Option<f64>> {
    reference.iter().map(|p| time_to_reach(other, p.error).map(|t| t / p.seconds)).collect()
}

/// Pipe casting's equal-error time over path tracing's at one point of
/// path tracing's curve: interpolated where the other curve brackets the
/// error, else a bound. Where even the other's cheapest point has less
/// error, it reached the error by that point's time (an upper bound); where
/// even its most expensive point has more, it needs longer than that point's
/// time, if it gets there at all (a lower bound).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Ratio {
    Exact(f64),
    AtMost(f64),
    AtLeast(f64),
}

impl Ratio {
    pub fn exact(self) -> Option<f64> {
        match self {
            Ratio::Exact(r) => Some(r),
            _ => None,
        }
    }
}

/// `time_ratios` with the points the other curve does not bracket given as
/// bounds (None only when the other curve is empty).
pub fn bounded_ratios(reference: &[CurvePoint], other: &[CurvePoint]) -> Vec<Option<Ratio>> {
    reference
        .iter()
        .map(|p| {
            let (first, last) = (other.first()?, other.last()?);
            Some(match time_to_reach(other, p.error) {
                Some(t) => Ratio::Exact(t / p.seconds),
                // No segment brackets the error: every point is on one side of it.
                None if first.error <= p.error => Ratio::AtMost(first.seconds / p.seconds),
                None => Ratio::AtLeast(last.seconds / p.seconds),
            })
        })
        .collect()
}

/// Mean of the defined values; None when there are none.
pub fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = values.into_iter().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Median (the mean of the middle two for an even count); None when empty.
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Sample standard deviation; 0 for fewer than two values.
pub fn std_dev(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let m = values.iter().sum::<f64>() / values.len() as f64;
    (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64).sqrt()
}

/// Where pipe casting stops winning: the lowest reference error at which the
/// ratio is still below 1, and the highest at which it is 1 or more (None
/// when it always wins, or never does).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Floor {
    pub wins_down_to: Option<f64>,
    pub loses_from: Option<f64>,
}

pub fn bias_floor(reference: &[CurvePoint], ratios: &[Option<f64>]) -> Floor {
    let mut floor = Floor::default();
    for (p, r) in reference.iter().zip(ratios) {
        match r {
            Some(r) if *r < 1.0 => floor.wins_down_to = Some(floor.wins_down_to.map_or(p.error, |e| e.min(p.error))),
            Some(_) => floor.loses_from = Some(floor.loses_from.map_or(p.error, |e| e.max(p.error))),
            None => {}
        }
    }
    floor
}

/// The error of `curve` at time `seconds`, by linear interpolation between
/// the two points around it (clamped to its ends).
pub fn error_at(curve: &[CurvePoint], seconds: f64) -> Option<f64> {
    let first = curve.first()?;
    if seconds <= first.seconds {
        return Some(first.error);
    }
    for w in curve.windows(2) {
        let (a, b) = (w[0], w[1]);
        if seconds <= b.seconds {
            let f = if b.seconds > a.seconds { (seconds - a.seconds) / (b.seconds - a.seconds) } else { 1.0 };
            return Some(a.error + f * (b.error - a.error));
        }
    }
    curve.last().map(|p| p.error)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(points: &[(f64, f64)]) -> Vec<CurvePoint> {
        points.iter().map(|&(seconds, error)| CurvePoint { seconds, error }).collect()
    }

    #[test]
    fn interpolation_follows_the_thesis() {
        // Path tracing: error 1/t. Pipe casting: half the error at each time.
        let path = curve(&[(1.0, 1.0), (2.0, 0.5), (4.0, 0.25), (8.0, 0.125)]);
        let pipe = curve(&[(1.0, 0.5), (2.0, 0.25), (4.0, 0.125), (8.0, 0.0625)]);
        let r = time_ratios(&path, &pipe);
        // Error 1 lies above pipe's first point: not bracketed.
        assert_eq!(r[0], None);
        // Error 0.5 is pipe's first point exactly: 1 s of 2 s.
        assert_eq!(r[1], Some(0.5));
        assert_eq!(r[2], Some(0.5));
        assert_eq!(r[3], Some(0.5));
        // Between points: error 0.375 is halfway from 0.5 (1 s) to 0.25 (2 s).
        assert_eq!(time_to_reach(&pipe, 0.375), Some(1.5));
        assert_eq!(time_to_reach(&pipe, 0.01), None);
        assert_eq!(mean(r.iter().flatten().copied()), Some(0.5));
        assert_eq!(median([3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median([4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median([]), None);
        assert!((std_dev(&[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert_eq!(error_at(&pipe, 3.0), Some(0.1875));
        assert_eq!(error_at(&pipe, 0.5), Some(0.5));
        assert_eq!(error_at(&pipe, 100.0), Some(0.0625));
    }

    #[test]
    fn unbracketed_points_become_bounds() {
        let path = curve(&[(1.0, 1.0), (2.0, 0.5), (4.0, 0.25), (8.0, 0.125)]);
        // Already below path's first error at its cheapest point, and
        // flattening above 0.2: the first point is an upper bound, the last
        // a lower one.
        let pipe = curve(&[(0.5, 0.8), (1.0, 0.4), (2.0, 0.3), (4.0, 0.2)]);
        let r = bounded_ratios(&path, &pipe);
        assert_eq!(r[0], Some(Ratio::AtMost(0.5)));
        assert_eq!(r[1], Some(Ratio::Exact(0.875 / 2.0)));
        assert_eq!(r[2], Some(Ratio::Exact(3.0 / 4.0)));
        assert_eq!(r[3], Some(Ratio::AtLeast(0.5)));
        // The exact ones are the thesis's ratios.
        let exact: Vec<Option<f64>> = r.iter().map(|r| r.and_then(Ratio::exact)).collect();
        assert_eq!(exact, time_ratios(&path, &pipe));
        assert_eq!(bounded_ratios(&path, &[]), vec![None; 4]);
    }

    #[test]
    fn the_floor_is_where_pipe_casting_stops_winning() {
        // Pipe casting wins early, then flattens at a bias of 0.2.
        let path = curve(&[(1.0, 1.0), (2.0, 0.5), (4.0, 0.25), (8.0, 0.125), (16.0, 0.0625)]);
        let pipe = curve(&[(0.5, 1.2), (1.0, 0.4), (2.0, 0.24), (4.0, 0.21), (8.0, 0.2)]);
        let r = time_ratios(&path, &pipe);
        assert!(r[0].unwrap() < 1.0 && r[1].unwrap() < 1.0);
        // 0.25 is reached at 1.9375 s, below path's 4 s.
        assert!((r[2].unwrap() - 1.9375 / 4.0).abs() < 1e-12);
        assert_eq!(&r[3..], &[None, None]);
        let f = bias_floor(&path, &r);
        assert_eq!(f.wins_down_to, Some(0.25));
        assert_eq!(f.loses_from, None);
        // A method slower everywhere never wins.
        let slow = curve(&[(4.0, 1.0), (8.0, 0.5), (16.0, 0.25)]);
        let f = bias_floor(&path, &time_ratios(&path, &slow));
        assert_eq!((f.wins_down_to, f.loses_from), (None, Some(1.0)));
    }
}
