//! Evaluation: the seed's error tables (SEE) on real recordings, next to baselines, with
//! uncertainty coverage and hazard-detection scores.
//!
//! Input → output: cycles grouped by person and task ([`data`]) and [`EvalSettings`] →
//! [`report::EvalReport`] (every number; written as JSON, Markdown and PNG figures by the
//! `eval` command). Called by `forewarn eval` and the integration tests.
//!
//! # What is computed
//! For every group (person × task) and every [`data::Fold`] of the chosen [`data::Split`], each
//! forecaster ([`Method`]) is built from the fold's reference cycles and run causally over each
//! held-out cycle ([`metrics`]): SEE per predicted frame at every horizon; the per-step joint
//! residuals; for forecasters with an uncertainty model, the share of true joint positions inside
//! their z·σ ball (z = 1, 2, 3) next to the nominal chi(3) share ([`stats::chi3_cdf`]).
//! Summaries (min, quartiles, median, mean, max) per cycle, per person and overall.
//!
//! Cost: dominated by fitting a model collection per fold (fit) and the per-frame phase match;
//! the rest is O(frames · K · 10). Folds run in parallel (rayon), with a progress bar.

pub mod agreement;
pub mod data;
pub mod forecasters;
pub mod forewarn;
pub mod hazard_run;
pub mod hazard_score;
pub mod metrics;
pub mod plot;
pub mod report;
pub mod stats;

use rayon::prelude::*;
use serde::Serialize;

use data::{Cycle, Fold, Split};
use forecasters::{ConstantVelocity, Forecaster, PhaseReplay, ReplayMode, ZeroVelocity};
use metrics::{Calibration, CoverageCount, Residuals};
use stats::Summary;

/// A forecaster to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Hold the last pose.
    ZeroVelocity,
    /// Constant velocity.
    ConstantVelocity,
    /// Damped constant velocity.
    DampedVelocity,
    /// Phase-matched replay of the reference, no regression.
    PhaseReplay,
    /// Phase-matched replay of the reference's displacement (anchored at the current pose).
    PhaseReplayDisplacement,
    /// The displacement replay with a decaying velocity correction.
    PhaseReplayVelocity,
    /// The velocity-corrected displacement replay at the person's tempo.
    PhaseReplayTempo,
    /// The tempo replay with the reference's displacement turned into the person's heading.
    PhaseReplayHeading,
    /// forewarn as the sidecar runs it: the online [`crate::predict::Predictor`] with its
    /// defaults — the per-cycle replay ensemble ([`crate::ensemble`]) with the model's own
    /// calibrated spread.
    Forewarn,
    /// The online predictor with the seed's method (dense rrr collection, fast phase, hip
    /// anchoring, faithful back-transform).
    ForewarnRegression,
    /// forewarn with the exact (full subsequence DTW) phase matcher.
    ForewarnExact,
    /// forewarn with the normalised direction-cosine back-transform.
    ForewarnNormalized,
    /// The seed as published: exact DTW, faithful back-transform, hip anchoring.
    ForewarnSeed,
    /// The predictor's defaults with offset anchoring instead of hip anchoring (the default
    /// before 2026-12-14).
    ForewarnOffset,
}

impl Method {
    /// Stable name (JSON key).
    pub fn name(self) -> &'static str {
        match self {
            Method::ZeroVelocity => "zero_velocity",
            Method::ConstantVelocity => "constant_velocity",
            Method::DampedVelocity => "damped_velocity",
            Method::PhaseReplay => "phase_replay",
            Method::PhaseReplayDisplacement => "phase_replay_displacement",
            Method::PhaseReplayVelocity => "phase_replay_velocity",
            Method::PhaseReplayTempo => "phase_replay_tempo",
            Method::PhaseReplayHeading => "phase_replay_heading",
            Method::Forewarn => "forewarn",
            Method::ForewarnRegression => "forewarn_regression",
            Method::ForewarnExact => "forewarn_exact_phase",
            Method::ForewarnNormalized => "forewarn_normalized",
            Method::ForewarnSeed => "forewarn_seed",
            Method::ForewarnOffset => "forewarn_offset",
        }
    }
}

/// Settings of an evaluation run.
#[derive(Debug, Clone, Serialize)]
pub struct EvalSettings {
    /// Rate the cycles are resampled to, Hz.
    pub rate_hz: f64,
    /// Horizons scored, s.
    pub horizons_s: Vec<f64>,
    /// Predictor window l, s.
    pub window_s: f64,
    /// Frames of the first pose fed before each held-out cycle, s (see [`metrics`]).
    pub pad_s: f64,
    /// Split.
    pub split: Split,
    /// Constant-velocity finite-difference lag, frames.
    pub cv_lag: usize,
    /// Damped velocity time constant, s.
    pub damped_tau_s: f64,
    /// Methods run.
    pub methods: Vec<Method>,
    /// m: one model every `stride` frames.
    pub stride: usize,
    /// CP rank R.
    pub rank: usize,
    /// Ridge λ.
    pub lambda: f64,
    /// ALS sweep guard per model.
    pub max_sweeps: usize,
    /// z at which spreads are calibrated.
    pub calibration_z: f64,
    /// Share of calibration residuals inside z·σ after calibration.
    pub calibration_target: f64,
}

