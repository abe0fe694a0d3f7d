//! Integrators in scaled-derivative (Nordsieck) form.
//!
//! For each coordinate the state holds `r_k = dt^k / k! * d^k r / dt^k`, k = 0..5 (Gear 6-value),
//! 0..4 (Gear 5-value) or 0..2 (velocity Verlet). Every scheme is split into a `predict` pass,
//! a force evaluation at the predicted positions and velocities (`v = r_1 / dt`), and a
//! `correct` pass fed with the new `r_2` target `a dt^2 / 2`. The per-element functions below
//! are the single source of truth: the array loops of the kernel and the linear stability
//! analysis of [`crate::stability`] both call them. The one loop written out in explicit
//! vectors (Gear 6 at AVX2 and AVX-512, `integrator/wide.rs`) does their operations in their
//! order, and the test of every vector width compares its bits with theirs.

use crate::column::Column;
use crate::model::Scheme;
use crate::vectors::Vectors;

#[cfg(target_arch = "x86_64")]
pub(crate) mod wide;

/// Gear 6-value corrector coefficients for second-order equations with velocity-dependent
/// forces (Allen & Tildesley, table E.1).
pub const GEAR6: [f64; 6] = [
    3.0 / 16.0,
    251.0 / 360.0,
    1.0,
    11.0 / 18.0,
    1.0 / 6.0,
    1.0 / 60.0,
];

/// Gear 5-value corrector coefficients, velocity-dependent forces.
pub const GEAR5: [f64; 5] = [19.0 / 90.0, 3.0 / 4.0, 1.0, 1.0 / 2.0, 1.0 / 12.0];

/// Number of scaled derivatives a scheme keeps.
pub fn values(scheme: Scheme) -> usize {
    match scheme {
        Scheme::Gear6 => 6,
        Scheme::Gear5 => 5,
        Scheme::Verlet => 3,
    }
}

/// Predictor of one coordinate (Pascal-triangle Taylor step, or the Verlet half kick + drift).
#[inline(always)]
pub fn predict_one(scheme: Scheme, r: &mut [f64; 6]) {
    match scheme {
        Scheme::Gear6 => {
            r[0] += r[1] + r[2] + r[3] + r[4] + r[5];
            r[1] += 2.0 * r[2] + 3.0 * r[3] + 4.0 * r[4] + 5.0 * r[5];
            r[2] += 3.0 * r[3] + 6.0 * r[4] + 10.0 * r[5];
            r[3] += 4.0 * r[4] + 10.0 * r[5];
            r[4] += 5.0 * r[5];
        }
        Scheme::Gear5 => {
            r[0] += r[1] + r[2] + r[3] + r[4];
            r[1] += 2.0 * r[2] + 3.0 * r[3] + 4.0 * r[4];
            r[2] += 3.0 * r[3] + 6.0 * r[4];
            r[3] += 4.0 * r[4];
        }
        Scheme::Verlet => {
            r[1] += r[2];
            r[0] += r[1];
        }
    }
}

/// Corrector of one coordinate, given the new target `r2 = a dt^2 / 2`.
#[inline(always)]
pub fn correct_one(scheme: Scheme, r: &mut [f64; 6], target_r2: f64) {
    match scheme {
        Scheme::Gear6 => {
            let d = target_r2 - r[2];
            r[0] += GEAR6[0] * d;
            r[1] += GEAR6[1] * d;
            r[2] = target_r2;
            r[3] += GEAR6[3] * d;
            r[4] += GEAR6[4] * d;
            r[5] += GEAR6[5] * d;
        }
        Scheme::Gear5 => {
            let d = target_r2 - r[2];
            r[0] += GEAR5[0] * d;
            r[1] += GEAR5[1] * d;
            r[2] = target_r2;
            r[3] += GEAR5[3] * d;
            r[4] += GEAR5[4] * d;
        }
        Scheme::Verlet => {
            r[2] = target_r2;
            r[1] += target_r2;
        }
    }
}

/// Scaled derivatives of all discs along one axis, structure of arrays.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    /// `r[k][i]`: k-th scaled derivative of disc i.
    pub r: [Column; 6],
}

impl Axis {
    /// `n` discs at rest at the origin.
    pub fn zeros(n: usize) -> Self {
        Self {
            r: std::array::from_fn(|_| Column::zeros(n)),
        }
    }

