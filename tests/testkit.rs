//! Test and benchmark fixtures: a synthetic periodic reach-and-place motion and a model fitted
//! to it by plain ridge least squares (one 30 × 30 `Bmat` per window, no CP rank constraint).
//!
//! This is **synthetic** data for exercising the predictor before (and independently of) the
//! real fit; it is not a substitute for `forewarn::fit`. Everything here allocates.
//!
//! Not in the sidecar: one file, compiled into each crate that uses it — both test targets
//! (`mod testkit;` in tests/tests.rs and tests/no_alloc.rs), and with `#[path]` the library's
//! unit tests (`crate::testkit`, `cfg(test)` in src/lib.rs), the benches and the fuzz target. It names the
//! library as `forewarn::` (the library calls itself that too, `extern crate self`) and uses
//! only its public API. No cargo feature and no dev-dependency of the package on itself: that
//! made the library's unit-test build wait for the library (docs/architecture.md).

use forewarn::model::{Model, Provenance, RegressionModel, SKELETON_ID, UncertaintyMethod};
use forewarn::skeleton::{self, Angles, Lengths, NUM_CHANNELS, NUM_JOINTS, PARENT, Pose};
use forewarn::wire::PoseFrame;
use std::f64::consts::{PI, TAU};

/// Pose of the synthetic task at cycle phase `phase` (0..1, wraps), with amplitude scale
/// `amp` (1 = nominal). Cell layout of the project: person at the near bench edge facing +y,
/// hip about (0, −0.30, 1.0); the right hand reaches forward to the plate and back, the left
/// hand steadies the part later in the cycle, the trunk leans with the reach.
pub fn task_pose(phase: f64, amp: f64) -> Pose {
    let ph = phase.rem_euclid(1.0);
    let tau = TAU * ph;
    // right-hand reach: fast out (first 35 %), hold, slower return
    let r = if ph < 0.35 {
        (PI * ph / 0.7).sin().powi(2)
    } else if ph < 0.5 {
        1.0
    } else {
        (PI * (0.5 + (ph - 0.5) / 1.0)).sin().powi(2)
    } * amp;
    let l = if (0.4..0.9).contains(&ph) { (PI * (ph - 0.4) / 0.5).sin().powi(2) * amp } else { 0.0 };
    let lean = 0.25 * r + 0.1 * l;
    let hip = [0.03 * tau.sin(), -0.30 + 0.04 * r, 1.0 - 0.02 * r];
    let spine = [hip[0] + 0.01 * tau.cos(), hip[1] + 0.25 * lean.sin(), hip[2] + 0.25 * lean.cos()];
    let neck = [spine[0], spine[1] + 0.24 * (1.3 * lean).sin(), spine[2] + 0.24 * (1.3 * lean).cos()];
    let head = [neck[0], neck[1] + 0.05 + 0.17 * (1.5 * lean).sin(), neck[2] + 0.17 * (1.5 * lean).cos()];
    let l_sh = [neck[0] - 0.18, neck[1], neck[2] - 0.04];
    let r_sh = [neck[0] + 0.18, neck[1], neck[2] - 0.04];
    let limb = |base: [f64; 3], side: f64, flex: f64, elbow: f64| -> ([f64; 3], [f64; 3]) {
        let d1 = [0.12 * side, flex.sin(), -flex.cos()];
        let n1 = skeleton::norm3(&d1);
        let e = [base[0] + 0.29 * d1[0] / n1, base[1] + 0.29 * d1[1] / n1, base[2] + 0.29 * d1[2] / n1];
        let a2 = flex + elbow;
        let d2 = [-0.15 * side, a2.sin(), -a2.cos()];
        let n2 = skeleton::norm3(&d2);
        let h = [e[0] + 0.26 * d2[0] / n2, e[1] + 0.26 * d2[1] / n2, e[2] + 0.26 * d2[2] / n2];
        (e, h)
    };
    let (r_el, r_ha) = limb(r_sh, 1.0, 0.15 + 1.2 * r, 1.1 - 0.6 * r);
    let (l_el, l_ha) = limb(l_sh, -1.0, 0.2 + 0.9 * l + 0.05 * tau.sin(), 1.3 - 0.3 * l);
    [hip, spine, neck, head, l_sh, l_el, l_ha, r_sh, r_el, r_ha]
}

/// A recording of the synthetic task.
#[derive(Debug, Clone)]
pub struct Motion {
    /// Poses per frame.
    pub poses: Vec<Pose>,
    /// True phase (cycles, increasing) per frame.
    pub phase: Vec<f64>,
    /// Frame rate, Hz.
    pub rate_hz: f64,
}

/// The test kit's seeded numbers: the project's one stream ([`forewarn::rng::Rng`], ChaCha8).
pub use forewarn::rng::Rng;

