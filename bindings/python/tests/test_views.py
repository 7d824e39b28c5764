"""Named views and --fit from Python and the CLI, on NIfTI files written
here with a non-trivial qform: a marker blob in the volume's
left-anterior-superior corner must appear in the screen quadrant that each
named view's convention puts it in (worked out by hand below, not by the
library).  Then Volume.from_nifti (path, and a nibabel image when nibabel is
importable), Volume.from_vti, fit, and the errors."""

import math

import numpy as np
import pytest

import spsw
from conftest import run_cli
from test_formats import write_nifti1

S = 64

# The marker sits at the patient's Left, Anterior, Superior.  A view's screen
# right is (view direction) x up (mirrored back for a left-handed file):
#   anterior  looks -A, up S, right = L  -> marker right, top
#   posterior looks +A, up S, right = R  -> left, top
#   left      looks +R, up S, right = P  -> (A) left, top
#   right     looks -R, up S, right = A  -> right, top
#   superior  looks -S, up A, right = R  -> (L) left, (A) top
#   inferior  looks +S, up A, right = L  -> right, top
EXPECT = {"anterior": (1, 1), "posterior": (-1, 1), "left": (-1, 1), "right": (1, 1),
          "superior": (-1, 1), "inferior": (1, 1)}


def quat_axes(b, c, d, qfac):
    """RAS+ direction of each array axis from NIfTI's quaternion (the
    standard's formula, written out here independently of the reader)."""
    a = math.sqrt(max(0.0, 1.0 - b * b - c * c - d * d))
    R = np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                  [2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)],
                  [2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b]])
    R[:, 2] *= qfac
    return R.T          # row i: array axis i


# (quaternion b, c, d, qfac): 90 degrees about S with qfac -1 (axes A, L, I:
# left-handed, the array is the anatomy's mirror image), and an oblique
# right-handed rotation (about 0.4 rad around a tilted axis)
QFORMS = {"ALI-lefthanded": (0.0, 0.0, math.sqrt(0.5), -1.0),
          "oblique": (0.1, -0.15, 0.12, 1.0)}


def marker_file(path, qform):
    """A (nz, ny, nx) = (20, 24, 32) uint8 NIfTI with a 5-voxel blob in the
    array corner nearest the LAS direction, for the qform given."""
    b, c, d, qfac = qform
    axes = quat_axes(b, c, d, qfac)
    las = np.array([-1.0, 1.0, 1.0])
    dims = (32, 24, 20)
    hi = [axes[i] @ las > 0 for i in range(3)]     # which end of each axis is towards LAS
    sl = [slice(n - 7, n - 2) if h else slice(2, 7) for n, h in zip(dims, hi)]
    arr = np.zeros(dims[::-1], np.uint8)
    arr[sl[2], sl[1], sl[0]] = 255
    write_nifti1(path, arr, 2, pixdim=(1.0, 1.25, 1.5), qform=(b, c, d, 5, -3, 2), qfac=qfac)
    return axes, arr


def marker_tf():
    return spsw.TransferFunction([(0, 0, 0, 0, 0), (100, 0, 0, 0, 0), (200, 1, 1, 1, 1),
                                  (255, 1, 1, 1, 1)], range=(0, 255), entries=256)


def centroid(img):
    ys, xs = np.nonzero(img[..., :3].astype(int).sum(-1) >= 30)
    assert xs.size, "the marker is not in the image"
    return xs.mean() + 0.5 - img.shape[1] / 2, img.shape[0] / 2 - (ys.mean() + 0.5)


def bbox(img):
    ys, xs = np.nonzero(img[..., :3].astype(int).sum(-1) >= 30)
    assert xs.size
    return xs.min(), xs.max(), ys.min(), ys.max()


