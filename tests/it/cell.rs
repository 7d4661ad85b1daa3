//! The closed-loop cell (`forewarn cell`): small, fast versions of every set — the synthetic
//! task, HDM05 leave-one-out, the cross-task surprise, the sudden reach, walking and turning —
//! with the safety targets asserted; an unobstructed robot at full throughput; the report the
//! same bit for bit on a second run and on one thread; bad input as clear errors.
//!
//! Real clips are read from `../shared/data` (`FOREWARN_SHARED` overrides the folder).

use crate::common;

use std::path::Path;
use std::process::Command;

use forewarn::cell::report::CellReport;
use forewarn::cell::{Cell, CellSettings, ModelChoice, PipelineKind, Training};
use forewarn::eval::data::{self, Cycle};
use forewarn::robot::RobotModel;
use forewarn::synth::surprise::{OtherMotion, OtherSettings, SuddenReach};

fn robot() -> RobotModel {
    RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(forewarn::robot::DEFAULT_ROBOT_FILE)).expect("robot")
}

/// Small settings: one placement (on the hand-over point), two robot phases, a short sweep
/// guard for the fits.
fn small() -> CellSettings {
    CellSettings { reach_offsets_m: vec![[0.0, 0.0]], phases: vec![0.0, 0.5], max_sweeps: 100, ..CellSettings::default() }
}

fn synthetic_cycles(cycles: usize, seed: u64) -> Vec<Cycle> {
    let rec = forewarn::synth::generate(&forewarn::synth::SynthSettings { cycles, rate_hz: 30.0, seed, ..Default::default() })
        .expect("synth");
    data::cycles_from_recording(&rec, 30.0).expect("cycles")
}

fn other(motion: OtherMotion) -> Vec<Cycle> {
    let rec = forewarn::synth::surprise::other_motion(&OtherSettings { motion, rate_hz: 30.0, cycles: 1, ..Default::default() })
        .expect("motion");
    data::cycles_from_recording(&rec, 30.0).expect("cycles")
}

fn hdm05(clips: &[&str]) -> Vec<Cycle> {
    let root = common::data("hdm05-grab-deposit");
    let mut out = Vec::new();
    for c in clips {
        let rec = forewarn::recording::load(&root.join(c), &Default::default()).expect("load HDM05 clip");
        out.extend(data::cycles_from_recording(&rec, 30.0).expect("cycles"));
    }
    out
}

const GRAB_BK: [&str; 3] =
    ["train/3/HDM_bk_grabHighR_005_120.amc", "train/3/HDM_bk_grabHighR_006_120.amc", "train/3/HDM_bk_grabHighR_007_120.amc"];
const DEPOSIT_BK: [&str; 2] = ["train/1/HDM_bk_depositFloorR_007_120.amc", "train/1/HDM_bk_depositFloorR_008_120.amc"];

fn run(cycles: Vec<Cycle>, training: Training, s: CellSettings) -> CellReport {
    let cell = Cell::prepare(cycles, training, robot(), s, None).expect("prepare");
    cell.run(None, None).expect("run")
}

/// The project's targets: no contact while the robot moves for every pipeline but the `iso`
/// reference (it may touch: its 1.6 m/s does not cover a 2 m/s reach from beyond 0.5 m), and
/// the default's figures those of the pipeline it names.
fn assert_safe(set: &str, rep: &CellReport) {
    let p = |n: &str| rep.pipelines.get(n).unwrap_or_else(|| panic!("{set}: no pipeline {n}"));
    for n in rep.pipeline_order.iter().filter(|n| *n != "iso") {
        assert_eq!(p(n).contacts_moving, 0, "{set}: {n} touched the person while moving\n{}", rep.table());
    }
    assert!(p("predicted").contacts_moving <= p("iso").contacts_moving, "{set}");
    if let Some(d) = rep.pipelines.get("default") {
        let rule = d.rule.as_deref().expect("default names its rule");
        let mut named = p(rule).clone();
        named.rule = d.rule.clone();
        assert_eq!(d, &named, "{set}: default differs from {rule}");
    }
    for (n, s) in &rep.pipelines {
        for v in [s.throughput_ratio, s.stop_fraction, s.slow_fraction, s.min_separation_moving_m] {
            assert!(v.is_finite(), "{set}: {n} has a non-finite figure");
        }
        assert!(s.throughput_ratio >= 0.0 && s.throughput_ratio <= 1.0 + 1e-9, "{set}: {n} throughput {}", s.throughput_ratio);
        assert!(s.frames > 0 && s.scenarios > 0);
        assert!((0.0..=1.0).contains(&s.trusted_fraction) && s.surprise_fraction >= 0.0, "{set}: {n}");
        // only the predicted rule trusts a forecast
        if !matches!(n.as_str(), "predicted" | "predicted_anticipate" | "predicted_ssm" | "oracle") {
            assert_eq!((s.trusted_fraction, s.surprise_fraction), (0.0, 0.0), "{set}: {n}");
        }
    }
    if let Some(o) = rep.pipelines.get("oracle") {
        // the true future is where the person is: never a surprise, trusted once warm
        assert_eq!(o.surprise_fraction, 0.0, "{set}");
        assert!(o.trusted_fraction > 0.0, "{set}");
    }
    eprintln!("{set}:\n{}", rep.table());
}

