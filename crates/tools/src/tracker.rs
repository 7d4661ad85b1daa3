//! Body-tracker keypoint layouts → the 10-joint skeleton ([`crate::skeleton`]).
//!
//! Input → output: one person's keypoints of one frame (xyz in metres in the cell frame, plus a
//! confidence each, in the layout's published order) → a [`Mapped`] pose: the ten joints and
//! the valid mask of [`crate::wire::PoseFrame`]. Called by `forewarn convert --keypoints` and by
//! any publisher that feeds a body tracker's output to the sidecar. The per-frame mapping
//! ([`map`], [`from_coco17`], …) is O(keypoints) and allocation-free. The keypoint CSV reader and
//! writer ([`read_keypoint_csv`], [`write_keypoint_csv`], [`to_recording`]) are the offline side.
//!
//! # Layouts
//! Each layout's keypoint names, in published order, are in its `*_NAMES` table:
//! [`COCO17_NAMES`] (COCO-17, 17), [`BODY25_NAMES`] (OpenPose BODY_25, 25),
//! [`MEDIAPIPE33_NAMES`] (MediaPipe Pose, 33), [`KINECT32_NAMES`] (Azure Kinect body tracking,
//! 32), [`ZED34_NAMES`] (ZED BODY_34, 34) and [`ZED38_NAMES`] (ZED BODY_38, 38).
//!
//! # The mapping
//! "mid(a, b)" is the midpoint of keypoints a and b; "spine rule" is
//! `hip + SPINE_FRACTION · (neck − hip)` with [`SPINE_FRACTION`] = 0.5, built from the mapped hip
//! and neck (the lower-to-mid spine, as the recording readers' spine joint).
//!
//! | joint | COCO-17 | BODY_25 | MediaPipe 33 | Azure Kinect 32 | ZED BODY_34 | ZED BODY_38 |
//! |---|---|---|---|---|---|---|
//! | hip | mid(left_hip, right_hip) | MidHip | mid(left_hip, right_hip) | PELVIS | PELVIS | PELVIS |
//! | spine | spine rule | spine rule | spine rule | SPINE_NAVEL | NAVAL_SPINE | SPINE_2 |
//! | neck | mid(left_shoulder, right_shoulder) | Neck | mid(left_shoulder, right_shoulder) | NECK | NECK | NECK |
//! | head | mid(left_ear, right_ear) | mid(LEar, REar) | mid(left_ear, right_ear) | HEAD | HEAD | mid(LEFT_EAR, RIGHT_EAR) |
//! | l_shoulder | left_shoulder | LShoulder | left_shoulder | SHOULDER_LEFT | LEFT_SHOULDER | LEFT_SHOULDER |
//! | l_elbow | left_elbow | LElbow | left_elbow | ELBOW_LEFT | LEFT_ELBOW | LEFT_ELBOW |
//! | l_hand | left_wrist | LWrist | left_wrist | WRIST_LEFT | LEFT_WRIST | LEFT_WRIST |
//! | r_shoulder | right_shoulder | RShoulder | right_shoulder | SHOULDER_RIGHT | RIGHT_SHOULDER | RIGHT_SHOULDER |
//! | r_elbow | right_elbow | RElbow | right_elbow | ELBOW_RIGHT | RIGHT_ELBOW | RIGHT_ELBOW |
//! | r_hand | right_wrist | RWrist | right_wrist | WRIST_RIGHT | RIGHT_WRIST | RIGHT_WRIST |
//!
//! * The head is the centre of the skull: the layout's head keypoint where it has one, else the
//!   midpoint of the ears (the nose and eyes sit at the face, in front of it).
//! * The hands are the wrists in every layout, as the skeleton's hand joint is the wrist; the
//!   hand, hand-tip, thumb and finger keypoints some layouts carry are not used.
//! * The other keypoints (face, clavicles, legs, feet) are read and checked but not used.
//!
//! # Missing keypoints and confidence
//! A keypoint counts as observed when its confidence is at least
//! [`TrackerSettings::min_confidence`] (default 0.5). A joint is valid when every keypoint it is
//! built from is observed, and for the spine rule when the mapped hip and neck are both valid.
//! Otherwise exactly that joint's valid bit is cleared and its coordinates are NaN; no joint is
//! ever taken from another keypoint than its table entry (no fallback). A keypoint below the
//! threshold may hold anything in its coordinates (trackers write 0 or NaN there).
//!
//! # Errors
//! A wrong number of keypoints, a non-finite confidence, or a non-finite coordinate of an observed
//! keypoint is a [`TrackerError`] naming the layout and the keypoint. Nothing here panics.
//!
//! # Keypoint CSV
//! A header row `t_s[,person],<name>_x,<name>_y,<name>_z,<name>_conf,…` with every keypoint of
//! the layout under its published name (columns matched by name, case-insensitively; extra
//! columns ignored), then one row per person per frame; metres, the cell frame. Lines starting
//! with `#` are comments. A keypoint whose four fields are all empty is not observed.
//! See `docs/trackers.md`.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use crate::recording::{Recording, RecordingError, Track};
use crate::skeleton::{Joint, NUM_JOINTS, Pose};
use crate::wire::PoseFrame;

/// Where the spine rule puts the spine between the mapped hip (0) and neck (1).
pub const SPINE_FRACTION: f64 = 0.5;

/// The largest keypoint count of any layout (ZED BODY_38).
pub const MAX_KEYPOINTS: usize = 38;

/// One tracker keypoint: position (metres, cell frame) and the tracker's confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// x, y, z, metres.
    pub pos: [f64; 3],
    /// Confidence (observed when ≥ [`TrackerSettings::min_confidence`]).
    pub conf: f64,
}

impl Keypoint {
    /// A keypoint at `pos` with confidence `conf`.
    pub const fn new(pos: [f64; 3], conf: f64) -> Self {
        Keypoint { pos, conf }
    }
    /// Not observed: confidence 0, NaN coordinates.
    pub const MISSING: Keypoint = Keypoint { pos: [f64::NAN; 3], conf: 0.0 };
}

