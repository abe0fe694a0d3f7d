//! Setting a run up: the checks of a model and protocol that the kernel itself relies on, and
//! the random, non-overlapping initial placement of the discs.

use crate::error::SetupError;
use crate::math::{min_image, Real};
use crate::model::{Model, Protocol, SizeDraw, LATTICE_PITCH};
use crate::rng::Rng;

/// Initial condition of one disc, for hand-built configurations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscInit {
    /// Diameter (m).
    pub diameter_m: Real,
    /// Centre x (m), lab frame; wrapped into `[0, L)` at setup.
    pub x_m: Real,
    /// Centre z (m), lab frame (the belt at rest is at z = 0).
    pub z_m: Real,
    /// Horizontal velocity (m/s).
    pub vx_m_s: Real,
    /// Vertical velocity (m/s).
    pub vz_m_s: Real,
}

/// Checks that the kernel itself relies on (the scene layer reports them with file and key).
pub(crate) fn check_model(model: &Model, protocol: &Protocol) -> Result<(), SetupError> {
    let bad = |what: &str, reason: String| {
        Err(SetupError::Invalid {
            what: what.into(),
            reason,
        })
    };
    if !(protocol.skin_m > 0.0 && protocol.skin_m.is_finite()) {
        return bad(
            "skin",
            format!(
                "the largest pair skin must be positive, got {:e} m",
                protocol.skin_m
            ),
        );
    }
    if !(protocol.skin_min_m > 0.0 && protocol.skin_min_m <= protocol.skin_m) {
        return bad(
            "skin",
            format!(
                "the smallest pair skin must lie in (0, {:e}] m (the largest), got {:e} m",
                protocol.skin_m, protocol.skin_min_m
            ),
        );
    }
    if !(protocol.skin_lifetime_steps >= 0.0 && protocol.skin_lifetime_steps.is_finite()) {
        return bad(
            "skin",
            format!(
                "the list's lifetime must be a finite number of steps >= 0, got {}",
                protocol.skin_lifetime_steps
            ),
        );
    }
    let reach = model.diameter_max_m + protocol.skin_m;
    if !(model.width_m > 2.0 * reach) {
        return bad(
            "width",
            format!(
                "the periodic width {:.4e} m must exceed 2 (d_max + skin) = {:.4e} m",
                model.width_m,
                2.0 * reach
            ),
        );
    }
    if let Some(o) = model.obstacle {
        let r = 0.5 * o.diameter_m + model.diameter_max_m + protocol.skin_m;
        if !(model.width_m > 2.0 * r) {
            return bad(
                "obstacle",
                format!(
                    "the obstacle and its periodic image are closer than 2 (r_o + d_max + skin) \
                     = {:.4e} m",
                    2.0 * r
                ),
            );
        }
    }
    if protocol.average_cycles > 0
        && (protocol.block_cycles == 0
            || !protocol
                .average_cycles
                .is_multiple_of(protocol.block_cycles))
    {
        return bad(
            "block_cycles",
            format!(
                "{} must divide the averaging window of {} cycles",
                protocol.block_cycles, protocol.average_cycles
            ),
        );
    }
    Ok(())
}