#[test]
fn an_unobstructed_robot_runs_at_full_throughput() {
    // The person works 4 m behind the hand-over point: nothing ever comes near the robot.
    let s = CellSettings { reach_offsets_m: vec![[0.0, -4.0]], phases: vec![0.0], max_sweeps: 100, ..CellSettings::default() };
    let rep = run(hdm05(&GRAB_BK), Training::LeaveOneOut, s);
    for (n, p) in &rep.pipelines {
        assert!((p.throughput_ratio - 1.0).abs() < 1e-9, "{n}\n{}", rep.table());
        assert_eq!((p.stop_fraction, p.slow_fraction, p.stops, p.contacts_moving), (0.0, 0.0, 0, 0), "{n}");
        // It stands only in the plan's dwells at pick and place.
        assert!(
            p.moving_frames > p.frames / 2 && p.moving_frames < p.frames,
            "{n}: {} of {} frames moving",
            p.moving_frames,
            p.frames
        );
    }
}

#[test]
fn hdm05_leave_one_out_and_the_sudden_reach_keep_everyone_safe() {
    let rep = run(hdm05(&GRAB_BK), Training::LeaveOneOut, small());
    assert_eq!(rep.scenarios.len(), 6);
    assert_safe("HDM05 leave-one-out", &rep);
    // The placement on the hand-over point brings the person into the robot's way: it must
    // stop at times.
    assert!(rep.pipelines["iso"].stop_fraction > 0.0);
    let s = CellSettings { sudden_reach: Some(SuddenReach::default()), ..small() };
    let rep = run(hdm05(&GRAB_BK), Training::LeaveOneOut, s);
    assert!(rep.scenarios.iter().all(|s| s.onset_frame.is_some()));
    assert_safe("HDM05 sudden reach", &rep);
}

#[test]
fn a_task_no_model_was_fitted_on_keeps_everyone_safe() {
    // Grab clips train, deposit clips are replayed (one model: one task).
    let training = Training::Recordings { cycles: hdm05(&GRAB_BK), choice: ModelChoice::PerTask };
    let rep = run(hdm05(&DEPOSIT_BK), training, small());
    assert!(rep.training.contains("grabHighR"), "{}", rep.training);
    assert_safe("cross-task (grab → deposit)", &rep);
    // Both tasks trained, one model each, chosen at run time; and one model on all.
    let mut both = hdm05(&GRAB_BK);
    both.extend(hdm05(&DEPOSIT_BK[..1]));
    for choice in [ModelChoice::PerTask, ModelChoice::All] {
        let s = CellSettings { phases: vec![0.0], ..small() };
        let rep = run(hdm05(&DEPOSIT_BK[1..]), Training::Recordings { cycles: both.clone(), choice }, s);
        assert_safe(&format!("two tasks trained, {choice:?}"), &rep);
    }
}

#[test]
fn the_synthetic_task_and_walking_and_turning_keep_everyone_safe() {
    let s = CellSettings { phases: vec![0.0], ..small() };
    let rep = run(synthetic_cycles(3, 1), Training::LeaveOneOut, s.clone());
    assert_eq!(rep.scenarios.len(), 3);
    assert_safe("synthetic task", &rep);
    let train = synthetic_cycles(2, 7);
    for motion in [OtherMotion::Walking, OtherMotion::Turning] {
        let training = Training::Recordings { cycles: train.clone(), choice: ModelChoice::PerTask };
        let rep = run(other(motion), training, s.clone());
        assert_safe(motion.name(), &rep);
    }
}

