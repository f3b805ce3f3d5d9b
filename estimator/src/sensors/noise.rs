//! Stochastic sensor imperfections, drawn from a seeded generator so a bench run is reproducible.
//!
//! Discrete white noise uses σ_d = ρ·√f_s for a continuous noise density ρ sampled at f_s; the gyroscope
//! bias is a random walk b_{k+1} = b_k + σ_b·√Δt·ξ_k (the IMU model of Rajendran, ch. 4).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Random source of all sensor noise of one bench.
#[derive(Debug, Clone)]
pub struct SensorNoise {
    rng: ChaCha8Rng,
    enabled: bool,
}

impl SensorNoise {
    /// A noise source; with `enabled == false` every draw is zero.
    pub fn new(seed: u64, enabled: bool) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            enabled,
        }
    }

    /// Whether noise (and quantization, bias and offsets of the realistic sensors) is on.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// A zero-mean Gaussian draw with standard deviation `sigma` (zero when disabled).
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        if !self.enabled || sigma == 0.0 {
            return 0.0;
        }
        let z: f64 = self.rng.sample(StandardNormal);
        sigma * z
    }
}