/// Random non-overlapping placement: a jittered square lattice of pitch `1.05 d_max`
/// (`LATTICE_PITCH`), filled from the belt up to at most `fill_height_max_m` in a random order
/// of the top row, avoiding the obstacle; diameters uniform in `[d_min, d_max)`, independent or
/// stratified ([`SizeDraw`]); discs at rest. The protocol's seed decides everything.
pub fn place(model: &Model, protocol: &Protocol) -> Result<Vec<DiscInit>, SetupError> {
    let mut rng = Rng::new(protocol.seed);
    let n = model.count;
    let pitch = LATTICE_PITCH * model.diameter_max_m;
    let cols = (model.width_m / pitch).floor() as usize;
    let capacity_rows = (protocol.fill_height_max_m / pitch).floor() as usize;
    let fits = |slots: usize| SetupError::DoesNotFit {
        count: n,
        capacity: slots,
        height_m: protocol.fill_height_max_m,
    };
    if cols == 0 {
        return Err(fits(0));
    }
    let cell_w = model.width_m / cols as f64;
    let half_width = 0.5 * model.width_m;
    let blocked = |x: f64, z: f64| -> bool {
        model.obstacle.is_some_and(|o| {
            let dx = min_image(x - o.x_m, model.width_m, half_width);
            let dz = z - o.z_m;
            let r = 0.5 * o.diameter_m + 0.75 * pitch;
            dx * dx + dz * dz < r * r
        })
    };
    let mut slots = Vec::with_capacity(n);
    let mut row = 0;
    while slots.len() < n {
        if row >= capacity_rows {
            return Err(fits(
                slots.len() + (capacity_rows.saturating_sub(row)) * cols,
            ));
        }
        let z = (row as f64 + 0.5) * pitch;
        let mut this_row: Vec<(f64, f64)> = (0..cols)
            .map(|c| ((c as f64 + 0.5) * cell_w, z))
            .filter(|&(x, z)| !blocked(x, z))
            .collect();
        let need = n - slots.len();
        if this_row.len() > need {
            // Partial top row: a random subset of its sites (Fisher-Yates prefix).
            for k in 0..need {
                let j = k + rng.below((this_row.len() - k) as u64) as usize;
                this_row.swap(k, j);
            }
            this_row.truncate(need);
        }
        slots.extend(this_row);
        row += 1;
    }
    let stratified = match protocol.size_draw {
        SizeDraw::Independent => None,
        SizeDraw::Stratified => Some(stratified_diameters(&mut rng, model)),
    };
    let mut out = Vec::with_capacity(n);
    for (k, &(cx, cz)) in slots.iter().enumerate() {
        let d = match &stratified {
            Some(ds) => ds[k],
            None => rng.range(model.diameter_min_m, model.diameter_max_m),
        };
        let jx = 0.5 * (cell_w.min(pitch) - d).max(0.0);
        let jz = 0.5 * (pitch - d).max(0.0);
        out.push(DiscInit {
            diameter_m: d,
            x_m: cx + rng.range(-jx, jx),
            z_m: cz + rng.range(-jz, jz),
            vx_m_s: 0.0,
            vz_m_s: 0.0,
        });
    }
    Ok(out)
}

