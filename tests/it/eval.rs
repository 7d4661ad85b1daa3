//! `forewarn::eval`: statistics, baselines, coverage, hazard scoring, and a small end-to-end run.

use crate::common;

use forewarn::eval::data::{self, Cycle, Split};
use forewarn::eval::forecasters::{self, ConstantVelocity, PhaseReplay, ZeroVelocity};
use forewarn::eval::hazard_score::{self, HazardScore, RobotTrack, TruthCapsule};
use forewarn::eval::metrics::{self, Calibration, CoverageCount, Residuals};
use forewarn::eval::stats;
use forewarn::skeleton::{NUM_JOINTS, Pose};

fn standing_pose() -> Pose {
    [
        [0.0, -0.30, 1.00],
        [0.0, -0.30, 1.25],
        [0.0, -0.30, 1.50],
        [0.0, -0.30, 1.70],
        [-0.18, -0.30, 1.45],
        [-0.20, -0.25, 1.20],
        [-0.20, -0.05, 1.10],
        [0.18, -0.30, 1.45],
        [0.20, -0.25, 1.20],
        [0.20, -0.05, 1.10],
    ]
}

fn shifted(p: &Pose, d: [f64; 3]) -> Pose {
    let mut q = *p;
    for j in q.iter_mut() {
        for v in 0..3 {
            j[v] += d[v];
        }
    }
    q
}

#[test]
fn summary_statistics_match_hand_computed_values() {
    // R: summary(c(4, 1, 3, 2, 10)) → 1, 2, 3, 4, 4, 10
    let s = stats::summarize(&[4.0, 1.0, 3.0, 2.0, 10.0]);
    assert_eq!(s.n, 5);
    assert_eq!((s.min, s.q1, s.median, s.mean, s.q3, s.max), (1.0, 2.0, 3.0, 4.0, 4.0, 10.0));
    // even count, interpolated quartiles: quantile(1:4, .25) = 1.75, median 2.5, q3 3.25
    let s = stats::summarize(&[4.0, 2.0, 1.0, 3.0, f64::NAN]);
    assert_eq!(s.non_finite, 1);
    assert!((s.q1 - 1.75).abs() < 1e-12 && (s.median - 2.5).abs() < 1e-12 && (s.q3 - 3.25).abs() < 1e-12);
    assert_eq!(stats::summarize(&[]).n, 0);
    assert!(stats::summarize(&[]).median.is_nan());
}

#[test]
fn nominal_shares_are_the_chi3_and_normal_values() {
    // P(chi_3 ≤ z) for z = 1, 2, 3 and the 1-D two-sided normal shares
    let want3 = [0.198748, 0.738536, 0.970709];
    let want1 = [0.682689, 0.954500, 0.997300];
    for (i, z) in [1.0, 2.0, 3.0].iter().enumerate() {
        assert!((stats::chi3_cdf(*z) - want3[i]).abs() < 1e-5, "chi3 {z}: {}", stats::chi3_cdf(*z));
        assert!((stats::normal_two_sided(*z) - want1[i]).abs() < 1e-5);
    }
    assert!((stats::erf(3.0) - 0.9999779095030014).abs() < 1e-12);
}

#[test]
fn see_sums_joint_distances() {
    let p = standing_pose();
    // every joint moved by (0.03, 0.04, 0) → 0.05 m each, 10 joints
    let q = shifted(&p, [0.03, 0.04, 0.0]);
    assert!((forewarn::skeleton::see(&p, &q) - 0.5).abs() < 1e-12);
}

