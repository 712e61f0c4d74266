#!/usr/bin/env bash
# The main job on the bundled example: install what is missing, build, check the engines, validate the
# example meshes (spot, CC0, and a shape semmap generates), render spot's alignment views, compute fuzzy
# matches, and write everything under out/demo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
cargo build --release --locked -p semmap
bin="$root/target/release/semmap"
out="$root/out/demo"
mkdir -p "$out"
"$bin" doctor
"$bin" shape blob --subdivisions 4 --out "$out/blob.obj"
"$bin" check examples/spot.obj "$out/blob.obj"
"$bin" check --json examples/spot.obj "$out/blob.obj" > "$out/check.json"
# The 12 alignment views of spot at 448² (coloured lights, G-buffer face ids too).
"$bin" render examples/spot.obj --views alignment --size 448 --gbuffer --out "$out/renders"
# Fuzzy matches of spot against itself (a small view set: seconds, not minutes; the alignment finds 0°).
"$bin" matches examples/spot.obj examples/spot.obj --views 4x2 --size 224 --out "$out/matches"
# Cones from those matches, both copies cut and laid out seamlessly over the square (layouts.png, *_cut.obj with UVs).
"$bin" cut examples/spot.obj examples/spot.obj --matches "$out/matches/matches.bin" --out "$out/cut"
# The whole map in one command (a small view set and a short schedule: about a minute):
# a_to_b.txt, b_to_a.txt, report.json, a.ply / b.ply with A's colours carried to B, layouts.png.
"$bin" examples/spot.obj examples/spot.obj --views 4x2 --iterations 300 --out "$out/map"
echo "outputs in $out"
