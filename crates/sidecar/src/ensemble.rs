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
//! 1. finds its phase in its cycle with the fast matcher's banded streaming DTW step (the
//!    recurrence and band of [`PhaseMatcher`], the matcher the seed predictor uses). Only the
//!    re-localisation is shared: one full fast matcher runs on the medoid cycle (least summed
//!    DTW cost to the others), and every cycle is aligned to it once at construction (global
//!    DTW on at most 256 samples per cycle); a member's band follows its own match and is
//!    re-anchored at the shared match mapped into its cycle when the shared matcher
//!    re-localises, when the member's match drifts more than B frames from that mapped phase,
//!    or before its first match;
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
//! Measured (`forewarn eval`, docs/eval.md, 2026-12-23, this design): on the shared HDM05 set,
//! median SEE at 0.5 s 1.328 m leave-one-out and 1.384 m on held-out people (1.327 and 1.377 m
//! with one full matcher per member, 2026-12-20), against 2.060 m for constant velocity,
//! 2.285 m for zero velocity and 2.25–2.28 m for the seed's method, which stays selectable
//! (`predictor.method = "seed"`) and is reported next to it. Held-out coverage of the spread
//! z1/z2/z3 0.857/0.976/0.996 (0.858/0.976/0.996 before).
//!
//! # Cost
//! Per slot: the shared matcher's step (one band of `2B + 1` distances, a coarse row every
//! `coarse_step` slots, its coarse search), then per member one banded step (`2B + 1`
//! distances of 30 channels, the same [`crate::phase::BandRows`] step as the shared matcher's;
//! no coarse rows or searches of its own); per forecast and member with at least
//! [`MIN_WEIGHT_SHARE`] of the weight, `k` interpolated poses from a precomputed f32 position
//! table folded into weighted f32 moments (AVX2 when available).
//! `benches/predict.rs` (nine members at the paper's settings, 2026-12-24, benches/README.md):
//! `predict/step_ensemble` is 1.8–2.1× the seed's `predict/step` in thread CPU (21–22 against
//! 10.2–11.6 µs, quiet 2-core machine, three runs; 3.6–4.4× before in the same session). The
//! replays are a quarter of the step, the ten band steps another quarter.
//!
//! # Allocation
//! Everything in [`Ensemble::new`]; `observe`, `forecast` and `reset` allocate nothing and
//! cannot panic.

use crate::model::Model;
use crate::phase::{
    AngleWindow, BandRows, MatchQuality, PAD, PhaseError, PhaseMatch, PhaseMatcher, PhaseMode, PhaseSettings, cyc_diff, dist,
    to_padded,
};
use crate::skeleton::{self, Angles, NUM_CHANNELS, NUM_JOINTS, Pose};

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
    /// The cycle's joint angles, padded f32 frames (`n × PAD`, the phase matcher's layout).
    frames: Vec<f32>,
    /// Frames of the cycle.
    n: usize,
    /// Shared-reference phase → this cycle's frame (the construction-time alignment).
    map: Vec<u32>,
    /// Joint positions at integer cycle frames `0 .. n + 2k + 2`, padded to [`PAD`] channels
    /// (`3j + v`): the cycle, then its continuation into the next laps (see
    /// [`Member::position_at`]), so that a replay step is one linear interpolation.
    table: Vec<f32>,
    /// Rows of `table`.
    table_rows: usize,
    /// The member's band: start (cycle frame of cell 0), accumulated discounted cost and path
    /// length per cell, whether it holds a path.
    band_start: usize,
    band: BandRows,
    /// B of this member's band (the fast matcher's half-width, narrowed to fit its cycle) and
    /// the cells behind the expected position.
    half: usize,
    behind: usize,
    seeded: bool,
    /// Ring of the matched phases of the last `tempo_lag + 1` slots.
    phases: Vec<usize>,
    head: usize,
    count: usize,
    last: PhaseMatch,
}

