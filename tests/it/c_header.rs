//! `include/forewarn_wire.h` matches the Rust wire layout: a C program compiled with the
//! system C compiler prints every struct's size, alignment and field offsets and the constant
//! values, and they are compared with `size_of` / `align_of` / `offset_of!` and the Rust
//! constants. The header's tracker tables (`forewarn_LAYOUTS`) and `forewarn_map_keypoints()`
//! are compared with `forewarn::tracker`: every name, every joint source, and the mapping of
//! 21 frames per layout with confidences on both sides of the threshold. The Python peers'
//! copies (`examples/python/forewarn_wire.py`, `forewarn_tracker.py`) are compared the same way
//! through `python3` (`PYTHON` to pick another interpreter).

use crate::common;

use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;
use std::process::Command;

use forewarn::tracker::{self, Keypoint, Source, TrackerSettings};
use forewarn::wire::{self, HazardFlags, PoseFrame, Prediction, RobotState, reason};

const PROGRAM: &str = r#"
#include <stdio.h>
#include <stddef.h>
#include <stdalign.h>
#include "forewarn_wire.h"
#define S(T) printf(#T ".size %zu\n" #T ".align %zu\n", sizeof(forewarn_##T), alignof(forewarn_##T))
#define O(T, f) printf(#T "." #f " %zu\n", offsetof(forewarn_##T, f))
#define C(name) printf(#name " %llu\n", (unsigned long long)(FOREWARN_##name))
int main(void) {
    S(PoseFrame); O(PoseFrame, seq); O(PoseFrame, stamp_ns); O(PoseFrame, person);
    O(PoseFrame, valid); O(PoseFrame, joints);
    S(RobotState); O(RobotState, seq); O(RobotState, stamp_ns); O(RobotState, plan_start_ns);
    O(RobotState, plan_dt_ns); O(RobotState, n_joints); O(RobotState, n_plan); O(RobotState, robot);
    O(RobotState, status); O(RobotState, q); O(RobotState, qd); O(RobotState, plan);
    S(HazardFlags); O(HazardFlags, seq); O(HazardFlags, pose_seq); O(HazardFlags, pose_stamp_ns);
    O(HazardFlags, publish_ns); O(HazardFlags, compute_ns); O(HazardFlags, robot_seq);
    O(HazardFlags, person); O(HazardFlags, level); O(HazardFlags, reasons); O(HazardFlags, joints);
    O(HazardFlags, limbs); O(HazardFlags, links); O(HazardFlags, phase_index);
    O(HazardFlags, model_index); O(HazardFlags, min_separation_m);
    O(HazardFlags, protective_distance_m); O(HazardFlags, time_to_contact_s);
    O(HazardFlags, speed_scale); O(HazardFlags, match_cost); O(HazardFlags, phase);
    O(HazardFlags, _reserved);
    S(Prediction); O(Prediction, seq); O(Prediction, pose_seq); O(Prediction, pose_stamp_ns);
    O(Prediction, step_dt_ns); O(Prediction, person); O(Prediction, n_steps); O(Prediction, level);
    O(Prediction, _pad); O(Prediction, current); O(Prediction, current_radius);
    O(Prediction, positions); O(Prediction, radii);
    C(NUM_JOINTS); C(MAX_ROBOT_JOINTS); C(MAX_PLAN_STEPS); C(MAX_HORIZON); C(ALL_JOINTS_VALID);
    C(LEVEL_CLEAR); C(LEVEL_SLOW); C(LEVEL_STOP); C(NO_PERSON);
    C(ROBOT_STOPPED); C(ROBOT_REDUCED_SPEED);
    C(REASON_PREDICTED_CONTACT); C(REASON_SEPARATION_BELOW_PROTECTIVE); C(REASON_POSE_STALE);
    C(REASON_POSE_INVALID); C(REASON_ROBOT_STATE_STALE); C(REASON_ROBOT_STATE_INVALID);
    C(REASON_PHASE_MATCH_POOR); C(REASON_INTERNAL_OVERRUN); C(REASON_SEQUENCE_ANOMALY);
    C(REASON_TIMING_ANOMALY); C(REASON_IMPLAUSIBLE_MOTION); C(REASON_CONSERVATIVE_FORECAST);
    C(REASON_WARMING_UP); C(REASON_MARGIN_SMALL); C(REASON_GEOMETRY_FAILURE);
    C(REASON_PERSON_CAPACITY); C(REASON_HEARTBEAT); C(REASON_HYSTERESIS_HOLD);
    C(REASON_PREDICTED_SEPARATION); C(REASON_ANTICIPATED);
    C(REASON_RESUMED_COLD);
    printf("TYPE_NAME_POSE_FRAME %s\nTYPE_NAME_ROBOT_STATE %s\nTYPE_NAME_HAZARD_FLAGS %s\nTYPE_NAME_PREDICTION %s\n",
        FOREWARN_TYPE_NAME_POSE_FRAME, FOREWARN_TYPE_NAME_ROBOT_STATE,
        FOREWARN_TYPE_NAME_HAZARD_FLAGS, FOREWARN_TYPE_NAME_PREDICTION);
    return 0;
}
"#;

