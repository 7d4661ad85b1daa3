//! The sidecar's configuration: a TOML file read into [`RawConfig`], overridden by command-line
//! flags ([`Overrides`]), checked once by [`RawConfig::validate`] into [`Settings`], which holds
//! only checked values.
//!
//! Input → output: TOML text (+ flags) → [`Settings`]. Called by `forewarn run` (and its
//! `--check-config`), `demo` and the tests. Cost: parsing a few hundred bytes, once at start.
//!
//! Unknown keys are errors (`#[serde(deny_unknown_fields)]`), and so is every value out of its
//! range; each error names the key (`watchdog.pose_ms`), the value and what was expected.
//! Every key has a default, so an empty file is a valid configuration, and every key has a
//! flag of `forewarn run` ([`Overrides`]). Relative paths are taken relative to the working
//! directory.
//!
//! ```toml
//! model = "models/synthetic-default.fwm"
//! robot = "models/robots/ur5e.toml"
//! max_people = 4
//! frame_budget_us = 1000
//! # cpu_latency_us = 0   # optional: hold a PM QoS CPU wake-up latency request (crate::pmqos)
//!
//! [services]
//! pose = "forewarn/pose"
//! robot = "forewarn/robot"
//! hazard = "forewarn/hazard"
//! prediction = "forewarn/prediction"
//! publish_prediction = true
//!
//! [ipc]
//! pose_buffer = 256
//! hazard_buffer = 256
//! pose_backpressure_ms = 100
//! max_trackers = 1
//!
//! [watchdog]
//! pose_ms = 200
//! robot_ms = 200
//! heartbeat_hz = 20.0
//! person_forget_s = 10.0
//!
//! [log]
//! stats_interval_s = 10.0
//!
//! [run]
//! wake = "spin-before-frame"   # or "event"
//! wake_lead_us = 600           # room for the rehearsal (≈ 0.1 ms) before the frame
//! spin_us = 1000
//! rehearse = true              # answer with the state copy rehearsed at the wake-up
//! ```

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::hazard::HazardSettings;
use crate::ipc::{Capacities, ServiceNames};

/// Most people one pipeline tracks at once: the upper bound of `max_people`, the pipeline's slot
/// count at most and the bound of the run loop's per-tick heartbeat table (`MAX_PEOPLE + 1` with
/// the nobody heartbeat). Defined here, where it is checked; the pipeline re-exports it.
pub const MAX_PEOPLE: usize = 64;

/// Reading or checking a configuration failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    #[error("config {origin}: {message}")]
    Parse {
        /// The file (or `<string>`).
        origin: String,
        /// The parser's message: line, column, key and what was expected.
        message: String,
    },
    /// A value is out of its range.
    #[error("config key `{key}` = {value}: {expected}")]
    Invalid {
        /// Dotted key, e.g. `watchdog.pose_ms`.
        key: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        expected: String,
    },
}

/// `[services]`: iceoryx2 service names.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawServices {
    /// Pose frames in.
    pub pose: String,
    /// Robot state in.
    pub robot: String,
    /// Hazard flags out.
    pub hazard: String,
    /// Predictions out.
    pub prediction: String,
    /// Publish a `Prediction` per frame (for viewers).
    pub publish_prediction: bool,
}

impl Default for RawServices {
    fn default() -> Self {
        let n = ServiceNames::default();
        Self { pose: n.pose, robot: n.robot, hazard: n.hazard, prediction: n.prediction, publish_prediction: true }
    }
}

/// `[ipc]`: queue capacities (fixed when the services are created).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawIpc {
    /// Pose frames queued per subscriber before the publisher must wait.
    pub pose_buffer: u64,
    /// Hazard flags queued per subscriber before the oldest is overwritten.
    pub hazard_buffer: u64,
    /// How long a pose publisher waits on a full queue before it drops that frame, ms.
    pub pose_backpressure_ms: u64,
    /// Pose publishers (trackers) the pose service takes at once; a further one is refused.
    pub max_trackers: u64,
}

impl Default for RawIpc {
    fn default() -> Self {
        let c = Capacities::default();
        Self {
            pose_buffer: c.pose_buffer as u64,
            hazard_buffer: c.hazard_buffer as u64,
            pose_backpressure_ms: c.pose_backpressure.as_millis() as u64,
            max_trackers: c.max_trackers as u64,
        }
    }
}

/// `[watchdog]`: fail-safe timing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawWatchdog {
    /// No pose frame of a person for longer than this → STOP with `POSE_STALE`, ms.
    pub pose_ms: u64,
    /// No robot state for longer than this → STOP with `ROBOT_STATE_STALE`, ms.
    pub robot_ms: u64,
    /// Minimum rate of `HazardFlags` per person (heartbeats fill the gaps), Hz.
    pub heartbeat_hz: f64,
    /// A person with no frame for this long is forgotten (its slot freed), s.
    pub person_forget_s: f64,
}

impl Default for RawWatchdog {
    fn default() -> Self {
        Self { pose_ms: 200, robot_ms: 200, heartbeat_hz: 20.0, person_forget_s: 10.0 }
    }
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawLog {
    /// Counters are logged this often, s.
    pub stats_interval_s: f64,
}

impl Default for RawLog {
    fn default() -> Self {
        Self { stats_interval_s: 10.0 }
    }
}

/// `[predictor]`: which forecaster the sidecar runs.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawPredictor {
    /// `ensemble` (the per-cycle replay ensemble, the default: the best held-out SEE measured,
    /// docs/eval.md) or `seed` (the seed paper's regression collection).
    pub method: crate::predict::PredictorMethod,
}

