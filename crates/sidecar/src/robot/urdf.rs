//! Robots from URDF: a URDF file and the small TOML beside it → [`RobotModel`].
//!
//! Input → output: `robot.urdf` (kinematics, joint limits and velocities, collision geometry)
//! and `robot.forewarn.toml` beside it (the robot's mounting in the cell, its tool, the seed of
//! the cell's plan and its **stopping data**, required with its source) → the same
//! [`RobotModel`] a DH file gives, so the hazard stage, the plan and the follower take either.
//! Called once at start-up by [`RobotModel::load`] (a path ending in `.urdf`, or
//! `builtin:ur5e` / `builtin:panda` / `builtin:ur10e`, [`crate::assets`]). Loading allocates;
//! the model's per-frame functions do not (`frames_into` is a product of fixed 3×3 frames).
//!
//! # Parser and kinematics
//! The XML is read by `urdf-rs` (the openrr project's URDF parser, maintained, serde-based).
//! The kinematics are our own on nalgebra rather than a crate such as `k`: the hazard stage
//! needs, per joint, its axis as the z axis of a frame whose origin lies on it and a
//! configuration-independent bound on every link point's distance to that origin
//! ([`crate::robot`] module doc, "Swept-volume bound"), in fixed arrays and without allocating
//! per frame. `k` keeps its chain in reference-counted nodes behind locks, updated joint by
//! joint, and has no such bound; the reduction to fixed frames is a few lines on nalgebra
//! (already the robot model's algebra), done here once, to the form the DH model has:
//!
//! `F_0 = base · P`, `F_{i+1} = F_i · Rz(q_i) · T_i`,
//!
//! with `P` and `T_i` fixed frames (a DH row is `T_i = Tz(d)·Tx(a)·Rx(α)`). For URDF joint i
//! with origin `O_i` in its parent link, axis `a_i` and `A_i` a rotation taking z to `a_i`, the
//! child link's frame is `parent · O_i · R(a_i, q_i) = parent · O_i · A_i · Rz(q_i) · A_iᵀ`, so
//! `F_i = (child frame of joint i−1) · X · O_i · A_i` (X: the fixed joints between them) is a
//! frame on joint i's axis with z along it, and `T_i = A_iᵀ · X · O_{i+1} · A_{i+1}`; the last
//! `T` ends at the tool link, so `F_n` is the tool link's frame. Fixed joints are folded into
//! these products; every link is carried by the frame of the last joint above it
//! (`F_k`, shapes mapped by the inverse of the fixed part). The distance bound of each step is
//! `|T_i.t|` (for a DH row `√(a² + d²)`).
//!
//! # What is accepted
//! * One tree with one root link; `revolute` and `continuous` joints (a continuous joint has
//!   no position limits) up to [`MAX_JOINTS`] (the wire's joint capacity), all on the one
//!   chain from the root to the tool link; `fixed` joints anywhere. A `prismatic`, `floating`,
//!   `planar` or `spherical` joint, a mimic joint, or a movable joint off the chain is refused
//!   with an error naming it (the hazard stage's speed bound assumes revolute joints: make a
//!   gripper's fingers fixed links whose shapes cover their travel).
//! * Every revolute joint needs `<limit lower upper velocity>`, every continuous joint
//!   `<limit velocity>` (> 0): the limits are the URDF's, with no default.
//! * Collision geometry becomes link capsules, at most [`MAX_LINKS`]: a `cylinder` the capsule
//!   of its axis with its radius (which contains it), a `capsule` itself, a `sphere` a capsule of
//!   zero length, a `box` the capsule of its longest axis with the half-diagonal of the other
//!   two as radius, a `mesh` (STL or OBJ, `scale` applied) the bounding capsule of its vertices
//!   ([`bounding_capsule`]: it contains every vertex, hence the mesh, a capsule being convex).
//!   Each `<collision>` is one link shape named by its `name` attribute, or by its link.
//! * Mesh files: a relative name is read beside the URDF; `file://` is an absolute path;
//!   `package://PKG/rest` is looked up as `rest` beside the URDF and in the folders above it
//!   (and as `PKG/rest` there). Nothing else (no ROS package search, no http).
//!
//! # The TOML beside the URDF (`<stem>.forewarn.toml`)
//! ```toml
//! name = "UR5e"                 # optional (default: the URDF's robot name)
//! source = "where the kinematics and shapes come from"
//! [base]                        # the root link's pose in the cell frame (required)
//! xyz = [0.0, 1.75, 0.90]
//! rpy = [0.0, 0.0, 3.14159]     # Rz(yaw)·Ry(pitch)·Rx(roll), as URDF
//! [tool]
//! link = "tool0"                # optional: the chain's tip (default: the last joint's child)
//! tcp = [0.0, 0.0, 0.15]        # tool centre point in that link's frame, m
//! [plan]                        # optional: inverse-kinematics seed of the cell's plan
//! seed = [-3.14159, -1.3, 1.9, -2.17, -1.5708, 0.0]   # first entry: added to the target's bearing
//! [stopping]                    # required, the table of the DH file format (crate::robot)
//! category = 1
//! source = "..."                # required: the measurement, or a label saying it is assumed
//! onset_s = 0.08
//! [[stopping.rows]]
//! speed_fraction = 1.0
//! time_s = 0.55
//! angle_rad = [1.04, 1.04, 1.04, 1.04, 1.04, 1.04]
//! ```
//! Unknown keys are errors. A URDF without this file beside it is refused: there is no default
//! stopping behaviour.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::{BaseSpec, Frame, JointSpec, LinkSpec, MAX_JOINTS, MAX_LINKS, RobotFileError, RobotModel, StoppingData};
use crate::geom::{Capsule, Vec3, dist_point_segment, is_finite3};

