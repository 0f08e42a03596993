//! The particle layout of a scene: the step from the scene (data) to the numerics'
//! particles, above both so that neither imports the other. One source for 2D and 3D:
//! blocks, boxes and wall cuboids are filled on the dx lattice along every axis; the
//! terrain profile and release polygons are 2D, the DEM and its polygon-file releases
//! 3D (checked when the scene is read).

pub mod keys;

use crate::scene::{BlockShape, Coords, Scene};
use crate::sph::core::particles::{Particles, WallSurface};
use crate::sph::core::space::Vector;

/// A scene vector as a D-vector (its length was checked against the scene's dim).
fn vector<const D: usize>(c: &Coords) -> Vector<D> {
    assert_eq!(c.len(), D, "a scene vector of the wrong length reached the layout");
    Vector::from_fn(|a, _| c[a])
}

/// A 2D site (x, z) as a D-vector; only 2D scenes have terrain and releases.
fn from_xz<const D: usize>((x, z): (f64, f64)) -> Vector<D> {
    assert_eq!(D, 2, "terrain profiles and release polygons are 2D");
    Vector::from_fn(|a, _| if a == 0 { x } else { z })
}

/// A 3D site (x, y, z) as a D-vector; only 3D scenes have a DEM.
fn from_xyz<const D: usize>(x: [f64; 3]) -> Vector<D> {
    assert_eq!(D, 3, "DEM terrain and releases are 3D");
    Vector::from_fn(|a, _| x[a])
}

