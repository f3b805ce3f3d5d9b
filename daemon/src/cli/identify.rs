//! `leg identify`: identify β1…β9 from a session with every selected method, validate each model by
//! windowed open-loop simulation against the Hall benchmark, print a Table-3.5-style comparison and
//! optionally write the JSON report described in `docs/identify.md`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::identify::validate::{ValidateSettings, Validation, validate};
use leg_estimator::identify::{Dataset, Estimate, IdentifySettings, Method, Prepared, run_method};
use leg_estimator::interchange::{InterchangeRow, read_csv_file};
use leg_estimator::model::leg::{BETA_NAMES, BETA_UNITS};
use serde_json::{Value, json};

/// Version tag of the JSON report (`schema` field); bump on incompatible changes.
pub const JSON_SCHEMA: &str = "leg-identify/1";

/// Arguments of `leg identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Session to identify from (`.csv` interchange file; `.mcap` once the recorder's reader lands).
    pub session: PathBuf,
    /// Rig configuration (TOML) giving l_s and g; defaults to the embedded `configs/rig.toml`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Validate on this other session instead of a split of SESSION.
    #[arg(long, conflicts_with = "split")]
    pub validate: Option<PathBuf>,
    /// Identify on the first FRACTION of SESSION and validate on the rest (default 0.7).
    #[arg(long)]
    pub split: Option<f64>,
    /// Comma-separated methods: wls_hall, wls_imu, ml_latent (default: all).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Re-initialization period W of the validation simulation [s]; 0 = one open-loop run.
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// Butterworth cut-off of the preprocessing [Hz].
    #[arg(long, default_value_t = 10.0)]
    pub cutoff: f64,
    /// Butterworth order.
    #[arg(long, default_value_t = 4)]
    pub order: usize,
    /// Central-difference half-width n_cd [samples].
    #[arg(long, default_value_t = 5)]
    pub n_cd: usize,
    /// Decimation factor after filtering.
    #[arg(long, default_value_t = 1)]
    pub decimate: usize,
    /// Coulomb shape v_s of the model [rad/s]: 0 = sign() as in the thesis; the simulated bench uses
    /// `simulation.coulomb_smoothing_rad_s` of the rig (pass `--coulomb-smoothing rig` for that).
    #[arg(long, default_value = "0")]
    pub coulomb_smoothing: String,
    /// Do not estimate a gyro bias in ml_latent.
    #[arg(long)]
    pub no_gyro_bias: bool,
}

/// One method's outcome: its estimate and validation, or why it failed.
type MethodResult = (Method, Result<(Estimate, Validation), String>);

/// Grid rate for MCAP sessions [Hz].
pub const MCAP_GRID_HZ: f64 = 1000.0;

/// Load a session (MCAP or interchange CSV) as rows on a uniform grid, with the rig from its metadata.
pub fn load_session(path: &Path) -> Result<(Vec<InterchangeRow>, Option<RigConfig>)> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "csv" => Ok((
            read_csv_file(path).with_context(|| format!("reading {}", path.display()))?,
            None,
        )),
        "mcap" => {
            // MCAP sessions are aligned onto a uniform grid at the bench rate (1 kHz); gaps are reported.
            let session = leg_recorder::Session::load(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let aligned = leg_recorder::align::align(&session, MCAP_GRID_HZ)
                .with_context(|| format!("aligning {}", path.display()))?;
            if !aligned.gaps.is_clean() {
                eprintln!(
                    "warning: {}: {} of {} grid points fall in stream gaps (see `leg inspect`)",
                    path.display(),
                    aligned.gaps.grid_points_in_gaps,
                    aligned.gaps.grid_points
                );
            }
            Ok((aligned.rows, Some(aligned.rig)))
        }
        _ => bail!(
            "{}: unsupported session format (expected .mcap or .csv)",
            path.display()
        ),
    }
}

