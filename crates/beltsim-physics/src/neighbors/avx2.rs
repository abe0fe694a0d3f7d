//! The list build's pair search in explicit AVX2 vectors: the same pairs in the same order as
//! the scalar search of [`super::Search`], to the bit.
//!
//! A slot's candidates in one cell are tested four at a time: a cell holds a few discs, so most
//! of a slot's candidates in a cell fill one vector, read by masked loads, with no loop over
//! the candidates whose trip count the branch predictor would miss. Against a cell of at most
//! four discs, two slots are tested together. The kept lanes are packed to the front with the
//! table of the sixteen lane patterns and stored whole.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::moves::{Moves, SLACK};
use super::{Found, Search};
use crate::simd::avx2::{min_image, LANES, PACK};

impl Search<'_> {
    /// [`Self::scan`] of each slot of `slots` in AVX2 vectors, against `others` or, where that
    /// is `None`, against the slots after it in `slots` (the pairs within a cell): the same
    /// pairs in the same order. Each lane does the scalar test's operations.
    #[inline]
    #[target_feature(enable = "avx2,popcnt")]
    pub(super) fn scan_avx2(
        &self,
        slots: std::ops::Range<usize>,
        others: Option<std::ops::Range<usize>>,
        found: &mut Found,
    ) {
        if others.as_ref().is_some_and(|bs| bs.is_empty()) {
            return;
        }
        // Each vector's store writes 4 entries, whatever it keeps.
        found.room_for(&slots, others.as_ref(), LANES);
        let n = self.order.len();
        assert!(
            slots.end <= n
                && others.as_ref().is_none_or(|o| o.end <= n)
                && self.x.len() == n
                && self.z.len() == n
                && self.r.len() == n,
            "the search's slots are within its arrays"
        );
        let test = PairTest::new(self);
        let mut len = found.len;
        let (fi, fj) = (found.i.as_mut_ptr(), found.j.as_mut_ptr());
        let slot = |a: usize| {
            (
                _mm256_set1_pd(self.x[a]),
                _mm256_set1_pd(self.z[a]),
                _mm256_set1_pd(self.r[a]),
                _mm_set1_epi32(self.order[a] as i32),
            )
        };
        // Against another cell of at most four discs (the usual case): its discs are read
        // once, and two slots are tested against them together, their operations interleaved
        // (the core works on the second while the first's test completes); their pairs are
        // written in slot order, as one slot after the other writes them.
        if let Some(bs) = others.as_ref().filter(|bs| bs.len() <= LANES) {
            let (b, k) = (bs.start, bs.len());
            // SAFETY: the masks' `k` lanes read `b..b + k`, within `bs` and so within the four
            // arrays (asserted above); the kept lanes' masks `m1`, `m2` are of 4 lanes, below
            // 16; each store writes 4 entries at `len`, which is at most the pairs found so far
            // plus the candidates tested so far, within the room made above.
            unsafe {
                let (other, valid) = self.candidates(b, k);
                let mut a = slots.start;
                while a + 2 <= slots.end {
                    let (first, second) = (slot(a), slot(a + 1));
                    let (m1, m2) = (
                        test.keep(first, other, valid),
                        test.keep(second, other, valid),
                    );
                    len = test.store(m1, first.3, other.3, (fi, fj), len);
                    len = test.store(m2, second.3, other.3, (fi, fj), len);
                    a += 2;
                }
                if a < slots.end {
                    len = test.emit(slot(a), other, valid, (fi, fj), len);
                }
            }
            found.len = len;
            return;
        }
        for a in slots.clone() {
            let bs = others.clone().unwrap_or(a + 1..slots.end);
            let one = slot(a);
            let mut b = bs.start;
            while b < bs.end {
                let k = (bs.end - b).min(LANES);
                // SAFETY: the masks' `k` lanes read `b..b + k`, within `bs` and so within the
                // four arrays (asserted above); each store writes 4 entries at `len`, which is
                // at most the pairs found so far plus the candidates tested so far, within the
                // room made above.
                unsafe {
                    let (other, valid) = self.candidates(b, k);
                    len = test.emit(one, other, valid, (fi, fj), len);
                }
                b += LANES;
            }
        }
        found.len = len;
    }

    /// The `k <= 4` candidates at slots `b..b + k`, in lanes `0..k` (the others zero), and
    /// those lanes as a mask.
    ///
    /// # Safety
    /// `b + k` is within the four arrays.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn candidates(&self, b: usize, k: usize) -> (Candidates, __m256d) {
        let valid =
            _mm256_cmpgt_epi64(_mm256_set1_epi64x(k as i64), _mm256_setr_epi64x(0, 1, 2, 3));
        let valid32 = _mm_cmpgt_epi32(_mm_set1_epi32(k as i32), _mm_setr_epi32(0, 1, 2, 3));
        // SAFETY: the masked loads read the lanes `0..k`, within the arrays (the caller's).
        let other = unsafe {
            (
                _mm256_maskload_pd(self.x.as_ptr().add(b), valid),
                _mm256_maskload_pd(self.z.as_ptr().add(b), valid),
                _mm256_maskload_pd(self.r.as_ptr().add(b), valid),
                _mm_maskload_epi32(self.order.as_ptr().add(b).cast(), valid32),
            )
        };
        (other, _mm256_castsi256_pd(valid))
    }

    /// The search in AVX2 vectors: [`Self::cells`] on a grid of `rows` rows, else
    /// [`Self::all_pairs`].
    #[inline(never)]
    #[target_feature(enable = "avx2,popcnt")]
    pub(super) fn avx2(
        &self,
        start: &[u32],
        columns: usize,
        rows: Option<usize>,
        found: &mut Found,
    ) {
        match rows {
            Some(rows) => self.cells::<{ super::AVX2 }>(start, columns, rows, found),
            None => self.scan_avx2(0..self.order.len(), None, found),
        }
    }
}

