//! The JSON report of `leg identify` (schema [`SCHEMA`], `docs/identify-command.md`) as one typed document:
//! `leg identify --json` writes an [`IdentifyReport`] and the online filters read the same type
//! (`online::params`), so the format is spelled in one place.
//!
//! Non-finite numbers are written as `null` (JSON has no NaN or ∞); the fields that can be
//! non-finite are therefore `Option<f64>`. Fields beyond `schema`, `methods[].id`, `error` and
//! `beta` may be missing in a hand-written file and default to empty when read.

use serde::{Deserialize, Serialize};

use super::consistency::Consistency;
use super::estimate::Estimate;
use super::method::Method;
use super::validate::{ChannelScore, Validation};
use crate::model::leg::{BETA_NAMES, BETA_UNITS, Beta};

/// Version tag of the report (`schema` field); bump on incompatible changes.
pub const SCHEMA: &str = "leg-identify/1";

/// A number as JSON can carry it: `None` for NaN and ±∞.
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn finite_vec(b: &Beta) -> Vec<Option<f64>> {
    b.iter().map(|&x| finite(x)).collect()
}

/// Where the validation data of a report came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ValidationSource {
    /// The last part of the identification session: it was identified on its first `fraction`.
    Split {
        /// Fraction of the session identified on.
        fraction: f64,
    },
    /// Another session.
    File {
        /// Its path, as given on the command line.
        path: String,
    },
}

/// The preprocessing and validation settings a report was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportSettings {
    /// Butterworth order.
    pub butterworth_order: usize,
    /// Butterworth cut-off [Hz].
    pub cutoff_hz: f64,
    /// Central-difference half-width [samples].
    pub n_cd: usize,
    /// Decimation factor after filtering.
    pub decimate: usize,
    /// Coulomb smoothing v_s of the model [rad/s] (0: sign()).
    pub coulomb_smoothing_rad_s: f64,
    /// The pivot's own Coulomb smoothing v_s in the latent-q1 ML [rad/s], when the fit chose one
    /// (absent: the pivot shares `coulomb_smoothing_rad_s`; the other methods always do).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_smoothing_rad_s: Option<f64>,
    /// Stick band of the latent-q1 ML [rad/s] (0: none): while a joint's measured velocity is below
    /// it, its friction holds the joint with any value up to its Coulomb level.
    #[serde(default)]
    pub stick_band_rad_s: f64,
    /// The friction law in words, e.g. `tanh(q̇/0.02 rad/s)`.
    #[serde(default)]
    pub friction_law: String,
    /// The wide-band knee cut-off the wide-band knee signals were formed with [Hz]
    /// (`identify::knee_cutoff`; absent in reports written before it was chosen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knee_wide_cutoff_hz: Option<f64>,
    /// The optical encoder's estimated noise power in the wide-band knee acceleration over the
    /// acceleration's own (absent: not known, or the knee does not accelerate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knee_noise_ratio: Option<f64>,
    /// Whether the latent-q1 ML estimated a gyro bias.
    pub gyro_bias: bool,
    /// Validation window W [s]; `None`: one open-loop run.
    pub window_s: Option<f64>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifyReport {
    /// [`SCHEMA`].
    pub schema: String,
    /// The identification session, as given on the command line.
    #[serde(default)]
    pub session: String,
    /// Where the validation data came from.
    #[serde(default)]
    pub validation_source: Option<ValidationSource>,
    /// Sampling period after preprocessing [s].
    #[serde(default)]
    pub sampling_period_s: Option<f64>,
    /// Samples identified on.
    #[serde(default)]
    pub samples_identification: Option<usize>,
    /// Samples validated on.
    #[serde(default)]
    pub samples_validation: Option<usize>,
    /// Settings.
    #[serde(default)]
    pub settings: Option<ReportSettings>,
    /// Names of β1…β9.
    #[serde(default)]
    pub beta_names: Vec<String>,
    /// Units of β1…β9.
    #[serde(default)]
    pub beta_units: Vec<String>,
    /// Whether every estimate was projected onto physical consistency (`--constrain`).
    #[serde(default)]
    pub constrained: bool,
    /// One entry per method, in the order run.
    pub methods: Vec<MethodReport>,
}

