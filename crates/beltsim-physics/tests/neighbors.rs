//! The Verlet list finds every contact that a brute-force O(N^2) search finds, across the
//! periodic boundary, and the forces of the list equal the brute-force forces.

use beltsim_physics::column::Column;
use beltsim_physics::forces::{self, BeltState, DiscView, ForceParams, Kinematics, Widths};
use beltsim_physics::math::min_image;
use beltsim_physics::neighbors::{ListGeometry, VerletList};
use beltsim_physics::rng::Rng;
use beltsim_physics::Vectors;

const D: f64 = 1e-3;

struct Config {
    x: Vec<f64>,
    z: Vec<f64>,
    radius: Vec<f64>,
    width: f64,
}

fn random_config(seed: u64, n: usize, width_d: f64, height_d: f64) -> Config {
    let mut r = Rng::new(seed);
    let width = width_d * D;
    let mut c = Config {
        x: (0..n).map(|_| r.range(0.0, width)).collect(),
        z: (0..n).map(|_| r.range(0.0, height_d * D)).collect(),
        radius: (0..n).map(|_| 0.5 * r.range(0.5 * D, 1.5 * D)).collect(),
        width,
    };
    // One runaway disc far above (exercises the clamped top row of cells).
    c.z[n / 2] = 1.0;
    c
}

/// Every width the CPU runs for the belt loop, each with every pair loop width up to it.
fn every_widths() -> Vec<Widths> {
    let widths = Vectors::available();
    let pairs_up_to = |belt: Vectors| widths.iter().filter(move |&&p| p <= belt);
    let all = widths
        .iter()
        .flat_map(|&belt| pairs_up_to(belt).map(move |&pairs| Widths { belt, pairs }));
    all.collect()
}

/// The bits of each value, to compare results exactly.
fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|f| f.to_bits()).collect()
}

/// Masses `(d/<d>)^2` (in `<m>`).
fn masses(c: &Config) -> Vec<f64> {
    c.radius.iter().map(|r| (2.0 * r / D).powi(2)).collect()
}

/// `r_i + r_j` and `m_i m_j / (m_i + m_j)` of each pair, as the list keeps them.
fn pair_constants(i: &[u32], j: &[u32], radius: &[f64], mass: &[f64]) -> (Vec<f64>, Vec<f64>) {
    i.iter()
        .zip(j)
        .map(|(&a, &b)| {
            let (a, b) = (a as usize, b as usize);
            (
                radius[a] + radius[b],
                mass[a] * mass[b] / (mass[a] + mass[b]),
            )
        })
        .unzip()
}

fn brute_pairs(c: &Config, extra: f64) -> Vec<(u32, u32)> {
    let n = c.x.len();
    let mut v = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let dx = min_image(c.x[j] - c.x[i], c.width, 0.5 * c.width);
            let dz = c.z[j] - c.z[i];
            let s = c.radius[i] + c.radius[j] + extra;
            if dx * dx + dz * dz < s * s {
                v.push((i as u32, j as u32));
            }
        }
    }
    v
}

#[test]
fn list_contains_exactly_the_pairs_within_the_cutoff() {
    for (seed, n, w, h) in [
        (1, 400, 20.0, 30.0),
        (2, 3000, 100.0, 40.0),
        (3, 50, 8.0, 4.0),
        (4, 20, 8.0, 4.0),
        // About 18 discs to a cell: the wide search's path for cells of more than 8.
        (5, 400, 20.0, 4.0),
    ] {
        let c = random_config(seed, n, w, h);
        let skin = 0.4 * D;
        let mass = masses(&c);
        let g = ListGeometry {
            width: c.width,
            skin,
            d_max: 1.5 * D,
            obstacle: None,
        };
        let mut list = VerletList::with_capacity(n);
        list.build(&c.x, &c.z, &c.radius, &mass, &g);
        // The search in AVX2 and AVX-512 vectors (each where the CPU has it: the cell search,
        // for cells of up to 8 discs and of more, and the all-pairs search of fewer than 32
        // discs) finds the same pairs in the same order.
        for v in Vectors::available() {
            let mut wide = VerletList::with_capacity(n);
            wide.build_with(&c.x, &c.z, &c.radius, &mass, &g, v);
            assert_eq!(wide.pair_i, list.pair_i, "seed {seed}, {v:?}");
            assert_eq!(wide.pair_j, list.pair_j, "seed {seed}, {v:?}");
            assert_eq!(
                bits(&wide.pair_sum),
                bits(&list.pair_sum),
                "seed {seed}, {v:?}"
            );
            assert_eq!(
                bits(&wide.pair_meff),
                bits(&list.pair_meff),
                "seed {seed}, {v:?}"
            );
        }
        let mut got: Vec<(u32, u32)> = list
            .pair_i
            .iter()
            .copied()
            .zip(list.pair_j.iter().copied())
            .collect();
        got.sort_unstable();
        let want = brute_pairs(&c, skin);
        assert_eq!(got, want, "seed {seed}: list and brute force differ");
        // Some pairs do straddle the boundary.
        let across = want
            .iter()
            .filter(|&&(i, j)| (c.x[i as usize] - c.x[j as usize]).abs() > 0.5 * c.width)
            .count();
        assert!(
            across > 0 || n < 100,
            "seed {seed}: no pair across the boundary"
        );
    }
}

