//! The independent-family matrix of `leg study discrepancy --families`: sessions from MuJoCo (the
//! Python generator of the test suite, not the project's simulator) over a covering design of
//! friction laws, parameter sets, excitations, lengths, splits, noise levels, initial transients
//! and hidden effects, each analysed as `leg discrepancy` does by default, tallied per factor level.

pub mod design;
pub mod generate;
pub mod identify;
pub mod tally;

use std::time::Instant;

use anyhow::{Context, Result};
use leg_estimator::discrepancy::study::{StudySettings, analyse, failed};
use leg_estimator::identify::{Dataset, PrepSettings, Prepared};
use rayon::prelude::*;
use serde::Serialize;

use design::{Row, Slice};
use generate::{Generator, leg_of, sparse_rig};
use tally::FamilyRun;

/// First noise seed of the matrix (row i uses FIRST_SEED + i).
pub const FIRST_SEED: u64 = 7000;

/// The matrix's result.
#[derive(Debug, Clone, Serialize)]
pub struct FamiliesReport {
    /// Rows run.
    pub rows: usize,
    /// Parallel jobs.
    pub jobs: usize,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Every run.
    pub runs: Vec<FamilyRun>,
}

/// Run one row: generate its session, split it, analyse it.
pub fn run_row(generator: &Generator, index: usize, row: &Row, dir: &std::path::Path) -> FamilyRun {
    let started = Instant::now();
    let seed = FIRST_SEED + index as u64;
    let label = row.hidden.label();
    let rig = sparse_rig(&leg_of(row.params));
    let prepared = generator.session(row, seed, dir).and_then(|rows| {
        let ds = Dataset::from_rows(&rows, &rig).context("reading the generated session")?;
        let (id, val) = ds.split(row.split);
        let prep = PrepSettings {
            coulomb_smoothing_rad_s: 0.0,
            ..PrepSettings::default()
        };
        Ok((Prepared::new(&id, &prep)?, Prepared::new(&val, &prep)?))
    });
    let s = StudySettings {
        choose_coulomb: true,
        ..StudySettings::default()
    };
    let outcome = match prepared {
        Ok((p, pv)) => analyse(&rig, p, pv, &s, &label, seed, started),
        Err(e) => failed(&label, seed, &format!("{e:#}"), started),
    };
    FamilyRun {
        index,
        row: *row,
        outcome,
    }
}

/// Run the rows of `slice` on `jobs` threads; `progress` gets the number of rows done.
pub fn run_matrix(
    slice: Slice,
    jobs: usize,
    generator: &Generator,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FamiliesReport> {
    let start = Instant::now();
    let rows = design::design(slice);
    let runs = in_parallel(&rows, jobs, progress, |i, r, dir| {
        run_row(generator, i, r, dir)
    })?;
    Ok(FamiliesReport {
        rows: rows.len(),
        jobs,
        wall_time_s: start.elapsed().as_secs_f64(),
        runs,
    })
}

/// `f(index, row, scratch directory)` for every row on a pool of `jobs` threads, in row order;
/// `progress` gets the number of rows done.
pub fn in_parallel<T: Send>(
    rows: &[Row],
    jobs: usize,
    progress: &(dyn Fn(usize) + Sync),
    f: impl Fn(usize, &Row, &std::path::Path) -> T + Sync,
) -> Result<Vec<T>> {
    let dir = tempdir()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .context("starting the worker threads")?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let out = pool.install(|| {
        rows.par_iter()
            .enumerate()
            .map(|(i, r)| {
                let x = f(i, r, &dir);
                progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                x
            })
            .collect()
    });
    std::fs::remove_dir_all(&dir).ok();
    Ok(out)
}

/// A scratch directory of this process for the generator's files.
fn tempdir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("leg-families-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    Ok(d)
}

impl FamiliesReport {
    /// The printed result: totals, per-level tables, confusion matrix, runtime.
    pub fn markdown(&self) -> String {
        format!(
            "{}\n{}\n**Hidden effect → first answer**\n\n{}\n{} rows on {} jobs in {:.0} s\n",
            tally::totals_markdown(&tally::totals(&self.runs)),
            tally::per_level_markdown(&self.runs),
            tally::confusion_markdown(&self.runs),
            self.rows,
            self.jobs,
            self.wall_time_s
        )
    }
}
