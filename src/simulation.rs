//! The ISPH step pipeline (Shao & Lo 2003 projection), readable in one place:
//!
//! 1. predictor:  u* = u^n + dt (g + non-pressure forces) (viscous part implicit or
//!    explicit, eta' lagged from u^n, P^n; under `viscous.splitting =
//!    "pressure_increment"` the implicit solve also carries -grad P^n / rho, taken off
//!    again after it),  x* = x^n + dt (u* - dt g)
//! 2. neighbours at x*
//! 3. density at x*: raw sum (surface test, PPE source) and normalised (coefficients)
//! 4. PPE: -L(P) = -s with the source s of `ppe_source`, solved by PETSc
//! 5. wall pressures mirrored from the fluid
//! 6. corrector: u^{n+1} = u* - dt grad P / rho (corrected or symmetric gradient),
//!    x^{n+1} = x^n + dt (u^n + u^{n+1}) / 2
//! 7. post-step effects: particle shifting, outflow
//!
//! `Simulation::advance` is that list as calls, one method per stage; `stage` books each
//! one's wall time (less the stages nested in it) to `Timings`.

use crate::petsc::mpi;
use crate::rheology::Rheology;
use crate::scene::{Scene, ViscousScheme};
use crate::sph::core::density::DensityField;
use crate::sph::core::halo::{Ghosts, Halo};
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use crate::sph::core::timestep::{held_step, Limit, TimeStepper};
use crate::sph::decomposition::{Carried, Decomposition, DecompositionStats};
use crate::sph::effects::basal::BasalLaw;
use crate::sph::effects::outflow::Outflow;
use crate::sph::effects::rheology_step::RheologyStep;
use crate::sph::effects::shifting::Shifting;
use crate::sph::effects::viscous::{ImplicitViscosity, ViscousSplitting, PRESSURE_INCREMENT_FORCE};
use crate::sph::effects::{Effect, Force, ForceContext, Gravity, NewtonianViscosity, PostStep, PostStepContext, WallRepulsion};
use crate::sph::pressure::ppe_file::PpeDump;
use crate::sph::pressure::shao_lo::free_surface::DeficiencyTable;
use crate::sph::pressure::shao_lo::source::SourceTerm;
use crate::sph::pressure::shao_lo::ShaoLo;
use crate::sph::pressure::{PressureScheme, PressureSchemeKind, ProjectionReport, ProjectionStep, StepStart};
use std::time::Instant;

pub use crate::sph::error::SimError;

/// Seconds spent in each stage, summed over the run.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Timings {
    pub neighbours: f64,
    pub density: f64,
    pub ppe_assemble: f64,
    /// Copying the PPE matrix into PETSc and building the preconditioner (AMG setup).
    pub ppe_setup: f64,
    /// The Krylov iterations of the PPE.
    pub ppe_solve: f64,
    /// Shear rates, equivalent viscosity and the viscous step (0 without rheology).
    pub viscous: f64,
    /// Particle shifting (0 when the scene does not shift).
    pub shifting: f64,
    /// Writing output frames and closing (compressing) the output file (0 without --out).
    pub output: f64,
    /// Everything else: predictor and corrector updates, wall pressures, pressure gradient.
    pub other: f64,
    /// Under mpirun: migration, rebalancing and the ghosts gathered at each step's start.
    pub exchange: f64,
    /// Under mpirun: the particles gathered on rank 0 for the output frames.
    pub gather: f64,
    /// Seconds in each non-pressure force of the predictor (part of `other`); only the
    /// forces a scene runs appear.
    pub forces: std::collections::BTreeMap<&'static str, f64>,
}

/// The state a restart needs, read from an output frame (fluid particles only).
#[derive(Debug, Clone, Default)]
pub struct SavedState<const D: usize> {
    pub time: f64,
    pub step: u64,
    pub a_max: f64,
    /// The last step's dt (0 when the file does not say): a held step goes on from it.
    pub dt: f64,
    pub x: Vec<Vector<D>>,
    pub v: Vec<Vector<D>>,
    pub pressure: Vec<f64>,
    pub density: Vec<f64>,
}

/// What one step did.
#[derive(Debug, Clone)]
pub struct StepReport {
    pub dt: f64,
    pub limit: Limit,
    pub ppe_iterations: u32,
    pub ppe_unknowns: usize,
    pub ppe_residual: f64,
    pub surface_particles: usize,
    /// Iterations of the implicit viscous solve (both components), 0 when explicit.
    pub viscous_iterations: u32,
    /// The larger final residual norm (preconditioned, as PETSc reports it) of the two
    /// viscous solves, 0 when explicit.
    pub viscous_residual: f64,
    /// The pressure solve kept an earlier step's preconditioner.
    pub reused_preconditioner: bool,
}

