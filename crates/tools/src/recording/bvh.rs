//! Biovision BVH (CMU-style hierarchies, as most public mocap sets use).
//!
//! Input → output: a `.bvh` file → a [`Recording`] with one [`Track`], the ten joints in the
//! cell frame. Called by [`crate::recording::load`]. Cost: O(frames × joints) forward
//! kinematics.
//!
//! # Forward kinematics
//! Each joint's local transform is its `OFFSET` plus any position channels, then its rotation
//! channels multiplied **in the listed order** (`Zrotation Xrotation Yrotation` → `Rz·Rx·Ry`),
//! angles in degrees. `p_J = p_P + R_P·(offset + translation)`, `R_J = R_P·M_J`; an end site is
//! `p_J + R_J·offset`.
//!
//! # Joint names
//! Names are compared without case, `_`, `-`, spaces and any `prefix:` (e.g. `mixamorig:`).
//!
//! | joint | first name found |
//! |---|---|
//! | hip | Hips, Hip, Pelvis, Root |
//! | spine | Spine, Spine1, Chest, Torso, Ab, LowerBack |
//! | neck | Neck, Neck1, LowerNeck |
//! | head | the `End Site` of Head (top of the head, as the ASF reader's end of `head`), else Head |
//! | l_shoulder | LeftArm, LeftUpperArm, LUpperArm, LUArm, LeftShoulder, LShoulder |
//! | l_elbow | LeftForeArm, LeftLowerArm, LForeArm, LFArm, LeftElbow, LElbow |
//! | l_hand | LeftHand, LeftWrist, LHand, LWrist |
//!
//! and the same with Right/R. (In CMU files `LeftShoulder` is the clavicle, so `LeftArm`, the
//! glenohumeral joint, wins.) A file without one of the ten is an error naming it.
//!
//! # Units
//! BVH files do not state their unit. Unless [`crate::recording::LoadOptions::bvh_scale`] gives
//! metres per unit, the reader measures the rest pose's vertical extent H (feet to head top;
//! hips to head top when the hierarchy has no legs) and picks, among metres, centimetres,
//! millimetres, inches and Acclaim units (0.0254/0.45 m, the CMU conversions), the unit that
//! brings H closest to 1.7 m (0.75 m without legs). If even the best guess is off by more than a
//! factor 1.6, the file is rejected with a request for `--bvh-scale`.
//!
//! # Frame
//! Y up (the default; `bvh_z_up` for Z-up files) → cell z up: `(x, y, z)_cell = (X, −Z, Y)`.
//! Rate: `1 / Frame Time`, overridable.

use std::path::Path;

use super::asf::rot;
use super::text::{latin1, numbered_lines, parse_f64};
use super::{ALL_VALID, LoadOptions, Recording, RecordingError, Track, check_rate};
use crate::skeleton::{JOINT_NAMES, NUM_JOINTS, Pose, Vec3};

type Mat3 = [[f64; 3]; 3];
const I3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

fn matvec(a: &Mat3, v: &Vec3) -> Vec3 {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

/// One BVH joint.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// Name as written.
    pub name: String,
    /// Parent index (`None` = root).
    pub parent: Option<usize>,
    /// OFFSET, file units.
    pub offset: Vec3,
    /// Channels: 0..2 = X/Y/Z position, 3..5 = X/Y/Z rotation.
    pub channels: Vec<usize>,
    /// First channel's index in a motion line.
    pub first_channel: usize,
    /// Offset of its first end site, if any.
    pub end_site: Option<Vec3>,
}

/// A parsed BVH file (file units, file axes).
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints, parents first (file order).
    pub joints: Vec<BvhJoint>,
    /// Values per motion line.
    pub channels: usize,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Motion values, `frames × channels`.
    pub motion: Vec<f64>,
}

