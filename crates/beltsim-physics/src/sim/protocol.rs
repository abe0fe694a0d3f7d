//! The pieces of the run protocol on a [`Simulation`]: settling with the belt at rest, the
//! energy check, a sample of the averaging window, a snapshot, a trajectory frame, and what a
//! run reports while it goes and at its end. The sequence (settle, shake through the transient,
//! average in blocks of whole cycles) is the resumable [`Run`] of `sim/run.rs`.

use serde::{Deserialize, Serialize};

use super::{Simulation, Variant, Vectors};
use crate::error::{Abort, AbortKind, Phase};
use crate::ledger::EnergyLedger;
use crate::observe::{Block, Series, Snapshot, Trajectory};

/// How settling ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettleOutcome {
    /// Whether the mean squared velocity dropped below the threshold.
    pub settled: bool,
    /// Steps spent settling.
    pub steps: u64,
    /// Time spent settling (s).
    pub time_s: f64,
    /// Mean squared velocity per disc at the end (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// Progress report, sent once per belt cycle while shaking and about as often while settling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Current phase.
    pub phase: Phase,
    /// Shaking cycles done (0 while settling).
    pub cycle: u64,
    /// Shaking cycles in the run (transient and averaging window).
    pub cycles_total: u64,
    /// Simulated time in the phase (s).
    pub time_s: f64,
    /// Settling's steps: those so far while settling, all of them once shaking.
    pub settle_steps: u64,
    /// Mean squared velocity per disc (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// What a run reports while it goes: progress about once per belt cycle, and each block of the
/// averaging window as soon as it is complete.
#[derive(Clone, Copy, Debug)]
pub enum Event<'a> {
    /// Progress.
    Progress(&'a Progress),
    /// Block `index` of the averaging window is complete.
    Block {
        /// Index in the averaging window.
        index: usize,
        /// The block.
        block: &'a Block,
    },
}

/// Everything a finished run produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutput {
    /// Kernel variant that ran.
    pub variant: Variant,
    /// Time step (s).
    pub dt_s: f64,
    /// Steps per belt cycle.
    pub steps_per_cycle: u64,
    /// Settling.
    pub settle: SettleOutcome,
    /// Blocks of the averaging window, in order.
    pub blocks: Vec<Block>,
    /// Per-sample series of the shaking phase.
    pub series: Series,
    /// One cycle of trajectories, if requested.
    pub trajectory: Option<Trajectory>,
    /// Snapshots, if requested.
    pub snapshots: Vec<Snapshot>,
    /// Energy ledger of the shaking phase.
    pub energy: EnergyLedger,
    /// Largest overlap / smaller diameter in the shaking phase (dimensionless).
    pub max_overlap: f64,
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Steps in all (settling and shaking).
    pub steps: u64,
}

/// Where settling stands between two chunks: what its end test and its progress reports need.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct SettleCursor {
    /// Settling steps since the last progress report.
    since_report: u64,
    /// Mean squared velocity per disc at the last test (at the start: the discs' own, 0 for a
    /// bed placed at rest) (m^2/s^2).
    last_mean_sq_velocity_m2_s2: f64,
}

