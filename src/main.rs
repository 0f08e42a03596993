use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// runout: incompressible SPH (ISPH) debris-flow simulator on PETSc + hypre BoomerAMG.
///
/// PETSc options pass through after `--` (e.g. `runout run cases/dam_break.toml --
/// -ksp_type gmres -pc_type gamg -ksp_monitor`) or in the PETSC_OPTIONS environment
/// variable; they override the scene's [solver] defaults.
#[derive(Parser)]
#[command(name = "runout", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Probabilistic run-out: an ensemble of runs with scene keys drawn from
    /// distributions (Latin hypercube, random, factorial, one at a time), combined into
    /// exceedance-probability maps; resumable, and runnable as a SLURM job array.
    Ensemble(runout::ensemble::EnsembleArgs),
    /// Sensitivity sweep: run the scene and one-at-a-time variants, and print each
    /// variant's run-out change against the base (like the seed paper's Table 3).
    Sweep(runout::sweep::SweepArgs),
    /// Compare pressure solvers: run the scene's first steps with each PETSc option set
    /// and tabulate iterations, solve time, residual and converged reason.
    Solvers(runout::solvers::SolversArgs),
    /// Benchmark the step from 10^4 to 10^6 fluid particles: a Newtonian and a Bingham
    /// column at each size, with particles, PPE iterations, seconds per step by stage,
    /// particle-steps per second and peak memory, and the scale targets.
    Bench(runout::bench::BenchArgs),
    /// Accuracy against cost: run the scene at every combination of the settings, measure
    /// the error against the reference its [reference] names, and write study.csv and
    /// study.png (error against wall time, the Pareto front marked).
    Study(runout::study::StudyArgs),
    /// Explain a scene: particle counts, active effects, the time step and what limits
    /// it, and a cost estimate from a few timed steps.
    Check(runout::check::CheckArgs),
    /// Draw PNG pictures of a run from its NetCDF output: snapshots of the flow over the
    /// terrain coloured by speed, and the final deposit against the pre- and
    /// post-failure profiles.
    Plot(runout::plot::PlotArgs),
    /// Write the maps of a run over a DEM (max flow depth, speed, pressure, arrival time,
    /// deposit, terrain) as GeoTIFFs with the DEM's grid and CRS, from its NetCDF output.
    Export(runout::export::ExportArgs),
    /// Sample a DEM along a polyline (a thalweg) into the terrain CSV a 2D scene reads,
    /// with the [georeference] that maps the 2D run back onto the map.
    Profile(runout::profile::ProfileArgs),
    /// Run a scene (the built-in small dam break when SCENE is omitted).
    Run(runout::run::RunArgs),
}

fn main() -> ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            // Under mpirun every rank reads the same scene and meets the same error: it is
            // said once, by rank 0.
            if runout::petsc::mpi::launch_rank() == 0 {
                runout::errln!("error: {}", error_text(&e));
            }
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, each said once: a cause whose text a context
/// already quotes is not repeated, nor is the "(os error N)" code after the OS's words.
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let full = cause.to_string();
        let s = runout::output::files::without_os_code(&full);
        if text.contains(s) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(s);
    }
    text
}

fn real_main() -> Result<ExitCode> {
    let cli = Cli::parse();
    // Commands that share no work out over ranks would each do the whole of it, racing
    // for the same output files: refused under mpirun, in one line.
    let one_process = match &cli.command {
        Command::Plot(_) => Some("plot"),
        Command::Export(_) => Some("export"),
        Command::Profile(_) => Some("profile"),
        Command::Sweep(_) => Some("sweep"),
        Command::Study(_) => Some("study"),
        Command::Bench(_) => Some("bench"),
        _ => None,
    };
    if let Some(name) = one_process.filter(|_| runout::petsc::mpi::launch_size() > 1) {
        anyhow::bail!(
            "`runout {name}` runs on one process: run it without mpirun{}",
            if matches!(name, "sweep" | "study" | "bench") {
                " (it starts its own runs; `bench --ranks` runs them under mpirun)"
            } else {
                ""
            }
        );
    }
    match cli.command {
        Command::Ensemble(args) => runout::ensemble::command(args),
        Command::Sweep(args) => runout::sweep::command(args),
        Command::Solvers(args) => runout::solvers::command(args),
        Command::Bench(args) => runout::bench::command(args),
        Command::Study(args) => runout::study::command(args),
        Command::Plot(args) => runout::plot::command(args),
        Command::Export(args) => runout::export::command(args),
        Command::Profile(args) => runout::profile::command(args),
        Command::Check(args) => {
            runout::check::check(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) => runout::run::command(args),
    }
}