#[test]
fn forces_from_the_list_equal_brute_force() {
    let n = 603;
    let c = random_config(7, n, 30.0, 15.0);
    let mut r = Rng::new(8);
    let vx: Vec<f64> = (0..n).map(|_| r.range(-1e-6, 1e-6)).collect();
    let vz: Vec<f64> = (0..n).map(|_| r.range(-1e-6, 1e-6)).collect();
    let mass = masses(&c);
    let inv_d: Vec<f64> = c.radius.iter().map(|r| 0.5 / r).collect();
    let meff_belt: Vec<f64> = mass.iter().map(|m| m / (m + 1.0)).collect();
    let p = ForceParams {
        stiffness: 1e7,
        damping_normal_over_dt: 500.0 / 1.25e-5,
        damping_shear_over_dt: 500.0 / 1.25e-5,
        width: c.width,
        half_width: 0.5 * c.width,
        inv_d_mean: 1.0 / D,
        max_inv_diameter: inv_d.iter().copied().fold(0.0, f64::max),
    };
    let mut list = VerletList::with_capacity(n);
    list.build(
        &c.x,
        &c.z,
        &c.radius,
        &mass,
        &ListGeometry {
            width: c.width,
            skin: 0.4 * D,
            d_max: 1.5 * D,
            obstacle: None,
        },
    );
    let view = DiscView {
        radius: &c.radius,
        inv_diameter: &inv_d,
        meff_belt: &meff_belt,
        meff_obstacle: &meff_belt,
    };
    let kin = Kinematics {
        x: &c.x,
        z: &c.z,
        vx: &vx,
        vz: &vz,
    };
    let belt = BeltState {
        z: 2.0 * D,
        vx_dt: 1e-7,
        vz_dt: -1e-7,
    };
    let from_list =
        |pairs: usize, wide: Option<(Widths, &mut [u32])>, fx: &mut [f64], fz: &mut [f64]| {
            forces::evaluate::<true, false>(
                &p,
                belt,
                None,
                view,
                kin,
                &list.pair_i[..pairs],
                &list.pair_j[..pairs],
                &list.pair_sum[..pairs],
                &list.pair_meff[..pairs],
                &[],
                wide,
                fx,
                fz,
            )
        };
    let listed = list.pair_i.len();
    let (mut fx, mut fz) = (vec![0.0; n], vec![0.0; n]);
    let t_list = from_list(listed, None, &mut fx, &mut fz);
    // The pair and belt loops in explicit vectors, at each width the CPU has and each pair
    // loop width up to it, give the scalar loops' bits; the first pairs of the list alone too,
    // so that every remainder of a whole vector is left over, of the listed and of the
    // touching pairs.
    for pairs in (listed - 8..=listed).rev() {
        let (mut sx, mut sz) = (vec![0.0; n], vec![0.0; n]);
        let t_scalar = from_list(pairs, None, &mut sx, &mut sz);
        for w in every_widths() {
            let mut scratch = vec![0u32; pairs + forces::WIDE_EXTRA];
            let (mut wx, mut wz) = (vec![0.0; n], vec![0.0; n]);
            let t_wide = from_list(pairs, Some((w, &mut scratch)), &mut wx, &mut wz);
            assert_eq!(t_wide, t_scalar, "{w:?}, {pairs} pairs");
            assert!(
                bits(&wx) == bits(&sx) && bits(&wz) == bits(&sz),
                "{w:?}, {pairs} pairs"
            );
        }
    }
    // Brute force: every pair.
    let all = brute_pairs(&c, 0.0);
    let (bi, bj): (Vec<u32>, Vec<u32>) = all.into_iter().unzip();
    let (bs, bm) = pair_constants(&bi, &bj, &c.radius, &mass);
    let (mut gx, mut gz) = (vec![0.0; n], vec![0.0; n]);
    let t_brute = forces::evaluate::<true, false>(
        &p,
        belt,
        None,
        view,
        kin,
        &bi,
        &bj,
        &bs,
        &bm,
        &[],
        None,
        &mut gx,
        &mut gz,
    );
    let scale = fx.iter().chain(&fz).fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(scale > 0.0);
    for i in 0..n {
        assert!((fx[i] - gx[i]).abs() <= 1e-12 * scale, "fx[{i}]");
        assert!((fz[i] - gz[i]).abs() <= 1e-12 * scale, "fz[{i}]");
    }
    assert!((t_list.elastic - t_brute.elastic).abs() <= 1e-12 * t_brute.elastic);
    // Newton's third law: disc-disc forces sum to zero; only the belt pushes the total.
    let (mut sx, mut sz) = (0.0, 0.0);
    let mut ax = vec![0.0; n];
    let mut az = vec![0.0; n];
    forces::evaluate::<true, false>(
        &p,
        BeltState { z: -1.0, ..belt },
        None,
        view,
        kin,
        &bi,
        &bj,
        &bs,
        &bm,
        &[],
        None,
        &mut ax,
        &mut az,
    );
    for i in 0..n {
        sx += ax[i];
        sz += az[i];
    }
    assert!(
        sx.abs() < 1e-9 * scale && sz.abs() < 1e-9 * scale,
        "{sx} {sz}"
    );
}

