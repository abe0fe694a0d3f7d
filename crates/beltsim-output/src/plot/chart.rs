//! A chart of curves on one drawing area, whatever the backend: lines through markers, error
//! bars (mean ± standard error), axes with ticks and a light grid, and a legend placed in the
//! emptiest corner.

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{self, Marker};
use super::Curve;

/// Error of a drawing backend as text (their error types are generic and not `Sync`).
pub(super) fn backend<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// `[lo, hi]` of the finite values of `v`, padded by 5%; `(0, 1)` when there are none.
pub(super) fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if (hi - lo).abs() < 1e-300 {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// The finite `(x, y, err)` points of a curve, the error 0 where it is not finite.
fn points(c: &Curve) -> Vec<(f64, f64, f64)> {
    c.x.iter()
        .zip(&c.y)
        .enumerate()
        .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
        .map(|(i, (&x, &y))| {
            let e = c
                .err
                .get(i)
                .copied()
                .filter(|e| e.is_finite())
                .unwrap_or(0.0);
            (x, y, e.abs())
        })
        .collect()
}

/// Runs of consecutive finite points: a line is broken where a value is missing.
fn segments(c: &Curve) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![];
    let mut cur = vec![];
    for (x, y) in c.x.iter().zip(&c.y) {
        if x.is_finite() && y.is_finite() {
            cur.push((*x, *y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Where the legend goes: the corner of the data box whose legend-sized window holds the
/// fewest points; when every corner holds some, the top of the y range is raised so that the
/// legend sits above the data. Returns the corner and the (possibly raised) top of y.
fn legend_place(curves: &[Curve], x: (f64, f64), y: (f64, f64)) -> (SeriesLabelPosition, f64) {
    let labels: Vec<&str> = curves
        .iter()
        .map(|c| c.label.as_str())
        .filter(|l| !l.is_empty())
        .collect();
    // The legend's size as a fraction of the plotting area (about 830 x 510 px): rows of
    // 26 px, text of about 0.6 em per character at 18 px, the sample line and margins.
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let fw = ((chars as f64 * 10.8 + 70.0) / 830.0).min(1.0);
    let fh = ((labels.len() as f64 * 26.0 + 24.0) / 510.0).min(0.9);
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0, 1.0),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0),
        (SeriesLabelPosition::LowerRight, 1.0, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let pts: Vec<(f64, f64)> = curves
        .iter()
        .flat_map(points)
        .flat_map(|(px, py, e)| [(px, py), (px, py - e), (px, py + e)])
        .map(|(px, py)| ((px - x.0) / (x.1 - x.0), (py - y.0) / (y.1 - y.0)))
        .collect();
    let inside = |cx: f64, cy: f64| {
        pts.iter()
            .filter(|(u, v)| (u - cx).abs() < fw + 0.02 && (v - cy).abs() < fh + 0.02)
            .count()
    };
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, cx, cy) in corners {
        let n = inside(cx, cy);
        if n < best.0 {
            best = (n, pos);
        }
    }
    if best.0 == 0 {
        return (best.1, y.1);
    }
    let upper = if inside(1.0, 1.0) <= inside(0.0, 1.0) {
        SeriesLabelPosition::UpperRight
    } else {
        SeriesLabelPosition::UpperLeft
    };
    (upper, y.0 + (y.1 - y.0) / (1.0 - fh - 0.03))
}

/// The y range stretched to zero when the data lie on one side of it, not far from it (the
/// lower bound under half the upper, or the mirror): a magnitude reads from its baseline.
fn with_zero((lo, hi): (f64, f64)) -> (f64, f64) {
    let pad = 0.03 * (hi - lo).abs();
    if lo > 0.0 && lo < 0.5 * hi {
        (-pad, hi)
    } else if hi < 0.0 && hi > 0.5 * lo {
        (lo, pad)
    } else {
        (lo, hi)
    }
}

/// Tick label: up to four significant digits, no trailing zeros, a true minus sign.
pub(super) fn tick(v: f64) -> String {
    tick_resolving(v, f64::INFINITY)
}

/// Tick label of an axis whose ticks lie about `step` apart: [`tick`], with as many more
/// decimals as it takes for neighbouring ticks to read differently (an axis spanning
/// 0.14452 to 0.14462 is not labelled 0.1445, 0.1445, 0.1446, ...).
pub(super) fn tick_resolving(v: f64, step: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let a = v.abs();
    let s = if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let significant = 3 - a.log10().floor() as i32;
        let resolving = if step > 0.0 && step.is_finite() {
            (-step.log10()).ceil() as i32
        } else {
            0
        };
        let digits = significant.max(resolving).clamp(0, 9) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    // A true minus sign in front (an exponent keeps its hyphen).
    match s.strip_prefix('-') {
        Some(rest) => format!("\u{2212}{rest}"),
        None => s,
    }
}

/// Draw `curves` with `title` and axis descriptions on `root`; `(xlabel, categories)`
/// describes the abscissa, named by `categories` (the curves' x their indices) where that is
/// not empty.
pub(super) fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    (xlabel, categories): (&str, &[String]),
    ylabel: &str,
    curves: &[Curve],
) -> Result<()> {
    root.fill(&WHITE).map_err(backend)?;
    let x = if categories.is_empty() {
        range(curves.iter().flat_map(|c| c.x.iter().copied()))
    } else {
        (-0.5, categories.len() as f64 - 0.5)
    };
    let x_tick = |v: &f64| {
        if categories.is_empty() {
            return tick_resolving(*v, (x.1 - x.0) / 8.0);
        }
        let k = v.round();
        match categories.get(k as usize) {
            Some(name) if (v - k).abs() < 1e-9 && k >= 0.0 => name.clone(),
            _ => String::new(),
        }
    };
    let x_ticks = if categories.is_empty() {
        8
    } else {
        categories.len()
    };
    let y = range(
        curves
            .iter()
            .flat_map(points)
            .flat_map(|(_, y, e)| [y - e, y + e]),
    );
    let y = with_zero(y);
    let (legend_pos, y_top) = legend_place(curves, x, y);
    let y = (y.0, y_top);
    let mut chart = ChartBuilder::on(root)
        .caption(title, style::text(style::TITLE_PX))
        .margin(18)
        .x_label_area_size(62)
        .y_label_area_size(92)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(backend)?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .axis_desc_style(style::text(style::LABEL_PX))
        .label_style(style::text(style::TICK_PX))
        .x_label_formatter(&x_tick)
        .y_label_formatter(&|v| tick_resolving(*v, (y.1 - y.0) / 8.0))
        .x_labels(x_ticks)
        .y_labels(8)
        .max_light_lines(1)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(205, 205, 205))
        .axis_style(BLACK.stroke_width(1))
        .draw()
        .map_err(backend)?;
    let labelled = curves.iter().filter(|c| !c.label.is_empty()).count();
    for (i, c) in curves.iter().enumerate() {
        let col = style::colour(i);
        let line = col.stroke_width(2);
        for seg in segments(c).into_iter().filter(|_| categories.is_empty()) {
            chart
                .draw_series(LineSeries::new(seg, line))
                .map_err(backend)?;
        }
        let pts = points(c);
        // Error bars: a vertical line from mean - sem to mean + sem with caps.
        let bar = col.stroke_width(2);
        for &(px, py, e) in pts.iter().filter(|p| p.2 > 0.0) {
            chart
                .draw_series([PathElement::new(vec![(px, py - e), (px, py + e)], bar)])
                .map_err(backend)?;
            chart
                .draw_series([py - e, py + e].map(|y| {
                    EmptyElement::at((px, y)) + PathElement::new(vec![(-5, 0), (5, 0)], bar)
                }))
                .map_err(backend)?;
        }
        let anno = match style::marker(i) {
            Marker::Circle => chart.draw_series(
                pts.iter()
                    .map(|&(px, py, _)| Circle::new((px, py), 5, col.filled())),
            ),
            Marker::Square => chart.draw_series(pts.iter().map(|&(px, py, _)| {
                EmptyElement::at((px, py)) + Rectangle::new([(-4, -4), (4, 4)], col.filled())
            })),
            Marker::Triangle => chart.draw_series(
                pts.iter()
                    .map(|&(px, py, _)| TriangleMarker::new((px, py), 6, col.filled())),
            ),
            Marker::Cross => chart.draw_series(
                pts.iter()
                    .map(|&(px, py, _)| Cross::new((px, py), 5, col.stroke_width(2))),
            ),
        }
        .map_err(backend)?;
        if !c.label.is_empty() {
            let anno = anno.label(c.label.as_str());
            let line = move |(lx, ly): (i32, i32)| {
                EmptyElement::at((lx + 12, ly))
                    + PathElement::new(vec![(-12, 0), (12, 0)], col.stroke_width(2))
            };
            match style::marker(i) {
                Marker::Circle => {
                    anno.legend(move |p| line(p) + Circle::new((0, 0), 5, col.filled()))
                }
                Marker::Square => {
                    anno.legend(move |p| line(p) + Rectangle::new([(-4, -4), (4, 4)], col.filled()))
                }
                Marker::Triangle => {
                    anno.legend(move |p| line(p) + TriangleMarker::new((0, 0), 6, col.filled()))
                }
                Marker::Cross => {
                    anno.legend(move |p| line(p) + Cross::new((0, 0), 5, col.stroke_width(2)))
                }
            };
        }
    }
    if labelled > 0 {
        chart
            .configure_series_labels()
            .position(legend_pos)
            .label_font(style::text(style::TICK_PX))
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(160, 160, 160))
            .margin(12)
            .legend_area_size(34)
            .draw()
            .map_err(backend)?;
    }
    root.present().map_err(backend)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_reach_zero_and_ticks_read_plainly() {
        // V_x from 0.012 to 0.19 m/s: the axis starts at zero (less 3% of the span).
        let (lo, hi) = with_zero((0.012, 0.19));
        assert!((lo + 0.03 * 0.178).abs() < 1e-12 && hi == 0.19);
        // Far from zero, or across it: unchanged.
        assert_eq!(with_zero((10.0, 12.0)), (10.0, 12.0));
        assert_eq!(with_zero((-1.0, 2.0)), (-1.0, 2.0));
        let (lo, hi) = with_zero((-0.19, -0.012));
        assert!(lo == -0.19 && (hi - 0.03 * 0.178).abs() < 1e-12);
        assert_eq!(tick(0.05), "0.05");
        assert_eq!(tick(-0.1), "\u{2212}0.1");
        assert_eq!(tick(20.0), "20");
        assert_eq!(tick(2.5e-5), "2.5e-5");
        // Ticks 2e-5 apart around 0.1445 get five decimals, and stay distinct; four
        // significant digits alone would read 0.1445 four times.
        let labels: Vec<String> = (0..5)
            .map(|k| tick_resolving(0.14450 + 2e-5 * k as f64, 2e-5))
            .collect();
        assert_eq!(
            labels,
            ["0.1445", "0.14452", "0.14454", "0.14456", "0.14458"]
        );
        assert_eq!(tick_resolving(0.1446, 0.02), tick(0.1446));
    }
}
