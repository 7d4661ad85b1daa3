//! Cycle segmentation: where each repetition of the task starts and ends.
//!
//! Input → output: one angle channel of a track (or any signal) → a list of [`Cycle`]s
//! (`[start, end)` frame ranges). Called by `fit` (reference building), `eval` and
//! `inspect-recording`. Cost: one real FFT pair of the padded signal, O(n log n), plus O(n)
//! peak search; allocates a few signal-sized buffers.
//!
//! # Methods ([`CycleSource`])
//! * **Detect** (the seed's method, §4.2.1): low-pass the chosen angle channel with an FFT
//!   filter, find its peaks, and group them `p` per cycle ("one screwing task is completed after
//!   the 4th peak" — `p = 4` there). The filter is Gaussian in frequency with its −3 dB point at
//!   `cutoff_hz` (no ringing, so no spurious peaks); the signal is mirror-padded before the FFT
//!   so its ends do not wrap around. Peaks must stand out by `min_prominence` × the filtered
//!   signal's range (topographic prominence) and lie `min_distance_s` apart (the higher wins).
//!   Cycle k holds peaks `k·p … k·p + p − 1`; its start is the lowest filtered sample between
//!   the last peak of cycle k − 1 and its first peak (the first cycle: between frame 0 and its
//!   first peak), its end is the next cycle's start (the last cycle: the lowest sample after
//!   its last peak, before any leftover peak). Leftover peaks (fewer than `p`) are an unfinished
//!   cycle and are dropped.
//! * **Boundaries**: given cycle start frames (e.g. the `cycle_starts` a recording carries).
//! * **WholeClip**: one clip is one cycle (HDM05 and KTH clips).
//! * **Recorded**: the recording's own `cycle_starts`.
//!
//! # Default channel
//! [`SegmentSettings::default`] uses the head's z-angle (channel `head:z`, the angle the seed's
//! Fig. 7 shows) with one peak per cycle: the head pitches down over the bench through the
//! whole working phase and comes up between cycles, which gives one broad peak per cycle in
//! the bundled synthetic task.

use realfft::RealFftPlanner;

use crate::recording::{Recording, Track};
use crate::skeleton::{JOINT_NAMES, NUM_CHANNELS, NUM_JOINTS, to_angles};

/// One cycle: frames `[start, end)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cycle {
    /// First frame.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
}

impl Cycle {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }
    /// True for an empty range.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Settings of peak-based detection.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSettings {
    /// Angle channel, `joint + 10 · axis` (see [`parse_channel`]).
    pub channel: usize,
    /// Low-pass −3 dB frequency, Hz.
    pub cutoff_hz: f64,
    /// Peaks per cycle (the seed's screwing task: 4).
    pub peaks_per_cycle: usize,
    /// Minimum peak prominence as a fraction of the filtered signal's range.
    pub min_prominence: f64,
    /// Minimum distance between peaks, s.
    pub min_distance_s: f64,
    /// Look for troughs instead of peaks.
    pub troughs: bool,
}

impl Default for SegmentSettings {
    fn default() -> Self {
        SegmentSettings {
            channel: 3 + 2 * NUM_JOINTS,
            cutoff_hz: 0.25,
            peaks_per_cycle: 1,
            min_prominence: 0.3,
            min_distance_s: 4.0,
            troughs: false,
        }
    }
}

/// How to find cycles.
#[derive(Debug, Clone, PartialEq)]
pub enum CycleSource {
    /// The recording's `cycle_starts`.
    Recorded,
    /// FFT low-pass + peak grouping on an angle channel.
    Detect(SegmentSettings),
    /// Given cycle start frames.
    Boundaries(Vec<usize>),
    /// The whole clip is one cycle.
    WholeClip,
}

