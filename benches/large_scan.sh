#!/usr/bin/env bash
# Time and peak memory of `semmap register` on a generated 1.3M-face scan, against the same shape
# scanned at about the size the stages run at (20K faces, what a large scan is decimated to).
#
#   bash benches/large_scan.sh [OUT]        (after `cargo build --release`; SEMMAP=path overrides)
#
# Both scans: the generated blob (icosphere subdivisions 8: 1,310,720 faces; 5: 20,480 faces)
# damaged as `semmap damage` does (5 holes of 2–5 % of the diagonal, noise, a floater, a fin, a
# duplicated face), registered onto the blob at subdivision 4 with every stage recomputed. Wall
# seconds and peak resident memory from GNU time; stage seconds from each report.json.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${SEMMAP:-target/release/semmap}
OUT=${1:-out/bench_large_scan}
mkdir -p "$OUT"
"$BIN" shape blob --subdivisions 4 --out "$OUT/template.obj" >/dev/null
for s in 5 8; do
  "$BIN" shape blob --subdivisions "$s" --out "$OUT/blob$s.obj" >/dev/null
  "$BIN" damage "$OUT/blob$s.obj" --out "$OUT/scan$s.obj" --holes 5 --seed 1 >/dev/null
done
echo "| scan faces | wall s | peak RSS MB | stage seconds (report.json) |"
echo "|---|---|---|---|"
for s in 5 8; do
  faces=$(grep -c '^f ' "$OUT/scan$s.obj")
  /usr/bin/time -f "%e %M" -o "$OUT/time$s.txt" \
    "$BIN" register "$OUT/scan$s.obj" "$OUT/template.obj" --out "$OUT/r$s" --no-cache --quiet \
    >"$OUT/log$s.txt" 2>&1
  read -r wall kb <"$OUT/time$s.txt"
  stages=$(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(', '.join(f'{k} {v:.1f}' for k,v in r['seconds'].items()))" "$OUT/r$s/report.json")
  echo "| $faces | $wall | $((kb / 1024)) | $stages |"
done
