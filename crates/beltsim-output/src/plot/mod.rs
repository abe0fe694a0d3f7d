//! Figures drawn with `plotters`, each written twice: as a PNG (bitmap backend, text from the
//! font embedded in the crate) and as an SVG beside it (same name, `.svg`), which the study
//! report inlines. Curves with error bars ([`write_png`]), and pictures of the cell
//! ([`write_frame_png`]).

mod chart;
mod frame;
pub mod style;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::*;

use crate::atomic::write_atomic;

/// One curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// Legend text (none when empty).
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates; NaN where a value is missing (the line is broken there).
    pub y: Vec<f64>,
    /// Error bar half-heights (standard errors); NaN or empty for none.
    pub err: Vec<f64>,
}

/// Size of a curve figure (px).
const CHART_SIZE: (u32, u32) = (960, 640);

/// The SVG sibling of a figure's path: `vx.png` -> `vx.svg`.
pub fn svg_path(png: &Path) -> PathBuf {
    png.with_extension("svg")
}

/// Draw `curves` (lines through markers, error bars of ± `err`) with `title` and axis
/// descriptions, and write `path` (PNG) and its `.svg` sibling.
pub fn write_png(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    curves: &[Curve],
) -> Result<()> {
    write_png_over(path, title, xlabel, &[], ylabel, curves)
}

/// [`write_png`] with named abscissae: where `categories` is not empty, the curves' x are
/// indices into it, each tick is named, and markers are not joined by lines (the categories
/// have no order in between).
pub fn write_png_over(
    path: &Path,
    title: &str,
    xlabel: &str,
    categories: &[String],
    ylabel: &str,
    curves: &[Curve],
) -> Result<()> {
    style::ensure_font()?;
    let (w, h) = CHART_SIZE;
    let mut px = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut px, (w, h)).into_drawing_area();
        chart::draw(&root, title, (xlabel, categories), ylabel, curves)
            .with_context(|| format!("drawing {}", path.display()))?;
    }
    write_png_bytes(path, &px, (w, h))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        chart::draw(&root, title, (xlabel, categories), ylabel, curves)
            .with_context(|| format!("drawing {}", svg_path(path).display()))?;
    }
    write_atomic(&svg_path(path), svg.as_bytes())
}

/// A picture of the system in the lab frame, lengths in units of `<d>`: discs (a snapshot),
/// velocity arrows and paths (trajectories), with the belt as a line.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Periodic width L (`<d>`): x is drawn in `[0, L)`, or in [`Frame::window_d`].
    pub width_d: f64,
    /// Discs: centre x, centre z, radius (`<d>`), and speed (m/s), which colours the disc
    /// (0 to the largest speed of the discs drawn, shown on a colour bar).
    pub discs: Vec<[f64; 4]>,
    /// Arrows: start x, z and extent dx, dz (`<d>`).
    pub arrows: Vec<[f64; 4]>,
    /// Paths (x unwrapped, z) (`<d>`): drawn wrapped into `[0, L)`.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// Belt height (`<d>`), if known.
    pub belt_z_d: Option<f64>,
    /// The fixed obstacle, if any: centre x, z and radius (`<d>`), drawn as a grey disc.
    pub obstacle: Option<[f64; 3]>,
    /// The part of the cell drawn, x in `[a, b)` (`<d>`, `0 < b - a <= L`; `a` may be
    /// negative, the cell being periodic), with the discs, arrows and path points whose x falls
    /// in it; `None` (the default): the whole cell, `[0, L)`.
    pub window_d: Option<(f64, f64)>,
}

impl Frame {
    /// The part of the cell this frame draws: its window where that is a valid one, else the
    /// whole cell `[0, L)`; `L` is [`Frame::width_d`], 1 where that is not a positive number.
    pub fn view(&self) -> View {
        let l = if self.width_d.is_finite() && self.width_d > 0.0 {
            self.width_d
        } else {
            1.0
        };
        let (a, b) = self
            .window_d
            .filter(|&(a, b)| a.is_finite() && b > a && b - a <= l)
            .unwrap_or((0.0, l));
        View { l, a, b }
    }
}

