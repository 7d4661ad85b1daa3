//! Human shapes per time slot: a sphere per joint and a limb cone per bone.
//!
//! Input → output: a [`Forecast`] (current pose + predicted poses, 1-σ spreads) and
//! [`ShapeSettings`] → [`ShapeBuffer`] slots, built in place in storage allocated once. Slot 0 is
//! the current pose at `pose_stamp_ns`, slot k ≥ 1 is predicted step k−1 at
//! `pose_stamp_ns + k·dt`. Called by [`crate::hazard::HazardEngine::evaluate`] every frame; cost
//! O(slots × 19) with no allocation (≈ 1–3 µs for 61 slots).
//!
//! * Sphere of joint j: radius `z · σ_j + reach_j + body_margin_j` (σ: the forecast's spread; reach: its hard distance bound, unscaled).
//! * Limb cone of bone (p, c): the convex hull of the two joint spheres, a tapered capsule
//!   ([`LimbCone`]).
//! * Temporal cover: each slot stands for the time interval halfway to its neighbours. The
//!   forecast is linear between steps, so a joint at any time in the interval is a ball with
//!   centre within `|Δp|/2` of the slot's centre and radius at most `r + max(0, Δr)/2`; with
//!   `temporal_inflation` (default on) each sphere grows by `(|Δp| + max(0, Δr)) / 2` toward the
//!   farther neighbour, so the slot's shapes contain the person over its whole interval.
//!
//! # As parry3d shapes
//! The shapes are kept in f64 cell coordinates for the decision (see [`crate::geom`] for why);
//! each is also a parry3d (f32) value a user can put in a parry scene of their own:
//! [`Sphere::to_parry`] gives a [`Ball`] and its [`Pose`] (a translation), and [`LimbCone`]
//! implements parry's [`Shape`] in the cell frame (pose: identity, or the cell's pose in the
//! user's world): [`SupportMap`] (exact), [`PointQuery`] (closed form for points outside, GJK/EPA
//! for the boundary point of a point inside when `solid` is false), [`RayCast`] (parry's GJK ray
//! cast on the support map), local AABB and bounding sphere (exact, rounded outward to f32).
//! `query::distance` between a limb cone and a parry shape therefore works; for two support
//! maps it runs GJK in f32, which the hazard stage does not use: its cone–capsule distance is
//! the closed-form lower bound of [`crate::collision::dist_cone_capsule`].

// `!(a > b)` is deliberate throughout: a NaN must take the fail-safe branch. Joint and
// link loops index several parallel arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use parry3d::bounding_volume::{Aabb as ParryAabb, BoundingSphere};
use parry3d::mass_properties::MassProperties;
use parry3d::math::{Pose, Real, Vector};
use parry3d::query::details::{local_point_projection_on_support_map, local_ray_intersection_with_support_map_with_params};
use parry3d::query::gjk::VoronoiSimplex;
use parry3d::query::{PointProjection, PointQuery, Ray, RayCast, RayIntersection};
use parry3d::shape::{Ball, ConvexPolyhedron, FeatureId, Shape, ShapeType, SupportMap, TypedShape};

use crate::forecast::Forecast;
use crate::geom::{self, Aabb, Vec3, dist3, f32_down, f32_up, from_parry_vector, to_parry_vector};
use crate::skeleton::{BONES, NUM_BONES, NUM_JOINTS};
use crate::wire::reason;

/// A ball.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sphere {
    /// Centre, m.
    pub c: Vec3,
    /// Radius, m.
    pub r: f64,
}

impl Sphere {
    /// The ball as a parry3d value and its pose in the cell frame (f32; the radius rounded up,
    /// so the parry ball contains this one up to the rounding of the centre).
    pub fn to_parry(&self) -> (Ball, Pose) {
        (Ball::new(f32_up(self.r)), Pose::from_translation(to_parry_vector(&self.c)))
    }
}

/// A limb cone: the convex hull of two balls (a tapered capsule).
///
/// The hull equals the union of the balls `B((1−u)a + u b, (1−u)ra + u rb)` for u ∈ [0, 1]
/// (the Minkowski combination of two balls is a ball), which the distance bounds use.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimbCone {
    /// Centre of the first ball (the bone's parent joint), m.
    pub a: Vec3,
    /// Centre of the second ball (the child joint), m.
    pub b: Vec3,
    /// Radius at `a`, m.
    pub ra: f64,
    /// Radius at `b`, m.
    pub rb: f64,
}

