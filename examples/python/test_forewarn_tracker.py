"""Tests of forewarn_tracker.py: its tables, its mapping, and that `forewarn convert
--keypoints` maps files this module wrote exactly as it does (FOREWARN_BIN: a forewarn binary;
ci/python-peer.sh sets it).

    FOREWARN_BIN=target/debug/forewarn python3 -m unittest discover -s examples/python -p 'test_*.py'
"""

import math
import os
import random
import subprocess
import tempfile
import unittest

import forewarn_tracker as ft

# A standing person (cell frame, z up, m), facing +y.
POSE = (
    (0.00, -0.30, 1.00),
    (0.00, -0.30, 1.25),
    (0.00, -0.30, 1.50),
    (0.00, -0.28, 1.70),
    (-0.20, -0.30, 1.45),
    (-0.25, -0.20, 1.20),
    (-0.25, -0.05, 1.05),
    (0.20, -0.30, 1.45),
    (0.25, -0.20, 1.20),
    (0.25, -0.05, 1.05),
)

# The documented table (docs/trackers.md), joint order hip ... r_hand; "a+b" = mid(a, b).
DOCUMENTED = {
    "coco17": ("left_hip+right_hip", "spine", "left_shoulder+right_shoulder", "left_ear+right_ear", "left_shoulder",
               "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist"),
    "body25": ("MidHip", "spine", "Neck", "LEar+REar", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist"),
    "mediapipe33": ("left_hip+right_hip", "spine", "left_shoulder+right_shoulder", "left_ear+right_ear", "left_shoulder",
                    "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist"),
    "kinect32": ("PELVIS", "SPINE_NAVEL", "NECK", "HEAD", "SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "SHOULDER_RIGHT",
                 "ELBOW_RIGHT", "WRIST_RIGHT"),
    "zed34": ("PELVIS", "NAVAL_SPINE", "NECK", "HEAD", "LEFT_SHOULDER", "LEFT_ELBOW", "LEFT_WRIST", "RIGHT_SHOULDER",
              "RIGHT_ELBOW", "RIGHT_WRIST"),
    "zed38": ("PELVIS", "SPINE_2", "NECK", "LEFT_EAR+RIGHT_EAR", "LEFT_SHOULDER", "LEFT_ELBOW", "LEFT_WRIST",
              "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST"),
}  # fmt: skip


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def expected_valid(lay, dropped):
    """The valid mask when the keypoints `dropped` are not observed (docs/trackers.md)."""
    valid = ft.ALL_JOINTS_VALID
    for j in range(ft.NUM_JOINTS):
        if any(k in dropped for k in lay.uses(j)):
            valid &= ~(1 << j)
    if lay.sources[ft.SPINE] == ft.SPINE_RULE and valid & 0b101 != 0b101:
        valid &= ~(1 << ft.SPINE)
    return valid


class Tables(unittest.TestCase):
    def test_layouts_have_their_published_lengths_and_unique_names(self):
        self.assertEqual([len(x) for x in ft.LAYOUTS], [17, 25, 33, 32, 34, 38])
        for lay in ft.LAYOUTS:
            self.assertEqual(len({n.lower() for n in lay.keypoints}), len(lay), lay)
            self.assertLessEqual(len(lay), ft.MAX_KEYPOINTS)
            self.assertIs(ft.layout(lay.cli_name.upper()), lay)
        with self.assertRaisesRegex(ft.TrackerError, "coco17"):
            ft.layout("coco18")

    def test_sources_name_the_documented_keypoints(self):
        for lay in ft.LAYOUTS:
            for j, s in enumerate(lay.sources):
                if s == ft.SPINE_RULE:
                    got = "spine"
                else:
                    got = "+".join(sorted(lay.keypoints[i] for i in s[1:]))
                want = "+".join(sorted(DOCUMENTED[lay.cli_name][j].split("+")))
                self.assertEqual(got, want, f"{lay.name} joint {ft.JOINT_NAMES[j]}")


class Mapping(unittest.TestCase):
    def test_a_synthetic_person_round_trips_every_layout_within_1_cm(self):
        for lay in ft.LAYOUTS:
            p = ft.with_layout_rules(lay, POSE)
            m = ft.map_keypoints(lay, ft.render(lay, p))
            self.assertEqual(m.valid, ft.ALL_JOINTS_VALID, lay)
            for j in range(ft.NUM_JOINTS):
                self.assertLess(dist(m.joints[j], p[j]), 0.01, f"{lay.name} {ft.JOINT_NAMES[j]}")

    def test_a_dropped_keypoint_clears_exactly_the_affected_bits(self):
        for lay in ft.LAYOUTS:
            kp0 = ft.render(lay, ft.with_layout_rules(lay, POSE))
            for k in range(len(lay)):
                for conf in (0.0, 0.49):
                    kp = list(kp0)
                    kp[k] = (math.nan, math.nan, math.nan, conf)
                    m = ft.map_keypoints(lay, kp)
                    want = expected_valid(lay, {k})
                    self.assertEqual(m.valid, want, f"{lay.name}: {lay.keypoints[k]} at {conf}")
                    for j in range(ft.NUM_JOINTS):
                        self.assertEqual(math.isnan(m.joints[j][0]), not want & (1 << j))

    def test_the_confidence_threshold_is_the_setting(self):
        kp = ft.render(ft.COCO17, ft.with_layout_rules(ft.COCO17, POSE))
        kp[9] = kp[9][:3] + (0.3,)  # left_wrist
        self.assertEqual(ft.map_keypoints(ft.COCO17, kp).valid, ft.ALL_JOINTS_VALID & ~(1 << 6))
        self.assertEqual(ft.map_keypoints(ft.COCO17, kp, min_confidence=0.3).valid, ft.ALL_JOINTS_VALID)
        self.assertEqual(ft.map_keypoints(ft.COCO17, kp, min_confidence=math.nan).valid, 0)

    def test_bad_input_names_layout_and_keypoint(self):
        for lay in ft.LAYOUTS:
            kp = ft.render(lay, POSE)
            with self.assertRaisesRegex(ft.TrackerError, f"^{lay.name}: expected {len(lay)} keypoints, got {len(lay) - 1}$"):
                ft.map_keypoints(lay, kp[:-1])
        kp = ft.render(ft.BODY25, POSE)
        kp[4] = (0.0, math.nan, 0.0, 0.9)
        with self.assertRaisesRegex(ft.TrackerError, r"OpenPose BODY_25: keypoint 4 `RWrist`: y is not a finite number \(NaN\)"):
            ft.map_keypoints(ft.BODY25, kp)
        kp[4] = (0.0, 0.0, 0.0, 0.9)
        kp[20] = (0.0, 0.0, 0.0, math.inf)
        with self.assertRaisesRegex(ft.TrackerError, "LSmallToe`: confidence is not a finite number"):
            ft.map_keypoints(ft.BODY25, kp)

    def test_numpy_arrays_map_as_lists_do(self):
        try:
            import numpy as np
        except ImportError:
            self.skipTest("numpy is not installed (it is optional)")
        kp = ft.render(ft.ZED38, POSE)
        a, b = ft.map_keypoints(ft.ZED38, np.array(kp)), ft.map_keypoints(ft.ZED38, kp)
        self.assertEqual((a.valid, a.joints), (b.valid, b.joints))

    def test_write_into_a_pose_frame(self):
        import forewarn_wire as wire

        kp = ft.render(ft.ZED38, POSE)
        kp[17] = (0.0, 0.0, 0.0, 0.0)  # RIGHT_WRIST
        m = ft.map_keypoints(ft.ZED38, kp)
        f = wire.PoseFrame(seq=7, person=3)
        m.write_into(f)
        self.assertEqual((f.seq, f.person, f.valid), (7, 3, ft.ALL_JOINTS_VALID & ~(1 << 9)))
        self.assertEqual(list(f.joints[9]), [0.0, 0.0, 0.0])
        self.assertAlmostEqual(f.joints[0][2], m.joints[0][2], places=6)


def read_forewarn_csv(path):
    """{person: [(valid, joints)]} of a 10-joint forewarn CSV."""
    people, cols = {}, None
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            fields = line.split(",")
            if cols is None:
                cols = [[fields.index(f"{n}_{a}") for a in "xyz"] for n in ft.JOINT_NAMES]
                pcol = fields.index("person")
                continue
            valid, joints = 0, []
            for j, c in enumerate(cols):
                v = [fields[i] for i in c]
                if all(v):
                    valid |= 1 << j
                    joints.append(tuple(float(x) for x in v))
                else:
                    joints.append(None)
            people.setdefault(fields[pcol], []).append((valid, joints))
    return people


@unittest.skipUnless(os.environ.get("FOREWARN_BIN"), "set FOREWARN_BIN to a forewarn binary")
class AgainstTheRustAdapter(unittest.TestCase):
    def test_forewarn_convert_maps_python_written_files_as_this_module_does(self):
        """Per layout: two people, 3 + len(layout) frames at 30 Hz; frame 3 + k of person `a`
        has keypoint k below the threshold, person `b` has random confidences. The binary's
        joints equal this module's within 1e-6 m and its valid masks equal this module's."""
        rng = random.Random(25)
        rate = 30.0
        with tempfile.TemporaryDirectory() as d:
            for lay in ft.LAYOUTS:
                rows, want = [], {"a": [], "b": []}
                for i in range(3 + len(lay)):
                    for who, dx in (("a", 0.0), ("b", 0.8)):
                        p = [(x + dx + 0.01 * i, y + 0.002 * i * j, z) for j, (x, y, z) in enumerate(POSE)]
                        kp = ft.render(lay, p)
                        if who == "a" and i >= 3:
                            k = i - 3
                            kp[k] = kp[k][:3] + (0.25,)
                        if who == "b":
                            kp = [k[:3] + (rng.choice((0.1, 0.6, 0.95)),) for k in kp]
                        rows.append((2.0 + i / rate, who, kp))
                path = os.path.join(d, f"{lay.cli_name}.csv")
                ft.write_keypoint_csv(path, lay, rows)
                # This module maps what it wrote (the values as the file has them).
                for _, who, kp in ft.read_keypoint_csv(path, lay):
                    want[who].append(ft.map_keypoints(lay, kp))
                out = os.path.join(d, f"{lay.cli_name}-out.csv")
                r = subprocess.run(
                    [os.environ["FOREWARN_BIN"], "convert", "--keypoints", lay.cli_name, path, "--out", out, "--rate", "30"],
                    capture_output=True,
                    text=True,
                    env=dict(os.environ, FOREWARN_LOG="warn"),
                )
                self.assertEqual(r.returncode, 0, r.stderr)
                got = read_forewarn_csv(out)
                self.assertEqual(sorted(got), ["a", "b"])
                for who in ("a", "b"):
                    self.assertEqual(len(got[who]), len(want[who]), f"{lay.name} {who}")
                    for i, ((valid, joints), m) in enumerate(zip(got[who], want[who])):
                        self.assertEqual(valid, m.valid, f"{lay.name} {who} frame {i}")
                        for j in range(ft.NUM_JOINTS):
                            if m.is_valid(j):
                                err = max(abs(u - v) for u, v in zip(joints[j], m.joints[j]))
                                self.assertLessEqual(err, 1e-6, f"{lay.name} {who} frame {i} {ft.JOINT_NAMES[j]}")
                # Every keypoint dropped alone cleared what the tables say, in both.
                for k in range(len(lay)):
                    self.assertEqual(got["a"][3 + k][0], expected_valid(lay, {k}), f"{lay.name} {lay.keypoints[k]}")


if __name__ == "__main__":
    unittest.main()