impl Simulation {
    /// Let the discs fall with the belt at rest, at settling's time step
    /// ([`crate::SettleStep`]), until the mean squared velocity per disc is below the threshold
    /// and no longer rising, or the time limit is reached.
    pub fn settle(&mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<SettleOutcome, Abort> {
        let mut cursor = self.begin_settling();
        loop {
            if let Some(outcome) = self.settle_until_report(&mut cursor, observer)? {
                return Ok(outcome);
            }
        }
    }

    /// Enter the settling phase: the belt at rest, settling's scheme and time step; returns the
    /// cursor of its start.
    pub(super) fn begin_settling(&mut self) -> SettleCursor {
        self.phase = Phase::Settle;
        self.belt_on = false;
        self.switch_scheme(self.stability.settle_scheme);
        if self.rescale_time_step(self.stability.settle_dt_s) {
            self.reset_ledger();
        }
        SettleCursor {
            since_report: 0,
            last_mean_sq_velocity_m2_s2: self.mean_sq_velocity(),
        }
    }

    /// Settle in chunks of a sampling interval's steps until a progress report is due (every
    /// belt cycle's steps; `None`, a point where a run can be checkpointed) or settling has
    /// ended.
    ///
    /// The bed has settled when, after a chunk, the mean squared velocity per disc is below the
    /// threshold and not above its value after the chunk before: discs released at rest from
    /// the placement lattice speed up as they fall (`<v^2> = (g t)^2`, below 1e-6 m^2/s^2 for
    /// the first 0.1 ms at g = 10 m/s^2), and a test of the threshold alone would stop them in
    /// the air where a chunk is shorter than that (above 100 Hz at the run's step).
    pub(super) fn settle_until_report(
        &mut self,
        cursor: &mut SettleCursor,
        observer: &mut dyn FnMut(Event<'_>),
    ) -> Result<Option<SettleOutcome>, Abort> {
        let chunk = self.steps_per_sample();
        let max_steps = (self.protocol.settle_max_s / self.dt).ceil() as u64;
        loop {
            self.advance(chunk)?;
            self.check()?;
            let mean_sq_velocity = self.mean_sq_velocity();
            cursor.since_report += chunk;
            let report = cursor.since_report >= self.steps_per_cycle;
            if report {
                cursor.since_report = 0;
                observer(Event::Progress(&Progress {
                    phase: Phase::Settle,
                    cycle: 0,
                    cycles_total: self.protocol.transient_cycles + self.protocol.average_cycles,
                    time_s: self.time_s(),
                    settle_steps: self.step,
                    mean_sq_velocity_m2_s2: mean_sq_velocity,
                }));
            }
            let settled = mean_sq_velocity < self.protocol.settle_threshold_m2_s2
                && mean_sq_velocity <= cursor.last_mean_sq_velocity_m2_s2;
            cursor.last_mean_sq_velocity_m2_s2 = mean_sq_velocity;
            if settled || self.step >= max_steps {
                return Ok(Some(SettleOutcome {
                    settled,
                    steps: self.step,
                    time_s: self.time_s(),
                    mean_sq_velocity_m2_s2: mean_sq_velocity,
                }));
            }
            if report {
                return Ok(None);
            }
        }
    }

    /// Check velocities and the energy balance; returns the relative residual.
    pub fn check(&mut self) -> Result<f64, Abort> {
        let sums = self.disc_sums();
        self.check_energy(&sums)
    }

    /// The sums over the discs that a sample, the energy check and [`Simulation::kinetic_energy`]
    /// take, in one pass ([`lane_sums`]: each sum in four lanes, disc `i` in lane `i % 4`), the
    /// constants (`1/2`, `1/dt`, g) applied to the folded sums. The lanes let the additions run
    /// side by side in vector registers: at N = 200 a call took 130 ns against 350 ns for one
    /// running sum of each term in disc order (with the constants in every term).
    ///
    /// Where the CPU runs AVX2 the lanes are one AVX2 vector each ([`lane_sums_avx2`], the same
    /// bits): at N = 200 a sample without a block took 98-100 ns against 206-215 ns with the
    /// compiler's vectors, which shuffled the four sums across the lanes.
    #[inline(always)]
    #[allow(unsafe_code)]
    pub(crate) fn disc_sums(&self) -> DiscSums {
        let n = self.n();
        let (x1, z0, z1) = (&self.xs.r[1][..n], &self.zs.r[0][..n], &self.zs.r[1][..n]);
        let m = &self.mass[..n];
        let [m_v2, m_z, vx, m_vx] = match self.vectors {
            // SAFETY: `vectors` is at most `Vectors::detect()`, and both widths need AVX2.
            #[cfg(target_arch = "x86_64")]
            Vectors::Avx2 | Vectors::Avx512 => unsafe { lane_sums_avx2(x1, z1, z0, m) },
            _ => lane_sums(x1, z1, z0, m),
        };
        let inv_dt = 1.0 / self.dt;
        DiscSums {
            kinetic: 0.5 * (inv_dt * inv_dt) * m_v2,
            gravitational: self.model.gravity_m_s2 * m_z,
            vx_m_s: inv_dt * vx,
            momentum_x: inv_dt * m_vx,
        }
    }

    /// [`Simulation::check`] of the sums `sums` of the discs as they are now: velocities
    /// (searched one by one only where the kinetic energy is not finite) and the energy
    /// balance; returns the relative residual.
    pub(crate) fn check_energy(&mut self, sums: &DiscSums) -> Result<f64, Abort> {
        let ke = sums.kinetic;
        // Every term of the sum is >= 0 or NaN, so a non-finite velocity makes it non-finite:
        // only then are the discs searched for the first one.
        if !ke.is_finite() {
            for i in 0..self.n() {
                let (vx, vz) = (self.xs.r[1][i], self.zs.r[1][i]);
                if !(vx.is_finite() && vz.is_finite()) {
                    return Err(self.abort(
                        AbortKind::NonFinite {
                            quantity: "velocity",
                        },
                        Some(i),
                        if vx.is_finite() { vz } else { vx } / self.dt,
                    ));
                }
            }
        }
        let e = ke + sums.gravitational + self.last_tally.elastic;
        let floor = 1e-3 * self.n() as f64 * self.model.gravity_m_s2 * self.model.mean_diameter_m;
        let rel = self.ledger.relative_residual(ke, e, floor);
        let tol = self.protocol.guards.energy_tolerance;
        if !(rel.abs() <= tol) {
            return Err(self.abort(AbortKind::EnergyBalance { tolerance: tol }, None, rel));
        }
        Ok(rel)
    }

    /// Take a sample into `block` (in the averaging window) and `series`, after checking the
    /// guards: [`Self::sample_impl`] compiled for the step loop's vector width, as the step
    /// loop is (`sim/step.rs`). The same operations in the same order, so the same bits at
    /// every width (Rust fuses no multiply and add; `tests/vectors.rs` compares whole runs). At
    /// N = 200 a sample into a block took 580 ns at AVX-512 against 735 ns at the baseline's
    /// width, where a height's conversion to its bin's index is a longer sequence (measured
    /// before the sums were explicit AVX2 vectors, [`Self::disc_sums`], which they are at
    /// both widths).
    #[allow(unsafe_code)]
    pub(super) fn sample(
        &mut self,
        block: Option<&mut Block>,
        series: &mut Series,
    ) -> Result<(), Abort> {
        #[cfg(target_arch = "x86_64")]
        match self.vectors {
            // SAFETY: `vectors` is at most `Vectors::detect()` (as for the step loop), so the
            // CPU has the features these builds are compiled for.
            Vectors::Avx512 => return unsafe { self.sample_avx512(block, series) },
            Vectors::Avx2 => return unsafe { self.sample_avx2(block, series) },
            Vectors::Baseline => {}
        }
        self.sample_impl(block, series)
    }

    /// [`Self::sample_impl`] compiled for AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn sample_avx512(
        &mut self,
        block: Option<&mut Block>,
        series: &mut Series,
    ) -> Result<(), Abort> {
        self.sample_impl(block, series)
    }

    /// [`Self::sample_impl`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn sample_avx2(&mut self, block: Option<&mut Block>, series: &mut Series) -> Result<(), Abort> {
        self.sample_impl(block, series)
    }

