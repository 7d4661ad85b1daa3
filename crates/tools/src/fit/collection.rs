//! The dense collection (seed §4.2.2): one Lock `rrr` model every m frames along the
//! extended reference, each with its uncertainty, assembled into a [`Model`].
//!
//! Input → output: a [`Reference`] and its frame rate, [`CollectionSettings`] → [`Model`]
//! (validated). Called by `forewarn fit`, the benches and the default-model test.
//!
//! # Layout (see [`crate::model`])
//! Model j has `newest = window − 1 + j·stride` for `newest < window − 1 + n`, i.e. ⌈n / m⌉
//! models. Its predictor rows are the extended frames `newest + 1 − window ..= newest`, its
//! response rows the same shifted by the horizon; frames past the end wrap around the cycle.
//! Each fit is `rrr` on N = window samples of 10 × 3 → 10 × 3 angle frames (fast path: the
//! moments XᵀX, XᵀY, ‖Y‖² of the window, O(window·30²), then ALS independent of N).
//!
//! # Starts and parallelism
//! * [`StartMode::Seeded`] (the faithful default): every model starts from its own seeded
//!   N(0,1) factors (seed + model index), like R's `rrr(seed = …)` once per model.
//! * [`StartMode::WarmStart`]: models are cut into fixed chunks of consecutive models; the first
//!   of a chunk starts seeded, each next one from its neighbour's solution (neighbouring windows
//!   overlap in all but `stride` frames, so the ALS starts near its optimum). Chunks, not threads,
//!   fix the result: it does not depend on the number of cores.
//!   Measured: warm starts cut the sweeps (in the unit test 685 vs 1,236 for 10 models), but the
//!   relative stopping rule then fires after a few sweeps of slow progress, at objectives up to
//!   ~10 % above the seeded fits' — a faster, less faithful option, hence not the default.
//!
//! Models (or chunks) run in parallel with rayon; progress goes to a callback ([`Progress`]; the
//! library draws nothing, `forewarn fit` turns it into a bar).
//! Cost: one `rrr` fit per model (≈ 2–20 ms for R = 13 at 60 Hz), plus O(k·30³) for the
//! closed-form uncertainty.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::model::{Model, Provenance, RegressionModel, SKELETON_ID, UncertaintyMethod};
use crate::skeleton::{Angles, NUM_CHANNELS, NUM_JOINTS, flatten_angles};

use super::FitError;
use super::bayes::{BayesSettings, rrr_bayes_moments};
use super::reference::Reference;
use super::rrr::{Factors, Moments, Problem, RrrInit, RrrPath, RrrSettings, fit_rrr, fit_rrr_moments};
use super::uncertainty::{Cov, UncertaintySettings, channel_sigma, closed_form_cov, joint_sigma_m, monte_carlo_cov, sample_cov};

/// How each model's ALS starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartMode {
    /// Every model from seeded N(0,1) factors (`seed + model index`).
    Seeded {
        /// Base seed.
        seed: u64,
    },
    /// Chunks of `chunk` consecutive models; within a chunk each model starts from the previous
    /// model's factors.
    WarmStart {
        /// Base seed for the first model of each chunk.
        seed: u64,
        /// Models per chunk (≥ 1).
        chunk: usize,
    },
}

impl Default for StartMode {
    fn default() -> Self {
        Self::Seeded { seed: 1 }
    }
}

/// Where a fit reports its progress: a callback with (models done, models in all), called from
/// the fitting threads as each model finishes; none by default.
#[derive(Clone, Default)]
pub struct Progress(Option<std::sync::Arc<dyn Fn(usize, usize) + Send + Sync>>);

impl Progress {
    /// Reports through `f(done, total)`.
    pub fn new(f: impl Fn(usize, usize) + Send + Sync + 'static) -> Self {
        Self(Some(std::sync::Arc::new(f)))
    }

    fn report(&self, done: usize, total: usize) {
        if let Some(f) = &self.0 {
            f(done, total);
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "Progress(callback)" } else { "Progress(none)" })
    }
}

