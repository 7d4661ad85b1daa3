//! `forewarn robot-sim`: the reference robot control loop over iceoryx2 — the bundled cobot
//! (UR5e) runs the pick-and-place plan of [`forewarn::plan`] and **obeys the hazard
//! flags** ([`forewarn::follower`]: time scaling along the path, category 2 stop, stop on
//! silence after `--watchdog-ms`, STOP latched when the flags' publisher changes until the
//! operator re-arms by typing `rearm` on stdin). It subscribes to the `hazard` service and
//! publishes `RobotState` on the `robot` service (+ wake-up) at `--rate` until SIGINT/SIGTERM
//! or `--duration`.
//!
//! Each state carries the current `q`, `qd` and `--plan-steps` waypoints every `--plan-dt-ms`:
//! the fastest motion the robot can still execute from there (its rate ramping up at the resume
//! bound), so the sidecar never checks a slower sweep than the robot can run.
//!
//! `--open-loop` keeps the old behaviour: the plan at its nominal timing, flags ignored (plan
//! waypoints every plan sample, 8 ms by default). `--hold` stands still at the start
//! configuration (plan = the held pose) and ignores the flags.
//!
//! The flags are read with their iceoryx2 publisher id ([`Receiver::receive_with_origin`]):
//! when it changes (a restarted sidecar, or whatever took the hazard slot after it), the robot
//! latches STOP until `rearm` is typed on stdin.
//!
//! `--trace FILE` writes one CSV row per control cycle (header `TRACE_HEADER`): the robot's
//! `CLOCK_MONOTONIC` time, path time, rate (1 = the plan's timing), target rate, level obeyed,
//! cause bits ([`forewarn::follower::cause`]), whether STOP is latched, the executed
//! joint speed as a fraction of the joint limits, the largest joint speed, and the flags
//! counters — what the fail-safe tests measure the time to standstill from.
//! Typing `mute-state` on stdin stops publishing robot states from then on while the robot keeps
//! obeying the flags (fault injection: a broken robot-state link; the sidecar must then answer
//! STOP + `ROBOT_STATE_STALE`, and the robot stop).
//!
//! At the end it logs `throughput` (plan time executed ÷ time elapsed), the number of STOP
//! commands and the share of time spent stopped or slowed (the demo reads them).

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use forewarn::clock::monotonic_ns;
use forewarn::follower::{Follower, FollowerSettings, Receipt};
use forewarn::ipc::{Capacities, Ipc, ServiceNames};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::RobotModel;
use forewarn::wire::{Level, MAX_PLAN_STEPS, RobotState};

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Robot: a DH robot file, a URDF (with its `.forewarn.toml` beside it) or a built-in robot
    /// (`builtin:ur5e`, `builtin:panda`, `builtin:ur10e`; docs/robots.md).
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE|builtin:NAME")]
    pub robot: PathBuf,
    /// Control (and publish) rate, Hz.
    #[arg(long, default_value_t = 125.0)]
    pub rate: f64,
    /// Planned waypoints per state (≤ 128).
    #[arg(long, default_value_t = MAX_PLAN_STEPS)]
    pub plan_steps: usize,
    /// Time between published waypoints in closed loop, ms (128 × 10 ms covers 1.27 s).
    #[arg(long, default_value_t = 10.0)]
    pub plan_dt_ms: f64,
    /// Fraction of the joint velocity limits the plan uses (0..1].
    #[arg(long, default_value_t = 0.3)]
    pub speed_fraction: f64,
    /// Start this far into the pick-and-place cycle, s.
    #[arg(long, default_value_t = 0.0)]
    pub start_s: f64,
    /// No hazard flags for this long → STOP, ms (2–3 heartbeat periods of the sidecar).
    #[arg(long, default_value_t = 150)]
    pub watchdog_ms: u64,
    /// Path acceleration bound when resuming, 1/s (1 = the plan's timing per second).
    #[arg(long, default_value_t = forewarn::follower::RESUME_RATE_PER_S)]
    pub resume_rate: f64,
    /// Ignore the hazard flags: run the plan at its nominal timing (the pre-closed-loop mode).
    #[arg(long)]
    pub open_loop: bool,
    /// Hold still at the start configuration instead of moving (plan = the held pose).
    #[arg(long)]
    pub hold: bool,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Service name prefix (`PREFIX/robot`, `PREFIX/hazard`).
    #[arg(long, default_value = "forewarn", value_name = "PREFIX")]
    pub service_prefix: String,
    /// Robot service name (overrides the prefix).
    #[arg(long, value_name = "NAME")]
    pub robot_service: Option<String>,
    /// Hazard service name (overrides the prefix).
    #[arg(long, value_name = "NAME")]
    pub hazard_service: Option<String>,
    /// Write one CSV row per control cycle to this file (see the module doc).
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
}

