//! Linear stability of the integrators on the contact law, and the scene's stiffest contacts.
//!
//! A contact is, during its life, the linear test equation `x'' = -w^2 x - gamma x'`. One step
//! of a scheme applied to it is a linear map of the scaled derivatives that depends only on
//! `W = w dt` and `G = gamma dt`; the step is stable while the spectral radius of that map stays
//! at or below 1. The map is built by running the kernel's own per-element predictor and
//! corrector ([`crate::integrator`]) on unit vectors, so the analysis cannot drift from the code.

use std::cell::RefCell;
use std::sync::OnceLock;

use nalgebra::{DMatrix, Matrix3, Matrix5, Matrix6};
use serde::Serialize;

use crate::integrator::{correct_one, predict_one, values};
use crate::model::{effective_mass, Model, Protocol, Scheme, SettleStep, TimeStep, LATTICE_PITCH};

mod march;
mod verdict;

use march::gallop_bound;
#[cfg(test)]
use march::march_bound;

/// Spectral radius tolerance: a pure-damping map has an exact eigenvalue 1 (the neutral
/// position mode), so "stable" means `rho <= 1 + RHO_TOL`.
pub const RHO_TOL: f64 = 1e-9;

/// One step of `scheme` on the test equation as a matrix acting on the scaled derivatives.
pub fn amplification(scheme: Scheme, w_dt: f64, g_dt: f64) -> DMatrix<f64> {
    let n = values(scheme);
    let mut m = DMatrix::zeros(n, n);
    amplification_entries(scheme, w_dt, g_dt, |row, col, v| m[(row, col)] = v);
    m
}

/// The entries of [`amplification`], column by column, as `set(row, col, value)`.
fn amplification_entries(
    scheme: Scheme,
    w_dt: f64,
    g_dt: f64,
    mut set: impl FnMut(usize, usize, f64),
) {
    let n = values(scheme);
    for col in 0..n {
        let mut r = [0.0; 6];
        r[col] = 1.0;
        predict_one(scheme, &mut r);
        // a dt^2/2 = (-w^2 x - gamma v) dt^2/2 with v = r1/dt.
        let target = -0.5 * w_dt * w_dt * r[0] - 0.5 * g_dt * r[1];
        correct_one(scheme, &mut r, target);
        for (row, &v) in r.iter().enumerate().take(n) {
            set(row, col, v);
        }
    }
}

/// Largest modulus of the eigenvalues of `m` (real Schur form; infinity if the QR iteration
/// does not converge, which the callers treat as unstable).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    nalgebra::linalg::Schur::try_new(m.clone(), 1e-15, 10_000).map_or(f64::INFINITY, |s| {
        largest_modulus(s.complex_eigenvalues().iter())
    })
}

/// The largest of the eigenvalues' moduli.
fn largest_modulus<'a>(eigenvalues: impl Iterator<Item = &'a nalgebra::Complex<f64>>) -> f64 {
    eigenvalues.map(|c| c.norm()).fold(0.0, f64::max)
}

/// The entries of [`amplification`] in the leading `values(scheme)` block of a 6 x 6 array on
/// the stack: the one matrix that both tests of a point read.
fn amplification_array(scheme: Scheme, w_dt: f64, g_dt: f64) -> [[f64; 6]; 6] {
    let mut m = [[0.0; 6]; 6];
    amplification_entries(scheme, w_dt, g_dt, |row, col, v| m[row][col] = v);
    m
}

/// [`spectral_radius`] of the leading block of an [`amplification_array`] as a matrix of the
/// scheme's fixed size, on the stack: the same operations (nalgebra's Schur is one generic
/// algorithm) without the heap, for the hundreds of eigenvalue problems a bound marches through.
macro_rules! fixed_radius {
    ($name:ident, $matrix:ty) => {
        fn $name(a: &[[f64; 6]; 6]) -> f64 {
            let m = <$matrix>::from_fn(|row, col| a[row][col]);
            nalgebra::linalg::Schur::try_new(m, 1e-15, 10_000).map_or(f64::INFINITY, |s| {
                largest_modulus(s.complex_eigenvalues().iter())
            })
        }
    };
}
fixed_radius!(radius6, Matrix6<f64>);
fixed_radius!(radius5, Matrix5<f64>);
fixed_radius!(radius3, Matrix3<f64>);

