//! Small, dependency-light PNG plots: curves with error bars, axes, ticks and a legend, drawn
//! into an RGB raster with a built-in 3x5 pixel font (scaled), encoded with the `png` crate.

use std::path::Path;

use anyhow::{Context, Result};

/// One curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// Legend text.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// Error bar half-heights (standard errors); NaN or empty for none.
    pub err: Vec<f64>,
}

/// Colours of successive curves.
const PALETTE: [[u8; 3]; 12] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
    [140, 86, 75],
    [127, 127, 127],
    [188, 189, 34],
    [0, 0, 0],
    [247, 129, 191],
    [102, 194, 165],
];

const W: usize = 900;
const H: usize = 600;
const LEFT: usize = 100;
const RIGHT: usize = 30;
const TOP: usize = 50;
const BOTTOM: usize = 70;
const SCALE: usize = 2;

struct Canvas {
    px: Vec<u8>,
}

impl Canvas {
    fn new() -> Self {
        Self {
            px: vec![255; W * H * 3],
        }
    }
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H {
            let i = (y as usize * W + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.set(x, y, c);
            }
        }
    }
    fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3], width: i64) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).clamp(1, 10_000);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            let (xi, yi) = (x.round() as i64, y.round() as i64);
            self.rect(
                xi - width / 2,
                yi - width / 2,
                xi + (width - 1) / 2,
                yi + (width - 1) / 2,
                c,
            );
        }
    }
    fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        let mut cx = x;
        for ch in s.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        let px = cx + (col * SCALE) as i64;
                        let py = y + (row * SCALE) as i64;
                        self.rect(px, py, px + SCALE as i64 - 1, py + SCALE as i64 - 1, c);
                    }
                }
            }
            cx += (4 * SCALE) as i64;
        }
    }
    fn text_width(s: &str) -> i64 {
        (s.chars().count() * 4 * SCALE) as i64
    }
}

/// 3x5 glyphs, one row per entry, bit 2 = left column. Lower case is drawn as upper case.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '=' => [0, 7, 0, 7, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '[' => [3, 2, 2, 2, 3],
        ']' => [6, 2, 2, 2, 6],
        '/' => [1, 1, 2, 4, 4],
        '_' => [0, 0, 0, 0, 7],
        ':' => [0, 2, 0, 2, 0],
        ',' => [0, 0, 0, 2, 4],
        '<' => [1, 2, 4, 2, 1],
        '>' => [4, 2, 1, 2, 4],
        '^' => [2, 5, 0, 0, 0],
        '*' => [0, 5, 2, 5, 0],
        '%' => [5, 1, 2, 4, 5],
        '#' => [5, 7, 5, 7, 5],
        _ => [0, 0, 0, 0, 0],
    }
}

/// A "nice" tick step for a range (1, 2 or 5 times a power of ten), about `n` ticks.
fn nice_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(f64::MIN_POSITIVE);
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let f = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    f * p
}

