//! The pressure Poisson equation of the Shao & Lo (2003) projection and its solve.
//!
//!   div(grad P / rho) = s    (s from `ppe_source`: density-invariant, divergence-free or mixed)
//!
//! discretised with the Cummins & Rudman / Shao & Lo Laplacian
//!   L(P)_i = sum_j m 8/(rho_i + rho_j)^2 (P_i - P_j) r_ij.grad_i W_ij / (r_ij^2 + (0.1h)^2).
//! We solve -L(P) = -s, whose matrix is symmetric positive (semi)definite for equal
//! masses, so CG + BoomerAMG applies. Surface particles take the free-surface condition
//! of `free_surface`: a Robin row (P = 0 at the true surface, a diagonal term only) or
//! P = 0 on the particle, eliminated rather than overwritten, which keeps the matrix
//! symmetric. Walls are not unknowns: a wall neighbour w of particle i
//! mirrors the hydrostatic pressure, P_w = P_i + rho_i g.(x_w - x_i) (a Neumann
//! condition dP/dn = rho g.n), so its term moves to the right-hand side. A domain with no
//! surface particle is pure Neumann and singular: it gets the constant null space.

use crate::petsc::mpi;
use crate::petsc::{Ksp, KspDefaults, Mat, SolveStats, Vector as PetscVector};
use crate::sph::core::csr::Csr;
use crate::sph::core::density::DensityField;
use crate::sph::core::gradient::Moment;
use crate::sph::core::halo::{Ghosts, Halo};
use crate::sph::core::kept_preconditioner::{KeptPreconditioner, AMG_SETUP_IN_ITERATIONS};
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use crate::sph::pressure::shao_lo::free_surface::SurfaceRow;
use rayon::prelude::*;
use std::time::Instant;

use crate::params::{
    p, Param,
    Range::{AtLeast, NonNegative, Positive},
};

/// The scene keys this module reads, declared once (`schema` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("solver.ksp_type", "string", "\"cg\"", None, "", "PETSc KSP of the pressure solve (overridden by -ksp_type)"),
    p("solver.pc_type", "string", "\"hypre\"", None, "", "PETSc PC (overridden by -pc_type)"),
    p("solver.hypre_type", "string", "\"boomeramg\"", None, "", "hypre sub-type when pc_type = \"hypre\" (overridden by -pc_hypre_type)"),
    p("solver.rtol", "number", "1e-8", Some(Positive), "1", "relative tolerance (overridden by -ksp_rtol)"),
    p("solver.atol", "number", "1e-50", Some(NonNegative), "1", "absolute tolerance (overridden by -ksp_atol)"),
    p("solver.max_it", "integer", "1000", Some(AtLeast(1)), "1", "iteration limit (overridden by -ksp_max_it)"),
    p("solver.compression", "number", "1e-6", Some(NonNegative), "1", "stop the pressure solve once its true residual r leaves an rms density change dt^2 |r|_rms below this per step (0: rtol and atol alone; -ksp_atol overrides; CG-type solvers only)"),
    p("solver.rebuild_preconditioner_every", "integer", "10", Some(AtLeast(1)), "steps", "keep the PPE's preconditioner for at most N steps, and rebuild it sooner once the extra iterations it has cost add up to its setup time (1: build it every step; with N > 1 the PPE keeps a decoupled row for every P = 0 particle, so its size holds from step to step). 10 against 1: the 20,000-particle dam break's first 0.2 s 7.0 -> 5.7 s, Laigle's first 300 steps 13.8 -> 13.4 s"),
];

/// Which fluid particles the PPE has rows for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PpeRows {
    /// P = 0 particles are eliminated: the smallest system.
    Unknowns,
    /// Every fluid particle has a row (P = 0 ones decoupled, P = 0 exactly): the size
    /// holds from step to step, so a kept preconditioner can serve the next steps.
    EveryFluidParticle,
}

