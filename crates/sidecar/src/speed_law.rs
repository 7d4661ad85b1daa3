//! The continuous speed law: the largest speed the robot may run at, per link, from ISO/TS
//! 15066's protective separation distance solved for the robot's speed.
//!
//! Input → output: what the robot is doing now ([`RobotNow`]: reaction time, its stop's onset
//! and weakest deceleration, its nominal speed fraction, the fastest request that may be in
//! force within T_r), one link's terms ([`LinkTerms`]: separation, human speed, the link's
//! nominal speed toward the person, S_s weights, the predicted rule's S_h if trusted) and the
//! robot's stopping table ([`RobotModel::stopping_at`]) → the largest speed scale `s ∈ (0, 1]`
//! whose protective distance stays within the separation ([`largest_scale`]), or `None` (STOP)
//! when no `s > 0` is admissible. Called by [`crate::hazard::HazardEngine`] once per link per
//! frame with `speed_law = "continuous"`. No allocation; a few hundred flops per link.
//!
//! # The law
//! `s` is the speed request on the wire (`speed_scale`): the fraction of the robot's nominal
//! motion (its published plan's timing). At `s` the robot's speed fraction of its velocity
//! limits is `f = s·F` (F: the fastest fraction along the published motion) and link l's speed
//! toward the person at most `s·V_l`. The robot contract (`docs/sidecar.md`): a request is in
//! force within T_r of its frame, and from then the robot slows toward it at least at the
//! stopping table's weakest deceleration `a` at its speeds ([`RobotModel::slow_down_deceleration`]). Until then it
//! may run at `r_hi` (the larger of its current scale and the requests of the last T_r).
//!
//! A request only has to keep the robot stoppable: the next evaluation, `Δ` later, may command
//! STOP, which is in force `T_r` after it. By then the robot, slowing toward `s` from `T_r` on,
//! runs at `f_at(s) = max(s·F, f_hi − a·Δ)` (or `s·F` when not slower than `r_hi`), and the
//! person, approaching at `v_h`, must not reach it before it stands still:
//!
//! ```text
//! S_p(s) = v_h · (T_r + Δ + T_s(f_at))               (S_h)
//!        + V_l · max(s, r_hi) · (T_r + Δ)            (S_r: until the stop is in force)
//!        + S_s,l(f_at) + C + Z_d + Z_r               S_s,l(f) = Σ_j θ_j(f) · w_lj
//! ```
//!
//! (`w_lj`: joint j's share of the speed × the link's distance bound to its axis.) The robot's
//! published plan is the fastest motion it may execute (its resume bound included), so by
//! `T_r + Δ` it is no faster than that motion there: `f_at` is capped at the plan's fastest
//! fraction within `T_r + Δ` (`f_cap`), and the speed in `S_r` at the link's fastest path-bound
//! speed there (`v_cap`) — a standing robot asked for full speed cannot be fast yet when the
//! next STOP can be in force, and the law checks it again at every frame as it speeds up. The request
//! is the largest `s` with `S_p(s) ≤ d`; `None` (STOP) when none ≥ [`MIN_SCALE`] is. Above `r_hi`
//! every term rises with `s`; below `r_hi − aΔ/F` S_p is flat (the robot cannot slow more within
//! Δ), so the law asks at every frame either for a speed the robot can keep or for the hardest
//! slow-down it can make — a person approaching no faster than `v_h` is followed by a slowing
//! robot, not a stop. With the predicted rule trusted, `S_h = min(v_h · (…), S_h,pred(T(s)))`:
//! the forecast's human term over the same window `T(s) = T_r + Δ + T_s(f_at(s))` as the ISO
//! term's ([`PredictedSh`]: the forecast's approach over the slots that window reaches, never
//! below the kinematic floor over it) can only lower the ISO rule's. Within the hand-launch
//! zone `max(near, v_hand · (T_r + Δ + T_s(f_at)))` the human speed is at least `v_hand` and
//! the forecast is not used. With the
//! reachable rule ([`Reach`]), `v_h · T` is the reach from the measured speed instead
//! ([`reach_distance`]: never more, equal for a person already at `v_h`).
//!
//! The steady-state form (`r_hi = 0`: nothing to slow from) is what the anticipation uses
//! ([`SteadyCurve`]): the largest speed the law allows at a separation the forecast says the
//! person will be at.

use crate::robot::{MAX_JOINTS, RobotModel};

/// Which speed law turns the separation into the request (`[hazard] speed_law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum SpeedLaw {
    /// STOP inside S_p at the current speed, SLOW on a margin ramp, with hold times: the ISO
    /// reference of `forewarn cell`.
    Ramp,
    /// The largest speed whose S_p stays within the separation, per link ([`largest_scale`]);
    /// no hold times.
    Continuous,
}

/// Steps of the scan from the top (`s = 1, 31/32, …, 1/32`).
pub const SCAN_STEPS: usize = 32;
/// Smallest request told apart from STOP.
pub const MIN_SCALE: f64 = 1e-3;
const BISECTIONS: usize = 10;

