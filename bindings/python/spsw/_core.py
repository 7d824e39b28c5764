"""Python classes over the spsw core (include/spsw.h).

Axis order: like the C API, everything that names axes -- dims, domain,
offset, spacing, box corners -- is (x, y, z).  Only numpy shapes are
(nz, ny, nx): a volume array ``a`` has ``a[z, y, x]`` with x the last axis.
``Box.slices`` gives the numpy index of a box.
"""

import ctypes
import math
from ctypes import byref, c_double, c_float, c_int, c_size_t

import numpy as np

from . import _lib
from ._lib import core

_DTYPES = {
    np.dtype(np.uint8): _lib.SPSW_U8,
    np.dtype(np.uint16): _lib.SPSW_U16,
    np.dtype(np.float32): _lib.SPSW_F32,
}
_NP_DTYPE = {v: k for k, v in _DTYPES.items()}
_DTYPE_NAMES = {"u8": _lib.SPSW_U8, "uint8": _lib.SPSW_U8, "u16": _lib.SPSW_U16,
                "uint16": _lib.SPSW_U16, "f32": _lib.SPSW_F32, "float32": _lib.SPSW_F32}
_METHODS = {"shearwarp": _lib.SPSW_SHEARWARP, "raycast": _lib.SPSW_RAYCAST}
_UP_AXES = {"x": 0, "y": 1, "z": 2, "+x": 0, "+y": 1, "+z": 2, "-x": 3, "-y": 4, "-z": 5}


# --------------------------------------------------------------------------- helpers
def _int3(v, what, minimum=None):
    try:
        t = tuple(v)
    except TypeError:
        raise TypeError("%s must be a sequence of 3 integers (x, y, z), got %r" % (what, v))
    if len(t) != 3:
        raise ValueError("%s must have 3 entries (x, y, z), got %d" % (what, len(t)))
    out = []
    for e in t:
        if isinstance(e, (bool, np.bool_)) or not isinstance(e, (int, np.integer)):
            raise TypeError("%s must hold integers, got %r" % (what, e))
        e = int(e)
        if minimum is not None and e < minimum:
            raise ValueError("%s must be >= %d on every axis, got %r" % (what, minimum, t))
        out.append(e)
    return tuple(out)


def _float_n(v, n, what, positive=False, finite=True):
    try:
        t = tuple(float(e) for e in v)
    except TypeError:
        raise TypeError("%s must be a sequence of %d numbers, got %r" % (what, n, v))
    if len(t) != n:
        raise ValueError("%s must have %d entries, got %d" % (what, n, len(t)))
    if finite and not all(math.isfinite(e) for e in t):
        raise ValueError("%s must be finite, got %r" % (what, t))
    if positive and not all(e > 0 for e in t):
        raise ValueError("%s must be > 0 on every axis, got %r" % (what, t))
    return t


def _number(v, what):
    if isinstance(v, (bool, np.bool_)):
        raise TypeError("%s must be a number, got %r" % (what, v))
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError("%s must be a number, got %r" % (what, v))
    if not math.isfinite(f):
        raise ValueError("%s must be finite, got %r" % (what, v))
    return f


def _posint(v, what, minimum=1):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise TypeError("%s must be an integer, got %r" % (what, v))
    if v < minimum:
        raise ValueError("%s must be >= %d, got %d" % (what, minimum, v))
    return int(v)


def _size(size):
    try:
        t = tuple(size)
    except TypeError:
        raise TypeError("size must be a (width, height) pair, got %r" % (size,))
    if len(t) != 2:
        raise ValueError("size must be a (width, height) pair, got %r" % (size,))
    return _posint(t[0], "size width"), _posint(t[1], "size height")


def _background(bg):
    if bg is None:
        return (0.0, 0.0, 0.0, 0.0)
    try:
        n = len(bg)
    except TypeError:
        raise TypeError("background must be (r, g, b) or (r, g, b, a), got %r" % (bg,))
    if n not in (3, 4):
        raise ValueError("background must be (r, g, b) or (r, g, b, a), got %r" % (bg,))
    t = _float_n(bg, n, "background")
    if n == 3:
        t = t + (1.0,)
    if not all(0.0 <= e <= 1.0 for e in t):
        raise ValueError("background components must lie in [0, 1], got %r" % (t,))
    return t


def _arr3(ctype, values):
    return (ctype * 3)(*values)


def _fbuf(values):
    return (c_float * len(values))(*values)


class _Handle:
    """Owner of one C object; freed by close(), on leaving a `with` block, or
    when garbage collected."""

    _destroy = None   # the C destroy function, set per subclass
    _ptr = None

    def close(self):
        """Free the C object now (idempotent)."""
        p = self._ptr
        self._ptr = None
        if p:
            self._free(p)

    def _free(self, p):
        """Destroy the C object p (subclasses whose library loads lazily override)."""
        type(self)._destroy(p)

    @property
    def closed(self):
        return not self._ptr

    def _handle(self):
        if not self._ptr:
            raise ValueError("operation on a closed spsw.%s" % type(self).__name__)
        return self._ptr

    def __enter__(self):
        self._handle()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------- volumes
class _ArrayView:
    """Exposes C-owned voxels to numpy and keeps their owner alive."""

    def __init__(self, owner, iface):
        self._owner = owner
        self.__array_interface__ = iface