    /// The six arrays' elements `range`.
    #[inline(always)]
    fn rows(&mut self, range: std::ops::Range<usize>) -> [&mut [f64]; 6] {
        let [r0, r1, r2, r3, r4, r5] = &mut self.r;
        [
            &mut r0[range.clone()],
            &mut r1[range.clone()],
            &mut r2[range.clone()],
            &mut r3[range.clone()],
            &mut r4[range.clone()],
            &mut r5[range],
        ]
    }

    /// Scaled derivatives of disc `i`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> [f64; 6] {
        std::array::from_fn(|k| self.r[k][i])
    }

    /// Overwrite the scaled derivatives of disc `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: [f64; 6]) {
        for (k, val) in v.into_iter().enumerate() {
            self.r[k][i] = val;
        }
    }
}

/// Write back the values a scheme keeps (a Verlet step leaves r_3..r_5 untouched).
#[inline(always)]
fn store<S: SchemeKind>(r: [&mut [f64]; 6], i: usize, v: [f64; 6]) {
    let [r0, r1, r2, r3, r4, r5] = r;
    r0[i] = v[0];
    r1[i] = v[1];
    r2[i] = v[2];
    if S::VALUES > 3 {
        r3[i] = v[3];
        r4[i] = v[4];
    }
    if S::VALUES > 5 {
        r5[i] = v[5];
    }
}

/// The predictor over all discs of one axis, one loop per scheme so that it vectorises.
pub fn predict_axis<S: SchemeKind>(a: &mut Axis) {
    let [r0, r1, r2, r3, r4, r5] = &mut a.r;
    let n = r0.len();
    let (r0, r1, r2) = (&mut r0[..n], &mut r1[..n], &mut r2[..n]);
    let (r3, r4, r5) = (&mut r3[..n], &mut r4[..n], &mut r5[..n]);
    for i in 0..n {
        let mut v = [r0[i], r1[i], r2[i], r3[i], r4[i], r5[i]];
        predict_one(S::SCHEME, &mut v);
        store::<S>([r0, r1, r2, r3, r4, r5], i, v);
    }
}

/// The corrector's inputs: the new `r_2` target of disc i is its force (per `<m>`) times
/// `half_dt2_over_mass[i] = dt^2 / (2 m_i)` (s^2, with `m_i` in `<m>`), plus `bias_z` along z
/// (gravity's `-g dt^2 / 2`, m).
#[derive(Clone, Copy)]
struct Correction<'a> {
    fx: &'a [f64],
    fz: &'a [f64],
    half_dt2_over_mass: &'a [f64],
    bias_z: f64,
}

/// The predictor's neighbour-list check: whether a predicted centre moved farther than
/// its own `sqrt(drift_sq[i])` (m) from its reference `(x_ref, z_ref)` (m).
#[derive(Clone, Copy)]
struct Drift<'a> {
    x_ref: &'a [f64],
    z_ref: &'a [f64],
    drift_sq: &'a [f64],
}

impl<'a> Drift<'a> {
    /// The check against references for all `n` discs, or `None` where the references do not
    /// cover them (before the first list build): every disc then counts as moved.
    fn fitting(x_ref: &'a [f64], z_ref: &'a [f64], drift_sq: &'a [f64], n: usize) -> Option<Self> {
        (x_ref.len() == n && z_ref.len() == n && drift_sq.len() == n).then_some(Self {
            x_ref,
            z_ref,
            drift_sq,
        })
    }
}

/// Discs per block of the corrector-predictor pass: its x loop keeps each disc's `dx^2` for the
/// z loop in a buffer of this many values (2 kB, a [`DriftScratch`]), which stays in the L1
/// cache.
pub const BLOCK: usize = 256;

/// The buffer of one block's `dx^2` (m^2) in [`predict_both`] and [`correct_predict_both`]: the
/// caller's, so that a loop of many steps sets it up once (every value is written before it
/// is read; its contents on entry do not matter).
pub type DriftScratch = [f64; BLOCK];

