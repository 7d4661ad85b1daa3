//! The model file: a versioned, self-describing, checksummed binary form of [`Model`].
//!
//! Written by `forewarn fit`, read by `run`, `eval`, `inspect` and the tests; [`load_model`]
//! takes a model spec (a file, or the model built into the binary) as `forewarn run --model` does. Loading a
//! 1,350-model file is one read, one CRC pass and a copy of the arrays (milliseconds).
//!
//! # Format, version 2 (all integers and floats little-endian)
//! | offset | size | content |
//! |---|---|---|
//! | 0 | 8 | magic `FWMODEL\0` |
//! | 8 | 4 | format version (u32) = [`FORMAT_VERSION`] |
//! | 12 | 4 | header length H (u32) |
//! | 16 | H | header: UTF-8 JSON ([`Header`]): skeleton id, joints, channels, rate, l, k, m, R, λ, bone lengths, reference length, cycles, model count, uncertainty method, provenance, storage precision, payload size, layout text |
//! | 16 + H | P | payload (below) |
//! | 16 + H + P | 4 | CRC-32 (IEEE, `crc32fast`) of every preceding byte |
//!
//! Payload: the reference (n × 30 f64, frame-major, then joint, then axis: `t·30 + 3j + v`), the
//! reference spread (same), then per model: `newest` (u32), `sweeps` (u32), `objective` (f64),
//! `b` (900 values, `b[p + 30 q]`), `sigma_angle` (k·30), `sigma_m` (k·10), the last three in the
//! header's precision; then (version 2) the recorded cycles of the run-time ensemble
//! ([`Model::cycles`]): for each cycle in the header's `cycle_lengths`, its frames' positions
//! (`t·30 + 3j + v`, m) in the header's precision (f32 rounds a position by < 0.1 µm).
//!
//! # Versions
//! Version 2 (2026-12-20) adds the recorded cycles and the ensemble's spread scale
//! (`cycle_lengths`, `ensemble_sigma_scale` in the header). A version-1 file still loads, with no
//! cycles: the seed's method runs on it, and the ensemble (the sidecar's default method) refuses
//! it with a message that says how to refit ([`crate::ensemble::EnsembleError::NoCycles`]).
//!
//! # Precision
//! [`Precision::F32`] (the default) stores the per-model arrays as f32: a relative rounding of at
//! most 2⁻²⁴ ≈ 6e-8 per entry. A predicted angle sums 30 products of angles (≤ π) and
//! coefficients (|b| ≲ 1), so it moves by ≲ 30·π·6e-8 ≈ 6e-6 rad — a few µm at the end of a
//! 1 m chain, far below motion-capture noise. It halves the file (the default synthetic model
//! stays far under 8 MB). [`Precision::F64`] stores them exactly. The reference, its spread and
//! the bone lengths are always f64.
//!
//! # Checks on load
//! Magic, version, header, total length (truncation), CRC, skeleton (id and joint count against
//! [`crate::skeleton::NUM_JOINTS`]), array sizes, then [`Model::validate`] (finiteness, order).
//! Each failure is its own [`ModelFileError`] variant carrying the values involved.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::model::{Model, ModelInvalid, Provenance, RegressionModel, SKELETON_ID, UncertaintyMethod};
use crate::skeleton::{Lengths, NUM_CHANNELS, NUM_JOINTS};

/// File magic.
pub const MAGIC: [u8; 8] = *b"FWMODEL\0";
/// The format version this build writes.
pub const FORMAT_VERSION: u32 = 2;
/// The oldest format version this build reads.
pub const OLDEST_READABLE_VERSION: u32 = 1;
const PREFIX: usize = 16;

/// Storage precision of the per-model arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 4-byte floats (see the module doc for the error bound).
    #[default]
    F32,
    /// 8-byte floats (exact).
    F64,
}

impl Precision {
    fn bytes(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::F64 => 8,
        }
    }
}

