//! Proof that the per-frame path allocates nothing, under a counting global allocator:
//! * `Predictor::step` over more than 10,000 frames per predictor configuration — a generated
//!   recording of the task with every bad-input case the predictor handles mixed in;
//! * `HazardEngine::evaluate` on the scripted hand-over scene, through all three levels;
//! * the whole `Pipeline::step` (predict + hazard + flags) with heartbeats and the
//!   `Prediction` payload, on the same bad-input stream with the robot state missing at times;
//! * `tracker::map` (a body tracker's keypoints → the ten joints) for every layout, with
//!   dropped keypoints, a wrong count and NaN mixed in;
//! * the run loop's observers with `--events` and `--metrics` on (level changes queued for
//!   the writer thread, the metrics' atomics) on the pipeline's flags and heartbeats.
//!
//! Zero allocations (and deallocations) are asserted after a warm-up.
//!
//! Its own test binary because it installs the counting `#[global_allocator]`
//! ([`forewarn::alloc_count`], the one the `forewarn` binary installs); every allocation test
//! of the project lives here. The tests read the per-thread counts (only the test's own
//! thread) so the harness's other threads cannot disturb them.

mod common;
#[allow(dead_code)]
mod testkit;

use common::scene::{DT, HANDOVER, HANDOVER_STAND_Y, STEPS, Script, ur5e};
use forewarn::alloc_count::{self, CountingAlloc};
use forewarn::forecast::Forecast;
use forewarn::hazard::{HazardEngine, HazardSettings};
use forewarn::pipeline::{PipelineBuilder, PipelineSettings};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::predict::{Anchor, BackTransform, PhaseMode, Predictor, PredictorMethod, PredictorSettings};
use forewarn::skeleton::{NUM_JOINTS, Pose};
use forewarn::wire::{HazardFlags, Level, Prediction, RobotState};
use forewarn::wire::{PoseFrame, reason};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

const RATE: f64 = 30.0;

fn to_frame(p: &Pose, seq: u64, stamp_ns: u64, person: u32) -> PoseFrame {
    let mut joints = [[0.0f32; 3]; NUM_JOINTS];
    for (d, s) in joints.iter_mut().zip(p) {
        *d = [s[0] as f32, s[1] as f32, s[2] as f32];
    }
    PoseFrame { seq, stamp_ns, person, valid: forewarn::wire::ALL_JOINTS_VALID, joints }
}