/// What the robot is doing, the same for every link of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotNow {
    /// T_r, s.
    pub t_r: f64,
    /// Δ: the time to the next evaluation that may command STOP, s.
    pub t_next: f64,
    /// Weakest deceleration of a slow-down at the robot's speeds, fraction of the velocity
    /// limits per s ([`RobotModel::slow_down_deceleration`]).
    pub decel: f64,
    /// F: the speed fraction at request 1.
    pub f_nom: f64,
    /// The fastest scale that may be in force until the request is (≥ the current one).
    pub r_hi: f64,
    /// The fastest speed fraction the robot's published motion (the fastest it may execute)
    /// reaches within `T_r + Δ`: the robot cannot be faster when the next STOP is in force,
    /// whatever it is asked for (+inf: no such bound).
    pub f_cap: f64,
    /// C + Z_d + Z_r, m.
    pub c_z: f64,
    /// A fixed T_s instead of the table's (`ssm.stopping_time_s`).
    pub t_s_override: Option<f64>,
    /// A fixed S_s instead of the table's (`ssm.stopping_distance_m`).
    pub s_s_override: Option<f64>,
}

/// One link's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkTerms {
    /// Current separation (or a lower bound), m.
    pub d: f64,
    /// Human speed toward the link, m/s.
    pub v_h: f64,
    /// The link's speed toward the person at request 1, m/s.
    pub v_nom: f64,
    /// The predicted rule's S_h as a function of the window, when trusted.
    pub s_h_pred: Option<PredictedSh>,
    /// S_s weights per joint: the joint's share of the speed × the link's distance bound, m/rad.
    pub w: [f64; MAX_JOINTS],
    /// The hand-launch zone, if it applies to the rule.
    pub launch: Option<Launch>,
    /// The link's fastest path-bound speed along the published motion within `T_r + Δ`, m/s
    /// (+inf: no such bound): S_r's speed is at most this.
    pub v_cap: f64,
    /// The reachable rule, if it applies: S_h from the measured speed (see [`reach_distance`]).
    pub reach: Option<Reach>,
}

/// Most windows a [`PredictedSh`] tells apart (slots beyond it are merged into the last, which is
/// conservative: their approach then counts from that earlier start).
pub const SH_STEPS: usize = 32;

/// The predicted rule's S_h for one link as a function of the window `t` (s from now) until the
/// robot stands still:
///
/// ```text
/// S_h,pred(t) = max( base,  v·t + ½·a·t²,  max { approach_k : start_k < t } )
/// ```
///
/// the kinematic floor (each joint's measured speed toward the link `v`, accelerating at most
/// at `a`) over the window, and the forecast's largest approach toward the link among the slots
/// the window reaches (slot k covers the person from `start_k`, the time of the slot before it).
/// Nondecreasing in `t`, so S_p stays nondecreasing in the request. At request `s` the law
/// asks it at `T(s) = T_r + Δ + T_s(f_at(s))`, the window its ISO term uses: a next-frame STOP
/// has the robot standing still by then, so the person's approach after it does not count —
/// the same argument as the ISO rule's `v_h · T(s)`. (Before, the forecast's S_h was taken over
/// the longest window for every request, and at a slow request its floor alone, `½·a·T²` with
/// the fast stop's T, exceeded the ISO rule's `v_h · T(s)`.) Non-finite inputs give +∞.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedSh {
    base: f64,
    v: f64,
    a: f64,
    start: [f64; SH_STEPS],
    approach: [f64; SH_STEPS],
    n: usize,
}

impl PredictedSh {
    /// The same S_h for every window (a pruned link's bound, or a value over the longest).
    pub fn flat(s_h: f64) -> Self {
        Self { base: s_h, v: 0.0, a: 0.0, start: [0.0; SH_STEPS], approach: [0.0; SH_STEPS], n: 0 }
    }

    /// The kinematic floor alone: `v·t + ½·a·t²` (m/s, m/s²).
    pub fn floor(v: f64, a: f64) -> Self {
        Self { base: 0.0, v, a, ..Self::flat(0.0) }
    }

    /// Adds a slot whose shapes come `approach` m closer to the link, from `start` s on. Slots
    /// come in time order; past [`SH_STEPS`] they are merged into the last one.
    pub fn push(&mut self, start: f64, approach: f64) {
        let approach = if approach.is_nan() { f64::INFINITY } else { approach };
        let start = if start.is_nan() { f64::NEG_INFINITY } else { start };
        let prev = if self.n > 0 { self.approach[self.n - 1] } else { f64::NEG_INFINITY };
        if self.n == SH_STEPS {
            self.approach[SH_STEPS - 1] = prev.max(approach);
            return;
        }
        self.start[self.n] = start;
        self.approach[self.n] = prev.max(approach);
        self.n += 1;
    }

