//! `forewarn cell`: the closed loop simulated on recordings — replayed people, the sidecar's own
//! pipeline, the obeying robot — and what each decision policy costs in throughput and buys in
//! safety ([`forewarn::cell`]).
//!
//! Recordings (files or folders, as `eval`) → cycles → [`forewarn::cell::Cell::prepare`] (models:
//! leave-one-out per person and task, or fitted on `--train`) → [`forewarn::cell::Cell::run`] →
//! a table on stdout, `--json FILE`, `--report DIR` (Markdown + PNG), `--trace DIR` (one CSV per
//! scenario and pipeline).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use forewarn::cell::report::CellReport;
use forewarn::cell::{Cell, CellSettings, Layout, ModelChoice, PipelineKind, Training, plot};
use forewarn::eval::data::load_cycles;
use forewarn::follower::FollowerSettings;
use forewarn::plan::PickPlaceSettings;
use forewarn::robot::RobotModel;
use forewarn::synth::surprise::SuddenReach;

/// Arguments of `forewarn cell`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    forewarn cell ../shared/data/hdm05-grab-deposit --json cell.json --report cell-report\n  \
    forewarn cell ../shared/data/hdm05-grab-deposit --task depositFloorR --train ../shared/data/hdm05-grab-deposit --train-task grabHighR\n  \
    forewarn cell ../shared/data/hdm05-grab-deposit --sudden-reach\n\
    Put --train after the replayed recordings (it takes every value that follows).")]
