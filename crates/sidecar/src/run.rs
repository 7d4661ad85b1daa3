//! The sidecar loop behind `forewarn run`: pose frames in, one [`HazardFlags`] per frame out,
//! heartbeats in between, over iceoryx2 shared memory.
//!
//! Input → output: the `pose` and `robot` services → the `hazard` service (one answer per pose
//! frame, matched by `person` + `pose_seq`, plus heartbeats) and the `prediction` service.
//! Called by `forewarn run` (the `run` subcommand), `demo` (as a child process) and the tests.
//!
//! # How it waits
//! One timed wait on the pose event listener (`Listener::timed_wait`), with the timeout set to
//! the time left until the next tick (half the heartbeat period). A pose wake-up drains the
//! robot queue (newest state wins; it is polled, not waited on), then every queued pose frame:
//! each runs through the [`Pipeline`] and its answer is published and notified before the next
//! frame is read. The tick, due by the clock whether or not frames arrive, drains both queues
//! again (which also attaches the subscribers to publishers that appeared since: iceoryx2
//! drops samples without a word for a subscriber that has not attached yet once its queue is
//! full), drives the fail-safe timers ([`Pipeline::heartbeats`]), checks for SIGINT/SIGTERM and
//! writes the slow counter log. There is no sleep loop; an idle sidecar sleeps in the kernel
//! until a frame or the tick is due.
//!
//! ## Waking before the frame (`run.wake = "spin-before-frame"`, the default)
//! A CPU that halts between 60 Hz frames pays for waking up on the next frame: measured in
//! `forewarn run` itself, its per-frame compute was ≈ 2.5 × the same pipeline warm
//! (docs/latency.md, "The cold frame"). So the loop measures the interval between frame
//! bursts ([`FrameClock`]; frames of several people within a quarter period, or within
//! 0.5 ms, are one burst; two agreeing intervals re-seed the period after a rate change) and,
//! while the stream is steady (the last interval within ±25 % of the smoothed one, period
//! 2 ms … 1 s), wakes `run.wake_lead_us` before the next burst is due, then polls the pose
//! queue without blocking ([`Receiver::has_samples`]) for at most `run.spin_us`. The wake-up
//! itself must be precise, and the event wait's timeout is not (it is the event socket's
//! receive timeout, counted in kernel ticks of 1–4 ms: measured, a wait meant to end 300 µs
//! before the frame was still asleep when the frame's own wake-up came): so the event wait ends
//! [`NAP_WINDOW_NS`] before the wake-up, and that last stretch is slept in naps of [`NAP_NS`]
//! (`nanosleep`, precise to the timer slack) with a look at the queue between them — a frame
//! that comes early waits at most one nap. A frame found is answered at once; none found (late, or the stream
//! stopped) falls back to the blocking wait, and the next spin waits for the next due time.
//! Faster or irregular streams use the blocking wait only (a busy stream keeps the CPU awake by
//! itself). Cost per frame: at most `spin_us` of spinning (≈ the lead plus the arrival jitter
//! in practice) and ≈ 50 naps; measured at 60 Hz in docs/latency.md; `run.wake = "event"` is the plain
//! blocking wait. PM QoS (`cpu_latency_us`) stays a separate, opt-in, system-wide choice.
//!
//! Waking alone leaves the caches cold: with `run.rehearse = true` (the default) the wake-up
//! first brings each person's second copy of the stage state up to date
//! ([`Pipeline::rehearse`], starting no replay after the frame is due), so that the frame is
//! answered by state, code and tables used a moment before (the pipeline's "Rehearsal").
//!
//! Robot state is read on pose wake-ups and ticks, so its receive time is taken as the time of
//! the previous drain (it arrived after that): the robot watchdog can only err towards STOP,
//! by at most one tick.
//!
//! # Fail safe
//! * No pose frame of a person for longer than `watchdog.pose_ms` → `STOP` + `POSE_STALE`,
//!   published on the tick although no frame arrives; nobody tracked at all → the same for
//!   person [`crate::pipeline::NO_PERSON`].
//! * No robot state, or none newer than `watchdog.robot_ms` (by receive time) → every answer
//!   is `STOP` + `ROBOT_STATE_STALE`.
//! * Heartbeat: every tracked person gets a `HazardFlags` at least every
//!   `1 / watchdog.heartbeat_hz` (bit `HEARTBEAT` when it is not an answer to a new frame).
//!
//! ## What a robot control loop must do
//! Keep the newest `HazardFlags` per person (and the newest overall) with the time it was
//! *received*. Each control cycle, the commanded level is the most restrictive of:
//! every kept level; `STOP` if nothing was received for longer than its own watchdog (e.g.
//! 2–3 heartbeat periods — a missing heartbeat *is* a STOP); `STOP` for any `level` value it
//! does not know. It resumes only when fresh flags say so. The sidecar exiting, hanging or
//! losing its shared memory therefore stops the robot instead of leaving the last CLEAR in force.
//! It reads the flags with their publisher id ([`Receiver::receive_with_origin`]) and latches
//! STOP when the id changes, until an operator re-arms (docs/threat-model.md).
//!
//! `ipc` must be the sidecar's node ([`Ipc::open_sidecar`]): it creates the services, checks the
//! settings of any it finds, and is the only node allowed to publish flags and predictions.
//!
//! # Signals and errors
//! SIGINT / SIGTERM (iceoryx2's handler, checked through [`Ipc::termination_requested`] on
//! every tick, so within half a heartbeat period) end the loop cleanly; the ports and services
//! are released on return. Send or receive errors are counted; more than
//! [`MAX_CONSECUTIVE_IPC_ERRORS`] in a row end the loop with an error (non-zero exit).
//!
//! # Cost and allocation
//! Per frame: one pipeline step, one receive copy, one or two loan → write → send → notify.
//! forewarn's code allocates nothing per frame, nor does the wake-up (a `Listener` timed wait;
//! the iceoryx2 `WaitSet` this loop used before builds two `Vec`s per wake-up). The residue is
//! iceoryx2 0.10's `Publisher::loan_uninit`: one 48-byte shared-state object per sample
//! (`ChunkMutSharedState`), so **2 allocations (96 B) per frame** — the `HazardFlags` answer and
//! the `Prediction` (1 with `publish_prediction = false`), freed within the frame; plus one per
//! heartbeat. Measured with `forewarn latency --restart 0` (whole process, 60 Hz): 4.00 per frame
//! with the WaitSet, 2.00 with this loop (docs/latency.md).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::clock::monotonic_ns;
use crate::config::{Settings, WakeMode};
use crate::ipc::{Ipc, IpcSetupError, Receiver, Sender};
use crate::pipeline::{ForecastStage, HazardStage, Pipeline};
use crate::wire::{HazardFlags, PoseFrame, Prediction, RobotState};

