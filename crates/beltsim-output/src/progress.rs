//! Progress on stderr. On a terminal, `indicatif` bars redrawn in place (at most 10 times a
//! second), each line fitted to the terminal's width: the bar takes the columns the text leaves,
//! and a text too long for the terminal is cut, so that no line wraps. Off a terminal (logs, CI),
//! a line every 10%.

use std::borrow::Cow;
use std::io::IsTerminal;
use std::time::Instant;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Positions of a bar: the fraction done in steps of 1/1000.
const STEPS: u64 = 1000;
/// Redraws per second at most.
const HZ: u8 = 10;
/// Columns the bar keeps at least, the text being cut to leave them.
const MIN_BAR: usize = 10;

fn eta(elapsed: f64, f: f64) -> String {
    if f > 1e-3 {
        format!("{:.0}s", elapsed * (1.0 - f) / f)
    } else {
        "?".into()
    }
}

/// Columns of the terminal on stderr (80 where it does not say).
fn term_width() -> usize {
    let (_, cols) = console::Term::stderr().size();
    if cols == 0 {
        80
    } else {
        usize::from(cols)
    }
}

/// A bar line `PREFIX [BAR] MSG`: `msg` is cut so that the line, with a bar of [`MIN_BAR`]
/// columns, fits `width`; the bar takes what is left.
fn fitted<'a>(prefix: &str, msg: &'a str, width: usize) -> Cow<'a, str> {
    // "PREFIX [" + "] " around the bar, and one column spare against an early wrap.
    let fixed = console::measure_text_width(prefix) + 4 + 1 + MIN_BAR;
    console::truncate_str(msg, width.saturating_sub(fixed), "…")
}

fn style(indent: &str) -> ProgressStyle {
    ProgressStyle::with_template(&format!("{indent}{{prefix}} [{{wide_bar}}] {{msg}}"))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("#>-")
}

fn position(fraction: f64) -> u64 {
    (fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64
}

/// Progress of one long task.
#[derive(Debug)]
pub struct Bar {
    label: String,
    start: Instant,
    last_decile: i64,
    /// The terminal bar; `None` off a terminal.
    bar: Option<ProgressBar>,
    enabled: bool,
}

impl Bar {
    /// A bar titled `label`; `enabled = false` draws nothing.
    pub fn new(label: &str, enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b =
                ProgressBar::with_draw_target(Some(STEPS), ProgressDrawTarget::stderr_with_hz(HZ));
            Self::setup(&b, label, "");
            b
        });
        Self {
            label: label.to_string(),
            start: Instant::now(),
            last_decile: -1,
            bar,
            enabled,
        }
    }

    fn setup(b: &ProgressBar, label: &str, indent: &str) {
        b.set_style(style(indent));
        // The label is cut to a third of the terminal, the rest of the line being its status.
        b.set_prefix(console::truncate_str(label, term_width() / 3, "…").into_owned());
    }

    /// Report `fraction` in [0, 1] done, with a status text.
    pub fn update(&mut self, fraction: f64, status: &str) {
        if !self.enabled {
            return;
        }
        let f = fraction.clamp(0.0, 1.0);
        let elapsed = self.start.elapsed().as_secs_f64();
        match &self.bar {
            Some(b) => {
                let msg = format!(
                    "{:5.1}% {status} elapsed {elapsed:.0}s ETA {}",
                    100.0 * f,
                    eta(elapsed, f)
                );
                let prefix = b.prefix();
                b.set_message(fitted(&prefix, &msg, term_width()).into_owned());
                b.set_position(position(f));
            }
            None => {
                let decile = (f * 10.0).floor() as i64;
                if decile > self.last_decile {
                    self.last_decile = decile;
                    eprintln!(
                        "{}: {:3.0}% {} (elapsed {:.1}s, ETA {})",
                        self.label,
                        100.0 * f,
                        status,
                        elapsed,
                        eta(elapsed, f)
                    );
                }
            }
        }
    }

    /// End the bar: it stays on the terminal as last drawn.
    pub fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.abandon();
        }
    }
}

/// One row of a [`Board`]: a running item with its own bar.
#[derive(Clone, Debug)]
pub struct Row {
    /// Label, e.g. "run 12 (point 3, seed 2)".
    pub label: String,
    /// Fraction done.
    pub fraction: f64,
    /// Time it has run (s).
    pub elapsed_s: f64,
}

/// A study bar with one bar per running item under it (an `indicatif` `MultiProgress`), redrawn
/// in place on a terminal; off a terminal, a line every 10% of the study as [`Bar`] does.
#[derive(Debug)]
pub struct Board {
    bar: Bar,
    multi: Option<MultiProgress>,
    /// The bars of the rows drawn, by label, in the order they appeared.
    rows: Vec<(String, ProgressBar)>,
}

impl Board {
    /// A board titled `label`; `enabled = false` draws nothing.
    pub fn new(label: &str, enabled: bool) -> Self {
        let mut bar = Bar::new(label, enabled);
        let multi = bar.bar.take().map(|b| {
            let m = MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(HZ));
            bar.bar = Some(m.add(b));
            m
        });
        Self {
            bar,
            multi,
            rows: Vec::new(),
        }
    }

    /// Redraw: the study at `fraction` with `status`, and `rows` under it (a row no longer in
    /// `rows` is removed).
    pub fn update(&mut self, fraction: f64, status: &str, rows: &[Row]) {
        self.bar.update(fraction, status);
        let Some(multi) = &self.multi else {
            return;
        };
        self.rows.retain(|(label, b)| {
            let keep = rows.iter().any(|r| &r.label == label);
            if !keep {
                b.finish_and_clear();
                multi.remove(b);
            }
            keep
        });
        let width = term_width();
        for r in rows {
            let b = match self.rows.iter().find(|(l, _)| *l == r.label) {
                Some((_, b)) => b.clone(),
                None => {
                    let b = multi.add(ProgressBar::hidden());
                    b.set_length(STEPS);
                    Bar::setup(&b, &format!("{:<28}", r.label), "  ");
                    self.rows.push((r.label.clone(), b.clone()));
                    b
                }
            };
            let msg = format!(
                "{:5.1}% ETA {}",
                100.0 * r.fraction.clamp(0.0, 1.0),
                eta(r.elapsed_s, r.fraction)
            );
            let prefix = format!("  {}", b.prefix());
            b.set_message(fitted(&prefix, &msg, width).into_owned());
            b.set_position(position(r.fraction));
        }
    }

    /// End the board: the rows are cleared, the study bar stays as last drawn.
    pub fn finish(&mut self) {
        for (_, b) in self.rows.drain(..) {
            b.finish_and_clear();
        }
        self.bar.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The text of a line is cut so that prefix, brackets, a bar of [`MIN_BAR`] columns and the
    /// text fit the terminal, and left whole when it fits.
    #[test]
    fn a_long_status_is_cut_to_the_width() {
        let msg = "42.0% 12/40 runs, 3 running, 1 failed elapsed 120s ETA 300s";
        let cut = fitted("study", msg, 40);
        let line = 5 + 4 + MIN_BAR + console::measure_text_width(&cut);
        assert!(line < 40, "{line} columns: {cut}");
        assert_eq!(line, 39, "{cut}");
        assert_eq!(fitted("study", msg, 200), msg);
    }
}
