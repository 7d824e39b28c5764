"""Loading libspsw and declaring its C API for ctypes.

This is the only module that touches ``ctypes.CDLL``.  It

* finds the shared core library (see :func:`_candidates` for the search
  order) and checks that its major version is the one this package was
  written for;
* declares every C function of the tables in :mod:`spsw._cdefs` (the
  struct mirrors and function declarations, re-exported here) once, with
  ``restype``/``argtypes``; functions that return a status get an
  ``errcheck`` that turns a negative code into :class:`spsw.Error` carrying
  ``spsw_strerror`` (and, where the C API keeps one, the detailed message of
  the object or of the caller's error buffer).

The optional layers (``libspsw-gl``, ``libspsw-net``) are loaded on first use
by :func:`load_layer` (called from ``_gl`` and ``_net``).
"""

import ctypes
import ctypes.util
import os
from ctypes import c_char_p, c_int, c_void_p

#: Major version of the C API this package mirrors (``SPSW_VERSION_MAJOR``).
API_MAJOR = 0

_HERE = os.path.dirname(os.path.abspath(__file__))
#: Repository root when the package runs from the source tree, else None.
SOURCE_ROOT = None
_root = os.path.normpath(os.path.join(_HERE, os.pardir, os.pardir, os.pardir))
if os.path.isfile(os.path.join(_root, "include", "spsw.h")) and \
        os.path.isdir(os.path.join(_root, "bindings", "python", "spsw")):
    SOURCE_ROOT = _root
del _root

ERRBUF_LEN = 512


# --------------------------------------------------------------------------- errors
class Error(Exception):
    """A negative status code returned by libspsw.

    Attributes: ``code`` (the negative ``SPSW_E*`` value), ``name``
    (``"SPSW_EINVAL"``), ``strerror`` (the library's text for the code),
    ``detail`` (the object's or the call's detailed message, may be empty)
    and ``function`` (the C function that failed).
    """

    def __init__(self, code, detail="", function=""):
        self.code = int(code)
        self.name = _errname(self.code)
        self.strerror = _strerror(self.code)
        self.detail = detail or ""
        self.function = function or ""
        msg = "%s: %s" % (self.name, self.strerror)
        if self.detail:
            msg += ": " + self.detail
        if self.function:
            msg += " (in %s)" % self.function
        super().__init__(msg)


def _strerror(code):
    if _core is None:
        return "error %d" % code
    return _core.spsw_strerror(code).decode("utf-8", "replace")


def _errname(code):
    if _core is None:
        return "SPSW_E%d" % -code
    return _core.spsw_errname(code).decode("utf-8", "replace")


def _errcheck_plain(rc, func, args):
    if rc < 0:
        raise Error(rc, function=func.__name__)
    return rc


def _errcheck_renderer(rc, func, args):
    """Status functions whose first argument is a renderer: add its errmsg."""
    if rc < 0:
        detail = ""
        if args and args[0]:
            detail = _core.spsw_renderer_errmsg(args[0]).decode("utf-8", "replace")
        raise Error(rc, detail, func.__name__)
    return rc


def _errcheck_buffer(index):
    """Status functions that fill a caller error buffer at argument `index`."""
    def check(rc, func, args):
        if rc < 0:
            buf = args[index]
            detail = buf.value.decode("utf-8", "replace") if buf is not None else ""
            raise Error(rc, detail, func.__name__)
        return rc
    return check


def _errcheck_errmsg(lib, errmsg_name):
    """Status functions whose first argument is an object with an errmsg
    function (server, node, GL warp): add its message."""
    def check(rc, func, args):
        if rc < 0:
            detail = ""
            if args and args[0]:
                msg = getattr(lib, errmsg_name)(args[0])
                detail = msg.decode("utf-8", "replace") if msg else ""
            raise Error(rc, detail, func.__name__)
        return rc
    return check


def _errcheck_insitu(lib):
    """In-situ functions: the details are the errmsg of the rank's node."""
    def check(rc, func, args):
        if rc < 0:
            detail = ""
            if args and args[0]:
                node = lib.spsw_insitu_node(args[0])
                if node:
                    msg = lib.spsw_node_errmsg(node)
                    detail = msg.decode("utf-8", "replace") if msg else ""
            raise Error(rc, detail, func.__name__)
        return rc
    return check


