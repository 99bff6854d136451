//! Deterministic random streams: one ChaCha8 stream per subsystem, derived from the seed.
//!
//! Each consumer (wind, each blimp's sensors, the camera, the air) gets its own stream so
//! that adding a draw in one place does not shift every other sequence; the same seed gives
//! the same run bit for bit.

use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The random generator used throughout the twin.
pub type Rng = ChaCha8Rng;

/// Stream `id` of `seed`.
pub fn stream(seed: u64, id: u64) -> Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(id);
    r
}

/// Convenience draws.
pub trait RngExt {
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64;
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64;
    /// True with probability `p`.
    fn chance(&mut self, p: f64) -> bool;
}

impl RngExt for Rng {
    fn unit(&mut self) -> f64 {
        self.random::<f64>()
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.unit() < p
    }
}

/// A standard normal draw (`rand_distr`'s ziggurat: one 64-bit draw and no transcendental
/// function in about 99 % of the draws).
pub fn normal(r: &mut Rng) -> f64 {
    r.sample(rand_distr::StandardNormal)
}
