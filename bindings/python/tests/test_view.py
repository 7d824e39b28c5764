"""spsw-view without a browser: a real ``python -m spsw.view`` process on
127.0.0.1 and an aiohttp WebSocket client speaking the page's protocol.

The first frame equals spsw-render of the same view, the final frame after
a drag equals spsw.render of the camera the header reports (pixel for
pixel), settings reach the renderer, bad input is refused with a message
and the viewer keeps serving, every request needs the token, a closed page
stops its work, a flood is coalesced (no backlog)."""

import asyncio
import json
import urllib.error
import urllib.request

import numpy as np
import pytest

import spsw
from conftest import run_cli
from viewhelp import Client, ViewProc, curve_tf, decode

aiohttp = pytest.importorskip("aiohttp", reason="spsw-view needs aiohttp (pip install aiohttp)")
pytest.importorskip("PIL", reason="spsw-view needs Pillow (pip install pillow)")

SIZE = (192, 160)
ARGS = ["--size", "%dx%d" % SIZE, "--up=-y", "--settle-ms", "150"]


@pytest.fixture(scope="module")
def viewer(brain_path):
    with ViewProc(brain_path, *ARGS) as v:
        yield v


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 120))


async def _session(v, fn):
    async with aiohttp.ClientSession() as s:
        async with s.ws_connect(v.ws_url) as ws:
            return await fn(Client(ws))


def _render_like(vol, head, **kw):
    cam = spsw.Camera.from_struct(_cam_struct(head["camera"]))
    st = head["settings"]
    return spsw.render(vol, cam, size=tuple(head["size"]), parts=st["parts"],
                       method=st["method"], mode=st["mode"], supersample=st["supersample"], **kw)


def _cam_struct(d):
    c = spsw.CameraStruct()
    c.view[:] = d["view"]
    c.projection = d["projection"]
    c.fov_deg = d["fov_deg"]
    c.ortho_height = d["ortho_height"]
    return c


def test_first_frame_is_spsw_render_of_the_cli_view(viewer, brain_path, render_bin, tmp_path):
    async def go(c):
        head, data = await c.next()
        return c, head, data
    c, head, data = run(_session(viewer, go))
    assert c.info["dims"] == [128, 128, 84] and "+x" in c.info["views"]
    assert "anterior" not in c.info["views"]          # brainsmall.den has no orientation
    assert head["final"] and head["format"] == "png" and head["size"] == list(SIZE)
    img = decode(data)
    ref = run_cli(render_bin, ["--volume", brain_path, "--azimuth", "30", "--elevation", "20", "--up", "-y",
                               "--size", "%dx%d" % SIZE, "--warp", "cpu"], tmp_path / "ref.png")
    assert np.array_equal(img, ref)
    assert head["stats"]["total_ms"] > 0 and head["stats"]["encode_ms"] >= 0


def test_drag_streams_jpeg_then_final_equals_render(viewer, brain):
    async def go(c):
        first = await c.next(final=True)
        await c.send(t="orbit", dx=40, dy=-15)
        inter = await c.next()
        await c.send(t="pan", dx=10, dy=5)
        await c.send(t="zoom", factor=1.3)
        zoom = c.seq            # (the idle timer may give the final frame before settle)
        await c.send(t="settle")
        final = await c.next(final=True, seq=zoom)
        return first, inter, final
    first, inter, final = run(_session(viewer, go))
    assert not inter[0]["final"] and inter[0]["format"] == "jpeg"
    assert final[0]["format"] == "png" and final[0]["seq"] >= 4
    a, b = decode(first[1]), decode(final[1])
    assert np.count_nonzero(np.any(a != b, axis=2)) > 1000       # the view changed
    assert np.array_equal(b, _render_like(brain, final[0]))


