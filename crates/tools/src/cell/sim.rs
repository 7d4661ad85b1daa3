//! One scenario through one pipeline: the closed loop, simulated in one process.
//!
//! Input → output: the scenario's true pose sequence (a warm-up pad, then the clip), the robot,
//! its plan and start time, a pipeline (any [`ForecastStage`] + [`HazardStage`]) and the loop
//! settings → an [`Outcome`] (contacts, separation, throughput, time per level) and, on request,
//! one [`TraceRow`] per pose frame. Called by [`crate::cell`] once per scenario and pipeline.
//! Deterministic: no clock, no randomness (the pipeline's compute budget is the caller's to
//! switch off). Cost: one pipeline step per frame, one control cycle per `control_dt_s`, the
//! truth per frame (10 body capsules × links × 4 sweep samples).
//!
//! # Timeline (integer nanoseconds from a base of 10 s)
//! * Frame i (numbered `seq = i + 1`) is captured at `i / rate`. The sidecar's pipeline steps it
//!   at once with the newest robot state **published** (the last control cycle at or before the
//!   capture), as the running sidecar would.
//! * The answer reaches the robot controller at capture + `T_r` − `control_dt`, so it is in
//!   force from the next control cycle, at most `T_r` after the capture: `T_r` (the hazard
//!   settings' `ssm.reaction_time_s`) is sensing + sidecar + the controller's cycle, the same
//!   time the sidecar's S_p assumes. Heartbeats the pipeline emits between frames travel the
//!   same way.
//! * Every `control_dt`, the robot ([`Follower`]) takes the flags that arrived, moves to the
//!   cycle's time under the command in force, decides the next command and publishes its state.
//!   Its motion is also sampled at every frame time (between cycles, without a new command).
//!
//! # Truth (independent of the pipeline's geometry: [`crate::eval::hazard_score`])
//! For frame i the robot's links are swept over the frame interval (i − 1, i] between the
//! executed joint positions sampled at the two frame times (joint-linear, the truth's own
//! inflation for the sweep) and checked against the **true** body of frame i (9 limb capsules of
//! 0.05 m, the head as a 0.12 m sphere). Only links that **move** count: a link moves in the
//! interval when one of its segment's end points travels faster than `moving_speed_mps`
//! (1 mm/s) between the two samples. A frame is a **contact while moving** when that swept
//! distance is ≤ 0; the **separation while moving** is that distance. Everything here is
//! recomputable from the trace (true joints and executed robot joints per frame).
//!
//! # Scores (over the clip only; the pad is warm-up)
//! Throughput = path time executed ÷ time elapsed between the clip's first and last frame (1.0
//! for an unobstructed robot); time per commanded level counts control cycles in that span;
//! `stops` counts commands that became STOP in it.

use std::collections::VecDeque;

use crate::eval::hazard_score::{self, RobotTrack, TruthCapsule};
use crate::follower::{Follower, FollowerError, FollowerSettings};
use crate::pipeline::{ForecastStage, HazardStage, Pipeline};
use crate::plan::Plan;
use crate::robot::{Capsule, MAX_JOINTS, MAX_LINKS, RobotModel};
use crate::skeleton::{NUM_JOINTS, Pose};
use crate::wire::{ALL_JOINTS_VALID, HazardFlags, Level, PoseFrame, RobotState};

/// Stamp of frame 0, ns (clear of 0, which some checks read as "never").
pub const BASE_NS: u64 = 10_000_000_000;

/// Separations are reported up to this, m (and as this when nothing moved).
pub const SEPARATION_CAP_M: f64 = 10.0;

/// Timing of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopSettings {
    /// Robot control period, s.
    pub control_dt_s: f64,
    /// T_r: capture → flags in force at the robot, s.
    pub reaction_time_s: f64,
    /// The robot's control loop.
    pub follower: FollowerSettings,
    /// A link moving slower than this does not count for contacts, m/s.
    pub moving_speed_mps: f64,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self { control_dt_s: 0.004, reaction_time_s: 0.1, follower: FollowerSettings::default(), moving_speed_mps: 0.001 }
    }
}

