//! `forewarn fit`: recordings → model file (seed §4.2: reference, dense collection of Lock
//! `rrr` models, uncertainty), with a progress bar and an optional JSON report.
//!
//! Calls [`forewarn::recording::load`] per file, [`forewarn::fit::recordings::fit_recordings`]
//! and [`forewarn::model_file::save_with`]. A folder argument stands for the motion files in
//! it (`.amc`, `.bvh`, `.csv`, sorted by name); a folder without such files is read as a KTH
//! folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use forewarn::fit::recordings::{CycleSource, RecordingFitOptions, fit_recordings};
use forewarn::fit::rrr::{RrrPath, RrrSettings};
use forewarn::fit::{CollectionSettings, ReferenceSettings, StartMode, UncertaintySettings};
use forewarn::model_file::{Precision, save_with};
use forewarn::recording::{LoadOptions, load};

/// Arguments of `forewarn fit`.
#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Defaults are the seed paper's: R = 13, λ = 50, m = 2 frames, l = 4 s, k = 1 s.\n\n\
Examples:\n  forewarn fit synthetic.csv --out models/synthetic.fwm --report fit.json\n  \
forewarn fit ../shared/data/hdm05-grab-deposit/train/1 --subject bd --out models/hdm05-bd.fwm")]
pub struct Args {
    /// Recordings (files or folders), one person's repetitions of one task.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Output model file.
    #[arg(long)]
    pub out: PathBuf,
    /// Write a JSON report (models, frames, timings, peak memory) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Keep only recordings of this subject code (e.g. HDM05 `bd`).
    #[arg(long)]
    pub subject: Option<String>,
    /// Track index of the person to fit in multi-person recordings.
    #[arg(long, default_value_t = 0)]
    pub person: usize,
    /// Cycles: `auto` (the recording's cycle starts, else whole clip), `whole` (one clip = one
    /// cycle), `detect` (FFT low-pass + peak grouping on `--channel`, seed §4.2.1).
    #[arg(long, default_value = "auto", value_parser = ["auto", "whole", "detect"])]
    pub cycles: String,
    /// `--cycles detect`: the detection flags.
    #[command(flatten)]
    pub segment: super::recording_args::SegmentArgs,
    /// Explicit cycle start frames (comma-separated), applied to every recording.
    #[arg(long, value_delimiter = ',')]
    pub cycle_starts: Vec<usize>,
    /// Skip this many cycles at the start of each recording.
    #[arg(long, default_value_t = 0)]
    pub skip_cycles: usize,
    /// Use at most this many cycles.
    #[arg(long)]
    pub max_cycles: Option<usize>,
    /// Reference length in frames (default: the median cycle length).
    #[arg(long)]
    pub reference_len: Option<usize>,
    /// Keep every N-th frame (e.g. 2 turns 120 Hz into 60 Hz).
    #[arg(long, default_value_t = 1)]
    pub downsample: usize,
    /// ASF skeleton for AMC clips (default: found by name).
    #[arg(long)]
    pub asf: Option<PathBuf>,
    /// l: predictor window, seconds.
    #[arg(long, default_value_t = 4.0)]
    pub window_s: f64,
    /// k: horizon, seconds.
    #[arg(long, default_value_t = 1.0)]
    pub horizon_s: f64,
    /// m: one model every this many frames.
    #[arg(long, default_value_t = 2)]
    pub stride: usize,
    /// CP rank R.
    #[arg(long, default_value_t = 13)]
    pub rank: usize,
    /// Ridge penalty λ.
    #[arg(long, default_value_t = 50.0)]
    pub lambda: f64,
    /// Relative stopping threshold of the ALS.
    #[arg(long, default_value_t = 1e-5)]
    pub conv_thresh: f64,
    /// Maximum ALS sweeps per model.
    #[arg(long, default_value_t = 10_000)]
    pub max_sweeps: usize,
    /// ALS path: `fast` (moments) or `naive` (design matrices, slow).
    #[arg(long, default_value = "fast", value_parser = ["fast", "naive"])]
    pub path: String,
    /// Starts: `seeded` (every model from seeded N(0,1) factors) or `warm` (from the neighbour).
    #[arg(long, default_value = "seeded", value_parser = ["seeded", "warm"])]
    pub start: String,
    /// Models per warm-start chunk.
    #[arg(long, default_value_t = 16)]
    pub warm_chunk: usize,
    /// Random seed (factor starts, Monte-Carlo and Gibbs draws).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Uncertainty: `closed-form`, `monte-carlo` (the seed's ensemble) or `posterior` (rrrBayes).
    #[arg(long, default_value = "closed-form", value_parser = ["closed-form", "monte-carlo", "posterior"])]
    pub uncertainty: String,
    /// Ensemble size for `--uncertainty monte-carlo`.
    #[arg(long, default_value_t = 1000)]
    pub copies: usize,
    /// Gibbs samples per model for `--uncertainty posterior`.
    #[arg(long, default_value_t = 1000)]
    pub posterior_samples: usize,
    /// Storage precision of the per-model arrays: `f32` or `f64`.
    #[arg(long, default_value = "f32", value_parser = ["f32", "f64"])]
    pub precision: String,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

impl Args {
    /// A canonical, path-free summary of the fitting parameters (stored in the model).
    pub fn settings_text(&self) -> String {
        format!(
            "person={} cycles={} cycle_starts={:?} skip_cycles={} max_cycles={:?} reference_len={:?} downsample={} \
             window_s={} horizon_s={} stride={} rank={} lambda={} conv_thresh={} max_sweeps={} path={} start={} \
             warm_chunk={} seed={} uncertainty={} copies={} posterior_samples={} precision={}",
            self.person,
            self.cycles,
            self.cycle_starts,
            self.skip_cycles,
            self.max_cycles,
            self.reference_len,
            self.downsample,
            self.window_s,
            self.horizon_s,
            self.stride,
            self.rank,
            self.lambda,
            self.conv_thresh,
            self.max_sweeps,
            self.path,
            self.start,
            self.warm_chunk,
            self.seed,
            self.uncertainty,
            self.copies,
            self.posterior_samples,
            self.precision
        )
    }

