//! Hazard stage end to end (no IPC): scripted pick-and-place scenarios, random-scene property
//! tests against brute-force sampling, and dense-sampling checks of the swept and stopping
//! volumes.

use forewarn::collision::{dist_point_segment, dist_segment_segment};
use forewarn::forecast::Forecast;
use forewarn::hazard::{HazardEngine, HazardSettings};
use forewarn::plan::{PickPlaceSettings, Plan, pick_and_place};
use forewarn::robot::{Capsule, MAX_JOINTS, MAX_LINKS, RobotModel};
use forewarn::skeleton::{BONES, NUM_JOINTS, Pose, Vec3};
use forewarn::ssm::SsmSettings;
use forewarn::wire::{HazardFlags, Level, RobotState, reason};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

use crate::common::scene::{DT, HANDOVER, HANDOVER_STAND_Y, STEPS, Script, TEMPLATE, lerp, ur5e};

fn truth_min_distance(model: &RobotModel, plan: &Plan, plan_t: f64, pose: &Pose) -> f64 {
    let mut q = [0.0; MAX_JOINTS];
    plan.config_at(plan_t, &mut q);
    let mut caps = [Capsule::default(); MAX_LINKS];
    model.capsules_into(&q, &mut caps);
    let mut best = f64::INFINITY;
    for c in caps.iter().take(model.n_links()) {
        for (p, ch) in BONES {
            // physical limbs: 4 cm radius around the bone
            best = best.min(dist_segment_segment(&pose[p], &pose[ch], &c.a, &c.b) - c.r - 0.04);
        }
    }
    best
}

struct Run {
    t: Vec<f64>,
    level: Vec<Level>,
    reasons: Vec<u32>,
    truth_d: Vec<f64>,
    ttc: Vec<f32>,
}

fn run_scenario(script: Script, settings: HazardSettings, duration: f64) -> Run {
    let model = ur5e();
    let plan = pick_and_place(&model, &PickPlaceSettings::default()).expect("plan");
    // Start the plan so that the robot arrives at the place point 1.3 s after the hand starts
    // to reach in.
    let t_place = plan.keyframes.iter().find(|k| k.0 == "place").expect("place").2;
    let offset = t_place - (script.t_reach + 1.3);
    let mut engine = HazardEngine::new(model.clone(), settings).expect("engine");
    let mut f = Forecast::with_capacity(STEPS);
    let mut st = RobotState::default();
    let mut out = HazardFlags::default();
    let mut run = Run { t: vec![], level: vec![], reasons: vec![], truth_d: vec![], ttc: vec![] };
    let t0_ns: u64 = 1_000_000_000;
    let frames = (duration / DT) as usize;
    for i in 0..frames {
        let t = i as f64 * DT;
        let stamp = t0_ns + (t * 1e9) as u64;
        script.forecast(t, stamp, &mut f);
        plan.fill_state(t + offset, stamp, i as u64 + 1, 128, &mut st);
        engine.evaluate(&f, Some(&st), stamp + 2_000_000, &mut out);
        run.t.push(t);
        run.level.push(out.level());
        run.reasons.push(out.reasons);
        run.truth_d.push(truth_min_distance(&model, &plan, t + offset, &f.current));
        run.ttc.push(out.time_to_contact_s);
    }
    run
}

/// The rule these tests are about: the ramp with the predicted-contact search (the sidecar's
/// default before the continuous law).
fn contact_rule() -> HazardSettings {
    HazardSettings { speed_law: forewarn::speed_law::SpeedLaw::Ramp, predicted_contact: true, ..HazardSettings::default() }
}

fn summary(run: &Run) -> String {
    let mut s = String::new();
    let mut last = None;
    for i in 0..run.t.len() {
        if last != Some(run.level[i]) {
            s += &format!(
                "t={:.2} {} reasons={:#x} truth_d={:.3} ttc={:.2}\n",
                run.t[i],
                run.level[i].name(),
                run.reasons[i],
                run.truth_d[i],
                run.ttc[i]
            );
            last = Some(run.level[i]);
        }
    }
    s
}

