//! Recordings in: motion-capture files → the 10-joint skeleton in the cell frame
//! (metres, z up, right-handed).
//!
//! Formats: Acclaim ASF/AMC (HDM05), BVH (CMU-style), the forewarn CSV layout, the KTH handover
//! CSV folders (two people). Every reader returns a [`Recording`]; a malformed file gives a
//! [`RecordingError`] naming the file, the line and what was expected. No input may panic.
//!
//! With the `tools` feature also the cycles in a recording ([`segment`], what `fit` builds its
//! reference from) and the report of `forewarn inspect-recording` ([`inspect`]). This module
//! imports nothing of [`crate::fit`]: the dependency goes one way, fit → recording.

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

pub mod asf;
pub mod bvh;
pub mod csv;
#[cfg(feature = "offline")]
pub mod inspect;
pub mod kth;
#[cfg(feature = "offline")]
pub mod segment;
mod text;

use std::path::Path;

/// Why a recording could not be read. Every variant names the file; parse errors also name the
/// line (1-based) and what was expected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingError {
    /// The file or folder could not be read.
    #[error("{path}: {source}")]
    Io {
        /// File or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A line did not hold what the format requires.
    #[error("{path}:{line}: expected {expected}, found {found}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line number (0 = the file as a whole, e.g. at its end).
        line: usize,
        /// What the format requires there.
        expected: String,
        /// What was there (shortened).
        found: String,
    },
    /// The file is well-formed text but cannot be used (missing joints, no frames, …).
    #[error("{path}: {message}")]
    Invalid {
        /// File or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The format could not be told from the extension or the content.
    #[error("{path}: unknown recording format (expected .csv, .amc, .bvh or a KTH handover folder)")]
    UnknownFormat {
        /// File.
        path: PathBuf,
    },
    /// An AMC clip's ASF skeleton was not given and not found by name.
    #[error("{path}: no ASF skeleton given (--asf) and none found; looked for {}", .searched.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))]
    MissingSkeleton {
        /// The AMC clip.
        path: PathBuf,
        /// Where the skeleton was looked for.
        searched: Vec<PathBuf>,
    },
}

impl RecordingError {
    pub(crate) fn parse(path: &Path, line: usize, expected: impl Into<String>, found: impl AsRef<str>) -> Self {
        let f = found.as_ref();
        let found = if f.is_empty() {
            "nothing".to_string()
        } else if f.chars().count() > 60 {
            format!("`{}…`", f.chars().take(60).collect::<String>())
        } else {
            format!("`{f}`")
        };
        RecordingError::Parse { path: path.to_path_buf(), line, expected: expected.into(), found }
    }

    pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Self {
        RecordingError::Invalid { path: path.to_path_buf(), message: message.into() }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        RecordingError::Io { path: path.to_path_buf(), source }
    }
}

/// The recording formats [`load`] understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// The forewarn CSV layout ([`csv`]).
    Csv,
    /// Acclaim AMC motion with its ASF skeleton ([`asf`]).
    Amc,
    /// Biovision BVH ([`bvh`]).
    Bvh,
    /// A KTH handover folder of per-segment CSVs ([`kth`]).
    KthFolder,
}

impl Format {
    /// Human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "forewarn CSV",
            Format::Amc => "Acclaim ASF/AMC",
            Format::Bvh => "BVH",
            Format::KthFolder => "KTH handover folder",
        }
    }
}

/// Options for [`load`]; `Default` reads every format with its documented defaults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadOptions {
    /// ASF skeleton for an AMC clip. `None`: found by name (see [`asf::find_skeleton`]).
    pub asf: Option<PathBuf>,
    /// Override the frame rate (Hz). Defaults: CSV header, AMC `_120` in the name (else 120),
    /// BVH `Frame Time`, KTH 120.
    pub rate_hz: Option<f64>,
    /// BVH: metres per file unit. `None`: decided from the skeleton's rest height
    /// (see [`bvh`]).
    pub bvh_scale: Option<f64>,
    /// BVH: the file's up axis (default Y, as in CMU and most BVH files).
    pub bvh_z_up: bool,
}

