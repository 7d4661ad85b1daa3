//! Acclaim ASF (skeleton) + AMC (motion), as in HDM05 and the CMU mocap database.
//!
//! Input → output: an `.amc` clip and the `.asf` skeleton of the same subject → a
//! [`Recording`] with one [`Track`] (the subject), the ten joints in the cell frame. Called by
//! [`crate::recording::load`]. Cost: O(frames × bones) forward kinematics, ~1 µs per frame.
//!
//! # Reading
//! Files are read as bytes and decoded as Latin-1 (HDM05 AMC headers hold a 0xFC byte), lines
//! split on `\n` with `\r` trimmed (CRLF and mixed endings both work).
//!
//! # Units
//! `:units length L` means lengths and the root translation are in `1/L` inches:
//! **metres = value × 0.0254 / L** (HDM05 and CMU: L = 0.45, so × 0.056444). `angle deg`
//! (default) or `rad`.
//!
//! # Forward kinematics
//! `E_order(a)` for an order string such as `XYZ` applies its first axis first:
//! `E_XYZ(a) = Rz(a_z)·Ry(a_y)·Rx(a_x)`. Root: `R = E_axis(RX, RY, RZ)` (order from `:root
//! axis`), `p = (TX, TY, TZ)` (values in `:root order`). Bone b with parent P: `C = E_axisorder
//! (axis_b)`, `M = ∏ dof rotations` (first listed applied first), `R_b = R_P·C·M·Cᵀ`,
//! `p_b = p_P + R_b·(direction_b · length_b)`; `p_b` is the bone's end point and a bone starts
//! at its parent's end. Only rotational dofs (`rx ry rz`) are supported.
//!
//! # Frame
//! Acclaim worlds are Y up. The cell frame is z up, right-handed: `(x, y, z)_cell =
//! (X, −Z, Y)_acclaim` (a +90° rotation about x). The position on the floor is kept as recorded.
//!
//! # The ten joints
//! | joint | Acclaim point | why |
//! |---|---|---|
//! | hip | root position | pelvis |
//! | spine | end of `lowerback` | lower spine; hip–spine is then one rigid bone |
//! | neck | end of `thorax` | base of the neck; the clavicles start here, so neck–shoulder bones are rigid |
//! | head | end of `head` | top of the head (the BVH reader uses the `Head` end site, the same point) |
//! | shoulders | end of `lclavicle` / `rclavicle` | glenohumeral joint |
//! | elbows | end of `lhumerus` / `rhumerus` | |
//! | wrists | end of `lradius` / `rradius` | |
//!
//! Bones of the ten-joint skeleton that span several Acclaim bones (spine–neck: upperback +
//! thorax; neck–head: lowerneck + upperneck + head) change length as the spine and neck bend; all
//! others are single rigid Acclaim bones and keep their length exactly.
//!
//! # Skeleton look-up
//! Without `--asf`, [`find_skeleton`] looks for `<t0>_<t1>.asf` and `<t0>.asf` (tokens of the
//! clip name split at `_`: `HDM_bd.asf` for `HDM_bd_grabHighR_001_120.amc`, `02.asf` for the
//! CMU `02_01.amc`) in the clip's folder and up to three parent folders, and in an `asf/`
//! folder inside each of them.
//!
//! # Rate
//! AMC files do not store their rate: the last `_`-token of the file name if it is a number
//! (`…_120.amc` → 120 Hz), else 120 Hz; [`crate::recording::LoadOptions::rate_hz`] overrides.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::text::{latin1, numbered_lines, parse_f64};
use super::{ALL_VALID, Recording, RecordingError, Track, check_rate};
use crate::skeleton::{NUM_JOINTS, Pose, Vec3};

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

