//! `leg import`: turn an interchange CSV into a session recording (MCAP).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use leg_estimator::RigConfig;
use leg_estimator::interchange::read_csv_file;
use leg_recorder::SessionInfo;
use leg_recorder::convert::import_rows;
use leg_recorder::info::AttachmentFile;
use leg_recorder::output::check_new_recording;

/// Arguments of `leg import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// Interchange CSV (columns t, tau2, q2_opt, q1_hall, q2_hall, ax, ay, az, gx, gy, gz).
    pub csv: PathBuf,
    /// Rig configuration (TOML); unset keys take the defaults. Defaults to the embedded rig.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Output session file (MCAP).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file; without it an existing one is refused before anything
    /// is computed.
    #[arg(long)]
    pub overwrite: bool,
}

/// Run `leg import`.
pub fn run(args: &ImportArgs) -> Result<()> {
    check_new_recording(&args.output, args.overwrite)?;
    let rig = RigConfig::load_or_default(args.rig.as_deref())?;
    leg_recorder::memory::ensure_fits_in_memory(
        &args.csv,
        leg_recorder::memory::CSV_MEMORY_PER_BYTE,
    )?;
    let rows = read_csv_file(&args.csv)?;
    let mut info = SessionInfo::new("import");
    info.rig = Some(rig.clone());
    let mut experiment = BTreeMap::new();
    experiment.insert("kind".into(), "imported interchange CSV".into());
    experiment.insert("source_csv".into(), args.csv.display().to_string());
    experiment.insert("rows".into(), rows.len().to_string());
    info.experiment = experiment;
    let rig_text = match &args.rig {
        Some(p) => std::fs::read(p).with_context(|| format!("reading {}", p.display()))?,
        None => leg_estimator::config::DEFAULT_RIG_TOML.as_bytes().to_vec(),
    };
    info.attachments.push(AttachmentFile {
        name: "rig.toml".into(),
        media_type: "application/toml".into(),
        data: rig_text,
    });
    let summary = import_rows(&args.output, &rows, &rig, &info, args.overwrite)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "imported {} rows from {} into {} ({} messages, {} bytes)",
        rows.len(),
        args.csv.display(),
        summary.path.display(),
        summary.messages,
        summary.bytes
    );
    Ok(())
}
