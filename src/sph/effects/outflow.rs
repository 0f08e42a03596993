//! Outflow: a fluid particle that leaves the region the walls span (past either end of
//! the terrain or a container, or below the lowest wall, by more than a kernel support)
//! has left the modelled domain. It is frozen where it left: zero velocity, excluded
//! from the front and the envelopes, and counted. Without this, a particle that runs
//! off the end of a profile falls without end, drags the time step down and keeps the
//! kinetic energy from ever falling (so a run never comes to rest).

use crate::sph::core::particles::Particles;

#[derive(Debug, Clone)]
pub struct Outflow {
    x_range: Option<(f64, f64)>,
    z_min: f64,
    /// Where each lost fluid particle was frozen; None while it is in the domain.
    frozen: Vec<Option<(f64, f64)>>,
    lost: usize,
    /// Where the latest particle left, for the warning.
    pub last_exit: Option<(f64, f64)>,
}

impl Outflow {
    /// The domain the walls span, padded by `margin`; None without walls.
    pub fn new(p: &Particles, margin: f64) -> Option<Outflow> {
        if p.n_wall() == 0 {
            return None;
        }
        let (mut x0, mut x1, mut z0) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for i in p.n_fluid..p.len() {
            x0 = x0.min(p.x[i]);
            x1 = x1.max(p.x[i]);
            z0 = z0.min(p.z[i]);
        }
        let x_range = if p.period.is_some() { None } else { Some((x0 - margin, x1 + margin)) };
        Some(Outflow { x_range, z_min: z0 - margin, frozen: vec![None; p.n_fluid], lost: 0, last_exit: None })
    }

    /// Freezes particles that have left and holds the frozen ones in place. Returns how
    /// many left in this call.
    pub fn freeze(&mut self, p: &mut Particles) -> usize {
        let mut newly = 0;
        for i in 0..p.n_fluid {
            if let Some((x, z)) = self.frozen[i] {
                p.x[i] = x;
                p.z[i] = z;
            } else {
                let out_x = self.x_range.is_some_and(|(a, b)| p.x[i] < a || p.x[i] > b);
                if !(out_x || p.z[i] < self.z_min) {
                    continue;
                }
                self.frozen[i] = Some((p.x[i], p.z[i]));
                self.last_exit = Some((p.x[i], p.z[i]));
                newly += 1;
            }
            p.u[i] = 0.0;
            p.w[i] = 0.0;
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

impl super::Effect for Outflow {
    fn name(&self) -> &'static str {
        "outflow"
    }
}

impl super::PostStep for Outflow {
    fn apply(&mut self, ctx: &mut super::PostStepContext) -> Option<String> {
        let newly = self.freeze(ctx.particles);
        if newly == 0 {
            return None;
        }
        let (ex, ez) = self.last_exit.unwrap_or((f64::NAN, f64::NAN));
        Some(format!(
            "{newly} fluid particle(s) left the domain the walls span at t = {:.4} s (the last at x = {ex:.3}, z = {ez:.3} m) and were frozen there ({} in all)",
            ctx.time,
            self.lost()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn particles_past_the_walls_are_frozen_where_they_left() {
        // One wall particle at the origin, two fluid particles.
        let mut p = Particles::for_test(&[(0.5, 1.0), (5.0, 1.0)], &[(0.0, 0.0), (2.0, 0.0)]);
        p.u[1] = 3.0;
        let mut out = Outflow::new(&p, 1.0).unwrap();
        assert_eq!(out.freeze(&mut p), 1, "the particle at x = 5 is past x = 2 + 1");
        assert!(out.is_lost(1) && !out.is_lost(0) && p.u[1] == 0.0);
        p.x[1] = 9.0;
        p.u[1] = 7.0;
        assert_eq!(out.freeze(&mut p), 0);
        assert_eq!((p.x[1], p.u[1]), (5.0, 0.0), "held where it left");
        p.z[0] = -1.5;
        assert_eq!(out.freeze(&mut p), 1, "below the lowest wall by more than the margin");
        assert_eq!(out.lost(), 2);
    }
}