/// The stream: (frame, now_ns). Every 150 frames one bad-input case, in rotation.
fn stream(poses: &[Pose]) -> (Vec<(PoseFrame, u64)>, [u32; 19]) {
    let dt = (1e9 / RATE) as u64;
    let mut out = Vec::with_capacity(poses.len() + 2000);
    let mut seq = 1u64;
    let mut t = 10_000_000_000u64;
    let mut person = 1u32;
    let mut used = [0u32; 19];
    let mut i = 0usize;
    let mut case = 0usize;
    while i < poses.len() {
        let p = poses[i];
        if i % 150 == 75 && i > 300 {
            let c = case % 19;
            used[c] += 1;
            case += 1;
            match c {
                0 | 1 => {
                    // right hand missing for 2 (held) or 10 (conservative) frames
                    let n = if c == 0 { 2 } else { 10 };
                    for k in 0..n {
                        let mut f = to_frame(&poses[i + k], seq, t, person);
                        f.valid &= !(1 << 9);
                        out.push((f, t));
                        seq += 1;
                        t += dt;
                    }
                    i += n;
                    continue;
                }
                2 => {
                    for (k, bad) in [f32::NAN, f32::INFINITY, 1.0e6].into_iter().enumerate() {
                        let mut f = to_frame(&poses[i + k], seq, t, person);
                        f.joints[3 + 2 * k][2] = bad;
                        out.push((f, t));
                        seq += 1;
                        t += dt;
                    }
                    i += 3;
                    continue;
                }
                3 => {
                    let mut f = to_frame(&p, seq, t, person);
                    for v in 0..3 {
                        f.joints[9][v] = f.joints[8][v] + 2.0 * (f.joints[9][v] - f.joints[8][v]);
                    }
                    out.push((f, t));
                }
                4 => {
                    let mut f = to_frame(&p, seq, t, person);
                    f.joints[3][0] += 0.5;
                    out.push((f, t));
                }
                5 => {
                    // the previous frame again
                    if let Some(&(f, now)) = out.last() {
                        out.push((f, now + 1000));
                    }
                    out.push((to_frame(&p, seq, t, person), t));
                }
                6 => {
                    out.push((to_frame(&p, seq.saturating_sub(5), t - 5 * dt, person), t));
                    out.push((to_frame(&p, seq, t, person), t));
                }
                7 => {
                    // frames lost: seq and time jump by 3
                    seq += 2;
                    t += 2 * dt;
                    i += 2;
                    out.push((to_frame(&poses[i], seq, t, person), t));
                }
                8 => {
                    // publisher restart
                    seq = 0;
                    out.push((to_frame(&p, seq, t, person), t));
                }
                9 => {
                    person = if person == 1 { 2 } else { 1 };
                    out.push((to_frame(&p, seq, t, person), t));
                }
                10 => {
                    out.push((to_frame(&p, seq, t + 500_000_000, person), t));
                }
                11 => {
                    out.push((to_frame(&p, seq, t, person), t + 300_000_000));
                }
                12 => {
                    out.push((to_frame(&p, seq, t - 10 * dt, person), t));
                }
                13 | 14 => {
                    // a 4-frame (filled) or 1-s (reset) gap in time, seq continuous
                    let n = if c == 13 { 4 } else { 30 };
                    t += n * dt;
                    i += n as usize;
                    out.push((to_frame(&poses[i], seq, t, person), t));
                }
                15 | 16 => {
                    // 60 frames of something else (arms waving overhead) or of a pause
                    for k in 0..60 {
                        let mut q = p;
                        if c == 15 {
                            let a = 0.5 * (k as f64 * 0.3).sin();
                            for (sh, el, ha, side) in [(4, 5, 6, -1.0), (7, 8, 9, 1.0)] {
                                let s: [f64; 3] = q[sh];
                                q[el] = [s[0] + side * 0.1, s[1] + 0.05 * a, s[2] + 0.28];
                                q[ha] = [s[0] + side * (0.1 + 0.1 * a), s[1] + 0.05, s[2] + 0.53];
                            }
                        }
                        out.push((to_frame(&q, seq, t, person), t));
                        seq += 1;
                        t += dt;
                    }
                    continue;
                }
                17 => {
                    // 60 frames at twice the rate (interpolated)
                    for k in 0..60 {
                        let (a, b) = (poses[i + k / 2], poses[i + k / 2 + 1]);
                        let w = if k % 2 == 0 { 0.0 } else { 0.5 };
                        let mut q = a;
                        for j in 0..NUM_JOINTS {
                            for v in 0..3 {
                                q[j][v] = a[j][v] + w * (b[j][v] - a[j][v]);
                            }
                        }
                        out.push((to_frame(&q, seq, t, person), t));
                        seq += 1;
                        t += dt / 2;
                    }
                    i += 30;
                    continue;
                }
                _ => {
                    // every joint missing for 5 frames
                    for _ in 0..5 {
                        let mut f = to_frame(&p, seq, t, person);
                        f.valid = 0;
                        out.push((f, t));
                        seq += 1;
                        t += dt;
                    }
                    i += 5;
                    continue;
                }
            }
        } else {
            out.push((to_frame(&p, seq, t, person), t));
        }
        seq += 1;
        t += dt;
        i += 1;
    }
    (out, used)
}

