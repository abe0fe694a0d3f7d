//! `beltsim bench`: particle-steps per second of the kernel, one thread, on the shaken bed.
//!
//! Each case settles the bed as a run does (up to the protocol's 5 s), shakes it for
//! [`WARM_CYCLES`] cycles to reach the dilute steady state, then times `advance` over whole
//! cycles. Cases that are compared (a variant with a feature compiled
//! in against the one without) run in alternation within one invocation, so that the ratio is
//! measured side by side on a noisy machine. The calls of a run (`calls-*`) are measured within
//! one simulation, the two ways of calling alternated along its trajectory
//! (`measure_calls`); settling by each scheme against shaking in one process
//! (`measure_settling`, `settle-*`), and whole runs settled by each (`measure_protocol`,
//! `protocol-*`). The `rigid-belt-*` cases are the scene of the comparison with LAMMPS
//! (`tools/bench_lammps.sh`): the paper's, with the belt's virtual disc infinitely heavy
//! (`belt.wall_mass = "infinite"`, as LAMMPS's `fix wall/gran` is) where the paper's has the
//! mean mass; they run in lock-step with the paper's cases.

use std::time::Instant;

use anyhow::{Context, Result};
use beltsim_physics::model::WallMass;
use beltsim_physics::{Model, Protocol, Run, Scheme, SettleScheme, Simulation, Stage, Vectors};
use beltsim_stats::median;
use serde::Serialize;

#[derive(Clone, Debug)]
struct Case {
    name: &'static str,
    n: usize,
    width_d: f64,
    scheme: Scheme,
    shear: bool,
    /// The belt's virtual disc's mass (the paper's scene: the mean mass).
    wall_mass: WallMass,
    /// Force (shear, obstacle) loops on, for the comparison with the stripped variant.
    force: Option<(bool, bool)>,
    /// Force a vector width (default: the widest the CPU has).
    vectors: Option<Vectors>,
    /// Force the pair loop's width (default: the step loop's width's, `Vectors::pair_width`).
    pairs: Option<Vectors>,
}

/// One measured case.
#[derive(Debug, Serialize)]
pub struct Measurement {
    name: String,
    n: usize,
    integrator: &'static str,
    shear_loop: bool,
    obstacle_loop: bool,
    vectors: Vectors,
    pair_vectors: Vectors,
    wall_mass: WallMass,
    particle_steps_per_s: f64,
    ns_per_particle_step: f64,
    steps_timed: u64,
    repetitions: usize,
    list_builds_per_1000_steps: f64,
}

impl Measurement {
    /// The measurement `name` of `sim`: `rates` (particle-steps/s) of `repetitions`, whose
    /// median it reports, over `steps_timed` steps with `builds` list builds among them.
    fn of(
        name: String,
        sim: &Simulation,
        rates: &[f64],
        (steps_timed, repetitions, builds): (u64, usize, u64),
    ) -> Self {
        let r = median(rates);
        Self {
            name,
            n: sim.n(),
            integrator: sim.protocol().scheme.name(),
            shear_loop: sim.variant().shear,
            obstacle_loop: sim.variant().obstacle,
            vectors: sim.vectors(),
            pair_vectors: sim.pair_vectors(),
            wall_mass: sim.model().wall_mass,
            particle_steps_per_s: r,
            ns_per_particle_step: 1e9 / r,
            steps_timed,
            repetitions,
            list_builds_per_1000_steps: 1000.0 * builds as f64 / steps_timed as f64,
        }
    }
}

/// Shaking cycles before a case is timed (2 with `--quick`). The first cycles of the transient
/// are cheaper than the steady state: at N = 20000, timed in lock-step against a bed shaken for
/// 90 cycles, cycle 2 cost 0.77 of a steady cycle and cycles 3 to 10 about 0.98, and the median
/// of cycles 2 to 8 (what two cycles of warm-up gave) 3-5% less than the steady state's.
pub const WARM_CYCLES: u64 = 10;

/// The paper's scene and protocol with `n` discs on a belt `width_d` mean diameters wide.
fn paper_scene(n: usize, width_d: f64) -> (Model, Protocol) {
    let mut m = Model::paper();
    m.count = n;
    m.width_m = width_d * m.mean_diameter_m;
    let p = Protocol::paper(&m);
    (m, p)
}