/// Checks the required order: CLEAR at the start, SLOW before the first STOP, the first STOP
/// at least `lead_s` before the true contact, CLEAR at the end.
fn assert_slow_stop_clear(run: &Run, lead_s: f64) {
    let s = summary(run);
    assert_eq!(run.level[0], Level::Clear, "{s}");
    let contact = run.truth_d.iter().position(|d| *d <= 0.0).expect("the scripted hand touches the robot's path");
    let first_stop = run.level.iter().position(|l| *l == Level::Stop).expect("a STOP");
    let first_slow = run.level.iter().position(|l| *l == Level::Slow).expect("a SLOW");
    assert!(first_slow < first_stop, "SLOW first:\n{s}");
    assert!(
        run.t[first_stop] <= run.t[contact] - lead_s,
        "STOP at {:.3} s, contact at {:.3} s, needs {lead_s} s lead:\n{s}",
        run.t[first_stop],
        run.t[contact]
    );
    // STOP all through the contact.
    for i in contact..run.t.len() {
        if run.truth_d[i] <= 0.0 {
            assert_eq!(run.level[i], Level::Stop, "at {:.3} s during contact:\n{s}", run.t[i]);
        }
    }
    assert_eq!(*run.level.last().unwrap(), Level::Clear, "CLEAR after leaving:\n{s}");
}

#[test]
fn pick_and_place_person_reaching_in_gets_slow_then_stop_then_clear() {
    let script = Script {
        far_y: -2.2,
        stand_y: HANDOVER_STAND_Y,
        t_arrive: 0.5,
        t_reach: 3.0,
        t_back: 5.5,
        t_leave: 6.5,
        reach: HANDOVER,
    };
    let run = run_scenario(script, contact_rule(), 10.0);
    println!("{}", summary(&run));
    assert_slow_stop_clear(&run, 0.4);
}

#[test]
fn predicted_contact_alone_gives_slow_before_stop() {
    // Separation monitoring reduced to its constant terms, so that the predicted contact of the
    // reaching hand is what raises the level.
    // (T_s held at the lowest row's 0.3 s, the lead asserted below: this robot crawls, where the
    // table's curve stops it sooner)
    let settings = HazardSettings {
        ssm: SsmSettings {
            human_speed_mps: 0.0,
            human_speed_near_mps: 0.0,
            stopping_time_s: Some(0.3),
            ..SsmSettings::default()
        },
        slow_margin_m: 0.0,
        ..contact_rule()
    };
    let script = Script {
        far_y: -2.2,
        stand_y: HANDOVER_STAND_Y - 0.45,
        t_arrive: 0.0,
        t_reach: 3.0,
        t_back: 5.5,
        t_leave: 6.5,
        reach: HANDOVER,
    };
    let run = run_scenario(script, settings, 10.0);
    println!("{}", summary(&run));
    assert_slow_stop_clear(&run, 0.4);
    let first_slow = run.level.iter().position(|l| *l == Level::Slow).unwrap();
    assert!(run.reasons[first_slow] & reason::PREDICTED_CONTACT != 0, "{}", summary(&run));
}

// ---------------------------------------------------------------------------------------------
// Random scenes against brute-force sampling.

/// Settings where only the predicted-contact geometry decides (no SSM distances, no margins),
/// so that the property checks the swept volumes and shapes themselves.
fn geometry_only() -> HazardSettings {
    HazardSettings {
        ssm: SsmSettings {
            reaction_time_s: 0.0,
            stopping_time_s: Some(0.0),
            stopping_distance_m: Some(0.0),
            human_speed_mps: 0.0,
            human_speed_near_mps: 0.0,
            intrusion_distance_m: 0.0,
            human_uncertainty_m: 0.0,
            robot_uncertainty_m: 0.0,
            ..SsmSettings::default()
        },
        slow_margin_m: 0.0,
        use_stopping_volume: false,
        ..contact_rule()
    }
}

#[derive(Debug, Clone)]
struct Scene {
    q0: [f64; 6],
    qvel: [f64; 6],
    qacc: [f64; 6],
    hip: Vec3,
    vel: Vec3,
    sigma0: f64,
    sigma_rate: f64,
    robot_lead_ms: u64,
}

fn scene_strategy() -> impl Strategy<Value = Scene> {
    let a6 = |r: f64| prop::array::uniform6(-r..r);
    // Hips from 1.05 m in front of the robot's base to 0.35 m behind it, wherever the robot
    // file puts the base, so that about half the scenes overlap.
    let base_y = ur5e().base.t.y;
    (
        a6(3.0),
        a6(1.2),
        a6(2.0),
        (-0.6..0.6f64, -0.2..1.2f64, 0.3..1.2f64),
        (-1.5..1.5f64, -1.5..1.5f64, -0.5..0.5f64),
        0.0..0.03f64,
        0.0..0.1f64,
        0u64..20,
    )
        .prop_map(move |(q0, qvel, qacc, hip, vel, sigma0, sigma_rate, robot_lead_ms)| Scene {
            q0,
            qvel,
            qacc,
            hip: [hip.0, hip.1 + base_y - 0.85, hip.2 - 0.5],
            vel: [vel.0, vel.1, vel.2],
            sigma0,
            sigma_rate,
            robot_lead_ms,
        })
}

