//! The run-time ensemble's part of a fit: the recorded cycles go into the model, and the
//! ensemble's spread is calibrated on them by leave-one-cycle-out.
//!
//! Input → output: a fitted [`Model`] and the cycles it was fitted on (at the model's rate) →
//! the same model with [`Model::cycles`] and [`Model::ensemble_sigma_scale`] set, and an
//! [`EnsembleCalibration`] report. Called by `forewarn fit` ([`super::recordings`]), the
//! evaluation's and the closed loop's fold fits, and the bundled model.
//!
//! # Calibration
//! For every cycle c (with at least [`MIN_CYCLES`] cycles): the run-time
//! [`Predictor`] with the ensemble of the *other* cycles, its spread floor switched off, is run
//! over cycle c (after `window` copies of its first pose, so that its window is full), and every
//! fresh model forecast contributes, per step s and joint j, the pair (error e = ‖p̂ − p‖, raw
//! spread σ). The scale is the smallest `a` in [[`MIN_SCALE`], [`MAX_SCALE`]] for which
//! `e ≤ z · max(a·σ, floor_s)` holds for the `target` share of pairs (bisection; coverage is
//! monotone in `a`), with `z` = 3 and `target` = 0.995 by default: a held-out *cycle* is easier
//! to forecast than a held-out *person*, so the target sits above the 0.99 the sidecar is
//! checked against on held-out people (docs/eval.md). With fewer cycles the scale stays 1
//! and the floor alone bounds the spread.
//!
//! Cost: C predictor runs over one cycle each, with C − 1 members: O(C² · frames); allocates.

use crate::ensemble::EnsembleSettings;
use crate::model::Model;
use crate::predict::{Predictor, PredictorMethod, PredictorSettings};
use crate::skeleton::{NUM_JOINTS, Pose};
use crate::wire::{ALL_JOINTS_VALID, PoseFrame, reason};

/// Fewest cycles for a leave-one-cycle-out calibration (two members per held-out cycle).
pub const MIN_CYCLES: usize = 3;
/// Smallest calibrated scale.
pub const MIN_SCALE: f64 = 0.25;
/// Largest calibrated scale.
pub const MAX_SCALE: f64 = 20.0;

/// What the calibration found (printed by `forewarn fit`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EnsembleCalibration {
    /// Cycles stored in the model.
    pub cycles: usize,
    /// (error, spread) pairs used; 0 when not calibrated.
    pub samples: usize,
    /// The scale written to the model.
    pub scale: f64,
    /// Share of pairs inside z · σ with the scale.
    pub coverage: f64,
    /// Share inside z · σ before calibration (scale 1).
    pub coverage_unscaled: f64,
}

/// Stores `cycles` (at least two frames each) in `model` and calibrates the ensemble's spread
/// scale (see the module doc) at `z` for share `target`.
pub fn attach(model: &mut Model, cycles: &[&[Pose]], z: f64, target: f64) -> EnsembleCalibration {
    model.cycles = cycles.iter().filter(|c| c.len() >= 2).map(|c| c.to_vec()).collect();
    model.ensemble_sigma_scale = 1.0;
    let pairs = if model.cycles.len() >= MIN_CYCLES { pairs(model) } else { Vec::new() };
    let dt = 1.0 / model.rate_hz;
    let floor_mps = EnsembleSettings::default().floor_mps;
    let coverage = |a: f64| -> f64 {
        if pairs.is_empty() {
            return f64::NAN;
        }
        let inside = pairs.iter().filter(|(e, s, step)| *e <= z * (a * s).max(floor_mps * (*step as f64 + 1.0) * dt)).count();
        inside as f64 / pairs.len() as f64
    };
    let unscaled = coverage(1.0);
    let scale = if pairs.len() < 100 {
        1.0
    } else if coverage(MIN_SCALE) >= target {
        MIN_SCALE
    } else if coverage(MAX_SCALE) < target {
        MAX_SCALE
    } else {
        let (mut lo, mut hi) = (MIN_SCALE, MAX_SCALE);
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if coverage(mid) >= target { hi = mid } else { lo = mid }
        }
        hi
    };
    model.ensemble_sigma_scale = scale;
    EnsembleCalibration {
        cycles: model.cycles.len(),
        samples: pairs.len(),
        scale,
        coverage: if pairs.is_empty() { f64::NAN } else { coverage(scale) },
        coverage_unscaled: unscaled,
    }
}

/// (error, raw spread, step) over every held-out cycle.
fn pairs(model: &Model) -> Vec<(f64, f64, usize)> {
    let mut out = Vec::new();
    let settings = PredictorSettings {
        method: PredictorMethod::Ensemble,
        ensemble: EnsembleSettings { floor_mps: 1e-9, ..EnsembleSettings::default() },
        ..PredictorSettings::default()
    };
    let dt_ns = (1e9 / model.rate_hz).round() as u64;
    for held in 0..model.cycles.len() {
        let mut m = model.clone();
        let truth = m.cycles.remove(held);
        let Ok(mut p) = Predictor::new(&m, &settings) else { continue };
        let pad = model.window;
        let first = truth.first().copied().unwrap_or([[0.0; 3]; NUM_JOINTS]);
        for (i, pose) in std::iter::repeat_n(&first, pad).chain(truth.iter()).enumerate() {
            let mut joints = [[0.0f32; 3]; NUM_JOINTS];
            for (d, s) in joints.iter_mut().zip(pose) {
                *d = [s[0] as f32, s[1] as f32, s[2] as f32];
            }
            let stamp = 1_000_000_000 + i as u64 * dt_ns;
            let frame = PoseFrame { seq: i as u64 + 1, stamp_ns: stamp, person: 1, valid: ALL_JOINTS_VALID, joints };
            let f = p.step(&frame, stamp);
            let Some(t) = i.checked_sub(pad) else { continue };
            if f.reasons & reason::CONSERVATIVE_FORECAST != 0 || f.steps == 0 {
                continue;
            }
            for s in 0..f.steps {
                let Some(want) = truth.get(t + s + 1) else { break };
                let (Some(got), Some(sig)) = (f.positions.get(s), f.sigma.get(s)) else { break };
                for j in 0..NUM_JOINTS {
                    let e = crate::skeleton::dist3(&got[j], &want[j]);
                    out.push((e, sig[j], s));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{motion, task_model};

    #[test]
    fn calibration_meets_its_target_on_the_cycles_and_stores_them() {
        let mut m = task_model(30.0, 3.0, 1.0, 0.5);
        let mo = motion(30.0, 3.0, 6, 0.1, 0.1, 0.003, 5);
        let n = mo.poses.len() / 6;
        let cycles: Vec<&[Pose]> = mo.poses.chunks(n).filter(|c| c.len() == n).collect();
        let cal = attach(&mut m, &cycles, 3.0, 0.995);
        assert_eq!(m.cycles.len(), cycles.len());
        assert!(cal.samples > 1000, "{cal:?}");
        assert!(cal.coverage >= 0.995 || cal.scale == MAX_SCALE, "{cal:?}");
        assert!((MIN_SCALE..=MAX_SCALE).contains(&cal.scale));
        assert_eq!(m.ensemble_sigma_scale, cal.scale);
        // too few cycles: stored, not calibrated
        let cal = attach(&mut m, &cycles[..2], 3.0, 0.995);
        assert_eq!((cal.cycles, cal.samples, cal.scale), (2, 0, 1.0));
    }
}
