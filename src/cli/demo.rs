//! `forewarn demo`: the whole sidecar and the closed loop on the bundled default, in one
//! command, in about 35 s: the same recording twice, once with the ISO 13855 reference policy and
//! once with the sidecar's default, and what each costs the robot.
//!
//! 1. `forewarn synth` writes the synthetic screwing task (one person, 60 Hz) to `--out`.
//! 2. Two **rounds** of `--duration` seconds each, `iso` then `default` (the policies of
//!    `forewarn cell`: `iso` = ISO/TS 15066 SSM on the margin ramp with the ISO 13855 speeds
//!    exactly; `default` = the configuration `forewarn run` uses without a config file, the
//!    continuous speed law on the ISO rule with the hand-launch zone; the config files are
//!    written next to the logs). Each round runs three child processes of this binary
//!    over real iceoryx2 shared memory under a private service prefix: `forewarn run` (the
//!    default model `models/synthetic-default.fwm` when it is in the working directory, else its
//!    copy built into the binary, `builtin:synthetic-default`) with `--robot-model`, `forewarn
//!    robot-sim --robot` (the `--robot` robot's pick-and-place plan, the UR5e's by default,
//!    **closed loop**: it obeys the flags) and `forewarn replay` (the synthetic recording from its first frame).
//! 3. This process subscribes to the hazard, prediction and robot services, shows a live
//!    one-line status (level, separation, S_p, time to contact, per-frame compute and end-to-end
//!    latency) and, per round: frames, flags per level, latency percentiles (HdrHistogram), the
//!    sidecar's heap allocations per frame (from its counter log), the robot's throughput (plan
//!    time executed ÷ time elapsed), STOP commands and time stopped / slowed (from robot-sim's
//!    log), and the minimum separation while the robot moved (the tracked pose's body capsules of
//!    `eval::hazard_score` against the robot's links at its newest state, while any joint moved).
//!    Then the two rounds side by side.
//! 4. Pictures (PNG, plotters): `compare.png` — the speed scale the sidecar asked for and the
//!    separation over time, both rounds; of the `default` round `moment.png` — a 3D view of
//!    the closest moment: the person's current and predicted joint spheres and limbs, and the
//!    robot's link capsules (cf. the seed paper's Fig. 8) — and `separation.png` — separation and
//!    S_p over time with the levels.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use forewarn::cell::plot::TimelinePoint;
use forewarn::clock::monotonic_ns;
use forewarn::eval::hazard_score;
use forewarn::ipc::{Capacities, Ipc, ServiceNames};
use forewarn::pipeline::NO_PERSON;
use forewarn::robot::{Capsule, MAX_LINKS, RobotModel};
use forewarn::skeleton::{BONES, NUM_JOINTS};
use forewarn::wire::{HazardFlags, Level, Prediction, RobotState, reason};
use hdrhistogram::Histogram;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// How long each of the two rounds replays, s.
    #[arg(long, default_value_t = 15.0)]
    pub duration: f64,
    /// Output folder (recording, configs, logs, pictures).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// The robot: a DH robot file, a URDF (with its `.forewarn.toml` beside it) or a built-in
    /// robot (`builtin:ur5e`, `builtin:panda`, `builtin:ur10e`; docs/robots.md), for the sidecar
    /// (`run --robot-model`), the robot (`robot-sim --robot`) and the pictures.
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE|builtin:NAME")]
    pub robot: PathBuf,
}

struct ChildProc {
    child: Child,
}

impl ChildProc {
    fn spawn(exe: &Path, args: &[&str], log: &Path) -> anyhow::Result<ChildProc> {
        let err = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let child = Command::new(exe)
            .args(args)
            .env("FOREWARN_LOG", "info")
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .with_context(|| format!("starting `forewarn {}`", args.first().copied().unwrap_or("")))?;
        Ok(ChildProc { child })
    }

    fn stop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            if let Some(pid) = rustix::process::Pid::from_raw(self.child.id() as i32) {
                let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
            }
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(3) {
                if let Ok(Some(_)) = self.child.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }

