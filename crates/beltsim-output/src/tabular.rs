//! Every CSV file beltsim writes: serde rows written by the `csv` crate (a text with a comma, a
//! quote or a line break is quoted, never altered), through the one atomic writer; a file of
//! tens of thousands of numbers (`series.csv`) as bytes, cell by cell, with [`push_sci_cell`]
//! giving the text of [`sci9`] and [`sci3`].
//!
//! One policy for numbers, in every file: a number without a finite value (an undefined standard
//! error of one seed, a bin no disc visited) is an empty cell. The `serialize_with` helpers of
//! this module apply it and fix the notation of a column: [`sci9`] (`1.234567890e-3`, 10
//! significant digits), [`sci3`], [`fixed6`],
//! [`shortest`] (the shortest text that reads back as the same f64) and [`finite`] (the number
//! as serde gives it, NaN as no value, so a JSON file of the same row holds `null`).

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Serialize, Serializer};

use crate::atomic::write_atomic;
use crate::sci::{push_sci, sci_text};

/// `v` in scientific notation with 9 decimals (the text of `{:.9e}`,
/// [`crate::sci::write_sci`]), empty when not finite.
pub fn sci9<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    sci_or_none(*v, 9, s)
}

/// [`sci9`] of an optional number (`None` is an empty cell).
pub fn sci9_opt<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    sci9(&v.unwrap_or(f64::NAN), s)
}

/// `v` in scientific notation with 3 decimals (the text of `{:.3e}`), empty when not finite.
pub fn sci3<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    sci_or_none(*v, 3, s)
}

/// `v` with `decimals` decimals in scientific notation ([`sci_text`]), or no value when not
/// finite.
fn sci_or_none<S: Serializer>(v: f64, decimals: usize, s: S) -> Result<S::Ok, S::Error> {
    if !v.is_finite() {
        return s.serialize_none();
    }
    match sci_text(v, decimals) {
        Some(t) => s.serialize_str(t.as_str().map_err(serde::ser::Error::custom)?),
        None => s.serialize_str(&format!("{v:.decimals$e}")),
    }
}

/// Append `v` to `out` as a CSV cell in the notation of [`sci9`] (`decimals` = 9) or [`sci3`]
/// (3), nothing (an empty cell) when not finite: a file of numbers written as bytes, cell by
/// cell. Such a cell never needs quoting: its text is digits, signs, a point and "e".
pub fn push_sci_cell(out: &mut Vec<u8>, v: f64, decimals: usize) {
    if v.is_finite() {
        push_sci(out, v, decimals);
    }
}

/// `v` with 6 decimals (`{:.6}`), empty when not finite.
pub fn fixed6<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fmt_or_none(*v, s, |w, v| write!(w, "{v:.6}"))
}

/// The shortest decimal text that reads back as `v` (`0.25`, `1`), empty when not finite.
pub fn shortest<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    fmt_or_none(*v, s, |w, v| write!(w, "{v}"))
}

/// [`shortest`] of an optional number (`None` is an empty cell).
pub fn shortest_opt<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    shortest(&v.unwrap_or(f64::NAN), s)
}

/// `v` as a number, or no value when not finite: an empty CSV cell, a JSON `null`.
pub fn finite<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

/// `v` as the text `f` writes, or no value when not finite. The text goes to a buffer on the
/// stack (a series file holds tens of thousands of numbers; an allocation for each was a fifth
/// of its writing), and to a `String` only where it does not fit (`{:.6}` of 1e300).
fn fmt_or_none<S: Serializer>(
    v: f64,
    s: S,
    f: impl Fn(&mut dyn std::fmt::Write, f64) -> std::fmt::Result,
) -> Result<S::Ok, S::Error> {
    if !v.is_finite() {
        return s.serialize_none();
    }
    let mut cell = Cell::default();
    if f(&mut cell, v).is_ok() {
        if let Ok(text) = std::str::from_utf8(&cell.bytes[..cell.len]) {
            return s.serialize_str(text);
        }
    }
    let mut text = String::new();
    f(&mut text, v).map_err(serde::ser::Error::custom)?;
    s.serialize_str(&text)
}

/// A cell's text on the stack: [`std::fmt::Write`] into 40 bytes, an error past them.
struct Cell {
    bytes: [u8; 40],
    len: usize,
}

impl Default for Cell {
    fn default() -> Self {
        Self {
            bytes: [0; 40],
            len: 0,
        }
    }
}

