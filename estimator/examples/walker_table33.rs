//! Reproduce the thesis's Table 3.3 (3-link walker, four noise cases, MLE / WLS-FCD / HEKF / RLS).
//!
//! `cargo run --release -p leg-estimator --example walker_table33 -- [RUNS] [--json OUT]`
//! (default 200 runs per case). Prints the markdown table of `docs/identification.md`.

use anyhow::{Context, Result, bail};
use leg_estimator::walker_study::{Table33Settings, run_table33};

fn main() -> Result<()> {
    let mut settings = Table33Settings::default();
    let mut json: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = Some(args.next().context("--json needs a path")?),
            s if s.parse::<usize>().is_ok() => settings.runs = s.parse()?,
            other => bail!("unknown argument {other:?}; usage: walker_table33 [RUNS] [--json OUT]"),
        }
    }
    let report = run_table33(&settings)?;
    println!("{}", report.markdown());
    println!(
        "{} runs per case × {} cases in {:.1} s on {} threads",
        settings.runs,
        report.cases.len(),
        report.wall_time_s,
        report.threads
    );
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {path}"))?;
    }
    Ok(())
}
