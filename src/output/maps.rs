//! Plan-view maps of a run over a DEM, on the DEM's own grid (same origin, cell size and
//! CRS), as RAMMS and r.avaflow give them: flow depth per frame, and over the run the
//! maximum flow depth, speed and pressure, the arrival time and the final deposit.
//!
//! Flow depth is the fluid volume over a cell per unit of map area (measured
//! vertically): each particle's volume dx^3 is spread over the cells around it with a
//! tent of half-width max(dx, cell size) along each axis, normalised over the cells of
//! the grid, so the depths integrate to the fluid volume on the map exactly (the mass
//! balance the summary reports). Speed is the depth-averaged speed of the column (the
//! volume-weighted mean of |v| of the particles the cell's tent covers); pressure is the
//! largest fluid pressure among them (the basal load). Envelopes and the arrival time are
//! taken every step; a cell has arrived once its depth reaches `output.arrival_depth`.

use crate::gis::Grid;
use crate::params::{p, Param, Range::Positive};
use crate::petsc::mpi::Op;
use crate::simulation::Simulation;

/// The scene keys this module reads, declared once (`params` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("output.arrival_depth", "number", "dx / 2", Some(Positive), "m", "DEM runs: flow depth at which a cell counts as reached (arrival_time)"),
];

pub struct Maps {
    /// The DEM's grid: its geometry, and the terrain elevation as its values.
    pub grid: Grid,
    /// Particle volume dx^D (m^3).
    volume: f64,
    /// Tent half-widths along x and y, m.
    reach: (f64, f64),
    pub arrival_depth: f64,
    /// The latest step's flow depth, m.
    pub flow_depth: Vec<f64>,
    pub max_flow_depth: Vec<f64>,
    pub max_speed: Vec<f64>,
    pub max_pressure: Vec<f64>,
    /// Simulated time when the depth first reached `arrival_depth`; NaN before.
    pub arrival_time: Vec<f64>,
    /// Fluid volume on the map at the latest step, and the released volume, m^3.
    pub volume_on_map: f64,
    pub released_volume: f64,
}

impl Maps {
    /// The maps of a DEM scene; None for other scenes.
    pub fn new<const D: usize>(sim: &Simulation<D>) -> Option<Maps> {
        let dem = sim.scene.dem.as_ref()?;
        let grid = dem.surface.grid.clone();
        let dx = sim.scene.resolution.dx;
        let volume = sim.particles.particle_volume();
        Some(Maps::on_grid(grid, dx, volume, sim.scene.output.arrival_depth.unwrap_or(0.5 * dx), sim.particles.n_fluid as f64 * volume))
    }

    /// Empty maps on `grid` for particles of spacing dx and volume `volume`.
    fn on_grid(grid: Grid, dx: f64, volume: f64, arrival_depth: f64, released_volume: f64) -> Maps {
        let n = grid.width * grid.height;
        let reach = (dx.max(grid.transform[1].abs()), dx.max(grid.transform[5].abs()));
        Maps {
            grid,
            volume,
            reach,
            arrival_depth,
            flow_depth: vec![0.0; n],
            max_flow_depth: vec![0.0; n],
            max_speed: vec![0.0; n],
            max_pressure: vec![0.0; n],
            arrival_time: vec![f64::NAN; n],
            volume_on_map: 0.0,
            released_volume,
        }
    }

    /// The cells a particle at (x, y) covers and their weights (summing to 1); empty
    /// when none lies within reach.
    fn footprint(&self, x: f64, y: f64, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let t = &self.grid.transform;
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let fc = (x - t[0]) / t[1] - 0.5;
        let fr = (y - t[3]) / t[5] - 0.5;
        let (rc, rr) = (self.reach.0 / t[1].abs(), self.reach.1 / t[5].abs());
        let (c0, c1) = (((fc - rc).ceil() as i64).max(0), ((fc + rc).floor() as i64).min(w - 1));
        let (r0, r1) = (((fr - rr).ceil() as i64).max(0), ((fr + rr).floor() as i64).min(h - 1));
        let mut total = 0.0;
        for r in r0..=r1 {
            let wr = 1.0 - (r as f64 - fr).abs() / rr;
            if wr <= 0.0 {
                continue;
            }
            for c in c0..=c1 {
                let wc = 1.0 - (c as f64 - fc).abs() / rc;
                if wc > 0.0 {
                    out.push(((r * w + c) as usize, wr * wc));
                    total += wr * wc;
                }
            }
        }
        for (_, wgt) in out.iter_mut() {
            *wgt /= total;
        }
    }