#[test]
fn zero_velocity_is_exact_on_a_static_pose_and_constant_velocity_on_linear_motion() {
    let p = standing_pose();
    let still: Vec<Pose> = vec![p; 40];
    let linear: Vec<Pose> = (0..40).map(|i| shifted(&p, [0.01 * i as f64, -0.005 * i as f64, 0.002 * i as f64])).collect();
    let k = 10;
    let mut zv = ZeroVelocity::new();
    let mut cv = ConstantVelocity::new(1);
    let sc = metrics::score_cycle(&mut zv, &still, 5, k, &[5, 10]);
    assert!(sc.see.iter().flatten().all(|e| *e < 1e-12));
    assert_eq!(sc.see[0].len(), 35, "frames t with t + 5 < 40");
    let sc = metrics::score_cycle(&mut cv, &linear, 5, k, &[5, 10]);
    // the first frame has only padded history (velocity 0): skip it
    assert!(sc.see[0].iter().skip(1).all(|e| *e < 1e-9), "{:?}", &sc.see[0][..3]);
    assert!(sc.see[1].iter().skip(1).all(|e| *e < 1e-9));
    // and zero velocity is wrong on the linear motion by exactly 10 · |v| · h
    let sc = metrics::score_cycle(&mut zv, &linear, 5, k, &[5]);
    let v = (0.01f64.powi(2) + 0.005f64.powi(2) + 0.002f64.powi(2)).sqrt();
    assert!(sc.see[0].iter().all(|e| (e - 10.0 * 5.0 * v).abs() < 1e-9));
    // damped velocity lies between the two on linear motion
    let mut dv = ConstantVelocity::damped(1, 0.2, 30.0);
    let sc = metrics::score_cycle(&mut dv, &linear, 5, k, &[5]);
    let e = sc.see[0][10];
    assert!(e > 1e-3 && e < 10.0 * 5.0 * v, "damped error {e}");
}

#[test]
fn phase_replay_follows_a_repeated_cycle() {
    // a cycle where the right hand swings forward and back; the reference is made of two copies,
    // the held-out cycle is the same motion: the replay must predict it almost exactly mid-cycle
    let base = standing_pose();
    let cyc: Vec<Pose> = (0..60)
        .map(|i| {
            let a = (i as f64 / 60.0 * std::f64::consts::TAU).sin() * 1.2;
            let mut p = base;
            // rotate the right forearm (0.25 m) about the elbow in the y–z plane
            let e = p[8];
            p[9] = [e[0], e[1] + 0.25 * a.sin(), e[2] - 0.25 * a.cos()];
            p
        })
        .collect();
    let r = forecasters::build_reference(&[&cyc, &cyc]).expect("reference");
    assert_eq!(r.angles.len(), 60);
    assert!(r.spread.iter().flatten().flatten().all(|s| s.abs() < 1e-12), "identical cycles: no spread");
    let mut rp = PhaseReplay::new(r, 15);
    let mut zv = ZeroVelocity::new();
    let sc = metrics::score_cycle(&mut rp, &cyc, 15, 10, &[10]);
    let sz = metrics::score_cycle(&mut zv, &cyc, 15, 10, &[10]);
    let mid_r = stats::summarize(&sc.see[0][20..45]).median;
    let mid_z = stats::summarize(&sz.see[0][20..45]).median;
    assert!(mid_r < 0.2 * mid_z, "replay {mid_r} vs hold {mid_z}");
}

