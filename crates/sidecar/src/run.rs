//! The sidecar loop behind `forewarn run`: pose frames in, one [`HazardFlags`] per frame out,
//! heartbeats in between, over iceoryx2 shared memory.
//!
//! Input → output: the `pose` and `robot` services → the `hazard` service (one answer per pose
//! frame, matched by `person` + `pose_seq`, plus heartbeats) and the `prediction` service.
//! Called by `forewarn run` (the `run` subcommand), `demo` (as a child process) and the tests.
//!
//! # Stages
//! The loop ([`serve_with`]) is four small stages around one schedule: the **wake** stage
//! ([`Wake`], module [`wake`]: [`EventWake`], [`SpinWake`]) waits for the next pose frame; the
//! **robot** stage keeps the newest robot state and its receive time; the **answer** stage
//! ([`Answer`], implemented by [`Pipeline`]) turns a frame into its `HazardFlags` and makes
//! the heartbeats on the tick; the **publish** step numbers and sends the flags (and the
//! `Prediction`) and shows them to an [`Observer`] (the events file and the metrics of
//! `forewarn run`). `forewarn latency`'s sidecar role runs the same loop with its own answer
//! stage and wake strategies. [`serve`] is the loop as `forewarn run` configures it.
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
use crate::config::Settings;
use crate::ipc::{Ipc, IpcSetupError, Receiver, Sender};
use crate::pipeline::{ForecastStage, HazardStage, MAX_PEOPLE, Pipeline, PipelineCounters};
use crate::wire::{HazardFlags, PoseFrame, Prediction, RobotState};

pub mod events;
pub mod metrics;
pub mod wake;

pub use wake::{ConfiguredWake, EventWake, FrameClock, NAP_NS, NAP_WINDOW_NS, SpinWake, Wake, Woke};

/// Model loading lives in [`crate::model_file`]; these names stay here for the README's example
/// and other callers that still use `run::load_model`.
pub use crate::model_file::{BUILTIN_SYNTHETIC_MODEL, ModelLoadError, load_model};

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

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RunEnd {
    /// SIGINT or SIGTERM.
    Signal,
    /// The stop flag passed to [`serve`] was set.
    StopFlag,
    /// The answer step said it is done ([`Answer::finished`]; the latency tools' stop frame).
    Finished,
}

/// The result of [`serve`].
#[derive(Debug, Clone, Copy)]
pub struct RunReport {
    /// Why it ended.
    pub end: RunEnd,
    /// IPC-side counters.
    pub counters: RunCounters,
}

/// Heartbeats of one tick: at most one per person slot, or the nobody heartbeat.
pub type Heartbeats = heapless::Vec<HazardFlags, { MAX_PEOPLE + 1 }>;

/// The answer stage: what the loop does with a pose frame, and on its timer.
///
/// Implemented by [`Pipeline`] (the sidecar: predict + hazard per person, heartbeats,
/// rehearsal, the `Prediction` payload) and by the latency tools' sidecar role. No method may
/// allocate, block or fail: a bad frame gets a fail-safe answer, never an error.
pub trait Answer {
    /// The answer to `frame`, received at `now_ns`, with the newest fresh robot state (`None`:
    /// missing or stale). The loop sets `seq` and `publish_ns` and publishes it.
    fn frame(&mut self, frame: &PoseFrame, robot: Option<&RobotState>, now_ns: u64) -> HazardFlags;
    /// The heartbeats due at `now_ns` (the fail-safe timers), pushed into `out`.
    fn heartbeats(&mut self, _robot: Option<&RobotState>, _now_ns: u64, _out: &mut Heartbeats) {}
    /// The wake stage woke before a frame due at `due_ns` ([`Wake::wait`]'s `before_frame`).
    fn before_frame(&mut self, _due_ns: u64) {}
    /// The answers of one drain or tick are out.
    fn after_answers(&mut self) {}
    /// `flags` (an answer, with its `seq`) was sent; `sent` = false: its send failed.
    fn published(&mut self, _flags: &HazardFlags, _sent: bool) {}
    /// Fills the `Prediction` that goes with the answer `flags`; false: none to publish.
    fn prediction(&mut self, _flags: &HazardFlags, _out: &mut Prediction) -> bool {
        false
    }
    /// True once the loop should end ([`RunEnd::Finished`]).
    fn finished(&self) -> bool {
        false
    }
    /// The pipeline's counters, if this answer stage is a pipeline (for the counter log and
    /// the metrics).
    fn pipeline_counters(&self) -> Option<(&PipelineCounters, usize)> {
        None
    }
}