impl Member {
    /// A member on its cycle's `frames` (`PAD` floats a frame), its phase map and position
    /// table, with the fast matcher's band geometry narrowed to fit the cycle.
    fn new(frames: Vec<f32>, map: Vec<u32>, table: Vec<f32>, table_rows: usize, phase: &PhaseSettings, tempo_lag: usize) -> Self {
        let n = frames.len() / PAD;
        let half = phase.band_half_width.min(n.saturating_sub(1) / 2).max(1);
        let behind = phase.band_behind.min(2 * half);
        let w = (2 * half + 1).min(n);
        Member {
            frames,
            n,
            map,
            table,
            table_rows,
            band_start: 0,
            band: BandRows::new(w),
            half,
            behind,
            seeded: false,
            phases: vec![0; tempo_lag + 1],
            head: 0,
            count: 0,
            last: PhaseMatch::NONE,
        }
    }

    /// Position at fractional cycle frame `x ≥ 0`, continuing past the end into the next lap
    /// (flattened, `3j + v`): within the cycle linear between frames; past its end the next
    /// repetition, shifted by the lap `P(n − 1) − P(0)` so that the path stays continuous (at
    /// most eight laps, then held). Reads the precomputed table; beyond it, held at its end.
    #[inline]
    fn position_at(&self, x: f64, out: &mut [f64; NUM_CHANNELS]) {
        let last = self.table_rows.saturating_sub(1);
        let x = if x.is_finite() { x.clamp(0.0, last as f64) } else { 0.0 };
        // truncation = floor for x ≥ 0
        let i0 = (x as usize).min(last);
        let i1 = (i0 + 1).min(last);
        let t = x - i0 as f64;
        let (Some(a), Some(b)) =
            (self.table.get(i0 * PAD..i0 * PAD + NUM_CHANNELS), self.table.get(i1 * PAD..i1 * PAD + NUM_CHANNELS))
        else {
            return;
        };
        for c in 0..NUM_CHANNELS {
            let (a, b) = (f64::from(a[c]), f64::from(b[c]));
            out[c] = a + t * (b - a);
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
        let n = self.n.max(1);
        let fwd = (now + n - old % n) % n;
        // a backward step (or a re-localisation more than half a cycle ahead) counts as slow
        let adv = if fwd > n / 2 { 0.0 } else { fwd as f64 };
        (adv / lag as f64).clamp(0.5, 2.0)
    }

    fn reset(&mut self) {
        self.seeded = false;
        self.head = 0;
        self.count = 0;
        self.last = PhaseMatch::NONE;
    }

    /// One step of the member's band (the fast matcher's discounted recurrence and band
    /// geometry, see [`crate::phase`]). The band follows the member's own match (expected
    /// position: match + 1) as the fast matcher's does; it is re-anchored on `mapped`, the
    /// shared match mapped into this cycle, when the shared matcher re-localised, when the own
    /// match has drifted more than B frames from it, or when the member has no match yet — the
    /// shared matcher's coarse search stands in for the member's own. A band that no longer
    /// overlaps the previous one continues the previous best path: every cell starts from its
    /// discounted state.
    fn refine(&mut self, x: &[f32; PAD], mapped: usize, ctx: &RefineCtx) {
        let RefineCtx { gamma, window, poor, reloc } = *ctx;
        let n = self.n.max(1);
        let w = self.band.width();
        let follow = self.seeded && !reloc && crate::phase::cyclic_distance(self.last.phase, mapped, n) <= self.half;
        let centre = if follow { (self.last.phase + 1) % n } else { mapped % n };
        let start = (centre + n - self.behind % n) % n;
        let delta = cyc_diff(start, self.band_start, n);
        // at least one cell keeps a predecessor: δ in [1 − w, w]
        let overlap = self.seeded && (1 - w as isize..=w as isize).contains(&delta);
        // a jump (or a first row: nothing accumulated) starts every cell from the best
        // previous state, discounted
        let carry = (!overlap).then(|| {
            if !self.seeded {
                return (0.0, 0.0);
            }
            let mut b = (f32::INFINITY, 0.0f32);
            for (d, p) in self.band.prev_d.iter().zip(&self.band.prev_p) {
                if *d < b.0 {
                    b = (*d, *p);
                }
            }
            if b.0.is_finite() { (gamma * b.0, gamma * b.1) } else { (0.0, 0.0) }
        });
        let best = self.band.step(x, &self.frames, n, start, delta, gamma, carry);
        self.band_start = start;
        match best {
            Some((q, d, p)) => {
                let phase = (start + q) % n;
                let cost = f64::from(d) / f64::from(p.max(1.0));
                let quality = MatchQuality::of(cost, poor);
                self.seeded = true;
                self.last =
                    PhaseMatch { index: window - 1 + (phase + 1) % n, phase, cost, quality, relocalized: reloc || !follow };
            }
            None => {
                self.seeded = false;
                self.last = PhaseMatch::NONE;
            }
        }
    }
}

/// What every member's refinement step shares (per frame).
#[derive(Debug, Clone, Copy)]
struct RefineCtx {
    /// Discount of the recurrence.
    gamma: f32,
    /// l (for the reported extended index).
    window: usize,
    /// Poor-match threshold.
    poor: f64,
    /// The shared matcher re-localised on this frame.
    reloc: bool,
}

/// Global DTW (both ends anchored, symmetric1) of two sequences of padded frames; returns the
/// accumulated cost per aligned pair and, when `path` is given, fills it with the warping
/// path's (i, j) pairs from the start. Construction-time only (allocates `|a| × |b|` cells).
fn align(a: &[f32], b: &[f32], path: Option<&mut Vec<(usize, usize)>>) -> f64 {
    let (ni, nj) = (a.len() / PAD, b.len() / PAD);
    if ni == 0 || nj == 0 {
        return f64::INFINITY;
    }
    let mut acc = vec![(0.0f32, 0.0f32); ni * nj];
    let mut xa = [0.0f32; PAD];
    for i in 0..ni {
        xa.copy_from_slice(&a[i * PAD..(i + 1) * PAD]);
        for j in 0..nj {
            let d = dist(&xa, &b[j * PAD..(j + 1) * PAD]);
            let best = match (i, j) {
                (0, 0) => (0.0, 0.0),
                (0, _) => acc[j - 1],
                (_, 0) => acc[(i - 1) * nj],
                _ => {
                    let (dg, up, lf) = (acc[(i - 1) * nj + j - 1], acc[(i - 1) * nj + j], acc[i * nj + j - 1]);
                    let b = if up.0 < dg.0 { up } else { dg };
                    if lf.0 < b.0 { lf } else { b }
                }
            };
            acc[i * nj + j] = (best.0 + d, best.1 + 1.0);
        }
    }
    let (d, p) = acc[ni * nj - 1];
    if let Some(path) = path {
        path.clear();
        let (mut i, mut j) = (ni - 1, nj - 1);
        path.push((i, j));
        while i > 0 || j > 0 {
            (i, j) = if i == 0 {
                (0, j - 1)
            } else if j == 0 {
                (i - 1, 0)
            } else {
                let (dg, up, lf) = (acc[(i - 1) * nj + j - 1].0, acc[(i - 1) * nj + j].0, acc[i * nj + j - 1].0);
                if dg <= up && dg <= lf {
                    (i - 1, j - 1)
                } else if up <= lf {
                    (i - 1, j)
                } else {
                    (i, j - 1)
                }
            };
            path.push((i, j));
        }
        path.reverse();
    }
    f64::from(d) / f64::from(p.max(1.0))
}

/// Frames of a cycle of `n` frames sampled every `step` (its last frame always included).
fn sample_indices(n: usize, step: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).step_by(step.max(1)).collect();
    if v.last().is_some_and(|&l| l + 1 != n) {
        v.push(n - 1);
    }
    v
}

