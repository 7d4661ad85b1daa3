//! The hazard decision: forecast + robot state → [`HazardFlags`].
//!
//! Input → output: a [`Forecast`] (one person), the newest [`RobotState`] (or none) and the
//! current time → a filled [`HazardFlags`] (level, reasons, joints/limbs/links involved, current
//! minimum separation, S_p, time to contact, speed scale). Called by the sidecar's pipeline once
//! per pose frame and per heartbeat; [`HazardEngine::evaluate`] never fails and never allocates
//! (all storage is sized in [`HazardEngine::new`]). Cost: see `benches/hazard.rs` (person far
//! from the robot a few µs, limbs close to several links tens of µs, at 60 predicted steps).
//!
//! # What is checked
//! 1. **Shapes** ([`crate::shapes`]): slot 0 = the current pose, slot k = predicted step k−1;
//!    each slot stands for the time interval halfway to its neighbours.
//! 2. **Robot volumes** per slot ([`crate::robot`] module doc for the bound): the robot's
//!    trajectory is its current `q` at `stamp_ns` followed by the plan waypoints after it,
//!    joint-linear in between. For a slot's interval the swept volume of each link lies inside
//!    the link's capsule at a waypoint within the interval, inflated by the path-length bound
//!    to both ends of the interval, plus Z_r. Past the plan's end the robot is assumed to move
//!    at its velocity limits (inflation `Σ_j v_max,j · Δt · ρ_j`), unless its status says
//!    `STOPPED`.
//! 3. **Stopping volume**: each joint can still travel `|q̇_j|·T_r + θ_j` (θ_j: the stopping
//!    table's angle at the current speed fraction, scaled by the joint's share of it), so each
//!    link stays within its current capsule inflated by `Σ_j e_j ρ̃_j` (ρ̃ the distance bound
//!    tightened with the current geometry: rotation about axis j keeps `|x − o_j|`, only later
//!    joints change it). Slots starting within T_r + T_s of now are also checked against it.
//! 4. **Predicted contact**: the earliest slot whose limb cones come within `clearance_m` of a
//!    robot volume (broad phase on boxes, then exact lower-bound distances).
//! 5. **SSM** ([`crate::ssm`]): per link, current separation `d_l` (slot-0 shapes against the
//!    link's capsule now) against `S_p,l` with the link's speed toward the person, S_h by the
//!    ISO rule or, while the forecast is trusted, the predicted rule (below).
//!
//! # Decision, continuous law (`speed_law = "continuous"`, the default)
//! Per link the largest request whose S_p holds until a STOP of the next evaluation is in force
//! ([`crate::speed_law`]); the request is the smallest over the links: STOP when a link admits
//! none, SLOW below 1, CLEAR at 1. With `anticipate` the forecast's central path may lower it
//! ([`reason::ANTICIPATED`]). No hold times. The predicted-contact search (off by default) adds
//! its STOP and SLOW on top, as below.
//!
//! # Decision, ramp (`speed_law = "ramp"`, the ISO reference of `forewarn cell`)
//! * STOP: contact predicted within `T_r + T_s`, or `d_l < S_p,l` for some link.
//! * SLOW: contact predicted later in the horizon (scale ramps from `slow_scale_min` at
//!   `T_r + T_s` to `slow_scale_max` at `T_r + T_s + slow_ramp_s`), or the SSM margin
//!   `d_l − S_p,l` is below `slow_margin_m` (scale ramps with the margin).
//! * CLEAR otherwise, speed scale 1.
//! * Hysteresis: a STOP is held until no STOP cause was seen for `stop_release_s`; then SLOW is
//!   held until no SLOW-or-STOP cause was seen for `slow_release_s` more. Held levels carry
//!   [`reason::HYSTERESIS_HOLD`]. A clock going backwards keeps the hold.
//!
//! # Predictive separation (`ssm.human_speed = "predicted"`)
//! ISO/TS 15066 §5.5.4 defines the human term as `S_h = ∫ v_h dt` over `T_r + T_s` and
//! prescribes the ISO 13855 speeds only when the person's speed is not monitored. With the
//! predicted rule, per link l with current separation `d_l` above
//! `max(near_distance_m, human_speed_near_mps · T)` (0.5 m; ≈ 0.87 m, the reach of a hand
//! launched at 2 m/s within T):
//!
//! ```text
//! T     = T_r + T_s + T_det          T_det = surprise_detection_frames × the frame interval
//! A_l   = d_l − min_{slots k within T} dist(shapes_k, link l now) + taper_tol
//! F_l   = max_j v_j→l · T + ½ a_max T²      (v_j→l: joint j's measured speed toward link l)
//! S_h,l = min(S_h,ISO, max(A_l, F_l))      (S_h,ISO: the ISO rule's, measured speed included)
//! ```
//! With the continuous law, `A_l` and `F_l` are taken over the request's own window `T(s)`
//! (the one its ISO term uses) instead of T ([`speed_law::PredictedSh`]); T is then the longest
//! of them and the one the forecast must reach to be trusted.
//! With this rule selected, the ISO rule it caps at and falls back to takes as its measured speed
//! the larger of the forecast's and the surprise monitor's (the fastest joint over the last frame
//! and the last three), so a launch counts from the first frame that shows it.
//! `A_l` is the largest approach of the forecast's spheres (z·σ + reach + body margin) and limb
//! cones toward the link's current capsule (the robot's own motion stays in `S_r` and `S_s`);
//! the distances are the same proven lower bounds as everywhere here, so `A_l` is an upper
//! bound of the forecast's approach. `F_l` is the kinematic floor: however confident the
//! forecast, `S_h` is never less than what a joint already moving toward the link at its
//! measured speed ([`crate::surprise::Check::velocity_toward`]) covers in T while accelerating
//! at `max_human_accel_mps2`. The forecast may relax the ISO rule (a narrow forecast and a
//! small floor), never tighten it: a wide spread yields the ISO rule's S_h, which is what the
//! loop falls back to when the forecast is not trusted.
//!
//! The rule is in force only while the forecast is **trusted**: no input reason bit but
//! `HEARTBEAT` (tracked, warm, phase match good, no anomaly), every joint observed, the
//! forecast reaching T, and the surprise monitor ([`crate::surprise`]) warm and finding the
//! observed pose inside the spheres that the last `surprise_history` forecasts drew for this
//! moment. Anything else returns to the ISO rule at once, and the ISO rule then stays latched
//! for at least `T_r + T_s` (`iso_latch_min_s` if longer). Within `near_distance_m` of a link
//! the ISO rule applies unchanged; with the predicted rule selected, within the hand-launch zone
//! `max(near_distance_m, human_speed_near_mps · T)` the human speed is at least
//! `human_speed_near_mps`, trusted or not (a hand launched from rest there reaches the link
//! within T; the ISO rule's 1.6 m/s beyond 0.5 m does not cover it); the ISO rule takes the same
//! zone unless `ssm.hand_launch_zone` is off (ISO 13855's speeds exactly).
//! [`reason::PREDICTED_SEPARATION`] is set when the reported `protective_distance_m` (the S_p of
//! the link with the smallest margin) took its S_h from the forecast. The argument, its
//! assumptions and its limits: `docs/predictive-separation.md`.
//!
//! # Input flags (the conservative level each maps to)
//! | bit | level |
//! |---|---|
//! | `POSE_STALE`, `POSE_INVALID` | STOP (the person's whereabouts are unknown) |
//! | `ROBOT_STATE_STALE` (none, or older than `robot_stale_s`), `ROBOT_STATE_INVALID` | STOP (geometry not evaluated: `min_separation_m` 0, `protective_distance_m` +inf, `time_to_contact_s` 0) |
//! | `GEOMETRY_FAILURE` (non-finite shapes, bad `dt_s`) | STOP |
//! | `PERSON_CAPACITY` | STOP |
//! | any bit this version does not know | STOP |
//! | `PHASE_MATCH_POOR`, `CONSERVATIVE_FORECAST`, `WARMING_UP`, `SEQUENCE_ANOMALY`, `TIMING_ANOMALY`, `IMPLAUSIBLE_MOTION`, `INTERNAL_OVERRUN` | SLOW at `degraded_speed_scale` when the person could reach the robot within the horizon (`min d_l < S_p,l + v_h · horizon`), else no change (the forecast is then still checked as usual) |
//! | `HEARTBEAT` | none (passed through) |
//! | output bits in the input (`PREDICTED_CONTACT`, `SEPARATION_BELOW_PROTECTIVE`, `MARGIN_SMALL`, `HYSTERESIS_HOLD`, `PREDICTED_SEPARATION`) | ignored (recomputed here) |
//! | `RESUMED_COLD` | never an input: the pipeline sets it after this stage (STOP while a resumed person's forecast warms up; `pipeline.rs`, "A stream that resumes") |
//!
//! Robot state validation: `n_joints` ≠ the model's, `n_plan` > capacity, `plan_dt_ns` = 0 with
//! a plan, non-finite `q`/`qd`/plan, a position outside the joint limits (+ `limit_tol_rad`), a
//! speed above 1.2 × the velocity limit, or a stamp more than `robot_stale_s` in the future →
//! `ROBOT_STATE_INVALID`.

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::collision::{self, SlotHit};
use crate::forecast::Forecast;
use crate::geom::{self, Aabb, Capsule, Vec3};
use crate::robot::{Frame, MAX_JOINTS, MAX_LINKS, RobotModel};
use crate::shapes::{HumanShapes, ShapeBuffer, ShapeSettings};
use crate::skeleton::{BONES, NUM_JOINTS};
use crate::speed_law::{self, Grid, Launch, LinkTerms, PredictedSh, Reach, RobotNow, SpeedLaw, SteadyCurve};
use crate::ssm::{HumanSpeedRule, SsmSettings};
use crate::surprise::{SurpriseMonitor, SurpriseSettings};
use crate::wire::{HazardFlags, Level, MAX_HORIZON, MAX_PLAN_STEPS, RobotState, reason, robot_status};

/// Settings of the hazard stage, checked ([`HazardSettings::validate`]; the sidecar's config
/// reads `[hazard]` into `config::RawHazard`, whose keys are these fields).
#[derive(Debug, Clone, PartialEq)]
pub struct HazardSettings {
    /// Sphere radii (`[hazard.shapes]`).
    pub shapes: ShapeSettings,
    /// ISO/TS 15066 terms (`[hazard.ssm]`).
    pub ssm: SsmSettings,
    /// How the separation becomes the speed request: `ramp` (STOP inside S_p at the current
    /// speed, SLOW on the margin ramp, hold times) or `continuous` (the largest speed whose S_p
    /// stays within the separation, per link: [`crate::speed_law`]; no hold times).
    pub speed_law: SpeedLaw,
    /// With the continuous law: lower the request to what the forecast's central path will let
    /// the law allow later (slow early instead of stopping and resuming). The forecast can only
    /// lower the request, never raise it.
    pub anticipate: bool,
    /// Search the forecast for a predicted contact with the robot's swept volume (default
    /// false: in `forewarn cell` the search stopped the robot on most frames without a contact
    /// it prevented; docs/cell.md). Off, the decision is the SSM check alone.
    pub predicted_contact: bool,
    /// Distance at or below which a predicted shape counts as contact, m.
    pub clearance_m: f64,
    /// Largest under-estimate allowed from splitting tapered cones, m.
    pub taper_tol_m: f64,
    /// SSM margin `d − S_p` below which the level is SLOW, m.
    pub slow_margin_m: f64,
    /// Speed scale at the most urgent SLOW.
    pub slow_scale_min: f64,
    /// Speed scale at the least urgent SLOW.
    pub slow_scale_max: f64,
    /// Time over which a predicted contact's speed scale ramps from min to max, s.
    pub slow_ramp_s: f64,
    /// Speed scale for a degraded forecast near the robot.
    pub degraded_speed_scale: f64,
    /// STOP hold after its last cause, s.
    pub stop_release_s: f64,
    /// SLOW hold after its last cause (after a STOP's hold), s.
    pub slow_release_s: f64,
    /// A robot state older than this is stale, s.
    pub robot_stale_s: f64,
    /// Tolerance on the joint limits when validating a robot state, rad.
    pub limit_tol_rad: f64,
    /// Check slots within the stopping time against the stopping volume too.
    pub use_stopping_volume: bool,
    /// Largest number of predicted steps evaluated (storage size; ≤ 128).
    pub max_steps: usize,
}

impl Default for HazardSettings {
    fn default() -> Self {
        Self {
            shapes: ShapeSettings::default(),
            ssm: SsmSettings::default(),
            speed_law: SpeedLaw::Continuous,
            anticipate: false,
            predicted_contact: false,
            clearance_m: 0.0,
            taper_tol_m: 0.005,
            slow_margin_m: 0.2,
            slow_scale_min: 0.1,
            slow_scale_max: 0.7,
            slow_ramp_s: 0.5,
            degraded_speed_scale: 0.5,
            stop_release_s: 0.3,
            slow_release_s: 0.5,
            robot_stale_s: 0.1,
            limit_tol_rad: 0.05,
            use_stopping_volume: true,
            max_steps: MAX_HORIZON,
        }
    }
}

/// Invalid hazard settings.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HazardSettingsError {
    /// A value is out of range.
    #[error("hazard setting {0}")]
    Invalid(String),
}

impl HazardSettings {
    /// Checks every range; the error names the key and value.
    ///
    /// # Errors
    /// [`HazardSettingsError::Invalid`].
    pub fn validate(&self) -> Result<(), HazardSettingsError> {
        let e = |k: &str, v: f64, why: &str| Err(HazardSettingsError::Invalid(format!("`{k}` = {v}: {why}")));
        self.ssm.validate().map_err(HazardSettingsError::Invalid)?;
        if !(self.shapes.z.is_finite() && self.shapes.z >= 0.0) {
            return e("shapes.z", self.shapes.z, "must be finite and >= 0");
        }
        for (j, m) in self.shapes.body_margin_m.iter().enumerate() {
            if !(m.is_finite() && *m >= 0.0) {
                return e(&format!("shapes.body_margin_m[{j}]"), *m, "must be finite and >= 0");
            }
        }
        let nonneg = [
            ("clearance_m", self.clearance_m),
            ("taper_tol_m", self.taper_tol_m),
            ("slow_margin_m", self.slow_margin_m),
            ("slow_ramp_s", self.slow_ramp_s),
            ("stop_release_s", self.stop_release_s),
            ("slow_release_s", self.slow_release_s),
            ("limit_tol_rad", self.limit_tol_rad),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return e(k, v, "must be finite and >= 0");
            }
        }
        if !(self.robot_stale_s.is_finite() && self.robot_stale_s > 0.0) {
            return e("robot_stale_s", self.robot_stale_s, "must be > 0");
        }
        for (k, v) in [
            ("slow_scale_min", self.slow_scale_min),
            ("slow_scale_max", self.slow_scale_max),
            ("degraded_speed_scale", self.degraded_speed_scale),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return e(k, v, "must be in (0, 1)");
            }
        }
        if self.slow_scale_min > self.slow_scale_max {
            return e("slow_scale_min", self.slow_scale_min, "must be <= slow_scale_max");
        }
        if self.anticipate && self.speed_law != SpeedLaw::Continuous {
            return Err(HazardSettingsError::Invalid("`anticipate` = true needs `speed_law` = \"continuous\"".into()));
        }
        if self.ssm.reachable && self.speed_law != SpeedLaw::Continuous {
            return Err(HazardSettingsError::Invalid("`ssm.reachable` = true needs `speed_law` = \"continuous\"".into()));
        }
        if self.max_steps == 0 || self.max_steps > MAX_HORIZON {
            return e("max_steps", self.max_steps as f64, "must be in 1..=128");
        }
        Ok(())
    }
}

/// Reason bits that raise the level to STOP whenever present.
pub const STOP_REASONS: u32 = reason::POSE_STALE
    | reason::POSE_INVALID
    | reason::ROBOT_STATE_STALE
    | reason::ROBOT_STATE_INVALID
    | reason::GEOMETRY_FAILURE
    | reason::PERSON_CAPACITY;
/// Reason bits of a degraded forecast: SLOW when the person could reach the robot.
pub const DEGRADED_REASONS: u32 = reason::PHASE_MATCH_POOR
    | reason::CONSERVATIVE_FORECAST
    | reason::WARMING_UP
    | reason::SEQUENCE_ANOMALY
    | reason::TIMING_ANOMALY
    | reason::IMPLAUSIBLE_MOTION
    | reason::INTERNAL_OVERRUN;
/// Output-only bits: ignored in the forecast's reasons.
pub const OUTPUT_REASONS: u32 = reason::PREDICTED_CONTACT
    | reason::SEPARATION_BELOW_PROTECTIVE
    | reason::MARGIN_SMALL
    | reason::HYSTERESIS_HOLD
    | reason::PREDICTED_SEPARATION
    | reason::ANTICIPATED;