/// The JSON header: everything but the big arrays, readable with any JSON tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Skeleton identifier ([`SKELETON_ID`]).
    pub skeleton: String,
    /// Joints per frame.
    pub num_joints: usize,
    /// Angle channels per frame.
    pub num_channels: usize,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// l, frames.
    pub window: usize,
    /// k, frames.
    pub horizon: usize,
    /// m, frames.
    pub stride: usize,
    /// CP rank R.
    pub rank: usize,
    /// Ridge penalty λ.
    pub lambda: f64,
    /// Fixed segment lengths, m.
    pub bone_lengths: Lengths,
    /// Reference frames n.
    pub reference_len: usize,
    /// Cycles averaged into the reference.
    pub cycles_used: usize,
    /// Number of regression models.
    pub models: usize,
    /// How the uncertainty was computed.
    pub uncertainty: UncertaintyMethod,
    /// Where the model came from.
    pub provenance: Provenance,
    /// Storage precision of the per-model arrays.
    pub precision: Precision,
    /// Payload size, bytes.
    pub payload_bytes: u64,
    /// Human-readable payload layout.
    pub layout: String,
    /// Frames of each recorded cycle stored after the models (version 2; empty in version 1).
    #[serde(default)]
    pub cycle_lengths: Vec<usize>,
    /// The ensemble's spread scale ([`Model::ensemble_sigma_scale`]; 1 in version 1).
    #[serde(default = "one")]
    pub ensemble_sigma_scale: f64,
}

fn one() -> f64 {
    1.0
}

/// Why a model file could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelFileError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file ends before the length its header announces.
    #[error("model file truncated: {actual} bytes, the header announces {expected}")]
    Truncated {
        /// Bytes the header announces (or the minimum for the fixed prefix).
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// The file is longer than its header announces.
    #[error("model file has {actual} bytes, the header announces {expected}: trailing data")]
    TrailingData {
        /// Bytes the header announces.
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// Not a forewarn model file.
    #[error("not a forewarn model file: magic {found:?}, expected {expected:?}")]
    BadMagic {
        /// The first 8 bytes.
        found: [u8; 8],
        /// [`MAGIC`].
        expected: [u8; 8],
    },
    /// A format version this build does not read.
    #[error(
        "model file format version {found}; this build reads versions 1 to {supported} (refit the model with this build's `forewarn fit`, see models/README.md)"
    )]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// [`FORMAT_VERSION`].
        supported: u32,
    },
    /// The stored checksum does not match the content.
    #[error("model file corrupted: CRC-32 stored {stored:#010x}, computed {computed:#010x}")]
    Checksum {
        /// CRC in the file.
        stored: u32,
        /// CRC of the content.
        computed: u32,
    },
    /// The header is not valid JSON of the expected shape.
    #[error("model file header: {reason}")]
    Header {
        /// What is wrong.
        reason: String,
    },
    /// The file was fitted for another skeleton.
    #[error(
        "model file is for skeleton {found_id:?} with {found_joints} joints ({found_channels} channels); this build uses {expected_id:?} with {expected_joints} joints"
    )]
    Skeleton {
        /// Skeleton id in the file.
        found_id: String,
        /// Joints in the file.
        found_joints: usize,
        /// Channels in the file.
        found_channels: usize,
        /// [`SKELETON_ID`].
        expected_id: String,
        /// [`NUM_JOINTS`].
        expected_joints: usize,
    },
    /// Header dimensions and payload size disagree.
    #[error("model file payload is {found} bytes, the header's dimensions need {expected}")]
    Dimensions {
        /// Bytes implied by the header's dimensions.
        expected: u64,
        /// `payload_bytes` in the header.
        found: u64,
    },
    /// The decoded model is inconsistent (non-finite values, bad order, …).
    #[error(transparent)]
    Invalid(#[from] ModelInvalid),
}

fn payload_size(n: usize, models: usize, horizon: usize, precision: Precision, cycle_lengths: &[usize]) -> u64 {
    let per_model = 4 + 4 + 8 + precision.bytes() * (NUM_CHANNELS * NUM_CHANNELS + horizon * (NUM_CHANNELS + NUM_JOINTS));
    let cycles: usize = cycle_lengths.iter().map(|l| l * NUM_CHANNELS * precision.bytes()).sum();
    (2 * n * NUM_CHANNELS * 8 + models * per_model + cycles) as u64
}