/// The suffix of the file beside a URDF: `robot.urdf` → `robot.forewarn.toml`.
pub const BESIDE_SUFFIX: &str = ".forewarn.toml";

type Iso = Isometry3<f64>;

/// The TOML beside the URDF (see the module doc).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Beside {
    #[serde(default)]
    name: Option<String>,
    source: String,
    base: BaseSpec,
    tool: ToolSpec,
    #[serde(default)]
    plan: Option<PlanSpec>,
    stopping: StoppingData,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ToolSpec {
    #[serde(default)]
    link: Option<String>,
    tcp: Vec3,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanSpec {
    seed: Vec<f64>,
}

/// The file beside a URDF that holds its stopping data (`x.urdf` → `x.forewarn.toml`).
pub fn beside_path(urdf: &Path) -> PathBuf {
    let stem = urdf.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    urdf.with_file_name(format!("{stem}{BESIDE_SUFFIX}"))
}

fn err(path: &str, element: impl Into<String>, reason: impl Into<String>) -> RobotFileError {
    RobotFileError::Urdf { path: path.to_string(), element: element.into(), reason: reason.into() }
}

/// Loads `path` (a URDF) and the TOML beside it ([`beside_path`]); meshes are read relative to
/// the URDF's folder.
///
/// # Errors
/// [`RobotFileError`] naming the file and the element (joint, link, key) on any problem.
pub fn load(path: &Path) -> Result<RobotModel, RobotFileError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RobotFileError::Io { path: p.clone(), source })?;
    let beside = beside_path(path);
    let b = beside.display().to_string();
    let toml_text = match std::fs::read_to_string(&beside) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(err(
                &p,
                "stopping data",
                format!(
                    "{b} not found: a URDF robot needs its stopping data (and its mounting in the cell) in the TOML \
                     beside it; there is no default (docs/robots.md)"
                ),
            ));
        }
        Err(source) => return Err(RobotFileError::Io { path: b, source }),
    };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    from_strs(&text, &p, &toml_text, &b, Some(&dir))
}