/// Input bits any of which keeps the predicted rule out (every input bit but the heartbeat's,
/// and any bit this version does not know).
pub const UNTRUSTED_REASONS: u32 = !(reason::HEARTBEAT | OUTPUT_REASONS);
/// Every bit this version knows.
pub const KNOWN_REASONS: u32 = (1 << reason::NAMES.len()) - 1;

const SLOTS: usize = MAX_HORIZON + 1;
const WPS: usize = MAX_PLAN_STEPS + 1;

/// Counters of the engine (read on a slow tick; never reset by `evaluate`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HazardCounters {
    /// Evaluations.
    pub evaluations: u64,
    /// Evaluations with level STOP / SLOW.
    pub stops: u64,
    /// Evaluations with level SLOW.
    pub slows: u64,
    /// Robot states rejected as invalid.
    pub robot_invalid: u64,
    /// Robot states missing or stale.
    pub robot_stale: u64,
    /// Geometry failures.
    pub geometry_failures: u64,
    /// Exact distance queries made by the predicted-contact check and the predicted rule.
    pub exact_queries: u64,
    /// Evaluations that used the predicted rule.
    pub predicted: u64,
    /// New frames the surprise monitor found outside the forecasts made for them.
    pub surprises: u64,
}

/// Cached geometry of the robot state in use.
#[derive(Debug, Clone)]
struct RobotCache {
    key: Option<(u64, u64, u64, u32, u32)>,
    valid: bool,
    n_wp: usize,
    /// Waypoint times relative to `stamp_ns`, s (wp 0 = current q at 0).
    wp_t: Vec<f64>,
    wp_q: Vec<[f64; MAX_JOINTS]>,
    /// Cumulative path-length bound per link from wp 0.
    cum: Vec<[f64; MAX_LINKS]>,
    /// Link capsules at each waypoint (computed lazily).
    caps: Vec<[Capsule; MAX_LINKS]>,
    caps_ok: Vec<bool>,
    plan_dt_s: f64,
    stamp_ns: u64,
    stopped: bool,
    frames_now: [Frame; MAX_JOINTS + 1],
    caps_now: [Capsule; MAX_LINKS],
    qd: [f64; MAX_JOINTS],
    /// Inflation of the stopping volume per link, and S_s per link.
    stop_inflate: [f64; MAX_LINKS],
    s_s: [f64; MAX_LINKS],
    t_s: f64,
    /// Σ_j v_max,j ρ_j per link: growth rate past the plan's end, m/s.
    beyond_rate: [f64; MAX_LINKS],
    /// World velocity of each link's two segment end points now, m/s.
    vel: [[Vec3; 2]; MAX_LINKS],
    /// Largest end-point speed per link, m/s (the link's speed toward anything is at most this).
    speed_max: [f64; MAX_LINKS],
    /// Current speed fraction of the velocity limits.
    f_now: f64,
    /// F: the fastest speed fraction along the published motion (and now): request 1.
    f_nom: f64,
    /// Per joint, its share of F (its own fastest fraction ÷ F).
    share: [f64; MAX_JOINTS],
    /// Per link, the fastest path-bound speed along the published motion, m/s.
    v_nom: [f64; MAX_LINKS],
    /// Per link and joint, the continuous law's S_s weight (share × tightened distance bound).
    w_law: [[f64; MAX_JOINTS]; MAX_LINKS],
}

/// The hazard stage for one person against one robot.
#[derive(Debug, Clone)]
pub struct HazardEngine {
    model: RobotModel,
    settings: HazardSettings,
    shapes: ShapeBuffer,
    robot: RobotCache,
    slot_caps: Vec<[Capsule; MAX_LINKS]>,
    slot_boxes: Vec<[Aabb; MAX_LINKS]>,
    slot_t0_ns: Vec<f64>,
    n_slots: usize,
    stop_caps: [Capsule; MAX_LINKS],
    stop_boxes: [Aabb; MAX_LINKS],
    per_link_d: [f64; MAX_LINKS],
    last_stop_ns: Option<u64>,
    last_slow_ns: Option<u64>,
    held_scale: f64,
    /// Surprise monitor of the predicted rule.
    monitor: SurpriseMonitor,
    /// The ISO rule is latched until this time (predicted rule).
    iso_until_ns: Option<u64>,
    /// The continuous law's robot terms of this evaluation, and its stopping table.
    law: RobotNow,
    grid: Grid,
    /// Per link, the nominal speed toward the person the law used (for the anticipation).
    law_v_nom: [f64; MAX_LINKS],
    /// Per link, the fastest path-bound speed of the published motion within T_r + Δ.
    law_v_cap: [f64; MAX_LINKS],
    /// The continuous law's own request of the last evaluation (before the anticipation).
    law_request: Option<f64>,
    /// The last answers (time, request) for the requests that may be in force within T_r.
    recent: [(u64, f64); RECENT],
    recent_next: usize,
    counters: HazardCounters,
}

/// Answers kept for [`HazardEngine::pending_max`].
const RECENT: usize = 64;

#[inline]
fn rel_s(t_ns: u64, ref_ns: u64) -> f64 {
    (t_ns as i128 - ref_ns as i128) as f64 * 1e-9
}

