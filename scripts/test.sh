#!/usr/bin/env bash
# The test command: installs what is missing (scripts/setup.sh, and Chromium), runs the whole test
# suite, then the library example (examples/map_two_meshes.rs) on the bundled spot with a short schedule.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# The report page's test drives a real browser (headless Chromium, Debian's package).
if ! command -v chromium >/dev/null 2>&1; then
  echo "[test] installing chromium (Debian) for the report page's browser test" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq chromium >/dev/null
fi
# `semmap batch --slurm`'s test runs against a real single-node Slurm (Debian slurm-wlm + munge).
bash scripts/slurm_local.sh start
cargo test --workspace --locked "$@"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
cargo run --locked -q -p semmap --example map_two_meshes -- examples/spot.obj examples/spot.obj "$out" --quick
test -s "$out/a_to_b.txt" && test -s "$out/report.json" && test -s "$out/map_h.pt"
echo "[test] library example ok"
