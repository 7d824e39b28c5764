"""``spsw-view FILE`` (``python -m spsw.view FILE``): an interactive viewer in
the browser (docs/VIEW.md).

The process serves one page (package data ``spsw/view_static/``) and one
WebSocket on 127.0.0.1 (``--bind`` for other addresses).  Every request and
the WebSocket must carry the random token of the printed URL (query
``token=`` or the cookie the page sets), so that nobody else on the machine
or the network can drive the renderer or read the data.

The page sends small JSON messages (orbit, pan, zoom, named view, transfer
function, mode, ...); they update the session's state at once, and a render
loop renders only the newest state: while the mouse moves, JPEG frames
(interactive quality), and once it stops one PNG frame at full quality.  A
frame goes back as one binary WebSocket message: a 4-byte big-endian length,
a JSON header (sequence number, camera, stage timings), the encoded image.

Rendering is in-process (``spsw.Renderer``) or, with ``--nodes N``, through a
``spsw.Server`` and N spawned ``python -m spsw.node`` processes, or, with
``--connect ENDPOINT``, through a running ``spsw-server --serve`` (its control
channel, spsw._control).  All rendering happens on one worker thread (one
spsw object per thread).

``spsw-view --insitu ENDPOINT`` (or ``--connect-file FILE`` without a volume)
attaches to a running ``spsw-insitu-server --control``: the page shows the
newest frame of the simulation as it computes (step and simulation time in
the header), and the camera, mode and transfer function chosen in the page
go to the simulation's server, taking effect at its next rendered step.

aiohttp (and Pillow, for JPEG) are needed only here and are imported when
the viewer starts: ``pip install aiohttp pillow``.
"""

import argparse
import asyncio
import dataclasses
import hmac
import io
import json
import math
import os
import secrets
import signal
import socket
import struct
import sys
import threading
import time
import webbrowser
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _lib
from ._args import MAX_SUPERSAMPLE
from ._camera import Camera, view_names
from ._control import ControlClient, ControlRefused, read_connect_file
from ._image import encode_png
from ._net import Node, Server
from ._render import Renderer
from ._tf import TransferFunction, colormaps, default_tf_range, tf_presets
from ._volume import read_volume

STATIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "view_static")
MODES = ("composite", "mip", "minip", "average")
METHODS = ("shearwarp", "raycast")
OPACITIES = ("default", "linear", "sigmoid:0.5,0.1", "sigmoid:0.3,0.1", "ramp:0.2,0.6",
             "ramp:0.4,0.8", "step:0.3", "linear*0.3")
MAX_SIDE = 2048          # largest image side the page may ask for
MAX_PARTS = 64
MAX_MESSAGE = 4096       # bytes of one page message
RATE = 400.0             # messages per second a page may send (token bucket) ...
BURST = 800.0            # ... with this burst; the excess is dropped and reported
ORBIT_DEG_PER_PX = 0.4


class BadRequest(ValueError):
    """A message from the page that is refused (sent back as an error)."""


# --------------------------------------------------------------------------
# camera maths on spsw_camera_t (world -> eye, row-major, eye looks down -z)

def _mat(cam):
    return np.array(cam.view[:], dtype=np.float64).reshape(4, 4)


def _set_mat(cam, m):
    cam.view[:] = [float(v) for v in m.reshape(16)]


