//! What the online filters need to know about the rig, and where it comes from.
//!
//! The filters run the forward dynamics in β form: D(q), C(q, q̇) q̇, G(q) and F(q̇) of (3.86)–(3.89)
//! are linear in β1…β9, so β plus g, the IMU distance l_s and the sample period is all they need — the
//! physical parameters (masses, lengths, inertias), which β cannot determine uniquely, are never
//! required. β comes from the JSON report of `leg identify` (schema `leg-identify/1`,
//! `docs/identify-command.md`) or, failing that, from the rig configuration's nominal values.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::RigConfig;
use crate::identify::report::IdentifyReport;
use crate::model::leg::{Beta, N_BETA};

use super::error::OnlineError;

/// Order in which identified methods are preferred when none is named: the ML estimate of the latent
/// pivot trajectory, then WLS on the IMU, then WLS on the Hall benchmark.
pub const METHOD_PREFERENCE: [&str; 3] = ["ml_latent", "wls_imu", "wls_hall"];

/// Where the filter's β came from.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSource {
    /// The rig configuration's nominal physical parameters.
    Nominal,
    /// A `leg identify` JSON report.
    Identified {
        /// The report file (as given).
        path: String,
        /// The method id whose β was taken.
        method: String,
    },
}

impl std::fmt::Display for ParamSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamSource::Nominal => write!(f, "nominal (rig configuration)"),
            ParamSource::Identified { path, method } => write!(f, "{method} from {path}"),
        }
    }
}

/// The rig knowledge of the filters: β, g, l_s and the sample period.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterParams {
    /// β1…β9 in the order of (3.85).
    pub beta: Beta,
    /// Gravitational acceleration [m/s²].
    pub g: f64,
    /// IMU distance from the pivot l_s [m].
    pub l_s: f64,
    /// Sample period [s].
    pub dt: f64,
    /// Where β came from.
    pub source: ParamSource,
}

impl FilterParams {
    /// β from the rig's nominal physical parameters; g, l_s and dt from the rig.
    pub fn nominal(rig: &RigConfig) -> Self {
        Self {
            beta: rig.leg.params().beta(),
            g: rig.leg.gravity_m_s2,
            l_s: rig.sensors.imu.distance_m,
            dt: rig.dt(),
            source: ParamSource::Nominal,
        }
    }