/// With `spin-before-frame`: the last stretch before the wake-up is slept in naps of
/// [`NAP_NS`] instead of the event wait, whose timeout is too coarse (module doc).
pub const NAP_WINDOW_NS: u64 = 5_000_000;
/// One nap: a frame that comes early waits at most this long (plus the timer's slack).
pub const NAP_NS: u64 = 100_000;

/// Consecutive IPC failures after which the loop gives up.
pub const MAX_CONSECUTIVE_IPC_ERRORS: u32 = 1000;

/// The loop could not start or had to stop.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// Opening a service or port failed.
    #[error(transparent)]
    Ipc(#[from] IpcSetupError),
    /// The WaitSet could not be created or an attachment failed (not produced since the loop
    /// waits on the pose listener; kept so that matches on this enum keep compiling).
    #[error("iceoryx2 WaitSet: {0}")]
    WaitSet(String),
    /// IPC kept failing.
    #[error("{count} consecutive IPC errors, last: {last}")]
    IpcFailing {
        /// How many in a row.
        count: u32,
        /// The last one.
        last: String,
    },
}

/// Counters of one run (also logged on the slow tick).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunCounters {
    /// Pose frames received.
    pub pose_frames: u64,
    /// Robot states received.
    pub robot_states: u64,
    /// Hazard flags published (answers + heartbeats).
    pub flags_published: u64,
    /// Of which heartbeats.
    pub heartbeats: u64,
    /// Predictions published.
    pub predictions_published: u64,
    /// Failed sends.
    pub send_errors: u64,
    /// Failed receives.
    pub receive_errors: u64,
    /// Pose-queue drains (wake-ups and ticks).
    pub wakeups: u64,
    /// Frames answered while the robot state was missing or stale.
    pub robot_stale_frames: u64,
    /// Spins before a due frame that found it (`spin-before-frame`).
    pub spin_hits: u64,
    /// Spins that ended without a frame (it came late, or not at all).
    pub spin_misses: u64,
}

/// When the next pose frame is due: the smoothed interval between frame bursts, as this loop
/// noticed them (its own clock; the frames' stamps are not trusted for this).
///
/// # Allocation
/// None.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameClock {
    /// Smoothed interval between bursts, ns (0 until two bursts were seen).
    period_ns: u64,
    /// When the last burst's first frame was noticed, ns (0: none yet).
    last_ns: u64,
    /// The last interval, ns.
    last_interval_ns: u64,
}

impl FrameClock {
    /// Shortest period the spin is used for: a faster stream keeps the CPU awake by itself.
    pub const MIN_PERIOD_NS: u64 = 2_000_000;
    /// Longest period the spin is used for.
    pub const MAX_PERIOD_NS: u64 = 1_000_000_000;