fn setup(c: &Case, quick: bool) -> Result<Simulation> {
    let (mut m, mut p) = paper_scene(c.n, c.width_d);
    m.wall_mass = c.wall_mass;
    if !c.shear {
        m.contact.damping_shear_per_s = 0.0;
    }
    p.scheme = c.scheme;
    if quick {
        p.settle_max_s = 0.05;
    }
    let mut sim = Simulation::new(m, p).context("bench scene")?;
    sim.settle(&mut |_| {}).context("settling")?;
    sim.start_shaking();
    let warm = if quick { 2 } else { WARM_CYCLES };
    sim.advance(warm * sim.steps_per_cycle())
        .context("warm-up")?;
    if let Some((s, o)) = c.force {
        sim.force_variant(s, o);
    }
    if let Some(v) = c.vectors {
        sim.force_vectors(v);
    }
    if let Some(v) = c.pairs {
        sim.force_pair_vectors(v);
    }
    Ok(sim)
}

fn time_steps(sim: &mut Simulation, steps: u64) -> Result<(f64, u64)> {
    let b0 = sim_builds(sim);
    let t = Instant::now();
    sim.advance(steps).context("benchmark run")?;
    Ok((t.elapsed().as_secs_f64(), sim_builds(sim) - b0))
}

/// The step loop in calls of a sampling interval (the paper's 100 samples per cycle: 20 steps),
/// as a run calls it between its samples, against one call per cycle, measured in one process
/// along one trajectory: a call ends with a corrector pass and starts with a predictor pass,
/// where the steps within a call share one pass, and it enters and leaves the loop. Both ways
/// give the same bits, so one simulation takes them in turn, a belt cycle each (the cost of a
/// step moves with the belt's phase), in rounds of whole, calls, calls, whole and of calls,
/// whole, whole, calls (a drift of the machine within a round cancels, and each way takes each
/// place equally often). Returns the two measurements (rates the medians over rounds) and the
/// speed of the calls over the whole cycles: per kind of round the median of its rounds' ratios,
/// then the geometric mean of the two.
fn measure_calls(n: usize, quick: bool) -> Result<(Vec<Measurement>, f64)> {
    let mut sim = setup(
        &Case {
            n,
            width_d: n as f64 / 10.0,
            ..paper("calls", Scheme::Gear6)
        },
        quick,
    )?;
    let interval = sim.steps_per_sample();
    let cycle = sim.steps_per_cycle();
    // About 7.5e7 particle-steps per way (1.5e7 quick), and at least four rounds of each kind
    // (two quick).
    let per_way = if quick { 1.5e7 } else { 7.5e7 };
    let least = if quick { 4 } else { 8 };
    let rounds = ((per_way / (2.0 * (cycle * n as u64) as f64)).ceil() as usize).max(least);
    let rounds = rounds.div_ceil(2) * 2;
    let mut times: [Vec<f64>; 2] = Default::default();
    let mut builds = [0u64; 2];
    for r in 0..rounds {
        let mut round = [0.0f64; 2];
        let order = if r % 2 == 0 {
            [0, 1, 1, 0]
        } else {
            [1, 0, 0, 1]
        };
        for way in order {
            let b0 = sim_builds(&sim);
            let t = Instant::now();
            if way == 0 {
                sim.advance(cycle).context("benchmark run")?;
            } else {
                let mut done = 0;
                while done < cycle {
                    let steps = interval.min(cycle - done);
                    sim.advance(steps).context("benchmark run")?;
                    done += steps;
                }
            }
            round[way] += t.elapsed().as_secs_f64();
            builds[way] += sim_builds(&sim) - b0;
        }
        for (t, r) in times.iter_mut().zip(round) {
            t.push(r);
        }
    }
    let block = 2.0 * (cycle * n as u64) as f64;
    let steps_timed = 2 * cycle * rounds as u64;
    let measurements = ["calls-whole", "calls-per-sample"]
        .iter()
        .zip(times.iter().zip(builds))
        .map(|(name, (t, b))| {
            let rates: Vec<f64> = t.iter().map(|s| block / s).collect();
            Measurement::of(
                format!("{name}-n{n}"),
                &sim,
                &rates,
                (steps_timed, rounds, b),
            )
        })
        .collect();
    let kind = |k: usize| {
        let r: Vec<f64> = (k..rounds)
            .step_by(2)
            .map(|r| times[0][r] / times[1][r])
            .collect();
        median(&r)
    };
    Ok((measurements, (kind(0) * kind(1)).sqrt()))
}

