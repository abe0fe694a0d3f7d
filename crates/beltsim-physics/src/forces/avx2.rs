//! The pair loop and the belt loop of [`super::evaluate`] in explicit AVX2 vectors: the
//! AVX-512 loops' scheme (`avx512.rs`) at four lanes, for CPUs without AVX-512.
//!
//! The pair loop makes two passes over the list. The first tests four listed pairs at a time
//! for contact, two such vectors together (see [`Pass1`]), and packs the indices of the
//! touching ones into a scratch list with a table of the sixteen lane patterns, without a
//! branch. The second evaluates the touching pairs four at a time, every term of the contact
//! law per lane; the forces on both discs and the largest overlap are then added in list
//! order, one pair after the other, as the scalar loop adds them (the overlap only where the
//! vector's bound on it shows that a lane may set a new largest one), and the energies go to
//! the lanes of [`LaneSums`] (vector c of the touching pairs to lanes 4 (c mod 2) ..), as the
//! scalar loop's do. The last pairs that do not fill a vector (fewer than four) are left to the
//! scalar code, in order, in both passes. The belt loop tests four discs at a time and
//! evaluates the few on the belt with the scalar code.
//!
//! Every lane does the scalar loop's operations in its order: separate multiplies and adds (no
//! fused multiply-add), IEEE square root and division, the same comparisons. So this loop gives
//! the scalar loop's bits, which the test of every vector width checks.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::WIDE_EXTRA;
use super::{belt_contact, BeltDiscs, BeltState, ForceParams, Kinematics, LaneSums, Tally};
use crate::simd::avx2::{min_image, LANES, PACK};

const _: () = assert!(
    WIDE_EXTRA >= LANES,
    "the scratch must hold a whole vector's store"
);

/// The disc (or pair) indices of four lanes.
type Lanes4 = [usize; LANES];

/// `v[at[l]]` in lane l: four scalar loads, which are faster than a gather on the machines
/// measured.
///
/// # Safety
/// Every index is in bounds of `v`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pick(v: &[f64], at: Lanes4) -> __m256d {
    // SAFETY: the caller's bounds.
    unsafe {
        _mm256_setr_pd(
            *v.get_unchecked(at[0]),
            *v.get_unchecked(at[1]),
            *v.get_unchecked(at[2]),
            *v.get_unchecked(at[3]),
        )
    }
}

/// The four `u32` at `src[at..at + 4]`.
///
/// # Safety
/// `at + 4 <= src.len()`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load_u32(src: &[u32], at: usize) -> __m128i {
    // SAFETY: the caller's bounds.
    unsafe { _mm_loadu_si128(src.as_ptr().add(at).cast()) }
}

/// The four lanes of `v` as indices.
#[inline]
#[target_feature(enable = "avx2")]
fn lanes_of(v: __m128i) -> Lanes4 {
    [
        _mm_cvtsi128_si32(v) as u32 as usize,
        _mm_extract_epi32::<1>(v) as u32 as usize,
        _mm_extract_epi32::<2>(v) as u32 as usize,
        _mm_extract_epi32::<3>(v) as u32 as usize,
    ]
}

/// The minimum image's constants of the pair loop, broadcast once: the periodic width L and
/// `+-L/2` (m).
#[derive(Clone, Copy)]
struct Image {
    width: __m256d,
    half: __m256d,
    neg_half: __m256d,
}

impl Image {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new(p: &ForceParams) -> Self {
        Self {
            width: _mm256_set1_pd(p.width),
            half: _mm256_set1_pd(p.half_width),
            neg_half: _mm256_set1_pd(-p.half_width),
        }
    }

    /// Separation `(dx, dz)` (m, x by minimum image) from disc i at `(xi, zi)` to disc j at
    /// `(xj, zj)`, and `dx^2 + dz^2` (m^2), lane by lane.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn separation(
        &self,
        (xi, xj): (__m256d, __m256d),
        (zi, zj): (__m256d, __m256d),
    ) -> (__m256d, __m256d, __m256d) {
        let dx = min_image(_mm256_sub_pd(xj, xi), self.width, self.half, self.neg_half);
        let dz = _mm256_sub_pd(zj, zi);
        let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dz, dz));
        (dx, dz, r2)
    }

    /// [`Self::separation`] of the pairs `(i, j)` of discs at `(x, z)`.
    ///
    /// # Safety
    /// Every index is in bounds of `x` and `z`.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn of(
        &self,
        (x, z): (&[f64], &[f64]),
        i: Lanes4,
        j: Lanes4,
    ) -> (__m256d, __m256d, __m256d) {
        // SAFETY: the caller's bounds.
        let (xi, xj, zi, zj) = unsafe { (pick(x, i), pick(x, j), pick(z, i), pick(z, j)) };
        self.separation((xi, xj), (zi, zj))
    }
}

