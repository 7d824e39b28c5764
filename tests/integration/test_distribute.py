"""Issue 20: nodes read their own ghost boxes (spsw-server --distribute
push|read|auto).  Frames from the read path equal those from the push path
(raw, NRRD raw and gzip, 3 and 5 nodes); under auto a node that cannot open
the file (a path relative to the server's working directory, the node
started in another one) gets its block pushed, and the log says so; under
read the start-up fails naming the node; distributing by read, the server's
peak RSS does not grow with the volume; a box of several LOAD slabs (raw and
gzip) equals push; the block lives in the node's allocator's memory."""
import gzip
import os
import re
import struct

import pytest

from conftest import BRAIN, exe, free_port
from pngutil import max_diff, nonblank

SIZE = "96x96"
DEN_HEADER = 62


def brain_bytes():
    if not BRAIN:
        pytest.skip("brainsmall.den not installed")
    with open(BRAIN, "rb") as f:
        data = f.read()
    h = data[:DEN_HEADER]
    dims = struct.unpack("<3H", h[50:56]) if h[0] == 1 else struct.unpack(">3H", h[50:56])
    return dims, data[DEN_HEADER:]


def write_files(d):
    """The brain as raw (with a header to skip), NRRD raw (line and byte skips), NRRD gzip."""
    dims, vox = brain_bytes()
    files = {}
    p = os.path.join(d, "brain.raw")
    with open(p, "wb") as f:
        f.write(b"H" * 100 + vox)
    files["raw"] = (p, ["--dims", "%d,%d,%d" % dims, "--dtype", "u8", "--header-bytes", "100"])
    p = os.path.join(d, "brain.nrrd")
    with open(p, "wb") as f:
        f.write(("NRRD0004\ntype: uchar\ndimension: 3\nsizes: %d %d %d\nencoding: raw\nspacings: 1 1 1.5\n"
                 "line skip: 1\nbyte skip: 7\n\njunk line\n1234567" % dims).encode())
        f.write(vox)
    files["nrrd"] = (p, [])
    p = os.path.join(d, "brain-gz.nrrd")
    with open(p, "wb") as f:
        f.write(("NRRD0004\ntype: uchar\ndimension: 3\nsizes: %d %d %d\nencoding: gzip\n\n" % dims).encode())
        f.write(gzip.compress(vox, 6))
    files["nrrd-gzip"] = (p, [])
    return files


def run_server(procs, cwd_args, how, nodes, out, extra=(), timeout=90):
    srv = procs([exe("spsw-server")] + list(cwd_args) + ["--size", SIZE, "--warp", "cpu", "--nodes", nodes,
                                                        "--spawn", "--distribute", how, "--out", out]
                + list(extra))
    rc = srv.wait(timeout)
    assert rc == 0, srv.buf
    return srv.buf


@pytest.mark.parametrize("kind", ["raw", "nrrd", "nrrd-gzip"])
@pytest.mark.parametrize("nodes", [3, 5])
def test_read_equals_push(procs, tmp_path, kind, nodes):
    path, args = write_files(str(tmp_path))[kind]
    vol = ["--volume", path] + args + ["--azimuth", 40, "--elevation", 20]
    imgs = {}
    for how in ("push", "read", "auto"):
        out = "%s-%s-%d.png" % (how, kind, nodes)
        log = run_server(procs, vol, how, nodes, out)
        if how == "push":
            assert "read their blocks" not in log, log
        else:
            assert "%d nodes read their blocks from %s" % (nodes, path) in log, log
            assert "pushing it" not in log, log
        imgs[how] = os.path.join(str(tmp_path), out)
    assert max_diff(imgs["push"], imgs["read"]) == 0
    assert max_diff(imgs["push"], imgs["auto"]) == 0


@pytest.mark.parametrize("fmt", ["nrrd", "nrrd-gzip"])
def test_read_by_slabs_equals_push(procs, tmp_path, fmt):
    """A ghost box of several LOAD slabs (4 MiB each; 250x240x256 u16 blobs
    from spsw-synth, two nodes: 129 slices of 120000 bytes, four slabs the
    last one short) gives the push path's frame."""
    import subprocess
    path = os.path.join(str(tmp_path), "big.nrrd")
    subprocess.run([exe("spsw-synth"), "--dims", "250,240,256", "--dtype", "u16", "--format", fmt, "--out", path,
                    "--quiet"], check=True, timeout=120)
    vol = ["--volume", path, "--range", "0,65535", "--azimuth", 25]
    run_server(procs, vol, "push", 2, "push.png")
    log = run_server(procs, vol, "read", 2, "read.png")
    assert "2 nodes read their blocks" in log, log
    d = str(tmp_path)
    assert nonblank(os.path.join(d, "push.png"))
    assert max_diff(os.path.join(d, "push.png"), os.path.join(d, "read.png")) == 0