/// Columns of `--trace`.
pub const TRACE_HEADER: &str =
    "t_ns,path_s,rate,target,level,causes,latched,speed_fraction,max_joint_speed,accepted,stale_seq,publisher_changes";

/// The `--trace` writer: buffered, flushed every [`TRACE_FLUSH_CYCLES`] cycles and at the end;
/// a write error ends the trace (logged once), never the control loop.
struct Trace {
    out: Option<std::io::BufWriter<std::fs::File>>,
    rows: u64,
}

/// Cycles between flushes of the trace (0.2 s at 125 Hz: a reader polling the file sees it
/// that late at most).
const TRACE_FLUSH_CYCLES: u64 = 25;

impl Trace {
    fn create(path: Option<&std::path::Path>) -> anyhow::Result<Trace> {
        let out = match path {
            None => None,
            Some(p) => {
                let f = std::fs::File::create(p).with_context(|| format!("creating the trace {}", p.display()))?;
                let mut w = std::io::BufWriter::new(f);
                writeln!(w, "{TRACE_HEADER}").with_context(|| format!("writing the trace {}", p.display()))?;
                Some(w)
            }
        };
        Ok(Trace { out, rows: 0 })
    }

    fn row(&mut self, now: u64, f: &Follower) {
        let Some(w) = self.out.as_mut() else { return };
        let mut qd = [0.0; forewarn::robot::MAX_JOINTS];
        f.qd_into(&mut qd);
        let n = f.model().dof();
        let frac = f.model().speed_fraction(&qd[..n]);
        let vmax = qd[..n].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let c = f.command();
        let k = f.counters();
        let r = writeln!(
            w,
            "{now},{:.6},{:.6},{:.6},{},{},{},{:.6},{:.6},{},{},{}",
            f.path_time_s(),
            f.rate(),
            c.target,
            c.level as u32,
            c.causes,
            u8::from(f.latched()),
            frac,
            vmax,
            k.accepted,
            k.stale_seq,
            k.publisher_changes
        );
        self.rows += 1;
        let r = r.and_then(|()| if self.rows.is_multiple_of(TRACE_FLUSH_CYCLES) { w.flush() } else { Ok(()) });
        if let Err(e) = r {
            tracing::warn!("trace write failed, trace ended: {e}");
            self.out = None;
        }
    }

    fn finish(&mut self) {
        if let Some(w) = self.out.as_mut()
            && let Err(e) = w.flush()
        {
            tracing::warn!("trace flush failed: {e}");
        }
    }
}

