"""spsw-view attached to running programs through the control channel
(docs/VIEW.md, docs/INSITU.md "Watching it live"):

* ``--insitu``: the Gray-Scott demo (spsw-grayscott, one plain process) under
  ``spsw-insitu-server --control``; the page's frames carry advancing step
  numbers, a camera sent from the page is the camera of the next frames and
  such a frame equals a file-mode render of the field the rank dumped at
  its step; bad settings are refused with a reason while the run goes on.
* ``--connect``: ``spsw-server --serve`` with two spawned nodes; the frame of
  a camera equals spsw.render of that camera.
* a real browser (selenium + chromium) attached to a running demo sees the
  step number advance on the page.

Every process runs in its own session and is killed with it; ports are free
loopback ports chosen by the programs."""

import asyncio
import os
import re
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import spsw
from conftest import BIN_DIR, REPO, blob_array, package_env
from viewhelp import Client, decode

aiohttp = pytest.importorskip("aiohttp", reason="spsw-view needs aiohttp (pip install aiohttp)")
pytest.importorskip("PIL", reason="spsw-view needs Pillow (pip install pillow)")

TF = os.path.join(REPO, "examples", "insitu", "grayscott.tf")
GRID = 32
SIZE = (96, 96)
SIM_DT = 0.5
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_plm_rsh_agent": "false"}


def exe(name):
    p = os.path.join(BIN_DIR, name)
    if not os.access(p, os.X_OK):
        pytest.skip("%s not built (make; the in-situ programs need libzmq and MPI)" % p)
    return p


def _need_net():
    if not spsw._net.available():
        pytest.skip("libspsw-net not built (libzmq missing)")


class Procs:
    """Processes of one test, each in a session of its own (killed whole)."""

    def __init__(self):
        self.procs = []

    def start(self, args, log, env=None, stdout=None):
        f = open(log, "w")
        e = dict(os.environ)
        e.update(env or {})
        p = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=stdout or f,
                             stderr=f if stdout else subprocess.STDOUT, env=e,
                             start_new_session=True, text=True)
        f.close()
        self.procs.append(p)
        return p

    def cleanup(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
            try:
                os.killpg(p.pid, signal.SIGKILL)   # whatever is left of its session
            except (ProcessLookupError, PermissionError):
                pass
            if p.poll() is None:
                p.wait(timeout=10)


@pytest.fixture
def procs():
    g = Procs()
    yield g
    g.cleanup()


def wait_file(path, proc, log, timeout=30):
    t0 = time.monotonic()
    while not (os.path.exists(path) and os.path.getsize(path) > 0):
        if proc.poll() is not None or time.monotonic() - t0 > timeout:
            pytest.fail("%s did not appear:\n%s" % (path, open(log).read()))
        time.sleep(0.05)


def start_insitu(procs, tmp, every=20, dump=True):
    """spsw-insitu-server --control and one Gray-Scott rank; returns the
    control file's path."""
    _need_net()
    srv_bin, sim_bin = exe("spsw-insitu-server"), exe("spsw-grayscott")
    cf, ctl = os.path.join(tmp, "connect"), os.path.join(tmp, "control")
    slog = os.path.join(tmp, "server.log")
    srv = procs.start([srv_bin, "--nodes", "1", "--connect-file", cf, "--control", "tcp://127.0.0.1:*",
                       "--control-file", ctl, "--frames", "0", "--every", str(every),
                       "--size", "%dx%d" % SIZE, "--tf", TF, "--range", "0,0.45",
                       "--sim-dt", str(SIM_DT), "--timeout", "30"], slog)
    wait_file(cf, srv, slog)
    wait_file(ctl, srv, slog)
    sim_args = [sim_bin, "--connect-file", cf, "--grid", str(GRID), "--steps", "100000000",
                "--every", "5", "--exit-on-stop", "--quiet"]
    if dump:
        sim_args += ["--dump-dir", tmp]
    procs.start(sim_args, os.path.join(tmp, "sim.log"), env=MPI_ENV)
    return ctl


class ViewArgs:
    """``python -m spsw.view ARGS --no-browser``: url, ws_url once it prints them."""

    def __init__(self, procs, tmp, args, timeout=90):
        log = os.path.join(tmp, "view.log")
        self.proc = procs.start([sys.executable, "-m", "spsw.view", "--no-browser"] + list(args), log,
                                env=package_env(), stdout=subprocess.PIPE)
        self.log = log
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
            pytest.fail("spsw-view did not print its URL: %r\n%s" % (line, open(log).read()))
        self.url = line.split(" ", 1)[1].strip()
        base, token = self.url.split("/?token=")
        self.ws_url = base.replace("http://", "ws://") + "/ws?token=" + token


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 240))