/// Settings of the mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    /// Keypoints with a lower confidence count as not observed.
    pub min_confidence: f64,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings { min_confidence: 0.5 }
    }
}

/// The supported keypoint layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layout {
    /// COCO-17 (COCO keypoints; also MMPose, YOLO pose, …).
    Coco17,
    /// OpenPose BODY_25.
    Body25,
    /// MediaPipe Pose (BlazePose), 33 landmarks.
    MediaPipe33,
    /// Azure Kinect body tracking, 32 joints.
    Kinect32,
    /// ZED SDK BODY_34.
    Zed34,
    /// ZED SDK BODY_38.
    Zed38,
}

/// Every layout, in the order of the module doc's table.
pub const LAYOUTS: [Layout; 6] =
    [Layout::Coco17, Layout::Body25, Layout::MediaPipe33, Layout::Kinect32, Layout::Zed34, Layout::Zed38];

impl Layout {
    /// The name used on the command line (`--keypoints coco17`).
    pub fn cli_name(self) -> &'static str {
        match self {
            Layout::Coco17 => "coco17",
            Layout::Body25 => "body25",
            Layout::MediaPipe33 => "mediapipe33",
            Layout::Kinect32 => "kinect32",
            Layout::Zed34 => "zed34",
            Layout::Zed38 => "zed38",
        }
    }

    /// The layout's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Coco17 => "COCO-17",
            Layout::Body25 => "OpenPose BODY_25",
            Layout::MediaPipe33 => "MediaPipe Pose 33",
            Layout::Kinect32 => "Azure Kinect 32",
            Layout::Zed34 => "ZED BODY_34",
            Layout::Zed38 => "ZED BODY_38",
        }
    }

    /// The published keypoint names in published order.
    pub fn keypoint_names(self) -> &'static [&'static str] {
        match self {
            Layout::Coco17 => &COCO17_NAMES,
            Layout::Body25 => &BODY25_NAMES,
            Layout::MediaPipe33 => &MEDIAPIPE33_NAMES,
            Layout::Kinect32 => &KINECT32_NAMES,
            Layout::Zed34 => &ZED34_NAMES,
            Layout::Zed38 => &ZED38_NAMES,
        }
    }

    /// Number of keypoints.
    pub fn len(self) -> usize {
        self.keypoint_names().len()
    }

    /// Always false (every layout has keypoints); for clippy's `len` convention.
    pub fn is_empty(self) -> bool {
        false
    }

    /// Index of the keypoint named `name` (case-insensitive).
    pub fn index_of(self, name: &str) -> Option<usize> {
        self.keypoint_names().iter().position(|n| n.eq_ignore_ascii_case(name))
    }

    /// Where each of the ten joints comes from (the module doc's table).
    pub fn sources(self) -> &'static [Source; NUM_JOINTS] {
        match self {
            Layout::Coco17 => &COCO17_MAP,
            Layout::Body25 => &BODY25_MAP,
            Layout::MediaPipe33 => &MEDIAPIPE33_MAP,
            Layout::Kinect32 => &KINECT32_MAP,
            Layout::Zed34 => &ZED34_MAP,
            Layout::Zed38 => &ZED38_MAP,
        }
    }
}

impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        LAYOUTS.iter().copied().find(|l| l.cli_name().eq_ignore_ascii_case(s.trim())).ok_or_else(|| {
            let names: Vec<&str> = LAYOUTS.iter().map(|l| l.cli_name()).collect();
            format!("unknown keypoint layout `{s}`; expected one of {}", names.join(", "))
        })
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How one of the ten joints is built from a layout's keypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The keypoint with this index.
    One(usize),
    /// The midpoint of the two keypoints with these indices.
    Mid(usize, usize),
    /// The spine rule: `hip + SPINE_FRACTION · (neck − hip)` of the mapped joints.
    SpineRule,
}

/// One frame's ten joints and valid mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mapped {
    /// Joint positions, metres, cell frame; NaN where the valid bit is clear.
    pub joints: Pose,
    /// Bit j set = joint j valid.
    pub valid: u32,
}

impl Mapped {
    /// Write joints and valid mask into a pose frame (invalid joints as 0); the frame's
    /// sequence number, stamp and person are left alone.
    pub fn write_into(&self, frame: &mut PoseFrame) {
        frame.valid = self.valid;
        for j in 0..NUM_JOINTS {
            let ok = self.valid & (1 << j) != 0;
            for v in 0..3 {
                frame.joints[j][v] = if ok { self.joints[j][v] as f32 } else { 0.0 };
            }
        }
    }
}

/// Why a frame of keypoints could not be mapped. Every variant names the layout.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackerError {
    /// The number of keypoints is not the layout's.
    #[error("{layout}: expected {expected} keypoints, got {got}")]
    Count {
        /// The layout's name.
        layout: &'static str,
        /// The layout's keypoint count.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A confidence, or a coordinate of an observed keypoint, is NaN or infinite.
    #[error("{layout}: keypoint {index} `{keypoint}`: {what} is not a finite number ({value})")]
    NonFinite {
        /// The layout's name.
        layout: &'static str,
        /// Index of the keypoint in the layout.
        index: usize,
        /// Published name of the keypoint.
        keypoint: &'static str,
        /// `confidence`, `x`, `y` or `z`.
        what: &'static str,
        /// The value found.
        value: f64,
    },
}

