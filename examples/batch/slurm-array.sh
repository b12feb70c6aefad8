#!/usr/bin/env bash
# Slurm job array: one task per shard. Submit with
#   sbatch --array=1-16 examples/batch/slurm-array.sh MAP.gpkg IMAGES_DIR CAMERAS.txt RESULTS_DIR 16
# Every task runs one deterministic shard; a resubmission resumes (done images are skipped).
#SBATCH --job-name=geoloc-batch
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
set -euo pipefail
map=$1; images=$2; camera=$3; results=$4; n=$5
geoloc-localize --log-level warning batch --map "$map" --images "$images" --camera "$camera" --out "$results" \
  --workers "${SLURM_CPUS_PER_TASK:-1}" --shard "${SLURM_ARRAY_TASK_ID:?run as a job array}/$n"
