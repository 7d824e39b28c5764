"""A server with spawned render nodes, driven from Python (libspsw-net)."""

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import spsw
from conftest import BIN_DIR, SIZE, blob_array

try:
    spsw.Server              # noqa: B018  (the layer loads on first use)
    from spsw import _net
    HAVE_NET = _net.available()
except (ImportError, spsw.LayerUnavailable):
    HAVE_NET = False

pytestmark = pytest.mark.skipif(not HAVE_NET, reason="libspsw-net not built (needs libzmq)")


# A node that does not exit after STOP is a failure.  (Until 3071393 the
# net layer could deadlock in spsw_node_destroy, closing the monitor's PAIR
# socket before stopping the monitor; that is fixed, so a hang is a bug again.)
def wait_exit(procs, timeout=10):
    """Exit codes of node processes; fails if one hangs after STOP."""
    codes, hung = [], []
    for p in procs:
        try:
            codes.append(p.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            hung.append(p.pid)
            p.kill()
            p.wait(timeout=10)
            codes.append(None)
    if hung:
        pytest.fail("node processes %s did not exit after STOP" % hung)
    return codes


def close_node(node, timeout=10):
    """node.close() in a helper thread; fails if it deadlocks."""
    t = threading.Thread(target=node.close, daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        pytest.fail("spsw_node_destroy did not return within %s s" % timeout)


class Nodes:
    """Node processes spawned for a server; on exit the server is closed
    (STOP) and the processes are waited for, killed if they linger."""

    def __init__(self, server, n, **kw):
        self.server = server
        self.procs = [spsw.Node.spawn(server.endpoint, **kw) for _ in range(n)]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.server.close()
        for p in self.procs:
            if p.poll() is None:
                try:
                    p.wait(timeout=10)
                except Exception:
                    p.kill()
                    p.wait(timeout=10)

    def codes(self):
        return wait_exit(self.procs)


def test_server_with_spawned_nodes_matches_render():
    vol = spsw.Volume(blob_array())
    views = [spsw.Camera.orbit(30, 20), spsw.Camera.orbit(200, -35, fov=40),
             spsw.Camera.orbit(100, 70)]
    lines = []
    with spsw.Server(vol, 3, startup_timeout_ms=30000, frame_timeout_ms=10000,
                     log=lambda level, line: lines.append((level, line))) as srv:
        assert srv.endpoint.startswith("tcp://127.0.0.1:")
        with Nodes(srv, 3) as nodes:
            srv.start()
            infos = [srv.node_info(i) for i in range(3)]
            assert sorted(i["pid"] for i in infos) == sorted(p.pid for p in nodes.procs)
            boxes = spsw.partition(vol, 3).boxes
            assert sorted((i["owned"].lo, i["owned"].hi) for i in infos) == \
                sorted((b.lo, b.hi) for b in boxes)
            for cam in views:
                img = srv.render(cam, size=SIZE, background=(0.1, 0.1, 0.2, 1))
                ref = spsw.render(vol, cam, size=SIZE, parts=3, background=(0.1, 0.1, 0.2, 1))
                assert img.shape == ref.shape
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
                assert np.count_nonzero(img[..., :3] > 40) > 500
                assert img.stats["frame"] >= 1 and img.stats["base_width"] > 0
                # the server's composited base plane, warped from Python
                plane, f = srv.last_base()
                assert np.array_equal(spsw.warp(f, plane, (0.1, 0.1, 0.2, 1)), img)
            st = srv.stats
            assert st["dropped"] == 0 and st["msgs_in"] > 0
            srv.close()                          # sends STOP
            assert nodes.codes() == [0, 0, 0]
    assert any("registered" in line for _, line in lines)


def test_server_render_modes_match_render():
    """MIP, MinIP and average through real server and node processes: the
    nodes render and merge (value, samples) planes, the server finishes
    them; the image is spsw.render's in the same mode."""
    vol = spsw.Volume(blob_array())
    cam = spsw.Camera.orbit(40, 25)
    with spsw.Server(vol, 3, startup_timeout_ms=30000, frame_timeout_ms=10000) as srv:
        with Nodes(srv, 3) as nodes:
            srv.start()
            seen = {}
            for mode in ("mip", "minip", "average", "composite"):
                srv.set_mode(mode)
                srv.set_tf(None)
                img = srv.render(cam, size=SIZE)
                ref = spsw.render(vol, cam, size=SIZE, parts=3, mode=mode)
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, mode
                seen[mode] = img
            assert not np.array_equal(seen["mip"], seen["average"])
            assert (seen["mip"][..., 0].astype(int) >= seen["minip"][..., 0]).all()
            with pytest.raises(ValueError):
                srv.set_mode("xray")
            srv.close()
            assert nodes.codes() == [0, 0, 0]


def test_server_settings_reach_the_nodes():
    vol = spsw.Volume(blob_array())
    tf = spsw.TransferFunction([(0, 0, 0, 0, 0), (120, 0.2, 0.9, 0.3, 0.05),
                                (255, 1, 1, 0.5, 0.7)])
    with spsw.Server(vol, 2, tf=tf, shading=False, startup_timeout_ms=30000) as srv:
        with Nodes(srv, 2):
            srv.start()
            cam = spsw.Camera.orbit(60, 10)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, tf=tf, size=SIZE, parts=2, shading=False)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            srv.set_tf(None)                     # back to the CLI default
            srv.set_shading(True)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, size=SIZE, parts=2)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1


