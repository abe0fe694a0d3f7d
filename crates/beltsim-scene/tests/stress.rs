//! Every scene of `configs/stress/` runs (shortened) and meets the outcome written in its header:
//!
//! ```text
//! # expect: stable                               runs; finite V_x, profiles and energies
//! # bounds: energy <= 0.01, overlap <= 0.5, vx <= 1e-3
//! # expect: refused: KEY: TEXT                   refused up front; the error names KEY and TEXT
//! # retry: safe-dt                               ... and runs at the largest safe dt it gives
//! # retry: set key=value key=value               ... and runs with these overrides
//! # expect: aborted                              (stability check off) stopped by a runtime guard
//! # test-set: key=value key=value                extra overrides for the short test run
//! ```
//!
//! `bounds`: `energy` is the largest relative energy-balance residual seen at any sample
//! (`EnergyLedger::worst_relative`), `overlap` the largest overlap of the shaking phase as a
//! fraction of the smaller diameter, `vx` the largest |V_x| as a fraction of `2 pi f A_z`
//! (default: none). Defaults: energy <= 0.02, overlap <= 0.5. The bounds hold for the retry of
//! a refused scene too.
//!
//! The short run: settling for at most 0.2 s, 1 transient and 2 averaged cycles (then the
//! scene's `test-set`). `cargo test -p beltsim-scene --test stress -- --nocapture` prints the
//! table of `docs/STABILITY.md`.

// `!(x <= bound)` on purpose: a NaN must fail every check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use beltsim_physics::{stability, AbortKind, Simulation};
use beltsim_scene::Scene;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Overrides that make every stress scene short.
const SHORT: [&str; 4] = [
    "protocol.settle_max_s=0.2",
    "protocol.transient_cycles=1",
    "protocol.average_cycles=2",
    "protocol.block_cycles=1",
];

#[derive(Clone, Debug, PartialEq)]
enum Expect {
    Stable,
    Refused { key: String, text: String },
    Aborted,
}

#[derive(Clone, Debug, PartialEq)]
enum Retry {
    SafeDt,
    Set(Vec<String>),
}

#[derive(Clone, Debug)]
struct Header {
    expect: Expect,
    retry: Option<Retry>,
    energy: f64,
    overlap: f64,
    vx: Option<f64>,
    test_set: Vec<String>,
}

fn parse_header(p: &Path) -> Header {
    let text = std::fs::read_to_string(p).expect("read");
    let mut h = Header {
        expect: Expect::Stable,
        retry: None,
        energy: 0.02,
        overlap: 0.5,
        vx: None,
        test_set: Vec::new(),
    };
    let mut seen_expect = false;
    for line in text.lines().take_while(|l| l.starts_with('#')) {
        let Some((tag, rest)) = line.trim_start_matches('#').trim().split_once(':') else {
            continue;
        };
        let rest = rest.trim();
        match tag {
            "expect" => {
                seen_expect = true;
                h.expect = if rest == "stable" {
                    Expect::Stable
                } else if rest == "aborted" {
                    Expect::Aborted
                } else if let Some(r) = rest.strip_prefix("refused:") {
                    let (key, text) = r.trim().split_once(": ").expect("refused: KEY: TEXT");
                    Expect::Refused {
                        key: key.trim().into(),
                        text: text.trim().into(),
                    }
                } else {
                    panic!("{}: unknown expectation `{rest}`", p.display())
                }
            }
            "retry" => {
                h.retry = Some(if rest == "safe-dt" {
                    Retry::SafeDt
                } else if let Some(set) = rest.strip_prefix("set ") {
                    Retry::Set(set.split_whitespace().map(String::from).collect())
                } else {
                    panic!("{}: unknown retry `{rest}`", p.display())
                });
            }
            "bounds" => {
                for b in rest.split(',') {
                    let (k, v) = b.split_once("<=").expect("bounds: NAME <= VALUE");
                    let v: f64 = v.trim().parse().expect("bound value");
                    match k.trim() {
                        "energy" => h.energy = v,
                        "overlap" => h.overlap = v,
                        "vx" => h.vx = Some(v),
                        other => panic!("{}: unknown bound `{other}`", p.display()),
                    }
                }
            }
            "test-set" => h.test_set = rest.split_whitespace().map(String::from).collect(),
            _ => {}
        }
    }
    assert!(
        seen_expect,
        "{}: the header must say `# expect: ...`",
        p.display()
    );
    h
}