def errbuf():
    """A zeroed buffer for the C API's ``char *err, size_t errlen`` pairs."""
    return ctypes.create_string_buffer(ERRBUF_LEN)


# Re-exported for the rest of the package (spsw._lib.X).
from ._cdefs import (CORE_API, CORE_STRUCTS, PLAIN, RENDERER, WARP_FN, Allocator,  # noqa: F401
                     out_struct,
                     BoxStruct, CacheInfo, CameraStruct, FactorStruct, KdNode, PartitionP, PlaneStruct,
                     ReadInfo, ReadOpts, Rect, RenderOpts, RendererP, Schedule, SwapSchedule, SPSW_F32, SPSW_F64, SPSW_I8, SPSW_I16, SPSW_I32, SPSW_PARALLEL,
                     SPSW_PERSPECTIVE, SPSW_RAYCAST, SPSW_SHEARWARP, SPSW_U16, SPSW_U32, SPSW_U8, Shading,
                     Stats, TfInfo, TfP, TfPoint, VolumeDesc, VolumeP, _fltP, _u8P)


def declare(lib, table, missing_ok=False):
    """Set restype/argtypes/errcheck of every function of `table` on `lib`.

    A function missing from the library raises ImportError naming it, unless
    `missing_ok`, in which case the missing names are returned.
    """
    missing = []
    for name, (restype, argtypes, check) in table.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            missing.append(name)
            continue
        fn.restype = restype
        fn.argtypes = argtypes
        if check == PLAIN:
            fn.errcheck = _errcheck_plain
        elif check == RENDERER:
            fn.errcheck = _errcheck_renderer
        elif isinstance(check, tuple) and check[0] == "buffer":
            fn.errcheck = _errcheck_buffer(check[1])
        elif isinstance(check, tuple) and check[0] == "errmsg":
            fn.errcheck = _errcheck_errmsg(lib, check[1])
        elif check == "insitu":
            fn.errcheck = _errcheck_insitu(lib)
    if missing and not missing_ok:
        raise ImportError("%s lacks %s: it is older than this spsw package; rebuild it (make)"
                          % (getattr(lib, "_name", "the library"), ", ".join(missing)))
    return missing


# --------------------------------------------------------------------------- loading
def _env_dirs():
    dirs = []
    p = os.environ.get("SPSW_LIBRARY_PATH")
    if p:
        dirs.extend(d for d in p.split(os.pathsep) if d)
    return dirs


def _candidates(stem):
    """Where to look for lib<stem>, in order: next to the package (where a
    wheel -- pip install ./bindings/python -- bundles it), the
    environment (SPSW_LIBRARY for the core, a file; SPSW_LIBRARY_PATH,
    directories), the source tree's build/lib, the SONAME through the
    dynamic loader's own search, then ctypes.util.find_library."""
    soname = "lib%s.so.%d" % (stem, API_MAJOR)
    names = [soname, "lib%s.so" % stem]
    out = []
    for n in names:
        out.append(os.path.join(_HERE, n))
    if stem == "spsw" and os.environ.get("SPSW_LIBRARY"):
        out.append(os.environ["SPSW_LIBRARY"])
    for d in _env_dirs():
        for n in names:
            out.append(os.path.join(d, n))
    if SOURCE_ROOT is not None:
        for n in names:
            out.append(os.path.join(SOURCE_ROOT, "build", "lib", n))
    out.append(soname)                       # the loader's search path
    found = ctypes.util.find_library(stem)
    if found:
        out.append(found)
    return out


def _is_path(c):
    return os.sep in c


def _open(stem):
    """Open the first loadable candidate; returns (CDLL, path, tried)."""
    tried = []
    explicit = os.environ.get("SPSW_LIBRARY") if stem == "spsw" else None
    for c in _candidates(stem):
        if explicit and c == explicit and _is_path(c) and not os.path.exists(c):
            raise ImportError("spsw: SPSW_LIBRARY=%s does not exist; unset it or point it at "
                              "libspsw.so.%d (build it with make)" % (c, API_MAJOR))
        if _is_path(c) and not os.path.exists(c):
            continue
        try:
            lib = ctypes.CDLL(c)
        except OSError as e:
            tried.append("%s (%s)" % (c, e))
            if explicit and c == explicit:
                # an explicit choice that fails must not be silently replaced
                raise ImportError("cannot load SPSW_LIBRARY=%s: %s" % (c, e))
            continue
        return lib, c, tried
    return None, None, tried


