"""Data larger than one machine (issue 20), for bench/run.py: start-up and
memory of spsw-server --distribute push against --distribute read, on files
written by spsw-synth (blobs, u8, raw).

Each configuration runs push and read alternately, `repeats` times, each a
fresh spsw-server --spawn with real spsw-node processes:

  start-up      spawn to first frame: the driver's clock from starting
                spsw-server to its "frame 1/" line (server start, node
                spawn, distribution, the first frame); also the server's own
                "nodes ready in" and the first frame's time
  memory        the kernel's peak RSS of every node (ru_maxrss from wait4,
                each node run under spsw-bench-rsswrap) and of the server
                (VmHWM sampled every 20 ms: its wait4 figure would include
                its nodes'), set
                against the node's ghost box (spsw-bench boxes: the server's
                partition) and the renderer's documented cache bound
                (SPSW_CACHE_DEFAULT_BYTES, read from include/spsw.h)

The files are written into the work directory and removed after their runs.
Nothing here holds a measured figure.
"""
import os
import re
import shutil
import subprocess
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# volumes: (name, dims, sparse file, node counts, distribution modes, frames)
PLANS = {
    "smoke": dict(volumes=[("synth64", (64, 64, 64), False, [2], ("push", "read"), 2)],
                  size=64, repeats=1, timeout=120),
    "quick": dict(volumes=[("synth192", (192, 192, 192), False, [2, 4], ("push", "read"), 2)],
                  size=128, repeats=3, timeout=300),
    "full": dict(volumes=[("synth256", (256, 256, 256), False, [2, 4, 8], ("push", "read"), 2),
                          ("synth512", (512, 512, 512), False, [2, 4, 8], ("push", "read"), 2)],
                 size=256, repeats=3, timeout=900),
    # make bench-large: the targets of issue 20.  1024^3: two frames (the
    # second builds the nodes' caches), push and read alternating 3 times
    # (start-up is noisy: the ratio is the medians'); 2048^3: one frame (a
    # second would add a cache of up to the 1 GiB bound to each node), once
    "large": dict(volumes=[("synth1024", (1024, 1024, 1024), True, [8], ("push", "read"), 2),
                           ("synth2048", (2048, 2048, 2048), True, [16], ("read",), 1)],
                  size=512, repeats=3, repeats_of={"synth2048": 1}, timeout=5400),
}

READY_RE = re.compile(r"(\d+) nodes ready in ([\d.]+) ms")
FRAME1_RE = re.compile(r"frame 1/\d+ azimuth [-\d.]+: ([\d.]+) ms")
PID_RE = re.compile(r"registered node (\d+) \(pid (\d+)")


def log(msg):
    import sys
    print("bench: " + msg, file=sys.stderr, flush=True)


def cache_bound_bytes():
    """SPSW_CACHE_DEFAULT_BYTES as include/spsw.h defines it."""
    with open(os.path.join(ROOT, "include", "spsw.h")) as f:
        m = re.search(r"#define SPSW_CACHE_DEFAULT_BYTES \(\(size_t\)(\d+) << (\d+)\)", f.read())
    if not m:
        raise SystemExit("bench: cannot find SPSW_CACHE_DEFAULT_BYTES in include/spsw.h")
    return int(m.group(1)) << int(m.group(2))


def stat(values):
    """Median, min, max and count of a list (run.py's records too)."""
    v = sorted(values)
    n = len(v)
    med = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
    return {"median": med, "min": v[0], "max": v[-1], "repeats": n}


def vm_hwm_kib(pid):
    """VmHWM of a live process in KiB, None when it cannot be read (run.py too)."""
    try:
        with open("/proc/%d/status" % pid) as f:
            hwm = [line for line in f if line.startswith("VmHWM:")]
        return int(hwm[0].split()[1]) if hwm else None
    except (OSError, ValueError, IndexError):
        return None


def read_rss(path):
    with open(path) as f:
        pid, kib, status = f.read().split()
    return int(pid), int(kib), int(status)