    /// Fit options for a given (downsampled) frame rate.
    pub fn options(&self, rate_hz: f64, names: Vec<String>) -> anyhow::Result<RecordingFitOptions> {
        let mut c = CollectionSettings::from_seconds(self.window_s, self.horizon_s, rate_hz, self.stride)?;
        c.rrr = RrrSettings {
            rank: self.rank,
            lambda: self.lambda,
            conv_thresh: self.conv_thresh,
            max_sweeps: self.max_sweeps,
            anneal_iter: 0,
            path: if self.path == "naive" { RrrPath::Naive } else { RrrPath::Fast },
        };
        c.start = match self.start.as_str() {
            "warm" => StartMode::WarmStart { seed: self.seed, chunk: self.warm_chunk },
            _ => StartMode::Seeded { seed: self.seed },
        };
        c.uncertainty = match self.uncertainty.as_str() {
            "monte-carlo" => UncertaintySettings::MonteCarlo { copies: self.copies, seed: self.seed },
            "posterior" => UncertaintySettings::Posterior { samples: self.posterior_samples, seed: self.seed },
            _ => UncertaintySettings::ClosedForm,
        };
        Ok(RecordingFitOptions {
            person: self.person,
            cycles: if !self.cycle_starts.is_empty() {
                CycleSource::Starts(self.cycle_starts.clone())
            } else if self.cycles == "whole" {
                CycleSource::Whole
            } else if self.cycles == "detect" {
                CycleSource::Detect(self.segment.settings()?)
            } else {
                CycleSource::Auto
            },
            skip_cycles: self.skip_cycles,
            max_cycles: self.max_cycles,
            downsample: self.downsample,
            reference: ReferenceSettings { length: self.reference_len },
            collection: c,
            names,
            settings_text: self.settings_text(),
        })
    }

