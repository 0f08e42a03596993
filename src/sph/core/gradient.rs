//! First-order kernel-gradient correction (Bonet & Lok 1999), shared by the pressure
//! gradient and the velocity gradient: with M_ab = sum_j V_j (x_j - x_i)_a gradW_b, a
//! linear field f gives s_b = sum_j V_j (f_j - f_i) gradW_b = (M^T grad f)_b, so the
//! corrected gradient is grad f = M^-T s, exact for linear fields on truncated supports
//! (free surface, walls).

/// The moment matrix M of one particle, accumulated pair by pair.
#[derive(Debug, Clone, Copy, Default)]
pub struct Moment {
    m00: f64,
    m01: f64,
    m10: f64,
    m11: f64,
}

impl Moment {
    /// Adds neighbour j with volume v, separation (dx, dz) = x_i - x_j and grad_i W_ij.
    #[inline]
    pub fn add(&mut self, v: f64, dx: f64, dz: f64, gx: f64, gz: f64) {
        self.m00 -= v * dx * gx;
        self.m01 -= v * dx * gz;
        self.m10 -= v * dz * gx;
        self.m11 -= v * dz * gz;
    }

    /// M^-T s. M ~ I in a full support. When M is near-singular (too few neighbours, or
    /// all of them along a line: a splash or a one-particle sheet) its inverse would
    /// amplify noise without bound, so below a smallest singular value of 0.3 the raw
    /// sum s is used uncorrected. (A test on det alone lets a flat, anisotropic M
    /// through: 1.5 x 0.17 passes det > 0.25.)
    #[inline]
    pub fn solve(&self, sx: f64, sz: f64) -> (f64, f64) {
        let det = self.m00 * self.m11 - self.m01 * self.m10;
        let t = self.m00 * self.m00 + self.m01 * self.m01 + self.m10 * self.m10 + self.m11 * self.m11;
        let sigma_min_sq = 0.5 * (t - (t * t - 4.0 * det * det).max(0.0).sqrt());
        if sigma_min_sq > SIGMA_MIN * SIGMA_MIN {
            ((self.m11 * sx - self.m10 * sz) / det, (-self.m01 * sx + self.m00 * sz) / det)
        } else {
            (sx, sz)
        }
    }
}

/// Smallest singular value of M for which the correction is applied.
const SIGMA_MIN: f64 = 0.3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degenerate_moments_fall_back_to_the_raw_sum() {
        let full = Moment { m00: 1.0, m01: 0.0, m10: 0.0, m11: 1.0 };
        assert_eq!(full.solve(2.0, 3.0), (2.0, 3.0));
        let half = Moment { m00: 1.0, m01: 0.0, m10: 0.0, m11: 0.5 };
        assert_eq!(half.solve(2.0, 3.0), (2.0, 6.0));
        // det = 0.255 passes a det test, but the z direction is nearly empty.
        let flat = Moment { m00: 1.5, m01: 0.0, m10: 0.0, m11: 0.17 };
        assert_eq!(flat.solve(2.0, 3.0), (2.0, 3.0));
    }
}
