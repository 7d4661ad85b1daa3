//! The whole evaluation as one call, and its report (JSON-serialisable, printable as a table).
//!
//! Input → output: cycles + [`EvalSettings`] + [`RunOptions`] → [`EvalReport`]. Called by the
//! `eval` command and the end-to-end test. Cost: see [`crate::eval`]; the sweeps repeat the
//! forewarn fit once per swept value.

use std::collections::BTreeMap;

use serde::Serialize;

use super::data::{self, Cycle};
use super::hazard_score::{BODY_RADIUS_M, HAZARD_TRUTH_DOC, HEAD_RADIUS_M, HazardScore};
use super::metrics::Calibration;
use super::stats::{self, Summary};
use super::{CoverageReport, EvalSettings, Method, MethodRun, SeeSummary};
use crate::robot::RobotModel;

/// Options beyond the per-method settings.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Method whose numbers lead the report (`h0.5.see_median_m`, coverage, hazard).
    pub primary: Method,
    /// Ranks for the R sweep (λ fixed), seed Fig. 10; empty = none.
    pub sweep_rank: Vec<usize>,
    /// λs for the λ sweep (R fixed), seed Fig. 11; empty = none.
    pub sweep_lambda: Vec<f64>,
    /// Method swept.
    pub sweep_method: Method,
    /// Robot for the hazard evaluation; `None` = skip it.
    pub robot: Option<RobotModel>,
    /// Show progress bars.
    pub progress: bool,
}

/// Per-horizon headline numbers.
#[derive(Debug, Clone, Serialize)]
pub struct HorizonReport {
    /// Horizon, s.
    pub horizon_s: f64,
    /// Primary method's median SEE, m.
    pub see_median_m: f64,
    /// First quartile, m.
    pub see_q1_m: f64,
    /// Third quartile, m.
    pub see_q3_m: f64,
    /// Maximum, m.
    pub see_max_m: f64,
    /// Frames scored.
    pub frames: usize,
    /// Every method's median/quartiles on the same frames.
    pub baselines: BTreeMap<String, SeeLite>,
    /// Primary per person.
    pub per_person: Vec<(String, Summary)>,
}

/// Median and quartiles.
#[derive(Debug, Clone, Serialize)]
pub struct SeeLite {
    /// Median SEE, m.
    pub see_median_m: f64,
    /// First quartile, m.
    pub see_q1_m: f64,
    /// Third quartile, m.
    pub see_q3_m: f64,
    /// Ratio of this median to the constant-velocity median.
    pub ratio_to_constant_velocity: f64,
}

/// Hazard scores of one pipeline.
#[derive(Debug, Clone, Serialize)]
pub struct HazardReport {
    /// Recall (frames).
    pub recall: f64,
    /// Precision (frames).
    pub precision: f64,
    /// F1.
    pub f1: f64,
    /// Median warning lead time over contact events, s.
    pub lead_time_s: f64,
    /// Raw counts.
    pub counts: HazardScore,
}

impl HazardReport {
    fn from(s: &HazardScore) -> Self {
        Self { recall: s.recall(), precision: s.precision(), f1: s.f1(), lead_time_s: s.lead_time_median_s(), counts: s.clone() }
    }
}

/// The hazard section.
#[derive(Debug, Clone, Serialize)]
pub struct HazardSection {
    /// Primary forecast pipeline: recall.
    pub recall: f64,
    /// Precision.
    pub precision: f64,
    /// F1.
    pub f1: f64,
    /// Median lead time, s.
    pub lead_time_s: f64,
    /// Per pipeline (`forecast`, `constant_velocity`, `ssm_only`).
    pub pipelines: BTreeMap<String, HazardReport>,
    /// Truth definition.
    pub truth: String,
    /// Body capsule radius, m.
    pub body_radius_m: f64,
    /// Head sphere radius, m.
    pub head_radius_m: f64,
    /// Scenarios (cycles × robot phases).
    pub scenarios: usize,
}

/// One swept value.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    /// The swept value (R or λ).
    pub value: f64,
    /// Per horizon key: per-cycle medians, m.
    pub cycle_medians_m: BTreeMap<String, Vec<f64>>,
    /// Per horizon key: per-cycle third quartiles, m.
    pub cycle_q3_m: BTreeMap<String, Vec<f64>>,
    /// Per horizon key: overall median, m.
    pub see_median_m: BTreeMap<String, f64>,
}

