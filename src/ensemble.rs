//! The run-time replay ensemble: the sidecar's default forecaster.
//!
//! Input → output: the predictor's window of observed joint angles (one [`Ensemble::observe`]
//! per model grid slot) and the current and previous slot poses → on request the positions of
//! the next `k` slots with a 1-σ spread per joint and step ([`Ensemble::forecast`]). Built once
//! by [`crate::predict::Predictor::new`] from the model's recorded cycles ([`Model::cycles`]);
//! used by [`crate::predict::Predictor`] when `method = ensemble`.
//!
//! # What it is
//! The seed's design — a reference motion cycle, the person's phase in it found by dynamic time
//! warping, the continuation after the matched phase as the forecast — carried one step
//! further: instead of one mean reference and a regression per phase, **every recorded cycle
//! is a reference of its own**. Each member
//! 1. runs the fast banded phase matcher ([`PhaseMatcher`], the same streaming subsequence DTW
//!    the seed predictor uses) against its cycle's joint angles;
//! 2. replays its cycle's own motion after the matched phase as a displacement of the observed
//!    pose: `p(t+h) = p(t) + P(φ + r·h) − P(φ) + g_h·(v_obs − v_ref)`, with `P` the cycle's
//!    joint positions (linear between frames; past the cycle's end it continues into its start,
//!    shifted so that the path stays continuous: the next repetition), `r` the person's tempo
//!    (the matched phase's advance over the last `tempo_s`, clamped to [0.5, 2]), and a velocity
//!    correction that decays with time constant τ: `g_h = τ(1 − e^{−h/τ})`, `v_obs` the observed
//!    per-slot velocity, `v_ref` the cycle's at φ;
//! 3. is weighted by the inverse squared match cost, and only while its match is good.
//!
//! The forecast is the weighted mean of the members; its spread per joint and step is the
//! members' weighted standard deviation (per axis, pooled), times the model's calibrated scale
//! ([`Model::ensemble_sigma_scale`], fitted by leave-one-cycle-out at fit time, so that the
//! sidecar needs no calibration on the person it watches), and never less than
//! `floor_mps · h · dt` — the speed at which a person may leave every recorded cycle.
//! Averaging after matching each cycle on its own keeps every cycle's timing, where one mean
//! reference blurs cycles whose parts have different durations.
//!
//! Measured (`forewarn eval`, docs/eval.md, 2026-12-20): on the shared HDM05 set, median SEE at
//! 0.5 s 1.327 m leave-one-out and 1.377 m on held-out people, against 2.060 m for constant
//! velocity, 2.285 m for zero velocity and 2.25–2.28 m for the seed's method, which stays
//! selectable (`predictor.method = "seed"`) and is reported next to it.
//!
//! # Cost
//! Per slot and member: one banded DTW step (`2B + 1` distances of 30 channels), a coarse row
//! every `coarse_step` slots and a coarse search every [`RELOCALIZE_ROWS`] rows (staggered across
//! members); per forecast and member `k` interpolated poses folded into weighted moments.
//! `benches/predict.rs`: with nine members at the paper's settings `predict/step_ensemble` is
//! 45.8 µs thread CPU against 8.7 µs for the seed's `predict/step` (2026-12-20; the target of
//! ≤ 2× is not met, benches/README.md).
//!
//! # Allocation
//! Everything in [`Ensemble::new`]; `observe`, `forecast` and `reset` allocate nothing and
//! cannot panic.

use crate::model::Model;
use crate::phase::{AngleWindow, MatchQuality, PhaseError, PhaseMatch, PhaseMatcher, PhaseMode, PhaseSettings};
use crate::skeleton::{self, Angles, NUM_CHANNELS, NUM_JOINTS, Pose};

/// Coarse rows between two periodic re-localisations of a member's band (the seed predictor's
/// single matcher searches at every coarse row; a member whose band drifts loses weight to the
/// members that match, so it can search a third as often — `predict/step_ensemble`).
pub const RELOCALIZE_ROWS: usize = 3;

/// Settings of the ensemble. `Default` gives the values documented per field.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleSettings {
    /// Time constant of the velocity correction, s (default 0.4).
    pub tau_s: f64,
    /// Span over which the person's tempo is measured, s (default 0.3).
    pub tempo_s: f64,
    /// Spread floor: the speed at which a person may leave every recorded cycle, m/s
    /// (default 0.2; σ at step h ≥ this × h·dt).
    pub floor_mps: f64,
}

impl Default for EnsembleSettings {
    fn default() -> Self {
        Self { tau_s: 0.4, tempo_s: 0.3, floor_mps: 0.2 }
    }
}

