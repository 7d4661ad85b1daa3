//! Speed and separation monitoring (ISO/TS 15066 §5.5.4): the protective separation distance.
//!
//! Input → output: the current separation of one robot link from the person, the robot's speed
//! toward the person, the stopping time and distance, and the measured human speed →
//! [`SsmTerms`] with
//!
//! `S_p = S_h + S_r + S_s + C + Z_d + Z_r`, where
//! * `S_h = v_h · (T_r + T_s)` — the person's travel while the robot reacts and stops;
//! * `S_r = v_r · T_r` — the robot's travel toward the person during the reaction time;
//! * `S_s` — the robot's stopping distance (from the robot's stopping data, see
//!   [`crate::hazard`] for how it is bounded per link);
//! * `C` — intrusion distance (ISO 13855: how far a body part reaches past the detection);
//! * `Z_d`, `Z_r` — position uncertainty of the person (sensing) and of the robot.
//!
//! Human speed `v_h`: 1.6 m/s, or 2.0 m/s when the separation is within 0.5 m (ISO 13855's
//! approach speeds), or the measured/predicted speed when that is larger.
//! Called by [`crate::hazard::HazardEngine`] once per link per frame; O(1), no allocation.

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use serde::Deserialize;

/// Which rule gives the human term `S_h` of S_p (`[hazard.ssm] human_speed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum HumanSpeedRule {
    /// ISO/TS 15066 with the ISO 13855 approach speeds ([`SsmSettings::human_speed`]): the
    /// person's speed is treated as not monitored. The default.
    #[default]
    Iso,
    /// The monitored person's predicted approach, never below a kinematic floor, while the
    /// forecast is trusted; the ISO rule otherwise (see [`crate::hazard`]).
    Predicted,
}

/// The reachable rule's default human acceleration, m/s² ([`SsmSettings::reach_accel_mps2`]):
/// the largest hand acceleration in the shared recordings (tests/it/human_accel.rs, 2026-12-24:
/// HDM05 at 120 Hz at most 23 m/s², the KTH hand-over sample's tracker 385 m/s²) rounded up; the
/// sudden reach's launch is 60 m/s² at the closed loop's 30 Hz, 240 at 120 Hz.
pub const REACH_ACCEL_MPS2: f64 = 400.0;

/// Parameters of the S_p formula, checked by [`crate::hazard::HazardSettings::validate`]. Part of
/// [`crate::hazard::HazardSettings`]; read from `[hazard.ssm]` as [`crate::config::RawSsm`].
#[derive(Debug, Clone, PartialEq)]
pub struct SsmSettings {
    /// Which rule gives S_h: `iso` (default) or `predicted`.
    pub human_speed: HumanSpeedRule,
    /// T_r: time from a change of the scene to the robot starting to stop: sensing latency,
    /// this sidecar, the robot controller's cycle, s.
    pub reaction_time_s: f64,
    /// T_s override, s; when absent the robot's stopping table is used.
    pub stopping_time_s: Option<f64>,
    /// S_s override, m; when absent each link's stopping distance is bounded from the robot's
    /// stopping table (see [`crate::hazard`]).
    pub stopping_distance_m: Option<f64>,
    /// Human approach speed far from the robot, m/s (ISO 13855: 1.6).
    pub human_speed_mps: f64,
    /// Human approach speed within `near_distance_m`, m/s (ISO 13855: 2.0).
    pub human_speed_near_mps: f64,
    /// Separation below which `human_speed_near_mps` applies, m (ISO 13855: 0.5).
    pub near_distance_m: f64,
    /// The hand-launch zone (default on): within `max(near_distance_m, human_speed_near_mps · T)`
    /// of a link (T = T_r + T_s + the monitor's detection time) the human speed is at least
    /// `human_speed_near_mps` — a hand launched from rest there reaches the link before the
    /// robot stands still, which ISO 13855's 1.6 m/s beyond 0.5 m does not cover
    /// (`docs/cell.md`). `false` gives ISO 13855's speeds exactly with the `iso` rule (the
    /// reference `forewarn cell` compares against); the `predicted` rule keeps the zone always.
    pub hand_launch_zone: bool,
    /// C: intrusion distance, m. The shapes' body margins already cover the hand beyond the
    /// tracked wrist, so the default is small.
    pub intrusion_distance_m: f64,
    /// Z_d: position uncertainty of the person (tracker calibration to the cell frame), m.
    pub human_uncertainty_m: f64,
    /// Z_r: position uncertainty of the robot (joint sensing and tracking error), m. Also
    /// added to every robot volume of the predicted-contact check.
    pub robot_uncertainty_m: f64,
    /// a_max of the predicted rule's kinematic floor, m/s²: the largest acceleration of a
    /// joint toward the robot assumed while the person is on the forecast (default 5: the peak
    /// hand acceleration of an unhurried reach; see `docs/predictive-separation.md`).
    pub max_human_accel_mps2: f64,
    /// The reachable rule (default off; the continuous speed law only): S_h is the distance a
    /// joint can cover until the robot stands still starting from its **measured** speed (the
    /// fastest joint's, plus `speed_error_mps`), accelerating at `reach_accel_mps2` up to the
    /// rule's human speed (never below `human_speed_near_mps`), instead of that speed times the
    /// whole window ([`crate::speed_law::reach_distance`]). Used only while the surprise monitor
    /// is warm and no input is degraded; else the speed times the window.
    pub reachable: bool,
    /// The reachable rule's human acceleration, m/s²: never below the largest observed in the
    /// shared recordings and the sudden reach's launch (tests/it/human_accel.rs checks the
    /// default against the data).
    pub reach_accel_mps2: f64,
    /// The reachable rule's error of the measured joint speed, m/s (added to it).
    pub speed_error_mps: f64,
    /// Forecasts the surprise monitor compares with each new frame (1..=8); the predicted rule
    /// needs that many (warm monitor).
    pub surprise_history: usize,
    /// Absolute slack of the surprise monitor's spheres, m (interpolation between steps).
    pub surprise_tolerance_m: f64,
    /// The monitor's detection time in frame intervals (added to T_r + T_s for the predicted
    /// rule's horizon; default 1: every frame is checked).
    pub surprise_detection_frames: f64,
    /// Least time the ISO rule stays in force after the forecast stopped being trusted, s (at
    /// least T_r + T_s whatever this says).
    pub iso_latch_min_s: f64,
}