class Volume(_Handle):
    """A scalar volume for rendering (``spsw_volume_t``).

    ``Volume(array, spacing=None)`` wraps a numpy array of dtype uint8,
    uint16 or float32 (host byte order) shaped (nz, ny, nx), i.e. indexed
    ``array[z, y, x]``.  The array's byte strides, in any order and of any
    sign, are passed to the C core as they are: a strided view (a slice, a
    transposed or Fortran-ordered array, a block with a halo) is rendered in
    place without a copy.  The volume keeps a reference to the array; when
    the array's contents change, the next render sees them: renderers keep
    preprocessed forms of a volume (see :meth:`touch`), so a volume that
    wraps an array starts a new data generation before each render unless
    it is marked ``static`` (then call :meth:`touch` after writing into the
    array yourself, and repeated renders reuse the preprocessing).  Only arrays the
    core cannot address in place -- broadcast (zero) strides or misaligned
    data -- are copied, explicitly (``copied`` is then True).  With
    ``copy=True`` the core copies the voxels into its own memory.

    ``spacing`` is the world size of a voxel (x, y, z), default 1.  For a
    simulation rank's block inside a larger domain, give ``offset`` (global
    index (x, y, z) of ``array[0, 0, 0]``) and ``domain`` (global size
    (x, y, z)).
    """

    _destroy = core.spsw_volume_destroy
    #: what the reader found in the file (a dict; see read_volume), None otherwise
    file_info = None

    def __init__(self, array, spacing=None, *, offset=None, domain=None, copy=False):
        desc, arr, copied = self._describe(array, spacing, offset, domain, bool(copy))
        ptr = _lib.VolumeP()
        core.spsw_volume_create(byref(ptr), byref(desc), None)
        self._ptr = ptr
        self._array = None if copy else arr
        self.copied = copied
        self._layout = (arr.shape, arr.strides, arr.dtype)
        # a copy (ours or the core's) cannot change behind the core's back
        self.static = bool(copy) or copied

    @staticmethod
    def _check_array(array):
        if not isinstance(array, np.ndarray):
            raise TypeError("spsw.Volume needs a numpy array (uint8, uint16 or float32, shaped "
                            "(nz, ny, nx)), got %s" % type(array).__name__)
        dt = array.dtype
        if dt.newbyteorder("=") in _DTYPES and not dt.isnative:
            raise TypeError("spsw.Volume: array has non-native byte order (%s); convert it with "
                            "array.astype(array.dtype.newbyteorder('='))" % dt.str)
        if dt not in _DTYPES:
            raise TypeError("spsw.Volume: unsupported dtype %s; use uint8, uint16 or float32 "
                            "(e.g. array.astype(numpy.float32))" % dt)
        if array.ndim != 3:
            raise ValueError("spsw.Volume: array must be 3-D, shaped (nz, ny, nx); got shape %r"
                             % (array.shape,))
        if min(array.shape) < 1:
            raise ValueError("spsw.Volume: array has an empty axis, shape %r" % (array.shape,))
        if not array.flags.aligned or 0 in array.strides:
            return np.ascontiguousarray(array), True
        return array, False

    @classmethod
    def _describe(cls, array, spacing, offset, domain, copy):
        arr, copied = cls._check_array(array)
        nz, ny, nx = arr.shape
        dims = (nx, ny, nz)
        off = (0, 0, 0) if offset is None else _int3(offset, "offset", 0)
        dom = dims if domain is None else _int3(domain, "domain", 1)
        if min(dom) < 2:
            raise ValueError("spsw.Volume: the domain must be >= 2 voxels on every axis, got "
                             "(x, y, z) = %r (array shape %r)" % (dom, arr.shape))
        if any(o + d > D for o, d, D in zip(off, dims, dom)):
            raise ValueError("spsw.Volume: the array (dims %r at offset %r) does not fit in the "
                             "domain %r" % (dims, off, dom))
        sp = (1.0, 1.0, 1.0) if spacing is None else _float_n(spacing, 3, "spacing", True)
        desc = _lib.VolumeDesc()
        desc.dtype = _DTYPES[arr.dtype]
        desc.dims[:] = dims
        sz, sy, sx = arr.strides
        desc.strides[:] = (sx, sy, sz)
        desc.data = arr.ctypes.data
        desc.offset[:] = off
        desc.domain[:] = dom
        desc.spacing[:] = sp
        desc.copy = 1 if copy else 0
        return desc, arr, copied

    @classmethod
    def _from_ptr(cls, ptr):
        self = cls.__new__(cls)
        self._ptr = ptr
        self._array = None
        self.copied = False
        self._layout = None
        self.static = True  # the library's own memory, read-only from Python
        return self

    @classmethod
    def synthetic(cls, name, n=0):
        """A procedural volume of the core: "marschner-lobb" (float32),
        "sphere" or "blobs" (uint8), n voxels per side (0 = default)."""
        if not isinstance(name, str):
            raise TypeError("synthetic volume name must be a str, got %r" % (name,))
        n = _posint(n, "n", 0)
        ptr = _lib.VolumeP()
        core.spsw_volume_synthetic(byref(ptr), name.encode(), n, None)
        return cls._from_ptr(ptr)

    def desc(self):
        """The C description (``spsw_volume_desc_t``)."""
        d = _lib.out_struct(_lib.VolumeDesc)
        core.spsw_volume_get_desc(self._handle(), byref(d))
        return d

    @property
    def dims(self):
        """Voxels of the array, (x, y, z)."""
        return tuple(self.desc().dims)

    @property
    def shape(self):
        """numpy shape of the array, (nz, ny, nx)."""
        return tuple(reversed(self.desc().dims))

    @property
    def domain(self):
        """Size of the global domain, (x, y, z)."""
        return tuple(self.desc().domain)

    @property
    def offset(self):
        """Global index (x, y, z) of the array's voxel (0, 0, 0)."""
        return tuple(self.desc().offset)

    @property
    def spacing(self):
        """World size of a voxel, (x, y, z)."""
        return tuple(self.desc().spacing)

    @property
    def dtype(self):
        return _NP_DTYPE[self.desc().dtype]

    @property
    def array(self):
        """The voxels as a numpy array (nz, ny, nx): the wrapped array itself,
        or a read-only view of the library's memory (valid while this object
        lives; the view keeps it alive)."""
        if self._array is not None:
            return self._array
        d = self.desc()
        dt = _NP_DTYPE[d.dtype]
        st = list(d.strides)
        if st == [0, 0, 0]:
            st = [dt.itemsize, dt.itemsize * d.dims[0], dt.itemsize * d.dims[0] * d.dims[1]]
        iface = {"version": 3, "shape": tuple(reversed(d.dims)), "typestr": dt.str,
                 "data": (d.data, True), "strides": tuple(reversed(st))}
        return np.asarray(_ArrayView(self, iface))

    def touch(self):
        """Say that the array's contents changed in place
        (``spsw_volume_touch``): renderers drop what they preprocessed for
        the old contents.  Needed only for a ``static`` volume."""
        core.spsw_volume_touch(self._handle())

    @property
    def generation(self):
        """The data generation (``spsw_volume_generation``): new after
        :meth:`touch`, :meth:`set_data`, and -- for a non-static wrapped
        array -- before every render."""
        return core.spsw_volume_generation(self._handle())

    def _before_render(self):
        if not getattr(self, "static", True):
            core.spsw_volume_touch(self._handle())

    def minmax(self):
        """(min, max) of the scalars (scans the array)."""
        lo, hi = c_double(), c_double()
        core.spsw_volume_minmax(self._handle(), byref(lo), byref(hi))
        return lo.value, hi.value

    def set_data(self, array):
        """Point a wrapped volume at a new array of exactly the same shape,
        strides and dtype (in situ: the next time step), without a copy."""
        if self._layout is None or self._array is None:
            raise ValueError("set_data needs a volume that wraps a numpy array without copy")
        arr, copied = self._check_array(array)
        if arr.dtype != self._layout[2]:
            raise TypeError("set_data needs dtype %s like the volume's, got %s"
                            % (self._layout[2], arr.dtype))
        if copied or (arr.shape, arr.strides, arr.dtype) != self._layout:
            raise ValueError("set_data needs an array of the same layout: shape %r strides %r "
                             "dtype %s, got %r %r %s" % (self._layout + (array.shape,
                                                         array.strides, array.dtype)))
        core.spsw_volume_set_data(self._handle(), ctypes.c_void_p(arr.ctypes.data))
        self._array = arr

    def copy_region(self, lo, hi):
        """Copy the global region [lo, hi) (x, y, z) into a new packed array
        shaped (nz, ny, nx)."""
        lo = _int3(lo, "lo")
        hi = _int3(hi, "hi")
        if any(h <= l for l, h in zip(lo, hi)):
            raise ValueError("empty region lo=%r hi=%r" % (lo, hi))
        out = np.empty((hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0]), dtype=self.dtype)
        core.spsw_volume_copy_region(self._handle(), _arr3(c_int, lo), _arr3(c_int, hi),
                                     ctypes.c_void_p(out.ctypes.data), out.nbytes)
        return out

    def __repr__(self):
        if self.closed:
            return "<spsw.Volume closed>"
        return "<spsw.Volume dims(x,y,z)=%r dtype=%s spacing=%r>" % (self.dims, self.dtype,
                                                                     self.spacing)


