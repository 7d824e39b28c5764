"""Wrong input is refused in Python with TypeError/ValueError before C sees
it; C failures raise spsw.Error carrying the library's message."""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import spsw
from conftest import REPO, blob_array

PKG_PARENT = os.path.join(REPO, "bindings", "python")


@pytest.mark.parametrize("bad,exc,match", [
    (np.zeros((4, 4, 4), np.int64), TypeError, "unsupported dtype int64; use uint8, int8, uint16, "
                                               "int16, uint32, int32, float32 or float64"),
    (np.zeros((4, 4, 4), np.uint64), TypeError, "unsupported dtype uint64"),
    (np.zeros((4, 4, 4), np.float16), TypeError, "unsupported dtype float16"),
    (np.zeros((4, 4, 4), np.complex64), TypeError, "unsupported dtype complex64"),
    (np.zeros((4, 4, 4), np.bool_), TypeError, "unsupported dtype bool"),
    (np.zeros((4, 4, 4), ">u2"), TypeError, "byte order"),
    (np.zeros((4, 4, 4), ">f4"), TypeError, "byte order"),
    (np.zeros((4, 4, 4), ">i2"), TypeError, "byte order"),
    (np.zeros((4, 4, 4), ">f8"), TypeError, "byte order"),
    (np.zeros((4, 4), np.uint8), ValueError, "3-D"),
    (np.zeros((2, 4, 4, 4), np.uint8), ValueError, "3-D"),
    (np.zeros((0, 4, 4), np.uint8), ValueError, "empty axis"),
    (np.zeros((1, 4, 4), np.uint8), ValueError, ">= 2 voxels"),
    ([[[1, 2], [3, 4]], [[5, 6], [7, 8]]], TypeError, "numpy array"),
])
def test_volume_rejects_bad_arrays(bad, exc, match):
    with pytest.raises(exc, match=match):
        spsw.Volume(bad)


def test_volume_rejects_bad_geometry():
    a = blob_array()
    with pytest.raises(ValueError, match="spacing"):
        spsw.Volume(a, spacing=(1, 0, 1))
    with pytest.raises(ValueError, match="3 entries"):
        spsw.Volume(a, spacing=(1, 1))
    with pytest.raises(ValueError, match="does not fit"):
        spsw.Volume(a, offset=(10, 0, 0))
    with pytest.raises(TypeError):
        spsw.Volume(a, offset=(1.5, 0, 0), domain=(100, 100, 100))


def test_render_rejects_bad_arguments():
    vol = spsw.Volume(blob_array())
    cases = [
        (dict(size=(0, 10)), ValueError, "size width"),
        (dict(size=(10,)), ValueError, "size"),
        (dict(size=(10.5, 10)), TypeError, "integer"),
        (dict(method="splat"), ValueError, "method"),
        (dict(warp="vulkan"), ValueError, "warp"),
        (dict(parts=0), ValueError, "parts"),
        (dict(ert=0.0), ValueError, "ert"),
        (dict(ert=1.5), ValueError, "ert"),
        (dict(threads=-1), ValueError, "threads"),
        (dict(threads=1000), ValueError, "threads"),
        (dict(background=(1, 2)), ValueError, "background"),
        (dict(background=(0, 0, 2)), ValueError, r"\[0, 1\]"),
        (dict(tf="default"), TypeError, "TransferFunction"),
        (dict(camera=(30, 20)), TypeError, "Camera"),
        (dict(step=0), ValueError, "step"),
        (dict(shading="phong"), TypeError, "shading"),
    ]
    for kw, exc, match in cases:
        with pytest.raises(exc, match=match):
            spsw.render(vol, **kw)
    with pytest.raises(TypeError, match="spsw.Volume"):
        spsw.render(blob_array())
    with pytest.raises(ValueError, match="fov"):
        spsw.Camera.orbit(30, 20, fov=180)
    with pytest.raises(TypeError, match="azimuth"):
        spsw.Camera.orbit("north")


