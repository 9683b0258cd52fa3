//! Seeded randomness of the simulated sensors: one ChaCha stream per noise source, so
//! that the camera's draws never shift the estimator's (and a run repeats bit for bit).

use rand::Rng;
use rand::SeedableRng;
use rand_distr::StandardNormal;
use rand_chacha::ChaCha8Rng;

/// The random streams of a run's noise sources.
#[derive(Clone, Copy, Debug)]
pub enum Stream {
    Camera = 1,
    Estimator = 2,
}

/// The generator of `stream` for a run seed.
pub fn seeded(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}

/// A standard normal draw (rand_distr's ziggurat: no logarithm or sine per draw, which
/// matters at three draws per pixel and 30 frames a second).
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    rng.sample(StandardNormal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance_and_streams_differ() {
        let mut rng = seeded(3, Stream::Camera);
        let n = 20000;
        let draws: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = draws.iter().sum::<f64>() / n as f64;
        let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean} var {var}");
        let a = gaussian(&mut seeded(3, Stream::Camera));
        let b = gaussian(&mut seeded(3, Stream::Estimator));
        assert_ne!(a.to_bits(), b.to_bits());
        assert_eq!(a.to_bits(), draws[0].to_bits());
        let cov = draws.windows(2).map(|p| p[0] * p[1]).sum::<f64>() / (n - 1) as f64;
        assert!(cov.abs() < 0.03, "successive draws are correlated: {cov}");
    }
}
