//! forewarn-sidecar — the sidecar library of forewarn, a predictive safety sidecar for
//! human-robot collaboration: what a robot vendor or a cell integrator depends on.
//!
//! ```text
//! online (per frame, allocation-free after start-up)
//!   PoseFrame ─► predict (validate → joint angles → window → phase (DTW) → B_i → contracted
//!                product → back-transform → per-joint σ) ─► Forecast
//!   Forecast + RobotState ─► shapes (spheres, limb cones) ─► collision vs swept volume
//!                          + SSM (ISO/TS 15066) ─► hazard decision ─► HazardFlags
//! ```
//!
//! Modules are listed in data-path order: wire and input, the per-frame path (predict →
//! hazard → pipeline → run loop). The offline side (recordings, fit, eval, the closed-loop
//! cell, latency, the robot simulator) is the crate `forewarn-tools` on top of this one; this
//! crate never depends on it (docs/architecture.md).
#![warn(missing_docs)]
#![deny(unsafe_code)]

// The test fixtures (tests/testkit.rs) name the library `forewarn::`, here as in the tests.
#[cfg(test)]
extern crate self as forewarn;
// Test and benchmark fixtures — the synthetic task and a ridge-fitted model of it — for the
// unit tests; the integration tests, benches and fuzz targets compile the same file.
#[cfg(test)]
#[allow(dead_code)]
#[path = "../../../tests/testkit.rs"]
pub(crate) mod testkit;

// Wire and input
// Wire contracts: the plain-data payloads exchanged over iceoryx2 shared memory.
pub mod wire;
// Host time: CLOCK_MONOTONIC nanoseconds, the time base of every wire stamp.
pub mod clock;
// iceoryx2 services for the wire payloads: senders, receivers, service names, capacities.
pub mod ipc;
// The sidecar's configuration: TOML + flags → checked settings.
pub mod config;
// The files built into the binary (robot, default model, default config) and `builtin:` specs.
pub mod assets;

// Prediction
// The 10-joint skeleton and the joint-angle space.
pub mod skeleton;
// The model: everything the online predictor needs, as fitted by `forewarn fit`.
pub mod model;
// The model file: versioned, checksummed binary form of a model.
pub mod model_file;
// Phase matching: where in the reference cycle is the person now?
pub mod phase;
// The run-time replay ensemble: every recorded cycle matched and replayed, the default forecaster.
pub mod ensemble;
// The online predictor: one person's pose frames in, a forecast out, every frame.
pub mod predict;
// The forecast the predictor hands to the hazard stage.
pub mod forecast;

// Hazard
// Geometry kernel: vectors, boxes, capsules, closed-form distances.
pub mod geom;
// Human shapes per time slot: a sphere per joint and a limb cone per bone.
pub mod shapes;
// Robot model: description file, kinematics, link capsules, swept-volume bounds, stopping data.
pub mod robot;
// Shape-against-robot checks per time slot.
pub mod collision;
// Speed and separation monitoring (ISO/TS 15066): the protective separation distance.
pub mod ssm;
// The continuous speed law: ISO/TS 15066's S_p solved for the robot's speed, per link.
pub mod speed_law;
// The surprise monitor: do past forecasts agree with what is observed now?
pub mod surprise;
// The hazard decision: forecast + robot state → the decision fields of the hazard flags.
pub mod hazard;

// Per frame, per person, over IPC
// The per-frame pipeline: predict + hazard for several people, the only writer of the flags' identity.
pub mod pipeline;
// The sidecar loop behind `forewarn run`: pose frames in, hazard flags out.
pub mod run;
// A Linux PM QoS CPU wake-up latency request, held while the sidecar runs.
pub mod pmqos;
// The heap-allocation counter behind the binary's global allocator.
pub mod alloc_count;

// Shared with the tools
// The one seeded random-number stream (ChaCha8) of the generator, the cell and the tests.
pub mod rng;
