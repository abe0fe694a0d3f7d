//! A picture of the periodic cell in the lab frame, whatever the backend: discs to scale
//! coloured by speed with a colour bar, velocity arrows, trajectories, and the belt. Both axes
//! share one scale, and the canvas takes the aspect of the cell, so the picture fills it.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::chart::{backend, tick};
use super::style;
use super::{Frame, View};

/// Width of the cell on a PNG (px).
const CELL_PX: f64 = 1100.0;
/// Largest and smallest height of the cell on a PNG (px).
const CELL_MAX_PX: f64 = 1100.0;
const CELL_MIN_PX: f64 = 160.0;
/// Space around the cell (px): left (z ticks and description), right, top (title), bottom.
const LEFT: u32 = 100;
const RIGHT: u32 = 24;
const TOP: u32 = 16;
/// Height of one title line (px).
const TITLE_LINE: u32 = 30;
const BOTTOM: u32 = 70;
/// Width of the colour bar's strip (px), when the frame has discs.
const BAR: u32 = 130;

/// The picture's geometry: the periodic width, the ranges drawn, and the canvas size.
#[derive(Clone, Copy, Debug)]
pub(super) struct Layout {
    /// The period and the x range drawn: the frame's window, or the whole cell.
    pub view: View,
    /// Heights drawn (`<d>`).
    pub z: (f64, f64),
    /// Canvas (px).
    pub size: (u32, u32),
    /// Whether a colour bar is drawn.
    pub bar: bool,
}