pub struct Args {
    /// Recordings replayed as people in the cell: files or folders (searched recursively for
    /// .amc, .bvh, .csv), as `forewarn eval`.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Fit the models on these recordings instead of leave-one-out (other people, other tasks).
    #[arg(long, num_args = 1.., value_name = "RECORDINGS")]
    pub train: Vec<PathBuf>,
    /// With several training tasks: one model per task (best phase match at run time) or one
    /// model on all.
    #[arg(long, value_enum, default_value = "per-task")]
    pub model_choice: ModelChoice,
    /// Replay only cycles of this task (e.g. depositFloorR).
    #[arg(long)]
    pub task: Option<String>,
    /// Train only on cycles of this task.
    #[arg(long)]
    pub train_task: Option<String>,
    /// Pipelines to run (`default`: the hazard settings `forewarn run` builds without a config
    /// file; `iso-contact` and `predicted-ssm`: the ramp rules of earlier figures).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "iso,iso-continuous,reachable,anticipate,predicted,predicted-anticipate,oracle,default"
    )]
    pub pipelines: Vec<PipelineKind>,
    /// Rate the cycles are resampled to, Hz (as `eval`).
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Predictor window l, s (as `eval`).
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// Forecast horizon k, s (≤ l).
    #[arg(long, default_value_t = 1.0)]
    pub horizon: f64,
    /// CP rank R.
    #[arg(long, default_value_t = 13)]
    pub rank: usize,
    /// Ridge penalty λ.
    #[arg(long, default_value_t = 50.0)]
    pub lambda: f64,
    /// One model every m frames.
    #[arg(long, default_value_t = 2)]
    pub stride: usize,
    /// Robot: a DH robot file, a URDF (with its `.forewarn.toml` beside it) or a built-in robot
    /// (`builtin:ur5e`, `builtin:panda`, `builtin:ur10e`; docs/robots.md).
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE|builtin:NAME")]
    pub robot: PathBuf,
    /// Pick-and-place plan settings (TOML: pick, place, approach_height_m, speed_fraction,
    /// dwell_s, dt_s); default: the bundled cell's.
    #[arg(long, value_name = "FILE")]
    pub plan: Option<PathBuf>,
    /// Fraction of the joint velocity limits the plan uses (overrides the plan file).
    #[arg(long)]
    pub speed_fraction: Option<f64>,
    /// Robot phase offsets, fractions of the plan's period.
    #[arg(long, value_delimiter = ',', default_value = "0,0.25,0.5,0.75")]
    pub phases: Vec<f64>,
    /// Where the replayed people work: `handover` (the right hand's farthest point on the plan's
    /// hand-over point, on it and 0.3 m and 0.6 m short of it) or `coexist` (0.3, 0.45 and 0.6 m
    /// beside the plan's swept volume, toward the person's side of the bench).
    #[arg(long, value_enum, default_value = "handover")]
    pub layout: Layout,
    /// Sidecar configuration whose `[hazard]` and `[predictor]` sections every pipeline starts
    /// from.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The sidecar's forecaster (after `--config`): `ensemble` (default) or `seed`.
    #[arg(long, value_name = "METHOD")]
    pub predictor_method: Option<forewarn::predict::PredictorMethod>,
    /// T_r (sensing + sidecar + controller): the hazard settings' `ssm.reaction_time_s` and the
    /// delay after which the robot applies each answer, s.
    #[arg(long)]
    pub reaction_time: Option<f64>,
    /// The robot's flag watchdog, ms.
    #[arg(long, default_value_t = 150)]
    pub watchdog_ms: u64,
    /// The robot's path acceleration bound when resuming, 1/s.
    #[arg(long, default_value_t = forewarn::follower::RESUME_RATE_PER_S)]
    pub resume_rate: f64,
    /// Robot control period, ms.
    #[arg(long, default_value_t = 4.0)]
    pub control_dt_ms: f64,
    /// The simulated robot brakes worse than its robot file declares: its stops and slow-downs
    /// take this many times longer (≥ 1). The sidecar is not told.
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    pub follower_brake_scale: f64,
    /// Give every clip a sudden reach toward the robot at a seeded random frame (synthetic
    /// edit; see `forewarn::synth::surprise`).
    #[arg(long)]
    pub sudden_reach: bool,
    /// Hand speed of the sudden reach, m/s.
    #[arg(long, default_value_t = 2.0)]
    pub reach_speed: f64,
    /// How long the hand chases the robot, s.
    #[arg(long, default_value_t = 1.0)]
    pub reach_duration: f64,
    /// A sudden reach launched from rest: the person stands still for this long before the
    /// onset, then the hand launches at `--reach-speed` (implies `--sudden-reach`), s.
    #[arg(long, value_name = "S")]
    pub reach_from_rest: Option<f64>,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// ASF skeleton for AMC clips (default: found by subject name next to the clips).
    #[arg(long)]
    pub asf: Option<PathBuf>,
    /// Write every number as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a Markdown report with PNG figures into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write one CSV per scenario and pipeline into this folder.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Scenario the report's timeline shows (default: the one whose throughput differs most
    /// between the pipelines).
    #[arg(long)]
    pub figure_scenario: Option<usize>,
    /// Run only these scenarios (indices as in the JSON and the trace file names; the same
    /// seeds, so the same runs).
    #[arg(long, value_delimiter = ',', value_name = "I")]
    pub scenarios: Vec<usize>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

fn bar(on: bool, msg: &str) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let b = indicatif::ProgressBar::new(0);
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(msg.to_string());
    Some(b)
}

/// The robot file as given, and the built-in copy when that is what is read: the fallback rule
/// of `forewarn::assets::robot` (the default file absent from the working directory), checked
/// here without its log line, which `RobotModel::load` writes once.
fn robot_file_label(path: &Path) -> String {
    use forewarn::assets::{BUILTIN_ROBOT, DEFAULT_ROBOT_FILE};
    if path == Path::new(DEFAULT_ROBOT_FILE) && !path.exists() {
        format!("{} (not in the working directory: read {BUILTIN_ROBOT})", path.display())
    } else {
        path.display().to_string()
    }
}