/// `[run]`: how the sidecar loop waits for the next pose frame (the run loop's module doc,
/// "How it waits").
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawRun {
    /// `"spin-before-frame"` (default) or `"event"`.
    pub wake: WakeMode,
    /// With `spin-before-frame`: wake this long before the next frame is due, µs.
    pub wake_lead_us: u64,
    /// With `spin-before-frame`: spin at most this long for the frame before falling back to
    /// the blocking wait, µs.
    pub spin_us: u64,
    /// With `spin-before-frame`: keep a second copy of each person's stage state, bring it up
    /// to date at the wake-up before the frame and answer the frame with it
    /// (the pipeline's module doc, "Rehearsal").
    pub rehearse: bool,
}

impl Default for RawRun {
    fn default() -> Self {
        Self { wake: WakeMode::SpinBeforeFrame, wake_lead_us: 600, spin_us: 1000, rehearse: true }
    }
}

/// How the sidecar waits for pose frames (`run.wake`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum WakeMode {
    /// Block on the pose wake-up event only (the CPU may halt between frames).
    Event,
    /// Sleep until shortly before the next frame is due (from the measured frame interval),
    /// then poll the pose queue without blocking for a short window; block on the event when
    /// the frame does not come or the rate is not steady.
    SpinBeforeFrame,
}

/// Checked `[run]` settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakeSettings {
    /// The strategy.
    pub mode: WakeMode,
    /// Wake this long before the frame is due.
    pub lead: Duration,
    /// Spin at most this long.
    pub spin: Duration,
    /// Rehearse before the frame (`run.rehearse`; with `spin-before-frame` only).
    pub rehearse: bool,
}

/// `[hazard]` as read (`[hazard.shapes]` and `[hazard.ssm]` within), before checking: the keys
/// are the fields of [`HazardSettings`], which [`RawHazard::check`] builds and checks.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawHazard {
    /// [`HazardSettings::shapes`].
    pub shapes: RawShapes,
    /// [`HazardSettings::ssm`].
    pub ssm: RawSsm,
    /// [`HazardSettings::speed_law`].
    pub speed_law: crate::speed_law::SpeedLaw,
    /// [`HazardSettings::anticipate`].
    pub anticipate: bool,
    /// [`HazardSettings::predicted_contact`].
    pub predicted_contact: bool,
    /// [`HazardSettings::clearance_m`].
    pub clearance_m: f64,
    /// [`HazardSettings::taper_tol_m`].
    pub taper_tol_m: f64,
    /// [`HazardSettings::slow_margin_m`].
    pub slow_margin_m: f64,
    /// [`HazardSettings::slow_scale_min`].
    pub slow_scale_min: f64,
    /// [`HazardSettings::slow_scale_max`].
    pub slow_scale_max: f64,
    /// [`HazardSettings::slow_ramp_s`].
    pub slow_ramp_s: f64,
    /// [`HazardSettings::degraded_speed_scale`].
    pub degraded_speed_scale: f64,
    /// [`HazardSettings::stop_release_s`].
    pub stop_release_s: f64,
    /// [`HazardSettings::slow_release_s`].
    pub slow_release_s: f64,
    /// [`HazardSettings::robot_stale_s`].
    pub robot_stale_s: f64,
    /// [`HazardSettings::limit_tol_rad`].
    pub limit_tol_rad: f64,
    /// [`HazardSettings::use_stopping_volume`].
    pub use_stopping_volume: bool,
    /// [`HazardSettings::max_steps`].
    pub max_steps: usize,
}

/// `$to { field: $from.field.clone(), … }` for the hazard section's fields (one list for both
/// directions).
macro_rules! hazard_fields {
    ($from:expr => $to:ident) => {
        $to {
            shapes: (&$from.shapes).into(),
            ssm: (&$from.ssm).into(),
            speed_law: $from.speed_law,
            anticipate: $from.anticipate,
            predicted_contact: $from.predicted_contact,
            clearance_m: $from.clearance_m,
            taper_tol_m: $from.taper_tol_m,
            slow_margin_m: $from.slow_margin_m,
            slow_scale_min: $from.slow_scale_min,
            slow_scale_max: $from.slow_scale_max,
            slow_ramp_s: $from.slow_ramp_s,
            degraded_speed_scale: $from.degraded_speed_scale,
            stop_release_s: $from.stop_release_s,
            slow_release_s: $from.slow_release_s,
            robot_stale_s: $from.robot_stale_s,
            limit_tol_rad: $from.limit_tol_rad,
            use_stopping_volume: $from.use_stopping_volume,
            max_steps: $from.max_steps,
        }
    };
}

impl Default for RawHazard {
    fn default() -> Self {
        let d = HazardSettings::default();
        hazard_fields!(d => RawHazard)
    }
}

impl RawHazard {
    /// The checked settings ([`HazardSettings::validate`]: every range, the error naming the key).
    ///
    /// # Errors
    /// [`crate::hazard::HazardSettingsError`].
    pub fn check(&self) -> Result<HazardSettings, crate::hazard::HazardSettingsError> {
        let s = hazard_fields!(self => HazardSettings);
        s.validate()?;
        Ok(s)
    }
}

/// `From` both ways between a raw section and its checked type, field by field (one list for
/// both directions), and the raw section's `Default` from the checked type's.
macro_rules! raw_and_checked {
    ($raw:ident <=> $checked:ty; $($f:ident),+ $(,)?) => {
        impl From<&$checked> for $raw {
            fn from(s: &$checked) -> Self {
                Self { $($f: s.$f),+ }
            }
        }

        impl From<&$raw> for $checked {
            fn from(s: &$raw) -> Self {
                Self { $($f: s.$f),+ }
            }
        }

        impl Default for $raw {
            fn default() -> Self {
                (&<$checked>::default()).into()
            }
        }
    };
}

