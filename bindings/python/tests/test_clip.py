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


def _server_modes(srv, vol, cam, **kw):
    """The server's image in each mode, checked against spsw.render(parts=3,
    **kw) in that mode; the images."""
    imgs = []
    for mode in ("composite", "mip"):
        srv.set_mode(mode)
        srv.set_tf(None)
        img = srv.render(cam, size=SIZE)
        ref = spsw.render(vol, cam, size=SIZE, parts=3, mode=mode, **kw)
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, mode
        imgs.append(img)
    return imgs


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
            _server_modes(srv, vol, cam, crop=crop, clip_planes=planes)
            srv.set_crop(None)
            srv.set_clip_planes([])
            srv.set_mode("composite")
            srv.set_tf(None)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, size=SIZE, parts=3)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            srv.close()
            assert nodes.codes() == [0, 0, 0]


def test_sparse_planes_from_python():
    """Plane.to_sparse / merge_sparse: lossless, what composite_over gives,
    a bad encoding refused without a change (the MPI path from Python)."""
    rng = np.random.default_rng(3)
    a = spsw.Plane.empty(2, 3, 17, 9)
    mask = rng.random((9, 17)) < 0.3
    alpha = rng.random((9, 17)).astype(np.float32) * mask
    a.rgba[..., 3] = alpha
    a.rgba[..., 0] = alpha * 0.5
    data = a.to_sparse()
    assert len(data) < a.rgba.nbytes
    b = spsw.Plane.empty(0, 0, 24, 16)
    b.merge_sparse(a.rect, data)
    assert np.array_equal(b.rgba[3:12, 2:19], a.rgba)
    before = b.rgba.copy()
    with pytest.raises(spsw.Error, match="SPSW_EFORMAT"):
        b.merge_sparse(a.rect, data[:-4])
    assert np.array_equal(b.rgba, before)
    with pytest.raises(spsw.Error):
        b.merge_sparse((20, 0, 17, 9), data)       # not inside b


@pytest.mark.parametrize("persp", [False, True])
def test_server_ray_casts_through_nodes(persp):
    """spsw-server's nodes ray-cast (the paper's comparison through real
    processes): the image is spsw.render(method="raycast", parts=3)'s."""
    vol = _vol()
    cam = spsw.Camera.orbit(30, 20, fov=35 if persp else None)
    with spsw.Server(vol, 3, startup_timeout_ms=30000, frame_timeout_ms=20000,
                     method="raycast", step=0.5) as srv:
        with Nodes(srv, 3) as nodes:
            srv.start()
            for img in _server_modes(srv, vol, cam, method="raycast"):
                assert np.count_nonzero(img[..., 0] > 30) > 100
            srv.set_method("shearwarp")
            srv.set_mode("composite")
            srv.set_tf(None)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, size=SIZE, parts=3)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            with pytest.raises(ValueError):
                srv.set_method("splat")
            srv.close()
            assert nodes.codes() == [0, 0, 0]


def test_swap_schedules_pair_up():
    """Binary-swap schedules from Python: partners are mutual with opposite
    halves, folds pair a box with its sibling, 2^rounds boxes end with a piece."""
    for n in range(1, 12):
        p = spsw.partition((40, 40, 40), n)
        sc = [p.swap_schedule(i) for i in range(n)]
        active = [s for s in sc if s["fold_to"] < 0]
        assert len(active) == active[0]["pieces"] == 2 ** len(active[0]["rounds"])
        for s in sc:
            if s["fold_to"] >= 0:
                assert sc[s["fold_to"]]["fold_from"] == s["box"]
            for k, (node, partner, keep) in enumerate(s["rounds"]):
                assert sc[partner]["rounds"][k] == (node, s["box"], 1 - keep)
