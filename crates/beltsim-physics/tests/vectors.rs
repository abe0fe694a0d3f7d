//! The step loop and the samples built for every vector width the CPU runs (baseline, AVX2,
//! AVX-512), with every pair loop width up to it, give the same output to the bit: the widths
//! change the code generated, not the operations or their order.

use beltsim_physics::*;

fn bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(v, bincode::config::standard()).expect("encode")
}

/// Run `m`, `p` at every width, with every pair loop width up to it, and check that the outputs
/// agree; returns the widths tried.
fn same_at_every_width(m: &Model, p: &Protocol) -> Vec<Vectors> {
    let widths = Vectors::available();
    let mut reference = None;
    for &v in &widths {
        for &pairs in widths.iter().filter(|&&w| w <= v) {
            let mut sim = Simulation::new(m.clone(), p.clone()).expect("setup");
            sim.force_vectors(v);
            assert_eq!(sim.vectors(), v);
            assert_eq!(sim.pair_vectors(), v.pair_width());
            sim.force_pair_vectors(pairs);
            assert_eq!(sim.pair_vectors(), pairs);
            let out = bytes(&sim.run(&mut |_| {}).expect("run"));
            match &reference {
                None => reference = Some(out),
                Some(r) => assert!(
                    *r == out,
                    "{v:?} ({pairs:?} pairs) differs from {:?}",
                    widths[0]
                ),
            }
        }
    }
    widths
}

#[test]
fn every_width_gives_the_same_bits_for_the_paper_scene() {
    let m = Model::paper();
    let mut p = Protocol::paper(&m);
    p.settle_max_s = 0.2;
    p.transient_cycles = 2;
    p.average_cycles = 4;
    let widths = same_at_every_width(&m, &p);
    assert!(widths.contains(&Vectors::Baseline));
    assert_eq!(widths.last().copied(), Some(Vectors::detect()));
}

#[test]
fn every_width_gives_the_same_bits_with_an_obstacle_and_each_scheme() {
    let mut m = Model::paper();
    m.obstacle = Some(Obstacle {
        diameter_m: 3.0 * m.mean_diameter_m,
        x_m: 0.5 * m.width_m,
        z_m: 2.0 * m.mean_diameter_m,
        mass: ObstacleMass::Infinite,
    });
    m.contact.damping_shear_per_s = 0.0;
    for scheme in [Scheme::Gear5, Scheme::Verlet] {
        let mut p = Protocol::paper(&m);
        p.scheme = scheme;
        p.settle_max_s = 0.1;
        p.transient_cycles = 1;
        p.average_cycles = 2;
        same_at_every_width(&m, &p);
    }
}

/// A count that fills neither the integrator's blocks (256 discs) nor its vectors: the second
/// block has 45 discs, five groups of two vectors, one vector alone and one disc for the
/// scalar code (at AVX2).
#[test]
fn every_width_gives_the_same_bits_for_a_count_that_fills_no_block() {
    let mut m = Model::paper();
    m.count = 301;
    m.width_m = 30.0 * m.mean_diameter_m;
    let mut p = Protocol::paper(&m);
    p.settle_max_s = 0.1;
    p.transient_cycles = 1;
    p.average_cycles = 2;
    same_at_every_width(&m, &p);
}

/// The pair loop's width is the step loop's, except AVX-512 on an AMD CPU (the vendor as
/// Linux reports it in /proc/cpuinfo), which takes AVX2's.
#[test]
fn the_pair_loop_is_the_step_loops_width_but_avx2_at_avx512_on_amd() {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let vendor = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("vendor_id"))
        .map(|v| v.trim_start_matches([' ', '\t', ':']).trim());
    let Some(vendor) = vendor else {
        return; // not Linux on x86: nothing to compare with
    };
    let amd = vendor == "AuthenticAMD";
    assert_eq!(Vectors::Baseline.pair_width(), Vectors::Baseline);
    assert_eq!(Vectors::Avx2.pair_width(), Vectors::Avx2);
    let expected = if amd { Vectors::Avx2 } else { Vectors::Avx512 };
    assert_eq!(Vectors::Avx512.pair_width(), expected, "vendor {vendor}");
    let sim = Simulation::new(Model::paper(), Protocol::paper(&Model::paper())).expect("setup");
    assert_eq!(sim.pair_vectors(), Vectors::detect().pair_width());
}
