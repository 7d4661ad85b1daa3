#!/usr/bin/env python3
"""A forewarn peer in Python: publishes pose frames and reads the hazard flags that answer them,
through the official iceoryx2 Python package (`pip install iceoryx2`).

Run a sidecar first (`forewarn run`), then:

    python3 examples/python/peer.py --frames 300 --rate 60

The ctypes structures below match forewarn's `#[repr(C)]` wire types byte for byte (see
include/forewarn_wire.h and the layout tables of docs/wire.md); each states the Rust `#[type_name]`
through a static `type_name()`, which the iceoryx2 package uses as the service's payload type
name. The sidecar creates the services (the hazard and prediction services with one publisher
slot, the pose service with `ipc.max_trackers`); the peer opens them asking for nothing beyond
the payload type and the overflow behaviour, retrying until the sidecar has created them, so it
never asks for more publishers, queue or nodes than the sidecar made.

Like a robot control loop, it notes the publisher id of every HazardFlags (iceoryx2's sample
header); a control loop latches STOP when that id changes (README, "For robot control loops").
With --check-single-writer it also tries to publish on the hazard service, as a stray process
would, and expects iceoryx2 to refuse.

Exit status 0 when every frame sent was answered by exactly one HazardFlags (matched by person
and sequence number), all flags came from one publisher and (with --check-single-writer) the
second hazard publisher was refused; 1 otherwise.
"""

import argparse
import ctypes
import math
import sys
import time

import iceoryx2 as iox2

NUM_JOINTS = 10
HEARTBEAT = 1 << 16
LEVELS = {0: "CLEAR", 1: "SLOW", 2: "STOP"}


class PoseFrame(ctypes.Structure):
    """forewarn::PoseFrame.v1 (144 bytes)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("person", ctypes.c_uint32),
        ("valid", ctypes.c_uint32),
        ("joints", (ctypes.c_float * 3) * NUM_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "forewarn::PoseFrame.v1"


class HazardFlags(ctypes.Structure):
    """forewarn::HazardFlags.v1 (112 bytes)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("pose_seq", ctypes.c_uint64),
        ("pose_stamp_ns", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("robot_seq", ctypes.c_uint64),
        ("person", ctypes.c_uint32),
        ("level", ctypes.c_uint32),
        ("reasons", ctypes.c_uint32),
        ("joints", ctypes.c_uint32),
        ("limbs", ctypes.c_uint32),
        ("links", ctypes.c_uint32),
        ("phase_index", ctypes.c_uint32),
        ("model_index", ctypes.c_uint32),
        ("min_separation_m", ctypes.c_float),
        ("protective_distance_m", ctypes.c_float),
        ("time_to_contact_s", ctypes.c_float),
        ("speed_scale", ctypes.c_float),
        ("match_cost", ctypes.c_float),
        ("phase", ctypes.c_float),
        ("_reserved", ctypes.c_uint32 * 2),
    ]

    @staticmethod
    def type_name() -> str:
        return "forewarn::HazardFlags.v1"


assert ctypes.sizeof(PoseFrame) == 144 and ctypes.alignment(PoseFrame) == 8
assert ctypes.sizeof(HazardFlags) == 112 and ctypes.alignment(HazardFlags) == 8
assert HazardFlags.speed_scale.offset == 92 and HazardFlags._reserved.offset == 104

# A standing person at the near edge of the bench (cell frame, z up, metres), facing +y.
STANDING = [
    (0.00, -0.30, 1.00),  # hip
    (0.00, -0.30, 1.25),  # spine
    (0.00, -0.30, 1.50),  # neck
    (0.00, -0.28, 1.70),  # head
    (-0.20, -0.30, 1.45),  # l_shoulder
    (-0.25, -0.20, 1.20),  # l_elbow
    (-0.25, -0.05, 1.05),  # l_hand
    (0.20, -0.30, 1.45),  # r_shoulder
    (0.25, -0.20, 1.20),  # r_elbow
    (0.25, -0.05, 1.05),  # r_hand
]


def opened(what, open_call, deadline):
    """Retries `open_call` until the service exists (the sidecar creates it) or `deadline`."""
    while True:
        try:
            return open_call()
        except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
            if time.monotonic() > deadline:
                raise SystemExit(f"python peer: {what} not available: {e} (is `forewarn run` serving?)")
            time.sleep(0.05)


def pubsub(node, name, payload, safe_overflow, deadline):
    """Opens a sidecar's publish-subscribe service, asking only for the payload type and the
    overflow behaviour (never for more publishers, queue or nodes than the sidecar created)."""
    builder = lambda: (  # noqa: E731
        node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload).enable_safe_overflow(safe_overflow).open()
    )
    return opened(name, builder, deadline)


