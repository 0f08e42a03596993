//! Drives a simulation to its end time: output frames, progress, the summary, restarts
//! and interruption.

use crate::output::netcdf::{read_restart, rewrite, Format, FrameDiagnostics, FrameWriter, OutputMeta};
use crate::output::products::ProfileProducts;
use crate::output::summary::{stop_time, ParticleCounts, PetscOptions, PpeSummary, Summary, ViscousSummary};
use crate::scene::Scene;
use crate::simulation::{SimError, Simulation};
use crate::sph::ppe_file::PpeDump;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Set by the SIGINT/SIGTERM handler: the run stops after the step in progress.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C / SIGTERM handler (once per process).
pub fn catch_interrupts() -> Result<()> {
    ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)).context("cannot install the SIGINT/SIGTERM handler")
}

pub struct RunOptions {
    pub out: Option<PathBuf>,
    pub quiet: bool,
    /// The command line, recorded in the output's history.
    pub command: String,
    /// The scene text, recorded in the output.
    pub scene_text: String,
    /// Continue from the last frame of this output (into `out` when given and
    /// different, else into this file).
    pub restart: Option<PathBuf>,
    /// Stop after this many steps (solver comparisons, quick looks).
    pub max_steps: Option<u64>,
    /// Save the PPE system of these steps (PETSc binary) into the folder.
    pub dump_ppe: Option<(PathBuf, std::collections::BTreeSet<u64>)>,
}

/// How a run ended.
#[derive(Debug)]
pub enum Outcome {
    Completed,
    Failed(SimError),
    /// SIGINT or SIGTERM: stopped after a whole step, output closed.
    Interrupted,
}

