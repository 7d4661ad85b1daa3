"""A stand-in for the `ur_rtde` package's RTDE interfaces: a simulated UR controller, no robot.

`RTDEReceiveInterface` and `RTDEIOInterface` have the constructors and the methods of
`rtde_receive.RTDEReceiveInterface` and `rtde_io.RTDEIOInterface` (ur_rtde 1.6) that
ur_rtde_adapter.py calls, with the same argument lists; examples/python/test_ur_rtde_adapter.py
checks them against the real package when it is installed. Interfaces made with the same
hostname share one `SimulatedUr`, as the real ones share one controller.

The simulated controller runs a program that moves back and forth between two joint
configurations along a straight joint-space path at a nominal joint speed, scaled by its
**speed scaling**, which follows the speed slider at a bounded rate (as a UR's does: the slider
is not a brake, the controller ramps the program's speed along its path). Tests can stop it
(`protective_stop()`), cut the connection (`connected = False`) and set digital inputs;
`fastest_plan()` is the program's path ahead, for the adapter's `plan` hook.
"""

import math
import threading
import time

# A UR5e program between two configurations inside the joint limits (rad).
HOME = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
AWAY = (0.9, -1.25, 1.25, -1.57, -1.57, 0.3)

_robots = {}
_lock = threading.Lock()


class SimulatedUr:
    """A UR controller's motion under the speed slider (see the module doc)."""

    def __init__(self, a=HOME, b=AWAY, joint_speed=0.5, ramp_per_s=4.0, clock=time.monotonic):
        self.a, self.b = tuple(a), tuple(b)
        self.joint_speed = joint_speed  # rad/s of the fastest joint at speed scaling 1
        self.ramp_per_s = ramp_per_s  # how fast the speed scaling follows the slider
        self.clock = clock
        self.t0 = clock()
        self.t = self.t0
        self.s = 0.0  # path parameter, 0..1 from a to b (then back)
        self.direction = 1.0
        self.slider = 1.0
        self.scaling = 1.0
        self.qd = (0.0,) * 6
        self.protective = False
        self.emergency = False
        self.connected = True
        self.digital_in = 0
        self.slider_calls = []  # (time, value) of every setSpeedSlider
        self.register_calls = []  # (register, value) of every setInputIntRegister
        self.lock = threading.Lock()

    def _path_length(self):
        return max(abs(y - x) for x, y in zip(self.a, self.b))

    def advance(self):
        with self.lock:
            now = self.clock()
            dt = max(0.0, now - self.t)
            self.t = now
            target = 0.0 if (self.protective or self.emergency) else self.slider
            if self.protective or self.emergency:
                self.scaling = 0.0  # a protective stop halts the program
            elif self.scaling < target:
                self.scaling = min(target, self.scaling + self.ramp_per_s * dt)
            else:
                self.scaling = max(target, self.scaling - self.ramp_per_s * dt)
            ds = self.direction * self.scaling * self.joint_speed / self._path_length() * dt
            s = self.s + ds
            if s > 1.0 or s < 0.0:
                self.direction = -self.direction
                s = min(max(s, 0.0), 1.0)
            self.s = s
            rate = self.direction * self.scaling * self.joint_speed / self._path_length()
            self.qd = tuple(rate * (y - x) for x, y in zip(self.a, self.b))

    def q(self):
        return self._q_at(self.s)

    def _q_at(self, s):
        return [x + s * (y - x) for x, y in zip(self.a, self.b)]

    def fastest_plan(self, steps, dt_s):
        """The program's path ahead as the fastest motion the controller may run from now: its
        speed scaling ramping from the current value up to 1 at `ramp_per_s` (the slider raised
        at once), one joint configuration every `dt_s` from `dt_s` on. Returns (dt_s, [q])."""
        with self.lock:
            s, direction, scaling = self.s, self.direction, self.scaling
            stopped = self.protective or self.emergency
        rate = self.joint_speed / self._path_length()
        out = []
        sub = 2
        for _ in range(steps):
            for _ in range(sub):
                h = dt_s / sub
                scaling = 0.0 if stopped else min(1.0, scaling + self.ramp_per_s * h)
                s += direction * scaling * rate * h
                if s > 1.0 or s < 0.0:
                    direction = -direction
                    s = min(max(s, 0.0), 1.0)
            out.append(self._q_at(s))
        return dt_s, out

    def protective_stop(self, on=True):
        with self.lock:
            self.protective = on


def robot(hostname):
    """The simulated controller of `hostname` (made on first use)."""
    with _lock:
        if hostname not in _robots:
            _robots[hostname] = SimulatedUr()
        return _robots[hostname]


def reset(hostname, **kwargs):
    """A fresh simulated controller for `hostname` (tests)."""
    with _lock:
        _robots[hostname] = SimulatedUr(**kwargs)
        return _robots[hostname]


class RTDEReceiveInterface:
    """rtde_receive.RTDEReceiveInterface's subset used by the adapter."""

    def __init__(self, hostname, frequency=-1.0, variables=[], verbose=False, use_upper_range_registers=False, rt_priority=0):  # noqa: B006 (the real signature)
        self._ur = robot(hostname)

    def isConnected(self):
        return self._ur.connected

    def reconnect(self):
        return self._ur.connected

    def getTimestamp(self):
        self._ur.advance()
        return self._ur.t - self._ur.t0

    def getActualQ(self):
        self._ur.advance()
        return self._ur.q()

    def getActualQd(self):
        self._ur.advance()
        return list(self._ur.qd)

    def getSpeedScalingCombined(self):
        self._ur.advance()
        return self._ur.scaling

    def isProtectiveStopped(self):
        return self._ur.protective

    def isEmergencyStopped(self):
        return self._ur.emergency

    def getDigitalInState(self, input_id):
        return bool(self._ur.digital_in & (1 << input_id))


class RTDEIOInterface:
    """rtde_io.RTDEIOInterface's subset used by the adapter."""

    def __init__(self, hostname, verbose=False, use_upper_range_registers=False):
        self._ur = robot(hostname)

    def isConnected(self):
        return self._ur.connected

    def setSpeedSlider(self, speed):
        if not self._ur.connected:
            return False
        if not (0.0 <= speed <= 1.0) or math.isnan(speed):
            return False
        with self._ur.lock:
            self._ur.slider = speed
            self._ur.slider_calls.append((self._ur.clock(), speed))
        return True

    def setInputIntRegister(self, input_id, value):
        if not self._ur.connected:
            return False
        self._ur.register_calls.append((input_id, value))
        return True
