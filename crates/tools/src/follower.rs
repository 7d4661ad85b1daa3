//! The reference control loop: a robot that follows its plan and obeys the hazard flags.
//!
//! Input → output: the robot model, its cyclic [`Plan`] and, as they arrive, [`HazardFlags`]
//! (with the time **this loop** received them and an opaque id of their publisher) → a path
//! time advanced at the commanded speed, the joint positions it implies, and a [`RobotState`]
//! whose plan covers the fastest motion the robot may execute over the horizon
//! ([`Follower::fill_state`]). Used by `forewarn robot-sim` (over iceoryx2) and by
//! `forewarn cell` (simulated, in one process). Deterministic: the same calls with the same
//! times give the same motion, bit for bit. [`Follower::new`] allocates the per-person table;
//! nothing else allocates. Cost per control cycle: a scan of the per-person table and two plan
//! look-ups; a published state adds `plan_steps` plan look-ups (≈ 2 µs for 128).
//!
//! # Time scaling
//! The robot runs along its plan's joint-space path; where it is on the path is the **path
//! time** `s` (the plan's own time). It advances at the **rate** `ṡ` ∈ [0, 1]: 1 is the plan's
//! nominal timing, 0 standstill. Joint velocities are `q̇ = ṡ · dq/ds`, so every rate keeps the
//! robot on its path. The commanded rate (target) is 1 for CLEAR, the flags' `speed_scale` for
//! SLOW (clamped to [0, 1], NaN → 0), 0 for STOP. The rate moves to the target:
//! * **down** (slower or STOP) at a constant deceleration fixed when the target drops: the one
//!   that would bring the robot from its current rate to standstill in `T = min(T_s(f),
//!   min_j θ_j(f) / |q̇_j|, f / a)`, with `T_s(f)` and `θ_j(f)` the stopping time and angles of
//!   the robot's stopping table at its current speed fraction f ([`RobotModel::stopping_at`])
//!   and `a` the table's weakest deceleration at that speed
//!   ([`RobotModel::slow_down_deceleration`]: the robot contract of the continuous speed law,
//!   never softer than that). A
//!   STOP is therefore a **category 2 stop along the path**: standstill within the stopping
//!   time, and each joint travels at most `θ_j / 2` on a path whose `dq/ds` is constant over the
//!   stop (the factor 2 is the slack for a path that curves during the stop). A further drop
//!   of the target during a deceleration never makes it gentler. With
//!   [`FollowerSettings::brake_scale`] X > 1 the deceleration is the one that stops it in X·T
//!   instead: a robot that brakes worse than its stopping data declare (the sidecar, which
//!   reads the robot file, is not told);
//! * **up** (resuming, or a milder SLOW) at the bounded path acceleration
//!   [`FollowerSettings::resume_rate_per_s`] (default [`RESUME_RATE_PER_S`] = 2 /s: from
//!   standstill to the plan's timing in 0.5 s, on top of the plan's own accelerations).
//!
//! # Which flags count (the README's rules for robot control loops)
//! * The newest flags **per person** are kept with their receive time; an entry counts while it
//!   is younger than the **watchdog** ([`FollowerSettings::watchdog_s`]). No entry that young →
//!   STOP ([`cause::WATCHDOG`]): silence is a hazard. An entry older than the watchdog stops
//!   counting (a person the sidecar forgot sends nothing more; the sidecar heartbeats every
//!   tracked person at ≥ 20 Hz, and a person who vanished was pose-stale STOP for 10 s first).
//! * The command is the **most restrictive** of the counting entries: the highest level, and
//!   among SLOWs the lowest speed scale. Any `level` other than 0, 1, 2 is STOP
//!   ([`cause::UNKNOWN_LEVEL`]).
//! * Flags whose `seq` does not increase over the last accepted one of the same publisher are
//!   ignored (duplicates, replays, reordering).
//! * When the publisher changes (a restarted or second sidecar), the robot **latches STOP**
//!   ([`cause::LATCHED`]) until the operator re-arms ([`Follower::rearm`]); the new publisher's
//!   flags are tracked from then on (its `seq` starts afresh). The first publisher seen is not
//!   a change.
//! * More distinct people than [`FollowerSettings::max_people`] at once → STOP
//!   ([`cause::PEOPLE_OVERFLOW`]) until an entry ages out.
//!
//! # The published plan
//! Waypoint i (every [`FollowerSettings::plan_dt_s`]) is the path position the robot would
//! reach if its rate ramped from the current rate up to 1 at the resume bound and stayed there:
//! no sequence of flags can make it move further along its path by that time, so the sidecar
//! never checks a slower sweep than the robot can run (it is told about slowing down by the
//! next state). `status`: [`robot_status::STOPPED`] at standstill under a STOP,
//! [`robot_status::REDUCED_SPEED`] under a SLOW.
//!
//! # Calling order
//! Per control cycle at time `now`: [`Follower::receive`] for each flag that arrived,
//! [`Follower::advance`] (motion up to `now` under the command in force), [`Follower::control`]
//! (the new command from the flags at `now`), then [`Follower::fill_state`] to publish.
//! [`Follower::tick`] does `advance` + `control`. `advance` alone may be called at any time in
//! between (to sample the motion); it does not change the command.

