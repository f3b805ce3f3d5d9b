//! `leg estimate`: run the online filters (UKF, EKF) offline over a session and score q1 and q̇1
//! against the Hall benchmark, with the correct parameters and with 10 %-wrong ones (thesis Table 4.3).
//! Details: `docs/estimation.md`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::identify::report::finite;
use leg_estimator::online::replay::{
    ReplaySettings, hall_reference, median_period, rmse, run as run_filter, settle_index,
};
use leg_estimator::online::{
    FilterKind, FilterParams, FilterSettings, ParamSource, Perturbation, SensorSet,
};
use leg_recorder::load::LoadedSession;
use serde::{Deserialize, Serialize};

use crate::input::{check_outputs, load, write_output};

/// Version tag of the JSON report (`schema` field); bump on incompatible changes.
pub const JSON_SCHEMA: &str = "leg-estimate/1";

/// Arguments of `leg estimate`.
#[derive(Debug, Args)]
pub struct EstimateArgs {
    /// Session to run the filters over (`.mcap` recording or `.csv` interchange file).
    pub session: PathBuf,
    /// Filter: `ukf` or `ekf` (default: both).
    #[arg(long)]
    pub filter: Option<String>,
    /// Identified parameters: the JSON report of `leg identify --json`. Without it, or if it is
    /// unusable, the rig's nominal β is used (with a warning).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Method of the identified report to take β from (default: ml_latent, else wls_imu, else wls_hall).
    #[arg(long)]
    pub method: Option<String>,
    /// Comma-separated sensor sets: enc, enc+gyro, enc+accel, all, or `every` for the four (default all).
    #[arg(long, value_delimiter = ',', default_value = "all")]
    pub sensors: Vec<String>,
    /// Rig configuration (TOML); defaults to the session's (MCAP) or the embedded `configs/rig.toml`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Seconds at the start of the session that are not scored (filter start-up).
    #[arg(long, default_value_t = 1.0)]
    pub settle: f64,
    /// Cut-off of the zero-phase low-pass on the Hall angle for the q̇1 reference [Hz].
    #[arg(long, default_value_t = 15.0)]
    pub ref_cutoff: f64,
    /// Process noise as generalized torques PIVOT,KNEE [N·m] (default from the rig, see docs).
    #[arg(long, value_delimiter = ',')]
    pub sigma_tau: Vec<f64>,
    /// Do not estimate a gyro bias.
    #[arg(long)]
    pub no_gyro_bias: bool,
    /// Seed of the random ±10 % parameter error.
    #[arg(long, default_value_t = 1)]
    pub perturb_seed: u64,
    /// Skip the 10 %-wrong-parameter runs.
    #[arg(long)]
    pub no_robustness: bool,
    /// Replace an existing `--json` file; without it an existing one is refused before anything
    /// is computed.
    #[arg(long)]
    pub overwrite: bool,
}

/// One scored run.
struct RunResult {
    kind: FilterKind,
    sensors: SensorSet,
    gyro_bias: bool,
    perturbation: Perturbation,
    rmse_q1: f64,
    rmse_qd1: f64,
    max_q1: f64,
    resets: u32,
    mean_step_us: f64,
}

fn parse_sensors(list: &[String]) -> Result<Vec<SensorSet>> {
    let mut out = Vec::new();
    for s in list {
        let s = s.trim();
        if s == "every" {
            out.extend(SensorSet::ALL);
            continue;
        }
        out.push(SensorSet::from_id(s).with_context(|| {
            format!(
                "unknown sensor set `{s}` (known: {}, every)",
                SensorSet::ALL.map(|k| k.id()).join(", ")
            )
        })?);
    }
    out.dedup();
    Ok(out)
}

