"""Body-tracker keypoints -> forewarn's 10-joint skeleton, in Python (no Rust, no numpy needed).

The same layout tables and the same mapping as the Rust module `forewarn::tracker`
(docs/trackers.md): COCO-17, OpenPose BODY_25, MediaPipe Pose 33, Azure Kinect 32, ZED BODY_34
and ZED BODY_38 keypoints of one person in one frame -> the ten joints `hip spine neck head
l_shoulder l_elbow l_hand r_shoulder r_elbow r_hand` and the valid mask of `PoseFrame`.
examples/python/test_forewarn_tracker.py checks that `forewarn convert --keypoints` maps files
this module wrote to the same joints (within 1e-6 m) and the same valid masks.

    import forewarn_tracker as ft
    mapped = ft.map_keypoints(ft.COCO17, keypoints)   # 17 (x, y, z, conf) rows, metres, cell frame
    mapped.valid                                      # bit j = joint j valid
    mapped.joints[0]                                  # hip (x, y, z); NaN where the bit is clear
    mapped.write_into(frame)                          # fill a ctypes PoseFrame (invalid joints 0)

`keypoints` is any sequence of (x, y, z, conf) rows in the layout's published order: lists,
tuples, or a numpy array of shape (n, 4).

The mapping: "mid(a, b)" is the midpoint of keypoints a and b; the spine rule is
`hip + SPINE_FRACTION * (neck - hip)` of the mapped hip and neck, for the layouts without a
spine keypoint (COCO-17, BODY_25, MediaPipe). Layouts without a neck keypoint (COCO-17,
MediaPipe) take the midpoint of the shoulders; OpenPose's `Neck` is that point by construction.
The head is the layout's head keypoint where it has one, else the midpoint of the ears. The
hands are the wrists. A keypoint is observed when its confidence is at least `min_confidence`
(default 0.5); a joint is valid when every keypoint of its table entry is observed (the spine
rule's joint: when the mapped hip and neck are valid), otherwise exactly its valid bit is
cleared and its coordinates are NaN: no joint is ever taken from another keypoint. A wrong
number of keypoints, a non-finite confidence or a non-finite coordinate of an observed keypoint
raises `TrackerError` naming the layout and the keypoint.
"""

import math

NUM_JOINTS = 10
ALL_JOINTS_VALID = (1 << NUM_JOINTS) - 1
JOINT_NAMES = (
    "hip",
    "spine",
    "neck",
    "head",
    "l_shoulder",
    "l_elbow",
    "l_hand",
    "r_shoulder",
    "r_elbow",
    "r_hand",
)
HIP, SPINE, NECK = 0, 1, 2

#: Where the spine rule puts the spine between the mapped hip (0) and neck (1).
SPINE_FRACTION = 0.5
#: Keypoints with a lower confidence count as not observed (`--min-confidence`).
DEFAULT_MIN_CONFIDENCE = 0.5
#: The largest keypoint count of any layout (ZED BODY_38).
MAX_KEYPOINTS = 38

# How a joint is built: ("one", a), ("mid", a, b) with keypoint names, or ("spine",).
SPINE_RULE = ("spine",)


def _one(a):
    return ("one", a)


def _mid(a, b):
    return ("mid", a, b)


class TrackerError(ValueError):
    """A frame of keypoints that cannot be mapped; the message names the layout and keypoint."""


