//! The setup check refuses a time step past the stability bound, with the numbers; and when it
//! is switched off, the runtime guards stop the run instead of letting it write garbage.

use beltsim_physics::*;

fn paper_10hz(y: f64) -> (Model, Protocol) {
    let mut m = Model::paper();
    m.belt.frequency_hz = 10.0;
    m.contact.stiffness_per_s2 = y * m.gravity_m_s2 / m.mean_diameter_m;
    let mut p = Protocol::paper(&m);
    p.transient_cycles = 2;
    p.average_cycles = 2;
    (m, p)
}

#[test]
fn paper_step_is_accepted_at_y_1e3_and_refused_past_the_bound() {
    // MODEL.md: Y = 1e3 g<m>/<d> runs with dt = 1/(2000 f) at 10 Hz, Y = 1e4 does not.
    let (m, p) = paper_10hz(1e3);
    let r = stability::analyze(&m, &p).expect("Y = 1e3 at 10 Hz is accepted");
    assert!(r.margin >= 1.0 && r.margin < 1.2, "margin {}", r.margin);
    for y in [1.5e3, 1e4] {
        let (m, p) = paper_10hz(y);
        let e = Simulation::new(m, p).expect_err("refused");
        let msg = e.to_string();
        assert!(matches!(e, SetupError::Unstable(_)), "{msg}");
        assert!(msg.contains("largest safe dt"), "{msg}");
        assert!(msg.contains("pair d_min-d_min"), "{msg}");
        if let SetupError::Unstable(r) = e {
            // The suggested step is itself accepted.
            let (m2, mut p2) = paper_10hz(y);
            p2.time_step = TimeStep::Seconds(r.report.max_stable_dt_s);
            assert!(stability::analyze(&m2, &p2).is_ok());
        }
    }
}

#[test]
fn auto_step_is_stable_and_resolves_contacts() {
    let (mut m, mut p) = paper_10hz(1e5);
    m.belt.frequency_hz = 40.0;
    p.time_step = TimeStep::Auto;
    let r = stability::analyze(&m, &p).expect("auto is accepted");
    assert!(r.margin >= 2.0 - 1e-9, "margin {}", r.margin);
    assert!(r.shortest_contact_s / r.dt_s >= 50.0 - 1e-9);
}

#[test]
fn past_the_bound_without_the_check_the_run_aborts() {
    // Y = 2e3 at 10 Hz with the paper's step: margin 0.78. Run it anyway.
    let (m, mut p) = paper_10hz(2e3);
    p.guards.check_stability = false;
    let sim = Simulation::new(m, p).expect("setup without the check");
    let a = sim.run(&mut |_| {}).expect_err("must abort");
    assert!(
        matches!(
            a.kind,
            AbortKind::EnergyBalance { .. }
                | AbortKind::Overlap { .. }
                | AbortKind::NonFinite { .. }
        ),
        "{a}"
    );
    let msg = a.to_string();
    assert!(msg.contains("step") && msg.contains("t ="), "{msg}");
    assert!(a.value.is_finite() || matches!(a.kind, AbortKind::NonFinite { .. }));
}