@pytest.mark.parametrize("qname", sorted(QFORMS))
@pytest.mark.parametrize("ext", [".nii", ".nii.gz"])
def test_named_views_show_the_las_marker_where_the_convention_says(tmp_path, qname, ext):
    p = tmp_path / ("m" + ext)
    axes, _ = marker_file(p, QFORMS[qname])
    vol = spsw.Volume.from_nifti(p)
    np.testing.assert_allclose(np.array(vol.axes), axes, atol=1e-6)
    assert vol.origin == (5.0, -3.0, 2.0)
    tf = marker_tf()
    for name, (right, top) in EXPECT.items():
        for fov in (None, 30):
            img = spsw.render(vol, spsw.Camera.view(name, fov=fov, fit=False), tf=tf,
                              size=(S, S))
            dx, dy = centroid(img)
            assert dx * right > 3 and dy * top > 3, (
                "%s %s fov=%s: marker at (%+.1f, %+.1f) from the centre, want %s %s"
                % (qname, name, fov, dx, dy, "right" if right > 0 else "left",
                   "top" if top > 0 else "bottom"))
    tf.close()
    vol.close()


def test_cli_view_matches_python(tmp_path, render_bin):
    p = tmp_path / "m.nii"
    marker_file(p, QFORMS["ALI-lefthanded"])
    vol = spsw.read_volume(p)
    for name in ("anterior", "superior", "left", "+x", "-z"):
        for fit in (False, True):
            args = ["--volume", str(p), "--view", name, "--size", "%dx%d" % (S, S),
                    "--warp", "cpu"] + (["--fit"] if fit else [])
            cli = run_cli(render_bin, args, tmp_path / "c.png")
            py = spsw.render(vol, spsw.Camera.view(name, fit=fit), size=(S, S))
            np.testing.assert_array_equal(cli, py, err_msg="--view %s fit=%s" % (name, fit))
    # and the orientation shows through the CLI: anterior puts L on the right
    cli = run_cli(render_bin, ["--volume", str(p), "--view", "anterior", "--size", "%dx%d" % (S, S),
                               "--warp", "cpu", "--tf", str(_tf_file(tmp_path))], tmp_path / "a.png")
    dx, dy = centroid(cli)
    assert dx > 3 and dy > 3
    vol.close()


def _tf_file(tmp_path):
    f = tmp_path / "marker.tf"
    f.write_text("range 0 255\nentries 256\npoint 0 0 0 0 0\npoint 100 0 0 0 0\n"
                 "point 200 1 1 1 1\npoint 255 1 1 1 1\n")
    return f


def test_fit_fills_the_image(tmp_path):
    p = tmp_path / "m.nii"
    marker_file(p, QFORMS["oblique"])
    vol = spsw.Volume.from_nifti(p)
    tf = marker_tf()
    for name in ("anterior", "left", "superior", "+y"):
        for fov in (None, 25):
            plain = spsw.render(vol, spsw.Camera.view(name, fov=fov, fit=False), tf=tf,
                                size=(S, S))
            fitted = spsw.render(vol, spsw.Camera.view(name, fov=fov, fit=tf), tf=tf,
                                 size=(S, S))
            x0, x1, y0, y1 = bbox(plain)
            a0, a1, b0, b1 = bbox(fitted)
            assert (a1 - a0) > 2 * (x1 - x0) and (b1 - b0) > 2 * (y1 - y0), (name, fov)
            assert max(a1 - a0, b1 - b0) > 0.5 * S   # the box of an oblique blob is larger
            assert a0 >= 1 and b0 >= 1 and a1 <= S - 2 and b1 <= S - 2, (name, fov)
    # the default (fit=True) uses the default transfer function: the marker is
    # all 255, so it frames the same box
    d = spsw.render(vol, spsw.Camera.view("left"), tf=tf, size=(S, S))
    t = spsw.render(vol, spsw.Camera.view("left", fit=tf), tf=tf, size=(S, S))
    np.testing.assert_array_equal(d, t)
    # orbit cameras fit on request
    o = spsw.render(vol, spsw.Camera.orbit(30, 20, fit=tf), tf=tf, size=(S, S))
    u = spsw.render(vol, spsw.Camera.orbit(30, 20), tf=tf, size=(S, S))
    assert bbox(o)[1] - bbox(o)[0] > 2 * (bbox(u)[1] - bbox(u)[0])
    tf.close()
    vol.close()


def test_fit_with_nothing_visible_warns_and_frames_everything():
    vol = spsw.synthetic("sphere", 16)
    clear = spsw.TransferFunction([(0, 1, 1, 1, 0), (255, 1, 1, 1, 0)], range=(0, 255))
    with pytest.warns(UserWarning, match="no voxel visible"):
        a = spsw.render(vol, spsw.Camera.view("+x", fit=clear), size=(32, 32))
    b = spsw.render(vol, spsw.Camera.view("+x", fit=False), size=(32, 32))
    assert a.shape == b.shape
    clear.close()
    vol.close()