    /// Storage precision.
    pub fn precision(&self) -> Precision {
        if self.precision == "f64" { Precision::F64 } else { Precision::F32 }
    }
}

/// Expands folders of motion files (sorted); other paths pass through.
fn expand(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    let ext = f.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
                    matches!(ext.as_deref(), Some("amc" | "bvh"))
                        || (ext.as_deref() == Some("csv")
                            && !f.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with("_pose_saved.csv")))
                })
                .collect();
            files.sort();
            if files.is_empty() {
                out.push(p.clone()); // a KTH folder
            } else {
                out.extend(files);
            }
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Peak resident memory of this process (VmHWM), kB; `None` where /proc is not available.
pub fn peak_memory_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse().ok())
}

/// Entry point.
pub fn run(a: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let files = expand(&a.recordings)?;
    let opts = LoadOptions { asf: a.asf.clone(), ..Default::default() };
    let mut recs = Vec::new();
    let mut names = Vec::new();
    for f in &files {
        let r = load(f, &opts).with_context(|| format!("loading {}", f.display()))?;
        if let Some(s) = &a.subject
            && r.subject.as_deref() != Some(s.as_str())
        {
            continue;
        }
        names.push(f.display().to_string());
        recs.push(r);
    }
    if recs.is_empty() {
        anyhow::bail!(
            "no recordings to fit{}",
            a.subject.as_ref().map(|s| format!(" (none has subject {s:?})")).unwrap_or_default()
        );
    }
    let rate = recs[0].rate_hz / a.downsample.max(1) as f64;
    let mut o = a.options(rate, names)?;
    let bar = progress_bar(!a.no_progress);
    if let Some(b) = &bar {
        let b = b.clone();
        o.collection.progress = forewarn::fit::Progress::new(move |done, total| {
            b.set_length(total as u64);
            b.set_position(done as u64);
        });
    }
    let t_fit = Instant::now();
    let fitted = fit_recordings(&recs, &o);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let (model, stats) = fitted?;
    let fit_s = t_fit.elapsed().as_secs_f64();
    save_with(&a.out, &model, a.precision()).with_context(|| format!("writing {}", a.out.display()))?;
    let bytes = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    let total_s = t0.elapsed().as_secs_f64();
    tracing::info!(
        out = %a.out.display(),
        models = model.models.len(),
        reference_frames = model.reference_len(),
        seconds = format!("{total_s:.2}"),
        bytes,
        "wrote model"
    );
    if stats.not_converged > 0 {
        tracing::warn!(models = stats.not_converged, max_sweeps = a.max_sweeps, "fits stopped at the sweep limit");
    }
    if let Some(rp) = &a.report {
        let report = serde_json::json!({
            "out": a.out.display().to_string(),
            "file_bytes": bytes,
            "recordings": model.provenance.recordings,
            "cycles_used": model.cycles_used,
            "rate_hz": model.rate_hz,
            "models": model.models.len(),
            "reference_frames": model.reference_len(),
            "extended_frames": model.extended_len(),
            "window_frames": model.window,
            "horizon_frames": model.horizon,
            "stride": model.stride,
            "rank": model.rank,
            "lambda": model.lambda,
            "uncertainty": format!("{:?}", model.uncertainty),
            "threads": rayon::current_num_threads(),
            "seconds_total": total_s,
            "seconds_fit": fit_s,
            "seconds_per_model": fit_s / model.models.len().max(1) as f64,
            "sweeps_total": stats.sweeps_total,
            "sweeps_per_model": stats.sweeps_total as f64 / model.models.len().max(1) as f64,
            "not_converged": stats.not_converged,
            "peak_memory_kb": peak_memory_kb(),
            "settings": model.provenance.settings,
        });
        write_json(rp, &report)?;
    }
    Ok(())
}

fn write_json(path: &Path, v: &serde_json::Value) -> anyhow::Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    std::fs::write(path, serde_json::to_string_pretty(v)? + "\n").with_context(|| format!("writing {}", path.display()))
}

/// The fit's progress bar on stderr (`None` with `--no-progress`).
fn progress_bar(on: bool) -> Option<indicatif::ProgressBar> {
    if !on {
        return None;
    }
    let b = indicatif::ProgressBar::new(0);
    b.set_style(
        indicatif::ProgressStyle::with_template("fit {bar:40} {pos}/{len} models  {elapsed} (eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(b)
}