struct Tokens<'a> {
    toks: Vec<(usize, &'a str)>,
    i: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<(usize, &'a str)> {
        let t = self.toks.get(self.i).copied();
        self.i += 1;
        t
    }
    fn line(&self) -> usize {
        self.toks.get(self.i.saturating_sub(1)).map_or(0, |t| t.0)
    }
}

/// Parse BVH bytes; `path` names errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Bvh, RecordingError> {
    let text = latin1(bytes);
    let lines: Vec<(usize, &str)> = numbered_lines(&text).collect();
    let motion_at = lines.iter().position(|(_, l)| l.trim() == "MOTION");
    let hier_lines = &lines[..motion_at.unwrap_or(lines.len())];
    let mut tk = Tokens { toks: hier_lines.iter().flat_map(|&(n, l)| l.split_whitespace().map(move |t| (n, t))).collect(), i: 0 };
    let expect = |tk: &mut Tokens, what: &str| -> Result<(), RecordingError> {
        match tk.next() {
            Some((_, t)) if t == what => Ok(()),
            Some((n, t)) => Err(RecordingError::parse(path, n, format!("`{what}`"), t)),
            None => Err(RecordingError::parse(path, tk.line(), format!("`{what}`"), "end of the hierarchy")),
        }
    };
    let num = |tk: &mut Tokens, what: &str| -> Result<f64, RecordingError> {
        match tk.next() {
            Some((n, t)) => parse_f64(path, n, what, t),
            None => Err(RecordingError::parse(path, tk.line(), format!("a number for {what}"), "end of the hierarchy")),
        }
    };
    expect(&mut tk, "HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new(); // joint index, None for an end site
    let mut nch = 0usize;
    let mut root_seen = false;
    loop {
        let Some((n, t)) = tk.next() else {
            if stack.is_empty() && root_seen {
                break;
            }
            return Err(RecordingError::parse(path, tk.line(), "`}` closing every joint, then MOTION", "end of file"));
        };
        match t {
            "ROOT" | "JOINT" => {
                if (t == "ROOT") != stack.is_empty() || (t == "ROOT" && root_seen) {
                    return Err(RecordingError::parse(
                        path,
                        n,
                        if t == "ROOT" { "one ROOT at the top" } else { "JOINT inside a joint" },
                        t,
                    ));
                }
                if stack.last().is_some_and(|s| s.is_none()) {
                    return Err(RecordingError::parse(path, n, "`}` closing the End Site", t));
                }
                if stack.len() > 256 {
                    return Err(RecordingError::parse(path, n, "a hierarchy at most 256 deep", t));
                }
                root_seen = true;
                let name = tk.next().map(|x| x.1).unwrap_or("").to_string();
                expect(&mut tk, "{")?;
                expect(&mut tk, "OFFSET")?;
                let offset = [num(&mut tk, "OFFSET x")?, num(&mut tk, "OFFSET y")?, num(&mut tk, "OFFSET z")?];
                let mut channels = Vec::new();
                let first_channel = nch;
                if tk.toks.get(tk.i).is_some_and(|x| x.1 == "CHANNELS") {
                    tk.next();
                    let (cn, ct) = tk.next().unwrap_or((tk.line(), ""));
                    let k: usize = ct
                        .parse()
                        .ok()
                        .filter(|&k| k <= 6)
                        .ok_or_else(|| RecordingError::parse(path, cn, "a channel count 0–6", ct))?;
                    for _ in 0..k {
                        let (cn, c) = tk.next().unwrap_or((tk.line(), ""));
                        channels.push(match c.to_ascii_lowercase().as_str() {
                            "xposition" => 0,
                            "yposition" => 1,
                            "zposition" => 2,
                            "xrotation" => 3,
                            "yrotation" => 4,
                            "zrotation" => 5,
                            _ => return Err(RecordingError::parse(path, cn, "a channel name (Xposition … Zrotation)", c)),
                        });
                    }
                    nch += k;
                }
                joints.push(BvhJoint {
                    name,
                    parent: stack.last().copied().flatten(),
                    offset,
                    channels,
                    first_channel,
                    end_site: None,
                });
                stack.push(Some(joints.len() - 1));
            }
            "End" => {
                expect(&mut tk, "Site")?;
                expect(&mut tk, "{")?;
                expect(&mut tk, "OFFSET")?;
                let o = [num(&mut tk, "OFFSET x")?, num(&mut tk, "OFFSET y")?, num(&mut tk, "OFFSET z")?];
                match stack.last().copied().flatten() {
                    Some(j) => {
                        if joints[j].end_site.is_none() {
                            joints[j].end_site = Some(o);
                        }
                    }
                    None => return Err(RecordingError::parse(path, n, "End Site inside a joint", t)),
                }
                stack.push(None);
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(RecordingError::parse(path, n, "a joint to close", t));
                }
            }
            _ => return Err(RecordingError::parse(path, n, "ROOT, JOINT, End Site or `}`", t)),
        }
    }
    let Some(m) = motion_at else {
        return Err(RecordingError::parse(path, lines.len(), "a MOTION section", "end of file"));
    };
    let mut it = lines[m + 1..].iter().filter(|(_, l)| !l.trim().is_empty());
    let (fl, frames_line) = it.next().copied().unwrap_or((lines.len(), ""));
    let frames: usize = frames_line
        .trim()
        .strip_prefix("Frames:")
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| RecordingError::parse(path, fl, "`Frames: N`", frames_line))?;
    let (tl, time_line) = it.next().copied().unwrap_or((lines.len(), ""));
    let frame_time = time_line
        .trim()
        .strip_prefix("Frame Time:")
        .map(|v| parse_f64(path, tl, "Frame Time (seconds)", v))
        .ok_or_else(|| RecordingError::parse(path, tl, "`Frame Time: seconds`", time_line))??;
    if frame_time <= 0.0 {
        return Err(RecordingError::parse(path, tl, "a positive Frame Time", time_line));
    }
    let mut motion = Vec::new();
    let mut got = 0usize;
    for &(n, l) in it {
        let vals: Vec<&str> = l.split_whitespace().collect();
        if vals.len() != nch {
            return Err(RecordingError::parse(
                path,
                n,
                format!("{nch} channel values (frame {})", got + 1),
                format!("{} values", vals.len()),
            ));
        }
        for v in vals {
            motion.push(parse_f64(path, n, "a channel value", v)?);
        }
        got += 1;
    }
    if got != frames {
        return Err(RecordingError::parse(
            path,
            lines.len(),
            format!("{frames} frames as `Frames:` says"),
            format!("{got} frames"),
        ));
    }
    if got == 0 {
        return Err(RecordingError::invalid(path, "no frames"));
    }
    Ok(Bvh { joints, channels: nch, frame_time, motion })
}

