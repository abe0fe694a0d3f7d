//! The step loop: predict, rebuild the neighbour list when a disc has moved by half the skin
//! and the discs' moves relative to one another no longer show that it holds, evaluate forces,
//! correct, book the energy, check the overlap guard; one monomorphised loop per variant
//! (scheme, shear terms, obstacle), each built for three vector widths.
//!
//! The widths: x86-64's baseline SSE2 (2 doubles), AVX2 (4) and AVX-512 (8), chosen at run time
//! from what the CPU has ([`Vectors`]). The loop's source is one; only the code generated for it
//! differs. Every vectorised operation is element-wise (the predictor's and corrector's updates,
//! the belt contacts), no sum is reassociated and no multiply-add fused, so every width computes
//! the same operations in the same order and gives the same bits (a test runs each width the
//! CPU has and compares).
//!
//! At the AVX-512 width four loops are written out in explicit vectors: the fused Gear 6
//! corrector-predictor pass (`integrator/wide.rs`, the AVX2 width's loop at eight lanes: the
//! kernel at N = 200 1.07x as fast as with the compiler's loop), and three that the compiler
//! cannot vectorise: the force loop's pairs and belt contacts (`forces/avx512.rs`: the touching
//! pairs are compressed into a list, then evaluated eight at a time, their forces added in
//! list order) and the list build's search (`neighbors/avx512.rs`: the candidate pairs of two
//! cells tested together). They too do the scalar loops' operations in their order, and
//! the same test covers them. On AMD CPUs the AVX-512 step loop takes the AVX2 pair loop
//! ([`Vectors::pair_width`]), which is faster there. At the AVX2 width the force loop's pairs
//! and belt contacts and the list search are written out too, at four lanes (`forces/avx2.rs`,
//! `neighbors/avx2.rs`), and so is the fused Gear 6 corrector-predictor pass
//! (`integrator/wide.rs`).

use super::Simulation;
use crate::error::{Abort, AbortKind};
use crate::fpu::FlushDenormals;
use crate::integrator::{
    correct_both, correct_predict_both, predict_both, DriftScratch, SchemeKind, Vv, BLOCK, G5, G6,
};
use crate::model::Scheme;

pub use crate::vectors::Vectors;

impl Simulation {
    /// The vector width the step loop runs with (the widest the CPU has, unless forced).
    pub fn vectors(&self) -> Vectors {
        self.vectors
    }

    /// The width of the force loop's explicit pair loop ([`Vectors::pair_width`] of
    /// [`Self::vectors`], unless forced).
    pub fn pair_vectors(&self) -> Vectors {
        self.pair_vectors
    }

    /// Run the step loop built for `v` (benchmarks and tests: the widths side by side), with
    /// its pair loop ([`Vectors::pair_width`]); a width the CPU does not run falls back to the
    /// widest it does.
    pub fn force_vectors(&mut self, v: Vectors) {
        self.vectors = v.min(Vectors::detect());
        self.pair_vectors = self.vectors.pair_width();
    }

    /// Run the force loop's pair loop at width `v` (benchmarks and tests: the pair loops side by
    /// side), at most the step loop's width ([`Self::force_vectors`] resets it).
    pub fn force_pair_vectors(&mut self, v: Vectors) {
        self.pair_vectors = v.min(self.vectors);
    }

    /// Advance by `steps` steps with the variant chosen at setup, integrating with the scheme of
    /// the moment ([`Simulation::scheme`]: settling's while the bed settles).
    pub fn advance(&mut self, steps: u64) -> Result<(), Abort> {
        let _ftz = FlushDenormals::new();
        let v = self.variant;
        macro_rules! go {
            ($s:ty) => {
                match (v.shear, v.obstacle) {
                    (true, true) => self.advance_at::<$s, true, true>(steps),
                    (true, false) => self.advance_at::<$s, true, false>(steps),
                    (false, true) => self.advance_at::<$s, false, true>(steps),
                    (false, false) => self.advance_at::<$s, false, false>(steps),
                }
            };
        }
        match self.scheme {
            Scheme::Gear6 => go!(G6),
            Scheme::Gear5 => go!(G5),
            Scheme::Verlet => go!(Vv),
        }
    }

    /// The step loop of one variant at the simulation's vector width.
    #[allow(unsafe_code)]
    #[inline(always)]
    fn advance_at<S: SchemeKind, const SHEAR: bool, const OBSTACLE: bool>(
        &mut self,
        steps: u64,
    ) -> Result<(), Abort> {
        #[cfg(target_arch = "x86_64")]
        match self.vectors {
            // SAFETY: `vectors` is at most `Vectors::detect()` (set by it at setup, clamped to it
            // by `force_vectors`), so the CPU has the features these builds are compiled for.
            Vectors::Avx512 => return unsafe { self.advance_avx512::<S, SHEAR, OBSTACLE>(steps) },
            Vectors::Avx2 => return unsafe { self.advance_avx2::<S, SHEAR, OBSTACLE>(steps) },
            Vectors::Baseline => {}
        }
        self.advance_impl::<S, SHEAR, OBSTACLE>(steps)
    }

