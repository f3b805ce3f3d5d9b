//! The wide-band knee cut-off chosen from the session: the highest cut-off at which the optical
//! encoder's noise in the knee acceleration `qdd2_w` stays a small fraction of the acceleration
//! itself.
//!
//! The latent ML treats `qdd2_w` as known. Noise on a regressor biases its coefficient towards zero
//! by about the ratio of the noise's power to the regressor's (errors in variables); on a slowly
//! excited session the encoder's quantization, twice differenced through an 80 Hz filter, is no
//! longer small against the knee's acceleration (docs/discrepancy.md, "Weak excitation"). The
//! noise is estimated from the recorded angle, its power in `qdd2_w` follows from the filter and
//! the differences in closed form ([`acceleration_noise_gain`]), and the signal's power is that of
//! the narrow-band `qdd2`.

use super::filter::TransferFunction;

/// Noise-to-signal power ratio of `qdd2_w` that the default accepts: the attenuation it causes
/// (about the ratio itself) stays at a third of the 0.3 % to which β1–β5 are to be identified.
pub const DEFAULT_MAX_NOISE_RATIO: f64 = 1e-3;

/// Candidate cut-offs below the highest one, each this factor lower than the one before.
const STEP: f64 = std::f64::consts::SQRT_2;

/// Variance [rad²] of the white noise on a sampled angle `q`: the larger of the fourth
/// difference's variance over 70 (its gain for white noise; a smooth signal hardly contributes at
/// the sampling rate) and the quantization noise Δ²/12 of the smallest non-zero step Δ (which the
/// difference estimate misses where the encoder stands still between counts).
pub fn encoder_noise_variance(q: &[f64]) -> f64 {
    if q.len() < 6 {
        return 0.0;
    }
    let (sum, count) = q
        .windows(5)
        .map(|w| w[0] - 4.0 * w[1] + 6.0 * w[2] - 4.0 * w[3] + w[4])
        .filter(|x| x.is_finite())
        .fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    let white = if count == 0 {
        0.0
    } else {
        sum / count as f64 / 70.0
    };
    let step = q
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| *d > 0.0 && d.is_finite())
        .fold(f64::INFINITY, f64::min);
    let quant = if step.is_finite() {
        step * step / 12.0
    } else {
        0.0
    };
    white.max(quant)
}

/// Power gain from white noise of unit variance on the angle (sampled at `fs_hz`) to the
/// acceleration formed as `Prepared` forms `qdd2_w`: the zero-phase filter `tf` (|H|² at `fs_hz`),
/// decimation by `decimate`, and two central differences of half-width `n_cd` at the decimated
/// period `ts`. The acceleration of a sample is Σ c[n]·x[n] with c = (h[·+2hD] − 2h + h[·−2hD])/(2h·ts)²
/// (h the filtfilt's impulse response, D the decimation); by Parseval, Σ c² is the integral below.
pub fn acceleration_noise_gain(
    tf: &TransferFunction,
    decimate: usize,
    n_cd: usize,
    ts: f64,
) -> f64 {
    let d = decimate.max(1) as f64;
    let h = n_cd.max(1) as f64;
    let n = 20_000;
    let dw = std::f64::consts::PI / n as f64;
    let scale = 16.0 / (2.0 * h * ts).powi(4);
    let sum: f64 = (0..n)
        .map(|i| {
            let w = (i as f64 + 0.5) * dw;
            let hh = tf.response(w).norm_sqr();
            hh * hh * (h * d * w).sin().powi(4)
        })
        .sum();
    scale * sum * dw / std::f64::consts::PI
}

/// What [`choose`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeCutoff {
    /// The chosen cut-off [Hz].
    pub cutoff_hz: f64,
    /// The encoder noise's power in `qdd2_w` over the narrow-band `qdd2`'s at that cut-off
    /// (infinite when the knee does not accelerate).
    pub noise_ratio: f64,
}