fn norm_name(s: &str) -> String {
    s.rsplit(':').next().unwrap_or(s).chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_lowercase()
}

const CANDIDATES: [&[&str]; NUM_JOINTS] = [
    &["hips", "hip", "pelvis", "root"],
    &["spine", "spine1", "chest", "torso", "ab", "lowerback"],
    &["neck", "neck1", "lowerneck"],
    &["head"],
    &["leftarm", "leftupperarm", "lupperarm", "luarm", "leftshoulder", "lshoulder"],
    &["leftforearm", "leftlowerarm", "lforearm", "lfarm", "leftelbow", "lelbow"],
    &["lefthand", "leftwrist", "lhand", "lwrist"],
    &["rightarm", "rightupperarm", "rupperarm", "ruarm", "rightshoulder", "rshoulder"],
    &["rightforearm", "rightlowerarm", "rforearm", "rfarm", "rightelbow", "relbow"],
    &["righthand", "rightwrist", "rhand", "rwrist"],
];

impl Bvh {
    /// Positions of every joint and its end site (if any) for frame `f` (`None`: rest pose),
    /// file units and axes.
    pub fn forward(&self, f: Option<usize>) -> (Vec<Vec3>, Vec<Option<Vec3>>) {
        let mut pos = vec![[0.0; 3]; self.joints.len()];
        let mut rots = vec![I3; self.joints.len()];
        let mut ends = vec![None; self.joints.len()];
        let vals = f.and_then(|f| self.motion.get(f * self.channels..(f + 1) * self.channels));
        for (i, j) in self.joints.iter().enumerate() {
            let mut t = j.offset;
            let mut m = I3;
            for (k, &c) in j.channels.iter().enumerate() {
                let v = vals.and_then(|v| v.get(j.first_channel + k)).copied().unwrap_or(0.0);
                if c < 3 {
                    t[c] += v;
                } else {
                    m = matmul(&m, &rot(c - 3, v.to_radians()));
                }
            }
            let (pp, pr) = match j.parent {
                Some(p) => (pos[p], rots[p]),
                None => ([0.0; 3], I3),
            };
            let d = matvec(&pr, &t);
            pos[i] = [pp[0] + d[0], pp[1] + d[1], pp[2] + d[2]];
            rots[i] = matmul(&pr, &m);
            if let Some(e) = j.end_site {
                let d = matvec(&rots[i], &e);
                ends[i] = Some([pos[i][0] + d[0], pos[i][1] + d[1], pos[i][2] + d[2]]);
            }
        }
        (pos, ends)
    }