/// Back-transformation error per person (seed Tables 2–3).
#[derive(Debug, Clone, Serialize)]
pub struct BacktransformRow {
    /// Person.
    pub person: String,
    /// Hip anchored at the observed hip (the body's error), m.
    pub anchored: Summary,
    /// Hip rebuilt from the origin too (Eq. 4 with the origin as the hip's predecessor), m.
    pub from_origin: Summary,
}

/// Everything `eval` measured.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Settings.
    pub settings: EvalSettings,
    /// Primary method name.
    pub primary: String,
    /// Cycles loaded.
    pub cycles: usize,
    /// Person × task groups.
    pub groups: usize,
    /// Held-out cycles predicted.
    pub held_out: usize,
    /// Per horizon key `h0.5`, `h1.0`, …
    #[serde(flatten)]
    pub horizons: BTreeMap<String, HorizonReport>,
    /// Per method, per horizon key: median and quartiles (`baselines.<name>.h0.5.see_median_m`).
    pub baselines: BTreeMap<String, BTreeMap<String, SeeLite>>,
    /// Full SEE summaries per method and horizon.
    pub methods: BTreeMap<String, BTreeMap<String, SeeSummary>>,
    /// Primary coverage.
    pub coverage: CoverageReport,
    /// Coverage of every method (raw spreads where it has them, calibrated).
    pub coverage_by_method: BTreeMap<String, CoverageReport>,
    /// Hazard detection (absent when no robot was given).
    pub hazard: Option<HazardSection>,
    /// R sweep, λ fixed.
    pub sweep_rank: Vec<SweepPoint>,
    /// λ sweep, R fixed.
    pub sweep_lambda: Vec<SweepPoint>,
    /// Back-transformation error alone.
    pub backtransform: Vec<BacktransformRow>,
    /// Wall time, s.
    pub seconds: f64,
    /// Frames per method where the forewarn predictor raised a reason bit (warm-up etc.).
    pub notes: Vec<String>,
    /// Fast vs exact phase matching on the held-out cycles (`--phase-agreement`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phase_agreement: Option<super::agreement::PhaseAgreementReport>,
    /// Runs kept for figures (not serialised).
    #[serde(skip)]
    pub runs: Vec<MethodRun>,
    /// Calibrations of the primary per held-out cycle (not serialised).
    #[serde(skip)]
    pub primary_calibration: Vec<(usize, Calibration)>,
}

fn bar(n: usize, on: bool, msg: &str) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let b = indicatif::ProgressBar::new(n as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(msg.to_string());
    Some(b)
}

