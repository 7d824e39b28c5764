"""Checking and converting the arguments of the public API.

Every function here takes a Python value and either returns it in the form
the C API wants or raises TypeError/ValueError with a message naming the
argument, before any C function sees it.  Nothing here touches a library.

Axis order: like the C API, everything that names axes -- dims, domain,
offset, spacing, box corners -- is (x, y, z).  Only numpy shapes are
(nz, ny, nx): a volume array ``a`` has ``a[z, y, x]`` with x the last axis.
"""

import math
from ctypes import c_float

import numpy as np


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


def _domain_spacing(volume):
    """(domain, spacing) of a Volume, a Partition, a numpy array or a dims
    triple.  Objects that know their domain (Volume, Partition) say it
    through their ``_domain_and_spacing()`` method, so that this layer needs
    none of their classes."""
    if isinstance(volume, np.ndarray):
        if volume.ndim != 3:
            raise ValueError("array must be 3-D (nz, ny, nx), got shape %r" % (volume.shape,))
        return tuple(reversed(volume.shape)), (1.0, 1.0, 1.0)
    own = getattr(type(volume), "_domain_and_spacing", None)
    if own is not None:
        return own(volume)
    return _int3(volume, "dims", 2), (1.0, 1.0, 1.0)


# render modes (spsw_mode_t), by the names spsw_mode_name gives
MODES = {"composite": 0, "mip": 1, "minip": 2, "average": 3}


def _mode(m):
    """The spsw_mode_t of a mode name (case-insensitive)."""
    if not isinstance(m, str) or m.lower() not in MODES:
        raise ValueError("mode must be one of %s, got %r" % (", ".join(MODES), m))
    return MODES[m.lower()]


#: the C library's SPSW_MAX_SUPERSAMPLE
MAX_SUPERSAMPLE = 4


def _supersample(v):
    """The shear-warp supersampling factor S, an integer 1..4."""
    s = _posint(v, "supersample")
    if s > MAX_SUPERSAMPLE:
        raise ValueError("supersample must be 1..%d, got %d" % (MAX_SUPERSAMPLE, s))
    return s


#: the C library's SPSW_MAX_THREADS
MAX_THREADS = 256
