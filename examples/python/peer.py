#!/usr/bin/env python3
"""A forewarn peer in Python: publishes pose frames and reads the hazard flags that answer them,
through the official iceoryx2 Python package (`pip install iceoryx2`).

Run a sidecar first (`forewarn run`), then:

    python3 examples/python/peer.py --frames 300 --rate 60

The ctypes structures (forewarn_wire.py beside this file) match forewarn's `#[repr(C)]` wire types byte for byte (see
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

Zenoh mode (`--zenoh ENDPOINT`, `pip install eclipse-zenoh`): the same frames go to a
`forewarn bridge` on this or another host as a zenoh client session — key PREFIX/pose, payload
the same bytes, attachment the type name, the publisher's id as the sample's source info (the
bridge pins it per person) — and the answers come back on PREFIX/hazard. A tracker on another
host needs nothing else (docs/bridge.md). The checks of the bridge's loopback test are options
of this mode: --forge (forged samples are refused and counted), --check-remote-put (a remote put
on PREFIX/hazard reaches no other remote subscriber), --clock-offset-ns (stamps in a clock that
is off by a known amount; the bridge's estimate must come within 1 ms), --take-over N (after the
frames, a second source — a session of its own — sends N more frames for the same person; the
sidecar's answers to its first forwarded frames must be STOP + resumed_cold, its later ones not)
and --kill-bridge PID (the bridge is killed half way while the frames go on; the local sidecar
must answer STOP + pose_stale, read from its iceoryx2 service on this host).
"""

import argparse
import ctypes
import math
import sys
import time

try:
    import iceoryx2 as iox2
except ImportError:  # zenoh mode needs only eclipse-zenoh
    iox2 = None

# The wire structs and constants, one copy for every Python peer (checked against the Rust
# definitions by tests/it/c_header.rs).
from forewarn_wire import HEARTBEAT, NUM_JOINTS, REASON_NAMES, HazardFlags, PoseFrame  # noqa: E402

LEVELS = {0: "CLEAR", 1: "SLOW", 2: "STOP"}

# A standing person at the near edge of the bench (cell frame, z up, metres), facing +y, with
# bones within the predictor's tolerance of the bundled model's (else every frame is
# implausible_motion and the predictor never warms up).
STANDING = [
    (0.00, -0.30, 1.00),  # hip
    (0.00, -0.30, 1.16),  # spine
    (0.00, -0.30, 1.45),  # neck
    (0.00, -0.28, 1.61),  # head
    (-0.20, -0.30, 1.40),  # l_shoulder
    (-0.25, -0.20, 1.15),  # l_elbow
    (-0.25, -0.05, 1.00),  # l_hand
    (0.20, -0.30, 1.40),  # r_shoulder
    (0.25, -0.20, 1.15),  # r_elbow
    (0.25, -0.05, 1.00),  # r_hand
]


def pose_frame(seq, person, stamp_ns, period):
    frame = PoseFrame()
    frame.seq = seq
    frame.stamp_ns = stamp_ns
    frame.person = person
    frame.valid = (1 << NUM_JOINTS) - 1
    sway = 0.03 * math.sin(2.0 * math.pi * 0.5 * seq * period)
    for j, (x, y, z) in enumerate(STANDING):
        frame.joints[j][0] = x + sway
        frame.joints[j][1] = y
        frame.joints[j][2] = z
    return frame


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
    ap.add_argument("--zenoh", metavar="ENDPOINT", help="zenoh mode: connect to a forewarn bridge (e.g. tcp/127.0.0.1:7447)")
    args, rest = ap.parse_known_args()
    if args.zenoh:
        return zenoh_main(args, rest)
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    if iox2 is None:
        raise SystemExit("python peer: the iceoryx2 package is not installed (pip install iceoryx2), or use --zenoh")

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
        frame = pose_frame(seq, args.person, time.monotonic_ns(), period)  # CLOCK_MONOTONIC, like forewarn's stamps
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


# ---------------------------------------------------------------- zenoh mode (forewarn bridge)

POSE_STALE = 1 << 2
RESUMED_COLD = 1 << REASON_NAMES.index("resumed_cold")
STOP = 2


def zenoh_session(zenoh, endpoint, overrides):
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", f'["{endpoint}"]')
    config.insert_json5("scouting/multicast/enabled", "false")
    for o in overrides:
        key, _, value = o.partition(":")
        config.insert_json5(key, value)
    return zenoh.open(config)


