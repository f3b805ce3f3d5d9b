//! Evidence for one candidate effect added to a fitted model: information criteria, held-out
//! improvement, a block bootstrap of the likelihood gain, parameter uncertainty, physical
//! plausibility and collinearity.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::calibration::threshold;
use super::fit::{HeldOut, HeldOutFloor, ModelFit};
use super::json::null_as_nan;
use super::library::{Candidate, EffectId};
use crate::identify::latent::NR;

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name with unit suffix.
    pub name: String,
    /// Value.
    #[serde(deserialize_with = "null_as_nan")]
    pub value: f64,
    /// Standard deviation (robust block sandwich, q1 marginalized; `identify::latent`).
    #[serde(deserialize_with = "null_as_nan")]
    pub sigma: f64,
    /// 100·σ/|value|.
    #[serde(deserialize_with = "null_as_nan")]
    pub rel_sigma_percent: f64,
}

/// Evidence for one candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateScore {
    /// Effect id.
    pub effect: EffectId,
    /// Physical name.
    pub name: String,
    /// Whether it is a named effect (false: generic detector).
    pub named: bool,
    /// Grid-searched shape parameter and its selected value.
    #[serde(deserialize_with = "null_as_nan")]
    pub grid: Option<(String, f64)>,
    /// Linear parameters θ (and derived physical ones, e.g. cogging amplitude and period).
    pub parameters: Vec<Parameter>,
    /// Parameters counted by the criteria (linear + grid-searched).
    pub k: usize,
    /// χ² decrease on the identification data (2 × cost decrease).
    #[serde(deserialize_with = "null_as_nan")]
    pub delta_chi2: f64,
    /// ΔBIC = Δχ² − k ln n (positive favours the effect).
    #[serde(deserialize_with = "null_as_nan")]
    pub delta_bic: f64,
    /// ΔAICc = Δχ² − 2k − 2k(k+1)/(n−k−1).
    #[serde(deserialize_with = "null_as_nan")]
    pub delta_aicc: f64,
    /// Threshold on ΔBIC for significance (calibrated on sessions without hidden effects).
    #[serde(deserialize_with = "null_as_nan")]
    pub threshold: f64,
    /// Held-out χ² decrease (positive: the effect predicts the held-out data better).
    #[serde(deserialize_with = "null_as_nan")]
    pub heldout_delta_chi2: f64,
    /// Fraction of the current model's held-out gap the effect removes (gap measured against the
    /// candidate model's form refitted on the held-out data; 1 = all, negative = worse).
    #[serde(deserialize_with = "null_as_nan")]
    pub heldout_gain: f64,
    /// Block-bootstrap probability that ΔBIC exceeds the threshold.
    #[serde(deserialize_with = "null_as_nan")]
    pub bootstrap_inclusion: f64,
    /// Largest R² of an effect parameter on the other globals (Fisher metric).
    #[serde(deserialize_with = "null_as_nan")]
    pub collinearity: f64,
    /// Largest |value|/σ of the effect's main parameter(s).
    #[serde(deserialize_with = "null_as_nan")]
    pub z: f64,
    /// Physically plausible values (and significant main parameter).
    pub plausible: bool,
    /// Why not plausible (empty when plausible).
    pub plausibility_note: String,
    /// ΔBIC above threshold, better on held-out data, and (named effects) plausible.
    pub significant: bool,
    /// The Coulomb width [rad/s] the candidate was scored at when the width was re-optimized with
    /// it (the leading candidates when the width is chosen from the session); None: the model's.
    #[serde(default)]
    pub coulomb_vs_rad_s: Option<f64>,
    /// For the best supported named candidate: [`preference_z`] over the runner-up supported named
    /// one (None for the others, or when there is no runner-up).
    #[serde(default, deserialize_with = "null_as_nan")]
    pub preference_z: Option<f64>,
}

/// Samples per bootstrap block (0.5 s at 1 kHz).
const BLOCK: usize = 500;
/// Bootstrap replicates.
const REPLICATES: usize = 200;

