//! Summation density at the predicted positions, and free-surface detection.
//!
//! Two sums are kept, for two different jobs:
//! - the *raw* sum m * sum_j W_ij, which drops near the free surface (kernel deficiency)
//!   and rises where particles crowd together. The paper's free-surface test
//!   (rho* < 0.99 rho0) and the PPE's compression source both need exactly this signal.
//! - the *normalised* sum (Randles & Libersky 1996) rho_i = sum_j m W_ij / sum_j (m/rho_j) W_ij,
//!   which has no surface deficiency and is what enters the pressure-gradient and
//!   Laplacian coefficients and the output. It is a Shepard average of the neighbours'
//!   densities, so it carries no compression signal: the trap DESIGN.md warns about is
//!   deeper than the surface test alone, since a PPE driven by it would enforce nothing.

use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use rayon::prelude::*;

/// Density of each fluid particle at the current positions.
#[derive(Debug, Clone, Default)]
pub struct DensityField {
    /// m * sum_j W_ij (self included), kg/m^3.
    pub raw: Vec<f64>,
    /// Randles & Libersky normalised density, kg/m^3.
    pub normalised: Vec<f64>,
    /// raw < threshold * rho0: Dirichlet p = 0 in the PPE.
    pub surface: Vec<bool>,
}

impl DensityField {
    /// Both sums of every fluid particle, from the density each particle carried into
    /// this step (walls: rho0).
    pub fn compute<const D: usize>(p: &Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, rho0: f64, threshold: f64) -> DensityField {
        let w0 = k.w(0.0);
        let m = p.mass;
        let (raw, normalised): (Vec<f64>, Vec<f64>) = (0..p.n_fluid)
            .into_par_iter()
            .map(|i| {
                let mut sum_w = w0;
                let mut sum_v = w0 / p.density[i];
                for pair in p.pairs(nl, k, i) {
                    let w = pair.w();
                    sum_w += w;
                    sum_v += w / p.density[pair.j];
                }
                (m * sum_w, sum_w / sum_v)
            })
            .unzip();
        let limit = threshold * rho0;
        let surface = raw.par_iter().map(|&r| r < limit).collect();
        DensityField { raw, normalised, surface }
    }
}
