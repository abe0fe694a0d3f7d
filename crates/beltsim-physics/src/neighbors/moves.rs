//! The test of the list's validity on the discs' moves since its build, each disc with a skin
//! of its own (see [`Moves`]).

/// The test of [`super::VerletList::holds_after_moves`] on the discs' moves `u_i = (ux, uz)`
/// since a build, each disc with its own skin `s_i`. A pair the build left out was at least
/// `r_i + r_j + s_i + s_j` apart then, so it cannot touch while `|u_i - u_j| <= s_i + s_j`:
/// a move the whole bed shares (its flight, its bounce with the belt, its transport) spends no
/// skin, and a fast disc given a wide skin at the build spends its own. Two moves `D` apart
/// differ by at least `D cos(pi/8)` along one of the four directions `e` (x, z and the two
/// diagonals), so where along each `max_i (e.u_i - s_i cos(pi/8)) <= min_j (e.u_j + s_j
/// cos(pi/8))`, every pair has `|u_i - u_j| <= s_i + s_j`. The diagonals are kept unscaled
/// (`ux + uz` and `ux - uz`, `sqrt 2` times `e.u`), their skins scaled by `sqrt 2` instead.
/// Every operation but these sums, differences and products is exact, and they are done the
/// same way at every width; so is the answer. The margin of 1e-12 on `cos(pi/8)` is far
/// above their rounding.
#[derive(Clone, Copy, Debug)]
pub(super) struct Moves {
    /// The least of `p + s c` for `p` in `ux`, `uz`, `ux + uz`, `ux - uz` (m), `c` the
    /// direction's [`SLACK`].
    pub(super) lo: [f64; 4],
    /// The greatest of `p - s c` (m).
    pub(super) hi: [f64; 4],
    /// A sum of `(ux + uz) - (ux + uz)`: 0 while every move is finite, NaN from the first
    /// that is not.
    pub(super) finite: f64,
}

/// The skin's share along x and z, `cos(pi/8)` less a margin of 1e-12 for rounding, and along
/// the unscaled diagonals, `sqrt 2` times that.
pub(super) const SLACK: [f64; 2] = [
    0.923_879_532_511_286_7 * (1.0 - 1e-12),
    std::f64::consts::SQRT_2 * 0.923_879_532_511_286_7 * (1.0 - 1e-12),
];

impl Moves {
    /// No move yet, or where `fixed` is the skin of a fixed body, that body's move (none).
    pub(super) fn new(fixed: Option<f64>) -> Self {
        match fixed {
            Some(s) => {
                let (a, d) = (s * SLACK[0], s * SLACK[1]);
                Self {
                    lo: [a, a, d, d],
                    hi: [-a, -a, -d, -d],
                    finite: 0.0,
                }
            }
            None => Self {
                lo: [f64::INFINITY; 4],
                hi: [f64::NEG_INFINITY; 4],
                finite: 0.0,
            },
        }
    }

    /// Count the move `(ux, uz)` (m) of a disc of skin `s` (m).
    #[inline(always)]
    pub(super) fn take(&mut self, ux: f64, uz: f64, s: f64) {
        let sum = ux + uz;
        let p = [ux, uz, sum, ux - uz];
        let (a, d) = (s * SLACK[0], s * SLACK[1]);
        let slack = [a, a, d, d];
        for (k, v) in p.into_iter().enumerate() {
            self.widen(k, v + slack[k], v - slack[k]);
        }
        self.finite += zero_if_finite(sum);
    }

    /// Widen the extent along direction `k` to take in `lo` and `hi` (m), as `minpd` and
    /// `maxpd` do (`a < b ? a : b`), so that the explicit loop, which folds its lanes by this,
    /// agrees.
    #[inline(always)]
    pub(super) fn widen(&mut self, k: usize, lo: f64, hi: f64) {
        self.lo[k] = if lo < self.lo[k] { lo } else { self.lo[k] };
        self.hi[k] = if hi > self.hi[k] { hi } else { self.hi[k] };
    }

    /// Whether every move is finite and no pair's moves differ by more than the sum of its
    /// skins.
    pub(super) fn within(&self) -> bool {
        // A NaN `finite` or bound compares false.
        self.finite == 0.0 && (0..4).all(|k| self.hi[k] <= self.lo[k])
    }
}

/// `v - v`: 0 where `v` is finite, NaN where it is not.
#[inline(always)]
#[allow(clippy::eq_op)]
fn zero_if_finite(v: f64) -> f64 {
    v - v
}
