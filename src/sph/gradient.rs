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

    /// M^-T s. M ~ I in a full support; det < 0.25 means too few neighbours (a splash),
    /// and the raw sum s is used uncorrected.
    #[inline]
    pub fn solve(&self, sx: f64, sz: f64) -> (f64, f64) {
        let det = self.m00 * self.m11 - self.m01 * self.m10;
        if det.abs() > 0.25 {
            ((self.m11 * sx - self.m10 * sz) / det, (-self.m01 * sx + self.m00 * sz) / det)
        } else {
            (sx, sz)
        }
    }
}
