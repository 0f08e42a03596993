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
        let mut wall: Vec<(f64, f64)> = Vec::new();
        for b in &scene.boxes {
            let l = layers as f64 * dx;
            let has = |s: Side| b.sides.contains(&s);
            let outer = Rect {
                min: [b.min[0] - if has(Side::Left) { l } else { 0.0 }, b.min[1] - if has(Side::Bottom) { l } else { 0.0 }],
                max: [b.max[0] + if has(Side::Right) { l } else { 0.0 }, b.max[1] + if has(Side::Top) { l } else { 0.0 }],
            };
            let mut sites = Vec::new();
            fill_rect(&outer, dx, &mut sites);
            wall.extend(sites.into_iter().filter(|&(x, z)| {
                (has(Side::Left) && x < b.min[0]) || (has(Side::Right) && x > b.max[0]) || (has(Side::Bottom) && z < b.min[1]) || (has(Side::Top) && z > b.max[1])
            }));
        }
        for r in &scene.walls {
            fill_rect(r, dx, &mut wall);
        }
        // Drop duplicates (overlapping boxes and rectangles) on the lattice.
        let key = |(x, z): (f64, f64)| ((x / dx * 2.0).round() as i64, (z / dx * 2.0).round() as i64);
        let mut seen = std::collections::HashSet::new();
        fluid.retain(|&p| seen.insert(key(p)));
        wall.retain(|&p| seen.insert(key(p)));

        let n_fluid = fluid.len();
        let n = n_fluid + wall.len();
        let (x, z): (Vec<f64>, Vec<f64>) = fluid.into_iter().chain(wall).unzip();
        Particles {
            x,
            z,
            u: vec![0.0; n],
            w: vec![0.0; n],
            pressure: vec![0.0; n],
            density: vec![scene.fluid.density; n],
            n_fluid,
            mass,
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
