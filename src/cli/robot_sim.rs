//! `forewarn robot-sim`: publishes `RobotState` for the bundled cobot (UR5e) running the
//! pick-and-place plan of [`forewarn::robot::plan`], with its planned motion over the horizon,
//! on the `robot` service (+ wake-up), at a fixed rate until SIGINT/SIGTERM or `--duration`.
//!
//! Each state carries the current `q`, `qd` and the next `--plan-steps` waypoints every plan
//! sample period (8 ms by default: 128 steps ≈ 1 s, the prediction horizon).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use forewarn::clock::monotonic_ns;
use forewarn::ipc::{Capacities, Ipc, ServiceNames};
use forewarn::robot::RobotModel;
use forewarn::robot::plan::{PickPlaceSettings, pick_and_place};
use forewarn::wire::{MAX_PLAN_STEPS, RobotState};

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Robot model file.
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE")]
    pub robot: PathBuf,
    /// Publish rate, Hz.
    #[arg(long, default_value_t = 125.0)]
    pub rate: f64,
    /// Planned waypoints per state (≤ 128).
    #[arg(long, default_value_t = MAX_PLAN_STEPS)]
    pub plan_steps: usize,
    /// Fraction of the joint velocity limits the plan uses (0..1].
    #[arg(long, default_value_t = 0.3)]
    pub speed_fraction: f64,
    /// Start this far into the pick-and-place cycle, s.
    #[arg(long, default_value_t = 0.0)]
    pub start_s: f64,
    /// Hold still at the start configuration instead of moving (plan = the held pose).
    #[arg(long)]
    pub hold: bool,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Service name prefix (`PREFIX/robot`).
    #[arg(long, default_value = "forewarn", value_name = "PREFIX")]
    pub service_prefix: String,
    /// Robot service name (overrides the prefix).
    #[arg(long, value_name = "NAME")]
    pub robot_service: Option<String>,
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
    let model = RobotModel::load(&args.robot).with_context(|| format!("loading robot model {}", args.robot.display()))?;
    let settings = PickPlaceSettings { speed_fraction: args.speed_fraction, ..PickPlaceSettings::default() };
    let plan = pick_and_place(&model, &settings).context("building the pick-and-place plan")?;
    let mut names = ServiceNames::with_prefix(&args.service_prefix);
    if let Some(n) = &args.robot_service {
        names.robot = n.clone();
    }
    let ipc = Ipc::open("forewarn-robot-sim", &names, &Capacities::default())?;
    let tx = ipc.robot_sender()?;
    tracing::info!(
        robot = %model.name,
        service = %names.robot,
        cycle_s = plan.duration_s(),
        rate_hz = args.rate,
        "robot-sim publishing"
    );
    let period_ns = (1e9 / args.rate) as u64;
    let t0 = monotonic_ns();
    let end_ns = args.duration.map(|d| t0.saturating_add((d.max(0.0) * 1e9) as u64));
    let mut state = RobotState::default();
    let mut seq = 0u64;
    let mut failures = 0u64;
    let mut next = t0;
    loop {
        let now = monotonic_ns();
        if end_ns.is_some_and(|e| now >= e) {
            break;
        }
        seq += 1;
        let t = if args.hold { args.start_s } else { args.start_s + (now - t0) as f64 * 1e-9 };
        plan.fill_state(t, now, seq, args.plan_steps, &mut state);
        if args.hold {
            state.qd = [0.0; forewarn::wire::MAX_ROBOT_JOINTS];
            let q = state.q;
            for row in state.plan.iter_mut().take(args.plan_steps) {
                *row = q;
            }
        }
        if tx.send(&state).is_err() {
            failures += 1;
        }
        next = next.saturating_add(period_ns);
        let wait = next.saturating_sub(monotonic_ns());
        if ipc.termination_requested(Duration::from_nanos(wait)) {
            break;
        }
    }
    tracing::info!(states = seq, send_failures = failures, "robot-sim done");
    Ok(())
}
