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

/// Run one row: generate its session, split it, analyse it. With `keep`, the session (interchange
/// CSV) and the sparse rig the analysis was given are also written there, as `row-INDEX.csv` and
/// `row-INDEX.rig.toml`, so `leg discrepancy` can be run on them.
pub fn run_row(
    generator: &Generator,
    index: usize,
    row: &Row,
    dir: &std::path::Path,
    keep: Option<&std::path::Path>,
    stick_phase: bool,
    knee_cutoff_hz: Option<f64>,
) -> FamilyRun {
    let started = Instant::now();
    let seed = FIRST_SEED + index as u64;
    let label = row.hidden.label();
    let rig = sparse_rig(&leg_of(row.params));
    let session = generator.session(row, seed, dir).and_then(|rows| {
        if let Some(k) = keep {
            keep_session(k, index, &rows, &rig)?;
        }
        Ok(rows)
    });
    let prepared = session.and_then(|rows| {
        let ds = Dataset::from_rows(&rows, &rig).context("reading the generated session")?;
        let (id, val) = ds.split(row.split);
        let prep = PrepSettings {
            coulomb_smoothing_rad_s: 0.0,
            ..PrepSettings::default()
        }
        .with_fixed_knee_cutoff(knee_cutoff_hz);
        let p = Prepared::new(&id, &prep)?;
        let pv = Prepared::new(&val, &prep.with_knee_cutoff_of(&p))?;
        Ok((p, pv))
    });
    let s = StudySettings {
        choose_coulomb: true,
        stick_phase,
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

/// Which rows of a slice to run, and where to keep their sessions.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// Row indices of the slice to run (empty: all). A row keeps its index, so its noise seed.
    pub rows: Vec<usize>,
    /// Directory that receives each row's session and rig (see [`run_row`]).
    pub keep: Option<std::path::PathBuf>,
    /// Let the baseline also choose a stick band (`--stick-phase`).
    pub stick_phase: bool,
    /// A fixed wide-band knee cut-off [Hz] (`--knee-cutoff`; `None`: chosen from each session).
    pub knee_cutoff_hz: Option<f64>,
}

/// Run the rows of `slice` chosen by `select` on `jobs` threads; `progress` gets the number of
/// rows done.
pub fn run_matrix(
    slice: Slice,
    select: &Selection,
    jobs: usize,
    generator: &Generator,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FamiliesReport> {
    let start = Instant::now();
    let all = design::design(slice);
    if let Some(bad) = select.rows.iter().find(|&&i| i >= all.len()) {
        anyhow::bail!(
            "row {bad} is not in the design (it has rows 0 to {})",
            all.len() - 1
        );
    }
    let chosen: Vec<(usize, Row)> = all
        .into_iter()
        .enumerate()
        .filter(|(i, _)| select.rows.is_empty() || select.rows.contains(i))
        .collect();
    let rows: Vec<Row> = chosen.iter().map(|(_, r)| *r).collect();
    let keep = select.keep.as_deref();
    if let Some(dir) = keep {
        // Refused before anything runs (a full design runs for most of an hour).
        for (i, _) in &chosen {
            for p in kept_files(dir, *i) {
                if p.exists() {
                    anyhow::bail!("{} exists; choose another --keep directory", p.display());
                }
            }
        }
    }
    let runs = in_parallel(&rows, jobs, progress, |i, r, dir| {
        run_row(
            generator,
            chosen[i].0,
            r,
            dir,
            keep,
            select.stick_phase,
            select.knee_cutoff_hz,
        )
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

/// Write one row's session and rig into `dir`, refusing to replace a file.
fn keep_session(
    dir: &std::path::Path,
    index: usize,
    rows: &[leg_estimator::interchange::InterchangeRow],
    rig: &leg_estimator::RigConfig,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let [csv, toml_path] = kept_files(dir, index);
    let file = std::fs::File::create_new(&csv)
        .with_context(|| format!("creating {} (it must not exist)", csv.display()))?;
    leg_estimator::interchange::write_csv(std::io::BufWriter::new(file), rows)
        .with_context(|| format!("writing {}", csv.display()))?;
    std::fs::File::create_new(&toml_path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, rig.to_toml_string().as_bytes()))
        .with_context(|| format!("writing {} (it must not exist)", toml_path.display()))?;
    Ok(())
}

/// The session and rig files `--keep` writes for row `index`.
fn kept_files(dir: &std::path::Path, index: usize) -> [std::path::PathBuf; 2] {
    [
        dir.join(format!("row-{index}.csv")),
        dir.join(format!("row-{index}.rig.toml")),
    ]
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
        let highest = PrepSettings::default().knee_wide_cutoff_hz;
        let lowered: Vec<String> = self
            .runs
            .iter()
            .filter(|r| r.outcome.knee_wide_cutoff_hz < highest)
            .map(|r| format!("row {}: {:.0} Hz", r.index, r.outcome.knee_wide_cutoff_hz))
            .collect();
        let banded: Vec<String> = self
            .runs
            .iter()
            .filter(|r| r.outcome.residual_band_rad_s > 0.0)
            .map(|r| format!("row {}: {} rad/s", r.index, r.outcome.residual_band_rad_s))
            .collect();
        let banded = if banded.is_empty() {
            String::new()
        } else {
            format!(
                "; a stick band joined before \"unexplained residual\" in {} ({})",
                banded.len(),
                banded.join(", ")
            )
        };
        format!(
            "{}\n{}\n**Hidden effect → first answer**\n\n{}\n{} rows on {} jobs in {:.0} s; the \
             wide-band knee cut-off lowered from {highest:.0} Hz in {} of them{}{banded}\n",
            tally::totals_markdown(&tally::totals(&self.runs)),
            tally::per_level_markdown(&self.runs),
            tally::confusion_markdown(&self.runs),
            self.rows,
            self.jobs,
            self.wall_time_s,
            lowered.len(),
            if lowered.is_empty() {
                String::new()
            } else {
                format!(" ({})", lowered.join(", "))
            }
        )
    }
}
