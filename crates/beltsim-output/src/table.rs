//! What a study prints at its end: the V_x table and where its files are; and, for a study run
//! in shares, what is missing by task.

use std::path::Path;

use crate::merge::Merged;
use crate::results::Results;

/// Runs listed in a report before it says "and N more".
const SHOWN: usize = 12;

/// `1, 2, 3` for at most 12 ids, then "and N more".
pub fn id_list(ids: &[u32]) -> String {
    let mut s: Vec<String> = ids.iter().take(SHOWN).map(u32::to_string).collect();
    if ids.len() > SHOWN {
        s.push(format!("and {} more", ids.len() - SHOWN));
    }
    s.join(", ")
}

/// A number in a printed table, fixed to `digits` decimals; "-" where it has no value (NaN:
/// the error of one seed, a figure that does not apply to the row).
pub fn fixed(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "-".into()
    }
}

/// A number in a printed table in scientific notation of `digits` decimals; "-" where it has
/// no value.
pub fn sci(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$e}")
    } else {
        "-".into()
    }
}

/// Print the summary table of a study's V_x rows, and where its results are.
pub fn print_table(results: &Results, dir: &Path) {
    print!("{}", vx_table(results));
    println!(
        "results in {} (results.csv, results.json, vx.png, profile_*.png, study.rrd)",
        dir.display()
    );
}

/// The V_x rows as a text table: the point, one column per axis headed by its key (one column
/// "parameters", empty, for a study without axes), the mean (m/s), its standard error across
/// seeds, the one from the runs' own time averages, and the seeds; "-" where a figure has no
/// value (one seed). Each column as wide as its widest cell; numbers right-aligned.
pub fn vx_table(results: &Results) -> String {
    let number = |v: f64| fixed(v, 6);
    let axes: Vec<&str> = if results.axes.is_empty() {
        vec!["parameters"]
    } else {
        results.axes.iter().map(String::as_str).collect()
    };
    let mut header = vec!["point"];
    header.extend(&axes);
    header.extend(["V_x [m/s]", "sem", "sem within", "seeds"]);
    let mut rows: Vec<Vec<String>> = Vec::new();
    for r in results.rows.iter().filter(|r| r.observable == "vx") {
        let mut row = vec![r.point.to_string()];
        row.extend((0..axes.len()).map(|i| r.params.get(i).cloned().unwrap_or_default()));
        row.extend([
            number(r.mean),
            number(r.sem),
            number(r.sem_within.unwrap_or(f64::NAN)),
            r.n.to_string(),
        ]);
        rows.push(row);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|row| row[c].chars().count())
                .chain([header[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    // The point and the axes' values to the left, the figures to the right.
    let left = 1 + axes.len();
    let line = |cells: &[&str]| {
        let mut s = String::new();
        for (c, cell) in cells.iter().enumerate() {
            let w = widths[c];
            let piece = if c < left {
                format!("{cell:<w$}")
            } else {
                format!("{cell:>w$}")
            };
            if c > 0 {
                s.push_str("  ");
            }
            s.push_str(&piece);
        }
        s.trim_end().to_string() + "\n"
    };
    let mut out = line(&header);
    for row in &rows {
        let cells: Vec<&str> = row.iter().map(String::as_str).collect();
        out.push_str(&line(&cells));
    }
    out
}

/// Print (to stderr) the study's failed runs, if any, and where their reasons are.
pub fn print_failed(r: &Results) {
    if !r.failed_runs.is_empty() {
        eprintln!(
            "{} runs failed: {} (each one's reason in runs/run-NNNNN.failed.txt)",
            r.failed_runs.len(),
            id_list(&r.failed_runs)
        );
    }
}

/// Print (to stderr) the failed runs and, by task, the missing ones with the command that
/// finishes them.
pub fn print_missing(a: &Merged) {
    let r = &a.results;
    print_failed(r);
    if a.complete() {
        return;
    }
    for t in &a.incomplete {
        if t.has_partial {
            eprintln!(
                "task {} of {}: {} runs without a record: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                id_list(&t.missing)
            );
        } else {
            eprintln!(
                "task {} of {}: no partial aggregate (the task failed, was cancelled or has not run); its {} runs: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                id_list(&t.missing)
            );
        }
    }
    eprintln!(
        "to finish the study: beltsim run --resume {} --launcher slurm (resubmits only these tasks), \
         or on one machine: beltsim run --resume {}",
        a.dir.display(),
        a.dir.display()
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::Row;

    fn vx_row(point: u32, params: &[&str], mean: f64, sem: f64, n: u64) -> Row {
        Row {
            point,
            params: params.iter().map(|p| p.to_string()).collect(),
            observable: "vx".into(),
            z_d: None,
            mean,
            sem,
            mean_cv: None,
            sem_cv: None,
            sem_within: Some(0.000437),
            n,
            samples: Some(4500),
        }
    }

    fn results(axes: &[&str], rows: Vec<Row>) -> Results {
        Results {
            study: "s".into(),
            axes: axes.iter().map(|a| a.to_string()).collect(),
            seeds: 4,
            rows,
            runs: Vec::new(),
            failed_runs: Vec::new(),
            missing_runs: Vec::new(),
            telemetry: None,
        }
    }

    #[test]
    fn the_table_heads_each_axis_with_its_key_and_aligns_the_figures() {
        let mut rho = vx_row(0, &["12.0", "stratified"], 1.08, 0.04, 4);
        rho.observable = "rho".into();
        let r = results(
            &["belt.frequency_hz", "particles.size_draw"],
            vec![
                vx_row(0, &["12.0", "stratified"], 0.000256, 0.000151, 4),
                rho,
                vx_row(1, &["120.0", "independent"], 0.247043, f64::NAN, 1),
            ],
        );
        let text = vx_table(&r);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert_eq!(
            lines[0],
            "point  belt.frequency_hz  particles.size_draw  V_x [m/s]       sem  sem within  seeds"
        );
        assert_eq!(
            lines[1],
            "0      12.0               stratified            0.000256  0.000151    0.000437      4"
        );
        // One seed: no standard error across seeds.
        assert_eq!(
            lines[2],
            "1      120.0              independent           0.247043         -    0.000437      1"
        );
    }

    #[test]
    fn a_number_without_a_value_prints_as_a_dash() {
        assert_eq!(super::sci(1.2345e-3, 2), "1.23e-3");
        assert_eq!(super::fixed(0.054017, 5), "0.05402");
        for v in [f64::NAN, f64::INFINITY] {
            assert_eq!(super::sci(v, 2), "-");
            assert_eq!(super::fixed(v, 3), "-");
        }
    }

    #[test]
    fn a_study_without_axes_has_an_empty_parameters_column() {
        let r = results(&[], vec![vx_row(0, &[], 0.1, 0.01, 8)]);
        let text = vx_table(&r);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "point  parameters  V_x [m/s]       sem  sem within  seeds",
                "0                   0.100000  0.010000    0.000437      8",
            ]
        );
    }
}