impl LimbCone {
    /// Support point (furthest point along `dir`) of the hull, in f64. A zero direction gives `a`.
    #[inline]
    pub fn support(&self, dir: &Vec3) -> Vec3 {
        let n = geom::norm3(dir);
        if !(n > 0.0) {
            return self.a;
        }
        let u = [dir[0] / n, dir[1] / n, dir[2] / n];
        let sa = geom::dot(self.a, u) + self.ra;
        let sb = geom::dot(self.b, u) + self.rb;
        let (c, r) = if sa >= sb { (self.a, self.ra) } else { (self.b, self.rb) };
        geom::add(c, geom::scale(u, r))
    }

    /// Bounding box.
    #[inline]
    pub fn aabb(&self) -> Aabb {
        let mut b = Aabb::of_sphere(&self.a, self.ra);
        b.grow(&Aabb::of_sphere(&self.b, self.rb));
        b
    }
}

impl SupportMap for LimbCone {
    fn local_support_point(&self, dir: Vector) -> Vector {
        to_parry_vector(&self.support(&from_parry_vector(dir)))
    }
}

impl LimbCone {
    /// The point of the cone closest to `p` and the signed distance to it: the cone is the
    /// union of the balls `B(c(u), r(u))` (module doc), so its distance to `p` is
    /// `min_u f(u)` with `f(u) = |p − c(u)| − r(u)`, convex in u. Its stationary point is
    /// `u* = u₀ + s·h / (|d|·√(1 − s²))` (u₀, h: the projection parameter and distance of `p`
    /// on the axis line `a + u·d`, `s = (r_b − r_a)/|d|`), clamped to [0, 1]; when one ball
    /// contains the other (`|s| ≥ 1`) the larger ball is the cone. Returns `(u*, point, f(u*))`:
    /// for `f > 0` the exact closest point and distance (up to rounding), for `f ≤ 0` (p inside)
    /// `point` is `p`'s projection on the boundary of the ball at `u*` and `-f` a lower bound of
    /// its depth.
    ///
    /// # Performance
    /// Three square roots, no iteration.
    pub fn closest_point(&self, p: &Vec3) -> (f64, Vec3, f64) {
        let d = geom::sub(self.b, self.a);
        let q = geom::sub(*p, self.a);
        let l2 = geom::dot(d, d);
        let dr = self.rb - self.ra;
        let u = if !(l2 > 0.0) || dr * dr >= l2 {
            if dr > 0.0 { 1.0 } else { 0.0 }
        } else {
            let qd = geom::dot(q, d);
            let u0 = qd / l2;
            let h = (geom::dot(q, q) - qd * u0).max(0.0).sqrt();
            let l = l2.sqrt();
            let s = dr / l;
            (u0 + s * h / (l * (1.0 - s * s).sqrt())).clamp(0.0, 1.0)
        };
        let c = geom::lerp(self.a, self.b, u);
        let r = self.ra + u * dr;
        let to_p = geom::sub(*p, c);
        let n = geom::norm3(&to_p);
        let dir = if n > 0.0 { geom::scale(to_p, 1.0 / n) } else { [0.0, 0.0, 1.0] };
        (u, geom::add(c, geom::scale(dir, r)), n - r)
    }

    /// The smallest ball containing the cone: `(centre, radius)`.
    pub fn bounding_sphere(&self) -> (Vec3, f64) {
        let l = dist3(&self.a, &self.b);
        if l + self.rb <= self.ra {
            return (self.a, self.ra);
        }
        if l + self.ra <= self.rb {
            return (self.b, self.rb);
        }
        let r = 0.5 * (l + self.ra + self.rb);
        let t = if l > 0.0 { (r - self.ra) / l } else { 0.0 };
        (geom::lerp(self.a, self.b, t), r)
    }

    fn scaled_uniform(&self, k: f64) -> LimbCone {
        LimbCone { a: geom::scale(self.a, k), b: geom::scale(self.b, k), ra: self.ra * k.abs(), rb: self.rb * k.abs() }
    }

