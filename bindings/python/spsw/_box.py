"""Boxes of global voxel indices: :class:`Box` and :func:`box_ghost`, the
unit of partitioning, footprints and in-situ ownership."""

import ctypes
import math
from ctypes import byref, c_int

from . import _lib
from ._args import _arr3, _int3
from ._lib import core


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


def _crop_struct(crop):
    """A crop box: a spsw.Box or ((x0, y0, z0), (x1, y1, z1)), half-open."""
    if isinstance(crop, (Box, _lib.BoxStruct)):
        b = _box_struct(crop)
    else:
        try:
            lo, hi = crop
            lo, hi = [int(v) for v in lo], [int(v) for v in hi]
        except (TypeError, ValueError):
            raise TypeError("crop must be a spsw.Box or ((x0, y0, z0), (x1, y1, z1)), got %r"
                            % (crop,)) from None
        if len(lo) != 3 or len(hi) != 3:
            raise ValueError("crop needs three lows and three highs, got %r" % (crop,))
        b = _lib.BoxStruct()
        b.lo[:] = lo
        b.hi[:] = hi
    if any(b.lo[d] >= b.hi[d] for d in range(3)):
        raise ValueError("crop box %r is empty on an axis (lo >= hi)" % ((tuple(b.lo), tuple(b.hi)),))
    return b


def _planes(planes):
    """Clip planes: a sequence of up to 6 (a, b, c, d), as a ctypes array."""
    rows = [] if planes is None else [tuple(float(v) for v in p) for p in planes]
    if len(rows) > 6 or any(len(p) != 4 for p in rows):
        raise ValueError("clip_planes must be up to 6 planes (a, b, c, d), got %r" % (planes,))
    for p in rows:
        if not all(math.isfinite(v) for v in p) or p[:3] == (0.0, 0.0, 0.0):
            raise ValueError("clip plane %r needs finite numbers and a non-zero normal" % (p,))
    arr = ((ctypes.c_double * 4) * max(1, len(rows)))()
    for i, p in enumerate(rows):
        arr[i][:] = p
    return arr, len(rows)


def _box_from(b, ghost=None, index=None):
    return Box(tuple(b.lo), tuple(b.hi), ghost, index)


def box_ghost(box, domain):
    """The ghost range of a box in a domain (x, y, z)."""
    g = _lib.BoxStruct()
    core.spsw_box_ghost(byref(_box_struct(box)), _arr3(c_int, _int3(domain, "domain", 1)),
                        byref(g))
    return _box_from(g)
