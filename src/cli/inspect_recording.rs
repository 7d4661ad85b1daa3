//! `forewarn inspect-recording FILE [--asf SKELETON.asf] [--json]`: what a recording holds.
//!
//! Input → output: any recording [`forewarn::recording::load`] reads → joints found, rate,
//! duration, frame count, per-bone length median and spread, the cycle count (the file's
//! `cycle_starts`, else detected), and warnings (gaps, teleporting joints, drifting bones);
//! as text or, with `--json`, one JSON object ([`forewarn::recording::inspect::Report`]).

use std::path::PathBuf;

use anyhow::Context;
use forewarn::recording::inspect::{InspectSettings, inspect};
use forewarn::recording::segment::{SegmentSettings, parse_channel};
use forewarn::recording::{self, LoadOptions};

/// How to read a recording: the flags every command that reads recordings shares
/// (flatten it with `#[command(flatten)]`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LoadArgs {
    /// ASF skeleton for an AMC clip (default: `HDM_bd.asf` for `HDM_bd_*.amc`, looked for in
    /// the clip's folder, its parents, and `asf/` beside them).
    #[arg(long, value_name = "SKELETON.asf")]
    pub asf: Option<PathBuf>,
    /// Override the frame rate, Hz (AMC default: `_120` in the name, else 120).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// BVH: metres per file unit (default: decided from the skeleton's height).
    #[arg(long, value_name = "M_PER_UNIT")]
    pub bvh_scale: Option<f64>,
    /// BVH: the file is Z-up (default Y-up).
    #[arg(long)]
    pub bvh_z_up: bool,
}

impl LoadArgs {
    /// As library options.
    pub fn options(&self) -> LoadOptions {
        LoadOptions { asf: self.asf.clone(), rate_hz: self.rate, bvh_scale: self.bvh_scale, bvh_z_up: self.bvh_z_up }
    }
}

/// Cycle-detection flags (seed §4.2.1), shared by `inspect-recording` and `fit --cycles detect`.
#[derive(clap::Args, Debug, Clone)]
pub struct SegmentArgs {
    /// Cycle detection: angle channel (`head:z`, `r_hand:y`, or 0–29).
    #[arg(long, default_value = "head:z")]
    pub channel: String,
    /// Peaks per cycle for detection (the seed's screwing task: 4).
    #[arg(long, default_value_t = 1)]
    pub peaks_per_cycle: usize,
    /// Low-pass cutoff for detection, Hz.
    #[arg(long, default_value_t = 0.25)]
    pub cutoff_hz: f64,
    /// Minimum time between detected peaks, s.
    #[arg(long, default_value_t = 4.0)]
    pub min_distance_s: f64,
    /// Detect troughs instead of peaks.
    #[arg(long)]
    pub troughs: bool,
}

impl SegmentArgs {
    /// The detection settings these flags give.
    ///
    /// # Errors
    /// An unknown `--channel`.
    pub fn settings(&self) -> anyhow::Result<SegmentSettings> {
        let channel = parse_channel(&self.channel)
            .with_context(|| format!("--channel {}: expected joint:axis such as head:z, or 0–29", self.channel))?;
        Ok(SegmentSettings {
            channel,
            cutoff_hz: self.cutoff_hz,
            peaks_per_cycle: self.peaks_per_cycle,
            min_distance_s: self.min_distance_s,
            troughs: self.troughs,
            ..Default::default()
        })
    }
}

/// Arguments of `forewarn inspect-recording`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Formats: forewarn CSV (.csv), Acclaim AMC (.amc + its .asf), BVH (.bvh), \
a KTH handover folder.\n\nExample: forewarn inspect-recording clip.amc --asf HDM_bd.asf --json")]
pub struct Args {
    /// The recording (file, or folder for KTH handovers).
    pub file: PathBuf,
    #[command(flatten)]
    pub load: LoadArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub segment: SegmentArgs,
    /// Speed above which a frame-to-frame move is reported as a teleport, m/s.
    #[arg(long, default_value_t = 10.0)]
    pub max_speed: f64,
}

/// Read, inspect, print.
pub fn run(a: Args) -> anyhow::Result<()> {
    let segment = a.segment.settings()?;
    let rec = recording::load(&a.file, &a.load.options())?;
    let s = InspectSettings { max_speed_m_s: a.max_speed, segment, ..Default::default() };
    let report = inspect(&rec, &s);
    let text = if a.json { serde_json::to_string_pretty(&report)? + "\n" } else { report.to_text() };
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // a closed pipe (`| head`) is not an error of ours
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
