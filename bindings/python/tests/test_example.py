"""examples/python/spsw_pipeline.py runs and its step-by-step image equals render()."""

import os
import subprocess
import sys

import pytest

import pngdecode
from conftest import REPO


def test_example_runs(tmp_path):
    args = [sys.executable, os.path.join(REPO, "examples", "python", "spsw_pipeline.py"),
            "--size", "96", "--parts", "3", "--out", str(tmp_path)]
    try:
        from spsw import _net
        if _net.available():
            args += ["--nodes", "2"]
    except ImportError:
        pass
    p = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "max difference 0" in p.stdout, p.stdout
    a = pngdecode.read(str(tmp_path / "render.png"))
    b = pngdecode.read(str(tmp_path / "steps.png"))
    assert a.shape == (96, 96, 4) and (a == b).all()
    if "--nodes" in args:
        assert (pngdecode.read(str(tmp_path / "server.png")) == a).all()