/// `[hazard.ssm]` as read, before checking: the keys are the fields of [`crate::ssm::SsmSettings`], which
/// [`RawHazard::check`] builds and checks with the rest of `[hazard]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawSsm {
    /// [`crate::ssm::SsmSettings::human_speed`].
    pub human_speed: crate::ssm::HumanSpeedRule,
    /// [`crate::ssm::SsmSettings::reaction_time_s`].
    pub reaction_time_s: f64,
    /// [`crate::ssm::SsmSettings::stopping_time_s`].
    pub stopping_time_s: Option<f64>,
    /// [`crate::ssm::SsmSettings::stopping_distance_m`].
    pub stopping_distance_m: Option<f64>,
    /// [`crate::ssm::SsmSettings::human_speed_mps`].
    pub human_speed_mps: f64,
    /// [`crate::ssm::SsmSettings::human_speed_near_mps`].
    pub human_speed_near_mps: f64,
    /// [`crate::ssm::SsmSettings::near_distance_m`].
    pub near_distance_m: f64,
    /// [`crate::ssm::SsmSettings::hand_launch_zone`].
    pub hand_launch_zone: bool,
    /// [`crate::ssm::SsmSettings::intrusion_distance_m`].
    pub intrusion_distance_m: f64,
    /// [`crate::ssm::SsmSettings::human_uncertainty_m`].
    pub human_uncertainty_m: f64,
    /// [`crate::ssm::SsmSettings::robot_uncertainty_m`].
    pub robot_uncertainty_m: f64,
    /// [`crate::ssm::SsmSettings::max_human_accel_mps2`].
    pub max_human_accel_mps2: f64,
    /// [`crate::ssm::SsmSettings::reachable`].
    pub reachable: bool,
    /// [`crate::ssm::SsmSettings::reach_accel_mps2`].
    pub reach_accel_mps2: f64,
    /// [`crate::ssm::SsmSettings::speed_error_mps`].
    pub speed_error_mps: f64,
    /// [`crate::ssm::SsmSettings::surprise_history`].
    pub surprise_history: usize,
    /// [`crate::ssm::SsmSettings::surprise_tolerance_m`].
    pub surprise_tolerance_m: f64,
    /// [`crate::ssm::SsmSettings::surprise_detection_frames`].
    pub surprise_detection_frames: f64,
    /// [`crate::ssm::SsmSettings::iso_latch_min_s`].
    pub iso_latch_min_s: f64,
}

raw_and_checked!(RawSsm <=> crate::ssm::SsmSettings; human_speed, reaction_time_s, stopping_time_s, stopping_distance_m,
    human_speed_mps, human_speed_near_mps, near_distance_m, hand_launch_zone, intrusion_distance_m, human_uncertainty_m,
    robot_uncertainty_m, max_human_accel_mps2, reachable, reach_accel_mps2, speed_error_mps, surprise_history,
    surprise_tolerance_m, surprise_detection_frames, iso_latch_min_s);

/// `[hazard.shapes]` as read, before checking: the keys are the fields of [`crate::shapes::ShapeSettings`], which
/// [`RawHazard::check`] builds and checks with the rest of `[hazard]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawShapes {
    /// [`crate::shapes::ShapeSettings::z`].
    pub z: f64,
    /// [`crate::shapes::ShapeSettings::body_margin_m`].
    pub body_margin_m: [f64; crate::skeleton::NUM_JOINTS],
    /// [`crate::shapes::ShapeSettings::temporal_inflation`].
    pub temporal_inflation: bool,
}

raw_and_checked!(RawShapes <=> crate::shapes::ShapeSettings; z, body_margin_m, temporal_inflation);

/// `[tracker]` as read: the camera → cell transform written by `forewarn calibrate
/// --write-config` (docs/calibration.md).
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawTracker {
    /// Camera → cell, 4×4 row-major (`p_cell = R · p_cam + t`, metres); absent: the tracker
    /// publishes in the cell frame already.
    pub extrinsics: Option<[f64; 16]>,
    /// The calibration's RMS residual, m: raises `[hazard.ssm] human_uncertainty_m` (Z_d) to
    /// at least this, never lowers it.
    pub residual_rms_m: Option<f64>,
}

/// Checked `[tracker] extrinsics`: a proper rotation and a translation, applied to every
/// incoming joint (`p_cell = R · p_cam + t`) before anything else reads the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extrinsics {
    /// Rotation, row-major.
    pub r: [[f64; 3]; 3],
    /// Translation, m.
    pub t: [f64; 3],
}

impl Extrinsics {
    /// `R · p + t`, in f64, back to f32 (a non-finite coordinate stays non-finite: the
    /// validation after it flags it). No allocation.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let q = [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])];
        let row = |i: usize| (self.r[i][0] * q[0] + self.r[i][1] * q[1] + self.r[i][2] * q[2] + self.t[i]) as f32;
        [row(0), row(1), row(2)]
    }
}