def test_axis_views_need_no_orientation():
    vol = spsw.synthetic("blobs", 32)
    a = spsw.render(vol, spsw.Camera.view("-y", fit=False), size=(32, 32), warp="cpu")
    b = spsw.render(vol, spsw.Camera.orbit(0, 0), size=(32, 32), warp="cpu")
    np.testing.assert_array_equal(a, b)
    assert spsw.Camera.view("x").params["name"] == "x"
    vol.close()


def test_up_superior_orbits_in_the_patients_frame(tmp_path, render_bin):
    p = tmp_path / "m.nii"
    marker_file(p, QFORMS["ALI-lefthanded"])
    vol = spsw.read_volume(p)
    for az, name in ((0, "anterior"), (90, "left"), (180, "posterior"), (270, "right")):
        a = spsw.render(vol, spsw.Camera.orbit(az, 0, up="superior"), size=(S, S))
        b = spsw.render(vol, spsw.Camera.view(name, fit=False), size=(S, S))
        np.testing.assert_array_equal(a, b, err_msg="azimuth %d is not %s" % (az, name))
    cli = run_cli(render_bin, ["--volume", str(p), "--up", "superior", "--azimuth", "40",
                               "--elevation", "25", "--size", "%dx%d" % (S, S), "--warp", "cpu"],
                  tmp_path / "u.png")
    py = spsw.render(vol, spsw.Camera.orbit(40, 25, up="superior"), size=(S, S))
    np.testing.assert_array_equal(cli, py)
    with pytest.raises(ValueError, match="needs the volume's anatomical"):
        spsw.render(spsw.synthetic("sphere", 16), spsw.Camera.orbit(up="superior"), size=(16, 16))
    with pytest.raises(ValueError, match="or superior"):
        spsw.Camera.orbit(up="inferior")
    vol.close()


def test_fit_against_dims_only():
    a = spsw.Camera.view("+x").struct((20, 30, 40), (32, 32))
    b = spsw.Camera.view("+x", fit=False).struct((20, 30, 40), (32, 32))
    assert bytes(a) == bytes(b)                       # the default frames the domain
    tf = spsw.TransferFunction.default(0, 255)
    with pytest.raises(ValueError, match="fit needs a spsw.Volume"):
        spsw.Camera.view("+x", fit=tf).struct((20, 30, 40), (32, 32))
    tf.close()


def test_view_errors():
    vol = spsw.synthetic("sphere", 16)
    with pytest.raises(ValueError, match="unknown view 'front'; the views are anterior"):
        spsw.Camera.view("front")
    with pytest.raises(TypeError):
        spsw.Camera.view(3)
    with pytest.raises(ValueError, match="needs the volume's anatomical"):
        spsw.render(vol, spsw.Camera.view("anterior"), size=(16, 16))
    with pytest.raises(ValueError, match="axes must be 3x3"):
        spsw.Camera.view("left", axes=[[1, 0, 0]])
    with pytest.raises(TypeError, match="fit must be"):
        spsw.Camera.view("left", fit="yes")
    with pytest.raises(spsw.Error):
        spsw.render(vol, spsw.Camera.view("left", axes=[[1, 0, 0], [1, 0, 0], [0, 0, 1]]),
                    size=(16, 16))
    # explicit axes on a plain array volume
    arr = np.ascontiguousarray(vol.array)
    v2 = spsw.Volume(arr, axes=np.eye(3))
    img = spsw.render(v2, spsw.Camera.view("anterior"), size=(16, 16))
    assert img.shape == (16, 16, 4)
    assert spsw.view_names()[:2] == ["anterior", "posterior"] and len(spsw.view_names()) == 12
    v2.close()
    vol.close()