/// One step's assembled PPE in CSR form, ready for PETSc.
#[derive(Debug, Clone, Default)]
pub struct PpeSystem {
    /// Fluid particle of each unknown.
    pub particle_of: Vec<u32>,
    /// Unknown of each fluid particle, or -1 where P = 0 is imposed on it and eliminated.
    pub unknown_of: Vec<i32>,
    pub row_ptr: Vec<i32>,
    pub cols: Vec<i32>,
    pub vals: Vec<f64>,
    pub rhs: Vec<f64>,
    /// No free-surface row at all: constants are in the null space.
    pub singular: bool,
    /// Unknowns whose P = 0 is imposed on a kept, decoupled row (`PpeRows::EveryFluidParticle`).
    pub zero: Vec<bool>,
}

impl PpeSystem {
    pub fn n(&self) -> usize {
        self.particle_of.len()
    }

    /// The PPE of this rank's share (`Halo::serial` on one process): rows for the owned
    /// fluid particles, columns numbered over every rank (the ghosts' numbers and P = 0
    /// flags taken from their owners).
    // The step's state is passed piecewise: the stages share no context struct.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble<const D: usize>(
        p: &Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        density: &DensityField,
        surface: &[SurfaceRow<D>],
        source: &[f64],
        rho0: f64,
        gravity: &Vector<D>,
        rows: PpeRows,
        halo: &Halo,
    ) -> PpeSystem {
        let nf = p.n_fluid;
        let mut dirichlet: Vec<bool> = surface.iter().map(|r| *r == SurfaceRow::Dirichlet).collect();
        halo.refresh_flags(&mut dirichlet);
        let mut unknown_of = vec![-1i32; nf];
        let mut particle_of = Vec::with_capacity(nf);
        for i in 0..halo.n_owned {
            if !dirichlet[i] || rows == PpeRows::EveryFluidParticle {
                unknown_of[i] = particle_of.len() as i32;
                particle_of.push(i as u32);
            }
        }
        // The unknowns' numbers over every rank: this rank's follow the lower ranks'.
        let first = mpi::exclusive_prefix_sum(particle_of.len());
        let mut numbers: Vec<f64> = unknown_of.iter().map(|&u| if u < 0 { -1.0 } else { (first + u as usize) as f64 }).collect();
        halo.refresh(&mut numbers, Ghosts::Fluid);
        let column: Vec<i32> = numbers.iter().map(|&c| c as i32).collect();
        // Known (P = 0) neighbours leave the other rows either way.
        let is_column = |j: usize| j < nf && !dirichlet[j];
        let eta2 = (0.1 * k.h).powi(2);
        let rho_of = |j: usize| if j < nf { density.normalised[j] } else { rho0 };
        // c_ij = -m 8/(rho_i+rho_j)^2 r.gradW/(r^2+eta^2) >= 0
        let coeff = |i: usize, pair: &crate::sph::core::particles::Pair<D>| -> f64 {
            let r2 = pair.r.norm_squared();
            let rs = rho_of(i) + rho_of(pair.j);
            -p.mass * 8.0 / (rs * rs) * pair.r.dot(&pair.grad()) / (r2 + eta2)
        };
        let counts: Vec<i32> =
            particle_of
                .par_iter()
                .map(|&i| {
                    if dirichlet[i as usize] {
                        1
                    } else {
                        1 + nl.of(i as usize).iter().filter(|&&j| is_column(j as usize)).count() as i32
                    }
                })
                .collect();
        let mut csr = Csr::with_counts(&counts);
        let rhs: Vec<f64> = csr
            .rows_mut()
            .into_par_iter()
            .zip(particle_of.par_iter())
            .map(|((rc, rv), &i)| {
                let i = i as usize;
                let row = column[i];
                if dirichlet[i] {
                    // A kept P = 0 row: decoupled, scaled like the rows around it.
                    let diag: f64 = p.pairs(nl, k, i).filter(|q| q.j < nf).map(|q| coeff(i, &q)).sum();
                    rc[0] = row;
                    rv[0] = if diag > 0.0 { diag } else { 1.0 };
                    return 0.0;
                }
                let mut diag = 0.0;
                let robin = match surface[i] {
                    SurfaceRow::Robin { delta, normal } => Some((delta, normal)),
                    _ => None,
                };
                // A surface row imposes the surface condition only: its density
                // deficiency is geometry, not compression.
                let mut b = if robin.is_some() { 0.0 } else { -source[i] };
                // sum_j c_ij (x_i - x_j).n and sum_j c_ij |x_i - x_j| for the Robin term
                let (mut cn, mut cr) = (0.0, 0.0);
                let mut pos = 0;
                let mut diag_pos = usize::MAX;
                for pair in p.pairs(nl, k, i) {
                    let j = pair.j;
                    let c = coeff(i, &pair);
                    if let Some((_, n)) = robin {
                        cn += c * pair.r.dot(&n);
                        cr += c * pair.dist;
                    }
                    if j >= nf {
                        // wall: mirrored hydrostatic pressure, known part to the rhs
                        // g.(x_w - x_i) = -g.r_iw
                        let gdx = -gravity.dot(&pair.r);
                        b += c * density.normalised[i] * gdx;
                        continue;
                    }
                    diag += c;
                    if is_column(j) {
                        let col = column[j];
                        if diag_pos == usize::MAX && col > row {
                            diag_pos = pos;
                            pos += 1;
                        }
                        rc[pos] = col;
                        rv[pos] = -c;
                        pos += 1;
                    }
                }
                if diag_pos == usize::MAX {
                    diag_pos = pos;
                }
                if let Some((delta, _)) = robin {
                    // kappa > 0 keeps the row strictly dominant on odd geometries.
                    diag += cn.max(0.1 * cr) / delta;
                }
                rc[diag_pos] = row;
                rv[diag_pos] = diag;
                b
            })
            .collect();
        let any_rows = mpi::any(!particle_of.is_empty());
        let singular = any_rows && !mpi::any(surface[..halo.n_owned].iter().any(|r| *r != SurfaceRow::Interior));
        let zero = match rows {
            PpeRows::Unknowns => Vec::new(),
            PpeRows::EveryFluidParticle => particle_of.iter().map(|&i| dirichlet[i as usize]).collect(),
        };
        let Csr { row_ptr, cols, vals } = csr;
        PpeSystem { particle_of, unknown_of, row_ptr, cols, vals, rhs, singular, zero }
    }
}