/// Runs the evaluation.
pub fn evaluate(cycles: &[Cycle], s: &EvalSettings, o: &RunOptions) -> EvalReport {
    let t0 = std::time::Instant::now();
    let groups = data::group_cycles(cycles);
    let folds: Vec<data::Fold> = data::split_folds(cycles, s.split);
    let mut methods = s.methods.clone();
    for m in [Method::ZeroVelocity, Method::ConstantVelocity, o.primary] {
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    let names: Vec<String> = methods.iter().map(|m| m.name().to_string()).collect();
    let pb = bar(folds.len(), o.progress, "folds");
    let runs = super::run_folds(
        cycles,
        &folds,
        s,
        &names,
        |f| {
            let refs: Vec<&Cycle> = f.reference.iter().map(|&i| &cycles[i]).collect();
            super::build_fold(&methods, s, &refs)
        },
        pb.as_ref(),
    );
    if let Some(b) = pb {
        b.finish_and_clear();
    }
    let held_out = folds.iter().map(|f| f.held_out.len()).sum();
    let hkeys: Vec<String> = s.horizons_s.iter().map(|h| EvalSettings::horizon_key(*h)).collect();
    let mut methods_map: BTreeMap<String, BTreeMap<String, SeeSummary>> = BTreeMap::new();
    for r in &runs {
        let mut per_h = BTreeMap::new();
        for (hi, key) in hkeys.iter().enumerate() {
            per_h.insert(key.clone(), super::summarize_see(r, cycles, hi));
        }
        methods_map.insert(r.name.clone(), per_h);
    }
    let cv_med = |key: &str| methods_map.get("constant_velocity").and_then(|m| m.get(key)).map_or(f64::NAN, |x| x.see_median_m);
    let mut baselines: BTreeMap<String, BTreeMap<String, SeeLite>> = BTreeMap::new();
    for (name, per_h) in &methods_map {
        let mut b = BTreeMap::new();
        for (key, sm) in per_h {
            b.insert(
                key.clone(),
                SeeLite {
                    see_median_m: sm.see_median_m,
                    see_q1_m: sm.see_q1_m,
                    see_q3_m: sm.see_q3_m,
                    ratio_to_constant_velocity: sm.see_median_m / cv_med(key),
                },
            );
        }
        baselines.insert(name.clone(), b);
    }
    let primary = o.primary.name().to_string();
    let mut horizons = BTreeMap::new();
    for (hi, key) in hkeys.iter().enumerate() {
        let p = &methods_map[&primary][key];
        let bl: BTreeMap<String, SeeLite> =
            baselines.iter().filter_map(|(n, b)| b.get(key).map(|x| (n.clone(), x.clone()))).collect();
        horizons.insert(
            key.clone(),
            HorizonReport {
                horizon_s: s.horizons_s[hi],
                see_median_m: p.see_median_m,
                see_q1_m: p.see_q1_m,
                see_q3_m: p.see_q3_m,
                see_max_m: p.see_max_m,
                frames: p.frames,
                baselines: bl,
                per_person: p.per_person.clone(),
            },
        );
    }
    // coverage
    let mut coverage_by_method = BTreeMap::new();
    let mut primary_cov = None;
    let mut primary_cal = Vec::new();
    let mut cv_cal = Vec::new();
    for r in &runs {
        let (c, cal) = super::coverage_lopo(r, cycles, s);
        if r.name == primary {
            primary_cov = Some(c.clone());
            primary_cal = cal;
        } else if r.name == "constant_velocity" {
            cv_cal = cal;
        }
        coverage_by_method.insert(r.name.clone(), c);
    }
    let coverage = primary_cov.unwrap_or_else(|| coverage_by_method.values().next().cloned().expect("at least one method"));
    // hazard
    let hazard = o.robot.as_ref().and_then(|robot| hazard_section(cycles, s, o, &folds, &methods, robot, &primary_cal, &cv_cal));
    // sweeps
    let sweep = |values: &[f64], set: &dyn Fn(&mut EvalSettings, f64)| -> Vec<SweepPoint> {
        let pb = bar(values.len() * folds.len(), o.progress, "sweep");
        let out = values
            .iter()
            .map(|&v| {
                let mut ss = s.clone();
                set(&mut ss, v);
                let m = [o.sweep_method];
                let names = vec![o.sweep_method.name().to_string()];
                let run = super::run_folds(
                    cycles,
                    &folds,
                    &ss,
                    &names,
                    |f| {
                        let refs: Vec<&Cycle> = f.reference.iter().map(|&i| &cycles[i]).collect();
                        super::build_fold(&m, &ss, &refs)
                    },
                    pb.as_ref(),
                );
                let mut p = SweepPoint {
                    value: v,
                    cycle_medians_m: BTreeMap::new(),
                    cycle_q3_m: BTreeMap::new(),
                    see_median_m: BTreeMap::new(),
                };
                for (hi, key) in hkeys.iter().enumerate() {
                    let sm = super::summarize_see(&run[0], cycles, hi);
                    p.cycle_medians_m.insert(key.clone(), sm.cycle_medians_m);
                    p.cycle_q3_m.insert(key.clone(), sm.cycle_q3_m);
                    p.see_median_m.insert(key.clone(), sm.see_median_m);
                }
                p
            })
            .collect();
        if let Some(b) = pb {
            b.finish_and_clear();
        }
        out
    };
    let rank_values: Vec<f64> = o.sweep_rank.iter().map(|r| *r as f64).collect();
    let sweep_rank = sweep(&rank_values, &|ss, v| ss.rank = v as usize);
    let sweep_lambda = sweep(&o.sweep_lambda, &|ss, v| ss.lambda = v);
    // back-transformation error
    let mut persons: Vec<&str> = cycles.iter().map(|c| c.person.as_str()).collect();
    persons.sort();
    persons.dedup();
    let backtransform = persons
        .iter()
        .map(|p| {
            let frames: Vec<crate::skeleton::Pose> =
                cycles.iter().filter(|c| c.person == *p).flat_map(|c| c.frames.iter().copied()).collect();
            let med = crate::skeleton::median_lengths(&frames);
            BacktransformRow {
                person: p.to_string(),
                anchored: stats::summarize(&super::metrics::backtransform_see(&frames, &med, true)),
                from_origin: stats::summarize(&super::metrics::backtransform_see(&frames, &med, false)),
            }
        })
        .collect();
    EvalReport {
        settings: s.clone(),
        primary,
        cycles: cycles.len(),
        groups: groups.len(),
        held_out,
        horizons,
        baselines,
        methods: methods_map,
        coverage,
        coverage_by_method,
        hazard,
        sweep_rank,
        sweep_lambda,
        backtransform,
        seconds: t0.elapsed().as_secs_f64(),
        notes: Vec::new(),
        phase_agreement: None,
        runs,
        primary_calibration: primary_cal,
    }
}

#[allow(clippy::too_many_arguments)]
fn hazard_section(
    cycles: &[Cycle],
    s: &EvalSettings,
    o: &RunOptions,
    folds: &[data::Fold],
    methods: &[Method],
    robot: &RobotModel,
    primary_cal: &[(usize, Calibration)],
    cv_cal: &[(usize, Calibration)],
) -> Option<HazardSection> {
    use super::hazard_run::{self, Pipeline};
    use rayon::prelude::*;
    let plan = match hazard_run::cell_plan(robot) {
        Ok(p) => p,
        Err(e) => {
            tracing::warn!("hazard evaluation skipped: {e}");
            return None;
        }
    };
    let k = s.k();
    let pad = s.pad();
    let hs = hazard_run::settings(s.calibration_z);
    let period = plan.duration_s();
    let pb = bar(folds.len(), o.progress, "hazard");
    let want = [o.primary, Method::ConstantVelocity];
    let per_fold: Vec<[HazardScore; 6]> = folds
        .par_iter()
        .map(|fold| {
            let refs: Vec<&Cycle> = fold.reference.iter().map(|&i| &cycles[i]).collect();
            let mut fs = super::build_fold(&want, s, &refs);
            let mut scores: [HazardScore; 6] = Default::default();
            let Ok(mut engine) = crate::hazard::HazardEngine::new(robot.clone(), hs.clone()) else {
                return scores;
            };
            for (&c, target) in fold.held_out.iter().flat_map(|c| hazard_run::reach_targets().into_iter().map(move |t| (c, t))) {
                let placed = hazard_run::place_reach(&cycles[c].frames, target);
                let cal_p = primary_cal.iter().find(|(i, _)| *i == c).map(|x| &x.1);
                let cal_c = cv_cal.iter().find(|(i, _)| *i == c).map(|x| &x.1);
                for ph in hazard_run::PHASES {
                    let t0 = ph * period;
                    let (contact, within) = hazard_run::truth(robot, &plan, &placed, s.rate_hz, t0, k);
                    for (pi, cal) in [cal_p, cal_c].into_iter().enumerate() {
                        if let (Some(Some(f)), Some(cal)) = (fs.get_mut(pi), cal) {
                            let flags = hazard_run::flags_for_cycle(
                                &mut engine,
                                &plan,
                                &placed,
                                pad,
                                k,
                                s.rate_hz,
                                t0,
                                Some((f.as_mut(), cal)),
                                Pipeline::Forecast,
                            );
                            let (a, b) = scores.split_at_mut(3);
                            hazard_run::score(&mut a[pi], &mut b[pi], &flags, &within, &contact, s.rate_hz);
                        }
                    }
                    let flags =
                        hazard_run::flags_for_cycle(&mut engine, &plan, &placed, pad, k, s.rate_hz, t0, None, Pipeline::SsmOnly);
                    let (a, b) = scores.split_at_mut(3);
                    hazard_run::score(&mut a[2], &mut b[2], &flags, &within, &contact, s.rate_hz);
                }
            }
            if let Some(p) = &pb {
                p.inc(1);
            }
            scores
        })
        .collect();
    if let Some(b) = pb {
        b.finish_and_clear();
    }
    let mut tot: [HazardScore; 6] = Default::default();
    for f in &per_fold {
        for i in 0..6 {
            tot[i].merge(&f[i]);
        }
    }
    let mut pipelines = BTreeMap::new();
    pipelines.insert("forecast".to_string(), HazardReport::from(&tot[0]));
    pipelines.insert("constant_velocity".to_string(), HazardReport::from(&tot[1]));
    pipelines.insert("ssm_only".to_string(), HazardReport::from(&tot[2]));
    pipelines.insert("forecast_stop".to_string(), HazardReport::from(&tot[3]));
    pipelines.insert("constant_velocity_stop".to_string(), HazardReport::from(&tot[4]));
    pipelines.insert("ssm_only_stop".to_string(), HazardReport::from(&tot[5]));
    let _ = methods;
    Some(HazardSection {
        recall: tot[0].recall(),
        precision: tot[0].precision(),
        f1: tot[0].f1(),
        lead_time_s: tot[0].lead_time_median_s(),
        pipelines,
        truth: HAZARD_TRUTH_DOC.to_string(),
        body_radius_m: BODY_RADIUS_M,
        head_radius_m: HEAD_RADIUS_M,
        scenarios: folds.iter().map(|f| f.held_out.len()).sum::<usize>()
            * hazard_run::PHASES.len()
            * hazard_run::REACH_OFFSETS_M.len(),
    })
}

impl EvalReport {
    /// The compact stdout table.
    pub fn table(&self) -> String {
        let mut t = String::new();
        let keys: Vec<&String> = self.horizons.keys().collect();
        t.push_str(&format!(
            "forewarn eval: {} cycles, {} groups, {} held out ({}), {:.0} Hz, l = {} s, primary = {}\n",
            self.cycles,
            self.groups,
            self.held_out,
            self.settings.split.name(),
            self.settings.rate_hz,
            self.settings.window_s,
            self.primary
        ));
        t.push_str(&format!("{:<28}", "median SEE [q1, q3] (m)"));
        for k in &keys {
            t.push_str(&format!("{:>26}", k));
        }
        t.push_str(&format!("{:>10}\n", "× CV"));
        for (name, per_h) in &self.baselines {
            t.push_str(&format!("{:<28}", name));
            for k in &keys {
                match per_h.get(*k) {
                    Some(x) => t.push_str(&format!("{:>10.3} [{:.3}, {:.3}]", x.see_median_m, x.see_q1_m, x.see_q3_m)),
                    None => t.push_str(&format!("{:>26}", "-")),
                }
            }
            let ratios: Vec<String> =
                keys.iter().filter_map(|k| per_h.get(*k)).map(|x| format!("{:.2}", x.ratio_to_constant_velocity)).collect();
            t.push_str(&format!("  {}\n", ratios.join("/")));
        }
        let c = &self.coverage;
        t.push_str(&format!(
            "coverage ({}): z1 {:.3} z2 {:.3} z3 {:.3}  (nominal chi3 {:.3} {:.3} {:.3})\n",
            self.primary, c.z1, c.z2, c.z3, c.nominal_chi3[0], c.nominal_chi3[1], c.nominal_chi3[2]
        ));
        if let Some(h) = &self.hazard {
            for (n, p) in &h.pipelines {
                t.push_str(&format!(
                    "hazard {:<18} recall {:.3} precision {:.3} F1 {:.3} lead {:.2} s ({} events)\n",
                    n, p.recall, p.precision, p.f1, p.lead_time_s, p.counts.events
                ));
            }
        }
        for b in &self.backtransform {
            t.push_str(&format!(
                "back-transform {:<6} median {:.3} m q3 {:.3} max {:.3} (hip from origin: median {:.3})\n",
                b.person, b.anchored.median, b.anchored.q3, b.anchored.max, b.from_origin.median
            ));
        }
        t.push_str(&format!("{:.1} s\n", self.seconds));
        t
    }
}