impl std::fmt::Write for Cell {
    fn write_str(&mut self, piece: &str) -> std::fmt::Result {
        let end = self.len + piece.len();
        let dst = self.bytes.get_mut(self.len..end).ok_or(std::fmt::Error)?;
        dst.copy_from_slice(piece.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// CSV text of `rows` (structs: one column per field, named by the field). The header is
/// written even with no rows (from `R::default()`).
pub fn to_csv<R: Serialize + Default>(rows: &[R]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        w.serialize(R::default()).context("csv header")?;
        let bytes = w.into_inner().context("csv")?;
        let end = bytes.iter().position(|&b| b == b'\n').map_or(0, |k| k + 1);
        return Ok(bytes[..end].to_vec());
    }
    for r in rows {
        w.serialize(r).context("csv row")?;
    }
    w.into_inner().context("csv")
}

/// CSV text with the header `header` and one record per row of `rows`; a row is any serde value
/// that flattens to as many cells (a tuple, a struct; sequences in it give a cell per element).
pub fn to_csv_with_header<R: Serialize>(
    header: &[String],
    rows: impl IntoIterator<Item = R>,
) -> Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(header).context("csv header")?;
    for r in rows {
        w.serialize(r).context("csv row")?;
    }
    w.into_inner().context("csv")
}

/// Write `rows` to `path` as CSV ([`to_csv`]), atomically.
pub fn write_rows_csv<R: Serialize + Default>(path: &Path, rows: &[R]) -> Result<()> {
    let bytes = to_csv(rows).with_context(|| format!("cannot write {}", path.display()))?;
    write_atomic(path, &bytes)
}

/// Numbers of every kind for the tests of the files' text: ties of the rounding, a carry into
/// the next power, subnormals, the extremes, the undefined.
#[cfg(test)]
pub(crate) const NUMBERS_OF_EVERY_KIND: [f64; 14] = [
    0.0,
    -0.0,
    1.0 / 3.0,
    -2.345_678_901_234e-7,
    9.999_999_999_5,
    -9.9995,
    0.125,
    1e300,
    -1e-300,
    5e-324,
    f64::MAX,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default, Serialize)]
    struct R {
        name: String,
        #[serde(serialize_with = "sci9")]
        x: f64,
        #[serde(serialize_with = "finite")]
        y: f64,
        n: Option<u64>,
    }

    /// Text is quoted, not altered; every undefined number is an empty cell; the notation of a
    /// column is the one its helper names.
    #[test]
    fn quotes_text_and_writes_undefined_numbers_as_empty_cells() {
        let rows = [
            R {
                name: "a, \"b\"".into(),
                x: 1.0 / 3.0,
                y: 0.25,
                n: Some(2),
            },
            R {
                name: "c".into(),
                x: f64::NAN,
                y: f64::INFINITY,
                n: None,
            },
        ];
        let text = String::from_utf8(to_csv(&rows).expect("csv")).expect("utf8");
        assert_eq!(
            text,
            "name,x,y,n\n\"a, \"\"b\"\"\",3.333333333e-1,0.25,2\nc,,,\n"
        );
        let empty = String::from_utf8(to_csv::<R>(&[]).expect("csv")).expect("utf8");
        assert_eq!(empty, "name,x,y,n\n");
    }

    #[derive(Default, Serialize)]
    struct Notations {
        #[serde(serialize_with = "sci9")]
        a: f64,
        #[serde(serialize_with = "sci3")]
        b: f64,
        #[serde(serialize_with = "fixed6")]
        c: f64,
        #[serde(serialize_with = "shortest")]
        d: f64,
    }

    /// Each helper's text is `format!`'s, also where it does not fit the stack buffer (40
    /// bytes: `{:.6}` of 1e300 is 307).
    #[test]
    fn every_notation_is_the_format_macros_text_short_or_long() {
        for v in [
            0.1,
            -2.5e-300,
            1.0 / 3.0,
            6.02e23,
            1e300,
            -1.7976931348623157e308,
            5e-324,
        ] {
            let row = Notations {
                a: v,
                b: v,
                c: v,
                d: v,
            };
            let text = String::from_utf8(to_csv(&[row]).expect("csv")).expect("utf8");
            let want = format!("a,b,c,d\n{v:.9e},{v:.3e},{v:.6},{v}\n");
            assert_eq!(text, want);
        }
    }

    /// A header of its own and rows with a sequence inside: a cell per element.
    #[test]
    fn rows_with_a_sequence_flatten_under_a_given_header() {
        #[derive(Serialize)]
        struct Z(#[serde(serialize_with = "shortest_opt")] Option<f64>);
        let header: Vec<String> = ["p", "a", "b", "z"].map(String::from).to_vec();
        let rows = [
            (0u32, vec!["1,5".to_string(), "x".into()], Z(Some(0.25))),
            (1u32, vec!["2".to_string(), "y".into()], Z(None)),
        ];
        let text =
            String::from_utf8(to_csv_with_header(&header, rows).expect("csv")).expect("utf8");
        assert_eq!(text, "p,a,b,z\n0,\"1,5\",x,0.25\n1,2,y,\n");
    }

    #[derive(Default, Serialize)]
    struct Sci {
        #[serde(serialize_with = "sci9")]
        nine: f64,
        #[serde(serialize_with = "sci3")]
        three: f64,
    }

    /// A file written cell by cell has the text of serde rows: numbers of every kind (ties of
    /// the rounding, a carry into the next power, subnormals, the extremes, the undefined).
    #[test]
    fn cells_written_one_by_one_read_as_serde_rows() {
        let values = super::NUMBERS_OF_EVERY_KIND;
        let rows: Vec<Sci> = values.iter().map(|&v| Sci { nine: v, three: v }).collect();
        let by_rows = to_csv(&rows).expect("rows");
        let mut by_cells = b"nine,three\n".to_vec();
        for &v in &values {
            push_sci_cell(&mut by_cells, v, 9);
            by_cells.push(b',');
            push_sci_cell(&mut by_cells, v, 3);
            by_cells.push(b'\n');
        }
        assert_eq!(
            String::from_utf8(by_cells).expect("utf8"),
            String::from_utf8(by_rows).expect("utf8")
        );
    }
}