/// Whether one step of length `dt` is linearly stable for a contact `(w, gamma)`: the cheap
/// verdict where there is one, else the QR's.
pub fn is_stable(scheme: Scheme, w: f64, gamma: f64, dt: f64) -> bool {
    let (w_dt, g_dt) = (w * dt, gamma * dt);
    let m = amplification_array(scheme, w_dt, g_dt);
    cheap_verdict(scheme, w_dt, &m).unwrap_or_else(|| qr_stable(scheme, &m))
}

/// [`verdict::verdict`] of the amplification matrix `m` at `w dt = w_dt`: the position mode of
/// pure damping (`w_dt = 0`) is an eigenvalue 1, deflated for the test.
fn cheap_verdict(scheme: Scheme, w_dt: f64, m: &[[f64; 6]; 6]) -> Option<bool> {
    verdict::verdict(m, values(scheme), 1.0 + RHO_TOL, w_dt == 0.0)
}

/// The QR's verdict on the amplification matrix `m`: spectral radius at most `1 + RHO_TOL`.
fn qr_stable(scheme: Scheme, m: &[[f64; 6]; 6]) -> bool {
    let rho = match scheme {
        Scheme::Gear6 => radius6(m),
        Scheme::Gear5 => radius5(m),
        Scheme::Verlet => radius3(m),
    };
    rho <= 1.0 + RHO_TOL
}

/// Largest `dt` such that every step in `(0, dt]` is stable for the contact `(w, gamma)`
/// (1/s, 1/s). Returns infinity for a contact with neither spring nor damping.
pub fn max_stable_dt(scheme: Scheme, w: f64, gamma: f64) -> f64 {
    gallop_bound(w, gamma, |dt| is_stable(scheme, w, gamma, dt))
}

/// A kind of contact the scene can produce, with its linear constants.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContactCase {
    /// e.g. "pair d_min-d_min", "belt d_min", "obstacle d_max".
    pub name: String,
    /// Undamped frequency `w0` (1/s) of the relative motion.
    pub omega0_per_s: f64,
    /// Normal damping rate of the relative motion (1/s): `gamma` for a pair of mobile discs,
    /// `gamma m_eff / m_i` against the driven belt or the fixed obstacle.
    pub damping_per_s: f64,
    /// Tangential damping rate (1/s), the same way with `gamma_s`.
    pub shear_per_s: f64,
    /// Contact duration `pi / sqrt(w0^2 - damping^2/4)` (s); `None` when overdamped.
    pub contact_time_s: Option<f64>,
    /// Normal restitution `exp(-damping t_c / 2)`; 0 when overdamped.
    pub restitution: f64,
    /// Largest stable dt (s): the smaller of the combined bound (`coordination` contacts adding
    /// along one line: `w0 sqrt(c)`, `c max(gamma, gamma_s)`) and the pure-damping bound
    /// (`damping_coordination` dashpots on one disc).
    pub max_stable_dt_s: f64,
    /// Which of the two sets `max_stable_dt_s`: "oscillation" or "damping".
    pub bound: &'static str,
}