const PLAN_DT: f64 = 0.01;

fn scene_robot_q(s: &Scene, t: f64) -> [f64; MAX_JOINTS] {
    let mut q = [0.0; MAX_JOINTS];
    for j in 0..6 {
        q[j] = s.q0[j] + s.qvel[j] * t + 0.5 * s.qacc[j] * t * t;
    }
    q
}

fn scene_pose(s: &Scene, t: f64) -> Pose {
    let mut p = [[0.0; 3]; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        for k in 0..3 {
            // arms swing a little so that bones change direction
            let swing = if j >= 5 { 0.15 * (3.0 * t + j as f64).sin() } else { 0.0 };
            p[j][k] = s.hip[k] + TEMPLATE[j][k] + s.vel[k] * t + if k == 1 { swing } else { 0.0 };
        }
    }
    p
}

/// Builds the robot state (robot stamped `robot_lead_ms` before the pose) and the forecast.
fn scene_inputs(s: &Scene, stamp_ns: u64) -> (RobotState, Forecast) {
    let mut st = RobotState::default();
    let lead = s.robot_lead_ms as f64 * 1e-3;
    st.seq = 1;
    st.stamp_ns = stamp_ns - s.robot_lead_ms * 1_000_000;
    st.plan_start_ns = st.stamp_ns;
    st.plan_dt_ns = (PLAN_DT * 1e9) as u64;
    st.n_joints = 6;
    st.n_plan = 128;
    let q = scene_robot_q(s, -lead);
    for j in 0..6 {
        st.q[j] = q[j] as f32;
        st.qd[j] = (s.qvel[j] + s.qacc[j] * (-lead)) as f32;
    }
    for i in 0..128 {
        let q = scene_robot_q(s, -lead + i as f64 * PLAN_DT);
        for j in 0..6 {
            st.plan[i][j] = q[j] as f32;
        }
    }
    let mut f = Forecast::with_capacity(STEPS);
    f.pose_seq = 1;
    f.pose_stamp_ns = stamp_ns;
    f.dt_s = DT;
    f.steps = STEPS;
    f.current = scene_pose(s, 0.0);
    f.current_sigma = [s.sigma0; NUM_JOINTS];
    for k in 0..STEPS {
        let t = (k + 1) as f64 * DT;
        f.positions[k] = scene_pose(s, t);
        f.sigma[k] = [s.sigma0 + s.sigma_rate * t; NUM_JOINTS];
    }
    (st, f)
}

/// Robot configuration at time t (s after the pose stamp) as the engine must assume it: the
/// plan's f32 waypoints, joint-linear between them.
fn state_q_at(st: &RobotState, lead: f64, t: f64) -> [f64; MAX_JOINTS] {
    let x = ((t + lead) / PLAN_DT).max(0.0);
    let i = (x.floor() as usize).min(126);
    let u = (x - i as f64).min(1.0);
    let mut q = [0.0; MAX_JOINTS];
    for j in 0..6 {
        q[j] = st.plan[i][j] as f64 + u * (st.plan[i + 1][j] as f64 - st.plan[i][j] as f64);
    }
    q
}

/// Brute force: sample times densely; human pose and radii linear between forecast samples;
/// robot from the plan; sample 30 points along every limb cone against every link capsule.
fn brute_force_overlap(model: &RobotModel, st: &RobotState, f: &Forecast, lead: f64, shapes: &ShapeSettingsLike) -> bool {
    let n_t = 600;
    let horizon = f.steps as f64 * f.dt_s;
    let mut caps = [Capsule::default(); MAX_LINKS];
    for it in 0..=n_t {
        let t = horizon * it as f64 / n_t as f64;
        let x = t / f.dt_s;
        let k = (x.floor() as usize).min(f.steps - 1);
        let u = x - k as f64;
        let (pa, sa) = if k == 0 { (&f.current, &f.current_sigma) } else { (&f.positions[k - 1], &f.sigma[k - 1]) };
        let (pb, sb) = (&f.positions[k], &f.sigma[k]);
        let q = state_q_at(st, lead, t);
        model.capsules_into(&q, &mut caps);
        for (p, c) in BONES {
            let a = lerp(&pa[p], &pb[p], u);
            let b = lerp(&pa[c], &pb[c], u);
            let ra = shapes.z * (sa[p] + u * (sb[p] - sa[p])) + shapes.margin[p];
            let rb = shapes.z * (sa[c] + u * (sb[c] - sa[c])) + shapes.margin[c];
            for w in 0..=30 {
                let v = w as f64 / 30.0;
                let cpt = lerp(&a, &b, v);
                let r = ra + v * (rb - ra);
                for cap in caps.iter().take(model.n_links()) {
                    if dist_point_segment(&cpt, &cap.a, &cap.b) <= r + cap.r {
                        return true;
                    }
                }
            }
        }
    }
    false
}