#[test]
fn within_the_bound_the_energy_balance_closes() {
    let (m, p) = paper_10hz(1e3);
    let out = Simulation::new(m, p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    assert!(
        out.energy.worst_relative < 0.02,
        "{}",
        out.energy.worst_relative
    );
}

/// The belt starts at phase 0 with its full speed, so the rates of its work and of the
/// dissipation jump at t = 0. The first step's trapezoid starts from the rates at t = 0 with the
/// belt moving, and the balance closes from the first step of shaking: on the paper's scene at
/// 40 Hz, to at most 2.2e-4 of the energy throughput over the first 40 steps (seeds 1 to 3).
/// Started from the last step at rest, the trapezoid left half the first step's work out: 0.25
/// after step 1, 4.2e-3 after step 20; started from the first step's own rates, -0.040 after
/// step 1. A run sampled at every step was stopped by the guard at step 1.
#[test]
fn the_energy_balance_closes_from_the_first_step_of_shaking() {
    for seed in 1..=3 {
        let m = Model::paper();
        let mut p = Protocol::paper(&m);
        p.seed = seed;
        let mut sim = Simulation::new(m, p).expect("setup");
        sim.settle(&mut |_| {}).expect("settles");
        sim.start_shaking();
        for step in 1..=40 {
            sim.advance(1).expect("step");
            let rel = sim.check().expect("the guards pass");
            assert!(rel.abs() < 1e-3, "seed {seed}, step {step}: {rel:e}");
        }
    }
}

/// Sampled at every step (2000 samples a cycle at 40 Hz), or asked for more samples than a
/// cycle has steps (5000), a run passes the energy guard from its first step (stopped at step
/// 1 before the ledger's start was mended) and takes one sample a step
/// (`Protocol::samples_taken_per_cycle`), at `k dt` since the shaking started.
#[test]
fn a_run_sampled_at_every_step_passes_its_guards() {
    for asked in [2000, 5000] {
        let m = Model::paper();
        let mut p = Protocol::paper(&m);
        p.transient_cycles = 1;
        p.average_cycles = 1;
        p.samples_per_cycle = asked;
        let sim = Simulation::new(m, p.clone()).expect("setup");
        let (dt, spc) = (sim.dt(), sim.steps_per_cycle());
        assert_eq!(p.samples_taken_per_cycle(spc), spc.min(asked));
        let out = sim.run(&mut |_| {}).expect("the guards pass");
        assert_eq!(out.series.time_s.len() as u64, 2 * spc, "asked {asked}");
        for (k, &t) in out.series.time_s.iter().enumerate() {
            let want = k as f64 * dt;
            assert!(
                (t - want).abs() <= 1e-9 * want.max(dt),
                "sample {k} at {t} s"
            );
        }
        assert!(
            out.energy.worst_relative < 1e-3,
            "asked {asked}: {}",
            out.energy.worst_relative
        );
    }
}

#[test]
fn a_blown_up_state_is_caught_as_non_finite() {
    let m = Model::paper();
    let mut p = Protocol::paper(&m);
    p.guards.check_stability = false;
    p.guards.max_overlap_fraction = 1.0;
    p.guards.energy_tolerance = f64::INFINITY;
    let mut sim = Simulation::from_discs(
        m,
        p,
        &[DiscInit {
            diameter_m: 1e-3,
            x_m: 0.01,
            z_m: 0.01,
            vx_m_s: f64::NAN,
            vz_m_s: 0.0,
        }],
    )
    .expect("setup");
    let e = sim
        .advance(10)
        .and_then(|_| sim.check().map(|_| ()))
        .expect_err("NaN caught");
    assert!(matches!(e.kind, AbortKind::NonFinite { .. }), "{e}");
    assert_eq!(e.particle, Some(0));
}

/// The paper's scene at 40 Hz with `gamma = gamma_s = 1000 g` (10^4 1/s): overdamped contacts.
fn overdamped() -> (Model, Protocol) {
    let mut m = Model::paper();
    m.contact.damping_normal_per_s = 1000.0 * m.gravity_m_s2;
    m.contact.damping_shear_per_s = 1000.0 * m.gravity_m_s2;
    let mut p = Protocol::paper(&m);
    p.settle_max_s = 0.2;
    p.transient_cycles = 1;
    p.average_cycles = 2;
    (m, p)
}

#[test]
fn overdamped_contacts_are_bounded_by_the_dashpots_of_a_packing() {
    // Regression: with only the combined bound (2 contacts along a line) the largest "safe" dt
    // was 8.0e-6 s, and a run there (even at 4.4e-6 s) lost its energy balance (residual ~1,
    // silently, with small overlaps) once the bed packed. With 4.5 dashpots on one disc the
    // bound is G_max / (4.5 gamma) = 0.163 / 4.5e4 = 3.63e-6 s; runs are stable up to about
    // 3.8e-6 s.
    let (m, p) = overdamped();
    let e = stability::analyze(&m, &p).expect_err("paper step refused");
    let msg = e.to_string();
    assert_eq!(e.kind, stability::RefusalKind::TimeStep);
    assert!(msg.contains("pure damping"), "{msg}");
    let r = &e.report;
    let g6 = r.scheme_max_g_dt();
    assert!(
        (r.max_stable_dt_s - g6 / (4.5 * 1e4)).abs() < 1e-9,
        "{}",
        r.max_stable_dt_s
    );
    assert!((3.6e-6..3.7e-6).contains(&r.max_stable_dt_s));
    // At the largest safe dt the run closes its balance.
    let (m2, mut p2) = overdamped();
    p2.time_step = TimeStep::Seconds(r.max_stable_dt_s);
    let out = Simulation::new(m2, p2)
        .expect("the safe dt is accepted")
        .run(&mut |_| {})
        .expect("stable at the safe dt");
    assert!(
        out.energy.worst_relative < 0.005,
        "{}",
        out.energy.worst_relative
    );
    // 21% past it, with the check off, the energy guard stops it.
    let (m3, mut p3) = overdamped();
    p3.time_step = TimeStep::Seconds(4.4e-6);
    p3.guards.check_stability = false;
    let a = Simulation::new(m3, p3)
        .expect("setup without the check")
        .run(&mut |_| {})
        .expect_err("unstable past the damping bound");
    assert!(matches!(a.kind, AbortKind::EnergyBalance { .. }), "{a}");
    assert!(a.stability_margin < 1.0, "{}", a.stability_margin);
}

#[test]
fn a_single_bouncing_disc_closes_its_energy_balance() {
    // Regression: N = 1 has no dissipation to speak of while it falls and bounces, so a scale
    // of throughput alone made a 1e-3 relative error of its kinetic energy look like 0.12 and
    // aborted the settling. The kinetic energy is now part of the scale.
    let mut m = Model::paper();
    m.count = 1;
    let mut p = Protocol::paper(&m);
    p.transient_cycles = 2;
    p.average_cycles = 4;
    let out = Simulation::new(m, p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("a single disc runs");
    assert!(
        out.energy.worst_relative < 0.02,
        "{}",
        out.energy.worst_relative
    );
    assert!(out.energy.kinetic_max > 0.0);
    assert!(
        out.max_overlap > 0.0 && out.max_overlap < 0.5,
        "{}",
        out.max_overlap
    );
}

#[test]
fn contacts_too_soft_for_the_drive_are_refused_and_would_have_aborted() {
    // The paper's most violent scene (80 Hz, A_z = 1.5 <d>, alpha = pi/4) is accepted: estimate
    // 0.72 of d_min (it reaches about 0.6).
    let mut m = Model::paper();
    m.belt.frequency_hz = 80.0;
    m.belt.amplitude_z_m = 1.5e-3;
    m.belt.amplitude_x_m = 1.5e-3;
    let p = Protocol::paper(&m);
    let r = stability::analyze(&m, &p).expect("80 Hz, A_z = 1.5 <d> accepted");
    assert!(
        (r.impact.overlap - 0.715).abs() < 0.01,
        "{}",
        r.impact.overlap
    );
    assert_eq!(r.impact.source, "belt");
    // 200 Hz: peak belt speed 1.78 m/s, estimate 1.19 of d_min: refused with the numbers.
    let mut m = Model::paper();
    m.belt.frequency_hz = 200.0;
    let mut p = Protocol::paper(&m);
    let e = stability::analyze(&m, &p).expect_err("200 Hz refused");
    assert_eq!(e.kind, stability::RefusalKind::Impact);
    let i = &e.report.impact;
    assert!(
        (i.belt_speed_m_s - 1.777).abs() < 1e-3,
        "{}",
        i.belt_speed_m_s
    );
    assert!((i.overlap - 1.19).abs() < 0.01, "{}", i.overlap);
    // Y/<m> >= 1e7 (1.19/0.9)^2 = 1.75e7 1/s^2.
    assert!((i.min_stiffness_per_s2 / 1.75e7 - 1.0).abs() < 0.02);
    let msg = e.to_string();
    assert!(
        msg.contains("too soft") && msg.contains("use Y >="),
        "{msg}"
    );
    // Run anyway, it ends at the overlap guard (0.903 of d_min at t = 0.10 s), and the abort
    // says that the step is not to blame. That is the bed settled by the run's Gear 6; the one
    // settled by velocity Verlet (the default) comes within a hair of the guard (0.8996 or
    // 0.9010, as rounding takes the trajectory), so it may finish or trip the guard: how close
    // an impact comes depends on the bed, the estimate bounds it.
    p.guards.check_stability = false;
    let closest = match Simulation::new(m.clone(), p.clone())
        .expect("setup without the check")
        .run(&mut |_| {})
    {
        Ok(out) => out.max_overlap,
        Err(a) if matches!(a.kind, AbortKind::Overlap { .. }) => a.value,
        Err(a) => panic!("the Verlet-settled bed: {a}"),
    };
    assert!((0.85..=1.19).contains(&closest), "{closest}");
    p.settle_scheme = SettleScheme::Run;
    let a = Simulation::new(m, p)
        .expect("setup without the check")
        .run(&mut |_| {})
        .expect_err("too soft for 200 Hz");
    assert!(matches!(a.kind, AbortKind::Overlap { .. }), "{a}");
    assert!(a.stability_margin > 20.0);
    assert!(a.to_string().contains("too soft"), "{a}");
}
