"""Rendering: :class:`Renderer` (``spsw_renderer_t``) and :func:`render`,
the whole pipeline in one call."""

import ctypes
from ctypes import byref

from . import _lib
from ._args import MAX_THREADS, _background, _mode, _number, _posint, _size, _supersample
from ._box import _box_struct, _crop_struct, _planes
from ._camera import _camera, _factor
from ._handle import _Handle
from ._image import Plane, _new_image
from ._lib import core
from ._tf import TransferFunction, _shading, default_tf_range
from ._volume import Volume
from ._warp import resolve_warp

_METHODS = {"shearwarp": _lib.SPSW_SHEARWARP, "raycast": _lib.SPSW_RAYCAST}


class Renderer(_Handle):
    """A render context (``spsw_renderer_t``): transfer function, shading,
    early-ray-termination threshold, worker threads.  One thread at a time.

    ``tf=None`` means the CLI's default transfer function for each volume
    rendered (:meth:`TransferFunction.for_volume`; for the projection modes
    the CLI's gray colormap with linear opacity over the same range).
    ``mode`` is "composite" (emission-absorption), "mip", "minip" or
    "average" (docs/PYTHON.md).  ``shading`` is True
    (the default Phong headlight), False (emission-absorption only) or a
    :class:`spsw.Shading` struct.
    """

    _destroy = core.spsw_renderer_destroy

    def __init__(self, tf=None, shading=True, ert=1.0, threads=1, mode="composite", crop=None,
                 clip_planes=None):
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
        self.mode = mode
        self.crop = crop
        self.clip_planes = clip_planes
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
        st = _shading(s)
        core.spsw_renderer_set_shading(self._handle(), byref(st))
        self._shading = st

    # ert and threads are alike in shape (`duplicates` pairs them), on purpose:
    # each checks its own range with its own message before its own C setter.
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
        if n < 0 or n > MAX_THREADS:
            raise ValueError("threads must be in 0..%d (0 = every processor), got %d" % (MAX_THREADS, n))
        core.spsw_renderer_set_threads(self._handle(), n)
        self._threads = core.spsw_renderer_get_threads(self._handle())

    @property
    def mode(self):
        """The render mode: "composite", "mip", "minip" or "average"."""
        return self._mode

    @mode.setter
    def mode(self, m):
        code = _mode(m)
        core.spsw_renderer_set_mode(self._handle(), code)
        self._mode, self._mode_code = m.lower(), code

    @property
    def crop(self):
        """The crop box ((x0, y0, z0), (x1, y1, z1)), half-open voxel indices,
        or None (spsw_renderer_set_crop: what a partition box with those
        bounds renders; render(parts=N) splits the crop)."""
        return self._crop

    @crop.setter
    def crop(self, crop):
        if crop is None:
            core.spsw_renderer_set_crop(self._handle(), None)
            self._crop = None
            return
        b = _crop_struct(crop)
        core.spsw_renderer_set_crop(self._handle(), byref(b))
        self._crop = (tuple(b.lo), tuple(b.hi))

    @property
    def clip_planes(self):
        """Up to 6 planes (a, b, c, d) in world coordinates; samples with
        a*x + b*y + c*z + d >= 0 are kept (spsw_renderer_set_clip_planes)."""
        return self._clip

    @clip_planes.setter
    def clip_planes(self, planes):
        arr, n = _planes(planes)
        core.spsw_renderer_set_clip_planes(self._handle(), arr, n)
        self._clip = [tuple(arr[i]) for i in range(n)]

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
        # the default is made once per data generation (generations are
        # unique across volumes) and mode: a new one every frame would make
        # every frame preprocess the volume again
        key = (volume.generation, self._mode_code)
        if self._own_tf is not None and getattr(self, "_own_tf_key", None) == key:
            return
        self._own_tf_key = key
        if self._mode_code == 0:
            tf = TransferFunction.for_volume(volume)
        else:   # a projection: the projected value as brightness (as the CLI)
            tf = TransferFunction.preset("gray", "linear", *default_tf_range(volume))
        core.spsw_renderer_set_tf(self._handle(), tf._handle())
        old, self._own_tf = self._own_tf, tf
        if old is not None:
            old.close()

    def _warp_opts(self, warp):
        """(warp fn or None, user pointer) for "cpu", "gl" or a GLWarp (see
        :func:`resolve_warp`; "gl" makes one context per renderer)."""
        ctx, self._gl = resolve_warp(warp, self._gl)
        if ctx is None:
            return None, None
        return ctx._fn(), ctx._handle()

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
               warp="cpu", step=0.5, background=(0.0, 0.0, 0.0, 1.0), supersample=1):
        """The whole pipeline (``spsw_render_image``): factor, partition into
        `parts` boxes, render each, composite in BSP order, warp.  Returns an
        :class:`Image` (h, w, 4) uint8; ``Image.stats`` and ``last_stats``
        hold the stage timings.  ``supersample`` S = 1..4: shear-warp with
        S x S base-plane pixels a voxel and S samples a voxel along the
        principal axis (docs/QUALITY.md)."""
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
        opts.supersample = _supersample(supersample)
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
        return self._box_plane(volume, f, box, core.spsw_box_footprint,
                               lambda fs, bs, ps: core.spsw_render_box(
                                   self._handle(), volume._handle(), fs, bs, ps))

    def raycast_box(self, volume, factor, box, step=0.5):
        """Ray-cast one box into its screen-space partial image (a Plane)."""
        f = _factor(factor)
        if not isinstance(volume, Volume):
            raise TypeError("raycast_box needs a spsw.Volume, got %s" % type(volume).__name__)
        step = _number(step, "step")
        if step <= 0:
            raise ValueError("step must be > 0, got %r" % step)
        return self._box_plane(volume, f, box, core.spsw_raycast_footprint,
                               lambda fs, bs, ps: core.spsw_raycast_box(
                                   self._handle(), volume._handle(), fs, bs, step, ps))

    def _box_plane(self, volume, f, box, footprint, draw):
        """What render_box and raycast_box share: a Plane over the box's
        rect as the C function `footprint` gives it (returned empty when the
        rect is), filled by ``draw(factor*, box*, plane*)``."""
        b = _box_struct(box)
        r = _lib.Rect()
        footprint(byref(f.struct), byref(b), byref(r))
        out = Plane.empty(r.x, r.y, max(r.w, 0), max(r.h, 0))
        if r.w <= 0 or r.h <= 0:
            return out
        self._use_tf_for(volume)
        volume._before_render()
        s, keep = out._struct(writable=True)
        draw(byref(f.struct), byref(b), byref(s))
        return out

    def __repr__(self):
        return "<spsw.Renderer%s>" % (" closed" if self.closed else "")


