//! The reference cycle (seed §4.2.1): cycles of one person's task → joint angles → resampled to
//! a common length → per-step mean (the reference) and per-step standard deviation (the spread);
//! bone lengths = per-joint median over every frame of the chosen cycles.
//!
//! Input → output: cycles as slices of [`Pose`] frames → [`Reference`]. Called by
//! [`crate::fit::fit_collection`] and `forewarn fit`. Cost O(cycles · frames · 30).
//!
//! # Details
//! * Angles by [`crate::skeleton::to_angles`] (paper Eq. 4). A frame with a degenerate or
//!   non-finite segment is an error naming the cycle, the frame and the joints (a reference built
//!   from placeholder angles would teach the models wrong motion).
//! * Resampling is linear in time: a cycle of L frames maps its frames 0 and L − 1 onto the
//!   reference steps 0 and n − 1. The default n is the median cycle length.
//! * The spread uses the n − 1 denominator (0 when there is a single cycle).
//! * The extended reference (the last `window` frames prepended) is not stored separately; see
//!   [`crate::model::Model::extended_frame`] and [`extended_reference`].

use std::ops::Range;

use crate::skeleton::{Angles, JOINT_NAMES, Lengths, NUM_JOINTS, Pose, median_lengths, to_angles};

use super::FitError;

/// The reference cycle with its spread and the bone lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Per-step mean of the resampled cycles, radians.
    pub mean: Vec<Angles>,
    /// Per-step standard deviation across cycles, radians.
    pub spread: Vec<Angles>,
    /// Median segment lengths over all frames of the cycles, m.
    pub bone_lengths: Lengths,
    /// Number of cycles averaged.
    pub cycles_used: usize,
    /// Length of each input cycle, frames.
    pub cycle_lengths: Vec<usize>,
}

/// Settings of the reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReferenceSettings {
    /// Common length n in frames; `None` = the median cycle length.
    pub length: Option<usize>,
}

/// Cycle ranges from explicit start frames: cycle i = `starts[i] .. starts[i+1]`, and the last
/// cycle runs from the last start to the end of the recording (when at least 2 frames remain).
/// Starts must be strictly increasing and within the recording.
///
/// # Errors
/// [`FitError::Cycles`] naming the offending start.
pub fn cycles_from_starts(starts: &[usize], frames: usize) -> Result<Vec<Range<usize>>, FitError> {
    for (i, w) in starts.windows(2).enumerate() {
        if w[1] <= w[0] {
            return Err(FitError::Cycles(format!("cycle starts must increase: start {} = {} follows {}", i + 1, w[1], w[0])));
        }
    }
    if let Some(&last) = starts.last()
        && last > frames
    {
        return Err(FitError::Cycles(format!("cycle start {last} is beyond the {frames} frames")));
    }
    let mut out: Vec<Range<usize>> = starts.windows(2).map(|w| w[0]..w[1]).collect();
    if let Some(&last) = starts.last()
        && frames >= last + 2
    {
        out.push(last..frames);
    }
    Ok(out)
}

/// Joint angles of each frame.
///
/// # Errors
/// [`FitError::Degenerate`] for a frame with a degenerate or non-finite segment.
pub fn angles_of(frames: &[Pose], cycle: usize) -> Result<Vec<Angles>, FitError> {
    let mut out = Vec::with_capacity(frames.len());
    let mut a = [[0.0; 3]; NUM_JOINTS];
    let mut l = [0.0; NUM_JOINTS];
    for (i, f) in frames.iter().enumerate() {
        let bad = to_angles(f, &mut a, &mut l);
        if bad != 0 {
            let joints: Vec<&str> = (0..NUM_JOINTS).filter(|j| bad & (1 << j) != 0).map(|j| JOINT_NAMES[j]).collect();
            return Err(FitError::Degenerate { cycle, frame: i, joints: joints.join(", ") });
        }
        out.push(a);
    }
    Ok(out)
}