/// What the setup check found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StabilityReport {
    /// Scheme analysed.
    pub scheme: Scheme,
    /// Coordination factor used.
    pub coordination: f64,
    /// Damping coordination factor used.
    pub damping_coordination: f64,
    /// All contact kinds of the scene.
    pub cases: Vec<ContactCase>,
    /// The time step that the protocol asks for (s).
    pub dt_s: f64,
    /// Steps per belt cycle at that step.
    pub steps_per_cycle: u64,
    /// Settling's scheme ([`crate::SettleScheme`] resolved against the run's).
    pub settle_scheme: Scheme,
    /// Smallest of the cases' bounds for settling's scheme (s): `max_stable_dt_s` where it is
    /// the run's.
    pub settle_max_stable_dt_s: f64,
    /// The case that sets it.
    pub settle_limiting_case: String,
    /// Settling's time step, a whole multiple of `dt_s` ([`crate::SettleStep`]).
    pub settle_dt_multiple: u64,
    /// Settling's time step, `settle_dt_multiple dt_s` (s).
    pub settle_dt_s: f64,
    /// Smallest of the cases' bounds (s).
    pub max_stable_dt_s: f64,
    /// The case that sets it.
    pub limiting_case: String,
    /// Shortest contact of the scene (s).
    pub shortest_contact_s: f64,
    /// `max_stable_dt_s / dt_s` (> 1 is stable).
    pub margin: f64,
    /// The overlap that the scene's fastest impact is expected to produce.
    pub impact: ImpactEstimate,
    /// `<d>` (m), for the messages in scene units.
    pub mean_diameter_m: f64,
    /// g (m/s^2), for the messages in scene units.
    pub gravity_m_s2: f64,
}

impl StabilityReport {
    /// Pure-oscillation bound `w dt` of the scheme (gamma = 0; dimensionless), for the messages:
    /// a constant of the scheme, computed on first use and kept for the process (its ray holds
    /// the roots on the unit circle, where every point takes the QR iterations, about 3 ms).
    pub fn scheme_max_w_dt(&self) -> f64 {
        scheme_bound(self.scheme, 0)
    }

    /// Pure-damping bound `gamma dt` of the scheme (w = 0; dimensionless), the same way.
    pub fn scheme_max_g_dt(&self) -> f64 {
        scheme_bound(self.scheme, 1)
    }
}

/// [`max_stable_dt`] of `scheme` on the unit ray along w (`axis` 0) or gamma (1), memoised.
fn scheme_bound(scheme: Scheme, axis: usize) -> f64 {
    static BOUNDS: [[OnceLock<f64>; 2]; 3] = [const { [const { OnceLock::new() }; 2] }; 3];
    let row = match scheme {
        Scheme::Gear6 => 0,
        Scheme::Gear5 => 1,
        Scheme::Verlet => 2,
    };
    *BOUNDS[row][axis].get_or_init(|| {
        let (w, gamma) = if axis == 0 { (1.0, 0.0) } else { (0.0, 1.0) };
        max_stable_dt(scheme, w, gamma)
    })
}

/// Packing fraction of a settled polydisperse bed of discs (random close packing), used to
/// estimate how far the top of the bed falls after the start from the placement lattice.
pub const PACKING_FRACTION: f64 = 0.82;

/// The deepest overlap the scene's fastest impact is expected to produce: the largest disc
/// squeezing the smallest against the bed (or the belt) at the fastest speed of the scene,
/// undamped, two springs in series: `delta = v sqrt(m_max / (2 Y))` (a single disc: `v
/// sqrt(m_i / Y)` against the belt). This is an estimate, not a bound: the paper's most violent
/// scenes (80 Hz, A_z = 1.5 `<d>`) estimate 0.72 of `d_min` and reach about 0.6.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImpactEstimate {
    /// Peak belt speed `2 pi f sqrt(A_x^2 + A_z^2)` (m/s).
    pub belt_speed_m_s: f64,
    /// Speed at which the top of the bed lands after the start (m/s): free fall over the height
    /// the bed loses when it packs from the placement lattice (pitch 1.05 d_max) to the packing
    /// fraction [`PACKING_FRACTION`].
    pub drop_speed_m_s: f64,
    /// Which of the two is the larger: "belt" or "start".
    pub source: &'static str,
    /// Expected overlap at that speed, as a fraction of the smallest diameter.
    pub overlap: f64,
    /// The overlap guard it is compared with (`Guards::max_overlap_fraction`).
    pub limit: f64,
    /// Largest impact speed (m/s) whose overlap stays within the guard.
    pub max_speed_m_s: f64,
    /// Smallest `Y / <m>` (1/s^2) for which the overlap stays within the guard.
    pub min_stiffness_per_s2: f64,
}