/// One pressure solve's result and cost.
#[derive(Debug, Clone)]
pub struct PpeSolution {
    /// Pressure of every unknown.
    pub pressure: Vec<f64>,
    pub stats: SolveStats,
    /// True relative residual |b - A x| / |b|, independent of the KSP's norm type.
    pub residual: f64,
    /// Seconds copying the matrix into PETSc and building the preconditioner (AMG setup).
    pub setup_s: f64,
    /// Seconds in the Krylov iterations.
    pub solve_s: f64,
    /// The preconditioner of an earlier step served this solve.
    pub reused_preconditioner: bool,
}

/// BoomerAMG's strong-connection threshold for the PPE unless -pc_hypre_boomeramg_strong_threshold
/// is given. The SPH Laplacian couples ~50 neighbours with weights that fall smoothly
/// to zero at the kernel's edge; hypre's 0.25 counts the weak outer ring as strong,
/// and 0.5 halves the setup time and lowers the iterations (measured on saved
/// 10^5-particle dam-break systems: 6.3 -> 5.0 iterations, setup 320 -> 157 ms).
pub const PPE_AMG_STRONG_THRESHOLD: &str = "0.5";

/// BoomerAMG settings of the pressure solve, set unless the options give them: the
/// strong threshold above, and Jacobi sweeps down and up the V-cycle (the coarsest
/// level keeps Gaussian elimination). hypre's default hybrid symmetric Gauss-Seidel
/// costs 1.7x per cycle for the same iterations (a saved 19,879-unknown dam-break
/// system: 7 iterations either way, 93 -> 57 ms). Coarsening is HMIS with one level of
/// aggressive coarsening and ext+i interpolation truncated to 4 entries a row: a
/// cheaper hierarchy for more, cheaper cycles. At 19,881 fluid particles (the
/// SPlisHSPlasH dam break, first 0.2 s): setup 4.95 -> 3.08 s, 2.6 -> 4.0 iterations,
/// PPE 6.8 -> 5.1 s; on the Wenjia gully's viscous solve (first 150 steps) 6.81 ->
/// 4.46 s at 10.5 -> 19.3 iterations; Laigle's first 300 steps 21.7 -> 14.2 s.
/// Falgout coarsening with classical interpolation, hypre's default, builds the
/// fewest-iteration hierarchy at the highest setup cost; PMIS alone cost more.
pub const PPE_AMG_OPTIONS: &[(&str, &str)] = &[
    ("pc_hypre_boomeramg_strong_threshold", PPE_AMG_STRONG_THRESHOLD),
    ("pc_hypre_boomeramg_relax_type_down", "Jacobi"),
    ("pc_hypre_boomeramg_relax_type_up", "Jacobi"),
    ("pc_hypre_boomeramg_coarsen_type", "HMIS"),
    ("pc_hypre_boomeramg_agg_nl", "1"),
    ("pc_hypre_boomeramg_interp_type", "ext+i"),
    ("pc_hypre_boomeramg_P_max", "4"),
];