/// Encodes a model (validated first).
///
/// # Errors
/// [`ModelFileError::Invalid`] when the model fails [`Model::validate`].
pub fn to_bytes(model: &Model, precision: Precision) -> Result<Vec<u8>, ModelFileError> {
    model.validate()?;
    let n = model.reference.len();
    let cycle_lengths: Vec<usize> = model.cycles.iter().map(Vec::len).collect();
    let header = Header {
        skeleton: model.skeleton.clone(),
        num_joints: NUM_JOINTS,
        num_channels: NUM_CHANNELS,
        rate_hz: model.rate_hz,
        window: model.window,
        horizon: model.horizon,
        stride: model.stride,
        rank: model.rank,
        lambda: model.lambda,
        bone_lengths: model.bone_lengths,
        reference_len: n,
        cycles_used: model.cycles_used,
        models: model.models.len(),
        uncertainty: model.uncertainty,
        provenance: model.provenance.clone(),
        precision,
        payload_bytes: payload_size(n, model.models.len(), model.horizon, precision, &cycle_lengths),
        layout: "reference f64[n][10][3]; spread f64[n][10][3]; per model: newest u32, sweeps u32, objective f64, \
                 b[900] (b[p + 30 q]), sigma_angle[k][30], sigma_m[k][10] in `precision`; then per recorded cycle \
                 [cycle_lengths[c]][10][3] positions in `precision`; little-endian"
            .into(),
        cycle_lengths,
        ensemble_sigma_scale: model.ensemble_sigma_scale,
    };
    let json = serde_json::to_vec(&header).map_err(|e| ModelFileError::Header { reason: e.to_string() })?;
    let mut out = Vec::with_capacity(PREFIX + json.len() + header.payload_bytes as usize + 4);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&json);
    let start = out.len();
    for frames in [&model.reference, &model.reference_spread] {
        for f in frames.iter() {
            for j in f {
                for v in j {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    let put = |out: &mut Vec<u8>, xs: &[f64]| match precision {
        Precision::F32 => xs.iter().for_each(|x| out.extend_from_slice(&(*x as f32).to_le_bytes())),
        Precision::F64 => xs.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
    };
    for m in &model.models {
        out.extend_from_slice(&(m.newest as u32).to_le_bytes());
        out.extend_from_slice(&m.sweeps.to_le_bytes());
        out.extend_from_slice(&m.objective.to_le_bytes());
        put(&mut out, &m.b);
        put(&mut out, &m.sigma_angle);
        put(&mut out, &m.sigma_m);
    }
    for c in &model.cycles {
        for p in c {
            put(&mut out, p.as_flattened());
        }
    }
    debug_assert_eq!((out.len() - start) as u64, header.payload_bytes);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Writes a model with f32 storage of the per-model arrays ([`Precision::F32`]).
///
/// # Errors
/// Invalid model or an I/O failure (naming the path).
pub fn save(path: &Path, model: &Model) -> Result<(), ModelFileError> {
    save_with(path, model, Precision::F32)
}

/// Writes a model with the given storage precision.
///
/// # Errors
/// Invalid model or an I/O failure (naming the path).
pub fn save_with(path: &Path, model: &Model, precision: Precision) -> Result<(), ModelFileError> {
    let bytes = to_bytes(model, precision)?;
    let io = |source| ModelFileError::Io { path: path.display().to_string(), source };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(path, bytes).map_err(io)
}

/// Reads and checks a model file.
///
/// # Errors
/// Every check of the module doc has its own variant; I/O errors name the path.
pub fn load(path: &Path) -> Result<Model, ModelFileError> {
    let bytes = std::fs::read(path).map_err(|source| ModelFileError::Io { path: path.display().to_string(), source })?;
    from_bytes(&bytes)
}

/// Reads only the header (after the same magic, version, length and CRC checks).
///
/// # Errors
/// As [`from_bytes`], without the payload checks.
pub fn header_of(bytes: &[u8]) -> Result<Header, ModelFileError> {
    checked_header(bytes).map(|(h, _)| h)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn checked_header(bytes: &[u8]) -> Result<(Header, usize), ModelFileError> {
    let len = bytes.len() as u64;
    if bytes.len() < 8 {
        return Err(ModelFileError::Truncated { expected: (PREFIX + 4) as u64, actual: len });
    }
    let mut magic = [0u8; 8];
    magic.copy_from_slice(&bytes[..8]);
    if magic != MAGIC {
        return Err(ModelFileError::BadMagic { found: magic, expected: MAGIC });
    }
    if bytes.len() < PREFIX + 4 {
        return Err(ModelFileError::Truncated { expected: (PREFIX + 4) as u64, actual: len });
    }
    let version = u32_at(bytes, 8);
    if !(OLDEST_READABLE_VERSION..=FORMAT_VERSION).contains(&version) {
        return Err(ModelFileError::UnsupportedVersion { found: version, supported: FORMAT_VERSION });
    }
    let hlen = u32_at(bytes, 12) as usize;
    if PREFIX + hlen + 4 > bytes.len() {
        return Err(ModelFileError::Truncated { expected: (PREFIX + hlen + 4) as u64, actual: len });
    }
    let crc_ok = || {
        let stored = u32_at(bytes, bytes.len() - 4);
        let computed = crc32fast::hash(&bytes[..bytes.len() - 4]);
        if stored == computed { Ok(()) } else { Err(ModelFileError::Checksum { stored, computed }) }
    };
    let header: Header = match serde_json::from_slice(&bytes[PREFIX..PREFIX + hlen]) {
        Ok(h) => h,
        Err(e) => {
            crc_ok()?; // a damaged header is corruption when the checksum says so
            return Err(ModelFileError::Header { reason: e.to_string() });
        }
    };
    let expected = (PREFIX + hlen) as u64 + header.payload_bytes + 4;
    if len < expected {
        return Err(ModelFileError::Truncated { expected, actual: len });
    }
    if len > expected {
        return Err(ModelFileError::TrailingData { expected, actual: len });
    }
    crc_ok()?;
    if header.skeleton != SKELETON_ID || header.num_joints != NUM_JOINTS || header.num_channels != NUM_CHANNELS {
        return Err(ModelFileError::Skeleton {
            found_id: header.skeleton.clone(),
            found_joints: header.num_joints,
            found_channels: header.num_channels,
            expected_id: SKELETON_ID.to_string(),
            expected_joints: NUM_JOINTS,
        });
    }
    if version < 2 && (!header.cycle_lengths.is_empty() || header.ensemble_sigma_scale != 1.0) {
        return Err(ModelFileError::Header { reason: "a version-1 header carries version-2 fields".into() });
    }
    let need = payload_size(header.reference_len, header.models, header.horizon, header.precision, &header.cycle_lengths);
    if need != header.payload_bytes {
        return Err(ModelFileError::Dimensions { expected: need, found: header.payload_bytes });
    }
    Ok((header, PREFIX + hlen))
}

/// Decodes and checks a model file's bytes.
///
/// # Errors
/// See [`ModelFileError`].
pub fn from_bytes(bytes: &[u8]) -> Result<Model, ModelFileError> {
    let (h, mut at) = checked_header(bytes)?;
    // sizes are consistent with the length (checked above), so the reads below stay in bounds
    let f64s = |count: usize, at: &mut usize| -> Vec<f64> {
        let v = bytes[*at..*at + 8 * count]
            .chunks_exact(8)
            .map(|c| {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                f64::from_le_bytes(a)
            })
            .collect();
        *at += 8 * count;
        v
    };
    let frames = |flat: Vec<f64>| -> Vec<[[f64; 3]; NUM_JOINTS]> {
        flat.chunks_exact(NUM_CHANNELS)
            .map(|c| {
                let mut a = [[0.0; 3]; NUM_JOINTS];
                for j in 0..NUM_JOINTS {
                    for v in 0..3 {
                        a[j][v] = c[3 * j + v];
                    }
                }
                a
            })
            .collect()
    };
    let reference = frames(f64s(h.reference_len * NUM_CHANNELS, &mut at));
    let reference_spread = frames(f64s(h.reference_len * NUM_CHANNELS, &mut at));
    let read = |count: usize, at: &mut usize| -> Vec<f64> {
        let w = h.precision.bytes();
        let v = bytes[*at..*at + w * count]
            .chunks_exact(w)
            .map(|c| match h.precision {
                Precision::F32 => {
                    let mut a = [0u8; 4];
                    a.copy_from_slice(c);
                    f32::from_le_bytes(a) as f64
                }
                Precision::F64 => {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(c);
                    f64::from_le_bytes(a)
                }
            })
            .collect();
        *at += w * count;
        v
    };
    let mut models = Vec::with_capacity(h.models);
    for _ in 0..h.models {
        let newest = u32_at(bytes, at) as usize;
        let sweeps = u32_at(bytes, at + 4);
        let mut o = [0u8; 8];
        o.copy_from_slice(&bytes[at + 8..at + 16]);
        at += 16;
        let b = read(NUM_CHANNELS * NUM_CHANNELS, &mut at);
        let sigma_angle = read(h.horizon * NUM_CHANNELS, &mut at);
        let sigma_m = read(h.horizon * NUM_JOINTS, &mut at);
        models.push(RegressionModel { newest, b, sigma_angle, sigma_m, objective: f64::from_le_bytes(o), sweeps });
    }
    let cycles: Vec<Vec<[[f64; 3]; NUM_JOINTS]>> =
        h.cycle_lengths.iter().map(|&len| frames(read(len * NUM_CHANNELS, &mut at))).collect();
    let model = Model {
        skeleton: h.skeleton,
        rate_hz: h.rate_hz,
        window: h.window,
        horizon: h.horizon,
        stride: h.stride,
        rank: h.rank,
        lambda: h.lambda,
        bone_lengths: h.bone_lengths,
        reference,
        reference_spread,
        cycles_used: h.cycles_used,
        models,
        uncertainty: h.uncertainty,
        provenance: h.provenance,
        cycles,
        ensemble_sigma_scale: h.ensemble_sigma_scale,
    };
    model.validate()?;
    Ok(model)
}

// ---------------------------------------------------------------------------------------------
// Model specs: a file, or the model built into the binary.

/// Short model spec for the bundled synthetic-task model: the same embedded, pre-fitted file as
/// [`crate::assets::BUILTIN_MODEL`] (`models/synthetic-default.fwm`, fitted by `forewarn fit`
/// with the command in models/README.md). Until 2026-12-20 this spec built a ridge model at
/// start-up; the sidecar needs no fitting code at run time now.
pub const BUILTIN_SYNTHETIC_MODEL: &str = "builtin:synthetic";

/// Getting the model failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelLoadError {
    /// The model file could not be read or is invalid.
    #[error("model file {path}: {cause}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        cause: String,
    },
}

/// The model named by `spec`: a model file written by `forewarn fit`, the embedded default
/// model ([`crate::assets::BUILTIN_MODEL`], also the fallback for an absent
/// [`crate::assets::DEFAULT_MODEL_FILE`]; [`BUILTIN_SYNTHETIC_MODEL`] names it too).
///
/// # Errors
/// [`ModelLoadError`] naming the file and the cause.
pub fn load_model(spec: &std::path::Path) -> Result<crate::model::Model, ModelLoadError> {
    let spec =
        if spec.as_os_str() == BUILTIN_SYNTHETIC_MODEL { std::path::Path::new(crate::assets::BUILTIN_MODEL) } else { spec };
    match crate::assets::model(spec) {
        Ok(crate::assets::Source::File) => model_file_load(spec),
        Ok(crate::assets::Source::Builtin { spec, data }) => {
            from_bytes(data).map_err(|e| ModelLoadError::File { path: spec.to_string(), cause: e.to_string() })
        }
        Err(e) => Err(ModelLoadError::File {
            path: e.spec,
            cause: format!("no such built-in model (known: {BUILTIN_SYNTHETIC_MODEL}, {})", e.known),
        }),
    }
}

fn model_file_load(path: &std::path::Path) -> Result<crate::model::Model, ModelLoadError> {
    if !path.exists() {
        return Err(ModelLoadError::File {
            path: path.display().to_string(),
            cause: format!("no such file (fit one with `forewarn fit`, or use `--model {BUILTIN_SYNTHETIC_MODEL}`)"),
        });
    }
    load(path).map_err(|e| ModelLoadError::File { path: path.display().to_string(), cause: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_spec_loads_a_model_file_or_the_embedded_one() {
        let builtin = load_model(std::path::Path::new(BUILTIN_SYNTHETIC_MODEL)).expect("builtin");
        assert!(builtin.provenance.synthetic);
        assert_eq!((builtin.window, builtin.horizon), (240, 60));
        // the embedded fitted file, with the recorded cycles the default forecaster replays
        let embedded = load_model(std::path::Path::new(crate::assets::BUILTIN_MODEL)).expect("embedded");
        assert_eq!(builtin, embedded);
        assert_eq!(builtin.cycles.len(), 9);
        crate::predict::Predictor::new(&builtin, &crate::predict::PredictorSettings::default()).expect("ensemble predictor");
        let dir = std::env::temp_dir().join(format!("forewarn-run-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("m.fwm");
        save(&path, &builtin).expect("save");
        let again = load_model(&path).expect("load file");
        assert_eq!(again.models.len(), builtin.models.len());
        let missing = load_model(&dir.join("absent.fwm")).expect_err("missing file");
        assert!(missing.to_string().contains("absent.fwm"), "{missing}");
    }

    pub(crate) fn small_model() -> Model {
        let n: usize = 12;
        let (window, horizon, stride) = (4, 2, 3);
        let frame = |t: usize| {
            let mut a = [[0.0; 3]; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                for v in 0..3 {
                    a[j][v] = 1.0 + 0.01 * (t + j + v) as f64;
                }
            }
            a
        };
        let models = (0..n.div_ceil(stride))
            .map(|i| RegressionModel {
                newest: window - 1 + i * stride,
                b: (0..900).map(|p| ((p * 7 + i) % 13) as f64 / 13.0 - 0.4).collect(),
                sigma_angle: (0..horizon * 30).map(|p| 0.01 + 1e-4 * p as f64).collect(),
                sigma_m: (0..horizon * 10).map(|p| 0.02 + 1e-3 * p as f64).collect(),
                objective: 12.5 + i as f64,
                sweeps: 7 + i as u32,
            })
            .collect();
        Model {
            skeleton: SKELETON_ID.into(),
            rate_hz: 30.0,
            window,
            horizon,
            stride,
            rank: 13,
            lambda: 50.0,
            bone_lengths: [1.0, 0.25, 0.25, 0.2, 0.18, 0.27, 0.25, 0.18, 0.27, 0.25],
            reference: (0..n).map(frame).collect(),
            reference_spread: (0..n).map(|t| [[0.01 * (t % 3) as f64; 3]; NUM_JOINTS]).collect(),
            cycles_used: 3,
            models,
            uncertainty: UncertaintyMethod::EnsembleClosedForm,
            provenance: Provenance {
                recordings: vec!["a.csv".into()],
                cycles: vec!["a.csv:0..12".into()],
                settings: "test".into(),
                forewarn_version: "0.1.0".into(),
                synthetic: true,
            },
            cycles: vec![(0..5).map(|t| [[0.1 * t as f64, 0.2, 1.0 + 0.01 * t as f64]; NUM_JOINTS]).collect(); 2],
            ensemble_sigma_scale: 1.7,
        }
    }

    #[test]
    fn round_trip_f64_is_exact_and_f32_within_its_rounding() {
        let m = small_model();
        let exact = from_bytes(&to_bytes(&m, Precision::F64).unwrap()).unwrap();
        assert_eq!(exact, m);
        let bytes = to_bytes(&m, Precision::F32).unwrap();
        let r = from_bytes(&bytes).unwrap();
        assert_eq!(r.reference, m.reference);
        assert_eq!(r.provenance, m.provenance);
        for (a, b) in r.models.iter().zip(&m.models) {
            assert_eq!(a.newest, b.newest);
            for (x, y) in a.b.iter().zip(&b.b) {
                assert!((x - y).abs() <= 6e-8 * y.abs(), "{x} vs {y}");
            }
        }
        assert!(bytes.len() < to_bytes(&m, Precision::F64).unwrap().len());
        assert_eq!(header_of(&bytes).unwrap().models, m.models.len());
    }

    #[test]
    fn truncated_file_is_named() {
        let b = to_bytes(&small_model(), Precision::F32).unwrap();
        for cut in [b.len() - 1, b.len() / 2, 30, 10, 3] {
            match from_bytes(&b[..cut]) {
                Err(ModelFileError::Truncated { actual, .. }) => assert_eq!(actual, cut as u64),
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
    }

    #[test]
    fn corrupted_payload_or_header_is_a_checksum_error() {
        let b = to_bytes(&small_model(), Precision::F32).unwrap();
        let mut c = b.clone();
        let k = c.len() - 100;
        c[k] ^= 0x40;
        assert!(matches!(from_bytes(&c), Err(ModelFileError::Checksum { .. })));
        let mut c = b.clone();
        c[20] ^= 0x01; // inside the JSON header
        assert!(matches!(from_bytes(&c), Err(ModelFileError::Checksum { .. })), "{:?}", from_bytes(&c));
    }

    #[test]
    fn other_version_and_foreign_file_are_named() {
        let mut b = to_bytes(&small_model(), Precision::F32).unwrap();
        b[8..12].copy_from_slice(&3u32.to_le_bytes());
        match from_bytes(&b) {
            Err(e @ ModelFileError::UnsupportedVersion { found: 3, supported: 2 }) => {
                assert!(e.to_string().contains("forewarn fit"), "{e}")
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(from_bytes(b"PK\x03\x04 not a model file"), Err(ModelFileError::BadMagic { .. })));
    }

    /// Re-encodes a file with an edited header (valid CRC), as another build would write it.
    fn with_header(m: &Model, edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
        let b = to_bytes(m, Precision::F32).unwrap();
        let hlen = u32_at(&b, 12) as usize;
        let mut h: serde_json::Value = serde_json::from_slice(&b[16..16 + hlen]).unwrap();
        edit(&mut h);
        let json = serde_json::to_vec(&h).unwrap();
        let mut out = b[..12].to_vec();
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&b[16 + hlen..b.len() - 4]);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    #[test]
    fn a_version_1_file_loads_without_recorded_cycles() {
        // a version-1 file: no cycles, no version-2 header fields, version 1 in the prefix
        let mut m = small_model();
        m.cycles.clear();
        m.ensemble_sigma_scale = 1.0;
        let mut b = with_header(&m, |h| {
            let o = h.as_object_mut().unwrap();
            o.remove("cycle_lengths");
            o.remove("ensemble_sigma_scale");
        });
        b[8..12].copy_from_slice(&1u32.to_le_bytes());
        let n = b.len();
        let crc = crc32fast::hash(&b[..n - 4]);
        b[n - 4..].copy_from_slice(&crc.to_le_bytes());
        let r = from_bytes(&b).unwrap();
        assert!(r.cycles.is_empty());
        assert_eq!(r.ensemble_sigma_scale, 1.0);
        assert_eq!(r.models.len(), m.models.len());
        // and version 2 keeps the cycles exactly
        let full = small_model();
        let r2 = from_bytes(&to_bytes(&full, Precision::F64).unwrap()).unwrap();
        assert_eq!(r2.cycles, full.cycles);
        let r3 = from_bytes(&to_bytes(&full, Precision::F32).unwrap()).unwrap();
        for (a, b) in r3.cycles.iter().flatten().flatten().flatten().zip(full.cycles.iter().flatten().flatten().flatten()) {
            assert!((a - b).abs() <= 1e-7 * b.abs().max(1.0), "{a} vs {b}");
        }
        assert_eq!(r2.ensemble_sigma_scale, 1.7);
    }

    #[test]
    fn other_skeleton_is_named() {
        let m = small_model();
        let b = with_header(&m, |h| {
            h["num_joints"] = 17.into();
            h["skeleton"] = "coco-17".into();
        });
        match from_bytes(&b) {
            Err(ModelFileError::Skeleton { found_joints: 17, expected_joints: 10, found_id, .. }) => {
                assert_eq!(found_id, "coco-17")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn non_finite_values_and_bad_dimensions_are_named() {
        let mut m = small_model();
        m.models[1].b[5] = f64::NAN;
        assert!(matches!(to_bytes(&m, Precision::F32), Err(ModelFileError::Invalid(_))));
        // a NaN written by another tool is caught on load (CRC valid)
        let good = small_model();
        let mut b = to_bytes(&good, Precision::F64).unwrap();
        let hlen = u32_at(&b, 12) as usize;
        let at = 16 + hlen + 8 * 3; // third reference value
        b[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let n = b.len();
        let crc = crc32fast::hash(&b[..n - 4]);
        b[n - 4..].copy_from_slice(&crc.to_le_bytes());
        assert!(matches!(from_bytes(&b), Err(ModelFileError::Invalid(_))));
        let b = with_header(&good, |h| h["horizon"] = 3.into());
        assert!(matches!(from_bytes(&b), Err(ModelFileError::Dimensions { .. })));
    }

    #[test]
    fn save_and_load_through_a_file() {
        let dir = std::env::temp_dir().join(format!("forewarn-model-file-{}", std::process::id()));
        let p = dir.join("m.fwm");
        save(&p, &small_model()).unwrap();
        let m = load(&p).unwrap();
        assert_eq!(m.models.len(), small_model().models.len());
        match load(&dir.join("missing.fwm")) {
            Err(ModelFileError::Io { path, .. }) => assert!(path.ends_with("missing.fwm")),
            other => panic!("{other:?}"),
        }
        let _ = std::fs::remove_dir_all(dir);
    }
}
