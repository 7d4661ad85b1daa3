#!/usr/bin/env bash
# The builds CI needs that no test waits for, run by .ci/run while `cargo test` runs its tests:
# the benches, the lean sidecar with its tests, the sidecar crate without features (what a robot
# vendor builds) and crates/bridge's test build (the bridge step then only runs it). All linted:
# .ci/run exports the clippy wrapper.
#
# It runs under SCHED_IDLE (`chrt --idle 0`; `nice -n 19` where chrt is missing), which the
# children inherit: the kernel gives it a core only while no other task wants one. So it takes
# the time the tests leave idle (the real-time tests mostly sleep between frames: tests/tests.rs
# used 168 CPU-s in 128 s on two cores) and never the time of a sidecar or a robot loop under
# test. `cargo test` no longer holds the build directory's lock once its test binaries run, so
# both share one target directory.
#
# Usage: ci/beside-tests.sh (from .ci/run, after `cargo test`'s build). Exits non-zero on the
# first failing build.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "${FOREWARN_BESIDE_IDLE:-}" != 1 ]; then
    if chrt --idle 0 true 2>/dev/null; then
        FOREWARN_BESIDE_IDLE=1 exec chrt --idle 0 bash "$0" "$@"
    fi
    FOREWARN_BESIDE_IDLE=1 exec nice -n 19 bash "$0" "$@"
fi

step() { echo "-- $1 (${SECONDS} s after the tests' build)"; }

step "the benches (test profile: the tests' dependencies are reused)"
cargo test --quiet --benches --no-run 2>&1
# docs/architecture.md, "The cargo feature `tools`"
step "the lean binary and the tools without their offline part, with their tests (the sidecar crate and its tests are the same as in cargo test)"
cargo check --quiet --no-default-features --tests -p forewarn -p forewarn-tools 2>&1
step "the sidecar crate without features, its own dependency features (no clap, no workspace-hack)"
cargo check --quiet -p forewarn-sidecar --lib 2>&1
step "crates/bridge's tests, built for the bridge step"
cargo test --quiet -p forewarn-bridge --no-run 2>&1
step "done"
