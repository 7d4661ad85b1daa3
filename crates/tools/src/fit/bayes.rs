//! Lock's `rrrBayes`: a Gibbs sampler for the posterior predictive of the CP-rank-R
//! tensor-on-tensor regression (ALGORITHM.md §3), seedable.
//!
//! Input → output: the training problem, starting factors (normally the `rrr` fit), new
//! predictors `X_new` (N_new × P, column-major) → `samples / thin` posterior-predictive draws of
//! `Y_new` (each N_new × Q, column-major, noise included, as R stores them).
//!
//! Called by the golden test and, optionally, by [`crate::fit::uncertainty`] (posterior
//! predictive per model). Cost per iteration: the same normal equations as one ALS sweep (the
//! fast path, from moments), one Cholesky per block, plus O(N_new·P·Q) for the draw.
//!
//! # The sampler, as coded in R
//! 1. σ² = 1/g, g ~ Gamma(shape = NQ/2, rate = SSE/2), SSE of the current state (the prior's
//!    λ‖B‖² term is left out of the rate, as in R).
//! 2. For l = 1..L: vec(U_l) ~ N(S·Cᵀy, σ²S), S = (CᵀC + λΩ_l)⁻¹.
//! 3. For m = 1..M: V_m = Y_(m)D·T plus, per row, an independent N(0, σ²T), T = (DᵀD + λHᵀH)⁻¹.
//! 4. Store `X_new·W_U·W_Vᵀ` + iid N(0, σ²) when j mod thin = 0.
//! 5. Rescale each component r so that all L+M factor columns share the geometric mean of
//!    their norms (B unchanged).
//!
//! R draws from N(μ, Σ) through an eigendecomposition (`MASS::mvrnorm`); here the draw is
//! μ + σ·L⁻ᵀz with A = LLᵀ the Cholesky factor of the system matrix — the same distribution.
//! R's random streams cannot be reproduced; compare statistically (see the golden test).

use faer::{Mat, MatRef, Par};
use rand::SeedableRng;
use rand_distr::{Distribution, Gamma, StandardNormal};

use super::rrr::{
    Engine, Factors, FastEngine, Moments, Problem, RrrError, cholesky_seq, cholesky_solve, mm, set_u, set_v, to_vec,
};

/// Settings of the Gibbs sampler.
#[derive(Debug, Clone, PartialEq)]
pub struct BayesSettings {
    /// CP rank (must equal the starting factors' column count).
    pub rank: usize,
    /// Ridge penalty λ (the prior's precision scale).
    pub lambda: f64,
    /// Iterations (R's `Samples`).
    pub samples: usize,
    /// Keep every `thin`-th draw.
    pub thin: usize,
    /// Seed of the ChaCha8 stream.
    pub seed: u64,
}

impl Default for BayesSettings {
    fn default() -> Self {
        Self { rank: 13, lambda: 50.0, samples: 1000, thin: 1, seed: 1 }
    }
}

/// Posterior-predictive draws: `draws[d]` is one N_new × Q array, column-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Draws {
    /// New samples per draw.
    pub n_new: usize,
    /// Response entries per new sample (Q).
    pub q: usize,
    /// The draws.
    pub draws: Vec<Vec<f64>>,
}

/// Per-entry mean and standard deviation (n − 1 denominator, as R's `sd`) over the draws.
pub fn summarize_draws(d: &Draws) -> (Vec<f64>, Vec<f64>) {
    let k = d.n_new * d.q;
    let s = d.draws.len() as f64;
    let mut mean = vec![0.0; k];
    for dr in &d.draws {
        for (m, v) in mean.iter_mut().zip(dr) {
            *m += v / s;
        }
    }
    let mut var = vec![0.0; k];
    for dr in &d.draws {
        for ((a, v), m) in var.iter_mut().zip(dr).zip(&mean) {
            *a += (v - m) * (v - m);
        }
    }
    let denom = (s - 1.0).max(1.0);
    (mean, var.into_iter().map(|v| (v / denom).sqrt()).collect())
}

/// A draw from N(A⁻¹·rhs, σ²A⁻¹) for each column of `rhs` (columns independent).
fn draw_gaussian(a: &Mat<f64>, rhs: &Mat<f64>, sigma: f64, rng: &mut impl rand::Rng) -> Option<Mat<f64>> {
    let l = cholesky_seq(a)?;
    let mut x = cholesky_solve(&l, rhs);
    // noise: L⁻ᵀ z has covariance (L Lᵀ)⁻¹ = A⁻¹
    let mut z = Mat::<f64>::zeros(rhs.nrows(), rhs.ncols());
    for j in 0..z.ncols() {
        for i in 0..z.nrows() {
            let v: f64 = StandardNormal.sample(rng);
            z[(i, j)] = sigma * v;
        }
    }
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(l.transpose(), z.as_mut(), Par::Seq);
    for j in 0..x.ncols() {
        for i in 0..x.nrows() {
            x[(i, j)] += z[(i, j)];
        }
    }
    (0..x.ncols()).all(|j| (0..x.nrows()).all(|i| x[(i, j)].is_finite())).then_some(x)
}

