//! Plan-view maps of a run over a DEM, on the DEM's own grid (same origin, cell size and
//! CRS), as RAMMS and r.avaflow give them: flow depth per frame, and over the run the
//! maximum flow depth, speed and pressure, the arrival time and the final deposit.
//!
//! Flow depth is the fluid volume over a cell per unit of map area, so it is measured
//! vertically: each particle's volume dx^3 is spread over the cells around it with the
//! plan-view (2D) cubic spline of smoothing length max(`output.map_smoothing`, cell
//! size), default h, sampled at the cell centres and normalised over the cells of the
//! grid. A continuous deposit therefore gives a continuous map (the spline sums to a
//! constant over a particle lattice to 1e-3 at h = 2 dx), and the depths integrate to
//! the fluid volume on the map exactly (the mass balance the summary reports). The
//! slope-normal depth (RAMMS and r.avaflow compute in slope-following coordinates) is
//! the vertical one times cos(slope) of the DEM's cell, written beside it for the
//! envelope and the deposit. Speed is the depth-averaged speed of the column (the
//! volume-weighted mean of |v| of the particles whose footprint covers the cell);
//! pressure is the largest fluid pressure among them (the basal load). Envelopes and
//! the arrival time are taken every step; a cell has arrived once its depth reaches
//! `output.arrival_depth`.

pub mod keys;

use crate::gis::Grid;
use crate::petsc::mpi::Op;
use crate::simulation::Simulation;
use crate::sph::core::kernel::CubicSpline;

pub struct Maps {
    /// The DEM's grid: its geometry, and the terrain elevation as its values.
    pub grid: Grid,
    /// Particle volume dx^D (m^3).
    volume: f64,
    /// The plan-view kernel each particle's volume is spread with.
    footprint: CubicSpline<2>,
    /// cos(slope) of each cell: a slope-normal depth is the vertical one times this.
    pub slope_cosine: Vec<f64>,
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
    /// The cells the latest step covered, and every cell covered since the start.
    flow_window: Window,
    touched: Window,
}

/// A rectangle of grid cells, rows and columns as half-open ranges (empty: start >= end).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub rows: (usize, usize),
    pub cols: (usize, usize),
}

impl Window {
    pub const EMPTY: Window = Window { rows: (usize::MAX, 0), cols: (usize::MAX, 0) };

    pub fn is_empty(&self) -> bool {
        self.rows.0 >= self.rows.1 || self.cols.0 >= self.cols.1
    }

    fn len(&self) -> usize {
        if self.is_empty() {
            0
        } else {
            (self.rows.1 - self.rows.0) * (self.cols.1 - self.cols.0)
        }
    }

    fn with(self, row: usize, col: usize) -> Window {
        Window { rows: (self.rows.0.min(row), self.rows.1.max(row + 1)), cols: (self.cols.0.min(col), self.cols.1.max(col + 1)) }
    }

    fn union(self, o: Window) -> Window {
        match (self.is_empty(), o.is_empty()) {
            (_, true) => self,
            (true, false) => o,
            _ => Window {
                rows: (self.rows.0.min(o.rows.0), self.rows.1.max(o.rows.1)),
                cols: (self.cols.0.min(o.cols.0), self.cols.1.max(o.cols.1)),
            },
        }
    }

    /// Index of cell (row, col) within the window, row by row.
    fn index(&self, row: usize, col: usize) -> usize {
        (row - self.rows.0) * (self.cols.1 - self.cols.0) + col - self.cols.0
    }

    /// The grid indices (row-major, `width` columns) of the window's cells, row by row.
    pub fn cells(self, width: usize) -> impl Iterator<Item = usize> {
        let cols = self.cols;
        let rows = if self.is_empty() { 0..0 } else { self.rows.0..self.rows.1 };
        rows.flat_map(move |r| (cols.0..cols.1).map(move |c| r * width + c))
    }

    /// The window's part of a whole-grid array, row by row.
    pub fn cut(self, width: usize, values: &[f64]) -> Vec<f64> {
        self.cells(width).map(|k| values[k]).collect()
    }
}

