"""NIfTI and VTK ImageData through spsw.read_volume: files written here with
numpy (NIfTI-1 int16 with scaling and a rotated qform, gzip; .vti ascii,
base64, appended raw with zlib) and read back exactly."""

import base64
import gzip
import struct
import zlib

import numpy as np
import pytest

import spsw


def write_nifti1(path, arr, datatype, pixdim=(1, 1, 1), slope=0.0, inter=0.0, qform=None,
                 qfac=1.0):
    nz, ny, nx = arr.shape
    h = bytearray(352)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, nx, ny, nz, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, arr.dtype.itemsize * 8)
    struct.pack_into("<8f", h, 76, qfac, *pixdim, 0, 0, 0, 0)
    struct.pack_into("<fff", h, 108, 352, slope, inter)
    if qform is not None:
        struct.pack_into("<hh", h, 252, 1, 0)
        struct.pack_into("<6f", h, 256, *qform)
    h[344:348] = b"n+1\0"
    data = bytes(h) + arr.astype(arr.dtype.newbyteorder("<")).tobytes()
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "wb") as f:
        f.write(data)


@pytest.fixture
def int16_volume():
    rng = np.random.default_rng(5)
    return rng.integers(-3000, 3000, size=(6, 5, 7)).astype(np.int16)


@pytest.mark.parametrize("name", ["v.nii", "v.nii.gz"])
def test_nifti_int16_scaled(tmp_path, int16_volume, name):
    p = tmp_path / name
    write_nifti1(p, int16_volume, 4, pixdim=(0.5, 1.0, 2.0), slope=0.25, inter=-3.0,
                 qform=(0, 0, np.sqrt(0.5), 1, 2, 3), qfac=-1)
    v = spsw.read_volume(p)
    assert v.dtype == np.float32
    assert v.dims == (7, 5, 6)
    assert v.spacing == (0.5, 1.0, 2.0)
    want = (int16_volume.astype(np.float64) * 0.25 - 3.0).astype(np.float32)
    np.testing.assert_array_equal(v.copy_region((0, 0, 0), v.dims), want)
    fi = v.file_info
    assert fi["format"] == "nifti-1" and fi["file_type"] == "int16"
    assert fi["scaled"] and fi["scl_slope"] == 0.25 and fi["scl_inter"] == -3.0
    assert fi["orient_source"] == "qform" and fi["axcodes"] == "ALI"
    assert fi["origin"] == (1.0, 2.0, 3.0)
    v.close()


def test_nifti_u8_stays_u8_and_renders(tmp_path):
    z, y, x = np.mgrid[0:24, 0:24, 0:24]
    a = (255 * (np.sqrt((x - 12.0) ** 2 + (y - 12.0) ** 2 + (z - 12.0) ** 2) < 8)).astype(np.uint8)
    p = tmp_path / "ball.nii"
    write_nifti1(p, a, 2)
    v = spsw.read_volume(p)
    assert v.dtype == np.uint8 and v.file_info["orient_source"] == "pixdim"
    img = spsw.render(v, spsw.Camera.orbit(30, 20), size=(64, 64))
    assert img.shape == (64, 64, 4) and img[..., :3].max() > 0
    v.close()


def test_missing_niigz_not_found(tmp_path):
    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(tmp_path / "nope.nii.gz")
    assert e.value.name == "SPSW_EIO" and "not found" in str(e.value)


def _vti(body_arrays, appended=None, compressor=False):
    head = ('<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
            'byte_order="LittleEndian" header_type="UInt64"%s>\n'
            % (' compressor="vtkZLibDataCompressor"' if compressor else ""))
    img = ('<ImageData WholeExtent="0 6 0 4 0 5" Origin="0 0 0" Spacing="1 2 3">\n'
           '<Piece Extent="0 6 0 4 0 5"><PointData Scalars="b">\n%s</PointData></Piece>\n'
           '</ImageData>\n' % body_arrays)
    out = (head + img).encode()
    if appended is not None:
        out += b'<AppendedData encoding="raw">_' + appended + b"\n</AppendedData>\n"
    return out + b"</VTKFile>\n"