/// ||b - A x||^2 and ||b||^2.
fn residual_squares(mat: &Mat, x: &PetscVector, rhs: &[f64]) -> crate::petsc::Result<(f64, f64)> {
    let mut ax = PetscVector::new(rhs.len())?;
    mat.mult(x, &mut ax)?;
    let ax = ax.to_vec()?;
    let (rr, bb) = rhs.iter().zip(&ax).fold((0.0, 0.0), |(rr, bb), (b, a)| (rr + (b - a).powi(2), bb + b * b));
    // Under mpirun each rank holds its rows: the sums are over every rank's.
    let mut sums = [rr, bb];
    mpi::allreduce(&mut sums, mpi::Op::Sum);
    Ok((sums[0], sums[1]))
}

/// The residual relative to ||b|| (absolute when b = 0).
fn relative(rr: f64, bb: f64) -> f64 {
    if bb > 0.0 {
        (rr / bb).sqrt()
    } else {
        rr.sqrt()
    }
}

/// A singular system's pressures are defined up to a constant: the lowest is made zero.
fn pressure_level(mut pressure: Vec<f64>, singular: bool) -> Vec<f64> {
    if singular {
        let min = mpi::reduce(pressure.iter().cloned().fold(f64::INFINITY, f64::min), mpi::Op::Min);
        pressure.iter_mut().for_each(|v| *v -= min);
    }
    pressure
}

/// The BoomerAMG settings above as `KspDefaults::options`.
pub fn amg_options() -> Vec<(String, String)> {
    PPE_AMG_OPTIONS.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
}

/// The PETSc side of the pressure solve: one KSP for the whole run.
pub struct PressureSolver {
    ksp: Ksp,
    /// When the preconditioner is rebuilt.
    kept: KeptPreconditioner,
}

impl PressureSolver {
    pub fn new(defaults: &KspDefaults, rebuild_every: u32) -> crate::petsc::Result<PressureSolver> {
        PressureSolver::with_prefix("", defaults, rebuild_every)
    }

    /// A solver reading PETSc options with `prefix` (e.g. "try0_" for `-try0_ksp_type`).
    pub fn with_prefix(prefix: &str, defaults: &KspDefaults, rebuild_every: u32) -> crate::petsc::Result<PressureSolver> {
        Ok(PressureSolver { ksp: Ksp::new(prefix, defaults)?, kept: KeptPreconditioner::new(rebuild_every, AMG_SETUP_IN_ITERATIONS) })
    }

    pub fn ksp_type(&self) -> String {
        self.ksp.ksp_type().unwrap_or_default()
    }

    /// The next solve builds its preconditioner afresh (see `KeptPreconditioner::expire`).
    pub fn expire_preconditioner(&mut self) {
        self.kept.expire();
    }

    pub fn pc_type(&self) -> String {
        self.ksp.pc_type().unwrap_or_default()
    }

    /// The rows the systems need: a kept preconditioner needs a size that holds.
    pub fn rows(&self) -> PpeRows {
        if self.kept.keeps() {
            PpeRows::EveryFluidParticle
        } else {
            PpeRows::Unknowns
        }
    }