/// Linear resampling of a frame sequence to `len` frames (end points kept).
pub fn resample(frames: &[Angles], len: usize) -> Vec<Angles> {
    let n = frames.len();
    if n == 0 || len == 0 {
        return Vec::new();
    }
    if n == 1 || len == 1 {
        return vec![frames[0]; len];
    }
    (0..len)
        .map(|i| {
            let t = i as f64 * (n - 1) as f64 / (len - 1) as f64;
            let k = (t.floor() as usize).min(n - 2);
            let w = t - k as f64;
            let mut out = [[0.0; 3]; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                for v in 0..3 {
                    out[j][v] = (1.0 - w) * frames[k][j][v] + w * frames[k + 1][j][v];
                }
            }
            out
        })
        .collect()
}

/// Builds the reference from cycles of pose frames.
///
/// # Errors
/// No cycles, a cycle shorter than 2 frames, a degenerate frame, or a requested length < 2.
pub fn build_reference(cycles: &[&[Pose]], settings: &ReferenceSettings) -> Result<Reference, FitError> {
    if cycles.is_empty() {
        return Err(FitError::Cycles("no cycles to build a reference from".into()));
    }
    for (i, c) in cycles.iter().enumerate() {
        if c.len() < 2 {
            return Err(FitError::Cycles(format!("cycle {i} has {} frames; need at least 2", c.len())));
        }
    }
    let mut lens: Vec<usize> = cycles.iter().map(|c| c.len()).collect();
    let cycle_lengths = lens.clone();
    lens.sort_unstable();
    let n = settings.length.unwrap_or(lens[lens.len() / 2]);
    if n < 2 {
        return Err(FitError::Settings(format!("reference length must be ≥ 2 frames, got {n}")));
    }
    let resampled: Vec<Vec<Angles>> =
        cycles.iter().enumerate().map(|(i, c)| angles_of(c, i).map(|a| resample(&a, n))).collect::<Result<_, _>>()?;
    let k = resampled.len() as f64;
    let mut mean = vec![[[0.0; 3]; NUM_JOINTS]; n];
    let mut spread = vec![[[0.0; 3]; NUM_JOINTS]; n];
    for t in 0..n {
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                let m = resampled.iter().map(|c| c[t][j][v]).sum::<f64>() / k;
                mean[t][j][v] = m;
                if resampled.len() > 1 {
                    let var = resampled.iter().map(|c| (c[t][j][v] - m).powi(2)).sum::<f64>() / (k - 1.0);
                    spread[t][j][v] = var.sqrt();
                }
            }
        }
    }
    let all: Vec<Pose> = cycles.iter().flat_map(|c| c.iter().copied()).collect();
    Ok(Reference { mean, spread, bone_lengths: median_lengths(&all), cycles_used: cycles.len(), cycle_lengths })
}