/// The layout of `frame`: x spans its window (or `[0, L)`), z the discs, paths and belt in it
/// with a margin of half a `<d>`, and the canvas is sized so that one `<d>` is as long on both
/// axes.
pub(super) fn layout(frame: &Frame, title: &str) -> Layout {
    let view = frame.view();
    let zs = frame
        .discs
        .iter()
        .filter(|d| view.shows(d[0]))
        .flat_map(|d| [d[1] - d[2], d[1] + d[2]])
        .chain(
            frame
                .arrows
                .iter()
                .filter(|a| view.shows(a[0]))
                .map(|a| a[1] + a[3]),
        )
        .chain(
            frame
                .paths
                .iter()
                .flatten()
                .filter(|p| view.shows(p.0))
                .map(|p| p.1),
        )
        .chain(
            frame
                .obstacle
                .into_iter()
                .flat_map(|o| [o[1] - o[2], o[1] + o[2]]),
        )
        .chain(frame.belt_z_d);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for z in zs.filter(|z| z.is_finite()) {
        lo = lo.min(z);
        hi = hi.max(z);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    // Room below the belt for its name.
    let below = frame
        .belt_z_d
        .filter(|b| b.is_finite())
        .map_or(lo, |b| b - 0.5);
    let z = (lo.min(below) - 0.3, hi + 0.3);
    let mut w = CELL_PX;
    let mut h = w * (z.1 - z.0) / (view.b - view.a);
    if h > CELL_MAX_PX {
        w *= CELL_MAX_PX / h;
        h = CELL_MAX_PX;
    }
    let h = h.max(CELL_MIN_PX);
    let bar = !frame.discs.is_empty();
    let width = LEFT + w.round() as u32 + RIGHT + if bar { BAR } else { 0 };
    Layout {
        view,
        z,
        size: (width, top(title) + h.round() as u32 + BOTTOM),
        bar,
    }
}

/// Space above the cell: a line per line of the title.
fn top(title: &str) -> u32 {
    TOP + TITLE_LINE * title.lines().count().max(1) as u32
}

/// Draw `frame` on `root`, laid out by `lay`, under `title` (one line per `\n`-separated
/// line, each set smaller where it is wider than the canvas).
pub(super) fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lay: &Layout,
    title: &str,
    frame: &Frame,
) -> Result<()> {
    root.fill(&WHITE).map_err(backend)?;
    let (main, bar_area) = if lay.bar {
        let (a, b) = root.split_horizontally(lay.size.0 - BAR);
        (a, Some(b))
    } else {
        (root.clone(), None)
    };
    let View {
        l,
        a: start,
        b: end,
    } = lay.view;
    let width = main.dim_in_pixel().0;
    let room = f64::from(width.saturating_sub(24));
    for (i, line) in title.lines().enumerate() {
        let (tw, _) = root
            .estimate_text_size(line, &style::text(style::TITLE_PX))
            .map_err(backend)?;
        let px = if f64::from(tw) > room {
            (style::TITLE_PX * room / f64::from(tw)).max(style::TICK_PX - 6.0)
        } else {
            style::TITLE_PX
        };
        main.draw(&Text::new(
            line.to_string(),
            (
                (width / 2) as i32,
                (TOP / 2 + TITLE_LINE * i as u32 + 6) as i32,
            ),
            style::text(px).pos(Pos::new(HPos::Center, VPos::Top)),
        ))
        .map_err(backend)?;
    }
    let mut chart = ChartBuilder::on(&main)
        .margin_right(RIGHT)
        .margin_left(12)
        .margin_top(top(title))
        .x_label_area_size(BOTTOM - 10)
        .y_label_area_size(LEFT)
        .build_cartesian_2d(start..end, lay.z.0..lay.z.1)
        .map_err(backend)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [⟨d⟩]")
        .y_desc("z [⟨d⟩]")
        .axis_desc_style(style::text(style::LABEL_PX))
        .label_style(style::text(style::TICK_PX))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .axis_style(BLACK.stroke_width(1))
        .draw()
        .map_err(backend)?;
    // Pixels per <d> on the x axis: the discs' radii.
    let px_per_d = f64::from(chart.plotting_area().dim_in_pixel().0) / (end - start);
    let speed_max = frame
        .discs
        .iter()
        .filter(|d| lay.view.shows(d[0]))
        .map(|d| d[3])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let wrap = |x: f64| lay.view.wrap(x);
    // Trajectories: broken where a path wraps through the periodic boundary or leaves the
    // range drawn.
    for (i, p) in frame.paths.iter().enumerate() {
        let col = style::colour(i).mix(0.85);
        let mut seg: Vec<(f64, f64)> = vec![];
        let mut segs = vec![];
        for &(x, z) in p {
            let x = wrap(x);
            if x >= end {
                segs.push(std::mem::take(&mut seg));
                continue;
            }
            if let Some(&(px, _)) = seg.last() {
                if (x - px).abs() > 0.5 * l {
                    segs.push(std::mem::take(&mut seg));
                }
            }
            seg.push((x, z));
        }
        segs.push(seg);
        for s in segs.into_iter().filter(|s| !s.is_empty()) {
            chart
                .draw_series(LineSeries::new(s.iter().copied(), col.stroke_width(2)))
                .map_err(backend)?;
        }
    }
    // The obstacle under the discs, to scale: grey, with the discs' outline.
    if let Some([x, z, r]) = frame.obstacle.filter(|o| lay.view.shows(o[0])) {
        let r = (r * px_per_d).max(1.0);
        chart
            .draw_series([
                Circle::new((wrap(x), z), r, style::OBSTACLE.filled()),
                Circle::new((wrap(x), z), r, style::OUTLINE.stroke_width(1)),
            ])
            .map_err(backend)?;
    }
    // Discs to scale, coloured by speed, with a thin outline.
    let t = |v: f64| if speed_max > 0.0 { v / speed_max } else { 0.0 };
    let discs = || frame.discs.iter().filter(|d| lay.view.shows(d[0]));
    chart
        .draw_series(discs().map(|d| {
            let r = (d[2] * px_per_d).max(1.0);
            Circle::new((wrap(d[0]), d[1]), r, style::viridis(t(d[3])).filled())
        }))
        .map_err(backend)?;
    chart
        .draw_series(discs().map(|d| {
            let r = (d[2] * px_per_d).max(1.0);
            Circle::new((wrap(d[0]), d[1]), r, style::OUTLINE.stroke_width(1))
        }))
        .map_err(backend)?;
    // Velocity arrows: a shaft and a head of 0.3 <d> at ±25 degrees.
    for a in frame.arrows.iter().filter(|a| lay.view.shows(a[0])) {
        let (x0, z0) = (wrap(a[0]), a[1]);
        let len = a[2].hypot(a[3]);
        if len.is_nan() || len <= 0.05 {
            continue;
        }
        let (x1, z1) = (x0 + a[2], z0 + a[3]);
        let (ux, uz) = (a[2] / len, a[3] / len);
        let head = 0.3_f64.min(0.5 * len);
        let (c, s) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
        let left = (x1 - head * (ux * c - uz * s), z1 - head * (uz * c + ux * s));
        let right = (x1 - head * (ux * c + uz * s), z1 - head * (uz * c - ux * s));
        let ink = RGBColor(20, 20, 20).stroke_width(2);
        chart
            .draw_series([
                PathElement::new(vec![(x0, z0), (x1, z1)], ink),
                PathElement::new(vec![left, (x1, z1), right], ink),
            ])
            .map_err(backend)?;
    }
    // The belt.
    if let Some(belt) = frame.belt_z_d.filter(|b| b.is_finite()) {
        chart
            .draw_series([PathElement::new(
                vec![(start, belt), (end, belt)],
                RGBColor(90, 90, 90).stroke_width(3),
            )])
            .map_err(backend)?;
        chart
            .draw_series([Text::new(
                "belt",
                (start + 0.01 * (end - start), belt - 0.08),
                style::text(style::TICK_PX)
                    .color(&RGBColor(90, 90, 90))
                    .pos(Pos::new(HPos::Left, VPos::Top)),
            )])
            .map_err(backend)?;
    }
    if let Some(area) = bar_area {
        let rows = chart.plotting_area().get_pixel_range().1;
        colour_bar(&area, rows, speed_max)?;
    }
    root.present().map_err(backend)?;
    Ok(())
}

