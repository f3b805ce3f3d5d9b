//! The arguments and the run of `leg identify`: load, preprocess, run every selected method, validate
//! it, print the table, and write the JSON, HTML and URDF outputs asked for.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::identify::physical::{KnownGeometry, physical_from_beta, physical_sigma};
use leg_estimator::identify::report::{IdentifyReport, MethodReport, ReportSettings};
use leg_estimator::identify::validate::{ValidateSettings, validate};
use leg_estimator::identify::{Estimate, IdentifySettings, Method, Prepared, run_method};
use leg_estimator::model::urdf::leg_urdf_with;

use super::report::{ReportInput, render};
use super::results::{MethodResult, PhysicalSummary, best_method};
use leg_estimator::discrepancy::friction::{CoulombChoice, simulation_width};

use crate::input::{
    LoadedInput, SessionInput, coulomb_law_line, coulomb_smoothing, knee_cutoff, knee_filter_line,
    resolve_coulomb, window_s, write_output,
};

/// Version tag of the JSON report (`schema` field).
pub use leg_estimator::identify::report::SCHEMA as JSON_SCHEMA;

/// Arguments of `leg identify`.
#[derive(Debug, Args)]
#[command(
    mut_arg("session", |a| a.help(
        "Session to identify from: an MCAP recording (`.mcap`) or an interchange CSV (`.csv`)"
    )),
    mut_arg("rig", |a| a.help(
        "Rig configuration (TOML) giving l_s and g; default: the rig embedded in the session, else \
         `configs/rig.toml`"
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
    /// from the rig file; see `docs/identify-command.md`).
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
    /// Cut-off of the wide-band knee signals of the latent ML [Hz]: `auto` lowers it from 80 Hz
    /// until the encoder's noise is at most 0.1 % of the knee acceleration's power (a slowly
    /// excited knee; docs/identification-methods.md, "The wide-band knee cut-off"); a number fixes
    /// it (not below `--cutoff`).
    #[arg(long, default_value = "auto")]
    pub knee_cutoff: String,
    /// Butterworth order.
    #[arg(long, default_value_t = 4)]
    pub order: usize,
    /// Central-difference half-width n_cd [samples].
    #[arg(long, default_value_t = 5)]
    pub n_cd: usize,
    /// Decimation factor after filtering.
    #[arg(long, default_value_t = 1)]
    pub decimate: usize,
    /// Coulomb shape v_s of the model [rad/s]: 0 = sign() as in the thesis; `auto` chooses sign() or
    /// tanh(q̇/v_s), and whether ML-latent-q1's pivot takes a width of its own, by the latent-ML fit
    /// of the identification data (docs/discrepancy.md, "The baseline's friction law"), and adds to
    /// ML-latent-q1's σ what the choice leaves open (docs/identify-command.md); `rig` takes the
    /// simulated bench's `simulation.coulomb_smoothing_rad_s`.
    #[arg(long, default_value = "0")]
    pub coulomb_smoothing: String,
    /// With `--coulomb-smoothing auto`: also let ML-latent-q1 choose a stick phase (see `leg
    /// discrepancy --stick-phase`).
    #[arg(long)]
    pub stick_phase: bool,
    /// Do not estimate a gyro bias in ml_latent.
    #[arg(long)]
    pub no_gyro_bias: bool,
    /// The noise level of ml_latent's pivot row: `auto` chooses it by the marginal likelihood (up
    /// to five fits); `knee` takes the knee torque's (one fit, faster; biased where the pivot
    /// hardly accelerates).
    #[arg(long, value_enum, default_value_t = PivotNoise::Auto)]
    pub pivot_noise: PivotNoise,
    /// Constrain every estimate to physical consistency: the nearest consistent β in the estimate's
    /// own σ metric (positive inertias, D positive definite over the visited knee range, non-negative
    /// mass moments and friction). Validation then uses the constrained β; the JSON keeps the
    /// unconstrained one as `beta_unconstrained`.
    #[arg(long)]
    pub constrain: bool,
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
    // Before anything is read or computed.
    input.check_outputs(&[args.urdf.as_deref()])?;
    let fixed_knee_cutoff = knee_cutoff(&args.knee_cutoff)?;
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
    settings.prep = settings.prep.with_fixed_knee_cutoff(fixed_knee_cutoff);
    let fixed = coulomb_smoothing(&args.coulomb_smoothing, &rig)?;
    settings.prep.coulomb_smoothing_rad_s = fixed.unwrap_or(0.0);
    settings.latent.gyro_bias = !args.no_gyro_bias;
    settings.latent.choose_pivot_sigma = args.pivot_noise == PivotNoise::Auto;
    let mut p_id =
        Prepared::new(&ident, &settings.prep).context("preprocessing the identification data")?;
    let mut p_val = Prepared::new(&valid, &settings.prep.with_knee_cutoff_of(&p_id))
        .context("preprocessing the validation data")?;
    let choice = resolve_coulomb(
        fixed,
        args.stick_phase,
        &mut p_id,
        &mut p_val,
        &settings.latent,
    )?;
    settings.prep.coulomb_smoothing_rad_s = p_id.coulomb_vs;
    println!(
        "{}",
        coulomb_law_line(p_id.coulomb_vs, choice.as_ref(), true)
    );
    println!("{}", knee_filter_line(&p_id));
    let vset = ValidateSettings {
        window_s: window_s(args.window),
        coulomb_smoothing_rad_s: simulation_width(
            p_id.coulomb_vs,
            rig.simulation.coulomb_smoothing_rad_s,
        ),
        ..ValidateSettings::default()
    };

    let mut results: Vec<MethodResult> = Vec::new();
    let mut unconstrained: Vec<Option<leg_estimator::model::leg::Beta>> = Vec::new();
    let bar = indicatif::ProgressBar::new(methods.len() as u64);
    let c_max = leg_estimator::identify::constrain::max_cos2(&p_id);
    for &m in &methods {
        bar.set_message(m.label());
        let mut original = None;
        let r = run_method(m, &p_id, &settings)
            .map(|e| law_sigma(e, choice.as_ref()))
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
        let mut report = IdentifyReport::new(input.session.display().to_string());
        report.validation_source = Some(validation_source);
        report.sampling_period_s = Some(p_id.ts);
        report.samples_identification = Some(p_id.len());
        report.samples_validation = Some(p_val.len());
        report.settings = Some(ReportSettings {
            butterworth_order: settings.prep.order,
            cutoff_hz: settings.prep.cutoff_hz,
            n_cd: settings.prep.n_cd,
            decimate: settings.prep.decimate,
            coulomb_smoothing_rad_s: settings.prep.coulomb_smoothing_rad_s,
            pivot_coulomb_smoothing_rad_s: p_id.pivot_coulomb_vs,
            stick_band_rad_s: p_id.stick_band_rad_s,
            friction_law: leg_estimator::discrepancy::friction::joint_friction_law(
                p_id.coulomb_vs,
                p_id.pivot_coulomb_vs,
                p_id.stick_band_rad_s,
            ),
            knee_wide_cutoff_hz: Some(p_id.knee_cutoff.cutoff_hz),
            knee_noise_ratio: leg_estimator::identify::report::finite(p_id.knee_cutoff.noise_ratio),
            gyro_bias: settings.latent.gyro_bias,
            window_s: vset.window_s.is_finite().then_some(vset.window_s),
        });
        report.constrained = args.constrain;
        report.methods = results
            .iter()
            .zip(&unconstrained)
            .map(|((m, r), u)| MethodReport::new(*m, r, u.as_ref()))
            .collect();
        let text = serde_json::to_string_pretty(&report)?;
        write_output(out, text + "\n", input.overwrite)?;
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
        write_output(out, html, input.overwrite)?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(out) = &args.urdf {
        let ph = match physical {
            Some(r) => r?,
            None => bail!("--urdf: no method succeeded"),
        };
        let text = urdf_text(&ph, &rig, &input.session);
        write_output(out, text, input.overwrite)?;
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

/// `e` with the friction law's σ folded in when the law was chosen from the session and `e` is the
/// latent-q1 ML, the method the choice was made with (the law's spread was measured on the choice's
/// latent-ML fits, which estimate no gyro bias).
fn law_sigma(e: Estimate, choice: Option<&CoulombChoice>) -> Estimate {
    match choice.and_then(CoulombChoice::beta_sigma) {
        Some(law) if e.method == Method::MlLatent => e.with_law_sigma(law),
        _ => e,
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
            // A method that also has a Fisher σ states a robust one (`Estimate::sigma_model`), with
            // the friction law's part in it where the law was chosen (`Estimate::sigma_law`).
            let label = match (&e.sigma_model, &e.sigma_law) {
                (_, Some(_)) => "  ±σ rob.+law",
                (Some(_), None) => "  ±σ robust",
                (None, None) => "  ±σ",
            };
            print!("{label:<14}");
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
            if let Some(law) = &e.sigma_law {
                print!("{:<14}", "   of it, law");
                for x in law.iter() {
                    print!(" {x:>11.5}");
                }
                println!();
            }
        }
    }
    for (m, r) in results {
        if let Ok((e, _)) = r
            && let Some(sigma) = e.pivot_sigma_nm
        {
            println!("{}", pivot_sigma_line(m.label(), sigma));
        }
    }
}

/// How ml_latent's pivot row is weighted (`--pivot-noise`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PivotNoise {
    /// Chosen by the marginal likelihood.
    Auto,
    /// The knee torque's noise level.
    Knee,
}

/// The line saying which pivot-row noise level a method chose (the latent ML).
fn pivot_sigma_line(label: &str, sigma_nm: f64) -> String {
    format!(
        "{label}: the pivot row's noise level σ_p = {sigma_nm:.2e} N·m, chosen by the marginal \
         likelihood"
    )
}
