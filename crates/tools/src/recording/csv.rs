//! The forewarn CSV layout: the project's own plain-text recording format, read by `replay`,
//! `fit`, `eval` and `inspect-recording` and written by `forewarn synth`.
//!
//! Input → output: a CSV file ↔ a [`Recording`]. Called through [`crate::recording::load`] and
//! [`write`](fn@write). Cost: one pass over the file; memory ≈ 2 × the frames held.
//!
//! # Layout
//! ```text
//! # forewarn-csv 1
//! # rate_hz = 60
//! # subject = synth-p0
//! # task = screwing
//! # synthetic = true
//! # cycle_starts = 0 812 1650
//! t,person,hip_x,hip_y,hip_z,spine_x,spine_y,spine_z,...,r_hand_x,r_hand_y,r_hand_z
//! 0.000000,p0,0.001234,-0.300120,1.000456,...
//! ```
//! * Lines starting with `#` are comments. Before the header row, comments of the form
//!   `# key = value` carry metadata: `rate_hz` (frames per second), `subject`, `task`,
//!   `synthetic` (`true`/`false`), `cycle_starts` (frame indices, space- or comma-separated).
//!   Unknown keys are ignored, so newer writers stay readable.
//! * The header row names the columns: `t` (seconds), optionally `person` (a name without
//!   commas), and `<joint>_x`, `<joint>_y`, `<joint>_z` for the ten joints of
//!   [`crate::skeleton::JOINT_NAMES`] (`hip spine neck head l_shoulder l_elbow l_hand r_shoulder
//!   r_elbow r_hand`). Columns may come in any order; the writer uses skeleton order. Extra
//!   columns are ignored.
//! * Coordinates are metres in the cell frame (z up, right-handed).
//! * One row per person per frame; several people share a frame through the `person` column.
//!   A row's frame index is `round((t − t_first) · rate_hz)`; without `rate_hz` the rate is
//!   taken from the median time step of the first person. Frames a person has no row for are
//!   gaps (all joints invalid).
//! * A joint whose three fields are empty is missing in that frame: its valid bit is cleared
//!   and its coordinates are NaN. One or two empty fields of a joint is an error.
//!
//! # Errors
//! Every malformed line gives [`RecordingError::Parse`] with the file, the line and what was
//! expected there; nothing panics.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use super::text::{latin1, numbered_lines, parse_f64};
use super::{Recording, RecordingError, Track, check_rate};
use crate::skeleton::{JOINT_NAMES, NUM_JOINTS, Pose};

/// The first comment line the writer emits (format marker and version).
pub const MAGIC: &str = "# forewarn-csv 1";

/// Read a forewarn CSV file.
///
/// # Errors
/// I/O errors, and [`RecordingError::Parse`] / [`RecordingError::Invalid`] for malformed content.
pub fn read(path: &Path) -> Result<Recording, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    parse(&bytes, path)
}

/// One parsed data row.
struct Row {
    line: usize,
    t: f64,
    person: usize,
    pose: Pose,
    valid: u32,
}

