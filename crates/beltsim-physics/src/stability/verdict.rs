//! A cheap verdict on one step's stability, for the points where it is clear.
//!
//! A stability bound marches hundreds of points along a ray and bisects its edge, and the QR
//! iterations of a real Schur form cost about 5 us a point. Most of the points lie far inside
//! the region, or just past its edge, where a test of the characteristic polynomial settles
//! the question at about a sixth of the cost: the polynomial by Faddeev and LeVerrier's recurrence
//! (n products of n x n matrices), then the Schur-Cohn test of its roots against the circle of
//! radius `1 + RHO_TOL`. Where any of the test's reflection coefficients comes within
//! [`MARGIN`] of modulus 1 (a root near that circle, or a polynomial the test cannot read
//! safely), it gives no verdict and the QR decides, as it did alone. A test in
//! `stability/tests.rs` checks that the verdicts are the QR's and the bounds its bits.

/// How far from modulus 1 a reflection coefficient must be for a verdict (dimensionless). The
/// recurrence and the test round at about 1e-14 on these small matrices; a root at relative
/// distance `d` from the circle moves the nearest coefficient by about `d`.
const MARGIN: f64 = 1e-6;

/// `Some(true)` when every eigenvalue of the `n x n` matrix `m` (`n` of 3, 5, 6; row-major in the
/// leading block) lies clearly inside the circle of radius `radius`, `Some(false)` when one lies
/// clearly outside, `None` when it is close (or the numbers are not finite).
///
/// `neutral` deflates the eigenvalue 1 that the map is known to have (the position mode under
/// pure damping, which sits on the unit circle and so within `RHO_TOL` of the test's circle):
/// the polynomial is divided by `lambda - 1`, and where the remainder is not negligible there is
/// no verdict.
pub(super) fn verdict(m: &[[f64; 6]; 6], n: usize, radius: f64, neutral: bool) -> Option<bool> {
    let mut c = characteristic(m, n)?;
    let mut degree = n;
    if neutral {
        // Synthetic division by (lambda - 1): c = (lambda - 1) q + remainder.
        let mut q = [0.0; 7];
        let mut carry = 0.0;
        for k in (0..=degree).rev() {
            let v = c[k] + carry;
            if k == 0 {
                let scale: f64 = c[..=degree].iter().map(|x| x.abs()).sum();
                if !(v.abs() <= 1e-12 * scale) {
                    return None;
                }
            } else {
                q[k - 1] = v;
                carry = v;
            }
        }
        c = q;
        degree -= 1;
    }
    schur_cohn(c, degree, radius)
}

/// Coefficients `c[0..=n]` of `det(lambda I - m) = sum c_k lambda^k` (`c[n] = 1`) of the
/// leading `n x n` block, for the schemes' sizes 3, 5 and 6 (`None` for any other).
fn characteristic(m: &[[f64; 6]; 6], n: usize) -> Option<[f64; 7]> {
    match n {
        6 => Some(characteristic_of::<6>(m)),
        5 => Some(characteristic_of::<5>(m)),
        3 => Some(characteristic_of::<3>(m)),
        _ => None,
    }
}

/// [`characteristic`] of a block of the fixed size `N` (the loops unrolled), by the
/// Faddeev-LeVerrier recurrence: `M_1 = I`, `c_{N-k} = -tr(m M_k) / k`,
/// `M_{k+1} = m M_k + c_{N-k} I`.
#[inline]
fn characteristic_of<const N: usize>(m: &[[f64; 6]; 6]) -> [f64; 7] {
    let mut a = [[0.0; N]; N];
    for (i, row) in a.iter_mut().enumerate() {
        row.copy_from_slice(&m[i][..N]);
    }
    let mut c = [0.0; 7];
    c[N] = 1.0;
    let mut mk = [[0.0; N]; N];
    for (i, row) in mk.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for k in 1..=N {
        let mut am = [[0.0; N]; N];
        for (am_row, a_row) in am.iter_mut().zip(&a) {
            for (&a_il, mk_row) in a_row.iter().zip(&mk) {
                for (v, &b) in am_row.iter_mut().zip(mk_row) {
                    *v += a_il * b;
                }
            }
        }
        let mut trace = 0.0;
        for (i, row) in am.iter().enumerate() {
            trace += row[i];
        }
        c[N - k] = -trace / k as f64;
        for (i, row) in am.iter_mut().enumerate() {
            row[i] += c[N - k];
        }
        mk = am;
    }
    c
}

