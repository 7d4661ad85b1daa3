//! Uncertainty per model (seed §4.2.4), in joint angles and in metres.
//!
//! Input → output: one model's `Bmat` (30 × 30), the reference frames that feed its k future
//! steps and their per-step spread → per future step the 30 × 30 covariance of the predicted
//! angles, its 1-σ per channel (`sigma_angle`, radians) and a 1-σ radius per joint in metres
//! (`sigma_m`). Called by [`crate::fit::collection`] for every model. Cost per model:
//! closed form O(k·30³); Monte Carlo O(copies·k·30²); posterior predictive one Gibbs run.
//!
//! # Which predictor frame feeds which future step
//! Model i's response row t is the predictor row t shifted by the horizon k, so the last k
//! response rows — the forecast — are predicted from the predictor frames
//! `newest + 1 − k + s`, s = 0..k (extended-reference indices): step s (0-based) of the
//! forecast is `ŷ_s = x_{newest+1−k+s} · B`, a frame-by-frame linear map.
//!
//! # The seed's predictive variation and its closed form
//! The seed perturbs the reference with N(0,1) × per-step spread, 1000 copies, and takes the
//! spread of each model's predictions. With independent noise z_p·σ_p on the 30 channels of the
//! input frame, the prediction is linear, so its covariance is exactly
//! `Σ_s = Bᵀ · diag(σ²_{frame(s)}) · B` (30 × 30) — [`closed_form_cov`]. [`monte_carlo_cov`] is the
//! seed's sampling version; a test shows they agree within Monte-Carlo error.
//!
//! # From angles to metres
//! The back-transform with fixed lengths d̄ is `J_j = Σ_{k ∈ chain(j)} d̄_k · cos α_k`
//! (chain = j and its ancestors down to the hip, whose segment starts at the cell origin, as
//! [`crate::skeleton::from_angles`] with `root = None`). Its Jacobian is
//! `∂J_j[v]/∂α_{k,v} = −d̄_k · sin α_{k,v}` (axis v only depends on the axis-v angles). Carried
//! to first order, `Cov(J_j) = G_j Σ_s G_jᵀ` (3 × 3), evaluated at the model's prediction for the
//! reference input. The stored radius is `sqrt(λ_max(Cov(J_j)))`: the 1-σ spread along the worst
//! direction, which bounds every per-axis spread (the seed's sphere uses the largest per-axis
//! spread; λ_max is never smaller). Keeping the hip's own term (rather than anchoring it at
//! the observed hip) is conservative: it can only add spread. A test compares it with the
//! sampled spread of back-transformed ensemble predictions.

use faer::{Mat, Side};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::skeleton::{Lengths, NUM_CHANNELS, NUM_JOINTS, PARENT};

/// How per-model uncertainty is computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum UncertaintySettings {
    /// The predictive variation in closed form (exact for the linear model; default).
    #[default]
    ClosedForm,
    /// The seed's Monte-Carlo ensemble: `copies` noisy copies of the reference.
    MonteCarlo {
        /// Ensemble size (the seed uses 1000).
        copies: usize,
        /// Seed of the ChaCha8 stream (mixed with the model index).
        seed: u64,
    },
    /// Lock's posterior predictive (`rrrBayes`), `samples` Gibbs draws per model.
    Posterior {
        /// Gibbs iterations per model.
        samples: usize,
        /// Seed (mixed with the model index).
        seed: u64,
    },
}

/// A 30 × 30 covariance, column-major.
pub type Cov = Vec<f64>;

/// Closed-form covariance of `y = x · B` for `x = x̄ + z ⊙ σ`: `Bᵀ diag(σ²) B`.
/// `b` is `Bmat` column-major (`b[p + 30 q]`).
pub fn closed_form_cov(b: &[f64], sigma: &[f64; NUM_CHANNELS]) -> Cov {
    let n = NUM_CHANNELS;
    let mut out = vec![0.0; n * n];
    for q2 in 0..n {
        for q1 in 0..=q2 {
            let mut s = 0.0;
            for p in 0..n {
                s += sigma[p] * sigma[p] * b[p + n * q1] * b[p + n * q2];
            }
            out[q1 + n * q2] = s;
            out[q2 + n * q1] = s;
        }
    }
    out
}

/// The seed's ensemble: per step s, `copies` draws of `x̄_s + z ⊙ σ_s` through B; returns the
/// sample covariance (n − 1 denominator) of the predictions per step.
pub fn monte_carlo_cov(
    b: &[f64],
    x_mean: &[[f64; NUM_CHANNELS]],
    sigma: &[[f64; NUM_CHANNELS]],
    copies: usize,
    seed: u64,
) -> Vec<Cov> {
    let n = NUM_CHANNELS;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(x_mean.len());
    let mut preds = vec![0.0; copies * n];
    for (xm, sg) in x_mean.iter().zip(sigma) {
        let mut x = [0.0; NUM_CHANNELS];
        for c in 0..copies {
            for p in 0..n {
                let z: f64 = StandardNormal.sample(&mut rng);
                x[p] = xm[p] + z * sg[p];
            }
            for q in 0..n {
                let col = &b[n * q..n * (q + 1)];
                preds[c * n + q] = x.iter().zip(col).map(|(a, w)| a * w).sum();
            }
        }
        out.push(sample_cov(&preds, copies));
    }
    out
}