/// Builds the settings from the arguments.
fn settings(a: &Args) -> anyhow::Result<CellSettings> {
    let mut s = CellSettings {
        rate_hz: a.rate,
        window_s: a.window,
        horizon_s: a.horizon,
        pad_s: a.window,
        stride: a.stride.max(1),
        rank: a.rank,
        lambda: a.lambda,
        phases: a.phases.clone(),
        layout: a.layout,
        robot_file: Some(robot_file_label(&a.robot)),
        control_dt_s: a.control_dt_ms * 1e-3,
        pipelines: a.pipelines.clone(),
        seed: a.seed,
        ..CellSettings::default()
    };
    s.pipelines.dedup();
    if let Some(c) = &a.config {
        let raw = forewarn::config::RawConfig::from_file(c)?;
        s.hazard = raw.hazard.check().with_context(|| format!("{}: [hazard]", c.display()))?;
        s.predictor.method = raw.predictor.method;
    }
    if let Some(m) = a.predictor_method {
        s.predictor.method = m;
    }
    if let Some(t) = a.reaction_time {
        s.hazard.ssm.reaction_time_s = t;
    }
    if let Some(p) = &a.plan {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading plan settings {}", p.display()))?;
        s.plan = toml::from_str::<PickPlaceSettings>(&text).with_context(|| format!("plan settings {}", p.display()))?;
    }
    if let Some(f) = a.speed_fraction {
        s.plan.speed_fraction = f;
    }
    s.follower = FollowerSettings {
        watchdog_s: a.watchdog_ms as f64 * 1e-3,
        resume_rate_per_s: a.resume_rate,
        brake_scale: a.follower_brake_scale,
        ..FollowerSettings::default()
    };
    if a.sudden_reach || a.reach_from_rest.is_some() {
        s.sudden_reach = Some(SuddenReach {
            speed_mps: a.reach_speed,
            duration_s: a.reach_duration,
            rest_s: a.reach_from_rest.unwrap_or(0.0),
            ..SuddenReach::default()
        });
    }
    s.validate()?;
    Ok(s)
}

