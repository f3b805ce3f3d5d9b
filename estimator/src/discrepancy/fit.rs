//! Fitting a model — the baseline plus a list of effects — with the latent-q1 ML, and evaluating a
//! fitted model on held-out data.

use serde::{Deserialize, Serialize};

use super::json::null_as_nan;
use super::library::{Candidate, ColumnContext, EffectId};
use crate::identify::latent::{
    ExtraColumns, LatentFit, LatentSettings, LatentStart, NR, ml_latent_extended, residuals,
};
use crate::identify::{IdentifyError, Prepared};
use crate::model::leg::{Beta, N_BETA};

/// Globals before the effect parameters: β1…β9 and the (unused, fixed at 0) built-in gyro bias.
pub const THETA0: usize = N_BETA + 1;

/// A model fitted on the identification data.
#[derive(Debug, Clone)]
pub struct ModelFit {
    /// The effects of the model, in column order.
    pub effects: Vec<Candidate>,
    /// Number of linear parameters of each effect.
    pub widths: Vec<usize>,
    /// The latent ML result (globals: β, 0, θ…).
    pub fit: LatentFit,
    /// β at which β-dependent columns were formed.
    pub beta_lin: Beta,
}

impl ModelFit {
    /// θ of effect `i`.
    pub fn theta(&self, i: usize) -> &[f64] {
        let start = THETA0 + self.widths[..i].iter().sum::<usize>();
        &self.fit.globals[start..start + self.widths[i]]
    }

    /// σ(θ) of effect `i`, from the robust covariance of the fit
    /// ([`LatentFit::robust_covariance`](crate::identify::latent::LatentFit::robust_covariance)):
    /// a θ is significant only if it stands out of the spread of what it explains across the
    /// session, not only out of the sensor noise.
    pub fn theta_sigma(&self, i: usize) -> Vec<f64> {
        let ng = self.fit.globals.len();
        let start = THETA0 + self.widths[..i].iter().sum::<usize>();
        (start..start + self.widths[i])
            .map(|j| self.fit.robust_covariance[j * ng + j].max(0.0).sqrt())
            .collect()
    }

    /// Collinearity of effect `i` with the rest of the model: the largest R² of one of its
    /// parameters regressed on all other globals in the Fisher metric, 1 − 1/(I_jj·C_jj).
    pub fn collinearity(&self, i: usize) -> f64 {
        let ng = self.fit.globals.len();
        let start = THETA0 + self.widths[..i].iter().sum::<usize>();
        (start..start + self.widths[i])
            .map(|j| {
                let vif = self.fit.information[j * ng + j] * self.fit.covariance[j * ng + j];
                if vif.is_finite() && vif >= 1.0 {
                    1.0 - 1.0 / vif
                } else if vif.is_finite() {
                    0.0
                } else {
                    1.0
                }
            })
            .fold(0.0, f64::max)
    }

    /// β̂.
    pub fn beta(&self) -> Beta {
        self.fit.estimate.beta
    }

    /// σ(β̂), from the robust covariance of the fit (as [`Self::theta_sigma`]); NaN where the
    /// variance is not a non-negative number.
    pub fn beta_sigma(&self) -> Beta {
        let ng = self.fit.globals.len();
        Beta::from_fn(|j, _| {
            let v = self.fit.robust_covariance[j * ng + j];
            if v >= 0.0 { v.sqrt() } else { f64::NAN }
        })
    }
}

/// Build the extra columns of a list of effects.
pub fn build_columns(
    ctx: &ColumnContext<'_>,
    effects: &[Candidate],
) -> Result<(ExtraColumns, Vec<usize>), IdentifyError> {
    let mut cols = Vec::new();
    let mut widths = Vec::new();
    for e in effects {
        let c = ctx.columns(e);
        widths.push(c.len());
        cols.extend(c);
    }
    Ok((ExtraColumns::from_columns(&cols, ctx.p.len())?, widths))
}

/// `effects` fitted on `p` from `start` (linearized at its β), then once more with the β-dependent
/// columns re-linearized at the new β, so the model is self-consistent.
pub fn refit_relinearized(
    p: &Prepared,
    settings: &LatentSettings,
    effects: &[Candidate],
    start: &ModelFit,
) -> Result<ModelFit, IdentifyError> {
    let first = fit_model(p, settings, effects, start.beta(), Some(start))?;
    fit_model(p, settings, effects, first.beta(), Some(&first))
}

