//! The rheology's viscous step: each step the shear rates and the equivalent viscosity
//! eta' of every fluid particle (lagged: from u^n, P^n), then either the explicit
//! Morris term added to the predictor's acceleration, or the implicit backward-Euler
//! solve on u* (PETSc, options prefix `-visc_`).

use super::viscous::{self, ImplicitViscosity, ViscousStats};
use super::yield_pressure;
use super::Effect;
use crate::rheology::{Rheology, YieldPressure};
use crate::sph::core::halo::{Ghosts, Halo};
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use std::borrow::Cow;

/// Per-particle rheology, kept when eta' varies or the viscous step is implicit.
pub struct RheologyStep {
    pub model: Rheology,
    /// The implicit solver; None for the explicit scheme.
    pub implicit: Option<ImplicitViscosity>,
    /// Equivalent viscosity of each fluid particle, Pa s (lagged: from u^n, P^n).
    pub eta: Vec<f64>,
    /// Shear rate of each fluid particle, 1/s.
    pub shear: Vec<f64>,
    /// The viscosity a fluid particle's wall pairs take: 0 on free-slip walls, eta' at the
    /// bed's normal stress under `yield_pressure = "overburden"` (basal Coulomb
    /// friction), else empty (eta').
    eta_wall: Vec<f64>,
    /// Gravity (m/s^2, one entry an axis), which the overburden yield pressure reads.
    gravity: Vec<f64>,
    /// The walls shear nothing (a basal law carries the bed's shear): their pairs take
    /// no viscosity and no share in the shear rate.
    free_slip: bool,
}

impl Effect for RheologyStep {
    fn name(&self) -> &'static str {
        if self.implicit.is_some() {
            "viscosity_implicit"
        } else {
            "viscosity_explicit"
        }
    }
    fn describe(&self) -> String {
        match self.model.yield_pressure() {
            Some(law) => format!("{}: rheology ({}), friction on the {} pressure", self.name(), self.model.name(), law.name()),
            None => format!("{}: rheology ({})", self.name(), self.model.name()),
        }
    }
}

impl RheologyStep {
    pub fn new<const D: usize>(
        model: Rheology,
        implicit: Option<ImplicitViscosity>,
        n_fluid: usize,
        gravity: &Vector<D>,
        free_slip: bool,
    ) -> RheologyStep {
        RheologyStep {
            free_slip,
            model,
            implicit,
            eta: vec![model.eta_max(); n_fluid],
            shear: vec![0.0; n_fluid],
            eta_wall: Vec::new(),
            gravity: gravity.iter().copied().collect(),
        }
    }

    /// Shear rates and eta' at the start of the step; with the explicit scheme, adds the
    /// viscous acceleration to `accel`.
    /// Under mpirun the ghosts' eta' comes from their owners before it is read.
    pub fn update<const D: usize>(
        &mut self,
        p: &Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        rho0: f64,
        accel: &mut [Vector<D>],
        halo: &Halo,
    ) {
        self.shear = viscous::shear_rates(p, nl, k, rho0, self.free_slip);
        let py = self.yield_pressure(p, rho0);
        self.eta = viscous::equivalent_viscosity(&self.model, &self.shear, &py);
        halo.refresh(&mut self.eta, Ghosts::Fluid);
        self.eta_wall = match self.model.yield_pressure() {
            _ if self.free_slip => vec![0.0; p.n_fluid],
            Some(YieldPressure::Overburden) => {
                let bed = yield_pressure::bed_pressure(p, nl, &self.gravity(), rho0, &py);
                viscous::equivalent_viscosity(&self.model, &self.shear, &bed)
            }
            _ => Vec::new(),
        };
        if self.implicit.is_none() {
            let (eta, wall) = (&self.eta, wall_viscosity(&self.eta, &self.eta_wall));
            viscous::explicit_acceleration(p, nl, k, |i| eta[i], |i| wall[i], rho0, accel);
        }
    }

    /// Gravity as a D-vector (the overburden and the bed's normal stress read it).
    fn gravity<const D: usize>(&self) -> Vector<D> {
        Vector::<D>::from_fn(|a, _| self.gravity[a])
    }

    /// The pressure the yield stress reads for each fluid particle
    /// (`fluid.rheology.yield_pressure`): the PPE's, or that floored by the overburden.
    pub fn yield_pressure<'a, const D: usize>(&self, p: &'a Particles<D>, rho0: f64) -> Cow<'a, [f64]> {
        match self.model.yield_pressure() {
            Some(YieldPressure::Overburden) => Cow::Owned(yield_pressure::overburden(p, &self.gravity(), rho0)),
            _ => Cow::Borrowed(&p.pressure[..p.n_fluid]),
        }
    }

    /// The implicit solve on u* (None with the explicit scheme).
    pub fn solve<const D: usize>(
        &mut self,
        p: &mut Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        rho0: f64,
        dt: f64,
        halo: &Halo,
    ) -> Option<crate::petsc::Result<ViscousStats>> {
        let wall = wall_viscosity(&self.eta, &self.eta_wall);
        let solver = self.implicit.as_mut()?;
        Some(solver.solve(p, nl, k, &self.eta, wall, rho0, dt, halo))
    }
}

/// The viscosity each fluid particle's wall pairs take: `eta_wall` where the rheology
/// sets one (the bed's normal stress under the overburden), else eta'.
fn wall_viscosity<'a>(eta: &'a [f64], eta_wall: &'a [f64]) -> &'a [f64] {
    if eta_wall.is_empty() {
        eta
    } else {
        eta_wall
    }
}