class Layout:
    """One keypoint layout: its names in published order and where each joint comes from."""

    def __init__(self, cli_name, name, keypoints, sources):
        self.cli_name = cli_name  # `--keypoints` of forewarn convert / replay
        self.name = name  # in messages, as the Rust module names it
        self.keypoints = tuple(keypoints)
        assert len(sources) == NUM_JOINTS
        index = {n: i for i, n in enumerate(self.keypoints)}
        # Per joint: ("one", i), ("mid", i, k) with indices, or ("spine",).
        self.sources = tuple(s if s == SPINE_RULE else (s[0],) + tuple(index[n] for n in s[1:]) for s in sources)
        # The same, with names (for tables and messages).
        self.source_names = tuple(sources)

    def __len__(self):
        return len(self.keypoints)

    def __repr__(self):
        return f"Layout({self.cli_name})"

    def index_of(self, name):
        """Index of the keypoint `name` (case-insensitive), or None."""
        low = name.lower()
        for i, n in enumerate(self.keypoints):
            if n.lower() == low:
                return i
        return None

    def uses(self, joint):
        """Indices of the keypoints joint `joint` is built from (empty for the spine rule)."""
        s = self.sources[joint]
        return () if s == SPINE_RULE else s[1:]


# ---------------------------------------------------------------------------------------------
# The layouts, in published keypoint order (as `forewarn::tracker`'s `*_NAMES` tables).

COCO17 = Layout(
    "coco17",
    "COCO-17",
    (
        "nose",
        "left_eye",
        "right_eye",
        "left_ear",
        "right_ear",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
    ),
    (
        _mid("left_hip", "right_hip"),
        SPINE_RULE,
        _mid("left_shoulder", "right_shoulder"),
        _mid("left_ear", "right_ear"),
        _one("left_shoulder"),
        _one("left_elbow"),
        _one("left_wrist"),
        _one("right_shoulder"),
        _one("right_elbow"),
        _one("right_wrist"),
    ),
)

# OpenPose's 26th output entry, `Background`, is not a keypoint.
BODY25 = Layout(
    "body25",
    "OpenPose BODY_25",
    (
        "Nose",
        "Neck",
        "RShoulder",
        "RElbow",
        "RWrist",
        "LShoulder",
        "LElbow",
        "LWrist",
        "MidHip",
        "RHip",
        "RKnee",
        "RAnkle",
        "LHip",
        "LKnee",
        "LAnkle",
        "REye",
        "LEye",
        "REar",
        "LEar",
        "LBigToe",
        "LSmallToe",
        "LHeel",
        "RBigToe",
        "RSmallToe",
        "RHeel",
    ),
    (
        _one("MidHip"),
        SPINE_RULE,
        _one("Neck"),
        _mid("LEar", "REar"),
        _one("LShoulder"),
        _one("LElbow"),
        _one("LWrist"),
        _one("RShoulder"),
        _one("RElbow"),
        _one("RWrist"),
    ),
)

MEDIAPIPE33 = Layout(
    "mediapipe33",
    "MediaPipe Pose 33",
    (
        "nose",
        "left_eye_inner",
        "left_eye",
        "left_eye_outer",
        "right_eye_inner",
        "right_eye",
        "right_eye_outer",
        "left_ear",
        "right_ear",
        "mouth_left",
        "mouth_right",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_pinky",
        "right_pinky",
        "left_index",
        "right_index",
        "left_thumb",
        "right_thumb",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
        "left_heel",
        "right_heel",
        "left_foot_index",
        "right_foot_index",
    ),
    (
        _mid("left_hip", "right_hip"),
        SPINE_RULE,
        _mid("left_shoulder", "right_shoulder"),
        _mid("left_ear", "right_ear"),
        _one("left_shoulder"),
        _one("left_elbow"),
        _one("left_wrist"),
        _one("right_shoulder"),
        _one("right_elbow"),
        _one("right_wrist"),
    ),
)