/// The scene of one run.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// True poses: pad, then the clip, at `rate_hz`.
    pub frames: &'a [Pose],
    /// Index of the clip's first frame (= pad length).
    pub clip_start: usize,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// The robot.
    pub robot: &'a RobotModel,
    /// Its plan.
    pub plan: &'a Plan,
    /// The robot's path time at frame 0, s.
    pub path_time0_s: f64,
}

/// Scores of one run (sums over the clip; see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Outcome {
    /// Frames scored.
    pub frames: u64,
    /// Frames in which some robot link moved.
    pub moving_frames: u64,
    /// Frames in contact with a moving link.
    pub contacts_moving: u64,
    /// Onsets of runs of such frames.
    pub contact_events_moving: u64,
    /// Smallest swept separation to a moving link, m (capped; the cap when nothing moved).
    pub min_separation_moving_m: f64,
    /// Path time executed, s.
    pub plan_time_s: f64,
    /// Time elapsed, s.
    pub elapsed_s: f64,
    /// Time commanded STOP, s.
    pub stop_s: f64,
    /// Time commanded SLOW, s.
    pub slow_s: f64,
    /// Commands that became STOP.
    pub stops: u64,
    /// Hazard evaluations (frames and heartbeats).
    pub evaluations: u64,
    /// Evaluations in which the predicted rule was in force (the forecast trusted).
    pub trusted: u64,
    /// New frames the surprise monitor found outside the forecasts made for them.
    pub surprises: u64,
}

/// One pose frame of a run, for `--trace` and the figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Frame index (0 = first pad frame).
    pub frame: usize,
    /// Time since frame 0, s.
    pub t_s: f64,
    /// True joint positions, m.
    pub joints: Pose,
    /// Executed robot joint positions at the frame time, rad.
    pub q: [f64; MAX_JOINTS],
    /// Robot path time, s.
    pub path_time_s: f64,
    /// Robot rate along the path.
    pub rate: f64,
    /// Command in force: level.
    pub level: Level,
    /// Command in force: target rate (speed scale obeyed).
    pub speed_scale: f64,
    /// Command in force: reason bits of the deciding flags.
    pub reasons: u32,
    /// Command in force: [`crate::follower::cause`] bits.
    pub causes: u32,
    /// The pipeline's answer to this frame: level.
    pub answer_level: u32,
    /// The pipeline's answer to this frame: reason bits.
    pub answer_reasons: u32,
    /// True separation of the body from any link now (not swept), m.
    pub separation_m: f64,
    /// Some link moved over the frame interval.
    pub moving: bool,
    /// Contact with a moving link over the frame interval.
    pub contact_moving: bool,
}

/// The executed robot as the truth's [`RobotTrack`]: joint-linear between the samples at the
/// frame times, only the links in `mask`.
struct Executed<'a> {
    model: &'a RobotModel,
    q: &'a [[f64; MAX_JOINTS]],
    dt_s: f64,
    mask: u32,
}

impl RobotTrack for Executed<'_> {
    fn links_at(&self, t_s: f64, out: &mut Vec<TruthCapsule>) {
        out.clear();
        let n = self.q.len();
        if n == 0 {
            return;
        }
        let x = (t_s / self.dt_s).max(0.0);
        let i = (x.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let f = (x - i as f64).clamp(0.0, 1.0);
        let mut q = [0.0; MAX_JOINTS];
        for k in 0..MAX_JOINTS {
            q[k] = self.q[i][k] + f * (self.q[j][k] - self.q[i][k]);
        }
        let mut caps = [Capsule::default(); MAX_LINKS];
        self.model.capsules_into(&q, &mut caps);
        for (l, c) in caps.iter().enumerate().take(self.model.n_links()) {
            if self.mask & (1 << l) != 0 {
                out.push(TruthCapsule { a: c.a, b: c.b, r: c.r });
            }
        }
    }
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round().max(0.0) as u64
}

