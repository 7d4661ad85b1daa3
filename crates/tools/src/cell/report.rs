//! The cell's report: per pipeline sums over all scenarios, per scenario outcomes, the run's
//! settings (JSON), a text table, and the per-frame traces (CSV).
//!
//! Input → output: the [`Cell`] and one [`Outcome`] per scenario and pipeline →
//! [`CellReport`]. Aggregation runs in scenario order, so the report is the same bit for bit
//! whatever the thread count. Every number in [`PipelineSummary`] is finite.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::sim::{Outcome, SEPARATION_CAP_M, TraceRow};
use super::{Cell, CellError, Layout, PipelineKind, Scenario, ScenarioFrames, ScenarioRun};
use crate::skeleton::{JOINT_NAMES, NUM_JOINTS};

/// One pipeline over all scenarios.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipelineSummary {
    /// Frames in which a true body capsule overlapped a moving robot link.
    pub contacts_moving: u64,
    /// Onsets of runs of such frames.
    pub contact_events_moving: u64,
    /// Scenarios with at least one.
    pub scenarios_with_contact: u64,
    /// Plan time executed ÷ time elapsed, over all scenarios (1.0 = unobstructed).
    pub throughput_ratio: f64,
    /// `throughput_ratio` ÷ that of `iso` (when `iso` ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub throughput_vs_iso: Option<f64>,
    /// Share of the time commanded STOP.
    pub stop_fraction: f64,
    /// Share of the time commanded SLOW.
    pub slow_fraction: f64,
    /// Smallest separation of the body from a moving link, m (swept over the frame interval;
    /// ≤ 0 is contact; 10 m when nothing moved).
    pub min_separation_moving_m: f64,
    /// Commands that became STOP.
    pub stops: u64,
    /// Scenarios run.
    pub scenarios: u64,
    /// Frames scored.
    pub frames: u64,
    /// Frames in which some robot link moved.
    pub moving_frames: u64,
    /// Share of the hazard evaluations in which the predicted rule was in force (its forecast
    /// trusted: 0 for the rules without one).
    pub trusted_fraction: f64,
    /// New frames outside the forecasts made for them (the surprise monitor), per frame scored.
    pub surprise_fraction: f64,
    /// For `default`: the pipeline whose hazard settings (and so figures) it has.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rule: Option<String>,
}

/// One scenario's outcomes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioReport {
    /// Scenario index (trace file names start with it).
    pub index: usize,
    /// person/task/cycle.
    pub cycle: String,
    /// Reach offset from the hand-over point, m.
    pub offset_m: [f64; 2],
    /// Robot phase offset, fraction of the plan's period.
    pub phase: f64,
    /// Sudden-reach onset, frame index (with the pad).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onset_frame: Option<usize>,
    /// Per pipeline.
    pub outcomes: BTreeMap<String, Outcome>,
}

/// The settings the figures were made with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportSettings {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Predictor window l, s.
    pub window_s: f64,
    /// Forecast horizon k, s.
    pub horizon_s: f64,
    /// Still pose before each clip, s.
    pub pad_s: f64,
    /// T_r: capture → flags in force, s.
    pub reaction_time_s: f64,
    /// Robot control period, s.
    pub control_dt_s: f64,
    /// The robot's flag watchdog, s.
    pub watchdog_s: f64,
    /// Path acceleration bound when resuming, 1/s.
    pub resume_rate_per_s: f64,
    /// The robot's stops and slow-downs take this many times longer than its stopping data
    /// say (1 = as declared; the sidecar is not told).
    pub follower_brake_scale: f64,
    /// Robot phase offsets.
    pub phases: Vec<f64>,
    /// Reach offsets: each placement's target minus the hand-over point, (x, y), m.
    pub reach_offsets_m: Vec<[f64; 2]>,
    /// Where the person works.
    pub layout: Layout,
    /// Each placement's target: where the right hand's farthest point lands (x, y; z: the
    /// hand-over point's, where the clearance is measured), m.
    pub reach_targets_m: Vec<[f64; 3]>,
    /// Each target's distance to the plan's swept volume, m (< 0: inside it).
    pub target_clearances_m: Vec<f64>,
    /// Links slower than this do not count, m/s.
    pub moving_speed_mps: f64,
    /// Sudden reach: hand speed (m/s) and chase duration (s), when on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sudden_reach: Option<[f64; 2]>,
    /// Seed.
    pub seed: u64,
    /// Robot.
    pub robot: String,
    /// Plan period, s.
    pub plan_period_s: f64,
    /// Plan speed fraction.
    pub plan_speed_fraction: f64,
}