def render(volume, camera=None, tf=None, size=(512, 512), parts=1, method="shearwarp",
           warp="cpu", ert=1.0, threads=0, background=(0.0, 0.0, 0.0, 1.0), step=0.5,
           shading=True, mode="composite", crop=None, clip_planes=None, supersample=1):
    """Render a volume to an (h, w, 4) uint8 :class:`Image`.

    The keywords mean what the CLI's options mean: ``camera`` defaults to
    ``Camera.orbit(30, 20)``; ``tf=None`` is the CLI's default transfer
    function; ``parts`` boxes; ``method`` "shearwarp" or "raycast" (``step``
    in voxels); ``warp`` "cpu" or "gl" (OSMesa, needs libspsw-gl); ``ert``
    the early-ray-termination threshold (1.0 = off); ``background`` RGBA in
    [0, 1]; ``shading`` False = --no-shading; ``mode`` "composite", "mip",
    "minip" or "average" (--mode); ``crop`` a box ((x0, y0, z0), (x1, y1,
    z1)) of voxel indices (--crop) and ``clip_planes`` up to 6 (a, b, c, d)
    world planes (--clip); ``supersample`` 1..4 the shear-warp quality
    (--supersample).
    """
    with Renderer(tf, shading=shading, ert=ert, threads=threads, mode=mode, crop=crop,
                  clip_planes=clip_planes) as r:
        return r.render(volume, camera, size=size, parts=parts, method=method, warp=warp,
                        step=step, background=background, supersample=supersample)
