//! Write a short noise-free simulated session as interchange CSV (development aid):
//! `cargo run -p leg-estimator --example sim_csv -- OUT.csv [RIG.toml]`.
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::interchange::{InterchangeRow, write_csv};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).ok_or("usage: sim_csv OUT.csv [RIG.toml]")?;
    let rig = RigConfig::load_or_default(args.get(2).map(std::path::Path::new))?;
    let mut b = Bench::with_noise(&rig, 1, false);
    let ex = Multisine::default_knee_torque();
    let secs = 20.0;
    let mut rows = Vec::new();
    for _ in 0..(secs * rig.simulation.rate_hz) as usize {
        rows.push(InterchangeRow::from(&b.step(ex.value(b.time_s(), secs))?));
    }
    write_csv(
        std::io::BufWriter::new(std::fs::File::create(out)?),
        rows.iter(),
    )?;
    Ok(())
}
