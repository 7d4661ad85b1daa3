//! `forewarn cell`: the closed loop — person, sidecar, obeying robot — simulated in one process
//! on recordings, to measure what the hazard flags cost in robot throughput and whether they
//! keep the person safe, per decision policy.
//!
//! Input → output: replayed cycles ([`crate::eval::data::Cycle`], in the cell frame), how the
//! models are obtained ([`Training`]), the robot model and [`CellSettings`] → [`Cell`] (models
//! fitted, scenarios laid out) → [`report::CellReport`] (per pipeline: contacts while the robot
//! moves, separation, throughput, time stopped and slowed, stops). Called by `forewarn cell`, the
//! demo's tests and the integration tests. Deterministic and seeded: the same inputs give the
//! same report bit for bit, whatever the number of threads (scenarios run in parallel with
//! rayon, each on its own; results are combined in scenario order).
//!
//! # Scenarios
//! Each replayed cycle is shifted in x/y so that its right hand's farthest point from its start
//! lands on one of the [`Layout`]'s targets ([`Cell::placements`],
//! [`crate::eval::hazard_run::place_reach`]). [`Layout::Handover`] (default) is the hazard
//! evaluation's ([`crate::eval::hazard_run`]): the plan's hand-over (place) point moved by one of
//! [`crate::eval::hazard_run::REACH_OFFSETS_M`] (on it, 0.30 m and 0.60 m short of it toward the
//! person). [`Layout::Coexist`] puts the target beside the plan's swept volume instead, at each of
//! [`layout::COEXIST_CLEARANCES_M`] (0.3, 0.45, 0.6 m) from it ([`layout`]). Each placement is
//! replayed once per robot phase offset
//! ([`CellSettings::phases`], fractions of the plan's period: the robot starts that far into its
//! cycle). Before the clip the person stands still at its first pose for `pad_s` (the
//! predictor's warm-up); scores count the clip only. With [`CellSettings::sudden_reach`] the
//! clip gets a sudden reach ([`crate::synth::surprise`]) at a seeded random frame, aimed at where the
//! unobstructed robot would be (the same motion for every pipeline).
//!
//! # Pipelines ([`PipelineKind`])
//! Each a fresh copy of the sidecar's own [`crate::pipeline::Pipeline`] (one person slot, the
//! model's own spreads — no calibration on the replayed person; the compute budget is switched
//! off, since wall time has no place in a simulation):
//! * `iso`: ISO/TS 15066 SSM with the ISO 13855 speeds exactly (`ssm.hand_launch_zone` off),
//!   the margin ramp with hold times, no forecast: the reference;
//! * `iso_continuous`: the continuous speed law ([`crate::speed_law`]) on the ISO rule with the
//!   hand-launch zone, no forecast;
//! * `reachable`: `iso_continuous` with the reachable rule's human term (`ssm.reachable`);
//! * `anticipate`: `iso_continuous` whose request the forecast's central path may lower;
//! * `predicted`: the predicted human term on the continuous law; `predicted_anticipate` with
//!   the anticipation too;
//! * `oracle`: as `predicted`, fed the recording's true future with the tracking noise as its
//!   only spread once the set's own forecast stage has warmed up (the headroom; [`stages::Oracle`]);
//! * `default`: the hazard settings `forewarn run` builds without a config file;
//! * `iso_contact`, `predicted_ssm` (on request): the ramp rules of earlier figures.
//!
//! The robot ([`crate::follower`]) applies each answer `T_r` after the frame's capture
//! ([`sim`]). With [`FollowerSettings::brake_scale`] above 1 it brakes worse than its robot file
//! declares; the pipelines' hazard engines still read the file (the sidecar is not told).
//!
//! # Models ([`Training`])
//! * Leave-one-out (default), as `forewarn eval`: per person and task, each cycle is replayed
//!   with a model fitted on the group's other cycles.
//! * Training recordings: models fitted on them, every replayed cycle runs with them. With
//!   [`ModelChoice::PerTask`] one model per task (all people of the task), and at run time the
//!   one whose phase match is best ([`stages::BestMatch`]); with [`ModelChoice::All`] one model
//!   on every training cycle.
//!
//! Fitting goes through [`fit_model`] (the library's fit), the one place that chooses it.
//!
//! Cost: the fits (one per fold, or per task), then per scenario and pipeline one pipeline step
//! per frame and one control cycle per 4 ms; allocates per scenario.

