#!/usr/bin/env python3
"""A body tracker as a forewarn peer: keypoints -> forewarn_tracker -> PoseFrame -> the sidecar.

Publishes one person's frames of any tracker layout (COCO-17, BODY_25, MediaPipe 33, Kinect 32,
ZED 34/38), mapped to the ten joints and the valid mask by forewarn_tracker.py, and reads the
HazardFlags that answer them, through the official iceoryx2 package (`pip install iceoryx2`).
The frames come from a keypoint CSV (`--csv FILE`, docs/trackers.md; metres, cell frame), or
from a 10-joint recording rendered into the layout's keypoints (`--joints-csv FILE`, e.g. the
output of `forewarn synth`: a synthetic tracker that sees that person), optionally moved in y,
toward the bundled cell's robot (base at y = 1.75) or away from it.

    forewarn synth --cycles 1 --out task.csv
    python3 examples/python/tracker_peer.py --layout coco17 --joints-csv task.csv --offset-y -2 --to-y 0.6

Prints one line per level change (level, reasons, separation, S_p) and a JSON summary line
(`tracker peer: {...}`). Exit status 0 when every frame sent was answered by exactly one
HazardFlags and the flags came from one publisher; with `--expect-final LEVEL` also that the
last answer had that level, with `--expect-closer-by M` that the separation fell by M metres
from the first answer to the last, with `--expect-not-only LEVEL` that some answer had another
level; 1 otherwise.
"""

import argparse
import json
import sys
import time

import forewarn_tracker as ft
import forewarn_wire as wire


def read_joints_csv(path):
    """The first person's frames of a 10-joint forewarn CSV (docs/csv-format.md) -> (rate, [joints])."""
    rate, rows, cols = None, [], None
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if line.startswith("#"):
                k, _, v = line[1:].partition("=")
                if k.strip() == "rate_hz":
                    rate = float(v)
                continue
            if not line:
                continue
            fields = line.split(",")
            if cols is None:
                cols = [[fields.index(f"{n}_{a}") for a in "xyz"] for n in ft.JOINT_NAMES]
                pcol = fields.index("person") if "person" in fields else None
                first = None
                continue
            if pcol is not None:
                first = fields[pcol] if first is None else first
                if fields[pcol] != first:
                    continue
            rows.append([tuple(float(fields[i]) for i in c) for c in cols])
    if rate is None or not rows:
        raise SystemExit(f"tracker peer: {path}: no `# rate_hz` line or no rows")
    return rate, rows


