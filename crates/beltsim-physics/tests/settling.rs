//! Settling: its time step (a whole multiple of the run's, checked against the stability
//! bound), the exact change of step at either end of it, its end test, and its steps in the
//! progress reports.

mod common;

use beltsim_physics::stability::{self, RefusalKind};
use beltsim_physics::*;
use common::disc;

fn paper_at(f: f64) -> (Model, Protocol) {
    let mut m = Model::paper();
    m.belt.frequency_hz = f;
    let p = Protocol::paper(&m);
    (m, p)
}

/// "auto": the largest multiple of dt = 1/(2000 f) within half the stability bound of
/// settling's scheme. Velocity Verlet's (the default) is 1.5199e-4 s on the paper's scene
/// (`beltsim check`), about three times Gear 6's 5.2119e-5 s, which still bounds the run's dt:
/// 7.6e-5 s is 3.04 dt at 20 Hz, 6.08 dt at 40 Hz and 12.16 dt at 80 Hz. Settled with the
/// run's Gear 6 ("run"), 2.6e-5 s is 1.04, 2.08 and 4.17 dt.
#[test]
fn auto_settles_at_the_largest_multiple_within_half_the_bound() {
    for (f, verlet, gear6) in [(20.0, 3, 1), (40.0, 6, 2), (80.0, 12, 4)] {
        let (m, mut p) = paper_at(f);
        let r = stability::analyze(&m, &p).expect("stable");
        assert!(
            (r.max_stable_dt_s - 5.2119e-5).abs() < 1e-8,
            "{}",
            r.max_stable_dt_s
        );
        assert_eq!(r.settle_scheme, Scheme::Verlet);
        assert!(
            (r.settle_max_stable_dt_s - 1.5199e-4).abs() < 1e-8,
            "{}",
            r.settle_max_stable_dt_s
        );
        assert_eq!(r.settle_dt_multiple, verlet, "at {f} Hz");
        assert_eq!(r.settle_dt_s, verlet as f64 * r.dt_s);
        assert_eq!(r.dt_s, 1.0 / (2000.0 * f));
        p.settle_scheme = SettleScheme::Run;
        let r = stability::analyze(&m, &p).expect("stable");
        assert_eq!(r.settle_scheme, Scheme::Gear6);
        assert_eq!(r.settle_max_stable_dt_s, r.max_stable_dt_s);
        assert_eq!(r.settle_limiting_case, r.limiting_case);
        assert_eq!(r.settle_dt_multiple, gear6, "at {f} Hz, settled by Gear 6");
    }
}

/// A multiple asked for is checked against the bound of settling's scheme: at 40 Hz, 12 dt =
/// 1.5e-4 s is within velocity Verlet's, 13 dt = 1.625e-4 s is past it and refused (unless the
/// check is off); settled by the run's Gear 6, 4 dt = 5.0e-5 s is within its bound and 5 dt is
/// refused; 1 settles at dt.
#[test]
fn a_multiple_past_the_bound_is_refused() {
    for (settle_scheme, within, name) in [
        (SettleScheme::Verlet, 12, "verlet"),
        (SettleScheme::Run, 4, "gear6"),
    ] {
        let (m, mut p) = paper_at(40.0);
        p.settle_scheme = settle_scheme;
        p.settle_step = SettleStep::Multiple(within);
        let r = stability::analyze(&m, &p).expect("within the bound");
        assert_eq!(r.settle_dt_s, within as f64 * 1.25e-5);
        p.settle_step = SettleStep::Multiple(within + 1);
        let e = stability::analyze(&m, &p).expect_err("past the bound");
        assert_eq!(e.kind, RefusalKind::SettleTimeStep);
        let msg = e.to_string();
        assert!(msg.contains(&format!("at most {within}")), "{msg}");
        assert!(
            msg.contains(&format!("the {name} stability bound")),
            "{msg}"
        );
        assert!(Simulation::new(m.clone(), p.clone()).is_err());
        p.guards.check_stability = false;
        assert_eq!(
            stability::analyze(&m, &p)
                .expect("unchecked")
                .settle_dt_multiple,
            within + 1
        );
        p.settle_step = SettleStep::Multiple(1);
        p.guards.check_stability = true;
        let r = stability::analyze(&m, &p).expect("dt");
        assert_eq!(r.settle_dt_s, r.dt_s);
    }
}

/// Settling's bed does not depend on the run's scheme: a Gear 6 run settled by velocity Verlet
/// (the default) and a Verlet run settled by its own scheme settle into the same bed, to the
/// bit; then each shakes with its own scheme.
#[test]
fn the_settled_bed_is_the_same_for_every_run_scheme() {
    let settled = |scheme: Scheme, settle_scheme: SettleScheme| {
        let (m, mut p) = paper_at(40.0);
        p.scheme = scheme;
        p.settle_scheme = settle_scheme;
        p.settle_max_s = 0.1;
        let mut sim = Simulation::new(m, p).expect("setup");
        let out = sim.settle(&mut |_| {}).expect("settle");
        assert_eq!(sim.scheme(), Scheme::Verlet);
        let bed: Vec<(f64, f64)> = (0..sim.n()).map(|i| sim.position(i)).collect();
        let speeds: Vec<(f64, f64)> = (0..sim.n()).map(|i| sim.velocity(i)).collect();
        sim.start_shaking();
        assert_eq!(sim.scheme(), scheme);
        (out.steps, bed, speeds, sim)
    };
    let (steps_g6, bed_g6, v_g6, mut g6) = settled(Scheme::Gear6, SettleScheme::Verlet);
    let (steps_vv, bed_vv, v_vv, _) = settled(Scheme::Verlet, SettleScheme::Run);
    assert_eq!(steps_g6, steps_vv);
    assert_eq!(steps_g6, 1340, "0.1 s of 6 dt = 75 us");
    assert!(bed_g6 == bed_vv, "the settled beds differ");
    assert!(v_g6 == v_vv, "the settled velocities differ");
    // The bed at 0.1 s is still moving (it settles at about 0.23 s): a real state to hand on.
    assert!(v_g6.iter().any(|&(vx, vz)| vx.hypot(vz) > 1e-3));
    g6.advance(2000).expect("a cycle of Gear 6 shaking");
}

