//! Phase matching: where in the reference cycle is the person now?
//!
//! Input → output: the window of the last `l` observed frames in joint-angle space (an
//! [`AngleWindow`], fed one frame per model time step) → a [`PhaseMatch`]: the extended-reference
//! index matched by the newest frame, its phase in the cycle, the match cost (mean per-cell
//! distance along the warping path, radians) and a quality flag. Called by
//! [`crate::predict::Predictor`] once per resampled frame, and by the evaluation
//! (`eval::agreement`, which runs the fast and the exact matcher side by side).
//!
//! Frames are compared by the Euclidean distance of their 30 angle channels,
//! `d(x, r) = ‖x − r‖₂` (radians).
//!
//! # Exact mode (the seed's, §4.2.3)
//! Subsequence DTW of the last `l` frames `x_0 … x_{l−1}` against the whole extended reference
//! `r_0 … r_{L−1}` (`L = l + n`), **open begin and open end** in the reference, step pattern
//! *symmetric1*:
//!
//! ```text
//! D[0][j] = d(x_0, r_j)                                   (a path may start anywhere)
//! D[i][j] = d(x_i, r_j) + min(D[i−1][j−1], D[i−1][j], D[i][j−1])
//! end     = argmin_j D[l−1][j]                             (and may end anywhere)
//! cost    = D[l−1][end] / P[l−1][end]                      (P = cells on the chosen path)
//! ```
//!
//! The path length `P` is carried alongside `D`, so the reported cost is the mean distance per
//! aligned pair and does not depend on how fast the person moves relative to the reference.
//! Distances are cached: each new frame computes one row `d(x_new, r_·)` (`L × 30` flops) into a
//! ring of `l` rows (`l × L` f32, 2.6 MB at the paper settings); an update then runs the
//! recurrence with one rolling row of `D` and one of `P` (`l × L` cells, no distance work).
//! Cost per update at 60 Hz, l = 4 s, L = 2,700: 648,000 cells, about 1 ms on this class of
//! machine (see `benches/predict.rs`), against ≈ 8 ms for the naive version that recomputes the
//! distances; the distance row costs ≈ 10 µs per frame.
//!
//! # Fast mode (streaming, banded)
//! A streaming subsequence DTW with exponential forgetting, evaluated only in a band of
//! `w = 2B + 1` reference frames (B = 2/3 s by default) around the current match, over the **cyclic** reference
//! (index `j` wraps modulo `n`, which is what the extended reference stands for):
//!
//! ```text
//! D_t[j] = d(x_t, r_j) + min(γ·D_{t−1}[j−1], γ·D_{t−1}[j], D_t[j−1])     j in the band
//! P_t[j] = 1 + P of the chosen predecessor (γ-discounted the same way)     (path length)
//! γ      = 1 − 1/memory                         (memory = 1.5 l: the window, weighted to the recent)
//! band_t = [m_{t−1} + 1 − b, m_{t−1} + 1 − b + 2B]     (follows the match; b = B/2 behind)
//! m_t    = argmin_{j ∈ band_t} D_t[j],   cost_t = D_t[m_t] / P_t[m_t]
//! ```
//!
//! Cells outside the band count as +∞. Per frame this costs `w` distances and `w` cells
//! (≈ 2,500 flops at 60 Hz, B = 40), independent of `l` and of the reference length.
//!
//! **Re-localisation and warm start** (when the person starts over, skips, pauses, or the band
//! has settled in the wrong one of two similar stretches of the cycle): every `coarse_step`-th
//! frame (`s` ≈ rate/7.5, kept so that the window has 15–30 coarse rows: 8 at 60 Hz with
//! l = 4 s, 2 at 30 Hz with l = 1 s) adds one row to a *coarse* distance ring — the window and
//! the extended reference both subsampled by `s` — and the exact subsequence DTW of the seed
//! runs on it (`(l/s) × (L/s)` cells, ≈ 10,000 at the paper settings, once every `s` frames;
//! `phase/fast`, band step and coarse search together, is 1.9 µs per frame there). With at most
//! 30 rows and `s` growing with l beyond that, the amortised cost `≤ 30·L/s²` does not grow
//! with l. The coarse search is the exact criterion at a coarser grid, so it decides *where* in
//! the cycle the window ends; the band only refines between searches.
//! When the coarse optimum lies more than `reseed_distance` (= `s`) frames from the band's
//! match and is cheaper than the best coarse end near the band (`relocalize_ratio`, default 1:
//! any cheaper place), or the band is unseeded, the band is **warm-started** from the coarse
//! search's last row: each band cell takes the coarse accumulated cost at its position (linear
//! between coarse columns) per window row, times the band's memory, with the memory as its path
//! length (the steady state of the band's own discounted recurrence). The coarse search
//! accumulates the cost alone — the end it picks is the argmin of the accumulated cost, as in
//! the exact mode — with one compare-and-select per predecessor. The band therefore continues
//! from the exact criterion's state instead of from scratch (an earlier version replayed the last B frames through a fresh band and agreed
//! with the exact matcher on 91 % of HDM05 frames; the warm start on 98.9 %). Re-seeding is
//! counted and reported in [`PhaseMatch::relocalized`].
//!
//! **What agreement means.** On real clips the exact matcher has near ties: a grab-and-deposit
//! cycle starts and ends in the same standing pose, and a static hold matches every frame of a
//! static stretch of the reference equally well, so the exact optimum can jump by a third of
//! a cycle from one frame to the next. The evaluation's agreement count (`eval::agreement`) therefore reports, next to "same model
//! within ±1", how often the fast match is within `NEAR_OPTIMAL_REGRET` of the exact optimum
//! *by the exact criterion* (the exact DTW's cost of the best window path ending at the fast
//! matcher's phase).
//!
//! # Quality
//! [`MatchQuality::Poor`] when the cost exceeds [`PhaseSettings::poor_cost`];
//! [`MatchQuality::None`] when there is no match yet (empty window, unseeded band).
//!
//! # Allocation
//! All buffers are sized in [`PhaseMatcher::new`] / [`AngleWindow::new`]; `observe`, `current`
//! and `reset` allocate nothing and cannot panic.

use crate::model::Model;
use crate::skeleton::NUM_CHANNELS;

/// Frames inside the matcher are f32 padded to 32 channels (two zeros), so that the distance
/// runs on whole 8-lane chunks the compiler can vectorise.
pub(crate) const PAD: usize = 32;

/// Which phase matcher to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum PhaseMode {
    /// Banded streaming DTW with coarse re-localisation (per-frame cost independent of l).
    #[default]
    Fast,
    /// The seed's full subsequence DTW of the window against the extended reference.
    Exact,
}

