//! forewarn-tools — forewarn's tools on top of the sidecar library (`forewarn-sidecar`):
//! recordings in, body-tracker adapters, camera calibration, the synthetic task, the robot
//! simulator (plan and follower); with the feature `offline` (on by default) the offline and
//! measuring side — fit, eval, the closed-loop cell, latency.
//!
//! ```text
//! offline
//!   recording ─► joint angles ─► cycles ─► reference ─► dense collection (Lock rrr) ─► model file
//! ```
#![warn(missing_docs)]
#![deny(unsafe_code)]

// The test fixtures (tests/testkit.rs) name the library `forewarn::`, here as in the tests.
#[cfg(test)]
extern crate self as forewarn;
#[cfg(test)]
#[allow(dead_code)]
#[path = "../../../tests/testkit.rs"]
pub(crate) mod testkit;

// The sidecar's modules under their usual names, so that `crate::hazard` reads the same in both
// crates (not re-exported: `forewarn::` is the facade's job).
#[allow(unused_imports)]
pub(crate) use forewarn_sidecar::{
    alloc_count, assets, clock, collision, config, ensemble, forecast, geom, hazard, ipc, model, model_file, phase, pipeline,
    pmqos, predict, rng, robot, run, shapes, skeleton, speed_law, ssm, surprise, wire,
};

// Data
// Body-tracker keypoint layouts (COCO, OpenPose, MediaPipe, Azure Kinect, ZED) → the skeleton.
pub mod tracker;
// Recordings in: motion-capture files → the 10-joint skeleton in the cell frame.
pub mod recording;
// The bundled synthetic task and surprise motions (generated, not captured).
pub mod synth;
// Tracker extrinsics: the rigid transform camera → cell fitted from measured point pairs.
pub mod calibrate;
// The simulated robot: the pick-and-place plan and the follower that obeys the hazard flags.
pub mod follower;
pub mod plan;

// The offline and measuring side
// *offline*: offline fitting — cycles, reference, Lock rrr, the dense collection, uncertainty.
#[cfg(feature = "offline")]
pub mod fit;
// *offline*: evaluation — prediction error, baselines, coverage, hazard detection.
#[cfg(feature = "offline")]
pub mod eval;
// *offline*: the closed loop (person, sidecar, obeying robot) simulated in one process.
#[cfg(feature = "offline")]
pub mod cell;
// *offline*: end-to-end latency measurement over real shared memory.
#[cfg(feature = "offline")]
pub mod latency;

// The bundled UR5e for the unit tests (the sidecar's own test helper is private to its crate).
#[cfg(test)]
pub(crate) mod test_robot {
    pub(crate) fn ur5e() -> crate::robot::RobotModel {
        crate::robot::RobotModel::from_toml_str(crate::assets::UR5E_TOML, crate::assets::DEFAULT_ROBOT_FILE)
            .expect("the bundled UR5e loads")
    }
}