/// `cycles` cycles of the task at `rate_hz` with nominal period `period_s`; each cycle's
/// speed is drawn from 1 ± `speed_jitter` (uniform, changing smoothly), positions get
/// `noise_m` Gaussian noise per coordinate, amplitude 1 ± `amp_jitter` per cycle.
pub fn motion(rate_hz: f64, period_s: f64, cycles: usize, speed_jitter: f64, amp_jitter: f64, noise_m: f64, seed: u64) -> Motion {
    let mut rng = Rng::new(seed);
    let mut poses = Vec::new();
    let mut phases = Vec::new();
    let draw = |rng: &mut Rng, j: f64| 1.0 + j * rng.uniform(-1.0, 1.0);
    let mut speed_a = draw(&mut rng, speed_jitter);
    let mut speed_b = draw(&mut rng, speed_jitter);
    let mut amp = draw(&mut rng, amp_jitter);
    let mut ph = 0.0f64;
    let mut cycle = 0usize;
    let base = 1.0 / (period_s * rate_hz);
    while ph < cycles as f64 {
        let c = ph.floor() as usize;
        if c != cycle {
            cycle = c;
            speed_a = speed_b;
            speed_b = draw(&mut rng, speed_jitter);
            amp = draw(&mut rng, amp_jitter);
        }
        let f = ph - ph.floor();
        let speed = speed_a + (speed_b - speed_a) * (0.5 - 0.5 * (PI * f).cos());
        let mut p = task_pose(ph, amp);
        for q in p.iter_mut() {
            for c in q.iter_mut() {
                *c += noise_m * rng.normal();
            }
        }
        poses.push(p);
        phases.push(ph);
        ph += base * speed;
    }
    Motion { poses, phase: phases, rate_hz }
}

/// Pose frames for a list of poses: `seq` from `seq0`, stamps from `t0_ns` at `rate_hz`,
/// all joints valid.
pub fn frames(poses: &[Pose], rate_hz: f64, seq0: u64, t0_ns: u64) -> Vec<PoseFrame> {
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut joints = [[0.0f32; 3]; NUM_JOINTS];
            for (d, s) in joints.iter_mut().zip(p) {
                *d = [s[0] as f32, s[1] as f32, s[2] as f32];
            }
            PoseFrame {
                seq: seq0 + i as u64,
                stamp_ns: t0_ns + (i as f64 * 1e9 / rate_hz).round() as u64,
                person: 1,
                valid: forewarn::wire::ALL_JOINTS_VALID,
                joints,
            }
        })
        .collect()
}

/// Solves `A X = B` for symmetric positive definite `A` (d × d, row-major) and `B` (d × m,
/// row-major) by Cholesky; `None` when `A` is not positive definite.
pub fn cholesky_solve(a: &[f64], b: &[f64], d: usize, m: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= l[i * d + k] * l[j * d + k];
            }
            if i == j {
                if s <= 0.0 {
                    return None;
                }
                l[i * d + i] = s.sqrt();
            } else {
                l[i * d + j] = s / l[j * d + j];
            }
        }
    }
    let mut x = b.to_vec();
    for c in 0..m {
        for i in 0..d {
            let mut s = x[i * m + c];
            for k in 0..i {
                s -= l[i * d + k] * x[k * m + c];
            }
            x[i * m + c] = s / l[i * d + i];
        }
        for i in (0..d).rev() {
            let mut s = x[i * m + c];
            for k in i + 1..d {
                s -= l[k * d + i] * x[k * m + c];
            }
            x[i * m + c] = s / l[i * d + i];
        }
    }
    Some(x)
}