/// Settings of the phase matcher. [`PhaseSettings::for_model`] gives the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseSettings {
    /// Exact or fast.
    pub mode: PhaseMode,
    /// B: half-width of the band in reference frames (fast mode); the band has 2B + 1 cells.
    pub band_half_width: usize,
    /// Cells of the band behind the expected position (match + 1), at most 2B; the rest lie
    /// ahead. Default B/2: people move forward through the task, and a path that runs ahead
    /// through a static stretch must stay in the band.
    pub band_behind: usize,
    /// Memory of the streaming recurrence, frames (γ = 1 − 1/memory). Default: 1.5 × the window.
    pub memory: usize,
    /// Subsampling factor of the coarse search.
    pub coarse_step: usize,
    /// Frames between periodic coarse searches (default: every coarse row).
    pub relocalize_every: usize,
    /// Re-seed when the best coarse end elsewhere costs less than this times the best coarse
    /// end near the band's match (within `reseed_distance`). Default 1: trust the coarse search.
    pub relocalize_ratio: f64,
    /// The coarse optimum must lie more than this many reference frames from the band's match
    /// to re-seed the band there.
    pub reseed_distance: usize,
    /// Match cost (mean per-cell distance, radians) above which the match is poor.
    pub poor_cost: f64,
}

impl PhaseSettings {
    /// Defaults scaled to the model's rate and window: B = 2/3 s (at most (n − 1)/2), coarse
    /// step ≈ rate/7.5 with 15–30 coarse rows in the window, a coarse search at every coarse row,
    /// re-seed when it finds a cheaper end more than one coarse step away (ratio 1), memory
    /// 1.5 l, poor cost from the reference spread (see [`default_poor_cost`]).
    ///
    /// How these were chosen (fast vs exact, `forewarn eval --phase-agreement` on HDM05 at 30 Hz,
    /// l = 1 s, and the synthetic task of `tests/it/predict.rs`): trusting the coarse search (ratio
    /// 1 instead of 0.7) and searching at every coarse row lifted ±1-model agreement on HDM05 from
    /// 91 % to 97 %, the warm start to 98.9 %; memory 1.5 l instead of l added ≈ 0.5 point; a
    /// re-seed distance of one coarse step (instead of half) keeps static holds of the synthetic
    /// task from re-seeding on every near tie. B = 0.33 s instead of 0.67 s lost the path in
    /// nearly static stretches (93–98 % on the synthetic task).
    pub fn for_model(model: &Model, mode: PhaseMode) -> Self {
        let rate = model.rate_hz.max(1.0);
        let n = model.reference_len();
        let band = ((rate * 2.0 / 3.0).round() as usize).max(4).min(n.saturating_sub(1) / 2);
        // coarse cells ≈ 0.13 s, with 15–30 coarse rows in the window whatever l is
        let l = model.window as f64;
        let coarse = ((rate / 7.5).round().min((l / 15.0).round()).max((l / 30.0).round()) as usize).max(1);
        Self {
            mode,
            band_half_width: band,
            band_behind: band / 2,
            memory: (model.window as f64 * 1.5).round().max(2.0) as usize,
            coarse_step: coarse,
            relocalize_every: coarse,
            relocalize_ratio: 1.0,
            reseed_distance: coarse,
            poor_cost: default_poor_cost(model),
        }
    }
}

/// The default poor-match threshold: 0.25 rad per aligned pair, or four times the reference's
/// mean per-frame spread (the 30-channel norm of its per-step standard deviation) if that is
/// larger. A person doing the task stays well below it; one doing something else does not.
pub fn default_poor_cost(model: &Model) -> f64 {
    let n = model.reference_spread.len().max(1) as f64;
    let mean_spread: f64 =
        model.reference_spread.iter().map(|s| s.iter().flatten().map(|v| v * v).sum::<f64>().sqrt()).sum::<f64>() / n;
    (4.0 * mean_spread).max(0.25)
}

/// How trustworthy a match is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchQuality {
    /// Cost at or below the threshold.
    Good,
    /// Cost above the threshold: the motion does not look like the reference.
    Poor,
    /// No match (no frames yet, or the fast band is not seeded yet).
    None,
}

impl MatchQuality {
    /// The quality of a match of mean cost `cost` against the threshold `poor_cost`.
    pub(crate) fn of(cost: f64, poor_cost: f64) -> Self {
        if !cost.is_finite() {
            MatchQuality::None
        } else if cost > poor_cost {
            MatchQuality::Poor
        } else {
            MatchQuality::Good
        }
    }
}

/// One phase match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseMatch {
    /// Matched extended-reference index of the newest frame, in the models' range
    /// `[l − 1, l − 1 + n)` (the cyclic equivalent when the DTW ended elsewhere).
    pub index: usize,
    /// Matched frame of the reference cycle, `0..n`.
    pub phase: usize,
    /// Mean per-cell distance along the warping path, radians (+∞ when there is no match).
    pub cost: f64,
    /// Quality flag.
    pub quality: MatchQuality,
    /// The fast band was re-seeded by the coarse search since the previous `current` call.
    pub relocalized: bool,
}

impl PhaseMatch {
    /// "No match".
    pub const NONE: PhaseMatch =
        PhaseMatch { index: 0, phase: 0, cost: f64::INFINITY, quality: MatchQuality::None, relocalized: false };
}

/// Setup errors of the phase matcher.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PhaseError {
    /// The model has no reference or no window.
    #[error("phase matching needs a non-empty reference and window (reference {reference}, window {window})")]
    EmptyModel {
        /// Reference frames.
        reference: usize,
        /// Window frames.
        window: usize,
    },
    /// A setting is out of range.
    #[error("phase setting {name} = {value} is out of range ({why})")]
    Setting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        why: &'static str,
    },
}

/// Ring buffer of the last `capacity` frames in the model's channel order (`p = joint + 10·axis`).
///
/// # Allocation
/// `new` allocates `capacity × 30` f64; nothing else does.
#[derive(Debug, Clone)]
pub struct AngleWindow {
    data: Vec<f64>,
    cap: usize,
    head: usize,
    len: usize,
}

impl AngleWindow {
    /// A window of `capacity` frames (at least 1).
    pub fn new(capacity: usize) -> Self {
        let cap = capacity.max(1);
        Self { data: vec![0.0; cap * NUM_CHANNELS], cap, head: 0, len: 0 }
    }

    /// Capacity in frames.
    pub fn capacity(&self) -> usize {
        self.cap
    }

    /// Frames stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no frame is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when `capacity` frames are stored.
    pub fn is_full(&self) -> bool {
        self.len == self.cap
    }