/// Fit β, the latent q1 and the effects' θ on `p`, starting from `start` (a previous fit of a
/// prefix of `effects`, whose θ are kept as starting values; new θ start at 0).
pub fn fit_model(
    p: &Prepared,
    settings: &LatentSettings,
    effects: &[Candidate],
    beta_lin: Beta,
    start: Option<&ModelFit>,
) -> Result<ModelFit, IdentifyError> {
    let ctx = ColumnContext::new(p, beta_lin);
    let (extra, widths) = build_columns(&ctx, effects)?;
    let ng = THETA0 + extra.m;
    let mut flags = vec![true; ng];
    flags[N_BETA] = false;
    let st = start.map(|s| {
        let mut g = s.fit.globals.clone();
        g.truncate(ng);
        LatentStart {
            q1: s.fit.q1.clone(),
            globals: g,
        }
    });
    let fit = ml_latent_extended(p, settings, &extra, &flags, st.as_ref(), None)?;
    Ok(ModelFit {
        effects: effects.to_vec(),
        widths,
        fit,
        beta_lin,
    })
}

/// A fitted model scored on other data: only the latent q1 is re-estimated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// Σ r² per residual group (gyro, a_x, a_y, pivot, knee), raw units.
    #[serde(deserialize_with = "null_as_nan")]
    pub group_sse: [f64; NR],
    /// Σ w r² per group (χ² contributions, w = 1/σ² of the identification session's noise levels).
    #[serde(deserialize_with = "null_as_nan")]
    pub group_chi2: [f64; NR],
    /// Residual samples per group.
    pub samples: usize,
}

impl HeldOut {
    /// Total χ² over the groups.
    pub fn chi2(&self) -> f64 {
        self.group_chi2.iter().sum()
    }

    /// The gap between model and measurement per residual group: this held-out χ² in excess of
    /// the noise floor `floor` (see [`held_out_floor`]), scaled to this score's sample count. A
    /// model that generalizes leaves only what refitting its parameters on the held-out data
    /// would remove, a few χ² per parameter; what a missing effect adds is gap.
    pub fn gap(&self, floor: &HeldOut) -> [f64; NR] {
        let scale = self.samples as f64 / floor.samples.max(1) as f64;
        std::array::from_fn(|g| self.group_chi2[g] - scale * floor.group_chi2[g])
    }
}

/// The noise floor of the held-out gap: what a model's form reaches on the held-out data itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOutFloor {
    /// The form's χ² on the held-out data with every parameter refitted there.
    pub held: HeldOut,
    /// Parameters refitted (β and θ; the latent q1 is re-estimated in every held-out score).
    pub parameters: usize,
}

impl HeldOutFloor {
    /// The smallest total gap that counts as one: the BIC penalty k·ln n of the refitted
    /// parameters. Below it, the held-out data do not ask for other parameters than the
    /// identification data gave.
    pub fn penalty(&self) -> f64 {
        self.parameters as f64 * (self.held.samples.max(2) as f64).ln()
    }
}

/// `model`'s form — its effects, their grid settings and its friction law — with β and θ refitted
/// on `pv` (starting from the model's values, with the model's weights, so the χ² share one scale).
///
/// This is the floor of the held-out gap, taken from the held-out part itself: when the two parts
/// of a session differ (a transient in one, other amplitudes, another noise level), the model's
/// in-sample χ² per sample says nothing about the held-out part's, and a floor taken from it can
/// leave the gap far negative. The refit reaches at most the held-out χ² of the fixed model, so
/// the total gap of that model is ≥ 0.
pub fn held_out_floor(
    pv: &Prepared,
    settings: &LatentSettings,
    model: &ModelFit,
) -> Result<HeldOutFloor, IdentifyError> {
    let mut flags = vec![true; model.fit.globals.len()];
    flags[N_BETA] = false;
    Ok(HeldOutFloor {
        held: score_on(pv, settings, model, &flags)?,
        parameters: flags.iter().filter(|f| **f).count(),
    })
}

