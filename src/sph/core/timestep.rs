//! Time-step control: a fixed step (checked against the stability limits before the run)
//! or an adaptive one, dt = min(cfl h / u_max, force sqrt(h / |a|_max), explicit limits, dt_max).

use crate::params::{p, Param, Range, Range::Positive};

/// The scene keys this module reads, declared once (`schema` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("time.end", "number", "", Some(Positive), "s", "simulated end time"),
    p("time.dt", "number", "-", Some(Positive), "s", "fixed time step; absent: adaptive (CFL and force limits)"),
    p("time.cfl", "number", "-", Some(Range::left_open(0.0, 1.0)), "1", "CFL number of the adaptive step, dt <= cfl h / u_max; absent: 0.25 for a Newtonian fluid, 0.1 for a yield-stress model (at 0.25 the Wenjia gully's front at 30 s is 46 % further than at 0.1 and 0.05, which agree)"),
    p("time.force", "number", "0.25", Some(Range::left_open(0.0, 1.0)), "1", "force number of the adaptive step, dt <= force sqrt(h / a_max)"),
    p("time.dt_max", "number", "-", Some(Positive), "s", "largest adaptive step; absent: output.interval"),
    p("time.stop_at_rest", "bool", "false", None, "", "end the run once the flow is at rest: the largest speed of its bulk (all but the fastest 1 % of the particles) below 1e-3 sqrt(g H) at every frame for 5 sqrt(H / g), H the deepest release column (the summary's rest_test)"),
];

/// The CFL number a scene gets without `time.cfl`: Newtonian fluids take the larger step
/// (the Martin & Moyce front and the compression hold at 0.25); a yield-stress
/// flow is not converged in dt there (the Wenjia gully at 30 s: toe travel 1,956 m at
/// 0.25 against 1,233 m at 0.1 and 1,230 m at 0.05).
pub fn default_cfl(newtonian: bool) -> f64 {
    if newtonian {
        0.25
    } else {
        0.1
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    Fixed,
    Cfl,
    Force,
    Viscous,
    Maximum,
    Output,
    /// A step held on a ladder top / 2^k (`held_step`): the pressure-increment splitting.
    Held,
}

impl Limit {
    pub fn as_str(&self) -> &'static str {
        match self {
            Limit::Fixed => "fixed",
            Limit::Cfl => "cfl",
            Limit::Force => "force",
            Limit::Viscous => "viscous",
            Limit::Maximum => "dt_max",
            Limit::Output => "output time",
            Limit::Held => "held",
        }
    }
}

#[derive(Debug, Clone)]
pub struct TimeStepper {
    pub fixed: Option<f64>,
    pub cfl: f64,
    pub force: f64,
    pub dt_max: f64,
    /// Smallest explicit-force limit (viscous), if any.
    pub explicit_limit: Option<f64>,
    pub h: f64,
}

impl TimeStepper {
    /// Rejects a fixed step that breaks the force or an explicit limit (gravity alone
    /// sets the initial acceleration).
    pub fn check_fixed(&self, g: f64) -> Result<(), String> {
        let Some(dt) = self.fixed else { return Ok(()) };
        if g > 0.0 {
            let lim = self.force * (self.h / g).sqrt();
            if dt > lim {
                return Err(format!(
                    "time.dt = {dt:e} s breaks the force limit dt <= force * sqrt(h/|g|) = {:.3} * sqrt({:.3e} m / {g:.3} m/s^2) = {lim:.3e} s; use a smaller dt or remove time.dt for an adaptive step",
                    self.force, self.h
                ));
            }
        }
        if let Some(lim) = self.explicit_limit {
            if dt > lim {
                return Err(format!("time.dt = {dt:e} s breaks the explicit viscous limit dt <= 0.125 rho h^2 / mu = {lim:.3e} s; use a smaller dt or remove time.dt"));
            }
        }
        Ok(())
    }

