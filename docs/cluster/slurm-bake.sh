#!/usr/bin/env bash
# Bakes an experiment's stimuli as a Slurm job array of N shards, then writes the manifest once
# every shard has succeeded. Submit from a login node:  bash slurm-bake.sh
# OUT and CACHE must be on a file system every node mounts.
set -euo pipefail

N=${N:-16}                                   # number of shards (array tasks)
EXPERIMENT=${EXPERIMENT:-$HOME/lacelab/experiments/lace-curtain}
OUT=${OUT:-$HOME/lacelab/baked}
CACHE=${CACHE:-$HOME/lacelab/bake-cache}
LACELAB=${LACELAB:-lacelab}                  # the lacelab binary on the nodes
BAKE_ARGS=${BAKE_ARGS:-}                     # e.g. "--path accurate --size 1280x960"

mkdir -p "$OUT" "$CACHE" logs

array=$(sbatch --parsable --job-name=lacelab-bake --array="1-$N" \
    --cpus-per-task=4 --mem=8G --time=04:00:00 --output=logs/bake-%A_%a.out \
    --wrap="$LACELAB bake '$EXPERIMENT' -o '$OUT' --cache '$CACHE' $BAKE_ARGS \
            --shard \${SLURM_ARRAY_TASK_ID}/$N")

sbatch --job-name=lacelab-bake-manifest --dependency="afterok:$array" \
    --cpus-per-task=1 --mem=2G --time=00:30:00 --output=logs/bake-manifest-%j.out \
    --wrap="$LACELAB bake '$EXPERIMENT' -o '$OUT' --cache '$CACHE' $BAKE_ARGS"

echo "submitted array job $array ($N shards) and its manifest job; results in $OUT"