fn tick_label(v: f64, step: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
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

/// Draw `curves` (lines through markers, error bars) and write a PNG.
pub fn write_png(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    curves: &[Curve],
) -> Result<()> {
    let mut c = Canvas::new();
    let (x0, x1) = range(curves.iter().flat_map(|k| k.x.iter().copied()));
    let (y0, y1) = range(curves.iter().flat_map(|k| {
        k.y.iter().enumerate().flat_map(move |(i, &y)| {
            let e = k
                .err
                .get(i)
                .copied()
                .filter(|e| e.is_finite())
                .unwrap_or(0.0);
            [y - e, y + e]
        })
    }));
    let (pw, ph) = ((W - LEFT - RIGHT) as f64, (H - TOP - BOTTOM) as f64);
    let sx = |x: f64| LEFT as f64 + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| TOP as f64 + (1.0 - (y - y0) / (y1 - y0)) * ph;
    let grey = [200, 200, 200];
    let black = [0, 0, 0];
    // Grid and ticks.
    let xs = nice_step(x1 - x0, 8.0);
    let mut t = (x0 / xs).ceil() * xs;
    while t <= x1 {
        let px = sx(t);
        c.line(px, TOP as f64, px, (H - BOTTOM) as f64, grey, 1);
        let l = tick_label(t, xs);
        c.text(
            px as i64 - Canvas::text_width(&l) / 2,
            (H - BOTTOM + 8) as i64,
            &l,
            black,
        );
        t += xs;
    }
    let ys = nice_step(y1 - y0, 6.0);
    let mut t = (y0 / ys).ceil() * ys;
    while t <= y1 {
        let py = sy(t);
        c.line(LEFT as f64, py, (W - RIGHT) as f64, py, grey, 1);
        let l = tick_label(t, ys);
        c.text(
            LEFT as i64 - 8 - Canvas::text_width(&l),
            py as i64 - 5,
            &l,
            black,
        );
        t += ys;
    }
    // Frame.
    let (l, r, tp, b) = (
        LEFT as f64,
        (W - RIGHT) as f64,
        TOP as f64,
        (H - BOTTOM) as f64,
    );
    c.line(l, tp, r, tp, black, 2);
    c.line(l, b, r, b, black, 2);
    c.line(l, tp, l, b, black, 2);
    c.line(r, tp, r, b, black, 2);
    // Curves.
    for (k, curve) in curves.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64, f64)> = curve
            .x
            .iter()
            .zip(&curve.y)
            .enumerate()
            .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
            .map(|(i, (&x, &y))| (x, y, curve.err.get(i).copied().unwrap_or(f64::NAN)))
            .collect();
        for w in pts.windows(2) {
            c.line(sx(w[0].0), sy(w[0].1), sx(w[1].0), sy(w[1].1), col, 2);
        }
        for &(x, y, e) in &pts {
            let (px, py) = (sx(x), sy(y));
            if e.is_finite() && e > 0.0 {
                let (a, bb) = (sy(y - e), sy(y + e));
                c.line(px, a, px, bb, col, 2);
                c.line(px - 5.0, a, px + 5.0, a, col, 2);
                c.line(px - 5.0, bb, px + 5.0, bb, col, 2);
            }
            c.rect(
                px as i64 - 3,
                py as i64 - 3,
                px as i64 + 3,
                py as i64 + 3,
                col,
            );
        }
    }
    // Legend, on a white box with a frame so that it never hides behind a curve.
    if !curves.is_empty() {
        let widest = curves
            .iter()
            .map(|k| Canvas::text_width(&k.label))
            .max()
            .unwrap_or(0);
        let right = (W - RIGHT) as i64 - 8;
        let left = right - widest - 40;
        let top = TOP as i64 + 6;
        let bottom = top + 8 + 16 * curves.len() as i64;
        c.rect(left, top, right, bottom, [255, 255, 255]);
        for (a, b, cc, d) in [
            (left, top, right, top),
            (left, bottom, right, bottom),
            (left, top, left, bottom),
            (right, top, right, bottom),
        ] {
            c.line(a as f64, b as f64, cc as f64, d as f64, [160, 160, 160], 1);
        }
        for (k, curve) in curves.iter().enumerate() {
            let col = PALETTE[k % PALETTE.len()];
            let ly = top + 6 + 16 * k as i64;
            let lx = left + 32;
            c.rect(lx - 24, ly + 2, lx - 8, ly + 6, col);
            c.text(lx, ly, &curve.label, black);
        }
    }
    c.text(LEFT as i64, 15, title, black);
    c.text(
        LEFT as i64 + (pw as i64 - Canvas::text_width(xlabel)) / 2,
        (H - 30) as i64,
        xlabel,
        black,
    );
    c.text(10, (TOP - 20) as i64, ylabel, black);
    encode(path, &c.px)
}

fn encode(path: &Path, px: &[u8]) -> Result<()> {
    let tmp = path.with_extension("partial.png");
    {
        let f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), W as u32, H as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().context("png header")?;
        w.write_image_data(px).context("png data")?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// A picture of the system in the lab frame, lengths in units of `<d>`: discs (a snapshot),
/// velocity arrows and paths (trajectories), with the belt as a line.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Periodic width L (`<d>`): x is drawn in `[0, L)`.
    pub width_d: f64,
    /// Discs: centre x, centre z, radius (`<d>`), and a colour value in `[0, 1]` (speed).
    pub discs: Vec<[f64; 4]>,
    /// Arrows: start x, z and extent dx, dz (`<d>`).
    pub arrows: Vec<[f64; 4]>,
    /// Paths (x unwrapped, z) (`<d>`): drawn wrapped into `[0, L)`.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// Belt height (`<d>`), if known.
    pub belt_z_d: Option<f64>,
}

/// Blue (0) to red (1).
fn heat(t: f64) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    [(40.0 + 215.0 * t) as u8, 60, (255.0 * (1.0 - t)) as u8]
}

