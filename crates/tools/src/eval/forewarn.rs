//! The forewarn forecast under evaluation: a model collection fitted on a fold's reference
//! cycles, run through the online [`Predictor`] frame by frame.
//!
//! Input → output: reference cycles + [`CollectionSettings`] → [`Model`] ([`fit_fold_model`]);
//! a model + [`PredictorSettings`] → a [`Forecaster`] ([`PredictorForecaster`]) that feeds
//! every observed pose to [`Predictor::step`] as a [`PoseFrame`] on the model's time grid and
//! hands back the forecast. Called by [`crate::eval`] per fold.
//!
//! # The collection
//! Exactly what `forewarn fit` builds: [`crate::fit::build_reference`] (the cycles' angles
//! resampled to their median length and averaged per step; spread; median bone lengths) and
//! [`crate::fit::fit_collection`] (the seed's dense collection, §4.2.2: one Lock `rrr` fit every
//! m frames along the extended reference, seeded starts, closed-form predictive variation), with
//! the fold's l, k, m, R, λ and ALS sweep guard. Cost: one small `rrr` fit per model
//! (N = l, P = Q = 30); allocates.

use crate::fit::rrr::RrrSettings;
use crate::fit::{self, FitError, ReferenceSettings, StartMode, UncertaintySettings};
use crate::forecast::Forecast;
use crate::model::{Model, Provenance};
use crate::predict::{Predictor, PredictorSettings};
use crate::skeleton::{NUM_JOINTS, Pose};
use crate::wire::{ALL_JOINTS_VALID, PoseFrame};

use super::forecasters::Forecaster;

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

impl CollectionSettings {
    /// The `fit` settings these stand for: `forewarn fit`'s defaults (fast moments path,
    /// seeded starts, closed-form uncertainty) with this fold's l, k, m, R, λ and sweep guard.
    pub fn fit_settings(&self) -> fit::CollectionSettings {
        fit::CollectionSettings {
            window: self.window,
            horizon: self.horizon,
            stride: self.stride.max(1),
            rrr: RrrSettings { rank: self.rank, lambda: self.lambda, max_sweeps: self.max_sweeps, ..RrrSettings::default() },
            start: StartMode::default(),
            uncertainty: UncertaintySettings::ClosedForm,
            progress: fit::Progress::default(),
        }
    }
}

/// Fits the fold's collection on its reference cycles through [`crate::fit::fit_collection`]
/// (see module doc).
///
/// # Errors
/// The fit's own errors: too few or degenerate cycles, bad settings, a failed regression.
pub fn fit_fold_model(cycles: &[&[Pose]], s: &CollectionSettings) -> Result<Model, FitError> {
    let reference = fit::build_reference(cycles, &ReferenceSettings::default())?;
    let provenance = Provenance {
        settings: format!(
            "eval fold: {} cycles, l={} k={} m={} R={} λ={} at {} Hz",
            cycles.len(),
            s.window,
            s.horizon,
            s.stride,
            s.rank,
            s.lambda,
            s.rate_hz
        ),
        forewarn_version: env!("CARGO_PKG_VERSION").to_string(),
        ..Provenance::default()
    };
    let mut model = fit::fit_collection(&reference, s.rate_hz, &s.fit_settings(), provenance)?;
    fit::ensemble::attach(&mut model, cycles, 3.0, 0.995);
    Ok(model)
}

/// A [`Predictor`] driven as an offline [`Forecaster`].
pub struct PredictorForecaster {
    name: String,
    predictor: Predictor,
    dt_ns: u64,
    seq: u64,
    /// The hazard stage's default sphere z (the reach bound counts as reach / z of spread).
    z: f64,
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
            z: crate::hazard::HazardSettings::default().shapes.z,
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
        let steps = f.steps.min(f.positions.len()).min(f.reach.len());
        // The forecast's hard reach bound enters the sphere radius unscaled (z·σ + reach); as
        // one spread it counts as reach / z at the hazard stage's default z.
        let z = self.z;
        let spread = |sg: &[f64; NUM_JOINTS], rc: &[f64; NUM_JOINTS]| {
            let mut o = [0.0; NUM_JOINTS];
            for ((o, s), r) in o.iter_mut().zip(sg).zip(rc) {
                *o = s + r / z;
            }
            o
        };
        for (i, o) in out.iter_mut().enumerate() {
            if steps == 0 {
                *o = f.current;
                sigma[i] = spread(&f.current_sigma, &f.current_reach);
            } else {
                let s = i.min(steps - 1);
                *o = f.positions[s];
                sigma[i] = spread(&f.sigma[s], &f.reach[s]);
            }
        }
        true
    }
}
