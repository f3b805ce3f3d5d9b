//! The leg's regressor Z (2×9, pivot row first) written in terms of sin q1 and cos q1, so that the
//! IMU-based estimators can substitute the measurement model h = (sin q1, cos q1) of the project's
//! conventions: sin q1 = (a_x − l_s q̈1)/g, cos q1 = (a_y − l_s q̇1²)/g.

use crate::model::leg::KNEE_COULOMB;
use crate::model::sign;

/// Kinematic quantities of one sample, with the pivot angle entering only through (s1, c1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// sin q1 (or its measurement-model estimate).
    pub s1: f64,
    /// cos q1 (or its measurement-model estimate).
    pub c1: f64,
    /// q̇1.
    pub qd1: f64,
    /// q̈1.
    pub qdd1: f64,
    /// q2.
    pub q2: f64,
    /// q̇2.
    pub qd2: f64,
    /// q̈2.
    pub qdd2: f64,
}

/// The Coulomb friction shape: sign(v) of (3.89) when `vs <= 0`, otherwise the regularized
/// tanh(v / vs) the simulated bench uses.
pub fn coulomb(v: f64, vs: f64) -> f64 {
    if vs > 0.0 { (v / vs).tanh() } else { sign(v) }
}

/// d coulomb(v, vs)/dv (0 for sign()).
pub fn coulomb_slope(v: f64, vs: f64) -> f64 {
    if vs > 0.0 {
        let t = (v / vs).tanh();
        (1.0 - t * t) / vs
    } else {
        0.0
    }
}

/// Rows (pivot, knee) of Z with Z β = D q̈ + C q̇ + G + F, identical to
/// [`crate::model::PlanarChain::regressor`] of the leg when (s1, c1) = (sin q1, cos q1).
pub fn rows(x: &Sample, g: f64) -> ([f64; 9], [f64; 9]) {
    rows_vs(x, g, 0.0)
}

/// [`rows`] with the Coulomb shape [`coulomb`]`(·, vs)`.
pub fn rows_vs(x: &Sample, g: f64, vs: f64) -> ([f64; 9], [f64; 9]) {
    let (s2, c2) = x.q2.sin_cos();
    let s12 = x.s1 * c2 + x.c1 * s2;
    let pivot = [
        x.qdd1,
        x.qdd1 + x.qdd2,
        c2 * (2.0 * x.qdd1 + x.qdd2) - s2 * (2.0 * x.qd1 * x.qd2 + x.qd2 * x.qd2),
        g * x.s1,
        g * s12,
        x.qd1,
        0.0,
        coulomb(x.qd1, vs),
        0.0,
    ];
    let knee = [
        0.0,
        x.qdd1 + x.qdd2,
        c2 * x.qdd1 + s2 * x.qd1 * x.qd1,
        0.0,
        g * s12,
        0.0,
        x.qd2,
        0.0,
        coulomb(x.qd2, vs),
    ];
    (pivot, knee)
}

/// [`rows_vs`] with the knee row's Coulomb column (β9's) replaced by `knee_coulomb`, the column
/// filtered like the regression's torque (`Prepared::knee_coulomb_through`).
pub fn rows_with_knee_coulomb(
    x: &Sample,
    g: f64,
    vs: f64,
    knee_coulomb: f64,
) -> ([f64; 9], [f64; 9]) {
    let (pivot, mut knee) = rows_vs(x, g, vs);
    knee[KNEE_COULOMB] = knee_coulomb;
    (pivot, knee)
}

/// Partial derivatives of (Z β)_pivot and (Z β)_knee with respect to (q1, q̇1, q̈1), with
/// (s1, c1) = (sin q1, cos q1); sign() terms are locally constant, tanh terms are differentiated.
pub fn d_torque_d_pivot(x: &Sample, beta: &[f64; 9], g: f64, vs: f64) -> ([f64; 3], [f64; 3]) {
    let (s2, c2) = x.q2.sin_cos();
    let c12 = x.c1 * c2 - x.s1 * s2;
    let b = beta;
    let pivot = [
        b[3] * g * x.c1 + b[4] * g * c12,
        -2.0 * b[2] * s2 * x.qd2 + b[5] + b[7] * coulomb_slope(x.qd1, vs),
        b[0] + b[1] + 2.0 * b[2] * c2,
    ];
    let knee = [b[4] * g * c12, 2.0 * b[2] * s2 * x.qd1, b[1] + b[2] * c2];
    (pivot, knee)
}

/// Dot product of a regressor row with β.
pub fn dot(row: &[f64; 9], beta: &[f64; 9]) -> f64 {
    row.iter().zip(beta).map(|(a, b)| a * b).sum()
}