impl Maps {
    /// The maps of a DEM scene; None for other scenes.
    pub fn new<const D: usize>(sim: &Simulation<D>) -> Option<Maps> {
        let dem = sim.scene.dem.as_ref()?;
        let grid = dem.surface.grid.clone();
        let out = &sim.scene.output;
        let volume = sim.particles.particle_volume();
        let released = sim.particles.n_fluid as f64 * volume;
        let arrival_depth = out.arrival_depth.unwrap_or(0.5 * sim.scene.resolution.dx);
        Some(Maps::on_grid(grid, out.map_smoothing.unwrap_or(sim.scene.h()), volume, arrival_depth, released))
    }

    /// Empty maps on `grid` for particles of volume `volume` spread with smoothing
    /// length `smoothing` (raised to the cell size).
    fn on_grid(grid: Grid, smoothing: f64, volume: f64, arrival_depth: f64, released_volume: f64) -> Maps {
        let n = grid.width * grid.height;
        let cell = grid.transform[1].abs().max(grid.transform[5].abs());
        Maps {
            footprint: CubicSpline::new(smoothing.max(cell)),
            slope_cosine: slope_cosine(&grid),
            grid,
            volume,
            arrival_depth,
            flow_depth: vec![0.0; n],
            max_flow_depth: vec![0.0; n],
            max_speed: vec![0.0; n],
            max_pressure: vec![0.0; n],
            arrival_time: vec![f64::NAN; n],
            volume_on_map: 0.0,
            released_volume,
            flow_window: Window::EMPTY,
            touched: Window::EMPTY,
        }
    }

    /// The cells a particle at (x, y) covers and their weights (summing to 1): the
    /// plan-view kernel at the cell centres, normalised over the grid's cells. Empty when
    /// no cell centre lies within its support.
    fn footprint(&self, x: f64, y: f64, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let t = &self.grid.transform;
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let fc = (x - t[0]) / t[1] - 0.5;
        let fr = (y - t[3]) / t[5] - 0.5;
        let support = self.footprint.support();
        let (rc, rr) = (support / t[1].abs(), support / t[5].abs());
        let (c0, c1) = (((fc - rc).ceil() as i64).max(0), ((fc + rc).floor() as i64).min(w - 1));
        let (r0, r1) = (((fr - rr).ceil() as i64).max(0), ((fr + rr).floor() as i64).min(h - 1));
        let mut total = 0.0;
        for r in r0..=r1 {
            let dy = (r as f64 - fr) * t[5];
            for c in c0..=c1 {
                let dx = (c as f64 - fc) * t[1];
                let wgt = self.footprint.w((dx * dx + dy * dy).sqrt());
                if wgt > 0.0 {
                    out.push(((r * w + c) as usize, wgt));
                    total += wgt;
                }
            }
        }
        for (_, wgt) in out.iter_mut() {
            *wgt /= total;
        }
    }

    /// A vertical depth map as slope-normal depths (times cos(slope) of each cell).
    pub fn slope_normal(&self, vertical: &[f64]) -> Vec<f64> {
        vertical.iter().zip(&self.slope_cosine).map(|(d, c)| d * c).collect()
    }