pub mod layout;
pub mod plot;
pub mod report;
pub mod sim;
pub mod stages;

use std::path::Path;
use std::time::Duration;

use rayon::prelude::*;
use serde::Serialize;

use crate::eval::data::{self, Cycle, Split};
use crate::eval::hazard_run;
use crate::fit::FitError;
use crate::follower::{FollowerError, FollowerSettings};
use crate::hazard::{HazardEngine, HazardSettings};
use crate::model::Model;
use crate::pipeline::{Pipeline, PipelineBuilder, PipelineError, PipelineSettings};
use crate::plan::{PickPlaceSettings, Plan, PlanError};
use crate::predict::{Predictor, PredictorSettings};
use crate::robot::{Capsule, MAX_JOINTS, MAX_LINKS, RobotModel};
use crate::skeleton::Pose;
use crate::ssm::HumanSpeedRule;
use crate::synth::surprise::{self, SuddenReach};

pub use layout::{Layout, Placement};
use report::CellReport;
use sim::{LoopSettings, Outcome, Scene, TraceRow};
use stages::{BestMatch, Oracle};

/// A decision policy of the closed loop. Every pipeline shares the robot, the follower and
/// every setting but its rule and its forecast input ([`PipelineKind::hazard`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PipelineKind {
    /// The ISO 13855 reference: ISO SSM at the current speed with the margin ramp and hold
    /// times, ISO 13855's speeds exactly, no forecast. Every ratio is against it.
    Iso,
    /// The ISO rule with the hand-launch zone, the ramp and the predicted-contact search (the
    /// sidecar's default before the continuous law).
    IsoContact,
    /// The continuous speed law on the ISO rule with the hand-launch zone; no forecast.
    IsoContinuous,
    /// `iso_continuous` with the reachable rule's human term (`ssm.reachable`: from the
    /// measured speed, at a bounded acceleration, never below 2 m/s); no forecast.
    Reachable,
    /// The continuous speed law on the `iso` reference's rule (ISO 13855's speeds exactly, no
    /// hand-launch zone): the law alone against the reference (the ablation).
    #[value(name = "continuous-13855")]
    Continuous13855,
    /// `iso_continuous` whose request the forecast's central path may lower (slow early).
    Anticipate,
    /// The predicted human term on the continuous law (the ISO rule when untrusted).
    Predicted,
    /// `predicted` with the anticipation.
    PredictedAnticipate,
    /// As `predicted`, fed the recording's true future with the tracking noise as its only spread: the headroom.
    Oracle,
    /// The predicted rule on the ramp, no predicted-contact search (before the continuous law).
    PredictedSsm,
    /// The sidecar's default: the hazard settings `forewarn run` builds with no config file.
    Default,
}

impl PipelineKind {
    /// The pipelines of the default report, in report order.
    pub const ALL: [PipelineKind; 8] = [
        PipelineKind::Iso,
        PipelineKind::IsoContinuous,
        PipelineKind::Reachable,
        PipelineKind::Anticipate,
        PipelineKind::Predicted,
        PipelineKind::PredictedAnticipate,
        PipelineKind::Oracle,
        PipelineKind::Default,
    ];

