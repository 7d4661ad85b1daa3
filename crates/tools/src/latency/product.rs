//! The product sidecar under measurement: `forewarn run` itself (its loop, [`crate::run`]) as a
//! child process, driven over its own services, then killed with SIGKILL and restarted.
//!
//! Input → output: a [`ProductSpec`] and a way to start the sidecar (a closure returning the
//! child process) → a [`ProductResult`]: end-to-end latency through `forewarn run` (pose
//! stamp → its answer received), its compute time per frame, the heap allocations per frame of
//! its whole process (from the counter line `forewarn run` logs every `--stats-interval-s`),
//! and, per restart, the recovery time: SIGKILL → first flags and first answer of the new
//! process, whatever the dead one left in shared memory (its node, ports and queues are
//! removed by the new process's dead-node cleanup in [`crate::ipc::Ipc::open`]).
//!
//! This process is the pose publisher (the synthetic task's recording at `rate_hz`, each frame
//! sent on its due time to within a nap of 100 µs — before 2026-12-20 it was sent when a wait
//! with a tick-granular timeout ended, 0–4 ms late), the robot
//! publisher (the bundled cobot's plan, one state per frame) and the flags subscriber. Called
//! by `forewarn latency --restart N`; costs `(frames + restarts × (settle + recovery)) / rate`
//! seconds plus one sidecar start-up per restart.
//!
//! In the same run it measures the same pipeline **warm** ([`WarmReference`]: bursts of frames
//! run back to back in this process, no waiting between them, so nothing halts or goes cold)
//! and the sidecar's CPU use over the steady phase (utime + stime of its process from
//! `/proc/<pid>/stat` ÷ wall time): the cold-frame penalty is the running sidecar's compute p50
//! ÷ the warm p50. The bursts run *during* the steady phase, one after every
//! [`WARM_EVERY`]th answer (the sidecar idle, waiting for its next frame), because this
//! machine's speed drifts by up to 2× within a minute: a warm pass measured after the run (as
//! until 2026-12-24) compared the cold frames with another minute's machine.
//!
//! No figure here is asserted by a test; `tests/it/faults.rs` checks the same restart for
//! correctness (it recovers, no frame is answered twice).
//!
//! # Allocation
//! Setup allocates; the driver loop records into preallocated histograms. The sidecar's
//! allocations are its own (counted in its process).

use std::process::Child;
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use super::{LatencyError, Motion, Summary, new_hist};
use crate::clock::monotonic_ns;
use crate::ipc::{Capacities, Ipc, Receiver, ServiceNames};
use crate::plan::{PickPlaceSettings, pick_and_place};
use crate::robot::RobotModel;
use crate::wire::{HazardFlags, MAX_PLAN_STEPS, RobotState, reason};

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ProductSpec {
    /// Service prefix of the sidecar (unique per run).
    pub prefix: String,
    /// Pose rate, Hz.
    pub rate_hz: f64,
    /// Frames of the steady phase (latency and allocations).
    pub frames: u64,
    /// Leading frames left out of the latency statistics.
    pub warmup: u64,
    /// Kill-and-restart cycles after the steady phase.
    pub restarts: usize,
    /// Frames answered by each sidecar before it is killed.
    pub settle_frames: u64,
    /// Robot model file (for the robot states this process publishes, and the warm pipeline).
    pub robot: std::path::PathBuf,
    /// Model file of the sidecar (for the warm pipeline).
    pub model: std::path::PathBuf,
}

/// One kill-and-restart cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RestartSample {
    /// SIGKILL → the new process's first flags (a heartbeat) received, ms.
    pub kill_to_first_flags_ms: f64,
    /// SIGKILL → the new process's first answer to a pose frame received, ms.
    pub kill_to_first_answer_ms: f64,
    /// Pose frames sent between the kill and that first answer that were never answered.
    pub unanswered_frames: u64,
}