fn transpose(a: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[j][i];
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

/// Right-handed rotation by `rad` about axis 0 = x, 1 = y, 2 = z.
pub(crate) fn rot(axis: usize, rad: f64) -> Mat3 {
    let (s, c) = rad.sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

/// Euler rotation with the given axis order, first axis applied first; `angles[k]` is the angle
/// about axis `order[k]`.
fn euler(order: &[usize; 3], angles: &[f64; 3]) -> Mat3 {
    let mut m = I3;
    for k in 0..3 {
        m = matmul(&rot(order[k], angles[k]), &m);
    }
    m
}

/// One Acclaim bone.
#[derive(Debug, Clone, PartialEq)]
pub struct Bone {
    /// Bone name.
    pub name: String,
    /// Unit direction at rest, Acclaim world frame.
    pub direction: Vec3,
    /// Length, file units.
    pub length: f64,
    /// Rotational dofs in listed order (0 = rx, 1 = ry, 2 = rz).
    pub dof: Vec<usize>,
    /// Parent bone index, `None` = root.
    pub parent: Option<usize>,
    c: Mat3,
    ct: Mat3,
}

/// A parsed ASF skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// The file it came from.
    pub source: PathBuf,
    /// Metres per file length unit (`0.0254 / :units length`).
    pub metres_per_unit: f64,
    /// Radians per file angle unit.
    pub rad_per_unit: f64,
    /// The bones, in file order.
    pub bones: Vec<Bone>,
    /// Bone indices parents-first.
    order: Vec<usize>,
    /// AMC root value order: 0..2 = TX TY TZ, 3..5 = RX RY RZ.
    root_order: [usize; 6],
    root_axis: [usize; 3],
    root_c: Mat3,
    root_ct: Mat3,
    root_position: Vec3,
    by_name: HashMap<String, usize>,
}

fn axis_order(s: &str) -> Option<[usize; 3]> {
    let b = s.as_bytes();
    if b.len() != 3 {
        return None;
    }
    let mut o = [0usize; 3];
    for k in 0..3 {
        o[k] = match b[k].to_ascii_uppercase() {
            b'X' => 0,
            b'Y' => 1,
            b'Z' => 2,
            _ => return None,
        };
    }
    if o[0] == o[1] || o[1] == o[2] || o[0] == o[2] { None } else { Some(o) }
}

/// Read an ASF file.
pub fn read_asf(path: &Path) -> Result<Skeleton, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    parse_asf(&bytes, path)
}

#[derive(Default)]
struct RawBone {
    line: usize,
    name: Option<String>,
    direction: Option<Vec3>,
    length: Option<f64>,
    axis: Option<(Vec3, [usize; 3])>,
    dof: Vec<usize>,
}

fn three(path: &Path, ln: usize, what: &str, toks: &[&str]) -> Result<Vec3, RecordingError> {
    if toks.len() < 3 {
        return Err(RecordingError::parse(path, ln, format!("three numbers for {what}"), toks.join(" ")));
    }
    Ok([parse_f64(path, ln, what, toks[0])?, parse_f64(path, ln, what, toks[1])?, parse_f64(path, ln, what, toks[2])?])
}