# `K4ABT_JOINT_...` without the prefix.
KINECT32 = Layout(
    "kinect32",
    "Azure Kinect 32",
    (
        "PELVIS",
        "SPINE_NAVEL",
        "SPINE_CHEST",
        "NECK",
        "CLAVICLE_LEFT",
        "SHOULDER_LEFT",
        "ELBOW_LEFT",
        "WRIST_LEFT",
        "HAND_LEFT",
        "HANDTIP_LEFT",
        "THUMB_LEFT",
        "CLAVICLE_RIGHT",
        "SHOULDER_RIGHT",
        "ELBOW_RIGHT",
        "WRIST_RIGHT",
        "HAND_RIGHT",
        "HANDTIP_RIGHT",
        "THUMB_RIGHT",
        "HIP_LEFT",
        "KNEE_LEFT",
        "ANKLE_LEFT",
        "FOOT_LEFT",
        "HIP_RIGHT",
        "KNEE_RIGHT",
        "ANKLE_RIGHT",
        "FOOT_RIGHT",
        "HEAD",
        "NOSE",
        "EYE_LEFT",
        "EAR_LEFT",
        "EYE_RIGHT",
        "EAR_RIGHT",
    ),
    (
        _one("PELVIS"),
        _one("SPINE_NAVEL"),
        _one("NECK"),
        _one("HEAD"),
        _one("SHOULDER_LEFT"),
        _one("ELBOW_LEFT"),
        _one("WRIST_LEFT"),
        _one("SHOULDER_RIGHT"),
        _one("ELBOW_RIGHT"),
        _one("WRIST_RIGHT"),
    ),
)

# ZED SDK `BODY_34_PARTS`.
ZED34 = Layout(
    "zed34",
    "ZED BODY_34",
    (
        "PELVIS",
        "NAVAL_SPINE",
        "CHEST_SPINE",
        "NECK",
        "LEFT_CLAVICLE",
        "LEFT_SHOULDER",
        "LEFT_ELBOW",
        "LEFT_WRIST",
        "LEFT_HAND",
        "LEFT_HANDTIP",
        "LEFT_THUMB",
        "RIGHT_CLAVICLE",
        "RIGHT_SHOULDER",
        "RIGHT_ELBOW",
        "RIGHT_WRIST",
        "RIGHT_HAND",
        "RIGHT_HANDTIP",
        "RIGHT_THUMB",
        "LEFT_HIP",
        "LEFT_KNEE",
        "LEFT_ANKLE",
        "LEFT_FOOT",
        "RIGHT_HIP",
        "RIGHT_KNEE",
        "RIGHT_ANKLE",
        "RIGHT_FOOT",
        "HEAD",
        "NOSE",
        "LEFT_EYE",
        "LEFT_EAR",
        "RIGHT_EYE",
        "RIGHT_EAR",
        "LEFT_HEEL",
        "RIGHT_HEEL",
    ),
    (
        _one("PELVIS"),
        _one("NAVAL_SPINE"),
        _one("NECK"),
        _one("HEAD"),
        _one("LEFT_SHOULDER"),
        _one("LEFT_ELBOW"),
        _one("LEFT_WRIST"),
        _one("RIGHT_SHOULDER"),
        _one("RIGHT_ELBOW"),
        _one("RIGHT_WRIST"),
    ),
)

# ZED SDK `BODY_38_PARTS`.
ZED38 = Layout(
    "zed38",
    "ZED BODY_38",
    (
        "PELVIS",
        "SPINE_1",
        "SPINE_2",
        "SPINE_3",
        "NECK",
        "NOSE",
        "LEFT_EYE",
        "RIGHT_EYE",
        "LEFT_EAR",
        "RIGHT_EAR",
        "LEFT_CLAVICLE",
        "RIGHT_CLAVICLE",
        "LEFT_SHOULDER",
        "RIGHT_SHOULDER",
        "LEFT_ELBOW",
        "RIGHT_ELBOW",
        "LEFT_WRIST",
        "RIGHT_WRIST",
        "LEFT_HIP",
        "RIGHT_HIP",
        "LEFT_KNEE",
        "RIGHT_KNEE",
        "LEFT_ANKLE",
        "RIGHT_ANKLE",
        "LEFT_BIG_TOE",
        "RIGHT_BIG_TOE",
        "LEFT_SMALL_TOE",
        "RIGHT_SMALL_TOE",
        "LEFT_HEEL",
        "RIGHT_HEEL",
        "LEFT_HAND_THUMB_4",
        "RIGHT_HAND_THUMB_4",
        "LEFT_HAND_INDEX_1",
        "RIGHT_HAND_INDEX_1",
        "LEFT_HAND_MIDDLE_4",
        "RIGHT_HAND_MIDDLE_4",
        "LEFT_HAND_PINKY_1",
        "RIGHT_HAND_PINKY_1",
    ),
    (
        _one("PELVIS"),
        _one("SPINE_2"),
        _one("NECK"),
        _mid("LEFT_EAR", "RIGHT_EAR"),
        _one("LEFT_SHOULDER"),
        _one("LEFT_ELBOW"),
        _one("LEFT_WRIST"),
        _one("RIGHT_SHOULDER"),
        _one("RIGHT_ELBOW"),
        _one("RIGHT_WRIST"),
    ),
)