/// The impact estimate of a scene (see [`ImpactEstimate`]).
pub fn impact_estimate(model: &Model, protocol: &Protocol) -> ImpactEstimate {
    let b = &model.belt;
    let belt_speed_m_s = b.omega() * b.amplitude_x_m.hypot(b.amplitude_z_m);
    let (lo, hi) = (model.diameter_min_m, model.diameter_max_m);
    let pitch = LATTICE_PITCH * hi;
    let cols = ((model.width_m / pitch).floor() as usize).max(1);
    let rows = model.count.div_ceil(cols);
    let lattice_h = rows as f64 * pitch;
    let mean_d2 = (lo * lo + lo * hi + hi * hi) / 3.0;
    let packed_h = model.count as f64 * std::f64::consts::PI * mean_d2
        / (4.0 * model.width_m * PACKING_FRACTION);
    let drop = (lattice_h - packed_h).max(0.0);
    let drop_speed_m_s = (2.0 * model.gravity_m_s2 * drop).sqrt();
    let (v, source) = if drop_speed_m_s > belt_speed_m_s {
        (drop_speed_m_s, "start")
    } else {
        (belt_speed_m_s, "belt")
    };
    let k = model.contact.stiffness_per_s2;
    // Overlap per unit speed (s), as a fraction of the smaller diameter of the contact.
    let per_speed = if model.count > 1 {
        (model.mass_of(hi) / (2.0 * k)).sqrt() / lo
    } else {
        [lo, hi]
            .iter()
            .map(|&d| (model.mass_of(d) / k).sqrt() / d.min(model.mean_diameter_m))
            .fold(0.0, f64::max)
    };
    let overlap = v * per_speed;
    let limit = protocol.guards.max_overlap_fraction;
    ImpactEstimate {
        belt_speed_m_s,
        drop_speed_m_s,
        source,
        overlap,
        limit,
        max_speed_m_s: limit / per_speed,
        min_stiffness_per_s2: k * (overlap / limit).powi(2),
    }
}

/// How contacts add up on one disc in the stability bound.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Coordination {
    /// Contacts along one line in the combined (spring and dashpot) bound.
    pub contacts: f64,
    /// Dashpots on one disc in the pure-damping bound.
    pub dashpots: f64,
}

/// [`max_stable_dt`] of the rays already marched for one scene: contact kinds often share one
/// (every pair's pure-damping bound is the same), and each costs hundreds of eigenvalue
/// problems.
#[derive(Default)]
struct Bounds(Vec<((u64, u64), f64)>);

impl Bounds {
    fn get(&mut self, scheme: Scheme, w: f64, gamma: f64) -> f64 {
        let key = (w.to_bits(), gamma.to_bits());
        if let Some(&(_, dt)) = self.0.iter().find(|(k, _)| *k == key) {
            return dt;
        }
        let dt = max_stable_dt(scheme, w, gamma);
        self.0.push((key, dt));
        dt
    }
}

