//! The input arguments `leg identify` and `leg discrepancy` have in common (session, rig, where the
//! validation data comes from, report paths) and the loading of them into an identification and a
//! validation data set.
//!
//! The two commands word the help of these arguments differently, so each sets its own texts with
//! `#[command(mut_arg(..))]` on its argument struct; the doc comments below are what remains for
//! an argument a command does not re-word.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::identify::Dataset;
use leg_estimator::identify::report::ValidationSource;
use leg_recorder::load::{LoadedSession, load_session};
use leg_recorder::output::{check_new_output, write_new};

/// Fraction of the session identified on when neither `--split` nor `--validate` is given.
pub const DEFAULT_SPLIT: f64 = 0.7;

/// Session, rig, validation source and report paths of an identification-style command.
#[derive(Debug, Args)]
pub struct SessionInput {
    /// Session: an MCAP recording (`.mcap`) or an interchange CSV (`.csv`).
    pub session: PathBuf,
    /// Rig configuration (TOML); without it the session's own rig (MCAP), else the embedded
    /// `configs/rig.toml`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Validate on this other session instead of a split of SESSION.
    #[arg(long, conflicts_with = "split")]
    pub validate: Option<PathBuf>,
    /// Identify on the first FRACTION of SESSION and validate on the rest (default 0.7).
    #[arg(long)]
    pub split: Option<f64>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a self-contained HTML report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace existing output files (`--json`, `--report`, …); without it an existing one is
    /// refused before anything is computed.
    #[arg(long)]
    pub overwrite: bool,
}

/// The rig and the two data sets [`SessionInput::load`] produces.
#[derive(Debug)]
pub struct LoadedInput {
    /// The rig: `--rig`, else the session's, else the embedded default (after the caller's
    /// adjustment).
    pub rig: RigConfig,
    /// Data to identify on: all of SESSION with `--validate`, else its first part.
    pub ident: Dataset,
    /// Data to validate on: the `--validate` session, else the rest of SESSION.
    pub valid: Dataset,
    /// Where `valid` came from, for the JSON reports.
    pub validation_source: ValidationSource,
}

impl SessionInput {
    /// The split fraction (`--split`, default [`DEFAULT_SPLIT`]), checked to lie strictly
    /// between 0 and 1.
    pub fn split_fraction(&self) -> Result<f64> {
        let f = self.split.unwrap_or(DEFAULT_SPLIT);
        if !(f > 0.0 && f < 1.0) {
            bail!("--split must be strictly between 0 and 1, got {f}");
        }
        Ok(f)
    }

    /// Refuse, before anything is read or computed, any of `--json`, `--report` and `more` (the
    /// command's other outputs) that exists, unless `--overwrite`.
    pub fn check_outputs(&self, more: &[Option<&Path>]) -> Result<()> {
        let mut all = vec![self.json.as_deref(), self.report.as_deref()];
        all.extend_from_slice(more);
        check_outputs(&all, self.overwrite)
    }

    /// Where the validation data comes from, as a phrase for the HTML reports.
    pub fn validation_text(&self) -> String {
        match &self.validate {
            Some(p) => format!("session {}", p.display()),
            None => format!(
                "the last {:.0} % of the session",
                100.0 * (1.0 - self.split.unwrap_or(DEFAULT_SPLIT))
            ),
        }
    }

