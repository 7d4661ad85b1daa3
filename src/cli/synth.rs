//! `forewarn synth`: write the bundled synthetic screwing task as forewarn CSV.
//!
//! Input → output: generator settings → a CSV file (see `docs/csv-format.md`) marked
//! `synthetic = true`, with the true cycle starts in its header. Calls
//! [`forewarn::synth::generate`] and [`forewarn::recording::csv::write`].

use std::path::PathBuf;

use anyhow::Context;
use forewarn::synth::{SynthSettings, generate};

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
        heights_m: a.heights,
    };
    let mut rec = generate(&s)?;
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
