"""Render modes from Python: mode= on render/Renderer, the projection
planes through composite_tree(mode=) and finish_projection, and the
partition invariance the C suite proves, seen through the binding."""
import numpy as np
import pytest

import spsw


def _field():
    z, y, x = np.mgrid[0:40, 0:36, 0:32].astype(np.float32)
    f = np.exp(-((x - 16) ** 2 + (y - 18) ** 2 + (z - 20) ** 2) / 60.0) * 200
    f += 30 * np.sin(x / 3.0) ** 2
    return f.astype(np.float32)


def test_modes_render_and_order():
    vol = spsw.Volume(_field())
    cam = spsw.Camera.orbit(30, 20)
    imgs = {m: spsw.render(vol, cam, size=(64, 64), parts=3, mode=m).astype(int)
            for m in ("mip", "minip", "average")}
    # gray, linear opacity by default: brightness follows the projected value
    assert (imgs["mip"][..., 0] >= imgs["average"][..., 0]).all()
    assert (imgs["average"][..., 0] >= imgs["minip"][..., 0]).all()
    assert imgs["mip"][..., 0].sum() > imgs["minip"][..., 0].sum()
    comp = spsw.render(vol, cam, size=(64, 64), parts=3)
    assert not np.array_equal(comp, imgs["mip"])


@pytest.mark.parametrize("mode", ["mip", "minip", "average"])
@pytest.mark.parametrize("method", ["shearwarp", "raycast"])
def test_parts_invariance(mode, method):
    vol = spsw.Volume(_field())
    cam = spsw.Camera.orbit(-40, 25, fov=30)
    one = spsw.render(vol, cam, size=(72, 72), parts=1, mode=mode, method=method).astype(int)
    for n in (2, 5, 8):
        many = spsw.render(vol, cam, size=(72, 72), parts=n, mode=mode, method=method).astype(int)
        assert np.abs(one - many).max() <= 1, (mode, method, n)


def test_planes_and_finish():
    vol = spsw.Volume(_field())
    tf = spsw.TransferFunction.preset("gray", "linear", 0.0, 230.0)
    with spsw.Renderer(tf, mode="mip") as r:
        assert r.mode == "mip"
        f = spsw.Factor(vol, spsw.Camera.orbit(30, 20), (64, 64))
        part = spsw.partition(vol, 4)
        planes = [r.render_box(vol, f, b) for b in part]
        raw = spsw.composite_tree(part, f, planes, mode="mip")
        assert raw.rgba[..., 1].max() >= 1      # sample counts
        assert raw.rgba[..., 0].max() <= 230.0 + 1e-3 and raw.rgba[..., 0].max() > 150
        fin = spsw.finish_projection(raw, "mip", tf)
        assert 0 < fin.rgba[..., 3].max() <= 1.0
        one = spsw.partition(vol, 1)
        raw1 = spsw.composite_tree(one, f, [r.render_box(vol, f, b) for b in one], mode="mip")
        assert np.array_equal(raw1.rgba[..., 1], raw.rgba[..., 1])
        assert np.abs(raw1.rgba[..., 0] - raw.rgba[..., 0]).max() == 0


def test_bad_mode():
    vol = spsw.Volume(_field())
    with pytest.raises(ValueError, match="mode must be one of"):
        spsw.render(vol, size=(16, 16), mode="xray")
    with spsw.Renderer() as r:
        with pytest.raises(ValueError):
            r.mode = 3
        assert r.mode == "composite"
    assert spsw.MODES["average"] == 3


def test_mode_names_match_the_library():
    from spsw._lib import core
    for name, code in spsw.MODES.items():
        assert core.spsw_mode_name(code).decode() == name
