//! Every distance query of the geometry kernel against parry3d's `query::distance` and against
//! brute-force sampling, and the parry3d values of the human and robot shapes against the f64
//! values the decision uses.
//!
//! Conventions:
//! * Sampling evaluates real points of both shapes, so each sampled distance is ≥ the true
//!   distance: a lower bound must never exceed the sampled minimum (1e-9 m for rounding), and
//!   an exact distance must also come within the sampling step's stated error of it.
//! * parry3d computes in f32. Where its answer is exact (ball–capsule and segment–segment: the
//!   closest-point formulas; ball–limb cone: our closed-form point query) it must agree with ours
//!   within `TOL_F32`; where it runs GJK (capsule–capsule, cone–capsule) its result is the norm
//!   of a point of the Minkowski difference, an upper bound, so ours must not exceed it by more
//!   than `TOL_F32`, and the test prints how far above ours it was.
//! * Scenes lie within 2 m of the origin: an f32 coordinate is then off by ≤ 1.2e-7 m, and
//!   parry's few f32 operations per query add errors of the same order; `TOL_F32` = 1e-5 m is
//!   ≥ 20× that.

use forewarn::collision::dist_cone_capsule;
use forewarn::geom::{
    self, Aabb, Capsule, Vec3, dist_point_segment, dist_segment_segment, dist3, from_parry_vector, lerp, to_parry_vector,
};
use forewarn::robot::{Frame, MAX_JOINTS, MAX_LINKS, RobotModel};
use forewarn::shapes::{LimbCone, Sphere};
use parry3d::math::{Pose, Vector};
use parry3d::query::{self, PointQuery};
use parry3d::shape::{Ball, Cuboid, Segment, Shape, SupportMap};

const TOL_F32: f64 = 1e-5;

/// The project's seeded stream ([`forewarn::rng::Rng`]) with the geometry tests' hard cases.
struct Rng(forewarn::rng::Rng);
impl Rng {
    fn new(seed: u64) -> Self {
        Rng(forewarn::rng::Rng::new(seed))
    }
    fn f(&mut self) -> f64 {
        self.0.unit()
    }
    /// A point in the cube [−s/2, s/2]³.
    fn v(&mut self, s: f64) -> Vec3 {
        self.0.cube(s)
    }
    /// A segment end, sometimes (nearly) parallel to or degenerate with respect to `p`, `q`.
    fn hard_pair(&mut self, i: usize, p: &Vec3, q: &Vec3, p2: &Vec3) -> Vec3 {
        match i % 6 {
            0 => {
                let d = geom::sub(*q, *p);
                [p2[0] + 0.7 * d[0], p2[1] + 0.7 * d[1] + 1e-9, p2[2] + 0.7 * d[2]]
            }
            1 => *p2,
            _ => self.v(2.0),
        }
    }
}

fn pose_at(p: &Vec3) -> Pose {
    Pose::from_translation(to_parry_vector(p))
}

fn parry_distance(pos1: &Pose, g1: &dyn Shape, pos2: &Pose, g2: &dyn Shape) -> f64 {
    query::distance(pos1, g1, pos2, g2).expect("supported pair").distance as f64
}

/// min over n + 1 samples of each segment of the sampled points' distance, and the sampling
/// error bound (half of each step).
fn sampled_seg_seg(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3, n: usize) -> (f64, f64) {
    let mut best = f64::INFINITY;
    for i in 0..=n {
        let a = lerp(*p1, *q1, i as f64 / n as f64);
        for k in 0..=n {
            best = best.min(dist3(&a, &lerp(*p2, *q2, k as f64 / n as f64)));
        }
    }
    (best, 0.5 * (dist3(p1, q1) + dist3(p2, q2)) / n as f64)
}

#[test]
fn ball_capsule_matches_parry_and_sampling() {
    let mut r = Rng::new(21);
    let mut worst = 0.0f64;
    for i in 0..2000 {
        let c = r.v(2.0);
        let rb = 0.2 * r.f();
        let a = r.v(2.0);
        let b = if i % 9 == 0 { a } else { r.v(2.0) };
        let cap = Capsule { a, b, r: 0.01 + 0.1 * r.f() };
        let ours = dist_point_segment(&c, &cap.a, &cap.b) - rb - cap.r;
        // parry: Ball vs Capsule goes through the capsule's exact point projection
        let theirs = parry_distance(&pose_at(&c), &Ball::new(rb as f32), &Pose::IDENTITY, &cap.to_parry());
        worst = worst.max((theirs - ours.max(0.0)).abs());
        assert!((theirs - ours.max(0.0)).abs() <= TOL_F32, "case {i}: parry {theirs} vs ours {ours}");
        // sampling the segment
        let n = 2000;
        let s = (0..=n).map(|k| dist3(&c, &lerp(a, b, k as f64 / n as f64))).fold(f64::INFINITY, f64::min);
        let err = 0.5 * dist3(&a, &b) / n as f64;
        let d = ours + rb + cap.r;
        assert!(d <= s + 1e-9 && d >= s - err - 1e-9, "case {i}: {d} vs sampled {s} ± {err}");
    }
    println!("ball–capsule: largest |parry − ours| {worst:.2e} m");
}

