"""Views of an Image still show in Jupyter: a channel (img[..., 0]) as
gray, img[..., :3] as RGB, crops and strided views as they are."""

import numpy as np

import spsw
from pngdecode import decode as read_bytes


def _img():
    return spsw.render(spsw.synthetic("blobs", 24), spsw.Camera.orbit(30, 20), size=(20, 16),
                       background=(0.2, 0.4, 0.6, 0.5))


def test_views_display():
    img = _img()
    full = read_bytes(img._repr_png_())
    np.testing.assert_array_equal(full, img)
    red = read_bytes(img[..., 0]._repr_png_())
    assert red.shape == (16, 20, 4)
    for k in range(3):
        np.testing.assert_array_equal(red[..., k], img[..., 0])
    assert (red[..., 3] == 255).all()
    rgb = read_bytes(img[..., :3]._repr_png_())
    np.testing.assert_array_equal(rgb[..., :3], img[..., :3])
    assert (rgb[..., 3] == 255).all()
    ga = read_bytes(img[..., 2:]._repr_png_())               # blue and alpha: gray + alpha
    np.testing.assert_array_equal(ga[..., 0], img[..., 2])
    np.testing.assert_array_equal(ga[..., 3], img[..., 3])
    np.testing.assert_array_equal(read_bytes(img[2:9, ::3]._repr_png_()), img[2:9, ::3])
    np.testing.assert_array_equal(read_bytes(img[::-1]._repr_png_()), img[::-1])
    one = read_bytes(img[..., 1:2]._repr_png_())
    np.testing.assert_array_equal(one[..., 0], img[..., 1])


def test_what_cannot_display_falls_back_to_text():
    img = _img()
    assert img[0, 0]._repr_png_() is None                   # one pixel: 1-D
    assert img[:0]._repr_png_() is None                     # empty
    assert img.astype(np.float32)._repr_png_() is None      # not uint8
    assert repr(img[0, 0]).startswith("Image(")