/// The Schur-Cohn test of `sum a_k lambda^k` (degree `n`) against the circle `|lambda| =
/// radius`, on `p(z) = a(radius z)` against the unit circle: with `g = p_0 / p_m`, all roots
/// of `p` lie inside iff `|g| < 1` and all roots of `p'_k = p_{k+1} - g p_{m-1-k}` (degree
/// `m - 1`) do. A coefficient with `|g| > 1` after ones with `|g| < 1` means a root outside.
fn schur_cohn(mut p: [f64; 7], n: usize, radius: f64) -> Option<bool> {
    let mut scale = 1.0;
    for v in p.iter_mut().take(n + 1) {
        *v *= scale;
        scale *= radius;
    }
    for m in (1..=n).rev() {
        let g = p[0] / p[m];
        if !g.is_finite() {
            return None;
        }
        if g.abs() > 1.0 + MARGIN {
            return Some(false);
        }
        if g.abs() >= 1.0 - MARGIN {
            return None;
        }
        let mut next = [0.0; 7];
        for k in 0..m {
            next[k] = p[k + 1] - g * p[m - 1 - k];
        }
        p = next;
    }
    Some(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diagonal(values: &[f64]) -> [[f64; 6]; 6] {
        let mut m = [[0.0; 6]; 6];
        for (i, &v) in values.iter().enumerate() {
            m[i][i] = v;
        }
        m
    }

    #[test]
    fn characteristic_polynomial_of_a_known_matrix() {
        // Companion-like check: diag(1, 2, 3) has (l - 1)(l - 2)(l - 3) = l^3 - 6l^2 + 11l - 6.
        let mut m = diagonal(&[1.0, 2.0, 3.0]);
        // An upper entry does not change the eigenvalues.
        m[0][2] = 7.0;
        let c = characteristic(&m, 3).expect("size 3");
        for (got, want) in c.iter().zip([-6.0, 11.0, -6.0, 1.0]) {
            assert!((got - want).abs() < 1e-12, "{c:?}");
        }
    }

    #[test]
    fn verdicts_on_eigenvalues_in_and_out_and_on_the_circle() {
        // A rotation by 0.3 rad scaled by s: eigenvalues s e^{+-0.3i}.
        let rot = |s: f64, extra: f64| {
            let mut m = [[0.0; 6]; 6];
            let (c, sn) = (0.3f64.cos() * s, 0.3f64.sin() * s);
            m[0] = [c, -sn, 0.0, 0.0, 0.0, 0.0];
            m[1] = [sn, c, 0.0, 0.0, 0.0, 0.0];
            m[2][2] = extra;
            m
        };
        assert_eq!(verdict(&rot(0.9, 0.5), 3, 1.0, false), Some(true));
        assert_eq!(verdict(&rot(1.1, 0.5), 3, 1.0, false), Some(false));
        assert_eq!(verdict(&rot(0.9, -1.2), 3, 1.0, false), Some(false));
        assert_eq!(verdict(&rot(1.0, 0.5), 3, 1.0, false), None);
        // The neutral eigenvalue 1 deflated: the rest decides.
        assert_eq!(verdict(&rot(0.9, 1.0), 3, 1.0 + 1e-9, true), Some(true));
        assert_eq!(verdict(&rot(1.2, 1.0), 3, 1.0 + 1e-9, true), Some(false));
        // Without an eigenvalue 1, the deflation refuses.
        assert_eq!(verdict(&rot(0.9, 0.5), 3, 1.0 + 1e-9, true), None);
    }
}
