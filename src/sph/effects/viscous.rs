//! The viscous (rheology) effect: shear rate from the SPH velocity gradient, the
//! equivalent viscosity of the material's model, and the predictor's viscous step,
//! implicit or explicit, in the Morris et al. (1997) form
//!   m a_i = sum_j K_ij (u_i - u_j),  K_ij = m^2 (eta_i + eta_j) / (rho_i rho_j) r_ij.gradW_ij / (r^2 + (0.1h)^2),
//! with the Morris no-slip wall velocity (see `Particles::no_slip_factor`, eta_w = eta_i). K is symmetric and non-positive, so
//! backward Euler, (m/dt) u* - sum_j K_ij (u*_i - u*_j) = (m/dt) u~, is a symmetric
//! positive definite system per velocity component (they differ only in the walls'
//! diagonal share, since walls hold the tangential component only), solved by PETSc with the
//! options prefix `visc_` (-visc_ksp_type, -visc_pc_type, ...). eta' is lagged: it comes
//! from u^n and P^n, which keeps the system linear; with eta_max = 1e8 the explicit
//! limit 0.125 rho h^2 / eta' is about 1e-10 s, which is why implicit is the default.

use crate::petsc::{Ksp, KspDefaults, Mat, SolveStats, Vector as PetscVector};
use crate::rheology::{shear_rate, Rheology};
use crate::sph::core::csr::Csr;
use crate::sph::core::gradient::{add_outer, Moment};
use crate::sph::core::halo::Halo;
use crate::sph::core::kept_preconditioner::{KeptPreconditioner, AMG_SETUP_IN_ITERATIONS};
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::{Pair, Particles};
use crate::sph::core::space::{Matrix, Vector};
use rayon::prelude::*;

use crate::params::{
    p, Param,
    Range::{AtLeast, Positive},
};

/// The scene keys this module reads, declared once (`schema` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("viscous.scheme", "implicit | explicit", "-", None, "", "viscous step: implicit (backward Euler on PETSc, options prefix -visc_) or explicit; absent: explicit for Newtonian fluids, implicit for yield-stress models"),
    p("viscous.rtol", "number", "1e-8", Some(Positive), "1", "relative tolerance of the implicit viscous solve (overridden by -visc_ksp_rtol)"),
    p("viscous.splitting", "plain | pressure_increment", "\"plain\"", None, "", "how the implicit viscous step and the pressure projection share a step: plain (the paper's: the viscous solve sees gravity and the forces, the projection then adds the whole pressure force, unresisted by the material for that step) or pressure_increment (the viscous solve also carries the last step's -grad P / rho, and the projection adds only its change: a yield-stress material at rest stays at rest; the adaptive step is then held on a ladder that divides output.interval, below 0.04 sqrt(h / g), and a fixed time.dt should be no larger; measured in docs/VALIDATION.md); the default shown is the paper's form's: form = rest (the scene's default) sets pressure_increment for a yield-stress or frictional material"),
    p("viscous.rebuild_preconditioner_every", "integer", "1", Some(AtLeast(1)), "steps", "keep the velocity components' preconditioners for at most N steps, and rebuild them sooner once the extra iterations they have cost add up to their setup time (a solve that fails with a kept one is repeated with a fresh one); 10 against 1: the Wenjia gully's first 150 steps 4.55 -> 3.67 s, the Laigle case's first 300 steps 8.4 -> 11.4 s (20 -> 49 iterations, at most 198: one kept solve can cost ten setups)"),
];

/// How the implicit viscous step and the pressure projection share a step.
///
/// `Plain` is the paper's fractional step: the viscous solve sees u^n plus gravity and
/// the forces, and the projection then adds -dt grad P^{n+1} / rho, which the material's
/// viscosity does not resist within the step. In a plug held by its yield stress
/// against a pressure gradient (a standing column's sides, a deposit's slope) every
/// step's projection shears it by about dt |grad P| / rho, the shear rate that sets eta'
/// = tau_y / gammadot never falls to the plug's, and the material creeps.
///
/// `PressureIncrement` is the incremental projection (Goda 1979) written for the total
/// pressure: the viscous solve also carries the last step's -grad P^n / rho as a force,
/// which is taken off again before the projection adds -grad P^{n+1} / rho, so that
/// u^{n+1} = u_visc - dt (grad P^{n+1} - grad P^n) / rho. The PPE, its source and its
/// boundary conditions are unchanged; a plug in equilibrium sees no pressure kick.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscousSplitting {
    #[default]
    Plain,
    PressureIncrement,
}

