//! `leg discrepancy`: search a session for a physical effect the textbook leg model lacks. The
//! baseline model is identified, every candidate effect of the library is scored against it, the
//! best supported one is added and the model re-identified, until nothing more is supported. The
//! command prints the iterations, the fitted effects and the before/after gap on held-out data, and
//! optionally writes the JSON report (`leg-discrepancy/1`) and an HTML report with plots
//! ([`super::report`]).

use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::config::EffectsConfig;
use leg_estimator::discrepancy::json::null_as_nan;
use leg_estimator::discrepancy::residual_band::ResidualBand;
use leg_estimator::discrepancy::workflow::{DiscrepancyReport, SCHEMA, SignalGap};
use leg_estimator::discrepancy::{DiscrepancySettings, run_with_traces};
use leg_estimator::identify::knee_cutoff::KneeCutoff;
use leg_estimator::identify::physical::KnownGeometry;
use leg_estimator::identify::report::ValidationSource;
use leg_estimator::identify::{PrepSettings, Prepared};
use serde::{Deserialize, Serialize};

use super::describe::{ambiguity_detail, main_parameter, model_text, value_sigma, verdict_detail};
use super::report::{ReportInput, render};
use leg_estimator::discrepancy::friction::simulation_width;

use crate::input::{
    LoadedInput, SessionInput, coulomb_law_line, coulomb_smoothing, knee_cutoff, knee_filter_line,
    resolve_coulomb, window_s, write_output,
};

/// Shortest identification or held-out part accepted, as recorded [s].
pub const MIN_PART_SECONDS: f64 = 3.0;
/// Shortest identification or held-out part accepted after preprocessing (which trims the filter
/// and difference transients at both ends) [s].
pub const MIN_PREPARED_SECONDS: f64 = 2.0;

/// The `leg-discrepancy/1` JSON document that `leg discrepancy --json` writes: the workflow's
/// report with what it was run on, written and read through this one type
/// ([`DiscrepancyDocument::to_json`], [`DiscrepancyDocument::from_json`]).
///
/// Non-finite numbers are written as `null` and read back as NaN (see
/// [`leg_estimator::discrepancy::json`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscrepancyDocument {
    /// The workflow's report; its fields are the document's top-level fields.
    #[serde(flatten)]
    pub report: DiscrepancyReport,
    /// The session, as given.
    pub session: String,
    /// Where the held-out data came from.
    pub validation_source: ValidationSource,
    /// Preprocessing and workflow settings.
    pub settings: DocumentSettings,
}

impl DiscrepancyDocument {
    /// The document as written: pretty-printed JSON with a final newline.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self).map(|t| t + "\n")
    }

    /// Parse a document; the error says what is wrong (not JSON, another schema, a malformed or
    /// missing field).
    pub fn from_json(text: &str) -> Result<Self, String> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
        match v.get("schema").and_then(serde_json::Value::as_str) {
            Some(s) if s.starts_with("leg-discrepancy/") => {}
            other => {
                return Err(format!(
                    "schema {other:?} is not a `leg discrepancy` report ({SCHEMA})"
                ));
            }
        }
        serde_json::from_value(v).map_err(|e| format!("not a {SCHEMA} report: {e}"))
    }
}

/// The settings a `leg-discrepancy/1` report was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DocumentSettings {
    /// Butterworth order of the preprocessing.
    pub butterworth_order: usize,
    /// Butterworth cut-off [Hz].
    #[serde(deserialize_with = "null_as_nan")]
    pub cutoff_hz: f64,
    /// Central-difference half-width n_cd [samples].
    pub n_cd: usize,
    /// Coulomb smoothing v_s of the model [rad/s] (0: sign()).
    #[serde(deserialize_with = "null_as_nan")]
    pub coulomb_smoothing_rad_s: f64,
    /// The baseline's own pivot Coulomb smoothing v_s [rad/s], when the fit chose one (absent: the
    /// pivot shares `coulomb_smoothing_rad_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_smoothing_rad_s: Option<f64>,
    /// The baseline's stick band [rad/s] (0: none; `discrepancy::friction::STICK_BANDS_RAD_S`).
    #[serde(default, deserialize_with = "null_as_nan")]
    pub stick_band_rad_s: f64,
    /// The baseline's friction law in words.
    #[serde(default)]
    pub friction_law: String,
    /// The wide-band knee cut-off the latent ML's knee acceleration was formed with [Hz]
    /// (`identify::knee_cutoff`; absent in reports written before it was chosen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knee_wide_cutoff_hz: Option<f64>,
    /// The optical encoder's estimated noise power in that knee acceleration over the
    /// acceleration's own (null: the knee does not accelerate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knee_noise_ratio: Option<f64>,
    /// Most add-and-re-identify iterations.
    pub max_iterations: usize,
    /// Seed of the block bootstrap.
    pub seed: u64,
    /// Validation simulation window W [s]; `None`: one open-loop run.
    #[serde(deserialize_with = "null_as_nan")]
    pub window_s: Option<f64>,
    /// Whether the residual diagnostics were computed.
    pub diagnostics: bool,
    /// The rig's masses and lengths the rig check used (absent: nothing was checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_check: Option<RigCheck>,
}

