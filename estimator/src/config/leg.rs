//! `[leg]` (physics): the two links' geometry, masses, inertias and joint friction.

use serde::{Deserialize, Serialize};

use super::error::{InvalidValue, non_negative, positive};
use crate::model::leg::LegParams;

/// Physical parameters of the leg (thesis table 3.4). Inertias are about each link's centre of mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LegConfig {
    /// Gravitational acceleration g.
    pub gravity_m_s2: f64,
    /// Length of link 1 (pivot to knee).
    pub l1_m: f64,
    /// Distance pivot → centre of mass of link 1.
    pub lc1_m: f64,
    /// Mass of link 1.
    pub m1_kg: f64,
    /// Inertia of link 1 about its centre of mass (axis parallel to the pivot).
    pub i1_kg_m2: f64,
    /// Length of link 2.
    pub l2_m: f64,
    /// Distance knee → centre of mass of link 2.
    pub lc2_m: f64,
    /// Mass of link 2.
    pub m2_kg: f64,
    /// Inertia of link 2 about its centre of mass.
    pub i2_kg_m2: f64,
    /// Viscous friction of the pivot (β6).
    pub viscous_pivot_nm_s_rad: f64,
    /// Viscous friction of the knee (β7).
    pub viscous_knee_nm_s_rad: f64,
    /// Coulomb friction of the pivot (β8), a torque.
    pub coulomb_pivot_nm: f64,
    /// Coulomb friction of the knee (β9), a torque.
    pub coulomb_knee_nm: f64,
}

impl Default for LegConfig {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.81,
            l1_m: 0.30,
            lc1_m: 0.14,
            m1_kg: 1.2,
            i1_kg_m2: 0.0095,
            l2_m: 0.28,
            lc2_m: 0.13,
            m2_kg: 0.8,
            i2_kg_m2: 0.0055,
            viscous_pivot_nm_s_rad: 0.002,
            viscous_knee_nm_s_rad: 0.03,
            coulomb_pivot_nm: 0.004,
            coulomb_knee_nm: 0.03,
        }
    }
}

impl LegConfig {
    /// Check `[leg]`: lengths and masses > 0, inertias and friction ≥ 0, the first centre of mass
    /// not implausibly far beyond its link.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        positive(&[
            ("leg.gravity_m_s2", self.gravity_m_s2),
            ("leg.l1_m", self.l1_m),
            ("leg.lc1_m", self.lc1_m),
            ("leg.m1_kg", self.m1_kg),
            ("leg.l2_m", self.l2_m),
            ("leg.lc2_m", self.lc2_m),
            ("leg.m2_kg", self.m2_kg),
        ])?;
        non_negative(&[
            ("leg.i1_kg_m2", self.i1_kg_m2),
            ("leg.i2_kg_m2", self.i2_kg_m2),
            ("leg.viscous_pivot_nm_s_rad", self.viscous_pivot_nm_s_rad),
            ("leg.viscous_knee_nm_s_rad", self.viscous_knee_nm_s_rad),
            ("leg.coulomb_pivot_nm", self.coulomb_pivot_nm),
            ("leg.coulomb_knee_nm", self.coulomb_knee_nm),
        ])?;
        if self.lc1_m > self.l1_m * 1.5 {
            return Err(InvalidValue::new(
                "leg.lc1_m",
                format!(
                    "{} m is implausibly far beyond l1_m = {} m",
                    self.lc1_m, self.l1_m
                ),
            ));
        }
        Ok(())
    }

    /// The physical parameters as a model parameter set.
    pub fn params(&self) -> LegParams {
        LegParams {
            l1: self.l1_m,
            lc1: self.lc1_m,
            m1: self.m1_kg,
            i1: self.i1_kg_m2,
            l2: self.l2_m,
            lc2: self.lc2_m,
            m2: self.m2_kg,
            i2: self.i2_kg_m2,
            viscous_pivot: self.viscous_pivot_nm_s_rad,
            viscous_knee: self.viscous_knee_nm_s_rad,
            coulomb_pivot: self.coulomb_pivot_nm,
            coulomb_knee: self.coulomb_knee_nm,
        }
    }
}