/// What the scenario measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProductResult {
    /// Pose stamp → answer received, steady phase after warm-up.
    pub e2e: Summary,
    /// `HazardFlags::compute_ns` of those answers.
    pub compute: Summary,
    /// The same pipeline warm: frames back to back in this process, in bursts during the
    /// steady phase ([`WarmReference`]).
    pub warm_compute: Summary,
    /// CPU time of the sidecar process ÷ wall time over the steady phase (1 = one core busy);
    /// `None` where `/proc/<pid>/stat` cannot be read.
    pub sidecar_cpu_fraction: Option<f64>,
    /// Frames sent in the steady phase.
    pub sent: u64,
    /// Of which never answered.
    pub lost: u64,
    /// Answers to a frame that was already answered (any phase).
    pub duplicates: u64,
    /// Heap allocations per pose frame of the whole sidecar process (IPC, heartbeats,
    /// predictions and its own logging included), from its counter log lines over the steady
    /// phase after the first interval; `None` when no such line was found.
    pub allocations_per_frame: Option<f64>,
    /// Frames behind that figure.
    pub allocation_frames: u64,
    /// `(spin_hits, spin_misses)` of the sidecar's last counter line over the steady phase
    /// (`run.wake = "spin-before-frame"`); `None` when no such line was found.
    pub spins: Option<(u64, u64)>,
    /// Frames the sidecar answered with a just-rehearsed copy of its state (`run.rehearse`), of
    /// its last counter line; `None` when no such line was found.
    pub rehearsed_answers: Option<u64>,
    /// The restarts.
    pub restarts: Vec<RestartSample>,
}

/// `(spin_hits, spin_misses)` of the last `sidecar counters` line of `log`.
pub fn parse_spins(log: &str) -> Option<(u64, u64)> {
    Some((parse_counter(log, "spin_hits")?, parse_counter(log, "spin_misses")?))
}

/// The field `key` (an integer) of the last `sidecar counters` line of `log` that has it.
pub fn parse_counter(log: &str, key: &str) -> Option<u64> {
    let key = format!("{key}=");
    let line = log.lines().rev().find(|l| l.contains("sidecar counters") && l.contains(&key))?;
    let i = line.find(&key)? + key.len();
    let digits: String = line.get(i..)?.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// Parses the sidecar's allocation log lines (`allocations=N frames=M …`, one per stats
/// interval) and sums all but the first `skip`: (allocations, frames).
pub fn parse_allocation_log(log: &str, skip: usize) -> Option<(u64, u64)> {
    let field = |line: &str, key: &str| -> Option<u64> {
        let i = line.find(key)? + key.len();
        let digits: String = line.get(i..)?.chars().take_while(char::is_ascii_digit).collect();
        digits.parse().ok()
    };
    let rows: Vec<(u64, u64)> = log
        .lines()
        .filter(|l| l.contains("sidecar heap allocations"))
        .filter_map(|l| Some((field(l, " allocations=")?, field(l, " frames=")?)))
        .collect();
    let rows = rows.get(skip..)?;
    if rows.is_empty() {
        return None;
    }
    Some(rows.iter().fold((0, 0), |(a, f), r| (a + r.0, f + r.1)))
}

/// CPU time (utime + stime) of process `pid` so far, s, from `/proc/<pid>/stat` (clock ticks
/// of 1/100 s, Linux's `USER_HZ`); `None` if it cannot be read.
pub fn process_cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may contain spaces and parentheses): state is the
    // first, utime the 12th, stime the 13th.
    let rest = stat.get(stat.rfind(')')? + 1..)?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) as f64 / 100.0)
}

/// A warm burst after every this many answers of the steady phase.
pub const WARM_EVERY: u64 = 20;
/// Frames per warm burst; the first [`WARM_SKIP`] of each are not counted (they are the cold
/// ones the burst warms up from).
pub const WARM_BURST: u64 = 16;
/// Frames at the start of a warm burst that are not counted.
pub const WARM_SKIP: u64 = 6;

/// The warm reference measured in bursts: the sidecar's pipeline ([`super::PipelineCompute`],
/// built from the same model and robot files) on the frames of [`Motion::synthetic`], one
/// continuous stream stamped at `rate_hz` (the pipeline's clock is the frames' stamps, so each
/// frame is a new grid slot and its timing checks see the real rate), stepped back to back
/// [`WARM_BURST`] frames at a time.
pub struct WarmReference {
    c: super::PipelineCompute,
    motion: Motion,
    period_ns: u64,
    t0: u64,
    seq: u64,
    out: HazardFlags,
    h: Histogram<u64>,
}

