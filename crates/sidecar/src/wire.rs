//! Wire contracts: the plain-data payloads exchanged over iceoryx2 shared memory.
//!
//! Every type here is `#[repr(C)]`, has only fixed-size numeric fields (no pointers, `Vec` or
//! `String`), has no implicit padding (explicit `_pad`/`_reserved` fields where alignment needs
//! them, always written as zero), and carries a stable `#[type_name]` so that a C, C++ or Python
//! peer can open the same service with a matching struct. The layouts are pinned by tests
//! (size, alignment, every field offset) and documented as tables in docs/wire.md, which
//! `tests/it/docs.rs` checks against this module; the C header is `include/forewarn_wire.h`.
//!
//! Units: metres, radians, seconds; stamps are `CLOCK_MONOTONIC` nanoseconds of the host
//! ([`crate::clock::monotonic_ns`]). Frame: the cell frame, z up.
//!
//! Allocation: none; all types are `Copy` and zero-initialisable.

use iceoryx2::prelude::ZeroCopySend;

use crate::skeleton::NUM_JOINTS;

/// Maximum number of robot joints in a [`RobotState`].
pub const MAX_ROBOT_JOINTS: usize = 8;
/// Maximum number of planned waypoints in a [`RobotState`].
pub const MAX_PLAN_STEPS: usize = 128;
/// Maximum number of predicted steps in a [`Prediction`] (1 s at 120 Hz fits).
pub const MAX_HORIZON: usize = 128;

/// Stable iceoryx2 type names of the payloads (a peer states the same string).
pub mod type_names {
    /// [`super::PoseFrame`].
    pub const POSE_FRAME: &str = "forewarn::PoseFrame.v1";
    /// [`super::RobotState`].
    pub const ROBOT_STATE: &str = "forewarn::RobotState.v1";
    /// [`super::HazardFlags`].
    pub const HAZARD_FLAGS: &str = "forewarn::HazardFlags.v1";
    /// [`super::Prediction`].
    pub const PREDICTION: &str = "forewarn::Prediction.v1";
}

/// One tracked person's pose at one instant, from the pose tracker.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("forewarn::PoseFrame.v1")]
#[repr(C)]
pub struct PoseFrame {
    /// Publisher's sequence number, +1 per frame of this person.
    pub seq: u64,
    /// Capture time, CLOCK_MONOTONIC ns.
    pub stamp_ns: u64,
    /// Person id (stable while tracked).
    pub person: u32,
    /// Bit j set = joint j tracked in this frame.
    pub valid: u32,
    /// Joint positions, metres, cell frame, in [`crate::skeleton::Joint`] order.
    pub joints: [[f32; 3]; NUM_JOINTS],
}

impl Default for PoseFrame {
    fn default() -> Self {
        Self { seq: 0, stamp_ns: 0, person: 0, valid: 0, joints: [[0.0; 3]; NUM_JOINTS] }
    }
}

/// All ten joints valid.
pub const ALL_JOINTS_VALID: u32 = (1 << NUM_JOINTS) - 1;

/// The robot's current state and its planned motion over the horizon, from the robot loop.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("forewarn::RobotState.v1")]
#[repr(C)]
pub struct RobotState {
    /// Publisher's sequence number.
    pub seq: u64,
    /// Time of `q`/`qd`, CLOCK_MONOTONIC ns.
    pub stamp_ns: u64,
    /// Time of plan waypoint 0, CLOCK_MONOTONIC ns.
    pub plan_start_ns: u64,
    /// Time between plan waypoints, ns.
    pub plan_dt_ns: u64,
    /// Number of joints used (≤ [`MAX_ROBOT_JOINTS`]).
    pub n_joints: u32,
    /// Number of plan waypoints used (≤ [`MAX_PLAN_STEPS`]).
    pub n_plan: u32,
    /// Robot id (for cells with several robots).
    pub robot: u32,
    /// Status bits ([`robot_status`]).
    pub status: u32,
    /// Current joint positions, rad (or m for prismatic joints).
    pub q: [f32; MAX_ROBOT_JOINTS],
    /// Current joint velocities, rad/s.
    pub qd: [f32; MAX_ROBOT_JOINTS],
    /// Planned joint positions; row i is waypoint i at `plan_start_ns + i · plan_dt_ns`.
    pub plan: [[f32; MAX_ROBOT_JOINTS]; MAX_PLAN_STEPS],
}

