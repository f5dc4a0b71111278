#!/usr/bin/env bash
# The merge step after a sweep's array (see docs/sweep.md):
#
#   sbatch --dependency=afterok:ARRAY_JOB -o OUT/merge.log scripts/slurm/merge.sbatch OUT
#
# Joins OUT/shard-*.rows into OUT/sweep.csv and OUT/sweep.md (the unsharded table);
# fails if any item of the grid is missing or duplicated. BENCH names the bench binary.
#SBATCH --job-name=bench-sweep-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
set -euo pipefail
out=${1:?usage: merge.sbatch OUTDIR}
shopt -s nullglob
files=("$out"/shard-*.rows)
[ ${#files[@]} -gt 0 ] || { echo "no $out/shard-*.rows" >&2; exit 1; }
"${BENCH:-bench}" sweep merge "${files[@]}" --csv "$out/sweep.csv" --markdown "$out/sweep.md" > /dev/null
