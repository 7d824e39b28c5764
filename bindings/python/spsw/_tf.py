"""How a sample gets its colour: :class:`TransferFunction` (``spsw_tf_t``),
:func:`default_tf_range` (what ``tf=None`` means) and the shading
parameters (:func:`shading_default`)."""

from ctypes import byref

import numpy as np

from . import _lib
from ._args import _float_n, _number, _posint
from ._handle import _Handle
from ._lib import core


def default_tf_range(volume):
    """The scalar range the CLI gives the default transfer function: 0..255
    for uint8 volumes, the data's min..max otherwise (widened when flat)."""
    if volume.dtype == np.uint8:
        return 0.0, 255.0
    lo, hi = volume.minmax()
    if not hi > lo:
        hi = lo + 1.0
    return lo, hi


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
    def for_volume(cls, volume):
        """What ``tf=None`` means: the default over :func:`default_tf_range`."""
        return cls.default(*default_tf_range(volume))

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
