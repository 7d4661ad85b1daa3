//! Summary statistics for error tables: minimum, quartiles, median, mean, maximum.
//!
//! Quantiles use linear interpolation between order statistics (R's default `type = 7`, the
//! one the seed's R tables were printed with): for sorted `x[0..n]` and probability `p`,
//! `h = (n − 1)·p`, `q = x[⌊h⌋] + (h − ⌊h⌋)·(x[⌊h⌋+1] − x[⌊h⌋])`.
//! Non-finite values are ignored and counted. Cost: one sort, O(n log n); allocates a copy.

use serde::Serialize;

/// Five-number summary plus mean and count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Summary {
    /// Number of finite values summarised.
    pub n: usize,
    /// Non-finite values ignored.
    pub non_finite: usize,
    /// Minimum.
    pub min: f64,
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Third quartile.
    pub q3: f64,
    /// Maximum.
    pub max: f64,
}

/// Quantile `p ∈ [0, 1]` of an ascending-sorted, non-empty slice (R type 7).
/// Returns NaN for an empty slice.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let p = p.clamp(0.0, 1.0);
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Quantile of unsorted values (copies and sorts; non-finite values ignored).
pub fn quantile(values: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    quantile_sorted(&v, p)
}

/// Summarises `values`. An input with no finite value gives `n = 0` and NaN statistics.
pub fn summarize(values: &[f64]) -> Summary {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let non_finite = values.len() - v.len();
    if v.is_empty() {
        return Summary {
            n: 0,
            non_finite,
            min: f64::NAN,
            q1: f64::NAN,
            median: f64::NAN,
            mean: f64::NAN,
            q3: f64::NAN,
            max: f64::NAN,
        };
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    Summary {
        n: v.len(),
        non_finite,
        min: v[0],
        q1: quantile_sorted(&v, 0.25),
        median: quantile_sorted(&v, 0.5),
        mean,
        q3: quantile_sorted(&v, 0.75),
        max: v[v.len() - 1],
    }
}

/// Share of a 3-D isotropic Gaussian (per-axis σ) inside the ball of radius `z·σ`: the chi(3)
/// CDF, `erf(z/√2) − √(2/π)·z·exp(−z²/2)`. z = 1, 2, 3 → 0.1987, 0.7385, 0.9707.
pub fn chi3_cdf(z: f64) -> f64 {
    if z <= 0.0 {
        return 0.0;
    }
    erf(z / std::f64::consts::SQRT_2) - (2.0 / std::f64::consts::PI).sqrt() * z * (-0.5 * z * z).exp()
}

/// Share of a 1-D Gaussian within ±z·σ: `erf(z/√2)`. z = 1, 2, 3 → 0.6827, 0.9545, 0.9973.
pub fn normal_two_sided(z: f64) -> f64 {
    if z <= 0.0 {
        return 0.0;
    }
    erf(z / std::f64::consts::SQRT_2)
}

/// The error function, to about 1e-13 (series for small |x|, continued fraction for large).
pub fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x < 2.5 {
        // Maclaurin series: erf x = 2/√π Σ (−1)^n x^(2n+1) / (n! (2n+1))
        let mut term = x;
        let mut sum = x;
        let x2 = x * x;
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= -x2 / n;
            let add = term / (2.0 * n + 1.0);
            sum += add;
            if add.abs() < 1e-17 * sum.abs() {
                break;
            }
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    } else {
        // erfc x = exp(−x²)/√π · 1/(x + 1/2/(x + 1/(x + 3/2/(x + …)))) (Lentz-free, fixed depth)
        let mut f = x;
        for k in (1..60).rev() {
            f = x + (k as f64 / 2.0) / f;
        }
        1.0 - (-x * x).exp() / (std::f64::consts::PI.sqrt() * f)
    }
}
