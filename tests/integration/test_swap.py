"""Binary swap through real spsw-server and spawned spsw-node processes on
127.0.0.1 (issue 15): for 3, 5 and 8 nodes, both projections and both
methods, the swap frame equals the tree frame byte for byte, and both equal
spsw-render --parts N and the one-box render --parts 1 within the tolerance
of the tree tests (8-bit 1); the projection modes, crop
and clip planes; a node killed mid-run under swap."""
import os
import re
import shutil
import subprocess
import time

import pytest

from conftest import exe, render
from pngutil import max_diff, nonblank

SIZE = "96x96"
VIEW = ["--synthetic", "sphere:40", "--size", SIZE, "--elevation", "25", "--azimuth", "20"]


def run_server(procs, tmp_path, nodes, comp, view, name, frames=1, extra=()):
    srv = procs([exe("spsw-server")] + view + ["--nodes", nodes, "--spawn", "--compositing", comp,
                                                "--frames", frames, "--rotate", 55, "--warp", "cpu",
                                                "--out", name + "%02d.png", "--raw", name + "%02d.raw",
                                                "--timeout", 20] + list(extra))
    rc = srv.wait(180)
    assert rc == 0, srv.buf
    used = re.findall(r"warp [0-9.]+, (tree|swap)\)", srv.buf)
    assert len(used) == frames, srv.buf
    return srv, used


def raw(tmp_path, name):
    with open(os.path.join(str(tmp_path), name), "rb") as f:
        return f.read()


CASES = [(n, m, fov) for m in ("shearwarp", "raycast") for fov in (0, 35) for n in (3, 5, 8)]


@pytest.mark.parametrize("nodes,method,fov", CASES,
                         ids=["%d-%s-%s" % (n, m, "persp" if f else "par") for n, m, f in CASES])
def test_swap_equals_tree_and_render(procs, tmp_path, nodes, method, fov):
    view = VIEW + ["--method", method]
    if fov:
        view += ["--perspective", str(fov)]
    _, used_t = run_server(procs, tmp_path, nodes, "tree", view, "t")
    _, used_s = run_server(procs, tmp_path, nodes, "swap", view, "s")
    assert used_t == ["tree"] and used_s == ["swap"]
    assert raw(tmp_path, "s00.raw") == raw(tmp_path, "t00.raw"), "swap differs from tree"
    ref = render(tmp_path, view + ["--parts", nodes], "ref.png")
    got = os.path.join(str(tmp_path), "s00.png")
    assert max_diff(got, ref) <= 1, "swap differs from spsw-render --parts %d" % nodes
    one = render(tmp_path, view + ["--parts", 1], "one.png")  # N boxes through real nodes == 1 box
    assert max_diff(got, one) <= 1, "swap over %d nodes differs from the one-box render" % nodes
    assert max_diff(os.path.join(str(tmp_path), "t00.png"), one) <= 1, "tree over %d nodes differs from one box" % nodes
    assert nonblank(got) > 300


MODES = [("mip", []), ("average", []), ("composite", ["--crop", "4:30,0:40,6:36"]),
         ("composite", ["--clip", "1,0.3,0,-18"])]


@pytest.mark.parametrize("mode,extra", MODES, ids=["mip", "average", "crop", "clip"])
@pytest.mark.parametrize("method", ["shearwarp", "raycast"])
def test_swap_modes_crop_clip(procs, tmp_path, mode, extra, method):
    view = VIEW + ["--method", method, "--mode", mode] + extra
    run_server(procs, tmp_path, 5, "tree", view, "t")
    run_server(procs, tmp_path, 5, "swap", view, "s")
    assert raw(tmp_path, "s00.raw") == raw(tmp_path, "t00.raw"), "swap differs from tree"
    ref = render(tmp_path, view + ["--parts", 5], "ref.png")
    assert max_diff(os.path.join(str(tmp_path), "s00.png"), ref) <= 1


def test_swap_camera_changes_and_auto(procs, tmp_path):
    """Two frames under swap (the camera changes between them), and auto
    picks one of the two schedules and still gives the same frames."""
    view = VIEW + ["--method", "raycast"]
    _, used = run_server(procs, tmp_path, 4, "swap", view, "s", frames=2)
    assert used == ["swap", "swap"]
    run_server(procs, tmp_path, 4, "tree", view, "t", frames=2)
    _, used_a = run_server(procs, tmp_path, 4, "auto", view, "a", frames=2)
    assert set(used_a) <= {"tree", "swap"}
    for k in (0, 1):
        assert raw(tmp_path, "s%02d.raw" % k) == raw(tmp_path, "t%02d.raw" % k)
        assert raw(tmp_path, "a%02d.raw" % k) == raw(tmp_path, "t%02d.raw" % k)
    assert raw(tmp_path, "s00.raw") != raw(tmp_path, "s01.raw")


