//! Monte Carlo known-truth study of every identification method on the simulated bench.
//!
//! `cargo run --release -p leg-estimator --example identify_study -- [RUNS] [--seconds S] [--json OUT]`
//! (default 100 runs of 30 s on the default rig). Prints the markdown tables of
//! `docs/identification.md`, "Known-truth study".

use anyhow::{Context, Result, bail};
use leg_estimator::RigConfig;
use leg_estimator::identify::study::{StudySettings, run_study};

fn main() -> Result<()> {
    let rig = RigConfig::load_or_default(None)?;
    let mut settings = StudySettings::for_rig(&rig);
    let mut json: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = Some(args.next().context("--json needs a path")?),
            "--seconds" => {
                settings.seconds = args.next().context("--seconds needs a value")?.parse()?
            }
            s if s.parse::<usize>().is_ok() => settings.runs = s.parse()?,
            other => bail!("unknown argument {other:?}"),
        }
    }
    let report = run_study(&rig, &settings, &|done, total| {
        if done % 10 == 0 || done == total {
            eprintln!("{done}/{total} runs");
        }
    })?;
    println!("{}", report.markdown());
    println!(
        "{} runs of {} s (validation {} s) in {:.1} s on {} threads",
        report.runs, report.seconds, report.validation_seconds, report.wall_time_s, report.threads
    );
    for s in &report.summaries {
        if s.failed > 0 {
            let first = report
                .results
                .iter()
                .flat_map(|r| r.methods.iter())
                .find(|m| m.method == s.method && m.error.is_some())
                .and_then(|m| m.error.clone())
                .unwrap_or_default();
            println!(
                "{}: {} failed runs, e.g. {first}",
                s.method.label(),
                s.failed
            );
        }
    }
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {path}"))?;
    }
    Ok(())
}