    /// Forget every frame.
    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    /// Append the newest frame (overwriting the oldest when full).
    pub fn push(&mut self, x: &[f64; NUM_CHANNELS]) {
        if let Some(slot) = self.data.chunks_exact_mut(NUM_CHANNELS).nth(self.head) {
            slot.copy_from_slice(x);
        }
        self.head = (self.head + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }

    /// The frame `age` steps back (0 = newest), or `None` beyond what is stored.
    pub fn get(&self, age: usize) -> Option<&[f64]> {
        if age >= self.len {
            return None;
        }
        let idx = (self.head + self.cap - 1 - age) % self.cap;
        self.data.chunks_exact(NUM_CHANNELS).nth(idx)
    }
}

/// Euclidean distance of two padded frames, f32, eight independent partial sums.
#[inline(always)]
pub(crate) fn dist(a: &[f32; PAD], b: &[f32]) -> f32 {
    let Some(b) = b.first_chunk::<PAD>() else { return f32::INFINITY };
    // lane i sums the squares of channels i, i + 8, i + 16, i + 24 in 8-wide vectors (`wide`:
    // two SSE registers in a baseline x86-64 build), then the lanes are summed pairwise
    let mut acc = wide::f32x8::ZERO;
    for (ca, cb) in a.as_chunks::<8>().0.iter().zip(b.as_chunks::<8>().0) {
        let d = wide::f32x8::from(*ca) - wide::f32x8::from(*cb);
        acc += d * d;
    }
    let l = acc.to_array();
    (((l[0] + l[4]) + (l[2] + l[6])) + ((l[1] + l[5]) + (l[3] + l[7]))).sqrt()
}

#[inline]
pub(crate) fn to_padded(x: &[f64], out: &mut [f32; PAD]) {
    *out = [0.0; PAD];
    for (d, s) in out.iter_mut().zip(x) {
        *d = *s as f32;
    }
}

/// What a DTW cell accumulates: the cost alone (`f32`, the coarse search) or the cost and the
/// path length (`(f32, f32)`, the exact matcher, which reports cost per aligned pair).
pub(crate) trait Acc: Copy {
    /// A cell no path reaches.
    const INF: Self;
    /// The first row: the distance alone (a path may start anywhere).
    fn start(d: f32) -> Self;
    /// One cell of the symmetric1 recurrence: `d` + the cheapest of diagonal, vertical,
    /// horizontal (ties in that order), written as selects so that it compiles without
    /// data-dependent branches.
    fn cell(d: f32, diag: Self, up: Self, left: Self) -> Self;
}

impl Acc for (f32, f32) {
    const INF: Self = (f32::INFINITY, 0.0);
    #[inline(always)]
    fn start(d: f32) -> Self {
        (d, 1.0)
    }
    #[inline(always)]
    fn cell(d: f32, diag: Self, up: Self, left: Self) -> Self {
        let c1 = up.0 < diag.0;
        let b = if c1 { up } else { diag };
        let c2 = left.0 < b.0;
        let b = if c2 { left } else { b };
        (d + b.0, b.1 + 1.0)
    }
}

impl Acc for f32 {
    const INF: Self = f32::INFINITY;
    #[inline(always)]
    fn start(d: f32) -> Self {
        d
    }
    #[inline(always)]
    fn cell(d: f32, diag: Self, up: Self, left: Self) -> Self {
        // compare-and-select (one `minss` each), not `f32::min`, whose NaN handling costs
        // three more instructions per call; no cell holds NaN (distances of finite frames)
        let b = if up < diag { up } else { diag };
        d + if left < b { left } else { b }
    }
}

/// Subsequence DTW (open begin, open end, symmetric1) over precomputed distance rows.
/// Leaves the last row of accumulated cells in `acc`. Returns the number of rows processed.
///
/// Rows are processed four at a time (then two, then one for the rest): in each column the
/// four cells are computed top to bottom, so the four horizontal dependency chains (each cell
/// needs its left neighbour) run interleaved. Identical results to the row-by-row loop (tested).
fn subsequence_dtw<'a, A: Acc>(rows: impl Iterator<Item = &'a [f32]>, acc: &mut [A]) -> usize {
    let mut rows = rows;
    let Some(first) = rows.next() else { return 0 };
    for (d, a) in first.iter().zip(acc.iter_mut()) {
        *a = A::start(*d);
    }
    let mut count = 1usize;
    while let Some(r1) = rows.next() {
        let Some(r2) = rows.next() else {
            dtw_block([r1], acc);
            count += 1;
            break;
        };
        let Some(r3) = rows.next() else {
            dtw_block([r1, r2], acc);
            count += 2;
            break;
        };
        let Some(r4) = rows.next() else {
            dtw_block([r1, r2], acc);
            dtw_block([r3], acc);
            count += 3;
            break;
        };
        dtw_block([r1, r2, r3, r4], acc);
        count += 4;
    }
    count
}

/// `K` rows of the recurrence on top of the accumulated row `acc`, column by column. Columns
/// past the shortest input are left as they are.
#[inline(always)]
fn dtw_block<const K: usize, A: Acc>(rows: [&[f32]; K], acc: &mut [A]) {
    let len = rows.iter().map(|r| r.len()).fold(acc.len(), usize::min);
    let rows = rows.map(|r| &r[..len]);
    let acc = &mut acc[..len];
    let mut left = [A::INF; K];
    let mut diag_top = A::INF;
    for j in 0..len {
        let mut up = acc[j];
        let mut diag = diag_top;
        diag_top = up;
        for k in 0..K {
            let c = A::cell(rows[k][j], diag, up, left[k]);
            diag = left[k];
            left[k] = c;
            up = c;
        }
        acc[j] = up;
    }
}

/// The settings [`PhaseMatcher::for_reference`] refuses, for a reference of `n` frames.
fn check_settings(s: &PhaseSettings, n: usize) -> Result<(), PhaseError> {
    if s.coarse_step == 0 {
        return Err(PhaseError::Setting { name: "coarse_step", value: 0.0, why: "≥ 1" });
    }
    if s.memory < 2 {
        return Err(PhaseError::Setting { name: "memory", value: s.memory as f64, why: "≥ 2" });
    }
    if 2 * s.band_half_width + 1 > n {
        return Err(PhaseError::Setting {
            name: "band_half_width",
            value: s.band_half_width as f64,
            why: "2B + 1 must not exceed the reference length",
        });
    }
    if !(s.poor_cost.is_finite() && s.poor_cost > 0.0) {
        return Err(PhaseError::Setting { name: "poor_cost", value: s.poor_cost, why: "finite and > 0" });
    }
    if !(s.relocalize_ratio.is_finite() && s.relocalize_ratio > 0.0 && s.relocalize_ratio <= 1.0) {
        return Err(PhaseError::Setting { name: "relocalize_ratio", value: s.relocalize_ratio, why: "in (0, 1]" });
    }
    Ok(())
}

/// The plain one-row-at-a-time recurrence (reference for the blocked version).
#[cfg(test)]
fn subsequence_dtw_rowwise<'a>(rows: impl Iterator<Item = &'a [f32]>, row_d: &mut [f32], row_p: &mut [f32]) -> usize {
    let mut count = 0usize;
    for dist_row in rows {
        if count == 0 {
            for ((d, rd), rp) in dist_row.iter().zip(row_d.iter_mut()).zip(row_p.iter_mut()) {
                *rd = *d;
                *rp = 1.0;
            }
        } else {
            let mut diag_d = f32::INFINITY;
            let mut diag_p = 0.0f32;
            let mut left_d = f32::INFINITY;
            let mut left_p = 0.0f32;
            for ((d, rd), rp) in dist_row.iter().zip(row_d.iter_mut()).zip(row_p.iter_mut()) {
                let up_d = *rd;
                let up_p = *rp;
                // min of diagonal, vertical (same reference frame), horizontal; written as
                // selects so that it compiles without data-dependent branches
                let c1 = up_d < diag_d;
                let best_d = if c1 { up_d } else { diag_d };
                let best_p = if c1 { up_p } else { diag_p };
                let c2 = left_d < best_d;
                let best_d = if c2 { left_d } else { best_d };
                let best_p = if c2 { left_p } else { best_p };
                let nd = d + best_d;
                let np = best_p + 1.0;
                diag_d = up_d;
                diag_p = up_p;
                *rd = nd;
                *rp = np;
                left_d = nd;
                left_p = np;
            }
        }
        count += 1;
    }
    count
}