impl IdentifyReport {
    /// A report with the schema tag, the β names and units, and no methods yet.
    pub fn new(session: String) -> Self {
        Self {
            schema: SCHEMA.to_string(),
            session,
            validation_source: None,
            sampling_period_s: None,
            samples_identification: None,
            samples_validation: None,
            settings: None,
            beta_names: BETA_NAMES.iter().map(|s| s.to_string()).collect(),
            beta_units: BETA_UNITS.iter().map(|s| s.to_string()).collect(),
            constrained: false,
            methods: Vec::new(),
        }
    }

    /// Parse a report; the error says what is wrong (not JSON, another schema, a malformed field).
    pub fn from_json(text: &str) -> Result<Self, String> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
        match v.get("schema").and_then(serde_json::Value::as_str) {
            Some(s) if s.starts_with("leg-identify/") => {}
            other => {
                return Err(format!(
                    "schema {other:?} is not a `leg identify` report ({SCHEMA})"
                ));
            }
        }
        if !v.get("methods").is_some_and(serde_json::Value::is_array) {
            return Err("no `methods` array".into());
        }
        serde_json::from_value(v).map_err(|e| format!("not a {SCHEMA} report: {e}"))
    }

    /// The method with this id.
    pub fn method(&self, id: &str) -> Option<&MethodReport> {
        self.methods.iter().find(|m| m.id == id)
    }
}

/// One method's entry: its estimate and validation, or why it failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodReport {
    /// Method id (`wls_imu`, `ml_latent`, …).
    pub id: String,
    /// Human-readable name.
    #[serde(default)]
    pub label: String,
    /// Why the method failed; `null` when it succeeded.
    #[serde(default)]
    pub error: Option<String>,
    /// β̂1…β̂9 (absent when the method failed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<Vec<Option<f64>>>,
    /// Everything else a successful method reports.
    #[serde(flatten)]
    pub fit: Option<FitReport>,
}

impl MethodReport {
    /// The entry of method `m`: its estimate and validation, or its error; `unconstrained` is the
    /// estimate before `--constrain` changed it.
    pub fn new(
        m: Method,
        result: &Result<(Estimate, Validation), String>,
        unconstrained: Option<&Beta>,
    ) -> Self {
        let (error, beta, fit) = match result {
            Err(e) => (Some(e.clone()), None, None),
            Ok((e, v)) => (
                None,
                Some(finite_vec(&e.beta)),
                Some(FitReport::new(e, v, unconstrained)),
            ),
        };
        Self {
            id: m.id().to_string(),
            label: m.label().to_string(),
            error,
            beta,
            fit,
        }
    }
}

/// What a successful method reports beyond β̂.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// β̂ before `--constrain` projected it (`null`: unchanged or not constrained).
    pub beta_unconstrained: Option<Vec<Option<f64>>>,
    /// σ(β̂) as the method states it (robust for the latent-q1 ML).
    pub sigma: Vec<Option<f64>>,
    /// σ(β̂) from the Fisher matrix alone, where the method also states a robust σ (`null`
    /// otherwise; absent in reports written before it existed).
    #[serde(default)]
    pub sigma_model: Option<Vec<Option<f64>>>,
    /// The part of `sigma` that comes from choosing the friction law from the session (the latent-q1
    /// ML with `--coulomb-smoothing auto`; `null` otherwise, absent in reports written before it
    /// existed).
    #[serde(default)]
    pub sigma_law: Option<Vec<Option<f64>>>,
    /// Estimator runtime [s].
    pub runtime_s: f64,
    /// Iterations.
    pub iterations: usize,
    /// Final cost.
    pub cost: Option<f64>,
    /// Estimated gyro bias [rad/s] (latent-q1 ML with a bias).
    pub gyro_bias_rad_s: Option<f64>,
    /// The pivot row's noise level chosen by the marginal likelihood [N·m] (latent-q1 ML with
    /// `--pivot-noise auto`; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_sigma_nm: Option<f64>,
    /// Physical-consistency check of β̂.
    pub consistency: ConsistencyReport,
    /// Validation against the Hall benchmark.
    pub validation: ValidationReport,
}