#[test]
fn segment_segment_matches_parry_and_sampling() {
    let mut r = Rng::new(22);
    let mut worst = 0.0f64;
    for i in 0..1500 {
        let p1 = r.v(2.0);
        let q1 = if i % 11 == 0 { p1 } else { r.v(2.0) };
        let p2 = r.v(2.0);
        let q2 = r.hard_pair(i, &p1, &q1, &p2);
        let ours = dist_segment_segment(&p1, &q1, &p2, &q2);
        let s1 = Segment::new(to_parry_vector(&p1), to_parry_vector(&q1));
        let s2 = Segment::new(to_parry_vector(&p2), to_parry_vector(&q2));
        let theirs = parry_distance(&Pose::IDENTITY, &s1, &Pose::IDENTITY, &s2);
        worst = worst.max((theirs - ours).abs());
        assert!((theirs - ours).abs() <= TOL_F32, "case {i}: parry {theirs} vs ours {ours}");
        let (s, err) = sampled_seg_seg(&p1, &q1, &p2, &q2, 300);
        assert!(ours <= s + 1e-9 && ours >= s - err - 1e-9, "case {i}: {ours} vs sampled {s} ± {err}");
    }
    println!("segment–segment: largest |parry − ours| {worst:.2e} m");
}

#[test]
fn capsule_capsule_is_exact_where_parrys_gjk_over_estimates() {
    let mut r = Rng::new(23);
    let mut over = 0.0f64;
    for i in 0..1500 {
        let x = Capsule { a: r.v(2.0), b: r.v(2.0), r: 0.02 + 0.1 * r.f() };
        let b = r.hard_pair(i, &x.a, &x.b, &[0.0; 3]);
        let y = Capsule { a: r.v(2.0), b, r: 0.02 + 0.1 * r.f() };
        let ours = dist_segment_segment(&x.a, &x.b, &y.a, &y.b) - x.r - y.r;
        let theirs = parry_distance(&Pose::IDENTITY, &x.to_parry(), &Pose::IDENTITY, &y.to_parry());
        assert!(ours.max(0.0) <= theirs + TOL_F32, "case {i}: ours {ours} above parry's GJK {theirs}");
        if ours > 0.0 {
            over = over.max(theirs - ours);
        }
        let (s, err) = sampled_seg_seg(&x.a, &x.b, &y.a, &y.b, 300);
        let d = ours + x.r + y.r;
        assert!(d <= s + 1e-9 && d >= s - err - 1e-9, "case {i}: {d} vs sampled {s} ± {err}");
        // the box gap is a lower bound of both
        let g = Aabb::of_capsule(&x).gap(&Aabb::of_capsule(&y));
        assert!(g <= ours.max(0.0) + 1e-12);
    }
    println!("capsule–capsule: parry's GJK over-estimated by up to {:.2} mm", over * 1e3);
}

#[test]
fn cone_capsule_is_a_lower_bound_below_parry_and_sampling_within_the_taper_tolerance() {
    let mut r = Rng::new(24);
    let taper = 0.005;
    let (mut over, mut gjk_over) = (0.0f64, 0.0f64);
    for i in 0..800 {
        let a = r.v(2.0);
        let b = if i % 13 == 0 { a } else { r.v(2.0) };
        let cone = LimbCone { a, b, ra: 0.02 + 0.15 * r.f(), rb: 0.02 + 0.15 * r.f() };
        let cb = r.hard_pair(i, &cone.a, &cone.b, &[0.0; 3]);
        let cap = Capsule { a: r.v(2.0), b: cb, r: 0.02 + 0.08 * r.f() };
        let ours = dist_cone_capsule(&cone, &cap, taper);
        let theirs = parry_distance(&Pose::IDENTITY, &cone, &Pose::IDENTITY, &cap.to_parry());
        assert!(ours.max(0.0) <= theirs + TOL_F32, "case {i}: ours {ours} above parry {theirs}");
        // sampling: the cone is the union of the interpolated balls
        let (n, m) = (300, 300);
        let mut s = f64::INFINITY;
        for k in 0..=n {
            let u = k as f64 / n as f64;
            let c = lerp(cone.a, cone.b, u);
            let rr = cone.ra + u * (cone.rb - cone.ra);
            for t in 0..=m {
                s = s.min(dist3(&c, &lerp(cap.a, cap.b, t as f64 / m as f64)) - rr - cap.r);
            }
        }
        let dr = (cone.rb - cone.ra).abs();
        let err = 0.5 * ((dist3(&cone.a, &cone.b) + dr) / n as f64 + dist3(&cap.a, &cap.b) / m as f64);
        let pieces = (dr / taper).ceil().clamp(1.0, forewarn::collision::MAX_CONE_PIECES as f64);
        assert!(ours <= s + 1e-9, "case {i}: {ours} above sampled {s}");
        assert!(ours >= s - err - dr / pieces - 1e-9, "case {i}: {ours} more than the taper error below {s}");
        if ours > 0.0 {
            over = over.max(theirs - ours);
            // sampled points are real points of both shapes: s ≥ the true distance
            gjk_over = gjk_over.max(theirs - s);
        }
    }
    println!(
        "cone–capsule: parry's GJK (f32) above our lower bound by up to {:.2} mm, above the sampled minimum by up to {:.2} mm",
        over * 1e3,
        gjk_over * 1e3
    );
}