def test_settings_and_named_views_reach_the_renderer(viewer, brain):
    async def go(c):
        await c.next(final=True)
        await c.send(t="set", settings={"tf": "viridis", "opacity": "sigmoid:0.5,0.1",
                                        "mode": "composite", "parts": 3}, final=True)
        tf_frame = await c.next(final=True, seq=c.seq)
        await c.send(t="view", name="-z", final=True)
        await c.send(t="set", settings={"mode": "mip", "tf": "default",
                                        "opacity": "default"}, final=True)
        mip = await c.next(final=True, seq=c.seq)
        await c.send(t="set", settings={"method": "raycast", "size": [96, 80]}, final=True)
        rc = await c.next(final=True, seq=c.seq)
        return tf_frame, mip, rc
    tf_frame, mip, rc = run(_session(viewer, go))
    lo, hi = spsw.default_tf_range(brain)
    tf = spsw.TransferFunction.preset("viridis", "sigmoid:0.5,0.1", lo, hi, entries=1024)
    assert tf_frame[0]["settings"]["parts"] == 3
    assert np.array_equal(decode(tf_frame[1]), _render_like(brain, tf_frame[0], tf=tf))
    assert mip[0]["settings"]["mode"] == "mip"
    ref = spsw.render(brain, spsw.Camera.view("-z"), size=SIZE, parts=3, mode="mip")
    assert np.array_equal(decode(mip[1]), ref)
    assert rc[0]["width"] == 96 and rc[0]["height"] == 80
    assert np.array_equal(decode(rc[1]), _render_like(brain, rc[0]))


def test_supersample_reaches_the_renderer(viewer, brain):
    async def go(c):
        await c.next(final=True)
        await c.send(t="set", settings={"supersample": 2}, final=True)
        ss = await c.next(final=True, seq=c.seq)
        await c.send(t="set", settings={"supersample": 9}, final=True)
        err = None
        while err is None:
            m = json.loads((await c.ws.receive(timeout=30)).data)
            if m.get("t") == "error":
                err = m
        return ss, err
    ss, err = run(_session(viewer, go))
    assert ss[0]["settings"]["supersample"] == 2
    assert np.array_equal(decode(ss[1]), _render_like(brain, ss[0]))
    assert "supersample" in json.dumps(err)


def test_opacity_curve_and_histogram(viewer, brain):
    pts = [[0, 0], [0.25, 0.0], [0.5, 0.6], [0.8, 0.1], [1, 0.9]]

    async def go(c):
        tf0 = None
        while tf0 is None:                   # info, then the tf summary, then frames
            m = json.loads((await c.ws.receive(timeout=30)).data)
            if m["t"] == "info":
                c.info = m
            elif m["t"] == "tf":
                tf0 = m
        await c.next(final=True)
        await c.send(t="set", settings={"opacity": "curve", "curve": pts}, final=True)
        default_curve = await c.next(final=True, seq=c.seq)
        await c.send(t="set", settings={"tf": "bone"}, final=True)
        bone = await c.next(final=True, seq=c.seq)
        errs = []
        for bad in ([[0, 0]], [[0, 0], [0.5, float("nan")]], [[0.5, 0], [0.2, 1]],
                    [[0, 0], [1, 2]], [[0, 0]] * 40, "linear"):
            await c.ws.send_str(json.dumps({"t": "set", "settings": {"curve": bad}}))
            errs.append(await c.error())
        await c.ws.send_str(json.dumps({"t": "set", "settings": {"opacity": "curve",
                                                                 "tf": "viridis"}}))
        return tf0, default_curve, bone, errs
    tf0, default_curve, bone, errs = run(_session(viewer, go))
    assert len(tf0["alpha"]) == 64 and len(tf0["rgb"]) == 64 and tf0["opacity"] == "default"
    ref_alpha = spsw.TransferFunction.for_volume(brain).table[:, 3]
    assert abs(tf0["alpha"][-1] - ref_alpha[-1]) < 1e-3
    assert default_curve[0]["settings"]["curve"] == pts
    assert np.array_equal(decode(default_curve[1]),
                          _render_like(brain, default_curve[0], tf=curve_tf(brain, None, pts)))
    assert np.array_equal(decode(bone[1]), _render_like(brain, bone[0],
                                                        tf=curve_tf(brain, "bone", pts)))
    text = "\n".join(errs)
    for needle in ("2..32", "finite", "decrease", "[0, 1]", "2..32", "pairs"):
        assert needle in text, (needle, text)


