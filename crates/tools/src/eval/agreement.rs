//! Fast vs exact phase matching on held-out real cycles.
//!
//! Input → output: cycles grouped by person and task, [`EvalSettings`] → a
//! [`PhaseAgreementReport`]: how often the predictor's fast (banded, streaming) phase matcher
//! picks the same regression model as the exact subsequence DTW, within ±1 model, frame by
//! frame. Called by `forewarn eval --phase-agreement`. Cost: one model collection fitted per fold
//! (as for the forewarn methods) and one exact DTW per held-out frame; allocates.
//!
//! Each held-out cycle is preceded by the same padding the SEE runs use (its first pose held for
//! `pad_s`), converted to joint angles (Eq. 4) and streamed through both matchers
//! ([`agreement`]) with the settings the predictor derives for the fold's model. The stream-level
//! count ([`Agreement`], [`agreement`]) lives here, not in `phase`: it is evaluation code (it
//! allocates and runs one exact DTW per frame), and the sidecar does not carry it.

use rayon::prelude::*;
use serde::Serialize;

use super::data::{self, Cycle};
use super::{EvalSettings, collection_settings};
use crate::model::Model;
use crate::phase::{
    AngleWindow, MatchQuality, PhaseError, PhaseMatcher, PhaseMode, PhaseSettings, cyclic_distance, nearest_model_table,
};
use crate::skeleton::{self, NUM_CHANNELS, Pose};

/// Agreement summed over every held-out cycle.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PhaseAgreementReport {
    /// Held-out cycles streamed.
    pub cycles: usize,
    /// Folds whose model could not be fitted (skipped).
    pub folds_skipped: usize,
    /// Frames compared (both windows full, both with a match).
    pub frames: usize,
    /// Frames where the two picked models differ by at most one.
    pub within_one_model: usize,
    /// Frames with the same model.
    pub same_model: usize,
    /// `within_one_model / frames`.
    pub fraction_within_one: f64,
    /// Frames where the exact match was pinned at the extended reference's last frame (see
    /// [`Agreement::exact_at_reference_end`]).
    pub exact_at_reference_end: usize,
    /// Agreement over the frames not pinned at the reference end.
    pub fraction_within_one_excluding_end: f64,
    /// Mean cyclic distance between the matched phases, reference frames.
    pub mean_phase_diff: f64,
    /// Largest such distance.
    pub max_phase_diff: usize,
    /// Frames where the fast match is within [`NEAR_OPTIMAL_REGRET`] of the exact optimum
    /// by the exact criterion (see [`Agreement::near_optimal`]).
    pub near_optimal: usize,
    /// `near_optimal / frames`.
    pub fraction_near_optimal: f64,
    /// Re-seeds of the fast band, summed.
    pub relocalizations: u64,
}

/// Streams every held-out cycle of every fold through the fast and the exact matcher.
pub fn phase_agreement(cycles: &[Cycle], s: &EvalSettings) -> PhaseAgreementReport {
    let folds: Vec<data::Fold> = data::split_folds(cycles, s.split);
    let pad = s.pad();
    let per_fold: Vec<Option<Vec<Agreement>>> = folds
        .par_iter()
        .map(|fold| {
            let refs: Vec<&[Pose]> = fold.reference.iter().map(|&i| cycles[i].frames.as_slice()).collect();
            let model = match super::forewarn::fit_fold_model(&refs, &collection_settings(s)) {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!("phase agreement: fold model not fitted: {e}");
                    return None;
                }
            };
            let settings = PhaseSettings::for_model(&model, PhaseMode::Fast);
            let mut out = Vec::new();
            for &c in &fold.held_out {
                let frames = &cycles[c].frames;
                let Some(first) = frames.first() else { continue };
                let stream: Vec<[f64; NUM_CHANNELS]> =
                    std::iter::repeat_n(first, pad).chain(frames.iter()).map(skeleton::flat_angles).collect();
                match agreement(&model, &settings, &stream) {
                    Ok(a) => out.push(a),
                    Err(e) => tracing::warn!("phase agreement: {}: {e}", cycles[c].name),
                }
            }
            Some(out)
        })
        .collect();
    let mut r = PhaseAgreementReport::default();
    let mut phase_sum = 0.0;
    let mut free_within = 0usize;
    for f in &per_fold {
        let Some(list) = f else {
            r.folds_skipped += 1;
            continue;
        };
        for a in list {
            r.cycles += 1;
            r.frames += a.frames;
            r.within_one_model += a.within_one_model;
            r.same_model += a.same_model;
            r.near_optimal += a.near_optimal;
            r.exact_at_reference_end += a.exact_at_reference_end;
            r.max_phase_diff = r.max_phase_diff.max(a.max_phase_diff);
            r.relocalizations += a.relocalizations;
            phase_sum += a.mean_phase_diff * a.frames as f64;
            let free = a.frames - a.exact_at_reference_end;
            free_within += (a.fraction_within_one_excluding_end * free as f64).round() as usize;
        }
    }
    if r.frames > 0 {
        r.fraction_within_one = r.within_one_model as f64 / r.frames as f64;
        r.mean_phase_diff = phase_sum / r.frames as f64;
        r.fraction_near_optimal = r.near_optimal as f64 / r.frames as f64;
        let free = r.frames - r.exact_at_reference_end;
        r.fraction_within_one_excluding_end = if free > 0 { free_within as f64 / free as f64 } else { f64::NAN };
    }
    r
}

