#!/usr/bin/env python3
"""A forewarn peer in Python: publishes pose frames and reads the hazard flags that answer them,
through the official iceoryx2 Python package (`pip install iceoryx2`).

Run a sidecar first (`forewarn run`), then:

    python3 examples/python/peer.py --frames 300 --rate 60

The ctypes structures below match forewarn's `#[repr(C)]` wire types byte for byte (see
include/forewarn_wire.h and the README's layout tables); each states the Rust `#[type_name]`
through a static `type_name()`, which the iceoryx2 package uses as the service's payload type
name. The service settings (overflow, buffer sizes, port counts) are the ones forewarn creates
the services with, so the peer may start before or after the sidecar.

Exit status 0 when every frame sent was answered by exactly one HazardFlags (matched by person
and sequence number), 1 otherwise.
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


def pubsub(node, name, payload, safe_overflow, buffer):
    """The publish-subscribe service with forewarn's capacities (src/ipc.rs, `Capacities`)."""
    return (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .enable_safe_overflow(safe_overflow)
        .subscriber_max_buffer_size(buffer)
        .history_size(0)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(4)
        .max_subscribers(8)
        .max_nodes(16)
        .open_or_create()
    )


def event(node, name):
    return (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(16)
        .max_listeners(16)
        .max_nodes(16)
        .open_or_create()
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--prefix", default="forewarn", help="service name prefix (PREFIX/pose, PREFIX/hazard)")
    ap.add_argument("--frames", type=int, default=300, help="pose frames to publish")
    ap.add_argument("--rate", type=float, default=60.0, help="frames per second")
    ap.add_argument("--person", type=int, default=1, help="person id of the frames")
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the last answers")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new("forewarn-python-peer")).create(iox2.ServiceType.Ipc)
    node.try_cleanup_dead_nodes()

    pose_service = pubsub(node, f"{args.prefix}/pose", PoseFrame, False, 256)
    pose_event = event(node, f"{args.prefix}/pose")
    hazard_service = pubsub(node, f"{args.prefix}/hazard", HazardFlags, True, 256)

    publisher = pose_service.publisher_builder().max_loaned_samples(2).create()
    notifier = pose_event.notifier_builder().create()
    subscriber = hazard_service.subscriber_builder().create()

    answers = {}  # pose_seq -> number of answers
    levels = {}
    latencies_us = []

    def drain():
        while True:
            sample = subscriber.receive()
            if sample is None:
                return
            flags = sample.payload().contents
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

    missing = [s for s in range(1, args.frames + 1) if s not in answers]
    duplicated = [s for s, n in answers.items() if n > 1]
    latencies_us.sort()
    p50 = latencies_us[len(latencies_us) // 2] if latencies_us else float("nan")
    print(
        f"python peer: sent {args.frames} frames, answered {len(answers)}, "
        f"missing {len(missing)}, duplicated {len(duplicated)}, levels {levels}, "
        f"round trip p50 {p50:.0f} us (Python side)"
    )
    if missing or duplicated:
        print(f"missing: {missing[:10]} duplicated: {duplicated[:10]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