struct ShapeSettingsLike {
    z: f64,
    margin: [f64; NUM_JOINTS],
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The decision is never CLEAR when brute-force sampling finds an overlap in the horizon.
    #[test]
    fn never_clear_when_sampling_finds_overlap(s in scene_strategy()) {
        let model = ur5e();
        let settings = geometry_only();
        let like = ShapeSettingsLike { z: settings.shapes.z, margin: settings.shapes.body_margin_m };
        let mut engine = HazardEngine::new(model.clone(), settings).unwrap();
        let stamp = 10_000_000_000u64;
        let (st, f) = scene_inputs(&s, stamp);
        // Joint limits of the UR5e are ±2π; the scenes stay inside them.
        let mut out = HazardFlags::default();
        engine.evaluate(&f, Some(&st), stamp, &mut out);
        prop_assert_eq!(out.reasons & (reason::ROBOT_STATE_INVALID | reason::GEOMETRY_FAILURE), 0);
        // The reported separation is the exact minimum over all links (the link-level branch
        // and bound may skip links, never the minimum).
        let mut caps = [Capsule::default(); MAX_LINKS];
        caps[..model.n_links()].copy_from_slice(engine.robot_capsules_now());
        let mut d = [0.0; MAX_LINKS];
        let mut limb = [0usize; MAX_LINKS];
        forewarn::collision::min_distance_per_link(&engine.human_shapes()[0], &caps, model.n_links(), engine.settings().taper_tol_m, &mut d, &mut limb);
        let dmin = d.iter().take(model.n_links()).cloned().fold(f64::INFINITY, f64::min);
        prop_assert!((out.min_separation_m as f64 - dmin).abs() <= 1e-5 * (1.0 + dmin.abs()), "{} vs {}", out.min_separation_m, dmin);
        // A link the branch and bound skipped reports its box gap, which is ≤ the true distance;
        // the refined cone distance is a lower bound within `taper_tol_m` of the true distance,
        // so the gap may exceed it by up to that much, never more.
        let tol = engine.settings().taper_tol_m;
        for (l, dl) in engine.separation_per_link().iter().enumerate() {
            prop_assert!(*dl <= d[l] + tol + 1e-9, "link {} reported {} above exact {} + taper tolerance {}", l, dl, d[l], tol);
        }
        let lead = s.robot_lead_ms as f64 * 1e-3;
        if brute_force_overlap(&model, &st, &f, lead, &like) {
            prop_assert_ne!(out.level(), Level::Clear, "overlap sampled but CLEAR: {:?}", out);
            prop_assert!(out.reasons & reason::PREDICTED_CONTACT != 0);
        }
    }
}

/// The property above has teeth: among random scenes both outcomes occur, and scenes without a
/// sampled overlap are mostly CLEAR (the volumes are not so fat that everything stops).
#[test]
fn random_scenes_have_both_outcomes_and_few_needless_stops() {
    let model = ur5e();
    let settings = geometry_only();
    let like = ShapeSettingsLike { z: settings.shapes.z, margin: settings.shapes.body_margin_m };
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strat = scene_strategy();
    let (mut overlap, mut free, mut free_flagged) = (0, 0, 0);
    for _ in 0..120 {
        let s = strat.new_tree(&mut runner).unwrap().current();
        let mut engine = HazardEngine::new(model.clone(), settings.clone()).unwrap();
        let stamp = 10_000_000_000u64;
        let (st, f) = scene_inputs(&s, stamp);
        let mut out = HazardFlags::default();
        engine.evaluate(&f, Some(&st), stamp, &mut out);
        let lead = s.robot_lead_ms as f64 * 1e-3;
        if brute_force_overlap(&model, &st, &f, lead, &like) {
            overlap += 1;
            assert_ne!(out.level(), Level::Clear);
        } else {
            free += 1;
            if out.level() != Level::Clear {
                free_flagged += 1;
            }
        }
    }
    println!("overlap {overlap}, free {free}, free but flagged {free_flagged}");
    assert!(overlap >= 10 && free >= 10, "overlap {overlap}, free {free}");
    // Measured: 9 of 68, nearly all within 3 cm of touching at the current instant.
    assert!(free_flagged * 4 < free, "needless flags {free_flagged} of {free}");
}

