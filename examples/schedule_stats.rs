//! Print the bond-pass schedule of a periodic block: phases, tasks, bonds per task.
use mdca::bench::{block, layers_for};
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;

fn main() {
    for (p, n) in [
        (Packing::Cubic, 10_000),
        (Packing::Cubic, 1_000_000),
        (Packing::Fcc, 10_000),
        (Packing::Fcc, 1_000_000),
    ] {
        let sim = block(p, RotationMode::Independent, layers_for(p, n));
        let t = &sim.sys.topology;
        let phases: Vec<String> = t
            .phases()
            .iter()
            .map(|ph| {
                let sizes: Vec<usize> = ph.tasks.iter().map(|r| r.len()).collect();
                format!(
                    "{}{} tasks (bonds {}..{})",
                    if ph.parallel { "" } else { "serial " },
                    ph.tasks.len(),
                    sizes.iter().min().unwrap_or(&0),
                    sizes.iter().max().unwrap_or(&0)
                )
            })
            .collect();
        println!(
            "{p:?} {}: {} bonds; {}",
            sim.sys.n_real,
            t.n_bonds(),
            phases.join("; ")
        );
    }
}
