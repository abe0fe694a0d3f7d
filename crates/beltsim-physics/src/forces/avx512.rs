//! The pair loop and the belt loop of [`super::evaluate`] in explicit AVX-512F vectors.
//!
//! The pair loop makes two passes over the list. The first tests eight listed pairs at a time
//! for contact and compresses the indices of the touching ones into a scratch list, without a
//! branch: about one listed pair in six touches, and the scalar loop's branch on it is close to
//! random. The second evaluates the touching pairs eight at a time: every term of the contact
//! law per lane; then the forces on both discs and the largest overlap are added in list order,
//! one pair after the other, as the scalar loop adds them, and the energies go to the lanes of
//! [`LaneSums`], as the scalar loop's do. The belt loop tests eight discs at a time and
//! evaluates the few on the belt with the scalar code.
//!
//! Every lane does the scalar loop's operations in its order: separate multiplies and adds (no
//! fused multiply-add), IEEE square root and division, the same comparisons. So this loop gives
//! the scalar loop's bits, which the test of every vector width checks.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::WIDE_EXTRA;
use super::{belt_contact, BeltDiscs, BeltState, ForceParams, Kinematics, LaneSums, Tally};
use crate::simd::{lanes, min_image, LANES};

const _: () = assert!(
    WIDE_EXTRA >= LANES,
    "the scratch must hold a whole vector's store"
);

/// `v[idx]` in the lanes of `mask`, 0 in the others.
///
/// # Safety
/// Every index in a lane of `mask` is in bounds of `v`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn gather(v: &[f64], idx: __m256i, mask: __mmask8) -> __m512d {
    // SAFETY: the caller's bounds.
    unsafe { _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), mask, idx, v.as_ptr().cast()) }
}

/// `v[idx]` (`u32`) in the lanes of `mask`, 0 in the others.
///
/// # Safety
/// Every index in a lane of `mask` is in bounds of `v`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn gather_u32(v: &[u32], idx: __m256i, mask: __mmask8) -> __m256i {
    // SAFETY: the caller's bounds; the upper eight lanes are masked off.
    unsafe {
        _mm512_castsi512_si256(_mm512_mask_i32gather_epi32::<4>(
            _mm512_setzero_si512(),
            __mmask16::from(mask),
            _mm512_castsi256_si512(idx),
            v.as_ptr().cast(),
        ))
    }
}

/// The `u32` at `src[at..at + count]` (`count` at most 8) in the lanes of `lanes(count)`, 0 in
/// the others.
///
/// # Safety
/// `at + count <= src.len()`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load_u32(src: &[u32], at: usize, count: usize) -> __m256i {
    let mask = __mmask16::from(lanes(count));
    // SAFETY: the lanes read are `at..at + count`, the caller's bounds.
    _mm512_castsi512_si256(unsafe { _mm512_maskz_loadu_epi32(mask, src.as_ptr().add(at).cast()) })
}

/// Separation `(dx, dz)` (m, x by minimum image) of the pairs `(i, j)` in the lanes of `mask`,
/// and `dx^2 + dz^2` (m^2).
///
/// # Safety
/// Every index in a lane of `mask` is in bounds of `x` and `z`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn separation(
    p: &ForceParams,
    (x, z): (&[f64], &[f64]),
    i: __m256i,
    j: __m256i,
    mask: __mmask8,
) -> (__m512d, __m512d, __m512d) {
    // SAFETY: the caller's bounds.
    let (xi, xj, zi, zj) = unsafe {
        (
            gather(x, i, mask),
            gather(x, j, mask),
            gather(z, i, mask),
            gather(z, j, mask),
        )
    };
    let dx = min_image(
        _mm512_sub_pd(xj, xi),
        _mm512_set1_pd(p.width),
        _mm512_set1_pd(p.half_width),
        _mm512_set1_pd(-p.half_width),
    );
    let dz = _mm512_sub_pd(zj, zi);
    let r2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dz, dz));
    (dx, dz, r2)
}

/// The belt loop: sets `fx`, `fz` to the belt's force on each disc (0 off the belt) and adds
/// the contacts' terms to `t`, as the scalar loop of [`super::evaluate`] does, to the bit. The
/// overlap test runs eight discs at a time; the few discs on the belt are then evaluated one
/// by one, in order, by the scalar code itself.
///
/// Panics where a per-disc slice is shorter than the radii.
#[inline]
#[target_feature(enable = "avx512f,popcnt")]
pub(super) fn belt<const SHEAR: bool>(
    t: &mut Tally,
    p: &ForceParams,
    belt: BeltState,
    discs: BeltDiscs<'_>,
    fx: &mut [f64],
    fz: &mut [f64],
) {
    let n = super::belt_discs_checked(discs, fx, fz);
    let (radius, z) = (discs.0, discs.1);
    let (surface, zero) = (_mm512_set1_pd(belt.z), _mm512_setzero_pd());
    let mut k = 0;
    while k < n {
        let count = (n - k).min(LANES);
        let mask = lanes(count);
        // SAFETY: lanes `0..count` read and write `k..k + count`, in bounds of every slice.
        let mut touching = unsafe {
            let r = _mm512_maskz_loadu_pd(mask, radius.as_ptr().add(k));
            let zk = _mm512_maskz_loadu_pd(mask, z.as_ptr().add(k));
            _mm512_mask_storeu_pd(fx.as_mut_ptr().add(k), mask, zero);
            _mm512_mask_storeu_pd(fz.as_mut_ptr().add(k), mask, zero);
            // `delta > 0`, false for NaN as in the scalar test.
            let delta = _mm512_sub_pd(r, _mm512_sub_pd(zk, surface));
            _mm512_mask_cmp_pd_mask::<_CMP_GT_OQ>(mask, delta, zero)
        };
        while touching != 0 {
            let i = k + touching.trailing_zeros() as usize;
            let delta = radius[i] - (z[i] - belt.z);
            (fx[i], fz[i]) = belt_contact::<SHEAR>(t, p, belt, discs, i, delta);
            touching &= touching - 1;
        }
        k += LANES;
    }
}

