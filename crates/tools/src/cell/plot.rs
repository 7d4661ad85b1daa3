//! PNG figures of `forewarn cell --report` and of the demo: the robot's speed scale and the
//! person's separation over time, one line per pipeline (or demo round), for one scenario;
//! throughput against contacts per pipeline.
//!
//! Input → output: trace rows and pipeline summaries → PNG files (plotters' bitmap backend,
//! text through [`crate::eval::plot::ensure_font`], none without a font). Cost: a few ms per
//! figure; allocates.

use std::path::Path;

use plotters::prelude::*;

use super::sim::TraceRow;
use crate::eval::plot::ensure_font;

/// One sample of [`timeline`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelinePoint {
    /// Time, s.
    pub t_s: f64,
    /// Speed scale (1 = full speed, 0 = STOP).
    pub speed_scale: f64,
    /// Separation, m (NaN: none).
    pub separation_m: f64,
    /// Contact with a moving link (drawn as a dot).
    pub contact: bool,
}

impl From<&TraceRow> for TimelinePoint {
    fn from(r: &TraceRow) -> Self {
        TimelinePoint { t_s: r.t_s, speed_scale: r.speed_scale, separation_m: r.separation_m, contact: r.contact_moving }
    }
}

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// Colour of the i-th pipeline.
pub fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(200, 40, 40),
        RGBColor(230, 140, 0),
        RGBColor(30, 110, 200),
        RGBColor(40, 150, 60),
        RGBColor(120, 60, 160),
        RGBColor(90, 90, 90),
    ];
    C[i % C.len()]
}

/// Two panels over time: the speed scale (top) and a separation (bottom, labelled `sep_label`;
/// dots: contact with a moving link), one colour per series (`series`: name and its points).
pub fn timeline(path: &Path, title: &str, sep_label: &str, series: &[(String, Vec<TimelinePoint>)]) -> PlotResult {
    let text = ensure_font();
    let root = BitMapBackend::new(path, (1100, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let t_max = series.iter().flat_map(|(_, r)| r.last().map(|x| x.t_s)).fold(1.0, f64::max);
    let t_min = series.iter().flat_map(|(_, r)| r.first().map(|x| x.t_s)).fold(f64::INFINITY, f64::min).min(t_max - 1e-3);
    let t_min = if t_min.is_finite() { t_min } else { 0.0 };
    let sep_max =
        series.iter().flat_map(|(_, r)| r.iter().map(|x| x.separation_m)).filter(|v| v.is_finite()).fold(0.5, f64::max).min(3.0);
    let (top, bottom) = root.split_vertically(340);
    let mut b = ChartBuilder::on(&top);
    b.margin(12);
    if text {
        b.caption(title, ("sans-serif", 18)).x_label_area_size(30).y_label_area_size(55);
    }
    let mut c = b.build_cartesian_2d(t_min..t_max, -0.05f64..1.05)?;
    if text {
        c.configure_mesh().y_desc("speed scale").label_style(("sans-serif", 12)).draw()?;
    } else {
        c.configure_mesh().disable_x_axis().disable_y_axis().draw()?;
    }
    for (i, (name, rows)) in series.iter().enumerate() {
        let col = colour(i);
        let s = c.draw_series(LineSeries::new(rows.iter().map(|r| (r.t_s, r.speed_scale)), col.stroke_width(2)))?;
        if text {
            s.label(name.clone()).legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col.stroke_width(3)));
        }
    }
    if text {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()?;
    }
    let mut b = ChartBuilder::on(&bottom);
    b.margin(12);
    if text {
        b.x_label_area_size(35).y_label_area_size(55);
    }
    let mut c = b.build_cartesian_2d(t_min..t_max, -0.1f64..sep_max * 1.05)?;
    if text {
        c.configure_mesh().x_desc("time (s)").y_desc(sep_label).label_style(("sans-serif", 12)).draw()?;
    } else {
        c.configure_mesh().disable_x_axis().disable_y_axis().draw()?;
    }
    c.draw_series(LineSeries::new([(t_min, 0.0), (t_max, 0.0)], BLACK.mix(0.5)))?;
    for (i, (_, rows)) in series.iter().enumerate() {
        let col = colour(i);
        c.draw_series(LineSeries::new(
            rows.iter().filter(|r| r.separation_m.is_finite()).map(|r| (r.t_s, r.separation_m.min(sep_max * 1.05))),
            col.stroke_width(2),
        ))?;
        c.draw_series(
            rows.iter().filter(|r| r.contact).map(|r| Circle::new((r.t_s, r.separation_m.max(-0.09)), 4, col.filled())),
        )?;
    }
    root.present()?;
    Ok(())
}

/// Throughput (x) against contacts while the robot moves (y), one labelled point per pipeline
/// (`points`: name, throughput ratio, contact frames).
pub fn tradeoff(path: &Path, title: &str, points: &[(String, f64, u64)]) -> PlotResult {
    let text = ensure_font();
    let root = BitMapBackend::new(path, (800, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let y_max = points.iter().map(|p| p.2).max().unwrap_or(0).max(1) as f64 * 1.2;
    let mut b = ChartBuilder::on(&root);
    b.margin(20);
    if text {
        b.caption(title, ("sans-serif", 18)).x_label_area_size(40).y_label_area_size(60);
    }
    let mut c = b.build_cartesian_2d(0f64..1.05, -0.05 * y_max..y_max)?;
    if text {
        c.configure_mesh()
            .x_desc("throughput (plan time executed / time elapsed)")
            .y_desc("contact frames while the robot moves")
            .label_style(("sans-serif", 12))
            .draw()?;
    } else {
        c.configure_mesh().disable_x_axis().disable_y_axis().draw()?;
    }
    for (i, (name, x, y)) in points.iter().enumerate() {
        let col = colour(i);
        c.draw_series(std::iter::once(Circle::new((*x, *y as f64), 7, col.filled())))?;
        if text {
            c.draw_series(std::iter::once(Text::new(
                format!("{name} ({x:.3}, {y})"),
                ((*x + 0.02).min(0.75), *y as f64 + 0.05 * y_max * (1.0 + i as f64)),
                ("sans-serif", 14).into_font().color(&col),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}