async def _session(url, go):
    async with aiohttp.ClientSession() as s:
        async with s.ws_connect(url, max_msg_size=64 << 20) as ws:
            return await go(Client(ws))


def _grid_volume(arr=None):
    return spsw.Volume(np.zeros((GRID, GRID, GRID), np.float32) if arr is None else arr)


def test_insitu_step_advances_and_camera_reaches_the_simulation(procs, tmp_path):
    tmp = str(tmp_path)
    ctl = start_insitu(procs, tmp)
    v = ViewArgs(procs, tmp, ["--connect-file", ctl])
    cam = spsw.Camera.orbit(115, -25).struct(_grid_volume(), SIZE)
    cam_json = {"view": list(cam.view[:]), "projection": int(cam.projection),
                "fov_deg": float(cam.fov_deg), "ortho_height": float(cam.ortho_height)}

    async def go(c):
        firsts = [await c.next(timeout=60) for _ in range(3)]
        await c.send(t="camera", camera=cam_json)
        seq = c.seq
        after = [await c.next(timeout=60, seq=seq) for _ in range(2)]
        await c.send(t="camera", camera=dict(cam_json, view=[float("nan")] * 16))
        err = await c.error(timeout=30)
        later = await c.next(timeout=60, seq=seq)
        return c, firsts, after, err, later
    c, firsts, after, err, later = run(_session(v.ws_url, go))
    assert c.info["insitu"] and c.info["views"] == [] and c.info["remote"] == "--insitu"
    steps = [h["insitu"]["step"] for h, _ in firsts]
    assert steps == sorted(steps) and steps[0] < steps[-1], steps     # the simulation computes
    for h, _ in firsts + after:
        assert h["insitu"]["sim_time"] == pytest.approx(h["insitu"]["step"] * SIM_DT)
        assert h["format"] == "png" and h["size"] == list(SIZE)
    # the page's camera is the camera of the next frames
    for h, data in after:
        assert h["insitu"]["step"] > steps[-1]
        assert np.allclose(h["camera"]["view"], cam_json["view"]), h["camera"]
        assert decode(data).shape == (SIZE[1], SIZE[0], 4)
    before_img = decode(firsts[-1][1])
    assert np.abs(decode(after[0][1]).astype(int) - before_img.astype(int)).max() > 20
    # and equals a file-mode render of the field the rank dumped at that step
    h, data = after[0]
    step = h["insitu"]["step"]
    dump = os.path.join(tmp, "v_%06d.raw" % step)
    assert os.path.exists(dump), sorted(os.listdir(tmp))[:20]
    arr = np.fromfile(dump, dtype=np.float32).reshape(GRID, GRID, GRID)
    ref = spsw.render(_grid_volume(arr), spsw.Camera.from_struct(cam), size=SIZE,
                      tf=spsw.TransferFunction.read(TF, 0.0, 0.45))
    diff = np.abs(decode(data).astype(int) - np.asarray(ref).astype(int)).max()
    assert diff <= 1, "in-situ frame at step %d differs from the file-mode render by %d" % (step, diff)
    # a non-finite camera is refused in the page; the run goes on
    assert "finite" in err
    assert later[0]["insitu"]["step"] > step