    /// Stable name (JSON key, file names).
    pub fn name(self) -> &'static str {
        match self {
            PipelineKind::Iso => "iso",
            PipelineKind::IsoContact => "iso_contact",
            PipelineKind::IsoContinuous => "iso_continuous",
            PipelineKind::Reachable => "reachable",
            PipelineKind::Continuous13855 => "continuous_13855",
            PipelineKind::Anticipate => "anticipate",
            PipelineKind::Predicted => "predicted",
            PipelineKind::PredictedAnticipate => "predicted_anticipate",
            PipelineKind::Oracle => "oracle",
            PipelineKind::PredictedSsm => "predicted_ssm",
            PipelineKind::Default => "default",
        }
    }

    /// The hazard settings of this policy on top of `base`: only the rule (human term, speed
    /// law, anticipation, predicted-contact search, hand-launch zone) differs between
    /// pipelines. `default` is the configuration `forewarn run` builds without a config file
    /// ([`default_hazard`]), whatever `base` says.
    pub fn hazard(self, base: &HazardSettings) -> HazardSettings {
        use crate::speed_law::SpeedLaw::{Continuous, Ramp};
        let mut h = base.clone();
        let (rule, law, anticipate, contact, zone) = match self {
            PipelineKind::Iso => (HumanSpeedRule::Iso, Ramp, false, false, false),
            PipelineKind::IsoContact => (HumanSpeedRule::Iso, Ramp, false, true, true),
            PipelineKind::IsoContinuous | PipelineKind::Reachable => (HumanSpeedRule::Iso, Continuous, false, false, true),
            PipelineKind::Continuous13855 => (HumanSpeedRule::Iso, Continuous, false, false, false),
            PipelineKind::Anticipate => (HumanSpeedRule::Iso, Continuous, true, false, true),
            PipelineKind::Predicted | PipelineKind::Oracle => (HumanSpeedRule::Predicted, Continuous, false, false, true),
            PipelineKind::PredictedAnticipate => (HumanSpeedRule::Predicted, Continuous, true, false, true),
            PipelineKind::PredictedSsm => (HumanSpeedRule::Predicted, Ramp, false, false, true),
            PipelineKind::Default => return default_hazard(),
        };
        h.ssm.human_speed = rule;
        h.speed_law = law;
        h.anticipate = anticipate;
        h.predicted_contact = contact;
        h.ssm.hand_launch_zone = zone;
        h.ssm.reachable = self == PipelineKind::Reachable;
        h
    }

    /// The pipeline whose rule `default` is: the first of the others whose hazard settings
    /// equal the default configuration's on `base`.
    pub fn default_rule(base: &HazardSettings) -> Option<PipelineKind> {
        let d = default_hazard();
        [
            PipelineKind::Iso,
            PipelineKind::IsoContact,
            PipelineKind::IsoContinuous,
            PipelineKind::Reachable,
            PipelineKind::Continuous13855,
            PipelineKind::Anticipate,
            PipelineKind::Predicted,
            PipelineKind::PredictedAnticipate,
            PipelineKind::PredictedSsm,
        ]
        .into_iter()
        .find(|k| k.hazard(base) == d)
    }
}

/// The hazard settings `forewarn run` uses without a config file: the default configuration
/// through the same validation ([`crate::config::RawConfig::validate`]).
pub fn default_hazard() -> HazardSettings {
    match crate::config::RawConfig::default().validate() {
        Ok(s) => s.hazard,
        // the default configuration is valid (a test); fall back to the library's defaults
        Err(_) => HazardSettings::default(),
    }
}

/// Settings of a cell run.
#[derive(Debug, Clone)]
pub struct CellSettings {
    /// Rate the cycles are resampled to (and the models fitted at), Hz.
    pub rate_hz: f64,
    /// Predictor window l, s.
    pub window_s: f64,
    /// Forecast horizon k, s (≤ l).
    pub horizon_s: f64,
    /// Still pose before each clip, s (the predictor's warm-up).
    pub pad_s: f64,
    /// m: one model every `stride` frames.
    pub stride: usize,
    /// CP rank R.
    pub rank: usize,
    /// Ridge λ.
    pub lambda: f64,
    /// ALS sweep guard.
    pub max_sweeps: usize,
    /// Where the person works: the placements come from `reach_offsets_m` (hand-over) or
    /// `clearances_m` (coexist).
    pub layout: Layout,
    /// Reach placements of [`Layout::Handover`]: offsets from the hand-over point, m.
    pub reach_offsets_m: Vec<[f64; 2]>,
    /// Reach placements of [`Layout::Coexist`]: distances of the hand's target from the plan's
    /// swept volume, m.
    pub clearances_m: Vec<f64>,
    /// Robot phase offsets, fractions of the plan's period.
    pub phases: Vec<f64>,
    /// Robot control period, s.
    pub control_dt_s: f64,
    /// Links slower than this do not count for contacts, m/s.
    pub moving_speed_mps: f64,
    /// Hazard settings every pipeline starts from (T_r is `ssm.reaction_time_s`).
    pub hazard: HazardSettings,
    /// Predictor settings.
    pub predictor: PredictorSettings,
    /// The robot's control loop.
    pub follower: FollowerSettings,
    /// The robot's plan.
    pub plan: PickPlaceSettings,
    /// Pipelines run, in report order.
    pub pipelines: Vec<PipelineKind>,
    /// A sudden reach in every clip.
    pub sudden_reach: Option<SuddenReach>,
    /// Seed of everything drawn (the sudden reach's onset).
    pub seed: u64,
    /// The robot description file as given on the command line (and, when it differs, what
    /// was read), for the traces' headers; `None`: not known.
    pub robot_file: Option<String>,
}