def test_nodes_in_threads_of_this_process():
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 2, startup_timeout_ms=30000) as srv:
        nodes = [spsw.Node(srv.endpoint) for _ in range(2)]
        errors = []

        def run(n):
            try:
                n.run()
            except Exception as e:              # pragma: no cover - reported below
                errors.append(e)
        threads = [threading.Thread(target=run, args=(n,), daemon=True) for n in nodes]
        for t in threads:
            t.start()
        srv.start()
        img = srv.render(size=SIZE)
        ref = spsw.render(vol, size=SIZE, parts=2)
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
        srv.stop()
        for t in threads:
            t.join(timeout=20)
        assert not any(t.is_alive() for t in threads)
        assert not errors
        assert sorted(n.index for n in nodes) == [0, 1]
        assert all(n.stats["msgs_in"] > 0 for n in nodes)
        for n in nodes:
            close_node(n)


def test_node_poll_step_by_step():
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 1, startup_timeout_ms=30000) as srv:
        node = spsw.Node(srv.endpoint)
        assert node.index == -1 and node.endpoint.startswith("tcp://127.0.0.1:")
        stop = threading.Event()
        done = []

        def loop():
            while not stop.is_set():
                if node.poll(50):
                    done.append(True)
                    return
        t = threading.Thread(target=loop, daemon=True)
        t.start()
        srv.start()
        assert srv.render(size=(64, 64)).shape == (64, 64, 4)
        srv.stop()
        t.join(timeout=20)
        stop.set()
        assert done == [True]
        close_node(node)


def test_startup_timeout_names_the_problem():
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 2, startup_timeout_ms=1500) as srv:
        with Nodes(srv, 1, server_timeout_ms=1500):
            t0 = time.monotonic()
            with pytest.raises(spsw.Error) as e:
                srv.start()
            assert time.monotonic() - t0 < 15
            assert e.value.name == "SPSW_ETIMEOUT"
            assert e.value.detail


def test_dead_node_fails_the_frame_and_names_it():
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 2, startup_timeout_ms=30000, frame_timeout_ms=2000,
                     heartbeat_ms=200) as srv:
        with Nodes(srv, 2) as nodes:
            srv.start()
            assert srv.render(size=(64, 64)).shape == (64, 64, 4)
            victim = nodes.procs[0]
            index = next(i for i in range(2) if srv.node_info(i)["pid"] == victim.pid)
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
            t0 = time.monotonic()
            with pytest.raises(spsw.Error) as e:
                srv.render(size=(64, 64))
            assert time.monotonic() - t0 < 15
            assert e.value.name in ("SPSW_ENODE", "SPSW_ETIMEOUT")
            assert "node %d" % index in e.value.detail or str(victim.pid) in e.value.detail, \
                e.value.detail
            # the server is still usable: the next frame fails the same way, no hang
            with pytest.raises(spsw.Error):
                srv.render(size=(64, 64))


