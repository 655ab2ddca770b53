#!/bin/bash
# One shard of a ballast-synth dataset per array task; all tasks write into one shared folder.
#
#   sbatch --array=0-3 deploy/slurm/generate.sbatch CONFIG.toml /shared/dataset
#   sbatch --dependency=afterok:<array job id> deploy/slurm/finalize.sbatch CONFIG.toml /shared/dataset
#
# Array index K of a plan of N shards generates exactly the scenes i with i mod N = K. N is the
# optional third argument, else the array's task count, so the indices must run 0..N-1. Each
# scene is written into a private partial folder and renamed into place when complete, so a
# failed or cancelled task is submitted again on its own, naming N (a one-task array would
# otherwise count as a plan of one shard, and is refused; a plan of one shard names 1):
#
#   sbatch --array=2 deploy/slurm/generate.sbatch CONFIG.toml /shared/dataset 4
#
# Completed scenes are skipped; the resubmitted task redoes only the scene it was cut off in.
#SBATCH --job-name=ballast-generate
#SBATCH --cpus-per-task=2
#SBATCH --output=ballast-generate-%A_%a.out
set -euo pipefail
usage="usage: sbatch --array=0-N generate.sbatch CONFIG.toml OUT_DIR [SHARDS]"
CONFIG=${1:?$usage}
OUT=${2:?$usage}
INDEX=${SLURM_ARRAY_TASK_ID:?not an array task; $usage}
SHARDS=${3:-${SLURM_ARRAY_TASK_COUNT:?$usage}}
if ! [[ $SHARDS =~ ^[0-9]+$ ]] || [ "$INDEX" -ge "$SHARDS" ]; then
  echo "generate.sbatch: array index $INDEX is not below the shard count '$SHARDS';" \
    "use indices 0..N-1, and name N when resubmitting single indices:" \
    "sbatch --array=$INDEX generate.sbatch $CONFIG $OUT N" >&2
  exit 2
fi
if [ -z "${3:-}" ] && [ "$SHARDS" = 1 ]; then
  echo "generate.sbatch: a one-task array without the shard count would take every scene" \
    "(other tasks' too); name N, 1 for a plan of one shard:" \
    "sbatch --array=$INDEX generate.sbatch $CONFIG $OUT N" >&2
  exit 2
fi
BIN=${BALLAST_SYNTH:-ballast-synth}
exec "$BIN" generate --config "$CONFIG" --out "$OUT" --shard "$INDEX/$SHARDS" \
  --threads "${SLURM_CPUS_PER_TASK:-2}"