impl HazardEngine {
    /// Builds the engine; allocates all per-frame storage.
    ///
    /// # Errors
    /// [`HazardSettingsError`] for out-of-range settings.
    pub fn new(model: RobotModel, settings: HazardSettings) -> Result<Self, HazardSettingsError> {
        settings.validate()?;
        let robot = RobotCache {
            key: None,
            valid: false,
            n_wp: 0,
            wp_t: vec![0.0; WPS],
            wp_q: vec![[0.0; MAX_JOINTS]; WPS],
            cum: vec![[0.0; MAX_LINKS]; WPS],
            caps: vec![[Capsule::default(); MAX_LINKS]; WPS],
            caps_ok: vec![false; WPS],
            plan_dt_s: 0.0,
            stamp_ns: 0,
            stopped: false,
            frames_now: [Frame::identity(); MAX_JOINTS + 1],
            caps_now: [Capsule::default(); MAX_LINKS],
            qd: [0.0; MAX_JOINTS],
            stop_inflate: [0.0; MAX_LINKS],
            s_s: [0.0; MAX_LINKS],
            t_s: 0.0,
            beyond_rate: [0.0; MAX_LINKS],
            vel: [[[0.0; 3]; 2]; MAX_LINKS],
            speed_max: [0.0; MAX_LINKS],
            f_now: 0.0,
            f_nom: 0.0,
            share: [0.0; MAX_JOINTS],
            v_nom: [0.0; MAX_LINKS],
            w_law: [[0.0; MAX_JOINTS]; MAX_LINKS],
        };
        Ok(Self {
            shapes: ShapeBuffer::new(settings.max_steps),
            model,
            robot,
            slot_caps: vec![[Capsule::default(); MAX_LINKS]; SLOTS],
            slot_boxes: vec![[Aabb::EMPTY; MAX_LINKS]; SLOTS],
            slot_t0_ns: vec![0.0; SLOTS],
            n_slots: 0,
            stop_caps: [Capsule::default(); MAX_LINKS],
            stop_boxes: [Aabb::EMPTY; MAX_LINKS],
            per_link_d: [f64::INFINITY; MAX_LINKS],
            last_stop_ns: None,
            last_slow_ns: None,
            held_scale: 1.0,
            monitor: SurpriseMonitor::new(SurpriseSettings {
                history: settings.ssm.surprise_history,
                z: settings.shapes.z,
                tolerance_m: settings.ssm.surprise_tolerance_m,
            }),
            iso_until_ns: None,
            law: RobotNow {
                t_r: 0.0,
                t_next: 0.0,
                decel: 0.0,
                f_nom: 0.0,
                r_hi: 1.0,
                f_cap: f64::INFINITY,
                c_z: 0.0,
                t_s_override: None,
                s_s_override: None,
            },
            grid: Grid::default(),
            law_v_nom: [0.0; MAX_LINKS],
            law_v_cap: [f64::INFINITY; MAX_LINKS],
            law_request: None,
            recent: [(0, 0.0); RECENT],
            recent_next: 0,
            counters: HazardCounters::default(),
            settings,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &HazardSettings {
        &self.settings
    }
    /// Counters.
    pub fn counters(&self) -> HazardCounters {
        self.counters
    }
    /// Human shapes of the last evaluation: slot 0 = current pose, then the predicted steps up
    /// to the first predicted contact (only slot 0 when the whole-horizon broad phase ruled
    /// out any contact; [`ShapeBuffer::build`] makes every step's, for pictures).
    pub fn human_shapes(&self) -> &[HumanShapes] {
        self.shapes.slots()
    }

    /// Fills the robot volume of every slot of `f` (timing only) from the robot state of the
    /// last evaluation, for pictures and checks; [`HazardEngine::slot_robot_volumes`] then has
    /// one entry per slot. Empty when the last robot state was unusable.
    ///
    /// # Allocation
    /// None.
    pub fn fill_all_slot_volumes(&mut self, f: &Forecast, now_ns: u64) -> &[[Capsule; MAX_LINKS]] {
        if !self.robot.valid || self.robot.n_wp == 0 {
            self.n_slots = 0;
            return &[];
        }
        let mut steps = self.shapes.slots_available(f).saturating_sub(1);
        let dt = f.dt_s;
        if !(dt.is_finite() && dt > 0.0) {
            steps = 0;
        }
        let t0 = rel_s(f.pose_stamp_ns, self.robot.stamp_ns);
        let now_rel = rel_s(now_ns, self.robot.stamp_ns);
        let mut caps = [Capsule::default(); MAX_LINKS];
        let mut boxes = [Aabb::EMPTY; MAX_LINKS];
        for k in 0..=steps.min(SLOTS - 1) {
            let (ra, rb) = slot_interval(k, t0, dt, steps, now_rel);
            self.slot_volume(ra, rb, &mut caps, &mut boxes);
            self.slot_caps[k] = caps;
            self.slot_boxes[k] = boxes;
        }
        self.n_slots = steps.min(SLOTS - 1) + 1;
        self.slot_robot_volumes()
    }

    /// Robot link capsules at the last robot state's `q` (valid after an evaluation with a
    /// usable robot state).
    pub fn robot_capsules_now(&self) -> &[Capsule] {
        self.robot.caps_now.get(..self.model.n_links()).unwrap_or(&[])
    }
    /// Conservative robot volume per link for each slot checked in the last evaluation (up to
    /// the first slot with a contact; empty when the whole-horizon broad phase ruled contact
    /// out).
    pub fn slot_robot_volumes(&self) -> &[[Capsule; MAX_LINKS]] {
        self.slot_caps.get(..self.n_slots).unwrap_or(&[])
    }
    /// The stopping volume of the last evaluation (per link).
    pub fn stopping_volume(&self) -> &[Capsule] {
        self.stop_caps.get(..self.model.n_links()).unwrap_or(&[])
    }
    /// Current separation per link of the last evaluation, m.
    pub fn separation_per_link(&self) -> &[f64] {
        self.per_link_d.get(..self.model.n_links()).unwrap_or(&[])
    }

    /// The continuous law's own request of the last evaluation, before the anticipation and
    /// the input-flag table (0 = STOP); `None` with the ramp or when the geometry was not
    /// evaluated.
    pub fn law_request(&self) -> Option<f64> {
        self.law_request
    }

    /// Clears the hysteresis and the surprise monitor (a new session or person).
    pub fn reset(&mut self) {
        self.last_stop_ns = None;
        self.last_slow_ns = None;
        self.held_scale = 1.0;
        self.monitor.reset();
        self.iso_until_ns = None;
        self.recent = [(0, 0.0); RECENT];
        self.recent_next = 0;
    }

    /// Largest waypoint index with time ≤ `t` (0 if none).
    #[inline]
    fn wp_floor(&self, t: f64) -> usize {
        let r = &self.robot;
        if r.n_wp <= 1 || !(t >= r.wp_t[1]) {
            return 0;
        }
        if !(r.plan_dt_s > 0.0) {
            return 1;
        }
        let k = 1.0 + ((t - r.wp_t[1]) / r.plan_dt_s).floor();
        let k = if k.is_finite() && k >= 1.0 { k as usize } else { 1 };
        let mut k = k.min(r.n_wp - 1);
        // Guard against rounding: make sure wp_t[k] ≤ t.
        while k > 0 && r.wp_t[k] > t {
            k -= 1;
        }
        k
    }

    /// Validates the robot state and refreshes the cache. Returns robot reason bits.
    fn update_robot(&mut self, st: &RobotState, now_ns: u64) -> u32 {
        let s = &self.settings;
        let m = &self.model;
        let n = m.dof();
        let age = rel_s(now_ns, st.stamp_ns);
        if age > s.robot_stale_s {
            return reason::ROBOT_STATE_STALE;
        }
        if age < -s.robot_stale_s {
            return reason::ROBOT_STATE_INVALID;
        }
        let key = (st.seq, st.stamp_ns, st.plan_start_ns, st.n_plan, st.robot);
        if self.robot.key == Some(key) {
            return if self.robot.valid { 0 } else { reason::ROBOT_STATE_INVALID };
        }
        self.robot.key = Some(key);
        self.robot.valid = false;
        let n_plan = st.n_plan as usize;
        if st.n_joints as usize != n || n_plan > MAX_PLAN_STEPS || (n_plan > 1 && st.plan_dt_ns == 0) {
            return reason::ROBOT_STATE_INVALID;
        }
        let mut q = [0.0; MAX_JOINTS];
        let mut qd = [0.0; MAX_JOINTS];
        for j in 0..n {
            q[j] = st.q[j] as f64;
            qd[j] = st.qd[j] as f64;
            if !qd[j].is_finite() || qd[j].abs() > 1.2 * m.joints[j].max_velocity {
                return reason::ROBOT_STATE_INVALID;
            }
        }
        if !m.within_limits(&q[..n], s.limit_tol_rad) {
            return reason::ROBOT_STATE_INVALID;
        }
        let r = &mut self.robot;
        if !ingest_plan(m, s, r, st, &q, &qd) {
            return reason::ROBOT_STATE_INVALID;
        }
        path_bounds(m, r, &q);
        stopping_data(m, s, r, &qd);
        r.valid = true;
        0
    }

    /// Capsules at waypoint `w`, computing them on first use.
    #[inline]
    fn wp_caps(&mut self, w: usize) -> [Capsule; MAX_LINKS] {
        let r = &mut self.robot;
        let w = w.min(r.n_wp.saturating_sub(1));
        if !r.caps_ok[w] {
            let mut c = [Capsule::default(); MAX_LINKS];
            self.model.capsules_into(&r.wp_q[w], &mut c);
            r.caps[w] = c;
            r.caps_ok[w] = true;
        }
        r.caps[w]
    }

    /// Robot volume per link for the interval [ra, rb] (s relative to the robot stamp).
    fn slot_volume(&mut self, ra: f64, rb: f64, out: &mut [Capsule; MAX_LINKS], boxes: &mut [Aabb; MAX_LINKS]) {
        let nl = self.model.n_links();
        let n_wp = self.robot.n_wp;
        let ra = ra.max(0.0);
        let rb = rb.max(ra);
        let i = self.wp_floor(ra);
        let mut j = self.wp_floor(rb);
        if self.robot.wp_t[j] < rb && j + 1 < n_wp {
            j += 1;
        }
        let last_t = self.robot.wp_t[n_wp.saturating_sub(1)];
        let beyond = if j + 1 >= n_wp && rb > last_t && !self.robot.stopped { rb - last_t.max(ra) } else { 0.0 };
        let mid = (i + j) / 2;
        let caps = self.wp_caps(mid);
        let r = &self.robot;
        let z_r = self.settings.ssm.robot_uncertainty_m;
        for l in 0..nl {
            let before = r.cum[mid][l] - r.cum[i][l];
            let after = r.cum[j][l] - r.cum[mid][l];
            let delta = before.max(after) + beyond * r.beyond_rate[l];
            let c = Capsule { a: caps[l].a, b: caps[l].b, r: caps[l].r + delta + z_r };
            out[l] = c;
            boxes[l] = Aabb::of_capsule(&c);
        }
    }

    /// Evaluates one forecast against the robot state and writes the decision to `out`:
    /// the fields this stage owns (level, reasons, joints, limbs, links, min_separation_m,
    /// protective_distance_m, time_to_contact_s, speed_scale). The identity fields (pose_seq,
    /// pose_stamp_ns, person, robot_seq, phase_index, model_index, match_cost, phase) are left
    /// as they are: [`crate::pipeline::Pipeline`] is their only writer, as it is of `seq`,
    /// `publish_ns` and `compute_ns`.
    ///
    /// Stages: input flags and shapes now → robot volume ([`HazardEngine::update_robot`]) →
    /// trust of the forecast ([`HazardEngine::trust_stage`]) → separation and SSM per link
    /// ([`HazardEngine::separation_stage`]) → predicted contact
    /// ([`HazardEngine::contact_stage`]) → decision with hysteresis
    /// ([`HazardEngine::decide`]).
    ///
    /// # Allocation
    /// None. Never fails: every problem is a reason bit and a conservative level.
    pub fn evaluate(&mut self, f: &Forecast, robot: Option<&RobotState>, now_ns: u64, out: &mut HazardFlags) {
        self.counters.evaluations += 1;
        self.law_request = None;
        let mut v = Verdict::unevaluated(f.reasons & !OUTPUT_REASONS);
        let unknown = v.reasons & !KNOWN_REASONS != 0;
        v.reasons |= self.shapes.build_current(f, &self.settings.shapes);
        let mut dt = f.dt_s;
        let mut steps = self.shapes.slots_available(f).saturating_sub(1);
        if steps > 0 && !(dt.is_finite() && dt > 0.0) {
            v.reasons |= reason::GEOMETRY_FAILURE;
            steps = 0;
            dt = 0.0;
        }
        let robot_reasons = match robot {
            None => reason::ROBOT_STATE_STALE,
            Some(st) => self.update_robot(st, now_ns),
        };
        v.reasons |= robot_reasons;
        if robot_reasons & reason::ROBOT_STATE_INVALID != 0 {
            self.counters.robot_invalid += 1;
        }
        if robot_reasons & reason::ROBOT_STATE_STALE != 0 {
            self.counters.robot_stale += 1;
        }
        if robot_reasons == 0 {
            if self.settings.speed_law == SpeedLaw::Continuous {
                self.law = self.robot_now(now_ns);
                self.grid.fill(&self.model, self.law.f_nom);
            }
            let trust = self.trust_stage(f, steps, dt, now_ns, v.reasons);
            let sep = self.separation_stage(f, steps, dt, &trust, v.reasons, now_ns);
            v.reasons |= sep.reasons;
            v.level = sep.level;
            v.scale = sep.scale;
            v.links = sep.links;
            v.limbs = sep.limbs;
            v.min_separation_m = sep.min_sep;
            v.protective_distance_m = sep.s_p;
            v.time_to_contact_s = f64::INFINITY;
            if let Some((ttc, hit)) = self.contact_stage(f, steps, dt, now_ns, &mut v.reasons) {
                v.time_to_contact_s = ttc;
                v.reasons |= reason::PREDICTED_CONTACT;
                v.joints |= hit.joints;
                v.limbs |= hit.limbs;
                v.links |= hit.links;
                let window = self.settings.ssm.reaction_time_s + self.robot.t_s;
                if ttc <= window {
                    v.level = Level::Stop;
                } else {
                    v.level = v.level.max(Level::Slow);
                    let x = ((ttc - window) / self.settings.slow_ramp_s.max(1e-9)).clamp(0.0, 1.0);
                    v.scale = v.scale.min(self.ramp(x));
                }
            }
            for (b, &(p, c)) in BONES.iter().enumerate() {
                if v.limbs & (1 << b) != 0 && v.joints & ((1 << p) | (1 << c)) == 0 {
                    v.joints |= (1 << p) | (1 << c);
                }
            }
        } else {
            self.n_slots = 0;
            self.per_link_d = [f64::INFINITY; MAX_LINKS];
            // the forecast is still checked so that the monitor stays current
            if self.settings.ssm.human_speed == HumanSpeedRule::Predicted {
                self.monitor.observe(f);
                self.latch_iso(now_ns, self.settings.ssm.reaction_time_s + self.robot.t_s.max(0.0));
            }
        }
        self.decide(v, unknown, now_ns, out);
    }

    /// Starts (or extends) the ISO latch: the ISO rule is used until `now + hold_s` at least.
    fn latch_iso(&mut self, now_ns: u64, hold_s: f64) {
        let hold = hold_s.max(self.settings.ssm.iso_latch_min_s);
        let until = now_ns.saturating_add(if hold.is_finite() { (hold.max(0.0) * 1e9) as u64 } else { u64::MAX });
        if self.iso_until_ns.is_none_or(|t| t < until) {
            self.iso_until_ns = Some(until);
        }
    }

    /// Trust stage: may the predicted rule be used for this frame? (see the module doc,
    /// "Predictive separation"). Also feeds the surprise monitor. With the ISO rule configured
    /// it does nothing.
    fn trust_stage(&mut self, f: &Forecast, steps: usize, dt: f64, now_ns: u64, reasons: u32) -> Trust {
        let t_rs = self.rule_window_s();
        let ssm = &self.settings.ssm;
        if ssm.human_speed != HumanSpeedRule::Predicted {
            // the detection time is the rule's frames of slot interval; the monitor runs only
            // for the reachable rule's measured speeds
            let t_det = ssm.surprise_detection_frames * dt;
            let check = if ssm.reachable { *self.monitor.observe(f) } else { crate::surprise::Check::NONE };
            return Trust { active: false, horizon_s: t_rs + t_det, t_det, slots: 0, check };
        }
        let check = *self.monitor.observe(f);
        let interval = self.monitor.frame_interval_s().max(dt);
        let t_det = ssm.surprise_detection_frames * interval;
        let total = t_rs + t_det;
        // slots needed: every slot whose interval starts within `total` of now
        let t0 = rel_s(f.pose_stamp_ns, self.robot.stamp_ns);
        let now_rel = rel_s(now_ns, self.robot.stamp_ns);
        let need = if dt > 0.0 { ((now_rel + total - t0) / dt).ceil() } else { f64::INFINITY };
        let n_t = if need.is_finite() && need >= 0.0 { need as usize } else { usize::MAX };
        let ok = reasons & UNTRUSTED_REASONS == 0
            && check.warm
            && !check.surprise
            && n_t <= steps
            && total.is_finite()
            && f.valid_joints == crate::wire::ALL_JOINTS_VALID;
        if check.new_frame && check.surprise {
            self.counters.surprises += 1;
        }
        if !ok {
            self.latch_iso(now_ns, t_rs);
        }
        let latched = self.iso_until_ns.is_some_and(|t| now_ns < t);
        if !ok || latched {
            return Trust { active: false, horizon_s: total, t_det, slots: 0, check };
        }
        self.counters.predicted += 1;
        Trust { active: true, horizon_s: total, t_det, slots: n_t, check }
    }

    /// The window the rule's S_h covers before T_det: `T_r + T_s` at the current speed (ramp),
    /// or the continuous law's longest over all requests, `T_r + T_s(F)` (the law's Δ is T_det).
    fn rule_window_s(&self) -> f64 {
        match self.settings.speed_law {
            SpeedLaw::Ramp => self.settings.ssm.reaction_time_s + self.robot.t_s,
            SpeedLaw::Continuous => RobotNow { t_next: 0.0, ..self.law }.longest_window_s(&self.model),
        }
    }

    /// The continuous law's robot terms now ([`speed_law::RobotNow`]): the fastest request that
    /// may be in force within T_r is the larger of the current scale (the current speed
    /// fraction ÷ F) and this engine's answers of the last T_r.
    fn robot_now(&self, now_ns: u64) -> RobotNow {
        let r = &self.robot;
        let ssm = &self.settings.ssm;
        let r_now = if r.f_nom > 0.0 { (r.f_now / r.f_nom).min(1.0) } else { 0.0 };
        let r_hi = if r.f_nom > 0.0 { r_now.max(self.pending_max(now_ns, ssm.reaction_time_s)) } else { 0.0 };
        RobotNow {
            t_r: ssm.reaction_time_s,
            t_next: 0.0,
            decel: self.model.slow_down_deceleration(r.f_nom),
            f_nom: r.f_nom,
            r_hi,
            f_cap: f64::INFINITY,
            c_z: ssm.intrusion_distance_m + ssm.human_uncertainty_m + ssm.robot_uncertainty_m,
            t_s_override: ssm.stopping_time_s,
            s_s_override: ssm.stopping_distance_m,
        }
    }

    /// The continuous law's caps from the published motion (the fastest the robot may execute)
    /// up to `until` s after the robot stamp: the fastest speed fraction (`law.f_cap`) and each
    /// link's fastest path-bound speed (`law_v_cap`) of the segments starting before it, never
    /// below the current ones; none (+inf) when the plan ends before `until` and the robot is
    /// not stopped.
    fn published_caps(&mut self, until: f64) {
        let (m, r) = (&self.model, &self.robot);
        let last_t = r.wp_t[r.n_wp.saturating_sub(1)];
        if !(last_t >= until) && !r.stopped {
            self.law.f_cap = f64::INFINITY;
            self.law_v_cap = [f64::INFINITY; MAX_LINKS];
            return;
        }
        let (fj, v, _) = fastest_segments(m, r, until, 1e-6);
        let f_cap = fj.iter().take(m.dof()).fold(r.f_now, |a, b| a.max(*b));
        let mut v_cap = [0.0; MAX_LINKS];
        for l in 0..m.n_links() {
            v_cap[l] = v[l].max(r.speed_max[l]);
        }
        self.law.f_cap = if f_cap.is_nan() { f64::INFINITY } else { f_cap };
        self.law_v_cap = v_cap;
    }

    /// The highest request this engine answered within the last `window_s` (a request is in
    /// force within T_r of its frame); 1 when the record may have lost one (fail safe).
    fn pending_max(&self, now_ns: u64, window_s: f64) -> f64 {
        let mut m: f64 = 0.0;
        let mut oldest_in_window = true;
        for &(t, v) in &self.recent {
            let age = rel_s(now_ns, t);
            if t == 0 && v == 0.0 {
                oldest_in_window = false; // an empty slot: nothing was lost
                continue;
            }
            if age <= window_s {
                m = m.max(v);
            } else {
                oldest_in_window = false;
            }
        }
        if oldest_in_window { 1.0 } else { m }
    }

    /// Records an answer for [`HazardEngine::pending_max`].
    fn record_answer(&mut self, now_ns: u64, scale: f64) {
        self.recent[self.recent_next] = (now_ns, if scale.is_nan() { 1.0 } else { scale });
        self.recent_next = (self.recent_next + 1) % RECENT;
    }

    /// Separation stage: current separation per link and the protective distance of the rule
    /// in force (ISO, or predicted while trusted), with link-level branch and bound.
    fn separation_stage(&mut self, f: &Forecast, steps: usize, dt: f64, trust: &Trust, reasons: u32, now_ns: u64) -> Separation {
        let nl = self.model.n_links();
        let taper = self.settings.taper_tol_m;
        let mut out = Separation::clear();
        let Some(cur) = self.shapes.slots().first().copied() else {
            // No slot at all cannot happen (build always makes slot 0); fail safe.
            return Separation { level: Level::Stop, scale: 0.0, reasons: reason::GEOMETRY_FAILURE, ..Separation::clear() };
        };
        let ssm = &self.settings.ssm;
        let t_rs = ssm.reaction_time_s + self.robot.t_s;
        let v_fc = forecast_speed(f, steps, dt, t_rs);
        let monitored = ssm.human_speed == HumanSpeedRule::Predicted;
        let v_meas = measured_speed(v_fc, trust, monitored);
        let (near, launch) = hand_launch_zone(ssm, trust, monitored);
        let (union_t, f_up) = self.predicted_bounds(f, trust, &mut out.reasons);
        let degraded = reasons & DEGRADED_REASONS != 0;
        let horizon = steps as f64 * dt;
        let prune = Prune { active: trust.active, near, launch, union_t, f_up, v_meas, degraded, horizon };
        // Δ of the continuous law: the next evaluation that may command STOP is the detection
        // time away
        self.law.t_next = trust.t_det;
        let ld = self.link_distances(&cur, &prune);
        if self.settings.speed_law == SpeedLaw::Continuous {
            let all_seen = f.valid_joints == crate::wire::ALL_JOINTS_VALID;
            let ctx = self.law_ctx(trust, &prune, (v_fc, monitored, all_seen), (steps, dt, now_ns));
            self.continuous_links(f, &cur, trust, &ctx, &ld, &mut out);
            return out;
        }
        let LinkDistances { d, limb_of, exact, g_t } = ld;
        let mut worst_margin = f64::INFINITY;
        let mut worst_predicted = false;
        out.min_sep = f64::INFINITY;
        let mut reach_needed = f64::INFINITY;
        for l in 0..nl {
            let v_r = if exact[l] { self.speed_toward(l, &cur, limb_of[l]) } else { self.robot.speed_max[l] };
            let v_toward = if monitored && exact[l] { self.measured_toward(f, l, &trust.check) } else { v_meas };
            let v_h = if monitored && exact[l] { v_fc.max(v_toward) } else { v_meas };
            let v_h = launch_speed(launch, d[l], v_h);
            let iso = self.settings.ssm.protective_distance(d[l], v_r, self.robot.t_s, self.robot.s_s[l], v_h);
            // S_h = min(ISO, max(approach, floor)): the forecast may shrink the margin below the
            // ISO rule's only by its approach and the floor; its spread never asks for more than
            // the ISO rule, the fallback. (Without the hand-launch zone this cap let a 2 m/s reach
            // from rest touch a slow link on HDM05: docs/predictive-separation.md.)
            let pred = if trust.active && d[l] > near {
                let s_h = if exact[l] {
                    let slots = (rel_s(f.pose_stamp_ns, now_ns), dt);
                    self.predicted_approach(l, d[l], trust, v_toward, slots, iso.s_h).at(trust.horizon_s)
                } else {
                    // a pruned link: the bound its pruning used
                    (d[l] - (g_t[l] - taper)).max(f_up)
                };
                let t = self.settings.ssm.protective_distance_with_s_h(s_h, v_r, self.robot.t_s, self.robot.s_s[l]);
                (t.s_p < iso.s_p).then_some(t)
            } else {
                None
            };
            let predicted = pred.is_some();
            let t = pred.unwrap_or(iso);
            let margin = d[l] - t.s_p;
            if !(margin >= worst_margin) {
                worst_margin = margin;
                out.s_p = t.s_p;
                worst_predicted = predicted;
            }
            if !(d[l] >= out.min_sep) {
                out.min_sep = d[l];
            }
            if !(margin >= 0.0) {
                out.links |= 1 << l;
                out.limbs |= 1 << limb_of[l];
            }
            reach_needed = reach_needed.min(d[l] - t.s_p - t.v_h * horizon);
        }
        if worst_predicted {
            out.reasons |= reason::PREDICTED_SEPARATION;
        }
        self.separation_level(&mut out, worst_margin, degraded && !(reach_needed > 0.0));
        out
    }

    /// The continuous law's S_p at request 1 for link `l` at separation `g` with the link's
    /// fastest speed (its nominal path-bound speed) and the ISO rule's human speed: an upper
    /// bound of every rule's S_p at request 1 there (pruning).
    fn law_bound_at(&self, l: usize, g: f64, v_meas: f64, launch: bool) -> f64 {
        let ssm = &self.settings.ssm;
        let link = LinkTerms {
            d: g,
            v_h: ssm.human_speed(g, v_meas),
            v_nom: self.robot.v_nom[l].max(self.robot.speed_max[l]),
            s_h_pred: None,
            w: self.robot.w_law[l],
            launch: launch.then(|| self.launch_zone()),
            v_cap: f64::INFINITY,
            reach: None,
        };
        let (t_s, theta) = self.grid.at_one();
        speed_law::protective_at(&self.law, &link, 1.0, t_s, theta).s_p
    }

    /// What the continuous law's link loop takes over from the separation stage: the pruning's
    /// terms, the forecast's speed and floor, the zone, the law's window and the reachable rule.
    fn law_ctx(&self, trust: &Trust, p: &Prune, fc: (f64, bool, bool), at: (usize, f64, u64)) -> LawCtx {
        let ((v_fc, monitored, all_seen), (steps, dt, now_ns)) = (fc, at);
        LawCtx {
            v_fc,
            v_meas: p.v_meas,
            monitored,
            f_up: p.f_up,
            launch: p.launch.is_some(),
            zone: p.launch.map(|_| self.launch_zone()),
            window: self.law.longest_window_s(&self.model),
            // a joint not observed has no measured speed: the reach only with every joint seen
            reach: self.reach_model(trust, p.degraded || !all_seen),
            degraded: p.degraded,
            horizon: p.horizon,
            steps,
            dt,
            now_ns,
        }
    }

    /// The reachable rule's human model ([`speed_law::Reach`]) for this evaluation: with
    /// `ssm.reachable` on, the surprise monitor warm (its measured speeds come from real frame
    /// intervals), every joint observed and no input degraded; `None` (the speed rule) otherwise.
    fn reach_model(&self, trust: &Trust, degraded: bool) -> Option<Reach> {
        let ssm = &self.settings.ssm;
        (ssm.reachable && trust.check.warm && !degraded).then(|| Reach {
            u0: trust.check.max_speed() + ssm.speed_error_mps,
            accel: ssm.reach_accel_mps2,
            v_min: ssm.human_speed_near_mps,
        })
    }

    /// The hand-launch zone of the continuous law ([`speed_law::Launch`]).
    fn launch_zone(&self) -> Launch {
        let ssm = &self.settings.ssm;
        Launch { v_hand: ssm.human_speed_near_mps, near_m: ssm.near_distance_m }
    }

    /// The continuous law's link loop: per link the largest admissible request
    /// ([`speed_law::largest_scale`]), the request the smallest over the links; STOP where a
    /// link admits none. The level: STOP, SLOW below request 1, CLEAR at 1; the anticipation
    /// (if on) may lower the request further.
    fn continuous_links(
        &mut self,
        f: &Forecast,
        cur: &HumanShapes,
        trust: &Trust,
        ctx: &LawCtx,
        ld: &LinkDistances,
        out: &mut Separation,
    ) {
        // by the time a STOP of the next evaluation is in force the robot is no faster than its
        // published motion there
        let until = rel_s(ctx.now_ns, self.robot.stamp_ns) + self.settings.ssm.reaction_time_s + trust.t_det;
        self.published_caps(until);
        let mut scale: f64 = 1.0;
        let mut limiting = f64::INFINITY;
        let mut worst_margin = f64::INFINITY;
        let mut worst_predicted = false;
        let mut reach_needed = f64::INFINITY;
        out.min_sep = f64::INFINITY;
        for l in 0..self.model.n_links() {
            let (d, limb) = (ld.d[l], ld.limb_of[l]);
            let (s_l, at, reach) = self.law_link(l, f, cur, trust, ctx, ld);
            let margin = d - at.s_p;
            // the reported S_p: the link that limits the request (ties: the smallest margin)
            if s_l < limiting || (s_l == limiting && !(margin >= worst_margin)) {
                limiting = s_l;
                worst_margin = margin;
                out.s_p = at.s_p;
                worst_predicted = at.predicted;
            }
            scale = scale.min(s_l);
            if !(d >= out.min_sep) {
                out.min_sep = d;
            }
            if !(s_l > 0.0) {
                out.links |= 1 << l;
                out.limbs |= 1 << limb;
            }
            reach_needed = reach_needed.min(reach);
        }
        if worst_predicted {
            out.reasons |= reason::PREDICTED_SEPARATION;
        }
        self.law_level(f, ctx, ld, scale, !(reach_needed > 0.0), out);
    }

    /// One link of the continuous law: its request (0 = none admissible), its S_p there, and its
    /// margin at request 1 beyond the person's reach over the horizon (the degraded check).
    fn law_link(
        &mut self,
        l: usize,
        f: &Forecast,
        cur: &HumanShapes,
        trust: &Trust,
        ctx: &LawCtx,
        ld: &LinkDistances,
    ) -> (f64, speed_law::Protective, f64) {
        let rb = self.law;
        let ssm = &self.settings.ssm;
        let (d, exact, limb) = (ld.d[l], ld.exact[l], ld.limb_of[l]);
        let v_now = if exact { self.speed_toward(l, cur, limb) } else { self.robot.speed_max[l] };
        let v_toward = if ctx.monitored && exact { self.measured_toward(f, l, &trust.check) } else { ctx.v_meas };
        let v_h = if ctx.monitored && exact { ctx.v_fc.max(v_toward) } else { ctx.v_meas };
        let v_h = ssm.human_speed(d, v_h);
        let cap = v_h.max(ssm.human_speed_near_mps) * trust.horizon_s;
        let predicted = trust.active && d > ssm.near_distance_m;
        let (launch, window) = (ctx.zone, ctx.window);
        let v_nom = self.nominal_toward(l, v_now, exact, cur, limb, window);
        self.law_v_nom[l] = v_nom;
        let s_h_pred = match (predicted, exact) {
            (false, _) => None,
            (true, true) => {
                let ahead = rel_s(f.pose_stamp_ns, ctx.now_ns);
                Some(self.predicted_approach(l, d, trust, v_toward, (ahead, ctx.dt), cap))
            }
            (true, false) => Some(PredictedSh::flat((d - (ld.g_t[l] - self.settings.taper_tol_m)).max(ctx.f_up))),
        };
        let link =
            LinkTerms { d, v_h, v_nom, s_h_pred, w: self.robot.w_law[l], launch, v_cap: self.law_v_cap[l], reach: ctx.reach };
        let s_l = speed_law::largest_scale(&self.model, &self.grid, &rb, &link);
        let at = speed_law::protective(&self.model, &rb, &link, s_l.unwrap_or(speed_law::MIN_SCALE));
        let one = speed_law::protective(&self.model, &rb, &link, 1.0);
        (s_l.unwrap_or(0.0), at, d - one.s_p - v_h * ctx.horizon)
    }

    /// The continuous law's level from the links' smallest request: STOP where a link admits
    /// none, SLOW below 1; then the anticipation (if on) and the degraded forecast's SLOW.
    fn law_level(
        &mut self,
        f: &Forecast,
        ctx: &LawCtx,
        ld: &LinkDistances,
        scale: f64,
        degraded_reach: bool,
        out: &mut Separation,
    ) {
        if out.links != 0 {
            out.reasons |= reason::SEPARATION_BELOW_PROTECTIVE;
            out.level = Level::Stop;
            out.scale = 0.0;
            self.law_request = Some(0.0);
            return;
        }
        if scale < 1.0 {
            out.reasons |= reason::MARGIN_SMALL;
            out.level = Level::Slow;
            out.scale = scale;
        }
        self.law_request = Some(out.scale);
        if self.settings.anticipate {
            let s_ant = self.anticipation(f, ctx, ld);
            if s_ant < out.scale {
                out.reasons |= reason::ANTICIPATED;
                out.level = Level::Slow;
                out.scale = s_ant;
            }
        }
        if ctx.degraded && degraded_reach {
            out.level = out.level.max(Level::Slow);
            out.scale = out.scale.min(self.settings.degraded_speed_scale);
        }
    }

    /// Link `l`'s speed toward the person at request 1, m/s: the current directional speed
    /// `v_now` ÷ the current scale (the current fraction ÷ F, at most the true scale while F
    /// is the published motion's fastest), at most the link's nominal path-bound speed; that
    /// bound itself near standstill (no direction known) and for a link not evaluated exactly.
    /// A link moving away counts 0 only while its published motion over the law's longest
    /// window does not bring it closer to the person's closest point
    /// ([`HazardEngine::approaches_along_plan`]).
    fn nominal_toward(&mut self, l: usize, v_now: f64, exact: bool, cur: &HumanShapes, limb: usize, window: f64) -> f64 {
        let r = &self.robot;
        let v_max = r.v_nom[l].max(r.speed_max[l]);
        let r_now = if r.f_nom > 0.0 { r.f_now / r.f_nom } else { 0.0 };
        if !exact || !(r_now > 0.05) || v_now.is_nan() {
            return v_max;
        }
        if v_now > 0.0 {
            return v_max.min(v_now / r_now.min(1.0));
        }
        if self.approaches_along_plan(l, cur, limb, window) { v_max } else { 0.0 }
    }

    /// Does link `l` come closer to the closest point of limb `limb` anywhere along the
    /// published motion within `window` s? Eight waypoints are checked, each against the
    /// current distance less half the path bound to its neighbouring sample (the motion between
    /// samples).
    fn approaches_along_plan(&mut self, l: usize, cur: &HumanShapes, limb: usize, window: f64) -> bool {
        let Some(cone) = cur.cones.get(limb).copied() else { return true };
        let cap = self.robot.caps_now[l];
        let (sh, _) = geom::closest_params_segment_segment(&cone.a, &cone.b, &cap.a, &cap.b);
        let h = geom::lerp(cone.a, cone.b, sh);
        let d0 = geom::dist3(&h, &geom::closest_point_segment(&h, &cap.a, &cap.b));
        let mut prev = 0;
        for k in 1..=8 {
            let t = window * k as f64 / 8.0;
            let mut w = self.wp_floor(t);
            if self.robot.wp_t[w] < t && w + 1 < self.robot.n_wp {
                w += 1;
            }
            let c = self.wp_caps(w)[l];
            let slack = 0.5 * (self.robot.cum[w][l] - self.robot.cum[prev][l]);
            let dw = geom::dist3(&h, &geom::closest_point_segment(&h, &c.a, &c.b));
            if !(dw - slack >= d0) {
                return true;
            }
            prev = w;
        }
        false
    }

    /// The anticipation ([`HazardSettings::anticipate`]): the largest request now from which
    /// the robot, slowing at its weakest deceleration from T_r on, reaches by every forecast
    /// slot the speed the steady-state law allows at the separation the forecast's central
    /// path gives there (`s ≤ s_ss(d_k) + a·(t_k − T_r)/F`); 1 without a forecast. Only ever lowers the
    /// request: the caller takes the minimum with the safety term's. Per link, `d_k` is the
    /// current separation less the largest approach of a joint's central forecast toward the
    /// link's axis; the link stays where it is (its own motion is the law's S_r and S_s).
    fn anticipation(&self, f: &Forecast, ctx: &LawCtx, ld: &LinkDistances) -> f64 {
        let (steps, dt, now_ns, v_meas, launch) = (ctx.steps, ctx.dt, ctx.now_ns, ctx.v_meas, ctx.launch);
        if steps == 0 || !(dt > 0.0) {
            return 1.0;
        }
        let rb = self.law;
        let ssm = &self.settings.ssm;
        let stride = ((0.1 / dt).ceil() as usize).max(1);
        let t0 = rel_s(f.pose_stamp_ns, self.robot.stamp_ns) - rel_s(now_ns, self.robot.stamp_ns);
        let zone = ssm.near_distance_m.max(ssm.human_speed_near_mps * (ctx.window + dt));
        let mut best: f64 = 1.0;
        for l in 0..self.model.n_links() {
            let cap = self.robot.caps_now[l];
            let link = LinkTerms {
                d: 0.0,
                v_h: 0.0,
                v_nom: self.law_v_nom[l],
                s_h_pred: None,
                w: self.robot.w_law[l],
                launch: None,
                v_cap: f64::INFINITY,
                reach: None,
            };
            let curve = SteadyCurve::new(&self.model, &self.grid, &rb, &link);
            let mut d_now = [0.0; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                d_now[j] = geom::dist3(&f.current[j], &geom::closest_point_segment(&f.current[j], &cap.a, &cap.b));
            }
            let mut k = stride;
            while k <= steps {
                let p = &f.positions[k - 1];
                let mut approach = f64::NEG_INFINITY;
                for j in 0..NUM_JOINTS {
                    let dj = geom::dist3(&p[j], &geom::closest_point_segment(&p[j], &cap.a, &cap.b));
                    approach = approach.max(d_now[j] - dj);
                }
                let d_k = ld.d[l] - approach;
                let mut v_h = ssm.human_speed(d_k, v_meas);
                if launch && !(d_k > zone) {
                    v_h = v_h.max(ssm.human_speed_near_mps);
                }
                let t_k = t0 + k as f64 * dt;
                let lead = (t_k - rb.t_r).max(0.0) * rb.decel / rb.f_nom.max(1e-9);
                let s_ss = curve.scale_at(d_k, v_h);
                // a slot where the law will stop the robot anyway is not anticipated: slowing
                // early cannot avoid that stop, only lengthen it
                if !(s_ss > 0.0) && !s_ss.is_nan() {
                    k += stride;
                    continue;
                }
                let s_k = s_ss + lead;
                best = best.min(if s_k.is_nan() { 0.0 } else { s_k });
                k += stride;
            }
        }
        best.clamp(0.0, 1.0)
    }

    /// The level of the separation check: STOP when a link is inside its S_p, SLOW on the
    /// margin ramp below `slow_margin_m`, and SLOW at the degraded scale when `degraded_reach`
    /// (a degraded forecast and a person who could reach the robot within the horizon).
    fn separation_level(&self, out: &mut Separation, worst_margin: f64, degraded_reach: bool) {
        let slow_margin = self.settings.slow_margin_m;
        if out.links != 0 {
            out.reasons |= reason::SEPARATION_BELOW_PROTECTIVE;
            out.level = Level::Stop;
        } else if worst_margin < slow_margin {
            out.reasons |= reason::MARGIN_SMALL;
            out.level = Level::Slow;
            let x = (worst_margin / slow_margin.max(1e-9)).clamp(0.0, 1.0);
            out.scale = out.scale.min(self.ramp(x));
        }
        if degraded_reach {
            out.level = out.level.max(Level::Slow);
            out.scale = out.scale.min(self.settings.degraded_speed_scale);
        }
    }

    /// While the predicted rule is in force: the union box of the slots within T and the floor
    /// at the largest measured joint speed over T (`v·T + ½ a_max T²`); zeros otherwise.
    fn predicted_bounds(&mut self, f: &Forecast, trust: &Trust, reasons: &mut u32) -> (Aabb, f64) {
        let mut union_t = Aabb::EMPTY;
        if !trust.active {
            return (union_t, 0.0);
        }
        *reasons |= self.shapes.extend(f, &self.settings.shapes, trust.slots + 1);
        for s in self.shapes.slots().iter().take(trust.slots + 1) {
            union_t.grow(&s.aabb);
        }
        let t = trust.horizon_s;
        let rest = 0.5 * self.settings.ssm.max_human_accel_mps2 * t * t;
        (union_t, trust.check.max_speed() * t + rest)
    }

    /// Per link: the current separation, exact where it can change the decision or the reported
    /// minimum, else the box gap (a lower bound).
    fn link_distances(&mut self, cur: &HumanShapes, p: &Prune) -> LinkDistances {
        // Link-level branch and bound. The box gap g ≤ d and the link's largest end-point
        // speed ≥ its speed toward the person give S_p(g) ≥ S_p(d) for the ISO rule; for the
        // predicted rule the margin d − S_p ≥ min(g_T − taper, g − F_up) − rest (g_T: gap of
        // the union box of the slots within T, F_up: the floor at the largest joint speed).
        // A link whose margin bound is ≥ slow_margin (and, with a degraded forecast, beyond
        // reach over the horizon) cannot change the decision: its exact distance is computed
        // only if it could be the minimum separation reported.
        let nl = self.model.n_links();
        let taper = self.settings.taper_tol_m;
        let caps_now = self.robot.caps_now;
        let ssm = &self.settings.ssm;
        let slow_margin = self.settings.slow_margin_m;
        let (near, union_t, f_up, v_meas, degraded, horizon) = (p.near, p.union_t, p.f_up, p.v_meas, p.degraded, p.horizon);
        let law = self.settings.speed_law == SpeedLaw::Continuous;
        let mut d = [f64::INFINITY; MAX_LINKS];
        let mut limb_of = [0usize; MAX_LINKS];
        let mut exact = [false; MAX_LINKS];
        let mut g_t = [f64::INFINITY; MAX_LINKS];
        let mut min_exact = f64::INFINITY;
        for l in 0..nl {
            let lb = Aabb::of_capsule(&caps_now[l]);
            let g = cur.aabb.gap(&lb);
            let t = ssm.protective_distance(
                g,
                self.robot.speed_max[l],
                self.robot.t_s,
                self.robot.s_s[l],
                launch_speed(p.launch, g, v_meas),
            );
            let needed = if law {
                // the ISO rule's S_p at request 1 with the link's fastest speed bounds every
                // rule's S_p there (the forecast's S_h only lowers it): a link that admits
                // request 1 at its box gap cannot limit the request
                if p.active {
                    g_t[l] = union_t.gap(&lb);
                }
                let bound = self.law_bound_at(l, g, v_meas, p.launch.is_some());
                !(g - bound >= 0.0)
                    || (degraded
                        && !(g - bound - launch_speed(p.launch, g, v_meas).max(ssm.human_speed(g, v_meas)) * horizon > 0.0))
            } else if p.active && g > near {
                g_t[l] = union_t.gap(&lb);
                let rest = t.s_p - t.s_h;
                !((g_t[l] - taper).min(g - f_up) - rest >= slow_margin)
            } else {
                !(g > 0.0 && g - t.s_p >= slow_margin) || (degraded && !(g - t.s_p - t.v_h * horizon > 0.0))
            };
            // g > 0: the boxes are apart, so the signed distance is ≥ g (an overlap of the
            // boxes says nothing about penetration depth).
            d[l] = g;
            if needed {
                let (dl, b) = collision::min_distance_link(cur, &caps_now[l], taper);
                d[l] = dl;
                limb_of[l] = b;
                exact[l] = true;
                min_exact = min_exact.min(dl);
            }
        }
        // The reported minimum: refine the remaining links in order of their gaps while a
        // gap is below the smallest exact distance so far.
        loop {
            let mut next = None;
            let mut gmin = min_exact;
            for l in 0..nl {
                if !exact[l] && d[l] < gmin {
                    gmin = d[l];
                    next = Some(l);
                }
            }
            let Some(l) = next else { break };
            let (dl, b) = collision::min_distance_link(cur, &caps_now[l], taper);
            d[l] = dl;
            limb_of[l] = b;
            exact[l] = true;
            min_exact = min_exact.min(dl);
        }
        self.per_link_d = d;
        LinkDistances { d, limb_of, exact, g_t }
    }

    /// S_h of the predicted rule for link `l` at current separation `d`, as a function of the
    /// window until the robot stands still ([`PredictedSh`]): the largest approach of the
    /// forecast's shapes toward the link's current capsule among the slots the window reaches
    /// (plus the taper tolerance of the lower-bound distances), never less than the kinematic
    /// floor (each joint's measured speed toward the link, `v_toward`, over the window + ½ a_max
    /// t²). `(ahead_s, dt)`: the first predicted slot's start, s from now (the pose's age, ≤ 0),
    /// and the slots' spacing. A slot is measured exactly only when its box could bring it
    /// closer than both the floor at its start and the closest slot so far; once the approach
    /// reaches `s_h_iso` (the ISO rule's S_h over the longest window, the most it can ask) the
    /// later slots cannot matter and the search stops.
    fn predicted_approach(
        &mut self,
        l: usize,
        d: f64,
        trust: &Trust,
        v_toward: f64,
        (ahead_s, dt): (f64, f64),
        s_h_iso: f64,
    ) -> PredictedSh {
        if d.is_nan() {
            // fail safe: no separation, no relaxation
            return PredictedSh::flat(f64::INFINITY);
        }
        let a = self.settings.ssm.max_human_accel_mps2;
        let mut sh = PredictedSh::floor(v_toward, a);
        let cap = self.robot.caps_now[l];
        let taper = self.settings.taper_tol_m;
        let lb = Aabb::of_capsule(&cap);
        let mut closest = f64::INFINITY;
        for (k, s) in self.shapes.slots().iter().enumerate().take(trust.slots + 1).skip(1) {
            let start = ahead_s + (k - 1) as f64 * dt;
            let t = start.max(0.0);
            let floor = v_toward * t + 0.5 * a * t * t;
            let gap = s.aabb.gap(&lb);
            if !(gap < closest && gap < d - floor + taper) {
                continue;
            }
            let (dk, _) = collision::min_distance_link(s, &cap, taper);
            self.counters.exact_queries += 1;
            if !(dk >= closest) {
                closest = dk;
                sh.push(start, d - dk + taper);
            }
            if !(d - closest + taper < s_h_iso) {
                break;
            }
        }
        sh
    }

    /// Contact stage: the earliest slot whose shapes come within `clearance_m` of the robot's
    /// volume for its interval (or of the stopping volume, for slots within T_r + T_s), and the
    /// time to it. `None` when no contact is predicted or the search is off.
    fn contact_stage(&mut self, f: &Forecast, steps: usize, dt: f64, now_ns: u64, reasons: &mut u32) -> Option<(f64, SlotHit)> {
        let nl = self.model.n_links();
        let s_clear = self.settings.clearance_m;
        let taper = self.settings.taper_tol_m;
        let window = self.settings.ssm.reaction_time_s + self.robot.t_s;
        let stamp = self.robot.stamp_ns;
        let t0 = rel_s(f.pose_stamp_ns, stamp);
        let now_rel = rel_s(now_ns, stamp);
        let n_slots = steps + 1;
        let t_last = t0 + steps as f64 * dt;
        let stop_until = now_rel + window;
        // Stopping volume.
        let use_stop = self.settings.use_stopping_volume;
        for l in 0..nl {
            let c = self.robot.caps_now[l];
            let sc = Capsule { a: c.a, b: c.b, r: c.r + self.robot.stop_inflate[l] + self.settings.ssm.robot_uncertainty_m };
            self.stop_caps[l] = sc;
            self.stop_boxes[l] = Aabb::of_capsule(&sc);
        }
        if !self.settings.predicted_contact {
            self.n_slots = 0;
            return None;
        }
        // Whole-horizon broad phase (`horizon_can_touch`).
        let (human_box, can_touch) = self.horizon_can_touch(f, steps, dt, t_last, now_rel);
        // The slots' shapes are built as the search reaches them (it stops at the first
        // contact). A non-finite or negative forecast anywhere in the horizon makes the
        // bound infinite: then every slot is built now, so the failure is reported
        // whether or not an earlier slot touches.
        let n_slots = if can_touch {
            if human_box == Aabb::EVERYTHING {
                *reasons |= self.shapes.extend(f, &self.settings.shapes, usize::MAX);
            }
            n_slots
        } else {
            0
        };
        let mut first: Option<(usize, SlotHit)> = None;
        let mut filled = 0;
        let mut slot_caps = [Capsule::default(); MAX_LINKS];
        let mut slot_boxes = [Aabb::EMPTY; MAX_LINKS];
        for k in 0..n_slots {
            let (ra, rb) = slot_interval(k, t0, dt, steps, now_rel);
            self.slot_volume(ra, rb, &mut slot_caps, &mut slot_boxes);
            if let (Some(dst), Some(bx), Some(t)) =
                (self.slot_caps.get_mut(k), self.slot_boxes.get_mut(k), self.slot_t0_ns.get_mut(k))
            {
                *dst = slot_caps;
                *bx = slot_boxes;
                *t = ra;
                filled = k + 1;
            }
            if first.is_some() {
                break;
            }
            *reasons |= self.shapes.extend(f, &self.settings.shapes, k + 1);
            let Some(h) = self.shapes.slots().get(k) else { break };
            let mut hit = collision::check_slot(h, &slot_caps, &slot_boxes, nl, s_clear, taper);
            if use_stop && ra <= stop_until {
                let hs = collision::check_slot(h, &self.stop_caps, &self.stop_boxes, nl, s_clear, taper);
                hit.contact |= hs.contact;
                hit.limbs |= hs.limbs;
                hit.joints |= hs.joints;
                hit.links |= hs.links;
                hit.exact_queries += hs.exact_queries;
            }
            self.counters.exact_queries += hit.exact_queries as u64;
            if hit.contact {
                first = Some((k, hit));
            }
        }
        self.n_slots = filled;
        first.map(|(k, hit)| {
            let tk = t0 + k as f64 * dt;
            let ra = if k == 0 { t0 } else { tk - 0.5 * dt };
            ((ra - now_rel).max(0.0), hit)
        })
    }

    /// The fastest measured speed of any joint toward link `l`'s current capsule (each joint
    /// toward its closest point on the link's axis), m/s; +inf for a non-finite pose.
    fn measured_toward(&self, f: &Forecast, l: usize, check: &crate::surprise::Check) -> f64 {
        let cap = self.robot.caps_now[l];
        let mut v: f64 = 0.0;
        for j in 0..NUM_JOINTS {
            let p = &f.current[j];
            let target = geom::closest_point_segment(p, &cap.a, &cap.b);
            v = v.max(check.velocity_toward(j, p, &target));
        }
        v
    }

    /// Whole-horizon broad phase of the contact search: every slot volume lies in the current
    /// capsule grown by the path bound to the horizon's end (and the stopping volume in its own
    /// growth). Returns the horizon's human box and whether any grown capsule meets it.
    fn horizon_can_touch(&mut self, f: &Forecast, steps: usize, dt: f64, t_last: f64, now_rel: f64) -> (Aabb, bool) {
        let nl = self.model.n_links();
        let s_clear = self.settings.clearance_m;
        let use_stop = self.settings.use_stopping_volume;
        let human_box = if steps > 0 { self.shapes.horizon_bound(f, &self.settings.shapes) } else { *self.shapes.horizon_aabb() };
        let end = (t_last + 0.5 * dt).max(now_rel).max(0.0);
        let j_end = self.wp_floor(end);
        let j_end = if self.robot.wp_t[j_end] < end && j_end + 1 < self.robot.n_wp { j_end + 1 } else { j_end };
        let last_t = self.robot.wp_t[self.robot.n_wp.saturating_sub(1)];
        let beyond = if !self.robot.stopped { (end - last_t).max(0.0) } else { 0.0 };
        for l in 0..nl {
            let c = self.robot.caps_now[l];
            let grow = (self.robot.cum[j_end][l] + beyond * self.robot.beyond_rate[l]).max(if use_stop {
                self.robot.stop_inflate[l]
            } else {
                0.0
            });
            let hc = Capsule { a: c.a, b: c.b, r: c.r + grow + self.settings.ssm.robot_uncertainty_m };
            if !human_box.separated(&Aabb::of_capsule(&hc), s_clear) {
                return (human_box, true);
            }
        }
        (human_box, false)
    }

    /// Speed scale on the SLOW ramp for urgency `x` ∈ [0, 1] (0 = most urgent).
    #[inline]
    fn ramp(&self, x: f64) -> f64 {
        let s = &self.settings;
        s.slow_scale_min + (s.slow_scale_max - s.slow_scale_min) * x
    }

    /// Robot link `l`'s speed toward the person's closest limb, m/s (max over the link's end
    /// points; rigid-body velocity is affine along the segment).
    fn speed_toward(&self, l: usize, cur: &HumanShapes, limb: usize) -> f64 {
        let r = &self.robot;
        let (Some(cap), Some(vel)) = (r.caps_now.get(l), r.vel.get(l)) else { return f64::INFINITY };
        let Some(cone) = cur.cones.get(limb) else { return f64::INFINITY };
        let (s, t) = geom::closest_params_segment_segment(&cone.a, &cone.b, &cap.a, &cap.b);
        let h = geom::lerp(cone.a, cone.b, s);
        let p = geom::lerp(cap.a, cap.b, t);
        let dir = geom::sub(h, p);
        let dn = geom::norm3(&dir);
        if !(dn > 1e-9) {
            return r.speed_max[l];
        }
        let mut best: f64 = 0.0;
        for v in vel {
            let sp = geom::dot(*v, dir) / dn;
            if !(sp <= best) {
                best = sp;
            }
        }
        best
    }

    /// Decision: applies the input-flag table and hysteresis to a [`Verdict`] and writes the
    /// output fields this stage owns.
    fn decide(&mut self, v: Verdict, unknown: bool, now_ns: u64, out: &mut HazardFlags) {
        let Verdict { level: mut raw, mut scale, mut reasons, joints, limbs, links, .. } = v;
        if reasons & STOP_REASONS != 0 || unknown {
            raw = Level::Stop;
        }
        if reasons & reason::GEOMETRY_FAILURE != 0 {
            self.counters.geometry_failures += 1;
        }
        if raw == Level::Stop {
            scale = 0.0;
            self.last_stop_ns = Some(now_ns);
            self.last_slow_ns = Some(now_ns);
        } else if raw == Level::Slow {
            self.last_slow_ns = Some(now_ns);
            self.held_scale = self.held_scale.min(scale);
        }
        let s = &self.settings;
        let within = |last: Option<u64>, hold_s: f64| match last {
            None => false,
            Some(t) => now_ns < t || rel_s(now_ns, t) < hold_s,
        };
        let mut level = raw;
        // The continuous law has no hold times: its request is the largest safe one at every
        // frame, and rising again is the robot's resume bound's business.
        let holds = s.speed_law == SpeedLaw::Ramp;
        if !holds {
            self.held_scale = 1.0;
        } else if raw < Level::Stop && within(self.last_stop_ns, s.stop_release_s) {
            level = Level::Stop;
            scale = 0.0;
            reasons |= reason::HYSTERESIS_HOLD;
        } else if raw < Level::Slow
            && (within(self.last_slow_ns, s.slow_release_s) || within(self.last_stop_ns, s.stop_release_s + s.slow_release_s))
        {
            level = Level::Slow;
            scale =
                if within(self.last_stop_ns, s.stop_release_s + s.slow_release_s) { s.slow_scale_min } else { self.held_scale };
            reasons |= reason::HYSTERESIS_HOLD;
        } else if level == Level::Slow {
            scale = scale.min(self.held_scale);
        }
        if level == Level::Clear {
            self.held_scale = 1.0;
            scale = 1.0;
        }
        match level {
            Level::Stop => self.counters.stops += 1,
            Level::Slow => self.counters.slows += 1,
            Level::Clear => {}
        }
        out.level = level as u32;
        out.reasons = reasons;
        out.joints = joints;
        out.limbs = limbs;
        out.links = links;
        out.min_separation_m = if v.min_separation_m.is_nan() { 0.0 } else { v.min_separation_m as f32 };
        out.protective_distance_m = v.protective_distance_m as f32;
        out.time_to_contact_s = v.time_to_contact_s as f32;
        out.speed_scale = scale.clamp(0.0, 1.0) as f32;
        let answered = match level {
            Level::Clear => 1.0,
            Level::Slow => out.speed_scale as f64,
            Level::Stop => 0.0,
        };
        self.record_answer(now_ns, answered);
    }
}

/// The decision of one evaluation before hysteresis (the decision stage's input).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// Level from the checks (before the input-flag table and hysteresis).
    pub level: Level,
    /// Speed scale from the checks.
    pub scale: f64,
    /// Reason bits so far.
    pub reasons: u32,
    /// Joints involved.
    pub joints: u32,
    /// Limbs involved.
    pub limbs: u32,
    /// Robot links involved.
    pub links: u32,
    /// Current minimum separation, m.
    pub min_separation_m: f64,
    /// S_p used (the link with the smallest margin), m.
    pub protective_distance_m: f64,
    /// Earliest predicted contact, s (+inf = none).
    pub time_to_contact_s: f64,
}

impl Verdict {
    /// The verdict before any check: level CLEAR, separation 0, S_p infinite, time to contact
    /// 0 — what is reported when the geometry cannot be evaluated (the robot-state reason bits
    /// then make it STOP).
    fn unevaluated(reasons: u32) -> Verdict {
        Verdict {
            level: Level::Clear,
            scale: 1.0,
            reasons,
            joints: 0,
            limbs: 0,
            links: 0,
            min_separation_m: 0.0,
            protective_distance_m: f64::INFINITY,
            time_to_contact_s: 0.0,
        }
    }
}

/// What the separation stage found.
#[derive(Debug, Clone, Copy)]
struct Separation {
    level: Level,
    scale: f64,
    reasons: u32,
    links: u32,
    limbs: u32,
    min_sep: f64,
    s_p: f64,
}

impl Separation {
    /// Nothing found yet: CLEAR at full speed, no link, S_p unbounded.
    fn clear() -> Self {
        Separation { level: Level::Clear, scale: 1.0, reasons: 0, links: 0, limbs: 0, min_sep: 0.0, s_p: f64::INFINITY }
    }
}

/// Copies a validated robot state's current joints and its plan (waypoints after now, at most
/// `WPS`) into the cache; false when a waypoint is outside the joint limits.
fn ingest_plan(
    m: &RobotModel,
    s: &HazardSettings,
    r: &mut RobotCache,
    st: &RobotState,
    q: &[f64; MAX_JOINTS],
    qd: &[f64; MAX_JOINTS],
) -> bool {
    let n = m.dof();
    let n_plan = st.n_plan as usize;
    r.stamp_ns = st.stamp_ns;
    r.stopped = st.status & robot_status::STOPPED != 0;
    r.plan_dt_s = st.plan_dt_ns as f64 * 1e-9;
    r.qd = *qd;
    r.wp_t[0] = 0.0;
    r.wp_q[0] = *q;
    let mut n_wp = 1;
    for i in 0..n_plan {
        let t = rel_s(st.plan_start_ns, st.stamp_ns) + i as f64 * r.plan_dt_s;
        let mut w = [0.0; MAX_JOINTS];
        for j in 0..n {
            w[j] = st.plan[i][j] as f64;
        }
        if !m.within_limits(&w[..n], s.limit_tol_rad) {
            return false;
        }
        if t <= 1e-9 {
            continue; // at or before the current state: q supersedes it
        }
        if n_wp >= WPS {
            break;
        }
        r.wp_t[n_wp] = t;
        r.wp_q[n_wp] = w;
        n_wp += 1;
    }
    r.n_wp = n_wp;
    true
}

/// The plan's cumulative path-length bounds per link, the current capsules and the growth rate
/// past the plan's end.
fn path_bounds(m: &RobotModel, r: &mut RobotCache, q: &[f64; MAX_JOINTS]) {
    let n = m.dof();
    let n_wp = r.n_wp;
    // Cumulative path-length bounds per link.
    let nl = m.n_links();
    r.cum[0] = [0.0; MAX_LINKS];
    for w in 1..n_wp {
        let mut dq = [0.0; MAX_JOINTS];
        for j in 0..n {
            dq[j] = (r.wp_q[w][j] - r.wp_q[w - 1][j]).abs();
        }
        let mut c = r.cum[w - 1];
        for (l, cl) in c.iter_mut().enumerate().take(nl) {
            *cl += m.path_bound(l, &dq);
        }
        r.cum[w] = c;
    }
    for ok in r.caps_ok.iter_mut().take(n_wp) {
        *ok = false;
    }
    // Current geometry, caps at wp 0.
    m.frames_into(q, &mut r.frames_now);
    m.capsules_from_frames(&r.frames_now, &mut r.caps_now);
    r.caps[0] = r.caps_now;
    r.caps_ok[0] = true;
    // Growth rate past the plan's end.
    let mut vmax = [0.0; MAX_JOINTS];
    for j in 0..n {
        vmax[j] = m.joints[j].max_velocity;
    }
    for l in 0..nl {
        r.beyond_rate[l] = m.path_bound(l, &vmax);
    }
    nominal_motion(m, r);
}

/// The continuous law's request 1 from the published motion (the fastest the robot may run):
/// the largest speed fraction F, each joint's own largest fraction (its share of F is set with
/// the current speed in [`stopping_data`]), and each link's largest path-bound speed. Without
/// a plan the robot may move at its limits (F = 1).
fn nominal_motion(m: &RobotModel, r: &mut RobotCache) {
    let n = m.dof();
    let (mut fj, mut v, segments) = fastest_segments(m, r, f64::INFINITY, 1e-3);
    if segments == 0 && !r.stopped {
        fj = [1.0; MAX_JOINTS];
        v = r.beyond_rate;
    }
    r.share = fj;
    r.v_nom = v;
    r.f_nom = fj.iter().take(n).fold(0.0, |a: f64, b| a.max(*b));
}

/// Over the published segments that start before `until` (s after the robot stamp) and last
/// longer than `min_dt`: each joint's fastest fraction of its velocity limit, each link's fastest
/// path-bound speed (m/s), and how many segments counted.
fn fastest_segments(m: &RobotModel, r: &RobotCache, until: f64, min_dt: f64) -> ([f64; MAX_JOINTS], [f64; MAX_LINKS], usize) {
    let mut fj = [0.0; MAX_JOINTS];
    let mut v = [0.0; MAX_LINKS];
    let mut segments = 0;
    for w in 1..r.n_wp {
        if !(r.wp_t[w - 1] < until) {
            break;
        }
        let dt = r.wp_t[w] - r.wp_t[w - 1];
        if !(dt > min_dt) {
            continue;
        }
        segments += 1;
        for j in 0..m.dof() {
            fj[j] = f64::max(fj[j], (r.wp_q[w][j] - r.wp_q[w - 1][j]).abs() / dt / m.joints[j].max_velocity);
        }
        for l in 0..m.n_links() {
            v[l] = f64::max(v[l], (r.cum[w][l] - r.cum[w - 1][l]) / dt);
        }
    }
    (fj, v, segments)
}

/// Stopping data at the current speed: time, per-joint travel, each link's stopping-volume
/// inflation and stopping distance S_s, and its end points' velocities.
fn stopping_data(m: &RobotModel, s: &HazardSettings, r: &mut RobotCache, qd: &[f64; MAX_JOINTS]) {
    let n = m.dof();
    let nl = m.n_links();
    // Stopping data: time, per-joint travel e_j, tightened distance bounds.
    let f = m.speed_fraction(&qd[..n]);
    let mut theta = [0.0; MAX_JOINTS];
    let t_table = m.stopping_at(f, &mut theta);
    let t_s = s.ssm.stopping_time_s.unwrap_or(t_table);
    r.t_s = t_s;
    let e_law = law_travel(m, s, r, qd, f);
    let mut e = [0.0; MAX_JOINTS];
    let mut th = [0.0; MAX_JOINTS];
    for j in 0..n {
        let fj = qd[j].abs() / m.joints[j].max_velocity;
        let share = if f > 0.0 { (fj / f).min(1.0) } else { 0.0 };
        th[j] = theta[j] * share;
        e[j] = qd[j].abs() * s.ssm.reaction_time_s + th[j];
    }
    for (l, link) in m.links.iter().enumerate().take(nl) {
        let fr = &r.frames_now[link.frame.min(MAX_JOINTS)];
        let p0 = fr.apply(&link.p0);
        let p1 = fr.apply(&link.p1);
        let mut infl = 0.0;
        let mut ss = 0.0;
        for j in 0..link.frame.min(n) {
            let o = r.frames_now[j].t;
            let o = [o.x, o.y, o.z];
            let d0 = geom::dist3(&p0, &o);
            let d1 = geom::dist3(&p1, &o);
            let later: f64 = (j + 1..link.frame.min(n)).map(|i| e[i] * m.rho(l, i)).sum();
            let rt = m.rho(l, j).min(d0.max(d1) + later);
            infl += e[j] * rt;
            ss += th[j] * rt;
            let later_law: f64 = (j + 1..link.frame.min(n)).map(|i| e_law[i] * m.rho(l, i)).sum();
            r.w_law[l][j] = r.share[j] * m.rho(l, j).min(d0.max(d1) + later_law);
        }
        for j in link.frame.min(n)..MAX_JOINTS {
            r.w_law[l][j] = 0.0;
        }
        r.stop_inflate[l] = infl;
        r.s_s[l] = ss;
        // End-point velocities: v = Σ_j q̇_j z_j × (x − o_j).
        let mut vmax: f64 = 0.0;
        for (e, x) in [p0, p1].iter().enumerate() {
            let mut v = [0.0; 3];
            for j in 0..link.frame.min(n) {
                let fr = &r.frames_now[j];
                let z = fr.r.column(2);
                let o = fr.t;
                let w = geom::sub(*x, [o.x, o.y, o.z]);
                let c = geom::cross([z[0], z[1], z[2]], w);
                for k in 0..3 {
                    v[k] += qd[j] * c[k];
                }
            }
            vmax = vmax.max(geom::norm3(&v));
            r.vel[l][e] = v;
        }
        r.speed_max[l] = vmax;
    }
}

/// The continuous law's request 1 with the current speed: F and the joints' shares of it
/// (each joint's fraction is the larger of the published motion's and the current), and each
/// joint's largest travel over a stop at F (`F_j v_max,j T_r + θ_j(F) · share_j`, for the
/// tightened distance bounds of the S_s weights).
fn law_travel(m: &RobotModel, s: &HazardSettings, r: &mut RobotCache, qd: &[f64; MAX_JOINTS], f_now: f64) -> [f64; MAX_JOINTS] {
    let n = m.dof();
    r.f_now = f_now;
    let mut f_nom = r.f_nom.max(f_now);
    if !f_nom.is_finite() {
        f_nom = f64::INFINITY;
    }
    let mut fj = [0.0; MAX_JOINTS];
    for j in 0..n {
        fj[j] = r.share[j].max(qd[j].abs() / m.joints[j].max_velocity);
    }
    r.f_nom = f_nom;
    let mut theta = [0.0; MAX_JOINTS];
    m.stopping_at(f_nom, &mut theta);
    let mut e = [0.0; MAX_JOINTS];
    for j in 0..n {
        r.share[j] = if f_nom > 0.0 { (fj[j] / f_nom).min(1.0) } else { 0.0 };
        e[j] = fj[j] * m.joints[j].max_velocity * s.ssm.reaction_time_s + theta[j] * r.share[j];
    }
    for j in n..MAX_JOINTS {
        r.share[j] = 0.0;
    }
    e
}

/// What [`HazardEngine::link_distances`] needs to decide which links to evaluate exactly.
struct Prune {
    /// The predicted rule is in force.
    active: bool,
    /// The ISO rule's zone around the links, m.
    near: f64,
    /// With the predicted rule selected: the hand-launch zone (m) and the hand speed (m/s) that
    /// applies within it.
    launch: Option<(f64, f64)>,
    /// Union box of the forecast's slots within T.
    union_t: Aabb,
    /// The floor at the largest measured joint speed, m.
    f_up: f64,
    /// The ISO rule's human speed (its upper bound over the links), m/s.
    v_meas: f64,
    /// The forecast is degraded.
    degraded: bool,
    /// The forecast's horizon, s.
    horizon: f64,
}

/// What the continuous law's link loop takes over from the separation stage.
struct LawCtx {
    v_fc: f64,
    v_meas: f64,
    monitored: bool,
    f_up: f64,
    /// The hand-launch zone applies to the rule.
    launch: bool,
    /// The zone, when it applies.
    zone: Option<Launch>,
    /// The law's longest window `T_r + Δ + T_s(F)`, s.
    window: f64,
    /// The reachable rule's human model, when it applies to this evaluation.
    reach: Option<Reach>,
    degraded: bool,
    horizon: f64,
    steps: usize,
    dt: f64,
    now_ns: u64,
}

/// Per link: separation (exact or a lower bound), the limb it was measured from, whether it is
/// exact, and the gap of the slots-within-T union box.
struct LinkDistances {
    d: [f64; MAX_LINKS],
    limb_of: [usize; MAX_LINKS],
    exact: [bool; MAX_LINKS],
    g_t: [f64; MAX_LINKS],
}

/// The ISO rule's human speed before the per-link terms: the forecast's `v_fc`, and with the
/// predicted rule selected (`monitored`) at least the surprise monitor's measured speed (the
/// fastest joint over the last frame and the last three). The ISO rule the predicted rule falls
/// back to (and caps at) takes it when larger, so that a hand launched since the last forecast
/// counts from the first frame that shows it, not from the first forecast that extrapolates it
/// (`forewarn cell --sudden-reach` on the synthetic task, scenario 93: a robot released from
/// standstill while a hand launched at 0.9 m stopped one frame later and touched in the last
/// 0.03 s of its stop). Per link the separation stage uses the speed toward the link (ISO/TS
/// 15066's directed speed); links not evaluated exactly, and the pruning, use this upper bound.
#[inline]
fn measured_speed(v_fc: f64, trust: &Trust, monitored: bool) -> f64 {
    if monitored { v_fc.max(trust.check.max_speed()) } else { v_fc }
}

/// The zone around the links where no forecast relaxes the ISO rule (`near`), and the
/// hand-launch zone and its speed (`launch`, see [`launch_speed`]): with the predicted rule
/// always, with the ISO rule unless `ssm.hand_launch_zone` is off; its T is the trust stage's.
///
/// The ISO rule applies unchanged within `near_distance_m` and, while the predicted rule is in
/// force, within the distance a hand launched at the ISO 13855 hand speed
/// (`human_speed_near_mps`) covers in T: a reach from rest violates the floor's bounded
/// acceleration, and there the forecast may not shrink the margin (`forewarn cell
/// --sudden-reach` on HDM05: a 2 m/s reach from 0.67 m touched a link at 12 % speed). With the
/// predicted rule selected that zone also takes the hand speed itself, trusted or not: a hand
/// launched from rest there reaches the link within T, and the ISO rule's 1.6 m/s beyond 0.5 m
/// does not cover it (`forewarn cell --sudden-reach` on the synthetic task, 2026-12-24,
/// scenario 68: a robot released to SLOW by the ISO rule 0.81 m from a standing person, a 2 m/s
/// reach launched the next frame, contact in the last 0.03 s of the stop). The ISO rule takes it
/// too by default (`ssm.hand_launch_zone`): on other synthetic people and onsets it touched in
/// three of five sudden-reach sets without it (docs/cell.md).
#[inline]
fn hand_launch_zone(ssm: &SsmSettings, trust: &Trust, monitored: bool) -> (f64, Option<(f64, f64)>) {
    let zone = ssm.near_distance_m.max(ssm.human_speed_near_mps * trust.horizon_s);
    let near = if trust.active { zone } else { ssm.near_distance_m };
    (near, (monitored || ssm.hand_launch_zone).then_some((zone, ssm.human_speed_near_mps)))
}

/// The human speed at separation `d`: `v`, raised to the hand speed within the hand-launch zone
/// (`launch`: the zone and the speed; `None` with the `iso` rule). A lower bound of the
/// separation gives a speed at least as high, so pruning with a box gap stays conservative.
#[inline]
fn launch_speed(launch: Option<(f64, f64)>, d: f64, v: f64) -> f64 {
    match launch {
        Some((zone, v_hand)) if !(d > zone) => v.max(v_hand),
        _ => v,
    }
}

/// The human speed the ISO rule measures from the forecast: the fastest joint's mean speed over
/// the stopping window `t_rs` (0 without a horizon).
fn forecast_speed(f: &Forecast, steps: usize, dt: f64, t_rs: f64) -> f64 {
    if steps == 0 {
        return 0.0;
    }
    let k = ((t_rs / dt).ceil() as usize).clamp(1, steps);
    let p = &f.positions[k - 1];
    let mut v: f64 = 0.0;
    for j in 0..NUM_JOINTS {
        v = v.max(geom::dist3(&p[j], &f.current[j]) / (k as f64 * dt));
    }
    v
}

/// What the trust stage decided for one evaluation.
#[derive(Debug, Clone, Copy)]
struct Trust {
    /// The predicted rule is in force.
    active: bool,
    /// T = T_r + T_s + the surprise monitor's detection time, s (with the ISO rule, which has
    /// no monitor, `surprise_detection_frames` slot intervals).
    horizon_s: f64,
    /// T_det, s.
    t_det: f64,
    /// Slots within T (slot 0 = now).
    slots: usize,
    /// The monitor's check of this frame.
    check: crate::surprise::Check,
}

/// Time interval of slot k, s relative to the robot stamp: halfway to the neighbours, clipped
/// to the horizon; with no predicted steps, from the pose to now.
#[inline]
fn slot_interval(k: usize, t0: f64, dt: f64, steps: usize, now_rel: f64) -> (f64, f64) {
    if steps == 0 {
        return (t0.min(now_rel), t0.max(now_rel));
    }
    let tk = t0 + k as f64 * dt;
    let t_last = t0 + steps as f64 * dt;
    ((tk - 0.5 * dt).max(t0), (tk + 0.5 * dt).min(t_last))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::tests::ur5e;

    const T0: u64 = 10_000_000_000;

    fn robot_state(stamp: u64) -> RobotState {
        base_turning(1, stamp, 0.0, 0.3, 0.003)
    }

    /// The UR5e turning its base joint at `qd` rad/s from `q0 + shift`, its plan 100 waypoints
    /// 10 ms apart of `step` rad each. Shared with the predicted and continuous rules' tests.
    pub(super) fn base_turning(seq: u64, stamp: u64, shift: f32, qd: f32, step: f32) -> RobotState {
        let mut st = RobotState::default();
        let mut q = [0.5f32, -1.3, 1.9, -2.17, -1.57, 0.0, 0.0, 0.0];
        q[0] += shift;
        st.seq = seq;
        st.stamp_ns = stamp;
        st.plan_start_ns = stamp;
        st.plan_dt_ns = 10_000_000;
        st.n_joints = 6;
        st.n_plan = 100;
        st.q = q;
        for i in 0..100 {
            st.plan[i] = q;
            st.plan[i][0] += step * i as f32;
        }
        st.qd[0] = qd;
        st
    }

    /// A person standing still with the hip at (x, y, 1.0), y measured from a point 0.85 m in
    /// front of the robot's base (so the distances below hold wherever the robot file puts it).
    fn forecast(x: f64, y: f64, stamp: u64) -> Forecast {
        let y = y + ur5e().base.t.y - 0.85;
        let mut f = Forecast::with_capacity(60);
        f.pose_seq = 1;
        f.pose_stamp_ns = stamp;
        f.dt_s = 1.0 / 60.0;
        f.steps = 60;
        let mut p = [[0.0; 3]; NUM_JOINTS];
        for (j, pj) in p.iter_mut().enumerate() {
            *pj = [x + 0.05 * (j % 3) as f64, y, 1.0 + 0.07 * j as f64];
        }
        f.current = p;
        f.current_sigma = [0.01; NUM_JOINTS];
        for k in 0..60 {
            f.positions[k] = p;
            f.sigma[k] = [0.02; NUM_JOINTS];
        }
        f
    }

    /// The rule these tests are about: the ramp with the predicted-contact search (the default
    /// before the continuous law).
    pub(super) fn ramp() -> HazardSettings {
        HazardSettings { speed_law: SpeedLaw::Ramp, predicted_contact: true, ..HazardSettings::default() }
    }

    /// The ramp rule with the stopping time these tests were laid out for (the lowest row's
    /// 0.3 s; the robot here crawls, where the table's curve would stop it sooner).
    fn engine() -> HazardEngine {
        let mut s = ramp();
        s.ssm.stopping_time_s = Some(0.3);
        HazardEngine::new(ur5e(), s).unwrap()
    }

    #[test]
    fn far_person_is_clear_with_full_speed() {
        let mut e = engine();
        let mut out = HazardFlags::default();
        e.evaluate(&forecast(0.0, -3.0, T0), Some(&robot_state(T0)), T0, &mut out);
        assert_eq!(out.level(), Level::Clear, "{out:?}");
        assert_eq!((out.reasons, out.speed_scale), (0, 1.0));
        assert!(out.min_separation_m > 2.0 && out.protective_distance_m > 0.5 && out.time_to_contact_s.is_infinite());
    }

    #[test]
    fn missing_stale_or_invalid_robot_state_is_stop() {
        let f = forecast(0.0, -3.0, T0);
        let mut out = HazardFlags::default();
        let mut e = engine();
        e.evaluate(&f, None, T0, &mut out);
        assert_eq!(out.level(), Level::Stop);
        assert_eq!(out.reasons & reason::ROBOT_STATE_STALE, reason::ROBOT_STATE_STALE);
        assert_eq!((out.min_separation_m, out.speed_scale), (0.0, 0.0));
        assert!(out.protective_distance_m.is_infinite());
        let stale = robot_state(T0 - 200_000_000);
        let mut e = engine();
        e.evaluate(&f, Some(&stale), T0, &mut out);
        assert!(out.level() == Level::Stop && out.reasons & reason::ROBOT_STATE_STALE != 0);
        let bad: [fn(&mut RobotState); 6] = [
            |s| s.n_joints = 5,
            |s| s.q[2] = f32::NAN,
            |s| s.q[1] = 7.0,
            |s| s.qd[0] = 10.0,
            |s| s.plan[40][3] = f32::INFINITY,
            |s| s.n_plan = 500,
        ];
        for (i, m) in bad.iter().enumerate() {
            let mut st = robot_state(T0);
            m(&mut st);
            let mut e = engine();
            e.evaluate(&f, Some(&st), T0, &mut out);
            assert_eq!(out.level(), Level::Stop, "case {i}");
            assert!(out.reasons & reason::ROBOT_STATE_INVALID != 0, "case {i}");
            assert_eq!(e.counters().robot_invalid, 1);
        }
    }

    #[test]
    fn predictor_stop_bits_and_unknown_bits_are_stop() {
        for bit in [reason::POSE_STALE, reason::POSE_INVALID, reason::PERSON_CAPACITY, reason::GEOMETRY_FAILURE, 1 << 25] {
            let mut f = forecast(0.0, -3.0, T0);
            f.reasons = bit;
            let mut e = engine();
            let mut out = HazardFlags::default();
            e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
            assert_eq!(out.level(), Level::Stop, "bit {bit:#x}");
            assert!(out.reasons & bit != 0, "bit {bit:#x} passed through");
        }
        // Output bits in the input are ignored, a heartbeat passes through.
        let mut f = forecast(0.0, -3.0, T0);
        f.reasons = reason::PREDICTED_CONTACT | reason::HYSTERESIS_HOLD | reason::HEARTBEAT;
        let mut e = engine();
        let mut out = HazardFlags::default();
        e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
        assert_eq!((out.level(), out.reasons), (Level::Clear, reason::HEARTBEAT));
    }

    #[test]
    fn degraded_forecast_slows_only_within_reach() {
        for bit in [reason::PHASE_MATCH_POOR, reason::CONSERVATIVE_FORECAST, reason::WARMING_UP, reason::TIMING_ANOMALY] {
            let mut out = HazardFlags::default();
            let mut f = forecast(0.0, -4.5, T0);
            f.reasons = bit;
            let mut e = engine();
            e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
            assert_eq!(out.level(), Level::Clear, "far, bit {bit:#x}: {out:?}");
            let mut f = forecast(0.0, -1.6, T0);
            f.reasons = bit;
            let mut e = engine();
            e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
            assert_eq!(out.level(), Level::Slow, "within reach, bit {bit:#x}: {out:?}");
            assert!(out.speed_scale <= 0.5 && out.speed_scale > 0.0);
        }
    }

    #[test]
    fn non_finite_forecast_is_a_geometry_failure_stop() {
        let mut f = forecast(0.0, -3.0, T0);
        f.positions[30][4][0] = f64::NAN;
        let mut e = engine();
        let mut out = HazardFlags::default();
        e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
        assert_eq!(out.level(), Level::Stop);
        assert!(out.reasons & reason::GEOMETRY_FAILURE != 0);
        let mut f = forecast(0.0, -3.0, T0);
        f.dt_s = f64::NAN;
        e.reset();
        e.evaluate(&f, Some(&robot_state(T0)), T0, &mut out);
        assert!(out.level() == Level::Stop && out.reasons & reason::GEOMETRY_FAILURE != 0);
    }

    #[test]
    fn close_person_is_stop_and_hysteresis_releases_in_two_stages() {
        let mut e = engine();
        let mut out = HazardFlags::default();
        let near = forecast(0.1, 0.35, T0);
        e.evaluate(&near, Some(&robot_state(T0)), T0, &mut out);
        assert_eq!(out.level(), Level::Stop);
        assert!(out.reasons & (reason::SEPARATION_BELOW_PROTECTIVE | reason::PREDICTED_CONTACT) != 0);
        assert!(out.links != 0 && out.limbs != 0 && out.joints != 0);
        let at = |dt_ms: u64| T0 + dt_ms * 1_000_000;
        let mut level_at = |ms: u64| {
            let t = at(ms);
            e.evaluate(&forecast(0.0, -3.0, t), Some(&robot_state(t)), t, &mut out);
            (out.level(), out.reasons & reason::HYSTERESIS_HOLD != 0, out.speed_scale)
        };
        assert_eq!(level_at(100), (Level::Stop, true, 0.0));
        let (l, hold, scale) = level_at(500);
        assert!(l == Level::Slow && hold && scale > 0.0 && scale < 1.0);
        assert_eq!(level_at(900), (Level::Clear, false, 1.0));
        // A clock going backwards keeps a hold.
        let mut e = engine();
        e.evaluate(&near, Some(&robot_state(T0)), T0, &mut out);
        let t = T0 - 5_000_000_000;
        e.evaluate(&forecast(0.0, -3.0, t), Some(&robot_state(t)), t, &mut out);
        assert_eq!(out.level(), Level::Stop);
    }

    #[test]
    fn bad_settings_are_refused_naming_the_key() {
        let bad = HazardSettings { slow_scale_min: 1.5, ..HazardSettings::default() };
        let err = HazardEngine::new(ur5e(), bad).unwrap_err().to_string();
        assert!(err.contains("slow_scale_min") && err.contains("1.5"), "{err}");
        assert!(HazardSettings::default().validate().is_ok());
    }
}

#[cfg(test)]
mod predicted_tests {
    use super::*;
    use crate::robot::tests::ur5e;

    const T0: u64 = 10_000_000_000;
    const DT: f64 = 1.0 / 60.0;

    /// Frames until the predicted rule may be in force: 4 to warm the monitor, then the latch
    /// of T_r + T_s (0.1 s + 0.3 s at this robot speed) from the last cold frame.
    const WARM: usize = 3 + 24;

    fn stamp(i: usize) -> u64 {
        T0 + (i as f64 * DT * 1e9).round() as u64
    }

    fn robot_state(stamp: u64) -> RobotState {
        super::tests::base_turning(stamp, stamp, 0.0, 0.3, 0.003)
    }

    /// Frame `i` of a person whose joints sit at `p(i)` (hip at (x, y_i, 1.0), y measured as in
    /// the tests above), forecast to move on at `v_forecast` m/s along +y with spread
    /// `sigma(step)`.
    fn frame(i: usize, x: f64, y: f64, v_forecast: f64, sigma: impl Fn(usize) -> f64) -> Forecast {
        person(i as u64 + 1, stamp(i), DT, 60, x, y, v_forecast, sigma)
    }

    /// Frame `seq` of a person standing upright with the hip at (x, y, 1.0) (y measured as in
    /// the tests above), forecast over `steps` steps of `dt` to move on at `v_forecast` m/s along
    /// +y with spread `sigma(step)`. Shared with the continuous law's tests.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn person(
        seq: u64,
        stamp_ns: u64,
        dt: f64,
        steps: usize,
        x: f64,
        y: f64,
        v_forecast: f64,
        sigma: impl Fn(usize) -> f64,
    ) -> Forecast {
        let y = y + ur5e().base.t.y - 0.85;
        let mut f = Forecast::with_capacity(steps);
        f.pose_seq = seq;
        f.pose_stamp_ns = stamp_ns;
        f.dt_s = dt;
        f.steps = steps;
        f.valid_joints = crate::wire::ALL_JOINTS_VALID;
        let mut p = [[0.0; 3]; NUM_JOINTS];
        for (j, pj) in p.iter_mut().enumerate() {
            *pj = [x + 0.05 * (j % 3) as f64, y, 1.0 + 0.07 * j as f64];
        }
        f.current = p;
        f.current_sigma = [0.01; NUM_JOINTS];
        for k in 0..steps {
            let mut q = p;
            for pj in q.iter_mut() {
                pj[1] += v_forecast * (k + 1) as f64 * dt;
            }
            f.positions[k] = q;
            f.sigma[k] = [sigma(k); NUM_JOINTS];
        }
        f
    }

    /// The rule's settings; the ISO rule as ISO 13855 has it (no hand-launch zone), the
    /// reference the predicted rule is compared with here.
    fn settings(rule: HumanSpeedRule) -> HazardSettings {
        let mut s = super::tests::ramp();
        s.ssm.human_speed = rule;
        s.ssm.hand_launch_zone = rule == HumanSpeedRule::Predicted;
        // the stopping time the frame counts above were laid out for (the lowest row's 0.3 s;
        // this robot crawls, where the table's curve would stop it sooner)
        s.ssm.stopping_time_s = Some(0.3);
        s
    }

    fn engines() -> (HazardEngine, HazardEngine) {
        (
            HazardEngine::new(ur5e(), settings(HumanSpeedRule::Iso)).unwrap(),
            HazardEngine::new(ur5e(), settings(HumanSpeedRule::Predicted)).unwrap(),
        )
    }

    /// Runs both rules over the same frames; returns (iso, predicted) flags per frame.
    fn run(frames: &[Forecast]) -> Vec<(HazardFlags, HazardFlags)> {
        let (mut iso, mut pred) = engines();
        frames
            .iter()
            .map(|f| {
                let (mut a, mut b) = (HazardFlags::default(), HazardFlags::default());
                let st = robot_state(f.pose_stamp_ns);
                iso.evaluate(f, Some(&st), f.pose_stamp_ns, &mut a);
                pred.evaluate(f, Some(&st), f.pose_stamp_ns, &mut b);
                (a, b)
            })
            .collect()
    }

    #[test]
    fn a_trusted_still_person_gets_a_smaller_protective_distance_and_the_bit() {
        let frames: Vec<Forecast> = (0..WARM + 5).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let out = run(&frames);
        for (i, (a, b)) in out.iter().enumerate() {
            assert_eq!(a.reasons & reason::PREDICTED_SEPARATION, 0, "the ISO rule never sets the bit");
            if i < WARM {
                // the monitor is cold (4 frames), then the ISO rule stays latched for
                // T_r + T_s: the ISO rule, exactly
                assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "frame {i}");
                assert_eq!(a.protective_distance_m, b.protective_distance_m, "frame {i}");
            }
        }
        let (a, b) = out[WARM + 4];
        assert!(b.reasons & reason::PREDICTED_SEPARATION != 0, "{b:?}");
        assert!(b.protective_distance_m < a.protective_distance_m - 0.1, "iso {a:?}\npredicted {b:?}");
        assert!(a.min_separation_m > 0.5 && a.min_separation_m == b.min_separation_m);
    }