#[test]
fn displacement_replay_does_not_jump_across_the_end_of_a_walking_cycle() {
    // one clip = one cycle that is not closed in position: the person walks 1.2 m in +y while
    // the right forearm swings. The reference (two copies) and the held-out clip are the same
    // motion. Replaying the reference's displacement must never wrap from the clip's end
    // position back to its start (a 1.2 m jump in one frame).
    use forewarn::eval::forecasters::ReplayMode;
    let base = standing_pose();
    let n = 60;
    let cyc: Vec<Pose> = (0..n)
        .map(|i| {
            let a = (i as f64 / n as f64 * std::f64::consts::TAU).sin() * 1.2;
            let mut p = shifted(&base, [0.0, 1.2 * i as f64 / (n - 1) as f64, 0.0]);
            let e = p[8];
            p[9] = [e[0], e[1] + 0.25 * a.sin(), e[2] - 0.25 * a.cos()];
            p
        })
        .collect();
    let r = forecasters::build_reference(&[&cyc, &cyc]).expect("reference");
    let k = 10;
    for mode in
        [ReplayMode::Displacement, ReplayMode::DisplacementVelocity { tau: 12.0 }, ReplayMode::Tempo { tau: 12.0, lag: 9 }]
    {
        let mut rp = PhaseReplay::with_mode(r.clone(), 15, mode);
        let sc = metrics::score_cycle(&mut rp, &cyc, 15, k, &[k]);
        // one frame ahead the person moves ≤ 3 cm: no residual anywhere may be larger than a step
        let worst1 = sc.residuals.dist[0].iter().cloned().fold(0.0, f64::max);
        assert!(worst1 < 0.1, "{mode:?}: 1-frame residual {worst1} m");
        // k frames ahead the forecast is never further off than the person walks in k frames
        // plus the forearm's swing
        let worst = sc.residuals.dist[k - 1].iter().cloned().fold(0.0, f64::max);
        assert!(worst < 0.7, "{mode:?}: {k}-frame residual {worst} m");
    }
}

#[test]
fn subsequence_dtw_finds_the_matching_segment() {
    let r: Vec<[f64; 30]> = (0..50).map(|i| [i as f64 * 0.1; 30]).collect();
    let w: Vec<[f64; 30]> = (20..30).map(|i| [i as f64 * 0.1; 30]).collect();
    let (end, cost) = forecasters::dtw_subsequence_end(&w, &r, &mut Vec::new(), &mut Vec::new());
    assert_eq!(end, 29);
    assert!(cost < 1e-12);
}

#[test]
fn coverage_counts_inside_the_z_sigma_balls() {
    let mut c = CoverageCount::default();
    for (d, s) in [(0.5, 1.0), (1.5, 1.0), (2.5, 1.0), (3.5, 1.0), (1.0, f64::NAN)] {
        c.add(d, s);
    }
    assert_eq!(c.total, 4);
    assert_eq!(c.inside, [1, 2, 3]);
    assert_eq!(c.shares(), [0.25, 0.5, 0.75]);
}

#[test]
fn calibration_widens_spreads_to_the_target_share() {
    // residuals d = 0.01 · i for i in 1..=1000 with spread 0.1: the 99.5 % quantile of d/σ is
    // ≈ 99.5, so the z = 3 scale is ≈ 33.2 and coverage after calibration ≈ 0.995
    let mut res = Residuals::new(1);
    for i in 1..=1000 {
        res.dist[0].push(0.01 * i as f64);
        res.sigma[0].push(0.1);
        res.joint[0].push((i % NUM_JOINTS) as u8);
    }
    let cal = Calibration::fit(&res, 3.0, 0.995);
    assert!((cal.scale[0] - 99.505 / 3.0).abs() < 0.01, "{}", cal.scale[0]);
    let cov = metrics::coverage(&res, Some(&cal));
    assert!((cov.shares()[2] - 0.995).abs() < 0.0015, "{:?}", cov.shares());
    // without model spreads the floor is the per-joint quantile
    let raw = metrics::coverage(&res, None);
    assert!((raw.shares()[2] - 0.03).abs() < 1e-12, "3σ = 0.3 m covers d ≤ 0.3: 30 of 1000");
}

#[test]
fn segment_distance_matches_brute_force_sampling() {
    let mut rng = forewarn::rng::Rng::new(12345);
    let mut rnd = || rng.uniform(-1.0, 1.0);
    for _ in 0..200 {
        let p1 = [rnd(), rnd(), rnd()];
        let q1 = [rnd(), rnd(), rnd()];
        let p2 = [rnd(), rnd(), rnd()];
        let q2 = if rnd() > 0.8 { p2 } else { [rnd(), rnd(), rnd()] };
        let d = hazard_score::truth_segment_distance(&p1, &q1, &p2, &q2);
        let mut best = f64::INFINITY;
        let n = 200;
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let a = [p1[0] + s * (q1[0] - p1[0]), p1[1] + s * (q1[1] - p1[1]), p1[2] + s * (q1[2] - p1[2])];
            for j in 0..=n {
                let t = j as f64 / n as f64;
                let b = [p2[0] + t * (q2[0] - p2[0]), p2[1] + t * (q2[1] - p2[1]), p2[2] + t * (q2[2] - p2[2])];
                best = best.min(forewarn::skeleton::dist3(&a, &b));
            }
        }
        assert!(d <= best + 1e-9, "over-estimate {d} > {best}");
        assert!(best - d < 0.02, "far below sampling {d} vs {best}");
    }
}