def test_python_server_with_c_nodes():
    exe = os.path.join(BIN_DIR, "spsw-node")
    if not os.access(exe, os.X_OK):
        pytest.skip("spsw-node not built")
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 2, startup_timeout_ms=30000) as srv:
        procs = [subprocess.Popen([exe, "--connect", srv.endpoint], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE) for _ in range(2)]
        try:
            srv.start()
            cam = spsw.Camera.orbit(320, 15, fov=35)
            img = srv.render(cam, size=SIZE)
            ref = spsw.render(vol, cam, size=SIZE, parts=2)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
            srv.close()
            assert wait_exit(procs) == [0, 0]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait(timeout=10)


def test_server_argument_checks():
    vol = spsw.Volume(blob_array())
    with pytest.raises(TypeError, match="Volume"):
        spsw.Server(blob_array(), 2)
    with pytest.raises(ValueError, match="nodes"):
        spsw.Server(vol, 0)
    with pytest.raises(TypeError, match="log"):
        spsw.Server(vol, 1, log="stderr")
    with pytest.raises(spsw.Error) as e:
        spsw.Server(vol, 1, bind="tcp://256.1.1.1:99999")
    assert e.value.detail
    with pytest.raises(spsw.Error):
        spsw.Node("tcp://127.0.0.1:1", listen="bogus://x")


def test_server_warps_with_gl():
    from spsw import _gl
    if not _gl.available():
        pytest.skip("libspsw-gl not built")
    vol = spsw.Volume(blob_array())
    try:
        srv = spsw.Server(vol, 2, warp="gl", startup_timeout_ms=30000)
    except spsw.Error as e:
        if e.name == "SPSW_ENOGL":
            pytest.skip(str(e))
        raise
    with srv, Nodes(srv, 2):
        srv.start()
        cam = spsw.Camera.orbit(15, 40, fov=30)
        img = srv.render(cam, size=SIZE)
        ref = spsw.render(vol, cam, size=SIZE, parts=2, warp="gl")
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
        srv.set_warp("cpu")
        cpu = srv.render(cam, size=SIZE)
        assert np.abs(cpu.astype(int) - img.astype(int)).max() <= 2


def _ghost(b, dims):
    return spsw.Box(tuple(max(l - 1, 0) for l in b.lo),
                    tuple(min(h + 2, d) for h, d in zip(b.hi, dims)))


def _run_threads(nodes):
    errors = []

    def run(n):
        try:
            n.run()
        except Exception as e:              # pragma: no cover - reported by the test
            errors.append(e)
    threads = [threading.Thread(target=run, args=(n,), daemon=True) for n in nodes]
    for t in threads:
        t.start()
    return threads, errors


def _stop_and_close(srv, threads, errors, nodes):
    """The end of a test with nodes in threads: STOP, the threads' run()
    returns, none of them failed, the nodes close."""
    srv.stop()
    for t in threads:
        t.join(timeout=20)
    assert not errors
    for n in nodes:
        close_node(n)


def test_insitu_nodes_render_their_blocks_in_place():
    """In situ: each node wraps its rank's block (a view with halo, no copy);
    the server only knows the domain."""
    a = blob_array()
    whole = spsw.Volume(a)
    dims = whole.dims
    boxes = spsw.partition(dims, 3).boxes
    cam = spsw.Camera.orbit(40, 25, fov=30)
    with spsw.Server(None, 3, domain=dims, startup_timeout_ms=30000) as srv:
        blocks = []
        for b in boxes:
            g = _ghost(b, dims)
            blk = spsw.Volume(a[g.slices], offset=g.lo, domain=dims)
            assert not blk.copied
            blocks.append(blk)
        nodes = [spsw.Node.insitu(srv.endpoint, blk, b) for blk, b in zip(blocks, boxes)]
        threads, errors = _run_threads(nodes)
        srv.start()
        img = srv.render(cam, size=SIZE)
        ref = spsw.render(whole, cam, size=SIZE, parts=3)
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
        assert np.count_nonzero(img[..., :3] > 40) > 500
        # a new time step: the simulation writes into its arrays in place
        a[:] = a[::-1, :, :]
        img2 = srv.render(cam, size=SIZE)
        ref2 = spsw.render(spsw.Volume(a), cam, size=SIZE, parts=3)
        assert np.abs(img2.astype(int) - ref2.astype(int)).max() <= 1
        assert not np.array_equal(img, img2)
        _stop_and_close(srv, threads, errors, nodes)


