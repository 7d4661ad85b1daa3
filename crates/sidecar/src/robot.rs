//! Robot model: description file, forward kinematics, link capsules, swept-volume bounds and
//! stopping data.
//!
//! Input → output: a TOML robot description (`models/robots/*.toml`), or a URDF with the small
//! TOML beside it ([`urdf`], `models/robots/*.urdf`) → [`RobotModel`]; joint
//! positions → world frames ([`RobotModel::frames_into`]) and link capsules
//! ([`RobotModel::capsules_into`]). Called by [`crate::hazard`] (per robot state), by
//! `forewarn_tools::plan` (pick-and-place plans for tests and `robot-sim`), by `forewarn_tools::follower` (the reference
//! control loop that obeys the hazard flags) and by the demo. Loading
//! allocates; every per-frame function writes into caller storage and allocates nothing. One
//! forward-kinematics pass is O(joints) 3×3 products (≈ 0.2 µs for six joints).
//!
//! # File format
//! ```toml
//! name = "UR5e"
//! source = "where the numbers come from"
//! convention = "dh"            # standard Denavit–Hartenberg: Rz(θ+θ0)·Tz(d)·Tx(a)·Rx(α)
//! [base]                        # robot base in the cell frame
//! xyz = [0.0, 1.75, 0.90]
//! rpy = [0.0, 0.0, 0.0]         # roll, pitch, yaw (rad), applied as Rz(yaw)·Ry(pitch)·Rx(roll)
//! [tool]
//! tcp = [0.0, 0.0, 0.15]        # tool centre point in the flange frame (last joint frame)
//! [[joints]]                    # one table per revolute joint, base → flange
//! name = "shoulder_pan"
//! a = 0.0                       # m
//! d = 0.1625                    # m
//! alpha = 1.5707963267948966    # rad
//! theta_offset = 0.0            # rad, added to q
//! min = -6.2832                 # rad
//! max = 6.2832                  # rad
//! max_velocity = 3.1416         # rad/s
//! [[links]]                     # one capsule per link, rigid in frame `frame`
//! name = "upper_arm"
//! frame = 2                     # 0 = base frame, i = frame after joint i
//! p0 = [0.425, 0.0, 0.138]      # m, in that frame
//! p1 = [0.0, 0.0, 0.138]
//! radius = 0.075                # m
//! [stopping]                    # ISO 10218-1 / EN 60204-1 stop data
//! category = 1
//! source = "..."
//! [[stopping.rows]]             # looked up by the fraction of the joint speed limit
//! speed_fraction = 1.0          # rows cover speeds up to this fraction of max_velocity
//! time_s = 0.55                 # stopping time
//! angle_rad = [0.75, ...]       # stopping angle per joint
//! ```
//! Unknown keys are errors; every error names the file, the key and the value.
//!
//! # Robots from URDF
//! [`urdf`] reduces a URDF's chain of revolute joints to the same form: `F_0 = base · P`,
//! `F_{i+1} = F_i · Rz(q_i) · T_i` with fixed frames `P`, `T_i` (a DH row is the special case
//! `T_i = Tz(d)·Tx(a)·Rx(α)`), so frame `i` has joint i's axis as its z axis through its origin,
//! as a DH frame does, and everything below holds with `|T_i.t|` in place of `√(a_i² + d_i²)`.
//! Such a model's [`JointSpec`]s carry the limits and velocities with `a = d = α = 0`.
//!
//! # Swept-volume bound (why it is conservative)
//! Let `x` be a point rigidly attached to link frame `k`, and let the joints move along a
//! joint-space path `q(s)` that is piecewise linear (the plan's interpolation). The world
//! velocity of `x` is `dx/ds = Σ_{j<k} q̇_j(s) · z_j × (x − o_j)` (z_j, o_j: axis and a point of
//! revolute joint j). Hence `|dx/ds| ≤ Σ_j |q̇_j| · |x − o_j|`. The distance `|x − o_j|` is
//! bounded independently of the configuration: from joint j's frame to frame k the translation
//! is a chain of DH offsets `Tz(d_i)·Tx(a_i)` (length `√(a_i² + d_i²)` each, rotations do not
//! change lengths), so `|x − o_j| ≤ ρ_j(x) := Σ_{i=j}^{k−1} √(a_i² + d_i²) + |x_local|`. The
//! path length of `x` between two configurations of the path is therefore at most
//! `L = Σ_segments Σ_j |Δq_j| ρ_j`. Every point the link's segment passes through lies within
//! `max(L_before, L_after)` of the same point at any chosen intermediate configuration `c_m`,
//! and `|x_local| ≤ max(|p0|, |p1|)` on the segment (the norm is convex). A capsule is the
//! segment ⊕ a ball of radius r, and a ball is invariant under rotation, so the swept capsule is
//! the swept segment ⊕ ball(r). So: **the swept volume over an interval lies inside the link's
//! capsule at `c_m` with radius `r + max(L_before, L_after)`** ([`RobotModel::path_bound`]).
//! Tested by dense sampling of intermediate configurations in `tests/it/hazard.rs` and below.
//!
//! The stopping volume uses the same bound with a joint box: if each joint can still move at
//! most `e_j` (reaction travel `|q̇_j|·T_r` plus its stopping angle) in either direction, every
//! link point stays within `Σ_j e_j ρ_j` of where it is now.
//!
//! # Link shapes
//! Each `[[links]]` table is one capsule, rigid in its frame. The decision works on the capsules
//! in the cell frame in f64 ([`Capsule`], [`RobotModel::capsules_into`]); the same links as
//! parry3d values are [`RobotModel::link_shapes`] (a [`parry3d::shape::Capsule`] in the link's
//! own frame, from the file) with their poses as arguments ([`RobotModel::link_pose`], f32).
//!
//! Convex hulls (`ConvexPolyhedron` from points) are not offered: the bound above holds for any
//! point set (with `|x_local|` the largest vertex norm), but the hazard stage would need a
//! proven lower bound of the limb cone–hull distance (parry's GJK in f32 is not one; the
//! separating-axis gap `min n·y − max n·x` along a direction GJK proposes, with both support
//! functions in f64, would be), hull-aware closest points for the link's speed toward the person,
//! and boxes of the inflated hull. The bundled UR5e's links are close to cylinders, which
//! capsules fit; a robot that needs hulls is the reason to add all three.

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