/// The belt loop: sets `fx`, `fz` to the belt's force on each disc (0 off the belt) and adds
/// the contacts' terms to `t`, as the scalar loop of [`super::evaluate`] does, to the bit. The
/// overlap test runs four discs at a time; the few discs on the belt, and the last discs that
/// do not fill a vector, are evaluated one by one, in order, by the scalar code itself.
///
/// Panics where a per-disc slice is shorter than the radii.
#[inline]
#[target_feature(enable = "avx2")]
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
    let (surface, zero) = (_mm256_set1_pd(belt.z), _mm256_setzero_pd());
    let whole = n - n % LANES;
    let mut k = 0;
    while k < whole {
        // SAFETY: the lanes read and write `k..k + 4`, in bounds of every slice.
        let mut touching = unsafe {
            let r = _mm256_loadu_pd(radius.as_ptr().add(k));
            let zk = _mm256_loadu_pd(z.as_ptr().add(k));
            _mm256_storeu_pd(fx.as_mut_ptr().add(k), zero);
            _mm256_storeu_pd(fz.as_mut_ptr().add(k), zero);
            // `delta > 0`, false for NaN as in the scalar test.
            let delta = _mm256_sub_pd(r, _mm256_sub_pd(zk, surface));
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(delta, zero)) as u32
        };
        while touching != 0 {
            let i = k + touching.trailing_zeros() as usize;
            let delta = radius[i] - (z[i] - belt.z);
            (fx[i], fz[i]) = belt_contact::<SHEAR>(t, p, belt, discs, i, delta);
            touching &= touching - 1;
        }
        k += LANES;
    }
    super::belt_scalar::<SHEAR>(t, p, belt, discs, whole..n, fx, fz);
}

/// Vectors of listed pairs that pass 1 tests together, their operations interleaved: one
/// vector at a time, the loop waits on each vector's loads and its contact test; with two, the
/// core works on the second while the first waits. Measured in one process, the loop of one
/// vector and this one alternating along one trajectory (they give the same list): a shaken
/// step at N = 200 2-4% faster, most where the core's other hardware thread is busy, a settling
/// step 1-2%, N = 20000 the same; three or four vectors do no better than two.
const GROUP: usize = 2;

/// Pass 1's contact test: the minimum image and the check of the listed discs.
struct Pass1 {
    image: Image,
    /// `i32::MIN` in each lane, and the number of discs xor it: unsigned `v < n` as
    /// `(v ^ MIN) < (n ^ MIN)` signed.
    flip: __m128i,
    discs: __m128i,
}

impl Pass1 {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new(p: &ForceParams, n: usize) -> Self {
        let flip = _mm_set1_epi32(i32::MIN);
        Self {
            image: Image::new(p),
            flip,
            discs: _mm_xor_si128(_mm_set1_epi32(n.min(u32::MAX as usize) as u32 as i32), flip),
        }
    }

