//! Fixed-step fourth-order Runge–Kutta for second-order systems q̈ = a(q, q̇), with sub-steps.
//!
//! Inputs are held constant over a call (zero-order hold): the caller's acceleration closure captures
//! the input of the current sample period, and [`rk4_zoh`] advances one period in `substeps` RK4 steps.

use nalgebra::SVector;

/// Position and velocity of an `N`-degree-of-freedom chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainState<const N: usize> {
    /// Generalized coordinates q.
    pub q: SVector<f64, N>,
    /// Generalized velocities q̇.
    pub qd: SVector<f64, N>,
}

impl<const N: usize> ChainState<N> {
    /// A state at rest at `q`.
    pub fn at_rest(q: SVector<f64, N>) -> Self {
        Self {
            q,
            qd: SVector::zeros(),
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(self.qd.iter()).all(|v| v.is_finite())
    }
}

/// One classical RK4 step of length `h` for q̈ = accel(q, q̇).
pub fn rk4_step<const N: usize>(
    x: &ChainState<N>,
    h: f64,
    accel: &mut impl FnMut(&SVector<f64, N>, &SVector<f64, N>) -> SVector<f64, N>,
) -> ChainState<N> {
    let (q, v) = (x.q, x.qd);
    let k1q = v;
    let k1v = accel(&q, &v);
    let q2 = q + k1q * (0.5 * h);
    let v2 = v + k1v * (0.5 * h);
    let k2q = v2;
    let k2v = accel(&q2, &v2);
    let q3 = q + k2q * (0.5 * h);
    let v3 = v + k2v * (0.5 * h);
    let k3q = v3;
    let k3v = accel(&q3, &v3);
    let q4 = q + k3q * h;
    let v4 = v + k3v * h;
    let k4q = v4;
    let k4v = accel(&q4, &v4);
    ChainState {
        q: q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0),
        qd: v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0),
    }
}

/// Advance one sample period `dt` in `substeps` RK4 steps with the input held (zero-order hold).
pub fn rk4_zoh<const N: usize>(
    x: &ChainState<N>,
    dt: f64,
    substeps: u32,
    mut accel: impl FnMut(&SVector<f64, N>, &SVector<f64, N>) -> SVector<f64, N>,
) -> ChainState<N> {
    let n = substeps.max(1);
    let h = dt / f64::from(n);
    let mut s = *x;
    for _ in 0..n {
        s = rk4_step(&s, h, &mut accel);
    }
    s
}
