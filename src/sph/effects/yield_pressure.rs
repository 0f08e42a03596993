//! The pressure the Mohr-Coulomb yield stress c + p tan(phi) reads
//! (`fluid.rheology.yield_pressure`).
//!
//! `solved` is the PPE's pressure, the paper's form. The PPE holds P = 0 on the
//! detected free surface, so a surface particle, and every particle of a sheet one or
//! two particles thick, has no frictional strength: a cohesionless material runs on
//! there as a liquid.
//!
//! `overburden` keeps the PPE's pressure wherever it is larger, and elsewhere takes the
//! weight of the material above the particle, p_y = max(p, rho0 g_n (d + dx/2)): d is
//! the particle's depth below the top of its fluid column, measured along the bed
//! normal n, and g_n = -g.n. The dx/2 is the half of its own volume above its centre,
//! so a particle alone on the bed reads rho0 g_n dx/2. This is the normal stress the
//! depth-averaged codes build their friction from (D-Claw's rho g h - p_b, AvaFrame's
//! rho g_n h, RAMMS's rho g H cos(theta)). The momentum equation keeps the PPE's
//! pressure: only the yield stress reads p_y.
//!
//! Columns are dx-wide bins of the horizontal axes (all but the last). A column's top is
//! its highest fluid particle; its bed normal is the most upward-facing normal of the
//! wall particles in it (the terrain, not a side wall), or the last axis where the
//! column has no walls. The depth along the last axis, d_z, is d_z n_z along the normal.
//! Under mpirun a rank holds every particle within 2h of its own, ghosts included, so
//! the columns of its owned particles are whole.

use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use rayon::prelude::*;
use std::collections::HashMap;

/// The column a position falls in: its dx-wide bin on the horizontal axes.
fn column<const D: usize>(x: &Vector<D>, dx: f64) -> [i64; 2] {
    let mut bin = [0i64; 2];
    for a in 0..D - 1 {
        bin[a] = (x[a] / dx).floor() as i64;
    }
    bin
}

/// What the overburden reads of a column: the height of its top and the vertical
/// component of its bed normal.
#[derive(Clone, Copy)]
struct Column {
    top: f64,
    normal: Option<(f64, f64)>,
}

/// p_y of every fluid particle (`overburden`, see the module's doc): the PPE's
/// pressure floored by rho0 g_n (d + dx/2).
pub fn overburden<const D: usize>(p: &Particles<D>, gravity: &Vector<D>, rho0: f64) -> Vec<f64> {
    let nf = p.n_fluid;
    let dx = p.spacing;
    let up = D - 1;
    let mut columns: HashMap<[i64; 2], Column> = HashMap::with_capacity(nf / 4 + 1);
    for x in &p.x[..nf] {
        let c = columns.entry(column(x, dx)).or_insert(Column { top: f64::NEG_INFINITY, normal: None });
        c.top = c.top.max(x[up]);
    }
    for (x, s) in p.x[nf..].iter().zip(&p.wall_surface) {
        // Only the walls under a column of fluid, facing up; the most upward-facing
        // (the bed, not a side wall) gives the column its normal.
        if s.normal[up] <= 0.0 {
            continue;
        }
        if let Some(c) = columns.get_mut(&column(x, dx)) {
            let g_n = (-gravity.dot(&s.normal)).max(0.0);
            if c.normal.is_none_or(|(nz, _)| s.normal[up] > nz) {
                c.normal = Some((s.normal[up], g_n));
            }
        }
    }
    let level = (-gravity[up]).max(0.0);
    (0..nf)
        .into_par_iter()
        .map(|i| {
            let x = &p.x[i];
            let c = columns[&column(x, dx)];
            let (nz, g_n) = c.normal.unwrap_or((1.0, level));
            let depth = (c.top - x[up]) * nz;
            p.pressure[i].max(rho0 * g_n * (depth + 0.5 * dx))
        })
        .collect()
}

/// The normal stress on the bed under each fluid particle that has a wall neighbour:
/// its yield pressure `py` plus the weight of the material between its centre and the
/// bed, rho0 g_n d (d its distance above the nearest upward-facing wall surface among
/// its neighbours, g_n gravity along that surface's normal); `py` itself where it has
/// none. A particle's wall pairs take the material's viscosity at this pressure, so a
/// sheet n particles thick meets the bed's whole Coulomb friction, not the
/// (n - 1/2)/n of it its bottom particle reads at its centre.
pub fn bed_pressure<const D: usize>(p: &Particles<D>, nl: &NeighbourList, gravity: &Vector<D>, rho0: f64, py: &[f64]) -> Vec<f64> {
    (0..p.n_fluid)
        .into_par_iter()
        .map(|i| match bed_under(p, nl, i) {
            Some((normal, d)) => py[i] + rho0 * (-gravity.dot(&normal)).max(0.0) * d.max(0.0),
            None => py[i],
        })
        .collect()
}