/// A scene's simulation in D dimensions (2: a vertical section, 3: a volume).
pub struct Simulation<const D: usize> {
    pub scene: Scene,
    pub particles: Particles<D>,
    pub kernel: CubicSpline<D>,
    pub time: f64,
    pub step: u64,
    pub timings: Timings,
    pub warnings: Vec<String>,
    /// Steps whose PPE system is saved for offline study (`run --dump-ppe`).
    pub dump: Option<PpeDump>,
    /// PPE iterations summed over the run.
    pub ppe_iterations_total: u64,
    /// How many of the run's PPE solves each converged reason ended (`runout study`
    /// says which criterion stopped them).
    pub ppe_stops: std::collections::BTreeMap<String, u64>,
    rho0: f64,
    /// |g|, m/s^2.
    g: f64,
    /// Gravity vector, m/s^2 (the last axis vertical).
    gravity: Vector<D>,
    forces: Vec<Box<dyn Force<D>>>,
    neighbours: NeighbourList,
    pressure: Box<dyn PressureScheme<D>>,
    stepper: TimeStepper,
    rheology: Option<RheologyStep>,
    /// The bed's basal law (`[basal]`); the walls are then free-slip for the viscous step.
    basal: Option<BasalLaw>,
    /// The implicit viscous solve takes the last step's -grad P / rho as a force, and
    /// the corrector's pressure then acts as its change over the step
    /// (`viscous.splitting = "pressure_increment"`, `ViscousSplitting`).
    viscous_sees_pressure: bool,
    shifting: Option<Shifting>,
    outflow: Option<Outflow<D>>,
    a_max: f64,
    cfl_warned: bool,
    /// Seconds booked by stages nested in the one running (see `stage`).
    nested_s: f64,
    /// The largest rung of a held step (`timestep::held_step`), and the rung in use:
    /// the adaptive step under the pressure-increment splitting.
    held_top: Option<f64>,
    held: Option<f64>,
    /// The next step first rebuilds the neighbour list at x^n and sets the walls'
    /// pressures from the fluid's (after a frame and a restart, so that a restarted run
    /// carries the same pressure into its next step as the uninterrupted one).
    walls_afresh: bool,
    /// This rank's share of the particles under mpirun with more than one rank.
    domain: Option<Decomposition<D>>,
    /// Every fluid particle owned (one process).
    serial_halo: Halo,
    /// Rank 0 under mpirun: the whole layout, filled from every rank for the output.
    whole: Option<Whole<D>>,
    /// Fluid and wall particles of the whole layout.
    counts: (usize, usize),
    /// The deepest column of the release, m (`release_height`).
    release_height: f64,
}

/// The whole layout's per-particle state on rank 0 (see `Simulation::on_whole`).
struct Whole<const D: usize> {
    particles: Particles<D>,
    eta: Vec<f64>,
    shear: Vec<f64>,
    frozen: Vec<Option<Vector<D>>>,
    lost: usize,
}

impl<const D: usize> Simulation<D> {
    /// Lays out the scene and creates the pressure solver; PETSc must be initialised.
    /// The scene's `dim` must be D.
    pub fn new(scene: Scene) -> Result<Simulation<D>, SimError> {
        if scene.dim != D {
            return Err(SimError::Setup(format!("the scene is {}D (dim = {}), not {D}D", scene.dim, scene.dim)));
        }
        let dx = scene.resolution.dx;
        let kernel = CubicSpline::<D>::new(scene.h());
        let rho0 = scene.fluid.density;
        let mass = rho0 / kernel.lattice_sum(dx);
        let particles = crate::layout::particles::<D>(&scene, mass);
        if particles.n_fluid == 0 {
            return Err(SimError::Setup("the scene has no fluid particles".into()));
        }
        let gravity = Vector::<D>::from_fn(|a, _| scene.gravity[a]);
        let g = gravity.norm();
        let mut forces: Vec<Box<dyn Force<D>>> = vec![Box::new(Gravity(gravity))];
        if particles.n_wall() > 0 && scene.walls_spec.repulsion {
            // Energy scale of the flow: its deepest column. (The whole vertical extent
            // would make a long slope's repulsion stiff enough to launch toe particles.)
            let height = deepest_column(&particles, dx);
            forces.push(Box::new(WallRepulsion { r0: dx, strength: 10.0 * g.max(1e-3) * height }));
        }
        let h = scene.h();
        let basal = scene.basal.as_ref().map(|b| b.law(scene.pore_pressure_map.clone()));
        let free_slip = basal.is_some();
        let model = scene.fluid.model();
        let scheme = scene.viscous.scheme.unwrap_or(if model.is_newtonian() { ViscousScheme::Explicit } else { ViscousScheme::Implicit });
        let mut explicit_limit = None;
        let rheology = match (model, scheme) {
            (Rheology::Newtonian { viscosity: 0.0 }, _) => None,
            // A constant viscosity needs no per-particle state.
            (Rheology::Newtonian { viscosity }, ViscousScheme::Explicit) => {
                forces.push(Box::new(NewtonianViscosity { mu: viscosity, rho0, wall_mu: if free_slip { 0.0 } else { viscosity } }));
                None
            }
            (model, scheme) => {
                let implicit = match scheme {
                    ViscousScheme::Implicit => {
                        let rtol = scene.viscous.rtol.unwrap_or_else(|| crate::schema::number("viscous.rtol"));
                        let every = scene
                            .viscous
                            .rebuild_preconditioner_every
                            .unwrap_or_else(|| crate::schema::number("viscous.rebuild_preconditioner_every") as u32);
                        // Under mpirun the rows move between ranks every step: a kept
                        // hierarchy would no longer match its rows.
                        let every = if mpi::distributed() { 1 } else { every };
                        Some(ImplicitViscosity::new(rtol, every, D)?)
                    }
                    ViscousScheme::Explicit => {
                        explicit_limit = Some(0.125 * rho0 * h * h / model.eta_max());
                        None
                    }
                };
                Some(RheologyStep::new(model, implicit, particles.n_fluid, &gravity, free_slip))
            }
        };
        let splitting = scene.viscous.splitting.unwrap_or_default();
        let viscous_sees_pressure =
            splitting == ViscousSplitting::PressureIncrement && rheology.as_ref().is_some_and(|r| r.implicit.is_some());
        let mut warnings: Vec<String> = scene.releases.iter().flat_map(|r| r.input_warnings.iter().cloned()).collect();
        if splitting == ViscousSplitting::PressureIncrement && !viscous_sees_pressure {
            warnings.push("viscous.splitting = \"pressure_increment\" applies to the implicit viscous step only; this scene has none, so it is ignored".to_string());
        }
        // The pressure increment carries one step's pressure into the next, and every
        // change of dt kicks a resting material (its density correction scales with
        // 1/dt^2): the adaptive step is held on a ladder that divides the output
        // interval, below `PRESSURE_INCREMENT_FORCE` sqrt(h / g).
        let increment_cap = PRESSURE_INCREMENT_FORCE * (h / g.max(1e-9)).sqrt();
        let held_top = (viscous_sees_pressure && scene.time.dt.is_none()).then(|| {
            let interval = scene.output.interval;
            let base = increment_cap.min(scene.time.dt_max.unwrap_or(interval)).min(interval);
            interval / (interval / base * (1.0 - 1e-9)).ceil()
        });
        if let Some(dt) = scene.time.dt.filter(|&dt| viscous_sees_pressure && dt > increment_cap) {
            warnings.push(format!(
                "viscous.splitting = \"pressure_increment\" holds a material at rest only for dt <= {PRESSURE_INCREMENT_FORCE} sqrt(h / g) = {increment_cap:.3e} s; time.dt = {dt:e} s may let it creep"
            ));
        }
        let explicit_limit = forces.iter().filter_map(|f| f.dt_limit(h, rho0)).chain(explicit_limit).reduce(f64::min);
        let stepper = TimeStepper {
            fixed: scene.time.dt,
            cfl: scene.cfl(),
            force: scene.time.force,
            dt_max: scene.time.dt_max.unwrap_or(scene.output.interval),
            explicit_limit,
            h,
        };
        stepper.check_fixed(g).map_err(SimError::Setup)?;
        let pressure: Box<dyn PressureScheme<D>> = match scene.pressure.scheme {
            PressureSchemeKind::ShaoLo => Box::new(ShaoLo::new(
                &scene.solver.ppe_ksp_defaults(),
                if mpi::distributed() { 1 } else { scene.solver.rebuild_preconditioner_every },
                scene.solver.compression,
                SourceTerm { kind: scene.pressure.source, relaxation: scene.pressure.relaxation },
                scene.pressure.gradient,
                scene.free_surface.threshold,
                scene.free_surface.condition,
                scene.free_surface.depth,
                DeficiencyTable::new(&kernel, dx),
            )?),
        };
        // Under mpirun each rank builds the list of its own slab (`distribute`): the whole
        // layout's would cost every rank the one-process list's memory at the start.
        let neighbours = if mpi::distributed() {
            NeighbourList::default()
        } else {
            NeighbourList::build_with_walls(&particles.x, particles.n_fluid, kernel.support(), &particles.periods)
        };
        let outflow = Outflow::new(&particles, 2.0 * kernel.h);
        for msg in &warnings {
            crate::errln!("warning: {msg}");
        }
        if particles.n_wall() == 0 && g > 0.0 {
            let msg =
                "the scene has no walls (no [[box]], [[wall]] or [terrain]): nothing holds the fluid, which falls freely under gravity"
                    .to_string();
            crate::errln!("warning: {msg}");
            warnings.push(msg);
        }
        let counts = (particles.n_fluid, particles.n_wall());
        let release_height = deepest_column(&particles, dx);
        let serial_halo = Halo::serial(particles.n_fluid);
        Ok(Simulation {
            held_top,
            held: None,
            walls_afresh: false,
            domain: None,
            serial_halo,
            whole: None,
            counts,
            release_height,
            shifting: scene.shifting.map(|s| Shifting { model: s.model, coefficient: s.coefficient() }),
            scene,
            particles,
            kernel,
            time: 0.0,
            step: 0,
            timings: Timings::default(),
            warnings,
            dump: None,
            ppe_iterations_total: 0,
            ppe_stops: Default::default(),
            rho0,
            g,
            gravity,
            forces,
            neighbours,
            pressure,
            stepper,
            rheology,
            basal,
            viscous_sees_pressure,
            outflow,
            a_max: g,
            cfl_warned: false,
            nested_s: 0.0,
        })
    }