/// One axis of one block of [`pass`] (or of the part of it that [`explicit_axis`] left): per
/// disc, the corrector if `correct` is given (the new `r_2` target is the force times
/// `dt^2 / (2 m)`, plus the bias where there is one), then the predictor if `reference` is
/// given, whose new `r_0` minus the disc's reference goes to `drift` with the disc's place in
/// the slices.
#[inline(always)]
fn pass_axis<S: SchemeKind>(
    r: [&mut [f64]; 6],
    correct: Option<(&[f64], &[f64], Option<f64>)>,
    reference: Option<&[f64]>,
    mut drift: impl FnMut(usize, f64),
) {
    let [r0, r1, r2, r3, r4, r5] = r;
    let n = r0.len();
    let (r0, r1, r2) = (&mut r0[..n], &mut r1[..n], &mut r2[..n]);
    let (r3, r4, r5) = (&mut r3[..n], &mut r4[..n], &mut r5[..n]);
    let correct = correct.map(|(f, h, bias)| (&f[..n], &h[..n], bias));
    let reference = reference.map(|x| &x[..n]);
    for i in 0..n {
        let mut v = [r0[i], r1[i], r2[i], r3[i], r4[i], r5[i]];
        if let Some((f, half_dt2_over_mass, bias)) = correct {
            let target = f[i] * half_dt2_over_mass[i];
            let target = match bias {
                Some(b) => target + b,
                None => target,
            };
            correct_one(S::SCHEME, &mut v, target);
        }
        if reference.is_some() {
            predict_one(S::SCHEME, &mut v);
        }
        store::<S>([r0, r1, r2, r3, r4, r5], i, v);
        if let Some(r) = reference {
            drift(i, v[0] - r[i]);
        }
    }
}

/// The corrector and the predictor of one axis of one block in explicit vectors, where there
/// is a loop for the width and the scheme (AVX2 or AVX-512, Gear 6: `integrator/wide.rs`) and
/// the CPU runs it: its whole vectors of discs, the same operations as [`pass_axis`]'s, the
/// moves kept in or tested with `dx2` as [`block_axis`] does. Returns the number of discs done
/// (0 where there is no such loop) and, where `TEST`, whether one of them moved past its bound
/// (or is not finite).
#[inline(always)]
fn explicit_axis<S: SchemeKind, const TEST: bool>(
    vectors: Vectors,
    block: AxisBlock<'_>,
) -> (usize, bool) {
    #[cfg(target_arch = "x86_64")]
    if S::VALUES == 6 && vectors.runs() {
        // SAFETY (both): the CPU runs the width (`Vectors::runs`).
        #[allow(unsafe_code)]
        match vectors {
            Vectors::Avx2 => return unsafe { wide::correct_predict_avx2::<TEST>(block) },
            Vectors::Avx512 => return unsafe { wide::correct_predict_avx512::<TEST>(block) },
            Vectors::Baseline => {}
        }
    }
    let _ = (vectors, block);
    (0, false)
}

/// One axis of one block as [`explicit_axis`] hands it to an explicit loop (every slice at
/// least the block's length).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct AxisBlock<'a> {
    /// The scaled derivatives `r_0 .. r_5` (m).
    r: [&'a mut [f64]; 6],
    /// The corrector's force per `<m>`, `dt^2 / (2 m)` (s^2) and the target's bias (m).
    correct: (&'a [f64], &'a [f64], Option<f64>),
    /// The positions at the list's build (m).
    reference: &'a [f64],
    /// The squared moves (m^2): kept along x, added to along z.
    dx2: &'a mut [f64],
    /// The discs' bounds on the squared move (m^2), read along z.
    bound: &'a [f64],
}