_core = None
CORE_PATH = None


def _load_core():
    global _core, CORE_PATH
    lib, path, tried = _open("spsw")
    if lib is None:
        hint = ("run make in the spsw repository" if SOURCE_ROOT else
                "reinstall with pip install ./bindings/python from the spsw repository, which "
                "bundles it, or install libspsw")
        raise ImportError(
            "spsw: cannot find the shared library libspsw.so.%d (%s, or set SPSW_LIBRARY to "
            "the library file or SPSW_LIBRARY_PATH to its directory)%s"
            % (API_MAJOR, hint, "; tried: " + "; ".join(tried) if tried else ""))
    try:
        vn = lib.spsw_version_number
        vs = lib.spsw_version_string
    except AttributeError:
        raise ImportError("spsw: %s is not libspsw (no spsw_version_number)" % path)
    vn.restype, vn.argtypes = c_int, []
    vs.restype, vs.argtypes = c_char_p, []
    number = vn()
    if number // 10000 != API_MAJOR:
        raise ImportError(
            "spsw: %s has version %s (major %d) but this package needs major %d; rebuild the "
            "library (make) or set SPSW_LIBRARY to a matching one"
            % (path, vs().decode(), number // 10000, API_MAJOR))
    lib._name = path
    declare(lib, CORE_API)
    _core = lib
    CORE_PATH = path
    return lib


core = _load_core()


# Optional layers -------------------------------------------------------------
_layers = {}


class LayerUnavailable(RuntimeError):
    """An optional spsw layer (GL warp, network) is not built or not loadable."""


def load_layer(stem, table, what, header):
    """Load lib<stem> (an optional layer), declare `table` on it, cache it.
    Functions the library lacks (older than the header) are listed in
    ``lib._missing``; calling them raises LayerUnavailable (see need())."""
    if stem in _layers:
        lib = _layers[stem]
        if isinstance(lib, Exception):
            raise lib
        return lib
    lib, path, tried = _open(stem)
    if lib is None:
        err = LayerUnavailable(
            "spsw: %s needs lib%s.so (not found%s); build it with make (it needs %s) or set "
            "SPSW_LIBRARY_PATH to its directory"
            % (what, stem, ": " + "; ".join(tried) if tried else "", header))
        _layers[stem] = err
        raise err
    lib._name = path
    lib._missing = set(declare(lib, table, missing_ok=True))
    _layers[stem] = lib
    return lib


def need(lib, name):
    """The function `name` of a layer library, or LayerUnavailable when the
    built library is older than this package."""
    if name in getattr(lib, "_missing", ()):
        raise LayerUnavailable("%s lacks %s: rebuild it (make)" % (lib._name, name))
    return getattr(lib, name)


def as_bytes_path(path):
    return os.fsencode(os.fspath(path))


def version():
    """The loaded library's version string."""
    return core.spsw_version_string().decode()


# The struct mirrors and enums are re-exported from _cdefs for the other modules.
__all__ = ["core", "version", "Error", "LayerUnavailable", "load_layer", "need", "declare", "errbuf",
           "as_bytes_path", "CORE_PATH", "SOURCE_ROOT", "API_MAJOR",
           "CORE_API", "CORE_STRUCTS", "PLAIN", "RENDERER", "WARP_FN", "Allocator",
           "BoxStruct", "CameraStruct", "FactorStruct", "KdNode", "PartitionP", "PlaneStruct",
           "ReadInfo", "ReadOpts", "Rect", "RenderOpts", "RendererP", "Schedule", "SwapSchedule", "SPSW_F32", "SPSW_F64", "SPSW_I8", "SPSW_I16", "SPSW_I32", "SPSW_PARALLEL",
           "SPSW_PERSPECTIVE", "SPSW_RAYCAST", "SPSW_SHEARWARP", "SPSW_U16", "SPSW_U32", "SPSW_U8",
           "Shading", "Stats", "TfInfo", "TfP", "TfPoint", "VolumeDesc", "VolumeP", "_fltP",
           "_u8P", "out_struct"]