/// The highest of `highest_hz`, `highest_hz`/√2, … (down to `lowest_hz`, which is always a
/// candidate) whose noise ratio `ratio_at(cut-off)` is at most `max_ratio`; `lowest_hz` when none.
pub fn choose(
    highest_hz: f64,
    lowest_hz: f64,
    max_ratio: f64,
    mut ratio_at: impl FnMut(f64) -> f64,
) -> KneeCutoff {
    let mut fc = highest_hz.max(lowest_hz);
    loop {
        let noise_ratio = ratio_at(fc);
        if noise_ratio <= max_ratio || fc <= lowest_hz {
            return KneeCutoff {
                cutoff_hz: fc,
                noise_ratio,
            };
        }
        fc = (fc / STEP).max(lowest_hz);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::diff::{decimate, fcd};
    use crate::identify::filter::{butter_lowpass, filtfilt};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn white(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
    }

    #[test]
    fn the_noise_gain_matches_white_noise_through_the_same_filter_and_differences() {
        let fs = 1000.0;
        for (fc, dec, h) in [(80.0, 1, 1), (40.0, 1, 1), (20.0, 2, 1), (10.0, 1, 5)] {
            let tf = butter_lowpass(4, fc, fs).unwrap();
            let x = white(200_000, 7);
            let y = decimate(&filtfilt(&tf, &x).unwrap(), dec);
            let ts = dec as f64 / fs;
            let (_, a) = fcd(&y, h, ts);
            let inner = &a[1000..a.len() - 1000];
            let measured = inner.iter().map(|v| v * v).sum::<f64>() / inner.len() as f64;
            let predicted = acceleration_noise_gain(&tf, dec, h, ts);
            let rel = measured / predicted - 1.0;
            assert!(
                rel.abs() < 0.05,
                "fc {fc}, D {dec}, n_cd {h}: measured {measured:.4e}, predicted {predicted:.4e}"
            );
        }
    }

    #[test]
    fn the_noise_variance_is_found_from_white_noise_and_from_a_quantized_ramp() {
        let sigma = 1e-4;
        let q: Vec<f64> = white(100_000, 3)
            .iter()
            .enumerate()
            .map(|(i, e)| 0.3 * (i as f64 * 1e-3).sin() + sigma * e)
            .collect();
        let v = encoder_noise_variance(&q);
        assert!((v / (sigma * sigma) - 1.0).abs() < 0.05, "{v:e}");
        // A slow quantized ramp: steps of Δ, one every 50 samples; the difference estimate sees
        // only the steps, the quantization floor Δ²/12 holds.
        let step = 1.0 / 33_248.0;
        let ramp: Vec<f64> = (0..10_000)
            .map(|i| ((i as f64 * step / 50.0) / step).round() * step)
            .collect();
        let v = encoder_noise_variance(&ramp);
        assert!((v / (step * step / 12.0) - 1.0).abs() < 1e-6, "{v:e}");
        assert_eq!(encoder_noise_variance(&[0.0; 100]), 0.0);
    }

    #[test]
    fn the_highest_cutoff_whose_ratio_is_met_is_chosen() {
        // A ratio that grows as fc⁵, as the differenced noise does below the filter's corner.
        let r = |fc: f64| 1e-3 * (fc / 30.0).powi(5);
        let c = choose(80.0, 10.0, 1e-3, r);
        assert!(
            (c.cutoff_hz - 80.0 / 2.0_f64.sqrt().powi(3)).abs() < 1e-9,
            "{c:?}"
        );
        assert!(c.noise_ratio <= 1e-3);
        assert_eq!(choose(80.0, 10.0, 1e-3, |_| 0.0).cutoff_hz, 80.0);
        let floor = choose(80.0, 10.0, 1e-3, |_| f64::INFINITY);
        assert_eq!(floor.cutoff_hz, 10.0);
        assert!(floor.noise_ratio.is_infinite());
    }
}