#: Every layout, in the order of docs/trackers.md's table.
LAYOUTS = (COCO17, BODY25, MEDIAPIPE33, KINECT32, ZED34, ZED38)


def layout(cli_name):
    """The layout called `cli_name` on the command line (`coco17`, ..., case-insensitive)."""
    for lay in LAYOUTS:
        if lay.cli_name == cli_name.strip().lower():
            return lay
    raise TrackerError(f"unknown keypoint layout `{cli_name}`; expected one of {', '.join(x.cli_name for x in LAYOUTS)}")


class Mapped:
    """One frame's ten joints (metres, cell frame; NaN where invalid) and valid mask."""

    __slots__ = ("joints", "valid")

    def __init__(self, joints, valid):
        self.joints = joints
        self.valid = valid

    def is_valid(self, joint):
        return self.valid & (1 << joint) != 0

    def write_into(self, frame):
        """Joints and valid mask into a `PoseFrame` (ctypes; invalid joints as 0). The frame's
        seq, stamp and person are left alone."""
        frame.valid = self.valid
        for j in range(NUM_JOINTS):
            ok = self.is_valid(j)
            for v in range(3):
                frame.joints[j][v] = self.joints[j][v] if ok else 0.0

    def __repr__(self):
        return f"Mapped(valid={self.valid:#05x}, joints={self.joints})"


def _num(v):
    """Rust's Display of a non-finite f64, so that messages read the same from both."""
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def map_keypoints(lay, keypoints, min_confidence=DEFAULT_MIN_CONFIDENCE):
    """One frame of `lay` keypoints -> `Mapped` (the module doc; as `forewarn::tracker::map`).

    Raises `TrackerError` for a wrong keypoint count or a non-finite number."""
    names = lay.keypoints
    if len(keypoints) != len(names):
        raise TrackerError(f"{lay.name}: expected {len(names)} keypoints, got {len(keypoints)}")
    pos = [None] * len(names)  # observed keypoints' (x, y, z)
    for i, k in enumerate(keypoints):
        x, y, z, conf = (float(k[0]), float(k[1]), float(k[2]), float(k[3]))
        if not math.isfinite(conf):
            raise TrackerError(f"{lay.name}: keypoint {i} `{names[i]}`: confidence is not a finite number ({_num(conf)})")
        # `not (conf >= min)`: a NaN threshold observes nothing, as in the Rust module.
        if not conf >= min_confidence:
            continue
        for axis, v in zip("xyz", (x, y, z)):
            if not math.isfinite(v):
                raise TrackerError(f"{lay.name}: keypoint {i} `{names[i]}`: {axis} is not a finite number ({_num(v)})")
        pos[i] = (x, y, z)
    nan = (math.nan, math.nan, math.nan)
    joints = [nan] * NUM_JOINTS
    valid = 0
    for j, s in enumerate(lay.sources):
        if s[0] == "one" and pos[s[1]] is not None:
            joints[j] = pos[s[1]]
        elif s[0] == "mid" and pos[s[1]] is not None and pos[s[2]] is not None:
            a, b = pos[s[1]], pos[s[2]]
            joints[j] = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2]))
        else:
            continue
        valid |= 1 << j
    if valid & (1 << HIP) and valid & (1 << NECK):
        h, n = joints[HIP], joints[NECK]
        for j, s in enumerate(lay.sources):
            if s == SPINE_RULE:
                joints[j] = tuple(h[v] + SPINE_FRACTION * (n[v] - h[v]) for v in range(3))
                valid |= 1 << j
    return Mapped(joints, valid)


