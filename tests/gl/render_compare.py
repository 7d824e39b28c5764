#!/usr/bin/env python3
"""End-to-end check of `spsw-render --warp gl|cpu` (issue 4).

For several views (parallel and perspective, 1 and 3 parts, a non-square
screen) it renders brainsmall.den twice, with the GL warp and with the CPU
warp, decodes both PNGs (plain zlib, no third-party modules) and requires a
difference of at most 2 levels per channel.  It also checks that --stats
reports the warp time, and that a GL without shaders (simulated with
MESA_GL_VERSION_OVERRIDE=1.4) makes spsw-render say it falls back to the
CPU warp and produce the CPU image.

usage: render_compare.py BUILD_DIR
"""
import os
import struct
import subprocess
import sys
import tempfile
import zlib

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import testdata  # noqa: E402

BRAIN = testdata.brain_path()
TOL = 2


def read_png(path):
    """Decode an 8-bit RGBA, non-interlaced PNG into (w, h, bytearray)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or ctype != 6 or interlace != 0:
                raise ValueError(f"{path}: not 8-bit RGBA non-interlaced")
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    rowlen = 4 * w
    out = bytearray(rowlen * h)
    prev = bytearray(rowlen)
    for y in range(h):
        ft = raw[y * (rowlen + 1)]
        line = bytearray(raw[y * (rowlen + 1) + 1:(y + 1) * (rowlen + 1)])
        for i in range(rowlen):
            a = line[i - 4] if i >= 4 else 0
            b = prev[i]
            c = prev[i - 4] if i >= 4 else 0
            if ft == 1:
                line[i] = (line[i] + a) & 255
            elif ft == 2:
                line[i] = (line[i] + b) & 255
            elif ft == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif ft == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
            elif ft != 0:
                raise ValueError(f"{path}: bad filter {ft}")
        out[y * rowlen:(y + 1) * rowlen] = line
        prev = line
    return w, h, out


def render(exe, out, warp, args, env=None):
    cmd = [exe, "--volume", BRAIN, "--warp", warp, "--stats", "--out", out] + args
    e = dict(os.environ)
    if env:
        e.update(env)
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=e)
    if p.returncode != 0:
        raise SystemExit(f"FAIL: {' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()}")
    return p.stderr


def max_diff(a, b):
    return max((abs(x - y) for x, y in zip(a, b)), default=0)


def main():
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    exe = os.path.join(sys.argv[1], "bin", "spsw-render")
    if BRAIN is None:
        print(f"SPSW-SKIPPED-RUNNER: gl-render-check: {testdata.NO_BRAIN}")
        return 1 if testdata.in_ci() else 0
    views = [
        ["--azimuth", "30", "--elevation", "20"],
        ["--azimuth", "45", "--elevation", "0", "--parts", "3"],
        ["--azimuth", "135", "--elevation", "-30", "--size", "320x200"],
        ["--azimuth", "45", "--elevation", "35.26", "--perspective", "40"],
        ["--azimuth", "200", "--elevation", "60", "--perspective", "60", "--parts", "3"],
        ["--azimuth", "0", "--elevation", "0", "--perspective", "100", "--distance", "70",
         "--size", "256x320"],
    ]
    worst = 0
    with tempfile.TemporaryDirectory(prefix="spsw-gl-") as tmp:
        g, c = os.path.join(tmp, "gl.png"), os.path.join(tmp, "cpu.png")
        for v in views:
            err = render(exe, g, "gl", v)
            if "unavailable" in err or "CPU warp" in err:
                raise SystemExit(f"FAIL: the GL warp was not used: {err.strip()}")
            if "warp=" not in err:
                raise SystemExit(f"FAIL: --stats does not show the warp time: {err.strip()}")
            render(exe, c, "cpu", v)
            wg, hg, pg = read_png(g)
            wc, hc, pc = read_png(c)
            if (wg, hg) != (wc, hc):
                raise SystemExit(f"FAIL: sizes differ {wg}x{hg} vs {wc}x{hc}")
            d = max_diff(pg, pc)
            drawn = sum(1 for i in range(0, len(pc), 4) if pc[i:i + 3] != pc[0:3])
            print(f"  {' '.join(v):70s} {wg}x{hg}: max diff {d}, {100.0 * drawn / (wc * hc):.1f}% "
                  f"not background")
            if drawn < wc * hc // 100:
                raise SystemExit("FAIL: the image is (nearly) empty; the comparison means nothing")
            worst = max(worst, d)
            if d > TOL:
                raise SystemExit(f"FAIL: GL and CPU warps differ by {d} > {TOL} levels")
        # fallback: a GL without shaders
        err = render(exe, g, "gl", views[0], env={"MESA_GL_VERSION_OVERRIDE": "1.4"})
        if "CPU warp" not in err:
            raise SystemExit(f"FAIL: no fallback message with a GL 1.4: {err.strip()}")
        render(exe, c, "cpu", views[0])
        if read_png(g)[2] != read_png(c)[2]:
            raise SystemExit("FAIL: the fallback image is not the CPU warp's")
        print(f"  fallback with GL 1.4: \"{err.strip().splitlines()[0]}\"")
    print(f"gl-render-check: spsw-render --warp gl vs cpu: {len(views)} views, "
          f"largest difference {worst} level(s) (tolerance {TOL}); fallback ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