def test_float_raw_with_range(procs, tmp_path):
    """Non-u8 data: read needs --range (the default range needs the voxels);
    auto without it pushes, saying why."""
    import numpy as np
    n = 40
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
    v = np.exp(-((x - 18) ** 2 + (y - 22) ** 2 + (z - 20) ** 2) / 120.0).astype("<f4")
    p = os.path.join(str(tmp_path), "g.raw")
    v.tofile(p)
    vol = ["--volume", p, "--dims", "%d,%d,%d" % (n, n, n), "--dtype", "f32"]
    srv = procs([exe("spsw-server")] + vol + ["--size", SIZE, "--nodes", 3, "--spawn", "--distribute", "read",
                                              "--out", "x.png"])
    assert srv.wait(60) == 2, srv.buf
    assert "--range" in srv.buf, srv.buf
    log = run_server(procs, vol, "auto", 3, "a.png")
    assert "--distribute auto: pushing the blocks" in log, log
    rng = ["--range", "0,1"]
    run_server(procs, vol + rng, "push", 3, "p.png")
    log = run_server(procs, vol + rng, "read", 3, "r.png")
    assert "3 nodes read their blocks" in log, log
    d = str(tmp_path)
    assert max_diff(os.path.join(d, "p.png"), os.path.join(d, "r.png")) == 0


def start_nodes(procs, endpoint, cwds):
    return [procs([exe("spsw-node"), "--connect", endpoint], cwd=c) for c in cwds]


def test_auto_falls_back_per_node(procs, tmp_path):
    """The server names the file relative to its own directory; one node runs
    elsewhere, cannot open it, and gets its block pushed."""
    d = str(tmp_path)
    path, args = write_files(d)["nrrd"]
    other = os.path.join(d, "elsewhere")
    os.mkdir(other)
    port = free_port()
    ep = "tcp://127.0.0.1:%d" % port
    base = ["--volume", os.path.basename(path), "--size", SIZE, "--warp", "cpu", "--nodes", 3, "--bind", ep,
            "--startup-timeout", 20]
    srv = procs([exe("spsw-server")] + base + ["--distribute", "auto", "--out", "auto.png"])
    srv.wait_for("waiting for 3 nodes", 20)
    start_nodes(procs, ep, [d, other, d])
    assert srv.wait(60) == 0, srv.buf
    assert len(re.findall(r"cannot read its block from the file \(brain.nrrd: [^)]*\): pushing it",
                          srv.buf)) == 1, srv.buf
    run_server(procs, ["--volume", path], "push", 3, "push.png")
    assert max_diff(os.path.join(d, "auto.png"), os.path.join(d, "push.png")) == 0
    # --distribute read: the same set-up fails, naming the node that cannot read
    port = free_port()
    ep = "tcp://127.0.0.1:%d" % port
    base[base.index("--bind") + 1] = ep
    srv = procs([exe("spsw-server")] + base + ["--distribute", "read", "--out", "read.png"])
    srv.wait_for("waiting for 3 nodes", 20)
    start_nodes(procs, ep, [d, other, d])
    assert srv.wait(60) == 1, srv.buf
    assert re.search(r"node \d \(pid \d+ on .*\) cannot read its block from brain.nrrd \(--distribute read\)",
                     srv.buf), srv.buf
    assert not os.path.exists(os.path.join(d, "read.png"))