/// A bar robot sweeping along x at height 1.1 m, y = 0.2: x(t) = −1 + 0.5 t.
struct Bar;
impl RobotTrack for Bar {
    fn links_at(&self, t: f64, out: &mut Vec<TruthCapsule>) {
        out.clear();
        let x = -1.0 + 0.5 * t;
        out.push(TruthCapsule { a: [x, 0.2, 1.0], b: [x, 0.2, 1.2], r: 0.05 });
    }
}

#[test]
fn hazard_scoring_on_a_scripted_contact() {
    // the person stands still with the right hand reaching to y = 0.1 at x = 0.2: the bar
    // (x from −1 at 0.5 m/s) reaches the hand capsule at x ≈ 0.2 − 0.1 = 0.1, t ≈ 2.2 s
    let mut p = standing_pose();
    p[9] = [0.2, 0.1, 1.1];
    let dt = 0.1;
    let frames = vec![p; 40];
    let contact = hazard_score::contact_frames(&frames, &Bar, 0.0, dt);
    let first = contact.iter().position(|c| *c).expect("contact happens");
    assert!((20..=24).contains(&first), "first contact frame {first}");
    let truth = hazard_score::truth_within(&contact, 5);
    assert!(truth[first - 5] && !truth[first - 6]);
    // a flagger that warns 8 frames early: full recall, lead 0.8 s; precision < 1 (3 early frames)
    let flag: Vec<bool> = (0..40).map(|t| t + 8 >= first && contact[t..].iter().any(|c| *c)).collect();
    let mut s = HazardScore::default();
    s.add_cycle(&flag, &truth, &contact, dt);
    assert_eq!(s.events, 1);
    assert_eq!(s.events_warned, 1);
    assert!((s.lead_time_median_s() - 0.8).abs() < 1e-9);
    assert_eq!(s.recall(), 1.0);
    assert!(s.precision() < 1.0 && s.precision() > 0.5);
    // a flagger that never warns: recall 0, lead 0
    let mut n = HazardScore::default();
    n.add_cycle(&[false; 40], &truth, &contact, dt);
    assert_eq!(n.recall(), 0.0);
    assert_eq!(n.events_warned, 0);
    assert_eq!(n.lead_time_median_s(), 0.0);
}

#[test]
fn hdm05_names_groups_and_splits() {
    let n = data::parse_hdm05_name("train/3/HDM_bd_grabHighR_003_120.amc").expect("parse");
    assert_eq!((n.subject.as_str(), n.task.as_str(), n.number, n.rate_hz), ("bd", "grabHighR", 3, 120));
    assert!(data::parse_hdm05_name("walk_01.bvh").is_none());
    let mk = |p: &str, t: &str, name: &str| Cycle {
        person: p.into(),
        task: t.into(),
        name: name.into(),
        rate_hz: 30.0,
        frames: vec![standing_pose(); 3],
    };
    let cycles = vec![mk("bd", "a", "3"), mk("bk", "a", "1"), mk("bd", "a", "1"), mk("bd", "b", "2"), mk("bd", "a", "2")];
    let groups = data::group_cycles(&cycles);
    assert_eq!(groups.len(), 3);
    assert_eq!((groups[0].person.as_str(), groups[0].task.as_str()), ("bd", "a"));
    assert_eq!(groups[0].cycles, vec![2, 4, 0], "name order");
    let loo = data::folds(&groups[0], Split::LeaveOneOut);
    assert_eq!(loo.len(), 3);
    assert_eq!(loo[1].held_out, vec![4]);
    assert_eq!(loo[1].reference, vec![2, 0]);
    let fh = data::folds(&groups[0], Split::FirstHalf);
    assert_eq!(fh.len(), 1);
    assert_eq!(fh[0].reference, vec![2, 4]);
    assert_eq!(fh[0].held_out, vec![0]);
    assert!(data::folds(&groups[1], Split::LeaveOneOut).is_empty(), "one cycle: nothing to hold out");
}

