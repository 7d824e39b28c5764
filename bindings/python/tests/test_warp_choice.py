"""The one warp resolver (spsw._warp.resolve_warp): what each ``warp=``
value means, that "gl" never falls back to the CPU warp silently, and that
every caller (Renderer.render, spsw.render, spsw.warp, Server) goes
through it.  Runs without libspsw-gl: the layer's absence is simulated."""

import numpy as np
import pytest

import spsw
from spsw import _lib, _warp
from conftest import blob_array

SIZE = (48, 40)


@pytest.fixture
def no_gl(monkeypatch):
    """libspsw-gl as if it were not built: load_layer's cached failure."""
    monkeypatch.setitem(_lib._layers, "spsw-gl",
                        spsw.LayerUnavailable("spsw: simulated: no libspsw-gl"))


def test_cpu_choices_keep_what_the_caller_owns():
    mine = object()
    assert _warp.resolve_warp(None) == (None, None)
    assert _warp.resolve_warp("cpu") == (None, None)
    assert _warp.resolve_warp("cpu", mine) == (None, mine)
    with pytest.raises(ValueError, match='warp must be "cpu", "gl" or a spsw.GLWarp'):
        _warp.resolve_warp("opengl")
    with pytest.raises(ValueError, match="GLWarp"):
        _warp.resolve_warp(3)


def test_gl_reuses_the_callers_context():
    class FakeGL(spsw.GLWarp):
        def __init__(self):          # no OSMesa needed to check who owns what
            pass
    ctx = FakeGL()
    assert _warp.resolve_warp("gl", ctx) == (ctx, ctx)          # "gl": the caller's own
    borrowed = FakeGL()
    assert _warp.resolve_warp(borrowed) == (borrowed, None)     # a GLWarp: borrowed
    assert _warp.resolve_warp(borrowed, ctx) == (borrowed, ctx)


def test_gl_without_the_layer_raises_everywhere(no_gl):
    vol = spsw.Volume(blob_array())
    with pytest.raises(spsw.LayerUnavailable, match="simulated"):
        _warp.resolve_warp("gl")
    with pytest.raises(spsw.LayerUnavailable, match="simulated"):
        spsw.render(vol, size=SIZE, warp="gl")
    with spsw.Renderer() as r:
        with pytest.raises(spsw.LayerUnavailable, match="simulated"):
            r.render(vol, size=SIZE, warp="gl")
        assert r._gl is None                     # nothing half made
        img = r.render(vol, size=SIZE, warp="cpu")   # the renderer stays usable
    f = spsw.Factor(vol, None, SIZE)
    base = spsw.Plane.empty(0, 0, *f.base_size)
    with pytest.raises(spsw.LayerUnavailable, match="simulated"):
        spsw.warp(f, base, warp="gl")
    assert img.shape == (SIZE[1], SIZE[0], 4)


def test_none_means_cpu_for_every_caller():
    vol = spsw.Volume(blob_array())
    cam = spsw.Camera.orbit(35, 25)
    ref = spsw.render(vol, cam, size=SIZE, parts=2, warp="cpu")
    assert np.array_equal(spsw.render(vol, cam, size=SIZE, parts=2, warp=None), ref)
    f = spsw.Factor(vol, cam, SIZE)
    p = spsw.partition(vol, 2)
    with spsw.Renderer() as r:
        tree = spsw.composite_tree(p, f, [r.render_box(vol, f, b) for b in p])
    cpu = spsw.warp(f, tree, warp="cpu")
    assert np.array_equal(spsw.warp(f, tree, warp=None), cpu)
    assert np.array_equal(spsw.warp(f, tree), cpu)


def test_only_the_resolver_compares_warp_names():
    """No second copy of the choice: outside _warp.py no module of the
    package compares anything with "cpu" or "gl", or asks isinstance(...,
    GLWarp)."""
    import ast
    import os
    pkg = os.path.dirname(spsw.__file__)
    found = []
    for name in sorted(os.listdir(pkg)):
        if not name.endswith(".py") or name == "_warp.py":
            continue
        with open(os.path.join(pkg, name)) as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare) and any(
                    isinstance(c, ast.Constant) and c.value in ("cpu", "gl")
                    for c in [node.left] + node.comparators):
                found.append("%s:%d" % (name, node.lineno))
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "isinstance" \
                    and "GLWarp" in ast.dump(node.args[1]):
                found.append("%s:%d" % (name, node.lineno))
    assert not found, "warp choice outside resolve_warp: %s" % found