    fn exited(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(Some(_)))
    }
}

impl Drop for ChildProc {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Sample {
    t_s: f64,
    level: Level,
    separation: f32,
    s_p: f32,
    speed_scale: f32,
}

/// The two policies of the demo: name and the `[hazard]` part of the sidecar's config — the
/// ISO 13855 reference of `forewarn cell`, then the sidecar's default (no `[hazard]` keys).
const ROUNDS: [(&str, &str); 2] = [
    (
        "iso",
        "[hazard]\nspeed_law = \"ramp\"\npredicted_contact = false\n\n[hazard.ssm]\nhuman_speed = \"iso\"\nhand_launch_zone = false\n",
    ),
    ("default", ""),
];

/// What one round measured.
struct Round {
    name: &'static str,
    per_level: [u64; 3],
    heartbeats: u64,
    compute: Histogram<u64>,
    e2e: Histogram<u64>,
    samples: Vec<Sample>,
    closest: Option<(f32, HazardFlags, Box<Prediction>, RobotState)>,
    allocs: Option<f64>,
    throughput: Option<f64>,
    stops: Option<f64>,
    stop_fraction: Option<f64>,
    slow_fraction: Option<f64>,
    min_moving_separation: f64,
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0,
        "--duration must be in (0, 3600] s"
    );
    let exe = std::env::current_exe().context("locating the forewarn binary")?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let out = &args.out;
    let recording = out.join("synthetic-task.csv");
    let status = Command::new(&exe)
        .args(["synth", "--cycles", "3", "--out"])
        .arg(&recording)
        .stderr(Stdio::null())
        .status()
        .context("running `forewarn synth`")?;
    anyhow::ensure!(status.success(), "`forewarn synth` failed");
    let model = demo_model();
    let robot_model = RobotModel::load(&args.robot).with_context(|| format!("loading robot {}", args.robot.display()))?;
    let robot_spec = args.robot.to_str().context("robot path is not UTF-8")?;
    println!(
        "forewarn demo: synthetic screwing task (generated, not real capture), model {model}, {} pick-and-place ({robot_spec}), closed loop",
        robot_model.name
    );
    println!(
        "  two rounds of {} s on the same recording: iso (ISO 13855 reference) then default (the sidecar's default rule); processes forewarn run | robot-sim | replay; logs and pictures in {}",
        args.duration,
        out.display()
    );
    let mut rounds = Vec::new();
    for (name, config) in ROUNDS {
        let r = run_round(&exe, out, name, config, &recording, &model, (robot_spec, &robot_model), args.duration)?;
        print_round(&r);
        rounds.push(r);
    }
    println!("comparison (same recording, same robot)");
    println!(
        "  {:<10} {:>10} {:>6} {:>7} {:>7} {:>22}",
        "policy", "throughput", "stops", "STOP", "SLOW", "min separation moving"
    );
    for r in &rounds {
        let f = |v: Option<f64>, pct: bool| match v {
            Some(v) if pct => format!("{:.0} %", 100.0 * v),
            Some(v) => format!("{v:.3}"),
            None => "-".into(),
        };
        let sep = if r.min_moving_separation.is_finite() {
            format!("{:.3} m", r.min_moving_separation)
        } else {
            "- (never moved)".into()
        };
        println!(
            "  {:<10} {:>10} {:>6} {:>7} {:>7} {:>22}",
            r.name,
            f(r.throughput, false),
            r.stops.map_or("-".into(), |v| format!("{v:.0}")),
            f(r.stop_fraction, true),
            f(r.slow_fraction, true),
            sep
        );
    }
    if let (Some(a), Some(b)) = (rounds[0].throughput, rounds[1].throughput)
        && a > 0.0
    {
        println!("  default / iso throughput: {:.2}x", b / a);
    }
    let series: Vec<(String, Vec<TimelinePoint>)> = rounds
        .iter()
        .map(|r| {
            let pts = r
                .samples
                .iter()
                .map(|s| TimelinePoint {
                    t_s: s.t_s,
                    speed_scale: s.speed_scale as f64,
                    separation_m: if s.separation.is_finite() { s.separation as f64 } else { f64::NAN },
                    contact: false,
                })
                .collect();
            (r.name.to_string(), pts)
        })
        .collect();
    let png = out.join("compare.png");
    forewarn::cell::plot::timeline(
        &png,
        "speed scale asked for and separation (sidecar's), iso vs default, same recording",
        "separation, sidecar's shapes to robot (m)",
        &series,
    )
    .map_err(|e| anyhow::anyhow!("compare.png: {e}"))?;
    println!("  wrote {}", png.display());
    let last = &rounds[rounds.len() - 1];
    let sep_png = out.join("separation.png");
    separation_picture(&last.samples, &sep_png)?;
    println!("  wrote {} ({} round)", sep_png.display(), last.name);
    if let Some((d, f, pred, rs)) = &last.closest {
        let png = out.join("moment.png");
        moment_picture(&robot_model, f, pred, rs, &png)?;
        println!(
            "  wrote {} (closest moment of the {} round: separation {d:.2} m, level {})",
            png.display(),
            last.name,
            f.level().name()
        );
    }
    Ok(())
}