    /// A frame was noticed at `t_ns` (the first of a drain).
    pub fn on_frame(&mut self, t_ns: u64) {
        if self.last_ns == 0 {
            self.last_ns = t_ns;
            return;
        }
        let dt = t_ns.saturating_sub(self.last_ns);
        if dt < Self::MIN_PERIOD_NS / 4 || (self.period_ns != 0 && dt < self.period_ns / 4) {
            return; // the same burst (another person's frame of the same instant)
        }
        let previous = self.last_interval_ns;
        self.last_ns = t_ns;
        self.last_interval_ns = dt;
        let dt = dt.min(Self::MAX_PERIOD_NS.saturating_mul(4));
        // Two intervals in a row that agree with each other but not with the smoothed period
        // (a new rate): start again from them; otherwise smooth.
        let agree = previous.abs_diff(dt) <= dt / 8;
        self.period_ns = if self.period_ns == 0 || (agree && self.period_ns.abs_diff(dt) > dt / 4) {
            dt
        } else {
            (7 * self.period_ns + dt) / 8
        };
    }

    /// The smoothed period, ns (0: not known yet).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// When the next burst is due, while the stream is steady (see the module doc).
    pub fn next_due(&self) -> Option<u64> {
        let p = self.period_ns;
        let steady = (Self::MIN_PERIOD_NS..=Self::MAX_PERIOD_NS).contains(&p) && self.last_interval_ns.abs_diff(p) <= p / 4;
        steady.then(|| self.last_ns.saturating_add(p))
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// SIGINT or SIGTERM.
    Signal,
    /// The stop flag passed to [`serve`] was set.
    StopFlag,
}

/// The result of [`serve`].
#[derive(Debug, Clone, Copy)]
pub struct RunReport {
    /// Why it ended.
    pub end: RunEnd,
    /// IPC-side counters.
    pub counters: RunCounters,
}

struct Loop<'a, F, H> {
    pipeline: &'a mut Pipeline<F, H>,
    pose_rx: &'a Receiver<PoseFrame>,
    robot_rx: &'a Receiver<RobotState>,
    hazard_tx: &'a Sender<HazardFlags>,
    prediction_tx: Option<&'a Sender<Prediction>>,
    robot: RobotState,
    robot_rx_ns: u64,
    /// When the robot queue was last drained: a state found now arrived after it.
    last_robot_drain_ns: u64,
    have_robot: bool,
    robot_watchdog_ns: u64,
    seq: u64,
    prediction: Box<Prediction>,
    counters: RunCounters,
    consecutive_errors: u32,
    last_error: &'static str,
    clock: FrameClock,
}