/// The pair loop: adds every touching pair's forces to `fx`, `fz` and its terms to `t`, as the
/// scalar loop of [`super::evaluate`] does, to the bit. `contacts` is scratch of at least
/// `pair_i.len() + WIDE_EXTRA` entries.
///
/// Panics, as the scalar loop's indexing does, where a listed disc is out of range, and where
/// the slices' lengths do not fit (`contacts` shorter than the list, a per-disc slice shorter
/// than `kin.x`, the pair arrays of different lengths).
#[allow(clippy::too_many_arguments)]
#[inline]
#[target_feature(enable = "avx512f,popcnt")]
pub(super) fn pairs<const SHEAR: bool>(
    t: &mut Tally,
    p: &ForceParams,
    kin: Kinematics<'_>,
    inv_diameter: &[f64],
    (pair_i, pair_j, pair_sum, pair_meff): (&[u32], &[u32], &[f64], &[f64]),
    contacts: &mut [u32],
    fx: &mut [f64],
    fz: &mut [f64],
) {
    let pair_arrays = (pair_i, pair_j, pair_sum, pair_meff);
    let (pairs, n) = super::pairs_checked(kin, inv_diameter, pair_arrays, contacts, fx, fz);
    // Gather indices are signed 32-bit: a disc past i32::MAX fails the range check.
    let discs = _mm512_set1_epi32(n.min(i32::MAX as usize) as i32);
    let in_range = |v: __m256i, mask: __mmask8| {
        _mm512_mask_cmplt_epu32_mask(__mmask16::from(mask), _mm512_castsi256_si512(v), discs)
            == __mmask16::from(mask)
    };
    let xz = (kin.x, kin.z);

    // Pass 1: the touching pairs' indices, in list order. `!(r2 >= sum^2)`, as the scalar loop
    // tests it, so that a NaN separation is evaluated (and trips the guard) there and here.
    let step = _mm256_set1_epi32(LANES as i32);
    let mut k_lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let mut touching = 0usize;
    let mut k = 0;
    while k < pairs {
        let count = (pairs - k).min(LANES);
        let mask = lanes(count);
        // SAFETY: lanes `0..count` read `k..k + count`, in bounds of the pair arrays; their
        // disc indices are checked against n before they are used. `contacts` has room for
        // `pairs + WIDE_EXTRA` entries (at least 8) and `touching <= k`, so the 8 entries
        // stored fit.
        unsafe {
            let i = load_u32(pair_i, k, count);
            let j = load_u32(pair_j, k, count);
            assert!(
                in_range(i, mask) && in_range(j, mask),
                "a listed pair is out of range"
            );
            let (_, _, r2) = separation(p, xz, i, j, mask);
            let sum = _mm512_maskz_loadu_pd(mask, pair_sum.as_ptr().add(k));
            let keep = _mm512_mask_cmp_pd_mask::<_CMP_NGE_UQ>(mask, r2, _mm512_mul_pd(sum, sum));
            // Compressed in a register, then stored whole: a compressing store to memory is
            // slow on the machines measured.
            let kept =
                _mm512_maskz_compress_epi32(__mmask16::from(keep), _mm512_castsi256_si512(k_lanes));
            _mm256_storeu_si256(
                contacts.as_mut_ptr().add(touching).cast(),
                _mm512_castsi512_si256(kept),
            );
            touching += keep.count_ones() as usize;
        }
        k_lanes = _mm256_add_epi32(k_lanes, step);
        k += LANES;
    }

    // Pass 2: the touching pairs, eight at a time.
    let neg_stiffness = _mm512_set1_pd(-p.stiffness);
    let half_stiffness = _mm512_set1_pd(0.5 * p.stiffness);
    let damping_n = _mm512_set1_pd(p.damping_normal_over_dt);
    let damping_s = _mm512_set1_pd(p.damping_shear_over_dt);
    let neg_damping_s = _mm512_set1_pd(-p.damping_shear_over_dt);
    let zero = _mm512_setzero_pd();
    let one = _mm512_set1_pd(1.0);
    let minus_one = _mm512_set1_pd(-1.0);
    let touching = &contacts[..touching];
    // The energies in the lanes of `LaneSums`: chunk c's lane l holds contact 8 c + l.
    let (mut elastic_sum, mut dissipated_sum) = (zero, zero);
    let mut c = 0;
    while c < touching.len() {
        let count = (touching.len() - c).min(LANES);
        let mask = lanes(count);
        let mut out = [[0.0f64; LANES]; 3];
        let mut ii = [0u32; LANES];
        let mut jj = [0u32; LANES];
        // SAFETY: lanes `0..count` read `touching[c..c + count]`: pair indices below `pairs`,
        // which pass 1 stored, whose discs it checked to be below n, the length of every
        // per-disc slice; the stores write whole local arrays.
        unsafe {
            let ks = load_u32(touching, c, count);
            let i = gather_u32(pair_i, ks, mask);
            let j = gather_u32(pair_j, ks, mask);
            let (dx, dz, r2) = separation(p, xz, i, j, mask);
            let (sum, meff) = (gather(pair_sum, ks, mask), gather(pair_meff, ks, mask));
            let (vxi, vxj) = (gather(kin.vx, i, mask), gather(kin.vx, j, mask));
            let (vzi, vzj) = (gather(kin.vz, i, mask), gather(kin.vz, j, mask));
            let (idi, idj) = (gather(inv_diameter, i, mask), gather(inv_diameter, j, mask));

            let r = _mm512_sqrt_pd(r2);
            let inv_r = _mm512_div_pd(one, r);
            let nx = _mm512_mul_pd(dx, inv_r);
            let nz = _mm512_mul_pd(dz, inv_r);
            let delta = _mm512_sub_pd(sum, r);
            let dvx = _mm512_sub_pd(vxi, vxj);
            let dvz = _mm512_sub_pd(vzi, vzj);
            let vn = _mm512_add_pd(_mm512_mul_pd(dvx, nx), _mm512_mul_pd(dvz, nz));
            let dn_meff = _mm512_mul_pd(damping_n, meff);
            let fn_ = _mm512_sub_pd(
                _mm512_mul_pd(neg_stiffness, delta),
                _mm512_mul_pd(dn_meff, vn),
            );
            let mut fxi = _mm512_mul_pd(fn_, nx);
            let mut fzi = _mm512_mul_pd(fn_, nz);
            let elastic = _mm512_mul_pd(_mm512_mul_pd(half_stiffness, delta), delta);
            let dissipated_n = _mm512_mul_pd(_mm512_mul_pd(dn_meff, vn), vn);
            let mut dissipated_s = zero;
            if SHEAR {
                // `-dvx` as a product with -1, exact, with the sign of a zero flipped too.
                let neg_dvx = _mm512_mul_pd(minus_one, dvx);
                let vt = _mm512_add_pd(_mm512_mul_pd(neg_dvx, nz), _mm512_mul_pd(dvz, nx));
                let ft = _mm512_mul_pd(_mm512_mul_pd(neg_damping_s, meff), vt);
                fxi = _mm512_sub_pd(fxi, _mm512_mul_pd(ft, nz));
                fzi = _mm512_add_pd(fzi, _mm512_mul_pd(ft, nx));
                dissipated_s = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(damping_s, meff), vt), vt);
            }
            let ratio = _mm512_mul_pd(delta, _mm512_max_pd(idi, idj));
            elastic_sum = _mm512_mask_add_pd(elastic_sum, mask, elastic_sum, elastic);
            dissipated_sum = _mm512_mask_add_pd(dissipated_sum, mask, dissipated_sum, dissipated_n);
            if SHEAR {
                dissipated_sum =
                    _mm512_mask_add_pd(dissipated_sum, mask, dissipated_sum, dissipated_s);
            }
            for (slot, v) in out.iter_mut().zip([fxi, fzi, ratio]) {
                _mm512_storeu_pd(slot.as_mut_ptr(), v);
            }
            _mm256_storeu_si256(ii.as_mut_ptr().cast(), i);
            _mm256_storeu_si256(jj.as_mut_ptr().cast(), j);
        }
        let [fxs, fzs, ratio] = &out;
        for l in 0..count {
            let (i, j) = (ii[l] as usize, jj[l] as usize);
            fx[i] += fxs[l];
            fz[i] += fzs[l];
            fx[j] -= fxs[l];
            fz[j] -= fzs[l];
            if ratio[l] > t.max_overlap {
                t.max_overlap = ratio[l];
                t.worst = i as u32;
            }
        }
        c += LANES;
    }
    if pairs > 0 {
        let mut sums = LaneSums::default();
        // SAFETY: each store writes one whole local array of 8.
        unsafe {
            _mm512_storeu_pd(sums.elastic.as_mut_ptr(), elastic_sum);
            _mm512_storeu_pd(sums.dissipated.as_mut_ptr(), dissipated_sum);
        }
        sums.add_to(t);
    }
}