#[test]
fn resampling_and_placement_keep_the_motion() {
    let p = standing_pose();
    let frames: Vec<Pose> = (0..121).map(|i| shifted(&p, [0.0, 0.0, 0.001 * i as f64])).collect();
    let r = data::resample(&frames, 120.0, 30.0);
    assert_eq!(r.len(), 31);
    assert!((r[10][0][2] - frames[40][0][2]).abs() < 1e-12);
    // a person facing −x (right shoulder towards +y) is turned to face +y, hip over (0, −0.3)
    let mut turned: Vec<Pose> = frames
        .iter()
        .map(|f| {
            let mut q = *f;
            for j in q.iter_mut() {
                let (x, y) = (j[0], j[1]);
                *j = [-y + 2.0, x + 1.0, j[2]];
            }
            q
        })
        .collect();
    data::place_in_cell(&mut turned);
    for (a, b) in turned.iter().zip(&frames) {
        for j in 0..NUM_JOINTS {
            assert!(forewarn::skeleton::dist3(&a[j], &b[j]) < 1e-9, "placement restores the pose");
        }
    }
}

#[test]
fn backtransform_error_is_zero_with_true_lengths_and_positive_with_median_lengths() {
    let p = standing_pose();
    let mut frames = vec![p; 5];
    frames[4][9][1] += 0.05; // the right forearm stretches in one frame
    let true_l = forewarn::skeleton::segment_lengths(&p);
    let med = forewarn::skeleton::median_lengths(&frames);
    let e = metrics::backtransform_see(&frames[..4], &true_l, true);
    assert!(e.iter().all(|x| *x < 1e-12));
    let e = metrics::backtransform_see(&frames, &med, true);
    assert!(e[4] > 0.01 && e[0] < 1e-12, "{e:?}");
}

