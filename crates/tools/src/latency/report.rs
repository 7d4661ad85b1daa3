//! Reporting for `forewarn latency`: per-mode records, the flat-memory check, the human table
//! and the histogram picture.
//!
//! Input → output: the roles' results ([`super::SubResult`], [`super::SidecarResult`],
//! [`super::PubResult`]) and RSS samples → a [`ModeReport`] per mode, a text table, a JSON file
//! and a PNG (latency by percentile, log scale, end to end against the floor per mode).
//! Called by `src/cli/latency.rs` once per run; cost is negligible next to the run.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{PubResult, SidecarResult, SubResult};

/// One RSS sample of the sidecar process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RssSample {
    /// Seconds since the mode started.
    pub t_s: f64,
    /// Resident set size, KiB.
    pub rss_kib: u64,
}

/// Resident set size of process `pid` in KiB, from `/proc/<pid>/status` (`VmRSS`).
pub fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The flat-memory verdict over a run's RSS samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemoryCheck {
    /// Samples taken.
    pub samples: usize,
    /// Mean RSS of the first quarter after the first 10 % of the run, KiB.
    pub early_kib: f64,
    /// Mean RSS of the last quarter, KiB.
    pub late_kib: f64,
    /// Largest RSS seen, KiB.
    pub max_kib: u64,
    /// Least-squares slope over the samples after the first 10 %, KiB per minute.
    pub slope_kib_per_min: f64,
    /// Growth (late − early) at most 256 KiB and 1 %.
    pub flat: bool,
}

/// Judges whether RSS stayed flat. `None` with fewer than 8 samples.
pub fn memory_check(s: &[RssSample]) -> Option<MemoryCheck> {
    if s.len() < 8 {
        return None;
    }
    let skip = s.len() / 10;
    let body = s.get(skip..)?;
    let q = (body.len() / 4).max(1);
    let mean = |xs: &[RssSample]| xs.iter().map(|x| x.rss_kib as f64).sum::<f64>() / xs.len().max(1) as f64;
    let early = mean(body.get(..q)?);
    let late = mean(body.get(body.len() - q..)?);
    let n = body.len() as f64;
    let mt = body.iter().map(|x| x.t_s).sum::<f64>() / n;
    let mr = mean(body);
    let sxy: f64 = body.iter().map(|x| (x.t_s - mt) * (x.rss_kib as f64 - mr)).sum();
    let sxx: f64 = body.iter().map(|x| (x.t_s - mt).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx * 60.0 } else { 0.0 };
    let growth = late - early;
    Some(MemoryCheck {
        samples: s.len(),
        early_kib: early,
        late_kib: late,
        max_kib: s.iter().map(|x| x.rss_kib).max().unwrap_or(0),
        slope_kib_per_min: slope,
        flat: growth <= 256.0 && growth <= 0.01 * early,
    })
}

/// Everything measured for one mode, as written to `--json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeReport {
    /// Mode label, e.g. `iceoryx2/event/60Hz`.
    pub mode: String,
    /// Transport (`iceoryx2` or `unix-socket`).
    pub transport: String,
    /// Wake-up (`event` or `busy`).
    pub wake: String,
    /// Rate, Hz (absent = flat out).
    pub rate_hz: Option<f64>,
    /// Per-frame compute in the sidecar role.
    pub compute: String,
    /// End to end (pose stamp → flags received), µs.
    pub p50_us: f64,
    /// 90th percentile, µs.
    pub p90_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// End-to-end frames measured (after warm-up).
    pub frames: u64,
    /// End-to-end frames sent but never answered.
    pub lost: u64,
    /// Floor frames sent but never answered.
    pub floor_lost: u64,
    /// Answers duplicated or out of order (both streams).
    pub duplicates: u64,
    /// Transport floor (same processes, same payloads, no compute), median, µs.
    pub floor_p50_us: f64,
    /// Floor 99th percentile, µs.
    pub floor_p99_us: f64,
    /// Floor 99.9th percentile, µs.
    pub floor_p999_us: f64,
    /// End-to-end median ÷ floor median.
    pub ratio_p50: f64,
    /// End-to-end p99 ÷ floor p99.
    pub ratio_p99: f64,
    /// Sidecar compute (`HazardFlags::compute_ns`) median, µs.
    pub compute_p50_us: f64,
    /// Sidecar compute 99.9th percentile, µs.
    pub compute_p999_us: f64,
    /// Heap allocations per answered message in the whole sidecar process, steady state.
    pub allocations_per_frame: f64,
    /// Bytes allocated per answered message, steady state.
    pub alloc_bytes_per_frame: f64,
    /// Background busy threads.
    pub load_threads: usize,
    /// Wall time of the mode, s.
    pub seconds: f64,
    /// Sidecar RSS over the run.
    pub memory: Option<MemoryCheck>,
    /// Sidecar RSS samples.
    pub rss: Vec<RssSample>,
    /// Recorded end-to-end histogram (value ns, count), for the picture.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub e2e_hist: Vec<(u64, u64)>,
    /// Recorded floor histogram (value ns, count).
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub floor_hist: Vec<(u64, u64)>,
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { f64::NAN } else { a as f64 / b as f64 }
}

