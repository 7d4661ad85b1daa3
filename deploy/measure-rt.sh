#!/usr/bin/env bash
# The real-time settings of deploy/forewarn.service measured with `forewarn latency --restart 0`
# (`forewarn run` itself as the sidecar, driven at 60 Hz over its services; docs/deploy.md):
# the default scheduling, the sidecar pinned to one CPU (CPUAffinity=), SCHED_FIFO 50
# (realtime.conf), and both. The settings are applied to the sidecar process alone, all its
# threads, as systemd would (chrt/taskset on the `forewarn run` child as soon as it exists,
# before the warm-up frames end); the publisher and subscriber (the measuring process) keep the
# default, except in the last variant, `fifo+pinned+peers`, where they run SCHED_FIFO 50 too (as
# a tracker and a robot loop set up for real time would). Rounds are interleaved so that a change
# in the machine's load hits every variant alike.
#
#   deploy/measure-rt.sh [--binary target/release/forewarn] [--frames 3600] [--rounds 2] [--cpu 1]
#
# Needs root (or CAP_SYS_NICE) for SCHED_FIFO. Prints one line per run and a table.
set -euo pipefail
cd "$(dirname "$0")/.."
bin="target/release/forewarn"
frames=3600
rounds=2
cpu=1
while [ $# -gt 0 ]; do
    case "$1" in
    --binary) bin="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --cpu) cpu="$2"; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
[ -x "$bin" ] || { echo "no forewarn binary at $bin (cargo build --release)" >&2; exit 1; }
out="$(mktemp -d)"
echo "machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), kernel $(uname -r)"

run_one() { # VARIANT
    local variant="$1" lat sc=""
    "$bin" latency --restart 0 --frames "$frames" --no-floor --picture "$out/p.png" >"$out/$variant.txt" 2>"$out/$variant.err" &
    lat=$!
    for _ in $(seq 1 2000); do
        sc="$(pgrep -P "$lat" -f 'forewarn run' || true)"
        [ -n "$sc" ] && break
        sleep 0.005
    done
    [ -n "$sc" ] || { echo "$variant: no forewarn run child"; wait "$lat"; return 1; }
    case "$variant" in
    default) ;;
    pinned) taskset -a -p -c "$cpu" "$sc" >/dev/null ;;
    fifo) chrt -a -f -p 50 "$sc" ;;
    fifo+pinned) taskset -a -p -c "$cpu" "$sc" >/dev/null && chrt -a -f -p 50 "$sc" ;;
    fifo+pinned+peers) taskset -a -p -c "$cpu" "$sc" >/dev/null && chrt -a -f -p 50 "$sc" && chrt -a -f -p 50 "$lat" ;;
    esac
    local applied
    applied="$(chrt -p "$sc" | sed -n 's/.*scheduling policy: //p' | head -1), CPUs $(taskset -c -p "$sc" | sed 's/.*: //')"
    wait "$lat"
    local line
    line="$(grep -m1 '^forewarn-run/' "$out/$variant.txt")"
    echo "$variant ($applied): $line" | tee -a "$out/all.txt"
    grep -m1 'load average' "$out/$variant.txt" | sed 's/.*load average/  load average/'
}

for r in $(seq 1 "$rounds"); do
    for v in default pinned fifo fifo+pinned fifo+pinned+peers; do
        echo "round $r, $v, $(date -u +%H:%M:%S) UTC"
        run_one "$v"
    done
done

echo
echo "| setting | e2e p50 µs | p99 µs | p99.9 µs | max µs | compute p50 µs | compute p99.9 µs | lost |"
echo "|---|---|---|---|---|---|---|---|"
sed -E 's/^([^ ]+) .*e2e p50 ([0-9.]+) p90 [0-9.]+ p99 ([0-9.]+) p99.9 ([0-9.]+) max ([0-9.]+) µs; compute p50 ([0-9.]+) p99.9 ([0-9.]+) µs; .* ([0-9]+) lost.*/| \1 | \2 | \3 | \4 | \5 | \6 | \7 | \8 |/' "$out/all.txt"
