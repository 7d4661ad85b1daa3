"""Tests of the UR RTDE adapter (ur_rtde_adapter.py) and the control-loop rules
(forewarn_robot.py), against the simulated controller of ur_rtde_stub.py (no robot here).

The last test runs it against a real sidecar (FOREWARN_BIN: a forewarn binary; ci/python-peer.sh
sets it) with a COCO-17 tracker publishing a person through forewarn_tracker: the robot runs
while the person is far, stops (slider 0) when the person comes close, stops on the sidecar's
silence, and stays stopped after a sidecar restart until re-armed from the controller's input
(the adapter with a plan hook: the simulated program's path ahead).

    FOREWARN_BIN=target/debug/forewarn python3 -m unittest discover -s examples/python -p 'test_*.py'
"""

import inspect
import math
import os
import re
import subprocess
import tempfile
import threading
import time
import unittest

import forewarn_robot as rules
import forewarn_tracker as ft
import forewarn_wire as wire
import tracker_peer
import ur_rtde_adapter as ur
import ur_rtde_stub as stub

MS = 1_000_000
# The person far from the robot (4 m) and near it (0.5 m): offsets in y from the recording's place
# at the bench edge, 2 m from the robot's base across the bench.
FAR, NEAR = -2.0, 0.7


def flags(seq, level, person=1, scale=1.0, reasons=0):
    f = wire.HazardFlags()
    f.seq, f.level, f.person, f.speed_scale, f.reasons = seq, level, person, scale, reasons
    return f


