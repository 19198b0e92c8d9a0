//! `cargo bench`: the throughput table of `mdca bench` (automaton-steps/s, bond-steps/s,
//! bytes per automaton) for cubic and FCC blocks with independent rotation, 1 and 2 threads.
//! Set MDCA_BENCH_FULL=1 for the sizes up to 10^6 automata.

use mdca::bench::{header, row, run_one};
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;

fn main() {
    let full = std::env::var_os("MDCA_BENCH_FULL").is_some();
    let cases: &[(Packing, usize, u64)] = if full {
        &[
            (Packing::Cubic, 22, 400),
            (Packing::Cubic, 47, 60),
            (Packing::Cubic, 100, 12),
            (Packing::Fcc, 28, 200),
            (Packing::Fcc, 126, 8),
        ]
    } else {
        &[
            (Packing::Cubic, 22, 200),
            (Packing::Cubic, 47, 30),
            (Packing::Fcc, 28, 100),
        ]
    };
    println!("{}", header());
    for &(p, n, steps) in cases {
        for threads in [1, 2] {
            println!(
                "{}",
                row(&run_one(p, RotationMode::Independent, n, threads, steps))
            );
        }
    }
}