/// Parse forewarn CSV from bytes; `path` is used for error messages and [`Recording::source`].
pub fn parse(bytes: &[u8], path: &Path) -> Result<Recording, RecordingError> {
    let text = latin1(bytes);
    let mut rate: Option<f64> = None;
    let mut subject = None;
    let mut task = None;
    let mut synthetic = false;
    let mut cycle_starts: Option<(usize, Vec<usize>)> = None;
    // column index of t, person, and each joint axis
    let mut header: Option<Header> = None;
    let mut names: Vec<String> = Vec::new();
    let mut name_idx: HashMap<String, usize> = HashMap::new();
    let mut rows: Vec<Row> = Vec::new();

    for (ln, raw) in numbered_lines(&text) {
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(c) = line.strip_prefix('#') {
            if header.is_none()
                && let Some((k, v)) = c.split_once('=')
            {
                let (k, v) = (k.trim(), v.trim());
                match k {
                    "rate_hz" => {
                        let r = parse_f64(path, ln, "rate_hz", v)?;
                        rate = Some(
                            check_rate(path, r)
                                .map_err(|_| RecordingError::parse(path, ln, "a frame rate in (0, 100000] Hz", v))?,
                        );
                    }
                    "subject" => subject = Some(v.to_string()).filter(|s| !s.is_empty()),
                    "task" => task = Some(v.to_string()).filter(|s| !s.is_empty()),
                    "synthetic" => {
                        synthetic = match v.to_ascii_lowercase().as_str() {
                            "true" | "1" | "yes" => true,
                            "false" | "0" | "no" => false,
                            _ => {
                                return Err(RecordingError::parse(path, ln, "`true` or `false` for synthetic", v));
                            }
                        }
                    }
                    "cycle_starts" => {
                        let mut cs = Vec::new();
                        for tok in v.split([' ', ',', '\t']).filter(|s| !s.is_empty()) {
                            let f = tok.parse::<usize>().map_err(|_| {
                                RecordingError::parse(path, ln, "frame indices (non-negative integers) for cycle_starts", tok)
                            })?;
                            if cs.last().is_some_and(|&l| f <= l) {
                                return Err(RecordingError::parse(path, ln, "increasing frame indices for cycle_starts", tok));
                            }
                            cs.push(f);
                        }
                        cycle_starts = Some((ln, cs));
                    }
                    _ => tracing::debug!(key = k, line = ln, "ignoring unknown CSV header key"),
                }
            }
            continue;
        }
        let Some((ncols, tcol, pcol, jcols)) = header else {
            header = Some(parse_header(path, ln, line)?);
            continue;
        };
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != ncols {
            return Err(RecordingError::parse(
                path,
                ln,
                format!("{ncols} comma-separated fields as in the header row"),
                format!("{} fields", fields.len()),
            ));
        }
        let t = parse_f64(path, ln, "t (seconds)", fields[tcol])?;
        let pname = match pcol {
            Some(c) => fields[c].trim(),
            None => "",
        };
        let person = match name_idx.get(pname) {
            Some(&i) => i,
            None => {
                if pname.is_empty() && pcol.is_some() {
                    return Err(RecordingError::parse(path, ln, "a person name", ""));
                }
                names.push(pname.to_string());
                name_idx.insert(pname.to_string(), names.len() - 1);
                names.len() - 1
            }
        };
        let mut pose = [[f64::NAN; 3]; NUM_JOINTS];
        let mut valid = 0u32;
        for j in 0..NUM_JOINTS {
            let f = [fields[jcols[j][0]].trim(), fields[jcols[j][1]].trim(), fields[jcols[j][2]].trim()];
            let empty = f.iter().filter(|s| s.is_empty()).count();
            if empty == 3 {
                continue;
            }
            if empty != 0 {
                return Err(RecordingError::parse(
                    path,
                    ln,
                    format!("all three of {}_x,y,z or none of them", JOINT_NAMES[j]),
                    format!("{},{},{}", f[0], f[1], f[2]),
                ));
            }
            for v in 0..3 {
                let what = format!("{}_{}", JOINT_NAMES[j], ["x", "y", "z"][v]);
                pose[j][v] = parse_f64(path, ln, &what, f[v])?;
            }
            valid |= 1 << j;
        }
        rows.push(Row { line: ln, t, person, pose, valid });
    }

    if header.is_none() {
        return Err(RecordingError::parse(path, 0, "a header row `t,person,hip_x,hip_y,hip_z,…`", "end of file"));
    }
    if rows.is_empty() {
        return Err(RecordingError::invalid(path, "no data rows after the header row"));
    }
    let rate = match rate {
        Some(r) => r,
        None => infer_rate(path, &rows)?,
    };
    let t0 = rows.iter().map(|r| r.t).fold(f64::INFINITY, f64::min);
    let max_frames = (rows.len().saturating_mul(100)).saturating_add(10_000).min(50_000_000);
    let mut tracks: Vec<Track> =
        names.iter().enumerate().map(|(i, n)| Track::new(if n.is_empty() { format!("person{i}") } else { n.clone() })).collect();
    let mut seen_line: Vec<Vec<usize>> = vec![Vec::new(); tracks.len()];
    let mut n_frames = 0usize;
    for r in &rows {
        let x = (r.t - t0) * rate;
        let f = x.round();
        if !(f.is_finite() && f >= 0.0 && f < max_frames as f64) {
            return Err(RecordingError::parse(
                path,
                r.line,
                format!("t within {max_frames} frames of the first row at {rate} Hz"),
                format!("{}", r.t),
            ));
        }
        if (x - f).abs() > 0.25 {
            return Err(RecordingError::parse(
                path,
                r.line,
                format!("t on the {rate} Hz frame grid (multiple of 1/rate_hz from {t0})"),
                format!("{}", r.t),
            ));
        }
        n_frames = n_frames.max(f as usize + 1);
    }
    if tracks.len().saturating_mul(n_frames) > 50_000_000 {
        return Err(RecordingError::invalid(
            path,
            format!("{} people × {n_frames} frames is more than this reader holds (50 million person-frames)", tracks.len()),
        ));
    }
    for (tr, seen) in tracks.iter_mut().zip(seen_line.iter_mut()) {
        tr.frames = vec![[[f64::NAN; 3]; NUM_JOINTS]; n_frames];
        tr.valid = vec![0; n_frames];
        *seen = vec![0; n_frames];
    }
    for r in &rows {
        let f = ((r.t - t0) * rate).round() as usize;
        let prev = seen_line[r.person][f];
        if prev != 0 {
            return Err(RecordingError::parse(
                path,
                r.line,
                format!("one row per person and frame (line {prev} has the same person and frame {f})"),
                format!("t = {}", r.t),
            ));
        }
        seen_line[r.person][f] = r.line;
        tracks[r.person].frames[f] = r.pose;
        tracks[r.person].valid[f] = r.valid;
    }
    let cycle_starts = match cycle_starts {
        Some((ln, cs)) => {
            if let Some(&bad) = cs.iter().find(|&&c| c >= n_frames) {
                return Err(RecordingError::parse(
                    path,
                    ln,
                    format!("cycle_starts below the frame count {n_frames}"),
                    bad.to_string(),
                ));
            }
            Some(cs)
        }
        None => None,
    };
    Ok(Recording { source: path.to_path_buf(), rate_hz: rate, subject, task, synthetic, cycle_starts, people: tracks })
}

