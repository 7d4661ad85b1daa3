//! Geometry kernel: 3-vectors, axis-aligned boxes, capsules and the closed-form distances the
//! hazard decision rests on, in f64; and their parry3d values, in f32.
//!
//! Input → output: points, segments and capsules in the cell frame (metres) → vectors, boxes,
//! distances and closest-point parameters. Called by [`crate::shapes`] (human shapes),
//! [`crate::robot`] (link capsules), [`crate::collision`] (the per-slot checks) and
//! [`crate::hazard`]; the vector helpers also by the skeleton and the synthetic task. Every
//! function here is O(1), allocation-free and never panics.
//!
//! # Two number types, on purpose
//! * **The decision is f64.** Forward kinematics, the swept-volume bounds and the separation
//!   distances of [`crate::hazard`] are computed in f64 with the closed forms below. parry3d
//!   0.31 computes in f32 (glam `Vec3`, `Pose`); pushing the decision through it would move every
//!   figure by the f32 rounding bound (≈ 1 µm at cell scale, see below) and cost a conversion
//!   per query. `parry3d-f64` (the same crate in f64) would keep the figures but compile a
//!   second copy of parry (≈ 26 s of a clean release build) only to run the same Ericson
//!   closest-point routine that is written out here; it is not a dependency.
//! * **The shapes users see are parry3d (f32) values.** [`Capsule::to_parry`] gives a parry
//!   [`parry3d::shape::Capsule`] in the cell frame; [`crate::robot::RobotModel::link_shapes`]
//!   gives each link's capsule in its own link frame with its [`parry3d::math::Pose`] as an
//!   argument (parry's "shapes are values, poses are arguments");
//!   [`crate::shapes::Sphere::to_parry`] a [`parry3d::shape::Ball`] and its pose; and
//!   [`crate::shapes::LimbCone`] implements parry's `Shape`. A user who keeps a parry scene can
//!   put all of them in it. Points are rounded to the nearest f32 (≤ 2⁻²⁴ relative per
//!   coordinate, 0.12 µm at 2 m); radii, boxes and bounding spheres are rounded outward.
//!
//! # Distances and their errors
//! * [`dist_segment_segment`], [`closest_params_segment_segment`]: closest points of two
//!   segments (Ericson, *Real-Time Collision Detection* §5.1.9 — the routine parry's
//!   `closest_points_segment_segment` implements too), evaluated at points of both segments.
//!   The two points lie on the segments, so the result is the true distance up to f64 rounding
//!   (a few ulps of the coordinates: < 1e-14 m for a cell within 10 m of its origin), and it
//!   is exact when the closest points are found exactly. One difference to parry's routine:
//!   two segments are treated as parallel when `a·e − b² ≤ 1e-14·a·e` (sin² of the angle
//!   ≤ 1e-14), where parry3d uses `a·e − b² ≤ f32::EPSILON` or a 4-ulp test (angles up to ≈ 7e-4 rad
//!   for 1 m segments, more for shorter ones). For
//!   such pairs the clamped procedure starts from `s = 0`, which is exact for parallel segments.
//!   Otherwise, let segment 1' be segment 1 projected on the direction `n` of segment 2,
//!   `s ↦ p1 + s (d1·n) n`: it moves no point by more than `|d1⊥| = √((a·e − b²)/e)`, so the
//!   true distance is ≥ the parallel pair's minus `|d1⊥|`; and the result (the distance of `p1`
//!   to segment 2, or of an end of segment 2 to segment 1) is ≤ the parallel pair's plus
//!   `|d1⊥|`, since for parallel segments those points realise the minimum. So it
//!   over-estimates by at most `2|d1⊥| ≤ 2e-7·|d1|` (0.2 µm for a 1 m link). The decision
//!   does not subtract this (nor the rounding): both are far below any margin of the cell,
//!   and subtracting would move the figures of every parallel pair.
//! * [`dist_point_segment`], [`closest_point_segment`]: projection on the segment, clamped;
//!   exact up to rounding. A ball–capsule distance is `dist_point_segment − r_ball − r_capsule`.
//! * Capsule–capsule: `dist_segment_segment − r₁ − r₂`, exact. parry3d 0.31's
//!   `query::distance` for two `Capsule`s goes through generic GJK in f32 and over-estimates
//!   (up to 11 mm measured on random pairs before; 8.7 mm on the pairs of `tests/it/geometry.rs`,
//!   which prints the figure); the decision does not use it.
//! * [`Aabb::gap`]: a lower bound of the distance between anything inside two boxes.
//!
//! Limb cone–capsule (a lower bound with a stated error) is in [`crate::collision`]. Each
//! routine is checked against parry's `query::distance` and against brute-force sampling in
//! `tests/it/geometry.rs`.
//!
//! # Not here, on purpose
//! The contact truth of the evaluation (`forewarn_tools::eval::hazard_score`) keeps its own capsule
//! and segment distance: it is the independent oracle the closed-loop figures rest on, so a
//! bug here must not be able to hide there.

