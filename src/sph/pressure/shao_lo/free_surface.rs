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
//! kernel deficiency through the flat-surface relation of the lattice: the particle's
//! own (`free_surface.depth = "own"`, 2D's default) or, in 3D by default, its nearest
//! surface neighbours' each carried to it (`surface_depth`); n comes from the gradient
//! of the number density. `dirichlet` (P = 0 on every surface particle,
//! the paper) stays available; very sparse particles (splashes) always get P = 0.

use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::{lattice, Vector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::params::{p, Param, Range};

/// The scene keys this module reads, declared once (`schema` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("free_surface.threshold", "number", "0.99", Some(Range::open(0.0, 1.0)), "1", "a particle is on the surface when its raw summation density is below threshold rho0"),
    p("free_surface.condition", "robin | dirichlet", "\"robin\"", None, "", "P = 0 at the surface's estimated position (robin) or on every surface particle (dirichlet, the paper)"),
    p("free_surface.depth", "auto | neighbours | own", "\"auto\"", None, "", "a robin row's depth below the surface: from its nearest surface neighbours (neighbours), from its own kernel sum (own), or auto: neighbours in 3D (own grows a top-row mode there at h <= 1.6 dx), own in 2D"),
];

/// Where a Robin row's depth below the surface comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceDepth {
    /// Neighbours in 3D, own in 2D.
    Auto,
    /// The depth the nearest surface neighbours give (`surface_depth`).
    Neighbours,
    /// The particle's own kernel sum through the flat-surface table.
    Own,
}

impl SurfaceDepth {
    /// `Auto` made definite for a run in `dim` dimensions. Measured: in 3D the own
    /// estimate grows a top-row mode in a resting tank at h <= 1.6 dx; in 2D it does
    /// not (the tank at h = 1.3 dx settles to 1.3e-4 sqrt(gH) by 3 s), and there the
    /// neighbours' estimate moves the viscoplastic slope plug by 3.8 %, so 2D keeps its
    /// validated results.
    pub fn resolve(self, dim: usize) -> SurfaceDepth {
        match self {
            SurfaceDepth::Auto if dim == 3 => SurfaceDepth::Neighbours,
            SurfaceDepth::Auto => SurfaceDepth::Own,
            definite => definite,
        }
    }
}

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
// The step's state is passed piecewise: the stages share no context struct.
#[allow(clippy::too_many_arguments)]
pub fn classify<const D: usize>(
    p: &Particles<D>,
    nl: &NeighbourList,
    k: &CubicSpline<D>,
    raw: &[f64],
    rho0: f64,
    threshold: f64,
    condition: SurfaceCondition,
    depth: SurfaceDepth,
    table: &DeficiencyTable,
) -> Vec<SurfaceRow<D>> {
    let neighbours = depth.resolve(D) == SurfaceDepth::Neighbours;
    // Each surface particle's own depth estimate, from its kernel deficiency alone.
    let own_depth: Vec<Option<f64>> = if neighbours {
        (0..p.n_fluid)
            .into_par_iter()
            .map(|i| {
                let ratio = raw[i] / rho0;
                (ratio >= SPLASH_RATIO && ratio < threshold).then(|| table.depth(ratio))
            })
            .collect()
    } else {
        Vec::new()
    };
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
            let normal = -g / norm;
            let own = table.depth(ratio);
            let delta = if neighbours { surface_depth(p, nl, k, i, &normal, &own_depth, own) } else { own };
            SurfaceRow::Robin { delta, normal }
        })
        .collect()
}

/// The surface neighbours whose view of the surface a particle takes: those of the
/// lattice's nearest shell (dx and sqrt(2) dx) at full weight, out to `SHELL_FULL` dx,
/// and none beyond `SHELL_EDGE` dx, with a smoothstep between so that the depth is
/// continuous in the positions. A neighbour's height above i is measured along i's
/// normal, whose error multiplies the lateral distance: with every neighbour in the
/// support (up to 4 dx at h = 2 dx) a Bingham slump never came to rest (`tests/rest.rs`).
const SHELL_FULL: f64 = 1.45;
const SHELL_EDGE: f64 = 1.6;