    /// β from a `leg identify` JSON report (`text`, read from `path`), g, l_s and dt from the rig.
    /// `method` names the method to take; `None` takes the first usable one of
    /// [`METHOD_PREFERENCE`]. A method is usable when it did not fail and its β gives a positive
    /// definite D(q) for every knee angle (β1 > 0, β2 > 0, β1 β2 > β3²) and finite values.
    pub fn from_identify_json(
        text: &str,
        path: &str,
        rig: &RigConfig,
        method: Option<&str>,
    ) -> Result<Self, OnlineError> {
        let bad = |m: String| OnlineError::Params(format!("{path}: {m}"));
        let report = IdentifyReport::from_json(text).map_err(bad)?;
        let find = |id: &str| -> Result<Beta, String> {
            let m = report
                .method(id)
                .ok_or_else(|| format!("method `{id}` not in the report"))?;
            if let Some(e) = &m.error {
                return Err(format!("method `{id}` failed: {e}"));
            }
            let arr = m
                .beta
                .as_ref()
                .ok_or_else(|| format!("method `{id}` has no `beta`"))?;
            if arr.len() != N_BETA {
                return Err(format!(
                    "method `{id}`: `beta` has {} entries, expected {N_BETA}",
                    arr.len()
                ));
            }
            let mut beta = Beta::zeros();
            for (i, x) in arr.iter().enumerate() {
                beta[i] = x
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("method `{id}`: β{} is not a finite number", i + 1))?;
            }
            check_beta(&beta).map_err(|e| format!("method `{id}`: {e}"))?;
            Ok(beta)
        };
        let (beta, id) = match method {
            Some(id) => (find(id).map_err(bad)?, id.to_string()),
            None => {
                let mut reasons = Vec::new();
                let mut found = None;
                for id in METHOD_PREFERENCE {
                    match find(id) {
                        Ok(b) => {
                            found = Some((b, id.to_string()));
                            break;
                        }
                        Err(e) => reasons.push(e),
                    }
                }
                found.ok_or_else(|| bad(format!("no usable method: {}", reasons.join("; "))))?
            }
        };
        Ok(Self {
            beta,
            source: ParamSource::Identified {
                path: path.to_string(),
                method: id,
            },
            ..Self::nominal(rig)
        })
    }

    /// β from the identified report at `path` when it is given and usable; otherwise the rig's
    /// nominal values and a warning saying why (the second element, `None` when β was identified).
    pub fn load_or_nominal(
        path: Option<&Path>,
        rig: &RigConfig,
        method: Option<&str>,
    ) -> (Self, Option<String>) {
        let Some(p) = path else {
            return (
                Self::nominal(rig),
                Some("no identified parameters given; using the rig's nominal β".into()),
            );
        };
        let shown = p.display().to_string();
        let r = std::fs::read_to_string(p)
            .map_err(|e| OnlineError::Params(format!("{shown}: {e}")))
            .and_then(|t| Self::from_identify_json(&t, &shown, rig, method));
        match r {
            Ok(fp) => (fp, None),
            Err(e) => (
                Self::nominal(rig),
                Some(format!("{e}; falling back to the rig's nominal β")),
            ),
        }
    }

    /// The same parameters with β multiplied element-wise by `factors`.
    pub fn scaled(&self, factors: &[f64; N_BETA]) -> Self {
        let mut out = self.clone();
        for (b, f) in out.beta.iter_mut().zip(factors) {
            *b *= f;
        }
        out
    }
}

/// Validate β for use in the forward dynamics.
pub fn check_beta(beta: &Beta) -> Result<(), String> {
    if !beta.iter().all(|b| b.is_finite()) {
        return Err("β has non-finite entries".into());
    }
    if !(beta[0] > 0.0 && beta[1] > 0.0 && beta[0] * beta[1] > beta[2] * beta[2]) {
        return Err(format!(
            "D(q) is not positive definite for every knee angle (β1 = {:.4e}, β2 = {:.4e}, β3 = {:.4e})",
            beta[0], beta[1], beta[2]
        ));
    }
    Ok(())
}

/// A deliberate parameter error for robustness studies (thesis Table 4.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Perturbation {
    /// The correct β.
    None,
    /// Every β_i multiplied by the same factor (e.g. 1.1). Note that scaling all of β only rescales
    /// the torque input: the unforced motion is unchanged.
    ScaleAll(f64),
    /// Each β_i multiplied by 1 ± `fraction` with a random sign drawn from `seed` (ChaCha8).
    RandomSigns {
        /// Relative error magnitude (0.1 = 10 %).
        fraction: f64,
        /// Seed of the signs.
        seed: u64,
    },
}

impl Perturbation {
    /// Multiplicative factors for β1…β9.
    pub fn factors(&self) -> [f64; N_BETA] {
        match *self {
            Perturbation::None => [1.0; N_BETA],
            Perturbation::ScaleAll(s) => [s; N_BETA],
            Perturbation::RandomSigns { fraction, seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                std::array::from_fn(|_| {
                    if rng.random::<bool>() {
                        1.0 + fraction
                    } else {
                        1.0 - fraction
                    }
                })
            }
        }
    }

    /// Short label for tables.
    pub fn label(&self) -> String {
        match *self {
            Perturbation::None => "correct".into(),
            Perturbation::ScaleAll(s) => format!("all×{s:.2}"),
            Perturbation::RandomSigns { fraction, seed } => {
                let signs: String = self
                    .factors()
                    .iter()
                    .map(|f| if *f > 1.0 { '+' } else { '-' })
                    .collect();
                format!("±{:.0}% s{seed} ({signs})", fraction * 100.0)
            }
        }
    }
}
