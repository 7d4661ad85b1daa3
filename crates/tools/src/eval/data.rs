//! Cycles for evaluation: naming, grouping by person and task, the reference / held-out split,
//! resampling and placement in the cell.
//!
//! Input → output: recordings (or raw pose sequences) → [`Cycle`]s grouped into
//! [`Group`]s (one person, one task) → [`Fold`]s (which cycles build the reference, which are
//! predicted). Called by [`crate::eval::run_folds`] and the `eval` command. Costs O(frames); allocates.
//!
//! * **Files** ([`load_cycles`], [`recording_files`]): recordings named as files or folders (searched
//!   recursively, sorted, for `.amc`, `.bvh` and `.csv`), as `forewarn eval` and `forewarn cell`
//!   read them.
//! * **Names**: HDM05 file names carry subject and task, `HDM_<subject>_<task>_<nnn>_<rate>.amc`
//!   ([`parse_hdm05_name`]); otherwise the recording's `subject`/`task` (a CSV header carries
//!   them), else the track name and the file stem.
//! * **Splits** ([`Split`]): `leave-one-out` (default; every cycle of a group is predicted once
//!   from a reference built of the group's other cycles — the seed's per-person reference, with
//!   the most held-out cycles a small data set allows), `first-half` (reference = the first
//!   ⌈n/2⌉ cycles in name order, the rest predicted; the seed's session-1 / session-2 split), and
//!   `segments` (a recording with several cycles: the first half of them as reference).
//! * **Placement** ([`place_in_cell`]): a clip is rotated about z and shifted so that at its first
//!   frame the hip is over the cell's standing point (0, −0.30) and the person faces +y (right
//!   shoulder towards +x). The seed's angles are direction cosines in the world frame, so clips
//!   recorded facing different ways must be brought to one heading before they can be averaged;
//!   a real cell fixes that heading by its bench.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use crate::skeleton::{Joint, NUM_JOINTS, Pose};

/// One cycle of one person's task, ready for evaluation.
#[derive(Debug, Clone)]
pub struct Cycle {
    /// Person (subject code).
    pub person: String,
    /// Task / motion class.
    pub task: String,
    /// Name of the cycle (file stem and, for multi-cycle recordings, the cycle number).
    pub name: String,
    /// Frames per second of `frames`.
    pub rate_hz: f64,
    /// Joint positions, m, cell frame.
    pub frames: Vec<Pose>,
}

/// Fields of an HDM05 clip name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hdm05Name {
    /// Subject code, e.g. `bd`.
    pub subject: String,
    /// Motion class, e.g. `grabHighR`.
    pub task: String,
    /// Clip number.
    pub number: u32,
    /// Frame rate in the name, Hz.
    pub rate_hz: u32,
}

/// Parses `HDM_<subject>_<task>_<nnn>_<rate>[.amc]` (directory part and extension ignored).
pub fn parse_hdm05_name(file: &str) -> Option<Hdm05Name> {
    let base = file.rsplit(['/', '\\']).next().unwrap_or(file);
    let stem = base.split('.').next().unwrap_or(base);
    let parts: Vec<&str> = stem.split('_').collect();
    if parts.len() != 5 || parts[0] != "HDM" || parts[1].is_empty() || parts[2].is_empty() {
        return None;
    }
    Some(Hdm05Name {
        subject: parts[1].to_string(),
        task: parts[2].to_string(),
        number: parts[3].parse().ok()?,
        rate_hz: parts[4].parse().ok()?,
    })
}

/// Cycles of one person doing one task, in name order.
#[derive(Debug, Clone)]
pub struct Group {
    /// Person.
    pub person: String,
    /// Task.
    pub task: String,
    /// Indices into the cycle list given to [`group_cycles`].
    pub cycles: Vec<usize>,
}