pub use crate::geom::Capsule;
use crate::geom::{Vec3, is_finite3, norm3};
use crate::wire::MAX_ROBOT_JOINTS;

pub mod urdf;

/// Maximum number of joints of a [`RobotModel`] (the wire limit).
pub const MAX_JOINTS: usize = MAX_ROBOT_JOINTS;
/// Maximum number of link capsules of a [`RobotModel`] (a Franka Panda with its hand has 12;
/// the hazard flags' `links` mask has 32 bits).
pub const MAX_LINKS: usize = 16;

/// A rigid frame: rotation and translation (world ← local).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation matrix.
    pub r: Matrix3<f64>,
    /// Translation, m.
    pub t: Vector3<f64>,
}

impl Frame {
    /// The identity frame.
    pub fn identity() -> Self {
        Self { r: Matrix3::identity(), t: Vector3::zeros() }
    }
    /// `self · other`.
    #[inline]
    pub fn compose(&self, other: &Frame) -> Frame {
        Frame { r: self.r * other.r, t: self.r * other.t + self.t }
    }
    /// Maps a local point to the parent frame.
    #[inline]
    pub fn apply(&self, p: &Vec3) -> Vec3 {
        let v = self.r * Vector3::new(p[0], p[1], p[2]) + self.t;
        [v.x, v.y, v.z]
    }
    /// The frame as a parry3d pose (f32; the rotation as the quaternion of the f32 matrix).
    pub fn to_parry(&self) -> parry3d::math::Pose {
        use parry3d::math::{Matrix, Rotation, Vector};
        let col = |c: usize| Vector::new(self.r[(0, c)] as f32, self.r[(1, c)] as f32, self.r[(2, c)] as f32);
        let rot = Rotation::from_mat3(&Matrix::from_cols(col(0), col(1), col(2)));
        parry3d::math::Pose::from_parts(Vector::new(self.t.x as f32, self.t.y as f32, self.t.z as f32), rot)
    }
    /// From translation and roll-pitch-yaw (Rz(yaw)·Ry(pitch)·Rx(roll)).
    pub fn from_xyz_rpy(xyz: Vec3, rpy: Vec3) -> Self {
        let r = nalgebra::Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Frame { r: *r.matrix(), t: Vector3::new(xyz[0], xyz[1], xyz[2]) }
    }
    /// Standard DH transform Rz(θ)·Tz(d)·Tx(a)·Rx(α).
    #[inline]
    pub fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Frame {
        let (sa, ca) = alpha.sin_cos();
        Self::dh_sc(theta, d, a, sa, ca)
    }
    /// `Rz(θ) · t`: a rotation about z followed by a fixed frame (one step of a URDF chain).
    #[inline]
    pub fn rz_then(theta: f64, t: &Frame) -> Frame {
        let (s, c) = theta.sin_cos();
        let (r, v) = (&t.r, &t.t);
        Frame {
            r: Matrix3::new(
                c * r[(0, 0)] - s * r[(1, 0)],
                c * r[(0, 1)] - s * r[(1, 1)],
                c * r[(0, 2)] - s * r[(1, 2)],
                s * r[(0, 0)] + c * r[(1, 0)],
                s * r[(0, 1)] + c * r[(1, 1)],
                s * r[(0, 2)] + c * r[(1, 2)],
                r[(2, 0)],
                r[(2, 1)],
                r[(2, 2)],
            ),
            t: Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z),
        }
    }
    /// [`Frame::dh`] with sin α and cos α given.
    #[inline]
    pub fn dh_sc(theta: f64, d: f64, a: f64, sa: f64, ca: f64) -> Frame {
        let (st, ct) = theta.sin_cos();
        Frame { r: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca), t: Vector3::new(a * ct, a * st, d) }
    }
}

/// One revolute joint (standard DH row plus limits).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Name.
    pub name: String,
    /// DH link length a, m.
    pub a: f64,
    /// DH link offset d, m.
    pub d: f64,
    /// DH twist α, rad.
    pub alpha: f64,
    /// Offset added to the joint position, rad.
    #[serde(default)]
    pub theta_offset: f64,
    /// Lower limit, rad.
    pub min: f64,
    /// Upper limit, rad.
    pub max: f64,
    /// Velocity limit, rad/s.
    pub max_velocity: f64,
}

/// One link capsule, rigid in a kinematic frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Name.
    pub name: String,
    /// Frame index: 0 = base, i = frame after joint i.
    pub frame: usize,
    /// Segment start in that frame, m.
    pub p0: Vec3,
    /// Segment end in that frame, m.
    pub p1: Vec3,
    /// Capsule radius, m.
    pub radius: f64,
}

