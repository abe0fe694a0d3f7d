//! The stability analysis against the model notes, the QR alone and the heap matrices.

use super::*;

/// [`is_stable`] by the QR iterations alone, at `(w dt, gamma dt)`.
fn qr_is_stable(scheme: Scheme, w_dt: f64, g_dt: f64) -> bool {
    qr_stable(scheme, &amplification_array(scheme, w_dt, g_dt))
}

#[test]
fn pure_damping_bounds_match_the_model_notes() {
    // MODEL.md: one-pass Gear 6 is stable for pure damping while gamma dt < ~0.17,
    // Gear 5 ~0.31, Verlet ~2.
    let g6 = max_stable_dt(Scheme::Gear6, 0.0, 1.0);
    let g5 = max_stable_dt(Scheme::Gear5, 0.0, 1.0);
    let vv = max_stable_dt(Scheme::Verlet, 0.0, 1.0);
    assert!((g6 - 0.17).abs() < 0.02, "gear6 {g6}");
    assert!((g5 - 0.31).abs() < 0.03, "gear5 {g5}");
    assert!((vv - 2.0).abs() < 0.05, "verlet {vv}");
}

#[test]
fn verlet_oscillator_bound_is_two() {
    // Velocity Verlet on an undamped oscillator is stable exactly for w dt < 2.
    let vv = max_stable_dt(Scheme::Verlet, 1.0, 0.0);
    assert!((vv - 2.0).abs() < 1e-6, "{vv}");
}

#[test]
fn cheap_verdicts_agree_with_the_qr_and_the_bounds_are_its_bits() {
    // Every verdict of the characteristic polynomial's test equals the QR's, on a grid
    // through and past every scheme's region, and most points get one.
    for scheme in [Scheme::Gear6, Scheme::Gear5, Scheme::Verlet] {
        let (mut decided, mut points) = (0, 0);
        for a in 0..=80 {
            for b in 0..=80 {
                let (w_dt, g_dt) = (0.05 * a as f64, 0.05 * b as f64);
                let fast = cheap_verdict(scheme, w_dt, &amplification_array(scheme, w_dt, g_dt));
                points += 1;
                if let Some(v) = fast {
                    decided += 1;
                    assert_eq!(
                        v,
                        qr_is_stable(scheme, w_dt, g_dt),
                        "{scheme:?} {w_dt} {g_dt}"
                    );
                }
            }
        }
        assert!(
            decided * 10 >= points * 9,
            "{scheme:?}: {decided} of {points}"
        );
        // The bounds along rays of every direction (and the axes), marched and bisected
        // with the cheap verdicts, are those of the QR alone, to the bit.
        for k in 0..=32 {
            let angle = 0.5 * std::f64::consts::PI * k as f64 / 32.0;
            let (w, gamma) = (angle.cos(), angle.sin());
            let (w, gamma) = (if k == 32 { 0.0 } else { w }, gamma);
            let qr = march_bound(w, gamma, |dt| qr_is_stable(scheme, w * dt, gamma * dt));
            let fast = max_stable_dt(scheme, w, gamma);
            assert_eq!(
                fast.to_bits(),
                qr.to_bits(),
                "{scheme:?} ray {k}: {fast} {qr}"
            );
        }
    }
    // And the paper scene's cases.
    let model = Model::paper();
    let protocol = Protocol::paper(&model);
    let coordination = Coordination {
        contacts: protocol.guards.coordination,
        dashpots: protocol.guards.damping_coordination,
    };
    for scheme in [Scheme::Gear6, Scheme::Gear5, Scheme::Verlet] {
        for c in contact_cases(&model, scheme, coordination) {
            let w_eff = c.omega0_per_s * coordination.contacts.sqrt();
            let g = coordination.contacts * c.damping_per_s.max(c.shear_per_s);
            let qr = march_bound(w_eff, g, |dt| qr_is_stable(scheme, w_eff * dt, g * dt));
            assert_eq!(
                max_stable_dt(scheme, w_eff, g).to_bits(),
                qr.to_bits(),
                "{}",
                c.name
            );
        }
    }
}

