"""Every native dtype from Python: wrapped without a copy, rendered exactly
like a float32 array of the same (loaded) values, read back natively, and
NaN/inf handled (transparent; an all-NaN volume is refused with a clear
message when a range is needed)."""

import numpy as np
import pytest

import spsw
from conftest import SIZE, assert_raw_parity, blob_array

A8 = None


def _a8():
    global A8
    if A8 is None:
        A8 = blob_array()
    return A8


# dtype -> the values stored (from the uint8 blob field s)
MAPS = {
    "u8": lambda s: s.astype(np.uint8),
    "i8": lambda s: (s.astype(np.int16) - 128).astype(np.int8),
    "u16": lambda s: s.astype(np.uint16) * 257,
    "i16": lambda s: ((s.astype(np.int32) - 128) * 129).astype(np.int16),
    "u32": lambda s: s.astype(np.uint32) * np.uint32(16777259),        # beyond 2^24
    "i32": lambda s: ((s.astype(np.int64) - 128) * 1000003).astype(np.int32),
    "f32": lambda s: (s / 7.0).astype(np.float32),
    "f64": lambda s: s / 7.0 + 1e-12 * s,                               # not a float
}
NP = {"u8": np.uint8, "i8": np.int8, "u16": np.uint16, "i16": np.int16, "u32": np.uint32,
      "i32": np.int32, "f32": np.float32, "f64": np.float64}


@pytest.mark.parametrize("name", sorted(MAPS))
def test_dtype_wrapped_in_place_and_renders_as_float32(name):
    a = MAPS[name](_a8())
    assert a.dtype == NP[name]
    vol = spsw.Volume(a)
    assert not vol.copied and vol.dtype == a.dtype
    assert np.shares_memory(vol.array, a)                 # no copy: the core reads a in place
    lo, hi = vol.minmax()
    assert (lo, hi) == (float(a.min()), float(a.max()))   # exact, in double
    ref = spsw.Volume(a.astype(np.float32))               # the values as the renderer loads them
    tf = spsw.TransferFunction.default(*spsw.default_tf_range(ref))
    for method in ("shearwarp", "raycast"):
        for cam in (spsw.Camera.orbit(50, 20), spsw.Camera.orbit(200, -30, fov=40)):
            for parts in (1, 3):
                img = spsw.render(vol, cam, tf=tf, size=SIZE, parts=parts, method=method)
                want = spsw.render(ref, cam, tf=tf, size=SIZE, parts=parts, method=method)
                assert np.array_equal(img, want), (name, method, parts)
    # a strided view (reversed x, every other z) is borrowed too
    v = a[::2, :, ::-1]
    sv = spsw.Volume(v)
    assert not sv.copied and np.shares_memory(sv.array, a)
    assert np.array_equal(spsw.render(sv, tf=tf, size=SIZE, parts=2),
                          spsw.render(spsw.Volume(np.ascontiguousarray(v)), tf=tf, size=SIZE, parts=2))


def test_float64_field_in_place_sees_writes():
    """numpy's default dtype: a simulation's float64 field rendered in place;
    a write into the array shows in the next render."""
    z, y, x = np.mgrid[0:32, 0:32, 0:32]
    f = np.exp(-((x - 16.0) ** 2 + (y - 16.0) ** 2 + (z - 16.0) ** 2) / 60.0)
    assert f.dtype == np.float64
    vol = spsw.Volume(f)
    assert not vol.copied
    tf = spsw.TransferFunction.default(0.0, 1.0)
    a = spsw.render(vol, tf=tf, size=(64, 64))
    f[:] = 0.0
    b = spsw.render(vol, tf=tf, size=(64, 64))
    assert a[..., :3].sum() > 0 and b[..., :3].sum() == 0


@pytest.mark.parametrize("name", ["i8", "i16", "u32", "i32", "f64"])
def test_cli_parity_and_read_volume_native(render_bin, tmp_path, name):
    """The same bytes as a raw file: spsw-render --dtype NAME renders what
    Python renders, and read_volume returns the dtype natively."""
    a = MAPS[name](_a8())
    raw, dims = assert_raw_parity(render_bin, tmp_path, a, name)
    for dt in (name, NP[name]):
        rv = spsw.read_volume(raw, dims=dims, dtype=dt)
        assert rv.dtype == a.dtype and np.array_equal(rv.array, a)
        assert rv.file_info["dtype"] == a.dtype


def test_read_volume_native_nrrd(tmp_path):
    a = MAPS["i16"](_a8())
    nz, ny, nx = a.shape
    for typ, arr in (("short", a), ("double", a / 3.0), ("int", a.astype(np.int32) * 70000),
                     ("uint", a.astype(np.int64).astype(np.uint32) + 40000),
                     ("signed char", (a // 257).astype(np.int8))):
        for endian, code in (("little", "<"), ("big", ">")):
            p = tmp_path / "v.nrrd"
            p.write_bytes(("NRRD0004\ntype: %s\ndimension: 3\nsizes: %d %d %d\nendian: %s\n"
                           "encoding: raw\n\n" % (typ, nx, ny, nz, endian)).encode()
                          + arr.astype(arr.dtype.newbyteorder(code)).tobytes())
            v = spsw.read_volume(p)
            assert v.dtype == arr.dtype, typ
            assert np.array_equal(v.array, arr), typ


def test_nan_and_inf_are_transparent():
    a = _a8().astype(np.float64)
    clean = spsw.Volume(a.copy())
    tf = spsw.TransferFunction.default(*clean.minmax())
    bad = a.copy()
    flat = bad.reshape(-1)
    flat[::11] = np.nan
    flat[5::23] = np.inf
    flat[7::29] = -np.inf
    vol = spsw.Volume(bad)
    assert vol.minmax() == (float(a.reshape(-1)[np.isfinite(flat)].min()),
                            float(a.reshape(-1)[np.isfinite(flat)].max()))
    for method in ("shearwarp", "raycast"):
        img = spsw.render(vol, tf=tf, size=SIZE, parts=3, method=method, background=(0, 0, 0, 0))
        ref = spsw.render(clean, tf=tf, size=SIZE, parts=3, method=method, background=(0, 0, 0, 0))
        assert img[..., 3].sum() > 0
        assert (img[..., 3].astype(int) <= ref[..., 3].astype(int) + 1).all()  # never more opaque
    # an all-NaN (or all-inf) volume renders nothing under any tf
    empty = spsw.Volume(np.full((8, 8, 8), np.nan, np.float32))
    opaque = spsw.TransferFunction([(0, 1, 1, 1, 0.8), (1, 1, 1, 1, 0.8)])
    img = spsw.render(empty, tf=opaque, size=(32, 32), background=(0, 0, 0, 0))
    assert img.sum() == 0


def test_all_nan_volume_has_no_range():
    for dt in (np.float32, np.float64):
        vol = spsw.Volume(np.full((8, 8, 8), np.nan, dt))
        with pytest.raises(spsw.Error, match="the volume has no finite value"):
            vol.minmax()
        with pytest.raises(spsw.Error, match="the volume has no finite value"):
            spsw.default_tf_range(vol)
        with pytest.raises(spsw.Error, match="the volume has no finite value"):
            spsw.render(vol, size=(16, 16))              # tf=None needs the data's range
