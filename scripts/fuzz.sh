#!/usr/bin/env bash
# Run fuzz targets with cargo-fuzz (nightly, libFuzzer, AddressSanitizer):
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]     (default 60 s each, every target)
# Seeds are the repository's own files of each kind (tests/data, examples, files written by the
# release binary); the corpus grows in fuzz/corpus/TARGET (ignored). A crash, hang (10 s) or
# allocation over 2 GB stops the target: its input is copied to fuzz/regressions/TARGET, which the
# test suite replays (tests/suite/fuzz.rs) — fix the defect, then run again. The last lines of each
# run (executions, coverage) go to fuzz/stats/TARGET.txt.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
secs="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(obj ply off matches ncs model_spec vts landmarks saved_map)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
rustup toolchain list | grep -q nightly || rustup toolchain install nightly --profile minimal
# cargo-fuzz sets RUSTFLAGS, which drops .cargo/config.toml's rpath to libtorch: say it here.
torch="$(sed -n 's/^LIBTORCH = "\(.*\)"/\1/p' .cargo/config.toml)"
export LD_LIBRARY_PATH="$torch/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
sm=target/release/semmap
[ -x "$sm" ] || cargo build --release -q -p semmap
seeds="$(mktemp -d)"
trap 'rm -rf "$seeds"' EXIT
# Seeds of each kind, small enough for -max_len.
mkdir -p "$seeds"/{obj,ply,off,matches,ncs,model_spec,vts,landmarks,saved_map}
cp tests/data/*.obj tests/data/malformed/*.obj "$seeds/obj/"
cp tests/data/malformed/*.ply "$seeds/ply/"
cp tests/data/malformed/*.off "$seeds/off/"
for f in obj ply off; do "$sm" resize tests/data/blob.obj --faces 200 --out "$seeds/$f/small.$f" >/dev/null; done
python3 - "$seeds" <<'PY'
import struct, sys, json
d = sys.argv[1]
# A match file of two matches, a binary PLY and a model spec.
m = b"SEMMAPM1" + struct.pack("<Q", 2)
for k in range(2):
    m += struct.pack("<I3fI3fHf", k, .2, .3, .5, k + 1, .6, .2, .2, k, .9)
open(f"{d}/matches/two.matches", "wb").write(m)
v = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
f = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
h = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
     f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
b = h + b"".join(struct.pack("<3f", *p) for p in v) + b"".join(struct.pack("<B3i", 3, *t) for t in f)
open(f"{d}/ply/tetra.ply", "wb").write(b)
json.dump({"input": "input_image", "patch_size": 14, "mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225],
           "prefix_tokens": 1, "matching_output": "keys9", "alignment_output": "keys11",
           "attention_output": "attn11", "saliency_heads": [0, 2], "fixed_size": 224},
          open(f"{d}/model_spec/dinov2.json", "w"))
open(f"{d}/vts/a.vts", "w").write("1\n2\n162\n")
open(f"{d}/landmarks/a.txt", "w").write("0\n5 0.2 0.3 0.5\n7 0.5 -0.5\n")
PY
# A saved map: a short pair of the blob onto itself.
"$sm" tests/data/blob.obj tests/data/blob.obj --views 2x1 --iterations 20 --refine-iterations 10 \
  --refine-k 10 --up=+y --quiet --out "$seeds/pair" >/dev/null && cp "$seeds/pair/map_h.json" "$seeds/saved_map/"
# A small NCS file: a few steps of a small model on the small blob.
"$sm" ncs fit "$seeds/obj/small.obj" --params 3000 --iterations 20 --out "$seeds/ncs/small.ncs" >/dev/null 2>&1 \
  || echo "[fuzz] no NCS seed (ncs fit failed)"
mkdir -p fuzz/stats fuzz/regressions
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  echo "[fuzz] $t for $secs s"
  set +e
  (cd fuzz && cargo +nightly fuzz run -a "$t" "corpus/$t" "$seeds/$t" -- \
     -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
     -print_final_stats=1) > "fuzz/stats/$t.log" 2>&1
  rc=$?
  set -e
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb|cov:" "fuzz/stats/$t.log" | tail -4 > "fuzz/stats/$t.txt" || true
  mkdir -p "fuzz/regressions/$t"
  found=0
  for a in fuzz/artifacts/"$t"/*; do
    [ -f "$a" ] || continue
    cp "$a" "fuzz/regressions/$t/$(basename "$a")"
    found=1
  done
  echo "[fuzz] $t: rc $rc, $(cat "fuzz/stats/$t.txt" | tr '\n' ' ')"
  [ $found = 0 ] || echo "[fuzz] $t: crash inputs copied to fuzz/regressions/$t (see fuzz/stats/$t.log)"
  rm -rf "fuzz/artifacts/$t"
done
