"""Helpers for the transport's integration tests: real spsw-server and
spsw-node processes on 127.0.0.1, each under a timeout, always cleaned up."""
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "tests"))
import testdata  # noqa: E402
BUILD = os.environ.get("SPSW_BUILD", os.path.join(ROOT, "build"))
BIN = os.path.join(BUILD, "bin")
INJECT = os.path.join(BUILD, "tests", "spsw-net-inject")
BRAIN = testdata.brain_path()


def exe(name):
    path = os.path.join(BIN, name)
    if not os.access(path, os.X_OK):
        pytest.fail("%s is not built (run make)" % path)
    return path


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def pid_alive(pid):
    """True if pid exists and is not a zombie."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


class Proc:
    """A child process whose stderr is collected line by line (non-blocking)."""

    def __init__(self, args, cwd):
        self.args = args
        self.p = subprocess.Popen(args, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, bufsize=1)
        os.set_blocking(self.p.stdout.fileno(), False)
        self.buf = ""

    def pump(self):
        try:
            while True:
                chunk = self.p.stdout.read()
                if not chunk:
                    break
                self.buf += chunk
        except (BlockingIOError, TypeError, ValueError):
            pass
        return self.buf

    def wait_for(self, pattern, timeout):
        """Wait until the output matches the regex; return the match."""
        end = time.time() + timeout
        rx = re.compile(pattern)
        while time.time() < end:
            m = rx.search(self.pump())
            if m:
                return m
            if self.p.poll() is not None:
                m = rx.search(self.pump())
                if m:
                    return m
                raise AssertionError("process exited (%s) before /%s/:\n%s" % (self.p.returncode, pattern, self.buf))
            time.sleep(0.02)
        raise AssertionError("timeout waiting for /%s/:\n%s" % (pattern, self.pump()))

    def wait(self, timeout):
        end = time.time() + timeout
        while time.time() < end:
            self.pump()
            if self.p.poll() is not None:
                time.sleep(0.05)
                self.pump()
                return self.p.returncode
            time.sleep(0.02)
        raise AssertionError("process did not exit within %.0f s: %s\n%s" % (timeout, self.args, self.pump()))

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()
        self.pump()


@pytest.fixture
def procs(tmp_path):
    """Start processes; kill every one (and its spawned nodes) at teardown."""
    started = []

    def start(args, cwd=None):
        pr = Proc([str(a) for a in args], str(cwd or tmp_path))
        started.append(pr)
        return pr

    yield start
    for pr in started:
        out = pr.pump()
        pr.kill()
        for pid in re.findall(r"pid (\d+) on", out):
            pid = int(pid)
            if pid_alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


def render(tmp_path, args, out, timeout=60):
    """spsw-render with args into tmp_path/out (the reference image)."""
    r = subprocess.run([exe("spsw-render")] + [str(a) for a in args] + ["--warp", "cpu", "--out", out],
                       cwd=str(tmp_path), capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr
    return os.path.join(str(tmp_path), out)