/// Index and normalised cost of the best end of a DTW row (`None` when all are infinite).
fn best_end(row: &[(f32, f32)]) -> Option<(usize, f64)> {
    let (j, d) = argmin_finite(row.iter().map(|c| c.0))?;
    let p = row.get(j).map_or(1.0, |c| c.1.max(1.0));
    Some((j, f64::from(d) / f64::from(p)))
}

/// Index and accumulated cost of the cheapest end of a cost-only DTW row.
fn best_end_cost(row: &[f32]) -> Option<(usize, f32)> {
    argmin_finite(row.iter().copied())
}

/// Index and value of the smallest finite value (the first of equal ones).
fn argmin_finite(values: impl Iterator<Item = f32>) -> Option<(usize, f32)> {
    let mut best: Option<(usize, f32)> = None;
    for (j, d) in values.enumerate() {
        if d.is_finite() && best.is_none_or(|(_, b)| d < b) {
            best = Some((j, d));
        }
    }
    best
}

/// The rows of one banded DTW, allocated once: the previous row, the row being computed, the
/// previous row shifted into the current band's frame (`w + 1` cells: cell q's diagonal
/// predecessor is `shift[q]`, its vertical one `shift[q + 1]`) and the current row's distances.
/// Used by the fast matcher's band ([`PhaseMatcher`]) and by each member of the run-time
/// ensemble ([`crate::ensemble`]), so both run the same recurrence.
#[derive(Debug, Clone)]
pub(crate) struct BandRows {
    /// Previous row: accumulated discounted cost and path length per cell.
    pub(crate) prev_d: Vec<f32>,
    pub(crate) prev_p: Vec<f32>,
    cur_d: Vec<f32>,
    cur_p: Vec<f32>,
    shift_d: Vec<f32>,
    shift_p: Vec<f32>,
    /// Per cell: the better of its diagonal and vertical predecessors.
    pre_d: Vec<f32>,
    pre_p: Vec<f32>,
    dists: Vec<f32>,
}

impl BandRows {
    /// Rows of `w` cells, no path yet.
    pub(crate) fn new(w: usize) -> Self {
        Self {
            prev_d: vec![f32::INFINITY; w],
            prev_p: vec![0.0; w],
            cur_d: vec![f32::INFINITY; w],
            cur_p: vec![0.0; w],
            shift_d: vec![f32::INFINITY; w + 1],
            shift_p: vec![0.0; w + 1],
            pre_d: vec![f32::INFINITY; w],
            pre_p: vec![0.0; w],
            dists: vec![f32::INFINITY; w],
        }
    }

    /// Cells per row.
    pub(crate) fn width(&self) -> usize {
        self.prev_d.len()
    }

    /// One row of the band starting at frame `start` of the cyclic sequence `frames` (`n`
    /// padded frames) for the observed frame `x`; the previous row started `delta` cells
    /// earlier (`cyc_diff(start, previous start, n)`). Predecessors come from the previous row
    /// discounted by `gamma` (a cell outside it has none), or, with `carry`, every cell starts
    /// from that state (a band that jumped). The new row becomes the previous one. Returns the
    /// cell with the lowest accumulated cost: (cell, cost, path length).
    ///
    /// # Allocation
    /// None.
    #[allow(clippy::too_many_arguments)] // the frame, the cycle, the band's place, the recurrence
    pub(crate) fn step(
        &mut self,
        x: &[f32; PAD],
        frames: &[f32],
        n: usize,
        start: usize,
        delta: isize,
        gamma: f32,
        carry: Option<(f32, f32)>,
    ) -> Option<(usize, f32, f32)> {
        band_dists(x, frames, n, start, &mut self.dists);
        match carry {
            Some((cd, cp)) => {
                self.shift_d.fill(cd);
                self.shift_p.fill(cp);
            }
            None => {
                // shift[i] = γ · prev[i + δ − 1] where that cell exists
                let w = self.prev_d.len();
                let lo = (1 - delta).clamp(0, w as isize + 1) as usize;
                let hi = (w as isize + 1 - delta).clamp(lo as isize, w as isize + 1) as usize;
                let src = (lo as isize + delta - 1).max(0) as usize;
                self.shift_d[..lo].fill(f32::INFINITY);
                self.shift_p[..lo].fill(0.0);
                self.shift_d[hi..].fill(f32::INFINITY);
                self.shift_p[hi..].fill(0.0);
                for ((sd, sp), (d, p)) in self.shift_d[lo..hi]
                    .iter_mut()
                    .zip(&mut self.shift_p[lo..hi])
                    .zip(self.prev_d.get(src..).unwrap_or(&[]).iter().zip(self.prev_p.get(src..).unwrap_or(&[])))
                {
                    (*sd, *sp) = (gamma * d, gamma * p);
                }
            }
        }
        // `Acc::cell` in two passes: first, for every cell at once, the better of its diagonal
        // and vertical predecessors (`up < diag` picks up), then the row from left to right,
        // where only the horizontal predecessor depends on the cell before
        let preds = self.shift_d.windows(2).zip(self.shift_p.windows(2));
        for ((md, mp), (sd, sp)) in self.pre_d.iter_mut().zip(self.pre_p.iter_mut()).zip(preds) {
            let up = sd[1] < sd[0];
            *md = if up { sd[1] } else { sd[0] };
            *mp = if up { sp[1] } else { sp[0] };
        }
        let mut left: (f32, f32) = <(f32, f32) as Acc>::INF;
        // the first cell of lowest finite cost (costs are ≥ 0, never NaN)
        let (mut best_q, mut best_d, mut best_p) = (usize::MAX, f32::INFINITY, 0.0f32);
        let cells = self.cur_d.iter_mut().zip(self.cur_p.iter_mut()).zip(&self.dists);
        for (q, (((cd, cp), &d), (&md, &mp))) in cells.zip(self.pre_d.iter().zip(&self.pre_p)).enumerate() {
            let b = if left.0 < md { left } else { (md, mp) };
            let c = (d + b.0, b.1 + 1.0);
            (*cd, *cp) = c;
            left = c;
            if c.0 < best_d {
                (best_q, best_d, best_p) = (q, c.0, c.1);
            }
        }
        let best = (best_q != usize::MAX).then_some((best_q, best_d, best_p));
        std::mem::swap(&mut self.prev_d, &mut self.cur_d);
        std::mem::swap(&mut self.prev_p, &mut self.cur_p);
        best
    }
}

/// Distances of `x` to `out.len()` consecutive frames of the cyclic sequence `frames` (`n`
/// padded frames) from frame `start`, wrapping; +inf past the end of `frames`. With AVX (run-time
/// check) in 256-bit vectors, otherwise [`dist`]'s portable vectors: the same lanes summed in
/// the same order, no fused multiply-add, so both give the same bits.
fn band_dists(x: &[f32; PAD], frames: &[f32], n: usize, start: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (checked on the line above).
        #[allow(unsafe_code)]
        unsafe {
            band_dists_avx(x, frames, n, start, out)
        };
        return;
    }
    let n = n.max(1);
    let mut phase = start % n;
    for o in out.iter_mut() {
        *o = frames.get(phase * PAD..(phase + 1) * PAD).map_or(f32::INFINITY, |r| dist(x, r));
        phase += 1;
        if phase == n {
            phase = 0;
        }
    }
}