/// What one run measured.
#[derive(Clone, Debug, Default)]
struct Measured {
    dt_s: f64,
    steps_per_cycle: u64,
    max_dt_s: f64,
    limiting: String,
    energy: f64,
    overlap: f64,
    vx_m_s: f64,
    vx_rel: f64,
    below: f64,
    steps: u64,
    wall_s: f64,
}

/// Run `scene` and check the stable-run properties; `Err` says what failed.
fn run_stable(file: &str, scene: &Scene, h: &Header) -> Result<Measured, String> {
    let report = scene.check_stability(file).map_err(|e| e.to_string())?;
    let (model, protocol) = scene.to_kernel();
    let start = Instant::now();
    let sim = Simulation::new(model.clone(), protocol).map_err(|e| e.to_string())?;
    let out = sim.run(&mut |_| {}).map_err(|a| a.to_string())?;
    let wall_s = start.elapsed().as_secs_f64();
    let samples: u64 = out.blocks.iter().map(|b| b.samples).sum();
    let vx = out.blocks.iter().map(|b| b.vx_sum_m_s).sum::<f64>() / samples.max(1) as f64;
    let mut m = Measured {
        dt_s: out.dt_s,
        steps_per_cycle: out.steps_per_cycle,
        max_dt_s: report.max_stable_dt_s,
        limiting: limiting(&report),
        energy: out.energy.worst_relative,
        overlap: out.max_overlap,
        vx_m_s: vx,
        vx_rel: vx / (model.belt.omega() * model.belt.amplitude_z_m),
        below: 0.0,
        steps: out.steps,
        wall_s,
    };
    let mut problems = Vec::new();
    let want_blocks = scene.protocol.average_cycles / scene.protocol.block_cycles;
    if samples == 0 || out.blocks.len() as u64 != want_blocks {
        problems.push(format!(
            "{} blocks with {samples} samples",
            out.blocks.len()
        ));
    }
    let mut below = 0u64;
    let mut counted = 0.0;
    for b in &out.blocks {
        below += b.below;
        counted += b.count.iter().sum::<f64>() + (b.below + b.above) as f64;
        let rho = b.rho_per_m2(model.width_m, protocol_bin(scene, &model));
        if !rho.iter().all(|r| r.is_finite() && *r >= 0.0) {
            problems.push("non-finite density profile".into());
        }
        if !b.ux_m_s().iter().flatten().all(|u| u.is_finite()) {
            problems.push("non-finite velocity profile".into());
        }
        if !(b.kinetic_sum.is_finite() && b.belt_work.is_finite() && b.dissipated.is_finite()) {
            problems.push("non-finite block energies".into());
        }
        if !(b.dissipated >= 0.0) {
            problems.push(format!("negative dissipation {}", b.dissipated));
        }
    }
    // Every disc is counted once per sample: none lost to NaN or to a bin bug.
    let expected = (samples * model.count as u64) as f64;
    if (counted - expected).abs() > 0.5 {
        problems.push(format!(
            "{counted} disc-samples counted, {expected} expected"
        ));
    }
    m.below = below as f64 / expected.max(1.0);
    if !(m.below <= 0.01) {
        problems.push(format!(
            "{:.3} of the disc-samples below the belt surface",
            m.below
        ));
    }
    let series = &out.series;
    if !series
        .vx_m_s
        .iter()
        .chain(&series.kinetic)
        .chain(&series.momentum_x)
        .chain(&series.energy_residual)
        .all(|v| v.is_finite())
    {
        problems.push("non-finite time series".into());
    }
    if !vx.is_finite() {
        problems.push(format!("V_x = {vx}"));
    }
    if !(m.energy <= h.energy) {
        problems.push(format!(
            "energy residual {:.3e} past the stated {}",
            m.energy, h.energy
        ));
    }
    if !(m.overlap <= h.overlap) {
        problems.push(format!(
            "max overlap {:.3} past the stated {}",
            m.overlap, h.overlap
        ));
    }
    if let Some(v) = h.vx {
        if !(m.vx_rel.abs() <= v) {
            problems.push(format!(
                "|V_x| = {:.3e} of 2 pi f A_z, past the stated {v}",
                m.vx_rel.abs()
            ));
        }
    }
    if problems.is_empty() {
        Ok(m)
    } else {
        Err(problems.join("; "))
    }
}