    /// Load SESSION, pick the rig, and build the identification and validation data sets (from
    /// `--validate`, else by splitting SESSION).
    ///
    /// `reading` is told each session file before it is read (for a progress message);
    /// `adjust_rig` may change the rig, or fail, once it is chosen and before any data set is
    /// built from it.
    pub fn load(
        &self,
        mut reading: impl FnMut(&Path),
        adjust_rig: impl FnOnce(&mut RigConfig) -> Result<()>,
    ) -> Result<LoadedInput> {
        reading(&self.session);
        let LoadedSession {
            rows,
            rig: session_rig,
            ..
        } = load(&self.session)?;
        let mut rig = match (&self.rig, session_rig) {
            (Some(p), _) => RigConfig::load(p)?,
            (None, Some(r)) => r,
            (None, None) => RigConfig::load_or_default(None)?,
        };
        adjust_rig(&mut rig)?;
        let full = Dataset::from_rows(&rows, &rig)
            .with_context(|| format!("session {}", self.session.display()))?;
        let (ident, valid, validation_source) = match &self.validate {
            Some(p) => {
                reading(p);
                let vrows = load(p)?.rows;
                let v = Dataset::from_rows(&vrows, &rig)
                    .with_context(|| format!("validation session {}", p.display()))?;
                (
                    full,
                    v,
                    ValidationSource::File {
                        path: p.display().to_string(),
                    },
                )
            }
            None => {
                let f = self.split_fraction()?;
                let (a, b) = full.split(f);
                (a, b, ValidationSource::Split { fraction: f })
            }
        };
        Ok(LoadedInput {
            rig,
            ident,
            valid,
            validation_source,
        })
    }
}

/// Refuse every output in `outputs` that exists unless `overwrite` ([`check_new_output`]); call it
/// before anything long is computed.
pub fn check_outputs(outputs: &[Option<&Path>], overwrite: bool) -> Result<()> {
    for p in outputs.iter().flatten() {
        check_new_output(p, overwrite)?;
    }
    Ok(())
}

/// Write an output file: refused if it exists unless `overwrite` ([`write_new`]).
pub fn write_output(path: &Path, contents: impl AsRef<[u8]>, overwrite: bool) -> Result<()> {
    write_new(path, contents, overwrite).with_context(|| format!("writing {}", path.display()))
}

/// Load a session through [`leg_recorder::load`], warning on stderr when grid points fall in stream
/// gaps.
pub fn load(path: &Path) -> Result<LoadedSession> {
    let s = load_session(path).with_context(|| format!("reading {}", path.display()))?;
    if let Some(w) = s.gap_warning(path) {
        eprintln!("warning: {w}");
    }
    Ok(s)
}

/// The model's Coulomb smoothing v_s from a `--coulomb-smoothing` value: a number [rad/s], or `rig`
/// for the rig's `simulation.coulomb_smoothing_rad_s`; `None` for `auto` (chosen from the session
/// by [`resolve_coulomb`]).
pub fn coulomb_smoothing(spec: &str, rig: &RigConfig) -> Result<Option<f64>> {
    match spec {
        "auto" => Ok(None),
        "rig" => Ok(Some(rig.simulation.coulomb_smoothing_rad_s)),
        _ => {
            let v: f64 = spec.parse().with_context(|| {
                format!("--coulomb-smoothing `{spec}`: `auto`, a number [rad/s] or `rig`")
            })?;
            if !(v >= 0.0) || !v.is_finite() {
                anyhow::bail!("--coulomb-smoothing {v}: must be 0 (sign) or a positive width");
            }
            Ok(Some(v))
        }
    }
}

/// A `--knee-cutoff` value: `auto` (`None`) lets the wide-band knee cut-off be lowered from its
/// highest (80 Hz) until the encoder's noise is a small share of the knee acceleration
/// (`leg_estimator::identify::knee_cutoff`); a number fixes it [Hz].
pub fn knee_cutoff(spec: &str) -> Result<Option<f64>> {
    if spec == "auto" {
        return Ok(None);
    }
    let v: f64 = spec
        .parse()
        .with_context(|| format!("--knee-cutoff `{spec}`: `auto` or a number [Hz]"))?;
    if !(v > 0.0) || !v.is_finite() {
        anyhow::bail!("--knee-cutoff {v}: must be a positive frequency [Hz]");
    }
    Ok(Some(v))
}