def shifted_frames(lay, rows, y0, y1, over_s, rate):
    """(t_s, keypoints) of each row, moved in y from `y0` to `y1` over `over_s` s (then held),
    rendered into `lay`'s keypoints (a synthetic tracker seeing that person)."""
    out = []
    for i, joints in enumerate(rows):
        t = i / rate
        dy = y0 + (y1 - y0) * (min(t / over_s, 1.0) if over_s > 0 else 1.0)
        moved = [(x, y + dy, z) for x, y, z in joints]
        out.append((t, ft.render(lay, moved, conf=0.9)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--prefix", default="forewarn", help="service name prefix (PREFIX/pose, PREFIX/hazard)")
    ap.add_argument("--layout", default="coco17", help="keypoint layout: " + ", ".join(x.cli_name for x in ft.LAYOUTS))
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="a keypoint CSV of the layout (one person; its rows in time order)")
    src.add_argument("--joints-csv", help="a 10-joint forewarn CSV (e.g. `forewarn synth`): its first person, rendered")
    ap.add_argument("--offset-y", type=float, default=0.0, help="--joints-csv: move the person this far in y, m")
    ap.add_argument("--to-y", type=float, default=None, help="--joints-csv: ... and on to this offset over --over s")
    ap.add_argument("--over", type=float, default=3.0, help="seconds of the move from --offset-y to --to-y")
    ap.add_argument("--seconds", type=float, default=None, help="--joints-csv: publish only this much of it")
    ap.add_argument("--rate", type=float, default=None, help="frames per second (default: the file's rate, else 60)")
    ap.add_argument("--person", type=int, default=1, help="person id of the frames")
    ap.add_argument("--min-confidence", type=float, default=ft.DEFAULT_MIN_CONFIDENCE)
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the last answers")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the sidecar's services")
    ap.add_argument("--expect-final", choices=["CLEAR", "SLOW", "STOP"], help="the last answer's level must be this")
    ap.add_argument(
        "--expect-closer-by", type=float, metavar="M", help="the last answer's separation must be M below the first's"
    )
    ap.add_argument("--expect-not-only", choices=["CLEAR", "SLOW", "STOP"], help="some answer must have another level")
    a = ap.parse_args()
    lay = ft.layout(a.layout)
    if a.csv:
        frames = [(t, kp) for t, _, kp in ft.read_keypoint_csv(a.csv, lay)]
        rate = a.rate or 60.0
    else:
        file_rate, rows = read_joints_csv(a.joints_csv)
        rate = a.rate or file_rate
        if a.seconds is not None:
            rows = rows[: max(1, int(a.seconds * file_rate))]
        to_y = a.offset_y if a.to_y is None else a.to_y
        frames = shifted_frames(lay, rows, a.offset_y, to_y, a.over, file_rate)
    mapped = [ft.map_keypoints(lay, kp, a.min_confidence) for _, kp in frames]  # errors before publishing

    n = wire.node("forewarn-tracker-peer")
    deadline = time.monotonic() + a.wait
    pose_tx = wire.Sender(n, f"{a.prefix}/pose", wire.PoseFrame, False, deadline)
    flags_rx = wire.FlagsReceiver(n, f"{a.prefix}/hazard", deadline)

    answers = {}  # pose_seq -> (level, reasons, separation, S_p)
    publishers = set()
    changes = []

    def drain():
        while True:
            got = flags_rx.receive()
            if got is None:
                return
            f, pub = got
            publishers.add(pub)
            if f.person != a.person or f.reasons & wire.HEARTBEAT:
                continue
            if f.pose_seq in answers:
                answers[f.pose_seq] = None  # answered twice
                continue
            answers[f.pose_seq] = (f.level, f.reasons, f.min_separation_m, f.protective_distance_m)
            if not changes or changes[-1][1] != f.level:
                changes.append((f.pose_seq, f.level))
            if len(changes) <= 12 and changes[-1][0] == f.pose_seq:
                print(
                    f"tracker peer: frame {f.pose_seq}: {wire.LEVEL_NAMES.get(f.level, 'STOP')} "
                    f"reasons {wire.reason_names(f.reasons)} separation {f.min_separation_m:.2f} m "
                    f"S_p {f.protective_distance_m:.2f} m",
                    flush=True,
                )

    period = 1.0 / rate
    start = time.monotonic()
    for seq, m in enumerate(mapped, 1):
        frame = wire.PoseFrame()
        frame.seq = seq
        frame.stamp_ns = time.monotonic_ns()
        frame.person = a.person
        m.write_into(frame)
        pose_tx.send(frame)
        drain()
        delay = start + seq * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    until = time.monotonic() + a.timeout
    while time.monotonic() < until and len(answers) < len(mapped):
        drain()
        time.sleep(0.005)
    drain()

    missing = [s for s in range(1, len(mapped) + 1) if s not in answers]
    twice = [s for s, v in answers.items() if v is None]
    last = answers.get(len(mapped))
    levels, stop_bits = {}, 0
    for v in answers.values():
        if v is not None and v[0] >= wire.LEVEL_STOP:
            stop_bits |= v[1]
        if v is not None:
            name = wire.LEVEL_NAMES.get(v[0], "STOP")
            levels[name] = levels.get(name, 0) + 1
    summary = {
        "layout": lay.cli_name,
        "sent": len(mapped),
        "answered": len(answers),
        "missing": len(missing),
        "answered_twice": len(twice),
        "levels": levels,
        "publishers": len(publishers),
        "first_separation_m": None if answers.get(1) is None else round(answers[1][2], 3),
        "final": None
        if last is None
        else {
            "level": wire.LEVEL_NAMES.get(last[0], "STOP"),
            "reasons": wire.reason_names(last[1]),
            "separation_m": round(last[2], 3),
            "protective_distance_m": round(last[3], 3),
        },
        "level_changes": len(changes),
        "stop_reasons": wire.reason_names(stop_bits),
        "first_stop": next((s for s, lv in changes if lv == wire.LEVEL_STOP), None),
    }
    print("tracker peer: " + json.dumps(summary), flush=True)
    ok = not missing and not twice and len(publishers) == 1
    if a.expect_final and (last is None or wire.LEVEL_NAMES.get(last[0], "STOP") != a.expect_final):
        print(f"tracker peer: the last answer is not {a.expect_final}", file=sys.stderr)
        ok = False
    first = answers.get(1)
    if a.expect_closer_by is not None and (first is None or last is None or not first[2] - last[2] >= a.expect_closer_by):
        print(
            f"tracker peer: the separation did not fall by {a.expect_closer_by} m from the first answer to the last",
            file=sys.stderr,
        )
        ok = False
    if a.expect_not_only and set(levels) <= {a.expect_not_only}:
        print(f"tracker peer: every answer was {a.expect_not_only}", file=sys.stderr)
        ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