    /// Takes the state after a step: the flow depth now, and the envelopes. Under
    /// mpirun each rank spreads the particles it owns and the cells' sums and maxima are
    /// combined over the ranks (over the window of cells any rank touched), so every
    /// rank holds the same maps (no particle is gathered). Only that window is worked
    /// on (and the previous step's, whose depths go back to zero): a DEM of 10^7 cells
    /// costs a step no more than one the size of the flow.
    pub fn update<const D: usize>(&mut self, sim: &Simulation<D>) {
        let p = &sim.particles;
        let width = self.grid.width;
        // Each particle's cells, one after another (particle i's run ends at ends[i]).
        let (mut cells, mut ends, mut mine) = (Vec::new(), Vec::new(), Vec::new());
        let mut footprint = Vec::new();
        let mut local = Window::EMPTY;
        for i in 0..sim.owned_fluid() {
            if sim.is_lost(i) {
                continue;
            }
            self.footprint(p.x[i][0], p.x[i][1], &mut footprint);
            for &(k, _) in &footprint {
                local = local.with(k / width, k % width);
            }
            cells.extend_from_slice(&footprint);
            ends.push(cells.len());
            mine.push(i);
        }
        let mut bounds = [-(local.rows.0 as f64), local.rows.1 as f64, -(local.cols.0 as f64), local.cols.1 as f64];
        sim.combine_over_ranks(&mut bounds, Op::Max);
        let now = Window { rows: ((-bounds[0]) as usize, bounds[1] as usize), cols: ((-bounds[2]) as usize, bounds[3] as usize) };
        // The previous step's depths, where this step's window does not reach them.
        let before = std::mem::replace(&mut self.flow_window, now);
        for k in before.cells(width) {
            self.flow_depth[k] = 0.0;
        }
        self.touched = self.touched.union(now);
        let m = now.len();
        let mut volume = vec![0.0; m];
        let mut speed_volume = vec![0.0; m];
        let mut pressure = vec![f64::NEG_INFINITY; m];
        let mut start = 0;
        for (&i, &end) in mine.iter().zip(&ends) {
            let s = p.v[i].norm();
            for &(k, wgt) in &cells[start..end] {
                let j = now.index(k / width, k % width);
                volume[j] += wgt * self.volume;
                speed_volume[j] += wgt * self.volume * s;
                pressure[j] = pressure[j].max(p.pressure[i]);
            }
            start = end;
        }
        if m > 0 {
            let mut sums = [&volume[..], &speed_volume[..]].concat();
            sim.combine_over_ranks(&mut sums, Op::Sum);
            volume.copy_from_slice(&sums[..m]);
            speed_volume.copy_from_slice(&sums[m..]);
            sim.combine_over_ranks(&mut pressure, Op::Max);
        }
        let area = self.grid.cell_area();
        self.volume_on_map = volume.iter().sum();
        for (j, k) in now.cells(width).enumerate() {
            let depth = volume[j] / area;
            self.flow_depth[k] = depth;
            if depth > 0.0 {
                self.max_flow_depth[k] = self.max_flow_depth[k].max(depth);
                self.max_speed[k] = self.max_speed[k].max(speed_volume[j] / volume[j]);
                self.max_pressure[k] = self.max_pressure[k].max(pressure[j]);
            }
            if self.arrival_time[k].is_nan() && depth >= self.arrival_depth {
                self.arrival_time[k] = sim.time;
            }
        }
    }

    /// The cells whose envelopes have changed since the maps were made (or restored):
    /// outside it the maps hold what they started with.
    pub fn touched(&self) -> Window {
        self.touched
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

/// cos(slope) of each cell of an elevation grid, 1 / sqrt(1 + |grad z|^2), with the
/// gradient by central differences (one-sided at the grid's edges).
fn slope_cosine(grid: &Grid) -> Vec<f64> {
    let (w, h) = (grid.width, grid.height);
    let z = |c: usize, r: usize| grid.values.get(r * w + c).copied().unwrap_or(0.0);
    let slope = |lo: usize, hi: usize, spacing: f64, at: &dyn Fn(usize) -> f64| {
        if hi > lo {
            (at(hi) - at(lo)) / ((hi - lo) as f64 * spacing)
        } else {
            0.0
        }
    };
    let (sx, sy) = (grid.transform[1].abs(), grid.transform[5].abs());
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let gx = slope(c.saturating_sub(1), (c + 1).min(w - 1), sx, &|k| z(k, r));
            let gy = slope(r.saturating_sub(1), (r + 1).min(h - 1), sy, &|k| z(c, k));
            out.push(1.0 / (1.0 + gx * gx + gy * gy).sqrt());
        }
    }
    out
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

    /// Maps on a w x h grid of `cell` m cells over elevation z(x, y), for particles of
    /// spacing dx spread with h = 2 dx.
    fn maps_over(w: usize, h: usize, cell: f64, dx: f64, z: impl Fn(f64, f64) -> f64) -> Maps {
        let mut grid = Grid { width: w, height: h, transform: [0.0, cell, 0.0, h as f64 * cell, 0.0, -cell], values: Vec::new() };
        grid.values = (0..w * h).map(|k| grid.centre(k % w, k / w)).map(|(x, y)| z(x, y)).collect();
        Maps::on_grid(grid, 2.0 * dx, dx.powi(3), 0.5 * dx, 0.0)
    }

