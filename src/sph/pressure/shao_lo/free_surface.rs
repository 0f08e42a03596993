//! Where the free surface is, and how the PPE feels it.
//!
//! Surface particles are those whose raw summation density is below threshold * rho0
//! (the paper: 0.99). With h = 2 dx that flags two particle rows (0.67 and 0.91 of
//! rho0 on a lattice), and setting P = 0 on both puts the pressure's zero a whole dx
//! inside the fluid: the settled hydrostatic pressure then sits rho g dx low. So the
//! default condition is a Robin one that places P = 0 where the surface really is:
//! the particle lies at depth delta below the surface along the outward normal n, and
//! its PPE row asks the pressure to fall linearly to zero there,
//!   sum_j c_ij (P_i - P_j) + kappa_i P_i = 0,  kappa_i = sum_j c_ij (x_i - x_j).n / delta_i,
//! which holds exactly for any linear field vanishing at delta_i. Only the diagonal
//! changes, so the matrix stays symmetric positive definite. delta_i comes from the
//! particle's kernel deficiency through the flat-surface relation of the lattice, and n
//! from the gradient of the number density. `dirichlet` (P = 0 on every surface particle,
//! the paper) stays available; very sparse particles (splashes) always get P = 0.

use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::{lattice, Vector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::params::{p, Param, Range};

/// The scene keys this module reads, declared once (`params` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("free_surface.threshold", "number", "0.99", Some(Range::open(0.0, 1.0)), "1", "a particle is on the surface when its raw summation density is below threshold rho0"),
    p("free_surface.condition", "robin | dirichlet", "\"robin\"", None, "", "P = 0 at the surface's estimated position (robin) or on every surface particle (dirichlet, the paper)"),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceCondition {
    Robin,
    Dirichlet,
}

/// Below this share of rho0 a particle is a splash: P = 0 whatever the condition.
const SPLASH_RATIO: f64 = 0.5;

/// How a fluid particle's PPE row treats the free surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfaceRow<const D: usize> {
    Interior,
    /// P = 0 at depth `delta` (m) along the outward unit normal `normal`.
    Robin {
        delta: f64,
        normal: Vector<D>,
    },
    /// P = 0 on the particle: eliminated from the PPE.
    Dirichlet,
}

/// raw/rho0 against depth below a flat free surface, for one kernel and spacing.
#[derive(Debug, Clone)]
pub struct DeficiencyTable {
    dx: f64,
    /// ratio[k]: a lattice particle (k + 1/2) dx below the surface.
    ratio: Vec<f64>,
}

impl DeficiencyTable {
    /// The table of a square (D = 2) or cubic (D = 3) lattice under a flat surface.
    pub fn new<const D: usize>(k: &CubicSpline<D>, dx: f64) -> DeficiencyTable {
        let rows = (k.support() / dx).ceil() as i64 + 1;
        let full = k.lattice_sum(dx);
        let ratio = (0..=rows)
            .map(|depth| {
                // The lattice sites at most `depth` rows above the particle, summed row
                // by row from the bottom (the lattice's first index is the vertical one
                // here, which fixes the summation order).
                let s: f64 = lattice::<D>(rows + 1)
                    .filter(|p| p[0] <= depth)
                    .map(|p| k.w(((p.iter().map(|c| c * c).sum::<i64>() as f64).sqrt()) * dx))
                    .sum();
                s / full
            })
            .collect();
        DeficiencyTable { dx, ratio }
    }

    /// Depth below the surface (m) of a particle with raw density ratio r.
    pub fn depth(&self, r: f64) -> f64 {
        let f = &self.ratio;
        if r <= f[0] {
            return 0.5 * self.dx;
        }
        for k in 0..f.len() - 1 {
            if r < f[k + 1] {
                let t = (r - f[k]) / (f[k + 1] - f[k]).max(1e-12);
                return (k as f64 + 0.5 + t) * self.dx;
            }
        }
        (f.len() as f64 - 0.5) * self.dx
    }
}

/// Classifies every fluid particle from its raw density (`raw`, kg/m^3).
// The step's state passed piecewise; it becomes one stage context with the named stages (issue 13).
#[allow(clippy::too_many_arguments)]
pub fn classify<const D: usize>(
    p: &Particles<D>,
    nl: &NeighbourList,
    k: &CubicSpline<D>,
    raw: &[f64],
    rho0: f64,
    threshold: f64,
    condition: SurfaceCondition,
    table: &DeficiencyTable,
) -> Vec<SurfaceRow<D>> {
    (0..p.n_fluid)
        .into_par_iter()
        .map(|i| {
            let ratio = raw[i] / rho0;
            if ratio >= threshold {
                return SurfaceRow::Interior;
            }
            if condition == SurfaceCondition::Dirichlet || ratio < SPLASH_RATIO {
                return SurfaceRow::Dirichlet;
            }
            // Outward normal: minus the gradient of the number density (walls count
            // as material, not air).
            let mut g = Vector::<D>::zeros();
            for pair in p.pairs(nl, k, i) {
                g += pair.grad();
            }
            let norm = g.norm();
            // No direction to speak of (a particle alone, or evenly surrounded): P = 0.
            if norm * k.h.powi(D as i32) < 1e-3 {
                return SurfaceRow::Dirichlet;
            }
            SurfaceRow::Robin { delta: table.depth(ratio), normal: -g / norm }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deficiency_table_matches_the_lattice_rows() {
        let dx = 0.01;
        let k = CubicSpline::<2>::new(2.0 * dx);
        let t = DeficiencyTable::new(&k, dx);
        // The top three rows of a lattice block at h = 2 dx (see DESIGN.md's 0.99 trap).
        assert!((t.ratio[0] - 0.6705).abs() < 1e-3, "{:?}", t.ratio);
        assert!((t.ratio[1] - 0.9126).abs() < 1e-3);
        assert!((t.ratio[2] - 0.9918).abs() < 1e-3);
        assert!((t.depth(t.ratio[1]) - 1.5 * dx).abs() < 1e-12);
        assert!((t.depth(0.3) - 0.5 * dx).abs() < 1e-12);
        let mid = 0.5 * (t.ratio[0] + t.ratio[1]);
        assert!((t.depth(mid) - dx).abs() < 1e-12);
        assert!(t.depth(1.0) >= 2.5 * dx);
    }

    #[test]
    fn deficiency_table_in_3d_rises_to_one() {
        let dx = 0.01;
        let k = CubicSpline::<3>::new(2.0 * dx);
        let t = DeficiencyTable::new(&k, dx);
        // The surface row of a cubic lattice holds a bit more than half a support, and
        // four rows down (h = 2 dx: the support's depth) the sum is whole.
        assert!(t.ratio[0] > 0.5 && t.ratio[0] < 0.75, "{:?}", t.ratio);
        assert!(t.ratio.windows(2).all(|w| w[1] >= w[0]), "{:?}", t.ratio);
        assert!((t.ratio[4] - 1.0).abs() < 1e-12, "{:?}", t.ratio);
    }
}