#[test]
fn end_to_end_on_a_few_hdm05_clips() {
    use forewarn::eval::report::{self, RunOptions};
    use forewarn::eval::{EvalSettings, Method};
    let root = common::data("hdm05-grab-deposit");
    let clips = [
        "train/1/HDM_bd_depositFloorR_001_120.amc",
        "train/1/HDM_bd_depositFloorR_002_120.amc",
        "train/1/HDM_bd_depositFloorR_003_120.amc",
        "train/1/HDM_bk_depositFloorR_007_120.amc",
        "train/1/HDM_bk_depositFloorR_008_120.amc",
        "train/1/HDM_bk_depositFloorR_009_120.amc",
    ];
    let s = EvalSettings {
        methods: vec![
            Method::ZeroVelocity,
            Method::ConstantVelocity,
            Method::DampedVelocity,
            Method::PhaseReplayTempo,
            Method::Forewarn,
            Method::ForewarnSeed,
        ],
        max_sweeps: 100,
        ..EvalSettings::default()
    };
    let mut cycles = Vec::new();
    for c in clips {
        let rec = forewarn::recording::load(&root.join(c), &Default::default()).expect("load HDM05 clip");
        cycles.extend(data::cycles_from_recording(&rec, s.rate_hz).expect("cycles"));
    }
    assert_eq!(cycles.len(), 6);
    assert!(cycles.iter().all(|c| c.task == "depositFloorR"));
    let robot = forewarn::robot::RobotModel::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(forewarn::robot::DEFAULT_ROBOT_FILE),
    )
    .expect("robot");
    let o = RunOptions {
        primary: Method::Forewarn,
        sweep_rank: vec![],
        sweep_lambda: vec![],
        sweep_method: Method::ForewarnSeed,
        robot: Some(robot),
        progress: false,
    };
    let rep = report::evaluate(&cycles, &s, &o);
    assert_eq!((rep.groups, rep.held_out), (2, 6));
    let h05 = &rep.horizons["h0.5"];
    let h10 = &rep.horizons["h1.0"];
    assert!(h05.frames > 100 && h10.frames > 50, "{} {}", h05.frames, h10.frames);
    assert!(h05.see_q1_m <= h05.see_median_m && h05.see_median_m <= h05.see_q3_m);
    // every method scored on the same frames
    for per_h in rep.methods.values() {
        assert_eq!(per_h["h0.5"].frames, h05.frames);
    }
    // real reaching motion: the 1 s constant-velocity extrapolation overshoots, damping helps
    let b = &rep.baselines;
    assert!(b["damped_velocity"]["h1.0"].see_median_m < b["constant_velocity"]["h1.0"].see_median_m);
    // the phase-matched forecast knows the reach comes back: better than holding at 1 s, and
    // better than constant velocity at both horizons
    assert!(
        h10.see_median_m < b["zero_velocity"]["h1.0"].see_median_m,
        "{} vs {}",
        h10.see_median_m,
        b["zero_velocity"]["h1.0"].see_median_m
    );
    for key in ["h0.5", "h1.0"] {
        let (p, cv) = (rep.horizons[key].see_median_m, b["constant_velocity"][key].see_median_m);
        assert!(p < cv, "{key}: ensemble {p} vs constant velocity {cv}");
    }
    // the seed's method ran through the online predictor on every held-out cycle
    assert!(rep.methods["forewarn_seed"]["h0.5"].see_median_m.is_finite());
    // coverage with leave-one-person-out calibration is near its 99.5 % target at z = 3
    assert!(rep.coverage.z3 > 0.9 && rep.coverage.z3 <= 1.0, "z3 coverage {}", rep.coverage.z3);
    assert!(rep.coverage.z1 <= rep.coverage.z2 && rep.coverage.z2 <= rep.coverage.z3);
    // hazard: the reach is placed on the robot's path, so contacts happen and are scored
    let hz = rep.hazard.as_ref().expect("hazard section");
    let f = &hz.pipelines["forecast"];
    assert!(f.counts.events > 0 && f.counts.tp > 0);
    assert!(f.recall >= 0.9, "recall {}", f.recall);
    // back-transformation error is a few cm at most with median lengths
    assert!(rep.backtransform.iter().all(|r| r.anchored.median < 0.05 && r.anchored.median > 0.0));
    let json = serde_json::to_value(&rep).expect("json");
    for key in ["see_median_m", "see_q1_m", "see_q3_m"] {
        assert!(json["h0.5"][key].is_number() && json["h1.0"][key].is_number());
    }
    assert!(json["baselines"]["zero_velocity"]["h0.5"]["see_median_m"].is_number());
    assert!(json["h0.5"]["baselines"]["constant_velocity"]["see_median_m"].is_number());
    assert!(
        json["coverage"]["z3"].is_number() && json["hazard"]["recall"].is_number() && json["hazard"]["lead_time_s"].is_number()
    );

    // fast vs exact phase matching on the same held-out cycles: consistent counts, and the
    // fast matcher follows the exact one most of the time (on all 48 clips: 91 % within ±1)
    let a = forewarn::eval::agreement::phase_agreement(&cycles, &s);
    assert_eq!((a.cycles, a.folds_skipped), (6, 0), "{a:?}");
    assert!(a.frames > 200, "{a:?}");
    assert!(a.same_model <= a.within_one_model && a.within_one_model <= a.frames, "{a:?}");
    assert!((a.fraction_within_one - a.within_one_model as f64 / a.frames as f64).abs() < 1e-12);
    assert!(a.fraction_within_one > 0.6, "{a:?}");
}
