#!/usr/bin/env python3
"""Measure spsw-view in a real headless chromium (docs/VIEW.md "Measured"):
frames per second while dragging and the event-to-frame latency (from the
mouse event's timestamp to the animation frame after the answering frame
was decoded), and optionally take the README's screenshot.

    PYTHONPATH=bindings/python SPSW_LIBRARY_PATH=build/lib \\
      python3 scripts/view-measure.py brainsmall.den --size 512x512 [--nodes 2] \\
      [--seconds 5] [--screenshot docs/img/spsw-view.png]

The drag is real input (DevTools Input.dispatchMouseEvent at about 60 Hz,
a circle of 80 px radius).  Needs aiohttp, Pillow, selenium, chromium and
chromedriver (scripts/setup-view.sh).
"""

import argparse
import json
import math
import select
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def start_view(path, args):
    cmd = [sys.executable, "-m", "spsw.view", path, "--no-browser"] + args
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        r, _, _ = select.select([p.stdout], [], [], 0.5)
        if r:
            line = p.stdout.readline()
            if line.startswith("spsw-view: http"):
                return p, line.split(" ", 1)[1].strip()
        if p.poll() is not None:
            break
    p.terminate()
    sys.exit("view-measure: spsw-view did not start")


def browser(width, height):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    profile = tempfile.mkdtemp(prefix="view-chrome-")
    o = webdriver.ChromeOptions()
    o.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--no-first-run", "--force-device-scale-factor=1",
              "--window-size=%d,%d" % (width, height), "--user-data-dir=" + profile):
        o.add_argument(a)
    d = webdriver.Chrome(options=o, service=Service(executable_path=shutil.which("chromedriver")))
    d.set_script_timeout(60)
    return d, profile


def wait_for(d, js, timeout=60):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = d.execute_script("return " + js)
        if v:
            return v
        time.sleep(0.05)
    raise SystemExit("view-measure: timed out waiting for " + js)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--nodes", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--screenshot")
    ap.add_argument("--extra", default="", help="more spsw-view options, one string")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    args = ["--size", a.size, "--up=-y"] + (["--nodes", str(a.nodes)] if a.nodes else []) \
        + a.extra.split()
    p, url = start_view(a.file, args)
    d, profile = browser(max(900, w + 380), max(700, h + 60))
    try:
        d.get(url)
        wait_for(d, "window.spswView && spswView.finals >= 1")
        rect = d.execute_script("const r = document.getElementById('frame')"
                                ".getBoundingClientRect(); return [r.left, r.top, r.width, "
                                "r.height]")
        cx, cy = rect[0] + rect[2] / 2, rect[1] + rect[3] / 2
        ev = lambda kind, x, y, **kw: d.execute_cdp_cmd(  # noqa: E731
            "Input.dispatchMouseEvent", dict(type=kind, x=x, y=y, button="left",
                                             clickCount=1, **kw))
        ev("mousePressed", cx, cy, buttons=1)
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < a.seconds:
            ang = 2 * math.pi * (time.monotonic() - t0) / 2.0
            ev("mouseMoved", cx + 80 * math.cos(ang) - 80, cy + 80 * math.sin(ang), buttons=1)
            n += 1
            time.sleep(max(0.0, t0 + n / 60.0 - time.monotonic()))
        ev("mouseReleased", cx, cy, buttons=0)
        wait_for(d, "spswView.lastHeader && spswView.lastHeader.final")
        m = d.execute_script("return {lat: spswView.latencies, fps: spswView.lastDragFps, "
                             "frames: spswView.dragFrames, time: spswView.dragTime, "
                             "stats: spswView.lastHeader.stats}")
        lat = sorted(m["lat"])
        out = {"size": a.size, "nodes": a.nodes, "mouse_events": n,
               "drag_seconds": round(m["time"], 2), "drag_frames": m["frames"],
               "frames_per_s": round(m["fps"], 1),
               "latency_ms_median": round(statistics.median(lat), 1) if lat else None,
               "latency_ms_p90": round(lat[int(0.9 * (len(lat) - 1))], 1) if lat else None,
               "final_frame_stats": {k: round(v, 2) if isinstance(v, float) else v
                                     for k, v in m["stats"].items()}}
        print(json.dumps(out, indent=1))
        if a.screenshot:               # the first view again, the whole page
            finals = d.execute_script("return spswView.finals")
            d.execute_script("spswView.send({t: 'reset', final: true})")
            wait_for(d, "spswView.finals > %d" % finals)
            width = d.execute_script("return document.getElementById('main').scrollWidth") + 12
            height = d.execute_script("return document.body.scrollHeight")
            d.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                              {"width": width, "height": height, "deviceScaleFactor": 1,
                               "mobile": False})
            time.sleep(0.5)
            d.save_screenshot(a.screenshot)
    finally:
        d.quit()
        shutil.rmtree(profile, ignore_errors=True)
        p.terminate()
        p.wait(timeout=30)


if __name__ == "__main__":
    main()