/// The pair search's test in AVX2 vectors: the constants, broadcast once.
#[derive(Clone, Copy)]
struct PairTest {
    width: __m256d,
    half: __m256d,
    neg_half: __m256d,
    skin: __m256d,
}

/// x, z, radius (m) and disc index of four candidates, one per lane.
type Candidates = (__m256d, __m256d, __m256d, __m128i);

impl PairTest {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new(s: &Search<'_>) -> Self {
        Self {
            width: _mm256_set1_pd(s.width),
            half: _mm256_set1_pd(s.half_width),
            neg_half: _mm256_set1_pd(-s.half_width),
            skin: _mm256_set1_pd(s.skin),
        }
    }

    /// Write the pairs `(a, b)` of the lanes of `valid` closer than `r_a + r_b + skin` at `at`
    /// of the pair arrays `(i, j)`, in lane order, as `(min, max)` of their disc indices, and
    /// return `at` plus their number: lane by lane the scalar [`Search::scan`]'s `min_image`,
    /// `(r_a + r_b) + skin` and `dx^2 + dz^2 < c^2`.
    ///
    /// # Safety
    /// Both arrays have room for 4 entries from `at`.
    #[inline]
    #[target_feature(enable = "avx2,popcnt")]
    unsafe fn emit(
        &self,
        a: Candidates,
        b: Candidates,
        valid: __m256d,
        (i, j): (*mut u32, *mut u32),
        at: usize,
    ) -> usize {
        let m = self.keep(a, b, valid);
        // SAFETY: a mask of 4 lanes is below 16; the caller's room.
        unsafe { self.store(m, a.3, b.3, (i, j), at) }
    }