fn case(
    name: String,
    w0: f64,
    damping: f64,
    shear: f64,
    scheme: Scheme,
    coordination: Coordination,
    bounds: &mut Bounds,
) -> ContactCase {
    let wd2 = w0 * w0 - 0.25 * damping * damping;
    let contact_time_s = (wd2 > 0.0).then(|| std::f64::consts::PI / wd2.sqrt());
    let restitution = contact_time_s.map_or(0.0, |tc| (-0.5 * damping * tc).exp());
    let c = coordination.contacts;
    let w_eff = w0 * c.sqrt();
    let g_max = damping.max(shear);
    let combined = bounds.get(scheme, w_eff, c * g_max);
    // Pure damping: the dashpots of several contacts on one disc add their rates (normal and
    // shear alike act on the whole relative velocity); a spring does not relax this bound.
    let damped = bounds.get(scheme, 0.0, coordination.dashpots * g_max);
    let (max_stable_dt_s, bound) = if damped < combined {
        (damped, "damping")
    } else {
        (combined, "oscillation")
    };
    ContactCase {
        name,
        omega0_per_s: w0,
        damping_per_s: damping,
        shear_per_s: shear,
        contact_time_s,
        restitution,
        max_stable_dt_s,
        bound,
    }
}

/// The contact kinds of a scene: pairs of the smallest, mean and largest discs, each extreme
/// against the belt, and against the obstacle if there is one.
pub fn contact_cases(
    model: &Model,
    scheme: Scheme,
    coordination: Coordination,
) -> Vec<ContactCase> {
    let k = model.contact.stiffness_per_s2;
    let gn = model.contact.damping_normal_per_s;
    let gs = model.contact.damping_shear_per_s;
    let d = [
        ("d_min", model.diameter_min_m),
        ("<d>", model.mean_diameter_m),
        ("d_max", model.diameter_max_m),
    ];
    let mut out = Vec::new();
    let mut bounds = Bounds::default();
    for (a, (na, da)) in d.iter().enumerate() {
        for (nb, db) in d.iter().skip(a) {
            let meff = effective_mass(model.mass_of(*da), Some(model.mass_of(*db)));
            let w0 = (k / meff).sqrt();
            out.push(case(
                format!("pair {na}-{nb}"),
                w0,
                gn,
                gs,
                scheme,
                coordination,
                &mut bounds,
            ));
        }
    }
    let mut driven = |label: &str, other: Option<f64>| {
        for (n, di) in [d[0], d[2]] {
            let mi = model.mass_of(di);
            let ratio = effective_mass(mi, other) / mi;
            out.push(case(
                format!("{label} {n}"),
                (k / mi).sqrt(),
                gn * ratio,
                gs * ratio,
                scheme,
                coordination,
                &mut bounds,
            ));
        }
    };
    driven("belt", model.wall_disc_mass());
    if model.obstacle.is_some() {
        driven("obstacle", model.obstacle_mass());
    }
    out
}

/// Why a time step was refused.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// The full report (boxed: it is large, and errors travel by value).
    pub report: Box<StabilityReport>,
    /// Which check refused.
    pub kind: RefusalKind,
}