    pub fn ksp_type(&self) -> String {
        self.pressure.ksp_type()
    }

    pub fn pc_type(&self) -> String {
        self.pressure.pc_type()
    }

    /// The pressure solver in use, as PETSc options.
    pub fn pressure_solver_settings(&self) -> String {
        self.pressure.settings()
    }

    /// Every effect this scene runs, in pipeline order (what `runout check` lists).
    pub fn effects(&self) -> Vec<String> {
        let mut e: Vec<String> = self.forces.iter().map(|f| f.describe()).collect();
        e.extend(self.rheology.iter().map(|r| {
            if self.viscous_sees_pressure {
                format!("{} carrying the last step's pressure (pressure_increment)", r.describe())
            } else {
                r.describe()
            }
        }));
        e.extend(self.basal.iter().map(|b| b.describe()));
        e.push(self.pressure.describe());
        e.extend(self.post_step_effects().map(|p| p.describe()));
        for (a, per) in self.particles.periods.iter().enumerate() {
            if per.is_some() {
                e.push(format!("periodic {}", crate::sph::core::space::axis_names(D)[a]));
            }
        }
        e
    }

    /// The step the scene will take and what limits it: the fixed dt, or the adaptive
    /// one at the dam-break front speed 2 sqrt(g H) of the fluid's deepest column H (on
    /// a long slope the flow is faster than that where it has fallen far; `check` then
    /// underestimates the steps), on its ladder under the pressure-increment splitting.
    pub fn dt_estimate(&self) -> (f64, Limit) {
        let p = &self.particles;
        let height = deepest_column(p, p.spacing);
        let (dt, limit) = self.stepper.choose(2.0 * (self.g * height).sqrt(), self.g);
        match self.held_top {
            Some(top) => (held_step(top, None, dt, 0.0), Limit::Held),
            None => (dt, limit),
        }
    }

