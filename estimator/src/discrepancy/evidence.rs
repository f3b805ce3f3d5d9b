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
use crate::identify::Prepared;
use crate::identify::latent::NR;
use crate::identify::physical::{KnownGeometry, contradiction};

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
    /// Largest |value|/σ of the effect's main parameter(s) (NaN for a generic detector, which has
    /// none).
    #[serde(deserialize_with = "null_as_nan")]
    pub z: f64,
    /// Physically plausible values (and significant main parameter).
    pub plausible: bool,
    /// Why not plausible (empty when plausible).
    pub plausibility_note: String,
    /// ΔBIC above threshold, better on held-out data, and (named effects) plausible and not
    /// contradicted where the joints move ([`MovingSupport::contradicts`]).
    pub significant: bool,
    /// The Coulomb width [rad/s] the candidate was scored at when the width was re-optimized with
    /// it (the leading candidates when the width is chosen from the session); None: the model's.
    #[serde(default)]
    pub coulomb_vs_rad_s: Option<f64>,
    /// For the best supported named candidate: [`preference_z`] over the runner-up supported named
    /// one (None for the others, or when there is no runner-up).
    #[serde(default, deserialize_with = "null_as_nan")]
    pub preference_z: Option<f64>,
    /// How the candidate does where both joints move (see [`moving_support`]; None in reports
    /// written before it was measured).
    #[serde(default)]
    pub moving: Option<MovingSupport>,
    /// A named candidate that passes every other test but raises χ² where the joints move
    /// ([`MovingSupport::contradicts`]): the structure it fits is near the reversals, and it is
    /// not supported.
    #[serde(default)]
    pub contradicted: bool,
}

impl CandidateScore {
    /// The candidate it scored: its effect at its grid value.
    pub fn candidate(&self) -> Candidate {
        Candidate {
            effect: self.effect,
            setting: self.grid.as_ref().map(|g| g.1),
        }
    }
}

/// The χ² gain of a candidate on the samples where both joints move, against the energy of the
/// change it makes there.
///
/// A law of angle, acceleration or a sensor acts whether or not a joint is near rest. Let
/// d = r₀ − r₁ be the candidate's change of the residual. If d is the missing effect, the gain
/// Σw(r₀² − r₁²) over the moving samples has the expectation E = Σw·d² there; if d only fits a
/// misfit confined to the reversals (the friction law's shape near rest), it adds d where nothing
/// is missing, and the gain is about −E. A change that is partly each gains E_real − E_spurious.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MovingSupport {
    /// Samples counted as moving.
    pub samples: usize,
    /// Σw(r₀² − r₁²) over the moving samples.
    #[serde(deserialize_with = "null_as_nan")]
    pub gain: f64,
    /// Σw(r₀ − r₁)² over the moving samples.
    #[serde(deserialize_with = "null_as_nan")]
    pub energy: f64,
    /// Standard error of `gain`, from its spread over blocks of [`BLOCK`] samples (NaN with fewer
    /// than two blocks).
    #[serde(deserialize_with = "null_as_nan")]
    pub gain_se: f64,
}

/// How far apart, in standard errors of the gain, the expected gains ±E of a real and of a
/// spurious change must each lie from zero for [`MovingSupport::contradicts`] to judge: the
/// two-sided 5 % point of the normal. Each kind of error then has a probability below 2.5 %.
pub const MOVING_Z: f64 = 1.96;

impl MovingSupport {
    /// gain / energy: about +1 for a change that is the missing effect, −1 for one that fits only
    /// the reversals; None when the change is nil where the joints move.
    pub fn ratio(&self) -> Option<f64> {
        (self.energy > 0.0).then(|| self.gain / self.energy)
    }

    /// The change raises χ² where the joints move (gain < 0), and the test can tell: E is at least
    /// [`MOVING_Z`] standard errors of the gain. A change that acts only near rest (a breakaway
    /// peak, backlash at torque reversals) has little energy where the joints move and is not
    /// judged.
    pub fn contradicts(&self) -> bool {
        self.gain < 0.0 && self.energy >= MOVING_Z * self.gain_se
    }
}

