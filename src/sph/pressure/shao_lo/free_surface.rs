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
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
pub enum SurfaceRow {
    Interior,
    /// P = 0 at depth `delta` (m) along the outward unit normal `normal`.
    Robin {
        delta: f64,
        normal: (f64, f64),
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
    pub fn new(k: &CubicSpline, dx: f64) -> DeficiencyTable {
        let rows = (k.support() / dx).ceil() as i64 + 1;
        let full = k.lattice_sum(dx);
        let ratio = (0..=rows)
            .map(|depth| {
                let mut s = 0.0;
                for j in -rows - 1..=depth {
                    for i in -rows - 1..=rows + 1 {
                        s += k.w((((i * i + j * j) as f64).sqrt()) * dx);
                    }
                }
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
pub fn classify(
    p: &Particles,
    nl: &NeighbourList,
    k: &CubicSpline,
    raw: &[f64],
    rho0: f64,
    threshold: f64,
    condition: SurfaceCondition,
    table: &DeficiencyTable,
) -> Vec<SurfaceRow> {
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
            let (mut gx, mut gz) = (0.0, 0.0);
            for &j in nl.of(i) {
                let j = j as usize;
                let (dx, dz) = p.sep(i, j);
                let (wx, wz) = k.grad(dx, dz, (dx * dx + dz * dz).sqrt());
                gx += wx;
                gz += wz;
            }
            let norm = (gx * gx + gz * gz).sqrt();
            if norm * k.h * k.h < 1e-3 {
                return SurfaceRow::Dirichlet;
            }
            SurfaceRow::Robin { delta: table.depth(ratio), normal: (-gx / norm, -gz / norm) }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deficiency_table_matches_the_lattice_rows() {
        let dx = 0.01;
        let k = CubicSpline::new(2.0 * dx);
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
}