/// Builds a robot from URDF text and the beside-TOML text; `origin` and `toml_origin` name them
/// in errors; `mesh_dir` is where relative mesh names are read (`None`: meshes are refused, as
/// for the robots built into the binary).
///
/// # Errors
/// As [`load`].
pub fn from_strs(
    urdf: &str,
    origin: &str,
    toml_text: &str,
    toml_origin: &str,
    mesh_dir: Option<&Path>,
) -> Result<RobotModel, RobotFileError> {
    let robot = urdf_rs::read_from_string(urdf)
        .map_err(|e| RobotFileError::Parse { path: origin.to_string(), message: e.to_string() })?;
    let beside: Beside =
        toml::from_str(toml_text).map_err(|e| RobotFileError::Parse { path: toml_origin.to_string(), message: e.to_string() })?;
    let tb = toml_origin;
    if beside.source.trim().is_empty() {
        return Err(super::invalid(tb, "source", "\"\"", "say where the robot's numbers come from"));
    }
    if beside.stopping.source.trim().is_empty() {
        return Err(super::invalid(
            tb,
            "stopping.source",
            "\"\"",
            "required: the measurement the table comes from, or a label saying it is assumed (conservative)",
        ));
    }
    if !is_finite3(&beside.base.xyz) || !is_finite3(&beside.base.rpy) {
        return Err(super::invalid(tb, "base", format!("{:?} {:?}", beside.base.xyz, beside.base.rpy), "must be finite"));
    }
    if !is_finite3(&beside.tool.tcp) {
        return Err(super::invalid(tb, "tool.tcp", format!("{:?}", beside.tool.tcp), "must be finite"));
    }
    let chain = reduce(&robot, beside.tool.link.as_deref(), origin)?;
    let n = chain.joints.len();
    let mut links = Vec::new();
    for l in &robot.links {
        let (k, m) = chain.attach[&l.name];
        let unnamed = l.collision.iter().filter(|c| c.name.as_deref().is_none_or(str::is_empty)).count();
        for (ci, c) in l.collision.iter().enumerate() {
            let name = match c.name.as_deref() {
                Some(s) if !s.is_empty() => s.to_string(),
                _ if unnamed > 1 => format!("{}#{ci}", l.name),
                _ => l.name.clone(),
            };
            let what = format!("link `{}` collision `{name}`", l.name);
            let g = iso_of(&c.origin);
            let cap = shape_capsule(&c.geometry, &g, mesh_dir, origin, &what)?;
            // Into the chain frame k.
            let a = m * Point3::from(Vector3::from(cap.a));
            let b = m * Point3::from(Vector3::from(cap.b));
            links.push(LinkSpec { name, frame: k, p0: [a.x, a.y, a.z], p1: [b.x, b.y, b.z], radius: cap.r });
        }
    }
    if links.is_empty() {
        return Err(err(origin, "collision", "no <collision> geometry: the hazard stage needs the robot's shapes"));
    }
    if links.len() > MAX_LINKS {
        return Err(err(
            origin,
            "collision",
            format!(
                "{} collision shapes ({}): at most {MAX_LINKS} link capsules; merge shapes of one link",
                links.len(),
                links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    let joints: Vec<JointSpec> = chain
        .joints
        .iter()
        .map(|j| JointSpec {
            name: j.name.clone(),
            a: 0.0,
            d: 0.0,
            alpha: 0.0,
            theta_offset: 0.0,
            min: j.lower,
            max: j.upper,
            max_velocity: j.velocity,
        })
        .collect();
    let plan_seed = match beside.plan {
        Some(p) => {
            if p.seed.len() != n || p.seed.iter().any(|x| !x.is_finite()) {
                return Err(super::invalid(
                    tb,
                    "plan.seed",
                    format!("{:?}", p.seed),
                    &format!("need {n} finite angles (one per joint)"),
                ));
            }
            Some(p.seed)
        }
        None => None,
    };
    let mut fixed = [Frame::identity(); MAX_JOINTS];
    for (o, t) in fixed.iter_mut().zip(&chain.fixed) {
        *o = frame_of(t);
    }
    RobotModel::from_chain(
        super::ChainParts {
            name: beside.name.unwrap_or_else(|| robot.name.clone()),
            source: beside.source,
            base: Frame::from_xyz_rpy(beside.base.xyz, beside.base.rpy),
            pre: frame_of(&chain.pre),
            fixed,
            tcp: beside.tool.tcp,
            joints,
            links,
            stopping: beside.stopping,
            plan_seed,
        },
        tb,
    )
}

fn iso_of(p: &urdf_rs::Pose) -> Iso {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn frame_of(t: &Iso) -> Frame {
    let r: Matrix3<f64> = *t.rotation.to_rotation_matrix().matrix();
    Frame { r, t: t.translation.vector }
}

fn rotation_z_to(a: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::z(), a)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
}

struct ChainJoint {
    name: String,
    lower: f64,
    upper: f64,
    velocity: f64,
}

/// The URDF tree reduced to the chain form of the module doc.
struct Chain {
    pre: Iso,
    joints: Vec<ChainJoint>,
    fixed: Vec<Iso>,
    /// Link name → (frame index k, the link's frame in frame k).
    attach: HashMap<String, (usize, Iso)>,
}

fn reduce(robot: &urdf_rs::Robot, tip: Option<&str>, p: &str) -> Result<Chain, RobotFileError> {
    use urdf_rs::JointType as T;
    let mut links: HashMap<&str, usize> = HashMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if links.insert(l.name.as_str(), i).is_some() {
            return Err(err(p, format!("link `{}`", l.name), "defined twice"));
        }
    }
    let mut parent_of: HashMap<&str, usize> = HashMap::new();
    for (i, j) in robot.joints.iter().enumerate() {
        let what = format!("joint `{}`", j.name);
        match j.joint_type {
            T::Revolute | T::Continuous | T::Fixed => {}
            ref t => {
                return Err(err(
                    p,
                    what,
                    format!(
                        "type {}: only revolute, continuous and fixed joints are supported (the hazard stage's speed \
                         bound assumes revolute joints); make it fixed, with shapes that cover its travel",
                        format!("{t:?}").to_lowercase()
                    ),
                ));
            }
        }
        if let Some(m) = &j.mimic
            && j.joint_type != T::Fixed
        {
            return Err(err(p, what, format!("mimics joint `{}`: mimic joints are not supported", m.joint)));
        }
        for (role, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(l.as_str()) {
                return Err(err(p, what.clone(), format!("{role} link `{l}` is not defined")));
            }
        }
        if let Some(k) = parent_of.insert(j.child.link.as_str(), i) {
            return Err(err(
                p,
                format!("link `{}`", j.child.link),
                format!("the child of two joints (`{}`, `{}`): a URDF is a tree", robot.joints[k].name, j.name),
            ));
        }
    }
    let roots: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).filter(|n| !parent_of.contains_key(n)).collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => return Err(err(p, "links", "no root link: the joints form a loop")),
        many => {
            return Err(err(p, "links", format!("{} root links ({}): the robot must be one tree", many.len(), many.join(", "))));
        }
    };
    // The joints from a link up to the root (child → root order).
    let up = |l: &str| -> Result<Vec<usize>, RobotFileError> {
        let mut out = Vec::new();
        let mut cur = l;
        while let Some(&j) = parent_of.get(cur) {
            if out.len() > robot.joints.len() {
                return Err(err(p, format!("link `{l}`"), "the joints above it form a loop"));
            }
            out.push(j);
            cur = robot.joints[j].parent.link.as_str();
        }
        Ok(out)
    };
    let movable = |j: usize| robot.joints[j].joint_type != T::Fixed;
    let tip = match tip {
        Some(t) if links.contains_key(t) => t.to_string(),
        Some(t) => return Err(err(p, format!("tool link `{t}`"), "not a link of the URDF")),
        None => {
            // The child of the movable joint with the most movable joints above it.
            let mut best: Option<(usize, usize)> = None;
            for j in (0..robot.joints.len()).filter(|&j| movable(j)) {
                let depth = up(&robot.joints[j].child.link)?.into_iter().filter(|&k| movable(k)).count();
                if best.is_none_or(|(d, _)| depth > d) {
                    best = Some((depth, j));
                }
            }
            match best {
                Some((_, j)) => robot.joints[j].child.link.clone(),
                None => return Err(err(p, "joints", "no revolute or continuous joint")),
            }
        }
    };
    let mut path = up(&tip)?;
    path.reverse();
    let on_path: Vec<usize> = path.iter().copied().filter(|&j| movable(j)).collect();
    if let Some(j) = (0..robot.joints.len()).find(|&j| movable(j) && !on_path.contains(&j)) {
        return Err(err(
            p,
            format!("joint `{}`", robot.joints[j].name),
            format!(
                "not on the chain from the root link `{root}` to the tool link `{tip}`: one serial chain only (make it fixed)"
            ),
        ));
    }
    let n = on_path.len();
    if n == 0 || n > MAX_JOINTS {
        return Err(err(
            p,
            "joints",
            format!("{n} revolute/continuous joints from `{root}` to `{tip}`: need 1..={MAX_JOINTS} (the wire's joint capacity)"),
        ));
    }
    let mut joints = Vec::with_capacity(n);
    let mut axes = Vec::with_capacity(n);
    for &j in &on_path {
        let jt = &robot.joints[j];
        let what = format!("joint `{}`", jt.name);
        let a = Vector3::new(jt.axis.xyz[0], jt.axis.xyz[1], jt.axis.xyz[2]);
        let na = a.norm();
        if !(na.is_finite() && na > 1e-9) {
            return Err(err(p, what, format!("axis {:?} is not a direction", jt.axis.xyz.0)));
        }
        if !(is_finite3(&jt.origin.xyz.0) && is_finite3(&jt.origin.rpy.0)) {
            return Err(err(p, what, "origin must be finite"));
        }
        axes.push(rotation_z_to(&(a / na)));
        let continuous = jt.joint_type == T::Continuous;
        let (lower, upper) = if continuous { (f64::NEG_INFINITY, f64::INFINITY) } else { (jt.limit.lower, jt.limit.upper) };
        if !(continuous || (lower.is_finite() && upper.is_finite() && lower < upper)) {
            return Err(err(p, what, format!("<limit lower=\"{lower}\" upper=\"{upper}\">: need finite lower < upper")));
        }
        let v = jt.limit.velocity;
        if !(v.is_finite() && v > 0.0) {
            return Err(err(p, what, format!("<limit velocity=\"{v}\">: a velocity limit > 0 is required (rad/s)")));
        }
        joints.push(ChainJoint { name: jt.name.clone(), lower, upper, velocity: v });
    }
    // Every link: (movable joints above it, its frame in the child frame of the last of them,
    // or in the root's).
    let mut attach: HashMap<String, (usize, Iso)> = HashMap::with_capacity(robot.links.len());
    for l in &robot.links {
        let mut chain_up = up(&l.name)?;
        chain_up.reverse();
        let (mut k, mut x) = (0, Iso::identity());
        for j in chain_up {
            if movable(j) {
                k = on_path.iter().position(|&q| q == j).map_or(0, |i| i + 1);
                x = Iso::identity();
            } else {
                let o = &robot.joints[j].origin;
                if !(is_finite3(&o.xyz.0) && is_finite3(&o.rpy.0)) {
                    return Err(err(p, format!("joint `{}`", robot.joints[j].name), "origin must be finite"));
                }
                x *= iso_of(o);
            }
        }
        attach.insert(l.name.clone(), (k, x));
    }
    let axis_frame = |i: usize| Iso::from_parts(Translation3::identity(), axes[i]);
    // F_i = C_{i−1} · X_{parent} · O_i · A_i
    let joint_frame = |i: usize| -> Iso {
        let jt = &robot.joints[on_path[i]];
        attach[&jt.parent.link].1 * iso_of(&jt.origin) * axis_frame(i)
    };
    let pre = joint_frame(0);
    let mut fixed = Vec::with_capacity(n);
    for i in 0..n {
        let next = if i + 1 < n { joint_frame(i + 1) } else { attach[&tip].1 };
        fixed.push(axis_frame(i).inverse() * next);
    }
    if attach[&tip].0 != n {
        return Err(err(p, format!("tool link `{tip}`"), "not below the last joint of the chain"));
    }
    // The links' frames in the chain's frames: k = 0: P⁻¹ · X; k ≥ 1: T_{k−1}⁻¹ · A_{k−1}⁻¹ · X.
    for (k, x) in attach.values_mut() {
        *x = if *k == 0 { pre.inverse() * *x } else { fixed[*k - 1].inverse() * axis_frame(*k - 1).inverse() * *x };
    }
    Ok(Chain { pre, joints, fixed, attach })
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The capsule of one collision element in its link's frame (`g`: the element's origin).
fn shape_capsule(
    geom: &urdf_rs::Geometry,
    g: &Iso,
    mesh_dir: Option<&Path>,
    p: &str,
    what: &str,
) -> Result<Capsule, RobotFileError> {
    use urdf_rs::Geometry as G;
    let at = |x: f64, y: f64, z: f64| -> Vec3 {
        let v = g * Point3::new(x, y, z);
        [v.x, v.y, v.z]
    };
    if !(is_finite3(&g.translation.vector.into()) && g.rotation.coords.iter().all(|c| c.is_finite())) {
        return Err(err(p, what, "origin must be finite"));
    }
    match geom {
        G::Cylinder { radius, length } | G::Capsule { radius, length } => {
            if !(positive(*radius) && length.is_finite() && *length >= 0.0) {
                return Err(err(p, what, format!("radius {radius}, length {length}: need radius > 0, length >= 0")));
            }
            Ok(Capsule { a: at(0.0, 0.0, -length / 2.0), b: at(0.0, 0.0, length / 2.0), r: *radius })
        }
        G::Sphere { radius } => {
            if !positive(*radius) {
                return Err(err(p, what, format!("radius {radius}: need > 0")));
            }
            let c = at(0.0, 0.0, 0.0);
            Ok(Capsule { a: c, b: c, r: *radius })
        }
        G::Box { size } => {
            let s = size.0;
            if !s.iter().all(|x| x.is_finite() && *x >= 0.0) || s.iter().all(|x| *x == 0.0) {
                return Err(err(p, what, format!("box size {s:?}: need finite sizes >= 0, not all zero")));
            }
            let k = (0..3).max_by(|&i, &j| s[i].total_cmp(&s[j])).unwrap_or(0);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let r = (0.5 * s[i]).hypot(0.5 * s[j]);
            let mut e = [0.0; 3];
            e[k] = 0.5 * s[k];
            // A flat box (two sizes zero) still needs a radius > 0: 1 µm.
            Ok(Capsule { a: at(-e[0], -e[1], -e[2]), b: at(e[0], e[1], e[2]), r: r.max(1e-6) })
        }
        G::Mesh { filename, scale } => {
            let Some(dir) = mesh_dir else {
                return Err(err(
                    p,
                    what,
                    format!("mesh `{filename}`: meshes are read beside a URDF file, not in a built-in robot"),
                ));
            };
            let file = resolve_mesh(filename, dir).ok_or_else(|| {
                err(p, what, format!("mesh `{filename}` not found (looked beside {} and in the folders above it)", dir.display()))
            })?;
            let sc = scale.as_ref().map_or([1.0; 3], |s| s.0);
            if !sc.iter().all(|x| x.is_finite() && *x != 0.0) {
                return Err(err(p, what, format!("mesh scale {sc:?}: need finite, non-zero factors")));
            }
            let verts = read_mesh_vertices(&file).map_err(|e| err(p, what, format!("mesh {}: {e}", file.display())))?;
            let pts: Vec<Vec3> = verts.iter().map(|v| at(v[0] * sc[0], v[1] * sc[1], v[2] * sc[2])).collect();
            bounding_capsule(&pts)
                .ok_or_else(|| err(p, what, format!("mesh {}: no vertices, or a vertex that is not finite", file.display())))
        }
    }
}

/// Where a URDF mesh name points: relative → beside the URDF; `file://` → absolute;
/// `package://PKG/rest` → `rest` or `PKG/rest` in the URDF's folder or a folder above it.
fn resolve_mesh(name: &str, dir: &Path) -> Option<PathBuf> {
    if let Some(abs) = name.strip_prefix("file://") {
        let p = PathBuf::from(abs);
        return p.is_file().then_some(p);
    }
    if let Some(rest) = name.strip_prefix("package://") {
        let (pkg, tail) = rest.split_once('/')?;
        for d in dir.ancestors() {
            for cand in [d.join(tail), d.join(pkg).join(tail)] {
                if cand.is_file() {
                    return Some(cand);
                }
            }
        }
        return None;
    }
    if name.contains("://") {
        return None;
    }
    let p = dir.join(name);
    p.is_file().then_some(p)
}

/// The vertices of an STL (binary or ASCII, `stl_io`) or OBJ (`tobj`) file, in its units.
fn read_mesh_vertices(file: &Path) -> Result<Vec<[f64; 3]>, String> {
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "stl" => {
            let mut f = std::fs::File::open(file).map_err(|e| e.to_string())?;
            let mesh = stl_io::read_stl(&mut f).map_err(|e| e.to_string())?;
            Ok(mesh.vertices.iter().map(|v| [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])]).collect())
        }
        "obj" => {
            let opts = tobj::LoadOptions { single_index: false, triangulate: false, ..Default::default() };
            // Materials are not needed (and their files may be absent): only the positions.
            let (models, _materials) = tobj::load_obj(file, &opts).map_err(|e| e.to_string())?;
            Ok(models
                .iter()
                .flat_map(|m| m.mesh.positions.chunks_exact(3).map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])]))
                .collect())
        }
        _ => Err(format!("unsupported mesh format `.{ext}` (STL and OBJ are read; convert DAE or other formats to STL)")),
    }
}

