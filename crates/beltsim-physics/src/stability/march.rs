//! The search for a ray's stability bound ([`super::max_stable_dt`]): the march's grid, the
//! galloping search over it, the march point by point (the reference, for the tests) and the
//! bisection both end with.

/// The march's grid along the ray `(w, gamma)`: from `rate dt = 1e-2` (far inside every
/// scheme's region: the narrowest bound, Gear 6 under pure damping, is 0.17) in 1% steps, each
/// the one before times 1.01, up to the first at or past `rate dt = 20`; empty for a ray of
/// rate 0.
fn march_grid(w: f64, gamma: f64) -> Vec<f64> {
    let rate = w.max(gamma);
    if rate <= 0.0 {
        return Vec::new();
    }
    let limit = 20.0 / rate;
    let mut x = 1e-2 / rate;
    let mut grid = vec![x];
    while x < limit {
        x *= 1.01;
        grid.push(x);
    }
    grid
}

/// The bound the march of [`march_grid`] gives with the test `stable(dt)`, found by a galloping
/// search: where the steps are stable up to a bound and unstable past it (what the bound
/// means), the first unstable point of the grid is found with about 20 tests instead of one
/// per point (345 to the bound of Gear 6, 530 to Verlet's); then [`bisect`] as the march does.
/// The grid's first point is taken as stable and not tested; its last, at or past the limit,
/// is tested, and returned where stable. The march one point after the other
/// ([`march_bound`]) gives the same bits (a test compares them on many rays).
pub(super) fn gallop_bound(w: f64, gamma: f64, stable: impl Fn(f64) -> bool) -> f64 {
    let grid = march_grid(w, gamma);
    let Some(last) = grid.len().checked_sub(1) else {
        return f64::INFINITY;
    };
    if last == 0 {
        return grid[0];
    }
    // `lo` is stable (the start, or tested); `hi` the point tested next, and after the gallop
    // the first unstable point found.
    let (mut lo, mut hi) = (0, 1);
    while stable(grid[hi]) {
        lo = hi;
        if hi == last {
            return grid[last];
        }
        hi = (2 * hi).min(last);
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if stable(grid[mid]) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if hi == last {
        return grid[last - 1];
    }
    bisect(grid[hi - 1], grid[hi], stable)
}

/// [`super::max_stable_dt`] by the march one grid point after the other, each tested in
/// turn: the reference of [`gallop_bound`].
#[cfg(test)]
pub(super) fn march_bound(w: f64, gamma: f64, stable: impl Fn(f64) -> bool) -> f64 {
    let grid = march_grid(w, gamma);
    if grid.is_empty() {
        return f64::INFINITY;
    }
    for k in 1..grid.len() {
        if !stable(grid[k]) {
            if k == grid.len() - 1 {
                return grid[k - 1];
            }
            return bisect(grid[k - 1], grid[k], stable);
        }
    }
    grid[grid.len() - 1]
}

/// How close the bisection brings its ends before it stops, relative to the stable one: the
/// bound is found to this fraction of itself. Past its edge the spectral radius grows in
/// proportion to the step, so [`super::RHO_TOL`], the width that "stable" allows above a radius
/// of 1, places the bound to about 1e-9 of itself; bisecting on to adjacent numbers (about 47
/// halvings from the grid's 1% instead of 27) spent its last 20 where only the QR can tell,
/// two thirds of a scene's analysis.
pub(super) const BISECT_TOL: f64 = 1e-10;

/// Bisect between `lo` (stable) and `hi` (not) until they are within [`BISECT_TOL`] of `lo`
/// (or adjacent numbers, or 60 times); returns the stable end.
fn bisect(mut lo: f64, mut hi: f64, stable: impl Fn(f64) -> bool) -> f64 {
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if mid == lo || mid == hi || hi - lo <= BISECT_TOL * lo {
            // Close enough, or adjacent numbers (the rest of the 60 halvings would leave `lo`
            // as it is).
            break;
        }
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}
