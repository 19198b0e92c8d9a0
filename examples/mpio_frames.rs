//! `mpirun -n N mpio_frames SCENARIO FILE [deflate]`: every rank writes frames of a
//! per-automaton series into one HDF5 file through MPI-IO, each rank the rows of the automata
//! it owns in the scenario's automatic process grid (`output::mpio`). Frame t holds (t + 1)
//! times the reference positions, as f64 [T, n, 3]; uncompressed with independent transfers,
//! or with shuffle + deflate (`deflate`) and collective ones. Rank 0 then reads the file back
//! and compares every value; the exit code is 1 when one differs. Files written from
//! different rank counts are meant to be identical byte for byte (`scripts/mpi-check`).

use mdca::domain;
use mdca::output::mpio::{self, Transfer};
use mdca::scenario::ScenarioText;
use mpi::traits::*;

const FRAMES: usize = 4;

fn main() {
    let universe = mpi::initialize().expect("MPI");
    let world = universe.world();
    let (rank, ranks) = (world.rank() as usize, world.size() as usize);
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: mpirun -n N mpio_frames SCENARIO FILE [deflate]");
        std::process::exit(2);
    }
    let deflate = args.get(3).is_some_and(|a| a == "deflate");
    let text = std::fs::read_to_string(&args[1]).expect("scenario");
    let built = ScenarioText::new(text, &[])
        .and_then(|t| t.setup())
        .and_then(|s| s.build())
        .unwrap_or_else(|e| {
            eprintln!("{}: {}", args[1], e.message);
            std::process::exit(2)
        });
    let sys = &built.sim.sys;
    let n = sys.n_real;
    let parts = domain::Partition::auto(sys, ranks);
    let owned: Vec<u32> = (0..n as u32)
        .filter(|&i| parts.owner(i as usize) == rank)
        .collect();
    let value = |t: usize, i: usize, c: usize| (t + 1) as f64 * sys.pos0.get(i)[c];
    let path = std::path::Path::new(&args[2]);
    let file = mpio::create(path, &world).expect("create the file");
    let series = file
        .create_group("particles/automata/position")
        .expect("group");
    let chunk_rows = n.min(65_536);
    let mut builder = series
        .new_dataset::<f64>()
        .shape((0.., n, 3))
        .chunk((1, chunk_rows, 3));
    let transfer = if deflate {
        builder = builder.shuffle().deflate(1);
        Transfer::Collective
    } else {
        Transfer::Independent
    };
    let ds = builder.create("value").expect("dataset");
    let mut rows = Vec::with_capacity(3 * owned.len());
    for t in 0..FRAMES {
        ds.resize((t + 1, n, 3)).expect("resize");
        rows.clear();
        for &i in &owned {
            rows.extend((0..3).map(|c| value(t, i as usize, c)));
        }
        mpio::write_rows(&ds, t, &owned, &rows, transfer).expect("write");
    }
    drop(ds);
    drop(series);
    mpio::close(file).expect("close the file");
    world.barrier();
    let mut bad = 0u8;
    if rank == 0 {
        let file = hdf5::File::open(path).expect("read back");
        let v: ndarray::Array3<f64> = file
            .dataset("particles/automata/position/value")
            .and_then(|d| d.read())
            .expect("read");
        let wrong = (0..FRAMES)
            .flat_map(|t| (0..n).flat_map(move |i| (0..3).map(move |c| (t, i, c))))
            .filter(|&(t, i, c)| v[[t, i, c]].to_bits() != value(t, i, c).to_bits())
            .count();
        println!(
            "mpio_frames: {FRAMES} frames of {n} automata from {ranks} ranks ({}), {wrong} values differ",
            if deflate {
                "shuffle + deflate, collective"
            } else {
                "uncompressed, independent"
            }
        );
        bad = u8::from(wrong > 0 || v.shape() != [FRAMES, n, 3]);
    }
    world.process_at_rank(0).broadcast_into(&mut bad);
    // MPI_Finalize before the exit code.
    drop(universe);
    std::process::exit(i32::from(bad));
}