    /// [`Self::sample`] at the width it is compiled for.
    #[inline(always)]
    fn sample_impl(&mut self, block: Option<&mut Block>, series: &mut Series) -> Result<(), Abort> {
        let sums = self.disc_sums();
        let rel = self.check_energy(&sums)?;
        let ke = sums.kinetic;
        let inv_dt = 1.0 / self.dt;
        let (_, belt_z) = self.belt_position();
        let n = self.n();
        let vx_mean = sums.vx_m_s / n.max(1) as f64;
        series.time_s.push(self.time_s());
        series.vx_m_s.push(vx_mean);
        series.kinetic.push(ke);
        series.momentum_x.push(sums.momentum_x);
        series.energy_residual.push(rel);
        if let Some(b) = block {
            let inv_bin_width = 1.0 / self.protocol.recording.bin_width_m;
            // The bins as slices of one length, and the discs below and above the profile
            // counted in locals: the loop's stores into the bins then reload neither the bins'
            // buffers nor the counts.
            let count = &mut b.count[..];
            let bins = count.len();
            let vx_bins = &mut b.vx_bin_sum_m_s[..bins];
            let (mut below, mut above) = (0, 0);
            for (&z, &vx) in self.zs.r[0][..n].iter().zip(&self.xs.r[1][..n]) {
                // Height above the belt in bins.
                let height = (z - belt_z) * inv_bin_width;
                let k = height as usize;
                if height < 0.0 {
                    below += 1;
                } else if k < bins {
                    count[k] += 1.0;
                    vx_bins[k] += vx * inv_dt;
                } else {
                    above += 1;
                }
            }
            b.below += below;
            b.above += above;
            b.samples += 1;
            b.vx_sum_m_s += vx_mean;
            b.kinetic_sum += ke;
            if self.last_tally.belt_contacts == 0 {
                b.airborne_samples += 1;
            }
        }
        Ok(())
    }

