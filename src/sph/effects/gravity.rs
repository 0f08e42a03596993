//! Gravity, the body force every scene has.

use super::{Effect, Force, ForceContext};
use rayon::prelude::*;

pub struct Gravity(pub [f64; 2]);

impl Effect for Gravity {
    fn name(&self) -> &'static str {
        "gravity"
    }
}

impl Force for Gravity {
    fn accumulate(&self, _ctx: &ForceContext, ax: &mut [f64], az: &mut [f64]) {
        let [gx, gz] = self.0;
        ax.par_iter_mut().for_each(|a| *a += gx);
        az.par_iter_mut().for_each(|a| *a += gz);
    }
}