/// Groups cycles by (person, task); groups and their members are sorted by name.
pub fn group_cycles(cycles: &[Cycle]) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    for (i, c) in cycles.iter().enumerate() {
        match groups.iter_mut().find(|g| g.person == c.person && g.task == c.task) {
            Some(g) => g.cycles.push(i),
            None => groups.push(Group { person: c.person.clone(), task: c.task.clone(), cycles: vec![i] }),
        }
    }
    for g in &mut groups {
        g.cycles.sort_by(|&a, &b| cycles[a].name.cmp(&cycles[b].name));
    }
    groups.sort_by(|a, b| (&a.person, &a.task).cmp(&(&b.person, &b.task)));
    groups
}

/// How a group's cycles are split into reference and held-out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// Each cycle predicted once from a reference of all the group's other cycles.
    LeaveOneOut,
    /// Reference = first ⌈n/2⌉ cycles in name order; the rest predicted.
    FirstHalf,
    /// Each person's cycles of a task predicted from a reference of the *other* people's
    /// cycles of that task (held-out people: the sidecar's situation with a new worker).
    LeavePersonOut,
}

impl Split {
    /// Stable name (JSON, tables).
    pub fn name(self) -> &'static str {
        match self {
            Split::LeaveOneOut => "leave-one-out",
            Split::FirstHalf => "first-half",
            Split::LeavePersonOut => "leave-person-out",
        }
    }
}

/// One reference build and the cycles it predicts (indices into the cycle list).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fold {
    /// Cycles averaged into the reference.
    pub reference: Vec<usize>,
    /// Cycles predicted.
    pub held_out: Vec<usize>,
}

/// Folds of one group. A group with fewer than two cycles has none (nothing to hold out).
pub fn folds(group: &Group, split: Split) -> Vec<Fold> {
    let c = &group.cycles;
    if c.len() < 2 {
        return Vec::new();
    }
    match split {
        Split::LeaveOneOut => (0..c.len())
            .map(|i| Fold {
                reference: c.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &x)| x).collect(),
                held_out: vec![c[i]],
            })
            .collect(),
        Split::FirstHalf => {
            let r = c.len().div_ceil(2);
            vec![Fold { reference: c[..r].to_vec(), held_out: c[r..].to_vec() }]
        }
        // needs the other people's groups: see [`split_folds`]
        Split::LeavePersonOut => Vec::new(),
    }
}

/// Every fold of `split` over all cycles: per (person, task) group for the within-person
/// splits; per task and person for [`Split::LeavePersonOut`] (reference = every other person's
/// cycles of the task; a task done by one person only gives no fold).
pub fn split_folds(cycles: &[Cycle], split: Split) -> Vec<Fold> {
    let groups = group_cycles(cycles);
    match split {
        Split::LeavePersonOut => groups
            .iter()
            .filter_map(|g| {
                let reference: Vec<usize> = groups
                    .iter()
                    .filter(|o| o.task == g.task && o.person != g.person)
                    .flat_map(|o| o.cycles.iter().copied())
                    .collect();
                (!reference.is_empty()).then(|| Fold { reference, held_out: g.cycles.clone() })
            })
            .collect(),
        _ => groups.iter().flat_map(|g| folds(g, split)).collect(),
    }
}

/// Linear resampling of a pose sequence from `from_hz` to `to_hz` (same start time; the last
/// output frame is at or before the last input frame). Equal rates return a copy.
pub fn resample(frames: &[Pose], from_hz: f64, to_hz: f64) -> Vec<Pose> {
    if frames.len() < 2 || (from_hz - to_hz).abs() < 1e-9 || !(to_hz > 0.0) || !(from_hz > 0.0) {
        return frames.to_vec();
    }
    let duration = (frames.len() - 1) as f64 / from_hz;
    let n = (duration * to_hz + 1e-9).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let s = i as f64 / to_hz * from_hz;
        let lo = (s.floor() as usize).min(frames.len() - 1);
        let hi = (lo + 1).min(frames.len() - 1);
        let w = s - lo as f64;
        let mut p = [[0.0; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                p[j][v] = frames[lo][j][v] + w * (frames[hi][j][v] - frames[lo][j][v]);
            }
        }
        out.push(p);
    }
    out
}

/// Where the hip stands in the cell (x, y), m: the near edge of the bench (shared cell layout).
pub const STANDING_XY: [f64; 2] = [0.0, -0.30];

