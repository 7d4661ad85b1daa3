//! Scoring forecasts against the truth: SEE per predicted frame, coverage of the uncertainty
//! spheres, and the residual sets used to calibrate spreads.
//!
//! Input → output: a [`Forecaster`] and a held-out cycle → per horizon the SEE of every frame
//! whose truth exists ([`score_cycle`]), and per future step the joint residuals with their
//! spreads ([`Residuals`]). Called by [`crate::eval::run_folds`]. O(frames · K · 10) per cycle.
//!
//! # Which frames are scored
//! A held-out cycle of n frames is fed to the forecaster after `pad` copies of its first frame
//! (the person standing at the start pose before the clip begins; a one-clip cycle has no past
//! of its own). A forecast is made at every real frame t; its step h is scored when `t + h < n`.
//! Every forecaster sees the same frames and is scored on the same (t, h) pairs.

use super::forecasters::Forecaster;
use crate::skeleton::{self, NUM_JOINTS, Pose};

/// Feeds `pad` copies of `frames[0]` then every frame to `f`; after each real frame t calls
/// `on(t, forecast, sigma)` with the K-step forecast and, if the forecaster has one, its spread.
pub fn drive(
    f: &mut dyn Forecaster,
    frames: &[Pose],
    pad: usize,
    k: usize,
    mut on: impl FnMut(usize, &[Pose], Option<&[[f64; NUM_JOINTS]]>),
) {
    f.reset();
    let Some(first) = frames.first() else { return };
    for _ in 0..pad {
        f.push(first);
    }
    let mut out = vec![[[0.0; 3]; NUM_JOINTS]; k];
    let mut sig = vec![[0.0; NUM_JOINTS]; k];
    for (t, p) in frames.iter().enumerate() {
        f.push(p);
        let has = f.predict(&mut out, &mut sig);
        on(t, &out, if has { Some(&sig) } else { None });
    }
}

/// Per future step s (0-based, = s+1 frames ahead): joint distances to the truth and the
/// forecaster's spreads (NaN when it has none), over all scored origins.
#[derive(Debug, Clone, Default)]
pub struct Residuals {
    /// `dist[s]`: Euclidean distance per (origin, joint), m.
    pub dist: Vec<Vec<f64>>,
    /// `sigma[s]`: the matching 1-σ spreads, m (NaN = none).
    pub sigma: Vec<Vec<f64>>,
    /// `joint[s]`: the joint of each entry.
    pub joint: Vec<Vec<u8>>,
}

impl Residuals {
    /// Empty sets for K steps.
    pub fn new(k: usize) -> Self {
        Self { dist: vec![Vec::new(); k], sigma: vec![Vec::new(); k], joint: vec![Vec::new(); k] }
    }
    /// Appends another set (same K).
    pub fn extend(&mut self, o: &Residuals) {
        for s in 0..self.dist.len().min(o.dist.len()) {
            self.dist[s].extend_from_slice(&o.dist[s]);
            self.sigma[s].extend_from_slice(&o.sigma[s]);
            self.joint[s].extend_from_slice(&o.joint[s]);
        }
    }
}

/// Coverage counts at z = 1, 2, 3: joint positions inside the ball of radius z·σ.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CoverageCount {
    /// Inside counts for z = 1, 2, 3.
    pub inside: [u64; 3],
    /// Joint positions with a spread.
    pub total: u64,
}

impl CoverageCount {
    /// Counts one residual `d` with spread `sigma` (ignored when σ is not finite).
    pub fn add(&mut self, d: f64, sigma: f64) {
        if !sigma.is_finite() || !d.is_finite() {
            return;
        }
        self.total += 1;
        for (zi, z) in [1.0, 2.0, 3.0].iter().enumerate() {
            if d <= z * sigma {
                self.inside[zi] += 1;
            }
        }
    }
    /// Adds another count.
    pub fn merge(&mut self, o: &CoverageCount) {
        for i in 0..3 {
            self.inside[i] += o.inside[i];
        }
        self.total += o.total;
    }
    /// Shares inside at z = 1, 2, 3 (NaN when nothing was counted).
    pub fn shares(&self) -> [f64; 3] {
        let t = self.total as f64;
        if self.total == 0 {
            return [f64::NAN; 3];
        }
        [self.inside[0] as f64 / t, self.inside[1] as f64 / t, self.inside[2] as f64 / t]
    }
}

/// Result of one forecaster on one held-out cycle.
#[derive(Debug, Clone)]
pub struct CycleScore {
    /// SEE per scored frame, per requested horizon (m).
    pub see: Vec<Vec<f64>>,
    /// Residuals per step (all K steps).
    pub residuals: Residuals,
}

/// A spread calibration applied on top of a forecaster's own spreads (see
/// [`Calibration::fit`]).
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Per step: multiplier of the model spread (forecasters with a spread).
    pub scale: Vec<f64>,
    /// Per step and joint: spread for forecasters without one, m.
    pub floor: Vec<[f64; NUM_JOINTS]>,
}