impl ModeReport {
    /// Assembles the record of one mode.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        spec: &super::RunSpec,
        p: &PubResult,
        s: &SidecarResult,
        r: &SubResult,
        load_threads: usize,
        seconds: f64,
        rss: Vec<RssSample>,
    ) -> Self {
        ModeReport {
            mode: spec.label(),
            transport: match spec.transport {
                super::Transport::Iceoryx2 => "iceoryx2".into(),
                super::Transport::UnixSocket => "unix-socket".into(),
            },
            wake: match spec.wake {
                super::Wake::Event => "event".into(),
                super::Wake::Busy => "busy".into(),
                super::Wake::Hybrid => "hybrid".into(),
            },
            rate_hz: spec.rate_hz,
            compute: s.compute.clone(),
            p50_us: us(r.e2e.p50_ns),
            p90_us: us(r.e2e.p90_ns),
            p99_us: us(r.e2e.p99_ns),
            p999_us: us(r.e2e.p999_ns),
            max_us: us(r.e2e.max_ns),
            frames: r.e2e.count,
            lost: p.e2e_sent.saturating_sub(r.e2e_received),
            floor_lost: p.floor_sent.saturating_sub(r.floor_received),
            duplicates: r.duplicates_or_reordered,
            floor_p50_us: us(r.floor.p50_ns),
            floor_p99_us: us(r.floor.p99_ns),
            floor_p999_us: us(r.floor.p999_ns),
            ratio_p50: ratio(r.e2e.p50_ns, r.floor.p50_ns),
            ratio_p99: ratio(r.e2e.p99_ns, r.floor.p99_ns),
            compute_p50_us: us(r.compute.p50_ns),
            compute_p999_us: us(r.compute.p999_ns),
            allocations_per_frame: s.allocations_per_frame(),
            alloc_bytes_per_frame: if s.steady_answered == 0 {
                0.0
            } else {
                s.steady_alloc_bytes as f64 / s.steady_answered as f64
            },
            load_threads,
            seconds,
            memory: super::report::memory_check(&rss),
            rss,
            e2e_hist: r.e2e_hist.clone(),
            floor_hist: r.floor_hist.clone(),
        }
    }
}

/// The human table.
pub fn table(rows: &[ModeReport]) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<28} {:>7} {:>7} {:>7} {:>8} {:>8} | {:>7} {:>7} {:>6} | {:>7} {:>8} | {:>6} {:>5} {:>7}\n",
        "mode",
        "p50µs",
        "p90µs",
        "p99µs",
        "p99.9µs",
        "maxµs",
        "flr50",
        "flr99",
        "×p50",
        "cmp50",
        "cmp99.9",
        "frames",
        "lost",
        "alloc/f"
    ));
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:>7.1} {:>7.1} {:>7.1} {:>8.1} {:>8.1} | {:>7.1} {:>7.1} {:>6.2} | {:>7.2} {:>8.2} | {:>6} {:>5} {:>7.2}\n",
            r.mode,
            r.p50_us,
            r.p90_us,
            r.p99_us,
            r.p999_us,
            r.max_us,
            r.floor_p50_us,
            r.floor_p99_us,
            r.ratio_p50,
            r.compute_p50_us,
            r.compute_p999_us,
            r.frames,
            r.lost + r.floor_lost,
            r.allocations_per_frame
        ));
    }
    s
}

