#!/usr/bin/env python3
"""A Universal Robots controller as forewarn's robot: RobotState out, hazard flags -> speed slider.

Through the RTDE interface (`pip install ur_rtde`; `rtde_receive`, `rtde_io`) it reads the
controller's **actual** joint positions and speeds every cycle and publishes them as a
`RobotState` on the sidecar's robot service; it reads the sidecar's `HazardFlags`, applies the
control-loop rules (forewarn_robot.FlagGate: newest flags per person, watchdog, seq, publisher
latch, most restrictive level) and sets the **speed slider** to the commanded speed fraction:
1 for CLEAR, `speed_scale` for SLOW, 0 for STOP, lowered at once and raised at most
`--resume-rate` per second. Run the robot's own program as usual; the slider scales it along
its path. docs/robot-adapters.md says what this does and does not promise.

    python3 examples/python/ur_rtde_adapter.py --robot-ip 192.168.1.10 [--prefix forewarn]

* A publisher change of the flags (a restarted sidecar) latches STOP (slider 0) until the
  operator re-arms: type `rearm` on stdin, or press a button on the controller's standard
  digital input `--rearm-input N` (rising edge).
* The published state has no plan (`n_plan` 0) unless the integrator gives `UrRtdeAdapter` a
  `plan` hook: RTDE does not tell the program's future path, and without one the sidecar takes
  the robot to move at its joint velocity limits (docs/robot-adapters.md says what that costs).
  `status` carries STOPPED in a protective or emergency stop and REDUCED_SPEED while the
  controller's combined speed scaling is below 1.
* No RTDE connection -> no state is published (the sidecar answers STOP + robot_state_stale)
  and reconnection is tried every cycle. On exit (SIGINT, SIGTERM, end of `--duration`) the
  slider is set to 0: the robot does not run on unsupervised.
* `--heartbeat-register N` writes a counter that increases every cycle to the controller's
  input integer register N, for a program thread on the robot that stops the robot when the
  adapter goes silent (docs/robot-adapters.md).
* `--stub` runs against ur_rtde_stub.py's simulated controller instead (tests; no robot).

The sidecar must run with the robot's model (`--robot-model builtin:ur5e`, or the UR10e's) and
its base pose in the cell.
"""

import argparse
import json
import math
import os
import queue
import signal
import sys
import threading
import time

import forewarn_robot as rules
import forewarn_wire as wire

UR_JOINTS = 6


