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

use crate::petsc::{Ksp, KspDefaults, Mat, SolveStats, Vector};
use crate::rheology::{shear_rate, Rheology};
use crate::sph::core::csr::Csr;
use crate::sph::core::gradient::Moment;
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use rayon::prelude::*;

/// Shear rate of every fluid particle from the kernel-gradient-corrected velocity
/// gradient (walls with the Morris no-slip velocity).
pub fn shear_rates(p: &Particles, nl: &NeighbourList, k: &CubicSpline, rho0: f64) -> Vec<f64> {
    let nf = p.n_fluid;
    (0..nf)
        .into_par_iter()
        .map(|i| {
            let mut moment = Moment::default();
            // s_ab = sum V (u_j - u_i)_a gradW_b
            let (mut su_x, mut su_z, mut sw_x, mut sw_z) = (0.0, 0.0, 0.0, 0.0);
            for &j in nl.of(i) {
                let j = j as usize;
                let v = p.mass / if j < nf { p.density[j] } else { rho0 };
                let (dx, dz) = p.sep(i, j);
                let (gx, gz) = k.grad(dx, dz, (dx * dx + dz * dz).sqrt());
                moment.add(v, dx, dz, gx, gz);
                let (du, dw) = if j < nf {
                    (p.u[j] - p.u[i], p.w[j] - p.w[i])
                } else {
                    let (bx, bz) = p.no_slip_factor(i, j);
                    (bx * (p.u[j] - p.u[i]), bz * (p.w[j] - p.w[i]))
                };
                su_x += v * du * gx;
                su_z += v * du * gz;
                sw_x += v * dw * gx;
                sw_z += v * dw * gz;
            }
            let (ux, uz) = moment.solve(su_x, su_z);
            let (wx, wz) = moment.solve(sw_x, sw_z);
            shear_rate(ux, uz, wx, wz)
        })
        .collect()
}

/// eta' of every fluid particle from its shear rate and pressure.
pub fn equivalent_viscosity(model: &Rheology, shear: &[f64], pressure: &[f64]) -> Vec<f64> {
    shear.par_iter().zip(pressure.par_iter()).map(|(&g, &pr)| model.viscosity(g, pr)).collect()
}

/// K_ij / m for the pair (i, j) (non-positive), with `eta(i)` the viscosity of fluid
/// particle i; walls take eta_i and rho0.
#[inline]
fn coupling(p: &Particles, k: &CubicSpline, eta: &impl Fn(usize) -> f64, rho0: f64, i: usize, j: usize) -> f64 {
    let nf = p.n_fluid;
    let (dx, dz) = p.sep(i, j);
    let r2 = dx * dx + dz * dz;
    let (gx, gz) = k.grad(dx, dz, r2.sqrt());
    let (eta_i, (eta_j, rho_j)) = (eta(i), if j < nf { (eta(j), p.density[j]) } else { (eta(i), rho0) });
    p.mass * (eta_i + eta_j) / (p.density[i] * rho_j) * (dx * gx + dz * gz) / (r2 + (0.1 * k.h).powi(2))
}

/// Explicit viscous acceleration in the Morris et al. (1997) form with the no-slip wall
/// velocity (added to ax, az); `eta(i)` is fluid particle i's viscosity: eta' for a
/// rheology, a constant for a Newtonian fluid.
pub fn explicit_acceleration(
    p: &Particles,
    nl: &NeighbourList,
    k: &CubicSpline,
    eta: impl Fn(usize) -> f64 + Sync,
    rho0: f64,
    ax: &mut [f64],
    az: &mut [f64],
) {
    let nf = p.n_fluid;
    ax.par_iter_mut().zip(az.par_iter_mut()).enumerate().for_each(|(i, (ax, az))| {
        let (mut sx, mut sz) = (0.0, 0.0);
        for &j in nl.of(i) {
            let j = j as usize;
            let c = coupling(p, k, &eta, rho0, i, j);
            let (du, dw) = if j < nf {
                (p.u[i] - p.u[j], p.w[i] - p.w[j])
            } else {
                let (bx, bz) = p.no_slip_factor(i, j);
                (bx * (p.u[i] - p.u[j]), bz * (p.w[i] - p.w[j]))
            };
            sx += c * du;
            sz += c * dw;
        }
        *ax += sx;
        *az += sz;
    });
}

/// Outcome of one implicit viscous step (both components).
#[derive(Debug, Clone)]
pub struct ViscousStats {
    pub iterations: u32,
    pub u: SolveStats,
    pub w: SolveStats,
}

/// The implicit viscous solve: one KSP (prefix `visc_`) for the run.
pub struct ImplicitViscosity {
    ksp: Ksp,
}

