//! The Gear 6-value corrector of one step fused with the predictor of the next, along one axis,
//! in explicit vectors of either x86-64 width ([`Avx2`]: four discs a vector, [`Avx512`]:
//! eight), two vectors of discs at a time, their operations interleaved.
//!
//! Compiled from the scalar loop, each vector of discs waits on its chains of additions (the
//! predictor's first row adds six values one after the other, after the corrector's product):
//! one vector at a time, the core has little else to do meanwhile. With two, it works on one
//! while the other waits. Each kind of move (kept along x, tested along z: a const parameter
//! from the caller) and of target (with gravity's bias along z, none along x: chosen once per
//! call) has a loop of its own: a loop that chose per vector kept the branches and spilled a
//! register to the stack.
//! Every lane does the scalar code's operations ([`super::correct_one`], [`super::predict_one`])
//! in its order, separate multiplies and adds, so the same bits at both widths.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::{AxisBlock, GEAR6};

/// Vectors of discs in flight.
const GROUP: usize = 2;

/// A vector width: its lanes, its vector of `f64` and the operations the pass takes. Every
/// method is an intrinsic of the width, inlined into the pass compiled for it.
///
/// # Safety
/// The methods may only run where the CPU runs the width; the pointers must be valid for a
/// whole vector.
pub(crate) trait Width {
    /// Discs per vector.
    const LANES: usize;
    /// A vector of `f64`.
    type V: Copy;
    /// The lanes that moved past their bound so far.
    type Moved: Copy;
    /// `v` in every lane.
    unsafe fn splat(v: f64) -> Self::V;
    /// The lanes at `p` (unaligned).
    unsafe fn load(p: *const f64) -> Self::V;
    /// Store the lanes at `p` (unaligned).
    unsafe fn store(p: *mut f64, v: Self::V);
    /// `a + b` lane by lane.
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    /// `a - b` lane by lane.
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V;
    /// `a * b` lane by lane.
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// No lane moved past its bound.
    unsafe fn none() -> Self::Moved;
    /// `moved` with the lanes where `!(sum <= bound)` set: also where one is NaN, as in the
    /// scalar test.
    unsafe fn mark(moved: Self::Moved, sum: Self::V, bound: Self::V) -> Self::Moved;
    /// Whether any lane is set.
    unsafe fn any(moved: Self::Moved) -> bool;
}

/// `impl Width` for a width whose vectors take the six arithmetic and memory intrinsics named
/// (`$set1`, `$load`, `$store`, `$add`, `$sub`, `$mul`), and the three operations on the moved
/// lanes written out (each with the `unsafe` block its intrinsics need).
macro_rules! width {
    (
        $name:ident, $lanes:expr, $v:ty, $moved:ty,
        [$set1:ident, $load:ident, $store:ident, $add:ident, $sub:ident, $mul:ident],
        none: $none:expr,
        mark: |$m:ident, $sum:ident, $bound:ident| $mark:expr,
        any: |$a:ident| $any:expr $(,)?
    ) => {
        // SAFETY (every method): the trait's contract, the CPU runs the width.
        impl Width for $name {
            const LANES: usize = $lanes;
            type V = $v;
            type Moved = $moved;
            #[inline(always)]
            unsafe fn splat(v: f64) -> $v {
                unsafe { $set1(v) }
            }
            #[inline(always)]
            unsafe fn load(p: *const f64) -> $v {
                unsafe { $load(p) }
            }
            #[inline(always)]
            unsafe fn store(p: *mut f64, v: $v) {
                unsafe { $store(p, v) }
            }
            #[inline(always)]
            unsafe fn add(a: $v, b: $v) -> $v {
                unsafe { $add(a, b) }
            }
            #[inline(always)]
            unsafe fn sub(a: $v, b: $v) -> $v {
                unsafe { $sub(a, b) }
            }
            #[inline(always)]
            unsafe fn mul(a: $v, b: $v) -> $v {
                unsafe { $mul(a, b) }
            }
            #[inline(always)]
            unsafe fn none() -> $moved {
                $none
            }
            #[inline(always)]
            unsafe fn mark($m: $moved, $sum: $v, $bound: $v) -> $moved {
                $mark
            }
            #[inline(always)]
            unsafe fn any($a: $moved) -> bool {
                $any
            }
        }
    };
}

/// AVX2: four discs a vector; the moved lanes a vector mask.
pub(crate) struct Avx2;

width!(
    Avx2, 4, __m256d, __m256d,
    [_mm256_set1_pd, _mm256_loadu_pd, _mm256_storeu_pd, _mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd],
    none: unsafe { _mm256_setzero_pd() },
    mark: |moved, sum, bound| unsafe {
        _mm256_or_pd(moved, _mm256_cmp_pd::<_CMP_NLE_UQ>(sum, bound))
    },
    any: |moved| unsafe { _mm256_movemask_pd(moved) != 0 },
);

