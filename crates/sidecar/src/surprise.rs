//! The surprise monitor: do the forecasts made for *now* agree with what is observed now?
//!
//! Input → output: each new [`Forecast`] of one person (its current, observed pose and its
//! predicted steps) → a [`Check`]: whether every observed joint lies inside the spheres that the
//! last few forecasts drew for this moment, whether the monitor has seen enough forecasts to
//! say so (warm), and the joints' measured velocities. Called by
//! [`crate::hazard::HazardEngine::evaluate`] once per pose frame; a heartbeat (the same
//! forecast again) changes nothing.
//!
//! # What is compared
//! The monitor keeps the first [`MAX_STEPS`] steps of the last `history` forecasts (positions,
//! 1-σ spread and reach bound per joint; step i of a forecast stamped t is at t + (i+1)·dt). When
//! a new frame arrives at time `now`, each kept forecast made at `t < now` is evaluated at `now`
//! (linear between its current pose and its steps, the same interpolation the hazard shapes
//! assume between slots), and each joint observed in the new frame is **surprising** when
//!
//! ```text
//! |observed − predicted| > z · sqrt(σ_pred² + σ_obs²) + reach_pred + reach_obs + tolerance
//! ```
//!
//! with σ_obs the tracking spread of the observation (`Forecast::current_sigma`). This is the
//! sphere the hazard stage drew for that joint and moment (without its body margin, which is
//! the body's size, not uncertainty), widened by the observation's own noise. A surprise means
//! the person left the space the trusted forecast promised; the hazard stage then falls back to
//! the ISO rule at once (see [`crate::hazard`], "Predictive separation").
//!
//! # Detection time
//! Every new frame is checked against the forecasts made for its time, so a person who leaves a
//! forecast's sphere is seen in the first frame that shows it: within one frame interval of
//! leaving it, plus the frame's own age (part of the reaction time T_r). The hazard stage counts
//! `detection_frames` frame intervals (measured here, [`SurpriseMonitor::frame_interval_s`])
//! as the monitor's detection time.
//!
//! # Velocity
//! The monitor also keeps the observed poses, from which [`Check::velocity_toward`] gives each
//! joint's measured speed toward a point: the larger of the last frame's finite difference and
//! the difference over up to [`VELOCITY_SPAN`] frames (responsive and smoothed; the larger is
//! the conservative one).
//!
//! # Cost and allocation
//! Fixed-size storage (`MAX_HISTORY` × `MAX_STEPS` × 10 joints); O(history × 10) per frame; no
//! allocation, no panic.

use crate::forecast::Forecast;
use crate::skeleton::{NUM_JOINTS, Pose, Vec3, dist3};

/// Most forecasts the monitor keeps.
pub const MAX_HISTORY: usize = 8;
/// Steps kept of each forecast (enough to reach `now` from the oldest one at the model rate,
/// and a few frames of a slower stream).
pub const MAX_STEPS: usize = 2 * MAX_HISTORY;
/// Frames spanned by the smoothed velocity estimate.
pub const VELOCITY_SPAN: usize = 3;

/// Settings of the monitor (part of [`crate::ssm::SsmSettings`], keys `surprise_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurpriseSettings {
    /// Forecasts compared with each new frame (1..=[`MAX_HISTORY`]); the monitor is warm when
    /// it has this many.
    pub history: usize,
    /// z of the spheres compared (the hazard shapes' z).
    pub z: f64,
    /// Absolute slack, m: resampling and interpolation between forecast steps.
    pub tolerance_m: f64,
}

/// One stored forecast (the first steps only).
#[derive(Debug, Clone, Copy)]
struct Kept {
    stamp_ns: u64,
    dt_s: f64,
    steps: usize,
    current: Pose,
    current_sigma: [f64; NUM_JOINTS],
    current_reach: [f64; NUM_JOINTS],
    pos: [Pose; MAX_STEPS],
    sigma: [[f64; NUM_JOINTS]; MAX_STEPS],
    reach: [[f64; NUM_JOINTS]; MAX_STEPS],
}

const EMPTY_POSE: Pose = [[0.0; 3]; NUM_JOINTS];
const EMPTY: Kept = Kept {
    stamp_ns: 0,
    dt_s: 0.0,
    steps: 0,
    current: EMPTY_POSE,
    current_sigma: [0.0; NUM_JOINTS],
    current_reach: [0.0; NUM_JOINTS],
    pos: [EMPTY_POSE; MAX_STEPS],
    sigma: [[0.0; NUM_JOINTS]; MAX_STEPS],
    reach: [[0.0; NUM_JOINTS]; MAX_STEPS],
};