fn run(settings: &PredictorSettings) {
    let model = testkit::task_model(RATE, 3.0, 2.0, 0.5);
    // ~380 s of the task: > 11,000 frames
    let mo = testkit::motion(RATE, 3.0, 127, 0.1, 0.05, 0.002, 97);
    let (frames, used) = stream(&mo.poses);
    assert!(used.iter().all(|u| *u >= 2), "every case at least twice: {used:?}");
    let mut p = Predictor::new(&model, settings).unwrap();
    let warm = 300;
    for (f, now) in &frames[..warm] {
        p.step(f, *now);
    }
    let mut seen = 0u32;
    let before = alloc_count::thread();
    for (f, now) in &frames[warm..] {
        seen |= p.step(f, *now).reasons;
    }
    p.reset();
    let counted = alloc_count::thread().since(&before);
    let (a, d) = (counted.allocations, counted.deallocations);
    let steps = frames.len() - warm;
    assert!(steps >= 10_000, "{steps} steps");
    assert_eq!(
        (a, d),
        (0, 0),
        "{:?} {:?}: {a} allocations, {d} deallocations in {steps} steps",
        settings.method,
        settings.phase_mode
    );
    // the stream did reach every flag
    for bit in [
        reason::POSE_INVALID,
        reason::PHASE_MATCH_POOR,
        reason::SEQUENCE_ANOMALY,
        reason::TIMING_ANOMALY,
        reason::IMPLAUSIBLE_MOTION,
        reason::CONSERVATIVE_FORECAST,
        reason::WARMING_UP,
    ] {
        assert!(seen & bit != 0, "reason bit {bit:#x} never raised");
    }
    let c = p.counters();
    assert!(c.predictions > 3_000 && c.gap_resets > 0 && c.resyncs > 0 && c.seq_back > 0, "{c:?}");
}

#[test]
fn predictor_steps_allocate_nothing_in_any_mode_over_ten_thousand_frames_with_bad_input() {
    // the sidecar's default (the replay ensemble) and the seed's method in every variant
    run(&PredictorSettings::default());
    assert_eq!(PredictorSettings::default().method, PredictorMethod::Ensemble);
    let seed = PredictorSettings { method: PredictorMethod::Seed, ..PredictorSettings::default() };
    run(&PredictorSettings { phase_mode: PhaseMode::Fast, ..seed.clone() });
    run(&PredictorSettings { phase_mode: PhaseMode::Exact, update_every: 2, ..seed.clone() });
    run(&PredictorSettings {
        phase_mode: PhaseMode::Fast,
        back_transform: BackTransform::Normalized,
        anchor: Anchor::Offset,
        update_every: 3,
        ..seed
    });
    run(&PredictorSettings { update_every: 3, ..PredictorSettings::default() });
}

#[test]
fn the_counter_sees_an_allocation() {
    // the instrument itself works: a Vec made while counting is seen, in the thread's and in
    // the process's counts
    assert!(alloc_count::installed());
    let (t0, p0) = (alloc_count::thread(), alloc_count::process());
    let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
    drop(v);
    let (t, p) = (alloc_count::thread().since(&t0), alloc_count::process().since(&p0));
    assert!(t.allocations >= 1 && t.deallocations >= 1 && t.bytes >= 128, "{t:?}");
    assert!(p.allocations >= t.allocations && p.deallocations >= t.deallocations, "{p:?} vs {t:?}");
}