fn print_round(r: &Round) {
    let frames: u64 = r.per_level.iter().sum();
    println!("round {}", r.name);
    println!("  pose frames answered {frames}, heartbeats {}", r.heartbeats);
    let pct = |n: u64| 100.0 * n as f64 / frames.max(1) as f64;
    println!(
        "  flags per level: CLEAR {} ({:.0} %), SLOW {} ({:.0} %), STOP {} ({:.0} %)",
        r.per_level[0],
        pct(r.per_level[0]),
        r.per_level[1],
        pct(r.per_level[1]),
        r.per_level[2],
        pct(r.per_level[2])
    );
    for (name, h) in [("sidecar compute per frame", &r.compute), ("pose stamp -> flags received", &r.e2e)] {
        println!(
            "  {name}: p50 {:.0} µs, p90 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs",
            h.value_at_quantile(0.5) as f64 / 1e3,
            h.value_at_quantile(0.9) as f64 / 1e3,
            h.value_at_quantile(0.99) as f64 / 1e3,
            h.value_at_quantile(0.999) as f64 / 1e3,
            h.max() as f64 / 1e3
        );
    }
    match r.allocs {
        Some(a) => println!("  sidecar heap allocations per frame (whole process, IPC included, last log tick): {a:.2}"),
        None => println!("  sidecar heap allocations per frame: not logged (run was shorter than one log tick)"),
    }
    match r.throughput {
        Some(t) => println!(
            "  robot: throughput {t:.3} (plan time executed / time elapsed), {} STOP commands, stopped {:.0} %, slowed {:.0} % of the time",
            r.stops.unwrap_or(f64::NAN),
            100.0 * r.stop_fraction.unwrap_or(f64::NAN),
            100.0 * r.slow_fraction.unwrap_or(f64::NAN)
        ),
        None => println!("  robot: no summary in robot-sim.log"),
    }
}

/// Separation of the tracked body (truth capsules of `eval::hazard_score`) from the robot's
/// links at `rs`, m.
fn body_robot_separation(robot: &RobotModel, pred: &Prediction, rs: &RobotState) -> f64 {
    let mut pose = [[0.0f64; 3]; NUM_JOINTS];
    for (d, s) in pose.iter_mut().zip(pred.current.iter()) {
        *d = [s[0] as f64, s[1] as f64, s[2] as f64];
    }
    let mut body = Vec::new();
    hazard_score::body_capsules(&pose, &mut body);
    let mut q = [0.0f64; forewarn::wire::MAX_ROBOT_JOINTS];
    for (d, s) in q.iter_mut().zip(rs.q.iter()) {
        *d = *s as f64;
    }
    let mut caps = [Capsule::default(); MAX_LINKS];
    robot.capsules_into(&q, &mut caps);
    let mut best = f64::INFINITY;
    for c in caps.iter().take(robot.n_links()) {
        let rc = hazard_score::TruthCapsule { a: c.a, b: c.b, r: c.r };
        for b in &body {
            best = best.min(hazard_score::truth_capsule_distance(b, &rc));
        }
    }
    best
}

