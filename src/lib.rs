// The crate doc is the README: its example is a doctest of this facade.
#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub use forewarn_sidecar::*;
pub use forewarn_tools::*;
pub use {forewarn_sidecar, forewarn_tools};
