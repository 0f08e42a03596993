use anyhow::Result;
use clap::{Parser, Subcommand};
use runout::scene::Scene;
use std::path::PathBuf;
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
    /// Sensitivity sweep: run the scene and one-at-a-time variants, and print each
    /// variant's run-out change against the base (like the seed paper's Table 3).
    Sweep {
        /// Scene file (TOML).
        scene: PathBuf,
        /// NAMES=xF,xF: scale the named parameters (viscosity, cohesion, friction,
        /// yield_stress, density) together by each factor; repeat for more variations.
        #[arg(long = "vary", value_name = "NAMES=xF,...", required = true)]
        vary: Vec<String>,
        /// Runs at a time (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Particle spacing (m) for every run instead of the scene's: a coarse sweep.
        #[arg(long)]
        dx: Option<f64>,
        /// PETSc options for every run, after `--`.
        #[arg(last = true, value_name = "PETSC_OPTIONS")]
        petsc: Vec<String>,
    },
    /// Compare pressure solvers: run the scene's first steps with each PETSc option set
    /// and tabulate iterations, solve time, residual and converged reason.
    Solvers {
        /// Scene file (TOML); or give --load.
        #[arg(required_unless_present = "load")]
        scene: Option<PathBuf>,
        /// Solve PPE systems saved by `runout run --dump-ppe DIR` (DIR/ppe_step*.petsc)
        /// instead of running a scene; repeatable.
        #[arg(long, value_name = "FILE", conflicts_with = "scene")]
        load: Vec<PathBuf>,
        /// Steps per option set.
        #[arg(long, default_value_t = 20)]
        steps: u64,
        /// An option set, e.g. --try "-ksp_type gmres -pc_type ilu"; repeatable. Default:
        /// CG + BoomerAMG, CG + GAMG, GMRES + ILU, GMRES + Jacobi, BiCGStab + BoomerAMG and,
        /// below 50,000 unknowns, a direct MUMPS solve.
        #[arg(long = "try", value_name = "OPTIONS", allow_hyphen_values = true)]
        tries: Vec<String>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Benchmark the step from 10^4 to 10^6 fluid particles: a Newtonian and a Bingham
    /// column at each size, with particles, PPE iterations, seconds per step by stage,
    /// particle-steps per second and peak memory, and the scale targets.
    Bench {
        /// Fluid particle counts.
        #[arg(long, value_delimiter = ',', default_value = "10000,100000,1000000")]
        sizes: Vec<usize>,
        /// Steps per run.
        #[arg(long, default_value_t = 5)]
        steps: u64,
        /// Scenes: newtonian, bingham.
        #[arg(long, value_delimiter = ',', default_value = "newtonian,bingham")]
        scenes: Vec<String>,
        /// Also run with the preconditioner kept for this many steps
        /// (solver.rebuild_preconditioner_every), to see whether the reuse pays.
        #[arg(long, value_name = "N")]
        reuse: Option<u32>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// PETSc options for every run, after `--`.
        #[arg(last = true, value_name = "PETSC_OPTIONS")]
        petsc: Vec<String>,
    },
    /// Accuracy against cost: run the scene at every combination of the settings, measure
    /// the error against the reference its [reference] names, and write study.csv and
    /// study.png (error against wall time, the Pareto front marked).
    Study {
        /// Scene file (TOML) with a [reference].
        scene: PathBuf,
        /// Particle spacings (m).
        #[arg(long, value_delimiter = ',')]
        dx: Vec<f64>,
        /// PPE relative tolerances (solver.rtol).
        #[arg(long, value_delimiter = ',')]
        rtol: Vec<f64>,
        /// Smoothing lengths h/dx.
        #[arg(long = "h-factor", value_delimiter = ',')]
        h_factor: Vec<f64>,
        /// Folder for study.csv and study.png (default: study_<scene name>, made a safe
        /// file name).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
        /// Overwrite study.csv and study.png when the folder holds them.
        #[arg(long)]
        force: bool,
        /// PETSc options for every run, after `--`.
        #[arg(last = true, value_name = "PETSC_OPTIONS")]
        petsc: Vec<String>,
    },
    /// Explain a scene: particle counts, active effects, the time step and what limits
    /// it, and a cost estimate from a few timed steps.
    Check(runout::check::CheckArgs),
    /// Draw PNG pictures of a run from its NetCDF output: snapshots of the flow over the
    /// terrain coloured by speed, and the final deposit against the pre- and
    /// post-failure profiles.
    Plot {
        /// NetCDF output of `runout run --out`.
        output: PathBuf,
        /// Folder for snapshots.png and deposit.png (default: beside OUT.nc, named after it).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
        /// Snapshot panels, evenly spaced frames from the first to the last.
        #[arg(long, default_value_t = 6)]
        panels: usize,
        /// Overwrite snapshots.png and deposit.png when the folder holds them.
        #[arg(long)]
        force: bool,
    },
    /// Run a scene (the built-in small dam break when SCENE is omitted).
    Run(runout::run::RunArgs),
}