    /// Positions, velocities and diameters now, discs in their original order.
    pub(super) fn snapshot(&self, cycle: u64) -> Snapshot {
        let n = self.n();
        let (belt_x_m, belt_z_m) = self.belt_position();
        let mut s = Snapshot {
            cycle,
            time_s: self.time_s(),
            belt_x_m,
            belt_z_m,
            x_m: vec![0.0; n],
            z_m: vec![0.0; n],
            vx_m_s: vec![0.0; n],
            vz_m_s: vec![0.0; n],
            diameter_m: vec![0.0; n],
        };
        let inv_dt = 1.0 / self.dt;
        for i in 0..n {
            let disc = self.id[i] as usize;
            s.x_m[disc] = self.xs.r[0][i].rem_euclid(self.model.width_m);
            s.z_m[disc] = self.zs.r[0][i];
            s.vx_m_s[disc] = self.xs.r[1][i] * inv_dt;
            s.vz_m_s[disc] = self.zs.r[1][i] * inv_dt;
            s.diameter_m[disc] = self.diameter[i];
        }
        s
    }

    /// Append the current (unwrapped) positions to `t`.
    pub(super) fn trajectory_frame(&self, t: &mut Trajectory) {
        let n = self.n();
        let mut x = vec![0.0; n];
        let mut z = vec![0.0; n];
        for i in 0..n {
            let disc = self.id[i] as usize;
            x[disc] = self.xs.r[0][i] + self.image[i] as f64 * self.model.width_m;
            z[disc] = self.zs.r[0][i];
        }
        t.time_s.push(self.time_s());
        t.belt_z_m.push(self.belt_position().1);
        t.x_m.push(x);
        t.z_m.push(z);
    }
}

/// Lanes of [`lane_sums`].
const SUM_LANES: usize = 4;

/// The sums over the discs of `m (vx^2 + vz^2)`, `m z`, `vx` and `m vx` (velocities `vx`,
/// `vz` as stored, m a step; heights `z`, m; masses `m`, `<m>`), each in [`SUM_LANES`]
/// running sums from `0.0` (disc `i` into lane `i % 4`, in disc order), the lanes then added
/// as `(l0 + l1) + (l2 + l3)`; over the shortest slice's length.
fn lane_sums(vx: &[f64], vz: &[f64], z: &[f64], mass: &[f64]) -> [f64; 4] {
    const L: usize = SUM_LANES;
    let n = vx.len().min(vz.len()).min(z.len()).min(mass.len());
    let (vx, vz, z, mass) = (
        vx[..n].chunks_exact(L),
        vz[..n].chunks_exact(L),
        z[..n].chunks_exact(L),
        mass[..n].chunks_exact(L),
    );
    let rest = [
        vx.remainder(),
        vz.remainder(),
        z.remainder(),
        mass.remainder(),
    ];
    let mut lanes = [[0.0; L]; 4];
    let mut add = |[vx, vz, z, m]: [&[f64]; 4]| {
        let [m_v2, m_z, v, m_v] = &mut lanes;
        for l in 0..m.len().min(L) {
            m_v2[l] += m[l] * (vx[l] * vx[l] + vz[l] * vz[l]);
            m_z[l] += m[l] * z[l];
            v[l] += vx[l];
            m_v[l] += m[l] * vx[l];
        }
    };
    for (((vx, vz), z), m) in vx.zip(vz).zip(z).zip(mass) {
        add([vx, vz, z, m]);
    }
    add(rest);
    lanes.map(|a| (a[0] + a[1]) + (a[2] + a[3]))
}

