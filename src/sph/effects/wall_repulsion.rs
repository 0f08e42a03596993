//! The Lennard-Jones wall repulsion ([walls] repulsion).

use super::{Effect, Force, ForceContext};
use rayon::prelude::*;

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

impl Effect for WallRepulsion {
    fn name(&self) -> &'static str {
        "wall_repulsion"
    }
}

impl Force for WallRepulsion {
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