def _rot(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    r = np.eye(4)
    if axis == "x":
        r[1, 1], r[1, 2], r[2, 1], r[2, 2] = c, -s, s, c
    else:  # y
        r[0, 0], r[0, 2], r[2, 0], r[2, 2] = c, s, -s, c
    return r


def _trans(t):
    m = np.eye(4)
    m[:3, 3] = t
    return m


def camera_to_json(cam):
    return {"view": list(cam.view[:]), "projection": int(cam.projection),
            "fov_deg": float(cam.fov_deg), "ortho_height": float(cam.ortho_height)}


def camera_from_json(d):
    """A CameraStruct from the page's (or a test's) camera dict, validated."""
    if not isinstance(d, dict):
        raise BadRequest("camera must be an object with view (16 numbers), projection, "
                         "fov_deg, ortho_height")
    view = d.get("view")
    if not isinstance(view, list) or len(view) != 16:
        raise BadRequest("camera.view must be a list of 16 numbers (row-major world -> eye)")
    vals = [_finite(v, "camera.view") for v in view]
    m = np.array(vals).reshape(4, 4)
    r = m[:3, :3]
    if not np.allclose(np.abs(np.linalg.det(r)), 1.0, atol=1e-6) or \
            not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or \
            not np.allclose(m[3], [0, 0, 0, 1]):
        raise BadRequest("camera.view must be a rigid transform (orthonormal rotation, last "
                         "row 0 0 0 1)")
    if np.abs(m[:3, 3]).max() > 1e9:
        raise BadRequest("camera.view translation is out of range")
    proj = d.get("projection", 0)
    if proj not in (0, 1):
        raise BadRequest("camera.projection must be 0 (parallel) or 1 (perspective)")
    fov = _finite(d.get("fov_deg", 0.0), "camera.fov_deg")
    height = _finite(d.get("ortho_height", 1.0), "camera.ortho_height")
    if proj == 1 and not 0.01 < fov < 170:
        raise BadRequest("camera.fov_deg must be in (0.01, 170) for perspective, got %r" % fov)
    if proj == 0 and not 1e-6 < height < 1e9:
        raise BadRequest("camera.ortho_height must be in (1e-6, 1e9), got %r" % height)
    cam = _lib.CameraStruct()
    cam.view[:] = vals
    cam.projection = proj
    cam.fov_deg = fov
    cam.ortho_height = height
    return cam


def _finite(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise BadRequest("%s must be a number, got %r" % (what, v))
    v = float(v)
    if not math.isfinite(v):
        raise BadRequest("%s must be finite, got %r" % (what, v))
    return v


# --------------------------------------------------------------------------
# what the page may choose

@dataclasses.dataclass(eq=False)
class Settings:
    """The render settings of one page, validated on every change."""

    size: tuple
    parts: int
    mode: str = "composite"
    method: str = "shearwarp"
    supersample: int = 1      # shear-warp quality S (render(supersample=))
    tf: str = "default"
    opacity: str = "default"
    curve: tuple = None       # ((x, alpha), ...) of opacity "curve", x in [0, 1] of the range

    def copy(self):
        return dataclasses.replace(self)

    def update(self, d, nodes):
        new = self.copy()
        for k, v in d.items():
            if k == "size":
                if not isinstance(v, list) or len(v) != 2 or \
                        not all(isinstance(x, int) and not isinstance(x, bool) for x in v):
                    raise BadRequest("size must be [width, height] integers")
                if not all(16 <= x <= MAX_SIDE for x in v):
                    raise BadRequest("size %dx%d refused: each side must be in 16..%d"
                                     % (v[0], v[1], MAX_SIDE))
                new.size = (v[0], v[1])
            elif k == "parts":
                if nodes:
                    raise BadRequest("parts is the number of nodes (%d) with --nodes" % nodes)
                if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= MAX_PARTS:
                    raise BadRequest("parts must be an integer in 1..%d, got %r" % (MAX_PARTS, v))
                new.parts = v
            elif k == "mode":
                if v not in MODES:
                    raise BadRequest("unknown mode %r; the modes are %s" % (v, ", ".join(MODES)))
                new.mode = v
            elif k == "method":
                if v not in METHODS:
                    raise BadRequest("unknown method %r; the methods are %s"
                                     % (v, ", ".join(METHODS)))
                new.method = v
            elif k == "supersample":
                if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= MAX_SUPERSAMPLE:
                    raise BadRequest("supersample must be an integer in 1..%d, got %r"
                                     % (MAX_SUPERSAMPLE, v))
                new.supersample = v
            elif k == "tf":
                names = ["default"] + colormaps() + tf_presets()
                if v not in names:
                    raise BadRequest("unknown transfer function %r; the names are %s"
                                     % (v, ", ".join(names)))
                new.tf = v
            elif k == "opacity":
                if not isinstance(v, str) or len(v) > 64:
                    raise BadRequest("opacity must be a short spec string such as "
                                     "'sigmoid:0.5,0.1' (or 'curve'), got %r" % (v,))
                new.opacity = v
            elif k == "curve":
                new.curve = _curve(v)
            else:
                raise BadRequest("unknown setting %r" % (k,))
        if new.opacity == "curve" and new.curve is None:
            raise BadRequest("opacity 'curve' needs curve: [[x, alpha], ...]")
        return new

    def key(self):
        return (self.mode, self.tf, self.opacity, self.curve if self.opacity == "curve" else None)

    def to_json(self):
        return {"size": list(self.size), "parts": self.parts, "mode": self.mode,
                "method": self.method, "supersample": self.supersample, "tf": self.tf,
                "opacity": self.opacity,
                "curve": None if self.curve is None else [list(p) for p in self.curve]}


MAX_CURVE = 32


def _curve(v):
    """An opacity curve from the page: 2..32 [x, alpha] pairs, both in [0, 1],
    x not decreasing."""
    if not isinstance(v, list) or not 2 <= len(v) <= MAX_CURVE:
        raise BadRequest("curve must be a list of 2..%d [x, alpha] pairs" % MAX_CURVE)
    out = []
    for p in v:
        if not isinstance(p, list) or len(p) != 2:
            raise BadRequest("curve must be a list of 2..%d [x, alpha] pairs" % MAX_CURVE)
        x, a = _finite(p[0], "curve x"), _finite(p[1], "curve alpha")
        if not (0.0 <= x <= 1.0 and 0.0 <= a <= 1.0):
            raise BadRequest("curve points must be in [0, 1] x [0, 1], got [%r, %r]" % (x, a))
        if out and x < out[-1][0]:
            raise BadRequest("curve x must not decrease (%r after %r)" % (x, out[-1][0]))
        out.append((x, a))
    return tuple(out)


def make_tf(rng, settings):
    """The TransferFunction of the settings (None: the renderer's default for
    the mode, what spsw.render(tf=None) uses).  Raises spsw.Error for a bad
    opacity spec.

    A colormap or preset is ``TransferFunction.preset(name, spec, vmin, vmax,
    entries=1024)`` over `rng`, ``default_tf_range(volume)`` (the CLI's --colormap
    NAME --opacity SPEC).  "default" keeps the default's colours (composite:
    ``TransferFunction.for_volume``; projections: gray) with the spec's
    opacity.  Opacity "curve": the colours of the name, the opacity the
    piecewise-linear curve over the range.  The volume itself is not
    touched (the render thread may be using it)."""
    if settings.tf == "default" and settings.opacity == "default":
        return None
    vmin, vmax = rng
    spec = None if settings.opacity in ("default", "curve") else settings.opacity
    if settings.tf != "default":
        tf = TransferFunction.preset(settings.tf, spec, vmin=vmin, vmax=vmax, entries=1024)
    elif settings.mode != "composite":
        tf = TransferFunction.preset("gray", spec or "linear", vmin=vmin, vmax=vmax,
                                     entries=1024)
    else:
        tf = TransferFunction.default(vmin, vmax)      # = TransferFunction.for_volume
        if spec is not None:
            t = tf.table
            with TransferFunction.preset("gray", spec, vmin=vmin, vmax=vmax,
                                         entries=len(t)) as g:
                t[:, 3] = g.table[:, 3]
            tf.set_table(t)
    if settings.opacity == "curve":
        t = tf.table
        xs, alphas = zip(*settings.curve)
        t[:, 3] = np.interp(np.linspace(0.0, 1.0, len(t)), xs, alphas)
        tf.set_table(t)
    return tf


def tf_summary(rng, settings, samples=64):
    """What the page draws of the transfer function: `samples` RGB colours
    and opacities over the range."""
    tf = make_tf(rng, settings)
    if tf is None:
        tf = (TransferFunction.default(*rng) if settings.mode == "composite" else
              TransferFunction.preset("gray", "linear", *rng))
    try:
        t = tf.table
    finally:
        tf.close()
    idx = np.linspace(0, len(t) - 1, samples).round().astype(int)
    return {"t": "tf", "rgb": np.round(t[idx, :3], 4).tolist(),
            "alpha": np.round(t[idx, 3], 4).tolist(), "opacity": settings.opacity,
            "curve": settings.to_json()["curve"]}


def histogram(volume, rng, bins=128, max_samples=4_000_000):
    """Counts of `bins` bins over rng (a regular subsample of at most
    max_samples voxels; non-finite values left out)."""
    lo, hi = rng
    a = np.asarray(volume.array).reshape(-1)
    a = a[::max(1, a.size // max_samples)]
    if a.dtype.kind == "f":
        a = a[np.isfinite(a)]
    h, _ = np.histogram(a, bins=bins, range=(lo, hi))
    return {"counts": h.tolist(), "range": [float(lo), float(hi)]}


# --------------------------------------------------------------------------
# the renderers behind the page (used on the render thread only)

class LocalBackend:
    """spsw.Renderer in this process; one per page (its cache is per page)."""

    def __init__(self, volume, rng, threads=0):
        self.volume = volume
        self.range = rng
        self.threads = threads
        self.nodes = 0

    def open(self):
        return {"renderer": Renderer(threads=self.threads), "tfkey": None}

    def close(self, st):
        st["renderer"].close()

    def render(self, st, cam, settings, size, ert=1.0):
        r = st["renderer"]
        if r.ert != ert:
            r.ert = ert
        if st["tfkey"] != settings.key():
            tf = make_tf(self.range, settings)
            r.mode = settings.mode
            old = r.tf
            r.tf = tf
            if old is not None and old is not tf:
                old.close()
            st["tfkey"] = settings.key()
        return r.render(self.volume, Camera.from_struct(cam), size=size, parts=settings.parts,
                        method=settings.method, supersample=settings.supersample)

    def idle(self):
        pass

    def shutdown(self):
        pass


class ServerBackend:
    """spsw.Server with N spawned node processes (python -m spsw.node)."""

    def __init__(self, volume, nodes, rng, log=None):
        self.volume = volume
        self.range = rng
        self.nodes = nodes
        self.server = Server(volume, nodes, bind="tcp://127.0.0.1:*", startup_timeout_ms=60000,
                             frame_timeout_ms=10000, log=log)
        self.procs = []
        try:
            for _ in range(nodes):
                self.procs.append(Node.spawn(self.server.endpoint, server_timeout_ms=60000))
            self.server.start()
        except BaseException:
            self.shutdown()           # no node process outlives a failed start
            raise
        self.key = None
        self.method = None
        self.supersample = 1
        self.ert = 1.0

    def open(self):
        return {}

    def close(self, st):
        pass

    def render(self, st, cam, settings, size, ert=1.0):
        srv = self.server
        if self.ert != ert:
            srv.set_ert(ert)
            self.ert = ert
        if self.key != settings.key():
            self.key = None
            srv.set_mode(settings.mode)
            srv.set_tf(make_tf(self.range, settings))
            self.key = settings.key()
        if self.method != settings.method:
            srv.set_method(settings.method)
            self.method = settings.method
        if self.supersample != settings.supersample:
            srv.set_supersample(settings.supersample)
            self.supersample = settings.supersample
        return srv.render(Camera.from_struct(cam), size=size)

    def idle(self):
        self.server.poll(0)

    def shutdown(self):
        self.server.close()           # STOP to the nodes
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except Exception:
                p.kill()
                p.wait(timeout=10)


class _Frame(np.ndarray):
    """A frame from a remote program, with the stats of its stages."""
    stats = None


def _frame(img, meta):
    f = np.ascontiguousarray(img).view(_Frame)
    f.stats = {k: meta[k] for k in ("total_ms", "nodes_ms", "render_ms", "merge_ms", "warp_ms")}
    return f


def tf_table(rng, settings):
    """The RGBA table (entries, 4) of the settings over rng (the default's
    for the mode when make_tf gives None), for a remote program."""
    tf = make_tf(rng, settings)
    if tf is None:
        tf = (TransferFunction.default(*rng) if settings.mode == "composite" else
              TransferFunction.preset("gray", "linear", *rng))
    try:
        return np.array(tf.table, dtype=np.float32)
    finally:
        tf.close()


class RemoteBackend:
    """A running ``spsw-server --serve`` (``--connect``): each frame is a SET
    of the camera, mode and table (over the file's range), then the fetch
    of the frame rendered with those settings."""

    def __init__(self, volume, rng, endpoint, pub=None, sec=None, timeout_ms=30000):
        self.volume = volume
        self.range = rng
        self.nodes = 0
        self.timeout_ms = timeout_ms
        self.client = ControlClient(endpoint, pub, sec)
        self.have = 0
        self.key = None
        self.table = None
        # the server must be there: its first frame
        got = self.client.fetch(0, wait_ms=min(timeout_ms, 60000), timeout_ms=timeout_ms + 5000)
        if got is None:
            raise ValueError("spsw-server at %s sent no frame within %d ms" % (endpoint, timeout_ms))
        self.have = got[0]["frame"]

    def open(self):
        return {}

    def close(self, st):
        pass

    def render(self, st, cam, settings, size, ert=1.0):
        if self.key != settings.key():
            self.table = tf_table(self.range, settings)
            self.key = settings.key()
        c = _lib.CameraStruct()
        _copy_cam(c, cam)
        c.width, c.height = size
        try:
            serial = self.client.set(camera=c, mode=settings.mode, tf_table=self.table,
                                     tf_range=self.range, timeout_ms=self.timeout_ms)
        except ControlRefused as e:
            raise BadRequest(str(e))
        deadline = time.monotonic() + self.timeout_ms / 1000.0
        while time.monotonic() < deadline:
            got = self.client.fetch(self.have, wait_ms=1000)
            if got is None:
                continue
            meta, img = got
            self.have = meta["frame"]
            if meta["serial"] >= serial:
                return _frame(img, meta)
        raise TimeoutError("spsw-server sent no frame for these settings within %d ms"
                           % self.timeout_ms)

    def idle(self):
        pass

    def shutdown(self):
        self.client.close()


# --------------------------------------------------------------------------
# one page

class Session:
    """The state of one connected page and its render loop."""

    def __init__(self, app, ws):
        self.app = app
        self.ws = ws
        v = app["viewer"]
        self.viewer = v
        self.settings = Settings(v.size, v.parts)
        self.cam = _lib.CameraStruct()
        _copy_cam(self.cam, v.cam0)
        self.version = 0          # bumps on every change of what the image shows
        self.shown = -1           # version of the last frame sent
        self.final = -1           # version of the last full-quality frame sent
        self.want_final = False
        self.seq = 0              # the page's sequence number of the newest message
        self.wake = asyncio.Event()
        self.tokens = BURST
        self.last_refill = time.monotonic()
        self.dropped = 0
        self.last_drop_report = 0.0
        self.backend_state = None
        self.frames = 0
        self.closed = False

    # ---- messages
    def allow(self):
        now = time.monotonic()
        self.tokens = min(BURST, self.tokens + (now - self.last_refill) * RATE)
        self.last_refill = now
        if self.tokens >= 1:
            self.tokens -= 1
            return True
        self.dropped += 1
        return False

    def handle(self, msg):
        """Apply one message to the state; returns a reply dict or None."""
        t = msg.get("t")
        seq = msg.get("seq", self.seq)
        if isinstance(seq, int) and not isinstance(seq, bool) and 0 <= seq < 2 ** 53:
            self.seq = max(self.seq, seq)
        if t == "orbit":
            dx = _finite(msg.get("dx", 0), "dx")
            dy = _finite(msg.get("dy", 0), "dy")
            self._orbit(max(-1e4, min(1e4, dx)), max(-1e4, min(1e4, dy)))
        elif t == "pan":
            dx = _finite(msg.get("dx", 0), "dx")
            dy = _finite(msg.get("dy", 0), "dy")
            self._pan(max(-1e4, min(1e4, dx)), max(-1e4, min(1e4, dy)))
        elif t == "zoom":
            f = _finite(msg.get("factor", 1), "factor")
            if not 0.1 <= f <= 10:
                raise BadRequest("zoom factor must be in 0.1..10, got %r" % f)
            self._zoom(f)
        elif t == "reset":
            _copy_cam(self.cam, self.viewer.cam0)
        elif t == "view":
            self.cam = msg["_camera"]      # computed on the render thread (view_camera)
        elif t == "camera":
            self.cam = camera_from_json(msg.get("camera"))
        elif t == "set":
            d = msg.get("settings")
            if not isinstance(d, dict):
                raise BadRequest("set needs settings: {name: value}")
            fixed = [k for k in ("parts", "method", "supersample") if k in d]
            if self.viewer.remote and fixed:
                raise BadRequest("%s: chosen by the server with %s" % (", ".join(fixed),
                                                                       self.viewer.remote))
            new = self.settings.update(d, self.viewer.nodes)
            reply = None
            if new.key() != self.settings.key():
                try:
                    reply = tf_summary(self.viewer.range, new)
                except (_lib.Error, ValueError, TypeError) as e:
                    raise BadRequest("transfer function refused: %s" % _reason(e))
            self.settings = new
            self.version += 1
            self.want_final = bool(msg.get("final", False))
            self.wake.set()
            return reply
        elif t == "settle":
            self.want_final = True
            self.wake.set()
            return None
        elif t == "ping":
            return {"t": "pong", "seq": self.seq}
        else:
            raise BadRequest("unknown message type %r" % (t,))
        self.version += 1
        self.want_final = bool(msg.get("final", False))
        self.wake.set()
        return None

    def view_camera(self, msg):
        """On the render thread: the camera of a "view" message."""
        name = msg.get("name")
        if name not in self.viewer.views:
            raise BadRequest("unknown view %r; this volume has %s"
                             % (name, ", ".join(self.viewer.views)))
        return self.viewer.named_camera(name, self.settings.size)

    def _orbit(self, dx, dy):
        m = _mat(self.cam)
        pivot = (m @ np.array([0.0, 0.0, 0.0, 1.0]))[:3]     # the domain's centre, in eye space
        r = _rot("y", dx * ORBIT_DEG_PER_PX) @ _rot("x", dy * ORBIT_DEG_PER_PX)
        _set_mat(self.cam, _trans(pivot) @ r @ _trans(-pivot) @ m)

    def _world_per_px(self):
        h = self.settings.size[1]
        if self.cam.projection == 1:
            m = _mat(self.cam)
            depth = max(1e-6, -(m @ np.array([0.0, 0.0, 0.0, 1.0]))[2])
            return 2 * depth * math.tan(math.radians(self.cam.fov_deg) / 2) / h
        return self.cam.ortho_height / h

    def _pan(self, dx, dy):
        s = self._world_per_px()
        m = _mat(self.cam)
        _set_mat(self.cam, _trans([dx * s, -dy * s, 0.0]) @ m)

    def _zoom(self, f):
        if self.cam.projection == 1:
            t = math.tan(math.radians(self.cam.fov_deg) / 2) / f
            fov = math.degrees(2 * math.atan(t))
            self.cam.fov_deg = min(169.0, max(0.05, fov))
        else:
            self.cam.ortho_height = min(1e8, max(1e-5, self.cam.ortho_height / f))

    # ---- the render loop
    async def run(self):
        if self.viewer.insitu:
            return await self.run_insitu()
        v = self.viewer
        loop = asyncio.get_running_loop()
        self.backend_state = await loop.run_in_executor(v.executor, v.backend.open)
        try:
            while not self.closed:
                need_inter = self.version != self.shown
                need_final = self.want_final and self.final != self.version
                if not need_inter and not need_final:
                    timeout = v.settle_s if self.final != self.version else None
                    try:
                        await asyncio.wait_for(self.wake.wait(), timeout)
                    except asyncio.TimeoutError:
                        self.want_final = True     # the mouse stopped: full quality
                    self.wake.clear()
                    continue
                await self.render_one(self.want_final)   # the newest state only
        finally:
            st, self.backend_state = self.backend_state, None
            await loop.run_in_executor(v.executor, v.backend.close, st)

    async def render_one(self, final):
        v = self.viewer
        version, seq = self.version, self.seq
        settings = self.settings.copy()
        cam = _lib.CameraStruct()
        _copy_cam(cam, self.cam)
        w, h = settings.size
        if not final and v.interactive_scale != 1.0:
            w = max(16, int(round(w * v.interactive_scale)))
            h = max(16, int(round(h * v.interactive_scale)))
        cam.width, cam.height = w, h
        loop = asyncio.get_running_loop()
        t0 = time.perf_counter()
        try:
            payload, stats = await loop.run_in_executor(
                v.executor, v.render_encode, self.backend_state, cam, settings, (w, h), final)
        except (_lib.Error, ValueError, TypeError) as e:
            self.shown = self.final = version
            self.want_final = False
            await self.send_json({"t": "error", "seq": seq,
                                  "message": "render failed: %s" % _reason(e)})
            return
        if self.closed:
            return
        self.frames += 1
        self.shown = version
        if final:
            self.final = version
            self.want_final = False
        head = {"t": "frame", "seq": seq, "version": version, "final": final,
                "format": "png" if final else "jpeg", "width": w, "height": h,
                "size": list(settings.size), "settings": settings.to_json(),
                "camera": camera_to_json(cam), "stats": stats,
                "server_ms": (time.perf_counter() - t0) * 1000.0, "nodes": v.nodes,
                "ert": 1.0 if final else v.interactive_ert}
        hb = json.dumps(head).encode()
        await self.send_bytes(struct.pack(">I", len(hb)) + hb + payload)

    async def run_insitu(self):
        """In situ: push the page's changes to the simulation's server (the
        newest state only), and send each newer frame of the simulation."""
        v = self.viewer
        loop = asyncio.get_running_loop()
        pushed, pushed_key, have = self.version, self.settings.key(), 0
        while not self.closed:
            if self.version != pushed:
                version, seq = self.version, self.seq
                settings = self.settings.copy()
                cam = _lib.CameraStruct()
                _copy_cam(cam, self.cam)
                cam.width, cam.height = settings.size
                with_tf = settings.key() != pushed_key
                try:
                    await loop.run_in_executor(v.executor, v.push, cam, settings, with_tf, seq)
                    pushed_key = settings.key() if with_tf else pushed_key
                except (ControlRefused, BadRequest, TimeoutError, _lib.Error, ValueError) as e:
                    await self.send_json({"t": "error", "seq": seq,
                                          "message": "the simulation's server refused: %s"
                                          % _reason(e)})
                pushed = version
                continue
            latest = v.latest
            if latest is not None and latest[0]["frame"] > have:
                meta, img = latest
                have = meta["frame"]
                t0 = time.perf_counter()
                data = await loop.run_in_executor(None, encode_png, img)
                if self.closed:
                    break
                self.frames += 1
                seq = v.seq_of_serial(meta["serial"])
                h, w = img.shape[:2]
                head = {"t": "frame", "seq": seq, "version": self.version, "final": True,
                        "format": "png", "width": w, "height": h, "size": [w, h],
                        "settings": self.settings.to_json(), "camera": camera_to_json(meta["camera"]),
                        "stats": {k: meta[k] for k in ("total_ms", "nodes_ms", "render_ms",
                                                       "merge_ms", "warp_ms")},
                        "server_ms": (time.perf_counter() - t0) * 1000.0, "nodes": 0,
                        "ert": 1.0,
                        "insitu": {"frame": meta["frame"], "step": meta["step"],
                                   "sim_time": meta["sim_time"], "serial": meta["serial"],
                                   "range": [meta["vmin"], meta["vmax"]]}}
                hb = json.dumps(head).encode()
                await self.send_bytes(struct.pack(">I", len(hb)) + hb + data)
                continue
            if v.gone and self.frames == 0:
                await self.send_json({"t": "error", "message": v.gone})
            try:
                await asyncio.wait_for(self.wake.wait(), 1.0)
            except asyncio.TimeoutError:
                pass
            self.wake.clear()

    async def send_json(self, d):
        if not self.closed and not self.ws.closed:
            try:
                await self.ws.send_str(json.dumps(d))
            except (ConnectionError, RuntimeError):
                self.closed = True

    async def send_bytes(self, b):
        if not self.closed and not self.ws.closed:
            try:
                await self.ws.send_bytes(b)
            except (ConnectionError, RuntimeError):
                self.closed = True


def _copy_cam(dst, src):
    dst.view[:] = src.view[:]
    dst.projection = src.projection
    dst.fov_deg = src.fov_deg
    dst.ortho_height = src.ortho_height
    dst.width, dst.height = src.width, src.height


def _reason(e):
    if isinstance(e, _lib.Error):
        return e.detail or e.strerror or str(e)
    return str(e)


# --------------------------------------------------------------------------
# the viewer: volume, backend, web application

class Viewer:
    def __init__(self, volume, nodes=0, size=(512, 512), parts=1, up="z", view=None,
                 threads=0, interactive_scale=1.0, jpeg_quality=80, settle_ms=250, log=None,
                 interactive_ert=0.95, connect=None):
        self.volume = volume
        self.size = size
        self.parts = nodes or parts
        self.up = up
        self.initial_view = view
        self.interactive_scale = interactive_scale
        self.interactive_ert = interactive_ert
        self.jpeg_quality = jpeg_quality
        self.settle_s = settle_ms / 1000.0
        self.views = [n for n in view_names()
                      if volume.axes is not None or n.startswith(("+", "-"))]
        # the volume is used on the render thread only, once serving: what the
        # page's messages need of it (range, histogram, first camera) is
        # computed here, named views on the render thread
        self.range = default_tf_range(volume)
        self.cam0 = self.initial_camera(size)
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spsw-view-render")
        self.nodes = nodes
        self.insitu = False
        self.remote = "--connect" if connect else None
        if connect:
            ep, pub, sec = connect
            self.backend = self.executor.submit(RemoteBackend, volume, self.range, ep, pub,
                                                sec).result()
        elif nodes:
            self.backend = self.executor.submit(ServerBackend, volume, nodes, self.range,
                                                log).result()
        else:
            self.backend = LocalBackend(volume, self.range, threads)
        self.sessions = set()
        self.hist = histogram(volume, self.range)
        self.token = secrets.token_urlsafe(18)
        self.frames = 0

    def initial_camera(self, size):
        if self.initial_view:
            return self.named_camera(self.initial_view, size)
        return Camera.orbit(30, 20, up=self.up).struct(self.volume, size)

    def named_camera(self, name, size):
        return Camera.view(name).struct(self.volume, size)

    def render_encode(self, st, cam, settings, size, final):
        """On the render thread: render, then encode (PNG by spsw, JPEG by Pillow)."""
        img = self.backend.render(st, cam, settings, size,
                                  ert=1.0 if final else self.interactive_ert)
        t0 = time.perf_counter()
        if final:
            data = encode_png(img)
        else:
            from PIL import Image as PILImage
            buf = io.BytesIO()
            PILImage.fromarray(np.ascontiguousarray(img[..., :3])).save(
                buf, "JPEG", quality=self.jpeg_quality)
            data = buf.getvalue()
        stats = {k: (float(v) if isinstance(v, float) else v) for k, v in (img.stats or {}).items()
                 if isinstance(v, (int, float))}
        stats["encode_ms"] = (time.perf_counter() - t0) * 1000.0
        self.frames += 1
        return data, stats

    def idle(self):
        self.backend.idle()

    def info(self):
        v = self.volume
        return {"t": "info", "views": self.views, "colormaps": colormaps(),
                "presets": tf_presets(), "opacities": list(OPACITIES), "modes": list(MODES),
                "methods": list(METHODS), "dims": list(v.dims),
                "oriented": v.axes is not None, "nodes": self.nodes,
                "settings": Settings(self.size, self.parts).to_json(), "max_side": MAX_SIDE,
                "histogram": self.hist, "remote": self.remote, "insitu": False,
                "file": getattr(self, "file_name", "")}

    def shutdown(self):
        try:
            self.executor.submit(self.backend.shutdown).result(timeout=30)
        finally:
            self.executor.shutdown(wait=True)


class _NoBackend:
    def open(self):
        return {}

    def close(self, st):
        pass

    def idle(self):
        pass

    def shutdown(self):
        pass


class InsituViewer:
    """The viewer of a running simulation (``--insitu``): no volume here; the
    frames, their camera and value range come from spsw-insitu-server's
    control channel.  A pump thread keeps the newest frame (long-polling);
    the page's settings go out on the render thread (its own client)."""

    def __init__(self, endpoint, pub=None, sec=None, timeout_s=60.0, settle_ms=250):
        self.endpoint = endpoint
        self.insitu = True
        self.remote = "--insitu"
        self.nodes = 0
        self.parts = 1
        self.views = []
        self.settle_s = settle_ms / 1000.0
        self.interactive_scale = 1.0
        self.interactive_ert = 1.0
        self.backend = _NoBackend()
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spsw-view-control")
        self.sessions = set()
        self.token = secrets.token_urlsafe(18)
        self.frames = 0
        self.loop = None
        self.gone = None
        self.latest = None
        self.serials = {}           # the SET serials the pages' messages became -> page seq
        self._keys = (pub, sec)
        self._stop = threading.Event()
        self.setter = self.executor.submit(ControlClient, endpoint, pub, sec).result()
        self.fetcher = ControlClient(endpoint, pub, sec)
        got = None
        deadline = time.monotonic() + timeout_s
        while got is None and time.monotonic() < deadline:
            try:
                got = self.fetcher.fetch(0, wait_ms=1000)
            except TimeoutError:
                pass
        if got is None:
            self.close_clients()
            raise ValueError("no frame from the in-situ server at %s within %.0f s (is it "
                             "running with --control, and are the keys right?)"
                             % (endpoint, timeout_s))
        meta, img = got
        self.latest = got
        self.size = (meta["width"], meta["height"])
        self.cam0 = meta["camera"]
        self.range = (meta["vmin"], meta["vmax"])
        self.hist = {"counts": [], "range": [meta["vmin"], meta["vmax"]]}
        self.pump = threading.Thread(target=self._pump, name="spsw-view-pump", daemon=True)
        self.pump.start()

    def _pump(self):
        have = self.latest[0]["frame"]
        while not self._stop.is_set():
            try:
                got = self.fetcher.fetch(have, wait_ms=500)
            except (TimeoutError, _lib.Error) as e:
                self.gone = "the in-situ server does not answer: %s" % e
                self._notify()
                continue
            self.gone = None
            if got is None:
                continue
            self.latest = got
            have = got[0]["frame"]
            self.frames += 1
            self._notify()

    def _notify(self):
        loop = self.loop
        if loop is not None:
            try:
                loop.call_soon_threadsafe(self._wake_all)
            except RuntimeError:
                pass

    def _wake_all(self):
        for s in list(self.sessions):
            s.wake.set()

    def seq_of_serial(self, serial):
        return self.serials.get(serial, 0)

    def push(self, cam, settings, with_tf, seq):
        """On the control thread: the page's camera and mode (and table over
        the simulation's own range) for the next rendered step."""
        table = tf_table((0.0, 1.0), settings) if with_tf else None
        serial = self.setter.set(camera=cam, mode=settings.mode, tf_table=table, tf_range=None)
        self.serials[serial] = seq
        if len(self.serials) > 1000:
            for k in sorted(self.serials)[:500]:
                del self.serials[k]

    def named_camera(self, name, size):
        raise BadRequest("named views need the volume: not available in situ")

    def idle(self):
        pass

    def info(self):
        return {"t": "info", "views": [], "colormaps": colormaps(), "presets": tf_presets(),
                "opacities": list(OPACITIES), "modes": list(MODES), "methods": ["shearwarp"],
                "dims": [], "oriented": False, "nodes": 0, "insitu": True, "remote": self.remote,
                "settings": Settings(self.size, 1).to_json(), "max_side": MAX_SIDE,
                "histogram": self.hist, "file": "in situ: %s" % self.endpoint}

    def close_clients(self):
        self.fetcher.close()
        self.executor.submit(self.setter.close).result(timeout=30)

    def shutdown(self):
        self._stop.set()
        if getattr(self, "pump", None) is not None:
            self.pump.join(timeout=10)
        try:
            self.close_clients()
        finally:
            self.executor.shutdown(wait=True)


def make_app(viewer):
    """The aiohttp application of a Viewer."""
    from aiohttp import WSMsgType, web

    @web.middleware
    async def token_check(request, handler):
        tok = request.query.get("token") or request.cookies.get("spsw_view_token") or ""
        if not hmac.compare_digest(tok.encode(), viewer.token.encode()):
            return web.Response(status=403, text="spsw-view: this address needs the token of "
                                "the URL spsw-view printed (?token=...)\n")
        resp = await handler(request)
        if request.query.get("token") and isinstance(resp, web.Response) and \
                not isinstance(resp, web.WebSocketResponse):
            resp.set_cookie("spsw_view_token", viewer.token, httponly=True, samesite="Strict")
        return resp

    async def index(request):
        return _static_response(web, "index.html", "text/html")

    async def static(request):
        name = request.match_info["name"]
        kinds = {"view.js": "application/javascript", "view.css": "text/css"}
        if name not in kinds:
            raise web.HTTPNotFound()
        return _static_response(web, name, kinds[name])

    async def ws_handler(request):
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE, heartbeat=20)
        await ws.prepare(request)
        s = Session(request.app, ws)
        viewer.sessions.add(s)
        await s.send_json(viewer.info())
        task = asyncio.ensure_future(s.run())
        await s.send_json(tf_summary(viewer.range, s.settings))
        if not viewer.insitu:
            s.version += 1        # the first frame, then its full-quality follow-up
            s.want_final = True
        s.wake.set()
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    if not s.allow():
                        now = time.monotonic()
                        if now - s.last_drop_report > 1.0:
                            s.last_drop_report = now
                            await s.send_json({"t": "error", "seq": s.seq, "message":
                                               "too many events: %d dropped (at most %d a "
                                               "second)" % (s.dropped, RATE)})
                        continue
                    try:
                        d = json.loads(msg.data)
                        if not isinstance(d, dict):
                            raise BadRequest("a message must be a JSON object")
                        if d.get("t") == "view":
                            d["_camera"] = await asyncio.get_running_loop().run_in_executor(
                                viewer.executor, s.view_camera, d)
                        reply = s.handle(d)
                    except (ValueError, BadRequest) as e:
                        await s.send_json({"t": "error", "seq": s.seq,
                                           "message": "refused: %s" % e})
                        continue
                    if reply is not None:
                        await s.send_json(reply)
                elif msg.type == WSMsgType.ERROR:
                    break
                else:
                    await s.send_json({"t": "error", "message": "binary messages are "
                                       "not understood; send JSON text"})
        finally:
            s.closed = True           # the loop ends after the frame in flight, if any
            s.wake.set()
            try:
                await asyncio.wait_for(task, 30)
            except (asyncio.TimeoutError, Exception):
                task.cancel()
            viewer.sessions.discard(s)
        return ws

    async def status(request):
        return web.json_response({"sessions": len(viewer.sessions), "frames": viewer.frames,
                                  "nodes": viewer.nodes})

    async def idle_poll(app):
        async def poll():
            loop = asyncio.get_running_loop()
            while True:
                await asyncio.sleep(0.5)
                try:
                    await loop.run_in_executor(viewer.executor, viewer.idle)
                except Exception as e:   # a node lost between frames: reported at next frame
                    print("spsw-view: %s" % e, file=sys.stderr)
        t = asyncio.ensure_future(poll())
        yield
        t.cancel()

    async def remember_loop(app):
        viewer.loop = asyncio.get_running_loop()

    app = web.Application(middlewares=[token_check], client_max_size=MAX_MESSAGE)
    app.on_startup.append(remember_loop)
    app["viewer"] = viewer
    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/ws", ws_handler)
    app.router.add_get("/status", status)
    if viewer.nodes:
        app.cleanup_ctx.append(idle_poll)
    return app


def _static_response(web, name, ctype):
    with open(os.path.join(STATIC, name), "rb") as f:
        body = f.read()
    return web.Response(body=body, content_type=ctype, headers={"Cache-Control": "no-store"})


def _is_loopback(host):
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    import ipaddress
    return all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="spsw-view", description="Interactive viewer in the "
                                 "browser for a volume file, a running spsw-server --serve "
                                 "(--connect) or a running simulation (--insitu) (docs/VIEW.md).")
    ap.add_argument("file", nargs="?", default=None,
                    help="a volume file (.den, .nrrd, .nii[.gz], .vti, ...); not with --insitu")
    ap.add_argument("--connect", metavar="ENDPOINT", default=None,
                    help="render through a running spsw-server --serve --control ENDPOINT "
                    "(FILE gives the views, range and histogram: the server's volume)")
    ap.add_argument("--insitu", metavar="ENDPOINT", default=None,
                    help="attach to a running spsw-insitu-server --control ENDPOINT (no FILE)")
    ap.add_argument("--connect-file", metavar="CFILE", default=None,
                    help="the endpoint and CURVE keys from a --control-file: --insitu without "
                    "FILE, --connect with FILE")
    ap.add_argument("--attach-timeout", type=float, default=60.0,
                    help="seconds to wait for the first frame of --insitu/--connect (default 60)")
    ap.add_argument("--port", type=int, default=0, help="TCP port (default: a free one)")
    ap.add_argument("--bind", default="127.0.0.1",
                    help="address to listen on (default 127.0.0.1; others are warned about)")
    ap.add_argument("--no-browser", action="store_true", help="do not open a browser")
    ap.add_argument("--nodes", type=int, default=0,
                    help="render through spsw.Server with N spawned node processes")
    ap.add_argument("--size", default="512x512", help="image size WxH (default 512x512)")
    ap.add_argument("--parts", type=int, default=1, help="boxes in-process (default 1)")
    ap.add_argument("--threads", type=int, default=0,
                    help="renderer threads in-process (default 0: every processor)")
    ap.add_argument("--up", default="z", help="up axis of the first view (x..-z; "
                    "brainsmall.den: -y)")
    ap.add_argument("--view", default=None, help="first view by name (see spsw-render --view)")
    ap.add_argument("--interactive-scale", type=float, default=1.0,
                    help="image scale while dragging (default 1: full size, JPEG)")
    ap.add_argument("--interactive-ert", type=float, default=0.95,
                    help="early-ray-termination threshold while dragging (default 0.95; "
                    "1 = off; full-quality frames always use 1)")
    ap.add_argument("--jpeg-quality", type=int, default=80)
    ap.add_argument("--settle-ms", type=int, default=250,
                    help="idle time after which the full-quality frame follows (default 250)")
    a = ap.parse_args(argv)
    remote = None                      # (endpoint, public key, secret key)
    if sum(x is not None for x in (a.connect, a.insitu, a.connect_file)) > 1:
        ap.error("give one of --connect, --insitu, --connect-file")
    if a.insitu and a.file:
        ap.error("--insitu shows the simulation's frames: no FILE")
    if a.connect and not a.file:
        ap.error("--connect needs FILE (the volume the server renders: views, range, histogram)")
    if not a.file and not (a.insitu or a.connect_file):
        ap.error("give a volume FILE, or --insitu ENDPOINT / --connect-file CFILE")
    if a.connect_file:
        try:
            remote = read_connect_file(a.connect_file)
        except (OSError, ValueError) as e:
            print("spsw-view: cannot read %s: %s" % (a.connect_file, e), file=sys.stderr)
            return 1
    elif a.connect or a.insitu:
        remote = (a.connect or a.insitu, None, None)
    if remote and a.nodes:
        ap.error("--nodes starts a server of its own: not with --connect/--insitu")
    if not 1 <= a.attach_timeout <= 3600:
        ap.error("--attach-timeout must be in 1..3600")
    try:
        import aiohttp  # noqa: F401
        from aiohttp import web
        import PIL  # noqa: F401
    except ImportError as e:
        print("spsw-view: needs aiohttp and Pillow (pip install aiohttp pillow): %s" % e,
              file=sys.stderr)
        return 2
    try:
        w, h = (int(x) for x in a.size.lower().split("x"))
    except ValueError:
        ap.error("--size must be WxH, e.g. 512x512")
    if not (16 <= w <= MAX_SIDE and 16 <= h <= MAX_SIDE):
        ap.error("--size sides must be in 16..%d" % MAX_SIDE)
    if a.nodes < 0 or a.nodes > 64:
        ap.error("--nodes must be in 0..64")
    if not 0.1 <= a.interactive_scale <= 1.0:
        ap.error("--interactive-scale must be in 0.1..1")
    if not 0.5 <= a.interactive_ert <= 1.0:
        ap.error("--interactive-ert must be in 0.5..1")
    if not 1 <= a.jpeg_quality <= 95:
        ap.error("--jpeg-quality must be in 1..95")
    if not 10 <= a.settle_ms <= 60000:
        ap.error("--settle-ms must be in 10..60000")
    if not 1 <= a.parts <= MAX_PARTS:
        ap.error("--parts must be in 1..%d" % MAX_PARTS)
    if not 0 <= a.threads <= 256:
        ap.error("--threads must be in 0..256")
    if not 0 <= a.port <= 65535:
        ap.error("--port must be in 0..65535")
    if not _is_loopback(a.bind):
        print("spsw-view: WARNING: listening on %s, not loopback: anyone who can reach it and "
              "knows the URL's token can drive the renderer and see the data; the traffic "
              "is not encrypted" % a.bind, file=sys.stderr)
    if a.file is None:
        try:
            viewer = InsituViewer(*remote, timeout_s=a.attach_timeout, settle_ms=a.settle_ms)
        except (_lib.Error, ValueError, TypeError, TimeoutError, _lib.LayerUnavailable) as e:
            print("spsw-view: %s" % _reason(e), file=sys.stderr)
            return 1
        print("spsw-view: attached to the in-situ server at %s" % remote[0], file=sys.stderr)
    else:
        try:
            vol = read_volume(a.file)
        except (_lib.Error, OSError, ValueError) as e:
            print("spsw-view: cannot read %s: %s" % (a.file, _reason(e)), file=sys.stderr)
            return 1
        try:
            viewer = Viewer(vol, nodes=a.nodes, size=(w, h), parts=a.parts, up=a.up, view=a.view,
                            threads=a.threads, interactive_scale=a.interactive_scale,
                            interactive_ert=a.interactive_ert,
                            jpeg_quality=a.jpeg_quality, settle_ms=a.settle_ms, connect=remote)
        except (_lib.Error, ValueError, TypeError, TimeoutError, _lib.LayerUnavailable) as e:
            print("spsw-view: %s" % _reason(e), file=sys.stderr)
            return 1
        viewer.file_name = os.path.basename(a.file)
    app = make_app(viewer)

    async def serve():
        runner = web.AppRunner(app, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, a.bind, a.port)
        try:
            await site.start()
        except OSError as e:
            await runner.cleanup()
            print("spsw-view: cannot listen on %s port %d: %s" % (a.bind, a.port, e),
                  file=sys.stderr)
            return 1
        port = runner.addresses[0][1]
        host = a.bind if ":" not in a.bind else "[%s]" % a.bind
        url = "http://%s:%d/?token=%s" % (host, port, viewer.token)
        print("spsw-view: %s" % url, flush=True)
        if not a.no_browser:
            threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
        stop = asyncio.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            asyncio.get_running_loop().add_signal_handler(sig, stop.set)
        try:
            await stop.wait()
        finally:
            await runner.cleanup()

    rc = 0
    try:
        rc = asyncio.run(serve()) or 0
    except KeyboardInterrupt:
        pass
    finally:
        viewer.shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())