impl Default for EvalSettings {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            horizons_s: vec![0.5, 1.0],
            window_s: 1.0,
            pad_s: 1.0,
            split: Split::LeaveOneOut,
            cv_lag: 1,
            damped_tau_s: 0.4,
            methods: vec![
                Method::ZeroVelocity,
                Method::ConstantVelocity,
                Method::DampedVelocity,
                Method::PhaseReplay,
                Method::PhaseReplayDisplacement,
                Method::PhaseReplayVelocity,
                Method::PhaseReplayTempo,
                Method::Forewarn,
                Method::ForewarnRegression,
                Method::ForewarnExact,
                Method::ForewarnNormalized,
                Method::ForewarnSeed,
                Method::ForewarnOffset,
            ],
            stride: 2,
            rank: 13,
            lambda: 50.0,
            max_sweeps: 500,
            calibration_z: 3.0,
            calibration_target: 0.995,
        }
    }
}

impl EvalSettings {
    /// Horizon steps (frames) per requested horizon, at least 1.
    pub fn horizon_steps(&self) -> Vec<usize> {
        self.horizons_s.iter().map(|h| ((h * self.rate_hz).round() as usize).max(1)).collect()
    }
    /// K: the largest horizon in frames.
    pub fn k(&self) -> usize {
        self.horizon_steps().into_iter().max().unwrap_or(1)
    }
    /// l in frames.
    pub fn window(&self) -> usize {
        ((self.window_s * self.rate_hz).round() as usize).max(1)
    }
    /// Pad in frames.
    pub fn pad(&self) -> usize {
        (self.pad_s * self.rate_hz).round() as usize
    }
    /// JSON key of horizon `h` seconds: `h0.5`, `h1.0`.
    pub fn horizon_key(h: f64) -> String {
        format!("h{h:.1}")
    }
}

/// The collection settings of a run (k = the largest horizon).
pub fn collection_settings(s: &EvalSettings) -> forewarn::CollectionSettings {
    forewarn::CollectionSettings {
        rate_hz: s.rate_hz,
        window: s.window(),
        horizon: s.k().min(s.window()),
        stride: s.stride,
        rank: s.rank,
        lambda: s.lambda,
        max_sweeps: s.max_sweeps,
    }
}

/// Builds every method's forecaster for one fold: the reference once, the model collection
/// once (only when a forewarn method is asked for). A method whose inputs are unusable is `None`.
pub fn build_fold(methods: &[Method], s: &EvalSettings, reference: &[&Cycle]) -> Vec<Option<Box<dyn Forecaster + Send>>> {
    let frames: Vec<&[crate::skeleton::Pose]> = reference.iter().map(|c| c.frames.as_slice()).collect();
    let r = forecasters::build_reference(&frames);
    let needs_model = methods.iter().any(|m| {
        matches!(
            m,
            Method::Forewarn
                | Method::ForewarnRegression
                | Method::ForewarnExact
                | Method::ForewarnNormalized
                | Method::ForewarnSeed
                | Method::ForewarnOffset
        )
    });
    let model = if needs_model {
        match forewarn::fit_fold_model(&frames, &collection_settings(s)) {
            Ok(m) => Some(m),
            Err(e) => {
                tracing::warn!("fold model not fitted ({} reference cycles): {e}", frames.len());
                None
            }
        }
    } else {
        None
    };
    methods
        .iter()
        .map(|&m| -> Option<Box<dyn Forecaster + Send>> {
            use crate::predict::{Anchor, BackTransform, PhaseMode, PredictorMethod, PredictorSettings};
            let tau = s.damped_tau_s * s.rate_hz;
            let tempo_lag = (0.3 * s.rate_hz).round() as usize;
            let replay =
                |mode| r.clone().map(|r| Box::new(PhaseReplay::with_mode(r, s.window(), mode)) as Box<dyn Forecaster + Send>);
            let pred = |ps: PredictorSettings| {
                model
                    .as_ref()
                    .and_then(|md| forewarn::PredictorForecaster::new(m.name(), md, &ps))
                    .map(|f| Box::new(f) as Box<dyn Forecaster + Send>)
            };
            let seed = PredictorSettings { method: PredictorMethod::Seed, ..Default::default() };
            match m {
                Method::ZeroVelocity => Some(Box::new(ZeroVelocity::new())),
                Method::ConstantVelocity => Some(Box::new(ConstantVelocity::new(s.cv_lag))),
                Method::DampedVelocity => Some(Box::new(ConstantVelocity::damped(s.cv_lag, s.damped_tau_s, s.rate_hz))),
                Method::PhaseReplay => replay(ReplayMode::Angles),
                Method::PhaseReplayDisplacement => replay(ReplayMode::Displacement),
                Method::PhaseReplayVelocity => replay(ReplayMode::DisplacementVelocity { tau }),
                Method::PhaseReplayTempo => replay(ReplayMode::Tempo { tau, lag: tempo_lag }),
                Method::PhaseReplayHeading => replay(ReplayMode::TempoHeading { tau, lag: tempo_lag }),
                Method::Forewarn => pred(PredictorSettings::default()),
                Method::ForewarnRegression => pred(seed.clone()),
                Method::ForewarnExact => pred(PredictorSettings { phase_mode: PhaseMode::Exact, ..seed.clone() }),
                Method::ForewarnNormalized => {
                    pred(PredictorSettings { back_transform: BackTransform::Normalized, ..seed.clone() })
                }
                Method::ForewarnOffset => pred(PredictorSettings { anchor: Anchor::Offset, ..seed.clone() }),
                Method::ForewarnSeed => pred(PredictorSettings {
                    phase_mode: PhaseMode::Exact,
                    anchor: Anchor::Hip,
                    back_transform: BackTransform::Faithful,
                    ..seed.clone()
                }),
            }
        })
        .collect()
}

