"""spsw-server and spsw-node as real processes on 127.0.0.1: equality with
spsw-render, camera changes, dead nodes, a dead server, hostile input."""
import os
import re
import signal
import socket
import subprocess
import time

import pytest

import testdata
from conftest import BRAIN, INJECT, exe, free_port, pid_alive, render
from pngutil import max_diff, nonblank

SIZE = "128x128"


def volume_args(name):
    if name == "brain":
        if BRAIN is None:
            testdata.need_skip(testdata.NO_BRAIN)
        return ["--volume", BRAIN]
    return ["--synthetic", name]


# nodes, volume: every count the issue names, three data sets
CASES = [(1, "brain"), (2, "marschner-lobb"), (3, "brain"), (4, "sphere:48"), (8, "sphere:48")]


@pytest.mark.parametrize("fov", [0, 35], ids=["parallel", "perspective"])
@pytest.mark.parametrize("nodes,vol", CASES, ids=["%d-%s" % c for c in CASES])
def test_server_equals_render(procs, tmp_path, nodes, vol, fov):
    view = volume_args(vol) + ["--size", SIZE, "--elevation", "25"]
    if fov:
        view += ["--perspective", str(fov)]
    # two frames: the camera changes between them
    srv = procs([exe("spsw-server")] + view + ["--nodes", nodes, "--spawn", "--frames", 2, "--rotate", 55,
                                                "--azimuth", 20, "--warp", "cpu", "--out", "f%02d.png",
                                                "--timeout", 10])
    rc = srv.wait(120)
    assert rc == 0, srv.buf
    assert "frame 2/2" in srv.buf
    for k, az in enumerate((20, 75)):
        ref = render(tmp_path, view + ["--parts", nodes, "--azimuth", az], "ref%d.png" % k)
        got = os.path.join(str(tmp_path), "f%02d.png" % k)
        assert max_diff(got, ref) <= 1, "frame %d differs from spsw-render --parts %d" % (k, nodes)
        assert nonblank(got) > 500
    f0 = os.path.join(str(tmp_path), "f00.png")
    f1 = os.path.join(str(tmp_path), "f01.png")
    assert max_diff(f0, f1) > 10  # the camera change took effect


def start_manual(procs, nodes, extra):
    """A server bound to a chosen port and nodes started by the test."""
    port = free_port()
    ep = "tcp://127.0.0.1:%d" % port
    srv = procs([exe("spsw-server"), "--bind", ep, "--nodes", nodes] + extra)
    srv.wait_for(r"waiting for %d nodes" % nodes, 30)
    node_ports = [free_port() for _ in range(nodes)]
    ns = [procs([exe("spsw-node"), "--connect", ep, "--listen", "tcp://127.0.0.1:%d" % p]) for p in node_ports]
    return ep, srv, ns, node_ports