/// The limiting contact and which of its bounds sets the largest safe dt.
fn limiting(r: &beltsim_physics::StabilityReport) -> String {
    let bound = r
        .cases
        .iter()
        .find(|c| c.name == r.limiting_case)
        .map_or("", |c| c.bound);
    format!("{} ({bound})", r.limiting_case)
}

fn protocol_bin(scene: &Scene, model: &beltsim_physics::Model) -> f64 {
    scene.output.bin_width_d * model.mean_diameter_m
}

fn load(p: &Path, h: &Header, extra: &[String]) -> Scene {
    let mut set: Vec<String> = SHORT.iter().map(|s| s.to_string()).collect();
    set.extend(h.test_set.iter().cloned());
    set.extend(extra.iter().cloned());
    Scene::load(p, &set).unwrap_or_else(|e| panic!("{e}")).scene
}

/// One row of the table, or the reason the scene failed its expectation.
fn check_scene(p: &Path) -> Result<String, String> {
    let h = parse_header(p);
    let name = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let file = p.display().to_string();
    let scene = load(p, &h, &[]);
    let row = |outcome: &str, m: &Measured| {
        // Refused scenes did not run: no residual, overlap, V_x.
        let ran = |v: String, x: f64| if x.is_nan() { "-".to_string() } else { v };
        format!(
            "| {name} | {outcome} | {:.3e} | {} | {:.3e} | {:.2} | {} | {} | {} | {} | {} | {} |",
            m.dt_s,
            m.steps_per_cycle,
            m.max_dt_s,
            m.max_dt_s / m.dt_s,
            m.limiting,
            ran(format!("{:.1e}", m.energy), m.energy),
            ran(format!("{:.3}", m.overlap), m.overlap),
            ran(format!("{:+.3e}", m.vx_m_s), m.vx_m_s),
            ran(format!("{:.1e}", m.steps as f64), m.energy),
            ran(format!("{:.1}", m.wall_s), m.energy)
        )
    };
    match &h.expect {
        Expect::Stable => {
            let m = run_stable(&file, &scene, &h).map_err(|e| format!("{name}: {e}"))?;
            Ok(row("stable", &m))
        }
        Expect::Refused { key, text } => {
            let e = match scene.check_stability(&file) {
                Ok(r) => {
                    return Err(format!(
                        "{name}: accepted (margin {:.3}), expected a refusal",
                        r.margin
                    ))
                }
                Err(e) => e,
            };
            if &e.key != key || !e.reason.contains(text.as_str()) {
                return Err(format!("{name}: refusal `{e}` does not name {key}: {text}"));
            }
            let remedy = if e.key == "integrator.dt_s" {
                "largest safe dt"
            } else {
                "use Y >="
            };
            if !e.reason.contains(remedy) {
                return Err(format!("{name}: refusal `{e}` does not say `{remedy}`"));
            }
            let (model, mut protocol) = scene.to_kernel();
            protocol.guards.check_stability = false;
            let r = stability::analyze(&model, &protocol).map_err(|e| e.to_string())?;
            let numbers_ok = if e.key == "integrator.dt_s" {
                r.max_stable_dt_s.is_finite() && r.max_stable_dt_s > 0.0 && r.margin < 1.0
            } else {
                let i = &r.impact;
                i.overlap > i.limit
                    && i.max_speed_m_s.is_finite()
                    && i.max_speed_m_s > 0.0
                    && i.min_stiffness_per_s2 > model.contact.stiffness_per_s2
            };
            if !numbers_ok {
                return Err(format!("{name}: refusal without valid numbers: {r:?}"));
            }
            // The kernel refuses it too, not only the scene layer.
            let (model, protocol) = scene.to_kernel();
            if Simulation::new(model, protocol).is_ok() {
                return Err(format!("{name}: the kernel accepted it"));
            }
            let refused = Measured {
                dt_s: r.dt_s,
                steps_per_cycle: r.steps_per_cycle,
                max_dt_s: r.max_stable_dt_s,
                limiting: limiting(&r),
                energy: f64::NAN,
                overlap: f64::NAN,
                vx_m_s: f64::NAN,
                ..Measured::default()
            };
            let outcome = if e.key == "integrator.dt_s" {
                "refused: dt".to_string()
            } else {
                format!(
                    "refused: impact ({} {:.2} m/s, overlap ~{:.2})",
                    r.impact.source,
                    r.impact.belt_speed_m_s.max(r.impact.drop_speed_m_s),
                    r.impact.overlap
                )
            };
            let mut out = row(&outcome, &refused);
            if let Some(retry) = &h.retry {
                let (set, label) = match retry {
                    Retry::SafeDt => (
                        vec![format!("integrator.dt_s={:e}", r.max_stable_dt_s)],
                        "stable at the safe dt".to_string(),
                    ),
                    Retry::Set(set) => (set.clone(), format!("stable with {}", set.join(" "))),
                };
                let again = load(p, &h, &set);
                let m = run_stable(&file, &again, &h)
                    .map_err(|e| format!("{name} retried ({label}): {e}"))?;
                out.push('\n');
                out.push_str(&row(&label, &m).replacen(
                    &format!("| {name} |"),
                    &format!("| {name} (retry) |"),
                    1,
                ));
            }
            Ok(out)
        }
        Expect::Aborted => {
            let (model, protocol) = scene.to_kernel();
            let sim = Simulation::new(model, protocol)
                .map_err(|e| format!("{name}: setup failed, expected a runtime abort: {e}"))?;
            let start = Instant::now();
            let a = match sim.run(&mut |_| {}) {
                Ok(o) => {
                    return Err(format!(
                        "{name}: ran to the end (energy {:.3e}, overlap {:.3}), expected an abort",
                        o.energy.worst_relative, o.max_overlap
                    ))
                }
                Err(a) => a,
            };
            let msg = a.to_string();
            let numbers_ok = match a.kind {
                AbortKind::NonFinite { .. } => true,
                AbortKind::Overlap { .. } | AbortKind::EnergyBalance { .. } => a.value.is_finite(),
            };
            if !numbers_ok || !msg.contains("step") || !msg.contains("t =") {
                return Err(format!("{name}: abort without its numbers: {msg}"));
            }
            Ok(format!(
                "| {name} | aborted: {} | | | | | | | | | | {:.1} |",
                match a.kind {
                    AbortKind::NonFinite { .. } => format!("non-finite at step {}", a.step),
                    AbortKind::Overlap { .. } =>
                        format!("overlap {:.2} at step {} ({})", a.value, a.step, a.phase),
                    AbortKind::EnergyBalance { .. } => format!(
                        "energy residual {:.2e} at step {} ({})",
                        a.value, a.step, a.phase
                    ),
                },
                start.elapsed().as_secs_f64()
            ))
        }
    }
}

#[test]
fn every_stress_scene_meets_its_expected_outcome() {
    let dir = root().join("configs/stress");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 20,
        "found only {} stress scenes",
        files.len()
    );
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(2);
    let queue = Mutex::new(files.iter());
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let next = queue.lock().expect("queue").next();
                let Some(p) = next else { break };
                let r = std::panic::catch_unwind(|| check_scene(p))
                    .unwrap_or_else(|_| Err(format!("{}: panicked", p.display())));
                results.lock().expect("results").push((p.clone(), r));
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by(|a, b| a.0.cmp(&b.0));
    println!(
        "| scene | outcome | dt [s] | steps/cycle | largest safe dt [s] | margin | limiting contact | energy residual | max overlap | V_x [m/s] | steps | wall [s] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut failures = Vec::new();
    for (_, r) in &results {
        match r {
            Ok(row) => println!("{row}"),
            Err(e) => failures.push(e.clone()),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
