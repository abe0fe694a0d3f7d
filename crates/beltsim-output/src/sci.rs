//! Scientific notation with a fixed number of decimals, the text of `format!("{v:.9e}")`, at
//! a fraction of its cost: a series file holds tens of thousands of numbers, and the standard
//! formatter's exact mode (about 220 ns a number here) was most of a short run's writing.
//!
//! The digits come from one multiplication in floating point: `q`, the nearest integer to
//! `|v| 10^(decimals - e)` with `e` the power of ten of `v`'s first digit, is the
//! `decimals + 1` digits of the text. The power of ten is the f64 nearest to it (a table read
//! from decimal text), so the product is within 2 units in its last place of the exact one,
//! less than 4e-6 for a product below 2^34 (`decimals` up to 9). Where the product's fraction
//! is farther than 1e-3 from one half, and the product farther than 1e-3 from the ends of its
//! range, its nearest integer is the exact value's, which is what the standard formatter
//! writes. Otherwise (one number in about five hundred), for zero, non-finite numbers and those
//! below about 1e-291 (whose power of ten would be past the table's 10^300), and for more than
//! 9 decimals, the standard formatter writes the text. The digits of `q` are written two at a
//! time, from a table. The test compares the two texts on about two million numbers of every
//! kind, ties and their neighbours among them, at 0 to 3, 9 and 10 decimals.

use std::fmt::{self, Write};
use std::sync::OnceLock;

/// The most decimals [`write_sci`] rounds itself (the product stays below 2^34); more go to
/// the standard formatter.
const MAX_DECIMALS: usize = 9;

/// 10^k for k = 0..=10, exact in f64.
const EXACT_POW10: [f64; MAX_DECIMALS + 2] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10];

/// How close (in units of the last digit) the product may come to a tie or to its range's
/// ends before the standard formatter decides: far above the product's error (4e-6).
const MARGIN: f64 = 1e-3;

/// Powers of ten whose products stay exact to the bound above: 10^k for |k| <= `POWERS`, so
/// that every power is a normal f64 (a subnormal one would be less precise).
const POWERS: i32 = 300;

/// The f64 nearest to 10^k, from the decimal text `1e{k}` (a table made on first use), or
/// `None` where |k| > `POWERS`.
fn pow10(k: i32) -> Option<f64> {
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    let table = TABLE.get_or_init(|| {
        (-POWERS..=POWERS)
            .map(|k| format!("1e{k}").parse().unwrap_or(f64::NAN))
            .collect()
    });
    let at = usize::try_from(k.checked_add(POWERS)?).ok()?;
    table.get(at).copied().filter(|p| p.is_normal())
}

/// The two digits of 0 to 99, in turn: `PAIRS[2 k..2 k + 2]` is the text of `k`, `"07"` for 7.
const PAIRS: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut k = 0;
    while k < 100 {
        t[2 * k] = b'0' + (k / 10) as u8;
        t[2 * k + 1] = b'0' + (k % 10) as u8;
        k += 1;
    }
    t
};

/// The longest text [`sci_text`] gives: a sign, `MAX_DECIMALS + 1` digits, the point, "e", the
/// exponent's sign and its three digits.
const TEXT_MAX: usize = MAX_DECIMALS + 8;

/// A number's text in scientific notation, on the stack ([`sci_text`]).
#[derive(Debug, Clone, Copy)]
pub struct SciText {
    bytes: [u8; TEXT_MAX],
    len: usize,
}

impl SciText {
    /// The text's bytes: ASCII digits, signs, the point and "e".
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The text.
    pub fn as_str(&self) -> Result<&str, fmt::Error> {
        std::str::from_utf8(self.as_bytes()).map_err(|_| fmt::Error)
    }
}

/// The text of `format!("{v:.decimals$e}")` (`-1.234567890e-3`, `2.500e0`) where this module
/// decides it, `None` where the standard formatter must write it (see the module).
pub fn sci_text(v: f64, decimals: usize) -> Option<SciText> {
    let mut t = SciText {
        bytes: [0; TEXT_MAX],
        len: 0,
    };
    t.len = sci_into(&mut t.bytes, v, decimals)?;
    Some(t)
}