    /// The solver in use, as PETSc options: "-ksp_type cg -pc_type hypre ...".
    pub fn settings(&self) -> String {
        let pc = self.pc_type();
        let pc = match pc.split_once('/') {
            Some((p, h)) => format!("-pc_type {p} -pc_hypre_type {h}"),
            None => format!("-pc_type {pc}"),
        };
        match self.ksp.tolerances() {
            Ok((rtol, atol, _, max_it)) => {
                format!("-ksp_type {} {pc} -ksp_rtol {rtol:e} -ksp_atol {atol:e} -ksp_max_it {max_it}", self.ksp_type())
            }
            Err(_) => format!("-ksp_type {} {pc}", self.ksp_type()),
        }
    }

    /// Solves the system, warm-started from `guess` (one value per unknown). The CSR
    /// arrays are freed once PETSc holds its copy: the AMG setup is the step's memory
    /// peak, and a third copy of the matrix there costs ~600 bytes per particle.
    /// `atol`, when given, is the absolute tolerance on the true residual for this solve
    /// (see `Ksp::set_atol`).
    pub fn solve(&mut self, sys: &mut PpeSystem, guess: &[f64], atol: Option<f64>) -> crate::petsc::Result<PpeSolution> {
        let started = Instant::now();
        let mut mat = Mat::from_local_csr(sys.n(), &sys.row_ptr, &sys.cols, &sys.vals)?;
        sys.cols = Vec::new();
        sys.vals = Vec::new();
        let copy_s = started.elapsed().as_secs_f64();
        let mut sol = self.solve_mat(&mut mat, sys.rhs.clone(), guess, sys.singular, atol)?;
        sol.setup_s += copy_s;
        Ok(sol)
    }

    /// Solves with a PETSc matrix (assembled or loaded from a saved system). A singular
    /// system gets the constant null space, its right-hand side projected onto the
    /// range, and its pressure level fixed so that the lowest fluid pressure is zero.
    /// A solve that fails with a kept preconditioner is repeated with a fresh one.
    /// `atol`: as for `solve`.
    pub fn solve_mat(
        &mut self,
        mat: &mut Mat,
        mut rhs: Vec<f64>,
        guess: &[f64],
        singular: bool,
        atol: Option<f64>,
    ) -> crate::petsc::Result<PpeSolution> {
        let n = mat.size();
        if singular {
            mat.set_constant_null_space()?;
            let mean = mpi::reduce(rhs.iter().sum::<f64>(), mpi::Op::Sum) / n as f64;
            rhs.iter_mut().for_each(|b| *b -= mean);
        }
        let b = PetscVector::from_slice(&rhs)?;
        // A warm start already within the absolute tolerance needs no preconditioner
        // (at rest, most steps of a settled flow).
        if let Some(atol) = atol.filter(|_| self.ksp.stops_on_true_residual()) {
            let x = PetscVector::from_slice(guess)?;
            let (rr, bb) = residual_squares(mat, &x, &rhs)?;
            if rr.sqrt() <= atol {
                let stats =
                    SolveStats { iterations: 0, residual_norm: rr.sqrt(), reason: 3, reason_text: "CONVERGED_ATOL (warm start)".into() };
                let pressure = pressure_level(guess.to_vec(), singular);
                let residual = relative(rr, bb);
                return Ok(PpeSolution { pressure, stats, residual, setup_s: 0.0, solve_s: 0.0, reused_preconditioner: false });
            }
        }
        let mut reuse = self.kept.reuse_for(n);
        // Summed over both tries when a kept preconditioner fails and is rebuilt.
        let (mut setup_s, mut solve_s) = (0.0, 0.0);
        loop {
            let t0 = Instant::now();
            self.ksp.set_operator(mat)?;
            // After set_operator: a new size renews the KSP from its defaults.
            if let Some(atol) = atol {
                self.ksp.set_atol(atol)?;
            }
            self.ksp.set_reuse_preconditioner(reuse)?;
            self.ksp.set_up()?;
            let t1 = Instant::now();
            let mut x = PetscVector::from_slice(guess)?;
            let stats = self.ksp.solve(&b, &mut x)?;
            let t2 = Instant::now();
            setup_s += (t1 - t0).as_secs_f64();
            solve_s += (t2 - t1).as_secs_f64();
            if reuse && !stats.converged() {
                reuse = false;
                continue;
            }
            if reuse {
                self.kept.reused(stats.iterations);
            } else {
                self.kept.built(n, stats.iterations);
            }
            if !self.kept.keeps() {
                // Nothing carries to the next solve: free the matrix reference and the
                // AMG hierarchy now rather than at the next step's memory peak.
                self.ksp.renew()?;
            }
            let (rr, bb) = residual_squares(mat, &x, &rhs)?;
            let pressure = pressure_level(x.to_vec()?, singular);
            let residual = relative(rr, bb);
            return Ok(PpeSolution { pressure, stats, residual, setup_s, solve_s, reused_preconditioner: reuse });
        }
    }
}