/// Map one frame of `layout` keypoints to the ten joints (module doc).
///
/// # Errors
/// [`TrackerError`] for a wrong keypoint count or a non-finite number.
///
/// # Allocation
/// None; O(keypoints).
pub fn map(layout: Layout, kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    let names = layout.keypoint_names();
    if kp.len() != names.len() {
        return Err(TrackerError::Count { layout: layout.name(), expected: names.len(), got: kp.len() });
    }
    let mut observed = [false; MAX_KEYPOINTS];
    for (i, k) in kp.iter().enumerate() {
        let bad = |what: &'static str, value: f64| TrackerError::NonFinite {
            layout: layout.name(),
            index: i,
            keypoint: names[i],
            what,
            value,
        };
        if !k.conf.is_finite() {
            return Err(bad("confidence", k.conf));
        }
        // NaN thresholds observe nothing: `!(conf >= min)` is true for NaN.
        if !(k.conf >= s.min_confidence) {
            continue;
        }
        for v in 0..3 {
            if !k.pos[v].is_finite() {
                return Err(bad(["x", "y", "z"][v], k.pos[v]));
            }
        }
        observed[i] = true;
    }
    let mut out = Mapped { joints: [[f64::NAN; 3]; NUM_JOINTS], valid: 0 };
    let sources = layout.sources();
    for j in 0..NUM_JOINTS {
        let p = match sources[j] {
            Source::One(a) if observed[a] => kp[a].pos,
            Source::Mid(a, b) if observed[a] && observed[b] => mid(&kp[a].pos, &kp[b].pos),
            _ => continue,
        };
        out.joints[j] = p;
        out.valid |= 1 << j;
    }
    let (hip, neck) = (Joint::Hip as usize, Joint::Neck as usize);
    for j in 0..NUM_JOINTS {
        if sources[j] == Source::SpineRule && out.valid & (1 << hip) != 0 && out.valid & (1 << neck) != 0 {
            let (h, n) = (out.joints[hip], out.joints[neck]);
            out.joints[j] = [0, 1, 2].map(|v| h[v] + SPINE_FRACTION * (n[v] - h[v]));
            out.valid |= 1 << j;
        }
    }
    Ok(out)
}

fn mid(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
}

/// COCO-17 keypoints → the ten joints ([`map`] with [`Layout::Coco17`]).
///
/// # Errors
/// As [`map`].
pub fn from_coco17(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::Coco17, kp, s)
}

/// OpenPose BODY_25 keypoints → the ten joints ([`map`] with [`Layout::Body25`]).
///
/// # Errors
/// As [`map`].
pub fn from_body25(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::Body25, kp, s)
}

/// MediaPipe Pose landmarks → the ten joints ([`map`] with [`Layout::MediaPipe33`]).
///
/// # Errors
/// As [`map`].
pub fn from_mediapipe33(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::MediaPipe33, kp, s)
}

/// Azure Kinect body-tracking joints → the ten joints ([`map`] with [`Layout::Kinect32`]).
///
/// # Errors
/// As [`map`].
pub fn from_kinect32(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::Kinect32, kp, s)
}

/// ZED BODY_34 keypoints → the ten joints ([`map`] with [`Layout::Zed34`]).
///
/// # Errors
/// As [`map`].
pub fn from_zed34(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::Zed34, kp, s)
}

/// ZED BODY_38 keypoints → the ten joints ([`map`] with [`Layout::Zed38`]).
///
/// # Errors
/// As [`map`].
pub fn from_zed38(kp: &[Keypoint], s: &TrackerSettings) -> Result<Mapped, TrackerError> {
    map(Layout::Zed38, kp, s)
}

// ---------------------------------------------------------------------------------------------
// The layouts' published keypoint orders.

/// COCO-17 keypoint names, published order.
pub const COCO17_NAMES: [&str; 17] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];

/// OpenPose BODY_25 keypoint names, published order (the output's 26th entry, `Background`,
/// is not a keypoint).
pub const BODY25_NAMES: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

/// MediaPipe Pose landmark names, published order.
pub const MEDIAPIPE33_NAMES: [&str; 33] = [
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
];

/// Azure Kinect body-tracking joint names (`K4ABT_JOINT_…` without the prefix), published order.
pub const KINECT32_NAMES: [&str; 32] = [
    "PELVIS",
    "SPINE_NAVEL",
    "SPINE_CHEST",
    "NECK",
    "CLAVICLE_LEFT",
    "SHOULDER_LEFT",
    "ELBOW_LEFT",
    "WRIST_LEFT",
    "HAND_LEFT",
    "HANDTIP_LEFT",
    "THUMB_LEFT",
    "CLAVICLE_RIGHT",
    "SHOULDER_RIGHT",
    "ELBOW_RIGHT",
    "WRIST_RIGHT",
    "HAND_RIGHT",
    "HANDTIP_RIGHT",
    "THUMB_RIGHT",
    "HIP_LEFT",
    "KNEE_LEFT",
    "ANKLE_LEFT",
    "FOOT_LEFT",
    "HIP_RIGHT",
    "KNEE_RIGHT",
    "ANKLE_RIGHT",
    "FOOT_RIGHT",
    "HEAD",
    "NOSE",
    "EYE_LEFT",
    "EAR_LEFT",
    "EYE_RIGHT",
    "EAR_RIGHT",
];

/// ZED BODY_34 keypoint names (`BODY_34_PARTS`), published order.
pub const ZED34_NAMES: [&str; 34] = [
    "PELVIS",
    "NAVAL_SPINE",
    "CHEST_SPINE",
    "NECK",
    "LEFT_CLAVICLE",
    "LEFT_SHOULDER",
    "LEFT_ELBOW",
    "LEFT_WRIST",
    "LEFT_HAND",
    "LEFT_HANDTIP",
    "LEFT_THUMB",
    "RIGHT_CLAVICLE",
    "RIGHT_SHOULDER",
    "RIGHT_ELBOW",
    "RIGHT_WRIST",
    "RIGHT_HAND",
    "RIGHT_HANDTIP",
    "RIGHT_THUMB",
    "LEFT_HIP",
    "LEFT_KNEE",
    "LEFT_ANKLE",
    "LEFT_FOOT",
    "RIGHT_HIP",
    "RIGHT_KNEE",
    "RIGHT_ANKLE",
    "RIGHT_FOOT",
    "HEAD",
    "NOSE",
    "LEFT_EYE",
    "LEFT_EAR",
    "RIGHT_EYE",
    "RIGHT_EAR",
    "LEFT_HEEL",
    "RIGHT_HEEL",
];