    /// S_h over the window `t`, m.
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        let floor = self.v * t + 0.5 * self.a * t * t;
        // `max` drops a NaN: a non-finite floor or base is as large as can be (fail safe)
        if floor.is_nan() || self.base.is_nan() {
            return f64::INFINITY;
        }
        let mut s = self.base.max(floor);
        for i in 0..self.n {
            if !(self.start[i] < t) {
                break;
            }
            s = s.max(self.approach[i]);
        }
        s
    }
}

/// The reachable rule's human model for one evaluation: from its measured speed a joint
/// accelerates at most at `accel` up to the rule's human speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// The fastest joint's measured speed plus its error, m/s.
    pub u0: f64,
    /// Largest acceleration, m/s².
    pub accel: f64,
    /// Least top speed, m/s (ISO 13855's hand speed: the occupancy's speed never below it).
    pub v_min: f64,
}

/// The farthest a joint moving at `u0` now can be from where it is after `t` s, accelerating
/// at most at `accel` up to the top speed `v` (`u0` above `v` raises the top speed to `u0`):
/// `u0·t + ½·a·t²` until the top speed, then `v·t − (v − u0)²/(2a)`. Never more than `v·t`
/// (the speed rule's S_h), equal to it for `u0 ≥ v`. The bound is on the displacement's
/// length, so it holds toward any point of any link; a non-finite or non-positive input gives
/// `v·t` (the speed rule), never less.
///
/// Time-aligned: the robot's distance bound grows with t (its path-independent stop) and so
/// does this reach, so of the stop's intervals the last one, ending at standstill, is the one
/// that binds; checking each interval against the occupancy over the same interval gives the
/// same request (the test `reach_checked_interval_by_interval_binds_at_the_end`).
#[inline]
pub fn reach_distance(v: f64, u0: f64, accel: f64, t: f64) -> f64 {
    let full = v * t;
    if !(u0 >= 0.0 && u0 < v && accel > 0.0 && accel.is_finite() && t >= 0.0) {
        return if u0 > v { u0 * t } else { full };
    }
    let t1 = (v - u0) / accel;
    let r = if t <= t1 { u0 * t + 0.5 * accel * t * t } else { full - (v - u0) * (v - u0) / (2.0 * accel) };
    if r.is_finite() { r.min(full) } else { full }
}

/// The hand-launch zone of the law: within `max(near_m, v_hand · T(s))` of the link
/// (`T(s) = T_r + Δ + T_s(f_at(s))`: until the robot stands still at request `s`) the human
/// speed is at least `v_hand` and the forecast's S_h is not used — a hand launched from rest
/// there reaches the link before the robot stands still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Launch {
    /// ISO 13855's hand speed, m/s.
    pub v_hand: f64,
    /// The zone's least radius, m.
    pub near_m: f64,
}

/// One evaluation of S_p(s): the sum and whether the forecast's S_h was the smaller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Protective {
    /// S_p, m (+inf when not finite).
    pub s_p: f64,
    /// S_h came from the forecast.
    pub predicted: bool,
}

impl RobotNow {
    /// The robot's speed fraction when a STOP of the next evaluation can be in force, with
    /// request `s` in force from T_r on.
    #[inline]
    pub fn f_at(&self, s: f64) -> f64 {
        let f = s * self.f_nom;
        let f = if !(self.r_hi > s) {
            f
        } else {
            let floor = self.r_hi * self.f_nom - self.decel * self.t_next;
            if floor.is_nan() { self.r_hi * self.f_nom } else { f.max(floor) }
        };
        // NaN cap: no bound
        if self.f_cap < f { self.f_cap } else { f }
    }

    /// The law's longest window over all requests, `T_r + Δ + T_s(F)`, s.
    pub fn longest_window_s(&self, m: &RobotModel) -> f64 {
        let mut th = [0.0; MAX_JOINTS];
        let t_s = self.t_s_override.unwrap_or_else(|| m.stopping_at(self.f_nom, &mut th));
        self.t_r + self.t_next + t_s
    }
}