def test_transfer_function_rejects_bad_points():
    with pytest.raises(ValueError, match="sorted"):
        spsw.TransferFunction([(10, 1, 1, 1, 1), (0, 0, 0, 0, 0)])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        spsw.TransferFunction([(0, 0, 0, 0, 0), (10, 2, 0, 0, 1)])
    with pytest.raises(ValueError, match="value, r, g, b, a"):
        spsw.TransferFunction([(0, 0, 0, 0), (10, 1, 1, 1)])
    with pytest.raises(ValueError, match="vmax > vmin"):
        spsw.TransferFunction([(5, 0, 0, 0, 0)])
    with pytest.raises(ValueError, match="vmax must be > vmin"):
        spsw.TransferFunction.default(10, 10)


def test_plane_and_image_argument_checks():
    with pytest.raises(TypeError, match="float32"):
        spsw.Plane(np.zeros((4, 4, 4), np.float64))
    with pytest.raises(ValueError, match=r"\(h, w, 4\)"):
        spsw.Plane(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(TypeError, match="spsw.Plane"):
        spsw.composite_over("front", np.zeros((2, 2, 4), np.float32))
    with pytest.raises(TypeError, match="uint8"):
        spsw.encode_png(np.zeros((4, 4, 4), np.float32))
    with pytest.raises(ValueError, match=r"\(h, w, 4\)"):
        spsw.write_png("/tmp/never.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(TypeError, match="Factor"):
        spsw.warp("factor", np.zeros((2, 2, 4), np.float32))


def test_c_errors_raise_spsw_error(tmp_path):
    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(tmp_path / "missing.den")
    err = e.value
    assert err.code == -4 and err.name == "SPSW_EIO"
    assert err.strerror == "input/output error"
    assert err.function == "spsw_volume_read_info"   # read_volume also returns file_info
    assert err.detail                               # the C side's message
    assert "SPSW_EIO" in str(err) and err.strerror in str(err)

    bad = tmp_path / "bad.den"
    bad.write_bytes(b"not a density file at all")
    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(bad)
    assert e.value.code < 0

    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(tmp_path / "raw.bin")       # raw without dims/dtype
    assert e.value.code < 0

    with pytest.raises(spsw.Error) as e:
        spsw.synthetic("teapot")
    assert e.value.name == "SPSW_EINVAL"

    with pytest.raises(spsw.Error) as e:
        spsw.partition((2, 2, 2), 100)
    assert e.value.code < 0

    tf = tmp_path / "tf.txt"
    tf.write_text("point 0 0 0 0 0\nbogus directive\n")
    with pytest.raises(spsw.Error) as e:
        spsw.TransferFunction.read(tf)
    assert e.value.detail


def test_render_error_carries_renderer_message():
    vol = spsw.Volume(blob_array())
    # perspective eye inside the volume's slab: the factorisation refuses
    with pytest.raises(spsw.Error) as e:
        spsw.render(vol, spsw.Camera.orbit(30, 20, distance=5, fov=40), size=(32, 32))
    assert e.value.code < 0
    with spsw.Renderer() as r:
        f = spsw.Factor(vol, spsw.Camera.orbit(), (32, 32))
        small = spsw.Volume(blob_array()[:10, :10, :10], offset=(0, 0, 0), domain=vol.dims)
        box = spsw.partition(vol, 2)[1]
        with pytest.raises(spsw.Error) as e:
            r.render_box(small, f, box)              # the block lacks the box's voxels
        assert e.value.function == "spsw_render_box"
        assert e.value.detail == r.errmsg and e.value.detail


def test_from_boxes_reports_bad_decomposition():
    dims = (20, 20, 20)
    good = [spsw.Box((0, 0, 0), (10, 20, 20)), spsw.Box((10, 0, 0), (20, 20, 20))]
    p = spsw.Partition.from_boxes(dims, good)
    assert len(p) == 2 and p.boxes == good
    overlap = [spsw.Box((0, 0, 0), (12, 20, 20)), spsw.Box((10, 0, 0), (20, 20, 20))]
    with pytest.raises(spsw.Error) as e:
        spsw.Partition.from_boxes(dims, overlap)
    assert e.value.name == "SPSW_EDECOMP" and e.value.detail


def test_closed_handles_refuse_use():
    vol = spsw.Volume(blob_array())
    with vol:
        pass
    assert vol.closed
    with pytest.raises(ValueError, match="closed"):
        vol.minmax()
    vol.close()                                      # idempotent
    tf = spsw.TransferFunction.default()
    tf.close()
    with pytest.raises(ValueError, match="closed"):
        spsw.Renderer(tf=tf)
    # a transfer function closed while a renderer borrows it is refused, not used
    vol = spsw.Volume(blob_array())
    tf = spsw.TransferFunction.default()
    with spsw.Renderer(tf=tf) as r:
        tf.close()
        with pytest.raises(ValueError, match="transfer function was closed"):
            r.render(vol, size=(16, 16))
        r.tf = None
        assert r.render(vol, size=(16, 16)).shape == (16, 16, 4)


def _run_import(env, cwd, code="import spsw; print(spsw.library_path)"):
    base = {k: v for k, v in os.environ.items()
            if k not in ("SPSW_LIBRARY", "SPSW_LIBRARY_PATH", "PYTHONPATH", "LD_LIBRARY_PATH")}
    base.update(env)
    return subprocess.run([sys.executable, "-c", code], cwd=str(cwd), env=base,
                          capture_output=True, text=True, timeout=60)


def test_loader_reports_missing_library(tmp_path):
    """Outside the source tree and with no library anywhere, import fails
    with an instruction."""
    shutil.copytree(os.path.join(PKG_PARENT, "spsw"), tmp_path / "spsw",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so*"))
    p = _run_import({"PYTHONPATH": str(tmp_path)}, tmp_path)
    if p.returncode == 0:
        pytest.skip("a libspsw is installed system-wide: %s" % p.stdout.strip())
    assert "ImportError" in p.stderr
    assert "SPSW_LIBRARY" in p.stderr and "libspsw.so.0" in p.stderr


def test_loader_honours_environment(tmp_path):
    p = _run_import({"PYTHONPATH": PKG_PARENT, "SPSW_LIBRARY": str(tmp_path / "nope.so")},
                    tmp_path)
    assert p.returncode != 0 and "SPSW_LIBRARY" in p.stderr
    libdir = os.path.dirname(spsw.library_path)
    shutil.copytree(os.path.join(PKG_PARENT, "spsw"), tmp_path / "pkg" / "spsw",
                    ignore=shutil.ignore_patterns("__pycache__"))
    p = _run_import({"PYTHONPATH": str(tmp_path / "pkg"), "SPSW_LIBRARY_PATH": libdir},
                    tmp_path)
    assert p.returncode == 0, p.stderr
    assert os.path.dirname(p.stdout.strip()) == libdir


def test_loader_prefers_library_next_to_package(tmp_path):
    pkg = tmp_path / "site" / "spsw"
    shutil.copytree(os.path.join(PKG_PARENT, "spsw"), pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(os.path.realpath(spsw.library_path), pkg / "libspsw.so.0")
    p = _run_import({"PYTHONPATH": str(tmp_path / "site")}, tmp_path,
                    "import spsw; print(spsw.library_path); "
                    "print(spsw.render(spsw.synthetic('sphere', 16), size=(8, 8)).shape)")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.split()
    assert lines[0] == str(pkg / "libspsw.so.0")
    assert "(8," in p.stdout


def test_loader_checks_major_version(tmp_path):
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    src = tmp_path / "fake.c"
    src.write_text('int spsw_version_number(void) { return 10203; }\n'
                   'const char *spsw_version_string(void) { return "1.2.3"; }\n')
    lib = tmp_path / "libfake.so"
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(lib)], check=True, timeout=60)
    p = _run_import({"PYTHONPATH": PKG_PARENT, "SPSW_LIBRARY": str(lib)}, tmp_path)
    assert p.returncode != 0
    assert "1.2.3" in p.stderr and "major 0" in p.stderr


def test_loaded_version_matches_header():
    import re
    with open(os.path.join(REPO, "include", "spsw.h")) as fh:
        h = fh.read()
    ver = ".".join(re.search(r"#define SPSW_VERSION_%s (\d+)" % k, h).group(1)
                   for k in ("MAJOR", "MINOR", "PATCH"))
    assert spsw.version() == ver
