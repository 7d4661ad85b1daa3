//! The rehearsed second copy of a slot's stages (`Pipeline::rehearse`): it never changes an
//! answer, it answers the frames it was rehearsed for, and it never falls more than
//! `REHEARSAL_QUEUE` events behind. (A copy that answers differently: `pipeline.rs`'s tests.)

use forewarn::latency::Motion;
use forewarn::pipeline::{Pipeline, PipelineBuilder, SidecarPipeline};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::RobotModel;
use forewarn::wire::{HazardFlags, MAX_PLAN_STEPS, RobotState, reason};

const PERIOD_NS: u64 = 16_666_667;
const T0: u64 = 10_000_000_000;

fn pipelines() -> (SidecarPipeline, SidecarPipeline) {
    let model = forewarn::model_file::load_model(std::path::Path::new(forewarn::model_file::BUILTIN_SYNTHETIC_MODEL)).unwrap();
    let plain = PipelineBuilder::new(&model).build().unwrap();
    let rehearsed = PipelineBuilder::new(&model).rehearsal(true).build().unwrap();
    (plain, rehearsed)
}

/// The decision of an answer (compute time and the overrun bit depend on the machine).
fn decision(f: &HazardFlags) -> HazardFlags {
    HazardFlags { compute_ns: 0, reasons: f.reasons & !reason::INTERNAL_OVERRUN, ..*f }
}

/// Steps both pipelines through `frames` frames of the synthetic task against the bundled
/// robot's plan; `rehearse(seq)` says whether the rehearsal runs before frame `seq`; every
/// fifth frame is followed by a heartbeat evaluation. Asserts the answers are the same.
fn run(plain: &mut SidecarPipeline, rehearsed: &mut SidecarPipeline, frames: u64, rehearse: impl Fn(u64) -> bool) {
    let robot_model = RobotModel::load(std::path::Path::new(forewarn::robot::DEFAULT_ROBOT_FILE)).unwrap();
    let plan = pick_and_place(&robot_model, &PickPlaceSettings::default()).unwrap();
    let motion = Motion::synthetic().unwrap();
    let mut robot = RobotState::default();
    let mut now = T0;
    for seq in 1..=frames {
        now += PERIOD_NS;
        plan.fill_state((now - T0) as f64 * 1e-9, now, seq, MAX_PLAN_STEPS, &mut robot);
        let mut frame = motion.frame(seq);
        frame.stamp_ns = now - 2_000_000;
        if rehearse(seq) {
            rehearsed.rehearse(u64::MAX);
        }
        let a = decision(plain.step(&frame, Some(&robot), now));
        let b = decision(rehearsed.step(&frame, Some(&robot), now));
        assert_eq!(a, b, "frame {seq}: the rehearsed pipeline answered differently");
        rehearsed.catch_up();
        if seq % 5 == 0 {
            // a heartbeat evaluation 51 ms later (the period is 50 ms; the next frame comes
            // after it): the live stages evaluate the last forecast again, and the copy must
            // replay that too
            now += 51_000_000;
            let later = now;
            let (mut ha, mut hb) = (Vec::new(), Vec::new());
            plain.heartbeats(Some(&robot), later, |f| ha.push(decision(f)));
            rehearsed.heartbeats(Some(&robot), later, |f| hb.push(decision(f)));
            assert_eq!(ha, hb, "heartbeat after frame {seq}");
            assert!(!ha.is_empty(), "a heartbeat was due after frame {seq}");
        }
    }
}

#[test]
fn rehearsed_copies_answer_exactly_as_one_copy_would_and_answer_every_rehearsed_frame() {
    let (mut plain, mut rehearsed) = pipelines();
    run(&mut plain, &mut rehearsed, 400, |_| true);
    let c = rehearsed.counters();
    assert_eq!(c.rehearsal_mismatches, 0);
    assert_eq!(c.rehearsal_forced, 0);
    // every frame found its copy up to date
    assert_eq!(c.rehearsed_answers, 400);
    // 400 frames + 80 heartbeats replayed, but for the last frame and its heartbeat
    assert_eq!(c.rehearsed, 400 + 80 - 2);
    assert_eq!(plain.counters().rehearsed, 0);
}

#[test]
fn frames_without_a_rehearsal_are_answered_by_the_live_copy_and_the_copy_catches_up() {
    let (mut plain, mut rehearsed) = pipelines();
    // the rehearsal misses two frames in three
    run(&mut plain, &mut rehearsed, 300, |seq| seq % 3 == 0);
    let c = rehearsed.counters();
    assert_eq!(c.rehearsal_mismatches, 0);
    assert_eq!(c.rehearsal_forced, 0, "catch_up keeps the copy within one event");
    assert!(c.rehearsed_answers >= 100 && c.rehearsed_answers < 300, "{c:?}");
}

#[test]
fn a_copy_never_rehearsed_stays_within_the_queue_and_the_answers_stay_the_same() {
    let (mut plain, mut rehearsed) = pipelines();
    // neither rehearse nor catch up (a long burst of queued frames): the copy replays on the
    // frame path once it is REHEARSAL_QUEUE events behind
    let robot_model = RobotModel::load(std::path::Path::new(forewarn::robot::DEFAULT_ROBOT_FILE)).unwrap();
    let plan = pick_and_place(&robot_model, &PickPlaceSettings::default()).unwrap();
    let motion = Motion::synthetic().unwrap();
    let mut robot = RobotState::default();
    for seq in 1..=50u64 {
        let now = T0 + seq * PERIOD_NS;
        plan.fill_state(seq as f64 / 60.0, now, seq, MAX_PLAN_STEPS, &mut robot);
        let mut frame = motion.frame(seq);
        frame.stamp_ns = now;
        let a = decision(plain.step(&frame, Some(&robot), now));
        let b = decision(rehearsed.step(&frame, Some(&robot), now));
        assert_eq!(a, b);
    }
    let c = *rehearsed.counters();
    let q = forewarn::pipeline::REHEARSAL_QUEUE as u64;
    assert_eq!(c.rehearsal_forced, 50 - q);
    assert_eq!(c.rehearsal_mismatches, 0);
    // the first frame found the (fresh) copy up to date; none after it
    assert_eq!(c.rehearsed_answers, 1);
    assert_eq!(rehearsed.rehearse(u64::MAX), forewarn::pipeline::REHEARSAL_QUEUE, "the copy catches up");
    let mut frame = Motion::synthetic().unwrap().frame(51);
    let now = T0 + 51 * PERIOD_NS;
    frame.stamp_ns = now;
    let mut robot = RobotState::default();
    plan.fill_state(51.0 / 60.0, now, 51, MAX_PLAN_STEPS, &mut robot);
    assert_eq!(decision(plain.step(&frame, Some(&robot), now)), decision(rehearsed.step(&frame, Some(&robot), now)));
    assert_eq!(rehearsed.counters().rehearsed_answers, 2, "and answers again");
}

#[test]
fn a_rehearsal_with_no_time_left_replays_nothing() {
    let (_, mut rehearsed): (Pipeline<_, _>, SidecarPipeline) = pipelines();
    let motion = Motion::synthetic().unwrap();
    let mut frame = motion.frame(1);
    frame.stamp_ns = T0;
    let robot = RobotState::default();
    rehearsed.step(&frame, Some(&robot), T0);
    assert_eq!(rehearsed.rehearse(0), 0);
    assert_eq!(rehearsed.rehearse(u64::MAX), 1);
}
