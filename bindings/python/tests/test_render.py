"""Rendering from Python: parity with spsw-render, dtypes, strided arrays, images."""

import numpy as np
import pytest

import spsw
import pngdecode
from conftest import SIZE, assert_raw_parity, blob_array, run_cli

# (CLI options, the same as Python keywords)
CASES = [
    ([], {}),
    (["--azimuth", "75", "--elevation", "-30", "--parts", "3"],
     dict(camera=spsw.Camera.orbit(75, -30), parts=3)),
    (["--azimuth", "200", "--elevation", "35", "--perspective", "40", "--parts", "4"],
     dict(camera=spsw.Camera.orbit(200, 35, fov=40), parts=4)),
    (["--perspective", "30", "--distance", "400"],
     dict(camera=spsw.Camera.orbit(30, 20, distance=400, fov=30))),
    (["--up", "-y", "--azimuth", "20", "--elevation", "10", "--parts", "2"],
     dict(camera=spsw.Camera.orbit(20, 10, up="-y"), parts=2)),
    (["--up", "x", "--perspective", "45", "--zoom", "1.7"],
     dict(camera=spsw.Camera.orbit(up="x", fov=45, zoom=1.7))),
    (["--zoom", "2.5", "--up", "-y", "--parts", "3"],
     dict(camera=spsw.Camera.orbit(up="-y", zoom=2.5), parts=3)),
    (["--method", "raycast", "--parts", "2", "--step", "0.7"],
     dict(method="raycast", parts=2, step=0.7)),
    (["--no-shading", "--background", "0.2,0.3,0.4", "--ert", "0.95", "--threads", "2",
      "--parts", "5"],
     dict(shading=False, background=(0.2, 0.3, 0.4), ert=0.95, threads=2, parts=5)),
]


@pytest.mark.parametrize("cli,kw", CASES, ids=["default", "parts3", "persp", "distance",
                                                "up-y", "up-x-zoom", "zoom", "raycast",
                                                "noshade-bg-ert"])
def test_parity_with_cli_brainsmall(render_bin, brain_path, brain, tmp_path, cli, kw):
    ref = run_cli(render_bin, ["--volume", brain_path, "--size", "%dx%d" % SIZE,
                               "--warp", "cpu"] + cli, tmp_path / "cli.png")
    img = spsw.render(brain, size=SIZE, **kw)
    assert img.shape == (SIZE[1], SIZE[0], 4) and img.dtype == np.uint8
    assert ref.shape == img.shape
    assert np.array_equal(ref, img), "differs in %d pixels" % np.count_nonzero(
        np.any(ref != img, axis=2))
    assert np.count_nonzero(img[..., :3]) > 1000   # not a blank image


def test_parity_with_cli_synthetic_f32(render_bin, tmp_path):
    """marschner-lobb is float32: the default tf spans its min..max."""
    ref = run_cli(render_bin, ["--synthetic", "marschner-lobb", "--size", "96x80",
                               "--warp", "cpu", "--parts", "2"], tmp_path / "ml.png")
    v = spsw.synthetic("marschner-lobb")
    assert v.dtype == np.float32
    img = spsw.render(v, size=(96, 80), parts=2)
    assert np.array_equal(ref, img)


@pytest.mark.parametrize("dtype", ["u8", "u16", "f32"])
def test_numpy_volume_matches_cli_raw_file(render_bin, tmp_path, dtype):
    """A numpy array rendered from Python == the same bytes read by the CLI
    as a raw file with --dims x,y,z: the axis order (x = last axis) holds."""
    a8 = blob_array()
    a = {"u8": a8, "u16": a8.astype(np.uint16) * 200, "f32": a8.astype(np.float32) / 7.0}[dtype]
    raw, dims = assert_raw_parity(render_bin, tmp_path, a, dtype)
    # and the library reads the same voxels back
    rv = spsw.read_volume(raw, dims=dims, dtype=dtype)
    assert rv.shape == a.shape and rv.dtype == a.dtype
    assert np.array_equal(rv.array, a)


