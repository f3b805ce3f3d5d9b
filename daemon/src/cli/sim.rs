//! `leg sim`: run the simulated bench with a knee excitation and write the session.

use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::interchange::{InterchangeRow, write_csv};
use leg_recorder::output::{check_new_output, check_new_recording, create_new};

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
    /// Replace an existing output file; without it an existing one is refused before anything
    /// is computed.
    #[arg(long)]
    pub overwrite: bool,
}

/// Run `leg sim`: MCAP by default, the interchange CSV when the output name ends in `.csv`.
pub fn run(args: &SimArgs) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", args.seconds);
    }
    let max = crate::experiment::spec::MAX_DURATION_S;
    if args.seconds > max {
        bail!(
            "--seconds must be at most {max} (2 h, the longest experiment), got {}",
            args.seconds
        );
    }
    let rig = RigConfig::load_or_default(args.rig.as_deref())?;
    let is_csv = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    // Before anything is simulated.
    if is_csv {
        check_new_output(&args.output, args.overwrite)?;
    } else {
        check_new_recording(&args.output, args.overwrite)?;
    }
    if !is_csv {
        return write_mcap(args, &rig);
    }
    let rows = simulate(&rig, args.seconds, args.seed, !args.no_noise)?;
    let f = create_new(&args.output, args.overwrite)?;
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

/// Simulate like [`simulate`] and write every channel (raw and calibrated values) to an MCAP session.
fn write_mcap(args: &SimArgs, rig: &RigConfig) -> Result<()> {
    use leg_recorder::convert::{bench_step_records, event, host_ns};
    use leg_recorder::info::AttachmentFile;
    use leg_recorder::{SessionInfo, SessionWriter, WriterOptions};

    let noise = !args.no_noise;
    let mut info = SessionInfo::new("sim");
    info.rig = Some(rig.clone());
    let spec = [
        ("kind", "simulated bench".to_string()),
        ("excitation", "multisine (default knee torque)".to_string()),
        ("seconds", args.seconds.to_string()),
        ("seed", args.seed.to_string()),
        ("noise", noise.to_string()),
        ("rate_hz", rig.simulation.rate_hz.to_string()),
    ];
    info.experiment = spec
        .iter()
        .map(|(k, v)| ((*k).to_string(), v.clone()))
        .collect();
    let rig_text = match &args.rig {
        Some(p) => std::fs::read(p).with_context(|| format!("reading {}", p.display()))?,
        None => leg_estimator::config::DEFAULT_RIG_TOML.as_bytes().to_vec(),
    };
    info.attachments.push(AttachmentFile {
        name: "rig.toml".into(),
        media_type: "application/toml".into(),
        data: rig_text,
    });
    let spec_json = serde_json::to_vec_pretty(&info.experiment)?;
    info.attachments.push(AttachmentFile {
        name: "experiment.json".into(),
        media_type: "application/json".into(),
        data: spec_json.clone(),
    });

    let opts = WriterOptions {
        overwrite: args.overwrite,
        viewer: Some(leg_recorder::viewer::LegGeometry::of(rig)),
        ..WriterOptions::default()
    };
    let mut w = SessionWriter::create(&args.output, &info, &opts)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let cal = leg_estimator::sensors::calibration::Calibration::from_config(rig);
    let mut bench = Bench::with_noise(rig, args.seed, noise);
    let excitation = Multisine::default_knee_torque();
    let n = (args.seconds * rig.simulation.rate_hz).round() as usize;
    let detail = String::from_utf8_lossy(&spec_json).into_owned();
    w.write(&event(0, 0.0, "start", &detail))?;
    let mut last_t = 0.0;
    for _ in 0..n {
        let t = bench.time_s();
        let raw = excitation.value(t, args.seconds);
        let limit = rig.limits.knee_torque_nm;
        let tau = raw.clamp(-limit, limit);
        let s = bench.step(tau)?;
        for r in bench_step_records(&s, rig, &cal, tau != raw) {
            w.write(&r)?;
        }
        last_t = s.t_s;
    }
    w.write(&event(host_ns(last_t), last_t, "stop", "completed"))?;
    let summary = w.finish(0)?;
    eprintln!(
        "wrote {n} samples ({:.1} s, {} messages, {} bytes) to {}",
        args.seconds,
        summary.messages,
        summary.bytes,
        summary.path.display()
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
