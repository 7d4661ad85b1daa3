#!/usr/bin/env bash
# The Python peers against a real sidecar: pip-installs the official iceoryx2 package and ur_rtde
# (examples/python/requirements.txt; ur_rtde for its interface signatures only: no robot here),
# builds forewarn, starts `forewarn run` (the bundled default model) and `forewarn robot-sim` on a
# private service prefix, and checks:
# 1. examples/python/peer.py: every frame it sent answered by exactly one HazardFlags, all from
#    one publisher, and a second hazard publisher (a stray process) refused by iceoryx2 while the
#    sidecar keeps serving;
# 2. examples/python/tracker_peer.py: a person of the synthetic task as COCO-17 keypoints, mapped
#    by forewarn_tracker.py, walking up to the robot: every frame answered, a STOP for the
#    separation;
# 3. examples/python/ur_rtde_adapter.py --stub in place of robot-sim: it publishes the simulated
#    controller's state and follows the flags;
# 4. the unit and integration tests of examples/python/test_*.py (the tracker tables against
#    `forewarn convert`, the control-loop rules, the UR adapter against the RTDE stub and a real
#    sidecar of its own).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
"$PYTHON" -m pip install --quiet --disable-pip-version-check -r examples/python/requirements.txt

# FOREWARN_BIN: a forewarn binary already built (.ci/run passes the one `cargo test` built,
# whose library has the test fixtures on: building the plain one would compile it again)
BIN="${FOREWARN_BIN:-}"
if [ -z "$BIN" ]; then
    cargo build --quiet --bin forewarn
    BIN="${CARGO_TARGET_DIR:-target}/debug/forewarn"
fi
[ -x "$BIN" ] || { echo "no forewarn binary at $BIN"; exit 1; }
BIN="$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")"
PREFIX="fw-python-peer-$$"
LOGDIR="$(mktemp -d)"
PASSED=0
FAILED=0

cleanup() {
    for pid in ${UR_PID:-} ${UR_SIDECAR_PID:-} ${ROBOT_PID:-} ${SIDECAR_PID:-}; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    wait 2>/dev/null || true
}
trap cleanup EXIT

check() { # NAME COMMAND...: runs the command, counts it
    local name="$1"
    shift
    if "$@"; then
        echo "ok: $name"
        PASSED=$((PASSED + 1))
    else
        echo "FAILED: $name"
        FAILED=$((FAILED + 1))
    fi
}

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

check "peer.py: every frame answered once, one publisher, a stray hazard publisher refused" \
    "$PYTHON" examples/python/peer.py --prefix "$PREFIX" --frames 300 --rate 120 --check-single-writer

"$BIN" synth --rate 60 --cycles 1 --out "$LOGDIR/task.csv" 2>/dev/null
check "tracker_peer.py: COCO-17 frames through forewarn_tracker walking up to the robot: answered, closer by 2 m, not all CLEAR" \
    "$PYTHON" examples/python/tracker_peer.py --prefix "$PREFIX" --person 2 --layout coco17 \
    --joints-csv "$LOGDIR/task.csv" --offset-y -1.5 --to-y 0.7 --over 4 --seconds 8 \
    --expect-closer-by 2.0 --expect-not-only CLEAR

# The UR adapter (simulated controller) as the robot of a second sidecar (the first one holds
# the people above as pose-stale STOP until it forgets them, and robot-sim is its robot).
UR_PREFIX="$PREFIX-ur"
"$BIN" run --service-prefix "$UR_PREFIX" --node-name forewarn-sidecar-ur 2>"$LOGDIR/sidecar-ur.log" &
UR_SIDECAR_PID=$!
"$PYTHON" examples/python/ur_rtde_adapter.py --stub --prefix "$UR_PREFIX" --duration 8 \
    --summary-json "$LOGDIR/ur.json" >"$LOGDIR/ur.log" 2>&1 </dev/null &
UR_PID=$!
check "tracker_peer.py (BODY_25) with ur_rtde_adapter.py --stub as the robot: every frame answered" \
    "$PYTHON" examples/python/tracker_peer.py --prefix "$UR_PREFIX" --layout body25 \
    --joints-csv "$LOGDIR/task.csv" --offset-y -2.0 --seconds 5
wait "$UR_PID" || true
UR_PID=
kill -TERM "$UR_SIDECAR_PID" 2>/dev/null || true
wait "$UR_SIDECAR_PID" 2>/dev/null || true
UR_SIDECAR_PID=
ur_ok() {
    "$PYTHON" - "$LOGDIR/ur.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
moving = s["levels"].get("CLEAR", 0) + s["levels"].get("SLOW", 0)
ok = s["adapter"]["states"] > 300 and moving > 0 and s["gate"]["accepted"] > 100
ok = ok and s["adapter"]["slider_failures"] == 0 and s["gate"]["publisher_changes"] == 0
print(f"  ur adapter: {s['adapter']['states']} states published, levels {s['levels']}, gate {s['gate']}")
sys.exit(0 if ok else 1)
EOF
    local rc=$?
    [ "$rc" -eq 0 ] || tail -20 "$LOGDIR/ur.log"
    return "$rc"
}
check "ur_rtde_adapter.py --stub: states published, flags followed" ur_ok

check "python tests (examples/python/test_*.py)" \
    env FOREWARN_BIN="$BIN" "$PYTHON" -m unittest discover -s examples/python -p 'test_*.py'

if ! kill -0 "$SIDECAR_PID" 2>/dev/null; then
    echo "FAILED: the sidecar died"
    FAILED=$((FAILED + 1))
fi
if [ "$FAILED" -ne 0 ]; then
    echo "sidecar log:"
    tail -20 "$LOGDIR/sidecar.log"
fi
echo "$PASSED passed, $FAILED failed"
[ "$FAILED" -eq 0 ]