/// The largest ratio, over every pair of discs, of the distance between their moves `u` (m)
/// to the sum of their skins `skins` (m), by brute force; with `fixed` the skin of a fixed
/// body, whose move (none) is one of them.
fn largest_relative_move(u: &[(f64, f64)], skins: &[f64], fixed: Option<f64>) -> f64 {
    let mut all: Vec<((f64, f64), f64)> = u.iter().copied().zip(skins.iter().copied()).collect();
    if let Some(s) = fixed {
        all.push(((0.0, 0.0), s));
    }
    let mut q: f64 = 0.0;
    for (a, (p, sp)) in all.iter().enumerate() {
        for (r, sr) in &all[a + 1..] {
            q = q.max(((p.0 - r.0).powi(2) + (p.1 - r.1).powi(2)).sqrt() / (sp + sr));
        }
    }
    q
}

/// A list whose build saw the discs at `refs` with the skins `skins` (and a fixed obstacle of
/// skin `fixed`, if any), asked about the discs moved by `u`, at every width the CPU runs: the
/// widths agree, and the answer is returned.
fn holds(refs: &[(f64, f64)], u: &[(f64, f64)], skins: &[f64], fixed: Option<f64>) -> bool {
    let mut list = VerletList::default();
    list.x_ref = refs.iter().map(|r| r.0).collect();
    list.z_ref = refs.iter().map(|r| r.1).collect();
    list.skin_of = Column::from_slice(skins);
    let x: Vec<f64> = refs.iter().zip(u).map(|(r, m)| r.0 + m.0).collect();
    let z: Vec<f64> = refs.iter().zip(u).map(|(r, m)| r.1 + m.1).collect();
    let answers: Vec<bool> = Vectors::available()
        .into_iter()
        .map(|v| list.holds_after_moves((&x, &z), fixed, v))
        .collect();
    assert!(
        answers.iter().all(|&a| a == answers[0]),
        "the widths disagree: {answers:?}"
    );
    answers[0]
}

