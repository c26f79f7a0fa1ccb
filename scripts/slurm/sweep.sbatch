#!/usr/bin/env bash
# One point of a gamap sweep per array task: task K runs `gamap sweep --point K` into
# GAMAP_RUN/sweep with the sweep options in GAMAP_RUN/sweep-args (one per line); the job that
# scripts/slurm/submit-sweep.sh chains after the array runs the sweep once more without
# --point, which finds every point done and writes sweep.json and sweep.csv. A point killed part
# way resumes where it stopped when its task is requeued or resubmitted.
#SBATCH --job-name=gamap-sweep
#SBATCH --cpus-per-task=2
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
: "${GAMAP_RUN:?GAMAP_RUN must name the run folder (scripts/slurm/submit-sweep.sh sets it)}"
gamap=${GAMAP:-gamap}
mapfile -t args < "$GAMAP_RUN/sweep-args"
point=()
if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then point=(--point "$SLURM_ARRAY_TASK_ID"); fi
exec "$gamap" sweep "${point[@]}" --jobs "${SLURM_CPUS_PER_TASK:-1}" --quiet \
  --out "$GAMAP_RUN/sweep" "${args[@]}"