/// S_p(s) for one link (see the module doc). `t_s` and `theta` are the stopping table at
/// [`RobotNow::f_at`]`(s)`.
#[inline]
pub fn protective_at(rb: &RobotNow, link: &LinkTerms, s: f64, t_s: f64, theta: &[f64; MAX_JOINTS]) -> Protective {
    let t_s = rb.t_s_override.unwrap_or(t_s);
    let t_lag = rb.t_r + rb.t_next;
    let t_stop = t_lag + t_s;
    let zone = link.launch.is_some_and(|z| !(link.d > z.near_m.max(z.v_hand * t_stop)));
    let v_h = match link.launch {
        Some(z) if zone => link.v_h.max(z.v_hand),
        _ => link.v_h,
    };
    let s_h_iso = match link.reach {
        Some(r) => reach_distance(v_h.max(r.v_min), r.u0, r.accel, t_stop),
        None => v_h * t_stop,
    };
    let s_h_pred = match &link.s_h_pred {
        Some(p) if !zone => p.at(t_stop),
        _ => f64::INFINITY,
    };
    let (s_h, predicted) = if s_h_pred < s_h_iso { (s_h_pred.max(0.0), true) } else { (s_h_iso, false) };
    // a NaN speed is as fast as can be (fail safe; `max` would drop it)
    let v_nom = if link.v_nom.is_nan() { f64::INFINITY } else { link.v_nom.max(0.0) };
    let v_r = v_nom * s.max(rb.r_hi);
    let s_r = if link.v_cap < v_r { link.v_cap.max(0.0) } else { v_r } * t_lag;
    let s_s = rb.s_s_override.unwrap_or_else(|| theta.iter().zip(&link.w).map(|(a, w)| a * w).sum());
    let s_p = s_h + s_r + s_s + rb.c_z;
    Protective { s_p: if s_p.is_finite() { s_p } else { f64::INFINITY }, predicted }
}

/// The stopping table at the scan's steps, shared by every link of one evaluation.
#[derive(Debug, Clone)]
pub struct Grid {
    t_s: [f64; SCAN_STEPS + 1],
    theta: [[f64; MAX_JOINTS]; SCAN_STEPS + 1],
    f_nom: f64,
}

impl Default for Grid {
    fn default() -> Self {
        Self { t_s: [0.0; SCAN_STEPS + 1], theta: [[0.0; MAX_JOINTS]; SCAN_STEPS + 1], f_nom: f64::NAN }
    }
}

impl Grid {
    /// Fills the table at `s = i / SCAN_STEPS · F` (no-op when `f_nom` is unchanged).
    pub fn fill(&mut self, m: &RobotModel, f_nom: f64) {
        if self.f_nom.to_bits() == f_nom.to_bits() {
            return;
        }
        for i in 0..=SCAN_STEPS {
            self.t_s[i] = m.stopping_at(i as f64 / SCAN_STEPS as f64 * f_nom, &mut self.theta[i]);
        }
        self.f_nom = f_nom;
    }

    /// The stopping table at F (request 1): time and angles.
    pub fn at_one(&self) -> (f64, &[f64; MAX_JOINTS]) {
        (self.t_s[SCAN_STEPS], &self.theta[SCAN_STEPS])
    }

    /// S_p at step `i`; the table's row when the robot is at `s·F` then, else a look-up.
    #[inline]
    fn at(&self, m: &RobotModel, rb: &RobotNow, link: &LinkTerms, i: usize) -> Protective {
        let s = i as f64 / SCAN_STEPS as f64;
        if rb.f_at(s).to_bits() == (s * rb.f_nom).to_bits() && self.f_nom.to_bits() == rb.f_nom.to_bits() {
            protective_at(rb, link, s, self.t_s[i], &self.theta[i])
        } else {
            protective(m, rb, link, s)
        }
    }
}

/// S_p(s) with the stopping table looked up at [`RobotNow::f_at`]`(s)`.
#[inline]
pub fn protective(m: &RobotModel, rb: &RobotNow, link: &LinkTerms, s: f64) -> Protective {
    let mut th = [0.0; MAX_JOINTS];
    let t_s = m.stopping_at(rb.f_at(s), &mut th);
    protective_at(rb, link, s, t_s, &th)
}

/// The largest admissible request `s ∈ [MIN_SCALE, 1]` (`S_p(s) ≤ d`), or `None` (STOP) when no
/// request of at least [`MIN_SCALE`] is admissible. `grid` must be filled for `rb.f_nom`.
///
/// # Allocation
/// None.
pub fn largest_scale(m: &RobotModel, grid: &Grid, rb: &RobotNow, link: &LinkTerms) -> Option<f64> {
    let d = link.d;
    if !(d >= 0.0) {
        return None;
    }
    if grid.at(m, rb, link, SCAN_STEPS).s_p <= d {
        return Some(1.0);
    }
    let mut lo = None;
    for i in (1..SCAN_STEPS).rev() {
        if grid.at(m, rb, link, i).s_p <= d {
            lo = Some((i as f64 / SCAN_STEPS as f64, (i + 1) as f64 / SCAN_STEPS as f64));
            break;
        }
    }
    let (mut a, mut b) = match lo {
        Some(x) => x,
        None if protective(m, rb, link, MIN_SCALE).s_p <= d => (MIN_SCALE, 1.0 / SCAN_STEPS as f64),
        None => return None,
    };
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (a + b);
        if protective(m, rb, link, mid).s_p <= d {
            a = mid;
        } else {
            b = mid;
        }
    }
    Some(a)
}

/// The steady-state law of one link (no slow-down pending) at the scan's steps, as
/// `S_p(s) = v_h · A(s) + B(s)`, for the anticipation: the largest request the law will allow at
/// a separation and human speed ([`SteadyCurve::scale_at`]).
#[derive(Debug, Clone, Copy)]
pub struct SteadyCurve {
    a: [f64; SCAN_STEPS + 1],
    b: [f64; SCAN_STEPS + 1],
}

