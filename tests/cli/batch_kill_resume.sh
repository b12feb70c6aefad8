#!/usr/bin/env bash
# kill -9 at a random moment of a 200-image batch, then rerun: every image present exactly once, the results file
# valid, nothing redone that was stored. (issue: batch localization, "Targets".)
# Usage: batch_kill_resume.sh geoloc-synth geoloc-map geoloc-localize geoloc-dataset
set -euo pipefail
synth=$1; map=$2; loc=$3; ds=$4
dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$synth" --log-level warning --out "$dir/s" --seed 21 --buildings 3 --stations 12 --drone-images 0 \
  --street-priors 12 --street-queries 20 >/dev/null
"$map" --log-level warning build --scans "$dir"/s/scans/*.las --out "$dir/scan.gpkg" >/dev/null
"$ds" synthetic --scene "$dir/s" --out "$dir/in" >/dev/null
"$map" --log-level warning add-images --map "$dir/scan.gpkg" --out "$dir/map.gpkg" --input-frame scans \
  --images "$dir/s/street" --image-list "$dir/in/street-prior_images.txt" --poses "$dir/in/street-prior_poses.txt" \
  --camera "$dir/in/street_cameras.txt" --cloud "$dir"/s/scans/*.las --stations "$dir/in/stations.csv" >/dev/null
# 200 images: the 20 queries under 10 names each.
mkdir -p "$dir/archive"
for k in 0 1 2 3 4 5 6 7 8 9; do
  while read -r n; do ln "$dir/s/street/$n" "$dir/archive/${n%.jpg}_$k.jpg"; done < "$dir/in/street-query_images.txt"
done
[ "$(ls "$dir/archive" | wc -l)" = 200 ] || fail "archive of 200 images"
count() { sqlite3 "$dir/r.sqlite" "SELECT count(*) FROM geoloc_results" 2>/dev/null || echo 0; }
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" \
  --out "$dir/r.sqlite" --workers 2 > "$dir/run1.txt" 2>&1 &
pid=$!
# Wait until some results are stored, then kill -9 at a random moment of the following seconds.
for _ in $(seq 1 600); do [ "$(count)" -ge 5 ] && break; sleep 0.1; done
sleep "$(awk -v r="$RANDOM" 'BEGIN { printf "%.2f", 3 * r / 32767 }')"
kill -9 "$pid" 2>/dev/null || fail "the batch ended before it could be killed"
wait "$pid" 2>/dev/null || true
[ "$(sqlite3 "$dir/r.sqlite" 'PRAGMA integrity_check')" = ok ] || fail "results file damaged by kill -9"
before=$(count)
echo "killed after $before of 200 results"
[ "$before" -gt 0 ] && [ "$before" -lt 200 ] || fail "kill did not interrupt the batch ($before results)"
"$loc" --log-level warning batch --map "$dir/map.gpkg" --camera "$dir/in/street_cameras.txt" --images "$dir/archive" \
  --out "$dir/r.sqlite" --workers 2 > "$dir/run2.txt" 2>&1 || true
cat "$dir/run2.txt"
grep -q "200 images, $before done before, $((200 - before)) localized now" "$dir/run2.txt" || fail "the rerun did not resume at $before"
[ "$(sqlite3 "$dir/r.sqlite" 'PRAGMA integrity_check')" = ok ] || fail "results file damaged"
[ "$(sqlite3 "$dir/r.sqlite" 'SELECT count(*), count(DISTINCT key) FROM geoloc_results')" = "200|200" ] || fail "not 200 results exactly once"
[ "$(sqlite3 "$dir/r.sqlite" "SELECT count(*) FROM geoloc_results WHERE json_extract(json, '$.status') = status")" = 200 ] || fail "status column and JSON disagree"
# Identical images under other names give identical outcomes (the work is deterministic).
[ "$(sqlite3 "$dir/r.sqlite" "SELECT count(DISTINCT substr(key, 1, 9) || status) FROM geoloc_results")" = 20 ] || fail "copies of one image disagree"
"$loc" export --results "$dir/r.sqlite" --format CSV --out "$dir/r.csv" >/dev/null
[ "$(( $(wc -l < "$dir/r.csv") - 1 ))" = 200 ] || fail "CSV export rows"
echo "ok"
