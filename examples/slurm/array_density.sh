#!/bin/bash
# A job array over a material parameter: one Lamb run per density, each named from its own
# keys and array index by mdca (no shell string building for the output name).
#
#   sbatch examples/slurm/array_density.sh
#
#SBATCH --job-name=lamb-density
#SBATCH --array=0-4
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=00:30:00
#SBATCH --output=runs/%x_%a.log
set -euo pipefail
mkdir -p runs
DENSITIES=(7600 7700 7800 7900 8000)
D=${DENSITIES[$SLURM_ARRAY_TASK_ID]}
# -j: the cores SLURM gave this task (rayon would otherwise take every core of the node).
mdca run scenarios/lamb.toml -j "${SLURM_CPUS_PER_TASK:-1}" \
    --set "material.density=\"$D kg/m^3\"" \
    -o 'runs/lamb_{material.density}_{index}.h5' \
    --log "runs/lamb_${SLURM_ARRAY_TASK_ID}.mdca.log"
