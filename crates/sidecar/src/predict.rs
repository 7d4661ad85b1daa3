//! The online predictor: one person's pose frames in, a [`Forecast`] out, every frame.
//!
//! Input → output: [`PoseFrame`] (+ the host's `now_ns`) → [`Forecast`] (positions and 1-σ
//! spreads per joint for the model's `k` steps, the current pose, the matched phase, the match
//! cost, the model index and [`crate::wire::reason`] bits). Built once from a [`Model`] by
//! `run`/[`crate::pipeline`] and `eval`; [`Predictor::step`] is called for every frame.
//!
//! # Per frame
//! 1. **Sequence**: a repeated or older `seq` with an older or equal stamp is dropped (the
//!    previous forecast is handed out again with `SEQUENCE_ANOMALY`); an older `seq` with a newer
//!    stamp is a publisher restart: re-sync (reset, then accept); a jump forward is accepted and
//!    flagged. A change of `person` id re-syncs too.
//! 2. **Timing**: a stamp more than `max_future_s` ahead of `now_ns` is replaced by `now_ns`
//!    and the forecast is conservative; a stamp older than `max_age_s` keeps the frame but makes
//!    the forecast conservative with the reach bound grown by the age; a stamp that does not advance is
//!    dropped. All set `TIMING_ANOMALY`.
//! 3. **Pose**: a joint is rejected when its `valid` bit is clear, a coordinate is non-finite or
//!    beyond `coordinate_limit_m` (`POSE_INVALID`), it moved faster than `max_joint_speed_mps`
//!    since it was last accepted, or its bone left the model's length by more than the
//!    tolerance (`IMPLAUSIBLE_MOTION`). A rejected joint is **held** at its last accepted
//!    position; its reach bound grows as `max_human_speed_mps × age`. While every held joint is younger
//!    than `max_hold_s` the model forecast is used for the other joints (held ones get the
//!    conservative treatment); beyond that the whole forecast is conservative.
//! 4. **Resampling** onto the model's time grid (`dt = 1/rate_hz`): a frame within ¼ dt of the
//!    next grid slot fills it as is; a faster stream is decimated (frames between slots update
//!    only the current pose); a slower stream or a gap of up to `max_fill_s` is filled by linear
//!    interpolation (`TIMING_ANOMALY` for a gap); a longer gap resets the window (warm-up again).
//!    A measured rate off the model's by more than `rate_tolerance` sets `TIMING_ANOMALY`.
//! 5. **Window and phase**: each grid slot's joint angles (Eq. 4) go into the ring of the last l
//!    frames and into the [`crate::phase`] matcher (exact or fast). Until l slots are in,
//!    `WARMING_UP` and a conservative forecast.
//! 6. **Model forecast** every `update_every` slots, by the selected [`PredictorMethod`]:
//!    * [`PredictorMethod::Ensemble`] (the default): the per-cycle replay ensemble
//!      ([`crate::ensemble`]) — every recorded cycle of the model matched on its own (fast
//!      banded DTW), its motion after the match replayed from the observed pose, the
//!      cost-weighted mean as the forecast and the members' spread (calibrated at fit time) as
//!      σ. No member with a good match → `PHASE_MATCH_POOR`, conservative. Steps 7 and 9 below
//!      belong to the seed's method (the replay is anchored at the observed pose by
//!      construction, and a member that says "stays" is one of the hypotheses).
//!    * [`PredictorMethod::Seed`], the seed's method: the match picks the model B_i with the
//!      cyclically nearest `newest`; for each of the last k window frames `y = x · Bmat` (the
//!      last k response rows are the future); the back-transform (faithful
//!      [`skeleton::from_angles`] or [`skeleton::from_angles_normalized`]) with the model's bone
//!      lengths gives positions. A poor match (`PHASE_MATCH_POOR`) gives a conservative forecast.
//! 7. **Anchoring** (seed §4.2.3, "appended to the last observed position"), selectable:
//!    [`Anchor::Hip`] (default) puts the predicted hip at the observed hip and builds the limbs
//!    from the predicted angles (the paper's literal reading); [`Anchor::Offset`] also
//!    reconstructs the current frame through the model (`y = x_{t−k} · Bmat`, the response row
//!    of "now") and adds, per joint, the difference between the observed pose and that
//!    reconstruction to every predicted step — step 0 is then continuous with the observed pose,
//!    but the model's error in reconstructing "now" from a frame k old is added to every step.
//!    Measured (`forewarn eval`, median SEE at 0.5 s / 1 s, 30 Hz, l = 1 s): HDM05 48 clips,
//!    hip 2.281 / 3.092 m against offset 3.274 / 3.973 m; the synthetic task (9 cycles, seed 2)
//!    0.338 / 0.556 m against 0.782 / 1.054 m. Offset was the default until 2026-12-14.
//! 8. **Between model updates** (and for frames between grid slots) the last model forecast is
//!    shifted to the frame's time (linear interpolation between its steps, its tail held with σ
//!    with its reach bound growing at the conservative speed) and re-anchored at the current pose.
//! 9. **Pause**: when the mean joint speed over the last ~0.5 s is below `pause_speed_mps`, the
//!    model (which maps each frame to the frame k later) predicts that the person stays. Each
//!    predicted step's reach bound is then widened to reach the current pose and the reference cycle's own
//!    continuation from the matched phase (unit speed, anchored the same way), so the forecast
//!    covers both "stays" and "resumes".
//!
//! The **conservative forecast** holds the current pose with the tracking spread
//! `σ_i = σ_current` and the reach bound
//! `reach_i = reach_current + max_human_speed_mps · (i + 1) · dt` and sets
//! `CONSERVATIVE_FORECAST`. The spread of a model forecast is the model's `sigma_m`.
//!
//! # Spread and reach
//! [`Forecast::sigma`] is statistical (1-σ, scaled by the sphere's z); [`Forecast::reach`] is a
//! hard distance bound (the bounded human speed times a time, or the distance to a second
//! hypothesis) and is added to the sphere radius unscaled. Folding the speed bound into σ would
//! multiply the assumed human speed by z (×3 at the default z: 6 m/s), which stops the robot
//! for people well outside any reach they could make.
//! A forecast with `steps == 0` means "no pose yet" (never all joints seen).
//!
//! # Cost
//! Fast mode at the paper's settings (60 Hz, l = 240, k = 60, 2,700-frame extended reference):
//! validation and Eq. 4 O(10), one banded DTW step (81 cells), 61 products of a 30-vector with a
//! 30 × 30 matrix, 60 back-transforms — a few µs (`benches/predict.rs`, `predict/step`). Exact
//! mode adds a 2,700 × 30 distance row per frame and a 240 × 2,700-cell DTW per update.
//!
//! # Allocation
//! [`Predictor::new`] sizes every buffer; [`Predictor::step`], [`Predictor::reset`],
//! [`Predictor::forecast`] and [`Predictor::counters`] allocate nothing and cannot panic.