/// One row of the stopping table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopRow {
    /// This row covers speeds up to this fraction of the joint velocity limits.
    pub speed_fraction: f64,
    /// Stopping time, s.
    pub time_s: f64,
    /// Stopping angle per joint, rad.
    pub angle_rad: Vec<f64>,
}

/// Stopping data per ISO 10218-1 Annex B / EN 60204-1 stop category.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoppingData {
    /// Stop category (0, 1 or 2).
    pub category: u8,
    /// Where the numbers come from.
    #[serde(default)]
    pub source: String,
    /// Payload the rows hold for, kg.
    #[serde(default)]
    pub payload_kg: f64,
    /// Rows in increasing `speed_fraction`, with times and angles that never fall.
    pub rows: Vec<StopRow>,
    /// Time from a stop request being in force to the deceleration starting, s: below the
    /// lowest row, the stop is this onset plus the table's weakest deceleration
    /// ([`RobotModel::stopping_at`]). Default [`DEFAULT_STOP_ONSET_S`].
    #[serde(default = "default_onset")]
    pub onset_s: f64,
}

/// Default stop onset, s: the brake engagement time a collaborative-robot maker adds to its
/// STOP 1 stopping time to get the complete stop (Pilz PRBT, "System Description Service
/// Robotics Modules" 1004870-EN-05, §4.12: t_complete = t_STOP1 + t_brake, t_brake = 80 ms).
/// Used below the lowest row of a stopping table as the time before any deceleration.
pub const DEFAULT_STOP_ONSET_S: f64 = 0.08;

fn default_onset() -> f64 {
    DEFAULT_STOP_ONSET_S
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct BaseSpec {
    xyz: Vec3,
    #[serde(default)]
    rpy: Vec3,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ToolSpec {
    tcp: Vec3,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    name: String,
    #[serde(default)]
    source: String,
    convention: String,
    base: BaseSpec,
    tool: ToolSpec,
    joints: Vec<JointSpec>,
    links: Vec<LinkSpec>,
    stopping: StoppingData,
}

/// Errors loading a robot description.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotFileError {
    /// The file could not be read.
    #[error("robot file {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax or schema error (the message names line, column and key).
    #[error("robot file {path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// The parser's message.
        message: String,
    },
    /// An element of a URDF is unsupported or inconsistent ([`urdf`]).
    #[error("robot file {path}: {element}: {reason}")]
    Urdf {
        /// File.
        path: String,
        /// The joint, link or part named (`joint \`panda_finger_joint1\``).
        element: String,
        /// What is wrong.
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("robot file {path}: key `{key}` = {value}: {reason}")]
    Invalid {
        /// File.
        path: String,
        /// Key (dotted path).
        key: String,
        /// Offending value.
        value: String,
        /// What is wrong.
        reason: String,
    },
}

/// A loaded robot: kinematic chain, link capsules, limits, stopping data, derived bounds.
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// Robot name.
    pub name: String,
    /// Where the parameters come from.
    pub source: String,
    /// Base frame in the cell frame.
    pub base: Frame,
    /// Tool centre point in the flange frame, m.
    pub tcp: Vec3,
    /// Joints, base → flange.
    pub joints: Vec<JointSpec>,
    /// Link capsules.
    pub links: Vec<LinkSpec>,
    /// Stopping data.
    pub stopping: StoppingData,
    /// Seed of the inverse kinematics of the cell's pick-and-place plan, one angle per joint,
    /// the first added to the target's bearing from the base (a URDF robot's `[plan] seed`);
    /// `None`: the plan's UR-style seed.
    pub plan_seed: Option<Vec<f64>>,
    /// How the joint frames are built.
    kin: Kinematics,
    /// The links as parry3d capsules in their own frames (see the module doc).
    link_shapes: Vec<parry3d::shape::Capsule>,
    /// `rho[l][j]`: configuration-independent bound on the distance from any point of link l's
    /// segment to joint j's axis origin (0 when joint j does not move link l).
    rho: [[f64; MAX_JOINTS]; MAX_LINKS],
    /// (sin α, cos α) per joint.
    sc_alpha: [(f64, f64); MAX_JOINTS],
    /// The table's weakest deceleration, fraction of the velocity limits per s, after the onset
    /// ([`RobotModel::stop_deceleration`]).
    stop_decel: f64,
    /// Per joint, the table's weakest angular deceleration, rad/s².
    stop_alpha: [f64; MAX_JOINTS],
}

/// The joint frames: DH rows, or a URDF chain reduced to fixed frames (module doc).
// One per robot model, read at every forward kinematics: inline, not boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Kinematics {
    /// `F_{i+1} = F_i · DH(q_i + θ0_i, d_i, a_i, α_i)`, `F_0 = base`.
    Dh,
    /// `F_0 = base · pre`, `F_{i+1} = F_i · Rz(q_i) · fixed[i]`.
    Chain {
        /// Root link → frame of the first joint's axis.
        pre: Frame,
        /// Axis frame of joint i (after its rotation) → axis frame of joint i+1 (the last: the
        /// tool link).
        fixed: [Frame; MAX_JOINTS],
    },
}

/// A URDF robot reduced to the chain form ([`urdf`] builds it).
pub(crate) struct ChainParts {
    pub(crate) name: String,
    pub(crate) source: String,
    pub(crate) base: Frame,
    pub(crate) pre: Frame,
    pub(crate) fixed: [Frame; MAX_JOINTS],
    pub(crate) tcp: Vec3,
    pub(crate) joints: Vec<JointSpec>,
    pub(crate) links: Vec<LinkSpec>,
    pub(crate) stopping: StoppingData,
    pub(crate) plan_seed: Option<Vec<f64>>,
}