/// A disc in free fall, far from the belt, through settling at 3 dt (velocity Verlet) and
/// shaking at dt (Gear 6): both are exact for a parabola, so z = z0 - g t^2 / 2 and v = -g t
/// hold to rounding across both changes of step and scheme (the scaled derivatives rescaled by
/// 3^k and 3^-k).
#[test]
fn free_fall_is_exact_across_the_change_of_step() {
    let (m, mut p) = paper_at(40.0);
    p.settle_step = SettleStep::Multiple(3);
    p.settle_threshold_m2_s2 = 0.0; // never settles: falls for settle_max_s
    p.settle_max_s = 0.01;
    let z0 = 0.5;
    let mut sim =
        Simulation::from_discs(m.clone(), p, &[disc(1e-3, 0.01, z0, 0.0, 0.0)]).expect("setup");
    let dt = sim.dt();
    let out = sim.settle(&mut |_| {}).expect("settle");
    assert!(!out.settled);
    assert_eq!(sim.dt(), 3.0 * dt);
    assert!((out.time_s - out.steps as f64 * 3.0 * dt).abs() < 1e-15);
    let g = m.gravity_m_s2;
    let check = |sim: &Simulation, t: f64| {
        let (z, v) = (sim.position(0).1, sim.velocity(0).1);
        let (z_exact, v_exact) = (z0 - 0.5 * g * t * t, -g * t);
        assert!(
            (z - z_exact).abs() < 1e-12,
            "z {z} against {z_exact} at t = {t}"
        );
        assert!(
            (v - v_exact).abs() < 1e-11,
            "v {v} against {v_exact} at t = {t}"
        );
    };
    check(&sim, out.time_s);
    sim.start_shaking();
    assert_eq!(sim.dt(), dt);
    sim.advance(1000).expect("fall");
    check(&sim, out.time_s + 1000.0 * dt);
}

/// Discs released at rest from the placement lattice speed up as they fall: with a test after
/// every step (2000 samples per cycle at 40 Hz, 25 us of settling), `<v^2>` is below the
/// threshold (1e-6 m^2/s^2) for the first 0.1 ms, and a test of the threshold alone ended
/// settling after one step, the bed in the air. The bed falls and comes to rest first (the
/// default sampling settles in 0.21 s).
#[test]
fn a_released_bed_settles_on_the_belt_not_in_the_air() {
    let (m, mut p) = paper_at(40.0);
    p.samples_per_cycle = 2000;
    let mut sim = Simulation::new(m.clone(), p.clone()).expect("setup");
    let out = sim.settle(&mut |_| {}).expect("settle");
    assert!(out.settled);
    assert!(out.mean_sq_velocity_m2_s2 < p.settle_threshold_m2_s2);
    assert!(out.time_s > 0.1, "settled after {} s", out.time_s);
    // On the belt: the lowest disc touches it (z <= its radius, to the overlap guard).
    let lowest = (0..sim.n())
        .map(|i| sim.position(i).1 - 0.5 * sim.diameter(i))
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest < 0.0 && lowest > -0.5e-3,
        "lowest disc's bottom at {lowest} m"
    );
}

/// The progress reports carry settling's steps, which the run-one bar counts: while settling
/// the steps so far, one report every belt cycle's steps of them (2000 at 40 Hz); once shaking
/// all of settling's, the count its outcome gives, in every cycle's report.
#[test]
fn the_progress_reports_carry_settling_steps() {
    let (m, mut p) = paper_at(40.0);
    p.transient_cycles = 1;
    p.average_cycles = 2;
    let sim = Simulation::new(m, p).expect("the paper's scene");
    let spc = sim.steps_per_cycle();
    let (mut settling, mut shaking) = (Vec::new(), Vec::new());
    let out = sim
        .run(&mut |e| {
            if let Event::Progress(r) = e {
                match r.phase {
                    Phase::Settle => settling.push(r.settle_steps),
                    Phase::Shake => shaking.push(r.settle_steps),
                }
            }
        })
        .expect("run");
    assert!(out.settle.settled);
    let expected: Vec<u64> = (1..=settling.len() as u64).map(|k| k * spc).collect();
    assert!(!settling.is_empty());
    assert_eq!(settling, expected);
    assert!(out.settle.steps >= settling.len() as u64 * spc);
    assert!(out.settle.steps < (settling.len() as u64 + 1) * spc);
    assert_eq!(shaking, vec![out.settle.steps; 3]);
}
