//! forewarn — a predictive safety sidecar for human-robot collaboration.
//!
//! ```text
//! online (per frame, allocation-free after start-up)
//!   PoseFrame ─► predict (validate → joint angles → window → phase (DTW) → B_i → contracted
//!                product → back-transform → per-joint σ) ─► Forecast
//!   Forecast + RobotState ─► shapes (spheres, limb cones) ─► collision vs swept volume
//!                          + SSM (ISO/TS 15066) ─► hazard decision ─► HazardFlags
//! offline
//!   recording ─► joint angles ─► cycles ─► reference ─► dense collection (Lock rrr) ─► model file
//! ```
//!
//! Modules are listed in data-path order.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod clock;
pub mod wire;
pub mod skeleton;
pub mod recording;
pub mod synth;
pub mod model;
pub mod model_file;
pub mod fit;
pub mod forecast;
pub mod phase;
pub mod predict;
pub mod robot;
pub mod shapes;
pub mod collision;
pub mod ssm;
pub mod hazard;
pub mod config;
pub mod pipeline;
pub mod ipc;
pub mod run;
pub mod eval;
pub mod latency;
