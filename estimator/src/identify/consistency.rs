//! Physical consistency of an identified β.
//!
//! D(q2) of (3.86) is positive definite iff β2 > 0 and det D = β1 β2 − β3² cos² q2 > 0, so it is
//! checked over the visited knee range. The base parameters map back to physical quantities only if
//! β1, β2 > 0 (inertias about the pivot/knee), β4, β5 ≥ 0 (first mass moments of a hanging leg),
//! friction β6…β9 ≥ 0; and β3/β5 = l1 (link 1's length) is a geometric check.

use serde::Serialize;

use super::prepare::Prepared;
use crate::model::leg::Beta;

/// Outcome of the consistency check.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Consistency {
    /// D positive definite at every visited knee angle.
    pub d_positive_definite: bool,
    /// Smallest det D over the visited knee angles [kg²·m⁴].
    pub min_det_d: f64,
    /// β1 > 0 and β2 > 0.
    pub inertias_positive: bool,
    /// β4 ≥ 0 and β5 ≥ 0.
    pub mass_moments_nonnegative: bool,
    /// β6…β9 ≥ 0.
    pub friction_nonnegative: bool,
    /// β3/β5, which equals l1 for a physical leg [m] (NaN if β5 = 0).
    pub implied_l1_m: f64,
    /// All checks pass.
    pub consistent: bool,
}

impl Consistency {
    /// Check `beta` over the knee angles visited in `data`.
    pub fn check(beta: &Beta, data: &Prepared) -> Self {
        let b = beta;
        let max_c2sq = data
            .q2
            .iter()
            .map(|q| q.cos().powi(2))
            .fold(0.0f64, f64::max);
        // det D is smallest where cos² q2 is largest.
        let min_det_d = b[0] * b[1] - b[2] * b[2] * max_c2sq;
        let d_positive_definite = b[1] > 0.0 && min_det_d > 0.0;
        let inertias_positive = b[0] > 0.0 && b[1] > 0.0;
        let mass_moments_nonnegative = b[3] >= 0.0 && b[4] >= 0.0;
        let friction_nonnegative = (5..9).all(|i| b[i] >= 0.0);
        let implied_l1_m = if b[4] != 0.0 { b[2] / b[4] } else { f64::NAN };
        Self {
            d_positive_definite,
            min_det_d,
            inertias_positive,
            mass_moments_nonnegative,
            friction_nonnegative,
            implied_l1_m,
            consistent: d_positive_definite
                && inertias_positive
                && mass_moments_nonnegative
                && friction_nonnegative,
        }
    }
}