/// The largest step, as a force number (dt <= force sqrt(h / g)), at which
/// `PressureIncrement` holds a yield-stress column at rest: measured on a 0.2 m Bingham
/// column with tau_y / rho g H = 0.61 at dx = 5 mm (2 ms = 0.0625 sqrt(h/g) holds it, 3 ms
/// lets it creep, 4 ms bounces), 2.5 mm (1.4 ms holds, 2 ms creeps) and 1 cm (2.8 ms lets
/// it sink 2 %, 2.2 ms 1.8 % in its first steps, 1.8 ms = 0.04 sqrt(h/g) 0.4 %; at
/// tau_y / rho g H = 0.25, 2.2 ms leaves it ringing at 1 mm/s), docs/VALIDATION.md. A step that changes
/// from step to step leaves a resting column ringing at mm/s: the adaptive step is held
/// (`timestep::held_step`).
pub const PRESSURE_INCREMENT_FORCE: f64 = 0.04;

/// Shear rate of every fluid particle from the kernel-gradient-corrected velocity
/// gradient (walls with the Morris no-slip velocity, or, when `free_slip`, the
/// particle's own: a free-slip wall shears nothing).
pub fn shear_rates<const D: usize>(p: &Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, rho0: f64, free_slip: bool) -> Vec<f64> {
    let nf = p.n_fluid;
    (0..nf)
        .into_par_iter()
        .map(|i| {
            let mut moment = Moment::default();
            // s_ab = sum V (u_j - u_i)_a gradW_b
            let mut s = Matrix::<D>::zeros();
            for pair in p.pairs(nl, k, i) {
                let j = pair.j;
                let v = p.mass / p.density_or(j, rho0);
                let g = pair.grad();
                moment.add(v, &pair.r, &g);
                let dv = if j < nf {
                    p.v[j] - p.v[i]
                } else if free_slip {
                    Vector::<D>::zeros()
                } else {
                    p.no_slip_factor(i, j).component_mul(&(p.v[j] - p.v[i]))
                };
                add_outer(&mut s, v, &dv, &g);
            }
            shear_rate(&moment.solve_rows(&s))
        })
        .collect()
}

/// eta' of every fluid particle from its shear rate and pressure.
pub fn equivalent_viscosity(model: &Rheology, shear: &[f64], pressure: &[f64]) -> Vec<f64> {
    shear.par_iter().zip(pressure.par_iter()).map(|(&g, &pr)| model.viscosity(g, pr)).collect()
}

/// K_ij / m for particle i and its neighbour `pair` (non-positive), with `eta(i)` the
/// viscosity of fluid particle i; a wall pair takes `eta_wall(i)` on both sides (the
/// material's viscosity at the bed's normal stress, or eta_i) and rho0.
#[inline]
fn coupling<const D: usize>(
    p: &Particles<D>,
    k: &CubicSpline<D>,
    eta: &impl Fn(usize) -> f64,
    eta_wall: &impl Fn(usize) -> f64,
    rho0: f64,
    i: usize,
    pair: &Pair<D>,
) -> f64 {
    let j = pair.j;
    let (eta_i, (eta_j, rho_j)) = if j < p.n_fluid { (eta(i), (eta(j), p.density[j])) } else { (eta_wall(i), (eta_wall(i), rho0)) };
    p.mass * (eta_i + eta_j) / (p.density[i] * rho_j) * pair.r.dot(&pair.grad()) / (pair.r.norm_squared() + (0.1 * k.h).powi(2))
}

