//! `leg identify`: identify β1…β9 from a session with every selected method, validate each model by
//! windowed open-loop simulation against the Hall benchmark, print a Table-3.5-style comparison and
//! optionally write the JSON report described in `docs/identify.md`, an HTML report with plots
//! (`identify_report`) and a URDF of the physical parameters one method implies.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::identify::physical::{KnownGeometry, physical_from_beta, physical_sigma};
use leg_estimator::identify::validate::{ValidateSettings, Validation, validate};
use leg_estimator::identify::{Estimate, IdentifySettings, Method, Prepared, run_method};
use leg_estimator::interchange::{InterchangeRow, read_csv_file};
use leg_estimator::model::leg::{BETA_NAMES, BETA_UNITS};
use leg_estimator::model::urdf::leg_urdf_with;
use serde_json::{Value, json};

use super::identify_report::{PhysicalSummary, ReportInput, render};
use super::session_input::{LoadedInput, SessionInput};

/// Version tag of the JSON report (`schema` field); bump on incompatible changes.
pub const JSON_SCHEMA: &str = "leg-identify/1";

/// Arguments of `leg identify`.
#[derive(Debug, Args)]
#[command(
    mut_arg("session", |a| a.help(
        "Session to identify from: an MCAP recording (`.mcap`) or an interchange CSV (`.csv`)"
    )),
    mut_arg("rig", |a| a.help(
        "Rig configuration (TOML) giving l_s and g; defaults to the embedded `configs/rig.toml`"
    )),
    mut_arg("report", |a| a.help(
        "Write a self-contained HTML report (tables and plots on the validation data) here"
    ))
)]
pub struct IdentifyArgs {
    /// Session, rig, validation data and report paths.
    #[command(flatten)]
    pub input: SessionInput,
    /// Comma-separated methods: wls_hall, wls_imu, mle_imu, ml_latent, rls, hekf (default: all).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Write a URDF with the physical parameters implied by one method's β̂ here (l1, l2, m1, m2
    /// from the rig file; see `docs/identify.md`).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Method whose β̂ goes into the URDF (default: the smallest validation Σe²(q1)).
    #[arg(long, requires = "urdf")]
    pub urdf_method: Option<String>,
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
    /// Constrain every estimate to physical consistency: the nearest consistent β in the estimate's
    /// own σ metric (positive inertias, D positive definite over the visited knee range, non-negative
    /// mass moments and friction). Validation then uses the constrained β; the JSON keeps the
    /// unconstrained one as `beta_unconstrained`.
    #[arg(long)]
    pub constrain: bool,
}

/// One method's outcome: its estimate and validation, or why it failed.
pub type MethodResult = (Method, Result<(Estimate, Validation), String>);