#[test]
fn the_report_is_the_same_bit_for_bit_on_a_second_run_and_on_one_thread() {
    let s = CellSettings { sudden_reach: Some(SuddenReach::default()), seed: 42, ..small() };
    let a = run(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, s.clone());
    let b = run(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, s.clone());
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let c = pool.install(|| run(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, s.clone()));
    let ja = serde_json::to_string(&a).expect("json");
    assert_eq!(ja, serde_json::to_string(&b).expect("json"));
    assert_eq!(ja, serde_json::to_string(&c).expect("json"));
    // Another seed moves the sudden reach.
    let d = run(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, CellSettings { seed: 43, ..s });
    assert_ne!(
        a.scenarios.iter().map(|s| s.onset_frame).collect::<Vec<_>>(),
        d.scenarios.iter().map(|s| s.onset_frame).collect::<Vec<_>>()
    );
}

#[test]
fn traces_hold_one_row_per_frame_with_the_truth_recomputable() {
    let s = CellSettings { phases: vec![0.0], robot_file: Some(forewarn::robot::DEFAULT_ROBOT_FILE.into()), ..small() };
    let cell = Cell::prepare(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, robot(), s, None).expect("prepare");
    let dir = common::scratch("cell_traces");
    let rep = cell.run(None, Some(&dir)).expect("run");
    for sc in &cell.scenarios {
        for k in PipelineKind::ALL {
            let path = dir.join(forewarn::cell::report::trace_name(sc, k));
            let text = std::fs::read_to_string(&path).expect("trace written");
            // The header names the robot file, the robot and its base pose.
            let robot_line = text.lines().find(|l| l.starts_with("# robot file ")).expect("robot file line");
            for want in [
                forewarn::robot::DEFAULT_ROBOT_FILE,
                ": UR5e (UR e-Series published DH parameters",
                "base xyz [0.000000, 1.750000, 0.900000] m, rpy [0.000000, 0.000000, 0.000000] rad",
            ] {
                assert!(robot_line.contains(want), "{robot_line}");
            }
            assert!(text.lines().any(|l| l.starts_with("# layout handover: ")), "{}", path.display());
            let mut lines = text.lines().filter(|l| !l.starts_with('#'));
            let head: Vec<&str> = lines.next().expect("header").split(',').collect();
            assert_eq!(head[0], "frame");
            assert!(head.contains(&"r_hand_z") && head.contains(&"q5") && head.contains(&"contact_moving"));
            let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect();
            let sf = cell.scenario_frames(sc).expect("frames");
            assert_eq!(rows.len(), sf.frames.len());
            assert!(rows.iter().all(|r| r.len() == head.len()));
            let moving = rows[sf.clip_start.max(1)..].iter().filter(|r| r[head.len() - 2] == 1.0).count() as u64;
            assert_eq!(moving, rep.scenarios[sc.index].outcomes[k.name()].moving_frames, "{}", path.display());
        }
    }
}

/// Distance from `p` to the surface of the capsule `a`–`b` of radius `r` (written out here, apart
/// from the library's geometry).
fn point_capsule(p: &[f64; 3], a: &[f64; 3], b: &[f64; 3], r: f64) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - r
}