def test_manual_nodes_and_stop(procs, tmp_path):
    """Nodes started by hand register; on the server's STOP they exit 0."""
    ep, srv, ns, _ = start_manual(procs, 3, ["--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                                             "--frames", 2, "--out", "m%d.png"])
    assert srv.wait(60) == 0, srv.buf
    for n in ns:
        assert n.wait(10) == 0, n.buf
        assert "stop received" in n.buf
    ref = render(tmp_path, ["--synthetic", "sphere:48", "--size", SIZE, "--parts", 3, "--azimuth", 40], "r.png")
    assert max_diff(os.path.join(str(tmp_path), "m1.png"), ref) <= 1


def raw_garbage(port, data):
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    try:
        s.sendall(data)
        time.sleep(0.1)
    finally:
        s.close()


def inject(endpoint, *kinds):
    if not os.access(INJECT, os.X_OK):
        pytest.fail("%s is not built" % INJECT)
    r = subprocess.run([INJECT, endpoint] + list(kinds), capture_output=True, text=True, timeout=20)
    assert r.returncode == 0, r.stderr


def test_hostile_input(procs, tmp_path):
    """Garbage bytes, a truncated header, a wrong version, an oversized length
    (and more) to the server's and a node's ports: both survive, the next
    frames render and equal the reference."""
    ep, srv, ns, node_ports = start_manual(procs, 2, ["--synthetic", "marschner-lobb", "--size", SIZE,
                                                      "--warp", "cpu", "--frames", 3, "--rotate", 30,
                                                      "--interval", "1.5", "--out", "h%d.png"])
    srv.wait_for(r"frame 1/3", 60)
    port = int(ep.rsplit(":", 1)[1])
    for p in [port] + node_ports:
        raw_garbage(p, os.urandom(3000))
        raw_garbage(p, b"\xff" + b"\x00" * 8 + b"\x7f" + b"\x03\x00NULL" + os.urandom(100))
        inject("tcp://127.0.0.1:%d" % p, "truncated", "version", "oversize", "all")
    assert srv.wait(60) == 0, srv.buf
    out = srv.buf
    assert "truncated header" in out
    assert "wrong protocol version" in out
    assert "length above the configured bound" in out
    assert re.search(r"dropped \d+ bad messages", out)
    node_out = "".join(n.pump() for n in ns)
    assert "wrong protocol version" in node_out and "truncated header" in node_out, node_out
    for k in (1, 2):
        ref = render(tmp_path, ["--synthetic", "marschner-lobb", "--size", SIZE, "--parts", 2,
                                "--azimuth", 30 + 30 * k], "r%d.png" % k)
        assert max_diff(os.path.join(str(tmp_path), "h%d.png" % k), ref) <= 1
    for n in ns:
        assert n.wait(10) == 0, n.buf


def registered_pids(text):
    return {int(i): int(p) for i, p in re.findall(r"registered node (\d+) \(pid (\d+) on", text)}


def test_node_killed(procs, tmp_path):
    """A node killed mid-run without restarts (--respawn 0): the frame fails
    within the deadline with an error naming the node; the server exits 1
    and leaves no process behind."""
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                 "--nodes", 3, "--spawn", "--respawn", 0, "--frames", 1000, "--interval", "0.05", "--timeout", 2,
                 "--out", "k%d.png"])
    srv.wait_for(r"frame 2/1000", 60)
    pids = registered_pids(srv.buf)
    assert len(pids) == 3
    victim = 1
    t0 = time.time()
    os.kill(pids[victim], signal.SIGKILL)
    rc = srv.wait(20)
    took = time.time() - t0
    assert rc == 1, srv.buf  # srv.wait(20): the frame failed, within a generous outer deadline
    print("node killed: the server exited %.1f s later (frame deadline 2 s)" % took)
    assert re.search(r"error: .*node %d \(pid %d" % (victim, pids[victim]), srv.buf), srv.buf
    end = time.time() + 15  # the spawned nodes go: wait for that event, not a fixed time
    while time.time() < end and any(pid_alive(p) for p in pids.values()):
        time.sleep(0.05)
    for i, pid in pids.items():
        assert not pid_alive(pid), "node %d (pid %d) still running" % (i, pid)


