//! The contact law (eqs. 2-4) against other discs, the belt and the obstacle.
//!
//! All forces are per unit mean mass `<m>` (so in m/s^2 times `<m>`), and velocities enter in
//! scaled form `v dt` (the integrator's `r_1`); the damping constants are divided by `dt` once at
//! setup, so that no per-contact work is spent on unit conversion. Energies are tallied per step
//! in units of `<m> m^2/s^2`.
//!
//! [`evaluate`] has a scalar pair loop and belt loop, compiled at every vector width of the step
//! loop, and explicit AVX2 and AVX-512 versions of both (`avx2`, `avx512`), taken where the step
//! loop runs at that width (the pair loop at the width's [`Vectors::pair_width`]); they give the
//! same bits.

use crate::math::min_image;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

use crate::vectors::Vectors;

/// Entries past one per pair that the scratch of the explicit pair loops needs ([`evaluate`]'s
/// `wide`): each of their vectors stores 4 or 8 indices, whatever it keeps.
pub const WIDE_EXTRA: usize = 8;

/// The widths of [`evaluate`]'s explicit loops: the belt loop's and the pair loop's (see
/// [`Vectors::pair_width`]). Each runs only where the CPU runs its width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Widths {
    /// The belt loop's width.
    pub belt: Vectors,
    /// The pair loop's width.
    pub pairs: Vectors,
}

/// Constants of the force evaluation, fixed at setup.
#[derive(Clone, Copy, Debug)]
pub struct ForceParams {
    /// Spring constant over the mean mass, `Y / <m>` (1/s^2).
    pub stiffness: f64,
    /// Normal dissipation over the time step, `gamma / dt` (1/s^2): it multiplies scaled
    /// velocities `v dt`, so that the force needs no division by `dt`.
    pub damping_normal_over_dt: f64,
    /// Shear friction over the time step, `gamma_s / dt` (1/s^2), the same way.
    pub damping_shear_over_dt: f64,
    /// Periodic width L (m).
    pub width: f64,
    /// Half the periodic width, `L / 2` (m).
    pub half_width: f64,
    /// `1 / <d>` (1/m): overlap ratio against the belt's virtual disc.
    pub inv_d_mean: f64,
    /// The largest `1 / d_i` of the discs (1/m), so that `delta` times it bounds a pair's
    /// overlap ratio from above (the AVX2 pair loop skips the pairs it shows cannot set a new
    /// largest overlap).
    pub max_inv_diameter: f64,
}

/// The belt's state at the time of the force evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct BeltState {
    /// Belt surface height `z_b` (m).
    pub z: f64,
    /// Belt horizontal velocity times dt, `v_x,b dt` (m).
    pub vx_dt: f64,
    /// Belt vertical velocity times dt, `v_z,b dt` (m).
    pub vz_dt: f64,
}

/// The fixed obstacle, as the force loop sees it.
#[derive(Clone, Copy, Debug)]
pub struct ObstacleGeom {
    /// Centre x (m), lab frame.
    pub x: f64,
    /// Centre z (m), lab frame.
    pub z: f64,
    /// Radius `d_o / 2` (m).
    pub radius: f64,
    /// `1 / d_o` (1/m).
    pub inv_diameter: f64,
}

/// Per-step sums the diagnostics and guards need.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tally {
    /// Elastic energy `sum 1/2 Y delta^2` (`<m> m^2/s^2`).
    pub elastic: f64,
    /// Energy dissipated during this step, `sum (gamma v_n^2 + gamma_s v_t^2) m_eff dt`
    /// (`<m> m^2/s^2`).
    pub dissipated: f64,
    /// Work done by the belt during this step, `F_belt . v_belt dt` (`<m> m^2/s^2`).
    pub belt_work: f64,
    /// Largest overlap as a fraction of the smaller diameter of its contact (dimensionless).
    pub max_overlap: f64,
    /// Disc with that overlap (storage slot).
    pub worst: u32,
    /// Number of disc-belt contacts.
    pub belt_contacts: u32,
}

