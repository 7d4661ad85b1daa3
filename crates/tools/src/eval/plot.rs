//! PNG figures for `eval --report`: boxplots (seed Figs. 10–11) and a predicted-vs-true
//! trajectory with its uncertainty band (seed Figs. 6–7).
//!
//! Input → output: numbers → PNG files (plotters' bitmap backend). Called by the `eval`
//! command. Text needs a font: plotters is built with `ab_glyph` (pure Rust, no system font
//! library), and [`ensure_font`] registers the first TrueType file found at
//! `$FOREWARN_FONT` or a few usual system paths (DejaVu Sans, Liberation Sans, Arial). With no
//! font found the figures are drawn without any text (axes and data only) and the Markdown
//! carries the labels. Cost: a few ms per figure; allocates.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

/// Usual places of a sans-serif TrueType font.
pub const FONT_CANDIDATES: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers a font for plotters' "sans-serif" family once; returns whether text can be drawn.
pub fn ensure_font() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let mut paths: Vec<String> = Vec::new();
        if let Ok(p) = std::env::var("FOREWARN_FONT") {
            paths.push(p);
        }
        paths.extend(FONT_CANDIDATES.iter().map(|s| s.to_string()));
        for p in paths {
            if let Ok(bytes) = std::fs::read(&p) {
                let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, leaked).is_ok() {
                    tracing::debug!(font = %p, "figure font");
                    return true;
                }
            }
        }
        tracing::warn!("no TrueType font found (set FOREWARN_FONT): figures are drawn without text");
        false
    })
}

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// Boxplots of `groups` (label, values) side by side; `y_label` names the unit.
pub fn boxplot(path: &Path, title: &str, y_label: &str, groups: &[(String, Vec<f64>)]) -> PlotResult {
    let text = ensure_font();
    let root = BitMapBackend::new(path, (960, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let vals: Vec<f64> = groups.iter().flat_map(|g| g.1.iter().copied()).filter(|x| x.is_finite()).collect();
    let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) };
    let pad = 0.05 * (hi - lo);
    let labels: Vec<&str> = groups.iter().map(|g| g.0.as_str()).collect();
    let mut b = ChartBuilder::on(&root);
    b.margin(15);
    if text {
        b.caption(title, ("sans-serif", 22)).x_label_area_size(60).y_label_area_size(60);
    } else {
        b.x_label_area_size(10).y_label_area_size(10);
    }
    let mut chart = b.build_cartesian_2d(labels[..].into_segmented(), (lo - pad) as f32..(hi + pad) as f32)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(WHITE);
    let seg = |v: &SegmentValue<&&str>| match v {
        SegmentValue::CenterOf(s) | SegmentValue::Exact(s) => s.to_string(),
        SegmentValue::Last => String::new(),
    };
    if text {
        // every box labelled (plotters thins segment labels by default); smaller type for many
        let size = if groups.len() > 8 { 10 } else { 13 };
        mesh.y_desc(y_label).label_style(("sans-serif", size)).x_labels(groups.len() + 1).x_label_formatter(&seg);
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw()?;
    let quartiles: Vec<Option<Quartiles>> = groups
        .iter()
        .map(|g| {
            let v: Vec<f64> = g.1.iter().copied().filter(|x| x.is_finite()).collect();
            if v.is_empty() { None } else { Some(Quartiles::new(&v)) }
        })
        .collect();
    chart.draw_series(
        labels
            .iter()
            .zip(&quartiles)
            .filter_map(|(l, q)| q.as_ref().map(|q| Boxplot::new_vertical(SegmentValue::CenterOf(l), q).width(30))),
    )?;
    root.present()?;
    Ok(())
}

/// One coordinate over time: truth (black), prediction (orange) and its ±1, 2, 3 σ band (greys).
pub fn trajectory(path: &Path, title: &str, y_label: &str, t: &[f64], truth: &[f64], pred: &[f64], sigma: &[f64]) -> PlotResult {
    let text = ensure_font();
    let root = BitMapBackend::new(path, (960, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = t.len().min(truth.len()).min(pred.len()).min(sigma.len());
    if n < 2 {
        root.present()?;
        return Ok(());
    }
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for i in 0..n {
        lo = lo.min(truth[i]).min(pred[i] - 3.0 * sigma[i]);
        hi = hi.max(truth[i]).max(pred[i] + 3.0 * sigma[i]);
    }
    let mut b = ChartBuilder::on(&root);
    b.margin(15);
    if text {
        b.caption(title, ("sans-serif", 22)).x_label_area_size(45).y_label_area_size(60);
    }
    let mut chart = b.build_cartesian_2d(t[0]..t[n - 1], lo..hi)?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("time (s)").y_desc(y_label);
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw()?;
    for (z, shade) in [(3.0, 225u8), (2.0, 200), (1.0, 170)] {
        let mut poly: Vec<(f64, f64)> = (0..n).map(|i| (t[i], pred[i] + z * sigma[i])).collect();
        poly.extend((0..n).rev().map(|i| (t[i], pred[i] - z * sigma[i])));
        chart.draw_series(std::iter::once(Polygon::new(poly, RGBColor(shade, shade, shade).filled())))?;
    }
    chart.draw_series(LineSeries::new((0..n).map(|i| (t[i], truth[i])), BLACK.stroke_width(2)))?;
    chart.draw_series(LineSeries::new((0..n).map(|i| (t[i], pred[i])), RGBColor(230, 120, 0).stroke_width(2)))?;
    root.present()?;
    Ok(())
}