/// N diameters, the k-th uniform in the k-th of N equal strata of `[d_min, d_max)`, in a random
/// order (Fisher-Yates).
fn stratified_diameters(rng: &mut Rng, model: &Model) -> Vec<f64> {
    let n = model.count;
    let (lo, width) = (
        model.diameter_min_m,
        model.diameter_max_m - model.diameter_min_m,
    );
    let mut ds: Vec<f64> = (0..n)
        .map(|k| lo + width * ((k as f64 + rng.uniform()) / n as f64).min(1.0 - f64::EPSILON))
        .collect();
    for k in (1..n).rev() {
        let j = rng.below(k as u64 + 1) as usize;
        ds.swap(k, j);
    }
    ds
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean diameter (`<d>`) of each seed's packing, and the diameter at lattice site 0.
    fn draws(size_draw: SizeDraw, seeds: u64) -> (Vec<f64>, Vec<f64>) {
        let model = Model::paper();
        let d = model.mean_diameter_m;
        let (mut means, mut first) = (Vec::new(), Vec::new());
        for seed in 1..=seeds {
            let protocol = Protocol {
                seed,
                size_draw,
                ..Protocol::paper(&model)
            };
            let discs = place(&model, &protocol).expect("the paper's packing fits");
            assert_eq!(discs.len(), model.count);
            means.push(discs.iter().map(|x| x.diameter_m / d).sum::<f64>() / discs.len() as f64);
            first.push(discs[0].diameter_m / d);
        }
        (means, first)
    }

    fn mean_sd(v: &[f64]) -> (f64, f64) {
        let r = beltsim_stats::Running::of(v);
        (r.mean, r.variance().sqrt())
    }

    /// The kernel refuses skins the list cannot work with: a smallest pair skin of zero, below
    /// zero or above the largest, a largest of zero, a lifetime that is negative or not finite;
    /// the defaults and one skin for every pair pass.
    #[test]
    fn skins_outside_their_ranges_are_refused() {
        let model = Model::paper();
        let d = model.mean_diameter_m;
        let with = |skin: f64, min: f64, life: f64| Protocol {
            skin_m: skin * d,
            skin_min_m: min * d,
            skin_lifetime_steps: life,
            ..Protocol::paper(&model)
        };
        assert!(check_model(&model, &Protocol::paper(&model)).is_ok());
        assert!(check_model(&model, &with(0.4, 0.4, 0.0)).is_ok());
        for p in [
            with(0.8, 0.0, 48.0),
            with(0.8, -0.1, 48.0),
            with(0.8, 0.9, 48.0),
            with(0.0, 0.0, 48.0),
            with(0.8, 0.2, -1.0),
            with(0.8, 0.2, f64::NAN),
            with(0.8, 0.2, f64::INFINITY),
        ] {
            let e = check_model(&model, &p).expect_err("refused");
            assert!(
                matches!(&e, SetupError::Invalid { what, .. } if what == "skin"),
                "{e}"
            );
        }
    }

    #[test]
    fn stratified_draws_put_one_diameter_in_each_stratum_in_a_random_order() {
        let model = Model::paper();
        let (lo, w, n) = (
            model.diameter_min_m,
            model.diameter_max_m - model.diameter_min_m,
            model.count,
        );
        for seed in [1, 2, 99] {
            let protocol = Protocol {
                seed,
                size_draw: SizeDraw::Stratified,
                ..Protocol::paper(&model)
            };
            let discs = place(&model, &protocol).expect("fits");
            let again = place(&model, &protocol).expect("fits");
            assert_eq!(discs, again, "seed {seed}: the same seed, the same packing");
            let mut ds: Vec<f64> = discs.iter().map(|x| x.diameter_m).collect();
            ds.sort_by(f64::total_cmp);
            for (k, d) in ds.iter().enumerate() {
                let (a, b) = (
                    lo + w * k as f64 / n as f64,
                    lo + w * (k + 1) as f64 / n as f64,
                );
                assert!(
                    (a..b).contains(d),
                    "seed {seed}: diameter {k} = {d} not in [{a}, {b})"
                );
            }
            // The realized mean lies within w / (2N) of the law's mean, (d_min + d_max) / 2.
            let mean = ds.iter().sum::<f64>() / n as f64;
            let centre = lo + 0.5 * w;
            assert!(
                (mean - centre).abs() <= 0.5 * w / n as f64,
                "seed {seed}: mean {mean} vs {centre}"
            );
        }
    }

    #[test]
    fn stratified_draws_shrink_the_spread_of_the_mean_diameter_n_fold() {
        // The realized mean of N independent U[0.5, 1.5] draws has sd 1/sqrt(12 N); with one draw
        // per stratum, 1/(N sqrt(12 N)). 400 seeds estimate an sd to about 3.5%: allow 15%.
        let seeds = 400;
        let n = Model::paper().count as f64;
        let sd_independent = 1.0 / (12.0 * n).sqrt();
        let (means_i, first_i) = draws(SizeDraw::Independent, seeds);
        let (means_s, first_s) = draws(SizeDraw::Stratified, seeds);
        let (mi, si) = mean_sd(&means_i);
        let (ms, ss) = mean_sd(&means_s);
        assert!(
            (si / sd_independent - 1.0).abs() < 0.15,
            "independent sd {si}"
        );
        assert!(
            (ss / (sd_independent / n) - 1.0).abs() < 0.15,
            "stratified sd {ss}"
        );
        // Both unbiased for the law's mean 1 <d> (4 standard errors).
        assert!((mi - 1.0).abs() < 4.0 * si / (seeds as f64).sqrt(), "{mi}");
        assert!((ms - 1.0).abs() < 4.0 * ss / (seeds as f64).sqrt(), "{ms}");
        // The stratified diameters are dealt in a random order: the diameter at the first
        // lattice site is uniform on [0.5, 1.5] (mean 1, sd 1/sqrt(12)) across seeds, as with
        // independent draws, not the smallest stratum's.
        for first in [first_i, first_s] {
            let (m, s) = mean_sd(&first);
            assert!(
                (m - 1.0).abs() < 4.0 / (12.0 * seeds as f64).sqrt(),
                "site 0 mean {m}"
            );
            assert!((s * 12f64.sqrt() - 1.0).abs() < 0.15, "site 0 sd {s}");
        }
    }
}