def rss_run(bins, args, rss_file, timeout):
    """Run args under spsw-bench-rsswrap --out; (returncode, peak KiB, seconds)."""
    t0 = time.monotonic()
    p = subprocess.run([bins["rsswrap"], "--out", rss_file] + args, capture_output=True, text=True,
                       timeout=timeout)
    secs = time.monotonic() - t0
    if p.returncode != 0:
        log("%s: exit %d: %s" % (os.path.basename(args[0]), p.returncode, p.stderr.strip()[-400:]))
        return p.returncode, None, secs
    return 0, read_rss(rss_file)[1], secs


def write_volume(bins, work, name, dims, sparse, timeout):
    """spsw-synth into work/NAME.raw; returns (path, writer peak KiB, write seconds) or None."""
    path = os.path.join(work, name + ".raw")
    args = [bins["synth"], "--dims", ",".join(map(str, dims)), "--field", "blobs", "--dtype", "u8",
            "--format", "raw", "--out", path, "--quiet"] + (["--sparse"] if sparse else [])
    rc, kib, secs = rss_run(bins, args, os.path.join(work, "synth-rss.txt"), timeout)
    if rc != 0:
        return None
    log("spsw-synth %s: %.1f s, peak RSS %.1f MiB, %.0f MiB on disk" %
        (name, secs, kib / 1024.0, os.stat(path).st_blocks * 512 / 2.0**20))
    return path, kib, secs


def ghost_voxels(bins, dims, nodes):
    import json
    p = subprocess.run([bins["bench"], "boxes", ",".join(map(str, dims)), str(nodes)], capture_output=True,
                       text=True, timeout=60)
    if p.returncode != 0:
        raise SystemExit("bench: spsw-bench boxes: %s" % p.stderr.strip())
    return json.loads(p.stdout)["ghost_voxels"]


def server_dir(bins, work):
    """A copy of spsw-server next to the RSS wrapper named spsw-node (what
    --spawn starts), which runs the real node."""
    d = os.path.join(work, "srv-big")
    os.makedirs(d, exist_ok=True)
    for src, dst in ((bins["server"], "spsw-server"), (bins["rsswrap"], "spsw-node")):
        if not os.path.exists(os.path.join(d, dst)):
            shutil.copy2(src, os.path.join(d, dst))
    return os.path.join(d, "spsw-server")


def one_run(bins, work, tfpath, path, dims, nodes, how, frames, plan):
    """One spsw-server --spawn run; a dict of the figures, or None."""
    rssdir = os.path.join(work, "rss-big")
    outdir = os.path.join(work, "frames-big-" + how)
    for d in (rssdir, outdir):
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
    t = str(plan["timeout"])
    cmd = [server_dir(bins, work), "--spawn", "--insecure",
           "--nodes", str(nodes), "--bind", "tcp://127.0.0.1:0", "--volume", path,
           "--dims", ",".join(map(str, dims)), "--dtype", "u8", "--tf", tfpath, "--ert", "0.95", "--warp", "cpu",
           "--size", "%dx%d" % (plan["size"], plan["size"]), "--frames", str(frames),
           "--distribute", how, "--timeout", t, "--startup-timeout", t,
           "--out", os.path.join(outdir, "f%d.png")]
    env = dict(os.environ, SPSW_BENCH_NODE=bins["node"], SPSW_BENCH_RSS_DIR=rssdir)
    lines, first = [], []
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)

    def reader():
        for line in proc.stderr:
            if not first and FRAME1_RE.search(line):
                first.append(time.monotonic())
            lines.append(line)
    th = threading.Thread(target=reader, daemon=True)
    th.start()
    # the server's own peak: VmHWM of its memory, sampled until it exits (its
    # wait4 ru_maxrss would be the largest of it and its reaped nodes)
    srv_kib, deadline = 0, t0 + plan["timeout"] + 60
    while proc.poll() is None:
        srv_kib = max(srv_kib, vm_hwm_kib(proc.pid) or 0)
        if time.monotonic() > deadline:
            proc.kill()
            proc.wait()
        time.sleep(0.02)
    th.join(10)
    text = "".join(lines)
    if proc.returncode != 0 or not first:
        log("spsw-server --distribute %s n=%d %s: exit %s: %s" % (how, nodes, os.path.basename(path),
                                                                  proc.returncode, text.strip()[-600:]))
        return None
    if how == "read" and ("%d nodes read their blocks" % nodes) not in text:
        log("spsw-server --distribute read: not every node read its block:\n" + text[-600:])
        return None
    ready, frame1 = READY_RE.search(text), FRAME1_RE.search(text)
    by_pid = {int(p): int(i) for i, p in PID_RE.findall(text)}
    node_kib = {}
    for _ in range(100):   # the wrappers write when their node has exited
        if len(os.listdir(rssdir)) >= nodes:
            break
        time.sleep(0.1)
    for name in os.listdir(rssdir):
        pid, kib, _st = read_rss(os.path.join(rssdir, name))
        if pid in by_pid:
            node_kib[by_pid[pid]] = kib
    if len(node_kib) != nodes:
        log("spsw-server %s n=%d: peak RSS of %d of %d nodes" % (how, nodes, len(node_kib), nodes))
        return None
    with open(os.path.join(outdir, "f0.png"), "rb") as f:
        png = f.read()
    return {"startup": 1000.0 * (first[0] - t0), "ready": float(ready.group(2)) if ready else None,
            "frame1": float(frame1.group(1)), "server_kib": srv_kib, "node_kib": node_kib,
            "png": png}