// ---------------------------------------------------------------------------------------------
// Swept and stopping volumes by dense sampling of intermediate configurations.

fn link_inside(cap: &Capsule, vol: &Capsule) -> f64 {
    // worst excess of the link capsule beyond the volume, sampled along the link's segment
    let mut worst = f64::NEG_INFINITY;
    for w in 0..=40 {
        let p = lerp(&cap.a, &cap.b, w as f64 / 40.0);
        worst = worst.max(dist_point_segment(&p, &vol.a, &vol.b) + cap.r - vol.r);
    }
    worst
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Every sampled intermediate configuration of every slot's interval lies inside that
    /// slot's robot volume, and every configuration a stop can reach lies inside the stopping
    /// volume.
    #[test]
    fn swept_and_stopping_volumes_contain_every_sampled_configuration(s in scene_strategy()) {
        let model = ur5e();
        let mut engine = HazardEngine::new(model.clone(), geometry_only()).unwrap();
        let stamp = 10_000_000_000u64;
        let (st, mut f) = scene_inputs(&s, stamp);
        // Put the person far away: only the volumes matter here, every slot gets one.
        for k in 0..STEPS { for j in 0..NUM_JOINTS { f.positions[k][j][0] += 50.0; } }
        for j in 0..NUM_JOINTS { f.current[j][0] += 50.0; }
        let mut out = HazardFlags::default();
        engine.evaluate(&f, Some(&st), stamp, &mut out);
        prop_assert_eq!(engine.slot_robot_volumes().len(), 0, "far person: whole-horizon broad phase");
        let vols = engine.fill_all_slot_volumes(&f, stamp).to_vec();
        prop_assert_eq!(vols.len(), STEPS + 1);
        let lead = s.robot_lead_ms as f64 * 1e-3;
        let mut caps = [Capsule::default(); MAX_LINKS];
        for (k, vol) in vols.iter().enumerate() {
            let tk = k as f64 * DT;
            let (ta, tb) = if k == 0 { (0.0, 0.5 * DT) } else { (tk - 0.5 * DT, (tk + 0.5 * DT).min(STEPS as f64 * DT)) };
            for i in 0..=20 {
                let t = ta + (tb - ta) * i as f64 / 20.0;
                let q = state_q_at(&st, lead, t);
                model.capsules_into(&q, &mut caps);
                for l in 0..model.n_links() {
                    let e = link_inside(&caps[l], &vol[l]);
                    prop_assert!(e <= 1e-9, "slot {} link {} t {:.4}: {:.2e} m outside", k, l, t, e);
                }
            }
        }
        // Stopping: reaction at the current speed, then a constant-deceleration stop, in the
        // direction of motion and against it.
        let stop = engine.stopping_volume().to_vec();
        let t_r = geometry_only().ssm.reaction_time_s;
        let hs = contact_rule();
        let mut engine2 = HazardEngine::new(model.clone(), hs.clone()).unwrap();
        engine2.evaluate(&f, Some(&st), stamp, &mut out);
        let stop2 = engine2.stopping_volume().to_vec();
        let mut theta = [0.0; MAX_JOINTS];
        let qd: Vec<f64> = (0..6).map(|j| st.qd[j] as f64).collect();
        let t_s = model.stopping_at(model.speed_fraction(&qd), &mut theta);
        for (vol, t_r) in [(stop, t_r), (stop2, hs.ssm.reaction_time_s)] {
            for sign in [1.0, -1.0] {
                for i in 0..=20 {
                    let tau = (t_r + t_s) * i as f64 / 20.0;
                    let mut q = [0.0; MAX_JOINTS];
                    for j in 0..6 {
                        let v = qd[j];
                        let travel = if tau <= t_r { v * tau } else {
                            let u = ((tau - t_r) / t_s.max(1e-9)).min(1.0);
                            v * t_r + v * t_s * (u - 0.5 * u * u)
                        };
                        q[j] = st.q[j] as f64 + sign * travel;
                    }
                    model.capsules_into(&q, &mut caps);
                    for l in 0..model.n_links() {
                        let e = link_inside(&caps[l], &vol[l]);
                        prop_assert!(e <= 1e-9, "stop link {} tau {:.3}: {:.2e} m outside", l, tau, e);
                    }
                }
            }
        }
    }
}

