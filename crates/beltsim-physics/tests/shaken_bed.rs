//! The shaken bed: conservation with gamma_s = 0, no lift below Gamma = 1, transport above it.

mod common;

use beltsim_physics::*;
use common::*;

fn paper_at(f: f64, transient: u64, average: u64) -> (Model, Protocol) {
    let mut m = Model::paper();
    m.belt.frequency_hz = f;
    let mut p = Protocol::paper(&m);
    p.transient_cycles = transient;
    p.average_cycles = average;
    (m, p)
}

/// gamma_s = 0: no tangential force anywhere, disc-disc forces are pairwise opposite and the
/// belt's normal is vertical, so the total horizontal momentum is a constant of the motion.
#[test]
fn no_shear_conserves_horizontal_momentum() {
    let (mut m, mut p) = paper_at(40.0, 5, 20);
    m.contact.damping_shear_per_s = 0.0;
    p.initial_vx_m_s = 0.02;
    let sim = Simulation::new(m.clone(), p).expect("setup");
    assert!(!sim.variant().shear, "the shear terms are compiled out");
    let out = sim.run(&mut |_| {}).expect("run");
    let px = &out.series.momentum_x;
    let p0 = px[0];
    let total_mass: f64 = {
        // sum of masses = p0 / v0 since all discs got v0 on top of zero momentum.
        p0 / 0.02
    };
    assert!(total_mass > 100.0, "{total_mass}");
    let worst = px.iter().map(|v| (v - p0).abs()).fold(0.0, f64::max);
    // Rounding: ~1e-16 per operation over 1e5 steps of 200 discs, relative to sum m |v|.
    let scale = total_mass * 0.3;
    assert!(
        worst / scale < 1e-11,
        "momentum drift {:.3e} of {scale}",
        worst / scale
    );
    assert!(out
        .series
        .vx_m_s
        .iter()
        .all(|v| (v - out.series.vx_m_s[0]).abs() < 0.05));
}

#[test]
fn no_shear_no_transport() {
    let (mut m, p) = paper_at(40.0, 5, 30);
    m.contact.damping_shear_per_s = 0.0;
    let out = Simulation::new(m.clone(), p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let (vx, sem) = vx_and_sem(&out);
    // With zero initial momentum the mean velocity per disc is zero up to mass-weighting: it
    // fluctuates around zero, by at most 1.2e-3 m/s (3.2 of its block error bar) over seeds
    // 1 to 8 settled at dt and at 2 dt, against 0.165 m/s with shear: at most 1% of the belt's
    // peak speed (2.5e-3 m/s).
    let peak = m.belt.peak_speed_x_m_s();
    assert!(
        vx.abs() < 0.01 * peak,
        "V_x = {vx} +- {sem}, peak belt speed {peak}"
    );
    assert!(out.series.momentum_x.iter().all(|p| p.abs() < 1e-9));
}

/// 10 Hz: Gamma = 0.40 < 1. The bed rides the belt without losing contact and barely moves:
/// |V_x| below 2% of the belt's peak speed (the slow viscous creep is physical).
#[test]
fn below_onset_the_bed_does_not_lift() {
    let (m, p) = paper_at(10.0, 10, 20);
    assert!(m.belt.gamma_accel(m.gravity_m_s2) < 1.0);
    let out = Simulation::new(m.clone(), p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let airborne: u64 = out.blocks.iter().map(|b| b.airborne_samples).sum();
    assert_eq!(airborne, 0, "the bed left the belt");
    let (vx, _) = vx_and_sem(&out);
    let peak = m.belt.peak_speed_x_m_s();
    assert!(vx.abs() < 0.02 * peak, "V_x = {vx}, peak belt speed {peak}");
}

/// 40 Hz: Gamma = 6.3. The bed leaves the belt and is carried in +x.
#[test]
fn above_onset_the_bed_moves_forward() {
    let (m, p) = paper_at(40.0, 20, 20);
    let out = Simulation::new(m.clone(), p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let (vx, sem) = vx_and_sem(&out);
    assert!(vx > 10.0 * sem && vx > 0.05, "V_x = {vx} +- {sem}");
    let airborne: u64 = out.blocks.iter().map(|b| b.airborne_samples).sum();
    assert!(airborne > 0, "the bed never left the belt at Gamma = 6.3");
    assert!(
        out.energy.worst_relative < 0.02,
        "{}",
        out.energy.worst_relative
    );
}

#[test]
fn same_seed_same_bits_other_seed_other_bits() {
    let (m, mut p) = paper_at(30.0, 2, 3);
    p.recording.trajectory_every_steps = Some(50);
    let a = Simulation::new(m.clone(), p.clone())
        .expect("setup")
        .run(&mut |_| {})
        .expect("a");
    let b = Simulation::new(m.clone(), p.clone())
        .expect("setup")
        .run(&mut |_| {})
        .expect("b");
    assert_eq!(a, b);
    assert_eq!(
        a.series
            .vx_m_s
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        b.series
            .vx_m_s
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );
    p.seed = 2;
    let c = Simulation::new(m, p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("c");
    assert_ne!(a.series.vx_m_s, c.series.vx_m_s);
}

#[test]
fn trajectory_and_snapshots_are_recorded() {
    let (m, mut p) = paper_at(20.0, 2, 4);
    p.recording.trajectory_every_steps = Some(50);
    p.recording.snapshots = 2;
    let out = Simulation::new(m.clone(), p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run");
    let t = out.trajectory.expect("trajectory");
    // One cycle of 2000 steps every 50 steps: frames 0, 50, ..., 2000.
    assert_eq!(t.time_s.len(), 41);
    assert_eq!(t.x_m[0].len(), 200);
    let dt = t.time_s[1] - t.time_s[0];
    assert!((dt - 50.0 / (2000.0 * 20.0)).abs() < 1e-12);
    assert_eq!(out.snapshots.len(), 2);
    assert_eq!(out.snapshots[1].cycle, 5);
    assert_eq!(out.snapshots[0].cycle, 3);
    let s = &out.snapshots[1];
    assert!(s.x_m.iter().all(|&x| (0.0..m.width_m).contains(&x)));
    assert!(s.diameter_m.iter().all(|&d| (0.5e-3..=1.5e-3).contains(&d)));
}