/// The masses and lengths of the rig check (docs/discrepancy.md, "How it works", step 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigCheck {
    /// Link 1's mass [kg].
    pub m1_kg: f64,
    /// Link 2's mass [kg].
    pub m2_kg: f64,
    /// Link 1's length, pivot to knee [m].
    pub l1_m: f64,
    /// Link 2's length [m].
    pub l2_m: f64,
}

impl DocumentSettings {
    /// The settings of a run with preprocessing `prep`, the baseline's own pivot width `pivot_vs`
    /// (`None`: the knee's), its stick band `stick_band`, the knee cut-off `knee` chosen on the
    /// identification data (`None`: not known) and workflow settings `s`.
    pub fn new(
        prep: &PrepSettings,
        pivot_vs: Option<f64>,
        stick_band: f64,
        knee: Option<KneeCutoff>,
        s: &DiscrepancySettings,
    ) -> Self {
        Self {
            butterworth_order: prep.order,
            cutoff_hz: prep.cutoff_hz,
            n_cd: prep.n_cd,
            coulomb_smoothing_rad_s: prep.coulomb_smoothing_rad_s,
            pivot_coulomb_smoothing_rad_s: pivot_vs,
            stick_band_rad_s: stick_band,
            friction_law: leg_estimator::discrepancy::friction::joint_friction_law(
                prep.coulomb_smoothing_rad_s,
                pivot_vs,
                stick_band,
            ),
            knee_wide_cutoff_hz: knee.map(|k| k.cutoff_hz),
            knee_noise_ratio: knee
                .and_then(|k| leg_estimator::identify::report::finite(k.noise_ratio)),
            max_iterations: s.max_iterations,
            seed: s.seed,
            window_s: s
                .validate
                .window_s
                .is_finite()
                .then_some(s.validate.window_s),
            diagnostics: s.diagnostics,
            rig_check: s.geometry.map(|g| RigCheck {
                m1_kg: g.m1,
                m2_kg: g.m2,
                l1_m: g.l1,
                l2_m: g.l2,
            }),
        }
    }
}

/// Candidates printed per iteration.
const TOP_CANDIDATES: usize = 5;

/// Arguments of `leg discrepancy`.
#[derive(Debug, Args)]
#[command(
    after_help = "The rig's `[effects]` section is ignored: those switches configure hidden effects \
                  of the simulated bench (and an MCAP of a simulated session embeds them), and the \
                  workflow must find missing effects from the data alone.",
    mut_arg("session", |a| a.help(
        "Session to analyse: an MCAP recording (`.mcap`) or an interchange CSV (`.csv`)"
    )),
    mut_arg("rig", |a| a.help(
        "Rig configuration (TOML); default: the rig embedded in the session, else \
         `configs/rig.toml`. Its `[effects]` section is always reset to \"all off\" before use"
    )),
    mut_arg("validate", |a| a.help(
        "Judge the models on this other session instead of a split of SESSION"
    )),
    mut_arg("split", |a| a.help(
        "Identify on the first FRACTION of SESSION and judge on the rest (default 0.7)"
    )),
    mut_arg("report", |a| a.help("Write a self-contained HTML report (tables and plots) here"))
)]
pub struct DiscrepancyArgs {
    /// Session, rig, validation data and report paths.
    #[command(flatten)]
    pub input: SessionInput,
    /// Most add-and-re-identify iterations.
    #[arg(long, default_value_t = 4)]
    pub max_iterations: usize,
    /// Seed of the block bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Coulomb shape v_s of the baseline [rad/s]: `auto` (the default) chooses sign() or
    /// tanh(q̇/v_s), and whether the pivot takes a width of its own, by the fit of the
    /// identification data, so that the verdict owes nothing to a setting; a number (0 = sign())
    /// fixes it; `rig` takes the simulated bench's `simulation.coulomb_smoothing_rad_s`.
    #[arg(long, default_value = "auto")]
    pub coulomb_smoothing: String,
    /// With `--coulomb-smoothing auto`: also let the baseline choose a stick phase (Karnopp: while
    /// a joint's measured velocity is within a band, its friction holds it with any torque up to
    /// F_c), among the bands of `discrepancy::friction::STICK_BANDS_RAD_S` and none, by the
    /// likelihood. Not the default: see docs/discrepancy.md, "The stick phase".
    #[arg(long)]
    pub stick_phase: bool,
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
    /// Re-initialization period W of the validation simulation [s]; 0 = one open-loop run.
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// Skip the residual diagnostics (whiteness, correlations, binned views) in the report.
    #[arg(long)]
    pub no_diagnostics: bool,
}

