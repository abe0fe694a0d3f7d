//! Setting a run up: the checks of a model and protocol that the kernel itself relies on, and
//! the random, non-overlapping initial placement of the discs.

use crate::error::SetupError;
use crate::math::{min_image, Real};
use crate::model::{Model, Protocol, LATTICE_PITCH};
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
/// of the top row, avoiding the obstacle; diameters uniform in `[d_min, d_max)`, discs at rest.
/// The protocol's seed decides everything.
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
    let mut out = Vec::with_capacity(n);
    for &(cx, cz) in &slots {
        let d = rng.range(model.diameter_min_m, model.diameter_max_m);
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
