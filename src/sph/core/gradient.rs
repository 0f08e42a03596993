//! First-order kernel-gradient correction (Bonet & Lok 1999), shared by the pressure
//! gradient and the velocity gradient: with M_ab = sum_j V_j (x_j - x_i)_a gradW_b, a
//! linear field f gives s_b = sum_j V_j (f_j - f_i) gradW_b = (M^T grad f)_b, so the
//! corrected gradient is grad f = M^-T s, exact for linear fields on truncated supports
//! (free surface, walls).

use super::space::{Matrix, Vector};

/// The moment matrix M of one particle, accumulated pair by pair.
#[derive(Debug, Clone, Copy)]
pub struct Moment<const D: usize> {
    m: Matrix<D>,
}

impl<const D: usize> Default for Moment<D> {
    fn default() -> Self {
        Moment { m: Matrix::zeros() }
    }
}

impl<const D: usize> Moment<D> {
    /// Adds neighbour j with volume v, separation r = x_i - x_j and g = grad_i W_ij:
    /// M += V_j (x_j - x_i) (x) g.
    #[inline]
    pub fn add(&mut self, v: f64, r: &Vector<D>, g: &Vector<D>) {
        add_outer(&mut self.m, -v, r, g);
    }

    /// M^-T s. M ~ I in a full support. When M is near-singular (too few neighbours, or
    /// all of them along a line or in a plane: a splash or a one-particle sheet) its
    /// inverse would amplify noise without bound, so below a smallest singular value of
    /// 0.3 the raw sum s is used uncorrected. (A test on det alone lets a flat,
    /// anisotropic M through: 1.5 x 0.17 passes det > 0.25.)
    #[inline]
    pub fn solve(&self, s: &Vector<D>) -> Vector<D> {
        let m = &self.m;
        if D == 2 {
            // Closed forms: sigma_min^2 from det and the Frobenius norm, and Cramer's rule.
            let (m00, m01, m10, m11) = (m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
            let det = m00 * m11 - m01 * m10;
            let t = m00 * m00 + m01 * m01 + m10 * m10 + m11 * m11;
            let sigma_min_sq = 0.5 * (t - (t * t - 4.0 * det * det).max(0.0).sqrt());
            if sigma_min_sq > SIGMA_MIN * SIGMA_MIN {
                let (sx, sz) = (s[0], s[1]);
                let mut out = *s;
                out[0] = (m11 * sx - m10 * sz) / det;
                out[1] = (-m01 * sx + m00 * sz) / det;
                return out;
            }
            return *s;
        }
        // 3D: sigma_min^2 is the smallest eigenvalue of M^T M.
        assert_eq!(D, 3, "the moment solve is written for 2 and 3 dimensions");
        let m3 = nalgebra::Matrix3::from_fn(|a, b| m[(a, b)]);
        let sigma_min_sq = (m3.transpose() * m3).symmetric_eigenvalues().min();
        if sigma_min_sq > SIGMA_MIN * SIGMA_MIN {
            if let Some(inv) = m3.transpose().try_inverse() {
                let x = inv * nalgebra::Vector3::new(s[0], s[1], s[2]);
                return Vector::from_fn(|a, _| x[a]);
            }
        }
        *s
    }

    /// M^-T applied to each row of S (S_ab = sum_j V_j (f_j - f_i)_a gradW_b): the
    /// corrected gradient of a vector field, (grad f)_ab = d f_a / d x_b.
    #[inline]
    pub fn solve_rows(&self, s: &Matrix<D>) -> Matrix<D> {
        let mut out = *s;
        for a in 0..D {
            let row: Vector<D> = Vector::from_fn(|b, _| s[(a, b)]);
            let g = self.solve(&row);
            for b in 0..D {
                out[(a, b)] = g[b];
            }
        }
        out
    }
}

/// S_ab += v f_a g_b: one neighbour's share of a moment matrix or of the sum a vector
/// field's corrected gradient is solved from (`Moment::solve_rows`).
#[inline]
pub fn add_outer<const D: usize>(s: &mut Matrix<D>, v: f64, f: &Vector<D>, g: &Vector<D>) {
    for a in 0..D {
        for b in 0..D {
            s[(a, b)] += v * f[a] * g[b];
        }
    }
}

/// Smallest singular value of M for which the correction is applied.
const SIGMA_MIN: f64 = 0.3;

#[cfg(test)]
mod tests {
    use super::*;

    fn moment<const D: usize>(diag: [f64; D]) -> Moment<D> {
        Moment { m: Matrix::from_fn(|a, b| if a == b { diag[a] } else { 0.0 }) }
    }

    #[test]
    fn degenerate_moments_fall_back_to_the_raw_sum() {
        let s = Vector::<2>::new(2.0, 3.0);
        assert_eq!(moment([1.0, 1.0]).solve(&s), s);
        assert_eq!(moment([1.0, 0.5]).solve(&s), Vector::<2>::new(2.0, 6.0));
        // det = 0.255 passes a det test, but the z direction is nearly empty.
        assert_eq!(moment([1.5, 0.17]).solve(&s), s);
    }

    #[test]
    fn corrects_in_3d_and_falls_back_on_a_flat_support() {
        let s = Vector::<3>::new(2.0, 3.0, 4.0);
        assert!((moment([1.0, 0.5, 2.0]).solve(&s) - Vector::<3>::new(2.0, 6.0, 2.0)).norm() < 1e-12);
        // A sheet one particle thick: nothing across it.
        assert_eq!(moment([1.2, 1.1, 0.1]).solve(&s), s);
        // A full, non-diagonal M: M^T x = s.
        let mut m = moment([1.1, 0.9, 1.0]);
        m.m[(0, 2)] = 0.2;
        m.m[(1, 0)] = -0.1;
        let x = m.solve(&s);
        assert!((m.m.transpose() * x - s).norm() < 1e-12);
    }
}