impl RawTracker {
    /// Checks the transform: 16 finite numbers, the last row `0 0 0 1`, the upper-left 3×3 a
    /// rotation (orthonormal within 1e-4, determinant +1: no mirror, no scale).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming `tracker.extrinsics` or `tracker.residual_rms_m`.
    pub fn check(&self) -> Result<Option<Extrinsics>, ConfigError> {
        if let Some(r) = self.residual_rms_m {
            float_in("tracker.residual_rms_m", r, 0.0, 1.0)?;
        }
        let Some(m) = self.extrinsics else { return Ok(None) };
        let bad = |why: &str| invalid("tracker.extrinsics", format!("{m:?}"), why);
        if m.iter().any(|x| !x.is_finite()) {
            return Err(bad("expected 16 finite numbers"));
        }
        if m[12..] != [0.0, 0.0, 0.0, 1.0] {
            return Err(bad("expected the last row 0, 0, 0, 1 (a rigid camera -> cell transform, row-major)"));
        }
        let r = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]];
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                if (dot - if i == j { 1.0 } else { 0.0 }).abs() > 1e-4 {
                    return Err(bad("the upper-left 3x3 is not a rotation (rows not orthonormal: scale or shear)"));
                }
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if det < 0.0 {
            return Err(bad("the upper-left 3x3 is a reflection (determinant -1), not a rotation"));
        }
        Ok(Some(Extrinsics { r, t: [m[3], m[7], m[11]] }))
    }
}

/// The configuration file as read, before checking.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    /// Model file (`forewarn fit` output).
    pub model: PathBuf,
    /// Robot model file.
    pub robot: PathBuf,
    /// Most people tracked at once; frames of further people get STOP with `PERSON_CAPACITY`.
    pub max_people: u64,
    /// Per-frame compute budget; a frame over it carries `INTERNAL_OVERRUN`, µs.
    pub frame_budget_us: u64,
    /// If set, hold a PM QoS CPU wake-up latency request of this many µs while running
    /// ([`crate::pmqos`]; system-wide, needs write access to `/dev/cpu_dma_latency`).
    pub cpu_latency_us: Option<u64>,
    /// Service names.
    pub services: RawServices,
    /// Queue capacities.
    pub ipc: RawIpc,
    /// Fail-safe timing.
    pub watchdog: RawWatchdog,
    /// Logging.
    pub log: RawLog,
    /// Forecaster (`[predictor]`).
    pub predictor: RawPredictor,
    /// How the loop waits.
    pub run: RawRun,
    /// Hazard stage (`[hazard]`, `[hazard.shapes]`, `[hazard.ssm]`; see
    /// [`crate::hazard::HazardSettings`]).
    pub hazard: RawHazard,
    /// The tracker's camera → cell transform (`[tracker]`).
    pub tracker: RawTracker,
}

impl Default for RawConfig {
    fn default() -> Self {
        Self {
            model: PathBuf::from("models/synthetic-default.fwm"),
            robot: PathBuf::from("models/robots/ur5e.toml"),
            max_people: 4,
            frame_budget_us: 1000,
            cpu_latency_us: None,
            services: RawServices::default(),
            ipc: RawIpc::default(),
            watchdog: RawWatchdog::default(),
            log: RawLog::default(),
            predictor: RawPredictor::default(),
            run: RawRun::default(),
            hazard: RawHazard::default(),
            tracker: RawTracker::default(),
        }
    }
}

/// Command-line overrides, one flag per configuration key (flattened into `forewarn run`).
#[derive(Debug, Clone, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct Overrides {
    /// `model`: model file, or `builtin:synthetic-default` (built into the binary; also used
    /// when the default models/synthetic-default.fwm is not in the working directory).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub model: Option<PathBuf>,
    /// `robot`: robot model file (a DH TOML, or a URDF with its `.forewarn.toml` beside it), or a
    /// robot built into the binary: `builtin:ur5e`, `builtin:panda`, `builtin:ur10e`, or
    /// `builtin:ur5e-dh` (also used when the default models/robots/ur5e.toml is not in the
    /// working directory). docs/robots.md.
    #[cfg_attr(feature = "cli", arg(long = "robot-model", value_name = "FILE"))]
    pub robot: Option<PathBuf>,
    /// `max_people`: most people tracked at once.
    #[cfg_attr(feature = "cli", arg(long, value_name = "N"))]
    pub max_people: Option<u64>,
    /// `frame_budget_us`: per-frame compute budget, µs.
    #[cfg_attr(feature = "cli", arg(long, value_name = "US"))]
    pub frame_budget_us: Option<u64>,
    /// `cpu_latency_us`: hold a PM QoS CPU wake-up latency request of this many µs while
    /// running (0 = idle CPUs poll instead of halting: lowest wake-up latency, most power;
    /// system-wide; needs write access to /dev/cpu_dma_latency).
    #[cfg_attr(feature = "cli", arg(long, value_name = "US"))]
    pub cpu_latency_us: Option<u64>,
    /// Sets all four service names to `PREFIX/pose`, `PREFIX/robot`, … (before the
    /// single-service flags below).
    #[cfg_attr(feature = "cli", arg(long, value_name = "PREFIX"))]
    pub service_prefix: Option<String>,
    /// `services.pose`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "NAME"))]
    pub pose_service: Option<String>,
    /// `services.robot`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "NAME"))]
    pub robot_service: Option<String>,
    /// `services.hazard`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "NAME"))]
    pub hazard_service: Option<String>,
    /// `services.prediction`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "NAME"))]
    pub prediction_service: Option<String>,
    /// `services.publish_prediction`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "BOOL"))]
    pub publish_prediction: Option<bool>,
    /// `ipc.pose_buffer`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "N"))]
    pub pose_buffer: Option<u64>,
    /// `ipc.hazard_buffer`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "N"))]
    pub hazard_buffer: Option<u64>,
    /// `ipc.pose_backpressure_ms`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "MS"))]
    pub pose_backpressure_ms: Option<u64>,
    /// `ipc.max_trackers`: pose publishers the pose service takes at once.
    #[cfg_attr(feature = "cli", arg(long, value_name = "N"))]
    pub max_trackers: Option<u64>,
    /// `watchdog.pose_ms`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "MS"))]
    pub pose_watchdog_ms: Option<u64>,
    /// `watchdog.robot_ms`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "MS"))]
    pub robot_watchdog_ms: Option<u64>,
    /// `watchdog.heartbeat_hz`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "HZ"))]
    pub heartbeat_hz: Option<f64>,
    /// `watchdog.person_forget_s`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "S"))]
    pub person_forget_s: Option<f64>,
    /// `log.stats_interval_s`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "S"))]
    pub stats_interval_s: Option<f64>,
    /// `hazard.ssm.human_speed`: `iso` (ISO 13855 approach speeds, the default) or
    /// `predicted` (the monitored person's predicted reach, with an ISO fallback).
    #[cfg_attr(feature = "cli", arg(long, value_name = "RULE"))]
    pub human_speed: Option<crate::ssm::HumanSpeedRule>,
    /// `hazard.speed_law`: `continuous` (the largest speed whose S_p stays within the
    /// separation) or `ramp` (STOP inside S_p, SLOW on a margin ramp, hold times).
    #[cfg_attr(feature = "cli", arg(long, value_enum, value_name = "LAW"))]
    pub speed_law: Option<crate::speed_law::SpeedLaw>,
    /// `hazard.anticipate`: `true` or `false` (the forecast may lower the continuous law's
    /// request, never raise it).
    #[cfg_attr(feature = "cli", arg(long, value_name = "BOOL"))]
    pub anticipate: Option<bool>,
    /// `predictor.method`: `ensemble` (the per-cycle replay ensemble, the default) or `seed`
    /// (the seed paper's regression collection).
    #[cfg_attr(feature = "cli", arg(long, value_name = "METHOD"))]
    pub predictor_method: Option<crate::predict::PredictorMethod>,
    /// `run.wake`: how the loop waits for pose frames.
    #[cfg_attr(feature = "cli", arg(long, value_enum, value_name = "MODE"))]
    pub wake: Option<WakeMode>,
    /// `run.wake_lead_us`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "US"))]
    pub wake_lead_us: Option<u64>,
    /// `run.spin_us`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "US"))]
    pub spin_us: Option<u64>,
    /// `run.rehearse`: `true` or `false`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "BOOL"))]
    pub rehearse: Option<bool>,
}