    /// Joint index per project joint (see the module doc).
    pub fn mapping(&self, path: &Path) -> Result<[usize; NUM_JOINTS], RecordingError> {
        let names: Vec<String> = self.joints.iter().map(|j| norm_name(&j.name)).collect();
        let mut out = [0usize; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            out[j] = CANDIDATES[j].iter().find_map(|c| names.iter().position(|n| n == c)).ok_or_else(|| {
                RecordingError::invalid(
                    path,
                    format!("no BVH joint for {} (looked for {})", JOINT_NAMES[j], CANDIDATES[j].join(", ")),
                )
            })?;
        }
        Ok(out)
    }

    /// Metres per file unit from the rest pose (see the module doc).
    pub fn guess_scale(&self, z_up: bool, path: &Path) -> Result<f64, RecordingError> {
        let up = if z_up { 2 } else { 1 };
        let (pos, ends) = self.forward(None);
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for p in pos.iter().chain(ends.iter().flatten()) {
            lo = lo.min(p[up]);
            hi = hi.max(p[up]);
        }
        let legs = self.joints.iter().any(|j| {
            let n = norm_name(&j.name);
            ["leg", "foot", "knee", "ankle", "toe", "thigh", "femur"].iter().any(|k| n.contains(k))
        });
        let want: f64 = if legs { 1.7 } else { 0.75 };
        let h = hi - lo;
        let units = [1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45];
        let best =
            units.iter().copied().min_by(|a, b| (h * a / want).ln().abs().total_cmp(&(h * b / want).ln().abs())).unwrap_or(1.0);
        if !(h.is_finite() && h > 0.0) || (h * best / want).ln().abs() > 1.6f64.ln() {
            return Err(RecordingError::invalid(
                path,
                format!("cannot tell the BVH length unit: the rest pose is {h} units tall; pass --bvh-scale (metres per unit)"),
            ));
        }
        Ok(best)
    }
}

/// Read a BVH file into a recording.
pub fn read(path: &Path, opts: &LoadOptions) -> Result<Recording, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    to_recording(&bytes, path, opts)
}