/// One method's scores on one held-out cycle.
#[derive(Debug, Clone)]
pub struct HeldOut {
    /// Index of the cycle.
    pub cycle: usize,
    /// SEE per horizon, per scored frame.
    pub see: Vec<Vec<f64>>,
    /// Residuals per step.
    pub residuals: Residuals,
}

/// All held-out scores of one method.
#[derive(Debug, Clone)]
pub struct MethodRun {
    /// Method name.
    pub name: String,
    /// Per held-out cycle.
    pub cycles: Vec<HeldOut>,
}

/// Runs every forecaster produced by `build` on every fold; returns one [`MethodRun`] per
/// name `build` yields, in order. `build(fold)` returns the forecasters for that fold.
pub fn run_folds<B>(
    cycles: &[Cycle],
    folds: &[Fold],
    s: &EvalSettings,
    names: &[String],
    build: B,
    progress: Option<&indicatif::ProgressBar>,
) -> Vec<MethodRun>
where
    B: Fn(&Fold) -> Vec<Option<Box<dyn Forecaster + Send>>> + Sync,
{
    let steps = s.horizon_steps();
    let k = s.k();
    let pad = s.pad();
    let per_fold: Vec<Vec<Vec<HeldOut>>> = folds
        .par_iter()
        .map(|fold| {
            let mut fs = build(fold);
            let out = fs
                .iter_mut()
                .map(|f| match f {
                    Some(f) => fold
                        .held_out
                        .iter()
                        .map(|&c| {
                            let sc = metrics::score_cycle(f.as_mut(), &cycles[c].frames, pad, k, &steps);
                            HeldOut { cycle: c, see: sc.see, residuals: sc.residuals }
                        })
                        .collect(),
                    None => Vec::new(),
                })
                .collect();
            if let Some(p) = progress {
                p.inc(1);
            }
            out
        })
        .collect();
    names
        .iter()
        .enumerate()
        .map(|(mi, n)| MethodRun {
            name: n.clone(),
            cycles: per_fold.iter().flat_map(|f| f.get(mi).cloned().unwrap_or_default()).collect(),
        })
        .collect()
}

/// SEE summaries of one method at one horizon.
#[derive(Debug, Clone, Serialize)]
pub struct SeeSummary {
    /// Median SEE over all scored frames, m.
    pub see_median_m: f64,
    /// First quartile, m.
    pub see_q1_m: f64,
    /// Third quartile, m.
    pub see_q3_m: f64,
    /// Maximum, m.
    pub see_max_m: f64,
    /// Mean, m.
    pub see_mean_m: f64,
    /// Frames scored.
    pub frames: usize,
    /// Per cycle: name and summary.
    pub per_cycle: Vec<(String, Summary)>,
    /// Per person (all tasks): summary.
    pub per_person: Vec<(String, Summary)>,
    /// Per person and task: summary.
    pub per_group: Vec<(String, Summary)>,
    /// Per cycle medians (the boxplot input of seed Figs. 10–11), m.
    pub cycle_medians_m: Vec<f64>,
    /// Per cycle third quartiles, m.
    pub cycle_q3_m: Vec<f64>,
}