impl Default for RobotState {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            plan_start_ns: 0,
            plan_dt_ns: 0,
            n_joints: 0,
            n_plan: 0,
            robot: 0,
            status: 0,
            q: [0.0; MAX_ROBOT_JOINTS],
            qd: [0.0; MAX_ROBOT_JOINTS],
            plan: [[0.0; MAX_ROBOT_JOINTS]; MAX_PLAN_STEPS],
        }
    }
}

/// Bits of [`RobotState::status`].
pub mod robot_status {
    /// The robot is in a protective or emergency stop already.
    pub const STOPPED: u32 = 1 << 0;
    /// The robot runs at reduced speed on request of a previous `SLOW`.
    pub const REDUCED_SPEED: u32 = 1 << 1;
}

/// Hazard level, the robot-facing decision. Ordered: a larger value is more restrictive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u32)]
pub enum Level {
    /// No hazard: full speed allowed.
    Clear = 0,
    /// Slow down to `speed_scale`.
    Slow = 1,
    /// Protective stop.
    Stop = 2,
}

impl Level {
    /// From the wire value; anything unknown is `Stop` (fail safe).
    pub fn from_u32(v: u32) -> Level {
        match v {
            0 => Level::Clear,
            1 => Level::Slow,
            _ => Level::Stop,
        }
    }
    /// Upper-case name as printed in tables.
    pub fn name(self) -> &'static str {
        match self {
            Level::Clear => "CLEAR",
            Level::Slow => "SLOW",
            Level::Stop => "STOP",
        }
    }
}

/// Bits of [`HazardFlags::reasons`] (and of the predictor's status word, which feeds them).
pub mod reason {
    /// A human shape intersects the robot's swept volume within the horizon.
    pub const PREDICTED_CONTACT: u32 = 1 << 0;
    /// Current separation below the ISO/TS 15066 protective separation distance.
    pub const SEPARATION_BELOW_PROTECTIVE: u32 = 1 << 1;
    /// No pose frame within the watchdog time.
    pub const POSE_STALE: u32 = 1 << 2;
    /// Pose frame unusable: NaN/inf/out-of-range coordinates or invalid joints.
    pub const POSE_INVALID: u32 = 1 << 3;
    /// No robot state within the watchdog time.
    pub const ROBOT_STATE_STALE: u32 = 1 << 4;
    /// Robot state unusable (bad counts, NaN, plan out of limits).
    pub const ROBOT_STATE_INVALID: u32 = 1 << 5;
    /// The observed motion does not match the reference cycle well.
    pub const PHASE_MATCH_POOR: u32 = 1 << 6;
    /// The sidecar missed its per-frame budget.
    pub const INTERNAL_OVERRUN: u32 = 1 << 7;
    /// Sequence number went back, repeated or jumped.
    pub const SEQUENCE_ANOMALY: u32 = 1 << 8;
    /// Time stamps jumped, came from the future or the far past, or the rate is off the model's.
    pub const TIMING_ANOMALY: u32 = 1 << 9;
    /// A joint jumped implausibly far, or a bone length left its tolerance.
    pub const IMPLAUSIBLE_MOTION: u32 = 1 << 10;
    /// The forecast is the conservative fallback (held pose, inflated radii), not the model's.
    pub const CONSERVATIVE_FORECAST: u32 = 1 << 11;
    /// Not enough history yet to predict (window filling).
    pub const WARMING_UP: u32 = 1 << 12;
    /// Margin to the protective distance or to contact is small (SLOW).
    pub const MARGIN_SMALL: u32 = 1 << 13;
    /// A geometry query was unsupported or failed; treated as contact.
    pub const GEOMETRY_FAILURE: u32 = 1 << 14;
    /// More people tracked than the configured maximum.
    pub const PERSON_CAPACITY: u32 = 1 << 15;
    /// This message is a timer heartbeat, not an answer to a new pose frame.
    pub const HEARTBEAT: u32 = 1 << 16;
    /// Level held up by hysteresis after the cause cleared.
    pub const HYSTERESIS_HOLD: u32 = 1 << 17;
    /// The protective distance `protective_distance_m` took its human term S_h from the
    /// monitored person's trusted forecast (`ssm.human_speed = predicted`), not from the ISO
    /// 13855 approach speeds.
    pub const PREDICTED_SEPARATION: u32 = 1 << 18;
    /// The speed request was lowered below what the safety term allows, to the speed the
    /// forecast's central path will let it allow later (`[hazard] anticipate`): slowing early.
    pub const ANTICIPATED: u32 = 1 << 19;
    /// The person's stream resumed after a pose-stale gap (a source change, a tracker restart,
    /// an identity swap: the person's recent motion is unknown); `STOP` until the predictor is
    /// warm again.
    pub const RESUMED_COLD: u32 = 1 << 20;