    /// The names of the predictor's effects (the forces and the rheology's viscous step),
    /// as the summary's `forces` lists them.
    pub fn force_names(&self) -> Vec<&'static str> {
        self.forces.iter().map(|f| f.name()).chain(self.rheology.iter().map(|r| r.name())).collect()
    }

    /// The post-step effects the scene runs, in order.
    fn post_step_effects(&self) -> impl Iterator<Item = &dyn Effect> + '_ {
        let shifting = self.shifting.as_ref().map(|s| s as &dyn Effect);
        let outflow = self.outflow.as_ref().map(|o| o as &dyn Effect);
        shifting.into_iter().chain(outflow)
    }

    /// The material's rheology model name.
    pub fn rheology_name(&self) -> &'static str {
        self.scene.fluid.model().name()
    }

    /// (eta', gammadot) of the fluid particles when the scene tracks them.
    pub fn rheology_fields(&self) -> Option<(&[f64], &[f64])> {
        self.rheology.as_ref().map(|r| (r.eta.as_slice(), r.shear.as_slice()))
    }

    /// The pressure the yield stress reads for each fluid particle at the current state,
    /// when the scene has a rheology (`fluid.rheology.yield_pressure`).
    pub fn yield_pressure(&self) -> Option<Vec<f64>> {
        self.rheology.as_ref().map(|r| r.yield_pressure(&self.particles, self.rho0).into_owned())
    }

    /// KSP and PC types of the implicit viscous solve, if there is one.
    pub fn viscous_solver(&self) -> Option<(String, String)> {
        self.rheology.as_ref().and_then(|r| r.implicit.as_ref()).map(|s| (s.ksp_type(), s.pc_type()))
    }

    /// Largest fluid speed (over every rank).
    pub fn u_max(&self) -> f64 {
        match &self.domain {
            None => self.particles.max_speed(),
            Some(d) => d.halo.max_owned(self.particles.v.iter().map(|v| v.norm())),
        }
    }

    /// Fluid and wall particles of the whole scene (over every rank).
    pub fn particle_counts(&self) -> (usize, usize) {
        self.counts
    }

    /// What the decomposition did, under mpirun with more than one rank.
    pub fn decomposition_stats(&self) -> Option<&DecompositionStats> {
        self.domain.as_ref().map(|d| &d.stats)
    }

    /// Splits the particles across the ranks (under mpirun with more than one rank;
    /// nothing otherwise). Every rank has laid out (and restored) the whole scene; from
    /// here each keeps its slab and ghosts, and rank 0 keeps the whole layout for the
    /// output.
    pub fn distribute(&mut self) -> Result<(), SimError> {
        if !mpi::distributed() || self.domain.is_some() {
            return Ok(());
        }
        if mpi::rank() == 0 {
            self.whole = Some(Whole {
                particles: self.particles.clone(),
                eta: self.rheology.as_ref().map(|r| r.eta.clone()).unwrap_or_default(),
                shear: self.rheology.as_ref().map(|r| r.shear.clone()).unwrap_or_default(),
                frozen: self.outflow.as_ref().map(|o| o.frozen.clone()).unwrap_or_default(),
                lost: 0,
            });
        }
        let mut c = carried(&mut self.rheology, &mut self.outflow);
        let d = Decomposition::new(&mut self.particles, &mut c, self.kernel.support(), self.kernel.h).map_err(SimError::Setup)?;
        self.domain = Some(d);
        self.rebuild_neighbours();
        Ok(())
    }

    /// Runs `f` on the whole simulation: on one process on `self`; under mpirun on rank
    /// 0, with every rank's owned particles gathered into the whole layout in global
    /// order (wall pressures included), and None on the other ranks. Collective: the
    /// output frames call it.
    pub fn on_whole<T>(&mut self, f: impl FnOnce(&Simulation<D>) -> T) -> Option<T> {
        let Some(d) = self.domain.as_mut() else { return Some(f(self)) };
        let t0 = Instant::now();
        let records = {
            let c = carried(&mut self.rheology, &mut self.outflow);
            d.gather(&self.particles, &c)
        };
        let Some(records) = records else {
            self.timings.gather += t0.elapsed().as_secs_f64();
            return None;
        };
        let mut whole = self.whole.take().expect("rank 0 keeps the whole layout");
        {
            let mut c = Carried {
                eta: self.rheology.is_some().then_some(&mut whole.eta),
                shear: self.rheology.is_some().then_some(&mut whole.shear),
                frozen: self.outflow.is_some().then_some(&mut whole.frozen),
            };
            crate::sph::decomposition::write_gathered(&mut whole.particles, &mut c, &records);
        }
        whole.lost = whole.frozen.iter().filter(|f| f.is_some()).count();
        // The closure sees a one-process simulation: no collective may run on rank 0 alone.
        let domain = self.domain.take();
        self.swap_whole(&mut whole);
        self.timings.gather += t0.elapsed().as_secs_f64();
        let out = f(self);
        self.swap_whole(&mut whole);
        self.domain = domain;
        self.whole = Some(whole);
        Some(out)
    }

    /// Exchanges the local state with the whole layout's (see `on_whole`).
    fn swap_whole(&mut self, whole: &mut Whole<D>) {
        std::mem::swap(&mut self.particles, &mut whole.particles);
        if let Some(r) = self.rheology.as_mut() {
            std::mem::swap(&mut r.eta, &mut whole.eta);
            std::mem::swap(&mut r.shear, &mut whole.shear);
        }
        if let Some(o) = self.outflow.as_mut() {
            std::mem::swap(&mut o.frozen, &mut whole.frozen);
            std::mem::swap(&mut o.lost, &mut whole.lost);
        }
    }

    /// The ghost pattern the numerics refresh through.
    fn halo(&self) -> &Halo {
        self.domain.as_ref().map_or(&self.serial_halo, |d| &d.halo)
    }

    fn rebuild_neighbours(&mut self) {
        let p = &self.particles;
        self.neighbours = NeighbourList::build_with_walls(&p.x, p.n_fluid, self.kernel.support(), &p.periods);
    }

    /// Under mpirun, the start of a step: the ghosts refreshed, or (when the particles
    /// have moved far enough) migrated to the ranks whose slabs they are in, the slabs
    /// rebalanced when the counts drift apart, the ghosts gathered afresh and the
    /// neighbour list (which indexes them) rebuilt at x^n.
    fn redistribute(&mut self) -> Result<(), SimError> {
        let Some(d) = self.domain.as_mut() else { return Ok(()) };
        let mut c = carried(&mut self.rheology, &mut self.outflow);
        if d.redistribute(&mut self.particles, &mut c).map_err(SimError::Setup)? {
            self.rebuild_neighbours();
        }
        Ok(())
    }

    /// The fluid particles this rank owns, 0..n (every fluid particle on one process):
    /// what a quantity summed or maximised over the ranks reads.
    pub fn owned_fluid(&self) -> usize {
        self.domain.as_ref().map_or(self.particles.n_fluid, |d| d.halo.n_owned)
    }

    /// Reduces per-rank partial values element-wise over the ranks, in place, once the
    /// particles are distributed (before `distribute` every rank holds the whole layout
    /// and its values are already whole).
    pub fn combine_over_ranks(&self, values: &mut [f64], op: mpi::Op) {
        if self.domain.is_some() {
            mpi::allreduce(values, op);
        }
    }

    /// Largest x of a fluid particle still in the domain.
    pub fn front(&self) -> f64 {
        let p = &self.particles;
        (0..p.n_fluid).filter(|&i| !self.is_lost(i)).map(|i| p.x[i][0]).fold(f64::NEG_INFINITY, f64::max)
    }

    /// The centre of mass of the fluid in the domain (equal masses: the mean position,
    /// as stored: a periodic axis's wrapped one); NaN when no fluid is left. On the whole
    /// layout (`on_whole`).
    pub fn mass_centre(&self) -> Vector<D> {
        let p = &self.particles;
        let (sum, n) = (0..p.n_fluid).filter(|&i| !self.is_lost(i)).fold((Vector::<D>::zeros(), 0usize), |(s, n), i| (s + p.x[i], n + 1));
        if n == 0 {
            Vector::<D>::from_element(f64::NAN)
        } else {
            sum / n as f64
        }
    }

    /// The centre of mass as [t, x, y, z] (y = 0 in 2D), the summary's record.
    pub fn mass_centre_record(&self) -> [f64; 4] {
        let c = self.mass_centre();
        [self.time, c[0], if D == 3 { c[1] } else { 0.0 }, c[D - 1]]
    }

    /// Whether fluid particle i has left the domain (see `sph::outflow`).
    pub fn is_lost(&self, i: usize) -> bool {
        self.outflow.as_ref().is_some_and(|o| o.is_lost(i))
    }

    /// Largest acceleration of the last step (the next adaptive step's force limit).
    pub fn a_max(&self) -> f64 {
        self.a_max
    }

    /// Drops what the solvers keep from step to step (kept preconditioners): called at
    /// every output frame, so that a run restarted from a frame goes on exactly as the
    /// uninterrupted run did.
    pub fn start_afresh(&mut self) {
        self.pressure.start_afresh();
        self.walls_afresh = self.viscous_sees_pressure;
        if let Some(v) = self.rheology.as_mut().and_then(|r| r.implicit.as_mut()) {
            v.expire_preconditioners();
        }
    }

    /// Puts the simulation in a saved state (a restart from an output frame): the fluid
    /// particles' positions, velocities, pressure and density, the time, the step count
    /// and the last step's largest acceleration. The neighbour list is rebuilt at the
    /// restored positions (under mpirun by `distribute`, for each slab). The
    /// uninterrupted run had it from the last predictor's x*, which differs only in pairs
    /// at the edge of the support, where W vanishes.
    pub fn restore(&mut self, state: &SavedState<D>) -> Result<(), SimError> {
        let p = &mut self.particles;
        let nf = p.n_fluid;
        for (name, n) in [
            ("positions", state.x.len()),
            ("velocities", state.v.len()),
            ("pressure", state.pressure.len()),
            ("density", state.density.len()),
        ] {
            if n != nf {
                return Err(SimError::Setup(format!("the restart frame has {n} values of {name} for {nf} fluid particles")));
            }
        }
        p.x[..nf].copy_from_slice(&state.x);
        p.v[..nf].copy_from_slice(&state.v);
        p.pressure[..nf].copy_from_slice(&state.pressure);
        p.density[..nf].copy_from_slice(&state.density);
        self.time = state.time;
        self.step = state.step;
        self.a_max = state.a_max;
        if self.held_top.is_some() && state.dt > 0.0 {
            self.held = Some(state.dt);
        }
        self.walls_afresh = self.viscous_sees_pressure;
        if !mpi::distributed() {
            self.neighbours = NeighbourList::build_with_walls(&p.x, p.n_fluid, self.kernel.support(), &p.periods);
        }
        if let Some(out) = self.outflow.as_mut() {
            out.freeze(p);
        }
        Ok(())
    }

    /// Fluid particles that have left the domain so far (over every rank).
    pub fn lost_particles(&self) -> usize {
        self.outflow.as_ref().map_or(0, |o| self.lost_particles_of(o))
    }

    /// `lost_particles` by `outflow` (under mpirun: the owned ones, over every rank).
    fn lost_particles_of(&self, outflow: &Outflow<D>) -> usize {
        match &self.domain {
            None => outflow.lost(),
            Some(d) => mpi::sum_count((0..d.halo.n_owned).filter(|&i| outflow.is_lost(i)).count() as u64) as usize,
        }
    }

    /// Kinetic energy of the bulk of the fluid: all but the fastest 1 % of the particles
    /// in the domain (J per metre of depth). A few stray particles sliding on down a
    /// slope (their p ~ 0 leaves them no Coulomb friction) would otherwise keep a
    /// deposit that is at rest from ever counting as stopped.
    pub fn kinetic_energy_bulk(&self) -> f64 {
        0.5 * self.particles.mass * self.bulk_squared_speeds().iter().sum::<f64>()
    }

    /// The squared speeds of the bulk of the fluid, ascending: every particle in the
    /// domain but the fastest 1 %.
    fn bulk_squared_speeds(&self) -> Vec<f64> {
        let p = &self.particles;
        let mut v2: Vec<f64> = (0..p.n_fluid).filter(|&i| !self.is_lost(i)).map(|i| p.v[i].norm_squared()).collect();
        let keep = v2.len() - (0.01 * v2.len() as f64).ceil() as usize;
        v2.sort_unstable_by(|a, b| a.total_cmp(b));
        v2.truncate(keep);
        v2
    }

    /// The largest speed of the bulk of the fluid: all but the fastest 1 % of the
    /// particles in the domain (m/s), the rest test's measure (`RestCriterion`).
    pub fn bulk_speed(&self) -> f64 {
        self.bulk_squared_speeds().last().map_or(0.0, |v2| v2.sqrt())
    }

    /// The deepest column of the release (m), the height the rest test scales with.
    pub fn release_height(&self) -> f64 {
        self.release_height
    }

    /// |g|, m/s^2.
    pub fn gravity_magnitude(&self) -> f64 {
        self.g
    }

    /// Kinetic energy of the fluid (J per metre of depth).
    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        0.5 * p.mass * p.v[..p.n_fluid].iter().map(|v| v.norm_squared()).sum::<f64>()
    }

    /// Advances one step, no further than `t_stop`.
    pub fn advance(&mut self, t_stop: f64) -> Result<StepReport, SimError> {
        // Under mpirun the first step splits the layout if the caller has not.
        self.distribute()?;
        if self.domain.is_some() {
            self.stage(Stage::Exchange, |s| s.redistribute())?;
        }
        let (dt, limit) = self.stage(Stage::Other, |s| s.choose_dt(t_stop));
        let (start, viscous) = self.stage(Stage::Other, |s| s.predict(dt))?;
        self.stage(Stage::Neighbours, |s| s.find_neighbours());
        let density = self.stage(Stage::Density, |s| s.density());
        let ppe = self.project(&start, &density, dt)?;
        let a_max = ppe.a_max;
        if self.shifting.is_some() {
            self.stage(Stage::Shifting, |s| s.shift(&density, dt));
        }
        self.remove_outflow(&density, dt);
        self.a_max = a_max;
        self.time += dt;
        self.step += 1;
        Ok(StepReport {
            dt,
            limit,
            ppe_iterations: ppe.iterations,
            ppe_unknowns: ppe.unknowns,
            ppe_residual: ppe.residual,
            surface_particles: mpi::sum_count(density.surface[..self.halo().n_owned].iter().filter(|&&s| s).count() as u64) as usize,
            viscous_iterations: viscous.0,
            viscous_residual: viscous.1,
            reused_preconditioner: ppe.reused,
        })
    }

    /// Runs one stage of the step and books its wall time, less that of the stages
    /// nested in it, to `stage`.
    fn stage<T>(&mut self, stage: Stage, run: impl FnOnce(&mut Self) -> T) -> T {
        let outer = std::mem::take(&mut self.nested_s);
        let started = Instant::now();
        let out = run(self);
        let elapsed = started.elapsed().as_secs_f64();
        self.timings.book(stage, elapsed - self.nested_s);
        self.nested_s = outer + elapsed;
        out
    }

    /// The step size and what limits it; a fixed dt past the CFL limit is warned about
    /// once, and an adaptive step lands on `t_stop` without a sliver of a step.
    fn choose_dt(&mut self, t_stop: f64) -> (f64, Limit) {
        let u_max = self.u_max();
        let (mut dt, mut limit) = self.stepper.choose(u_max, self.a_max);
        if let Some(top) = self.held_top {
            dt = held_step(top, self.held, dt, self.time);
            self.held = Some(dt);
            limit = Limit::Held;
        }
        if self.stepper.fixed.is_some() {
            if u_max * dt > self.stepper.cfl * self.kernel.h && !self.cfl_warned {
                let msg = format!(
                    "fixed time.dt = {dt:e} s exceeds the CFL limit cfl h / u_max = {:.3e} s at t = {:.4} s (u_max = {u_max:.3} m/s); results may be inaccurate",
                    self.stepper.cfl * self.kernel.h / u_max,
                    self.time
                );
                crate::errln!("warning: {msg}");
                self.warnings.push(msg);
                self.cfl_warned = true;
            }
        } else if t_stop > self.time && self.time + 2.0 * dt > t_stop {
            // The PPE's density term scales with 1/dt^2, so a tiny step would kick the
            // particles. Within two steps of t_stop, split what is left into equal steps
            // of at least dt/2.
            let left = t_stop - self.time;
            // Round-off in the summed time (left = dt (1 + 1e-12)) must not turn the
            // one step that lands into two half steps: the PPE's density term scales
            // with 1/dt^2, and the halved step kicks the flow at every frame.
            let n = (left / dt * (1.0 - 1e-9)).ceil().max(1.0);
            dt = left / n;
            limit = Limit::Output;
        }
        (dt, limit)
    }

    /// Stage 1, the predictor: u* = u^n + dt (g + forces + viscous) and
    /// x* = x^n + dt (u* - dt g). Returns the state at the start of the step and the
    /// implicit viscous solve's iterations and residual.
    fn predict(&mut self, dt: f64) -> Result<(StepStart<D>, (u32, f64)), SimError> {
        let rho0 = self.rho0;
        let nf = self.particles.n_fluid;
        if self.walls_afresh {
            self.rebuild_neighbours();
            let halo = self.domain.as_ref().map_or(&self.serial_halo, |d| &d.halo);
            self.pressure.set_wall_pressures(&mut self.particles, &self.neighbours, &self.kernel, &self.gravity, halo);
            self.walls_afresh = false;
        }
        // Forces use the neighbour list of the previous step's x*: pairs that entered
        // the support since then contribute with W ~ 0 at its edge.
        let mut accel = vec![Vector::<D>::zeros(); nf];
        {
            let ctx = ForceContext { particles: &self.particles, neighbours: &self.neighbours, kernel: &self.kernel, dt, gravity: self.g };
            for f in &self.forces {
                let tf = Instant::now();
                f.accumulate(&ctx, &mut accel);
                *self.timings.forces.entry(f.name()).or_insert(0.0) += tf.elapsed().as_secs_f64();
            }
        }
        if self.rheology.is_some() {
            self.stage(Stage::Viscous, |s| {
                let rs = s.rheology.as_mut().expect("checked above");
                let halo = s.domain.as_ref().map_or(&s.serial_halo, |d| &d.halo);
                rs.update(&s.particles, &s.neighbours, &s.kernel, rho0, &mut accel, halo);
            });
        }
        // The force criterion must see the predictor's acceleration (gravity), not only
        // the net one: at rest the net acceleration vanishes but x* still moves dt^2 g.
        let a_pred = self.halo().max_owned(accel.iter().map(|a| a.norm()));
        let p = &mut self.particles;
        let start = StepStart { x: p.x[..nf].to_vec(), v: p.v[..nf].to_vec(), a_pred };
        for (v, a) in p.v[..nf].iter_mut().zip(&accel) {
            *v += a * dt;
        }
        let mut viscous = (0, 0.0);
        if self.rheology.as_ref().is_some_and(|r| r.implicit.is_some()) {
            // The viscous solve sees the last step's pressure force, taken off again after
            // it, so that the corrector applies only the pressure's change
            // (`ViscousSplitting::PressureIncrement`).
            let pressure_accel = self.viscous_sees_pressure.then(|| {
                let p = &self.particles;
                self.pressure.pressure_acceleration(p, &self.neighbours, &self.kernel, rho0)
            });
            if let Some(a) = &pressure_accel {
                for (v, a) in self.particles.v[..nf].iter_mut().zip(a) {
                    *v += a * dt;
                }
            }
            // The bed resists the whole driving force, the last pressure force included,
            // and the viscous step carries its friction into the material.
            self.basal_step(dt);
            viscous = self.stage(Stage::Viscous, |s| s.implicit_viscous_step(dt))?;
            if let Some(a) = &pressure_accel {
                for (v, a) in self.particles.v[..nf].iter_mut().zip(a) {
                    *v -= a * dt;
                }
            }
        } else {
            self.basal_step(dt);
        }
        if let Some(d) = &self.domain {
            d.halo.refresh_vectors(&mut self.particles.v[..nf]);
        }
        // x* leaves out gravity's dt^2 g: the PPE's wall mirror already carries the
        // hydrostatic part, and a source that also saw the fluid sink into the walls
        // would count gravity twice (the fluid would lift off the floor).
        let g = self.gravity;
        let p = &mut self.particles;
        for i in 0..nf {
            p.x[i] += (p.v[i] - g * dt) * dt;
        }
        Ok((start, viscous))
    }

    /// The basal law's friction on the velocities, if the scene has one; booked with the
    /// viscous step.
    fn basal_step(&mut self, dt: f64) {
        let Some(law) = self.basal.take() else { return };
        self.stage(Stage::Viscous, |s| {
            let halo = s.domain.as_ref().map_or(&s.serial_halo, |d| &d.halo);
            law.apply(&mut s.particles, &s.neighbours, &s.gravity, s.rho0, dt, halo);
        });
        self.basal = Some(law);
    }

    /// The implicit viscous step (backward Euler, eta' lagged) on u*: (iterations,
    /// residual).
    fn implicit_viscous_step(&mut self, dt: f64) -> Result<(u32, f64), SimError> {
        let Some(rs) = self.rheology.as_mut() else { return Ok((0, 0.0)) };
        let halo = self.domain.as_ref().map_or(&self.serial_halo, |d| &d.halo);
        let Some(stats) = rs.solve(&mut self.particles, &self.neighbours, &self.kernel, self.rho0, dt, halo) else { return Ok((0, 0.0)) };
        let stats = stats?;
        for s in &stats.components {
            SimError::check_solve("viscous", s, self.step + 1, self.time + dt)?;
        }
        Ok((stats.iterations, stats.components.iter().map(|s| s.residual_norm).fold(0.0, f64::max)))
    }

    /// Stage 2: neighbours at x*.
    fn find_neighbours(&mut self) {
        let p = &mut self.particles;
        p.wrap();
        self.neighbours = NeighbourList::build_with_walls(&p.x, p.n_fluid, self.kernel.support(), &p.periods);
    }

    /// Stage 3: density at x*, raw (surface test, PPE source) and normalised.
    fn density(&mut self) -> DensityField {
        let nf = self.particles.n_fluid;
        let mut density =
            DensityField::compute(&self.particles, &self.neighbours, &self.kernel, self.rho0, self.scene.free_surface.threshold);
        if let Some(d) = &self.domain {
            d.halo.refresh(&mut density.raw, Ghosts::Fluid);
            d.halo.refresh(&mut density.normalised, Ghosts::Fluid);
            d.halo.refresh_flags(&mut density.surface);
        }
        self.particles.density[..nf].copy_from_slice(&density.normalised);
        density
    }

    /// Stages 4-6: the pressure scheme's projection (for Shao & Lo: the PPE assembled
    /// and solved, wall pressures, the corrector). Its own stage times are booked here.
    fn project(&mut self, start: &StepStart<D>, density: &DensityField, dt: f64) -> Result<ProjectionReport, SimError> {
        let mut step = ProjectionStep {
            particles: &mut self.particles,
            neighbours: &self.neighbours,
            kernel: &self.kernel,
            density,
            start,
            rho0: self.rho0,
            gravity: self.gravity,
            dt,
            step: self.step + 1,
            time: self.time,
            dump: self.dump.as_mut(),
            scene_name: &self.scene.name,
            halo: self.domain.as_ref().map_or(&self.serial_halo, |d| &d.halo),
            global_id: self.domain.as_ref().map_or(&[], |d| d.gid.as_slice()),
        };
        let report = self.pressure.project(&mut step)?;
        let t = &report.times;
        self.timings.ppe_assemble += t.assemble_s;
        self.timings.ppe_setup += t.setup_s;
        self.timings.ppe_solve += t.solve_s;
        self.timings.other += t.correct_s;
        self.ppe_iterations_total += report.iterations as u64;
        if !report.stopped_by.is_empty() {
            *self.ppe_stops.entry(report.stopped_by.clone()).or_default() += 1;
        }
        Ok(report)
    }

    /// Post-step: particle shifting.
    fn shift(&mut self, density: &DensityField, dt: f64) {
        if let Some(mut sh) = self.shifting.take() {
            self.post_step(&mut sh, density, dt);
            self.shifting = Some(sh);
        }
    }

    /// Post-step: particles that left the domain are frozen, with a warning.
    fn remove_outflow(&mut self, density: &DensityField, dt: f64) {
        let Some(mut out) = self.outflow.take() else { return };
        if self.domain.is_none() {
            self.post_step(&mut out, density, dt);
            self.outflow = Some(out);
            return;
        }
        // Under mpirun each rank freezes its own particles and its ghosts, and its count
        // would be its own: the warning counts the owned ones over every rank, said once.
        let before = self.lost_particles_of(&out);
        let _ = self.apply_post_step(&mut out, density, dt);
        let after = self.lost_particles_of(&out);
        self.outflow = Some(out);
        if after > before {
            let msg = format!(
                "{} fluid particle(s) left the domain the walls span at t = {:.4} s and were frozen there ({after} in all)",
                after - before,
                self.time + dt
            );
            self.warn_capped(msg, mpi::rank() == 0);
        }
    }

    /// Applies a post-step effect (taken out of `self` for the call); a warning it gives
    /// is printed and kept, up to 20.
    fn post_step(&mut self, effect: &mut dyn PostStep<D>, density: &DensityField, dt: f64) {
        if let Some(msg) = self.apply_post_step(effect, density, dt) {
            self.warn_capped(msg, true);
        }
    }

    /// Applies a post-step effect and returns the warning it gives.
    fn apply_post_step(&mut self, effect: &mut dyn PostStep<D>, density: &DensityField, dt: f64) -> Option<String> {
        let mut ctx = PostStepContext {
            particles: &mut self.particles,
            neighbours: &self.neighbours,
            kernel: &self.kernel,
            rho0: self.rho0,
            surface: &density.surface,
            dt,
            time: self.time + dt,
        };
        effect.apply(&mut ctx)
    }

    /// Keeps a warning of the step, up to 20, and prints it when `print` (a warning
    /// counted over every rank is printed by rank 0 alone).
    fn warn_capped(&mut self, msg: String, print: bool) {
        if self.warnings.len() < 20 {
            if print {
                crate::errln!("warning: {msg}");
            }
            self.warnings.push(msg);
        }
    }
}