def test_histogram_of_the_info(viewer, brain):
    async def go(c):
        await c.next(final=True)
        return c.info
    info = run(_session(viewer, go))
    h = info["histogram"]
    lo, hi = spsw.default_tf_range(brain)
    assert h["range"] == [lo, hi] and len(h["counts"]) == 128
    ref, _ = np.histogram(brain.array, bins=128, range=(lo, hi))
    assert h["counts"] == ref.tolist()


def test_bad_input_is_answered_and_the_viewer_keeps_serving(viewer):
    async def go(c):
        await c.next(final=True)
        errs = []
        bad = [
            {"t": "camera", "camera": {"view": [float("nan")] * 16}},
            {"t": "camera", "camera": {"view": [1e308] * 16, "projection": 0}},
            {"t": "orbit", "dx": float("inf"), "dy": 0},
            {"t": "set", "settings": {"size": [100000, 100000]}},
            {"t": "set", "settings": {"tf": "no-such-preset"}},
            {"t": "set", "settings": {"opacity": "wobbly:3"}},
            {"t": "set", "settings": {"mode": "xray"}},
            {"t": "set", "settings": {"parts": 10 ** 9}},
            {"t": "view", "name": "anterior"},
            {"t": "zoom", "factor": 0},
            {"t": "launch-missiles"},
        ]
        for m in bad:
            await c.ws.send_str(json.dumps(m))
            errs.append(await c.error())
        await c.ws.send_str("{not json")
        errs.append(await c.error())
        await c.ws.send_str("[1, 2]")
        errs.append(await c.error())
        await c.ws.send_bytes(b"\x00\x01")
        errs.append(await c.error())
        await c.ws.send_str(json.dumps({"t": "orbit", "dx": 5, "dy": 5, "final": True}))
        head, data = await c.next(final=True)
        return errs, head
    errs, head = run(_session(viewer, go))
    text = "\n".join(errs)
    for needle in ("finite", "rigid", "finite", "16..2048", "no-such-preset", "opacity",
                   "xray", "parts", "anterior", "zoom", "launch-missiles", "JSON",
                   "JSON object", "binary"):
        assert needle in text, (needle, text)
    assert head["final"]


def test_a_flood_is_coalesced_and_reported(viewer):
    async def go(c):
        await c.next(final=True)
        for _ in range(3000):
            await c.ws.send_str('{"t": "orbit", "dx": 1, "dy": 0}')
        await c.send(t="settle")
        err = await c.error(timeout=30)
        frames = 0
        while True:
            head, _ = await c.next()
            frames += 1
            if head["final"]:
                break
        return err, frames
    err, frames = run(_session(viewer, go))
    assert "too many events" in err
    assert frames < 200       # the newest state only, never one frame per message


def test_every_request_needs_the_token(viewer):
    def get(url):
        try:
            with urllib.request.urlopen(url, timeout=10) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()
    assert get(viewer.url)[0] == 200
    assert b"spsw/view" not in get(viewer.url)[1] and b"<img id=\"frame\"" in get(viewer.url)[1]
    for path in ("/", "/static/view.js", "/status", "/ws"):
        assert get(viewer.base + path)[0] == 403
        assert get(viewer.base + path + "?token=" + "x" * len(viewer.token))[0] == 403
    assert get(viewer.base + "/static/view.js?token=" + viewer.token)[0] == 200

    async def ws_without():
        async with aiohttp.ClientSession() as s:
            with pytest.raises(aiohttp.WSServerHandshakeError) as e:
                await s.ws_connect(viewer.base.replace("http", "ws") + "/ws?token=bad")
            return e.value.status
    assert run(ws_without()) == 403