    /// Support points along 2 × 64 spread directions: the vertices of an inscribed polyhedron.
    fn support_cloud(&self) -> Vec<Vector> {
        const N: usize = 64;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..N)
            .flat_map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / N as f64;
                let w = (1.0 - z * z).sqrt();
                let th = golden * i as f64;
                let d = [w * th.cos(), w * th.sin(), z];
                [to_parry_vector(&self.support(&d)), to_parry_vector(&self.support(&geom::scale(d, -1.0)))]
            })
            .collect()
    }
}

impl PointQuery for LimbCone {
    fn project_local_point(&self, pt: Vector, solid: bool) -> PointProjection {
        let p = from_parry_vector(pt);
        let (_, point, dist) = self.closest_point(&p);
        if dist > 0.0 {
            PointProjection::new(false, to_parry_vector(&point))
        } else if solid {
            PointProjection::new(true, pt)
        } else {
            local_point_projection_on_support_map(self, &mut VoronoiSimplex::new(), pt, false)
        }
    }

    fn project_local_point_and_get_feature(&self, pt: Vector) -> (PointProjection, FeatureId) {
        (self.project_local_point(pt, false), FeatureId::Face(0))
    }
}

impl RayCast for LimbCone {
    fn cast_local_ray_and_get_normal(&self, ray: &Ray, max_time_of_impact: Real, solid: bool) -> Option<RayIntersection> {
        local_ray_intersection_with_support_map_with_params(self, &mut VoronoiSimplex::new(), ray, max_time_of_impact, solid)
    }
}

/// A limb cone as a parry3d shape in the cell frame (see the module doc). `shape_type` is
/// `Custom`; mass properties are those of the polyhedron spanned by 128 support points (it is
/// inscribed: its volume is below the cone's by about 1 %); `scale_dyn` supports uniform scales
/// only (a non-uniform scale of a cone is no cone) and returns `None` otherwise.
impl Shape for LimbCone {
    fn compute_local_aabb(&self) -> ParryAabb {
        let b = self.aabb();
        ParryAabb::new(
            Vector::new(f32_down(b.min[0]), f32_down(b.min[1]), f32_down(b.min[2])),
            Vector::new(f32_up(b.max[0]), f32_up(b.max[1]), f32_up(b.max[2])),
        )
    }

    fn compute_local_bounding_sphere(&self) -> BoundingSphere {
        let (c, r) = self.bounding_sphere();
        let c32 = to_parry_vector(&c);
        // grow by the rounding of the centre so that the f32 ball still contains the cone
        BoundingSphere::new(c32, f32_up(r + dist3(&c, &from_parry_vector(c32))))
    }

    fn clone_dyn(&self) -> Box<dyn Shape> {
        Box::new(*self)
    }

    fn scale_dyn(&self, scale: Vector, _num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        let k = scale.x;
        (k == scale.y && k == scale.z).then(|| Box::new(self.scaled_uniform(k as f64)) as Box<dyn Shape>)
    }

    fn mass_properties(&self, density: Real) -> MassProperties {
        match ConvexPolyhedron::from_convex_hull(&self.support_cloud()) {
            Some(poly) => poly.mass_properties(density),
            None => MassProperties::from_ball(density, self.ra.max(self.rb) as f32),
        }
    }

    fn shape_type(&self) -> ShapeType {
        ShapeType::Custom
    }

    fn as_typed_shape(&self) -> TypedShape<'_> {
        TypedShape::Custom(self)
    }

    fn ccd_thickness(&self) -> Real {
        self.ra.min(self.rb) as f32
    }

    fn ccd_angular_thickness(&self) -> Real {
        std::f32::consts::FRAC_PI_2
    }

    fn is_convex(&self) -> bool {
        true
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(self as &dyn SupportMap)
    }
}

/// The human's shapes in one time slot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HumanShapes {
    /// One sphere per joint.
    pub spheres: [Sphere; NUM_JOINTS],
    /// One cone per bone ([`BONES`] order).
    pub cones: [LimbCone; NUM_BONES],
    /// Box of each cone.
    pub cone_aabb: [Aabb; NUM_BONES],
    /// Box of all shapes.
    pub aabb: Aabb,
}

