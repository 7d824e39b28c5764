"""In-situ mode end to end: the Gray-Scott MPI simulation (1-4 ranks) rendered
by spsw-insitu-server while it runs; bad decompositions refused naming the
ranks; a stalled viewer does not stall the simulation.

Real processes on 127.0.0.1 (free ports), each under a timeout; every process
started here is killed (by its own process group) when a test ends."""
import os
import stat
import re
import signal
import struct
import subprocess
import time
import zlib

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
BUILD = os.environ.get("SPSW_BUILD", os.path.join(ROOT, "build"))
BIN = os.path.join(BUILD, "bin")
TF = os.path.join(ROOT, "examples", "insitu", "grayscott.tf")
HAVE_MPI = os.environ.get("SPSW_HAVE_MPI", "1" if os.path.exists(os.path.join(BIN, "spsw-grayscott")) else "") == "1"
need_mpi = pytest.mark.skipif(not HAVE_MPI, reason="no mpicc: spsw-grayscott not built")

MPI_ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_plm_rsh_agent="false", OMPI_MCA_btl_vader_single_copy_mechanism="none")


def exe(name, sub="bin"):
    path = os.path.join(BUILD, sub, name)
    if not os.access(path, os.X_OK):
        pytest.fail("%s is not built (run make)" % path)
    return path


