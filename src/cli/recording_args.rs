//! Flags for reading recordings: how to read one ([`LoadArgs`], `inspect-recording`) and how
//! to find its cycles ([`SegmentArgs`], `inspect-recording` and `fit --cycles detect`). A
//! module of flags, not a subcommand: the two commands share it and neither imports the other.

use std::path::PathBuf;

use anyhow::Context;
use forewarn::recording::LoadOptions;
use forewarn::recording::segment::{SegmentSettings, parse_channel};

/// How to read a recording (flatten it with `#[command(flatten)]`).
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