/// [`band_dists`] in AVX: `x` held in four 256-bit registers, one row of four loads per cell.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn band_dists_avx(x: &[f32; PAD], frames: &[f32], n: usize, start: usize, out: &mut [f32]) {
    use std::arch::x86_64::{
        __m256, _mm_add_ps, _mm_add_ss, _mm_cvtss_f32, _mm_movehdup_ps, _mm_movehl_ps, _mm256_add_ps, _mm256_castps256_ps128,
        _mm256_extractf128_ps, _mm256_mul_ps, _mm256_setzero_ps, _mm256_sub_ps,
    };
    // loads through `[f32; 8]` values (safe; compiled to unaligned vector loads)
    let load = |c: &[f32; 8]| -> __m256 {
        // SAFETY: `[f32; 8]` and `__m256` have the same size, and every bit pattern is valid for both.
        #[allow(unsafe_code)]
        unsafe {
            std::mem::transmute::<[f32; 8], __m256>(*c)
        }
    };
    let (xc, _) = x.as_chunks::<8>();
    let xa: [__m256; PAD / 8] = std::array::from_fn(|k| load(&xc[k]));
    let n = n.max(1);
    let mut phase = start % n;
    for o in out.iter_mut() {
        *o = match frames.get(phase * PAD..(phase + 1) * PAD) {
            Some(r) => {
                let mut acc = _mm256_setzero_ps();
                for (xk, rk) in xa.iter().zip(r.as_chunks::<8>().0) {
                    let d = _mm256_sub_ps(*xk, load(rk));
                    acc = _mm256_add_ps(acc, _mm256_mul_ps(d, d));
                }
                // (l0 + l4, l1 + l5, l2 + l6, l3 + l7), then ((l0+l4) + (l2+l6)) + ((l1+l5) + (l3+l7))
                let h = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps::<1>(acc));
                let h2 = _mm_add_ps(h, _mm_movehl_ps(h, h));
                _mm_cvtss_f32(_mm_add_ss(h2, _mm_movehdup_ps(h2))).sqrt()
            }
            None => f32::INFINITY,
        };
        phase += 1;
        if phase == n {
            phase = 0;
        }
    }
}

/// Signed cyclic difference `a − b` in `(−n/2, n/2]`.
#[inline]
pub(crate) fn cyc_diff(a: usize, b: usize, n: usize) -> isize {
    let n_i = n.max(1) as isize;
    let mut d = (a as isize - b as isize) % n_i;
    if d > n_i / 2 {
        d -= n_i;
    } else if d <= -n_i / 2 {
        d += n_i;
    }
    d
}

/// Cyclic distance `|a − b|` modulo `n`.
#[inline]
pub fn cyclic_distance(a: usize, b: usize, n: usize) -> usize {
    if n == 0 {
        return 0;
    }
    cyc_diff(a, b, n).unsigned_abs()
}

/// The phase matcher (exact or fast, see the module doc).
///
/// # Allocation
/// Everything in `new`; nothing afterwards.
#[derive(Debug, Clone)]
pub struct PhaseMatcher {
    settings: PhaseSettings,
    /// l
    window: usize,
    /// n
    n: usize,
    /// L = l + n
    ext_len: usize,
    /// Extended reference, L × 32 (padded), f32.
    ext: Vec<f32>,
    /// The newest frame as f32.
    x32: [f32; PAD],
    /// Frames observed since the last reset.
    observed: u64,

    // exact
    dist_ring: Vec<f32>,
    dist_head: usize,
    dist_len: usize,
    /// Last row of the exact DTW: accumulated cost and path length per extended index.
    row: Vec<(f32, f32)>,

    // fast: band
    w: usize,
    behind: usize,
    gamma: f32,
    band_start: usize,
    band_seeded: bool,
    band: BandRows,
    band_match: PhaseMatch,
    relocalized: bool,
    since_reloc: usize,
    /// Offset of the coarse rows' cadence (several matchers side by side spread their coarse
    /// searches over different frames, [`PhaseMatcher::staggered`]).
    stagger: u64,
    // fast: coarse
    coarse_ext: Vec<f32>,
    coarse_len: usize,
    coarse_cap: usize,
    coarse_ring: Vec<f32>,
    coarse_head: usize,
    coarse_rows: usize,
    /// Last row of the coarse search (accumulated cost only).
    coarse_d: Vec<f32>,
    relocalizations: u64,
}

impl PhaseMatcher {
    /// Builds the matcher for a model: the extended reference and every buffer.
    ///
    /// # Errors
    /// [`PhaseError`] for an empty model or out-of-range settings.
    pub fn new(model: &Model, settings: &PhaseSettings) -> Result<Self, PhaseError> {
        Self::for_reference(&model.reference, model.window, settings)
    }