def read_volume(path, dims=None, dtype=None, header_bytes=0, big_endian=False, spacing=None,
                array=None, max_bytes=0):
    """Read a volume file, chosen by extension: .den (VolPack), .nrrd/.nhdr,
    .nii/.nii.gz/.hdr/.img (NIfTI-1, NIfTI-2, Analyze), .vti (VTK XML
    ImageData); anything else is raw (then ``dims`` (x, y, z) and ``dtype``
    ("u8"/"u16"/"f32" or a numpy dtype) are required).

    ``array`` names the .vti point-data array (default: the active Scalars,
    else the first); ``max_bytes`` (0 = none) caps the bytes of the volume.
    uint8 stays uint8, uint16 stays uint16 unless scaled, every other file
    type becomes float32 with NIfTI's scl_slope/scl_inter applied.

    The returned :class:`Volume` carries ``file_info``, a dict of what the
    reader found: format, file_type, dtype, dims, spacing, scl_slope,
    scl_inter, scaled, qform_code, sform_code, orient_source, origin, axes
    (unit world direction of each array axis, RAS+ for NIfTI), axcodes
    ("LPS"...), extra_volumes, whole_extent, extent, array.
    See docs/FORMATS.md.
    """
    opts = _lib.ReadOpts()
    if dims is not None:
        opts.dims[:] = _int3(dims, "dims", 1)
    if dtype is not None:
        if isinstance(dtype, str) and dtype in _DTYPE_NAMES:
            opts.dtype = _DTYPE_NAMES[dtype]
        else:
            try:
                dt = np.dtype(dtype)
            except TypeError:
                raise TypeError("dtype must be u8, u16, f32 or a numpy dtype, got %r" % (dtype,))
            if dt not in _DTYPES:
                raise TypeError("unsupported dtype %s; use uint8, uint16 or float32" % dt)
            opts.dtype = _DTYPES[dt]
    opts.header_bytes = _posint(header_bytes, "header_bytes", 0)
    opts.big_endian = 1 if big_endian else 0
    if spacing is not None:
        opts.spacing[:] = _float_n(spacing, 3, "spacing", True)
    opts.max_bytes = _posint(max_bytes, "max_bytes", 0)
    name = None
    if array is not None:
        if not isinstance(array, str):
            raise TypeError("array must be a str, got %r" % (array,))
        name = array.encode("utf-8")
        opts.array = name              # kept alive by `name` for the call
    info = _lib.ReadInfo()
    ptr = _lib.VolumeP()
    err = _lib.errbuf()
    core.spsw_volume_read_info(byref(ptr), _lib.as_bytes_path(path), byref(opts), byref(info),
                               err, len(err))
    vol = Volume._from_ptr(ptr)
    vol.file_info = _info_dict(info)
    return vol


def _info_dict(info):
    dec = lambda b: b.decode("utf-8", "replace")  # noqa: E731
    inv = {v: k for k, v in _DTYPES.items()}
    return {
        "format": dec(info.format),
        "file_type": dec(core.spsw_file_type_name(info.file_type)),
        "dtype": np.dtype(inv[info.dtype]) if info.dtype in inv else None,
        "dims": tuple(info.dims),
        "spacing": tuple(info.spacing),
        "scl_slope": info.scl_slope,
        "scl_inter": info.scl_inter,
        "scaled": bool(info.scaled),
        "qform_code": info.qform_code,
        "sform_code": info.sform_code,
        "orient_source": dec(info.orient_source),
        "origin": tuple(info.origin),
        "axes": tuple(tuple(row) for row in info.axes),
        "axcodes": dec(info.axcodes),
        "extra_volumes": info.extra_volumes,
        "whole_extent": tuple(info.whole_extent),
        "extent": tuple(info.extent),
        "array": dec(info.array),
    }


def synthetic(name, n=0):
    """Shorthand for :meth:`Volume.synthetic`."""
    return Volume.synthetic(name, n)


# --------------------------------------------------------------------------- transfer function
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


# --------------------------------------------------------------------------- camera
def _domain_spacing(volume):
    """(domain, spacing) of a Volume, a numpy array or a dims triple."""
    if isinstance(volume, Volume):
        d = volume.desc()
        return tuple(d.domain), tuple(d.spacing)
    if isinstance(volume, np.ndarray):
        if volume.ndim != 3:
            raise ValueError("array must be 3-D (nz, ny, nx), got shape %r" % (volume.shape,))
        return tuple(reversed(volume.shape)), (1.0, 1.0, 1.0)
    if isinstance(volume, Partition):
        return volume.domain, (1.0, 1.0, 1.0)
    return _int3(volume, "dims", 2), (1.0, 1.0, 1.0)