/// With `auto` (`fixed` is `None`): choose the Coulomb width of the model from the identification
/// data `p` (`leg_estimator::discrepancy::friction`) and give it to `p` and `pv`; returns the
/// choice. A fixed width is left as it is.
pub fn resolve_coulomb(
    fixed: Option<f64>,
    stick_phase: bool,
    p: &mut leg_estimator::identify::Prepared,
    pv: &mut leg_estimator::identify::Prepared,
    latent: &leg_estimator::identify::latent::LatentSettings,
) -> Result<Option<leg_estimator::discrepancy::friction::CoulombChoice>> {
    if fixed.is_some() {
        return Ok(None);
    }
    use leg_estimator::discrepancy::friction::{choose_and_apply, stick_bands};
    choose_and_apply(p, pv, latent, stick_bands(stick_phase))
        .map(Some)
        .context("choosing the Coulomb friction law")
}

/// The line that says which Coulomb law the model used. With `identify` (the line of `leg identify`,
/// which runs other methods besides ML-latent-q1 and folds the law's σ into its σ) it also says how
/// many other laws fit about as well, and that only ML-latent-q1 uses the pivot's own width.
pub fn coulomb_law_line(
    vs: f64,
    choice: Option<&leg_estimator::discrepancy::friction::CoulombChoice>,
    identify: bool,
) -> String {
    use leg_estimator::discrepancy::friction::{COULOMB_WIDTHS_RAD_S, STICK_BANDS_RAD_S, law};
    match choice {
        Some(c) => format!(
            "Coulomb friction law: {} (chosen by the fit among sign(q̇) and tanh(q̇/v_s), v_s in {:?} rad/s, refined{}: {} fits{}{})",
            c.law(),
            &COULOMB_WIDTHS_RAD_S[1..],
            if c.scores.iter().any(|s| s.stick_band_rad_s > 0.0) {
                format!(", and stick bands {:?} rad/s", &STICK_BANDS_RAD_S[1..])
            } else {
                String::new()
            },
            c.scores.len(),
            match c.law_set.len() {
                _ if !identify => String::new(),
                0 => String::new(),
                1 => "; the data reject every other law firmly".into(),
                n => format!(
                    "; {} other laws fit about as well, and their spread of β is in ML-latent-q1's σ",
                    n - 1
                ),
            },
            if identify && c.pivot_coulomb_vs_rad_s.is_some() {
                "; the pivot's own width is used by ML-latent-q1, the other methods use the knee's at both joints"
            } else {
                ""
            }
        ),
        None => format!("Coulomb friction law: {} (as given)", law(vs)),
    }
}

/// The line saying which wide-band knee cut-off the data were formed with, and a warning when even
/// the lowest leaves the encoder's noise a sizeable part of the knee acceleration (the knee's
/// inertial parameters are then biased towards zero by about that fraction, beyond their σ).
pub fn knee_filter_line(p: &leg_estimator::identify::Prepared) -> String {
    use leg_estimator::identify::knee_cutoff::DEFAULT_MAX_NOISE_RATIO;
    let r = p.knee_cutoff.noise_ratio;
    let share = if r.is_finite() {
        format!("{:.2} %", 100.0 * r)
    } else {
        "all".into()
    };
    let mut line = format!(
        "Knee acceleration: wide-band cut-off {:.0} Hz (the encoder's noise: {share} of its power)",
        p.knee_cutoff.cutoff_hz
    );
    if !(r <= DEFAULT_MAX_NOISE_RATIO) {
        line.push_str(
            "\nwarning: the encoder's noise is more than 0.1 % of the knee acceleration's power: \
             the knee's inertial parameters are biased towards zero by about that share, beyond \
             their σ; excite the leg harder, or lower the cut-off (--knee-cutoff; \
             docs/discrepancy.md, \"Weak excitation\")",
        );
    }
    line
}

/// The validation window from a `--window` value (0 = one open-loop run).
pub fn window_s(window: f64) -> f64 {
    if window > 0.0 { window } else { f64::INFINITY }
}
