//! Recordings → model: picks one person's cycles from loaded recordings, builds the reference
//! and fits the dense collection. The library side of `forewarn fit` (also used by the
//! default-model regeneration test).
//!
//! Input → output: [`Recording`]s and [`RecordingFitOptions`] → ([`Model`], [`CollectionStats`]).
//! Cost: the collection's (see [`crate::fit::collection`]); cycle extraction is O(frames).
//!
//! Cycles come from (per recording) the recording's known cycle starts (the synthetic
//! generator writes them), explicit starts, or the whole clip as one cycle (HDM05: one clip =
//! one repetition). [`CycleSource::Auto`] takes the recording's starts when it has them and the
//! whole clip otherwise.

use crate::model::{Model, Provenance};
use crate::recording::Recording;
use crate::skeleton::Pose;

use super::FitError;
use super::collection::{CollectionSettings, CollectionStats, fit_collection_with_stats};
use super::reference::{ReferenceSettings, build_reference, cycles_from_starts};

/// Where the cycles of a recording are.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum CycleSource {
    /// The recording's own cycle starts if it has them, else the whole clip.
    #[default]
    Auto,
    /// The whole clip is one cycle.
    Whole,
    /// These start frames (for every recording given).
    Starts(Vec<usize>),
    /// Detected in each recording: FFT low-pass and peak grouping on an angle channel (seed
    /// §4.2.1, [`crate::recording::segment::detect`]); only complete cycles are kept.
    Detect(crate::recording::segment::SegmentSettings),
}

/// Options of [`fit_recordings`].
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingFitOptions {
    /// Which track of each recording (index).
    pub person: usize,
    /// Where the cycles are.
    pub cycles: CycleSource,
    /// Drop these many cycles at the start of each recording (warm-up repetitions).
    pub skip_cycles: usize,
    /// Use at most this many cycles in total (`None`: all).
    pub max_cycles: Option<usize>,
    /// Keep every `downsample`-th frame (rate / downsample), ≥ 1.
    pub downsample: usize,
    /// Reference length.
    pub reference: ReferenceSettings,
    /// The collection settings (frames at the downsampled rate).
    pub collection: CollectionSettings,
    /// Recording names for the provenance (as given on the command line).
    pub names: Vec<String>,
    /// Settings summary for the provenance.
    pub settings_text: String,
}

/// Fits a model from recordings.
///
/// # Errors
/// No recordings, mismatched rates, a missing person, unusable cycles, or a fit error — each
/// naming the recording or the value.
pub fn fit_recordings(recs: &[Recording], o: &RecordingFitOptions) -> Result<(Model, CollectionStats), FitError> {
    if recs.is_empty() {
        return Err(FitError::Cycles("no recordings given".into()));
    }
    if o.downsample == 0 {
        return Err(FitError::Settings("downsample must be ≥ 1".into()));
    }
    let rate = recs[0].rate_hz;
    let mut cycles: Vec<Vec<Pose>> = Vec::new();
    let mut labels = Vec::new();
    for (ri, r) in recs.iter().enumerate() {
        let name = o.names.get(ri).cloned().unwrap_or_else(|| r.source.display().to_string());
        if (r.rate_hz - rate).abs() > 1e-9 * rate {
            return Err(FitError::Settings(format!(
                "{name}: rate {} Hz differs from {} Hz of the first recording",
                r.rate_hz, rate
            )));
        }
        let track = r
            .people
            .get(o.person)
            .ok_or_else(|| FitError::Settings(format!("{name}: no person {} (it has {} tracks)", o.person, r.people.len())))?;
        let frames = &track.frames;
        let ranges = match (&o.cycles, &r.cycle_starts) {
            (CycleSource::Starts(s), _) => cycles_from_starts(s, frames.len())?,
            (CycleSource::Detect(seg), _) => {
                let how = crate::recording::segment::CycleSource::Detect(seg.clone());
                let found = crate::recording::segment::cycles(r, o.person, &how)
                    .map_err(|e| FitError::Cycles(format!("{name}: cycle detection: {e}")))?;
                if found.is_empty() {
                    return Err(FitError::Cycles(format!(
                        "{name}: cycle detection found no complete cycle on channel {} (try another --channel, --peaks-per-cycle or --min-distance-s)",
                        crate::recording::segment::channel_name(seg.channel)
                    )));
                }
                found.into_iter().map(|c| c.start..c.end).collect()
            }
            (CycleSource::Auto, Some(s)) if s.len() >= 2 => cycles_from_starts(s, frames.len())?,
            _ => std::iter::once(0..frames.len()).collect(),
        };
        for rg in ranges.into_iter().skip(o.skip_cycles) {
            let c: Vec<Pose> = frames[rg.clone()].iter().step_by(o.downsample).copied().collect();
            labels.push(format!("{name}:{}..{}", rg.start, rg.end));
            cycles.push(c);
        }
    }
    if let Some(k) = o.max_cycles {
        cycles.truncate(k);
        labels.truncate(k);
    }
    let refs: Vec<&[Pose]> = cycles.iter().map(|c| c.as_slice()).collect();
    let reference = build_reference(&refs, &o.reference)?;
    let rate = rate / o.downsample as f64;
    tracing::info!(cycles = cycles.len(), reference_frames = reference.mean.len(), rate_hz = rate, "reference built");
    let provenance = Provenance {
        recordings: o.names.clone(),
        cycles: labels,
        settings: o.settings_text.clone(),
        forewarn_version: env!("CARGO_PKG_VERSION").to_string(),
        synthetic: recs.iter().all(|r| r.synthetic),
    };
    let (mut model, stats) = fit_collection_with_stats(&reference, rate, &o.collection, provenance)?;
    let cal = super::ensemble::attach(&mut model, &refs, 3.0, 0.995);
    tracing::info!(
        cycles = cal.cycles,
        samples = cal.samples,
        scale = cal.scale,
        coverage = cal.coverage,
        coverage_unscaled = cal.coverage_unscaled,
        "replay ensemble: recorded cycles stored, spread calibrated (z = 3, leave one cycle out)"
    );
    Ok((model, stats))
}
