"""Issue 20: spsw-synth, the synthetic large-volume generator.  Every field,
dtype and format read back by the library (whole and by region) equals the
field computed here independently with numpy from the formulas of
docs/FORMATS.md; --sparse leaves holes and reads back the same; the
writer's peak RSS does not grow with the volume's size; bad arguments are
refused with a message."""
import os
import subprocess
import sys

import pytest

from conftest import BUILD, ROOT, exe

np = pytest.importorskip("numpy")
os.environ.setdefault("SPSW_LIBRARY_PATH", os.path.join(BUILD, "lib"))
sys.path.insert(0, os.path.join(ROOT, "bindings", "python"))
import spsw  # noqa: E402


def lcg(seed):
    s = seed & 0xffffffff
    while True:
        s = (s * 1664525 + 1013904223) & 0xffffffff
        yield (s >> 8) / 16777216.0


def coords(dims):
    """(z, y, x) grids of the normalised coordinates -1 .. 1 (x fastest)."""
    ax = [-1.0 + (2.0 / (n - 1)) * np.arange(n, dtype=np.float64) for n in dims]
    return np.meshgrid(ax[2], ax[1], ax[0], indexing="ij")


def smooth01(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def field(name, dims, seed=1):
    """The field's values in [0, 1], shape (z, y, x)."""
    if name == "zero":
        return np.zeros(dims[::-1])
    if name == "noise":
        z, y, x = np.meshgrid(*[np.arange(n, dtype=np.uint32) for n in dims[::-1]], indexing="ij")
        with np.errstate(over="ignore"):
            h = ((x * np.uint32(0x8da6b343)) ^ (y * np.uint32(0xd8163841)) ^ (z * np.uint32(0xcb1ab31f))
                 ^ np.uint32((seed * 0x165667b1) & 0xffffffff))
            h = (h ^ (h >> np.uint32(16))) * np.uint32(0x85ebca6b)
            h = (h ^ (h >> np.uint32(13))) * np.uint32(0xc2b2ae35)
            h = h ^ (h >> np.uint32(16))
        return (h >> np.uint32(8)).astype(np.float64) / 16777216.0
    pz, py, px = coords(dims)
    if name == "sphere":
        r = np.sqrt(px * px + py * py + pz * pz)
        return 0.6 * (1.0 - smooth01(0.55, 0.8, r)) + 0.4 * (1.0 - smooth01(0.15, 0.35, r))
    assert name == "blobs"
    u = lcg(seed)
    v = np.zeros(px.shape)
    for _ in range(8):
        c = [next(u) * 1.2 - 0.6 for _ in range(3)]
        w = 0.15 + 0.25 * next(u)
        dx, dy, dz = px - c[0], py - c[1], pz - c[2]
        d2 = dx * dx + (dy * dy + dz * dz)
        t = 1.0 - d2 / (w * w)
        v = v + np.where(d2 < w * w, t * t * t, 0.0)
    return np.minimum(v, 1.0)


def quantise(v, dtype):
    c = np.clip(v, 0.0, 1.0)
    if dtype == "u8":
        return np.floor(c * 255.0 + 0.5).astype(np.uint8)
    if dtype == "u16":
        return np.floor(c * 65535.0 + 0.5).astype(np.uint16)
    return c.astype(np.float32)


def synth(path, *args):
    r = subprocess.run([exe("spsw-synth"), "--out", str(path)] + [str(a) for a in args],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


def read(path, dims, dtype, fmt, region=None):
    if fmt == "raw":
        return spsw.read_volume(str(path), dims=dims, dtype=dtype, region=region).array
    return spsw.read_volume(str(path), region=region).array


EXT = {"raw": ".raw", "nrrd": ".nrrd", "nrrd-gzip": ".nrrd"}


@pytest.mark.parametrize("fmt", ["raw", "nrrd", "nrrd-gzip"])
@pytest.mark.parametrize("dtype", ["u8", "u16", "f32"])
@pytest.mark.parametrize("name", ["blobs", "sphere", "noise", "zero"])
def test_file_equals_field(tmp_path, name, dtype, fmt):
    dims = (37, 29, 23)
    p = tmp_path / ("v" + EXT[fmt])
    synth(p, "--field", name, "--dtype", dtype, "--format", fmt, "--dims", "%d,%d,%d" % dims, "--seed", 7)
    want = quantise(field(name, dims, 7), dtype)
    got = read(p, dims, dtype, fmt)
    assert got.shape == want.shape and got.dtype == want.dtype
    assert np.array_equal(got, want)
    lo, hi = (3, 5, 2), (30, 17, 21)
    part = read(p, dims, dtype, fmt, region=(lo, hi))
    assert np.array_equal(part, want[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]])
    if name != "zero":
        assert want.max() > 0   # a field worth rendering, not a vacuous comparison


def test_fields_differ_by_seed_and_kind(tmp_path):
    dims = (24, 24, 24)
    fields = {}
    for name, seed in (("blobs", 1), ("blobs", 2), ("sphere", 1), ("noise", 1), ("noise", 2)):
        p = tmp_path / ("%s%d.nrrd" % (name, seed))
        synth(p, "--field", name, "--seed", seed, "--dims", 24)
        fields[(name, seed)] = read(p, dims, "u8", "nrrd")
    keys = list(fields)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            assert not np.array_equal(fields[a], fields[b]), (a, b)


@pytest.mark.parametrize("fmt", ["raw", "nrrd"])
def test_sparse_holes(tmp_path, fmt):
    """--sparse: the same bytes, fewer blocks on disk (blobs are zero over
    most of the volume; zero is one hole)."""
    dims = (128, 128, 128)
    sizes = {}
    for name in ("blobs", "zero"):
        dense, sparse = tmp_path / ("d" + EXT[fmt]), tmp_path / ("s" + EXT[fmt])
        synth(dense, "--field", name, "--format", fmt, "--dims", 128)
        synth(sparse, "--field", name, "--format", fmt, "--dims", 128, "--sparse")
        assert dense.read_bytes() == sparse.read_bytes()
        assert np.array_equal(read(sparse, dims, "u8", fmt), quantise(field(name, dims), "u8"))
        sizes[name] = (os.stat(dense).st_blocks, os.stat(sparse).st_blocks)
    voxel_blocks = 128 ** 3 // 512
    if sizes["zero"][0] < voxel_blocks:
        pytest.skip("this file system does not allocate written zero blocks")
    assert sizes["zero"][1] <= 8, sizes       # a 2 MiB hole (the NRRD header's block)
    assert sizes["blobs"][1] < 0.75 * sizes["blobs"][0], sizes


# wait4's ru_maxrss counts what the process held before its exec (for a
# child of this test, pytest's own RSS): a small fresh interpreter forks,
# execs the writer and reports the writer's peak.
WAIT4 = ("import os, sys\n"
         "pid = os.fork()\n"
         "if pid == 0:\n"
         "    os.execv(sys.argv[1], sys.argv[1:])\n"
         "_, st, ru = os.wait4(pid, 0)\n"
         "print(ru.ru_maxrss)\n"
         "sys.exit(os.waitstatus_to_exitcode(st))\n")


def peak_rss_kib(args):
    r = subprocess.run([sys.executable, "-S", "-c", WAIT4] + args, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return int(r.stdout.split()[-1])


@pytest.mark.parametrize("fmt", ["raw", "nrrd-gzip"])
def test_writer_memory_does_not_grow_with_size(tmp_path, fmt):
    """f32 blobs at 64^3 (1 MiB) and 256^3 (64 MiB): the writer's peak RSS
    differs by less than 4 MiB (it holds a few rows, never the volume)."""
    rss = {}
    for n in (64, 256):
        p = tmp_path / ("m%d%s" % (n, EXT[fmt]))
        rss[n] = peak_rss_kib([exe("spsw-synth"), "--dims", str(n), "--dtype", "f32", "--format", fmt,
                               "--out", str(p), "--quiet"])
        assert os.path.getsize(p) == n ** 3 * 4 if fmt == "raw" else os.path.getsize(p) > 0
        os.unlink(p)
    print("spsw-synth peak RSS (%s): 64^3 %d KiB, 256^3 %d KiB" % (fmt, rss[64], rss[256]))
    assert rss[256] - rss[64] < 4096, rss


@pytest.mark.parametrize("args,msg", [
    (["--dims", "1"], "bad value '1' for --dims"),
    (["--dims", "4,4"], "bad value '4,4' for --dims"),
    (["--dims", "8", "--field", "plasma"], "bad value 'plasma' for --field"),
    (["--dims", "8", "--dtype", "f64"], "u8, u16 or f32"),
    (["--dims", "8", "--format", "nrrd-gzip", "--sparse"], "--sparse applies to raw and nrrd"),
    (["--dims", "8", "--level", "0"], "bad value '0' for --level"),
])
def test_bad_arguments(tmp_path, args, msg):
    r = subprocess.run([exe("spsw-synth"), "--out", str(tmp_path / "x.raw")] + args, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2 and msg in r.stderr, (r.returncode, r.stderr)
    assert not (tmp_path / "x.raw").exists()


def test_unwritable_path_fails_cleanly(tmp_path):
    r = subprocess.run([exe("spsw-synth"), "--dims", "8", "--out", str(tmp_path / "no" / "x.raw")],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and "cannot create" in r.stderr, r.stderr
