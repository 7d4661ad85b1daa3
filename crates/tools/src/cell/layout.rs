//! Where the replayed person works relative to the robot: the cell's layouts.
//!
//! Input → output: the robot, its plan, the [`Layout`] and its placement settings → one
//! [`Placement`] per placement (the point the right hand's farthest point is moved onto, its
//! offset from the plan's hand-over point, its distance to the plan's swept volume). Called by
//! [`super::Cell::prepare`]. Deterministic; allocates the swept volume's capsules (plan samples
//! × links) once per cell.
//!
//! # Layouts
//! * [`Layout::Handover`]: the hand-over cell of the hazard evaluation: the plan's hand-over
//!   (place) point moved by each of [`super::CellSettings::reach_offsets_m`]
//!   ([`crate::eval::hazard_run::REACH_OFFSETS_M`]).
//! * [`Layout::Coexist`]: a coexistence cell: the same robot and plan, the person beside the
//!   robot's work instead of in it. For each of [`super::CellSettings::clearances_m`] (default
//!   [`COEXIST_CLEARANCES_M`]) the target starts at the hand-over point and moves along the
//!   person's side of the bench ([`person_side`]: from the robot's base toward
//!   [`crate::eval::data::STANDING_XY`], in x-y) until its distance to the plan's swept volume
//!   ([`SweptVolume`]) equals the clearance (first crossing along the ray, 1 cm steps, then
//!   bisection).
//!
//! In both the target keeps the hand-over point's height, where its clearance is measured; the
//! replayed hand lands on its x and y, its heights as recorded
//! ([`crate::eval::hazard_run::place_reach`]).

use serde::Serialize;

use super::CellError;
use crate::geom::{Vec3, dist_point_segment, unit_or};
use crate::plan::{PickPlaceSettings, Plan};
use crate::robot::{Capsule, MAX_LINKS, RobotModel};

/// Default clearances of the coexist layout: the hand's farthest point this far from the plan's
/// swept volume, m.
pub const COEXIST_CLEARANCES_M: [f64; 3] = [0.30, 0.45, 0.60];

/// Farthest the coexist search moves from the hand-over point, m.
const SEARCH_RANGE_M: f64 = 10.0;
/// Step of the coexist search before the bisection, m.
const SEARCH_STEP_M: f64 = 0.01;

/// Where the person works (see the module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// The reach lands on the hand-over point moved by each reach offset.
    #[default]
    Handover,
    /// The reach lands beside the plan's swept volume, at each clearance.
    Coexist,
}

impl Layout {
    /// Stable name (JSON, CLI).
    pub fn name(self) -> &'static str {
        match self {
            Layout::Handover => "handover",
            Layout::Coexist => "coexist",
        }
    }
}

/// One placement of the replayed person.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Placement {
    /// The target's offset from the hand-over point, (x, y), m.
    pub offset_m: [f64; 2],
    /// Where the right hand's farthest point lands (x, y; z: the hand-over point's), m.
    pub target_m: Vec3,
    /// Distance from the target to the plan's swept volume, m (< 0: inside it).
    pub clearance_m: f64,
}

/// The volume the robot's link capsules sweep over its whole plan, as one capsule per link and
/// plan sample.
#[derive(Debug, Clone)]
pub struct SweptVolume {
    capsules: Vec<Capsule>,
}

impl SweptVolume {
    /// The link capsules at every sample of `plan`.
    pub fn of_plan(robot: &RobotModel, plan: &Plan) -> Self {
        let n = robot.n_links().min(MAX_LINKS);
        let mut capsules = Vec::with_capacity(plan.q.len() * n);
        let mut caps = [Capsule::default(); MAX_LINKS];
        for q in &plan.q {
            robot.capsules_into(q, &mut caps);
            capsules.extend_from_slice(&caps[..n]);
        }
        Self { capsules }
    }

    /// The capsules (link-major within each plan sample).
    pub fn capsules(&self) -> &[Capsule] {
        &self.capsules
    }

    /// Distance from `p` to the volume's surface: the minimum over the capsules of the
    /// point-to-capsule-surface distance, m (< 0 inside; +∞ for an empty volume).
    pub fn distance(&self, p: &Vec3) -> f64 {
        self.capsules.iter().map(|c| dist_point_segment(p, &c.a, &c.b) - c.r).fold(f64::INFINITY, f64::min)
    }
}

/// The person's side of the bench, a unit x-y direction: from the robot's base toward where the
/// person stands ([`crate::eval::data::STANDING_XY`]); −y when the two coincide in x-y.
pub fn person_side(robot: &RobotModel) -> [f64; 2] {
    let s = crate::eval::data::STANDING_XY;
    let d = unit_or([s[0] - robot.base.t.x, s[1] - robot.base.t.y, 0.0], [0.0, -1.0, 0.0]);
    [d[0], d[1]]
}