/// Score candidate `c`, fitted as `with` (the model `base` plus `c` as its last effect), with the
/// per-sample residuals of both fits and their held-out scores. `profiled`: the Coulomb width was
/// re-optimized with the candidate (to that width), which counts as one more parameter.
#[allow(clippy::too_many_arguments)]
pub fn score(
    c: &Candidate,
    base: &ModelFit,
    with: &ModelFit,
    base_res: &[[f64; NR]],
    with_res: &[[f64; NR]],
    base_held: &HeldOut,
    with_held: &HeldOut,
    with_floor: &HeldOutFloor,
    profiled: Option<f64>,
    seed: u64,
) -> CandidateScore {
    let info = c.effect.info();
    let i = with.effects.len() - 1;
    let theta = with.theta(i).to_vec();
    let sigma = with.theta_sigma(i);
    let n = base.fit.samples.max(1) as f64;
    let k = theta.len() + usize::from(info.grid.is_some()) + usize::from(profiled.is_some());
    let kf = k as f64;
    let delta_chi2 = 2.0 * (base.fit.cost() - with.fit.cost());
    let delta_bic = delta_chi2 - kf * n.ln();
    let delta_aicc = delta_chi2 - 2.0 * kf - 2.0 * kf * (kf + 1.0) / (n - kf - 1.0).max(1.0);
    let thr = threshold(c.effect);
    let parameters = parameters(c, &theta, &sigma);
    let (z, mut plausible, mut note) = plausibility(c, &theta, &sigma);
    let base_gap: f64 = base_held.gap(&with_floor.held).iter().sum();
    let heldout_delta_chi2 = base_held.chi2() - with_held.chi2();
    let heldout_gain = if base_gap > 0.0 {
        heldout_delta_chi2 / base_gap
    } else {
        f64::NAN
    };
    let bootstrap_inclusion = bootstrap(base, base_res, with_res, kf * n.ln() + thr, seed);
    let collinearity = with.collinearity(i);
    if info.named && collinearity > COLLINEAR {
        plausible = false;
        note = format!(
            "not identifiable from these data: collinear with the model's other parameters (R² = {collinearity:.4})"
        );
    }
    let significant = delta_bic > thr && heldout_delta_chi2 > 0.0 && (plausible || !info.named);
    CandidateScore {
        effect: c.effect,
        name: info.name.to_string(),
        named: info.named,
        grid: info
            .grid
            .and_then(|g| c.setting.map(|v| (g.name.to_string(), v))),
        parameters,
        k,
        delta_chi2,
        delta_bic,
        delta_aicc,
        threshold: thr,
        heldout_delta_chi2,
        heldout_gain,
        bootstrap_inclusion,
        collinearity,
        z,
        plausible,
        plausibility_note: note,
        significant,
        coulomb_vs_rad_s: profiled,
        preference_z: None,
    }
}

/// The fitted parameters of candidate `c` with their σ, plus derived physical ones (cogging
/// amplitude, phase and period; spring rest angle).
pub fn parameters(c: &Candidate, theta: &[f64], sigma: &[f64]) -> Vec<Parameter> {
    let mut out: Vec<Parameter> = c
        .effect
        .info()
        .parameters
        .iter()
        .zip(theta.iter().zip(sigma))
        .map(|(name, (v, s))| param(name, *v, *s))
        .collect();
    if let (EffectId::Cogging, Some(w), [a1, a2], [s1, s2]) = (c.effect, c.setting, theta, sigma) {
        let a = a1.hypot(*a2);
        let sa = if a > 0.0 {
            ((a1 * s1).powi(2) + (a2 * s2).powi(2)).sqrt() / a
        } else {
            f64::NAN
        };
        out.push(param("cogging_amplitude_nm", a, sa));
        out.push(param("cogging_phase_rad", a2.atan2(*a1), f64::NAN));
        out.push(param(
            "cogging_period_rad",
            std::f64::consts::TAU / w,
            f64::NAN,
        ));
    }
    if let (EffectId::KneeSpring, [k, c0]) = (c.effect, theta)
        && *k != 0.0
    {
        out.push(param("spring_rest_angle_rad", -c0 / k, f64::NAN));
    }
    out
}