/// Append the text of `format!("{v:.decimals$e}")` to `out` ([`sci_text`], or the standard
/// formatter). The text is written in place at the end of `out`: built on the stack and
/// copied, its bytes were read back in one wide load right after their narrow stores, which
/// stalls the load, and with the copy of its decimals by a `memcpy` call that was half the
/// time a number took.
pub fn push_sci(out: &mut Vec<u8>, v: f64, decimals: usize) {
    let start = out.len();
    out.resize(start + TEXT_MAX, 0);
    let written = out[start..]
        .first_chunk_mut::<TEXT_MAX>()
        .and_then(|tail| sci_into(tail, v, decimals));
    match written {
        Some(len) => out.truncate(start + len),
        None => {
            out.truncate(start);
            out.extend_from_slice(format!("{v:.decimals$e}").as_bytes());
        }
    }
}

/// Write the text of [`sci_text`] into `b` and give its length; `None` (and `b` in any state)
/// where the standard formatter must write it.
fn sci_into(b: &mut [u8; TEXT_MAX], v: f64, decimals: usize) -> Option<usize> {
    let (q, exponent) = digits(v, decimals)?;
    // The digits, last two first ([`PAIRS`]), from two halves of at most five digits each,
    // which run side by side; `q` has `decimals + 1` digits, at most ten. They fill the first
    // ten places of `figures` (zeros ahead of them); the nine after pad the copy below.
    let mut figures = [b'0'; 10 + MAX_DECIMALS];
    let (mut high, mut low) = ((q / 100_000) as u32, (q % 100_000) as u32);
    for at in [3, 1] {
        let (h, l) = ((high % 100) as usize, (low % 100) as usize);
        figures[at..at + 2].copy_from_slice(&PAIRS[2 * h..2 * h + 2]);
        figures[at + 5..at + 7].copy_from_slice(&PAIRS[2 * l..2 * l + 2]);
        (high, low) = (high / 100, low / 100);
    }
    figures[0] = b'0' + high as u8;
    figures[5] = b'0' + low as u8;
    let first = 10 - (decimals + 1);
    // Sign, first digit, point and the others, "e", the exponent's sign and its digits (at
    // most 3); a sign not needed is overwritten by what follows. The decimals are copied as
    // nine bytes whatever their number (a copy of a length known at compile time, not a call
    // of memcpy), the places past them written over next or left past the text's end.
    let mut at = usize::from(v < 0.0);
    b[0] = b'-';
    b[at] = figures[first];
    b[at + 1] = b'.';
    if let (Some(to), Some(from)) = (
        b[at + 2..].first_chunk_mut::<MAX_DECIMALS>(),
        figures[first + 1..].first_chunk::<MAX_DECIMALS>(),
    ) {
        *to = *from;
    }
    at += 1 + if decimals > 0 { 1 + decimals } else { 0 };
    b[at] = b'e';
    b[at + 1] = b'-';
    at += 1 + usize::from(exponent < 0);
    let e = exponent.unsigned_abs() as usize;
    if e >= 100 {
        b[at] = b'0' + (e / 100) as u8;
        at += 1;
    }
    let pair = &PAIRS[2 * (e % 100)..2 * (e % 100) + 2];
    if e >= 10 {
        b[at..at + 2].copy_from_slice(pair);
        at += 2;
    } else {
        b[at] = pair[1];
        at += 1;
    }
    Some(at)
}

/// Write `v` as `format!("{v:.decimals$e}")` does ([`sci_text`], or the standard formatter).
pub fn write_sci(w: &mut dyn Write, v: f64, decimals: usize) -> fmt::Result {
    match sci_text(v, decimals) {
        Some(t) => w.write_str(t.as_str()?),
        None => write!(w, "{v:.decimals$e}"),
    }
}

