#!/usr/bin/env bash
# Submits a gamap sweep to Slurm: one array task per point, then the index job after them.
#
#   scripts/slurm/submit-sweep.sh --run /shared/runs/sweep-val [--partition P] [--time 8:00:00]
#       [--cpus 4] [--gamap /path/to/gamap] -- --split val --axes na=0..3,ng=0..3 ...
#
# Prints the array job's id and the index job's id. Rerunning with the same --run resumes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
run="" gamap=${GAMAP:-gamap} extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --run) run=$2; shift 2 ;;
    --partition) extra+=("--partition=$2"); shift 2 ;;
    --time) extra+=("--time=$2"); shift 2 ;;
    --cpus) extra+=("--cpus-per-task=$2"); shift 2 ;;
    --gamap) gamap=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "submit-sweep.sh: unknown option '$1'; see the usage at the top of $0" >&2; exit 2 ;;
  esac
done
[ -n "$run" ] || { echo "submit-sweep.sh: give --run DIR (on a file system every node sees)" >&2; exit 2; }
mkdir -p "$run"
run=$(cd "$run" && pwd)
gamap=$(command -v "$gamap" || echo "$gamap")
printf '%s\n' "$@" > "$run/sweep-args"
points=$("$gamap" sweep --count-points --out "$run/sweep" "$@")
export GAMAP_RUN="$run" GAMAP="$gamap"
job=$(sbatch --parsable --array="1-$points" --output="$run/slurm-%A_%a.out" "${extra[@]}" \
  --export=ALL "$here/sweep.sbatch")
echo "array $job ($points points)"
index=$(sbatch --parsable --dependency="afterok:${job%%;*}" --output="$run/slurm-index-%j.out" \
  "${extra[@]}" --export=ALL "$here/sweep.sbatch")
echo "index $index"