/// Lines on stdin: `rearm` sets `rearm` (operator re-arm after a latched STOP), `mute-state`
/// sets `mute` (fault injection: no more robot states); anything else is logged and ignored.
fn spawn_stdin_reader(rearm: Arc<AtomicBool>, mute: Arc<AtomicBool>) {
    let spawned = std::thread::Builder::new().name("stdin".into()).spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            let cmd = line.trim();
            if cmd.eq_ignore_ascii_case("rearm") {
                rearm.store(true, Ordering::Relaxed);
            } else if cmd.eq_ignore_ascii_case("mute-state") {
                mute.store(true, Ordering::Relaxed);
            } else if !cmd.is_empty() {
                tracing::warn!("unknown command on stdin: {cmd:?} (known: rearm, mute-state)");
            }
        }
    });
    if let Err(e) = spawned {
        tracing::warn!("no re-arm reader on stdin: {e}");
    }
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0 && args.rate <= 10_000.0,
        "--rate {} must be in (0, 10000] Hz",
        args.rate
    );
    anyhow::ensure!(
        (1..=MAX_PLAN_STEPS).contains(&args.plan_steps),
        "--plan-steps {} must be in 1..={MAX_PLAN_STEPS}",
        args.plan_steps
    );
    anyhow::ensure!(args.start_s.is_finite(), "--start-s must be finite");
    anyhow::ensure!(!(args.open_loop && args.hold), "--open-loop and --hold exclude each other");
    let model = RobotModel::load(&args.robot).with_context(|| format!("loading robot model {}", args.robot.display()))?;
    let settings = PickPlaceSettings { speed_fraction: args.speed_fraction, ..PickPlaceSettings::default() };
    let plan = pick_and_place(&model, &settings).context("building the pick-and-place plan")?;
    let follower_settings = FollowerSettings {
        watchdog_s: args.watchdog_ms as f64 * 1e-3,
        resume_rate_per_s: args.resume_rate,
        plan_dt_s: args.plan_dt_ms * 1e-3,
        plan_steps: args.plan_steps,
        ..FollowerSettings::default()
    };
    follower_settings.validate().context("robot-sim settings")?;
    let mut names = ServiceNames::with_prefix(&args.service_prefix);
    if let Some(n) = &args.robot_service {
        names.robot = n.clone();
    }
    if let Some(n) = &args.hazard_service {
        names.hazard = n.clone();
    }
    let ipc = Ipc::open("forewarn-robot-sim", &names, &Capacities::default())?;
    let tx = ipc.robot_sender()?;
    let closed_loop = !args.open_loop && !args.hold;
    let rx = if closed_loop { Some(ipc.hazard_receiver()?) } else { None };
    let rearm = Arc::new(AtomicBool::new(false));
    let mute = Arc::new(AtomicBool::new(false));
    if closed_loop {
        spawn_stdin_reader(rearm.clone(), mute.clone());
    }
    let mut trace = Trace::create(args.trace.as_deref())?;
    let t0 = monotonic_ns();
    let mut muted = false;
    let mut follower = Follower::new(model.clone(), plan.clone(), follower_settings, args.start_s, t0)?;
    tracing::info!(
        robot = %model.name,
        service = %names.robot,
        hazard = %names.hazard,
        mode = if closed_loop { "closed loop" } else if args.hold { "hold" } else { "open loop" },
        cycle_s = plan.duration_s(),
        rate_hz = args.rate,
        watchdog_ms = args.watchdog_ms,
        "robot-sim publishing"
    );
    let period_ns = (1e9 / args.rate) as u64;
    let end_ns = args.duration.map(|d| t0.saturating_add((d.max(0.0) * 1e9) as u64));
    let mut state = RobotState::default();
    let mut seq = 0u64;
    let mut failures = 0u64;
    let mut receive_errors = 0u64;
    let mut time_at = [0u64; 3];
    let mut last_ns = t0;
    let mut next = t0;
    loop {
        let now = monotonic_ns();
        if end_ns.is_some_and(|e| now >= e) {
            break;
        }
        seq += 1;
        if let Some(rx) = &rx {
            loop {
                match rx.receive_with_origin() {
                    Ok(Some((f, origin))) => {
                        if follower.receive(&f, origin.value(), now) == Receipt::PublisherChanged {
                            tracing::warn!(publisher = %origin, "the hazard flags' publisher changed: STOP latched until `rearm`");
                        }
                    }
                    Ok(None) => break,
                    Err(_) => {
                        receive_errors += 1;
                        break;
                    }
                }
            }
            if rearm.swap(false, Ordering::Relaxed) {
                tracing::warn!(latched = follower.latched(), "operator re-arm");
                follower.rearm();
            }
            let was = follower.command().level;
            time_at[was as usize] += now.saturating_sub(last_ns);
            follower.tick(now);
            if follower.command().level == Level::Stop && was != Level::Stop {
                tracing::debug!(causes = follower.command().causes, reasons = follower.command().reasons, "STOP");
            }
            follower.fill_state(seq, &mut state);
            trace.row(now, &follower);
        } else {
            let t = if args.hold { args.start_s } else { args.start_s + (now - t0) as f64 * 1e-9 };
            plan.fill_state(t, now, seq, args.plan_steps, &mut state);
            if args.hold {
                state.qd = [0.0; forewarn::wire::MAX_ROBOT_JOINTS];
                let q = state.q;
                for row in state.plan.iter_mut().take(args.plan_steps) {
                    *row = q;
                }
            }
        }
        last_ns = now;
        if !muted && mute.load(Ordering::Relaxed) {
            muted = true;
            tracing::warn!("fault injection: no more robot states from now on");
        }
        if !muted && tx.send(&state).is_err() {
            failures += 1;
        }
        next = next.saturating_add(period_ns);
        let wait = next.saturating_sub(monotonic_ns());
        if ipc.termination_requested(Duration::from_nanos(wait)) {
            break;
        }
    }
    trace.finish();
    let elapsed_s = (last_ns - t0) as f64 * 1e-9;
    if closed_loop && elapsed_s > 0.0 {
        let c = follower.counters();
        let total = time_at.iter().sum::<u64>().max(1) as f64;
        tracing::info!(
            states = seq,
            send_failures = failures,
            receive_errors,
            throughput = format!("{:.3}", (follower.path_time_s() - args.start_s) / elapsed_s),
            stops = c.stops,
            stop_fraction = format!("{:.3}", time_at[Level::Stop as usize] as f64 / total),
            slow_fraction = format!("{:.3}", time_at[Level::Slow as usize] as f64 / total),
            flags_accepted = c.accepted,
            flags_stale_seq = c.stale_seq,
            publisher_changes = c.publisher_changes,
            watchdog_cycles = c.watchdog_cycles,
            "robot-sim done"
        );
    } else {
        tracing::info!(states = seq, send_failures = failures, "robot-sim done");
    }
    Ok(())
}
