"""Pixels: :class:`Plane` (premultiplied float32 partial images) and their
"over" compositing, :class:`Image` (uint8 RGBA) and PNG encoding, and the
conversion of a screen-space plane to an Image."""

import ctypes
from ctypes import byref, c_size_t

import numpy as np

from . import _lib
from ._args import _background, _fbuf, _mode, _posint, _size
from ._camera import _factor
from ._lib import core
from ._partition import Partition
from ._tf import TransferFunction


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

    def to_sparse(self):
        """The pixels as the core's lossless sparse encoding (bytes;
        ``spsw_plane_encode_sparse``): what to send to another process,
        e.g. with mpi4py.  The rect travels separately (``self.rect``)."""
        s, keep = self._struct()
        cap = core.spsw_plane_sparse_bound(self.w, self.h)
        buf = ctypes.create_string_buffer(max(1, cap))
        n = c_size_t()
        core.spsw_plane_encode_sparse(byref(s), buf, cap, byref(n))
        return buf.raw[:n.value]

    def merge_sparse(self, rect, data, in_front=False, mode="composite"):
        """Merge a sparse-encoded image of ``rect`` (x, y, w, h) into this
        plane in place, as :func:`composite_over` / the mode's merge would
        (``spsw_plane_merge_sparse``); the encoding is checked whole first
        and a bad one raises spsw.Error (SPSW_EFORMAT) without a change."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError("data must be bytes, got %s" % type(data).__name__)
        data = bytes(data)
        r = _lib.Rect(*[int(v) for v in rect])
        s, keep = self._struct(writable=True)
        core.spsw_plane_merge_sparse(byref(s), byref(r), data, len(data), 1 if in_front else 0,
                                     _mode(mode))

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


def composite_tree(partition, factor, planes, mode="composite"):
    """Composite per-box planes (planes[i] for box i) along the kd tree in
    the view's BSP order -- what render(parts=N) does -- into a new Plane.
    For a projection mode ("mip", "minip", "average") the planes hold
    (value, samples, 0, 0) pixels and are combined by max / min / sum
    (:func:`finish_projection` turns the result into RGBA)."""
    code = _mode(mode)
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
    core.spsw_composite_tree_mode(partition._handle(), byref(f.struct), structs, byref(os_), None,
                                  code)
    return out


def finish_projection(plane, mode, tf):
    """A projection mode's (value, samples) plane as premultiplied RGBA: the
    projected value (the mean for "average") looked up in the transfer
    function ``tf``; pixels without samples transparent
    (``spsw_plane_project_finish``).  Returns a new Plane."""
    code = _mode(mode)
    if not isinstance(tf, TransferFunction):
        raise TypeError("finish_projection needs a spsw.TransferFunction, got %s" % type(tf).__name__)
    src = _plane(plane, "plane")
    x, y, w, h = src.rect
    out = Plane.empty(x, y, w, h)
    np.copyto(out.rgba, src.rgba)
    os_, ok = out._struct(writable=True)
    core.spsw_plane_project_finish(byref(os_), code, tf._handle())
    return out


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
        """PNG bytes for Jupyter, also for views of an image: a channel or
        any 2-D uint8 slice (``img[..., 0]``) shows as gray, (h, w, 3) as RGB,
        (h, w, 2) as gray and alpha, (h, w, 1) as gray; crops and strides
        as they are.  None (the text repr) for anything else."""
        try:
            return encode_png(_displayable(self))
        except (ValueError, TypeError):
            return None

    def save(self, path):
        """Write the image as a PNG file."""
        write_png(path, self)


def _displayable(img):
    """An (h, w, 4) uint8 RGBA array showing an Image or a view of one."""
    a = np.asarray(img)
    if a.dtype != np.uint8 or a.size == 0:
        raise TypeError("not a uint8 image")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] > 4:
        raise ValueError("not an image shape: %r" % (a.shape,))
    c = a.shape[2]
    if c == 4:
        return a
    out = np.empty(a.shape[:2] + (4,), np.uint8)
    out[..., 3] = 255
    if c == 3:
        out[..., :3] = a
    else:                       # gray, or gray and alpha
        out[..., :3] = a[..., :1]
        if c == 2:
            out[..., 3] = a[..., 1]
    return out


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
        core.spsw_free(out)


def write_png(path, img):
    """Write an (h, w, 4) uint8 array to a PNG file."""
    a = _rgba8_arg(img)
    core.spsw_write_png(_lib.as_bytes_path(path), a.ctypes.data_as(_lib._u8P), a.shape[1],
                        a.shape[0], a.strides[0])


def _new_image(w, h):
    return Image(np.zeros((h, w, 4), dtype=np.uint8))


def plane_to_image(plane, size, background=(0.0, 0.0, 0.0, 1.0)):
    """Convert a screen-space plane (ray casting) to an Image of `size`."""
    p = _plane(plane, "plane")
    w, h = _size(size)
    img = _new_image(w, h)
    s, keep = p._struct()
    core.spsw_plane_to_rgba8(byref(s), _fbuf(_background(background)),
                             img.ctypes.data_as(_lib._u8P), w, h, img.strides[0])
    return img