impl Default for SsmSettings {
    fn default() -> Self {
        Self {
            human_speed: HumanSpeedRule::Iso,
            reaction_time_s: 0.1,
            stopping_time_s: None,
            stopping_distance_m: None,
            human_speed_mps: 1.6,
            human_speed_near_mps: 2.0,
            near_distance_m: 0.5,
            hand_launch_zone: true,
            intrusion_distance_m: 0.02,
            human_uncertainty_m: 0.02,
            robot_uncertainty_m: 0.01,
            max_human_accel_mps2: 5.0,
            reachable: false,
            reach_accel_mps2: REACH_ACCEL_MPS2,
            speed_error_mps: 0.1,
            surprise_history: 4,
            surprise_tolerance_m: 0.01,
            surprise_detection_frames: 1.0,
            iso_latch_min_s: 0.0,
        }
    }
}

/// The terms of one S_p evaluation, m and m/s and s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SsmTerms {
    /// Human speed used.
    pub v_h: f64,
    /// Robot speed toward the person used.
    pub v_r: f64,
    /// Reaction time.
    pub t_r: f64,
    /// Stopping time.
    pub t_s: f64,
    /// S_h.
    pub s_h: f64,
    /// S_r.
    pub s_r: f64,
    /// S_s.
    pub s_s: f64,
    /// C.
    pub c: f64,
    /// Z_d.
    pub z_d: f64,
    /// Z_r.
    pub z_r: f64,
    /// S_p, the sum.
    pub s_p: f64,
}

impl SsmSettings {
    /// Human speed for a separation `d`, at least `measured` (NaN measured → the near speed is
    /// not enough to trust: the larger of the two ISO speeds is used).
    #[inline]
    pub fn human_speed(&self, d: f64, measured: f64) -> f64 {
        let iso = if d <= self.near_distance_m || !d.is_finite() { self.human_speed_near_mps } else { self.human_speed_mps };
        if measured.is_nan() { iso.max(self.human_speed_near_mps) } else { iso.max(measured) }
    }

    /// S_p for one link: separation `d` (m), robot speed toward the person `v_r` (m/s, clamped
    /// at 0), stopping time `t_s` (s) and stopping distance `s_s` (m), measured human speed.
    /// Non-finite inputs give `s_p = +inf` (fail safe).
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn protective_distance(&self, d: f64, v_r: f64, t_s: f64, s_s: f64, measured_v_h: f64) -> SsmTerms {
        let t_r = self.reaction_time_s;
        let t_s = self.stopping_time_s.unwrap_or(t_s);
        let s_s = self.stopping_distance_m.unwrap_or(s_s);
        let v_h = self.human_speed(d, measured_v_h);
        let v_r = if v_r.is_nan() { f64::INFINITY } else { v_r.max(0.0) };
        let s_h = v_h * (t_r + t_s);
        let s_r = v_r * t_r;
        let c = self.intrusion_distance_m;
        let z_d = self.human_uncertainty_m;
        let z_r = self.robot_uncertainty_m;
        let mut s_p = s_h + s_r + s_s + c + z_d + z_r;
        if !s_p.is_finite() {
            s_p = f64::INFINITY;
        }
        SsmTerms { v_h, v_r, t_r, t_s, s_h, s_r, s_s, c, z_d, z_r, s_p }
    }

