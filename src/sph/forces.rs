//! Non-pressure forces of the predictor, one small interface for all of them. A scene
//! gets only the forces it calls for: an inviscid scene has no viscous pass at all.

use super::kernel::CubicSpline;
use super::neighbours::NeighbourList;
use super::particles::Particles;
use rayon::prelude::*;

/// What a force sees: the particles at the start of the step and a neighbour list.
pub struct ForceContext<'a> {
    pub particles: &'a Particles,
    pub neighbours: &'a NeighbourList,
    pub kernel: &'a CubicSpline,
    /// The step about to be taken, s.
    pub dt: f64,
    /// |g|, m/s^2.
    pub gravity: f64,
}

pub trait Force: Send + Sync {
    /// Name used in timings and logs.
    fn name(&self) -> &'static str;
    /// Adds this force's acceleration (m/s^2) of each fluid particle to (ax, az).
    fn accumulate(&self, ctx: &ForceContext, ax: &mut [f64], az: &mut [f64]);
    /// Largest stable explicit step for this force, if it limits one.
    fn dt_limit(&self, _h: f64, _rho0: f64) -> Option<f64> {
        None
    }
}

pub struct Gravity(pub [f64; 2]);

impl Force for Gravity {
    fn name(&self) -> &'static str {
        "gravity"
    }
    fn accumulate(&self, _ctx: &ForceContext, ax: &mut [f64], az: &mut [f64]) {
        let [gx, gz] = self.0;
        ax.par_iter_mut().for_each(|a| *a += gx);
        az.par_iter_mut().for_each(|a| *a += gz);
    }
}

/// Explicit Newtonian viscosity in the Morris et al. (1997) form
///   a_i = sum_j m (mu_i + mu_j) / (rho_i rho_j) r_ij.grad_i W_ij / (r_ij^2 + (0.1h)^2) (u_i - u_j),
/// with the Morris no-slip wall velocity. Stable for dt < 0.125 rho h^2 / mu.
pub struct NewtonianViscosity {
    pub mu: f64,
    pub rho0: f64,
}

impl Force for NewtonianViscosity {
    fn name(&self) -> &'static str {
        "viscosity"
    }
    fn accumulate(&self, ctx: &ForceContext, ax: &mut [f64], az: &mut [f64]) {
        super::viscous::explicit_acceleration(ctx.particles, ctx.neighbours, ctx.kernel, |_| self.mu, self.rho0, ax, az);
    }
    fn dt_limit(&self, h: f64, rho0: f64) -> Option<f64> {
        Some(0.125 * rho0 * h * h / self.mu)
    }
}

/// Short-range repulsion from wall particles (Monaghan 1994, the boundary Shao & Lo
/// 2003 used): a Lennard-Jones force that acts only within r0 = dx of a wall particle,
///   a_i = D sum_w [(r0/r)^12 - (r0/r)^4] (x_i - x_w) / r^2,
/// so that a fast free-surface particle (p = 0, no pressure push from the wall) still
/// cannot pass between wall particles. D ~ 10 g H scales with the flow's energy.
/// The force is capped so that in one step it can at most stop the particle's approach
/// to the wall and push it out at 2g: an uncapped LJ force on a large fixed step (or a
/// particle rammed into the bed by the flow behind it) launches the particle.
pub struct WallRepulsion {
    pub r0: f64,
    pub strength: f64,
}

impl Force for WallRepulsion {
    fn name(&self) -> &'static str {
        "wall_repulsion"
    }
    fn accumulate(&self, ctx: &ForceContext, ax: &mut [f64], az: &mut [f64]) {
        let p = ctx.particles;
        let nf = p.n_fluid;
        let r0 = self.r0;
        ax.par_iter_mut().zip(az.par_iter_mut()).enumerate().for_each(|(i, (ax, az))| {
            let (mut fx, mut fz, mut approach) = (0.0, 0.0, 0.0f64);
            for &j in ctx.neighbours.of(i) {
                let j = j as usize;
                if j < nf {
                    continue;
                }
                let (dx, dz) = p.sep(i, j);
                let r2 = dx * dx + dz * dz;
                if r2 >= r0 * r0 || r2 == 0.0 {
                    continue;
                }
                let q2 = r0 * r0 / r2;
                let q4 = q2 * q2;
                let f = self.strength * (q4 * q4 * q4 - q4) / r2;
                fx += f * dx;
                fz += f * dz;
                // Speed of approach towards this wall particle.
                let r = r2.sqrt();
                approach = approach.max(-((p.u[i] - p.u[j]) * dx + (p.w[i] - p.w[j]) * dz) / r);
            }
            let f = (fx * fx + fz * fz).sqrt();
            if f > 0.0 {
                let cap = approach / ctx.dt + 2.0 * ctx.gravity;
                let scale = if f > cap { cap / f } else { 1.0 };
                *ax += fx * scale;
                *az += fz * scale;
            }
        });
    }
}