class Rules(unittest.TestCase):
    def test_silence_is_stop_and_fresh_flags_decide(self):
        g = rules.FlagGate(watchdog_s=0.15)
        self.assertEqual(g.control(0).level, wire.LEVEL_STOP)
        self.assertEqual(g.control(0).causes, rules.WATCHDOG)
        g.receive(flags(1, wire.LEVEL_CLEAR), 7, 10 * MS)
        c = g.control(20 * MS)
        self.assertEqual((c.level, c.target, c.causes), (wire.LEVEL_CLEAR, 1.0, rules.FLAGS))
        c = g.control(161 * MS)  # 151 ms after the last flags: the watchdog
        self.assertEqual((c.level, c.target, c.causes), (wire.LEVEL_STOP, 0.0, rules.WATCHDOG))

    def test_the_most_restrictive_person_wins_and_slow_takes_the_lowest_scale(self):
        g = rules.FlagGate()
        g.receive(flags(1, wire.LEVEL_SLOW, person=1, scale=0.6), 7, 0)
        g.receive(flags(2, wire.LEVEL_SLOW, person=2, scale=0.3, reasons=1 << 13), 7, 0)
        g.receive(flags(3, wire.LEVEL_CLEAR, person=3), 7, 0)
        c = g.control(MS)
        self.assertEqual((c.level, round(c.target, 6), c.reasons), (wire.LEVEL_SLOW, 0.3, 1 << 13))
        g.receive(flags(4, wire.LEVEL_STOP, person=3, reasons=2), 7, MS)
        self.assertEqual((g.control(MS).level, g.control(MS).target, g.control(MS).reasons), (wire.LEVEL_STOP, 0.0, 2))
        g.receive(flags(5, wire.LEVEL_SLOW, person=3, scale=math.nan), 7, MS)
        self.assertEqual(g.control(MS).target, 0.0)  # a NaN scale is 0

    def test_an_unknown_level_is_stop(self):
        g = rules.FlagGate()
        g.receive(flags(1, 7), 7, 0)
        c = g.control(MS)
        self.assertEqual((c.level, c.target), (wire.LEVEL_STOP, 0.0))
        self.assertTrue(c.causes & rules.UNKNOWN_LEVEL)

    def test_a_seq_that_does_not_increase_is_ignored(self):
        g = rules.FlagGate()
        self.assertEqual(g.receive(flags(5, wire.LEVEL_STOP), 7, 0), "accepted")
        self.assertEqual(g.receive(flags(5, wire.LEVEL_CLEAR), 7, MS), "stale_seq")
        self.assertEqual(g.receive(flags(4, wire.LEVEL_CLEAR), 7, MS), "stale_seq")
        self.assertEqual(g.control(2 * MS).level, wire.LEVEL_STOP)
        self.assertEqual(g.counters["stale_seq"], 2)

    def test_a_publisher_change_latches_stop_until_rearmed(self):
        g = rules.FlagGate()
        g.receive(flags(100, wire.LEVEL_CLEAR), 7, 0)
        self.assertEqual(g.control(MS).level, wire.LEVEL_CLEAR)
        # A restarted sidecar starts its seq afresh: accepted, but STOP is latched.
        self.assertEqual(g.receive(flags(1, wire.LEVEL_CLEAR), 8, 2 * MS), "publisher_changed")
        c = g.control(3 * MS)
        self.assertEqual(c.level, wire.LEVEL_STOP)
        self.assertTrue(c.causes & rules.LATCHED)
        g.receive(flags(2, wire.LEVEL_CLEAR), 8, 4 * MS)
        self.assertEqual(g.control(5 * MS).level, wire.LEVEL_STOP, "still latched")
        g.rearm()
        self.assertEqual(g.control(6 * MS).level, wire.LEVEL_CLEAR)
        self.assertEqual(g.counters["publisher_changes"], 1)

    def test_more_people_than_the_table_holds_is_stop_until_one_ages_out(self):
        g = rules.FlagGate(watchdog_s=0.15, max_people=2)
        for p in (1, 2, 3):
            g.receive(flags(p, wire.LEVEL_CLEAR, person=p), 7, 0)
        self.assertTrue(g.control(MS).causes & rules.PEOPLE_OVERFLOW)
        g.receive(flags(4, wire.LEVEL_CLEAR, person=1), 7, 200 * MS)
        self.assertEqual(g.control(201 * MS).level, wire.LEVEL_CLEAR)

    def test_bad_settings_are_refused(self):
        for bad in (0.0, -1.0, math.nan, math.inf):
            with self.assertRaises(ValueError):
                rules.FlagGate(watchdog_s=bad)
        with self.assertRaises(ValueError):
            rules.SpeedRamp(0.0)

    def test_the_speed_drops_at_once_and_rises_at_the_resume_bound(self):
        r = rules.SpeedRamp(2.0)
        self.assertEqual(r.update(0.0, 0), 0.0)
        self.assertAlmostEqual(r.update(1.0, 100 * MS), 0.2)
        self.assertAlmostEqual(r.update(1.0, 300 * MS), 0.6)
        self.assertEqual(r.update(0.1, 310 * MS), 0.1)
        self.assertEqual(r.update(math.nan, 320 * MS), 0.0)


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class Adapter(unittest.TestCase):
    def setUp(self):
        self.clock = FakeClock()
        self.ur = stub.reset("unit", clock=self.clock)
        self.adapter = ur.UrRtdeAdapter(stub.RTDEReceiveInterface("unit"), stub.RTDEIOInterface("unit"), rearm_input=3)

    def test_the_state_is_the_controllers_actual_joints(self):
        self.clock.t += 0.5
        st = self.adapter.read_state(42)
        q = self.ur.q()
        self.assertEqual((st.seq, st.stamp_ns, st.n_joints, st.n_plan, st.robot), (1, 42, 6, 0, 0))
        for j in range(6):
            self.assertAlmostEqual(st.q[j], q[j], places=6)
            self.assertAlmostEqual(st.qd[j], self.ur.qd[j], places=6)
        self.assertNotEqual(list(st.qd)[:6], [0.0] * 6, "the program moves")
        self.assertEqual(st.status, 0)
        self.ur.protective_stop()
        self.clock.t += 0.1
        st = self.adapter.read_state(43)
        self.assertEqual(st.status & wire.ROBOT_STOPPED, wire.ROBOT_STOPPED)
        self.assertEqual(list(st.qd)[:6], [0.0] * 6)

    def test_a_plan_hook_fills_the_plan_and_a_bad_one_publishes_nothing(self):
        self.adapter.plan = lambda: self.ur.fastest_plan(200, 0.02)
        st = self.adapter.read_state(1_000)
        self.assertEqual((st.n_plan, st.plan_dt_ns, st.plan_start_ns), (wire.MAX_PLAN_STEPS, 20 * MS, 1_000 + 20 * MS))
        self.assertNotEqual(list(st.plan[10])[:6], list(st.q)[:6], "the path ahead moves")
        self.adapter.plan = lambda: (0.02, [[0.0] * 5])
        self.assertIsNone(self.adapter.read_state(2_000))
        self.adapter.plan = lambda: (0.0, [[0.0] * 6])
        self.assertIsNone(self.adapter.read_state(3_000))
        self.assertEqual(self.adapter.counters["bad_state"], 2)
        self.assertIn("plan hook", self.adapter.last_error)

    def test_no_connection_publishes_nothing(self):
        self.ur.connected = False
        self.assertIsNone(self.adapter.read_state(1))
        self.assertEqual(self.adapter.counters["no_connection"], 1)
        self.adapter.set_slider(0.5, 1)
        self.assertEqual(self.adapter.counters["slider_failures"], 1)

    def test_an_rtde_error_mid_call_counts_as_no_connection(self):
        def lost(*_):
            raise RuntimeError("RTDE connection lost")

        self.adapter.receive_if.getActualQ = lost
        self.adapter.io.setSpeedSlider = lost
        self.assertIsNone(self.adapter.read_state(1))
        self.adapter.set_slider(0.0, 1)
        self.assertEqual((self.adapter.counters["no_connection"], self.adapter.counters["slider_failures"]), (1, 1))
        self.assertIn("RTDE connection lost", self.adapter.last_error)

    def test_the_command_sets_the_slider_and_the_input_rearms(self):
        g = self.adapter.gate
        cmd, speed = self.adapter.apply(0)
        self.assertEqual((cmd.level, speed, self.ur.slider), (wire.LEVEL_STOP, 0.0, 0.0))  # silence
        g.receive(flags(1, wire.LEVEL_SLOW, scale=0.4), 7, 0)
        _, speed = self.adapter.apply(MS)
        self.assertAlmostEqual(speed, 0.002)  # rising at 2 /s from 0
        _, speed = self.adapter.apply(101 * MS)
        self.assertAlmostEqual(self.ur.slider, 0.202)
        g.receive(flags(5, wire.LEVEL_CLEAR), 9, 102 * MS)  # another publisher: latched
        cmd, speed = self.adapter.apply(103 * MS)
        self.assertEqual((cmd.level, speed, self.ur.slider), (wire.LEVEL_STOP, 0.0, 0.0))
        self.assertTrue(cmd.causes & rules.LATCHED)
        self.ur.digital_in = 1 << 3  # the re-arm button on input 3, pressed: a rising edge
        g.receive(flags(6, wire.LEVEL_CLEAR), 9, 104 * MS)
        cmd, _ = self.adapter.apply(104 * MS)
        self.assertEqual((g.latched, cmd.level), (False, wire.LEVEL_CLEAR))
        g.receive(flags(1, wire.LEVEL_CLEAR), 10, 105 * MS)  # latched again, the button still held
        cmd, _ = self.adapter.apply(105 * MS)
        self.assertEqual((g.latched, cmd.level), (True, wire.LEVEL_STOP), "a held button is no new re-arm")
        self.ur.digital_in = 0
        self.adapter.apply(106 * MS)
        self.assertTrue(g.latched)
        self.ur.digital_in = 1 << 3
        g.receive(flags(2, wire.LEVEL_CLEAR), 10, 107 * MS)
        self.assertEqual(self.adapter.apply(107 * MS)[0].level, wire.LEVEL_CLEAR)
        self.assertEqual(self.adapter.counters["rearms"], 2)


