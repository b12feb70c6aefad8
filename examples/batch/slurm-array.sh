#!/usr/bin/env bash
# Slurm job array: one task per shard, each writing RESULTS_DIR/shard_K.sqlite. Submit with
#   sbatch --array=1-16 examples/batch/slurm-array.sh MAP.gpkg IMAGES_DIR CAMERAS.txt RESULTS_DIR 16
# and, when the array is done (e.g. sbatch --dependency=afterany:<jobid>):
#   geoloc-localize merge --results RESULTS_DIR/shard_*.sqlite --out RESULTS_DIR/results.sqlite
# Every task runs one deterministic shard; a resubmission resumes (done images are skipped).
#SBATCH --job-name=geoloc-batch
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
set -euo pipefail
map=$1; images=$2; camera=$3; results=$4; n=$5
mkdir -p "$results"
k=${SLURM_ARRAY_TASK_ID:?run as a job array}
set +e
geoloc-localize --log-level warning batch --map "$map" --images "$images" --camera "$camera" --out "$results/shard_$k.sqlite" \
  --workers "${SLURM_CPUS_PER_TASK:-1}" --shard "$k/$n"
code=$?
set -e
[ "$code" = 0 ] || [ "$code" = 2 ]  # 2: some images not localized (their statuses are in the file)