# ---------------------------------------------------------------------------------------------
# The keypoint CSV (docs/trackers.md): what `forewarn convert --keypoints` and
# `forewarn replay --keypoints` read.

AXES = ("x", "y", "z", "conf")


def keypoint_csv_header(lay, with_person=True):
    cols = ["t_s"] + (["person"] if with_person else [])
    cols += [f"{n}_{a}" for n in lay.keypoints for a in AXES]
    return ",".join(cols)


def keypoint_csv_row(lay, t_s, keypoints, person=None):
    """One row: `t_s` with 6 decimals, coordinates with 6, confidence with 4 (as the Rust
    writer); a keypoint with a non-finite number is written as four empty fields (not
    observed)."""
    if len(keypoints) != len(lay):
        raise TrackerError(f"{lay.name}: expected {len(lay)} keypoints in a frame, got {len(keypoints)}")
    fields = [f"{t_s:.6f}"]
    if person is not None:
        if not person or any(c in person for c in ",\r\n"):
            raise TrackerError(f"person id {person!r} must be non-empty, without commas or line breaks")
        fields.append(person)
    for k in keypoints:
        x, y, z, c = (float(v) for v in k[:4])
        if all(math.isfinite(v) for v in (x, y, z, c)):
            fields += [f"{x:.6f}", f"{y:.6f}", f"{z:.6f}", f"{c:.4f}"]
        else:
            fields += ["", "", "", ""]
    return ",".join(fields)


def write_keypoint_csv(path, lay, frames):
    """Write `frames`, an iterable of (t_s, person or None, keypoints), as a keypoint CSV."""
    frames = list(frames)
    with_person = any(p is not None for _, p, _ in frames)
    with open(path, "w", encoding="utf-8") as f:
        f.write(keypoint_csv_header(lay, with_person) + "\n")
        for t_s, person, kp in frames:
            f.write(keypoint_csv_row(lay, t_s, kp, person if with_person else None) + "\n")


def _column(path, ln, low, name, lay):
    try:
        return low.index(name.lower())
    except ValueError:
        raise TrackerError(f"{path}:{ln}: expected a header column `{name}` ({lay.name})") from None


def _number(path, ln, what, s):
    try:
        v = float(s)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise TrackerError(f"{path}:{ln}: expected a finite number for {what}, found `{s}`")
    return v


