//! Hazard detection on replayed real motion next to the simulated cobot.
//!
//! Input → output: held-out cycles, a forecaster per cycle with its calibrated spreads, the
//! robot model and its pick-and-place plan → per pipeline a [`HazardScore`] against the truth
//! of [`super::hazard_score`]. Called by [`crate::eval`] after the SEE runs.
//!
//! # Scenario
//! * The cell of the project: the robot on the bench across from the person, its plan between
//!   the pick point and the hand-over (place) point of [`PickPlaceSettings::default`]
//!   ([`crate::plan`]).
//! * Each held-out cycle (already placed at the bench edge facing +y) is shifted in x/y so that
//!   the right hand's farthest point from its start lands on the hand-over point's (x, y) moved
//!   by one of [`REACH_OFFSETS_M`] (on it, 0.30 m and 0.60 m short of it towards the person):
//!   the reach meets the robot's path, grazes it, or stays clear; heights stay as recorded.
//! * Each placement is replayed [`PHASES`] times, with the robot's plan started at 0 and ½ of
//!   its period, so the same reach meets the robot at different moments (some contacts, some
//!   misses). The separation therefore varies within and between scenarios.
//! * Pipelines, each a fresh [`HazardEngine`] (default settings, sphere z = the calibration z):
//!   **forecast** (the forecaster under test, spreads calibrated leave-one-person-out),
//!   **constant velocity** (the same engine fed constant-velocity forecasts, spreads calibrated
//!   the same way on its own residuals), and **SSM only** (a one-step forecast of the current
//!   pose with the tracking spread: the engine's separation-vs-S_p check without prediction).
//! * A frame is **flagged** when the level is not CLEAR (SLOW or STOP); the scores for STOP
//!   alone are reported next to them (`*_stop`).
//!
//! Cost: one engine evaluation per frame and pipeline, plus the truth (O(K · links) per frame).

use crate::forecast::Forecast;
use crate::hazard::{HazardEngine, HazardSettings};
use crate::plan::{PickPlaceSettings, Plan};
use crate::robot::{MAX_JOINTS, MAX_LINKS, RobotModel};
use crate::skeleton::{Joint, NUM_JOINTS, Pose, dist3};
use crate::wire::{ALL_JOINTS_VALID, HazardFlags, Level, RobotState, reason};

use super::forecasters::Forecaster;
use super::hazard_score::{self, HazardScore, RobotTrack, TruthCapsule};
use super::metrics::{self, Calibration};

/// Robot phase offsets (fractions of the plan period) per replayed cycle.
pub const PHASES: [f64; 2] = [0.0, 0.5];

/// Where the reach's far point lands relative to the hand-over point (x, y), m.
pub const REACH_OFFSETS_M: [[f64; 2]; 3] = [[0.0, 0.0], [0.0, -0.30], [0.0, -0.60]];

/// The reach targets of the scenarios: the plan's hand-over point moved by each offset.
pub fn reach_targets() -> Vec<[f64; 2]> {
    let p = PickPlaceSettings::default().place;
    REACH_OFFSETS_M.iter().map(|o| [p[0] + o[0], p[1] + o[1]]).collect()
}

/// The robot and its plan as a [`RobotTrack`].
pub struct PlanTrack<'a> {
    /// Robot model.
    pub model: &'a RobotModel,
    /// Its plan.
    pub plan: &'a Plan,
}

impl RobotTrack for PlanTrack<'_> {
    fn links_at(&self, t_s: f64, out: &mut Vec<TruthCapsule>) {
        out.clear();
        let mut q = [0.0; MAX_JOINTS];
        self.plan.config_at(t_s, &mut q);
        let mut caps = [crate::robot::Capsule::default(); MAX_LINKS];
        self.model.capsules_into(&q[..self.model.dof()], &mut caps);
        for c in caps.iter().take(self.model.n_links()) {
            out.push(TruthCapsule { a: c.a, b: c.b, r: c.r });
        }
    }
}

/// Shifts a cycle in x/y so the right hand's farthest point from its start lands on `target`.
pub fn place_reach(frames: &[Pose], target_xy: [f64; 2]) -> Vec<Pose> {
    let h = Joint::RHand as usize;
    let Some(start) = frames.first().map(|f| f[h]) else { return Vec::new() };
    let far = frames.iter().map(|f| f[h]).max_by(|a, b| dist3(a, &start).total_cmp(&dist3(b, &start))).unwrap_or(start);
    let (dx, dy) = (target_xy[0] - far[0], target_xy[1] - far[1]);
    frames
        .iter()
        .map(|f| {
            let mut q = *f;
            for p in q.iter_mut() {
                p[0] += dx;
                p[1] += dy;
            }
            q
        })
        .collect()
}