/// The `decimals + 1` digits of `|v|` rounded, as an integer in `[10^decimals, 10^(decimals +
/// 1))`, and the power of ten of the first; `None` where the standard formatter decides (see
/// the module).
fn digits(v: f64, decimals: usize) -> Option<(u64, i32)> {
    if !v.is_normal() || decimals > MAX_DECIMALS {
        return None;
    }
    let a = v.abs();
    let d = decimals as i32;
    let low = EXACT_POW10[decimals];
    let high = EXACT_POW10[decimals + 1];
    // The first digit's power from the binary exponent: v = 1.f 2^b, so log10 v lies in
    // [b log10 2, (b + 1) log10 2), and the power is floor(b log10 2) or one above
    // (78913 / 2^18 is log10 2 to 3e-6; an estimate one off is corrected below).
    let b = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    let mut e = (b * 78913) >> 18;
    for _ in 0..3 {
        let scaled = a * pow10(d - e)?;
        // Near a tie, or near where the rounding moves to the next power: not decided here.
        let near = |edge: f64| (scaled - edge).abs() < MARGIN;
        // The product is positive and below 2^37 (2^34 once `e` is right, 10 times that with
        // the estimate one low): truncation is its floor.
        if near(low - 0.5) || near(high - 0.5) || near((scaled as u64) as f64 + 0.5) {
            return None;
        }
        if scaled < low - 0.5 {
            e -= 1;
            continue;
        }
        if scaled > high - 0.5 {
            e += 1;
            continue;
        }
        // Not near a tie: the floor of `scaled + 0.5` is its nearest integer.
        return Some(((scaled + 0.5) as u64, e));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use beltsim_physics::rng::Rng;

    fn fast(v: f64, decimals: usize) -> String {
        let mut s = String::new();
        write_sci(&mut s, v, decimals).expect("write to a String");
        s
    }

    fn check(v: f64) {
        for decimals in [9, 3, 2, 1, 0, 10] {
            let standard = format!("{v:.decimals$e}");
            let mut pushed = b"x,".to_vec();
            push_sci(&mut pushed, v, decimals);
            assert_eq!(pushed, format!("x,{standard}").into_bytes(), "{v:e} pushed");
            assert_eq!(
                fast(v, decimals),
                standard,
                "{v:e} ({:#018x}) at {decimals} decimals",
                v.to_bits()
            );
        }
    }

    /// The text is the standard formatter's for every kind of number: random bit patterns
    /// (all magnitudes, subnormals, both signs), numbers of few digits, powers of ten and their
    /// neighbours (carries into the next power), exact ties of the rounding and the numbers
    /// next to them, and the extremes.
    #[test]
    fn every_number_gets_the_standard_formatters_text() {
        let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
        for _ in 0..300_000 {
            let v = f64::from_bits(rng.next_u64());
            if v.is_finite() {
                check(v);
            }
        }
        for _ in 0..100_000 {
            // Uniform in [-1, 1) times a power of ten, and a few-digit decimal.
            let u = rng.range(-1.0, 1.0);
            let p = rng.below(40) as i32 - 20;
            check(u * 10f64.powi(p));
            check(rng.below(100_000) as f64 * 10f64.powi(p));
        }
        for p in -300..=300 {
            let t = 10f64.powi(p);
            for v in [t, t.next_up(), t.next_down(), 9.9999999995 * t, 9.9995 * t] {
                check(v);
                check(-v);
            }
        }
        // Exact ties: integers with 11 (or 5, for 3 decimals) digits ending in 5, scaled by
        // powers of two, and their neighbours.
        for k in 0..2000u64 {
            for base in [10_000_000_000 + 10 * k + 5, 10_000 + 10 * (k % 9000) + 5] {
                for shift in [-40, -3, 0, 7, 30] {
                    let v = base as f64 * 2f64.powi(shift);
                    for w in [v, v.next_up(), v.next_down()] {
                        check(w);
                    }
                }
            }
        }
        // The doubles nearest to decimal ties (not ties themselves: within a unit in the last
        // place of one, where the product's own error matters) and their neighbours.
        for _ in 0..100_000 {
            let p = rng.below(560) as i32 - 280;
            for digits in [
                1_000_000_000 + rng.below(9_000_000_000),
                1000 + rng.below(9000),
            ] {
                let v: f64 = format!("{digits}5e{p}").parse().expect("a decimal");
                for w in [v, v.next_up(), v.next_down()] {
                    check(w);
                }
            }
        }
        for v in [
            0.0,
            -0.0,
            0.1,
            0.25,
            1.0 / 3.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE.next_up(),
            5e-324,
            f64::EPSILON,
        ] {
            check(v);
        }
    }
}
