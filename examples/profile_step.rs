//! Instruction-count profiling helper: `valgrind --tool=callgrind target/release/examples/profile_step`.
use mdca::bench;
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;
fn main() {
    let packing = if std::env::args().any(|a| a == "fcc") {
        Packing::Fcc
    } else {
        Packing::Cubic
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = bench::block(packing, RotationMode::Independent, 20);
        for _ in 0..20 {
            sim.step().unwrap();
        }
        println!("{}", sim.counters);
    });
}