/// Which setup check refused a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RefusalKind {
    /// The time step is past the stability bound of a contact.
    TimeStep,
    /// Settling's time step is past the stability bound of a contact.
    SettleTimeStep,
    /// The contacts are too soft for the scene's fastest impact ([`ImpactEstimate`]).
    Impact,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.report;
        if self.kind == RefusalKind::Impact {
            let i = &r.impact;
            let g_m_per_d = |k: f64| k * r.mean_diameter_m / r.gravity_m_s2.max(f64::MIN_POSITIVE);
            return write!(
                f,
                "the contacts are too soft for the impacts of this scene: at the {} speed of \
                 {:.3} m/s ({}), the largest disc squeezing the smallest against the bed overlaps \
                 it by about {:.2} of its diameter, past the overlap guard {} (the estimate of \
                 `beltsim check`); the contacts bear impacts up to {:.3} m/s: use Y >= {:.3e} \
                 g<m>/<d> (Y/<m> >= {:.3e} 1/s^2), or a gentler {}",
                i.source,
                if i.source == "start" {
                    i.drop_speed_m_s
                } else {
                    i.belt_speed_m_s
                },
                if i.source == "start" {
                    "the top of the bed landing after the start from the placement lattice"
                } else {
                    "peak belt speed 2 pi f sqrt(A_x^2 + A_z^2)"
                },
                i.overlap,
                i.limit,
                i.max_speed_m_s,
                g_m_per_d(i.min_stiffness_per_s2),
                i.min_stiffness_per_s2,
                if i.source == "start" {
                    "start (a shallower bed)"
                } else {
                    "drive (smaller f, A_z or A_x)"
                }
            );
        }
        if self.kind == RefusalKind::SettleTimeStep {
            return write!(
                f,
                "settling's time step {} x dt = {:.4e} s is past the {} stability bound {:.4e} s \
                 of the contact '{}': use a multiple of at most {}, or \"auto\"",
                r.settle_dt_multiple,
                r.settle_dt_s,
                r.settle_scheme.name(),
                r.settle_max_stable_dt_s,
                r.settle_limiting_case,
                ((r.settle_max_stable_dt_s / r.dt_s).floor() as u64).max(1)
            );
        }
        let case = r.cases.iter().find(|c| c.name == r.limiting_case);
        write!(
            f,
            "time step dt = {:.4e} s ({} steps per cycle) is past the {} stability bound of the \
             contact '{}'",
            r.dt_s,
            r.steps_per_cycle,
            r.scheme.name(),
            r.limiting_case
        )?;
        if let Some(c) = case.filter(|c| c.bound == "damping") {
            write!(
                f,
                " (pure damping: damping = {:.4e} 1/s, {} dashpots on one disc: gamma_eff dt = \
                 {:.3}, past the scheme's pure-damping bound gamma dt <= {:.3})",
                c.damping_per_s.max(c.shear_per_s),
                r.damping_coordination,
                c.damping_per_s.max(c.shear_per_s) * r.damping_coordination * r.dt_s,
                r.scheme_max_g_dt()
            )?;
        } else if let Some(c) = case {
            write!(
                f,
                " (w0 = {:.4e} 1/s, damping = {:.4e} 1/s, coordination {}: w_eff dt = {:.3}, \
                 gamma_eff dt = {:.3}; the scheme alone allows w dt <= {:.3}, gamma dt <= {:.3})",
                c.omega0_per_s,
                c.damping_per_s.max(c.shear_per_s),
                r.coordination,
                c.omega0_per_s * r.coordination.sqrt() * r.dt_s,
                c.damping_per_s.max(c.shear_per_s) * r.coordination * r.dt_s,
                r.scheme_max_w_dt(),
                r.scheme_max_g_dt()
            )?;
        }
        write!(
            f,
            "; the largest safe dt is {:.4e} s (at least {} steps per cycle), or set dt = \"auto\"",
            r.max_stable_dt_s,
            steps_per_cycle_for(r.max_stable_dt_s, r.dt_s * r.steps_per_cycle as f64)
        )
    }
}

fn steps_per_cycle_for(dt_max: f64, period: f64) -> u64 {
    ((period / dt_max).ceil() as u64).max(1)
}

/// Resolve the protocol's time step for `model` and check it against the stability bounds.
///
/// Returns the report (with `dt_s` and `steps_per_cycle` filled in), or the refusal when the
/// step is past a bound and the check is on.
pub fn analyze(model: &Model, protocol: &Protocol) -> Result<StabilityReport, Refusal> {
    // A pure function of its inputs, asked twice for one run (the scene's check, then the
    // setup) and costing about 10 ms of CPU: the thread's last answer is kept.
    thread_local! {
        static LAST: RefCell<Option<Analysed>> = const { RefCell::new(None) };
    }
    LAST.with(|last| {
        if let Some((m, p, answer)) = &*last.borrow() {
            if m == model && p == protocol {
                return answer.clone();
            }
        }
        let answer = analyze_afresh(model, protocol);
        *last.borrow_mut() = Some((model.clone(), protocol.clone(), answer.clone()));
        answer
    })
}