def test_three_dtypes_render_alike():
    """uint8, uint16 and float32 versions of one field look the same with the
    default transfer function over the data's exact min..max (0..255 for this
    uint8 field; the robust default range would take percentiles of the
    others)."""
    a8 = blob_array()
    assert a8.min() == 0 and a8.max() == 255
    imgs = {}
    for name, a in [("u8", a8), ("u16", a8.astype(np.uint16) * 257),
                    ("f32", a8.astype(np.float32) / 255.0)]:
        vol = spsw.Volume(a)
        assert vol.dtype == a.dtype
        tf = spsw.TransferFunction.for_volume(vol, "minmax")
        imgs[name] = spsw.render(vol, tf=tf, size=SIZE, parts=2).astype(int)
    lit = np.count_nonzero(imgs["u8"][..., :3].sum(axis=2) > 30)
    assert lit > 2000, "the test volume renders almost empty (%d lit pixels)" % lit
    for name in ("u16", "f32"):
        d = np.abs(imgs[name] - imgs["u8"])
        assert d.max() <= 3 and d.mean() < 0.05, (name, d.max(), d.mean())


def _strided_views():
    big = blob_array((50, 60, 70), seed=3)
    return {
        "slice-step": big[3:45:2, 5:55, 2:64:3],
        "reversed-x": big[:, :, ::-1],
        "reversed-all": big[::-1, ::-1, ::-1],
        "fortran": np.asfortranarray(big[:40]),
        "transposed": big.transpose(2, 1, 0)[:, 10:50, :],
        "halo-block": big[4:-4, 4:-4, 4:-4],
    }


@pytest.mark.parametrize("name", sorted(_strided_views()))
def test_strided_view_renders_like_contiguous_copy(name):
    view = _strided_views()[name]
    vol = spsw.Volume(view)
    assert not vol.copied
    d = vol.desc()
    assert d.data == view.ctypes.data          # no copy: the core reads the view itself
    assert tuple(d.strides) == tuple(reversed(view.strides))
    assert vol.array is view
    copy = np.ascontiguousarray(view)
    cam = spsw.Camera.orbit(35, 25, fov=30)
    a = spsw.render(vol, cam, size=SIZE, parts=3)
    b = spsw.render(spsw.Volume(copy), cam, size=SIZE, parts=3)
    assert np.array_equal(a, b)
    assert np.count_nonzero(a[..., :3]) > 500


def test_broadcast_array_is_copied_explicitly():
    base = blob_array()[0]
    bc = np.broadcast_to(base, (12,) + base.shape)
    vol = spsw.Volume(bc)
    assert vol.copied
    assert np.array_equal(vol.array, bc)
    img = spsw.render(vol, size=(64, 64))
    img2 = spsw.render(spsw.Volume(np.ascontiguousarray(bc)), size=(64, 64))
    assert np.array_equal(img, img2)


def test_volume_follows_array_changes_and_set_data():
    a = blob_array()
    vol = spsw.Volume(a)
    first = spsw.render(vol, size=(64, 64))
    a[:] = 0                                    # the core reads the array in place
    assert spsw.render(vol, size=(64, 64))[..., :3].max() == 0
    b = blob_array()
    vol.set_data(b)                             # next time step, same layout
    assert np.array_equal(spsw.render(vol, size=(64, 64)), first)
    with pytest.raises(ValueError):
        vol.set_data(b[:, :, :-1])
    with pytest.raises(TypeError):
        vol.set_data(b.astype(np.float32))


def test_volume_copy_true_owns_its_voxels():
    a = blob_array()
    vol = spsw.Volume(a, copy=True)
    first = spsw.render(vol, size=(64, 64))
    a[:] = 0
    assert np.array_equal(spsw.render(vol, size=(64, 64)), first)
    assert np.array_equal(vol.array, blob_array())