    /// The step to take given the largest speed and acceleration of the last step.
    pub fn choose(&self, u_max: f64, a_max: f64) -> (f64, Limit) {
        if let Some(dt) = self.fixed {
            return (dt, Limit::Fixed);
        }
        let mut best = (self.dt_max, Limit::Maximum);
        if u_max > 0.0 {
            let d = self.cfl * self.h / u_max;
            if d < best.0 {
                best = (d, Limit::Cfl);
            }
        }
        if a_max > 0.0 {
            let d = self.force * (self.h / a_max).sqrt();
            if d < best.0 {
                best = (d, Limit::Force);
            }
        }
        if let Some(d) = self.explicit_limit {
            if d < best.0 {
                best = (d, Limit::Viscous);
            }
        }
        best
    }
}

/// The step on the ladder top / 2^k that a held-step run takes (`viscous.splitting =
/// "pressure_increment"`, whose lagged pressure makes every change of dt a kick to a
/// resting material): the current rung while it is within `limit`, the largest rung
/// within it when not, and one rung up only when `limit` leaves half a rung to spare and
/// `time` lies on the coarser rung's grid (so that steps keep ending on the output
/// times, which `top` divides).
pub fn held_step(top: f64, current: Option<f64>, limit: f64, time: f64) -> f64 {
    let floor = top * 2f64.powi(-40);
    let mut r = current.unwrap_or(top).min(top);
    while r > limit && r > floor {
        r *= 0.5;
    }
    let up = 2.0 * r;
    let on_grid = |dt: f64| ((time / dt).round() * dt - time).abs() <= 1e-6 * dt;
    if up <= top * (1.0 + 1e-9) && limit >= 1.5 * up && on_grid(up) {
        r = up;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_step_drops_at_once_and_climbs_on_its_grid() {
        let top = 0.002;
        // Starts at the largest rung within the limit.
        assert_eq!(held_step(top, None, 1.0, 0.0), top);
        assert_eq!(held_step(top, None, 0.0009, 0.0), 0.0005);
        // Stays put while the limit allows it, though the limit moves.
        assert_eq!(held_step(top, Some(0.0005), 0.0007, 0.0105), 0.0005);
        // Climbs only with room to spare and on the coarser grid.
        assert_eq!(held_step(top, Some(0.0005), 0.0016, 0.0105), 0.0005);
        assert_eq!(held_step(top, Some(0.0005), 0.0016, 0.011), 0.001);
        assert_eq!(held_step(top, Some(0.001), 0.01, 0.012), top);
        assert_eq!(held_step(top, Some(top), 0.01, 0.012), top);
    }

    #[test]
    fn adaptive_picks_the_tightest_limit() {
        let ts = TimeStepper { fixed: None, cfl: 0.1, force: 0.25, dt_max: 1.0, explicit_limit: Some(1e-3), h: 0.01 };
        assert_eq!(ts.choose(0.0, 0.0).1, Limit::Viscous);
        let (dt, lim) = ts.choose(10.0, 9.81);
        assert_eq!(lim, Limit::Cfl);
        assert!((dt - 1e-4).abs() < 1e-15);
        let (_, lim) = ts.choose(0.01, 1e4);
        assert_eq!(lim, Limit::Force);
    }

    #[test]
    fn fixed_step_breaking_a_limit_is_refused() {
        let ts = TimeStepper { fixed: Some(0.01), cfl: 0.1, force: 0.25, dt_max: 1.0, explicit_limit: None, h: 0.01 };
        let e = ts.check_fixed(9.81).unwrap_err();
        assert!(e.contains("force limit"), "{e}");
        let ts = TimeStepper { fixed: Some(1e-4), explicit_limit: Some(1e-5), ..ts };
        assert!(ts.check_fixed(9.81).unwrap_err().contains("viscous"));
        let ts = TimeStepper { explicit_limit: None, ..ts };
        assert!(ts.check_fixed(9.81).is_ok());
    }
}
