"""The control channel of libspsw-net (include/spsw_control.h) through ctypes:
a viewer's client of a running program (``spsw-insitu-server --control``,
``spsw-server --serve``), and the program's side for Python programs and
tests.  No pyzmq: the C library speaks ZeroMQ."""

import ctypes
from ctypes import byref

import numpy as np

from . import _cdefs, _lib

ETIMEOUT = -10   # SPSW_ETIMEOUT

#: Modes by name, as spsw_mode_t.
MODES = {"composite": 0, "mip": 1, "minip": 2, "average": 3}


def _ctl():
    lib = _lib.load_layer("spsw-net", dict(_cdefs.NET_API, **_cdefs.INSITU_API),
                          "spsw.ControlClient", "libzmq")
    if not getattr(lib, "_control_declared", False):
        missing = _lib.declare(lib, _cdefs.CONTROL_API, missing_ok=True)
        lib._missing = set(getattr(lib, "_missing", ())) | set(missing)
        lib._control_declared = True
    return lib


class ControlRefused(ValueError):
    """The program refused a request (its reason in the message)."""


def read_connect_file(path):
    """(endpoint, public key or None, secret key or None) of a connection
    file as spsw-insitu-server --control-file writes it."""
    with open(path) as f:
        lines = f.read().split("\n")
    ep = lines[0].strip()
    if not ep:
        raise ValueError("%s: no endpoint on its first line" % path)
    pub = sec = None
    if len(lines) > 1 and lines[1].strip():
        parts = lines[1].split()
        if len(parts) != 3 or parts[0] != "curve" or len(parts[1]) != 40 or len(parts[2]) != 40:
            raise ValueError("%s: second line must be 'curve PUBLIC SECRET'" % path)
        pub, sec = parts[1], parts[2]
    return ep, pub, sec


def _curve(pub, sec):
    if pub is None:
        return None
    c = _cdefs.NetCurve()
    c.server_public = pub.encode()
    c.server_secret = sec.encode()
    return c


def _meta(m):
    cam = _cdefs.CameraStruct()
    ctypes.pointer(cam)[0] = m.camera
    return {"frame": int(m.frame), "step": int(m.step), "sim_time": float(m.sim_time),
            "serial": int(m.serial), "insitu": bool(m.insitu), "total_ms": float(m.total_ms),
            "nodes_ms": float(m.nodes_ms), "render_ms": float(m.render_ms),
            "merge_ms": float(m.merge_ms), "warp_ms": float(m.warp_ms),
            "vmin": float(m.vmin), "vmax": float(m.vmax), "width": int(m.width),
            "height": int(m.height), "camera": cam}


def _request(camera=None, mode=None, tf_table=None, tf_range=None, stop=False, serial=0):
    """A ControlRequest and the table array it points into (keep both)."""
    r = _cdefs.ControlRequest()
    r.serial = serial & 0xFFFFFFFF
    flags = 0
    table = None
    if camera is not None:
        flags |= _cdefs.SPSW_CONTROL_CAMERA
        r.camera = camera
    if mode is not None:
        if mode not in MODES:
            raise ValueError("unknown mode %r; the modes are %s" % (mode, ", ".join(MODES)))
        flags |= _cdefs.SPSW_CONTROL_MODE
        r.mode = MODES[mode]
    if tf_table is not None:
        table = np.ascontiguousarray(tf_table, dtype=np.float32)
        if table.ndim != 2 or table.shape[1] != 4 or not 2 <= table.shape[0] <= 65536:
            raise ValueError("tf_table must be an (entries, 4) RGBA array, 2..65536 entries")
        flags |= _cdefs.SPSW_CONTROL_TF
        r.tf_entries = table.shape[0]
        if tf_range is None:
            flags |= _cdefs.SPSW_CONTROL_TF_PROGRAM_RANGE
        else:
            r.tf_vmin, r.tf_vmax = float(tf_range[0]), float(tf_range[1])
        r.tf_table = table.ctypes.data_as(ctypes.POINTER(ctypes.c_float))
    if stop:
        flags |= _cdefs.SPSW_CONTROL_STOP
    r.flags = flags
    return r, table


class ControlClient:
    """A viewer attached to a program's control endpoint.

    ``set(camera=CameraStruct, mode="mip", tf_table=(N, 4) array,
    tf_range=(lo, hi) or None for the program's own range)`` sends settings
    for the next frame (raises ControlRefused with the program's reason);
    ``fetch(have, wait_ms)`` returns (meta dict, HxWx4 uint8 array) of a frame
    newer than `have`, or None.  One thread at a time."""

    def __init__(self, endpoint, public_key=None, secret_key=None):
        self._lib = _ctl()
        self._c = _cdefs.ControlClientP()
        curve = _curve(public_key, secret_key)
        err = _lib.errbuf()
        self._lib.spsw_control_client_create(byref(self._c), endpoint.encode(),
                                             byref(curve) if curve else None, err, len(err))
        self.endpoint = endpoint
        self.serial = 0

    @classmethod
    def from_connect_file(cls, path):
        return cls(*read_connect_file(path))

    def _errmsg(self):
        return (self._lib.spsw_control_client_errmsg(self._c) or b"").decode("utf-8", "replace")

    def set(self, camera=None, mode=None, tf_table=None, tf_range=None, stop=False,
            timeout_ms=10000):
        self.serial += 1
        r, _keep = _request(camera, mode, tf_table, tf_range, stop, self.serial)
        rc = self._lib.spsw_control_client_set(self._c, byref(r), int(timeout_ms))
        if rc == 0:
            return self.serial
        if rc == ETIMEOUT:
            raise TimeoutError("control: %s" % self._errmsg())
        raise ControlRefused("refused by the program: %s" % (self._errmsg() or rc))

    def fetch(self, have=0, wait_ms=0, timeout_ms=None):
        """(meta, image) of a frame newer than `have`, or None when none came
        within wait_ms.  Raises TimeoutError when the program does not answer
        within timeout_ms (default wait_ms + 10 s)."""
        m = _cdefs.ControlMeta()
        if timeout_ms is None:
            timeout_ms = wait_ms + 10000
        rc = self._lib.spsw_control_client_fetch(self._c, int(have), int(wait_ms), int(timeout_ms),
                                                 byref(m))
        if rc == 0:
            return None
        if rc == ETIMEOUT:
            raise TimeoutError("control: %s" % self._errmsg())
        if rc < 0:
            raise _lib.Error(rc, self._errmsg(), "spsw_control_client_fetch")
        p = self._lib.spsw_control_client_image(self._c)
        n = m.width * m.height * 4
        img = np.frombuffer(ctypes.string_at(p, n), dtype=np.uint8).reshape(m.height, m.width, 4)
        return _meta(m), img.copy()

    def raw(self, data, timeout_ms=2000):
        """Send raw bytes; the reply's bytes or None (tests)."""
        buf = ctypes.create_string_buffer(1 << 16)
        n = ctypes.c_size_t(0)
        rc = self._lib.spsw_control_client_raw(self._c, data, len(data), int(timeout_ms), buf,
                                               len(buf), byref(n))
        if rc < 0:
            raise _lib.Error(rc, self._errmsg(), "spsw_control_client_raw")
        return buf.raw[:min(n.value, len(buf))] if rc == 1 else None

    def close(self):
        if self._c:
            self._lib.spsw_control_client_destroy(self._c)
            self._c = _cdefs.ControlClientP()

    def __enter__(self):
        return self

    def __exit__(self, *a):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


__all__ = ["ControlClient", "ControlRefused", "read_connect_file", "MODES"]