/// AVX-512F: eight discs a vector; the moved lanes a bit mask.
pub(super) struct Avx512;

width!(
    Avx512, 8, __m512d, __mmask8,
    [_mm512_set1_pd, _mm512_loadu_pd, _mm512_storeu_pd, _mm512_add_pd, _mm512_sub_pd, _mm512_mul_pd],
    none: 0,
    mark: |moved, sum, bound| moved | unsafe { _mm512_cmp_pd_mask::<_CMP_NLE_UQ>(sum, bound) },
    any: |moved| moved != 0,
);

/// The constants of the corrector and the predictor, broadcast once.
struct Coefficients<W: Width> {
    g0: W::V,
    g1: W::V,
    g3: W::V,
    g4: W::V,
    g5: W::V,
    two: W::V,
    three: W::V,
    four: W::V,
    five: W::V,
    six: W::V,
    ten: W::V,
}

impl<W: Width> Coefficients<W> {
    /// Every constant in every lane.
    ///
    /// # Safety
    /// The CPU runs the width.
    #[inline(always)]
    unsafe fn new() -> Self {
        // SAFETY: the caller's.
        let c = |v| unsafe { W::splat(v) };
        Self {
            g0: c(GEAR6[0]),
            g1: c(GEAR6[1]),
            g3: c(GEAR6[3]),
            g4: c(GEAR6[4]),
            g5: c(GEAR6[5]),
            two: c(2.0),
            three: c(3.0),
            four: c(4.0),
            five: c(5.0),
            six: c(6.0),
            ten: c(10.0),
        }
    }
}

/// The fused pass over the discs `0..L k` of one block along one axis (`L` the width's lanes),
/// for the largest such k (the caller evaluates the rest with the scalar code): per disc, the
/// corrector with the new `r_2` target `f h (+ bias)` (`f` the force per `<m>`,
/// `h = dt^2 / (2 m)` in s^2, the bias in m), the predictor, and the squared move `d^2` from
/// the reference (m^2): kept in `dx2` at the disc's place (`TEST` false, along x), or added to
/// it and tested against the disc's bound (m^2; `TEST` true, along z). Returns the number of
/// discs done and, where `TEST`, whether one of them moved past its bound (or is not finite).
///
/// Panics where a slice is shorter than `r[0]`.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn correct_predict_avx2<const TEST: bool>(block: AxisBlock<'_>) -> (usize, bool) {
    // SAFETY: this function is compiled for AVX2, so the CPU runs it.
    unsafe { correct_predict::<Avx2, TEST>(block) }
}

/// [`correct_predict_avx2`] at the AVX-512F width.
///
/// Panics where a slice is shorter than `r[0]`.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn correct_predict_avx512<const TEST: bool>(block: AxisBlock<'_>) -> (usize, bool) {
    // SAFETY: this function is compiled for AVX-512F, so the CPU runs it.
    unsafe { correct_predict::<Avx512, TEST>(block) }
}

/// [`correct_predict_avx2`] at the width `W`.
///
/// # Safety
/// The CPU runs the width.
#[inline(always)]
unsafe fn correct_predict<W: Width, const TEST: bool>(block: AxisBlock<'_>) -> (usize, bool) {
    let AxisBlock {
        r,
        correct: (f, h, bias),
        reference,
        dx2,
        bound,
    } = block;
    let n = r[0].len();
    let tested = if TEST { bound.len() } else { n };
    let shortest = [f.len(), h.len(), reference.len(), dx2.len(), tested]
        .into_iter()
        .chain(r.iter().map(|a| a.len()))
        .min();
    assert!(
        shortest >= Some(n),
        "a slice of the pass is shorter than its discs"
    );
    let p: [*mut f64; 6] = std::array::from_fn(|k| r[k].as_mut_ptr());
    // The bias chosen here once rather than per vector.
    // SAFETY: the slices' lengths checked above; the caller's width.
    unsafe {
        match bias {
            None => run::<W, TEST, false>(p, (f, h, 0.0), reference, (dx2, bound), n),
            Some(b) => run::<W, TEST, true>(p, (f, h, b), reference, (dx2, bound), n),
        }
    }
}

