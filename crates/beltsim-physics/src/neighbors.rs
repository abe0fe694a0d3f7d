//! Verlet neighbour list with a skin of each disc's own, built from a cell list, periodic in x.
//!
//! At a build every disc gets a skin `s_i` (m; [`VerletList::build_with_skins`]: the simulation
//! gives the discs that move fast relative to the bed the wider ones), and the list holds every
//! pair closer than `r_i + r_j + s_i + s_j` and every disc closer than `r_i + s_i + r_o + s_o`
//! to the obstacle's nearest image. It stays valid while no pair's moves since the build differ
//! by more than the sum of its skins (the obstacle's move is none): the step loop tests first
//! whether some disc has moved by its skin, and only then the moves relative to one another
//! ([`VerletList::holds_after_moves`]), which a move the whole bed shares does not spend. The
//! build is O(N): discs are binned into cells of side at least `d_max + skin` (`skin` the
//! largest pair skin), stored column by column (x periodic, z clamped into a bounded number of
//! rows so that a runaway disc cannot blow up the grid), and each cell is paired with half of
//! its neighbours. Column-major order keeps the discs of a thin, wide bed that sit above one
//! another close in memory once the simulation re-sorts them into cell order.

use serde::{Deserialize, Serialize};

use crate::column::Column;
use crate::forces::WIDE_EXTRA;
use crate::math::min_image;
use crate::vectors::Vectors;
use moves::Moves;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod moves;

/// The pair search's code, a const parameter of [`Search::cells`]: the scalar loop, or the
/// explicit AVX2 or AVX-512F loop.
const SCALAR: u8 = 0;
/// See [`SCALAR`].
#[cfg(target_arch = "x86_64")]
const AVX2: u8 = 1;
/// See [`SCALAR`].
#[cfg(target_arch = "x86_64")]
const AVX512: u8 = 2;

/// Pairs and obstacle candidates valid until a disc moves by half the skin.
///
/// Serialised with a run's checkpoint: the pairs' order is the order in which forces are
/// summed, so a continued run needs this very list to give the same bits. The cell arrays are
/// scratch of the build and are not kept.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct VerletList {
    /// First disc of each pair.
    pub pair_i: Column<u32>,
    /// Second disc of each pair.
    pub pair_j: Column<u32>,
    /// `r_i + r_j` of each pair (m): the contact distance, read with the pair instead of from
    /// two scattered radii.
    pub pair_sum: Column,
    /// `m_i m_j / (m_i + m_j)` of each pair (in `<m>`): the pair's reduced mass, computed once
    /// per build instead of once per step.
    pub pair_meff: Column,
    /// Discs near the obstacle.
    pub near_obstacle: Column<u32>,
    /// Discs in cell order after the last build (a locality-improving permutation).
    pub order: Column<u32>,
    /// x of every disc at the last build (m).
    pub x_ref: Column,
    /// z of every disc at the last build (m).
    pub z_ref: Column,
    /// Every disc's own skin at the last build (m): the pair (i, j) is listed within
    /// `r_i + r_j + s_i + s_j`, and the list holds while each disc's move, less a move common
    /// to all, stays within its skin ([`VerletList::holds_after_moves`]).
    pub skin_of: Column,
    /// `s_i^2` of every disc (m^2), the bound of the step loop's per-disc test of the moves.
    #[serde(skip)]
    pub drift_sq: Column,
    /// Cell of every disc at the last build (column-major index).
    #[serde(skip)]
    cell_of: Column<u32>,
    /// Start of every cell's discs in `order`, and one past the last cell's.
    #[serde(skip)]
    cell_start: Column<u32>,
    /// Fill cursor of every cell during the counting sort.
    #[serde(skip)]
    cell_fill: Column<u32>,
    /// x, z and radius of the discs in `order` during a build (m): the pair search reads them
    /// contiguously instead of through `order`.
    #[serde(skip)]
    sorted: SortedDiscs,
    /// Scratch of the force loop's explicit pair loops ([`crate::forces::evaluate`]'s `wide`): one
    /// entry per pair and [`WIDE_EXTRA`] more.
    #[serde(skip)]
    pub(crate) touching: Column<u32>,
    /// Number of builds so far.
    pub builds: u64,
}