/// The placements of `layout` (see the module doc).
///
/// # Errors
/// [`CellError::Settings`] when a clearance cannot be met along the person's side within 10 m
/// of the hand-over point, or the hand-over point is already farther than it from the volume.
pub fn placements(
    layout: Layout,
    robot: &RobotModel,
    plan: &Plan,
    place: &PickPlaceSettings,
    reach_offsets_m: &[[f64; 2]],
    clearances_m: &[f64],
) -> Result<Vec<Placement>, CellError> {
    let p = place.place;
    let swept = SweptVolume::of_plan(robot, plan);
    match layout {
        Layout::Handover => Ok(reach_offsets_m
            .iter()
            .map(|o| {
                let target_m = [p[0] + o[0], p[1] + o[1], p[2]];
                Placement { offset_m: *o, target_m, clearance_m: swept.distance(&target_m) }
            })
            .collect()),
        Layout::Coexist => {
            let dir = person_side(robot);
            clearances_m
                .iter()
                .map(|&c| {
                    let t = along_to_clearance(&swept, p, dir, c)?;
                    let target_m = [p[0] + t * dir[0], p[1] + t * dir[1], p[2]];
                    Ok(Placement {
                        offset_m: [target_m[0] - p[0], target_m[1] - p[1]],
                        target_m,
                        clearance_m: swept.distance(&target_m),
                    })
                })
                .collect()
        }
    }
}

/// The first distance `t` along `dir` from `from` at which the volume is `clearance` away.
fn along_to_clearance(swept: &SweptVolume, from: Vec3, dir: [f64; 2], clearance: f64) -> Result<f64, CellError> {
    let gap = |t: f64| swept.distance(&[from[0] + t * dir[0], from[1] + t * dir[1], from[2]]) - clearance;
    let g0 = gap(0.0);
    if g0.is_nan() || g0 >= 0.0 {
        return Err(CellError::Settings(format!(
            "coexist clearance {clearance} m: the hand-over point is already {:.3} m from the plan's swept volume",
            g0 + clearance
        )));
    }
    let steps = (SEARCH_RANGE_M / SEARCH_STEP_M).round() as usize;
    let Some(k) = (1..=steps).find(|&k| gap(k as f64 * SEARCH_STEP_M) >= 0.0) else {
        return Err(CellError::Settings(format!(
            "coexist clearance {clearance} m: not reached within {SEARCH_RANGE_M} m of the hand-over point toward the person"
        )));
    };
    let (mut lo, mut hi) = ((k - 1) as f64 * SEARCH_STEP_M, k as f64 * SEARCH_STEP_M);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if gap(mid) >= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::pick_and_place;
    use crate::test_robot::ur5e;

    fn bundled() -> (RobotModel, Plan, PickPlaceSettings) {
        let m = ur5e();
        let s = PickPlaceSettings::default();
        let plan = pick_and_place(&m, &s).unwrap();
        (m, plan, s)
    }

    #[test]
    fn the_hand_over_point_is_inside_the_swept_volume_and_the_person_is_at_minus_y() {
        let (m, plan, s) = bundled();
        let swept = SweptVolume::of_plan(&m, &plan);
        assert_eq!(swept.capsules().len(), plan.q.len() * m.n_links());
        // The tool centre point is the end of the tool capsule (0.05 m) at the place point.
        let d = swept.distance(&s.place);
        assert!((d + 0.05).abs() < 1e-6, "{d}");
        assert_eq!(person_side(&m), [0.0, -1.0]);
    }

    #[test]
    fn coexist_targets_meet_their_clearances_toward_the_person() {
        let (m, plan, s) = bundled();
        let swept = SweptVolume::of_plan(&m, &plan);
        let p = placements(Layout::Coexist, &m, &plan, &s, &[], &COEXIST_CLEARANCES_M).unwrap();
        assert_eq!(p.len(), 3);
        for (pl, c) in p.iter().zip(COEXIST_CLEARANCES_M) {
            assert!((swept.distance(&pl.target_m) - c).abs() < 1e-9, "{pl:?}");
            assert!((pl.clearance_m - c).abs() < 1e-9, "{pl:?}");
            assert_eq!((pl.target_m[0], pl.target_m[2]), (s.place[0], s.place[2]));
            assert_eq!(pl.offset_m, [0.0, pl.target_m[1] - s.place[1]]);
            // The first crossing: nearer the hand-over point the volume is closer.
            let nearer = [pl.target_m[0], pl.target_m[1] + 0.005, pl.target_m[2]];
            assert!(swept.distance(&nearer) < c);
        }
        assert!(p[0].target_m[1] > p[1].target_m[1] && p[1].target_m[1] > p[2].target_m[1]);
        // The hand-over layout keeps its offsets and reports how far each is from the volume.
        let h = placements(Layout::Handover, &m, &plan, &s, &crate::eval::hazard_run::REACH_OFFSETS_M, &[]).unwrap();
        assert_eq!(h.iter().map(|p| p.offset_m).collect::<Vec<_>>(), crate::eval::hazard_run::REACH_OFFSETS_M.to_vec());
        assert!(h[0].clearance_m < 0.0);
        // Unreachable clearances are named.
        let e = placements(Layout::Coexist, &m, &plan, &s, &[], &[20.0]).unwrap_err().to_string();
        assert!(e.contains("coexist clearance 20"), "{e}");
    }
}