impl Default for CellSettings {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            window_s: 1.0,
            horizon_s: 1.0,
            pad_s: 1.0,
            stride: 2,
            rank: 13,
            lambda: 50.0,
            max_sweeps: 500,
            layout: Layout::Handover,
            reach_offsets_m: hazard_run::REACH_OFFSETS_M.to_vec(),
            clearances_m: layout::COEXIST_CLEARANCES_M.to_vec(),
            phases: vec![0.0, 0.25, 0.5, 0.75],
            control_dt_s: 0.004,
            moving_speed_mps: 0.001,
            hazard: HazardSettings::default(),
            predictor: PredictorSettings::default(),
            follower: FollowerSettings::default(),
            plan: PickPlaceSettings::default(),
            pipelines: PipelineKind::ALL.to_vec(),
            sudden_reach: None,
            seed: 1,
            robot_file: None,
        }
    }
}

impl CellSettings {
    /// l in frames.
    pub fn window(&self) -> usize {
        ((self.window_s * self.rate_hz).round() as usize).max(1)
    }
    /// k in frames (≤ l).
    pub fn k(&self) -> usize {
        ((self.horizon_s * self.rate_hz).round() as usize).clamp(1, self.window())
    }
    /// Pad in frames.
    pub fn pad(&self) -> usize {
        (self.pad_s * self.rate_hz).round() as usize
    }
    /// The loop's timing.
    pub fn loop_settings(&self) -> LoopSettings {
        LoopSettings {
            control_dt_s: self.control_dt_s,
            reaction_time_s: self.hazard.ssm.reaction_time_s,
            follower: self.follower.clone(),
            moving_speed_mps: self.moving_speed_mps,
        }
    }
    /// The fit's settings.
    pub fn collection(&self) -> crate::eval::forewarn::CollectionSettings {
        crate::eval::forewarn::CollectionSettings {
            rate_hz: self.rate_hz,
            window: self.window(),
            horizon: self.k(),
            stride: self.stride.max(1),
            rank: self.rank,
            lambda: self.lambda,
            max_sweeps: self.max_sweeps,
        }
    }

    /// Checks every range.
    ///
    /// # Errors
    /// [`CellError::Settings`] naming the setting.
    pub fn validate(&self) -> Result<(), CellError> {
        let bad = |m: String| Err(CellError::Settings(m));
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return bad(format!("rate {} Hz: must be in (0, 1000]", self.rate_hz));
        }
        for (k, v) in [("window", self.window_s), ("horizon", self.horizon_s)] {
            if !(v.is_finite() && v > 0.0 && v <= 60.0) {
                return bad(format!("{k} {v} s: must be in (0, 60]"));
            }
        }
        if self.horizon_s > self.window_s + 1e-9 {
            return bad(format!("horizon {} s must not exceed the window {} s", self.horizon_s, self.window_s));
        }
        if !(self.pad_s.is_finite() && (0.0..=60.0).contains(&self.pad_s)) {
            return bad(format!("pad {} s: must be in [0, 60]", self.pad_s));
        }
        if self.rank == 0 || !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return bad(format!("rank {} and lambda {}: need rank >= 1 and lambda >= 0", self.rank, self.lambda));
        }
        if self.reach_offsets_m.is_empty() || self.reach_offsets_m.iter().flatten().any(|v| !v.is_finite()) {
            return bad("reach offsets: need at least one finite offset".into());
        }
        if self.clearances_m.is_empty() || self.clearances_m.iter().any(|c| !(c.is_finite() && *c >= 0.0)) {
            return bad(format!("coexist clearances {:?}: need at least one, each finite and >= 0 m", self.clearances_m));
        }
        if self.phases.is_empty() || self.phases.iter().any(|p| !(p.is_finite() && (0.0..1.0).contains(p))) {
            return bad(format!("phases {:?}: need at least one, each in [0, 1)", self.phases));
        }
        if !(self.control_dt_s.is_finite() && self.control_dt_s > 0.0 && self.control_dt_s <= 0.1) {
            return bad(format!("control period {} s: must be in (0, 0.1]", self.control_dt_s));
        }
        if !(self.moving_speed_mps.is_finite() && self.moving_speed_mps >= 0.0) {
            return bad(format!("moving speed {} m/s: must be >= 0", self.moving_speed_mps));
        }
        if self.pipelines.is_empty() {
            return bad("no pipelines".into());
        }
        self.hazard.validate().map_err(|e| CellError::Settings(e.to_string()))?;
        self.follower.validate()?;
        if let Some(s) = &self.sudden_reach {
            s.validate().map_err(|e| CellError::Settings(e.to_string()))?;
        }
        Ok(())
    }
}

