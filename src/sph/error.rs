//! What can stop a step: setup errors, PETSc errors, solves that did not converge and
//! non-finite states.

use crate::petsc::{PetscError, SolveStats};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Petsc(#[from] PetscError),
    /// A pressure or viscous solve that did not converge (see `SimError::check_solve`).
    #[error("{solve} solve did not converge at step {step}, t = {time:.6} s: {reason} (reason {code}) after {iterations} iterations, residual norm {residual:.3e}")]
    Diverged { solve: &'static str, step: u64, time: f64, reason: String, code: i32, iterations: u32, residual: f64 },
    #[error("the run blew up at step {step}, t = {time:.6} s: non-finite velocity of fluid particle {particle}")]
    NonFinite { step: u64, time: f64, particle: usize },
}

impl SimError {
    /// The one place a solve that did not converge becomes an error.
    pub fn check_solve(solve: &'static str, stats: &SolveStats, step: u64, time: f64) -> Result<(), SimError> {
        if stats.converged() {
            return Ok(());
        }
        Err(SimError::Diverged {
            solve,
            step,
            time,
            reason: stats.reason_text.clone(),
            code: stats.reason,
            iterations: stats.iterations,
            residual: stats.residual_norm,
        })
    }
}
