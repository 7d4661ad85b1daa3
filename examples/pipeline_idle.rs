//! Why the running sidecar's per-frame compute is above the benchmarks: the same pipeline
//! (`forewarn run`'s defaults: bundled model, UR5e, the latency command's synthetic motion and
//! robot plan) stepped in one process, 1,200 frames per mode. The frames' clock runs at 60 Hz
//! in every mode, so every frame is a new grid slot and does the same work as in the sidecar;
//! only what happens between frames differs:
//!
//! * `hot`      — nothing: frames back to back (what the criterion benchmarks see);
//! * `sleep`    — a 16.7 ms sleep (60 Hz; the core idles or runs other work);
//! * `spin`     — a 16.7 ms busy wait (the core stays awake);
//! * `before`   — a 16.3 ms sleep, then a 300 µs spin before the frame (how `forewarn run` waits);
//! * `twin`     — as `before`, with a full step of a second, separate pipeline on the same frame
//!   just before it (warms the code, not this pipeline's state or tables);
//! * `rehearse` — as `before`, with the pipeline's own rehearsal (`Pipeline::rehearse`: the
//!   slot's second copy brought up to date, then answering the frame), as `forewarn run` does
//!   with `run.rehearse = true`.
//!
//! Run: `cargo run --release --example pipeline_idle [MODE …]` (default: every mode, `hot`
//! first and last). Prints p50 / p90 / p99 / p99.9 of `Pipeline::step` per mode. Results:
//! `docs/latency.md`.
use forewarn::clock::monotonic_ns;
use forewarn::config::RawConfig;
use forewarn::latency::Motion;
use forewarn::pipeline::PipelineBuilder;
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::RobotModel;
use forewarn::wire::{MAX_PLAN_STEPS, RobotState};

const MODES: [&str; 7] = ["hot", "sleep", "spin", "before", "twin", "rehearse", "hot"];

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let modes: Vec<&str> = if args.is_empty() { MODES.to_vec() } else { args.iter().map(String::as_str).collect() };
    if let Some(bad) = modes.iter().find(|m| !MODES.contains(m)) {
        anyhow::bail!("unknown mode {bad:?} (modes: hot, sleep, spin, before, twin, rehearse)");
    }
    let settings = RawConfig::default().validate()?;
    let model = forewarn::model_file::load_model(&settings.model_path)?;
    // each pipeline sees its own continuous 60 Hz stream (a pipeline left idle through other
    // modes would see a gap and warm up again)
    let mut plain = (PipelineBuilder::new(&model).settings(&settings).build()?, 0u64);
    let mut rehearsed = (PipelineBuilder::new(&model).settings(&settings).rehearsal(true).build()?, 0u64);
    let mut twin = PipelineBuilder::new(&model).settings(&settings).build()?;
    let robot_model = RobotModel::load(&settings.robot_path)?;
    let plan = pick_and_place(&robot_model, &PickPlaceSettings::default())?;
    let motion = Motion::synthetic()?;
    let mut robot = RobotState::default();
    const FRAMES: u64 = 1200;
    const PERIOD_NS: u64 = 16_666_667;
    let base_ns = monotonic_ns();
    for mode in modes {
        let (pipeline, seq) = if mode == "rehearse" { &mut rehearsed } else { &mut plain };
        let mut took = Vec::with_capacity(FRAMES as usize);
        for _ in 0..FRAMES {
            *seq += 1;
            let seq = *seq;
            let now = base_ns + seq * PERIOD_NS;
            plan.fill_state(seq as f64 / 60.0, now, seq, MAX_PLAN_STEPS, &mut robot);
            let mut frame = motion.frame(seq);
            frame.stamp_ns = now;
            match mode {
                "sleep" => std::thread::sleep(std::time::Duration::from_nanos(PERIOD_NS)),
                "spin" => {
                    let end = monotonic_ns() + PERIOD_NS;
                    while monotonic_ns() < end {
                        std::hint::spin_loop();
                    }
                }
                "before" | "twin" | "rehearse" => {
                    std::thread::sleep(std::time::Duration::from_nanos(PERIOD_NS - 400_000));
                    let end = monotonic_ns() + 300_000;
                    if mode == "twin" {
                        let _ = twin.step(&frame, Some(&robot), now);
                    }
                    if mode == "rehearse" {
                        pipeline.rehearse(end);
                    }
                    while monotonic_ns() < end {
                        std::hint::spin_loop();
                    }
                }
                _ => {}
            }
            let t0 = monotonic_ns();
            let _ = pipeline.step(&frame, Some(&robot), now);
            took.push(monotonic_ns() - t0);
            pipeline.catch_up();
        }
        took.sort_unstable();
        let q = |f: f64| took[((took.len() - 1) as f64 * f) as usize] as f64 / 1000.0;
        println!("{mode:8}: p50 {:.1} µs  p90 {:.1}  p99 {:.1}  p99.9 {:.1}", q(0.5), q(0.9), q(0.99), q(0.999));
    }
    let c = rehearsed.0.counters();
    println!("rehearsed answers {}, replays {}, mismatches {}", c.rehearsed_answers, c.rehearsed, c.rehearsal_mismatches);
    Ok(())
}