#[allow(clippy::too_many_arguments)]
fn run_round(
    exe: &Path,
    out: &Path,
    name: &'static str,
    config: &str,
    recording: &Path,
    model: &str,
    (robot_spec, robot_model): (&str, &RobotModel),
    duration: f64,
) -> anyhow::Result<Round> {
    let cfg = out.join(format!("{name}.toml"));
    std::fs::write(&cfg, format!("# forewarn demo, round {name}\n{config}"))
        .with_context(|| format!("writing {}", cfg.display()))?;
    let prefix = format!("forewarn-demo-{}-{name}", std::process::id());
    let names = ServiceNames::with_prefix(&prefix);
    let ipc = Ipc::open("forewarn-demo", &names, &Capacities::default())?;
    let flags_rx = ipc.hazard_receiver()?;
    let pred_rx = ipc.prediction_receiver()?;
    let robot_rx = ipc.robot_receiver()?;
    let log = |p: &str| out.join(format!("{name}-{p}.log"));
    let cfg_s = cfg.to_str().context("config path is not UTF-8")?;
    let mut sidecar = ChildProc::spawn(
        exe,
        &[
            "run",
            "--config",
            cfg_s,
            "--model",
            model,
            "--robot-model",
            robot_spec,
            "--service-prefix",
            &prefix,
            "--stats-interval-s",
            "2",
        ],
        &log("sidecar"),
    )?;
    let t_up = Instant::now();
    loop {
        if let Some(f) = flags_rx.receive().ok().flatten()
            && f.person == NO_PERSON
        {
            break;
        }
        anyhow::ensure!(!sidecar.exited(), "the sidecar exited; see {}", log("sidecar").display());
        anyhow::ensure!(t_up.elapsed() < Duration::from_secs(60), "the sidecar did not come up within 60 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut robot_sim =
        ChildProc::spawn(exe, &["robot-sim", "--robot", robot_spec, "--service-prefix", &prefix], &log("robot-sim"))?;
    std::thread::sleep(Duration::from_millis(200));
    let dur = format!("{duration}");
    let mut replay = ChildProc::spawn(
        exe,
        &["replay", recording.to_str().context("recording path is not UTF-8")?, "--duration", &dur, "--service-prefix", &prefix],
        &log("replay"),
    )?;

    let mut compute = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).context("histogram")?;
    let mut e2e = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).context("histogram")?;
    let mut per_level = [0u64; 3];
    let mut heartbeats = 0u64;
    let mut samples: Vec<Sample> = Vec::new();
    let mut robot = RobotState::default();
    let mut closest: Option<(f32, HazardFlags, Box<Prediction>, RobotState)> = None;
    let mut last_pred = Box::new(Prediction::default());
    let mut min_moving = f64::INFINITY;
    let t0 = monotonic_ns();
    let mut last_status = Instant::now();
    // The newest answer and its pose stamp → received latency, measured when it arrived.
    let mut last: Option<(HazardFlags, u64)> = None;
    // On a terminal the status line is rewritten in place ten times a second; into a file or
    // pipe it is a new line every second.
    let tty = std::io::stderr().is_terminal();
    let status_every = Duration::from_millis(if tty { 100 } else { 1000 });
    let deadline = Instant::now() + Duration::from_secs_f64(duration + 10.0);
    let mut stderr = std::io::stderr();
    while !replay.exited() && Instant::now() < deadline {
        let _ = flags_rx.wait_wakeup(Duration::from_millis(20));
        while let Ok(Some(r)) = robot_rx.receive() {
            robot = r;
        }
        while let Ok(Some(p)) = pred_rx.receive() {
            *last_pred = p;
        }
        while let Ok(Some(f)) = flags_rx.receive() {
            let now = monotonic_ns();
            if f.reasons & reason::HEARTBEAT != 0 {
                heartbeats += 1;
                continue;
            }
            per_level[f.level() as usize] += 1;
            let _ = compute.record(f.compute_ns.max(1));
            let _ = e2e.record(now.saturating_sub(f.pose_stamp_ns).max(1));
            let moving = robot.qd.iter().take(robot.n_joints as usize).any(|v| v.abs() > 1e-4);
            if moving && last_pred.pose_seq == f.pose_seq && last_pred.n_steps > 0 {
                min_moving = min_moving.min(body_robot_separation(robot_model, &last_pred, &robot));
            }
            samples.push(Sample {
                t_s: (now - t0) as f64 * 1e-9,
                level: f.level(),
                separation: f.min_separation_m,
                s_p: f.protective_distance_m,
                speed_scale: f.speed_scale,
            });
            if last_pred.pose_seq == f.pose_seq
                && last_pred.n_steps > 0
                && f.min_separation_m.is_finite()
                && closest.as_ref().is_none_or(|c| f.min_separation_m < c.0)
            {
                closest = Some((f.min_separation_m, f, last_pred.clone(), robot));
            }
            last = Some((f, now.saturating_sub(f.pose_stamp_ns)));
        }
        if last_status.elapsed() >= status_every
            && let Some((f, e2e_ns)) = &last
        {
            last_status = Instant::now();
            let ttc = if f.time_to_contact_s.is_finite() { format!("{:5.2} s", f.time_to_contact_s) } else { "  none ".into() };
            let _ = write!(
                stderr,
                "{}  {name:<9} t {:5.1} s  {:5}  separation {:5.2} m  S_p {:5.2} m  contact in {ttc}  compute {:4} µs  end-to-end {:5} µs  frames {:6}{}",
                if tty { "\r" } else { "" },
                (monotonic_ns() - t0) as f64 * 1e-9,
                f.level().name(),
                f.min_separation_m,
                f.protective_distance_m,
                f.compute_ns / 1000,
                e2e_ns / 1000,
                samples.len(),
                if tty { "" } else { "\n" },
            );
            let _ = stderr.flush();
        }
    }
    if tty {
        let _ = writeln!(stderr);
    }
    // The robot first: it reports its throughput over the replay, before the sidecar goes
    // pose-stale.
    replay.stop();
    robot_sim.stop();
    sidecar.stop();
    let frames: u64 = per_level.iter().sum();
    anyhow::ensure!(frames > 0, "round {name}: no hazard flags received; see the logs in {}", out.display());
    let rlog = log("robot-sim");
    Ok(Round {
        name,
        per_level,
        heartbeats,
        compute,
        e2e,
        samples,
        closest,
        allocs: log_value(&log("sidecar"), "allocations_per_frame"),
        throughput: log_value(&rlog, "throughput"),
        stops: log_value(&rlog, "stops"),
        stop_fraction: log_value(&rlog, "stop_fraction"),
        slow_fraction: log_value(&rlog, "slow_fraction"),
        min_moving_separation: min_moving,
    })
}