impl SteadyCurve {
    /// The curve of `link` (its `d`, `v_h`, `s_h_pred` and `launch` are not used: the caller
    /// gives [`SteadyCurve::scale_at`] the human speed at each separation).
    pub fn new(m: &RobotModel, grid: &Grid, rb: &RobotNow, link: &LinkTerms) -> Self {
        let steady = RobotNow { r_hi: 0.0, f_cap: f64::INFINITY, ..*rb };
        let mut c = SteadyCurve { a: [0.0; SCAN_STEPS + 1], b: [0.0; SCAN_STEPS + 1] };
        let base = LinkTerms { v_h: 0.0, s_h_pred: None, launch: None, v_cap: f64::INFINITY, reach: None, ..*link };
        for i in 0..=SCAN_STEPS {
            let t_s = steady.t_s_override.unwrap_or(grid.t_s[i]);
            c.a[i] = steady.t_r + steady.t_next + t_s;
            c.b[i] = grid.at(m, &steady, &base, i).s_p;
        }
        c
    }

    /// The largest `s` on the curve with `v_h · A(s) + B(s) ≤ d`, linear between steps; 0 when
    /// not even standstill is; 1 at most. Steady-state S_p rises with `s`.
    pub fn scale_at(&self, d: f64, v_h: f64) -> f64 {
        let sp = |i: usize| v_h * self.a[i] + self.b[i];
        if !(sp(0) <= d) {
            return 0.0;
        }
        if sp(SCAN_STEPS) <= d {
            return 1.0;
        }
        let (mut lo, mut hi) = (0usize, SCAN_STEPS);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if sp(mid) <= d { lo = mid } else { hi = mid }
        }
        let (p, q) = (sp(lo), sp(hi));
        let x = if q > p { ((d - p) / (q - p)).clamp(0.0, 1.0) } else { 0.0 };
        (lo as f64 + x) / SCAN_STEPS as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ur5e() -> RobotModel {
        let p = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(crate::robot::DEFAULT_ROBOT_FILE);
        RobotModel::load(&p).expect("ur5e loads")
    }

    fn setup(r_hi: f64) -> (RobotModel, Grid, RobotNow) {
        let m = ur5e();
        let rb = RobotNow {
            t_r: 0.1,
            t_next: 1.0 / 30.0,
            decel: m.slow_down_deceleration(0.3),
            f_nom: 0.3,
            r_hi,
            f_cap: f64::INFINITY,
            c_z: 0.05,
            t_s_override: None,
            s_s_override: None,
        };
        let mut g = Grid::default();
        g.fill(&m, rb.f_nom);
        (m, g, rb)
    }

    /// A predicted S_h that grows with the window: a floor and three slots.
    fn curve() -> PredictedSh {
        let mut c = PredictedSh::floor(0.3, 5.0);
        for (start, a) in [(0.0, 0.05), (0.1, 0.12), (0.3, 0.7)] {
            c.push(start, a);
        }
        c
    }

    #[test]
    fn the_predicted_s_h_grows_with_the_window_and_is_used_over_the_requests_own() {
        let c = curve();
        // nondecreasing, floor and slots as documented
        let mut last = 0.0;
        for i in 0..=60 {
            let t = i as f64 * 0.01;
            let v = c.at(t);
            assert!(v >= last, "{t}: {v} < {last}");
            let floor = 0.3 * t + 2.5 * t * t;
            let slots = [(0.0, 0.05), (0.1, 0.12), (0.3, 0.7)];
            let want = slots.iter().filter(|(s, _)| *s < t).map(|(_, a)| *a).fold(floor, f64::max);
            assert!((v - want).abs() < 1e-12, "{t}: {v} vs {want}");
            last = v;
        }
        // merged past capacity: a later, larger approach counts from the last kept start
        let mut m = PredictedSh::floor(0.0, 0.0);
        for k in 0..SH_STEPS + 5 {
            m.push(k as f64 * 0.01, if k == SH_STEPS + 4 { 1.0 } else { 0.0 });
        }
        assert_eq!(m.at((SH_STEPS - 1) as f64 * 0.01 + 1e-9), 1.0);
        // fail safe
        let mut bad = PredictedSh::floor(0.0, 0.0);
        bad.push(0.0, f64::NAN);
        assert_eq!(bad.at(0.1), f64::INFINITY);
        assert_eq!(PredictedSh::floor(f64::NAN, 0.0).at(0.1), f64::INFINITY);
        assert_eq!(PredictedSh::flat(f64::NAN).at(0.1), f64::INFINITY);
        // the law asks it over the request's own window T(s): at a slow request the window is
        // short and the forecast's S_h small, while over the longest window it is the ISO
        // rule's or more
        let (m, _, rb) = setup(0.0);
        let link = LinkTerms {
            d: 0.6,
            v_h: 1.6,
            v_nom: 0.5,
            s_h_pred: Some(c),
            w: [0.2; MAX_JOINTS],
            launch: None,
            v_cap: f64::INFINITY,
            reach: None,
        };
        let window = |s: f64| rb.t_r + rb.t_next + m.stopping_at(rb.f_at(s), &mut [0.0; MAX_JOINTS]);
        let (t_lo, t_hi) = (window(0.05), window(1.0));
        assert!(c.at(t_lo) < 1.6 * t_lo && c.at(t_hi) >= 1.6 * t_hi, "{} {} {} {}", c.at(t_lo), t_lo, c.at(t_hi), t_hi);
        let iso = LinkTerms { s_h_pred: None, ..link };
        let lo = protective(&m, &rb, &link, 0.05);
        assert!(lo.predicted);
        assert!((protective(&m, &rb, &iso, 0.05).s_p - lo.s_p - (1.6 * t_lo - c.at(t_lo))).abs() < 1e-12);
        assert_eq!(protective(&m, &rb, &link, 1.0), protective(&m, &rb, &iso, 1.0));
    }

