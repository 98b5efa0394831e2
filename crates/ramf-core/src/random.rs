//! Seeded randomness: one ChaCha8 generator per purpose, all from the user's one seed.
//!
//! The simulator's motion and sensor noise and each estimator's draws use separate streams
//! of the same seed, so no estimator ever sees the noise that made its data, and changing
//! one source of noise leaves the others' draws unchanged.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The independent random streams of one seeded run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Odometry noise of the simulator.
    Motion = 0,
    /// Sensor noise of the simulator.
    Sensor = 1,
    /// An estimator's own draws (particles, resampling).
    Estimator = 2,
}

/// The generator for `stream` of `seed`.
pub fn generator(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}
