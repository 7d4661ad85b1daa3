//! Pick-and-place plan generator for the forewarn cell.
//!
//! Input → output: a [`RobotModel`] and [`PickPlaceSettings`] (pick and place points in the cell
//! frame) → a cyclic joint-space [`Plan`] sampled every `dt_s`: above pick → pick → above pick →
//! above place → place → above place → (repeat). Keyframes come from a damped-least-squares
//! inverse kinematics ([`solve_ik`]) with the tool pointing straight down; the segments between
//! keyframes are joint-space moves with quintic (minimum-jerk) time scaling, each as long as the
//! slowest joint needs at `speed_fraction` of its velocity limit.
//!
//! Used by the scenario tests and benches of the hazard stage and by `robot-sim`
//! ([`Plan::fill_state`] writes a [`RobotState`] with the current configuration, velocity and the
//! next waypoints). Building a plan allocates (a few thousand samples); [`Plan::config_at`] and
//! [`Plan::fill_state`] allocate nothing.

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector, Vector3};

use crate::geom::Vec3;
use crate::robot::{Frame, MAX_JOINTS, RobotModel};
use crate::wire::{MAX_PLAN_STEPS, RobotState};

/// Settings of the pick-and-place plan (defaults: the cell layout of the project brief).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PickPlaceSettings {
    /// Pick point (tool centre point), cell frame, m.
    pub pick: Vec3,
    /// Place point (tool centre point), cell frame, m.
    pub place: Vec3,
    /// Height of the approach points above pick and place, m.
    pub approach_height_m: f64,
    /// Fraction of the joint velocity limits the moves may use (peak), 0..1.
    pub speed_fraction: f64,
    /// Dwell at pick and at place, s.
    pub dwell_s: f64,
    /// Sample period of the plan, s.
    pub dt_s: f64,
}

impl Default for PickPlaceSettings {
    fn default() -> Self {
        Self {
            pick: [0.55, 1.95, 0.98],
            place: [0.10, 1.00, 0.98],
            approach_height_m: 0.15,
            speed_fraction: 0.3,
            dwell_s: 0.3,
            dt_s: 0.008,
        }
    }
}