def test_insitu_server_refuses_bad_settings_and_goes_on(procs, tmp_path):
    """Straight at the control channel: a refused SET names its reason and
    changes nothing; hostile bytes are answered or dropped; frames go on."""
    tmp = str(tmp_path)
    ctl = start_insitu(procs, tmp, dump=False)
    from spsw._control import ControlClient, ControlRefused, read_connect_file
    ep, pub, sec = read_connect_file(ctl)
    assert pub and sec and oct(os.stat(ctl).st_mode & 0o777) == "0o600"
    # secure by default: without this run's keys nothing gets through (CURVE handshake refused)
    with ControlClient(ep) as nokeys:
        with pytest.raises(TimeoutError):
            nokeys.fetch(0, wait_ms=0, timeout_ms=1500)
    with ControlClient.from_connect_file(ctl) as c:
        m0, img0 = c.fetch(0, wait_ms=30000)
        cam = spsw.Camera.orbit(10, 10).struct(_grid_volume(), (64, 48))
        bad = spsw.Camera.orbit(10, 10).struct(_grid_volume(), (64, 48))
        bad.view[5] = float("inf")
        with pytest.raises(ControlRefused, match="not finite"):
            c.set(camera=bad)
        bad.view[5] = cam.view[5]
        bad.width = 100000
        with pytest.raises(ControlRefused, match="image size"):
            c.set(camera=bad)
        with pytest.raises(ControlRefused, match="entries"):
            c.set(tf_table=np.zeros((5000, 4), np.float32))   # above 4096
        with pytest.raises(ControlRefused, match=r"not in \[0, 1\]"):
            c.set(tf_table=np.full((16, 4), 2.0, np.float32))
        assert c.raw(b"junk" * 3, timeout_ms=300) is None          # short: dropped
        reply = c.raw(b"SPSW" + bytes(20), timeout_ms=5000)        # version 0: refused
        assert reply is not None and reply[6] == 25
        m1, img1 = c.fetch(m0["frame"], wait_ms=30000)
        assert m1["step"] > m0["step"] and img1.shape == img0.shape == (SIZE[1], SIZE[0], 4)
        # nothing of the refused settings was applied ...
        assert m1["width"] == SIZE[0]
        # ... and a good one is, at the next rendered step
        s = c.set(camera=cam, mode="mip")
        have = m1["frame"]
        while True:
            m, img = c.fetch(have, wait_ms=30000)
            have = m["frame"]
            if m["serial"] >= s:
                break
        assert img.shape == (48, 64, 4) and m["step"] > m1["step"]


def test_connect_to_a_serving_server_equals_spsw_render(procs, tmp_path):
    _need_net()
    from test_formats import write_nifti1
    tmp = str(tmp_path)
    path = os.path.join(tmp, "blob.nii")
    write_nifti1(path, blob_array(), 2)
    ctl = os.path.join(tmp, "control")
    slog = os.path.join(tmp, "server.log")
    srv = procs.start([exe("spsw-server"), "--volume", path, "--nodes", "2", "--spawn", "--serve",
                       "--control", "tcp://127.0.0.1:*", "--control-file", ctl], slog)
    wait_file(ctl, srv, slog, timeout=60)
    v = ViewArgs(procs, tmp, [path, "--connect-file", ctl, "--size", "160x128"])
    vol = spsw.read_volume(path)

    async def go(c):
        first = await c.next(final=True, timeout=60)
        await c.send(t="orbit", dx=-70, dy=25, final=True)
        second = await c.next(final=True, seq=c.seq, timeout=60)
        await c.send(t="set", settings={"mode": "mip"}, final=True)
        third = await c.next(final=True, seq=c.seq, timeout=60)
        await c.send(t="set", settings={"parts": 3})
        err = await c.error()
        return c, [first, second, third], err
    c, frames, err = run(_session(v.ws_url, go))
    assert c.info["remote"] == "--connect"
    cams = []
    for head, data in frames:
        from spsw.view import camera_from_json
        cs = camera_from_json(head["camera"])
        cs.width, cs.height = head["size"]
        cams.append(list(cs.view[:]))
        ref = spsw.render(vol, spsw.Camera.from_struct(cs), size=tuple(head["size"]),
                          mode=head["settings"]["mode"])
        img = decode(data)
        assert img.shape == (128, 160, 4)
        diff = np.abs(img.astype(int) - np.asarray(ref).astype(int)).max()
        assert diff <= 1, "frame through spsw-server --serve differs from spsw.render by %d" % diff
    assert cams[0] != cams[1]                       # the drag moved the camera
    assert "chosen by the server" in err
    # the server is still serving, and stops on SIGTERM with status 0
    assert srv.poll() is None
    os.killpg(srv.pid, signal.SIGTERM)
    assert srv.wait(timeout=30) == 0, open(slog).read()
    assert "stopped by a signal" in open(slog).read()