/// [`lane_sums`] in explicit AVX2 vectors: lane `l` of each accumulator is lane `l` of the
/// sums, with the same multiplies and adds in the same order, and the last discs (fewer than
/// a vector) and the fold as there; so the same bits (a test compares the two).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
fn lane_sums_avx2(vx: &[f64], vz: &[f64], z: &[f64], mass: &[f64]) -> [f64; 4] {
    use crate::integrator::wide::{Avx2, Width};
    const L: usize = SUM_LANES;
    // One AVX2 vector holds exactly the lanes.
    const _: () = assert!(<Avx2 as Width>::LANES == L);
    let n = vx.len().min(vz.len()).min(z.len()).min(mass.len());
    let full = n / L * L;
    let mut lanes = [[0.0; L]; 4];
    // SAFETY: the CPU runs AVX2 (this function's contract); every load reads the four values
    // from `at < full <= n`, within each slice, and every store writes one lane array.
    unsafe {
        let zero = Avx2::splat(0.0);
        let [mut m_v2, mut m_z, mut v, mut m_v] = [zero; 4];
        for at in (0..full).step_by(L) {
            let x = Avx2::load(vx.as_ptr().add(at));
            let w = Avx2::load(vz.as_ptr().add(at));
            let h = Avx2::load(z.as_ptr().add(at));
            let m = Avx2::load(mass.as_ptr().add(at));
            let speed2 = Avx2::add(Avx2::mul(x, x), Avx2::mul(w, w));
            m_v2 = Avx2::add(m_v2, Avx2::mul(m, speed2));
            m_z = Avx2::add(m_z, Avx2::mul(m, h));
            v = Avx2::add(v, x);
            m_v = Avx2::add(m_v, Avx2::mul(m, x));
        }
        for (lane, sum) in lanes.iter_mut().zip([m_v2, m_z, v, m_v]) {
            Avx2::store(lane.as_mut_ptr(), sum);
        }
    }
    let [m_v2, m_z, v, m_v] = &mut lanes;
    for (l, i) in (full..n).enumerate() {
        m_v2[l] += mass[i] * (vx[i] * vx[i] + vz[i] * vz[i]);
        m_z[l] += mass[i] * z[i];
        v[l] += vx[i];
        m_v[l] += mass[i] * vx[i];
    }
    lanes.map(|a| (a[0] + a[1]) + (a[2] + a[3]))
}

/// Sums over the discs ([`Simulation::disc_sums`]).
pub(crate) struct DiscSums {
    /// Kinetic energy (`<m> m^2/s^2`), [`Simulation::kinetic_energy`].
    pub(crate) kinetic: f64,
    /// Gravitational energy from z = 0 (`<m> m^2/s^2`).
    pub(crate) gravitational: f64,
    /// Sum of the discs' x velocities (m/s).
    pub(crate) vx_m_s: f64,
    /// x momentum (`<m> m/s`).
    pub(crate) momentum_x: f64,
}

#[cfg(test)]
mod tests {
    use crate::Simulation;
    use crate::Vectors;

    /// A shaken polydisperse bed: every disc moving, masses of one bed's spread.
    fn shaken() -> Simulation {
        let mut sim = crate::sim::settled_paper_bed();
        sim.advance(2 * sim.steps_per_cycle() + 7).expect("shake");
        sim
    }

