#!/usr/bin/env python3
"""The report page's size and speed in a real browser (issue #25).

For each map folder given (the output of `semmap A B --out DIR`), opens DIR/report.html in headless
Chromium (SwiftShader's software WebGL, as the tests use) --repeat times with `#pick=a:0` (the camera
turned to A's vertex 0, then a click there) and prints the file size, the faces of both shapes, and the
medians of the page's own clocks: load (parse, decode, build the buffers, first draw of both
canvases) and the pick (the ray cast through the clicked pixel and the redraw).

    .venv/bin/python benches/report_page.py DIR... [--repeat 3] [--chromium chromium]
"""
import argparse
import json
import re
import statistics
import subprocess
import tempfile
from pathlib import Path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chromium", default="chromium")
    args = ap.parse_args()
    print("| map | faces A / B | report.html | load (median) | pick (median) |")
    print("|---|---|---|---|---|")
    for d in map(Path, args.dirs):
        page = d / "report.html"
        rep = json.loads((d / "report.json").read_text())
        fa, fb = rep["inputs"]["a"]["faces"], rep["inputs"]["b"]["faces"]
        loads, picks = [], []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as prof:
                out = subprocess.run(
                    [args.chromium, "--headless", "--no-sandbox", "--disable-dev-shm-usage",
                     "--window-size=1400,900", "--virtual-time-budget=60000",
                     f"--user-data-dir={prof}", "--dump-dom", f"file://{page.resolve()}#pick=a:0"],
                    capture_output=True, text=True, timeout=300).stdout
            m = re.search(r'data-load-ms="(\d+)"', out)
            p = re.search(r'<pre id="pick">(.*?)</pre>', out)
            if not m or not p:
                raise SystemExit(f"{page}: the page did not load")
            loads.append(int(m.group(1)))
            picks.append(json.loads(p.group(1).replace("&quot;", '"'))["ms"])
        size = page.stat().st_size / 1e6
        print(f"| {d.name} | {fa} / {fb} | {size:.2f} MB | {statistics.median(loads):.0f} ms "
              f"| {statistics.median(picks):.0f} ms |")


if __name__ == "__main__":
    main()
