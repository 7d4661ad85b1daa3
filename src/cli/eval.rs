//! `forewarn eval`: SEE tables (seed §5) against baselines, coverage of the uncertainty spheres,
//! hazard-detection scores, the seed's R and λ sweeps, the back-transformation error.
//!
//! Recordings (files or folders, searched recursively for `.amc`, `.bvh`, `.csv`) → cycles
//! grouped by person and task → [`forewarn::eval::report::evaluate`] → a table on stdout,
//! `--json FILE` with every number, `--report DIR` with Markdown and PNG figures.

use std::path::{Path, PathBuf};

use anyhow::Context;

use forewarn::eval::data::{self, Cycle, Split};
use forewarn::eval::report::{self, EvalReport, RunOptions};
use forewarn::eval::{EvalSettings, Method, metrics, plot};

/// Arguments of `forewarn eval`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Example (HDM05 clips, per person and task, each clip one cycle):\n  \
    forewarn eval ../shared/data/hdm05-grab-deposit --json eval.json --report eval-report")]
pub struct Args {
    /// Recordings: files or folders (searched recursively for .amc, .bvh, .csv). HDM05 file
    /// names give person and task; a CSV gives them in its header.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// How cycles split into reference and held-out, per person and task.
    #[arg(long, value_enum, default_value = "leave-one-out")]
    pub split: Split,
    /// Horizons to score, seconds.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1.0")]
    pub horizons: Vec<f64>,
    /// Rate the cycles are resampled to, Hz (HDM05 is 120 Hz; 30 Hz as the seed's data set 1).
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Predictor window l, seconds (the clips are 1.4–5.3 s long; the seed's l = 4 s is the
    /// default of `fit`, not here).
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// CP rank R of the forewarn collection.
    #[arg(long, default_value_t = 13)]
    pub rank: usize,
    /// Ridge penalty λ.
    #[arg(long, default_value_t = 50.0)]
    pub lambda: f64,
    /// One model every m frames.
    #[arg(long, default_value_t = 2)]
    pub stride: usize,
    /// R values to sweep with λ fixed (seed Fig. 10), e.g. 11,12,13,14,15.
    #[arg(long, value_delimiter = ',')]
    pub sweep_rank: Vec<usize>,
    /// λ values to sweep with R fixed (seed Fig. 11), e.g. 0.1,0.6,1,5,10,15,25,50,100.
    #[arg(long, value_delimiter = ',')]
    pub sweep_lambda: Vec<f64>,
    /// Method whose numbers lead the report (the sweeps always use the seed's method).
    #[arg(long, default_value = "forewarn")]
    pub primary: String,
    /// Only the baselines and the primary (skips the forewarn rrr variants unless primary).
    #[arg(long)]
    pub quick: bool,
    /// Robot description for the hazard evaluation.
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE)]
    pub robot: PathBuf,
    /// Skip the hazard evaluation.
    #[arg(long)]
    pub no_hazard: bool,
    /// ASF skeleton for AMC clips (default: found by subject name next to the clips).
    #[arg(long)]
    pub asf: Option<PathBuf>,
    /// Write every number as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a Markdown report with PNG figures into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Also stream every held-out cycle through the fast and the exact phase matcher and report
    /// how often they pick the same model within ±1 (one more fit per fold, one exact DTW per
    /// frame).
    #[arg(long)]
    pub phase_agreement: bool,
}

/// Every method the command knows, by name.
pub const ALL_METHODS: [Method; 14] = [
    Method::ZeroVelocity,
    Method::ConstantVelocity,
    Method::DampedVelocity,
    Method::PhaseReplay,
    Method::PhaseReplayDisplacement,
    Method::PhaseReplayVelocity,
    Method::PhaseReplayTempo,
    Method::PhaseReplayHeading,
    Method::Forewarn,
    Method::ForewarnRegression,
    Method::ForewarnExact,
    Method::ForewarnNormalized,
    Method::ForewarnSeed,
    Method::ForewarnOffset,
];

