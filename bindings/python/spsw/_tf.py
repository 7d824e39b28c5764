"""How a sample gets its colour: :class:`TransferFunction` (``spsw_tf_t``),
its named colormaps and presets (:meth:`TransferFunction.preset`,
:func:`colormaps`, :func:`tf_presets`), :func:`default_tf_range` (what
``tf=None`` means) and the shading parameters (:func:`shading_default`)."""

import ctypes
from ctypes import byref

import numpy as np

from . import _lib
from ._args import _float_n, _number, _posint
from ._handle import _Handle
from ._lib import core
from ._volume import _finite_range


def _names(fn):
    arr = fn()
    out = []
    i = 0
    while arr[i] is not None:
        out.append(arr[i].decode("ascii"))
        i += 1
    return out


def colormaps():
    """The names of the library's colormaps (``spsw_tf_colormap_names``):
    ``['viridis', 'magma', 'inferno', 'plasma', 'gray', 'bone', 'cool-warm']``."""
    return _names(core.spsw_tf_colormap_names)


def tf_presets():
    """The names of the library's whole presets (``spsw_tf_preset_names``):
    ``['ct-bone', 'ct-soft-tissue', 'mri']`` (docs/TF.md gives their ranges)."""
    return _names(core.spsw_tf_preset_names)


_RANGE_MODES = {"robust": 0, "minmax": 1}   # spsw_range_mode_t


def default_tf_range(volume, mode="robust"):
    """The scalar range the CLI gives a transfer function without
    ``--range LO,HI`` (``spsw_volume_default_range``): ``mode="robust"``
    (the default, the CLI's ``--range robust``) is 0..255 for uint8 volumes,
    else the 0.5th..99.5th percentiles of the finite values (NaN and inf
    skipped; min..max when they coincide); ``"minmax"`` is the exact finite
    min..max for every dtype.  A flat range is widened to (v, v + max(1,
    |v| * 1e-6)).  Raises :class:`spsw.Error` (SPSW_ERANGE, "the volume has
    no finite value") when there is none."""
    if mode not in _RANGE_MODES:
        raise ValueError('mode must be "robust" or "minmax", got %r' % (mode,))
    return _finite_range(core.spsw_volume_default_range, "spsw_volume_default_range",
                         volume._handle(), _RANGE_MODES[mode])


def percentiles(volume, lo_pct, hi_pct):
    """(lo, hi): the lo_pct-th and hi_pct-th percentiles (0..100, nearest
    rank) of the finite values (``spsw_volume_percentiles``: lo at most and
    hi at least the exact percentile, values the array holds; exact for
    integer data, within 1e-7 relative otherwise; O(n), bounded memory)."""
    lo, hi = ctypes.c_double(), ctypes.c_double()
    core.spsw_volume_percentiles(volume._handle(), _number(lo_pct, "lo_pct"),
                                 _number(hi_pct, "hi_pct"), byref(lo), byref(hi))
    return lo.value, hi.value