/// The slots' shapes are built only as far as the search for the first contact goes, yet a
/// non-finite step anywhere in the horizon is still reported, whether or not an earlier slot
/// touches.
#[test]
fn a_bad_late_step_is_reported_even_when_an_early_slot_touches() {
    let model = ur5e();
    let base = model.base.t;
    let still = |hip_y: f64| Scene {
        q0: [0.0, -1.2, 1.0, 0.0, 0.0, 0.0],
        qvel: [0.0; 6],
        qacc: [0.0; 6],
        hip: [base.x, hip_y, 0.4],
        vel: [0.0; 3],
        sigma0: 0.01,
        sigma_rate: 0.0,
        robot_lead_ms: 0,
    };
    let stamp = 10_000_000_000u64;
    for (name, hip_y, touching) in [("at the base", base.y, true), ("far away", base.y - 4.0, false)] {
        let (st, mut f) = scene_inputs(&still(hip_y), stamp);
        let mut engine = HazardEngine::new(model.clone(), contact_rule()).unwrap();
        let mut out = HazardFlags::default();
        engine.evaluate(&f, Some(&st), stamp, &mut out);
        assert_eq!(out.reasons & reason::GEOMETRY_FAILURE, 0, "{name}: {out:?}");
        assert_eq!(out.reasons & reason::PREDICTED_CONTACT != 0, touching, "{name}: {out:?}");
        if touching {
            assert_eq!(out.level(), Level::Stop, "{name}");
            assert!(engine.human_shapes().len() < STEPS + 1, "{name}: the search stopped at the first contact");
        } else {
            assert_eq!(out.level(), Level::Clear, "{name}: {out:?}");
        }
        f.positions[STEPS - 1][4][2] = f64::NAN;
        let mut engine = HazardEngine::new(model.clone(), contact_rule()).unwrap();
        engine.evaluate(&f, Some(&st), stamp, &mut out);
        assert_ne!(out.reasons & reason::GEOMETRY_FAILURE, 0, "{name}: {out:?}");
        assert_eq!(out.level(), Level::Stop, "{name}: {out:?}");
    }
}

#[test]
fn evaluate_writes_the_decision_and_leaves_the_identity_to_the_pipeline() {
    let model = ur5e();
    let plan = pick_and_place(&model, &PickPlaceSettings::default()).unwrap();
    let mut engine = HazardEngine::new(model, contact_rule()).unwrap();
    let script = Script {
        far_y: -2.2,
        stand_y: HANDOVER_STAND_Y,
        t_arrive: 0.0,
        t_reach: 1.0,
        t_back: 2.0,
        t_leave: 3.0,
        reach: HANDOVER,
    };
    let sentinel = HazardFlags {
        seq: 11,
        pose_seq: 12,
        pose_stamp_ns: 13,
        publish_ns: 14,
        compute_ns: 15,
        robot_seq: 16,
        person: 17,
        phase_index: 18,
        model_index: 19,
        match_cost: 2.5,
        phase: 0.25,
        ..HazardFlags::default()
    };
    let mut f = Forecast::with_capacity(STEPS);
    let mut st = RobotState::default();
    let mut levels = [0u32; 3];
    for i in 0..240 {
        let t = i as f64 * DT;
        let stamp = 1_000_000_000 + (t * 1e9) as u64;
        script.forecast(t, stamp, &mut f);
        (f.person, f.phase_index, f.model_index, f.phase, f.match_cost) = (3, 40, 20, 0.5, 0.1);
        plan.fill_state(t, stamp, i + 1, 128, &mut st);
        let mut out = sentinel;
        engine.evaluate(&f, Some(&st), stamp + 1_000_000, &mut out);
        let id = |h: &HazardFlags| {
            (h.seq, h.pose_seq, h.pose_stamp_ns, h.publish_ns, h.compute_ns, h.robot_seq, h.person, h.phase_index, h.model_index)
        };
        assert_eq!(id(&out), id(&sentinel), "frame {i}");
        assert_eq!((out.match_cost, out.phase), (sentinel.match_cost, sentinel.phase), "frame {i}");
        assert!(out.min_separation_m.is_finite(), "frame {i}: the decision is written");
        levels[out.level as usize] += 1;
    }
    assert!(levels[Level::Clear as usize] > 0 && levels[Level::Stop as usize] > 0, "{levels:?}");
}