/// Runs the closed loop over `scene` with `pipeline` (see the module doc).
///
/// # Errors
/// [`FollowerError`] for loop settings out of range.
pub fn simulate<F: ForecastStage, H: HazardStage>(
    pipeline: &mut Pipeline<F, H>,
    scene: &Scene<'_>,
    ls: &LoopSettings,
    trace: bool,
) -> Result<(Outcome, Vec<TraceRow>), FollowerError> {
    if !(ls.control_dt_s.is_finite() && ls.control_dt_s > 0.0 && ls.control_dt_s <= 0.1) {
        return Err(FollowerError::Invalid {
            key: "control_dt_s",
            value: ls.control_dt_s.to_string(),
            reason: "must be in (0, 0.1] s",
        });
    }
    if !(ls.reaction_time_s.is_finite() && ls.reaction_time_s >= 0.0) {
        return Err(FollowerError::Invalid {
            key: "reaction_time_s",
            value: ls.reaction_time_s.to_string(),
            reason: "must be finite and >= 0",
        });
    }
    let n = scene.frames.len();
    let frame_ns = |i: usize| BASE_NS + ns(i as f64 / scene.rate_hz);
    let dt_c = ns(ls.control_dt_s).max(1);
    let delay = ns(ls.reaction_time_s).saturating_sub(dt_c);
    let mut follower = Follower::new(scene.robot.clone(), scene.plan.clone(), ls.follower.clone(), scene.path_time0_s, BASE_NS)?;
    let mut state = RobotState::default();
    let mut state_seq = 1u64;
    follower.tick(BASE_NS);
    follower.fill_state(state_seq, &mut state);
    let mut pending: VecDeque<(u64, HazardFlags)> = VecDeque::new();
    let mut flags_seq = 0u64;
    let clip = scene.clip_start.min(n.saturating_sub(1));
    let (t_clip, t_end) = (frame_ns(clip), frame_ns(n.saturating_sub(1)));
    let mut out = Outcome::default();
    let in_span = |t: u64| t >= t_clip && t < t_end;
    let account = |t: u64, level: Level, prev: Level, out: &mut Outcome| {
        if in_span(t) {
            let d = dt_c as f64 * 1e-9;
            match level {
                Level::Stop => out.stop_s += d,
                Level::Slow => out.slow_s += d,
                Level::Clear => {}
            }
            if level == Level::Stop && prev != Level::Stop {
                out.stops += 1;
            }
        }
    };
    let mut prev_level = Level::Stop;
    account(BASE_NS, follower.command().level, prev_level, &mut out);
    prev_level = follower.command().level;
    let mut tick = BASE_NS;
    let mut q_at = Vec::with_capacity(n);
    let mut s_at = Vec::with_capacity(n);
    let mut rows = Vec::with_capacity(if trace { n } else { 0 });
    for i in 0..n {
        let tf = frame_ns(i);
        while tick + dt_c <= tf {
            tick += dt_c;
            while pending.front().is_some_and(|(a, _)| *a <= tick) {
                if let Some((_, f)) = pending.pop_front() {
                    follower.receive(&f, 0, tick);
                }
            }
            pipeline.heartbeats(Some(&state), tick, |f| {
                flags_seq += 1;
                let mut f = *f;
                f.seq = flags_seq;
                pending.push_back((tick + delay, f));
            });
            follower.tick(tick);
            let level = follower.command().level;
            account(tick, level, prev_level, &mut out);
            prev_level = level;
            state_seq += 1;
            follower.fill_state(state_seq, &mut state);
        }
        follower.advance(tf);
        let mut q = [0.0; MAX_JOINTS];
        follower.q_into(&mut q);
        q_at.push(q);
        s_at.push(follower.path_time_s());
        let pose = &scene.frames[i];
        let mut joints = [[0.0f32; 3]; NUM_JOINTS];
        for (d, s) in joints.iter_mut().zip(pose.iter()) {
            *d = [s[0] as f32, s[1] as f32, s[2] as f32];
        }
        let pf = PoseFrame { seq: i as u64 + 1, stamp_ns: tf, person: 0, valid: ALL_JOINTS_VALID, joints };
        let mut answer = *pipeline.step(&pf, Some(&state), tf);
        flags_seq += 1;
        answer.seq = flags_seq;
        answer.publish_ns = tf;
        pending.push_back((tf + delay, answer));
        if trace {
            let c = follower.command();
            rows.push(TraceRow {
                frame: i,
                t_s: (tf - BASE_NS) as f64 * 1e-9,
                joints: *pose,
                q,
                path_time_s: follower.path_time_s(),
                rate: follower.rate(),
                level: c.level,
                speed_scale: c.target,
                reasons: c.reasons,
                causes: c.causes,
                answer_level: answer.level,
                answer_reasons: answer.reasons,
                separation_m: SEPARATION_CAP_M,
                moving: false,
                contact_moving: false,
            });
        }
    }
    // The truth, frame by frame over the clip.
    let dt_f = 1.0 / scene.rate_hz;
    let nl = scene.robot.n_links();
    let mut body = Vec::with_capacity(NUM_JOINTS + 1);
    let mut scratch = [Vec::new(), Vec::new()];
    let mut caps = [[Capsule::default(); MAX_LINKS]; 2];
    let mut min_moving = SEPARATION_CAP_M;
    let mut was_contact = false;
    for i in clip.max(1)..n {
        out.frames += 1;
        scene.robot.capsules_into(&q_at[i - 1], &mut caps[0]);
        scene.robot.capsules_into(&q_at[i], &mut caps[1]);
        let mut mask = 0u32;
        for l in 0..nl {
            let (a, b) = (&caps[0][l], &caps[1][l]);
            let travel = crate::skeleton::dist3(&a.a, &b.a).max(crate::skeleton::dist3(&a.b, &b.b));
            if travel / dt_f > ls.moving_speed_mps {
                mask |= 1 << l;
            }
        }
        hazard_score::body_capsules(&scene.frames[i], &mut body);
        let mut contact = false;
        if mask != 0 {
            out.moving_frames += 1;
            let track = Executed { model: scene.robot, q: &q_at, dt_s: dt_f, mask };
            let d = hazard_score::min_distance_swept(&body, &track, (i - 1) as f64 * dt_f, i as f64 * dt_f, &mut scratch);
            min_moving = min_moving.min(d);
            contact = d <= 0.0;
            if contact {
                out.contacts_moving += 1;
                if !was_contact {
                    out.contact_events_moving += 1;
                }
            }
        }
        was_contact = contact;
        if trace && let Some(r) = rows.get_mut(i) {
            let mut sep = SEPARATION_CAP_M;
            for c in caps[1].iter().take(nl) {
                let rc = TruthCapsule { a: c.a, b: c.b, r: c.r };
                for b in &body {
                    sep = sep.min(hazard_score::truth_capsule_distance(b, &rc));
                }
            }
            r.separation_m = sep;
            r.moving = mask != 0;
            r.contact_moving = contact;
        }
    }
    out.min_separation_moving_m = min_moving;
    if n > 0 {
        out.plan_time_s = s_at[n - 1] - s_at[clip];
        out.elapsed_s = (t_end - t_clip) as f64 * 1e-9;
    }
    let hc = pipeline.hazard_counters();
    (out.evaluations, out.trusted, out.surprises) = (hc.evaluations, hc.predicted, hc.surprises);
    Ok((out, rows))
}