def vm_hwm_kib(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    raise AssertionError("no VmHWM")


def server_hwm(procs, tmp_path, path, n, how):
    vol = ["--volume", path, "--dims", "%d,%d,%d" % (n, n, n), "--dtype", "f32", "--range", "0,1"]
    srv = procs([exe("spsw-server")] + vol + ["--size", "64x64", "--warp", "cpu", "--nodes", 2, "--spawn",
                                              "--distribute", how, "--frames", 2, "--interval", 1,
                                              "--out", "m%s%d-%%d.png" % (how, n)])
    srv.wait_for(r"frame 1/2", 60)
    hwm = vm_hwm_kib(srv.p.pid)
    assert srv.wait(60) == 0, srv.buf
    return hwm


def test_server_rss_does_not_hold_the_volume(procs, tmp_path):
    """128^3 float32 (8 MiB): distributing by read, the server's peak RSS is
    within 2 MiB of the same server on a 16^3 volume; pushing, it is at
    least 8 MiB above (it holds the volume)."""
    import numpy as np
    d = str(tmp_path)
    paths = {}
    for n in (16, 128):
        z = np.linspace(0, 1, n * n * n, dtype=np.float32)
        paths[n] = os.path.join(d, "v%d.raw" % n)
        z.tofile(paths[n])
    base = server_hwm(procs, tmp_path, paths[16], 16, "read")
    read = server_hwm(procs, tmp_path, paths[128], 128, "read")
    push = server_hwm(procs, tmp_path, paths[128], 128, "push")
    print("server VmHWM: read 16^3 %d KiB, read 128^3 %d KiB (+%d), push 128^3 %d KiB (+%d)"
          % (base, read, read - base, push, push - base))
    assert read - base < 2048, (base, read)
    assert push - base >= 8192, (base, push)


def test_node_replaced_reads(procs, tmp_path):
    """Distributing by read, a spawned node killed mid-run is restarted and
    its replacement gets its block pushed from the file; frames resume and
    the last one equals the push path's."""
    import signal
    d = str(tmp_path)
    path, _ = write_files(d)["nrrd"]
    frames = 24
    srv = procs([exe("spsw-server"), "--volume", path, "--size", SIZE, "--warp", "cpu", "--nodes", 4, "--spawn",
                 "--distribute", "read", "--frames", frames, "--rotate", 9, "--interval", "0.05", "--timeout", 2,
                 "--out", "h%02d.png"])
    srv.wait_for(r"frame 4/%d" % frames, 60)
    pids = {int(i): int(p) for i, p in re.findall(r"registered node (\d+) \(pid (\d+) on", srv.buf)}
    os.kill(pids[1], signal.SIGKILL)
    srv.wait_for(r"restarting it \(restart 1 of 3\)", 20)
    assert srv.wait(90) == 0, srv.buf
    assert re.search(r"slots? filled", srv.buf) and "frame %d/%d" % (frames, frames) in srv.buf, srv.buf
    run_server(procs, ["--volume", path, "--azimuth", 30 + 9 * (frames - 1)], "push", 4, "ref.png")
    assert max_diff(os.path.join(d, "h%02d.png" % (frames - 1)), os.path.join(d, "ref.png")) == 0


class CountingAllocator:
    """A spsw_allocator_t over libc malloc that knows every live block."""

    def __init__(self):
        import ctypes
        import threading
        from spsw import _cdefs
        libc = ctypes.CDLL(None)
        libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
        libc.free.restype, libc.free.argtypes = None, [ctypes.c_void_p]
        self.live, self.lock = {}, threading.Lock()

        def alloc(_opaque, size):
            p = libc.malloc(size)
            if p:
                with self.lock:
                    self.live[p] = size
            return p

        def free(_opaque, p):
            if p:
                with self.lock:
                    self.live.pop(p)
                libc.free(p)

        T = _cdefs.Allocator
        self.struct = T(T._fields_[0][1](alloc), T._fields_[1][1](free), None)


@pytest.mark.parametrize("how", ["read", "push"])
def test_node_block_in_node_allocator(procs, tmp_path, how):
    """A node created with an allocator holds its ghost box in that
    allocator's memory, read from the file or pushed: while it renders (at
    STOP, before it is destroyed) one live block from the allocator has
    exactly the ghost box's bytes; after spsw_node_destroy nothing is live."""
    import ctypes
    import sys as _sys
    from conftest import BUILD, ROOT
    os.environ.setdefault("SPSW_LIBRARY_PATH", os.path.join(BUILD, "lib"))
    _sys.path.insert(0, os.path.join(ROOT, "bindings", "python"))
    from spsw import _cdefs, _net
    d = str(tmp_path)
    n = 48
    path = os.path.join(d, "b.nrrd")
    import subprocess
    subprocess.run([exe("spsw-synth"), "--dims", str(n), "--out", path, "--quiet"], check=True, timeout=60)
    ep = "tcp://127.0.0.1:%d" % free_port()
    srv = procs([exe("spsw-server"), "--volume", path, "--size", "48x48", "--warp", "cpu", "--nodes", 2,
                 "--bind", ep, "--distribute", how, "--frames", 2, "--out", "a%d.png", "--startup-timeout", 30])
    srv.wait_for("waiting for 2 nodes", 20)
    procs([exe("spsw-node"), "--connect", ep])
    lib = _net._net()
    counting = CountingAllocator()
    opts = _cdefs.NodeOpts()
    lib.spsw_node_opts_default(ctypes.byref(opts))
    opts.connect = ep.encode()
    opts.threads = 1
    opts.alloc = ctypes.pointer(counting.struct)
    node = _cdefs.NodeP()
    err = ctypes.create_string_buffer(512)
    lib.spsw_node_create(ctypes.byref(node), ctypes.byref(opts), err, len(err))
    try:
        for _ in range(600):
            if lib.spsw_node_poll(node, 100) == 1:
                break
        else:
            raise AssertionError("no STOP: " + srv.buf)
        sizes = list(counting.live.values())
    finally:
        lib.spsw_node_destroy(node)
        rc = srv.wait(60)
        # the node in this process registered with its pid: keep procs' teardown from killing it
        srv.buf = srv.buf.replace("(pid %d on" % os.getpid(), "(this test's pid on")
    assert rc == 0, srv.buf
    if how == "read":
        assert "2 nodes read their blocks" in srv.buf, srv.buf
    # two boxes of 48^3 cut in halves across one axis: ghost boxes of 26 and
    # 25 slices ([0, 24] and [23, 47]); the block is one live block of exactly that
    ghosts = {n * n * (n // 2 + 2), n * n * (n // 2 + 1)}
    assert ghosts & set(sizes), (sorted(sizes)[-5:], srv.buf)
    assert not counting.live, counting.live
