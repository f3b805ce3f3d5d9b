//! `leg sim`: run the simulated bench with a knee excitation and write the session.

use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::interchange::{InterchangeRow, write_csv};

/// Arguments of `leg sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Rig configuration (TOML); defaults to the embedded `configs/rig.toml`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Duration of the experiment in seconds.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Ideal sensors: no noise, bias, offset or quantization.
    #[arg(long)]
    pub no_noise: bool,
    /// Output file; `.csv` writes the interchange CSV.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Run `leg sim`.
pub fn run(args: &SimArgs) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", args.seconds);
    }
    let rig = RigConfig::load_or_default(args.rig.as_deref())?;
    let rows = simulate(&rig, args.seconds, args.seed, !args.no_noise)?;
    let is_csv = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if !is_csv {
        bail!(
            "unsupported output {}: use a .csv file name",
            args.output.display()
        );
    }
    let f = std::fs::File::create(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    write_csv(BufWriter::new(f), rows.iter())
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "wrote {} samples ({:.1} s) to {}",
        rows.len(),
        args.seconds,
        args.output.display()
    );
    Ok(())
}

/// Simulate `seconds` of the default multisine knee-torque excitation on `rig`.
pub fn simulate(
    rig: &RigConfig,
    seconds: f64,
    seed: u64,
    noise: bool,
) -> Result<Vec<InterchangeRow>> {
    let mut bench = Bench::with_noise(rig, seed, noise);
    let excitation = Multisine::default_knee_torque();
    let n = (seconds * rig.simulation.rate_hz).round() as usize;
    let mut rows = Vec::with_capacity(n);
    for _ in 0..n {
        let t = bench.time_s();
        let tau = excitation
            .value(t, seconds)
            .clamp(-rig.limits.knee_torque_nm, rig.limits.knee_torque_nm);
        let s = bench.step(tau)?;
        rows.push(InterchangeRow::from(&s));
    }
    Ok(rows)
}
