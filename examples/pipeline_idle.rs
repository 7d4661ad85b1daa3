//! Why the running sidecar's per-frame compute is 2–3× the benchmarks: the same pipeline
//! (`forewarn run`'s defaults: bundled model, UR5e, the latency command's synthetic motion and
//! robot plan) stepped in one process, 1,200 frames per mode:
//!
//! * `hot`   — frames back to back (what the criterion benchmarks see);
//! * `sleep` — a 16.7 ms sleep between frames (60 Hz; the core idles or runs other work);
//! * `spin`  — a 16.7 ms busy wait between frames (the core stays awake, caches stay ours).
//!
//! Run: `cargo run --release --example pipeline_idle`. Prints p50 / p90 / p99 / p99.9 of
//! `Pipeline::step` per mode. Results: `docs/latency.md`.
use forewarn::clock::monotonic_ns;
use forewarn::config::RawConfig;
use forewarn::latency::Motion;
use forewarn::pipeline::PipelineBuilder;
use forewarn::robot::RobotModel;
use forewarn::robot::plan::{PickPlaceSettings, pick_and_place};
use forewarn::wire::{MAX_PLAN_STEPS, RobotState};

fn main() -> anyhow::Result<()> {
    let settings = RawConfig::default().validate()?;
    let model = forewarn::run::load_model(&settings.model_path)?;
    let mut pipeline = PipelineBuilder::new(&model).settings(&settings).build()?;
    let robot_model = RobotModel::load(&settings.robot_path)?;
    let plan = pick_and_place(&robot_model, &PickPlaceSettings::default())?;
    let motion = Motion::synthetic()?;
    let mut robot = RobotState::default();
    const FRAMES: u64 = 1200;
    const PERIOD_NS: u64 = 16_666_667;
    for mode in ["hot", "sleep", "spin", "hot"] {
        let mut took = Vec::with_capacity(FRAMES as usize);
        for seq in 1..=FRAMES {
            let now = monotonic_ns();
            plan.fill_state(seq as f64 / 60.0, now, seq, MAX_PLAN_STEPS, &mut robot);
            let mut frame = motion.frame(seq);
            frame.stamp_ns = now;
            let t0 = monotonic_ns();
            let _ = pipeline.step(&frame, Some(&robot), now);
            took.push(monotonic_ns() - t0);
            match mode {
                "sleep" => std::thread::sleep(std::time::Duration::from_nanos(PERIOD_NS)),
                "spin" => {
                    let end = monotonic_ns() + PERIOD_NS;
                    while monotonic_ns() < end {
                        std::hint::spin_loop();
                    }
                }
                _ => {}
            }
        }
        took.sort_unstable();
        let q = |f: f64| took[((took.len() - 1) as f64 * f) as usize] as f64 / 1000.0;
        println!("{mode:5}: p50 {:.1} µs  p90 {:.1}  p99 {:.1}  p99.9 {:.1}", q(0.5), q(0.9), q(0.99), q(0.999));
    }
    Ok(())
}
