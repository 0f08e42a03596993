//! The dimension the numerics run in, as salva's `math` module does it: every pair loop,
//! moment matrix and particle array is written once over `const D: usize` with
//! nalgebra's fixed-size vectors and matrices, and the binary instantiates D = 2 (a
//! vertical section, axes x and z) and D = 3 (axes x, y and z). The last axis is always
//! the vertical one, positive up.

use nalgebra::{SMatrix, SVector};

/// A position, velocity or gradient in D dimensions.
pub type Vector<const D: usize> = SVector<f64, D>;
/// A D x D tensor (moment matrices, velocity gradients).
pub type Matrix<const D: usize> = SMatrix<f64, D, D>;

/// Names of the axes: (x, z) in 2D, (x, y, z) in 3D.
pub const fn axis_names(d: usize) -> &'static [&'static str] {
    if d == 2 {
        &["x", "z"]
    } else {
        &["x", "y", "z"]
    }
}

/// Names of the velocity components along those axes: (u, w) in 2D, (u, v, w) in 3D.
pub const fn velocity_names(d: usize) -> &'static [&'static str] {
    if d == 2 {
        &["u", "w"]
    } else {
        &["u", "v", "w"]
    }
}

/// The periodic axes: for each axis, (start, length) when it is periodic.
pub type Periods<const D: usize> = [Option<(f64, f64)>; D];

/// x_i - x_j folded to the nearest periodic image on the periodic axes.
#[inline]
pub fn separation<const D: usize>(a: &Vector<D>, b: &Vector<D>, periods: &Periods<D>) -> Vector<D> {
    let mut r = a - b;
    for (k, per) in periods.iter().enumerate() {
        if let Some((_, l)) = per {
            r[k] -= l * (r[k] / l).round();
        }
    }
    r
}

/// Every point of the integer lattice [-n, n]^D, in lexicographic order.
pub fn lattice<const D: usize>(n: i64) -> impl Iterator<Item = [i64; D]> {
    let side = (2 * n + 1) as usize;
    (0..side.pow(D as u32)).map(move |mut k| {
        let mut p = [0i64; D];
        for c in p.iter_mut().rev() {
            *c = (k % side) as i64 - n;
            k /= side;
        }
        p
    })
}

/// "(x, z) = (1.000, 2.000)" style text of a point, axes named by the dimension.
pub fn format_point<const D: usize>(p: &Vector<D>) -> String {
    let names = axis_names(D);
    names.iter().zip(p.iter()).map(|(n, v)| format!("{n} = {v:.3}")).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_visits_every_point_once() {
        let pts: Vec<[i64; 3]> = lattice::<3>(2).collect();
        assert_eq!(pts.len(), 125);
        assert_eq!(pts[0], [-2, -2, -2]);
        assert_eq!(pts[124], [2, 2, 2]);
        let set: std::collections::HashSet<_> = pts.iter().collect();
        assert_eq!(set.len(), 125);
    }

    #[test]
    fn separation_takes_the_nearest_image() {
        let per: Periods<3> = [None, Some((0.0, 1.0)), None];
        let r = separation(&Vector::<3>::new(0.5, 0.95, 0.0), &Vector::<3>::new(0.0, 0.05, 0.0), &per);
        assert!((r[1] + 0.1).abs() < 1e-12 && (r[0] - 0.5).abs() < 1e-12);
    }
}