/// Column count, `t` column, `person` column, joint-axis columns.
type Header = (usize, usize, Option<usize>, [[usize; 3]; NUM_JOINTS]);

fn parse_header(path: &Path, ln: usize, line: &str) -> Result<Header, RecordingError> {
    let cols: Vec<&str> = line.split(',').map(|s| s.trim()).collect();
    let find = |name: &str| cols.iter().position(|c| c.eq_ignore_ascii_case(name));
    let expected = "a header row `t,person,hip_x,hip_y,hip_z,…` naming t and the 30 joint columns";
    let Some(t) = find("t") else {
        return Err(RecordingError::parse(path, ln, format!("{expected} (no `t` column)"), line));
    };
    let p = find("person");
    let mut j = [[0usize; 3]; NUM_JOINTS];
    for (ji, name) in JOINT_NAMES.iter().enumerate() {
        for (v, ax) in ["x", "y", "z"].iter().enumerate() {
            let col = format!("{name}_{ax}");
            match find(&col) {
                Some(c) => j[ji][v] = c,
                None => {
                    return Err(RecordingError::parse(path, ln, format!("{expected} (no `{col}` column)"), line));
                }
            }
        }
    }
    Ok((cols.len(), t, p, j))
}

fn infer_rate(path: &Path, rows: &[Row]) -> Result<f64, RecordingError> {
    let mut ts: Vec<f64> = rows.iter().filter(|r| r.person == 0).map(|r| r.t).collect();
    ts.sort_by(f64::total_cmp);
    let mut dt: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    match crate::skeleton::median(&mut dt) {
        Some(d) if d > 0.0 && (1.0 / d).is_finite() => {
            let r = 1.0 / d;
            tracing::warn!(path = %path.display(), rate_hz = r, "no `# rate_hz` header; rate taken from the time column");
            check_rate(path, r)
        }
        _ => Err(RecordingError::invalid(
            path,
            "no `# rate_hz = …` header and fewer than two distinct time stamps to infer it from",
        )),
    }
}

