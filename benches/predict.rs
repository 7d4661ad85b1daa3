//! Online prediction benchmarks at the paper's settings: 60 Hz, l = 4 s (240 frames),
//! k = 1 s (60 frames), a 2,700-frame extended reference (n = 2,460), m = 2 (1,230 models).
//! The model is the ridge-fitted synthetic task (`tests/testkit.rs`); its coefficients have the
//! real sizes, which is all the timing depends on. Inputs are seeded (motion seed 5).
//!
//! Ids:
//! * `predict/step`        — the whole per-frame stage with the seed's method, fast phase, u = 1 (validate → angles →
//!   window → banded DTW → B_i → 61 contracted products → 60 back-transforms → σ).
//! * `predict/step_ensemble` — the same stage with the sidecar's default forecaster, the
//!   per-cycle replay ensemble (`forewarn::ensemble`) over nine recorded cycles of 2,460
//!   frames: nine banded DTW steps, nine replays of 60 steps, mean and spread. Target: ≤ 2×
//!   `predict/step` in the same run.
//! * `predict/step_exact`  — the seed's method with the exact phase matcher (u = 1).
//! * `predict/contract`    — the 61 products x · Bmat of one update (f32, transposed: what
//!   `step` uses); `predict/contract_f64` — the same with the plain f64 column-major product.
//! * `phase/fast`          — one banded streaming step (+ coarse rows / re-localisation when due).
//! * `phase/exact`         — one exact update: new distance row + full subsequence DTW.
//! * `phase/exact_row`     — the distance row alone (the per-frame part of the exact mode).
//!
//! Run: `cargo bench --bench predict`. Every id is measured twice: wall clock (`predict/…`,
//! `phase/…`) and thread CPU time (`predict_cpu/…`, `phase_cpu/…`), because the 2-core machine
//! is shared and its load inflates the wall-clock figures.
//!
//! # Results history (criterion medians; machine `2-core x86_64, shared`, load average 13–17
//! during every run, so the wall-clock column is inflated by other people's builds; the CPU
//! column is thread CPU time)
//!
//! 2026-12-13, build with the f32 transposed contraction and a scalar polynomial cosine:
//!
//! | id                 | wall clock | thread CPU |
//! |--------------------|------------|------------|
//! | predict/step       | 87.8 µs    | 23.8 µs    |
//! | predict/step_exact | 5.8 ms     | 1.53 ms    |
//! | phase/fast         | 10.0 µs    | 2.82 µs    |
//! | phase/exact        | 5.4 ms     | 1.49 ms    |
//! | phase/exact_row    | 74.9 µs    | 19.1 µs    |
//!
//! 2026-12-13 22:07, after run-time dispatch to AVX2+FMA for the contraction and the lane
//! back-transform (`multiversion`), load average 1.5–3 (the quietest run of the day):
//!
//! | id                 | wall clock | thread CPU |
//! |--------------------|------------|------------|
//! | predict/step       | 10.08 µs   | 9.89 µs (9.83–10.02 µs in two more runs) |
//! | predict/step_exact | 1.04 ms    | 1.05 ms    |
//! | predict/contract   | 2.26 µs    | 2.45 µs    |
//! | predict/contract_f64 | 14.6 µs  | 14.7 µs    |
//! | phase/fast         | 1.72 µs    | 1.90 µs    |
//! | phase/exact        | 1.03 ms    | 1.05 ms    |
//! | phase/exact_row    | 18.9 µs    | 19.1 µs    |
//!
//! The same build without the AVX2 clones measured 11.8 µs CPU for `predict/step` (load 5).
//! `predict/step` is therefore at the 10 µs target with no margin. Where the rest goes
//! (`perf record`): contraction 23 %, back-transform 20 %, the fast matcher's periodic coarse
//! re-localisation 13 % and banded step 7 %, shifting the model forecast 10 %.
//!
//! 2026-12-14 01:02 (load average 0.0–0.8), after the phase matcher's warm start (coarse exact
//! search at every coarse row, cost-only with compare-select minima), the band step without a
//! division per cell, the per-axis back-transform and one AVX2 dispatch per rollout
//! (`benches/README.md` has the steps):
//!
//! | id                 | wall clock | thread CPU |
//! |--------------------|------------|------------|
//! | predict/step       | 9.20 µs    | 9.18 µs    |
//! | predict/step_exact | 1.02 ms    | 1.02 ms    |
//! | predict/contract   | 2.24 µs    | 2.25 µs    |
//! | phase/fast         | 1.92 µs    | 1.90 µs    |
//! | phase/exact        | 1.06 ms    | 1.01 ms    |
//! | phase/exact_row    | 18.8 µs    | 18.6 µs    |
//!
//! (`predict/contract` of the first run is not quoted: its loop let the compiler drop 29 of the 30
//! output lanes; fixed since. The f64 column-major product measured 54.8 µs wall / 15.0 µs CPU
//! for the 61 products.) A `perf stat` of 200,000 `step` calls of the same build
//! (`task-clock` / calls, setup included) gave 12.5 µs CPU per step once the cosines ran in
//! vectorised f32 lanes (before the paired-row DTW and the band changes). The targets: `predict/step` ≤ 10 µs in
//! fast mode was not yet shown then (see the 22:07 run above); `phase/exact` ≈ 1.5 ms CPU against
//! ≈ 8 ms for the naive full DTW.