    /// [`Self::advance_impl`] compiled for AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn advance_avx512<S: SchemeKind, const SHEAR: bool, const OBSTACLE: bool>(
        &mut self,
        steps: u64,
    ) -> Result<(), Abort> {
        self.advance_impl::<S, SHEAR, OBSTACLE>(steps)
    }

    /// [`Self::advance_impl`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn advance_avx2<S: SchemeKind, const SHEAR: bool, const OBSTACLE: bool>(
        &mut self,
        steps: u64,
    ) -> Result<(), Abort> {
        self.advance_impl::<S, SHEAR, OBSTACLE>(steps)
    }

    /// The step loop of one variant: predict, rebuild the list if a disc moved by half the
    /// skin and the relative moves do not show that it holds ([`holds_after_moves`]: a move
    /// the whole bed shares does not spend the skin), evaluate forces, book the energy, check
    /// the overlap guard, correct. Between two steps of one call the corrector of the first and
    /// the predictor of the second run as one pass ([`correct_predict_both`]); a call starts
    /// with a predictor and ends with a corrector, so that the state between calls is
    /// corrected, as observers expect.
    ///
    /// [`holds_after_moves`]: crate::neighbors::VerletList::holds_after_moves
    #[inline(always)]
    fn advance_impl<S: SchemeKind, const SHEAR: bool, const OBSTACLE: bool>(
        &mut self,
        steps: u64,
    ) -> Result<(), Abort> {
        if steps == 0 {
            return Ok(());
        }
        let gravity_r2 = -0.5 * self.model.gravity_m_s2 * self.dt * self.dt;
        let overlap_limit = self.protocol.guards.max_overlap_fraction;
        // Set up once per call, not once per step (2 kB of zeros were 1% of a step at N = 200).
        let mut dx2: DriftScratch = [0.0; BLOCK];
        let mut moved = predict_both::<S>(
            &mut self.xs,
            &mut self.zs,
            &self.list.x_ref,
            &self.list.z_ref,
            &self.list.drift_sq,
            &mut dx2,
        );
        let g = &self.list_geometry;
        let fixed = g.obstacle.map(|_| g.obstacle_skin());
        for k in 0..steps {
            if moved
                && !self
                    .list
                    .holds_after_moves((&self.xs.r[0], &self.zs.r[0]), fixed, self.vectors)
            {
                self.rebuild_list()?;
            }
            let t = self.forces::<SHEAR, OBSTACLE>();
            self.step += 1;
            self.total_steps += 1;
            self.ledger.add(&t);
            self.last_tally = t;
            self.max_overlap = self.max_overlap.max(t.max_overlap);
            self.window_overlap = self.window_overlap.max(t.max_overlap);
            // `!(a <= b)`: a NaN overlap aborts too.
            let tripped = !(t.max_overlap <= overlap_limit);
            if tripped || k + 1 == steps {
                correct_both::<S>(
                    &mut self.xs,
                    &mut self.zs,
                    &self.fx,
                    &self.fz,
                    &self.half_dt2_over_mass,
                    gravity_r2,
                );
                if tripped {
                    return Err(self.abort(
                        AbortKind::Overlap {
                            limit: overlap_limit,
                        },
                        Some(t.worst as usize),
                        t.max_overlap,
                    ));
                }
            } else {
                moved = correct_predict_both::<S>(
                    &mut self.xs,
                    &mut self.zs,
                    &self.fx,
                    &self.fz,
                    &self.half_dt2_over_mass,
                    gravity_r2,
                    &self.list.x_ref,
                    &self.list.z_ref,
                    &self.list.drift_sq,
                    &mut dx2,
                    self.vectors,
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use crate::math::min_image;

    /// Along a shaken bed's trajectory (`steps` steps), after every step every pair that
    /// touches is in the list, and every disc that touches the obstacle (if any) is among the
    /// discs listed near it, brute force over all pairs and discs. Returns the steps at which
    /// the list was kept while some disc had moved by more than its own skin (so that the test
    /// of the relative moves is what kept it), the contacts seen (pairs and obstacle) and those
    /// with the obstacle.
    fn contacts_are_listed(sim: &mut crate::Simulation, steps: u64) -> (usize, usize, usize) {
        let (n, width) = (sim.n(), sim.model.width_m);
        let (mut kept_past_own_skin, mut contacts, mut obstacle_contacts) = (0, 0, 0);
        for step in 0..steps {
            let builds = sim.list.builds;
            sim.advance(1).expect("a step");
            let (x, z) = (&sim.xs.r[0], &sim.zs.r[0]);
            let far = (0..n).any(|i| {
                (x[i] - sim.list.x_ref[i]).powi(2) + (z[i] - sim.list.z_ref[i]).powi(2)
                    > sim.list.drift_sq[i]
            });
            kept_past_own_skin += usize::from(far && sim.list.builds == builds);
            let listed: HashSet<(u32, u32)> = (sim.list.pair_i.iter().copied())
                .zip(sim.list.pair_j.iter().copied())
                .collect();
            if let Some((xo, zo, ro)) = sim.list_geometry.obstacle {
                for i in 0..n {
                    let dx = min_image(xo - x[i], width, 0.5 * width);
                    let sum = sim.radius[i] + ro;
                    if dx * dx + (zo - z[i]).powi(2) < sum * sum {
                        contacts += 1;
                        obstacle_contacts += 1;
                        assert!(
                            sim.list.near_obstacle.contains(&(i as u32)),
                            "step {step}: disc {i} touches the obstacle and is not listed"
                        );
                    }
                }
            }
            for i in 0..n {
                for j in i + 1..n {
                    let dx = min_image(x[j] - x[i], width, 0.5 * width);
                    let sum = sim.radius[i] + sim.radius[j];
                    if dx * dx + (z[j] - z[i]).powi(2) < sum * sum {
                        contacts += 1;
                        assert!(
                            listed.contains(&(i as u32, j as u32)),
                            "step {step}: discs {i} and {j} touch and are not listed"
                        );
                    }
                }
            }
        }
        (kept_past_own_skin, contacts, obstacle_contacts)
    }

    /// [`contacts_are_listed`] on the paper's scene at 40 Hz, two cycles: the list was often
    /// kept while some disc had moved by more than its own skin.
    #[test]
    fn a_list_kept_by_the_relative_moves_holds_every_contact() {
        let mut sim = crate::sim::settled_paper_bed();
        let steps = 2 * sim.steps_per_cycle();
        let (kept_past_own_skin, contacts, _) = contacts_are_listed(&mut sim, steps);
        assert!(
            kept_past_own_skin > 200 && contacts > 100_000,
            "{kept_past_own_skin} steps kept past a disc's own skin, {contacts} contacts"
        );
    }

    /// The same with the paper's obstacle of Fig. 7 (1.5 `<d>` at `(L/2, A_z)`), which the discs
    /// hit every cycle: the discs near it listed within their skins and the obstacle's.
    #[test]
    fn a_list_near_an_obstacle_holds_every_contact() {
        let mut model = crate::Model::paper();
        let d = model.mean_diameter_m;
        model.obstacle = Some(crate::model::Obstacle {
            diameter_m: 1.5 * d,
            x_m: 0.5 * model.width_m,
            z_m: model.belt.amplitude_z_m,
            mass: crate::model::ObstacleMass::Infinite,
        });
        let protocol = crate::Protocol::paper(&model);
        let mut sim = crate::Simulation::new(model, protocol).expect("the scene");
        sim.settle(&mut |_| {}).expect("settles");
        sim.start_shaking();
        let steps = sim.steps_per_cycle();
        let (kept_past_own_skin, contacts, obstacle_contacts) =
            contacts_are_listed(&mut sim, steps);
        assert!(
            kept_past_own_skin > 100 && contacts > 50_000 && obstacle_contacts > 500,
            "{kept_past_own_skin} steps kept past a disc's own skin, {contacts} contacts, \
             {obstacle_contacts} with the obstacle"
        );
    }

    /// The same for discs of diameters from 0.1 to 1.9 `<d>` (stiff contacts, the time step
    /// chosen for them), where the small discs move fastest and get the widest skins.
    #[test]
    fn a_list_of_widely_spread_diameters_holds_every_contact() {
        let mut model = crate::Model::paper();
        let d = model.mean_diameter_m;
        (model.diameter_min_m, model.diameter_max_m) = (0.1 * d, 1.9 * d);
        model.contact.stiffness_per_s2 *= 20.0;
        let mut protocol = crate::Protocol::paper(&model);
        protocol.time_step = crate::model::TimeStep::Auto;
        protocol.settle_max_s = 0.2;
        let mut sim = crate::Simulation::new(model, protocol).expect("the scene");
        sim.settle(&mut |_| {}).expect("settles");
        sim.start_shaking();
        let steps = sim.steps_per_cycle() / 2;
        let (kept_past_own_skin, contacts, _) = contacts_are_listed(&mut sim, steps);
        assert!(
            kept_past_own_skin > 100 && contacts > 100_000,
            "{kept_past_own_skin} steps kept past a disc's own skin, {contacts} contacts"
        );
    }
}