    /// The sums have the bits of the lanes written out: disc `i` added into lane `i % 4` in
    /// disc order, the lanes folded as `(l0 + l1) + (l2 + l3)`, then the constants; for the
    /// whole bed (200 discs, 50 to a lane) and for its first 0 to 199 discs (partial last
    /// chunks of 1, 2 and 3 among them); the portable sums and, where the CPU runs it, the
    /// AVX2 ones (which `disc_sums` then takes).
    #[test]
    fn disc_sums_are_the_lane_sums_written_out() {
        let sim = shaken();
        for n in [sim.n(), 199, 198, 197, 150, 101, 64, 33, 7, 3, 0] {
            let (vx, vz, z, m) = (&sim.xs.r[1], &sim.zs.r[1], &sim.zs.r[0], &sim.mass);
            let mut lanes = [[0.0f64; 4]; 4];
            for i in 0..n {
                let l = i % 4;
                lanes[0][l] += m[i] * (vx[i] * vx[i] + vz[i] * vz[i]);
                lanes[1][l] += m[i] * z[i];
                lanes[2][l] += vx[i];
                lanes[3][l] += m[i] * vx[i];
            }
            let fold = lanes.map(|a| (a[0] + a[1]) + (a[2] + a[3]));
            let got = super::lane_sums(&vx[..n], &vz[..n], &z[..n], &m[..n]);
            assert_eq!(got.map(f64::to_bits), fold.map(f64::to_bits), "n = {n}");
            #[cfg(target_arch = "x86_64")]
            if Vectors::Avx2.runs() {
                // SAFETY: the CPU runs AVX2.
                #[allow(unsafe_code)]
                let wide = unsafe { super::lane_sums_avx2(&vx[..n], &vz[..n], &z[..n], &m[..n]) };
                assert_eq!(
                    wide.map(f64::to_bits),
                    fold.map(f64::to_bits),
                    "AVX2, n = {n}"
                );
            }
        }
        let s = sim.disc_sums();
        let raw = super::lane_sums(&sim.xs.r[1], &sim.zs.r[1], &sim.zs.r[0], &sim.mass);
        let inv_dt = 1.0 / sim.dt;
        assert_eq!(
            s.kinetic.to_bits(),
            (0.5 * (inv_dt * inv_dt) * raw[0]).to_bits()
        );
        assert_eq!(
            s.gravitational.to_bits(),
            (sim.model.gravity_m_s2 * raw[1]).to_bits()
        );
        assert_eq!(s.vx_m_s.to_bits(), (inv_dt * raw[2]).to_bits());
        assert_eq!(s.momentum_x.to_bits(), (inv_dt * raw[3]).to_bits());
    }

    /// The sums agree with one running sum of each term in disc order, with the constants in
    /// every term (the sums before the lanes), to 1e-13 of the sum of the terms' magnitudes:
    /// each sum of 200 terms rounds at most 2e2 * 2^-53 = 2e-14 of it, either way.
    #[test]
    fn disc_sums_agree_with_the_sums_in_disc_order() {
        let sim = shaken();
        let s = sim.disc_sums();
        let (inv_dt, g) = (1.0 / sim.dt, sim.model.gravity_m_s2);
        let mut reference = [(0.0f64, 0.0f64); 4];
        for i in 0..sim.n() {
            let (vx, vz, m) = (
                sim.xs.r[1][i] * inv_dt,
                sim.zs.r[1][i] * inv_dt,
                sim.mass[i],
            );
            let terms = [
                0.5 * m * (vx * vx + vz * vz),
                m * g * sim.zs.r[0][i],
                vx,
                m * vx,
            ];
            for (r, t) in reference.iter_mut().zip(terms) {
                *r = (r.0 + t, r.1 + t.abs());
            }
        }
        let got = [s.kinetic, s.gravitational, s.vx_m_s, s.momentum_x];
        for (k, (g, (want, scale))) in got.iter().zip(reference).enumerate() {
            assert!(scale > 0.0, "sum {k} has no terms");
            assert!(
                (g - want).abs() <= 1e-13 * scale,
                "sum {k}: {g:e} against {want:e}"
            );
        }
    }
}