/// Why segmentation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SegmentError {
    /// A setting is out of range.
    #[error("segmentation setting `{name}` = {value}: expected {expected}")]
    BadSetting {
        /// Setting.
        name: &'static str,
        /// Value.
        value: String,
        /// Accepted range.
        expected: &'static str,
    },
    /// The channel has no usable frame.
    #[error("channel {channel} has no valid frame")]
    NoValidFrames {
        /// The channel.
        channel: String,
    },
    /// Boundaries are not increasing or not inside the recording.
    #[error("cycle boundaries must be increasing frame indices below {frames}, got {boundaries:?}")]
    BadBoundaries {
        /// Frame count.
        frames: usize,
        /// The boundaries given.
        boundaries: Vec<usize>,
    },
    /// `Recorded` was asked for but the recording has no `cycle_starts`.
    #[error("the recording carries no cycle_starts")]
    NoRecordedCycles,
    /// No person with that index.
    #[error("no person {0} in the recording")]
    NoPerson(usize),
    /// The FFT failed (should not happen; lengths are consistent).
    #[error("FFT: {0}")]
    Fft(String),
}

/// `head:z` style name of a channel.
pub fn channel_name(p: usize) -> String {
    match (JOINT_NAMES.get(p % NUM_JOINTS), ["x", "y", "z"].get(p / NUM_JOINTS)) {
        (Some(j), Some(a)) => format!("{j}:{a}"),
        _ => format!("#{p}"),
    }
}

/// Parse `head:z`, `head_z` or a channel number `0..30`.
pub fn parse_channel(s: &str) -> Option<usize> {
    if let Ok(p) = s.parse::<usize>() {
        return (p < NUM_CHANNELS).then_some(p);
    }
    let (j, a) = s.rsplit_once([':', '_'])?;
    let ji = JOINT_NAMES.iter().position(|n| n.eq_ignore_ascii_case(j))?;
    let ai = ["x", "y", "z"].iter().position(|n| n.eq_ignore_ascii_case(a))?;
    Some(ji + NUM_JOINTS * ai)
}

/// One angle channel of a track (paper Eq. 4), radians; frames where the joint or its parent
/// is invalid or degenerate are filled by linear interpolation (held at the ends).
pub fn angle_channel(track: &Track, channel: usize) -> Result<Vec<f64>, SegmentError> {
    if channel >= NUM_CHANNELS {
        return Err(SegmentError::BadSetting { name: "channel", value: channel.to_string(), expected: "0..30" });
    }
    let (j, v) = (channel % NUM_JOINTS, channel / NUM_JOINTS);
    let mut need = 1u32 << j;
    if let Some(p) = crate::skeleton::PARENT[j] {
        need |= 1 << p;
    }
    let mut a = [[0.0; 3]; NUM_JOINTS];
    let mut l = [0.0; NUM_JOINTS];
    let mut x: Vec<Option<f64>> = Vec::with_capacity(track.frames.len());
    for (f, &valid) in track.frames.iter().zip(&track.valid) {
        let bad = to_angles(f, &mut a, &mut l);
        x.push((valid & need == need && bad & (1 << j) == 0).then_some(a[j][v]));
    }
    fill_gaps(&x).ok_or_else(|| SegmentError::NoValidFrames { channel: channel_name(channel) })
}

fn fill_gaps(x: &[Option<f64>]) -> Option<Vec<f64>> {
    let first = x.iter().position(|v| v.is_some())?;
    let mut out = vec![0.0; x.len()];
    let mut last_i = first;
    let mut last_v = x[first]?;
    for o in out.iter_mut().take(first + 1) {
        *o = last_v;
    }
    for i in first + 1..x.len() {
        if let Some(v) = x[i] {
            let gap = i - last_i;
            for k in 1..gap {
                out[last_i + k] = last_v + (v - last_v) * k as f64 / gap as f64;
            }
            out[i] = v;
            last_i = i;
            last_v = v;
        }
    }
    for o in out.iter_mut().skip(last_i + 1) {
        *o = last_v;
    }
    Some(out)
}