    /// Builds the matcher for any cyclic reference (a model's, or one recorded cycle of the
    /// run-time ensemble, [`crate::ensemble`]) and window `window`; the extended reference is
    /// built as [`Model::extended_frame`] does.
    ///
    /// # Errors
    /// [`PhaseError`] for an empty reference or window, or out-of-range settings.
    pub fn for_reference(
        reference: &[crate::skeleton::Angles],
        window: usize,
        settings: &PhaseSettings,
    ) -> Result<Self, PhaseError> {
        let n = reference.len();
        if n == 0 || window == 0 {
            return Err(PhaseError::EmptyModel { reference: n, window });
        }
        let s = settings;
        check_settings(s, n)?;
        let ext_len = window + n;
        let mut ext = Vec::with_capacity(ext_len * PAD);
        let mut flat = [0.0f64; NUM_CHANNELS];
        let mut padded = [0.0f32; PAD];
        for e in 0..ext_len {
            if let Some(a) = reference.get((e % n + n - window % n) % n) {
                crate::skeleton::flatten_angles(a, &mut flat);
            }
            to_padded(&flat, &mut padded);
            ext.extend_from_slice(&padded);
        }
        let exact = s.mode == PhaseMode::Exact;
        let (ring_rows, row_len) = if exact { (window, ext_len) } else { (0, 0) };
        let w = 2 * s.band_half_width + 1;
        let step = s.coarse_step;
        let coarse_len = if exact { 0 } else { ext_len.div_ceil(step) };
        let coarse_cap = if exact { 0 } else { window.div_ceil(step) };
        let mut coarse_ext = Vec::with_capacity(coarse_len * PAD);
        for c in 0..coarse_len {
            if let Some(f) = ext.chunks_exact(PAD).nth(c * step) {
                coarse_ext.extend_from_slice(f);
            }
        }
        Ok(Self {
            settings: s.clone(),
            window,
            n,
            ext_len,
            ext,
            x32: [0.0; PAD],
            observed: 0,
            dist_ring: vec![0.0; ring_rows * row_len],
            dist_head: 0,
            dist_len: 0,
            row: vec![(0.0, 0.0); row_len],
            w,
            behind: s.band_behind.min(2 * s.band_half_width),
            gamma: (1.0 - 1.0 / s.memory as f64) as f32,
            band_start: 0,
            band_seeded: false,
            band: BandRows::new(w),
            band_match: PhaseMatch::NONE,
            relocalized: false,
            since_reloc: 0,
            stagger: 0,
            coarse_ext,
            coarse_len,
            coarse_cap,
            coarse_ring: vec![0.0; coarse_cap * coarse_len],
            coarse_head: 0,
            coarse_rows: 0,
            coarse_d: vec![0.0; coarse_len],
            relocalizations: 0,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &PhaseSettings {
        &self.settings
    }

    /// The same matcher with its coarse rows (and searches) `offset` frames later in their
    /// cadence: matchers run side by side on one stream (such as one matcher per recorded cycle) do
    /// their coarse searches on different frames instead of all on the same one.
    pub fn staggered(mut self, offset: usize) -> Self {
        self.stagger = (offset % self.settings.coarse_step.max(1)) as u64;
        self
    }

    /// Number of band re-seeds by the coarse search since construction.
    pub fn relocalizations(&self) -> u64 {
        self.relocalizations
    }

    /// Forget all history (after a window reset).
    ///
    /// # Allocation
    /// None.
    pub fn reset(&mut self) {
        self.observed = 0;
        self.dist_head = 0;
        self.dist_len = 0;
        self.band_seeded = false;
        self.band_match = PhaseMatch::NONE;
        self.relocalized = false;
        self.since_reloc = 0;
        self.coarse_head = 0;
        self.coarse_rows = 0;
    }

    /// Extended index (any, wrapping) → reference phase `0..n`.
    #[inline]
    fn ext_to_phase(&self, e: usize) -> usize {
        (e % self.n + self.n - self.window % self.n) % self.n
    }

    /// Reference phase → the canonical extended index in the models' range `[l−1, l−1+n)`.
    #[inline]
    pub fn phase_to_index(&self, phase: usize) -> usize {
        self.window - 1 + (phase + 1) % self.n
    }

    #[inline]
    fn cyc_frame(&self, phase: usize) -> &[f32] {
        let e = self.window + phase % self.n;
        self.ext.get(e * PAD..e * PAD + NUM_CHANNELS).unwrap_or(&[])
    }

    /// The match at reference `phase` with normalised `cost`.
    fn matched(&self, phase: usize, cost: f64) -> PhaseMatch {
        PhaseMatch { index: self.phase_to_index(phase), phase, cost, quality: self.quality(cost), relocalized: false }
    }

    fn quality(&self, cost: f64) -> MatchQuality {
        MatchQuality::of(cost, self.settings.poor_cost)
    }

    /// Take in the newest frame of `window` (call once after every push to the window).
    ///
    /// Exact mode: computes and caches its distance row (`L × 30` flops). Fast mode: one banded
    /// step, every `coarse_step`-th frame a coarse distance row, and the re-localisation check.
    ///
    /// # Allocation
    /// None.
    pub fn observe(&mut self, window: &AngleWindow) {
        let Some(x) = window.get(0) else { return };
        to_padded(x, &mut self.x32);
        self.observed += 1;
        match self.settings.mode {
            PhaseMode::Exact => self.observe_exact(),
            PhaseMode::Fast => self.observe_fast(),
        }
    }

    fn observe_exact(&mut self) {
        let l = self.ext_len;
        let x = self.x32;
        if let Some(row) = self.dist_ring.chunks_exact_mut(l).nth(self.dist_head) {
            for (d, r) in row.iter_mut().zip(self.ext.chunks_exact(PAD)) {
                *d = dist(&x, r);
            }
        }
        self.dist_head = (self.dist_head + 1) % self.window;
        self.dist_len = (self.dist_len + 1).min(self.window);
    }

    /// The exact match of the window observed so far (exact mode; `NONE` in fast mode).
    fn match_exact(&mut self) -> PhaseMatch {
        if self.dist_len == 0 {
            return PhaseMatch::NONE;
        }
        let l = self.ext_len;
        let start = if self.dist_len == self.window { self.dist_head } else { 0 };
        let rows =
            self.dist_ring.chunks_exact(l).skip(start).chain(self.dist_ring.chunks_exact(l).take(start)).take(self.dist_len);
        subsequence_dtw(rows, &mut self.row);
        match best_end(&self.row) {
            Some((e, cost)) => {
                let phase = self.ext_to_phase(e);
                self.matched(phase, cost)
            }
            None => PhaseMatch::NONE,
        }
    }

    fn observe_fast(&mut self) {
        if self.band_seeded {
            let next = (self.band_match.phase + 1 + self.n - self.behind) % self.n;
            let x = self.x32;
            self.band_step(&x, next);
        }
        // coarse row every coarse_step frames
        let step = self.settings.coarse_step as u64;
        let coarse_now = (self.observed - 1 + self.stagger).is_multiple_of(step);
        if coarse_now {
            let cl = self.coarse_len;
            let x = self.x32;
            if let Some(row) = self.coarse_ring.chunks_exact_mut(cl).nth(self.coarse_head) {
                for (d, r) in row.iter_mut().zip(self.coarse_ext.chunks_exact(PAD)) {
                    *d = dist(&x, r);
                }
            }
            self.coarse_head = (self.coarse_head + 1) % self.coarse_cap.max(1);
            self.coarse_rows = (self.coarse_rows + 1).min(self.coarse_cap);
        }
        self.since_reloc += 1;
        if !coarse_now {
            return;
        }
        let poor = self.band_match.quality != MatchQuality::Good;
        let min_rows = (self.coarse_cap / 4).max(2).min(self.coarse_cap);
        let due = self.since_reloc >= self.settings.relocalize_every || (poor && self.since_reloc >= self.settings.coarse_step);
        if due && self.coarse_rows >= min_rows {
            self.relocalize();
        }
    }

    /// One banded step with the band starting at `start` (cyclic).
    fn band_step(&mut self, x: &[f32; PAD], start: usize) {
        let n = self.n;
        let delta = cyc_diff(start, self.band_start, n);
        let frames = self.ext.get(self.window * PAD..).unwrap_or(&[]);
        let best = self.band.step(x, frames, n, start % n, delta, self.gamma, None);
        self.band_start = start;
        self.band_match = match best {
            Some((q, d, p)) => {
                let phase = (start + q) % n;
                let cost = f64::from(d) / f64::from(p.max(1.0));
                self.matched(phase, cost)
            }
            None => {
                self.band_seeded = false;
                PhaseMatch::NONE
            }
        };
    }

    /// Coarse exact search; re-seeds the band when it finds a clearly better place.
    fn relocalize(&mut self) {
        self.since_reloc = 0;
        let cl = self.coarse_len;
        let cap = self.coarse_cap.max(1);
        let start = if self.coarse_rows == self.coarse_cap { self.coarse_head } else { 0 };
        let rows = self
            .coarse_ring
            .chunks_exact(cl)
            .skip(start)
            .chain(self.coarse_ring.chunks_exact(cl).take(start))
            .take(self.coarse_rows.min(cap));
        let rows_done = subsequence_dtw(rows, &mut self.coarse_d);
        let Some((jc, d_best)) = best_end_cost(&self.coarse_d) else { return };
        // the cost-only search has no path lengths: costs are per window row (a path has at
        // least one cell per row, so this is ≥ the per-cell cost the exact mode reports)
        let per_row = 1.0 / rows_done.max(1) as f64;
        let cost_best = f64::from(d_best) * per_row;
        let step = self.settings.coarse_step;
        let cand = self.ext_to_phase(jc * step);
        let reseed = if !self.band_seeded {
            true
        } else {
            let here = self.band_match.phase;
            if cyclic_distance(cand, here, self.n) <= self.settings.reseed_distance {
                false
            } else {
                // best coarse end near the band's match
                let mut cost_here = f64::INFINITY;
                for (j, d) in self.coarse_d.iter().enumerate() {
                    let ph = self.ext_to_phase(j * step);
                    if cyclic_distance(ph, here, self.n) <= self.settings.reseed_distance && d.is_finite() {
                        cost_here = cost_here.min(f64::from(*d) * per_row);
                    }
                }
                // the coarse costs average over the whole window and react slowly to a band
                // that has just lost the path; the band's own (recency-weighted) cost does not
                let reference = cost_here.max(self.band_match.cost);
                cost_best < self.settings.relocalize_ratio * reference
                    || (self.band_match.quality == MatchQuality::Poor && cost_best < cost_here)
            }
        };
        if reseed {
            self.warm_start(jc, cand, rows_done);
        }
    }

    /// Re-seeds the band from the coarse search's last row: each band cell gets the coarse
    /// accumulated cost at its position (linear between coarse columns) per window row, times
    /// the band's memory, and the memory as its path length — the steady state of the band's
    /// own discounted recurrence. The band's match is then the coarse optimum refined to the
    /// cell with the lowest interpolated cost.
    fn warm_start(&mut self, jc: usize, cand: usize, rows: usize) {
        let n = self.n;
        let s = self.settings.coarse_step as f32;
        let start = (cand + n - self.behind % n) % n;
        let memory = self.settings.memory as f32;
        let scale = memory / rows.max(1) as f32;
        let last = self.coarse_len.saturating_sub(1) as f32;
        let mut best: Option<(usize, f32)> = None;
        for q in 0..self.w {
            let phase = (start + q) % n;
            let u = (jc as f32 * s + cyc_diff(phase, cand, n) as f32) / s;
            let d = if u < 0.0 || u > last {
                f32::INFINITY
            } else {
                let lo = u.floor() as usize;
                let hi = (lo + 1).min(self.coarse_len - 1);
                let f = u - lo as f32;
                let d0 = self.coarse_d.get(lo).copied().unwrap_or(f32::INFINITY);
                let d1 = self.coarse_d.get(hi).copied().unwrap_or(f32::INFINITY);
                if f == 0.0 { d0 } else { d0 + f * (d1 - d0) }
            };
            let d = d * scale;
            if let (Some(pd), Some(pp)) = (self.band.prev_d.get_mut(q), self.band.prev_p.get_mut(q)) {
                *pd = d;
                *pp = if d.is_finite() { memory } else { 0.0 };
            }
            if d.is_finite() && best.is_none_or(|(_, b)| d < b) {
                best = Some((q, d));
            }
        }
        self.band_start = start;
        let Some((q, d)) = best else { return };
        let phase = (start + q) % n;
        let cost = f64::from(d) / f64::from(memory.max(1.0));
        self.band_match = self.matched(phase, cost);
        self.band_seeded = true;
        self.relocalized = true;
        self.relocalizations += 1;
    }

    /// The match for the newest observed frame. Exact mode runs the full DTW here
    /// (`l × L` cells); fast mode returns the band's state.
    ///
    /// # Allocation
    /// None.
    pub fn current(&mut self) -> PhaseMatch {
        match self.settings.mode {
            PhaseMode::Exact => self.match_exact(),
            PhaseMode::Fast => {
                let mut m = if self.band_seeded { self.band_match } else { PhaseMatch::NONE };
                m.relocalized = self.relocalized;
                self.relocalized = false;
                m
            }
        }
    }

    /// Exact mode, after [`Self::current`]: the accumulated cost of the best window path that
    /// ends at reference `phase` (the lowest over the extended indices of that phase), or `None`
    /// (fast mode, no match yet). Used to score another matcher's answer by the exact criterion.
    pub fn exact_end_cost(&self, phase: usize) -> Option<f64> {
        if self.settings.mode != PhaseMode::Exact || self.dist_len == 0 {
            return None;
        }
        let mut best = f32::INFINITY;
        for (e, (d, _)) in self.row.iter().enumerate() {
            if self.ext_to_phase(e) == phase % self.n && *d < best {
                best = *d;
            }
        }
        best.is_finite().then_some(f64::from(best))
    }

    /// Reference length n.
    pub fn reference_len(&self) -> usize {
        self.n
    }

    /// The cyclic reference frame at `phase` (f32, the 30 channels).
    pub fn reference_frame(&self, phase: usize) -> &[f32] {
        self.cyc_frame(phase)
    }
}

/// For each reference phase `0..n`, the index of the model whose `newest` is cyclically nearest
/// (the seed picks "the B_i with time index closest to the match"). Built once by the predictor.
pub fn nearest_model_table(model: &Model) -> Vec<usize> {
    let n = model.reference_len();
    let w = model.window;
    let mut out = Vec::with_capacity(n);
    for p in 0..n {
        let c = w - 1 + (p + 1) % n.max(1);
        let mut best = (usize::MAX, 0usize);
        for (i, m) in model.models.iter().enumerate() {
            let dd = cyclic_distance(m.newest % n.max(1), c % n.max(1), n);
            if dd < best.0 {
                best = (dd, i);
            }
        }
        out.push(best.1);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Provenance, RegressionModel, SKELETON_ID, UncertaintyMethod};

    /// A model with a smooth, non-repeating-within-cycle reference (no regression models
    /// needed beyond the required one).
    fn ref_model(n: usize, window: usize) -> Model {
        let mut reference = Vec::with_capacity(n);
        for t in 0..n {
            let ph = t as f64 / n as f64 * std::f64::consts::TAU;
            let mut a = [[0.0; 3]; 10];
            for (j, row) in a.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    let k = (j * 3 + v) as f64;
                    *x = 1.5 + 0.4 * (ph * (1.0 + (k as usize % 3) as f64) + k * 0.7).sin();
                }
            }
            reference.push(a);
        }
        Model {
            skeleton: SKELETON_ID.to_string(),
            rate_hz: 60.0,
            window,
            horizon: 2,
            stride: 2,
            rank: 1,
            lambda: 0.0,
            bone_lengths: [0.3; 10],
            reference_spread: vec![[[0.01; 3]; 10]; n],
            reference,
            cycles_used: 1,
            models: (0..n / 2)
                .map(|i| RegressionModel {
                    newest: window - 1 + 2 * i,
                    b: vec![0.0; 900],
                    sigma_angle: vec![0.0; 60],
                    sigma_m: vec![0.0; 20],
                    objective: 0.0,
                    sweeps: 0,
                })
                .collect(),
            uncertainty: UncertaintyMethod::EnsembleClosedForm,
            provenance: Provenance::default(),
            cycles: Vec::new(),
            ensemble_sigma_scale: 1.0,
        }
    }

    fn frame_at(model: &Model, phase: f64) -> [f64; NUM_CHANNELS] {
        // linear interpolation of the cyclic reference at fractional phase
        let n = model.reference_len();
        let p0 = phase.floor() as usize % n;
        let p1 = (p0 + 1) % n;
        let f = phase - phase.floor();
        let mut a = [[0.0; 3]; 10];
        for j in 0..10 {
            for v in 0..3 {
                a[j][v] = (1.0 - f) * model.reference[p0][j][v] + f * model.reference[p1][j][v];
            }
        }
        let mut x = [0.0; NUM_CHANNELS];
        crate::skeleton::flatten_angles(&a, &mut x);
        x
    }

    #[test]
    fn exact_finds_the_phase_of_a_reference_excerpt_at_another_speed() {
        let m = ref_model(300, 60);
        let s = PhaseSettings::for_model(&m, PhaseMode::Exact);
        let mut pm = PhaseMatcher::new(&m, &s).unwrap();
        let mut w = AngleWindow::new(m.window);
        // 1.3× speed, starting at phase 40
        let mut ph = 40.0;
        for _ in 0..80 {
            w.push(&frame_at(&m, ph));
            pm.observe(&w);
            ph += 1.3;
        }
        let last = (ph - 1.3).round() as usize % 300;
        let r = pm.current();
        assert_eq!(r.quality, MatchQuality::Good);
        assert!(cyclic_distance(r.phase, last, 300) <= 1, "matched {} want {}", r.phase, last);
        assert_eq!(r.index, 59 + (r.phase + 1) % 300);
        assert!(r.cost < 0.05, "cost {}", r.cost);
    }

    #[test]
    fn fast_tracks_across_the_cycle_wrap_and_relocalises_after_a_skip() {
        let m = ref_model(300, 60);
        let s = PhaseSettings::for_model(&m, PhaseMode::Fast);
        let mut pm = PhaseMatcher::new(&m, &s).unwrap();
        let mut w = AngleWindow::new(m.window);
        let mut ph = 200.0;
        let mut errs = Vec::new();
        for t in 0..400 {
            if t == 250 {
                ph += 120.0; // the person skips a part of the task
            }
            w.push(&frame_at(&m, ph));
            pm.observe(&w);
            let r = pm.current();
            if t > 60 && r.quality != MatchQuality::None {
                errs.push((t, cyclic_distance(r.phase, ph.round() as usize % 300, 300)));
            }
            ph += 0.9;
        }
        // before the skip (crossing the wrap at 300) the band tracks within a frame
        assert!(errs.iter().filter(|(t, _)| *t < 250).all(|(_, e)| *e <= 1), "{errs:?}");
        // after the skip it re-localises within about a second and then tracks again
        assert!(errs.iter().filter(|(t, _)| *t > 310).all(|(_, e)| *e <= 1), "{errs:?}");
        assert!(pm.relocalizations() >= 2, "seed + one re-seed");
    }

    #[test]
    fn unrelated_motion_is_poor_in_both_modes() {
        let m = ref_model(300, 60);
        for mode in [PhaseMode::Fast, PhaseMode::Exact] {
            let s = PhaseSettings::for_model(&m, mode);
            let mut pm = PhaseMatcher::new(&m, &s).unwrap();
            let mut w = AngleWindow::new(m.window);
            for t in 0..120 {
                let mut x = [0.3; NUM_CHANNELS];
                x[t % 30] = 2.8;
                w.push(&x);
                pm.observe(&w);
            }
            let r = pm.current();
            assert_eq!(r.quality, MatchQuality::Poor, "{mode:?}: {r:?}");
        }
    }

    #[test]
    fn band_distances_equal_the_portable_distance_bit_for_bit() {
        // frames of mixed magnitudes (the sums round differently in another order), a band
        // that wraps past the cycle's end, and a sequence shorter than the band
        let n = 37;
        let mut frames = vec![0.0f32; n * PAD];
        let mut v = 0.37f32;
        for (i, f) in frames.iter_mut().enumerate() {
            v = (v * 3.7 + 0.11).fract();
            *f = if i % PAD < NUM_CHANNELS { (v - 0.5) * [1e-3, 1.0, 30.0][i % 3] } else { 0.0 };
        }
        let mut x = [0.0f32; PAD];
        x[..NUM_CHANNELS].copy_from_slice(&frames[5 * PAD..5 * PAD + NUM_CHANNELS]);
        x[0] += 0.25;
        let mut out = vec![0.0f32; 20];
        band_dists(&x, &frames, n, 30, &mut out);
        for (q, d) in out.iter().enumerate() {
            let f = (30 + q) % n;
            let want = dist(&x, &frames[f * PAD..(f + 1) * PAD]);
            assert_eq!(d.to_bits(), want.to_bits(), "cell {q} (frame {f}): {d} vs {want}");
        }
        // the portable distance is the Euclidean one (to f32 rounding)
        let f = 33;
        let exact: f64 = (0..PAD).map(|c| f64::from(x[c] - frames[f * PAD + c]).powi(2)).sum::<f64>().sqrt();
        assert!((f64::from(out[3]) - exact).abs() <= 1e-5 * exact.max(1.0), "{} vs {exact}", out[3]);
        // frames past the end of a short sequence are infinitely far
        band_dists(&x, &frames[..3 * PAD], n, 1, &mut out[..4]);
        assert!(out[0].is_finite() && out[1].is_finite() && out[2].is_infinite() && out[3].is_infinite(), "{:?}", &out[..4]);
    }

    #[test]
    fn blocked_dtw_equals_the_row_by_row_recurrence() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 1000) as f32 / 100.0
        };
        for rows in 1usize..=11 {
            let cols = 57;
            let data: Vec<f32> = (0..rows * cols).map(|_| rnd()).collect();
            let mut a = vec![(0.0f32, 0.0f32); cols];
            let mut c = vec![0.0f32; cols];
            let (mut b_d, mut b_p) = (vec![0.0; cols], vec![0.0; cols]);
            assert_eq!(subsequence_dtw(data.chunks_exact(cols), &mut a), rows);
            assert_eq!(subsequence_dtw(data.chunks_exact(cols), &mut c), rows);
            subsequence_dtw_rowwise(data.chunks_exact(cols), &mut b_d, &mut b_p);
            let (a_d, a_p): (Vec<f32>, Vec<f32>) = a.into_iter().unzip();
            assert_eq!(a_d, b_d, "{rows} rows");
            assert_eq!(a_p, b_p, "{rows} rows");
            // the cost-only recurrence takes the same minima (ties pick equal costs)
            assert_eq!(c, b_d, "{rows} rows, cost only");
        }
    }

    #[test]
    fn window_ring_returns_newest_first() {
        let mut w = AngleWindow::new(3);
        for i in 0..5 {
            w.push(&[i as f64; NUM_CHANNELS]);
        }
        assert!(w.is_full());
        assert_eq!(w.get(0).unwrap()[0], 4.0);
        assert_eq!(w.get(2).unwrap()[0], 2.0);
        assert!(w.get(3).is_none());
    }

    #[test]
    fn nearest_model_wraps_around_the_cycle() {
        let m = ref_model(300, 60);
        let t = nearest_model_table(&m);
        // phase 299 ↔ extended index 59 = model 0's newest
        assert_eq!(t[299], 0);
        assert_eq!(t[0], 0); // index 60, one away from model 0 (59) and model 1 (61): first wins
        assert_eq!(t[3], 2); // index 63 = model 2
        assert_eq!(t[298], 0); // index 358 ≡ 58: model 0 (59) is one away, model 149 (357) one away
    }
}
