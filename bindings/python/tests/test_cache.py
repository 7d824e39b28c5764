"""The renderer's preprocessed boxes from Python: a wrapped array written in
place is never rendered from stale preprocessing; a static volume reuses it
until touched."""
import numpy as np
import pytest

import spsw

SIZE = (96, 96)


def blob(shift=0):
    z, y, x = np.mgrid[0:40, 0:40, 0:40].astype(np.float32)
    r = np.sqrt((x - 20 - shift) ** 2 + (y - 20) ** 2 + (z - 20) ** 2)
    return np.clip(255 * (1 - r / 14), 0, 255).astype(np.uint8)


def fresh(a, cam, tf):
    with spsw.Renderer(tf) as r:
        return r.render(spsw.Volume(a.copy()), cam, size=SIZE)


def test_wrapped_array_written_in_place_is_seen():
    a = blob()
    v = spsw.Volume(a)
    assert not v.static
    tf = spsw.TransferFunction.for_volume(v)
    cam = spsw.Camera.orbit(30, 20)
    with spsw.Renderer(tf) as r:
        img0 = r.render(v, cam, size=SIZE)
        img0b = r.render(v, cam, size=SIZE)
        assert np.array_equal(img0, img0b)
        g = v.generation
        a[...] = blob(6)                     # the simulation's next step, in place
        img1 = r.render(v, cam, size=SIZE)
        assert v.generation != g
    assert not np.array_equal(img0, img1)
    assert np.array_equal(img1, fresh(a, cam, tf))


def test_static_volume_reuses_preprocessing_until_touched():
    a = blob()
    v = spsw.Volume(a)
    v.static = True
    tf = spsw.TransferFunction.for_volume(v)
    cam = spsw.Camera.orbit(30, 20)
    with spsw.Renderer(tf) as r:
        imgs = [r.render(v, cam, size=SIZE) for _ in range(4)]
        info = r.cache_info()
        assert info["builds"] >= 1 and info["hits"] >= 2 and info["bytes"] > 0
        assert all(np.array_equal(imgs[0], im) for im in imgs)
        a[...] = blob(6)
        v.touch()
        img1 = r.render(v, cam, size=SIZE)
    assert np.array_equal(img1, fresh(a, cam, tf))


def test_cache_limit():
    v = spsw.Volume(blob(), copy=True)
    assert v.static
    tf = spsw.TransferFunction.for_volume(v)
    cam = spsw.Camera.orbit(30, 20)
    with spsw.Renderer(tf) as r:
        r.cache_limit = 0
        assert r.cache_limit == 0
        a = [r.render(v, cam, size=SIZE) for _ in range(3)]
        info = r.cache_info()
        assert info["bytes"] == 0 and info["builds"] == 0 and info["slabbed"] == 3
        with pytest.raises(ValueError):
            r.cache_limit = -1
    assert np.array_equal(a[0], a[2])
