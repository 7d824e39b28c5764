"""The halo exchange and user ranks through the Python binding: spsw.InSitu
ranks whose arrays hold only their owned box (halo 0), each stepping a toy
simulation in its own thread, render frames equal to spsw.render of the
whole field; a server without step scheduling refuses them, naming the
ranks by their own numbers (InSitu(rank=))."""
import os
import sys
import threading
import time

import numpy as np
import pytest

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, os.pardir))
BUILD = os.environ.get("SPSW_BUILD", os.path.join(ROOT, "build"))
os.environ.setdefault("SPSW_LIBRARY_PATH", os.path.join(BUILD, "lib"))
sys.path.insert(0, os.path.join(ROOT, "bindings", "python"))

spsw = pytest.importorskip("spsw")

SIZE = (96, 96)


def field(step):
    """The toy simulation's (nz, ny, nx) uint8 field at a step: two blobs
    drifting along x."""
    nz, ny, nx = 24, 28, 32
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    cx = (8 + 0.5 * step) % nx
    f = np.exp(-((x - cx) ** 2 + (y - 12.0) ** 2 + (z - 10.0) ** 2) / 30.0)
    f += 0.7 * np.exp(-((x - 22.0) ** 2 + (y - 18.0) ** 2 + (z - 14.0) ** 2) / 12.0)
    return np.round(255 * f / f.max()).astype(np.uint8)


def owned_view(a, b):
    return a[b.lo[2]:b.hi[2], b.lo[1]:b.hi[1], b.lo[0]:b.hi[0]]


def test_halo0_ranks_render_the_whole_field():
    dims = (32, 28, 24)
    boxes = spsw.partition(dims, 4).boxes
    cam = spsw.Camera.orbit(30, 20)
    with spsw.Server(None, 4, domain=dims, startup_timeout_ms=30000, frame_timeout_ms=15000) as srv:
        srv.insitu_enable()
        full = [field(0).copy() for _ in boxes]  # each rank's own copy of the field...
        views = [owned_view(f, b) for f, b in zip(full, boxes)]  # ...handed over without halo
        ranks = [spsw.InSitu(srv.endpoint, v, b, dims, stall_ms=2000, rank=7 + i)
                 for i, (v, b) in enumerate(zip(views, boxes))]
        stop = threading.Event()
        errors = []
        barrier = threading.Barrier(4)

        def simulate(i):
            try:
                for step in range(1, 100000):
                    if stop.is_set():
                        return
                    full[i][...] = field(step)
                    barrier.wait(timeout=30)  # the ranks of a simulation advance together
                    if ranks[i].step(step) == "stopped":
                        return
                    time.sleep(0.001)
            except threading.BrokenBarrierError:
                return
            except Exception as e:  # pragma: no cover - reported below
                errors.append(e)
                barrier.abort()

        threads = [threading.Thread(target=simulate, args=(i,), daemon=True) for i in range(4)]
        for t in threads:
            t.start()
        try:
            srv.start()
            img = srv.render_step(cam, size=SIZE, min_step=5)
            assert img is not None
            s = img.stats["step"]
            ref = spsw.render(spsw.Volume(field(s)), cam, size=SIZE, parts=4)
            assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1, s
            assert (ref[..., :3] > 8).mean() > 0.02
        finally:
            srv.stop()
            stop.set()
            barrier.abort()
            for t in threads:
                t.join(timeout=20)
        assert not errors, errors
        st = [r.stats for r in ranks]
        # every rank lacks layers it does not own (halo 0): all receive and stage
        assert all(x["halo_bytes_received"] > 0 and x["halo_stage_bytes"] > 0 for x in st), st
        assert sum(x["halo_bytes_sent"] for x in st) >= sum(x["halo_bytes_received"] for x in st) > 0
        for r in ranks:
            r.close()
    with pytest.raises(ValueError, match="rank"):
        spsw.InSitu("tcp://127.0.0.1:1", views[0], boxes[0], dims, rank=-3)


def test_thin_halo_refused_by_name_without_step_scheduling():
    dims = (32, 28, 24)
    boxes = spsw.partition(dims, 2).boxes
    with spsw.Server(None, 2, domain=dims, startup_timeout_ms=20000) as srv:  # no insitu_enable
        arrays = [np.ascontiguousarray(owned_view(field(0), b)) for b in boxes]
        ranks = [spsw.InSitu(srv.endpoint, a, b, dims, rank=40 + i) for i, (a, b) in enumerate(zip(arrays, boxes))]
        with pytest.raises(spsw.Error) as ei:
            srv.start()
        msg = str(ei.value)
        assert "halo too thin" in msg and "rank 4" in msg and "(node " in msg, msg
        for r in ranks:
            r.close()