/// Settling against shaking, in one process at N discs on the paper's scene: rounds of a bed
/// settled by velocity Verlet (the default), one settled by Gear 6 (`SettleScheme::Run`), each
/// from the placement, and two belt cycles of a shaken bed, in the orders V G S S G V and
/// S G V V G S. Each settling's time is put in shaken steps (its time over a shaken step's in
/// the same round); the protocol's steps at the kernel's own rates come to `(S + T) / (S' + T)`
/// of its shaken rate, for `S` settling steps worth `S'` shaken ones and `T` shaking steps (the
/// paper's 45 + 45 cycles). Returns the measurements (settling's rates the medians over rounds)
/// and, per settling scheme, its steps, its median cost in shaken steps and that fraction.
fn measure_settling(n: usize, quick: bool) -> Result<(Vec<Measurement>, Vec<SettleCost>)> {
    let case = Case {
        n,
        width_d: n as f64 / 10.0,
        ..paper("settling", Scheme::Gear6)
    };
    let mut shaken = setup(&case, quick)?;
    let cycle = shaken.steps_per_cycle();
    let shaking = (shaken.protocol().transient_cycles + shaken.protocol().average_cycles) * cycle;
    let schemes = [SettleScheme::Verlet, SettleScheme::Run];
    let fresh = |s: SettleScheme| -> Result<Simulation> {
        let (m, mut p) = paper_scene(n, case.width_d);
        p.settle_scheme = s;
        Simulation::new(m, p).context("bench scene")
    };
    let rounds = if quick { 4 } else { 12 };
    // Per scheme: settling's steps, its time per round, and per round its cost in shaken steps.
    let mut steps = [0u64; 2];
    let mut times: [Vec<f64>; 2] = Default::default();
    let mut costs: [Vec<f64>; 2] = Default::default();
    let mut shaken_rates = Vec::new();
    for r in 0..rounds {
        let order: [usize; 6] = if r % 2 == 0 {
            [0, 1, 2, 2, 1, 0]
        } else {
            [2, 1, 0, 0, 1, 2]
        };
        let mut t = [0.0f64; 3];
        for k in order {
            if k == 2 {
                let t0 = Instant::now();
                shaken.advance(cycle).context("benchmark run")?;
                t[2] += t0.elapsed().as_secs_f64();
            } else {
                let mut sim = fresh(schemes[k])?;
                let t0 = Instant::now();
                let out = sim.settle(&mut |_| {}).context("settling")?;
                t[k] += t0.elapsed().as_secs_f64();
                steps[k] = out.steps;
            }
        }
        let shaken_step = t[2] / (2 * cycle) as f64;
        shaken_rates.push((2 * cycle * n as u64) as f64 / t[2]);
        for k in 0..2 {
            times[k].push(0.5 * t[k]);
            costs[k].push(0.5 * t[k] / shaken_step);
        }
    }
    let mut measurements = Vec::new();
    let mut summary = Vec::new();
    for (k, s) in schemes.iter().enumerate() {
        let sim = fresh(*s)?;
        let name = sim.stability().settle_scheme.name();
        let rates: Vec<f64> = times[k]
            .iter()
            .map(|t| (steps[k] * n as u64) as f64 / t)
            .collect();
        measurements.push(Measurement::of(
            format!("settle-{name}-n{n}"),
            &sim,
            &rates,
            (steps[k], rounds, 0),
        ));
        let cost = median(&costs[k]);
        summary.push(SettleCost {
            scheme: name,
            multiple: sim.stability().settle_dt_multiple,
            steps: steps[k],
            cost_in_shaken_steps: cost,
            protocol_fraction: (steps[k] + shaking) as f64 / (cost + shaking as f64),
        });
    }
    measurements.push(Measurement::of(
        format!("settling-shaken-n{n}"),
        &shaken,
        &shaken_rates,
        (2 * cycle * rounds as u64, rounds, 0),
    ));
    Ok((measurements, summary))
}