use std::sync::Arc;

use crate::forecast::Forecast;
use crate::model::Model;
use crate::phase::{AngleWindow, MatchQuality, PhaseError, PhaseMatch, PhaseMatcher, PhaseSettings};
use crate::skeleton::{self, Lengths, NUM_CHANNELS, NUM_JOINTS, Pose};
use crate::wire::{PoseFrame, reason};

mod gate;
mod kernels;
mod resample;

use gate::{Admitted, Checked, Gate, Gated, Joints};
pub use kernels::{BT_STRIDE, back_transform_flat, contract, contract_t32, cos_lanes, fast_cos, to_lanes, transpose_pad};
use kernels::{lerp_pose, rollout};
use resample::Resampler;

pub use crate::phase::PhaseMode;

/// How predicted angles become positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum BackTransform {
    /// The paper's `J = P + d̄ · cos α` (the three cosines as predicted).
    #[default]
    Faithful,
    /// The direction-cosine vector scaled to unit length first (bones keep their length).
    Normalized,
}

/// How the forecast is tied to the observed pose (see the module doc, step 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Anchor {
    /// Per-joint offset between the observed pose and the model's reconstruction of it.
    Offset,
    /// Hip at the observed hip, limbs from the predicted angles (the seed's reading; default).
    #[default]
    Hip,
}

/// Which forecaster makes the model forecast (step 6 of the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PredictorMethod {
    /// The per-cycle replay ensemble ([`crate::ensemble`]): the best held-out SEE measured
    /// (docs/eval.md), the default. Needs a model with recorded cycles (file format 2).
    #[default]
    Ensemble,
    /// The seed's method: phase match → the nearest regression model B_i → contracted product →
    /// back-transform (exact with `phase_mode = Exact`, as published).
    Seed,
}

impl PredictorMethod {
    /// The config / command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ensemble => "ensemble",
            Self::Seed => "seed",
        }
    }
}

/// Settings of the predictor. `Default` gives the values documented per field.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictorSettings {
    /// The forecaster (default [`PredictorMethod::Ensemble`]).
    pub method: PredictorMethod,
    /// Settings of the ensemble method.
    pub ensemble: crate::ensemble::EnsembleSettings,
    /// Exact or fast phase matching (default fast).
    pub phase_mode: PhaseMode,
    /// Phase matcher settings; `None` = [`PhaseSettings::for_model`] with `phase_mode`.
    pub phase: Option<PhaseSettings>,
    /// u: a model forecast every `update_every` grid slots (≥ 1; default 1).
    pub update_every: usize,
    /// Back-transform variant (default faithful).
    pub back_transform: BackTransform,
    /// Anchoring variant (default hip).
    pub anchor: Anchor,
    /// Bounded human speed for conservative spreads, m/s (default 2.0).
    pub max_human_speed_mps: f64,
    /// A joint moving faster than this since it was last accepted is rejected, m/s (default 6.0).
    pub max_joint_speed_mps: f64,
    /// Slack added to the joint-jump limit, m (default 0.05).
    pub jump_margin_m: f64,
    /// Relative bone-length tolerance against the model's lengths (default 0.25).
    pub bone_tolerance_rel: f64,
    /// Absolute bone-length slack, m (default 0.03).
    pub bone_tolerance_abs_m: f64,
    /// Coordinates beyond ±this are invalid, m (default 20).
    pub coordinate_limit_m: f64,
    /// A joint may be held this long before the whole forecast turns conservative, s (default 0.1).
    pub max_hold_s: f64,
    /// Gaps up to this are interpolated; longer ones reset the window, s (default 0.25).
    pub max_fill_s: f64,
    /// Stamps further ahead of `now_ns` are from the future, s (default 0.02).
    pub max_future_s: f64,
    /// Stamps older than this are stale, s (default 0.1).
    pub max_age_s: f64,
    /// Relative deviation of the measured frame rate from the model's that is flagged (default 0.15).
    pub rate_tolerance: f64,
    /// 1-σ tracking noise of an observed joint, m (default 0.01).
    pub tracking_sigma_m: f64,
    /// Mean joint speed below which the person counts as paused, m/s (default 0.05).
    pub pause_speed_mps: f64,
}