// The synthetic task and its ridge-fitted model (the test fixtures, tests/testkit.rs).
#[allow(dead_code)]
#[path = "../tests/testkit.rs"]
mod testkit;

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use forewarn::phase::{AngleWindow, PhaseMatcher, PhaseMode, PhaseSettings};
use forewarn::predict::{Predictor, PredictorMethod, PredictorSettings, contract, contract_t32, transpose_pad};
use forewarn::wire::PoseFrame;

const RATE: f64 = 60.0;
const PERIOD_S: f64 = 41.0; // n = 2,460 → extended reference 2,700

fn setup() -> (forewarn::model::Model, Vec<PoseFrame>) {
    let mut model = testkit::task_model(RATE, PERIOD_S, 4.0, 1.0);
    assert_eq!(model.extended_len(), 2700);
    // the ensemble's members: nine recorded cycles, as many as the bundled synthetic model has
    let rec = testkit::motion(RATE, PERIOD_S, 9, 0.1, 0.05, 0.002, 11);
    let n = rec.poses.len() / 9;
    model.cycles = rec.poses.chunks(n).filter(|c| c.len() == n).map(|c| c.to_vec()).collect();
    assert_eq!(model.cycles.len(), 9);
    let mo = testkit::motion(RATE, PERIOD_S, 2, 0.1, 0.05, 0.002, 5);
    let frames = testkit::frames(&mo.poses, RATE, 1, 1_000_000_000);
    (model, frames)
}

/// An endless stream over the recording: seq and stamps keep increasing.
struct Feed<'a> {
    frames: &'a [PoseFrame],
    i: usize,
    dt_ns: u64,
}

impl Feed<'_> {
    fn next(&mut self) -> (PoseFrame, u64) {
        let mut f = self.frames[self.i % self.frames.len()];
        f.seq = self.i as u64 + 1;
        f.stamp_ns = 1_000_000_000 + self.i as u64 * self.dt_ns;
        self.i += 1;
        (f, f.stamp_ns)
    }
}

