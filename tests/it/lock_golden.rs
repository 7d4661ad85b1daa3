//! Golden tests against Lock's R package `MultiwayRegression` (`rrr`, `ctprod`, `rrrBayes`).
//!
//! The cases are discovered from `summary.csv` in `$FOREWARN_LOCK_REFS` (default
//! `../shared/refs/lock`); nothing about case A is hard-coded. For every case:
//! * from R's recorded start (`init_<case>.csv`), both ALS paths reproduce R's trajectory: the same
//!   number of trace steps, the objective per step within 1e-9 relative, B, fitted and pred within
//!   1e-8 absolute;
//! * from seeded random starts the objective is ≥ `ridge_lower_bound` and within 1 % of the best
//!   of `multistart.csv`, with test MSE within 3 %;
//! * `rrrBayes` posterior-predictive summaries match `bayes_<case>_seed*.csv` within the README's
//!   statistical tolerances.

use crate::common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use faer::Mat;
use forewarn::fit::bayes::{BayesSettings, rrr_bayes, summarize_draws};
use forewarn::fit::rrr::{Factors, Problem, RrrInit, RrrPath, RrrSettings, ctprod, fit_rrr};

fn refs_dir() -> PathBuf {
    match std::env::var_os("FOREWARN_LOCK_REFS") {
        Some(p) => PathBuf::from(p),
        None => common::shared_dir().join("refs").join("lock"),
    }
}

/// A CSV as header + rows of strings.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines.next().expect("header").split(',').map(|s| s.trim().to_string()).collect();
        let rows = lines.map(|l| l.split(',').map(|s| s.trim().to_string()).collect()).collect();
        Csv { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))
    }
    fn f(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)].parse().unwrap_or_else(|e| panic!("{name}: {e}"))
    }
}

/// A long-format array: index columns (1-based) then `value`, into a column-major Vec.
fn read_array(path: &Path, value_col: &str) -> (Vec<f64>, Vec<usize>) {
    let csv = Csv::read(path);
    let vcol = csv.col(value_col);
    let idx_cols: Vec<usize> =
        (0..csv.header.len()).filter(|&c| !["value", "mean", "sd", "q025", "q975"].contains(&csv.header[c].as_str())).collect();
    let idx: Vec<Vec<usize>> =
        csv.rows.iter().map(|r| idx_cols.iter().map(|&c| r[c].parse::<usize>().unwrap() - 1).collect()).collect();
    let dims: Vec<usize> = (0..idx_cols.len()).map(|k| idx.iter().map(|i| i[k]).max().unwrap() + 1).collect();
    let mut out = vec![f64::NAN; dims.iter().product()];
    for (row, ix) in csv.rows.iter().zip(&idx) {
        let mut lin = 0;
        let mut stride = 1;
        for (k, &i) in ix.iter().enumerate() {
            lin += i * stride;
            stride *= dims[k];
        }
        out[lin] = row[vcol].parse().unwrap();
    }
    assert!(out.iter().all(|v| v.is_finite()), "{}: holes in the array", path.display());
    (out, dims)
}

/// Factors from a `factor,i,r,value` file (U1.., V1..).
fn read_factors(path: &Path, l: usize, m: usize) -> Factors {
    let csv = Csv::read(path);
    let mut entries: HashMap<String, Vec<(usize, usize, f64)>> = HashMap::new();
    for r in &csv.rows {
        entries.entry(r[0].clone()).or_default().push((
            r[1].parse::<usize>().unwrap() - 1,
            r[2].parse::<usize>().unwrap() - 1,
            r[3].parse().unwrap(),
        ));
    }
    let build = |name: String| {
        let e = &entries[&name];
        let rows = e.iter().map(|x| x.0).max().unwrap() + 1;
        let cols = e.iter().map(|x| x.1).max().unwrap() + 1;
        let mut mat = Mat::<f64>::zeros(rows, cols);
        for &(i, j, v) in e {
            mat[(i, j)] = v;
        }
        mat
    };
    Factors { u: (1..=l).map(|k| build(format!("U{k}"))).collect(), v: (1..=m).map(|k| build(format!("V{k}"))).collect() }
}

struct Data {
    n: usize,
    p_dims: Vec<usize>,
    q_dims: Vec<usize>,
    x: Vec<f64>,
    y: Vec<f64>,
    xnew: Vec<f64>,
    ynew: Vec<f64>,
    n_new: usize,
}

fn load_data(dir: &Path) -> Data {
    let (x, xd) = read_array(&dir.join("X.csv"), "value");
    let (y, yd) = read_array(&dir.join("Y.csv"), "value");
    let (xnew, xnd) = read_array(&dir.join("Xnew.csv"), "value");
    let (ynew, _) = read_array(&dir.join("Ynew.csv"), "value");
    assert_eq!(xd[0], yd[0]);
    Data { n: xd[0], p_dims: xd[1..].to_vec(), q_dims: yd[1..].to_vec(), x, y, n_new: xnd[0], xnew, ynew }
}

