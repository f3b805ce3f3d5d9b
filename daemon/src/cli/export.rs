//! `leg export`: write a session's samples as an interchange CSV.

use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use leg_estimator::interchange::write_csv;
use leg_recorder::Session;
use leg_recorder::align::align;
use leg_recorder::convert::session_rows;
use leg_recorder::output::{check_new_output, create_new};

/// Arguments of `leg export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Session file (MCAP).
    pub session: PathBuf,
    /// Output CSV.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file; without it an existing one is refused before anything
    /// is computed.
    #[arg(long)]
    pub overwrite: bool,
    /// Resample onto a uniform grid at this rate (Hz), aligned on host time; without it, one row per
    /// sensor-board sample at its own time (lossless).
    #[arg(long)]
    pub rate: Option<f64>,
}

/// Run `leg export`.
pub fn run(args: &ExportArgs) -> Result<()> {
    check_new_output(&args.output, args.overwrite)?;
    let session = Session::load(&args.session)?;
    let rows = match args.rate {
        None => session_rows(&session)?,
        Some(rate) => {
            let a = align(&session, rate)?;
            eprintln!(
                "aligned at {rate} Hz: {} grid points, {} in gaps, recorder dropped {}",
                a.gaps.grid_points,
                a.gaps.grid_points_in_gaps,
                a.gaps
                    .recorder_dropped
                    .map_or_else(|| "n/a".to_string(), |d| d.to_string())
            );
            for s in &a.gaps.streams {
                eprintln!(
                    "  {}: {} samples, period {:.6} s, {} gaps ({} missing)",
                    s.topic,
                    s.samples,
                    s.nominal_period_s,
                    s.gaps.len(),
                    s.missing_in_gaps()
                );
            }
            a.rows
        }
    };
    let f = create_new(&args.output, args.overwrite)?;
    write_csv(BufWriter::new(f), rows.iter())
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("wrote {} rows to {}", rows.len(), args.output.display());
    Ok(())
}