/// Which pipeline a flag sequence comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pipeline {
    /// The engine fed a forecaster's forecasts with calibrated spreads.
    Forecast,
    /// The engine fed the current pose only (steps = 1): SSM without prediction.
    SsmOnly,
}

/// Runs one pipeline over one placed cycle and one robot phase; returns the level per frame.
#[allow(clippy::too_many_arguments)]
pub fn flags_for_cycle(
    engine: &mut HazardEngine,
    plan: &Plan,
    frames: &[Pose],
    pad: usize,
    k: usize,
    rate_hz: f64,
    t0_s: f64,
    f: Option<(&mut dyn Forecaster, &Calibration)>,
    pipeline: Pipeline,
) -> Vec<Level> {
    engine.reset();
    let dt = 1.0 / rate_hz;
    let mut fc = Forecast::with_capacity(k);
    let mut state = RobotState::default();
    let mut out_flags = HazardFlags::default();
    let mut flags = vec![Level::Clear; frames.len()];
    let base_ns: u64 = 10_000_000_000;
    let mut step_frame = |t: usize, pos: &[Pose], sig: &[[f64; NUM_JOINTS]], steps: usize, engine: &mut HazardEngine| {
        let stamp = base_ns + ((t + pad) as f64 * dt * 1e9).round() as u64;
        fc.person = 0;
        fc.pose_seq = (t + pad) as u64 + 1;
        fc.pose_stamp_ns = stamp;
        fc.dt_s = dt;
        fc.steps = steps;
        fc.current = frames[t];
        fc.current_sigma = [0.01; NUM_JOINTS];
        let n = steps.min(k);
        fc.positions[..n].copy_from_slice(&pos[..n]);
        fc.sigma[..n].copy_from_slice(&sig[..n]);
        fc.reasons = 0;
        fc.valid_joints = ALL_JOINTS_VALID;
        plan.fill_state(t0_s + t as f64 * dt, stamp, (t + pad) as u64 + 1, 128, &mut state);
        engine.evaluate(&fc, Some(&state), stamp, &mut out_flags);
        Level::from_u32(out_flags.level)
    };
    match (pipeline, f) {
        (Pipeline::Forecast, Some((fore, cal))) => {
            let mut sig = vec![[0.0; NUM_JOINTS]; k];
            let mut poses: Vec<(usize, Vec<Pose>, Vec<[f64; NUM_JOINTS]>)> = Vec::new();
            metrics::drive(fore, frames, pad, k, |t, out, s| {
                for st in 0..k {
                    sig[st] = cal.apply(st, s.map(|x| &x[st]));
                }
                poses.push((t, out.to_vec(), sig.clone()));
            });
            for (t, pos, sg) in poses {
                flags[t] = step_frame(t, &pos, &sg, k, engine);
            }
        }
        _ => {
            for t in 0..frames.len() {
                let pos = [frames[t]];
                let sg = [[0.01; NUM_JOINTS]];
                flags[t] = step_frame(t, &pos, &sg, 1, engine);
            }
        }
    }
    let _ = reason::PREDICTED_CONTACT;
    flags
}

/// Hazard settings used by the evaluation: the forecast scored as a contact warning — the
/// predicted-contact search on the ramp rule (not the sidecar's default, which runs without
/// it) — with sphere z = `z`.
pub fn settings(z: f64) -> HazardSettings {
    let mut s =
        HazardSettings { speed_law: crate::speed_law::SpeedLaw::Ramp, predicted_contact: true, ..HazardSettings::default() };
    s.shapes.z = z;
    s
}

/// The plan of the shared cell layout.
pub fn cell_plan(model: &RobotModel) -> Result<Plan, crate::plan::PlanError> {
    crate::plan::pick_and_place(model, &PickPlaceSettings::default())
}

/// Truth for one placed cycle and robot offset: per frame contact, per origin contact within k.
pub fn truth(model: &RobotModel, plan: &Plan, frames: &[Pose], rate_hz: f64, t0_s: f64, k: usize) -> (Vec<bool>, Vec<bool>) {
    let track = PlanTrack { model, plan };
    let contact = hazard_score::contact_frames(frames, &track, t0_s, 1.0 / rate_hz);
    let within = hazard_score::truth_within(&contact, k);
    (contact, within)
}

/// Adds one cycle's levels to two scores: flag = not CLEAR (`warn`) and flag = STOP (`stop`).
pub fn score(warn: &mut HazardScore, stop: &mut HazardScore, levels: &[Level], within: &[bool], contact: &[bool], rate_hz: f64) {
    let w: Vec<bool> = levels.iter().map(|l| *l != Level::Clear).collect();
    let s: Vec<bool> = levels.iter().map(|l| *l == Level::Stop).collect();
    warn.add_cycle(&w, within, contact, 1.0 / rate_hz);
    stop.add_cycle(&s, within, contact, 1.0 / rate_hz);
}