/// The model the demo's sidecar loads: the default model file when it is in the working
/// directory and loads, else the copy built into the binary, else (a build whose embedded
/// model does not load) the synthetic model built at start-up.
fn demo_model() -> String {
    let candidates = [forewarn::assets::DEFAULT_MODEL_FILE, forewarn::assets::BUILTIN_MODEL];
    for spec in candidates {
        let path = Path::new(spec);
        if (spec.starts_with(forewarn::assets::BUILTIN_PREFIX) || path.exists()) && forewarn::model_file::load_model(path).is_ok()
        {
            return spec.to_string();
        }
    }
    forewarn::model_file::BUILTIN_SYNTHETIC_MODEL.to_string()
}

/// The last `key=` number a log holds (ANSI colour sequences and quotes dropped).
fn log_value(log: &Path, key: &str) -> Option<f64> {
    let raw = std::fs::read_to_string(log).ok()?;
    // Drop ANSI colour sequences (ESC [ ... m) the log may carry.
    let mut text = String::with_capacity(raw.len());
    let mut in_esc = false;
    for c in raw.chars() {
        match (in_esc, c) {
            (false, '\u{1b}') => in_esc = true,
            (true, 'm') => in_esc = false,
            (true, _) => {}
            (false, c) => text.push(c),
        }
    }
    let pat = format!("{key}=");
    text.lines().rev().find_map(|l| {
        let i = l.find(&pat)?;
        let rest = l[i + pat.len()..].trim_start_matches('"');
        let end = rest.find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-')).unwrap_or(rest.len());
        rest[..end].parse().ok()
    })
}