/// Why an ensemble cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnsembleError {
    /// The model carries no recorded cycles (a format-1 file, or a model built without them).
    #[error(
        "the model carries no recorded cycles (model file format 1, or fitted before 2026-12-20): the ensemble method \
         needs them — refit the model with this build's `forewarn fit` (models/README.md), or run the seed's method \
         with `--predictor-method seed`"
    )]
    NoCycles,
    /// A member's phase matcher could not be built.
    #[error("recorded cycle {cycle}: {source}")]
    Phase {
        /// Cycle index.
        cycle: usize,
        /// The matcher's error.
        source: PhaseError,
    },
    /// A setting is out of range.
    #[error("ensemble setting {name} = {value} is out of range (finite and > 0)")]
    Setting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

/// One recorded cycle replayed on its own.
#[derive(Debug, Clone)]
struct Member {
    matcher: PhaseMatcher,
    /// The cycle's joint positions, n frames.
    positions: Vec<Pose>,
    /// `positions[n − 1] − positions[0]`: the shift of one lap (continuation into the next).
    lap: [f64; NUM_CHANNELS],
    /// Ring of the matched phases of the last `tempo_lag + 1` slots.
    phases: Vec<usize>,
    head: usize,
    count: usize,
    last: PhaseMatch,
}

impl Member {
    /// Position at fractional cycle frame `x ≥ 0`, continuing past the end into the next lap
    /// (flattened, `3j + v`).
    #[inline]
    fn position_at(&self, x: f64, out: &mut [f64; NUM_CHANNELS]) {
        let n = self.positions.len();
        let last = n.saturating_sub(1) as f64;
        let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
        // laps past the end (at most a few: the horizon is shorter than a cycle in a sane model)
        let laps = if last > 0.0 && x > last { ((x / last).ceil() - 1.0).clamp(0.0, 8.0) } else { 0.0 };
        let x = (x - laps * last).min(last);
        // truncation = floor for x ≥ 0
        let i0 = (x as usize).min(n.saturating_sub(1));
        let i1 = (i0 + 1).min(n.saturating_sub(1));
        let t = x - i0 as f64;
        let (Some(a), Some(b)) = (self.positions.get(i0), self.positions.get(i1)) else { return };
        let (a, b) = (a.as_flattened(), b.as_flattened());
        for c in 0..NUM_CHANNELS {
            out[c] = a[c] + t * (b[c] - a[c]) + laps * self.lap[c];
        }
    }

    /// The person's tempo in this cycle: matched-phase advance per slot over the ring.
    fn tempo(&self, lag: usize) -> f64 {
        if lag == 0 || self.count <= lag {
            return 1.0;
        }
        let len = self.phases.len();
        let now = self.phases.get(self.head).copied().unwrap_or(0);
        let old = self.phases.get((self.head + len - lag) % len).copied().unwrap_or(0);
        let n = self.positions.len().max(1);
        let fwd = (now + n - old % n) % n;
        // a backward step (or a re-localisation more than half a cycle ahead) counts as slow
        let adv = if fwd > n / 2 { 0.0 } else { fwd as f64 };
        (adv / lag as f64).clamp(0.5, 2.0)
    }
}

/// The run-time replay ensemble (see the module doc).
#[derive(Debug, Clone)]
pub struct Ensemble {
    members: Vec<Member>,
    horizon: usize,
    tempo_lag: usize,
    /// `g_h` for h = 1..=k.
    gain: Vec<f64>,
    floor_step_m: f64,
    sigma_scale: f64,
    /// Weighted first and second moments per step, flattened (`3j + v`).
    m1: Vec<[f64; NUM_CHANNELS]>,
    m2: Vec<[f64; NUM_CHANNELS]>,
    weights: Vec<f64>,
}

