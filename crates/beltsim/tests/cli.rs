//! The command line end to end: `check`, `run-one` (files written), refusals and aborts (exit
//! codes, nothing written), `bench --json`.
mod common;

use common::{beltsim, root};

/// A folder that is not there yet, for `--out` (removed when the test has passed).
fn tmp(name: &str) -> common::Scratch {
    common::Scratch::absent("cli", name)
}

/// `beltsim run-one --quiet --seed 3 EXTRA --out OUT` of the tiny scene, run to its end.
fn tiny_run_one(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    beltsim()
        .args(["run-one", "--quiet", "--seed", "3"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg(root().join("tests/scenes/good/tiny.toml"))
        .output()
        .expect("run")
}

#[test]
fn check_prints_the_derived_numbers() {
    let o = beltsim()
        .arg("check")
        .arg(root().join("configs/paper/scenes/default.toml"))
        .output()
        .expect("run");
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{s}");
    assert!(s.contains("Gamma = 6.3165"), "{s}");
    assert!(s.contains("2000 steps per cycle"), "{s}");
    assert!(s.contains("pair <d>-<d>"), "{s}");
    // The mean pair: w0 = 4472 1/s, t_c = 0.7036 ms, e_n = 0.8387 (MODEL.md: 0.70 ms, 0.84).
    assert!(
        s.contains("4.47214e3") && s.contains("0.7036") && s.contains("0.8387"),
        "{s}"
    );
}

#[test]
fn run_one_writes_results() {
    let out = tmp("run");
    let o = tiny_run_one(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("V_x ="), "{stdout}");
    for f in [
        "result.json",
        "profiles.csv",
        "series.csv",
        "blocks.csv",
        "trajectory.csv",
        "snapshots.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).expect("read"))
            .expect("json");
    assert_eq!(v["scene"]["protocol"]["seed"], 3);
    assert_eq!(v["derived"]["steps_per_cycle"], 2000);
    let vx = v["vx"]["mean_m_s"].as_f64().expect("vx");
    let sem = v["vx"]["sem_m_s"].as_f64().expect("sem");
    assert!(vx.is_finite() && sem.is_finite() && sem > 0.0);
    assert_eq!(v["vx"]["samples"], 800); // 8 cycles x 100 samples
    assert_eq!(v["blocks"].as_array().expect("blocks").len(), 8);
    // The profile integrates to the number of discs seen in the bins.
    let rho = v["profiles"]["rho_per_d2"].as_array().expect("rho");
    let total: f64 = rho.iter().map(|r| r.as_f64().unwrap_or(0.0)).sum::<f64>() * 12.0;
    let outside = v["diagnostics"]["above_profile_fraction"]
        .as_f64()
        .unwrap_or(0.0)
        + v["diagnostics"]["below_belt_fraction"]
            .as_f64()
            .unwrap_or(0.0);
    assert!((total - 60.0 * (1.0 - outside)).abs() < 1e-6, "{total}");
    let csv = std::fs::read_to_string(out.join("profiles.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 13);
    // Figures only when asked for (`--figures`, below).
    let pngs = std::fs::read_dir(&out)
        .expect("list")
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "png"))
        .count();
    assert_eq!(pngs, 0);
    // A rerun with the same seed writes the same numbers.
    let out2 = tmp("run2");
    let o2 = tiny_run_one(&out2, &[]);
    assert!(o2.status.success());
    assert_eq!(
        std::fs::read(out.join("series.csv")).expect("a"),
        std::fs::read(out2.join("series.csv")).expect("b")
    );
}

/// Width and height of a PNG file, from its header (`IHDR`, the first chunk).
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).expect("png");
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is no PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn run_one_draws_its_figures_when_asked() {
    let out = tmp("figures");
    let o = tiny_run_one(&out, &["--figures"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(
            "figures: vx_cycles.png, profile_rho.png, profile_ux.png, snapshot.png, \
             trajectory.png (and .svg)"
        ),
        "{stdout}"
    );
    for f in ["vx_cycles", "profile_rho", "profile_ux"] {
        assert_eq!(png_size(&out.join(format!("{f}.png"))), (960, 640), "{f}");
        assert!(out.join(format!("{f}.svg")).is_file(), "{f}.svg");
    }
    for f in ["snapshot", "trajectory"] {
        let (w, h) = png_size(&out.join(format!("{f}.png")));
        assert!(w > 0 && h > 0, "{f}");
    }
    // The V_x figure: 3 transient and 8 averaged cycles, and the window's mean in its legend,
    // to the decimals of its error.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).expect("read"))
            .expect("json");
    let (vx, sem) = (
        v["vx"]["mean_m_s"].as_f64().expect("vx"),
        v["vx"]["sem_m_s"].as_f64().expect("sem"),
    );
    let legend = format!(
        "mean {} m/s",
        beltsim_output::figures::run::mean_and_error(vx, sem)
    );
    let svg = std::fs::read_to_string(out.join("vx_cycles.svg")).expect("svg");
    for text in [
        "tiny, seed 3: V_x per belt cycle, f = 40 Hz",
        "transient",
        "averaged",
    ] {
        assert!(svg.contains(text), "{text} not in vx_cycles.svg");
    }
    assert!(svg.contains(&legend), "{legend} not in vx_cycles.svg");
    // The same run's results as without figures.
    let plain = tmp("no-figures");
    let o = tiny_run_one(&plain, &[]);
    assert!(o.status.success());
    for f in ["series.csv", "profiles.csv", "blocks.csv", "snapshots.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).expect("a"),
            std::fs::read(plain.join(f)).expect("b"),
            "{f}"
        );
    }
}

/// A run-one folder is neither a study's output nor a place for one: a study into it, a
/// resume and an aggregate of it are refused, naming it, and nothing is written there.
#[test]
fn a_run_one_folder_is_not_taken_for_a_study() {
    let out = tmp("run-one-folder");
    let o = tiny_run_one(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let study = root().join("configs/quickstart.toml");
    let o = beltsim()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(&study)
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("holds a single run's results"), "{e}");
    assert!(!out.join("plan.json").exists() && !out.join("runs").exists());
    for args in [&["run", "--resume"][..], &["aggregate"][..]] {
        let o = beltsim().args(args).arg(&out).output().expect("run");
        assert!(!o.status.success(), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("a run-one folder (result.json, no plan.json)"),
            "{args:?}: {e}"
        );
    }
    assert!(!out.join("plan.json").exists());
}

/// Numbers on the command line out of their range are refused before anything runs, with the
/// option, the value and the range; so are a bench filter that matches no case, a scene file
/// that is not there (its message without an empty key) and a run-one into a study's folder.
#[test]
fn bad_command_line_values_are_refused_with_the_option_and_the_range() {
    let scene = root().join("configs/paper/scenes/default.toml");
    let study = root().join("configs/quickstart.toml");
    let out = tmp("bad-args");
    let (scene, study, dir) = (scene.as_os_str(), study.as_os_str(), out.as_os_str());
    let cases: [(&[&std::ffi::OsStr], &str); 7] = [
        (
            &[
                "run-one".as_ref(),
                scene,
                "--out".as_ref(),
                dir,
                "--seed".as_ref(),
                "18446744073709551615".as_ref(),
            ],
            "18446744073709551615 is not in 0..=9223372036854775807",
        ),
        (
            &[
                "run".as_ref(),
                study,
                "--out".as_ref(),
                dir,
                "--jobs".as_ref(),
                "0".as_ref(),
            ],
            "'0' for '--jobs <JOBS>': must be at least 1",
        ),
        (
            &[
                "convergence".as_ref(),
                scene,
                "--out".as_ref(),
                dir,
                "--seeds".as_ref(),
                "1".as_ref(),
            ],
            "1 is not in 2..",
        ),
        (
            &[
                "convergence".as_ref(),
                scene,
                "--out".as_ref(),
                dir,
                "--cycles".as_ref(),
                "0".as_ref(),
            ],
            "0 is not in 1..",
        ),
        (
            &[
                "convergence".as_ref(),
                scene,
                "--out".as_ref(),
                dir,
                "--target-sem=-1".as_ref(),
            ],
            "must be a positive number, not -1",
        ),
        (
            &[
                "bench".as_ref(),
                "--filter".as_ref(),
                "no-such-case".as_ref(),
            ],
            "no benchmark case's name contains `no-such-case`",
        ),
        (
            &["check".as_ref(), "no-such-scene.toml".as_ref()],
            "error: no-such-scene.toml: cannot read the file",
        ),
    ];
    for (args, want) in cases {
        let o = beltsim().args(args).output().expect("run");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded: {e}");
        assert!(e.contains(want), "{args:?}: {e}");
    }
    assert!(!out.exists(), "nothing is written");
    // A study's folder is not a single run's: run-one refuses it, and writes nothing there.
    let study_dir = tmp("bad-args-study");
    std::fs::create_dir_all(&*study_dir).expect("dir");
    std::fs::write(study_dir.join("plan.json"), b"{}").expect("plan");
    let o = beltsim()
        .arg("run-one")
        .arg(scene)
        .arg("--out")
        .arg(&*study_dir)
        .output()
        .expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("holds a study's results"), "{e}");
    assert_eq!(std::fs::read_dir(&*study_dir).expect("list").count(), 1);
    // A folder that is not a study's: the cause said once.
    let o = beltsim().arg("aggregate").arg(dir).output().expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{e}");
    assert!(e.contains("is this a study output folder?"), "{e}");
    assert_eq!(e.matches("os error").count(), 1, "{e}");
}

#[test]
fn unstable_step_is_refused_with_the_numbers() {
    let out = tmp("refused");
    let o = beltsim()
        .args(["run-one", "--quiet", "--out"])
        .arg(&out)
        .arg(root().join("tests/scenes/bad/unstable-dt.toml"))
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("integrator.dt_s") && e.contains("largest safe dt"),
        "{e}"
    );
    assert!(!out.join("result.json").exists());
}