/// Errors building a plan.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// Inverse kinematics found no solution within tolerance.
    #[error("no inverse-kinematics solution for {what} at {target:?} (residual {residual:.2e})")]
    Unreachable {
        /// Which keyframe.
        what: &'static str,
        /// Target tool centre point.
        target: Vec3,
        /// Remaining error norm.
        residual: f64,
    },
    /// A setting is out of range.
    #[error("plan setting `{key}` = {value}: {reason}")]
    Invalid {
        /// Key.
        key: &'static str,
        /// Value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

/// A sampled, cyclic joint-space plan.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Sample period, s.
    pub dt_s: f64,
    /// Joints used per sample.
    pub n_joints: usize,
    /// Samples; the plan repeats after the last one (which equals the first).
    pub q: Vec<[f64; MAX_JOINTS]>,
    /// Keyframes (name, configuration, time s) in plan order.
    pub keyframes: Vec<(&'static str, [f64; MAX_JOINTS], f64)>,
}

/// Tool-down inverse kinematics: joint positions that put the tool centre point at `target`
/// with the tool axis along −z, by damped least squares from `seed`. The solution stays within
/// the joint limits (clamped at every iteration).
///
/// # Errors
/// [`PlanError::Unreachable`] if the residual stays above 1e-7.
pub fn solve_ik(
    model: &RobotModel,
    target: Vec3,
    seed: &[f64; MAX_JOINTS],
    what: &'static str,
) -> Result<[f64; MAX_JOINTS], PlanError> {
    let n = model.dof().min(6);
    let mut q = *seed;
    let mut frames = [Frame::identity(); MAX_JOINTS + 1];
    let down = Vector3::new(0.0, 0.0, -1.0);
    let err_at = |q: &[f64; MAX_JOINTS], frames: &mut [Frame; MAX_JOINTS + 1]| -> SVector<f64, 6> {
        model.frames_into(q, frames);
        let f = &frames[model.dof()];
        let p = f.apply(&model.tcp);
        let z = f.r.column(2).into_owned();
        // Axis error as a difference vector: zero only when aligned (a cross product would
        // also vanish for the tool pointing up).
        let c = down - z;
        SVector::<f64, 6>::new(target[0] - p[0], target[1] - p[1], target[2] - p[2], c.x, c.y, c.z)
    };
    let mut lambda = 1e-2;
    let mut e = err_at(&q, &mut frames);
    for _ in 0..500 {
        if e.norm() < 1e-9 {
            break;
        }
        let mut jac = SMatrix::<f64, 6, 6>::zeros();
        let h = 1e-7;
        for j in 0..n {
            let mut qp = q;
            qp[j] += h;
            let ep = err_at(&qp, &mut frames);
            jac.set_column(j, &((ep - e) / h));
        }
        // Solve (JᵀJ + λI) Δ = −Jᵀ e.
        let jt = jac.transpose();
        let a = jt * jac + SMatrix::<f64, 6, 6>::identity() * lambda;
        let Some(chol) = a.cholesky() else { break };
        let dq = chol.solve(&(-(jt * e)));
        let mut qn = q;
        for j in 0..n {
            let js = &model.joints[j];
            qn[j] = (q[j] + dq[j]).clamp(js.min, js.max);
        }
        let en = err_at(&qn, &mut frames);
        if en.norm() < e.norm() {
            q = qn;
            e = en;
            lambda = (lambda * 0.3).max(1e-9);
        } else {
            lambda *= 10.0;
        }
    }
    let residual = err_at(&q, &mut frames).norm();
    if residual > 1e-7 {
        return Err(PlanError::Unreachable { what, target, residual });
    }
    Ok(q)
}

/// Quintic minimum-jerk scaling s(τ) on [0, 1].
fn smooth(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// The cyclic pick-and-place plan of the cell.
///
/// # Errors
/// [`PlanError`] for bad settings or unreachable points.
pub fn pick_and_place(model: &RobotModel, s: &PickPlaceSettings) -> Result<Plan, PlanError> {
    if !(s.dt_s.is_finite() && s.dt_s > 0.0 && s.dt_s <= 0.1) {
        return Err(PlanError::Invalid { key: "dt_s", value: s.dt_s, reason: "must be in (0, 0.1]" });
    }
    if !(s.speed_fraction.is_finite() && s.speed_fraction > 0.0 && s.speed_fraction <= 1.0) {
        return Err(PlanError::Invalid { key: "speed_fraction", value: s.speed_fraction, reason: "must be in (0, 1]" });
    }
    if !(s.dwell_s.is_finite() && s.dwell_s >= 0.0) {
        return Err(PlanError::Invalid { key: "dwell_s", value: s.dwell_s, reason: "must be >= 0" });
    }
    let up = |p: Vec3| [p[0], p[1], p[2] + s.approach_height_m];
    // Seed: shoulder pan facing the target, elbow up, tool down: the robot's own seed
    // (`RobotModel::plan_seed`, its first angle added to the target's bearing), else the UR
    // style's (at q1 = 0 the arm reaches along the base's −x).
    let base = model.base.t;
    let seed_for = |p: Vec3| {
        let phi = (p[1] - base.y).atan2(p[0] - base.x);
        let mut q = [0.0; MAX_JOINTS];
        match &model.plan_seed {
            Some(seed) => {
                for (o, v) in q.iter_mut().zip(seed) {
                    *o = *v;
                }
                q[0] += phi;
            }
            None => {
                let init = [phi - std::f64::consts::PI, -1.3, 1.9, -2.17, -std::f64::consts::FRAC_PI_2, 0.0];
                q[..6].copy_from_slice(&init);
            }
        }
        q
    };
    let above_pick = solve_ik(model, up(s.pick), &seed_for(s.pick), "above pick")?;
    let pick = solve_ik(model, s.pick, &above_pick, "pick")?;
    let above_place = solve_ik(model, up(s.place), &seed_for(s.place), "above place")?;
    let place = solve_ik(model, s.place, &above_place, "place")?;
    // (name, configuration, dwell after arriving)
    let keys: [(&'static str, [f64; MAX_JOINTS], f64); 6] = [
        ("above_pick", above_pick, 0.0),
        ("pick", pick, s.dwell_s),
        ("above_pick", above_pick, 0.0),
        ("above_place", above_place, 0.0),
        ("place", place, s.dwell_s),
        ("above_place", above_place, 0.0),
    ];
    let n = model.dof();
    let mut q = Vec::new();
    let mut keyframes = Vec::new();
    let mut t = 0.0;
    for k in 0..keys.len() {
        let (name, from, dwell) = keys[k];
        let to = keys[(k + 1) % keys.len()].1;
        keyframes.push((name, from, t));
        let mut steps_dwell = (dwell / s.dt_s).round() as usize;
        while steps_dwell > 0 {
            q.push(from);
            t += s.dt_s;
            steps_dwell -= 1;
        }
        let mut dur: f64 = 0.2;
        for j in 0..n {
            dur = dur.max(1.875 * (to[j] - from[j]).abs() / (s.speed_fraction * model.joints[j].max_velocity));
        }
        let steps = (dur / s.dt_s).ceil().max(1.0) as usize;
        for i in 0..steps {
            let a = smooth(i as f64 / steps as f64);
            let mut c = [0.0; MAX_JOINTS];
            for j in 0..n {
                c[j] = from[j] + a * (to[j] - from[j]);
            }
            q.push(c);
            t += s.dt_s;
        }
    }
    q.push(keys[0].1);
    Ok(Plan { dt_s: s.dt_s, n_joints: n, q, keyframes })
}

impl Plan {
    /// Cycle duration, s.
    pub fn duration_s(&self) -> f64 {
        (self.q.len().saturating_sub(1)) as f64 * self.dt_s
    }

    /// Configuration at time `t_s` (wrapped into the cycle), joint-linear between samples.
    ///
    /// # Allocation
    /// None.
    pub fn config_at(&self, t_s: f64, out: &mut [f64; MAX_JOINTS]) {
        let d = self.duration_s();
        if self.q.is_empty() || !(d > 0.0) || !t_s.is_finite() {
            if let Some(first) = self.q.first() {
                *out = *first;
            }
            return;
        }
        let tw = t_s.rem_euclid(d);
        let x = tw / self.dt_s;
        let i = (x.floor() as usize).min(self.q.len() - 2);
        let f = (x - i as f64).clamp(0.0, 1.0);
        let (a, b) = (&self.q[i], &self.q[i + 1]);
        for j in 0..MAX_JOINTS {
            out[j] = a[j] + f * (b[j] - a[j]);
        }
    }

    /// Writes a [`RobotState`] for time `t_s` into the plan: `q`, `qd` (central difference),
    /// and `n_plan` (≤ [`MAX_PLAN_STEPS`]) waypoints every `dt_s` starting at `t_s`, stamped
    /// `now_ns`. `status` and `robot` are left as they are.
    ///
    /// # Allocation
    /// None.
    pub fn fill_state(&self, t_s: f64, now_ns: u64, seq: u64, n_plan: usize, state: &mut RobotState) {
        let n_plan = n_plan.min(MAX_PLAN_STEPS);
        let mut a = [0.0; MAX_JOINTS];
        let mut b = [0.0; MAX_JOINTS];
        let h = self.dt_s * 0.5;
        self.config_at(t_s, &mut a);
        for j in 0..MAX_JOINTS {
            state.q[j] = a[j] as f32;
        }
        self.config_at(t_s - h, &mut a);
        self.config_at(t_s + h, &mut b);
        for j in 0..MAX_JOINTS {
            state.qd[j] = ((b[j] - a[j]) / (2.0 * h)) as f32;
        }
        for i in 0..n_plan {
            self.config_at(t_s + i as f64 * self.dt_s, &mut a);
            for j in 0..MAX_JOINTS {
                state.plan[i][j] = a[j] as f32;
            }
        }
        state.seq = seq;
        state.stamp_ns = now_ns;
        state.plan_start_ns = now_ns;
        state.plan_dt_ns = (self.dt_s * 1e9).round() as u64;
        state.n_joints = self.n_joints as u32;
        state.n_plan = n_plan as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::dist3;
    use crate::test_robot::ur5e;

    #[test]
    fn keyframes_reach_pick_and_place_with_the_tool_down() {
        let m = ur5e();
        let s = PickPlaceSettings::default();
        let plan = pick_and_place(&m, &s).unwrap();
        let mut frames = [Frame::identity(); MAX_JOINTS + 1];
        for (name, q, _) in &plan.keyframes {
            let want = match *name {
                "pick" => s.pick,
                "place" => s.place,
                "above_pick" => [s.pick[0], s.pick[1], s.pick[2] + s.approach_height_m],
                _ => [s.place[0], s.place[1], s.place[2] + s.approach_height_m],
            };
            assert!(dist3(&m.tcp_position(q), &want) < 1e-6, "{name}");
            m.frames_into(q, &mut frames);
            assert!(frames[6].r[(2, 2)] < -0.999, "{name}: tool not down");
            // Elbow above the shoulder (elbow-up solution, clear of the bench).
            assert!(frames[2].t.z > frames[1].t.z, "{name}: elbow down");
            assert!(m.within_limits(q, 0.0));
        }
        // Cyclic and smooth: consecutive samples move each joint by less than the speed limit.
        let first = plan.q.first().unwrap();
        let last = plan.q.last().unwrap();
        assert_eq!(first, last);
        for w in plan.q.windows(2) {
            for j in 0..6 {
                let v = (w[1][j] - w[0][j]).abs() / plan.dt_s;
                assert!(v <= s.speed_fraction * m.joints[j].max_velocity * 1.01, "joint {j} at {v} rad/s");
            }
        }
        assert!(plan.duration_s() > 2.0 && plan.duration_s() < 20.0, "{}", plan.duration_s());
    }

    #[test]
    fn fill_state_writes_plan_waypoints_from_now() {
        let m = ur5e();
        let plan = pick_and_place(&m, &PickPlaceSettings::default()).unwrap();
        let mut st = RobotState::default();
        // Mid-transfer (above pick → above place), where every move is under way.
        let t_mid = 0.5 * (plan.keyframes[2].2 + plan.keyframes[3].2);
        plan.fill_state(t_mid, 5_000, 3, 100, &mut st);
        assert_eq!((st.n_joints, st.n_plan, st.plan_start_ns, st.seq), (6, 100, 5_000, 3));
        let mut q = [0.0; MAX_JOINTS];
        plan.config_at(t_mid + 10.0 * plan.dt_s, &mut q);
        for j in 0..6 {
            assert!((st.plan[10][j] as f64 - q[j]).abs() < 1e-5);
            assert_eq!(st.plan[0][j], st.q[j]);
        }
        // qd agrees with the waypoint difference (the plan moves smoothly there).
        let mut moving = false;
        for j in 0..6 {
            let fd = (st.plan[1][j] - st.plan[0][j]) as f64 / plan.dt_s;
            assert!((st.qd[j] as f64 - fd).abs() < 0.05, "joint {j}: {} vs {fd}", st.qd[j]);
            moving |= fd.abs() > 1e-3;
        }
        assert!(moving, "the plan is moving mid-transfer");
    }

    #[test]
    fn unreachable_points_are_errors() {
        let m = ur5e();
        let s = PickPlaceSettings { pick: [3.0, 0.0, 0.9], ..Default::default() };
        assert!(matches!(pick_and_place(&m, &s), Err(PlanError::Unreachable { .. })));
        let s = PickPlaceSettings { dt_s: 0.0, ..Default::default() };
        assert!(matches!(pick_and_place(&m, &s), Err(PlanError::Invalid { key: "dt_s", .. })));
    }
}