/// Gaussian FFT low-pass, −3 dB at `cutoff_hz`, mirror-padded (see the module doc).
pub fn lowpass(x: &[f64], rate_hz: f64, cutoff_hz: f64) -> Result<Vec<f64>, SegmentError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(SegmentError::BadSetting { name: "rate_hz", value: rate_hz.to_string(), expected: "a positive rate" });
    }
    if !(cutoff_hz.is_finite() && cutoff_hz > 0.0) {
        return Err(SegmentError::BadSetting {
            name: "cutoff_hz",
            value: cutoff_hz.to_string(),
            expected: "a positive frequency",
        });
    }
    let n = x.len();
    if n < 3 {
        return Ok(x.to_vec());
    }
    let sigma_f = cutoff_hz / std::f64::consts::LN_2.sqrt();
    let sigma_t = 1.0 / (2.0 * std::f64::consts::PI * sigma_f);
    let pad = ((4.0 * sigma_t * rate_hz).ceil() as usize).clamp(1, n - 1);
    let m = n + 2 * pad;
    let mut buf = Vec::with_capacity(m);
    for i in (1..=pad).rev() {
        buf.push(x[i]);
    }
    buf.extend_from_slice(x);
    for i in 0..pad {
        buf.push(x[n - 2 - i]);
    }
    let mut planner = RealFftPlanner::<f64>::new();
    let fwd = planner.plan_fft_forward(m);
    let inv = planner.plan_fft_inverse(m);
    let mut spec = fwd.make_output_vec();
    fwd.process(&mut buf, &mut spec).map_err(|e| SegmentError::Fft(e.to_string()))?;
    let df = rate_hz / m as f64;
    for (k, c) in spec.iter_mut().enumerate() {
        let f = k as f64 * df;
        let g = (-0.5 * (f / sigma_f).powi(2)).exp() / m as f64;
        *c *= g;
    }
    spec[0].im = 0.0;
    if let Some(last) = spec.last_mut()
        && m.is_multiple_of(2)
    {
        last.im = 0.0;
    }
    let mut out = inv.make_output_vec();
    inv.process(&mut spec, &mut out).map_err(|e| SegmentError::Fft(e.to_string()))?;
    Ok(out[pad..pad + n].to_vec())
}

