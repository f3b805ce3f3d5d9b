//! The two-link laboratory leg of thesis section 3.5: an unactuated pivot q1 and a motorized knee q2.
//!
//! Conventions (see `docs/conventions.md`): q1 is link 1's angle from the downward vertical, positive
//! counter-clockwise about +z (towards the viewer); q2 is link 2 relative to link 1 in the same sense;
//! the knee torque u = τ2 acts along +q2. The pivot row of the equations has zero applied torque.

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

use super::{PlanarChain, sign};

/// Number of base parameters β of the leg.
pub const N_BETA: usize = 9;

/// β1…β9 of (3.85), in that order.
pub type Beta = SVector<f64, N_BETA>;

/// Index in β of the knee's Coulomb friction (β9, F_c2).
pub const KNEE_COULOMB: usize = 8;

/// Human-readable names of β1…β9 (index 0 = β1).
pub const BETA_NAMES: [&str; N_BETA] = [
    "m1·lc1² + m2·l1² + I1",
    "m2·lc2² + I2",
    "m2·l1·lc2",
    "m1·lc1 + m2·l1",
    "m2·lc2",
    "viscous pivot",
    "viscous knee",
    "Coulomb pivot",
    "Coulomb knee",
];

/// Units of β1…β9.
pub const BETA_UNITS: [&str; N_BETA] = [
    "kg·m²",
    "kg·m²",
    "kg·m²",
    "kg·m",
    "kg·m",
    "N·m·s/rad",
    "N·m·s/rad",
    "N·m",
    "N·m",
];

/// Physical parameters of the leg (thesis table 3.4). Inertias are about the links' centres of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegParams {
    /// Length of link 1 (pivot to knee) [m].
    pub l1: f64,
    /// Pivot to centre of mass of link 1 [m].
    pub lc1: f64,
    /// Mass of link 1 [kg].
    pub m1: f64,
    /// Inertia of link 1 about its centre of mass [kg·m²].
    pub i1: f64,
    /// Length of link 2 [m] (does not enter the dynamics; kept for geometry/URDF).
    pub l2: f64,
    /// Knee to centre of mass of link 2 [m].
    pub lc2: f64,
    /// Mass of link 2 [kg].
    pub m2: f64,
    /// Inertia of link 2 about its centre of mass [kg·m²].
    pub i2: f64,
    /// Viscous friction of the pivot [N·m·s/rad].
    pub viscous_pivot: f64,
    /// Viscous friction of the knee [N·m·s/rad].
    pub viscous_knee: f64,
    /// Coulomb friction of the pivot [N·m].
    pub coulomb_pivot: f64,
    /// Coulomb friction of the knee [N·m].
    pub coulomb_knee: f64,
}

impl LegParams {
    /// The base parameters β1…β9 of (3.85).
    pub fn beta(&self) -> Beta {
        Beta::from_column_slice(&[
            self.m1 * self.lc1 * self.lc1 + self.m2 * self.l1 * self.l1 + self.i1,
            self.m2 * self.lc2 * self.lc2 + self.i2,
            self.m2 * self.l1 * self.lc2,
            self.m1 * self.lc1 + self.m2 * self.l1,
            self.m2 * self.lc2,
            self.viscous_pivot,
            self.viscous_knee,
            self.coulomb_pivot,
            self.coulomb_knee,
        ])
    }
}

/// The leg model (thesis (3.86)–(3.90)); holds only the gravitational acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Gravitational acceleration g [m/s²].
    pub g: f64,
}

impl Leg {
    /// A leg under gravity `g`.
    pub fn new(g: f64) -> Self {
        Self { g }
    }
}

impl PlanarChain<2, N_BETA, 1> for Leg {
    fn mass_matrix(&self, b: &Beta, q: &Vector2<f64>) -> Matrix2<f64> {
        let c2 = q[1].cos();
        let d12 = b[1] + b[2] * c2;
        Matrix2::new(b[0] + b[1] + 2.0 * b[2] * c2, d12, d12, b[1])
    }

    fn coriolis(&self, b: &Beta, q: &Vector2<f64>, qd: &Vector2<f64>) -> Vector2<f64> {
        let s2 = q[1].sin();
        Vector2::new(
            -b[2] * s2 * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]),
            b[2] * s2 * qd[0] * qd[0],
        )
    }

    fn gravity(&self, b: &Beta, q: &Vector2<f64>) -> Vector2<f64> {
        let s1 = q[0].sin();
        let s12 = (q[0] + q[1]).sin();
        Vector2::new(
            b[3] * self.g * s1 + b[4] * self.g * s12,
            b[4] * self.g * s12,
        )
    }

    fn friction(&self, b: &Beta, qd: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            b[5] * qd[0] + b[7] * sign(qd[0]),
            b[6] * qd[1] + b[8] * sign(qd[1]),
        )
    }

    fn input_matrix(&self) -> SMatrix<f64, 2, 1> {
        SMatrix::<f64, 2, 1>::new(0.0, 1.0)
    }

    fn regressor(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        qdd: &Vector2<f64>,
    ) -> SMatrix<f64, 2, N_BETA> {
        let (s2, c2) = q[1].sin_cos();
        let g = self.g;
        let s1 = q[0].sin();
        let s12 = (q[0] + q[1]).sin();
        let mut z = SMatrix::<f64, 2, N_BETA>::zeros();
        // Pivot row (applied torque zero).
        z[(0, 0)] = qdd[0];
        z[(0, 1)] = qdd[0] + qdd[1];
        z[(0, 2)] = c2 * (2.0 * qdd[0] + qdd[1]) - s2 * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]);
        z[(0, 3)] = g * s1;
        z[(0, 4)] = g * s12;
        z[(0, 5)] = qd[0];
        z[(0, 7)] = sign(qd[0]);
        // Knee row (applied torque τ2).
        z[(1, 1)] = qdd[0] + qdd[1];
        z[(1, 2)] = c2 * qdd[0] + s2 * qd[0] * qd[0];
        z[(1, 4)] = g * s12;
        z[(1, 6)] = qd[1];
        z[(1, 8)] = sign(qd[1]);
        z
    }

    fn potential_energy(&self, b: &Beta, q: &Vector2<f64>) -> f64 {
        -self.g * (b[3] * q[0].cos() + b[4] * (q[0] + q[1]).cos())
    }
}
