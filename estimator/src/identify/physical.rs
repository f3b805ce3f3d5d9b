//! From the base parameters β1…β9 of (3.85) back to physical link parameters (masses, centres of
//! mass, inertias, friction), e.g. for a URDF export.
//!
//! β does not determine every physical parameter. Written per link with the inertias about the
//! joints, J1 = I1 + m1·lc1² and J2 = I2 + m2·lc2²:
//!
//! * β5 = m2·lc2 and β2 = J2 describe link 2 alone;
//! * β3 = l1·β5 repeats β5 (it is the geometric check `implied_l1_m` of the consistency test);
//! * β4 = m1·lc1 + m2·l1 and β1 = J1 + m2·l1² mix link 1 with link 2's mass carried at the knee.
//!
//! That is four independent equations for the link quantities, while a URDF needs six (m, lc, I per
//! link). m2 enters only through m2·l1 and m2·l1², so it cannot be separated from link 1, and m1
//! cannot be separated from lc1. The conversion therefore takes the geometry l1, l2 and both masses
//! m1, m2 as known (from the rig file: measured with a ruler and a scale) and solves for the rest:
//!
//! * lc2 = β5 / m2,  I2 = β2 − m2·lc2² = β2 − β5² / m2,
//! * lc1 = (β4 − m2·l1) / m1,  I1 = β1 − m2·l1² − m1·lc1²,
//! * viscous and Coulomb friction of pivot and knee = β6, β7, β8, β9.
//!
//! β3 is not used (its information duplicates β5 for a known l1). Whatever masses are assumed, the
//! result maps back to the same β1, β2, β4, β5 … β9 (and to β3 = l1·β5): the dynamics are unchanged,
//! only the split between the indistinguishable parameters depends on the assumption.

use crate::model::leg::{Beta, LegParams};

/// The physical quantities β cannot determine, taken as known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownGeometry {
    /// Length of link 1, pivot to knee [m].
    pub l1: f64,
    /// Length of link 2 [m] (only carried into the result).
    pub l2: f64,
    /// Mass of link 1 [kg].
    pub m1: f64,
    /// Mass of link 2 [kg].
    pub m2: f64,
}

impl KnownGeometry {
    /// The known quantities of a full parameter set (e.g. the rig file's `leg` section).
    pub fn from_params(p: &LegParams) -> Self {
        Self {
            l1: p.l1,
            l2: p.l2,
            m1: p.m1,
            m2: p.m2,
        }
    }
}

/// Why β could not be turned into physical parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicalError {
    /// A known quantity is not a positive finite number.
    #[error("known {name} must be positive and finite, got {value}")]
    BadKnown {
        /// Which quantity.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// β contains a non-finite entry.
    #[error("β{index} is not finite")]
    NonFinite {
        /// 1-based index of the entry.
        index: usize,
    },
    /// An inertia about a centre of mass came out non-positive: β and the assumed masses or l1
    /// are incompatible.
    #[error(
        "inertia of link {link} about its centre of mass comes out {value:e} kg·m² (≤ 0) with the assumed masses and l1"
    )]
    NonPositiveInertia {
        /// Link number (1 or 2).
        link: u8,
        /// The value obtained.
        value: f64,
    },
}

/// Physical parameters implied by `beta` under the known geometry and masses (formulas in the
/// module documentation). Friction is copied from β6…β9 whatever its sign.
pub fn physical_from_beta(beta: &Beta, known: &KnownGeometry) -> Result<LegParams, PhysicalError> {
    for (name, value) in [
        ("l1", known.l1),
        ("l2", known.l2),
        ("m1", known.m1),
        ("m2", known.m2),
    ] {
        if !(value > 0.0 && value.is_finite()) {
            return Err(PhysicalError::BadKnown { name, value });
        }
    }
    if let Some(i) = beta.iter().position(|x| !x.is_finite()) {
        return Err(PhysicalError::NonFinite { index: i + 1 });
    }
    let KnownGeometry { l1, l2, m1, m2 } = *known;
    let lc2 = beta[4] / m2;
    let i2 = beta[1] - m2 * lc2 * lc2;
    let lc1 = (beta[3] - m2 * l1) / m1;
    let i1 = beta[0] - m2 * l1 * l1 - m1 * lc1 * lc1;
    // Link 2 first: its quantities do not depend on link 1's.
    for (link, value) in [(2, i2), (1, i1)] {
        if !(value > 0.0) {
            return Err(PhysicalError::NonPositiveInertia { link, value });
        }
    }
    Ok(LegParams {
        l1,
        lc1,
        m1,
        i1,
        l2,
        lc2,
        m2,
        i2,
        viscous_pivot: beta[5],
        viscous_knee: beta[6],
        coulomb_pivot: beta[7],
        coulomb_knee: beta[8],
    })
}