def test_browser_sees_the_step_advance(procs, tmp_path):
    from test_view_browser import start_browser, stop_browser, wait_for
    tmp = str(tmp_path)
    ctl = start_insitu(procs, tmp, dump=False)
    v = ViewArgs(procs, tmp, ["--connect-file", ctl])
    d = start_browser(tmp_path)
    try:
        d.get(v.url)
        s0 = wait_for(d, "window.spswView && spswView.step !== null && spswView.step", 60)
        s1 = wait_for(d, "spswView.step > %d && spswView.step" % s0, 60)
        assert s1 > s0
        text = d.find_element("id", "sim").text
        assert re.match(r"step \d+ · t = ", text), text
        # the step shown is one the page received
        assert int(d.find_element("id", "sim").get_attribute("data-step")) >= s1
        # a drag in the page reaches the simulation: the frames' camera changes
        v0 = d.execute_script("return spswView.lastHeader.camera.view")
        from selenium.webdriver.common.action_chains import ActionChains
        img = d.find_element("id", "frame")
        ActionChains(d).move_to_element(img).click_and_hold().move_by_offset(60, 10) \
            .release().perform()
        wait_for(d, "spswView.lastHeader.seq > 0", 60)   # a frame rendered with the drag's camera
        v1 = d.execute_script("return spswView.lastHeader.camera.view")
        assert not np.allclose(v0, v1)
        assert d.execute_script("return spswView.errors") == []
    finally:
        stop_browser(d)


def test_option_refusals(tmp_path):
    """The new options refuse what makes no sense, with exit status 2."""
    srv, isrv = exe("spsw-server"), exe("spsw-insitu-server")
    cases = [
        ([isrv, "--nodes", "1", "--frames", "0", "--out", str(tmp_path / "f%d.png")], "needs --control"),
        ([isrv, "--nodes", "1", "--control-file", str(tmp_path / "c"), "--out", str(tmp_path / "f.png")],
         "--control-file needs --control"),
        ([isrv, "--nodes", "1"], "--control EP"),
        ([isrv, "--nodes", "1", "--insecure", "--control", "tcp://0.0.0.0:*", "--frames", "0",
          "--startup-timeout", "1"], None),
        ([srv, "--synthetic", "sphere", "--serve"], "go together"),
        ([srv, "--synthetic", "sphere", "--control", "tcp://127.0.0.1:*"], "go together"),
        ([srv, "--synthetic", "sphere", "--serve", "--control", "tcp://127.0.0.1:*", "--out",
          str(tmp_path / "f.png")], "leave out --out"),
        ([srv, "--synthetic", "sphere", "--serve", "--control", "tcp://0.0.0.0:*"],
         "reachable from other machines"),
    ]
    for args, needle in cases:
        r = subprocess.run(args, capture_output=True, text=True, timeout=60)
        if needle is None:
            # --insecure beyond loopback: allowed with a warning (then no ranks come: status 1)
            assert "warning: --insecure: the control channel listens beyond loopback" in r.stderr, r.stderr
            assert r.returncode == 1, r.stderr
            continue
        assert r.returncode == 2 and needle in r.stderr, (args, r.returncode, r.stderr)
    view = [sys.executable, "-m", "spsw.view", "--no-browser"]
    for args, needle in [(["--insitu", "tcp://127.0.0.1:1", "x.den"], "no FILE"),
                         (["--connect", "tcp://127.0.0.1:1"], "--connect needs FILE"),
                         ([], "give a volume FILE"),
                         (["--insitu", "tcp://127.0.0.1:1", "--connect-file", "x"], "give one of")]:
        r = subprocess.run(view + args, capture_output=True, text=True, timeout=60, env=package_env())
        assert r.returncode == 2 and needle in r.stderr, (args, r.stderr)
    r = subprocess.run(view + ["--connect-file", str(tmp_path / "missing")], capture_output=True,
                       text=True, timeout=60, env=package_env())
    assert r.returncode == 1 and "cannot read" in r.stderr
    # nothing answers there: a clear message after the attach timeout, status 1
    r = subprocess.run(view + ["--insitu", "tcp://127.0.0.1:9", "--attach-timeout", "2"],
                       capture_output=True, text=True, timeout=60, env=package_env())
    assert r.returncode == 1 and "no frame from the in-situ server" in r.stderr, r.stderr
