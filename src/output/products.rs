//! Results a hazard engineer needs, on a regular grid along x (spacing dx): flow depth
//! and surface elevation per frame, and over the run the maximum flow depth, speed and
//! pressure (the basal load) and the final deposit. The bed is the terrain profile where the scene has one,
//! else the lowest fluid particle's level at the start (a flat floor). In 3D the bins
//! run along x and take the highest particle across y (a side view of a channel; over a
//! DEM the plan-view rasters are `output/maps`).

use crate::petsc::mpi::Op;
use crate::simulation::Simulation;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct AlongProfile {
    /// Bin centres along x, m.
    pub x: Vec<f64>,
    /// Bed elevation, m.
    pub bed_z: Vec<f64>,
    /// Highest flow depth seen in each bin over the run, m.
    pub max_flow_depth: Vec<f64>,
    /// Highest fluid speed seen in each bin over the run, m/s.
    pub max_speed: Vec<f64>,
    /// Highest fluid pressure seen in each bin over the run (the basal load), Pa.
    pub max_pressure: Vec<f64>,
    /// Free-surface elevation at the last frame (NaN where no fluid), m.
    pub final_surface_z: Vec<f64>,
    /// Deposit thickness at the last frame (0 where no fluid), m.
    pub deposit_thickness: Vec<f64>,
    /// Toe of the mass at the start and at the end: the largest x where the fluid is at
    /// least `TOE_DEPTH` dx thick (so stray particles ahead of the flow do not count), m.
    pub initial_toe_x: f64,
    pub deposit_toe_x: f64,
}

/// Thickness, in dx, that counts as flow for the toe.
pub const TOE_DEPTH: f64 = 2.0;

/// Accumulates the envelopes frame by frame.
pub struct ProfileProducts {
    x0: f64,
    /// Bin width: `[output] grid_spacing`, default dx.
    dx: f64,
    /// Particle spacing dx (the toe's thickness scale).
    spacing: f64,
    out: AlongProfile,
}

impl ProfileProducts {
    pub fn new<const D: usize>(sim: &Simulation<D>) -> ProfileProducts {
        let p = &sim.particles;
        let dx = sim.scene.output.grid_spacing.unwrap_or(sim.scene.resolution.dx);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for x in &p.x {
            lo = lo.min(x[0]);
            hi = hi.max(x[0]);
        }
        let (lo, hi) = match &sim.scene.profile {
            Some(t) => t.x_range(),
            None => (lo, hi),
        };
        let n = (((hi - lo) / dx).ceil() as usize).max(1);
        let x: Vec<f64> = (0..n).map(|k| lo + (k as f64 + 0.5) * dx).collect();
        let flat_bed = match &sim.scene.profile {
            Some(_) => None,
            None => Some(p.x[..p.n_fluid].iter().map(|x| x[D - 1]).fold(f64::INFINITY, f64::min) - 0.5 * p.spacing),
        };
        let bed_z = x.iter().map(|&xi| match (&sim.scene.profile, flat_bed) {
            (Some(t), _) => t.elevation(xi).unwrap_or(f64::NAN),
            (None, Some(z)) => z,
            _ => f64::NAN,
        });
        let bed_z: Vec<f64> = bed_z.collect();
        let zeros = vec![0.0; n];
        ProfileProducts {
            x0: lo,
            dx,
            spacing: p.spacing,
            out: AlongProfile {
                x,
                bed_z,
                max_flow_depth: zeros.clone(),
                max_speed: zeros.clone(),
                max_pressure: zeros.clone(),
                final_surface_z: vec![f64::NAN; n],
                deposit_thickness: zeros,
                initial_toe_x: f64::NAN,
                deposit_toe_x: f64::NAN,
            },
        }
    }

    /// Takes the state after a step: surface = highest fluid particle in the bin + dx/2.
    /// Under mpirun each rank bins the particles it owns and the bins' maxima are
    /// combined over the ranks, so every rank holds the same products (no particle is
    /// gathered).
    pub fn frame<const D: usize>(&mut self, sim: &Simulation<D>) {
        let p = &sim.particles;
        let n = self.out.x.len();
        // surface, speed, pressure: maxima over the bin's particles.
        let mut bins = vec![0.0f64; 3 * n];
        bins[..n].fill(f64::NEG_INFINITY);
        for i in 0..sim.owned_fluid() {
            if sim.is_lost(i) {
                continue;
            }
            let k = ((p.x[i][0] - self.x0) / self.dx).floor();
            if k < 0.0 || k as usize >= n {
                continue;
            }
            let k = k as usize;
            bins[k] = bins[k].max(p.height(i) + 0.5 * p.spacing);
            bins[n + k] = bins[n + k].max(p.v[i].norm());
            bins[2 * n + k] = bins[2 * n + k].max(p.pressure[i]);
        }
        sim.combine_over_ranks(&mut bins, Op::Max);
        let (surface, rest) = bins.split_at(n);
        let (speed, pressure) = rest.split_at(n);
        for k in 0..n {
            let depth = if surface[k].is_finite() { (surface[k] - self.out.bed_z[k]).max(0.0) } else { 0.0 };
            self.out.max_flow_depth[k] = self.out.max_flow_depth[k].max(depth);
            self.out.max_speed[k] = self.out.max_speed[k].max(speed[k]);
            self.out.max_pressure[k] = self.out.max_pressure[k].max(pressure[k]);
            self.out.final_surface_z[k] = if surface[k].is_finite() { surface[k] } else { f64::NAN };
            self.out.deposit_thickness[k] = depth;
        }
        let toe = (0..n)
            .rev()
            .find(|&k| self.out.deposit_thickness[k] >= TOE_DEPTH * self.spacing - 1e-9)
            .map(|k| self.out.x[k] + 0.5 * self.dx)
            .unwrap_or(f64::NAN);
        if self.out.initial_toe_x.is_nan() {
            self.out.initial_toe_x = toe;
        }
        self.out.deposit_toe_x = toe;
    }

    /// The products so far.
    pub fn current(&self) -> &AlongProfile {
        &self.out
    }

    /// Carries the envelopes of an earlier part of the run (a restart) forward.
    pub fn restore(&mut self, max_flow_depth: &[f64], max_speed: &[f64], max_pressure: &[f64], initial_toe_x: f64) {
        for (dst, src) in [
            (&mut self.out.max_flow_depth, max_flow_depth),
            (&mut self.out.max_speed, max_speed),
            (&mut self.out.max_pressure, max_pressure),
        ] {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = d.max(*s);
            }
        }
        self.out.initial_toe_x = initial_toe_x;
    }

    pub fn finish(self) -> AlongProfile {
        self.out
    }
}
