//! The particle layout of a scene: the step from the scene (data) to the numerics'
//! particles, above both so that neither imports the other.

use crate::scene::{Rect, Scene, Side};
use crate::sph::core::particles::Particles;

/// Lays out the scene on a square lattice of spacing dx. Fluid blocks are filled at
/// cell centres; each box gets ceil(2h/dx) wall layers outside its interior so a fluid
/// particle at the wall sees a full kernel support; wall rectangles are filled.
/// Wall sites that coincide with fluid or an earlier wall are dropped.
pub fn particles(scene: &Scene, mass: f64) -> Particles {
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
