//! The forecast: what the predictor hands to the hazard-geometry stage each frame.
//!
//! Written in place by [`crate::predict`] (storage allocated once, sized from the model's
//! horizon) and read by [`crate::shapes`] / [`crate::hazard`] without copying.
//!
//! Positions are metres in the cell frame; `sigma` is the 1-σ positional spread of each joint
//! at each predicted step, in metres (the model's predictive uncertainty carried through the
//! back-transform). The hazard stage turns it into sphere radii `z · sigma + body margin`.

use crate::skeleton::{NUM_JOINTS, Pose};

/// A forecast of one person's joints over the prediction horizon.
#[derive(Debug, Clone)]
pub struct Forecast {
    /// Person id (from the pose frame).
    pub person: u32,
    /// `seq` of the newest pose frame used.
    pub pose_seq: u64,
    /// `stamp_ns` of the newest pose frame used; step i (0-based) is at
    /// `pose_stamp_ns + (i + 1) · dt_s`.
    pub pose_stamp_ns: u64,
    /// Time between predicted steps, s.
    pub dt_s: f64,
    /// Number of valid steps in `positions` / `sigma` (≤ their capacity; 0 = no forecast).
    pub steps: usize,
    /// The current (newest accepted, possibly held) pose, m.
    pub current: Pose,
    /// 1-σ uncertainty of the current pose per joint, m (tracking noise).
    pub current_sigma: [f64; NUM_JOINTS],
    /// Hard reach bound of the current pose per joint, m: how far the joint can have moved
    /// since it was last seen at the bounded human speed (held joints, late frames). Unlike σ
    /// it is a distance, not a spread: a sphere's radius is `z · σ + reach + margin`.
    pub current_reach: [f64; NUM_JOINTS],
    /// Predicted positions per step, m. Length = capacity (the model's horizon).
    pub positions: Vec<Pose>,
    /// Predicted 1-σ spread per step and joint, m. Same length as `positions`.
    pub sigma: Vec<[f64; NUM_JOINTS]>,
    /// Hard reach bound per step and joint, m, added to the radius unscaled (see
    /// `current_reach`): the conservative forecast's speed bound, a held joint's growth, the
    /// distance to the alternative a paused person may resume. Same length as `positions`.
    pub reach: Vec<[f64; NUM_JOINTS]>,
    /// [`crate::wire::reason`] bits raised by validation and prediction (pose invalid,
    /// stale, phase match poor, conservative forecast, warming up, …).
    pub reasons: u32,
    /// Bit j = joint j observed in the newest frame.
    pub valid_joints: u32,
    /// Matched index in the extended reference.
    pub phase_index: usize,
    /// Matched phase in the reference cycle, 0..1.
    pub phase: f64,
    /// DTW match cost (mean per-frame distance in angle space, radians).
    pub match_cost: f64,
    /// Index of the regression model used.
    pub model_index: usize,
}

impl Forecast {
    /// Storage for a forecast of up to `horizon` steps. Allocates; call once at start-up.
    pub fn with_capacity(horizon: usize) -> Self {
        Self {
            person: 0,
            pose_seq: 0,
            pose_stamp_ns: 0,
            dt_s: 0.0,
            steps: 0,
            current: [[0.0; 3]; NUM_JOINTS],
            current_sigma: [0.0; NUM_JOINTS],
            current_reach: [0.0; NUM_JOINTS],
            positions: vec![[[0.0; 3]; NUM_JOINTS]; horizon],
            sigma: vec![[0.0; NUM_JOINTS]; horizon],
            reach: vec![[0.0; NUM_JOINTS]; horizon],
            reasons: 0,
            valid_joints: 0,
            phase_index: 0,
            phase: 0.0,
            match_cost: 0.0,
            model_index: 0,
        }
    }

    /// Capacity in steps.
    pub fn capacity(&self) -> usize {
        self.positions.len()
    }
}