def test_volume_properties_and_region():
    a = blob_array()
    vol = spsw.Volume(a, spacing=(1.0, 1.5, 2.0))
    assert vol.dims == (56, 48, 40) and vol.shape == (40, 48, 56)
    assert vol.domain == vol.dims and vol.offset == (0, 0, 0)
    assert vol.spacing == (1.0, 1.5, 2.0)
    assert vol.minmax() == (float(a.min()), float(a.max()))
    r = vol.copy_region((3, 4, 5), (20, 30, 11))
    assert np.array_equal(r, a[5:11, 4:30, 3:20])


def test_spacing_matches_cli(render_bin, brain_path, brain, tmp_path):
    ref = run_cli(render_bin, ["--volume", brain_path, "--size", "%dx%d" % SIZE, "--warp",
                               "cpu", "--spacing", "1,1,1.5", "--parts", "2"],
                  tmp_path / "sp.png")
    v = spsw.read_volume(brain_path, spacing=(1, 1, 1.5))
    assert v.spacing == (1.0, 1.0, 1.5)
    assert np.array_equal(spsw.render(v, size=SIZE, parts=2), ref)
    # the same voxels wrapped from numpy with the same spacing
    w = spsw.Volume(brain.array, spacing=(1, 1, 1.5))
    assert np.array_equal(spsw.render(w, size=SIZE, parts=2), ref)


def test_explicit_transfer_function():
    a = blob_array()
    pts = [(0, 0, 0, 0, 0), (100, 1, 0.5, 0, 0.02), (255, 1, 1, 1, 0.6)]
    tf = spsw.TransferFunction(pts, entries=256)
    assert tf.range == (0.0, 255.0) and tf.entries == 256
    t = tf.table
    assert t.shape == (256, 4)
    assert np.allclose(t[0], [0, 0, 0, 0]) and np.allclose(t[-1], [1, 1, 1, 0.6])
    img = spsw.render(spsw.Volume(a), tf=tf, size=(64, 64))
    default = spsw.render(spsw.Volume(a), size=(64, 64))
    assert not np.array_equal(img, default)
    tf.set_gradient_ramp(0, 0)
    assert tf.gradient == (0.0, 0.0)
    with spsw.TransferFunction.from_table(t, (0, 255)) as same:
        assert np.array_equal(same.table, t)
        assert np.array_equal(spsw.render(spsw.Volume(a), tf=same, size=(64, 64)), img)


def test_tf_file_matches_cli(render_bin, brain_path, brain, tmp_path):
    path = tmp_path / "tf.txt"
    path.write_text("# test\nrange 0 255\npoint 0 0 0 0 0\npoint 80 0.9 0.6 0.3 0.05\n"
                    "point 255 1 1 1 0.8\n")
    ref = run_cli(render_bin, ["--volume", brain_path, "--size", "%dx%d" % SIZE, "--warp",
                               "cpu", "--tf", str(path)], tmp_path / "tf.png")
    with spsw.TransferFunction.read(path) as tf:
        assert np.array_equal(spsw.render(brain, tf=tf, size=SIZE), ref)


def test_look_at_camera():
    a = blob_array()
    vol = spsw.Volume(a)
    # an orbit at azimuth 0, elevation 0 looks from -y towards +y with +z up
    orbit = spsw.render(vol, spsw.Camera.orbit(0, 0), size=SIZE)
    look = spsw.render(vol, spsw.Camera.look_at(eye=(0, -500, 0)), size=SIZE)
    assert np.abs(orbit.astype(int) - look.astype(int)).max() <= 1
    persp = spsw.render(vol, spsw.Camera.look_at((0, -150, 20), fov=35), size=SIZE)
    assert np.count_nonzero(persp[..., :3]) > 500


def test_camera_from_struct():
    vol = spsw.Volume(blob_array())
    cam = spsw.Camera.orbit(80, -10, fov=25)
    c = cam.struct(vol, SIZE)
    assert isinstance(c, spsw.CameraStruct) and (c.width, c.height) == SIZE
    assert c.projection == 1 and c.fov_deg == 25
    again = spsw.Camera.from_struct(c)
    assert np.array_equal(spsw.render(vol, again, size=SIZE), spsw.render(vol, cam, size=SIZE))
    assert np.array_equal(spsw.render(vol, c, size=SIZE), spsw.render(vol, cam, size=SIZE))