impl Ensemble {
    /// One member per recorded cycle of `model`, each with the fast phase matcher (`phase`'s
    /// settings, the band narrowed to fit a short cycle), and every buffer sized.
    ///
    /// # Errors
    /// [`EnsembleError::NoCycles`] for a model without recorded cycles; a member's matcher error;
    /// an out-of-range setting.
    pub fn new(model: &Model, phase: &PhaseSettings, s: &EnsembleSettings) -> Result<Self, EnsembleError> {
        for (name, value) in [("tau_s", s.tau_s), ("tempo_s", s.tempo_s), ("floor_mps", s.floor_mps)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnsembleError::Setting { name, value });
            }
        }
        if model.cycles.is_empty() {
            return Err(EnsembleError::NoCycles);
        }
        let rate = model.rate_hz;
        let k = model.horizon;
        let tempo_lag = ((s.tempo_s * rate).round() as usize).max(1);
        let mut members = Vec::with_capacity(model.cycles.len());
        for (ci, c) in model.cycles.iter().enumerate() {
            let angles: Vec<Angles> = c.iter().map(skeleton::angles).collect();
            let n = angles.len();
            let mut ps = phase.clone();
            ps.mode = PhaseMode::Fast;
            ps.band_half_width = ps.band_half_width.min(n.saturating_sub(1) / 2).max(1);
            ps.band_behind = ps.band_behind.min(2 * ps.band_half_width);
            // a member re-localises every RELOCALIZE_ROWS coarse rows (every coarse row while its
            // match is poor), its coarse rows staggered against the other members'
            ps.relocalize_every = ps.coarse_step * RELOCALIZE_ROWS;
            let matcher = PhaseMatcher::for_reference(&angles, model.window, &ps)
                .map_err(|source| EnsembleError::Phase { cycle: ci, source })?
                .staggered(ci);
            let mut lap = [0.0; NUM_CHANNELS];
            if let (Some(first), Some(last)) = (c.first(), c.last()) {
                for (l, (b, a)) in lap.iter_mut().zip(last.as_flattened().iter().zip(first.as_flattened())) {
                    *l = b - a;
                }
            }
            members.push(Member {
                matcher,
                positions: c.clone(),
                lap,
                phases: vec![0; tempo_lag + 1],
                head: 0,
                count: 0,
                last: PhaseMatch::NONE,
            });
        }
        let tau = s.tau_s * rate;
        let gain = (1..=k).map(|h| tau * (1.0 - (-(h as f64) / tau).exp())).collect();
        let c = members.len();
        Ok(Self {
            members,
            horizon: k,
            tempo_lag,
            gain,
            floor_step_m: s.floor_mps / rate,
            sigma_scale: model.ensemble_sigma_scale,
            m1: vec![[0.0; NUM_CHANNELS]; k],
            m2: vec![[0.0; NUM_CHANNELS]; k],
            weights: vec![0.0; c],
        })
    }

    /// Number of members (recorded cycles).
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// True without members (never, once built).
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Frames of member `i`'s cycle (0 for an unknown member).
    pub fn cycle_len(&self, i: usize) -> usize {
        self.members.get(i).map_or(0, |m| m.positions.len())
    }

    /// Forget all history.
    ///
    /// # Allocation
    /// None.
    pub fn reset(&mut self) {
        for m in &mut self.members {
            m.matcher.reset();
            m.head = 0;
            m.count = 0;
            m.last = PhaseMatch::NONE;
        }
    }

    /// Takes in the newest slot of `window` (after every push to it): each member's phase step.
    ///
    /// # Allocation
    /// None.
    pub fn observe(&mut self, window: &AngleWindow) {
        for m in &mut self.members {
            m.matcher.observe(window);
            let pm = m.matcher.current();
            m.last = pm;
            if pm.quality != MatchQuality::None {
                let len = m.phases.len().max(1);
                m.head = (m.head + 1) % len;
                if let Some(slot) = m.phases.get_mut(m.head) {
                    *slot = pm.phase;
                }
                m.count = m.count.saturating_add(1);
            }
        }
    }

    /// The best member's match (lowest cost), and its index; `PhaseMatch::NONE` before any.
    pub fn best_match(&self) -> (usize, PhaseMatch) {
        let mut best = (0, PhaseMatch::NONE);
        for (i, m) in self.members.iter().enumerate() {
            let better = match (m.last.quality, best.1.quality) {
                (MatchQuality::None, _) => false,
                (_, MatchQuality::None) => true,
                (MatchQuality::Good, MatchQuality::Poor) => true,
                (MatchQuality::Poor, MatchQuality::Good) => false,
                _ => m.last.cost < best.1.cost,
            };
            if better {
                best = (i, m.last);
            }
        }
        best
    }

    /// Writes the forecast for the next `k` slots after the slot pose `now` (`prev`: the slot
    /// before it) into `poses[1..=k]` and the spreads into `sigma[1..=k]` (index 0 is left to
    /// the caller: the anchor). Returns the best member, its match, and whether a forecast was
    /// written (false when no member matches well: the caller then answers conservatively).
    ///
    /// # Allocation
    /// None.
    pub fn forecast(
        &mut self,
        now: &Pose,
        prev: &Pose,
        poses: &mut [Pose],
        sigma: &mut [[f64; NUM_JOINTS]],
    ) -> (usize, PhaseMatch, bool) {
        let (bi, best) = self.best_match();
        if best.quality != MatchQuality::Good {
            return (bi, best, false);
        }
        let k = self.horizon;
        let mut total = 0.0;
        let mut good = 0usize;
        for (w, m) in self.weights.iter_mut().zip(&self.members) {
            *w = if m.last.quality == MatchQuality::Good && m.last.cost.is_finite() {
                good += 1;
                1.0 / (m.last.cost * m.last.cost + 1e-6)
            } else {
                0.0
            };
            total += *w;
        }
        if !(total > 0.0 && total.is_finite()) {
            return (bi, best, false);
        }
        self.weights.iter_mut().for_each(|w| *w /= total);
        // member replays, accumulated as weighted first and second moments (one pass; the
        // positions are metres near the cell origin, so Σw·x² − (Σw·x)² loses nothing that
        // matters at the millimetre scale of a spread)
        let (now_f, prev_f) = (now.as_flattened(), prev.as_flattened());
        for (a, b) in self.m1.iter_mut().zip(self.m2.iter_mut()) {
            *a = [0.0; NUM_CHANNELS];
            *b = [0.0; NUM_CHANNELS];
        }
        let mut base = [0.0; NUM_CHANNELS];
        let mut before = [0.0; NUM_CHANNELS];
        let mut at = [0.0; NUM_CHANNELS];
        let mut c0 = [0.0; NUM_CHANNELS];
        let mut dv = [0.0; NUM_CHANNELS];
        for (m, &w) in self.members.iter().zip(&self.weights) {
            if w == 0.0 {
                continue;
            }
            let phi = m.last.phase as f64;
            let rate = m.tempo(self.tempo_lag);
            m.position_at(phi, &mut base);
            // the cycle's own velocity at φ (forward difference at its first frame)
            if phi >= 1.0 {
                m.position_at(phi - 1.0, &mut before);
            } else {
                m.position_at(phi + 1.0, &mut at);
                for ch in 0..NUM_CHANNELS {
                    before[ch] = 2.0 * base[ch] - at[ch];
                }
            }
            // p(t+h) = now − P(φ) + P(φ + r h) + g_h (v_obs − v_ref)
            for ch in 0..NUM_CHANNELS {
                c0[ch] = now_f[ch] - base[ch];
                dv[ch] = (now_f[ch] - prev_f[ch]) - (base[ch] - before[ch]);
            }
            for (h, ((a1, a2), g)) in self.m1.iter_mut().zip(self.m2.iter_mut()).zip(&self.gain).enumerate() {
                m.position_at(phi + rate * (h + 1) as f64, &mut at);
                for ch in 0..NUM_CHANNELS {
                    let o = c0[ch] + at[ch] + g * dv[ch];
                    a1[ch] += w * o;
                    a2[ch] += w * o * o;
                }
            }
        }
        // weighted mean and pooled per-axis standard deviation
        let c = good as f64;
        let bessel = c / (3.0 * (c - 1.0).max(1.0));
        for (s, (a1, a2)) in self.m1.iter().zip(&self.m2).enumerate().take(k) {
            let (Some(po), Some(so)) = (poses.get_mut(s + 1), sigma.get_mut(s + 1)) else { break };
            let floor = self.floor_step_m * (s + 1) as f64;
            for j in 0..NUM_JOINTS {
                let mut var = 0.0;
                for v in 0..3 {
                    let mean = a1[3 * j + v];
                    po[j][v] = mean;
                    var += (a2[3 * j + v] - mean * mean).max(0.0);
                }
                so[j] = (self.sigma_scale * (var * bessel).sqrt()).max(floor);
            }
        }
        (bi, best, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phase::PhaseSettings;

    fn model_with_cycles(cycles: Vec<Vec<Pose>>) -> Model {
        let mut m = crate::predict::testkit::task_model(30.0, 3.0, 1.0, 0.5);
        m.cycles = cycles;
        m
    }

    #[test]
    fn a_model_without_cycles_is_refused_with_the_refit_hint() {
        let m = model_with_cycles(Vec::new());
        let e = Ensemble::new(&m, &PhaseSettings::for_model(&m, PhaseMode::Fast), &EnsembleSettings::default()).unwrap_err();
        assert_eq!(e, EnsembleError::NoCycles);
        assert!(e.to_string().contains("forewarn fit") && e.to_string().contains("--predictor-method seed"), "{e}");
    }

    /// Streams `truth` slot by slot through an ensemble and returns the median error of the
    /// forecast `k` slots ahead (summed over joints) and the smallest σ / floor ratio seen.
    fn stream(e: &mut Ensemble, truth: &[Pose], window: usize, k: usize) -> (f64, f64) {
        let mut win = AngleWindow::new(window);
        let mut poses = vec![[[0.0; 3]; NUM_JOINTS]; k + 1];
        let mut sigma = vec![[0.0; NUM_JOINTS]; k + 1];
        let mut errs = Vec::new();
        let mut floor_ratio = f64::INFINITY;
        let first = truth[0];
        let padded: Vec<Pose> = std::iter::repeat_n(first, window).chain(truth.iter().copied()).collect();
        for t in 0..padded.len() {
            win.push(&skeleton::flat_angles(&padded[t]));
            e.observe(&win);
            if t < window || t + k >= padded.len() {
                continue;
            }
            let prev = padded[t - 1];
            if e.forecast(&padded[t], &prev, &mut poses, &mut sigma).2 {
                errs.push(skeleton::see(&poses[k], &padded[t + k]));
                for s in 1..=k {
                    let floor = e.floor_step_m * s as f64;
                    floor_ratio = floor_ratio.min(sigma[s].iter().fold(f64::INFINITY, |a, b| a.min(*b)) / floor);
                }
            }
        }
        errs.sort_by(f64::total_cmp);
        (errs.get(errs.len() / 2).copied().unwrap_or(f64::INFINITY), floor_ratio)
    }

    #[test]
    fn follows_the_recorded_cycle_that_matches_far_better_than_their_mean() {
        // two recorded cycles of a forward reach from the task's rest pose: one reaches 0.5 m,
        // the other 0.2 m. Streaming the long reach, the cost-weighted ensemble must follow it
        // far better than the replay of the two cycles' mean, and never drop below its floor.
        let base = crate::predict::testkit::task_pose(0.0, 1.0);
        let reach = |amp: f64| -> Vec<Pose> {
            (0..40)
                .map(|i| {
                    let a = amp * (i as f64 / 39.0 * std::f64::consts::PI).sin();
                    let mut p = base;
                    p[8][1] += 0.4 * a;
                    p[9][1] += a;
                    p[9][2] += 0.3 * a;
                    p
                })
                .collect()
        };
        let (long, short) = (reach(0.5), reach(0.2));
        let mean: Vec<Pose> = long
            .iter()
            .zip(&short)
            .map(|(a, b)| {
                let mut m = *a;
                for j in 0..NUM_JOINTS {
                    for v in 0..3 {
                        m[j][v] = 0.5 * (a[j][v] + b[j][v]);
                    }
                }
                m
            })
            .collect();
        let k = 5;
        let mut two = model_with_cycles(vec![long.clone(), short]);
        let mut one = model_with_cycles(vec![mean]);
        for m in [&mut two, &mut one] {
            m.window = 15;
            m.horizon = k;
        }
        let ps = PhaseSettings { poor_cost: 10.0, ..PhaseSettings::for_model(&two, PhaseMode::Fast) };
        let mut e2 = Ensemble::new(&two, &ps, &EnsembleSettings::default()).unwrap();
        let mut e1 = Ensemble::new(&one, &ps, &EnsembleSettings::default()).unwrap();
        let (err2, floor2) = stream(&mut e2, &long, 15, k);
        let (err1, _) = stream(&mut e1, &long, 15, k);
        assert!(err2.is_finite() && err1.is_finite(), "{err2} {err1}");
        assert!(err2 < 0.5 * err1, "ensemble {err2} m vs mean-cycle replay {err1} m");
        assert!(floor2 >= 1.0 - 1e-9, "σ below the floor: ratio {floor2}");
    }

    #[test]
    fn positions_continue_past_the_cycle_end_without_a_jump() {
        // a cycle that walks 1 m in x: past its end the next lap starts where it ended
        let c: Vec<Pose> = (0..11).map(|t| [[0.1 * t as f64, 0.0, 1.0]; NUM_JOINTS]).collect();
        let m = model_with_cycles(vec![c]);
        let e = Ensemble::new(&m, &PhaseSettings::for_model(&m, PhaseMode::Fast), &EnsembleSettings::default()).unwrap();
        let mut p = [0.0; NUM_CHANNELS];
        for (x, want) in [(0.0, 0.0), (5.5, 0.55), (10.0, 1.0), (12.0, 1.2), (25.0, 2.5)] {
            e.members[0].position_at(x, &mut p);
            assert!((p[9] - want).abs() < 1e-12, "x = {x}: {} vs {want}", p[9]);
        }
    }
}