    /// Takes the state after a step: the flow depth now, and the envelopes. Under
    /// mpirun each rank spreads the particles it owns and the cells' sums and maxima are
    /// combined over the ranks (over the window of cells any rank touched), so every
    /// rank holds the same maps (no particle is gathered).
    pub fn update<const D: usize>(&mut self, sim: &Simulation<D>) {
        let p = &sim.particles;
        let n = self.flow_depth.len();
        let mut volume = vec![0.0; n];
        let mut speed_volume = vec![0.0; n];
        let mut pressure = vec![f64::NEG_INFINITY; n];
        let mut cells = Vec::new();
        let (mut lo, mut hi) = (n, 0);
        for i in 0..sim.owned_fluid() {
            if sim.is_lost(i) {
                continue;
            }
            self.footprint(p.x[i][0], p.x[i][1], &mut cells);
            let s = p.v[i].norm();
            for &(k, wgt) in &cells {
                volume[k] += wgt * self.volume;
                speed_volume[k] += wgt * self.volume * s;
                pressure[k] = pressure[k].max(p.pressure[i]);
                lo = lo.min(k);
                hi = hi.max(k + 1);
            }
        }
        let mut window = [-(lo as f64), hi as f64];
        sim.combine_over_ranks(&mut window, Op::Max);
        let (lo, hi) = ((-window[0]) as usize, window[1] as usize);
        if lo < hi {
            let mut sums = [&volume[lo..hi], &speed_volume[lo..hi]].concat();
            sim.combine_over_ranks(&mut sums, Op::Sum);
            volume[lo..hi].copy_from_slice(&sums[..hi - lo]);
            speed_volume[lo..hi].copy_from_slice(&sums[hi - lo..]);
            sim.combine_over_ranks(&mut pressure[lo..hi], Op::Max);
        }
        let area = self.grid.cell_area();
        self.volume_on_map = volume.iter().sum();
        for k in 0..n {
            let depth = volume[k] / area;
            self.flow_depth[k] = depth;
            if depth > 0.0 {
                self.max_flow_depth[k] = self.max_flow_depth[k].max(depth);
                self.max_speed[k] = self.max_speed[k].max(speed_volume[k] / volume[k]);
                self.max_pressure[k] = self.max_pressure[k].max(pressure[k]);
            }
            if self.arrival_time[k].is_nan() && depth >= self.arrival_depth {
                self.arrival_time[k] = sim.time;
            }
        }
    }

    /// Carries the envelopes of an earlier part of the run (a restart) forward.
    pub fn restore(&mut self, max_flow_depth: &[f64], max_speed: &[f64], max_pressure: &[f64], arrival_time: &[f64]) {
        for (dst, src) in
            [(&mut self.max_flow_depth, max_flow_depth), (&mut self.max_speed, max_speed), (&mut self.max_pressure, max_pressure)]
        {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = d.max(*s);
            }
        }
        for (d, s) in self.arrival_time.iter_mut().zip(arrival_time) {
            if s.is_finite() {
                *d = if d.is_finite() { d.min(*s) } else { *s };
            }
        }
    }

    /// Released volume against the volume on the map plus the volume that left it.
    pub fn balance(&self, outflow_volume: f64) -> VolumeBalance {
        let accounted = self.volume_on_map + outflow_volume;
        VolumeBalance {
            released_m3: self.released_volume,
            on_map_m3: self.volume_on_map,
            outflow_m3: outflow_volume,
            relative_error: (accounted - self.released_volume) / self.released_volume,
        }
    }
}

/// The volume account of a DEM run (the summary's `volume`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct VolumeBalance {
    pub released_m3: f64,
    /// The deposit and the flow still moving: the integral of the latest flow depth.
    pub on_map_m3: f64,
    /// Particles that left the DEM.
    pub outflow_m3: f64,
    /// (on_map + outflow - released) / released.
    pub relative_error: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn maps(cell: f64, dx: f64) -> Maps {
        let (w, h) = (10, 8);
        let grid = Grid { width: w, height: h, transform: [0.0, cell, 0.0, h as f64 * cell, 0.0, -cell], values: vec![0.0; w * h] };
        Maps::on_grid(grid, dx, dx.powi(3), 0.5 * dx, 0.0)
    }

    #[test]
    fn a_footprint_sums_to_one_and_stays_on_the_grid() {
        for (cell, dx) in [(1.0, 1.0), (2.0, 1.0), (0.5, 1.5)] {
            let m = maps(cell, dx);
            let mut cells = Vec::new();
            for (x, y) in [(3.3, 2.7), (0.01, 0.01), (4.9, 3.9)] {
                m.footprint(x * cell, y * cell, &mut cells);
                let total: f64 = cells.iter().map(|c| c.1).sum();
                assert!((total - 1.0).abs() < 1e-12 && !cells.is_empty(), "cell {cell} dx {dx} at ({x}, {y})");
                assert!(cells.iter().all(|&(k, w)| k < 80 && w > 0.0));
            }
            // A particle at a cell centre with dx = cell covers that cell alone.
            if cell == dx {
                m.footprint(3.5 * cell, 2.5 * cell, &mut cells);
                assert_eq!(cells.len(), 1);
            }
        }
    }
}