/// Fast vs exact phase agreement over a stream of angle frames.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Agreement {
    /// Frames compared (window full in both matchers, both with a match).
    pub frames: usize,
    /// Frames where the two picked models differ by at most one (cyclically).
    pub within_one_model: usize,
    /// Frames with the same model.
    pub same_model: usize,
    /// `within_one_model / frames`.
    pub fraction_within_one: f64,
    /// Mean cyclic distance between the matched phases, reference frames.
    pub mean_phase_diff: f64,
    /// Largest cyclic distance between matched phases.
    pub max_phase_diff: usize,
    /// Re-seeds of the fast band.
    pub relocalizations: u64,
    /// Frames where the exact match ended on the last frame of the extended reference. The
    /// extended reference has no continuation past the cycle's end, so a person who has already
    /// started the next cycle is pinned there until the window has moved on; the cyclic fast
    /// matcher is not. Disagreements on these frames are the exact mode's.
    pub exact_at_reference_end: usize,
    /// `within_one_model / frames` over the frames not pinned at the reference end.
    pub fraction_within_one_excluding_end: f64,
    /// Frames where the fast match is as good as the exact one *by the exact criterion*: the
    /// exact DTW's best window path ending at the fast matcher's phase costs at most
    /// [`NEAR_OPTIMAL_REGRET`] more than its optimum. A disagreement on such a frame is a near
    /// tie of the exact matcher between two places in the cycle, not a miss of the fast one.
    pub near_optimal: usize,
    /// `near_optimal / frames`.
    pub fraction_near_optimal: f64,
}

/// Relative excess cost under which the fast match counts as near-optimal (see
/// [`Agreement::near_optimal`]).
pub const NEAR_OPTIMAL_REGRET: f64 = 0.02;

/// Runs the fast and the exact matcher side by side over `frames` (flattened angles at the
/// model's rate, one stream; call once per stream) and counts how often they pick the same
/// model within ±1. Offline evaluation: allocates, costs one exact DTW per frame.
///
/// # Errors
/// [`PhaseError`] from building the matchers.
pub fn agreement(model: &Model, fast: &PhaseSettings, frames: &[[f64; NUM_CHANNELS]]) -> Result<Agreement, PhaseError> {
    let mut exact_s = fast.clone();
    exact_s.mode = PhaseMode::Exact;
    let mut fast_s = fast.clone();
    fast_s.mode = PhaseMode::Fast;
    let mut mf = PhaseMatcher::new(model, &fast_s)?;
    let mut me = PhaseMatcher::new(model, &exact_s)?;
    let table = nearest_model_table(model);
    let count = model.models.len();
    let mut win = AngleWindow::new(model.window);
    let mut out = Agreement::default();
    let mut phase_sum = 0usize;
    let mut within_free = 0usize;
    for f in frames {
        win.push(f);
        mf.observe(&win);
        me.observe(&win);
        if !win.is_full() {
            continue;
        }
        let a = mf.current();
        let b = me.current();
        if a.quality == MatchQuality::None || b.quality == MatchQuality::None {
            continue;
        }
        let ia = table.get(a.phase).copied().unwrap_or(0);
        let ib = table.get(b.phase).copied().unwrap_or(0);
        let dm = cyclic_distance(ia, ib, count);
        out.frames += 1;
        let pinned = b.phase + 1 == model.reference_len();
        if pinned {
            out.exact_at_reference_end += 1;
        }
        if dm <= 1 {
            out.within_one_model += 1;
            if !pinned {
                within_free += 1;
            }
        }
        if dm == 0 {
            out.same_model += 1;
        }
        if let (Some(ca), Some(cb)) = (me.exact_end_cost(a.phase), me.exact_end_cost(b.phase))
            && ca <= cb * (1.0 + NEAR_OPTIMAL_REGRET)
        {
            out.near_optimal += 1;
        }
        let dp = cyclic_distance(a.phase, b.phase, model.reference_len());
        phase_sum += dp;
        out.max_phase_diff = out.max_phase_diff.max(dp);
    }
    if out.frames > 0 {
        out.fraction_within_one = out.within_one_model as f64 / out.frames as f64;
        out.mean_phase_diff = phase_sum as f64 / out.frames as f64;
        out.fraction_near_optimal = out.near_optimal as f64 / out.frames as f64;
        let free = out.frames - out.exact_at_reference_end;
        out.fraction_within_one_excluding_end = if free > 0 { within_free as f64 / free as f64 } else { 0.0 };
    }
    out.relocalizations = mf.relocalizations();
    Ok(out)
}
