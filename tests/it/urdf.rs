//! Robots from URDF (`forewarn::robot::urdf`): the bundled UR5e against the DH file, the
//! chain form the hazard stage relies on (joint axes, distance bounds) for every bundled robot,
//! the mesh bounding capsule, and the refusals that name the element.

use std::path::{Path, PathBuf};

use forewarn::geom::{Vec3, dist_point_segment, dist3};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::rng::Rng;
use forewarn::robot::urdf::bounding_capsule;
use forewarn::robot::{Capsule, Frame, MAX_JOINTS, MAX_LINKS, RobotModel};

use crate::common;

const BUILTINS: [&str; 3] = ["builtin:ur5e", "builtin:panda", "builtin:ur10e"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn load(spec: &str) -> RobotModel {
    RobotModel::load(Path::new(spec)).unwrap_or_else(|e| panic!("{spec}: {e}"))
}

fn random_q(m: &RobotModel, rng: &mut Rng) -> [f64; MAX_JOINTS] {
    let mut q = [0.0; MAX_JOINTS];
    for (j, js) in m.joints.iter().enumerate() {
        let (lo, hi) = (js.min.max(-2.0 * std::f64::consts::PI), js.max.min(2.0 * std::f64::consts::PI));
        q[j] = rng.uniform(lo, hi);
    }
    q
}

fn t3(f: &Frame) -> Vec3 {
    [f.t.x, f.t.y, f.t.z]
}

#[test]
fn ur5e_urdf_agrees_with_the_dh_file_over_10000_random_configurations() {
    let urdf = load("builtin:ur5e");
    let dh = load(&root().join("models/robots/ur5e.toml").display().to_string());
    assert_eq!((urdf.dof(), urdf.n_links()), (dh.dof(), dh.n_links()));
    let mut rng = Rng::new(20261224);
    let (mut fa, mut fb) = ([Frame::identity(); MAX_JOINTS + 1], [Frame::identity(); MAX_JOINTS + 1]);
    let (mut ca, mut cb) = ([Capsule::default(); MAX_LINKS], [Capsule::default(); MAX_LINKS]);
    let (mut worst_flange, mut worst_rot, mut worst_axis, mut worst_caps): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..10_000 {
        let q = random_q(&dh, &mut rng);
        urdf.frames_into(&q, &mut fa);
        dh.frames_into(&q, &mut fb);
        // the flange (URDF tool0, DH frame 6): position and orientation
        worst_flange = worst_flange.max(dist3(&t3(&fa[6]), &t3(&fb[6])));
        worst_rot = worst_rot.max((fa[6].r - fb[6].r).abs().max());
        worst_flange = worst_flange.max(dist3(&urdf.tcp_position(&q), &dh.tcp_position(&q)));
        // each joint's axis: the z axis of frame j through its origin, in both models
        for j in 0..6 {
            let (za, zb) = (fa[j].r.column(2), fb[j].r.column(2));
            worst_axis = worst_axis.max((za - zb).norm());
            let w = fa[j].t - fb[j].t;
            worst_axis = worst_axis.max((w - zb * w.dot(&zb)).norm());
        }
        // the link capsules: the same shapes, written in the URDF's link frames
        urdf.capsules_into(&q, &mut ca);
        dh.capsules_into(&q, &mut cb);
        for l in 0..dh.n_links() {
            worst_caps = worst_caps.max(dist3(&ca[l].a, &cb[l].a)).max(dist3(&ca[l].b, &cb[l].b)).max((ca[l].r - cb[l].r).abs());
        }
    }
    eprintln!(
        "UR5e URDF vs DH over 10000 configurations: flange/TCP {worst_flange:.2e} m, rotation {worst_rot:.2e}, axes {worst_axis:.2e}, capsules {worst_caps:.2e} m"
    );
    assert!(worst_flange < 1e-4, "flange {worst_flange} m");
    assert!(worst_rot < 1e-6 && worst_axis < 1e-6 && worst_caps < 1e-4, "{worst_rot} {worst_axis} {worst_caps}");
    for (a, b) in urdf.links.iter().zip(&dh.links) {
        assert_eq!(a.name, b.name);
    }
    for (a, b) in urdf.joints.iter().zip(&dh.joints) {
        assert_eq!((a.min, a.max, a.max_velocity), (b.min, b.max, b.max_velocity), "{}", a.name);
    }
    assert_eq!(urdf.stopping, dh.stopping);
}

/// The hazard stage's premises for every bundled robot: joint j turns the links it carries
/// about the z axis of frame j through its origin (finite differences of the capsule ends
/// against `Σ q̇_j z_j × (x − o_j)`), and `rho(l, j)` bounds every link end's distance to that
/// origin.
#[test]
fn every_bundled_robot_has_the_chain_form_the_hazard_bound_needs() {
    let mut rng = Rng::new(7);
    for spec in BUILTINS {
        let m = load(spec);
        let n = m.dof();
        let mut f = [Frame::identity(); MAX_JOINTS + 1];
        let (mut c0, mut c1) = ([Capsule::default(); MAX_LINKS], [Capsule::default(); MAX_LINKS]);
        for _ in 0..300 {
            let q = random_q(&m, &mut rng);
            m.frames_into(&q, &mut f);
            m.capsules_into(&q, &mut c0);
            for (l, link) in m.links.iter().enumerate() {
                for x in [c0[l].a, c0[l].b] {
                    for j in 0..link.frame {
                        let d = dist3(&x, &t3(&f[j]));
                        assert!(d <= m.rho(l, j) + 1e-12, "{spec} link {l} joint {j}: {d} > {}", m.rho(l, j));
                    }
                }
            }
            let h = 1e-6;
            for j in 0..n {
                let mut qh = q;
                qh[j] += h;
                m.capsules_into(&qh, &mut c1);
                let z = f[j].r.column(2);
                for (l, link) in m.links.iter().enumerate() {
                    for (x0, x1) in [(c0[l].a, c1[l].a), (c0[l].b, c1[l].b)] {
                        let fd = nalgebra::Vector3::new(x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]) / h;
                        let w = nalgebra::Vector3::new(x0[0], x0[1], x0[2]) - f[j].t;
                        let want = if j < link.frame { z.cross(&w) } else { nalgebra::Vector3::zeros() };
                        assert!((fd - want).norm() < 1e-5, "{spec} link {l} joint {j}: {fd:?} vs {want:?}");
                    }
                }
            }
        }
    }
}