def read_png(path):
    """RGBA8 PNG (as spsw_write_png writes it) -> uint8 array h x w x 4."""
    d = open(path, "rb").read()
    assert d[:8] == b"\x89PNG\r\n\x1a\n", path
    i, idat = 8, b""
    while i < len(d):
        n, = struct.unpack(">I", d[i:i + 4])
        t, c = d[i + 4:i + 8], d[i + 8:i + 8 + n]
        i += 12 + n
        if t == b"IHDR":
            w, h, bd, ct = struct.unpack(">IIBB", c[:10])
            assert bd == 8 and ct == 6, "RGBA8 expected"
        elif t == b"IDAT":
            idat += c
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, w * 4 + 1)
    out = np.zeros((h, w * 4), np.int32)
    prev = np.zeros(w * 4, np.int32)
    for y in range(h):
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        else:  # 1 sub, 3 average, 4 paeth: sequential along the row
            cur = np.zeros(w * 4, np.int32)
            for x in range(w * 4):
                a = cur[x - 4] if x >= 4 else 0
                b = prev[x]
                c = prev[x - 4] if x >= 4 else 0
                if f == 1:
                    p = a
                elif f == 3:
                    p = (a + b) // 2
                else:
                    q = a + b - c
                    pa, pb, pc = abs(q - a), abs(q - b), abs(q - c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (line[x] + p) & 255
        out[y] = cur
        prev = cur
    return out.reshape(h, w, 4).astype(np.uint8)


class Group:
    """Processes started by one test, each in its own process group."""

    def __init__(self):
        self.procs = []

    def start(self, args, log, env=None):
        f = open(log, "w")
        p = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                             env=env, start_new_session=True)
        f.close()
        self.procs.append(p)
        return p

    def wait(self, p, timeout):
        try:
            return p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail("%s did not finish within %d s" % (p.args[0], timeout))

    @staticmethod
    def session(sid):
        """pids of the processes of session sid (mpirun puts each rank in its
        own process group, but they stay in the session started here)."""
        out = []
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    with open("/proc/%s/stat" % d) as f:
                        if int(f.read().rsplit(")", 1)[1].split()[3]) == sid:
                            out.append(int(d))
                except (OSError, ValueError, IndexError):
                    pass
        return out

    def cleanup(self):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)  # mpirun forwards it to its ranks
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    pass
            for pid in self.session(p.pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            if p.poll() is None:
                p.wait(timeout=10)


@pytest.fixture
def group():
    g = Group()
    yield g
    g.cleanup()


def run_insitu(group, tmp, ranks, grid, server_args, sim_args, timeout=120):
    """Start the server, then mpirun the simulation against it.  Returns
    (server rc, server log, sim rc, sim log)."""
    # secure by default: the ranks attach with this run's keys from the connection file
    cf = os.path.join(tmp, "connect")
    slog, mlog = os.path.join(tmp, "server.log"), os.path.join(tmp, "sim.log")
    srv = group.start([exe("spsw-insitu-server"), "--nodes", str(ranks), "--connect-file", cf,
                       "--tf", TF, "--range", "0,0.45", "--timeout", "30"] + server_args, slog)
    t0 = time.time()
    while not os.path.exists(cf):
        if srv.poll() is not None or time.time() - t0 > 20:
            pytest.fail("server did not start:\n" + open(slog).read())
        time.sleep(0.05)
    sim = group.start(["mpirun", "--oversubscribe", "--allow-run-as-root", "--bind-to", "none",
                       "-np", str(ranks), exe("spsw-grayscott"), "--connect-file", cf,
                       "--grid", ",".join(map(str, grid))] + sim_args, mlog, env=MPI_ENV)
    src = group.wait(srv, timeout)
    mrc = group.wait(sim, timeout)
    return src, open(slog).read(), mrc, open(mlog).read()


FRAME_RE = re.compile(r"frame (\d+): step (\d+) .*-> (\S+)")


def check_frames_match_file_mode(group, tmp, ranks, sim_extra=()):
    """3 frames of a 30x26x34 run; frame 1 against spsw-render of the field
    the ranks dumped at its step.  Returns the simulation's log."""
    grid = (30, 26, 34)  # uneven blocks for 3 and 4 ranks
    size = "128x128"
    src, slog, mrc, mlog = run_insitu(
        group, tmp, ranks, grid,
        ["--frames", "3", "--every", "40", "--size", size, "--out", os.path.join(tmp, "f%d.png")],
        ["--steps", "100000", "--every", "5", "--exit-on-stop", "--dump-dir", tmp] + list(sim_extra))
    assert src == 0, slog
    assert mrc == 0, mlog
    frames = [(int(a), int(b), c) for a, b, c in FRAME_RE.findall(slog)]
    assert [f[0] for f in frames] == [0, 1, 2], slog
    steps = [f[1] for f in frames]
    assert steps[1] >= steps[0] + 40 and steps[2] >= steps[1] + 40, steps
    imgs = [read_png(f[2]) for f in frames]
    # the frames show an evolving field
    assert np.abs(imgs[0].astype(int) - imgs[2].astype(int)).max() > 20
    assert (imgs[0][..., :3] > 0).mean() > 0.02, "frame 0 is (nearly) empty"
    # frame 1 equals a file-mode render of the field dumped at its step
    dump = os.path.join(tmp, "v_%06d.raw" % steps[1])
    assert os.path.getsize(dump) == 4 * grid[0] * grid[1] * grid[2]
    ref = os.path.join(tmp, "ref.png")
    r = subprocess.run([exe("spsw-render"), "--volume", dump, "--dims", ",".join(map(str, grid)),
                        "--dtype", "f32", "--tf", TF, "--size", size, "--warp", "cpu", "--out", ref],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    diff = np.abs(imgs[1].astype(int) - read_png(ref).astype(int)).max()
    assert diff <= 1, "in-situ frame differs from the file-mode render by %d levels" % diff
    m = re.search(r"frames (\d+) missed (\d+)", mlog)
    assert m and int(m.group(1)) >= 3, mlog
    return slog, mlog


@need_mpi
@pytest.mark.parametrize("ranks", [1, 2, 3, 4])
def test_frames_match_file_mode(group, tmp_path, ranks):
    check_frames_match_file_mode(group, str(tmp_path), ranks)


@need_mpi
@pytest.mark.parametrize("halo", [0, 1, 2])
def test_halo_frames_match_file_mode(group, tmp_path, halo):
    """The seam test with the halo the simulation hands over: 0 (a view of
    the owned box only), 1 or 2 layers.  4 ranks (uneven 30x26x34 blocks);
    thinner than the ghost range, the ranks exchange the missing layers, and
    the frame equals the file-mode render of the dumped field (<= 1 level)."""
    slog, mlog = check_frames_match_file_mode(group, str(tmp_path), 4, ["--halo", str(halo)])
    m = re.search(r"halo (\d) halo_recv_bytes (\d+) halo_frame_bytes_max (\d+) halo_stage_bytes_max (\d+) "
                  r"halo_late (\d+)", mlog)
    assert m and int(m.group(1)) == halo, mlog
    recv, per_frame, stage = int(m.group(2)), int(m.group(3)), int(m.group(4))
    if halo == 2:  # enough halo: nothing exchanged, nothing staged
        assert recv == 0 and stage == 0, mlog
    else:
        # at least one layer of a neighbour's face per frame, and a ghost box staged
        assert per_frame >= 4 * min(26 * 34, 30 * 34, 30 * 26) // 2 and stage > 0, mlog


BAD = {
    # case: (texts the server's message must contain, rank whose endpoint it must name or None)
    # (decomp.c's ranks carry user ranks 10 + r: the messages name them)
    "gap": (["gap", "box 0 = rank 10 = node 0", "[0,9)x[0,16)x[0,12)", "box 1 = rank 11 = node 1",
             "[10,20)x[0,16)x[0,12)"], None),
    "overlap": (["boxes 0 and 2 overlap", "[0,8)x[0,16)x[0,12)", "[6,20)x[8,16)x[0,12)"], None),
    # a thin halo is refused only by a server without step scheduling (no exchange)
    "thin-plain": (["halo too thin", "rank 10 (node 0, pid", "ghost range [0,12)x[0,16)x[0,12)",
                    "spsw_server_insitu_enable"], 0),
    "pinwheel": (["not a guillotine decomposition"], None),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_decomposition_refused(case):
    r = subprocess.run([exe("insitu-decomp", "tests"), case], capture_output=True, text=True, timeout=60)
    out = r.stdout
    assert r.returncode == 0, "not refused (rc %d):\n%s%s" % (r.returncode, out, r.stderr)
    server = [l for l in out.splitlines() if l.startswith("server: ")]
    assert server and "in-situ decomposition refused" in server[0] and "SPSW_EDECOMP" in server[0], out
    texts, who = BAD[case]
    for t in texts:
        assert t in server[0], (t, server[0])
    eps = dict(re.findall(r"rank (\d+): box \S+ endpoint (\S+)", out))
    if who is not None:
        assert eps[str(who)] in server[0], "the message does not name rank %d: %s" % (who, server[0])
        for other, ep in eps.items():
            if int(other) != who:
                assert ep not in server[0]
    # every rank is told why, with the same message
    told = re.findall(r"rank \d+: the server refused this node: in-situ decomposition refused", out)
    assert len(told) == len(eps), out


# case: {rank: bytes of halo slabs it must receive per rendered frame (f32)}
HALO_RECV = {
    "good": {}, "periodic": {},
    "thin-low": {1: 16 * 12 * 4},   # x = 9, one layer below rank 1
    "thin-high": {0: 16 * 12 * 4},  # x = 11, the second layer above rank 0
    "halo0": {0: None, 1: None, 2: None, 3: None},
    "halo1": {0: None, 1: None, 2: None},  # rank 3 ends at the domain's far faces: needs nothing
}


@pytest.mark.parametrize("case", sorted(HALO_RECV))
def test_good_decomposition_accepted(case):
    """Accepted decompositions render the field's image; ranks whose halo is
    thinner than the ghost range (thin-*, halo0/1) get the missing layers
    from their neighbours (the exchange), and only those ranks stage."""
    r = subprocess.run([exe("insitu-decomp", "tests"), case], capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "accepted; frame: rendered" in r.stdout
    # the frame is the field's image (decomp.c compares it with spsw_render_image)
    m = re.search(r"image: max diff (\d+), ([\d.]+)% covered", r.stdout)
    assert m, r.stdout
    assert int(m.group(1)) <= 1 and float(m.group(2)) >= 5.0, r.stdout
    got = {int(a): (int(b), int(c), int(d)) for a, b, c, d in
           re.findall(r"rank (\d+): halo: (\d+) bytes sent, (\d+) received, (\d+) staged", r.stdout)}
    assert sorted(got) == sorted(HALO_RECV[case]), r.stdout
    for rank, want in HALO_RECV[case].items():
        assert got[rank][1] > 0 and got[rank][2] > 0, r.stdout
        if want is not None:
            # one frame (retries after a skip may add whole frames)
            assert got[rank][1] % want == 0, r.stdout


def test_halo_of_another_step_never_rendered():
    """Ranks that never reach the same step (rank r steps 2k + r): the rank
    that lacks a layer gets slabs of other steps only, so every frame is
    skipped (a late halo), never rendered with mismatched layers."""
    r = subprocess.run([exe("insitu-decomp", "tests"), "skew"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 4, r.stdout + r.stderr
    assert "did not arrive within the step's budget" in r.stdout, r.stdout
    # named by the rank's own number (user rank 10 + r), also in the server's blame
    assert "from rank 10 (node 0," in r.stdout and "failed: rank 11 (node 1, pid" in r.stdout, r.stdout
    m = re.search(r"rank 1: halo: \d+ bytes sent, (\d+) received, \d+ staged, (\d+) late", r.stdout)
    assert m and int(m.group(1)) > 0 and int(m.group(2)) >= 1, r.stdout


def sim_stats(log):
    m = re.search(r"mean_ms ([\d.]+) max_ms ([\d.]+) frames (\d+) missed (\d+) dropped (\d+) insitu_max_ms ([\d.]+)", log)
    assert m, log
    return dict(mean=float(m.group(1)), max=float(m.group(2)), frames=int(m.group(3)),
                dropped=int(m.group(5)), call_max=float(m.group(6)))


def read_times(path):
    """rank 0's per-step record: step -> (start ms since the run began, duration ms)"""
    out = {}
    for line in open(path):
        st, t, dt = line.split()
        out[int(st)] = (float(t), float(dt))
    return out


@need_mpi
def test_stalled_viewer_does_not_stall_simulation(group, tmp_path):
    """The viewer (server) stops reading for 3 s after frame 0.  While it is
    stalled the simulation must keep stepping at a normal pace, and no step
    may take longer than the longest step of the same run outside the stall
    plus the bound on a send (stall_ms) and some scheduling noise."""
    bound_ms = 50
    stall_ms = 3000
    grid = (40, 40, 40)
    common_srv = ["--frames", "3", "--every", "10", "--size", "96x96"]
    common_sim = ["--steps", "100000", "--every", "5", "--stall-ms", str(bound_ms), "--exit-on-stop"]
    res = {}
    for name, extra in (("free", []), ("stalled", ["--stall-after", "0", "--stall-ms", str(stall_ms)])):
        d = tmp_path / name
        d.mkdir()
        src, slog, mrc, mlog = run_insitu(group, str(d), 2, grid,
                                          common_srv + extra + ["--out", str(d / "f%d.png")],
                                          common_sim + ["--times", str(d / "times")])
        assert src == 0 and mrc == 0, slog + mlog
        steps = [int(b) for _, b, _ in FRAME_RE.findall(slog)]
        assert len(steps) == 3, slog
        res[name] = (sim_stats(mlog), steps, read_times(str(d / "times")))
    free, steps_f, times_f = res["free"]
    stalled, steps_s, times_s = res["stalled"]
    s0, s1 = steps_s[0], steps_s[1]
    window = times_s[s1][0] - times_s[s0][0]
    rate_s = (s1 - s0) / window
    # the same run's pace outside the stall (the machine's load varies between runs)
    last = max(times_s)
    outside = (last - (s1 - s0)) / (times_s[last][0] + times_s[last][1] - window)
    lf = max(times_f)
    rate_f = lf / (times_f[lf][0] + times_f[lf][1])
    max_win = max(times_s[k][1] for k in range(s0, s1 + 1))
    max_free = max(v[1] for v in times_f.values())
    print("free run: %.2f steps/ms, longest step %.1f ms; stalled viewer: %d steps in %.0f ms (%.2f steps/ms; "
          "%.2f outside the stall), longest step %.1f ms, longest spsw_insitu_step %.1f ms, reports dropped %d"
          % (rate_f, max_free, s1 - s0, window, rate_s, outside, max_win, stalled["call_max"], stalled["dropped"]))
    assert window >= stall_ms - 200, "frame 1 came before the stall ended?"
    # the simulation kept its pace while the viewer was stalled
    assert rate_s >= 0.2 * outside, (rate_s, outside)
    # and no step waited for the viewer beyond the bound: the longest step
    # inside the stall against the longest step of the same run outside it
    # (the free run only informs; the load differs between runs), plus the
    # bound and scheduling noise; and far below the stall itself
    max_out = max(v[1] for k, v in times_s.items() if k < s0 or k > s1)
    assert max_win <= max(max_out, 100) + bound_ms + 250, (max_win, max_out, max_free)
    assert max_win < stall_ms / 3, (max_win, stall_ms)


# The documented budget (docs/INSITU.md: all sends of one spsw_insitu_step
# call share one budget of stall_ms) and the margin the check allows on top
# of it for scheduling on a loaded machine (docs/QUALITY.md).  A call that
# gave each of its three frame sends (STEP+RENDERED, IMAGE, DONE) its own
# budget would take about 3 x STALL_BUDGET_MS.
STALL_BUDGET_MS = 60
STALL_MARGIN_MS = 30


def test_send_bound_with_full_queue():
    """A really full queue (inproc, high-water mark 1): the rank renders a
    frame the server gave up on while the server is not reading.  The longest
    spsw_insitu_step call, minus the time of the render itself, stays within
    the one shared budget (+ a small margin); with a 1500 ms budget the same
    run waits ~1.5 s, so it is the bound that keeps the simulation going."""
    def run(bound):
        r = subprocess.run([exe("insitu-stall-bound", "tests"), str(bound)], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        m = re.search(r"max_call_ms ([\d.]+) dropped (\d+) frames (\d+) .* render_ms ([\d.]+)", r.stdout)
        assert m, r.stdout
        return float(m.group(1)), int(m.group(2)), int(m.group(3)), float(m.group(4))
    call, dropped, frames, render = run(STALL_BUDGET_MS)
    print("stall budget %d ms: longest call %.1f ms, render %.2f ms, reports dropped %d"
          % (STALL_BUDGET_MS, call, render, dropped))
    assert frames == 2 and dropped > 0, (call, dropped, frames)  # the queue was full, both frames rendered
    # the call really waited on the full queue (else this run tests nothing)
    assert call - render >= 0.5 * STALL_BUDGET_MS, (call, render)
    assert call - render <= STALL_BUDGET_MS + STALL_MARGIN_MS, (call, render)
    call_big, _, _, _ = run(1500)
    assert call_big > 1000, call_big


def start_ranks(group, tmp, ranks, server_args):
    """spsw-insitu-server and `ranks` insitu-rank processes (no MPI: each
    rank its own process, so one can be killed).  Returns (server, its log
    path, {rank: pid})."""
    ep = os.path.join(tmp, "endpoint")
    slog = os.path.join(tmp, "server.log")
    # (these ranks are test programs without keys: --insecure, on loopback)
    srv = group.start([exe("spsw-insitu-server"), "--nodes", str(ranks), "--endpoint-file", ep, "--range", "0,1",
                       "--size", "96x96", "--insecure"] + server_args, slog)
    t0 = time.time()
    while not os.path.exists(ep):
        if srv.poll() is not None or time.time() - t0 > 20:
            pytest.fail("server did not start:\n" + open(slog).read())
        time.sleep(0.05)
    endpoint = open(ep).read().strip()
    logs = [os.path.join(tmp, "rank%d.log" % r) for r in range(ranks)]
    for r in range(ranks):
        group.start([exe("insitu-rank", "tests"), endpoint, str(r), str(ranks)], logs[r])
    pids = {}
    t0 = time.time()
    while len(pids) < ranks and time.time() - t0 < 20:
        for r in range(ranks):
            m = re.search(r"rank %d: pid (\d+)" % r, open(logs[r]).read())
            if m:
                pids[r] = int(m.group(1))
        time.sleep(0.02)
    assert len(pids) == ranks, [open(lg).read() for lg in logs]
    return srv, slog, pids


def wait_log(path, pattern, timeout):
    end = time.time() + timeout
    while time.time() < end:
        text = open(path).read()
        if re.search(pattern, text):
            return text
        time.sleep(0.02)
    pytest.fail("timeout waiting for /%s/ in:\n%s" % (pattern, open(path).read()))


@pytest.mark.parametrize("partial", [True, False], ids=["allow-partial", "default"])
def test_rank_gone(group, tmp_path, partial):
    """A rank that disappears (killed): the frame it was in fails naming it.
    With --allow-partial the others go on, every later frame is written and
    logged PARTIAL (its box left out, the rest as before); by default the
    run ends (exit 1) naming the rank and telling about --allow-partial,
    and the other ranks are stopped."""
    frames = 30
    srv, slog, pids = start_ranks(group, str(tmp_path), 3,
                                  ["--frames", str(frames), "--timeout", "3", "--out", str(tmp_path / "f%02d.png")]
                                  + (["--allow-partial"] if partial else []))
    wait_log(slog, r"frame 3: step", 60)
    os.kill(pids[1], signal.SIGKILL)
    rc = group.wait(srv, 60)
    log = open(slog).read()
    assert re.search(r"error: frame \d+: .*node 1 \(pid %d" % pids[1], log), log
    if not partial:
        assert rc == 1, log
        assert "a rank is gone: ending the run (--allow-partial goes on without it)" in log, log
        for r in (0, 2):                       # the others were told STOP
            end = time.time() + 15
            while time.time() < end and pid_alive(pids[r]):
                time.sleep(0.05)
            assert not pid_alive(pids[r]), "rank %d still running" % r
        return
    assert rc == 0, log
    written = FRAME_RE.findall(log)
    assert len(written) == frames, log
    part = [int(f) for f in re.findall(r"frame (\d+): step .* PARTIAL", log)]
    assert part and part == list(range(part[0], frames)), part   # every frame after the loss is partial
    assert "%d of them partial" % len(part) in log
    whole = read_png(str(tmp_path / ("f%02d.png" % (part[0] - 1))))
    last = read_png(str(tmp_path / ("f%02d.png" % (frames - 1))))
    cover = lambda im: int((im[:, :, :3].max(axis=2) > 8).sum())  # noqa: E731
    print("rank gone: %d partial frames; covered pixels %d (whole) -> %d (partial)"
          % (len(part), cover(whole), cover(last)))
    assert 0 < cover(last) < cover(whole)      # the box is missing, the rest is there


def pid_alive(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


@need_mpi
def test_secure_by_default(group, tmp_path):
    """Without keys the in-situ server makes a key pair for the run and
    writes it to the 0600 connection file: ranks that read it attach, a rank
    without the keys is refused (authentication failed), and running with
    neither --connect-file nor --insecure is refused before anything binds."""
    tmp = str(tmp_path)
    r = subprocess.run([exe("spsw-insitu-server"), "--nodes", "1", "--out", os.path.join(tmp, "x%d.png")],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--connect-file" in r.stderr and "--insecure" in r.stderr, r.stderr
    cf = os.path.join(tmp, "connect")
    slog = os.path.join(tmp, "server.log")
    srv = group.start([exe("spsw-insitu-server"), "--nodes", "1", "--connect-file", cf, "--frames", "2",
                       "--every", "20", "--size", "64x64", "--range", "0,0.45", "--timeout", "30",
                       "--out", os.path.join(tmp, "f%d.png")], slog)
    t0 = time.time()
    while not os.path.exists(cf):
        assert srv.poll() is None and time.time() - t0 < 20, open(slog).read()
        time.sleep(0.05)
    assert stat.S_IMODE(os.stat(cf).st_mode) == 0o600
    lines = open(cf).read().split("\n")
    assert lines[0].startswith("tcp://127.0.0.1:") and lines[1].startswith("curve ")
    # a rank with the endpoint only: refused
    plain = subprocess.run(["mpirun", "--oversubscribe", "--allow-run-as-root", "--bind-to", "none", "-np", "1",
                            exe("spsw-grayscott"), "--connect", lines[0], "--grid", "16", "--steps", "200"],
                           capture_output=True, text=True, timeout=60, env=MPI_ENV)
    assert "authentication failed" in plain.stdout + plain.stderr, plain.stdout + plain.stderr
    # the rank with the connection file: the frames are written
    mlog = os.path.join(tmp, "sim.log")
    sim = group.start(["mpirun", "--oversubscribe", "--allow-run-as-root", "--bind-to", "none", "-np", "1",
                       exe("spsw-grayscott"), "--connect-file", cf, "--grid", "16", "--steps", "100000",
                       "--every", "5", "--exit-on-stop"], mlog, env=MPI_ENV)
    assert group.wait(srv, 120) == 0, open(slog).read()
    assert group.wait(sim, 120) == 0, open(mlog).read()
    assert os.path.exists(os.path.join(tmp, "f0.png")) and os.path.exists(os.path.join(tmp, "f1.png"))