/// The case with the smallest bound among `cases`, and that bound (s; infinite for none).
fn limiting(cases: &[ContactCase]) -> (String, f64) {
    cases
        .iter()
        .map(|c| (c.name.clone(), c.max_stable_dt_s))
        .fold((String::new(), f64::INFINITY), |acc, c| {
            if c.1 < acc.1 {
                c
            } else {
                acc
            }
        })
}

/// The inputs of an analysis and its answer.
type Analysed = (Model, Protocol, Result<StabilityReport, Refusal>);

/// [`analyze`] without the memo.
fn analyze_afresh(model: &Model, protocol: &Protocol) -> Result<StabilityReport, Refusal> {
    let scheme = protocol.scheme;
    let coordination = protocol.guards.coordination;
    let damping_coordination = protocol.guards.damping_coordination;
    let coordination_factors = Coordination {
        contacts: coordination,
        dashpots: damping_coordination,
    };
    let cases = contact_cases(model, scheme, coordination_factors);
    let (limiting_case, max_dt) = limiting(&cases);
    let settle_scheme = protocol.settle_scheme.scheme(scheme);
    let (settle_limiting_case, settle_max_dt) = if settle_scheme == scheme {
        (limiting_case.clone(), max_dt)
    } else {
        limiting(&contact_cases(model, settle_scheme, coordination_factors))
    };
    let shortest_contact_s = cases
        .iter()
        .map(|c| {
            c.contact_time_s
                .unwrap_or(std::f64::consts::PI / c.omega0_per_s.max(f64::MIN_POSITIVE))
        })
        .fold(f64::INFINITY, f64::min);
    let period = model.belt.period_s();
    let steps_per_cycle = match protocol.time_step {
        TimeStep::Paper => 2000,
        TimeStep::Seconds(dt) => steps_per_cycle_for(dt, period),
        TimeStep::Auto => {
            let target = (shortest_contact_s / protocol.steps_per_contact)
                .min(protocol.auto_stability_fraction * max_dt);
            steps_per_cycle_for(target, period)
        }
    };
    let dt_s = period / steps_per_cycle as f64;
    let settle_dt_multiple = match protocol.settle_step {
        SettleStep::Multiple(k) => k.max(1),
        // `max(1.0)` before the cast: a bound below dt, or none (NaN), settles at dt.
        SettleStep::Auto if settle_max_dt.is_finite() => {
            (protocol.auto_stability_fraction * settle_max_dt / dt_s)
                .floor()
                .max(1.0) as u64
        }
        SettleStep::Auto => 1,
    };
    let settle_dt_s = settle_dt_multiple as f64 * dt_s;
    let report = StabilityReport {
        scheme,
        coordination,
        damping_coordination,
        cases,
        dt_s,
        steps_per_cycle,
        settle_scheme,
        settle_max_stable_dt_s: settle_max_dt,
        settle_limiting_case,
        settle_dt_multiple,
        settle_dt_s,
        max_stable_dt_s: max_dt,
        limiting_case,
        shortest_contact_s,
        margin: max_dt / dt_s,
        impact: impact_estimate(model, protocol),
        mean_diameter_m: model.mean_diameter_m,
        gravity_m_s2: model.gravity_m_s2,
    };
    if protocol.guards.check_stability && dt_s > max_dt {
        return Err(Refusal {
            report: Box::new(report),
            kind: RefusalKind::TimeStep,
        });
    }
    // Only a multiple asked for can be past the bound: "auto" stays within it, or at dt.
    if protocol.guards.check_stability && settle_dt_s > settle_max_dt {
        return Err(Refusal {
            report: Box::new(report),
            kind: RefusalKind::SettleTimeStep,
        });
    }
    if protocol.guards.check_stability && !(report.impact.overlap <= report.impact.limit) {
        return Err(Refusal {
            report: Box::new(report),
            kind: RefusalKind::Impact,
        });
    }
    Ok(report)
}

#[cfg(test)]
mod tests;