/// What both description formats give, before the common checks.
struct Parts {
    name: String,
    source: String,
    base: Frame,
    tcp: Vec3,
    joints: Vec<JointSpec>,
    links: Vec<LinkSpec>,
    stopping: StoppingData,
    plan_seed: Option<Vec<f64>>,
    kin: Kinematics,
    /// Per joint, the length of the translation from its frame to the next (`√(a² + d²)`).
    steps: Vec<f64>,
}

/// The stopping table's checks (rows rising in speed, time and every angle; the onset below the
/// lowest row's time; full speed covered) for a robot of `n` joints, file `p`.
fn check_stopping(s: &StoppingData, n: usize, p: &str) -> Result<(), RobotFileError> {
    if s.category > 2 {
        return Err(invalid(p, "stopping.category", s.category, "must be 0, 1 or 2"));
    }
    if s.rows.is_empty() {
        return Err(invalid(p, "stopping.rows", 0, "need at least one row"));
    }
    let mut last = 0.0;
    for (i, r) in s.rows.iter().enumerate() {
        if !(r.speed_fraction.is_finite() && r.speed_fraction > last) {
            return Err(invalid(p, format!("stopping.rows[{i}].speed_fraction"), r.speed_fraction, "must increase and be > 0"));
        }
        last = r.speed_fraction;
        if !(r.time_s.is_finite() && r.time_s >= 0.0) {
            return Err(invalid(p, format!("stopping.rows[{i}].time_s"), r.time_s, "must be >= 0"));
        }
        if i > 0 && r.time_s < s.rows[i - 1].time_s {
            return Err(invalid(p, format!("stopping.rows[{i}].time_s"), r.time_s, "must not fall as the speed rises"));
        }
        if r.angle_rad.len() != n || r.angle_rad.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err(invalid(
                p,
                format!("stopping.rows[{i}].angle_rad"),
                format!("{:?}", r.angle_rad),
                "need one finite angle >= 0 per joint",
            ));
        }
        if i > 0 && r.angle_rad.iter().zip(&s.rows[i - 1].angle_rad).any(|(a, b)| a < b) {
            return Err(invalid(
                p,
                format!("stopping.rows[{i}].angle_rad"),
                format!("{:?}", r.angle_rad),
                "no angle may fall as the speed rises",
            ));
        }
    }
    if !(s.onset_s.is_finite() && s.onset_s >= 0.0 && s.onset_s < s.rows[0].time_s.max(f64::MIN_POSITIVE)) {
        return Err(invalid(p, "stopping.onset_s", s.onset_s, "must be >= 0 and below the lowest row's time"));
    }
    if last < 1.0 {
        return Err(invalid(p, "stopping.rows[-1].speed_fraction", last, "the last row must cover full speed (>= 1.0)"));
    }
    Ok(())
}

fn invalid(path: &str, key: impl Into<String>, value: impl std::fmt::Display, reason: &str) -> RobotFileError {
    RobotFileError::Invalid { path: path.to_string(), key: key.into(), value: value.to_string(), reason: reason.to_string() }
}

/// The smallest deceleration of any row after the onset (fraction/s, `min_k f_k / (T_k −
/// t_on)`, see [`RobotModel::stop_deceleration`]) and each joint's smallest angular
/// deceleration over the rows after the onset (`v_k² / 2(θ_k − v_k t_on)`, rad/s²; 0 for a
/// joint whose rows leave no room for the onset: its angles below the lowest row are then the
/// lowest row's).
fn weakest_decelerations(s: &StoppingData, joints: &[JointSpec]) -> (f64, [f64; MAX_JOINTS]) {
    let t_on = s.onset_s;
    let mut a = f64::INFINITY;
    for r in &s.rows {
        let dt = r.time_s - t_on;
        if dt > 0.0 {
            a = a.min(r.speed_fraction.min(1.0) / dt);
        }
    }
    let mut alpha = [f64::INFINITY; MAX_JOINTS];
    for r in &s.rows {
        for (j, (th, js)) in r.angle_rad.iter().zip(joints).enumerate().take(MAX_JOINTS) {
            let v = r.speed_fraction.min(1.0) * js.max_velocity;
            let room = th - v * t_on;
            alpha[j] = if room > 0.0 { alpha[j].min(v * v / (2.0 * room)) } else { 0.0 };
        }
    }
    for x in alpha.iter_mut() {
        if !x.is_finite() {
            *x = 0.0;
        }
    }
    (if a.is_finite() { a } else { 0.0 }, alpha)
}

