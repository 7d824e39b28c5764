"""The robust default value range (spsw_volume_default_range): percentiles
against numpy's, a far outlier no longer squeezes the transfer function,
and the CLI's --range robust|minmax|LO,HI gives Python's pixels."""

import numpy as np
import pytest

import spsw
from conftest import SIZE, blob_array, run_cli


def _field(outlier=True):
    a = blob_array().astype(np.float32) / 255.0        # values in [0, 1]
    if outlier:
        a[3, 4, 5] = 1e6                              # one hot voxel
        a[7, 8, 9] = np.nan
    return a


def _lower_rank(x, p):
    """numpy's nearest-rank percentile (the value with ceil(p n) values at or below)."""
    s = np.sort(x[np.isfinite(x)].astype(np.float64))
    k = int(np.clip(np.ceil(p / 100.0 * s.size), 1, s.size))
    return s[k - 1]


@pytest.mark.parametrize("dt", [np.int16, np.uint16, np.float32, np.float64, np.int32])
def test_percentiles_against_numpy(dt):
    rng = np.random.default_rng(7)
    a = (rng.standard_normal((21, 19, 17)) * 300).astype(dt if dt != np.uint16 else np.int64)
    if dt == np.uint16:
        a = np.abs(a).astype(np.uint16)
    a = a.astype(dt)
    vol = spsw.Volume(a)
    for p0, p1 in ((0.5, 99.5), (0, 100), (5, 95), (50, 50)):
        lo, hi = spsw.percentiles(vol, p0, p1)
        w0, w1 = _lower_rank(a, p0), _lower_rank(a, p1)
        tol = 0 if np.issubdtype(dt, np.integer) else 1e-7
        assert lo <= w0 and w0 - lo <= tol * abs(w0), (dt, p0, lo, w0)
        assert hi >= w1 and hi - w1 <= tol * abs(w1), (dt, p1, hi, w1)
    vol.close()


def test_default_range_is_robust_and_minmax_on_request():
    a = _field()
    vol = spsw.Volume(a)
    lo, hi = spsw.default_tf_range(vol)
    assert (lo, hi) == spsw.percentiles(vol, 0.5, 99.5)
    assert hi < 1.0 < 1e6                              # the hot voxel is out
    assert spsw.default_tf_range(vol, "minmax") == (0.0, 1e6) == vol.minmax()
    u8 = spsw.Volume(blob_array() // 2 + 10)
    assert spsw.default_tf_range(u8) == (0.0, 255.0)   # 8-bit data: the type's range
    assert spsw.default_tf_range(u8, "minmax") == u8.minmax()
    with pytest.raises(ValueError, match="robust"):
        spsw.default_tf_range(vol, "median")
    # the image shows the field instead of (nearly) nothing
    robust = spsw.render(vol, size=SIZE)
    squeezed = spsw.render(vol, tf=spsw.TransferFunction.for_volume(vol, "minmax"), size=SIZE)
    lit = lambda img: np.count_nonzero(img[..., :3].astype(int).sum(-1) > 30)  # noqa: E731
    assert lit(robust) > 2000 and lit(robust) > 20 * max(lit(squeezed), 1)
    for v in (vol, u8):
        v.close()


def test_cli_range_options_match_python(tmp_path, render_bin):
    a = _field()
    raw = tmp_path / "f.raw"
    a.tofile(str(raw))
    nz, ny, nx = a.shape
    base = ["--volume", str(raw), "--dims", "%d,%d,%d" % (nx, ny, nz), "--dtype", "f32",
            "--size", "%dx%d" % SIZE, "--warp", "cpu"]
    vol = spsw.Volume(a)
    cases = [([], spsw.TransferFunction.for_volume(vol)),
             (["--range", "robust"], spsw.TransferFunction.for_volume(vol)),
             (["--range", "minmax"], spsw.TransferFunction.for_volume(vol, "minmax")),
             (["--range", "0.1,0.8"], spsw.TransferFunction.default(0.1, 0.8))]
    for extra, tf in cases:
        cli = run_cli(render_bin, base + extra, tmp_path / "c.png")
        py = spsw.render(vol, tf=tf, size=SIZE)
        np.testing.assert_array_equal(cli, py, err_msg=" ".join(extra))
    # a colormap spans the range too
    cli = run_cli(render_bin, base + ["--colormap", "viridis", "--range", "minmax"], tmp_path / "v.png")
    lo, hi = vol.minmax()
    py = spsw.render(vol, tf=spsw.TransferFunction.preset("viridis", vmin=lo, vmax=hi), size=SIZE)
    np.testing.assert_array_equal(cli, py)
    vol.close()


@pytest.mark.parametrize("bad", ["auto", "3,1", "1", "a,b"])
def test_cli_bad_range(tmp_path, render_bin, bad):
    import subprocess
    p = subprocess.run([render_bin, "--synthetic", "sphere:16", "--range", bad, "--out",
                        str(tmp_path / "x.png")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "bad value '%s' for --range: robust, minmax, or LO,HI with HI > LO" % bad in p.stderr
