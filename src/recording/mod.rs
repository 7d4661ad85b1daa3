//! Recordings in: motion-capture files → the 10-joint skeleton in the cell frame
//! (metres, z up, right-handed).
//!
//! Formats: Acclaim ASF/AMC (HDM05), BVH (CMU-style), the forewarn CSV layout, the KTH handover
//! CSV folders (two people). Every reader returns a [`Recording`]; a malformed file gives a
//! [`RecordingError`] naming the file, the line and what was expected. No input may panic.

use std::path::PathBuf;

use crate::skeleton::Pose;

/// One person's track in a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Name of the person (subject code, "giver"/"taker", "person0", …).
    pub name: String,
    /// Joint positions per frame, m, cell frame, z up.
    pub frames: Vec<Pose>,
    /// Per frame: bit j = joint j tracked (all ten for mocap without gaps).
    pub valid: Vec<u32>,
}

/// A recording: one or more people tracked at one frame rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// File (or folder) it was read from.
    pub source: PathBuf,
    /// Frames per second.
    pub rate_hz: f64,
    /// Subject code when known (HDM05 file names carry it; CSV headers may).
    pub subject: Option<String>,
    /// Task / motion class when known.
    pub task: Option<String>,
    /// True for the bundled synthetic generator's output.
    pub synthetic: bool,
    /// Known cycle start frames (the generator writes them), if any.
    pub cycle_starts: Option<Vec<usize>>,
    /// The tracked people.
    pub people: Vec<Track>,
}