/// Whole runs of the paper's protocol (settling, 45 + 45 cycles, the default sampling) at N
/// discs, settled by velocity Verlet and by Gear 6, alternated in one process in rounds of
/// V G G V and G V V G, each round with the next seed (a run's cost per step depends on its
/// trajectory, which the settled bed decides). Returns the two ways' measurements
/// (particle-steps per second of the whole run, settling's steps counted, medians over runs)
/// and, per way, the medians over rounds of its settling's and its shaking's wall time (s).
fn measure_protocol(n: usize, quick: bool) -> Result<(Vec<Measurement>, [[f64; 2]; 2])> {
    let fresh = |s: SettleScheme, seed: u64| -> Result<Simulation> {
        let (m, mut p) = paper_scene(n, n as f64 / 10.0);
        p.settle_scheme = s;
        p.seed = seed;
        if quick {
            p.transient_cycles = 3;
            p.average_cycles = 3;
        }
        Simulation::new(m, p).context("bench scene")
    };
    let schemes = [SettleScheme::Verlet, SettleScheme::Run];
    let rounds = if quick { 2 } else { 8 };
    let mut rates: [Vec<f64>; 2] = Default::default();
    let mut steps = [0u64; 2];
    let mut phases: [[Vec<f64>; 2]; 2] = Default::default();
    for r in 0..rounds {
        let order = if r % 2 == 0 {
            [0, 1, 1, 0]
        } else {
            [1, 0, 0, 1]
        };
        let mut t = [[0.0f64; 2]; 2];
        for k in order {
            let mut run = Run::new(fresh(schemes[k], 1 + r as u64)?);
            let t0 = Instant::now();
            while matches!(run.stage(), Stage::Settling { .. }) {
                run.proceed(&mut |_| {}).context("benchmark settling")?;
            }
            let t1 = Instant::now();
            let out = run.finish(&mut |_| {}).context("benchmark run")?;
            let (settle, shake) = ((t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64());
            t[k][0] += 0.5 * settle;
            t[k][1] += 0.5 * shake;
            steps[k] = out.steps;
            rates[k].push((out.steps * n as u64) as f64 / (settle + shake));
        }
        for k in 0..2 {
            phases[k][0].push(t[k][0]);
            phases[k][1].push(t[k][1]);
        }
    }
    let mut measurements = Vec::new();
    for (k, s) in schemes.iter().enumerate() {
        let sim = fresh(*s, 1)?;
        let name = sim.stability().settle_scheme.name();
        measurements.push(Measurement::of(
            format!("protocol-settled-by-{name}-n{n}"),
            &sim,
            &rates[k],
            (steps[k], 2 * rounds, 0),
        ));
    }
    let med = |k: usize| [median(&phases[k][0]), median(&phases[k][1])];
    Ok((measurements, [med(0), med(1)]))
}

/// What one settling scheme costs ([`measure_settling`]).
struct SettleCost {
    scheme: &'static str,
    multiple: u64,
    steps: u64,
    cost_in_shaken_steps: f64,
    protocol_fraction: f64,
}

fn sim_builds(sim: &Simulation) -> u64 {
    sim.list_builds()
}

/// Run cases in lock-step (one repetition of each in turn) and measure each.
fn measure_group(cases: &[Case], quick: bool) -> Result<Vec<Measurement>> {
    let mut sims = cases
        .iter()
        .map(|c| setup(c, quick))
        .collect::<Result<Vec<_>>>()?;
    let reps = if quick { 3 } else { 7 };
    let mut rates: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut builds = vec![0u64; cases.len()];
    let mut steps_timed = vec![0u64; cases.len()];
    for _ in 0..reps {
        for (k, (c, sim)) in cases.iter().zip(sims.iter_mut()).enumerate() {
            // About 1e7 particle-steps per repetition (2e6 quick), whole cycles.
            let target = if quick { 2e6 } else { 1e7 } / c.n as f64;
            let spc = sim.steps_per_cycle();
            let steps = ((target / spc as f64).ceil() as u64).max(1) * spc;
            let (secs, b) = time_steps(sim, steps)?;
            rates[k].push(steps as f64 * c.n as f64 / secs);
            builds[k] += b;
            steps_timed[k] += steps;
        }
    }
    Ok(cases
        .iter()
        .zip(sims.iter())
        .enumerate()
        .map(|(k, (c, sim))| {
            let counts = (steps_timed[k], reps, builds[k]);
            Measurement::of(c.name.to_string(), sim, &rates[k], counts)
        })
        .collect())
}

fn paper(name: &'static str, scheme: Scheme) -> Case {
    Case {
        name,
        n: 200,
        width_d: 20.0,
        scheme,
        shear: true,
        wall_mass: Model::paper().wall_mass,
        force: None,
        vectors: None,
        pairs: None,
    }
}

/// Whether the filter selects one of the measurements `names` (separated by spaces) of an
/// in-process case; if so and not for JSON, says on stderr that they are being measured.
fn wanted(filter: Option<&str>, json: bool, names: &str) -> bool {
    let wanted = filter.is_none_or(|f| names.split(' ').any(|name| name.contains(f)));
    if wanted && !json {
        eprintln!("measuring {names} (in one process) ...");
    }
    wanted
}

pub fn run(json: bool, quick: bool, filter: Option<&str>) -> Result<()> {
    // The step loop at each vector width the CPU runs, side by side.
    let widths: Vec<Case> = Vectors::available()
        .into_iter()
        .map(|v| Case {
            vectors: Some(v),
            ..paper(
                match v {
                    Vectors::Baseline => "vectors-baseline",
                    Vectors::Avx2 => "vectors-avx2",
                    Vectors::Avx512 => "vectors-avx512",
                },
                Scheme::Gear6,
            )
        })
        .collect();
    // At the AVX-512 width, its own pair loop (gathers) against the AVX2 one (scalar loads),
    // at both sizes: `Vectors::pair_width` takes one of them by the CPU's vendor.
    let pair_loops: Vec<Case> = if Vectors::Avx512.runs() {
        [200, 20_000]
            .into_iter()
            .flat_map(|n| {
                [Vectors::Avx512, Vectors::Avx2].map(|v| Case {
                    n,
                    width_d: n as f64 / 10.0,
                    vectors: Some(Vectors::Avx512),
                    pairs: Some(v),
                    ..paper(pair_case(v, n), Scheme::Gear6)
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    let groups: Vec<Vec<Case>> = vec![
        vec![
            paper("paper-n200-gear6", Scheme::Gear6),
            Case {
                name: "paper-n20000-gear6",
                n: 20_000,
                width_d: 2000.0,
                ..paper("", Scheme::Gear6)
            },
            // The scene of the comparison with LAMMPS, in lock-step with the paper's.
            Case {
                wall_mass: WallMass::Infinite,
                ..paper("rigid-belt-n200-gear6", Scheme::Gear6)
            },
            Case {
                n: 20_000,
                width_d: 2000.0,
                wall_mass: WallMass::Infinite,
                ..paper("rigid-belt-n20000-gear6", Scheme::Gear6)
            },
        ],
        vec![
            paper("paper-n200-gear5", Scheme::Gear5),
            paper("paper-n200-verlet", Scheme::Verlet),
        ],
        // Leave out what a scene does not need: a plain scene through its stripped variant
        // against the same scene through the loop with the feature compiled in.
        vec![
            paper("plain-no-obstacle-stripped", Scheme::Gear6),
            Case {
                force: Some((true, true)),
                ..paper("plain-no-obstacle-full-loop", Scheme::Gear6)
            },
        ],
        widths,
        pair_loops,
        vec![
            Case {
                shear: false,
                ..paper("no-shear-stripped", Scheme::Gear6)
            },
            Case {
                shear: false,
                force: Some((true, false)),
                ..paper("no-shear-full-loop", Scheme::Gear6)
            },
        ],
    ];
    let mut all = Vec::new();
    for g in groups {
        let g: Vec<Case> = g
            .into_iter()
            .filter(|c| filter.is_none_or(|f| c.name.contains(f)))
            .collect();
        if g.is_empty() {
            continue;
        }
        if !json {
            eprintln!(
                "measuring {} ...",
                g.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
            );
        }
        all.extend(measure_group(&g, quick)?);
    }
    let mut call_speeds = Vec::new();
    for n in [200, 20_000] {
        if wanted(
            filter,
            json,
            &format!("calls-whole-n{n} calls-per-sample-n{n}"),
        ) {
            let (m, speed) = measure_calls(n, quick)?;
            all.extend(m);
            call_speeds.push((n, speed));
        }
    }
    let mut settle_costs = Vec::new();
    if wanted(
        filter,
        json,
        "settle-verlet-n200 settle-gear6-n200 settling-shaken-n200",
    ) {
        let (m, costs) = measure_settling(200, quick)?;
        all.extend(m);
        settle_costs = costs;
    }
    let mut protocol_phases = None;
    if wanted(
        filter,
        json,
        "protocol-settled-by-verlet-n200 protocol-settled-by-gear6-n200",
    ) {
        let (m, phases) = measure_protocol(200, quick)?;
        all.extend(m);
        protocol_phases = Some(phases);
    }
    if let (true, Some(f)) = (all.is_empty(), filter) {
        anyhow::bail!(
            "no benchmark case's name contains `{f}` (`beltsim bench` without --filter runs them \
             all and lists their names)"
        );
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    println!(
        "{:<30} {:>7} {:>8} {:>6} {:>6} {:>14} {:>10} {:>12}",
        "case", "n", "scheme", "shear", "obst", "p-steps/s", "ns/p-step", "builds/1k"
    );
    for m in &all {
        println!(
            "{:<30} {:>7} {:>8} {:>6} {:>6} {:>14.4e} {:>10.2} {:>12.2}",
            m.name,
            m.n,
            m.integrator,
            m.shear_loop,
            m.obstacle_loop,
            m.particle_steps_per_s,
            m.ns_per_particle_step,
            m.list_builds_per_1000_steps
        );
    }
    let rate = |name: &str| {
        all.iter()
            .find(|m| m.name == name)
            .map(|m| m.particle_steps_per_s)
    };
    let ratio = |a: &str, b: &str| rate(a).zip(rate(b)).map(|(x, y)| x / y);
    if let Some(r) = ratio("paper-n200-gear6", "paper-n20000-gear6") {
        println!("per-particle cost N=20000 / N=200, the paper's belt: {r:.3} (target <= 1.2)");
    }
    if let Some(r) = ratio("rigid-belt-n200-gear6", "rigid-belt-n20000-gear6") {
        println!("per-particle cost N=20000 / N=200, rigid belt: {r:.3} (target <= 1.2)");
    }
    if let Some(r) = ratio("plain-no-obstacle-stripped", "plain-no-obstacle-full-loop") {
        println!("plain scene, stripped / full obstacle loop speed: {r:.3}");
    }
    if let Some(r) = ratio("no-shear-stripped", "no-shear-full-loop") {
        println!("gamma_s = 0 scene, stripped / full shear loop speed: {r:.3}");
    }
    for (n, speed) in call_speeds {
        println!(
            "N = {n}: calls of a sampling interval / whole cycles speed (in one process): \
             {speed:.3}"
        );
    }
    for c in settle_costs {
        println!(
            "N = 200: settling by {} ({} steps of {} dt) costs {:.0} shaken steps (in one \
             process); the protocol's steps at the kernel's rates: {:.3} of its shaken rate",
            c.scheme, c.steps, c.multiple, c.cost_in_shaken_steps, c.protocol_fraction
        );
    }
    if let Some([v, g]) = protocol_phases {
        println!(
            "N = 200: whole runs (in one process, medians over seeds): settled by verlet \
             {:.3} s settling + {:.3} s shaking, by gear6 {:.3} s + {:.3} s; verlet / gear6: \
             settling {:.3}, shaking {:.3}, whole {:.3}",
            v[0],
            v[1],
            g[0],
            g[1],
            v[0] / g[0],
            v[1] / g[1],
            (v[0] + v[1]) / (g[0] + g[1])
        );
    }
    for wide in ["vectors-avx2", "vectors-avx512"] {
        if let Some(r) = ratio(wide, "vectors-baseline") {
            println!("{wide} / baseline (SSE2) speed: {r:.3}");
        }
    }
    for n in [200, 20_000] {
        let (own, avx2) = (pair_case(Vectors::Avx512, n), pair_case(Vectors::Avx2, n));
        if let Some(r) = ratio(avx2, own) {
            println!(
                "N = {n}, AVX-512 step loop: the AVX2 pair loop / the AVX-512 one speed: {r:.3} \
                 (this CPU runs {})",
                pair_case(Vectors::Avx512.pair_width(), n)
            );
        }
    }
    Ok(())
}

/// The name of the case of the pair loop of width `v` (AVX-512 or AVX2) in the AVX-512 step
/// loop at N = `n` (200 or 20000).
fn pair_case(v: Vectors, n: usize) -> &'static str {
    match (v == Vectors::Avx512, n == 200) {
        (true, true) => "pairs-avx512-n200",
        (true, false) => "pairs-avx512-n20000",
        (false, true) => "pairs-avx2-n200",
        (false, false) => "pairs-avx2-n20000",
    }
}