/// The replay of one member folded into the weighted moments of the displacement from the
/// anchor (`d_h = P(φ + r h) − P(φ) + g_h·dv`, 32 lanes per step), in f32: eight lanes per
/// AVX2 operation. For displacements up to a metre the moments' rounding is below 1e-6 m² on
/// Σw·d²: under 1 mm of spread where the members agree exactly, and 0.03 mm at a 1 cm spread.
#[allow(clippy::too_many_arguments)] // one member's replay: its state, the step gains, the moments
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn replay_into(
    table: &[f32],
    phi: f64,
    rate: f64,
    base: &[f32; PAD],
    dv: &[f32; PAD],
    gain: &[f64],
    w: f32,
    m1: &mut [[f32; PAD]],
    m2: &mut [[f32; PAD]],
) {
    let rows = table.len() / PAD;
    let last = rows.saturating_sub(1);
    for (h, ((a1, a2), g)) in m1.iter_mut().zip(m2.iter_mut()).zip(gain).enumerate() {
        let x = (phi + rate * (h + 1) as f64).clamp(0.0, last as f64);
        let i0 = (x as usize).min(last);
        let i1 = (i0 + 1).min(last);
        let t = (x - i0 as f64) as f32;
        let g = *g as f32;
        let (Some(a), Some(b)) = (table.get(i0 * PAD..(i0 + 1) * PAD), table.get(i1 * PAD..(i1 + 1) * PAD)) else {
            return;
        };
        for ch in 0..PAD {
            let o = a[ch] + t * (b[ch] - a[ch]) - base[ch] + g * dv[ch];
            a1[ch] += w * o;
            a2[ch] += w * o * o;
        }
    }
}