/// `model` fitted on `pv` from the model's values with the globals of `estimate` free, the latent
/// q1 re-estimated, with the model's weights.
fn score_on(
    pv: &Prepared,
    settings: &LatentSettings,
    model: &ModelFit,
    estimate: &[bool],
) -> Result<HeldOut, IdentifyError> {
    let ctx = ColumnContext::new(pv, model.beta_lin);
    let (extra, _) = build_columns(&ctx, &model.effects)?;
    let st = LatentStart {
        q1: imu_angle(pv),
        globals: model.fit.globals.clone(),
    };
    // The identification weights, so held-out and in-sample χ² share one scale.
    let fit = ml_latent_extended(
        pv,
        settings,
        &extra,
        estimate,
        Some(&st),
        Some(model.fit.weights),
    )?;
    Ok(HeldOut {
        group_sse: fit.group_sse,
        // The stick band's share of the likelihood belongs to the knee row.
        group_chi2: std::array::from_fn(|g| {
            fit.group_sse[g] * fit.weights[g]
                + if g == NR - 1 {
                    2.0 * fit.stick_penalty
                } else {
                    0.0
                }
        }),
        samples: fit.samples,
    })
}

/// The pivot angle from the accelerometer's direction: the latent q1's starting value.
fn imu_angle(pv: &Prepared) -> Vec<f64> {
    pv.s1_imu
        .iter()
        .zip(&pv.c1_imu)
        .map(|(s, c)| s.atan2(*c))
        .collect()
}

/// Score `model` on the held-out data `pv`: the model's β and θ fixed, q1 re-fitted.
pub fn held_out(
    pv: &Prepared,
    settings: &LatentSettings,
    model: &ModelFit,
) -> Result<HeldOut, IdentifyError> {
    score_on(pv, settings, model, &vec![false; model.fit.globals.len()])
}

/// Per-sample residuals of a fitted model on its own data.
pub fn model_residuals(p: &Prepared, model: &ModelFit) -> Result<Vec<[f64; NR]>, IdentifyError> {
    let ctx = ColumnContext::new(p, model.beta_lin);
    let (extra, _) = build_columns(&ctx, &model.effects)?;
    residuals(p, &extra, &model.fit.q1, &model.fit.globals)
}