/// The robot's path time at each frame time when it is never obstructed: the same loop with
/// every frame answered CLEAR (it starts at standstill, so it ramps up first). Used to aim the
/// sudden reach at where the robot would be, the same for every pipeline.
///
/// # Errors
/// As [`simulate`].
pub fn unobstructed_path_times(
    robot: &RobotModel,
    plan: &Plan,
    path_time0_s: f64,
    frames: usize,
    rate_hz: f64,
    ls: &LoopSettings,
) -> Result<Vec<f64>, FollowerError> {
    let frame_ns = |i: usize| BASE_NS + ns(i as f64 / rate_hz);
    let dt_c = ns(ls.control_dt_s).max(1);
    let delay = ns(ls.reaction_time_s).saturating_sub(dt_c);
    let mut f = Follower::new(robot.clone(), plan.clone(), ls.follower.clone(), path_time0_s, BASE_NS)?;
    f.tick(BASE_NS);
    let mut pending = VecDeque::new();
    let mut tick = BASE_NS;
    let mut out = Vec::with_capacity(frames);
    for i in 0..frames {
        let tf = frame_ns(i);
        while tick + dt_c <= tf {
            tick += dt_c;
            while pending.front().is_some_and(|(a, _)| *a <= tick) {
                if let Some((_, seq)) = pending.pop_front() {
                    let clear = HazardFlags { seq, level: Level::Clear as u32, speed_scale: 1.0, ..Default::default() };
                    f.receive(&clear, 0, tick);
                }
            }
            f.tick(tick);
        }
        f.advance(tf);
        out.push(f.path_time_s());
        pending.push_back((tf + delay, i as u64 + 1));
    }
    Ok(out)
}
