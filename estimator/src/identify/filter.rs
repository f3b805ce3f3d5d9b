//! Butterworth low-pass design and zero-phase forward–backward filtering.
//!
//! The design follows the classical route (and SciPy's `butter`): analog prototype poles on the unit
//! circle, pre-warped cut-off, bilinear transform with all zeros at z = −1, gain normalized to unity at
//! DC. [`filtfilt`] reproduces SciPy's `filtfilt` with its defaults: odd extension of
//! `3·max(len a, len b)` samples at both ends, and the steady-state initial conditions of
//! [`lfilter_zi`] scaled by the first sample of each pass.

use nalgebra::{Complex, DMatrix, DVector};

use super::error::IdentifyError;

/// A digital IIR filter as transfer-function coefficients, `a[0] == 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    /// Numerator coefficients b0…bn.
    pub b: Vec<f64>,
    /// Denominator coefficients a0…an with a0 = 1.
    pub a: Vec<f64>,
}

impl TransferFunction {
    /// Frequency response H(e^{jω}) at the normalized angular frequency ω [rad/sample].
    pub fn response(&self, omega: f64) -> Complex<f64> {
        let eval = |c: &[f64]| {
            c.iter()
                .enumerate()
                .fold(Complex::new(0.0, 0.0), |acc, (k, &ck)| {
                    acc + Complex::from_polar(ck, -omega * k as f64)
                })
        };
        eval(&self.b) / eval(&self.a)
    }
}

/// Digital Butterworth low-pass of `order` with cut-off `cutoff_hz` (−3 dB point) at sampling rate
/// `fs_hz`.
pub fn butter_lowpass(
    order: usize,
    cutoff_hz: f64,
    fs_hz: f64,
) -> Result<TransferFunction, IdentifyError> {
    let wn = 2.0 * cutoff_hz / fs_hz;
    if order == 0 || !(wn > 0.0 && wn < 1.0) {
        return Err(IdentifyError::Settings(format!(
            "Butterworth low-pass needs order ≥ 1 and 0 < cut-off < Nyquist; got order {order}, \
             cut-off {cutoff_hz} Hz at {fs_hz} Hz"
        )));
    }
    let n = order as f64;
    // Pre-warped analog cut-off for the bilinear transform with fs = 2 (SciPy's normalization).
    let fs2 = 4.0;
    let warped = fs2 * (std::f64::consts::PI * wn / 2.0).tan();
    let mut poles = Vec::with_capacity(order);
    for i in 0..order {
        let m = -(n - 1.0) + 2.0 * i as f64;
        let p = -Complex::from_polar(1.0, std::f64::consts::PI * m / (2.0 * n)) * warped;
        poles.push((Complex::new(fs2, 0.0) + p) / (Complex::new(fs2, 0.0) - p));
    }
    let a = real_poly(&poles);
    let zeros = vec![Complex::new(-1.0, 0.0); order];
    let b_shape = real_poly(&zeros);
    // Unity gain at DC: H(1) = Σb / Σa.
    let k = a.iter().sum::<f64>() / b_shape.iter().sum::<f64>();
    let b = b_shape.iter().map(|c| c * k).collect();
    Ok(TransferFunction { b, a })
}

/// Coefficients of ∏(z − r_i) in descending powers, real part (roots come in conjugate pairs).
fn real_poly(roots: &[Complex<f64>]) -> Vec<f64> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * r;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

/// Direct-form II transposed filtering with initial state `zi` (length max(len a, len b) − 1).
pub fn lfilter(tf: &TransferFunction, x: &[f64], zi: &[f64]) -> Vec<f64> {
    let n = tf.a.len().max(tf.b.len());
    let coef = |c: &[f64], i: usize| c.get(i).copied().unwrap_or(0.0);
    let mut z: Vec<f64> = (0..n.saturating_sub(1))
        .map(|i| zi.get(i).copied().unwrap_or(0.0))
        .collect();
    let mut y = Vec::with_capacity(x.len());
    for &xk in x {
        let yk = coef(&tf.b, 0) * xk + z.first().copied().unwrap_or(0.0);
        for i in 0..z.len() {
            let next = z.get(i + 1).copied().unwrap_or(0.0);
            z[i] = next + coef(&tf.b, i + 1) * xk - coef(&tf.a, i + 1) * yk;
        }
        y.push(yk);
    }
    y
}

/// Steady-state initial state of [`lfilter`] for a unit step input (SciPy's `lfilter_zi`).
pub fn lfilter_zi(tf: &TransferFunction) -> Result<Vec<f64>, IdentifyError> {
    let n = tf.a.len().max(tf.b.len());
    if n < 2 {
        return Ok(Vec::new());
    }
    let coef = |c: &[f64], i: usize| c.get(i).copied().unwrap_or(0.0);
    let m = n - 1;
    // I − companion(a)ᵀ, companion's first row −a[1:], ones on the sub-diagonal.
    let mut lhs = DMatrix::<f64>::identity(m, m);
    for i in 0..m {
        lhs[(i, 0)] += coef(&tf.a, i + 1);
        if i + 1 < m {
            lhs[(i, i + 1)] -= 1.0;
        }
    }
    let rhs = DVector::from_fn(m, |i, _| {
        coef(&tf.b, i + 1) - coef(&tf.a, i + 1) * coef(&tf.b, 0)
    });
    lhs.lu()
        .solve(&rhs)
        .map(|v| v.iter().copied().collect())
        .ok_or_else(|| IdentifyError::Numerical("lfilter_zi: singular system".into()))
}

/// Zero-phase forward–backward filtering, equivalent to SciPy's `filtfilt(b, a, x)` with
/// `padtype="odd"` and `padlen = 3·max(len a, len b)`.
pub fn filtfilt(tf: &TransferFunction, x: &[f64]) -> Result<Vec<f64>, IdentifyError> {
    let edge = 3 * tf.a.len().max(tf.b.len());
    if x.len() <= edge {
        return Err(IdentifyError::Settings(format!(
            "filtfilt needs more than {edge} samples, got {}",
            x.len()
        )));
    }
    let n = x.len();
    let mut ext = Vec::with_capacity(n + 2 * edge);
    ext.extend((1..=edge).rev().map(|i| 2.0 * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=edge).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    let zi = lfilter_zi(tf)?;
    let scaled = |s: f64| zi.iter().map(|z| z * s).collect::<Vec<_>>();
    let fwd = lfilter(tf, &ext, &scaled(ext[0]));
    let mut rev: Vec<f64> = fwd.into_iter().rev().collect();
    let y0 = rev[0];
    rev = lfilter(tf, &rev, &scaled(y0));
    rev.reverse();
    Ok(rev[edge..edge + n].to_vec())
}

/// `x` through `tf` forwards and backwards ([`filtfilt`]); unchanged without a filter, or when `x`
/// is too short for one.
pub fn filtfilt_or_pass(tf: Option<&TransferFunction>, x: Vec<f64>) -> Vec<f64> {
    match tf {
        Some(tf) => filtfilt(tf, &x).unwrap_or(x),
        None => x,
    }
}

/// Zero-phase low-pass of `x` (Butterworth of `order`, cut-off `cutoff_hz`, sampled at `fs_hz`).
pub fn lowpass(
    x: &[f64],
    order: usize,
    cutoff_hz: f64,
    fs_hz: f64,
) -> Result<Vec<f64>, IdentifyError> {
    filtfilt(&butter_lowpass(order, cutoff_hz, fs_hz)?, x)
}