impl<F: ForecastStage, H: HazardStage> Answer for Pipeline<F, H> {
    fn frame(&mut self, frame: &PoseFrame, robot: Option<&RobotState>, now_ns: u64) -> HazardFlags {
        *self.step(frame, robot, now_ns)
    }
    fn heartbeats(&mut self, robot: Option<&RobotState>, now_ns: u64, out: &mut Heartbeats) {
        Pipeline::heartbeats(self, robot, now_ns, |f| {
            let _ = out.push(*f); // room for one per slot + the nobody heartbeat
        });
    }
    fn before_frame(&mut self, due_ns: u64) {
        self.rehearse(due_ns);
    }
    fn after_answers(&mut self) {
        // the answers are out: the rehearsed copies that fell behind catch up but for one event
        self.catch_up();
    }
    fn prediction(&mut self, flags: &HazardFlags, out: &mut Prediction) -> bool {
        self.fill_prediction(flags, out);
        true
    }
    fn pipeline_counters(&self) -> Option<(&PipelineCounters, usize)> {
        Some((self.counters(), self.people()))
    }
}

/// Something that sees every `HazardFlags` the loop publishes (the events file, the metrics).
/// Called on the per-frame path: must not allocate or block.
pub trait Observer {
    /// `flags` was published (`sent`) or its send failed; `now_ns` is the publish time.
    fn flags(&mut self, flags: &HazardFlags, sent: bool, now_ns: u64);
    /// The loop's tick, with its counters (`spin`: the wake stage's hits and misses).
    fn tick(&mut self, _counters: &RunCounters, _pipeline: Option<(&PipelineCounters, usize)>) {}
}

/// The observers of `forewarn run`: the level changes for the events file
/// ([`events::LevelChanges`]) and the scraped counters ([`metrics::Metrics`]); either may be off.
/// They see the flags that were sent.
#[derive(Default)]
pub struct RunObservers<'a> {
    /// `--events`.
    pub events: Option<events::LevelChanges<'a>>,
    /// `--metrics`.
    pub metrics: Option<&'a metrics::Metrics>,
}

impl Observer for RunObservers<'_> {
    fn flags(&mut self, flags: &HazardFlags, sent: bool, _now_ns: u64) {
        if !sent {
            return;
        }
        if let Some(e) = &mut self.events {
            e.observe(flags);
        }
        if let Some(m) = self.metrics {
            m.record(flags);
        }
    }
    fn tick(&mut self, counters: &RunCounters, pipeline: Option<(&PipelineCounters, usize)>) {
        if let Some(m) = self.metrics {
            let events = self.events.as_ref().map_or((0, 0), |e| (e.queued(), e.dropped()));
            m.tick(counters, pipeline, events);
        }
    }
}

/// Timing of the loop itself: the tick, the robot watchdog, the counter log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopSettings {
    /// The tick: fail-safe timers, heartbeats, the periodic drain, signals, ns.
    pub tick_ns: u64,
    /// A robot state older than this (by receive time) is not passed to the answer, ns.
    pub robot_watchdog_ns: u64,
    /// The counter log, ns.
    pub stats_ns: u64,
    /// Publish the answer's `Prediction` too.
    pub publish_prediction: bool,
}

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl From<&Settings> for LoopSettings {
    fn from(s: &Settings) -> Self {
        LoopSettings {
            tick_ns: ns((s.watchdog.heartbeat_period / 2).max(Duration::from_millis(1))),
            robot_watchdog_ns: ns(s.watchdog.robot),
            stats_ns: ns(s.log.stats_interval),
            publish_prediction: s.services.publish_prediction,
        }
    }
}

/// What else a run does besides answering: its stop flag, its allocation counter, who watches
/// its flags. `Options::default()`: none of them.
#[derive(Default)]
pub struct Options<'a> {
    /// The loop ends when this is set.
    pub stop: Option<&'a AtomicBool>,
    /// The process's allocations so far (the binary's counting allocator): logged per frame on
    /// the counter log.
    pub alloc_count: Option<&'a dyn Fn() -> u64>,
    /// Sees every published `HazardFlags` (events, metrics).
    pub observer: Option<&'a mut dyn Observer>,
    /// Called once the ports are open, before the first wait (a parent process waiting for
    /// the sidecar to be ready).
    pub ready: Option<&'a dyn Fn()>,
}