def event(node, name, deadline):
    return opened(f"{name} (event)", lambda: node.service_builder(iox2.ServiceName.new(name)).event().open(), deadline)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--prefix", default="forewarn", help="service name prefix (PREFIX/pose, PREFIX/hazard)")
    ap.add_argument("--frames", type=int, default=300, help="pose frames to publish")
    ap.add_argument("--rate", type=float, default=60.0, help="frames per second")
    ap.add_argument("--person", type=int, default=1, help="person id of the frames")
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the last answers")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the sidecar's services")
    ap.add_argument(
        "--check-single-writer",
        action="store_true",
        help="also try to publish on the hazard service, as a stray process would; expect a refusal",
    )
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new("forewarn-python-peer")).create(iox2.ServiceType.Ipc)
    node.try_cleanup_dead_nodes()

    deadline = time.monotonic() + args.wait
    pose_service = pubsub(node, f"{args.prefix}/pose", PoseFrame, False, deadline)
    pose_event = event(node, f"{args.prefix}/pose", deadline)
    hazard_service = pubsub(node, f"{args.prefix}/hazard", HazardFlags, True, deadline)

    publisher = pose_service.publisher_builder().max_loaned_samples(2).create()
    notifier = pose_event.notifier_builder().create()
    subscriber = hazard_service.subscriber_builder().create()

    answers = {}  # pose_seq -> number of answers
    levels = {}
    latencies_us = []
    publishers = set()  # publisher ids of every HazardFlags received
    newest = [0]  # highest HazardFlags.seq received

    def drain():
        while True:
            sample = subscriber.receive()
            if sample is None:
                return
            flags = sample.payload().contents
            publishers.add(sample.header.publisher_id.value)
            newest[0] = max(newest[0], flags.seq)
            if flags.person != args.person or flags.reasons & HEARTBEAT:
                continue
            answers[flags.pose_seq] = answers.get(flags.pose_seq, 0) + 1
            name = LEVELS.get(flags.level, "STOP")
            levels[name] = levels.get(name, 0) + 1
            latencies_us.append((time.monotonic_ns() - flags.pose_stamp_ns) / 1000.0)

    period = 1.0 / args.rate
    start = time.monotonic()
    for seq in range(1, args.frames + 1):
        frame = PoseFrame()
        frame.seq = seq
        frame.stamp_ns = time.monotonic_ns()  # CLOCK_MONOTONIC, like forewarn's stamps
        frame.person = args.person
        frame.valid = (1 << NUM_JOINTS) - 1
        sway = 0.03 * math.sin(2.0 * math.pi * 0.5 * seq * period)
        for j, (x, y, z) in enumerate(STANDING):
            frame.joints[j][0] = x + sway
            frame.joints[j][1] = y
            frame.joints[j][2] = z
        sample = publisher.loan_uninit()
        sample = sample.write_payload(frame)
        sample.send()
        notifier.notify()
        drain()
        delay = start + seq * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline and len(answers) < args.frames:
        drain()
        time.sleep(0.005)
    drain()

    stray_refused = None
    if args.check_single_writer:
        try:
            stray = hazard_service.publisher_builder().create()
        except iox2.PublisherCreateError as e:
            stray_refused = str(e)
        else:
            del stray
        print(
            "python peer: a second hazard publisher was "
            + (f"refused by iceoryx2 ({stray_refused})" if stray_refused else "ACCEPTED: the sidecar is not the only writer")
        )
        # The sidecar serves on: newer flags (heartbeats) keep coming.
        before, until = newest[0], time.monotonic() + 2.0
        while newest[0] <= before and time.monotonic() < until:
            drain()
            time.sleep(0.01)
        if newest[0] <= before:
            print("python peer: no HazardFlags after the refused publisher", file=sys.stderr)
            stray_refused = None

    missing = [s for s in range(1, args.frames + 1) if s not in answers]
    duplicated = [s for s, n in answers.items() if n > 1]
    latencies_us.sort()
    p50 = latencies_us[len(latencies_us) // 2] if latencies_us else float("nan")
    print(
        f"python peer: sent {args.frames} frames, answered {len(answers)}, "
        f"missing {len(missing)}, duplicated {len(duplicated)}, levels {levels}, "
        f"round trip p50 {p50:.0f} us (Python side), hazard publishers seen {len(publishers)}"
    )
    if missing or duplicated:
        print(f"missing: {missing[:10]} duplicated: {duplicated[:10]}", file=sys.stderr)
        return 1
    if len(publishers) != 1:
        print(f"HazardFlags from {len(publishers)} publishers: {sorted(publishers)}", file=sys.stderr)
        return 1
    if args.check_single_writer and stray_refused is None:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
