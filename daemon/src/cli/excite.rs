//! `leg excite`: check an experiment file against the rig's limits, or design a Fourier excitation.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use leg_estimator::RigConfig;
use leg_recorder::output::{check_new_output, write_new};

use crate::experiment::ExperimentSpec;
use crate::experiment::design::{Criterion, DesignOptions, design};
use crate::experiment::preflight::{check, check_with_progress};

/// Arguments of `leg excite`.
#[derive(Debug, Args)]
pub struct ExciteArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ExciteCommand,
}

/// `leg excite` subcommands.
#[derive(Debug, Subcommand)]
pub enum ExciteCommand {
    /// Simulate an experiment on the rig's model and report its predicted peaks, or why it is refused.
    Check {
        /// Experiment file (TOML).
        experiment: PathBuf,
        /// Rig configuration; defaults to the embedded `configs/rig.toml`.
        #[arg(long)]
        rig: Option<PathBuf>,
    },
    /// Optimize a Fourier knee-angle excitation for the identification regressor, within the limits.
    Design {
        /// Output experiment file.
        #[arg(short, long)]
        output: PathBuf,
        /// Rig configuration; defaults to the embedded `configs/rig.toml`.
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Number of harmonics.
        #[arg(long, default_value_t = 5)]
        harmonics: usize,
        /// Fundamental frequency [Hz].
        #[arg(long, default_value_t = 0.1)]
        base_freq_hz: f64,
        /// Duration [s].
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Fraction of each limit the predicted motion may use.
        #[arg(long, default_value_t = 0.8)]
        margin: f64,
        /// Optimality criterion.
        #[arg(long, value_enum, default_value_t = CriterionArg::Cond)]
        criterion: CriterionArg,
        /// Cost evaluations (each simulates the experiment).
        #[arg(long, default_value_t = 200)]
        evaluations: usize,
        /// Seed of the random starts.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Replace an existing output file; without it an existing one is refused before the
        /// design runs.
        #[arg(long)]
        overwrite: bool,
    },
}

/// Criterion names on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CriterionArg {
    /// Condition number of the column-normalized regressor.
    Cond,
    /// D-optimality.
    Dopt,
}

/// Run `leg excite`.
pub fn run(args: &ExciteArgs) -> Result<()> {
    match &args.command {
        ExciteCommand::Check { experiment, rig } => {
            let rig = RigConfig::load_or_default(rig.as_deref())?;
            let spec = ExperimentSpec::load(experiment)?;
            // The pre-flight simulates the whole experiment; show how far it is on long ones.
            let bar = if spec.duration_s > 120.0 {
                let b = indicatif::ProgressBar::new(1000);
                b.set_message("pre-flight");
                b
            } else {
                indicatif::ProgressBar::hidden()
            };
            let p =
                check_with_progress(&spec, &rig, &mut |f| bar.set_position((f * 1000.0) as u64));
            bar.finish_and_clear();
            let p = p?;
            println!(
                "experiment `{}` is within the limits of rig `{}`: |τ2| ≤ {:.3} N·m, q2 ∈ [{:.3}, {:.3}] rad, |q̇2| ≤ {:.2} rad/s, |q1| ≤ {:.3} rad, |q̇1| ≤ {:.2} rad/s",
                spec.name,
                rig.name,
                p.max_torque_nm,
                p.knee_range_rad[0],
                p.knee_range_rad[1],
                p.max_knee_speed_rad_s,
                p.max_pivot_angle_rad,
                p.max_pivot_speed_rad_s
            );
            Ok(())
        }
        ExciteCommand::Design {
            output,
            rig,
            harmonics,
            base_freq_hz,
            seconds,
            margin,
            criterion,
            evaluations,
            seed,
            overwrite,
        } => {
            check_new_output(output, *overwrite)?;
            let rig = RigConfig::load_or_default(rig.as_deref())?;
            if *evaluations < 10 {
                bail!("--evaluations must be at least 10");
            }
            let o = DesignOptions {
                harmonics: *harmonics,
                base_freq_hz: *base_freq_hz,
                duration_s: *seconds,
                ramp_s: (0.1 * seconds).min(2.0),
                limit_margin: *margin,
                criterion: match criterion {
                    CriterionArg::Cond => Criterion::Condition,
                    CriterionArg::Dopt => Criterion::DOptimal,
                },
                evaluations: *evaluations,
                seed: *seed,
            };
            let d = design(&o, &rig)?;
            // The design stays inside the margin; the file must also pass the full pre-flight check.
            check(&d.spec, &rig).context("designed experiment failed the pre-flight check")?;
            let text = format!(
                "# Designed by `leg excite design` ({} harmonics, f_f = {} Hz, {} evaluations).\n# Condition number of the column-normalized regressor: {:.2}\n{}",
                harmonics,
                base_freq_hz,
                d.evaluations,
                d.condition,
                d.spec.to_toml_string()
            );
            write_new(output, text, *overwrite)
                .with_context(|| format!("writing {}", output.display()))?;
            println!(
                "wrote {} (condition number {:.2} after {} evaluations)",
                output.display(),
                d.condition,
                d.evaluations
            );
            Ok(())
        }
    }
}