def test_image_png_roundtrip(tmp_path):
    img = spsw.render(spsw.Volume(blob_array()), size=(80, 60), background=(0.1, 0.2, 0.3, 1))
    assert isinstance(img, spsw.Image) and img.shape == (60, 80, 4)
    assert img.stats["base_width"] > 0 and img.stats["parts"] == 1
    png = img._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert np.array_equal(pngdecode.decode(png), img)
    img.save(tmp_path / "x.png")
    assert np.array_equal(pngdecode.read(str(tmp_path / "x.png")), img)
    # a plain numpy array works too; non-images do not pretend
    assert np.array_equal(pngdecode.decode(spsw.encode_png(np.asarray(img)[::2])),
                          np.asarray(img)[::2])
    assert (img[..., 0] > 3)._repr_png_() is None


def test_png_decoder_filters():
    """The test decoder itself, on a PNG that uses all five filter types."""
    import zlib, struct
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (5, 7, 4), dtype=np.uint8)
    raw = bytearray()
    prev = np.zeros(7 * 4, dtype=np.int64)
    for y in range(5):
        line = a[y].reshape(-1).astype(np.int64)
        f = y % 5
        left = np.concatenate([np.zeros(4, np.int64), line[:-4]])
        upleft = np.concatenate([np.zeros(4, np.int64), prev[:-4]])
        if f == 0:
            enc = line
        elif f == 1:
            enc = line - left
        elif f == 2:
            enc = line - prev
        elif f == 3:
            enc = line - (left + prev) // 2
        else:
            pred = np.array([pngdecode._paeth(int(l), int(u), int(c))
                             for l, u, c in zip(left, prev, upleft)])
            enc = line - pred
        raw += bytes([f]) + bytes((enc & 255).astype(np.uint8))
        prev = line

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + \
            struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 7, 5, 8, 6, 0, 0, 0)) \
        + chunk(b"IDAT", zlib.compress(bytes(raw))) + chunk(b"IEND", b"")
    assert np.array_equal(pngdecode.decode(png), a)


def test_renderer_reuse_and_stats():
    vol = spsw.Volume(blob_array())
    with spsw.Renderer(threads=2) as r:
        a = r.render(vol, size=SIZE, parts=4)
        b = r.render(vol, size=SIZE, parts=4)
        assert np.array_equal(a, b)
        assert r.last_stats["parts"] == 4 and r.last_stats["total_ms"] >= 0
    assert r.closed
    with pytest.raises(ValueError, match="closed"):
        r.render(vol, size=SIZE)


def test_read_volume_raw_and_nrrd(tmp_path):
    a = blob_array().astype(np.uint16) * 100
    nz, ny, nx = a.shape
    be = tmp_path / "vol_be.raw"
    be.write_bytes(b"HDR!" + a.astype(">u2").tobytes())
    v = spsw.read_volume(be, dims=(nx, ny, nz), dtype=np.uint16, header_bytes=4,
                         big_endian=True, spacing=(1, 2, 3))
    assert v.dtype == np.uint16 and v.spacing == (1.0, 2.0, 3.0)
    assert np.array_equal(v.array, a)
    f = a.astype(np.float32) / 3.0
    nrrd = tmp_path / "vol.nrrd"
    nrrd.write_bytes(("NRRD0004\ntype: float\ndimension: 3\nsizes: %d %d %d\n"
                      "spacings: 0.5 0.5 1.25\nendian: little\nencoding: raw\n\n"
                      % (nx, ny, nz)).encode() + f.astype("<f4").tobytes())
    w = spsw.read_volume(nrrd)
    assert w.dtype == np.float32 and w.shape == f.shape
    assert np.array_equal(w.array, f)
    assert w.spacing == (0.5, 0.5, 1.25)
