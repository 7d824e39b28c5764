#!/usr/bin/env python3
"""Tree vs binary swap through the real spsw-server and spawned spsw-node
processes (issue 15; docs/BENCH.md "tree vs swap").

    python3 bench/swap-server.py [--bin build/bin] [--frames 8] [--nodes 2,4,8,16]
                                 [--volume blobs] [--cases raycast:256,raycast:512,shearwarp:1]

Per case (method:size, the screen side for ray casting, the supersampling
S for shear-warp) and node count, runs the server once per schedule for
--frames frames (the camera turning) and prints the medians of the
server's per-frame figures: nodes (camera sent -> final image at the
server), merge max (the slowest node's merging, waiting included), and the
image (base plane or screen) size.  One markdown table on stdout."""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile

LINE = re.compile(r"frame \d+/\d+ azimuth [-0-9.]+: ([0-9.]+) ms \(nodes ([0-9.]+), render max ([0-9.]+), "
                  r"merge max ([0-9.]+), warp ([0-9.]+), (tree|swap)\) base (\d+)x(\d+)")


def run(binary, volume, method, size, nodes, comp, frames, out):
    args = [os.path.join(binary, "spsw-server"), "--synthetic", volume, "--nodes", str(nodes), "--spawn",
            "--compositing", comp, "--frames", str(frames), "--rotate", "7", "--warp", "cpu",
            "--out", os.path.join(out, "f%02d.png"), "--timeout", "60", "--method", method]
    if method == "raycast":
        args += ["--size", "%dx%d" % (size, size)]
    else:
        args += ["--supersample", str(size), "--size", "512x512"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        sys.exit("spsw-server failed:\n" + r.stderr)
    rows = [m.groups() for m in LINE.finditer(r.stderr)]
    if len(rows) != frames or any(g[5] != comp for g in rows):
        sys.exit("unexpected output:\n" + r.stderr)
    rows = rows[1:] if len(rows) > 2 else rows  # the first frame warms the caches
    med = lambda k: statistics.median(float(g[k]) for g in rows)  # noqa: E731
    return med(1), med(3), med(2), int(rows[0][6]), int(rows[0][7])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="build/bin")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--nodes", default="2,4,8,16")
    ap.add_argument("--volume", default="blobs")
    ap.add_argument("--cases", default="raycast:256,raycast:512,raycast:768,shearwarp:1,shearwarp:2")
    a = ap.parse_args()
    print("| method | image | nodes | tree: nodes ms | swap: nodes ms | tree: merge max | swap: merge max "
          "| render max | swap/tree |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as out:
        for case in a.cases.split(","):
            method, size = case.split(":")
            for n in [int(x) for x in a.nodes.split(",")]:
                t = run(a.bin, a.volume, method, int(size), n, "tree", a.frames, out)
                s = run(a.bin, a.volume, method, int(size), n, "swap", a.frames, out)
                img = "%dx%d" % (t[3], t[4]) if method == "shearwarp" else "%dx%d" % (int(size), int(size))
                if method == "shearwarp":
                    img += " (S=%s)" % size
                print("| %s | %s | %d | %.1f | %.1f | %.1f | %.1f | %.1f | %.2f |" %
                      (method, img, n, t[0], s[0], t[1], s[1], t[2], s[0] / t[0]))
                sys.stdout.flush()


if __name__ == "__main__":
    main()