/// 1 inside `SHELL_FULL` dx, 0 beyond `SHELL_EDGE` dx, smooth between.
fn shell_weight(dist: f64, dx: f64) -> f64 {
    let t = ((SHELL_EDGE * dx - dist) / ((SHELL_EDGE - SHELL_FULL) * dx)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Depth of particle i below the surface along `normal`: where its nearest surface
/// neighbours place the surface, kernel-weighted, each at its own depth estimate plus
/// its height above i. Not i's own estimate: a particle that sinks between its
/// neighbours raises its own kernel sum far faster than the flat-surface table assumes,
/// so its own estimate (and with it its pressure) would grow with the sinking, and the
/// corrected gradient, one-sided at the surface, would push it further down (a top-row
/// mode at h <= 1.6 dx in 3D). Its neighbours keep the surface where it is: the
/// sinking particle's depth grows by exactly what it sank. Alone, it keeps its own
/// estimate `own`.
fn surface_depth<const D: usize>(
    p: &Particles<D>,
    nl: &NeighbourList,
    k: &CubicSpline<D>,
    i: usize,
    normal: &Vector<D>,
    own_depth: &[Option<f64>],
    own: f64,
) -> f64 {
    let (mut sum, mut weight) = (0.0, 0.0);
    for pair in p.pairs(nl, k, i) {
        if pair.j == i || pair.j >= p.n_fluid || pair.dist >= SHELL_EDGE * p.spacing {
            continue;
        }
        if let Some(d) = own_depth[pair.j] {
            // r_ij = x_i - x_j: j stands -r_ij.n above i.
            let w = pair.w() * shell_weight(pair.dist, p.spacing);
            sum += w * (d - pair.r.dot(normal));
            weight += w;
        }
    }
    if weight == 0.0 {
        return own;
    }
    // Never above the particle itself: half a spacing is the shallowest a row lies.
    let from_neighbours = (sum / weight).max(0.5 * p.spacing);
    // A neighbour at the shell's edge alone (weight -> 0) would switch i abruptly to
    // its own estimate: blend towards it as the shell empties.
    let a = (weight / (k.w(p.spacing) * 1e-3)).min(1.0);
    a * from_neighbours + (1.0 - a) * own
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

    /// A top-row particle that sinks by 0.1 dx into a resting 3D lattice at h = 1.3 dx:
    /// its Robin depth grows by what it sank (its neighbours keep the surface where it
    /// is), while its own kernel sum alone would put it far deeper. Its undisturbed
    /// neighbours keep dx/2.
    #[test]
    fn a_sinking_surface_particle_is_as_deep_as_it_sank() {
        use crate::sph::core::density::DensityField;
        let (n, layers, h) = (9i32, 6i32, 1.3);
        let k = CubicSpline::<3>::new(h);
        let mut sites = Vec::new();
        for a in 0..n {
            for b in 0..n {
                for c in 0..layers {
                    sites.push(Vector::<3>::new(a as f64, b as f64, c as f64));
                }
            }
        }
        let centre = sites.iter().position(|x| *x == Vector::<3>::new(4.0, 4.0, (layers - 1) as f64)).unwrap();
        let beside = sites.iter().position(|x| *x == Vector::<3>::new(6.0, 4.0, (layers - 1) as f64)).unwrap();
        sites[centre][2] -= 0.1;
        let mut p = Particles::for_test(&sites, &[]);
        p.mass = 1000.0 / k.lattice_sum(1.0);
        let nl = NeighbourList::build(&p.x, k.support());
        let table = DeficiencyTable::new(&k, 1.0);
        let d = DensityField::compute(&p, &nl, &k, 1000.0, 0.99);
        let rows = classify(&p, &nl, &k, &d.raw, 1000.0, 0.99, SurfaceCondition::Robin, SurfaceDepth::Neighbours, &table);
        let delta = |i: usize| match rows[i] {
            SurfaceRow::Robin { delta, .. } => delta,
            other => panic!("particle {i} is {other:?}"),
        };
        let own = match classify(&p, &nl, &k, &d.raw, 1000.0, 0.99, SurfaceCondition::Robin, SurfaceDepth::Own, &table)[centre] {
            SurfaceRow::Robin { delta, .. } => delta,
            other => panic!("{other:?}"),
        };
        assert!((delta(centre) - 0.6).abs() < 0.02, "sank 0.1 dx: depth {} (its own kernel sum: {own})", delta(centre));
        assert!(own > 0.65, "the kernel sum alone puts it about twice as deep as it sank: {own}");
        assert!((delta(beside) - 0.5).abs() < 1e-9, "{}", delta(beside));
    }
}