/// Checked `[services]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Services {
    /// Service names (valid, distinct).
    pub names: ServiceNames,
    /// Publish a `Prediction` per frame.
    pub publish_prediction: bool,
}

/// Checked `[watchdog]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Watchdog {
    /// No pose frame of a person for longer than this → STOP with `POSE_STALE`.
    pub pose: Duration,
    /// No robot state for longer than this → STOP with `ROBOT_STATE_STALE`.
    pub robot: Duration,
    /// Longest gap between two `HazardFlags` of one person.
    pub heartbeat_period: Duration,
    /// A silent person's slot is freed after this.
    pub person_forget: Duration,
}

/// Checked `[log]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogSettings {
    /// Counter log interval.
    pub stats_interval: Duration,
}

/// Checked settings of the sidecar: the top-level keys and one checked type per section.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Model file.
    pub model_path: PathBuf,
    /// Robot model file.
    pub robot_path: PathBuf,
    /// Most people tracked at once (1 ..= [`MAX_PEOPLE`]).
    pub max_people: usize,
    /// Per-frame compute budget.
    pub frame_budget: Duration,
    /// PM QoS CPU wake-up latency to hold while running, µs (`None`: no request).
    pub cpu_latency_us: Option<u32>,
    /// `[services]`.
    pub services: Services,
    /// `[ipc]`: queue capacities.
    pub capacities: Capacities,
    /// `[watchdog]`.
    pub watchdog: Watchdog,
    /// `[log]`.
    pub log: LogSettings,
    /// `[predictor]`: the forecaster.
    pub predictor_method: crate::predict::PredictorMethod,
    /// `[hazard]`: hazard-stage settings (checked).
    pub hazard: HazardSettings,
    /// `[run]`: how the loop waits for pose frames.
    pub wake: WakeSettings,
    /// `[tracker] extrinsics`: applied to every incoming frame (`None`: frames are in the cell
    /// frame already).
    pub extrinsics: Option<Extrinsics>,
}

fn invalid(key: &'static str, value: impl ToString, expected: impl ToString) -> ConfigError {
    ConfigError::Invalid { key, value: value.to_string(), expected: expected.to_string() }
}

fn int_in(key: &'static str, v: u64, lo: u64, hi: u64) -> Result<u64, ConfigError> {
    if v < lo || v > hi {
        return Err(invalid(key, v, format!("expected an integer in {lo}..={hi}")));
    }
    Ok(v)
}

fn float_in(key: &'static str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
    if !v.is_finite() || v < lo || v > hi {
        return Err(invalid(key, v, format!("expected a number in {lo}..={hi}")));
    }
    Ok(v)
}