impl FitReport {
    fn new(e: &Estimate, v: &Validation, unconstrained: Option<&Beta>) -> Self {
        Self {
            beta_unconstrained: unconstrained.map(finite_vec),
            sigma: finite_vec(&e.sigma),
            sigma_model: e.sigma_model.as_ref().map(finite_vec),
            sigma_law: e.sigma_law.as_ref().map(finite_vec),
            runtime_s: e.runtime_s,
            iterations: e.iterations,
            cost: finite(e.cost),
            gyro_bias_rad_s: e.gyro_bias_rad_s,
            pivot_sigma_nm: e.pivot_sigma_nm,
            consistency: ConsistencyReport::from(&e.consistency),
            validation: ValidationReport::from(v),
        }
    }
}

/// [`Consistency`] as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConsistencyReport {
    /// All checks pass.
    pub consistent: bool,
    /// D positive definite over the visited knee angles.
    pub d_positive_definite: bool,
    /// Smallest det D over them.
    pub min_det_d: Option<f64>,
    /// β1 > 0 and β2 > 0.
    pub inertias_positive: bool,
    /// β4 ≥ 0 and β5 ≥ 0.
    pub mass_moments_nonnegative: bool,
    /// β6…β9 ≥ 0.
    pub friction_nonnegative: bool,
    /// β3/β5 [m].
    pub implied_l1_m: Option<f64>,
}

impl From<&Consistency> for ConsistencyReport {
    fn from(c: &Consistency) -> Self {
        Self {
            consistent: c.consistent,
            d_positive_definite: c.d_positive_definite,
            min_det_d: finite(c.min_det_d),
            inertias_positive: c.inertias_positive,
            mass_moments_nonnegative: c.mass_moments_nonnegative,
            friction_nonnegative: c.friction_nonnegative,
            implied_l1_m: finite(c.implied_l1_m),
        }
    }
}

/// One figure per validated signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerSignal {
    /// Pivot angle q1.
    pub q1: Option<f64>,
    /// Knee angle q2.
    pub q2: Option<f64>,
    /// Pivot speed q̇1.
    pub qd1: Option<f64>,
    /// Knee speed q̇2.
    pub qd2: Option<f64>,
}

impl PerSignal {
    fn of(v: &Validation, f: impl Fn(&ChannelScore) -> f64) -> Self {
        Self {
            q1: finite(f(&v.q1)),
            q2: finite(f(&v.q2)),
            qd1: finite(f(&v.qd1)),
            qd2: finite(f(&v.qd2)),
        }
    }
}

/// [`Validation`] as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    /// Windows simulated.
    pub windows: usize,
    /// Windows whose simulation diverged.
    pub failed_windows: usize,
    /// Σe² against the Hall benchmark.
    pub sse: PerSignal,
    /// Normalized RMS errors.
    pub nrmse: PerSignal,
    /// Fit [%].
    pub fit_percent: PerSignal,
    /// RMS of the predicted pivot torque [N·m].
    pub tau1_rms_nm: Option<f64>,
    /// RMS of predicted − measured knee torque [N·m].
    pub tau2_rms_error_nm: Option<f64>,
    /// Fit of the predicted knee torque [%].
    pub tau2_fit_percent: Option<f64>,
}

