//! forewarn's zenoh bridge: one sidecar's iceoryx2 services on the network, for trackers on
//! other hosts (pose in) and remote monitors (flags and predictions out).
//!
//! * [`gate`]: every network pose sample's checks — type name, size, pinned source, clock,
//!   order — before it reaches the sidecar (pure logic).
//! * [`clock`]: the passive clock-offset estimate of a source.
//! * [`session`]: the zenoh configuration (the shipped access control, loopback by default).
//! * [`bridge`]: `forewarn bridge`, the two directions, status and liveliness.
//! * [`monitor`]: a remote reader of a cell's flags (`forewarn bridge-monitor`).
//!
//! * [`wire_bytes`]: the wire types as the bytes that travel (the crate's only `unsafe`).
//!
//! docs/bridge.md is the user's guide; docs/threat-model.md ("The network path") says what the
//! network adds to the threats and what the shipped configuration does about it.

#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod bridge;
pub mod clock;
pub mod gate;
pub mod latency;
pub mod monitor;
pub mod session;
pub mod wire_bytes;

pub use bridge::{Bridge, BridgeError, BridgeOptions, Keys, Status};
pub use gate::{GateSettings, Refusal, SourceId};
pub use session::SessionOptions;