fn bench_step<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let (model, frames) = setup();
    let mut g = c.benchmark_group(group);
    g.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for (name, mode, method) in [
        ("step", PhaseMode::Fast, PredictorMethod::Seed),
        ("step_ensemble", PhaseMode::Fast, PredictorMethod::Ensemble),
        ("step_exact", PhaseMode::Exact, PredictorMethod::Seed),
    ] {
        let s = PredictorSettings { phase_mode: mode, method, ..PredictorSettings::default() };
        let mut p = Predictor::new(&model, &s).unwrap();
        let mut feed = Feed { frames: &frames, i: 0, dt_ns: (1e9 / RATE) as u64 };
        for _ in 0..600 {
            let (f, now) = feed.next();
            p.step(&f, now);
        }
        if mode == PhaseMode::Exact {
            g.sample_size(20);
        }
        g.bench_function(name, |b| {
            b.iter(|| {
                let (f, now) = feed.next();
                black_box(p.step(black_box(&f), now).steps)
            })
        });
        eprintln!("{name}: {:?}", p.counters());
    }
    g.sample_size(100);
    let b = &model.models[100].b;
    let xs: Vec<[f64; 30]> = frames[..61].iter().map(angles_of).collect();
    let bt = transpose_pad(b);
    g.bench_function("contract", |bch| {
        bch.iter(|| {
            let mut y = [0.0f32; 32];
            for x in &xs {
                contract_t32(black_box(x), black_box(&bt), &mut y);
                black_box(&y);
            }
        })
    });
    g.bench_function("contract_f64", |bch| {
        bch.iter(|| {
            let mut y = [0.0; 30];
            for x in &xs {
                contract(black_box(x), black_box(b), &mut y);
                black_box(&y);
            }
        })
    });
    g.finish();
}

/// A frame's flattened joint angles (paper Eq. 4), as the predictor computes them.
fn angles_of(f: &PoseFrame) -> [f64; 30] {
    let mut p = [[0.0; 3]; 10];
    for (d, s) in p.iter_mut().zip(&f.joints) {
        *d = [f64::from(s[0]), f64::from(s[1]), f64::from(s[2])];
    }
    forewarn::skeleton::flat_angles(&p)
}

fn bench_phase<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let (model, frames) = setup();
    let xs: Vec<[f64; 30]> = frames.iter().map(angles_of).collect();
    let mut g = c.benchmark_group(group);
    g.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for (name, mode) in [("fast", PhaseMode::Fast), ("exact", PhaseMode::Exact), ("exact_row", PhaseMode::Exact)] {
        let s = PhaseSettings::for_model(&model, mode);
        let mut m = PhaseMatcher::new(&model, &s).unwrap();
        let mut w = AngleWindow::new(model.window);
        let mut i = 0usize;
        for _ in 0..600 {
            w.push(&xs[i % xs.len()]);
            m.observe(&w);
            i += 1;
        }
        g.sample_size(if name == "exact" { 20 } else { 100 });
        let full = name != "exact_row";
        g.bench_function(name, |b| {
            b.iter(|| {
                w.push(&xs[i % xs.len()]);
                i += 1;
                m.observe(&w);
                if full { black_box(m.current().phase) } else { 0 }
            })
        });
    }
    g.finish();
}

/// Thread CPU time (`CLOCK_THREAD_CPUTIME_ID`): on a shared, loaded machine the wall-clock
/// figures include time the thread spent descheduled; this one does not.
struct CpuTime;

fn thread_cpu_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns")
        } else if typical < 1e6 {
            (1e3, "µs")
        } else {
            (1e6, "ms")
        };
        for v in values.iter_mut() {
            *v /= div;
        }
        unit
    }
    fn scale_throughputs(&self, _typical: f64, _t: &Throughput, values: &mut [f64]) -> &'static str {
        for v in values.iter_mut() {
            *v = 1e9 / *v;
        }
        "1/s"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns().saturating_sub(i)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

fn wall(c: &mut Criterion) {
    bench_step(c, "predict");
    bench_phase(c, "phase");
}

fn cpu(c: &mut Criterion<CpuTime>) {
    bench_step(c, "predict_cpu");
    bench_phase(c, "phase_cpu");
}

criterion_group!(wall_clock, wall);
criterion_group! {
    name = cpu_time;
    config = Criterion::default().with_measurement(CpuTime);
    targets = cpu
}
criterion_main!(wall_clock, cpu_time);