/// The result of checking one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Check {
    /// The frame was new (a heartbeat repeats the previous check).
    pub new_frame: bool,
    /// Forecasts the frame was compared with.
    pub compared: usize,
    /// The monitor has compared the frame with `history` forecasts.
    pub warm: bool,
    /// Some observed joint lay outside a kept forecast's sphere for this moment.
    pub surprise: bool,
    /// Bit j = joint j was surprising.
    pub joints: u32,
    /// Largest excess over the sphere, m (≤ 0 when nothing was surprising).
    pub worst_excess_m: f64,
    /// Velocity per joint from the last frame interval, m/s (zero without one).
    pub v_last: [Vec3; NUM_JOINTS],
    /// Velocity per joint over up to [`VELOCITY_SPAN`] frames, m/s.
    pub v_span: [Vec3; NUM_JOINTS],
}

impl Check {
    /// No frame checked yet.
    pub const NONE: Check = Check {
        new_frame: false,
        compared: 0,
        warm: false,
        surprise: false,
        joints: 0,
        worst_excess_m: f64::NEG_INFINITY,
        v_last: [[0.0; 3]; NUM_JOINTS],
        v_span: [[0.0; 3]; NUM_JOINTS],
    };

    /// Joint `j`'s measured speed toward `target` (the larger of the two estimates' components
    /// along the direction from the joint at `from` to `target`), m/s, at least 0. A joint at
    /// the target moves toward it at its full speed.
    pub fn velocity_toward(&self, j: usize, from: &Vec3, target: &Vec3) -> f64 {
        let (Some(a), Some(b)) = (self.v_last.get(j), self.v_span.get(j)) else { return 0.0 };
        let d = [target[0] - from[0], target[1] - from[1], target[2] - from[2]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let along = |v: &Vec3| {
            if n > 1e-9 {
                (v[0] * d[0] + v[1] * d[1] + v[2] * d[2]) / n
            } else {
                (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
            }
        };
        let s = along(a).max(along(b));
        // NaN (a non-finite pose) must count as fast, never as still
        if s.is_nan() { f64::INFINITY } else { s.max(0.0) }
    }

    /// The largest measured speed of any joint, m/s (an upper bound of every
    /// [`Check::velocity_toward`]).
    pub fn max_speed(&self) -> f64 {
        let mut m: f64 = 0.0;
        for v in self.v_last.iter().chain(self.v_span.iter()) {
            let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if !(s <= m) {
                m = if s.is_nan() { f64::INFINITY } else { s };
            }
        }
        m
    }
}

/// The monitor for one person (see the module doc).
#[derive(Debug, Clone)]
pub struct SurpriseMonitor {
    settings: SurpriseSettings,
    kept: [Kept; MAX_HISTORY],
    /// Index of the newest kept forecast.
    head: usize,
    len: usize,
    last: Check,
    interval_s: f64,
}

impl SurpriseMonitor {
    /// A cold monitor. `history` is clamped to 1..=[`MAX_HISTORY`].
    pub fn new(settings: SurpriseSettings) -> Self {
        let settings = SurpriseSettings { history: settings.history.clamp(1, MAX_HISTORY), ..settings };
        Self { settings, kept: [EMPTY; MAX_HISTORY], head: 0, len: 0, last: Check::NONE, interval_s: 0.0 }
    }

    /// Forgets every kept forecast (a new person, a gap).
    ///
    /// # Allocation
    /// None.
    pub fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
        self.last = Check::NONE;
        self.interval_s = 0.0;
    }

    /// The measured interval between the last two frames, s (0 before two frames).
    pub fn frame_interval_s(&self) -> f64 {
        self.interval_s
    }

    /// The check of the newest frame.
    pub fn last(&self) -> &Check {
        &self.last
    }

    fn kept_back(&self, back: usize) -> Option<&Kept> {
        if back >= self.len {
            return None;
        }
        self.kept.get((self.head + MAX_HISTORY - back) % MAX_HISTORY)
    }

    /// Checks the forecast's observed pose against the kept forecasts for its time, then keeps
    /// the forecast. A forecast without steps, or not newer than the last one, changes nothing
    /// but the `new_frame` flag of the returned check (a forecast without steps also resets).
    ///
    /// # Allocation
    /// None.
    pub fn observe(&mut self, f: &Forecast) -> &Check {
        let now = f.pose_stamp_ns;
        let newest = self.kept_back(0).map(|k| k.stamp_ns);
        if f.steps == 0 {
            self.reset();
            return &self.last;
        }
        if newest.is_some_and(|t| now <= t) {
            self.last.new_frame = false;
            return &self.last;
        }
        let mut c = Check { new_frame: true, ..Check::NONE };
        let z = self.settings.z;
        let tol = self.settings.tolerance_m;
        for back in 0..self.len.min(self.settings.history) {
            let Some(k) = self.kept_back(back) else { break };
            let Some((pos, sig, rch)) = k.at(now) else { continue };
            c.compared += 1;
            for j in 0..NUM_JOINTS {
                if f.valid_joints & (1 << j) == 0 {
                    continue;
                }
                let (Some(o), Some(p)) = (f.current.get(j), pos.get(j)) else { continue };
                let so = f.current_sigma.get(j).copied().unwrap_or(0.0);
                let ro = f.current_reach.get(j).copied().unwrap_or(0.0);
                let sp = sig.get(j).copied().unwrap_or(0.0);
                let rp = rch.get(j).copied().unwrap_or(0.0);
                let bound = z * (sp * sp + so * so).sqrt() + rp + ro + tol;
                let excess = dist3(o, p) - bound;
                // NaN anywhere is a surprise
                if !(excess <= 0.0) {
                    c.surprise = true;
                    c.joints |= 1 << j;
                }
                if !(excess <= c.worst_excess_m) {
                    c.worst_excess_m = if excess.is_nan() { f64::INFINITY } else { excess };
                }
            }
        }
        c.warm = c.compared >= self.settings.history;
        // velocities from the kept current poses
        let mut interval = self.interval_s;
        if let Some(prev) = self.kept_back(0) {
            let dt = now.saturating_sub(prev.stamp_ns) as f64 * 1e-9;
            if dt > 0.0 {
                interval = dt;
                c.v_last = velocity(&f.current, &prev.current, dt);
            }
        }
        self.interval_s = interval;
        let span_back = (VELOCITY_SPAN - 1).min(self.len.saturating_sub(1));
        if let Some(old) = self.kept_back(span_back) {
            let dt = now.saturating_sub(old.stamp_ns) as f64 * 1e-9;
            if dt > 0.0 {
                c.v_span = velocity(&f.current, &old.current, dt);
            }
        }
        self.keep(f);
        self.last = c;
        &self.last
    }

    fn keep(&mut self, f: &Forecast) {
        self.head = (self.head + 1) % MAX_HISTORY;
        self.len = (self.len + 1).min(MAX_HISTORY);
        let Some(k) = self.kept.get_mut(self.head) else { return };
        k.stamp_ns = f.pose_stamp_ns;
        k.dt_s = f.dt_s;
        k.current = f.current;
        k.current_sigma = f.current_sigma;
        k.current_reach = f.current_reach;
        let n = f.steps.min(f.positions.len()).min(f.sigma.len()).min(f.reach.len()).min(MAX_STEPS);
        k.steps = n;
        for i in 0..n {
            if let (Some(p), Some(s), Some(r)) = (f.positions.get(i), f.sigma.get(i), f.reach.get(i)) {
                k.pos[i] = *p;
                k.sigma[i] = *s;
                k.reach[i] = *r;
            }
        }
    }
}

impl Kept {
    /// The forecast evaluated at `now_ns` (linear between its current pose and its steps);
    /// `None` when `now` is not after the forecast or beyond its kept steps.
    fn at(&self, now_ns: u64) -> Option<(Pose, [f64; NUM_JOINTS], [f64; NUM_JOINTS])> {
        if now_ns <= self.stamp_ns || !(self.dt_s > 0.0) || self.steps == 0 {
            return None;
        }
        // u = 0 at the forecast's own time, u = i + 1 at step i
        let u = (now_ns - self.stamp_ns) as f64 * 1e-9 / self.dt_s;
        if !(u <= self.steps as f64) {
            return None;
        }
        let i1 = (u.ceil() as usize).clamp(1, self.steps);
        let w = u - (i1 - 1) as f64;
        let (p0, s0, r0) = if i1 == 1 {
            (&self.current, &self.current_sigma, &self.current_reach)
        } else {
            (self.pos.get(i1 - 2)?, self.sigma.get(i1 - 2)?, self.reach.get(i1 - 2)?)
        };
        let (p1, s1, r1) = (self.pos.get(i1 - 1)?, self.sigma.get(i1 - 1)?, self.reach.get(i1 - 1)?);
        let mut p = EMPTY_POSE;
        let mut s = [0.0; NUM_JOINTS];
        let mut r = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                p[j][v] = p0[j][v] + w * (p1[j][v] - p0[j][v]);
            }
            // the larger of the two spreads: the sphere between two slots is at least as wide
            // as the narrower end; taking the wider keeps false alarms down without ever
            // narrowing a sphere below the forecast's own
            s[j] = s0[j].max(s1[j]);
            r[j] = r0[j].max(r1[j]);
        }
        Some((p, s, r))
    }
}

