//! The 10-joint skeleton and the seed paper's joint-angle space (Eq. 4).
//!
//! Input → output: a [`Pose`] (10 joints × xyz, metres, cell frame, z up) ↔ [`Angles`]
//! (10 joints × 3 direction angles, radians) plus one segment length per joint.
//! Called by the recording readers, `fit` (reference building), the online predictor and
//! `eval`. Every function here is O(10) and allocation-free.
//!
//! # The transform
//! For joint J with predecessor P at distance d, the paper's Eq. 4 gives
//! `α_v = arccos((J_v − P_v) / d)` for v ∈ {x, y, z}, i.e. the angles whose cosines are the
//! direction cosines of the segment P→J. The hip's predecessor is the cell origin.
//! The back-transform with fixed (median) lengths is `J = P + d̄ · cos α`, applied from the
//! root outwards.
//!
//! Predicted angles need not give a unit direction (the three cosines are predicted
//! independently). [`from_angles`] is the paper's faithful back-transform;
//! [`from_angles_normalized`] rescales the direction to unit length first, which keeps every
//! bone at its fixed length. Both are kept and selectable.
//!
//! # Degenerate input
//! A segment shorter than [`MIN_SEGMENT_M`] (two joints at one point) or with a non-finite
//! coordinate has no direction. Its angles are set to π/2 on every axis (a zero direction,
//! so the back-transform puts the joint on its parent), its length to 0, and its bit is set in
//! the returned mask. Nothing here panics.

/// Number of tracked joints.
pub const NUM_JOINTS: usize = 10;
/// Number of bones (parent–child segments between tracked joints; the hip's segment from the
/// cell origin is not a bone).
pub const NUM_BONES: usize = 9;
/// Number of angle channels of one frame (10 joints × 3 axes).
pub const NUM_CHANNELS: usize = NUM_JOINTS * 3;

pub use crate::geom::Vec3;
/// One frame of joint positions, metres, cell frame (z up). Index = [`Joint`] as usize.
pub type Pose = [Vec3; NUM_JOINTS];
/// One frame in joint-angle space: `angles[j][v]` = α_v of joint j's segment, radians in [0, π].
pub type Angles = [[f64; 3]; NUM_JOINTS];
/// One segment length per joint (the hip's is its distance from the cell origin), metres.
pub type Lengths = [f64; NUM_JOINTS];

/// Segments shorter than this (metres) are degenerate.
pub const MIN_SEGMENT_M: f64 = 1e-6;

/// The tracked joints, in wire and model order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(usize)]
pub enum Joint {
    /// Hip / pelvis (root).
    Hip = 0,
    /// Spine.
    Spine = 1,
    /// Neck.
    Neck = 2,
    /// Head.
    Head = 3,
    /// Left shoulder.
    LShoulder = 4,
    /// Left elbow.
    LElbow = 5,
    /// Left hand (wrist).
    LHand = 6,
    /// Right shoulder.
    RShoulder = 7,
    /// Right elbow.
    RElbow = 8,
    /// Right hand (wrist).
    RHand = 9,
}