class Camera:
    """A view description, resolved against a volume and an image size when
    it is used (:meth:`struct`); one Camera serves volumes of any size.

    * ``Camera.orbit(azimuth=30, elevation=20, distance=None, fov=None, up="z",
      zoom=1)`` is exactly the CLI's ``--azimuth A --elevation E [--distance D]
      [--perspective FOV] [--up AXIS] [--zoom Z]``: degrees; ``fov=None`` is
      parallel projection
      (screen height = the domain's bounding-sphere diameter), ``distance=None``
      is the CLI's automatic distance; ``up`` the world axis that points up on
      screen ("x", "y", "z", "-x", "-y", "-z"; brainsmall.den has "-y").  It
      calls ``spsw_camera_orbit_axis`` with the volume's domain and spacing
      at render time, then ``spsw_camera_zoom`` (magnification about the
      screen centre) when zoom != 1.
    * ``Camera.look_at(eye, center=(0, 0, 0), up=(0, 0, 1), fov=None,
      height=None)`` in world coordinates (the domain is centred on the
      origin); parallel when ``fov`` is None, with ``height`` the world height
      of the screen (None: the same height an orbit camera would use).
    * ``Camera.from_struct(spsw_camera_t)`` takes a complete C camera (its own
      width/height are then replaced by the render size).
    """

    def __init__(self, kind, **params):
        self.kind = kind
        self.params = params

    @classmethod
    def orbit(cls, azimuth=30.0, elevation=20.0, distance=None, fov=None, up="z", zoom=1.0):
        if up not in _UP_AXES:
            raise ValueError("up must be one of %s, got %r" % (", ".join(sorted(_UP_AXES)), up))
        azimuth = _number(azimuth, "azimuth")
        elevation = _number(elevation, "elevation")
        distance = 0.0 if distance is None else _number(distance, "distance")
        fov = 0.0 if fov is None else _number(fov, "fov")
        if fov < 0 or fov >= 170:
            raise ValueError("fov must be in (0, 170) degrees, or None for parallel; got %r" % fov)
        if distance < 0:
            raise ValueError("distance must be > 0, or None for automatic; got %r" % distance)
        return cls("orbit", azimuth=azimuth, elevation=elevation, distance=distance, fov=fov,
                   up=up, zoom=_zoom(zoom))

    @classmethod
    def look_at(cls, eye, center=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), fov=None, height=None,
                zoom=1.0):
        eye = _float_n(eye, 3, "eye")
        center = _float_n(center, 3, "center")
        up = _float_n(up, 3, "up")
        fov = 0.0 if fov is None else _number(fov, "fov")
        if fov < 0 or fov >= 170:
            raise ValueError("fov must be in (0, 170) degrees, or None for parallel; got %r" % fov)
        if height is not None:
            height = _number(height, "height")
            if height <= 0:
                raise ValueError("height must be > 0, got %r" % height)
        return cls("lookat", eye=eye, center=center, up=up, fov=fov, height=height,
                   zoom=_zoom(zoom))

    @classmethod
    def from_struct(cls, cam):
        if not isinstance(cam, _lib.CameraStruct):
            raise TypeError("from_struct needs a spsw.CameraStruct, got %s" % type(cam).__name__)
        c = _lib.CameraStruct()
        ctypes.pointer(c)[0] = cam
        return cls("struct", struct=c)

    def struct(self, volume, size, spacing=None):
        """The ``spsw_camera_t`` for a volume (or a dims triple (x, y, z),
        with `spacing`) and an image size (width, height)."""
        w, h = _size(size)
        domain, vspacing = _domain_spacing(volume)
        spacing = vspacing if spacing is None else _float_n(spacing, 3, "spacing", True)
        cam = _lib.CameraStruct()
        p = self.params
        if self.kind == "orbit":
            core.spsw_camera_orbit_axis(byref(cam), _arr3(c_int, domain),
                                        _arr3(c_double, spacing), _UP_AXES[p["up"]],
                                        p["azimuth"], p["elevation"], p["distance"], p["fov"],
                                        w, h)
        elif self.kind == "lookat":
            height = p["height"]
            if p["fov"] <= 0 and height is None:
                ref = _lib.CameraStruct()
                core.spsw_camera_orbit(byref(ref), _arr3(c_int, domain),
                                       _arr3(c_double, spacing), 0.0, 0.0, 0.0, 0.0, w, h)
                height = ref.ortho_height
            core.spsw_camera_lookat(byref(cam), _arr3(c_double, p["eye"]),
                                    _arr3(c_double, p["center"]), _arr3(c_double, p["up"]),
                                    p["fov"], height or 0.0, w, h)
        else:
            ctypes.pointer(cam)[0] = p["struct"]
            cam.width, cam.height = w, h
        if p.get("zoom", 1.0) != 1.0:
            core.spsw_camera_zoom(byref(cam), p["zoom"])
        return cam

    def __repr__(self):
        return "spsw.Camera.%s(%s)" % (
            "look_at" if self.kind == "lookat" else self.kind,
            ", ".join("%s=%r" % kv for kv in self.params.items()))


def _zoom(z):
    z = _number(z, "zoom")
    if z <= 0:
        raise ValueError("zoom must be > 0, got %r" % z)
    return z


def _camera(camera):
    if camera is None:
        return Camera.orbit()
    if isinstance(camera, _lib.CameraStruct):
        return Camera.from_struct(camera)
    if not isinstance(camera, Camera):
        raise TypeError("camera must be a spsw.Camera (Camera.orbit / Camera.look_at), got %s"
                        % type(camera).__name__)
    return camera


class Factor:
    """The shear-warp factorisation of a view for a whole domain
    (``spsw_factor_t``): ``Factor(volume, camera=None, size=(512, 512))``.

    ``volume`` may also be a dims triple (x, y, z) (spacing 1).  Attributes
    mirror the C struct: ``axis`` (principal axis), ``base_size`` (global
    base-plane width, height), ``warp_matrix`` (3x3, base plane -> screen),
    ``struct`` (the C struct itself).
    """

    def __init__(self, volume, camera=None, size=(512, 512)):
        cam = _camera(camera).struct(volume, size)
        domain, spacing = _domain_spacing(volume)
        self.struct = _lib.FactorStruct()
        core.spsw_factor_compute(byref(self.struct), byref(cam), _arr3(c_int, domain),
                                 _arr3(c_double, spacing))
        self.size = (cam.width, cam.height)

    def __getattr__(self, name):
        if name == "struct":
            raise AttributeError(name)
        v = getattr(self.struct, name)
        if isinstance(v, ctypes.Array):
            return tuple(v)
        return v

    @property
    def base_size(self):
        return self.struct.width, self.struct.height

    @property
    def warp_matrix(self):
        return np.array(self.struct.warp[:], dtype=np.float64).reshape(3, 3)

    @property
    def perspective(self):
        return self.struct.camera.projection == _lib.SPSW_PERSPECTIVE

    def slice(self, k):
        """(scale, tu, tv) of slice k on the base plane."""
        k = _posint(k, "k", 0)
        if k >= self.struct.domain[self.struct.axis]:
            raise ValueError("slice %d outside 0..%d"
                             % (k, self.struct.domain[self.struct.axis] - 1))
        s, u, v = c_double(), c_double(), c_double()
        core.spsw_factor_slice(byref(self.struct), k, byref(s), byref(u), byref(v))
        return s.value, u.value, v.value

    def footprint(self, box):
        """Base-plane rect (x, y, w, h) a box's samples can touch."""
        r = _lib.Rect()
        core.spsw_box_footprint(byref(self.struct), byref(_box_struct(box)), byref(r))
        return (r.x, r.y, r.w, r.h)

    def raycast_footprint(self, box):
        """Screen rect (x, y, w, h) a box projects to."""
        r = _lib.Rect()
        core.spsw_raycast_footprint(byref(self.struct), byref(_box_struct(box)), byref(r))
        return (r.x, r.y, r.w, r.h)

    def __repr__(self):
        return "<spsw.Factor axis=%d base=%dx%d %s>" % (
            self.struct.axis, self.struct.width, self.struct.height,
            "perspective" if self.perspective else "parallel")