    fn maps(cell: f64, dx: f64) -> Maps {
        maps_over(10, 8, cell, dx, |_, _| 0.0)
    }

    /// The depth map of particles at `points`, as `update` spreads them.
    fn depth(m: &Maps, points: &[(f64, f64)]) -> Vec<f64> {
        let mut volume = vec![0.0; m.flow_depth.len()];
        let mut cells = Vec::new();
        for &(x, y) in points {
            m.footprint(x, y, &mut cells);
            for &(k, wgt) in &cells {
                volume[k] += wgt * m.volume;
            }
        }
        volume.iter().map(|v| v / m.grid.cell_area()).collect()
    }

    #[test]
    fn a_footprint_sums_to_one_and_stays_on_the_grid() {
        for (cell, dx) in [(1.0, 1.0), (2.0, 1.0), (0.5, 1.5), (10.0, 0.5)] {
            let m = maps(cell, dx);
            let mut cells = Vec::new();
            for (x, y) in [(3.3, 2.7), (0.01, 0.01), (4.9, 3.9), (5.0, 4.0)] {
                m.footprint(x * cell, y * cell, &mut cells);
                let total: f64 = cells.iter().map(|c| c.1).sum();
                assert!((total - 1.0).abs() < 1e-12 && !cells.is_empty(), "cell {cell} dx {dx} at ({x}, {y})");
                assert!(cells.iter().all(|&(k, w)| k < 80 && w > 0.0));
            }
        }
    }

    /// Bayi's case: particles of 8 m over 10 m cells. A one-particle sheet on the
    /// particle lattice must map to a uniform depth dx away from its edges (a tent of
    /// one cell gave a salt-and-pepper map), and the map holds the sheet's volume.
    #[test]
    fn a_continuous_sheet_gives_a_continuous_map_that_holds_its_volume() {
        let (cell, dx) = (10.0, 8.0);
        let m = maps_over(40, 40, cell, dx, |_, _| 0.0);
        let points: Vec<(f64, f64)> =
            (0..40).flat_map(|i| (0..40).map(move |j| (40.0 + (i as f64 + 0.5) * dx, 40.0 + (j as f64 + 0.5) * dx))).collect();
        let d = depth(&m, &points);
        let held: f64 = d.iter().sum::<f64>() * m.grid.cell_area();
        assert!((held / (points.len() as f64 * dx.powi(3)) - 1.0).abs() < 1e-12, "volume on the map {held}");
        // Interior cells: centres at least the support plus a cell inside the sheet.
        let margin = m.footprint.support() + cell;
        let (lo, hi) = (40.0 + margin, 40.0 + 40.0 * dx - margin);
        let interior: Vec<f64> = (0..d.len())
            .filter(|&k| {
                let (x, y) = m.grid.centre(k % 40, k / 40);
                (lo..=hi).contains(&x) && (lo..=hi).contains(&y)
            })
            .map(|k| d[k] / dx)
            .collect();
        assert!(interior.len() > 100);
        let (min, max) = interior.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(min > 0.995 && max < 1.005, "interior depth / dx in [{min}, {max}]");
    }

    #[test]
    fn the_slope_normal_depth_takes_the_cosine_of_the_dem_slope() {
        let tan = 30f64.to_radians().tan();
        let m = maps_over(12, 9, 2.0, 1.0, |x, y| 100.0 - x * tan + 0.0 * y);
        for (k, c) in m.slope_cosine.iter().enumerate() {
            assert!((c - 30f64.to_radians().cos()).abs() < 1e-12, "cell {k}: {c}");
        }
        let flat = maps(1.0, 1.0);
        assert!(flat.slope_cosine.iter().all(|&c| c == 1.0));
        assert!((m.slope_normal(&[2.0; 108])[5] - 2.0 * 30f64.to_radians().cos()).abs() < 1e-12);
    }
}