/// ZED BODY_38 keypoint names (`BODY_38_PARTS`), published order.
pub const ZED38_NAMES: [&str; 38] = [
    "PELVIS",
    "SPINE_1",
    "SPINE_2",
    "SPINE_3",
    "NECK",
    "NOSE",
    "LEFT_EYE",
    "RIGHT_EYE",
    "LEFT_EAR",
    "RIGHT_EAR",
    "LEFT_CLAVICLE",
    "RIGHT_CLAVICLE",
    "LEFT_SHOULDER",
    "RIGHT_SHOULDER",
    "LEFT_ELBOW",
    "RIGHT_ELBOW",
    "LEFT_WRIST",
    "RIGHT_WRIST",
    "LEFT_HIP",
    "RIGHT_HIP",
    "LEFT_KNEE",
    "RIGHT_KNEE",
    "LEFT_ANKLE",
    "RIGHT_ANKLE",
    "LEFT_BIG_TOE",
    "RIGHT_BIG_TOE",
    "LEFT_SMALL_TOE",
    "RIGHT_SMALL_TOE",
    "LEFT_HEEL",
    "RIGHT_HEEL",
    "LEFT_HAND_THUMB_4",
    "RIGHT_HAND_THUMB_4",
    "LEFT_HAND_INDEX_1",
    "RIGHT_HAND_INDEX_1",
    "LEFT_HAND_MIDDLE_4",
    "RIGHT_HAND_MIDDLE_4",
    "LEFT_HAND_PINKY_1",
    "RIGHT_HAND_PINKY_1",
];

// The mapping tables, joint order hip, spine, neck, head, l_shoulder, l_elbow, l_hand,
// r_shoulder, r_elbow, r_hand; indices into the name tables above (checked by the unit tests
// against the names of the module doc's table).
use Source::{Mid, One, SpineRule};

const COCO17_MAP: [Source; NUM_JOINTS] =
    [Mid(11, 12), SpineRule, Mid(5, 6), Mid(3, 4), One(5), One(7), One(9), One(6), One(8), One(10)];
const BODY25_MAP: [Source; NUM_JOINTS] = [One(8), SpineRule, One(1), Mid(18, 17), One(5), One(6), One(7), One(2), One(3), One(4)];
const MEDIAPIPE33_MAP: [Source; NUM_JOINTS] =
    [Mid(23, 24), SpineRule, Mid(11, 12), Mid(7, 8), One(11), One(13), One(15), One(12), One(14), One(16)];
const KINECT32_MAP: [Source; NUM_JOINTS] = [One(0), One(1), One(3), One(26), One(5), One(6), One(7), One(12), One(13), One(14)];
const ZED34_MAP: [Source; NUM_JOINTS] = [One(0), One(1), One(3), One(26), One(5), One(6), One(7), One(12), One(13), One(14)];
const ZED38_MAP: [Source; NUM_JOINTS] = [One(0), One(2), One(4), Mid(8, 9), One(12), One(14), One(16), One(13), One(15), One(17)];

// ---------------------------------------------------------------------------------------------
// Keypoint CSV.

/// One row of a keypoint CSV: one person's keypoints at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointFrame {
    /// Time, seconds.
    pub t_s: f64,
    /// The `person` column (a track id), if the file has one.
    pub person: Option<String>,
    /// The layout's keypoints in published order.
    pub keypoints: Vec<Keypoint>,
}

const AXES: [&str; 4] = ["x", "y", "z", "conf"];

/// Column indices of a keypoint CSV's header row.
struct CsvHeader {
    ncols: usize,
    tcol: usize,
    pcol: Option<usize>,
    /// Per keypoint: the x, y, z and confidence columns.
    cols: Vec<[usize; 4]>,
}

/// Read a keypoint CSV of `layout` (module doc) from bytes; `path` names errors.
///
/// # Errors
/// [`RecordingError::Parse`] naming the file, the line and the column for a missing header
/// column, a field that is not a number, a keypoint with some but not all four fields empty, or
/// a row with the wrong number of fields; [`RecordingError::Invalid`] for a file without rows.
pub fn parse_keypoint_csv(bytes: &[u8], path: &Path, layout: Layout) -> Result<Vec<KeypointFrame>, RecordingError> {
    let text = String::from_utf8_lossy(bytes);
    let n = layout.len();
    let mut header: Option<CsvHeader> = None;
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(CsvHeader { ncols, tcol, pcol, cols }) = &header else {
            let find = |name: &str| fields.iter().position(|f| f.eq_ignore_ascii_case(name));
            let tcol = find("t_s").ok_or_else(|| {
                RecordingError::parse(
                    path,
                    ln,
                    format!("a header row `t_s,[person,]{}_x,…` ({})", layout.keypoint_names()[0], layout.name()),
                    line,
                )
            })?;
            let mut cols = Vec::with_capacity(n);
            for name in layout.keypoint_names() {
                let mut c = [0; 4];
                for (a, axis) in AXES.iter().enumerate() {
                    let col = format!("{name}_{axis}");
                    c[a] = find(&col).ok_or_else(|| {
                        RecordingError::parse(
                            path,
                            ln,
                            format!("a header column `{col}` ({} keypoint {name})", layout.name()),
                            line,
                        )
                    })?;
                }
                cols.push(c);
            }
            header = Some(CsvHeader { ncols: fields.len(), tcol, pcol: find("person"), cols });
            continue;
        };
        if fields.len() != *ncols {
            return Err(RecordingError::parse(
                path,
                ln,
                format!("{ncols} comma-separated fields as in the header row"),
                format!("{} fields", fields.len()),
            ));
        }
        let num = |what: &str, s: &str| -> Result<f64, RecordingError> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(RecordingError::parse(path, ln, format!("a finite number for {what}"), s)),
            }
        };
        let t_s = num("t_s", fields[*tcol])?;
        let person = match pcol {
            Some(c) if fields[*c].is_empty() => return Err(RecordingError::parse(path, ln, "a person id", "an empty field")),
            Some(c) => Some(fields[*c].to_string()),
            None => None,
        };
        let mut keypoints = Vec::with_capacity(n);
        for (k, c) in cols.iter().enumerate() {
            let f = c.map(|col| fields[col]);
            let empty = f.iter().filter(|s| s.is_empty()).count();
            if empty == 4 {
                keypoints.push(Keypoint::MISSING);
                continue;
            }
            let name = layout.keypoint_names()[k];
            if empty != 0 {
                return Err(RecordingError::parse(
                    path,
                    ln,
                    format!("all four of {name}_x,y,z,conf or none of them"),
                    f.join(","),
                ));
            }
            let mut v = [0.0; 4];
            for a in 0..4 {
                v[a] = num(&format!("{name}_{}", AXES[a]), f[a])?;
            }
            keypoints.push(Keypoint::new([v[0], v[1], v[2]], v[3]));
        }
        out.push(KeypointFrame { t_s, person, keypoints });
    }
    if header.is_none() {
        return Err(RecordingError::parse(path, 0, format!("a header row `t_s,[person,]…` ({})", layout.name()), "end of file"));
    }
    if out.is_empty() {
        return Err(RecordingError::invalid(path, "no data rows after the header row"));
    }
    Ok(out)
}

