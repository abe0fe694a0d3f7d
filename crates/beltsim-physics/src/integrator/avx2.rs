//! The Gear 6-value corrector of one step fused with the predictor of the next, along one axis,
//! in explicit AVX2 vectors, two vectors of discs at a time, their operations interleaved.
//!
//! Compiled from the scalar loop, each vector of four discs waits on its chains of additions
//! (the predictor's first row adds six values one after the other, after the corrector's
//! product): one vector at a time, the core has little else to do meanwhile. With two, it
//! works on one while the other waits. Each kind of move (kept along x, tested along z: a const
//! parameter from the caller) and of target (with gravity's bias along z, none along x: chosen
//! once per call) has a loop of its own: a loop that chose per vector kept the branches and
//! spilled a register to the stack.
//! Every lane does the scalar code's operations ([`super::correct_one`], [`super::predict_one`])
//! in its order, separate multiplies and adds, so the same bits.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use super::GEAR6;
use crate::simd::avx2::LANES;

/// Vectors of discs in flight.
const GROUP: usize = 2;

/// The constants of the corrector and the predictor, broadcast once.
struct Coefficients {
    g0: __m256d,
    g1: __m256d,
    g3: __m256d,
    g4: __m256d,
    g5: __m256d,
    two: __m256d,
    three: __m256d,
    four: __m256d,
    five: __m256d,
    six: __m256d,
    ten: __m256d,
}

impl Coefficients {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn new() -> Self {
        let c = _mm256_set1_pd;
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

/// The fused pass over the discs `0..4 k` of one block along one axis, for the largest such k
/// (the caller evaluates the rest with the scalar code): per disc, the corrector with the new
/// `r_2` target `f h (+ bias)` (`f` the force per `<m>`, `h = dt^2 / (2 m)` in s^2, the bias
/// in m), the predictor, and the squared move `d^2` from `reference` (m^2): kept in `dx2` at
/// the disc's place (`TEST` false, along x), or added to it and tested against the disc's
/// `bound` (m^2; `TEST` true, along z). Returns the number of discs done and, where `TEST`,
/// whether one of them moved past its bound (or is not finite).
///
/// Panics where a slice is shorter than `r[0]`.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn correct_predict<const TEST: bool>(
    r: [&mut [f64]; 6],
    (f, h, bias): (&[f64], &[f64], Option<f64>),
    reference: &[f64],
    dx2: &mut [f64],
    bound: &[f64],
) -> (usize, bool) {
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
    // SAFETY: the slices' lengths checked above; the CPU runs AVX2 (this function is compiled
    // for it).
    unsafe {
        match bias {
            None => run::<TEST, false>(p, (f, h, 0.0), reference, (dx2, bound), n),
            Some(b) => run::<TEST, true>(p, (f, h, b), reference, (dx2, bound), n),
        }
    }
}

/// [`correct_predict`] with the kind of move (`TEST`) and whether the target has a bias, over
/// `n` discs; `drift` is the buffer of `dx^2` and the discs' bounds (m^2).
///
/// # Safety
/// The CPU runs AVX2; every slice and the arrays behind `p` hold at least `n` values.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn run<const TEST: bool, const BIAS: bool>(
    p: [*mut f64; 6],
    (f, h, bias): (&[f64], &[f64], f64),
    reference: &[f64],
    (dx2, bound): (&mut [f64], &[f64]),
    n: usize,
) -> (usize, bool) {
    let pass = Pass {
        c: Coefficients::new(),
        bias: _mm256_set1_pd(bias),
    };
    let whole = n - n % LANES;
    let grouped = n - n % (GROUP * LANES);
    let mut moved = _mm256_setzero_pd();
    let mut i = 0;
    // SAFETY (both loops): the vectors read and write `i..i + 4 G <= n`, in bounds of every
    // slice (the caller's); `p` holds the pointers of the caller's arrays, borrowed mutably by
    // it.
    while i < grouped {
        moved = unsafe {
            pass.vectors::<GROUP, TEST, BIAS>(p, (f, h), reference, (dx2, bound), i, moved)
        };
        i += GROUP * LANES;
    }
    while i < whole {
        moved =
            unsafe { pass.vectors::<1, TEST, BIAS>(p, (f, h), reference, (dx2, bound), i, moved) };
        i += LANES;
    }
    (whole, _mm256_movemask_pd(moved) != 0)
}

/// The constants of one pass.
struct Pass {
    c: Coefficients,
    /// The bias of the `r_2` target (m; read only where there is one).
    bias: __m256d,
}