/// Write `rec` as forewarn CSV (see the module doc for the layout).
///
/// # Errors
/// I/O errors; [`RecordingError::Invalid`] for a person name with a comma or line break, or a
/// non-positive rate.
pub fn write(path: &Path, rec: &Recording) -> Result<(), RecordingError> {
    let f = std::fs::File::create(path).map_err(|e| RecordingError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    write_to(&mut w, rec, path)?;
    w.flush().map_err(|e| RecordingError::io(path, e))
}

/// Write `rec` as forewarn CSV to any writer; `path` only names errors.
pub fn write_to<W: Write>(w: &mut W, rec: &Recording, path: &Path) -> Result<(), RecordingError> {
    check_rate(path, rec.rate_hz)?;
    let bad_text = |s: &str| s.contains([',', '\n', '\r']);
    for t in &rec.people {
        if bad_text(&t.name) || t.name.trim().is_empty() || t.name.trim() != t.name {
            return Err(RecordingError::invalid(
                path,
                format!("person name {:?} must be non-empty, untrimmed-free and without commas or line breaks", t.name),
            ));
        }
        if t.valid.len() != t.frames.len() {
            return Err(RecordingError::invalid(path, format!("track {}: valid and frames differ in length", t.name)));
        }
    }
    let io = |e| RecordingError::io(path, e);
    let one_line = |s: &str| s.replace(['\n', '\r'], " ");
    writeln!(w, "{MAGIC}").map_err(io)?;
    writeln!(w, "# rate_hz = {}", rec.rate_hz).map_err(io)?;
    if let Some(s) = &rec.subject {
        writeln!(w, "# subject = {}", one_line(s)).map_err(io)?;
    }
    if let Some(s) = &rec.task {
        writeln!(w, "# task = {}", one_line(s)).map_err(io)?;
    }
    writeln!(w, "# synthetic = {}", rec.synthetic).map_err(io)?;
    if let Some(cs) = &rec.cycle_starts {
        let s: Vec<String> = cs.iter().map(|c| c.to_string()).collect();
        writeln!(w, "# cycle_starts = {}", s.join(" ")).map_err(io)?;
    }
    let mut hdr = String::from("t,person");
    for n in JOINT_NAMES {
        hdr.push_str(&format!(",{n}_x,{n}_y,{n}_z"));
    }
    writeln!(w, "{hdr}").map_err(io)?;
    let n = rec.frames();
    let mut line = String::with_capacity(400);
    for f in 0..n {
        for t in &rec.people {
            if f >= t.frames.len() {
                continue;
            }
            line.clear();
            line.push_str(&format!("{:.6},{}", f as f64 / rec.rate_hz, t.name));
            for j in 0..NUM_JOINTS {
                let p = t.frames[f][j];
                if t.valid[f] & (1 << j) != 0 && p.iter().all(|x| x.is_finite()) {
                    line.push_str(&format!(",{:.6},{:.6},{:.6}", p[0], p[1], p[2]));
                } else {
                    line.push_str(",,,");
                }
            }
            writeln!(w, "{line}").map_err(io)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::ALL_VALID;

    fn pose(k: f64) -> Pose {
        let mut p = [[0.0; 3]; NUM_JOINTS];
        for (j, q) in p.iter_mut().enumerate() {
            *q = [0.01 * j as f64 + k, -0.3 + 0.001 * k, 1.0 + 0.05 * j as f64];
        }
        p
    }

    fn rec() -> Recording {
        let mut a = Track::new("alice");
        let mut b = Track::new("bob");
        for i in 0..5 {
            a.frames.push(pose(i as f64 * 0.01));
            a.valid.push(ALL_VALID);
            b.frames.push(pose(1.0 + i as f64 * 0.02));
            b.valid.push(if i == 2 { ALL_VALID & !(1 << 9) } else { ALL_VALID });
        }
        b.frames[2][9] = [f64::NAN; 3];
        Recording {
            source: "x.csv".into(),
            rate_hz: 30.0,
            subject: Some("s1".into()),
            task: Some("screwing".into()),
            synthetic: true,
            cycle_starts: Some(vec![0, 3]),
            people: vec![a, b],
        }
    }

    #[test]
    fn write_then_parse_gives_the_same_recording_within_a_micrometre() {
        let r = rec();
        let mut buf = Vec::new();
        write_to(&mut buf, &r, Path::new("x.csv")).unwrap();
        let back = parse(&buf, Path::new("x.csv")).unwrap();
        assert_eq!(back.rate_hz, 30.0);
        assert_eq!(back.subject, r.subject);
        assert_eq!(back.task, r.task);
        assert!(back.synthetic);
        assert_eq!(back.cycle_starts, Some(vec![0, 3]));
        assert_eq!(back.people.len(), 2);
        for (x, y) in r.people.iter().zip(&back.people) {
            assert_eq!(x.name, y.name);
            assert_eq!(x.valid, y.valid);
            for (p, q) in x.frames.iter().zip(&y.frames) {
                for j in 0..NUM_JOINTS {
                    for v in 0..3 {
                        if p[j][v].is_nan() {
                            assert!(q[j][v].is_nan());
                        } else {
                            assert!((p[j][v] - q[j][v]).abs() <= 5e-7);
                        }
                    }
                }
            }
        }
    }

    fn header() -> String {
        let mut h = String::from("t,person");
        for n in JOINT_NAMES {
            h.push_str(&format!(",{n}_x,{n}_y,{n}_z"));
        }
        h
    }

    fn row(t: &str) -> String {
        let mut s = format!("{t},p");
        for _ in 0..30 {
            s.push_str(",0.5");
        }
        s
    }

    #[test]
    fn a_bad_number_names_the_line_and_the_column() {
        let mut txt = format!("# rate_hz = 10\n{}\n{}\n", header(), row("0"));
        txt.push_str(&row("0.1").replacen("0.5", "abc", 4));
        let e = parse(txt.as_bytes(), Path::new("bad.csv")).unwrap_err().to_string();
        assert!(e.contains("bad.csv:4"), "{e}");
        assert!(e.contains("hip_x"), "{e}");
        assert!(e.contains("abc"), "{e}");
    }

    #[test]
    fn a_missing_joint_column_is_named() {
        let txt = format!("# rate_hz = 10\n{}\n", header().replace(",head_y", ",head_q"));
        let e = parse(txt.as_bytes(), Path::new("h.csv")).unwrap_err().to_string();
        assert!(e.contains("h.csv:2") && e.contains("head_y"), "{e}");
    }

    #[test]
    fn partly_empty_joint_and_off_grid_time_are_errors() {
        let r = row("0").replacen(",0.5", ",", 1);
        let txt = format!("# rate_hz = 10\n{}\n{r}\n", header());
        let e = parse(txt.as_bytes(), Path::new("p.csv")).unwrap_err().to_string();
        assert!(e.contains("p.csv:3") && e.contains("hip_x,y,z"), "{e}");
        let txt = format!("# rate_hz = 10\n{}\n{}\n{}\n", header(), row("0"), row("0.05"));
        let e = parse(txt.as_bytes(), Path::new("g.csv")).unwrap_err().to_string();
        assert!(e.contains("g.csv:4") && e.contains("frame grid"), "{e}");
    }

    #[test]
    fn rate_is_inferred_from_time_column_and_gaps_are_invalid_frames() {
        let txt = format!("{}\n{}\n{}\n{}\n{}\n", header(), row("1.0"), row("1.5"), row("2.0"), row("3.0"));
        let r = parse(txt.as_bytes(), Path::new("i.csv")).unwrap();
        assert!((r.rate_hz - 2.0).abs() < 1e-9, "{}", r.rate_hz);
        assert_eq!(r.people[0].valid.len(), 5);
        assert_eq!(r.people[0].valid[3], 0);
        let txt = format!("# rate_hz = 2\n{}\n{}\n{}\n{}\n", header(), row("1.0"), row("1.5"), row("2.5"));
        let r = parse(txt.as_bytes(), Path::new("i.csv")).unwrap();
        assert_eq!(r.people[0].valid, vec![ALL_VALID, ALL_VALID, 0, ALL_VALID]);
        assert!(r.people[0].frames[2][0][0].is_nan());
    }

    #[test]
    fn duplicate_rows_and_huge_times_are_errors() {
        let txt = format!("# rate_hz = 10\n{}\n{}\n{}\n", header(), row("0"), row("0"));
        let e = parse(txt.as_bytes(), Path::new("d.csv")).unwrap_err().to_string();
        assert!(e.contains("d.csv:4") && e.contains("line 3"), "{e}");
        let txt = format!("# rate_hz = 10\n{}\n{}\n{}\n", header(), row("0"), row("1e300"));
        let e = parse(txt.as_bytes(), Path::new("d.csv")).unwrap_err().to_string();
        assert!(e.contains("d.csv:4"), "{e}");
    }
}