#[test]
fn tracker_mapping_allocates_nothing_for_every_layout_with_bad_input() {
    use forewarn::tracker::{Keypoint, LAYOUTS, MAX_KEYPOINTS, TrackerSettings, map};
    let s = TrackerSettings::default();
    let poses = testkit::motion(RATE, 4.0, 2, 0.05, 0.05, 0.002, 7).poses;
    let mut kp = [Keypoint::MISSING; MAX_KEYPOINTS];
    let mut frame = PoseFrame::default();
    let mut sink = 0u32;
    let mut step = |i: usize| {
        let layout = LAYOUTS[i % LAYOUTS.len()];
        let n = layout.len();
        let p = &poses[i % poses.len()];
        for (k, slot) in kp[..n].iter_mut().enumerate() {
            *slot = Keypoint::new(p[k % NUM_JOINTS], if (i + k).is_multiple_of(11) { 0.2 } else { 0.9 });
        }
        if i % 7 == 3 {
            kp[i % n].pos[0] = f64::NAN;
        }
        let len = if i % 13 == 5 { n - 1 } else { n };
        match map(layout, &kp[..len], &s) {
            Ok(m) => {
                m.write_into(&mut frame);
                sink ^= frame.valid;
            }
            Err(e) => {
                std::hint::black_box(&e);
                sink ^= 1;
            }
        }
    };
    for i in 0..100 {
        step(i);
    }
    let t0 = alloc_count::thread();
    for i in 0..12_000 {
        step(i);
    }
    let t = alloc_count::thread().since(&t0);
    assert_eq!((t.allocations, t.deallocations), (0, 0), "{t:?}");
    std::hint::black_box(sink);
}

#[test]
fn evaluate_allocates_nothing_in_steady_state_for_every_rule() {
    use forewarn::speed_law::SpeedLaw;
    use forewarn::ssm::HumanSpeedRule;
    let d = HazardSettings::default();
    let mut predicted = HazardSettings { anticipate: true, ..d.clone() };
    predicted.ssm.human_speed = HumanSpeedRule::Predicted;
    let mut ramp_predicted = HazardSettings { speed_law: SpeedLaw::Ramp, predicted_contact: true, ..d.clone() };
    ramp_predicted.ssm.human_speed = HumanSpeedRule::Predicted;
    let mut reachable = d.clone();
    reachable.ssm.reachable = true;
    let rules = [
        ("default (continuous ISO)", d.clone()),
        ("reachable", reachable),
        ("anticipate", HazardSettings { anticipate: true, ..d.clone() }),
        ("predicted + anticipate", predicted),
        ("ramp + contact search", HazardSettings { speed_law: SpeedLaw::Ramp, predicted_contact: true, ..d.clone() }),
        ("ramp, predicted rule + contact search", ramp_predicted),
    ];
    for (name, settings) in rules {
        evaluate_allocates_nothing(name, settings);
    }
}

fn evaluate_allocates_nothing(name: &str, settings: HazardSettings) {
    let model = ur5e();
    let plan = pick_and_place(&model, &PickPlaceSettings::default()).unwrap();
    let mut engine = HazardEngine::new(model, settings).unwrap();
    let script = Script {
        far_y: -2.2,
        stand_y: HANDOVER_STAND_Y,
        t_arrive: 0.0,
        t_reach: 1.0,
        t_back: 2.0,
        t_leave: 3.0,
        reach: HANDOVER,
    };
    let mut f = Forecast::with_capacity(STEPS);
    let mut st = RobotState::default();
    let mut out = HazardFlags::default();
    let mut levels = [0u32; 3];
    let before = alloc_count::thread();
    for i in 0..300 {
        let t = i as f64 * DT;
        let stamp = 1_000_000_000 + (t * 1e9) as u64;
        script.forecast(t, stamp, &mut f);
        plan.fill_state(t, stamp, i + 1, 128, &mut st);
        let robot = if i % 50 == 7 { None } else { Some(&st) };
        engine.evaluate(&f, robot, stamp + 1_000_000, &mut out);
        levels[out.level as usize] += 1;
    }
    let counted = alloc_count::thread().since(&before);
    assert_eq!((counted.allocations, counted.deallocations), (0, 0), "{name}: evaluate allocated: {counted:?}");
    // The run went through all three levels, so every code path of the decision ran.
    assert!(levels.iter().all(|&n| n > 0), "{name}: {levels:?}");
}

#[test]
fn pipeline_steps_allocate_nothing_with_bad_input_and_a_missing_robot() {
    pipeline_steps(false);
}

