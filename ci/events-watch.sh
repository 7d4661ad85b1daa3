#!/usr/bin/env bash
# Why it stopped, end to end (docs/events.md): a person walks up to the bench (the synthetic
# task with a 4 s approach in front) while robot-sim runs its plan, against
# `forewarn run --events … --metrics …`. `forewarn watch` runs in tmux; its screen is captured
# (capture-pane) until it shows a STOP row with a reason, then `q` is sent (send-keys) and the
# view must exit. Checks: every STOP line of the events file has reasons, every separation STOP
# its robot links, the keys of the issue are there, the metrics counted the STOPs.
# EVENTS_OUT=DIR keeps the events file, the captured screen and the metrics there.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v tmux >/dev/null; then
    # CI runs as root on Debian; a developer machine without tmux gets the same
    apt-get update -qq >/dev/null && apt-get install -y -qq tmux >/dev/null
fi

BIN="${FOREWARN_BIN:-}"
if [ -z "$BIN" ]; then
    cargo build --quiet --bin forewarn
    BIN="${CARGO_TARGET_DIR:-target}/debug/forewarn"
fi
[ -x "$BIN" ] || { echo "no forewarn binary at $BIN"; exit 1; }
BIN="$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")"
OUT="${EVENTS_OUT:-$(mktemp -d)}"
mkdir -p "$OUT"
PREFIX="fw-events-$$"
SESSION="fw-watch-$$"

cleanup() {
    tmux kill-session -t "$SESSION" 2>/dev/null || true
    for pid in ${REPLAY_PID:-} ${ROBOT_PID:-} ${SIDECAR_PID:-}; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    wait 2>/dev/null || true
}
trap cleanup EXIT
fail() {
    echo "events-watch: $*"
    echo "--- sidecar log"; tail -20 "$OUT/sidecar.log" || true
    echo "0 passed, 1 failed"
    exit 1
}

# The recording: 4 s walking up from 2.5 m behind the bench edge, then 12 s of the task.
"$BIN" synth --rate 60 --cycles 1 --seed 3 --out "$OUT/task.csv" 2>/dev/null
python3 - "$OUT/task.csv" "$OUT/walk-up.csv" <<'EOF'
import sys
src, dst = sys.argv[1], sys.argv[2]
lines = open(src).read().splitlines()
meta = [l for l in lines if l.startswith('#') and 'cycle_starts' not in l]
header = next(l for l in lines if l.startswith('t,'))
rows = [l.split(',') for l in lines if l and not l.startswith('#') and not l.startswith('t,')]
rate = 60.0
walk = int(4 * rate)
cols = header.split(',')
ys = [i for i, c in enumerate(cols) if c.endswith('_y')]
out = meta + [header]
first = rows[0]
for k in range(walk):
    back = 2.5 * (1 - k / walk)
    r = list(first)
    r[0] = f'{k / rate:.6f}'
    for i in ys:
        r[i] = f'{float(first[i]) - back:.6f}'
    out.append(','.join(r))
for k, r in enumerate(rows[: int(12 * rate)]):
    r = list(r)
    r[0] = f'{(walk + k) / rate:.6f}'
    out.append(','.join(r))
open(dst, 'w').write('\n'.join(out) + '\n')
EOF

"$BIN" run --service-prefix "$PREFIX" --events "$OUT/events.jsonl" --metrics 127.0.0.1:0 2>"$OUT/sidecar.log" &
SIDECAR_PID=$!
for _ in $(seq 1 300); do
    grep -q "sidecar ready" "$OUT/sidecar.log" 2>/dev/null && break
    kill -0 "$SIDECAR_PID" 2>/dev/null || fail "the sidecar exited"
    sleep 0.1
done
grep -q "sidecar ready" "$OUT/sidecar.log" || fail "the sidecar did not start"
URL="$(grep -o 'http://[0-9.]*:[0-9]*/metrics' "$OUT/sidecar.log" | head -1)"
[ -n "$URL" ] || fail "no metrics address in the log"
"$BIN" robot-sim --service-prefix "$PREFIX" 2>"$OUT/robot-sim.log" &
ROBOT_PID=$!

tmux new-session -d -s "$SESSION" -x 160 -y 20 "$BIN watch --service-prefix $PREFIX --refresh-ms 100"
sleep 0.5
"$BIN" replay "$OUT/walk-up.csv" --service-prefix "$PREFIX" 2>"$OUT/replay.log" &
REPLAY_PID=$!

# Capture the view until it shows a STOP row with a reason (or the replay ends).
found=0
for _ in $(seq 1 400); do
    tmux capture-pane -p -t "$SESSION" >"$OUT/watch.txt" 2>/dev/null || fail "the watch session ended early"
    if grep -Eq '^[0-9]+ +STOP .*(separation_below_protective|predicted_contact|margin_small)' "$OUT/watch.txt"; then
        found=1
        cp "$OUT/watch.txt" "$OUT/watch-stop.txt"
        break
    fi
    kill -0 "$REPLAY_PID" 2>/dev/null || break
    sleep 0.1
done
[ "$found" = 1 ] || { cat "$OUT/watch.txt"; fail "forewarn watch never showed a STOP with its reason"; }
wait "$REPLAY_PID" || fail "replay failed"
REPLAY_PID=
python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('$URL', timeout=5).read().decode())" >"$OUT/metrics.txt" \
    || fail "scraping $URL failed"

tmux send-keys -t "$SESSION" q
for _ in $(seq 1 30); do
    tmux has-session -t "$SESSION" 2>/dev/null || break
    sleep 0.1
done
tmux has-session -t "$SESSION" 2>/dev/null && fail "forewarn watch did not quit on q"
kill -INT "$SIDECAR_PID"
wait "$SIDECAR_PID" || fail "the sidecar did not stop cleanly"
SIDECAR_PID=

python3 - "$OUT/events.jsonl" "$OUT/metrics.txt" <<'EOF' || fail "events or metrics check failed"
import json, re, sys
lines = [json.loads(l) for l in open(sys.argv[1])]
keys = {"t_ns", "utc", "person", "from", "to", "reasons", "joints", "limbs", "links",
        "separation_m", "protective_distance_m", "time_to_contact_s", "rule"}
assert lines, "no events"
for l in lines:
    missing = keys - l.keys()
    assert not missing, f"missing {missing}: {l}"
stops = [l for l in lines if l["to"] == "STOP"]
person_stops = [l for l in stops if l["person"] != 4294967295]
assert person_stops, "no STOP of the person"
for l in stops:
    assert l["reasons"], f"a STOP without reasons: {l}"
    if l["rule"].startswith("ssm"):
        assert l["links"], f"a separation STOP without its links: {l}"
m = open(sys.argv[2]).read()
n = int(re.search(r'^forewarn_flags_total\{level="STOP"\} (\d+)$', m, re.M).group(1))
assert n >= len(person_stops), (n, len(person_stops))
rules = sorted({l["rule"] for l in stops})
print(f"events: {len(lines)} level changes, {len(person_stops)} STOPs of the person ({', '.join(rules)}), "
      f"links {sorted({k for l in person_stops for k in l['links']})}; metrics: {n} STOP flags")
EOF
echo "watch captured:"; grep -E '^(PERSON|[0-9]+ )|last STOP' "$OUT/watch-stop.txt"
echo "1 passed, 0 failed"