/// A point or vector in the cell frame, metres.
pub type Vec3 = [f64; 3];

/// `a + b`.
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `k · a`.
#[inline]
pub fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Dot product.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `a + t · (b − a)`: the point at parameter `t` of the segment `a`–`b`.
#[inline]
pub fn lerp(a: Vec3, b: Vec3, t: f64) -> Vec3 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
}

/// `a / |a|`, or `fallback` when `|a| ≤ 1e-12`.
#[inline]
pub fn unit_or(a: Vec3, fallback: Vec3) -> Vec3 {
    let n = norm3(&a);
    if n > 1e-12 { scale(a, 1.0 / n) } else { fallback }
}

/// Euclidean norm.
#[inline]
pub fn norm3(v: &Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Euclidean distance between two points.
#[inline]
pub fn dist3(a: &Vec3, b: &Vec3) -> f64 {
    norm3(&sub(*a, *b))
}

/// True when every coordinate is finite.
#[inline]
pub fn is_finite3(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Parameter `t ∈ [0, 1]` of the point of segment `a`–`b` closest to `p` (0 for a point
/// segment).
#[inline]
fn closest_param_point_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    let ab = sub(*b, *a);
    let l2 = dot(ab, ab);
    if l2 > 0.0 { (dot(sub(*p, *a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 }
}

/// The point of segment `a`–`b` closest to `p`.
#[inline]
pub fn closest_point_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> Vec3 {
    lerp(*a, *b, closest_param_point_segment(p, a, b))
}

/// Distance from point `p` to segment `a`–`b`, exact up to rounding.
#[inline]
pub fn dist_point_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    dist3(p, &closest_point_segment(p, a, b))
}

/// Parameters `(s, t)` of the closest points of segments `p1`–`q1` and `p2`–`q2` (see the
/// module doc for the parallel case).
#[inline]
pub fn closest_params_segment_segment(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> (f64, f64) {
    let d1 = sub(*q1, *p1);
    let d2 = sub(*q2, *p2);
    let r = sub(*p1, *p2);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    const EPS: f64 = 1e-18;
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = dot(d1, r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-14 * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Distance between segments `p1`–`q1` and `p2`–`q2`, exact up to rounding.
///
/// # Performance
/// A closed-form solve: at most three divisions and one square root.
#[inline]
pub fn dist_segment_segment(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> f64 {
    let (s, t) = closest_params_segment_segment(p1, q1, p2, q2);
    dist3(&lerp(*p1, *q1, s), &lerp(*p2, *q2, t))
}

/// A capsule in the cell frame: the segment `a`–`b` inflated by `r` (a robot link, a swept or
/// stopping volume). The decision's working value; [`Capsule::to_parry`] gives parry's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Capsule {
    /// Segment start, m.
    pub a: Vec3,
    /// Segment end, m.
    pub b: Vec3,
    /// Radius, m.
    pub r: f64,
}

impl Capsule {
    /// The same capsule as a parry3d value in the cell frame (pose: identity): ends rounded to
    /// the nearest f32, the radius up.
    pub fn to_parry(&self) -> parry3d::shape::Capsule {
        parry3d::shape::Capsule::new(to_parry_vector(&self.a), to_parry_vector(&self.b), f32_up(self.r))
    }
}

/// A cell-frame point as parry's (f32) vector, rounded to nearest.
#[inline]
pub fn to_parry_vector(v: &Vec3) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

/// A parry (f32) vector as a cell-frame point (exact).
#[inline]
pub fn from_parry_vector(v: parry3d::math::Vector) -> Vec3 {
    [v.x as f64, v.y as f64, v.z as f64]
}

/// The largest f32 not above `x` (−inf for NaN, so that a box made of it contains everything).
#[inline]
pub fn f32_down(x: f64) -> f32 {
    let y = x as f32;
    if x.is_nan() {
        f32::NEG_INFINITY
    } else if (y as f64) > x {
        y.next_down()
    } else {
        y
    }
}

/// The smallest f32 not below `x` (+inf for NaN).
#[inline]
pub fn f32_up(x: f64) -> f32 {
    let y = x as f32;
    if x.is_nan() {
        f32::INFINITY
    } else if (y as f64) < x {
        y.next_up()
    } else {
        y
    }
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };
    /// The box containing everything (never separated from anything).
    pub const EVERYTHING: Aabb = Aabb { min: [f64::NEG_INFINITY; 3], max: [f64::INFINITY; 3] };

    /// Box of a ball.
    #[inline]
    pub fn of_sphere(c: &Vec3, r: f64) -> Aabb {
        Aabb { min: [c[0] - r, c[1] - r, c[2] - r], max: [c[0] + r, c[1] + r, c[2] + r] }
    }
    /// Box of a capsule.
    #[inline]
    pub fn of_capsule(cap: &Capsule) -> Aabb {
        let mut b = Aabb::of_sphere(&cap.a, cap.r);
        b.grow(&Aabb::of_sphere(&cap.b, cap.r));
        b
    }
    /// Grows `self` to contain `o`.
    #[inline]
    pub fn grow(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(o.min[k]);
            self.max[k] = self.max[k].max(o.max[k]);
        }
    }
    /// Lower bound on the distance between anything inside `self` and anything inside `o`
    /// (0 when they overlap). NaN corners give NaN, which compares false: callers test
    /// `!(gap > x)`, so a NaN box is never pruned.
    #[inline]
    pub fn gap(&self, o: &Aabb) -> f64 {
        let mut s = 0.0;
        for k in 0..3 {
            let g = (self.min[k] - o.max[k]).max(o.min[k] - self.max[k]).max(0.0);
            s += g * g;
        }
        s.sqrt()
    }
    /// Per-axis gap test: true when the boxes are more than `margin` apart along some axis
    /// (cheaper than [`Aabb::gap`], which it implies is > margin). NaN never separates.
    #[inline]
    pub fn separated(&self, o: &Aabb, margin: f64) -> bool {
        (self.min[0] - o.max[0] > margin)
            || (o.min[0] - self.max[0] > margin)
            || (self.min[1] - o.max[1] > margin)
            || (o.min[1] - self.max[1] > margin)
            || (self.min[2] - o.max[2] > margin)
            || (o.min[2] - self.max[2] > margin)
    }
    /// The box as parry's, rounded outward to f32 (it still contains everything `self` does).
    pub fn to_parry(&self) -> parry3d::bounding_volume::Aabb {
        let lo = |k: usize| f32_down(self.min[k]);
        let hi = |k: usize| f32_up(self.max[k]);
        parry3d::bounding_volume::Aabb::new(
            parry3d::math::Vector::new(lo(0), lo(1), lo(2)),
            parry3d::math::Vector::new(hi(0), hi(1), hi(2)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn brute_seg_seg(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3, n: usize) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let a = lerp(*p1, *q1, i as f64 / n as f64);
            // exact inner minimisation over the second segment is a point-segment distance
            best = best.min(dist_point_segment(&a, p2, q2));
        }
        best
    }

    #[test]
    fn segment_distance_never_exceeds_sampling() {
        let mut r = Rng::new(7);
        for i in 0..3000 {
            let p1 = r.cube(1.0);
            let mut q1 = r.cube(1.0);
            let p2 = r.cube(1.0);
            let mut q2 = r.cube(1.0);
            if i % 5 == 0 {
                // (nearly) parallel pairs, the hard case
                let d = sub(q1, p1);
                q2 = [p2[0] + d[0] * 0.7, p2[1] + d[1] * 0.7 + 1e-9, p2[2] + d[2] * 0.7];
            }
            if i % 7 == 0 {
                q1 = p1; // degenerate
            }
            let d = dist_segment_segment(&p1, &q1, &p2, &q2);
            let b = brute_seg_seg(&p1, &q1, &p2, &q2, 4000);
            assert!(d <= b + 1e-5, "case {i}: {d} > sampled {b}");
            assert!(d >= b - 1e-3, "case {i}: {d} far below sampled {b}");
        }
    }

    #[test]
    fn aabb_gap_is_a_lower_bound() {
        let mut r = Rng::new(3);
        for _ in 0..500 {
            let x = Capsule { a: r.cube(2.0), b: r.cube(2.0), r: 0.1 * r.unit() };
            let y = Capsule { a: r.cube(2.0), b: r.cube(2.0), r: 0.1 * r.unit() };
            let d = dist_segment_segment(&x.a, &x.b, &y.a, &y.b) - x.r - y.r;
            let g = Aabb::of_capsule(&x).gap(&Aabb::of_capsule(&y));
            assert!(g <= d.max(0.0) + 1e-12);
            if Aabb::of_capsule(&x).separated(&Aabb::of_capsule(&y), 0.0) {
                assert!(d > 0.0);
            }
        }
    }

    #[test]
    fn outward_rounding_never_shrinks() {
        let mut r = Rng::new(9);
        for _ in 0..2000 {
            let x = (r.unit() - 0.5) * 10.0;
            assert!(f32_down(x) as f64 <= x && f32_up(x) as f64 >= x);
            assert!((f32_up(x) as f64 - f32_down(x) as f64) <= 2.0 * f32::EPSILON as f64 * x.abs().max(1e-30));
        }
        assert_eq!(f32_down(f64::NAN), f32::NEG_INFINITY);
        assert_eq!(f32_up(1.0), 1.0);
        let b = Aabb { min: [0.1, -0.3, 1.0 / 3.0], max: [0.2, 0.7, 2.0 / 3.0] }.to_parry();
        assert!((b.mins.x as f64) <= 0.1 && (b.maxs.z as f64) >= 2.0 / 3.0 && (b.mins.z as f64) <= 1.0 / 3.0);
    }
}