/// Indices of peaks with prominence ≥ `min_prominence` (absolute) at least `min_distance`
/// samples apart (the higher peak wins), ascending.
pub fn find_peaks(x: &[f64], min_prominence: f64, min_distance: usize) -> Vec<usize> {
    let n = x.len();
    let mut cand = Vec::new();
    let mut i = 1;
    while i + 1 < n {
        if x[i] > x[i - 1] {
            // walk a plateau
            let mut k = i;
            while k + 1 < n && x[k + 1] == x[i] {
                k += 1;
            }
            if k + 1 < n && x[k + 1] < x[i] {
                let mid = (i + k) / 2;
                let h = x[mid];
                let mut lmin = h;
                let mut j = i;
                while j > 0 {
                    j -= 1;
                    if x[j] > h {
                        break;
                    }
                    lmin = lmin.min(x[j]);
                }
                let mut rmin = h;
                let mut j = k;
                while j + 1 < n {
                    j += 1;
                    if x[j] > h {
                        break;
                    }
                    rmin = rmin.min(x[j]);
                }
                if h - lmin.max(rmin) >= min_prominence {
                    cand.push(mid);
                }
            }
            i = k + 1;
        } else {
            i += 1;
        }
    }
    if min_distance <= 1 || cand.len() < 2 {
        return cand;
    }
    let mut by_height = cand.clone();
    by_height.sort_by(|&a, &b| x[b].total_cmp(&x[a]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for p in by_height {
        if kept.iter().all(|&q| p.abs_diff(q) >= min_distance) {
            kept.push(p);
        }
    }
    kept.sort_unstable();
    kept
}

/// What [`detect`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The low-passed signal (sign flipped when looking for troughs).
    pub filtered: Vec<f64>,
    /// Peak frames.
    pub peaks: Vec<usize>,
    /// Complete cycles.
    pub cycles: Vec<Cycle>,
}

fn argmin(x: &[f64], a: usize, b: usize) -> usize {
    let mut best = a;
    for i in a..=b.min(x.len().saturating_sub(1)) {
        if x[i] < x[best] {
            best = i;
        }
    }
    best
}

/// The seed's detection on one signal (see the module doc).
pub fn detect(signal: &[f64], rate_hz: f64, s: &SegmentSettings) -> Result<Detection, SegmentError> {
    if s.peaks_per_cycle == 0 || s.peaks_per_cycle > 1000 {
        return Err(SegmentError::BadSetting {
            name: "peaks_per_cycle",
            value: s.peaks_per_cycle.to_string(),
            expected: "1 to 1000",
        });
    }
    if !(s.min_prominence.is_finite() && (0.0..=1.0).contains(&s.min_prominence)) {
        return Err(SegmentError::BadSetting {
            name: "min_prominence",
            value: s.min_prominence.to_string(),
            expected: "a fraction in [0, 1]",
        });
    }
    if !(s.min_distance_s.is_finite() && s.min_distance_s >= 0.0) {
        return Err(SegmentError::BadSetting {
            name: "min_distance_s",
            value: s.min_distance_s.to_string(),
            expected: "a non-negative time",
        });
    }
    let mut filtered = lowpass(signal, rate_hz, s.cutoff_hz)?;
    if s.troughs {
        filtered.iter_mut().for_each(|v| *v = -*v);
    }
    let (lo, hi) = filtered.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let range = if hi > lo { hi - lo } else { 0.0 };
    let min_dist = (s.min_distance_s * rate_hz).round().min(1e9) as usize;
    let peaks = if range > 0.0 { find_peaks(&filtered, s.min_prominence * range, min_dist) } else { Vec::new() };
    let p = s.peaks_per_cycle;
    let ncyc = peaks.len() / p;
    let n = filtered.len();
    let mut cycles = Vec::with_capacity(ncyc);
    let mut start = if ncyc > 0 { argmin(&filtered, 0, peaks[0]) } else { 0 };
    for c in 0..ncyc {
        let last = peaks[c * p + p - 1];
        let end = match peaks.get((c + 1) * p) {
            Some(&next) => argmin(&filtered, last, next),
            None => (argmin(&filtered, last, n - 1) + 1).min(n),
        };
        cycles.push(Cycle { start, end });
        start = end;
    }
    Ok(Detection { filtered, peaks, cycles })
}

/// Cycles from start frames: cycle i = `[b_i, b_{i+1})`, the last one up to `frames`.
pub fn from_boundaries(b: &[usize], frames: usize) -> Result<Vec<Cycle>, SegmentError> {
    if b.windows(2).any(|w| w[1] <= w[0]) || b.iter().any(|&x| x >= frames) {
        return Err(SegmentError::BadBoundaries { frames, boundaries: b.to_vec() });
    }
    Ok(b.iter().enumerate().map(|(i, &s)| Cycle { start: s, end: b.get(i + 1).copied().unwrap_or(frames) }).collect())
}

/// The whole clip as one cycle.
pub fn whole_clip(frames: usize) -> Vec<Cycle> {
    if frames == 0 { Vec::new() } else { vec![Cycle { start: 0, end: frames }] }
}

/// Cycles of person `person` of `rec` by the chosen method.
pub fn cycles(rec: &Recording, person: usize, how: &CycleSource) -> Result<Vec<Cycle>, SegmentError> {
    let t = rec.people.get(person).ok_or(SegmentError::NoPerson(person))?;
    match how {
        CycleSource::Recorded => {
            let cs = rec.cycle_starts.as_ref().ok_or(SegmentError::NoRecordedCycles)?;
            from_boundaries(cs, t.frames.len())
        }
        CycleSource::Boundaries(b) => from_boundaries(b, t.frames.len()),
        CycleSource::WholeClip => Ok(whole_clip(t.frames.len())),
        CycleSource::Detect(s) => {
            let x = angle_channel(t, s.channel)?;
            Ok(detect(&x, rec.rate_hz, s)?.cycles)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A signal with `p` bumps per cycle of varying length, plus noise.
    fn bumpy(cycle_lengths: &[usize], p: usize, noise: f64) -> (Vec<f64>, Vec<usize>) {
        let mut x = Vec::new();
        let mut starts = Vec::new();
        let mut rng = crate::rng::Rng::new(12345);
        for &len in cycle_lengths {
            starts.push(x.len());
            for i in 0..len {
                let ph = i as f64 / len as f64;
                // p bumps in the middle 80 % of the cycle, flat ends
                let inner = ((ph - 0.1) / 0.8).clamp(0.0, 1.0);
                let env = (std::f64::consts::PI * inner).sin();
                let bump = (std::f64::consts::PI * p as f64 * inner).sin().abs();
                let r = rng.unit() - 0.5;
                x.push(env.powf(0.3) * (0.4 + 0.6 * bump) + noise * r);
            }
        }
        (x, starts)
    }

    #[test]
    fn four_peaks_per_cycle_give_the_cycles_back() {
        let lens = [600, 720, 540, 660, 700];
        let (x, starts) = bumpy(&lens, 4, 0.2);
        let s = SegmentSettings {
            cutoff_hz: 1.0,
            peaks_per_cycle: 4,
            min_prominence: 0.1,
            min_distance_s: 0.8,
            ..Default::default()
        };
        let d = detect(&x, 60.0, &s).unwrap();
        assert_eq!(d.peaks.len(), 20, "{:?}", d.peaks);
        assert_eq!(d.cycles.len(), 5);
        for (c, &st) in d.cycles.iter().zip(&starts) {
            assert!(c.start.abs_diff(st) < 60, "cycle start {} vs true {st}", c.start);
        }
        // one peak per cycle on the same data merges the bumps into the broad envelope only
        // when the filter is slow enough
        let s1 = SegmentSettings { cutoff_hz: 0.1, peaks_per_cycle: 1, min_distance_s: 5.0, ..Default::default() };
        assert_eq!(detect(&x, 60.0, &s1).unwrap().cycles.len(), 5);
    }

    #[test]
    fn lowpass_keeps_slow_and_removes_fast_components() {
        let rate = 60.0;
        let x: Vec<f64> = (0..1200)
            .map(|i| {
                let t = i as f64 / rate;
                (2.0 * std::f64::consts::PI * 0.1 * t).sin() + 0.5 * (2.0 * std::f64::consts::PI * 5.0 * t).sin()
            })
            .collect();
        let y = lowpass(&x, rate, 0.5).unwrap();
        let err =
            (200..1000).map(|i| (y[i] - (2.0 * std::f64::consts::PI * 0.1 * i as f64 / rate).sin()).abs()).fold(0.0, f64::max);
        assert!(err < 0.02, "residual {err}");
        // at the cutoff the gain is 1/√2
        let z: Vec<f64> = (0..6000).map(|i| (2.0 * std::f64::consts::PI * 0.5 * i as f64 / rate).cos()).collect();
        let w = lowpass(&z, rate, 0.5).unwrap();
        let amp = w[2000..4000].iter().fold(0.0f64, |a, &v| a.max(v.abs()));
        assert!((amp - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.01, "gain {amp}");
    }

    #[test]
    fn prominence_rejects_small_bumps_and_distance_keeps_the_higher() {
        let x = [0.0, 1.0, 0.9, 0.95, 0.0, 0.5, 0.0, 2.0, 0.0];
        assert_eq!(find_peaks(&x, 0.4, 1), vec![1, 5, 7]);
        assert_eq!(find_peaks(&x, 0.01, 1), vec![1, 3, 5, 7]);
        assert_eq!(find_peaks(&x, 0.4, 3), vec![1, 7]);
    }

    #[test]
    fn boundaries_and_channels() {
        assert_eq!(
            from_boundaries(&[0, 10, 25], 40).unwrap(),
            vec![Cycle { start: 0, end: 10 }, Cycle { start: 10, end: 25 }, Cycle { start: 25, end: 40 }]
        );
        assert!(from_boundaries(&[0, 10, 10], 40).is_err());
        assert!(from_boundaries(&[0, 50], 40).is_err());
        assert_eq!(parse_channel("head:z"), Some(23));
        assert_eq!(parse_channel("r_hand_x"), Some(9));
        assert_eq!(channel_name(23), "head:z");
        assert_eq!(parse_channel("30"), None);
        assert_eq!(whole_clip(5), vec![Cycle { start: 0, end: 5 }]);
    }

    #[test]
    fn detection_finds_the_synthetic_cycles_without_being_told() {
        for (rate, seed) in [(30.0, 3), (60.0, 1), (120.0, 7)] {
            let s = crate::synth::SynthSettings { rate_hz: rate, cycles: 9, seed, ..Default::default() };
            let rec = crate::synth::generate(&s).unwrap();
            let truth = rec.cycle_starts.clone().unwrap();
            let found = cycles(&rec, 0, &CycleSource::Detect(SegmentSettings::default())).unwrap();
            assert_eq!(found.len(), 9, "rate {rate}: {found:?}");
            for (c, &t) in found.iter().zip(&truth) {
                let off = (c.start as f64 - t as f64) / rate;
                assert!(off.abs() < 1.5, "rate {rate}: detected start {} vs true {t}", c.start);
            }
        }
    }
}