def records(bins, mode, work, tfpath):
    """Run the plan of `mode`; returns (records, notes for the tables)."""
    plan = PLANS[mode]
    cache = cache_bound_bytes()
    recs, notes = [], {"cache_bound": cache, "frames_equal": {}, "synth": {}}
    for name, dims, sparse, node_counts, modes, frames in plan["volumes"]:
        made = write_volume(bins, work, name, dims, sparse, plan["timeout"])
        if made is None:
            continue
        path, synth_kib, synth_s = made
        vbytes = dims[0] * dims[1] * dims[2]
        notes["synth"][name] = {"kib": synth_kib, "seconds": synth_s,
                                "disk": os.stat(path).st_blocks * 512, "bytes": vbytes}
        try:
            for n in node_counts:
                ghost = ghost_voxels(bins, dims, n)
                runs = {how: [] for how in modes}
                for rep in range(repeats_of(plan, name)):
                    for how in modes:
                        r = one_run(bins, work, tfpath, path, dims, n, how, frames, plan)
                        if r is None:
                            continue
                        log("%s n=%d %s #%d: start-up %.0f ms, server %.1f MiB, nodes max %.1f MiB" %
                            (name, n, how, rep + 1, r["startup"], r["server_kib"] / 1024.0,
                             max(r["node_kib"].values()) / 1024.0))
                        runs[how].append(r)
                if all(runs.get(h) for h in ("push", "read")):
                    notes["frames_equal"]["%s/%d" % (name, n)] = all(a["png"] == b["png"] for a in runs["push"]
                                                           for b in runs["read"])
                recs.extend(run_records(name, dims, n, frames, plan, runs, ghost, cache))
        finally:
            os.remove(path)
    return recs, notes


def run_records(name, dims, n, frames, plan, runs, ghost, cache):
    common = {"volume": name, "dims": list(dims), "image": plan["size"], "nodes": n, "threads": 1,
              "frames": frames, "volume_bytes": dims[0] * dims[1] * dims[2],
              "cache_bound_bytes": cache, "ghost_bytes": ghost}
    out = []
    for how, rs in runs.items():
        if not rs:
            continue
        base = dict(common, method=how)
        for metric, key, how_text in (
                ("startup_wall", "startup", "spawn to first frame: the driver's clock from starting spsw-server "
                                            "--spawn to its 'frame 1/' line"),
                ("ready_server", "ready", "the server's 'nodes ready in' (registration to every READY)"),
                ("first_frame_server", "frame1", "the server's time of frame 1")):
            vals = [r[key] for r in rs if r[key] is not None]
            if vals:
                out.append(dict(base, experiment="startup", metric=metric, unit="ms", how=how_text, **stat(vals)))
        out.append(dict(base, experiment="memory", metric="server_peak_rss_dist", unit="MiB",
                        how="VmHWM of spsw-server sampled every 20 ms until it exits; median over the runs",
                        **stat([r["server_kib"] / 1024.0 for r in rs])))
        worst = [max(r["node_kib"].values()) / 1024.0 for r in rs]
        out.append(dict(base, experiment="memory", metric="node_peak_rss_dist_max", unit="MiB",
                        how="the largest node's ru_maxrss in a run; median over the runs", **stat(worst)))
        # each node's peak RSS over its own ghost box bytes + the cache bound, worst node of a run
        over = [max(k * 1024.0 / (1.25 * ghost[i] + cache) for i, k in r["node_kib"].items()) for r in rs]
        out.append(dict(base, experiment="memory", metric="node_rss_of_bound", unit="ratio",
                        how="max over nodes of peak RSS / (1.25 x ghost box bytes + cache bound)", **stat(over)))
        above = [max(k * 1024.0 - ghost[i] for i, k in r["node_kib"].items()) / 2.0**20 for r in rs]
        out.append(dict(base, experiment="memory", metric="node_rss_above_ghost", unit="MiB",
                        how="max over nodes of peak RSS - ghost box bytes", **stat(above)))
    return out