    /// The lanes of `valid` whose pair `(a, b)` is closer than `r_a + r_b + skin`, as a mask
    /// (bit l for lane l): lane by lane the scalar [`Search::scan`]'s `min_image`,
    /// `(r_a + r_b) + skin` and `dx^2 + dz^2 < c^2`.
    #[inline]
    #[target_feature(enable = "avx2,popcnt")]
    fn keep(&self, a: Candidates, b: Candidates, valid: __m256d) -> usize {
        let ((xa, za, ra, _), (xb, zb, rb, _)) = (a, b);
        let dx = min_image(_mm256_sub_pd(xb, xa), self.width, self.half, self.neg_half);
        let dz = _mm256_sub_pd(zb, za);
        let c = _mm256_add_pd(_mm256_add_pd(ra, rb), self.skin);
        let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dz, dz));
        let keep = _mm256_and_pd(valid, _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(c, c)));
        _mm256_movemask_pd(keep) as usize
    }

    /// Write the pairs of the lanes of mask `m` (below 16) at `at` of the pair arrays `(i, j)`,
    /// in lane order, as `(min, max)` of the disc indices `ia`, `ib`, and return `at` plus
    /// their number.
    ///
    /// # Safety
    /// `m < 16`; both arrays have room for 4 entries from `at`.
    #[inline]
    #[target_feature(enable = "avx2,popcnt")]
    unsafe fn store(
        &self,
        m: usize,
        ia: __m128i,
        ib: __m128i,
        (i, j): (*mut u32, *mut u32),
        at: usize,
    ) -> usize {
        // SAFETY: `m` < 16; 4 entries from `at`, within the caller's room.
        unsafe {
            let pack = _mm_loadu_si128(PACK.get_unchecked(m).as_ptr().cast());
            let packed =
                |v: __m128i| _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(v), pack));
            _mm_storeu_si128(i.add(at).cast(), packed(_mm_min_epu32(ia, ib)));
            _mm_storeu_si128(j.add(at).cast(), packed(_mm_max_epu32(ia, ib)));
        }
        at + m.count_ones() as usize
    }
}

impl Moves {
    /// [`Self::take`] of the moves from `(x_ref, z_ref)` to `(x, z)` (m) of the discs `0..4 k`,
    /// for the largest such k, four at a time; returns 4 k (the caller takes the rest). Each
    /// lane does the scalar operations, and the lanes are folded into `self` by [`Self::widen`].
    ///
    /// Panics where a slice is shorter than `x`.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn take_avx2(
        &mut self,
        (x, z): (&[f64], &[f64]),
        (x_ref, z_ref): (&[f64], &[f64]),
        skins: &[f64],
    ) -> usize {
        let n = x.len();
        assert!(
            z.len() >= n && x_ref.len() >= n && z_ref.len() >= n && skins.len() >= n,
            "a slice of the moves is shorter than its discs"
        );
        let whole = n - n % LANES;
        let mut lo = self.lo.map(|v| _mm256_set1_pd(v));
        let mut hi = self.hi.map(|v| _mm256_set1_pd(v));
        let (axis, diagonal) = (_mm256_set1_pd(SLACK[0]), _mm256_set1_pd(SLACK[1]));
        let mut finite = _mm256_setzero_pd();
        let mut i = 0;
        while i < whole {
            // SAFETY: the loads read `i..i + 4 <= n`, in bounds of every slice (checked above).
            let (ux, uz, s) = unsafe {
                let at = |v: &[f64]| _mm256_loadu_pd(v.as_ptr().add(i));
                (
                    _mm256_sub_pd(at(x), at(x_ref)),
                    _mm256_sub_pd(at(z), at(z_ref)),
                    at(skins),
                )
            };
            let sum = _mm256_add_pd(ux, uz);
            let p = [ux, uz, sum, _mm256_sub_pd(ux, uz)];
            let (a, d) = (_mm256_mul_pd(s, axis), _mm256_mul_pd(s, diagonal));
            let slack = [a, a, d, d];
            for k in 0..4 {
                // `minpd(a, b)` is `a < b ? a : b`, as the scalar test.
                lo[k] = _mm256_min_pd(_mm256_add_pd(p[k], slack[k]), lo[k]);
                hi[k] = _mm256_max_pd(_mm256_sub_pd(p[k], slack[k]), hi[k]);
            }
            finite = _mm256_add_pd(finite, _mm256_sub_pd(sum, sum));
            i += LANES;
        }
        let lanes = |v: __m256d| {
            let mut out = [0.0; LANES];
            // SAFETY: the store writes the four entries of a local array.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
            out
        };
        for k in 0..4 {
            for (l, h) in lanes(lo[k]).into_iter().zip(lanes(hi[k])) {
                self.widen(k, l, h);
            }
        }
        self.finite += lanes(finite).into_iter().sum::<f64>();
        whole
    }
}