def _factor(f):
    if not isinstance(f, Factor):
        raise TypeError("expected a spsw.Factor (spsw.Factor(volume, camera, size)), got %s"
                        % type(f).__name__)
    return f


# --------------------------------------------------------------------------- partition
class Box:
    """A box of global voxel indices, half-open [lo, hi) in (x, y, z), with
    its ``ghost`` range (the voxels it needs: [lo-1, hi+1] clipped) when it
    comes from a partition, and its ``index`` there."""

    __slots__ = ("lo", "hi", "ghost", "index")

    def __init__(self, lo, hi, ghost=None, index=None):
        self.lo = _int3(lo, "box lo")
        self.hi = _int3(hi, "box hi")
        if any(h < l for l, h in zip(self.lo, self.hi)):
            raise ValueError("box hi %r below lo %r" % (self.hi, self.lo))
        self.ghost = ghost
        self.index = index

    @property
    def dims(self):
        return tuple(h - l for l, h in zip(self.lo, self.hi))

    @property
    def shape(self):
        return tuple(reversed(self.dims))

    @property
    def size(self):
        d = self.dims
        return d[0] * d[1] * d[2]

    @property
    def slices(self):
        """numpy index of the box in an array shaped (nz, ny, nx)."""
        return tuple(slice(self.lo[a], self.hi[a]) for a in (2, 1, 0))

    def __eq__(self, other):
        return isinstance(other, Box) and self.lo == other.lo and self.hi == other.hi

    def __hash__(self):
        return hash((self.lo, self.hi))

    def __repr__(self):
        s = "Box(lo=%r, hi=%r" % (self.lo, self.hi)
        if self.index is not None:
            s += ", index=%d" % self.index
        return s + ")"


def _box_struct(box):
    if isinstance(box, _lib.BoxStruct):
        return box
    if not isinstance(box, Box):
        raise TypeError("expected a spsw.Box, got %s" % type(box).__name__)
    b = _lib.BoxStruct()
    b.lo[:] = box.lo
    b.hi[:] = box.hi
    return b


def _box_from(b, ghost=None, index=None):
    return Box(tuple(b.lo), tuple(b.hi), ghost, index)


class Partition(_Handle):
    """The kd (= BSP = compositing) tree over n boxes of a domain
    (``spsw_partition_t``); a sequence of its :class:`Box` es (box i has
    ``index`` i).  ``Partition(dims_or_volume, n)``: a Volume (its domain), a
    numpy array (its shape reversed) or dims (x, y, z)."""

    _destroy = core.spsw_partition_destroy

    def __init__(self, dims_or_volume, n):
        domain, _ = _domain_spacing(dims_or_volume)
        n = _posint(n, "n")
        ptr = _lib.PartitionP()
        core.spsw_partition_create(byref(ptr), _arr3(c_int, domain), n, None)
        self._ptr = ptr
        self._load()

    @classmethod
    def from_boxes(cls, domain, boxes):
        """The BSP tree over boxes a caller already has (in situ); they must
        tile the domain and admit guillotine cuts (else Error SPSW_EDECOMP)."""
        domain = _int3(domain, "domain", 2)
        boxes = list(boxes)
        if not boxes:
            raise ValueError("from_boxes needs at least one box")
        arr = (_lib.BoxStruct * len(boxes))(*[_box_struct(b) for b in boxes])
        ptr = _lib.PartitionP()
        err = _lib.errbuf()
        core.spsw_partition_from_boxes(byref(ptr), _arr3(c_int, domain), arr, len(boxes), None,
                                       err, len(err))
        self = cls.__new__(cls)
        self._ptr = ptr
        self._load()
        return self

    def _load(self):
        p = self._ptr
        n = core.spsw_partition_count(p)
        boxes = []
        for i in range(n):
            o, g = _lib.BoxStruct(), _lib.BoxStruct()
            core.spsw_partition_box(p, i, byref(o), byref(g))
            boxes.append(_box_from(o, _box_from(g), i))
        self._boxes = boxes
        d = (c_int * 3)()
        core.spsw_partition_get_domain(p, d)
        self.domain = tuple(d)

    @property
    def boxes(self):
        return list(self._boxes)

    def __len__(self):
        return len(self._boxes)

    def __getitem__(self, i):
        return self._boxes[i]

    def __iter__(self):
        return iter(self._boxes)

    @property
    def nodes(self):
        """The kd-tree nodes (``spsw_kdnode_t``), node 0 is the root."""
        p = self._handle()
        out = []
        for i in range(core.spsw_partition_node_count(p)):
            k = _lib.out_struct(_lib.KdNode)
            core.spsw_partition_node(p, i, byref(k))
            out.append(k)
        return out

    def front_child(self, node, factor):
        """Which child (0 or 1) of internal node `node` is in front."""
        return core.spsw_partition_front_child(self._handle(), _posint(node, "node", 0),
                                               byref(_factor(factor).struct))

    def order(self, factor):
        """Front-to-back box order for a view: a list, [0] is the front box."""
        f = _factor(factor)
        if tuple(f.struct.domain) != self.domain:
            raise ValueError("the factor's domain %r differs from the partition's %r"
                             % (tuple(f.struct.domain), self.domain))
        out = (c_int * len(self))()
        core.spsw_partition_order(self._handle(), byref(f.struct), out)
        return list(out)

    def __repr__(self):
        if self.closed:
            return "<spsw.Partition closed>"
        return "<spsw.Partition domain=%r boxes=%d>" % (self.domain, len(self))


