//! The model: everything the online predictor needs, as fitted by `forewarn fit`.
//!
//! In-memory form here; the versioned, checksummed file format (save/load) lives in
//! [`crate::model_file`] (written by `fit`, read by `run`, `eval`, `inspect`).
//!
//! # Index conventions (shared by fit, predict and eval)
//! * The reference cycle has `n = reference.len()` frames of [`Angles`].
//! * The **extended reference** has `window + n` frames: the last `window` frames of the
//!   reference prepended to it. Its frame `e` is `reference[(e + n − window) mod n]` for any
//!   `e ≥ 0` (so indices past the end wrap around the cycle); see [`Model::extended_frame`].
//! * Regression model i has its predictor window = extended frames
//!   `[newest + 1 − window, newest]` and its response window = the same shifted by `horizon`
//!   (the last `horizon` response frames are the future). `newest` runs over
//!   `window − 1 + j·stride`, j = 0, 1, … while `newest < window − 1 + n`.
//! * Channel order of a frame: `p = joint + 10 · axis` ([`crate::skeleton::flatten_angles`]).
//!   `b` is the 30 × 30 unfolded coefficient array `Bmat` stored column-major:
//!   `b[p + 30 · q]`, so that `y[q] = Σ_p x[p] · b[p + 30 q]` (= Lock's `ctprod(X, B, 2)`).

use serde::{Deserialize, Serialize};

use crate::skeleton::{Angles, Lengths, NUM_CHANNELS, NUM_JOINTS, Pose};

/// How uncertainty was obtained for a model collection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum UncertaintyMethod {
    /// The seed's predictive variation (ensemble of noisy reference copies), Monte Carlo.
    EnsembleMonteCarlo,
    /// The same, in closed form (the model is linear).
    EnsembleClosedForm,
    /// Lock's posterior predictive (`rrrBayes` Gibbs sampler).
    PosteriorPredictive,
}

/// One tensor-on-tensor regression model B_i of the dense collection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegressionModel {
    /// Extended-reference index of the newest predictor frame (see module doc).
    pub newest: usize,
    /// `Bmat`, 30 × 30, column-major: `b[p + 30 q]`.
    pub b: Vec<f64>,
    /// 1-σ of each predicted angle channel per future step: `sigma_angle[step · 30 + p]`,
    /// `horizon × 30`, radians.
    pub sigma_angle: Vec<f64>,
    /// 1-σ positional spread per future step and joint, metres in the cell frame:
    /// `sigma_m[step · 10 + joint]`, `horizon × 10`.
    pub sigma_m: Vec<f64>,
    /// Final ALS objective (SSE + λ‖B‖²) of this fit.
    pub objective: f64,
    /// ALS sweeps used.
    pub sweeps: u32,
}

/// Where a model came from (stored in the file, printed by `inspect`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The recordings used (paths as given).
    pub recordings: Vec<String>,
    /// Which cycles of those recordings formed the reference.
    pub cycles: Vec<String>,
    /// The full command line or settings summary.
    pub settings: String,
    /// forewarn version that wrote the model.
    pub forewarn_version: String,
    /// True when the recordings are synthetic (the bundled generator).
    pub synthetic: bool,
}

/// A fitted model collection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Skeleton identifier; must equal [`SKELETON_ID`].
    pub skeleton: String,
    /// Frame rate of the reference, Hz.
    pub rate_hz: f64,
    /// l: predictor window, frames.
    pub window: usize,
    /// k: horizon, frames (k ≤ l).
    pub horizon: usize,
    /// m: one model every `stride` frames.
    pub stride: usize,
    /// CP rank R.
    pub rank: usize,
    /// Ridge penalty λ.
    pub lambda: f64,
    /// Fixed segment lengths for the back-transform (median observed), m.
    pub bone_lengths: Lengths,
    /// The reference cycle (per-step mean of the resampled cycles), radians.
    pub reference: Vec<Angles>,
    /// Per-step spread (standard deviation across cycles) of the reference, radians.
    pub reference_spread: Vec<Angles>,
    /// Number of cycles averaged into the reference.
    pub cycles_used: usize,
    /// The dense collection, ordered by `newest`.
    pub models: Vec<RegressionModel>,
    /// How `sigma_angle` / `sigma_m` were computed.
    pub uncertainty: UncertaintyMethod,
    /// Provenance.
    pub provenance: Provenance,
    /// The recorded cycles the reference was built from, at `rate_hz`, joint positions in the
    /// cell frame (m): the members of the run-time replay ensemble
    /// ([`crate::ensemble`]). Empty for a format-1 file (the seed's method only).
    pub cycles: Vec<Vec<Pose>>,
    /// Scale of the ensemble's spread, calibrated at fit time by leave-one-cycle-out
    /// (`fit::ensemble::attach`) so that z = 3 balls hold the target share of
    /// held-out joints; 1 when not calibrated.
    pub ensemble_sigma_scale: f64,
}

