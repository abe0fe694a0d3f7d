//! The look shared by every figure: the font shipped with the crate (DejaVu Sans, registered
//! from bytes so that no figure depends on the machine's fonts), text sizes, the curve palette
//! and markers, and the colour map of the snapshots.

use std::sync::OnceLock;

use plotters::style::{FontStyle, RGBColor, TextStyle};

/// DejaVu Sans (Bitstream Vera licence, `fonts/DejaVuSans-LICENSE.txt`), embedded in the binary.
pub const FONT_TTF: &[u8] = include_bytes!("../../fonts/DejaVuSans.ttf");

/// The family figures ask for: the name the embedded font is registered under for the PNGs,
/// and the CSS font list an SVG viewer reads (DejaVu Sans where installed or embedded, as the
/// study report does, else the viewer's sans-serif).
pub const FAMILY: &str = "DejaVu Sans, sans-serif";

/// Register the embedded font once per process; an error names why the font was refused.
pub fn ensure_font() -> anyhow::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT_TTF).is_ok()
    });
    if ok {
        Ok(())
    } else {
        anyhow::bail!("the embedded font fonts/DejaVuSans.ttf is not a valid TrueType font")
    }
}

/// Text of `size` pixels in the figures' family.
pub fn text(size: f64) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size))
}

/// Title size (px).
pub const TITLE_PX: f64 = 22.0;
/// Axis description size (px).
pub const LABEL_PX: f64 = 22.0;
/// Tick label and legend size (px).
pub const TICK_PX: f64 = 18.0;

/// The fixed obstacle's grey in the pictures and the recording: outside the colour maps of
/// the discs' speeds.
pub const OBSTACLE: RGBColor = RGBColor(150, 150, 150);

/// The outline of a disc or the obstacle in a picture.
pub const OUTLINE: RGBColor = RGBColor(40, 40, 40);

/// Colours of successive curves (the colour-blind safe set of Okabe and Ito, then darker tones).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(0, 0, 0),
    RGBColor(120, 94, 240),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

/// Colour of curve `i`.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Marker shapes, cycled with the colours (a legend stays readable in grey).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// Filled circle.
    Circle,
    /// Filled square.
    Square,
    /// Filled triangle.
    Triangle,
    /// Diagonal cross.
    Cross,
}

/// Marker of curve `i`.
pub fn marker(i: usize) -> Marker {
    [
        Marker::Circle,
        Marker::Square,
        Marker::Triangle,
        Marker::Cross,
    ][i % 4]
}

/// Viridis at `t` in `[0, 1]` (clamped; NaN reads as 0), interpolated between nine stops.
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * (STOPS.len() - 1) as f64;
    let i = (s.floor() as usize).min(STOPS.len() - 2);
    let f = s - i as f64;
    let mix = |k: usize| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn font_registers_and_viridis_ends_at_its_stops() {
        ensure_font().expect("embedded font");
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), RGBColor(68, 1, 84));
        // Halfway between stops 4 and 5 (t = 0.5625).
        assert_eq!(viridis(0.5625), RGBColor(36, 159, 135));
    }
}