def test_one_node_swap_is_tree(procs, tmp_path):
    """One node has nothing to swap: the frame runs on the tree, no hang."""
    _, used = run_server(procs, tmp_path, 1, "swap", VIEW, "s")
    assert used == ["tree"]


def test_swap_node_killed_respawned(procs, tmp_path):
    """A node killed under swap: the frame it was in fails and is redone
    after the replacement; the server sends every node a new plan (the
    replacement's endpoint), the frames swap again and still equal
    spsw-render's."""
    view = VIEW + ["--method", "raycast"]
    srv = procs([exe("spsw-server")] + view + ["--nodes", 5, "--spawn", "--compositing", "swap", "--frames", 40,
                                                "--rotate", 9, "--warp", "cpu", "--out", "k%02d.png",
                                                "--timeout", 3, "--respawn", 2, "--interval", 0.2])
    srv.wait_for(r"frame 3/40", 120)
    # the spawned nodes are the server's children: kill one of them
    out = subprocess.run(["pgrep", "-P", str(srv.p.pid)], capture_output=True, text=True).stdout.split()
    assert len(out) == 5, out
    os.kill(int(out[2]), 9)
    rc = srv.wait(180)
    assert rc == 0, srv.buf
    assert "replaced" in srv.buf or "vacant slot" in srv.buf, srv.buf
    used = re.findall(r"warp [0-9.]+, (tree|swap)\)", srv.buf)
    assert used == ["swap"] * 40, used
    assert re.search(r"error: frame \d+", srv.buf), srv.buf  # the frame it was in failed, then was redone
    ref = render(tmp_path, view + ["--parts", 5, "--azimuth", 20 + 39 * 9], "ref.png")
    assert max_diff(os.path.join(str(tmp_path), "k39.png"), ref) <= 1


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="mpirun not found")
@pytest.mark.parametrize("halo", [2, 0])
def test_insitu_swap_equals_file_mode(tmp_path, halo):
    """spsw-insitu-server --compositing swap with 4 Gray-Scott ranks: frame 1
    equals spsw-render of the field the ranks dumped at its step (halo 0:
    the ranks exchange the missing layers and render their boxes in pieces)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    tf = os.path.join(root, "examples", "insitu", "grayscott.tf")
    d = str(tmp_path)
    cf = os.path.join(d, "cf")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    srv = subprocess.Popen([exe("spsw-insitu-server"), "--nodes", "4", "--connect-file", cf, "--tf", tf,
                            "--range", "0,0.45", "--timeout", "30", "--frames", "3", "--every", "40",
                            "--size", "96x96", "--out", os.path.join(d, "f%d.png"), "--compositing", "swap"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.time()
        while not os.path.exists(cf):
            assert srv.poll() is None and time.time() - t0 < 20, "the server did not start"
            time.sleep(0.05)
        sim = subprocess.run(["mpirun", "--oversubscribe", "--allow-run-as-root", "--bind-to", "none", "-np", "4",
                              exe("spsw-grayscott"), "--connect-file", cf, "--grid", "30,26,34", "--steps", "100000",
                              "--every", "5", "--exit-on-stop", "--dump-dir", d, "--halo", str(halo)],
                             capture_output=True, text=True, timeout=120, env=env)
        out, _ = srv.communicate(timeout=60)
    finally:
        if srv.poll() is None:
            srv.kill()
            srv.wait()
    assert sim.returncode == 0, sim.stdout + sim.stderr
    assert srv.returncode == 0, out
    assert "binary swap" not in out, out  # no fallback warning: the frames swapped
    step = int(re.search(r"frame 1: step (\d+)", out).group(1))
    ref = render(tmp_path, ["--volume", os.path.join(d, "v_%06d.raw" % step), "--dims", "30,26,34", "--dtype", "f32",
                            "--tf", tf, "--size", "96x96"], "ref.png")
    got = os.path.join(d, "f1.png")
    assert max_diff(got, ref) <= 1
    assert nonblank(got) > 300