impl From<&Validation> for ValidationReport {
    fn from(v: &Validation) -> Self {
        Self {
            windows: v.windows,
            failed_windows: v.failed_windows,
            sse: PerSignal::of(v, |c| c.sse),
            nrmse: PerSignal::of(v, |c| c.nrmse),
            fit_percent: PerSignal::of(v, |c| c.fit_percent),
            tau1_rms_nm: finite(v.tau1_rms_nm),
            tau2_rms_error_nm: finite(v.tau2_rms_error_nm),
            tau2_fit_percent: finite(v.tau2_fit_percent),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::validate::ChannelScore;

    fn score(k: f64) -> ChannelScore {
        ChannelScore {
            sse: 0.5 * k,
            nrmse: 0.01 * k,
            fit_percent: 99.0 - k,
        }
    }

    fn sample_report() -> IdentifyReport {
        let mut beta = Beta::zeros();
        for (i, b) in beta.iter_mut().enumerate() {
            *b = 0.1 * (i as f64 + 1.0) + 1e-7;
        }
        let e = Estimate {
            method: Method::MlLatent,
            beta,
            sigma: beta * 1e-3,
            sigma_model: None,
            sigma_law: None,
            runtime_s: 0.25,
            iterations: 7,
            cost: f64::NAN,
            gyro_bias_rad_s: Some(0.011),
            pivot_sigma_nm: None,
            consistency: Consistency {
                d_positive_definite: true,
                min_det_d: 1.5e-4,
                inertias_positive: true,
                mass_moments_nonnegative: true,
                friction_nonnegative: false,
                implied_l1_m: f64::INFINITY,
                consistent: false,
            },
        };
        let v = Validation {
            window_s: Some(1.0),
            windows: 12,
            failed_windows: 1,
            q1: score(1.0),
            q2: score(2.0),
            qd1: score(3.0),
            qd2: score(4.0),
            tau1_rms_nm: 1e-9,
            tau2_rms_error_nm: 0.02,
            tau2_fit_percent: 93.5,
            simulated: Vec::new(),
        };
        let mut r = IdentifyReport::new("s.mcap".into());
        r.validation_source = Some(ValidationSource::Split { fraction: 0.7 });
        r.sampling_period_s = Some(1e-3);
        r.samples_identification = Some(700);
        r.samples_validation = Some(300);
        r.settings = Some(ReportSettings {
            butterworth_order: 4,
            cutoff_hz: 10.0,
            n_cd: 5,
            decimate: 1,
            coulomb_smoothing_rad_s: 0.0,
            pivot_coulomb_smoothing_rad_s: None,
            stick_band_rad_s: 0.0,
            friction_law: "sign(q̇)".into(),
            knee_wide_cutoff_hz: Some(57.0),
            knee_noise_ratio: Some(4e-4),
            gyro_bias: true,
            window_s: None,
        });
        r.constrained = true;
        r.methods.push(MethodReport::new(
            Method::MlLatent,
            &Ok((e, v)),
            Some(&(beta * 2.0)),
        ));
        r.methods.push(MethodReport::new(
            Method::Rls,
            &Err("did not converge".into()),
            None,
        ));
        r
    }

    #[test]
    fn a_report_reads_back_as_it_was_written() {
        let r = sample_report();
        let text = serde_json::to_string_pretty(&r).expect("serializes");
        let back = IdentifyReport::from_json(&text).expect("reads back");
        assert_eq!(back, r);
        // Non-finite numbers are nulls, a failed method has no β, a successful one its details.
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        assert!(v["methods"][0]["cost"].is_null());
        assert!(v["methods"][0]["consistency"]["implied_l1_m"].is_null());
        assert_eq!(v["methods"][0]["error"], serde_json::Value::Null);
        assert_eq!(v["methods"][1]["error"], "did not converge");
        assert!(v["methods"][1].get("beta").is_none());
        assert!(v["methods"][1].get("validation").is_none());
        assert_eq!(v["validation_source"]["kind"], "split");
        assert_eq!(v["beta_names"].as_array().map(Vec::len), Some(9));
    }

    #[test]
    fn a_minimal_hand_written_report_reads_and_a_wrong_one_says_why() {
        let r = IdentifyReport::from_json(
            r#"{"schema":"leg-identify/1","methods":[{"id":"wls_imu","error":null,"beta":[1,2,3,4,5,6,7,8,9]}]}"#,
        )
        .expect("minimal report");
        let m = r.method("wls_imu").expect("method");
        assert_eq!(m.beta.as_ref().map(Vec::len), Some(9));
        assert!(m.fit.is_none());
        let e = IdentifyReport::from_json(r#"{"schema":"leg-estimate/1","methods":[]}"#)
            .expect_err("other schema");
        assert!(e.contains("leg-estimate/1"), "{e}");
        let e =
            IdentifyReport::from_json(r#"{"schema":"leg-identify/1"}"#).expect_err("no methods");
        assert!(e.contains("methods"), "{e}");
        let e = IdentifyReport::from_json(
            r#"{"schema":"leg-identify/1","methods":[{"id":"x","beta":"oops"}]}"#,
        )
        .expect_err("malformed β");
        assert!(e.contains("not a leg-identify/1 report"), "{e}");
    }
}