/// Summarises a method run at horizon index `hi`.
pub fn summarize_see(run: &MethodRun, cycles: &[Cycle], hi: usize) -> SeeSummary {
    let all: Vec<f64> = run.cycles.iter().flat_map(|c| c.see.get(hi).cloned().unwrap_or_default()).collect();
    let tot = stats::summarize(&all);
    let mut per_cycle = Vec::new();
    let mut persons: Vec<(String, Vec<f64>)> = Vec::new();
    let mut groups: Vec<(String, Vec<f64>)> = Vec::new();
    for c in &run.cycles {
        let v = c.see.get(hi).cloned().unwrap_or_default();
        let cy = &cycles[c.cycle];
        per_cycle.push((format!("{}/{}/{}", cy.person, cy.task, cy.name), stats::summarize(&v)));
        push_into(&mut persons, &cy.person, &v);
        push_into(&mut groups, &format!("{}/{}", cy.person, cy.task), &v);
    }
    let cycle_medians_m = per_cycle.iter().map(|(_, s)| s.median).filter(|x| x.is_finite()).collect();
    let cycle_q3_m = per_cycle.iter().map(|(_, s)| s.q3).filter(|x| x.is_finite()).collect();
    SeeSummary {
        see_median_m: tot.median,
        see_q1_m: tot.q1,
        see_q3_m: tot.q3,
        see_max_m: tot.max,
        see_mean_m: tot.mean,
        frames: tot.n,
        per_cycle,
        per_person: persons.into_iter().map(|(k, v)| (k, stats::summarize(&v))).collect(),
        per_group: groups.into_iter().map(|(k, v)| (k, stats::summarize(&v))).collect(),
        cycle_medians_m,
        cycle_q3_m,
    }
}

fn push_into(acc: &mut Vec<(String, Vec<f64>)>, key: &str, v: &[f64]) {
    match acc.iter_mut().find(|(k, _)| k == key) {
        Some((_, x)) => x.extend_from_slice(v),
        None => acc.push((key.to_string(), v.to_vec())),
    }
}

/// Coverage of one method: raw (its own spreads) and calibrated.
#[derive(Debug, Clone, Serialize)]
pub struct CoverageReport {
    /// Share inside z·σ, z = 1 (calibrated spreads).
    pub z1: f64,
    /// z = 2.
    pub z2: f64,
    /// z = 3.
    pub z3: f64,
    /// The nominal shares (chi(3) CDF at z = 1, 2, 3).
    pub nominal_chi3: [f64; 3],
    /// The 1-D nominal shares erf(z/√2), for reference.
    pub nominal_1d: [f64; 3],
    /// Shares with the uncalibrated spreads (NaN when the method has none).
    pub raw: [f64; 3],
    /// Joint positions counted.
    pub count: u64,
    /// How spreads were calibrated.
    pub calibration: String,
}

/// Leave-one-person-out calibration and coverage: the held-out cycles of person p are scored
/// with spreads calibrated on the residuals of every other person's held-out cycles (the same
/// method, no data of p). With a single person, on the other cycles of the same group.
pub fn coverage_lopo(run: &MethodRun, cycles: &[Cycle], s: &EvalSettings) -> (CoverageReport, Vec<(usize, Calibration)>) {
    let k = s.k();
    let mut cal_cov = CoverageCount::default();
    let mut raw_cov = CoverageCount::default();
    let mut cals = Vec::new();
    let persons: Vec<&str> = {
        let mut p: Vec<&str> = run.cycles.iter().map(|c| cycles[c.cycle].person.as_str()).collect();
        p.sort();
        p.dedup();
        p
    };
    for h in &run.cycles {
        let me = &cycles[h.cycle];
        let mut pool = Residuals::new(k);
        for o in &run.cycles {
            let oc = &cycles[o.cycle];
            let use_it = if persons.len() > 1 { oc.person != me.person } else { o.cycle != h.cycle && oc.task == me.task };
            if use_it {
                pool.extend(&o.residuals);
            }
        }
        let cal = Calibration::fit(&pool, s.calibration_z, s.calibration_target);
        cal_cov.merge(&metrics::coverage(&h.residuals, Some(&cal)));
        raw_cov.merge(&metrics::coverage(&h.residuals, None));
        cals.push((h.cycle, cal));
    }
    let sh = cal_cov.shares();
    let z = [1.0, 2.0, 3.0];
    (
        CoverageReport {
            z1: sh[0],
            z2: sh[1],
            z3: sh[2],
            nominal_chi3: z.map(stats::chi3_cdf),
            nominal_1d: z.map(stats::normal_two_sided),
            raw: raw_cov.shares(),
            count: cal_cov.total,
            calibration: format!(
                "leave-one-person-out: spreads scaled per step so that {:.1} % of the other persons' held-out residuals lie within {}σ",
                100.0 * s.calibration_target,
                s.calibration_z
            ),
        },
        cals,
    )
}
