//! A render's estimate of its own error, with no reference
//! (docs/error-estimate.md). The samples of a pixel fall into two
//! independent halves, the even- and the odd-numbered (their camera points
//! are two R2 sequences with independent rotations, lib/shading.wgsl; pipe
//! casting's halves build separate joints, lib/joints.wgsl), so the squared
//! difference of the halves' means estimates the variance of the pixel's
//! mean. Pipe casting also accumulates the path tracer's estimate of its
//! own paths (unbiased), and the difference of the two films, with its own
//! variance from the halves, estimates pipe casting's squared bias.

use super::film::Accumulator;

/// The expected squared error of a render, estimated from the render alone,
/// in the two metrics of `pipecast compare`: relative MSE (the render's own
/// values in the denominators, as it has no other) and L2 RGB; each is
/// the sum of a variance part and, for pipe casting, a squared-bias part.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorEstimate {
    /// Samples per pixel the estimate is for.
    pub spp: u32,
    pub rel_mse_variance: f64,
    /// Unbiased per pixel, so it may come out slightly negative where the
    /// bias is nil (0 for the path tracer).
    pub rel_mse_bias: f64,
    /// The standard error of `rel_mse_bias` (its terms' spread over the
    /// pixels): large where the path tracer's own noise is (caustics).
    pub rel_mse_bias_error: f64,
    pub l2_rgb_variance: f64,
    pub l2_rgb_bias: f64,
}

impl ErrorEstimate {
    /// Estimated relative MSE: variance plus squared bias (a negative bias
    /// estimate counts as none).
    pub fn rel_mse(&self) -> f64 {
        self.rel_mse_variance + self.rel_mse_bias.max(0.0)
    }

    pub fn l2_rgb(&self) -> f64 {
        self.l2_rgb_variance + self.l2_rgb_bias.max(0.0)
    }

    /// (name, value) pairs for `--stats` and the EXR's metadata.
    pub fn pairs(&self) -> Vec<(String, String)> {
        let pairs = [
            ("estimated_rel_mse", self.rel_mse()),
            ("estimated_rel_mse_variance", self.rel_mse_variance),
            ("estimated_rel_mse_bias", self.rel_mse_bias),
            ("estimated_rel_mse_bias_error", self.rel_mse_bias_error),
            ("estimated_l2_rgb", self.l2_rgb()),
            ("estimated_l2_rgb_variance", self.l2_rgb_variance),
            ("estimated_l2_rgb_bias", self.l2_rgb_bias),
        ];
        pairs.into_iter().map(|(k, v)| (k.to_string(), format!("{v:.6e}"))).collect()
    }
}

/// From the sums of every sample and of the odd-numbered ones (one channel
/// of one pixel, `spp` >= 2 samples): the mean, and the estimated variance
/// of that mean. With n_e even and n_o odd samples and half means a and b,
/// E[(a - b)^2] = s^2 (1/n_e + 1/n_o) for samples of variance s^2, and the
/// mean of all n has variance s^2 / n (for n even, (a - b)^2 / 4 exactly,
/// whatever each half's own convergence rate).
pub fn mean_and_variance(all: f64, odd: f64, spp: u32) -> (f64, f64) {
    let n = spp as f64;
    let n_odd = (spp / 2) as f64;
    let n_even = n - n_odd;
    let (a, b) = ((all - odd) / n_even, odd / n_odd);
    (all / n, (a - b).powi(2) / (1.0 / n_even + 1.0 / n_odd) / n)
}

/// From the sums of every difference d from the path tracer and of the
/// odd-numbered ones (`spp` >= 2): the product of the two halves' mean
/// differences, unbiased for bias^2 as the halves are independent. For an
/// even spp it equals mean(d)^2 - Var_est(mean d); for an odd one that
/// form would also assume the halves' variances fall as 1/n, which QMC
/// camera points do not: at 3, 5 and 7 spp it swung by +-0.1, +-0.02 and
/// +-0.01 (relative MSE, suite scene 1 at 128x128, seeds 1 and 2; the
/// measured errors 0.013, 0.008 and 0.006), where the product comes out
/// at -3.5e-3 to 7e-4, within about two of its standard errors of the
/// small true bias (docs/error-estimate.md).
pub fn squared_bias(all: f64, odd: f64, spp: u32) -> f64 {
    let n_odd = (spp / 2) as f64;
    let n_even = spp as f64 - n_odd;
    (all - odd) / n_even * (odd / n_odd)
}