def test_a_closed_page_stops_its_work(viewer):
    def status():
        with urllib.request.urlopen(viewer.base + "/status?token=" + viewer.token,
                                    timeout=10) as r:
            return json.loads(r.read())

    async def go():
        async with aiohttp.ClientSession() as s:
            ws = await s.ws_connect(viewer.ws_url)
            c = Client(ws)
            await c.next(final=True)
            for i in range(20):
                await c.send(t="orbit", dx=3, dy=1)
            n = status()["sessions"]
            await ws.close()
            return n
    assert run(go()) >= 1
    import time
    deadline = time.monotonic() + 20
    while status()["sessions"] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert status()["sessions"] == 0
    frames = status()["frames"]
    time.sleep(1.0)
    assert status()["frames"] == frames         # nothing renders for a closed page


def test_loopback_check_and_cli_errors(tmp_path, brain_path):
    from spsw import view
    assert view._is_loopback("127.0.0.1") and view._is_loopback("localhost")
    assert not view._is_loopback("0.0.0.0") and not view._is_loopback("192.0.2.1")
    import subprocess
    import sys
    from conftest import package_env
    p = subprocess.run([sys.executable, "-m", "spsw.view", str(tmp_path / "missing.den"),
                        "--no-browser"], env=package_env(), capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 1 and "cannot read" in p.stderr
    p = subprocess.run([sys.executable, "-m", "spsw.view", brain_path, "--size", "99999x2"],
                       env=package_env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--size" in p.stderr
    # not loopback: a warning; 192.0.2.1 (TEST-NET-1) is no local address, so
    # nothing is bound and the failure to listen is reported
    p = subprocess.run([sys.executable, "-m", "spsw.view", brain_path, "--no-browser",
                        "--bind", "192.0.2.1"], env=package_env(), capture_output=True,
                       text=True, timeout=60)
    assert "WARNING" in p.stderr and "not loopback" in p.stderr and "token" in p.stderr
    assert p.returncode == 1 and "cannot listen on 192.0.2.1" in p.stderr, p.stderr


def test_nodes_render_through_the_server(brain_path, brain):
    if not spsw._net.available():
        pytest.skip("libspsw-net not built (libzmq missing)")

    async def go(c):
        head, data = await c.next(final=True)
        await c.send(t="orbit", dx=-60, dy=20, final=True)
        head2, data2 = await c.next(final=True, seq=c.seq)
        return c, (head, data), (head2, data2)
    with ViewProc(brain_path, "--nodes", "2", *ARGS) as v:
        c, first, second = run(_session(v, go))
    assert c.info["nodes"] == 2 and first[0]["nodes"] == 2
    for head, data in (first, second):
        assert head["settings"]["parts"] == 2
        ref = _render_like(brain, head)
        img = decode(data)
        assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
    assert v.proc.returncode == 0


def test_oriented_volume_has_the_anatomical_views(tmp_path):
    from conftest import blob_array
    from test_formats import write_nifti1
    path = tmp_path / "view-oriented.nii"
    write_nifti1(str(path), blob_array(), 2, pixdim=(1.0, 1.25, 1.5), qform=(0, 0, 0, 0, 0, 0))
    vol = spsw.read_volume(str(path))
    assert vol.axes is not None

    async def go(c):
        await c.next(final=True)
        await c.send(t="view", name="left", final=True)
        return await c.next(final=True, seq=c.seq)
    with ViewProc(path, *ARGS) as v:
        async def both():
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(v.ws_url) as ws:
                    c = Client(ws)
                    return c, await go(c)
        c, (head, data) = run(both())
    assert c.info["oriented"] and c.info["views"] == spsw.view_names()
    assert np.array_equal(decode(data), spsw.render(vol, spsw.Camera.view("left"), size=SIZE))