/// Sample covariance (n − 1) of `rows` vectors of 30 stored row after row.
pub fn sample_cov(v: &[f64], rows: usize) -> Cov {
    let n = NUM_CHANNELS;
    let mut mean = [0.0; NUM_CHANNELS];
    for r in 0..rows {
        for q in 0..n {
            mean[q] += v[r * n + q] / rows as f64;
        }
    }
    let mut out = vec![0.0; n * n];
    for r in 0..rows {
        let row = &v[r * n..(r + 1) * n];
        for q2 in 0..n {
            let d2 = row[q2] - mean[q2];
            for q1 in 0..n {
                out[q1 + n * q2] += (row[q1] - mean[q1]) * d2;
            }
        }
    }
    let d = (rows as f64 - 1.0).max(1.0);
    out.iter_mut().for_each(|x| *x /= d);
    out
}

/// Per-channel 1-σ from a covariance.
pub fn channel_sigma(cov: &Cov) -> [f64; NUM_CHANNELS] {
    let mut out = [0.0; NUM_CHANNELS];
    for (q, o) in out.iter_mut().enumerate() {
        *o = cov[q + NUM_CHANNELS * q].max(0.0).sqrt();
    }
    out
}

/// 3 × 3 positional covariance of each joint, first order through the back-transform at the
/// flattened angles `alpha` (channel `joint + 10·axis`), from the angle covariance `cov`.
pub fn joint_cov(alpha: &[f64; NUM_CHANNELS], cov: &Cov, lengths: &Lengths) -> [[[f64; 3]; 3]; NUM_JOINTS] {
    let n = NUM_CHANNELS;
    let mut out = [[[0.0; 3]; 3]; NUM_JOINTS];
    // g[k + 10 v] = d̄_k sin α_{k,v} (the sign of the Jacobian cancels in the products)
    let mut g = [0.0; NUM_CHANNELS];
    for k in 0..NUM_JOINTS {
        for v in 0..3 {
            g[k + NUM_JOINTS * v] = lengths[k] * alpha[k + NUM_JOINTS * v].sin();
        }
    }
    for (j, o) in out.iter_mut().enumerate() {
        let mut chain = [0usize; NUM_JOINTS];
        let mut len = 0;
        let mut cur = Some(j);
        while let Some(c) = cur {
            chain[len] = c;
            len += 1;
            cur = PARENT[c];
        }
        for v in 0..3 {
            for w in 0..3 {
                let mut s = 0.0;
                for &k in &chain[..len] {
                    for &k2 in &chain[..len] {
                        let (c1, c2) = (k + NUM_JOINTS * v, k2 + NUM_JOINTS * w);
                        s += g[c1] * g[c2] * cov[c1 + n * c2];
                    }
                }
                o[v][w] = s;
            }
        }
    }
    out
}

/// Square root of the largest eigenvalue of a symmetric 3 × 3 matrix (0 for a non-finite or
/// negative result).
pub fn sqrt_lambda_max(m: &[[f64; 3]; 3]) -> f64 {
    let a = Mat::<f64>::from_fn(3, 3, |i, j| 0.5 * (m[i][j] + m[j][i]));
    match a.self_adjoint_eigenvalues(Side::Lower) {
        Ok(ev) => ev.iter().copied().fold(0.0, f64::max).sqrt(),
        Err(_) => {
            // fall back to the trace, an upper bound of λ_max for a PSD matrix
            (m[0][0] + m[1][1] + m[2][2]).max(0.0).sqrt()
        }
    }
}