/// Run `leg estimate`.
pub fn run(args: &EstimateArgs) -> Result<()> {
    let kinds = match args.filter.as_deref() {
        None => FilterKind::ALL.to_vec(),
        Some(s) => vec![
            FilterKind::from_id(s)
                .with_context(|| format!("unknown filter `{s}` (known: ukf, ekf)"))?,
        ],
    };
    let sensor_sets = parse_sensors(&args.sensors)?;
    check_outputs(&[args.json.as_deref()], args.overwrite)?;
    let sigma_tau = match args.sigma_tau[..] {
        [] => None,
        [a, b] if a > 0.0 && b > 0.0 => Some([a, b]),
        _ => bail!(
            "--sigma-tau takes two positive torques PIVOT,KNEE, got {:?}",
            args.sigma_tau
        ),
    };
    let LoadedSession {
        rows,
        rig: session_rig,
        ..
    } = load(&args.session)?;
    let rig = match (&args.rig, session_rig) {
        (Some(p), _) => RigConfig::load(p)?,
        (None, Some(r)) => r,
        (None, None) => RigConfig::load_or_default(None)?,
    };
    let ts = median_period(&rows)
        .with_context(|| format!("{}: too few rows", args.session.display()))?;
    let (mut params, warning) =
        FilterParams::load_or_nominal(args.params.as_deref(), &rig, args.method.as_deref());
    if let Some(w) = &warning {
        eprintln!("warning: {w}");
    }
    params.dt = ts;
    let replay = ReplaySettings {
        settle_s: args.settle,
        ref_cutoff_hz: args.ref_cutoff,
        ..ReplaySettings::default()
    };
    let reference = hall_reference(&rows, &replay)
        .with_context(|| format!("Hall reference of {}", args.session.display()))?;
    let k0 = settle_index(&rows, &replay);
    if k0 >= rows.len() {
        bail!(
            "session of {:.2} s is not longer than the settling time {} s",
            rows.len() as f64 * ts,
            args.settle
        );
    }
    let mut perturbations = vec![Perturbation::None];
    if !args.no_robustness {
        perturbations.push(Perturbation::ScaleAll(1.1));
        perturbations.push(Perturbation::RandomSigns {
            fraction: 0.1,
            seed: args.perturb_seed,
        });
    }
    let mut results = Vec::new();
    for &pert in &perturbations {
        let p = params.scaled(&pert.factors());
        for &kind in &kinds {
            for &sensors in &sensor_sets {
                let mut settings = FilterSettings::new(kind, sensors, &rig);
                if args.no_gyro_bias {
                    settings.gyro_bias = false;
                }
                if let Some(st) = sigma_tau {
                    settings.noise.sigma_tau_nm = st;
                }
                let start = Instant::now();
                let track = run_filter(&rows, &p, &settings)?;
                let elapsed = start.elapsed().as_secs_f64();
                let r = rmse(&track.q1(), &track.qd1(), &reference.q1, &reference.qd1, k0);
                results.push(RunResult {
                    kind,
                    sensors,
                    gyro_bias: settings.gyro_bias && sensors.gyro(),
                    perturbation: pert,
                    rmse_q1: r.q1_rad,
                    rmse_qd1: r.qd1_rad_s,
                    max_q1: r.q1_max_abs_rad,
                    resets: track.resets(),
                    mean_step_us: elapsed * 1e6 / rows.len() as f64,
                });
            }
        }
    }
    print_table(&results, &params, rows.len(), ts, &replay);
    if let Some(out) = &args.json {
        let (source, method, path) = match &params.source {
            ParamSource::Nominal => (ParamsOrigin::Nominal, None, None),
            ParamSource::Identified { path, method } => (
                ParamsOrigin::Identified,
                Some(method.clone()),
                Some(path.clone()),
            ),
        };
        let report = EstimateReport {
            schema: JSON_SCHEMA.to_string(),
            session: args.session.display().to_string(),
            samples: rows.len(),
            samples_scored: rows.len() - k0,
            sampling_period_s: ts,
            settle_s: replay.settle_s,
            reference: Reference {
                q1: "hall".into(),
                qd1: RateReference {
                    source: "hall".into(),
                    butterworth_order: replay.ref_order,
                    cutoff_hz: replay.ref_cutoff_hz,
                    n_cd: replay.ref_n_cd,
                },
            },
            params: ParamsReport {
                source,
                method,
                path,
                warning,
                beta: params.beta.iter().copied().collect(),
                g_m_s2: params.g,
                l_s_m: params.l_s,
            },
            runs: results.iter().map(RunReport::from).collect(),
        };
        let text = serde_json::to_string_pretty(&report)?;
        write_output(out, text + "\n", args.overwrite)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// The `leg-estimate/1` JSON report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimateReport {
    /// [`JSON_SCHEMA`].
    pub schema: String,
    /// The session, as given.
    pub session: String,
    /// Samples replayed.
    pub samples: usize,
    /// Samples scored (after the settling time).
    pub samples_scored: usize,
    /// Sampling period [s].
    pub sampling_period_s: f64,
    /// Settling time excluded from the scores [s].
    pub settle_s: f64,
    /// What the estimates are scored against.
    pub reference: Reference,
    /// The parameters the filters ran on.
    pub params: ParamsReport,
    /// One entry per filter, sensor set and parameter error.
    pub runs: Vec<RunReport>,
}

/// The reference signals of the scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Source of the q1 reference (`hall`).
    pub q1: String,
    /// How the q̇1 reference is made.
    pub qd1: RateReference,
}