def test_vti_formats(tmp_path, int16_volume):
    a = int16_volume
    asc = " ".join(str(int(x)) for x in a.ravel())
    raw = a.astype("<i2").tobytes()
    comp = zlib.compress(raw)
    # with a compressor every binary array is compressed; VTK base64-encodes
    # the block header and the blocks separately
    b64 = (base64.b64encode(struct.pack("<4Q", 1, len(raw), len(raw), len(comp))).decode() +
           base64.b64encode(comp).decode())
    appended = struct.pack("<4Q", 1, len(raw), len(raw), len(comp)) + comp
    arrays = ('<DataArray type="Int16" Name="a" format="ascii">%s</DataArray>\n'
              '<DataArray type="Int16" Name="b" format="binary">%s</DataArray>\n'
              '<DataArray type="Int16" Name="c" format="appended" offset="0"/>\n' % (asc, b64))
    p = tmp_path / "v.vti"
    p.write_bytes(_vti(arrays, appended, compressor=True))
    want = a.astype(np.float32)
    for name in (None, "a", "b", "c"):
        v = spsw.read_volume(p, array=name)
        assert v.file_info["array"] == (name or "b")      # default: the active Scalars
        assert v.spacing == (1.0, 2.0, 3.0)
        np.testing.assert_array_equal(v.copy_region((0, 0, 0), v.dims), want)
        v.close()
    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(p, array="zz")
    assert "zz" in str(e.value)
    with pytest.raises(spsw.Error) as e:
        spsw.read_volume(p, max_bytes=100)
    assert e.value.name == "SPSW_ERANGE"


def test_info_cli(tmp_path, render_bin, int16_volume):
    import subprocess
    p = tmp_path / "v.nii.gz"
    write_nifti1(p, int16_volume, 4, slope=2.0, qform=(0, 0, 0, 0, 0, 0))
    r = subprocess.run([render_bin, "--info", str(p)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "int16 in the file, f32 in the volume" in r.stdout
    assert "RAS+ axis codes RAS" in r.stdout and "NaN count:   0" in r.stdout
    lo, hi = int16_volume.min() * 2.0, int16_volume.max() * 2.0
    assert "value range: %.9g .. %.9g" % (lo, hi) in r.stdout
    rlo, rhi = spsw.default_tf_range(spsw.read_volume(p))
    assert "tf range:    %.9g .. %.9g (--range robust" % (rlo, rhi) in r.stdout
    r = subprocess.run([render_bin, "--info", str(tmp_path / "x.nii.gz")], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "not found" in r.stderr


def test_read_region(tmp_path, int16_volume):
    """read_volume(region=...): the box of the file, equal to the box cut out
    of the full read, at its offset in the file's domain (raw, NRRD gzip,
    NIfTI); a box outside the file and .vti refused."""
    a = int16_volume                                   # (z, y, x)
    nz, ny, nx = a.shape
    raw = tmp_path / "v.raw"
    raw.write_bytes(b"\0" * 16 + a.astype("<i2").tobytes())
    nrrd = tmp_path / "v.nrrd"
    nrrd.write_bytes(("NRRD0004\ntype: short\ndimension: 3\nsizes: %d %d %d\nendian: little\n"
                      "encoding: gzip\n\n" % (nx, ny, nz)).encode() + gzip.compress(a.astype("<i2").tobytes()))
    nii = tmp_path / "v.nii.gz"
    write_nifti1(nii, a, 4, slope=2.0, inter=-1.0)
    raw_kw = dict(dims=(nx, ny, nz), dtype="i16", header_bytes=16)
    for path, kw in ((raw, raw_kw), (nrrd, {}), (nii, {})):
        full = spsw.read_volume(path, **kw)
        for lo, hi in (((0, 0, 0), (nx, ny, nz)), ((1, 2, 0), (nx - 1, ny, 2)),
                       ((nx - 1, 0, nz - 1), (nx, ny, nz))):
            part = spsw.read_volume(path, region=spsw.Box(lo, hi), **kw)
            assert part.offset == lo and part.dims == tuple(h - l for l, h in zip(lo, hi))
            assert part.domain == full.dims and part.dtype == full.dtype
            sl = tuple(slice(lo[k], hi[k]) for k in (2, 1, 0))
            assert np.array_equal(part.array, full.array[sl])
            assert part.file_info["dims"] == full.file_info["dims"]
        with pytest.raises(spsw.Error, match="outside"):
            spsw.read_volume(path, region=((0, 0, 0), (nx + 1, ny, nz)), **kw)
    with pytest.raises(TypeError):
        spsw.read_volume(raw, region=5, **raw_kw)
