#!/usr/bin/env bash
# One shard of a bench sweep per array task (see docs/sweep.md):
#
#   sbatch --array=0-3 -o OUT/shard-%a.log scripts/slurm/sweep-array.sbatch OUT [bench sweep flags…]
#
# Task k writes OUT/shard-k.rows row by row (--shard auto reads SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT); --resume makes a requeued or
# restarted task continue its file instead of starting over. BENCH names the bench
# binary (default: bench on PATH).
#SBATCH --job-name=bench-sweep
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --requeue
set -euo pipefail
out=${1:?usage: sweep-array.sbatch OUTDIR [bench sweep flags…]}
shift
: "${SLURM_ARRAY_TASK_ID:?not a Slurm array task (submit with sbatch --array=…)}"
"${BENCH:-bench}" sweep "$@" --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet \
    --shard auto --rows "$out/shard-$SLURM_ARRAY_TASK_ID.rows" --resume \
    --markdown "$out/shard-$SLURM_ARRAY_TASK_ID.md" > /dev/null
