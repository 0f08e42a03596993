//! Particle storage as structure-of-arrays. Fluid particles come first (indices
//! 0..n_fluid), wall particles after them; walls never move.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
}

#[derive(Debug, Clone, Default)]
pub struct Particles {
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub u: Vec<f64>,
    pub w: Vec<f64>,
    pub pressure: Vec<f64>,
    /// Normalised summation density (Randles & Libersky), kg/m^3.
    pub density: Vec<f64>,
    /// Fluid particles are 0..n_fluid, walls n_fluid..len.
    pub n_fluid: usize,
    /// Uniform particle mass (kg per metre of depth in 2D).
    pub mass: f64,
    /// Initial particle spacing dx (m).
    pub spacing: f64,
    /// Periodic in x over [x0, x0 + length): (x0, length).
    pub period: Option<(f64, f64)>,
    /// For each wall particle (index w - n_fluid): the nearest point of the wall surface
    /// and the unit normal pointing from the wall into the fluid, (sx, sz, nx, nz).
    pub wall_surface: Vec<(f64, f64, f64, f64)>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn n_wall(&self) -> usize {
        self.len() - self.n_fluid
    }

    /// Separation x_i - x_j, the nearest periodic image when x is periodic.
    #[inline]
    pub fn sep(&self, i: usize, j: usize) -> (f64, f64) {
        let mut dx = self.x[i] - self.x[j];
        if let Some((_, l)) = self.period {
            dx -= l * (dx / l).round();
        }
        (dx, self.z[i] - self.z[j])
    }

    /// Morris et al. (1997) no-slip: wall particle w (moving at U, its own u and w) takes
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
    /// per-component factors (beta t_x^2, beta t_z^2), exact for axis-aligned walls.
    #[inline]
    pub fn no_slip_factor(&self, i: usize, w: usize) -> (f64, f64) {
        let (_, _, nx, nz) = self.wall_surface[w - self.n_fluid];
        let beta = self.no_slip_beta(i, w);
        (beta * nz * nz, beta * nx * nx)
    }

    #[inline]
    fn no_slip_beta(&self, i: usize, w: usize) -> f64 {
        let (sx, sz, nx, nz) = self.wall_surface[w - self.n_fluid];
        let d_w = (sx - self.x[w]) * nx + (sz - self.z[w]) * nz;
        let (dx, dz) = self.sep(i, w);
        // A fluid particle closer than dx/2 to the wall (it started dx/2 away) is held
        // at dx/2, which bounds beta by 1 + 2 d_w / dx.
        let d_i = (dx * nx + dz * nz - d_w).max(0.5 * self.spacing);
        1.0 + d_w / d_i
    }

    /// Brings fluid particles that crossed a periodic face back into the period.
    pub fn wrap(&mut self) {
        if let Some((x0, l)) = self.period {
            for x in &mut self.x[..self.n_fluid] {
                *x = x0 + (*x - x0).rem_euclid(l);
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
}

impl Particles {
    /// Unit-test particles: fluid and wall sites at dx = 1, walls facing up.
    #[cfg(test)]
    pub fn for_test(fluid: &[(f64, f64)], walls: &[(f64, f64)]) -> Particles {
        let n = fluid.len() + walls.len();
        let (x, z) = fluid.iter().chain(walls).cloned().unzip();
        Particles {
            x,
            z,
            u: vec![0.0; n],
            w: vec![0.0; n],
            pressure: vec![0.0; n],
            density: vec![1000.0; n],
            n_fluid: fluid.len(),
            mass: 1000.0,
            spacing: 1.0,
            period: None,
            wall_surface: walls.iter().map(|&(x, z)| (x, z + 0.5, 0.0, 1.0)).collect(),
        }
    }
}