    /// The largest admissible s of a fine scan (None: none ≥ MIN_SCALE).
    fn brute(m: &RobotModel, rb: &RobotNow, link: &LinkTerms) -> Option<f64> {
        (0..=100_000)
            .rev()
            .map(|i| i as f64 / 100_000.0)
            .filter(|s| *s >= MIN_SCALE)
            .find(|s| protective(m, rb, link, *s).s_p <= link.d)
    }

    #[test]
    fn the_request_equals_a_brute_force_scan_and_stops_exactly_where_no_speed_is_admissible() {
        let mut checked = (0, 0);
        for r_hi in [0.0, 0.2, 0.5, 1.0] {
            let (m, g, rb) = setup(r_hi);
            for v_h in [1.6, 2.0] {
                for v_nom in [0.0, 0.4, 1.5] {
                    for (pred, launch) in [
                        (None, None),
                        (Some(PredictedSh::flat(0.1)), None),
                        (Some(PredictedSh::flat(0.1)), Some(Launch { v_hand: 2.0, near_m: 0.5 })),
                        (Some(curve()), None),
                    ] {
                        for i in 0..120 {
                            let d = i as f64 * 0.01;
                            let link = LinkTerms {
                                d,
                                v_h,
                                v_nom,
                                s_h_pred: pred,
                                w: [0.3, 0.5, 0.4, 0.1, 0.1, 0.05, 0.0, 0.0],
                                launch,
                                v_cap: f64::INFINITY,
                                reach: None,
                            };
                            let got = largest_scale(&m, &g, &rb, &link);
                            let want = brute(&m, &rb, &link);
                            match (got, want) {
                                (None, None) => checked.0 += 1,
                                (Some(a), Some(b)) => {
                                    assert!((a - b).abs() <= 0.01, "d {d} v_h {v_h} v_nom {v_nom} r_hi {r_hi}: {a} vs {b}");
                                    assert!(protective(&m, &rb, &link, a).s_p <= d + 1e-12);
                                    checked.1 += 1;
                                }
                                _ => panic!("d {d} v_h {v_h} v_nom {v_nom} r_hi {r_hi} {pred:?} {launch:?}: {got:?} vs {want:?}"),
                            }
                        }
                    }
                }
            }
        }
        // both outcomes were exercised
        assert!(checked.0 > 100 && checked.1 > 100, "{checked:?}");
    }