/// Stable joint names (CSV headers, reports).
pub const JOINT_NAMES: [&str; NUM_JOINTS] =
    ["hip", "spine", "neck", "head", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand"];

/// Parent of each joint; `None` = the cell origin.
pub const PARENT: [Option<usize>; NUM_JOINTS] =
    [None, Some(0), Some(1), Some(2), Some(2), Some(4), Some(5), Some(2), Some(7), Some(8)];

/// Bones as (parent, child). Bone `b` ends in joint `b + 1`.
pub const BONES: [(usize, usize); NUM_BONES] = [(0, 1), (1, 2), (2, 3), (2, 4), (4, 5), (5, 6), (2, 7), (7, 8), (8, 9)];

/// Stable bone names (reports), "parent-child".
pub const BONE_NAMES: [&str; NUM_BONES] = [
    "hip-spine",
    "spine-neck",
    "neck-head",
    "neck-l_shoulder",
    "l_shoulder-l_elbow",
    "l_elbow-l_hand",
    "neck-r_shoulder",
    "r_shoulder-r_elbow",
    "r_elbow-r_hand",
];

/// Where joint `j`'s segment starts: the parent joint, or the origin for the hip.
#[inline]
fn parent_point(pose: &Pose, j: usize) -> Vec3 {
    match PARENT[j] {
        Some(p) => pose[p],
        None => [0.0; 3],
    }
}

/// The vector helpers are [`crate::geom`]'s; these two are re-exported here for the callers
/// that have always found them with the skeleton.
pub use crate::geom::{dist3, norm3};

/// Segment lengths of a pose (hip: distance from origin). Non-finite input gives NaN entries.
pub fn segment_lengths(pose: &Pose) -> Lengths {
    let mut out = [0.0; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        out[j] = dist3(&pose[j], &parent_point(pose, j));
    }
    out
}

/// Paper Eq. 4: pose → joint angles and segment lengths.
///
/// Returns a bit mask of joints whose segment was degenerate or non-finite (see module doc).
///
/// # Allocation
/// None; O(10).
pub fn to_angles(pose: &Pose, angles: &mut Angles, lengths: &mut Lengths) -> u32 {
    let mut bad = 0u32;
    for j in 0..NUM_JOINTS {
        let p = parent_point(pose, j);
        let d = [pose[j][0] - p[0], pose[j][1] - p[1], pose[j][2] - p[2]];
        let len = norm3(&d);
        if !len.is_finite() || len < MIN_SEGMENT_M {
            angles[j] = [std::f64::consts::FRAC_PI_2; 3];
            lengths[j] = 0.0;
            bad |= 1 << j;
            continue;
        }
        lengths[j] = len;
        for v in 0..3 {
            angles[j][v] = (d[v] / len).clamp(-1.0, 1.0).acos();
        }
    }
    bad
}

/// The paper's back-transform: `J = P + d̄ · cos α`, root first.
///
/// `root`: where to put the hip. `None` uses the transform itself (`d̄_hip · cos α_hip` from the
/// cell origin); `Some(p)` anchors the hip at `p` (e.g. the last observed hip).
///
/// # Allocation
/// None; O(10).
pub fn from_angles(angles: &Angles, lengths: &Lengths, root: Option<Vec3>, out: &mut Pose) {
    back_transform(angles, lengths, root, false, out)
}

/// Like [`from_angles`] but each direction-cosine vector is scaled to unit length first, so every
/// segment has exactly its fixed length. A zero direction leaves the joint on its parent.
pub fn from_angles_normalized(angles: &Angles, lengths: &Lengths, root: Option<Vec3>, out: &mut Pose) {
    back_transform(angles, lengths, root, true, out)
}

fn back_transform(angles: &Angles, lengths: &Lengths, root: Option<Vec3>, normalize: bool, out: &mut Pose) {
    for j in 0..NUM_JOINTS {
        let mut c = [angles[j][0].cos(), angles[j][1].cos(), angles[j][2].cos()];
        if normalize {
            let n = norm3(&c);
            if n > 1e-12 && n.is_finite() {
                for x in &mut c {
                    *x /= n;
                }
            } else {
                c = [0.0; 3];
            }
        }
        if j == 0
            && let Some(r) = root
        {
            out[0] = r;
            continue;
        }
        let p = parent_point(out, j);
        let d = lengths[j];
        out[j] = [p[0] + d * c[0], p[1] + d * c[1], p[2] + d * c[2]];
    }
}

/// Per-joint median of segment lengths over frames, skipping non-finite and degenerate ones.
/// A joint with no usable frame gets 0.
pub fn median_lengths(frames: &[Pose]) -> Lengths {
    let mut out = [0.0; NUM_JOINTS];
    let mut buf: Vec<f64> = Vec::with_capacity(frames.len());
    for j in 0..NUM_JOINTS {
        buf.clear();
        for f in frames {
            let d = dist3(&f[j], &parent_point(f, j));
            if d.is_finite() && d >= MIN_SEGMENT_M {
                buf.push(d);
            }
        }
        out[j] = median(&mut buf).unwrap_or(0.0);
    }
    out
}

/// Median of a slice (sorted in place). `None` when empty. NaNs sort last.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Summed Euclidean Error (seed §5): the sum over the 10 joints of the distance between two poses.
#[inline]
pub fn see(a: &Pose, b: &Pose) -> f64 {
    let mut s = 0.0;
    for j in 0..NUM_JOINTS {
        s += dist3(&a[j], &b[j]);
    }
    s
}

/// A pose's joint angles (Eq. 4) ([`to_angles`] without the lengths).
pub fn angles(pose: &Pose) -> Angles {
    let mut a = [[0.0; 3]; NUM_JOINTS];
    let mut l = [0.0; NUM_JOINTS];
    to_angles(pose, &mut a, &mut l);
    a
}

/// A pose's joint angles (Eq. 4), flattened to the 30 channels (`joint + 10 · axis`).
pub fn flat_angles(pose: &Pose) -> [f64; NUM_CHANNELS] {
    let a = angles(pose);
    let mut x = [0.0; NUM_CHANNELS];
    flatten_angles(&a, &mut x);
    x
}

/// Flatten angles to the model's channel order: channel `p = joint + 10 · axis` (the column-major
/// unfolding of a 10 × 3 array, as Lock's R code and the golden files use).
#[inline]
pub fn flatten_angles(a: &Angles, out: &mut [f64; NUM_CHANNELS]) {
    for j in 0..NUM_JOINTS {
        for v in 0..3 {
            out[j + NUM_JOINTS * v] = a[j][v];
        }
    }
}

/// Inverse of [`flatten_angles`].
#[inline]
pub fn unflatten_angles(x: &[f64; NUM_CHANNELS], out: &mut Angles) {
    for j in 0..NUM_JOINTS {
        for v in 0..3 {
            out[j][v] = x[j + NUM_JOINTS * v];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_pose() -> Pose {
        [
            [0.10, 0.20, 1.00],
            [0.11, 0.19, 1.25],
            [0.12, 0.18, 1.50],
            [0.13, 0.18, 1.70],
            [0.30, 0.18, 1.45],
            [0.35, 0.10, 1.20],
            [0.40, -0.10, 1.10],
            [-0.08, 0.18, 1.45],
            [-0.15, 0.25, 1.20],
            [-0.20, 0.45, 1.15],
        ]
    }

    #[test]
    fn round_trip_with_true_lengths_is_exact() {
        let p = sample_pose();
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        assert_eq!(to_angles(&p, &mut a, &mut l), 0);
        let mut q = [[0.0; 3]; NUM_JOINTS];
        from_angles(&a, &l, None, &mut q);
        for j in 0..NUM_JOINTS {
            assert!(dist3(&p[j], &q[j]) < 1e-12, "joint {j}: {:?} vs {:?}", p[j], q[j]);
        }
        from_angles_normalized(&a, &l, None, &mut q);
        assert!(see(&p, &q) < 1e-11);
    }

    #[test]
    fn anchored_root_moves_whole_skeleton() {
        let p = sample_pose();
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        to_angles(&p, &mut a, &mut l);
        let mut q = [[0.0; 3]; NUM_JOINTS];
        from_angles(&a, &l, Some([1.0, 2.0, 3.0]), &mut q);
        assert_eq!(q[0], [1.0, 2.0, 3.0]);
        let off = [1.0 - p[0][0], 2.0 - p[0][1], 3.0 - p[0][2]];
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                assert!((q[j][v] - p[j][v] - off[v]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn coincident_joints_are_flagged_and_finite() {
        let mut p = sample_pose();
        p[5] = p[4];
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        let bad = to_angles(&p, &mut a, &mut l);
        assert_eq!(bad, 1 << 5);
        assert!(a.iter().flatten().all(|x| x.is_finite()));
        let mut q = [[0.0; 3]; NUM_JOINTS];
        from_angles(&a, &l, None, &mut q);
        assert!(dist3(&q[5], &q[4]) < 1e-12, "degenerate joint sits on its parent");
    }

    #[test]
    fn nan_joint_is_flagged_with_defined_angles() {
        let mut p = sample_pose();
        p[9][1] = f64::NAN;
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        let bad = to_angles(&p, &mut a, &mut l);
        assert_eq!(bad, 1 << 9);
        assert!(a.iter().flatten().all(|x| x.is_finite()));
        assert_eq!(l[9], 0.0);
        // a NaN parent poisons its child too
        let mut p = sample_pose();
        p[8] = [f64::NAN; 3];
        let bad = to_angles(&p, &mut a, &mut l);
        assert_eq!(bad, (1 << 8) | (1 << 9));
    }

    #[test]
    fn median_lengths_round_trip_error_is_measured_not_zero() {
        // Bones that stretch by ±2 cm from frame to frame: the back-transform with median
        // lengths cannot be exact, and its error is bounded by the length deviations summed
        // along each chain.
        let base = sample_pose();
        let mut frames = Vec::new();
        for i in 0..21 {
            let s = 1.0 + 0.02 * ((i as f64) - 10.0) / 10.0;
            let mut f = base;
            for j in 1..NUM_JOINTS {
                let p = PARENT[j].unwrap();
                for v in 0..3 {
                    f[j][v] = f[p][v] + s * (base[j][v] - base[p][v]);
                }
            }
            frames.push(f);
        }
        let med = median_lengths(&frames);
        let true_l = segment_lengths(&base);
        for j in 0..NUM_JOINTS {
            assert!((med[j] - true_l[j]).abs() < 1e-9, "median of a symmetric stretch is the base");
        }
        let mut worst: f64 = 0.0;
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        let mut q = [[0.0; 3]; NUM_JOINTS];
        for f in &frames {
            to_angles(f, &mut a, &mut l);
            from_angles(&a, &med, None, &mut q);
            worst = worst.max(see(f, &q));
        }
        assert!(worst > 0.01, "stretching frames must show a back-transform error, got {worst}");
        assert!(worst < 0.5, "error is bounded by the stretch, got {worst}");
    }

    #[test]
    fn flatten_is_column_major_over_joints_then_axes() {
        let mut a = [[0.0; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                a[j][v] = (j * 10 + v) as f64;
            }
        }
        let mut x = [0.0; NUM_CHANNELS];
        flatten_angles(&a, &mut x);
        assert_eq!(x[3], 30.0); // joint 3, axis 0
        assert_eq!(x[10 + 3], 31.0); // joint 3, axis 1
        let mut b = [[0.0; 3]; NUM_JOINTS];
        unflatten_angles(&x, &mut b);
        assert_eq!(a, b);
    }
}
