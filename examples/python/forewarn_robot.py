"""The rules a robot control loop applies to forewarn's hazard flags, in Python.

The same rules as the Rust reference loop (the follower module of forewarn's tools; README, "For
robot control loops"; docs/threat-model.md, "What the control loop checks"), for a Python robot
adapter such as ur_rtde_adapter.py:

* the newest flags **per person** are kept with the time **this loop** received them; an entry
  counts while it is younger than the watchdog (default 0.15 s: three heartbeat periods of the
  sidecar's default 20 Hz). No entry that young -> STOP (`watchdog`): silence is a hazard;
* the command is the most restrictive of the counting entries: the highest level, and among
  SLOWs the lowest `speed_scale` (NaN -> 0). Any level but 0, 1, 2 is STOP (`unknown_level`);
* flags whose `seq` does not increase over the last accepted one of the same publisher are
  ignored (duplicates, replays, reordering);
* when the flags' publisher changes (a restarted or second sidecar) STOP is **latched**
  (`latched`) until the operator re-arms (`FlagGate.rearm()`); the first publisher seen is not a
  change;
* more distinct people at once than `max_people` -> STOP (`people_overflow`) until an entry ages
  out.

`Command.target` is the speed fraction to command: 1 for CLEAR, the flags' `speed_scale`
(clamped to 0..1) for SLOW, 0 for STOP. How fast the robot may move toward it is the robot's
business (the robot contract in docs/sidecar.md); `SpeedRamp` is the resume bound the reference
loop uses (slowing at once, resuming at most 2 /s).
"""

import math

import forewarn_wire as wire

DEFAULT_WATCHDOG_S = 0.15
RESUME_RATE_PER_S = 2.0

CAUSE_NAMES = ("flags", "watchdog", "latched", "unknown_level", "people_overflow")
FLAGS, WATCHDOG, LATCHED, UNKNOWN_LEVEL, PEOPLE_OVERFLOW = (1 << i for i in range(5))


def cause_names(bits):
    return [n for i, n in enumerate(CAUSE_NAMES) if bits & (1 << i)]


class Command:
    """The level to command, its speed fraction, the reasons of the deciding flags, and why
    (`causes`: FLAGS, WATCHDOG, LATCHED, ... bits)."""

    __slots__ = ("level", "target", "reasons", "causes")

    def __init__(self, level, target, reasons, causes):
        self.level, self.target, self.reasons, self.causes = level, target, reasons, causes

    def __repr__(self):
        lvl = wire.LEVEL_NAMES.get(self.level, "STOP")
        reasons, causes = wire.reason_names(self.reasons), cause_names(self.causes)
        return f"Command({lvl}, target={self.target:.3f}, reasons={reasons}, causes={causes})"


class FlagGate:
    """Per-person newest flags, watchdog, seq and publisher checks -> the command (module doc)."""

    def __init__(self, watchdog_s=DEFAULT_WATCHDOG_S, max_people=16):
        if not (watchdog_s > 0 and math.isfinite(watchdog_s)):
            raise ValueError(f"watchdog must be a positive number of seconds, got {watchdog_s}")
        if max_people < 1:
            raise ValueError(f"max_people must be at least 1, got {max_people}")
        self.watchdog_ns = int(watchdog_s * 1e9)
        self.max_people = max_people
        self.entries = {}  # person -> (level, speed_scale, reasons, recv_ns)
        self.publisher = None
        self.last_seq = None
        self.latched = False
        self.overflow_until_ns = None
        self.counters = {"accepted": 0, "stale_seq": 0, "publisher_changes": 0, "watchdog_cycles": 0, "stops": 0}
        self.command = Command(wire.LEVEL_STOP, 0.0, 0, WATCHDOG)

    def _fresh(self, recv_ns, now_ns):
        return now_ns >= recv_ns and now_ns - recv_ns <= self.watchdog_ns

    def receive(self, flags, publisher, now_ns):
        """A HazardFlags received at `now_ns` (time.monotonic_ns()) from `publisher` (the
        iceoryx2 publisher id). Returns "accepted", "stale_seq" or "publisher_changed"."""
        receipt = "accepted"
        if self.publisher is not None and publisher != self.publisher:
            self.latched = True
            self.last_seq = None
            self.entries.clear()
            self.counters["publisher_changes"] += 1
            receipt = "publisher_changed"
        self.publisher = publisher
        if self.last_seq is not None and flags.seq <= self.last_seq:
            self.counters["stale_seq"] += 1
            return "stale_seq"
        self.last_seq = flags.seq
        self.counters["accepted"] += 1
        entry = (flags.level, flags.speed_scale, flags.reasons, now_ns)
        if flags.person in self.entries:
            self.entries[flags.person] = entry
        else:
            for p in [p for p, e in self.entries.items() if not self._fresh(e[3], now_ns)]:
                del self.entries[p]
            if len(self.entries) < self.max_people:
                self.entries[flags.person] = entry
            else:
                # Every slot holds a person heard from within the watchdog: STOP until one ages out.
                self.overflow_until_ns = now_ns + self.watchdog_ns
        return receipt

    def rearm(self):
        """Operator re-arm: clears a latched STOP (the flags decide again from the next cycle)."""
        self.latched = False

    def control(self, now_ns):
        """The command at `now_ns` from the kept flags (module doc)."""
        level, scale, reasons, causes, any_fresh = wire.LEVEL_CLEAR, math.inf, 0, 0, False
        for person in list(self.entries):
            lvl_raw, sc, rs, recv_ns = self.entries[person]
            if not self._fresh(recv_ns, now_ns):
                del self.entries[person]
                continue
            any_fresh = True
            if lvl_raw > wire.LEVEL_STOP:
                causes |= UNKNOWN_LEVEL
            lvl = min(lvl_raw, wire.LEVEL_STOP)
            if lvl > level:
                level, reasons = lvl, 0
            if lvl == level:
                reasons |= rs
            if lvl == wire.LEVEL_SLOW:
                scale = min(scale, 0.0 if math.isnan(sc) else sc)
        if any_fresh:
            causes |= FLAGS
        else:
            level = wire.LEVEL_STOP
            causes |= WATCHDOG
            self.counters["watchdog_cycles"] += 1
        if self.latched:
            level = wire.LEVEL_STOP
            causes |= LATCHED
        if self.overflow_until_ns is not None:
            if now_ns <= self.overflow_until_ns:
                level = wire.LEVEL_STOP
                causes |= PEOPLE_OVERFLOW
            else:
                self.overflow_until_ns = None
        target = {wire.LEVEL_CLEAR: 1.0, wire.LEVEL_SLOW: min(max(scale, 0.0), 1.0)}.get(level, 0.0)
        if level == wire.LEVEL_STOP and self.command.level != wire.LEVEL_STOP:
            self.counters["stops"] += 1
        self.command = Command(level, target, reasons, causes)
        return self.command


class SpeedRamp:
    """The commanded speed fraction: down to the target at once, up at most `rate_per_s`."""

    def __init__(self, rate_per_s=RESUME_RATE_PER_S):
        if not rate_per_s > 0:
            raise ValueError(f"resume rate must be positive, got {rate_per_s}")
        self.rate_per_s = rate_per_s
        self.value = 0.0
        self.t_ns = None

    def update(self, target, now_ns):
        dt = 0.0 if self.t_ns is None else max(0.0, (now_ns - self.t_ns) * 1e-9)
        self.t_ns = now_ns
        target = min(max(target, 0.0), 1.0) if not math.isnan(target) else 0.0
        self.value = target if target <= self.value else min(target, self.value + self.rate_per_s * dt)
        return self.value
