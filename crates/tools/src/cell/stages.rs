//! Forecast stages of the closed-loop cell beyond the sidecar's single predictor: the
//! **oracle** (the recording's true future) and the **run-time choice** among several models.
//!
//! Input → output: pose frames (as the sidecar's pipeline hands them over) → a [`Forecast`].
//! Used by [`crate::cell`] through [`crate::pipeline::Pipeline::from_pairs`]. Both allocate in
//! `new` only; `step` costs O(k · 10) (oracle) or one predictor step per model (choice).

use crate::forecast::Forecast;
use crate::pipeline::ForecastStage;
use crate::predict::Predictor;
use crate::skeleton::{NUM_JOINTS, Pose};
use crate::wire::{ALL_JOINTS_VALID, PoseFrame, reason};

/// The true future as the forecast, known as well as the sensor knows the present: the
/// headroom of prediction.
///
/// **Warm-up as the others.** Until the warm-up stage `W` (the sidecar's predictor on the same
/// models) has stopped warming up, the oracle hands on that stage's own forecast, its
/// [`reason::WARMING_UP`] included; from the first frame it has not, the truth. Every pipeline
/// therefore answers the warm-up pad alike and starts the clip with the robot in the same state:
/// an oracle that knew the future during the pad let the robot run on while the others were
/// SLOW, and started the clip 0.26 s further along its path (docs/cell.md, 2026-12-24 night).
///
/// After the warm-up, frame `seq` s is taken as frame s − 1 of `truth` (the cell numbers its
/// frames from 1); the forecast's step i is `truth[s + i]` (the last frame repeated past the
/// end), `reach` 0, no reason bits. Every slot's spread, the current pose's included, is the
/// tracking noise `sigma_m` the sidecar's predictor gives an observed joint
/// (`predictor.tracking_sigma_m`): with zero spread the oracle's spheres were z · σ smaller than
/// every other pipeline's even now, and part of its headroom was that sensor it does not have
/// (docs/cell.md).
#[derive(Debug, Clone)]
pub struct Oracle<W> {
    truth: Vec<Pose>,
    k: usize,
    dt_s: f64,
    sigma_m: f64,
    f: Forecast,
    warm: W,
    warmed: bool,
}

impl<W: ForecastStage> Oracle<W> {
    /// An oracle of `k` steps over `truth` sampled at `rate_hz`, spread `sigma_m` on every slot,
    /// warming up as `warm` does.
    pub fn new(truth: Vec<Pose>, rate_hz: f64, k: usize, sigma_m: f64, warm: W) -> Self {
        Self { truth, k, dt_s: 1.0 / rate_hz, sigma_m, f: Forecast::with_capacity(k), warm, warmed: false }
    }
}

impl<W: ForecastStage> ForecastStage for Oracle<W> {
    fn step(&mut self, frame: &PoseFrame, now_ns: u64) -> &Forecast {
        if !self.warmed {
            if self.warm.step(frame, now_ns).reasons & reason::WARMING_UP != 0 {
                return self.warm.forecast();
            }
            self.warmed = true;
        }
        let n = self.truth.len();
        let f = &mut self.f;
        f.person = frame.person;
        f.pose_seq = frame.seq;
        f.pose_stamp_ns = frame.stamp_ns;
        f.dt_s = self.dt_s;
        f.reasons = 0;
        f.valid_joints = ALL_JOINTS_VALID;
        f.current_sigma = [self.sigma_m; NUM_JOINTS];
        f.current_reach = [0.0; NUM_JOINTS];
        if n == 0 {
            f.steps = 0;
            return &self.f;
        }
        let i = (frame.seq as usize).saturating_sub(1).min(n - 1);
        f.current = self.truth[i];
        f.steps = self.k;
        for s in 0..self.k {
            f.positions[s] = self.truth[(i + 1 + s).min(n - 1)];
            f.sigma[s] = [self.sigma_m; NUM_JOINTS];
            f.reach[s] = [0.0; NUM_JOINTS];
        }
        &self.f
    }
    fn forecast(&self) -> &Forecast {
        if self.warmed { &self.f } else { self.warm.forecast() }
    }
    fn reset(&mut self) {
        self.f.steps = 0;
        self.warm.reset();
        self.warmed = false;
    }
}

/// Several models run side by side; each frame the forecast of the one whose phase match is
/// best (lowest DTW match cost; a non-finite cost counts as worst, ties go to the first) is
/// handed on — one model per task, chosen at run time, as a cell with several tasks would.
#[derive(Debug)]
pub struct BestMatch {
    stages: Vec<Predictor>,
    best: usize,
    picks: Vec<u64>,
}