/// Whether `effects` already holds `e`.
pub fn contains(effects: &[Candidate], e: EffectId) -> bool {
    effects.iter().any(|c| c.effect == e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RigConfig;
    use crate::discrepancy::study::prep_for;
    use crate::identify::Dataset;
    use crate::identify::dataset::simulate_session;

    fn session(seconds: f64, seed: u64) -> Prepared {
        let rig = RigConfig::default();
        let rows = simulate_session(&rig, seconds, seed, true).unwrap();
        Prepared::new(&Dataset::from_rows(&rows, &rig).unwrap(), &prep_for(&rig)).unwrap()
    }

    fn settings() -> LatentSettings {
        LatentSettings {
            gyro_bias: false,
            ..LatentSettings::default()
        }
    }

    #[test]
    fn extra_columns_recover_offsets_added_to_the_data() {
        // Offsets added to the data directly (not by the bench): the columns and the extended
        // solver must find them within 4 σ.
        let mut p = session(10.0, 3);
        for t in p.tau2.iter_mut() {
            *t += 0.05;
        }
        for g in p.gz.iter_mut() {
            *g += 0.01;
        }
        let s = settings();
        let base = fit_model(&p, &s, &[], Beta::zeros(), None).unwrap();
        let effects = [
            Candidate {
                effect: EffectId::CurrentOffset,
                setting: None,
            },
            Candidate {
                effect: EffectId::GyroBias,
                setting: None,
            },
        ];
        let m = fit_model(&p, &s, &effects, base.beta(), Some(&base)).unwrap();
        for (i, truth) in [(0, 0.05), (1, 0.01)] {
            let (v, sd) = (m.theta(i)[0], m.theta_sigma(i)[0]);
            assert!(
                sd > 0.0 && (v - truth).abs() < 4.0 * sd,
                "θ{i} = {v} ± {sd}"
            );
        }
        let gain = 2.0 * (base.fit.cost() - m.fit.cost());
        assert!(gain > 1000.0, "χ² gain {gain} of the two columns");
    }

    #[test]
    fn in_the_stick_band_a_torque_row_keeps_only_the_excess_over_the_coulomb_level() {
        use crate::identify::latent::{band_sample_cost, knee_coulomb_column, residuals};
        use crate::identify::regressor::coulomb;
        let p = session(8.0, 6);
        let s = settings();
        let base = fit_model(&p, &s, &[], Beta::zeros(), None).unwrap();
        let band = 0.05;
        let pb = p.with_stick_band(band);
        let m = fit_model(&pb, &s, &[], base.beta(), Some(&base)).unwrap();
        let (q, g) = (&m.fit.q1, &m.fit.globals);
        let none = ExtraColumns::none();
        let knee_shape = knee_coulomb_column(&p);
        // The same trajectory and globals scored without the band and with it.
        let plain = residuals(&p, &none, q, g).unwrap();
        let stuck = residuals(&pb, &none, q, g).unwrap();
        let w = m.fit.weights;
        let (mut in_band, mut free, mut penalty) = (0, 0, 0.0);
        for k in 1..p.len() - 1 {
            let (rp, rs) = (plain[k - 1], stuck[k - 1]);
            for row in 0..3 {
                assert_eq!(rp[row], rs[row], "sensor row {row} at {k}");
            }
            let v1 = (q[k + 1] - q[k - 1]) / (2.0 * p.ts);
            for (row, col, vel, shape) in [
                (3, 7, p.qd1_imu[k], coulomb(v1, p.pivot_vs())),
                (4, 8, p.qd2_w[k], knee_shape[k]),
            ] {
                if vel.abs() >= band {
                    assert_eq!(rp[row], rs[row], "row {row} out of the band at {k}");
                    continue;
                }
                in_band += 1;
                // What the friction must hold, and the excess over ±F_c that is left.
                let held = rp[row] + shape * g[col];
                let excess = held.signum() * (held.abs() - g[col]).max(0.0);
                assert!(
                    (rs[row] - excess).abs() <= 1e-9 * (1.0 + held.abs()),
                    "row {row} at {k}: {} for an excess {excess}",
                    rs[row]
                );
                free += usize::from(excess == 0.0);
                penalty += band_sample_cost(held, g[col], 1.0 / w[row].sqrt())
                    - 0.5 * w[row] * rs[row] * rs[row];
            }
        }
        assert!(
            in_band > 200 && free > 0 && free < in_band,
            "{in_band} in the band, {free} free"
        );
        assert_eq!((m.fit.stick_samples, m.fit.stick_free), (in_band, free));
        assert!((m.fit.stick_penalty - penalty).abs() <= 1e-6 * penalty.abs().max(1.0));
        assert!(
            (m.fit.cost() - m.fit.estimate.cost - penalty).abs() <= 1e-6 * penalty.abs().max(1.0)
        );
    }

    #[test]
    fn a_friction_law_without_a_stick_phase_is_not_given_a_stick_band() {
        // The bench's friction is tanh(q̇/v_s) with no stick phase: every band of the family frees
        // samples the law explains to within the noise, and must pay more than it gains.
        let p = session(10.0, 7);
        let s = settings();
        let base = fit_model(&p, &s, &[], Beta::zeros(), None).unwrap();
        for band in &crate::discrepancy::friction::STICK_BANDS_RAD_S[1..] {
            let m =
                fit_model(&p.with_stick_band(*band), &s, &[], base.beta(), Some(&base)).unwrap();
            assert!(m.fit.stick_free > 0, "band {band} freed nothing");
            assert!(
                m.fit.cost() > base.fit.cost(),
                "band {band}: {} against {} without",
                m.fit.cost(),
                base.fit.cost()
            );
        }
    }

    #[test]
    fn held_out_scoring_keeps_the_model_fixed() {
        let p = session(8.0, 4);
        let pv = session(6.0, 5);
        let s = settings();
        let m = fit_model(&p, &s, &[], Beta::zeros(), None).unwrap();
        let h = held_out(&pv, &s, &m).unwrap();
        // Re-scoring twice gives the same χ²; β did not move (no global is estimated).
        let h2 = held_out(&pv, &s, &m).unwrap();
        assert_eq!(h.group_chi2, h2.group_chi2);
        assert!(h.chi2().is_finite() && h.samples > 1000);
        // A model fitted on the data scored on itself: held-out χ² ≈ in-sample χ² (same q1 freedom).
        let own = held_out(&p, &s, &m).unwrap();
        let rel = (own.chi2() - 2.0 * m.fit.cost()).abs() / (2.0 * m.fit.cost());
        assert!(rel < 1e-3, "self-scored χ² differs by {rel}");
    }
}
