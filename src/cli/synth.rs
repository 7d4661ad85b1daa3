//! `forewarn synth`: write the bundled synthetic screwing task (or, with `--motion`, walking or
//! turning) as forewarn CSV.
//!
//! Input → output: generator settings → a CSV file (see `docs/csv-format.md`) marked
//! `synthetic = true`, with the true cycle starts in its header. Calls
//! [`forewarn::synth::generate`] (screwing), [`forewarn::synth::surprise::other_motion`] (walking,
//! turning) and [`forewarn::recording::csv::write`]. `--sudden-reach` edits every cycle with
//! [`forewarn::synth::surprise::sudden_reach`]: at a seeded random frame the person reaches for the
//! bundled robot at 2 m/s (aimed at the robot running its plan from the first frame at nominal
//! speed, as `robot-sim` starts), then returns to the task.

use std::path::PathBuf;

use anyhow::Context;
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::{Capsule, MAX_JOINTS, MAX_LINKS, RobotModel};
use forewarn::synth::surprise::{OtherMotion, OtherSettings, SuddenReach, other_motion, sudden_reach};
use forewarn::synth::{SynthSettings, generate};

/// Which motion to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Motion {
    /// The bundled screwing-assembly task.
    Screwing,
    /// Walking along the bench edge and back (a surprise for a screwing model).
    Walking,
    /// Turning on the spot (a surprise for a screwing model).
    Turning,
}

/// Arguments of `forewarn synth`.
#[derive(clap::Args, Debug)]
#[command(after_help = "The output is synthetic (generated) motion, labelled so in the file; \
it is the bundled default task for the demo, tests and benches.\n\n\
Example: forewarn synth --rate 60 --cycles 9 --out synthetic.csv")]
pub struct Args {
    /// Frame rate, Hz (30, 60, 120 or any other positive rate).
    #[arg(long, default_value_t = 60.0)]
    pub rate: f64,
    /// Number of task cycles (≈ 12–16 s each).
    #[arg(long, default_value_t = 9)]
    pub cycles: usize,
    /// Output CSV file.
    #[arg(long)]
    pub out: PathBuf,
    /// Random seed (same seed, same file).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of people (tracks), of different body sizes.
    #[arg(long, default_value_t = 1)]
    pub people: usize,
    /// Body heights in metres, comma-separated, one per person (default: drawn).
    #[arg(long, value_delimiter = ',')]
    pub heights: Vec<f64>,
    /// Measurement noise, 1-σ per coordinate, metres.
    #[arg(long, default_value_t = 0.002)]
    pub noise_m: f64,
    /// Cycle-to-cycle timing variation (1-σ of log phase durations).
    #[arg(long, default_value_t = 0.08)]
    pub timing_variation: f64,
    /// Cycle-to-cycle path variation (1-σ of via points per axis), metres.
    #[arg(long, default_value_t = 0.015)]
    pub path_variation_m: f64,
    /// Motion: the screwing task, or walking / turning (synthetic surprises for the closed
    /// loop; `--people`, `--heights` and the variation settings apply to screwing only).
    #[arg(long, value_enum, default_value = "screwing")]
    pub motion: Motion,
    /// In every cycle, at a seeded random frame, reach for the robot at 2 m/s, then return
    /// (`forewarn::synth::surprise`; synthetic edit).
    #[arg(long)]
    pub sudden_reach: bool,
    /// Robot the sudden reach aims at.
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE")]
    pub robot: PathBuf,
}

/// Generate and write.
pub fn run(a: Args) -> anyhow::Result<()> {
    let s = SynthSettings {
        rate_hz: a.rate,
        cycles: a.cycles,
        people: a.people,
        seed: a.seed,
        noise_m: a.noise_m,
        timing_variation: a.timing_variation,
        path_variation_m: a.path_variation_m,
        heights_m: a.heights.clone(),
    };
    let mut rec = match a.motion {
        Motion::Screwing => generate(&s)?,
        Motion::Walking | Motion::Turning => other_motion(&OtherSettings {
            motion: if a.motion == Motion::Walking { OtherMotion::Walking } else { OtherMotion::Turning },
            rate_hz: a.rate,
            cycles: a.cycles,
            seed: a.seed,
            noise_m: a.noise_m,
        })?,
    };
    if a.sudden_reach {
        add_sudden_reaches(&mut rec, &a)?;
    }
    rec.source = a.out.clone();
    forewarn::recording::csv::write(&a.out, &rec).with_context(|| format!("writing {}", a.out.display()))?;
    tracing::info!(
        out = %a.out.display(),
        frames = rec.frames(),
        duration_s = format!("{:.1}", rec.duration_s()),
        people = rec.people.len(),
        "wrote synthetic recording"
    );
    Ok(())
}

/// One sudden reach per cycle of every track (module doc).
fn add_sudden_reaches(rec: &mut forewarn::recording::Recording, a: &Args) -> anyhow::Result<()> {
    let robot = RobotModel::load(&a.robot).with_context(|| format!("robot {}", a.robot.display()))?;
    let plan = pick_and_place(&robot, &PickPlaceSettings::default()).context("the robot's plan")?;
    let settings = SuddenReach { return_s: Some(1.0), latest_before_end_s: 2.5, ..SuddenReach::default() };
    let movable = forewarn::synth::surprise::movable_links(&robot);
    let rate = rec.rate_hz;
    let links_at = |i: usize, out: &mut Vec<Capsule>| {
        let mut q = [0.0; MAX_JOINTS];
        plan.config_at(i as f64 / rate, &mut q);
        let mut caps = [Capsule::default(); MAX_LINKS];
        robot.capsules_into(&q, &mut caps);
        out.clear();
        out.extend_from_slice(&caps[..robot.n_links()]);
    };
    let n = rec.frames();
    let starts = rec.cycle_starts.clone().unwrap_or_else(|| vec![0]);
    for (ti, track) in rec.people.iter_mut().enumerate() {
        for (ci, &c0) in starts.iter().enumerate() {
            let c1 = starts.get(ci + 1).copied().unwrap_or(n).min(track.frames.len());
            if c1 <= c0 {
                continue;
            }
            let seed = a.seed ^ ((ti as u64) << 32) ^ (ci as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let onset = c0 + forewarn::synth::surprise::pick_onset(c1 - c0, rate, seed, &settings);
            let edited = sudden_reach(&track.frames, rate, onset, &movable, links_at, &settings);
            track.frames = edited;
        }
    }
    tracing::info!(cycles = starts.len(), "sudden reaches added (synthetic edit)");
    Ok(())
}
