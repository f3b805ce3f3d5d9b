//! `leg study identify` (the known-truth Monte Carlo study of every identification method) and
//! `leg study walker` (the thesis's Table 3.3 on the 3-link walker). Both print the markdown tables
//! of `docs/identification-methods.md` and can write the full results as JSON.

use std::path::PathBuf;

use std::path::Path;

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use leg_estimator::RigConfig;
use leg_estimator::discrepancy::study::{
    Case, StudySettings as DiscrepancyStudySettings, calibration_markdown, calibration_table,
    default_cases, run_study as run_discrepancy_study,
};
use leg_estimator::identify::study::{StudySettings, run_study};
use leg_estimator::walker_study::{Table33Settings, run_table33};

use crate::input::{check_outputs, write_output};

/// Arguments of `leg study`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Which study.
    #[command(subcommand)]
    pub command: StudyCommand,
}

/// The studies.
#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// Monte Carlo known-truth study: simulated sessions with realistic noise, every method, bias and
    /// spread of β and validation Σe² per method.
    Identify {
        /// Number of simulated sessions.
        #[arg(long, default_value_t = 100)]
        runs: usize,
        /// Instead of the project's bench: the IMU-only latent ML on the clean sessions of the
        /// independent-family matrix (see `leg study discrepancy --families`), each 60 s, with the
        /// Coulomb width chosen from the session; β errors against MuJoCo's truth and σ coverage.
        /// `--runs`, `--seconds` and `--rig` do not apply.
        #[arg(long, value_parser = ["fast", "full"])]
        families: Option<String>,
        /// Parallel sessions of `--families`.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// With `--families`: let the friction law also choose a stick phase, as `leg identify
        /// --stick-phase` does.
        #[arg(long, requires = "families")]
        stick_phase: bool,
        /// Length of each identification session [s].
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Rig configuration; defaults to the embedded `configs/rig.toml`.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Write the full results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Replace an existing `--json` file (refused before the study runs without it).
        #[arg(long)]
        overwrite: bool,
    },
    /// The hidden-effect study of the discrepancy workflow: simulated sessions with library effects
    /// (one or two), none, or an out-of-library effect switched on; the confusion matrix of what the
    /// workflow names and the held-out gap reduction.
    Discrepancy {
        /// Seeds (runs) per case.
        #[arg(long, default_value_t = 10)]
        seeds: usize,
        /// Seeds for the clean case (the acceptance asks for ≥ 20).
        #[arg(long, default_value_t = 20)]
        clean_seeds: usize,
        /// Length of each identification session [s] (validation: 2/3 of it).
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Only the clean case, and print the threshold calibration table.
        #[arg(long)]
        calibrate: bool,
        /// The baseline's Coulomb width: `bench` (the simulated bench's
        /// `simulation.coulomb_smoothing_rad_s`, the default) or `auto` (chosen from each session,
        /// as `leg discrepancy` does by default).
        #[arg(long, default_value = "bench", value_parser = ["bench", "auto"])]
        coulomb_smoothing: String,
        /// Comma-separated case filter: effect ids, `clean`, `pairs`, `drag` (default: all).
        #[arg(long, value_delimiter = ',')]
        cases: Vec<String>,
        /// Instead of the project's bench: the independent-family matrix, sessions from MuJoCo
        /// (tests/python/mujoco_leg_session.py, run by `LEG_PYTHON`) over a covering design of
        /// friction laws, parameter sets, excitations, lengths, splits, noise and transients,
        /// analysed as `leg discrepancy` does by default. `fast`: 8 rows of 30 s; `full`: the
        /// whole design. `--seeds`, `--clean-seeds`, `--seconds`, `--cases`, `--rig` and
        /// `--coulomb-smoothing` do not apply.
        #[arg(long, value_parser = ["fast", "full"], conflicts_with_all = ["calibrate", "cases"])]
        families: Option<String>,
        /// Parallel sessions of `--families` (each also uses the shared worker pool).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// With `--families`: only these rows of the design (comma-separated indices, as in the
        /// JSON's `index`); each keeps its noise seed, so a row of a full run is reproduced.
        #[arg(long, value_delimiter = ',', requires = "families")]
        rows: Vec<usize>,
        /// With `--families`: also write every generated session and the rig it was analysed with
        /// into this directory (`row-INDEX.csv`, `row-INDEX.rig.toml`; existing files are refused),
        /// for `leg discrepancy row-INDEX.csv --rig row-INDEX.rig.toml`.
        #[arg(long, requires = "families")]
        keep: Option<PathBuf>,
        /// With `--families`: let the baseline also choose a stick phase, as `leg discrepancy
        /// --stick-phase` does.
        #[arg(long, requires = "families")]
        stick_phase: bool,
        /// With `--families`: the wide-band knee cut-off, `auto` or a number [Hz], as `leg
        /// discrepancy --knee-cutoff`.
        #[arg(long, requires = "families", default_value = "auto")]
        knee_cutoff: String,
        /// Rig configuration; defaults to the embedded `configs/rig.toml`.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Write the full results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Replace an existing `--json` file (refused before the study runs without it).
        #[arg(long)]
        overwrite: bool,
    },
    /// Table 3.3 of the thesis: the 3-link walker, four noise cases, MLE / WLS-FCD / RLS / HEKF.
    Walker {
        /// Monte Carlo runs per noise case.
        #[arg(long, default_value_t = 200)]
        runs: usize,
        /// Write the full results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Replace an existing `--json` file (refused before the study runs without it).
        #[arg(long)]
        overwrite: bool,
    },
}

