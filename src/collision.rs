//! Collision geometry: exact closed-form distances, axis-aligned boxes, and the per-slot check of
//! the human shapes against the robot's link volumes.
//!
//! Input → output: [`crate::shapes::HumanShapes`] of one time slot and the robot's link
//! [`Capsule`]s for the matching time interval → [`SlotHit`] (contact yes/no, the limbs, joints
//! and links involved) or a minimum distance. Called by [`crate::hazard::HazardEngine`] for every
//! slot of the horizon; the broad phase (box overlap) leaves exact distances only for the pairs
//! that can touch. Allocation: none anywhere in this module.
//!
//! # Distances (never over-estimated)
//! * [`dist_segment_segment`]: closest points of two segments (Ericson, *Real-Time Collision
//!   Detection* §5.1.9) evaluated at real points of both segments, so it is exact up to
//!   rounding. parry3d 0.31's `query::distance` for two `Capsule`s goes through generic GJK and
//!   was measured over-estimating by up to 11 mm on random pairs; it is not used.
//! * [`dist_sphere_capsule`]: point–segment distance minus both radii, exact.
//! * [`dist_cone_capsule`]: a limb cone (convex hull of two spheres) against a capsule. The hull
//!   of two balls equals the union of the balls interpolated linearly in centre and radius, so a
//!   piece `[u0, u1]` of the cone lies inside the capsule over the same piece with the larger of
//!   its two end radii. The cone is split into `N = ⌈|r_b − r_a| / taper_tol⌉` pieces (1 ≤ N ≤ 8)
//!   and the minimum of the exact piece-capsule distances is returned: a **lower bound** that
//!   is below the true distance by at most `|r_b − r_a| / N` (≤ `taper_tol`, 5 mm by default,
//!   unless the taper exceeds 8 × `taper_tol`) and exact when the radii are equal.
//!
//! Every routine is tested against dense brute-force sampling (never above it by more than
//! 1e-5 m) here and with random scenes in `tests/hazard.rs`.

use crate::robot::{Capsule, MAX_LINKS};
use crate::shapes::{HumanShapes, LimbCone};
use crate::skeleton::{BONES, NUM_BONES, NUM_JOINTS, Vec3};

/// Largest number of pieces [`dist_cone_capsule`] splits a cone into.
pub const MAX_CONE_PIECES: usize = 8;

#[inline]
fn sub(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: &Vec3, b: &Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn lerp(a: &Vec3, b: &Vec3, t: f64) -> Vec3 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
}

