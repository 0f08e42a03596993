//! Particle storage. Fluid particles come first (indices 0..n_fluid), wall particles
//! after them; walls never move. Positions and velocities are D-vectors (the last axis
//! vertical), so one source serves 2D and 3D.

use super::kernel::CubicSpline;
use super::neighbours::NeighbourList;
use super::space::{separation, Periods, Vector};
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
}

/// The wall surface a wall particle stands for: its nearest point and the unit normal
/// pointing from the wall into the fluid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallSurface<const D: usize> {
    pub point: Vector<D>,
    pub normal: Vector<D>,
}

#[derive(Debug, Clone)]
pub struct Particles<const D: usize> {
    /// Positions, m.
    pub x: Vec<Vector<D>>,
    /// Velocities, m/s (walls: the velocity of their surface, held fixed).
    pub v: Vec<Vector<D>>,
    pub pressure: Vec<f64>,
    /// Normalised summation density (Randles & Libersky), kg/m^3.
    pub density: Vec<f64>,
    /// Fluid particles are 0..n_fluid, walls n_fluid..len.
    pub n_fluid: usize,
    /// Uniform particle mass (kg; per metre of depth in 2D).
    pub mass: f64,
    /// Initial particle spacing dx (m).
    pub spacing: f64,
    /// Periodic axes: (start, length) of each periodic one.
    pub periods: Periods<D>,
    /// For each wall particle (index w - n_fluid): the wall surface it stands for.
    pub wall_surface: Vec<WallSurface<D>>,
}

/// One neighbour j of particle i, as the pair loops see it: r_ij = x_i - x_j (nearest
/// periodic image), |r_ij|, and the kernel's W and grad_i W on demand.
#[derive(Debug, Clone, Copy)]
pub struct Pair<'k, const D: usize> {
    pub j: usize,
    pub r: Vector<D>,
    pub dist: f64,
    kernel: &'k CubicSpline<D>,
}

impl<const D: usize> Pair<'_, D> {
    #[inline]
    pub fn w(&self) -> f64 {
        self.kernel.w(self.dist)
    }

    #[inline]
    pub fn grad(&self) -> Vector<D> {
        self.kernel.grad(&self.r, self.dist)
    }
}

impl<const D: usize> Particles<D> {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn n_wall(&self) -> usize {
        self.len() - self.n_fluid
    }

    /// The volume a particle stands for, dx^D (m^2 per metre of depth in 2D).
    pub fn particle_volume(&self) -> f64 {
        self.spacing.powi(D as i32)
    }

    /// Largest fluid speed.
    pub fn max_speed(&self) -> f64 {
        self.v[..self.n_fluid].par_iter().map(|v| v.norm()).reduce(|| 0.0, f64::max)
    }

    /// Separation x_i - x_j, the nearest periodic image on periodic axes.
    #[inline]
    pub fn sep(&self, i: usize, j: usize) -> Vector<D> {
        separation(&self.x[i], &self.x[j], &self.periods)
    }

    /// The neighbours of particle i as pairs (r_ij, |r_ij|, W, grad W).
    #[inline]
    pub fn pairs<'a>(&'a self, nl: &'a NeighbourList, k: &'a CubicSpline<D>, i: usize) -> impl Iterator<Item = Pair<'a, D>> + 'a {
        nl.of(i).iter().map(move |&j| {
            let j = j as usize;
            let r = self.sep(i, j);
            Pair { j, r, dist: r.norm(), kernel: k }
        })
    }

    /// Density of particle j as the pair loops take it: its own for fluid, `rho0` for walls.
    #[inline]
    pub fn density_or(&self, j: usize, rho0: f64) -> f64 {
        if j < self.n_fluid {
            self.density[j]
        } else {
            rho0
        }
    }

    /// Morris et al. (1997) no-slip: wall particle w (moving at U, its own velocity) takes
    /// the velocity that extrapolates the fluid particle i's linearly to U on the wall
    /// surface, u_w = U - (d_w / d_i)(u_i - U), so u_i - u_w = beta (u_i - U) with
    /// beta = 1 + d_w / d_i. Morris caps beta at 1.5 for
    /// explicit stability; with four wall layers that cap leaves the no-slip point a third
    /// of dx inside the wall (7 % error in Poiseuille flow at L/20), so it is not capped.
    ///
    /// Only the tangential velocity is extrapolated: the wall-normal one is the pressure's
    /// to stop (no penetration). Coupling it viscously as well would let a stiff material
    /// (eta' ~ 1e8) hang its weight on the wall through viscous stress while the PPE's
    /// hydrostatic mirror carries it again, lifting the layer off its bed. Returned as
    /// per-component factors beta (1 - n_a^2) = beta sum_{b != a} n_b^2, exact for
    /// axis-aligned walls.
    #[inline]
    pub fn no_slip_factor(&self, i: usize, w: usize) -> Vector<D> {
        let n = self.wall_surface[w - self.n_fluid].normal;
        let beta = self.no_slip_beta(i, w);
        Vector::from_fn(|a, _| n.iter().enumerate().filter(|&(b, _)| b != a).map(|(_, nb)| beta * nb * nb).sum())
    }

    #[inline]
    fn no_slip_beta(&self, i: usize, w: usize) -> f64 {
        let s = &self.wall_surface[w - self.n_fluid];
        let d_w = (s.point - self.x[w]).dot(&s.normal);
        // A fluid particle closer than dx/2 to the wall (it started dx/2 away) is held
        // at dx/2, which bounds beta by 1 + 2 d_w / dx.
        let d_i = (self.sep(i, w).dot(&s.normal) - d_w).max(0.5 * self.spacing);
        1.0 + d_w / d_i
    }

    /// Brings fluid particles that crossed a periodic face back into the period.
    pub fn wrap(&mut self) {
        for (k, per) in self.periods.iter().enumerate() {
            if let Some((x0, l)) = *per {
                for x in &mut self.x[..self.n_fluid] {
                    x[k] = x0 + (x[k] - x0).rem_euclid(l);
                }
            }
        }
    }

    pub fn kind(&self, i: usize) -> Kind {
        if i < self.n_fluid {
            Kind::Fluid
        } else {
            Kind::Wall
        }
    }

    /// One coordinate of every particle (axis 0 = x, D - 1 = vertical).
    pub fn coordinate(&self, axis: usize) -> Vec<f64> {
        self.x.iter().map(|x| x[axis]).collect()
    }

    /// One velocity component of every particle.
    pub fn velocity_component(&self, axis: usize) -> Vec<f64> {
        self.v.iter().map(|v| v[axis]).collect()
    }

    /// Vertical coordinate (the last axis) of particle i.
    #[inline]
    pub fn height(&self, i: usize) -> f64 {
        self.x[i][D - 1]
    }
}

impl<const D: usize> Particles<D> {
    /// Unit-test particles: fluid and wall sites at dx = 1, walls facing up.
    #[cfg(test)]
    pub fn for_test(fluid: &[Vector<D>], walls: &[Vector<D>]) -> Particles<D> {
        let n = fluid.len() + walls.len();
        let mut up = Vector::<D>::zeros();
        up[D - 1] = 1.0;
        Particles {
            x: fluid.iter().chain(walls).cloned().collect(),
            v: vec![Vector::zeros(); n],
            pressure: vec![0.0; n],
            density: vec![1000.0; n],
            n_fluid: fluid.len(),
            mass: 1000.0,
            spacing: 1.0,
            periods: [None; D],
            wall_surface: walls.iter().map(|&x| WallSurface { point: x + up * 0.5, normal: up }).collect(),
        }
    }
}
