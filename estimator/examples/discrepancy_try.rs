//! Try the discrepancy workflow on one hidden-effect case of the study:
//! `cargo run --release -p leg-estimator --example discrepancy_try -- [EFFECT_ID|clean|drag] [SEED]`.

use leg_estimator::RigConfig;
use leg_estimator::discrepancy::EffectId;
use leg_estimator::discrepancy::study::{Case, Hidden, StudySettings, simulate_case};
use leg_estimator::discrepancy::workflow::run;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("clean");
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5000);
    let hidden: Vec<Hidden> = which
        .split('+')
        .filter(|w| *w != "clean")
        .map(|w| {
            if w == "drag" {
                Ok(Hidden::QuadraticDrag)
            } else {
                EffectId::from_id(w)
                    .map(Hidden::Library)
                    .ok_or(format!("unknown effect {w}"))
            }
        })
        .collect::<Result<_, _>>()?;
    let rig = RigConfig::load_or_default(None)?;
    let mut s = StudySettings::default();
    s.workflow.validate.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    let t = std::time::Instant::now();
    let (p, pv) = simulate_case(&rig, &Case { hidden }, &s, seed)?;
    println!("simulated in {:.2} s", t.elapsed().as_secs_f64());
    let rep = run(&p, &pv, &s.workflow)?;
    for it in &rep.iterations {
        println!(
            "iteration {} model {:?} cost {:.1} held-out chi2 {:.1} per group/n {:?}",
            it.index,
            it.model,
            it.cost,
            it.held_out.chi2(),
            it.held_out
                .group_chi2
                .map(|c| c / it.held_out.samples as f64)
        );
        for c in &it.candidates {
            println!(
                "  {:28} dchi2 {:12.1} dBIC {:12.1} held {:9.1} {:7.3} boot {:.2} col {:.3} z {:8.1} {} {} {:?}",
                c.effect.id(),
                c.delta_chi2,
                c.delta_bic,
                c.heldout_delta_chi2,
                c.heldout_gain,
                c.bootstrap_inclusion,
                c.collinearity,
                c.z,
                if c.significant { "SIG" } else { "   " },
                c.plausibility_note,
                c.parameters
                    .iter()
                    .map(|p| (p.name.as_str(), p.value))
                    .collect::<Vec<_>>()
            );
        }
        println!("  -> {}", it.verdict.describe());
    }
    println!("{}", rep.conclusion);
    println!(
        "sim gaps: {:?}",
        rep.gaps
            .simulation_sse
            .iter()
            .map(|(n, g)| (n.as_str(), g.before, g.after))
            .collect::<Vec<_>>()
    );
    println!("runtime {:.2} s", rep.runtime_s);
    Ok(())
}