fn method_by_name(n: &str) -> anyhow::Result<Method> {
    ALL_METHODS.iter().copied().find(|m| m.name() == n).with_context(|| {
        format!("--primary {n:?}: unknown method; known: {}", ALL_METHODS.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "))
    })
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.rate > 0.0 && args.rate.is_finite(), "--rate must be > 0, got {}", args.rate);
    anyhow::ensure!(args.window > 0.0 && args.window.is_finite(), "--window must be > 0, got {}", args.window);
    anyhow::ensure!(
        !args.horizons.is_empty() && args.horizons.iter().all(|h| *h > 0.0 && h.is_finite()),
        "--horizons must be positive seconds, got {:?}",
        args.horizons
    );
    anyhow::ensure!(args.rank >= 1, "--rank must be ≥ 1");
    anyhow::ensure!(args.lambda >= 0.0 && args.lambda.is_finite(), "--lambda must be ≥ 0, got {}", args.lambda);
    let primary = method_by_name(&args.primary)?;
    let cycles = data::load_cycles(&args.recordings, args.asf.as_deref(), args.rate)?;
    tracing::info!(cycles = cycles.len(), "loaded");
    let mut s = EvalSettings {
        rate_hz: args.rate,
        horizons_s: args.horizons.clone(),
        window_s: args.window,
        pad_s: args.window,
        split: args.split,
        rank: args.rank,
        lambda: args.lambda,
        stride: args.stride.max(1),
        ..EvalSettings::default()
    };
    anyhow::ensure!(
        s.k() <= s.window(),
        "the largest horizon ({} frames) must not exceed the window ({} frames)",
        s.k(),
        s.window()
    );
    if args.quick {
        s.methods.retain(|m| !m.name().starts_with("forewarn") || *m == primary);
    }
    let robot = if args.no_hazard {
        None
    } else {
        Some(forewarn::robot::RobotModel::load(&args.robot).with_context(|| format!("robot {}", args.robot.display()))?)
    };
    let o = RunOptions {
        primary,
        sweep_rank: args.sweep_rank.clone(),
        sweep_lambda: args.sweep_lambda.clone(),
        sweep_method: Method::ForewarnSeed,
        robot,
        progress: !args.quiet,
    };
    let mut rep = report::evaluate(&cycles, &s, &o);
    if args.phase_agreement {
        rep.phase_agreement = Some(forewarn::eval::agreement::phase_agreement(&cycles, &s));
    }
    print!("{}", rep.table());
    if let Some(a) = &rep.phase_agreement {
        println!(
            "phase fast vs exact: {} frames of {} cycles, same model {:.1} %, within ±1 model {:.2} % ({:.2} % off the reference end), within {:.0} % of the exact optimum by its own criterion {:.2} %, mean phase gap {:.2} frames, max {}",
            a.frames,
            a.cycles,
            100.0 * a.same_model as f64 / a.frames.max(1) as f64,
            100.0 * a.fraction_within_one,
            100.0 * a.fraction_within_one_excluding_end,
            100.0 * forewarn::eval::agreement::NEAR_OPTIMAL_REGRET,
            100.0 * a.fraction_near_optimal,
            a.mean_phase_diff,
            a.max_phase_diff
        );
    }
    if let Some(j) = &args.json {
        let text = serde_json::to_string_pretty(&rep).context("serialising the report")?;
        std::fs::write(j, text).with_context(|| format!("writing {}", j.display()))?;
    }
    if let Some(dir) = &args.report {
        write_report(dir, &rep, &cycles, &s, &o)?;
    }
    Ok(())
}

fn cm(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x * 100.0).collect()
}