/// Pressure-gradient acceleration -grad P / rho in the difference form with the
/// first-order kernel-gradient correction (Bonet & Lok 1999):
///   grad P_i = sum_j V_j (P_j - P_i) B_i grad_i W_ij,  B_i = [sum_j V_j (x_j - x_i) (x) grad_i W_ij]^-1.
/// It is exact for linear pressure fields on truncated supports (free surface, walls),
/// where the symmetric form pushes surface particles with a spurious force of order g.
/// Particles with a near-singular moment matrix (isolated splashes) use B = I
/// (see `gradient::Moment`).
pub fn pressure_acceleration_corrected<const D: usize>(
    p: &Particles<D>,
    nl: &NeighbourList,
    k: &CubicSpline<D>,
    rho0: f64,
) -> Vec<Vector<D>> {
    (0..p.n_fluid)
        .into_par_iter()
        .map(|i| {
            let mut moment = Moment::default();
            let mut s = Vector::<D>::zeros();
            for pair in p.pairs(nl, k, i) {
                let j = pair.j;
                let v = p.mass / p.density_or(j, rho0);
                let g = pair.grad();
                moment.add(v, &pair.r, &g);
                let dp = v * (p.pressure[j] - p.pressure[i]);
                s += g * dp;
            }
            -moment.solve(&s) / p.density[i]
        })
        .collect()
}