/// Explicit viscous acceleration in the Morris et al. (1997) form with the no-slip wall
/// velocity (added to ax, az); `eta(i)` is fluid particle i's viscosity: eta' for a
/// rheology, a constant for a Newtonian fluid; `eta_wall(i)` the one its wall pairs take.
pub fn explicit_acceleration<const D: usize>(
    p: &Particles<D>,
    nl: &NeighbourList,
    k: &CubicSpline<D>,
    eta: impl Fn(usize) -> f64 + Sync,
    eta_wall: impl Fn(usize) -> f64 + Sync,
    rho0: f64,
    accel: &mut [Vector<D>],
) {
    let nf = p.n_fluid;
    accel.par_iter_mut().enumerate().for_each(|(i, a)| {
        let mut s = Vector::<D>::zeros();
        for pair in p.pairs(nl, k, i) {
            let j = pair.j;
            let c = coupling(p, k, &eta, &eta_wall, rho0, i, &pair);
            let dv = if j < nf { p.v[i] - p.v[j] } else { p.no_slip_factor(i, j).component_mul(&(p.v[i] - p.v[j])) };
            s += dv * c;
        }
        *a += s;
    });
}

/// Outcome of one implicit viscous step (all components).
#[derive(Debug, Clone)]
pub struct ViscousStats {
    pub iterations: u32,
    /// One solve per velocity component, in axis order.
    pub components: Vec<SolveStats>,
}

/// The implicit viscous solve: one KSP (prefix `visc_`) per velocity component for the
/// run, each keeping its own preconditioner for `rebuild_every` steps. (The components'
/// matrices differ only near walls, but there eta' ~ 1e8 makes the walls' share
/// dominate: one hierarchy for both took the Wenjia gully from 11 to 27 iterations.)
pub struct ImplicitViscosity {
    ksps: Vec<Ksp>,
    /// When the components' preconditioners are rebuilt (together).
    kept: KeptPreconditioner,
}

impl ImplicitViscosity {
    pub fn new(rtol: f64, rebuild_every: u32, dim: usize) -> crate::petsc::Result<ImplicitViscosity> {
        let defaults = KspDefaults {
            ksp_type: "cg".into(),
            pc_type: "hypre".into(),
            hypre_type: Some("boomeramg".into()),
            rtol,
            atol: 1e-50,
            // A warm start under eta' ~ 1e8 has a residual far above ||b|| = ||u/dt||
            // without diverging: only NaN or the iteration limit should stop the solve.
            dtol: Some(1e300),
            max_it: 1000,
            // The PPE's BoomerAMG settings serve here too (see `PPE_AMG_OPTIONS`); on the
            // Wenjia gully's first 60 steps they take the viscous solves from 3.9 s to 2.65 s.
            options: crate::sph::pressure::shao_lo::ppe::amg_options(),
            unpreconditioned_norm: false,
        };
        let ksps = (0..dim).map(|_| Ksp::new("visc_", &defaults)).collect::<crate::petsc::Result<Vec<_>>>()?;
        Ok(ImplicitViscosity { ksps, kept: KeptPreconditioner::new(rebuild_every, AMG_SETUP_IN_ITERATIONS) })
    }

    pub fn ksp_type(&self) -> String {
        self.ksps[0].ksp_type().unwrap_or_default()
    }

    /// The next solve builds its preconditioners afresh (see `KeptPreconditioner::expire`).
    pub fn expire_preconditioners(&mut self) {
        self.kept.expire();
    }

    pub fn pc_type(&self) -> String {
        self.ksps[0].pc_type().unwrap_or_default()
    }

