#!/usr/bin/env bash
# The zenoh bridge's loopback test with real processes: pip-installs eclipse-zenoh (and iceoryx2,
# to read the local flags), starts `forewarn run` and `forewarn bridge` (built with
# `--features bridge`) on a private prefix and a free loopback port, then runs the Python tracker
# in zenoh mode (examples/python/peer.py --zenoh):
#   1. N frames in, N answers back over zenoh, in order; forged samples (size, type name, no
#      source) refused and counted in the bridge's status; a remote put on PREFIX/hazard reaches
#      no other remote subscriber; a clock offset of 3.7 s learned within 1 ms;
#   2. a second source takes a person over after the first fell silent: refused while the first
#      is live and through the quarantine, then forwarded → the sidecar's answers to its first
#      frames are STOP + resumed_cold (the stream resumed after a pose-stale gap), until the
#      predictor is warm, and later ones are not;
#      `forewarn bridge-monitor` watches meanwhile: it must see the bridge alive, its status and
#      the sidecar's flags for that person by name (STOP, resumed_cold);
#   3. the bridge SIGKILLed while the tracker keeps sending → the sidecar's STOP + pose_stale on
#      the local iceoryx2 service, answering the last frame the bridge forwarded.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3}"
"$PYTHON" -m pip install --quiet --disable-pip-version-check -r examples/python/requirements.txt

BIN="${FOREWARN_BIN:-}"
if [ -z "$BIN" ]; then
    cargo build --quiet --features bridge --bin forewarn
    BIN="${CARGO_TARGET_DIR:-target}/debug/forewarn"
fi
[ -x "$BIN" ] || { echo "no forewarn binary at $BIN"; exit 1; }
PREFIX="fw-bridge-ci-$$"
PORT="$("$PYTHON" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
LOGDIR="$(mktemp -d)"

cleanup() {
    for pid in ${MONITOR_PID:-} ${BRIDGE_PID:-} ${SIDECAR_PID:-}; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    wait 2>/dev/null || true
}
trap cleanup EXIT

wait_for() { # LOG TEXT PID
    for _ in $(seq 1 600); do
        if grep -q "$2" "$1" 2>/dev/null; then return 0; fi
        if ! kill -0 "$3" 2>/dev/null; then cat "$1"; return 1; fi
        sleep 0.1
    done
    echo "timed out waiting for '$2'"; cat "$1"; return 1
}

start_bridge() {
    "$BIN" bridge --service-prefix "$PREFIX" --listen "tcp/127.0.0.1:$PORT" --status-ms 200 2>>"$LOGDIR/bridge.log" &
    BRIDGE_PID=$!
    wait_for "$LOGDIR/bridge.log" "bridge ready" "$BRIDGE_PID"
}

"$BIN" run --service-prefix "$PREFIX" 2>"$LOGDIR/sidecar.log" &
SIDECAR_PID=$!
wait_for "$LOGDIR/sidecar.log" "sidecar ready" "$SIDECAR_PID"
start_bridge
sleep 0.3

passed=0 failed=0
run_case() { # NAME ARGS...
    local name="$1"; shift
    if "$PYTHON" examples/python/peer.py --prefix "$PREFIX" --zenoh "tcp/127.0.0.1:$PORT" "$@"; then
        echo "bridge loopback: $name: ok"; passed=$((passed + 1))
    else
        echo "bridge loopback: $name: FAILED"; failed=$((failed + 1))
        echo "bridge log:"; tail -20 "$LOGDIR/bridge.log"; echo "sidecar log:"; tail -10 "$LOGDIR/sidecar.log"
    fi
}

run_case "N in, N answers in order; forgeries refused; remote put reaches nobody; clock offset" \
    --frames 300 --rate 60 --person 1 --forge --check-remote-put --clock-offset-ns 3700000000
# 1 s from the first source, then 7 s from the second: 0.5 s refused (second_source), 1 s of
# quarantine (untrusted), the bundled model's 4 s warm-up (STOP + resumed_cold), then warm
# the remote monitor watches through it
"$BIN" bridge-monitor --zenoh "tcp/127.0.0.1:$PORT" --service-prefix "$PREFIX" --duration 9 \
    >"$LOGDIR/monitor.out" 2>"$LOGDIR/monitor.log" &
MONITOR_PID=$!
run_case "a second source takes the person over → STOP + resumed_cold until warm, then not" \
    --frames 60 --rate 60 --person 3 --take-over 420 --status-wait 0.6
if wait "$MONITOR_PID" && grep -q '^bridge alive' "$LOGDIR/monitor.out" && grep -q '^status {' "$LOGDIR/monitor.out" \
    && grep -Eq '^flags person=3 .*level=STOP reasons=([a-z_]+,)*resumed_cold' "$LOGDIR/monitor.out" \
    && ! grep -q '^refused' "$LOGDIR/monitor.out"; then
    echo "bridge loopback: bridge-monitor names the cell's flags ($(grep -c '^flags' "$LOGDIR/monitor.out") flags lines, \
$(grep -c '^status' "$LOGDIR/monitor.out") status): ok"
    passed=$((passed + 1))
else
    echo "bridge loopback: bridge-monitor: FAILED"; failed=$((failed + 1))
    head -5 "$LOGDIR/monitor.out"; grep '^flags person=3' "$LOGDIR/monitor.out" | head -3; tail -5 "$LOGDIR/monitor.log"
fi
MONITOR_PID=
run_case "bridge killed while the tracker keeps sending → local STOP + pose_stale" \
    --frames 120 --rate 60 --person 2 --kill-bridge "$BRIDGE_PID" --watchdog-ms 200
wait "$BRIDGE_PID" 2>/dev/null || true
BRIDGE_PID=
kill -0 "$SIDECAR_PID" 2>/dev/null || { echo "the sidecar died"; failed=$((failed + 1)); }
grep -E "refused|source" "$LOGDIR/bridge.log" | head -8 || true

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