#[test]
fn bundled_robots_have_their_published_shape_and_plan() {
    let ur10e = load("builtin:ur10e");
    let panda = load("builtin:panda");
    assert_eq!((ur10e.dof(), panda.dof()), (6, 7));
    assert!(panda.n_links() > 8 && panda.n_links() <= MAX_LINKS, "the Panda with its hand: {} links", panda.n_links());
    // zero pose, by hand from the published numbers (relative to the base, in the cell frame)
    let rel = |m: &RobotModel, q: &[f64]| {
        let p = m.tcp_position(q);
        [p[0] - m.base.t.x, p[1] - m.base.t.y, p[2] - m.base.t.z]
    };
    // UR10e: tool0 at (a2 + a3, -(d4 + d6), d1 - d5) in the controller's base frame (the cell's
    // axes), plus the 0.15 m tool along -y
    let want = [-0.6127 - 0.57155, -0.17415 - 0.11655 - 0.15, 0.1807 - 0.11985];
    let got = rel(&ur10e, &[0.0; 6]);
    assert!(dist3(&got, &want) < 1e-9, "{got:?} vs {want:?}");
    // Panda: flange at (a7, 0, d1 + d3 + d5 - d_F), pointing down; the hand's TCP 0.1034 m lower
    let got = rel(&panda, &[0.0; 7]);
    let want = [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107 - 0.1034];
    assert!(dist3(&got, &want) < 1e-9, "{got:?} vs {want:?}");
    // limits and velocities are the URDF's
    assert_eq!((panda.joints[3].min, panda.joints[3].max, panda.joints[6].max_velocity), (-3.0718, -0.0698, 2.61));
    assert_eq!((ur10e.joints[0].max_velocity, ur10e.joints[5].max_velocity), (2.0943951023931953, std::f64::consts::PI));
    // each reaches the cell's pick and hand-over points with its tool down
    for spec in BUILTINS {
        let m = load(spec);
        let s = PickPlaceSettings::default();
        let plan = pick_and_place(&m, &s).unwrap_or_else(|e| panic!("{spec}: {e}"));
        let mut f = [Frame::identity(); MAX_JOINTS + 1];
        for (name, q, _) in &plan.keyframes {
            m.frames_into(q, &mut f);
            assert!(f[m.dof()].r[(2, 2)] < -0.999, "{spec} {name}: tool not down");
            assert!(m.within_limits(q, 0.0), "{spec} {name}: {q:?}");
        }
        let tcp = m.tcp_position(&plan.keyframes[1].1);
        assert!(dist3(&tcp, &s.pick) < 1e-6, "{spec}: pick at {tcp:?}");
        assert!(!m.stopping.source.is_empty() && !m.source.is_empty());
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, text).unwrap();
    p
}