// `!(a > b)` is deliberate: a NaN must take the fail-safe branch. Joint loops index several
// arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::plan::Plan;
use crate::robot::{MAX_JOINTS, RobotModel};
use crate::wire::{HazardFlags, Level, MAX_PLAN_STEPS, RobotState, robot_status};

/// Default path acceleration bound when resuming, 1/s: the rate (1 = the plan's timing) grows
/// by at most this much per second, so standstill → full speed takes 0.5 s.
pub const RESUME_RATE_PER_S: f64 = 2.0;

/// Default watchdog: three heartbeat periods of the sidecar's default 20 Hz.
pub const DEFAULT_WATCHDOG_S: f64 = 0.15;

/// Bits of [`Command::causes`]: why the robot is commanded what it is.
pub mod cause {
    /// The newest flags decided the command.
    pub const FLAGS: u32 = 1 << 0;
    /// No flags within the watchdog: STOP.
    pub const WATCHDOG: u32 = 1 << 1;
    /// The publisher changed and the operator has not re-armed: STOP.
    pub const LATCHED: u32 = 1 << 2;
    /// A flag with an unknown level: STOP.
    pub const UNKNOWN_LEVEL: u32 = 1 << 3;
    /// More people than the table holds: STOP.
    pub const PEOPLE_OVERFLOW: u32 = 1 << 4;
    /// Names in bit order (logs, traces).
    pub const NAMES: [&str; 5] = ["flags", "watchdog", "latched", "unknown_level", "people_overflow"];
}

/// Settings of the control loop.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSettings {
    /// No flags received for longer than this → STOP, s.
    pub watchdog_s: f64,
    /// Path acceleration bound when the rate rises, 1/s (see the module doc).
    pub resume_rate_per_s: f64,
    /// Time between published plan waypoints, s.
    pub plan_dt_s: f64,
    /// Published plan waypoints (≤ 128).
    pub plan_steps: usize,
    /// People tracked at once (the sidecar's own limit is 64).
    pub max_people: usize,
    /// Stops and slow-downs take this many times longer than the stopping data say (≥ 1; 1 =
    /// the robot brakes as declared). See the module doc.
    pub brake_scale: f64,
}

impl Default for FollowerSettings {
    fn default() -> Self {
        Self {
            watchdog_s: DEFAULT_WATCHDOG_S,
            resume_rate_per_s: RESUME_RATE_PER_S,
            plan_dt_s: 0.01,
            plan_steps: MAX_PLAN_STEPS,
            max_people: 64,
            brake_scale: 1.0,
        }
    }
}

/// A setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FollowerError {
    /// The named setting is outside its range.
    #[error("control loop setting `{key}` = {value}: {reason}")]
    Invalid {
        /// Setting.
        key: &'static str,
        /// Value given.
        value: String,
        /// What is allowed.
        reason: &'static str,
    },
}

impl FollowerSettings {
    /// Checks every range.
    ///
    /// # Errors
    /// [`FollowerError::Invalid`] naming the setting.
    pub fn validate(&self) -> Result<(), FollowerError> {
        let bad = |key, value: String, reason| Err(FollowerError::Invalid { key, value, reason });
        if !(self.watchdog_s.is_finite() && self.watchdog_s > 0.0 && self.watchdog_s <= 10.0) {
            return bad("watchdog_s", self.watchdog_s.to_string(), "must be in (0, 10] s");
        }
        if !(self.resume_rate_per_s.is_finite() && self.resume_rate_per_s > 0.0) {
            return bad("resume_rate_per_s", self.resume_rate_per_s.to_string(), "must be finite and > 0");
        }
        if !(self.plan_dt_s.is_finite() && self.plan_dt_s > 0.0 && self.plan_dt_s <= 0.1) {
            return bad("plan_dt_s", self.plan_dt_s.to_string(), "must be in (0, 0.1] s");
        }
        if !(1..=MAX_PLAN_STEPS).contains(&self.plan_steps) {
            return bad("plan_steps", self.plan_steps.to_string(), "must be in 1..=128");
        }
        if !(1..=4096).contains(&self.max_people) {
            return bad("max_people", self.max_people.to_string(), "must be in 1..=4096");
        }
        if !(self.brake_scale.is_finite() && self.brake_scale >= 1.0) {
            return bad(
                "brake_scale",
                self.brake_scale.to_string(),
                "must be finite and >= 1 (the robot brakes no better than its stopping data)",
            );
        }
        Ok(())
    }
}