    /// S_p for one link with a given human term `s_h` (m; the predicted rule's), robot speed
    /// toward the person `v_r`, stopping time `t_s` and distance `s_s`; `v_h` is reported as
    /// `s_h / (T_r + T_s)`. Non-finite inputs give `s_p = +inf`.
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn protective_distance_with_s_h(&self, s_h: f64, v_r: f64, t_s: f64, s_s: f64) -> SsmTerms {
        let t_r = self.reaction_time_s;
        let t_s = self.stopping_time_s.unwrap_or(t_s);
        let s_s = self.stopping_distance_m.unwrap_or(s_s);
        let v_r = if v_r.is_nan() { f64::INFINITY } else { v_r.max(0.0) };
        let s_h = if s_h.is_nan() { f64::INFINITY } else { s_h.max(0.0) };
        let s_r = v_r * t_r;
        let c = self.intrusion_distance_m;
        let z_d = self.human_uncertainty_m;
        let z_r = self.robot_uncertainty_m;
        let mut s_p = s_h + s_r + s_s + c + z_d + z_r;
        if !s_p.is_finite() {
            s_p = f64::INFINITY;
        }
        let v_h = if t_r + t_s > 0.0 { s_h / (t_r + t_s) } else { s_h };
        SsmTerms { v_h, v_r, t_r, t_s, s_h, s_r, s_s, c, z_d, z_r, s_p }
    }

    /// Checks the ranges; the error names the key and value.
    ///
    /// # Errors
    /// A message `key = value: reason`.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(format!("ssm.{k} = {v}: must be finite and >= 0")) }
        };
        pos("reaction_time_s", self.reaction_time_s)?;
        if let Some(t) = self.stopping_time_s {
            pos("stopping_time_s", t)?;
        }
        if let Some(d) = self.stopping_distance_m {
            pos("stopping_distance_m", d)?;
        }
        pos("human_speed_mps", self.human_speed_mps)?;
        pos("human_speed_near_mps", self.human_speed_near_mps)?;
        pos("near_distance_m", self.near_distance_m)?;
        pos("intrusion_distance_m", self.intrusion_distance_m)?;
        pos("human_uncertainty_m", self.human_uncertainty_m)?;
        pos("robot_uncertainty_m", self.robot_uncertainty_m)?;
        pos("max_human_accel_mps2", self.max_human_accel_mps2)?;
        pos("speed_error_mps", self.speed_error_mps)?;
        if !(self.reach_accel_mps2.is_finite() && self.reach_accel_mps2 > 0.0) {
            return Err(format!("ssm.reach_accel_mps2 = {}: must be finite and > 0", self.reach_accel_mps2));
        }
        pos("surprise_tolerance_m", self.surprise_tolerance_m)?;
        pos("iso_latch_min_s", self.iso_latch_min_s)?;
        if !(1..=crate::surprise::MAX_HISTORY).contains(&self.surprise_history) {
            return Err(format!(
                "ssm.surprise_history = {}: must be in 1..={}",
                self.surprise_history,
                crate::surprise::MAX_HISTORY
            ));
        }
        if !(self.surprise_detection_frames.is_finite() && self.surprise_detection_frames >= 1.0) {
            return Err(format!("ssm.surprise_detection_frames = {}: must be finite and >= 1", self.surprise_detection_frames));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_of_terms_matches_the_standard_example() {
        let s = SsmSettings::default();
        // Far: 1.6 m/s; T_r 0.1, T_s 0.3 → S_h 0.64; v_r 0.5 → S_r 0.05; S_s 0.1.
        let t = s.protective_distance(1.0, 0.5, 0.3, 0.1, 0.0);
        assert!((t.s_h - 0.64).abs() < 1e-12 && (t.s_r - 0.05).abs() < 1e-12);
        assert!((t.s_p - (0.64 + 0.05 + 0.1 + 0.02 + 0.02 + 0.01)).abs() < 1e-12);
        // Near: 2.0 m/s.
        assert_eq!(s.protective_distance(0.4, 0.5, 0.3, 0.1, 0.0).v_h, 2.0);
        // Measured speed wins when larger; robot moving away counts as 0.
        let t = s.protective_distance(1.0, -1.0, 0.3, 0.1, 2.5);
        assert_eq!((t.v_h, t.v_r), (2.5, 0.0));
        // Fail safe.
        assert!(s.protective_distance(1.0, f64::NAN, 0.3, 0.1, 0.0).s_p.is_infinite());
        assert!(s.protective_distance(1.0, 0.1, f64::INFINITY, 0.1, 0.0).s_p.is_infinite());
        let o = SsmSettings { stopping_time_s: Some(0.5), ..s.clone() };
        assert_eq!(o.protective_distance(1.0, 0.0, 0.3, 0.0, 0.0).t_s, 0.5);
        assert!(SsmSettings { reaction_time_s: -1.0, ..s }.validate().unwrap_err().contains("reaction_time_s"));
    }
}