impl WarmReference {
    /// The pipeline, past its warm-up (`warmup` frames stepped and not counted).
    ///
    /// # Errors
    /// [`LatencyError::Compute`] when the files do not build a pipeline.
    pub fn new(spec: &ProductSpec, warmup: u64) -> Result<Self, LatencyError> {
        let mut w = Self {
            c: super::PipelineCompute::from_files(&spec.model, &spec.robot)?,
            motion: Motion::synthetic()?,
            period_ns: (1e9 / spec.rate_hz.max(0.001)) as u64,
            t0: monotonic_ns(),
            seq: 0,
            out: HazardFlags::default(),
            h: new_hist()?,
        };
        for _ in 0..warmup {
            w.step();
        }
        Ok(w)
    }

    fn step(&mut self) -> u64 {
        use super::FrameCompute;
        self.seq += 1;
        let stamp = self.t0 + self.seq * self.period_ns;
        let mut f = self.motion.frame(self.seq);
        f.stamp_ns = stamp;
        self.c.prepare(stamp);
        self.c.compute(&f, stamp + 50_000, &mut self.out);
        self.out.compute_ns
    }

    /// One burst of [`WARM_BURST`] frames back to back, the last `WARM_BURST − WARM_SKIP`
    /// counted.
    pub fn burst(&mut self) {
        for i in 0..WARM_BURST {
            let ns = self.step();
            if i >= WARM_SKIP {
                record(&mut self.h, ns);
            }
        }
    }

    /// The counted frames' compute times.
    pub fn summary(&self) -> Summary {
        Summary::of(&self.h)
    }
}

struct Driver {
    motion: Motion,
    plan: crate::plan::Plan,
    robot: RobotState,
    period_ns: u64,
    next_ns: u64,
    seq: u64,
    t0: u64,
    last_answered: u64,
    duplicates: u64,
    answered: u64,
}

/// One received flags message, as the driver saw it.
#[derive(Clone, Copy)]
struct Seen {
    flags: HazardFlags,
    rx_ns: u64,
}

impl Driver {
    /// Sends the robot state and pose frame that are due, then waits (in the listener) until
    /// the next one is due, handing every received message to `on`.
    fn tick(
        &mut self,
        ipc_tx: &(crate::ipc::Sender<crate::wire::PoseFrame>, crate::ipc::Sender<RobotState>),
        rx: &Receiver<HazardFlags>,
        mut on: impl FnMut(&Seen, bool),
    ) -> Result<u64, LatencyError> {
        let now = monotonic_ns();
        self.plan.fill_state(now.saturating_sub(self.t0) as f64 * 1e-9, now, self.seq + 1, MAX_PLAN_STEPS, &mut self.robot);
        let _ = ipc_tx.1.send(&self.robot);
        self.seq += 1;
        let mut f = self.motion.frame(self.seq);
        f.stamp_ns = monotonic_ns();
        // A full queue (no live sidecar) is reported by the send; the frame is then unanswered.
        let _ = ipc_tx.0.send(&f);
        self.next_ns += self.period_ns;
        loop {
            while let Some(a) = rx.receive().map_err(|e| LatencyError::Transfer(format!("receive flags: {e}")))? {
                let seen = Seen { flags: a, rx_ns: monotonic_ns() };
                let is_answer = a.reasons & reason::HEARTBEAT == 0 && a.pose_seq > 0;
                let mut fresh = false;
                if is_answer {
                    if a.pose_seq <= self.last_answered {
                        self.duplicates += 1;
                    } else {
                        self.last_answered = a.pose_seq;
                        self.answered += 1;
                        fresh = true;
                    }
                }
                on(&seen, fresh);
            }
            let now = monotonic_ns();
            if now >= self.next_ns {
                break;
            }
            // Send on time, as a hardware-timed tracker would: the wake-up wait's timeout runs
            // in kernel ticks (1–4 ms late), so the last stretch before a send is slept in
            // short, precise naps (answers are back long before it).
            let left = self.next_ns - now;
            if left > crate::run::NAP_WINDOW_NS {
                let _ = rx.wait_wakeup(Duration::from_nanos(left - crate::run::NAP_WINDOW_NS));
            } else {
                std::thread::sleep(Duration::from_nanos(left.min(crate::run::NAP_NS)));
            }
        }
        Ok(f.seq)
    }
}