def read_keypoint_csv(path, lay):
    """Read a keypoint CSV of `lay` -> list of (t_s, person or None, keypoints); a keypoint with
    four empty fields reads as (nan, nan, nan, 0.0). Raises `TrackerError` naming the file, the
    line and the column."""
    out = []
    cols = None
    with open(path, encoding="utf-8") as f:
        for ln, raw in enumerate(f, 1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            fields = [s.strip() for s in line.split(",")]
            if cols is None:
                low = [s.lower() for s in fields]
                tcol = _column(path, ln, low, "t_s", lay)
                pcol = low.index("person") if "person" in low else None
                cols = [[_column(path, ln, low, f"{n}_{a}", lay) for a in AXES] for n in lay.keypoints]
                ncols = len(fields)
                continue
            if len(fields) != ncols:
                raise TrackerError(
                    f"{path}:{ln}: expected {ncols} comma-separated fields as in the header row, found {len(fields)}"
                )
            t_s = _number(path, ln, "t_s", fields[tcol])
            person = fields[pcol] if pcol is not None else None
            kps = []
            for name, c in zip(lay.keypoints, cols):
                vals = [fields[i] for i in c]
                empty = sum(1 for v in vals if v == "")
                if empty == 4:
                    kps.append((math.nan, math.nan, math.nan, 0.0))
                elif empty:
                    raise TrackerError(f"{path}:{ln}: expected all four of {name}_x,y,z,conf or none of them")
                else:
                    kps.append(tuple(_number(path, ln, f"{name}_{a}", v) for a, v in zip(AXES, vals)))
            out.append((t_s, person, kps))
    if cols is None:
        raise TrackerError(f"{path}: no header row `t_s,[person,]...` ({lay.name})")
    return out


# ---------------------------------------------------------------------------------------------
# A synthetic person in any layout (tests, examples).


def render(lay, joints, conf=0.9):
    """The keypoints of `lay` for a person whose ten joints are `joints` (cell frame, z up,
    facing +y): each joint's own keypoints where the joint is (a midpoint joint's pair placed
    symmetrically about it: ears 7 cm, hips 10 cm either side along x), every other keypoint at
    a plausible place (legs below the hip, face in front of the head, hand keypoints beyond the
    wrist, clavicles between neck and shoulder). Mapping them back gives `joints` exactly where
    the layout keeps the joint, and the layout's own neck and spine rules otherwise."""

    def at(base, d):
        return (base[0] + d[0], base[1] + d[1], base[2] + d[2], conf)

    hip, neck, head = joints[HIP], joints[NECK], joints[3]
    kp = []
    for n in lay.keypoints:
        low = n.lower()
        left = "left" in low or (low.startswith("l") and not low.startswith("lo"))
        side = -1.0 if left else 1.0
        if "knee" in low:
            kp.append(at(hip, (0.1 * side, 0.0, -0.45)))
        elif any(w in low for w in ("ankle", "heel", "foot", "toe")):
            kp.append(at(hip, (0.1 * side, 0.05, -0.9)))
        elif "hip" in low:
            kp.append(at(hip, (0.1 * side, 0.0, 0.0)))
        elif any(w in low for w in ("eye", "nose", "mouth")):
            kp.append(at(head, (0.03 * side, 0.09, 0.0)))
        elif "ear" in low:
            kp.append(at(head, (0.07 * side, 0.0, 0.0)))
        elif "head" in low and "hand" not in low:
            kp.append(at(head, (0.0, 0.0, 0.0)))
        elif any(w in low for w in ("spine", "pelvis", "neck")):
            kp.append(at(tuple(0.5 * (hip[v] + neck[v]) for v in range(3)), (0.0, 0.0, 0.0)))
        elif "clavicle" in low:
            sh = joints[4] if left else joints[7]
            kp.append(at(tuple(0.5 * (neck[v] + sh[v]) for v in range(3)), (0.0, 0.0, 0.0)))
        else:
            hand = joints[6] if left else joints[9]
            kp.append(at(hand, (0.0, 0.05, -0.03)))
    for j, s in enumerate(lay.sources):
        if s[0] == "one":
            kp[s[1]] = at(joints[j], (0.0, 0.0, 0.0))
        elif s[0] == "mid" and j != NECK:  # the shoulders are set by their own joints
            half = 0.1 if j == HIP else 0.07 if j == 3 else 0.0
            sa = -1.0 if lay.keypoints[s[1]].lower().startswith("l") else 1.0
            kp[s[1]] = at(joints[j], (sa * half, 0.0, 0.0))
            kp[s[2]] = at(joints[j], (-sa * half, 0.0, 0.0))
    return kp


def with_layout_rules(lay, joints):
    """`joints` with neck and spine moved where `lay`'s rules put them (shoulder midpoint, spine
    rule) for a layout that has no keypoint of its own for them."""
    p = [tuple(x) for x in joints]
    if lay.sources[NECK][0] == "mid":
        p[NECK] = tuple(0.5 * (p[4][v] + p[7][v]) for v in range(3))
    if lay.sources[SPINE] == SPINE_RULE:
        p[SPINE] = tuple(p[HIP][v] + SPINE_FRACTION * (p[NECK][v] - p[HIP][v]) for v in range(3))
    return p