/// The skeleton this build of forewarn understands.
pub const SKELETON_ID: &str = "forewarn-10: hip spine neck head l_shoulder l_elbow l_hand r_shoulder r_elbow r_hand";

impl Model {
    /// Reference frames `n`.
    pub fn reference_len(&self) -> usize {
        self.reference.len()
    }

    /// Extended-reference length `window + n`.
    pub fn extended_len(&self) -> usize {
        self.window + self.reference.len()
    }

    /// Frame `e` of the extended reference (wraps around the cycle; see module doc).
    /// Returns `None` only for an empty reference.
    pub fn extended_frame(&self, e: usize) -> Option<&Angles> {
        let n = self.reference.len();
        if n == 0 {
            return None;
        }
        let idx = (e % n + n - self.window % n) % n;
        self.reference.get(idx)
    }

    /// Checks the internal consistency of a model (dimensions, finiteness, ordering).
    /// Used by the loader and by `fit` before writing.
    pub fn validate(&self) -> Result<(), ModelInvalid> {
        let bad = |what: &str| Err(ModelInvalid(what.to_string()));
        if self.skeleton != SKELETON_ID {
            return Err(ModelInvalid(format!("skeleton is {:?}, this build expects {:?}", self.skeleton, SKELETON_ID)));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return bad("rate_hz must be finite and > 0");
        }
        if self.window == 0 || self.horizon == 0 || self.horizon > self.window {
            return Err(ModelInvalid(format!("need 0 < horizon ≤ window, got horizon {} window {}", self.horizon, self.window)));
        }
        if self.stride == 0 || self.rank == 0 {
            return bad("stride and rank must be ≥ 1");
        }
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return bad("lambda must be finite and ≥ 0");
        }
        if self.reference.is_empty() || self.reference.len() != self.reference_spread.len() {
            return bad("reference and reference_spread must be non-empty and of equal length");
        }
        if !self.bone_lengths.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return bad("bone lengths must be finite and ≥ 0");
        }
        let finite = |a: &Angles| a.iter().flatten().all(|x| x.is_finite());
        if !self.reference.iter().all(finite) || !self.reference_spread.iter().all(finite) {
            return bad("reference contains non-finite values");
        }
        if self.models.is_empty() {
            return bad("the collection has no models");
        }
        for (i, c) in self.cycles.iter().enumerate() {
            if c.len() < 2 {
                return Err(ModelInvalid(format!("recorded cycle {i} has {} frames (need ≥ 2)", c.len())));
            }
            if !c.iter().flatten().flatten().all(|x| x.is_finite()) {
                return Err(ModelInvalid(format!("recorded cycle {i} contains non-finite positions")));
            }
        }
        if !(self.ensemble_sigma_scale.is_finite() && self.ensemble_sigma_scale > 0.0) {
            return Err(ModelInvalid(format!("ensemble_sigma_scale {} must be finite and > 0", self.ensemble_sigma_scale)));
        }
        let mut last = None;
        for (i, m) in self.models.iter().enumerate() {
            if m.b.len() != NUM_CHANNELS * NUM_CHANNELS
                || m.sigma_angle.len() != self.horizon * NUM_CHANNELS
                || m.sigma_m.len() != self.horizon * NUM_JOINTS
            {
                return Err(ModelInvalid(format!(
                    "model {i}: b has {} entries (want {}), sigma_angle {} (want {}), sigma_m {} (want {})",
                    m.b.len(),
                    NUM_CHANNELS * NUM_CHANNELS,
                    m.sigma_angle.len(),
                    self.horizon * NUM_CHANNELS,
                    m.sigma_m.len(),
                    self.horizon * NUM_JOINTS
                )));
            }
            if !m.b.iter().chain(&m.sigma_angle).chain(&m.sigma_m).all(|x| x.is_finite()) {
                return Err(ModelInvalid(format!("model {i}: non-finite coefficients or spreads")));
            }
            if m.sigma_m.iter().any(|x| *x < 0.0) || m.sigma_angle.iter().any(|x| *x < 0.0) {
                return Err(ModelInvalid(format!("model {i}: negative spread")));
            }
            if m.newest >= self.extended_len() || last.is_some_and(|l| m.newest <= l) {
                return Err(ModelInvalid(format!(
                    "model {i}: newest index {} out of order or beyond the extended reference ({})",
                    m.newest,
                    self.extended_len()
                )));
            }
            last = Some(m.newest);
        }
        Ok(())
    }
}

/// A model that is internally inconsistent; the text says what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid model: {0}")]
pub struct ModelInvalid(pub String);