/// Runs the sidecar loop on `ipc` with `pipeline` (or any [`Answer`]) until SIGINT/SIGTERM or
/// until `stop` is set, waiting the way `settings.wake` says.
///
/// # Errors
/// [`RunError`] when a service or port cannot be set up, or IPC keeps failing.
pub fn serve<A: Answer>(
    ipc: &Ipc,
    answer: &mut A,
    settings: &Settings,
    stop: Option<&AtomicBool>,
) -> Result<RunReport, RunError> {
    let options = Options { stop, ..Options::default() };
    log_wake(settings);
    serve_with(ipc, answer, ConfiguredWake::new(&settings.wake), LoopSettings::from(settings), options)
}

/// Logs the wait settings `serve` runs with.
pub fn log_wake(settings: &Settings) {
    tracing::info!(
        max_people = settings.max_people,
        wake = ?settings.wake.mode,
        wake_lead_us = settings.wake.lead.as_micros() as u64,
        spin_us = settings.wake.spin.as_micros() as u64,
        rehearse = settings.wake.rehearse,
        "sidecar settings"
    );
}

/// The loop with its stages given: `answer`, `wake`, the loop's timing and [`Options`].
///
/// # Errors
/// As [`serve`].
pub fn serve_with<A: Answer, W: Wake>(
    ipc: &Ipc,
    answer: &mut A,
    wake: W,
    settings: LoopSettings,
    options: Options<'_>,
) -> Result<RunReport, RunError> {
    let ports = Ports::open(ipc, settings.publish_prediction)?;
    let options_ready = options.ready;
    let mut lp = Loop::new(answer, wake, ports, &settings, options);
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
        "sidecar ready"
    );
    if let Some(ready) = options_ready {
        ready();
    }
    let end = lp.run(ipc)?;
    lp.log_counters();
    Ok(RunReport { end, counters: lp.counters })
}

/// The run's ports.
struct Ports {
    pose: Receiver<PoseFrame>,
    robot: Receiver<RobotState>,
    hazard: Sender<HazardFlags>,
    prediction: Option<Sender<Prediction>>,
}

impl Ports {
    fn open(ipc: &Ipc, prediction: bool) -> Result<Ports, IpcSetupError> {
        Ok(Ports {
            pose: ipc.pose_receiver()?,
            robot: ipc.robot_receiver()?,
            hazard: ipc.hazard_sender()?,
            prediction: if prediction { Some(ipc.prediction_sender()?) } else { None },
        })
    }
}

/// Consecutive IPC errors and the last one.
#[derive(Debug, Default)]
struct Errors {
    consecutive: u32,
    last: &'static str,
}

impl Errors {
    fn note(&mut self, what: &'static str) {
        self.consecutive = self.consecutive.saturating_add(1);
        self.last = what;
    }

    fn check(&self) -> Result<(), RunError> {
        if self.consecutive >= MAX_CONSECUTIVE_IPC_ERRORS {
            return Err(RunError::IpcFailing { count: self.consecutive, last: self.last.to_string() });
        }
        Ok(())
    }
}

/// The robot stage: the newest robot state and when it was received.
///
/// Robot state is read on pose wake-ups and ticks, so its receive time is taken as the time of
/// the previous drain (it arrived after that): the robot watchdog can only err towards STOP,
/// by at most one tick.
#[derive(Debug)]
struct RobotInput {
    state: RobotState,
    rx_ns: u64,
    /// When the robot queue was last drained: a state found now arrived after it.
    last_drain_ns: u64,
    have: bool,
    watchdog_ns: u64,
}

impl RobotInput {
    fn drain(&mut self, rx: &Receiver<RobotState>, counters: &mut RunCounters, errors: &mut Errors) {
        if rx.consume_wakeups().is_err() {
            counters.receive_errors += 1;
        }
        let now = monotonic_ns();
        let arrived_after = self.last_drain_ns;
        self.last_drain_ns = now;
        loop {
            match rx.receive() {
                Ok(Some(r)) => {
                    self.state = r;
                    self.rx_ns = arrived_after;
                    self.have = true;
                    counters.robot_states += 1;
                }
                Ok(None) => break,
                Err(_) => {
                    counters.receive_errors += 1;
                    errors.note("robot receive failed");
                    break;
                }
            }
        }
    }

    fn fresh(&self, now_ns: u64) -> Option<RobotState> {
        (self.have && now_ns.saturating_sub(self.rx_ns) <= self.watchdog_ns).then_some(self.state)
    }
}