/// Runs `rrrBayes` (fast path) from `init`, predicting at `x_new` (N_new × P, column-major).
///
/// # Errors
/// Shape mismatches (factors, `x_new`), bad settings, or a system that is not positive
/// definite (λ = 0 with a rank-deficient design).
pub fn rrr_bayes(pr: &Problem<'_>, init: Factors, x_new: &[f64], n_new: usize, s: &BayesSettings) -> Result<Draws, RrrError> {
    let mo = Moments::from_problem(pr);
    rrr_bayes_moments(&mo, init, x_new, n_new, s)
}

/// As [`rrr_bayes`], from precomputed moments.
///
/// # Errors
/// As [`rrr_bayes`].
pub fn rrr_bayes_moments(mo: &Moments, init: Factors, x_new: &[f64], n_new: usize, s: &BayesSettings) -> Result<Draws, RrrError> {
    let p: usize = mo.p_dims.iter().product();
    let q: usize = mo.q_dims.iter().product();
    if s.samples == 0 || s.thin == 0 || s.rank == 0 || !(s.lambda.is_finite() && s.lambda >= 0.0) {
        return Err(RrrError::Settings(format!("rrrBayes needs samples, thin, rank ≥ 1 and finite λ ≥ 0, got {s:?}")));
    }
    if init.rank() != s.rank
        || init.u.len() != mo.p_dims.len()
        || init.v.len() != mo.q_dims.len()
        || init.u.iter().zip(&mo.p_dims).any(|(m, &d)| m.nrows() != d || m.ncols() != s.rank)
        || init.v.iter().zip(&mo.q_dims).any(|(m, &d)| m.nrows() != d || m.ncols() != s.rank)
    {
        return Err(RrrError::Shape(format!(
            "rrrBayes: starting factors do not match P = {:?}, Q = {:?}, R = {}",
            mo.p_dims, mo.q_dims, s.rank
        )));
    }
    if x_new.len() != n_new * p {
        return Err(RrrError::Shape(format!("rrrBayes: X_new has {} entries, want N_new·P = {}", x_new.len(), n_new * p)));
    }
    let e = FastEngine::new(mo);
    let xn = MatRef::from_column_major_slice(x_new, n_new, p);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
    let (lm, mmod) = (mo.p_dims.len(), mo.q_dims.len());
    let mut f = init;
    let nq = e.nq() as f64;
    let mut out = Vec::with_capacity(s.samples / s.thin);
    for j in 1..=s.samples {
        let (sse, _) = e.sse_norm(&f);
        let gamma = Gamma::new(nq / 2.0, 2.0 / sse.max(f64::MIN_POSITIVE))
            .map_err(|err| RrrError::Settings(format!("σ² draw at iteration {j}: {err}")))?;
        let sigma2 = 1.0 / gamma.sample(&mut rng);
        let sigma = sigma2.sqrt();
        let singular = |k: usize| RrrError::Singular { sweep: j, substep: super::rrr::substep_name(lm, k), lambda: s.lambda };
        for l in 0..lm {
            let ne = e.normal_u(&f, l, s.lambda);
            let x = draw_gaussian(&ne.a, &ne.rhs, sigma, &mut rng).ok_or_else(|| singular(l))?;
            set_u(&mut f, l, &x);
        }
        for m in 0..mmod {
            // rhs is R × Q_m: each column (a row of V_m) gets its own N(0, σ²T) draw
            let ne = e.normal_v(&f, m, s.lambda);
            let x = draw_gaussian(&ne.a, &ne.rhs, sigma, &mut rng).ok_or_else(|| singular(lm + m))?;
            set_v(&mut f, m, &x);
        }
        if j % s.thin == 0 {
            let b = mm(f.w_u().as_ref(), f.w_v().transpose());
            let pred = mm(xn, b.as_ref());
            let mut v = to_vec(pred.as_ref());
            for x in &mut v {
                let z: f64 = StandardNormal.sample(&mut rng);
                *x += sigma * z;
            }
            out.push(v);
        }
        rescale(&mut f);
    }
    Ok(Draws { n_new, q, draws: out })
}

