"""spsw-view in a real headless browser (Debian's chromium + chromium-driver,
driven by selenium): load the page, wait for the first frame, drag, see the
image change, check that the final full-quality frame on screen equals
spsw.render of the same camera pixel for pixel, change a preset, bad input
shown in the page, save a PNG.

Skips with the reason when selenium, chromium or chromedriver is missing
(Debian: apt-get install chromium chromium-driver; pip install selenium);
CI installs them (scripts/setup-view.sh, called by .ci/run)."""

import base64
import os
import shutil
import tempfile
import time

import numpy as np
import pytest

import spsw
from viewhelp import ViewProc, curve_tf, decode

pytest.importorskip("aiohttp", reason="spsw-view needs aiohttp (pip install aiohttp)")
pytest.importorskip("PIL", reason="spsw-view needs Pillow (pip install pillow)")

SIZE = (192, 160)
INSTALL = "(Debian: apt-get install chromium chromium-driver; pip install selenium)"


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


def start_browser(download_dir, width=1000, height=760):
    """A headless chromium under selenium (no network, fresh profile);
    skips the test with the reason when something is missing."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("spsw-view browser test: selenium not installed " + INSTALL)
    browser, driver = _chromium(), shutil.which("chromedriver")
    if browser is None:
        pytest.skip("spsw-view browser test: no chromium " + INSTALL)
    if driver is None:
        pytest.skip("spsw-view browser test: no chromedriver " + INSTALL)
    profile = tempfile.mkdtemp(prefix="view-chrome-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = browser
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--no-first-run", "--no-default-browser-check",
              "--force-device-scale-factor=1", "--window-size=%d,%d" % (width, height),
              "--user-data-dir=" + profile):
        opts.add_argument(a)
    opts.add_experimental_option("prefs", {"download.default_directory": str(download_dir),
                                           "download.prompt_for_download": False})
    # an explicit driver: selenium never looks for one on the network
    d = webdriver.Chrome(options=opts, service=Service(executable_path=driver))
    d.set_page_load_timeout(30)
    d.set_script_timeout(30)
    d.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow",
                                                     "downloadPath": str(download_dir)})
    d._spsw_profile = profile
    return d


def stop_browser(d):
    try:
        d.quit()
    finally:
        shutil.rmtree(d._spsw_profile, ignore_errors=True)


def wait_for(d, js, timeout=30):
    """Poll a JS expression until it is truthy; returns its value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = d.execute_script("return " + js)
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError("timed out waiting for %s (errors in the page: %s)"
                         % (js, d.execute_script("return window.spswView && spswView.errors")))


def shown_pixels(d):
    """The RGBA pixels of the image the page shows (through a canvas)."""
    url = d.execute_script("""
        const img = document.getElementById('frame');
        const c = document.createElement('canvas');
        c.width = img.naturalWidth; c.height = img.naturalHeight;
        c.getContext('2d').drawImage(img, 0, 0);
        return c.toDataURL('image/png');""")
    return decode(base64.b64decode(url.split(",", 1)[1]))


def camera_of(head):
    c = spsw.CameraStruct()
    cam = head["camera"]
    c.view[:] = cam["view"]
    c.projection, c.fov_deg, c.ortho_height = cam["projection"], cam["fov_deg"], \
        cam["ortho_height"]
    return spsw.Camera.from_struct(c)


def render_like(vol, head, **kw):
    st = head["settings"]
    return spsw.render(vol, camera_of(head), size=tuple(head["size"]), parts=st["parts"],
                       method=st["method"], mode=st["mode"], **kw)