impl RawConfig {
    /// Parses TOML text; `origin` names the source in errors.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] with line, column and key.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })
    }

    /// Reads and parses a TOML file.
    ///
    /// # Errors
    /// [`ConfigError::Read`] or [`ConfigError::Parse`].
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Applies command-line overrides (flags win over the file).
    pub fn apply(&mut self, o: &Overrides) {
        set(&mut self.model, &o.model);
        set(&mut self.robot, &o.robot);
        set(&mut self.max_people, &o.max_people);
        set(&mut self.frame_budget_us, &o.frame_budget_us);
        if let Some(v) = o.cpu_latency_us {
            self.cpu_latency_us = Some(v);
        }
        self.services.apply(o);
        set(&mut self.ipc.pose_buffer, &o.pose_buffer);
        set(&mut self.ipc.hazard_buffer, &o.hazard_buffer);
        set(&mut self.ipc.pose_backpressure_ms, &o.pose_backpressure_ms);
        set(&mut self.ipc.max_trackers, &o.max_trackers);
        set(&mut self.watchdog.pose_ms, &o.pose_watchdog_ms);
        set(&mut self.watchdog.robot_ms, &o.robot_watchdog_ms);
        set(&mut self.watchdog.heartbeat_hz, &o.heartbeat_hz);
        set(&mut self.watchdog.person_forget_s, &o.person_forget_s);
        set(&mut self.log.stats_interval_s, &o.stats_interval_s);
        set(&mut self.predictor.method, &o.predictor_method);
        set(&mut self.hazard.speed_law, &o.speed_law);
        set(&mut self.hazard.anticipate, &o.anticipate);
        set(&mut self.hazard.ssm.human_speed, &o.human_speed);
        set(&mut self.run.wake, &o.wake);
        set(&mut self.run.wake_lead_us, &o.wake_lead_us);
        set(&mut self.run.spin_us, &o.spin_us);
        set(&mut self.run.rehearse, &o.rehearse);
    }

    /// Checks every value and builds [`Settings`].
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first offending key.
    pub fn validate(&self) -> Result<Settings, ConfigError> {
        if self.model.as_os_str().is_empty() {
            return Err(invalid("model", "\"\"", "expected a model file path"));
        }
        if self.robot.as_os_str().is_empty() {
            return Err(invalid("robot", "\"\"", "expected a robot model file path"));
        }
        let max_people = int_in("max_people", self.max_people, 1, MAX_PEOPLE as u64)? as usize;
        let frame_budget_us = int_in("frame_budget_us", self.frame_budget_us, 10, 1_000_000)?;
        let cpu_latency_us = match self.cpu_latency_us {
            None => None,
            Some(v) => Some(int_in("cpu_latency_us", v, 0, u64::from(crate::pmqos::MAX_CPU_LATENCY_US))? as u32),
        };
        Ok(Settings {
            model_path: self.model.clone(),
            robot_path: self.robot.clone(),
            max_people,
            frame_budget: Duration::from_micros(frame_budget_us),
            cpu_latency_us,
            services: self.services.check()?,
            capacities: self.ipc.check()?,
            watchdog: self.watchdog.check()?,
            log: self.log.check()?,
            predictor_method: self.predictor.check(),
            hazard: self.hazard_with_residual()?,
            wake: self.run.check()?,
            extrinsics: self.tracker.check()?,
        })
    }

    /// `[hazard]` checked, its Z_d (`ssm.human_uncertainty_m`) raised to the calibration's
    /// residual when that is larger (with a warning), never lowered.
    fn hazard_with_residual(&self) -> Result<HazardSettings, ConfigError> {
        let mut hazard =
            self.hazard.check().map_err(|e| invalid("hazard", e.to_string(), "see the [hazard] keys in docs/sidecar.md"))?;
        if let Some(rms) = self.tracker.residual_rms_m
            && rms.is_finite()
            && rms > hazard.ssm.human_uncertainty_m
        {
            tracing::warn!(
                residual_rms_m = rms,
                configured_z_d_m = hazard.ssm.human_uncertainty_m,
                "the tracker calibration's residual exceeds the configured Z_d (hazard.ssm.human_uncertainty_m): \
                 Z_d raised to the residual"
            );
            hazard.ssm.human_uncertainty_m = rms;
        }
        Ok(hazard)
    }
}

/// `*key = flag` when the flag was given.
fn set<T: Clone>(key: &mut T, flag: &Option<T>) {
    if let Some(v) = flag {
        *key = v.clone();
    }
}

impl RawServices {
    /// The prefix first (all four names), then the single-name flags.
    fn apply(&mut self, o: &Overrides) {
        if let Some(p) = &o.service_prefix {
            let n = ServiceNames::with_prefix(p);
            (self.pose, self.robot, self.hazard, self.prediction) = (n.pose, n.robot, n.hazard, n.prediction);
        }
        set(&mut self.pose, &o.pose_service);
        set(&mut self.robot, &o.robot_service);
        set(&mut self.hazard, &o.hazard_service);
        set(&mut self.prediction, &o.prediction_service);
        set(&mut self.publish_prediction, &o.publish_prediction);
    }

    /// Checks the names (1..=200 characters, valid iceoryx2 names, all four distinct).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn check(&self) -> Result<Services, ConfigError> {
        let keyed: [(&'static str, &str); 4] = [
            ("services.pose", &self.pose),
            ("services.robot", &self.robot),
            ("services.hazard", &self.hazard),
            ("services.prediction", &self.prediction),
        ];
        for (i, (key, name)) in keyed.iter().enumerate() {
            if name.is_empty() || name.len() > 200 {
                return Err(invalid(key, format!("{name:?}"), "expected a service name of 1..=200 characters"));
            }
            if iceoryx2::prelude::ServiceName::new(name).is_err() {
                return Err(invalid(key, format!("{name:?}"), "not a valid iceoryx2 service name"));
            }
            if let Some((other, _)) = keyed.iter().take(i).find(|(_, n)| n == name) {
                return Err(invalid(key, format!("{name:?}"), format!("must differ from `{other}`")));
            }
        }
        let names = ServiceNames {
            pose: self.pose.clone(),
            robot: self.robot.clone(),
            hazard: self.hazard.clone(),
            prediction: self.prediction.clone(),
        };
        Ok(Services { names, publish_prediction: self.publish_prediction })
    }
}

