"""The OpenGL (OSMesa) warp of libspsw-gl (include/spsw_gl.h): :class:`GLWarp`.

Importing this module loads nothing; libspsw-gl is opened when the first
GLWarp is made (or :func:`available` asks).  Which warp a call uses is
decided by :func:`spsw._warp.resolve_warp`."""

import ctypes
import os
from ctypes import byref

from . import _cdefs, _lib
from ._args import _background, _fbuf, _posint
from ._camera import _factor
from ._handle import _Handle
from ._image import _new_image, _plane


def _gl():
    return _lib.load_layer("spsw-gl", _cdefs.GL_API, "warp=\"gl\"", "OSMesa")


def available():
    """True if libspsw-gl loads (it may still fail to create a context)."""
    try:
        _gl()
        return True
    except _lib.LayerUnavailable:
        return False


class GLWarp(_Handle):
    """An off-screen OSMesa context that warps base planes to the screen by
    texture mapping (``spsw_glwarp_t``).  Pass it as ``warp=`` to
    :func:`spsw.render` / :meth:`Renderer.render` / :func:`spsw.warp` to
    reuse one context across frames; ``warp="gl"`` makes one per renderer.
    ``threads``: llvmpipe rasteriser threads (process-wide, see spsw_gl.h).
    Raises :class:`spsw.LayerUnavailable` without libspsw-gl, and
    :class:`spsw.Error` (SPSW_ENOGL, ...) when no context can be made.
    """

    def __init__(self, threads=0):
        lib = _gl()
        type(self)._destroy = lib.spsw_glwarp_destroy
        opts = _cdefs.GlwarpOpts()
        opts.threads = _posint(threads, "threads", -1)
        if opts.threads and "LP_NUM_THREADS" not in os.environ:
            # llvmpipe's only thread setting is the environment, and the C
            # library never changes it; a Python program sets it here (read
            # once per process, at the first GL context: spsw_gl.h)
            os.environ["LP_NUM_THREADS"] = str(max(opts.threads, 0))
        ptr = _cdefs.GlwarpP()
        err = _lib.errbuf()
        lib.spsw_glwarp_create(byref(ptr), byref(opts), err, len(err))
        self._ptr = ptr
        self._lib = lib
        # a C function pointer into libspsw-gl, for spsw_render_opts_t.warp
        self._warp_fn = ctypes.cast(lib.spsw_glwarp_warp, _cdefs.WARP_FN)

    def _fn(self):
        self._handle()
        return self._warp_fn

    @property
    def info(self):
        """What the context runs on: dict of renderer, version, texture_format,
        max_texture_size, max_screen_size."""
        i = _cdefs.out_struct(_cdefs.GlwarpInfo)
        self._lib.spsw_glwarp_get_info(self._handle(), byref(i))
        return {"renderer": (i.renderer or b"").decode(), "version": (i.version or b"").decode(),
                "texture_format": (i.texture_format or b"").decode(),
                "max_texture_size": i.max_texture_size, "max_screen_size": i.max_screen_size}

    def warp(self, factor, plane, background=(0.0, 0.0, 0.0, 1.0), out=None):
        """Warp a base plane to an Image of the factor's screen size."""
        f = _factor(factor)
        p = _plane(plane, "plane")
        w, h = f.size
        img = _new_image(w, h) if out is None else out
        s, keep = p._struct()
        self._lib.spsw_glwarp_warp(self._handle(), byref(f.struct), byref(s),
                                   _fbuf(_background(background)),
                                   img.ctypes.data_as(_cdefs._u8P), w, h, img.strides[0])
        return img

    def __repr__(self):
        return "<spsw.GLWarp%s>" % (" closed" if self.closed else "")