impl<F: ForecastStage, H: HazardStage> Loop<'_, F, H> {
    fn error(&mut self, what: &'static str) {
        self.consecutive_errors = self.consecutive_errors.saturating_add(1);
        self.last_error = what;
    }

    fn drain_robot(&mut self) {
        if self.robot_rx.consume_wakeups().is_err() {
            self.counters.receive_errors += 1;
        }
        // The robot queue is drained on pose wake-ups and ticks, not on its own wake-ups, so a
        // state found now arrived at some time since the previous drain: take that earlier
        // time as its receive time (the robot watchdog errs towards STOP by at most one tick).
        let now = monotonic_ns();
        let arrived_after = self.last_robot_drain_ns;
        self.last_robot_drain_ns = now;
        loop {
            match self.robot_rx.receive() {
                Ok(Some(r)) => {
                    self.robot = r;
                    self.robot_rx_ns = arrived_after;
                    self.have_robot = true;
                    self.counters.robot_states += 1;
                }
                Ok(None) => break,
                Err(_) => {
                    self.counters.receive_errors += 1;
                    self.error("robot receive failed");
                    break;
                }
            }
        }
    }

    fn fresh_robot(&self, now_ns: u64) -> Option<&RobotState> {
        (self.have_robot && now_ns.saturating_sub(self.robot_rx_ns) <= self.robot_watchdog_ns).then_some(&self.robot)
    }

    fn publish(&mut self, flags: &HazardFlags, with_prediction: bool) {
        self.seq += 1;
        let mut out = *flags;
        out.seq = self.seq;
        out.publish_ns = monotonic_ns();
        match self.hazard_tx.send(&out) {
            Ok(_) => {
                self.counters.flags_published += 1;
                self.consecutive_errors = 0;
            }
            Err(_) => {
                self.counters.send_errors += 1;
                self.error("hazard send failed");
            }
        }
        if with_prediction && let Some(tx) = self.prediction_tx {
            self.pipeline.fill_prediction(&out, &mut self.prediction);
            match tx.send(&self.prediction) {
                Ok(_) => self.counters.predictions_published += 1,
                Err(_) => {
                    self.counters.send_errors += 1;
                    self.error("prediction send failed");
                }
            }
        }
    }

    /// Drains the robot queue, then answers every queued pose frame. `consume`: also consume
    /// the pose wake-ups (the tick does; after a pose wait they are already consumed).
    fn on_pose(&mut self, consume: bool) {
        self.counters.wakeups += 1;
        self.drain_robot();
        if consume && self.pose_rx.consume_wakeups().is_err() {
            self.counters.receive_errors += 1;
        }
        let mut first = true;
        loop {
            let frame = match self.pose_rx.receive() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(_) => {
                    self.counters.receive_errors += 1;
                    self.error("pose receive failed");
                    break;
                }
            };
            self.counters.pose_frames += 1;
            let now = monotonic_ns();
            if first {
                first = false;
                self.clock.on_frame(now);
            }
            let robot = self.fresh_robot(now).copied();
            if robot.is_none() {
                self.counters.robot_stale_frames += 1;
            }
            // Copy out of the pipeline so `publish` can borrow it for the prediction.
            let flags = *self.pipeline.step(&frame, robot.as_ref(), now);
            self.publish(&flags, true);
        }
        // the answers are out: the rehearsed copies that fell behind catch up but for one event
        self.pipeline.catch_up();
    }

    fn on_tick(&mut self) {
        // Also drains the pose queue: it attaches the subscriber to publishers that appeared
        // since the last receive (a publisher waits on a full queue only once the subscriber
        // has attached) and answers frames whose wake-up was missed.
        self.on_pose(true);
        let now = monotonic_ns();
        let robot = self.fresh_robot(now).copied();
        // Heartbeats are collected first (the pipeline is borrowed while it emits them);
        // at most MAX_PEOPLE + 1 per tick (one per person, or the nobody heartbeat).
        let mut due = heapless::Vec::<HazardFlags, { crate::pipeline::MAX_PEOPLE + 1 }>::new();
        self.pipeline.heartbeats(robot.as_ref(), now, |f| {
            let _ = due.push(*f);
        });
        for f in &due {
            self.counters.heartbeats += 1;
            self.publish(f, false);
        }
        // heartbeats evaluated by the live stages are events for the rehearsed copies too
        // (frames that stop for a while would otherwise leave them too far behind)
        self.pipeline.catch_up();
    }
}

/// Runs the sidecar loop on `ipc` until SIGINT/SIGTERM or until `stop` is set.
///
/// # Errors
/// [`RunError`] when a service or port cannot be set up, or IPC keeps failing.
pub fn serve<F: ForecastStage, H: HazardStage>(
    ipc: &Ipc,
    pipeline: &mut Pipeline<F, H>,
    settings: &Settings,
    stop: Option<&AtomicBool>,
) -> Result<RunReport, RunError> {
    serve_counting(ipc, pipeline, settings, stop, None)
}