/// Smallest circle containing 2-D points (Welzl's algorithm, iterative, in a fixed pseudo-random
/// order: expected linear time whatever the mesh's vertex order). Centre and radius; the radius
/// is only used to choose the capsule, the final radius is measured.
fn enclosing_circle(pts: &mut [[f64; 2]]) -> ([f64; 2], f64) {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    for i in (1..pts.len()).rev() {
        s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let j = ((s >> 33) % (i as u64 + 1)) as usize;
        pts.swap(i, j);
    }
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let inside = |c: ([f64; 2], f64), q: [f64; 2]| d(c.0, q) <= c.1 * (1.0 + 1e-12) + 1e-15;
    let two = |a: [f64; 2], b: [f64; 2]| {
        let c = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        (c, d(a, c).max(d(b, c)))
    };
    let three = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        let (bx, by, cx, cy) = (b[0] - a[0], b[1] - a[1], c[0] - a[0], c[1] - a[1]);
        let den = 2.0 * (bx * cy - by * cx);
        if den.abs() > 1e-18 {
            let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
            let o = [a[0] + (cy * b2 - by * c2) / den, a[1] + (bx * c2 - cx * b2) / den];
            let r = d(o, a).max(d(o, b)).max(d(o, c));
            if r.is_finite() {
                return (o, r);
            }
        }
        // Collinear: the circle of the widest pair.
        [two(a, b), two(a, c), two(b, c)].into_iter().fold(two(a, b), |m, k| if k.1 > m.1 { k } else { m })
    };
    let mut c = (pts[0], 0.0);
    for i in 1..pts.len() {
        if inside(c, pts[i]) {
            continue;
        }
        c = (pts[i], 0.0);
        for j in 0..i {
            if inside(c, pts[j]) {
                continue;
            }
            c = two(pts[i], pts[j]);
            for k in 0..j {
                if !inside(c, pts[k]) {
                    c = three(pts[i], pts[j], pts[k]);
                }
            }
        }
    }
    c
}

