//! The whole per-frame path: `Pipeline::step` = predictor step + hazard evaluation + the
//! flags' identity and fail-safe rules, for one tracked person, at the predictor benchmark's
//! paper settings (60 Hz, l = 4 s, k = 1 s, the ridge-fitted synthetic task of
//! `tests/testkit.rs`, 1,230 models, motion seed 5) against the bundled UR5e on its
//! pick-and-place plan.
//!
//! Ids:
//! * `pipeline/step`     — the person at the hand-over stand point (hip at y = 0.40, in the
//!   robot's reach: the hazard stage's near path, every level occurs).
//! * `pipeline/step_far` — the person where the test kit puts it (hip at y = −0.30, 2 m from
//!   the robot's base: mostly the broad phase).
//!
//! The robot state follows the plan in step with the frames. Run: `cargo bench --bench pipeline`.
//! Compare with `predict/step` and `hazard/near` / `hazard/far` of the same run: the sum of
//! those two is what this costs, plus the pipeline's bookkeeping.

// The synthetic task and its ridge-fitted model (the test fixtures, tests/testkit.rs).
#[allow(dead_code)]
#[path = "../tests/testkit.rs"]
mod testkit;

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use forewarn::pipeline::{PipelineBuilder, PipelineSettings};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::RobotModel;
use forewarn::wire::{Level, PoseFrame, RobotState};

const RATE: f64 = 60.0;
const PERIOD_S: f64 = 41.0;

fn bench_pipeline(c: &mut Criterion) {
    let robot = RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(forewarn::robot::DEFAULT_ROBOT_FILE)).expect("ur5e");
    let plan = pick_and_place(&robot, &PickPlaceSettings::default()).expect("plan");
    let model = testkit::task_model(RATE, PERIOD_S, 4.0, 1.0);
    let mo = testkit::motion(RATE, PERIOD_S, 2, 0.1, 0.05, 0.002, 5);
    let dt_ns = (1e9 / RATE) as u64;
    let mut g = c.benchmark_group("pipeline");
    g.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for (name, dy) in [("step", 0.70f32), ("step_far", 0.0)] {
        let mut frames: Vec<PoseFrame> = testkit::frames(&mo.poses, RATE, 1, 1_000_000_000);
        for f in &mut frames {
            for j in &mut f.joints {
                j[1] += dy;
            }
        }
        let settings = PipelineSettings { max_people: 1, ..PipelineSettings::default() };
        let mut p = PipelineBuilder::new(&model).pipeline_settings(settings).robot(robot.clone()).build().expect("pipeline");
        let mut st = RobotState::default();
        let mut i = 0usize;
        let mut next = |p: &mut forewarn::pipeline::SidecarPipeline| {
            let mut f = frames[i % frames.len()];
            f.seq = i as u64 + 1;
            f.stamp_ns = 1_000_000_000 + i as u64 * dt_ns;
            plan.fill_state(i as f64 / RATE, f.stamp_ns, i as u64 + 1, 128, &mut st);
            i += 1;
            p.step(black_box(&f), Some(black_box(&st)), f.stamp_ns).level
        };
        let mut levels = [0u32; 3];
        for _ in 0..600 {
            levels[Level::from_u32(next(&mut p)) as usize] += 1;
        }
        g.bench_function(name, |b| b.iter(|| next(&mut p)));
        eprintln!("pipeline/{name}: levels in the warm-up (CLEAR, SLOW, STOP) {levels:?}, {:?}", p.counters());
    }
    g.finish();
}

criterion_group!(benches, bench_pipeline);
criterion_main!(benches);
