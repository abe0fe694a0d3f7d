//! Profiles binned at `output.bin_width_d = 0.5` (60 bins): the bin centres every output reports
//! are 0.25, 0.75, 1.25, ... `<d>`: run-one's `profiles.csv`, a local study's `results.csv`, the
//! same study run in shares and merged by `beltsim aggregate`; and a record whose bins disagree
//! with its plan is refused, naming the file and both widths. (The recording's profile heights
//! are checked by `tools/check_bins.py`, which needs the Python venv of `tools/test.sh`.)

use std::path::{Path, PathBuf};

mod common;

use beltsim_output::record::RunRecord;
use common::{beltsim_with as beltsim, ok};

const WIDTH_D: f64 = 0.5;
const BINS: usize = 60;

fn tmp(name: &str) -> common::Scratch {
    common::tmp("bins", name)
}

/// The expected centre of bin `k` (`<d>`).
fn centre(k: usize) -> f64 {
    (k as f64 + 0.5) * WIDTH_D
}

/// A short study of the paper's scene at two frequencies, two seeds, bins of 0.5 `<d>`.
fn study_file(dir: &Path) -> PathBuf {
    let scene = common::root().join("configs/paper/scenes/default.toml");
    let text = format!(
        "[study]\nname = \"bins\"\nscene = \"{}\"\nseeds = 2\n\
         set = [\"protocol.transient_cycles=2\", \"protocol.average_cycles=4\", \
         \"protocol.settle_max_s=0.3\", \"output.bin_width_d={WIDTH_D}\", \
         \"output.bin_count={BINS}\"]\n\n\
         [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [20.0, 40.0]\n",
        scene.display()
    );
    let p = dir.join("bins.toml");
    std::fs::write(&p, text).expect("write study");
    p
}

/// The `z_d` of each `observable` row of `results.csv`, per point.
fn heights(csv: &str, observable: &str) -> Vec<(u32, f64)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (point, obs, z) = (col("point"), col("observable"), col("z_d"));
    lines
        .map(|l| {
            assert!(!l.contains('"'), "no quoted cell expected: {l}");
            l.split(',').collect::<Vec<_>>()
        })
        .filter(|c| c[obs] == observable)
        .map(|c| (c[point].parse().expect("point"), c[z].parse().expect("z_d")))
        .collect()
}

/// Every point has rho rows at the 60 centres 0.25, 0.75, ... (to 1e-12), and the u_x rows lie
/// on the same centres.
fn check_results_csv(dir: &Path) {
    let csv = std::fs::read_to_string(dir.join("results.csv")).expect("results.csv");
    let rho = heights(&csv, "rho");
    for p in 0..2u32 {
        let z: Vec<f64> = rho.iter().filter(|r| r.0 == p).map(|r| r.1).collect();
        assert_eq!(z.len(), BINS, "point {p}: {z:?}");
        for (k, zk) in z.iter().enumerate() {
            assert!(
                (zk - centre(k)).abs() < 1e-12,
                "point {p} bin {k}: z_d = {zk}"
            );
        }
    }
    let ux = heights(&csv, "ux");
    assert!(!ux.is_empty());
    for (p, z) in ux {
        let k = (z / WIDTH_D - 0.5).round();
        assert!(
            (0.0..BINS as f64).contains(&k) && (z - centre(k as usize)).abs() < 1e-12,
            "point {p}: u_x at z_d = {z}, not a bin centre"
        );
    }
}

#[test]
fn run_one_writes_the_centres_of_half_diameter_bins() {
    let out = tmp("run-one");
    let scene = common::root().join("configs/paper/scenes/default.toml");
    ok(beltsim(
        &[
            "run-one",
            "--quiet",
            "--set",
            "protocol.transient_cycles=2",
            "--set",
            "protocol.average_cycles=4",
            "--set",
            "protocol.settle_max_s=0.3",
            "--set",
            &format!("output.bin_width_d={WIDTH_D}"),
            "--set",
            &format!("output.bin_count={BINS}"),
        ],
        &[&scene, Path::new("--out"), &out],
    ));
    let csv = std::fs::read_to_string(out.join("profiles.csv")).expect("profiles.csv");
    let z: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().expect("z_d").parse().expect("number"))
        .collect();
    assert_eq!(z.len(), BINS);
    for (k, zk) in z.iter().enumerate() {
        assert!((zk - centre(k)).abs() < 1e-12, "bin {k}: z_d = {zk}");
    }
}

#[test]
fn a_study_local_and_in_shares_reports_the_centres_of_its_bins() {
    let dir = tmp("study");
    let s = study_file(&dir);
    let local = dir.join("local");
    ok(beltsim(
        &["run", "--quiet", "--jobs", "2"],
        &[&s, Path::new("--out"), &local],
    ));
    check_results_csv(&local);

    let split = dir.join("split");
    ok(beltsim(
        &["run", "--quiet", "--jobs", "2", "--share", "0/2"],
        &[&s, Path::new("--out"), &split],
    ));
    ok(beltsim(
        &[
            "run", "--quiet", "--jobs", "2", "--share", "1/2", "--resume",
        ],
        &[&split],
    ));
    ok(beltsim(&["aggregate", "--quiet"], &[&split]));
    check_results_csv(&split);
    assert_eq!(
        std::fs::read(local.join("results.csv")).expect("local csv"),
        std::fs::read(split.join("results.csv")).expect("merged csv")
    );

    // A record binned otherwise than its plan (its scene edited after planning) is refused.
    let plan = beltsim_study::load_plan(&split).expect("plan");
    let spec = &plan.runs[1];
    let mut rec = RunRecord::load(&split, spec)
        .expect("load")
        .expect("record");
    rec.bin_width_m = rec.mean_diameter_m;
    rec.save(&split).expect("save");
    let o = beltsim(&["aggregate", "--quiet"], &[&split]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("run-00001.bin")
            && e.contains("profile bins of 1 <d>")
            && e.contains("bins of 0.5 <d> (output.bin_width_d)"),
        "{e}"
    );
}