impl RobotModel {
    /// Loads and validates a robot description file.
    ///
    /// # Errors
    /// [`RobotFileError`] naming the file, key and value on any read, syntax or range error.
    ///
    /// `path` may also be [`crate::assets::BUILTIN_ROBOT`] (the UR5e DH file built into the
    /// binary; [`DEFAULT_ROBOT_FILE`] falls back to it when absent from the working directory),
    /// a URDF robot built into the binary (`builtin:ur5e`, `builtin:panda`, `builtin:ur10e`,
    /// [`crate::assets::BUILTIN_URDF_ROBOTS`]) or a path ending in `.urdf` ([`urdf::load`]: the
    /// URDF and the `.forewarn.toml` beside it).
    pub fn load(path: &Path) -> Result<Self, RobotFileError> {
        if let Some(b) = path.to_str().and_then(crate::assets::urdf_robot) {
            return urdf::from_strs(b.urdf, b.spec, b.beside, &format!("{} ({})", b.spec, b.beside_file), None);
        }
        match crate::assets::robot(path) {
            Ok(crate::assets::Source::Builtin { spec, data }) => return Self::from_toml_str(data, spec),
            Ok(crate::assets::Source::File) => {}
            Err(e) => {
                return Err(RobotFileError::Parse {
                    path: e.spec,
                    message: format!("no such built-in file (known: {})", e.known),
                });
            }
        }
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf")) {
            return urdf::load(path);
        }
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| RobotFileError::Io { path: p.clone(), source })?;
        Self::from_toml_str(&text, &p)
    }

    /// Parses a description from TOML text; `origin` names it in errors.
    ///
    /// # Errors
    /// As [`RobotModel::load`].
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, RobotFileError> {
        let f: RobotFile =
            toml::from_str(text).map_err(|e| RobotFileError::Parse { path: origin.to_string(), message: e.to_string() })?;
        Self::validate(f, origin)
    }

    fn validate(f: RobotFile, p: &str) -> Result<Self, RobotFileError> {
        if f.convention != "dh" {
            return Err(invalid(p, "convention", &f.convention, "only \"dh\" (standard Denavit-Hartenberg) is supported"));
        }
        let n = f.joints.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(invalid(p, "joints", n, "need 1..=8 joints"));
        }
        if !is_finite3(&f.base.xyz) || !is_finite3(&f.base.rpy) {
            return Err(invalid(p, "base", format!("{:?} {:?}", f.base.xyz, f.base.rpy), "must be finite"));
        }
        if !is_finite3(&f.tool.tcp) {
            return Err(invalid(p, "tool.tcp", format!("{:?}", f.tool.tcp), "must be finite"));
        }
        for (i, j) in f.joints.iter().enumerate() {
            let k = |s: &str| format!("joints[{i}].{s}");
            for (name, v) in [("a", j.a), ("d", j.d), ("alpha", j.alpha), ("theta_offset", j.theta_offset)] {
                if !v.is_finite() {
                    return Err(invalid(p, k(name), v, "must be finite"));
                }
            }
            if !(j.min.is_finite() && j.max.is_finite() && j.min < j.max) {
                return Err(invalid(p, k("min/max"), format!("{}..{}", j.min, j.max), "need finite min < max"));
            }
            if !(j.max_velocity.is_finite() && j.max_velocity > 0.0) {
                return Err(invalid(p, k("max_velocity"), j.max_velocity, "must be > 0"));
            }
        }
        let steps = f.joints.iter().map(|js| (js.a * js.a + js.d * js.d).sqrt()).collect();
        Self::assemble(
            Parts {
                name: f.name,
                source: f.source,
                base: Frame::from_xyz_rpy(f.base.xyz, f.base.rpy),
                tcp: f.tool.tcp,
                joints: f.joints,
                links: f.links,
                stopping: f.stopping,
                plan_seed: None,
                kin: Kinematics::Dh,
                steps,
            },
            p,
        )
    }

    /// A URDF robot in the chain form ([`urdf`]); `p` names the file in errors.
    pub(crate) fn from_chain(c: ChainParts, p: &str) -> Result<Self, RobotFileError> {
        let n = c.joints.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(invalid(p, "joints", n, "need 1..=8 joints"));
        }
        for (i, j) in c.joints.iter().enumerate() {
            if !(j.min < j.max && !j.min.is_nan() && !j.max.is_nan()) {
                return Err(invalid(p, format!("joints[{i}].min/max"), format!("{}..{}", j.min, j.max), "need min < max"));
            }
            if !(j.max_velocity.is_finite() && j.max_velocity > 0.0) {
                return Err(invalid(p, format!("joints[{i}].max_velocity"), j.max_velocity, "must be > 0"));
            }
        }
        let finite = |f: &Frame| f.r.iter().chain(f.t.iter()).all(|x| x.is_finite());
        if !c.fixed.iter().chain([&c.pre, &c.base]).all(finite) || !is_finite3(&c.tcp) {
            return Err(invalid(p, "base/tool/joint origins", "a non-finite value", "must be finite"));
        }
        let steps = c.fixed[..n].iter().map(|t| t.t.norm()).collect();
        Self::assemble(
            Parts {
                name: c.name,
                source: c.source,
                base: c.base,
                tcp: c.tcp,
                joints: c.joints,
                links: c.links,
                stopping: c.stopping,
                plan_seed: c.plan_seed,
                kin: Kinematics::Chain { pre: c.pre, fixed: c.fixed },
                steps,
            },
            p,
        )
    }

    /// The checks and derived bounds both formats share: links, stopping data, `ρ`.
    fn assemble(f: Parts, p: &str) -> Result<Self, RobotFileError> {
        let n = f.joints.len();
        if f.links.is_empty() || f.links.len() > MAX_LINKS {
            return Err(invalid(p, "links", f.links.len(), &format!("need 1..={MAX_LINKS} links")));
        }
        for (i, l) in f.links.iter().enumerate() {
            if l.frame > n {
                return Err(invalid(p, format!("links[{i}].frame"), l.frame, "frame index beyond the last joint"));
            }
            if !is_finite3(&l.p0) || !is_finite3(&l.p1) {
                return Err(invalid(p, format!("links[{i}].p0/p1"), format!("{:?} {:?}", l.p0, l.p1), "must be finite"));
            }
            if !(l.radius.is_finite() && l.radius > 0.0) {
                return Err(invalid(p, format!("links[{i}].radius"), l.radius, "must be > 0"));
            }
        }
        check_stopping(&f.stopping, n, p)?;
        let mut rho = [[0.0; MAX_JOINTS]; MAX_LINKS];
        for (li, l) in f.links.iter().enumerate() {
            let local = norm3(&l.p0).max(norm3(&l.p1));
            for j in 0..l.frame {
                let chain: f64 = f.steps[j..l.frame].iter().sum();
                rho[li][j] = chain + local;
            }
        }
        let mut sc_alpha = [(0.0, 1.0); MAX_JOINTS];
        for (o, j) in sc_alpha.iter_mut().zip(f.joints.iter()) {
            *o = j.alpha.sin_cos();
        }
        let link_shapes = f
            .links
            .iter()
            .map(|l| {
                parry3d::shape::Capsule::new(
                    crate::geom::to_parry_vector(&l.p0),
                    crate::geom::to_parry_vector(&l.p1),
                    crate::geom::f32_up(l.radius),
                )
            })
            .collect();
        let (stop_decel, stop_alpha) = weakest_decelerations(&f.stopping, &f.joints);
        Ok(Self {
            link_shapes,
            sc_alpha,
            stop_decel,
            stop_alpha,
            name: f.name,
            source: f.source,
            base: f.base,
            tcp: f.tcp,
            joints: f.joints,
            links: f.links,
            stopping: f.stopping,
            plan_seed: f.plan_seed,
            kin: f.kin,
            rho,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Number of link capsules.
    pub fn n_links(&self) -> usize {
        self.links.len()
    }

    /// Distance bound `ρ_j` of link `l` to joint `j` (see the module doc); 0 out of range.
    pub fn rho(&self, link: usize, joint: usize) -> f64 {
        self.rho.get(link).and_then(|r| r.get(joint)).copied().unwrap_or(0.0)
    }

    /// World frames: `out[0]` = base (a URDF robot: the frame of the first joint's axis),
    /// `out[i]` = frame after joint i; joint i turns about the z axis of `out[i]` through its
    /// origin, and `out[dof()]` is the flange (URDF: the tool link). Uses the first `dof()`
    /// entries of `q` (missing entries read as 0).
    ///
    /// # Allocation
    /// None.
    pub fn frames_into(&self, q: &[f64], out: &mut [Frame; MAX_JOINTS + 1]) {
        if let Kinematics::Chain { pre, fixed } = &self.kin {
            out[0] = self.base.compose(pre);
            for (i, t) in fixed.iter().enumerate().take(self.joints.len().min(MAX_JOINTS)) {
                let qi = q.get(i).copied().unwrap_or(0.0);
                out[i + 1] = out[i].compose(&Frame::rz_then(qi, t));
            }
            return;
        }
        out[0] = self.base;
        for (i, j) in self.joints.iter().enumerate().take(MAX_JOINTS) {
            let qi = q.get(i).copied().unwrap_or(0.0);
            let (sa, ca) = self.sc_alpha[i];
            out[i + 1] = out[i].compose(&Frame::dh_sc(qi + j.theta_offset, j.d, j.a, sa, ca));
        }
    }

    /// The links as parry3d shapes, each in its own link frame (`links[l].frame`), f32: put
    /// shape `l` at [`RobotModel::link_pose`] in a parry scene. Same geometry as
    /// [`RobotModel::capsules_into`] up to f32 rounding.
    pub fn link_shapes(&self) -> &[parry3d::shape::Capsule] {
        &self.link_shapes
    }

    /// Pose of link `l`'s shape in the cell frame, from already computed frames (identity for
    /// an index beyond the links).
    pub fn link_pose(&self, frames: &[Frame; MAX_JOINTS + 1], l: usize) -> parry3d::math::Pose {
        match self.links.get(l) {
            Some(link) => frames[link.frame.min(MAX_JOINTS)].to_parry(),
            None => parry3d::math::Pose::IDENTITY,
        }
    }

    /// Link capsules in the cell frame from already computed frames.
    ///
    /// # Allocation
    /// None.
    pub fn capsules_from_frames(&self, frames: &[Frame; MAX_JOINTS + 1], out: &mut [Capsule; MAX_LINKS]) {
        for (l, o) in self.links.iter().zip(out.iter_mut()) {
            let f = &frames[l.frame.min(MAX_JOINTS)];
            *o = Capsule { a: f.apply(&l.p0), b: f.apply(&l.p1), r: l.radius };
        }
    }

    /// Link capsules in the cell frame at joint positions `q`.
    ///
    /// # Allocation
    /// None.
    pub fn capsules_into(&self, q: &[f64], out: &mut [Capsule; MAX_LINKS]) {
        let mut frames = [Frame::identity(); MAX_JOINTS + 1];
        self.frames_into(q, &mut frames);
        self.capsules_from_frames(&frames, out);
    }

    /// Tool centre point in the cell frame.
    pub fn tcp_position(&self, q: &[f64]) -> Vec3 {
        let mut frames = [Frame::identity(); MAX_JOINTS + 1];
        self.frames_into(q, &mut frames);
        frames[self.dof().min(MAX_JOINTS)].apply(&self.tcp)
    }

    /// Upper bound on the path length of any point of link `link`'s segment while the joints
    /// move by `dq` (absolute joint travel per joint, summed over the path's linear pieces).
    #[inline]
    pub fn path_bound(&self, link: usize, dq_abs: &[f64]) -> f64 {
        let Some(r) = self.rho.get(link) else { return f64::INFINITY };
        r.iter().zip(dq_abs.iter()).map(|(a, b)| a * b).sum()
    }

    /// True when every joint of `q` is finite and within its limits widened by `tol` rad.
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        self.joints.iter().zip(q.iter()).all(|(j, &v)| v.is_finite() && v >= j.min - tol && v <= j.max + tol)
            && q.len() >= self.dof()
    }

    /// Stopping time (s) and per-joint stopping angles (rad) at `speed_fraction` of the velocity
    /// limits. From the lowest row up: the first row whose `speed_fraction` covers it (never
    /// interpolated down); above the last row, time grows linearly and angles quadratically with
    /// speed. Below the lowest row (a crawl), the stop is the onset `t_on` followed by the
    /// **smallest** deceleration of any row ([`RobotModel::stop_deceleration`]), never more than
    /// the lowest row: `T_s(f) = min(T_0, t_on + f / a)`, `θ_j(f) = min(θ_0,j, v_j t_on + v_j² /
    /// (2 α_j))` with `v_j = f · v_max,j` and `α_j` joint j's smallest deceleration over the rows
    /// (`v² / 2(θ − v t_on)` of each row). Both never fall as `f` rises (a test).
    ///
    /// # Allocation
    /// None.
    pub fn stopping_at(&self, speed_fraction: f64, angles: &mut [f64; MAX_JOINTS]) -> f64 {
        let f = if speed_fraction.is_finite() { speed_fraction.max(0.0) } else { f64::INFINITY };
        let rows = &self.stopping.rows;
        let Some(first) = rows.first() else {
            angles.fill(f64::INFINITY);
            return f64::INFINITY;
        };
        if f < first.speed_fraction {
            let t_on = self.stopping.onset_s;
            for (j, o) in angles.iter_mut().enumerate() {
                let (theta0, v) = match (first.angle_rad.get(j), self.joints.get(j)) {
                    (Some(a), Some(js)) => (*a, f * js.max_velocity),
                    _ => (0.0, 0.0),
                };
                let alpha = self.stop_alpha[j];
                let curve = if alpha > 0.0 { v * t_on + v * v / (2.0 * alpha) } else { theta0 };
                *o = theta0.min(curve);
            }
            let curve = if self.stop_decel > 0.0 { t_on + f / self.stop_decel } else { first.time_s };
            return first.time_s.min(curve);
        }
        let row = rows.iter().find(|r| r.speed_fraction >= f).or(rows.last());
        let Some(row) = row else {
            angles.fill(f64::INFINITY);
            return f64::INFINITY;
        };
        let scale = if f > row.speed_fraction { f / row.speed_fraction } else { 1.0 };
        for (o, a) in angles.iter_mut().zip(row.angle_rad.iter().chain(std::iter::repeat(&0.0))) {
            *o = a * scale * scale;
        }
        row.time_s * scale
    }

    /// The smallest deceleration of any row of the stopping table after the onset, in
    /// fractions of the velocity limits per second: `a = min_k f_k / (T_k − t_on)`. Below the
    /// lowest row the stop is the onset and then this deceleration ([`RobotModel::stopping_at`]).
    pub fn stop_deceleration(&self) -> f64 {
        self.stop_decel
    }

    /// The deceleration a robot whose speed is at most `f_hi` keeps at least once a slow-down
    /// is in force (the robot contract of the continuous speed law, [`crate::speed_law`]): the
    /// smallest the table allows at those speeds. Below the lowest row that is
    /// [`RobotModel::stop_deceleration`]; above it, the table is a step function (each row's
    /// time holds from just above the previous row's fraction), so each row reached adds
    /// `f_{k−1} / (T_k − t_on)`.
    pub fn slow_down_deceleration(&self, f_hi: f64) -> f64 {
        let t_on = self.stopping.onset_s;
        let mut a = self.stop_decel;
        for w in self.stopping.rows.windows(2) {
            if !(f_hi > w[0].speed_fraction) {
                break;
            }
            let dt = w[1].time_s - t_on;
            if dt > 0.0 {
                a = a.min(w[0].speed_fraction / dt);
            }
        }
        a
    }

    /// The stop onset `t_on`, s ([`StoppingData::onset_s`]).
    pub fn stop_onset_s(&self) -> f64 {
        self.stopping.onset_s
    }

    /// Fraction of the velocity limits used by `qd` (max over joints; NaN reads as +inf).
    pub fn speed_fraction(&self, qd: &[f64]) -> f64 {
        let mut f: f64 = 0.0;
        for (j, v) in self.joints.iter().zip(qd.iter()) {
            let r = v.abs() / j.max_velocity;
            if !r.is_finite() {
                return f64::INFINITY;
            }
            f = f.max(r);
        }
        f
    }
}

/// The default robot file of the project, relative to the project root (embedded in the
/// binary as [`crate::assets::BUILTIN_ROBOT`], used when the file is not in the working
/// directory).
pub const DEFAULT_ROBOT_FILE: &str = crate::assets::DEFAULT_ROBOT_FILE;

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn ur5e() -> RobotModel {
        let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(DEFAULT_ROBOT_FILE);
        RobotModel::load(&p).expect("ur5e loads")
    }

    #[test]
    fn ur5e_zero_pose_matches_published_dh() {
        let m = ur5e();
        assert_eq!(m.dof(), 6);
        // At q = 0 the DH chain gives, by hand: x = a2 + a3, y = -(d4 + d6), z = d1 - d5
        // (relative to the base, flange frame, no tool).
        let tcp0 = {
            let mut mm = m.clone();
            mm.tcp = [0.0; 3];
            mm.tcp_position(&[0.0; 6])
        };
        let rel = [tcp0[0] - m.base.t.x, tcp0[1] - m.base.t.y, tcp0[2] - m.base.t.z];
        let want = [-0.425 - 0.3922, -0.1333 - 0.0996, 0.1625 - 0.0997];
        for k in 0..3 {
            assert!((rel[k] - want[k]).abs() < 1e-9, "axis {k}: {} vs {}", rel[k], want[k]);
        }
    }

    #[test]
    fn bad_files_name_the_key() {
        let base =
            std::fs::read_to_string(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(DEFAULT_ROBOT_FILE)).unwrap();
        let bad = base.replacen("radius = 0.", "radius = -0.", 1);
        let e = RobotModel::from_toml_str(&bad, "x.toml").unwrap_err().to_string();
        assert!(e.contains("links[0].radius") && e.contains("x.toml"), "{e}");
        let bad = base.replacen("convention = \"dh\"", "convention = \"dh\"\nbogus = 1", 1);
        let e = RobotModel::from_toml_str(&bad, "y.toml").unwrap_err().to_string();
        assert!(e.contains("bogus") && e.contains("line"), "{e}");
    }

    #[test]
    fn stopping_lookup_never_interpolates_down() {
        let m = ur5e();
        let mut a = [0.0; MAX_JOINTS];
        let first = &m.stopping.rows[0];
        assert_eq!(m.stopping_at(first.speed_fraction, &mut a), first.time_s);
        let t_mid = m.stopping_at(first.speed_fraction + 1e-6, &mut a);
        assert_eq!(t_mid, m.stopping.rows[1].time_s);
        let t_over = m.stopping_at(2.0, &mut a);
        assert!(t_over > m.stopping.rows.last().unwrap().time_s);
        assert!(m.stopping_at(f64::NAN, &mut a).is_infinite());
    }

    #[test]
    fn stopping_time_and_angles_never_fall_as_the_speed_rises() {
        let m = ur5e();
        let (mut prev_t, mut prev_a) = (0.0, [0.0; MAX_JOINTS]);
        let mut a = [0.0; MAX_JOINTS];
        for i in 0..=3000 {
            let f = i as f64 * 0.0005;
            let t = m.stopping_at(f, &mut a);
            assert!(t >= prev_t, "T_s falls at f = {f}: {t} < {prev_t}");
            for j in 0..m.dof() {
                assert!(a[j] >= prev_a[j], "theta_{j} falls at f = {f}: {} < {}", a[j], prev_a[j]);
            }
            (prev_t, prev_a) = (t, a);
        }
    }

    #[test]
    fn below_the_lowest_row_the_stop_is_the_onset_and_the_weakest_deceleration() {
        let m = ur5e();
        let first = &m.stopping.rows[0];
        let t_on = m.stop_onset_s();
        let a_min = m.stop_deceleration();
        // every row is met by a robot that waits t_on and then decelerates at the slow-down
        // deceleration of its speed
        let mut a = [0.0; MAX_JOINTS];
        for i in 1..=1000 {
            let f = i as f64 * 0.001;
            assert!(m.stopping_at(f, &mut a) <= t_on + f / m.slow_down_deceleration(f) + 1e-12, "f = {f}");
        }
        assert!(m.slow_down_deceleration(0.9) < a_min && m.slow_down_deceleration(0.2) == a_min);
        // a crawl stops sooner than the lowest row says, never sooner than the onset
        let t = m.stopping_at(0.05, &mut a);
        assert!((t - (t_on + 0.05 / a_min)).abs() < 1e-12 && t < first.time_s && t > t_on, "{t}");
        assert_eq!(m.stopping_at(0.0, &mut a), t_on);
        assert!(a.iter().all(|x| *x == 0.0));
        // at standstill nothing travels; at the lowest row the curve meets the table
        let t0 = m.stopping_at(first.speed_fraction - 1e-9, &mut a);
        assert!(t0 <= first.time_s);
        for j in 0..m.dof() {
            assert!(a[j] <= first.angle_rad[j] + 1e-12);
        }
        // a table whose times fall is refused
        let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(DEFAULT_ROBOT_FILE);
        let text = std::fs::read_to_string(p).unwrap();
        let bad = text.replacen("time_s = 0.45", "time_s = 0.25", 1);
        let e = RobotModel::from_toml_str(&bad, "x.toml").unwrap_err().to_string();
        assert!(e.contains("time_s") && e.contains("fall"), "{e}");
    }

    #[test]
    fn rho_bounds_actual_distances_to_axes() {
        let m = ur5e();
        let mut frames = [Frame::identity(); MAX_JOINTS + 1];
        let mut rng = crate::rng::Rng::new(12345);
        let mut rnd = || rng.uniform(-1.0, 1.0);
        for _ in 0..500 {
            let q: Vec<f64> = (0..6).map(|_| rnd() * 3.2).collect();
            m.frames_into(&q, &mut frames);
            for (li, l) in m.links.iter().enumerate() {
                for p in [l.p0, l.p1] {
                    let x = frames[l.frame].apply(&p);
                    for j in 0..l.frame {
                        let o = frames[j].t;
                        let d = ((x[0] - o.x).powi(2) + (x[1] - o.y).powi(2) + (x[2] - o.z).powi(2)).sqrt();
                        assert!(d <= m.rho(li, j) + 1e-12, "link {li} joint {j}: {d} > {}", m.rho(li, j));
                    }
                }
            }
        }
    }
}