/// Parse ASF text (bytes, any line endings); `path` names errors.
pub fn parse_asf(bytes: &[u8], path: &Path) -> Result<Skeleton, RecordingError> {
    let text = latin1(bytes);
    #[derive(PartialEq, Clone, Copy)]
    enum Sec {
        None,
        Units,
        Root,
        Bones,
        Hier,
        Other,
    }
    let mut sec = Sec::None;
    let mut length_unit = 1.0;
    let mut rad_per_unit = std::f64::consts::PI / 180.0;
    let mut root_order = [0, 1, 2, 3, 4, 5];
    let mut root_axis = [0, 1, 2];
    let mut root_pos = [0.0; 3];
    let mut root_orient = [0.0; 3];
    let mut raw: Vec<RawBone> = Vec::new();
    let mut cur: Option<RawBone> = None;
    let mut hier: Vec<(usize, String, Vec<String>)> = Vec::new();
    let mut in_limits = false;
    for (ln, line) in numbered_lines(&text) {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let toks: Vec<&str> = l.split_whitespace().collect();
        if l.starts_with(':') {
            in_limits = false;
            sec = match toks[0] {
                ":units" => Sec::Units,
                ":root" => Sec::Root,
                ":bonedata" => Sec::Bones,
                ":hierarchy" => Sec::Hier,
                _ => Sec::Other,
            };
            continue;
        }
        match sec {
            Sec::Units => match toks[0] {
                "length" if toks.len() >= 2 => {
                    let v = parse_f64(path, ln, ":units length", toks[1])?;
                    if v <= 0.0 {
                        return Err(RecordingError::parse(path, ln, "a positive :units length", toks[1]));
                    }
                    length_unit = v;
                }
                "angle" if toks.len() >= 2 => {
                    rad_per_unit = match toks[1].to_ascii_lowercase().as_str() {
                        "deg" | "degree" | "degrees" => std::f64::consts::PI / 180.0,
                        "rad" | "radian" | "radians" => 1.0,
                        _ => return Err(RecordingError::parse(path, ln, "`angle deg` or `angle rad`", l)),
                    }
                }
                _ => {}
            },
            Sec::Root => match toks[0] {
                "order" => {
                    if toks.len() != 7 {
                        return Err(RecordingError::parse(path, ln, "`order` with six channels TX TY TZ RX RY RZ", l));
                    }
                    let mut seen = [false; 6];
                    for (k, t) in toks[1..].iter().enumerate() {
                        let c = match t.to_ascii_uppercase().as_str() {
                            "TX" => 0,
                            "TY" => 1,
                            "TZ" => 2,
                            "RX" => 3,
                            "RY" => 4,
                            "RZ" => 5,
                            _ => return Err(RecordingError::parse(path, ln, "root channels TX TY TZ RX RY RZ", *t)),
                        };
                        if seen[c] {
                            return Err(RecordingError::parse(path, ln, "each root channel once", *t));
                        }
                        seen[c] = true;
                        root_order[k] = c;
                    }
                }
                "axis" if toks.len() >= 2 => {
                    root_axis = axis_order(toks[1])
                        .ok_or_else(|| RecordingError::parse(path, ln, "a root axis order such as XYZ", toks[1]))?;
                }
                "position" => root_pos = three(path, ln, "root position", &toks[1..])?,
                "orientation" => root_orient = three(path, ln, "root orientation", &toks[1..])?,
                _ => {}
            },
            Sec::Bones => {
                if in_limits && l.starts_with('(') {
                    continue;
                }
                in_limits = false;
                match toks[0] {
                    "begin" => {
                        if cur.is_some() {
                            return Err(RecordingError::parse(path, ln, "`end` closing the previous bone", l));
                        }
                        cur = Some(RawBone { line: ln, ..Default::default() });
                    }
                    "end" => match cur.take() {
                        Some(b) => raw.push(b),
                        None => return Err(RecordingError::parse(path, ln, "`begin` before `end`", l)),
                    },
                    key => {
                        let Some(b) = cur.as_mut() else {
                            return Err(RecordingError::parse(path, ln, "`begin` opening a bone block", l));
                        };
                        match key {
                            "name" if toks.len() >= 2 => b.name = Some(toks[1].to_string()),
                            "direction" => b.direction = Some(three(path, ln, "bone direction", &toks[1..])?),
                            "length" if toks.len() >= 2 => {
                                let v = parse_f64(path, ln, "bone length", toks[1])?;
                                if v < 0.0 {
                                    return Err(RecordingError::parse(path, ln, "a non-negative bone length", toks[1]));
                                }
                                b.length = Some(v);
                            }
                            "axis" => {
                                let a = three(path, ln, "bone axis", &toks[1..])?;
                                let o = match toks.get(4) {
                                    Some(o) => axis_order(o)
                                        .ok_or_else(|| RecordingError::parse(path, ln, "an axis order such as XYZ", *o))?,
                                    None => [0, 1, 2],
                                };
                                b.axis = Some((a, o));
                            }
                            "dof" => {
                                for t in &toks[1..] {
                                    let d = match t.to_ascii_lowercase().as_str() {
                                        "rx" => 0,
                                        "ry" => 1,
                                        "rz" => 2,
                                        _ => {
                                            return Err(RecordingError::parse(
                                                path,
                                                ln,
                                                "rotational dofs rx, ry, rz (translation/length dofs are not supported)",
                                                *t,
                                            ));
                                        }
                                    };
                                    if b.dof.contains(&d) {
                                        return Err(RecordingError::parse(path, ln, "each of rx, ry, rz at most once", *t));
                                    }
                                    b.dof.push(d);
                                }
                            }
                            "limits" => in_limits = true,
                            _ => {}
                        }
                    }
                }
            }
            Sec::Hier => match toks[0] {
                "begin" | "end" => {}
                p => hier.push((ln, p.to_string(), toks[1..].iter().map(|s| s.to_string()).collect())),
            },
            Sec::None | Sec::Other => {}
        }
    }
    if let Some(b) = cur {
        return Err(RecordingError::parse(path, b.line, "`end` closing this bone block", "end of file"));
    }
    if raw.is_empty() {
        return Err(RecordingError::parse(path, 0, "a :bonedata section with bones", "none"));
    }
    let mut bones = Vec::with_capacity(raw.len());
    let mut by_name = HashMap::new();
    for b in raw {
        let name = b.name.ok_or_else(|| RecordingError::parse(path, b.line, "a `name` in this bone block", ""))?;
        let d = b.direction.ok_or_else(|| RecordingError::parse(path, b.line, format!("a `direction` for bone {name}"), ""))?;
        let length = b.length.ok_or_else(|| RecordingError::parse(path, b.line, format!("a `length` for bone {name}"), ""))?;
        let (ax, ord) = b.axis.unwrap_or(([0.0; 3], [0, 1, 2]));
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let direction = if n > 1e-12 { [d[0] / n, d[1] / n, d[2] / n] } else { [0.0; 3] };
        let c = euler(&ord, &[ax[0] * rad_per_unit, ax[1] * rad_per_unit, ax[2] * rad_per_unit]);
        if by_name.insert(name.clone(), bones.len()).is_some() || name == "root" {
            return Err(RecordingError::parse(path, b.line, "a unique bone name other than `root`", name));
        }
        bones.push(Bone { name, direction, length, dof: b.dof, parent: None, c, ct: transpose(&c) });
    }
    let mut has_parent = vec![false; bones.len()];
    for (ln, p, kids) in &hier {
        let pi = if p == "root" {
            None
        } else {
            Some(*by_name.get(p).ok_or_else(|| RecordingError::parse(path, *ln, "a bone name from :bonedata", p))?)
        };
        for k in kids {
            let ki = *by_name.get(k).ok_or_else(|| RecordingError::parse(path, *ln, "a bone name from :bonedata", k))?;
            if has_parent[ki] {
                return Err(RecordingError::parse(path, *ln, format!("one parent for bone {k}"), k));
            }
            has_parent[ki] = true;
            bones[ki].parent = pi;
        }
    }
    if let Some(i) = has_parent.iter().position(|h| !h) {
        return Err(RecordingError::invalid(path, format!("bone {} has no parent in :hierarchy", bones[i].name)));
    }
    // parents-first order; a cycle leaves bones unplaced
    let mut order = Vec::with_capacity(bones.len());
    let mut placed = vec![false; bones.len()];
    loop {
        let before = order.len();
        for i in 0..bones.len() {
            if !placed[i] && bones[i].parent.is_none_or(|p| placed[p]) {
                placed[i] = true;
                order.push(i);
            }
        }
        if order.len() == bones.len() {
            break;
        }
        if order.len() == before {
            return Err(RecordingError::invalid(path, ":hierarchy has a cycle"));
        }
    }
    let rc = euler(&root_axis, &[root_orient[0] * rad_per_unit, root_orient[1] * rad_per_unit, root_orient[2] * rad_per_unit]);
    Ok(Skeleton {
        source: path.to_path_buf(),
        metres_per_unit: 0.0254 / length_unit,
        rad_per_unit,
        bones,
        order,
        root_order,
        root_axis,
        root_c: rc,
        root_ct: transpose(&rc),
        root_position: root_pos,
        by_name,
    })
}

