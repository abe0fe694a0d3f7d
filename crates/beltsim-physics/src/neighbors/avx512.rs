//! The list build's pair search in explicit AVX-512F vectors: the same pairs in the same order
//! as the scalar search of [`super::Search`], to the bit.

#![allow(unsafe_code)]

use std::arch::x86_64::{__m256i, __m512d, __mmask8};

use super::{Found, Search};
use crate::simd::{lanes, min_image, LANES};

impl Search<'_> {
    /// [`Self::scan`] of each slot of `slots` in AVX-512F vectors, against `others` or, where
    /// that is `None`, against the slots after it in `slots` (the pairs within a cell): the
    /// same pairs in the same order. Each lane does the scalar test's operations; the kept
    /// pairs are compressed into place.
    ///
    /// Cells hold a few discs each, so that a slot's candidates in one cell would fill a vector
    /// badly. Where both cells hold at most 8 discs, the lanes run over the candidate pairs of
    /// the two cells together instead (slot-major, as the scalar loops take them), each
    /// lane's two discs picked by a permutation from the cells' discs held in registers.
    #[allow(unsafe_code)]
    #[inline]
    #[target_feature(enable = "avx512f,popcnt")]
    pub(super) fn scan_wide(
        &self,
        slots: std::ops::Range<usize>,
        others: Option<std::ops::Range<usize>>,
        found: &mut Found,
    ) {
        use std::arch::x86_64::*;
        // Each vector's store writes 8 entries, whatever it keeps.
        let candidates = found.room_for(&slots, others.as_ref(), LANES);
        let test = PairTest::new(self);
        let small = slots.len() <= LANES && others.as_ref().is_none_or(|o| o.len() <= LANES);
        if small {
            let bs = others.clone().unwrap_or(slots.clone());
            // The lanes' slots in `slots` (p) and in `bs` (q), slot-major.
            let (p, q): (&[u32], &[u32]) = match &others {
                Some(o) if o.is_empty() => return,
                Some(o) => {
                    let t = &PRODUCT[o.len() - 1];
                    (&t[0][..], &t[1][..])
                }
                None => {
                    let t = &TRIANGLE[slots.len()];
                    (&t[0][..], &t[1][..])
                }
            };
            // SAFETY: each masked load reads the `len` (at most 8) entries of its range, in
            // bounds of the sorted arrays and `order`; the permutation indices are table
            // entries, only their low 3 bits are used; the compressed stores stay within the
            // room made above for every candidate.
            unsafe {
                let load = |v: &[f64], r: &std::ops::Range<usize>| {
                    _mm512_maskz_loadu_pd(lanes(r.len()), v.as_ptr().add(r.start))
                };
                let load_ids = |r: &std::ops::Range<usize>| {
                    _mm512_castsi512_si256(_mm512_maskz_loadu_epi32(
                        __mmask16::from(lanes(r.len())),
                        self.order.as_ptr().add(r.start).cast(),
                    ))
                };
                let (xa, za, ra, ia) = (
                    load(self.x, &slots),
                    load(self.z, &slots),
                    load(self.r, &slots),
                    load_ids(&slots),
                );
                let (xb, zb, rb, ib) = (
                    load(self.x, &bs),
                    load(self.z, &bs),
                    load(self.r, &bs),
                    load_ids(&bs),
                );
                let mut l = 0;
                while l < candidates {
                    let pl = _mm256_loadu_si256(p.as_ptr().add(l).cast());
                    let ql = _mm256_loadu_si256(q.as_ptr().add(l).cast());
                    let (pw, qw) = (_mm512_cvtepu32_epi64(pl), _mm512_cvtepu32_epi64(ql));
                    test.emit(
                        (
                            _mm512_permutexvar_pd(pw, xa),
                            _mm512_permutexvar_pd(pw, za),
                            _mm512_permutexvar_pd(pw, ra),
                            _mm256_permutevar8x32_epi32(ia, pl),
                        ),
                        (
                            _mm512_permutexvar_pd(qw, xb),
                            _mm512_permutexvar_pd(qw, zb),
                            _mm512_permutexvar_pd(qw, rb),
                            _mm256_permutevar8x32_epi32(ib, ql),
                        ),
                        lanes(candidates - l),
                        found,
                    );
                    l += LANES;
                }
            }
            return;
        }
        for a in slots.clone() {
            let bs = others.clone().unwrap_or(a + 1..slots.end);
            let (xs, zs, rs, ids) = (
                &self.x[bs.clone()],
                &self.z[bs.clone()],
                &self.r[bs.clone()],
                &self.order[bs],
            );
            let one = (
                _mm512_set1_pd(self.x[a]),
                _mm512_set1_pd(self.z[a]),
                _mm512_set1_pd(self.r[a]),
                _mm256_set1_epi32(self.order[a] as i32),
            );
            let mut b = 0;
            while b < xs.len() {
                let mask = lanes(xs.len() - b);
                // SAFETY: the lanes of `mask` read `b..` of the four candidate slices, which
                // have one length; the compressed stores stay within the room made above.
                unsafe {
                    let other = (
                        _mm512_maskz_loadu_pd(mask, xs.as_ptr().add(b)),
                        _mm512_maskz_loadu_pd(mask, zs.as_ptr().add(b)),
                        _mm512_maskz_loadu_pd(mask, rs.as_ptr().add(b)),
                        _mm512_castsi512_si256(_mm512_maskz_loadu_epi32(
                            __mmask16::from(mask),
                            ids.as_ptr().add(b).cast(),
                        )),
                    );
                    test.emit(one, other, mask, found);
                }
                b += LANES;
            }
        }
    }

    /// The search in AVX-512F vectors: [`Self::cells`] on a grid of `rows` rows, else
    /// [`Self::all_pairs`].
    #[inline(never)]
    #[target_feature(enable = "avx512f,popcnt")]
    pub(super) fn wide(
        &self,
        start: &[u32],
        columns: usize,
        rows: Option<usize>,
        found: &mut Found,
    ) {
        match rows {
            Some(rows) => self.cells::<{ super::AVX512 }>(start, columns, rows, found),
            None => self.scan_wide(0..self.order.len(), None, found),
        }
    }
}