def test_node_silent(procs, tmp_path):
    """A node that stops answering (SIGSTOP), without restarts (--respawn 0):
    the frame fails within the deadline with an error naming it, instead of
    hanging."""
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                 "--nodes", 2, "--spawn", "--respawn", 0, "--frames", 1000, "--interval", "0.05", "--timeout", 1.5,
                 "--out", "s%d.png"])
    srv.wait_for(r"frame 2/1000", 60)
    pids = registered_pids(srv.buf)
    os.kill(pids[0], signal.SIGSTOP)
    try:
        t0 = time.time()
        rc = srv.wait(20)
        assert rc == 1, srv.buf  # srv.wait(20) is the outer deadline
        print("silent node: the server exited %.1f s later (frame deadline 1.5 s)" % (time.time() - t0))
        assert re.search(r"error: .*node 0 \(pid %d" % pids[0], srv.buf), srv.buf
    finally:
        try:
            os.kill(pids[0], signal.SIGCONT)
            os.kill(pids[0], signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_server_killed(procs, tmp_path):
    """The server killed mid-run: every node notices and exits (non-zero)."""
    ep, srv, ns, _ = start_manual(procs, 3, ["--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                                             "--frames", 1000, "--interval", "0.05", "--out", "x%d.png"])
    srv.wait_for(r"frame 2/1000", 60)
    srv.p.send_signal(signal.SIGKILL)
    srv.wait(10)
    for n in ns:
        assert n.wait(15) == 1, n.buf
        assert "gone" in n.buf, n.buf


def test_spawned_nodes_exit_with_server(procs, tmp_path):
    """Spawned nodes do not outlive a killed server."""
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                 "--nodes", 2, "--spawn", "--frames", 1000, "--interval", "0.05", "--out", "y%d.png"])
    srv.wait_for(r"frame 2/1000", 60)
    pids = registered_pids(srv.buf)
    srv.p.send_signal(signal.SIGKILL)
    srv.wait(10)
    end = time.time() + 15
    while time.time() < end and any(pid_alive(p) for p in pids.values()):
        time.sleep(0.1)
    assert not any(pid_alive(p) for p in pids.values())


def test_bad_arguments(tmp_path):
    srv = exe("spsw-server")
    for args in (["--synthetic", "sphere:32", "--out", "a%s.png"],             # unsafe pattern
                 ["--synthetic", "sphere:32", "--frames", 3, "--out", "a.png"],  # no frame number
                 ["--synthetic", "sphere:32", "--nodes", 0, "--out", "a.png"],
                 ["--out", "a.png"],                                              # no volume
                 ["--synthetic", "sphere:32", "--bind", "tcp://bogus:x", "--out", "a.png"]):
        r = subprocess.run([srv] + [str(a) for a in args], cwd=str(tmp_path), capture_output=True, text=True,
                           timeout=20)
        assert r.returncode in (1, 2), (args, r.stderr)
        assert "error" in r.stderr, (args, r.stderr)
    r = subprocess.run([exe("spsw-node")], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "--connect" in r.stderr


def test_nodes_never_link_gl():
    r = subprocess.run(["ldd", exe("spsw-node")], capture_output=True, text=True, timeout=20)
    assert "OSMesa" not in r.stdout and "libGL" not in r.stdout, r.stdout


def test_curve(procs, tmp_path):
    """CURVE: frames render with the cluster key pair; plain clients and
    CURVE clients with another key get nowhere (the latter refused by ZAP)."""
    r = subprocess.run([exe("spsw-server"), "--curve-keygen", "cluster.key"], cwd=str(tmp_path),
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 0, r.stderr
    pub = r.stdout.strip()
    assert len(pub) == 40
    assert oct(os.stat(os.path.join(str(tmp_path), "cluster.key")).st_mode & 0o777) == "0o600"
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu", "--nodes", 2,
                 "--spawn", "--frames", 8, "--rotate", 20, "--interval", "1.0", "--out", "c%d.png",
                 "--curve-server-key", pub, "--curve-secret-file", "cluster.key"])
    srv.wait_for(r"frame 1/8", 60)
    ep = re.search(r"endpoint (tcp://\S+)", srv.buf).group(1)
    node_ep = re.search(r"registered node 1 \(pid \d+ on \S+ (tcp://[^)]+)\)", srv.buf).group(1)
    inject(ep, "all")                    # plain client: handshake fails, never seen
    raw_garbage(int(ep.rsplit(":", 1)[1]), os.urandom(500))
    env = dict(os.environ, SPSW_INJECT_CURVE=pub)
    for target in (ep, node_ep):         # CURVE client with an unknown key: refused by ZAP
        r = subprocess.run([INJECT, target, "version"], env=env, capture_output=True, text=True, timeout=20)
        assert r.returncode == 0
    srv.wait_for(r"server: refused a connection from 127\.0\.0\.1: CURVE client key not allowed", 10)
    srv.wait_for(r"node 1: refused a connection", 10)
    assert srv.wait(60) == 0, srv.buf
    assert "wrong protocol version" not in srv.buf  # nothing got through to the message checks
    ref = render(tmp_path, ["--synthetic", "sphere:48", "--size", SIZE, "--parts", 2, "--azimuth", 170], "r.png")
    assert max_diff(os.path.join(str(tmp_path), "c7.png"), ref) <= 1


def test_server_silent(procs, tmp_path):
    """A server that stops answering (SIGSTOP): ZMTP heartbeats time out and
    the nodes exit after --server-timeout instead of waiting forever."""
    port = free_port()
    ep = "tcp://127.0.0.1:%d" % port
    srv = procs([exe("spsw-server"), "--bind", ep, "--nodes", 2, "--synthetic", "sphere:32", "--size", "64x64",
                 "--warp", "cpu", "--frames", 1000, "--interval", "0.05", "--out", "z%d.png"])
    srv.wait_for(r"waiting for 2 nodes", 30)
    ns = [procs([exe("spsw-node"), "--connect", ep, "--server-timeout", "2"]) for _ in range(2)]
    srv.wait_for(r"frame 2/1000", 60)
    srv.p.send_signal(signal.SIGSTOP)
    try:
        t0 = time.time()
        for n in ns:
            assert n.wait(15) == 1, n.buf
            assert "gone" in n.buf
        print("silent server: the nodes exited %.1f s later (--server-timeout 2)" % (time.time() - t0))
    finally:
        srv.p.send_signal(signal.SIGCONT)


def test_default_warp_and_raw(procs, tmp_path):
    """With the default warp (GL when built with OSMesa, else CPU) the server
    equals spsw-render with its default warp; --raw writes the same pixels."""
    view = ["--volume", BRAIN] if BRAIN else ["--synthetic", "marschner-lobb"]
    view += ["--size", SIZE, "--azimuth", "60", "--perspective", "30"]
    srv = procs([exe("spsw-server")] + view + ["--nodes", 3, "--spawn", "--out", "g.png", "--raw", "g.rgba"])
    assert srv.wait(60) == 0, srv.buf
    r = subprocess.run([exe("spsw-render")] + [str(a) for a in view] + ["--parts", "3", "--out", "ref.png"],
                       cwd=str(tmp_path), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    got, ref = os.path.join(str(tmp_path), "g.png"), os.path.join(str(tmp_path), "ref.png")
    assert max_diff(got, ref) <= 1
    from pngutil import read_png
    w, h, ch, px = read_png(got)
    with open(os.path.join(str(tmp_path), "g.rgba"), "rb") as f:
        raw = f.read()
    assert (w, h, ch) == (128, 128, 4) and raw == px


def test_spawn_is_authenticated(procs, tmp_path):
    """Secure by default: --spawn makes an ephemeral CURVE key pair and hands
    it to its nodes through an inherited pipe (--curve-fd), not on their
    command line or in their environment; a plain node that connects to the
    server is refused (authentication failed) and the frames go on."""
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu", "--nodes", 2,
                 "--spawn", "--frames", 20, "--interval", "0.1", "--out", "a%02d.png"])
    srv.wait_for(r"frame 1/20", 60)
    assert re.search(r"endpoint tcp://127\.0\.0\.1:\d+ \(CURVE, an ephemeral key pair", srv.buf), srv.buf
    ep = re.search(r"endpoint (tcp://\S+)", srv.buf).group(1)
    for pid in registered_pids(srv.buf).values():
        with open("/proc/%d/cmdline" % pid, "rb") as f:
            argv = f.read().split(b"\0")
        assert b"--curve-fd" in argv and not any(len(a) == 40 for a in argv), argv
        with open("/proc/%d/environ" % pid, "rb") as f:
            env = f.read()
        assert b"CURVE" not in env.upper() or b"SPSW_INJECT_CURVE" in env, "a key in the environment?"
        kfd = "/proc/%d/fd/%s" % (pid, argv[argv.index(b"--curve-fd") + 1].decode())
        try:                                 # the key pipe was read and closed
            assert not os.readlink(kfd).startswith("pipe:"), os.readlink(kfd)
        except FileNotFoundError:
            pass
    rogue = procs([exe("spsw-node"), "--connect", ep, "--server-timeout", "5"])
    assert rogue.wait(20) == 1, rogue.buf
    assert "authentication failed" in rogue.buf, rogue.buf
    inject(ep, "all")                    # a plain client's messages never reach the checks
    assert srv.wait(60) == 0, srv.buf
    assert "frame 20/20" in srv.buf
    assert "registered node 2" not in srv.buf and "wrong protocol version" not in srv.buf, srv.buf
    ref = render(tmp_path, ["--synthetic", "sphere:48", "--size", SIZE, "--parts", 2, "--azimuth", 220], "r.png")
    assert max_diff(os.path.join(str(tmp_path), "a19.png"), ref) <= 1


