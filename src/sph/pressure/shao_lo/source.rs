//! Right-hand sides of the pressure Poisson equation div(grad P / rho) = s:
//!
//! - `density_invariant` (Shao & Lo 2003, the paper): s = (rho0 - rho*) / (rho0 dt^2).
//!   Each step it converts the whole density error into a velocity correction of size
//!   error * h / dt, so it is noisy at the time steps debris flows use.
//! - `divergence_free` (Cummins & Rudman 1999): s = div u* / dt. Smooth, but the
//!   density error it leaves behind drifts.
//! - `mixed` (Asai et al. 2012, in the spirit of Hu & Adams 2007 / Xu 2009):
//!   s = div u* / dt + alpha (rho0 - rho*) / (rho0 dt^2): the divergence-free source with
//!   a relaxed density-invariant correction that stops the drift.
//!
//! rho* is the raw summation density (see `density`).

use crate::sph::core::density::DensityField;
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    DensityInvariant,
    DivergenceFree,
    Mixed,
}

#[derive(Debug, Clone, Copy)]
pub struct SourceTerm {
    pub kind: SourceKind,
    /// alpha of the mixed source.
    pub relaxation: f64,
}

impl SourceTerm {
    /// s_i for every fluid particle (surface particles included; their rows are dropped).
    /// `gravity` is needed because the walls' hydrostatic mirror in the PPE already
    /// carries gravity: the divergence sees the walls moving with the fluid's dt g, which
    /// removes gravity's part of u* at the walls (see `simulation`).
    // The step's state passed piecewise; it becomes one stage context with the named stages (issue 13).
    #[allow(clippy::too_many_arguments)]
    pub fn compute<const D: usize>(
        &self,
        p: &Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        density: &DensityField,
        rho0: f64,
        gravity: &Vector<D>,
        dt: f64,
    ) -> Vec<f64> {
        let wall_velocity = gravity * dt;
        let inv_dt2 = 1.0 / (dt * dt);
        let density_term = |i: usize| (rho0 - density.raw[i]) / rho0 * inv_dt2;
        match self.kind {
            SourceKind::DensityInvariant => (0..p.n_fluid).into_par_iter().map(density_term).collect(),
            SourceKind::DivergenceFree => (0..p.n_fluid).into_par_iter().map(|i| divergence(p, nl, k, wall_velocity, i) / dt).collect(),
            SourceKind::Mixed => {
                let a = self.relaxation;
                (0..p.n_fluid).into_par_iter().map(|i| divergence(p, nl, k, wall_velocity, i) / dt + a * density_term(i)).collect()
            }
        }
    }
}

/// div u_i = sum_j (m / rho_j) (u_j - u_i) . grad_i W_ij.
fn divergence<const D: usize>(p: &Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, wall_velocity: Vector<D>, i: usize) -> f64 {
    let nf = p.n_fluid;
    let mut d = 0.0;
    for pair in p.pairs(nl, k, i) {
        let j = pair.j;
        let vj = if j < nf { p.v[j] } else { wall_velocity + p.v[j] };
        d += p.mass / p.density[j] * (vj - p.v[i]).dot(&pair.grad());
    }
    d
}