/// The run-time replay ensemble (see the module doc).
#[derive(Debug, Clone)]
pub struct Ensemble {
    /// The fast phase matcher on the shared reference (the medoid cycle).
    shared: PhaseMatcher,
    /// Index of the member whose cycle is the shared reference.
    medoid: usize,
    members: Vec<Member>,
    gamma: f32,
    window: usize,
    poor_cost: f64,
    x32: [f32; PAD],
    horizon: usize,
    tempo_lag: usize,
    /// `g_h` for h = 1..=k.
    gain: Vec<f64>,
    floor_step_m: f64,
    sigma_scale: f64,
    /// Weighted first and second moments of the displacement from the anchor per step,
    /// flattened (`3j + v`), padded.
    m1: Vec<[f32; PAD]>,
    m2: Vec<[f32; PAD]>,
    weights: Vec<f64>,
}

/// A member whose weight share is below this is not replayed (its share goes to the others):
/// the mean moves by at most this share times the member's distance from it, far below the
/// millimetre (1/cost² weights make such a member's cost ≥ 30× the best one's).
pub const MIN_WEIGHT_SHARE: f64 = 1e-3;

impl Ensemble {
    /// One member per recorded cycle of `model`, the shared phase matcher on the medoid cycle
    /// (`phase`'s settings, the band narrowed to fit a short cycle), every cycle's alignment to
    /// it, and every buffer sized.
    ///
    /// # Errors
    /// [`EnsembleError::NoCycles`] for a model without recorded cycles; the matcher's error;
    /// an out-of-range setting.
    pub fn new(model: &Model, phase: &PhaseSettings, s: &EnsembleSettings) -> Result<Self, EnsembleError> {
        for (name, value) in [("tau_s", s.tau_s), ("tempo_s", s.tempo_s), ("floor_mps", s.floor_mps)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnsembleError::Setting { name, value });
            }
        }
        let cycles: Vec<&Vec<Pose>> = model.cycles.iter().collect();
        if cycles.is_empty() {
            return Err(EnsembleError::NoCycles);
        }
        if let Some(ci) = cycles.iter().position(|c| c.is_empty()) {
            let source = PhaseError::EmptyModel { reference: 0, window: model.window };
            return Err(EnsembleError::Phase { cycle: ci, source });
        }
        let rate = model.rate_hz;
        let k = model.horizon;
        let tempo_lag = ((s.tempo_s * rate).round() as usize).max(1);
        let frames = padded_angles(&cycles);
        // alignment resolution: at most 256 samples per cycle (bounded construction cost)
        let longest = cycles.iter().map(|c| c.len()).max().unwrap_or(1);
        let step = longest.div_ceil(256).max(1);
        let idx: Vec<Vec<usize>> = cycles.iter().map(|c| sample_indices(c.len(), step)).collect();
        let sampled: Vec<Vec<f32>> = frames
            .iter()
            .zip(&idx)
            .map(|(f, ix)| ix.iter().flat_map(|&i| f[i * PAD..(i + 1) * PAD].iter().copied()).collect())
            .collect();
        let c = cycles.len();
        let medoid = medoid_of(&sampled);
        let n_ref = cycles[medoid].len();
        let ref_angles: Vec<Angles> = cycles[medoid].iter().map(skeleton::angles).collect();
        let mut ps = phase.clone();
        ps.mode = PhaseMode::Fast;
        ps.band_half_width = ps.band_half_width.min(n_ref.saturating_sub(1) / 2).max(1);
        ps.band_behind = ps.band_behind.min(2 * ps.band_half_width);
        let shared = PhaseMatcher::for_reference(&ref_angles, model.window, &ps)
            .map_err(|source| EnsembleError::Phase { cycle: medoid, source })?;
        let mut members = Vec::with_capacity(c);
        let mut path = Vec::new();
        let rows = |n: usize| n + 2 * k + 2;
        for (ci, cyc) in cycles.iter().enumerate() {
            let n = cyc.len();
            // shared phase → member frame
            let map: Vec<u32> = if ci == medoid {
                (0..n_ref as u32).collect()
            } else {
                align(&sampled[medoid], &sampled[ci], Some(&mut path));
                phase_map(&path, &idx[medoid], &idx[ci], n_ref, n)
            };
            let table = position_table(cyc, rows(n));
            members.push(Member::new(frames[ci].clone(), map, table, rows(n), phase, tempo_lag));
        }
        let tau = s.tau_s * rate;
        let gain = (1..=k).map(|h| tau * (1.0 - (-(h as f64) / tau).exp())).collect();
        let poor_cost = ps.poor_cost;
        Ok(Self {
            shared,
            medoid,
            gamma: (1.0 - 1.0 / ps.memory.max(2) as f64) as f32,
            window: model.window.max(1),
            poor_cost,
            x32: [0.0; PAD],
            members,
            horizon: k,
            tempo_lag,
            gain,
            floor_step_m: s.floor_mps / rate,
            sigma_scale: model.ensemble_sigma_scale,
            m1: vec![[0.0; PAD]; k],
            m2: vec![[0.0; PAD]; k],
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
        self.members.get(i).map_or(0, |m| m.n)
    }

    /// The member whose cycle the shared phase matcher tracks (the medoid of the cycles).
    pub fn reference_member(&self) -> usize {
        self.medoid
    }

    /// Forget all history.
    ///
    /// # Allocation
    /// None.
    pub fn reset(&mut self) {
        self.shared.reset();
        for m in &mut self.members {
            m.reset();
        }
    }

    /// Takes in the newest slot of `window` (after every push to it): the shared matcher's
    /// step, then each member's band step (see `Member::refine`).
    ///
    /// # Allocation
    /// None.
    pub fn observe(&mut self, window: &AngleWindow) {
        let Some(x) = window.get(0) else { return };
        self.shared.observe(window);
        let sm = self.shared.current();
        if sm.quality == MatchQuality::None {
            for m in &mut self.members {
                m.seeded = false;
                m.last = PhaseMatch::NONE;
            }
            return;
        }
        to_padded(x, &mut self.x32);
        let x = self.x32;
        let ctx = RefineCtx { gamma: self.gamma, window: self.window, poor: self.poor_cost, reloc: sm.relocalized };
        for m in &mut self.members {
            let mapped = m.map.get(sm.phase).map_or(0, |&v| v as usize);
            m.refine(&x, mapped, &ctx);
            let pm = m.last;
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
        let Some(good) = self.weigh_members() else { return (bi, best, false) };
        self.accumulate_replays(now, prev);
        self.write_moments(now, good, poses, sigma);
        (bi, best, true)
    }

    /// Sets each member's weight from its match cost (`1 / (cost² + 1e-6)`, 0 for a member
    /// without a good match), drops those below `MIN_WEIGHT_SHARE` of the total and normalises
    /// the rest to sum 1. Returns how many members matched well, or `None` when no weight is
    /// left.
    fn weigh_members(&mut self) -> Option<usize> {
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
            return None;
        }
        // members below MIN_WEIGHT_SHARE are not replayed; their share goes to the others
        let mut kept = 0.0;
        for w in self.weights.iter_mut() {
            if *w < MIN_WEIGHT_SHARE * total {
                *w = 0.0;
            }
            kept += *w;
        }
        self.weights.iter_mut().for_each(|w| *w /= kept);
        Some(good)
    }

    /// The weighted members' replays as displacements from the anchor `now`, accumulated as
    /// weighted first and second moments in `m1`/`m2` in one pass (f32, see `replay_into` for
    /// what the rounding costs).
    fn accumulate_replays(&mut self, now: &Pose, prev: &Pose) {
        let (now_f, prev_f) = (now.as_flattened(), prev.as_flattened());
        for (a, b) in self.m1.iter_mut().zip(self.m2.iter_mut()) {
            *a = [0.0; PAD];
            *b = [0.0; PAD];
        }
        let mut base = [0.0; NUM_CHANNELS];
        let mut before = [0.0; NUM_CHANNELS];
        let mut at = [0.0; NUM_CHANNELS];
        let mut base_p = [0.0f32; PAD];
        let mut dv = [0.0f32; PAD];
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
            // p(t+h) − now = P(φ + r h) − P(φ) + g_h (v_obs − v_ref)
            for ch in 0..NUM_CHANNELS {
                base_p[ch] = base[ch] as f32;
                dv[ch] = ((now_f[ch] - prev_f[ch]) - (base[ch] - before[ch])) as f32;
            }
            replay_into(&m.table, phi, rate, &base_p, &dv, &self.gain, w as f32, &mut self.m1, &mut self.m2);
        }
    }

    /// From the moments: the weighted mean pose `now + Σw·d` into `poses[1..=k]` and the
    /// pooled per-axis standard deviation over the `good` members, scaled and floored, into
    /// `sigma[1..=k]`.
    fn write_moments(&self, now: &Pose, good: usize, poses: &mut [Pose], sigma: &mut [[f64; NUM_JOINTS]]) {
        let now_f = now.as_flattened();
        let c = good as f64;
        let bessel = c / (3.0 * (c - 1.0).max(1.0));
        for (s, (a1, a2)) in self.m1.iter().zip(&self.m2).enumerate().take(self.horizon) {
            let (Some(po), Some(so)) = (poses.get_mut(s + 1), sigma.get_mut(s + 1)) else { break };
            let floor = self.floor_step_m * (s + 1) as f64;
            // per lane, in f32 vectors: the weighted variance Σw·d² − (Σw·d)², never below 0
            let mut lane_var = [0.0f32; PAD];
            for ((lv, &m), &q) in lane_var.iter_mut().zip(a1).zip(a2) {
                let v = q - m * m;
                *lv = if v > 0.0 { v } else { 0.0 };
            }
            let mut var = [0.0f64; NUM_JOINTS];
            for (j, vj) in var.iter_mut().enumerate() {
                for v in 0..3 {
                    po[j][v] = now_f[3 * j + v] + f64::from(a1[3 * j + v]);
                    *vj += f64::from(lane_var[3 * j + v]);
                }
            }
            // a loop of its own, so that the square roots run two (or four) at a time
            for (o, vj) in so.iter_mut().zip(&var) {
                let sd = self.sigma_scale * (vj * bessel).sqrt();
                *o = if sd > floor { sd } else { floor };
            }
        }
    }
}