fn main() -> ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            runout::errln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, each said once: a cause whose text a context
/// already quotes is not repeated, nor is the "(os error N)" code after the OS's words.
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        let s = match s.find(" (os error ") {
            Some(k) if s.ends_with(')') => s[..k].to_string(),
            _ => s,
        };
        if text.contains(s.as_str()) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&s);
    }
    text
}

fn real_main() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Sweep { scene, vary, jobs, dx, petsc } => {
            Scene::from_file(&scene)?;
            runout::petsc::check_options(&petsc, "the command line after --").map_err(anyhow::Error::msg)?;
            let variations = vary.iter().map(|v| runout::sweep::Variation::parse(v)).collect::<Result<Vec<_>>>()?;
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
            let rows = runout::sweep::run(&scene, &variations, jobs, dx, &petsc)?;
            runout::out!("{}", runout::sweep::table(&rows));
            if rows.iter().any(|r| r.error.is_some()) {
                return Ok(ExitCode::FAILURE);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Solvers { scene, load, steps, tries, json } => {
            let rows = match scene {
                Some(scene) => {
                    let s = Scene::from_file(&scene)?;
                    runout::solvers::compare(&scene, &s, steps, &tries)?
                }
                None => {
                    runout::petsc::initialize(&[])?;
                    let rows = runout::solvers::compare_saved(&load, &tries);
                    runout::petsc::finalize()?;
                    rows?
                }
            };
            if json {
                runout::outln!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                runout::out!("{}", runout::solvers::table(&rows));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { sizes, steps, scenes, reuse, json, petsc } => {
            runout::petsc::check_options(&petsc, "the command line after --").map_err(anyhow::Error::msg)?;
            use runout::bench::BenchScene;
            let scenes = scenes
                .iter()
                .map(|s| match s.as_str() {
                    "newtonian" => Ok(BenchScene::Newtonian),
                    "bingham" => Ok(BenchScene::Bingham),
                    other => anyhow::bail!("unknown bench scene {other:?}: newtonian or bingham"),
                })
                .collect::<Result<Vec<_>>>()?;
            let mut every = vec![1];
            every.extend(reuse.filter(|&n| n > 1));
            let rows = runout::bench::run(&sizes, &scenes, steps, &every, &petsc, !json)?;
            if json {
                runout::outln!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                runout::outln!(
                    "seconds per step by stage; pc: preconditioner rebuilt every N steps; B/part: peak memory over fluid + wall particles"
                );
                runout::out!("{}", runout::bench::table(&rows));
                for line in runout::bench::targets(&rows) {
                    runout::outln!("{line}");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Study { scene, dx, rtol, h_factor, dir, force, petsc } => {
            // The folder is claimed before any run: a name from the scene is made safe.
            let base = Scene::from_file(&scene)?;
            runout::study::require_reference(&scene, &base)?;
            let dir = dir.unwrap_or_else(|| PathBuf::from(format!("study_{}", runout::output::files::safe_file_name(&base.name))));
            let claim = runout::output::files::OutputDir::claim(&dir, "study folder", &runout::study::FILES, &[], force)?;
            runout::petsc::initialize(&petsc)?;
            let study = runout::study::run(&scene, &dx, &rtol, &h_factor, true);
            runout::petsc::finalize()?;
            let study = study?;
            runout::out!("{}", runout::study::table(&study));
            for path in runout::study::write(&study, &claim.path)? {
                runout::outln!("wrote {}", path.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Plot { output, dir, panels, force } => {
            match std::fs::metadata(&output) {
                Ok(m) if m.is_file() => {}
                Ok(_) => {
                    anyhow::bail!("cannot open {}: not a regular file; give the NetCDF output of `runout run --out`", output.display())
                }
                Err(e) => anyhow::bail!("cannot open {}: {}", output.display(), runout::output::files::io_text(&e)),
            }
            let dir = dir.unwrap_or_else(|| output.with_extension(""));
            let claim = runout::output::files::OutputDir::claim(&dir, "plot folder", &runout::output::plot::FILES, &[], force)?;
            for path in runout::output::plot::plot(&output, &claim.path, panels)? {
                runout::outln!("wrote {}", path.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Check(args) => {
            runout::check::check(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) => runout::run::command(args),
    }
}