/// Step 5: give every factor column of component r the geometric mean of their norms.
fn rescale(f: &mut Factors) {
    let k = (f.u.len() + f.v.len()) as f64;
    for r in 0..f.rank() {
        let norms: Vec<f64> =
            f.u.iter().chain(&f.v).map(|m| (0..m.nrows()).map(|i| m[(i, r)] * m[(i, r)]).sum::<f64>().sqrt()).collect();
        if norms.iter().any(|&a| !(a > 0.0 && a.is_finite())) {
            continue;
        }
        let g = (norms.iter().map(|a| a.ln()).sum::<f64>() / k).exp();
        for (m, a) in f.u.iter_mut().chain(f.v.iter_mut()).zip(&norms) {
            let c = g / a;
            for i in 0..m.nrows() {
                m[(i, r)] *= c;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::rrr::{RrrInit, RrrSettings, fit_rrr};

    #[test]
    fn rescale_keeps_b_and_equalises_column_norms() {
        let mut f = Factors::random(&[4, 3], &[2, 5], 3, 9);
        let before = f.coefficients();
        rescale(&mut f);
        let after = f.coefficients();
        for (a, b) in before.iter().zip(&after) {
            assert!((a - b).abs() < 1e-12 * (1.0 + a.abs()));
        }
        for r in 0..3 {
            let n: Vec<f64> =
                f.u.iter().chain(&f.v).map(|m| (0..m.nrows()).map(|i| m[(i, r)].powi(2)).sum::<f64>().sqrt()).collect();
            assert!(n.iter().all(|x| (x - n[0]).abs() < 1e-12 * n[0]));
        }
    }

    #[test]
    fn gaussian_draw_has_the_requested_mean_and_covariance() {
        let a = Mat::<f64>::from_fn(2, 2, |i, j| [[2.0, 0.5], [0.5, 1.0]][i][j]);
        let rhs = Mat::<f64>::from_fn(2, 1, |i, _| [1.0, -1.0][i]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let n = 20_000;
        let mut s1 = [0.0; 2];
        let mut s2 = [[0.0; 2]; 2];
        for _ in 0..n {
            let x = draw_gaussian(&a, &rhs, 0.5, &mut rng).unwrap();
            for i in 0..2 {
                s1[i] += x[(i, 0)] / n as f64;
            }
            for i in 0..2 {
                for k in 0..2 {
                    s2[i][k] += x[(i, 0)] * x[(k, 0)] / n as f64;
                }
            }
        }
        // A⁻¹ = [[1, -0.5], [-0.5, 2]] / 1.75; mean = A⁻¹ rhs
        let inv = [[1.0 / 1.75, -0.5 / 1.75], [-0.5 / 1.75, 2.0 / 1.75]];
        let mu = [inv[0][0] - inv[0][1], inv[1][0] - inv[1][1]];
        for i in 0..2 {
            assert!((s1[i] - mu[i]).abs() < 0.01, "mean {i}: {} vs {}", s1[i], mu[i]);
            for k in 0..2 {
                let cov = s2[i][k] - s1[i] * s1[k];
                assert!((cov - 0.25 * inv[i][k]).abs() < 0.01, "cov {i}{k}: {cov}");
            }
        }
    }

    #[test]
    fn sampler_is_seedable_and_centred_on_the_fit() {
        let n = 60;
        let (x, y) = crate::fit::rrr::tests::synthetic(n, &[3, 2], &[2, 2], 5);
        let pr = Problem::new(n, &[3, 2], &[2, 2], &x, &y).unwrap();
        let fit = fit_rrr(&pr, &RrrSettings { rank: 2, lambda: 1.0, ..Default::default() }, RrrInit::Seeded(1)).unwrap();
        let bs = BayesSettings { rank: 2, lambda: 1.0, samples: 300, thin: 3, seed: 8 };
        let a = rrr_bayes(&pr, fit.factors.clone(), &x[..], n, &bs).unwrap();
        let b = rrr_bayes(&pr, fit.factors.clone(), &x[..], n, &bs).unwrap();
        assert_eq!(a, b, "same seed, same draws");
        assert_eq!(a.draws.len(), 100);
        let (mean, sd) = summarize_draws(&a);
        // noise sd of the synthetic data is uniform(−¼, ¼): 0.144; the predictive sd includes it
        let avg_sd = sd.iter().sum::<f64>() / sd.len() as f64;
        assert!(avg_sd > 0.1 && avg_sd < 0.3, "average sd {avg_sd}");
        let (fitted, _) = crate::fit::rrr::ctprod(&x, &[n, 6], &fit.b, &[6, 4], 1).unwrap();
        let off = mean.iter().zip(&fitted).map(|(m, f)| (m - f).abs()).sum::<f64>() / mean.len() as f64;
        assert!(off < 0.1, "posterior mean is {off} from the fit on average");
    }
}