fn record(h: &mut Histogram<u64>, v: u64) {
    h.saturating_record(v.max(1));
}

/// Runs the scenario. `start` starts one sidecar process (`forewarn run` on `spec.prefix`,
/// logging its counters to a file); `log` reads that file.
///
/// # Errors
/// Setup failures, a sidecar that never comes up or never recovers (30 s).
pub fn run(
    spec: &ProductSpec,
    start: &mut dyn FnMut(usize) -> Result<Child, LatencyError>,
    log: &dyn Fn(usize) -> String,
) -> Result<ProductResult, LatencyError> {
    let robot_model =
        RobotModel::load(&spec.robot).map_err(|e| LatencyError::Compute(format!("robot model {}: {e}", spec.robot.display())))?;
    let plan = pick_and_place(&robot_model, &PickPlaceSettings::default())
        .map_err(|e| LatencyError::Compute(format!("robot plan: {e}")))?;
    let names = ServiceNames::with_prefix(&spec.prefix);
    let ipc = Ipc::open("forewarn-latency-driver", &names, &Capacities::default())
        .map_err(|e| LatencyError::Transfer(e.to_string()))?;
    let rx = ipc.hazard_receiver().map_err(|e| LatencyError::Transfer(e.to_string()))?;
    let tx = (
        ipc.pose_sender().map_err(|e| LatencyError::Transfer(e.to_string()))?,
        ipc.robot_sender().map_err(|e| LatencyError::Transfer(e.to_string()))?,
    );
    let now = monotonic_ns();
    let mut d = Driver {
        motion: Motion::synthetic()?,
        plan,
        robot: RobotState::default(),
        period_ns: (1e9 / spec.rate_hz.max(0.001)) as u64,
        next_ns: now,
        seq: 0,
        t0: now,
        last_answered: 0,
        duplicates: 0,
        answered: 0,
    };
    let mut res = ProductResult::default();
    let mut child = start(0)?;
    let give_up = |since: u64| monotonic_ns().saturating_sub(since) > 30_000_000_000;

    // Up: the first answer of the first sidecar.
    let t_start = monotonic_ns();
    let mut up = false;
    while !up {
        d.tick(&tx, &rx, |_, fresh| up |= fresh)?;
        if give_up(t_start) {
            let _ = child.kill();
            return Err(LatencyError::Transfer(format!("the sidecar never answered:\n{}", log(0))));
        }
    }

    // Steady phase, with the warm reference's bursts between the frames.
    let mut warm = WarmReference::new(spec, spec.warmup.max(300))?;
    let mut e2e = new_hist()?;
    let mut compute = new_hist()?;
    let first = d.seq + 1;
    let answered0 = d.answered;
    let cpu0 = (process_cpu_s(child.id()), monotonic_ns());
    for _ in 0..spec.frames {
        d.tick(&tx, &rx, |s, fresh| {
            if fresh && s.flags.pose_seq >= first + spec.warmup {
                record(&mut e2e, s.rx_ns.saturating_sub(s.flags.pose_stamp_ns));
                record(&mut compute, s.flags.compute_ns);
                if s.flags.pose_seq % WARM_EVERY == 0 {
                    warm.burst();
                }
            }
        })?;
    }
    // Late answers to the last frames.
    for _ in 0..3 {
        d.tick(&tx, &rx, |_, _| {})?;
    }
    let cpu1 = (process_cpu_s(child.id()), monotonic_ns());
    if let ((Some(a), t0), (Some(b), t1)) = (cpu0, cpu1) {
        res.sidecar_cpu_fraction = Some((b - a).max(0.0) / ((t1.saturating_sub(t0)) as f64 * 1e-9).max(1e-9));
    }
    res.sent = spec.frames;
    res.lost = spec.frames.saturating_sub(d.answered - answered0);
    res.e2e = Summary::of(&e2e);
    res.compute = Summary::of(&compute);
    res.warm_compute = warm.summary();
    res.spins = parse_spins(&log(0));
    res.rehearsed_answers = parse_counter(&log(0), "rehearsed_answers");
    if let Some((a, f)) = parse_allocation_log(&log(0), 1) {
        res.allocations_per_frame = (f > 0).then(|| a as f64 / f as f64);
        res.allocation_frames = f;
    }

    // Restarts.
    for r in 1..=spec.restarts {
        for _ in 0..spec.settle_frames {
            d.tick(&tx, &rx, |_, _| {})?;
        }
        let kill_ns = monotonic_ns();
        let last_before = d.last_answered;
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        child = start(r)?;
        let mut sample = RestartSample::default();
        let (mut flags_ns, mut answer): (Option<u64>, Option<u64>) = (None, None);
        while answer.is_none() {
            d.tick(&tx, &rx, |s, fresh| {
                if s.flags.publish_ns > kill_ns {
                    flags_ns.get_or_insert(s.rx_ns);
                    if fresh && answer.is_none() {
                        answer = Some(s.rx_ns);
                        sample.unanswered_frames = s.flags.pose_seq.saturating_sub(last_before + 1);
                    }
                }
            })?;
            if give_up(kill_ns) {
                let _ = child.kill();
                return Err(LatencyError::Transfer(format!("restart {r}: the new sidecar never answered:\n{}", log(r))));
            }
        }
        let ms = |t: Option<u64>| t.map_or(f64::NAN, |t| t.saturating_sub(kill_ns) as f64 / 1e6);
        sample.kill_to_first_flags_ms = ms(flags_ns);
        sample.kill_to_first_answer_ms = ms(answer);
        res.restarts.push(sample);
    }
    res.duplicates = d.duplicates;
    // End the last sidecar cleanly (SIGTERM), as an operator would.
    if let Ok(pid) = i32::try_from(child.id())
        && let Some(pid) = rustix::process::Pid::from_raw(pid)
    {
        let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
    }
    let t = monotonic_ns();
    while !matches!(child.try_wait(), Ok(Some(_))) {
        if monotonic_ns() - t > 5_000_000_000 {
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(res)
}

/// Median of `xs` (NaN when empty).
pub fn median(xs: &[f64]) -> f64 {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocation_log_lines_are_summed_after_the_skipped_ones() {
        let log = "\
2026-12-13T20:00:00Z  INFO forewarn::run: sidecar counters frames=10\n\
2026-12-13T20:00:01Z  INFO forewarn::run: allocations=500 frames=60 allocations_per_frame=8.3 sidecar heap allocations since the last tick (whole process, IPC and logging included)\n\
2026-12-13T20:00:02Z  INFO forewarn::run: allocations=120 frames=60 allocations_per_frame=2 sidecar heap allocations since the last tick\n\
2026-12-13T20:00:03Z  INFO forewarn::run: allocations=125 frames=61 allocations_per_frame=2.05 sidecar heap allocations since the last tick\n";
        assert_eq!(parse_allocation_log(log, 1), Some((245, 121)));
        assert_eq!(parse_allocation_log(log, 0), Some((745, 181)));
        assert_eq!(parse_allocation_log(log, 3), None);
        assert_eq!(parse_allocation_log("nothing here", 0), None);
    }

    #[test]
    fn cpu_time_of_this_process_is_read_and_grows() {
        let pid = std::process::id();
        let a = process_cpu_s(pid).expect("/proc/self/stat");
        let t = std::time::Instant::now();
        let mut x = 0u64;
        while t.elapsed() < Duration::from_millis(60) {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let b = process_cpu_s(pid).expect("/proc/self/stat");
        assert!(b >= a && b - a >= 0.01, "{a} → {b}");
        assert_eq!(process_cpu_s(u32::MAX), None);
    }

    #[test]
    fn median_ignores_nan_and_averages_the_middle_pair() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, f64::NAN, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
