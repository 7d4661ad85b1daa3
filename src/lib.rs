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

pub mod alloc_count;
pub mod cell;
pub mod clock;
pub mod collision;
pub mod config;
pub mod ensemble;
pub mod eval;
pub mod fit;
pub mod forecast;
pub mod geom;
pub mod hazard;
pub mod ipc;
pub mod latency;
pub mod model;
pub mod model_file;
pub mod phase;
pub mod pipeline;
pub mod pmqos;
pub mod predict;
pub mod recording;
pub mod robot;
pub mod run;
pub mod shapes;
pub mod skeleton;
pub mod ssm;
pub mod surprise;
pub mod synth;
pub mod wire;