    /// Whether every lane of `v` is a disc index below n.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn in_range(&self, v: __m128i) -> bool {
        let below = _mm_cmplt_epi32(_mm_xor_si128(v, self.flip), self.discs);
        _mm_movemask_epi8(below) == 0xffff
    }

    /// Test the `G` vectors of listed pairs from `k` for contact (`!(r2 >= sum^2)`, as the
    /// scalar loop tests it, so that a NaN separation is evaluated, and trips the guard, there
    /// and here) and store the indices of the touching ones at `touching` of `contacts`, in
    /// list order; returns `touching` plus their number. Each vector's store writes 4 entries,
    /// whatever it keeps.
    ///
    /// Panics where a listed disc is not below n.
    ///
    /// # Safety
    /// The CPU runs AVX2 (this is inlined into [`pairs`], which is compiled for it); `k + 4 G`
    /// is at most the length of the pair arrays, and the length of `x` and `z` is n; `contacts`
    /// has room for `touching + 4 G` entries (`touching <= k` and `contacts.len() >= k + 4 G`
    /// will do).
    #[inline(always)]
    unsafe fn vectors<const G: usize>(
        &self,
        (x, z): (&[f64], &[f64]),
        (pair_i, pair_j, pair_sum): (&[u32], &[u32], &[f64]),
        k: usize,
        contacts: &mut [u32],
        mut touching: usize,
    ) -> usize {
        let at = |g: usize| k + g * LANES;
        // Each step for every vector before the next step (loops over `G` that the compiler
        // unrolls), so that the vectors' operations interleave.
        // SAFETY: the caller's bounds and CPU (AVX2); the disc indices are checked below n,
        // the length of `x` and `z`, before they are used.
        unsafe {
            let zero = _mm256_setzero_pd();
            let (mut i, mut j) = ([[0usize; LANES]; G], [[0usize; LANES]; G]);
            let (mut xi, mut xj, mut zi, mut zj) = ([zero; G], [zero; G], [zero; G], [zero; G]);
            let (mut r2, mut keep) = ([zero; G], [0usize; G]);
            let mut listed = true;
            for g in 0..G {
                let (iv, jv) = (load_u32(pair_i, at(g)), load_u32(pair_j, at(g)));
                listed &= self.in_range(iv) & self.in_range(jv);
                (i[g], j[g]) = (lanes_of(iv), lanes_of(jv));
            }
            assert!(listed, "a listed pair is out of range");
            for g in 0..G {
                (xi[g], xj[g]) = (pick(x, i[g]), pick(x, j[g]));
            }
            for g in 0..G {
                (zi[g], zj[g]) = (pick(z, i[g]), pick(z, j[g]));
            }
            for g in 0..G {
                (_, _, r2[g]) = self.image.separation((xi[g], xj[g]), (zi[g], zj[g]));
            }
            for g in 0..G {
                let sum = _mm256_loadu_pd(pair_sum.as_ptr().add(at(g)));
                let sum2 = _mm256_mul_pd(sum, sum);
                keep[g] = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NGE_UQ>(r2[g], sum2)) as usize;
            }
            for g in 0..G {
                let kept = _mm_add_epi32(
                    _mm_set1_epi32(at(g) as i32),
                    _mm_loadu_si128(PACK[keep[g]].as_ptr().cast()),
                );
                _mm_storeu_si128(contacts.as_mut_ptr().add(touching).cast(), kept);
                touching += keep[g].count_ones() as usize;
            }
        }
        touching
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
#[target_feature(enable = "avx2")]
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
    let xz = (kin.x, kin.z);
    let test = Pass1::new(p, n);

    // Pass 1: the touching pairs' indices, in list order, `GROUP` vectors at a time, then one at
    // a time, then the last pairs by the scalar test.
    let whole = pairs - pairs % LANES;
    let grouped = pairs - pairs % (GROUP * LANES);
    let mut touching = 0usize;
    let mut k = 0;
    // SAFETY (both loops): the vectors read `k..k + 4 G <= pairs`, in bounds of the pair arrays;
    // `contacts` has room for `pairs + WIDE_EXTRA` entries and `touching <= k`.
    while k < grouped {
        touching =
            unsafe { test.vectors::<GROUP>(xz, (pair_i, pair_j, pair_sum), k, contacts, touching) };
        k += GROUP * LANES;
    }
    while k < whole {
        touching =
            unsafe { test.vectors::<1>(xz, (pair_i, pair_j, pair_sum), k, contacts, touching) };
        k += LANES;
    }
    for k in whole..pairs {
        if super::pair_touches(p, xz, (pair_i, pair_j, pair_sum), k).is_some() {
            contacts[touching] = k as u32;
            touching += 1;
        }
    }

    // Pass 2: the touching pairs, four at a time.
    let neg_stiffness = _mm256_set1_pd(-p.stiffness);
    let half_stiffness = _mm256_set1_pd(0.5 * p.stiffness);
    let damping_n = _mm256_set1_pd(p.damping_normal_over_dt);
    let damping_s = _mm256_set1_pd(p.damping_shear_over_dt);
    let neg_damping_s = _mm256_set1_pd(-p.damping_shear_over_dt);
    let zero = _mm256_setzero_pd();
    let one = _mm256_set1_pd(1.0);
    let minus_one = _mm256_set1_pd(-1.0);
    let max_inv_diameter = _mm256_set1_pd(p.max_inv_diameter);
    let touching = &contacts[..touching];
    // The energies in the lanes of `LaneSums`: vector c's lane l holds contact 4 c + l, which
    // goes to lane 4 (c mod 2) + l of the sums.
    let mut elastic_sum = [zero; 2];
    let mut dissipated_sum = [zero; 2];
    let whole = touching.len() - touching.len() % LANES;
    let mut c = 0;
    while c < whole {
        let half = (c / LANES) % 2;
        let mut out = [[0.0f64; LANES]; 3];
        // SAFETY: the lanes read `touching[c..c + 4]`: pair indices below `pairs`, which pass 1
        // stored, whose discs it checked to be below n, the length of every per-disc slice;
        // the stores write whole local arrays.
        let (i, j, check) = unsafe {
            let ks = lanes_of(load_u32(touching, c));
            let i = ks.map(|k| *pair_i.get_unchecked(k) as usize);
            let j = ks.map(|k| *pair_j.get_unchecked(k) as usize);
            let (sum, meff) = (pick(pair_sum, ks), pick(pair_meff, ks));
            let (vxi, vxj) = (pick(kin.vx, i), pick(kin.vx, j));
            let (vzi, vzj) = (pick(kin.vz, i), pick(kin.vz, j));
            let (dx, dz, r2) = test.image.of(xz, i, j);
            let r = _mm256_sqrt_pd(r2);
            let inv_r = _mm256_div_pd(one, r);
            let nx = _mm256_mul_pd(dx, inv_r);
            let nz = _mm256_mul_pd(dz, inv_r);
            let delta = _mm256_sub_pd(sum, r);
            let dvx = _mm256_sub_pd(vxi, vxj);
            let dvz = _mm256_sub_pd(vzi, vzj);
            let vn = _mm256_add_pd(_mm256_mul_pd(dvx, nx), _mm256_mul_pd(dvz, nz));
            let dn_meff = _mm256_mul_pd(damping_n, meff);
            let fn_ = _mm256_sub_pd(
                _mm256_mul_pd(neg_stiffness, delta),
                _mm256_mul_pd(dn_meff, vn),
            );
            let mut fxi = _mm256_mul_pd(fn_, nx);
            let mut fzi = _mm256_mul_pd(fn_, nz);
            let elastic = _mm256_mul_pd(_mm256_mul_pd(half_stiffness, delta), delta);
            let dissipated_n = _mm256_mul_pd(_mm256_mul_pd(dn_meff, vn), vn);
            elastic_sum[half] = _mm256_add_pd(elastic_sum[half], elastic);
            dissipated_sum[half] = _mm256_add_pd(dissipated_sum[half], dissipated_n);
            if SHEAR {
                // `-dvx` as a product with -1, exact, with the sign of a zero flipped too.
                let neg_dvx = _mm256_mul_pd(minus_one, dvx);
                let vt = _mm256_add_pd(_mm256_mul_pd(neg_dvx, nz), _mm256_mul_pd(dvz, nx));
                let ft = _mm256_mul_pd(_mm256_mul_pd(neg_damping_s, meff), vt);
                fxi = _mm256_sub_pd(fxi, _mm256_mul_pd(ft, nz));
                fzi = _mm256_add_pd(fzi, _mm256_mul_pd(ft, nx));
                let dissipated_s =
                    _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(damping_s, meff), vt), vt);
                dissipated_sum[half] = _mm256_add_pd(dissipated_sum[half], dissipated_s);
            }
            _mm256_storeu_pd(out[0].as_mut_ptr(), fxi);
            _mm256_storeu_pd(out[1].as_mut_ptr(), fzi);
            // The overlap ratio `delta max(1 / d_i, 1 / d_j)` is at most `delta` times the
            // largest `1 / d` (a product rounded the same way, of a larger factor; a negative
            // `delta` gives a ratio below the largest overlap, which is at least 0): where that
            // is at most the largest overlap so far in every lane, no lane can set a new one,
            // and the discs' diameters are not read. A NaN is always checked.
            let bound = _mm256_mul_pd(delta, max_inv_diameter);
            let so_far = _mm256_set1_pd(t.max_overlap);
            let check = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLE_UQ>(bound, so_far)) != 0;
            if check {
                let (idi, idj) = (pick(inv_diameter, i), pick(inv_diameter, j));
                let ratio = _mm256_mul_pd(delta, _mm256_max_pd(idi, idj));
                _mm256_storeu_pd(out[2].as_mut_ptr(), ratio);
            }
            (i, j, check)
        };
        let [fxs, fzs, ratio] = &out;
        for l in 0..LANES {
            let (i, j) = (i[l], j[l]);
            fx[i] += fxs[l];
            fz[i] += fzs[l];
            fx[j] -= fxs[l];
            fz[j] -= fzs[l];
            if check && ratio[l] > t.max_overlap {
                t.max_overlap = ratio[l];
                t.worst = i as u32;
            }
        }
        c += LANES;
    }
    let mut sums = LaneSums::default();
    // SAFETY: each store writes four entries of a local array of 8.
    unsafe {
        for (half, at) in [(0, 0), (1, LANES)] {
            _mm256_storeu_pd(sums.elastic.as_mut_ptr().add(at), elastic_sum[half]);
            _mm256_storeu_pd(sums.dissipated.as_mut_ptr().add(at), dissipated_sum[half]);
        }
    }
    for (c, &k) in touching.iter().enumerate().skip(whole) {
        super::pair_contact::<SHEAR>(
            t,
            &mut sums,
            c % 8,
            p,
            kin,
            inv_diameter,
            pair_arrays,
            k as usize,
            fx,
            fz,
        );
    }
    if pairs > 0 {
        sums.add_to(t);
    }
}
