//! `runout solvers SCENE`: the scene's first steps once per PETSc option set, each in its
//! own process (PETSc holds one options database per process), and a table of what the
//! pressure solve did: KSP and PC types, iterations, setup and solve time per step, the
//! largest true relative residual, and PETSc's converged reason when a solve failed.
//!
//! `runout solvers --load FILE...`: the same table from PPE systems saved by
//! `runout run --dump-ppe`, all in this process: option set k is given to PETSc under
//! the prefix `try{k}_`, so each set configures its own KSP.
//!
//! Every set stops on its rtol alone (`solver.compression = 0`): the compression target
//! measures the true residual, which only CG-type solvers can stop on, so with it the
//! sets would not be compared on equal terms.

use crate::run::{child_run, read_summary};
use crate::scene::Scene;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

/// The default comparison; the direct solve only below `DIRECT_MAX` unknowns.
const DEFAULTS: [&str; 5] = [
    "-ksp_type cg -pc_type hypre -pc_hypre_type boomeramg",
    "-ksp_type cg -pc_type gamg",
    "-ksp_type gmres -pc_type ilu",
    "-ksp_type gmres -pc_type jacobi",
    "-ksp_type bcgs -pc_type hypre -pc_hypre_type boomeramg",
];
/// A direct solve: one Richardson step preconditioned by an exact LU factorisation
/// (preonly would refuse runout's warm-started initial guess).
const DIRECT: &str = "-ksp_type richardson -pc_type lu -pc_factor_mat_solver_type mumps";
const DIRECT_MAX: usize = 50_000;

#[derive(Debug, Clone, Serialize)]
pub struct SolverRow {
    pub options: String,
    pub ksp_type: String,
    pub pc_type: String,
    pub steps: u64,
    pub iterations_mean: f64,
    pub iterations_max: u64,
    /// Seconds per step copying the matrix into PETSc and building the preconditioner.
    pub setup_s_per_step: f64,
    /// Seconds per step in the Krylov iterations.
    pub solve_s_per_step: f64,
    pub assemble_s_per_step: f64,
    pub residual_max: f64,
    /// None when every solve converged; else the error (with PETSc's reason).
    pub error: Option<String>,
}

/// The sets given, or the defaults with the direct solve where `unknowns` allows it.
fn option_sets(tries: &[String], unknowns: f64) -> Vec<String> {
    if !tries.is_empty() {
        return tries.to_vec();
    }
    let mut sets: Vec<String> = DEFAULTS.iter().map(|s| s.to_string()).collect();
    if unknowns < DIRECT_MAX as f64 {
        sets.push(DIRECT.to_string());
    }
    sets
}

