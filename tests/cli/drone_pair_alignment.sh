#!/usr/bin/env bash
# Real data: the overhead localizer's rotation (Hough) and translation (FDCM) modules between two overlapping DJI
# nadir photos of ../shared/data/chia-nadir-drone, with the gimbal and GPS priors, against the gimbal yaw difference
# (within 3 deg), the relative rotation of a SIFT essential matrix (within 1.5 deg) and the GPS-predicted shift (within
# 300 px of 4000: GPS fixes are metres apart at 100 m).
# Usage: drone_pair_alignment.sh geoloc-localize DATA_DIR
set -euo pipefail
loc=$1; data=$2/chia-nadir-drone/images
[ -d "$data" ] || { echo "no $data"; exit 1; }
out=$("$loc" --log-level error align-pair --use-priors --image "$data/DJI_0046.JPG" "$data/DJI_0048.JPG" 2>/dev/null)
echo "$out"
echo "$out" | awk '$1 ~ /DJI_0046/ { rot = $3; dyaw = $9; dgps = $11;
  d = rot - dyaw; if (d < 0) d = -d; if (d > 180) d = 360 - d;
  if (d > 3) { print "rotation " rot " vs gimbal " dyaw; exit 1 }
  if (dgps > 300) { print "shift " dgps " px from the GPS prediction"; exit 1 }
  einl = $13; de = $14; if (de < 0) de = -de;
  if (einl !~ /^[0-9]+$/ || einl < 50) { print "essential-matrix reference: " einl " inliers (expected >= 50 on this pair)"; exit 1 }
  if (de > 1.5) { print "rotation " rot " vs the essential matrix " $12 " deg"; exit 1 }
  found = 1 } END { if (!found) { print "no result line"; exit 1 } }'