fn param(name: &str, value: f64, sigma: f64) -> Parameter {
    Parameter {
        name: name.to_string(),
        value,
        sigma,
        rel_sigma_percent: 100.0 * sigma / value.abs().max(f64::MIN_POSITIVE),
    }
}

/// R² with the other unknowns above which an effect counts as not identifiable (VIF 10⁵).
pub const COLLINEAR: f64 = 0.99999;

/// Minimum |θ|/σ of an effect's main parameter for it to count as present.
pub const MIN_Z: f64 = 4.0;

/// Physical plausibility of the fitted θ: the main parameter significant (|θ|/σ ≥ [`MIN_Z`]) and
/// within physical bounds. Returns (z, plausible, note).
pub fn plausibility(c: &Candidate, theta: &[f64], sigma: &[f64]) -> (f64, bool, String) {
    let z0 = theta[0].abs() / sigma[0].max(f64::MIN_POSITIVE);
    let mut z = z0;
    let check = |ok: bool, what: &str| if ok { String::new() } else { what.to_string() };
    let note = match c.effect {
        EffectId::StribeckFriction => check(
            theta[0] > 0.0 && theta[0] < 1.0,
            "Stribeck excess must be positive (static above Coulomb friction) and below 1 N·m",
        ),
        EffectId::AsymmetricCoulomb => check(theta[0].abs() < 0.5, "|asymmetry| above 0.5 N·m"),
        EffectId::Cogging => {
            let a = theta[0].hypot(theta[1]);
            let sa = ((theta[0] * sigma[0]).powi(2) + (theta[1] * sigma[1]).powi(2)).sqrt()
                / a.max(f64::MIN_POSITIVE);
            z = a / sa.max(f64::MIN_POSITIVE);
            check(a < 0.5, "cogging amplitude above 0.5 N·m")
        }
        EffectId::KneeSpring => {
            let rest = -theta[1] / theta[0];
            check(
                theta[0] > 0.0 && theta[0] < 100.0 && rest.abs() < std::f64::consts::PI,
                "spring stiffness must be positive (restoring), below 100 N·m/rad, rest angle within ±π",
            )
        }
        EffectId::RotorInertia => check(
            theta[0] > 0.0 && theta[0] < 0.5,
            "rotor inertia must be positive and below 0.5 kg·m²",
        ),
        EffectId::Backlash => check(
            theta[0] > 0.0 && theta[0] < 0.2,
            "backlash play must be positive and below 0.2 rad",
        ),
        EffectId::ImuDelay => check(theta[0].abs() < 0.05, "|IMU delay| above 50 ms"),
        EffectId::GyroBias => check(theta[0].abs() < 0.5, "|gyro bias| above 0.5 rad/s"),
        EffectId::AccelMisalignment => check(theta[0].abs() < 0.2, "|misalignment| above 0.2 rad"),
        EffectId::CurrentOffset => check(theta[0].abs() < 1.0, "|offset| above 1 N·m"),
        _ => String::new(),
    };
    if !note.is_empty() {
        return (z, false, note);
    }
    if c.effect.is_named() && !(z >= MIN_Z) {
        return (
            z,
            false,
            format!("main parameter not significant (|θ|/σ = {z:.1} < {MIN_Z})"),
        );
    }
    (z, true, String::new())
}