/// Rigid placement (rotation about z, then translation in x/y) that puts the hip of `first`
/// over [`STANDING_XY`] facing +y. Returns (cos θ, sin θ, tx, ty) with
/// `x' = c·x − s·y + tx`, `y' = s·x + c·y + ty`. Heights are kept.
pub fn placement(first: &Pose) -> [f64; 4] {
    let rs = first[Joint::RShoulder as usize];
    let ls = first[Joint::LShoulder as usize];
    let (dx, dy) = (rs[0] - ls[0], rs[1] - ls[1]);
    let n = (dx * dx + dy * dy).sqrt();
    // rotate the left→right shoulder direction onto +x (then the person faces +y)
    let (c, s) = if n > 1e-6 && n.is_finite() { (dx / n, -dy / n) } else { (1.0, 0.0) };
    let h = first[Joint::Hip as usize];
    let hx = c * h[0] - s * h[1];
    let hy = s * h[0] + c * h[1];
    [c, s, STANDING_XY[0] - hx, STANDING_XY[1] - hy]
}

/// Applies a [`placement`] to every frame.
pub fn apply_placement(frames: &mut [Pose], t: [f64; 4]) {
    let [c, s, tx, ty] = t;
    for f in frames {
        for p in f.iter_mut() {
            let (x, y) = (p[0], p[1]);
            p[0] = c * x - s * y + tx;
            p[1] = s * x + c * y + ty;
        }
    }
}

/// Places a clip in the cell (see module doc) in place.
pub fn place_in_cell(frames: &mut [Pose]) {
    if let Some(first) = frames.first().copied() {
        apply_placement(frames, placement(&first));
    }
}

/// The recordings `paths` name: a file as given, a folder searched recursively (entries sorted)
/// for `.amc`, `.bvh` and `.csv` files.
///
/// # Errors
/// A path that does not exist; a folder, or an entry of one, that cannot be read (never skipped).
pub fn recording_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    fn walk(p: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
        if p.is_dir() {
            let mut entries = Vec::new();
            for e in std::fs::read_dir(p).with_context(|| format!("reading folder {}", p.display()))? {
                entries.push(e.with_context(|| format!("reading an entry of folder {}", p.display()))?.path());
            }
            entries.sort();
            for e in entries {
                if e.is_dir() {
                    walk(&e, out)?;
                } else if matches!(e.extension().and_then(|x| x.to_str()), Some("amc" | "bvh" | "csv")) {
                    out.push(e);
                }
            }
            Ok(())
        } else if p.exists() {
            out.push(p.to_path_buf());
            Ok(())
        } else {
            anyhow::bail!("recording {} does not exist", p.display())
        }
    }
    let mut files = Vec::new();
    for p in paths {
        walk(p, &mut files)?;
    }
    Ok(files)
}

/// Loads the recordings `paths` name ([`recording_files`]) into cycles at `rate_hz`
/// ([`cycles_from_recording`]); `asf` is the skeleton for AMC clips (else found beside them).
///
/// # Errors
/// No recording found, a file that does not load (named), or bad cycle starts.
pub fn load_cycles(paths: &[PathBuf], asf: Option<&Path>, rate_hz: f64) -> anyhow::Result<Vec<Cycle>> {
    let files = recording_files(paths)?;
    anyhow::ensure!(!files.is_empty(), "no recordings (.amc, .bvh, .csv) found in {:?}", paths);
    let opts = crate::recording::LoadOptions { asf: asf.map(Path::to_path_buf), ..Default::default() };
    let mut cycles = Vec::new();
    for f in &files {
        let rec = crate::recording::load(f, &opts).with_context(|| format!("loading {}", f.display()))?;
        cycles.extend(cycles_from_recording(&rec, rate_hz).map_err(anyhow::Error::msg)?);
    }
    Ok(cycles)
}