def test_insecure_is_explicit(procs, tmp_path):
    """Without keys, an endpoint beyond loopback needs --insecure (server and
    node refuse before binding or connecting, naming it and the key
    options); --spawn --insecure runs without CURVE, and says so."""
    for args in ([exe("spsw-server"), "--synthetic", "sphere:32", "--bind", "tcp://0.0.0.0:0", "--out", "b.png"],
                 [exe("spsw-server"), "--synthetic", "sphere:32", "--bind", "tcp://192.0.2.1:0", "--out", "b.png"],
                 [exe("spsw-node"), "--connect", "tcp://127.0.0.1:9", "--listen", "tcp://0.0.0.0:*"],
                 [exe("spsw-node"), "--connect", "tcp://192.0.2.1:5555"]):
        r = subprocess.run([str(a) for a in args], cwd=str(tmp_path), capture_output=True, text=True, timeout=20)
        assert r.returncode == 2, (args, r.stderr)
        assert "--insecure" in r.stderr and "--curve-server-key" in r.stderr, r.stderr
    # the node's --insecure: a warning, then it tries (nothing listens at the
    # TEST-NET address; it gives up after its registration deadline)
    r = subprocess.run([exe("spsw-node"), "--connect", "tcp://192.0.2.1:5555", "--insecure", "--server-timeout",
                        "0.3"], capture_output=True, text=True, timeout=20)
    assert r.returncode == 1 and "warning: --insecure" in r.stderr, r.stderr
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu", "--nodes", 2,
                 "--spawn", "--insecure", "--out", "i.png"])
    assert srv.wait(60) == 0, srv.buf
    assert re.search(r"endpoint tcp://127\.0\.0\.1:\d+ \(no CURVE\)", srv.buf), srv.buf