#[test]
fn limb_cone_point_query_matches_parry_and_sampling() {
    let mut r = Rng::new(25);
    let mut gjk_over = 0.0f64;
    for i in 0..1500 {
        let a = r.v(2.0);
        let b = match i % 7 {
            0 => a,
            1 => geom::add(a, [0.01, 0.0, 0.0]), // one ball inside the other
            _ => r.v(2.0),
        };
        let cone = LimbCone { a, b, ra: 0.02 + 0.2 * r.f(), rb: 0.02 + 0.2 * r.f() };
        let p = r.v(2.5);
        let (_, point, ours) = cone.closest_point(&p);
        let n = 4000;
        let s = (0..=n)
            .map(|k| {
                let u = k as f64 / n as f64;
                dist3(&p, &lerp(cone.a, cone.b, u)) - (cone.ra + u * (cone.rb - cone.ra))
            })
            .fold(f64::INFINITY, f64::min);
        let err = 0.5 * (dist3(&cone.a, &cone.b) + (cone.rb - cone.ra).abs()) / n as f64;
        assert!(ours <= s + 1e-9 && ours >= s - err - 1e-9, "case {i}: {ours} vs sampled {s} ± {err}");
        // parry's ball–convex path runs our point query: same answer in f32
        let theirs = parry_distance(&pose_at(&p), &Ball::new(0.0), &Pose::IDENTITY, &cone);
        assert!((theirs - ours.max(0.0)).abs() <= TOL_F32, "case {i}: parry {theirs} vs ours {ours}");
        if ours > 0.0 {
            // the closest point lies on the cone's surface and at the stated distance
            assert!((dist3(&p, &point) - ours).abs() <= 1e-9);
            // parry's generic GJK projection on the support map: an upper bound, close to ours
            let proj = parry3d::query::details::local_point_projection_on_support_map(
                &cone,
                &mut parry3d::query::gjk::VoronoiSimplex::new(),
                to_parry_vector(&p),
                true,
            );
            let g = dist3(&p, &from_parry_vector(proj.point));
            assert!(ours <= g + TOL_F32, "case {i}: ours {ours} above GJK {g}");
            gjk_over = gjk_over.max(g - ours);
        } else {
            assert!(cone.contains_local_point(to_parry_vector(&p)) || ours > -TOL_F32, "case {i}");
        }
    }
    // f32 GJK on a curved support map stops early: measured up to 8.7 mm above the closed form
    // (which the sampling above confirms), the reason the decision does not use it
    println!("point–cone: parry's GJK projection above the closed form by up to {:.2} mm", gjk_over * 1e3);
}