#[test]
fn the_coexist_layout_puts_the_reach_beside_the_swept_volume() {
    use forewarn::cell::Layout;
    use forewarn::robot::{Capsule, MAX_LINKS};
    use forewarn::skeleton::Joint;
    let s = CellSettings { layout: Layout::Coexist, phases: vec![0.0], max_sweeps: 100, ..CellSettings::default() };
    let cell = Cell::prepare(hdm05(&GRAB_BK[..2]), Training::LeaveOneOut, robot(), s, None).expect("prepare");
    assert_eq!(cell.placements.len(), 3);
    assert_eq!(cell.scenarios.len(), 2 * 3);
    // The plan's swept volume: every link capsule at every plan sample.
    let mut swept = Vec::new();
    for q in &cell.plan.q {
        let mut caps = [Capsule::default(); MAX_LINKS];
        cell.robot.capsules_into(q, &mut caps);
        swept.extend_from_slice(&caps[..cell.robot.n_links()]);
    }
    let place = cell.settings.plan.place;
    for (p, want) in cell.placements.iter().zip([0.3, 0.45, 0.6]) {
        let d = swept.iter().map(|c| point_capsule(&p.target_m, &c.a, &c.b, c.r)).fold(f64::INFINITY, f64::min);
        assert!((d - want).abs() < 1e-3, "target {:?}: {d} m from the swept volume, want {want}", p.target_m);
        // From the hand-over point toward the person (−y for the bundled robot), at its height.
        assert_eq!((p.target_m[0], p.target_m[2]), (place[0], place[2]));
        assert!(p.target_m[1] < place[1]);
    }
    let h = Joint::RHand as usize;
    for sc in &cell.scenarios {
        let sf = cell.scenario_frames(sc).expect("frames");
        let clip = &sf.frames[sf.clip_start..];
        let start = clip[0][h];
        let d = |p: &[f64; 3]| ((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2) + (p[2] - start[2]).powi(2)).sqrt();
        let far = clip.iter().map(|f| f[h]).max_by(|a, b| d(a).total_cmp(&d(b))).expect("frames");
        let t = cell.placements[sc.offset].target_m;
        assert!(
            (far[0] - t[0]).abs() < 1e-9 && (far[1] - t[1]).abs() < 1e-9,
            "scenario {}: hand at {far:?}, target {t:?}",
            sc.index
        );
    }
    let rep = cell.run(None, None).expect("run");
    assert_eq!(serde_json::to_value(rep.settings.layout).expect("json"), "coexist");
    assert_eq!(rep.settings.reach_targets_m, cell.placements.iter().map(|p| p.target_m).collect::<Vec<_>>());
    assert_safe("HDM05 coexist", &rep);
}

fn forewarn(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_forewarn")).args(args).output().expect("run forewarn");
    (out.status.success(), String::from_utf8_lossy(&out.stderr).to_string())
}

#[test]
fn bad_input_is_a_clear_error_not_a_panic() {
    let clip = common::data("hdm05-grab-deposit/train/3/HDM_bk_grabHighR_005_120.amc");
    let clip = clip.to_str().expect("utf-8");
    for (args, want) in [
        (vec!["cell", "/nonexistent/recording.amc"], "does not exist"),
        (vec!["cell", clip, "--phases", "1.5", "--quiet"], "phases"),
        (vec!["cell", clip, "--window", "1", "--horizon", "2", "--quiet"], "horizon"),
        (vec!["cell", clip, "--watchdog-ms", "0", "--quiet"], "watchdog"),
        (vec!["cell", clip, "--task", "juggling", "--quiet"], "juggling"),
        (vec!["cell", clip, "--quiet"], "no scenario"),
        (vec!["cell", clip, "--reach-speed=-2", "--sudden-reach", "--quiet"], "speed_mps"),
        (vec!["cell", clip, "--follower-brake-scale", "0.5", "--quiet"], "brake_scale"),
        (vec!["cell", clip, "--follower-brake-scale", "NaN", "--quiet"], "brake_scale"),
        (vec!["cell", clip, "--layout", "sideways", "--quiet"], "sideways"),
    ] {
        let (ok, err) = forewarn(&args);
        assert!(!ok, "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn every_pipeline_shares_every_setting_but_its_rule_and_default_is_the_run_configuration() {
    use clap::ValueEnum;
    use forewarn::hazard::HazardSettings;
    let base = CellSettings::default().hazard;
    // the rule: the human term (and whether it is the reachable set), the speed law, the
    // anticipation, the contact search, the zone
    let without_rule = |mut h: HazardSettings| {
        let d = HazardSettings::default();
        h.ssm.human_speed = d.ssm.human_speed;
        h.ssm.hand_launch_zone = d.ssm.hand_launch_zone;
        h.ssm.reachable = d.ssm.reachable;
        h.speed_law = d.speed_law;
        h.anticipate = d.anticipate;
        h.predicted_contact = d.predicted_contact;
        h
    };
    for k in PipelineKind::value_variants() {
        assert_eq!(without_rule(k.hazard(&base)), without_rule(base.clone()), "{}", k.name());
    }
    // `default` is what `forewarn run` builds with no config file, and names the pipeline it is
    let run = forewarn::config::RawConfig::default().validate().expect("the default configuration").hazard;
    assert_eq!(PipelineKind::Default.hazard(&base), run);
    let rule = PipelineKind::default_rule(&base).expect("default is one of the pipelines");
    assert_eq!(rule.hazard(&base), run);
    assert_eq!(rule, PipelineKind::IsoContinuous);
}
