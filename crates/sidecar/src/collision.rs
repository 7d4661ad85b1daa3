//! The per-slot check of the human shapes against the robot's link volumes, and the limb
//! cone–capsule distance it uses.
//!
//! Input → output: [`crate::shapes::HumanShapes`] of one time slot and the robot's link
//! [`Capsule`]s for the matching time interval → [`SlotHit`] (contact yes/no, the limbs, joints
//! and links involved) or a minimum distance. Called by [`crate::hazard::HazardEngine`] for every
//! slot of the horizon; the broad phase (box overlap) leaves exact distances only for the pairs
//! that can touch. Allocation: none anywhere in this module. Vectors, boxes, capsules and the
//! segment distances are [`crate::geom`]'s.
//!
//! # Distances (never over-estimated)
//! * Segment–segment and point–segment: [`crate::geom`] (closed forms, exact up to f64
//!   rounding; re-exported here as [`dist_segment_segment`] and [`dist_point_segment`]).
//! * [`dist_cone_capsule`]: a limb cone (convex hull of two spheres) against a capsule. The hull
//!   of two balls equals the union of the balls interpolated linearly in centre and radius, so a
//!   piece `[u0, u1]` of the cone lies inside the capsule over the same piece with the larger of
//!   its two end radii. The cone is split into `N = ⌈|r_b − r_a| / taper_tol⌉` pieces (1 ≤ N ≤ 8)
//!   and the minimum of the exact piece-capsule distances is returned: a **lower bound** that
//!   is below the true distance by at most `|r_b − r_a| / N` (≤ `taper_tol`, 5 mm by default,
//!   unless the taper exceeds 8 × `taper_tol`) and exact when the radii are equal. parry's
//!   `query::distance` for a [`LimbCone`] (it is a parry `Shape`) and a capsule goes through
//!   GJK in f32; it is not used here.
//!
//! Every routine is tested against dense brute-force sampling (never above it by more than
//! 1e-5 m) here, against parry's `query::distance` in `tests/it/geometry.rs`, and with random
//! scenes in `tests/it/hazard.rs`.

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::geom::{Aabb, Capsule, lerp};
pub use crate::geom::{dist_point_segment, dist_segment_segment};
use crate::robot::MAX_LINKS;
use crate::shapes::{HumanShapes, LimbCone};
use crate::skeleton::{BONES, NUM_BONES};

/// Largest number of pieces [`dist_cone_capsule`] splits a cone into.
pub const MAX_CONE_PIECES: usize = 8;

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
        let p1 = lerp(cone.a, cone.b, u);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn cone_capsule_is_a_lower_bound_within_the_taper_tolerance() {
        let mut r = Rng::new(11);
        for i in 0..600 {
            let cone = LimbCone { a: r.cube(1.0), b: r.cube(1.0), ra: 0.02 + 0.1 * r.unit(), rb: 0.02 + 0.1 * r.unit() };
            let cap = Capsule { a: r.cube(1.0), b: r.cube(1.0), r: 0.03 + 0.05 * r.unit() };
            let d = dist_cone_capsule(&cone, &cap, 0.005);
            // brute force: the cone is the union of interpolated balls
            let n = 2000;
            let mut best = f64::INFINITY;
            for k in 0..=n {
                let u = k as f64 / n as f64;
                let c = lerp(cone.a, cone.b, u);
                let rr = cone.ra + u * (cone.rb - cone.ra);
                best = best.min(dist_point_segment(&c, &cap.a, &cap.b) - rr - cap.r);
            }
            assert!(d <= best + 1e-5, "case {i}: {d} > sampled {best}");
            let dr = (cone.rb - cone.ra).abs();
            let pieces = (dr / 0.005).ceil().clamp(1.0, MAX_CONE_PIECES as f64);
            assert!(d >= best - dr / pieces - 1e-4, "case {i}: {d} too far below {best}");
        }
    }
}