/// The command in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Level obeyed.
    pub level: Level,
    /// Target rate along the path (1 = the plan's timing).
    pub target: f64,
    /// Reason bits of the flags that decided it (OR over the entries at that level).
    pub reasons: u32,
    /// [`cause`] bits.
    pub causes: u32,
}

/// What [`Follower::receive`] did with a flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receipt {
    /// Kept as its person's newest flags.
    Accepted,
    /// Its `seq` did not increase: ignored.
    StaleSeq,
    /// From a new publisher: kept, and STOP is latched until [`Follower::rearm`].
    PublisherChanged,
}

/// Counters since [`Follower::new`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FollowerCounters {
    /// Flags accepted.
    pub accepted: u64,
    /// Flags ignored for a non-increasing `seq`.
    pub stale_seq: u64,
    /// Publisher changes seen.
    pub publisher_changes: u64,
    /// Control cycles.
    pub cycles: u64,
    /// Commands that became STOP (from another level).
    pub stops: u64,
    /// Control cycles decided by the watchdog.
    pub watchdog_cycles: u64,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    used: bool,
    person: u32,
    level: u32,
    scale: f32,
    reasons: u32,
    recv_ns: u64,
}

const EMPTY: Entry = Entry { used: false, person: 0, level: 0, scale: 0.0, reasons: 0, recv_ns: 0 };

/// The obeying robot (see the module doc).
#[derive(Debug, Clone)]
pub struct Follower {
    model: RobotModel,
    plan: Plan,
    settings: FollowerSettings,
    /// Path time, s (unbounded; the plan wraps).
    s: f64,
    /// Rate along the path.
    rate: f64,
    /// Deceleration of the current slow-down, 1/s (valid while `decelerating`).
    decel: f64,
    decelerating: bool,
    /// Time of the motion state, ns.
    now_ns: u64,
    command: Command,
    entries: Vec<Entry>,
    overflow_until_ns: Option<u64>,
    publisher: Option<u128>,
    last_seq: Option<u64>,
    latched: bool,
    counters: FollowerCounters,
}

