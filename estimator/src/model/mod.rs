//! Planar kinematic chains whose equations of motion are linear in a parameter vector β:
//!
//! D(q, β) q̈ + C(q, q̇, β) q̇ + G(q, β) + F(q̇, β) = B u,  and  D q̈ + C q̇ + G + F = Z(q, q̇, q̈) β.
//!
//! [`leg::Leg`] is the two-link laboratory leg (thesis (3.85)–(3.90)); [`walker::Walker`] the 3-link
//! walker's swing phase (thesis (3.80)–(3.81)). Fixed-size nalgebra types keep every evaluation free of
//! heap allocation, so the same code can run inside the control cycle.

pub mod leg;
pub mod urdf;
pub mod walker;

use nalgebra::{SMatrix, SVector};

/// A planar chain with `N` degrees of freedom, `P` parameters and `U` actuator inputs, linear in its
/// parameters. The friction term uses `sign(q̇)` for Coulomb friction, as the estimators need; the
/// simulated bench substitutes its own regularized friction (see [`crate::bench`]).
pub trait PlanarChain<const N: usize, const P: usize, const U: usize> {
    /// Inertia matrix D(q).
    fn mass_matrix(&self, beta: &SVector<f64, P>, q: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    fn coriolis(
        &self,
        beta: &SVector<f64, P>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> SVector<f64, N>;
    /// Gravity torques G(q) = ∂V/∂q.
    fn gravity(&self, beta: &SVector<f64, P>, q: &SVector<f64, N>) -> SVector<f64, N>;
    /// Friction torques F(q̇) (viscous + Coulomb with sign()).
    fn friction(&self, beta: &SVector<f64, P>, qd: &SVector<f64, N>) -> SVector<f64, N>;
    /// Input matrix B mapping actuator torques u to generalized torques.
    fn input_matrix(&self) -> SMatrix<f64, N, U>;
    /// Regressor Z(q, q̇, q̈) with Z β = D q̈ + C q̇ + G + F.
    fn regressor(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SMatrix<f64, N, P>;
    /// Potential energy V(q), with G = ∂V/∂q.
    fn potential_energy(&self, beta: &SVector<f64, P>, q: &SVector<f64, N>) -> f64;

    /// Generalized torques needed for the motion (q, q̇, q̈): D q̈ + C q̇ + G + F.
    fn inverse_dynamics(
        &self,
        beta: &SVector<f64, P>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.mass_matrix(beta, q) * qdd
            + self.coriolis(beta, q, qd)
            + self.gravity(beta, q)
            + self.friction(beta, qd)
    }

    /// Accelerations under generalized torques `tau` with friction *excluded*:
    /// q̈ = D⁻¹ (τ − C q̇ − G). Returns `None` when D is not positive definite.
    fn acceleration(
        &self,
        beta: &SVector<f64, P>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        let rhs = tau - self.coriolis(beta, q, qd) - self.gravity(beta, q);
        self.mass_matrix(beta, q).cholesky().map(|c| c.solve(&rhs))
    }

    /// Forward dynamics with the model's own friction (sign()): q̈ = D⁻¹ (B u − C q̇ − G − F).
    fn forward_dynamics(
        &self,
        beta: &SVector<f64, P>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        u: &SVector<f64, U>,
    ) -> Option<SVector<f64, N>> {
        let tau = self.input_matrix() * u - self.friction(beta, qd);
        self.acceleration(beta, q, qd, &tau)
    }

    /// Kinetic energy ½ q̇ᵀ D q̇.
    fn kinetic_energy(
        &self,
        beta: &SVector<f64, P>,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> f64 {
        0.5 * (qd.transpose() * self.mass_matrix(beta, q) * qd)[(0, 0)]
    }
}

/// Sign with sign(0) = 0, as used in the Coulomb friction of (3.89).
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}