FRAME_RE = re.compile(r"spsw-server: frame (\d+)/(\d+) ")


def test_node_replaced(procs, tmp_path):
    """A cluster that heals: a spawned node killed mid-run is restarted, the
    new node takes its slot (its block and TF again), the node that sends it
    images is told its new endpoint (RETARGET: with 4 nodes node 3 sends to
    node 2), and frames resume; the frame it died in fails naming it, no
    frame is written with a missing part, and the last frames equal
    spsw-render."""
    frames = 40
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu", "--nodes", 4,
                 "--spawn", "--frames", frames, "--rotate", 9, "--interval", "0.05", "--timeout", 2,
                 "--out", "h%02d.png"])
    srv.wait_for(r"frame 5/%d" % frames, 60)
    pids = registered_pids(srv.buf)
    assert len(pids) == 4
    done_before = len(FRAME_RE.findall(srv.pump()))
    t0 = time.time()
    os.kill(pids[2], signal.SIGKILL)
    srv.wait_for(r"error: .*node 2 \(pid %d" % pids[2], 20)        # the frame it was in fails, naming it
    srv.wait_for(r"restarting it \(restart 1 of 3\)", 20)
    # the first frame written after the error
    end = time.time() + 30
    while time.time() < end:
        out = srv.pump()
        tail = out[out.index("restarting it"):]
        if FRAME_RE.search(tail):
            break
        time.sleep(0.01)
    took = time.time() - t0
    assert FRAME_RE.search(srv.buf[srv.buf.index("restarting it"):]), srv.buf
    print("node killed under --spawn: frames resumed %.2f s later (frame deadline 2 s)" % took)
    assert took < 30
    assert srv.wait(60) == 0, srv.buf
    new = registered_pids(srv.buf[srv.buf.index("restarting it"):])
    assert 2 in new and new[2] != pids[2], srv.buf
    assert re.search(r"slots? filled", srv.buf) and "frame %d/%d" % (frames, frames) in srv.buf
    assert len(FRAME_RE.findall(srv.buf)) == frames and done_before >= 5
    for k in (frames - 2, frames - 1):   # every frame was written once, the last ones equal the reference
        ref = render(tmp_path, ["--synthetic", "sphere:48", "--size", SIZE, "--parts", 4,
                                "--azimuth", 30 + 9 * k], "r%d.png" % k)
        assert max_diff(os.path.join(str(tmp_path), "h%02d.png" % k), ref) <= 1
    for k in range(frames):
        assert os.path.exists(os.path.join(str(tmp_path), "h%02d.png" % k))


