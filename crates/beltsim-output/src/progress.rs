//! Progress on stderr. On a terminal, `indicatif` bars redrawn in place (at most 10 times a
//! second), each line fitted to the terminal's width: the bar takes the columns the text leaves,
//! and a text too long for the terminal is cut, so that no line wraps. Off a terminal (logs,
//! CI), a line every 10%.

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

/// Columns of the terminal on stderr (80 where it does not say). indicatif fills each line to
/// this width and lets the terminal move to the next line.
fn term_width() -> usize {
    let (_, cols) = console::Term::stderr().size();
    if cols == 0 {
        80
    } else {
        usize::from(cols)
    }
}

/// The text after the bar of a line `PREFIX [BAR] HEAD STATUS TAIL`: the status is cut so that
/// the line, with a bar of [`MIN_BAR`] columns, fits `width` (then the tail, the head last); the
/// bar takes the columns left.
fn line_text(prefix: &str, head: &str, status: &str, tail: &str, width: usize) -> String {
    // "PREFIX [" + "] " around the bar.
    let room = width.saturating_sub(console::measure_text_width(prefix) + 4 + MIN_BAR);
    let msg = [head, status, tail]
        .iter()
        .filter(|t| !t.is_empty())
        .copied()
        .collect::<Vec<_>>()
        .join(" ");
    if console::measure_text_width(&msg) <= room {
        return msg;
    }
    let fixed = console::measure_text_width(head) + console::measure_text_width(tail) + 2;
    if fixed < room {
        let cut: Cow<'_, str> = console::truncate_str(status, room - fixed, "…");
        return format!("{head} {cut} {tail}");
    }
    console::truncate_str(&format!("{head} {tail}"), room, "…").into_owned()
}

fn style(indent: &str) -> ProgressStyle {
    ProgressStyle::with_template(&format!("{indent}{{prefix}} [{{wide_bar}}] {{msg}}"))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("#>-")
}

/// A bar not yet drawn, with its length, style and prefix (the label cut to a third of the
/// terminal, the rest of the line being its status), all set before anything draws it.
fn configured(label: &str, indent: &str) -> ProgressBar {
    let b = ProgressBar::hidden();
    b.set_length(STEPS);
    b.set_style(style(indent));
    b.set_prefix(console::truncate_str(label, term_width() / 3, "…").into_owned());
    b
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
        Self::drawn_by(label, enabled, None)
    }

    /// A bar drawn on stderr by itself, or as a line of `multi`.
    fn drawn_by(label: &str, enabled: bool, multi: Option<&MultiProgress>) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = configured(label, "");
            match multi {
                Some(m) => m.add(b),
                None => {
                    b.set_draw_target(ProgressDrawTarget::stderr_with_hz(HZ));
                    b
                }
            }
        });
        Self {
            label: label.to_string(),
            start: Instant::now(),
            last_decile: -1,
            bar,
            enabled,
        }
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
                b.set_message(line_text(
                    &b.prefix(),
                    &format!("{:5.1}%", 100.0 * f),
                    status,
                    &format!("elapsed {elapsed:.0}s ETA {}", eta(elapsed, f)),
                    term_width(),
                ));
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
        let multi = (enabled && std::io::stderr().is_terminal())
            .then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(HZ)));
        Self {
            bar: Bar::drawn_by(label, enabled, multi.as_ref()),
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
                    let b = multi.add(configured(&format!("{:<28}", r.label), "  "));
                    self.rows.push((r.label.clone(), b.clone()));
                    b
                }
            };
            b.set_message(line_text(
                &format!("  {}", b.prefix()),
                &format!("{:5.1}%", 100.0 * r.fraction.clamp(0.0, 1.0)),
                "",
                &format!("ETA {}", eta(r.elapsed_s, r.fraction)),
                width,
            ));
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

    /// The status is cut so that prefix, brackets, a bar of [`MIN_BAR`] columns and the text
    /// fit the terminal, the percentage, elapsed time and ETA kept whole; a text that fits is
    /// left whole.
    #[test]
    fn a_long_status_is_cut_to_the_width() {
        let status = "12/40 runs, 3 running, 1 failed";
        let tail = "elapsed 120s ETA 300s";
        let t = line_text("study", " 42.0%", status, tail, 60);
        let line = 5 + 4 + MIN_BAR + console::measure_text_width(&t);
        assert_eq!(line, 60, "{t}");
        assert!(
            t.starts_with(" 42.0% 12/40 runs") && t.ends_with("… elapsed 120s ETA 300s"),
            "{t}"
        );
        assert_eq!(
            line_text("study", " 42.0%", status, tail, 200),
            format!(" 42.0% {status} {tail}")
        );
        // Narrower than the percentage and the times: cut at the end, still within the width.
        let t = line_text("study", " 42.0%", status, tail, 30);
        assert_eq!(5 + 4 + MIN_BAR + console::measure_text_width(&t), 30, "{t}");
    }
}