/// Read-only per-disc data of the force loop.
#[derive(Clone, Copy, Debug)]
pub struct DiscView<'a> {
    /// Radii `d_i / 2` (m).
    pub radius: &'a [f64],
    /// `1 / d_i` (1/m).
    pub inv_diameter: &'a [f64],
    /// `m_eff / <m>` against the belt (dimensionless).
    pub meff_belt: &'a [f64],
    /// `m_eff / <m>` against the obstacle (dimensionless).
    pub meff_obstacle: &'a [f64],
}

/// Positions and scaled velocities at which forces are evaluated.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<'a> {
    /// x (m).
    pub x: &'a [f64],
    /// z (m).
    pub z: &'a [f64],
    /// `v_x dt` (m).
    pub vx: &'a [f64],
    /// `v_z dt` (m).
    pub vz: &'a [f64],
}

/// The disc-disc contacts' energies of one evaluation, summed in 8 lanes: the contact counted
/// c-th in list order goes to lane c mod 8, each lane sums in list order, and the lanes are
/// folded in a fixed order at the end ([`Self::add_to`]). The AVX-512 pair loop sums its
/// vectors' lanes so and the scalar loop does the same, so that both give the same bits; and
/// no sum waits on the one before it across more than one contact in 8.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct LaneSums {
    /// Elastic energies (`<m> m^2/s^2`).
    pub(crate) elastic: [f64; 8],
    /// Energies dissipated, normal then shear per contact (`<m> m^2/s^2`).
    pub(crate) dissipated: [f64; 8],
}

impl LaneSums {
    /// `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))`.
    #[inline(always)]
    fn fold(v: &[f64; 8]) -> f64 {
        ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]))
    }

    /// Add the folded sums to `t`.
    #[inline(always)]
    pub(crate) fn add_to(&self, t: &mut Tally) {
        t.elastic += Self::fold(&self.elastic);
        t.dissipated += Self::fold(&self.dissipated);
    }
}

/// Per-disc data of the belt contact: radius (m), z (m), `v_x dt` and `v_z dt` (m), `1 / d`
/// (1/m), `m_eff / <m>` against the belt.
pub(crate) type BeltDiscs<'a> = (
    &'a [f64],
    &'a [f64],
    &'a [f64],
    &'a [f64],
    &'a [f64],
    &'a [f64],
);

/// The number of discs of the explicit belt loops, after their bounds check: panics where a
/// per-disc slice is shorter than the radii.
#[cfg(target_arch = "x86_64")]
fn belt_discs_checked(discs: BeltDiscs<'_>, fx: &[f64], fz: &[f64]) -> usize {
    let (radius, z, vx, vz, inv_diameter, meff_belt) = discs;
    let n = radius.len();
    let lens = [z, vx, vz, inv_diameter, meff_belt, fx, fz].map(<[f64]>::len);
    assert!(
        lens.iter().all(|&len| len >= n),
        "a per-disc slice is shorter than the radii"
    );
    n
}

/// `(pairs, discs)` of the explicit pair loops, after their bounds check: panics where the
/// pair arrays differ in length, their scratch `contacts` is shorter than the list and
/// [`WIDE_EXTRA`], there are more than `i32::MAX` pairs, or a per-disc slice is shorter than
/// the positions.
#[cfg(target_arch = "x86_64")]
fn pairs_checked(
    kin: Kinematics<'_>,
    inv_diameter: &[f64],
    (pair_i, pair_j, pair_sum, pair_meff): (&[u32], &[u32], &[f64], &[f64]),
    contacts: &[u32],
    fx: &[f64],
    fz: &[f64],
) -> (usize, usize) {
    let pairs = pair_i.len();
    let n = kin.x.len();
    assert!(
        pair_j.len() == pairs
            && pair_sum.len() == pairs
            && pair_meff.len() == pairs
            && contacts.len() >= pairs + WIDE_EXTRA
            && pairs <= i32::MAX as usize,
        "the pair arrays and their scratch do not fit"
    );
    let lens = [kin.z, kin.vx, kin.vz, inv_diameter, fx, fz].map(<[f64]>::len);
    assert!(
        lens.iter().all(|&len| len >= n),
        "a per-disc slice is shorter than the positions"
    );
    (pairs, n)
}