#[test]
fn rehearsed_pipeline_steps_allocate_nothing_with_bad_input_and_a_missing_robot() {
    pipeline_steps(true);
}

/// The task's person (hip at y = -0.30) moved to the hand-over stand point, so the hazard
/// stage has work.
fn handover_poses() -> Vec<Pose> {
    let mo = testkit::motion(RATE, 3.0, 40, 0.1, 0.05, 0.002, 31);
    mo.poses
        .iter()
        .map(|p| {
            let mut q = *p;
            for j in q.iter_mut() {
                j[1] += HANDOVER_STAND_Y + 0.30;
            }
            q
        })
        .collect()
}

/// Steps, heartbeats and prediction payloads of the whole pipeline; with `rehearsal`, the
/// second copies rehearsed before every other frame and caught up after each.
fn pipeline_steps(rehearsal: bool) {
    let robot = ur5e();
    let plan = pick_and_place(&robot, &PickPlaceSettings::default()).unwrap();
    let model = testkit::task_model(RATE, 3.0, 2.0, 0.5);
    let poses = handover_poses();
    let (frames, _) = stream(&poses);
    let settings = PipelineSettings { max_people: 2, rehearsal, ..PipelineSettings::default() };
    let mut pipeline = PipelineBuilder::new(&model).pipeline_settings(settings).robot(robot).build().unwrap();
    let mut st = RobotState::default();
    let mut pred = Prediction::default();
    let mut levels = [0u32; 3];
    let mut heartbeats = 0u32;
    let mut drive = |pipeline: &mut forewarn::pipeline::SidecarPipeline, range: std::ops::Range<usize>, count: bool| {
        for (i, (f, now)) in frames[range].iter().enumerate() {
            plan.fill_state(i as f64 / RATE, *now, i as u64 + 1, 128, &mut st);
            let robot = if i % 97 == 13 { None } else { Some(&st) };
            if i % 2 == 0 {
                pipeline.rehearse(u64::MAX);
            }
            let flags = *pipeline.step(f, robot, *now);
            pipeline.catch_up();
            pipeline.fill_prediction(&flags, &mut pred);
            if count {
                levels[Level::from_u32(flags.level) as usize] += 1;
            }
            // a heartbeat round every frame, as the run loop's timer would
            pipeline.heartbeats(robot, *now + 60_000_000, |_| heartbeats += 1);
        }
    };
    let warm = 400;
    drive(&mut pipeline, 0..warm, false);
    let before = alloc_count::thread();
    drive(&mut pipeline, warm..frames.len(), true);
    let counted = alloc_count::thread().since(&before);
    let steps = frames.len() - warm;
    assert!(steps >= 3_000, "{steps} steps");
    assert_eq!((counted.allocations, counted.deallocations), (0, 0), "{counted:?} in {steps} pipeline steps");
    assert_eq!(pipeline.counters().frames as usize, frames.len());
    assert!(levels[Level::Stop as usize] > 0 && levels[Level::Clear as usize] + levels[Level::Slow as usize] > 0, "{levels:?}");
    assert!(heartbeats > 0);
    let c = pipeline.counters();
    assert_eq!(c.rehearsal_mismatches, 0);
    assert_eq!(c.rehearsed_answers > 0, rehearsal, "{c:?}");
}

