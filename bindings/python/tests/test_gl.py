"""warp="gl": the OSMesa warp of libspsw-gl, passed to the core as a C
function pointer."""

import numpy as np
import pytest

import spsw
from conftest import SIZE, blob_array, run_cli


def _gl_or_skip():
    try:
        return spsw.GLWarp()
    except spsw.LayerUnavailable as e:
        pytest.skip(str(e))
    except spsw.Error as e:
        if e.name == "SPSW_ENOGL":
            pytest.skip("no OSMesa context: %s" % e)
        raise


@pytest.fixture(scope="module")
def glwarp():
    g = _gl_or_skip()
    yield g
    g.close()


def test_glwarp_info(glwarp):
    info = glwarp.info
    assert info["renderer"] and info["version"]
    assert info["max_texture_size"] >= 1024


@pytest.mark.parametrize("cli,kw", [
    ([], {}),
    (["--azimuth", "120", "--elevation", "-25", "--perspective", "35", "--parts", "4"],
     dict(camera=spsw.Camera.orbit(120, -25, fov=35), parts=4)),
], ids=["parallel", "perspective"])
def test_gl_parity_with_cli(glwarp, render_bin, brain_path, brain, tmp_path, cli, kw):
    ref = run_cli(render_bin, ["--volume", brain_path, "--size", "%dx%d" % SIZE,
                               "--warp", "gl"] + cli, tmp_path / "gl.png")
    img = spsw.render(brain, size=SIZE, warp="gl", **kw)
    assert np.array_equal(img, ref)
    cpu = spsw.render(brain, size=SIZE, warp="cpu", **kw)
    assert np.abs(cpu.astype(int) - img.astype(int)).max() <= 2


def test_gl_object_reuse_and_step_by_step_warp(glwarp):
    vol = spsw.Volume(blob_array())
    cam = spsw.Camera.orbit(40, 30, fov=30)
    with spsw.Renderer() as r:
        a = r.render(vol, cam, size=SIZE, parts=3, warp=glwarp)
        b = r.render(vol, cam, size=SIZE, parts=3, warp="gl")
        assert np.array_equal(a, b)
        f = spsw.Factor(vol, cam, SIZE)
        p = spsw.partition(vol, 3)
        planes = [r.render_box(vol, f, box) for box in p]
    tree = spsw.composite_tree(p, f, planes)
    assert np.array_equal(spsw.warp(f, tree, warp=glwarp), a)
    assert np.array_equal(glwarp.warp(f, tree), a)
    cpu = spsw.warp(f, tree, warp="cpu")
    assert np.abs(cpu.astype(int) - a.astype(int)).max() <= 2


def test_gl_errors_carry_the_gl_message(glwarp):
    vol = spsw.Volume(blob_array())
    f = spsw.Factor(vol, None, (64, 64))
    f.struct.warp[:] = [0.0] * 9                # a singular warp matrix
    with pytest.raises(spsw.Error) as e:
        glwarp.warp(f, spsw.Plane.empty(0, 0, 8, 8))
    assert e.value.name == "SPSW_EINVAL" and e.value.function == "spsw_glwarp_warp"
    assert e.value.detail                        # spsw_glwarp_errmsg
    g = spsw.GLWarp()
    g.close()
    with pytest.raises(ValueError, match="closed"):
        spsw.render(vol, size=(32, 32), warp=g)


def test_gl_warp_is_a_c_function_pointer(glwarp):
    """warp="gl" hands the core spsw_glwarp_warp itself, not a Python callback."""
    import ctypes
    from spsw import _gl
    lib = _gl._gl()
    fn = glwarp._fn()
    assert ctypes.cast(fn, ctypes.c_void_p).value == \
        ctypes.cast(lib.spsw_glwarp_warp, ctypes.c_void_p).value