/// One AMC frame: the root's six values (TX TY TZ RX RY RZ, file units) and each bone's dof
/// values in its dof order (unused entries 0).
#[derive(Debug, Clone, PartialEq)]
pub struct AmcFrame {
    /// TX TY TZ RX RY RZ.
    pub root: [f64; 6],
    /// Per bone (skeleton order), up to three dof values.
    pub bones: Vec<[f64; 3]>,
}

impl Skeleton {
    /// Index of a bone by name.
    pub fn bone(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).copied()
    }

    /// Forward kinematics: root position and every bone's end point, metres, **Acclaim world
    /// frame** (Y up). Returns (root, ends) with `ends[b]` for bone b.
    pub fn forward(&self, f: &AmcFrame, ends: &mut Vec<Vec3>) -> Vec3 {
        let s = self.metres_per_unit;
        let r = self.rad_per_unit;
        let root_p = [
            (f.root[0] + self.root_position[0]) * s,
            (f.root[1] + self.root_position[1]) * s,
            (f.root[2] + self.root_position[2]) * s,
        ];
        let rr = [f.root[3] * r, f.root[4] * r, f.root[5] * r];
        let m = euler(&self.root_axis, &[rr[self.root_axis[0]], rr[self.root_axis[1]], rr[self.root_axis[2]]]);
        let root_r = matmul(&matmul(&self.root_c, &m), &self.root_ct);
        ends.clear();
        ends.resize(self.bones.len(), [0.0; 3]);
        let mut rots = vec![I3; self.bones.len()];
        for &b in &self.order {
            let bone = &self.bones[b];
            let (pr, pp) = match bone.parent {
                None => (root_r, root_p),
                Some(p) => (rots[p], ends[p]),
            };
            let mut m = I3;
            for (k, &axis) in bone.dof.iter().enumerate() {
                m = matmul(&rot(axis, f.bones.get(b).map_or(0.0, |v| v[k]) * r), &m);
            }
            let rb = matmul(&matmul(&matmul(&pr, &bone.c), &m), &bone.ct);
            let off = matvec(
                &rb,
                &[bone.direction[0] * bone.length * s, bone.direction[1] * bone.length * s, bone.direction[2] * bone.length * s],
            );
            ends[b] = [pp[0] + off[0], pp[1] + off[1], pp[2] + off[2]];
            rots[b] = rb;
        }
        root_p
    }

    /// The bones whose end points are the ten joints (hip = root: `None`).
    pub fn joint_bones(&self) -> Result<[Option<usize>; NUM_JOINTS], RecordingError> {
        let names = [
            None,
            Some("lowerback"),
            Some("thorax"),
            Some("head"),
            Some("lclavicle"),
            Some("lhumerus"),
            Some("lradius"),
            Some("rclavicle"),
            Some("rhumerus"),
            Some("rradius"),
        ];
        let mut out = [None; NUM_JOINTS];
        for (j, n) in names.iter().enumerate() {
            if let Some(n) = n {
                out[j] = Some(self.bone(n).ok_or_else(|| {
                    RecordingError::invalid(&self.source, format!("skeleton has no bone `{n}` (needed for the ten joints)"))
                })?);
            }
        }
        Ok(out)
    }
}

