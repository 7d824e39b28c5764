"""Binary swap from Python (spsw.Server(compositing=...), set_compositing,
last_compositing): the same frames as the tree and as spsw.render."""

import numpy as np
import pytest

import spsw
from conftest import SIZE, blob_array

try:
    spsw.Server              # noqa: B018  (the layer loads on first use)
    from spsw import _net
    HAVE_NET = _net.available()
except (ImportError, spsw.LayerUnavailable):
    HAVE_NET = False

pytestmark = pytest.mark.skipif(not HAVE_NET, reason="libspsw-net not built (needs libzmq)")


def _spawned(srv, n):
    return [spsw.Node.spawn(srv.endpoint) for _ in range(n)]


def _reap(procs):
    for p in procs:
        try:
            p.wait(timeout=10)
        except Exception:
            p.kill()
            p.wait(timeout=10)


@pytest.mark.parametrize("method", ["shearwarp", "raycast"])
def test_swap_frames_equal_tree_frames(method):
    vol = spsw.Volume(blob_array())
    cams = [spsw.Camera.orbit(30, 20), spsw.Camera.orbit(200, -35, fov=40)]
    with spsw.Server(vol, 5, startup_timeout_ms=30000, frame_timeout_ms=20000, method=method,
                     compositing="swap") as srv:
        procs = _spawned(srv, 5)
        try:
            srv.start()
            assert srv.compositing == "swap"
            assert srv.last_compositing == "tree"          # no frame yet
            for cam in cams:
                srv.set_compositing("swap")
                img = srv.render(cam, size=SIZE)
                assert srv.last_compositing == "swap"
                srv.set_compositing("tree")
                tree = srv.render(cam, size=SIZE)
                assert srv.last_compositing == "tree"
                assert np.array_equal(img, tree)
                ref = spsw.render(vol, cam, size=SIZE, parts=5, method=method)
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            srv.set_compositing("auto")
            assert srv.compositing == "auto"
            auto = srv.render(cams[0], size=SIZE)
            assert srv.last_compositing in ("tree", "swap")
            srv.set_compositing("tree")
            assert np.array_equal(auto, srv.render(cams[0], size=SIZE))
            assert srv.stats["dropped"] == 0
        finally:
            srv.close()
            _reap(procs)


def test_compositing_argument_checks():
    vol = spsw.Volume(blob_array())
    with pytest.raises(ValueError, match="compositing"):
        spsw.Server(vol, 2, compositing="radix")
    with spsw.Server(vol, 2) as srv:
        assert srv.compositing == "tree"
        with pytest.raises(ValueError, match="compositing"):
            srv.set_compositing(1)
        assert srv.compositing == "tree"