/// Lays out the scene on a square (cubic) lattice of spacing dx. Fluid blocks are filled
/// at cell centres; each box gets ceil(2h/dx) wall layers outside its interior so a
/// fluid particle at the wall sees a full kernel support; wall cuboids are filled.
/// Wall sites that coincide with fluid or an earlier wall are dropped.
pub fn particles<const D: usize>(scene: &Scene, mass: f64) -> Particles<D> {
    let dx = scene.resolution.dx;
    let layers = wall_layers(scene);
    let mut fluid: Vec<Vector<D>> = Vec::new();
    for r in &scene.fluid_blocks {
        let (min, max) = (vector::<D>(&r.min), vector::<D>(&r.max));
        let mut sites = Vec::new();
        fill_box(&min, &max, dx, &mut sites);
        if r.shape == BlockShape::Cylinder {
            // Inside the ellipse inscribed in the block's (x, y) footprint.
            let inside =
                |x: &Vector<D>| (0..2).map(|a| ((x[a] - 0.5 * (min[a] + max[a])) / (0.5 * (max[a] - min[a]))).powi(2)).sum::<f64>() <= 1.0;
            sites.retain(inside);
        }
        fluid.extend(sites);
    }
    for r in &scene.releases {
        match &scene.dem {
            Some(dem) => fluid.extend(r.sites_3d(dx, &dem.surface).into_iter().map(from_xyz)),
            None => fluid.extend(r.sites(dx, scene.profile.as_ref()).into_iter().map(from_xz)),
        }
    }
    let mut wall: Vec<Vector<D>> = Vec::new();
    let mut surface: Vec<WallSurface<D>> = Vec::new();
    let mut velocity: Vec<Vector<D>> = Vec::new();
    for b in &scene.boxes {
        let l = layers as f64 * dx;
        let (min, max) = (vector::<D>(&b.min), vector::<D>(&b.max));
        // Which ends of each axis carry walls.
        let mut closed = [[false; 2]; D];
        for side in b.sides() {
            let (axis, upper) = side.axis(D);
            closed[axis][upper as usize] = true;
        }
        let outer_min = Vector::<D>::from_fn(|a, _| min[a] - if closed[a][0] { l } else { 0.0 });
        let outer_max = Vector::<D>::from_fn(|a, _| max[a] + if closed[a][1] { l } else { 0.0 });
        let mut sites = Vec::new();
        fill_box(&outer_min, &outer_max, dx, &mut sites);
        for x in sites {
            if (0..D).any(|a| (closed[a][0] && x[a] < min[a]) || (closed[a][1] && x[a] > max[a])) {
                // The nearest point of the interior is the wall surface.
                let point = Vector::<D>::from_fn(|a, _| x[a].clamp(min[a], max[a]));
                let d = (point - x).norm();
                wall.push(x);
                surface.push(WallSurface { point, normal: (point - x) / d });
                velocity.push(vector(&b.velocity));
            }
        }
    }
    if let Some(profile) = &scene.profile {
        for (site, (sx, sz, nx, nz)) in profile.wall_sites(dx, layers as f64 * dx) {
            wall.push(from_xz(site));
            surface.push(WallSurface { point: from_xz((sx, sz)), normal: from_xz((nx, nz)) });
            velocity.push(Vector::zeros());
        }
    }
    if let Some(dem) = &scene.dem {
        for (site, point, normal) in dem.surface.wall_sites(dx, layers) {
            wall.push(from_xyz(site));
            surface.push(WallSurface { point: from_xyz(point), normal: from_xyz(normal) });
            velocity.push(Vector::zeros());
        }
    }
    for r in &scene.walls {
        let (min, max) = (vector::<D>(&r.min), vector::<D>(&r.max));
        let mut sites = Vec::new();
        fill_box(&min, &max, dx, &mut sites);
        for x in sites {
            // The nearest face of the cuboid is the wall surface (the first on a tie, in
            // the order x min, x max, then the next axis).
            let mut best = (f64::INFINITY, 0, false);
            for a in 0..D {
                for (upper, d) in [(false, x[a] - min[a]), (true, max[a] - x[a])] {
                    if d < best.0 {
                        best = (d, a, upper);
                    }
                }
            }
            let (_, a, upper) = best;
            let mut point = x;
            point[a] = if upper { max[a] } else { min[a] };
            let mut normal = Vector::<D>::zeros();
            normal[a] = if upper { 1.0 } else { -1.0 };
            wall.push(x);
            surface.push(WallSurface { point, normal });
            velocity.push(Vector::zeros());
        }
    }
    // Drop duplicates (overlapping boxes and rectangles) on the lattice.
    let key = |x: &Vector<D>| -> [i64; D] { std::array::from_fn(|a| (x[a] / dx * 2.0).round() as i64) };
    let mut seen = std::collections::HashSet::new();
    fluid.retain(|p| seen.insert(key(p)));
    let keep: Vec<bool> = wall.iter().map(|p| seen.insert(key(p))).collect();
    let mut k = keep.iter();
    wall.retain(|_| *k.next().unwrap());
    let mut k = keep.iter();
    surface.retain(|_| *k.next().unwrap());
    let mut k = keep.iter();
    velocity.retain(|_| *k.next().unwrap());

    let n_fluid = fluid.len();
    let n = n_fluid + wall.len();
    let mut periods = [None; D];
    if let Some(per) = &scene.periodic {
        for (axis, span) in per.axes() {
            periods[axis] = Some((span[0], span[1] - span[0]));
        }
    }
    Particles {
        x: fluid.into_iter().chain(wall).collect(),
        v: std::iter::repeat_n(Vector::zeros(), n_fluid).chain(velocity).collect(),
        pressure: vec![0.0; n],
        density: vec![scene.fluid.density; n],
        n_fluid,
        mass,
        periods,
        wall_surface: surface,
        spacing: dx,
    }
}

/// Wall layers needed to fill the kernel support 2h.
pub fn wall_layers(scene: &Scene) -> usize {
    (2.0 * scene.resolution.h_factor - 1e-9).ceil() as usize
}

/// Lattice sites at cell centres of the dx grid inside [min, max] (cells whose centre
/// lies inside), x varying fastest and the vertical axis slowest.
fn fill_box<const D: usize>(min: &Vector<D>, max: &Vector<D>, dx: f64, out: &mut Vec<Vector<D>>) {
    let n: [usize; D] = std::array::from_fn(|a| ((max[a] - min[a]) / dx + 1e-9).floor() as usize);
    let total: usize = n.iter().product();
    out.reserve(total);
    for mut k in 0..total {
        let mut x = *min;
        for a in 0..D {
            x[a] = min[a] + ((k % n[a]) as f64 + 0.5) * dx;
            k /= n[a];
        }
        out.push(x);
    }
}
