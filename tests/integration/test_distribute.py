"""Issue 20: nodes read their own ghost boxes (spsw-server --distribute
push|read|auto).  Frames from the read path equal those from the push path
(raw, NRRD raw and gzip, 3 and 5 nodes); under auto a node that cannot open
the file (a path relative to the server's working directory, the node
started in another one) gets its block pushed, and the log says so; under
read the start-up fails naming the node; distributing by read, the server's
peak RSS does not grow with the volume."""
import gzip
import os
import re
import struct

import pytest

from conftest import BRAIN, exe, free_port
from pngutil import max_diff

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