    #[test]
    fn the_law_is_the_iso_inequality_until_the_next_stop_is_in_force() {
        // not slower than r_hi: S_p = v_h (T_r + Δ + T_s) + v_r (T_r + Δ) + S_s + C + Z
        let (m, _, rb) = setup(0.5);
        let dl = 0.1 + 1.0 / 30.0;
        let link = LinkTerms {
            d: 1.0,
            v_h: 1.6,
            v_nom: 0.8,
            s_h_pred: None,
            w: [0.2; MAX_JOINTS],
            launch: None,
            v_cap: f64::INFINITY,
            reach: None,
        };
        let mut th = [0.0; MAX_JOINTS];
        let t_s = m.stopping_at(0.6 * 0.3, &mut th);
        let s_s: f64 = th.iter().map(|a| a * 0.2).sum();
        let want = 1.6 * (dl + t_s) + 0.8 * 0.6 * dl + s_s + 0.05;
        assert!((protective(&m, &rb, &link, 0.6).s_p - want).abs() < 1e-12);
        // slower: the robot is where its slow-down gets it within Δ, and S_p is flat below that
        let floor = 0.5 * 0.3 - rb.decel / 30.0;
        assert_eq!(rb.f_at(0.1), floor);
        assert_eq!(protective(&m, &rb, &link, 0.1), protective(&m, &rb, &link, 0.01));
        let t_s = m.stopping_at(floor, &mut th);
        let s_s: f64 = th.iter().map(|a| a * 0.2).sum();
        let want = 1.6 * (dl + t_s) + 0.8 * 0.5 * dl + s_s + 0.05;
        assert!((protective(&m, &rb, &link, 0.1).s_p - want).abs() < 1e-12);
        // the forecast only lowers S_h, and a NaN separation is STOP
        let pr = LinkTerms { s_h_pred: Some(PredictedSh::flat(0.05)), ..link };
        assert!(protective(&m, &rb, &pr, 0.5).s_p < protective(&m, &rb, &link, 0.5).s_p);
        let big = LinkTerms { s_h_pred: Some(PredictedSh::flat(9.0)), ..link };
        assert_eq!(protective(&m, &rb, &big, 0.5), protective(&m, &rb, &link, 0.5));
        let (_, g, _) = setup(0.5);
        assert_eq!(largest_scale(&m, &g, &rb, &LinkTerms { d: f64::NAN, ..link }), None);
        // a person approaching no faster than v_h is followed by a slowing robot: the request
        // falls frame by frame (never below what the robot can shed in Δ) and STOP comes only
        // once the robot has all but stopped
        let (m, mut g, mut rb) = setup(1.0);
        let (mut d, mut r, mut slowed) = (2.0, 1.0, 0);
        let mut stop_at = None;
        for _ in 0..300 {
            rb.r_hi = r;
            g.fill(&m, rb.f_nom);
            let link = LinkTerms {
                d,
                v_h: 1.6,
                v_nom: 0.5,
                s_h_pred: None,
                w: [0.2; MAX_JOINTS],
                launch: None,
                v_cap: f64::INFINITY,
                reach: None,
            };
            match largest_scale(&m, &g, &rb, &link) {
                Some(s) => {
                    assert!(s >= r - rb.decel * rb.t_next / rb.f_nom - 0.01, "asked {s} from {r}");
                    if s < 1.0 {
                        slowed += 1;
                    }
                    r = s.min(1.0);
                }
                None => {
                    stop_at = Some(r);
                    break;
                }
            }
            d -= 1.0 / 30.0;
        }
        let r_stop = stop_at.expect("the person reaches the robot");
        assert!(r_stop < 0.1 && slowed > 10, "stopped at {r_stop} after {slowed} slower frames");
    }

    #[test]
    fn a_robot_that_cannot_be_fast_by_the_next_stop_is_checked_at_the_speed_it_can_reach() {
        // standing (r_hi = 0), its published motion reaching 0.05 of its limits within T_r + Δ
        // at 0.2 m/s for the link: S_p(1) is that speed's, not full speed's
        let (m, g, mut rb) = setup(0.0);
        let link = LinkTerms {
            d: 0.5,
            v_h: 1.6,
            v_nom: 1.2,
            s_h_pred: None,
            w: [0.3; MAX_JOINTS],
            launch: None,
            v_cap: f64::INFINITY,
            reach: None,
        };
        let uncapped = protective(&m, &rb, &link, 1.0).s_p;
        rb.f_cap = 0.05;
        let capped_link = LinkTerms { v_cap: 0.2, ..link };
        let capped = protective(&m, &rb, &capped_link, 1.0).s_p;
        let mut th = [0.0; MAX_JOINTS];
        let t_s = m.stopping_at(0.05, &mut th);
        let dl = 0.1 + 1.0 / 30.0;
        let want = 1.6 * (dl + t_s) + 0.2 * dl + th.iter().map(|a| a * 0.3).sum::<f64>() + 0.05;
        assert!((capped - want).abs() < 1e-12 && capped < uncapped, "{capped} vs {want}, uncapped {uncapped}");
        // so the request is full speed at a separation where the uncapped law slows it
        let d = 0.5 * (capped + uncapped);
        assert_eq!(largest_scale(&m, &g, &rb, &LinkTerms { d, ..capped_link }), Some(1.0));
        rb.f_cap = f64::INFINITY;
        assert!(largest_scale(&m, &g, &rb, &LinkTerms { d, ..link }).is_some_and(|s| s < 1.0));
    }

    /// A link at 2 m/s of human speed and 1 m/s of its own, no forecast, zone, cap or reach.
    fn plain_link() -> LinkTerms {
        LinkTerms {
            d: 0.0,
            v_h: 2.0,
            v_nom: 1.0,
            s_h_pred: None,
            w: [0.3; MAX_JOINTS],
            launch: None,
            v_cap: f64::INFINITY,
            reach: None,
        }
    }

    #[test]
    fn the_steady_curve_matches_the_law_without_a_slow_down() {
        let (m, g, rb) = setup(0.0);
        let link = plain_link();
        let c = SteadyCurve::new(&m, &g, &rb, &link);
        for i in 0..150 {
            let d = i as f64 * 0.01;
            let want = largest_scale(&m, &g, &rb, &LinkTerms { d, ..link }).unwrap_or(0.0);
            let got = c.scale_at(d, 2.0);
            assert!((got - want).abs() <= 0.02, "d {d}: {got} vs {want}");
        }
    }

