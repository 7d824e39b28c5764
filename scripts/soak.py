#!/usr/bin/env python3
"""make soak: a long run of spsw-server with spawned spsw-node processes on
loopback. It records the resident memory of the server and of every node
over time, and each frame's time, and fails when a process's memory grows
by more than the bound after the warm-up.

Variables (environment; the make target passes SOAK_*):
  SOAK_NODES (8), SOAK_FRAMES (600), SOAK_SIZE (256: screen side),
  SOAK_VOLUME ("blobs:64": a --synthetic name, or a path for --volume),
  SOAK_RSS_MB (16: allowed growth per process, MiB),
  SOAK_RSS_FRACTION (0.10: plus this fraction of the warm-up RSS),
  SOAK_OUT (build/soak).

Growth = the largest RSS sampled in the last fifth of the run minus the
median RSS over the second tenth (after the warm-up); the bound is
SOAK_RSS_MB + SOAK_RSS_FRACTION x that median. Frame-time drift = the median
frame time of the last fifth / that of the second tenth. It is reported,
not judged: the machine's load moves it.

Writes rss.csv (t, pid, role, rss_kib), frames.csv (frame, total_ms) and
summary.json into SOAK_OUT. Exit status: 0 within the bound, 1 beyond it
or when the server failed.
"""
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time


def env(name, default, kind=str):
    v = os.environ.get(name, "")
    return kind(v) if v else default


def rss_kib(pid):
    try:
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def children(pid):
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open("/proc/%s/stat" % d) as f:
                st = f.read()
        except OSError:
            continue
        # the field after the parenthesised name is the state, then the ppid
        rest = st[st.rfind(")") + 2:].split()
        if len(rest) > 1 and int(rest[1]) == pid:
            out.append(int(d))
    return out


def main():
    build = os.environ.get("BUILD", "build")
    nodes = env("SOAK_NODES", 8, int)
    frames = env("SOAK_FRAMES", 600, int)
    size = env("SOAK_SIZE", 256, int)
    volume = env("SOAK_VOLUME", "blobs:64")
    bound_mb = env("SOAK_RSS_MB", 16.0, float)
    bound_frac = env("SOAK_RSS_FRACTION", 0.10, float)
    outdir = env("SOAK_OUT", os.path.join(build, "soak"))
    os.makedirs(outdir, exist_ok=True)
    server = os.path.join(build, "bin", "spsw-server")
    if not os.access(server, os.X_OK):
        print("soak: %s not built (make all)" % server, file=sys.stderr)
        return 1
    tmp = tempfile.mkdtemp(prefix="spsw-soak-", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    src = ["--volume", volume] if os.path.exists(volume) else ["--synthetic", volume]
    cmd = [server] + src + ["--nodes", str(nodes), "--spawn", "--frames", str(frames),
                            "--size", "%dx%d" % (size, size), "--rotate", "7", "--stats",
                            "--timeout", "30", "--out", os.path.join(tmp, "f%06d.raw")]
    print("soak: " + " ".join(cmd), flush=True)
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    frame_ms = []
    pat = re.compile(r"^stats: frame=(\d+) total=([0-9.]+)ms")

    def read_stats():
        for line in proc.stderr:
            m = pat.match(line)
            if m:
                frame_ms.append((int(m.group(1)), float(m.group(2))))
            elif "error" in line or "fail" in line:
                sys.stderr.write(line)
    reader = threading.Thread(target=read_stats, daemon=True)
    reader.start()
    samples = []  # (t, pid, role, kib)
    while proc.poll() is None:
        t = time.monotonic() - t0
        for pid, role in [(proc.pid, "server")] + [(c, "node") for c in children(proc.pid)]:
            k = rss_kib(pid)
            if k is not None:
                samples.append((t, pid, role, k))
        for name in os.listdir(tmp):  # the frames themselves are not kept
            try:
                os.unlink(os.path.join(tmp, name))
            except OSError:
                pass
        time.sleep(0.05)
    reader.join(timeout=5)
    rc = proc.wait()
    shutil.rmtree(tmp, ignore_errors=True)
    elapsed = time.monotonic() - t0
    with open(os.path.join(outdir, "rss.csv"), "w") as f:
        f.write("t_s,pid,role,rss_kib\n")
        for s in samples:
            f.write("%.3f,%d,%s,%d\n" % s)
    with open(os.path.join(outdir, "frames.csv"), "w") as f:
        f.write("frame,total_ms\n")
        for fr, ms in frame_ms:
            f.write("%d,%.3f\n" % (fr, ms))
    procs = {}
    for t, pid, role, k in samples:
        procs.setdefault((pid, role), []).append((t, k))
    worst = None
    rows = []
    ok = rc == 0 and len(frame_ms) >= frames
    for (pid, role), series in sorted(procs.items(), key=lambda x: (x[0][1] != "server", x[0][0])):
        if len(series) < 10:
            continue
        tend = series[-1][0]
        warm = [k for t, k in series if 0.1 * tend <= t < 0.2 * tend] or [series[len(series) // 10][1]]
        last = [k for t, k in series if t >= 0.8 * tend] or [series[-1][1]]
        base = statistics.median(warm)
        growth = max(last) - base
        bound = bound_mb * 1024 + bound_frac * base
        within = growth <= bound
        ok = ok and within
        rows.append({"pid": pid, "role": role, "rss_warm_kib": base, "rss_max_kib": max(k for _, k in series),
                     "growth_kib": growth, "bound_kib": bound, "within": within})
        if worst is None or growth > worst["growth_kib"]:
            worst = rows[-1]
    if not rows:
        ok = False
        print("soak: the run was too short to judge (fewer than 10 samples per process): raise SOAK_FRAMES")
    drift = None
    if len(frame_ms) >= 20:
        n = len(frame_ms)
        a = [ms for _, ms in frame_ms[n // 10:n // 5]]
        b = [ms for _, ms in frame_ms[4 * n // 5:]]
        drift = statistics.median(b) / statistics.median(a)
    summary = {"nodes": nodes, "frames": frames, "frames_done": len(frame_ms), "size": size, "volume": volume,
               "server_exit": rc, "elapsed_s": elapsed, "rss_bound_mb": bound_mb, "rss_bound_fraction": bound_frac,
               "processes": rows, "frame_ms_median": statistics.median([ms for _, ms in frame_ms]) if frame_ms else None,
               "frame_time_drift": drift, "ok": ok}
    with open(os.path.join(outdir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print("soak: %d nodes, %d of %d frames in %.0f s, server exit %d, median frame %.1f ms, drift %s"
          % (nodes, len(frame_ms), frames, elapsed, rc, summary["frame_ms_median"] or 0,
             "%.2f" % drift if drift else "n/a"))
    for r in rows:
        print("  %-6s pid %-7d warm %7.1f MiB  max %7.1f MiB  growth %+7.2f MiB (bound %.1f)  %s"
              % (r["role"], r["pid"], r["rss_warm_kib"] / 1024, r["rss_max_kib"] / 1024, r["growth_kib"] / 1024,
                 r["bound_kib"] / 1024, "ok" if r["within"] else "OVER"))
    print("soak: %s (%s)" % ("PASSED" if ok else "FAILED", os.path.join(outdir, "summary.json")))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