struct Case {
    name: String,
    rank: usize,
    lambda: f64,
    sweeps: usize,
    ridge_lower_bound: f64,
}

fn cases(dir: &Path) -> Vec<Case> {
    let s = Csv::read(&dir.join("summary.csv"));
    let out: Vec<Case> = (0..s.rows.len())
        .map(|i| Case {
            name: s.rows[i][s.col("case")].clone(),
            rank: s.f(i, "R") as usize,
            lambda: s.f(i, "lambda"),
            sweeps: s.f(i, "sweeps") as usize,
            ridge_lower_bound: s.f(i, "ridge_lower_bound"),
        })
        .collect();
    assert!(!out.is_empty(), "summary.csv lists no cases");
    out
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn bdims(d: &Data) -> Vec<usize> {
    d.p_dims.iter().chain(&d.q_dims).copied().collect()
}

#[test]
fn exact_trajectory_from_r_start_for_every_case_and_both_paths() {
    let dir = refs_dir();
    let d = load_data(&dir);
    let pr = Problem::new(d.n, &d.p_dims, &d.q_dims, &d.x, &d.y).unwrap();
    let p: usize = d.p_dims.iter().product();
    for c in cases(&dir) {
        let init = read_factors(&dir.join(format!("init_{}.csv", c.name)), d.p_dims.len(), d.q_dims.len());
        let trace = Csv::read(&dir.join(format!("trace_{}.csv", c.name)));
        let (b_ref, _) = read_array(&dir.join(format!("B_{}.csv", c.name)), "value");
        let (fit_ref, _) = read_array(&dir.join(format!("fitted_{}.csv", c.name)), "value");
        let (pred_ref, _) = read_array(&dir.join(format!("pred_{}.csv", c.name)), "value");
        for path in [RrrPath::Fast, RrrPath::Naive] {
            let s = RrrSettings { rank: c.rank, lambda: c.lambda, path, ..Default::default() };
            let fit = fit_rrr(&pr, &s, RrrInit::Factors(init.clone())).unwrap();
            let what = format!("case {} path {path:?}", c.name);
            assert_eq!(fit.objective.len(), trace.rows.len(), "{what}: trace steps");
            assert_eq!(fit.sweeps, c.sweeps, "{what}: sweeps");
            assert!(fit.converged, "{what}");
            let mut worst_rel: f64 = 0.0;
            for (i, got) in fit.objective.iter().enumerate() {
                let want = trace.f(i, "objective");
                worst_rel = worst_rel.max((got - want).abs() / want.abs());
                assert!((got - want).abs() <= 1e-9 * want.abs(), "{what}: step {} objective {got} vs {want}", i + 1);
                let want_sse = trace.f(i, "sse");
                assert!((fit.sse[i] - want_sse).abs() <= 1e-9 * want_sse.abs(), "{what}: step {} sse", i + 1);
            }
            eprintln!(
                "{what}: {} steps, worst objective rel. diff {worst_rel:.2e}, max |ΔB| {:.2e}",
                fit.objective.len(),
                max_abs_diff(&fit.b, &b_ref)
            );
            // B in its full tensor order (P_1..P_L, Q_1..Q_M) is exactly Bmat column-major
            assert!(max_abs_diff(&fit.b, &b_ref) <= 1e-8, "{what}: B differs by {}", max_abs_diff(&fit.b, &b_ref));
            let mut xd = vec![d.n];
            xd.extend(&d.p_dims);
            let (fitted, fdims) = ctprod(&d.x, &xd, &fit.b, &bdims(&d), d.p_dims.len()).unwrap();
            assert_eq!(fdims[0], d.n);
            assert!(max_abs_diff(&fitted, &fit_ref) <= 1e-8, "{what}: fitted");
            let mut xnd = vec![d.n_new];
            xnd.extend(&d.p_dims);
            let (pred, _) = ctprod(&d.xnew, &xnd, &fit.b, &bdims(&d), d.p_dims.len()).unwrap();
            assert!(max_abs_diff(&pred, &pred_ref) <= 1e-8, "{what}: pred");
            assert_eq!(fit.b.len(), p * d.q_dims.iter().product::<usize>());
        }
    }
}

#[test]
fn random_starts_reach_the_r_optimum_band_for_every_case() {
    let dir = refs_dir();
    let d = load_data(&dir);
    let pr = Problem::new(d.n, &d.p_dims, &d.q_dims, &d.x, &d.y).unwrap();
    let ms = Csv::read(&dir.join("multistart.csv"));
    for c in cases(&dir) {
        let rows: Vec<usize> = (0..ms.rows.len()).filter(|&i| ms.rows[i][ms.col("case")] == c.name).collect();
        assert!(!rows.is_empty(), "multistart.csv has no rows for case {}", c.name);
        let best = rows.iter().map(|&i| ms.f(i, "objective")).fold(f64::INFINITY, f64::min);
        let mse_ref = rows.iter().map(|&i| ms.f(i, "test_mse")).sum::<f64>() / rows.len() as f64;
        let s = RrrSettings { rank: c.rank, lambda: c.lambda, ..Default::default() };
        for seed in 1..=3u64 {
            let fit = fit_rrr(&pr, &s, RrrInit::Seeded(seed)).unwrap();
            let obj = fit.final_objective();
            assert!(obj >= c.ridge_lower_bound, "case {} seed {seed}: {obj} below the ridge bound", c.name);
            assert!(obj <= best * 1.01, "case {} seed {seed}: {obj} not within 1 % of R's best {best}", c.name);
            let mut xnd = vec![d.n_new];
            xnd.extend(&d.p_dims);
            let (pred, _) = ctprod(&d.xnew, &xnd, &fit.b, &bdims(&d), d.p_dims.len()).unwrap();
            let mse = pred.iter().zip(&d.ynew).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / pred.len() as f64;
            assert!((mse - mse_ref).abs() <= 0.03 * mse_ref, "case {} seed {seed}: test MSE {mse} vs R {mse_ref}", c.name);
        }
    }
}

#[test]
fn posterior_predictive_matches_r_chains_statistically() {
    let dir = refs_dir();
    let d = load_data(&dir);
    let pr = Problem::new(d.n, &d.p_dims, &d.q_dims, &d.x, &d.y).unwrap();
    for c in cases(&dir) {
        let chains: Vec<PathBuf> =
            (1..=9).map(|s| dir.join(format!("bayes_{}_seed{s}.csv", c.name))).filter(|p| p.exists()).collect();
        if chains.is_empty() {
            continue; // this case has no posterior reference
        }
        let init = read_factors(&dir.join(format!("init_{}.csv", c.name)), d.p_dims.len(), d.q_dims.len());
        let s = RrrSettings { rank: c.rank, lambda: c.lambda, ..Default::default() };
        let fit = fit_rrr(&pr, &s, RrrInit::Factors(init)).unwrap();
        let (pred_ref, _) = read_array(&dir.join(format!("pred_{}.csv", c.name)), "value");
        let samples = 500;
        let bs = BayesSettings { rank: c.rank, lambda: c.lambda, samples, thin: 1, seed: 17 };
        let draws = rrr_bayes(&pr, fit.factors.clone(), &d.xnew, d.n_new, &bs).unwrap();
        let (mean, sd) = summarize_draws(&draws);
        let avg_sd = sd.iter().sum::<f64>() / sd.len() as f64;
        let dist_to_pred = mean.iter().zip(&pred_ref).map(|(a, b)| (a - b).abs()).sum::<f64>() / mean.len() as f64;
        for chain in &chains {
            let (rmean, _) = read_array(chain, "mean");
            let (rsd, _) = read_array(chain, "sd");
            let r_avg_sd = rsd.iter().sum::<f64>() / rsd.len() as f64;
            assert!((avg_sd - r_avg_sd).abs() <= 0.02 * r_avg_sd, "average sd {avg_sd} vs R {r_avg_sd}");
            let mut sd_off = 0;
            let mut worst_mean: f64 = 0.0;
            for i in 0..mean.len() {
                worst_mean = worst_mean.max((mean[i] - rmean[i]).abs() / (rsd[i] / (samples as f64).sqrt()));
                // README: |Δmean| ≲ 4·sd/√S for one chain against the truth; two independent
                // chains differ by √2 times that (R's own two chains differ by up to 5.2·sd/√S).
                let tol = 4.0 * rsd[i] / (samples as f64).sqrt() * std::f64::consts::SQRT_2;
                assert!((mean[i] - rmean[i]).abs() <= tol, "entry {i}: mean {} vs R {} (tol {tol})", mean[i], rmean[i]);
                if (sd[i] - rsd[i]).abs() > 0.15 * rsd[i] {
                    sd_off += 1;
                }
            }
            // ~15 % per entry is about 3.4 Monte-Carlo sd of an sd estimate from 500 draws
            // (two chains compared); allow 1 % of the entries beyond it (R's own chains: 3 of 1,800).
            eprintln!(
                "{}: avg sd {avg_sd:.4} (R {r_avg_sd:.4}), worst |Δmean| = {worst_mean:.2}·sd/√S, sd off >15 %: {sd_off}, mean–pred {dist_to_pred:.3}",
                chain.display()
            );
            assert!(sd_off <= mean.len() / 100, "{sd_off} entries with sd off by more than 15 %");
            let r_dist = rmean.iter().zip(&pred_ref).map(|(a, b)| (a - b).abs()).sum::<f64>() / rmean.len() as f64;
            assert!((dist_to_pred - r_dist).abs() <= 0.25 * r_dist, "mean distance to pred {dist_to_pred} vs R {r_dist}");
        }
    }
}