/// The bed under fluid particle i: the normal of the nearest upward-facing wall surface
/// among its neighbours, and the particle's height above that surface; None where it has
/// no such wall neighbour.
pub fn bed_under<const D: usize>(p: &Particles<D>, nl: &NeighbourList, i: usize) -> Option<(Vector<D>, f64)> {
    let nf = p.n_fluid;
    nl.of(i)
        .iter()
        .map(|&j| j as usize)
        .filter(|&j| j >= nf && p.wall_surface[j - nf].normal[D - 1] > 0.0)
        .map(|j| {
            let s = &p.wall_surface[j - nf];
            (s.normal, (p.sep(i, j) + (p.x[j] - s.point)).dot(&s.normal))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::core::particles::WallSurface;
    use nalgebra::Vector2;

    /// A sheet `layers` particles thick on a flat floor, dx = 1, rho0 = 1000.
    fn sheet(layers: usize) -> Particles<2> {
        let fluid: Vec<Vector2<f64>> =
            (0..10).flat_map(|i| (0..layers).map(move |k| Vector2::new(i as f64 + 0.5, k as f64 + 0.5))).collect();
        let walls: Vec<Vector2<f64>> = (0..10).map(|i| Vector2::new(i as f64 + 0.5, -0.5)).collect();
        Particles::for_test(&fluid, &walls)
    }

    #[test]
    fn a_resting_sheet_reads_its_weight() {
        let p = sheet(3);
        let g = Vector2::new(0.0, -9.81);
        let py = overburden(&p, &g, 1000.0);
        for (i, x) in p.x[..p.n_fluid].iter().enumerate() {
            // depth below the top particle plus the half particle above it
            let want = 1000.0 * 9.81 * (2.5 - x[1] + 0.5);
            assert!((py[i] - want).abs() < 1e-9, "{} at z = {}: {want}", py[i], x[1]);
        }
        // One particle thick: rho0 g dx / 2 at the surface.
        let one = overburden(&sheet(1), &g, 1000.0);
        assert!(one.iter().all(|&v| (v - 4905.0).abs() < 1e-9), "{one:?}");
    }

    #[test]
    fn the_bed_carries_the_whole_column() {
        // A one-particle sheet: its centre reads rho0 g dx/2, the bed under it rho0 g dx.
        let p = sheet(1);
        let nl = NeighbourList::build_with_walls(&p.x, p.n_fluid, 2.0, &p.periods);
        let g = Vector2::new(0.0, -9.81);
        let py = overburden(&p, &g, 1000.0);
        let bed = bed_pressure(&p, &nl, &g, 1000.0, &py);
        assert!(bed.iter().all(|&v| (v - 9810.0).abs() < 1e-9), "{bed:?}");
        // A particle with no wall neighbour keeps its own.
        let far = Particles::for_test(&[Vector2::new(0.5, 10.5)], &[Vector2::new(0.5, -0.5)]);
        let nl = NeighbourList::build_with_walls(&far.x, far.n_fluid, 2.0, &far.periods);
        assert_eq!(bed_pressure(&far, &nl, &g, 1000.0, &[7.0]), vec![7.0]);
    }

    #[test]
    fn a_larger_solved_pressure_is_kept() {
        let mut p = sheet(2);
        p.pressure[0] = 1e6;
        let py = overburden(&p, &Vector2::new(0.0, -9.81), 1000.0);
        assert_eq!(py[0], 1e6);
    }

    #[test]
    fn on_a_slope_depth_and_gravity_are_taken_along_the_bed_normal() {
        // A bed tilted by theta under a one-column sheet: d_n = d_z cos, g_n = g cos.
        let theta = 30f64.to_radians();
        let normal = Vector2::new(-theta.sin(), theta.cos());
        let mut p = Particles::for_test(&[Vector2::new(0.5, 0.5), Vector2::new(0.5, 2.5)], &[Vector2::new(0.5, -0.5)]);
        p.wall_surface[0] = WallSurface { point: Vector2::new(0.5, 0.0), normal };
        let py = overburden(&p, &Vector2::new(0.0, -9.81), 1000.0);
        let g_n = 9.81 * theta.cos();
        assert!((py[0] - 1000.0 * g_n * (2.0 * theta.cos() + 0.5)).abs() < 1e-9);
        assert!((py[1] - 1000.0 * g_n * 0.5).abs() < 1e-9);
        // A side wall (horizontal normal) in the column does not replace the bed.
        let mut q = p.clone();
        q.x.push(Vector2::new(0.2, 1.0));
        q.v.push(Vector2::zeros());
        q.pressure.push(0.0);
        q.density.push(1000.0);
        q.wall_surface.push(WallSurface { point: Vector2::new(0.0, 1.0), normal: Vector2::new(1.0, 0.0) });
        assert_eq!(overburden(&q, &Vector2::new(0.0, -9.81), 1000.0), py);
    }
}