/// Acclaim Y-up metres → cell frame (z up, right-handed).
#[inline]
pub fn acclaim_to_cell(p: Vec3) -> Vec3 {
    [p[0], -p[2], p[1]]
}

/// Parse AMC text against `skel`; `path` names errors.
pub fn parse_amc(bytes: &[u8], path: &Path, skel: &Skeleton) -> Result<Vec<AmcFrame>, RecordingError> {
    let text = latin1(bytes);
    let mut frames: Vec<AmcFrame> = Vec::new();
    let mut seen: Vec<bool> = vec![false; skel.bones.len()];
    let mut root_seen = false;
    let mut frame_line = 0usize;
    let needs: Vec<usize> = (0..skel.bones.len()).filter(|&b| !skel.bones[b].dof.is_empty()).collect();
    let check_done = |frames: &Vec<AmcFrame>, seen: &Vec<bool>, root_seen: bool, line: usize| {
        if frames.is_empty() {
            return Ok(());
        }
        if !root_seen {
            return Err(RecordingError::parse(path, line, format!("a `root` line in frame {}", frames.len()), "none"));
        }
        if let Some(&b) = needs.iter().find(|&&b| !seen[b]) {
            return Err(RecordingError::parse(
                path,
                line,
                format!("a line for bone `{}` in frame {}", skel.bones[b].name, frames.len()),
                "none",
            ));
        }
        Ok(())
    };
    for (ln, line) in numbered_lines(&text) {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with(':') {
            continue;
        }
        let mut toks = l.split_whitespace();
        let first = toks.next().unwrap_or("");
        if first.bytes().all(|b| b.is_ascii_digit()) && toks.clone().next().is_none() {
            check_done(&frames, &seen, root_seen, frame_line)?;
            frames.push(AmcFrame { root: [0.0; 6], bones: vec![[0.0; 3]; skel.bones.len()] });
            seen.iter_mut().for_each(|s| *s = false);
            root_seen = false;
            frame_line = ln;
            continue;
        }
        let Some(fr) = frames.last_mut() else {
            return Err(RecordingError::parse(path, ln, "a frame number line before bone values", l));
        };
        let vals: Vec<&str> = toks.collect();
        if first == "root" {
            if vals.len() != 6 {
                return Err(RecordingError::parse(path, ln, "six root values (TX TY TZ RX RY RZ)", l));
            }
            for (k, v) in vals.iter().enumerate() {
                fr.root[skel.root_order[k]] = parse_f64(path, ln, "a root value", v)?;
            }
            root_seen = true;
            continue;
        }
        let Some(b) = skel.bone(first) else {
            return Err(RecordingError::parse(path, ln, format!("a bone name of skeleton {}", skel.source.display()), first));
        };
        let nd = skel.bones[b].dof.len();
        if vals.len() != nd {
            return Err(RecordingError::parse(path, ln, format!("{nd} values for bone `{first}` (its dofs)"), l));
        }
        for (k, v) in vals.iter().enumerate() {
            fr.bones[b][k] = parse_f64(path, ln, &format!("a `{first}` value"), v)?;
        }
        seen[b] = true;
    }
    check_done(&frames, &seen, root_seen, frame_line)?;
    if frames.is_empty() {
        return Err(RecordingError::parse(path, 0, "at least one frame (a frame number line, then bone lines)", "none"));
    }
    Ok(frames)
}

