//! `cargo bench`: the throughput table of `mdca bench` (automaton-steps/s, bond-steps/s,
//! bytes per automaton, share of the triad bandwidth bound) for cubic and FCC blocks with
//! independent rotation, 1 and 2 threads. Set MDCA_BENCH_FULL=1 for sizes up to 10^6.

use mdca::bench::{header, row, run_case, triad_with};
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;

fn main() {
    let full = std::env::var_os("MDCA_BENCH_FULL").is_some();
    let sizes: &[usize] = if full {
        &[10_000, 100_000, 1_000_000]
    } else {
        &[10_000, 100_000]
    };
    let triads: Vec<(usize, f64)> = [1, 2]
        .iter()
        .map(|&t| (t, triad_with(t, 1 << 24)))
        .collect();
    println!("{}", header());
    for p in [Packing::Cubic, Packing::Fcc] {
        for &n in sizes {
            for &(t, gb) in &triads {
                println!(
                    "{}",
                    row(&run_case(p, RotationMode::Independent, n, t, 1.0, gb))
                );
            }
        }
    }
}