/// [`serve`], logging the process's heap allocations per frame on the slow tick:
/// `alloc_count` returns the allocations made so far (the binary's counting allocator).
///
/// # Errors
/// As [`serve`].
pub fn serve_counting<F: ForecastStage, H: HazardStage>(
    ipc: &Ipc,
    pipeline: &mut Pipeline<F, H>,
    settings: &Settings,
    stop: Option<&AtomicBool>,
    alloc_count: Option<&dyn Fn() -> u64>,
) -> Result<RunReport, RunError> {
    let pose_rx = ipc.pose_receiver()?;
    let robot_rx = ipc.robot_receiver()?;
    let hazard_tx = ipc.hazard_sender()?;
    let prediction_tx = if settings.publish_prediction { Some(ipc.prediction_sender()?) } else { None };

    let tick_period = (settings.heartbeat_period / 2).max(Duration::from_millis(1));
    let tick_ns = u64::try_from(tick_period.as_nanos()).unwrap_or(u64::MAX);

    let mut lp = Loop {
        pipeline,
        pose_rx: &pose_rx,
        robot_rx: &robot_rx,
        hazard_tx: &hazard_tx,
        prediction_tx: prediction_tx.as_ref(),
        robot: RobotState::default(),
        robot_rx_ns: 0,
        last_robot_drain_ns: 0,
        have_robot: false,
        robot_watchdog_ns: u64::try_from(settings.robot_watchdog.as_nanos()).unwrap_or(u64::MAX),
        seq: 0,
        prediction: Box::new(Prediction::default()),
        counters: RunCounters::default(),
        consecutive_errors: 0,
        last_error: "",
        clock: FrameClock::default(),
    };
    let spin_mode = settings.wake.mode == WakeMode::SpinBeforeFrame;
    let lead_ns = u64::try_from(settings.wake.lead.as_nanos()).unwrap_or(u64::MAX);
    let spin_ns = u64::try_from(settings.wake.spin.as_nanos()).unwrap_or(u64::MAX);
    // (the config turns rehearsal on with `spin-before-frame` only)
    let rehearse = settings.wake.rehearse;
    // The due time the last spin was for: one spin per due frame.
    let mut spun_for = 0u64;
    // iceoryx2 installs its SIGINT/SIGTERM handler on the first check; do it before announcing
    // readiness so that a termination request right after start ends the loop cleanly instead
    // of killing the process with the default action.
    if ipc.termination_requested(Duration::ZERO) {
        return Ok(RunReport { counters: lp.counters, end: RunEnd::Signal });
    }
    tracing::info!(
        pose = %ipc.names().pose,
        robot = %ipc.names().robot,
        hazard = %ipc.names().hazard,
        prediction = %ipc.names().prediction,
        max_people = settings.max_people,
        wake = ?settings.wake.mode,
        wake_lead_us = settings.wake.lead.as_micros() as u64,
        spin_us = settings.wake.spin.as_micros() as u64,
        rehearse,
        "sidecar ready"
    );
    // The first tick publishes the nobody-tracked STOP at once, so readers see the sidecar.
    lp.on_tick();

    let stats_ns = u64::try_from(settings.stats_interval.as_nanos()).unwrap_or(u64::MAX);
    let mut last_stats = monotonic_ns();
    let mut last_allocs = alloc_count.map_or(0, |f| f());
    let mut last_frames = 0u64;
    let mut next_tick = monotonic_ns().saturating_add(tick_ns);
    let end = loop {
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            break RunEnd::StopFlag;
        }
        let now = monotonic_ns();
        if now >= next_tick {
            // The tick: fail-safe timers, heartbeats, the periodic drain, signals, stats.
            lp.on_tick();
            next_tick = next_tick.saturating_add(tick_ns);
            if next_tick <= now {
                // Late by more than a period (the machine stalled): do not burst to catch up.
                next_tick = now.saturating_add(tick_ns);
            }
            if ipc.termination_requested(Duration::ZERO) {
                break RunEnd::Signal;
            }
            if lp.consecutive_errors >= MAX_CONSECUTIVE_IPC_ERRORS {
                return Err(RunError::IpcFailing { count: lp.consecutive_errors, last: lp.last_error.to_string() });
            }
            if now.saturating_sub(last_stats) >= stats_ns {
                last_stats = now;
                log_counters(&lp.counters, lp.pipeline);
                if let Some(count) = alloc_count {
                    let a = count();
                    let frames = lp.counters.pose_frames - last_frames;
                    if frames > 0 {
                        tracing::info!(
                            allocations = a - last_allocs,
                            frames,
                            allocations_per_frame = (a - last_allocs) as f64 / frames as f64,
                            "sidecar heap allocations since the last tick (whole process, IPC and logging included)"
                        );
                    }
                    last_allocs = a;
                    last_frames = lp.counters.pose_frames;
                }
            }
            continue;
        }
        // Spin before a due frame, or sleep until it is time to (see the module doc).
        let mut until = next_tick;
        if spin_mode && let Some(due) = lp.clock.next_due().filter(|d| *d != spun_for) {
            let wake_at = due.saturating_sub(lead_ns);
            if now >= wake_at {
                spun_for = due;
                if rehearse {
                    // bring the second copies up to date (rehearsal, see the pipeline's doc),
                    // starting no replay after the frame is due
                    lp.pipeline.rehearse(due);
                }
                let spin_end = now.saturating_add(spin_ns).min(next_tick);
                let mut found = false;
                loop {
                    match pose_rx.has_samples() {
                        Ok(true) => {
                            found = true;
                            break;
                        }
                        Ok(false) => {}
                        Err(_) => {
                            lp.counters.receive_errors += 1;
                            lp.error("pose queue poll failed");
                            break;
                        }
                    }
                    if monotonic_ns() >= spin_end {
                        break;
                    }
                    std::hint::spin_loop();
                }
                if found {
                    lp.counters.spin_hits += 1;
                    // Answer first; the wake-up of this frame is consumed afterwards, and a
                    // frame whose wake-up that consumed too is drained right away.
                    lp.on_pose(false);
                    if pose_rx.consume_wakeups().is_err() {
                        lp.counters.receive_errors += 1;
                    }
                    if pose_rx.has_samples().unwrap_or(true) {
                        lp.on_pose(false);
                    }
                } else {
                    lp.counters.spin_misses += 1;
                }
                continue;
            }
            if now.saturating_add(NAP_WINDOW_NS) >= wake_at {
                // Close to the wake-up: the event wait's timeout is too coarse for it (the
                // socket's receive timeout runs in kernel ticks of 1–4 ms), so nap in short,
                // precise sleeps, looking at the queue between them.
                match pose_rx.has_samples() {
                    Ok(true) => {
                        lp.on_pose(false);
                        if pose_rx.consume_wakeups().is_err() {
                            lp.counters.receive_errors += 1;
                        }
                        if pose_rx.has_samples().unwrap_or(true) {
                            lp.on_pose(false);
                        }
                    }
                    Ok(false) => std::thread::sleep(Duration::from_nanos(NAP_NS.min(wake_at - now))),
                    Err(_) => {
                        lp.counters.receive_errors += 1;
                        lp.error("pose queue poll failed");
                    }
                }
                continue;
            }
            // Far from it: the event wait, ending a nap window before the wake-up.
            until = until.min(wake_at - NAP_WINDOW_NS);
        }
        // Sleep on the pose event until a frame is notified, the tick is due or it is time to
        // spin. The notifications are consumed by the wait itself.
        match pose_rx.listener().timed_wait(|_| {}, Duration::from_nanos(until - now)) {
            Ok(0) => {}
            Ok(_) => lp.on_pose(false),
            Err(_) => {
                // Also a signal interrupting the wait: the tick checks for termination.
                lp.counters.receive_errors += 1;
                lp.error("pose wake-up wait failed");
            }
        }
        if lp.consecutive_errors >= MAX_CONSECUTIVE_IPC_ERRORS {
            return Err(RunError::IpcFailing { count: lp.consecutive_errors, last: lp.last_error.to_string() });
        }
    };
    log_counters(&lp.counters, lp.pipeline);
    Ok(RunReport { end, counters: lp.counters })
}