def test_from_nifti_and_from_vti_errors_and_vti_origin(tmp_path):
    p = tmp_path / "v.vti"
    a = np.arange(7 * 5 * 6, dtype=np.int16).reshape(6, 5, 7)
    body = ('<DataArray type="Int16" Name="b" format="ascii">%s</DataArray>\n'
            % " ".join(str(v) for v in a.ravel()))
    head = ('<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
            'byte_order="LittleEndian">\n<ImageData WholeExtent="0 6 0 4 0 5" '
            'Origin="1 2 3" Spacing="1 2 3">\n<Piece Extent="0 6 0 4 0 5"><PointData>\n')
    p.write_text(head + body + "</PointData></Piece>\n</ImageData>\n</VTKFile>\n")
    v = spsw.Volume.from_vti(p)
    assert v.origin == (1.0, 2.0, 3.0) and v.axes is None and v.spacing == (1.0, 2.0, 3.0)
    np.testing.assert_array_equal(v.copy_region((0, 0, 0), v.dims), a)
    with pytest.raises(ValueError, match="not a NIfTI"):
        spsw.Volume.from_nifti(p)
    v.close()
    n = tmp_path / "m.nii"
    marker_file(n, QFORMS["oblique"])
    with pytest.raises(ValueError, match="not a .vti"):
        spsw.Volume.from_vti(n)
    with pytest.raises(TypeError, match="a path or a nibabel image"):
        spsw.Volume.from_nifti(42)


def test_from_nibabel_image_agrees_with_the_core_reader(tmp_path):
    nib = pytest.importorskip("nibabel")
    p = tmp_path / "m.nii.gz"
    marker_file(p, QFORMS["ALI-lefthanded"])
    ours = spsw.Volume.from_nifti(p)
    img = nib.load(str(p))
    theirs = spsw.Volume.from_nifti(img)
    np.testing.assert_allclose(np.array(theirs.axes), np.array(ours.axes), atol=1e-6)
    np.testing.assert_allclose(theirs.origin, ours.origin, atol=1e-6)
    np.testing.assert_allclose(theirs.spacing, ours.spacing, atol=1e-6)
    assert theirs.dims == ours.dims
    np.testing.assert_array_equal(theirs.copy_region((0, 0, 0), theirs.dims),
                                  ours.copy_region((0, 0, 0), ours.dims))
    for name in ("anterior", "inferior"):
        a = spsw.render(ours, spsw.Camera.view(name), size=(S, S))
        b = spsw.render(theirs, spsw.Camera.view(name), size=(S, S))
        np.testing.assert_array_equal(a, b)
    # neither qform nor sform: the identity, as the core's reader has it
    p2 = tmp_path / "plain.nii"
    write_nifti1(p2, np.zeros((6, 7, 8), np.uint8), 2, pixdim=(2.0, 3.0, 4.0))
    plain_ours, plain_theirs = spsw.Volume.from_nifti(p2), spsw.Volume.from_nifti(nib.load(str(p2)))
    assert plain_ours.file_info["orient_source"] == "pixdim"
    np.testing.assert_allclose(np.array(plain_theirs.axes), np.array(plain_ours.axes), atol=1e-12)
    assert plain_theirs.spacing == plain_ours.spacing == (2.0, 3.0, 4.0)
    plain_ours.close()
    plain_theirs.close()
    # a 4-D image gives its first volume; int64 becomes float32
    data = np.zeros((8, 7, 6, 2), np.int64)
    data[2, 3, 4, 0] = 9
    four = nib.Nifti1Image(data, np.diag([2.0, 1.0, 1.0, 1.0]), dtype=np.int64)
    v4 = spsw.Volume.from_nifti(four)
    assert v4.dims == (8, 7, 6) and v4.dtype == np.float32 and v4.spacing == (2.0, 1.0, 1.0)
    assert v4.copy_region((2, 3, 4), (3, 4, 5))[0, 0, 0] == 9
    for v in (ours, theirs, v4):
        v.close()


def test_readme_quick_start_runs(tmp_path, monkeypatch):
    """The README's Quick start blocks run as written, on a NIfTI file named
    as they name it (written here, with a qform)."""
    import os
    import re
    repo = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    with open(os.path.join(repo, "README.md")) as f:
        text = f.read()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 2, "the Quick start has a NIfTI and a numpy block"
    marker_file(tmp_path / "t1.nii.gz", QFORMS["ALI-lefthanded"])
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        assert len(code.strip().splitlines()) == 3
        exec(compile(code, "README.md", "exec"), {})
    import pngdecode
    for name in ("t1.png", "field.png"):
        img = pngdecode.read(str(tmp_path / name))
        assert np.count_nonzero(img[..., :3].astype(int).sum(-1) > 30) > 1000, name