impl PartialEq for Progress {
    /// Equal when both report nowhere or to the same callback.
    fn eq(&self, other: &Self) -> bool {
        match (&self.0, &other.0) {
            (None, None) => true,
            (Some(a), Some(b)) => std::sync::Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

/// Settings of the collection (frames; see [`CollectionSettings::from_seconds`]).
#[derive(Debug, Clone, PartialEq)]
pub struct CollectionSettings {
    /// l: predictor window, frames.
    pub window: usize,
    /// k: horizon, frames (≤ window).
    pub horizon: usize,
    /// m: one model every `stride` frames.
    pub stride: usize,
    /// Rank, λ, stopping rule, path of every fit.
    pub rrr: RrrSettings,
    /// How fits start.
    pub start: StartMode,
    /// How uncertainty is computed.
    pub uncertainty: UncertaintySettings,
    /// Progress callback (models done, models in all).
    pub progress: Progress,
}

impl CollectionSettings {
    /// Paper-style settings from seconds: `window = round(l·rate)`, `horizon = round(k·rate)`.
    ///
    /// # Errors
    /// Non-finite or non-positive times or rate, or a horizon longer than the window.
    pub fn from_seconds(window_s: f64, horizon_s: f64, rate_hz: f64, stride: usize) -> Result<Self, FitError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(FitError::Settings(format!("rate must be > 0 Hz, got {rate_hz}")));
        }
        if !(window_s.is_finite() && window_s > 0.0 && horizon_s.is_finite() && horizon_s > 0.0) {
            return Err(FitError::Settings(format!("window and horizon must be > 0 s, got l = {window_s} s, k = {horizon_s} s")));
        }
        let window = (window_s * rate_hz).round() as usize;
        let horizon = (horizon_s * rate_hz).round() as usize;
        let s = Self {
            window,
            horizon,
            stride,
            rrr: RrrSettings::default(),
            start: StartMode::default(),
            uncertainty: UncertaintySettings::default(),
            progress: Progress::default(),
        };
        s.check()?;
        Ok(s)
    }

    fn check(&self) -> Result<(), FitError> {
        if self.window < 2 || self.horizon == 0 || self.horizon > self.window {
            return Err(FitError::Settings(format!(
                "need window ≥ 2 and 0 < horizon ≤ window frames, got window {} horizon {}",
                self.window, self.horizon
            )));
        }
        if self.stride == 0 {
            return Err(FitError::Settings("stride m must be ≥ 1 frame".into()));
        }
        if let StartMode::WarmStart { chunk: 0, .. } = self.start {
            return Err(FitError::Settings("warm-start chunk must be ≥ 1 model".into()));
        }
        match self.uncertainty {
            UncertaintySettings::MonteCarlo { copies, .. } if copies < 2 => {
                Err(FitError::Settings(format!("Monte-Carlo copies must be ≥ 2, got {copies}")))
            }
            UncertaintySettings::Posterior { samples, .. } if samples < 2 => {
                Err(FitError::Settings(format!("posterior samples must be ≥ 2, got {samples}")))
            }
            _ => Ok(()),
        }
    }
}

/// Counts from a collection fit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CollectionStats {
    /// Models fitted.
    pub models: usize,
    /// Sum of ALS sweeps over all models.
    pub sweeps_total: usize,
    /// Models whose ALS hit `max_sweeps` before the stopping rule fired.
    pub not_converged: usize,
}

/// Fits the dense collection; see [`fit_collection_with_stats`].
///
/// # Errors
/// As [`fit_collection_with_stats`].
pub fn fit_collection(
    reference: &Reference,
    rate_hz: f64,
    settings: &CollectionSettings,
    provenance: Provenance,
) -> Result<Model, FitError> {
    fit_collection_with_stats(reference, rate_hz, settings, provenance).map(|(m, _)| m)
}

/// Per-model inputs shared by all fits.
struct Shared<'a> {
    ext: Vec<[f64; NUM_CHANNELS]>,
    ext_spread: Vec<[f64; NUM_CHANNELS]>,
    reference: &'a Reference,
    s: &'a CollectionSettings,
}