def partition(dims_or_volume, n):
    """Partition a domain (a Volume, a numpy array, or dims (x, y, z)) into n
    boxes; see :class:`Partition`."""
    return Partition(dims_or_volume, n)


def bsp_order(partition, factor):
    """Front-to-back order of a partition's boxes for a :class:`Factor`."""
    if not isinstance(partition, Partition):
        raise TypeError("bsp_order needs a spsw.Partition, got %s" % type(partition).__name__)
    return partition.order(factor)


def box_ghost(box, domain):
    """The ghost range of a box in a domain (x, y, z)."""
    g = _lib.BoxStruct()
    core.spsw_box_ghost(byref(_box_struct(box)), _arr3(c_int, _int3(domain, "domain", 1)),
                        byref(g))
    return _box_from(g)


# --------------------------------------------------------------------------- planes
class Plane:
    """A premultiplied RGBA float32 partial image placed at (x, y) of a larger
    plane (the global base plane, or the screen for ray casting):
    ``rgba`` is a numpy array shaped (h, w, 4); pixel (px, py) of the big
    plane is ``rgba[py - y, px - x]``."""

    __slots__ = ("rgba", "x", "y")

    def __init__(self, rgba, x=0, y=0):
        if not isinstance(rgba, np.ndarray):
            raise TypeError("Plane needs a numpy float32 array shaped (h, w, 4), got %s"
                            % type(rgba).__name__)
        if rgba.dtype != np.float32:
            raise TypeError("Plane needs dtype float32 (premultiplied RGBA), got %s" % rgba.dtype)
        if rgba.ndim != 3 or rgba.shape[2] != 4:
            raise ValueError("Plane needs an array shaped (h, w, 4), got %r" % (rgba.shape,))
        self.rgba = rgba
        self.x = _posint(x, "x", -2 ** 31)
        self.y = _posint(y, "y", -2 ** 31)

    @classmethod
    def empty(cls, x, y, w, h):
        return cls(np.zeros((h, w, 4), dtype=np.float32), x, y)

    @property
    def w(self):
        return self.rgba.shape[1]

    @property
    def h(self):
        return self.rgba.shape[0]

    @property
    def rect(self):
        return (self.x, self.y, self.w, self.h)

    def _struct(self, writable=False):
        """(PlaneStruct, keepalive array).  Inputs that the C layout cannot
        describe (pixel or channel strides other than packed, negative or
        odd row strides) are copied; outputs must be addressable."""
        a = self.rgba
        h, w = a.shape[0], a.shape[1]
        if a.size == 0:                      # an empty rect: no pixels to address
            s = _lib.PlaneStruct()
            s.x, s.y, s.w, s.h, s.stride = self.x, self.y, w, h, 4 * w
            return s, a
        packed = a.flags.aligned and (w <= 1 or a.strides[1] == 16) and a.strides[2] == 4
        rows_ok = h <= 1 or (a.strides[0] > 0 and a.strides[0] % 4 == 0
                             and a.strides[0] >= 16 * w)
        if not (packed and rows_ok):
            if writable:
                raise ValueError("output plane arrays must have packed pixels")
            a = np.ascontiguousarray(a)
        if writable and not a.flags.writeable:
            raise ValueError("output plane array is read-only")
        s = _lib.PlaneStruct()
        s.x, s.y, s.w, s.h = self.x, self.y, a.shape[1], a.shape[0]
        s.stride = a.strides[0] // 4 if h > 1 else 4 * w
        s.rgba = a.ctypes.data_as(_lib._fltP)
        return s, a

    def __repr__(self):
        return "<spsw.Plane x=%d y=%d w=%d h=%d>" % self.rect


def _plane(p, what):
    if isinstance(p, Plane):
        return p
    if isinstance(p, np.ndarray):
        return Plane(p)
    if isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], np.ndarray):
        x, y = p[1]
        return Plane(p[0], x, y)
    raise TypeError("%s must be a spsw.Plane, a float32 (h, w, 4) array or (array, (x, y)), "
                    "got %s" % (what, type(p).__name__))


def _union(rects):
    r = None
    for x, y, w, h in rects:
        if w <= 0 or h <= 0:
            continue
        if r is None:
            r = [x, y, x + w, y + h]
        else:
            r = [min(r[0], x), min(r[1], y), max(r[2], x + w), max(r[3], y + h)]
    if r is None:
        return (0, 0, 0, 0)
    return (r[0], r[1], r[2] - r[0], r[3] - r[1])


def composite_over(front, back):
    """front over back (premultiplied): C = Cf + (1 - Af) Cb.  Returns a new
    Plane covering both rects (pixels outside both are 0)."""
    f = _plane(front, "front")
    b = _plane(back, "back")
    x, y, w, h = _union([f.rect, b.rect])
    out = Plane.empty(x, y, w, h)
    fs, fk = f._struct()
    bs, bk = b._struct()
    os_, ok = out._struct(writable=True)
    core.spsw_composite_over(byref(fs), byref(bs), byref(os_))
    return out


def composite_tree(partition, factor, planes):
    """Composite per-box planes (planes[i] for box i) along the kd tree in
    the view's BSP order -- what render(parts=N) does -- into a new Plane."""
    if not isinstance(partition, Partition):
        raise TypeError("composite_tree needs a spsw.Partition, got %s" % type(partition).__name__)
    f = _factor(factor)
    planes = [_plane(p, "planes[%d]" % i) for i, p in enumerate(planes)]
    if len(planes) != len(partition):
        raise ValueError("composite_tree needs one plane per box (%d), got %d"
                         % (len(partition), len(planes)))
    x, y, w, h = _union([p.rect for p in planes])
    out = Plane.empty(x, y, w, h)
    structs = (_lib.PlaneStruct * len(planes))()
    keep = []
    for i, p in enumerate(planes):
        s, k = p._struct()
        structs[i] = s
        keep.append(k)
    os_, ok = out._struct(writable=True)
    core.spsw_composite_tree(partition._handle(), byref(f.struct), structs, byref(os_), None)
    return out