fn velocity(a: &Pose, b: &Pose, dt: f64) -> [Vec3; NUM_JOINTS] {
    let mut v = [[0.0; 3]; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        for k in 0..3 {
            v[j][k] = (a[j][k] - b[j][k]) / dt;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 60.0;

    /// A forecast stamped at frame `i` whose joints sit at `x(i)` now and move at `vx` m/s
    /// along x in its steps, spread `sigma`.
    fn forecast(i: u64, x: f64, vx: f64, sigma: f64) -> Forecast {
        let mut f = Forecast::with_capacity(60);
        f.pose_stamp_ns = 1_000_000_000 + (i as f64 * DT * 1e9).round() as u64;
        f.dt_s = DT;
        f.steps = 60;
        f.valid_joints = crate::wire::ALL_JOINTS_VALID;
        for j in 0..NUM_JOINTS {
            f.current[j] = [x, j as f64 * 0.1, 1.0];
        }
        f.current_sigma = [0.01; NUM_JOINTS];
        for s in 0..60 {
            for j in 0..NUM_JOINTS {
                f.positions[s][j] = [x + vx * (s + 1) as f64 * DT, j as f64 * 0.1, 1.0];
            }
            f.sigma[s] = [sigma; NUM_JOINTS];
            f.reach[s] = [0.0; NUM_JOINTS];
        }
        f
    }

    fn monitor() -> SurpriseMonitor {
        SurpriseMonitor::new(SurpriseSettings { history: 4, z: 3.0, tolerance_m: 0.01 })
    }

    #[test]
    fn a_person_on_the_forecast_is_no_surprise_and_the_monitor_warms_up() {
        let mut m = monitor();
        for i in 0..10 {
            let c = *m.observe(&forecast(i, 0.5 * i as f64 * DT, 0.5, 0.005));
            assert!(!c.surprise, "frame {i}: {c:?}");
            assert_eq!(c.warm, i >= 4, "frame {i}");
            assert_eq!(c.compared, (i as usize).min(4));
        }
        // velocity: 0.5 m/s along x, toward +x
        let c = m.last();
        assert!((c.velocity_toward(0, &[0.0, 0.0, 1.0], &[5.0, 0.0, 1.0]) - 0.5).abs() < 1e-6);
        assert_eq!(c.velocity_toward(0, &[0.0, 0.0, 1.0], &[-5.0, 0.0, 1.0]), 0.0);
        assert!((m.frame_interval_s() - DT).abs() < 1e-6);
    }

    #[test]
    fn leaving_the_forecast_is_seen_in_the_first_frame_that_shows_it() {
        let mut m = monitor();
        // the forecasts say "stays"; the person stays for 6 frames, then moves at 2 m/s
        for i in 0..6 {
            assert!(!m.observe(&forecast(i, 0.0, 0.0, 0.005)).surprise);
        }
        // one frame at 2 m/s: 3.3 cm, against a bound of 3·sqrt(0.005² + 0.01²) + 0.01 = 4.4 cm
        let c = *m.observe(&forecast(6, 2.0 * DT, 0.0, 0.005));
        assert!(!c.surprise, "{c:?}");
        // the second frame: 6.7 cm from where every forecast put the person
        let c = *m.observe(&forecast(7, 4.0 * DT, 0.0, 0.005));
        assert!(c.surprise && c.joints == crate::wire::ALL_JOINTS_VALID, "{c:?}");
        assert!(c.worst_excess_m > 0.0);
        // and the velocity says 2 m/s toward +x
        assert!((c.velocity_toward(3, &[0.0, 0.0, 0.0], &[1.0, 0.0, 0.0]) - 2.0).abs() < 1e-6);
    }

    #[test]
    fn heartbeats_repeat_the_last_check_and_bad_input_is_a_surprise() {
        let mut m = monitor();
        for i in 0..5 {
            m.observe(&forecast(i, 0.0, 0.0, 0.005));
        }
        let f = forecast(4, 0.0, 0.0, 0.005);
        let c = *m.observe(&f);
        assert!(!c.new_frame && c.warm);
        let mut bad = forecast(5, 0.0, 0.0, 0.005);
        bad.current[2][1] = f64::NAN;
        let c = *m.observe(&bad);
        assert!(c.surprise && c.joints & (1 << 2) != 0);
        assert!(c.max_speed().is_infinite());
        // a forecast without steps resets: cold again
        let mut none = forecast(6, 0.0, 0.0, 0.005);
        none.steps = 0;
        m.observe(&none);
        assert!(!m.observe(&forecast(7, 0.0, 0.0, 0.005)).warm);
    }

    #[test]
    fn unobserved_joints_are_not_compared() {
        let mut m = monitor();
        for i in 0..5 {
            m.observe(&forecast(i, 0.0, 0.0, 0.005));
        }
        let mut f = forecast(5, 0.0, 0.0, 0.005);
        f.current[9] = [3.0, 3.0, 3.0];
        f.valid_joints &= !(1 << 9);
        assert!(!m.observe(&f).surprise);
    }
}