/// A model collection fitted by ridge least squares on the extended reference: for each
/// model, `min ‖X B − Y‖² + λ ‖B‖²` over the window's frame pairs (x_e, x_{e+k}).
/// σ rule: the per-channel residual RMS grown by `1 + step/k`, plus the reference spread,
/// carried to metres along each joint's chain (`Σ d̄ · max-axis σ`), at least 1 cm.
#[allow(clippy::too_many_arguments)]
pub fn ridge_model(
    reference: Vec<Angles>,
    spread: Vec<Angles>,
    bone_lengths: Lengths,
    rate_hz: f64,
    window: usize,
    horizon: usize,
    stride: usize,
    lambda: f64,
) -> Model {
    let mut model = Model {
        skeleton: SKELETON_ID.to_string(),
        rate_hz,
        window,
        horizon,
        stride,
        rank: NUM_CHANNELS,
        lambda,
        bone_lengths,
        reference_spread: spread,
        reference,
        cycles_used: 1,
        models: Vec::new(),
        uncertainty: UncertaintyMethod::EnsembleClosedForm,
        provenance: Provenance {
            settings: format!("testkit ridge l={window} k={horizon} m={stride} λ={lambda}"),
            synthetic: true,
            ..Provenance::default()
        },
        cycles: Vec::new(),
        ensemble_sigma_scale: 1.0,
    };
    let n = model.reference_len();
    let d = NUM_CHANNELS;
    let flat = |m: &Model, e: usize| {
        let mut x = [0.0; NUM_CHANNELS];
        if let Some(a) = m.extended_frame(e) {
            skeleton::flatten_angles(a, &mut x);
        }
        x
    };
    let ext: Vec<[f64; NUM_CHANNELS]> = (0..window + n + horizon).map(|e| flat(&model, e)).collect();
    let mean_spread: Vec<f64> =
        (0..d).map(|p| model.reference_spread.iter().map(|s| s[p % 10][p / 10]).sum::<f64>() / n as f64).collect();
    let mut g = vec![0.0; d * d];
    let mut h = vec![0.0; d * d];
    let add = |g: &mut [f64], h: &mut [f64], e: usize, sign: f64| {
        let x = &ext[e];
        let y = &ext[e + horizon];
        for p in 0..d {
            for q in 0..d {
                g[p * d + q] += sign * x[p] * x[q];
                h[p * d + q] += sign * x[p] * y[q];
            }
        }
    };
    let mut lo = 0usize; // window rows currently in g/h: [lo, hi)
    let mut hi = 0usize;
    let mut newest = window - 1;
    while newest < window - 1 + n {
        let first = newest + 1 - window;
        while hi <= newest {
            add(&mut g, &mut h, hi, 1.0);
            hi += 1;
        }
        while lo < first {
            add(&mut g, &mut h, lo, -1.0);
            lo += 1;
        }
        let mut a = g.clone();
        for p in 0..d {
            a[p * d + p] += lambda.max(1e-9);
        }
        let bm = cholesky_solve(&a, &h, d, d).unwrap_or_else(|| vec![0.0; d * d]);
        // column-major storage b[p + 30 q] = B[p][q]
        let mut b = vec![0.0; d * d];
        for p in 0..d {
            for q in 0..d {
                b[p + d * q] = bm[p * d + q];
            }
        }
        let mut ss = vec![0.0; d];
        for e in first..=newest {
            let x = &ext[e];
            let y = &ext[e + horizon];
            for q in 0..d {
                let mut s = 0.0;
                for p in 0..d {
                    s += x[p] * bm[p * d + q];
                }
                ss[q] += (y[q] - s).powi(2);
            }
        }
        let rms: Vec<f64> = ss.iter().map(|s| (s / window as f64).sqrt()).collect();
        let mut sigma_angle = vec![0.0; horizon * d];
        let mut sigma_m = vec![0.0; horizon * NUM_JOINTS];
        for step in 0..horizon {
            let grow = 1.0 + step as f64 / horizon as f64;
            for p in 0..d {
                sigma_angle[step * d + p] = rms[p] * grow + mean_spread[p];
            }
            for j in 0..NUM_JOINTS {
                let mut s = 0.0;
                let mut c = Some(j);
                while let Some(jj) = c {
                    if jj == 0 {
                        break;
                    }
                    let ax = (0..3).map(|v| sigma_angle[step * d + jj + 10 * v]).fold(0.0, f64::max);
                    s += model.bone_lengths[jj] * ax;
                    c = PARENT[jj];
                }
                sigma_m[step * NUM_JOINTS + j] = s.max(0.01);
            }
        }
        model.models.push(RegressionModel { newest, b, sigma_angle, sigma_m, objective: ss.iter().sum(), sweeps: 1 });
        newest += stride;
    }
    model
}

/// The standard synthetic test model: nominal reference cycle of the task at `rate_hz` with
/// period `period_s`, window `window_s`, horizon `horizon_s`, stride 2, λ = 1e-3, spread
/// 0.02 rad.
pub fn task_model(rate_hz: f64, period_s: f64, window_s: f64, horizon_s: f64) -> Model {
    let n = (period_s * rate_hz).round() as usize;
    let poses: Vec<Pose> = (0..n).map(|t| task_pose(t as f64 / n as f64, 1.0)).collect();
    let reference: Vec<Angles> = poses.iter().map(skeleton::angles).collect();
    let lengths = skeleton::median_lengths(&poses);
    let window = (window_s * rate_hz).round() as usize;
    let horizon = (horizon_s * rate_hz).round() as usize;
    let mut m = ridge_model(reference, vec![[[0.02; 3]; NUM_JOINTS]; n], lengths, rate_hz, window, horizon, 2, 1e-3);
    // the replay ensemble's members: the nominal cycle and two of different amplitude
    m.cycles = [0.95, 1.0, 1.05].iter().map(|&a| (0..n).map(|t| task_pose(t as f64 / n as f64, a)).collect()).collect();
    m
}