/// Geometry the list needs.
#[derive(Clone, Copy, Debug)]
pub struct ListGeometry {
    /// Periodic width (m).
    pub width: f64,
    /// Largest pair skin (m): twice the largest skin of a disc; sizes the cells.
    pub skin: f64,
    /// Largest disc diameter (m).
    pub d_max: f64,
    /// Obstacle centre and radius (m), if any.
    pub obstacle: Option<(f64, f64, f64)>,
}

impl ListGeometry {
    /// The skin of the obstacle (m), half of the largest pair skin: a disc is listed near it
    /// within `r_i + s_i + r_o + s_o`, and the list's test of the moves counts the obstacle's
    /// (none) with this skin.
    pub fn obstacle_skin(&self) -> f64 {
        0.5 * self.skin
    }
}

impl VerletList {
    /// An empty list with room for `n` discs.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            pair_i: Column::with_capacity(8 * n),
            pair_j: Column::with_capacity(8 * n),
            pair_sum: Column::with_capacity(8 * n),
            pair_meff: Column::with_capacity(8 * n),
            near_obstacle: Column::with_capacity(n.min(1024)),
            order: Column::with_capacity(n),
            x_ref: Column::with_capacity(n),
            z_ref: Column::with_capacity(n),
            skin_of: Column::with_capacity(n),
            drift_sq: Column::with_capacity(n),
            cell_of: Column::with_capacity(n),
            cell_start: Column::with_capacity(4 * n + 64),
            cell_fill: Column::with_capacity(4 * n + 64),
            sorted: SortedDiscs {
                x: Column::with_capacity(n),
                z: Column::with_capacity(n),
                r: Column::with_capacity(n),
            },
            touching: Column::with_capacity(8 * n),
            builds: 0,
        }
    }

    /// Give a list read back from a checkpoint the room of [`Self::with_capacity`] (so that
    /// the step loop does not allocate after a restart), and check that it fits `n` discs:
    /// every index in range and a reference position for each disc.
    pub fn restored(mut self, n: usize) -> Option<Self> {
        let in_range = |v: &[u32]| v.iter().all(|&i| (i as usize) < n);
        let pairs = self.pair_i.len();
        let fits = self.pair_j.len() == pairs
            && self.pair_sum.len() == pairs
            && self.pair_meff.len() == pairs
            && in_range(&self.pair_i)
            && in_range(&self.pair_j)
            && in_range(&self.near_obstacle)
            && in_range(&self.order)
            && self.x_ref.len() == n
            && self.z_ref.len() == n
            && self.skin_of.len() == n
            && self.skin_of.iter().all(|s| s.is_finite() && *s >= 0.0);
        if !fits {
            return None;
        }
        let room = Self::with_capacity(n);
        for (v, r) in [
            (&mut self.pair_i, &room.pair_i),
            (&mut self.pair_j, &room.pair_j),
            (&mut self.near_obstacle, &room.near_obstacle),
            (&mut self.order, &room.order),
            (&mut self.cell_of, &room.cell_of),
            (&mut self.cell_start, &room.cell_start),
            (&mut self.cell_fill, &room.cell_fill),
            (&mut self.touching, &room.touching),
        ] {
            v.reserve(r.capacity().saturating_sub(v.len()));
        }
        for (v, r) in [
            (&mut self.pair_sum, &room.pair_sum),
            (&mut self.pair_meff, &room.pair_meff),
            (&mut self.sorted.x, &room.sorted.x),
            (&mut self.sorted.z, &room.sorted.z),
            (&mut self.sorted.r, &room.sorted.r),
            (&mut self.skin_of, &room.skin_of),
            (&mut self.drift_sq, &room.drift_sq),
        ] {
            v.reserve(r.capacity().saturating_sub(v.len()));
        }
        self.set_drift_bounds();
        self.touching.resize(pairs + WIDE_EXTRA, 0);
        Some(self)
    }

    /// [`Self::drift_sq`] from [`Self::skin_of`]: each disc's bound of the step loop's per-disc
    /// test, squared once per build rather than once per step.
    fn set_drift_bounds(&mut self) {
        self.drift_sq.clear();
        self.drift_sq.extend(self.skin_of.iter().map(|s| s * s));
    }

    /// Whether the list still holds every pair that can touch, judged by how far the discs at
    /// `(x, z)` (m) moved from the build's positions relative to one another, each against its
    /// own skin (`neighbors/moves.rs`): the step loop asks where a disc has moved by its skin,
    /// and rebuilds only where the answer is no. `fixed`, the skin of a fixed obstacle whose
    /// nearby discs the list holds ([`ListGeometry::obstacle_skin`]), counts the obstacle's
    /// move, none, among them. False where a move is not finite, or the list has no reference
    /// or skin for each disc. `vectors` picks the loop (the explicit AVX2 loop at AVX2 and
    /// AVX-512 where the CPU runs them): every width gives the same answer.
    #[inline(always)]
    pub fn holds_after_moves(
        &self,
        (x, z): (&[f64], &[f64]),
        fixed: Option<f64>,
        vectors: Vectors,
    ) -> bool {
        let n = x.len();
        let skins = &self.skin_of[..];
        if z.len() != n || self.x_ref.len() != n || self.z_ref.len() != n || skins.len() != n {
            return false;
        }
        let mut m = Moves::new(fixed);
        let refs = (&self.x_ref[..], &self.z_ref[..]);
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        let done = if vectors > Vectors::Baseline && vectors.runs() {
            // SAFETY: the CPU runs AVX2 (`runs`: `Vectors::detect` gives a width past the
            // baseline only where it has AVX2).
            unsafe { m.take_avx2((x, z), refs, skins) }
        } else {
            0
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = {
            let _ = vectors;
            0
        };
        for i in done..n {
            m.take(x[i] - refs.0[i], z[i] - refs.1[i], skins[i]);
        }
        m.within()
    }

    /// Build the list for discs at `(x, z)` (m) with radii `radius` (m) and masses `mass` (in
    /// `<m>`). `x` must already be wrapped into `[0, width)`.
    pub fn build(&mut self, x: &[f64], z: &[f64], radius: &[f64], mass: &[f64], g: &ListGeometry) {
        self.build_with(x, z, radius, mass, g, Vectors::Baseline);
    }

    /// [`Self::build`], with the pair search in explicit vectors of the width `vectors` where
    /// it is AVX2 or AVX-512 and the CPU runs it (the same list to the bit); the scalar search
    /// otherwise.
    pub fn build_with(
        &mut self,
        x: &[f64],
        z: &[f64],
        radius: &[f64],
        mass: &[f64],
        g: &ListGeometry,
        vectors: Vectors,
    ) {
        self.build_with_skins(x, z, radius, mass, None, g, vectors);
    }

    /// [`Self::build_with`], each disc with its own skin `skins[i]` (m, taken into
    /// `[0, g.skin / 2]`), or where that is `None` half of `g.skin` for every disc (the pair
    /// skin `g.skin`); the obstacle's is [`ListGeometry::obstacle_skin`]. Panics where `skins`
    /// is shorter than `x`.
    #[allow(clippy::too_many_arguments)]
    pub fn build_with_skins(
        &mut self,
        x: &[f64],
        z: &[f64],
        radius: &[f64],
        mass: &[f64],
        skins: Option<&[f64]>,
        g: &ListGeometry,
        vectors: Vectors,
    ) {
        let n = x.len();
        self.builds += 1;
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.z_ref.clear();
        self.z_ref.extend_from_slice(z);
        let half_skin = 0.5 * g.skin;
        self.skin_of.clear();
        match skins {
            // `max` and `min` take the number where the other is NaN: a NaN skin is 0.
            Some(s) => self
                .skin_of
                .extend(s[..n].iter().map(|v| v.max(0.0).min(half_skin))),
            None => self.skin_of.resize(n, half_skin),
        }
        self.set_drift_bounds();
        let last_pairs = self.pair_i.len();
        self.pair_i.clear();
        self.pair_j.clear();
        self.pair_sum.clear();
        self.pair_meff.clear();
        self.near_obstacle.clear();
        self.order.clear();
        let half_width = 0.5 * g.width;
        let min_cell_side = g.d_max + g.skin;
        let columns = (g.width / min_cell_side).floor() as usize;

        if let Some((xo, zo, ro)) = g.obstacle {
            let obstacle_reach = ro + g.obstacle_skin();
            for i in 0..n {
                let dx = min_image(xo - x[i], g.width, half_width);
                let dz = zo - z[i];
                let c = (radius[i] + self.skin_of[i]) + obstacle_reach;
                if dx * dx + dz * dz < c * c {
                    self.near_obstacle.push(i as u32);
                }
            }
        }

        // Too narrow for a 3-cell stencil, or too few discs to pay for cells: all pairs, in
        // index order.
        let grid = if columns < 3 || n < 32 {
            self.order.extend(0..n as u32);
            None
        } else {
            Some(self.sort_into_cells(x, z, g.width, columns, min_cell_side))
        };

        // The discs' positions and radii in `order`, so that the pair search reads them
        // contiguously. The loop writes every entry, so the arrays are not zeroed first.
        let mut sorted = std::mem::take(&mut self.sorted);
        sorted.x.resize(n, 0.0);
        sorted.z.resize(n, 0.0);
        sorted.r.resize(n, 0.0);
        // The search's radius of a disc is its radius and its skin: a pair is listed within
        // `(r_a + s_a) + (r_b + s_b)`.
        for (((&i, sx), sz), sr) in self
            .order
            .iter()
            .zip(&mut sorted.x)
            .zip(&mut sorted.z)
            .zip(&mut sorted.r)
        {
            let i = i as usize;
            (*sx, *sz, *sr) = (x[i], z[i], radius[i] + self.skin_of[i]);
        }
        let mut found = Found {
            i: std::mem::take(&mut self.pair_i),
            j: std::mem::take(&mut self.pair_j),
            len: 0,
            sum: std::mem::take(&mut self.pair_sum),
            meff: std::mem::take(&mut self.pair_meff),
        };
        // Room for the last build's pairs and a quarter more (within the capacity reserved at
        // setup, so no allocation); the searches make more where a build finds more.
        let room = (last_pairs + last_pairs / 4 + 64).min(found.i.capacity());
        found.i.resize(room, 0);
        found.j.resize(room, 0);
        let search = Search {
            order: &self.order,
            x: &sorted.x,
            z: &sorted.z,
            r: &sorted.r,
            width: g.width,
            half_width,
            skin: 0.0,
        };
        let vectors = if vectors.runs() {
            vectors
        } else {
            Vectors::Baseline
        };
        match (grid, vectors) {
            (None, Vectors::Baseline) => search.all_pairs(&mut found),
            (Some(rows), Vectors::Baseline) => {
                search.cells::<SCALAR>(&self.cell_start, columns, rows, &mut found)
            }
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            // SAFETY: the CPU runs AVX2 and POPCNT (`runs`, checked above).
            (grid, Vectors::Avx2) => unsafe {
                search.avx2(&self.cell_start, columns, grid, &mut found)
            },
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            // SAFETY: the CPU runs AVX-512F and POPCNT (`runs`, checked above).
            (grid, Vectors::Avx512) => unsafe {
                search.wide(&self.cell_start, columns, grid, &mut found)
            },
            #[cfg(not(target_arch = "x86_64"))]
            (_, _) => unreachable!(),
        }
        found.finish(radius, mass);
        self.pair_i = found.i;
        self.pair_j = found.j;
        self.pair_sum = found.sum;
        self.pair_meff = found.meff;
        self.sorted = sorted;
        self.touching.resize(self.pair_i.len() + WIDE_EXTRA, 0);
    }

    /// Bin the discs into `columns` columns of the periodic `width` (m) and rows of height
    /// `cell_height` (m) from the lowest disc up, column by column, and counting-sort them into
    /// `order` (stable, so that the build is deterministic). Returns the number of rows.
    #[inline(always)]
    fn sort_into_cells(
        &mut self,
        x: &[f64],
        z: &[f64],
        width: f64,
        columns: usize,
        cell_height: f64,
    ) -> usize {
        let n = x.len();
        let (zmin, zmax) = z
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let max_rows = 4 * n + 16;
        let rows = (((zmax - zmin) / cell_height).floor() as usize + 1).clamp(1, max_rows);
        let inv_cell_width = 1.0 / (width / columns as f64);
        let inv_cell_height = 1.0 / cell_height;
        let cells = columns * rows;

        // Every disc's cell is written below; the counts start from zero.
        self.cell_of.resize(n, 0);
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        // Slices held in locals, so that their lengths stay in registers across the stores.
        let (cell_of, start) = (&mut self.cell_of[..], &mut self.cell_start[..]);
        for ((&xi, &zi), cell) in x.iter().zip(z).zip(cell_of.iter_mut()) {
            let cx = ((xi * inv_cell_width) as usize).min(columns - 1);
            let cz = (((zi - zmin) * inv_cell_height) as usize).min(rows - 1);
            let c = cx * rows + cz;
            *cell = c as u32;
            start[c + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        self.order.resize(n, 0);
        self.cell_fill.clear();
        self.cell_fill.extend_from_slice(&self.cell_start[..cells]);
        let (order, fill) = (&mut self.order[..], &mut self.cell_fill[..]);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let c = c as usize;
            order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        rows
    }
}

/// Positions and radii in `order` (cell order, or index order for the all-pairs search),
/// scratch of a build.
#[derive(Clone, Debug, Default)]
struct SortedDiscs {
    x: Column,
    z: Column,
    r: Column,
}

/// The pairs a build has found so far (the list's four pair arrays): `i` and `j` hold `len`
/// pairs, and room past them.
struct Found {
    i: Column<u32>,
    j: Column<u32>,
    len: usize,
    sum: Column,
    meff: Column,
}

/// What the pair search reads: the discs in `order` (`order[a]` is the disc in slot `a`).
struct Search<'a> {
    order: &'a [u32],
    x: &'a [f64],
    z: &'a [f64],
    r: &'a [f64],
    width: f64,
    half_width: f64,
    skin: f64,
}

impl Search<'_> {
    /// Record the pairs of slot `a` with the slots `bs` whose discs are closer than
    /// `r_a + r_b + skin`, in the order of `bs`: each candidate is written at `found.len` and
    /// kept by advancing `len` by the test's outcome, without a branch (the outcome is close to
    /// random, about one candidate in six). The pairs' sums and reduced masses follow in
    /// [`Found::finish`].
    #[inline(always)]
    fn scan(&self, a: usize, bs: std::ops::Range<usize>, found: &mut Found) {
        let (xa, za, ra) = (self.x[a], self.z[a], self.r[a]);
        let ia = self.order[a];
        let need = found.len + bs.len();
        if found.i.len() < need {
            found.grow(need);
        }
        let (xs, zs, rs) = (
            &self.x[bs.clone()],
            &self.z[bs.clone()],
            &self.r[bs.clone()],
        );
        let ids = &self.order[bs];
        for (((&xb, &zb), &rb), &ib) in xs.iter().zip(zs).zip(rs).zip(ids) {
            let dx = min_image(xb - xa, self.width, self.half_width);
            let dz = zb - za;
            let c = ra + rb + self.skin;
            let keep = dx * dx + dz * dz < c * c;
            found.i[found.len] = ia.min(ib);
            found.j[found.len] = ia.max(ib);
            found.len += keep as usize;
        }
    }

    /// Every pair, in index order (the search of small or narrow systems; out of line, so that
    /// the cell search is compiled as before).
    #[inline(never)]
    fn all_pairs(&self, found: &mut Found) {
        let n = self.order.len();
        for a in 0..n {
            self.scan(a, a + 1..n, found);
        }
    }

    /// [`Self::scan`] of each slot of `slots` against `others`, or where that is `None`
    /// against the slots after it in `slots`; [`Self::scan_avx2`] or [`Self::scan_wide`] where
    /// `MODE` is [`AVX2`] or [`AVX512`].
    #[inline(always)]
    fn scan_block<const MODE: u8>(
        &self,
        slots: std::ops::Range<usize>,
        others: Option<std::ops::Range<usize>>,
        found: &mut Found,
    ) {
        #[cfg(target_arch = "x86_64")]
        if MODE == AVX2 {
            #[allow(unsafe_code)]
            // SAFETY: `cells::<AVX2>` is called from `avx2` alone, which runs on a CPU with
            // AVX2 and POPCNT.
            unsafe {
                self.scan_avx2(slots, others, found);
            }
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if MODE == AVX512 {
            #[allow(unsafe_code)]
            // SAFETY: `cells::<AVX512>` is called from `wide` alone, which runs on a CPU with
            // AVX-512F and POPCNT.
            unsafe {
                self.scan_wide(slots, others, found);
            }
            return;
        }
        for a in slots.clone() {
            let bs = others.clone().unwrap_or(a + 1..slots.end);
            self.scan(a, bs, found);
        }
    }

    /// Every pair of the cell grid (`columns` x `rows`, column-major, `start[c]` the first slot
    /// of cell c): per cell, its own pairs, then those with the half stencil of east and the
    /// three cells of the row above (x periodic).
    #[inline(always)]
    fn cells<const MODE: u8>(&self, start: &[u32], columns: usize, rows: usize, found: &mut Found) {
        for cx in 0..columns {
            for cz in 0..rows {
                let c = cx * rows + cz;
                let (a0, a1) = (start[c] as usize, start[c + 1] as usize);
                if a0 == a1 {
                    continue;
                }
                // Within the cell.
                self.scan_block::<MODE>(a0..a1, None, found);
                // Half stencil: east, and the three cells of the row above.
                let col = |column: usize| column * rows;
                let east = col((cx + 1) % columns) + cz;
                let mut others = [east, usize::MAX, usize::MAX, usize::MAX];
                if cz + 1 < rows {
                    others[1] = col((cx + columns - 1) % columns) + cz + 1;
                    others[2] = col(cx) + cz + 1;
                    others[3] = col((cx + 1) % columns) + cz + 1;
                }
                for &o in others.iter().filter(|&&o| o != usize::MAX) {
                    let (b0, b1) = (start[o] as usize, start[o + 1] as usize);
                    self.scan_block::<MODE>(a0..a1, Some(b0..b1), found);
                }
            }
        }
    }
}

impl Found {
    /// Make room, past the pairs found so far, for the candidate pairs of `slots` against
    /// `others` (or, where that is `None`, of the pairs within `slots`) and `extra` more (what a
    /// vector's whole store writes past them), and return the number of candidates.
    #[inline(always)]
    fn room_for(
        &mut self,
        slots: &std::ops::Range<usize>,
        others: Option<&std::ops::Range<usize>>,
        extra: usize,
    ) -> usize {
        let candidates = match others {
            Some(o) => slots.len() * o.len(),
            None => slots.len() * slots.len().saturating_sub(1) / 2,
        };
        let need = self.len + candidates + extra;
        if self.i.len() < need {
            self.grow(need);
        }
        candidates
    }

    /// Room for at least `need` pairs: twice the room so far, within the capacity reserved at
    /// setup where that is enough (so that a growing list does not allocate).
    #[inline(never)]
    fn grow(&mut self, need: usize) {
        let room = need.max((2 * self.i.len()).min(self.i.capacity()));
        self.i.resize(room, 0);
        self.j.resize(room, 0);
    }

    /// Trim the pairs to those kept and give each its `r_i + r_j` and reduced mass, as the
    /// force loop computed them per step (sums and products commute exactly). The divisions
    /// run in a loop of their own over chunks of pairs, which the compiler vectorises. The
    /// loop writes every entry, so the arrays keep the last build's entries up to their new
    /// length and zero only what they grow by.
    fn finish(&mut self, radius: &[f64], mass: &[f64]) {
        const CHUNK: usize = 64;
        self.i.truncate(self.len);
        self.j.truncate(self.len);
        self.sum.resize(self.len, 0.0);
        self.meff.resize(self.len, 0.0);
        let mut den = [0.0; CHUNK];
        for (((i, j), sum), meff) in self
            .i
            .chunks(CHUNK)
            .zip(self.j.chunks(CHUNK))
            .zip(self.sum.chunks_mut(CHUNK))
            .zip(self.meff.chunks_mut(CHUNK))
        {
            for ((((&p, &q), s), m), d) in
                i.iter().zip(j).zip(sum).zip(meff.iter_mut()).zip(&mut den)
            {
                let (p, q) = (p as usize, q as usize);
                *s = radius[p] + radius[q];
                let (mp, mq) = (mass[p], mass[q]);
                *m = mp * mq;
                *d = mp + mq;
            }
            for (m, d) in meff.iter_mut().zip(&den) {
                *m /= d;
            }
        }
    }
}
