//! The files and the terminal report of `beltsim convergence`: CSV tables, the
//! work-precision figures and recording, `convergence.json`.

use std::path::Path;

use anyhow::Result;
use beltsim_output::atomic::write_atomic;
use beltsim_output::plot::{self, log10, Curve};
use beltsim_output::recorder::Recorder;
use beltsim_output::table::{fixed, sci};
use beltsim_output::tabular::write_rows_csv as write_csv;
use serde::Serialize;

use super::integration::{schemes, WpRow};
use super::statistical::{StatRow, StatSummary};

#[derive(Serialize)]
pub(super) struct Report<'a> {
    pub scene: String,
    pub name: &'a str,
    pub statistical: &'a [StatRow],
    pub seeds_ladder: &'a [StatRow],
    pub summary: &'a StatSummary,
    pub collision: &'a [WpRow],
    pub belt: &'a [WpRow],
}

/// The work-precision cases, as `convergence.rrd` names them (`work_precision/<case>/<scheme>`).
pub(super) const CASES: [&str; 2] = ["collision", "belt-trajectory"];

/// The timeline of the work-precision series: 100 log10 of the wall time in seconds, a sequence
/// (a duration timeline cannot carry the negative logarithms).
pub(super) const WALL_TIMELINE: &str = "log10_wall_s_x100";

/// Write the work-precision tables and figures into `out` and log them to `rec`.
pub(super) fn work_precision(
    out: &Path,
    name: &str,
    coll: &[WpRow],
    belt: &[WpRow],
    rec: &Recorder,
) -> Result<()> {
    write_csv(&out.join("work_precision_collision.csv"), coll)?;
    write_csv(&out.join("work_precision_belt.csv"), belt)?;
    for (rows, file, title, which) in [
        (
            coll,
            "work_precision_collision.png",
            "isolated collision: restitution error against wall time per collision",
            CASES[0],
        ),
        (
            belt,
            "work_precision_belt.png",
            "belt scene: rms position error after 1/4 cycle against wall time",
            CASES[1],
        ),
    ] {
        let curves: Vec<Curve> = schemes()
            .iter()
            .map(|s| {
                let r: Vec<&WpRow> = rows
                    .iter()
                    .filter(|r| r.case == which && r.scheme == s.name() && r.outcome == "ok")
                    .collect();
                Curve {
                    label: s.name().into(),
                    x: r.iter().map(|r| log10(r.wall_s)).collect(),
                    y: r.iter().map(|r| log10(r.error)).collect(),
                    err: vec![],
                }
            })
            .collect();
        plot::write_png(
            &out.join(file),
            &format!("{name}: {title}"),
            "log10 wall time [s]",
            "log10 error",
            &curves,
        )?;
        for r in rows.iter().filter(|r| r.case == which && r.outcome == "ok") {
            rec.point_series(
                &format!("work_precision/{which}/{}", r.scheme),
                WALL_TIMELINE,
                100.0 * log10(r.wall_s),
                log10(r.error),
            )?;
        }
    }
    Ok(())
}

/// Write `convergence.json` and print the summary.
pub(super) fn finish(out: &Path, report: &Report<'_>) -> Result<()> {
    write_atomic(
        &out.join("convergence.json"),
        &serde_json::to_vec_pretty(report)?,
    )?;
    print_report(out, report);
    Ok(())
}

fn print_report(out: &Path, r: &Report<'_>) {
    let s = r.summary;
    println!("statistical error of V_x ({} seeds):", s.seeds);
    println!(
        "  {:>8} {:>10} {:>10} {:>12} {:>12} {:>12} {:>10}",
        "cycles", "sim [s]", "core [s]", "V_x [m/s]", "sem across", "sem within", "rho rel"
    );
    for x in r.statistical {
        println!(
            "  {:>8} {:>10} {:>10} {:>12} {:>12} {:>12} {:>10}",
            x.window_cycles,
            fixed(x.sim_time_s, 3),
            fixed(x.core_s, 2),
            fixed(x.vx_m_s, 5),
            sci(x.sem_across_m_s, 2),
            sci(x.sem_within_m_s, 2),
            fixed(x.rho_rel_sem, 3)
        );
    }
    let fitted = s.fit_prefactor_m_s.is_finite() && s.fit_exponent.is_finite();
    let fit = if fitted {
        format!(
            "fit sem = {:.3e} T^{:.3} (T in cycles)",
            s.fit_prefactor_m_s, s.fit_exponent
        )
    } else {
        // The fit takes the windows of 2 cycles or more: 2 and the whole one.
        "no fit of sem = a T^b (it takes windows of two lengths of 2 cycles or more: --cycles 3 \
         or more)"
            .into()
    };
    println!(
        "  {fit}; correlation time {:.4} s (blocking {})",
        s.correlation_time_s,
        if s.blocking_converged {
            "converged"
        } else {
            "not converged: a lower bound"
        }
    );
    let window_fit = if s.projected_window_cycles_fit.is_finite() {
        format!("{:.0} cycles (fit)", s.projected_window_cycles_fit)
    } else {
        "- (no fit)".into()
    };
    println!(
        "  target sem {:.2e} m/s: window {window_fit} / {:.0} cycles (1/sqrt(T)) with {} seeds, {:.0} core-s; or {:.0} seeds at {} cycles",
        s.target_sem_m_s,
        s.projected_window_cycles_sqrt,
        s.seeds,
        s.projected_core_s,
        s.projected_seeds,
        s.window_cycles
    );
    for (title, rows) in [("isolated collision", r.collision), ("belt scene", r.belt)] {
        println!("{title}: work-precision");
        println!(
            "  {:<16} {:<7} {:>10} {:>9} {:>8} {:>10} {:>10} {:>10} {:>10}",
            "case", "scheme", "dt [s]", "steps", "outcome", "error", "error2", "noise", "wall [s]"
        );
        for x in rows {
            println!(
                "  {:<16} {:<7} {:>10} {:>9.0} {:>8} {:>10} {:>10} {:>10} {:>10}",
                x.case,
                x.scheme,
                sci(x.dt_s, 3),
                x.steps_per_unit,
                x.outcome,
                sci(x.error, 2),
                sci(x.error2, 2),
                sci(x.noise, 2),
                sci(x.wall_s, 2)
            );
        }
    }
    println!("written to {}", out.display());
}