impl RawIpc {
    /// Checks the queue sizes and bounds.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn check(&self) -> Result<Capacities, ConfigError> {
        let backpressure = int_in("ipc.pose_backpressure_ms", self.pose_backpressure_ms, 0, 10_000)?;
        Ok(Capacities {
            pose_buffer: int_in("ipc.pose_buffer", self.pose_buffer, 1, 4096)? as usize,
            hazard_buffer: int_in("ipc.hazard_buffer", self.hazard_buffer, 1, 4096)? as usize,
            max_trackers: int_in("ipc.max_trackers", self.max_trackers, 1, 16)? as usize,
            pose_backpressure: Duration::from_millis(backpressure),
            ..Capacities::default()
        })
    }
}

impl RawWatchdog {
    /// Checks the timers (the forget time at least the pose watchdog).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn check(&self) -> Result<Watchdog, ConfigError> {
        let pose_ms = int_in("watchdog.pose_ms", self.pose_ms, 10, 10_000)?;
        let robot_ms = int_in("watchdog.robot_ms", self.robot_ms, 10, 10_000)?;
        let hz = float_in("watchdog.heartbeat_hz", self.heartbeat_hz, 1.0, 1000.0)?;
        let forget = float_in("watchdog.person_forget_s", self.person_forget_s, pose_ms as f64 / 1000.0, 86_400.0)?;
        Ok(Watchdog {
            pose: Duration::from_millis(pose_ms),
            robot: Duration::from_millis(robot_ms),
            heartbeat_period: Duration::from_secs_f64(1.0 / hz),
            person_forget: Duration::from_secs_f64(forget),
        })
    }
}

impl RawLog {
    /// Checks the interval.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn check(&self) -> Result<LogSettings, ConfigError> {
        let stats = float_in("log.stats_interval_s", self.stats_interval_s, 0.1, 86_400.0)?;
        Ok(LogSettings { stats_interval: Duration::from_secs_f64(stats) })
    }
}

impl RawPredictor {
    /// The method (every value the parser accepts is valid).
    pub fn check(&self) -> crate::predict::PredictorMethod {
        self.method
    }
}