#[test]
fn aborted_run_exits_non_zero_and_writes_no_result() {
    let out = tmp("abort");
    let o = beltsim()
        .args(["run-one", "--quiet", "--out"])
        .arg(&out)
        .arg(root().join("tests/scenes/bad/unstable-dt.toml"))
        .args(["--set", "integrator.check_stability=false"])
        .output()
        .expect("run");
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let e = String::from_utf8_lossy(&o.stderr);
    // Settling (velocity Verlet, stable at this dt) is not where it fails: the run's Gear 6 is.
    assert!(
        e.contains("run aborted while shaking at step") && e.contains("past its stability bound"),
        "{e}"
    );
    assert!(!out.join("result.json").exists());
}

#[test]
fn bad_scene_names_file_key_and_reason() {
    let o = beltsim()
        .arg("check")
        .arg(root().join("tests/scenes/bad/angle-too-large.toml"))
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("angle-too-large.toml: belt.angle_rad: must lie in (0, pi/2]"),
        "{e}"
    );
}

/// `beltsim bench --json`: the filter "n200-gear6" takes the paper's case and the rigid belt's
/// (the scene of the comparison with LAMMPS), each with its fields and its belt's wall mass.
#[test]
fn bench_json_has_the_fields() {
    let o = beltsim()
        .args(["bench", "--json", "--quick", "--filter", "n200-gear6"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let a = v.as_array().expect("array");
    let names: Vec<_> = a.iter().map(|m| m["name"].as_str().unwrap_or("")).collect();
    assert_eq!(names, ["paper-n200-gear6", "rigid-belt-n200-gear6"]);
    for (m, wall) in a.iter().zip(["mean", "infinite"]) {
        assert_eq!(m["n"], 200);
        assert_eq!(m["integrator"], "gear6");
        assert_eq!(m["wall_mass"], wall);
        assert!(m["particle_steps_per_s"].as_f64().expect("rate") > 0.0);
        // The pair loop's width is a width, and not wider than the step loop's.
        let order = ["baseline", "avx2", "avx512"];
        let rank = |key: &str| order.iter().position(|w| m[key] == *w);
        let (step, pairs) = (rank("vectors").expect("vectors"), rank("pair_vectors"));
        assert!(pairs.expect("pair_vectors") <= step, "{m}");
    }
}

/// `beltsim convergence --quick`: the tables and plots are written, and the integration errors
/// fall as dt does: on the isolated collision by at least 4x from 8 to 32 steps per contact
/// for Gear 5 and Gear 6 (higher order) and 2x for Verlet; on the belt scene the rms position
/// error after a quarter cycle halves at least 1.5x with half the paper's dt.
#[test]
fn convergence_writes_tables_and_errors_fall_with_dt() {
    let out = tmp("conv");
    let o = beltsim()
        .arg("convergence")
        .arg(root().join("configs/paper/scenes/default.toml"))
        .args(["--quick", "--quiet", "--out"])
        .arg(&out)
        .output()
        .expect("convergence");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "statistical.csv",
        "seeds.csv",
        "work_precision_collision.csv",
        "work_precision_belt.csv",
        "statistical_error.png",
        "work_precision_collision.png",
        "work_precision_belt.png",
        "convergence.rrd",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("convergence.json")).expect("json"))
            .expect("parse");
    let stat = r["statistical"].as_array().expect("statistical");
    assert_eq!(stat.len(), 4, "windows 1, 2, 4, 8 cycles");
    assert!(r["summary"]["correlation_time_s"].as_f64().expect("tau") > 0.0);
    let err = |case: &str, scheme: &str, steps: f64| -> f64 {
        let rows = if case == "collision" {
            &r["collision"]
        } else {
            &r["belt"]
        };
        rows.as_array()
            .expect("rows")
            .iter()
            .find(|x| x["case"] == case && x["scheme"] == scheme && x["steps_per_unit"] == steps)
            .and_then(|x| x["error"].as_f64())
            .unwrap_or_else(|| panic!("{case} {scheme} {steps}"))
    };
    for (scheme, factor) in [("gear5", 4.0), ("gear6", 4.0), ("verlet", 2.0)] {
        let (coarse, fine) = (
            err("collision", scheme, 8.0),
            err("collision", scheme, 32.0),
        );
        assert!(coarse > factor * fine, "{scheme}: {coarse} vs {fine}");
        let (coarse, fine) = (
            err("belt-trajectory", scheme, 2000.0),
            err("belt-trajectory", scheme, 4000.0),
        );
        assert!(coarse > 1.5 * fine, "{scheme} belt: {coarse} vs {fine}");
    }
}