/// First-order standard deviations of (lc1, I1, lc2, I2) from the standard deviations of β, treating
/// the β̂ errors as independent (the estimators report no covariance) and the known quantities as
/// exact: σ(lc2) = σ5/m2, σ(I2)² = σ2² + (2 lc2 σ5)², σ(lc1) = σ4/m1, σ(I1)² = σ1² + (2 lc1 σ4)².
pub fn physical_sigma(p: &LegParams, sigma: &Beta) -> [f64; 4] {
    [
        sigma[3] / p.m1,
        (sigma[0].powi(2) + (2.0 * p.lc1 * sigma[3]).powi(2)).sqrt(),
        sigma[4] / p.m2,
        (sigma[1].powi(2) + (2.0 * p.lc2 * sigma[4]).powi(2)).sqrt(),
    ]
}

/// How a β contradicts the known masses and lengths, or `None` if it does not, with each bound
/// widened by `k` standard deviations (first-order, [`physical_sigma`]).
///
/// An inertia about a centre of mass is never negative (I1, I2 ≥ 0, the parallel-axis theorem with
/// the known masses); and a leg's links are taken to have their centres of mass within their lengths
/// of their joints (|lc1| ≤ l1, |lc2| ≤ l2), true of a leg unless a link carries mass beyond a joint. A
/// β that breaks one by more than `k`σ describes no such leg of these masses and lengths, whatever
/// its fit to the data. A bound whose σ does not come out finite is not judged.
pub fn contradiction(beta: &Beta, sigma: &Beta, known: &KnownGeometry, k: f64) -> Option<String> {
    let KnownGeometry { l1, l2, m1, m2 } = *known;
    if beta.iter().any(|x| !x.is_finite()) || [l1, l2, m1, m2].iter().any(|x| !(*x > 0.0)) {
        return None;
    }
    let lc2 = beta[4] / m2;
    let lc1 = (beta[3] - m2 * l1) / m1;
    let p = LegParams {
        l1,
        lc1,
        m1,
        i1: beta[0] - m2 * l1 * l1 - m1 * lc1 * lc1,
        l2,
        lc2,
        m2,
        i2: beta[1] - m2 * lc2 * lc2,
        viscous_pivot: beta[5],
        viscous_knee: beta[6],
        coulomb_pivot: beta[7],
        coulomb_knee: beta[8],
    };
    // A bound whose σ is unknown (a non-finite propagated σ) is not judged.
    let s = physical_sigma(&p, sigma);
    let mut found = Vec::new();
    for (link, i, si) in [(1, p.i1, s[1]), (2, p.i2, s[3])] {
        if si.is_finite() && i + k * si < 0.0 {
            found.push(format!(
                "link {link}'s inertia about its centre of mass comes out {i:.3e} kg·m² (σ {si:.1e})"
            ));
        }
    }
    for (link, lc, si, l) in [(1, lc1, s[0], l1), (2, lc2, s[2], l2)] {
        if si.is_finite() && lc.abs() - k * si > l {
            found.push(format!(
                "link {link}'s centre of mass comes out {lc:.3} m from its joint (σ {si:.1e}), \
                 beyond the link's length {l:.4} m"
            ));
        }
    }
    (!found.is_empty()).then(|| {
        format!(
            "β describes no leg of the rig's masses and lengths (m1 = {m1:.4} kg, m2 = {m2:.4} kg, \
             l1 = {l1:.4} m, l2 = {l2:.4} m): {}",
            found.join("; ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RigConfig;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    #[test]
    fn physical_to_beta_to_physical_round_trips() {
        let p = RigConfig::default().leg.params();
        let back =
            physical_from_beta(&p.beta(), &KnownGeometry::from_params(&p)).expect("physical");
        for (a, b, name) in [
            (back.lc1, p.lc1, "lc1"),
            (back.i1, p.i1, "I1"),
            (back.lc2, p.lc2, "lc2"),
            (back.i2, p.i2, "I2"),
            (back.viscous_pivot, p.viscous_pivot, "b6"),
            (back.viscous_knee, p.viscous_knee, "b7"),
            (back.coulomb_pivot, p.coulomb_pivot, "b8"),
            (back.coulomb_knee, p.coulomb_knee, "b9"),
        ] {
            assert!(rel(a, b) < 1e-12, "{name}: {a} vs {b}");
        }
        assert_eq!(
            (back.l1, back.l2, back.m1, back.m2),
            (p.l1, p.l2, p.m1, p.m2)
        );
    }

    #[test]
    fn wrong_masses_keep_the_dynamics() {
        // β → physical with masses 20 % off → β again: β is reproduced, only the split changes.
        let p = RigConfig::default().leg.params();
        let beta = p.beta();
        let known = KnownGeometry {
            m1: 1.2 * p.m1,
            m2: 0.8 * p.m2,
            ..KnownGeometry::from_params(&p)
        };
        let q = physical_from_beta(&beta, &known).expect("physical");
        assert!(rel(q.lc2, p.lc2) > 0.1, "the split must depend on m2");
        let b2 = q.beta();
        for i in 0..9 {
            assert!(
                rel(b2[i], beta[i]) < 1e-12,
                "β{}: {} vs {}",
                i + 1,
                b2[i],
                beta[i]
            );
        }
    }

    #[test]
    fn a_leg_of_the_rig_contradicts_nothing_and_a_leg_without_gravity_does() {
        let p = RigConfig::default().leg.params();
        let known = KnownGeometry::from_params(&p);
        let beta = p.beta();
        let sigma = beta.map(|b| 0.01 * b.abs());
        assert_eq!(contradiction(&beta, &sigma, &known, 3.0), None);
        // Gravity's share taken away (β4, β5 near zero, as when a knee "spring" replaces the
        // gravity torque): link 1's centre of mass would sit beyond the pivot, and I1 < 0.
        let mut gone = beta;
        gone[3] *= 0.01;
        gone[4] *= 0.01;
        gone[0] *= 0.1;
        let why = contradiction(&gone, &sigma, &known, 3.0).expect("contradicts the rig");
        assert!(why.contains("link 1's inertia"), "{why}");
        // Within the slack it is not reported: the same β with σ as large as the values.
        let huge = gone.map(|b| 10.0 * b.abs() + 1.0);
        assert_eq!(contradiction(&gone, &huge, &known, 3.0), None);
        // A centre of mass beyond the link: β5 = m2·2·l2 with I2 kept positive by a large β2.
        let mut long = beta;
        long[4] = p.m2 * 2.0 * p.l2;
        long[1] = p.m2 * (2.0 * p.l2).powi(2) + 0.01;
        let why = contradiction(&long, &sigma, &known, 3.0).expect("contradicts the rig");
        assert!(why.contains("link 2's centre of mass"), "{why}");
    }

    #[test]
    fn incompatible_masses_are_reported() {
        let p = RigConfig::default().leg.params();
        // A much lighter link 2 needs lc2 = β5/m2 so long that I2 = β2 − β5²/m2 turns negative.
        let known = KnownGeometry {
            m2: 0.1 * p.m2,
            ..KnownGeometry::from_params(&p)
        };
        match physical_from_beta(&p.beta(), &known) {
            Err(PhysicalError::NonPositiveInertia { link: 2, value }) => assert!(value < 0.0),
            other => panic!("expected a non-positive I2, got {other:?}"),
        }
        let bad = KnownGeometry {
            m1: 0.0,
            ..KnownGeometry::from_params(&p)
        };
        assert!(matches!(
            physical_from_beta(&p.beta(), &bad),
            Err(PhysicalError::BadKnown { name: "m1", .. })
        ));
        let mut nan = p.beta();
        nan[6] = f64::NAN;
        assert_eq!(
            physical_from_beta(&nan, &KnownGeometry::from_params(&p)),
            Err(PhysicalError::NonFinite { index: 7 })
        );
    }

    #[test]
    fn sigma_propagation_matches_finite_differences() {
        let p = RigConfig::default().leg.params();
        let known = KnownGeometry::from_params(&p);
        let beta = p.beta();
        let h = 1e-7;
        // One β at a time: the propagated σ for a unit σ_i equals |∂(phys)/∂β_i|.
        for i in 0..5 {
            let mut sigma = Beta::zeros();
            sigma[i] = 1.0;
            let s = physical_sigma(&p, &sigma);
            let mut bp = beta;
            bp[i] += h;
            let q = physical_from_beta(&bp, &known).expect("physical");
            let d = [
                (q.lc1 - p.lc1) / h,
                (q.i1 - p.i1) / h,
                (q.lc2 - p.lc2) / h,
                (q.i2 - p.i2) / h,
            ];
            for j in 0..4 {
                assert!(
                    (s[j] - d[j].abs()).abs() < 1e-5 * (1.0 + d[j].abs()),
                    "β{} → quantity {j}: {} vs {}",
                    i + 1,
                    s[j],
                    d[j]
                );
            }
        }
    }
}