/// Parse BVH bytes into a recording (see the module doc).
pub fn to_recording(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Recording, RecordingError> {
    let b = parse(bytes, path)?;
    let map = b.mapping(path)?;
    let scale = match opts.bvh_scale {
        Some(s) if s.is_finite() && s > 0.0 => s,
        Some(s) => return Err(RecordingError::invalid(path, format!("--bvh-scale must be positive, got {s}"))),
        None => b.guess_scale(opts.bvh_z_up, path)?,
    };
    let rate_hz = check_rate(path, opts.rate_hz.unwrap_or(1.0 / b.frame_time))?;
    let n = b.motion.len() / b.channels.max(1);
    let n = if b.channels == 0 { 1 } else { n };
    let to_cell = |p: Vec3| -> Vec3 {
        if opts.bvh_z_up { [p[0] * scale, p[1] * scale, p[2] * scale] } else { [p[0] * scale, -p[2] * scale, p[1] * scale] }
    };
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("person0");
    let mut t = Track::new(stem.split('_').next().filter(|s| !s.is_empty()).unwrap_or("person0"));
    for f in 0..n {
        let (pos, ends) = b.forward(Some(f));
        let mut pose: Pose = [[0.0; 3]; NUM_JOINTS];
        let mut valid = ALL_VALID;
        for j in 0..NUM_JOINTS {
            let p = if j == 3 { ends[map[j]].unwrap_or(pos[map[j]]) } else { pos[map[j]] };
            pose[j] = to_cell(p);
            if !pose[j].iter().all(|x| x.is_finite()) {
                valid &= !(1 << j);
            }
        }
        t.frames.push(pose);
        t.valid.push(valid);
    }
    Ok(Recording {
        source: path.to_path_buf(),
        rate_hz,
        subject: None,
        task: None,
        synthetic: false,
        cycle_starts: None,
        people: vec![t],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT Spine\n {\n  OFFSET 0 0.5 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 0.25 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.01\n0 1 0 0 0 0 0 0 0\n0 1 0 90 0 0 0 0 0\n";

    #[test]
    fn rotations_multiply_in_listed_order_and_end_sites_follow() {
        let b = parse(TINY.as_bytes(), Path::new("t.bvh")).unwrap();
        assert_eq!(b.channels, 9);
        let (p, e) = b.forward(Some(0));
        assert_eq!(p[1], [0.0, 1.5, 0.0]);
        assert_eq!(e[1], Some([0.0, 1.75, 0.0]));
        // root Zrotation 90°: the spine (+y) turns to −x
        let (p, _) = b.forward(Some(1));
        assert!((p[1][0] + 0.5).abs() < 1e-12 && (p[1][1] - 1.0).abs() < 1e-12, "{:?}", p[1]);
        // order matters: Zrotation 90 then Xrotation 90 on +y: Rz·Rx·(0,1,0) = Rz·(0,0,1) = (0,0,1)
        let m = matmul(&rot(2, 90f64.to_radians()), &rot(0, 90f64.to_radians()));
        let v = matvec(&m, &[0.0, 1.0, 0.0]);
        assert!((v[2] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn malformed_bvh_names_line_and_expectation() {
        let e = parse(TINY.replace("0 1 0 90 0 0 0 0 0", "0 1 0 90").as_bytes(), Path::new("t.bvh")).unwrap_err().to_string();
        assert!(e.contains("t.bvh:20") && e.contains("9 channel values"), "{e}");
        let e = parse(TINY.replace("Frames: 2", "Frames: 3").as_bytes(), Path::new("t.bvh")).unwrap_err().to_string();
        assert!(e.contains("3 frames"), "{e}");
        let e = parse(TINY.replace("OFFSET 0 0.5 0", "OFFSET 0 x 0").as_bytes(), Path::new("t.bvh")).unwrap_err().to_string();
        assert!(e.contains("t.bvh:8") && e.contains("OFFSET y"), "{e}");
        let e = parse(TINY.replace(" }\n}\nMOTION", " }\nMOTION").as_bytes(), Path::new("t.bvh")).unwrap_err().to_string();
        assert!(e.contains("`}`"), "{e}");
        let e = to_recording(TINY.as_bytes(), Path::new("t.bvh"), &LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("no BVH joint for neck"), "{e}");
    }
}
