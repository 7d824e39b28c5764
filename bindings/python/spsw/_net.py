"""The ZeroMQ server and render nodes of libspsw-net (include/spsw_net.h)."""

import ctypes
import os
import subprocess
import sys
from ctypes import byref

import numpy as np

from . import _cdefs, _lib
from ._args import _background, _fbuf, _float_n, _int3, _mode, _number, _posint, _size, _supersample
from ._box import Box, _box_from, _box_struct, _crop_struct, _planes
from ._camera import Factor, _camera
from ._handle import _Handle
from ._image import Image, Plane, _new_image
from ._tf import TransferFunction, _shading, default_tf_range
from ._volume import _DTYPES, Volume
from ._warp import resolve_warp

_LEVELS = {"error": _cdefs.SPSW_LOG_ERROR, "warn": _cdefs.SPSW_LOG_WARN,
           "info": _cdefs.SPSW_LOG_INFO, "debug": _cdefs.SPSW_LOG_DEBUG}
_LEVEL_NAMES = {v: k for k, v in _LEVELS.items()}


def _net():
    return _lib.load_layer("spsw-net", dict(_cdefs.NET_API, **_cdefs.INSITU_API),
                           "spsw.Server/spsw.Node", "libzmq")


def available():
    """True if libspsw-net loads."""
    try:
        _net()
        return True
    except _lib.LayerUnavailable:
        return False


def _log_callback(log):
    """A C log callback calling log(level_name, line); exceptions are swallowed
    (they cannot cross the C frames)."""
    if log is None:
        return _cdefs.LOG_FN()
    if not callable(log):
        raise TypeError("log must be a callable log(level, line) or None, got %r" % (log,))

    def cb(user, level, line):
        try:
            log(_LEVEL_NAMES.get(level, str(level)), (line or b"").decode("utf-8", "replace"))
        except Exception:
            pass
    return _cdefs.LOG_FN(cb)


def _level(level):
    if level not in _LEVELS:
        raise ValueError("log_level must be one of %s, got %r" % (sorted(_LEVELS), level))
    return _LEVELS[level]


def _stats(lib, fn, ptr):
    st = _cdefs.out_struct(_cdefs.NetStats)
    fn(ptr, byref(st))
    return {k: int(getattr(st, k)) for k, _ in _cdefs.NetStats._fields_}


_CURVE_KEYS = ("server_public", "server_secret", "client_public", "client_secret")


def _curve(curve, opts_curve):
    """Fill spsw_net_curve_t from a dict of Z85 keys; returns the bytes kept
    alive by the caller."""
    if curve is None:
        return ()
    if not isinstance(curve, dict):
        raise TypeError("curve must be a dict with keys %s, got %r" % (", ".join(_CURVE_KEYS),
                                                                      curve))
    unknown = set(curve) - set(_CURVE_KEYS)
    if unknown:
        raise ValueError("unknown curve keys %s (use %s)" % (sorted(unknown),
                                                            ", ".join(_CURVE_KEYS)))
    keep = []
    for k in _CURVE_KEYS:
        v = curve.get(k)
        if v is None:
            continue
        if isinstance(v, str):
            v = v.encode()
        if not isinstance(v, bytes) or len(v) != 40:
            raise ValueError("curve %s must be a 40-character Z85 key" % k)
        keep.append(v)
        setattr(opts_curve, k, v)
    return tuple(keep)