/// Read a keypoint CSV file of `layout`.
///
/// # Errors
/// I/O errors and those of [`parse_keypoint_csv`].
pub fn read_keypoint_csv(path: &Path, layout: Layout) -> Result<Vec<KeypointFrame>, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    parse_keypoint_csv(&bytes, path, layout)
}

/// Write keypoint frames of `layout` as a keypoint CSV (module doc); the `person` column is
/// written when any frame has a person. An unobserved keypoint with non-finite coordinates is
/// written as four empty fields. `path` names errors.
///
/// # Errors
/// I/O errors; [`RecordingError::Invalid`] for a frame with the wrong keypoint count or a person
/// id with a comma or line break.
pub fn write_keypoint_csv<W: Write>(
    w: &mut W,
    layout: Layout,
    frames: &[KeypointFrame],
    path: &Path,
) -> Result<(), RecordingError> {
    let io = |e| RecordingError::io(path, e);
    let with_person = frames.iter().any(|f| f.person.is_some());
    let mut line = String::from("t_s");
    if with_person {
        line.push_str(",person");
    }
    for name in layout.keypoint_names() {
        for axis in AXES {
            line.push_str(&format!(",{name}_{axis}"));
        }
    }
    writeln!(w, "{line}").map_err(io)?;
    for f in frames {
        if f.keypoints.len() != layout.len() {
            return Err(RecordingError::invalid(
                path,
                format!("{}: expected {} keypoints in a frame, got {}", layout.name(), layout.len(), f.keypoints.len()),
            ));
        }
        line.clear();
        line.push_str(&format!("{:.6}", f.t_s));
        if with_person {
            let p = f.person.as_deref().unwrap_or("");
            if p.is_empty() || p.contains([',', '\n', '\r']) {
                return Err(RecordingError::invalid(
                    path,
                    format!("person id {p:?} must be non-empty, without commas or line breaks"),
                ));
            }
            line.push(',');
            line.push_str(p);
        }
        for k in &f.keypoints {
            if k.pos.iter().all(|x| x.is_finite()) && k.conf.is_finite() {
                line.push_str(&format!(",{:.6},{:.6},{:.6},{:.4}", k.pos[0], k.pos[1], k.pos[2], k.conf));
            } else {
                line.push_str(",,,,");
            }
        }
        writeln!(w, "{line}").map_err(io)?;
    }
    Ok(())
}