/// The q̇1 reference: filtered central differences of a measured angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateReference {
    /// Source angle (`hall`).
    pub source: String,
    /// Butterworth order.
    pub butterworth_order: usize,
    /// Butterworth cut-off [Hz].
    pub cutoff_hz: f64,
    /// Central-difference half-width [samples].
    pub n_cd: usize,
}

/// Where the filters' β came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamsOrigin {
    /// The rig's nominal parameters.
    Nominal,
    /// A `leg identify` report.
    Identified,
}

/// The parameters the filters ran on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsReport {
    /// Nominal or identified.
    pub source: ParamsOrigin,
    /// The identified method taken (identified only).
    pub method: Option<String>,
    /// The `leg identify` report read (identified only).
    pub path: Option<String>,
    /// Why the identified parameters could not be used, if so.
    pub warning: Option<String>,
    /// β1…β9.
    pub beta: Vec<f64>,
    /// Gravity [m/s²].
    pub g_m_s2: f64,
    /// IMU distance from the pivot [m].
    pub l_s_m: f64,
}

/// The parameter error of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PerturbationReport {
    /// β as given.
    None,
    /// Every β scaled by `factor`.
    ScaleAll {
        /// The factor.
        factor: f64,
    },
    /// Each β scaled by 1 ± `fraction`, signs drawn with `seed`.
    RandomSigns {
        /// The fraction.
        fraction: f64,
        /// The seed.
        seed: u64,
        /// The factors drawn.
        factors: Vec<f64>,
    },
}

impl From<&Perturbation> for PerturbationReport {
    fn from(p: &Perturbation) -> Self {
        match *p {
            Perturbation::None => Self::None,
            Perturbation::ScaleAll(factor) => Self::ScaleAll { factor },
            Perturbation::RandomSigns { fraction, seed } => Self::RandomSigns {
                fraction,
                seed,
                factors: p.factors().to_vec(),
            },
        }
    }
}

/// One scored run (non-finite scores are `null`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Filter id (`ukf`, `ekf`).
    pub filter: String,
    /// Sensor set id.
    pub sensors: String,
    /// Whether a gyro bias was estimated.
    pub gyro_bias: bool,
    /// The parameter error, as text.
    pub parameters: String,
    /// The parameter error.
    pub perturbation: PerturbationReport,
    /// RMS error of q1 [rad].
    pub rmse_q1_rad: Option<f64>,
    /// RMS error of q1 [°].
    pub rmse_q1_deg: Option<f64>,
    /// RMS error of q̇1 [rad/s].
    pub rmse_qd1_rad_s: Option<f64>,
    /// Largest |q1 error| [rad].
    pub max_abs_q1_error_rad: Option<f64>,
    /// Filter resets.
    pub resets: u32,
    /// Mean cost of one filter step [µs].
    pub mean_step_us: f64,
}

