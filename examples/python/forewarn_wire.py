"""forewarn's wire payloads as ctypes structures, and the sidecar's services opened as a peer,
through the official iceoryx2 Python package (`pip install iceoryx2`).

The structures match the Rust `#[repr(C)]` types of the sidecar's `wire` module byte for byte
(include/forewarn_wire.h has the same in C; the sizes and offsets are asserted below and by
examples/python/test_forewarn_tracker.py against the C header). Each states the Rust
`#[type_name]` through a static `type_name()`, which the iceoryx2 package uses as the service's
payload type name.

Used by tracker_peer.py (pose frames out, flags in) and ur_rtde_adapter.py (robot state out,
flags in). peer.py keeps its own copy of PoseFrame and HazardFlags so that it stays one file.
"""

import ctypes
import time

NUM_JOINTS = 10
MAX_ROBOT_JOINTS = 8
MAX_PLAN_STEPS = 128
ALL_JOINTS_VALID = (1 << NUM_JOINTS) - 1

LEVEL_CLEAR, LEVEL_SLOW, LEVEL_STOP = 0, 1, 2
LEVEL_NAMES = {LEVEL_CLEAR: "CLEAR", LEVEL_SLOW: "SLOW", LEVEL_STOP: "STOP"}
NO_PERSON = 0xFFFFFFFF

# RobotState.status bits
ROBOT_STOPPED = 1 << 0
ROBOT_REDUCED_SPEED = 1 << 1

# HazardFlags.reasons bits, in bit order (the Rust `reason::NAMES`).
REASON_NAMES = (
    "predicted_contact",
    "separation_below_protective",
    "pose_stale",
    "pose_invalid",
    "robot_state_stale",
    "robot_state_invalid",
    "phase_match_poor",
    "internal_overrun",
    "sequence_anomaly",
    "timing_anomaly",
    "implausible_motion",
    "conservative_forecast",
    "warming_up",
    "margin_small",
    "geometry_failure",
    "person_capacity",
    "heartbeat",
    "hysteresis_hold",
    "predicted_separation",
    "anticipated",
    "resumed_cold",
)
HEARTBEAT = 1 << REASON_NAMES.index("heartbeat")


def reason_names(bits):
    """The names of the reason bits set in `bits` (unknown bits as `bit<N>`)."""
    return [REASON_NAMES[b] if b < len(REASON_NAMES) else f"bit{b}" for b in range(32) if bits & (1 << b)]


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


class RobotState(ctypes.Structure):
    """forewarn::RobotState.v1 (4208 bytes)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("plan_start_ns", ctypes.c_uint64),
        ("plan_dt_ns", ctypes.c_uint64),
        ("n_joints", ctypes.c_uint32),
        ("n_plan", ctypes.c_uint32),
        ("robot", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("q", ctypes.c_float * MAX_ROBOT_JOINTS),
        ("qd", ctypes.c_float * MAX_ROBOT_JOINTS),
        ("plan", (ctypes.c_float * MAX_ROBOT_JOINTS) * MAX_PLAN_STEPS),
    ]

    @staticmethod
    def type_name() -> str:
        return "forewarn::RobotState.v1"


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
assert ctypes.sizeof(RobotState) == 4208 and ctypes.alignment(RobotState) == 8
assert RobotState.q.offset == 48 and RobotState.plan.offset == 112
assert ctypes.sizeof(HazardFlags) == 112 and ctypes.alignment(HazardFlags) == 8
assert HazardFlags.speed_scale.offset == 92 and HazardFlags._reserved.offset == 104


# ---------------------------------------------------------------------------------------------
# The sidecar's services, opened as a peer (iceoryx2 imported only here: the structures above
# need nothing but ctypes).


def _iox2():
    import iceoryx2  # noqa: PLC0415 (the official PyPI package; only needed to talk to a sidecar)

    return iceoryx2


def node(name):
    """An iceoryx2 node for a peer, after cleaning up what dead nodes left behind."""
    iox2 = _iox2()
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    n = iox2.NodeBuilder.new().name(iox2.NodeName.new(name)).create(iox2.ServiceType.Ipc)
    n.try_cleanup_dead_nodes()
    return n


def _opened(what, open_call, deadline):
    iox2 = _iox2()
    while True:
        try:
            return open_call()
        except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
            if time.monotonic() > deadline:
                raise SystemExit(f"{what} not available: {e} (is `forewarn run` serving?)") from None
            time.sleep(0.05)


def open_pubsub(n, name, payload, safe_overflow, deadline):
    """Opens a sidecar's publish-subscribe service, asking only for the payload type and the
    overflow behaviour (never for more publishers, queue or nodes than the sidecar created),
    retrying until the sidecar has created it or `deadline` (time.monotonic()) has passed."""
    iox2 = _iox2()
    return _opened(
        name,
        lambda: (
            n.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload).enable_safe_overflow(safe_overflow).open()
        ),
        deadline,
    )


def open_event(n, name, deadline):
    iox2 = _iox2()
    return _opened(f"{name} (event)", lambda: n.service_builder(iox2.ServiceName.new(name)).event().open(), deadline)


class Sender:
    """A publisher and the notifier of the same service: `send(value)` publishes and wakes."""

    def __init__(self, n, name, payload, safe_overflow, deadline):
        service = open_pubsub(n, name, payload, safe_overflow, deadline)
        self.publisher = service.publisher_builder().max_loaned_samples(2).create()
        self.notifier = open_event(n, name, deadline).notifier_builder().create()

    def send(self, value):
        sample = self.publisher.loan_uninit()
        sample = sample.write_payload(value)
        sample.send()
        self.notifier.notify()


class FlagsReceiver:
    """The hazard flags subscriber: `receive()` -> (HazardFlags copy, publisher id) or None."""

    def __init__(self, n, name, deadline):
        self.subscriber = open_pubsub(n, name, HazardFlags, True, deadline).subscriber_builder().create()

    def receive(self):
        sample = self.subscriber.receive()
        if sample is None:
            return None
        flags = HazardFlags()
        ctypes.memmove(ctypes.byref(flags), ctypes.byref(sample.payload().contents), ctypes.sizeof(HazardFlags))
        return flags, sample.header.publisher_id.value