# --------------------------------------------------------------------------- images
class Image(np.ndarray):
    """An (h, w, 4) uint8 RGBA array, row 0 at the top, that shows itself in
    Jupyter (``_repr_png_``) and saves to PNG (``save``).  ``stats`` holds
    the stage timings of the render that made it (or None)."""

    def __new__(cls, array):
        a = np.asarray(array)
        if a.dtype != np.uint8:
            raise TypeError("Image needs dtype uint8, got %s" % a.dtype)
        if a.ndim != 3 or a.shape[2] != 4:
            raise ValueError("Image needs an array shaped (h, w, 4), got %r" % (a.shape,))
        obj = a.view(cls)
        obj.stats = None
        return obj

    def __array_finalize__(self, obj):
        self.stats = getattr(obj, "stats", None)

    def to_png(self):
        """The image encoded as PNG bytes (spsw_encode_png)."""
        return encode_png(self)

    def _repr_png_(self):
        try:
            return encode_png(self)
        except (ValueError, TypeError):
            return None

    def save(self, path):
        """Write the image as a PNG file."""
        write_png(path, self)


def _rgba8_arg(img):
    if not isinstance(img, np.ndarray):
        raise TypeError("expected an (h, w, 4) uint8 array, got %s" % type(img).__name__)
    if img.dtype != np.uint8:
        raise TypeError("expected dtype uint8, got %s" % img.dtype)
    if img.ndim != 3 or img.shape[2] != 4 or 0 in img.shape:
        raise ValueError("expected an (h, w, 4) uint8 array, got shape %r" % (img.shape,))
    a = np.asarray(img)
    if a.strides[2] != 1 or a.strides[1] != 4 or a.strides[0] < 4 * a.shape[1]:
        a = np.ascontiguousarray(a)
    return a


def encode_png(img):
    """Encode an (h, w, 4) uint8 array as PNG bytes."""
    a = _rgba8_arg(img)
    out = _lib._u8P()
    n = c_size_t()
    core.spsw_encode_png(a.ctypes.data_as(_lib._u8P), a.shape[1], a.shape[0], a.strides[0],
                         byref(out), byref(n))
    try:
        return ctypes.string_at(out, n.value)
    finally:
        _lib.libc_free(out)


def write_png(path, img):
    """Write an (h, w, 4) uint8 array to a PNG file."""
    a = _rgba8_arg(img)
    core.spsw_write_png(_lib.as_bytes_path(path), a.ctypes.data_as(_lib._u8P), a.shape[1],
                        a.shape[0], a.strides[0])


def _new_image(w, h):
    return Image(np.zeros((h, w, 4), dtype=np.uint8))


# --------------------------------------------------------------------------- rendering
class Renderer(_Handle):
    """A render context (``spsw_renderer_t``): transfer function, shading,
    early-ray-termination threshold, worker threads.  One thread at a time.

    ``tf=None`` means the CLI's default transfer function for each volume
    rendered (:meth:`TransferFunction.for_volume`).  ``shading`` is True
    (the default Phong headlight), False (emission-absorption only) or a
    :class:`spsw.Shading` struct.
    """

    _destroy = core.spsw_renderer_destroy

    def __init__(self, tf=None, shading=True, ert=1.0, threads=1):
        ptr = _lib.RendererP()
        core.spsw_renderer_create(byref(ptr), None)
        self._ptr = ptr
        self._tf = None
        self._own_tf = None
        self._gl = None
        self.tf = tf
        self.shading = shading
        self.ert = ert
        self.threads = threads
        self.last_stats = None

    def close(self):
        gl, self._gl = self._gl, None
        if gl is not None:
            gl.close()
        super().close()
        own, self._own_tf = self._own_tf, None
        if own is not None:
            own.close()

    @property
    def tf(self):
        return self._tf

    @tf.setter
    def tf(self, tf):
        if tf is not None and not isinstance(tf, TransferFunction):
            raise TypeError("tf must be a spsw.TransferFunction or None, got %s"
                            % type(tf).__name__)
        if tf is not None:
            core.spsw_renderer_set_tf(self._handle(), tf._handle())
        self._tf = tf       # keeps the borrowed tf alive

    @property
    def shading(self):
        return self._shading

    @shading.setter
    def shading(self, s):
        if s is True or s is None:
            st = shading_default(True)
        elif s is False:
            st = shading_default(False)
        elif isinstance(s, _lib.Shading):
            st = s
        else:
            raise TypeError("shading must be True, False or a spsw.Shading, got %r" % (s,))
        core.spsw_renderer_set_shading(self._handle(), byref(st))
        self._shading = st

    @property
    def ert(self):
        return self._ert

    @ert.setter
    def ert(self, t):
        t = _number(t, "ert")
        if not 0.0 < t <= 1.0:
            raise ValueError("ert (early ray termination threshold) must be in (0, 1], got %r" % t)
        core.spsw_renderer_set_ert(self._handle(), t)
        self._ert = t

    @property
    def threads(self):
        return self._threads

    @threads.setter
    def threads(self, n):
        if isinstance(n, bool) or not isinstance(n, (int,)) and not hasattr(n, "__index__"):
            raise TypeError("threads must be an integer, got %r" % (n,))
        n = int(n)
        if n < 0 or n > 256:
            raise ValueError("threads must be in 0..256 (0 = every processor), got %d" % n)
        core.spsw_renderer_set_threads(self._handle(), n)
        self._threads = core.spsw_renderer_get_threads(self._handle())

    @property
    def errmsg(self):
        return core.spsw_renderer_errmsg(self._handle()).decode("utf-8", "replace")

    def _use_tf_for(self, volume):
        """With tf=None, install the CLI default for this volume."""
        if self._tf is not None:
            if self._tf.closed:
                raise ValueError("the renderer's transfer function was closed; set renderer.tf "
                                 "to a live one (or None for the default)")
            return
        tf = TransferFunction.for_volume(volume)
        core.spsw_renderer_set_tf(self._handle(), tf._handle())
        old, self._own_tf = self._own_tf, tf
        if old is not None:
            old.close()

    def _warp_opts(self, warp):
        """(warp fn or None, user pointer) for "cpu", "gl" or a GLWarp."""
        if warp is None or warp == "cpu":
            return None, None
        from . import _gl
        if warp == "gl":
            if self._gl is None:
                self._gl = _gl.GLWarp()
            return self._gl._fn(), self._gl._handle()
        if isinstance(warp, _gl.GLWarp):
            return warp._fn(), warp._handle()
        raise ValueError('warp must be "cpu", "gl" or a spsw.GLWarp, got %r' % (warp,))

    @property
    def cache_limit(self):
        """Bytes of preprocessed boxes this renderer may keep
        (``spsw_renderer_set_cache_limit``; default 1 GiB, 0 keeps none)."""
        return getattr(self, "_cache_limit", 1 << 30)

    @cache_limit.setter
    def cache_limit(self, n):
        n = int(n)
        if n < 0:
            raise ValueError("cache_limit must be >= 0 bytes, got %d" % n)
        core.spsw_renderer_set_cache_limit(self._handle(), n)
        self._cache_limit = n

    def cache_info(self):
        """What the shear-warp cache holds and did (``spsw_renderer_get_cache_info``),
        as a dict: bytes, voxels, runs, entries, builds, hits, slabbed, slabs_skipped."""
        ci = _lib.CacheInfo()
        core.spsw_renderer_get_cache_info(self._handle(), byref(ci))
        return {k: getattr(ci, k) for k, _ in _lib.CacheInfo._fields_}

    def render(self, volume, camera=None, size=(512, 512), parts=1, method="shearwarp",
               warp="cpu", step=0.5, background=(0.0, 0.0, 0.0, 1.0)):
        """The whole pipeline (``spsw_render_image``): factor, partition into
        `parts` boxes, render each, composite in BSP order, warp.  Returns an
        :class:`Image` (h, w, 4) uint8; ``Image.stats`` and ``last_stats``
        hold the stage timings."""
        if not isinstance(volume, Volume):
            raise TypeError("render needs a spsw.Volume (spsw.Volume(array)), got %s"
                            % type(volume).__name__)
        w, h = _size(size)
        cam = _camera(camera).struct(volume, (w, h))
        if method not in _METHODS:
            raise ValueError('method must be "shearwarp" or "raycast", got %r' % (method,))
        opts = _lib.RenderOpts()
        core.spsw_render_opts_default(byref(opts))
        opts.parts = _posint(parts, "parts")
        opts.method = _METHODS[method]
        step = _number(step, "step")
        if step <= 0:
            raise ValueError("step must be > 0, got %r" % step)
        opts.step = step
        opts.background[:] = _background(background)
        fn, user = self._warp_opts(warp)
        if fn is not None:
            opts.warp = fn
            opts.warp_user = ctypes.cast(user, ctypes.c_void_p)
        self._use_tf_for(volume)
        volume._before_render()
        img = _new_image(w, h)
        st = _lib.out_struct(_lib.Stats)
        core.spsw_render_image(self._handle(), volume._handle(), byref(cam), byref(opts),
                               img.ctypes.data_as(_lib._u8P), img.strides[0], byref(st))
        stats = {k: getattr(st, k) for k, _ in _lib.Stats._fields_}
        img.stats = stats
        self.last_stats = stats
        return img

    def render_box(self, volume, factor, box):
        """Shear-warp one box into its footprint of the global base plane;
        returns a :class:`Plane` (float32 premultiplied RGBA)."""
        f = _factor(factor)
        if not isinstance(volume, Volume):
            raise TypeError("render_box needs a spsw.Volume, got %s" % type(volume).__name__)
        b = _box_struct(box)
        r = _lib.Rect()
        core.spsw_box_footprint(byref(f.struct), byref(b), byref(r))
        out = Plane.empty(r.x, r.y, max(r.w, 0), max(r.h, 0))
        if r.w <= 0 or r.h <= 0:
            return out
        self._use_tf_for(volume)
        volume._before_render()
        s, keep = out._struct(writable=True)
        core.spsw_render_box(self._handle(), volume._handle(), byref(f.struct), byref(b),
                             byref(s))
        return out

    def raycast_box(self, volume, factor, box, step=0.5):
        """Ray-cast one box into its screen-space partial image (a Plane)."""
        f = _factor(factor)
        if not isinstance(volume, Volume):
            raise TypeError("raycast_box needs a spsw.Volume, got %s" % type(volume).__name__)
        step = _number(step, "step")
        if step <= 0:
            raise ValueError("step must be > 0, got %r" % step)
        b = _box_struct(box)
        r = _lib.Rect()
        core.spsw_raycast_footprint(byref(f.struct), byref(b), byref(r))
        out = Plane.empty(r.x, r.y, max(r.w, 0), max(r.h, 0))
        if r.w <= 0 or r.h <= 0:
            return out
        self._use_tf_for(volume)
        volume._before_render()
        s, keep = out._struct(writable=True)
        core.spsw_raycast_box(self._handle(), volume._handle(), byref(f.struct), byref(b), step,
                              byref(s))
        return out

    def __repr__(self):
        return "<spsw.Renderer%s>" % (" closed" if self.closed else "")


