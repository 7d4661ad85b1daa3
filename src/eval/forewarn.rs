//! The forewarn forecast under evaluation: a model collection fitted on a fold's reference
//! cycles, run through the online [`Predictor`] frame by frame.
//!
//! Input → output: reference cycles + [`CollectionSettings`] → [`Model`] ([`fit_fold_model`]);
//! a model + [`PredictorSettings`] → a [`Forecaster`] ([`PredictorForecaster`]) that feeds
//! every observed pose to [`Predictor::step`] as a [`PoseFrame`] on the model's time grid and
//! hands back the forecast. Called by [`crate::eval`] per fold.
//!
//! # The collection
//! The seed's dense collection (§4.2.2) on the fold's reference: the reference is the per-step
//! mean of the cycles' angles resampled to their mean length
//! ([`super::forecasters::build_reference`]), extended by its last l frames; every m frames a
//! Lock `rrr` fit ([`crate::fit::rrr::fit_rrr`], CP rank R, ridge λ, warm-started from the
//! previous model's factors) maps each window frame to the frame k later (N = l pairs,
//! 10 × 3 → 10 × 3). Spread per model (the seed's predictive variation in closed form: the
//! linear model's response to N(0, spread²) perturbations of its input,
//! `σ²_q = Σ_p B_pq² s_p²`, plus the fit's residual variance), carried to metres along each
//! joint's chain as `Σ d̄ · (largest axis σ)`. Cost: one small `rrr` fit per model
//! (N = l ≤ 60, P = Q = 30); allocates.

use crate::fit::rrr::{self, Problem, RrrInit, RrrSettings};
use crate::forecast::Forecast;
use crate::model::{Model, Provenance, RegressionModel, SKELETON_ID, UncertaintyMethod};
use crate::predict::{Predictor, PredictorSettings};
use crate::skeleton::{self, NUM_CHANNELS, NUM_JOINTS, PARENT, Pose};
use crate::wire::{ALL_JOINTS_VALID, PoseFrame};

use super::forecasters::{Forecaster, Reference};

/// Settings of a fold's model collection.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CollectionSettings {
    /// Rate, Hz.
    pub rate_hz: f64,
    /// l, frames.
    pub window: usize,
    /// k, frames.
    pub horizon: usize,
    /// m, frames.
    pub stride: usize,
    /// CP rank R.
    pub rank: usize,
    /// Ridge λ.
    pub lambda: f64,
    /// ALS sweep guard.
    pub max_sweeps: usize,
}