    /// The reach by numeric integration: speed min(v, u0 + a·τ) (or u0 above v), 1 µs steps.
    fn reach_numeric(v: f64, u0: f64, a: f64, t: f64) -> f64 {
        let n = (t * 1e6).round() as usize;
        let h = t / n.max(1) as f64;
        (0..n).map(|i| (u0 + a * (i as f64 + 0.5) * h).min(v.max(u0)) * h).sum()
    }

    #[test]
    fn reach_is_the_integral_of_the_bounded_speed_and_never_more_than_the_speed_rule() {
        for &(v, u0, a) in
            &[(2.0, 0.0, 240.0), (2.0, 0.1, 20.0), (2.0, 1.5, 50.0), (2.0, 2.0, 20.0), (2.0, 3.0, 20.0), (2.5, 0.3, 5.0)]
        {
            let mut prev = 0.0;
            for i in 0..=60 {
                let t = i as f64 * 0.01;
                let r = reach_distance(v, u0, a, t);
                let want = reach_numeric(v, u0, a, t);
                assert!((r - want).abs() < 1e-6, "v {v} u0 {u0} a {a} t {t}: {r} vs {want}");
                assert!(r <= v.max(u0) * t + 1e-12 && r >= prev, "bounded by the speed rule and growing");
                prev = r;
            }
        }
        // the speed rule exactly, never less, on anything not finite or out of range
        assert_eq!(reach_distance(2.0, f64::NAN, 20.0, 0.5), 1.0);
        assert_eq!(reach_distance(2.0, 0.0, f64::NAN, 0.5), 1.0);
        assert_eq!(reach_distance(2.0, 0.0, 0.0, 0.5), 1.0);
        assert_eq!(reach_distance(2.0, 0.0, f64::INFINITY, 0.5), 1.0);
        assert_eq!(reach_distance(2.0, -1.0, 20.0, 0.5), 1.0);
        assert_eq!(reach_distance(2.0, f64::INFINITY, 20.0, 0.5), f64::INFINITY);
    }

    /// The time-aligned check of the reachable rule, written out: the robot's stop from request
    /// `s` split into 64 intervals, each interval's distance bound (S_r until T_r + Δ, then the
    /// stop's share) against the reach at that interval's end — the request it admits equals
    /// the law's, whose S_p is the last interval's (both bounds grow with time).
    #[test]
    fn reach_checked_interval_by_interval_binds_at_the_end() {
        let (m, g, rb) = setup(0.0);
        let reach = Some(Reach { u0: 0.2, accel: 30.0, v_min: 2.0 });
        let link = LinkTerms { reach, ..plain_link() };
        let aligned_ok = |s: f64, d: f64| {
            let mut th = [0.0; MAX_JOINTS];
            let t_s = m.stopping_at(rb.f_at(s), &mut th);
            let (t_lag, t_end) = (rb.t_r + rb.t_next, rb.t_r + rb.t_next + t_s);
            let s_s: f64 = th.iter().zip(&link.w).map(|(a, w)| a * w).sum();
            (1..=64).all(|k| {
                let t = t_end * k as f64 / 64.0;
                // the robot's bound by t: its speed until the stop is in force, then at most the
                // stop's whole distance (a path-independent stop: no shape within it is known)
                let robot = link.v_nom * s * t.min(t_lag) + if t > t_lag { s_s } else { 0.0 };
                let human = reach_distance(2.0, 0.2, 30.0, t);
                d - robot - human >= rb.c_z
            })
        };
        let mut n = 0;
        for i in 0..120 {
            let d = 0.3 + i as f64 * 0.01;
            let law = largest_scale(&m, &g, &rb, &LinkTerms { d, ..link });
            // the largest s the interval check admits, by a fine scan
            let scan = (1..=2000).rev().map(|k| k as f64 / 2000.0).find(|&s| aligned_ok(s, d));
            match (law, scan) {
                (Some(a), Some(b)) => {
                    assert!((a - b).abs() <= 0.01, "d {d}: law {a}, interval check {b}");
                    n += 1;
                }
                (None, None) => {}
                (a, b) => assert!(a.unwrap_or(0.0) < 0.01 && b.unwrap_or(0.0) < 0.01, "d {d}: {a:?} vs {b:?}"),
            }
        }
        assert!(n > 20, "the two agree over a range of separations where the robot may move ({n})");
        // and the reach buys separation: at the same d the reachable rule admits more than the
        // speed rule wherever the speed rule slows
        let d = 0.9;
        let speed = largest_scale(&m, &g, &rb, &LinkTerms { d, reach: None, ..link }).unwrap_or(0.0);
        let reach = largest_scale(&m, &g, &rb, &LinkTerms { d, ..link }).unwrap_or(0.0);
        assert!(reach >= speed, "{reach} vs {speed}");
    }
}