/// Every cycle's joint angles as padded f32 frames (`PAD` floats a frame).
fn padded_angles(cycles: &[&Vec<Pose>]) -> Vec<Vec<f32>> {
    let mut flat = [0.0f64; NUM_CHANNELS];
    let mut pad = [0.0f32; PAD];
    cycles
        .iter()
        .map(|c| {
            let mut v = Vec::with_capacity(c.len() * PAD);
            for p in c.iter() {
                skeleton::flatten_angles(&skeleton::angles(p), &mut flat);
                to_padded(&flat, &mut pad);
                v.extend_from_slice(&pad);
            }
            v
        })
        .collect()
}

/// The shared reference: the medoid cycle (least summed alignment cost to the others).
fn medoid_of(sampled: &[Vec<f32>]) -> usize {
    let c = sampled.len();
    let mut total = vec![0.0f64; c];
    for a in 0..c {
        for b in a + 1..c {
            let d = align(&sampled[a], &sampled[b], None);
            total[a] += d;
            total[b] += d;
        }
    }
    (0..c).fold(0, |m, i| if total[i] < total[m] { i } else { m })
}

/// The shared phase → a member's frame, from the alignment `path` of the medoid's samples
/// (`si`, frame indices) to the member's (`mi`): the mean member frame per medoid sample,
/// linear between samples, for each of the `n_ref` reference frames (at most `n − 1`).
fn phase_map(path: &[(usize, usize)], si: &[usize], mi: &[usize], n_ref: usize, n: usize) -> Vec<u32> {
    let mut sum = vec![0.0f64; si.len()];
    let mut cnt = vec![0usize; si.len()];
    for &(i, j) in path {
        sum[i] += mi[j] as f64;
        cnt[i] += 1;
    }
    let at: Vec<f64> = sum.iter().zip(&cnt).map(|(s, c)| s / (*c).max(1) as f64).collect();
    (0..n_ref)
        .map(|p| {
            // sample interval holding p, linear inside it
            let i = si.partition_point(|&f| f <= p).saturating_sub(1);
            let i1 = (i + 1).min(si.len() - 1);
            let span = si[i1].saturating_sub(si[i]).max(1) as f64;
            let t = if i1 == i { 0.0 } else { (p - si[i]) as f64 / span };
            let m = at[i] + t * (at[i1] - at[i]);
            (m.round() as usize).min(n - 1) as u32
        })
        .collect()
}

