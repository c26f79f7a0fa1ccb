#!/usr/bin/env bash
# One shard of a gamap evaluation per array task. Submit it with scripts/slurm/submit.sh, which
# sets the array, the run folder and the merge job that waits for it; the options below are
# defaults that submit.sh's --partition, --time and --cpus override.
#SBATCH --job-name=gamap-eval
#SBATCH --cpus-per-task=2
#SBATCH --requeue
#SBATCH --open-mode=append
#
# Task k of N runs `gamap eval --shard k/N` into GAMAP_RUN/shard-k-of-N with the eval options
# in GAMAP_RUN/eval-args (one per line). Killed (scancel, time limit, pre-emption, a failed
# node), a task loses at most the episodes in flight: requeued or resubmitted, it resumes its
# shard where it stopped.
set -euo pipefail
: "${GAMAP_RUN:?GAMAP_RUN must name the run folder (scripts/slurm/submit.sh sets it)}"
gamap=${GAMAP:-gamap}
k=${SLURM_ARRAY_TASK_ID:?submit this script as an array job (scripts/slurm/submit.sh does)}
n=${GAMAP_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?}}
mapfile -t args < "$GAMAP_RUN/eval-args"
# ONNX Runtime and the workers share the task's CPUs.
jobs=${SLURM_CPUS_PER_TASK:-1}
exec "$gamap" eval --shard "$k/$n" --jobs "$jobs" --quiet --out "$GAMAP_RUN/shard-$k-of-$n" "${args[@]}"