/// How forecast spreads become radii, checked by [`crate::hazard::HazardSettings::validate`]. Part
/// of [`crate::hazard::HazardSettings`]; read from `[hazard.shapes]` as
/// [`crate::config::RawShapes`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeSettings {
    /// z-score applied to each joint's 1-σ spread (2.0 ≈ 95 % per axis for a normal spread).
    pub z: f64,
    /// Body margin per joint, m (hip, spine, neck, head, l_shoulder, l_elbow, l_hand,
    /// r_shoulder, r_elbow, r_hand): half the body's width around the tracked point; the hand
    /// margins cover the hand and fingers beyond the tracked wrist.
    pub body_margin_m: [f64; NUM_JOINTS],
    /// Grow spheres to cover the motion halfway to the neighbouring slots (see module doc).
    pub temporal_inflation: bool,
}

impl ShapeSettings {
    /// Radius of joint `joint`'s sphere: `z · σ + reach + body margin` (the reach bound is a
    /// distance and is not scaled).
    #[inline]
    pub fn sphere_radius(&self, joint: usize, sigma_m: f64, reach_m: f64) -> f64 {
        self.z * sigma_m + reach_m + self.body_margin_m.get(joint).copied().unwrap_or(0.0)
    }
}

impl Default for ShapeSettings {
    fn default() -> Self {
        Self { z: 2.0, body_margin_m: [0.15, 0.15, 0.10, 0.12, 0.08, 0.06, 0.10, 0.08, 0.06, 0.10], temporal_inflation: true }
    }
}

/// Preallocated per-slot human shapes for a whole forecast.
#[derive(Debug, Clone)]
pub struct ShapeBuffer {
    slots: Vec<HumanShapes>,
    n: usize,
    /// Union box of every slot used.
    horizon_aabb: Aabb,
    /// Temporal inflation carried from slot `n - 1` to slot `n` (see [`ShapeBuffer::extend`]).
    back: [f64; NUM_JOINTS],
    /// A slot built so far was bad (non-finite or negative input).
    bad: bool,
}

impl ShapeBuffer {
    /// Storage for the current slot plus `max_steps` predicted slots. Allocates; call once.
    pub fn new(max_steps: usize) -> Self {
        Self {
            slots: vec![HumanShapes::default(); max_steps + 1],
            n: 0,
            horizon_aabb: Aabb::EMPTY,
            back: [0.0; NUM_JOINTS],
            bad: false,
        }
    }

    /// Slots built by the last [`ShapeBuffer::build`] (current + predicted).
    pub fn slots(&self) -> &[HumanShapes] {
        self.slots.get(..self.n).unwrap_or(&[])
    }

    /// Union box of every built slot.
    pub fn horizon_aabb(&self) -> &Aabb {
        &self.horizon_aabb
    }

    /// Builds all slots from a forecast (steps beyond the capacity are dropped). Returns
    /// [`reason::GEOMETRY_FAILURE`] if a position or spread is not finite or a spread is negative
    /// (those slots get boxes that contain everything and NaN distances, which every test treats
    /// as contact), else 0.
    ///
    /// # Allocation
    /// None. Cost: one square root per joint and slot.
    pub fn build(&mut self, f: &Forecast, s: &ShapeSettings) -> u32 {
        self.build_first(f, s, usize::MAX)
    }

    /// Builds slot 0 (the current pose) only; [`ShapeBuffer::slots`] then has one entry.
    ///
    /// # Allocation
    /// None.
    pub fn build_current(&mut self, f: &Forecast, s: &ShapeSettings) -> u32 {
        self.build_first(f, s, 1)
    }

