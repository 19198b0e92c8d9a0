//! `mpirun -n N mpi_domains SCENARIO STEPS [KEY=VALUE ...]`: step a scenario decomposed over
//! the MPI ranks, then in one process on every rank, and compare every owned automaton and
//! bond bit for bit. Rank 0 prints the result, the halo traffic and the time of the
//! decomposed steps; the exit code is 1 when any rank differs.

use mdca::domain::{self, Halo};
use mdca::scenario::ScenarioText;
use mpi::collective::SystemOperation;
use mpi::traits::*;
use std::time::Instant;

fn main() {
    let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled).expect("MPI");
    let world = universe.world();
    let (rank, ranks) = (world.rank() as usize, world.size() as usize);
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: mpirun -n N mpi_domains SCENARIO STEPS [KEY=VALUE ...]");
        std::process::exit(2);
    }
    let text = std::fs::read_to_string(&args[1]).expect("scenario");
    let steps: usize = args[2].parse().expect("STEPS");
    let built = ScenarioText::new(text, &args[3..])
        .and_then(|t| t.setup())
        .and_then(|s| s.build())
        .unwrap_or_else(|e| {
            eprintln!("{}: {}", args[1], e.message);
            std::process::exit(2)
        });
    let mut global = built.sim;
    // MDCA_GRID=PXxPYxPZ or bisection: that partition, else the automatic one.
    let parts = match std::env::var("MDCA_GRID") {
        Ok(g) => domain::partition::parse_grid(&g)
            .and_then(|g| domain::Partition::given(&global.sys, g, ranks))
            .expect("MDCA_GRID"),
        Err(_) => domain::Partition::auto(&global.sys, ranks),
    };
    let subs = domain::split(&global.sys, &parts);
    let sub = &subs[rank];
    let mut local = domain::local_simulation(&global, sub, domain::mpi::MpiHalo::halo(sub))
        .expect("local system");
    // The set-up's exchange waited for the other ranks' builds: not part of the steps.
    let waited_before = match &local.sys.halo {
        Halo::Mpi(halo) => halo.traffic().2,
        _ => unreachable!(),
    };
    world.barrier();
    let t0 = Instant::now();
    for _ in 0..steps {
        local.step().expect("stable");
    }
    world.barrier();
    let seconds = t0.elapsed().as_secs_f64();
    for _ in 0..steps {
        global.step().expect("stable");
    }
    let diffs = domain::differences(&global.sys, &local.sys, sub, 3);
    for d in &diffs {
        eprintln!("rank {rank}: {d}");
    }
    let mut bad = 0u64;
    world.all_reduce_into(&(diffs.len() as u64), &mut bad, SystemOperation::sum());
    let Halo::Mpi(halo) = &local.sys.halo else {
        unreachable!()
    };
    let (bytes, exchanges, wait) = halo.traffic();
    let wait = wait - waited_before;
    let mut total_bytes = 0u64;
    world.all_reduce_into(&bytes, &mut total_bytes, SystemOperation::sum());
    let mut max_wait = 0.0f64;
    world.all_reduce_into(&wait, &mut max_wait, SystemOperation::max());
    if rank == 0 {
        let n = global.sys.n_real;
        println!(
            "{} ranks ({}), {} automata, {} steps: {}; halo {:.1} kB per step ({} exchanges per step); \
             decomposed steps {:.3} s ({:.3e} automaton-steps/s), in messages up to {:.1} %",
            ranks,
            domain::partition::layout(parts.grid_shape()),
            n,
            steps,
            if bad == 0 {
                "bit-identical to one process".to_string()
            } else {
                format!("{bad} differences")
            },
            total_bytes as f64 / steps.max(1) as f64 / 1e3,
            exchanges as f64 / steps.max(1) as f64,
            seconds,
            (n * steps) as f64 / seconds,
            100.0 * max_wait / seconds
        );
    }
    if bad > 0 {
        std::process::exit(1);
    }
}