def latest_status(sub, json, status, deadline):
    """The newest PREFIX/bridge/status (JSON) received by `deadline`, else `status`."""
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.02)
            continue
        status = json.loads(bytes(sample.payload.to_bytes()))
    return status


def take_over(zenoh, args, n, cfg, drain, flags_of):
    """A second source (a session of its own) takes the person over after the first fell silent.
    The bridge refuses it while the first is live (`second_source`) and through the quarantine
    (`untrusted`), then forwards it; the sidecar sees the person's stream resume after a pose-stale
    gap: its answers to the first forwarded frames must be STOP + resumed_cold until the predictor
    is warm, and the later ones must not. Returns the failures."""
    session = zenoh_session(zenoh, args.zenoh, cfg)
    pub = session.declare_publisher(f"{args.prefix}/pose", congestion_control=zenoh.CongestionControl.BLOCK)
    period, seq0, start = 1.0 / args.rate, args.frames, time.monotonic()
    for k in range(1, n + 1):
        frame = pose_frame(seq0 + k, args.person, time.monotonic_ns(), period)
        pub.put(bytes(frame), attachment=PoseFrame.type_name(), source_info=zenoh.SourceInfo(pub.id, k))
        drain()
        delay = start + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline and seq0 + n not in flags_of:
        drain()
        time.sleep(0.005)
    session.close()
    first = [s for s in flags_of if s <= seq0 and flags_of[s][1] & RESUMED_COLD]
    new = sorted(s for s in flags_of if s > seq0)
    cold = [s for s in new if flags_of[s][1] & RESUMED_COLD]
    failures = [f"resumed_cold on the first source's answers {first[:5]}"] if first else []
    if not new:
        return failures + ["no answer to the second source's frames"]
    print(
        f"python peer (zenoh): a second source sent frames {seq0 + 1}..{seq0 + n}; the sidecar answered {len(new)} from "
        f"{new[0]} on: STOP + resumed_cold on {len(cold)} ({len(cold) * period:.2f} s at {args.rate:g} Hz), then "
        f"{LEVELS.get(flags_of[new[-1]][0], 'STOP')} without it"
    )
    if not cold or cold != new[: len(cold)]:
        failures.append(f"the answers to the new source's first frames are not STOP + resumed_cold: {[(s, flags_of[s]) for s in new[:3]]}")
    if any(flags_of[s][0] != STOP for s in cold):
        failures.append("a resumed_cold answer that is not a STOP")
    if len(cold) == len(new):
        failures.append(f"every answer to the new source carries resumed_cold ({len(new)} frames): send more")
    return failures