    /// Names of the bits, in bit order (for logs and tables).
    pub const NAMES: [&str; 21] = [
        "predicted_contact",
        "separation_below_protective",
        "pose_stale",
        "pose_invalid",
        "robot_state_stale",
        "robot_state_invalid",
        "phase_match_poor",
        "internal_overrun",
        "sequence_anomaly",
        "timing_anomaly",
        "implausible_motion",
        "conservative_forecast",
        "warming_up",
        "margin_small",
        "geometry_failure",
        "person_capacity",
        "heartbeat",
        "hysteresis_hold",
        "predicted_separation",
        "anticipated",
        "resumed_cold",
    ];
}

/// The sidecar's answer to one pose frame (or a heartbeat), for the robot control loop.
///
/// A robot loop must treat a missing `HazardFlags` heartbeat (none newer than its own watchdog)
/// as [`Level::Stop`], and any unknown `level` value as `Stop`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("forewarn::HazardFlags.v1")]
#[repr(C)]
pub struct HazardFlags {
    /// Sidecar's own sequence number, +1 per message on this service.
    pub seq: u64,
    /// `seq` of the pose frame answered (0 for a heartbeat before any frame).
    pub pose_seq: u64,
    /// `stamp_ns` of the pose frame answered.
    pub pose_stamp_ns: u64,
    /// When this message was published, CLOCK_MONOTONIC ns.
    pub publish_ns: u64,
    /// Sidecar compute time for this frame (validate → flags), ns.
    pub compute_ns: u64,
    /// `seq` of the robot state used (0 = none).
    pub robot_seq: u64,
    /// Person answered.
    pub person: u32,
    /// [`Level`] as u32: 0 CLEAR, 1 SLOW, 2 STOP.
    pub level: u32,
    /// [`reason`] bit set.
    pub reasons: u32,
    /// Bit j = joint j involved in the hazard.
    pub joints: u32,
    /// Bit b = bone (limb cone) b involved, see [`crate::skeleton::BONES`].
    pub limbs: u32,
    /// Bit i = robot link i involved.
    pub links: u32,
    /// Matched index in the extended reference.
    pub phase_index: u32,
    /// Index of the regression model used.
    pub model_index: u32,
    /// Current minimum separation between the person's shapes and the robot's links, m.
    pub min_separation_m: f32,
    /// ISO/TS 15066 protective separation distance S_p, m.
    pub protective_distance_m: f32,
    /// Earliest predicted time to contact, s (+inf = none within the horizon).
    pub time_to_contact_s: f32,
    /// Recommended speed scale, 0 (stop) .. 1 (full speed).
    pub speed_scale: f32,
    /// DTW match cost of the phase match (per frame, radians).
    pub match_cost: f32,
    /// Matched phase in the reference cycle, 0..1.
    pub phase: f32,
    /// Reserved, zero.
    pub _reserved: [u32; 2],
}