def real_signature(method):
    """The argument count (without self) of a pybind11 method, from its docstring's first line."""
    first = method.__doc__.strip().splitlines()[0]
    args = re.match(r"\w+\((.*)\) ->", first).group(1)
    return len([a for a in args.split(",") if a.strip() and not a.strip().startswith("self")])


class StubMatchesUrRtde(unittest.TestCase):
    def test_every_stub_method_exists_in_ur_rtde_with_the_same_arguments(self):
        try:
            import rtde_io
            import rtde_receive
        except ImportError:
            self.skipTest("ur_rtde is not installed (ci/python-peer.sh installs it)")
        for fake, real in (
            (stub.RTDEReceiveInterface, rtde_receive.RTDEReceiveInterface),
            (stub.RTDEIOInterface, rtde_io.RTDEIOInterface),
        ):
            for name, m in inspect.getmembers(fake, inspect.isfunction):
                if name.startswith("_") and name != "__init__":
                    continue
                self.assertTrue(hasattr(real, name), f"{real.__name__} has no {name}")
                n_fake = len(inspect.signature(m).parameters) - 1
                self.assertEqual(n_fake, real_signature(getattr(real, name)), f"{real.__name__}.{name}")


def synth(binary, d):
    """(rate, rows) of one cycle of the bundled synthetic task (`forewarn synth`)."""
    path = os.path.join(d, "task.csv")
    subprocess.run([binary, "synth", "--rate", "60", "--cycles", "1", "--out", path], check=True, capture_output=True)
    return tracker_peer.read_joints_csv(path)