/// How a replayed person's models are obtained.
#[derive(Debug, Clone)]
pub enum Training {
    /// Per person and task, a model on the group's other cycles.
    LeaveOneOut,
    /// Models fitted on these cycles; every replayed cycle runs with them.
    Recordings {
        /// Training cycles.
        cycles: Vec<Cycle>,
        /// One model per task or one on all.
        choice: ModelChoice,
    },
}

/// With several training tasks: which model a replayed person gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ModelChoice {
    /// One model per task; at run time the best phase match.
    PerTask,
    /// One model on every training cycle.
    All,
}

/// What can go wrong setting up or running the cell.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CellError {
    /// A setting or the input is unusable; the text says which.
    #[error("cell: {0}")]
    Settings(String),
    /// A model could not be fitted.
    #[error("fitting the model of {what}: {source}")]
    Fit {
        /// Which model.
        what: String,
        /// The fit's error.
        source: FitError,
    },
    /// The robot's plan could not be built.
    #[error("robot plan: {0}")]
    Plan(#[from] PlanError),
    /// A pipeline could not be built.
    #[error("pipeline: {0}")]
    Pipeline(#[from] PipelineError),
    /// The control loop's settings.
    #[error("{0}")]
    Loop(#[from] FollowerError),
    /// Writing a trace failed.
    #[error("writing {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
}

/// The models one replayed cycle runs with: one, or one per task (chosen at run time).
#[derive(Debug, Clone)]
pub struct ModelSet {
    /// What the models were fitted on.
    pub label: String,
    /// (task, model).
    pub models: Vec<(String, Model)>,
}

/// One scenario: a cycle, its placement and the robot's phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Index in [`Cell::scenarios`].
    pub index: usize,
    /// Index of the replayed cycle.
    pub cycle: usize,
    /// Index into [`Cell::sets`].
    pub model_set: usize,
    /// Index into [`Cell::placements`] (for the hand-over layout, into
    /// [`CellSettings::reach_offsets_m`]).
    pub offset: usize,
    /// Robot phase offset, fraction of the plan's period.
    pub phase: f64,
    /// Seed of this scenario's draws.
    pub seed: u64,
}

/// The cell ready to run: the models fitted and the scenarios laid out.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Settings.
    pub settings: CellSettings,
    /// The robot.
    pub robot: RobotModel,
    /// Its plan.
    pub plan: Plan,
    /// Where the replayed people's right hands reach to, one per placement (the layout's).
    pub placements: Vec<Placement>,
    /// Replayed cycles.
    pub cycles: Vec<Cycle>,
    /// Model sets.
    pub sets: Vec<ModelSet>,
    /// Scenarios, in run order.
    pub scenarios: Vec<Scenario>,
    /// Cycles not replayed and why.
    pub skipped: Vec<String>,
    /// How the models were obtained (for the report).
    pub training: String,
}

/// Fits a model on cycles: the library's fit ([`crate::eval::forewarn::fit_fold_model`], the
/// same as `forewarn fit` and `forewarn eval`), the one place the cell chooses it.
///
/// # Errors
/// The fit's own.
pub fn fit_model(cycles: &[&[Pose]], s: &CellSettings) -> Result<Model, FitError> {
    crate::eval::forewarn::fit_fold_model(cycles, &s.collection())
}

/// Scenario `index`'s seed: the first draw of stream `index` of the run's seed.
fn scenario_seed(seed: u64, index: usize) -> u64 {
    crate::rng::Rng::with_stream(seed, index as u64).next_u64()
}

fn cycle_label(c: &Cycle) -> String {
    format!("{}/{}/{}", c.person, c.task, c.name)
}

/// One scenario's result: the sudden reach's onset (if any) and one outcome per pipeline.
pub type ScenarioRun = (Option<usize>, Vec<Outcome>);

/// One scenario's input: the true frames (pad + clip), where the clip starts, the sudden
/// reach's onset (frame index, if any) and the robot's path time at frame 0.
#[derive(Debug, Clone)]
pub struct ScenarioFrames {
    /// True poses.
    pub frames: Vec<Pose>,
    /// First clip frame.
    pub clip_start: usize,
    /// Sudden-reach onset frame.
    pub onset: Option<usize>,
    /// Robot path time at frame 0, s.
    pub path_time0_s: f64,
}

