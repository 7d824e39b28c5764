"""Named colormaps and opacity presets from Python (TransferFunction.preset,
spsw.colormaps, spsw.tf_presets): every name, the colormaps against
matplotlib's published tables (within 1 level in 8 bits), a matplotlib
colormap object sampled, the refusals, and parity with spsw-render."""

import numpy as np
import pytest

import spsw
from conftest import run_cli

COLORMAPS = ["viridis", "magma", "inferno", "plasma", "gray", "bone", "cool-warm"]
PRESETS = ["ct-bone", "ct-soft-tissue", "mri"]
#: our name -> matplotlib's
MPL_NAMES = {"cool-warm": "coolwarm"}


def test_names():
    assert spsw.colormaps() == COLORMAPS
    assert spsw.tf_presets() == PRESETS


@pytest.mark.parametrize("name", COLORMAPS + PRESETS)
def test_every_name(name):
    lo, hi = (-1024.0, 3071.0) if name.startswith("ct-") else (0.0, 255.0)
    with spsw.TransferFunction.preset(name, vmin=lo, vmax=hi) as tf:
        t = tf.table
        assert t.shape == (256, 4) and tf.range == (lo, hi)
        assert np.all((t >= 0) & (t <= 1))
        assert np.all(np.diff(t[:, 3]) >= 0)       # the default opacities rise
        assert t[-1, 3] > 0.1


@pytest.mark.parametrize("name", COLORMAPS)
def test_colormap_matches_matplotlib(name):
    """Every one of the 256 entries of matplotlib's table within 1 level."""
    mpl = pytest.importorskip("matplotlib")
    ref = np.asarray(mpl.colormaps[MPL_NAMES.get(name, name)](np.arange(256)))[:, :3]
    with spsw.TransferFunction.preset(name, vmin=0, vmax=1, entries=256) as tf:
        ours = tf.table[:, :3]
    diff = np.abs(np.round(ours * 255) - np.round(ref * 255)).max()
    assert diff <= 1, "%s: %d levels off matplotlib's table" % (name, diff)


def test_matplotlib_object():
    mpl = pytest.importorskip("matplotlib")
    cm = mpl.colormaps["twilight"]
    with spsw.TransferFunction.preset(cm, "step:0.5", vmin=10, vmax=20, entries=101) as tf:
        t = tf.table
    want = np.asarray(cm(np.linspace(0, 1, 101)))[:, :3]
    assert np.allclose(t[:, :3], want, atol=1e-6)
    assert np.all(t[:50, 3] == 0) and np.all(t[50:, 3] == 1)
    # the default opacity of an object is linear
    with spsw.TransferFunction.preset(cm, entries=11) as tf:
        assert np.allclose(tf.table[:, 3], np.linspace(0, 1, 11), atol=1e-6)


def test_plain_callable_colormap():
    """Anything mapping positions to (n, 3) works, with no matplotlib."""
    red = lambda x: np.stack([x, np.zeros_like(x), 1 - x], axis=1)  # noqa: E731
    with spsw.TransferFunction.preset(red, "ramp:0.2,0.6", vmin=0, vmax=1, entries=11) as tf:
        t = tf.table
    assert np.allclose(t[:, 0], np.linspace(0, 1, 11), atol=1e-6)
    assert np.allclose(t[:, 3], np.clip((np.linspace(0, 1, 11) - 0.2) / 0.4, 0, 1), atol=1e-6)


def test_opacity_shapes():
    def alpha(spec):
        with spsw.TransferFunction.preset("gray", spec, vmin=-100, vmax=100, entries=201) as tf:
            return tf.table[:, 3].astype(np.float64)
    a = alpha("sigmoid:0.5,0.1")
    assert a[100] == pytest.approx(0.5, abs=1e-6)
    assert a[120] == pytest.approx(1 / (1 + np.exp(-1)), abs=1e-6)
    a = alpha("ramp:0.25,0.75*0.5")
    assert a[50] == 0 and a[100] == pytest.approx(0.25, abs=1e-6) and a[150] == pytest.approx(0.5)
    a = alpha("step:0.5")
    assert a[99] == 0 and a[100] == 1
    assert alpha("linear")[50] == pytest.approx(0.25, abs=1e-6)


@pytest.mark.parametrize("name,opacity,what", [
    ("jet", None, "the colormaps are viridis, magma, inferno, plasma, gray, bone, cool-warm; "
                  "the presets are ct-bone, ct-soft-tissue, mri"),
    ("viridis", "sigmoid:0.5", "wrong number of values"),
    ("viridis", "ramp:0.7,0.3", "LO < HI"),
    ("viridis", "step:3", "fractions of the range"),
    ("viridis", "cubic", "the opacity specs are linear, sigmoid:CENTER,WIDTH, ramp:LO,HI, step:V"),
])
def test_refused(name, opacity, what):
    with pytest.raises(spsw.Error) as e:
        spsw.TransferFunction.preset(name, opacity)
    assert e.value.name == "SPSW_EINVAL" and what in str(e.value)


def test_refused_arguments():
    with pytest.raises(ValueError):
        spsw.TransferFunction.preset("viridis", vmin=1, vmax=1)
    with pytest.raises(TypeError):
        spsw.TransferFunction.preset(3)
    with pytest.raises(TypeError):
        spsw.TransferFunction.preset("viridis", opacity=0.5)
    with pytest.raises(ValueError):
        spsw.TransferFunction.preset("viridis", entries=1)
    with pytest.raises(spsw.Error) as e:
        spsw.TransferFunction.preset("viridis", entries=(1 << 20) + 1)
    assert e.value.name == "SPSW_ERANGE"
    with pytest.raises(ValueError):
        spsw.TransferFunction.preset(lambda x: np.ones((len(x), 2)))
    with pytest.raises(ValueError):
        spsw.TransferFunction.preset(lambda x: 2 * np.ones((len(x), 3)))


def test_parity_with_cli(render_bin, tmp_path):
    """--colormap/--opacity and --tf preset: are TransferFunction.preset over
    the CLI's range (0..255 for u8) and its 1024 entries."""
    v = spsw.synthetic("blobs", 32)
    for cli, args in [(["--colormap", "magma", "--opacity", "sigmoid:0.4,0.1"], ("magma", "sigmoid:0.4,0.1")),
                      (["--tf", "preset:mri"], ("mri", None))]:
        ref = run_cli(render_bin, ["--synthetic", "blobs:32", "--size", "48x40", "--warp", "cpu",
                                   "--parts", "3"] + cli, tmp_path / "p.png")
        with spsw.TransferFunction.preset(args[0], args[1], 0, 255, entries=1024) as tf:
            img = spsw.render(v, tf=tf, size=(48, 40), parts=3)
        assert np.array_equal(ref, img), cli
        assert np.count_nonzero(img[..., :3]) > 100