    /// Builds the slots after those already built from the same forecast, up to (not
    /// including) slot `upto` (clamped to [`ShapeBuffer::slots_available`]): after
    /// [`ShapeBuffer::build_current`], `extend(f, s, k + 1)` makes slot `k` available, so a
    /// search that stops at the first contact builds no slot beyond it. The slots are the
    /// same as [`ShapeBuffer::build`]'s. Returns the reason bits of every slot built so far.
    /// `f` and `s` must be those of the last `build_current`.
    ///
    /// # Allocation
    /// None.
    pub fn extend(&mut self, f: &Forecast, s: &ShapeSettings, upto: usize) -> u32 {
        let n = self.slots_available(f);
        let end = upto.min(n);
        let mut back = self.back;
        for k in self.n..end {
            let (p, sg, rc) = pose_at(f, k);
            let next = if k + 1 < n { Some(pose_at(f, k + 1)) } else { None };
            let Some(slot) = self.slots.get_mut(k) else { break };
            let mut all = Aabb::EMPTY;
            let mut slot_bad = false;
            for j in 0..NUM_JOINTS {
                let (sgj, rcj) = (sg[j], rc[j]);
                if !(sgj >= 0.0
                    && sgj.is_finite()
                    && rcj >= 0.0
                    && rcj.is_finite()
                    && p[j][0].is_finite()
                    && p[j][1].is_finite()
                    && p[j][2].is_finite())
                {
                    slot_bad = true;
                }
                let r = s.sphere_radius(j, sgj, rcj);
                let mut g = if s.temporal_inflation { back[j] } else { 0.0 };
                if let (true, Some((pn, sn, rn_c))) = (s.temporal_inflation, next) {
                    let rn = s.sphere_radius(j, sn[j], rn_c[j]);
                    let d = dist3(&p[j], &pn[j]);
                    let fwd = 0.5 * (d + (rn - r).max(0.0));
                    back[j] = 0.5 * (d + (r - rn).max(0.0));
                    if !fwd.is_finite() {
                        slot_bad = true;
                    }
                    g = g.max(fwd);
                }
                let sp = Sphere { c: p[j], r: r + g };
                slot.spheres[j] = sp;
                all.grow(&Aabb::of_sphere(&sp.c, sp.r));
            }
            for (b, &(pa, ch)) in BONES.iter().enumerate() {
                let (x, y) = (slot.spheres[pa], slot.spheres[ch]);
                let cone = LimbCone { a: x.c, b: y.c, ra: x.r, rb: y.r };
                slot.cones[b] = cone;
                slot.cone_aabb[b] = cone.aabb();
            }
            if slot_bad || !r_finite(&all) {
                // f64::min/max skip NaN, so a bad shape could shrink a box: make every box of
                // this slot infinite (never pruned); its NaN distances then count as contact.
                self.bad = true;
                all = Aabb::EVERYTHING;
                slot.cone_aabb = [Aabb::EVERYTHING; NUM_BONES];
            }
            slot.aabb = all;
            self.horizon_aabb.grow(&all);
            self.n = k + 1;
        }
        self.back = back;
        if self.bad { reason::GEOMETRY_FAILURE } else { 0 }
    }

    /// Number of slots the forecast provides (current + steps within capacity).
    pub fn slots_available(&self, f: &Forecast) -> usize {
        f.steps.min(f.positions.len()).min(f.sigma.len()).min(f.reach.len()).min(self.slots.len().saturating_sub(1)) + 1
    }

    fn build_first(&mut self, f: &Forecast, s: &ShapeSettings, limit: usize) -> u32 {
        self.n = 0;
        self.back = [0.0; NUM_JOINTS];
        self.bad = false;
        self.horizon_aabb = Aabb::EMPTY;
        self.extend(f, s, limit)
    }