/// The extended reference as frames: `reference[(e + n − window) mod n]` for e in
/// `0 .. window + n` (the last `window` frames prepended; see [`crate::model`]).
pub fn extended_reference(reference: &[Angles], window: usize) -> Vec<Angles> {
    let n = reference.len();
    if n == 0 {
        return Vec::new();
    }
    (0..window + n).map(|e| reference[(e % n + n - window % n) % n]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{PARENT, from_angles};

    /// A pose whose right arm swings with phase φ and amplitude `amp`.
    pub(crate) fn pose_at(phase: f64, amp: f64) -> Pose {
        let mut p: Pose = [
            [0.0, -0.30, 1.00],
            [0.0, -0.30, 1.25],
            [0.0, -0.30, 1.50],
            [0.0, -0.30, 1.70],
            [0.18, -0.30, 1.45],
            [0.22, -0.28, 1.18],
            [0.24, -0.20, 0.95],
            [-0.18, -0.30, 1.45],
            [-0.22, -0.20, 1.20],
            [-0.25, 0.00, 1.05],
        ];
        let s = (2.0 * std::f64::consts::PI * phase).sin();
        p[8][1] += 0.1 * amp * s;
        p[9][1] += 0.3 * amp * s;
        p[9][0] += 0.1 * amp * (2.0 * std::f64::consts::PI * phase).cos();
        p
    }

    fn cycle(len: usize, amp: f64) -> Vec<Pose> {
        (0..len).map(|i| pose_at(i as f64 / (len - 1) as f64, amp)).collect()
    }

    #[test]
    fn reference_is_the_mean_and_spread_of_resampled_cycles() {
        let a = cycle(90, 1.0);
        let b = cycle(110, 1.2);
        let c = cycle(100, 0.8);
        let r = build_reference(&[&a, &b, &c], &ReferenceSettings::default()).unwrap();
        assert_eq!(r.mean.len(), 100, "median length");
        assert_eq!(r.cycles_used, 3);
        // per step: the mean and the sample sd of the three resampled angle series
        let rs: Vec<Vec<Angles>> =
            [&a, &b, &c].iter().enumerate().map(|(i, x)| resample(&angles_of(x, i).unwrap(), 100)).collect();
        for t in [0, 17, 50, 99] {
            for (j, v) in [(9, 0), (9, 1), (8, 2), (5, 1)] {
                let xs: Vec<f64> = rs.iter().map(|x| x[t][j][v]).collect();
                let m = xs.iter().sum::<f64>() / 3.0;
                let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 2.0).sqrt();
                assert!((r.mean[t][j][v] - m).abs() < 1e-12, "mean at {t},{j},{v}");
                assert!((r.spread[t][j][v] - sd).abs() < 1e-12, "spread at {t},{j},{v}");
            }
        }
        // spread is zero where nothing moves (spine) and positive on the right hand
        assert!(r.spread.iter().all(|s| s[1].iter().all(|x| *x < 1e-12)));
        assert!(r.spread.iter().map(|s| s[9][1]).fold(0.0, f64::max) > 0.01);
        // bone lengths: the spine segment is 0.25 m
        assert!((r.bone_lengths[1] - 0.25).abs() < 1e-12);
        let mut q = [[0.0; 3]; NUM_JOINTS];
        from_angles(&r.mean[0], &r.bone_lengths, None, &mut q);
        assert!((q[3][2] - 1.70).abs() < 1e-9, "head height from the back-transform");
        assert_eq!(PARENT[3], Some(2));
    }

    #[test]
    fn resample_keeps_end_points_and_is_linear() {
        let a = angles_of(&cycle(11, 1.0), 0).unwrap();
        let r = resample(&a, 21);
        assert_eq!(r[0], a[0]);
        assert_eq!(r[20], a[10]);
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                assert!((r[1][j][v] - 0.5 * (a[0][j][v] + a[1][j][v])).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn degenerate_frame_is_named() {
        let mut a = cycle(20, 1.0);
        a[7][6] = a[7][5];
        match build_reference(&[&a], &ReferenceSettings::default()) {
            Err(FitError::Degenerate { cycle: 0, frame: 7, joints }) => assert_eq!(joints, "l_hand"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn starts_give_cycles_and_bad_starts_are_errors() {
        assert_eq!(cycles_from_starts(&[0, 10, 25], 30).unwrap(), vec![0..10, 10..25, 25..30]);
        assert_eq!(cycles_from_starts(&[0, 10, 29], 30).unwrap(), vec![0..10, 10..29]);
        assert!(cycles_from_starts(&[0, 10, 10], 30).is_err());
        assert!(cycles_from_starts(&[0, 40], 30).is_err());
    }

    #[test]
    fn extended_reference_prepends_the_last_window() {
        let a = angles_of(&cycle(10, 1.0), 0).unwrap();
        let e = extended_reference(&a, 4);
        assert_eq!(e.len(), 14);
        assert_eq!(e[0], a[6]);
        assert_eq!(e[4], a[0]);
        assert_eq!(e[13], a[9]);
    }
}