/// [`correct_predict`] with the kind of move (`TEST`) and whether the target has a bias, over
/// `n` discs; `(dx2, bound)` are the buffer of `dx^2` and the discs' bounds (m^2).
///
/// # Safety
/// The CPU runs the width; every slice and the arrays behind `p` hold at least `n` values.
#[inline(always)]
unsafe fn run<W: Width, const TEST: bool, const BIAS: bool>(
    p: [*mut f64; 6],
    (f, h, bias): (&[f64], &[f64], f64),
    reference: &[f64],
    (dx2, bound): (&mut [f64], &[f64]),
    n: usize,
) -> (usize, bool) {
    // SAFETY: the caller's width.
    let pass = unsafe {
        Pass::<W> {
            c: Coefficients::new(),
            bias: W::splat(bias),
        }
    };
    let whole = n - n % W::LANES;
    let grouped = n - n % (GROUP * W::LANES);
    // SAFETY: the caller's width.
    let mut moved = unsafe { W::none() };
    let mut i = 0;
    // SAFETY (both loops): the vectors read and write `i..i + L G <= n`, in bounds of every
    // slice (the caller's); `p` holds the pointers of the caller's arrays, borrowed mutably by
    // it.
    while i < grouped {
        moved = unsafe {
            pass.vectors::<GROUP, TEST, BIAS>(p, (f, h), reference, (dx2, bound), i, moved)
        };
        i += GROUP * W::LANES;
    }
    while i < whole {
        moved =
            unsafe { pass.vectors::<1, TEST, BIAS>(p, (f, h), reference, (dx2, bound), i, moved) };
        i += W::LANES;
    }
    // SAFETY: the caller's width.
    (whole, unsafe { W::any(moved) })
}

/// The constants of one pass.
struct Pass<W: Width> {
    c: Coefficients<W>,
    /// The bias of the `r_2` target (m; read only where there is one).
    bias: W::V,
}

impl<W: Width> Pass<W> {
    /// The `G` vectors of discs from `i`, each step for every vector before the next step
    /// (loops over `G` that the compiler unrolls); returns `moved` with the lanes that moved
    /// past the bound set.
    ///
    /// # Safety
    /// The CPU runs the width; `i + L G` is at most the length of every slice and of the
    /// arrays behind `p`.
    #[inline(always)]
    unsafe fn vectors<const G: usize, const TEST: bool, const BIAS: bool>(
        &self,
        p: [*mut f64; 6],
        (f, h): (&[f64], &[f64]),
        reference: &[f64],
        (dx2, bound): (&mut [f64], &[f64]),
        i: usize,
        mut moved: W::Moved,
    ) -> W::Moved {
        let c = &self.c;
        let at = |u: usize| i + u * W::LANES;
        // SAFETY: the caller's bounds and CPU.
        unsafe {
            let (add, mul) = (|a, b| W::add(a, b), |a, b| W::mul(a, b));
            let mut v = [[W::splat(0.0); 6]; G];
            let mut target = [W::splat(0.0); G];
            for u in 0..G {
                for k in 0..6 {
                    v[u][k] = W::load(p[k].add(at(u)));
                }
                let t = mul(
                    W::load(f.as_ptr().add(at(u))),
                    W::load(h.as_ptr().add(at(u))),
                );
                target[u] = if BIAS { add(t, self.bias) } else { t };
            }
            // The corrector.
            for u in 0..G {
                let r = &mut v[u];
                let d = W::sub(target[u], r[2]);
                r[0] = add(r[0], mul(c.g0, d));
                r[1] = add(r[1], mul(c.g1, d));
                r[2] = target[u];
                r[3] = add(r[3], mul(c.g3, d));
                r[4] = add(r[4], mul(c.g4, d));
                r[5] = add(r[5], mul(c.g5, d));
            }
            // The predictor, each row from the rows below it before they change.
            for r in v.iter_mut() {
                let sum = add(add(r[1], r[2]), r[3]);
                let sum = add(add(sum, r[4]), r[5]);
                r[0] = add(r[0], sum);
                let sum = add(mul(c.two, r[2]), mul(c.three, r[3]));
                let sum = add(sum, mul(c.four, r[4]));
                let sum = add(sum, mul(c.five, r[5]));
                r[1] = add(r[1], sum);
                let sum = add(mul(c.three, r[3]), mul(c.six, r[4]));
                let sum = add(sum, mul(c.ten, r[5]));
                r[2] = add(r[2], sum);
                let sum = add(mul(c.four, r[4]), mul(c.ten, r[5]));
                r[3] = add(r[3], sum);
                r[4] = add(r[4], mul(c.five, r[5]));
            }
            for (u, values) in v.iter().enumerate() {
                for (k, value) in values.iter().enumerate() {
                    W::store(p[k].add(at(u)), *value);
                }
                let d = W::sub(values[0], W::load(reference.as_ptr().add(at(u))));
                let d2 = mul(d, d);
                let buffer = dx2.as_mut_ptr().add(at(u));
                if TEST {
                    let sum = add(W::load(buffer), d2);
                    moved = W::mark(moved, sum, W::load(bound.as_ptr().add(at(u))));
                } else {
                    W::store(buffer, d2);
                }
            }
        }
        moved
    }
}