    /// A box containing every slot's shapes that [`ShapeBuffer::build`] would make, computed
    /// without building them: the box of all sample positions grown by the largest radius plus
    /// the largest temporal inflation `(max |Δp| + max |Δr|) / 2`. Non-finite input gives
    /// [`Aabb::EVERYTHING`].
    ///
    /// # Allocation
    /// None. Cost: O(slots × joints), no square root but one.
    pub fn horizon_bound(&self, f: &Forecast, s: &ShapeSettings) -> Aabb {
        const N3: usize = NUM_JOINTS * 3;
        let n = self.slots_available(f);
        // Element-wise accumulators (vectorise well); reduced at the end. Plain comparisons
        // skip NaN, so finiteness is checked separately through a running sum.
        let mut lo = [f64::INFINITY; N3];
        let mut hi = [f64::NEG_INFINITY; N3];
        let mut d2 = [0.0f64; N3];
        let mut sg_max = [f64::NEG_INFINITY; NUM_JOINTS];
        let mut sg_min = [f64::INFINITY; NUM_JOINTS];
        let mut dsg = [0.0f64; NUM_JOINTS];
        let mut acc = [0.0f64; N3]; // element-wise sums: NaN/inf stay visible
        // Per joint the radius without margin, z·σ + reach; the check for negative σ or reach
        // goes through sg_min.
        let spread = |sg: &[f64; NUM_JOINTS], rc: &[f64; NUM_JOINTS]| {
            let mut out = [0.0f64; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                out[j] = s.z * sg[j] + rc[j];
            }
            out
        };
        let (p0, s0, r0) = pose_at(f, 0);
        let Ok(mut prev) = <&[f64; N3]>::try_from(p0.as_flattened()) else { return Aabb::EVERYTHING };
        let mut prev_s = spread(s0, r0);
        let mut acc_s = [0.0f64; NUM_JOINTS];
        for k in 0..n {
            let (p, sg_raw, rc) = pose_at(f, k);
            let sg = spread(sg_raw, rc);
            let Ok(cur) = <&[f64; N3]>::try_from(p.as_flattened()) else { return Aabb::EVERYTHING };
            for i in 0..N3 {
                let v = cur[i];
                acc[i] += v;
                lo[i] = lo[i].min(v);
                hi[i] = hi[i].max(v);
                let d = v - prev[i];
                d2[i] = d2[i].max(d * d);
            }
            for j in 0..NUM_JOINTS {
                let v = sg[j];
                acc_s[j] += v;
                sg_max[j] = sg_max[j].max(v);
                sg_min[j] = sg_min[j].min(sg_raw[j].min(rc[j]));
                dsg[j] = dsg[j].max((v - prev_s[j]).abs());
            }
            prev = cur;
            prev_s = sg;
        }
        let sum: f64 = acc.iter().sum::<f64>() + acc_s.iter().sum::<f64>();
        let mut r_max = f64::NEG_INFINITY;
        let mut dr_max: f64 = 0.0;
        let mut s_min = f64::INFINITY;
        for j in 0..NUM_JOINTS {
            r_max = r_max.max(sg_max[j] + s.body_margin_m[j]);
            dr_max = dr_max.max(dsg[j]);
            s_min = s_min.min(sg_min[j]);
        }
        let mut d2_max: f64 = 0.0;
        let mut box_lo = [f64::INFINITY; 3];
        let mut box_hi = [f64::NEG_INFINITY; 3];
        for j in 0..NUM_JOINTS {
            d2_max = d2_max.max(d2[3 * j] + d2[3 * j + 1] + d2[3 * j + 2]);
            for d in 0..3 {
                box_lo[d] = box_lo[d].min(lo[3 * j + d]);
                box_hi[d] = box_hi[d].max(hi[3 * j + d]);
            }
        }
        let g = if s.temporal_inflation { 0.5 * (d2_max.sqrt() + dr_max) } else { 0.0 };
        let e = r_max + g;
        if !sum.is_finite() || !e.is_finite() || !(s_min >= 0.0) {
            return Aabb::EVERYTHING;
        }
        Aabb { min: [box_lo[0] - e, box_lo[1] - e, box_lo[2] - e], max: [box_hi[0] + e, box_hi[1] + e, box_hi[2] + e] }
    }
}

/// Slot k's pose, 1-σ spread and reach bound (slot 0 = the current pose).
#[inline]
fn pose_at(f: &Forecast, k: usize) -> (&crate::skeleton::Pose, &[f64; NUM_JOINTS], &[f64; NUM_JOINTS]) {
    if k == 0 {
        return (&f.current, &f.current_sigma, &f.current_reach);
    }
    match (f.positions.get(k - 1), f.sigma.get(k - 1), f.reach.get(k - 1)) {
        (Some(p), Some(sg), Some(rc)) => (p, sg, rc),
        _ => (&f.current, &f.current_sigma, &f.current_reach),
    }
}

