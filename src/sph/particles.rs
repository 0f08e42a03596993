//! Particle storage as structure-of-arrays. Fluid particles come first (indices
//! 0..n_fluid), wall particles after them; walls never move.

use crate::scene::{Rect, Scene, Side};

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

    /// Lays out the scene on a square lattice of spacing dx. Fluid blocks are filled at
    /// cell centres; each box gets ceil(2h/dx) wall layers outside its interior so a fluid
    /// particle at the wall sees a full kernel support; wall rectangles are filled.
    /// Wall sites that coincide with fluid or an earlier wall are dropped.
    pub fn from_scene(scene: &Scene, mass: f64) -> Particles {
        let dx = scene.resolution.dx;
        let layers = wall_layers(scene);
        let mut fluid: Vec<(f64, f64)> = Vec::new();
        for r in &scene.fluid_blocks {
            fill_rect(r, dx, &mut fluid);
        }
        for r in &scene.releases {
            fluid.extend(r.sites(dx, scene.profile.as_ref()));
        }
        let mut wall: Vec<(f64, f64)> = Vec::new();
        let mut surface: Vec<(f64, f64, f64, f64)> = Vec::new();
        let mut velocity: Vec<(f64, f64)> = Vec::new();
        for b in &scene.boxes {
            let l = layers as f64 * dx;
            let has = |s: Side| b.sides.contains(&s);
            let outer = Rect {
                min: [b.min[0] - if has(Side::Left) { l } else { 0.0 }, b.min[1] - if has(Side::Bottom) { l } else { 0.0 }],
                max: [b.max[0] + if has(Side::Right) { l } else { 0.0 }, b.max[1] + if has(Side::Top) { l } else { 0.0 }],
            };
            let mut sites = Vec::new();
            fill_rect(&outer, dx, &mut sites);
            for (x, z) in sites {
                if (has(Side::Left) && x < b.min[0])
                    || (has(Side::Right) && x > b.max[0])
                    || (has(Side::Bottom) && z < b.min[1])
                    || (has(Side::Top) && z > b.max[1])
                {
                    // The nearest point of the interior is the wall surface.
                    let (sx, sz) = (x.clamp(b.min[0], b.max[0]), z.clamp(b.min[1], b.max[1]));
                    let d = ((sx - x).powi(2) + (sz - z).powi(2)).sqrt();
                    wall.push((x, z));
                    surface.push((sx, sz, (sx - x) / d, (sz - z) / d));
                    velocity.push((b.velocity[0], b.velocity[1]));
                }
            }
        }
        if let Some(profile) = &scene.profile {
            for (site, s) in profile.wall_sites(dx, layers as f64 * dx) {
                wall.push(site);
                surface.push(s);
                velocity.push((0.0, 0.0));
            }
        }
        for r in &scene.walls {
            let mut sites = Vec::new();
            fill_rect(r, dx, &mut sites);
            for (x, z) in sites {
                // The nearest edge of the rectangle is the wall surface.
                let edges = [
                    (x - r.min[0], (r.min[0], z, -1.0, 0.0)),
                    (r.max[0] - x, (r.max[0], z, 1.0, 0.0)),
                    (z - r.min[1], (x, r.min[1], 0.0, -1.0)),
                    (r.max[1] - z, (x, r.max[1], 0.0, 1.0)),
                ];
                let (_, s) = edges.iter().cloned().fold((f64::INFINITY, edges[0].1), |best, e| if e.0 < best.0 { e } else { best });
                wall.push((x, z));
                surface.push(s);
                velocity.push((0.0, 0.0));
            }
        }
        // Drop duplicates (overlapping boxes and rectangles) on the lattice.
        let key = |(x, z): (f64, f64)| ((x / dx * 2.0).round() as i64, (z / dx * 2.0).round() as i64);
        let mut seen = std::collections::HashSet::new();
        fluid.retain(|&p| seen.insert(key(p)));
        let keep: Vec<bool> = wall.iter().map(|&p| seen.insert(key(p))).collect();
        let mut k = keep.iter();
        wall.retain(|_| *k.next().unwrap());
        let mut k = keep.iter();
        surface.retain(|_| *k.next().unwrap());
        let mut k = keep.iter();
        velocity.retain(|_| *k.next().unwrap());

        let n_fluid = fluid.len();
        let n = n_fluid + wall.len();
        let (x, z): (Vec<f64>, Vec<f64>) = fluid.into_iter().chain(wall).unzip();
        let (u, w): (Vec<f64>, Vec<f64>) = std::iter::repeat_n((0.0, 0.0), n_fluid).chain(velocity).unzip();
        Particles {
            x,
            z,
            u,
            w,
            pressure: vec![0.0; n],
            density: vec![scene.fluid.density; n],
            n_fluid,
            mass,
            period: scene.periodic.as_ref().map(|p| (p.x[0], p.x[1] - p.x[0])),
            wall_surface: surface,
            spacing: dx,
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

/// Wall layers needed to fill the kernel support 2h.
pub fn wall_layers(scene: &Scene) -> usize {
    (2.0 * scene.resolution.h_factor - 1e-9).ceil() as usize
}

/// Lattice sites at cell centres of the dx grid inside r (cells whose centre lies inside).
fn fill_rect(r: &Rect, dx: f64, out: &mut Vec<(f64, f64)>) {
    let nx = ((r.max[0] - r.min[0]) / dx + 1e-9).floor() as usize;
    let nz = ((r.max[1] - r.min[1]) / dx + 1e-9).floor() as usize;
    for j in 0..nz {
        for i in 0..nx {
            out.push((r.min[0] + (i as f64 + 0.5) * dx, r.min[1] + (j as f64 + 0.5) * dx));
        }
    }
}