fn c_layout(tag: &str) -> BTreeMap<String, String> {
    c_output(tag, PROGRAM)
}

/// Compiles and runs `program` against the header; its `key value` lines.
fn c_output(tag: &str, program: &str) -> BTreeMap<String, String> {
    let dir = common::scratch(tag);
    let src = dir.join("layout.c");
    let exe = dir.join("layout");
    std::fs::write(&src, program).expect("write C source");
    let include = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("include");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(&include)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .expect("run the C compiler (set CC if `cc` is not on PATH)");
    assert!(out.status.success(), "C compile failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let run = Command::new(&exe).output().expect("run layout program");
    assert!(run.status.success());
    String::from_utf8(run.stdout)
        .expect("utf-8")
        .lines()
        .filter_map(|l| l.split_once(' ').map(|(k, v)| (k.to_string(), v.to_string())))
        .collect()
}

#[test]
fn c_header_layout_matches_the_rust_wire_types() {
    let c = c_layout("c_header_layout");
    let mut rust: Vec<(&str, usize)> = vec![
        ("PoseFrame.size", size_of::<PoseFrame>()),
        ("PoseFrame.align", align_of::<PoseFrame>()),
        ("PoseFrame.seq", offset_of!(PoseFrame, seq)),
        ("PoseFrame.stamp_ns", offset_of!(PoseFrame, stamp_ns)),
        ("PoseFrame.person", offset_of!(PoseFrame, person)),
        ("PoseFrame.valid", offset_of!(PoseFrame, valid)),
        ("PoseFrame.joints", offset_of!(PoseFrame, joints)),
        ("RobotState.size", size_of::<RobotState>()),
        ("RobotState.align", align_of::<RobotState>()),
        ("RobotState.seq", offset_of!(RobotState, seq)),
        ("RobotState.stamp_ns", offset_of!(RobotState, stamp_ns)),
        ("RobotState.plan_start_ns", offset_of!(RobotState, plan_start_ns)),
        ("RobotState.plan_dt_ns", offset_of!(RobotState, plan_dt_ns)),
        ("RobotState.n_joints", offset_of!(RobotState, n_joints)),
        ("RobotState.n_plan", offset_of!(RobotState, n_plan)),
        ("RobotState.robot", offset_of!(RobotState, robot)),
        ("RobotState.status", offset_of!(RobotState, status)),
        ("RobotState.q", offset_of!(RobotState, q)),
        ("RobotState.qd", offset_of!(RobotState, qd)),
        ("RobotState.plan", offset_of!(RobotState, plan)),
        ("HazardFlags.size", size_of::<HazardFlags>()),
        ("HazardFlags.align", align_of::<HazardFlags>()),
        ("HazardFlags.seq", offset_of!(HazardFlags, seq)),
        ("HazardFlags.pose_seq", offset_of!(HazardFlags, pose_seq)),
        ("HazardFlags.pose_stamp_ns", offset_of!(HazardFlags, pose_stamp_ns)),
        ("HazardFlags.publish_ns", offset_of!(HazardFlags, publish_ns)),
        ("HazardFlags.compute_ns", offset_of!(HazardFlags, compute_ns)),
        ("HazardFlags.robot_seq", offset_of!(HazardFlags, robot_seq)),
        ("HazardFlags.person", offset_of!(HazardFlags, person)),
        ("HazardFlags.level", offset_of!(HazardFlags, level)),
        ("HazardFlags.reasons", offset_of!(HazardFlags, reasons)),
        ("HazardFlags.joints", offset_of!(HazardFlags, joints)),
        ("HazardFlags.limbs", offset_of!(HazardFlags, limbs)),
        ("HazardFlags.links", offset_of!(HazardFlags, links)),
        ("HazardFlags.phase_index", offset_of!(HazardFlags, phase_index)),
        ("HazardFlags.model_index", offset_of!(HazardFlags, model_index)),
        ("HazardFlags.min_separation_m", offset_of!(HazardFlags, min_separation_m)),
        ("HazardFlags.protective_distance_m", offset_of!(HazardFlags, protective_distance_m)),
        ("HazardFlags.time_to_contact_s", offset_of!(HazardFlags, time_to_contact_s)),
        ("HazardFlags.speed_scale", offset_of!(HazardFlags, speed_scale)),
        ("HazardFlags.match_cost", offset_of!(HazardFlags, match_cost)),
        ("HazardFlags.phase", offset_of!(HazardFlags, phase)),
        ("HazardFlags._reserved", offset_of!(HazardFlags, _reserved)),
        ("Prediction.size", size_of::<Prediction>()),
        ("Prediction.align", align_of::<Prediction>()),
        ("Prediction.seq", offset_of!(Prediction, seq)),
        ("Prediction.pose_seq", offset_of!(Prediction, pose_seq)),
        ("Prediction.pose_stamp_ns", offset_of!(Prediction, pose_stamp_ns)),
        ("Prediction.step_dt_ns", offset_of!(Prediction, step_dt_ns)),
        ("Prediction.person", offset_of!(Prediction, person)),
        ("Prediction.n_steps", offset_of!(Prediction, n_steps)),
        ("Prediction.level", offset_of!(Prediction, level)),
        ("Prediction._pad", offset_of!(Prediction, _pad)),
        ("Prediction.current", offset_of!(Prediction, current)),
        ("Prediction.current_radius", offset_of!(Prediction, current_radius)),
        ("Prediction.positions", offset_of!(Prediction, positions)),
        ("Prediction.radii", offset_of!(Prediction, radii)),
        ("NUM_JOINTS", forewarn::skeleton::NUM_JOINTS),
        ("MAX_ROBOT_JOINTS", wire::MAX_ROBOT_JOINTS),
        ("MAX_PLAN_STEPS", wire::MAX_PLAN_STEPS),
        ("MAX_HORIZON", wire::MAX_HORIZON),
        ("ALL_JOINTS_VALID", wire::ALL_JOINTS_VALID as usize),
        ("LEVEL_CLEAR", wire::Level::Clear as usize),
        ("LEVEL_SLOW", wire::Level::Slow as usize),
        ("LEVEL_STOP", wire::Level::Stop as usize),
        ("NO_PERSON", forewarn::pipeline::NO_PERSON as usize),
        ("ROBOT_STOPPED", wire::robot_status::STOPPED as usize),
        ("ROBOT_REDUCED_SPEED", wire::robot_status::REDUCED_SPEED as usize),
    ];
    let reason_names: Vec<String> = reason::NAMES.iter().map(|n| format!("REASON_{}", n.to_ascii_uppercase())).collect();
    for (bit, name) in reason_names.iter().enumerate() {
        rust.push((name.as_str(), 1usize << bit));
    }
    let mut mismatches = Vec::new();
    for (key, value) in &rust {
        match c.get(*key) {
            Some(v) if v == &value.to_string() => {}
            other => mismatches.push(format!("{key}: rust {value}, C {other:?}")),
        }
    }
    assert!(mismatches.is_empty(), "layout mismatches:\n{}", mismatches.join("\n"));
    // Every line the C program printed was compared (nothing in the header goes unchecked).
    assert_eq!(c.len(), rust.len() + 4, "C printed {} entries", c.len());
}

#[test]
fn c_header_type_names_match_the_rust_type_names() {
    let c = c_layout("c_header_names");
    assert_eq!(c["TYPE_NAME_POSE_FRAME"], wire::type_names::POSE_FRAME);
    assert_eq!(c["TYPE_NAME_ROBOT_STATE"], wire::type_names::ROBOT_STATE);
    assert_eq!(c["TYPE_NAME_HAZARD_FLAGS"], wire::type_names::HAZARD_FLAGS);
    assert_eq!(c["TYPE_NAME_PREDICTION"], wire::type_names::PREDICTION);
}

/// The tracker tables and `forewarn_map_keypoints()`: per layout its names and sources, and the
/// mapping of 20 frames of deterministic keypoints (confidences 0.0 to 0.9, so that about half
/// the keypoints are below the threshold) and one frame with every keypoint observed.
const TRACKER_PROGRAM: &str = r#"
#include <stdio.h>
#include "forewarn_wire.h"
static double kp_value(int l, int f, int k, int axis) {
    switch (axis) {
    case 0: return (double)((k * 37 + f * 11 + l * 5) % 101) / 50.0 - 1.0;
    case 1: return (double)((k * 53 + f * 7 + l * 3) % 97) / 50.0 - 1.0;
    case 2: return (double)((k * 29 + f * 13 + l) % 89) / 40.0;
    default: return f == 20 ? 0.9 : (double)((k * 7 + f * 3 + l) % 10) / 10.0;
    }
}
int main(void) {
    printf("SPINE_FRACTION %.17g\nDEFAULT_MIN_CONFIDENCE %.17g\nMAX_KEYPOINTS %d\nNUM_LAYOUTS %d\n",
        FOREWARN_SPINE_FRACTION, FOREWARN_DEFAULT_MIN_CONFIDENCE, FOREWARN_MAX_KEYPOINTS, FOREWARN_NUM_LAYOUTS);
    printf("INDEX %d %d %d %d %d %d\n", FOREWARN_LAYOUT_COCO17, FOREWARN_LAYOUT_BODY25, FOREWARN_LAYOUT_MEDIAPIPE33,
        FOREWARN_LAYOUT_KINECT32, FOREWARN_LAYOUT_ZED34, FOREWARN_LAYOUT_ZED38);
    for (int l = 0; l < FOREWARN_NUM_LAYOUTS; l++) {
        const forewarn_Layout *lay = &forewarn_LAYOUTS[l];
        printf("L%d.cli %s\nL%d.name %s\nL%d.n %u\n", l, lay->cli_name, l, lay->name, l, lay->n_keypoints);
        for (uint32_t k = 0; k < lay->n_keypoints; k++) printf("L%d.k%u %s\n", l, k, lay->keypoints[k]);
        for (int j = 0; j < FOREWARN_NUM_JOINTS; j++)
            printf("L%d.s%d %u %u %u\n", l, j, lay->sources[j].kind, lay->sources[j].a, lay->sources[j].b);
        double kp[FOREWARN_MAX_KEYPOINTS][4];
        double joints[FOREWARN_NUM_JOINTS][3];
        uint32_t valid = 0, bad = 99;
        for (int f = 0; f <= 20; f++) {
            for (uint32_t k = 0; k < lay->n_keypoints; k++)
                for (int a = 0; a < 4; a++) kp[k][a] = kp_value(l, f, (int)k, a);
            int rc = forewarn_map_keypoints(lay, (const double (*)[4])kp, lay->n_keypoints,
                FOREWARN_DEFAULT_MIN_CONFIDENCE, joints, &valid, &bad);
            printf("M%d.%d %d %u", l, f, rc, valid);
            for (int j = 0; j < FOREWARN_NUM_JOINTS; j++)
                if (valid & (1u << j)) printf(" %.17g %.17g %.17g", joints[j][0], joints[j][1], joints[j][2]);
            printf("\n");
        }
        printf("E%d.count %d\n", l, forewarn_map_keypoints(lay, (const double (*)[4])kp, lay->n_keypoints - 1, 0.5, joints, &valid, &bad));
        kp[4][3] = NAN;
        int rc = forewarn_map_keypoints(lay, (const double (*)[4])kp, lay->n_keypoints, 0.5, joints, &valid, &bad);
        printf("E%d.nan %d %u\n", l, rc, bad);
    }
    return 0;
}
"#;

/// The same keypoints as `kp_value` in [`TRACKER_PROGRAM`].
fn kp_value(l: i64, f: i64, k: i64, axis: usize) -> f64 {
    match axis {
        0 => ((k * 37 + f * 11 + l * 5) % 101) as f64 / 50.0 - 1.0,
        1 => ((k * 53 + f * 7 + l * 3) % 97) as f64 / 50.0 - 1.0,
        2 => ((k * 29 + f * 13 + l) % 89) as f64 / 40.0,
        _ if f == 20 => 0.9,
        _ => ((k * 7 + f * 3 + l) % 10) as f64 / 10.0,
    }
}

/// `kind a b` of a joint source, as the C header and the Python module write it.
fn source_triple(s: Source) -> String {
    match s {
        Source::One(a) => format!("0 {a} 0"),
        Source::Mid(a, b) => format!("1 {a} {b}"),
        Source::SpineRule => "2 0 0".to_string(),
    }
}

/// The `L<l>.*` table lines every copy of the tables must print, from `forewarn::tracker`.
fn rust_tables() -> Vec<(String, String)> {
    let mut want = Vec::new();
    for (l, lay) in tracker::LAYOUTS.iter().enumerate() {
        want.push((format!("L{l}.cli"), lay.cli_name().to_string()));
        want.push((format!("L{l}.name"), lay.name().to_string()));
        want.push((format!("L{l}.n"), lay.len().to_string()));
        for (k, n) in lay.keypoint_names().iter().enumerate() {
            want.push((format!("L{l}.k{k}"), n.to_string()));
        }
        for (j, s) in lay.sources().iter().enumerate() {
            want.push((format!("L{l}.s{j}"), source_triple(*s)));
        }
    }
    want
}

fn mismatches(got: &BTreeMap<String, String>, want: &[(String, String)]) -> Vec<String> {
    want.iter().filter(|(k, v)| got.get(k) != Some(v)).map(|(k, v)| format!("{k}: rust {v:?}, got {:?}", got.get(k))).collect()
}

#[test]
fn c_header_tracker_tables_and_mapping_match_forewarn_tracker() {
    let c = c_output("c_header_tracker", TRACKER_PROGRAM);
    let mut want = rust_tables();
    want.push(("SPINE_FRACTION".into(), format!("{}", tracker::SPINE_FRACTION)));
    want.push(("DEFAULT_MIN_CONFIDENCE".into(), format!("{}", TrackerSettings::default().min_confidence)));
    want.push(("MAX_KEYPOINTS".into(), tracker::MAX_KEYPOINTS.to_string()));
    want.push(("NUM_LAYOUTS".into(), tracker::LAYOUTS.len().to_string()));
    want.push(("INDEX".into(), "0 1 2 3 4 5".into()));
    let s = TrackerSettings::default();
    let mut mapped = 0;
    for (l, lay) in tracker::LAYOUTS.iter().enumerate() {
        for f in 0..=20 {
            let kp: Vec<Keypoint> = (0..lay.len() as i64)
                .map(|k| Keypoint::new([0, 1, 2].map(|a| kp_value(l as i64, f, k, a)), kp_value(l as i64, f, k, 3)))
                .collect();
            let m = tracker::map(*lay, &kp, &s).expect("finite keypoints map");
            let line = c.get(&format!("M{l}.{f}")).unwrap_or_else(|| panic!("no M{l}.{f} line"));
            let v: Vec<&str> = line.split(' ').collect();
            assert_eq!((v[0], v[1]), ("0", m.valid.to_string().as_str()), "{lay} frame {f}: C rc and valid mask");
            let mut i = 2;
            for j in 0..forewarn::skeleton::NUM_JOINTS {
                if m.valid & (1 << j) != 0 {
                    for a in 0..3 {
                        let cv: f64 = v[i].parse().expect("a number");
                        assert!(
                            (cv - m.joints[j][a]).abs() <= 1e-12,
                            "{lay} frame {f} joint {j}: C {cv}, rust {}",
                            m.joints[j][a]
                        );
                        i += 1;
                    }
                }
            }
            assert_eq!(i, v.len(), "{lay} frame {f}: C printed other joints");
            mapped += 1;
        }
        assert_eq!(c[&format!("E{l}.count")], "-1", "{lay}: a keypoint too few");
        assert_eq!(c[&format!("E{l}.nan")], "-2 4", "{lay}: a NaN confidence");
    }
    assert_eq!(mapped, 6 * 21);
    let bad = mismatches(&c, &want);
    assert!(bad.is_empty(), "C tracker tables differ:\n{}", bad.join("\n"));
    // Frame 20 observes everything: the C side maps every joint of every layout.
    for l in 0..tracker::LAYOUTS.len() {
        assert!(c[&format!("M{l}.20")].starts_with(&format!("0 {}", wire::ALL_JOINTS_VALID)));
    }
}

fn python(tag: &str, script: &str) -> BTreeMap<String, String> {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/python");
    let out = Command::new(&py)
        .arg("-c")
        .arg(script)
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| panic!("run {py} ({tag}; set PYTHON if it is not on PATH): {e}"));
    assert!(out.status.success(), "{tag}: python failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .filter_map(|l| l.split_once(' ').map(|(k, v)| (k.to_string(), v.to_string())))
        .collect()
}

#[test]
fn python_tracker_tables_match_forewarn_tracker() {
    let p = python(
        "forewarn_tracker.py",
        r#"
import forewarn_tracker as ft
print("SPINE_FRACTION", repr(ft.SPINE_FRACTION))
print("DEFAULT_MIN_CONFIDENCE", repr(ft.DEFAULT_MIN_CONFIDENCE))
print("MAX_KEYPOINTS", ft.MAX_KEYPOINTS)
print("JOINTS", " ".join(ft.JOINT_NAMES))
kinds = {"one": 0, "mid": 1, "spine": 2}
for l, lay in enumerate(ft.LAYOUTS):
    print(f"L{l}.cli {lay.cli_name}\nL{l}.name {lay.name}\nL{l}.n {len(lay)}")
    for k, n in enumerate(lay.keypoints):
        print(f"L{l}.k{k} {n}")
    for j, s in enumerate(lay.sources):
        ab = list(s[1:]) + [0] * (3 - len(s))
        print(f"L{l}.s{j} {kinds[s[0]]} {ab[0]} {ab[1]}")
"#,
    );
    let mut want = rust_tables();
    want.push(("SPINE_FRACTION".into(), format!("{:?}", tracker::SPINE_FRACTION)));
    want.push(("DEFAULT_MIN_CONFIDENCE".into(), format!("{:?}", TrackerSettings::default().min_confidence)));
    want.push(("MAX_KEYPOINTS".into(), tracker::MAX_KEYPOINTS.to_string()));
    want.push(("JOINTS".into(), forewarn::skeleton::JOINT_NAMES.join(" ")));
    let bad = mismatches(&p, &want);
    assert!(bad.is_empty(), "Python tracker tables differ:\n{}", bad.join("\n"));
    assert_eq!(p.len(), want.len(), "Python printed other entries");
}

#[test]
fn python_wire_structs_match_the_rust_wire_types() {
    let p = python(
        "forewarn_wire.py",
        r#"
import ctypes, forewarn_wire as w
for T in (w.PoseFrame, w.RobotState, w.HazardFlags):
    name = T.__name__
    print(f"{name}.size {ctypes.sizeof(T)}\n{name}.align {ctypes.alignment(T)}\n{name}.type_name {T.type_name()}")
    for f, _ in T._fields_:
        print(f"{name}.{f} {getattr(T, f).offset}")
print("REASONS", " ".join(w.REASON_NAMES))
print("CONSTS", w.NUM_JOINTS, w.MAX_ROBOT_JOINTS, w.MAX_PLAN_STEPS, w.ALL_JOINTS_VALID, w.NO_PERSON,
      w.ROBOT_STOPPED, w.ROBOT_REDUCED_SPEED, w.LEVEL_CLEAR, w.LEVEL_SLOW, w.LEVEL_STOP, w.HEARTBEAT)
"#,
    );
    let mut want: Vec<(String, String)> = Vec::new();
    let mut push = |k: &str, v: String| want.push((k.to_string(), v));
    macro_rules! fields {
        ($t:ident: $($f:ident),*) => {
            push(concat!(stringify!($t), ".size"), size_of::<$t>().to_string());
            push(concat!(stringify!($t), ".align"), align_of::<$t>().to_string());
            $(push(concat!(stringify!($t), ".", stringify!($f)), offset_of!($t, $f).to_string());)*
        };
    }
    fields!(PoseFrame: seq, stamp_ns, person, valid, joints);
    fields!(RobotState: seq, stamp_ns, plan_start_ns, plan_dt_ns, n_joints, n_plan, robot, status, q, qd, plan);
    fields!(HazardFlags: seq, pose_seq, pose_stamp_ns, publish_ns, compute_ns, robot_seq, person, level, reasons, joints,
        limbs, links, phase_index, model_index, min_separation_m, protective_distance_m, time_to_contact_s, speed_scale,
        match_cost, phase, _reserved);
    push("PoseFrame.type_name", wire::type_names::POSE_FRAME.to_string());
    push("RobotState.type_name", wire::type_names::ROBOT_STATE.to_string());
    push("HazardFlags.type_name", wire::type_names::HAZARD_FLAGS.to_string());
    push("REASONS", reason::NAMES.join(" "));
    push(
        "CONSTS",
        format!(
            "{} {} {} {} {} {} {} {} {} {} {}",
            forewarn::skeleton::NUM_JOINTS,
            wire::MAX_ROBOT_JOINTS,
            wire::MAX_PLAN_STEPS,
            wire::ALL_JOINTS_VALID,
            forewarn::pipeline::NO_PERSON,
            wire::robot_status::STOPPED,
            wire::robot_status::REDUCED_SPEED,
            wire::Level::Clear as u32,
            wire::Level::Slow as u32,
            wire::Level::Stop as u32,
            reason::HEARTBEAT
        ),
    );
    let bad = mismatches(&p, &want);
    assert!(bad.is_empty(), "Python wire structs differ:\n{}", bad.join("\n"));
    assert_eq!(p.len(), want.len(), "Python printed other entries (a field the Rust type lacks?)");
}
