//! `forewarn inspect-recording FILE [--asf SKELETON.asf] [--json]`: what a recording holds.
//!
//! Input → output: any recording [`forewarn::recording::load`] reads → joints found, rate,
//! duration, frame count, per-bone length median and spread, the cycle count (the file's
//! `cycle_starts`, else detected), and warnings (gaps, teleporting joints, drifting bones);
//! as text or, with `--json`, one JSON object ([`forewarn::recording::inspect::Report`]).

use std::path::PathBuf;

use forewarn::recording;
use forewarn::recording::inspect::{InspectSettings, inspect};

use super::recording_args::{LoadArgs, SegmentArgs};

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
