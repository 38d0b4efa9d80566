#!/bin/bash
# A Slurm job array that runs one sweep in shards, one array task per shard, with no coordinator:
#
#   sbatch --array=1-16 scripts/cluster/slurm-sweep.sh                   # 16 shards
#   sbatch --dependency=afterok:<jobid> --wrap \
#     'armctl sweep merge out/sweeps/cluster/shard-* --out out/sweeps/cluster/merged'
#
# Every task runs the runs with id % N == K - 1; `--resume` makes a requeued or preempted task continue where it
# stopped instead of starting over. Set SWEEP and OUT in the environment to change the sweep and the folder.
#SBATCH --job-name=armctl-sweep
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --requeue
#SBATCH --output=armctl-sweep-%A_%a.log
set -euo pipefail
ARMCTL=${ARMCTL:-armctl}
SWEEP=${SWEEP:-scenarios/sweeps/thesis-montecarlo.toml}
OUT=${OUT:-out/sweeps/cluster}
K=${SLURM_ARRAY_TASK_ID:?run this as a job array: sbatch --array=1-N}
N=${SLURM_ARRAY_TASK_COUNT:?run this as a job array: sbatch --array=1-N}
"$ARMCTL" sweep "$SWEEP" --shard "$K/$N" --out "$OUT/shard-$K" --threads "${SLURM_CPUS_PER_TASK:-1}" --resume