impl Cell {
    /// Fits the models and lays out the scenarios.
    ///
    /// # Errors
    /// [`CellError`]: bad settings, no usable cycle, an unreachable plan, a failed fit of a
    /// training model (a failed leave-one-out fold only skips its cycle, with a warning).
    pub fn prepare(
        cycles: Vec<Cycle>,
        training: Training,
        robot: RobotModel,
        settings: CellSettings,
        progress: Option<&indicatif::ProgressBar>,
    ) -> Result<Cell, CellError> {
        settings.validate()?;
        if cycles.is_empty() {
            return Err(CellError::Settings("no cycles to replay".into()));
        }
        if let Some(c) = cycles.iter().find(|c| (c.rate_hz - settings.rate_hz).abs() > 1e-9 * settings.rate_hz) {
            return Err(CellError::Settings(format!(
                "cycle {} is at {} Hz, the cell runs at {} Hz",
                cycle_label(c),
                c.rate_hz,
                settings.rate_hz
            )));
        }
        let plan = crate::plan::pick_and_place(&robot, &settings.plan)?;
        let placements = layout::placements(
            settings.layout,
            &robot,
            &plan,
            &settings.plan,
            &settings.reach_offsets_m,
            &settings.clearances_m,
        )?;
        let min_frames = 2;
        let mut skipped = Vec::new();
        let mut sets: Vec<ModelSet> = Vec::new();
        // cycle index → model set index
        let mut set_of: Vec<Option<usize>> = vec![None; cycles.len()];
        let training_label;
        match &training {
            Training::LeaveOneOut => {
                training_label = "leave-one-out per person and task".to_string();
                let groups = data::group_cycles(&cycles);
                let mut folds = Vec::new();
                for g in &groups {
                    let f = data::folds(g, Split::LeaveOneOut);
                    if f.is_empty() {
                        for &c in &g.cycles {
                            skipped.push(format!("{}: the only cycle of its person and task", cycle_label(&cycles[c])));
                        }
                    }
                    folds.extend(f);
                }
                if let Some(p) = progress {
                    p.set_length(folds.len() as u64);
                }
                let fitted: Vec<(usize, Result<Model, FitError>)> = folds
                    .par_iter()
                    .map(|fold| {
                        let refs: Vec<&[Pose]> = fold.reference.iter().map(|&i| cycles[i].frames.as_slice()).collect();
                        let r = fit_model(&refs, &settings);
                        if let Some(p) = progress {
                            p.inc(1);
                        }
                        (fold.held_out[0], r)
                    })
                    .collect();
                for (c, r) in fitted {
                    match r {
                        Ok(m) => {
                            set_of[c] = Some(sets.len());
                            let cy = &cycles[c];
                            sets.push(ModelSet {
                                label: format!("{}/{} without {}", cy.person, cy.task, cy.name),
                                models: vec![(cy.task.clone(), m)],
                            });
                        }
                        Err(e) => {
                            tracing::warn!("{}: fold model not fitted: {e}", cycle_label(&cycles[c]));
                            skipped.push(format!("{}: fold model not fitted: {e}", cycle_label(&cycles[c])));
                        }
                    }
                }
            }
            Training::Recordings { cycles: train, choice } => {
                if train.is_empty() {
                    return Err(CellError::Settings("no training cycles".into()));
                }
                if let Some(c) = train.iter().find(|c| (c.rate_hz - settings.rate_hz).abs() > 1e-9 * settings.rate_hz) {
                    return Err(CellError::Settings(format!("training cycle {} is at {} Hz", cycle_label(c), c.rate_hz)));
                }
                let mut tasks: Vec<String> = train.iter().map(|c| c.task.clone()).collect();
                tasks.sort();
                tasks.dedup();
                let groups: Vec<(String, Vec<&[Pose]>)> = match choice {
                    ModelChoice::PerTask => tasks
                        .iter()
                        .map(|t| (t.clone(), train.iter().filter(|c| &c.task == t).map(|c| c.frames.as_slice()).collect()))
                        .collect(),
                    ModelChoice::All => vec![(tasks.join("+"), train.iter().map(|c| c.frames.as_slice()).collect())],
                };
                let mut people: Vec<&str> = train.iter().map(|c| c.person.as_str()).collect();
                people.sort();
                people.dedup();
                training_label = format!(
                    "trained on {} cycles of {} ({} people), {}",
                    train.len(),
                    tasks.join(", "),
                    people.len(),
                    match choice {
                        ModelChoice::PerTask => "one model per task, best phase match at run time",
                        ModelChoice::All => "one model on all",
                    }
                );
                if let Some(p) = progress {
                    p.set_length(groups.len() as u64);
                }
                let fitted: Vec<Result<(String, Model), CellError>> = groups
                    .par_iter()
                    .map(|(task, frames)| {
                        let r = fit_model(frames, &settings)
                            .map(|m| (task.clone(), m))
                            .map_err(|source| CellError::Fit { what: format!("task {task}"), source });
                        if let Some(p) = progress {
                            p.inc(1);
                        }
                        r
                    })
                    .collect();
                let models = fitted.into_iter().collect::<Result<Vec<_>, _>>()?;
                sets.push(ModelSet { label: training_label.clone(), models });
                let train_names: std::collections::BTreeSet<String> = train.iter().map(cycle_label).collect();
                let both = cycles.iter().filter(|c| train_names.contains(&cycle_label(c))).count();
                if both > 0 {
                    tracing::warn!("{both} of the {} replayed cycles are also trained on", cycles.len());
                }
                set_of.fill(Some(0));
            }
        }
        let mut scenarios = Vec::new();
        for (ci, c) in cycles.iter().enumerate() {
            let Some(set) = set_of[ci] else { continue };
            if c.frames.len() < min_frames {
                skipped.push(format!("{}: fewer than {min_frames} frames", cycle_label(c)));
                continue;
            }
            for offset in 0..placements.len() {
                for &phase in &settings.phases {
                    let index = scenarios.len();
                    scenarios.push(Scenario {
                        index,
                        cycle: ci,
                        model_set: set,
                        offset,
                        phase,
                        seed: scenario_seed(settings.seed, index),
                    });
                }
            }
        }
        if scenarios.is_empty() {
            return Err(CellError::Settings(format!(
                "no scenario to run ({} cycles skipped: {})",
                skipped.len(),
                skipped.join("; ")
            )));
        }
        Ok(Cell { settings, robot, plan, placements, cycles, sets, scenarios, skipped, training: training_label })
    }