/// One pass over both axes: per disc, the corrector if `correct` is given, then the predictor
/// with its drift check if `predict` is given. Every caller passes them as constants, so each
/// inlined copy keeps only its own steps. Returns whether some disc moved past the drift (or
/// is not finite).
///
/// The discs go in blocks of [`BLOCK`], each block x first, then z, whose drift check adds
/// `dz^2` to the block's `dx^2`: one loop over both axes holds a disc's twelve values and the
/// constants of both axes at once, more than the vector registers, and waits on the long
/// chains of additions of both; one axis at a time, more discs are in flight. Every disc gets
/// the same operations in the same order, so the same bits. Each axis of a block is
/// [`block_axis`]'s, which gives the explicit loop of the width `vectors` what it can take.
#[inline(always)]
fn pass<S: SchemeKind>(
    xs: &mut Axis,
    zs: &mut Axis,
    correct: Option<Correction<'_>>,
    predict: Option<Drift<'_>>,
    dx2: &mut DriftScratch,
    vectors: Vectors,
) -> bool {
    let n = xs.r[0].len();
    let mut moved = false;
    let mut start = 0;
    while start < n {
        let end = (start + BLOCK).min(n);
        let block = start..end;
        let buffer = &mut dx2[..block.len()];
        block_axis::<S, false>(
            vectors,
            xs.rows(block.clone()),
            correct.map(|c| {
                (
                    &c.fx[block.clone()],
                    &c.half_dt2_over_mass[block.clone()],
                    None,
                )
            }),
            predict.map(|d| &d.x_ref[block.clone()]),
            buffer,
            &[],
        );
        moved |= block_axis::<S, true>(
            vectors,
            zs.rows(block.clone()),
            correct.map(|c| {
                (
                    &c.fz[block.clone()],
                    &c.half_dt2_over_mass[block.clone()],
                    Some(c.bias_z),
                )
            }),
            predict.map(|d| &d.z_ref[block.clone()]),
            buffer,
            predict.map_or(&[], |d| &d.drift_sq[block.clone()]),
        );
        start = end;
    }
    moved
}

/// One axis of one block of [`pass`] (every slice the block's): where both steps run, the
/// block's whole vectors by [`explicit_axis`] (if the width and the scheme have a loop), the
/// rest by [`pass_axis`]. Each disc's predicted move `d` from its reference goes to the block's
/// buffer of `dx^2`: along x (`TEST` false) `d^2` is kept there, along z (`TEST` true) it is
/// added to it and the sum tested against the disc's `bound` (m^2). Returns whether a disc moved
/// past it (or is not finite).
#[inline(always)]
fn block_axis<S: SchemeKind, const TEST: bool>(
    vectors: Vectors,
    r: [&mut [f64]; 6],
    correct: Option<(&[f64], &[f64], Option<f64>)>,
    reference: Option<&[f64]>,
    dx2: &mut [f64],
    bound: &[f64],
) -> bool {
    // The rows named, not mapped: `array::map` was called, not inlined, in the step loop.
    let [r0, r1, r2, r3, r4, r5] = r;
    let (mut done, mut moved) = (0, false);
    if let (Some(c), Some(reference)) = (correct, reference) {
        let rows = [&mut *r0, &mut *r1, &mut *r2, &mut *r3, &mut *r4, &mut *r5];
        let block = AxisBlock {
            r: rows,
            correct: c,
            reference,
            dx2: &mut *dx2,
            bound,
        };
        (done, moved) = explicit_axis::<S, TEST>(vectors, block);
    }
    pass_axis::<S>(
        [
            &mut r0[done..],
            &mut r1[done..],
            &mut r2[done..],
            &mut r3[done..],
            &mut r4[done..],
            &mut r5[done..],
        ],
        correct.map(|(f, h, bias)| (&f[done..], &h[done..], bias)),
        reference.map(|x| &x[done..]),
        |i, d| {
            if TEST {
                // `!(a <= b)` is also true for NaN: a non-finite disc forces a build, which
                // checks.
                moved |= !(dx2[done + i] + d * d <= bound[done + i]);
            } else {
                dx2[done + i] = d * d;
            }
        },
    );
    moved
}

/// Predictor over both axes in one pass, fused with the neighbour-list check: returns whether
/// some disc's predicted centre moved farther than its own `sqrt(drift_sq[i])` (`drift_sq` in
/// m^2) from its reference `(x_ref, z_ref)` (m), or is not finite, so that the positions are read
/// once per step.
#[inline(always)]
pub fn predict_both<S: SchemeKind>(
    xs: &mut Axis,
    zs: &mut Axis,
    x_ref: &[f64],
    z_ref: &[f64],
    drift_sq: &[f64],
    dx2: &mut DriftScratch,
) -> bool {
    let Some(drift) = Drift::fitting(x_ref, z_ref, drift_sq, xs.r[0].len()) else {
        predict_axis::<S>(xs);
        predict_axis::<S>(zs);
        return true;
    };
    pass::<S>(xs, zs, None, Some(drift), dx2, Vectors::Baseline)
}

