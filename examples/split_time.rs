//! The time rank 0 takes to split a model over N ranks (`domain::split`), for the start-up of
//! large decomposed runs, and the exchanged halo of the automatic partition against slabs
//! across z (docs/scaling.md):
//!
//!     cargo run --release --example split_time -- scenarios/lamb.toml 2,64,1000 [KEY=VALUE ...]

use mdca::domain::partition::layout;
use mdca::domain::{Partition, Subdomain, split};
use mdca::scenario::ScenarioText;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, scenario, counts, sets @ ..] = &args[..] else {
        return Err("usage: split_time SCENARIO.toml N1,N2,... [KEY=VALUE ...]".into());
    };
    let text = std::fs::read_to_string(scenario).map_err(|e| format!("{scenario}: {e}"))?;
    let sim = ScenarioText::new(text, sets)
        .and_then(|t| t.setup())
        .map_err(|e| e.to_string())?
        .build()
        .map_err(|e| e.to_string())?
        .sim;
    for count in counts.split(',') {
        let ranks: usize = count.parse().map_err(|_| format!("rank count {count}"))?;
        let started = std::time::Instant::now();
        let parts = Partition::auto(&sim.sys, ranks);
        let chosen = started.elapsed().as_secs_f64();
        let started = std::time::Instant::now();
        let subs = split(&sim.sys, &parts);
        let seconds = started.elapsed().as_secs_f64();
        let kept: usize = subs.iter().map(|s| s.bond_global.len()).sum();
        let halo = |subs: &[Subdomain]| subs.iter().map(Subdomain::received).sum::<usize>();
        let slabs = Partition::grid(&sim.sys, [1, 1, ranks])
            .map(|p| halo(&split(&sim.sys, &p)).to_string())
            .unwrap_or_else(|e| e);
        println!(
            "{} automata, {} bonds, {ranks} ranks ({}, chosen in {chosen:.3} s): split in \
             {seconds:.3} s ({kept} bonds kept over all ranks), {} halo automata (slabs \
             across z: {slabs})",
            sim.sys.n_real,
            sim.sys.n_bonds(),
            layout(parts.grid_shape()),
            halo(&subs)
        );
    }
    Ok(())
}