/// Run `leg study`.
pub fn run(a: &StudyArgs) -> Result<()> {
    match &a.command {
        StudyCommand::Identify {
            families: Some(slice),
            jobs,
            stick_phase,
            json,
            overwrite,
            ..
        } => identify_families(
            slice,
            *jobs,
            *stick_phase,
            JsonOutput {
                path: json.as_deref(),
                overwrite: *overwrite,
            },
        )?,
        StudyCommand::Identify {
            runs,
            seconds,
            rig,
            json,
            overwrite,
            ..
        } => {
            check_outputs(&[json.as_deref()], *overwrite)?;
            let rig = RigConfig::load_or_default(rig.as_deref())?;
            let mut settings = StudySettings::for_rig(&rig);
            settings.runs = *runs;
            settings.seconds = *seconds;
            let bar = indicatif::ProgressBar::new(*runs as u64);
            let report = run_study(&rig, &settings, &|done, _| bar.set_position(done as u64))?;
            bar.finish_and_clear();
            println!("{}", report.markdown());
            println!(
                "{} runs of {} s (validation {} s) in {:.1} s on {} threads",
                report.runs,
                report.seconds,
                report.validation_seconds,
                report.wall_time_s,
                report.threads
            );
            if let Some(p) = json {
                write_output(p, serde_json::to_string_pretty(&report)?, *overwrite)?;
            }
        }
        StudyCommand::Discrepancy {
            families: Some(slice),
            jobs,
            rows,
            keep,
            stick_phase,
            knee_cutoff,
            json,
            overwrite,
            ..
        } => families(
            slice,
            &crate::families::Selection {
                rows: rows.clone(),
                keep: keep.clone(),
                stick_phase: *stick_phase,
                knee_cutoff_hz: crate::input::knee_cutoff(knee_cutoff)?,
            },
            *jobs,
            JsonOutput {
                path: json.as_deref(),
                overwrite: *overwrite,
            },
        )?,
        StudyCommand::Discrepancy {
            seeds,
            clean_seeds,
            seconds,
            calibrate,
            coulomb_smoothing,
            cases,
            rig,
            json,
            overwrite,
            ..
        } => discrepancy(
            *seeds,
            *clean_seeds,
            *seconds,
            *calibrate,
            coulomb_smoothing == "auto",
            cases,
            rig.as_deref(),
            JsonOutput {
                path: json.as_deref(),
                overwrite: *overwrite,
            },
        )?,
        StudyCommand::Walker {
            runs,
            json,
            overwrite,
        } => {
            check_outputs(&[json.as_deref()], *overwrite)?;
            let settings = Table33Settings {
                runs: *runs,
                ..Table33Settings::default()
            };
            let report = run_table33(&settings)?;
            println!("{}", report.markdown());
            println!(
                "{} runs per case × {} cases in {:.1} s on {} threads",
                settings.runs,
                report.cases.len(),
                report.wall_time_s,
                report.threads
            );
            if let Some(p) = json {
                write_output(p, serde_json::to_string_pretty(&report)?, *overwrite)?;
            }
        }
    }
    Ok(())
}

/// The design slice named on the command line.
fn slice_of(name: &str) -> crate::families::design::Slice {
    if name == "full" {
        crate::families::design::Slice::Full
    } else {
        crate::families::design::Slice::Fast
    }
}

/// `leg study identify --families SLICE`.
fn identify_families(
    slice: &str,
    jobs: usize,
    stick_phase: bool,
    json: JsonOutput<'_>,
) -> Result<()> {
    use crate::families::identify;
    let slice = slice_of(slice);
    let what = format!("MuJoCo sessions of {} s", identify::SECONDS);
    with_generator(
        identify::rows(slice).len(),
        &what,
        jobs,
        json,
        |generator, progress| {
            let r = identify::run_identify(slice, jobs, stick_phase, generator, progress)?;
            Ok((r.markdown(), serde_json::to_string_pretty(&r)?))
        },
    )
}

/// `leg study discrepancy --families SLICE`.
fn families(
    slice: &str,
    select: &crate::families::Selection,
    jobs: usize,
    json: JsonOutput<'_>,
) -> Result<()> {
    use crate::families::{design, run_matrix};
    let slice = slice_of(slice);
    let rows = if select.rows.is_empty() {
        design::design(slice).len()
    } else {
        select.rows.len()
    };
    with_generator(
        rows,
        "MuJoCo sessions",
        jobs,
        json,
        |generator, progress| {
            let r = run_matrix(slice, select, jobs, generator, progress)?;
            Ok((r.markdown(), serde_json::to_string_pretty(&r)?))
        },
    )
}

