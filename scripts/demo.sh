#!/usr/bin/env bash
# The main job on the bundled example: install what is missing, build, check the engines, validate the
# example meshes (spot, CC0, and a shape semmap generates), and write the outputs under out/demo.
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
echo "outputs in $out"