    /// The reach targets (x, y) of the placements (hand-over layout: the plan's hand-over point
    /// moved by each offset).
    pub fn reach_targets(&self) -> Vec<[f64; 2]> {
        self.placements.iter().map(|p| [p.target_m[0], p.target_m[1]]).collect()
    }

    /// A scenario's frames (see the module doc).
    ///
    /// # Errors
    /// [`CellError::Loop`] for loop settings out of range.
    pub fn scenario_frames(&self, sc: &Scenario) -> Result<ScenarioFrames, CellError> {
        let s = &self.settings;
        let c = &self.cycles[sc.cycle];
        let target = self.reach_targets()[sc.offset];
        let placed = hazard_run::place_reach(&c.frames, target);
        let pad = s.pad();
        let mut frames = Vec::with_capacity(pad + placed.len());
        if let Some(first) = placed.first() {
            frames.extend(std::iter::repeat_n(*first, pad));
        }
        frames.extend_from_slice(&placed);
        let path_time0_s = sc.phase * self.plan.duration_s();
        let mut onset = None;
        if let Some(sr) = &s.sudden_reach {
            let o = pad + surprise::pick_onset(placed.len(), s.rate_hz, sc.seed, sr);
            let times =
                sim::unobstructed_path_times(&self.robot, &self.plan, path_time0_s, frames.len(), s.rate_hz, &s.loop_settings())?;
            let movable = surprise::movable_links(&self.robot);
            let robot = &self.robot;
            let plan = &self.plan;
            let links_at = |i: usize, out: &mut Vec<Capsule>| {
                out.clear();
                let mut q = [0.0; MAX_JOINTS];
                plan.config_at(times[i.min(times.len() - 1)], &mut q);
                let mut caps = [Capsule::default(); MAX_LINKS];
                robot.capsules_into(&q, &mut caps);
                out.extend_from_slice(&caps[..robot.n_links()]);
            };
            frames = surprise::sudden_reach(&frames, s.rate_hz, o, &movable, links_at, sr);
            onset = Some(o);
        }
        Ok(ScenarioFrames { frames, clip_start: pad, onset, path_time0_s })
    }