def drag(d, dx, dy, steps=12):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    img = d.find_element(By.ID, "frame")
    a = ActionChains(d, duration=40).move_to_element(img).click_and_hold()
    for _ in range(steps):
        a = a.move_by_offset(dx // steps, dy // steps)
    a.release().perform()


def test_browser_drag_preset_save(brain_path, brain, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select
    downloads = tmp_path / "downloads"
    downloads.mkdir()
    with ViewProc(brain_path, "--size", "%dx%d" % SIZE, "--up=-y", "--settle-ms", "200") as v:
        d = start_browser(downloads)
        try:
            d.get(v.url)
            wait_for(d, "window.spswView && spswView.finals >= 1")
            assert "spsw-view" in d.title
            head = d.execute_script("return spswView.lastFinalHeader")
            first = shown_pixels(d)
            assert first.shape == (SIZE[1], SIZE[0], 4)
            assert np.array_equal(first, spsw.render(brain, spsw.Camera.orbit(30, 20, up="-y"),
                                                     size=SIZE))
            views = [b.text for b in d.find_elements(By.CSS_SELECTOR, "#views button")]
            assert views == ["+x", "-x", "+y", "-y", "+z", "-z"]

            # drag: interactive frames, then one full-quality frame equal to spsw.render
            finals = d.execute_script("return spswView.finals")
            drag(d, 120, 36)
            wait_for(d, "spswView.finals > %d && spswView.lastHeader.final && "
                        "spswView.lastFinalHeader.seq >= spswView.seq - 1" % finals)
            assert d.execute_script("return spswView.frames - spswView.finals") >= 1
            head = d.execute_script("return spswView.lastFinalHeader")
            after = shown_pixels(d)
            assert np.count_nonzero(np.any(after != first, axis=2)) > 1000
            assert np.array_equal(after, render_like(brain, head))
            assert "event→frame" in d.find_element(By.ID, "readout").text

            # a preset from the TF panel
            finals = d.execute_script("return spswView.finals")
            Select(d.find_element(By.ID, "tf")).select_by_value("viridis")
            wait_for(d, "spswView.finals > %d && spswView.lastFinalHeader.settings.tf == "
                        "'viridis' && spswView.lastFinalHeader.seq >= spswView.seq" % finals)
            head = d.execute_script("return spswView.lastFinalHeader")
            lo, hi = spsw.default_tf_range(brain)
            tf = spsw.TransferFunction.preset("viridis", None, lo, hi, entries=1024)
            viridis = shown_pixels(d)
            assert np.array_equal(viridis, render_like(brain, head, tf=tf))

            # the opacity curve: drag a point of it up, with the histogram behind
            assert d.execute_script("return spswView.info.histogram.counts.length") == 128
            finals = d.execute_script("return spswView.finals")
            from selenium.webdriver.common.action_chains import ActionChains
            canvas = d.find_element(By.ID, "tfcurve")
            w, h = canvas.size["width"], canvas.size["height"]
            # the handle at x = 3/7 of the range, from the bottom to near the top
            x0 = int(3 + 3 / 7 * (w - 6)) - w // 2
            ActionChains(d, duration=40).move_to_element_with_offset(canvas, x0, h // 2 - 12) \
                .click_and_hold().move_by_offset(0, -20).move_by_offset(0, -40) \
                .release().perform()
            wait_for(d, "spswView.finals > %d && spswView.lastFinalHeader.settings.opacity == "
                        "'curve' && spswView.lastFinalHeader.seq >= spswView.seq" % finals)
            head = d.execute_script("return spswView.lastFinalHeader")
            pts = head["settings"]["curve"]
            assert len(pts) >= 8 and max(a for _, a in pts) > 0.8    # grabbed or inserted
            assert d.find_element(By.ID, "opacity").get_attribute("value") == "curve"
            shaped = shown_pixels(d)
            assert np.count_nonzero(np.any(shaped != viridis, axis=2)) > 500
            assert np.array_equal(shaped, render_like(brain, head,
                                                      tf=curve_tf(brain, "viridis", pts)))
            Select(d.find_element(By.ID, "opacity")).select_by_value("default")
            wait_for(d, "spswView.lastFinalHeader.settings.opacity == 'default' && "
                        "spswView.lastFinalHeader.seq >= spswView.seq")

            # bad input: a message in the page, the viewer goes on
            d.execute_script("spswView.send({t: 'camera', camera: {view: [2, 0, 0, 0, 0, 1, 0, "
                             "0, 0, 0, 1, 0, 0, 0, 0, 1]}})")
            wait_for(d, "spswView.errors.length >= 1")
            err = d.find_element(By.ID, "error")
            assert err.is_displayed() and "rigid" in err.text
            finals = d.execute_script("return spswView.finals")
            d.find_element(By.CSS_SELECTOR, "#views button[data-view='+x']").click()
            wait_for(d, "spswView.finals > %d && spswView.lastFinalHeader.seq >= spswView.seq"
                     % finals)
            plus_x = shown_pixels(d)
            assert np.array_equal(plus_x, spsw.render(brain, spsw.Camera.view("+x"), size=SIZE,
                                                      tf=tf))

            # Save PNG: the shown full-quality frame, downloaded
            d.find_element(By.ID, "save").click()
            path = downloads / "spsw-view.png"
            deadline = time.monotonic() + 20
            while not (path.exists() and path.stat().st_size > 0) and \
                    time.monotonic() < deadline:
                time.sleep(0.1)
            assert path.exists(), os.listdir(downloads)
            assert np.array_equal(decode(path.read_bytes()), plus_x)
        finally:
            stop_browser(d)
