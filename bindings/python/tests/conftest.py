"""Shared fixtures.  The library comes from SPSW_LIBRARY_PATH (set by
`make test` to build/lib) or, from the source tree, build/lib."""

import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.normpath(os.path.join(HERE, os.pardir, os.pardir, os.pardir))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))   # the spsw package, without pip install

BIN_DIR = os.environ.get("SPSW_BIN_DIR") or os.path.join(REPO, "build", "bin")
SIZE = (128, 128)


sys.path.insert(0, os.path.join(REPO, "tests"))
import testdata  # noqa: E402  (tests/testdata.py: the one data-path helper)

BRAINSMALL = testdata.brain_path()


@pytest.fixture(scope="session")
def brain_path():
    if BRAINSMALL is None:
        testdata.need_skip(testdata.NO_BRAIN)
    return BRAINSMALL


@pytest.fixture(scope="session")
def brain(brain_path):
    import spsw
    v = spsw.read_volume(brain_path)
    yield v
    v.close()


@pytest.fixture(scope="session")
def render_bin():
    exe = os.path.join(BIN_DIR, "spsw-render")
    if not os.access(exe, os.X_OK):
        testdata.need_skip("%s not built (run make)" % exe)
    return exe


def package_env():
    """os.environ for a child Python that imports this source tree's spsw
    package (bindings/python first on PYTHONPATH)."""
    env = dict(os.environ)
    parent = os.path.join(REPO, "bindings", "python")
    env["PYTHONPATH"] = os.pathsep.join(
        [parent] + [d for d in env.get("PYTHONPATH", "").split(os.pathsep) if d])
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def run_cli(exe, args, out, timeout=120):
    """Run spsw-render with args writing `out`; return the decoded PNG."""
    import pngdecode
    p = subprocess.run([exe] + list(args) + ["--out", str(out)], capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, "spsw-render %s failed (%d): %s" % (" ".join(args), p.returncode,
                                                                   p.stderr)
    return pngdecode.read(str(out))


def assert_raw_parity(exe, tmp_path, a, dtype):
    """Write the numpy volume `a` as a raw file and check that spsw-render
    --dims X,Y,Z --dtype DTYPE renders what spsw.render renders from `a`
    (orbit 50, 20; SIZE; 3 parts).  Returns the raw file's path and its
    (x, y, z) dims."""
    import spsw
    raw = tmp_path / "vol.raw"
    a.tofile(str(raw))
    nz, ny, nx = a.shape
    ref = run_cli(exe, ["--volume", str(raw), "--dims", "%d,%d,%d" % (nx, ny, nz),
                        "--dtype", dtype, "--size", "%dx%d" % SIZE, "--warp", "cpu",
                        "--azimuth", "50", "--parts", "3"], tmp_path / "raw.png")
    img = spsw.render(spsw.Volume(a), spsw.Camera.orbit(50, 20), size=SIZE, parts=3)
    assert np.array_equal(ref, img)
    return raw, (nx, ny, nz)


def blob_array(shape=(40, 48, 56), seed=1):
    """A non-cubic uint8 test volume (nz, ny, nx): two soft balls and a slab,
    asymmetric on every axis so axis mix-ups change the image."""
    nz, ny, nx = shape
    z, y, x = np.meshgrid(np.linspace(-1, 1, nz), np.linspace(-1, 1, ny), np.linspace(-1, 1, nx),
                          indexing="ij")
    f = np.exp(-((x - 0.3) ** 2 + (y + 0.2) ** 2 + z ** 2) / 0.12)
    f += 0.8 * np.exp(-((x + 0.45) ** 2 + (y - 0.35) ** 2 + (z - 0.3) ** 2) / 0.05)
    f += 0.5 * ((x > 0.55) & (x < 0.75) & (y < 0.2))
    rng = np.random.default_rng(seed)
    f += 0.03 * rng.random(shape)
    f = f / f.max()
    return np.round(f * 255).astype(np.uint8)