/// Markdown + PNG figures.
fn write_report(dir: &Path, rep: &EvalReport, cycles: &[Cycle], s: &EvalSettings, o: &RunOptions) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut md = String::new();
    md.push_str("# forewarn eval report\n\n");
    md.push_str(&format!(
        "{} cycles in {} person × task groups, {} held out ({} split), resampled to {} Hz, window l = {} s, \
         horizons {:?} s. Primary forecast: `{}`. Wall time {:.1} s.\n\n",
        rep.cycles,
        rep.groups,
        rep.held_out,
        s.split.name(),
        s.rate_hz,
        s.window_s,
        s.horizons_s,
        rep.primary,
        rep.seconds
    ));
    md.push_str("```text\n");
    md.push_str(&rep.table());
    md.push_str("```\n\n");
    let keys: Vec<String> = rep.horizons.keys().cloned().collect();
    // boxplots of per-cycle median SEE per method (seed Figs. 10–11 style)
    for key in &keys {
        let groups: Vec<(String, Vec<f64>)> =
            rep.methods.iter().filter_map(|(n, per_h)| per_h.get(key).map(|x| (short(n), cm(&x.cycle_medians_m)))).collect();
        let f = format!("methods_{key}.png");
        plot::boxplot(&dir.join(&f), &format!("per-cycle median SEE, {key}"), "SEE (cm)", &groups)
            .map_err(|e| anyhow::anyhow!("figure {f}: {e}"))?;
        md.push_str(&format!("## Per-cycle median SEE by method, {key}\n\n![]({f})\n\n"));
    }
    for (label, pts, fname, fig) in [
        ("R (λ fixed)", &rep.sweep_rank, "sweep_rank", "seed Fig. 10"),
        ("λ (R fixed)", &rep.sweep_lambda, "sweep_lambda", "seed Fig. 11"),
    ] {
        if pts.is_empty() {
            continue;
        }
        md.push_str(&format!("## Sweep of {label}, `{}` ({fig})\n\n", o.sweep_method.name()));
        md.push_str("| value | ");
        md.push_str(&keys.iter().map(|k| format!("median SEE {k} (m)")).collect::<Vec<_>>().join(" | "));
        md.push_str(" |\n|---|");
        md.push_str(&keys.iter().map(|_| "---|").collect::<String>());
        md.push('\n');
        for p in pts.iter() {
            md.push_str(&format!("| {} |", p.value));
            for k in &keys {
                md.push_str(&format!(" {:.3} |", p.see_median_m.get(k).copied().unwrap_or(f64::NAN)));
            }
            md.push('\n');
        }
        md.push('\n');
        for k in &keys {
            for (what, pick) in [("median", 0), ("q3", 1)] {
                let groups: Vec<(String, Vec<f64>)> = pts
                    .iter()
                    .map(|p| {
                        let v = if pick == 0 { p.cycle_medians_m.get(k) } else { p.cycle_q3_m.get(k) };
                        (format!("{}", p.value), cm(v.map(|x| x.as_slice()).unwrap_or(&[])))
                    })
                    .collect();
                let f = format!("{fname}_{what}_{k}.png");
                plot::boxplot(&dir.join(&f), &format!("per-cycle {what} SEE over {label}, {k}"), "SEE (cm)", &groups)
                    .map_err(|e| anyhow::anyhow!("figure {f}: {e}"))?;
                md.push_str(&format!("![]({f})\n\n"));
            }
        }
    }
    md.push_str("## Back-transformation error alone (seed Tables 2–3)\n\n");
    md.push_str(
        "Observed coordinates → angles with the observed lengths → back with each person's median lengths; SEE per frame, m.\n\n",
    );
    md.push_str(
        "| person | min | q1 | median | mean | q3 | max | median, hip from origin |\n|---|---|---|---|---|---|---|---|\n",
    );
    for b in &rep.backtransform {
        let a = &b.anchored;
        md.push_str(&format!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            b.person, a.min, a.q1, a.median, a.mean, a.q3, a.max, b.from_origin.median
        ));
    }
    md.push('\n');
    // coverage table
    md.push_str("## Coverage: share of true joint positions inside z·σ\n\n");
    md.push_str(&format!(
        "Nominal: chi(3) CDF {:.3} / {:.3} / {:.3} at z = 1 / 2 / 3. {}\n\n",
        rep.coverage.nominal_chi3[0], rep.coverage.nominal_chi3[1], rep.coverage.nominal_chi3[2], rep.coverage.calibration
    ));
    md.push_str("| method | z1 | z2 | z3 | raw z1 | raw z2 | raw z3 |\n|---|---|---|---|---|---|---|\n");
    for (n, c) in &rep.coverage_by_method {
        md.push_str(&format!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            n, c.z1, c.z2, c.z3, c.raw[0], c.raw[1], c.raw[2]
        ));
    }
    md.push('\n');
    if let Some(h) = &rep.hazard {
        md.push_str(&format!("## Hazard detection\n\nTruth: {}. {} scenarios.\n\n", h.truth, h.scenarios));
        md.push_str(
            "| pipeline | recall | precision | F1 | median lead (s) | events | warned |\n|---|---|---|---|---|---|---|\n",
        );
        for (n, p) in &h.pipelines {
            md.push_str(&format!(
                "| {} | {:.3} | {:.3} | {:.3} | {:.2} | {} | {} |\n",
                n, p.recall, p.precision, p.f1, p.lead_time_s, p.counts.events, p.counts.events_warned
            ));
        }
        md.push('\n');
    }
    // trajectory figure: the primary on the first held-out cycle, right-hand z at the first horizon
    if let Some(run) = rep.runs.iter().find(|r| r.name == rep.primary)
        && let Some(first) = run.cycles.first()
    {
        let c = &cycles[first.cycle];
        let groups = data::group_cycles(cycles);
        let fold = groups.iter().flat_map(|g| data::folds(g, s.split)).find(|f| f.held_out.contains(&first.cycle));
        let cal = rep.primary_calibration.iter().find(|(i, _)| *i == first.cycle).map(|x| x.1.clone());
        if let (Some(fold), Some(cal)) = (fold, cal) {
            let refs: Vec<&Cycle> = fold.reference.iter().map(|&i| &cycles[i]).collect();
            let mut fs = forewarn::eval::build_fold(&[o.primary], s, &refs);
            if let Some(Some(f)) = fs.get_mut(0) {
                let h = s.horizon_steps()[0];
                let j = forewarn::skeleton::Joint::RHand as usize;
                let mut t = Vec::new();
                let mut truth = Vec::new();
                let mut pred = Vec::new();
                let mut sig = Vec::new();
                let n = c.frames.len();
                metrics::drive(f.as_mut(), &c.frames, s.pad(), s.k(), |ti, out, sg| {
                    if ti + h < n {
                        t.push((ti + h) as f64 / s.rate_hz);
                        truth.push(c.frames[ti + h][j][2]);
                        pred.push(out[h - 1][j][2]);
                        sig.push(cal.apply(h - 1, sg.map(|x| &x[h - 1]))[j]);
                    }
                });
                let f = "trajectory.png";
                plot::trajectory(
                    &dir.join(f),
                    &format!("{} {}: right hand z, {} s ahead", c.person, c.name, s.horizons_s[0]),
                    "z (m)",
                    &t,
                    &truth,
                    &pred,
                    &sig,
                )
                .map_err(|e| anyhow::anyhow!("figure {f}: {e}"))?;
                md.push_str(&format!(
                    "## Predicted vs true trajectory (seed Figs. 6–7)\n\n`{}` on {} / {}: right-hand height {} s ahead \
                         (black: truth, orange: forecast, greys: ±1, 2, 3 σ calibrated).\n\n![]({f})\n\n",
                    rep.primary, c.person, c.name, s.horizons_s[0]
                ));
            }
        }
    }
    std::fs::write(dir.join("README.md"), md).with_context(|| format!("writing {}", dir.join("README.md").display()))?;
    Ok(())
}

fn short(n: &str) -> String {
    n.replace("phase_replay", "replay").replace("velocity", "vel").replace("forewarn", "fw")
}