/// Distance from point `p` to segment `a`–`b`.
#[inline]
pub fn dist_point_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    let ab = sub(b, a);
    let ap = sub(p, a);
    let l2 = dot(&ab, &ab);
    let t = if l2 > 0.0 { (dot(&ap, &ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let c = lerp(a, b, t);
    let d = sub(p, &c);
    dot(&d, &d).sqrt()
}

/// Parameters `(s, t)` of the closest points of segments `p1`–`q1` and `p2`–`q2`.
#[inline]
pub fn closest_params_segment_segment(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> (f64, f64) {
    let d1 = sub(q1, p1);
    let d2 = sub(q2, p2);
    let r = sub(p1, p2);
    let a = dot(&d1, &d1);
    let e = dot(&d2, &d2);
    let f = dot(&d2, &r);
    const EPS: f64 = 1e-18;
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = dot(&d1, &r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = dot(&d1, &d2);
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
#[inline]
pub fn dist_segment_segment(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3) -> f64 {
    let (s, t) = closest_params_segment_segment(p1, q1, p2, q2);
    let c1 = lerp(p1, q1, s);
    let c2 = lerp(p2, q2, t);
    let d = sub(&c1, &c2);
    dot(&d, &d).sqrt()
}

/// Signed distance between a sphere (`c`, `r`) and a capsule (negative = penetration depth bound).
#[inline]
pub fn dist_sphere_capsule(c: &Vec3, r: f64, cap: &Capsule) -> f64 {
    dist_point_segment(c, &cap.a, &cap.b) - r - cap.r
}

/// Signed distance between two capsules, exact.
#[inline]
pub fn dist_capsule_capsule(x: &Capsule, y: &Capsule) -> f64 {
    dist_segment_segment(&x.a, &x.b, &y.a, &y.b) - x.r - y.r
}

/// Lower bound on the signed distance between a limb cone and a capsule (see the module doc;
/// under by at most `|rb − ra| / N ≤ taper_tol`). `taper_tol ≤ 0` means one piece.
#[inline]
pub fn dist_cone_capsule(cone: &LimbCone, cap: &Capsule, taper_tol: f64) -> f64 {
    let dr = (cone.rb - cone.ra).abs();
    let pieces = if taper_tol > 0.0 && dr > taper_tol {
        let n = (dr / taper_tol).ceil();
        if n >= MAX_CONE_PIECES as f64 { MAX_CONE_PIECES } else { n as usize }
    } else {
        1
    };
    if pieces == 1 {
        return dist_segment_segment(&cone.a, &cone.b, &cap.a, &cap.b) - cone.ra.max(cone.rb) - cap.r;
    }
    let inv = 1.0 / pieces as f64;
    let mut best = f64::INFINITY;
    let mut p0 = cone.a;
    let mut r0 = cone.ra;
    for k in 1..=pieces {
        let u = k as f64 * inv;
        let p1 = lerp(&cone.a, &cone.b, u);
        let r1 = cone.ra + u * (cone.rb - cone.ra);
        let d = dist_segment_segment(&p0, &p1, &cap.a, &cap.b) - r0.max(r1) - cap.r;
        if d < best {
            best = d;
        }
        p0 = p1;
        r0 = r1;
    }
    best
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

    /// Box of a sphere.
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
}

/// Result of checking one slot for contact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlotHit {
    /// A human shape is within `clearance` of a robot volume.
    pub contact: bool,
    /// Bit b = limb cone b in contact.
    pub limbs: u32,
    /// Bit j = joint j involved (an end of a limb in contact).
    pub joints: u32,
    /// Bit i = robot link i in contact.
    pub links: u32,
    /// Exact distance computations made (for counters and benches).
    pub exact_queries: u32,
}

/// Contact test of one slot: every limb cone against every link volume whose boxes are within
/// `clearance`; exact (lower-bound) distance only for those pairs. Cones cover all joint spheres
/// (every joint ends a bone), so spheres need no separate test.
///
/// # Allocation
/// None. Cost: O(9 × links) box tests plus one cone-capsule distance per surviving pair.
pub fn check_slot(
    human: &HumanShapes,
    links: &[Capsule; MAX_LINKS],
    link_boxes: &[Aabb; MAX_LINKS],
    n_links: usize,
    clearance: f64,
    taper_tol: f64,
) -> SlotHit {
    let mut hit = SlotHit::default();
    let n_links = n_links.min(MAX_LINKS);
    for (l, (cap, lb)) in links.iter().zip(link_boxes.iter()).enumerate().take(n_links) {
        if human.aabb.separated(lb, clearance) {
            continue;
        }
        for (b, (cone, cb)) in human.cones.iter().zip(human.cone_aabb.iter()).enumerate() {
            if cb.separated(lb, clearance) {
                continue;
            }
            hit.exact_queries += 1;
            // Coarse lower bound first (one piece at the larger radius); refine only if needed.
            let coarse = dist_segment_segment(&cone.a, &cone.b, &cap.a, &cap.b) - cone.ra.max(cone.rb) - cap.r;
            if coarse > clearance {
                continue;
            }
            let d = dist_cone_capsule(cone, cap, taper_tol);
            // `!(d > c)`: a NaN distance counts as contact (fail safe).
            if !(d > clearance) {
                hit.contact = true;
                hit.limbs |= 1 << b;
                hit.links |= 1 << l;
                let (p, c) = BONES[b];
                hit.joints |= (1 << p) | (1 << c);
            }
        }
    }
    hit
}

/// Minimum signed distance between the human shapes of a slot and each robot link, written to
/// `per_link[l]` with the limb index attaining it in `limb_of[l]`. Distances are lower bounds
/// (exact for equal radii), never over-estimated; a NaN input gives `-inf` (fail safe).
///
/// # Allocation
/// None. Cost: 9 × links cone–capsule distances, pruned by box gaps against the running minimum.
pub fn min_distance_per_link(
    human: &HumanShapes,
    links: &[Capsule; MAX_LINKS],
    n_links: usize,
    taper_tol: f64,
    per_link: &mut [f64; MAX_LINKS],
    limb_of: &mut [usize; MAX_LINKS],
) {
    let n_links = n_links.min(MAX_LINKS);
    for l in 0..MAX_LINKS {
        per_link[l] = f64::INFINITY;
        limb_of[l] = 0;
    }
    for l in 0..n_links {
        let (d, b) = min_distance_link(human, &links[l], taper_tol);
        per_link[l] = d;
        limb_of[l] = b;
    }
}

/// Minimum signed distance (lower bound, see the module doc) between a slot's limb cones and
/// one capsule, and the limb attaining it; `-inf` for NaN input.
///
/// # Allocation
/// None.
pub fn min_distance_link(human: &HumanShapes, cap: &Capsule, taper_tol: f64) -> (f64, usize) {
    let lb = Aabb::of_capsule(cap);
    let mut best = f64::INFINITY;
    let mut arg = 0;
    // Branch and bound: box gap, then the one-piece bound, are lower bounds of the cone's
    // distance; the refined distance is computed only when they are below the best so far.
    let mut coarse = [f64::INFINITY; NUM_BONES];
    for b in 0..NUM_BONES {
        let cone = &human.cones[b];
        if human.cone_aabb[b].gap(&lb) >= best {
            continue;
        }
        let cd = dist_segment_segment(&cone.a, &cone.b, &cap.a, &cap.b);
        let lo = cd - cone.ra.max(cone.rb) - cap.r;
        let hi = cd - cone.ra.min(cone.rb) - cap.r; // ≥ the refined lower bound
        if lo.is_nan() {
            return (f64::NEG_INFINITY, b);
        }
        coarse[b] = lo;
        if hi < best {
            // An upper bound of the refined value: tightens pruning early.
            best = hi;
            arg = b;
        }
    }
    let mut refined = f64::INFINITY;
    for b in 0..NUM_BONES {
        if !(coarse[b] < refined) || coarse[b] > best {
            continue;
        }
        let cone = &human.cones[b];
        let d = if cone.ra == cone.rb { coarse[b] } else { dist_cone_capsule(cone, cap, taper_tol) };
        if d < refined {
            refined = d;
            arg = b;
        }
    }
    (refined, arg)
}

/// Joints of the skeleton as a bit mask (all ten).
pub const ALL_JOINTS: u32 = (1 << NUM_JOINTS) - 1;

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn f(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn v(&mut self, s: f64) -> Vec3 {
            [(self.f() - 0.5) * s, (self.f() - 0.5) * s, (self.f() - 0.5) * s]
        }
    }

    fn brute_seg_seg(p1: &Vec3, q1: &Vec3, p2: &Vec3, q2: &Vec3, n: usize) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let a = lerp(p1, q1, i as f64 / n as f64);
            // exact inner minimisation over the second segment is a point-segment distance
            best = best.min(dist_point_segment(&a, p2, q2));
        }
        best
    }

    #[test]
    fn segment_distance_never_exceeds_sampling() {
        let mut r = Rng(7);
        for i in 0..3000 {
            let p1 = r.v(1.0);
            let mut q1 = r.v(1.0);
            let p2 = r.v(1.0);
            let mut q2 = r.v(1.0);
            if i % 5 == 0 {
                // (nearly) parallel pairs, the hard case
                let d = sub(&q1, &p1);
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
    fn cone_capsule_is_a_lower_bound_within_the_taper_tolerance() {
        let mut r = Rng(11);
        for i in 0..600 {
            let cone = LimbCone { a: r.v(1.0), b: r.v(1.0), ra: 0.02 + 0.1 * r.f(), rb: 0.02 + 0.1 * r.f() };
            let cap = Capsule { a: r.v(1.0), b: r.v(1.0), r: 0.03 + 0.05 * r.f() };
            let d = dist_cone_capsule(&cone, &cap, 0.005);
            // brute force: the cone is the union of interpolated balls
            let n = 2000;
            let mut best = f64::INFINITY;
            for k in 0..=n {
                let u = k as f64 / n as f64;
                let c = lerp(&cone.a, &cone.b, u);
                let rr = cone.ra + u * (cone.rb - cone.ra);
                best = best.min(dist_point_segment(&c, &cap.a, &cap.b) - rr - cap.r);
            }
            assert!(d <= best + 1e-5, "case {i}: {d} > sampled {best}");
            let dr = (cone.rb - cone.ra).abs();
            let pieces = (dr / 0.005).ceil().clamp(1.0, MAX_CONE_PIECES as f64);
            assert!(d >= best - dr / pieces - 1e-4, "case {i}: {d} too far below {best}");
        }
    }

    #[test]
    fn aabb_gap_is_a_lower_bound() {
        let mut r = Rng(3);
        for _ in 0..500 {
            let x = Capsule { a: r.v(2.0), b: r.v(2.0), r: 0.1 * r.f() };
            let y = Capsule { a: r.v(2.0), b: r.v(2.0), r: 0.1 * r.f() };
            let g = Aabb::of_capsule(&x).gap(&Aabb::of_capsule(&y));
            assert!(g <= dist_capsule_capsule(&x, &y).max(0.0) + 1e-12);
            if Aabb::of_capsule(&x).separated(&Aabb::of_capsule(&y), 0.0) {
                assert!(dist_capsule_capsule(&x, &y) > 0.0);
            }
        }
    }
}