    /// Replaces the fluid velocities by the backward-Euler solution of
    /// (m/dt) u* - sum_j K_ij (u*_i - u*_j) = (m/dt) u, warm-started from u. Under
    /// mpirun each rank solves for its owned particles (rows numbered over every rank);
    /// the ghosts keep their u until the caller refreshes them.
    #[allow(clippy::too_many_arguments)]
    pub fn solve<const D: usize>(
        &mut self,
        p: &mut Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        eta: &[f64],
        eta_wall: &[f64],
        rho0: f64,
        dt: f64,
        halo: &Halo,
    ) -> crate::petsc::Result<ViscousStats> {
        let nf = p.n_fluid;
        let owned = halo.n_owned;
        let counts: Vec<i32> =
            (0..owned).into_par_iter().map(|i| 1 + nl.of(i).iter().filter(|&&j| (j as usize) < nf).count() as i32).collect();
        let mut csr = Csr::with_counts(&counts);
        // sum over walls of beta |K_iw| / m times the wall velocity, per component
        let mut wall_rhs = vec![Vector::<D>::zeros(); owned];
        // and beta |K_iw| / m itself, the walls' share of each component's diagonal
        let mut wall_diag = vec![Vector::<D>::zeros(); owned];
        {
            let pr: &Particles<D> = p;
            csr.rows_mut().into_par_iter().zip(wall_rhs.par_iter_mut()).zip(wall_diag.par_iter_mut()).enumerate().for_each(
                |(i, (((rc, rv), wr), wd))| {
                    // Rows are divided by m: (1/dt) u_i + sum_j |K_ij|/m (u_i - u_j).
                    let mut diag = 1.0 / dt;
                    let mut pos = 0;
                    let mut diag_pos = usize::MAX;
                    let row = halo.row_of(i);
                    for pair in pr.pairs(nl, k, i) {
                        let j = pair.j;
                        let c = -coupling(pr, k, &|i: usize| eta[i], &|i: usize| eta_wall[i], rho0, i, &pair);
                        // A wall's extrapolated velocity u_w = U - (beta - 1)(u_i - U): the
                        // u_i part joins the diagonal, the wall's own U the right-hand side.
                        if j < nf {
                            diag += c;
                        } else {
                            let b = pr.no_slip_factor(i, j);
                            for a in 0..D {
                                wd[a] += c * b[a];
                                wr[a] += c * b[a] * pr.v[j][a];
                            }
                        }
                        if j < nf {
                            let col = halo.row_of(j);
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
                    rc[diag_pos] = row;
                    rv[diag_pos] = diag;
                },
            );
        }
        // The components differ only in the walls' diagonal share: one PETSc matrix
        // for the first, then its diagonal moved to each next one's (our CSR freed once
        // PETSc has its copy).
        let Csr { row_ptr, cols, mut vals } = csr;
        for i in 0..owned {
            let (a, b) = (row_ptr[i] as usize, row_ptr[i + 1] as usize);
            let at = a + cols[a..b].iter().position(|&c| c == halo.row_of(i)).unwrap();
            vals[at] += wall_diag[i][0];
        }
        let mut mat = Mat::from_local_csr(owned, &row_ptr, &cols, &vals)?;
        drop((row_ptr, cols, vals));
        let nf = owned;
        let mut components = Vec::with_capacity(D);
        let keep = self.kept.reuse_for(nf);
        let mut rebuilt = !keep;
        for comp in 0..D {
            if comp > 0 {
                let shift: Vec<f64> = wall_diag.iter().map(|d| d[comp] - d[comp - 1]).collect();
                mat.add_to_diagonal(&shift)?;
            }
            let ksp = &mut self.ksps[comp];
            ksp.set_operator(&mat)?;
            let u: Vec<f64> = p.v[..nf].iter().map(|v| v[comp]).collect();
            let rhs: Vec<f64> = u.iter().zip(&wall_rhs).map(|(x, wr)| x / dt + wr[comp]).collect();
            let b = PetscVector::from_slice(&rhs)?;
            let mut reuse = keep;
            let (stats, x) = loop {
                ksp.set_reuse_preconditioner(reuse)?;
                let mut x = PetscVector::from_slice(&u)?;
                let stats = ksp.solve(&b, &mut x)?;
                if reuse && !stats.converged() {
                    // A kept hierarchy that no longer serves: build it for this matrix.
                    reuse = false;
                    rebuilt = true;
                    continue;
                }
                break (stats, x);
            };
            let mut v = u;
            x.copy_to(&mut v)?;
            for (pv, vi) in p.v[..nf].iter_mut().zip(&v) {
                pv[comp] = *vi;
            }
            components.push(stats);
        }
        // The components age together: a rebuild of either (a kept one that failed)
        // restarts the count.
        let iterations = components.iter().map(|s| s.iterations).sum();
        if rebuilt {
            self.kept.built(nf, iterations);
        } else {
            self.kept.reused(iterations);
        }
        if !self.kept.keeps() {
            // Nothing carries to the next step: free the matrix and the AMG hierarchies
            // before the pressure solve's memory peak.
            for ksp in &mut self.ksps {
                ksp.renew()?;
            }
        }
        Ok(ViscousStats { iterations, components })
    }
}
