//! The run summary (JSON) that scripts and tests read.

use super::products::AlongProfile;
use crate::simulation::Timings;
use serde::Serialize;

/// A flow counts as stopped once its kinetic energy is below this share of its peak.
pub const STOP_KE_RATIO: f64 = 1e-3;

/// The stop time of a kinetic-energy history (see `Summary::stopped_at_s`).
pub fn stop_time(energy: &[[f64; 2]]) -> Option<f64> {
    let (peak_at, peak) = energy.iter().enumerate().fold((0, 0.0f64), |best, (k, e)| if e[1] > best.1 { (k, e[1]) } else { best });
    if peak <= 0.0 {
        return None;
    }
    energy[peak_at..].iter().find(|e| e[1] < STOP_KE_RATIO * peak).map(|e| e[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stop_time_is_after_the_peak() {
        let e = [[0.0, 0.0], [1.0, 5.0], [2.0, 10.0], [3.0, 0.5], [4.0, 0.009], [5.0, 0.001]];
        assert_eq!(stop_time(&e), Some(4.0));
        assert_eq!(stop_time(&e[..4]), None);
        assert_eq!(stop_time(&[[0.0, 0.0], [1.0, 0.0]]), None);
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ParticleCounts {
    pub fluid: usize,
    pub wall: usize,
    /// Fluid particles that left the domain the walls span (frozen where they left).
    pub lost: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct PpeSummary {
    pub iterations_mean: f64,
    pub iterations_max: u32,
    pub converged_all: bool,
    pub unknowns_mean: f64,
    pub residual_max: f64,
    /// Steps whose solve kept an earlier step's preconditioner
    /// (`solver.rebuild_preconditioner_every` > 1).
    pub reused_preconditioner_steps: u64,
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
    /// Under mpirun with more than one rank: the ranks and what the decomposition did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mpi: Option<MpiSummary>,
    pub scene: String,
    pub particles: ParticleCounts,
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub dt_min_s: f64,
    pub dt_max_s: f64,
    /// [t_s, x_front_m] for every output frame.
    pub front: Vec<[f64; 2]>,
    /// Front position (largest fluid x) at the end, m.
    pub runout_m: f64,
    /// How far the front moved over the run, m.
    pub travel_m: f64,
    /// Toe of the deposit at the end: the largest x where it is at least 2 dx thick, m.
    pub deposit_toe_m: f64,
    /// How far the toe moved from the initial mass's: the run-out distance (the sweep's
    /// measure; stray particles ahead of the flow do not move it), m.
    pub toe_travel_m: f64,
    /// [t_s, kinetic energy in J per metre of depth] for every output frame.
    pub kinetic_energy: Vec<[f64; 2]>,
    /// First frame after the peak of the bulk kinetic energy (all but the fastest 1 % of
    /// the particles) where it fell below `STOP_KE_RATIO` of that peak: when the flow
    /// stopped (None: still moving).
    pub stopped_at_s: Option<f64>,
    /// Deposit and envelopes on a grid along x (see `products`).
    pub along_x: AlongProfile,
    /// DEM runs: the released volume against the volume on the maps and the outflow.
    pub volume: Option<crate::output::maps::VolumeBalance>,
    pub ppe: PpeSummary,
    /// Present when the viscous step is implicit.
    pub viscous: Option<ViscousSummary>,
    /// The material's rheology model.
    pub rheology: &'static str,
    pub timings: Timings,
    /// Peak resident memory of the process (VmHWM), MB.
    pub peak_memory_mb: Option<f64>,
    /// PPE systems saved by `--dump-ppe`.
    pub ppe_saved: Vec<String>,
    pub forces: Vec<&'static str>,
    pub petsc_options: PetscOptions,
    pub warnings: Vec<String>,
    /// Set when the run stopped early; the message says why.
    pub error: Option<String>,
}

/// How a run under mpirun was shared out.
#[derive(Debug, Clone, Serialize)]
pub struct MpiSummary {
    pub ranks: usize,
    /// rayon threads in each rank's particle loops.
    pub threads_per_rank: usize,
    /// The slab axis (0: x, 1: y).
    pub axis: usize,
    /// Seconds each rank spent in runout's collectives: migration, ghost refreshes,
    /// reductions, gathers, waiting for slower ranks included (PETSc's own messages,
    /// inside the solves, are not).
    pub wait_s: Vec<f64>,
    /// Ghost fluid particles on each rank at the last step.
    pub ghosts: Vec<usize>,
    /// Times the slabs were moved to even out the owned counts.
    pub rebalances: u32,
    /// Steps that gathered the ghosts afresh (the others refreshed the ones they had).
    pub gatherings: u32,
    /// Owned particles that changed rank, over every rank.
    pub migrated: u64,
    /// Largest owned count over the mean, at the last step.
    pub imbalance: f64,
    /// Megabytes each rank sent to the others in migrations, ghost gathering and ghost
    /// refreshes.
    pub exchanged_mb: Vec<f64>,
    /// Times every rank's particles were gathered on rank 0: once an output frame
    /// (the products and maps are reduced over the ranks every step instead).
    pub frames_gathered: u32,
    /// Megabytes each rank sent to rank 0 for the output frames.
    pub gathered_mb: Vec<f64>,
    /// runout's collectives each rank called (reductions, exchanges, gathers).
    pub collectives: u64,
    /// Each rank's peak resident memory (VmHWM), MB.
    pub peak_memory_mb: Vec<f64>,
}

impl MpiSummary {
    /// Collective: every rank's figures.
    pub fn gathered(d: &crate::sph::decomposition::DecompositionStats, threads: usize, peak_memory_mb: f64) -> MpiSummary {
        use crate::petsc::mpi;
        MpiSummary {
            ranks: d.ranks,
            threads_per_rank: threads,
            axis: d.axis,
            wait_s: mpi::allgather(mpi::wait_seconds()),
            ghosts: mpi::allgather(d.ghosts as f64).into_iter().map(|g| g as usize).collect(),
            rebalances: d.rebalances,
            gatherings: d.gatherings,
            migrated: mpi::sum_count(d.migrated),
            imbalance: d.imbalance,
            exchanged_mb: mpi::allgather(mpi::traffic().0 as f64 * 1e-6),
            frames_gathered: d.frames_gathered,
            gathered_mb: mpi::allgather(mpi::traffic().1 as f64 * 1e-6),
            collectives: mpi::traffic().2,
            peak_memory_mb: mpi::allgather(peak_memory_mb),
        }
    }
}