impl Default for HazardFlags {
    fn default() -> Self {
        Self {
            seq: 0,
            pose_seq: 0,
            pose_stamp_ns: 0,
            publish_ns: 0,
            compute_ns: 0,
            robot_seq: 0,
            person: 0,
            level: Level::Stop as u32,
            reasons: 0,
            joints: 0,
            limbs: 0,
            links: 0,
            phase_index: 0,
            model_index: 0,
            min_separation_m: 0.0,
            protective_distance_m: 0.0,
            time_to_contact_s: f32::INFINITY,
            speed_scale: 0.0,
            match_cost: 0.0,
            phase: 0.0,
            _reserved: [0; 2],
        }
    }
}

impl HazardFlags {
    /// The level, unknown values read as `Stop`.
    pub fn level(&self) -> Level {
        Level::from_u32(self.level)
    }
}

/// The predicted positions and radii per step, for viewers (optional service).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("forewarn::Prediction.v1")]
#[repr(C)]
pub struct Prediction {
    /// Same as the matching `HazardFlags::seq`.
    pub seq: u64,
    /// `seq` of the pose frame the prediction starts from.
    pub pose_seq: u64,
    /// `stamp_ns` of that pose frame; step i is at `pose_stamp_ns + (i+1)·step_dt_ns`.
    pub pose_stamp_ns: u64,
    /// Time between predicted steps, ns.
    pub step_dt_ns: u64,
    /// Person.
    pub person: u32,
    /// Steps used (≤ [`MAX_HORIZON`]).
    pub n_steps: u32,
    /// Hazard level decided with this prediction.
    pub level: u32,
    /// Reserved, zero.
    pub _pad: u32,
    /// Current (last observed) joint positions, m.
    pub current: [[f32; 3]; NUM_JOINTS],
    /// Sphere radius per joint at the current pose, m.
    pub current_radius: [f32; NUM_JOINTS],
    /// Predicted joint positions per step, m.
    pub positions: [[[f32; 3]; NUM_JOINTS]; MAX_HORIZON],
    /// Sphere radius per step and joint, m (z × spread + reach bound + body margin).
    pub radii: [[f32; NUM_JOINTS]; MAX_HORIZON],
}

