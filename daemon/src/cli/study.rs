//! `leg study identify` (the known-truth Monte Carlo study of every identification method) and
//! `leg study walker` (the thesis's Table 3.3 on the 3-link walker). Both print the markdown tables
//! of `docs/identification.md` and can write the full results as JSON.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use leg_estimator::RigConfig;
use leg_estimator::identify::study::{StudySettings, run_study};
use leg_estimator::walker_study::{Table33Settings, run_table33};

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
        /// Length of each identification session [s].
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Rig configuration; defaults to the embedded `configs/rig.toml`.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Write the full results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Table 3.3 of the thesis: the 3-link walker, four noise cases, MLE / WLS-FCD / RLS / HEKF.
    Walker {
        /// Monte Carlo runs per noise case.
        #[arg(long, default_value_t = 200)]
        runs: usize,
        /// Write the full results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

/// Run `leg study`.
pub fn run(a: &StudyArgs) -> Result<()> {
    match &a.command {
        StudyCommand::Identify {
            runs,
            seconds,
            rig,
            json,
        } => {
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
                std::fs::write(p, serde_json::to_string_pretty(&report)?)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
        }
        StudyCommand::Walker { runs, json } => {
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
                std::fs::write(p, serde_json::to_string_pretty(&report)?)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
        }
    }
    Ok(())
}
