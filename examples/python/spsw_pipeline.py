#!/usr/bin/env python3
"""spsw from Python: render a volume in one call, then walk the paper's
pipeline step by step (partition, BSP order, per-box base planes, "over"
compositing, warp), and optionally render it again on a server with spawned
render nodes.

    python3 examples/python/spsw_pipeline.py [--volume brainsmall.den] [--parts 4]
            [--size 256] [--nodes 3] [--out DIR]

Runs from the source tree after `make` (or after `pip install -e bindings/python`).
"""

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, os.pardir, os.pardir, "bindings", "python"))
import spsw  # noqa: E402

BRAIN = "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--volume", default=BRAIN if os.path.exists(BRAIN) else None)
    ap.add_argument("--parts", type=int, default=4)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--nodes", type=int, default=0, help="also render on N spawned nodes")
    ap.add_argument("--out", default=".")
    a = ap.parse_args()
    size = (a.size, a.size)
    os.makedirs(a.out, exist_ok=True)

    # 1. A volume: a file, or a numpy array shaped (nz, ny, nx).
    if a.volume:
        vol = spsw.read_volume(a.volume)
        up = "-y"                                   # brainsmall.den has -y up
    else:
        z, y, x = np.mgrid[-1:1:64j, -1:1:64j, -1:1:64j]
        vol = spsw.Volume((255 * np.exp(-4 * (x * x + 2 * y * y + z * z))).astype(np.uint8))
        up = "z"
    print(vol, "from", spsw.library_path)
    cam = spsw.Camera.orbit(azimuth=30, elevation=20, fov=30, up=up)

    # 2. The whole pipeline in one call (same numbers as spsw-render's options).
    img = spsw.render(vol, cam, size=size, parts=a.parts)
    img.save(os.path.join(a.out, "render.png"))
    print("render(parts=%d): %.1f ms" % (a.parts, img.stats["total_ms"]))

    # 3. The same, step by step.
    f = spsw.Factor(vol, cam, size)                 # shear-warp factorisation, whole volume
    boxes = spsw.partition(vol, a.parts)            # kd tree = BSP tree = compositing tree
    order = spsw.bsp_order(boxes, f)                # front to back for this eye
    with spsw.Renderer() as r:                      # tf=None: the CLI's default
        planes = [r.render_box(vol, f, b) for b in boxes]   # one base plane per box
    for b, p in zip(boxes, planes):
        print("  box %d %s..%s -> footprint %s" % (b.index, b.lo, b.hi, p.rect))
    acc = planes[order[0]]
    for i in order[1:]:
        acc = spsw.composite_over(acc, planes[i])   # front over back, premultiplied
    step = spsw.warp(f, acc)                        # base plane -> screen
    step.save(os.path.join(a.out, "steps.png"))
    print("BSP order %s; step-by-step == render(): max difference %d" % (
        order, np.abs(step.astype(int) - img.astype(int)).max()))

    # 4. Optionally: a server and spawned render nodes (libspsw-net).
    if a.nodes:
        with spsw.Server(vol, a.nodes) as srv:
            procs = [spsw.Node.spawn(srv.endpoint) for _ in range(a.nodes)]
            srv.start()
            net = srv.render(cam, size=size)
            net.save(os.path.join(a.out, "server.png"))
            print("server with %d nodes: %.1f ms, max difference %d" % (
                a.nodes, net.stats["total_ms"], np.abs(net.astype(int) - img.astype(int)).max()))
        for p in procs:                             # STOP was sent when the block ended
            try:
                p.wait(timeout=30)
            except Exception:
                print("node pid %d did not stop; killing it" % p.pid, file=sys.stderr)
                p.kill()
                p.wait()
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