/// Registers a TrueType font with plotters once (shared with the eval figures); false when none
/// is found (the pictures are then drawn without text).
fn font_available() -> bool {
    forewarn::eval::plot::ensure_font()
}

fn pe<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

fn separation_picture(samples: &[Sample], path: &Path) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let text = font_available();
    let root = BitMapBackend::new(path, (1100, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let t_max = samples.last().map_or(1.0, |s| s.t_s).max(1.0);
    let y_max =
        samples.iter().flat_map(|s| [s.separation, s.s_p]).filter(|v| v.is_finite()).fold(0.5f32, f32::max).min(4.0) as f64 * 1.1;
    let mut b = ChartBuilder::on(&root);
    b.margin(15);
    if text {
        b.caption(
            "separation (blue) vs protective distance S_p (red); level band: green CLEAR, orange SLOW, red STOP",
            ("sans-serif", 16),
        )
        .x_label_area_size(35)
        .y_label_area_size(45);
    }
    let mut chart = b.build_cartesian_2d(0f64..t_max, -0.12 * y_max..y_max).map_err(pe)?;
    if text {
        chart.configure_mesh().x_desc("time, s").y_desc("m").label_style(("sans-serif", 12)).draw().map_err(pe)?;
    }
    let band = -0.1 * y_max;
    chart
        .draw_series(samples.windows(2).map(|w| {
            let c = match w[0].level {
                Level::Clear => RGBColor(40, 170, 60),
                Level::Slow => RGBColor(240, 150, 20),
                Level::Stop => RGBColor(210, 30, 30),
            };
            Rectangle::new([(w[0].t_s, band), (w[1].t_s, 0.0)], c.filled())
        }))
        .map_err(pe)?;
    let clamp = |v: f32| if v.is_finite() { (v as f64).min(y_max) } else { y_max };
    chart.draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s, clamp(s.separation))), BLUE.stroke_width(2))).map_err(pe)?;
    chart.draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s, clamp(s.s_p))), RED.stroke_width(2))).map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}

