//! forewarn — a predictive safety sidecar for human-robot collaboration.
//!
//! This facade re-exports the workspace's two libraries under one name, `forewarn::`, for the
//! binary, the integration tests, the benches and the fuzz targets:
//!
//! * [`forewarn_sidecar`] (crates/sidecar): what runs next to the robot — wire contracts, the
//!   predictor, shapes, the robot model, collision, SSM, the hazard decision, the pipeline and
//!   the run loop. A robot vendor depends on this crate alone.
//! * [`forewarn_tools`] (crates/tools): recordings, tracker adapters, calibration, the synthetic
//!   task, the robot simulator and, with the feature `tools` (on by default), fit, eval, the
//!   closed-loop cell and latency.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub use forewarn_sidecar::*;
pub use forewarn_tools::*;
pub use {forewarn_sidecar, forewarn_tools};
