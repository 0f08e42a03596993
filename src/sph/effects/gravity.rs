//! Gravity, the body force every scene has.

use super::{Effect, Force, ForceContext};
use crate::sph::core::space::Vector;
use rayon::prelude::*;

pub struct Gravity<const D: usize>(pub Vector<D>);

impl<const D: usize> Effect for Gravity<D> {
    fn name(&self) -> &'static str {
        "gravity"
    }
}

impl<const D: usize> Force<D> for Gravity<D> {
    fn accumulate(&self, _ctx: &ForceContext<D>, accel: &mut [Vector<D>]) {
        let g = self.0;
        accel.par_iter_mut().for_each(|a| *a += g);
    }
}