/// The speed colour bar, 0 to `vmax` (m/s), on the strip `area`, spanning the pixel rows
/// `rows` of the cell.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: std::ops::Range<i32>,
    vmax: f64,
) -> Result<()> {
    let top = if vmax > 0.0 { vmax } else { 1.0 };
    let (bx0, bx1) = (18, 40);
    let (y0, y1) = (rows.start, rows.end);
    let h = f64::from((y1 - y0).max(1));
    let steps = (y1 - y0).max(1);
    for k in 0..steps {
        let t = (f64::from(k) + 0.5) / h;
        let y = y1 - k;
        area.draw(&Rectangle::new(
            [(bx0, y - 1), (bx1, y)],
            style::viridis(t).filled(),
        ))
        .map_err(backend)?;
    }
    area.draw(&Rectangle::new(
        [(bx0, y0), (bx1, y1)],
        BLACK.stroke_width(1),
    ))
    .map_err(backend)?;
    // Ticks every 1, 2 or 5 times a power of ten, about five of them.
    let raw = top / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let label = style::text(style::TICK_PX).pos(Pos::new(HPos::Left, VPos::Center));
    let mut v = 0.0;
    while v <= top * (1.0 + 1e-9) {
        let y = y1 - ((v / top) * h).round() as i32;
        area.draw(&PathElement::new(vec![(bx1, y), (bx1 + 5, y)], BLACK))
            .map_err(backend)?;
        area.draw(&Text::new(tick(v), (bx1 + 8, y), label.clone()))
            .map_err(backend)?;
        v += step;
    }
    // The description, upright beside the ticks.
    area.draw(&Text::new(
        "|v| [m/s]",
        (bx1 + 62, (y0 + y1) / 2),
        style::text(style::LABEL_PX)
            .transform(FontTransform::Rotate270)
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
    .map_err(backend)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SVG text of `frame` under a one-line title.
    fn svg(frame: &Frame) -> String {
        style::ensure_font().expect("font");
        let lay = layout(frame, "t");
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, lay.size).into_drawing_area();
            draw(&root, &lay, "t", frame).expect("drawn");
        }
        out
    }

    /// Radius (px) and fill of every filled circle of an SVG text.
    fn filled_circles(svg: &str) -> Vec<(f64, String)> {
        let attr = |e: &str, name: &str| -> Option<String> {
            let v = e.split(&format!(" {name}=\"")).nth(1)?;
            Some(v.split('"').next()?.to_string())
        };
        svg.split("<circle")
            .skip(1)
            .filter_map(|e| {
                let e = e.split('>').next()?;
                let fill = attr(e, "fill")?;
                let r = attr(e, "r")?.parse().ok()?;
                (fill != "none").then_some((r, fill))
            })
            .collect()
    }

    /// A wide cell drawn in a window of 60 `<d>`: only the discs whose x falls in the window,
    /// moved by whole periods into it, at the scale and on the canvas of a cell 60 `<d>` wide.
    #[test]
    fn a_wide_cell_is_drawn_in_its_window() {
        let disc = |x: f64, r: f64| [x, 5.0, r, 0.1];
        // 30 <d> up, in both windows: a canvas taller than its least height.
        let high = [20.0, 30.0, 0.2, 0.1];
        let wide = |window| Frame {
            width_d: 2000.0,
            // In [0, 60); past it; in [-30, 30) once moved by a period.
            discs: vec![disc(10.0, 0.5), disc(70.0, 0.6), disc(1990.0, 0.7), high],
            belt_z_d: Some(0.0),
            window_d: window,
            ..Frame::default()
        };
        let narrow = Frame {
            width_d: 60.0,
            discs: vec![disc(10.0, 0.5), high],
            belt_z_d: Some(0.0),
            ..Frame::default()
        };
        let radii = |f: &Frame| {
            let mut r: Vec<f64> = filled_circles(&svg(f)).iter().map(|c| c.0).collect();
            r.sort_by(f64::total_cmp);
            r
        };
        let from_0 = wide(Some((0.0, 60.0)));
        assert_eq!(layout(&from_0, "t").size, layout(&narrow, "t").size);
        assert_eq!(radii(&from_0), radii(&narrow));
        // 18 px per <d>: a disc of radius 0.5 <d> is drawn with a radius of 9 px.
        assert!(
            (radii(&narrow)[1] - 9.0).abs() <= 1.0,
            "{:?}",
            radii(&narrow)
        );
        assert!(layout(&narrow, "t").size.1 > 500);
        let centred = radii(&wide(Some((-30.0, 30.0))));
        assert_eq!(centred.len(), 3, "{centred:?}");
        assert!(
            centred[2] > 1.3 * centred[1],
            "the disc at 1990 is drawn: {centred:?}"
        );
        // No window, or one wider than the cell: the whole cell, every disc.
        assert_eq!(radii(&wide(None)).len(), 4);
        assert_eq!(radii(&wide(Some((0.0, 3000.0)))).len(), 4);
        // Whole periods away: 2010 and -1950 <d> are 10 and 50; -1940 is 60, past the end.
        let view = from_0.view();
        assert!(view.shows(2010.0) && view.shows(-1950.0));
        assert!(!view.shows(60.0) && !view.shows(-1940.0));
    }

    #[test]
    fn the_obstacle_is_drawn_to_scale_and_inside_the_heights_shown() {
        let without = Frame {
            width_d: 20.0,
            discs: vec![[5.0, 6.0, 0.5, 0.1]],
            belt_z_d: Some(0.0),
            ..Frame::default()
        };
        // An obstacle of 1.5 <d> whose bottom is below the belt's line and its name.
        let with = Frame {
            obstacle: Some([10.0, -0.5, 0.75]),
            ..without.clone()
        };
        let grey = "#969696";
        assert!(filled_circles(&svg(&without)).iter().all(|c| c.1 != grey));
        let circles = filled_circles(&svg(&with));
        let obstacle: Vec<f64> = circles
            .iter()
            .filter(|c| c.1 == grey)
            .map(|c| c.0)
            .collect();
        let discs: Vec<f64> = circles
            .iter()
            .filter(|c| c.1 != grey)
            .map(|c| c.0)
            .collect();
        assert_eq!((obstacle.len(), discs.len()), (1, 1), "{circles:?}");
        // To the discs' scale: 0.75 <d> against 0.5 <d>, to the pixel's rounding.
        assert!(
            (obstacle[0] - 1.5 * discs[0]).abs() <= 1.0,
            "obstacle {} px, disc {} px",
            obstacle[0],
            discs[0]
        );
        assert!(layout(&with, "t").z.0 <= -0.5 - 0.75);
        assert!(layout(&without, "t").z.0 > -0.5 - 0.75);
    }
}
