//! `runout solvers SCENE`: the scene's first steps once per PETSc option set, each in its
//! own process (PETSc holds one options database per process), and a table of what the
//! pressure solve did: KSP and PC types, iterations, solve time per step, the largest
//! true relative residual, and PETSc's converged reason when a solve failed.

use crate::scene::Scene;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;
use std::process::Command;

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
    /// PPE solve seconds per step (setup and solve: BoomerAMG sets up in every solve).
    pub solve_s_per_step: f64,
    pub assemble_s_per_step: f64,
    pub residual_max: f64,
    /// None when every solve converged; else the error (with PETSc's reason).
    pub error: Option<String>,
}

pub fn compare(scene_path: &Path, scene: &Scene, steps: u64, tries: &[String]) -> Result<Vec<SolverRow>> {
    let mut sets: Vec<String> = if tries.is_empty() { DEFAULTS.iter().map(|s| s.to_string()).collect() } else { tries.to_vec() };
    if tries.is_empty() {
        // The unknowns are about the fluid particles.
        let fluid: f64 = scene.fluid_blocks.iter().map(|r| (r.max[0] - r.min[0]) * (r.max[1] - r.min[1])).sum::<f64>() / scene.resolution.dx.powi(2);
        if fluid < DIRECT_MAX as f64 {
            sets.push(DIRECT.to_string());
        }
    }
    let exe = std::env::current_exe()?;
    let dir = std::env::temp_dir().join(format!("runout-solvers-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut rows = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        let summary = dir.join(format!("set{k}.json"));
        let out = Command::new(&exe)
            .arg("run")
            .arg(scene_path)
            .args(["--quiet", "--force", "--max-steps", &steps.to_string(), "--summary"])
            .arg(&summary)
            .arg("--")
            .args(set.split_whitespace())
            .output()
            .context("cannot start a solver run")?;
        let s: Option<serde_json::Value> = std::fs::read_to_string(&summary).ok().and_then(|t| serde_json::from_str(&t).ok());
        let Some(s) = s else {
            let err = String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("failed").to_string();
            rows.push(SolverRow { options: set.clone(), ksp_type: String::new(), pc_type: String::new(), steps: 0, iterations_mean: f64::NAN, iterations_max: 0, solve_s_per_step: f64::NAN, assemble_s_per_step: f64::NAN, residual_max: f64::NAN, error: Some(err) });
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
            solve_s_per_step: per("ppe_solve"),
            assemble_s_per_step: per("ppe_assemble"),
            residual_max: s["ppe"]["residual_max"].as_f64().unwrap_or(f64::NAN),
            error: s["error"].as_str().map(|e| e.split_whitespace().collect::<Vec<_>>().join(" ")),
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(rows)
}

pub fn table(rows: &[SolverRow]) -> String {
    let mut out = format!("{:<58} {:>6} {:<16} {:>6} {:>5} {:>11} {:>10}  {}\n", "options", "ksp", "pc", "its", "max", "solve ms", "residual", "result");
    for r in rows {
        out.push_str(&format!(
            "{:<58} {:>6} {:<16} {:>6.1} {:>5} {:>11.3} {:>10.1e}  {}\n",
            r.options,
            r.ksp_type,
            r.pc_type,
            r.iterations_mean,
            r.iterations_max,
            1e3 * r.solve_s_per_step,
            r.residual_max,
            r.error.as_deref().unwrap_or(&format!("converged, {} steps", r.steps))
        ));
    }
    out
}