fn log_counters<F, H>(c: &RunCounters, p: &Pipeline<F, H>)
where
    F: ForecastStage,
    H: HazardStage,
{
    let pc = p.counters();
    tracing::info!(
        frames = c.pose_frames,
        robot_states = c.robot_states,
        flags = c.flags_published,
        heartbeats = c.heartbeats,
        clear = pc.per_level[0],
        slow = pc.per_level[1],
        stop = pc.per_level[2],
        people = p.people(),
        capacity_refusals = pc.capacity_refusals,
        robot_stale_frames = c.robot_stale_frames,
        spin_hits = c.spin_hits,
        spin_misses = c.spin_misses,
        overruns = pc.overruns,
        max_compute_us = pc.max_compute_ns / 1000,
        send_errors = c.send_errors,
        receive_errors = c.receive_errors,
        rehearsed = pc.rehearsed,
        rehearsed_answers = pc.rehearsed_answers,
        rehearsal_forced = pc.rehearsal_forced,
        rehearsal_mismatches = pc.rehearsal_mismatches,
        "sidecar counters"
    );
    if pc.rehearsal_mismatches > 0 {
        tracing::warn!(
            mismatches = pc.rehearsal_mismatches,
            "a rehearsed copy recomputed a different answer from the same inputs (a fault: \
             nondeterminism or corrupted memory); those copies are no longer used"
        );
    }
}

/// Short model spec for the bundled synthetic-task model: the same embedded, pre-fitted file as
/// [`crate::assets::BUILTIN_MODEL`] (`models/synthetic-default.fwm`, fitted by `forewarn fit`
/// with the command in models/README.md). Until 2026-12-20 this spec built a ridge model at
/// start-up; the sidecar needs no fitting code at run time now.
pub const BUILTIN_SYNTHETIC_MODEL: &str = "builtin:synthetic";

/// Getting the model failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelLoadError {
    /// The model file could not be read or is invalid.
    #[error("model file {path}: {cause}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        cause: String,
    },
}

/// The model named by `spec`: a model file written by `forewarn fit`, the embedded default
/// model ([`crate::assets::BUILTIN_MODEL`], also the fallback for an absent
/// [`crate::assets::DEFAULT_MODEL_FILE`]; [`BUILTIN_SYNTHETIC_MODEL`] names it too).
///
/// # Errors
/// [`ModelLoadError`] naming the file and the cause.
pub fn load_model(spec: &std::path::Path) -> Result<crate::model::Model, ModelLoadError> {
    let spec =
        if spec.as_os_str() == BUILTIN_SYNTHETIC_MODEL { std::path::Path::new(crate::assets::BUILTIN_MODEL) } else { spec };
    match crate::assets::model(spec) {
        Ok(crate::assets::Source::File) => model_file_load(spec),
        Ok(crate::assets::Source::Builtin { spec, data }) => {
            crate::model_file::from_bytes(data).map_err(|e| ModelLoadError::File { path: spec.to_string(), cause: e.to_string() })
        }
        Err(e) => Err(ModelLoadError::File {
            path: e.spec,
            cause: format!("no such built-in model (known: {BUILTIN_SYNTHETIC_MODEL}, {})", e.known),
        }),
    }
}