fn percentile_curve(hist: &[(u64, u64)]) -> Vec<(f64, f64)> {
    // x = log10(1 / (1 − q)) (0 = p0, 1 = p90, 2 = p99, 3 = p99.9), y = latency µs.
    let total: u64 = hist.iter().map(|h| h.1).sum();
    let mut acc = 0u64;
    let mut out = Vec::with_capacity(hist.len());
    for &(v, c) in hist {
        acc += c;
        let q = acc as f64 / total.max(1) as f64;
        let x = if q >= 1.0 { (total as f64).log10() } else { (1.0 / (1.0 - q)).log10() };
        out.push((x, v as f64 / 1000.0));
    }
    out
}

/// Registers a TrueType font with plotters once (shared with the eval figures); false when none
/// is found (the pictures are then drawn without text).
fn font_available() -> bool {
    crate::eval::plot::ensure_font()
}

/// Draws the percentile distribution of every mode (end to end solid, floor dashed-light) into a
/// PNG: one panel per mode, x = percentile on a log(1/(1−q)) axis, y = latency µs (log).
///
/// # Errors
/// When the file cannot be written.
pub fn picture(rows: &[ModeReport], path: &Path) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let text = font_available();
    let n = rows.len().max(1);
    let cols = if n > 1 { 2 } else { 1 };
    let nrows = n.div_ceil(cols);
    let root = BitMapBackend::new(path, (640 * cols as u32, 360 * nrows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let panels = root.split_evenly((nrows, cols));
    for (r, area) in rows.iter().zip(panels.iter()) {
        let e2e = percentile_curve(&r.e2e_hist);
        let floor = percentile_curve(&r.floor_hist);
        let ymax = e2e.iter().chain(floor.iter()).map(|p| p.1).fold(1.0f64, f64::max) * 1.5;
        let ymin = e2e.iter().chain(floor.iter()).map(|p| p.1).fold(ymax, f64::min).max(0.05) * 0.7;
        let xmax = e2e.iter().chain(floor.iter()).map(|p| p.0).fold(3.0f64, f64::max);
        let mut b = ChartBuilder::on(area);
        b.margin(12);
        if text {
            b.caption(
                format!("{}: end to end (red) p99 {:.0} µs, floor (blue) p99 {:.0} µs", r.mode, r.p99_us, r.floor_p99_us),
                ("sans-serif", 16),
            )
            .x_label_area_size(30)
            .y_label_area_size(50);
        }
        let mut chart = b.build_cartesian_2d(0f64..xmax, (ymin..ymax).log_scale()).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("percentile (0=p0, 1=p90, 2=p99, 3=p99.9)")
                .y_desc("µs")
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        } else {
            chart
                .configure_mesh()
                .disable_x_mesh()
                .disable_y_mesh()
                .x_labels(0)
                .y_labels(0)
                .draw()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
        chart.draw_series(LineSeries::new(floor, BLUE.mix(0.8).stroke_width(2))).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        chart.draw_series(LineSeries::new(e2e, RED.stroke_width(2))).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growing_rss_is_not_flat_and_steady_rss_is() {
        let steady: Vec<_> = (0..60).map(|i| RssSample { t_s: i as f64, rss_kib: 20_000 + (i % 3) }).collect();
        let m = memory_check(&steady).unwrap();
        assert!(m.flat, "{m:?}");
        assert!(m.slope_kib_per_min.abs() < 5.0);
        let leak: Vec<_> = (0..60).map(|i| RssSample { t_s: i as f64, rss_kib: 20_000 + 40 * i }).collect();
        let m = memory_check(&leak).unwrap();
        assert!(!m.flat, "{m:?}");
        assert!((m.slope_kib_per_min - 2400.0).abs() < 1.0);
        assert!(memory_check(&leak[..4]).is_none());
    }

    #[test]
    fn own_rss_is_readable() {
        let kib = rss_kib(std::process::id()).unwrap();
        assert!(kib > 100);
    }

    #[test]
    fn percentile_curve_is_monotone_and_ends_at_the_max() {
        let h = vec![(1000, 50), (2000, 40), (5000, 9), (90_000, 1)];
        let c = percentile_curve(&h);
        assert!(c.windows(2).all(|w| w[1].0 >= w[0].0 && w[1].1 >= w[0].1));
        assert_eq!(c.last().unwrap().1, 90.0);
        assert!((c[1].0 - 1.0).abs() < 1e-9); // 90 % → x = 1
    }
}
