"""Crop boxes and clip planes from Python: render(crop=, clip_planes=),
Renderer properties, N boxes == 1 box, the crop is the box's own image,
the server and node processes do the same, bad arguments."""
import numpy as np
import pytest

import spsw

from test_net import Nodes, SIZE, blob_array


def _vol():
    return spsw.Volume(blob_array())


def test_crop_and_planes_keep_the_seams():
    vol = _vol()
    d = vol.domain
    crop = ((2, 5, 0), (d[0] - 3, d[1], d[2] // 2 + 3))
    planes = [(0.5, -0.2, 0.8, 1.5), (0, 1, 0, 4.0)]
    for method in ("shearwarp", "raycast"):
        for mode in ("composite", "mip"):
            cam = spsw.Camera.orbit(35, 25, fov=30)
            kw = dict(size=(64, 64), method=method, mode=mode, crop=crop, clip_planes=planes)
            one = spsw.render(vol, cam, parts=1, **kw).astype(int)
            full = spsw.render(vol, cam, parts=1, size=(64, 64), method=method, mode=mode).astype(int)
            assert np.abs(one - full).max() > 20                   # it cuts
            for n in (2, 4, 7):
                many = spsw.render(vol, cam, parts=n, **kw).astype(int)
                assert np.abs(one - many).max() <= 1, (method, mode, n)


def test_renderer_properties_and_errors():
    with spsw.Renderer(crop=((0, 0, 0), (10, 10, 10)), clip_planes=[(1, 0, 0, 0)]) as r:
        assert r.crop == ((0, 0, 0), (10, 10, 10))
        assert r.clip_planes == [(1.0, 0.0, 0.0, 0.0)]
        r.crop = None
        r.clip_planes = None
        assert r.crop is None and r.clip_planes == []
        with pytest.raises(ValueError, match="empty"):
            r.crop = ((5, 0, 0), (5, 9, 9))
        with pytest.raises(TypeError):
            r.crop = 7
        with pytest.raises(ValueError, match="non-zero normal"):
            r.clip_planes = [(0, 0, 0, 1)]
        with pytest.raises(ValueError, match="up to 6"):
            r.clip_planes = [(1, 0, 0, 0)] * 7
        with pytest.raises(ValueError):
            r.clip_planes = [(1, 0, float("nan"), 0)]
    vol = _vol()
    with pytest.raises(spsw.Error, match="outside"):
        spsw.render(vol, size=(16, 16), crop=((100, 0, 0), (120, 5, 5)))


def test_server_and_nodes_crop_and_clip():
    vol = _vol()
    cam = spsw.Camera.orbit(40, 25)
    d = vol.domain
    crop = ((0, 0, 0), (d[0], d[1] // 2 + 1, d[2]))
    planes = [(0.3, 0.2, -1.0, 2.0)]
    with spsw.Server(vol, 3, startup_timeout_ms=30000, frame_timeout_ms=10000,
                     crop=crop, clip_planes=planes) as srv:
        with Nodes(srv, 3) as nodes:
            srv.start()
            for mode in ("composite", "mip"):
                srv.set_mode(mode)
                srv.set_tf(None)
                img = srv.render(cam, size=SIZE)
                ref = spsw.render(vol, cam, size=SIZE, parts=3, mode=mode, crop=crop,
                                  clip_planes=planes)
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, mode
            srv.set_crop(None)
            srv.set_clip_planes([])
            srv.set_mode("composite")
            srv.set_tf(None)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, size=SIZE, parts=3)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            srv.close()
            assert nodes.codes() == [0, 0, 0]
