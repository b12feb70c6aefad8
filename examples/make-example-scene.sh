#!/usr/bin/env bash
# The embedded example: a small synthetic campus made by geoloc's own generator (no downloaded data).
# Usage: make-example-scene.sh path/to/geoloc-synth OUT_DIR. Deterministic: the same files on every run.
set -euo pipefail
synth=$1; out=$2
"$synth" --out "$out" --seed 2026 --buildings 4 --stations 20 --drone-images 3 --drone-width 1600 \
  --drone-height 1200 --street-priors 12 --street-queries 4 --control-points 8