def _timeout(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise TypeError("%s must be an integer number of milliseconds, got %r" % (what, v))
    return int(v)


class Server(_Handle):
    """The paper's server (``spsw_server_t``) in file mode: it partitions
    ``volume`` over ``nodes`` render nodes, sends every node its box, and per
    frame sends the camera, receives the composited base plane and warps it.

    ``Server(volume, nodes, bind="tcp://127.0.0.1:*", tf=None, ...)``; read
    ``endpoint`` for the bound port, start the nodes (:meth:`Node.spawn`, or
    :class:`Node` objects in threads), then :meth:`start` and
    :meth:`render`.  ``tf=None``: the CLI's default for the volume.
    In situ, ``volume=None``: the nodes are :meth:`Node.insitu` objects that
    declare the blocks their simulation holds; give ``domain`` (x, y, z) and
    ``spacing`` for the cameras, and ``tf`` (``tf=None``: the default over
    ``value_range``, 0..255 unless given).
    ``log(level, line)`` receives the library's log lines; ``curve`` is a
    dict of Z85 keys (server_public, server_secret, client_public,
    client_secret; see spsw_net_curve_t) for CURVE security.  Closing the
    server (or leaving its ``with`` block) sends STOP to the nodes.
    """

    def __init__(self, volume, nodes, bind="tcp://127.0.0.1:*", tf=None, shading=True,
                 ert=1.0, warp="cpu", startup_timeout_ms=60000, frame_timeout_ms=5000,
                 heartbeat_ms=1000, log=None, log_level="info", curve=None, domain=None,
                 spacing=None, value_range=(0.0, 255.0), mode="composite", crop=None,
                 clip_planes=None, method="shearwarp", step=0.5, compositing="tree"):
        self._ptr = None
        lib = _net()
        if volume is None:
            # in situ: the nodes hold the data; the camera needs the domain
            if domain is None:
                raise ValueError("an in-situ Server (volume=None) needs domain=(x, y, z) "
                                 "(and spacing=) to resolve cameras")
            self._geometry = (_int3(domain, "domain", 2),
                              (1.0, 1.0, 1.0) if spacing is None
                              else _float_n(spacing, 3, "spacing", True))
        elif not isinstance(volume, Volume):
            raise TypeError("Server needs a spsw.Volume (or None for in situ), got %s"
                            % type(volume).__name__)
        else:
            self._geometry = None
        self._value_range = _float_n(value_range, 2, "value_range")
        opts = _cdefs.ServerOpts()
        lib.spsw_server_opts_default(byref(opts))
        if not isinstance(bind, str):
            raise TypeError("bind must be an endpoint string, got %r" % (bind,))
        self._bind = bind.encode()
        opts.bind = self._bind
        opts.nodes = _posint(nodes, "nodes")
        opts.volume = volume._handle() if volume is not None else None
        opts.startup_timeout_ms = _timeout(startup_timeout_ms, "startup_timeout_ms")
        opts.frame_timeout_ms = _timeout(frame_timeout_ms, "frame_timeout_ms")
        opts.heartbeat_ms = _timeout(heartbeat_ms, "heartbeat_ms")
        self._curve = _curve(curve, opts.curve)
        self._log = _log_callback(log)
        opts.log = self._log
        opts.log_level = _level(log_level)
        ptr = _cdefs.ServerP()
        err = _lib.errbuf()
        lib.spsw_server_create(byref(ptr), byref(opts), err, len(err))
        self._ptr = ptr
        self._lib = lib
        self._volume = volume
        self.nodes = opts.nodes
        self._tf = None
        self._gl = None
        self._warp_keep = None
        self.last_stats = None
        self._mode = "composite"
        self.set_mode(mode)
        self.set_crop(crop)
        self.set_clip_planes(clip_planes)
        self.set_method(method, step)
        self.set_compositing(compositing)
        self.set_tf(tf)
        self.set_shading(shading)
        self.set_ert(ert)
        self.set_warp(warp)

    # --- life cycle
    def close(self):
        """Send STOP to the nodes and free the server (idempotent)."""
        super().close()
        gl, self._gl = getattr(self, "_gl", None), None
        if gl is not None:
            gl.close()

    def _free(self, p):
        self._lib.spsw_server_destroy(p)

    @property
    def endpoint(self):
        """The bound endpoint with its real port, for the nodes to connect to."""
        return self._lib.spsw_server_endpoint(self._handle()).decode()

    @property
    def errmsg(self):
        return self._lib.spsw_server_errmsg(self._handle()).decode("utf-8", "replace")

    def start(self):
        """Wait for the nodes to register, assign boxes, send the blocks."""
        self._lib.spsw_server_start(self._handle())

    def poll(self, timeout_ms=0):
        """Between frames: answer CURVE handshakes and drop what arrives,
        for timeout_ms (wait here rather than sleep)."""
        _lib.need(self._lib, "spsw_server_poll")(self._handle(),
                                                 _timeout(timeout_ms, "timeout_ms"))

    def stop(self):
        """Send STOP to every node (idempotent)."""
        self._lib.spsw_server_stop(self._handle())

    # --- settings
    def set_mode(self, mode):
        """The render mode of the next frames: "composite", "mip", "minip" or
        "average" (spsw_server_set_mode).  Give the transfer function after
        it: set_tf(None) picks the mode's default (gray, linear opacity for a
        projection, as spsw.render)."""
        self._lib.spsw_server_set_mode(self._handle(), _mode(mode))
        self._mode = mode.lower()

    def set_method(self, method, step=0.5):
        """"shearwarp" (default) or "raycast": the nodes ray-cast their boxes
        into screen-space images every ``step`` voxels (spsw_server_set_method)."""
        codes = {"shearwarp": 0, "raycast": 1}
        if method not in codes:
            raise ValueError('method must be "shearwarp" or "raycast", got %r' % (method,))
        step = _number(step, "step")
        if not 0.01 <= step <= 16:
            raise ValueError("step must be in [0.01, 16] voxels, got %r" % step)
        self._lib.spsw_server_set_method(self._handle(), codes[method], step)

    _COMPOSITING = ("tree", "swap", "auto")

    def set_compositing(self, compositing):
        """How the nodes composite the next frames (spsw_server_set_compositing):
        "tree" (default: the paper's binary tree), "swap" (binary swap, the
        server gathers the pieces; the same image) or "auto" (by image size
        and node count, docs/BENCH.md).  Swap needs a balanced partition and
        no replaced node: otherwise the frame runs on the tree (logged)."""
        if compositing not in self._COMPOSITING:
            raise ValueError('compositing must be "tree", "swap" or "auto", got %r' % (compositing,))
        self._lib.spsw_server_set_compositing(self._handle(), self._COMPOSITING.index(compositing))

    @property
    def compositing(self):
        """The setting of set_compositing: "tree", "swap" or "auto"."""
        return self._COMPOSITING[self._lib.spsw_server_get_compositing(self._handle())]

    @property
    def last_compositing(self):
        """The schedule the last frame ran on: "tree" or "swap" ("tree"
        before any frame)."""
        return self._COMPOSITING[self._lib.spsw_server_last_compositing(self._handle())]

    def set_supersample(self, supersample):
        """Shear-warp quality S = 1..4 of the next frames, as render(supersample=)
        (spsw_server_set_supersample)."""
        self._lib.spsw_server_set_supersample(self._handle(), _supersample(supersample))

    def set_crop(self, crop):
        """Crop box of the next frames (as Renderer.crop; the nodes render
        their box ∩ crop, the partition stays the start-up one)."""
        self._lib.spsw_server_set_crop(self._handle(),
                                       None if crop is None else byref(_crop_struct(crop)))

    def set_clip_planes(self, planes):
        """Clip planes of the next frames (as Renderer.clip_planes)."""
        arr, n = _planes(planes)
        self._lib.spsw_server_set_clip_planes(self._handle(), arr, n)

    def set_tf(self, tf):
        if tf is None:
            rng = (default_tf_range(self._volume) if self._volume is not None
                   else self._value_range)
            if self._mode != "composite":
                tf = TransferFunction.preset("gray", "linear", *rng)
            else:
                tf = (TransferFunction.for_volume(self._volume) if self._volume is not None
                      else TransferFunction.default(*self._value_range))
        if not isinstance(tf, TransferFunction):
            raise TypeError("tf must be a spsw.TransferFunction or None, got %s"
                            % type(tf).__name__)
        self._lib.spsw_server_set_tf(self._handle(), tf._handle())
        self._tf = tf

    def set_shading(self, shading):
        self._lib.spsw_server_set_shading(self._handle(), byref(_shading(shading)))

    def set_ert(self, threshold):
        t = _number(threshold, "ert")
        if not 0.0 < t <= 1.0:
            raise ValueError("ert must be in (0, 1], got %r" % t)
        self._lib.spsw_server_set_ert(self._handle(), t)

    def set_warp(self, warp):
        """"cpu", "gl" or a spsw.GLWarp (see :func:`spsw._warp.resolve_warp`;
        "gl" makes one context per server)."""
        ctx, self._gl = resolve_warp(warp, self._gl)
        if ctx is None:
            self._lib.spsw_server_set_warp(self._handle(), _cdefs.WARP_FN(), None)
        else:
            self._lib.spsw_server_set_warp(self._handle(), ctx._fn(),
                                           ctypes.cast(ctx._handle(), ctypes.c_void_p))
        self._warp_keep = ctx

    # --- frames
    def render(self, camera=None, size=(512, 512), background=(0.0, 0.0, 0.0, 1.0)):
        """Render one frame on the nodes; returns an :class:`spsw.Image`
        (stats in ``Image.stats`` and ``last_stats``).  A node that is gone
        or late raises :class:`spsw.Error` (SPSW_ENODE / SPSW_ETIMEOUT)
        naming it; the server stays usable."""
        w, h = _size(size)
        if self._volume is not None:
            cam = _camera(camera).struct(self._volume, (w, h))
        else:
            cam = _camera(camera).struct(self._geometry[0], (w, h), spacing=self._geometry[1])
        img = _new_image(w, h)
        st = _cdefs.out_struct(_cdefs.ServerFrameStats)
        self._lib.spsw_server_render_frame(self._handle(), byref(cam),
                                           _fbuf(_background(background)),
                                           img.ctypes.data_as(_cdefs._u8P), img.strides[0],
                                           byref(st))
        stats = {k: getattr(st, k) for k, _ in _cdefs.ServerFrameStats._fields_
                 if k != "final_rect"}
        r = st.final_rect
        stats["final_rect"] = (r.x, r.y, r.w, r.h)
        img.stats = stats
        self.last_stats = stats
        return img

    def last_base(self):
        """(Plane, Factor) of the last frame: a copy of the composited base
        plane and the view's factorisation."""
        pp = ctypes.POINTER(_cdefs.PlaneStruct)()
        fp = ctypes.POINTER(_cdefs.FactorStruct)()
        self._lib.spsw_server_last_base(self._handle(), byref(pp), byref(fp))
        p = pp.contents
        if p.w > 0 and p.h > 0:
            rows = np.ctypeslib.as_array(p.rgba, shape=(p.h, p.stride))
            rgba = rows[:, :4 * p.w].reshape(p.h, p.w, 4).copy()
        else:
            rgba = np.zeros((max(p.h, 0), max(p.w, 0), 4), dtype=np.float32)
        f = Factor.__new__(Factor)
        f.struct = _cdefs.FactorStruct()
        ctypes.pointer(f.struct)[0] = fp.contents
        f.size = (f.struct.camera.width, f.struct.camera.height)
        return Plane(rgba, p.x, p.y), f

    # --- in situ, scheduled on simulation steps (spsw.InSitu ranks)
    def insitu_enable(self, lead=0):
        """Schedule frames on the ranks' simulation steps (call before
        start; the ranks are :class:`spsw.InSitu` objects).  lead: report
        periods ahead of the newest reported step (0: the default, 2)."""
        _lib.need(self._lib, "spsw_server_insitu_enable")(self._handle(),
                                                          _posint(lead, "lead", 0))

    def render_step(self, camera=None, size=(512, 512), background=(0.0, 0.0, 0.0, 1.0),
                    min_step=0, retries=8):
        """Render the running simulation at the first step >= max(min_step,
        newest reported step + lead * K) that all ranks reach.  Returns an
        Image whose ``stats`` include ``step`` (the step shown) and the
        scheduling info, or None when the simulation has ended.  A frame
        skipped because a rank had passed its step is retried (the server
        raises its lead) up to `retries` times, then Error SPSW_ETIMEOUT."""
        fn = _lib.need(self._lib, "spsw_server_render_step")
        w, h = _size(size)
        if self._volume is not None:
            cam = _camera(camera).struct(self._volume, (w, h))
        else:
            cam = _camera(camera).struct(self._geometry[0], (w, h), spacing=self._geometry[1])
        if isinstance(min_step, bool) or not isinstance(min_step, (int, np.integer)) \
                or min_step < 0:
            raise ValueError("min_step must be an integer >= 0, got %r" % (min_step,))
        retries = _posint(retries, "retries", 0)
        bg = _fbuf(_background(background))
        img = _new_image(w, h)
        info = _cdefs.out_struct(_cdefs.ServerStepInfo)
        st = _cdefs.out_struct(_cdefs.ServerFrameStats)
        for _ in range(retries + 1):
            rc = fn(self._handle(), byref(cam), bg, img.ctypes.data_as(_cdefs._u8P),
                    img.strides[0], int(min_step), byref(info), byref(st))
            if rc == 1:
                return None
            if rc == 0:
                stats = {k: getattr(st, k) for k, _ in _cdefs.ServerFrameStats._fields_
                         if k != "final_rect"}
                r = st.final_rect
                stats["final_rect"] = (r.x, r.y, r.w, r.h)
                stats.update({k: getattr(info, k) for k, _ in _cdefs.ServerStepInfo._fields_})
                img.stats = stats
                self.last_stats = stats
                return img
        raise _lib.Error(-10,  # SPSW_ETIMEOUT
                         "%d frames in a row were skipped (a rank had passed the step)"
                         % (retries + 1), "spsw_server_render_step")

    def insitu_range(self):
        """(vmin, vmax): union of the ranks' latest reported value ranges,
        or None before the first reports."""
        fn = _lib.need(self._lib, "spsw_server_insitu_range")
        lo, hi = ctypes.c_double(), ctypes.c_double()
        try:
            fn(self._handle(), byref(lo), byref(hi))
        except _lib.Error as e:
            if e.name == "SPSW_ESTATE":
                return None
            raise
        return lo.value, hi.value

    def node_info(self, i):
        """Registration info of node i: dict of index, pid, host, endpoint,
        owned and ghost boxes."""
        info = _cdefs.out_struct(_cdefs.ServerNodeInfo)
        self._lib.spsw_server_node_info(self._handle(), _posint(i, "i", 0), byref(info))
        return {"index": info.index, "pid": info.pid, "host": info.host.decode(),
                "endpoint": info.endpoint.decode(), "owned": _box_from(info.owned),
                "ghost": _box_from(info.ghost)}

    @property
    def stats(self):
        """Message counters (dict of spsw_net_stats_t)."""
        return _stats(self._lib, self._lib.spsw_server_get_stats, self._handle())

    def __repr__(self):
        if self.closed:
            return "<spsw.Server closed>"
        return "<spsw.Server %s nodes=%d>" % (self.endpoint, self.nodes)


class Node(_Handle):
    """A render node (``spsw_node_t``): ``Node(connect)`` binds its peer
    socket, connects to the server at ``connect`` and registers.  Drive it
    with :meth:`run` (until the server says STOP) or :meth:`poll`;
    ``curve`` as for :class:`Server` (nodes need the cluster key pair).  The
    calls release the GIL, so nodes can run in Python threads; or start
    them as processes with :meth:`Node.spawn`."""

    def __init__(self, connect, listen="tcp://127.0.0.1:*", threads=1,
                 server_timeout_ms=10000, log=None, log_level="info", curve=None):
        self._ptr = None
        lib = _net()
        opts = self._opts(lib, connect, listen, threads, server_timeout_ms, log, log_level,
                          curve)
        ptr = _cdefs.NodeP()
        err = _lib.errbuf()
        lib.spsw_node_create(byref(ptr), byref(opts), err, len(err))
        self._ptr = ptr
        self._lib = lib

    @classmethod
    def insitu(cls, connect, block, owned, listen="tcp://127.0.0.1:*", threads=1,
               server_timeout_ms=10000, log=None, log_level="info", curve=None):
        """In situ: a node that renders `block` (a spsw.Volume wrapping a
        rank's array with its halo: offset = the array's global start,
        domain = the global grid) in place, owning the Box `owned` (no halo).
        A new time step is ``block.set_data(array)`` between polls.  The
        server must be in situ (``Server(None, ...)``); it checks that the
        declared boxes tile the domain and that the halos cover the ghost
        ranges."""
        if not isinstance(block, Volume):
            raise TypeError("insitu needs block=spsw.Volume(array, offset=..., domain=...), "
                            "got %s" % type(block).__name__)
        self = cls.__new__(cls)
        self._ptr = None
        lib = _net()
        opts = self._opts(lib, connect, listen, threads, server_timeout_ms, log, log_level,
                          curve)
        box = _box_struct(owned)
        ptr = _cdefs.NodeP()
        err = _lib.errbuf()
        _lib.need(lib, "spsw_node_create_insitu")(byref(ptr), byref(opts), block._handle(),
                                                  byref(box), err, len(err))
        self._ptr = ptr
        self._lib = lib
        self._block = block       # must outlive the node
        return self

    def _opts(self, lib, connect, listen, threads, server_timeout_ms, log, log_level, curve):
        if not isinstance(connect, str) or not isinstance(listen, str):
            raise TypeError("connect and listen must be endpoint strings")
        opts = _cdefs.NodeOpts()
        lib.spsw_node_opts_default(byref(opts))
        self._strings = (connect.encode(), listen.encode())
        opts.connect, opts.listen = self._strings
        opts.threads = _posint(threads, "threads")
        opts.server_timeout_ms = _timeout(server_timeout_ms, "server_timeout_ms")
        self._curve = _curve(curve, opts.curve)
        self._log = _log_callback(log)
        opts.log = self._log
        opts.log_level = _level(log_level)
        return opts

    # _free, endpoint, errmsg: the shape of Server's, on purpose (`duplicates`
    # pairs them), over the node's own C functions.
    def _free(self, p):
        self._lib.spsw_node_destroy(p)

    @property
    def endpoint(self):
        return self._lib.spsw_node_endpoint(self._handle()).decode()

    @property
    def index(self):
        """Node index assigned by the server, -1 before assignment."""
        return self._lib.spsw_node_index(self._handle())

    @property
    def errmsg(self):
        return self._lib.spsw_node_errmsg(self._handle()).decode("utf-8", "replace")

    def poll(self, timeout_ms=100):
        """Handle what arrives within timeout_ms; True when the server sent
        STOP, False to keep polling; raises spsw.Error when the server is gone."""
        return self._lib.spsw_node_poll(self._handle(), _timeout(timeout_ms, "timeout_ms")) == 1

    def run(self):
        """Serve until the server sends STOP."""
        self._lib.spsw_node_run(self._handle())

    @property
    def stats(self):
        return _stats(self._lib, self._lib.spsw_node_get_stats, self._handle())

    @staticmethod
    def spawn(connect, threads=1, server_timeout_ms=10000, python=None, **popen):
        """Start a node in a new Python process (``python -m spsw.node``);
        returns the subprocess.Popen.  The child finds the same libraries
        (SPSW_LIBRARY_PATH is set to this process's library directory)."""
        env = dict(popen.pop("env", None) or os.environ)
        libdir = os.path.dirname(os.path.abspath(_lib.CORE_PATH)) if os.sep in _lib.CORE_PATH \
            else None
        if libdir:
            env["SPSW_LIBRARY_PATH"] = os.pathsep.join(
                [libdir] + [d for d in env.get("SPSW_LIBRARY_PATH", "").split(os.pathsep) if d])
        pkg_parent = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env["PYTHONPATH"] = os.pathsep.join(
            [pkg_parent] + [d for d in env.get("PYTHONPATH", "").split(os.pathsep) if d])
        cmd = [python or sys.executable, "-m", "spsw.node", "--connect", connect,
               "--threads", str(_posint(threads, "threads")),
               "--server-timeout-ms", str(_timeout(server_timeout_ms, "server_timeout_ms"))]
        return subprocess.Popen(cmd, env=env, **popen)

    def __repr__(self):
        if self.closed:
            return "<spsw.Node closed>"
        return "<spsw.Node %s index=%d>" % (self.endpoint, self.index)


class InSitu(_Handle):
    """A simulation rank that renders its block in place, scheduled on its
    time steps (``spsw_insitu_t``).

    ``InSitu(connect, array, owned, domain, origin=None, halo=None, ...)``:
    ``array`` is the rank's numpy array (nz, ny, nx) with its halo, used in
    place (any strides); ``owned`` the :class:`spsw.Box` the rank owns
    (global, no halo); ``domain`` the global grid (x, y, z).  Where the array
    sits: ``origin`` = global index (x, y, z) of ``array[0, 0, 0]`` (may be
    negative for periodic halos), or ``halo`` = a uniform width (int or per
    axis), or neither when the array is exactly the owned box.  The renderer
    needs one voxel below and two above the owned box (clipped to the
    domain); where the array is thinner (any halo, 0 included) the ranks
    exchange the missing layers at every rendered step (docs/INSITU.md).
    ``rank``: the simulation's own number for this rank (its MPI rank),
    shown in every message of the server and the peers that names it.

    Call :meth:`step` once per time step on every rank with the same step
    numbers, after the array holds that step; the server
    (``Server(None, n, domain=...)`` + :meth:`Server.insitu_enable`) asks for
    frames with :meth:`Server.render_step`.
    """

    def __init__(self, connect, array, owned, domain, origin=None, halo=None, spacing=None,
                 every=1, stall_ms=50, report_range=True, listen="tcp://127.0.0.1:*",
                 threads=1, server_timeout_ms=10000, log=None, log_level="info", curve=None,
                 rank=None):
        self._ptr = None
        lib = _net()
        create = _lib.need(lib, "spsw_insitu_create")
        arr, copied = Volume._check_array(array)
        if copied:
            raise ValueError("InSitu needs an array the core can address in place (no "
                             "broadcast or misaligned strides)")
        if not isinstance(owned, Box):
            raise TypeError("owned must be a spsw.Box, got %s" % type(owned).__name__)
        domain = _int3(domain, "domain", 2)
        nz, ny, nx = arr.shape
        dims = (nx, ny, nz)
        odims = owned.dims
        if origin is not None and halo is not None:
            raise ValueError("give origin or halo, not both")
        if origin is not None:
            origin = _int3(origin, "origin")
        elif halo is not None:
            hw = (halo,) * 3 if isinstance(halo, (int, np.integer)) else halo
            hw = _int3(hw, "halo", 0)
            origin = tuple(l - w for l, w in zip(owned.lo, hw))
        else:
            origin = owned.lo
        halo_lo = tuple(l - o for l, o in zip(owned.lo, origin))
        halo_hi = tuple(o + d - h for o, d, h in zip(origin, dims, owned.hi))
        if min(halo_lo + halo_hi) < 0 or any(d <= 0 for d in odims):
            raise ValueError("the array (dims %r at origin %r) does not contain the owned box "
                             "%r..%r" % (dims, origin, owned.lo, owned.hi))
        blk = _cdefs.InsituBlock()
        blk.data = arr.ctypes.data
        blk.dtype = _DTYPES[arr.dtype]
        sz, sy, sx = arr.strides
        blk.strides[:] = (sx, sy, sz)
        blk.owned_lo[:] = owned.lo
        blk.owned_hi[:] = owned.hi
        blk.halo_lo[:] = halo_lo
        blk.halo_hi[:] = halo_hi
        blk.domain[:] = domain
        blk.spacing[:] = (1.0, 1.0, 1.0) if spacing is None else \
            _float_n(spacing, 3, "spacing", True)
        opts = _cdefs.InsituOpts()
        lib.spsw_insitu_opts_default(byref(opts))
        node = Node.__new__(Node)
        opts.node = node._opts(lib, connect, listen, threads, server_timeout_ms, log, log_level,
                               curve)
        self._keep_opts = node          # owns the strings and the log callback
        if rank is not None:            # the rank's own number (MPI rank), shown in messages
            if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or rank < 0:
                raise ValueError("rank must be an integer >= 0, got %r" % (rank,))
            opts.node.user_rank = int(rank)
        opts.every = _posint(every, "every")
        opts.stall_ms = _timeout(stall_ms, "stall_ms")
        opts.report_range = 1 if report_range else 0
        ptr = _cdefs.InsituP()
        err = _lib.errbuf()
        create(byref(ptr), byref(opts), byref(blk), err, len(err))
        self._ptr = ptr
        self._lib = lib
        self._array = arr
        self._layout = (arr.shape, arr.strides, arr.dtype)

    def close(self):
        """Tell the server the simulation ends (best effort) and free."""
        super().close()

    def _free(self, p):
        self._lib.spsw_insitu_destroy(p)

    _RESULT = {0: None, _cdefs.SPSW_INSITU_RENDERED: "rendered",
               _cdefs.SPSW_INSITU_STOPPED: "stopped"}

    def step(self, step, array=None):
        """After the array holds time step `step` (increasing, the same on
        every rank): render if a frame was scheduled for it, handle
        messages.  `array`: this step's array if it moved (same layout).
        Returns None, "rendered" or "stopped"; raises spsw.Error (SPSW_ENET:
        the server is gone -- the simulation may go on without it)."""
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
            raise ValueError("step must be an integer >= 0, got %r" % (step,))
        ptr = None
        if array is not None:
            arr, copied = Volume._check_array(array)
            if copied or (arr.shape, arr.strides, arr.dtype) != self._layout:
                raise ValueError("step(array=...) needs the same shape, strides and dtype as "
                                 "the first array %r" % (self._layout,))
            ptr = ctypes.c_void_p(arr.ctypes.data)
            self._array = arr
        return self._RESULT[self._lib.spsw_insitu_step(self._handle(), int(step), ptr)]

    def poll(self, timeout_ms=0):
        """Handle messages for up to timeout_ms without a new step."""
        return self._RESULT[self._lib.spsw_insitu_poll(self._handle(),
                                                      _timeout(timeout_ms, "timeout_ms"))]

    @property
    def index(self):
        return self._lib.spsw_node_index(self._lib.spsw_insitu_node(self._handle()))

    @property
    def stats(self):
        st = _cdefs.out_struct(_cdefs.InsituStats)
        self._lib.spsw_insitu_get_stats(self._handle(), byref(st))
        return {k: getattr(st, k) for k, _ in _cdefs.InsituStats._fields_}

    def __repr__(self):
        return "<spsw.InSitu%s>" % (" closed" if self.closed else " index=%d" % self.index)


__all__ = ["Server", "Node", "InSitu", "available", "Image"]
