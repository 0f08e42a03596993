//! The effects a scene may switch on, each in its own file behind a small trait: the
//! predictor's forces (`Force`: gravity, Newtonian viscosity, wall repulsion), the
//! rheology's viscous operators and implicit solve (`viscous`), the bed's basal law
//! (`basal`), and the post-step effects (particle shifting, outflow). A scene gets only
//! the effects it calls for: an inviscid scene has no viscous pass at all.

pub mod basal;
pub mod gravity;
pub mod newtonian_viscosity;
pub mod outflow;
pub mod rheology_step;
pub mod shifting;
pub mod viscous;
pub mod wall_repulsion;
pub mod yield_pressure;

pub use gravity::Gravity;
pub use newtonian_viscosity::NewtonianViscosity;
pub use wall_repulsion::WallRepulsion;

use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;

/// What a force sees: the particles at the start of the step and a neighbour list.
pub struct ForceContext<'a, const D: usize> {
    pub particles: &'a Particles<D>,
    pub neighbours: &'a NeighbourList,
    pub kernel: &'a CubicSpline<D>,
    /// The step about to be taken, s.
    pub dt: f64,
    /// |g|, m/s^2.
    pub gravity: f64,
}

/// What every effect says of itself.
pub trait Effect {
    /// Name used in timings, logs and the summary's `forces`.
    fn name(&self) -> &'static str;
    /// One line for `runout check` and the output's `effects` attribute.
    fn describe(&self) -> String {
        self.name().to_string()
    }
}

/// What a post-step effect sees: the particles after the corrector.
pub struct PostStepContext<'a, const D: usize> {
    pub particles: &'a mut Particles<D>,
    pub neighbours: &'a NeighbourList,
    pub kernel: &'a CubicSpline<D>,
    pub rho0: f64,
    /// Free-surface flags of the step's density stage.
    pub surface: &'a [bool],
    pub dt: f64,
    /// The time the step ends at, s.
    pub time: f64,
}

/// An effect applied after the corrector (particle shifting, outflow).
pub trait PostStep<const D: usize>: Effect {
    /// Applies the effect; returns a warning to report, if any.
    fn apply(&mut self, ctx: &mut PostStepContext<D>) -> Option<String>;
}

/// A non-pressure force of the predictor.
pub trait Force<const D: usize>: Effect + Send + Sync {
    /// Adds this force's acceleration (m/s^2) of each fluid particle to `accel`.
    fn accumulate(&self, ctx: &ForceContext<D>, accel: &mut [Vector<D>]);
    /// Largest stable explicit step for this force, if it limits one.
    fn dt_limit(&self, _h: f64, _rho0: f64) -> Option<f64> {
        None
    }
}