def zenoh_main(args, rest) -> int:
    import json
    import queue

    import zenoh

    zp = argparse.ArgumentParser(prog="peer.py --zenoh ENDPOINT", description="zenoh mode options")
    zp.add_argument("--zenoh-cfg", action="append", default=[], metavar="KEY:JSON5", help="zenoh config override (e.g. TLS keys)")
    zp.add_argument("--clock-offset-ns", type=int, default=0, help="add this to every stamp (a tracker clock that is off)")
    zp.add_argument("--forge", action="store_true", help="also send forged samples; expect them refused and counted")
    zp.add_argument("--check-remote-put", action="store_true", help="put forged flags on PREFIX/hazard; expect no other client to see them")
    zp.add_argument("--take-over", type=int, default=0, metavar="N", help="then N frames from a second source; expect STOP + resumed_cold first")
    zp.add_argument("--kill-bridge", type=int, metavar="PID", help="SIGKILL the bridge half way; expect a local STOP + pose_stale")
    zp.add_argument("--watchdog-ms", type=float, default=200.0, help="the sidecar's watchdog.pose_ms (for the report)")
    zp.add_argument("--status-wait", type=float, default=2.5, help="seconds to wait for the bridge's status")
    zargs = zp.parse_args(rest)
    prefix, person, failures = args.prefix, args.person, []

    session = zenoh_session(zenoh, args.zenoh, zargs.zenoh_cfg)
    publisher = session.declare_publisher(f"{prefix}/pose", congestion_control=zenoh.CongestionControl.BLOCK)
    arrivals = queue.SimpleQueue()  # (arrival ns, sample): stamped in zenoh's thread as it arrives
    flags_sub = session.declare_subscriber(f"{prefix}/hazard", lambda sample: arrivals.put((time.monotonic_ns(), sample)))
    status_sub = session.declare_subscriber(f"{prefix}/bridge/status")
    alive = session.liveliness().get(f"{prefix}/bridge/alive")
    if not any(r.ok is not None for r in alive):
        print(f"python peer: no bridge alive on {prefix}/bridge/alive at {args.zenoh}", file=sys.stderr)
        return 1
    source_sn = [0]

    def put(payload, attachment=PoseFrame.type_name(), with_source=True):
        source_sn[0] += 1
        info = zenoh.SourceInfo(publisher.id, source_sn[0]) if with_source else None
        publisher.put(payload, attachment=attachment, source_info=info)

    local = None
    if zargs.kill_bridge is not None:
        if iox2 is None:
            raise SystemExit("python peer: --kill-bridge reads the local flags: pip install iceoryx2")
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        node = iox2.NodeBuilder.new().name(iox2.NodeName.new("forewarn-python-zenoh-peer")).create(iox2.ServiceType.Ipc)
        local = pubsub(node, f"{prefix}/hazard", HazardFlags, True, time.monotonic() + args.wait).subscriber_builder().create()

    if zargs.forge:
        good = bytes(pose_frame(1, person, time.monotonic_ns(), 0.0))
        put(good[:-1])  # one byte short
        put(good + b"\0")  # one byte long
        put(good, attachment="forewarn::PoseFrame.v2")  # wrong type name
        put(good, attachment=None)  # no type name
        put(good, with_source=False)  # no source
    remote_seen = []
    if zargs.check_remote_put:
        other = zenoh_session(zenoh, args.zenoh, zargs.zenoh_cfg)
        other_sub = other.declare_subscriber(f"{prefix}/hazard")
        forged = HazardFlags()
        forged.seq, forged.person, forged.level = 0xF0F0F0F0F0F0, person, 0  # a CLEAR no sidecar sent
        # a third session forges (a session's own subscribers would see its own put locally)
        forger = zenoh_session(zenoh, args.zenoh, zargs.zenoh_cfg)
        time.sleep(0.3)
        forger.put(f"{prefix}/hazard", bytes(forged), attachment=HazardFlags.type_name())

    answers, order, levels, rtt_us, sent_ns, flags_of = {}, [], {}, [], {}, {}
    kill_ns, stale_after_kill, stale_seq = None, None, 0

    def drain_other():
        while zargs.check_remote_put:
            sample = other_sub.try_recv()
            if sample is None:
                return
            data = bytes(sample.payload.to_bytes())
            if len(data) == ctypes.sizeof(HazardFlags) and HazardFlags.from_buffer_copy(data).seq == 0xF0F0F0F0F0F0:
                remote_seen.append(1)
            else:
                remote_seen.append(0)

    def drain():
        drain_other()
        while True:
            try:
                arrived_ns, sample = arrivals.get_nowait()
            except queue.Empty:
                break
            data = bytes(sample.payload.to_bytes())
            att = sample.attachment
            if len(data) != ctypes.sizeof(HazardFlags) or att is None or bytes(att.to_bytes()) != HazardFlags.type_name().encode():
                failures.append(f"a sample on {prefix}/hazard that is not a HazardFlags ({len(data)} bytes)")
                continue
            flags = HazardFlags.from_buffer_copy(data)
            if flags.seq == 0xF0F0F0F0F0F0:
                failures.append("the forged flags came back to their own sender")
            if flags.person != person or flags.reasons & HEARTBEAT:
                continue
            answers[flags.pose_seq] = answers.get(flags.pose_seq, 0) + 1
            flags_of[flags.pose_seq] = (flags.level, flags.reasons)
            order.append(flags.pose_seq)
            levels[LEVELS.get(flags.level, "STOP")] = levels.get(LEVELS.get(flags.level, "STOP"), 0) + 1
            if flags.pose_seq in sent_ns:
                rtt_us.append((arrived_ns - sent_ns[flags.pose_seq]) / 1000.0)

    def watch_local():
        nonlocal stale_after_kill, stale_seq
        while local is not None:
            sample = local.receive()
            if sample is None:
                return
            f = sample.payload().contents
            if (
                kill_ns is not None
                and stale_after_kill is None
                and f.person == person
                and f.level == STOP
                and f.reasons & POSE_STALE
                and f.publish_ns > kill_ns
            ):
                # the sidecar's own publish stamp: CLOCK_MONOTONIC of this host, as kill_ns
                stale_after_kill, stale_seq = (f.publish_ns - kill_ns) / 1e6, f.pose_seq

    period = 1.0 / args.rate
    start = time.monotonic()
    for seq in range(1, args.frames + 1):
        if zargs.kill_bridge is not None and seq == args.frames // 2 + 1:
            import os
            import signal

            os.kill(zargs.kill_bridge, signal.SIGKILL)
            kill_ns = time.monotonic_ns()
        sent_ns[seq] = time.monotonic_ns()
        try:
            put(bytes(pose_frame(seq, person, sent_ns[seq] + zargs.clock_offset_ns, period)))
        except zenoh.ZError:
            if kill_ns is None:
                raise  # the link is expected to be gone only after the kill
        drain()
        watch_local()
        delay = start + seq * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline and (len(answers) < args.frames if kill_ns is None else stale_after_kill is None):
        drain()
        watch_local()
        time.sleep(0.005)
    drain()
    if zargs.take_over:
        failures += take_over(zenoh, args, zargs.take_over, zargs.zenoh_cfg, drain, flags_of)
    # with the kill: every frame up to the last one the sidecar got (the STOP's pose_seq) answered
    expected = args.frames if kill_ns is None else stale_seq
    if kill_ns is not None and stale_seq < args.frames // 2 - 5:
        failures.append(f"the sidecar's last frame before the kill was {stale_seq}, sent up to {args.frames // 2}")
    missing = [s for s in range(1, expected + 1) if s not in answers]
    duplicated = [s for s, n in answers.items() if n > 1]
    if order != sorted(order):
        failures.append("answers out of order")
    if missing or duplicated:
        failures.append(f"missing {missing[:10]} duplicated {duplicated[:10]}")
    rtt_us.sort()
    p50 = rtt_us[len(rtt_us) // 2] if rtt_us else float("nan")
    p99 = rtt_us[int(0.99 * (len(rtt_us) - 1))] if rtt_us else float("nan")
    print(
        f"python peer (zenoh): sent {args.frames} frames, answered {len(answers)} of {expected} expected, "
        f"missing {len(missing)}, duplicated {len(duplicated)}, in order {order == sorted(order)}, levels {levels}, "
        f"round trip p50 {p50:.0f} us p99 {p99:.0f} us (Python side, through the bridge)"
    )

    if zargs.kill_bridge is not None:
        if stale_after_kill is None:
            failures.append("no local STOP + pose_stale after the bridge was killed")
        else:
            print(
                f"python peer (zenoh): bridge killed after frame {args.frames // 2} was sent; the sidecar's last frame "
                f"{stale_seq}; local STOP + pose_stale published {stale_after_kill:.0f} ms after the kill "
                f"(watchdog.pose_ms {zargs.watchdog_ms:.0f}, heartbeat 50 ms)"
            )
    else:
        status = latest_status(status_sub, json, None, time.monotonic() + zargs.status_wait)
        if status is None:
            failures.append(f"no status on {prefix}/bridge/status")
        else:
            refused = status["refused"]
            print(f"python peer (zenoh): bridge status: received {status['received']}, forwarded {status['forwarded']}, "
                  f"refused {refused}, delay p50 {status['delay']['p50_us']:.0f} us p99 {status['delay']['p99_us']:.0f} us")
            if zargs.forge and not (refused["size"] >= 2 and refused["type_name"] >= 2 and refused["no_source"] >= 1):
                failures.append(f"forged samples not all refused: {refused}")
            if status["forwarded"] < args.frames:
                failures.append(f"the bridge forwarded {status['forwarded']} of {args.frames}")
            if zargs.clock_offset_ns:
                est = status["offsets_ns"].get(str(person))
                err_ms = None if est is None else (est + zargs.clock_offset_ns) / 1e6
                print(f"python peer (zenoh): injected clock offset {zargs.clock_offset_ns} ns, bridge estimate {est} ns, error {err_ms} ms")
                if err_ms is None or abs(err_ms) > 1.0:
                    failures.append(f"clock offset estimate off by {err_ms} ms")
    if zargs.check_remote_put:
        drain_other()
        forged_seen, real_seen = remote_seen.count(1), remote_seen.count(0)
        print(
            f"python peer (zenoh): a second client on {prefix}/hazard saw {real_seen} flags from the sidecar "
            f"and {forged_seen} forged by a remote put"
        )
        if forged_seen or not real_seen:
            failures.append("a remote put on the hazard key reached another remote subscriber" if forged_seen else "the second client saw no flags")
        other.close()
        forger.close()
    session.close()
    for f in failures:
        print(f"python peer (zenoh): FAIL: {f}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