/// Pressure-gradient acceleration -grad P / rho of each fluid particle in the symmetric
/// form sum_j m (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij (walls at rho0).
pub fn pressure_acceleration<const D: usize>(p: &Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, rho0: f64) -> Vec<Vector<D>> {
    (0..p.n_fluid)
        .into_par_iter()
        .map(|i| {
            let pi = p.pressure[i] / (p.density[i] * p.density[i]);
            let mut a = Vector::<D>::zeros();
            for pair in p.pairs(nl, k, i) {
                let rho_j = p.density_or(pair.j, rho0);
                let f = pi + p.pressure[pair.j] / (rho_j * rho_j);
                a -= pair.grad() * (p.mass * f);
            }
            a
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::core::density::DensityField;
    use crate::sph::core::particles::WallSurface;
    use crate::sph::pressure::shao_lo::free_surface::{self, DeficiencyTable, SurfaceCondition};

    /// A jittered block of fluid on a wall floor: 15 x 15 in 2D, 9 x 5 x 9 in 3D (y
    /// periodic over its 5 rows in 3D, so every particle sees a full support in y).
    fn block<const D: usize>() -> (Particles<D>, NeighbourList, CubicSpline<D>, DensityField) {
        let dx = 0.01;
        let k = CubicSpline::<D>::new(2.0 * dx);
        let rho0 = 1000.0;
        let mut seed = 7u64;
        let mut jitter = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.2 * dx
        };
        let (nh, ny) = if D == 2 { (15, 1) } else { (9, 8) };
        let site = |i: i64, y: i64, z: f64| -> Vector<D> {
            let mut v = Vector::<D>::zeros();
            v[0] = (i as f64 + 0.5) * dx;
            if D == 3 {
                v[1] = (y as f64 + 0.5) * dx;
            }
            v[D - 1] = z;
            v
        };
        let mut x = Vec::new();
        for j in 0..nh {
            for y in 0..ny {
                for i in 0..nh {
                    let mut v = site(i, y, (j as f64 + 0.5) * dx);
                    for c in v.iter_mut() {
                        *c += jitter();
                    }
                    x.push(v);
                }
            }
        }
        let nf = x.len();
        for j in 0..4 {
            for y in 0..ny {
                for i in -4..nh + 4 {
                    x.push(site(i, y, -(j as f64 + 0.5) * dx));
                }
            }
        }
        let n = x.len();
        let mut periods = [None; D];
        if D == 3 {
            periods[1] = Some((0.0, ny as f64 * dx));
        }
        let mut up = Vector::<D>::zeros();
        up[D - 1] = 1.0;
        let p = Particles {
            v: vec![Vector::zeros(); n],
            pressure: vec![0.0; n],
            density: vec![rho0; n],
            x,
            n_fluid: nf,
            mass: rho0 / k.lattice_sum(dx),
            periods,
            spacing: dx,
            wall_surface: (0..n - nf).map(|_| WallSurface { point: Vector::zeros(), normal: up }).collect(),
        };
        let nl = NeighbourList::build_periodic(&p.x, k.support(), &p.periods);
        let d = DensityField::compute(&p, &nl, &k, rho0, 0.99);
        (p, nl, k, d)
    }

    /// Dense copy of the matrix, checking sorted columns on the way.
    fn dense(sys: &PpeSystem) -> Vec<f64> {
        let n = sys.n();
        let mut dense = vec![0.0; n * n];
        for r in 0..n {
            let (a, b) = (sys.row_ptr[r] as usize, sys.row_ptr[r + 1] as usize);
            for k in a..b {
                if k > a {
                    assert!(sys.cols[k] > sys.cols[k - 1], "columns sorted in row {r}");
                }
                dense[r * n + sys.cols[k] as usize] = sys.vals[k];
            }
        }
        dense
    }

    /// Symmetric, non-positive off-diagonals, positive diagonal; returns the row sums.
    fn check_symmetric(sys: &PpeSystem) -> (Vec<f64>, f64) {
        let n = sys.n();
        let dense = dense(sys);
        let scale = dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut sums = vec![0.0; n];
        for r in 0..n {
            for c in 0..n {
                assert!((dense[r * n + c] - dense[c * n + r]).abs() <= 1e-12 * scale, "asymmetry at ({r},{c})");
                sums[r] += dense[r * n + c];
                if c != r {
                    assert!(dense[r * n + c] <= 0.0);
                }
            }
            assert!(dense[r * n + r] > 0.0);
            assert!(sums[r] >= -1e-9 * scale, "row {r} sum {}", sums[r]);
        }
        (sums, scale)
    }

    fn rows<const D: usize>(
        p: &Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        d: &DensityField,
        condition: SurfaceCondition,
    ) -> Vec<SurfaceRow<D>> {
        let table = DeficiencyTable::new(k, 0.01);
        free_surface::classify(p, nl, k, &d.raw, 1000.0, 0.99, condition, free_surface::SurfaceDepth::Auto, &table)
    }

    #[test]
    fn dirichlet_matrix_is_symmetric_with_nonnegative_row_sums() {
        dirichlet_matrix::<2>();
        dirichlet_matrix::<3>();
    }

    fn gravity<const D: usize>() -> Vector<D> {
        let mut g = Vector::<D>::zeros();
        g[D - 1] = -9.81;
        g
    }

    fn dirichlet_matrix<const D: usize>() {
        let (p, nl, k, d) = block::<D>();
        let surface = rows(&p, &nl, &k, &d, SurfaceCondition::Dirichlet);
        let source: Vec<f64> = d.raw.iter().map(|r| (1000.0 - r) / 1000.0 / 1e-6).collect();
        let sys =
            PpeSystem::assemble(&p, &nl, &k, &d, &surface, &source, 1000.0, &gravity::<D>(), PpeRows::Unknowns, &Halo::serial(p.n_fluid));
        assert!(sys.n() > 50 && sys.n() < p.n_fluid, "some surface particles are eliminated");
        let (sums, scale) = check_symmetric(&sys);
        let mut surface_rows = 0;
        for (r, sum) in sums.iter().enumerate() {
            // Row sum = coupling to eliminated surface particles: > 0 next to them.
            let i = sys.particle_of[r] as usize;
            let touches_surface = nl.of(i).iter().any(|&j| (j as usize) < p.n_fluid && d.surface[j as usize]);
            if touches_surface {
                assert!(*sum > 1e-6 * scale);
                surface_rows += 1;
            } else {
                assert!(sum.abs() <= 1e-9 * scale, "interior row {r} sums to {sum}");
            }
        }
        assert!(surface_rows > 0);
    }

    #[test]
    fn kept_dirichlet_rows_are_decoupled_and_leave_the_rest_alone() {
        let (p, nl, k, d) = block::<2>();
        let surface = rows(&p, &nl, &k, &d, SurfaceCondition::Dirichlet);
        let source: Vec<f64> = d.raw.iter().map(|r| (1000.0 - r) / 1000.0 / 1e-6).collect();
        let compact =
            PpeSystem::assemble(&p, &nl, &k, &d, &surface, &source, 1000.0, &gravity::<2>(), PpeRows::Unknowns, &Halo::serial(p.n_fluid));
        let full = PpeSystem::assemble(
            &p,
            &nl,
            &k,
            &d,
            &surface,
            &source,
            1000.0,
            &gravity::<2>(),
            PpeRows::EveryFluidParticle,
            &Halo::serial(p.n_fluid),
        );
        assert_eq!(full.n(), p.n_fluid);
        assert!(compact.n() < full.n(), "the block has P = 0 particles");
        check_symmetric(&full);
        let (dc, df) = (dense(&compact), dense(&full));
        let (nc, nfull) = (compact.n(), full.n());
        for (i, row) in surface.iter().enumerate().take(p.n_fluid) {
            let r = full.unknown_of[i] as usize;
            if *row == SurfaceRow::Dirichlet {
                assert_eq!(full.rhs[r], 0.0);
                assert!((0..nfull).all(|c| (c == r) == (df[r * nfull + c] != 0.0)), "row {r} is its diagonal alone");
            } else {
                let rc = compact.unknown_of[i] as usize;
                assert_eq!(full.rhs[r], compact.rhs[rc]);
                for j in 0..p.n_fluid {
                    if let (c, Ok(cc)) = (full.unknown_of[j] as usize, usize::try_from(compact.unknown_of[j])) {
                        assert_eq!(df[r * nfull + c], dc[rc * nc + cc], "({i}, {j})");
                    }
                }
            }
        }
    }

    #[test]
    fn robin_rows_keep_symmetry_and_vanish_linearly_at_the_surface() {
        robin_rows::<2>();
        robin_rows::<3>();
    }

    fn robin_rows<const D: usize>() {
        let (p, nl, k, d) = block::<D>();
        let surface = rows(&p, &nl, &k, &d, SurfaceCondition::Robin);
        let robin = surface.iter().filter(|r| matches!(r, SurfaceRow::Robin { .. })).count();
        assert!(robin > 20, "the top rows are Robin rows ({robin})");
        let source = vec![0.0; p.n_fluid];
        let sys =
            PpeSystem::assemble(&p, &nl, &k, &d, &surface, &source, 1000.0, &gravity::<D>(), PpeRows::Unknowns, &Halo::serial(p.n_fluid));
        let (sums, scale) = check_symmetric(&sys);
        for (r, sum) in sums.iter().enumerate() {
            let i = sys.particle_of[r] as usize;
            let is_robin = matches!(surface[i], SurfaceRow::Robin { .. });
            let touches_dirichlet = nl.of(i).iter().any(|&j| (j as usize) < p.n_fluid && surface[j as usize] == SurfaceRow::Dirichlet);
            if is_robin {
                assert!(*sum > 1e-6 * scale, "Robin row {r} has kappa > 0");
            } else if !touches_dirichlet {
                assert!(sum.abs() <= 1e-9 * scale, "interior row {r} sums to {sum}");
            }
        }
        assert!(!sys.singular);
        // The top-row normals point up.
        for (i, row) in surface.iter().enumerate().take(p.n_fluid) {
            if let SurfaceRow::Robin { normal, .. } = *row {
                let top = if D == 2 { 0.14 } else { 0.08 };
                let (x, z) = (p.x[i][0], p.x[i][D - 1]);
                if z > top && x > 0.04 && x < 0.01 * (if D == 2 { 15.0 } else { 9.0 }) - 0.04 {
                    assert!(normal[D - 1] > 0.8, "normal {normal:?} at {}", p.x[i]);
                }
            }
        }
    }
}
