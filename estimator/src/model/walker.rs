//! Swing phase of the 3-link planar walker of thesis section 3.4 (two legs and a torso, point feet).
//!
//! State q = (q1ᵃ, q2ʳ, q3ʳ): the absolute angle of the stance leg and two relative angles, with the
//! thesis's own conventions for this model (the walker is an inverted pendulum: G has a minus sign).
//! Parameters β1…β8 of (3.81); the gravity constant is folded into β6…β8. Two actuators, B of (3.81).
//! The impact map is not part of this model.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::PlanarChain;

/// Number of base parameters of the walker.
pub const N_WALKER_BETA: usize = 8;

/// β1…β8 of (3.81).
pub type WalkerBeta = SVector<f64, N_WALKER_BETA>;

/// Physical parameters of the 3-link walker (thesis table 3.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkerParams {
    /// Link lengths l1, l2, l3 [m].
    pub l: [f64; 3],
    /// Centre-of-mass distances lc1, lc2, lc3 [m].
    pub lc: [f64; 3],
    /// Masses m1, m2, m3 [kg].
    pub m: [f64; 3],
    /// Inertias I1, I2, I3 about the centres of mass [kg·m²].
    pub inertia: [f64; 3],
    /// Gravitational acceleration [m/s²].
    pub g: f64,
}

impl WalkerParams {
    /// The numerical example (3.80) of the thesis, with g = 9.81 m/s².
    pub fn thesis() -> Self {
        Self {
            l: [1.0, 1.0, 0.5],
            lc: [0.5, 0.5, 0.2],
            m: [5.0, 5.0, 25.0],
            inertia: [0.0, 0.0, 1.5],
            g: 9.81,
        }
    }

    /// β1…β8 of (3.81).
    pub fn beta(&self) -> WalkerBeta {
        let [l1, _, _] = self.l;
        let [lc1, lc2, lc3] = self.lc;
        let [m1, m2, m3] = self.m;
        let [i1, i2, i3] = self.inertia;
        let g = self.g;
        WalkerBeta::from_column_slice(&[
            i1 + l1 * l1 * m2 + l1 * l1 * m3 + lc1 * lc1 * m1,
            i2 + m2 * lc2 * lc2,
            i3 + m3 * lc3 * lc3,
            l1 * lc2 * m2,
            l1 * lc3 * m3,
            g * (l1 * m2 + l1 * m3 + lc1 * m1),
            g * lc2 * m2,
            g * lc3 * m3,
        ])
    }
}

/// The walker's swing-phase model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Walker;

impl PlanarChain<3, N_WALKER_BETA, 2> for Walker {
    fn mass_matrix(&self, b: &WalkerBeta, q: &Vector3<f64>) -> Matrix3<f64> {
        let c2 = q[1].cos();
        let c3 = q[2].cos();
        let d12 = b[1] + b[3] * c2;
        let d13 = b[2] + b[4] * c3;
        Matrix3::new(
            b[0] + b[1] + b[2] + 2.0 * b[3] * c2 + 2.0 * b[4] * c3,
            d12,
            d13,
            d12,
            b[1],
            0.0,
            d13,
            0.0,
            b[2],
        )
    }

    fn coriolis(&self, b: &WalkerBeta, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        let s2 = q[1].sin();
        let s3 = q[2].sin();
        Vector3::new(
            -b[3] * s2 * (2.0 * qd[0] * qd[1] + qd[1] * qd[1])
                - b[4] * s3 * (2.0 * qd[0] * qd[2] + qd[2] * qd[2]),
            b[3] * s2 * qd[0] * qd[0],
            b[4] * s3 * qd[0] * qd[0],
        )
    }

    fn gravity(&self, b: &WalkerBeta, q: &Vector3<f64>) -> Vector3<f64> {
        let s1 = q[0].sin();
        let s12 = (q[0] + q[1]).sin();
        let s13 = (q[0] + q[2]).sin();
        Vector3::new(
            -b[5] * s1 - b[6] * s12 - b[7] * s13,
            -b[6] * s12,
            -b[7] * s13,
        )
    }

    fn friction(&self, _b: &WalkerBeta, _qd: &Vector3<f64>) -> Vector3<f64> {
        Vector3::zeros()
    }

    fn input_matrix(&self) -> SMatrix<f64, 3, 2> {
        SMatrix::<f64, 3, 2>::new(0.0, 0.0, 0.0, -1.0, 1.0, 1.0)
    }

    fn regressor(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
    ) -> SMatrix<f64, 3, N_WALKER_BETA> {
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let s1 = q[0].sin();
        let s12 = (q[0] + q[1]).sin();
        let s13 = (q[0] + q[2]).sin();
        let mut z = SMatrix::<f64, 3, N_WALKER_BETA>::zeros();
        z[(0, 0)] = qdd[0];
        z[(0, 1)] = qdd[0] + qdd[1];
        z[(0, 2)] = qdd[0] + qdd[2];
        z[(0, 3)] = c2 * (2.0 * qdd[0] + qdd[1]) - s2 * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]);
        z[(0, 4)] = c3 * (2.0 * qdd[0] + qdd[2]) - s3 * (2.0 * qd[0] * qd[2] + qd[2] * qd[2]);
        z[(0, 5)] = -s1;
        z[(0, 6)] = -s12;
        z[(0, 7)] = -s13;
        z[(1, 1)] = qdd[0] + qdd[1];
        z[(1, 3)] = c2 * qdd[0] + s2 * qd[0] * qd[0];
        z[(1, 6)] = -s12;
        z[(2, 2)] = qdd[0] + qdd[2];
        z[(2, 4)] = c3 * qdd[0] + s3 * qd[0] * qd[0];
        z[(2, 7)] = -s13;
        z
    }

    fn potential_energy(&self, b: &WalkerBeta, q: &Vector3<f64>) -> f64 {
        b[5] * q[0].cos() + b[6] * (q[0] + q[1]).cos() + b[7] * (q[0] + q[2]).cos()
    }
}
