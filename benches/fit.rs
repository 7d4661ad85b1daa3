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
//! # Results history (machine: 2-core x86_64, shared; load average 10–17 from other builds,
//! so wall-clock medians overstate the cost: CPU time is quoted beside them)
//! * 2026-12-13 `fit/rrr_case_a` (fast path): criterion median 49.8 ms wall at load ≈ 11
//!   (perf stat: 0.33 CPUs utilised); 16.8 ms CPU per 94-sweep fit after the permuted-moment
//!   U update (cargo run --release timing loop, 50 fits) → ≈ 330× R's 5.5 s, within the 20 ms
//!   target on CPU time; first version (dense selector, faer `llt` with global parallelism)
//!   20–26 ms CPU. `fit/rrr_case_a_naive`: its run did not finish under this load (not quoted).
//! * 2026-12-13 collection, 2,700-frame reference, 60 Hz, l = 4 s, k = 1 s, m = 2, R = 13,
//!   λ = 50, closed form, 1,350 models, seeded starts, 2 rayon threads, via
//!   `forewarn fit target/bench4.csv --reference-len 2700 --report …` (synth --rate 60 --cycles 4
//!   --seed 3): 202 s wall at load ≈ 16–18, **26.9 s user CPU** (`/usr/bin/time -v`), i.e. ≈ 14 s
//!   wall on two free cores (target ≤ 60 s); 92 sweeps/model; peak RSS 69.6 MB; file 19.1 MB (f32).
//!   The default model (822-frame reference, 411 models): 46 s wall under the same load, 34 MB peak.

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

/// A 2,700-frame reference at 60 Hz: the synthetic task's cycles (seeded) resampled to 2,700.
fn reference_2700() -> forewarn::fit::Reference {
    let rec =
        forewarn::synth::generate(&forewarn::synth::SynthSettings { rate_hz: 60.0, cycles: 4, seed: 3, ..Default::default() })
            .expect("synthetic recording");
    let starts = rec.cycle_starts.clone().expect("cycle starts");
    let frames = &rec.people[0].frames;
    let cycles: Vec<&[forewarn::skeleton::Pose]> = starts.windows(2).map(|w| &frames[w[0]..w[1]]).collect();
    forewarn::fit::build_reference(&cycles, &forewarn::fit::ReferenceSettings { length: Some(2700) }).expect("reference")
}

fn collection(c: &mut Criterion) {
    use forewarn::fit::{CollectionSettings, fit_collection_with_stats};
    let reference = reference_2700();
    // the full collection (1,350 models) takes tens of seconds per iteration: opt in with
    // FOREWARN_BENCH_COLLECTION=1; by default every 20th model (stride 20, 135 models)
    let full = std::env::var_os("FOREWARN_BENCH_COLLECTION").is_some();
    let stride = if full { 2 } else { 20 };
    let s = CollectionSettings::from_seconds(4.0, 1.0, 60.0, stride).expect("settings");
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(if full { 400 } else { 40 }));
    let id = if full { "collection_2700" } else { "collection_2700_every20" };
    g.bench_function(id, |b| {
        b.iter(|| {
            let (m, st) = fit_collection_with_stats(&reference, 60.0, &s, Default::default()).expect("collection");
            assert_eq!(m.models.len(), 2700usize.div_ceil(stride));
            st
        })
    });
    g.finish();
}

criterion_group!(benches, rrr_case_a, collection);
criterion_main!(benches);
