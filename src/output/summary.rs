//! The run summary (JSON) that scripts and tests read.

use crate::simulation::Timings;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct ParticleCounts {
    pub fluid: usize,
    pub wall: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct PpeSummary {
    pub iterations_mean: f64,
    pub iterations_max: u32,
    pub converged_all: bool,
    pub unknowns_mean: f64,
    pub residual_max: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ViscousSummary {
    /// Iterations of the implicit viscous solve per step (both components together).
    pub iterations_mean: f64,
    pub iterations_max: u32,
    pub ksp_type: String,
    pub pc_type: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct PetscOptions {
    pub ksp_type: String,
    pub pc_type: String,
    /// Options given on the command line or in PETSC_OPTIONS that nothing used.
    pub unused: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scene: String,
    pub particles: ParticleCounts,
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub dt_min_s: f64,
    pub dt_max_s: f64,
    /// [t_s, x_front_m] for every output frame.
    pub front: Vec<[f64; 2]>,
    pub runout_m: f64,
    pub ppe: PpeSummary,
    /// Present when the viscous step is implicit.
    pub viscous: Option<ViscousSummary>,
    /// The material's rheology model.
    pub rheology: &'static str,
    pub timings: Timings,
    pub forces: Vec<&'static str>,
    pub petsc_options: PetscOptions,
    pub warnings: Vec<String>,
    /// Set when the run stopped early; the message says why.
    pub error: Option<String>,
}
