//! Drives a simulation to its end time: output frames, progress, the summary.

use crate::output::netcdf::FrameWriter;
use crate::output::products::ProfileProducts;
use crate::output::summary::{stop_time, ParticleCounts, PetscOptions, PpeSummary, Summary, ViscousSummary};
use crate::scene::Scene;
use crate::simulation::{SimError, Simulation};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

pub struct RunOptions {
    pub out: Option<PathBuf>,
    pub quiet: bool,
    /// The command line, recorded in the output's history.
    pub command: String,
    /// The scene text, recorded in the output.
    pub scene_text: String,
}

/// Runs the scene to its end time. A failed step still yields a summary (with `error`
/// set) so the caller can write it before reporting the failure.
pub fn run(scene: Scene, opts: &RunOptions) -> Result<(Summary, Option<SimError>)> {
    let started = Instant::now();
    let mut sim = Simulation::new(scene)?;
    let mut writer = match &opts.out {
        Some(path) => Some(
            FrameWriter::create(path, &sim, &opts.scene_text, &opts.command)
                .with_context(|| format!("cannot create NetCDF output {}", path.display()))?,
        ),
        None => None,
    };
    let end = sim.scene.time.end;
    let interval = sim.scene.output.interval;
    let mut front = vec![[0.0, sim.front()]];
    let mut energy = vec![[0.0, sim.kinetic_energy()]];
    let mut products = ProfileProducts::new(&sim);
    products.frame(&sim);
    if let Some(w) = writer.as_mut() {
        w.write_frame(&sim).context("writing NetCDF frame")?;
    }
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(1000);
        b.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {msg} ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let (mut it_sum, mut it_max, mut unk_sum, mut res_max) = (0u64, 0u32, 0u64, 0.0f64);
    let (mut visc_sum, mut visc_max) = (0u64, 0u32);
    let (mut dt_min, mut dt_max) = (f64::INFINITY, 0.0f64);
    let mut next_out = interval;
    let mut failure = None;
    // A step counts as reaching an output time within a small fraction of dt.
    while sim.time < end - 1e-9 * interval {
        let target = next_out.min(end);
        let rep = match sim.advance(target) {
            Ok(r) => r,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        it_sum += rep.ppe_iterations as u64;
        it_max = it_max.max(rep.ppe_iterations);
        unk_sum += rep.ppe_unknowns as u64;
        res_max = res_max.max(rep.ppe_residual);
        visc_sum += rep.viscous_iterations as u64;
        visc_max = visc_max.max(rep.viscous_iterations);
        dt_min = dt_min.min(rep.dt);
        dt_max = dt_max.max(rep.dt);
        // Envelopes every step: peaks between frames count.
        products.frame(&sim);
        if sim.time >= target - 1e-6 * rep.dt {
            front.push([sim.time, sim.front()]);
            energy.push([sim.time, sim.kinetic_energy()]);
            if let Some(w) = writer.as_mut() {
                w.write_frame(&sim).context("writing NetCDF frame")?;
            }
            while next_out <= sim.time + 1e-6 * rep.dt {
                next_out += interval;
            }
            if sim.scene.time.stop_at_rest && stop_time(&energy).is_some() {
                break;
            }
        }
        bar.set_position(((sim.time / end) * 1000.0) as u64);
        bar.set_message(format!("t = {:.4}/{:.3} s  step {}  dt {:.2e} ({})  PPE its {}", sim.time, end, sim.step, rep.dt, rep.limit.as_str(), rep.ppe_iterations));
    }
    bar.finish_and_clear();
    if let Some(w) = writer {
        w.close().context("closing NetCDF output")?;
    }
    let steps = sim.step.max(1);
    let along = products.finish();
    let summary = Summary {
        scene: sim.scene.name.clone(),
        particles: ParticleCounts { fluid: sim.particles.n_fluid, wall: sim.particles.n_wall(), lost: sim.lost_particles() },
        steps: sim.step,
        sim_time_s: sim.time,
        wall_time_s: started.elapsed().as_secs_f64(),
        dt_min_s: if dt_min.is_finite() { dt_min } else { 0.0 },
        dt_max_s: dt_max,
        runout_m: front.last().map(|f| f[1]).unwrap_or(0.0),
        travel_m: front.last().map(|f| f[1] - front[0][1]).unwrap_or(0.0),
        deposit_toe_m: along.deposit_toe_x,
        toe_travel_m: along.deposit_toe_x - along.initial_toe_x,
        front,
        stopped_at_s: stop_time(&energy),
        kinetic_energy: energy,
        along_x: along,
        ppe: PpeSummary {
            iterations_mean: it_sum as f64 / steps as f64,
            iterations_max: it_max,
            converged_all: failure.is_none(),
            unknowns_mean: unk_sum as f64 / steps as f64,
            residual_max: res_max,
        },
        viscous: sim.viscous_solver().map(|(ksp_type, pc_type)| ViscousSummary {
            iterations_mean: visc_sum as f64 / steps as f64,
            iterations_max: visc_max,
            ksp_type,
            pc_type,
        }),
        rheology: sim.rheology_name(),
        timings: sim.timings.clone(),
        forces: sim.force_names(),
        petsc_options: PetscOptions { ksp_type: sim.ksp_type(), pc_type: sim.pc_type(), unused: Vec::new() },
        warnings: sim.warnings.clone(),
        error: failure.as_ref().map(|e| e.to_string()),
    };
    Ok((summary, failure))
}