class Tracker(threading.Thread):
    """A COCO-17 tracker: the recording's person, rendered into COCO-17 keypoints, mapped by
    forewarn_tracker, published at 60 Hz; `offset_y` moves the person (at most 1 m/s)."""

    def __init__(self, prefix, rows, rate):
        super().__init__(daemon=True)
        self.prefix, self.rows, self.rate = prefix, rows, rate
        self.offset_y, self.target_y = FAR, FAR
        self.stop = threading.Event()
        self.sent = 0

    def run(self):
        n = wire.node(f"forewarn-test-tracker-{os.getpid()}")
        tx = wire.Sender(n, f"{self.prefix}/pose", wire.PoseFrame, False, time.monotonic() + 30)
        start = time.monotonic()
        while not self.stop.is_set():
            step = 1.0 / self.rate
            d = self.target_y - self.offset_y
            self.offset_y += max(-step, min(step, d))  # 1 m/s
            joints = [(x, y + self.offset_y, z) for x, y, z in self.rows[self.sent % len(self.rows)]]
            m = ft.map_keypoints(ft.COCO17, ft.render(ft.COCO17, joints))
            f = wire.PoseFrame(seq=self.sent + 1, stamp_ns=time.monotonic_ns(), person=1)
            m.write_into(f)
            tx.send(f)
            self.sent += 1
            delay = start + self.sent * step - time.monotonic()
            if delay > 0:
                time.sleep(delay)