impl Pass {
    /// The `G` vectors of discs from `i`, each step for every vector before the next step
    /// (loops over `G` that the compiler unrolls); returns `moved` with the lanes that moved
    /// past the bound set.
    ///
    /// # Safety
    /// The CPU runs AVX2 (this is inlined into [`correct_predict`], compiled for it);
    /// `i + 4 G` is at most the length of every slice and of the arrays behind `p`.
    #[inline(always)]
    unsafe fn vectors<const G: usize, const TEST: bool, const BIAS: bool>(
        &self,
        p: [*mut f64; 6],
        (f, h): (&[f64], &[f64]),
        reference: &[f64],
        (dx2, bound): (&mut [f64], &[f64]),
        i: usize,
        mut moved: __m256d,
    ) -> __m256d {
        let c = &self.c;
        let at = |u: usize| i + u * LANES;
        // SAFETY: the caller's bounds and CPU.
        unsafe {
            let mut v = [[_mm256_setzero_pd(); 6]; G];
            let mut target = [_mm256_setzero_pd(); G];
            for u in 0..G {
                for k in 0..6 {
                    v[u][k] = _mm256_loadu_pd(p[k].add(at(u)));
                }
                let t = _mm256_mul_pd(
                    _mm256_loadu_pd(f.as_ptr().add(at(u))),
                    _mm256_loadu_pd(h.as_ptr().add(at(u))),
                );
                target[u] = if BIAS { _mm256_add_pd(t, self.bias) } else { t };
            }
            // The corrector.
            for u in 0..G {
                let r = &mut v[u];
                let d = _mm256_sub_pd(target[u], r[2]);
                r[0] = _mm256_add_pd(r[0], _mm256_mul_pd(c.g0, d));
                r[1] = _mm256_add_pd(r[1], _mm256_mul_pd(c.g1, d));
                r[2] = target[u];
                r[3] = _mm256_add_pd(r[3], _mm256_mul_pd(c.g3, d));
                r[4] = _mm256_add_pd(r[4], _mm256_mul_pd(c.g4, d));
                r[5] = _mm256_add_pd(r[5], _mm256_mul_pd(c.g5, d));
            }
            // The predictor, each row from the rows below it before they change.
            for r in v.iter_mut() {
                let sum = _mm256_add_pd(_mm256_add_pd(r[1], r[2]), r[3]);
                let sum = _mm256_add_pd(_mm256_add_pd(sum, r[4]), r[5]);
                r[0] = _mm256_add_pd(r[0], sum);
                let sum = _mm256_add_pd(_mm256_mul_pd(c.two, r[2]), _mm256_mul_pd(c.three, r[3]));
                let sum = _mm256_add_pd(sum, _mm256_mul_pd(c.four, r[4]));
                let sum = _mm256_add_pd(sum, _mm256_mul_pd(c.five, r[5]));
                r[1] = _mm256_add_pd(r[1], sum);
                let sum = _mm256_add_pd(_mm256_mul_pd(c.three, r[3]), _mm256_mul_pd(c.six, r[4]));
                let sum = _mm256_add_pd(sum, _mm256_mul_pd(c.ten, r[5]));
                r[2] = _mm256_add_pd(r[2], sum);
                let sum = _mm256_add_pd(_mm256_mul_pd(c.four, r[4]), _mm256_mul_pd(c.ten, r[5]));
                r[3] = _mm256_add_pd(r[3], sum);
                r[4] = _mm256_add_pd(r[4], _mm256_mul_pd(c.five, r[5]));
            }
            for (u, values) in v.iter().enumerate() {
                for (k, value) in values.iter().enumerate() {
                    _mm256_storeu_pd(p[k].add(at(u)), *value);
                }
                let d = _mm256_sub_pd(values[0], _mm256_loadu_pd(reference.as_ptr().add(at(u))));
                let d2 = _mm256_mul_pd(d, d);
                let buffer = dx2.as_mut_ptr().add(at(u));
                if TEST {
                    let sum = _mm256_add_pd(_mm256_loadu_pd(buffer), d2);
                    // `!(sum <= bound)`: also true for NaN, as in the scalar test.
                    let b = _mm256_loadu_pd(bound.as_ptr().add(at(u)));
                    let past = _mm256_cmp_pd::<_CMP_NLE_UQ>(sum, b);
                    moved = _mm256_or_pd(moved, past);
                } else {
                    _mm256_storeu_pd(buffer, d2);
                }
            }
        }
        moved
    }
}
