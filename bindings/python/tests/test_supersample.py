"""Shear-warp supersampling from Python: render(supersample=S), Factor's
base plane, N boxes == 1 box at every S, closer to a fine ray cast than
S = 1, bad arguments."""
import numpy as np
import pytest

import spsw


def _psnr(a, b):
    d = a[..., :3].astype(np.float64) - b[..., :3].astype(np.float64)
    return 10 * np.log10(255.0 ** 2 / max(float(np.mean(d * d)), 1e-12))


def _ml():
    vol = spsw.synthetic("marschner-lobb", 41)
    tf = spsw.TransferFunction([(0.40, 1, 0.9, 0.8, 0), (0.5, 1, 0.9, 0.8, 0.5), (0.6, 1, 0.9, 0.8, 0)],
                               range=(0.0, 1.0))
    return vol, tf


def test_factor_base_plane_grows_with_s():
    dims = (40, 30, 20)
    one = spsw.Factor(dims, spsw.Camera.orbit(30, 20), size=(64, 64))
    for s in (2, 3, 4):
        f = spsw.Factor(dims, spsw.Camera.orbit(30, 20), size=(64, 64), supersample=s)
        assert f.supersample == s
        w1, h1 = one.base_size
        w, h = f.base_size
        assert abs(w - s * (w1 - 2) - 2) <= s and abs(h - s * (h1 - 2) - 2) <= s


@pytest.mark.parametrize("fov", [None, 35.0])
def test_n_boxes_equal_one_box_at_every_s(fov):
    vol, tf = _ml()
    cam = spsw.Camera.orbit(37, 24, fov=fov)
    for s in (2, 3):
        one = spsw.render(vol, cam, tf, size=(64, 64), supersample=s).astype(int)
        for n in (2, 5):
            many = spsw.render(vol, cam, tf, size=(64, 64), parts=n, supersample=s).astype(int)
            assert np.abs(one - many).max() <= 1, (s, n)
    for mode in ("mip", "average"):          # projections: supersampled in the slice
        one = spsw.render(vol, cam, size=(64, 64), mode=mode, supersample=2).astype(int)
        many = spsw.render(vol, cam, size=(64, 64), mode=mode, parts=5, supersample=2).astype(int)
        assert np.abs(one - many).max() <= 1, mode


def test_supersampling_approaches_the_fine_ray_cast():
    vol, tf = _ml()
    cam = spsw.Camera.orbit(30, 20, zoom=1.25)
    ref = spsw.render(vol, cam, tf, size=(128, 128), method="raycast", step=0.25)
    p = [_psnr(spsw.render(vol, cam, tf, size=(128, 128), supersample=s), ref) for s in (1, 2)]
    assert p[1] > p[0] + 3.0, p        # measured about +8 dB (docs/QUALITY.md)


def test_bad_supersample():
    vol, tf = _ml()
    for bad in (0, 5, -1):
        with pytest.raises(ValueError):
            spsw.render(vol, None, tf, size=(32, 32), supersample=bad)
    with pytest.raises(TypeError):
        spsw.render(vol, None, tf, size=(32, 32), supersample=1.5)


@pytest.mark.parametrize("fov", [None, 30.0])
def test_server_and_nodes_supersample(fov):
    """spsw-server's frames at S = 2 through 3 node processes: the image is
    spsw.render(supersample=2, parts=3)'s; back to S = 1 after."""
    from test_net import Nodes, SIZE, blob_array
    vol = spsw.Volume(blob_array())
    cam = spsw.Camera.orbit(33, 22, fov=fov)
    with spsw.Server(vol, 3, startup_timeout_ms=30000, frame_timeout_ms=20000) as srv:
        with Nodes(srv, 3) as nodes:
            srv.start()
            for s in (2, 1):
                srv.set_supersample(s)
                img = srv.render(cam, size=SIZE)
                ref = spsw.render(vol, cam, size=SIZE, parts=3, supersample=s)
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, s
            with pytest.raises(ValueError):
                srv.set_supersample(5)
            srv.close()
            assert nodes.codes() == [0, 0, 0]