#[test]
fn relative_moves_keep_the_list_only_while_no_two_moves_differ_by_their_skins() {
    let skin = 0.4 * D;
    // The test bounds each pair's relative move within a factor cos(pi/8) of the sum of its
    // skins: it keeps the list wherever every |u_i - u_j| <= (s_i + s_j) cos(pi/8) and never
    // where one |u_i - u_j| > s_i + s_j.
    let sure = std::f64::consts::FRAC_PI_8.cos() * (1.0 - 1e-9);
    let mut r = Rng::new(7);
    let (mut kept, mut rebuilt, mut between) = (0, 0, 0);
    for trial in 0..4000 {
        // 37 discs: the explicit loop's vectors and the scalar rest. The moves: a shared part
        // of up to 100 skins (the bed's flight and bounce) and a part of each disc's own; the
        // skins: one for all (every fourth trial) or each disc's own, from 0.05 to 0.4 <d>,
        // the fast discs' the larger.
        let n = 37;
        let fixed = (trial % 5 == 0).then_some(0.5 * skin);
        let refs: Vec<(f64, f64)> = (0..n)
            .map(|_| (r.range(0.0, 20.0 * D), r.range(0.0, 10.0 * D)))
            .collect();
        let shared = if fixed.is_some() {
            (r.range(-0.4, 0.4) * skin, r.range(-0.4, 0.4) * skin)
        } else {
            (r.range(-100.0, 100.0) * skin, r.range(-100.0, 100.0) * skin)
        };
        let own = r.range(0.0, 0.8) * skin;
        let one = trial % 4 == 0;
        let (u, skins): (Vec<(f64, f64)>, Vec<f64>) = (0..n)
            .map(|_| {
                let (a, f) = (r.range(0.0, std::f64::consts::TAU), r.uniform().sqrt());
                let s = if one {
                    0.5 * skin
                } else {
                    (0.125 + 0.375 * f) * skin
                };
                (
                    (shared.0 + own * f * a.cos(), shared.1 + own * f * a.sin()),
                    s,
                )
            })
            .unzip();
        let q = largest_relative_move(&u, &skins, fixed);
        let h = holds(&refs, &u, &skins, fixed);
        assert!(
            !h || q <= 1.0,
            "trial {trial}: kept with a pair's moves {q} times its skins apart"
        );
        assert!(
            h || q > sure,
            "trial {trial}: rebuilt with every pair's moves within {q} of its skins"
        );
        match (h, q > sure) {
            (true, false) => kept += 1,
            (false, _) => rebuilt += 1,
            (true, true) => between += 1,
        }
    }
    // Both answers occur often, and the band of the bound's slack is seen too.
    assert!(
        kept > 500 && rebuilt > 500 && between > 20,
        "{kept} {rebuilt} {between}"
    );
}

#[test]
fn relative_moves_of_a_fixed_body_a_non_finite_move_and_no_references() {
    let skin = 0.4 * D;
    let skins = vec![0.5 * skin; 9];
    let refs: Vec<(f64, f64)> = (0..9).map(|i| (i as f64 * D, 2.0 * D)).collect();
    // The whole bed 3 skins up: kept, but not near a fixed obstacle.
    let up = vec![(0.0, 3.0 * skin); 9];
    assert!(holds(&refs, &up, &skins, None));
    assert!(!holds(&refs, &up, &skins, Some(0.5 * skin)));
    // Near an obstacle of skin 0.2 skins, discs of skin 0.29 skins may move by the sum, 0.49
    // skins, and are kept while they moved by at most cos(pi/8) of it (0.4527): 0.45 skins up
    // is kept, 0.5 is not.
    let small = vec![0.29 * skin; 9];
    let near = |k: f64| vec![(0.0, k * skin); 9];
    assert!(holds(&refs, &near(0.45), &small, Some(0.2 * skin)));
    assert!(!holds(&refs, &near(0.5), &small, Some(0.2 * skin)));
    // One disc's move NaN or infinite, at a vector's lane and in the scalar rest.
    for at in [1, 8] {
        for bad in [f64::NAN, f64::INFINITY] {
            let mut u = up.clone();
            u[at].0 = bad;
            assert!(!holds(&refs, &u, &skins, None), "disc {at} moved by {bad}");
        }
    }
    // A list never built has no references: not kept.
    let x = vec![0.0; 9];
    for v in Vectors::available() {
        assert!(!VerletList::default().holds_after_moves((&x, &x), None, v));
    }
}
