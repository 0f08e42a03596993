//! Cubic B-spline kernel (Monaghan & Lattanzio 1985) in 2D, support radius 2h.

use std::f64::consts::PI;

#[derive(Debug, Clone, Copy)]
pub struct CubicSpline {
    pub h: f64,
    norm: f64,
    inv_h: f64,
}

impl CubicSpline {
    pub fn new(h: f64) -> Self {
        assert!(h > 0.0, "smoothing length must be positive");
        CubicSpline { h, norm: 15.0 / (7.0 * PI * h * h), inv_h: 1.0 / h }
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

    /// grad_i W(x_i - x_j) for the separation (dx, dz) = x_i - x_j at distance r > 0.
    #[inline]
    pub fn grad(&self, dx: f64, dz: f64, r: f64) -> (f64, f64) {
        if r <= 0.0 {
            return (0.0, 0.0);
        }
        let f = self.dw_dr(r) / r;
        (f * dx, f * dz)
    }

    /// The un-normalised number density sum_k W(|x_k|) over an infinite square lattice of
    /// spacing dx, the particle itself included: what a particle deep inside the fluid sees
    /// at the initial spacing. Particle masses are rho0 / this sum so that the summation
    /// density of the initial lattice is exactly rho0 for any h/dx.
    pub fn lattice_sum(&self, dx: f64) -> f64 {
        let n = (self.support() / dx).ceil() as i64 + 1;
        let mut s = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                s += self.w(((i * i + j * j) as f64).sqrt() * dx);
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_to_one() {
        // Midpoint quadrature on a fine grid: the kernel's integral over the plane is 1.
        let k = CubicSpline::new(0.013);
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
        let k = CubicSpline::new(1.0);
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
        let k = CubicSpline::new(2.0);
        let (gx, gz) = k.grad(0.7, -1.1, (0.7f64.powi(2) + 1.1f64.powi(2)).sqrt());
        let (hx, hz) = k.grad(-0.7, 1.1, (0.7f64.powi(2) + 1.1f64.powi(2)).sqrt());
        assert_eq!((gx, gz), (-hx, -hz));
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
                let (gx, gz) = k.grad(-x, -z, r);
                m[0][0] += x * gx * dx * dx;
                m[0][1] += x * gz * dx * dx;
                m[1][0] += z * gx * dx * dx;
                m[1][1] += z * gz * dx * dx;
            }
        }
        assert!((m[0][0] - 1.0).abs() < 1e-3 && (m[1][1] - 1.0).abs() < 1e-3, "{m:?}");
        assert!(m[0][1].abs() < 1e-12 && m[1][0].abs() < 1e-12);
    }
}