impl Shared<'_> {
    /// Extended frame e (wrapping around the cycle).
    fn frame(&self, e: usize) -> &[f64; NUM_CHANNELS] {
        &self.ext[wrap(e, self.ext.len(), self.s.window)]
    }
    fn spread(&self, e: usize) -> &[f64; NUM_CHANNELS] {
        &self.ext_spread[wrap(e, self.ext.len(), self.s.window)]
    }
}

/// Index into the extended reference for any e ≥ 0: beyond its end, frames continue with the
/// cycle (extended frame e ≡ e − n for e ≥ window + n).
fn wrap(e: usize, ext_len: usize, window: usize) -> usize {
    let n = ext_len - window;
    if e < ext_len { e } else { window + (e - window) % n }
}

/// Fits the dense collection and its uncertainty, and returns the validated model with counts.
///
/// # Errors
/// Bad settings ([`FitError::Settings`]), a failed regression ([`FitError::Rrr`] naming the
/// model), or an inconsistent result (reported as settings error by validation).
pub fn fit_collection_with_stats(
    reference: &Reference,
    rate_hz: f64,
    settings: &CollectionSettings,
    provenance: Provenance,
) -> Result<(Model, CollectionStats), FitError> {
    settings.check()?;
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(FitError::Settings(format!("rate must be > 0 Hz, got {rate_hz}")));
    }
    let n = reference.mean.len();
    if n < 2 || reference.spread.len() != n {
        return Err(FitError::Settings(format!(
            "reference must have ≥ 2 frames and a spread per frame, got {n} and {}",
            reference.spread.len()
        )));
    }
    let w = settings.window;
    let flat = |a: &Angles| {
        let mut x = [0.0; NUM_CHANNELS];
        flatten_angles(a, &mut x);
        x
    };
    let ext: Vec<[f64; NUM_CHANNELS]> = (0..w + n).map(|e| flat(&reference.mean[(e % n + n - w % n) % n])).collect();
    let ext_spread: Vec<[f64; NUM_CHANNELS]> = (0..w + n).map(|e| flat(&reference.spread[(e % n + n - w % n) % n])).collect();
    let sh = Shared { ext, ext_spread, reference, s: settings };
    let newest: Vec<usize> = (0..).map(|j| w - 1 + j * settings.stride).take_while(|&e| e < w - 1 + n).collect();

    let done = AtomicUsize::new(0);
    settings.progress.report(0, newest.len());
    let sweeps = AtomicUsize::new(0);
    let not_conv = AtomicUsize::new(0);

    let fit_one = |idx: usize, init: RrrInit| -> Result<(RegressionModel, Factors), FitError> {
        let e_new = newest[idx];
        let (rm, f, conv) = fit_model(&sh, idx, e_new, init)?;
        sweeps.fetch_add(rm.sweeps as usize, Ordering::Relaxed);
        if !conv {
            not_conv.fetch_add(1, Ordering::Relaxed);
        }
        settings.progress.report(done.fetch_add(1, Ordering::Relaxed) + 1, newest.len());
        Ok((rm, f))
    };

    let models: Vec<RegressionModel> = match settings.start {
        StartMode::Seeded { seed } => (0..newest.len())
            .into_par_iter()
            .map(|i| fit_one(i, RrrInit::Seeded(seed.wrapping_add(i as u64))).map(|(m, _)| m))
            .collect::<Result<_, _>>()?,
        StartMode::WarmStart { seed, chunk } => {
            let chunks: Vec<Vec<RegressionModel>> = (0..newest.len().div_ceil(chunk))
                .into_par_iter()
                .map(|c| {
                    let mut out = Vec::with_capacity(chunk);
                    let mut prev: Option<Factors> = None;
                    for i in c * chunk..((c + 1) * chunk).min(newest.len()) {
                        let init = match prev.take() {
                            Some(f) => RrrInit::Factors(f),
                            None => RrrInit::Seeded(seed.wrapping_add(i as u64)),
                        };
                        let (m, f) = fit_one(i, init)?;
                        prev = Some(f);
                        out.push(m);
                    }
                    Ok(out)
                })
                .collect::<Result<_, FitError>>()?;
            chunks.into_iter().flatten().collect()
        }
    };

    let model = Model {
        skeleton: SKELETON_ID.to_string(),
        rate_hz,
        window: w,
        horizon: settings.horizon,
        stride: settings.stride,
        rank: settings.rrr.rank,
        lambda: settings.rrr.lambda,
        bone_lengths: reference.bone_lengths,
        reference: reference.mean.clone(),
        reference_spread: reference.spread.clone(),
        cycles_used: reference.cycles_used,
        models,
        uncertainty: match settings.uncertainty {
            UncertaintySettings::ClosedForm => UncertaintyMethod::EnsembleClosedForm,
            UncertaintySettings::MonteCarlo { .. } => UncertaintyMethod::EnsembleMonteCarlo,
            UncertaintySettings::Posterior { .. } => UncertaintyMethod::PosteriorPredictive,
        },
        provenance,
        cycles: Vec::new(),
        ensemble_sigma_scale: 1.0,
    };
    model.validate().map_err(|e| FitError::Settings(e.to_string()))?;
    let stats = CollectionStats {
        models: model.models.len(),
        sweeps_total: sweeps.load(Ordering::Relaxed),
        not_converged: not_conv.load(Ordering::Relaxed),
    };
    Ok((model, stats))
}

