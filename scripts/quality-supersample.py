#!/usr/bin/env python3
"""Shear-warp supersampling against the ray caster (docs/QUALITY.md,
"Supersampling"): PSNR to a fine ray cast (step 0.25 voxel) for S = 1..4,
a stripe measure on a tilted-plane phantom, the cost of a frame, and the
pictures of the docs.

    SPSW_LIBRARY_PATH=build/lib python3 scripts/quality-supersample.py [--out DIR] [--quick]

Prints a Markdown table; with --out writes side-by-side PNGs there.
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "bindings", "python"))
import spsw  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def psnr(a, b):
    d = a[..., :3].astype(np.float64) - b[..., :3].astype(np.float64)
    mse = float(np.mean(d * d))
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def brain():
    sys.path.insert(0, os.path.join(HERE, "..", "tests"))
    import testdata
    p = testdata.brain_path() if hasattr(testdata, "brain_path") else None
    if p is None:
        for c in (os.environ.get("SPSW_DATA_DIR", ""), os.path.join(HERE, "..", "tests", "data"),
                  "/usr/share/doc/libvolpack1-dev/examples"):
            q = os.path.join(c, "brainsmall.den")
            if c and os.path.exists(q):
                p = q
                break
    return spsw.read_volume(p) if p else None


def ml_tf():
    return spsw.TransferFunction([(0.40, 1, 0.9, 0.8, 0), (0.5, 1, 0.9, 0.8, 0.5), (0.6, 1, 0.9, 0.8, 0)],
                                 range=(0.0, 1.0))


def tilted_plane(n=64):
    """A planar surface tilted against every axis: value 1 behind the plane
    x + 0.6 y + 0.35 z = c, 0 in front, a linear ramp two voxels wide (a
    smooth surface: what stripes remain are the sampling's)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
    d = (x + 0.6 * y + 0.35 * z - 0.9 * n) / np.sqrt(1 + 0.36 + 0.1225)
    return np.clip(0.5 - d / 2, 0, 1).astype(np.float32)


def shepp_logan(n=128):
    """The 3-D Shepp-Logan head phantom (Kak and Slaney's ten ellipsoids,
    contrast as in the modified 2-D one), smoothed twice by a [1 2 1] / 4
    filter along each axis: a head shape with a skull, ventricles and small
    tumours, values 0..1."""
    ells = [(1.0, .69, .92, .81, 0, 0, 0, 0), (-.8, .6624, .874, .78, 0, -.0184, 0, 0),
            (-.2, .11, .31, .22, .22, 0, 0, -18), (-.2, .16, .41, .28, -.22, 0, 0, 18),
            (.1, .21, .25, .41, 0, .35, -.15, 0), (.1, .046, .046, .05, 0, .1, .25, 0),
            (.1, .046, .046, .05, 0, -.1, .25, 0), (.1, .046, .023, .05, -.08, -.605, 0, 0),
            (.1, .023, .023, .02, 0, -.606, 0, 0), (.1, .023, .046, .02, .06, -.605, 0, 0)]
    g = (np.arange(n) - (n - 1) / 2) / ((n - 1) / 2)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    v = np.zeros((n, n, n), np.float32)
    for amp, a, b, c, x0, y0, z0, phi in ells:
        t = np.deg2rad(phi)
        xr = (x - x0) * np.cos(t) + (y - y0) * np.sin(t)
        yr = -(x - x0) * np.sin(t) + (y - y0) * np.cos(t)
        v += amp * (((xr / a) ** 2 + (yr / b) ** 2 + ((z - z0) / c) ** 2) <= 1)
    for _ in range(2):
        for ax in range(3):
            v = (np.roll(v, 1, ax) + 2 * v + np.roll(v, -1, ax)) / 4
    return np.ascontiguousarray(v, dtype=np.float32)


def cpu_ms(fn):
    """fn() and its thread CPU time in ms (one render thread: the caller's)."""
    t = time.thread_time()
    out = fn()
    return out, 1000 * (time.thread_time() - t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", help="write pictures into this folder")
    ap.add_argument("--quick", action="store_true", help="S = 1, 2 only, 256^2")
    ap.add_argument("--ert", type=float, default=1.0,
                    help="early ray termination of the timed shear-warp frames (default 1 = off; "
                         "the PSNR columns are always without)")
    a = ap.parse_args()
    size = (256, 256) if a.quick else (512, 512)
    ss_list = (1, 2) if a.quick else (1, 2, 3, 4)
    reps = 3 if a.quick else 7
    cases = []
    b = brain()
    if b is not None:
        cases.append(("brainsmall, axis view", b, None, spsw.Camera.orbit(0, 0, zoom=1.25)))
        cases.append(("brainsmall, 30/20", b, None, spsw.Camera.orbit(30, 20, zoom=1.25)))
        cases.append(("brainsmall, 45/20 zoom 1.8", b, None, spsw.Camera.orbit(45, 20, zoom=1.8)))
    head = spsw.Volume(shepp_logan())
    htf = spsw.TransferFunction([(0.0, 1, 1, 1, 0), (0.05, 1, 1, 1, 0), (0.15, 1, 0.8, 0.7, 0.3),
                                 (0.3, 1, 0.9, 0.8, 0.6), (1.0, 1, 1, 1, 0.9)], range=(0.0, 1.0))
    cases.append(("Shepp-Logan head 128³, axis view", head, htf, spsw.Camera.orbit(0, 0, zoom=1.25)))
    cases.append(("Shepp-Logan head 128³, 30/20", head, htf, spsw.Camera.orbit(30, 20, zoom=1.25)))
    ml = spsw.synthetic("marschner-lobb", 41)
    cases.append(("Marschner-Lobb 41³, soft iso 0.5, 30/20", ml, ml_tf(), spsw.Camera.orbit(30, 20, zoom=1.25)))
    plane = spsw.Volume(tilted_plane())
    ptf = spsw.TransferFunction([(0.0, 1, 0.85, 0.6, 0), (0.4, 1, 0.85, 0.6, 0), (0.6, 1, 0.85, 0.6, 1),
                                 (1.0, 1, 0.85, 0.6, 1)], range=(0.0, 1.0))
    cases.append(("tilted plane 64³ (stripes), 120/20", plane, ptf, spsw.Camera.orbit(120, 20, zoom=1.25)))
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print("Machine: %s, %d cores; image %dx%d; one thread; thread CPU time, medians of %d frames "
          "(the S alternating frame by frame; the ray cast one frame); early ray termination of the "
          "timed frames %g" % (cpu, os.cpu_count(), size[0], size[1], reps, a.ert))
    print()
    print("| volume, view | " + " | ".join("S=%d dB" % s for s in ss_list) + " | " +
          " | ".join("S=%d ms" % s for s in ss_list) + " | S=2 / S=1 | ray cast 0.25 ms | ray cast / S=2 |")
    print("|---|" + "---:|" * (2 * len(ss_list) + 3))
    for name, vol, tf, cam in cases:
        with spsw.Renderer(tf, threads=1) as r:
            ref, t_rc = cpu_ms(lambda: r.render(vol, cam, size=size, method="raycast", step=0.25))
            imgs = []
            for s in ss_list:  # two frames each: the second builds the preprocessed box
                r.render(vol, cam, size=size, supersample=s)
                imgs.append(r.render(vol, cam, size=size, supersample=s))
            row = [psnr(img, ref) for img in imgs]
            ts = {s: [] for s in ss_list}
            r.ert = a.ert
            for s in ss_list:
                r.render(vol, cam, size=size, supersample=s)
            for _ in range(reps):  # the S side by side, frame by frame
                for s in ss_list:
                    ts[s].append(cpu_ms(lambda: r.render(vol, cam, size=size, supersample=s))[1])
            times = [float(np.median(ts[s])) for s in ss_list]
        print("| %s | %s | %s | %.2f× | %.0f | %.1f× |" % (
            name, " | ".join("%.2f" % p for p in row), " | ".join("%.1f" % t for t in times),
            times[1] / times[0], t_rc, t_rc / times[1]))
        if a.out:
            os.makedirs(a.out, exist_ok=True)
            tag = name.split(",")[0].split()[0].lower().replace("-", "")
            tag += "_" + "".join(ch for ch in name.split(",")[-1] if ch.isalnum())
            # the centre quarter of S = 1, S = 2 and the ray cast, side by side
            h, w = ref.shape[:2]
            crop = (slice(h // 4, h // 4 + h // 2), slice(w // 4, w // 4 + w // 2))
            strip = np.concatenate([imgs[0][crop], imgs[1][crop], ref[crop]], axis=1)
            spsw.write_png(os.path.join(a.out, "supersample_%s.png" % tag), strip)
    return 0


if __name__ == "__main__":
    sys.exit(main())
