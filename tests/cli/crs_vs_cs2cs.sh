#!/usr/bin/env bash
# Compares `geoloc-map crs convert` with PROJ's cs2cs on the test points of the CRSs the real data uses
# (EPSG:28992 RD New, EPSG:2180 Poland CS92, EPSG:2056 Swiss LV95, UTM, WGS84). Pass: every coordinate agrees to
# 1 mm (metres) or 1e-8 deg (about 1 mm). Usage: crs_vs_cs2cs.sh path/to/geoloc-map
set -euo pipefail
map=$1
command -v cs2cs >/dev/null || { echo "cs2cs (proj-bin) not installed"; exit 1; }
fail=0; n=0
# from to x y z   (x y in geoloc's order; for geographic CRSs lat lon, which is also cs2cs's EPSG:4326 order)
while read -r from to x y z; do
  [ -z "$from" ] && continue
  ours=$("$map" --log-level error crs convert --from "$from" --to "$to" --point "$x,$y,$z")
  theirs=$(echo "$x $y $z" | cs2cs "$from" "$to" -f %.10f)
  read -r a1 a2 a3 <<<"$ours"
  read -r b1 b2 b3 <<<"$theirs"
  # cs2cs writes the authority axis order; EPSG:2180 is northing, easting. geoloc always writes easting first.
  [ "$to" = EPSG:2180 ] && { t=$b1; b1=$b2; b2=$t; }
  tol=0.001
  case "$to" in EPSG:4326|EPSG:4979|EPSG:4258) tol=0.00000001;; esac
  ok=$(awk -v a1="$a1" -v a2="$a2" -v b1="$b1" -v b2="$b2" -v t="$tol" \
    'BEGIN{d1=a1-b1; if(d1<0)d1=-d1; d2=a2-b2; if(d2<0)d2=-d2; print (d1<=t && d2<=t) ? "ok" : "FAIL"}')
  n=$((n+1))
  printf '%-4s %-10s -> %-10s  geoloc: %s %s  cs2cs: %s %s\n' "$ok" "$from" "$to" "$a1" "$a2" "$b1" "$b2"
  [ "$ok" = ok ] || fail=$((fail+1))
done <<'POINTS'
EPSG:4326 EPSG:28992 52.0116 4.3571 0
EPSG:4326 EPSG:28992 53.2194 6.5665 0
EPSG:28992 EPSG:4326 84808 447413 0
EPSG:28992 EPSG:4326 155000 463000 0
EPSG:28992 EPSG:32631 84808 447413 0
EPSG:28992 EPSG:32631 85072 447641 0
EPSG:4326 EPSG:2180 52.2297 21.0122 0
EPSG:4326 EPSG:2180 50.0647 19.9450 0
EPSG:2180 EPSG:4326 500000 500000 0
EPSG:4326 EPSG:2056 47.3769 8.5417 0
EPSG:4326 EPSG:2056 46.9481 7.4474 0
EPSG:2056 EPSG:4326 2683303.8884 1247925.6181 0
EPSG:2056 EPSG:32632 2683303.8884 1247925.6181 0
EPSG:4326 EPSG:32631 52.0116 4.3571 0
EPSG:4326 EPSG:32733 -12.05 14.2 0
EPSG:32632 EPSG:4326 500000 5000000 0
EPSG:4979 EPSG:4978 33.3 44.4 6000
POINTS
echo "$((n-fail))/$n points agree with cs2cs"
[ "$fail" -eq 0 ]