impl Default for PredictorSettings {
    fn default() -> Self {
        Self {
            method: PredictorMethod::Ensemble,
            ensemble: crate::ensemble::EnsembleSettings::default(),
            phase_mode: PhaseMode::Fast,
            phase: None,
            update_every: 1,
            back_transform: BackTransform::Faithful,
            anchor: Anchor::Hip,
            max_human_speed_mps: 2.0,
            max_joint_speed_mps: 6.0,
            jump_margin_m: 0.05,
            bone_tolerance_rel: 0.25,
            bone_tolerance_abs_m: 0.03,
            coordinate_limit_m: 20.0,
            max_hold_s: 0.1,
            max_fill_s: 0.25,
            max_future_s: 0.02,
            max_age_s: 0.1,
            rate_tolerance: 0.15,
            tracking_sigma_m: 0.01,
            pause_speed_mps: 0.05,
        }
    }
}

/// Setup errors of the predictor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PredictorError {
    /// The model failed its own consistency check.
    #[error(transparent)]
    Model(#[from] crate::model::ModelInvalid),
    /// The phase matcher could not be built.
    #[error(transparent)]
    Phase(#[from] PhaseError),
    /// The ensemble could not be built (e.g. a model without recorded cycles).
    #[error(transparent)]
    Ensemble(#[from] crate::ensemble::EnsembleError),
    /// A predictor setting is out of range.
    #[error("predictor setting {name} = {value} is out of range ({why})")]
    Setting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        why: &'static str,
    },
}

/// What the predictor has seen and done (monotonic counts since construction).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PredictorCounters {
    /// `step` calls.
    pub frames: u64,
    /// Model forecasts computed.
    pub predictions: u64,
    /// Frames answered with a shifted earlier model forecast.
    pub reused: u64,
    /// Frames answered with the conservative forecast.
    pub conservative: u64,
    /// Frames while the window was filling.
    pub warming_up: u64,
    /// Frames with at least one invalid joint (mask, NaN/inf, out of range).
    pub invalid_frames: u64,
    /// Joints rejected for a jump or a bone length.
    pub implausible_joints: u64,
    /// Frames with a repeated `seq`.
    pub seq_repeats: u64,
    /// Frames with an older `seq` (dropped).
    pub seq_back: u64,
    /// Forward jumps of `seq`.
    pub seq_jumps: u64,
    /// Re-syncs (publisher restart, person change).
    pub resyncs: u64,
    /// Stamps from the future.
    pub future_stamps: u64,
    /// Stale stamps.
    pub stale_stamps: u64,
    /// Stamps that did not advance (dropped).
    pub time_back: u64,
    /// Gaps filled by interpolation.
    pub gaps_filled: u64,
    /// Grid slots filled by interpolation (gaps and slower streams).
    pub slots_interpolated: u64,
    /// Window resets after a long gap.
    pub gap_resets: u64,
    /// Frames flagged for a rate off the model's.
    pub rate_anomalies: u64,
    /// Frames with a poor or missing phase match (window full).
    pub phase_poor: u64,
    /// Frames with every joint rejected.
    pub empty_frames: u64,
}

/// The online predictor for one person (see the module doc). Its state is one value per stage
/// of [`Predictor::step`], in data-path order.
#[derive(Debug, Clone)]
pub struct Predictor {
    settings: PredictorSettings,
    /// The model: coefficients and sizes, fixed after construction.
    coef: Coefficients,
    /// Gate: sequence and timing (steps 1–2).
    gate: Gate,
    /// Gate: the held pose (step 3).
    joints: Joints,
    /// Grid slots (step 4).
    resampler: Resampler,
    /// Window and phase (step 5).
    phase: Phase,
    /// The last model forecast (steps 6–9).
    mf: ModelForecast,
    // output
    out: Forecast,
    counters: PredictorCounters,
}

/// The model as the forecast stage reads it.
#[derive(Debug, Clone)]
struct Coefficients {
    horizon: usize,
    /// Frames of the extended reference.
    n: usize,
    dt_s: f64,
    dt_ns: f64,
    lengths: Lengths,
    /// All models' `Bmat` in the [`transpose_pad`] layout.
    bt32: Arc<[f32]>,
    sigma_m: Arc<[f64]>,
    table: Arc<[usize]>,
    model_count: usize,
    /// Cyclic reference, n × 30, model channel order.
    reference: Arc<[f64]>,
}

/// The phase stage (step 5): the window of joint angles and the matcher (the seed's) or the
/// replay ensemble, with the last match used.
#[derive(Debug, Clone)]
pub(crate) struct Phase {
    matcher: PhaseMatcher,
    win: AngleWindow,
    /// The replay ensemble (method ensemble), else `None`.
    ensemble: Option<crate::ensemble::Ensemble>,
    last_match: PhaseMatch,
    /// Frames of the cycle `last_match` refers to (the model's reference, or an ensemble member).
    last_match_len: usize,
}

impl Phase {
    /// One grid slot's joint angles into the window and the matcher (or the ensemble).
    fn observe(&mut self, pose: &Pose) {
        self.win.push(&skeleton::flat_angles(pose));
        match self.ensemble.as_mut() {
            Some(e) => e.observe(&self.win),
            None => self.matcher.observe(&self.win),
        }
    }

    /// An empty window, no match.
    fn reset(&mut self) {
        self.win.clear();
        self.matcher.reset();
        if let Some(e) = self.ensemble.as_mut() {
            e.reset();
        }
        self.last_match = PhaseMatch::NONE;
    }
}

/// The model forecast: index 0 = anchor at `ns`, index s = future step s − 1.
#[derive(Debug, Clone)]
struct ModelForecast {
    poses: Vec<Pose>,
    sigma: Vec<[f64; NUM_JOINTS]>,
    ns: u64,
    valid: bool,
    model: usize,
    /// The reference's own continuation from the matched phase, anchored like `poses`
    /// (computed while the person is paused).
    alt_poses: Vec<Pose>,
    alt_valid: bool,
}

