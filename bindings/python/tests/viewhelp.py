"""Helpers of the spsw-view tests: start ``python -m spsw.view`` as a child
process on 127.0.0.1 (free port), read the URL it prints, stop it."""

import io
import json
import select
import struct
import subprocess
import sys
import time

import numpy as np

import spsw

from conftest import package_env


def curve_tf(vol, name, curve):
    """What the page's opacity curve means: the colours of `name` (None: the
    default's), the opacity the piecewise-linear curve over the range."""
    lo, hi = spsw.default_tf_range(vol)
    tf = (spsw.TransferFunction.for_volume(vol) if name is None else
          spsw.TransferFunction.preset(name, None, lo, hi, entries=1024))
    t = tf.table
    xs, al = zip(*curve)
    t[:, 3] = np.interp(np.linspace(0, 1, len(t)), xs, al)
    tf.set_table(t)
    return tf


class ViewProc:
    """``python -m spsw.view FILE --no-browser ARGS``; ``url``, ``base``,
    ``token`` once started; a context manager that stops it."""

    def __init__(self, path, *args, timeout=60):
        self.cmd = [sys.executable, "-m", "spsw.view", str(path), "--no-browser"] + list(args)
        self.proc = subprocess.Popen(self.cmd, env=package_env(), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + timeout
        line = ""
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.5)
            if r:
                line = self.proc.stdout.readline()
                if line.startswith("spsw-view: http"):
                    break
            if self.proc.poll() is not None:
                break
        if not line.startswith("spsw-view: http"):
            self.stop()
            raise AssertionError("spsw-view did not print its URL: %r %s"
                                 % (line, self.proc.stderr.read()))
        self.url = line.split(" ", 1)[1].strip()
        self.base, self.token = self.url.split("/?token=")
        self.ws_url = self.base.replace("http://", "ws://") + "/ws?token=" + self.token

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def decode(data):
    """The RGBA (h, w, 4) uint8 array of PNG/JPEG bytes (Pillow)."""
    from PIL import Image
    im = Image.open(io.BytesIO(data))
    return np.asarray(im.convert("RGBA"))


def parse_frame(data):
    """(header dict, image bytes) of one binary frame message."""
    n = struct.unpack(">I", data[:4])[0]
    return json.loads(data[4:4 + n].decode()), data[4 + n:]


class Client:
    """A WebSocket client of the page's protocol (aiohttp), for async tests."""

    def __init__(self, ws):
        self.ws = ws
        self.seq = 0
        self.errors = []
        self.info = None

    async def send(self, **msg):
        self.seq += 1
        msg["seq"] = self.seq
        await self.ws.send_str(json.dumps(msg))

    async def next(self, timeout=30, final=None, seq=0):
        """The next frame (header, bytes), full quality or not when `final`
        is given, answering message `seq` or a later one; error messages are
        collected."""
        import aiohttp
        while True:
            m = await self.ws.receive(timeout=timeout)
            if m.type == aiohttp.WSMsgType.BINARY:
                head, data = parse_frame(m.data)
                if (final is None or head["final"] == final) and head["seq"] >= seq:
                    return head, data
            elif m.type == aiohttp.WSMsgType.TEXT:
                d = json.loads(m.data)
                if d["t"] == "info":
                    self.info = d
                elif d["t"] == "error":
                    self.errors.append(d["message"])
            else:
                raise AssertionError("websocket ended: %r" % (m,))

    async def error(self, timeout=10):
        """The next error message (frames are skipped)."""
        import aiohttp
        n = len(self.errors)
        while len(self.errors) == n:
            m = await self.ws.receive(timeout=timeout)
            if m.type == aiohttp.WSMsgType.TEXT:
                d = json.loads(m.data)
                if d["t"] == "error":
                    self.errors.append(d["message"])
            elif m.type != aiohttp.WSMsgType.BINARY:
                raise AssertionError("websocket ended: %r" % (m,))
        return self.errors[-1]
