//! Cubic B-spline kernel (Monaghan & Lattanzio 1985) in D = 2 or 3 dimensions,
//! support radius 2h. The normalisation is the only place the dimension enters.

use super::space::{lattice, Vector};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy)]
pub struct CubicSpline<const D: usize> {
    pub h: f64,
    norm: f64,
    inv_h: f64,
}

impl<const D: usize> CubicSpline<D> {
    pub fn new(h: f64) -> Self {
        assert!(h > 0.0, "smoothing length must be positive");
        let norm = match D {
            2 => 15.0 / (7.0 * PI * h * h),
            3 => 3.0 / (2.0 * PI * h * h * h),
            _ => panic!("the cubic spline is defined here for 2 and 3 dimensions, not {D}"),
        };
        CubicSpline { h, norm, inv_h: 1.0 / h }
    }

    /// Support radius: W vanishes for r >= 2h.
    pub fn support(&self) -> f64 {
        2.0 * self.h
    }

    pub fn w(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q < 1.0 {
            self.norm * (2.0 / 3.0 - q * q + 0.5 * q * q * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            self.norm * t * t * t / 6.0
        } else {
            0.0
        }
    }

    /// dW/dr (non-positive).
    pub fn dw_dr(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        let d = if q < 1.0 {
            -2.0 * q + 1.5 * q * q
        } else if q < 2.0 {
            let t = 2.0 - q;
            -0.5 * t * t
        } else {
            0.0
        };
        self.norm * d * self.inv_h
    }

    /// grad_i W(x_i - x_j) for the separation r_ij = x_i - x_j at distance r > 0.
    #[inline]
    pub fn grad(&self, r_ij: &Vector<D>, r: f64) -> Vector<D> {
        if r <= 0.0 {
            return Vector::zeros();
        }
        r_ij * (self.dw_dr(r) / r)
    }

    /// The un-normalised number density sum_k W(|x_k|) over an infinite square (cubic)
    /// lattice of spacing dx, the particle itself included: what a particle deep inside
    /// the fluid sees at the initial spacing. Particle masses are rho0 / this sum so that
    /// the summation density of the initial lattice is exactly rho0 for any h/dx.
    pub fn lattice_sum(&self, dx: f64) -> f64 {
        let n = (self.support() / dx).ceil() as i64 + 1;
        lattice::<D>(n).map(|p| self.w((p.iter().map(|c| c * c).sum::<i64>() as f64).sqrt() * dx)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_to_one() {
        // Midpoint quadrature on a fine grid: the kernel's integral over the plane is 1.
        let k = CubicSpline::<2>::new(0.013);
        let d = k.h / 40.0;
        let n = (k.support() / d).ceil() as i64 + 1;
        let mut s = 0.0;
        for i in -n..n {
            for j in -n..n {
                let x = (i as f64 + 0.5) * d;
                let z = (j as f64 + 0.5) * d;
                s += k.w((x * x + z * z).sqrt()) * d * d;
            }
        }
        assert!((s - 1.0).abs() < 1e-4, "integral {s}");
    }

    #[test]
    fn compact_and_smooth_at_joins() {
        let k = CubicSpline::<2>::new(1.0);
        assert_eq!(k.w(2.0), 0.0);
        assert_eq!(k.dw_dr(2.0), 0.0);
        for q in [1.0, 2.0] {
            let e = 1e-7;
            assert!((k.w(q - e) - k.w(q + e)).abs() < 1e-6);
            assert!((k.dw_dr(q - e) - k.dw_dr(q + e)).abs() < 1e-6);
        }
        // dW/dr matches a central difference everywhere inside the support.
        for i in 1..40 {
            let r = i as f64 * 0.05;
            let fd = (k.w(r + 1e-6) - k.w(r - 1e-6)) / 2e-6;
            assert!((fd - k.dw_dr(r)).abs() < 1e-6, "r={r}");
            assert!(k.dw_dr(r) <= 0.0);
        }
    }

    #[test]
    fn gradient_is_antisymmetric_and_first_moment_is_identity() {
        let k = CubicSpline::<2>::new(2.0);
        let r = (0.7f64.powi(2) + 1.1f64.powi(2)).sqrt();
        let g = k.grad(&Vector::<2>::new(0.7, -1.1), r);
        assert_eq!(g, -k.grad(&Vector::<2>::new(-0.7, 1.1), r));
        // On a lattice: -sum_j x_ij (x) grad W_ij * V = I (consistency of the gradient).
        let dx = 1.0;
        let mut m = [[0.0; 2]; 2];
        for i in -6i32..=6 {
            for j in -6i32..=6 {
                let (x, z) = (i as f64 * dx, j as f64 * dx);
                let r = (x * x + z * z).sqrt();
                if r == 0.0 {
                    continue;
                }
                // x_i - x_j = -(x, z) for neighbour j at (x, z) of particle i at the origin.
                let g = k.grad(&Vector::<2>::new(-x, -z), r);
                let (gx, gz) = (g[0], g[1]);
                m[0][0] += x * gx * dx * dx;
                m[0][1] += x * gz * dx * dx;
                m[1][0] += z * gx * dx * dx;
                m[1][1] += z * gz * dx * dx;
            }
        }
        assert!((m[0][0] - 1.0).abs() < 1e-3 && (m[1][1] - 1.0).abs() < 1e-3, "{m:?}");
        assert!(m[0][1].abs() < 1e-12 && m[1][0].abs() < 1e-12);
    }

    #[test]
    fn integrates_to_one_in_3d() {
        // Radial quadrature 4 pi int r^2 W dr = 1, and the lattice sum times dx^3 -> 1.
        let k = CubicSpline::<3>::new(0.02);
        let n = 4000;
        let dr = k.support() / n as f64;
        let s: f64 = (0..n).map(|i| (i as f64 + 0.5) * dr).map(|r| 4.0 * PI * r * r * k.w(r) * dr).sum();
        assert!((s - 1.0).abs() < 1e-6, "integral {s}");
        let dx = 0.01;
        assert!((k.lattice_sum(dx) * dx.powi(3) - 1.0).abs() < 2e-3, "lattice sum {}", k.lattice_sum(dx) * dx.powi(3));
        // The 2D normalisation is the 2D one: its radial integral 2 pi int r W dr is 1.
        let k2 = CubicSpline::<2>::new(0.02);
        let s2: f64 = (0..n).map(|i| (i as f64 + 0.5) * dr).map(|r| 2.0 * PI * r * k2.w(r) * dr).sum();
        assert!((s2 - 1.0).abs() < 1e-6, "2D integral {s2}");
    }

    #[test]
    fn first_moment_is_identity_in_3d() {
        let k = CubicSpline::<3>::new(2.0);
        let mut m = crate::sph::core::space::Matrix::<3>::zeros();
        for p in lattice::<3>(5) {
            let x = Vector::<3>::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let r = x.norm();
            if r > 0.0 {
                m += x * k.grad(&(-x), r).transpose();
            }
        }
        assert!((m - crate::sph::core::space::Matrix::<3>::identity()).abs().max() < 1e-4, "{m}");
    }
}