# ------------------------------------------------------------------ tables
def _get(recs, vol, n, how, metric):
    for r in recs:
        if (r["experiment"] in ("startup", "memory") and r["volume"] == vol and r["nodes"] == n
                and r["method"] == how and r["metric"] == metric):
            return r
    return None


def mib(nbytes):
    return "%.0f MiB" % (nbytes / 2.0**20) if nbytes >= 10 * 2**20 else "%.2f MiB" % (nbytes / 2.0**20)


def _f(r, scale=1.0, fmt="%.0f"):
    return (fmt % (r["median"] * scale)) if r else "–"


def _ratio(a, b):
    return ("%.2f×" % (a["median"] / b["median"])) if (a and b and b["median"]) else "–"


def repeats_of(plan, name):
    """How many times push and read alternate for a volume of the plan."""
    return plan.get("repeats_of", {}).get(name, plan["repeats"])


def runs_text(plan):
    """'3 run(s) each' and the volumes that run otherwise."""
    t = "%d run(s) each" % plan["repeats"]
    other = plan.get("repeats_of", {})
    if other:
        t += " (%s)" % ", ".join("%s: %d" % kv for kv in sorted(other.items()))
    return t


def tables(recs, mode, notes):
    """The start-up and read-path memory tables (markdown lines)."""
    plan = PLANS[mode]
    cache = notes.get("cache_bound", 0)
    L = ["## Start-up: spawn to first frame, push vs read", "",
         "spsw-server --spawn with N spsw-node processes on spsw-synth's blobs (u8, raw file, in the page cache "
         "after writing it), push and read run alternately, %s, medians, %d² image, ert 0.95. Start-up is "
         "the driver's clock from starting the server to its 'frame 1/' line; 'ready' is the server's own "
         "registration-to-READY time." % (runs_text(plan), plan["size"]), "",
         "| volume | bytes | nodes | push start-up ms | read start-up ms | read / push | push ready ms | "
         "read ready ms | first frame push / read ms | frames equal |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for name, dims, _sparse, node_counts, _modes, _frames in plan["volumes"]:
        for n in node_counts:
            p, r = _get(recs, name, n, "push", "startup_wall"), _get(recs, name, n, "read", "startup_wall")
            if not (p or r):
                continue
            eq = notes.get("frames_equal", {}).get("%s/%d" % (name, n))
            L.append("| %s | %s | %d | %s | %s | %s | %s | %s | %s / %s | %s |" % (
                name, mib(dims[0] * dims[1] * dims[2]), n, _f(p), _f(r), _ratio(r, p),
                _f(_get(recs, name, n, "push", "ready_server")), _f(_get(recs, name, n, "read", "ready_server")),
                _f(_get(recs, name, n, "push", "first_frame_server")),
                _f(_get(recs, name, n, "read", "first_frame_server")),
                "–" if eq is None else ("yes" if eq else "**no**")))
    L += ["", "## Memory: the read path", "",
          "Peak RSS of every node (ru_maxrss from wait4, each node under spsw-bench-rsswrap) and of the server "
          "(its VmHWM sampled every 20 ms until it exits: its own wait4 figure would include its nodes'); "
          "ghost box = the largest node's box with its ghost voxels (the server's partition); the bound is "
          "1.25 × the node's own ghost box bytes + the renderer's documented cache bound "
          "(SPSW_CACHE_DEFAULT_BYTES = %.0f MiB); 'of bound' is the worst node's RSS / its bound. "
          "Medians over the runs, MiB." % (cache / 2.0**20), "",
          "| volume | nodes | server read | server push | ghost box | node max read | node max push | "
          "node − ghost (read) | of bound (read) |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, dims, _sparse, node_counts, _modes, _frames in plan["volumes"]:
        for n in node_counts:
            sr = _get(recs, name, n, "read", "server_peak_rss_dist")
            if not sr:
                continue
            g = max(sr["ghost_bytes"]) / 2.0**20
            L.append("| %s | %d | %s | %s | %.1f | %s | %s | %s | %s |" % (
                name, n, _f(sr, fmt="%.1f"), _f(_get(recs, name, n, "push", "server_peak_rss_dist"), fmt="%.1f"), g,
                _f(_get(recs, name, n, "read", "node_peak_rss_dist_max"), fmt="%.1f"),
                _f(_get(recs, name, n, "push", "node_peak_rss_dist_max"), fmt="%.1f"),
                _f(_get(recs, name, n, "read", "node_rss_above_ghost"), fmt="%.1f"),
                _f(_get(recs, name, n, "read", "node_rss_of_bound"), fmt="%.2f")))
    synth = notes.get("synth", {})
    if synth:
        L += ["", "spsw-synth wrote the files: " + "; ".join(
            "%s %s in %.1f s, %s on disk, writer peak RSS %.1f MiB" %
            (k, mib(v["bytes"]), v["seconds"], mib(v["disk"]), v["kib"] / 1024.0)
            for k, v in synth.items()) + "."]
    if mode == "large":
        L += [""] + targets(recs, notes)
    L.append("")
    return L


def targets(recs, notes):
    """Issue 20's targets, each with the figure of this run."""
    cache = notes["cache_bound"]

    def verdict(ok):
        return "**met**" if ok else "**missed**"
    L = ["## Targets (issue 20)", ""]
    sr, pr = _get(recs, "synth1024", 8, "read", "startup_wall"), _get(recs, "synth1024", 8, "push", "startup_wall")
    srv = _get(recs, "synth1024", 8, "read", "server_peak_rss_dist")
    ob = _get(recs, "synth1024", 8, "read", "node_rss_of_bound")
    nm = _get(recs, "synth1024", 8, "read", "node_peak_rss_dist_max")
    if srv:
        L.append("- 1024³ u8, 8 nodes, server peak RSS ≤ 64 MiB: %.1f MiB, %s" % (srv["median"], verdict(srv["median"] <= 64)))
    if ob and nm:
        L.append("- 1024³ u8, 8 nodes, node peak RSS ≤ 1.25 × ghost box + cache bound (%.0f MiB): worst node "
                 "%.1f MiB = %.2f of its bound, %s" % (cache / 2.0**20, nm["median"], ob["median"],
                                                        verdict(ob["median"] <= 1.0)))
    if sr and pr:
        L.append("- 1024³ u8, 8 nodes, start-up ≤ 0.5 × push: read %.0f ms, push %.0f ms, ratio %.2f, %s" % (
            sr["median"], pr["median"], sr["median"] / pr["median"], verdict(sr["median"] <= 0.5 * pr["median"])))
    big = [r for r in recs if r["volume"] == "synth2048" and r["metric"] in ("server_peak_rss_dist",
                                                                             "node_peak_rss_dist_max")]
    if len(big) == 2:
        top = max(r["max"] for r in big)
        L.append("- 2048³ u8 (sparse file), 16 nodes: rendered; largest process %.0f MiB ≤ 1024 MiB: %s" %
                 (top, verdict(top <= 1024)))
    else:
        L.append("- 2048³ u8, 16 nodes: **not rendered** in this run (see the log)")
    return L