@unittest.skipUnless(os.environ.get("FOREWARN_BIN"), "set FOREWARN_BIN to a forewarn binary")
class AgainstARealSidecar(unittest.TestCase):
    def test_far_runs_near_stops_silence_stops_restart_latches_until_rearmed(self):
        binary = os.environ["FOREWARN_BIN"]
        prefix = f"fw-ur-test-{os.getpid()}"
        with tempfile.TemporaryDirectory() as d:
            rate, rows = synth(binary, d)

            def sidecar(i):
                path = os.path.join(d, f"sidecar-{i}.log")
                with open(path, "w") as log:
                    p = subprocess.Popen(
                        [binary, "run", "--service-prefix", prefix, "--robot-model", "builtin:ur5e"],
                        stdout=subprocess.DEVNULL,
                        stderr=log,
                        env=dict(os.environ, FOREWARN_LOG="info"),
                    )

                def text():
                    with open(path) as f:
                        return f.read()

                until = time.monotonic() + 30
                while "sidecar ready" not in text():
                    self.assertIsNone(p.poll(), text())
                    self.assertLess(time.monotonic(), until, "the sidecar did not start")
                    time.sleep(0.05)
                return p

            sc = sidecar(0)
            robot = stub.reset("sidecar-test")
            adapter = ur.UrRtdeAdapter(
                stub.RTDEReceiveInterface("sidecar-test"),
                stub.RTDEIOInterface("sidecar-test"),
                rearm_input=0,
                plan=lambda: robot.fastest_plan(32, 0.04),
            )
            stop = threading.Event()
            log = []
            summary = {}
            loop = threading.Thread(
                target=lambda: summary.update(ur.run(adapter, prefix, 125.0, stop_event=stop, log=log.append)), daemon=True
            )
            tracker = Tracker(prefix, rows, rate)
            try:
                loop.start()
                tracker.start()

                def until(what, cond, timeout):
                    end = time.monotonic() + timeout
                    while not cond():
                        if time.monotonic() > end:
                            self.fail(
                                f"{what} within {timeout} s; tracker at y {tracker.offset_y:+.2f}, "
                                f"{tracker.sent} frames sent, alive {tracker.is_alive()}; "
                                f"adapter log: {log[-8:]}; sidecar exit: {sc.poll()}"
                            )
                        time.sleep(0.02)

                def moving():
                    q0 = robot.q()
                    time.sleep(0.2)
                    return max(abs(a - b) for a, b in zip(robot.q(), q0)) > 1e-3

                # Far: the robot runs.
                until("the slider up and the robot moving with the person far", lambda: robot.slider > 0.5 and moving(), 20)
                # Near: STOP, slider 0, the robot stands.
                tracker.target_y = NEAR
                sep = 1 << wire.REASON_NAMES.index("separation_below_protective")

                def stopped_for_the_separation():
                    c = adapter.gate.command
                    return c.level == wire.LEVEL_STOP and c.reasons & sep and c.causes == rules.FLAGS and robot.slider == 0.0

                until("STOP for the separation with the person near", stopped_for_the_separation, 10)
                until("the robot standing", lambda: robot.scaling == 0.0 and not moving(), 5)
                # Back far: it runs again.
                tracker.target_y = FAR
                until("the robot running again", lambda: robot.slider > 0.5 and moving(), 20)
                # The sidecar crashes: silence is STOP.
                sc.kill()
                sc.wait()
                until("STOP on silence", lambda: adapter.gate.command.causes & rules.WATCHDOG and robot.slider == 0.0, 2)
                # Restarted: the new publisher's flags are CLEAR, but STOP stays latched ...
                sc = sidecar(1)
                until("the new sidecar's flags", lambda: adapter.gate.counters["publisher_changes"] == 1, 10)
                time.sleep(1.0)
                self.assertTrue(adapter.gate.latched)
                self.assertEqual(robot.slider, 0.0)
                self.assertTrue(adapter.gate.command.causes & rules.LATCHED)
                # ... until the operator presses the re-arm button on digital input 0.
                robot.digital_in = 1
                until("the robot running after the re-arm", lambda: robot.slider > 0.5 and moving(), 20)
                self.assertEqual(adapter.counters["rearms"], 1)
                self.assertGreater(adapter.counters["states"], 500)
                self.assertEqual(adapter.counters["bad_state"], 0)
            finally:
                tracker.stop.set()
                stop.set()
                loop.join(5)
                sc.terminate()
                sc.wait()
            self.assertEqual(robot.slider, 0.0, "the adapter leaves the slider at 0 when it ends")
            self.assertEqual(summary["adapter"]["slider_failures"], 0)
            print(f"\n  adapter: {summary['cycles']} cycles, levels {summary['levels']}, gate {summary['gate']}", flush=True)


if __name__ == "__main__":
    unittest.main()