/// Per-joint 1-σ radius in metres: `sqrt(λ_max)` of [`joint_cov`].
pub fn joint_sigma_m(alpha: &[f64; NUM_CHANNELS], cov: &Cov, lengths: &Lengths) -> [f64; NUM_JOINTS] {
    let jc = joint_cov(alpha, cov, lengths);
    let mut out = [0.0; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        let r = sqrt_lambda_max(&jc[j]);
        out[j] = if r.is_finite() { r } else { 0.0 };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{Pose, flatten_angles, from_angles, to_angles, unflatten_angles};

    fn test_b(seed: u64) -> Vec<f64> {
        // near-identity map with some mixing, like a fitted short-horizon model
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = NUM_CHANNELS;
        let mut b = vec![0.0; n * n];
        for q in 0..n {
            for p in 0..n {
                let z: f64 = StandardNormal.sample(&mut rng);
                b[p + n * q] = if p == q { 0.9 } else { 0.0 } + 0.05 * z;
            }
        }
        b
    }

    fn test_pose() -> Pose {
        [
            [0.0, -0.30, 1.00],
            [0.01, -0.30, 1.25],
            [0.0, -0.29, 1.50],
            [0.0, -0.27, 1.70],
            [0.18, -0.30, 1.45],
            [0.22, -0.22, 1.20],
            [0.20, 0.05, 1.05],
            [-0.18, -0.30, 1.45],
            [-0.22, -0.15, 1.22],
            [-0.15, 0.10, 1.00],
        ]
    }

    #[test]
    fn closed_form_matches_the_seed_ensemble_within_monte_carlo_error() {
        let b = test_b(1);
        let mut sig = [0.0; NUM_CHANNELS];
        let mut xm = [0.0; NUM_CHANNELS];
        for p in 0..NUM_CHANNELS {
            sig[p] = 0.02 + 0.002 * p as f64;
            xm[p] = 1.0 + 0.01 * p as f64;
        }
        let copies = 1000;
        let mc = monte_carlo_cov(&b, &[xm], &[sig], copies, 5);
        let cf = closed_form_cov(&b, &sig);
        let (s_mc, s_cf) = (channel_sigma(&mc[0]), channel_sigma(&cf));
        // the sd of a sample sd from n normal draws is ≈ σ/√(2(n−1)); allow 4 of those
        let mut worst: f64 = 0.0;
        for q in 0..NUM_CHANNELS {
            let se = s_cf[q] / (2.0 * (copies as f64 - 1.0)).sqrt();
            worst = worst.max((s_mc[q] - s_cf[q]).abs() / se);
        }
        assert!(worst < 4.0, "worst deviation {worst:.2} standard errors");
        assert!(worst > 0.0);
    }

    #[test]
    fn metres_from_the_jacobian_match_back_transformed_samples() {
        let pose = test_pose();
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut lengths = [0.0; NUM_JOINTS];
        assert_eq!(to_angles(&pose, &mut a, &mut lengths), 0);
        let mut alpha = [0.0; NUM_CHANNELS];
        flatten_angles(&a, &mut alpha);
        let b = test_b(2);
        // input frame whose prediction is alpha: x = alpha B⁻¹ is awkward; use the identity-ish B
        // directly on angle noise: predictions are alpha + (noise · B) around alpha.
        let sig = [0.01; NUM_CHANNELS];
        let cov = closed_form_cov(&b, &sig);
        let lin = joint_sigma_m(&alpha, &cov, &lengths);
        // sampling: angles alpha + z·σ·B, back-transformed, per-joint covariance → sqrt λ_max
        let copies = 20_000;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut pos = vec![[[0.0; 3]; NUM_JOINTS]; copies];
        for item in pos.iter_mut() {
            let mut z = [0.0; NUM_CHANNELS];
            for v in &mut z {
                let s: f64 = StandardNormal.sample(&mut rng);
                *v = 0.01 * s;
            }
            let mut x = [0.0; NUM_CHANNELS];
            for q in 0..NUM_CHANNELS {
                x[q] = alpha[q] + (0..NUM_CHANNELS).map(|p| z[p] * b[p + NUM_CHANNELS * q]).sum::<f64>();
            }
            let mut ang = [[0.0; 3]; NUM_JOINTS];
            unflatten_angles(&x, &mut ang);
            from_angles(&ang, &lengths, None, item);
        }
        for j in 0..NUM_JOINTS {
            let mut m = [0.0; 3];
            for p in &pos {
                for v in 0..3 {
                    m[v] += p[j][v] / copies as f64;
                }
            }
            let mut c = [[0.0; 3]; 3];
            for p in &pos {
                for v in 0..3 {
                    for w in 0..3 {
                        c[v][w] += (p[j][v] - m[v]) * (p[j][w] - m[w]) / (copies as f64 - 1.0);
                    }
                }
            }
            let sampled = sqrt_lambda_max(&c);
            assert!(sampled > 0.002, "joint {j}: the test must exercise a real spread ({sampled})");
            let rel = (lin[j] - sampled).abs() / sampled;
            assert!(rel < 0.05, "joint {j}: linearised {:.5} m vs sampled {sampled:.5} m ({rel:.3})", lin[j]);
        }
        // joints further out along a chain carry more spread
        assert!(lin[9] > lin[8] && lin[8] > lin[7]);
    }

    #[test]
    fn zero_spread_gives_zero_radius() {
        let cov = vec![0.0; NUM_CHANNELS * NUM_CHANNELS];
        let alpha = [1.0; NUM_CHANNELS];
        let r = joint_sigma_m(&alpha, &cov, &[0.3; NUM_JOINTS]);
        assert!(r.iter().all(|x| *x == 0.0));
    }
}