class UrRtdeAdapter:
    """One controller's state -> RobotState, and a command -> the speed slider (no iceoryx2 here:
    the loop in `run` moves the samples)."""

    def __init__(self, receive, io, gate=None, ramp=None, robot_id=0, rearm_input=None, heartbeat_register=None, plan=None):
        """`plan`: None (publish no plan), or a callable returning (dt_s, [q, ...]): the joint
        configurations the program may reach at dt_s, 2 dt_s, ... from now, at most
        MAX_PLAN_STEPS, as the fastest motion it may run (docs/robot-adapters.md)."""
        self.plan = plan
        self.receive_if = receive
        self.io = io
        self.gate = gate or rules.FlagGate()
        self.ramp = ramp or rules.SpeedRamp()
        self.robot_id = robot_id
        self.rearm_input = rearm_input
        self.heartbeat_register = heartbeat_register
        self.seq = 0
        self.last_input = None
        self.slider = None  # the value last set on the controller
        self.slider_set_ns = 0
        self.counters = {"states": 0, "no_connection": 0, "bad_state": 0, "slider_failures": 0, "rearms": 0}
        self.last_error = None

    # --- state out -----------------------------------------------------------------------
    def read_state(self, now_ns):
        """The controller's state as a RobotState stamped `now_ns`, or None (not connected, or a
        reading that is not 6 finite positions and speeds: counted, nothing published)."""
        r = self.receive_if
        try:
            if not r.isConnected():
                self.counters["no_connection"] += 1
                self.last_error = "RTDE receive interface not connected"
                r.reconnect()
                return None
            q, qd = r.getActualQ(), r.getActualQd()
            stopped = r.isProtectiveStopped() or r.isEmergencyStopped()
            reduced = r.getSpeedScalingCombined() < 0.999
        except RuntimeError as e:  # ur_rtde raises on a connection lost mid-call
            self.counters["no_connection"] += 1
            self.last_error = f"RTDE: {e}"
            return None
        if len(q) != UR_JOINTS or len(qd) != UR_JOINTS or not all(math.isfinite(v) for v in list(q) + list(qd)):
            self.counters["bad_state"] += 1
            self.last_error = f"RTDE reading is not {UR_JOINTS} finite joint positions and speeds: q={q} qd={qd}"
            return None
        st = wire.RobotState()
        self.seq += 1
        st.seq = self.seq
        st.stamp_ns = now_ns
        st.plan_start_ns = now_ns
        st.plan_dt_ns = 0
        st.n_joints = UR_JOINTS
        st.n_plan = 0
        if self.plan is not None and not self._fill_plan(st, now_ns):
            return None
        st.robot = self.robot_id
        st.status = (wire.ROBOT_STOPPED if stopped else 0) | (wire.ROBOT_REDUCED_SPEED if reduced else 0)
        for j in range(UR_JOINTS):
            st.q[j] = q[j]
            st.qd[j] = qd[j]
        self.counters["states"] += 1
        return st

    def _fill_plan(self, st, now_ns):
        dt_s, wps = self.plan()
        wps = list(wps)[: wire.MAX_PLAN_STEPS]
        if not (dt_s > 0 and math.isfinite(dt_s)) or any(
            len(w) != UR_JOINTS or not all(math.isfinite(v) for v in w) for w in wps
        ):
            self.counters["bad_state"] += 1
            self.last_error = f"plan hook: expected (dt_s > 0, [{UR_JOINTS} finite joint positions, ...]), got dt_s={dt_s}"
            return False
        dt_ns = int(round(dt_s * 1e9))
        st.plan_start_ns = now_ns + dt_ns
        st.plan_dt_ns = dt_ns
        st.n_plan = len(wps)
        for i, w in enumerate(wps):
            for j in range(UR_JOINTS):
                st.plan[i][j] = w[j]
        return True

    # --- flags in, slider out -------------------------------------------------------------
    def poll_rearm_input(self):
        """True on a rising edge of the re-arm digital input."""
        if self.rearm_input is None or not self.receive_if.isConnected():
            return False
        now = bool(self.receive_if.getDigitalInState(self.rearm_input))
        edge = now and self.last_input is False
        self.last_input = now
        return edge

    def rearm(self):
        self.counters["rearms"] += 1
        self.gate.rearm()

    def apply(self, now_ns):
        """The command at `now_ns` -> the speed slider. Returns (command, slider value)."""
        if self.poll_rearm_input():
            self.rearm()
        cmd = self.gate.control(now_ns)
        speed = self.ramp.update(cmd.target, now_ns)
        # Set on a change, and again every 0.5 s so that a slider moved on the pendant is put back.
        if self.slider is None or abs(speed - self.slider) > 1e-4 or now_ns - self.slider_set_ns > 500_000_000:
            self.set_slider(speed, now_ns)
        if self.heartbeat_register is not None:
            self.io.setInputIntRegister(self.heartbeat_register, self.seq & 0x7FFFFFFF)
        return cmd, speed

    def set_slider(self, speed, now_ns):
        """Sets the slider; a refusal or an RTDE error is counted and retried next cycle."""
        error = "setSpeedSlider refused (RTDE IO interface not connected?)"
        try:
            done = self.io.setSpeedSlider(float(speed))
        except RuntimeError as e:  # ur_rtde raises on a connection lost mid-call
            done, error = False, f"RTDE IO: {e}"
        if done:
            self.slider = speed
            self.slider_set_ns = now_ns
        else:
            self.counters["slider_failures"] += 1
            self.slider = None  # try again next cycle
            self.last_error = error


def stdin_lines():
    """A queue filled with stdin's lines by a daemon thread (non-blocking reads for the loop)."""
    q = queue.Queue()

    def reader():
        for line in sys.stdin:
            q.put(line.strip())

    if sys.stdin is not None and not sys.stdin.closed:
        threading.Thread(target=reader, daemon=True).start()
    return q