impl RawRun {
    /// Checks the wait's times; rehearsal only with `spin-before-frame`.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn check(&self) -> Result<WakeSettings, ConfigError> {
        let lead = int_in("run.wake_lead_us", self.wake_lead_us, 0, 10_000)?;
        let spin = int_in("run.spin_us", self.spin_us, 0, 10_000)?;
        Ok(WakeSettings {
            mode: self.wake,
            lead: Duration::from_micros(lead),
            spin: Duration::from_micros(spin),
            rehearse: self.rehearse && self.wake == WakeMode::SpinBeforeFrame,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_the_defaults() {
        let raw = RawConfig::from_toml_str("", "<test>").expect("empty is valid");
        assert_eq!(raw, RawConfig::default());
        let s = raw.validate().expect("defaults valid");
        assert_eq!(s.max_people, 4);
        assert_eq!(s.watchdog.pose, Duration::from_millis(200));
        assert_eq!(s.watchdog.heartbeat_period, Duration::from_millis(50));
        assert_eq!(s.services.names.hazard, "forewarn/hazard");
    }

    #[test]
    fn bundled_sample_config_is_valid_and_states_the_defaults() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("config/forewarn.toml");
        let raw = RawConfig::from_file(&path).expect("sample parses");
        raw.validate().expect("sample valid");
        assert_eq!(raw, RawConfig::default());
    }

    #[test]
    fn hazard_section_is_checked_by_the_hazard_stage() {
        let raw = RawConfig::from_toml_str("[hazard]\nslow_margin_m = 0.3\n", "<t>").expect("parse");
        assert_eq!(raw.validate().expect("valid").hazard.slow_margin_m, 0.3);
        let err = RawConfig::from_toml_str("[hazard]\nslow_margn_m = 0.3\n", "<t>").expect_err("unknown");
        assert!(err.to_string().contains("slow_margn_m"), "{err}");
        let raw = RawConfig::from_toml_str("[hazard]\nslow_scale_min = 2.0\n", "<t>").expect("parse");
        match raw.validate() {
            Err(ConfigError::Invalid { key, value, .. }) => {
                assert_eq!(key, "hazard");
                assert!(value.contains("slow_scale_min"), "{value}");
            }
            other => panic!("expected Invalid(hazard), got {other:?}"),
        }
    }

    #[test]
    fn the_hazard_section_parses_with_defaults_and_rejects_unknown_keys() {
        let raw: RawHazard = toml::from_str("clearance_m = 0.01\n[ssm]\nreaction_time_s = 0.2\n").unwrap();
        let s = raw.check().expect("valid");
        assert_eq!((s.clearance_m, s.ssm.reaction_time_s, s.slow_margin_m), (0.01, 0.2, 0.2));
        assert!(toml::from_str::<RawHazard>("bogus = 1").unwrap_err().to_string().contains("bogus"));
        assert!(toml::from_str::<RawHazard>("[shapes]\nzz = 1").unwrap_err().to_string().contains("zz"));
        assert_eq!(RawHazard::default().check().expect("defaults"), HazardSettings::default());
    }

    #[test]
    fn tracker_extrinsics_are_checked_and_the_residual_only_raises_z_d() {
        let c = 0.6f64.cos();
        let sn = 0.6f64.sin();
        let text = format!(
            "[tracker]\nextrinsics = [{c}, {}, 0.0, 0.5,  {sn}, {c}, 0.0, -1.0,  0.0, 0.0, 1.0, 0.25,  0.0, 0.0, 0.0, 1.0]\nresidual_rms_m = 0.05\n",
            -sn
        );
        let s = RawConfig::from_toml_str(&text, "<t>").unwrap().validate().expect("valid");
        let x = s.extrinsics.expect("extrinsics");
        let p = x.apply([1.0, 0.0, 0.0]);
        assert!((p[0] - (c as f32 + 0.5)).abs() < 1e-6 && (p[1] - (sn as f32 - 1.0)).abs() < 1e-6 && (p[2] - 0.25).abs() < 1e-6);
        assert_eq!(s.hazard.ssm.human_uncertainty_m, 0.05, "the residual above Z_d raises it");
        let low = RawConfig::from_toml_str("[tracker]\nresidual_rms_m = 0.001\n", "<t>").unwrap().validate().unwrap();
        assert_eq!(low.hazard.ssm.human_uncertainty_m, HazardSettings::default().ssm.human_uncertainty_m, "never lowered");
        assert_eq!(RawConfig::default().validate().unwrap().extrinsics, None);
        for (bad, why) in [
            ("[2.0, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0,  0, 0, 0, 1]", "scale"),
            ("[-1.0, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0,  0, 0, 0, 1]", "reflection"),
            ("[1.0, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0,  0, 0, 1, 1]", "last row"),
            ("[1.0, 0, 0, nan,  0, 1, 0, 0,  0, 0, 1, 0,  0, 0, 0, 1]", "finite"),
        ] {
            let raw = RawConfig::from_toml_str(&format!("[tracker]\nextrinsics = {bad}\n"), "<t>").unwrap();
            match raw.validate() {
                Err(ConfigError::Invalid { key, expected, .. }) => {
                    assert_eq!(key, "tracker.extrinsics");
                    assert!(expected.contains(why), "{why}: {expected}");
                }
                other => panic!("{bad}: expected Invalid(tracker.extrinsics), got {other:?}"),
            }
        }
        assert!(RawConfig::from_toml_str("[tracker]\nextrinsics = [1.0, 0.0]\n", "<t>").is_err(), "16 numbers");
    }

    #[test]
    fn unknown_key_is_an_error_naming_the_key() {
        let err = RawConfig::from_toml_str("[watchdog]\npose_mss = 100\n", "<test>").expect_err("unknown key");
        let msg = err.to_string();
        assert!(msg.contains("pose_mss"), "{msg}");
        let err = RawConfig::from_toml_str("colour = 1\n", "<test>").expect_err("unknown top key");
        assert!(err.to_string().contains("colour"), "{err}");
    }

    #[test]
    fn wrong_type_is_an_error_naming_the_key_and_line() {
        let err =
            RawConfig::from_toml_str("max_people = 2\n[ipc]\npose_buffer = \"big\"\n", "f.toml").expect_err("string for int");
        let msg = err.to_string();
        assert!(msg.contains("pose_buffer") && msg.contains("line 3") && msg.contains("f.toml"), "{msg}");
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        let cases: [(&str, &str); 10] = [
            ("max_people = 0", "max_people"),
            ("cpu_latency_us = 2000000", "cpu_latency_us"),
            ("[watchdog]\npose_ms = 5", "watchdog.pose_ms"),
            ("[watchdog]\nrobot_ms = 100000", "watchdog.robot_ms"),
            ("[watchdog]\nheartbeat_hz = nan", "watchdog.heartbeat_hz"),
            ("[watchdog]\npose_ms = 500\nperson_forget_s = 0.2", "watchdog.person_forget_s"),
            ("[ipc]\npose_buffer = 0", "ipc.pose_buffer"),
            ("[ipc]\nmax_trackers = 0", "ipc.max_trackers"),
            ("[services]\nhazard = \"forewarn/pose\"", "services.hazard"),
            ("[log]\nstats_interval_s = -1", "log.stats_interval_s"),
        ];
        for (text, key) in cases {
            let raw = RawConfig::from_toml_str(text, "<test>").expect("parses");
            match raw.validate() {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected Invalid({key}), got {other:?}"),
            }
        }
    }

    #[test]
    fn flags_override_the_file() {
        let mut raw = RawConfig::from_toml_str("max_people = 2\n[watchdog]\npose_ms = 300\n", "<t>").expect("parse");
        let o = Overrides {
            max_people: Some(8),
            service_prefix: Some("cell7".into()),
            hazard_service: Some("cell7/flags".into()),
            heartbeat_hz: Some(50.0),
            publish_prediction: Some(false),
            ..Default::default()
        };
        raw.apply(&o);
        let s = raw.validate().expect("valid");
        assert_eq!(s.max_people, 8);
        assert_eq!(s.watchdog.pose, Duration::from_millis(300));
        assert_eq!(s.services.names.pose, "cell7/pose");
        assert_eq!(s.services.names.hazard, "cell7/flags");
        assert_eq!(s.watchdog.heartbeat_period, Duration::from_millis(20));
        assert!(!s.services.publish_prediction);
        // No PM QoS request unless asked for, in the file or by flag.
        assert_eq!(s.cpu_latency_us, None);
        assert_eq!(
            RawConfig::from_toml_str("cpu_latency_us = 20\n", "<t>").unwrap().validate().unwrap().cpu_latency_us,
            Some(20)
        );
        raw.apply(&Overrides { cpu_latency_us: Some(0), ..Default::default() });
        assert_eq!(raw.validate().expect("valid").cpu_latency_us, Some(0));
    }
}