/// Block bootstrap of the χ² gain: resample 0.5 s blocks of the per-sample gains and count the
/// replicates whose gain exceeds `needed` (penalty + threshold).
fn bootstrap(
    base: &ModelFit,
    base_res: &[[f64; NR]],
    with_res: &[[f64; NR]],
    needed: f64,
    seed: u64,
) -> f64 {
    let blocks = block_gains(&base.fit.weights, base_res, with_res);
    if blocks.is_empty() {
        return f64::NAN;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hits = (0..REPLICATES)
        .filter(|_| {
            let s: f64 = (0..blocks.len())
                .map(|_| blocks[rng.random_range(0..blocks.len())])
                .sum();
            s > needed
        })
        .count();
    hits as f64 / REPLICATES as f64
}

/// The weighted χ² gain of `with_res` over `base_res` per block of [`BLOCK`] samples.
pub fn block_gains(
    weights: &[f64; NR],
    base_res: &[[f64; NR]],
    with_res: &[[f64; NR]],
) -> Vec<f64> {
    let n = base_res.len().min(with_res.len());
    (0..n.div_ceil(BLOCK))
        .map(|b| {
            (b * BLOCK..((b + 1) * BLOCK).min(n))
                .map(|k| {
                    (0..NR)
                        .map(|g| weights[g] * (base_res[k][g].powi(2) - with_res[k][g].powi(2)))
                        .sum::<f64>()
                })
                .sum()
        })
        .collect()
}

/// How firmly candidate `a` beats candidate `b` (both fitted on the same model and data): the
/// difference of their ΔBIC over its standard error, estimated from the spread of the per-block
/// difference of their χ² gains (`a_blocks`, `b_blocks`, see [`block_gains`]). This is Vuong's
/// test for non-nested models with the variance taken over blocks, so that correlated residuals
/// and a model that fits neither exactly do not make a small difference look decisive.
pub fn preference_z(
    a: &CandidateScore,
    b: &CandidateScore,
    a_blocks: &[f64],
    b_blocks: &[f64],
) -> f64 {
    let d: Vec<f64> = a_blocks.iter().zip(b_blocks).map(|(x, y)| x - y).collect();
    let m = d.len();
    if m < 2 {
        return f64::NAN;
    }
    let mean = d.iter().sum::<f64>() / m as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
    (a.delta_bic - b.delta_bic) / (m as f64 * var).sqrt().max(1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_bic(delta_bic: f64) -> CandidateScore {
        CandidateScore {
            effect: EffectId::CurrentOffset,
            name: String::new(),
            named: true,
            grid: None,
            parameters: vec![],
            k: 1,
            delta_chi2: delta_bic,
            delta_bic,
            delta_aicc: delta_bic,
            threshold: 10.0,
            heldout_delta_chi2: 1.0,
            heldout_gain: 1.0,
            bootstrap_inclusion: 1.0,
            collinearity: 0.0,
            z: 10.0,
            plausible: true,
            plausibility_note: String::new(),
            significant: true,
            coulomb_vs_rad_s: None,
            preference_z: None,
        }
    }

    #[test]
    fn a_lead_spread_evenly_over_the_blocks_is_firm_and_one_from_a_single_block_is_not() {
        let b_blocks = vec![10.0; 20];
        // The same total lead of 40: 1.5 or 2.5 in every block, or all of it in one block.
        let even: Vec<f64> = (0..20)
            .map(|i| 10.0 + if i % 2 == 0 { 1.5 } else { 2.5 })
            .collect();
        let mut lumped = b_blocks.clone();
        lumped[7] += 40.0;
        let (a, b) = (with_bic(1040.0), with_bic(1000.0));
        let z_even = preference_z(&a, &b, &even, &b_blocks);
        let z_lumped = preference_z(&a, &b, &lumped, &b_blocks);
        assert!((z_lumped - 1.0).abs() < 0.01, "{z_lumped}");
        assert!(z_even > 15.0, "{z_even}");
    }

    #[test]
    fn the_blocks_cover_every_sample_once() {
        let w = [1.0, 2.0, 0.0, 0.0, 0.0];
        let base = vec![[1.0, 1.0, 0.0, 0.0, 0.0]; 2 * BLOCK + 3];
        let with = vec![[0.0; NR]; 2 * BLOCK + 3];
        let g = block_gains(&w, &base, &with);
        assert_eq!(g.len(), 3);
        assert_eq!(g.iter().sum::<f64>(), 3.0 * (2 * BLOCK + 3) as f64);
    }
}
