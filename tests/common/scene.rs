//! A scripted person at the UR5e's bench: walks in, reaches the right hand to the robot's
//! hand-over point, retracts, walks away — with a perfect forecast per frame. Shared by the
//! hazard scenarios (`it/hazard.rs`) and the allocation tests (`no_alloc.rs`).

use std::path::Path;

use forewarn::forecast::Forecast;
use forewarn::robot::RobotModel;
use forewarn::skeleton::{NUM_JOINTS, Pose, Vec3};

/// The bundled UR5e.
pub fn ur5e() -> RobotModel {
    RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/robots/ur5e.toml")).expect("ur5e")
}

pub const DT: f64 = 1.0 / 60.0;

/// Where the scripted hand reaches: the robot's hand-over point (the plan's place point,
/// (0.10, 1.00, 0.98)), 7 cm above it.
pub const HANDOVER: Vec3 = [0.10, 1.00, 1.05];
/// Hip y of a person standing at the robot's side of the bench, in arm's reach of the
/// hand-over point.
pub const HANDOVER_STAND_Y: f64 = 0.40;
pub const STEPS: usize = 60;

/// Joint offsets from the hip of a person facing +y, hands resting forward.
pub const TEMPLATE: [Vec3; NUM_JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.02, 0.25],
    [0.0, 0.04, 0.50],
    [0.0, 0.05, 0.65],
    [-0.18, 0.04, 0.45],
    [-0.22, 0.10, 0.20],
    [-0.20, 0.25, 0.02],
    [0.18, 0.04, 0.45],
    [0.22, 0.10, 0.20],
    [0.20, 0.25, 0.02],
];

pub fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
pub fn lerp(a: &Vec3, b: &Vec3, t: f64) -> Vec3 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
}

/// A scripted person: walks in from `far_y`, stands with the hip at `stand_y`, reaches the
/// right hand to `reach` during [t_reach, t_reach + 0.7], holds until `t_back`, retracts, and
/// walks away from `t_leave`.
#[derive(Clone, Copy)]
pub struct Script {
    pub far_y: f64,
    pub stand_y: f64,
    pub t_arrive: f64,
    pub t_reach: f64,
    pub t_back: f64,
    pub t_leave: f64,
    pub reach: Vec3,
}

impl Script {
    pub fn pose(&self, t: f64) -> Pose {
        let walk_in = smooth((t - self.t_arrive) / 1.5);
        let walk_out = smooth((t - self.t_leave) / 1.5);
        let y = self.far_y + (self.stand_y - self.far_y) * walk_in + (self.far_y - self.stand_y) * walk_out;
        let hip = [0.0, y, 1.0];
        let mut p = [[0.0; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            p[j] = [hip[0] + TEMPLATE[j][0], hip[1] + TEMPLATE[j][1], hip[2] + TEMPLATE[j][2]];
        }
        let a = smooth((t - self.t_reach) / 0.7) - smooth((t - self.t_back) / 0.7);
        let hand = p[9];
        let elbow = p[8];
        p[9] = lerp(&hand, &self.reach, a);
        let elbow_to = lerp(&p[7], &self.reach, 0.45);
        p[8] = lerp(&elbow, &elbow_to, a);
        p
    }

    /// A perfect forecast at time t with spreads growing 3 cm per second of horizon.
    pub fn forecast(&self, t: f64, stamp_ns: u64, f: &mut Forecast) {
        f.pose_stamp_ns = stamp_ns;
        f.pose_seq += 1;
        f.dt_s = DT;
        f.steps = STEPS;
        f.current = self.pose(t);
        f.current_sigma = [0.01; NUM_JOINTS];
        for k in 0..STEPS {
            let tk = t + (k + 1) as f64 * DT;
            f.positions[k] = self.pose(tk);
            f.sigma[k] = [0.01 + 0.03 * (k + 1) as f64 * DT; NUM_JOINTS];
        }
        f.reasons = 0;
    }
}