/// Run a family study `run` of `rows` `what` (it returns its printed tables and its JSON) with the
/// MuJoCo generator of the environment and a progress bar.
fn with_generator(
    rows: usize,
    what: &str,
    jobs: usize,
    json: JsonOutput<'_>,
    run: impl FnOnce(
        &crate::families::generate::Generator,
        &(dyn Fn(usize) + Sync),
    ) -> Result<(String, String)>,
) -> Result<()> {
    check_outputs(&[json.path], json.overwrite)?;
    let generator = crate::families::generate::Generator::from_env();
    eprintln!(
        "{rows} {what} on {jobs} jobs (generator {} run by {})",
        generator.script.display(),
        generator.python.display()
    );
    let bar = indicatif::ProgressBar::new(rows as u64);
    let (tables, doc) = run(&generator, &|done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    println!("{tables}");
    if let Some(p) = json.path {
        write_output(p, doc, json.overwrite)?;
    }
    Ok(())
}

/// First noise seed of `leg study discrepancy --calibrate` (the study itself starts at 5000).
pub const CALIBRATION_FIRST_SEED: u64 = 90_000;

/// Where `--json` goes, and whether it may replace a file (`--overwrite`).
#[derive(Debug, Clone, Copy)]
struct JsonOutput<'a> {
    path: Option<&'a Path>,
    overwrite: bool,
}

#[allow(clippy::too_many_arguments)]
fn discrepancy(
    seeds: usize,
    clean_seeds: usize,
    seconds: f64,
    calibrate: bool,
    choose_coulomb: bool,
    filter: &[String],
    rig: Option<&Path>,
    json: JsonOutput<'_>,
) -> Result<()> {
    if !(seconds.is_finite() && seconds >= 5.0) {
        bail!("--seconds must be at least 5, got {seconds}");
    }
    check_outputs(&[json.path], json.overwrite)?;
    let rig = RigConfig::load_or_default(rig)?;
    let all = default_cases();
    let keep = |c: &Case| {
        if calibrate {
            return c.hidden.is_empty();
        }
        if filter.is_empty() {
            return true;
        }
        let label = c.label();
        filter.iter().any(|f| match f.as_str() {
            "pairs" => c.hidden.len() == 2,
            "drag" => label.starts_with("quadratic_drag"),
            other => label == other,
        })
    };
    let cases: Vec<Case> = all.into_iter().filter(keep).collect();
    if cases.is_empty() {
        bail!("--cases {filter:?} selects no case");
    }
    let mut settings = DiscrepancyStudySettings {
        seconds,
        validation_seconds: seconds * 2.0 / 3.0,
        choose_coulomb,
        ..DiscrepancyStudySettings::default()
    };
    if calibrate {
        // Calibration seeds are disjoint from the study's, so the study's clean runs test the
        // thresholds out of sample.
        settings.first_seed = CALIBRATION_FIRST_SEED;
    }
    // The clean case takes its own seed count; run it separately when it differs.
    let (clean, other): (Vec<Case>, Vec<Case>) =
        cases.into_iter().partition(|c| c.hidden.is_empty());
    let total = clean.len() * clean_seeds + other.len() * seeds;
    let bar = indicatif::ProgressBar::new(total as u64);
    let mut report: Option<leg_estimator::discrepancy::study::StudyReport> = None;
    for (list, n) in [(&clean, clean_seeds), (&other, seeds)] {
        if list.is_empty() || n == 0 {
            continue;
        }
        let offset = bar.position();
        let r = run_discrepancy_study(&rig, list, n, &settings, &|done| {
            bar.set_position(offset + done as u64)
        });
        report = Some(match report.take() {
            None => r,
            Some(mut acc) => {
                acc.cases.extend(r.cases);
                acc.runs.extend(r.runs);
                acc.wall_time_s += r.wall_time_s;
                acc
            }
        });
    }
    bar.finish_and_clear();
    let Some(report) = report else {
        bail!("no runs (seed counts are zero)");
    };
    println!("{}", report.markdown());
    for c in &report.cases {
        println!(
            "{}: correct {}/{}, all hidden named within two iterations {}, high-confidence namings {}",
            c.case, c.correct, c.runs, c.all_named_within_two, c.high_confidence_named
        );
    }
    let failed = report.runs.iter().filter(|r| r.error.is_some()).count();
    println!(
        "{} runs ({} failed) of {seconds} s sessions in {:.1} s",
        report.runs.len(),
        failed,
        report.wall_time_s
    );
    if calibrate || report.cases.iter().any(|c| c.case == "clean") {
        println!("\n{}", calibration_markdown(&calibration_table(&report)));
    }
    if let Some(p) = json.path {
        write_output(p, serde_json::to_string_pretty(&report)?, json.overwrite)?;
    }
    Ok(())
}
