#!/bin/bash
# One long Lamb run over several jobs: it checkpoints every 30 min, SLURM warns it two minutes
# before the time limit (SIGUSR1 to this shell, forwarded to mdca), mdca writes a checkpoint
# and exits 75, and the job requeues itself; the next start resumes from the checkpoint, bit
# for bit, until the run completes.
#
#   sbatch examples/slurm/requeue_lamb.sh
#
#SBATCH --job-name=lamb-long
#SBATCH --cpus-per-task=8
#SBATCH --mem=24G
#SBATCH --time=04:00:00
#SBATCH --signal=B:USR1@120
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=runs/%x.log
set -uo pipefail
mkdir -p runs
SCENARIO=${SCENARIO:-scenarios/lamb.toml}
OUT=${OUT:-runs/lamb.h5}
CKPT=${OUT%.h5}.checkpoint.h5
if [ -f "$CKPT" ]; then
  where=(--resume "$CKPT")
else
  # No checkpoint yet: start over (a file of an attempt killed before its first checkpoint
  # is replaced).
  where=(-o "$OUT" --checkpoint "$CKPT" --force)
fi
# -j: the cores SLURM gave this task (rayon would otherwise take every core of the node).
mdca run "$SCENARIO" -j "${SLURM_CPUS_PER_TASK:-1}" --checkpoint-wall "30 min" \
    "${where[@]}" --log "${OUT%.h5}.mdca.log" &
pid=$!
# The batch shell gets the signals; mdca stops after its current step and checkpoints.
trap 'kill -USR1 "$pid" 2>/dev/null' USR1 TERM
wait "$pid"; rc=$?
# A trapped signal interrupts `wait`: wait again for mdca's own exit code.
while kill -0 "$pid" 2>/dev/null; do wait "$pid"; rc=$?; done
if [ "$rc" -eq 75 ]; then
  echo "stopped with a checkpoint: requeueing job $SLURM_JOB_ID"
  scontrol requeue "$SLURM_JOB_ID"
fi
exit "$rc"