/// Index of the successful method with the smallest validation Σe²(q1), if any.
pub fn best_method(results: &[MethodResult]) -> Option<usize> {
    results
        .iter()
        .enumerate()
        .filter_map(|(i, (_, r))| r.as_ref().ok().map(|(_, v)| (i, v.q1.sse)))
        .filter(|(_, sse)| sse.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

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

/// The model's Coulomb smoothing v_s from a `--coulomb-smoothing` value: a number [rad/s], or `rig`
/// for the rig's `simulation.coulomb_smoothing_rad_s`.
pub fn coulomb_smoothing(spec: &str, rig: &RigConfig) -> Result<f64> {
    if spec == "rig" {
        Ok(rig.simulation.coulomb_smoothing_rad_s)
    } else {
        spec.parse()
            .with_context(|| format!("--coulomb-smoothing `{spec}`: a number or `rig`"))
    }
}

/// The validation window from a `--window` value (0 = one open-loop run).
pub fn window_s(window: f64) -> f64 {
    if window > 0.0 { window } else { f64::INFINITY }
}

/// Run `leg identify`.
pub fn run(args: &IdentifyArgs) -> Result<()> {
    let methods = parse_methods(&args.methods)?;
    let urdf_method = args
        .urdf_method
        .as_deref()
        .map(|s| parse_methods(&[s.to_string()]).map(|v| v[0]))
        .transpose()?;
    if let Some(m) = urdf_method
        && !methods.contains(&m)
    {
        bail!(
            "--urdf-method {} is not among the selected --methods",
            m.id()
        );
    }
    let input = &args.input;
    let LoadedInput {
        rig,
        ident,
        valid,
        validation_source,
    } = input.load(|_| {}, |_| Ok(()))?;
    let mut settings = IdentifySettings::default();
    settings.prep.cutoff_hz = args.cutoff;
    settings.prep.order = args.order;
    settings.prep.n_cd = args.n_cd;
    settings.prep.decimate = args.decimate.max(1);
    settings.prep.coulomb_smoothing_rad_s = coulomb_smoothing(&args.coulomb_smoothing, &rig)?;
    settings.latent.gyro_bias = !args.no_gyro_bias;
    let vset = ValidateSettings {
        window_s: window_s(args.window),
        coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s,
        ..ValidateSettings::default()
    };
    let p_id =
        Prepared::new(&ident, &settings.prep).context("preprocessing the identification data")?;
    let p_val =
        Prepared::new(&valid, &settings.prep).context("preprocessing the validation data")?;

    let mut results: Vec<MethodResult> = Vec::new();
    let mut unconstrained: Vec<Option<leg_estimator::model::leg::Beta>> = Vec::new();
    let bar = indicatif::ProgressBar::new(methods.len() as u64);
    let c_max = leg_estimator::identify::constrain::max_cos2(&p_id);
    for &m in &methods {
        bar.set_message(m.label());
        let mut original = None;
        let r = run_method(m, &p_id, &settings)
            .map(|mut e| {
                if args.constrain {
                    let (b, changed) =
                        leg_estimator::identify::constrain::constrain(&e.beta, &e.sigma, c_max);
                    if changed {
                        original = Some(e.beta);
                        e.beta = b;
                        e.consistency = leg_estimator::identify::Consistency::check(&b, &p_id);
                    }
                }
                let v = validate(&e.beta, &p_val, &vset);
                (e, v)
            })
            .map_err(|e| e.to_string());
        results.push((m, r));
        unconstrained.push(original);
        bar.inc(1);
    }
    bar.finish_and_clear();

    print_table(&results, &vset, p_val.len(), p_val.ts);
    let best = best_method(&results);
    let physical = if args.urdf.is_some() || input.report.is_some() {
        let pick = match urdf_method {
            Some(m) => results.iter().position(|(x, _)| *x == m),
            None => best,
        };
        match pick.map(|i| &results[i]) {
            Some((m, Ok((e, _)))) => Some(
                physical_from_beta(&e.beta, &KnownGeometry::from_params(&rig.leg.params()))
                    .map(|params| PhysicalSummary {
                        method: *m,
                        sigma: physical_sigma(&params, &e.sigma),
                        implied_l1_m: e.consistency.implied_l1_m,
                        params,
                    })
                    .map_err(|err| {
                        anyhow::anyhow!("physical parameters from {}: {err}", m.label())
                    }),
            ),
            Some((m, Err(err))) => Some(Err(anyhow::anyhow!(
                "--urdf-method {}: the method failed: {err}",
                m.id()
            ))),
            None => None,
        }
    } else {
        None
    };
    if let Some(out) = &input.json {
        let report = json!({
            "schema": JSON_SCHEMA,
            "session": input.session.display().to_string(),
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
            "constrained": args.constrain,
            "methods": results
                .iter()
                .zip(&unconstrained)
                .map(|((m, r), u)| method_json(*m, r, u.as_ref()))
                .collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(out, text + "\n").with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(out) = &input.report {
        let validation = input.validation_text();
        let html = render(&ReportInput {
            session: &input.session.display().to_string(),
            validation: &validation,
            p_val: &p_val,
            vset: &vset,
            results: &results,
            best,
            physical: physical
                .as_ref()
                .map(|r| r.as_ref().cloned().map_err(|e| format!("{e:#}"))),
        });
        std::fs::write(out, html).with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(out) = &args.urdf {
        let ph = match physical {
            Some(r) => r?,
            None => bail!("--urdf: no method succeeded"),
        };
        let text = urdf_text(&ph, &rig, &input.session);
        std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
        eprintln!(
            "wrote {} (physical parameters from {})",
            out.display(),
            ph.method.label()
        );
    }
    if results.iter().all(|(_, r)| r.is_err()) {
        bail!("every method failed");
    }
    Ok(())
}

/// The URDF document for `ph`, with the assumptions behind it in an XML comment. Negative friction
/// estimates are written as 0 in the `<dynamics>` tags (simulators reject negative values).
fn urdf_text(ph: &PhysicalSummary, rig: &RigConfig, session: &Path) -> String {
    let p = &ph.params;
    let mut q = *p;
    let mut clamped = Vec::new();
    for (name, v) in [
        ("viscous pivot (damping)", &mut q.viscous_pivot),
        ("viscous knee (damping)", &mut q.viscous_knee),
        ("Coulomb pivot (friction)", &mut q.coulomb_pivot),
        ("Coulomb knee (friction)", &mut q.coulomb_knee),
    ] {
        if *v < 0.0 {
            clamped.push(format!("{name} {:e}", *v));
            *v = 0.0;
        }
    }
    let comment = format!(
        "Written by `leg identify` from {session}, method {label} ({id}).\n\
         Physical parameters implied by the identified base parameters beta1..beta9 (thesis (3.85)).\n\
         beta cannot separate every physical parameter: l1, l2, m1 and m2 are taken from the rig file\n\
         ({rig}: l1 = {l1} m, l2 = {l2} m, m1 = {m1} kg, m2 = {m2} kg) and the rest solved from beta:\n\
         \x20 lc2 = beta5/m2, I2 = beta2 - m2 lc2^2, lc1 = (beta4 - m2 l1)/m1, I1 = beta1 - m2 l1^2 - m1 lc1^2\n\
         (I1, I2 about each link's centre of mass; written isotropic, only the pivot-axis component matters).\n\
         beta3 (= m2 l1 lc2) is not used; beta3/beta5 = {il1:.4} m (equals l1 for a consistent estimate).\n\
         Results: lc1 = {lc1:.6} m (sigma {s0:.2e}), I1 = {i1:.6e} kg m^2 (sigma {s1:.2e}),\n\
         \x20 lc2 = {lc2:.6} m (sigma {s2:.2e}), I2 = {i2:.6e} kg m^2 (sigma {s3:.2e});\n\
         \x20 sigma: first-order propagation of the estimator's sigma(beta), beta errors taken as independent.\n\
         Joint <dynamics>: damping = viscous friction beta6 (pivot) / beta7 (knee) [N m s/rad],\n\
         \x20 friction = Coulomb friction beta8 / beta9 [N m]{clamp}.\n\
         Frames: plane x -> X, y -> Z; joint axes (0,-1,0); links hang along -Z at q = 0; gravity (0,0,-g).",
        session = session.display(),
        label = ph.method.label(),
        id = ph.method.id(),
        rig = rig.name,
        l1 = p.l1,
        l2 = p.l2,
        m1 = p.m1,
        m2 = p.m2,
        il1 = ph.implied_l1_m,
        lc1 = p.lc1,
        i1 = p.i1,
        lc2 = p.lc2,
        i2 = p.i2,
        s0 = ph.sigma[0],
        s1 = ph.sigma[1],
        s2 = ph.sigma[2],
        s3 = ph.sigma[3],
        clamp = if clamped.is_empty() {
            String::new()
        } else {
            format!("; negative estimates written as 0: {}", clamped.join(", "))
        },
    );
    leg_urdf_with(&q, "leg", Some(&comment), true)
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

fn method_json(
    m: Method,
    r: &Result<(Estimate, Validation), String>,
    unconstrained: Option<&leg_estimator::model::leg::Beta>,
) -> Value {
    match r {
        Err(e) => json!({"id": m.id(), "label": m.label(), "error": e}),
        Ok((e, v)) => json!({
            "beta_unconstrained": unconstrained
                .map(|b| b.iter().map(|&x| finite(x)).collect::<Vec<_>>()),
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