/// Lane patterns of the candidate pairs of two cells of up to 8 slots, slot-major:
/// `PRODUCT[b - 1]` = (slots in the first cell, slots in the second) of the pairs of a cell with
/// a second cell of b slots, lane l being pair `(l / b, l % b)`.
static PRODUCT: [[[u32; 64]; 2]; 8] = product_lanes();

/// `TRIANGLE[a]` = the pairs `(p, q)`, `p < q < a`, of one cell of a slots, slot-major (28 at
/// most; room for 32 so that a vector's load stays in the table).
static TRIANGLE: [[[u32; 32]; 2]; 9] = triangle_lanes();

const fn product_lanes() -> [[[u32; 64]; 2]; 8] {
    let mut t = [[[0; 64]; 2]; 8];
    let mut b = 1;
    while b <= 8 {
        let mut l = 0;
        while l < 64 {
            t[b - 1][0][l] = (l / b) as u32;
            t[b - 1][1][l] = (l % b) as u32;
            l += 1;
        }
        b += 1;
    }
    t
}

const fn triangle_lanes() -> [[[u32; 32]; 2]; 9] {
    let mut t = [[[0; 32]; 2]; 9];
    let mut a = 0;
    while a <= 8 {
        let (mut p, mut l) = (0, 0);
        while p < a {
            let mut q = p + 1;
            while q < a {
                t[a][0][l] = p as u32;
                t[a][1][l] = q as u32;
                l += 1;
                q += 1;
            }
            p += 1;
        }
        a += 1;
    }
    t
}

/// The pair search's test in AVX-512F vectors: the constants, broadcast once.
#[derive(Clone, Copy)]
struct PairTest {
    width: __m512d,
    half: __m512d,
    neg_half: __m512d,
    skin: __m512d,
}

/// x, z, radius (m) and disc index of eight candidates, one per lane.
type Candidates = (__m512d, __m512d, __m512d, __m256i);

impl PairTest {
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn new(s: &Search<'_>) -> Self {
        use std::arch::x86_64::*;
        Self {
            width: _mm512_set1_pd(s.width),
            half: _mm512_set1_pd(s.half_width),
            neg_half: _mm512_set1_pd(-s.half_width),
            skin: _mm512_set1_pd(s.skin),
        }
    }

    /// Append the pairs `(a, b)` of the lanes of `mask` closer than `r_a + r_b + skin` to
    /// `found`, in lane order, as `(min, max)` of their disc indices: lane by lane the scalar
    /// [`Search::scan`]'s `min_image`, `(r_a + r_b) + skin` and `dx^2 + dz^2 < c^2`.
    ///
    /// # Safety
    /// `found.i` and `found.j` have room for 8 entries past `found.len`.
    #[allow(unsafe_code)]
    #[inline]
    #[target_feature(enable = "avx512f,popcnt")]
    unsafe fn emit(&self, a: Candidates, b: Candidates, mask: __mmask8, found: &mut Found) {
        use std::arch::x86_64::*;
        let ((xa, za, ra, ia), (xb, zb, rb, ib)) = (a, b);
        let dx = min_image(_mm512_sub_pd(xb, xa), self.width, self.half, self.neg_half);
        let dz = _mm512_sub_pd(zb, za);
        let c = _mm512_add_pd(_mm512_add_pd(ra, rb), self.skin);
        let r2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dz, dz));
        let keep = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(mask, r2, _mm512_mul_pd(c, c));
        let keep16 = __mmask16::from(keep);
        let lo = _mm512_castsi256_si512(_mm256_min_epu32(ia, ib));
        let hi = _mm512_castsi256_si512(_mm256_max_epu32(ia, ib));
        // Compressed in registers, then stored whole (8 entries, the kept ones first): a
        // compressing store to memory is slow on the machines measured.
        let lo = _mm512_castsi512_si256(_mm512_maskz_compress_epi32(keep16, lo));
        let hi = _mm512_castsi512_si256(_mm512_maskz_compress_epi32(keep16, hi));
        let at = found.len;
        // SAFETY: 8 entries from `at`, within the caller's room.
        unsafe {
            _mm256_storeu_si256(found.i.as_mut_ptr().add(at).cast(), lo);
            _mm256_storeu_si256(found.j.as_mut_ptr().add(at).cast(), hi);
        }
        found.len += keep.count_ones() as usize;
    }
}