const BESIDE: &str = r#"
source = "test"
[base]
xyz = [0.0, 0.0, 0.0]
[tool]
tcp = [0.0, 0.0, 0.0]
[stopping]
category = 1
source = "assumed for the test"
[[stopping.rows]]
speed_fraction = 1.0
time_s = 0.5
angle_rad = [0.5, 0.5]
"#;

fn two_joint_urdf(extra_links: &str, extra_joints: &str, link2_collision: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="base"><collision><geometry><cylinder radius="0.1" length="0.2"/></geometry></collision></link>
  <link name="l1"><collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.05" length="0.4"/></geometry></collision></link>
  <link name="l2">{link2_collision}</link>
  {extra_links}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="2"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.4 0 0" rpy="0.3 0.2 0.1"/><axis xyz="1 1 0"/>
    <limit velocity="3"/></joint>
  {extra_joints}
</robot>"#
    )
}

fn load_err(dir: &Path, name: &str, urdf: &str, beside: &str) -> String {
    let p = write(dir, &format!("{name}.urdf"), urdf);
    write(dir, &format!("{name}.forewarn.toml"), beside);
    match RobotModel::load(&p) {
        Ok(_) => panic!("{name}: loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn unsupported_joints_and_missing_data_are_refused_naming_the_element() {
    let dir = common::scratch("urdf_refusals");
    let sphere = r#"<collision><geometry><sphere radius="0.04"/></geometry></collision>"#;
    // a well-formed two-joint robot loads (revolute + continuous, axis not along z)
    let p = write(&dir, "ok.urdf", &two_joint_urdf("", "", sphere));
    write(&dir, "ok.forewarn.toml", BESIDE);
    let m = RobotModel::load(&p).expect("two-joint robot");
    assert_eq!((m.dof(), m.n_links(), m.joints[1].min), (2, 3, f64::NEG_INFINITY));
    assert!(m.within_limits(&[0.0, 100.0], 0.0), "a continuous joint has no position limit");
    for (kind, extra) in [("prismatic", r#"<limit lower="0" upper="0.04" velocity="0.2"/>"#), ("floating", ""), ("planar", "")] {
        let j = format!(
            r#"<joint name="finger_{kind}" type="{kind}"><parent link="l2"/><child link="f"/><axis xyz="0 1 0"/>{extra}</joint>"#
        );
        let e = load_err(&dir, kind, &two_joint_urdf(r#"<link name="f"/>"#, &j, sphere), BESIDE);
        assert!(e.contains(&format!("finger_{kind}")) && e.contains(kind) && e.contains("revolute"), "{e}");
    }
    // a movable joint off the chain to the tool
    let j = r#"<joint name="side" type="revolute"><parent link="l1"/><child link="s"/><limit lower="-1" upper="1" velocity="1"/></joint>"#;
    let e = load_err(&dir, "branch", &two_joint_urdf(r#"<link name="s"/>"#, j, sphere), BESIDE);
    assert!(e.contains("side") && e.contains("chain"), "{e}");
    // no velocity limit, no position limits on a revolute joint
    let e = load_err(&dir, "novel", &two_joint_urdf("", "", sphere).replace(r#"<limit velocity="3"/>"#, ""), BESIDE);
    assert!(e.contains("`j2`") && e.contains("velocity"), "{e}");
    let e = load_err(&dir, "nolim", &two_joint_urdf("", "", sphere).replace(r#"lower="-2" upper="2" "#, ""), BESIDE);
    assert!(e.contains("`j1`") && e.contains("lower"), "{e}");
    // more joints than the wire carries
    let mut links = String::new();
    let mut joints = String::new();
    for i in 0..8 {
        links.push_str(&format!(r#"<link name="x{i}"/>"#));
        let parent = if i == 0 { "l2".to_string() } else { format!("x{}", i - 1) };
        joints.push_str(&format!(
            r#"<joint name="k{i}" type="revolute"><parent link="{parent}"/><child link="x{i}"/><limit lower="-1" upper="1" velocity="1"/></joint>"#
        ));
    }
    let e = load_err(&dir, "many", &two_joint_urdf(&links, &joints, sphere), BESIDE);
    assert!(e.contains("10 revolute") && e.contains(&format!("{MAX_JOINTS}")), "{e}");
    // stopping data: required beside the URDF, with its source
    let p = write(&dir, "alone.urdf", &two_joint_urdf("", "", sphere));
    let e = RobotModel::load(&p).unwrap_err().to_string();
    assert!(e.contains("alone.forewarn.toml") && e.contains("stopping"), "{e}");
    let e = load_err(&dir, "nosource", &two_joint_urdf("", "", sphere), &BESIDE.replace("assumed for the test", ""));
    assert!(e.contains("stopping.source"), "{e}");
    let e = load_err(&dir, "nostop", &two_joint_urdf("", "", sphere), BESIDE.split("[stopping]").next().unwrap());
    assert!(e.contains("stopping"), "{e}");
    let e = load_err(&dir, "rows", &two_joint_urdf("", "", sphere), &BESIDE.replace("[0.5, 0.5]", "[0.5]"));
    assert!(e.contains("angle_rad"), "{e}");
    let e = load_err(&dir, "unknown", &two_joint_urdf("", "", sphere), &format!("bogus = 1\n{BESIDE}"));
    assert!(e.contains("bogus"), "{e}");
    // a mesh that is not there, and a format that is not read
    let mesh = |f: &str| format!(r#"<collision><geometry><mesh filename="{f}"/></geometry></collision>"#);
    let e = load_err(&dir, "nomesh", &two_joint_urdf("", "", &mesh("missing.stl")), BESIDE);
    assert!(e.contains("missing.stl") && e.contains("`l2`"), "{e}");
    write(&dir, "m.dae", "<COLLADA/>");
    let e = load_err(&dir, "dae", &two_joint_urdf("", "", &mesh("m.dae")), BESIDE);
    assert!(e.contains("dae") && e.contains("STL"), "{e}");
    // not XML at all: an error, not a panic
    let e = load_err(&dir, "garbage", "<robot name=", BESIDE);
    assert!(e.contains("garbage.urdf"), "{e}");
    // the bundled names and an unknown one
    let e = RobotModel::load(Path::new("builtin:kuka")).unwrap_err().to_string();
    assert!(e.contains("builtin:panda") && e.contains("builtin:ur10e"), "{e}");
}

/// An irregular closed-ish mesh: a noisy ellipsoid, points on it plus a few spikes.
fn blob(rng: &mut Rng) -> Vec<Vec3> {
    let mut v = Vec::new();
    for i in 0..40 {
        for k in 0..24 {
            let th = std::f64::consts::PI * (i as f64 + 0.5) / 40.0;
            let ph = std::f64::consts::TAU * k as f64 / 24.0;
            let s = 1.0 + 0.15 * rng.uniform(-1.0, 1.0);
            v.push([60.0 * s * th.sin() * ph.cos(), 25.0 * s * th.sin() * ph.sin(), 140.0 * s * th.cos() + 10.0]);
        }
    }
    v.push([0.0, 90.0, 0.0]);
    v.push([-70.0, -10.0, 160.0]);
    v.push([20.0, -40.0, -150.0]);
    v
}

fn stl_text(v: &[Vec3]) -> String {
    let mut s = String::from("solid blob\n");
    for t in v.chunks(3).filter(|t| t.len() == 3) {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for p in t {
            s.push_str(&format!("   vertex {} {} {}\n", p[0] as f32, p[1] as f32, p[2] as f32));
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid blob\n");
    s
}

fn obj_text(v: &[Vec3]) -> String {
    let mut s = String::new();
    for p in v {
        s.push_str(&format!("v {} {} {}\n", p[0] as f32, p[1] as f32, p[2] as f32));
    }
    for i in (0..v.len() - 2).step_by(3) {
        s.push_str(&format!("f {} {} {}\n", i + 1, i + 2, i + 3));
    }
    s
}

#[test]
fn mesh_bounding_capsules_contain_every_vertex() {
    let mut rng = Rng::new(99);
    // the algorithm alone: clouds from needles to slabs, and a cylinder (its capsule is tight)
    for k in 0..60 {
        let sc = [rng.uniform(1e-4, 0.5), rng.uniform(1e-4, 0.3), rng.uniform(1e-4, 0.1)];
        let pts: Vec<Vec3> = (0..(5 + 29 * k))
            .map(|_| [rng.uniform(-sc[0], sc[0]), rng.uniform(-sc[1], sc[1]) + 1.0, rng.uniform(-sc[2], sc[2])])
            .collect();
        let c = bounding_capsule(&pts).expect("capsule");
        for p in &pts {
            assert!(dist_point_segment(p, &c.a, &c.b) <= c.r, "cloud {k}: a vertex outside");
        }
    }
    let cyl: Vec<Vec3> = (0..4000)
        .map(|i| {
            let a = i as f64 * 0.7;
            [0.3 + 0.05 * a.cos(), 0.05 * a.sin(), (i % 97) as f64 / 96.0 * 0.4 - 0.2]
        })
        .collect();
    let c = bounding_capsule(&cyl).unwrap();
    assert!((c.r - 0.05).abs() < 1e-6 && dist3(&c.a, &c.b) <= 0.4 + 1e-6, "{c:?}");
    assert!(bounding_capsule(&[]).is_none() && bounding_capsule(&[[f64::NAN, 0.0, 0.0]]).is_none());

    // through the loader: an STL in mm (scale 0.001) and an OBJ by package:// on a two-joint arm
    let dir = common::scratch("urdf_mesh");
    let v_stl = blob(&mut rng);
    let v_obj = blob(&mut rng);
    write(&dir, "robot/meshes/blob.stl", &stl_text(&v_stl));
    write(&dir, "robot/meshes/blob.obj", &obj_text(&v_obj));
    let stl = r#"<collision name="stl"><origin xyz="0.1 0.02 -0.03" rpy="0.4 -0.2 1.1"/><geometry><mesh filename="meshes/blob.stl" scale="0.001 0.001 0.001"/></geometry></collision>"#;
    let obj = r#"<collision name="obj"><origin xyz="0 0 0.05"/><geometry><mesh filename="package://robot_description/meshes/blob.obj" scale="0.001 0.002 0.001"/></geometry></collision>"#;
    let urdf = two_joint_urdf("", "", &format!("{stl}{obj}"));
    let p = write(&dir, "robot/urdf/arm.urdf", &urdf.replace("meshes/blob.stl", "../meshes/blob.stl"));
    write(&dir, "robot/urdf/arm.forewarn.toml", BESIDE);
    let m = RobotModel::load(&p).expect("mesh robot");
    assert_eq!(m.n_links(), 4);
    // the vertices in the arm's last link frame, by an independent chain: base → j1 (y axis,
    // z 0.3) → j2 (origin 0.4 x, rpy 0.3 0.2 0.1, axis (1,1,0)/√2) → the collision origin
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
    let iso = |x: [f64; 3], r: [f64; 3]| {
        Isometry3::from_parts(Translation3::new(x[0], x[1], x[2]), UnitQuaternion::from_euler_angles(r[0], r[1], r[2]))
    };
    let mut caps = [Capsule::default(); MAX_LINKS];
    let mut worst: f64 = f64::NEG_INFINITY;
    for _ in 0..200 {
        let q = [rng.uniform(-2.0, 2.0), rng.uniform(-6.0, 6.0)];
        m.capsules_into(&q, &mut caps);
        let l2 = iso([0.0, 0.0, 0.3], [0.0; 3])
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), q[0])
            * iso([0.4, 0.0, 0.0], [0.3, 0.2, 0.1])
            * UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(1.0, 1.0, 0.0)), q[1]);
        for (cap, g, s, verts) in [
            (&caps[2], iso([0.1, 0.02, -0.03], [0.4, -0.2, 1.1]), [0.001, 0.001, 0.001], &v_stl),
            (&caps[3], iso([0.0, 0.0, 0.05], [0.0; 3]), [0.001, 0.002, 0.001], &v_obj),
        ] {
            for v in verts.iter() {
                let w = l2
                    * g
                    * Point3::new(f64::from(v[0] as f32) * s[0], f64::from(v[1] as f32) * s[1], f64::from(v[2] as f32) * s[2]);
                let d = dist_point_segment(&[w.x, w.y, w.z], &cap.a, &cap.b) - cap.r;
                worst = worst.max(d);
                assert!(d <= 0.0, "a vertex {d} m outside its capsule");
            }
        }
    }
    eprintln!("mesh capsules: the farthest vertex is {:.2e} m inside the surface", -worst);
}

#[test]
fn cli_takes_the_bundled_robots() {
    for spec in BUILTINS {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_forewarn"))
            .args(["run", "--check-config", "--robot-model", spec])
            .current_dir(root())
            .output()
            .expect("run forewarn");
        let t = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success() && t.contains("configuration OK") && t.contains(spec), "{spec}: {t}");
    }
}