/// The part of a periodic cell a picture draws, x in `[a, b)` (`<d>`), `b - a <= l`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Periodic width L (`<d>`).
    pub l: f64,
    /// Start of the range drawn (`<d>`).
    pub a: f64,
    /// End of the range drawn (`<d>`).
    pub b: f64,
}

impl View {
    /// `x` (`<d>`) moved by whole periods into `[a, a + L)`.
    pub fn wrap(&self, x: f64) -> f64 {
        self.a + (x - self.a).rem_euclid(self.l)
    }

    /// Whether a point at `x` (`<d>`) falls in the range drawn.
    pub fn shows(&self, x: f64) -> bool {
        self.wrap(x) < self.b
    }
}

/// Draw `frame` with equal scales on both axes, on a canvas of the cell's aspect, under
/// `title` (a line per `\n`-separated line), and write
/// `path` (PNG) and its `.svg` sibling.
pub fn write_frame_png(path: &Path, title: &str, frame: &Frame) -> Result<()> {
    style::ensure_font()?;
    let lay = frame::layout(frame, title);
    let (w, h) = lay.size;
    let mut px = vec![255u8; (w as usize) * (h as usize) * 3];
    {
        let root = BitMapBackend::with_buffer(&mut px, (w, h)).into_drawing_area();
        frame::draw(&root, &lay, title, frame)
            .with_context(|| format!("drawing {}", path.display()))?;
    }
    write_png_bytes(path, &px, (w, h))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        frame::draw(&root, &lay, title, frame)
            .with_context(|| format!("drawing {}", svg_path(path).display()))?;
    }
    write_atomic(&svg_path(path), svg.as_bytes())
}

/// Encode an RGB raster as a PNG and write it atomically.
fn write_png_bytes(path: &Path, px: &[u8], (w, h): (u32, u32)) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // zlib's default level: on this project's figures it writes files 0.4-1.2% smaller
        // than its best level does, in 0.4-0.5 of the time (the adaptive filter does the rest).
        enc.set_compression(png::Compression::Default);
        enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        let mut wr = enc.write_header().context("png header")?;
        wr.write_image_data(px).context("png data")?;
    }
    write_atomic(path, &bytes)
}

/// `log10(x)` for a log-log figure; NaN where `x <= 0` (a point the figure leaves out).
pub fn log10(x: f64) -> f64 {
    if x > 0.0 {
        x.log10()
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PNG holds the raster drawn, byte for byte: a chart's pixels, written and decoded.
    #[test]
    fn a_written_png_decodes_to_the_raster_drawn() {
        style::ensure_font().expect("font");
        let (w, h) = CHART_SIZE;
        let mut px = vec![255u8; (w * h * 3) as usize];
        let curve = Curve {
            label: "a".into(),
            x: vec![1.0, 2.0, 3.0],
            y: vec![0.1, 0.3, 0.2],
            err: vec![0.01, 0.02, 0.01],
        };
        {
            let root = BitMapBackend::with_buffer(&mut px, (w, h)).into_drawing_area();
            chart::draw(&root, "round trip", ("x", &[]), "y", &[curve]).expect("draw");
        }
        // Not a blank canvas: the check would pass on any encoder then.
        let inked = px.iter().filter(|&&b| b != 255).count();
        assert!(inked > 10_000, "{inked} bytes drawn");
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("f.png");
        write_png_bytes(&path, &px, (w, h)).expect("write");
        let file = std::fs::File::open(&path).expect("open");
        let mut reader = png::Decoder::new(file).read_info().expect("header");
        let mut back = vec![0u8; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut back).expect("data");
        assert_eq!((frame.width, frame.height), (w, h));
        assert_eq!(frame.color_type, png::ColorType::Rgb);
        assert!(back[..frame.buffer_size()] == px[..], "the pixels differ");
        // Compressed: a chart is mostly white, far below its raw 1.8 MB.
        let size = std::fs::metadata(&path).expect("size").len();
        assert!(size < 100_000, "{size} bytes");
    }
}