/// A capsule around `pts` with its axis along the unit vector `d`: the axis through the centre
/// of the projection's smallest circle (radius r), the shortest segment for that radius (a point
/// at axial t and distance ρ from the axis is inside when the segment reaches t ∓ √(r² − ρ²)).
fn capsule_along(pts: &[Vec3], d: Vector3<f64>) -> Capsule {
    let helper = if d.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = d.cross(&helper).normalize();
    let v = d.cross(&u);
    let pv = |p: &Vec3| Vector3::new(p[0], p[1], p[2]);
    let mut flat: Vec<[f64; 2]> = pts.iter().map(|p| [pv(p).dot(&u), pv(p).dot(&v)]).collect();
    let (c2, r) = enclosing_circle(&mut flat);
    let (mut end, mut start) = (f64::NEG_INFINITY, f64::INFINITY);
    for p in pts {
        let x = pv(p);
        let t = x.dot(&d);
        let rho2 = (x.dot(&u) - c2[0]).powi(2) + (x.dot(&v) - c2[1]).powi(2);
        let s = (r * r - rho2).max(0.0).sqrt();
        end = end.max(t - s);
        start = start.min(t + s);
    }
    let (t0, t1) = if start <= end { (start, end) } else { (0.5 * (start + end), 0.5 * (start + end)) };
    let axis = u * c2[0] + v * c2[1];
    let a = axis + d * t0;
    let b = axis + d * t1;
    Capsule { a: [a.x, a.y, a.z], b: [b.x, b.y, b.z], r }
}