/// Where [`find_skeleton`] looks for the skeleton of `amc`, in order.
pub fn skeleton_candidates(amc: &Path) -> Vec<PathBuf> {
    let stem = amc.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let toks: Vec<&str> = stem.split('_').collect();
    let mut names = Vec::new();
    if toks.len() >= 2 {
        names.push(format!("{}_{}.asf", toks[0], toks[1]));
    }
    if let Some(t) = toks.first().filter(|t| !t.is_empty()) {
        names.push(format!("{t}.asf"));
    }
    let mut dirs = Vec::new();
    let mut d = amc.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p });
    for _ in 0..4 {
        let Some(dir) = d else { break };
        dirs.push(dir.to_path_buf());
        dirs.push(dir.join("asf"));
        d = dir.parent().filter(|p| !p.as_os_str().is_empty());
    }
    let mut out = Vec::new();
    for dir in &dirs {
        for n in &names {
            out.push(dir.join(n));
        }
    }
    out
}

/// Find the ASF of an AMC clip by name (see the module doc).
pub fn find_skeleton(amc: &Path) -> Result<PathBuf, RecordingError> {
    let c = skeleton_candidates(amc);
    match c.iter().find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => Err(RecordingError::MissingSkeleton { path: amc.to_path_buf(), searched: c }),
    }
}