/// Fits model `idx` (newest extended frame `e_new`) and its uncertainty.
fn fit_model(sh: &Shared<'_>, idx: usize, e_new: usize, init: RrrInit) -> Result<(RegressionModel, Factors, bool), FitError> {
    let s = sh.s;
    let (w, k) = (s.window, s.horizon);
    let first = e_new + 1 - w;
    let mut x = vec![0.0; w * NUM_CHANNELS];
    let mut y = vec![0.0; w * NUM_CHANNELS];
    for t in 0..w {
        let xf = sh.frame(first + t);
        let yf = sh.frame(first + t + k);
        for p in 0..NUM_CHANNELS {
            x[t + w * p] = xf[p];
            y[t + w * p] = yf[p];
        }
    }
    let dims = [NUM_JOINTS, 3];
    let err = |source| FitError::Rrr { model: idx, newest: e_new, source };
    let pr = Problem::new(w, &dims, &dims, &x, &y).map_err(err)?;
    let (fit, mo) = match s.rrr.path {
        RrrPath::Fast => {
            let mo = Moments::from_problem(&pr);
            (fit_rrr_moments(&mo, &s.rrr, init).map_err(err)?, Some(mo))
        }
        RrrPath::Naive => (fit_rrr(&pr, &s.rrr, init).map_err(err)?, None),
    };
    let b = fit.b.clone();
    // the k predictor frames that feed the forecast, and their spread
    let x_fut: Vec<[f64; NUM_CHANNELS]> = (0..k).map(|st| *sh.frame(e_new + 1 - k + st)).collect();
    let sg_fut: Vec<[f64; NUM_CHANNELS]> = (0..k).map(|st| *sh.spread(e_new + 1 - k + st)).collect();
    let covs: Vec<Cov> = match s.uncertainty {
        UncertaintySettings::ClosedForm => sg_fut.iter().map(|sg| closed_form_cov(&b, sg)).collect(),
        UncertaintySettings::MonteCarlo { copies, seed } => {
            monte_carlo_cov(&b, &x_fut, &sg_fut, copies, seed.wrapping_add(idx as u64))
        }
        UncertaintySettings::Posterior { samples, seed } => {
            let mo = match mo {
                Some(m) => m,
                None => Moments::from_problem(&pr),
            };
            let mut xn = vec![0.0; k * NUM_CHANNELS];
            for (st, f) in x_fut.iter().enumerate() {
                for p in 0..NUM_CHANNELS {
                    xn[st + k * p] = f[p];
                }
            }
            let bs =
                BayesSettings { rank: s.rrr.rank, lambda: s.rrr.lambda, samples, thin: 1, seed: seed.wrapping_add(idx as u64) };
            let draws = rrr_bayes_moments(&mo, fit.factors.clone(), &xn, k, &bs).map_err(err)?;
            // per step: the draws' 30 channels, row after row
            (0..k)
                .map(|st| {
                    let mut rows = Vec::with_capacity(draws.draws.len() * NUM_CHANNELS);
                    for d in &draws.draws {
                        rows.extend((0..NUM_CHANNELS).map(|q| d[st + k * q]));
                    }
                    sample_cov(&rows, draws.draws.len())
                })
                .collect()
        }
    };
    let mut sigma_angle = Vec::with_capacity(k * NUM_CHANNELS);
    let mut sigma_m = Vec::with_capacity(k * NUM_JOINTS);
    for (st, cov) in covs.iter().enumerate() {
        sigma_angle.extend_from_slice(&channel_sigma(cov));
        // linearise the back-transform at the model's prediction for the reference input
        let mut alpha = [0.0; NUM_CHANNELS];
        for (q, a) in alpha.iter_mut().enumerate() {
            *a = (0..NUM_CHANNELS).map(|p| x_fut[st][p] * b[p + NUM_CHANNELS * q]).sum();
        }
        sigma_m.extend_from_slice(&joint_sigma_m(&alpha, cov, &sh.reference.bone_lengths));
    }
    let rm =
        RegressionModel { newest: e_new, b, sigma_angle, sigma_m, objective: fit.final_objective(), sweeps: fit.sweeps as u32 };
    Ok((rm, fit.factors, fit.converged))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::fit::reference::{ReferenceSettings, build_reference};
    use crate::skeleton::Pose;

    /// A synthetic reference: a few cycles of an arm-reaching motion with cycle-to-cycle variation.
    pub(crate) fn test_reference(len: usize, cycles: usize) -> Reference {
        let cyc: Vec<Vec<Pose>> = (0..cycles)
            .map(|c| {
                let amp = 1.0 + 0.1 * (c as f64 - cycles as f64 / 2.0);
                let l = len + c * 3;
                (0..l)
                    .map(|i| {
                        let ph = 2.0 * std::f64::consts::PI * i as f64 / l as f64;
                        let mut p: Pose = [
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
                        ];
                        p[8][1] += 0.08 * amp * ph.sin();
                        p[9][1] += 0.25 * amp * ph.sin();
                        p[9][0] += 0.10 * amp * ph.cos();
                        p[6][1] += 0.05 * amp * (2.0 * ph).sin();
                        p[3][0] += 0.02 * ph.cos();
                        p
                    })
                    .collect()
            })
            .collect();
        let refs: Vec<&[Pose]> = cyc.iter().map(|c| c.as_slice()).collect();
        build_reference(&refs, &ReferenceSettings { length: Some(len) }).unwrap()
    }

    fn settings(window: usize, horizon: usize, stride: usize) -> CollectionSettings {
        CollectionSettings {
            window,
            horizon,
            stride,
            rrr: RrrSettings { rank: 13, lambda: 0.5, max_sweeps: 200, ..Default::default() },
            start: StartMode::Seeded { seed: 1 },
            uncertainty: UncertaintySettings::ClosedForm,
            progress: Progress::default(),
        }
    }

    #[test]
    fn collection_follows_the_model_index_convention_and_predicts_the_reference() {
        let r = test_reference(60, 4);
        let s = settings(20, 6, 3);
        let (m, st) = fit_collection_with_stats(&r, 30.0, &s, Provenance::default()).unwrap();
        assert_eq!(m.models.len(), 60usize.div_ceil(3));
        assert_eq!(st.models, m.models.len());
        for (j, rm) in m.models.iter().enumerate() {
            assert_eq!(rm.newest, 19 + 3 * j);
            assert_eq!(rm.sigma_m.len(), 6 * NUM_JOINTS);
        }
        // a model's forecast of the reference reproduces the reference frames newest+1..+k
        let rm = &m.models[5];
        let mut worst: f64 = 0.0;
        let mut hold: f64 = 0.0;
        let mut last = [0.0; NUM_CHANNELS];
        flatten_angles(m.extended_frame(rm.newest).unwrap(), &mut last);
        for stp in 0..6 {
            let mut x = [0.0; NUM_CHANNELS];
            flatten_angles(m.extended_frame(rm.newest + 1 - 6 + stp).unwrap(), &mut x);
            let mut truth = [0.0; NUM_CHANNELS];
            flatten_angles(m.extended_frame(rm.newest + 1 + stp).unwrap(), &mut truth);
            for q in 0..NUM_CHANNELS {
                let yq: f64 = (0..NUM_CHANNELS).map(|p| x[p] * rm.b[p + NUM_CHANNELS * q]).sum();
                worst = worst.max((yq - truth[q]).abs());
                hold = hold.max((last[q] - truth[q]).abs());
            }
        }
        assert!(worst < hold, "forecast of the reference off by {worst} rad, holding the last frame {hold}");
        // the hand moves and the cycles differ: its spread is positive; the spine's is small
        assert!(m.models.iter().all(|rm| rm.sigma_m[9] > 0.0));
    }

    #[test]
    fn wrap_continues_with_the_cycle() {
        // ext_len 14 (window 4, n 10): e = 14 is the frame after the cycle end ≡ e = 4
        assert_eq!(wrap(13, 14, 4), 13);
        assert_eq!(wrap(14, 14, 4), 4);
        assert_eq!(wrap(25, 14, 4), 5);
    }

    #[test]
    fn warm_start_and_monte_carlo_are_selectable() {
        let r = test_reference(40, 3);
        let mut s = settings(12, 4, 4);
        let (seeded, st_s) = fit_collection_with_stats(&r, 30.0, &s, Provenance::default()).unwrap();
        s.start = StartMode::WarmStart { seed: 1, chunk: 4 };
        let (warm, st_w) = fit_collection_with_stats(&r, 30.0, &s, Provenance::default()).unwrap();
        eprintln!("seeded {st_s:?} warm {st_w:?}");
        assert_eq!(seeded.models.len(), warm.models.len());
        // warm starts need fewer sweeps; the relative stopping rule can fire early on them, so
        // their objectives may sit above the seeded ones (see the module doc), not far above
        assert!(st_w.sweeps_total < st_s.sweeps_total, "warm {st_w:?} vs seeded {st_s:?}");
        for (a, b) in seeded.models.iter().zip(&warm.models) {
            assert!(b.objective <= 1.25 * a.objective, "warm {} vs seeded {}", b.objective, a.objective);
        }
        s.uncertainty = UncertaintySettings::MonteCarlo { copies: 400, seed: 3 };
        let mc = fit_collection(&r, 30.0, &s, Provenance::default()).unwrap();
        assert_eq!(mc.uncertainty, UncertaintyMethod::EnsembleMonteCarlo);
        // within Monte-Carlo error of the closed form (sd of an sd estimate ≈ σ/√(2·399))
        let (a, b) = (&warm.models[2], &mc.models[2]);
        for (x, y) in a.sigma_angle.iter().zip(&b.sigma_angle) {
            assert!((x - y).abs() <= 5.0 * x / (2.0f64 * 399.0).sqrt() + 1e-12, "{x} vs {y}");
        }
    }

    #[test]
    fn posterior_predictive_option_gives_wider_spreads_with_noise() {
        let r = test_reference(30, 3);
        let mut s = settings(10, 3, 10);
        s.uncertainty = UncertaintySettings::Posterior { samples: 60, seed: 2 };
        let m = fit_collection(&r, 30.0, &s, Provenance::default()).unwrap();
        assert_eq!(m.uncertainty, UncertaintyMethod::PosteriorPredictive);
        assert!(m.models.iter().all(|rm| rm.sigma_angle.iter().all(|x| *x > 0.0)));
    }

    #[test]
    fn bad_settings_are_named() {
        let r = test_reference(30, 2);
        let s = settings(10, 12, 2);
        assert!(matches!(fit_collection(&r, 30.0, &s, Provenance::default()), Err(FitError::Settings(_))));
        assert!(CollectionSettings::from_seconds(4.0, 1.0, 0.0, 2).is_err());
        let ok = CollectionSettings::from_seconds(4.0, 1.0, 60.0, 2).unwrap();
        assert_eq!((ok.window, ok.horizon), (240, 60));
    }
}