fn moment_picture(robot: &RobotModel, f: &HazardFlags, pred: &Prediction, rs: &RobotState, path: &Path) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let text = font_available();
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    let mut b = ChartBuilder::on(&root);
    b.margin(20);
    if text {
        b.caption(
            format!(
                "{}: separation {:.2} m, S_p {:.2} m; person now (black), predicted spheres (blue, fading), robot (grey)",
                f.level().name(),
                f.min_separation_m,
                f.protective_distance_m
            ),
            ("sans-serif", 15),
        );
    }
    // Cell frame: x across the bench, y towards the robot, z up (plotters' 3D y axis is up).
    // The cell from behind the person to behind the robot's base.
    let base_y = robot.base.t.y;
    let y_far = (base_y + 0.5).max(1.3);
    let mut chart = b.build_cartesian_3d(-0.9f64..0.9, 0.0f64..2.0, -0.6f64..y_far).map_err(pe)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.9;
        p.into_matrix()
    });
    let mut mesh = chart.configure_axes();
    if text {
        mesh.label_style(("sans-serif", 11)).draw().map_err(pe)?;
    } else {
        mesh.x_labels(0).y_labels(0).z_labels(0).draw().map_err(pe)?;
    }
    let to = |p: [f32; 3]| (p[0] as f64, p[2] as f64, p[1] as f64);
    // Bench top outline (z = 0.90) from the person's edge to behind the robot's base.
    let by = (base_y + 0.25) as f32;
    let bench = [[-0.6, 0.0, 0.9], [0.6, 0.0, 0.9], [0.6, by, 0.9], [-0.6, by, 0.9], [-0.6, 0.0, 0.9]];
    chart.draw_series(LineSeries::new(bench.iter().map(|p| to(*p)), BLACK.mix(0.4))).map_err(pe)?;
    // Robot link capsules at the moment's configuration: the axis as a thick line.
    let n = (rs.n_joints as usize).min(forewarn::wire::MAX_ROBOT_JOINTS);
    let mut q = [0.0f64; forewarn::wire::MAX_ROBOT_JOINTS];
    for (d, s) in q.iter_mut().zip(rs.q.iter()).take(n) {
        *d = *s as f64;
    }
    let mut caps = [Capsule::default(); MAX_LINKS];
    robot.capsules_into(&q, &mut caps);
    for c in caps.iter().take(robot.n_links()) {
        let w = ((c.r * 120.0) as u32).max(2);
        let a = [c.a[0] as f32, c.a[1] as f32, c.a[2] as f32];
        let bb = [c.b[0] as f32, c.b[1] as f32, c.b[2] as f32];
        chart.draw_series(LineSeries::new([to(a), to(bb)], RGBColor(120, 120, 120).stroke_width(w))).map_err(pe)?;
    }
    // Predicted spheres and limbs, every 10th step, fading with the horizon.
    let steps = (pred.n_steps as usize).min(forewarn::wire::MAX_HORIZON);
    for (k, i) in (0..steps).step_by(10).enumerate() {
        let alpha = (0.6 - 0.08 * k as f64).max(0.12);
        let pos = &pred.positions[i];
        for &(a, c) in BONES.iter() {
            chart.draw_series(LineSeries::new([to(pos[a]), to(pos[c])], BLUE.mix(alpha).stroke_width(2))).map_err(pe)?;
        }
        chart
            .draw_series((0..NUM_JOINTS).map(|j| {
                let r = ((pred.radii[i][j] as f64) * 110.0).clamp(2.0, 60.0) as i32;
                Circle::new(to(pos[j]), r, BLUE.mix(alpha * 0.4).filled())
            }))
            .map_err(pe)?;
    }
    // The current pose.
    for &(a, c) in BONES.iter() {
        chart.draw_series(LineSeries::new([to(pred.current[a]), to(pred.current[c])], BLACK.stroke_width(3))).map_err(pe)?;
    }
    chart
        .draw_series((0..NUM_JOINTS).map(|j| {
            let r = ((pred.current_radius[j] as f64) * 110.0).clamp(2.0, 60.0) as i32;
            Circle::new(to(pred.current[j]), r, BLACK.mix(0.25).filled())
        }))
        .map_err(pe)?;
    root.present().map_err(pe)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn allocations_per_frame_is_read_from_a_coloured_log() {
        let dir = std::env::temp_dir().join(format!("forewarn-demo-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let log = dir.join("sidecar.log");
        std::fs::write(
            &log,
            "x allocations_per_frame\u{1b}[0m\u{1b}[2m=\u{1b}[0m7.25\n\
             y \u{1b}[3mallocations_per_frame\u{1b}[0m\u{1b}[2m=\u{1b}[0m7.616666\n",
        )
        .expect("write");
        assert_eq!(super::log_value(&log, "allocations_per_frame"), Some(7.616666));
        std::fs::write(&log, "no counters yet\n").expect("write");
        assert_eq!(super::log_value(&log, "allocations_per_frame"), None);
        std::fs::write(&log, "robot-sim done \u{1b}[3mthroughput\u{1b}[0m\u{1b}[2m=\u{1b}[0m\"0.412\" stops=7\n").expect("write");
        assert_eq!(super::log_value(&log, "throughput"), Some(0.412));
        assert_eq!(super::log_value(&log, "stops"), Some(7.0));
    }
}