/// Run `leg discrepancy`.
pub fn run(args: &DiscrepancyArgs) -> Result<()> {
    let input = &args.input;
    // Checked before any file is read.
    input.split_fraction()?;
    input.check_outputs(&[])?;
    if args.max_iterations == 0 {
        bail!("--max-iterations must be at least 1");
    }
    if !(args.window >= 0.0) {
        bail!("--window must be 0 or positive, got {}", args.window);
    }
    let fixed_knee_cutoff = knee_cutoff(&args.knee_cutoff)?;
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(Duration::from_millis(120));
    let mut coulomb = None;
    let LoadedInput {
        rig,
        ident,
        valid,
        validation_source,
    } = input.load(
        |path| spinner.set_message(format!("reading {}", path.display())),
        |rig| {
            // The workflow must not know about hidden effects: `[effects]` switches the simulated
            // bench's extra physics on, and the MCAP of a simulated session embeds its rig
            // including them.
            rig.effects = EffectsConfig::default();
            coulomb = coulomb_smoothing(&args.coulomb_smoothing, rig)?;
            Ok(())
        },
    )?;
    let prep = PrepSettings {
        cutoff_hz: args.cutoff,
        order: args.order,
        n_cd: args.n_cd,
        coulomb_smoothing_rad_s: coulomb.unwrap_or(0.0),
        ..PrepSettings::default()
    }
    .with_fixed_knee_cutoff(fixed_knee_cutoff);
    for (what, x) in [("identification", &ident), ("held-out", &valid)] {
        let secs = x.len() as f64 * x.ts;
        if secs < MIN_PART_SECONDS {
            bail!(
                "the {what} data is too short: {secs:.2} s, need at least {MIN_PART_SECONDS} s \
                 (record a longer session, or change --split / --validate)"
            );
        }
    }
    spinner.set_message("preprocessing");
    let mut p = Prepared::new(&ident, &prep).context("preprocessing the identification data")?;
    let mut pv = Prepared::new(&valid, &prep.with_knee_cutoff_of(&p))
        .context("preprocessing the held-out data")?;
    for (what, x) in [("identification", &p), ("held-out", &pv)] {
        let secs = x.len() as f64 * x.ts;
        if secs < MIN_PREPARED_SECONDS {
            bail!(
                "the {what} data is too short: {secs:.2} s after preprocessing, need at least \
                 {MIN_PREPARED_SECONDS} s (record a longer session, or change --split / --validate)"
            );
        }
    }
    let mut settings = DiscrepancySettings {
        max_iterations: args.max_iterations,
        seed: args.seed,
        diagnostics: !args.no_diagnostics,
        geometry: Some(KnownGeometry::from_params(&rig.leg.params())),
        ..DiscrepancySettings::default()
    };
    settings.validate.window_s = window_s(args.window);
    spinner.set_message("choosing the baseline's Coulomb friction law");
    let choice = resolve_coulomb(coulomb, args.stick_phase, &mut p, &mut pv, &settings.latent)?;
    settings.rechoose_coulomb = choice.is_some();
    settings.stick_phase = args.stick_phase;
    let prep = PrepSettings {
        coulomb_smoothing_rad_s: p.coulomb_vs,
        ..prep
    };
    settings.validate.coulomb_smoothing_rad_s =
        simulation_width(p.coulomb_vs, rig.simulation.coulomb_smoothing_rad_s);
    spinner.set_message(format!(
        "searching for missing effects ({} identification, {} held-out samples)",
        p.len(),
        pv.len()
    ));
    let (report, traces) = run_with_traces(&p, &pv, &settings, input.report.is_some())
        .context("the discrepancy workflow failed")?;
    spinner.finish_and_clear();

    println!("{}", coulomb_law_line(p.coulomb_vs, choice.as_ref(), false));
    println!("{}", knee_filter_line(&p));
    print_summary(&report);
    let doc = DiscrepancyDocument {
        report,
        session: input.session.display().to_string(),
        validation_source,
        settings: DocumentSettings::new(
            &prep,
            p.pivot_coulomb_vs,
            p.stick_band_rad_s,
            Some(p.knee_cutoff),
            &settings,
        ),
    };
    if let Some(out) = &input.json {
        // Non-finite floats (e.g. an undefined σ) are written as null.
        let text = doc.to_json().context("serializing the report")?;
        write_output(out, text, input.overwrite)?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(out) = &input.report {
        let validation = input.validation_text();
        let html = render(&ReportInput {
            session: &input.session.display().to_string(),
            validation: &validation,
            report: &doc.report,
            traces: traces.as_ref(),
        });
        write_output(out, html, input.overwrite)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

fn print_summary(r: &DiscrepancyReport) {
    println!(
        "Discrepancy search: {} identification samples, {} held-out samples",
        r.samples, r.validation_samples
    );
    for it in &r.iterations {
        println!();
        println!(
            "Iteration {}: model {}; ½χ² {:.1}; held-out χ² {:.1}",
            it.index,
            model_text(&it.model),
            it.cost,
            it.held_out.chi2()
        );
        println!(
            "  {:<26} {:>11} {:>11} {:>7} {:>11} {:>5} {:>8} {:>5} {:>6} {:>4}  main parameter",
            "candidate", "Δχ²", "ΔBIC", "thr", "held Δχ²", "boot", "z", "plaus", "moving", "sig"
        );
        for c in it.candidates.iter().take(TOP_CANDIDATES) {
            let main = main_parameter(c)
                .map(|p| format!("{} = {}", p.name, value_sigma(p)))
                .unwrap_or_else(|| "—".into());
            println!(
                "  {:<26} {:>11.1} {:>11.1} {:>7.1} {:>11.1} {:>5.2} {:>8} {:>5} {:>6} {:>4}  {main}",
                c.effect.id(),
                c.delta_chi2,
                c.delta_bic,
                c.threshold,
                c.heldout_delta_chi2,
                c.bootstrap_inclusion,
                if c.z.is_finite() {
                    format!("{:.1}", c.z)
                } else {
                    "—".into()
                },
                if c.plausible { "yes" } else { "no" },
                moving_text(c),
                if c.significant { "SIG" } else { "" },
            );
        }
        if let Some(t) = &it.ambiguity {
            println!("  ? {}", ambiguity_detail(t));
        }
        println!("  → {}", verdict_detail(&it.verdict));
    }
    if let Some(b) = &r.residual_band {
        println!("{}", residual_band_line(b));
    }
    println!();
    let band = r
        .residual_band
        .as_ref()
        .filter(|b| b.adopted)
        .map(|b| format!(" with a stick band of {} rad/s", b.stick_band_rad_s))
        .unwrap_or_default();
    if r.effects.is_empty() {
        println!("Final model: baseline{band} (no effect added)");
    } else {
        println!("Final model{band}, effects:");
        for e in &r.effects {
            let grid = e
                .grid
                .as_ref()
                .map(|(n, v)| format!(", {n} = {v:.4}"))
                .unwrap_or_default();
            println!(
                "  {} — {} (iteration {}, confidence {:.0} %{grid})",
                e.effect.id(),
                e.name,
                e.iteration,
                100.0 * e.confidence
            );
            for p in &e.parameters {
                println!("    {:<28} {}", p.name, value_sigma(p));
            }
        }
    }
    println!();
    let g = &r.gaps;
    print_gaps(
        "Held-out gap (χ² above the final model refitted on the held-out part)",
        &g.residual_gap,
    );
    println!(
        "  {:<14} {:>12.4e} {:>12.4e} {:>9}",
        "total",
        g.gap.before,
        g.gap.after,
        percent(g.gap.reduction_percent)
    );
    print_gaps(
        "Held-out Σe² per residual group (raw units)",
        &g.residual_sse,
    );
    let w = g
        .window_s
        .filter(|w| w.is_finite())
        .map(|w| format!("windows of {w} s"))
        .unwrap_or_else(|| "one open-loop run".into());
    print_gaps(
        &format!("Simulation Σe² against Hall ({w})"),
        &g.simulation_sse,
    );
    if !r.unidentifiable.is_empty() {
        println!();
        println!("Not identifiable from these data:");
        for u in &r.unidentifiable {
            println!("  {}: {}", u.effect, u.note);
        }
    }
    println!();
    println!("{}", r.conclusion);
}

/// What the stick band asked before "unexplained residual" found (`DiscrepancyReport::residual_band`).
fn residual_band_line(b: &ResidualBand) -> String {
    let head = "Before \"unexplained residual\", a stick band:";
    match &b.verdict {
        None => format!("{head} none fits better than the slip law alone; the verdict stands"),
        Some(v) if b.adopted => format!(
            "{head} {} rad/s (knee width {} rad/s) gains {:.1} in the negative log-likelihood and \
             leaves {}: it joins the model",
            b.stick_band_rad_s,
            b.coulomb_vs_rad_s,
            b.cost_gain,
            v.describe()
        ),
        Some(_) if b.cost_gain.is_nan() || b.cost_gain <= 0.0 => format!(
            "{head} {} rad/s fits no better than the model without it ({:.1}); the verdict stands",
            b.stick_band_rad_s, b.cost_gain
        ),
        Some(v) => format!(
            "{head} {} rad/s gains {:.1}, but with it: {}; the model and the verdict stay as they were",
            b.stick_band_rad_s,
            b.cost_gain,
            v.describe()
        ),
    }
}

fn print_gaps(title: &str, rows: &[(String, SignalGap)]) {
    println!("{title}");
    println!(
        "  {:<14} {:>12} {:>12} {:>9}",
        "signal", "before", "after", "less %"
    );
    for (n, s) in rows {
        println!(
            "  {:<14} {:>12.4e} {:>12.4e} {:>9}",
            n,
            s.before,
            s.after,
            percent(s.reduction_percent)
        );
    }
}

/// A percentage with one decimal, or "—" where there is none (no gap to reduce).
fn percent(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.1}")
    } else {
        "—".into()
    }
}

/// The candidate's χ² gain where both joints move over the energy of its change there (about +1
/// for a real effect, −1 for one that fits only the reversals), `!` when that contradicts it.
fn moving_text(c: &leg_estimator::discrepancy::evidence::CandidateScore) -> String {
    match c.moving.and_then(|m| m.ratio()) {
        Some(r) => format!("{r:+.2}{}", if c.contradicted { "!" } else { "" }),
        None => "—".into(),
    }
}

#[cfg(test)]
mod tests {
    use leg_estimator::config::RigConfig;
    use leg_estimator::discrepancy::study::{Case, Hidden, StudySettings, prep_for, simulate_case};
    use leg_estimator::discrepancy::{EffectId, Verdict};
    use serde_json::Value;

    use super::*;
    use leg_estimator::discrepancy::json::floats_to_null;

    #[test]
    fn the_stick_band_line_says_whether_the_band_joined_and_why() {
        let none = ResidualBand {
            stick_band_rad_s: 0.0,
            coulomb_vs_rad_s: 0.01,
            cost_gain: f64::NAN,
            verdict: None,
            adopted: false,
        };
        assert!(residual_band_line(&none).contains("the verdict stands"));
        let joined = ResidualBand {
            stick_band_rad_s: 0.1,
            cost_gain: 812.5,
            verdict: Some(Verdict::NoSignificantMissingEffect),
            adopted: true,
            ..none.clone()
        };
        let line = residual_band_line(&joined);
        assert!(
            line.contains("0.1 rad/s") && line.contains("812.5"),
            "{line}"
        );
        assert!(
            line.contains("no significant missing effect: it joins the model"),
            "{line}"
        );
        let kept = ResidualBand {
            verdict: Some(Verdict::Effect {
                effect: EffectId::RotorInertia,
                confidence: 0.5,
                high_confidence: false,
                alias: None,
            }),
            adopted: false,
            ..joined
        };
        let line = residual_band_line(&kept);
        assert!(
            line.contains("rotor_inertia") && line.contains("stay as they were"),
            "{line}"
        );
        let worse = ResidualBand {
            cost_gain: -3.0,
            verdict: Some(Verdict::NoSignificantMissingEffect),
            ..kept
        };
        let line = residual_band_line(&worse);
        assert!(
            line.contains("no better") && line.contains("the verdict stands"),
            "{line}"
        );
    }

    /// A document of the workflow run on short simulated sessions with a hidden current offset,
    /// judged by one open-loop simulation (no window: `window_s` is `None`).
    fn sample_document() -> DiscrepancyDocument {
        let rig = RigConfig::default();
        let mut workflow = DiscrepancySettings {
            max_iterations: 2,
            ..DiscrepancySettings::default()
        };
        workflow.validate.window_s = f64::INFINITY;
        workflow.validate.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
        let s = StudySettings {
            seconds: 10.0,
            validation_seconds: 6.0,
            first_seed: 0,
            workflow,
            choose_coulomb: false,
            stick_phase: false,
        };
        let case = Case {
            hidden: vec![Hidden::Library(EffectId::CurrentOffset)],
        };
        let (p, pv) = simulate_case(&rig, &case, &s, 5).expect("sessions");
        let report = leg_estimator::discrepancy::run(&p, &pv, &s.workflow).expect("workflow");
        DiscrepancyDocument {
            report,
            session: "sim.mcap".into(),
            validation_source: ValidationSource::Split { fraction: 0.6 },
            settings: DocumentSettings::new(&prep_for(&rig), None, 0.0, None, &s.workflow),
        }
    }

    #[test]
    fn a_document_reads_back_as_it_was_written() {
        let d = sample_document();
        assert!(!d.report.effects.is_empty(), "{}", d.report.conclusion);
        assert!(d.report.diagnostics.is_some());
        let text = d.to_json().expect("serializes");
        let written: Value = serde_json::from_str(&text).expect("JSON");
        // The report's fields sit at the top level, beside what it was run on.
        for k in [
            "schema",
            "iterations",
            "effects",
            "gaps",
            "diagnostics",
            "runtime_s",
            "session",
            "validation_source",
            "settings",
        ] {
            assert!(written.get(k).is_some(), "no `{k}`");
        }
        assert!(written.get("report").is_none());
        assert_eq!(written["schema"], SCHEMA);
        assert!(written["settings"]["window_s"].is_null());
        assert!(written["gaps"]["window_s"].is_null());
        // Read back, through the checked parser and straight from the text (flatten buffers the
        // top-level fields): the same document. NaN ≠ NaN, so compare what is written again and
        // the Debug text, which shows every float exactly and NaN as NaN.
        let back = DiscrepancyDocument::from_json(&text).expect("reads back");
        let direct: DiscrepancyDocument = serde_json::from_str(&text).expect("reads back");
        for b in [&back, &direct] {
            assert_eq!(serde_json::to_value(b).expect("serializes"), written);
            assert_eq!(format!("{b:?}"), format!("{d:?}"));
        }
        assert_eq!(back.settings.window_s, None);
        // Every float reads `null` as NaN, so every undefined number reads back.
        let mut nulled = written.clone();
        assert!(floats_to_null(&mut nulled) > 1000);
        // Not a discrepancy type (`leg identify`'s), and its split fraction is always in (0, 1).
        nulled["validation_source"] = written["validation_source"].clone();
        let back = DiscrepancyDocument::from_json(&nulled.to_string()).expect("reads nulls");
        assert!(back.settings.cutoff_hz.is_nan());
        assert_eq!(serde_json::to_value(&back).expect("serializes"), nulled);
    }

    #[test]
    fn a_wrong_document_says_why() {
        let e = DiscrepancyDocument::from_json("{").expect_err("not JSON");
        assert!(e.starts_with("not JSON"), "{e}");
        let e = DiscrepancyDocument::from_json(r#"{"schema":"leg-identify/1","methods":[]}"#)
            .expect_err("other schema");
        assert!(e.contains("leg-identify/1"), "{e}");
        let e = DiscrepancyDocument::from_json(r#"{"schema":"leg-discrepancy/1"}"#)
            .expect_err("no fields");
        assert!(e.contains("not a leg-discrepancy/1 report"), "{e}");
    }
}