/// A member's position table, `rows` padded f32 frames: the cycle, then the next laps (period
/// n − 1 frames: its last frame is the next lap's first, each lap shifted by the cycle's
/// last − first displacement), at most eight laps, then held.
fn position_table(cyc: &[Pose], rows: usize) -> Vec<f32> {
    let n = cyc.len();
    let mut lap = [0.0; NUM_CHANNELS];
    if let (Some(first), Some(last)) = (cyc.first(), cyc.last()) {
        for (l, (b, a)) in lap.iter_mut().zip(last.as_flattened().iter().zip(first.as_flattened())) {
            *l = b - a;
        }
    }
    let period = n.saturating_sub(1);
    let mut table = Vec::with_capacity(rows * PAD);
    for i in 0..rows {
        let (laps, f) = if period == 0 {
            (0, 0)
        } else if i <= period {
            (0, i)
        } else {
            let laps = (i - 1) / period;
            if laps > 8 { (8, period) } else { (laps, i - laps * period) }
        };
        let p = cyc[f.min(n - 1)].as_flattened();
        for ch in 0..PAD {
            table.push(if ch < NUM_CHANNELS { (p[ch] + laps as f64 * lap[ch]) as f32 } else { 0.0 });
        }
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phase::PhaseSettings;

    fn model_with_cycles(cycles: Vec<Vec<Pose>>) -> Model {
        let mut m = crate::testkit::task_model(30.0, 3.0, 1.0, 0.5);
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
        let base = crate::testkit::task_pose(0.0, 1.0);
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
    fn members_of_other_durations_track_their_own_cycle_through_the_shared_match() {
        // three recordings of one reach at 36, 45 and 60 frames: the shared matcher runs on
        // one of them (the medoid), and each member's refined phase must follow its own cycle
        // while the 60-frame recording streams; that member must match best
        let base = crate::testkit::task_pose(0.0, 1.0);
        let reach = |n: usize| -> Vec<Pose> {
            (0..n)
                .map(|i| {
                    let u = i as f64 / (n - 1) as f64;
                    let a = 0.4 * (u * std::f64::consts::PI).sin() + 0.2 * (2.0 * u * std::f64::consts::PI).sin().max(0.0);
                    let mut p = base;
                    p[8][1] += 0.4 * a;
                    p[9][1] += a;
                    p[9][2] += 0.3 * a * u;
                    p
                })
                .collect()
        };
        let cycles = vec![reach(36), reach(45), reach(60)];
        let mut m = model_with_cycles(cycles.clone());
        m.window = 15;
        m.horizon = 5;
        let ps = PhaseSettings { poor_cost: 10.0, ..PhaseSettings::for_model(&m, PhaseMode::Fast) };
        let mut e = Ensemble::new(&m, &ps, &EnsembleSettings::default()).unwrap();
        assert_eq!(e.reference_member(), 1, "the middle duration is the medoid");
        let mut win = AngleWindow::new(m.window);
        let truth: Vec<Pose> = cycles[2].iter().chain(cycles[2].iter()).copied().collect();
        let mut worst = 0usize;
        for (t, p) in truth.iter().enumerate() {
            win.push(&skeleton::flat_angles(p));
            e.observe(&win);
            if (75..110).contains(&t) {
                let own = e.members[2].last;
                worst = worst.max(crate::phase::cyclic_distance(own.phase, t % 60, 60));
                assert_eq!(e.best_match().0, 2, "t = {t}: {:?}", e.best_match());
            }
        }
        assert!(worst <= 2, "member 2 off its own cycle by {worst} frames");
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
            // the table holds f32 positions: a few 1e-7 m of rounding at metres
            assert!((p[9] - want).abs() < 1e-6, "x = {x}: {} vs {want}", p[9]);
        }
    }
}
