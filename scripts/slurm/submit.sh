#!/usr/bin/env bash
# Submits a gamap evaluation to Slurm: an array of N shard tasks and a merge job after them.
#
#   scripts/slurm/submit.sh --shards 8 --run /shared/runs/val-gamap [--partition P] [--time 4:00:00]
#       [--cpus 4] [--gamap /path/to/gamap] [--only K] -- <gamap eval options>
#
# e.g. `-- --split val --method gamap` or, for HM3D on a shared file system,
# `-- --episodes /shared/objectnav_hm3d_v1/val/val.json.gz --scenes-dir /shared/scene_datasets
# --model /shared/models/clip`. --only K resubmits shard K alone (after a cancelled task) and no
# merge. Prints the array job's id and the merge job's id. Rerunning with the same --run resumes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
shards="" run="" gamap=${GAMAP:-gamap} only="" extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --shards) shards=$2; shift 2 ;;
    --run) run=$2; shift 2 ;;
    --partition) extra+=("--partition=$2"); shift 2 ;;
    --time) extra+=("--time=$2"); shift 2 ;;
    --cpus) extra+=("--cpus-per-task=$2"); shift 2 ;;
    --gamap) gamap=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "submit.sh: unknown option '$1'; see the usage at the top of $0" >&2; exit 2 ;;
  esac
done
if [ -z "$shards" ] || [ -z "$run" ]; then
  echo "submit.sh: give --shards N and --run DIR (the run's folder, on a file system every node sees)" >&2
  exit 2
fi
mkdir -p "$run"
run=$(cd "$run" && pwd)
gamap=$(command -v "$gamap" || echo "$gamap")
printf '%s\n' "$@" > "$run/eval-args"
export GAMAP_RUN="$run" GAMAP_SHARDS="$shards" GAMAP="$gamap"
array=${only:-1-$shards}
job=$(sbatch --parsable --array="$array" --output="$run/slurm-%A_%a.out" "${extra[@]}" \
  --export=ALL "$here/eval.sbatch")
echo "array $job"
if [ -z "$only" ]; then
  merge=$(sbatch --parsable --dependency="afterok:${job%%;*}" --output="$run/slurm-merge-%j.out" \
    "${extra[@]}" --export=ALL "$here/merge.sbatch")
  echo "merge $merge"
fi