/// Frame rate from the clip name (`…_120.amc` → 120), else 120.
pub fn rate_from_name(amc: &Path) -> f64 {
    let stem = amc.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    stem.rsplit('_')
        .next()
        .and_then(|t| t.parse::<u32>().ok())
        .filter(|&r| (1..=10_000).contains(&r) && stem.contains('_'))
        .map_or(120.0, f64::from)
}

/// Load an AMC clip with its skeleton (`asf` given, or found by [`find_skeleton`]).
pub fn load_amc(path: &Path, asf: Option<&Path>, rate: Option<f64>) -> Result<Recording, RecordingError> {
    let asf_path = match asf {
        Some(p) => p.to_path_buf(),
        None => find_skeleton(path)?,
    };
    let skel = read_asf(&asf_path)?;
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    to_recording(&bytes, path, &skel, rate)
}

/// Parse AMC bytes against a skeleton into a [`Recording`].
pub fn to_recording(bytes: &[u8], path: &Path, skel: &Skeleton, rate: Option<f64>) -> Result<Recording, RecordingError> {
    let jb = skel.joint_bones()?;
    let frames = parse_amc(bytes, path, skel)?;
    let rate_hz = check_rate(path, rate.unwrap_or_else(|| rate_from_name(path)))?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let toks: Vec<&str> = stem.split('_').collect();
    let (subject, task) = if toks.len() >= 3 && toks[0].eq_ignore_ascii_case("HDM") {
        (Some(toks[1].to_string()), Some(toks[2].to_string()))
    } else {
        (None, None)
    };
    let mut track = Track::new(subject.clone().unwrap_or_else(|| "person0".into()));
    track.frames.reserve(frames.len());
    let mut ends = Vec::with_capacity(skel.bones.len());
    for f in &frames {
        let root = skel.forward(f, &mut ends);
        let mut pose: Pose = [[0.0; 3]; NUM_JOINTS];
        let mut valid = ALL_VALID;
        for j in 0..NUM_JOINTS {
            let p = match jb[j] {
                None => root,
                Some(b) => ends[b],
            };
            pose[j] = acclaim_to_cell(p);
            if !pose[j].iter().all(|x| x.is_finite()) {
                valid &= !(1 << j);
            }
        }
        track.frames.push(pose);
        track.valid.push(valid);
    }
    Ok(Recording {
        source: path.to_path_buf(),
        rate_hz,
        subject,
        task,
        synthetic: false,
        cycle_starts: None,
        people: vec![track],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::dist3;

    const ASF: &str = ":version 1.10\r\n:units\r\n  length 0.45\r\n  angle deg\r\n:root\r\n   order TX TY TZ RX RY RZ\r\n   axis XYZ\r\n   position 0 0 0\r\n   orientation 0 0 0\r\n:bonedata\r\n  begin\r\n    id 1\r\n    name lowerback\r\n    direction 0 1 0\r\n    length 2\r\n    axis 0 0 0 XYZ\r\n    dof rx ry rz\r\n    limits (-20 45)\r\n           (-30 30)\r\n           (-30 30)\r\n  end\r\n  begin\r\n    name arm\r\n    direction 1 0 0\r\n    length 4.5\r\n    axis 0 0 90 XYZ\r\n    dof rx\r\n  end\r\n:hierarchy\r\n  begin\r\n    root lowerback\r\n    lowerback arm\r\n  end\r\n";

    #[test]
    fn units_axis_and_dof_rotation_follow_the_acclaim_rules() {
        let s = parse_asf(ASF.as_bytes(), Path::new("t.asf")).unwrap();
        assert!((s.metres_per_unit - 0.0254 / 0.45).abs() < 1e-15);
        let amc = "#\u{fc} comment\r\n:FULLY-SPECIFIED\r\n:DEGREES\n1\nroot 0 18 0 0 0 0\r\nlowerback 0 0 0\r\narm 0\r\n2\nroot 0 18 0 0 0 0\r\nlowerback 0 0 0\r\narm 90\r\n";
        let bytes: Vec<u8> = amc.chars().map(|c| c as u8).collect();
        let f = parse_amc(&bytes, Path::new("t.amc"), &s).unwrap();
        assert_eq!(f.len(), 2);
        let mut ends = Vec::new();
        let u = 0.0254 / 0.45;
        let root = s.forward(&f[0], &mut ends);
        assert!(dist3(&root, &[0.0, 18.0 * u, 0.0]) < 1e-12);
        assert!(dist3(&ends[0], &[0.0, 20.0 * u, 0.0]) < 1e-12);
        assert!(dist3(&ends[1], &[4.5 * u, 20.0 * u, 0.0]) < 1e-12);
        // frame 2: rx = 90° about the bone's local x, which the axis (0 0 90) maps to world y:
        // the arm (pointing +x) turns about +y to point −z.
        s.forward(&f[1], &mut ends);
        assert!(dist3(&ends[1], &[0.0, 20.0 * u, -4.5 * u]) < 1e-12, "{:?}", ends[1]);
        // Y up → z up: Acclaim −z is cell +y
        assert_eq!(acclaim_to_cell([1.0, 2.0, -3.0]), [1.0, 3.0, 2.0]);
    }

    #[test]
    fn truncated_and_malformed_amc_name_the_line() {
        let s = parse_asf(ASF.as_bytes(), Path::new("t.asf")).unwrap();
        let e = parse_amc(b"1\nroot 0 0 0 0 0 0\nlowerback 0 0\n", Path::new("t.amc"), &s).unwrap_err();
        assert!(e.to_string().contains("t.amc:3") && e.to_string().contains("3 values"), "{e}");
        let e = parse_amc(b"1\nroot 0 0 0 0 0 0\nlowerback 0 0 0\n", Path::new("t.amc"), &s).unwrap_err();
        assert!(e.to_string().contains("bone `arm`"), "{e}");
        let e = parse_amc(b"1\nroot 0 0 0 0 0 0\nleg 1\n", Path::new("t.amc"), &s).unwrap_err();
        assert!(e.to_string().contains("t.amc:3") && e.to_string().contains("leg"), "{e}");
        let e = parse_asf(ASF.replace("length 4.5", "length x").as_bytes(), Path::new("b.asf")).unwrap_err();
        assert!(e.to_string().starts_with("b.asf:25"), "{e}");
    }

    #[test]
    fn skeleton_is_looked_up_by_subject_name() {
        let c = skeleton_candidates(Path::new("data/train/3/HDM_bd_grabHighR_001_120.amc"));
        assert_eq!(c[0], Path::new("data/train/3/HDM_bd.asf"));
        assert!(c.contains(&PathBuf::from("data/asf/HDM_bd.asf")));
        assert!(c.contains(&PathBuf::from("data/train/HDM_bd.asf")));
        assert_eq!(rate_from_name(Path::new("HDM_bd_grabHighR_001_120.amc")), 120.0);
        assert_eq!(rate_from_name(Path::new("clip.amc")), 120.0);
        assert_eq!(rate_from_name(Path::new("x_60.amc")), 60.0);
    }
}