/// Fits the dense collection on a reference (see module doc). `None` when a fit fails.
pub fn fit_fold_model(reference: &Reference, s: &CollectionSettings) -> Option<Model> {
    let n = reference.angles.len();
    if n < 2 || s.window == 0 || s.horizon == 0 || s.horizon > s.window {
        return None;
    }
    let mut model = Model {
        skeleton: SKELETON_ID.to_string(),
        rate_hz: s.rate_hz,
        window: s.window,
        horizon: s.horizon,
        stride: s.stride.max(1),
        rank: s.rank,
        lambda: s.lambda,
        bone_lengths: reference.lengths,
        reference: reference.angles.clone(),
        reference_spread: reference.spread.clone(),
        cycles_used: 0,
        models: Vec::new(),
        uncertainty: UncertaintyMethod::EnsembleClosedForm,
        provenance: Provenance {
            settings: format!(
                "eval fold: l={} k={} m={} R={} λ={} at {} Hz",
                s.window, s.horizon, s.stride, s.rank, s.lambda, s.rate_hz
            ),
            forewarn_version: env!("CARGO_PKG_VERSION").to_string(),
            ..Provenance::default()
        },
    };
    let flat = |e: usize| {
        let mut x = [0.0; NUM_CHANNELS];
        if let Some(a) = model.extended_frame(e) {
            skeleton::flatten_angles(a, &mut x);
        }
        x
    };
    let spread_flat = |e: usize| {
        let mut x = [0.0; NUM_CHANNELS];
        let idx = (e % n + n - s.window % n) % n;
        skeleton::flatten_angles(&reference.spread[idx], &mut x);
        x
    };
    let l = s.window;
    let k = s.horizon;
    let settings = RrrSettings { rank: s.rank, lambda: s.lambda, max_sweeps: s.max_sweeps, ..RrrSettings::default() };
    let dims = [NUM_JOINTS, 3];
    let mut init = RrrInit::Seeded(1);
    let mut models = Vec::new();
    let mut newest = l - 1;
    let mut xs = vec![0.0; l * NUM_CHANNELS];
    let mut ys = vec![0.0; l * NUM_CHANNELS];
    while newest < l - 1 + n {
        let first = newest + 1 - l;
        for r in 0..l {
            let x = flat(first + r);
            let y = flat(first + r + k);
            for p in 0..NUM_CHANNELS {
                xs[r + l * p] = x[p];
                ys[r + l * p] = y[p];
            }
        }
        let pr = Problem::new(l, &dims, &dims, &xs, &ys).ok()?;
        let fit = rrr::fit_rrr(&pr, &settings, init.clone()).ok()?;
        init = RrrInit::Factors(fit.factors.clone());
        let b = fit.b.clone();
        // residual variance per response channel
        let mut rss = [0.0; NUM_CHANNELS];
        for r in 0..l {
            for q in 0..NUM_CHANNELS {
                let mut yh = 0.0;
                for p in 0..NUM_CHANNELS {
                    yh += xs[r + l * p] * b[p + NUM_CHANNELS * q];
                }
                rss[q] += (ys[r + l * q] - yh).powi(2);
            }
        }
        let mut sigma_angle = vec![0.0; k * NUM_CHANNELS];
        let mut sigma_m = vec![0.0; k * NUM_JOINTS];
        for step in 0..k {
            // predicted step `step` comes from the window frame newest − k + 1 + step
            let sp = spread_flat(newest + 1 + step + n - k);
            for q in 0..NUM_CHANNELS {
                let mut v = rss[q] / l as f64;
                for p in 0..NUM_CHANNELS {
                    v += (b[p + NUM_CHANNELS * q] * sp[p]).powi(2);
                }
                sigma_angle[step * NUM_CHANNELS + q] = v.sqrt();
            }
            for j in 0..NUM_JOINTS {
                let mut acc = 0.0;
                let mut c = Some(j);
                while let Some(jj) = c {
                    if jj == 0 {
                        break;
                    }
                    let ax = (0..3).map(|v| sigma_angle[step * NUM_CHANNELS + jj + 10 * v]).fold(0.0, f64::max);
                    acc += model.bone_lengths[jj] * ax;
                    c = PARENT[jj];
                }
                sigma_m[step * NUM_JOINTS + j] = acc.max(1e-3);
            }
        }
        models.push(RegressionModel {
            newest,
            b,
            sigma_angle,
            sigma_m,
            objective: fit.final_objective(),
            sweeps: fit.sweeps as u32,
        });
        newest += model.stride;
    }
    model.models = models;
    model.validate().ok()?;
    Some(model)
}

/// A [`Predictor`] driven as an offline [`Forecaster`].
pub struct PredictorForecaster {
    name: String,
    predictor: Predictor,
    dt_ns: u64,
    seq: u64,
    /// Number of forecasts that carried any reason bit (warming up, conservative, poor match).
    pub flagged: u64,
    /// Forecasts made.
    pub made: u64,
}

impl PredictorForecaster {
    /// A forecaster named `name` from a model and predictor settings.
    pub fn new(name: &str, model: &Model, settings: &PredictorSettings) -> Option<Self> {
        let predictor = Predictor::new(model, settings).ok()?;
        Some(Self {
            name: name.to_string(),
            predictor,
            dt_ns: (1e9 / model.rate_hz).round() as u64,
            seq: 0,
            flagged: 0,
            made: 0,
        })
    }
    /// The current forecast.
    pub fn forecast(&self) -> &Forecast {
        self.predictor.forecast()
    }
}

impl Forecaster for PredictorForecaster {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn reset(&mut self) {
        self.predictor.reset();
        // a clean restart of the stream: new sequence numbers and stamps continue forwards
        self.seq += 1000;
    }
    fn push(&mut self, pose: &Pose) {
        self.seq += 1;
        let mut joints = [[0.0f32; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                joints[j][v] = pose[j][v] as f32;
            }
        }
        let stamp = 1_000_000_000 + self.seq * self.dt_ns;
        let frame = PoseFrame { seq: self.seq, stamp_ns: stamp, person: 0, valid: ALL_JOINTS_VALID, joints };
        self.predictor.step(&frame, stamp);
    }
    fn predict(&mut self, out: &mut [Pose], sigma: &mut [[f64; NUM_JOINTS]]) -> bool {
        let f = self.predictor.forecast();
        self.made += 1;
        if f.reasons != 0 {
            self.flagged += 1;
        }
        let steps = f.steps.min(f.positions.len());
        for (i, o) in out.iter_mut().enumerate() {
            if steps == 0 {
                *o = f.current;
                sigma[i] = f.current_sigma;
            } else {
                let s = i.min(steps - 1);
                *o = f.positions[s];
                sigma[i] = f.sigma[s];
            }
        }
        true
    }
}