def test_node_rejoins_by_hand(procs, tmp_path):
    """Without --spawn, --rejoin SEC: a node started by hand takes the slot
    of a lost one, and frames resume."""
    ep, srv, ns, _ = start_manual(procs, 2, ["--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu",
                                             "--frames", 30, "--interval", "0.05", "--timeout", 2, "--rejoin", 30,
                                             "--out", "j%02d.png"])
    srv.wait_for(r"frame 3/30", 60)
    pids = registered_pids(srv.buf)
    os.kill(pids[1], signal.SIGKILL)
    srv.wait_for(r"waiting up to 30 s for spsw-node --connect", 20)
    late = procs([exe("spsw-node"), "--connect", ep])
    assert srv.wait(60) == 0, srv.buf
    assert re.search(r"registered node 1 \(pid %d on .* in a vacant slot" % late.p.pid, srv.buf), srv.buf
    assert late.wait(10) == 0, late.buf
    ref = render(tmp_path, ["--synthetic", "sphere:48", "--size", SIZE, "--parts", 2, "--azimuth", 30 + 29 * 10],
                 "r.png")
    assert max_diff(os.path.join(str(tmp_path), "j29.png"), ref) <= 1


def test_node_stalled_replaced(procs, tmp_path):
    """A spawned node that stalls (SIGSTOP) past the frame deadline is named,
    killed and restarted; frames resume and every frame is written."""
    frames = 25
    srv = procs([exe("spsw-server"), "--synthetic", "sphere:48", "--size", SIZE, "--warp", "cpu", "--nodes", 3,
                 "--spawn", "--frames", frames, "--interval", "0.05", "--timeout", 1.5, "--out", "t%02d.png"])
    srv.wait_for(r"frame 3/%d" % frames, 60)
    pids = registered_pids(srv.buf)
    os.kill(pids[1], signal.SIGSTOP)
    try:
        t0 = time.time()
        srv.wait_for(r"error: .*node 1 \(pid %d" % pids[1], 20)
        srv.wait_for(r"node 1 \(pid %d\) stalled past the frame deadline: killing it" % pids[1], 20)
        srv.wait_for(r"slots? filled", 30) # (its waiting parent may be replaced too)
        print("stalled node: replaced %.1f s after SIGSTOP (frame deadline 1.5 s)" % (time.time() - t0))
        assert srv.wait(60) == 0, srv.buf
    finally:
        if pid_alive(pids[1]):
            os.kill(pids[1], signal.SIGKILL)
    assert not pid_alive(pids[1])
    assert len(FRAME_RE.findall(srv.buf)) == frames, srv.buf
    for k in range(frames):
        assert os.path.exists(os.path.join(str(tmp_path), "t%02d.png" % k))