/// [`MovingSupport`] of a candidate: `base_res` are the residuals of the model without it,
/// `with_res` with it (`base_res[i]`, `with_res[i]` belong to sample i + 1, see
/// [`crate::identify::latent::residuals`]). A sample is moving when the pivot's measured velocity
/// (the gyroscope) and the knee's (the wide-band encoder q̇2) are both above their medians over
/// the session: half of each joint's samples are then away from its reversals, whatever the
/// excitation, the friction law or a stick phase of up to half the session.
pub fn moving_support(
    p: &Prepared,
    weights: &[f64; NR],
    base_res: &[[f64; NR]],
    with_res: &[[f64; NR]],
) -> MovingSupport {
    let n = base_res
        .len()
        .min(with_res.len())
        .min(p.qd1_imu.len().saturating_sub(1))
        .min(p.qd2_w.len().saturating_sub(1));
    let median = |v: &[f64]| -> f64 {
        let mut a: Vec<f64> = v[1..=n].iter().map(|x| x.abs()).collect();
        a.sort_by(f64::total_cmp);
        a.get(a.len() / 2).copied().unwrap_or(0.0)
    };
    let (l1, l2) = (median(&p.qd1_imu), median(&p.qd2_w));
    let moving = |i: usize| p.qd1_imu[i + 1].abs() >= l1 && p.qd2_w[i + 1].abs() >= l2;
    let blocks = block_gains_where(weights, &base_res[..n], &with_res[..n], moving);
    let (mut energy, mut samples) = (0.0, 0);
    for i in (0..n).filter(|&i| moving(i)) {
        samples += 1;
        let d: [f64; NR] = std::array::from_fn(|g| base_res[i][g] - with_res[i][g]);
        energy += weighted_sq(weights, &d);
    }
    let gain = blocks.iter().sum();
    let gain_se = block_sum_se(&blocks);
    MovingSupport {
        samples,
        gain,
        energy,
        gain_se,
    }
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
    moving: MovingSupport,
    geometry: Option<&KnownGeometry>,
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
    if info.named
        && plausible
        && let Some(why) = rig_contradiction(base, with, geometry)
    {
        (plausible, note) = (false, why);
    }
    // A generic detector's spline weights have no main parameter: no z.
    let z = if info.named { z } else { f64::NAN };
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
    let otherwise = delta_bic > thr && heldout_delta_chi2 > 0.0 && (plausible || !info.named);
    let contradicted = info.named && otherwise && moving.contradicts();
    let significant = otherwise && !contradicted;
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
        moving: Some(moving),
        contradicted,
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

/// Slack, in standard deviations of β̂, of the rig's bounds on a model's β
/// ([`rig_contradiction`]).
pub const RIG_SLACK_SIGMA: f64 = 3.0;

/// Why the model `with` describes no leg of the rig's masses and lengths (an inertia about a centre
/// of mass below zero, a centre of mass beyond its link: [`contradiction`]), by more than
/// [`RIG_SLACK_SIGMA`] of its robust σ(β̂), while the model `base` it extends does not; `None` if
/// it does not, if no geometry is known, or if `base` contradicts the rig already (then the rig's
/// masses or lengths do not fit these data, and the check says nothing about the effect). An effect
/// whose model needs that is not physical, however well it fits: a knee "spring" that takes over the
/// gravity torque on a slow session does so by driving β4, β5 towards zero.
pub fn rig_contradiction(
    base: &ModelFit,
    with: &ModelFit,
    geometry: Option<&KnownGeometry>,
) -> Option<String> {
    let g = geometry?;
    if contradiction(&base.beta(), &base.beta_sigma(), g, RIG_SLACK_SIGMA).is_some() {
        return None;
    }
    contradiction(&with.beta(), &with.beta_sigma(), g, RIG_SLACK_SIGMA)
        .map(|why| format!("the model with it contradicts the rig: {why}"))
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
    block_gains_where(weights, base_res, with_res, |_| true)
}

/// The weighted χ² of `res` per block of [`BLOCK`] samples (the blocks of [`block_gains`]: the
/// gain of one fit over another is the difference of their block χ²).
pub fn block_chi2(weights: &[f64; NR], res: &[[f64; NR]]) -> Vec<f64> {
    res.chunks(BLOCK)
        .map(|b| b.iter().map(|r| weighted_sq(weights, r)).sum())
        .collect()
}

/// One sample's weighted squared residual Σ_g w_g r_g².
fn weighted_sq(weights: &[f64; NR], r: &[f64; NR]) -> f64 {
    weights.iter().zip(r).map(|(w, x)| w * x * x).sum()
}

/// [`block_gains`] counting only the samples `k` (residual index) for which `keep(k)`.
fn block_gains_where(
    weights: &[f64; NR],
    base_res: &[[f64; NR]],
    with_res: &[[f64; NR]],
    keep: impl Fn(usize) -> bool,
) -> Vec<f64> {
    let n = base_res.len().min(with_res.len());
    (0..n.div_ceil(BLOCK))
        .map(|b| {
            (b * BLOCK..((b + 1) * BLOCK).min(n))
                .filter(|&k| keep(k))
                .map(|k| weighted_sq(weights, &base_res[k]) - weighted_sq(weights, &with_res[k]))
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
    let se = block_sum_se(&d);
    if se.is_nan() {
        return f64::NAN;
    }
    (a.delta_bic - b.delta_bic) / se.max(1e-12)
}

/// Standard error of the sum of per-block values, from their spread over the blocks (NaN with
/// fewer than two blocks).
pub(crate) fn block_sum_se(blocks: &[f64]) -> f64 {
    let m = blocks.len();
    if m < 2 {
        return f64::NAN;
    }
    let mean = blocks.iter().sum::<f64>() / m as f64;
    let var = blocks.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
    (m as f64 * var).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_gains_are_differences_of_block_chi2() {
        let w = [1.0, 2.0, 0.5, 3.0, 1.5];
        let r = |k: usize, s: f64| {
            let mut x = [0.0; NR];
            for (g, v) in x.iter_mut().enumerate() {
                *v = s * ((k * 7 + g * 3) % 11) as f64 - 4.0;
            }
            x
        };
        let a: Vec<[f64; NR]> = (0..1234).map(|k| r(k, 1.0)).collect();
        let b: Vec<[f64; NR]> = (0..1234).map(|k| r(k, 0.5)).collect();
        let (ca, cb) = (block_chi2(&w, &a), block_chi2(&w, &b));
        let g = block_gains(&w, &a, &b);
        assert_eq!(ca.len(), 1234usize.div_ceil(BLOCK));
        assert_eq!(g.len(), ca.len());
        for ((g, a), b) in g.iter().zip(&ca).zip(&cb) {
            assert!(
                (g - (a - b)).abs() <= 1e-9 * a.abs().max(1.0),
                "{g} {a} {b}"
            );
        }
    }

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
            moving: None,
            contradicted: false,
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

    /// A session of the project's bench (only its measured velocities are used), with residuals
    /// of unit weight: white noise, plus `missing` where it is not modelled.
    fn bench() -> Prepared {
        use crate::config::RigConfig;
        use crate::discrepancy::study::prep_for;
        use crate::identify::Dataset;
        use crate::identify::dataset::simulate_session;
        let rig = RigConfig::default();
        let rows = simulate_session(&rig, 20.0, 3, true).unwrap();
        Prepared::new(&Dataset::from_rows(&rows, &rig).unwrap(), &prep_for(&rig)).unwrap()
    }

    /// Residuals (base, with) of a fit that adds column `col` (least squares on the knee row) to
    /// a model whose knee residual is `missing` + white noise.
    fn fit_column(
        p: &Prepared,
        missing: &dyn Fn(usize) -> f64,
        col: &dyn Fn(usize) -> f64,
    ) -> (Vec<[f64; NR]>, Vec<[f64; NR]>) {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = p.len() - 2;
        let base: Vec<[f64; NR]> = (0..n)
            .map(|i| {
                let mut r = [0.0; NR];
                for x in r.iter_mut() {
                    *x = StandardNormal.sample(&mut rng);
                }
                r[4] += missing(i + 1);
                r
            })
            .collect();
        let (sxy, sxx) = (0..n).fold((0.0, 0.0), |(a, b), i| {
            let c = col(i + 1);
            (a + c * base[i][4], b + c * c)
        });
        let th = sxy / sxx;
        let with = (0..n)
            .map(|i| {
                let mut r = base[i];
                r[4] -= th * col(i + 1);
                r
            })
            .collect();
        (base, with)
    }

    #[test]
    fn a_change_that_is_the_missing_effect_gains_where_the_joints_move() {
        let p = bench();
        let law = |k: usize| 0.5 * (6.0 * p.q2_w[k]).sin();
        let (base, with) = fit_column(&p, &law, &law);
        let m = moving_support(&p, &[1.0; NR], &base, &with);
        assert!(m.samples > p.len() / 8 && m.samples < p.len() / 2, "{m:?}");
        assert!(m.gain > 0.0 && !m.contradicts(), "{m:?}");
        assert!((m.gain / m.energy - 1.0).abs() < 0.2, "{m:?}");
    }

    #[test]
    fn a_change_that_fits_a_misfit_at_the_reversals_is_contradicted() {
        let p = bench();
        // Missing: a torque only while the knee is slow (the friction law's shape near rest);
        // fitted: a constant (a current offset), which also acts where the knee moves.
        let slow = |k: usize| if p.qd2_w[k].abs() < 0.1 { 3.0 } else { 0.0 };
        let law = |_: usize| 1.0;
        let (base, with) = fit_column(&p, &slow, &law);
        let m = moving_support(&p, &[1.0; NR], &base, &with);
        assert!(m.contradicts(), "{m:?}");
        assert!((m.gain / m.energy + 1.0).abs() < 0.2, "{m:?}");
    }

    #[test]
    fn a_change_confined_to_slow_samples_is_not_judged() {
        let p = bench();
        let slow = |k: usize| if p.qd2_w[k].abs() < 0.1 { 1.0 } else { 0.0 };
        // Nothing is missing; the column acts only near rest, so it changes nothing where the
        // joints move and the test has nothing to judge.
        let (base, with) = fit_column(&p, &|_| 0.0, &slow);
        let m = moving_support(&p, &[1.0; NR], &base, &with);
        assert_eq!(m.energy, 0.0, "{m:?}");
        assert!(!m.contradicts(), "{m:?}");
    }
}