impl ImplicitViscosity {
    pub fn new(rtol: f64) -> crate::petsc::Result<ImplicitViscosity> {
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
            options: Vec::new(),
        };
        Ok(ImplicitViscosity { ksp: Ksp::new("visc_", &defaults)? })
    }

    pub fn ksp_type(&self) -> String {
        self.ksp.ksp_type().unwrap_or_default()
    }

    pub fn pc_type(&self) -> String {
        self.ksp.pc_type().unwrap_or_default()
    }

    /// Replaces (u, w) of the fluid by the backward-Euler solution of
    /// (m/dt) u* - sum_j K_ij (u*_i - u*_j) = (m/dt) u, warm-started from u.
    pub fn solve(
        &mut self,
        p: &mut Particles,
        nl: &NeighbourList,
        k: &CubicSpline,
        eta: &[f64],
        rho0: f64,
        dt: f64,
    ) -> crate::petsc::Result<ViscousStats> {
        let nf = p.n_fluid;
        let counts: Vec<i32> =
            (0..nf).into_par_iter().map(|i| 1 + nl.of(i).iter().filter(|&&j| (j as usize) < nf).count() as i32).collect();
        let mut csr = Csr::with_counts(&counts);
        // sum over walls of beta |K_iw| / m times the wall velocity, per component
        let mut wall_rhs = vec![(0.0f64, 0.0f64); nf];
        // and beta |K_iw| / m itself, the walls' share of each component's diagonal
        let mut wall_diag = vec![(0.0f64, 0.0f64); nf];
        {
            let pr: &Particles = p;
            csr.rows_mut().into_par_iter().zip(wall_rhs.par_iter_mut()).zip(wall_diag.par_iter_mut()).enumerate().for_each(
                |(i, (((rc, rv), wr), wd))| {
                    // Rows are divided by m: (1/dt) u_i + sum_j |K_ij|/m (u_i - u_j).
                    let mut diag = 1.0 / dt;
                    let mut pos = 0;
                    let mut diag_pos = usize::MAX;
                    for &j in nl.of(i) {
                        let j = j as usize;
                        let c = -coupling(pr, k, &|i: usize| eta[i], rho0, i, j);
                        // A wall's extrapolated velocity u_w = U - (beta - 1)(u_i - U): the
                        // u_i part joins the diagonal, the wall's own U the right-hand side.
                        if j < nf {
                            diag += c;
                        } else {
                            let (bx, bz) = pr.no_slip_factor(i, j);
                            wd.0 += c * bx;
                            wd.1 += c * bz;
                            wr.0 += c * bx * pr.u[j];
                            wr.1 += c * bz * pr.w[j];
                        }
                        if j < nf {
                            if diag_pos == usize::MAX && j > i {
                                diag_pos = pos;
                                pos += 1;
                            }
                            rc[pos] = j as i32;
                            rv[pos] = -c;
                            pos += 1;
                        }
                    }
                    if diag_pos == usize::MAX {
                        diag_pos = pos;
                    }
                    rc[diag_pos] = i as i32;
                    rv[diag_pos] = diag;
                },
            );
        }
        // The components differ only in the walls' diagonal share: one PETSc matrix
        // for u, then its diagonal moved to w's (our CSR freed once PETSc has its copy).
        let Csr { row_ptr, cols, mut vals } = csr;
        for i in 0..nf {
            let (a, b) = (row_ptr[i] as usize, row_ptr[i + 1] as usize);
            let at = a + cols[a..b].iter().position(|&c| c == i as i32).unwrap();
            vals[at] += wall_diag[i].0;
        }
        let mut mat = Mat::from_csr(nf, &row_ptr, &cols, &vals)?;
        drop((row_ptr, cols, vals));
        let mut out = Vec::with_capacity(2);
        for comp in 0..2 {
            if comp == 1 {
                let shift: Vec<f64> = wall_diag.iter().map(|d| d.1 - d.0).collect();
                mat.add_to_diagonal(&shift)?;
            }
            self.ksp.set_operator(&mat)?;
            let v = if comp == 0 { &mut p.u } else { &mut p.w };
            let rhs: Vec<f64> = v[..nf].iter().zip(&wall_rhs).map(|(x, wr)| x / dt + if comp == 0 { wr.0 } else { wr.1 }).collect();
            let b = Vector::from_slice(&rhs)?;
            let mut x = Vector::from_slice(&v[..nf])?;
            let stats = self.ksp.solve(&b, &mut x)?;
            x.copy_to(&mut v[..nf])?;
            out.push(stats);
        }
        // Free the matrix and the AMG hierarchy before the pressure solve's memory peak.
        self.ksp.renew()?;
        let w = out.pop().unwrap();
        let u = out.pop().unwrap();
        Ok(ViscousStats { iterations: u.iterations + w.iterations, u, w })
    }
}
