#!/usr/bin/env bash
# Merges the shards of a gamap evaluation into GAMAP_RUN/merged (episodes.jsonl, summary.md,
# summary.json). submit.sh runs it after every task of the array succeeded
# (--dependency=afterok); run by hand, `gamap eval merge` refuses until every shard is there and
# finished, and refuses shards of different configs, builds or episode lists.
#SBATCH --job-name=gamap-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${GAMAP_RUN:?GAMAP_RUN must name the run folder (scripts/slurm/submit.sh sets it)}"
: "${GAMAP_SHARDS:?GAMAP_SHARDS must give the number of shards}"
gamap=${GAMAP:-gamap}
dirs=()
for k in $(seq 1 "$GAMAP_SHARDS"); do
  dirs+=("$GAMAP_RUN/shard-$k-of-$GAMAP_SHARDS")
done
exec "$gamap" eval merge --out "$GAMAP_RUN/merged" "${dirs[@]}"