/// The tick's schedule and the counter log's state.
#[derive(Debug)]
struct Tick {
    period_ns: u64,
    next_ns: u64,
    stats_ns: u64,
    last_stats_ns: u64,
    last_allocs: u64,
    last_frames: u64,
}

impl Tick {
    /// Schedules the next tick after one at `now`: late by more than a period (the machine
    /// stalled), it does not burst to catch up.
    fn advance(&mut self, now: u64) {
        self.next_ns = self.next_ns.saturating_add(self.period_ns);
        if self.next_ns <= now {
            self.next_ns = now.saturating_add(self.period_ns);
        }
    }

    /// Whether the counter log is due at `now` (and then restarts its interval).
    fn stats_due(&mut self, now: u64) -> bool {
        let due = now.saturating_sub(self.last_stats_ns) >= self.stats_ns;
        if due {
            self.last_stats_ns = now;
        }
        due
    }
}

/// One run: the stages and their state.
struct Loop<'a, 'o, A, W> {
    answer: &'a mut A,
    wake: W,
    ports: Ports,
    robot: RobotInput,
    clock: FrameClock,
    tick: Tick,
    seq: u64,
    prediction: Box<Prediction>,
    counters: RunCounters,
    errors: Errors,
    stop: Option<&'o AtomicBool>,
    alloc_count: Option<&'o dyn Fn() -> u64>,
    observer: Option<&'o mut dyn Observer>,
}

impl<'a, 'o, A: Answer, W: Wake> Loop<'a, 'o, A, W> {
    fn new(answer: &'a mut A, wake: W, ports: Ports, s: &LoopSettings, o: Options<'o>) -> Self {
        let now = monotonic_ns();
        let robot = RobotInput {
            state: RobotState::default(),
            rx_ns: 0,
            last_drain_ns: 0,
            have: false,
            watchdog_ns: s.robot_watchdog_ns,
        };
        let last_allocs = o.alloc_count.map_or(0, |f| f());
        Loop {
            answer,
            wake,
            ports,
            robot,
            clock: FrameClock::default(),
            tick: Tick {
                period_ns: s.tick_ns,
                next_ns: now,
                stats_ns: s.stats_ns,
                last_stats_ns: now,
                last_allocs,
                last_frames: 0,
            },
            seq: 0,
            prediction: Box::new(Prediction::default()),
            counters: RunCounters::default(),
            errors: Errors::default(),
            stop: o.stop,
            alloc_count: o.alloc_count,
            observer: o.observer,
        }
    }

