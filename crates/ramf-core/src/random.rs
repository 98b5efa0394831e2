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
    /// The simulator's false detections (clutter), apart from the sensor noise.
    Clutter = 3,
    /// The noise of the simulator's scan at x₀, apart: the scans after it are the same
    /// with and without it.
    StartScan = 4,
    /// The clutter of the scan at x₀.
    StartClutter = 5,
}

/// The generator for `stream` of `seed`.
pub fn generator(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}

/// The generator of one particle for one phase of one step: a function of its arguments
/// alone, so particles can be processed in any order, on any number of threads, with the
/// same draws.
pub fn particle_generator(seed: u64, step: u64, phase: u64, particle: usize) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&step.to_le_bytes());
    key[16..24].copy_from_slice(&phase.to_le_bytes());
    key[24..].copy_from_slice(&(Stream::Estimator as u64).to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(particle as u64);
    rng
}
