//! Wall particle pressure for the momentum equation: the hydrostatic extrapolation of
//! Adami et al. (2012) for walls at rest,
//!   P_w = sum_f (P_f + rho_f g.(x_w - x_f)) W_wf / sum_f W_wf,
//! the same mirror the PPE assumes at walls, so the two sides agree.

use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use rayon::prelude::*;

pub fn extrapolate_pressure<const D: usize>(p: &mut Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, gravity: &Vector<D>) {
    let nf = p.n_fluid;
    let pw: Vec<f64> = (nf..p.len())
        .into_par_iter()
        .map(|w| {
            let (mut num, mut den) = (0.0, 0.0);
            for pair in p.pairs(nl, k, w) {
                let f = pair.j;
                if f >= nf {
                    continue;
                }
                let wf = pair.w();
                num += (p.pressure[f] + p.density[f] * gravity.dot(&pair.r)) * wf;
                den += wf;
            }
            if den > 0.0 {
                num / den
            } else {
                0.0
            }
        })
        .collect();
    p.pressure[nf..].copy_from_slice(&pw);
}