/// Everything a cell run measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellReport {
    /// How the models were obtained.
    pub training: String,
    /// Settings.
    pub settings: ReportSettings,
    /// Cycles replayed.
    pub cycles: usize,
    /// Per pipeline.
    pub pipelines: BTreeMap<String, PipelineSummary>,
    /// Pipeline names in run order.
    pub pipeline_order: Vec<String>,
    /// Per scenario.
    pub scenarios: Vec<ScenarioReport>,
    /// Cycles not replayed and why.
    pub skipped: Vec<String>,
}

/// Combines the runs (one `(onset, outcomes per pipeline)` per scenario, in scenario order).
pub fn summarize(cell: &Cell, runs: &[ScenarioRun]) -> CellReport {
    let s = &cell.settings;
    let mut pipelines = BTreeMap::new();
    let mut totals: Vec<(PipelineKind, Outcome, u64)> = s.pipelines.iter().map(|k| (*k, Outcome::default(), 0)).collect();
    for (_, outs) in runs {
        for (t, o) in totals.iter_mut().zip(outs) {
            let a = &mut t.1;
            a.frames += o.frames;
            a.moving_frames += o.moving_frames;
            a.contacts_moving += o.contacts_moving;
            a.contact_events_moving += o.contact_events_moving;
            a.plan_time_s += o.plan_time_s;
            a.elapsed_s += o.elapsed_s;
            a.stop_s += o.stop_s;
            a.slow_s += o.slow_s;
            a.stops += o.stops;
            a.evaluations += o.evaluations;
            a.trusted += o.trusted;
            a.surprises += o.surprises;
            if o.contacts_moving > 0 {
                t.2 += 1;
            }
        }
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    let iso = totals.iter().find(|t| t.0 == PipelineKind::Iso).map(|t| ratio(t.1.plan_time_s, t.1.elapsed_s));
    for (ki, (k, a, with)) in totals.iter().enumerate() {
        let min_sep =
            runs.iter().filter_map(|(_, o)| o.get(ki).map(|o| o.min_separation_moving_m)).fold(SEPARATION_CAP_M, f64::min);
        let throughput = ratio(a.plan_time_s, a.elapsed_s);
        pipelines.insert(
            k.name().to_string(),
            PipelineSummary {
                contacts_moving: a.contacts_moving,
                contact_events_moving: a.contact_events_moving,
                scenarios_with_contact: *with,
                throughput_ratio: throughput,
                throughput_vs_iso: iso.filter(|i| *i > 0.0).map(|i| throughput / i),
                stop_fraction: ratio(a.stop_s, a.elapsed_s),
                slow_fraction: ratio(a.slow_s, a.elapsed_s),
                min_separation_moving_m: min_sep,
                stops: a.stops,
                scenarios: runs.len() as u64,
                frames: a.frames,
                moving_frames: a.moving_frames,
                trusted_fraction: ratio(a.trusted as f64, a.evaluations as f64),
                surprise_fraction: ratio(a.surprises as f64, a.frames as f64),
                rule: (*k == PipelineKind::Default)
                    .then(|| PipelineKind::default_rule(&s.hazard).map_or("none".to_string(), |r| r.name().to_string())),
            },
        );
    }
    let scenarios = cell
        .scenarios
        .iter()
        .zip(runs)
        .map(|(sc, (onset, outs))| ScenarioReport {
            index: sc.index,
            cycle: super::cycle_label(&cell.cycles[sc.cycle]),
            offset_m: cell.placements[sc.offset].offset_m,
            phase: sc.phase,
            onset_frame: *onset,
            outcomes: s.pipelines.iter().zip(outs).map(|(k, o)| (k.name().to_string(), *o)).collect(),
        })
        .collect();
    CellReport {
        training: cell.training.clone(),
        settings: ReportSettings {
            rate_hz: s.rate_hz,
            window_s: s.window_s,
            horizon_s: s.horizon_s,
            pad_s: s.pad_s,
            reaction_time_s: s.hazard.ssm.reaction_time_s,
            control_dt_s: s.control_dt_s,
            watchdog_s: s.follower.watchdog_s,
            resume_rate_per_s: s.follower.resume_rate_per_s,
            follower_brake_scale: s.follower.brake_scale,
            phases: s.phases.clone(),
            reach_offsets_m: cell.placements.iter().map(|p| p.offset_m).collect(),
            layout: s.layout,
            reach_targets_m: cell.placements.iter().map(|p| p.target_m).collect(),
            target_clearances_m: cell.placements.iter().map(|p| p.clearance_m).collect(),
            moving_speed_mps: s.moving_speed_mps,
            sudden_reach: s.sudden_reach.as_ref().map(|r| [r.speed_mps, r.duration_s]),
            seed: s.seed,
            robot: cell.robot.name.clone(),
            plan_period_s: cell.plan.duration_s(),
            plan_speed_fraction: s.plan.speed_fraction,
        },
        cycles: cell.scenarios.iter().map(|sc| sc.cycle).collect::<std::collections::BTreeSet<_>>().len(),
        pipelines,
        pipeline_order: s.pipelines.iter().map(|k| k.name().to_string()).collect(),
        scenarios,
        skipped: cell.skipped.clone(),
    }
}

impl CellReport {
    /// One line per pipeline.
    pub fn table(&self) -> String {
        let mut t = String::new();
        t.push_str(&format!(
            "{:<12} {:>9} {:>7} {:>10} {:>7} {:>6} {:>6} {:>7} {:>8} {:>8} {:>9} {:>8}\n",
            "pipeline",
            "contacts",
            "events",
            "throughput",
            "vs iso",
            "STOP",
            "SLOW",
            "stops",
            "min sep",
            "trusted",
            "scenarios",
            "frames"
        ));
        for name in &self.pipeline_order {
            let Some(p) = self.pipelines.get(name) else { continue };
            t.push_str(&format!(
                "{:<12} {:>9} {:>7} {:>10.3} {:>7} {:>5.1}% {:>5.1}% {:>7} {:>8} {:>7.1}% {:>9} {:>8}\n",
                name,
                p.contacts_moving,
                p.contact_events_moving,
                p.throughput_ratio,
                p.throughput_vs_iso.map_or("-".to_string(), |v| format!("{v:.3}")),
                100.0 * p.stop_fraction,
                100.0 * p.slow_fraction,
                p.stops,
                if p.moving_frames > 0 { format!("{:.3}m", p.min_separation_moving_m) } else { "-".to_string() },
                100.0 * p.trusted_fraction,
                p.scenarios,
                p.frames
            ));
        }
        t
    }

    /// The scenario whose throughput differs most between the pipelines (ties: the first): the
    /// one the report's timeline figure shows.
    pub fn telling_scenario(&self) -> usize {
        let mut best = (f64::NEG_INFINITY, 0);
        for sc in &self.scenarios {
            let tp: Vec<f64> =
                sc.outcomes.values().map(|o| if o.elapsed_s > 0.0 { o.plan_time_s / o.elapsed_s } else { 0.0 }).collect();
            let spread = tp.iter().copied().fold(f64::NEG_INFINITY, f64::max) - tp.iter().copied().fold(f64::INFINITY, f64::min);
            if spread > best.0 {
                best = (spread, sc.index);
            }
        }
        best.1
    }
}

/// File name of a trace.
pub fn trace_name(sc: &Scenario, kind: PipelineKind) -> String {
    format!("{:04}_{}.csv", sc.index, kind.name())
}

/// Writes one run's rows as CSV into `dir` ([`trace_name`]): `#` lines with the scenario, its
/// placement, the robot (its file as given, name, source, base pose, brake scale), then
/// `frame,t_s,<joint>_x,…,q0,…,path_time_s,rate,level,speed_scale,reasons,causes,answer_level,
/// answer_reasons,separation_m,moving,contact_moving`.
///
/// # Errors
/// [`CellError::Io`].
pub fn write_trace(
    dir: &Path,
    cell: &Cell,
    sc: &Scenario,
    sf: &ScenarioFrames,
    kind: PipelineKind,
    rows: &[TraceRow],
) -> Result<(), CellError> {
    let path = dir.join(trace_name(sc, kind));
    let io = |source| CellError::Io { path: path.display().to_string(), source };
    let mut w = std::io::BufWriter::new(std::fs::File::create(&path).map_err(io)?);
    let c = &cell.cycles[sc.cycle];
    let dof = cell.robot.dof();
    let pl = &cell.placements[sc.offset];
    let mut head = String::new();
    head.push_str(&format!("# forewarn cell trace: scenario {} pipeline {}\n", sc.index, kind.name()));
    head.push_str(&format!("# cycle {} (person {}, task {}), {} Hz\n", c.name, c.person, c.task, cell.settings.rate_hz));
    head.push_str(&format!(
        "# reach offset {:?} m, robot phase {} of {:.3} s, path time at frame 0 {:.6} s, clip starts at frame {}{}\n",
        pl.offset_m,
        sc.phase,
        cell.plan.duration_s(),
        sf.path_time0_s,
        sf.clip_start,
        sf.onset.map_or(String::new(), |o| format!(", sudden reach from frame {o}"))
    ));
    head.push_str(&format!(
        "# layout {}: right hand's farthest point on x, y of the target [{:.6}, {:.6}, {:.6}] m, {:.6} m from the plan's swept volume\n",
        cell.settings.layout.name(),
        pl.target_m[0],
        pl.target_m[1],
        pl.target_m[2],
        pl.clearance_m
    ));
    head.push_str(&format!(
        "# robot {} ({} joints); level/speed_scale/reasons/causes: the command in force at the frame time; answer_*: the pipeline's answer to this frame; separation_m: true body vs all links now; moving/contact_moving: the truth over the frame interval\n",
        cell.robot.name, dof
    ));
    let base = &cell.robot.base;
    // Roll, pitch, yaw of the base (the robot file's convention, Rz(yaw)·Ry(pitch)·Rx(roll));
    // `+ 0.0` writes a zero angle as 0, not −0.
    let (roll, pitch, yaw) = nalgebra::Rotation3::from_matrix_unchecked(base.r).euler_angles();
    head.push_str(&format!(
        "# robot file {}: {} ({}); base xyz [{:.6}, {:.6}, {:.6}] m, rpy [{:.6}, {:.6}, {:.6}] rad; stops take {}x its stopping data's times\n",
        cell.settings.robot_file.as_deref().unwrap_or("not given"),
        cell.robot.name,
        cell.robot.source,
        base.t.x,
        base.t.y,
        base.t.z,
        roll + 0.0,
        pitch + 0.0,
        yaw + 0.0,
        cell.settings.follower.brake_scale
    ));
    head.push_str("frame,t_s");
    for j in JOINT_NAMES.iter().take(NUM_JOINTS) {
        for a in ["x", "y", "z"] {
            head.push_str(&format!(",{j}_{a}"));
        }
    }
    for j in 0..dof {
        head.push_str(&format!(",q{j}"));
    }
    head.push_str(
        ",path_time_s,rate,level,speed_scale,reasons,causes,answer_level,answer_reasons,separation_m,moving,contact_moving\n",
    );
    w.write_all(head.as_bytes()).map_err(io)?;
    for r in rows {
        let mut l = format!("{},{:.6}", r.frame, r.t_s);
        for p in &r.joints {
            l.push_str(&format!(",{:.6},{:.6},{:.6}", p[0], p[1], p[2]));
        }
        for q in r.q.iter().take(dof) {
            l.push_str(&format!(",{q:.7}"));
        }
        l.push_str(&format!(
            ",{:.6},{:.6},{},{:.4},{},{},{},{},{:.5},{},{}\n",
            r.path_time_s,
            r.rate,
            r.level as u32,
            r.speed_scale,
            r.reasons,
            r.causes,
            r.answer_level,
            r.answer_reasons,
            r.separation_m,
            r.moving as u8,
            r.contact_moving as u8
        ));
        w.write_all(l.as_bytes()).map_err(io)?;
    }
    w.flush().map_err(io)
}