/// The belt's force on disc `i`, which overlaps it by `delta > 0` (m), as `(f_x, f_z)` per
/// `<m>`; its energies, its overlap and the contact count go to `t`.
#[inline(always)]
pub(crate) fn belt_contact<const SHEAR: bool>(
    t: &mut Tally,
    p: &ForceParams,
    belt: BeltState,
    (_, _, vx, vz, inv_diameter, meff_belt): BeltDiscs<'_>,
    i: usize,
    delta: f64,
) -> (f64, f64) {
    let meff = meff_belt[i];
    let dvz = vz[i] - belt.vz_dt;
    let fzc = p.stiffness * delta - p.damping_normal_over_dt * meff * dvz;
    t.elastic += 0.5 * p.stiffness * delta * delta;
    t.dissipated += p.damping_normal_over_dt * meff * dvz * dvz;
    t.belt_work += fzc * belt.vz_dt;
    t.belt_contacts += 1;
    let mut fxc = 0.0;
    if SHEAR {
        let dvx = vx[i] - belt.vx_dt;
        fxc = -p.damping_shear_over_dt * meff * dvx;
        t.dissipated += p.damping_shear_over_dt * meff * dvx * dvx;
        t.belt_work += fxc * belt.vx_dt;
    }
    let ratio = delta * inv_diameter[i].max(p.inv_d_mean);
    if ratio > t.max_overlap {
        t.max_overlap = ratio;
        t.worst = i as u32;
    }
    (fxc, fzc)
}

/// The contact test of listed pair `k`: where its discs touch (`!(r2 >= sum^2)`, so that a NaN
/// separation counts as touching and trips the guard), `(i, j, dx, dz, r2)`: the discs, their
/// separation (m, x by minimum image) and its square (m^2).
#[inline(always)]
pub(crate) fn pair_touches(
    p: &ForceParams,
    (x, z): (&[f64], &[f64]),
    (pair_i, pair_j, pair_sum): (&[u32], &[u32], &[f64]),
    k: usize,
) -> Option<(usize, usize, f64, f64, f64)> {
    let (i, j) = (pair_i[k] as usize, pair_j[k] as usize);
    let dx = min_image(x[j] - x[i], p.width, p.half_width);
    let dz = z[j] - z[i];
    let r2 = dx * dx + dz * dz;
    let sum = pair_sum[k];
    if r2 >= sum * sum {
        return None;
    }
    Some((i, j, dx, dz, r2))
}

/// The belt loop over the discs `discs_at`, one by one: sets `fx`, `fz` to the belt's force
/// on each (0 off the belt) and adds the contacts' terms to `t`.
#[inline(always)]
pub(crate) fn belt_scalar<const SHEAR: bool>(
    t: &mut Tally,
    p: &ForceParams,
    belt: BeltState,
    discs: BeltDiscs<'_>,
    discs_at: std::ops::Range<usize>,
    fx: &mut [f64],
    fz: &mut [f64],
) {
    let (radius, z) = (discs.0, discs.1);
    for i in discs_at {
        let delta = radius[i] - (z[i] - belt.z);
        if delta > 0.0 {
            (fx[i], fz[i]) = belt_contact::<SHEAR>(t, p, belt, discs, i, delta);
        } else {
            fx[i] = 0.0;
            fz[i] = 0.0;
        }
    }
}