/// Map keypoint frames to a 10-joint [`Recording`]: one track per `person` id (in order of
/// first appearance; `person0` without the column), frame index `round((t_s − t_first) · rate)`.
/// `rate_hz` `None` takes the median positive time step of the first person's rows (the rate
/// rounded to 0.001 Hz).
///
/// # Errors
/// [`RecordingError::Invalid`] naming the row for a [`TrackerError`], two rows of one person in
/// one frame, no usable rate, or too many frames.
pub fn to_recording(
    frames: &[KeypointFrame],
    layout: Layout,
    s: &TrackerSettings,
    rate_hz: Option<f64>,
    path: &Path,
) -> Result<Recording, RecordingError> {
    if frames.is_empty() {
        return Err(RecordingError::invalid(path, "no keypoint rows"));
    }
    let mut ids: HashMap<&str, usize> = HashMap::new();
    let mut names: Vec<String> = Vec::new();
    let mut person_of = Vec::with_capacity(frames.len());
    for f in frames {
        let id = f.person.as_deref().unwrap_or("");
        let p = *ids.entry(id).or_insert_with(|| {
            names.push(if id.is_empty() { format!("person{}", names.len()) } else { id.to_string() });
            names.len() - 1
        });
        person_of.push(p);
    }
    let rate = match rate_hz {
        Some(r) => r,
        None => {
            let mut ts: Vec<f64> = frames.iter().zip(&person_of).filter(|(_, p)| **p == 0).map(|(f, _)| f.t_s).collect();
            ts.sort_by(f64::total_cmp);
            let mut dts: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 1e-9).collect();
            dts.sort_by(f64::total_cmp);
            match dts.get(dts.len() / 2) {
                // Rounded to 0.001 Hz: the time column's decimals make 30 Hz read as 30.0003.
                Some(&d) => (1000.0 / d).round() / 1000.0,
                None => {
                    return Err(RecordingError::invalid(
                        path,
                        "fewer than two distinct time stamps to infer the frame rate from; give the rate",
                    ));
                }
            }
        }
    };
    if !(rate > 0.0 && rate <= 100_000.0) {
        return Err(RecordingError::invalid(path, format!("frame rate must be in (0, 100000] Hz, got {rate}")));
    }
    let t0 = frames.iter().map(|f| f.t_s).fold(f64::INFINITY, f64::min);
    let max_frames = frames.len().saturating_mul(100).saturating_add(10_000).min(50_000_000);
    let mut tracks: Vec<Track> = names.iter().map(|n| Track::new(n.clone())).collect();
    let mut taken: Vec<Vec<bool>> = vec![Vec::new(); tracks.len()];
    for (row, f) in frames.iter().enumerate() {
        let m = map(layout, &f.keypoints, s).map_err(|e| RecordingError::invalid(path, format!("row {}: {e}", row + 1)))?;
        let idx = ((f.t_s - t0) * rate).round();
        if !(idx < max_frames as f64) {
            return Err(RecordingError::invalid(path, format!("row {}: t_s = {} is too far from the first row", row + 1, f.t_s)));
        }
        let idx = idx as usize;
        let p = person_of[row];
        let tr = &mut tracks[p];
        if tr.frames.len() <= idx {
            tr.frames.resize(idx + 1, [[f64::NAN; 3]; NUM_JOINTS]);
            tr.valid.resize(idx + 1, 0);
            taken[p].resize(idx + 1, false);
        } else if taken[p][idx] {
            return Err(RecordingError::invalid(
                path,
                format!("row {}: person {} already has a row in frame {idx} (t_s = {})", row + 1, tr.name, f.t_s),
            ));
        }
        taken[p][idx] = true;
        tr.frames[idx] = m.joints;
        tr.valid[idx] = m.valid;
    }
    // Every track spans the whole recording; frames without a row are gaps.
    let n = tracks.iter().map(|t| t.frames.len()).max().unwrap_or(0);
    for tr in &mut tracks {
        tr.frames.resize(n, [[f64::NAN; 3]; NUM_JOINTS]);
        tr.valid.resize(n, 0);
    }
    Ok(Recording {
        source: path.to_path_buf(),
        rate_hz: rate,
        subject: None,
        task: None,
        synthetic: false,
        cycle_starts: None,
        people: tracks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::ALL_JOINTS_VALID;

    const S: TrackerSettings = TrackerSettings { min_confidence: 0.5 };

    /// A pose whose neck and spine follow the layout's rules where it has no keypoint for them.
    fn pose_for(layout: Layout) -> Pose {
        let mut p = crate::testkit::task_pose(0.3, 1.0);
        if matches!(layout.sources()[2], Source::Mid(..)) {
            p[2] = mid(&p[4], &p[7]);
        }
        if layout.sources()[1] == Source::SpineRule {
            p[1] = [0, 1, 2].map(|v| p[0][v] + SPINE_FRACTION * (p[2][v] - p[0][v]));
        }
        p
    }

    /// Put `layout`'s keypoints where the ten joints say, the others at plausible places.
    pub(super) fn render(layout: Layout, p: &Pose) -> Vec<Keypoint> {
        let at = |base: [f64; 3], d: [f64; 3]| Keypoint::new([base[0] + d[0], base[1] + d[1], base[2] + d[2]], 0.9);
        let names = layout.keypoint_names();
        // Plausible defaults by name: legs below the hip, face in front of the head, hand
        // keypoints beyond the wrist, clavicles between neck and shoulder.
        let mut kp: Vec<Keypoint> = names
            .iter()
            .map(|n| {
                let n = n.to_ascii_lowercase();
                let left = n.contains("left") || n.starts_with('l') && !n.starts_with("lo");
                let side = if left { -1.0 } else { 1.0 };
                let (hip, head) = (p[0], p[3]);
                if n.contains("knee") {
                    at(hip, [0.1 * side, 0.0, -0.45])
                } else if n.contains("ankle") || n.contains("heel") || n.contains("foot") || n.contains("toe") {
                    at(hip, [0.1 * side, 0.05, -0.9])
                } else if n.contains("hip") {
                    at(hip, [0.1 * side, 0.0, 0.0])
                } else if n.contains("eye") || n.contains("nose") || n.contains("mouth") {
                    at(head, [0.03 * side, 0.09, 0.0])
                } else if n.contains("ear") {
                    at(head, [0.07 * side, 0.0, 0.0])
                } else if n.contains("head") && !n.contains("hand") {
                    at(head, [0.0; 3])
                } else if n.contains("spine") || n.contains("pelvis") || n.contains("neck") {
                    at(mid(&hip, &p[2]), [0.0; 3])
                } else if n.contains("clavicle") {
                    at(mid(&p[2], if left { &p[4] } else { &p[7] }), [0.0; 3])
                } else {
                    let hand = if left { p[6] } else { p[9] };
                    at(hand, [0.0, 0.05, -0.03])
                }
            })
            .collect();
        let sources = layout.sources();
        for j in 0..NUM_JOINTS {
            match sources[j] {
                Source::One(a) => kp[a] = Keypoint::new(p[j], 0.9),
                Source::Mid(a, b) => {
                    // Symmetric about the joint, 0.07 m either side along x.
                    let half = if j == Joint::Head as usize { 0.07 } else { 0.0 };
                    let (l, r) = if j == Joint::Hip as usize { (0.1, 0.1) } else { (half, half) };
                    let sa = if names[a].to_ascii_lowercase().starts_with('l') { -1.0 } else { 1.0 };
                    if j == Joint::Neck as usize {
                        continue; // the shoulders are set by their own joints
                    }
                    kp[a] = at(p[j], [sa * l, 0.0, 0.0]);
                    kp[b] = at(p[j], [-sa * r, 0.0, 0.0]);
                }
                Source::SpineRule => {}
            }
        }
        kp
    }

    fn close(a: &Pose, b: &Pose, tol: f64) -> bool {
        (0..NUM_JOINTS).all(|j| crate::skeleton::dist3(&a[j], &b[j]) <= tol)
    }

    #[test]
    fn tracker_names_are_the_layouts_lengths_and_unique() {
        let lens = [17, 25, 33, 32, 34, 38];
        for (l, n) in LAYOUTS.iter().zip(lens) {
            assert_eq!(l.len(), n, "{l}");
            let mut v: Vec<String> = l.keypoint_names().iter().map(|s| s.to_ascii_lowercase()).collect();
            v.sort();
            v.dedup();
            assert_eq!(v.len(), n, "{l}: duplicate names");
            assert!(n <= MAX_KEYPOINTS);
            assert_eq!(l.cli_name().parse::<Layout>(), Ok(*l));
        }
        assert!("coco18".parse::<Layout>().unwrap_err().contains("coco17"));
    }

    /// The index tables name the keypoints the module doc's table names.
    #[test]
    fn tracker_tables_match_the_documented_names() {
        let want: [(Layout, [&str; NUM_JOINTS]); 6] = [
            (
                Layout::Coco17,
                [
                    "left_hip+right_hip",
                    "spine",
                    "left_shoulder+right_shoulder",
                    "left_ear+right_ear",
                    "left_shoulder",
                    "left_elbow",
                    "left_wrist",
                    "right_shoulder",
                    "right_elbow",
                    "right_wrist",
                ],
            ),
            (
                Layout::Body25,
                ["MidHip", "spine", "Neck", "LEar+REar", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist"],
            ),
            (
                Layout::MediaPipe33,
                [
                    "left_hip+right_hip",
                    "spine",
                    "left_shoulder+right_shoulder",
                    "left_ear+right_ear",
                    "left_shoulder",
                    "left_elbow",
                    "left_wrist",
                    "right_shoulder",
                    "right_elbow",
                    "right_wrist",
                ],
            ),
            (
                Layout::Kinect32,
                [
                    "PELVIS",
                    "SPINE_NAVEL",
                    "NECK",
                    "HEAD",
                    "SHOULDER_LEFT",
                    "ELBOW_LEFT",
                    "WRIST_LEFT",
                    "SHOULDER_RIGHT",
                    "ELBOW_RIGHT",
                    "WRIST_RIGHT",
                ],
            ),
            (
                Layout::Zed34,
                [
                    "PELVIS",
                    "NAVAL_SPINE",
                    "NECK",
                    "HEAD",
                    "LEFT_SHOULDER",
                    "LEFT_ELBOW",
                    "LEFT_WRIST",
                    "RIGHT_SHOULDER",
                    "RIGHT_ELBOW",
                    "RIGHT_WRIST",
                ],
            ),
            (
                Layout::Zed38,
                [
                    "PELVIS",
                    "SPINE_2",
                    "NECK",
                    "LEFT_EAR+RIGHT_EAR",
                    "LEFT_SHOULDER",
                    "LEFT_ELBOW",
                    "LEFT_WRIST",
                    "RIGHT_SHOULDER",
                    "RIGHT_ELBOW",
                    "RIGHT_WRIST",
                ],
            ),
        ];
        for (l, names) in want {
            let n = l.keypoint_names();
            for j in 0..NUM_JOINTS {
                let got = match l.sources()[j] {
                    Source::One(a) => n[a].to_string(),
                    Source::Mid(a, b) => {
                        let (a, b) = if n[a] < n[b] { (n[a], n[b]) } else { (n[b], n[a]) };
                        format!("{a}+{b}")
                    }
                    Source::SpineRule => "spine".to_string(),
                };
                let mut w: Vec<&str> = names[j].split('+').collect();
                w.sort();
                assert_eq!(got, w.join("+"), "{l} joint {}", crate::skeleton::JOINT_NAMES[j]);
            }
        }
    }

    #[test]
    fn tracker_round_trip_every_layout_within_1_cm() {
        for l in LAYOUTS {
            let p = pose_for(l);
            let kp = render(l, &p);
            let m = map(l, &kp, &S).unwrap();
            assert_eq!(m.valid, ALL_JOINTS_VALID, "{l}");
            assert!(close(&m.joints, &p, 0.01), "{l}: {:?} vs {p:?}", m.joints);
        }
        // The per-layout functions are the same mapping.
        type MapFn = fn(&[Keypoint], &TrackerSettings) -> Result<Mapped, TrackerError>;
        let fns: [MapFn; 6] = [from_coco17, from_body25, from_mediapipe33, from_kinect32, from_zed34, from_zed38];
        for (l, f) in LAYOUTS.iter().zip(fns) {
            let kp = render(*l, &pose_for(*l));
            assert_eq!(f(&kp, &S), map(*l, &kp, &S));
        }
    }

    /// Each keypoint a joint is built from, dropped alone, clears exactly that joint's bit (and
    /// the spine's where the spine rule uses that joint); a keypoint no joint uses clears none.
    #[test]
    fn tracker_dropped_keypoint_clears_exactly_the_affected_bits() {
        for l in LAYOUTS {
            let kp0 = render(l, &pose_for(l));
            let sources = l.sources();
            for k in 0..l.len() {
                let mut expect = ALL_JOINTS_VALID;
                for j in 0..NUM_JOINTS {
                    let uses = match sources[j] {
                        Source::One(a) => a == k,
                        Source::Mid(a, b) => a == k || b == k,
                        Source::SpineRule => false,
                    };
                    if uses {
                        expect &= !(1 << j);
                    }
                }
                if sources[1] == Source::SpineRule && expect & 0b101 != 0b101 {
                    expect &= !(1 << 1);
                }
                for conf in [0.0, 0.49] {
                    let mut kp = kp0.clone();
                    kp[k].conf = conf;
                    kp[k].pos = [f64::NAN; 3];
                    let m = map(l, &kp, &S).unwrap();
                    assert_eq!(m.valid, expect, "{l}: {} at confidence {conf}", l.keypoint_names()[k]);
                    for j in 0..NUM_JOINTS {
                        assert_eq!(m.joints[j][0].is_nan(), expect & (1 << j) == 0);
                    }
                }
            }
        }
    }

    #[test]
    fn tracker_confidence_threshold_is_the_setting() {
        let l = Layout::Coco17;
        let mut kp = render(l, &pose_for(l));
        kp[9].conf = 0.3; // left_wrist
        assert_eq!(map(l, &kp, &S).unwrap().valid, ALL_JOINTS_VALID & !(1 << 6));
        assert_eq!(map(l, &kp, &TrackerSettings { min_confidence: 0.3 }).unwrap().valid, ALL_JOINTS_VALID);
        assert_eq!(TrackerSettings::default(), S);
    }

    #[test]
    fn tracker_bad_input_is_an_error_naming_layout_and_keypoint() {
        for l in LAYOUTS {
            let kp = render(l, &pose_for(l));
            let e = map(l, &kp[..l.len() - 1], &S).unwrap_err();
            assert_eq!(e, TrackerError::Count { layout: l.name(), expected: l.len(), got: l.len() - 1 });
            assert!(e.to_string().contains(l.name()), "{e}");
            let mut long = kp.clone();
            long.push(Keypoint::MISSING);
            assert!(map(l, &long, &S).unwrap_err().to_string().contains(&format!("expected {} keypoints", l.len())));
            assert!(map(l, &[], &S).is_err());
        }
        let l = Layout::Body25;
        let mut kp = render(l, &pose_for(l));
        kp[4].pos[1] = f64::NAN;
        let e = map(l, &kp, &S).unwrap_err().to_string();
        assert!(e.contains("OpenPose BODY_25") && e.contains("RWrist") && e.contains(" y "), "{e}");
        kp[4].pos[1] = 0.0;
        kp[20].conf = f64::INFINITY;
        let e = map(l, &kp, &S).unwrap_err().to_string();
        assert!(e.contains("LSmallToe") && e.contains("confidence"), "{e}");
    }

    #[test]
    fn tracker_write_into_a_pose_frame() {
        let l = Layout::Zed38;
        let mut kp = render(l, &pose_for(l));
        kp[17].conf = 0.0;
        let m = map(l, &kp, &S).unwrap();
        let mut f = PoseFrame { seq: 7, person: 3, ..PoseFrame::default() };
        m.write_into(&mut f);
        assert_eq!((f.seq, f.person, f.valid), (7, 3, ALL_JOINTS_VALID & !(1 << 9)));
        assert_eq!(f.joints[9], [0.0; 3]);
        assert!((f.joints[0][2] as f64 - m.joints[0][2]).abs() < 1e-6);
    }

    #[test]
    fn tracker_keypoint_csv_round_trip_and_recording() {
        let l = Layout::Coco17;
        let mut frames = Vec::new();
        for i in 0..4 {
            for who in ["a", "b"] {
                let mut kp = render(l, &pose_for(l));
                if who == "b" && i == 2 {
                    kp[10] = Keypoint::MISSING; // right_wrist
                }
                frames.push(KeypointFrame { t_s: 1.0 + i as f64 / 30.0, person: Some(who.to_string()), keypoints: kp });
            }
        }
        let path = Path::new("kp.csv");
        let mut buf = Vec::new();
        write_keypoint_csv(&mut buf, l, &frames, path).unwrap();
        let text = String::from_utf8(buf.clone()).unwrap();
        assert!(text.starts_with("t_s,person,nose_x,nose_y,nose_z,nose_conf,left_eye_x,"), "{text}");
        assert!(text.lines().next().unwrap().ends_with("right_ankle_z,right_ankle_conf"));
        let back = parse_keypoint_csv(&buf, path, l).unwrap();
        assert_eq!(back.len(), frames.len());
        assert_eq!(back[5].keypoints[10].conf, 0.0);
        let rec = to_recording(&back, l, &S, None, path).unwrap();
        assert!((rec.rate_hz - 30.0).abs() < 1e-6, "{}", rec.rate_hz);
        assert_eq!(rec.people.len(), 2);
        assert_eq!(rec.people[1].name, "b");
        assert_eq!(rec.people[0].valid, vec![ALL_JOINTS_VALID; 4]);
        assert_eq!(rec.people[1].valid[2], ALL_JOINTS_VALID & !(1 << 9));
        assert!(close(&rec.people[0].frames[1], &pose_for(l), 0.01));
    }

    #[test]
    fn tracker_keypoint_csv_errors_name_line_and_column() {
        let l = Layout::Coco17;
        let path = Path::new("kp.csv");
        let e = parse_keypoint_csv(b"t_s,nose_x\n0,1\n", path, l).unwrap_err().to_string();
        assert!(e.contains("kp.csv:1") && e.contains("nose_y"), "{e}");
        let mut buf = Vec::new();
        let kp = render(l, &pose_for(l));
        write_keypoint_csv(&mut buf, l, &[KeypointFrame { t_s: 0.0, person: None, keypoints: kp }], path).unwrap();
        let text = String::from_utf8(buf).unwrap().replacen(",0.9000,", ",abc,", 1);
        let e = parse_keypoint_csv(text.as_bytes(), path, l).unwrap_err().to_string();
        assert!(e.contains("kp.csv:2") && e.contains("nose_conf") && e.contains("abc"), "{e}");
        let e = parse_keypoint_csv(b"# nothing\n", path, l).unwrap_err().to_string();
        assert!(e.contains("COCO-17"), "{e}");
        let frames = [KeypointFrame { t_s: 0.0, person: None, keypoints: vec![Keypoint::MISSING; 3] }];
        assert!(to_recording(&frames, l, &S, Some(30.0), path).unwrap_err().to_string().contains("COCO-17: expected 17"));
    }
}