/// Run `leg identify`.
pub fn run(args: &IdentifyArgs) -> Result<()> {
    let methods = parse_methods(&args.methods)?;
    let (rows, session_rig) = load_session(&args.session)?;
    let rig = match (&args.rig, session_rig) {
        (Some(p), _) => RigConfig::load(p)?,
        (None, Some(r)) => r,
        (None, None) => RigConfig::load_or_default(None)?,
    };
    let full = Dataset::from_rows(&rows, &rig)
        .with_context(|| format!("session {}", args.session.display()))?;
    let (ident, valid, validation_source) = match &args.validate {
        Some(p) => {
            let (vrows, _) = load_session(p)?;
            let v = Dataset::from_rows(&vrows, &rig)
                .with_context(|| format!("validation session {}", p.display()))?;
            (
                full,
                v,
                json!({"kind": "file", "path": p.display().to_string()}),
            )
        }
        None => {
            let f = args.split.unwrap_or(0.7);
            if !(f > 0.0 && f < 1.0) {
                bail!("--split must be strictly between 0 and 1, got {f}");
            }
            let (a, b) = full.split(f);
            (a, b, json!({"kind": "split", "fraction": f}))
        }
    };
    let mut settings = IdentifySettings::default();
    settings.prep.cutoff_hz = args.cutoff;
    settings.prep.order = args.order;
    settings.prep.n_cd = args.n_cd;
    settings.prep.decimate = args.decimate.max(1);
    settings.prep.coulomb_smoothing_rad_s = if args.coulomb_smoothing == "rig" {
        rig.simulation.coulomb_smoothing_rad_s
    } else {
        args.coulomb_smoothing
            .parse()
            .with_context(|| format!("--coulomb-smoothing `{}`", args.coulomb_smoothing))?
    };
    settings.latent.gyro_bias = !args.no_gyro_bias;
    let vset = ValidateSettings {
        window_s: if args.window > 0.0 {
            args.window
        } else {
            f64::INFINITY
        },
        coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s,
        ..ValidateSettings::default()
    };
    let p_id =
        Prepared::new(&ident, &settings.prep).context("preprocessing the identification data")?;
    let p_val =
        Prepared::new(&valid, &settings.prep).context("preprocessing the validation data")?;

    let mut results: Vec<MethodResult> = Vec::new();
    let bar = indicatif::ProgressBar::new(methods.len() as u64);
    for &m in &methods {
        bar.set_message(m.label());
        let r = run_method(m, &p_id, &settings)
            .map(|e| {
                let v = validate(&e.beta, &p_val, &vset);
                (e, v)
            })
            .map_err(|e| e.to_string());
        results.push((m, r));
        bar.inc(1);
    }
    bar.finish_and_clear();

    print_table(&results, &vset, p_val.len(), p_val.ts);
    if let Some(out) = &args.json {
        let report = json!({
            "schema": JSON_SCHEMA,
            "session": args.session.display().to_string(),
            "validation_source": validation_source,
            "sampling_period_s": p_id.ts,
            "samples_identification": p_id.len(),
            "samples_validation": p_val.len(),
            "settings": {
                "butterworth_order": settings.prep.order,
                "cutoff_hz": settings.prep.cutoff_hz,
                "n_cd": settings.prep.n_cd,
                "decimate": settings.prep.decimate,
                "coulomb_smoothing_rad_s": settings.prep.coulomb_smoothing_rad_s,
                "gyro_bias": settings.latent.gyro_bias,
                "window_s": vset.window_s.is_finite().then_some(vset.window_s),
            },
            "beta_names": BETA_NAMES,
            "beta_units": BETA_UNITS,
            "methods": results.iter().map(|(m, r)| method_json(*m, r)).collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(out, text + "\n").with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if results.iter().all(|(_, r)| r.is_err()) {
        bail!("every method failed");
    }
    Ok(())
}

fn parse_methods(list: &[String]) -> Result<Vec<Method>> {
    if list.is_empty() {
        return Ok(Method::ALL.to_vec());
    }
    list.iter()
        .map(|s| {
            Method::from_id(s.trim()).with_context(|| {
                format!(
                    "unknown method `{s}` (known: {})",
                    Method::ALL.map(|m| m.id()).join(", ")
                )
            })
        })
        .collect()
}

fn finite(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn method_json(m: Method, r: &Result<(Estimate, Validation), String>) -> Value {
    match r {
        Err(e) => json!({"id": m.id(), "label": m.label(), "error": e}),
        Ok((e, v)) => json!({
            "id": m.id(),
            "label": m.label(),
            "error": null,
            "beta": e.beta.iter().map(|&x| finite(x)).collect::<Vec<_>>(),
            "sigma": e.sigma.iter().map(|&x| finite(x)).collect::<Vec<_>>(),
            "runtime_s": e.runtime_s,
            "iterations": e.iterations,
            "cost": finite(e.cost),
            "gyro_bias_rad_s": e.gyro_bias_rad_s,
            "consistency": {
                "consistent": e.consistency.consistent,
                "d_positive_definite": e.consistency.d_positive_definite,
                "min_det_d": finite(e.consistency.min_det_d),
                "inertias_positive": e.consistency.inertias_positive,
                "mass_moments_nonnegative": e.consistency.mass_moments_nonnegative,
                "friction_nonnegative": e.consistency.friction_nonnegative,
                "implied_l1_m": finite(e.consistency.implied_l1_m),
            },
            "validation": {
                "windows": v.windows,
                "failed_windows": v.failed_windows,
                "sse": {"q1": v.q1.sse, "q2": v.q2.sse, "qd1": v.qd1.sse, "qd2": v.qd2.sse},
                "nrmse": {"q1": finite(v.q1.nrmse), "q2": finite(v.q2.nrmse),
                          "qd1": finite(v.qd1.nrmse), "qd2": finite(v.qd2.nrmse)},
                "fit_percent": {"q1": finite(v.q1.fit_percent), "q2": finite(v.q2.fit_percent),
                                "qd1": finite(v.qd1.fit_percent), "qd2": finite(v.qd2.fit_percent)},
                "tau1_rms_nm": finite(v.tau1_rms_nm),
                "tau2_rms_error_nm": finite(v.tau2_rms_error_nm),
                "tau2_fit_percent": finite(v.tau2_fit_percent),
            },
        }),
    }
}

fn print_table(results: &[MethodResult], vset: &ValidateSettings, n_val: usize, ts: f64) {
    let w = if vset.window_s.is_finite() {
        format!("windowed, W = {} s", vset.window_s)
    } else {
        "one open-loop run".to_string()
    };
    println!(
        "Validation: {n_val} samples at {:.0} Hz, {w}; Σe² against the Hall benchmark",
        1.0 / ts
    );
    println!(
        "{:<14} {:>10} {:>10} {:>10} {:>10} {:>8} {:>8} {:>9} {:>9} {:>5} {:>6}",
        "method",
        "Σe²(q1)",
        "Σe²(q2)",
        "Σe²(q̇1)",
        "Σe²(q̇2)",
        "fit q1%",
        "fit q2%",
        "τ1 rms",
        "τ2 err",
        "iter",
        "time s"
    );
    for (m, r) in results {
        match r {
            Ok((e, v)) => println!(
                "{:<14} {:>10.4} {:>10.4} {:>10.3} {:>10.3} {:>8.1} {:>8.1} {:>9.4} {:>9.4} {:>5} {:>6.3}{}",
                m.label(),
                v.q1.sse,
                v.q2.sse,
                v.qd1.sse,
                v.qd2.sse,
                v.q1.fit_percent,
                v.q2.fit_percent,
                v.tau1_rms_nm,
                v.tau2_rms_error_nm,
                e.iterations,
                e.runtime_s,
                if v.failed_windows > 0 {
                    format!("  ({} windows diverged)", v.failed_windows)
                } else {
                    String::new()
                }
            ),
            Err(err) => println!("{:<14} failed: {err}", m.label()),
        }
    }
    println!();
    print!("{:<14}", "β");
    for i in 1..=9 {
        print!(" {:>11}", format!("β{i}"));
    }
    println!();
    for (m, r) in results {
        if let Ok((e, _)) = r {
            print!("{:<14}", m.label());
            for x in e.beta.iter() {
                print!(" {x:>11.5}");
            }
            println!();
            print!("{:<14}", "  ±σ");
            for x in e.sigma.iter() {
                print!(" {x:>11.5}");
            }
            println!(
                "{}",
                if e.consistency.consistent {
                    ""
                } else {
                    "  (physically inconsistent)"
                }
            );
        }
    }
}