def run(adapter, prefix, rate_hz, duration_s=None, wait_s=30.0, stop_event=None, log=print, commands=None):
    """The adapter's loop over the sidecar's services until `stop_event`, `duration_s` or a
    signal. Returns a summary dict."""
    n = wire.node(f"forewarn-ur-rtde-{os.getpid()}")
    deadline = time.monotonic() + wait_s
    robot_tx = wire.Sender(n, f"{prefix}/robot", wire.RobotState, True, deadline)
    flags_rx = wire.FlagsReceiver(n, f"{prefix}/hazard", deadline)
    stop_event = stop_event or threading.Event()
    commands = commands if commands is not None else queue.Queue()
    period_ns = int(1e9 / rate_hz)
    start = time.monotonic_ns()
    end = None if duration_s is None else start + int(duration_s * 1e9)
    levels, last, cycles, late = {}, None, 0, 0
    next_ns = start
    try:
        while not stop_event.is_set() and (end is None or time.monotonic_ns() < end):
            now = time.monotonic_ns()
            while True:
                got = flags_rx.receive()
                if got is None:
                    break
                flags, publisher = got
                if adapter.gate.receive(flags, publisher, now) == "publisher_changed":
                    log("ur adapter: the hazard flags' publisher changed: STOP latched until re-armed (type `rearm`)")
            while not commands.empty():
                c = commands.get_nowait()
                if c == "rearm":
                    adapter.rearm()
                    log("ur adapter: re-armed")
                elif c:
                    log(f"ur adapter: unknown command {c!r} (expected `rearm`)")
            st = adapter.read_state(now)
            if st is not None:
                robot_tx.send(st)
            cmd, speed = adapter.apply(now)
            name = wire.LEVEL_NAMES.get(cmd.level, "STOP")
            levels[name] = levels.get(name, 0) + 1
            key = (cmd.level, cmd.causes)
            if key != last:
                log(
                    f"ur adapter: {name} slider {speed:.2f} causes {rules.cause_names(cmd.causes)} "
                    f"reasons {wire.reason_names(cmd.reasons)}"
                )
                last = key
            cycles += 1
            next_ns += period_ns
            delay = next_ns - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)
            else:
                late += 1
                next_ns = time.monotonic_ns()
    finally:
        # Fail safe: the robot does not run on unsupervised.
        adapter.set_slider(0.0, time.monotonic_ns())
    return {
        "cycles": cycles,
        "late_cycles": late,
        "levels": levels,
        "adapter": adapter.counters,
        "gate": adapter.gate.counters,
        "last_error": adapter.last_error,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot-ip", default="stub", help="the controller's address")
    ap.add_argument("--prefix", default="forewarn", help="service name prefix (PREFIX/robot, PREFIX/hazard)")
    ap.add_argument("--rate", type=float, default=125.0, help="cycles per second (RobotState published each)")
    ap.add_argument("--rtde-frequency", type=float, default=-1.0, help="RTDE receive frequency, Hz (-1: the controller's)")
    ap.add_argument("--watchdog-ms", type=float, default=150.0, help="no flags for this long -> STOP")
    ap.add_argument("--resume-rate", type=float, default=rules.RESUME_RATE_PER_S, help="slider rise bound, 1/s")
    ap.add_argument("--rearm-input", type=int, default=None, help="standard digital input whose rising edge re-arms")
    ap.add_argument("--heartbeat-register", type=int, default=None, help="input int register for a cycle counter")
    ap.add_argument("--robot-id", type=int, default=0, help="RobotState.robot")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the sidecar's services")
    ap.add_argument("--summary-json", default=None, help="write the end-of-run summary here")
    ap.add_argument("--stub", action="store_true", help="a simulated controller (ur_rtde_stub.py), no robot")
    a = ap.parse_args()
    if not (a.rate > 0 and math.isfinite(a.rate)):
        ap.error(f"--rate must be a positive number, got {a.rate}")
    if a.stub:
        import ur_rtde_stub as rtde_receive  # noqa: PLC0415

        rtde_io = rtde_receive
    else:
        try:
            import rtde_io  # noqa: PLC0415
            import rtde_receive  # noqa: PLC0415
        except ImportError as e:
            raise SystemExit(f"ur adapter: the ur_rtde package is needed (pip install ur_rtde): {e}") from None
    try:
        gate = rules.FlagGate(watchdog_s=a.watchdog_ms / 1000.0)
        ramp = rules.SpeedRamp(a.resume_rate)
    except ValueError as e:
        ap.error(str(e))
    receive = rtde_receive.RTDEReceiveInterface(a.robot_ip, a.rtde_frequency)
    io = rtde_io.RTDEIOInterface(a.robot_ip)
    adapter = UrRtdeAdapter(receive, io, gate, ramp, a.robot_id, a.rearm_input, a.heartbeat_register)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    summary = run(adapter, a.prefix, a.rate, a.duration, a.wait, stop, lambda m: print(m, flush=True), stdin_lines())
    print("ur adapter: " + json.dumps(summary), flush=True)
    if a.summary_json:
        with open(a.summary_json, "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