class TransferFunction(_Handle):
    """A lookup table from scalar value to colour and opacity (``spsw_tf_t``).

    ``TransferFunction(points, range=None, entries=1024, gradient=None)``:
    ``points`` are control points ``(value, r, g, b, a)`` sorted by value
    (colour not premultiplied, all in [0, 1]), interpolated linearly and
    constant beyond the ends; ``range`` = (vmin, vmax) of the table (default:
    the first and last point's values); ``gradient`` = (g_lo, g_hi) scales
    opacity by a ramp of gradient magnitude.
    """

    _destroy = core.spsw_tf_destroy

    def __init__(self, points, range=None, entries=1024, gradient=None):
        pts = self._points(points)
        if range is None:
            lo, hi = float(pts[0, 0]), float(pts[-1, 0])
        else:
            lo, hi = _float_n(range, 2, "range")
        if not hi > lo:
            raise ValueError("the transfer function range needs vmax > vmin, got (%r, %r); "
                             "pass range=(vmin, vmax)" % (lo, hi))
        entries = _posint(entries, "entries", 2)
        ptr = _lib.TfP()
        core.spsw_tf_create(byref(ptr), entries, lo, hi, None)
        self._ptr = ptr
        self.set_points(pts)
        if gradient is not None:
            self.set_gradient_ramp(*gradient)

    @staticmethod
    def _points(points):
        try:
            pts = np.array(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("control points must be numbers (value, r, g, b, a)")
        if pts.ndim != 2 or pts.shape[1] != 5 or pts.shape[0] < 1:
            raise ValueError("control points must be a non-empty sequence of (value, r, g, b, a), "
                             "got shape %r" % (pts.shape,))
        if not np.all(np.isfinite(pts)):
            raise ValueError("control points must be finite")
        if np.any(np.diff(pts[:, 0]) < 0):
            raise ValueError("control points must be sorted by value")
        if np.any(pts[:, 1:] < 0) or np.any(pts[:, 1:] > 1):
            raise ValueError("control point colours and opacities must lie in [0, 1]")
        return pts

    @classmethod
    def _from_ptr(cls, ptr):
        self = cls.__new__(cls)
        self._ptr = ptr
        return self

    @classmethod
    def default(cls, vmin=0.0, vmax=255.0):
        """The CLI's default transfer function scaled to [vmin, vmax]."""
        vmin, vmax = _number(vmin, "vmin"), _number(vmax, "vmax")
        if not vmax > vmin:
            raise ValueError("vmax must be > vmin, got (%r, %r)" % (vmin, vmax))
        ptr = _lib.TfP()
        core.spsw_tf_create_default(byref(ptr), vmin, vmax, None)
        return cls._from_ptr(ptr)

    @classmethod
    def preset(cls, name, opacity=None, vmin=0.0, vmax=255.0, entries=256):
        """A transfer function from a named colormap or a whole preset
        (``spsw_tf_create_preset``; docs/TF.md shows each one).

        ``name`` is one of :func:`colormaps` (stretched over [vmin, vmax]),
        one of :func:`tf_presets` (``"ct-bone"``, ``"ct-soft-tissue"``: CT in
        Hounsfield units; ``"mri"``), or a colormap object such as a
        matplotlib ``Colormap``: anything callable that maps an array of
        positions in [0, 1] to an (n, 4) or (n, 3) array of RGB(A) in [0, 1];
        it is sampled at each table entry (its own alpha is ignored).

        ``opacity`` is a spec string, positions as fractions of the range:
        ``"linear"``, ``"sigmoid:CENTER,WIDTH"``, ``"ramp:LO,HI"``,
        ``"step:V"``, each optionally followed by ``"*AMAX"``; None means
        the preset's opacity, or linear for a colormap.  Unknown names and bad
        specs raise :class:`spsw.Error` (SPSW_EINVAL) whose message lists the
        known names or the forms.
        """
        vmin, vmax = _number(vmin, "vmin"), _number(vmax, "vmax")
        if not vmax > vmin:
            raise ValueError("vmax must be > vmin, got (%r, %r)" % (vmin, vmax))
        entries = _posint(entries, "entries", 2)
        if opacity is not None and not isinstance(opacity, str):
            raise TypeError("opacity must be a spec string such as 'sigmoid:0.5,0.1' or None, "
                            "got %r" % (opacity,))
        cmap = None
        if not isinstance(name, str):
            if not callable(name):
                raise TypeError("name must be a colormap or preset name (%s; %s) or a colormap "
                                "object such as matplotlib's, got %r"
                                % (", ".join(colormaps()), ", ".join(tf_presets()), name))
            cmap, name = name, "gray"
        ptr = _lib.TfP()
        err = _lib.errbuf()
        core.spsw_tf_create_preset(byref(ptr), name.encode("utf-8"),
                                   None if opacity is None else opacity.encode("utf-8"),
                                   vmin, vmax, entries, None, err, len(err))
        self = cls._from_ptr(ptr)
        if cmap is not None:
            t = self.table
            t[:, :3] = _sample_colormap(cmap, entries)
            self.set_table(t)
        return self

    @classmethod
    def for_volume(cls, volume, mode="robust"):
        """What ``tf=None`` means: the default over :func:`default_tf_range`
        (``mode="minmax"``: over the exact min..max)."""
        return cls.default(*default_tf_range(volume, mode))

    @classmethod
    def read(cls, path, vmin=0.0, vmax=255.0):
        """Read a transfer-function text file (see spsw_tf_read in spsw.h);
        (vmin, vmax) is the range when the file has no ``range`` line."""
        ptr = _lib.TfP()
        err = _lib.errbuf()
        core.spsw_tf_read(byref(ptr), _lib.as_bytes_path(path), _number(vmin, "vmin"),
                          _number(vmax, "vmax"), None, err, len(err))
        return cls._from_ptr(ptr)

    @classmethod
    def from_table(cls, table, range):
        """A table of (entries, 4) RGBA floats over range (vmin, vmax)."""
        t = np.ascontiguousarray(table, dtype=np.float32)
        if t.ndim != 2 or t.shape[1] != 4 or t.shape[0] < 2:
            raise ValueError("table must be shaped (entries >= 2, 4), got %r" % (t.shape,))
        lo, hi = _float_n(range, 2, "range")
        if not hi > lo:
            raise ValueError("range needs vmax > vmin, got (%r, %r)" % (lo, hi))
        ptr = _lib.TfP()
        core.spsw_tf_create(byref(ptr), t.shape[0], lo, hi, None)
        self = cls._from_ptr(ptr)
        self.set_table(t)
        return self

    def set_points(self, points):
        pts = self._points(points)
        arr = (_lib.TfPoint * len(pts))()
        for i, p in enumerate(pts):
            arr[i].value = p[0]
            arr[i].r, arr[i].g, arr[i].b, arr[i].a = p[1:]
        core.spsw_tf_set_points(self._handle(), arr, len(pts))

    def set_gradient_ramp(self, g_lo, g_hi):
        core.spsw_tf_set_gradient_ramp(self._handle(), _number(g_lo, "g_lo"),
                                       _number(g_hi, "g_hi"))

    def set_table(self, table):
        t = np.ascontiguousarray(table, dtype=np.float32)
        if t.ndim != 2 or t.shape[1] != 4:
            raise ValueError("table must be shaped (entries, 4), got %r" % (t.shape,))
        core.spsw_tf_set_table(self._handle(), t.ctypes.data_as(_lib._fltP), t.shape[0])

    def info(self):
        i = _lib.out_struct(_lib.TfInfo)
        core.spsw_tf_get_info(self._handle(), byref(i))
        return i

    # range, entries, gradient: one field each of spsw_tf_info_t, alike in
    # shape on purpose (`duplicates` pairs them).
    @property
    def range(self):
        i = self.info()
        return i.vmin, i.vmax

    @property
    def entries(self):
        return self.info().entries

    @property
    def gradient(self):
        i = self.info()
        return i.g_lo, i.g_hi

    @property
    def table(self):
        """A copy of the table, (entries, 4) float32 RGBA (not premultiplied)."""
        i = self.info()
        return np.ctypeslib.as_array(i.table, shape=(i.entries, 4)).copy()

    def __repr__(self):
        if self.closed:
            return "<spsw.TransferFunction closed>"
        return "<spsw.TransferFunction range=%r entries=%d>" % (self.range, self.entries)


def _sample_colormap(cmap, entries):
    """RGB of a colormap object at entries positions 0 .. 1, checked."""
    try:
        rgb = np.asarray(cmap(np.linspace(0.0, 1.0, entries)), dtype=np.float64)
    except Exception as e:  # what a foreign callable raises is its own
        raise TypeError("the colormap object could not be sampled: %s" % (e,))
    if rgb.ndim != 2 or rgb.shape[0] != entries or rgb.shape[1] not in (3, 4):
        raise ValueError("a colormap object must map n positions to (n, 3) or (n, 4) colours, "
                         "got shape %r" % (rgb.shape,))
    rgb = rgb[:, :3]
    if not np.all(np.isfinite(rgb)) or np.any(rgb < 0) or np.any(rgb > 1):
        raise ValueError("the colormap object gave colours outside [0, 1]")
    return rgb


def shading_default(enabled=True):
    """``spsw_shading_default`` as a :class:`spsw.Shading` struct."""
    s = _lib.Shading()
    core.spsw_shading_default(byref(s))
    if not enabled:
        s.enabled = 0
    return s


def _shading(s):
    """The ``shading=`` argument as a :class:`spsw.Shading` struct: True or
    None (the default Phong headlight), False (emission-absorption only) or
    a Shading struct, used as it is."""
    if s is True or s is None:
        return shading_default(True)
    if s is False:
        return shading_default(False)
    if isinstance(s, _lib.Shading):
        return s
    raise TypeError("shading must be True, False or a spsw.Shading, got %r" % (s,))
