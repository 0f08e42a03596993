//! Particle shifting (Lind et al. 2012): after each step every fluid particle moves a
//! little down the gradient of the particle concentration C = sum_j V_j W_ij,
//!   dr_i = -D grad C_i,   D = A h^2 (Lind, A = 0.5) or D = A h |u_i| dt (Skillen et
//!   al. 2013, A = 2: shifts vanish where the flow is at rest),
//! which keeps the distribution near-uniform where ISPH's Lagrangian motion would
//! cluster particles along streamlines and open voids (the source of the pressure noise
//! at corners). Where the free surface truncates the support only the tangential part
//! is kept, so the surface does not diffuse; splash particles (kernel sum below half a full support)
//! are left alone. Velocities are carried to the new position by a first-order Taylor
//! step with the kernel-gradient-corrected velocity gradient. A shift never exceeds
//! `MAX_SHIFT` h.

use crate::sph::core::gradient::Moment;
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use rayon::prelude::*;

/// Largest shift in one step, as a fraction of h.
const MAX_SHIFT: f64 = 0.1;
/// A kernel sum below this share of a full support marks a particle whose support the
/// free surface truncates (four rows deep with h = 2 dx).
const NEAR_SURFACE: f64 = 0.999;
/// Lind et al.'s anti-clustering term: grad W (1 + R (W/W(dx))^4), R = 0.2.
const ANTI_CLUSTER: f64 = 0.2;

/// How the shift's diffusion coefficient D is set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShiftModel {
    /// D = A h^2 (Lind et al. 2012).
    Lind,
    /// D = A h |u| dt (Skillen et al. 2013).
    #[default]
    Skillen,
}

#[derive(Debug, Clone, Copy)]
pub struct Shifting {
    pub model: ShiftModel,
    /// A in D.
    pub coefficient: f64,
}

impl super::Effect for Shifting {
    fn name(&self) -> &'static str {
        "shifting"
    }
    fn describe(&self) -> String {
        format!("particle shifting ({:?}, A = {})", self.model, self.coefficient).to_lowercase()
    }
}

impl super::PostStep for Shifting {
    fn apply(&mut self, ctx: &mut super::PostStepContext) -> Option<String> {
        self.shift(ctx.particles, ctx.neighbours, ctx.kernel, ctx.rho0, ctx.surface, ctx.dt);
        None
    }
}

impl Shifting {
    /// Shifts the fluid particles in place; `surface[i]` flags free-surface particles.
    /// Returns the largest shift in m.
    pub fn shift(&self, p: &mut Particles, nl: &NeighbourList, k: &CubicSpline, rho0: f64, surface: &[bool], dt: f64) -> f64 {
        let nf = p.n_fluid;
        let h = k.h;
        let w_dx = k.w(p.spacing);
        let full = k.lattice_sum(p.spacing) * p.spacing * p.spacing;
        let shifted: Vec<(f64, f64, f64, f64)> = (0..nf)
            .into_par_iter()
            .map(|i| {
                let speed = (p.u[i] * p.u[i] + p.w[i] * p.w[i]).sqrt();
                if speed == 0.0 && self.model == ShiftModel::Skillen {
                    return (0.0, 0.0, 0.0, 0.0);
                }
                let (mut c, mut cx, mut cz) = (k.w(0.0) * p.mass / p.density[i], 0.0, 0.0);
                let mut moment = Moment::default();
                let (mut sux, mut suz, mut swx, mut swz) = (0.0, 0.0, 0.0, 0.0);
                for &j in nl.of(i) {
                    let j = j as usize;
                    if j == i {
                        continue;
                    }
                    let v = p.mass / if j < nf { p.density[j] } else { rho0 };
                    let (dx, dz) = p.sep(i, j);
                    let r = (dx * dx + dz * dz).sqrt();
                    let w = k.w(r);
                    let (gx, gz) = k.grad(dx, dz, r);
                    c += v * w;
                    let boost = 1.0 + ANTI_CLUSTER * (w / w_dx).powi(4);
                    cx += v * gx * boost;
                    cz += v * gz * boost;
                    moment.add(v, dx, dz, gx, gz);
                    let (du, dw) = (p.u[j] - p.u[i], p.w[j] - p.w[i]);
                    sux += v * du * gx;
                    suz += v * du * gz;
                    swx += v * dw * gx;
                    swz += v * dw * gz;
                }
                if c < 0.5 * full {
                    return (0.0, 0.0, 0.0, 0.0);
                }
                let d = match self.model {
                    ShiftModel::Lind => self.coefficient * h * h,
                    ShiftModel::Skillen => self.coefficient * h * speed * dt,
                };
                let (mut sx, mut sz) = (-d * cx, -d * cz);
                // Near the surface the support is truncated and grad C points into the
                // fluid: shifting along it would pull the surface rows inwards.
                if surface[i] || c < NEAR_SURFACE * full {
                    // Keep the part along the surface: the normal is -grad C.
                    let g = (cx * cx + cz * cz).sqrt();
                    if g > 0.0 {
                        let (nx, nz) = (-cx / g, -cz / g);
                        let along = sx * nx + sz * nz;
                        sx -= along * nx;
                        sz -= along * nz;
                    }
                }
                let len = (sx * sx + sz * sz).sqrt();
                if len > MAX_SHIFT * h {
                    sx *= MAX_SHIFT * h / len;
                    sz *= MAX_SHIFT * h / len;
                }
                let (ux, uz) = moment.solve(sux, suz);
                let (wx, wz) = moment.solve(swx, swz);
                (sx, sz, sx * ux + sz * uz, sx * wx + sz * wz)
            })
            .collect();
        let mut largest = 0.0f64;
        for (i, (sx, sz, du, dw)) in shifted.into_iter().enumerate() {
            p.x[i] += sx;
            p.z[i] += sz;
            p.u[i] += du;
            p.w[i] += dw;
            largest = largest.max((sx * sx + sz * sz).sqrt());
        }
        p.wrap();
        largest
    }
}