/// A capsule containing every point of `pts` (a mesh's vertices): of the candidate axes — the
/// principal axes of the points, the coordinate axes and the direction of a far pair — the one
/// whose capsule ([`capsule_along`]) has the least volume. Its radius is then **measured**: the
/// largest point–segment distance of any point, plus 1 nm for rounding, so every point is inside
/// by construction, and so is every triangle between them (a capsule is convex). `None` for no
/// points or a non-finite one. Cost: O(points) per candidate axis (expected), 7 axes.
pub fn bounding_capsule(pts: &[Vec3]) -> Option<Capsule> {
    if pts.is_empty() || !pts.iter().all(is_finite3) {
        return None;
    }
    let pv = |p: &Vec3| Vector3::new(p[0], p[1], p[2]);
    let mean = pts.iter().map(pv).sum::<Vector3<f64>>() / pts.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in pts {
        let q = pv(p) - mean;
        cov += q * q.transpose();
    }
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut axes: Vec<Vector3<f64>> = (0..3).map(|k| eig.eigenvectors.column(k).into_owned()).collect();
    axes.extend([Vector3::x(), Vector3::y(), Vector3::z()]);
    let far = |from: Vector3<f64>| pts.iter().map(pv).max_by(|a, b| (a - from).norm().total_cmp(&(b - from).norm()));
    if let Some(a) = far(pv(&pts[0]))
        && let Some(b) = far(a)
        && (b - a).norm() > 0.0
    {
        axes.push((b - a).normalize());
    }
    let measured = |c: &Capsule| pts.iter().map(|p| dist_point_segment(p, &c.a, &c.b)).fold(c.r, f64::max);
    let mut best: Option<(Capsule, f64)> = None;
    for d in axes {
        let l = d.norm();
        if !(l.is_finite() && l > 0.5) {
            continue;
        }
        let mut c = capsule_along(pts, d / l);
        c.r = measured(&c);
        let len = crate::geom::dist3(&c.a, &c.b);
        let vol = c.r * c.r * (len + 4.0 / 3.0 * c.r);
        if best.as_ref().is_none_or(|(_, v)| vol < *v) {
            best = Some((c, vol));
        }
    }
    let (mut c, _) = best?;
    c.r = measured(&c) + 1e-9;
    c.r.is_finite().then_some(c)
}
