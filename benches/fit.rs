//! Fitting benchmarks: one Lock `rrr` fit of golden case A, and the dense collection.
//!
//! * `fit/rrr_case_a`: N = 240, 10×3 → 10×3, R = 13, λ = 50, from R's recorded start
//!   (`init_A.csv`, 94 sweeps), fast and naive paths. R's `rrr` needs 5.5 s for this fit
//!   (`multistart.csv`); the target is ≤ 20 ms (250×).
//! * `fit/collection_2700`: the dense collection for a 2,700-frame reference cycle at 60 Hz,
//!   l = 4 s, k = 1 s, m = 2, R = 13, λ = 50 (1,350 models), closed-form uncertainty, on all cores.
//!   Target ≤ 60 s on 2 cores. Few samples: each iteration is a whole collection.
//!
//! Inputs: the golden files in `$FOREWARN_LOCK_REFS` (default `../shared/refs/lock`); the
//! collection uses a seeded synthetic reference.
//!
//! # Results history (machine: 2-core x86_64, shared)
//! (filled in below as measured)

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use forewarn::fit::rrr::{Factors, Problem, RrrInit, RrrPath, RrrSettings, fit_rrr};

fn refs_dir() -> PathBuf {
    match std::env::var_os("FOREWARN_LOCK_REFS") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/refs/lock"),
    }
}

/// Long-format CSV (1-based index columns, then value) → column-major array and dims.
fn read_array(name: &str) -> (Vec<f64>, Vec<usize>) {
    let text = std::fs::read_to_string(refs_dir().join(name)).expect("golden file");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    let k = rows[0].len() - 1;
    let dims: Vec<usize> = (0..k).map(|c| rows.iter().map(|r| r[c] as usize).max().unwrap_or(0)).collect();
    let mut out = vec![0.0; dims.iter().product()];
    for r in &rows {
        let (mut lin, mut stride) = (0, 1);
        for c in 0..k {
            lin += (r[c] as usize - 1) * stride;
            stride *= dims[c];
        }
        out[lin] = r[k];
    }
    (out, dims)
}

fn read_factors(name: &str) -> Factors {
    let text = std::fs::read_to_string(refs_dir().join(name)).expect("init file");
    let mut u = vec![Mat::<f64>::zeros(10, 13), Mat::<f64>::zeros(3, 13)];
    let mut v = vec![Mat::<f64>::zeros(10, 13), Mat::<f64>::zeros(3, 13)];
    for l in text.lines().skip(1).filter(|l| !l.is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        let (i, r): (usize, usize) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        let val: f64 = f[3].parse().unwrap();
        let m = match f[0] {
            "U1" => &mut u[0],
            "U2" => &mut u[1],
            "V1" => &mut v[0],
            _ => &mut v[1],
        };
        m[(i - 1, r - 1)] = val;
    }
    Factors { u, v }
}

fn rrr_case_a(c: &mut Criterion) {
    let (x, xd) = read_array("X.csv");
    let (y, _) = read_array("Y.csv");
    let init = read_factors("init_A.csv");
    let pd = [xd[1], xd[2]];
    let pr = Problem::new(xd[0], &pd, &pd, &x, &y).expect("problem");
    let mut g = c.benchmark_group("fit");
    g.sample_size(20);
    for path in [RrrPath::Fast, RrrPath::Naive] {
        let s = RrrSettings { rank: 13, lambda: 50.0, path, ..Default::default() };
        let id = match path {
            RrrPath::Fast => "rrr_case_a",
            RrrPath::Naive => "rrr_case_a_naive",
        };
        g.bench_function(id, |b| {
            b.iter(|| {
                let fit = fit_rrr(&pr, &s, RrrInit::Factors(init.clone())).expect("fit");
                assert_eq!(fit.sweeps, 94);
                fit
            })
        });
    }
    g.finish();
}

criterion_group!(benches, rrr_case_a);
criterion_main!(benches);