#[test]
fn limb_cone_boxes_and_bounding_spheres_contain_the_cone() {
    let mut r = Rng::new(26);
    for i in 0..300 {
        let a = r.v(2.0);
        let b = if i % 5 == 0 { geom::add(a, [0.0, 0.0, 0.02]) } else { r.v(2.0) };
        let cone = LimbCone { a, b, ra: 0.01 + 0.2 * r.f(), rb: 0.01 + 0.2 * r.f() };
        let bb = cone.compute_local_aabb();
        let bs = cone.compute_local_bounding_sphere();
        let mut far = 0.0f64;
        for k in 0..400 {
            let d = geom::unit_or(r.v(2.0), [0.0, 0.0, 1.0]);
            let s = cone.support(&d);
            for ax in 0..3 {
                assert!((bb.mins[ax] as f64) <= s[ax] && (bb.maxs[ax] as f64) >= s[ax], "case {i}, sample {k}");
            }
            let c = from_parry_vector(bs.center());
            assert!(dist3(&c, &s) <= bs.radius() as f64, "case {i}: support point outside the bounding sphere");
            far = far.max(dist3(&c, &s));
        }
        // and the bounding sphere is the smallest (the samples reach nearly to its radius)
        assert!(far >= bs.radius() as f64 - 0.02, "case {i}: sphere {} much larger than the cone ({far})", bs.radius());
        // the support map through parry agrees with the f64 one
        let d = r.v(1.0);
        let sp = cone.local_support_point(to_parry_vector(&d));
        assert!(dist3(&from_parry_vector(sp), &cone.support(&d)) <= TOL_F32);
        // mass properties of the inscribed polyhedron: below the cone's volume bound, not far
        let m = cone.mass_properties(1.0).mass() as f64;
        let (l, r_max) = (dist3(&cone.a, &cone.b), cone.ra.max(cone.rb));
        let vol_max = std::f64::consts::PI * r_max * r_max * l + 4.0 / 3.0 * std::f64::consts::PI * r_max.powi(3);
        assert!(m > 0.0 && m <= vol_max * 1.0001, "case {i}: mass {m} vs bound {vol_max}");
    }
}

#[test]
fn spheres_as_parry_balls_cover_the_sphere() {
    let s = Sphere { c: [0.1, -0.2, 1.3], r: 0.123_456_789 };
    let (ball, pose) = s.to_parry();
    assert!(ball.radius as f64 >= s.r && (ball.radius as f64) < s.r + 1e-7);
    assert!(dist3(&from_parry_vector(pose.translation), &s.c) < 1e-7);
    let p = [0.5, 0.5, 0.5];
    let theirs = parry_distance(&pose, &ball, &pose_at(&p), &Ball::new(0.0));
    assert!((theirs - (dist3(&p, &s.c) - s.r)).abs() <= TOL_F32);
}

fn ur5e() -> RobotModel {
    RobotModel::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/robots/ur5e.toml")).expect("ur5e")
}

#[test]
fn robot_link_shapes_at_their_poses_are_the_decisions_capsules() {
    let model = ur5e();
    assert_eq!(model.link_shapes().len(), model.n_links());
    let mut r = Rng::new(27);
    let mut frames = [Frame::identity(); MAX_JOINTS + 1];
    let mut caps = [Capsule::default(); MAX_LINKS];
    for _ in 0..200 {
        let q: Vec<f64> = (0..model.dof()).map(|_| (r.f() - 0.5) * 6.0).collect();
        model.frames_into(&q, &mut frames);
        model.capsules_from_frames(&frames, &mut caps);
        let p = geom::add(model.base.t.into(), r.v(2.0));
        for (l, shape) in model.link_shapes().iter().enumerate() {
            let pose = model.link_pose(&frames, l);
            let a = from_parry_vector(pose * shape.segment.a);
            let b = from_parry_vector(pose * shape.segment.b);
            assert!(dist3(&a, &caps[l].a) < TOL_F32 && dist3(&b, &caps[l].b) < TOL_F32, "link {l}");
            assert!((shape.radius as f64 - caps[l].r).abs() < 1e-7);
            let ours = (dist_point_segment(&p, &caps[l].a, &caps[l].b) - caps[l].r).max(0.0);
            let theirs = parry_distance(&pose, shape, &pose_at(&p), &Ball::new(0.0));
            assert!((ours - theirs).abs() <= TOL_F32, "link {l}: ours {ours} vs parry {theirs}");
        }
    }
}

#[test]
fn box_gap_matches_parrys_cuboid_distance() {
    let mut r = Rng::new(28);
    for i in 0..1000 {
        let (c1, c2) = (r.v(2.0), r.v(2.0));
        let (h1, h2) = ([0.3 * r.f(), 0.3 * r.f(), 0.3 * r.f()], [0.3 * r.f(), 0.3 * r.f(), 0.3 * r.f()]);
        let bx = |c: &Vec3, h: &Vec3| Aabb { min: geom::sub(*c, *h), max: geom::add(*c, *h) };
        let ours = bx(&c1, &h1).gap(&bx(&c2, &h2));
        let cub = |h: &Vec3| Cuboid::new(Vector::new(h[0] as f32, h[1] as f32, h[2] as f32));
        let theirs = parry_distance(&pose_at(&c1), &cub(&h1), &pose_at(&c2), &cub(&h2));
        assert!((ours - theirs).abs() <= TOL_F32, "case {i}: ours {ours} vs parry {theirs}");
        // the outward-rounded parry box contains ours
        let pb = bx(&c1, &h1).to_parry();
        for ax in 0..3 {
            assert!((pb.mins[ax] as f64) <= c1[ax] - h1[ax] && (pb.maxs[ax] as f64) >= c1[ax] + h1[ax]);
        }
    }
}