pub fn compare(scene_path: &Path, scene: &Scene, steps: u64, tries: &[String]) -> Result<Vec<SolverRow>> {
    // The unknowns are about the fluid particles.
    let fluid: f64 =
        scene.fluid_blocks.iter().map(|r| (r.max[0] - r.min[0]) * (r.max[1] - r.min[1])).sum::<f64>() / scene.resolution.dx.powi(2);
    let sets = option_sets(tries, fluid);
    let dir = std::env::temp_dir().join(format!("runout-solvers-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut rows = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        let summary = dir.join(format!("set{k}.json"));
        let petsc: Vec<String> = set.split_whitespace().map(String::from).collect();
        let args = ["--max-steps".into(), steps.to_string(), "--set".into(), "solver.compression=0".into()];
        let out = child_run(scene_path, &summary, &args, &petsc)?.output().context("cannot start a solver run")?;
        let Some(s) = read_summary(&summary) else {
            let err = String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("failed").to_string();
            rows.push(SolverRow::failed(set, err));
            continue;
        };
        let n = s["steps"].as_u64().unwrap_or(0);
        let per = |key: &str| s["timings"][key].as_f64().unwrap_or(f64::NAN) / n.max(1) as f64;
        rows.push(SolverRow {
            options: set.clone(),
            ksp_type: s["petsc_options"]["ksp_type"].as_str().unwrap_or("").to_string(),
            pc_type: s["petsc_options"]["pc_type"].as_str().unwrap_or("").to_string(),
            steps: n,
            iterations_mean: s["ppe"]["iterations_mean"].as_f64().unwrap_or(f64::NAN),
            iterations_max: s["ppe"]["iterations_max"].as_u64().unwrap_or(0),
            setup_s_per_step: per("ppe_setup"),
            solve_s_per_step: per("ppe_solve"),
            assemble_s_per_step: per("ppe_assemble"),
            residual_max: s["ppe"]["residual_max"].as_f64().unwrap_or(f64::NAN),
            error: s["error"].as_str().map(|e| e.split_whitespace().collect::<Vec<_>>().join(" ")),
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(rows)
}

impl SolverRow {
    fn failed(options: &str, error: String) -> SolverRow {
        SolverRow {
            options: options.to_string(),
            ksp_type: String::new(),
            pc_type: String::new(),
            steps: 0,
            iterations_mean: f64::NAN,
            iterations_max: 0,
            setup_s_per_step: f64::NAN,
            solve_s_per_step: f64::NAN,
            assemble_s_per_step: f64::NAN,
            residual_max: f64::NAN,
            error: Some(error),
        }
    }
}

/// `-ksp_type cg -ksp_rtol -1` with prefix "try0_": `-try0_ksp_type cg -try0_ksp_rtol -1`.
fn prefixed(set: &str, prefix: &str) -> String {
    set.split_whitespace()
        .map(|w| match w.strip_prefix('-') {
            Some(name) if w.parse::<f64>().is_err() => format!("-{prefix}{name}"),
            _ => w.to_string(),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Solves each saved system with each option set in this process (PETSc initialised).
pub fn compare_saved(files: &[std::path::PathBuf], tries: &[String]) -> Result<Vec<SolverRow>> {
    use crate::sph::pressure::ppe_file::SavedPpe;
    use crate::sph::pressure::shao_lo::ppe::PressureSolver;
    let mut systems = files.iter().map(|f| SavedPpe::load(f).map_err(anyhow::Error::msg)).collect::<Result<Vec<_>>>()?;
    let largest = systems.iter().map(|s| s.info.unknowns).max().unwrap_or(0);
    let sets = option_sets(tries, largest as f64);
    // Each set in its natural norm, stopping on rtol (see the module's note).
    let defaults = crate::scene::Solver { compression: 0.0, ..Default::default() }.ppe_ksp_defaults();
    let mut rows = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        let prefix = format!("try{k}_");
        crate::petsc::insert_options(&prefixed(set, &prefix))?;
        let mut solver = match PressureSolver::with_prefix(&prefix, &defaults, 1) {
            Ok(s) => s,
            Err(e) => {
                rows.push(SolverRow::failed(set, e.to_string()));
                continue;
            }
        };
        let (mut its, mut setup, mut solve, mut res_max, mut its_max, mut error) = (0u64, 0.0, 0.0, 0.0f64, 0u64, None);
        for (sys, file) in systems.iter_mut().zip(files) {
            match solver.solve_mat(&mut sys.matrix, sys.rhs.clone(), &sys.guess, sys.info.singular, None) {
                Ok(sol) => {
                    its += sol.stats.iterations as u64;
                    its_max = its_max.max(sol.stats.iterations as u64);
                    setup += sol.setup_s;
                    solve += sol.solve_s;
                    res_max = res_max.max(sol.residual);
                    if !sol.stats.converged() && error.is_none() {
                        error = Some(format!(
                            "{} did not converge: {} after {} iterations",
                            file.display(),
                            sol.stats.reason_text,
                            sol.stats.iterations
                        ));
                    }
                }
                Err(e) => {
                    error = Some(e.to_string());
                    break;
                }
            }
        }
        let unused: Vec<String> = crate::petsc::unused_options().into_iter().filter(|o| o.starts_with(&format!("-{prefix}"))).collect();
        if error.is_none() && !unused.is_empty() {
            error = Some(format!("PETSc did not use {}", unused.iter().map(|o| o.replacen(&prefix, "", 1)).collect::<Vec<_>>().join(" ")));
        }
        let n = systems.len().max(1) as f64;
        let row = SolverRow {
            options: set.clone(),
            ksp_type: solver.ksp_type(),
            pc_type: solver.pc_type(),
            steps: systems.len() as u64,
            iterations_mean: its as f64 / n,
            iterations_max: its_max,
            setup_s_per_step: setup / n,
            solve_s_per_step: solve / n,
            assemble_s_per_step: f64::NAN,
            residual_max: res_max,
            error,
        };
        rows.push(row);
    }
    Ok(rows)
}

pub fn table(rows: &[SolverRow]) -> String {
    let mut out = format!(
        "{:<58} {:>6} {:<16} {:>6} {:>5} {:>9} {:>9} {:>10}  {}\n",
        "options", "ksp", "pc", "its", "max", "setup ms", "solve ms", "residual", "result"
    );
    for r in rows {
        out.push_str(&format!(
            "{:<58} {:>6} {:<16} {:>6.1} {:>5} {:>9.3} {:>9.3} {:>10.1e}  {}\n",
            r.options,
            r.ksp_type,
            r.pc_type,
            r.iterations_mean,
            r.iterations_max,
            1e3 * r.setup_s_per_step,
            1e3 * r.solve_s_per_step,
            r.residual_max,
            r.error.as_deref().unwrap_or(&format!("converged, {} steps", r.steps))
        ));
    }
    out
}

/// `runout solvers`'s command line.
#[derive(Debug, clap::Args)]
pub struct SolversArgs {
    /// Scene file (TOML); or give --load.
    #[arg(required_unless_present = "load")]
    pub scene: Option<std::path::PathBuf>,
    /// Solve PPE systems saved by `runout run --dump-ppe DIR` (DIR/ppe_step*.petsc)
    /// instead of running a scene; repeatable.
    #[arg(long, value_name = "FILE", conflicts_with = "scene")]
    pub load: Vec<std::path::PathBuf>,
    /// Steps per option set.
    #[arg(long, default_value_t = 20)]
    pub steps: u64,
    /// An option set, e.g. --try "-ksp_type gmres -pc_type ilu"; repeatable. Default:
    /// CG + BoomerAMG, CG + GAMG, GMRES + ILU, GMRES + Jacobi, BiCGStab + BoomerAMG and,
    /// below 50,000 unknowns, a direct MUMPS solve.
    #[arg(long = "try", value_name = "OPTIONS", allow_hyphen_values = true)]
    pub tries: Vec<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `runout solvers`: runs the command; the exit code says whether it succeeded.
pub fn command(args: SolversArgs) -> anyhow::Result<std::process::ExitCode> {
    use std::process::ExitCode;
    let SolversArgs { scene, load, steps, tries, json } = args;
    let rows = match scene {
        Some(_) if crate::petsc::mpi::launch_size() > 1 => anyhow::bail!(
            "`runout solvers SCENE` starts its own runs: run it without mpirun (under mpirun, `runout solvers --load FILES` compares saved systems, shared out over the ranks)"
        ),
        Some(scene) => {
            let s = Scene::from_file(&scene)?;
            compare(&scene, &s, steps, &tries)?
        }
        None => {
            crate::petsc::initialize(&[])?;
            let rows = compare_saved(&load, &tries);
            crate::petsc::finalize()?;
            rows?
        }
    };
    // Under mpirun every rank has the rows; rank 0 prints them.
    if crate::petsc::mpi::launch_rank() != 0 {
        return Ok(ExitCode::SUCCESS);
    }
    if json {
        crate::outln!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        crate::out!("{}", table(&rows));
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::prefixed;

    #[test]
    fn options_get_the_prefix_and_values_stay() {
        assert_eq!(
            prefixed("-ksp_type cg -ksp_rtol 1e-6 -pc_hypre_boomeramg_strong_threshold 0.5", "try1_"),
            "-try1_ksp_type cg -try1_ksp_rtol 1e-6 -try1_pc_hypre_boomeramg_strong_threshold 0.5"
        );
        assert_eq!(prefixed("-ksp_divtol -1 -ksp_monitor", "t_"), "-t_ksp_divtol -1 -t_ksp_monitor");
    }
}
