//! The integration tests, one test target: every module below is a file in tests/it/, and all
//! of them link the library once (one binary instead of one per file). Helpers shared with the
//! other target live in tests/common/; the fixtures of the synthetic task in tests/testkit.rs.
//!
//! The separate targets (Cargo.toml has `autotests = false`, so a new file is only built once
//! it is listed): `tests/no_alloc.rs`, which installs the counting `#[global_allocator]` and
//! holds every allocation test. A new test file goes into tests/it/ with a `mod` line here;
//! modules that use the tool modules (fit, eval, cell, latency) or the tool subcommands carry
//! `#[cfg(feature = "tools")]`, so that `cargo test --no-default-features` tests the sidecar.

mod common;
// The synthetic task and its ridge-fitted model (shared with the unit tests and the benches).
#[allow(dead_code)]
mod testkit;

mod it {
    mod c_header;
    mod calibrate;
    #[cfg(feature = "tools")]
    mod cell;
    mod docs;
    #[cfg(feature = "tools")]
    mod eval;
    mod failsafe;
    #[cfg(feature = "tools")]
    mod faults;
    #[cfg(feature = "tools")]
    mod fit;
    mod fresh_start;
    #[cfg(feature = "tools")]
    mod fuzz_smoke;
    mod geometry;
    mod hazard;
    mod hostile;
    mod human_accel;
    #[cfg(feature = "tools")]
    mod lock_golden;
    mod predict;
    #[cfg(feature = "tools")]
    mod recordings;
    #[cfg(feature = "tools")]
    mod rehearsal;
    mod sidecar;
    mod tracker;
    mod urdf;
}
