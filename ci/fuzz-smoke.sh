#!/usr/bin/env bash
# Fuzz smoke run for CI (stable toolchain): the fuzz targets' entry points under a fixed-seed
# proptest run plus every seed of fuzz/corpus/ (tests/it/fuzz_smoke.rs). A few seconds.
#
# Longer, coverage-guided runs need nightly and cargo-fuzz (not on CI's machine):
#   cargo install cargo-fuzz
#   cargo +nightly fuzz run recording_csv -- -max_total_time=600
#   cargo +nightly fuzz run frame_validation -- -max_total_time=600
# (targets: recording_csv, recording_acclaim, recording_kth, config, frame_validation).
# New interesting inputs land in fuzz/corpus/<target>/; keep the small ones in the repo.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --test tests it::fuzz_smoke 2>&1
if command -v cargo-fuzz >/dev/null && rustup toolchain list 2>/dev/null | grep -q nightly; then
  for t in recording_csv recording_acclaim recording_kth config frame_validation; do
    cargo +nightly fuzz run "$t" -- -max_total_time="${FUZZ_SECONDS:-30}"
  done
else
  echo "cargo-fuzz or nightly not available: coverage-guided fuzzing skipped (proptest smoke ran)"
fi