    /// Ticks, waits and answers until a signal, the stop flag or the answer stage ends it.
    fn run(&mut self, ipc: &Ipc) -> Result<RunEnd, RunError> {
        // the first tick (due at once) publishes the nobody-tracked STOP, so readers see the sidecar
        loop {
            if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return Ok(RunEnd::StopFlag);
            }
            let now = monotonic_ns();
            if now >= self.tick.next_ns {
                self.on_tick(now);
                if ipc.termination_requested(Duration::ZERO) {
                    return Ok(RunEnd::Signal);
                }
            } else {
                let due = self.clock.next_due();
                let answer = &mut *self.answer;
                let woke = self.wake.wait(&self.ports.pose, due, now, self.tick.next_ns, &mut |d| answer.before_frame(d));
                self.on_woke(woke);
            }
            self.errors.check()?;
            if self.answer.finished() {
                return Ok(RunEnd::Finished);
            }
        }
    }

    /// Answers what the wake stage found.
    fn on_woke(&mut self, woke: Woke) {
        match woke {
            Woke::Idle => {}
            Woke::Notified => self.drain(false),
            Woke::Polled => {
                // Answer first; the wake-up of this frame is consumed afterwards, and a frame
                // whose wake-up that consumed too is drained right away.
                self.drain(false);
                if self.ports.pose.consume_wakeups().is_err() {
                    self.counters.receive_errors += 1;
                }
                if self.ports.pose.has_samples().unwrap_or(true) {
                    self.drain(false);
                }
            }
            Woke::Failed(what) => {
                self.counters.receive_errors += 1;
                self.errors.note(what);
            }
        }
    }

    /// Drains the robot queue, then answers every queued pose frame. `consume`: also consume
    /// the pose wake-ups (the tick does; after a pose wait they are already consumed).
    fn drain(&mut self, consume: bool) {
        self.counters.wakeups += 1;
        self.robot.drain(&self.ports.robot, &mut self.counters, &mut self.errors);
        if consume && self.ports.pose.consume_wakeups().is_err() {
            self.counters.receive_errors += 1;
        }
        let mut first = true;
        loop {
            let frame = match self.ports.pose.receive() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(_) => {
                    self.counters.receive_errors += 1;
                    self.errors.note("pose receive failed");
                    break;
                }
            };
            self.counters.pose_frames += 1;
            let now = monotonic_ns();
            if first {
                first = false;
                self.clock.on_frame(now);
            }
            let robot = self.robot.fresh(now);
            if robot.is_none() {
                self.counters.robot_stale_frames += 1;
            }
            let flags = self.answer.frame(&frame, robot.as_ref(), now);
            self.publish(flags, true);
        }
        self.answer.after_answers();
    }

    /// Sends `flags` with the next `seq` (and, for an answer, its prediction), tells the
    /// answer stage and the observer.
    fn publish(&mut self, flags: HazardFlags, answer: bool) {
        self.seq += 1;
        let mut out = flags;
        out.seq = self.seq;
        out.publish_ns = monotonic_ns();
        let sent = self.ports.hazard.send(&out).is_ok();
        if sent {
            self.counters.flags_published += 1;
            self.errors.consecutive = 0;
        } else {
            self.counters.send_errors += 1;
            self.errors.note("hazard send failed");
        }
        if let Some(o) = self.observer.as_deref_mut() {
            o.flags(&out, sent, out.publish_ns);
        }
        if answer {
            self.answer.published(&out, sent);
            if let Some(tx) = &self.ports.prediction
                && self.answer.prediction(&out, &mut self.prediction)
            {
                match tx.send(&self.prediction) {
                    Ok(_) => self.counters.predictions_published += 1,
                    Err(_) => {
                        self.counters.send_errors += 1;
                        self.errors.note("prediction send failed");
                    }
                }
            }
        }
    }

    /// The tick: the periodic drain, the fail-safe timers' heartbeats, the counter log.
    fn on_tick(&mut self, now: u64) {
        // Also drains the pose queue: it attaches the subscriber to publishers that appeared
        // since the last receive (a publisher waits on a full queue only once the subscriber
        // has attached) and answers frames whose wake-up was missed.
        self.drain(true);
        let now_hb = monotonic_ns();
        let robot = self.robot.fresh(now_hb);
        // Heartbeats are collected first (the answer stage is borrowed while it emits them).
        let mut due = Heartbeats::new();
        self.answer.heartbeats(robot.as_ref(), now_hb, &mut due);
        for f in &due {
            self.counters.heartbeats += 1;
            self.publish(*f, false);
        }
        // heartbeats evaluated by the live stages are events for the rehearsed copies too
        // (frames that stop for a while would otherwise leave them too far behind)
        self.answer.after_answers();
        (self.counters.spin_hits, self.counters.spin_misses) = self.wake.spin_counts();
        if let Some(o) = self.observer.as_deref_mut() {
            o.tick(&self.counters, self.answer.pipeline_counters());
        }
        self.tick.advance(now);
        if self.tick.stats_due(now) {
            self.log_counters();
            self.log_allocations();
        }
    }

    fn log_allocations(&mut self) {
        let Some(count) = self.alloc_count else { return };
        let a = count();
        let frames = self.counters.pose_frames - self.tick.last_frames;
        if frames > 0 {
            tracing::info!(
                allocations = a - self.tick.last_allocs,
                frames,
                allocations_per_frame = (a - self.tick.last_allocs) as f64 / frames as f64,
                "sidecar heap allocations since the last tick (whole process, IPC and logging included)"
            );
        }
        self.tick.last_allocs = a;
        self.tick.last_frames = self.counters.pose_frames;
    }

    fn log_counters(&self) {
        let default = PipelineCounters::default();
        let (pc, people) = self.answer.pipeline_counters().unwrap_or((&default, 0));
        log_counters(&self.counters, pc, people);
    }
}

/// The counter line (one line: `forewarn latency --restart` reads its fields).
fn log_counters(c: &RunCounters, pc: &PipelineCounters, people: usize) {
    tracing::info!(
        frames = c.pose_frames,
        robot_states = c.robot_states,
        flags = c.flags_published,
        heartbeats = c.heartbeats,
        clear = pc.per_level[0],
        slow = pc.per_level[1],
        stop = pc.per_level[2],
        people,
        capacity_refusals = pc.capacity_refusals,
        resumptions = pc.resumptions,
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
