#!/usr/bin/env bash
# Submits a bench sweep as an N-task Slurm array plus the merge step that waits for it,
# and (with --wait) blocks until the merge is done:
#
#   scripts/slurm/submit.sh [--wait] N OUTDIR [bench sweep flags…]
#
# OUTDIR must be on storage every node sees (on one node: any directory). Prints the
# array's and the merge's job ids. BENCH names the bench binary (exported to the jobs).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
wait=()
if [ "${1:-}" = --wait ]; then wait=(--wait); shift; fi
n=${1:?usage: submit.sh [--wait] N OUTDIR [bench sweep flags…]}
out=${2:?usage: submit.sh [--wait] N OUTDIR [bench sweep flags…]}
shift 2
[[ $n =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: N = '$n' must be a whole number >= 1" >&2; exit 2; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
export BENCH="${BENCH:-bench}"
array=$(sbatch --parsable --export=ALL --array=0-$((n - 1)) -o "$out/shard-%a.log" \
    "$here/sweep-array.sbatch" "$out" "$@")
array=${array%%;*}
echo "array job $array: $n shards" >&2
merge=$(sbatch --parsable "${wait[@]}" --export=ALL --dependency=afterok:"$array" \
    -o "$out/merge.log" "$here/merge.sbatch" "$out")
echo "merge job ${merge%%;*}: $out/sweep.csv" >&2