    #[test]
    fn a_wrong_forecast_falls_back_to_the_iso_rule_within_one_frame_and_stays_latched() {
        // the forecasts say "stays"; at frame 10 the person is 10 cm further along +y
        let jump = WARM + 5;
        let mut frames: Vec<Forecast> =
            (0..jump + WARM + 5).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        for (i, f) in frames.iter_mut().enumerate().skip(jump) {
            *f = frame(i, 0.0, -0.8, 0.0, |k| 0.002 * (k + 1) as f64);
        }
        let out = run(&frames);
        assert!(out[jump - 1].1.reasons & reason::PREDICTED_SEPARATION != 0);
        let (a, b) = out[jump];
        assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "{b:?}");
        // the ISO rule, with the jump's measured speed (6 m/s) where the ISO engine has only
        // the forecast's: at least the ISO engine's S_p
        assert!(b.protective_distance_m >= a.protective_distance_m, "iso {a:?}\npredicted {b:?}");
        // latched for at least T_r + T_s (0.1 s + the stopping time ≥ 0.3 s: ≥ 24 frames)
        let hold = (0.1 + 0.3) / DT;
        for (i, (a, b)) in out.iter().enumerate().skip(jump).take(hold.floor() as usize) {
            assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "frame {i} during the latch");
            assert!(b.protective_distance_m >= a.protective_distance_m, "frame {i}");
        }
        // and trusted again once the latch has run out and the monitor agrees
        let last = out.len() - 1;
        assert!(out[last].1.reasons & reason::PREDICTED_SEPARATION != 0, "{:?}", out[last].1);
    }

    #[test]
    fn untrusted_forecasts_use_the_iso_rule() {
        for bit in [
            reason::PHASE_MATCH_POOR,
            reason::CONSERVATIVE_FORECAST,
            reason::WARMING_UP,
            reason::TIMING_ANOMALY,
            reason::SEQUENCE_ANOMALY,
            reason::IMPLAUSIBLE_MOTION,
            1 << 27,
        ] {
            let at = WARM + 2;
            let mut frames: Vec<Forecast> = (0..at + 10).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
            frames[at].reasons = bit;
            let out = run(&frames);
            assert!(out[at - 1].1.reasons & reason::PREDICTED_SEPARATION != 0, "bit {bit:#x}");
            for (i, (a, b)) in out.iter().enumerate().skip(at) {
                assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "bit {bit:#x}, frame {i}");
                assert!(b.protective_distance_m >= a.protective_distance_m, "bit {bit:#x}, frame {i}");
            }
        }
        // a joint not observed
        let at = WARM + 2;
        let mut frames: Vec<Forecast> = (0..at + 1).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        frames[at].valid_joints &= !(1 << 6);
        let out = run(&frames);
        assert!(out[at - 1].1.reasons & reason::PREDICTED_SEPARATION != 0);
        assert_eq!(out[at].1.reasons & reason::PREDICTED_SEPARATION, 0);
    }

    #[test]
    fn the_kinematic_floor_holds_when_the_forecast_says_stays_but_the_person_moves_at_2_mps() {
        // each frame the person is 2 m/s · dt further toward the robot (+y), but every forecast
        // says "stays" — with spreads wide enough that the surprise monitor accepts it
        let frames: Vec<Forecast> =
            (0..WARM + 10).map(|i| frame(i, 0.0, -2.4 + 2.0 * i as f64 * DT, 0.0, |k| 0.05 * (k + 1) as f64)).collect();
        let out = run(&frames);
        let mut checked = 0;
        for (i, (a, b)) in out.iter().enumerate().skip(WARM) {
            // floor = 2 m/s × T + ½ a T² with T ≥ T_r + T_s is above the ISO rule's S_h (which
            // uses the measured 2 m/s too), so the predicted rule answers with the ISO rule's
            // margin: never a smaller one, and not marked as the forecast's
            assert!(b.protective_distance_m >= a.protective_distance_m - 1e-4, "frame {i}:\niso {a:?}\npredicted {b:?}");
            assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "frame {i}: {b:?}");
            checked += 1;
        }
        assert!(checked > 0);
        // a person who does stay, with a forecast narrow enough to be used: the predicted rule
        // is in force there, so the engine can answer with it at this distance
        let still: Vec<Forecast> = (0..WARM + 10).map(|i| frame(i, 0.0, -2.4, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let (a, b) = run(&still)[WARM + 9];
        assert!(b.reasons & reason::PREDICTED_SEPARATION != 0 && b.protective_distance_m < a.protective_distance_m, "{b:?}");
    }

    #[test]
    fn a_wide_forecast_never_asks_for_more_than_the_iso_rule() {
        // trusted (the person stays, inside the spheres), but the spread grows so fast that the
        // spheres' approach within T is far beyond the ISO rule's 1.6 m/s × (T_r + T_s)
        let frames: Vec<Forecast> = (0..WARM + 8).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.05 * (k + 1) as f64)).collect();
        let out = run(&frames);
        let mut compared = 0;
        for (i, (a, b)) in out.iter().enumerate().skip(WARM) {
            assert!(a.min_separation_m > 0.9, "frame {i}: {a:?}");
            assert_eq!(a.protective_distance_m, b.protective_distance_m, "frame {i}:\niso {a:?}\npredicted {b:?}");
            assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "frame {i}: the ISO term was used");
            assert_eq!(a.level, b.level, "frame {i}");
            compared += 1;
        }
        assert!(compared > 0);
        // the same person with a narrow spread gets the predicted rule's smaller S_p: the cap is
        // what made the wide one equal to the ISO rule
        let narrow: Vec<Forecast> = (0..WARM + 8).map(|i| frame(i, 0.0, -0.9, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let (a, b) = run(&narrow)[WARM + 7];
        assert!(b.reasons & reason::PREDICTED_SEPARATION != 0 && b.protective_distance_m < a.protective_distance_m, "{b:?}");
    }

    #[test]
    fn the_fallback_counts_a_launch_from_the_first_frame_that_shows_it() {
        // a still, trusted person 1.3 m away; then the whole body moves 2 m/s × dt toward the
        // robot in one frame while the forecast still says "stays" (it has not seen the launch)
        let mut frames: Vec<Forecast> = (0..WARM + 6).map(|i| frame(i, 0.0, -1.3, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let i = frames.len();
        frames.push(frame(i, 0.0, -1.3 + 2.0 * DT, 0.0, |k| 0.002 * (k + 1) as f64));
        let out = run(&frames);
        let (a_before, b_before) = out[i - 1];
        assert!(b_before.reasons & reason::PREDICTED_SEPARATION != 0, "trusted before the launch: {b_before:?}");
        assert!(b_before.protective_distance_m < a_before.protective_distance_m);
        let (a, b) = out[i];
        // the ISO engine only knows the forecast's speed (0): 1.6 m/s; the predicted rule's
        // fallback has measured 2 m/s and answers with a larger S_p than that, not a smaller one
        assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "{b:?}");
        assert!(b.protective_distance_m > a.protective_distance_m + 0.1, "iso {a:?}\npredicted {b:?}");
    }

    #[test]
    fn within_a_launched_hands_reach_over_t_the_hand_speed_applies() {
        // a still, trusted person between 0.5 m and v_near·T of the robot: a hand launched at
        // 2 m/s from rest would get there before the robot stops, so no forecast relaxes the
        // margin there and the human term is the hand speed's, above the ISO rule's 1.6 m/s
        let frames: Vec<Forecast> = (0..WARM + 5).map(|i| frame(i, 0.0, -0.25, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let out = run(&frames);
        let (a, b) = out[WARM + 4];
        let ssm = settings(HumanSpeedRule::Predicted).ssm;
        assert!(a.min_separation_m > 0.5, "{a:?}");
        let t_min = ssm.reaction_time_s; // T ≥ T_r
        assert!(f64::from(a.min_separation_m) < ssm.human_speed_near_mps * t_min + 0.5, "{a:?}");
        assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0, "{b:?}");
        assert!(b.protective_distance_m > a.protective_distance_m, "iso {a:?}\npredicted {b:?}");
        assert!(b.level as u8 >= a.level as u8, "iso {a:?}\npredicted {b:?}");
    }

    #[test]
    fn the_iso_rule_takes_the_hand_launch_zone_by_default_and_iso_13855_without_it() {
        let trust = Trust { active: false, horizon_s: 0.43, t_det: 0.03, slots: 0, check: crate::surprise::Check::NONE };
        let mut ssm = SsmSettings::default();
        assert!(ssm.hand_launch_zone, "on by default");
        let zone = (0.5f64.max(2.0 * 0.43), 2.0);
        // the ISO rule (monitored = false) with the zone, the predicted rule always
        assert_eq!(hand_launch_zone(&ssm, &trust, false), (0.5, Some(zone)));
        assert_eq!(hand_launch_zone(&ssm, &trust, true), (0.5, Some(zone)));
        ssm.hand_launch_zone = false;
        assert_eq!(hand_launch_zone(&ssm, &trust, false), (0.5, None), "ISO 13855's speeds exactly");
        assert_eq!(hand_launch_zone(&ssm, &trust, true), (0.5, Some(zone)), "the predicted rule keeps it");
        // trusted: no forecast relaxes the ISO rule within the zone either
        let trusted = Trust { active: true, ..trust };
        assert_eq!(hand_launch_zone(&ssm, &trusted, true).0, zone.0);
    }

    #[test]
    fn the_iso_engine_raises_its_protective_distance_within_the_zone_only() {
        // the same still person 0.61 m from the robot (in the zone) and 0.9 m from it (beyond):
        // the ISO engine with the zone (the default) against ISO 13855 without it
        let mut zoned = super::tests::ramp();
        zoned.ssm.human_speed = HumanSpeedRule::Iso;
        zoned.ssm.stopping_time_s = Some(0.3);
        for (y, inside) in [(-0.25, true), (-0.9, false)] {
            let (mut plain, mut with) = (
                HazardEngine::new(ur5e(), settings(HumanSpeedRule::Iso)).unwrap(),
                HazardEngine::new(ur5e(), zoned.clone()).unwrap(),
            );
            let (mut a, mut b) = (HazardFlags::default(), HazardFlags::default());
            for i in 0..WARM + 5 {
                let fr = frame(i, 0.0, y, 0.0, |k| 0.002 * (k + 1) as f64);
                let st = robot_state(fr.pose_stamp_ns);
                plain.evaluate(&fr, Some(&st), fr.pose_stamp_ns, &mut a);
                with.evaluate(&fr, Some(&st), fr.pose_stamp_ns, &mut b);
            }
            let d = f64::from(a.min_separation_m);
            assert_eq!(inside, d > 0.5 && d < 0.8, "placement: separation {d:.3} m");
            if inside {
                assert!(b.protective_distance_m > a.protective_distance_m, "ISO 13855 {a:?}\nwith the zone {b:?}");
            } else {
                assert!(b.protective_distance_m >= a.protective_distance_m, "ISO 13855 {a:?}\nwith the zone {b:?}");
            }
            assert!(b.level >= a.level, "ISO 13855 {a:?}\nwith the zone {b:?}");
        }
    }

    #[test]
    fn beyond_the_hand_launch_zone_the_iso_speed_is_not_raised() {
        assert_eq!(launch_speed(Some((0.87, 2.0)), 0.9, 1.6), 1.6);
        assert_eq!(launch_speed(Some((0.87, 2.0)), 0.87, 1.6), 2.0);
        assert_eq!(launch_speed(Some((0.87, 2.0)), 0.6, 2.4), 2.4);
        assert_eq!(launch_speed(Some((0.87, 2.0)), f64::NAN, 1.6), 2.0);
        assert_eq!(launch_speed(None, 0.6, 1.6), 1.6);
    }

    #[test]
    fn within_half_a_metre_of_a_link_the_iso_rule_applies() {
        let frames: Vec<Forecast> = (0..WARM + 5).map(|i| frame(i, 0.0, -0.05, 0.0, |k| 0.002 * (k + 1) as f64)).collect();
        let out = run(&frames);
        let (a, b) = out[WARM + 4];
        assert!(a.min_separation_m <= 0.5, "{a:?}");
        assert_eq!(b.reasons & reason::PREDICTED_SEPARATION, 0);
        assert_eq!(a.protective_distance_m, b.protective_distance_m);
        assert_eq!(a.level, b.level);
    }
}

#[cfg(test)]
mod continuous_tests {
    use super::*;
    use crate::robot::tests::ur5e;

    const T0: u64 = 10_000_000_000;
    const DT: f64 = 1.0 / 30.0;

    fn stamp(i: usize) -> u64 {
        T0 + (i as f64 * DT * 1e9).round() as u64
    }

    /// A robot moving its base joint at `qd` rad/s, plan of the same motion.
    fn robot_state(i: usize, qd: f32) -> RobotState {
        super::tests::base_turning(i as u64 + 1, stamp(i), qd * (i as f64 * DT) as f32, qd, qd * 0.01)
    }

    /// A person at hip y `y` (toward the robot: +y), moving at `v_true` m/s, forecast to move at
    /// `v_forecast` m/s, spread `sigma` per step.
    fn frame(i: usize, y0: f64, v_true: f64, v_forecast: f64, sigma: f64) -> Forecast {
        let y = y0 + v_true * i as f64 * DT;
        super::predicted_tests::person(i as u64 + 1, stamp(i), DT, 30, 0.0, y, v_forecast, |k| sigma * (k + 1) as f64)
    }

    fn settings(rule: HumanSpeedRule, anticipate: bool) -> HazardSettings {
        let mut s =
            HazardSettings { speed_law: SpeedLaw::Continuous, anticipate, predicted_contact: false, ..HazardSettings::default() };
        s.ssm.human_speed = rule;
        s
    }

    fn answer(h: &HazardFlags) -> f64 {
        match h.level {
            0 => 1.0,
            1 => h.speed_scale as f64,
            _ => 0.0,
        }
    }

    /// The reachable rule against the speed rule at the same top speed (2 m/s everywhere:
    /// the reachable rule never assumes less, where ISO 13855's 1.6 m/s beyond 0.5 m would),
    /// same person, same robot: at least the speed rule's request for a still person (a launch
    /// must first build up speed), more somewhere where the speed rule slows, and the measured
    /// speed's reach (never less) for a person already coming faster than the rule's speed.
    #[test]
    fn the_reachable_rule_asks_no_less_of_a_still_person_and_more_where_the_speed_rule_slows() {
        let mut more = 0;
        for y0 in [-0.9, -0.8, -0.7, -0.6, -0.5, -0.4, -0.3] {
            let mut ss = settings(HumanSpeedRule::Iso, false);
            ss.ssm.human_speed_mps = 2.0;
            let mut speed = HazardEngine::new(ur5e(), ss.clone()).unwrap();
            let mut rs = ss;
            rs.ssm.reachable = true;
            let mut reach = HazardEngine::new(ur5e(), rs).unwrap();
            for i in 0..20 {
                let f = frame(i, y0, 0.0, 0.0, 0.01);
                let (mut a, mut b) = (HazardFlags::default(), HazardFlags::default());
                speed.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut a);
                reach.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut b);
                assert!(answer(&b) >= answer(&a) - 1e-9, "y0 {y0} frame {i}: {} < {}", answer(&b), answer(&a));
                more += (answer(&b) > answer(&a) + 1e-9) as usize;
            }
        }
        assert!(more > 0, "the reach buys speed somewhere the speed rule slows");
        // a joint not observed has no measured speed: the speed rule's answers exactly
        let mut moving = 0;
        for y0 in [-0.9, -0.7, -0.5] {
            let mut ss = settings(HumanSpeedRule::Iso, false);
            ss.ssm.human_speed_mps = 2.0;
            let mut speed = HazardEngine::new(ur5e(), ss.clone()).unwrap();
            ss.ssm.reachable = true;
            let mut reach = HazardEngine::new(ur5e(), ss).unwrap();
            for i in 0..20 {
                let mut f = frame(i, y0, 0.0, 0.0, 0.01);
                f.valid_joints &= !(1 << 9);
                let (mut a, mut b) = (HazardFlags::default(), HazardFlags::default());
                speed.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut a);
                reach.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut b);
                assert_eq!(answer(&a), answer(&b), "y0 {y0} frame {i}: a joint unseen");
                moving += (answer(&a) > 0.0) as usize;
            }
        }
        assert!(moving > 0, "the robot moves in some of those frames (the check is not all STOP)");
        // a person already coming at 2.5 m/s: the reach is the measured speed's, never less
        let r = speed_law::reach_distance(2.0, 2.5 + 0.1, 240.0, 0.5);
        assert!((r - 2.6 * 0.5).abs() < 1e-12);
        let mut bad = HazardSettings { speed_law: SpeedLaw::Ramp, ..settings(HumanSpeedRule::Iso, false) };
        bad.ssm.reachable = true;
        assert!(bad.validate().unwrap_err().to_string().contains("reachable"));
    }

    /// A trusted forecast of a still person, a robot that obeys (its speed the last answer's, its
    /// published plan at full speed): for the same robot state the predicted rule never asks for
    /// less than the continuous ISO rule, and it asks for more somewhere the ISO rule has slowed
    /// the robot below 0.3. (That its S_h is taken over each request's own window is the law's
    /// test `the_predicted_s_h_grows_with_the_window_and_is_used_over_the_requests_own`.)
    #[test]
    fn a_trusted_still_person_lets_a_slowed_robot_go_faster_than_the_iso_rule() {
        let (mut more_when_slow, mut compared) = (0, 0);
        let qd = 0.9f32;
        for y0 in [-0.75, -0.7, -0.65, -0.6, -0.55, -0.5, -0.45] {
            let mut iso = HazardEngine::new(ur5e(), settings(HumanSpeedRule::Iso, false)).unwrap();
            let mut pred = HazardEngine::new(ur5e(), settings(HumanSpeedRule::Predicted, false)).unwrap();
            // per engine: the robot's last answer and its base angle
            let (mut ra, mut rb) = ((1.0f32, 0.0f32), (1.0f32, 0.0f32));
            for i in 0..40 {
                let f = frame(i, y0, 0.0, 0.0, 0.002);
                let (mut a, mut b) = (HazardFlags::default(), HazardFlags::default());
                let st = |r: (f32, f32)| super::tests::base_turning(i as u64 + 1, stamp(i), r.1, qd * r.0, qd * 0.01);
                iso.evaluate(&f, Some(&st(ra)), f.pose_stamp_ns, &mut a);
                pred.evaluate(&f, Some(&st(rb)), f.pose_stamp_ns, &mut b);
                let (ia, pb) = (answer(&a), answer(&b));
                compared += 1;
                if ia < 0.3 && pb > ia + 0.01 {
                    more_when_slow += 1;
                    assert!(b.reasons & reason::PREDICTED_SEPARATION != 0, "{b:?}");
                }
                // the same robot state, the same answer or more
                if ra == rb {
                    assert!(pb >= ia - 1e-9, "y0 {y0} frame {i}: {pb} < {ia}");
                }
                ra = (ia as f32, ra.1 + qd * ia as f32 * DT as f32);
                rb = (pb as f32, rb.1 + qd * pb as f32 * DT as f32);
            }
        }
        assert!(more_when_slow > 0, "of {compared} evaluations none where the ISO rule crawls and the forecast buys speed");
    }

    #[test]
    fn the_forecast_only_lowers_the_request_never_raises_it() {
        // the person 1.1 m from the robot (y0 = -0.8), standing or coming at 0.8 or 2 m/s
        for (v_true, v_forecast) in [(0.0, -1.5), (0.0, 1.5), (0.8, 0.0), (0.8, -1.0), (2.0, 0.0), (0.8, 1.5)] {
            let mut e = HazardEngine::new(ur5e(), settings(HumanSpeedRule::Iso, true)).unwrap();
            let mut lowered = 0;
            for i in 0..15 {
                let f = frame(i, -0.8, v_true, v_forecast, 0.01);
                let mut out = HazardFlags::default();
                e.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut out);
                let law = e.law_request().expect("the continuous law ran");
                assert!(
                    answer(&out) <= law + 1e-6,
                    "v {v_true}/{v_forecast} frame {i}: answered {} above the law's {law}",
                    answer(&out)
                );
                if out.reasons & reason::ANTICIPATED != 0 {
                    lowered += 1;
                    assert!(answer(&out) < law, "{out:?}");
                }
            }
            // a forecast toward the robot lowers the request somewhere; one away never does
            if v_forecast > 1.0 {
                assert!(lowered > 0, "v {v_true}/{v_forecast}");
            }
            if v_forecast < 0.0 {
                assert_eq!(lowered, 0, "v {v_true}/{v_forecast}");
            }
        }
        // the setting needs the continuous law
        let bad = HazardSettings { anticipate: true, speed_law: SpeedLaw::Ramp, ..HazardSettings::default() };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn a_forecast_that_says_leaves_or_stays_while_the_person_reaches_at_2_mps_still_stops_the_robot_in_time() {
        // the person walks in at 2 m/s; the forecasts say "stays" (narrow) or "leaves": with
        // either rule the robot is told to stop while the person is still farther away than
        // 2 m/s covers before that stop is in force, and the request never rises as she comes
        for rule in [HumanSpeedRule::Iso, HumanSpeedRule::Predicted] {
            for v_forecast in [0.0, -1.5] {
                for anticipate in [false, true] {
                    let mut e = HazardEngine::new(ur5e(), settings(rule, anticipate)).unwrap();
                    let mut first_stop = None;
                    let mut prev = 1.0;
                    // from 2.7 m to 0.1 m of the robot
                    for i in 0..39 {
                        let f = frame(i, -2.4, 2.0, v_forecast, 0.002);
                        let mut out = HazardFlags::default();
                        e.evaluate(&f, Some(&robot_state(i, 0.9)), f.pose_stamp_ns, &mut out);
                        let a = answer(&out);
                        if i > 0 {
                            assert!(a <= prev + 1e-6, "{rule:?} {v_forecast} {anticipate} frame {i}: {a} after {prev}");
                        }
                        prev = a;
                        if out.level == Level::Stop as u32 && first_stop.is_none() {
                            first_stop = Some(e.separation_per_link().iter().copied().fold(f64::INFINITY, f64::min));
                        }
                    }
                    let d = first_stop.expect("the robot is stopped");
                    let t_r = e.settings().ssm.reaction_time_s;
                    assert!(d > 2.0 * (t_r + DT), "{rule:?} {v_forecast} {anticipate}: first STOP at {d} m");
                }
            }
        }
    }

    #[test]
    fn the_continuous_law_stops_a_robot_next_to_a_person_and_lets_a_far_one_run() {
        let mut e = HazardEngine::new(ur5e(), settings(HumanSpeedRule::Iso, false)).unwrap();
        let mut out = HazardFlags::default();
        let f = frame(0, -3.0, 0.0, 0.0, 0.01);
        e.evaluate(&f, Some(&robot_state(0, 0.9)), f.pose_stamp_ns, &mut out);
        assert_eq!((out.level, out.speed_scale), (Level::Clear as u32, 1.0), "{out:?}");
        // a person 0.4 m from a moving robot: STOP, with the link and the reason
        let f = frame(1, 0.0, 0.0, 0.0, 0.01);
        e.evaluate(&f, Some(&robot_state(1, 0.9)), f.pose_stamp_ns, &mut out);
        assert_eq!(out.level, Level::Stop as u32, "{out:?}");
        assert!(out.reasons & reason::SEPARATION_BELOW_PROTECTIVE != 0 && out.links != 0, "{out:?}");
        // no hold time: once she is far again the request is the law's at once
        let f = frame(2, -3.0, 0.0, 0.0, 0.01);
        e.evaluate(&f, Some(&robot_state(2, 0.0)), f.pose_stamp_ns, &mut out);
        assert_eq!(out.reasons & reason::HYSTERESIS_HOLD, 0, "{out:?}");
        assert!(out.level != Level::Stop as u32, "{out:?}");
    }
}
