//! Outflow: a fluid particle that leaves the region the walls span (past either end of
//! the terrain or a container along a horizontal axis, or below the lowest wall, by more
//! than a kernel support) has left the modelled domain. It is frozen where it left: zero
//! velocity, excluded from the front and the envelopes, and counted. Without this, a
//! particle that runs off the end of a profile falls without end, drags the time step
//! down and keeps the kinetic energy from ever falling (so a run never comes to rest).

use crate::sph::core::particles::Particles;
use crate::sph::core::space::{format_point, Vector};

#[derive(Debug, Clone)]
pub struct Outflow<const D: usize> {
    /// The span of each horizontal axis (None on a periodic one), padded.
    ranges: Vec<Option<(f64, f64)>>,
    z_min: f64,
    /// Where each lost fluid particle was frozen; None while it is in the domain.
    pub(crate) frozen: Vec<Option<Vector<D>>>,
    pub(crate) lost: usize,
    /// Where the latest particle left, for the warning.
    pub last_exit: Option<Vector<D>>,
}

impl<const D: usize> Outflow<D> {
    /// The domain the walls span, padded by `margin`; None without walls.
    pub fn new(p: &Particles<D>, margin: f64) -> Option<Outflow<D>> {
        if p.n_wall() == 0 {
            return None;
        }
        let (mut lo, mut hi) = (Vector::<D>::repeat(f64::INFINITY), Vector::<D>::repeat(f64::NEG_INFINITY));
        for x in &p.x[p.n_fluid..] {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        let ranges = (0..D - 1).map(|a| if p.periods[a].is_some() { None } else { Some((lo[a] - margin, hi[a] + margin)) }).collect();
        Some(Outflow { ranges, z_min: lo[D - 1] - margin, frozen: vec![None; p.n_fluid], lost: 0, last_exit: None })
    }

    /// Freezes particles that have left and holds the frozen ones in place. Returns how
    /// many left in this call.
    pub fn freeze(&mut self, p: &mut Particles<D>) -> usize {
        let mut newly = 0;
        for i in 0..p.n_fluid {
            if let Some(x) = self.frozen[i] {
                p.x[i] = x;
            } else {
                let x = p.x[i];
                let out = self.ranges.iter().enumerate().any(|(a, r)| r.is_some_and(|(lo, hi)| x[a] < lo || x[a] > hi));
                if !(out || x[D - 1] < self.z_min) {
                    continue;
                }
                self.frozen[i] = Some(x);
                self.last_exit = Some(x);
                newly += 1;
            }
            p.v[i] = Vector::zeros();
            p.pressure[i] = 0.0;
        }
        self.lost += newly;
        newly
    }

    pub fn is_lost(&self, i: usize) -> bool {
        self.frozen.get(i).is_some_and(|f| f.is_some())
    }

    pub fn lost(&self) -> usize {
        self.lost
    }
}

impl<const D: usize> super::Effect for Outflow<D> {
    fn name(&self) -> &'static str {
        "outflow"
    }
}

impl<const D: usize> super::PostStep<D> for Outflow<D> {
    fn apply(&mut self, ctx: &mut super::PostStepContext<D>) -> Option<String> {
        let newly = self.freeze(ctx.particles);
        if newly == 0 {
            return None;
        }
        let at = self.last_exit.map_or_else(|| "?".to_string(), |x| format_point(&x));
        Some(format!(
            "{newly} fluid particle(s) left the domain the walls span at t = {:.4} s (the last at {at} m) and were frozen there ({} in all)",
            ctx.time,
            self.lost()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, z: f64) -> Vector<2> {
        Vector::<2>::new(x, z)
    }

    #[test]
    fn particles_past_the_walls_are_frozen_where_they_left() {
        // One wall particle at the origin, two fluid particles.
        let mut p = Particles::for_test(&[v(0.5, 1.0), v(5.0, 1.0)], &[v(0.0, 0.0), v(2.0, 0.0)]);
        p.v[1][0] = 3.0;
        let mut out = Outflow::new(&p, 1.0).unwrap();
        assert_eq!(out.freeze(&mut p), 1, "the particle at x = 5 is past x = 2 + 1");
        assert!(out.is_lost(1) && !out.is_lost(0) && p.v[1][0] == 0.0);
        p.x[1][0] = 9.0;
        p.v[1][0] = 7.0;
        assert_eq!(out.freeze(&mut p), 0);
        assert_eq!((p.x[1][0], p.v[1][0]), (5.0, 0.0), "held where it left");
        p.x[0][1] = -1.5;
        assert_eq!(out.freeze(&mut p), 1, "below the lowest wall by more than the margin");
        assert_eq!(out.lost(), 2);
    }

    #[test]
    fn in_3d_both_horizontal_axes_bound_the_domain() {
        let w = [Vector::<3>::new(0.0, 0.0, 0.0), Vector::<3>::new(2.0, 2.0, 0.0)];
        let mut p = Particles::for_test(&[Vector::<3>::new(1.0, 3.5, 1.0), Vector::<3>::new(1.0, 1.0, 1.0)], &w);
        let mut out = Outflow::new(&p, 1.0).unwrap();
        assert_eq!(out.freeze(&mut p), 1, "y = 3.5 is past y = 2 + 1");
        assert!(out.is_lost(0) && !out.is_lost(1));
    }
}