impl Calibration {
    /// Fits a calibration so that a share `target` of the calibration residuals lies inside
    /// `z·σ`: for model spreads the per-step scale is the `target` quantile of d/σ divided by
    /// z (never below 1: calibration only widens); without model spreads the per-step, per-joint
    /// spread is the `target` quantile of d divided by z. Steps with no data keep scale 1 and the
    /// largest floor of the earlier steps.
    pub fn fit(res: &Residuals, z: f64, target: f64) -> Calibration {
        let k = res.dist.len();
        let mut scale = vec![1.0; k];
        let mut floor = vec![[0.0; NUM_JOINTS]; k];
        for s in 0..k {
            let ratios: Vec<f64> = res.dist[s]
                .iter()
                .zip(&res.sigma[s])
                .filter(|(_, sg)| sg.is_finite() && **sg > 0.0)
                .map(|(d, sg)| d / sg)
                .collect();
            if !ratios.is_empty() {
                let q = super::stats::quantile(&ratios, target);
                if q.is_finite() {
                    scale[s] = (q / z).max(1.0);
                }
            }
            for j in 0..NUM_JOINTS {
                let d: Vec<f64> =
                    res.dist[s].iter().zip(&res.joint[s]).filter(|(_, jj)| **jj as usize == j).map(|(d, _)| *d).collect();
                let q = super::stats::quantile(&d, target);
                floor[s][j] = if q.is_finite() {
                    q / z
                } else if s > 0 {
                    floor[s - 1][j]
                } else {
                    0.0
                };
            }
        }
        Calibration { scale, floor }
    }

    /// Calibrated spreads for step `s`: `scale·σ` when the forecaster has σ, else the floor.
    pub fn apply(&self, s: usize, sigma: Option<&[f64; NUM_JOINTS]>) -> [f64; NUM_JOINTS] {
        let s = s.min(self.scale.len().saturating_sub(1));
        match sigma {
            Some(sg) => {
                let mut o = [0.0; NUM_JOINTS];
                for j in 0..NUM_JOINTS {
                    o[j] = sg[j] * self.scale.get(s).copied().unwrap_or(1.0);
                }
                o
            }
            None => self.floor.get(s).copied().unwrap_or([0.0; NUM_JOINTS]),
        }
    }
}

/// Scores `f` on one cycle: SEE at each horizon in `horizons` (steps ≥ 1, ≤ k) and the
/// residuals of all K steps.
pub fn score_cycle(f: &mut dyn Forecaster, frames: &[Pose], pad: usize, k: usize, horizons: &[usize]) -> CycleScore {
    let n = frames.len();
    let mut see = vec![Vec::new(); horizons.len()];
    let mut residuals = Residuals::new(k);
    drive(f, frames, pad, k, |t, out, sig| {
        for (hi, &h) in horizons.iter().enumerate() {
            if h >= 1 && h <= k && t + h < n {
                see[hi].push(skeleton::see(&out[h - 1], &frames[t + h]));
            }
        }
        for s in 0..k {
            if t + s + 1 >= n {
                break;
            }
            let truth = &frames[t + s + 1];
            for j in 0..NUM_JOINTS {
                residuals.dist[s].push(skeleton::dist3(&out[s][j], &truth[j]));
                residuals.sigma[s].push(sig.map_or(f64::NAN, |sg| sg[s][j]));
                residuals.joint[s].push(j as u8);
            }
        }
    });
    CycleScore { see, residuals }
}

/// Coverage of residuals under a calibration (or raw spreads when `cal` is `None`).
pub fn coverage(res: &Residuals, cal: Option<&Calibration>) -> CoverageCount {
    let mut c = CoverageCount::default();
    for s in 0..res.dist.len() {
        for i in 0..res.dist[s].len() {
            let d = res.dist[s][i];
            let raw = res.sigma[s][i];
            let j = res.joint[s][i] as usize;
            let sg = match cal {
                None => raw,
                Some(cal) => {
                    if raw.is_finite() {
                        raw * cal.scale.get(s).copied().unwrap_or(1.0)
                    } else {
                        cal.floor.get(s).map_or(f64::NAN, |f| f[j.min(NUM_JOINTS - 1)])
                    }
                }
            };
            c.add(d, sg);
        }
    }
    c
}

/// The back-transformation error alone (seed Tables 2–3): each frame to angles with its observed
/// lengths, back with the fixed `lengths`; SEE per frame. `anchored` puts the hip at the observed
/// hip (error of the body only); otherwise the hip too is rebuilt from the origin, as Eq. 4 with
/// the cell origin as the hip's predecessor does.
pub fn backtransform_see(frames: &[Pose], lengths: &skeleton::Lengths, anchored: bool) -> Vec<f64> {
    let mut a = [[0.0; 3]; NUM_JOINTS];
    let mut l = [0.0; NUM_JOINTS];
    let mut q = [[0.0; 3]; NUM_JOINTS];
    frames
        .iter()
        .map(|p| {
            skeleton::to_angles(p, &mut a, &mut l);
            skeleton::from_angles(&a, lengths, if anchored { Some(p[0]) } else { None }, &mut q);
            skeleton::see(p, &q)
        })
        .collect()
}