impl Default for Prediction {
    fn default() -> Self {
        Self {
            seq: 0,
            pose_seq: 0,
            pose_stamp_ns: 0,
            step_dt_ns: 0,
            person: 0,
            n_steps: 0,
            level: Level::Stop as u32,
            _pad: 0,
            current: [[0.0; 3]; NUM_JOINTS],
            current_radius: [0.0; NUM_JOINTS],
            positions: [[[0.0; 3]; NUM_JOINTS]; MAX_HORIZON],
            radii: [[0.0; NUM_JOINTS]; MAX_HORIZON],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn pose_frame_layout_is_pinned() {
        assert_eq!(size_of::<PoseFrame>(), 144);
        assert_eq!(align_of::<PoseFrame>(), 8);
        assert_eq!(offset_of!(PoseFrame, seq), 0);
        assert_eq!(offset_of!(PoseFrame, stamp_ns), 8);
        assert_eq!(offset_of!(PoseFrame, person), 16);
        assert_eq!(offset_of!(PoseFrame, valid), 20);
        assert_eq!(offset_of!(PoseFrame, joints), 24);
    }

    #[test]
    fn robot_state_layout_is_pinned() {
        assert_eq!(size_of::<RobotState>(), 4208);
        assert_eq!(align_of::<RobotState>(), 8);
        assert_eq!(offset_of!(RobotState, seq), 0);
        assert_eq!(offset_of!(RobotState, stamp_ns), 8);
        assert_eq!(offset_of!(RobotState, plan_start_ns), 16);
        assert_eq!(offset_of!(RobotState, plan_dt_ns), 24);
        assert_eq!(offset_of!(RobotState, n_joints), 32);
        assert_eq!(offset_of!(RobotState, n_plan), 36);
        assert_eq!(offset_of!(RobotState, robot), 40);
        assert_eq!(offset_of!(RobotState, status), 44);
        assert_eq!(offset_of!(RobotState, q), 48);
        assert_eq!(offset_of!(RobotState, qd), 80);
        assert_eq!(offset_of!(RobotState, plan), 112);
    }

    #[test]
    fn hazard_flags_layout_is_pinned() {
        assert_eq!(size_of::<HazardFlags>(), 112);
        assert_eq!(align_of::<HazardFlags>(), 8);
        let offs = [
            offset_of!(HazardFlags, seq),
            offset_of!(HazardFlags, pose_seq),
            offset_of!(HazardFlags, pose_stamp_ns),
            offset_of!(HazardFlags, publish_ns),
            offset_of!(HazardFlags, compute_ns),
            offset_of!(HazardFlags, robot_seq),
            offset_of!(HazardFlags, person),
            offset_of!(HazardFlags, level),
            offset_of!(HazardFlags, reasons),
            offset_of!(HazardFlags, joints),
            offset_of!(HazardFlags, limbs),
            offset_of!(HazardFlags, links),
            offset_of!(HazardFlags, phase_index),
            offset_of!(HazardFlags, model_index),
            offset_of!(HazardFlags, min_separation_m),
            offset_of!(HazardFlags, protective_distance_m),
            offset_of!(HazardFlags, time_to_contact_s),
            offset_of!(HazardFlags, speed_scale),
            offset_of!(HazardFlags, match_cost),
            offset_of!(HazardFlags, phase),
            offset_of!(HazardFlags, _reserved),
        ];
        assert_eq!(offs, [0, 8, 16, 24, 32, 40, 48, 52, 56, 60, 64, 68, 72, 76, 80, 84, 88, 92, 96, 100, 104]);
    }

    #[test]
    fn prediction_layout_is_pinned() {
        assert_eq!(size_of::<Prediction>(), 20688);
        assert_eq!(align_of::<Prediction>(), 8);
        assert_eq!(offset_of!(Prediction, person), 32);
        assert_eq!(offset_of!(Prediction, n_steps), 36);
        assert_eq!(offset_of!(Prediction, level), 40);
        assert_eq!(offset_of!(Prediction, current), 48);
        assert_eq!(offset_of!(Prediction, current_radius), 168);
        assert_eq!(offset_of!(Prediction, positions), 208);
        assert_eq!(offset_of!(Prediction, radii), 15568);
    }

    #[test]
    #[allow(unsafe_code)]
    fn type_names_are_stable() {
        // SAFETY: `type_name` is an unsafe trait fn only because implementors promise the
        // name is unique; reading it has no preconditions.
        unsafe {
            assert_eq!(PoseFrame::type_name(), type_names::POSE_FRAME);
            assert_eq!(RobotState::type_name(), type_names::ROBOT_STATE);
            assert_eq!(HazardFlags::type_name(), type_names::HAZARD_FLAGS);
            assert_eq!(Prediction::type_name(), type_names::PREDICTION);
        }
    }

    #[test]
    fn unknown_level_reads_as_stop() {
        assert_eq!(Level::from_u32(7), Level::Stop);
        assert!(Level::Stop > Level::Slow && Level::Slow > Level::Clear);
        assert_eq!(HazardFlags::default().level(), Level::Stop);
        assert_eq!(reason::NAMES.len(), 21);
        assert_eq!(1u32 << (reason::NAMES.len() - 1), reason::RESUMED_COLD);
    }
}