/// Corrector over both axes in one pass: the new `r_2` target of disc i is its force (per `<m>`)
/// times `half_dt2_over_mass[i] = dt^2 / (2 m_i)` (s^2, with `m_i` in `<m>`), plus `bias_z` along z
/// (gravity's `-g dt^2 / 2`, m).
#[inline(always)]
pub fn correct_both<S: SchemeKind>(
    xs: &mut Axis,
    zs: &mut Axis,
    fx: &[f64],
    fz: &[f64],
    half_dt2_over_mass: &[f64],
    bias_z: f64,
) {
    let correction = Correction {
        fx,
        fz,
        half_dt2_over_mass,
        bias_z,
    };
    // Without the predictor no drift is kept: the buffer is not touched.
    pass::<S>(
        xs,
        zs,
        Some(correction),
        None,
        &mut [0.0; BLOCK],
        Vectors::Baseline,
    );
}

/// The corrector of one step and the predictor of the next over both axes in one pass (the
/// arrays are read and written once per step instead of twice, which is what a system larger
/// than the cache pays for): per disc exactly [`correct_both`] then [`predict_both`], so the
/// same bits. Returns whether some disc's predicted centre moved farther than
/// its own `sqrt(drift_sq[i])` from its reference, as [`predict_both`] does. `vectors` is the width
/// the caller runs at: at AVX2 and AVX-512 with Gear 6 the pass is the explicit one of
/// `integrator/wide.rs` (the same bits again).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn correct_predict_both<S: SchemeKind>(
    xs: &mut Axis,
    zs: &mut Axis,
    fx: &[f64],
    fz: &[f64],
    half_dt2_over_mass: &[f64],
    bias_z: f64,
    x_ref: &[f64],
    z_ref: &[f64],
    drift_sq: &[f64],
    dx2: &mut DriftScratch,
    vectors: Vectors,
) -> bool {
    let Some(drift) = Drift::fitting(x_ref, z_ref, drift_sq, xs.r[0].len()) else {
        correct_both::<S>(xs, zs, fx, fz, half_dt2_over_mass, bias_z);
        return predict_both::<S>(xs, zs, x_ref, z_ref, drift_sq, dx2);
    };
    let correction = Correction {
        fx,
        fz,
        half_dt2_over_mass,
        bias_z,
    };
    pass::<S>(xs, zs, Some(correction), Some(drift), dx2, vectors)
}

/// Compile-time choice of scheme, so that each kernel variant is a separate monomorphised loop.
pub trait SchemeKind {
    /// The scheme.
    const SCHEME: Scheme;
    /// Scaled derivatives it keeps.
    const VALUES: usize;
}

/// [`Scheme::Gear6`] at compile time.
#[derive(Debug)]
pub struct G6;
/// [`Scheme::Gear5`] at compile time.
#[derive(Debug)]
pub struct G5;
/// [`Scheme::Verlet`] at compile time.
#[derive(Debug)]
pub struct Vv;

impl SchemeKind for G6 {
    const SCHEME: Scheme = Scheme::Gear6;
    const VALUES: usize = 6;
}
impl SchemeKind for G5 {
    const SCHEME: Scheme = Scheme::Gear5;
    const VALUES: usize = 5;
}
impl SchemeKind for Vv {
    const SCHEME: Scheme = Scheme::Verlet;
    const VALUES: usize = 3;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gear predictors are exact Taylor steps: a quintic is advanced without error.
    #[test]
    fn predictor_exact_for_polynomials() {
        // r(t) = sum c_k t^k, dt = 1: scaled derivatives at t are Taylor coefficients.
        let c = [0.3, -1.2, 0.7, 0.25, -0.05, 0.01];
        let at = |t: f64| -> [f64; 6] {
            std::array::from_fn(|k| {
                (k..6)
                    .map(|j| {
                        let binom =
                            (0..k).fold(1.0, |acc, q| acc * (j - q) as f64 / (q + 1) as f64);
                        c[j] * binom * t.powi((j - k) as i32)
                    })
                    .sum()
            })
        };
        let mut r = at(0.0);
        predict_one(Scheme::Gear6, &mut r);
        let want = at(1.0);
        for k in 0..6 {
            assert!(
                (r[k] - want[k]).abs() < 1e-12,
                "k={k}: {} vs {}",
                r[k],
                want[k]
            );
        }
    }
}