fn r_finite(b: &Aabb) -> bool {
    b.min.iter().chain(b.max.iter()).all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::rng::Rng;

    #[test]
    fn support_matches_sampling_of_the_hull() {
        let mut r = Rng::new(5);
        for _ in 0..300 {
            let cone = LimbCone {
                a: [r.unit(), r.unit(), r.unit()],
                b: [r.unit(), r.unit(), r.unit()],
                ra: 0.01 + 0.2 * r.unit(),
                rb: 0.01 + 0.2 * r.unit(),
            };
            let d = [r.unit() - 0.5, r.unit() - 0.5, r.unit() - 0.5];
            let s = cone.support(&d);
            let hs = s[0] * d[0] + s[1] * d[1] + s[2] * d[2];
            // Sample the hull: interpolated balls, points on their surfaces.
            let mut best = f64::NEG_INFINITY;
            for i in 0..=50 {
                let u = i as f64 / 50.0;
                let c = lerp(&cone.a, &cone.b, u);
                let rr = cone.ra + u * (cone.rb - cone.ra);
                for k in 0..200 {
                    let th = k as f64 * 0.1;
                    let z = 2.0 * ((k as f64 * 0.618_034) % 1.0) - 1.0;
                    let w = (1.0 - z * z).sqrt();
                    let p = [c[0] + rr * w * th.cos(), c[1] + rr * w * th.sin(), c[2] + rr * z];
                    best = best.max(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
                }
            }
            // The support value is the maximum over the hull: no sample exceeds it and the
            // densest samples come close.
            assert!(best <= hs + 1e-9, "sample {best} beyond support {hs}");
            let dn = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            assert!(hs - best < 0.02 * dn, "support {hs} far beyond samples {best}");
            // The support point itself lies in the hull (in one of the interpolated balls).
            let inside = (0..=1000).any(|i| {
                let u = i as f64 / 1000.0;
                let c = lerp(&cone.a, &cone.b, u);
                dist3(&s, &c) <= cone.ra + u * (cone.rb - cone.ra) + 1e-9
            });
            assert!(inside);
            // parry adapter agrees.
            let ps = cone.local_support_point(Vector::new(d[0] as f32, d[1] as f32, d[2] as f32));
            assert!((ps.x as f64 - s[0]).abs() < 1e-5 && (ps.z as f64 - s[2]).abs() < 1e-5);
        }
    }

    fn lerp(a: &Vec3, b: &Vec3, t: f64) -> Vec3 {
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
    }

    fn moving_forecast(steps: usize) -> Forecast {
        let mut f = Forecast::with_capacity(steps);
        f.steps = steps;
        f.dt_s = 1.0 / 60.0;
        for j in 0..NUM_JOINTS {
            f.current[j] = [0.1 * j as f64, 0.0, 1.0];
            f.current_sigma[j] = 0.01;
        }
        for k in 0..steps {
            for j in 0..NUM_JOINTS {
                f.positions[k][j] = [0.1 * j as f64, 0.02 * (k + 1) as f64, 1.0];
                f.sigma[k][j] = 0.01 + 0.002 * k as f64;
            }
        }
        f
    }

    #[test]
    fn radii_follow_sigma_and_cover_the_interval_between_steps() {
        let f = moving_forecast(10);
        let s = ShapeSettings::default();
        let mut buf = ShapeBuffer::new(30);
        assert_eq!(buf.build(&f, &s), 0);
        assert_eq!(buf.slots().len(), 11);
        let sl = &buf.slots()[3];
        let base = s.z * f.sigma[2][6] + s.body_margin_m[6];
        assert!(sl.spheres[6].r >= base);
        // Interpolated ball halfway to either neighbour is inside the slot's sphere.
        for nb in [2usize, 4] {
            let p = lerp(&f.positions[2][6], &f.positions[nb - 1][6], 0.5);
            let rn = s.z * f.sigma[nb - 1][6] + s.body_margin_m[6];
            let r_half = 0.5 * (base + rn);
            assert!(dist3(&p, &sl.spheres[6].c) + r_half <= sl.spheres[6].r + 1e-12);
        }
        let no_inf = ShapeSettings { temporal_inflation: false, ..s };
        buf.build(&f, &no_inf);
        assert!((buf.slots()[3].spheres[6].r - base).abs() < 1e-12);
        assert_eq!(buf.slots()[3].cones[5].rb, buf.slots()[3].spheres[6].r);
    }

    #[test]
    fn extending_slot_by_slot_builds_what_build_builds() {
        let mut f = moving_forecast(12);
        f.sigma[5][3] = 0.2; // a radius step: both inflation directions matter
        let s = ShapeSettings::default();
        let mut all = ShapeBuffer::new(30);
        assert_eq!(all.build(&f, &s), 0);
        let mut lazy = ShapeBuffer::new(30);
        assert_eq!(lazy.build_current(&f, &s), 0);
        assert_eq!(lazy.slots().len(), 1);
        for upto in [2usize, 3, 3, 7, 13, 40] {
            assert_eq!(lazy.extend(&f, &s, upto), 0);
            assert_eq!(lazy.slots().len(), upto.min(13));
        }
        assert_eq!(lazy.slots(), all.slots());
        assert_eq!(lazy.horizon_aabb(), all.horizon_aabb());
        // A bad step is reported once reached, and stays reported.
        f.positions[8][2][1] = f64::NAN;
        assert_eq!(lazy.build_current(&f, &s), 0);
        assert_eq!(lazy.extend(&f, &s, 8), 0, "slots 0–7 do not reach step index 8");
        assert_eq!(lazy.extend(&f, &s, 10), reason::GEOMETRY_FAILURE);
        assert_eq!(lazy.extend(&f, &s, 13), reason::GEOMETRY_FAILURE);
        assert_eq!(lazy.slots()[9].aabb, Aabb::EVERYTHING);
    }

    #[test]
    fn reach_adds_to_the_radius_unscaled_and_enters_the_horizon_bound() {
        let mut f = moving_forecast(10);
        let s = ShapeSettings { temporal_inflation: false, ..ShapeSettings::default() };
        let mut buf = ShapeBuffer::new(30);
        buf.build(&f, &s);
        let r0 = buf.slots()[3].spheres[6].r;
        let b0 = buf.horizon_bound(&f, &s);
        f.reach[2][6] = 0.25;
        f.current_reach[1] = 0.1;
        assert_eq!(buf.build(&f, &s), 0);
        assert!((buf.slots()[3].spheres[6].r - (r0 + 0.25)).abs() < 1e-12, "reach is not multiplied by z = {}", s.z);
        assert!((buf.slots()[0].spheres[1].r - (s.z * f.current_sigma[1] + 0.1 + s.body_margin_m[1])).abs() < 1e-12);
        // the quick bound grows and still contains every built sphere
        let b1 = buf.horizon_bound(&f, &s);
        assert!(b1.max[2] > b0.max[2] + 0.1, "{b0:?} → {b1:?}");
        for sl in buf.slots() {
            for sp in &sl.spheres {
                for d in 0..3 {
                    assert!(sp.c[d] - sp.r >= b1.min[d] - 1e-12 && sp.c[d] + sp.r <= b1.max[d] + 1e-12, "{sp:?} outside {b1:?}");
                }
            }
        }
        // a negative or non-finite reach is a geometry failure, like σ
        f.reach[4][0] = -0.1;
        assert_ne!(buf.build(&f, &s), 0);
        f.reach[4][0] = f64::INFINITY;
        assert_ne!(buf.build(&f, &s), 0);
    }

    #[test]
    fn nan_input_is_a_geometry_failure_and_never_prunes() {
        let mut f = moving_forecast(5);
        f.sigma[2][3] = f64::NAN;
        let mut buf = ShapeBuffer::new(5);
        assert_eq!(buf.build(&f, &ShapeSettings::default()), reason::GEOMETRY_FAILURE);
        let far = Aabb { min: [100.0; 3], max: [101.0; 3] };
        assert!(!buf.slots()[3].aabb.separated(&far, 0.0));
        let mut f = moving_forecast(5);
        f.positions[0][0][1] = f64::INFINITY;
        assert_eq!(buf.build(&f, &ShapeSettings::default()), reason::GEOMETRY_FAILURE);
    }

    #[test]
    fn horizon_bound_contains_every_built_slot() {
        let mut f = moving_forecast(30);
        for k in 0..30 {
            f.positions[k][6][2] += 0.05 * (k as f64).sin();
            f.sigma[k][3] = 0.01 + 0.01 * (k % 3) as f64;
        }
        let s = ShapeSettings::default();
        let mut buf = ShapeBuffer::new(40);
        let hb = buf.horizon_bound(&f, &s);
        buf.build(&f, &s);
        for sl in buf.slots() {
            for d in 0..3 {
                assert!(sl.aabb.min[d] >= hb.min[d] - 1e-12 && sl.aabb.max[d] <= hb.max[d] + 1e-12);
            }
        }
        assert_eq!(buf.build_current(&f, &s), 0);
        assert_eq!(buf.slots().len(), 1);
        f.sigma[4][0] = f64::NAN;
        assert_eq!(buf.horizon_bound(&f, &s), Aabb::EVERYTHING);
    }

    #[test]
    fn steps_beyond_capacity_are_dropped_not_read() {
        let f = moving_forecast(20);
        let mut buf = ShapeBuffer::new(8);
        buf.build(&f, &ShapeSettings::default());
        assert_eq!(buf.slots().len(), 9);
    }
}
