#!/usr/bin/env bash
# The Python peer against a real sidecar: pip-installs the official iceoryx2 package, builds
# forewarn, starts `forewarn run` (the bundled default model) and `forewarn robot-sim` on a
# private service prefix, runs examples/python/peer.py and asserts that every frame it sent was
# answered by exactly one HazardFlags, all from one publisher, and that a second hazard publisher
# (a stray process) is refused by iceoryx2 while the sidecar keeps serving (the peer exits
# non-zero otherwise).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
"$PYTHON" -m pip install --quiet --disable-pip-version-check "iceoryx2==0.10.*"

# FOREWARN_BIN: a forewarn binary already built (.ci/run passes the one `cargo test` built,
# whose library has the test fixtures on: building the plain one would compile it again)
BIN="${FOREWARN_BIN:-}"
if [ -z "$BIN" ]; then
    cargo build --quiet --bin forewarn
    BIN="${CARGO_TARGET_DIR:-target}/debug/forewarn"
fi
[ -x "$BIN" ] || { echo "no forewarn binary at $BIN"; exit 1; }
PREFIX="fw-python-peer-$$"
LOGDIR="$(mktemp -d)"

cleanup() {
    for pid in ${ROBOT_PID:-} ${SIDECAR_PID:-}; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    wait 2>/dev/null || true
}
trap cleanup EXIT

"$BIN" run --service-prefix "$PREFIX" 2>"$LOGDIR/sidecar.log" &
SIDECAR_PID=$!
"$BIN" robot-sim --service-prefix "$PREFIX" 2>"$LOGDIR/robot-sim.log" &
ROBOT_PID=$!

# Wait until the sidecar is serving.
for _ in $(seq 1 300); do
    if grep -q "sidecar ready" "$LOGDIR/sidecar.log" 2>/dev/null; then break; fi
    if ! kill -0 "$SIDECAR_PID" 2>/dev/null; then cat "$LOGDIR/sidecar.log"; exit 1; fi
    sleep 0.1
done
grep -q "sidecar ready" "$LOGDIR/sidecar.log" || { echo "sidecar did not start"; cat "$LOGDIR/sidecar.log"; exit 1; }
sleep 0.2

if "$PYTHON" examples/python/peer.py --prefix "$PREFIX" --frames 300 --rate 120 --check-single-writer \
    && kill -0 "$SIDECAR_PID" 2>/dev/null; then
    echo "1 passed, 0 failed"
else
    echo "sidecar log:"; tail -20 "$LOGDIR/sidecar.log"
    echo "0 passed, 1 failed"
    exit 1
fi
