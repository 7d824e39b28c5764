"""The wheel: `pip wheel bindings/python` compiles and bundles libspsw (and
the GL and net layers where their dependencies exist) into a platform
wheel, which imports from a fresh virtual environment, from any directory,
with no SPSW_* variable.  About 10-30 s here (the build compiles the C
libraries); it needs PyPI for the isolated build environment (setuptools,
wheel) and is skipped, saying so, when PyPI cannot be reached.  Set
SPSW_TEST_WHEEL=0 to skip it."""

import os
import subprocess
import sys
import zipfile

import pytest

from conftest import REPO

pytestmark = pytest.mark.skipif(os.environ.get("SPSW_TEST_WHEEL") == "0",
                                reason="SPSW_TEST_WHEEL=0")

CHECK = r"""
import json, os, sys
import spsw
from spsw import _lib
here = os.path.dirname(spsw.__file__)
out = {"core": spsw.library_path, "pkg": here, "version": spsw.version()}
for stem, mod in (("gl", "_gl"), ("net", "_net")):
    try:
        m = __import__("spsw." + mod, fromlist=["x"])
        lib = getattr(m, "_" + stem)()
        out[stem] = getattr(lib, "_name", None)
    except Exception as e:
        out[stem] = "error: %s" % e
v = spsw.synthetic("sphere", 32)
img = spsw.render(v, spsw.Camera.orbit(30, 20), size=(32, 32))
out["pixels"] = int(img[..., :3].max())
print(json.dumps(out))
"""


def _clean_env():
    env = {k: v for k, v in os.environ.items() if not k.startswith("SPSW_")}
    env.pop("PYTHONPATH", None)
    return env


def test_wheel_builds_bundles_and_imports(tmp_path):
    wh = tmp_path / "wheelhouse"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(wh),
                        os.path.join(REPO, "bindings", "python")],
                       capture_output=True, text=True, timeout=600, env=_clean_env())
    if r.returncode != 0 and ("Could not find a version" in r.stdout + r.stderr or
                              "NewConnectionError" in r.stdout + r.stderr):
        pytest.skip("PyPI not reachable for the isolated build (setuptools, wheel)")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    wheels = list(wh.glob("spsw-*.whl"))
    assert len(wheels) == 1
    name = wheels[0].name
    assert "none-any" not in name and name.endswith(".whl") and "linux" in name, name
    names = zipfile.ZipFile(wheels[0]).namelist()
    assert "spsw/libspsw.so.0" in names, names
    modules = sorted(f for f in os.listdir(os.path.join(REPO, "bindings", "python", "spsw"))
                     if f.endswith(".py"))
    assert [m for m in modules if "spsw/" + m not in names] == [], names
    static = sorted(os.listdir(os.path.join(REPO, "bindings", "python", "spsw", "view_static")))
    assert [f for f in static if "spsw/view_static/" + f not in names] == [], names

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   check=True, timeout=300)
    py = str(venv / "bin" / "python")
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheels[0])],
                   check=True, timeout=300, env=_clean_env())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = subprocess.run([py, "-c", CHECK], cwd=str(elsewhere), capture_output=True, text=True,
                       timeout=300, env=_clean_env())
    assert r.returncode == 0, r.stderr
    import json
    out = json.loads(r.stdout.strip().splitlines()[-1])
    site = out["pkg"]
    assert site.startswith(str(venv)), out
    assert out["core"] == os.path.join(site, "libspsw.so.0"), out
    for stem in ("gl", "net"):
        if "spsw/libspsw-%s.so.0" % stem in names:
            assert out[stem] == os.path.join(site, "libspsw-%s.so.0" % stem), out
    assert out["pixels"] > 0
    # the console script of the viewer (docs/VIEW.md)
    r = subprocess.run([str(venv / "bin" / "spsw-view"), "--help"], cwd=str(elsewhere),
                       capture_output=True, text=True, timeout=120, env=_clean_env())
    assert r.returncode == 0 and "--nodes" in r.stdout, r.stderr