/// The listed pair `k`: if its discs touch, adds its forces to `fx`, `fz`, its energies to
/// lane `lane` of `sums` and its overlap to `t`, and returns true.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn pair_contact<const SHEAR: bool>(
    t: &mut Tally,
    sums: &mut LaneSums,
    lane: usize,
    p: &ForceParams,
    Kinematics { x, z, vx, vz }: Kinematics<'_>,
    inv_diameter: &[f64],
    (pair_i, pair_j, pair_sum, pair_meff): (&[u32], &[u32], &[f64], &[f64]),
    k: usize,
    fx: &mut [f64],
    fz: &mut [f64],
) -> bool {
    let Some((i, j, dx, dz, r2)) = pair_touches(p, (x, z), (pair_i, pair_j, pair_sum), k) else {
        return false;
    };
    let sum = pair_sum[k];
    let r = r2.sqrt();
    let inv_r = 1.0 / r;
    let (nx, nz) = (dx * inv_r, dz * inv_r);
    let delta = sum - r;
    let meff = pair_meff[k];
    let (dvx, dvz) = (vx[i] - vx[j], vz[i] - vz[j]);
    let vn = dvx * nx + dvz * nz;
    // Force on i along n (n points from i to j): spring pushes i away, dashpot opposes vn.
    let fn_ = -p.stiffness * delta - p.damping_normal_over_dt * meff * vn;
    let mut fxi = fn_ * nx;
    let mut fzi = fn_ * nz;
    sums.elastic[lane] += 0.5 * p.stiffness * delta * delta;
    sums.dissipated[lane] += p.damping_normal_over_dt * meff * vn * vn;
    if SHEAR {
        // t = (-n_z, n_x)
        let vt = -dvx * nz + dvz * nx;
        let ft = -p.damping_shear_over_dt * meff * vt;
        fxi -= ft * nz;
        fzi += ft * nx;
        sums.dissipated[lane] += p.damping_shear_over_dt * meff * vt * vt;
    }
    fx[i] += fxi;
    fz[i] += fzi;
    fx[j] -= fxi;
    fz[j] -= fzi;
    let ratio = delta * inv_diameter[i].max(inv_diameter[j]);
    if ratio > t.max_overlap {
        t.max_overlap = ratio;
        t.worst = i as u32;
    }
    true
}