def render(volume, camera=None, tf=None, size=(512, 512), parts=1, method="shearwarp",
           warp="cpu", ert=1.0, threads=0, background=(0.0, 0.0, 0.0, 1.0), step=0.5,
           shading=True):
    """Render a volume to an (h, w, 4) uint8 :class:`Image`.

    The keywords mean what the CLI's options mean: ``camera`` defaults to
    ``Camera.orbit(30, 20)``; ``tf=None`` is the CLI's default transfer
    function; ``parts`` boxes; ``method`` "shearwarp" or "raycast" (``step``
    in voxels); ``warp`` "cpu" or "gl" (OSMesa, needs libspsw-gl); ``ert``
    the early-ray-termination threshold (1.0 = off); ``background`` RGBA in
    [0, 1]; ``shading`` False = --no-shading.
    """
    with Renderer(tf, shading=shading, ert=ert, threads=threads) as r:
        return r.render(volume, camera, size=size, parts=parts, method=method, warp=warp,
                        step=step, background=background)


def warp(factor, plane, background=(0.0, 0.0, 0.0, 1.0), warp="cpu"):
    """Warp a (full or partial) base plane to the screen; returns an Image of
    the factor's screen size."""
    f = _factor(factor)
    p = _plane(plane, "plane")
    w, h = f.size
    img = _new_image(w, h)
    s, keep = p._struct()
    bg = _fbuf(_background(background))
    if warp == "cpu":
        core.spsw_warp_cpu(byref(f.struct), byref(s), bg, img.ctypes.data_as(_lib._u8P), w, h,
                           img.strides[0])
        return img
    from . import _gl
    if warp == "gl":
        with _gl.GLWarp() as g:
            g.warp(f, p, background, out=img)
        return img
    if isinstance(warp, _gl.GLWarp):
        warp.warp(f, p, background, out=img)
        return img
    raise ValueError('warp must be "cpu", "gl" or a spsw.GLWarp, got %r' % (warp,))


def plane_to_image(plane, size, background=(0.0, 0.0, 0.0, 1.0)):
    """Convert a screen-space plane (ray casting) to an Image of `size`."""
    p = _plane(plane, "plane")
    w, h = _size(size)
    img = _new_image(w, h)
    s, keep = p._struct()
    core.spsw_plane_to_rgba8(byref(s), _fbuf(_background(background)),
                             img.ctypes.data_as(_lib._u8P), w, h, img.strides[0])
    return img


def version():
    """The loaded library's version string."""
    return core.spsw_version_string().decode()