/// Draw `frame` with equal scales on both axes and write a PNG.
pub fn write_frame_png(path: &Path, title: &str, frame: &Frame) -> Result<()> {
    let mut c = Canvas::new();
    let l = if frame.width_d.is_finite() && frame.width_d > 0.0 {
        frame.width_d
    } else {
        1.0
    };
    let wrap = |x: f64| x.rem_euclid(l);
    let zs = frame
        .discs
        .iter()
        .flat_map(|d| [d[1] - d[2], d[1] + d[2]])
        .chain(frame.paths.iter().flatten().map(|p| p.1))
        .chain(frame.belt_z_d)
        .filter(|z| z.is_finite());
    let (mut z0, mut z1) = range(zs);
    z0 = z0.min(frame.belt_z_d.unwrap_or(z0) - 0.5);
    z1 = z1.max(z0 + 1.0);
    let (pw, ph) = ((W - LEFT - RIGHT) as f64, (H - TOP - BOTTOM) as f64);
    let s = (pw / l).min(ph / (z1 - z0));
    let sx = |x: f64| LEFT as f64 + x * s;
    let sy = |z: f64| (H - BOTTOM) as f64 - (z - z0) * s;
    let black = [0, 0, 0];
    // Frame of the periodic cell and z ticks.
    let (xl, xr, yt, yb) = (sx(0.0), sx(l), sy(z1), sy(z0));
    for (a, b, cc, d) in [
        (xl, yt, xr, yt),
        (xl, yb, xr, yb),
        (xl, yt, xl, yb),
        (xr, yt, xr, yb),
    ] {
        c.line(a, b, cc, d, black, 2);
    }
    let zs = nice_step(z1 - z0, 6.0);
    let mut t = (z0 / zs).ceil() * zs;
    while t <= z1 {
        let l = tick_label(t, zs);
        c.line(xl - 6.0, sy(t), xl, sy(t), black, 1);
        c.text(
            xl as i64 - 10 - Canvas::text_width(&l),
            sy(t) as i64 - 5,
            &l,
            black,
        );
        t += zs;
    }
    let xs = nice_step(l, 5.0);
    let mut t = 0.0;
    while t <= l + 1e-9 {
        let lb = tick_label(t, xs);
        c.line(sx(t), yb, sx(t), yb + 6.0, black, 1);
        c.text(
            sx(t) as i64 - Canvas::text_width(&lb) / 2,
            yb as i64 + 10,
            &lb,
            black,
        );
        t += xs;
    }
    if let Some(b) = frame.belt_z_d {
        c.line(xl, sy(b), xr, sy(b), [90, 90, 90], 3);
    }
    // Paths, broken where they wrap.
    for (k, p) in frame.paths.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        for w in p.windows(2) {
            let (a, b) = (w[0], w[1]);
            if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
                continue;
            }
            let (xa, xb) = (wrap(a.0), wrap(a.0) + (b.0 - a.0));
            c.line(sx(xa), sy(a.1), sx(xb), sy(b.1), col, 1);
            if !(0.0..l).contains(&xb) {
                let shift = if xb >= l { -l } else { l };
                c.line(sx(xa + shift), sy(a.1), sx(xb + shift), sy(b.1), col, 1);
            }
        }
    }
    // Discs: filled, with a dark rim; copies across the periodic boundary.
    for d in &frame.discs {
        let (x, z, r) = (wrap(d[0]), d[1], d[2]);
        if !(x.is_finite() && z.is_finite() && r.is_finite()) {
            continue;
        }
        let col = heat(d[3]);
        for shift in [-l, 0.0, l] {
            let (cx, cy, pr) = (sx(x + shift), sy(z), r * s);
            if cx + pr < xl || cx - pr > xr {
                continue;
            }
            let ri = pr.ceil() as i64;
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    let q = ((dx * dx + dy * dy) as f64).sqrt();
                    let px = cx as i64 + dx;
                    if q <= pr && (px as f64) >= xl && (px as f64) <= xr {
                        let rim = q > pr - 1.5;
                        c.set(px, cy as i64 + dy, if rim { [30, 30, 30] } else { col });
                    }
                }
            }
        }
    }
    for a in &frame.arrows {
        let (x, z) = (wrap(a[0]), a[1]);
        let (x2, z2) = (x + a[2], z + a[3]);
        c.line(sx(x), sy(z), sx(x2), sy(z2), black, 1);
        let (dx, dz) = (a[2], a[3]);
        let n = dx.hypot(dz);
        if n > 1e-12 {
            let (ux, uz) = (dx / n, dz / n);
            let h = 0.25_f64.min(0.4 * n);
            for sgn in [-1.0, 1.0] {
                let (hx, hz) = (
                    x2 - h * (ux + sgn * 0.5 * uz),
                    z2 - h * (uz - sgn * 0.5 * ux),
                );
                c.line(sx(x2), sy(z2), sx(hx), sy(hz), black, 1);
            }
        }
    }
    c.text(LEFT as i64, 15, title, black);
    c.text(
        LEFT as i64 + (pw as i64 - Canvas::text_width("x [<d>]")) / 2,
        (H - 30) as i64,
        "x [<d>]",
        black,
    );
    c.text(10, (TOP - 20) as i64, "z [<d>]", black);
    encode(path, &c.px)
}

/// `log10(x)` for a log-log figure; NaN where `x <= 0` (a point the figure leaves out).
pub fn log10(x: f64) -> f64 {
    if x > 0.0 {
        x.log10()
    } else {
        f64::NAN
    }
}