/// Evaluate all forces into `fx`, `fz` (overwritten).
///
/// `SHEAR = false` leaves out every tangential term (a scene with `gamma_s = 0`),
/// `OBSTACLE = false` the obstacle loop; the variants are chosen once at setup.
///
/// `wide`, widths and scratch of at least `pair_i.len() + WIDE_EXTRA` entries, selects the
/// belt loop and the pair loop in explicit vectors of their widths (AVX2 or AVX-512F; the same
/// bits as the scalar loops); they are taken only on x86-64, and each only where the CPU runs
/// its width (otherwise, and for [`Vectors::Baseline`], the scalar loop runs).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn evaluate<const SHEAR: bool, const OBSTACLE: bool>(
    p: &ForceParams,
    belt: BeltState,
    obstacle: Option<ObstacleGeom>,
    discs: DiscView<'_>,
    kin: Kinematics<'_>,
    pair_i: &[u32],
    pair_j: &[u32],
    pair_sum: &[f64],
    pair_meff: &[f64],
    near_obstacle: &[u32],
    wide: Option<(Widths, &mut [u32])>,
    fx: &mut [f64],
    fz: &mut [f64],
) -> Tally {
    let n = kin.x.len();
    let mut t = Tally::default();
    let (x, z, vx, vz) = (&kin.x[..n], &kin.z[..n], &kin.vx[..n], &kin.vz[..n]);
    let (radius, inv_diameter) = (&discs.radius[..n], &discs.inv_diameter[..n]);
    let meff_belt = &discs.meff_belt[..n];
    let (fx, fz) = (&mut fx[..n], &mut fz[..n]);

    // The explicit loops' widths (the pair loop's with its scratch), each where the CPU runs
    // it (`Vectors::runs`, the CPU's features read once).
    #[cfg(target_arch = "x86_64")]
    let (belt_wide, wide) = match wide {
        Some((w, c)) if c.len() >= pair_i.len() + WIDE_EXTRA => {
            let top = Vectors::detect();
            (
                Some(w.belt).filter(|&v| v <= top),
                Some((w.pairs, c)).filter(|&(v, _)| v <= top),
            )
        }
        _ => (None, None),
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = wide;

    // Belt: virtual disc of diameter <d> under each disc; the normal is always +z, so a centre
    // that dips below the surface is still pushed up. This loop also initialises the forces.
    let belt_discs = (radius, z, vx, vz, inv_diameter, meff_belt);
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    let belt_in_vectors = match belt_wide {
        // SAFETY: the CPU runs AVX-512F and POPCNT (at most `Vectors::detect`, above).
        Some(Vectors::Avx512) => unsafe {
            avx512::belt::<SHEAR>(&mut t, p, belt, belt_discs, fx, fz);
            true
        },
        // SAFETY: the CPU runs AVX2 (at most `Vectors::detect`, above).
        Some(Vectors::Avx2) => unsafe {
            avx2::belt::<SHEAR>(&mut t, p, belt, belt_discs, fx, fz);
            true
        },
        _ => false,
    };
    #[cfg(not(target_arch = "x86_64"))]
    let belt_in_vectors = false;
    if !belt_in_vectors {
        belt_scalar::<SHEAR>(&mut t, p, belt, belt_discs, 0..n, fx, fz);
    }

    let pairs = pair_i.len();
    let (pair_j, pair_sum, pair_meff) = (&pair_j[..pairs], &pair_sum[..pairs], &pair_meff[..pairs]);
    let kin = Kinematics { x, z, vx, vz };
    let pair_arrays = (pair_i, pair_j, pair_sum, pair_meff);
    // The pairs left to the scalar loop: none where an explicit loop took them.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    let scalar_pairs = match wide {
        // SAFETY: the CPU runs AVX-512F and POPCNT (at most `Vectors::detect`, above).
        Some((Vectors::Avx512, contacts)) => unsafe {
            avx512::pairs::<SHEAR>(&mut t, p, kin, inv_diameter, pair_arrays, contacts, fx, fz);
            0
        },
        // SAFETY: the CPU runs AVX2 (at most `Vectors::detect`, above).
        Some((Vectors::Avx2, contacts)) => unsafe {
            avx2::pairs::<SHEAR>(&mut t, p, kin, inv_diameter, pair_arrays, contacts, fx, fz);
            0
        },
        _ => pairs,
    };
    #[cfg(not(target_arch = "x86_64"))]
    let scalar_pairs = pairs;
    let mut sums = LaneSums::default();
    let mut contact = 0usize;
    for k in 0..scalar_pairs {
        if pair_contact::<SHEAR>(
            &mut t,
            &mut sums,
            contact % 8,
            p,
            kin,
            inv_diameter,
            pair_arrays,
            k,
            fx,
            fz,
        ) {
            contact += 1;
        }
    }
    if scalar_pairs > 0 {
        sums.add_to(&mut t);
    }

    if OBSTACLE {
        if let Some(o) = obstacle {
            let meff_obstacle = &discs.meff_obstacle[..n];
            for &i in near_obstacle {
                let i = i as usize;
                let dx = min_image(o.x - x[i], p.width, p.half_width);
                let dz = o.z - z[i];
                let r2 = dx * dx + dz * dz;
                let sum = radius[i] + o.radius;
                if r2 >= sum * sum {
                    continue;
                }
                let r = r2.sqrt();
                let inv_r = 1.0 / r;
                let (nx, nz) = (dx * inv_r, dz * inv_r);
                let delta = sum - r;
                let meff = meff_obstacle[i];
                let vn = vx[i] * nx + vz[i] * nz;
                let fn_ = -p.stiffness * delta - p.damping_normal_over_dt * meff * vn;
                let mut fxi = fn_ * nx;
                let mut fzi = fn_ * nz;
                t.elastic += 0.5 * p.stiffness * delta * delta;
                t.dissipated += p.damping_normal_over_dt * meff * vn * vn;
                if SHEAR {
                    let vt = -vx[i] * nz + vz[i] * nx;
                    let ft = -p.damping_shear_over_dt * meff * vt;
                    fxi -= ft * nz;
                    fzi += ft * nx;
                    t.dissipated += p.damping_shear_over_dt * meff * vt * vt;
                }
                fx[i] += fxi;
                fz[i] += fzi;
                // Against the disc's own diameter: the obstacle is rigid and fixed, and a tiny one
                // (0.1 <d>) carrying the bed's weight is no sign of a numerical failure.
                let ratio = delta * inv_diameter[i];
                if ratio > t.max_overlap {
                    t.max_overlap = ratio;
                    t.worst = i as u32;
                }
            }
        }
    }
    t
}
