//! When a kept preconditioner (an AMG hierarchy built for an earlier step's matrix) is
//! rebuilt. The matrix changes every step, so a kept hierarchy fits it less and less
//! and the solves take more iterations; rebuilding costs the setup. The rule is the
//! ski-rental one: keep the hierarchy until the extra iterations it has cost since it
//! was built add up to what its setup costs, then rebuild (never more than twice the
//! best schedule's cost in hindsight), and in any case after `max_age` solves.
//!
//! The setup's cost is a fixed number of iterations, not a measured time, so that the
//! schedule, and with it the flow, is the same from run to run, on any number of
//! threads. And every kept hierarchy is dropped at each output frame (`expire`), so a
//! run restarted from a frame sees the solver state the uninterrupted run saw there.

/// BoomerAMG's setup (the PPE's options, `PPE_AMG_OPTIONS`) costs about as much as this
/// many CG iterations: on the 20,000-particle dam break 17 ms against 4.4 ms.
pub const AMG_SETUP_IN_ITERATIONS: u32 = 4;

/// The age and cost record of one kept preconditioner (or of several that are always
/// built together, like the viscous solve's per-component ones).
#[derive(Debug, Clone)]
pub struct KeptPreconditioner {
    /// Rebuild after at most this many solves (1: every solve, nothing kept).
    max_age: u32,
    /// What a rebuild costs, in iterations.
    setup_iterations: u32,
    /// Solves served by the current build (0: none, or dropped).
    age: u32,
    /// The system size it was built for: another size cannot use it.
    built_for: usize,
    /// Iterations of the solve it was built for.
    fresh_iterations: u32,
    /// Iterations beyond `fresh_iterations` that the kept solves took.
    extra_iterations: u32,
}

impl KeptPreconditioner {
    pub fn new(max_age: u32, setup_iterations: u32) -> KeptPreconditioner {
        KeptPreconditioner { max_age: max_age.max(1), setup_iterations, age: 0, built_for: 0, fresh_iterations: 0, extra_iterations: 0 }
    }

    /// Whether a preconditioner is ever kept from one solve to the next.
    pub fn keeps(&self) -> bool {
        self.max_age > 1
    }

    /// Whether the next solve, of a system of size `n`, should use the kept one.
    pub fn reuse_for(&self, n: usize) -> bool {
        self.age > 0 && self.age < self.max_age && self.built_for == n && self.extra_iterations < self.setup_iterations
    }

    /// A fresh build for a system of size `n` served a solve of `iterations`.
    pub fn built(&mut self, n: usize, iterations: u32) {
        self.age = 1;
        self.built_for = n;
        self.fresh_iterations = iterations;
        self.extra_iterations = 0;
    }

    /// The kept one served a solve of `iterations`.
    pub fn reused(&mut self, iterations: u32) {
        self.age += 1;
        self.extra_iterations += iterations.saturating_sub(self.fresh_iterations);
    }

    /// The next solve builds afresh (at an output frame, a restart's starting point).
    pub fn expire(&mut self) {
        self.age = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kept_preconditioner_is_rebuilt_once_its_extra_iterations_cost_its_setup() {
        let mut k = KeptPreconditioner::new(20, 4);
        assert!(!k.reuse_for(100), "nothing built yet");
        k.built(100, 3);
        assert!(k.reuse_for(100));
        assert!(!k.reuse_for(101), "another size");
        k.reused(3); // no extra iteration
        k.reused(4); // 1 extra
        k.reused(5); // 3 in all, under the setup's 4
        assert!(k.reuse_for(100));
        k.reused(4); // 4 in all
        assert!(!k.reuse_for(100), "the kept one has cost as much as a rebuild");
        k.built(100, 3);
        assert!(k.reuse_for(100), "a rebuild starts the count again");
        k.expire();
        assert!(!k.reuse_for(100), "expired at a frame");
    }

    #[test]
    fn the_age_limit_holds_however_cheap_the_kept_solves() {
        let mut k = KeptPreconditioner::new(3, 4);
        k.built(10, 4);
        k.reused(4);
        assert!(k.reuse_for(10));
        k.reused(4);
        assert!(!k.reuse_for(10), "three solves served");
        let mut every_step = KeptPreconditioner::new(1, 4);
        assert!(!every_step.keeps());
        every_step.built(10, 4);
        assert!(!every_step.reuse_for(10));
    }
}
