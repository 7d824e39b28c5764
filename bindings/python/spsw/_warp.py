"""The warp step: :func:`resolve_warp`, the one place that decides between
the core's CPU warp and the OpenGL (OSMesa) warp of libspsw-gl, and
:func:`warp`, which warps a base plane to the screen."""

from ctypes import byref

from . import _lib
from ._args import _background, _fbuf
from ._camera import _factor
from ._gl import GLWarp
from ._image import _new_image, _plane
from ._lib import core


def resolve_warp(warp, own=None):
    """Which warp a call uses, for every caller that takes a ``warp=``
    argument (:meth:`Renderer.render`, :func:`spsw.render`, :func:`warp`,
    :class:`spsw.Server`).  Returns ``(ctx, own)``: ``ctx`` is the
    :class:`GLWarp` to warp with, or None for the core's CPU warp
    (``spsw_warp_cpu``); ``own`` is the context the caller owns after the
    call.

    * ``None`` or ``"cpu"``: the CPU warp; ``own`` is returned unchanged.
    * ``"gl"``: an OSMesa context owned by the caller: ``own`` when the
      caller already made one (a renderer or a server reuses its context
      across frames), else a new ``GLWarp()``, which is then also the new
      ``own``; the caller closes it when it is closed itself (or, for a
      one-off call, at once).
    * a :class:`GLWarp`: that context, borrowed; the caller must not close
      it, and ``own`` is returned unchanged.
    * anything else: ValueError.

    Fallback policy: there is none.  ``"gl"`` never turns into the CPU warp
    behind the caller's back: without libspsw-gl ``GLWarp()`` raises
    :class:`spsw.LayerUnavailable`, and where OSMesa cannot make a usable
    context it raises :class:`spsw.Error` (SPSW_ENOGL), both at this call,
    before anything is rendered.  A caller that prefers the CPU warp then
    catches those and passes ``"cpu"``.  (The CLI, examples/spsw-render.c,
    does fall back, with a warning on stderr; a library neither prints nor
    changes the warp it was asked for.)
    """
    if warp is None or warp == "cpu":
        return None, own
    if warp == "gl":
        if own is None:
            own = GLWarp()
        return own, own
    if isinstance(warp, GLWarp):
        return warp, own
    raise ValueError('warp must be "cpu", "gl" or a spsw.GLWarp, got %r' % (warp,))


def warp(factor, plane, background=(0.0, 0.0, 0.0, 1.0), warp="cpu"):
    """Warp a (full or partial) base plane to the screen; returns an Image of
    the factor's screen size.  ``warp``: see :func:`resolve_warp` ("gl"
    makes a context for this call only)."""
    f = _factor(factor)
    p = _plane(plane, "plane")
    w, h = f.size
    img = _new_image(w, h)
    s, keep = p._struct()
    bg = _fbuf(_background(background))
    ctx, own = resolve_warp(warp)
    if ctx is None:
        core.spsw_warp_cpu(byref(f.struct), byref(s), bg, img.ctypes.data_as(_lib._u8P), w, h,
                           img.strides[0])
        return img
    try:
        ctx.warp(f, p, background, out=img)
    finally:
        if own is not None:
            own.close()
    return img
