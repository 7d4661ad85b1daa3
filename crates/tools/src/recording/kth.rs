//! KTH human–human handover data (Khanna et al., RO-MAN 2023): a folder of per-segment
//! OptiTrack CSVs, `{giver,taker}_{SEG}_pose_saved.csv`, each with the header
//! `x,y,z,q0,q1,q2,q3` and one row per frame (no time column, 120 Hz).
//!
//! Input → output: the folder → one [`Recording`] with two [`Track`]s, `giver` and `taker`
//! (a person whose files are all absent is left out; a person with some of them is an error).
//! Called by [`crate::recording::load`]. Cost: one pass over 20 files.
//!
//! Positions are metres with z up already, so they are taken as they are (the cell frame is the
//! capture volume's frame; the two people face each other along x). Quaternions are ignored.
//!
//! | joint | segment file | note |
//! |---|---|---|
//! | hip | `hip` | |
//! | spine | `ab` | lower spine, like the ASF end of `lowerback` |
//! | neck | `neck` | |
//! | head | `head` | segment origin = head joint centre (≈ 0.1 m below the top of the head used for ASF/BVH) |
//! | shoulders | `LUArm` / `RUArm` | glenohumeral (`LShoulder`/`RShoulder` is the clavicle origin) |
//! | elbows | `LFArm` / `RFArm` | |
//! | wrists | `LHand` / `RHand` | |
//!
//! A row whose x, y or z is empty or `nan` leaves that joint invalid for the frame; files of
//! different lengths are padded with invalid frames.

use std::path::Path;

use super::text::{latin1, numbered_lines, parse_f64};
use super::{Recording, RecordingError, Track, check_rate};
use crate::skeleton::{NUM_JOINTS, Vec3};

/// Segment file name part per joint, in skeleton order.
pub const SEGMENTS: [&str; NUM_JOINTS] = ["hip", "ab", "neck", "head", "LUArm", "LFArm", "LHand", "RUArm", "RFArm", "RHand"];

/// The two people of a handover.
pub const PEOPLE: [&str; 2] = ["giver", "taker"];

/// Default KTH capture rate, Hz.
pub const RATE_HZ: f64 = 120.0;

/// Parse one segment CSV: one position per data row, `None` where the row has no finite x, y, z.
pub fn parse_segment(bytes: &[u8], path: &Path) -> Result<Vec<Option<Vec3>>, RecordingError> {
    let text = latin1(bytes);
    let mut out = Vec::new();
    let mut header = false;
    for (ln, line) in numbered_lines(&text) {
        let l = line.trim();
        if l.is_empty() {
            continue;
        }
        if !header {
            let cols: Vec<String> = l.split(',').take(3).map(|c| c.trim().to_ascii_lowercase()).collect();
            if cols != ["x", "y", "z"] {
                return Err(RecordingError::parse(path, ln, "the header `x,y,z,q0,q1,q2,q3`", l));
            }
            header = true;
            continue;
        }
        let f: Vec<&str> = l.split(',').map(|s| s.trim()).collect();
        if f.len() < 3 {
            return Err(RecordingError::parse(path, ln, "at least the three fields x,y,z", l));
        }
        let missing = |s: &str| s.is_empty() || s.eq_ignore_ascii_case("nan");
        if f[..3].iter().any(|s| missing(s)) {
            out.push(None);
            continue;
        }
        out.push(Some([
            parse_f64(path, ln, "x (metres)", f[0])?,
            parse_f64(path, ln, "y (metres)", f[1])?,
            parse_f64(path, ln, "z (metres)", f[2])?,
        ]));
    }
    if !header {
        return Err(RecordingError::parse(path, 0, "the header `x,y,z,q0,q1,q2,q3`", "an empty file"));
    }
    Ok(out)
}

/// Read a KTH handover folder (see the module doc).
pub fn read_folder(dir: &Path, rate: Option<f64>) -> Result<Recording, RecordingError> {
    let rate_hz = check_rate(dir, rate.unwrap_or(RATE_HZ))?;
    let mut people = Vec::new();
    for person in PEOPLE {
        let files: Vec<_> = SEGMENTS.iter().map(|s| dir.join(format!("{person}_{s}_pose_saved.csv"))).collect();
        let present = files.iter().filter(|f| f.is_file()).count();
        if present == 0 {
            continue;
        }
        if let Some(missing) = files.iter().find(|f| !f.is_file()) {
            return Err(RecordingError::invalid(
                dir,
                format!("{} is missing (needed for the {person}'s ten joints)", missing.display()),
            ));
        }
        let mut cols = Vec::with_capacity(NUM_JOINTS);
        for f in &files {
            let bytes = std::fs::read(f).map_err(|e| RecordingError::io(f, e))?;
            cols.push(parse_segment(&bytes, f)?);
        }
        let n = cols.iter().map(|c| c.len()).max().unwrap_or(0);
        let mut t = Track::new(person);
        t.frames = vec![[[f64::NAN; 3]; NUM_JOINTS]; n];
        t.valid = vec![0; n];
        for (j, c) in cols.iter().enumerate() {
            for (i, p) in c.iter().enumerate() {
                if let Some(p) = p {
                    t.frames[i][j] = *p;
                    t.valid[i] |= 1 << j;
                }
            }
        }
        people.push(t);
    }
    if people.is_empty() {
        return Err(RecordingError::invalid(
            dir,
            "no KTH segment files (`giver_hip_pose_saved.csv`, `taker_hip_pose_saved.csv`, …) in this folder",
        ));
    }
    if people.iter().all(|t| t.frames.is_empty()) {
        return Err(RecordingError::invalid(dir, "the KTH segment files hold no data rows"));
    }
    let n = people.iter().map(|t| t.frames.len()).max().unwrap_or(0);
    for t in &mut people {
        t.frames.resize(n, [[f64::NAN; 3]; NUM_JOINTS]);
        t.valid.resize(n, 0);
    }
    Ok(Recording {
        source: dir.to_path_buf(),
        rate_hz,
        subject: None,
        task: Some("handover".into()),
        synthetic: false,
        cycle_starts: None,
        people,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_rows_parse_with_gaps_and_errors_name_the_line() {
        let p = parse_segment(b"x,y,z,q0,q1,q2,q3\r\n1,2,3,0,0,0,1\r\nnan,nan,nan,0,0,0,1\r\n,,,,,,\r\n", Path::new("s.csv"))
            .unwrap();
        assert_eq!(p, vec![Some([1.0, 2.0, 3.0]), None, None]);
        let e = parse_segment(b"x,y,z\n1,2,zz\n", Path::new("s.csv")).unwrap_err().to_string();
        assert!(e.contains("s.csv:2") && e.contains("z (metres)"), "{e}");
        let e = parse_segment(b"a,b,c\n", Path::new("s.csv")).unwrap_err().to_string();
        assert!(e.contains("s.csv:1") && e.contains("x,y,z"), "{e}");
    }
}