/// Tell the format of `path` from its extension, else from its first bytes.
pub fn detect_format(path: &Path) -> Result<Format, RecordingError> {
    let meta = std::fs::metadata(path).map_err(|e| RecordingError::io(path, e))?;
    if meta.is_dir() {
        return Ok(Format::KthFolder);
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("amc") => return Ok(Format::Amc),
        Some("bvh") => return Ok(Format::Bvh),
        Some("asf") => {
            return Err(RecordingError::invalid(
                path,
                "an ASF file is a skeleton without motion; pass the .amc clip (and this file with --asf)",
            ));
        }
        _ => {}
    }
    let mut head = vec![0u8; 512];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| RecordingError::io(path, e))?;
        f.read(&mut head).map_err(|e| RecordingError::io(path, e))?
    };
    head.truncate(n);
    let text: String = head.iter().map(|&b| b as char).collect();
    let first = text.lines().next().unwrap_or("").trim();
    if first.starts_with("HIERARCHY") {
        Ok(Format::Bvh)
    } else if first.eq_ignore_ascii_case("x,y,z,q0,q1,q2,q3") {
        Ok(Format::KthFolder)
    } else if first.starts_with('#') || first.starts_with("t,") {
        if text.contains(":FULLY-SPECIFIED") { Ok(Format::Amc) } else { Ok(Format::Csv) }
    } else if first.starts_with(':') {
        Ok(Format::Amc)
    } else if ext.as_deref() == Some("csv") {
        Ok(Format::Csv)
    } else {
        Err(RecordingError::UnknownFormat { path: path.to_path_buf() })
    }
}

/// Read any supported recording into the 10-joint skeleton in the cell frame.
///
/// Dispatches on [`detect_format`]: `.csv` → [`csv::read`], `.amc` → [`asf::load_amc`],
/// `.bvh` → [`bvh::read`], a folder (or one `*_pose_saved.csv` file of it) → [`kth::read_folder`].
///
/// # Errors
/// [`RecordingError`] naming the file, and for parse errors the line and what was expected.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Recording, RecordingError> {
    let fmt = detect_format(path)?;
    tracing::debug!(path = %path.display(), format = fmt.name(), "loading recording");
    let mut rec = match fmt {
        Format::Csv => csv::read(path)?,
        Format::Amc => asf::load_amc(path, opts.asf.as_deref(), opts.rate_hz)?,
        Format::Bvh => bvh::read(path, opts)?,
        Format::KthFolder => {
            let dir = if path.is_dir() { path } else { path.parent().unwrap_or(Path::new(".")) };
            kth::read_folder(dir, opts.rate_hz)?
        }
    };
    if fmt == Format::Csv
        && let Some(r) = opts.rate_hz
    {
        rec.rate_hz = check_rate(path, r)?;
    }
    Ok(rec)
}

pub(crate) fn check_rate(path: &Path, r: f64) -> Result<f64, RecordingError> {
    if r.is_finite() && r > 0.0 && r <= 100_000.0 {
        Ok(r)
    } else {
        Err(RecordingError::invalid(path, format!("frame rate must be in (0, 100000] Hz, got {r}")))
    }
}

impl Track {
    /// An empty track with this name.
    pub fn new(name: impl Into<String>) -> Self {
        Track { name: name.into(), frames: Vec::new(), valid: Vec::new() }
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when the track holds no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

impl Recording {
    /// Number of frames (the longest track).
    pub fn frames(&self) -> usize {
        self.people.iter().map(|t| t.frames.len()).max().unwrap_or(0)
    }

    /// Duration, s: frames / rate.
    pub fn duration_s(&self) -> f64 {
        if self.rate_hz > 0.0 { self.frames() as f64 / self.rate_hz } else { 0.0 }
    }
}

/// All ten joints tracked.
pub const ALL_VALID: u32 = (1 << crate::skeleton::NUM_JOINTS) - 1;