const NO_POSE: Pose = [[0.0; 3]; NUM_JOINTS];

impl Predictor {
    /// Builds a predictor for `model`: validates it, copies its coefficients and sizes every
    /// buffer (window ring, phase matcher, forecast storage).
    ///
    /// # Errors
    /// [`PredictorError`] for an invalid model or out-of-range settings.
    pub fn new(model: &Model, settings: &PredictorSettings) -> Result<Predictor, PredictorError> {
        model.validate()?;
        let s = settings;
        check_settings(s)?;
        let phase = match &s.phase {
            Some(p) => {
                let mut p = p.clone();
                p.mode = s.phase_mode;
                p
            }
            None => PhaseSettings::for_model(model, s.phase_mode),
        };
        let ensemble = match s.method {
            PredictorMethod::Ensemble => Some(crate::ensemble::Ensemble::new(model, &phase, &s.ensemble)?),
            PredictorMethod::Seed => None,
        };
        let matcher = PhaseMatcher::new(model, &phase)?;
        let k = model.horizon;
        let mut bt32 = Vec::with_capacity(model.models.len() * NUM_CHANNELS * BT_STRIDE);
        let mut sigma_m = Vec::with_capacity(model.models.len() * k * NUM_JOINTS);
        for m in &model.models {
            bt32.extend_from_slice(&transpose_pad(&m.b));
            sigma_m.extend_from_slice(&m.sigma_m);
        }
        let dt_s = 1.0 / model.rate_hz;
        let mut reference = Vec::with_capacity(model.reference_len() * NUM_CHANNELS);
        let mut flat = [0.0; NUM_CHANNELS];
        for a in &model.reference {
            skeleton::flatten_angles(a, &mut flat);
            reference.extend_from_slice(&flat);
        }
        Ok(Predictor {
            settings: s.clone(),
            coef: Coefficients {
                horizon: k,
                n: model.reference_len(),
                dt_s,
                dt_ns: dt_s * 1e9,
                lengths: model.bone_lengths,
                bt32: bt32.into(),
                sigma_m: sigma_m.into(),
                table: crate::phase::nearest_model_table(model).into(),
                model_count: model.models.len(),
                reference: reference.into(),
            },
            gate: Gate::default(),
            joints: Joints::new(),
            resampler: Resampler::new(dt_s, (s.max_fill_s * model.rate_hz).floor() as usize),
            phase: Phase {
                matcher,
                win: AngleWindow::new(model.window),
                ensemble,
                last_match: PhaseMatch::NONE,
                last_match_len: model.reference_len(),
            },
            mf: ModelForecast {
                poses: vec![NO_POSE; k + 1],
                sigma: vec![[0.0; NUM_JOINTS]; k + 1],
                ns: 0,
                valid: false,
                model: 0,
                alt_poses: vec![NO_POSE; k + 1],
                alt_valid: false,
            },
            out: Forecast::with_capacity(k),
            counters: PredictorCounters::default(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &PredictorSettings {
        &self.settings
    }

    /// The latest forecast (the same storage `step` returns).
    pub fn forecast(&self) -> &Forecast {
        &self.out
    }

    /// Counters since construction.
    pub fn counters(&self) -> &PredictorCounters {
        &self.counters
    }

    /// Re-seeds of the fast phase band.
    pub fn relocalizations(&self) -> u64 {
        self.phase.matcher.relocalizations()
    }

    /// Number of regression models.
    pub fn model_count(&self) -> usize {
        self.coef.model_count
    }

    /// The last phase match used.
    pub fn last_match(&self) -> &PhaseMatch {
        &self.phase.last_match
    }

    /// Forgets everything about the stream (window, phase, held joints, sequence state);
    /// counters are kept. The next frame starts a new warm-up.
    ///
    /// # Allocation
    /// None.
    pub fn reset(&mut self) {
        self.gate.forget();
        self.forget_stream();
    }

    /// [`Predictor::reset`] but for the gate's sequence state.
    fn forget_stream(&mut self) {
        self.joints.forget();
        self.reset_window();
        self.out.steps = 0;
        self.out.reasons = reason::WARMING_UP;
    }

    fn reset_window(&mut self) {
        self.phase.reset();
        self.mf.valid = false;
        self.resampler.reset();
    }

    /// Hand out the previous forecast again with extra reason bits.
    fn reissue(&mut self, extra: u32) -> &Forecast {
        self.out.reasons |= extra;
        &self.out
    }

    /// Feeds one pose frame; returns the forecast for it. Never fails: bad input gives a flagged
    /// (and, where needed, conservative) forecast and bumps a counter.
    ///
    /// `now_ns`: the host's CLOCK_MONOTONIC time when the frame is processed.
    ///
    /// The stages, in order (module doc steps): gate ([`Gate`]: sequence and timing; [`Joints`]:
    /// pose validation) → resample ([`Resampler`]) → phase ([`Phase`]) → forecast
    /// ([`Predictor::forecast_stage`], on the kernels of [`kernels`]) → output.
    ///
    /// # Allocation
    /// None.
    pub fn step(&mut self, frame: &PoseFrame, now_ns: u64) -> &Forecast {
        self.counters.frames += 1;
        // 1.–2. gate: sequence and timing
        let mut g = match self.gate.admit(frame, now_ns, &self.settings, &mut self.counters) {
            Gated::Reissue(extra) => return self.reissue(extra),
            Gated::Pass(g) => g,
        };
        if g.resync {
            self.forget_stream();
        }
        // 3. gate: pose validation
        let checked = self.joints.check(frame, &mut g, &self.settings, &self.coef.lengths, &mut self.counters);
        self.out.person = frame.person;
        self.out.pose_seq = frame.seq;
        self.out.pose_stamp_ns = g.stamp;
        self.out.dt_s = self.coef.dt_s;
        self.out.valid_joints = checked.accepted;
        if self.joints.ever_seen != crate::wire::ALL_JOINTS_VALID {
            // no complete pose yet: nothing to forecast from
            self.out.steps = 0;
            self.out.reasons = g.reasons | reason::WARMING_UP | reason::CONSERVATIVE_FORECAST;
            self.out.current = self.joints.held;
            self.counters.warming_up += 1;
            return &self.out;
        }
        if checked.accepted == 0 {
            self.counters.empty_frames += 1;
            g.conservative = true;
        } else {
            // 4. resample onto the model grid, 5. window and phase
            g.reasons |= self.resample(g.stamp);
        }
        if checked.max_held_s > self.settings.max_hold_s {
            g.conservative = true;
        }
        self.write_current(&checked.held_age, g.extra_age_s);
        // 6.–9. forecast
        self.forecast_stage(&mut g);
        self.write_output(&g, &checked)
    }

    /// Steps 4–5: the resampler's new slots through the phase stage. Returns reason bits.
    fn resample(&mut self, stamp: u64) -> u32 {
        let cur = self.joints.held;
        let (reasons, window_reset) = self.resampler.resample(stamp, &cur, &mut self.phase, &self.settings, &mut self.counters);
        if window_reset {
            self.mf.valid = false;
        }
        reasons
    }

    /// The current pose and its spread and reach (held joints reach further with their age).
    fn write_current(&mut self, held_age: &[f64; NUM_JOINTS], extra_age_s: f64) {
        let v = self.settings.max_human_speed_mps;
        self.out.current = self.joints.held;
        for (j, (cs, cr)) in self.out.current_sigma.iter_mut().zip(self.out.current_reach.iter_mut()).enumerate() {
            let age = held_age.get(j).copied().unwrap_or(0.0);
            *cs = self.settings.tracking_sigma_m;
            *cr = v * (age + extra_age_s);
        }
    }

    /// Steps 6–9 up to the model forecast: warm-up, a new model forecast when one is due, the
    /// match quality; sets `g.conservative` where the model forecast cannot be used.
    fn forecast_stage(&mut self, g: &mut Admitted) {
        if !self.phase.win.is_full() {
            g.reasons |= reason::WARMING_UP;
            self.counters.warming_up += 1;
            g.conservative = true;
            return;
        }
        // 6. model forecast every u slots
        let due = !self.mf.valid || self.resampler.slots_since_pred >= self.settings.update_every;
        if due && self.resampler.have_slot {
            self.predict_model();
        }
        match self.phase.last_match.quality {
            MatchQuality::Good => {}
            _ => {
                g.reasons |= reason::PHASE_MATCH_POOR;
                self.counters.phase_poor += 1;
                g.conservative = true;
            }
        }
        if !self.mf.valid {
            g.conservative = true;
        }
    }

    /// The output: phase and model fields, then the steps — conservative, or the model forecast
    /// shifted to the frame's time and re-anchored at the current pose.
    fn write_output(&mut self, g: &Admitted, checked: &Checked) -> &Forecast {
        let pm = &self.phase.last_match;
        self.out.phase_index = pm.index;
        self.out.phase = if self.phase.last_match_len > 0 { pm.phase as f64 / self.phase.last_match_len as f64 } else { 0.0 };
        self.out.match_cost = pm.cost;
        self.out.model_index = self.mf.model;
        self.out.steps = self.coef.horizon;
        let mut reasons = g.reasons;
        if g.conservative {
            self.counters.conservative += 1;
            self.write_conservative();
            reasons |= reason::CONSERVATIVE_FORECAST;
        } else {
            self.write_from_model(g.stamp, checked.held_mask, &checked.held_age);
        }
        self.out.reasons = reasons;
        &self.out
    }

    fn back_transform(&self, y: &[f32; BT_STRIDE], root: Option<[f64; 3]>, out: &mut Pose) {
        let normalize = self.settings.back_transform == BackTransform::Normalized;
        back_transform_flat(y, &self.coef.lengths, root, normalize, out);
    }

    /// Phase match → B_i → contracted product → back-transform → `mf` (anchored at the
    /// newest slot).
    fn predict_model(&mut self) {
        if self.phase.ensemble.is_some() {
            self.predict_ensemble();
            return;
        }
        let pm = self.phase.matcher.current();
        self.phase.last_match = pm;
        self.resampler.slots_since_pred = 0;
        if pm.quality != MatchQuality::Good {
            self.mf.valid = false;
            return;
        }
        let mi = self.coef.table.get(pm.phase).copied().unwrap_or(0);
        let nn = NUM_CHANNELS * BT_STRIDE;
        let k = self.coef.horizon;
        let (Some(b), Some(sig)) =
            (self.coef.bt32.get(mi * nn..(mi + 1) * nn), self.coef.sigma_m.get(mi * k * NUM_JOINTS..(mi + 1) * k * NUM_JOINTS))
        else {
            self.mf.valid = false;
            return;
        };
        let anchor = self.resampler.slot_pose;
        let root = match self.settings.anchor {
            Anchor::Offset => None,
            Anchor::Hip => Some(anchor[0]),
        };
        let off = self.anchor_offset(b, &anchor);
        if let Some(p0) = self.mf.poses.get_mut(0) {
            *p0 = anchor;
        }
        if let Some(s0) = self.mf.sigma.get_mut(0) {
            *s0 = [0.0; NUM_JOINTS];
        }
        let normalize = self.settings.back_transform == BackTransform::Normalized;
        if !rollout(&self.phase.win, k, b, &self.coef.lengths, root, normalize, &off, &mut self.mf.poses) {
            self.mf.valid = false;
            return;
        }
        for i in 0..k {
            if let (Some(s), Some(src)) = (self.mf.sigma.get_mut(i + 1), sig.get(i * NUM_JOINTS..(i + 1) * NUM_JOINTS)) {
                s.copy_from_slice(src);
            }
        }
        self.mf.alt_valid = false;
        if self.resampler.speed_ema < self.settings.pause_speed_mps {
            self.reference_continuation(pm.phase, root);
        }
        self.mf.ns = self.resampler.slot_ns;
        self.mf.valid = true;
        self.mf.model = mi;
        self.counters.predictions += 1;
    }

    /// Step 7, [`Anchor::Offset`]: per joint, the observed `anchor` minus the model's
    /// reconstruction of "now" (`y = x_{t−k} · B`, or the observed angles when the window is no
    /// longer than the horizon); zero with [`Anchor::Hip`].
    fn anchor_offset(&self, b: &[f32], anchor: &Pose) -> [[f64; 3]; NUM_JOINTS] {
        let mut off = [[0.0; 3]; NUM_JOINTS];
        if self.settings.anchor == Anchor::Offset {
            let mut y = [0.0f32; BT_STRIDE];
            let mut bt = NO_POSE;
            match self.phase.win.get(self.coef.horizon) {
                Some(x) => contract_t32(x, b, &mut y),
                None => {
                    if let Some(x) = self.phase.win.get(0) {
                        to_lanes(x, &mut y);
                    }
                }
            }
            self.back_transform(&y, None, &mut bt);
            for ((o, a), r) in off.iter_mut().zip(anchor).zip(&bt) {
                for v in 0..3 {
                    o[v] = a[v] - r[v];
                }
            }
        }
        off
    }

    /// The ensemble's forecast → `mf` (anchored at the newest slot); its best member's match
    /// is the reported one.
    fn predict_ensemble(&mut self) {
        self.resampler.slots_since_pred = 0;
        self.mf.alt_valid = false;
        let anchor = self.resampler.slot_pose;
        let prev = self.resampler.prev_slot_pose;
        let Some(e) = self.phase.ensemble.as_mut() else { return };
        if let Some(p0) = self.mf.poses.get_mut(0) {
            *p0 = anchor;
        }
        if let Some(s0) = self.mf.sigma.get_mut(0) {
            *s0 = [0.0; NUM_JOINTS];
        }
        let (bi, best, made) = e.forecast(&anchor, &prev, &mut self.mf.poses, &mut self.mf.sigma);
        self.phase.last_match = best;
        self.phase.last_match_len = e.cycle_len(bi);
        self.mf.valid = made;
        if made {
            self.mf.ns = self.resampler.slot_ns;
            self.mf.model = bi;
            self.counters.predictions += 1;
        }
    }

    /// The reference cycle's continuation from `phase` at unit speed, anchored at the newest
    /// slot like the model forecast (offset: observed − back-transformed reference frame).
    fn reference_continuation(&mut self, phase: usize, root: Option<[f64; 3]>) {
        let n = self.coef.n;
        if n == 0 {
            return;
        }
        let anchor = self.resampler.slot_pose;
        let mut y = [0.0f32; BT_STRIDE];
        let mut bt = NO_POSE;
        let mut off = [[0.0; 3]; NUM_JOINTS];
        let frame = |p: usize| self.coef.reference.get((p % n) * NUM_CHANNELS..(p % n + 1) * NUM_CHANNELS);
        if self.settings.anchor == Anchor::Offset {
            if let Some(r) = frame(phase) {
                to_lanes(r, &mut y);
            }
            self.back_transform(&y, None, &mut bt);
            for ((o, a), r) in off.iter_mut().zip(&anchor).zip(&bt) {
                for v in 0..3 {
                    o[v] = a[v] - r[v];
                }
            }
        }
        if let Some(p0) = self.mf.alt_poses.get_mut(0) {
            *p0 = anchor;
        }
        for s in 1..=self.coef.horizon {
            if let Some(r) = frame(phase + s) {
                to_lanes(r, &mut y);
            }
            self.back_transform(&y, root, &mut bt);
            if let Some(p) = self.mf.alt_poses.get_mut(s) {
                for ((pj, bj), oj) in p.iter_mut().zip(&bt).zip(&off) {
                    for v in 0..3 {
                        pj[v] = bj[v] + oj[v];
                    }
                }
            }
        }
        self.mf.alt_valid = true;
    }

    /// Model forecast at fractional model-step coordinate `m` (0 = anchor), tail held.
    fn mf_at(&self, m: f64, pose: &mut Pose, sigma: &mut [f64; NUM_JOINTS]) -> f64 {
        let horizon = self.coef.horizon;
        let k = horizon as f64;
        let mc = m.clamp(0.0, k);
        // truncation = floor for mc ≥ 0 (a cast, not a library call)
        let i0 = mc as usize;
        let i1 = (i0 + 1).min(horizon);
        let t = mc - i0 as f64;
        let (Some(p0), Some(p1), Some(s0), Some(s1)) =
            (self.mf.poses.get(i0), self.mf.poses.get(i1), self.mf.sigma.get(i0), self.mf.sigma.get(i1))
        else {
            return 0.0;
        };
        lerp_pose(p0, p1, t, pose);
        for ((o, a), b) in sigma.iter_mut().zip(s0).zip(s1) {
            *o = a + t * (b - a);
        }
        // time beyond the model's horizon, s
        (m - k).max(0.0) * self.coef.dt_s
    }

    /// The reference continuation (`mf.alt_poses`) at fractional model step `m`.
    fn alt_at(&self, m: f64, alt: &mut Pose) {
        let mc = m.clamp(0.0, self.coef.horizon as f64);
        let i0 = mc as usize;
        let i1 = (i0 + 1).min(self.coef.horizon);
        if let (Some(a0), Some(a1)) = (self.mf.alt_poses.get(i0), self.mf.alt_poses.get(i1)) {
            lerp_pose(a0, a1, mc - i0 as f64, alt);
        }
    }

    fn write_conservative(&mut self) {
        let v = self.settings.max_human_speed_mps;
        let cur = self.out.current;
        let cs = self.out.current_sigma;
        let cr = self.out.current_reach;
        let slots = self.out.positions.iter_mut().zip(self.out.sigma.iter_mut()).zip(self.out.reach.iter_mut());
        for (i, ((p, s), r)) in slots.enumerate() {
            *p = cur;
            *s = cs;
            let t = (i + 1) as f64 * self.coef.dt_s;
            for (rj, c) in r.iter_mut().zip(&cr) {
                *rj = c + v * t;
            }
        }
    }

    fn write_from_model(&mut self, stamp: u64, held_mask: u32, held_age: &[f64; NUM_JOINTS]) {
        let v = self.settings.max_human_speed_mps;
        let f = (stamp.saturating_sub(self.mf.ns) as f64 / self.coef.dt_ns).max(0.0);
        if f > 0.0 {
            self.counters.reused += 1;
        }
        let cur = self.out.current;
        let cs = self.out.current_sigma;
        let mut now_pose = NO_POSE;
        let mut now_sig = [0.0; NUM_JOINTS];
        self.mf_at(f, &mut now_pose, &mut now_sig);
        let mut off = [[0.0; 3]; NUM_JOINTS];
        for ((o, c), m) in off.iter_mut().zip(&cur).zip(&now_pose) {
            for a in 0..3 {
                o[a] = c[a] - m[a];
            }
        }
        let paused = self.mf.alt_valid;
        let mut pose = NO_POSE;
        let mut alt = NO_POSE;
        let mut sig = [0.0; NUM_JOINTS];
        for i in 0..self.coef.horizon {
            let beyond = self.mf_at(f + (i + 1) as f64, &mut pose, &mut sig);
            if paused {
                self.alt_at(f + (i + 1) as f64, &mut alt);
            }
            let t = (i + 1) as f64 * self.coef.dt_s;
            let (Some(po), Some(so), Some(ro)) =
                (self.out.positions.get_mut(i), self.out.sigma.get_mut(i), self.out.reach.get_mut(i))
            else {
                break;
            };
            for j in 0..NUM_JOINTS {
                let (Some(pj), Some(sj), Some(rj), Some(pm), Some(smj), Some(o), Some(c), Some(csj)) =
                    (po.get_mut(j), so.get_mut(j), ro.get_mut(j), pose.get(j), sig.get(j), off.get(j), cur.get(j), cs.get(j))
                else {
                    continue;
                };
                if held_mask & (1 << j) != 0 {
                    *pj = *c;
                    let age = held_age.get(j).copied().unwrap_or(0.0);
                    *sj = self.settings.tracking_sigma_m;
                    *rj = v * (age + t);
                    continue;
                }
                for a in 0..3 {
                    pj[a] = pm[a] + o[a];
                }
                // past the model's own horizon: its last step, held, reachable at the bound speed
                let mut r = v * beyond;
                let mut sg = *smj;
                if paused {
                    // cover both "stays" (the current pose) and "resumes" (the reference's
                    // continuation, re-anchored like the model forecast): the sphere reaches
                    // both, each with its own spread
                    let resumed = alt.get(j).map_or(*c, |a| [a[0] + o[0], a[1] + o[1], a[2] + o[2]]);
                    r = r.max(skeleton::dist3(pj, c)).max(skeleton::dist3(pj, &resumed));
                    sg = sg.max(*csj);
                }
                *sj = sg;
                *rj = r;
            }
        }
    }
}

/// The range checks of [`Predictor::new`].
fn check_settings(s: &PredictorSettings) -> Result<(), PredictorError> {
    let check = |name: &'static str, v: f64, ok: bool, why: &'static str| {
        if ok { Ok(()) } else { Err(PredictorError::Setting { name, value: v, why }) }
    };
    check("update_every", s.update_every as f64, s.update_every >= 1, "≥ 1")?;
    for (name, v) in [
        ("max_human_speed_mps", s.max_human_speed_mps),
        ("max_joint_speed_mps", s.max_joint_speed_mps),
        ("coordinate_limit_m", s.coordinate_limit_m),
        ("max_age_s", s.max_age_s),
    ] {
        check(name, v, v.is_finite() && v > 0.0, "finite and > 0")?;
    }
    for (name, v) in [
        ("jump_margin_m", s.jump_margin_m),
        ("bone_tolerance_rel", s.bone_tolerance_rel),
        ("bone_tolerance_abs_m", s.bone_tolerance_abs_m),
        ("max_hold_s", s.max_hold_s),
        ("max_fill_s", s.max_fill_s),
        ("max_future_s", s.max_future_s),
        ("rate_tolerance", s.rate_tolerance),
        ("tracking_sigma_m", s.tracking_sigma_m),
        ("pause_speed_mps", s.pause_speed_mps),
    ] {
        check(name, v, v.is_finite() && v >= 0.0, "finite and ≥ 0")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::*;

    #[test]
    fn contract_is_the_column_major_product() {
        let mut b = vec![0.0; 900];
        // B[p][q] = 1 when q = (p + 1) mod 30: a channel shift
        for p in 0..30 {
            b[p + 30 * ((p + 1) % 30)] = 1.0;
        }
        let x: Vec<f64> = (0..30).map(|i| i as f64).collect();
        let mut y = [0.0; 30];
        contract(&x, &b, &mut y);
        assert_eq!(y[1], 0.0);
        assert_eq!(y[5], 4.0);
        assert_eq!(y[0], 29.0);
    }

    #[test]
    fn fast_kernels_match_the_reference_implementations() {
        let mut rng = Rng::new(9);
        for _ in 0..2000 {
            let x = rng.uniform(-20.0, 20.0);
            assert!((fast_cos(x) - x.cos()).abs() < 1e-11, "cos({x})");
            let mut l = [0.0f32; 32];
            l[3] = x as f32;
            let mut o = [0.0f32; 32];
            cos_lanes(&l, &mut o);
            assert!((f64::from(o[3]) - f64::from(x as f32).cos()).abs() < 1e-6, "lanes cos({x})");
        }
        let m = task_model(30.0, 3.0, 2.0, 0.5);
        for mi in m.models.iter().step_by(7) {
            let bt = transpose_pad(&mi.b);
            let mut x = [0.0; 30];
            skeleton::flatten_angles(m.extended_frame(mi.newest).unwrap(), &mut x);
            let (mut y, mut z) = ([0.0; 30], [0.0f32; 32]);
            contract(&x, &mi.b, &mut y);
            contract_t32(&x, &bt, &mut z);
            let z: Vec<f64> = z.iter().map(|v| f64::from(*v)).collect();
            for (a, b) in y.iter().zip(&z) {
                assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            }
        }
        for _ in 0..200 {
            let mut y = [0.0; 30];
            for v in y.iter_mut() {
                *v = rng.uniform(-0.2, 3.3);
            }
            let mut a = [[0.0; 3]; 10];
            skeleton::unflatten_angles(&y, &mut a);
            for (norm, root) in [(false, None), (true, None), (false, Some([0.1, -0.3, 1.0])), (true, Some([0.0, 0.0, 1.0]))] {
                let (mut p, mut q) = ([[0.0; 3]; 10], [[0.0; 3]; 10]);
                let mut lanes = [0.0f32; 32];
                to_lanes(&y, &mut lanes);
                // the reference gets the same f32-rounded angles: only the kernels differ
                let mut a = [[0.0; 3]; 10];
                let yr: Vec<f64> = lanes[..30].iter().map(|v| f64::from(*v)).collect();
                let yr: [f64; 30] = yr.try_into().unwrap();
                skeleton::unflatten_angles(&yr, &mut a);
                back_transform_flat(&lanes, &m.bone_lengths, root, norm, &mut p);
                if norm {
                    skeleton::from_angles_normalized(&a, &m.bone_lengths, root, &mut q);
                } else {
                    skeleton::from_angles(&a, &m.bone_lengths, root, &mut q);
                }
                let e = skeleton::see(&p, &q);
                assert!(e < 2e-5, "{e} m summed over joints");
            }
        }
    }

    #[test]
    fn ridge_model_predicts_the_reference_k_steps_ahead_far_better_than_holding() {
        let m = task_model(30.0, 3.0, 4.0, 1.0);
        m.validate().unwrap();
        let (mut model_err, mut hold_err) = (0.0, 0.0);
        for mi in &m.models {
            let mut x = [0.0; 30];
            skeleton::flatten_angles(m.extended_frame(mi.newest).unwrap(), &mut x);
            let mut y = [0.0; 30];
            contract(&x, &mi.b, &mut y);
            let mut want = [0.0; 30];
            skeleton::flatten_angles(m.extended_frame(mi.newest + m.horizon).unwrap(), &mut want);
            let max_abs = |a: &[f64; 30]| a.iter().zip(&want).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            model_err += max_abs(&y);
            hold_err += max_abs(&x);
        }
        assert!(model_err < 0.2 * hold_err, "model {model_err} vs hold {hold_err}");
    }

    #[test]
    fn anchoring_ties_the_forecast_to_the_observed_pose() {
        let m = task_model(30.0, 3.0, 2.0, 0.5);
        let mo = motion(30.0, 3.0, 4, 0.0, 0.0, 0.0, 3);
        let fr = frames(&mo.poses, 30.0, 1, 1_000_000_000);
        // Offset: step 0 is continuous with the observed pose.
        let seed = PredictorSettings { method: PredictorMethod::Seed, ..PredictorSettings::default() };
        let mut p = Predictor::new(&m, &PredictorSettings { anchor: Anchor::Offset, ..seed.clone() }).unwrap();
        for f in &fr {
            let out = p.step(f, f.stamp_ns);
            if out.reasons & reason::CONSERVATIVE_FORECAST == 0 {
                let d = skeleton::see(&out.positions[0], &out.current);
                assert!(d < 0.5, "offset: step 0 sum over joints {d} m from the current pose");
            }
        }
        assert!(p.counters().predictions > 100);
        // Hip (the default): every predicted step has its hip at the observed hip.
        assert_eq!(PredictorSettings::default().anchor, Anchor::Hip);
        let mut p = Predictor::new(&m, &seed).unwrap();
        let mut model_forecasts = 0;
        for f in &fr {
            let out = p.step(f, f.stamp_ns);
            if out.reasons & reason::CONSERVATIVE_FORECAST == 0 {
                model_forecasts += 1;
                for (s, pose) in out.positions.iter().take(out.steps).enumerate() {
                    let d = skeleton::dist3(&pose[0], &out.current[0]);
                    assert!(d < 1e-6, "hip: step {s} has the hip {d} m from the observed hip");
                }
            }
        }
        assert!(model_forecasts > 100, "{model_forecasts}");
    }
}