def test_insitu_modes_and_crop():
    """In situ with a projection mode and a crop: the ranks' blocks render
    (value, samples) planes merged by the tree, the server finishes them."""
    a = blob_array()
    whole = spsw.Volume(a)
    dims = whole.dims
    boxes = spsw.partition(dims, 3).boxes
    cam = spsw.Camera.orbit(40, 25)
    crop = ((0, 0, 0), (dims[0], dims[1], dims[2] // 2 + 2))
    with spsw.Server(None, 3, domain=dims, startup_timeout_ms=30000, mode="mip", crop=crop,
                     tf=spsw.TransferFunction.preset("gray", "linear", 0.0, 255.0)) as srv:
        blocks = []
        for b in boxes:
            g = _ghost(b, dims)
            blocks.append(spsw.Volume(a[g.slices], offset=g.lo, domain=dims))
        nodes = [spsw.Node.insitu(srv.endpoint, blk, b) for blk, b in zip(blocks, boxes)]
        threads, errors = _run_threads(nodes)
        srv.start()
        img = srv.render(cam, size=SIZE)
        ref = spsw.render(whole, cam, size=SIZE, parts=3, mode="mip", crop=crop,
                          tf=spsw.TransferFunction.preset("gray", "linear", 0.0, 255.0))
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
        assert np.count_nonzero(img[..., 0] > 40) > 200
        _stop_and_close(srv, threads, errors, nodes)


def test_insitu_server_refuses_a_gap():
    a = blob_array()
    dims = (a.shape[2], a.shape[1], a.shape[0])
    left = spsw.Box((0, 0, 0), (20, dims[1], dims[2]))
    right = spsw.Box((22, 0, 0), dims)                # columns 20, 21 belong to nobody
    with spsw.Server(None, 2, domain=dims, startup_timeout_ms=5000) as srv:
        nodes = []
        for b in (left, right):
            g = _ghost(b, dims)
            nodes.append(spsw.Node.insitu(srv.endpoint, spsw.Volume(
                a[g.slices], offset=g.lo, domain=dims), b, server_timeout_ms=3000))
        threads, errors = _run_threads(nodes)
        with pytest.raises(spsw.Error) as e:
            srv.start()
        assert e.value.name in ("SPSW_EDECOMP", "SPSW_ENODE"), e.value
        assert e.value.detail
        srv.close()
        for t in threads:
            t.join(timeout=20)
        for n in nodes:
            close_node(n)
    with pytest.raises(ValueError, match="domain"):
        spsw.Server(None, 2)
    with pytest.raises(TypeError, match="block"):
        spsw.Node.insitu("tcp://127.0.0.1:1", a, left)


def _curve_keypair():
    import ctypes
    import ctypes.util
    name = ctypes.util.find_library("zmq") or "libzmq.so.5"
    try:
        z = ctypes.CDLL(name)
    except OSError:
        pytest.skip("libzmq not loadable for key generation")
    pub, sec = ctypes.create_string_buffer(41), ctypes.create_string_buffer(41)
    if z.zmq_curve_keypair(pub, sec) != 0:
        pytest.skip("libzmq built without CURVE")
    return pub.value.decode(), sec.value.decode()


def test_curve_secured_server_and_nodes():
    pub, sec = _curve_keypair()
    keys = {"server_public": pub, "server_secret": sec}
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 2, curve=keys, startup_timeout_ms=30000) as srv:
        nodes = [spsw.Node(srv.endpoint, curve=keys) for _ in range(2)]
        threads, errors = _run_threads(nodes)
        srv.start()
        img = srv.render(size=SIZE)
        ref = spsw.render(vol, size=SIZE, parts=2)
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
        _stop_and_close(srv, threads, errors, nodes)


def test_curve_refuses_a_node_without_the_keys():
    pub, sec = _curve_keypair()
    other_pub, other_sec = _curve_keypair()
    vol = spsw.Volume(blob_array())
    with spsw.Server(vol, 1, curve={"server_public": pub, "server_secret": sec},
                     startup_timeout_ms=1500) as srv:
        intruder = spsw.Node(srv.endpoint, server_timeout_ms=1500,
                             curve={"server_public": other_pub, "server_secret": other_sec})
        threads, errors = _run_threads([intruder])
        with pytest.raises(spsw.Error) as e:
            srv.start()
        assert e.value.name == "SPSW_ETIMEOUT"
        srv.close()
        threads[0].join(timeout=20)
        close_node(intruder)
    with pytest.raises(ValueError, match="40-character"):
        spsw.Node("tcp://127.0.0.1:1", curve={"server_public": "short"})
    with pytest.raises(ValueError, match="unknown curve keys"):
        spsw.Node("tcp://127.0.0.1:1", curve={"public": pub})


def _has_insitu_steps():
    lib = _net._net()
    return "spsw_insitu_create" not in lib._missing


def test_insitu_ranks_scheduled_on_simulation_steps():
    """spsw.InSitu ranks advance a toy simulation in threads; the server
    renders the step it schedules, and every rank renders that same step."""
    if not _has_insitu_steps():
        pytest.skip("libspsw-net without the step-scheduled in-situ API")
    field = blob_array()
    dims = (field.shape[2], field.shape[1], field.shape[0])
    boxes = spsw.partition(dims, 3).boxes
    ghosts = [_ghost(b, dims) for b in boxes]
    cam = spsw.Camera.orbit(30, 20)

    def state(step):                           # the simulation's field at a step
        return np.roll(field, 2 * step, axis=2)

    with spsw.Server(None, 3, domain=dims, startup_timeout_ms=30000,
                     frame_timeout_ms=15000) as srv:
        srv.insitu_enable()
        arrays = [np.ascontiguousarray(state(0)[g.slices]) for g in ghosts]
        ranks = [spsw.InSitu(srv.endpoint, a, b, dims, origin=g.lo)
                 for a, b, g in zip(arrays, boxes, ghosts)]
        stop = threading.Event()
        rendered = {i: [] for i in range(3)}
        errors = []

        def simulate(i):
            try:
                step = 0
                while not stop.is_set() and step < 100000:
                    arrays[i][...] = state(step)[ghosts[i].slices]
                    r = ranks[i].step(step)
                    if r == "rendered":
                        rendered[i].append(step)
                    if r == "stopped":
                        return
                    step += 1
                    time.sleep(0.001)
            except Exception as e:              # pragma: no cover - reported below
                errors.append(e)
        threads = [threading.Thread(target=simulate, args=(i,), daemon=True) for i in range(3)]
        for t in threads:
            t.start()
        try:
            srv.start()
            shown = []
            for k in range(2):
                img = srv.render_step(cam, size=SIZE, min_step=(shown[-1] + 3 if shown else 0))
                assert img is not None
                s = img.stats["step"]
                shown.append(s)
                ref = spsw.render(spsw.Volume(np.ascontiguousarray(state(s))), cam, size=SIZE,
                                  parts=3)
                assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, s
            assert shown[1] >= shown[0] + 3
            lo, hi = srv.insitu_range()
            assert 0 <= lo < hi <= 255
        finally:
            srv.stop()
            stop.set()
            for t in threads:
                t.join(timeout=20)
        assert not errors, errors
        # every shown step was rendered by every rank; a rank may also have
        # rendered a scheduled step that the frame then skipped because
        # another rank had already passed it (docs/INSITU.md: skip policy)
        for i in range(3):
            assert set(shown) <= set(rendered[i]), (i, rendered[i], shown)
            st = ranks[i].stats
            # a frame refused because its step had passed on a rank is allowed:
            # render_step retries it, and every rank still shows the same steps
            assert st["frames_rendered"] >= 2 and st["steps"] > shown[-1]
        for r in ranks:
            r.close()
    with pytest.raises(ValueError, match="does not contain"):
        spsw.InSitu("tcp://127.0.0.1:1", field[:10], boxes[0], dims)