/// The estimate for `film` (`width` pixels wide) at `spp` samples per
/// pixel; `bias`: pipe casting's per-sample differences from the path
/// tracer, whose mean is its bias. None below 2 spp (no odd half).
pub fn estimate(film: &Accumulator, bias: Option<&Accumulator>, spp: u32, width: u32) -> Option<ErrorEstimate> {
    if spp < 2 || width == 0 {
        return None;
    }
    let means: Vec<[f64; 3]> = (0..film.pixels()).map(|i| film.sums(i).0.map(|v| v / spp as f64)).collect();
    let around = neighbourhood_means(&means, width as usize);
    let mut e = ErrorEstimate { spp, ..ErrorEstimate::default() };
    let mut bias_squares = 0.0;
    for (i, around) in around.iter().enumerate() {
        let (all, odd) = film.sums(i);
        let difference = bias.map(|b| b.sums(i));
        for c in 0..3 {
            let variance = mean_and_variance(all[c], odd[c], spp).1;
            let bias2 = difference.map_or(0.0, |(d_all, d_odd)| squared_bias(d_all[c], d_odd[c], spp));
            let denominator = around[c] * around[c] + 0.01;
            e.l2_rgb_variance += variance;
            e.l2_rgb_bias += bias2;
            e.rel_mse_variance += variance / denominator;
            e.rel_mse_bias += bias2 / denominator;
            bias_squares += (bias2 / denominator).powi(2);
        }
    }
    let n = 3.0 * film.pixels().max(1) as f64;
    e.rel_mse_variance /= n;
    e.rel_mse_bias /= n;
    e.rel_mse_bias_error = ((bias_squares / n - e.rel_mse_bias.powi(2)).max(0.0) / n).sqrt();
    Some(e)
}

/// Per pixel, the mean of the pixels around it (NEIGHBOURHOOD x
/// NEIGHBOURHOOD, within the image), the pixel itself left out: the
/// relative MSE's stand-in for the reference value, independent of the
/// pixel's own noise. The pixel's own value in its place made a firefly
/// (or any pixel's noise) inflate its own denominator, so that the
/// estimate came out at 0.03 to 0.18 of the measured error at 4 spp on the
/// suite's scenes with mirrors and glass; its 3 x 3 median overstated it
/// up to 6 times (docs/error-estimate.md).
fn neighbourhood_means(means: &[[f64; 3]], width: usize) -> Vec<[f64; 3]> {
    let height = means.len() / width.max(1);
    let r = NEIGHBOURHOOD as i64 / 2;
    let mut out = vec![[0.0; 3]; means.len()];
    for (i, o) in out.iter_mut().enumerate() {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        let mut sum = [0.0; 3];
        let mut n = 0;
        for yy in (y - r).max(0)..=(y + r).min(height as i64 - 1) {
            for xx in (x - r).max(0)..=(x + r).min(width as i64 - 1) {
                if (xx, yy) != (x, y) {
                    let m = means[yy as usize * width + xx as usize];
                    (0..3).for_each(|c| sum[c] += m[c]);
                    n += 1;
                }
            }
        }
        *o = if n > 0 { sum.map(|v| v / n as f64) } else { means[i] };
    }
    out
}

/// The side of the neighbourhood whose mean stands in for a pixel's
/// reference value (`neighbourhood_means`).
const NEIGHBOURHOOD: usize = 5;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_halves_give_the_variance_of_the_mean() {
        // 4 samples: even ones sum to 2 (mean 1), odd ones to 6 (mean 3).
        let (mean, variance) = mean_and_variance(8.0, 6.0, 4);
        assert_eq!(mean, 2.0);
        assert_eq!(variance, (1.0f64 - 3.0).powi(2) / 4.0);
        // 3 samples: 2 even, 1 odd; s^2 (1/2 + 1) = (a - b)^2, over n.
        let (_, variance) = mean_and_variance(4.0, 1.0, 3);
        assert!((variance - (1.5f64 - 1.0).powi(2) / 1.5 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn the_squared_bias_is_the_product_of_the_halves() {
        // 4 differences: even ones sum to 2 (mean 1), odd ones to 6 (mean 3);
        // the same as mean^2 - Var_est = 4 - 1.
        assert_eq!(squared_bias(8.0, 6.0, 4), 3.0);
        let (d, v) = mean_and_variance(8.0, 6.0, 4);
        assert_eq!(squared_bias(8.0, 6.0, 4), d * d - v);
        // 3: two even (mean 1.5), one odd (1).
        assert_eq!(squared_bias(4.0, 1.0, 3), 1.5);
    }

    #[test]
    fn a_pixels_neighbourhood_leaves_it_out() {
        // A 5x5 image, dark but for a firefly in its middle.
        let mut means = vec![[1.0; 3]; 25];
        means[12] = [1000.0; 3];
        let around = neighbourhood_means(&means, 5);
        assert_eq!(around[12], [1.0; 3], "the firefly's own denominator ignores it");
        // A corner's neighbourhood is the 8 pixels of the image around it, the firefly among them.
        assert_eq!(around[0], [(7.0 + 1000.0) / 8.0; 3]);
    }
}