impl Follower {
    /// A robot at standstill at path time `path_time_s` at `now_ns`, commanded STOP until
    /// flags arrive.
    ///
    /// # Errors
    /// [`FollowerError`] for settings out of range or a plan of another robot.
    pub fn new(
        model: RobotModel,
        plan: Plan,
        settings: FollowerSettings,
        path_time_s: f64,
        now_ns: u64,
    ) -> Result<Self, FollowerError> {
        settings.validate()?;
        if plan.n_joints != model.dof() || plan.q.len() < 2 || !(plan.duration_s() > 0.0) {
            return Err(FollowerError::Invalid {
                key: "plan",
                value: format!("{} joints, {} samples", plan.n_joints, plan.q.len()),
                reason: "need a plan of this robot's joints with at least two samples",
            });
        }
        if !path_time_s.is_finite() {
            return Err(FollowerError::Invalid { key: "path_time_s", value: path_time_s.to_string(), reason: "must be finite" });
        }
        let entries = vec![EMPTY; settings.max_people];
        Ok(Self {
            model,
            plan,
            settings,
            s: path_time_s,
            rate: 0.0,
            decel: 0.0,
            decelerating: false,
            now_ns,
            command: Command { level: Level::Stop, target: 0.0, reasons: 0, causes: cause::WATCHDOG },
            entries,
            overflow_until_ns: None,
            publisher: None,
            last_seq: None,
            latched: false,
            counters: FollowerCounters::default(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &FollowerSettings {
        &self.settings
    }
    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }
    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }
    /// Path time, s.
    pub fn path_time_s(&self) -> f64 {
        self.s
    }
    /// Current rate along the path (1 = the plan's timing).
    pub fn rate(&self) -> f64 {
        self.rate
    }
    /// Time of the motion state, ns.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }
    /// The command in force.
    pub fn command(&self) -> &Command {
        &self.command
    }
    /// True while STOP is latched after a publisher change.
    pub fn latched(&self) -> bool {
        self.latched
    }
    /// Counters.
    pub fn counters(&self) -> &FollowerCounters {
        &self.counters
    }

    /// Joint positions now.
    ///
    /// # Allocation
    /// None.
    pub fn q_into(&self, out: &mut [f64; MAX_JOINTS]) {
        self.plan.config_at(self.s, out);
    }

    /// Joint velocities now (`rate · dq/ds`), rad/s.
    ///
    /// # Allocation
    /// None.
    pub fn qd_into(&self, out: &mut [f64; MAX_JOINTS]) {
        self.path_tangent(self.s, out);
        for v in out.iter_mut() {
            *v *= self.rate;
        }
    }

    /// `dq/ds` at path time `s` (central difference over one plan sample).
    fn path_tangent(&self, s: f64, out: &mut [f64; MAX_JOINTS]) {
        let h = 0.5 * self.plan.dt_s;
        let mut a = [0.0; MAX_JOINTS];
        let mut b = [0.0; MAX_JOINTS];
        self.plan.config_at(s - h, &mut a);
        self.plan.config_at(s + h, &mut b);
        for j in 0..MAX_JOINTS {
            out[j] = (b[j] - a[j]) / (2.0 * h);
        }
    }

    /// A flag received at `now_ns` from publisher `publisher` (an opaque id: the transport's
    /// publisher id). See the module doc for which flags count.
    ///
    /// # Allocation
    /// None.
    pub fn receive(&mut self, flags: &HazardFlags, publisher: u128, now_ns: u64) -> Receipt {
        let mut receipt = Receipt::Accepted;
        if self.publisher.is_some_and(|p| p != publisher) {
            self.latched = true;
            self.last_seq = None;
            self.entries.fill(EMPTY);
            self.counters.publisher_changes += 1;
            receipt = Receipt::PublisherChanged;
        }
        self.publisher = Some(publisher);
        if self.last_seq.is_some_and(|l| flags.seq <= l) {
            self.counters.stale_seq += 1;
            return Receipt::StaleSeq;
        }
        self.last_seq = Some(flags.seq);
        self.counters.accepted += 1;
        let e = Entry {
            used: true,
            person: flags.person,
            level: flags.level,
            scale: flags.speed_scale,
            reasons: flags.reasons,
            recv_ns: now_ns,
        };
        if let Some(slot) = self.entries.iter_mut().find(|x| x.used && x.person == flags.person) {
            *slot = e;
        } else if let Some(slot) = {
            let wd = self.settings.watchdog_s;
            self.entries.iter_mut().find(|x| !Self::fresh_at(wd, x, now_ns))
        } {
            *slot = e;
        } else {
            // Every slot holds a person heard from within the watchdog: STOP until one ages out.
            self.overflow_until_ns = Some(now_ns.saturating_add(secs_ns(self.settings.watchdog_s)));
        }
        receipt
    }

    #[inline]
    fn fresh_at(watchdog_s: f64, e: &Entry, now_ns: u64) -> bool {
        e.used && now_ns >= e.recv_ns && now_ns - e.recv_ns <= secs_ns(watchdog_s)
    }

    /// Operator re-arm: clears a latched STOP (the flags decide again from the next cycle).
    pub fn rearm(&mut self) {
        self.latched = false;
    }

    /// Moves the robot along its path from its last time to `now_ns` under the command in
    /// force (no-op for a time in the past).
    ///
    /// # Allocation
    /// None.
    pub fn advance(&mut self, now_ns: u64) {
        if now_ns <= self.now_ns {
            return;
        }
        let mut t = (now_ns - self.now_ns) as f64 * 1e-9;
        self.now_ns = now_ns;
        let target = self.command.target;
        let (a, toward) = if self.rate > target {
            (self.decel, -1.0)
        } else if self.rate < target {
            (self.settings.resume_rate_per_s, 1.0)
        } else {
            (0.0, 0.0)
        };
        if toward != 0.0 {
            let gap = (target - self.rate).abs();
            // An infinite (or unusable) acceleration reaches the target at once.
            let t_reach = if a.is_finite() && a > 0.0 { gap / a } else { 0.0 };
            if t_reach >= t {
                let r1 = self.rate + toward * a * t;
                self.s += 0.5 * (self.rate + r1) * t;
                self.rate = r1.clamp(0.0, 1.0);
                return;
            }
            self.s += 0.5 * (self.rate + target) * t_reach;
            self.rate = target;
            t -= t_reach;
            if toward < 0.0 {
                self.decelerating = false;
            }
        }
        self.s += self.rate * t;
    }

    /// Decides the command at `now_ns` from the kept flags (see the module doc) and sets up
    /// the deceleration of a slow-down. Returns the command.
    ///
    /// # Allocation
    /// None.
    pub fn control(&mut self, now_ns: u64) -> &Command {
        self.counters.cycles += 1;
        let wd = self.settings.watchdog_s;
        let mut level = Level::Clear;
        let mut scale = f64::INFINITY;
        let mut reasons = 0u32;
        let mut causes = 0u32;
        let mut any = false;
        for e in self.entries.iter_mut() {
            if !Self::fresh_at(wd, e, now_ns) {
                e.used = false;
                continue;
            }
            any = true;
            let l = Level::from_u32(e.level);
            if e.level > Level::Stop as u32 {
                causes |= cause::UNKNOWN_LEVEL;
            }
            if l > level {
                level = l;
                reasons = 0;
            }
            if l == level {
                reasons |= e.reasons;
            }
            if l == Level::Slow {
                let sc = e.scale as f64;
                scale = scale.min(if sc.is_nan() { 0.0 } else { sc });
            }
        }
        if any {
            causes |= cause::FLAGS;
        } else {
            level = Level::Stop;
            causes |= cause::WATCHDOG;
            self.counters.watchdog_cycles += 1;
        }
        if self.latched {
            level = Level::Stop;
            causes |= cause::LATCHED;
        }
        if let Some(until) = self.overflow_until_ns {
            if now_ns <= until {
                level = Level::Stop;
                causes |= cause::PEOPLE_OVERFLOW;
            } else {
                self.overflow_until_ns = None;
            }
        }
        let target = match level {
            Level::Clear => 1.0,
            Level::Slow => scale.clamp(0.0, 1.0),
            Level::Stop => 0.0,
        };
        if level == Level::Stop && self.command.level != Level::Stop {
            self.counters.stops += 1;
        }
        self.command = Command { level, target, reasons, causes };
        if target < self.rate {
            let a = self.rate / (self.settings.brake_scale * self.stop_time_s());
            let a = if a > 0.0 { a } else { f64::INFINITY };
            self.decel = if self.decelerating { self.decel.max(a) } else { a };
            self.decelerating = true;
        } else {
            self.decelerating = false;
        }
        &self.command
    }

    /// [`Follower::advance`] then [`Follower::control`] at `now_ns`.
    ///
    /// # Allocation
    /// None.
    pub fn tick(&mut self, now_ns: u64) -> &Command {
        self.advance(now_ns);
        self.control(now_ns)
    }

    /// Time to standstill from the current motion: `min(T_s(f), min_j θ_j(f) / |q̇_j|, f / a)`
    /// (module doc; `a`: the table's weakest deceleration); 0 when the robot stands or the table
    /// gives nothing usable (→ immediate stop).
    fn stop_time_s(&self) -> f64 {
        let mut qd = [0.0; MAX_JOINTS];
        self.qd_into(&mut qd);
        let n = self.model.dof();
        let f = self.model.speed_fraction(&qd[..n]);
        let mut theta = [0.0; MAX_JOINTS];
        let mut t = self.model.stopping_at(f, &mut theta);
        for j in 0..n {
            let v = qd[j].abs();
            if v > 0.0 {
                t = t.min(theta[j] / v);
            }
        }
        // never softer than the table's weakest deceleration (the robot contract the continuous
        // speed law relies on: docs/sidecar.md)
        let a = self.model.slow_down_deceleration(f);
        if a > 0.0 {
            t = t.min(f / a);
        }
        if t.is_finite() && t > 0.0 { t } else { 0.0 }
    }

    /// Path time the robot can reach `tau` seconds from now at the most: its rate ramping up
    /// from the current rate at the resume bound to 1 and staying there.
    pub fn fastest_path_time(&self, tau: f64) -> f64 {
        let a = self.settings.resume_rate_per_s;
        let r = self.rate;
        let t1 = ((1.0 - r) / a).max(0.0);
        let tau = tau.max(0.0);
        if tau <= t1 { self.s + r * tau + 0.5 * a * tau * tau } else { self.s + r * t1 + 0.5 * a * t1 * t1 + (tau - t1) }
    }

    /// Writes the robot's state at its current time into `state`: `q`, `qd`, the fastest
    /// reachable plan (module doc) from now, `status`, stamps; `robot` is left as it is.
    ///
    /// # Allocation
    /// None.
    pub fn fill_state(&self, seq: u64, state: &mut RobotState) {
        let mut q = [0.0; MAX_JOINTS];
        let mut qd = [0.0; MAX_JOINTS];
        self.q_into(&mut q);
        self.qd_into(&mut qd);
        let n = self.model.dof().min(MAX_JOINTS);
        state.q = [0.0; MAX_JOINTS];
        state.qd = [0.0; MAX_JOINTS];
        for j in 0..n {
            state.q[j] = q[j] as f32;
            state.qd[j] = qd[j] as f32;
        }
        let steps = self.settings.plan_steps.min(MAX_PLAN_STEPS);
        for i in 0..steps {
            let si = self.fastest_path_time(i as f64 * self.settings.plan_dt_s);
            self.plan.config_at(si, &mut q);
            state.plan[i] = [0.0; MAX_JOINTS];
            for j in 0..n {
                state.plan[i][j] = q[j] as f32;
            }
        }
        state.seq = seq;
        state.stamp_ns = self.now_ns;
        state.plan_start_ns = self.now_ns;
        state.plan_dt_ns = secs_ns(self.settings.plan_dt_s);
        state.n_joints = n as u32;
        state.n_plan = steps as u32;
        let mut status = 0;
        if self.command.level == Level::Stop && self.rate == 0.0 {
            status |= robot_status::STOPPED;
        }
        if self.command.level == Level::Slow {
            status |= robot_status::REDUCED_SPEED;
        }
        state.status = status;
    }
}

#[inline]
fn secs_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{PickPlaceSettings, pick_and_place};
    use crate::test_robot::ur5e;

    const MS: u64 = 1_000_000;
    const T0: u64 = 10_000 * MS;
    const DT: u64 = 4 * MS;

    fn follower() -> Follower {
        follower_with(FollowerSettings::default())
    }

    fn follower_with(settings: FollowerSettings) -> Follower {
        let m = ur5e();
        let plan = pick_and_place(&m, &PickPlaceSettings::default()).unwrap();
        // Mid-transfer, where every joint moves.
        let s0 = 0.5 * (plan.keyframes[2].2 + plan.keyframes[3].2) - 0.6;
        Follower::new(m, plan, settings, s0, T0).unwrap()
    }

    fn flags(seq: u64, person: u32, level: Level, scale: f32) -> HazardFlags {
        HazardFlags { seq, person, level: level as u32, speed_scale: scale, ..Default::default() }
    }

    /// Runs CLEAR flags every 20 ms until `until_ns`.
    fn run_clear(f: &mut Follower, seq: &mut u64, from_ns: u64, until_ns: u64) {
        let mut t = from_ns;
        while t < until_ns {
            if (t - from_ns).is_multiple_of(20 * MS) {
                *seq += 1;
                f.receive(&flags(*seq, 0, Level::Clear, 1.0), 1, t);
            }
            f.tick(t);
            t += DT;
        }
    }

    fn q_of(f: &Follower) -> [f64; MAX_JOINTS] {
        let mut q = [0.0; MAX_JOINTS];
        f.q_into(&mut q);
        q
    }

    #[test]
    fn stop_decelerates_to_standstill_within_the_stopping_time_along_the_path() {
        let mut f = follower();
        let mut seq = 0;
        run_clear(&mut f, &mut seq, T0, T0 + 1000 * MS);
        assert_eq!(f.rate(), 1.0, "full speed after 1 s of CLEAR");
        let t_stop = T0 + 1000 * MS;
        let mut qd = [0.0; MAX_JOINTS];
        f.advance(t_stop);
        f.qd_into(&mut qd);
        let frac = f.model().speed_fraction(&qd[..6]);
        let mut theta = [0.0; MAX_JOINTS];
        let t_s = f.model().stopping_at(frac, &mut theta);
        let q0 = q_of(&f);
        seq += 1;
        f.receive(&flags(seq, 0, Level::Stop, 0.0), 1, t_stop);
        f.control(t_stop);
        let mut t = t_stop;
        let mut travel = [0.0f64; MAX_JOINTS];
        let mut prev = q0;
        let mut standstill = None;
        while t < t_stop + 2000 * MS {
            t += DT;
            if (t - t_stop).is_multiple_of(20 * MS) {
                seq += 1;
                f.receive(&flags(seq, 0, Level::Stop, 0.0), 1, t);
            }
            f.tick(t);
            // On the path: the configuration is the plan's at the path time.
            let q = q_of(&f);
            let mut on_path = [0.0; MAX_JOINTS];
            f.plan().config_at(f.path_time_s(), &mut on_path);
            assert_eq!(q, on_path);
            for j in 0..6 {
                travel[j] += (q[j] - prev[j]).abs();
            }
            prev = q;
            if f.rate() == 0.0 && standstill.is_none() {
                standstill = Some(t);
            }
        }
        let took = (standstill.expect("the robot stands") - t_stop) as f64 * 1e-9;
        assert!(took <= t_s + DT as f64 * 1e-9, "standstill after {took} s, stopping time {t_s} s");
        for j in 0..6 {
            assert!(travel[j] <= theta[j], "joint {j} travelled {} rad, stopping angle {}", travel[j], theta[j]);
        }
        let mut st = RobotState::default();
        f.fill_state(1, &mut st);
        assert_eq!(st.status & robot_status::STOPPED, robot_status::STOPPED);
        assert!(st.qd.iter().all(|v| *v == 0.0));
    }

    /// Seconds from a STOP commanded at full speed (after 1 s of CLEAR) to standstill.
    fn stop_from_full_speed_s(settings: FollowerSettings) -> f64 {
        let mut f = follower_with(settings);
        let mut seq = 0;
        run_clear(&mut f, &mut seq, T0, T0 + 1000 * MS);
        assert_eq!(f.rate(), 1.0, "full speed after 1 s of CLEAR");
        let t_stop = T0 + 1000 * MS;
        let mut t = t_stop;
        while f.rate() > 0.0 {
            assert!(t < t_stop + 5000 * MS, "no standstill within 5 s");
            if (t - t_stop).is_multiple_of(20 * MS) {
                seq += 1;
                f.receive(&flags(seq, 0, Level::Stop, 0.0), 1, t);
            }
            f.tick(t);
            t += DT;
        }
        (t - DT - t_stop) as f64 * 1e-9
    }

    #[test]
    fn a_brake_scale_stretches_the_stop_by_that_factor() {
        let declared = stop_from_full_speed_s(FollowerSettings::default());
        let worse = stop_from_full_speed_s(FollowerSettings { brake_scale: 1.2, ..Default::default() });
        let cycle = DT as f64 * 1e-9;
        assert!(declared > 10.0 * cycle, "the declared stop takes {declared} s");
        assert!((worse - 1.2 * declared).abs() <= cycle, "stop {worse} s with brake scale 1.2, {declared} s with 1.0");
        for bad in [0.9, f64::NAN, f64::INFINITY] {
            let e = FollowerSettings { brake_scale: bad, ..Default::default() }.validate().unwrap_err().to_string();
            assert!(e.contains("brake_scale"), "{e}");
        }
    }

    #[test]
    fn silence_stops_the_robot() {
        let mut f = follower();
        let mut seq = 0;
        run_clear(&mut f, &mut seq, T0, T0 + 1000 * MS);
        assert_eq!(f.command().level, Level::Clear);
        // No flags from now on.
        let last = T0 + 1000 * MS;
        let mut t = last;
        let wd = (f.settings().watchdog_s * 1e9) as u64;
        while t <= last + wd - 20 * MS {
            f.tick(t);
            t += DT;
        }
        assert_eq!(f.command().level, Level::Clear, "within the watchdog");
        while t <= last + wd + 20 * MS {
            f.tick(t);
            t += DT;
        }
        assert_eq!(f.command().level, Level::Stop);
        assert_ne!(f.command().causes & cause::WATCHDOG, 0);
        for _ in 0..200 {
            t += DT;
            f.tick(t);
        }
        assert_eq!(f.rate(), 0.0);
        // A fresh robot without any flags never moves.
        let mut g = follower();
        let s0 = g.path_time_s();
        for i in 1..100 {
            g.tick(T0 + i * DT);
        }
        assert_eq!((g.path_time_s(), g.command().level), (s0, Level::Stop));
    }

    #[test]
    fn resume_is_acceleration_bounded() {
        let mut f = follower();
        let mut seq = 0;
        run_clear(&mut f, &mut seq, T0, T0 + 2 * DT);
        let mut t = T0 + DT;
        let mut prev = f.rate();
        let a = f.settings().resume_rate_per_s;
        let mut reached = None;
        for i in 0..400 {
            t += DT;
            if i % 5 == 0 {
                seq += 1;
                f.receive(&flags(seq, 0, Level::Clear, 1.0), 1, t);
            }
            f.tick(t);
            let dr = f.rate() - prev;
            assert!(dr <= a * DT as f64 * 1e-9 + 1e-12, "rate rose by {dr} in one cycle");
            prev = f.rate();
            if f.rate() == 1.0 && reached.is_none() {
                reached = Some(t);
            }
        }
        let took = (reached.unwrap() - T0) as f64 * 1e-9;
        assert!(took >= 1.0 / a - 1e-9, "full speed after {took} s");
        // A SLOW caps the rate at its scale, a milder SLOW raises it at the same bound.
        for i in 0..100 {
            t += DT;
            if i % 5 == 0 {
                seq += 1;
                f.receive(&flags(seq, 0, Level::Slow, 0.3), 1, t);
            }
            f.tick(t);
        }
        assert_eq!(f.rate(), 0.3f32 as f64);
        let mut st = RobotState::default();
        f.fill_state(2, &mut st);
        assert_eq!(st.status & robot_status::REDUCED_SPEED, robot_status::REDUCED_SPEED);
    }

    /// Distance (max-norm, rad) from `q` to the segment between two waypoints.
    fn dist_to_segment(q: &[f64], a: &[f32], b: &[f32]) -> f64 {
        let mut best = f64::INFINITY;
        for k in 0..=20 {
            let u = k as f64 / 20.0;
            let d = (0..6).map(|j| (q[j] - (a[j] as f64 + u * (b[j] as f64 - a[j] as f64))).abs()).fold(0.0, f64::max);
            best = best.min(d);
        }
        best
    }

    #[test]
    fn the_published_plan_covers_the_executed_motion() {
        let mut f = follower();
        let mut rng = crate::rng::Rng::new(0x1234_5678);
        let mut next = || rng.unit();
        let mut seq = 0;
        let mut t = T0;
        let mut published: Vec<(u64, RobotState, Follower)> = Vec::new();
        let mut executed: Vec<(u64, f64, [f64; MAX_JOINTS])> = Vec::new();
        for i in 0..1500 {
            if i % 8 == 0 {
                seq += 1;
                let x = next();
                let (level, scale) = if x < 0.3 {
                    (Level::Stop, 0.0)
                } else if x < 0.6 {
                    (Level::Slow, (0.1 + 0.6 * next()) as f32)
                } else {
                    (Level::Clear, 1.0)
                };
                f.receive(&flags(seq, 0, level, scale), 1, t);
            }
            f.tick(t);
            executed.push((t, f.path_time_s(), q_of(&f)));
            if i % 25 == 0 {
                let mut st = RobotState::default();
                f.fill_state(i, &mut st);
                published.push((t, st, f.clone()));
            }
            t += DT;
        }
        let mut checked = 0;
        for (tp, st, at) in &published {
            let dt = st.plan_dt_ns;
            let horizon = dt * (st.n_plan as u64 - 1);
            for (te, s, q) in executed.iter().filter(|(te, _, _)| *te >= *tp && *te <= tp + horizon) {
                // Along the path, the robot is never ahead of the published fastest motion.
                let tau = (te - tp) as f64 * 1e-9;
                assert!(*s >= at.path_time_s() && *s <= at.fastest_path_time(tau) + 1e-12, "path time ahead of the plan");
                // The executed configuration lies on the published waypoints' polyline no later
                // than te (within the chord error of 10 ms waypoints on the plan's curves).
                let k_max = ((te - tp) / dt) as usize;
                let d = (0..=k_max.min(st.n_plan as usize - 2))
                    .map(|k| dist_to_segment(q, &st.plan[k], &st.plan[k + 1]))
                    .fold(f64::INFINITY, f64::min);
                assert!(d < 1e-3, "executed q at +{} ms is {d} rad off the published plan", (te - tp) / MS);
                checked += 1;
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn a_publisher_change_latches_stop_until_rearmed() {
        let mut f = follower();
        let mut seq = 0;
        run_clear(&mut f, &mut seq, T0, T0 + 1000 * MS);
        assert_eq!(f.command().level, Level::Clear);
        let mut t = T0 + 1000 * MS;
        // A new publisher restarts its seq at 1: accepted, but STOP is latched.
        assert_eq!(f.receive(&flags(1, 0, Level::Clear, 1.0), 2, t), Receipt::PublisherChanged);
        f.tick(t);
        assert_eq!(f.command().level, Level::Stop);
        assert_ne!(f.command().causes & cause::LATCHED, 0);
        for s in 2..50 {
            t += 20 * MS;
            assert_eq!(f.receive(&flags(s, 0, Level::Clear, 1.0), 2, t), Receipt::Accepted);
            f.tick(t);
            assert_eq!(f.command().level, Level::Stop, "latched");
        }
        assert_eq!(f.rate(), 0.0);
        f.rearm();
        t += 20 * MS;
        f.receive(&flags(50, 0, Level::Clear, 1.0), 2, t);
        f.tick(t);
        assert_eq!(f.command().level, Level::Clear);
        assert_eq!(f.counters().publisher_changes, 1);
    }

    #[test]
    fn stale_seq_is_ignored_unknown_levels_stop_and_the_most_restrictive_person_wins() {
        let mut f = follower();
        let t = T0 + 100 * MS;
        assert_eq!(f.receive(&flags(5, 0, Level::Clear, 1.0), 1, t), Receipt::Accepted);
        assert_eq!(f.receive(&flags(5, 0, Level::Stop, 0.0), 1, t), Receipt::StaleSeq);
        assert_eq!(f.receive(&flags(3, 0, Level::Stop, 0.0), 1, t), Receipt::StaleSeq);
        f.tick(t);
        assert_eq!(f.command().level, Level::Clear);
        // Two people: SLOW 0.6 and SLOW 0.2 → SLOW 0.2; a third CLEAR changes nothing.
        f.receive(&flags(6, 1, Level::Slow, 0.6), 1, t);
        f.receive(&flags(7, 2, Level::Slow, 0.2), 1, t);
        f.receive(&flags(8, 0, Level::Clear, 1.0), 1, t);
        f.tick(t);
        assert_eq!((f.command().level, f.command().target), (Level::Slow, 0.2f32 as f64));
        // An unknown level is STOP.
        let mut odd = flags(9, 3, Level::Clear, 1.0);
        odd.level = 7;
        f.receive(&odd, 1, t);
        f.tick(t);
        assert_eq!(f.command().level, Level::Stop);
        assert_ne!(f.command().causes & cause::UNKNOWN_LEVEL, 0);
        // A SLOW with a NaN scale stops.
        let mut g = follower();
        g.receive(&flags(1, 0, Level::Slow, f32::NAN), 1, t);
        g.tick(t);
        assert_eq!((g.command().level, g.command().target), (Level::Slow, 0.0));
    }

    #[test]
    fn bad_settings_are_named() {
        let m = ur5e();
        let plan = pick_and_place(&m, &PickPlaceSettings::default()).unwrap();
        let s = FollowerSettings { watchdog_s: 0.0, ..Default::default() };
        let e = Follower::new(m.clone(), plan.clone(), s, 0.0, 0).unwrap_err().to_string();
        assert!(e.contains("watchdog_s"), "{e}");
        let s = FollowerSettings { plan_steps: 500, ..Default::default() };
        assert!(Follower::new(m.clone(), plan.clone(), s, 0.0, 0).unwrap_err().to_string().contains("plan_steps"));
        assert!(Follower::new(m, plan, FollowerSettings::default(), f64::NAN, 0).is_err());
    }
}