/// The state beside `Particles` that travels with a particle between ranks.
fn carried<'a, const D: usize>(rheology: &'a mut Option<RheologyStep>, outflow: &'a mut Option<Outflow<D>>) -> Carried<'a, D> {
    let (eta, shear) = match rheology.as_mut() {
        Some(r) => (Some(&mut r.eta), Some(&mut r.shear)),
        None => (None, None),
    };
    Carried { eta, shear, frozen: outflow.as_mut().map(|o| &mut o.frozen) }
}

/// The stages a step's wall time is booked to (`Timings`).
#[derive(Debug, Clone, Copy)]
enum Stage {
    Exchange,
    Neighbours,
    Density,
    Viscous,
    Shifting,
    Other,
}

impl Timings {
    fn book(&mut self, stage: Stage, seconds: f64) {
        let slot = match stage {
            Stage::Exchange => &mut self.exchange,
            Stage::Neighbours => &mut self.neighbours,
            Stage::Density => &mut self.density,
            Stage::Viscous => &mut self.viscous,
            Stage::Shifting => &mut self.shifting,
            Stage::Other => &mut self.other,
        };
        *slot += seconds;
    }
}

/// The thickest vertical column of fluid at the start, on dx-wide bins of the
/// horizontal axes.
fn deepest_column<const D: usize>(p: &Particles<D>, dx: f64) -> f64 {
    let mut columns: std::collections::HashMap<[i64; 2], (f64, f64)> = std::collections::HashMap::new();
    for x in &p.x[..p.n_fluid] {
        let mut bin = [0i64; 2];
        for a in 0..D - 1 {
            bin[a] = (x[a] / dx).floor() as i64;
        }
        let c = columns.entry(bin).or_insert((f64::INFINITY, f64::NEG_INFINITY));
        c.0 = c.0.min(x[D - 1]);
        c.1 = c.1.max(x[D - 1]);
    }
    columns.values().map(|(lo, hi)| hi - lo + dx).fold(dx, f64::max)
}
