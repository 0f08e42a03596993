//! Explicit Newtonian viscosity (a constant mu), for scenes without a rheology model.

use super::{Effect, Force, ForceContext};
use crate::sph::core::space::Vector;

/// Explicit Newtonian viscosity in the Morris et al. (1997) form
///   a_i = sum_j m (mu_i + mu_j) / (rho_i rho_j) r_ij.grad_i W_ij / (r_ij^2 + (0.1h)^2) (u_i - u_j),
/// with the Morris no-slip wall velocity (or free-slip walls, under a basal law). Stable
/// for dt < 0.125 rho h^2 / mu.
pub struct NewtonianViscosity {
    pub mu: f64,
    pub rho0: f64,
    /// The viscosity the wall pairs take: mu (no-slip) or 0 (free slip).
    pub wall_mu: f64,
}

impl Effect for NewtonianViscosity {
    fn name(&self) -> &'static str {
        "viscosity"
    }
}

impl<const D: usize> Force<D> for NewtonianViscosity {
    fn accumulate(&self, ctx: &ForceContext<D>, accel: &mut [Vector<D>]) {
        super::viscous::explicit_acceleration(ctx.particles, ctx.neighbours, ctx.kernel, |_| self.mu, |_| self.wall_mu, self.rho0, accel);
    }
    fn dt_limit(&self, h: f64, rho0: f64) -> Option<f64> {
        Some(0.125 * rho0 * h * h / self.mu)
    }
}
