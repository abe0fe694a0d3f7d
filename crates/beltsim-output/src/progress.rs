//! A terminal progress bar on stderr: redrawn in place on a terminal (at most 10 times a
//! second), a line every 10% otherwise (logs, CI).

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Progress of one long task.
#[derive(Debug)]
pub struct Bar {
    label: String,
    start: Instant,
    last_draw: Option<Instant>,
    last_decile: i64,
    tty: bool,
    enabled: bool,
}

impl Bar {
    /// A bar titled `label`; `enabled = false` draws nothing.
    pub fn new(label: &str, enabled: bool) -> Self {
        Self {
            label: label.to_string(),
            start: Instant::now(),
            last_draw: None,
            last_decile: -1,
            tty: std::io::stderr().is_terminal(),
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
        let eta = if f > 1e-3 {
            format!("{:.0}s", elapsed * (1.0 - f) / f)
        } else {
            "?".into()
        };
        if self.tty {
            let now = Instant::now();
            if self
                .last_draw
                .is_some_and(|t| now - t < Duration::from_millis(100))
                && f < 1.0
            {
                return;
            }
            self.last_draw = Some(now);
            let width = 30;
            let filled = (f * width as f64).round() as usize;
            eprint!(
                "\r{} [{}{}] {:5.1}% {} elapsed {:.0}s ETA {}   ",
                self.label,
                "#".repeat(filled),
                "-".repeat(width - filled),
                100.0 * f,
                status,
                elapsed,
                eta
            );
            let _ = std::io::stderr().flush();
        } else {
            let decile = (f * 10.0).floor() as i64;
            if decile > self.last_decile {
                self.last_decile = decile;
                eprintln!(
                    "{}: {:3.0}% {} (elapsed {:.1}s, ETA {})",
                    self.label,
                    100.0 * f,
                    status,
                    elapsed,
                    eta
                );
            }
        }
    }

    /// End the bar (newline on a terminal).
    pub fn finish(&mut self) {
        if self.enabled && self.tty {
            eprintln!();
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

/// A study bar with one bar per running item under it, redrawn in place on a terminal (at most
/// 10 times a second); off a terminal, a line every 10% of the study as [`Bar`] does.
#[derive(Debug)]
pub struct Board {
    bar: Bar,
    drawn: usize,
    last: Option<Instant>,
}

fn eta(elapsed: f64, f: f64) -> String {
    if f > 1e-3 {
        format!("{:.0}s", elapsed * (1.0 - f) / f)
    } else {
        "?".into()
    }
}

fn bar_text(f: f64, width: usize) -> String {
    let filled = (f.clamp(0.0, 1.0) * width as f64).round() as usize;
    format!("[{}{}]", "#".repeat(filled), "-".repeat(width - filled))
}

impl Board {
    /// A board titled `label`; `enabled = false` draws nothing.
    pub fn new(label: &str, enabled: bool) -> Self {
        Self {
            bar: Bar::new(label, enabled),
            drawn: 0,
            last: None,
        }
    }

    /// Redraw: the study at `fraction` with `status`, and `rows` under it.
    pub fn update(&mut self, fraction: f64, status: &str, rows: &[Row]) {
        if !self.bar.enabled {
            return;
        }
        if !self.bar.tty {
            self.bar.update(fraction, status);
            return;
        }
        let now = Instant::now();
        if self
            .last
            .is_some_and(|t| now - t < Duration::from_millis(100))
            && fraction < 1.0
        {
            return;
        }
        self.last = Some(now);
        let mut out = String::new();
        if self.drawn > 0 {
            out += &format!("\x1b[{}A", self.drawn);
        }
        let elapsed = self.bar.start.elapsed().as_secs_f64();
        out += &format!(
            "\r\x1b[2K{} {} {:5.1}% {} elapsed {:.0}s ETA {}\n",
            self.bar.label,
            bar_text(fraction, 30),
            100.0 * fraction,
            status,
            elapsed,
            eta(elapsed, fraction)
        );
        for r in rows {
            out += &format!(
                "\r\x1b[2K  {:<28} {} {:5.1}% ETA {}\n",
                r.label,
                bar_text(r.fraction, 20),
                100.0 * r.fraction,
                eta(r.elapsed_s, r.fraction)
            );
        }
        // Clear lines left over from a longer previous drawing.
        let lines = 1 + rows.len();
        for _ in lines..self.drawn {
            out += "\r\x1b[2K\n";
        }
        let total = lines.max(self.drawn);
        if total > lines {
            out += &format!("\x1b[{}A", total - lines);
        }
        self.drawn = lines;
        eprint!("{out}");
        let _ = std::io::stderr().flush();
    }

    /// End the board.
    pub fn finish(&mut self) {
        self.drawn = 0;
    }
}