impl BestMatch {
    /// Over these predictors; `None` when there are none.
    pub fn new(stages: Vec<Predictor>) -> Option<Self> {
        if stages.is_empty() {
            return None;
        }
        let n = stages.len();
        Some(Self { stages, best: 0, picks: vec![0; n] })
    }
    /// How often each model was chosen.
    pub fn picks(&self) -> &[u64] {
        &self.picks
    }
}

impl ForecastStage for BestMatch {
    fn step(&mut self, frame: &PoseFrame, now_ns: u64) -> &Forecast {
        let mut best = 0;
        let mut cost = f64::INFINITY;
        for (i, p) in self.stages.iter_mut().enumerate() {
            let c = p.step(frame, now_ns).match_cost;
            let c = if c.is_finite() { c } else { f64::INFINITY };
            if c < cost {
                cost = c;
                best = i;
            }
        }
        self.best = best;
        if let Some(n) = self.picks.get_mut(best) {
            *n += 1;
        }
        self.forecast()
    }
    fn forecast(&self) -> &Forecast {
        // `new` refuses an empty set, and `best` is always an index of it.
        let i = self.best.min(self.stages.len().saturating_sub(1));
        self.stages[i].forecast()
    }
    fn reset(&mut self) {
        for p in &mut self.stages {
            p.reset();
        }
        self.best = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Warms up for its first `n` frames, with a forecast of its own (every position 7).
    struct WarmFor {
        n: u64,
        f: Forecast,
    }

    impl ForecastStage for WarmFor {
        fn step(&mut self, frame: &PoseFrame, _now_ns: u64) -> &Forecast {
            self.f.reasons = if frame.seq <= self.n { reason::WARMING_UP | reason::CONSERVATIVE_FORECAST } else { 0 };
            self.f.pose_seq = frame.seq;
            self.f.steps = 2;
            self.f.current = [[7.0; 3]; NUM_JOINTS];
            self.f.positions[1] = [[7.0; 3]; NUM_JOINTS];
            self.f.reach[1] = [0.5; NUM_JOINTS];
            &self.f
        }
        fn forecast(&self) -> &Forecast {
            &self.f
        }
        fn reset(&mut self) {}
    }

    fn warm_for(n: u64) -> WarmFor {
        WarmFor { n, f: Forecast::with_capacity(4) }
    }

    #[test]
    fn the_oracle_warms_up_as_its_warm_up_stage_then_hands_on_the_truth() {
        let truth: Vec<Pose> = (0..10).map(|i| [[i as f64, 0.0, 1.0]; NUM_JOINTS]).collect();
        let mut o = Oracle::new(truth, 30.0, 4, 0.01, warm_for(2));
        for seq in 1..=2 {
            let f = o.step(&PoseFrame { seq, ..Default::default() }, 0);
            assert_eq!(f.reasons, reason::WARMING_UP | reason::CONSERVATIVE_FORECAST);
            assert_eq!((f.pose_seq, f.steps, f.current[0][0], f.positions[1][0][0], f.reach[1][0]), (seq, 2, 7.0, 7.0, 0.5));
        }
        let f = o.step(&PoseFrame { seq: 3, ..Default::default() }, 0);
        assert_eq!((f.reasons, f.steps, f.current[0][0], f.positions[0][0][0]), (0, 4, 2.0, 3.0));
        // once warm it stays warm; a reset warms it up again
        let f = o.step(&PoseFrame { seq: 1, ..Default::default() }, 0);
        assert_eq!(f.reasons, 0);
        o.reset();
        assert_ne!(o.step(&PoseFrame { seq: 1, ..Default::default() }, 0).reasons, 0);
    }

    #[test]
    fn the_oracle_hands_on_the_true_future_with_the_sensors_spread() {
        let truth: Vec<Pose> = (0..10).map(|i| [[i as f64, 0.0, 1.0]; NUM_JOINTS]).collect();
        let mut o = Oracle::new(truth, 30.0, 4, 0.01, warm_for(0));
        let f = o.step(&PoseFrame { seq: 3, stamp_ns: 99, ..Default::default() }, 99);
        assert_eq!((f.steps, f.pose_seq, f.pose_stamp_ns), (4, 3, 99));
        assert_eq!(f.current[0][0], 2.0);
        assert_eq!(f.positions.iter().map(|p| p[0][0]).collect::<Vec<_>>(), vec![3.0, 4.0, 5.0, 6.0]);
        assert!(f.reach.iter().all(|s| s.iter().all(|x| *x == 0.0)));
        assert!(f.sigma.iter().chain(std::iter::once(&f.current_sigma)).all(|s| s.iter().all(|x| *x == 0.01)));
        let f = o.step(&PoseFrame { seq: 9, ..Default::default() }, 0);
        assert_eq!(f.positions.iter().map(|p| p[0][0]).collect::<Vec<_>>(), vec![9.0, 9.0, 9.0, 9.0]);
    }
}
