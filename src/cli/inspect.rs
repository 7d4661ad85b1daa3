//! `forewarn inspect MODEL`: a readable summary of a model file (or `--json`).
//!
//! Calls [`forewarn::model_file::load`] (every check of the loader runs, so a damaged file
//! gives its named error) and prints the header, the reference, and statistics of the
//! collection (objectives, sweeps, coefficient norms, spreads in radians and metres).

use std::path::PathBuf;

use anyhow::Context;
use forewarn::model::Model;
use forewarn::skeleton::{JOINT_NAMES, NUM_JOINTS};

/// Arguments of `forewarn inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model file.
    pub model: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn stats(v: impl Iterator<Item = f64>) -> (f64, f64, f64) {
    let mut xs: Vec<f64> = v.collect();
    xs.sort_by(|a, b| a.total_cmp(b));
    if xs.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    (xs[0], xs[xs.len() / 2], xs[xs.len() - 1])
}

/// The summary as JSON.
pub fn summary(m: &Model, bytes: u64) -> serde_json::Value {
    let h = m.horizon;
    let last = h.saturating_sub(1);
    let per_joint: Vec<serde_json::Value> = (0..NUM_JOINTS)
        .map(|j| {
            let (lo, med, hi) = stats(m.models.iter().map(|r| r.sigma_m[last * NUM_JOINTS + j]));
            let (_, first, _) = stats(m.models.iter().map(|r| r.sigma_m[j]));
            serde_json::json!({"joint": JOINT_NAMES[j], "sigma_m_first_step_median": first,
                "sigma_m_last_step_min": lo, "sigma_m_last_step_median": med, "sigma_m_last_step_max": hi})
        })
        .collect();
    let (omin, omed, omax) = stats(m.models.iter().map(|r| r.objective));
    let (smin, smed, smax) = stats(m.models.iter().map(|r| r.sweeps as f64));
    let (bmin, bmed, bmax) = stats(m.models.iter().map(|r| r.b.iter().map(|x| x * x).sum::<f64>().sqrt()));
    serde_json::json!({
        "file_bytes": bytes,
        "skeleton": m.skeleton,
        "rate_hz": m.rate_hz,
        "window_frames": m.window, "window_s": m.window as f64 / m.rate_hz,
        "horizon_frames": m.horizon, "horizon_s": m.horizon as f64 / m.rate_hz,
        "stride": m.stride, "rank": m.rank, "lambda": m.lambda,
        "reference_frames": m.reference_len(), "extended_frames": m.extended_len(),
        "cycle_s": m.reference_len() as f64 / m.rate_hz,
        "cycles_used": m.cycles_used,
        "bone_lengths_m": m.bone_lengths,
        "models": m.models.len(),
        "uncertainty": format!("{:?}", m.uncertainty),
        "objective": {"min": omin, "median": omed, "max": omax},
        "sweeps": {"min": smin, "median": smed, "max": smax},
        "b_frobenius": {"min": bmin, "median": bmed, "max": bmax},
        "sigma_m_per_joint": per_joint,
        "provenance": m.provenance,
    })
}

/// Entry point.
pub fn run(a: Args) -> anyhow::Result<()> {
    let m = forewarn::model_file::load(&a.model).with_context(|| format!("reading {}", a.model.display()))?;
    let bytes = std::fs::metadata(&a.model).map(|x| x.len()).unwrap_or(0);
    let s = summary(&m, bytes);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("{}  ({} bytes, format v{})", a.model.display(), bytes, forewarn::model_file::FORMAT_VERSION);
    println!("  skeleton      {}", m.skeleton);
    println!(
        "  rate          {} Hz; l = {} frames ({:.2} s), k = {} frames ({:.2} s), m = {}",
        m.rate_hz,
        m.window,
        m.window as f64 / m.rate_hz,
        m.horizon,
        m.horizon as f64 / m.rate_hz,
        m.stride
    );
    println!("  regression    R = {}, λ = {}, {} models, uncertainty {:?}", m.rank, m.lambda, m.models.len(), m.uncertainty);
    println!(
        "  reference     {} frames ({:.2} s) from {} cycles; extended {} frames",
        m.reference_len(),
        m.reference_len() as f64 / m.rate_hz,
        m.cycles_used,
        m.extended_len()
    );
    println!(
        "  bones (m)     {}",
        (0..NUM_JOINTS).map(|j| format!("{} {:.3}", JOINT_NAMES[j], m.bone_lengths[j])).collect::<Vec<_>>().join(", ")
    );
    let o = &s["objective"];
    let sw = &s["sweeps"];
    println!(
        "  objective     min {:.4} median {:.4} max {:.4}; sweeps min {} median {} max {}",
        o["min"].as_f64().unwrap_or(f64::NAN),
        o["median"].as_f64().unwrap_or(f64::NAN),
        o["max"].as_f64().unwrap_or(f64::NAN),
        sw["min"],
        sw["median"],
        sw["max"]
    );
    println!("  1-σ radius (m) per joint, first step median / last step median (max):");
    for j in &s["sigma_m_per_joint"].as_array().cloned().unwrap_or_default() {
        println!(
            "    {:<11} {:.4} / {:.4} ({:.4})",
            j["joint"].as_str().unwrap_or(""),
            j["sigma_m_first_step_median"].as_f64().unwrap_or(f64::NAN),
            j["sigma_m_last_step_median"].as_f64().unwrap_or(f64::NAN),
            j["sigma_m_last_step_max"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!(
        "  provenance    {} recording(s){}, forewarn {}",
        m.provenance.recordings.len(),
        if m.provenance.synthetic { " (synthetic)" } else { "" },
        m.provenance.forewarn_version
    );
    for r in &m.provenance.recordings {
        println!("    {r}");
    }
    println!("  settings      {}", m.provenance.settings);
    Ok(())
}