/// The run loop's observers with `--events` and `--metrics` on (and the pipeline's tracker
/// extrinsics): per published `HazardFlags`
/// the level-change check, the queue's enqueue and the metrics' atomics, per tick the counters;
/// the events writer runs on its own thread meanwhile and, once its line buffer has grown,
/// allocates nothing per line either.
#[test]
fn events_and_metrics_observers_allocate_nothing_per_frame() {
    use forewarn::run::events::{EventNames, EventQueue, EventWriter, LevelChanges, RotatingFile};
    use forewarn::run::metrics::Metrics;
    use forewarn::run::{Observer, RunCounters, RunObservers};
    use std::sync::atomic::{AtomicBool, Ordering};

    let robot = ur5e();
    let plan = pick_and_place(&robot, &PickPlaceSettings::default()).unwrap();
    let model = testkit::task_model(RATE, 3.0, 2.0, 0.5);
    let poses = handover_poses();
    let (frames, _) = stream(&poses);
    // the tracker extrinsics' ingest on too (the identity: the scene stays where it is)
    let identity = forewarn::config::Extrinsics { r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], t: [0.0; 3] };
    let settings = PipelineSettings { max_people: 2, extrinsics: Some(identity), ..PipelineSettings::default() };
    let names = EventNames {
        links: robot.links.iter().map(|l| l.name.clone()).collect(),
        speed_law: forewarn::speed_law::SpeedLaw::Continuous,
    };
    let mut pipeline = PipelineBuilder::new(&model).pipeline_settings(settings).robot(robot).build().unwrap();
    let dir = std::env::temp_dir().join(format!("forewarn-noalloc-events-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = RotatingFile::open(&dir.join("events.jsonl"), 1 << 20, 2).unwrap();
    let mut queue = Box::new(EventQueue::new());
    let (tx, rx) = queue.split();
    let metrics = Metrics::new();
    let done = AtomicBool::new(false);
    let mut st = RobotState::default();
    let (lines, changes, dropped, counted, steps) = std::thread::scope(|s| {
        let mut writer = EventWriter::new(rx, file, names);
        let done_ref = &done;
        let w = s.spawn(move || {
            // the first lines grow the writer's reused buffer; after them a line allocates nothing
            while writer.written() < 3 && !done_ref.load(Ordering::Acquire) {
                writer.write_pending().unwrap();
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            let warm = writer.written();
            let before = alloc_count::thread();
            writer.run(done_ref, std::time::Duration::from_millis(5));
            (writer.written(), warm, alloc_count::thread().since(&before))
        });
        let mut obs = RunObservers { events: Some(LevelChanges::new(tx)), metrics: Some(&metrics) };
        let mut counters = RunCounters::default();
        let mut drive = |obs: &mut RunObservers, range: std::ops::Range<usize>| {
            for (i, (f, now)) in frames[range].iter().enumerate() {
                plan.fill_state(i as f64 / RATE, *now, i as u64 + 1, 128, &mut st);
                let robot = if i % 97 == 13 { None } else { Some(&st) };
                let mut flags = *pipeline.step(f, robot, *now);
                flags.publish_ns = *now + 300_000;
                obs.flags(&flags, true, flags.publish_ns);
                pipeline.heartbeats(robot, *now + 60_000_000, |hb| obs.flags(hb, true, *now + 60_000_000));
                counters.pose_frames += 1;
                obs.tick(&counters, Some((pipeline.counters(), pipeline.people())));
            }
        };
        let warm = 400;
        drive(&mut obs, 0..warm);
        let before = alloc_count::thread();
        drive(&mut obs, warm..frames.len());
        let counted = alloc_count::thread().since(&before);
        let events = obs.events.as_ref().unwrap();
        let (changes, dropped) = (events.queued(), events.dropped());
        done.store(true, Ordering::Release);
        let (lines, warm_lines, writer_allocs) = w.join().unwrap();
        assert!(lines > warm_lines, "lines written after the warm-up: {lines} vs {warm_lines}");
        assert_eq!(writer_allocs.allocations, 0, "{writer_allocs:?} writing {} lines", lines - warm_lines);
        (lines, changes, dropped, counted, frames.len() - warm)
    });
    assert!(steps >= 3_000, "{steps} steps");
    assert_eq!((counted.allocations, counted.deallocations), (0, 0), "{counted:?} in {steps} observed frames");
    assert!(changes > 10, "level changes queued: {changes}");
    assert_eq!(lines, changes, "every queued change written ({dropped} did not fit)");
    assert!(metrics.render().contains("forewarn_flags_total{level=\"STOP\"}"));
    let _ = std::fs::remove_dir_all(&dir);
}