    /// Runs one scenario through one pipeline; with `trace`, one row per frame.
    ///
    /// # Errors
    /// [`CellError`] when a pipeline cannot be built from the settings.
    pub fn run_one(&self, sc: &Scenario, kind: PipelineKind, trace: bool) -> Result<(Outcome, Vec<TraceRow>), CellError> {
        let sf = self.scenario_frames(sc)?;
        self.run_frames(&sf, sc.model_set, kind, trace)
    }

    fn run_frames(
        &self,
        sf: &ScenarioFrames,
        set: usize,
        kind: PipelineKind,
        trace: bool,
    ) -> Result<(Outcome, Vec<TraceRow>), CellError> {
        let s = &self.settings;
        let hazard = kind.hazard(&s.hazard);
        let ps = PipelineSettings { max_people: 1, frame_budget: Duration::from_secs(3600), ..PipelineSettings::default() };
        let scene = Scene {
            frames: &sf.frames,
            clip_start: sf.clip_start,
            rate_hz: s.rate_hz,
            robot: &self.robot,
            plan: &self.plan,
            path_time0_s: sf.path_time0_s,
        };
        let ls = s.loop_settings();
        let set = &self.sets[set];
        let r = match kind {
            PipelineKind::Oracle => {
                // it warms up as the set's own forecast stage does (`stages::Oracle`)
                let engine = HazardEngine::new(self.robot.clone(), hazard).map_err(PipelineError::from)?;
                let warm = self.forecast_stage(set)?;
                let oracle = Oracle::new(sf.frames.clone(), s.rate_hz, s.k(), s.predictor.tracking_sigma_m, warm);
                let mut p = Pipeline::from_pairs(ps, vec![(oracle, engine)]);
                sim::simulate(&mut p, &scene, &ls, trace)?
            }
            _ if set.models.len() == 1 => {
                let mut p = PipelineBuilder::new(&set.models[0].1)
                    .pipeline_settings(ps)
                    .predictor_settings(s.predictor.clone())
                    .hazard_settings(hazard)
                    .robot(self.robot.clone())
                    .build()?;
                sim::simulate(&mut p, &scene, &ls, trace)?
            }
            _ => {
                let engine = HazardEngine::new(self.robot.clone(), hazard).map_err(PipelineError::from)?;
                let stage = self.forecast_stage(set)?;
                let mut p = Pipeline::from_pairs(ps, vec![(stage, engine)]);
                sim::simulate(&mut p, &scene, &ls, trace)?
            }
        };
        Ok(r)
    }

    /// The forecast stage of a model set with several models: one predictor per model, the
    /// best phase match at run time ([`BestMatch`]; with one model it is that model's predictor).
    fn forecast_stage(&self, set: &ModelSet) -> Result<BestMatch, CellError> {
        let preds = set
            .models
            .iter()
            .map(|(_, m)| Predictor::new(m, &self.settings.predictor))
            .collect::<Result<Vec<_>, _>>()
            .map_err(PipelineError::from)?;
        BestMatch::new(preds).ok_or_else(|| CellError::Settings("a model set without models".into()))
    }

    /// Runs every scenario through every pipeline (in parallel); with `trace_dir`, one CSV per
    /// scenario and pipeline there ([`report::write_trace`]).
    ///
    /// # Errors
    /// The first [`CellError`] of any run.
    pub fn run(&self, progress: Option<&indicatif::ProgressBar>, trace_dir: Option<&Path>) -> Result<CellReport, CellError> {
        if let Some(d) = trace_dir {
            std::fs::create_dir_all(d).map_err(|source| CellError::Io { path: d.display().to_string(), source })?;
        }
        if let Some(p) = progress {
            p.set_length(self.scenarios.len() as u64);
            p.set_position(0);
        }
        let runs: Vec<Result<ScenarioRun, CellError>> = self
            .scenarios
            .par_iter()
            .map(|sc| {
                let sf = self.scenario_frames(sc)?;
                let mut v = Vec::with_capacity(self.settings.pipelines.len());
                for &kind in &self.settings.pipelines {
                    let (o, rows) = self.run_frames(&sf, sc.model_set, kind, trace_dir.is_some())?;
                    if let Some(d) = trace_dir {
                        report::write_trace(d, self, sc, &sf, kind, &rows)?;
                    }
                    v.push(o);
                }
                if let Some(p) = progress {
                    p.inc(1);
                }
                Ok((sf.onset, v))
            })
            .collect();
        let runs = runs.into_iter().collect::<Result<Vec<_>, _>>()?;
        Ok(report::summarize(self, &runs))
    }
}