fn model_file_load(path: &std::path::Path) -> Result<crate::model::Model, ModelLoadError> {
    if !path.exists() {
        return Err(ModelLoadError::File {
            path: path.display().to_string(),
            cause: format!("no such file (fit one with `forewarn fit`, or use `--model {BUILTIN_SYNTHETIC_MODEL}`)"),
        });
    }
    crate::model_file::load(path).map_err(|e| ModelLoadError::File { path: path.display().to_string(), cause: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RawConfig;
    use crate::forecast::Forecast;
    use crate::ipc::ServiceNames;
    use crate::pipeline::{NO_PERSON, PipelineSettings};
    use crate::wire::{ALL_JOINTS_VALID, Level, reason};
    use std::sync::Arc;

    struct Echo(Forecast);
    impl ForecastStage for Echo {
        fn step(&mut self, frame: &PoseFrame, _now: u64) -> &Forecast {
            self.0.pose_seq = frame.seq;
            self.0.current[9][0] = frame.joints[9][0] as f64;
            &self.0
        }
        fn forecast(&self) -> &Forecast {
            &self.0
        }
        fn reset(&mut self) {}
    }
    struct Clear;
    impl HazardStage for Clear {
        fn evaluate(&mut self, f: &Forecast, _r: Option<&RobotState>, _n: u64, out: &mut HazardFlags) {
            out.level = 0;
            out.min_separation_m = f.current[9][0] as f32;
            out.speed_scale = 1.0;
        }
        fn sphere_radius(&self, _j: usize, s: f64, r: f64) -> f64 {
            s + r
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn the_frame_clock_predicts_a_steady_stream_and_nothing_else() {
        const MS: u64 = 1_000_000;
        let mut c = FrameClock::default();
        assert_eq!(c.next_due(), None);
        // 60 Hz, two people 40 µs apart: one burst per period.
        let p = 16_667_000u64;
        for k in 1..=20u64 {
            c.on_frame(k * p);
            c.on_frame(k * p + 40_000);
        }
        assert!(c.period_ns().abs_diff(p) < 100_000, "period {}", c.period_ns());
        let due = c.next_due().expect("steady");
        assert!(due.abs_diff(21 * p) < 100_000);
        // A missed frame (2 periods) is not steady: no prediction until the rhythm is back.
        c.on_frame(22 * p);
        assert_eq!(c.next_due(), None);
        c.on_frame(23 * p);
        assert!(c.next_due().is_some());
        // A new rate (30 Hz): two agreeing intervals re-seed the period.
        for k in 1..=3u64 {
            c.on_frame(23 * p + 2 * k * p);
        }
        assert!(c.period_ns().abs_diff(2 * p) < 100_000, "period {}", c.period_ns());
        assert!(c.next_due().is_some_and(|d| d.abs_diff(31 * p) < 100_000));
        // 1 kHz keeps the CPU awake by itself: no spin.
        let mut fast = FrameClock::default();
        for k in 1..=100u64 {
            fast.on_frame(k * MS);
        }
        assert_eq!(fast.next_due(), None);
        // A huge gap never overflows.
        let mut g = FrameClock::default();
        g.on_frame(1);
        g.on_frame(u64::MAX);
        g.on_frame(u64::MAX);
        assert_eq!(g.next_due(), None);
    }

    #[test]
    fn model_spec_loads_a_model_file_or_the_embedded_one() {
        let builtin = load_model(std::path::Path::new(BUILTIN_SYNTHETIC_MODEL)).expect("builtin");
        assert!(builtin.provenance.synthetic);
        assert_eq!((builtin.window, builtin.horizon), (240, 60));
        // the embedded fitted file, with the recorded cycles the default forecaster replays
        let embedded = load_model(std::path::Path::new(crate::assets::BUILTIN_MODEL)).expect("embedded");
        assert_eq!(builtin, embedded);
        assert_eq!(builtin.cycles.len(), 9);
        crate::predict::Predictor::new(&builtin, &crate::predict::PredictorSettings::default()).expect("ensemble predictor");
        let dir = std::env::temp_dir().join(format!("forewarn-run-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("m.fwm");
        crate::model_file::save(&path, &builtin).expect("save");
        let again = load_model(&path).expect("load file");
        assert_eq!(again.models.len(), builtin.models.len());
        let missing = load_model(&dir.join("absent.fwm")).expect_err("missing file");
        assert!(missing.to_string().contains("absent.fwm"), "{missing}");
    }

    #[test]
    fn every_frame_is_answered_once_and_heartbeats_flow_when_frames_stop() {
        let prefix = format!("forewarn-run-test-{}", std::process::id());
        let mut raw = RawConfig::default();
        raw.services.pose = format!("{prefix}/pose");
        raw.services.robot = format!("{prefix}/robot");
        raw.services.hazard = format!("{prefix}/hazard");
        raw.services.prediction = format!("{prefix}/prediction");
        raw.watchdog.pose_ms = 50;
        raw.watchdog.heartbeat_hz = 40.0;
        // The hazard service drops the oldest answer when a reader falls behind (by design: a
        // stuck reader must not stall the sidecar). On a loaded machine this test's reader can
        // lag a whole burst, so give it room for every answer and heartbeat of the run.
        raw.ipc.hazard_buffer = 1024;
        let settings = raw.validate().expect("valid");
        let names = ServiceNames::with_prefix(&prefix);
        let stop = Arc::new(AtomicBool::new(false));

        let server = {
            let settings = settings.clone();
            let names = names.clone();
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let ipc = Ipc::open_sidecar("forewarn-run-test-sidecar", &names, &settings.capacities).expect("ipc");
                let mut p =
                    Pipeline::from_stages(PipelineSettings::from(&settings), || (Echo(Forecast::with_capacity(2)), Clear));
                serve(&ipc, &mut p, &settings, Some(&stop)).expect("serve")
            })
        };

        let ipc = Ipc::open("forewarn-run-test-client", &names, &settings.capacities).expect("ipc");
        let flags_rx = ipc.hazard_receiver().expect("flags rx");
        let robot_tx = ipc.robot_sender().expect("robot tx");
        let pose_tx = ipc.pose_sender().expect("pose tx");
        // A publisher's samples reach a subscriber only once the subscriber has attached to it
        // (before that, iceoryx2 drops what does not fit the queue without a word). The
        // sidecar attaches on every tick, before it publishes that tick's heartbeats. So two
        // heartbeats published after `pose_tx` exists prove a tick drained the pose queue
        // since then; heartbeats queued before it (a loaded machine is slow to create ports)
        // prove nothing and are skipped.
        let pose_tx_ns = monotonic_ns();
        let t0 = std::time::Instant::now();
        let mut beats = 0;
        while beats < 2 {
            if let Some(f) = flags_rx.receive().expect("rx") {
                assert_eq!((f.person, f.level()), (NO_PERSON, Level::Stop));
                if f.publish_ns > pose_tx_ns {
                    beats += 1;
                }
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "sidecar did not come up");
            std::thread::sleep(Duration::from_millis(2));
        }

        let mut answers = Vec::new();
        let mut heartbeats = Vec::new();
        let n = 300u64;
        for seq in 1..=n {
            robot_tx.send(&RobotState { seq, ..Default::default() }).expect("robot send");
            let mut f = PoseFrame { seq, stamp_ns: monotonic_ns(), person: 1, valid: ALL_JOINTS_VALID, ..Default::default() };
            f.joints[9][0] = seq as f32;
            pose_tx.send(&f).expect("pose send");
            while let Some(a) = flags_rx.receive().expect("rx") {
                if a.reasons & reason::HEARTBEAT != 0 { heartbeats.push(a) } else { answers.push(a) }
            }
        }
        let t1 = std::time::Instant::now();
        while answers.len() < n as usize && t1.elapsed() < Duration::from_secs(10) {
            while let Some(a) = flags_rx.receive().expect("rx") {
                if a.reasons & reason::HEARTBEAT != 0 { heartbeats.push(a) } else { answers.push(a) }
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let seqs: Vec<u64> = answers.iter().map(|a| a.pose_seq).collect();
        assert_eq!(seqs, (1..=n).collect::<Vec<_>>(), "one answer per frame, in order");
        assert!(answers.iter().all(|a| a.person == 1 && a.level() == Level::Clear && a.robot_seq > 0));
        assert!(answers.iter().all(|a| a.min_separation_m == a.pose_seq as f32));

        // Frames stop: within the watchdog (+ a tick) the heartbeat turns to pose-stale STOP.
        let t2 = std::time::Instant::now();
        let stale = loop {
            if let Some(a) = flags_rx.receive().expect("rx")
                && a.person == 1
                && a.reasons & reason::POSE_STALE != 0
            {
                break a;
            }
            assert!(t2.elapsed() < Duration::from_secs(5), "no pose-stale STOP");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(stale.level(), Level::Stop);
        assert_ne!(stale.reasons & reason::HEARTBEAT, 0);
        assert_eq!(stale.pose_seq, n);

        stop.store(true, Ordering::Relaxed);
        let report = server.join().expect("join");
        assert_eq!(report.end, RunEnd::StopFlag);
        assert_eq!(report.counters.pose_frames, n);
        assert_eq!(report.counters.send_errors, 0);
    }
}
