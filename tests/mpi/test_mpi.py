"""spsw-mpi-render under mpirun (1-4 ranks) against spsw-render --parts N:
the same bytes to one level, for shear-warp and ray casting, projection
modes, perspective, a crop; argument errors end every rank; a frame
sequence."""
import os
import subprocess

import pytest

BUILD = os.environ.get("SPSW_BUILD", os.path.join(os.path.dirname(__file__), "..", "..", "build"))
MPI = os.path.join(BUILD, "bin", "spsw-mpi-render")
RENDER = os.path.join(BUILD, "bin", "spsw-render")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_plm_rsh_agent="false", OMPI_MCA_btl_vader_single_copy_mechanism="none")
MPIRUN = ["mpirun", "--oversubscribe", "--allow-run-as-root", "--bind-to", "none"]

pytestmark = pytest.mark.skipif(not os.path.exists(MPI), reason="spsw-mpi-render not built (no mpicc)")


def mpirun(np_, args, timeout=120):
    return subprocess.run(MPIRUN + ["-np", str(np_), MPI] + args, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def compare(tmp_path, np_, args, mpi_only=()):
    a, b = tmp_path / "mpi.raw", tmp_path / "one.raw"
    r = mpirun(np_, args + list(mpi_only) + ["--threads", "1", "--out", str(a)])
    assert r.returncode == 0, r.stderr
    r = subprocess.run([RENDER] + args + ["--parts", str(np_), "--warp", "cpu", "--out", str(b)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    x, y = a.read_bytes(), b.read_bytes()
    assert len(x) == len(y) and len(x) > 0
    worst = max(abs(p - q) for p, q in zip(x, y))
    assert worst <= 1, (np_, args, worst)
    assert max(x[0::4]) > 20          # something shows


BASE = ["--synthetic", "blobs:40", "--size", "64x64"]


@pytest.mark.parametrize("np_", [1, 2, 3, 4])
def test_shearwarp_matches_spsw_render(tmp_path, np_):
    compare(tmp_path, np_, BASE + ["--azimuth", "35", "--elevation", "25"])


@pytest.mark.parametrize("extra", [["--perspective", "35"], ["--method", "raycast"], ["--mode", "mip"],
                                   ["--mode", "average", "--perspective", "30"],
                                   ["--crop", "5:35,0:40,10:40", "--clip", "0.3,0.2,1,4"],
                                   ["--supersample", "2", "--perspective", "30"]])
def test_variants_match_spsw_render(tmp_path, extra):
    compare(tmp_path, 3, BASE + extra)


@pytest.mark.parametrize("np_", [1, 2, 3, 5])
def test_binary_swap_matches_the_tree(tmp_path, np_):
    compare(tmp_path, np_, BASE + ["--azimuth", "35", "--elevation", "25"], ["--compositing", "swap"])


def test_binary_swap_variants(tmp_path):
    compare(tmp_path, 3, BASE + ["--method", "raycast", "--mode", "mip"], ["--compositing", "swap"])
    compare(tmp_path, 4, BASE + ["--perspective", "30", "--crop", "2:38,0:40,5:40"], ["--compositing", "swap"])
    compare(tmp_path, 3, BASE + ["--supersample", "2"], ["--compositing", "swap"])


def test_stats_report_sparse_bytes(tmp_path):
    r = mpirun(4, BASE + ["--stats", "--threads", "1", "--out", str(tmp_path / "s.png")])
    assert r.returncode == 0, r.stderr
    line = [l for l in r.stderr.splitlines() if l.startswith("stats:")]
    assert len(line) == 1 and "ranks=4" in line[0] and "sparse" in line[0]


def test_frames(tmp_path):
    r = mpirun(2, BASE + ["--frames", "3", "--rotate", "30", "--threads", "1",
                          "--out", str(tmp_path / "f%02d.png")])
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["f00.png", "f01.png", "f02.png"]
    assert (tmp_path / "f00.png").read_bytes() != (tmp_path / "f01.png").read_bytes()


def test_errors_end_every_rank(tmp_path):
    r = mpirun(2, BASE + ["--compositing", "radix", "--out", str(tmp_path / "x.png")])
    assert r.returncode == 2 and "--compositing" in r.stderr
    r = mpirun(3, BASE + ["--frobnicate"])
    assert r.returncode == 2 and "unknown option" in r.stderr
    r = mpirun(2, BASE)
    assert r.returncode == 2 and "--out FILE is required" in r.stderr
    r = mpirun(2, BASE + ["--frames", "2", "--out", str(tmp_path / "x.png")])
    assert r.returncode == 2 and "needs a frame number" in r.stderr
    r = mpirun(2, ["--volume", str(tmp_path / "missing.den"), "--out", str(tmp_path / "x.png")])
    assert r.returncode == 2 and "cannot open: No such file" in r.stderr
    # more ranks than the crop can be cut into
    r = mpirun(3, BASE + ["--crop", "0:1,0:1,0:2", "--out", str(tmp_path / "x.png")])
    assert r.returncode == 2 and "cannot partition" in r.stderr
    r = subprocess.run([MPI, "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "--frames" in r.stdout and "MPI" in r.stdout