#[test]
fn the_galloping_search_gives_the_bits_of_the_march_point_by_point() {
    // On 1025 rays of every direction (and the axes), scaled from 1e-3 to 1e3: the same bits,
    // every scheme's steps being stable up to its bound and unstable past it on each of them.
    for scheme in [Scheme::Gear6, Scheme::Gear5, Scheme::Verlet] {
        for k in 0..=1024 {
            let angle = 0.5 * std::f64::consts::PI * k as f64 / 1024.0;
            let scale = 10f64.powf(-3.0 + 6.0 * (k % 7) as f64 / 6.0);
            let (w, gamma) = (scale * angle.cos(), scale * angle.sin());
            let w = if k == 1024 { 0.0 } else { w };
            let stable = |dt: f64| is_stable(scheme, w, gamma, dt);
            let marched = march_bound(w, gamma, stable);
            let galloped = gallop_bound(w, gamma, stable);
            assert_eq!(
                galloped.to_bits(),
                marched.to_bits(),
                "{scheme:?} ray {k}: {galloped} {marched}"
            );
            assert_eq!(
                galloped.to_bits(),
                max_stable_dt(scheme, w, gamma).to_bits()
            );
        }
    }
    // A test that is stable everywhere returns the grid's last point, at or past rate dt = 20;
    // one stable nowhere past the start returns a bound within its first 1%.
    for (w, gamma) in [(1.0, 0.0), (0.0, 3.0), (2.0, 5.0)] {
        let all = gallop_bound(w, gamma, |_| true);
        assert_eq!(all.to_bits(), march_bound(w, gamma, |_| true).to_bits());
        let rate: f64 = f64::max(w, gamma);
        assert!(all * rate >= 20.0 && all * rate < 20.2, "{all}");
        let none = gallop_bound(w, gamma, |dt| dt * rate <= 1e-2);
        assert_eq!(
            none.to_bits(),
            march_bound(w, gamma, |dt| dt * rate <= 1e-2).to_bits()
        );
        assert!((none * rate - 1e-2).abs() < 1e-15, "{none}");
    }
}

#[test]
fn fixed_size_radius_is_the_dynamic_one_to_the_bit() {
    // The stack matrices of `is_stable` against `spectral_radius(&amplification(..))`, on a
    // grid through and past every scheme's region (w dt, gamma dt in [0, 4]).
    for scheme in [Scheme::Gear6, Scheme::Gear5, Scheme::Verlet] {
        let fixed = match scheme {
            Scheme::Gear6 => radius6,
            Scheme::Gear5 => radius5,
            Scheme::Verlet => radius3,
        };
        for a in 0..=40 {
            for b in 0..=40 {
                let (w_dt, g_dt) = (0.1 * a as f64, 0.1 * b as f64);
                let dynamic = spectral_radius(&amplification(scheme, w_dt, g_dt));
                let stack = fixed(&amplification_array(scheme, w_dt, g_dt));
                assert_eq!(
                    stack.to_bits(),
                    dynamic.to_bits(),
                    "{scheme:?} {w_dt} {g_dt}"
                );
            }
        }
    }
}

/// A bound is found within [`march::BISECT_TOL`] of the edge, on its stable side, in at most 50
/// tests: edges placed anywhere in the grid's steps but its last (where the march gives the
/// point before), on rays of rates from 1 to 1e6 1/s.
#[test]
fn a_bound_is_found_to_the_bisections_tolerance() {
    use std::cell::Cell;
    for rate in [1.0, 3.7e2, 1e6] {
        for edge_rate_dt in [0.0101, 0.17, 1.0, 1.999_999, 2.0, 7.777_777_7, 19.5] {
            let edge: f64 = edge_rate_dt / rate;
            let tests = Cell::new(0);
            let bound = gallop_bound(rate, 0.5 * rate, |dt| {
                tests.set(tests.get() + 1);
                dt <= edge
            });
            assert!(
                bound <= edge && edge - bound <= march::BISECT_TOL * edge,
                "rate {rate}: bound {bound:e} for the edge {edge:e}"
            );
            assert!(tests.get() <= 50, "{} tests", tests.get());
        }
    }
}