/// Turns loaded recordings into cycles: one cycle per track (the HDM05 case: one clip = one
/// cycle), or one per segment when the recording carries `cycle_starts` — cycle i runs from
/// start i to start i + 1 and the last one from the last start to the end of the track (the
/// same rule as `forewarn fit`, [`crate::fit::reference::cycles_from_starts`]). Names, person
/// and task follow the module doc. Every cycle is resampled to `rate_hz` and placed in the cell.
///
/// # Errors
/// Cycle starts that do not increase or lie beyond a track's frames, naming the file and track.
pub fn cycles_from_recording(rec: &crate::recording::Recording, rate_hz: f64) -> Result<Vec<Cycle>, String> {
    let file = rec.source.to_string_lossy().to_string();
    let stem = rec.source.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| file.clone());
    let hdm = parse_hdm05_name(&file);
    let mut out = Vec::new();
    for track in &rec.people {
        let person =
            rec.subject.clone().or_else(|| hdm.as_ref().map(|h| h.subject.clone())).unwrap_or_else(|| track.name.clone());
        let person = if rec.people.len() > 1 { format!("{person}/{}", track.name) } else { person };
        let task = rec.task.clone().or_else(|| hdm.as_ref().map(|h| h.task.clone())).unwrap_or_else(|| stem.clone());
        let bounds: Vec<std::ops::Range<usize>> = match &rec.cycle_starts {
            Some(starts) if !starts.is_empty() => crate::fit::reference::cycles_from_starts(starts, track.frames.len())
                .map_err(|e| format!("{file}, track {}: {e}", track.name))?,
            _ => std::iter::once(0..track.frames.len()).collect(),
        };
        let several = bounds.len() > 1;
        for (ci, r) in bounds.into_iter().enumerate() {
            let mut frames = resample(&track.frames[r], rec.rate_hz, rate_hz);
            place_in_cell(&mut frames);
            let name = if several { format!("{stem}#{ci:03}") } else { stem.clone() };
            out.push(Cycle { person: person.clone(), task: task.clone(), name, rate_hz, frames });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{Recording, Track};

    fn recording(frames: usize, starts: Option<Vec<usize>>) -> Recording {
        let pose = |i: usize| -> Pose {
            let mut p = [[0.0; 3]; NUM_JOINTS];
            for (j, q) in p.iter_mut().enumerate() {
                *q = [0.1 * j as f64, 0.01 * i as f64, 1.0 + 0.05 * j as f64];
            }
            p[Joint::LShoulder as usize] = [-0.2, 0.0, 1.45];
            p[Joint::RShoulder as usize] = [0.2, 0.0, 1.45];
            p
        };
        Recording {
            source: "task.csv".into(),
            rate_hz: 30.0,
            subject: Some("p1".into()),
            task: Some("screw".into()),
            synthetic: true,
            cycle_starts: starts,
            people: vec![Track { name: "person0".into(), frames: (0..frames).map(pose).collect(), valid: vec![0x3ff; frames] }],
        }
    }

    #[test]
    fn every_recorded_cycle_is_kept_including_the_last() {
        let c = cycles_from_recording(&recording(30, Some(vec![0, 10, 25])), 30.0).unwrap();
        assert_eq!(c.iter().map(|c| c.frames.len()).collect::<Vec<_>>(), vec![10, 15, 5]);
        assert_eq!(c[2].name, "task#002");
        assert!(c.iter().all(|c| c.person == "p1" && c.task == "screw"));
        // frames before the first start are not a cycle
        let c = cycles_from_recording(&recording(30, Some(vec![4, 16])), 30.0).unwrap();
        assert_eq!(c.iter().map(|c| c.frames.len()).collect::<Vec<_>>(), vec![12, 14]);
        // no starts: the whole track is one cycle
        let c = cycles_from_recording(&recording(30, None), 30.0).unwrap();
        assert_eq!((c.len(), c[0].frames.len(), c[0].name.as_str()), (1, 30, "task"));
    }

    #[test]
    fn bad_cycle_starts_are_named() {
        let e = cycles_from_recording(&recording(30, Some(vec![0, 12, 12])), 30.0).unwrap_err();
        assert!(e.contains("task.csv") && e.contains("person0") && e.contains("increase"), "{e}");
        let e = cycles_from_recording(&recording(30, Some(vec![0, 40])), 30.0).unwrap_err();
        assert!(e.contains("beyond"), "{e}");
    }
}
