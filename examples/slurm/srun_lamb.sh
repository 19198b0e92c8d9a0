#!/bin/bash
# The Lamb run decomposed over MPI ranks (the `mpi` build), hybrid: each rank runs rayon
# threads on the cores SLURM gives its task. The file equals the one-process file, bit for
# bit, apart from /parameters/provenance. Rank 0 writes it; add --mpi-io to the mdca line to
# have all tasks write it together through MPI-IO (on Lustre, GPFS or a local disk).
#
#   module load openmpi hdf5-mpi             # the cluster's MPI and parallel HDF5
#   HDF5_DIR=<that HDF5> cargo build --release --features mpi
#   sbatch examples/slurm/srun_lamb.sh
#
# Checkpoints and --resume work under MPI (a resume may use another number of tasks), and so
# does [damping].
# Rank 0 alone builds the whole model and sends every other task its part: rank 0 needs the
# memory of the whole model (about 0.5 kB per automaton), the others that of their part
# (about 0.6 kB per automaton of it). --mem-per-cpu must cover rank 0's whole model on the
# cores of its task; the other tasks use far less of theirs.
#
#SBATCH --job-name=lamb-mpi
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4
#SBATCH --cpus-per-task=8
#SBATCH --mem-per-cpu=2G
#SBATCH --time=01:00:00
#SBATCH --output=runs/%x-%j.log
set -euo pipefail
mkdir -p runs
SCENARIO=${SCENARIO:-scenarios/lamb.toml}
OUT=${OUT:-runs/lamb-mpi.h5}
# --cpu-bind=cores keeps each rank's threads on its own cores.
srun --cpu-bind=cores mdca run "$SCENARIO" -o "$OUT" -j "${SLURM_CPUS_PER_TASK:-1}" \
    --log "${OUT%.h5}.mdca.log"