/// Entry point.
pub fn run(a: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let s = settings(&a)?;
    let robot = RobotModel::load(&a.robot)?;
    let mut cycles = load_cycles(&a.recordings, a.asf.as_deref(), s.rate_hz)?;
    if let Some(t) = &a.task {
        cycles.retain(|c| &c.task == t);
        anyhow::ensure!(!cycles.is_empty(), "no replayed cycle of task {t:?}");
    }
    let training = if a.train.is_empty() {
        Training::LeaveOneOut
    } else {
        let mut train = load_cycles(&a.train, a.asf.as_deref(), s.rate_hz)?;
        if let Some(t) = &a.train_task {
            train.retain(|c| &c.task == t);
            anyhow::ensure!(!train.is_empty(), "no training cycle of task {t:?}");
        }
        Training::Recordings { cycles: train, choice: a.model_choice }
    };
    tracing::info!(cycles = cycles.len(), "loaded");
    let fit_bar = bar(!a.quiet, "fit");
    let mut cell = Cell::prepare(cycles, training, robot, s, fit_bar.as_ref())?;
    if !a.scenarios.is_empty() {
        let n = cell.scenarios.len();
        if let Some(bad) = a.scenarios.iter().find(|&&i| i >= n) {
            anyhow::bail!("--scenarios {bad}: there are {n} scenarios (0..{n})");
        }
        cell.scenarios.retain(|sc| a.scenarios.contains(&sc.index));
    }
    if let Some(b) = &fit_bar {
        b.finish_and_clear();
    }
    for w in &cell.skipped {
        eprintln!("skipped: {w}");
    }
    let run_bar = bar(!a.quiet, "cell");
    let rep = cell.run(run_bar.as_ref(), a.trace.as_deref())?;
    if let Some(b) = &run_bar {
        b.finish_and_clear();
    }
    let shape = if a.scenarios.is_empty() {
        format!(" ({} cycles × {} placements × {} robot phases)", rep.cycles, cell.placements.len(), cell.settings.phases.len())
    } else {
        format!(" (chosen: {:?})", a.scenarios)
    };
    println!(
        "forewarn cell: {} scenarios{shape}, {}{}",
        cell.scenarios.len(),
        rep.training,
        match &cell.settings.sudden_reach {
            Some(r) if r.rest_s > 0.0 => format!(", sudden reach from {} s at rest in every clip (synthetic edit)", r.rest_s),
            Some(_) => ", sudden reach in every clip (synthetic edit)".to_string(),
            None => String::new(),
        }
    );
    if cell.settings.layout != Layout::Handover {
        println!("{} layout, hand targets: {}", cell.settings.layout.name(), placements_text(&cell));
    }
    print!("{}", rep.table());
    if let Some(j) = &a.json {
        let text = serde_json::to_string_pretty(&rep).context("serialising the report")?;
        std::fs::write(j, text).with_context(|| format!("writing {}", j.display()))?;
    }
    if let Some(dir) = &a.report {
        write_report(dir, &cell, &rep, a.figure_scenario)?;
    }
    println!("wall time {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}

/// The placements' targets and clearances, one clause each.
fn placements_text(cell: &Cell) -> String {
    cell.placements
        .iter()
        .map(|p| {
            format!(
                "({:.3}, {:.3}, {:.3}) m, {:.3} m from the plan's swept volume",
                p.target_m[0], p.target_m[1], p.target_m[2], p.clearance_m
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Markdown + the two figures.
pub fn write_report(dir: &Path, cell: &Cell, rep: &CellReport, scenario: Option<usize>) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let idx = scenario.unwrap_or_else(|| rep.telling_scenario());
    let sc = cell
        .scenarios
        .iter()
        .find(|sc| sc.index == idx)
        .with_context(|| format!("no scenario {idx} in this run ({} scenarios)", cell.scenarios.len()))?;
    let mut series = Vec::new();
    for &k in &cell.settings.pipelines {
        let (_, rows) = cell.run_one(sc, k, true)?;
        // The clip only (the pad is the predictor's warm-up).
        let sf = cell.scenario_frames(sc)?;
        series
            .push((k.name().to_string(), rows[sf.clip_start.min(rows.len())..].iter().map(plot::TimelinePoint::from).collect()));
    }
    let c = &cell.cycles[sc.cycle];
    let title =
        format!("{} / {}: reach offset {:?} m, robot phase {}", c.person, c.name, cell.placements[sc.offset].offset_m, sc.phase);
    plot::timeline(&dir.join("timeline.png"), &title, "separation, true body to robot (m)", &series)
        .map_err(|e| anyhow::anyhow!("timeline.png: {e}"))?;
    let points: Vec<(String, f64, u64)> = rep
        .pipeline_order
        .iter()
        .filter_map(|n| rep.pipelines.get(n).map(|p| (n.clone(), p.throughput_ratio, p.contacts_moving)))
        .collect();
    plot::tradeoff(&dir.join("tradeoff.png"), "throughput vs contacts while the robot moves", &points)
        .map_err(|e| anyhow::anyhow!("tradeoff.png: {e}"))?;
    let mut md = String::new();
    md.push_str("# forewarn cell report\n\n");
    md.push_str(&format!(
        "{} scenarios, {} cycles; {}. {} Hz, l = {} s, k = {} s, T_r = {} s, robot watchdog {} s, resume bound {} /s, control period {} s.\n\n",
        rep.scenarios.len(),
        rep.cycles,
        rep.training,
        rep.settings.rate_hz,
        rep.settings.window_s,
        rep.settings.horizon_s,
        rep.settings.reaction_time_s,
        rep.settings.watchdog_s,
        rep.settings.resume_rate_per_s,
        rep.settings.control_dt_s
    ));
    md.push_str(&format!(
        "Layout `{}`: the right hand's farthest point lands on {} (x and y; its heights as recorded). Robot brake scale {}.\n\n",
        cell.settings.layout.name(),
        placements_text(cell),
        rep.settings.follower_brake_scale
    ));
    md.push_str("```text\n");
    md.push_str(&rep.table());
    md.push_str("```\n\n");
    md.push_str(&format!(
        "## One scenario over time\n\nScenario {idx} ({title}): the speed scale the robot obeyed and the true separation of the body from the robot, per pipeline; dots mark contact with a moving link.\n\n![](timeline.png)\n\n"
    ));
    md.push_str("## Throughput against contacts\n\n![](tradeoff.png)\n");
    if !rep.skipped.is_empty() {
        md.push_str("\n## Skipped\n\n");
        for s in &rep.skipped {
            md.push_str(&format!("* {s}\n"));
        }
    }
    std::fs::write(dir.join("README.md"), md).with_context(|| format!("writing {}", dir.join("README.md").display()))?;
    Ok(())
}