/// Runs the scene to its end time. A failed or interrupted run still yields a summary
/// (with `error` set) so the caller can write it before reporting.
pub fn run(scene: Scene, opts: &RunOptions) -> Result<(Summary, Outcome)> {
    let started = Instant::now();
    let mut sim = Simulation::new(scene)?;
    if let Some((dir, steps)) = &opts.dump_ppe {
        sim.dump = Some(PpeDump::new(dir.clone(), steps.clone()).with_context(|| format!("cannot create {}", dir.display()))?);
    }
    let mut products = ProfileProducts::new(&sim);
    let end = sim.scene.time.end;
    let interval = sim.scene.output.interval;
    let (mut front, mut energy, mut bulk);
    let mut writer = match &opts.restart {
        Some(from) => {
            let grid = products.current().x.clone();
            // Every check happens before any file is touched.
            let r = read_restart(from, &sim, &opts.scene_text, &grid)?;
            if r.state.time >= end - 1e-9 * interval {
                bail!("{} already reaches t = {} s, the scene's end; raise time.end to continue", from.display(), r.state.time);
            }
            sim.restore(&r.state)?;
            products.frame(&sim);
            products.restore(&r.max_flow_depth, &r.max_speed, &r.max_pressure, r.initial_toe_x);
            front = r.front;
            energy = r.energy;
            bulk = r.energy_bulk;
            for w in &r.warnings {
                let msg = format!("restart: the scene's {w} since {} was written", from.display());
                crate::errln!("warning: {msg}");
                sim.warnings.push(msg);
            }
            let mut history =
                vec![format!("restarted at t = {} s (frame {}) from {} by: {}", r.state.time, r.frames - 1, from.display(), opts.command)];
            history.extend(r.warnings.iter().map(|w| format!("  restart warning: {w}")));
            // The frames so far go into a fresh classic (live) copy under a temporary name,
            // renamed over the target: a torn last frame is left behind, a finished
            // NetCDF-4 file becomes appendable again without risk to it, and a kill at any
            // moment leaves either the old file or the new one.
            let target = opts.out.clone().unwrap_or_else(|| from.clone());
            let tmp = crate::output::files::temp_beside(&target, "restart");
            let copied = rewrite(from, &tmp, Format::Classic, r.frames, &[])
                .and_then(|_| std::fs::rename(&tmp, &target).with_context(|| format!("cannot move {} into place", target.display())));
            if let Err(e) = copied {
                let _ = std::fs::remove_file(&tmp);
                return Err(e.context(format!("cannot restart from {}", from.display())));
            }
            let w = FrameWriter::append(&target, &sim, history)?;
            if w.frames() != r.frames {
                bail!("{} changed while it was read", from.display());
            }
            Some(w)
        }
        None => {
            products.frame(&sim);
            front = vec![[0.0, sim.front()]];
            energy = vec![[0.0, sim.kinetic_energy()]];
            bulk = vec![[0.0, sim.kinetic_energy_bulk()]];
            match &opts.out {
                Some(path) => {
                    let petsc_options = crate::petsc::all_options();
                    let meta = OutputMeta { scene_text: &opts.scene_text, command: &opts.command, petsc_options: &petsc_options };
                    let mut w = FrameWriter::create(path, &sim, &products, &meta)
                        .with_context(|| format!("cannot create NetCDF output {}", path.display()))?;
                    w.write_frame(&sim, &products, &FrameDiagnostics::default()).context("writing NetCDF frame")?;
                    Some(w)
                }
                None => None,
            }
        }
    };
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
    let (mut it_max, mut unk_sum, mut res_max) = (0u32, 0u64, 0.0f64);
    let mut reused_sum = 0u64;
    let (mut visc_sum, mut visc_max) = (0u64, 0u32);
    let (mut dt_min, mut dt_max) = (f64::INFINITY, 0.0f64);
    // Since the previous frame: steps, PPE and viscous iterations, worst residual, wall time.
    let (mut f_steps, mut f_its, mut f_visc, mut f_res, mut f_wall, mut f_vres) = (0u64, 0u64, 0u64, 0.0f64, 0.0f64, 0.0f64);
    let mut next_out = interval;
    while next_out <= sim.time + 1e-9 * interval {
        next_out += interval;
    }
    let steps_before = sim.step;
    let mut outcome = Outcome::Completed;
    // A step counts as reaching an output time within a small fraction of dt.
    while sim.time < end - 1e-9 * interval {
        if INTERRUPTED.load(Ordering::SeqCst) {
            outcome = Outcome::Interrupted;
            break;
        }
        if opts.max_steps.is_some_and(|n| sim.step - steps_before >= n) {
            break;
        }
        let target = next_out.min(end);
        let t_step = Instant::now();
        let rep = match sim.advance(target) {
            Ok(r) => r,
            Err(e) => {
                outcome = Outcome::Failed(e);
                break;
            }
        };
        f_wall += t_step.elapsed().as_secs_f64();
        f_steps += 1;
        f_its += rep.ppe_iterations as u64;
        f_visc += rep.viscous_iterations as u64;
        f_res = f_res.max(rep.ppe_residual);
        f_vres = f_vres.max(rep.viscous_residual);
        it_max = it_max.max(rep.ppe_iterations);
        unk_sum += rep.ppe_unknowns as u64;
        reused_sum += rep.reused_preconditioner as u64;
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
            bulk.push([sim.time, sim.kinetic_energy_bulk()]);
            if let Some(w) = writer.as_mut() {
                let n = f_steps.max(1) as f64;
                let diag = FrameDiagnostics {
                    steps: f_steps,
                    ppe_iterations_mean: f_its as f64 / n,
                    ppe_residual_max: f_res,
                    viscous_iterations_mean: f_visc as f64 / n,
                    viscous_residual_max: f_vres,
                    step_wall_time_s: f_wall / n,
                    dt_s: rep.dt,
                };
                let tw = Instant::now();
                w.write_frame(&sim, &products, &diag).context("writing NetCDF frame")?;
                sim.timings.output += tw.elapsed().as_secs_f64();
            }
            (f_steps, f_its, f_visc, f_res, f_wall, f_vres) = (0, 0, 0, 0.0, 0.0, 0.0);
            while next_out <= sim.time + 1e-6 * rep.dt {
                next_out += interval;
            }
            if sim.scene.time.stop_at_rest && stop_time(&bulk).is_some() {
                break;
            }
        }
        bar.set_position(((sim.time / end) * 1000.0) as u64);
        bar.set_message(format!(
            "t = {:.4}/{:.3} s  step {}  dt {:.2e} ({})  PPE its {}",
            sim.time,
            end,
            sim.step,
            rep.dt,
            rep.limit.as_str(),
            rep.ppe_iterations
        ));
    }
    bar.finish_and_clear();
    if let Some(w) = writer {
        let tw = Instant::now();
        w.close().context("closing NetCDF output")?;
        sim.timings.output += tw.elapsed().as_secs_f64();
    }
    let steps = (sim.step - steps_before).max(1);
    let along = products.finish();
    let error = match &outcome {
        Outcome::Completed => None,
        Outcome::Failed(e) => Some(e.to_string()),
        Outcome::Interrupted => Some(format!(
            "interrupted (SIGINT/SIGTERM) at t = {} s after step {}; the output holds every frame up to then",
            sim.time, sim.step
        )),
    };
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
        stopped_at_s: stop_time(&bulk),
        kinetic_energy: energy,
        along_x: along,
        ppe: PpeSummary {
            iterations_mean: sim.ppe_iterations_total as f64 / steps as f64,
            iterations_max: it_max,
            converged_all: !matches!(outcome, Outcome::Failed(_)),
            unknowns_mean: unk_sum as f64 / steps as f64,
            residual_max: res_max,
            reused_preconditioner_steps: reused_sum,
        },
        peak_memory_mb: peak_memory_mb(),
        ppe_saved: sim.dump.as_ref().map(|d| d.written.iter().map(|p| p.display().to_string()).collect()).unwrap_or_default(),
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
        error,
    };
    Ok((summary, outcome))
}

/// The process's peak resident memory (VmHWM), MB; None off Linux.
fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// `runout run SCENE --quiet --force --summary SUMMARY ARGS... -- PETSC...` as a child of
/// this binary. The sweep, the solver comparison and the benchmark run scenes this way:
/// PETSc holds one options database per process, and a run's peak memory is its own.
pub fn child_run(scene: &std::path::Path, summary: &std::path::Path, args: &[String], petsc: &[String]) -> Result<std::process::Command> {
    let mut c = std::process::Command::new(std::env::current_exe()?);
    c.arg("run").arg(scene).args(["--quiet", "--force", "--summary"]).arg(summary).args(args).arg("--").args(petsc);
    Ok(c)
}

/// The summary a child run wrote (None when it wrote none, or one that does not parse).
pub fn read_summary(path: &std::path::Path) -> Option<serde_json::Value> {
    std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok())
}