impl From<&RunResult> for RunReport {
    fn from(r: &RunResult) -> Self {
        Self {
            filter: r.kind.id().to_string(),
            sensors: r.sensors.id().to_string(),
            gyro_bias: r.gyro_bias,
            parameters: r.perturbation.label(),
            perturbation: PerturbationReport::from(&r.perturbation),
            rmse_q1_rad: finite(r.rmse_q1),
            rmse_q1_deg: finite(r.rmse_q1.to_degrees()),
            rmse_qd1_rad_s: finite(r.rmse_qd1),
            max_abs_q1_error_rad: finite(r.max_q1),
            resets: r.resets,
            mean_step_us: r.mean_step_us,
        }
    }
}

fn print_table(
    results: &[RunResult],
    params: &FilterParams,
    n: usize,
    ts: f64,
    replay: &ReplaySettings,
) {
    println!(
        "{n} samples at {:.0} Hz, scored after {} s; β: {}; q̇1 reference: Hall, order-{} {} Hz \
         zero-phase low-pass, central difference ±{}",
        1.0 / ts,
        replay.settle_s,
        params.source,
        replay.ref_order,
        replay.ref_cutoff_hz,
        replay.ref_n_cd
    );
    println!(
        "{:<6} {:<10} {:<26} {:>12} {:>14} {:>12} {:>7} {:>9}",
        "filter",
        "sensors",
        "parameters",
        "q1 RMSE °",
        "q̇1 RMSE °/s",
        "max |e1| °",
        "resets",
        "µs/step"
    );
    for r in results {
        println!(
            "{:<6} {:<10} {:<26} {:>12.4} {:>14.3} {:>12.3} {:>7} {:>9.2}",
            r.kind.id().to_uppercase(),
            r.sensors.id(),
            r.perturbation.label(),
            r.rmse_q1.to_degrees(),
            r.rmse_qd1.to_degrees(),
            r.max_q1.to_degrees(),
            r.resets,
            r.mean_step_us
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_report_reads_back_as_it_was_written() {
        let run = |pert: Perturbation, q1: f64| {
            RunReport::from(&RunResult {
                kind: FilterKind::Ukf,
                sensors: SensorSet::ALL[0],
                gyro_bias: true,
                perturbation: pert,
                rmse_q1: q1,
                rmse_qd1: 0.03,
                max_q1: 0.05,
                resets: 1,
                mean_step_us: 4.5,
            })
        };
        let r = EstimateReport {
            schema: JSON_SCHEMA.to_string(),
            session: "s.mcap".into(),
            samples: 1000,
            samples_scored: 900,
            sampling_period_s: 1e-3,
            settle_s: 0.1,
            reference: Reference {
                q1: "hall".into(),
                qd1: RateReference {
                    source: "hall".into(),
                    butterworth_order: 4,
                    cutoff_hz: 10.0,
                    n_cd: 5,
                },
            },
            params: ParamsReport {
                source: ParamsOrigin::Identified,
                method: Some("ml_latent".into()),
                path: Some("id.json".into()),
                warning: None,
                beta: vec![0.1; 9],
                g_m_s2: 9.81,
                l_s_m: 0.2,
            },
            runs: vec![
                run(Perturbation::None, 0.01),
                run(Perturbation::ScaleAll(1.1), f64::NAN),
                run(
                    Perturbation::RandomSigns {
                        fraction: 0.1,
                        seed: 1,
                    },
                    0.02,
                ),
            ],
        };
        let text = serde_json::to_string(&r).expect("serializes");
        let back: EstimateReport = serde_json::from_str(&text).expect("reads back");
        assert_eq!(back, r);
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        assert_eq!(v["params"]["source"], "identified");
        assert_eq!(v["runs"][1]["perturbation"]["kind"], "scale_all");
        assert!(v["runs"][1]["rmse_q1_rad"].is_null());
        assert_eq!(
            v["runs"][2]["perturbation"]["factors"]
                .as_array()
                .map(Vec::len),
            Some(9)
        );
    }
}
