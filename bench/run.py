#!/usr/bin/env python3
"""spsw benchmark driver (issue 8): `make bench`, `make bench-quick`, `make bench-smoke`.

Runs the harnesses built by mk/bench.mk and spsw-server with real spsw-node
processes, then writes into the output directory (default build/bench):

  results.json   a list of records, one per measurement (experiment, method,
                 volume, dims, image, nodes, threads, metric, unit, median,
                 min, max, repeats, ... and the machine)
  results.md     the tables (ratios included), the machine, the method
  *.png          plots (matplotlib; installed from PyPI when missing; the
                 tables are written regardless)

Nothing here holds a measured figure: every number comes from this run.
"""
import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import threading
import time

import bigdata
from bigdata import stat, vm_hwm_kib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEN = "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den"
REQUIRED = ("experiment", "method", "volume", "dims", "image", "nodes", "threads",
            "metric", "unit", "median", "min", "max", "repeats")
EXPERIMENTS = ("fig8", "fig9", "volpack", "memory", "startup")

# ------------------------------------------------------------------ plans
# frames: measured frames per configuration (spread over a 36-view rotation);
# warmup: frames rendered first and not counted.
PLANS = {
    "full": dict(
        fig8_volumes=["cube256", "neuron", "head"], sizes=[256, 512, 768], nodes=[1, 2, 4, 8, 16],
        frames=20, rc_frames=20, warmup=1, views=36,
        volpack=[(v, s) for v in ("brainsmall", "neuron", "cube256") for s in (256, 512, 768)],
        vp_frames=20, vp_steps=20,
        server_volumes=["head", "neuron", "cube256"], server_sizes=[256, 512, 768],
        server_nodes=[1, 2, 4, 8, 16], server_frames=20, server_warmup=1, jobs=2),
    "quick": dict(
        fig8_volumes=["cube256:4", "neuron:4", "head:2"], sizes=[128, 256], nodes=[1, 2, 4],
        frames=5, rc_frames=5, warmup=1, views=36,
        volpack=[("brainsmall:2", 128), ("cube256:4", 128)], vp_frames=5, vp_steps=5,
        server_volumes=["head:2", "cube256:4"], server_sizes=[256], server_nodes=[1, 2, 4],
        server_frames=5, server_warmup=1, jobs=2),
    "smoke": dict(
        fig8_volumes=["head:4"], sizes=[64], nodes=[1, 2], frames=2, rc_frames=2, warmup=1, views=36,
        volpack=[("brainsmall:4", 64)], vp_frames=2, vp_steps=2,
        server_volumes=["head:4"], server_sizes=[64], server_nodes=[2],
        server_frames=2, server_warmup=1, jobs=2),
}


def log(msg):
    print("bench: " + msg, file=sys.stderr, flush=True)


def sh(cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine_info():
    cpu, ncpu = "unknown", 0
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and cpu == "unknown":
                    cpu = line.split(":", 1)[1].strip()
                if line.startswith("processor"):
                    ncpu += 1
    except OSError:
        pass
    mem = ""
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
            mem = "%.1f GiB" % (kb / 1048576.0)
    except (OSError, ValueError, IndexError):
        pass
    cc = os.environ.get("CC", "cc")
    return {
        "cpu": cpu,
        "cores": ncpu or os.cpu_count(),
        "memory": mem,
        "compiler": sh([cc, "--version"]).splitlines()[0] if sh([cc, "--version"]) else cc,
        "cflags": "-O2 -g (the project's default CFLAGS)",
        "kernel": platform.release(),
        "libzmq": sh(["pkg-config", "--modversion", "libzmq"]),
        "volpack": sh(["dpkg-query", "-W", "-f=${Version}", "libvolpack1-dev"]),
        "git": sh(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "loadavg_start": os.getloadavg()[0],
    }


# ------------------------------------------------------------------ running
class Job:
    def __init__(self, name, cmd):
        self.name, self.cmd = name, cmd
        self.proc = None
        self.out = None
        self.err = None
        self.t0 = None

    def start(self):
        log("start %s" % self.name)
        self.t0 = time.time()
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        errs = []

        def err_reader():
            for line in self.proc.stderr:
                errs.append(line)
                print("  " + line.rstrip(), file=sys.stderr, flush=True)   # progress of the harness
        th = threading.Thread(target=err_reader, daemon=True)
        th.start()
        self.out = self.proc.stdout.read()
        self.proc.wait()
        th.join()
        self.err = "".join(errs)

    def done(self):
        return self.proc is not None and not self.reader.is_alive()


def run_pool(jobs, width, timeout_s):
    """Run jobs at most `width` at a time; return a list of (job, records)."""
    pending, running, results = list(jobs), [], []
    deadline = time.time() + timeout_s
    while pending or running:
        while pending and len(running) < width:
            j = pending.pop(0)
            j.start()
            running.append(j)
        time.sleep(0.1)
        for j in list(running):
            if j.done():
                running.remove(j)
                recs = parse_records(j.out or "")
                if j.proc.returncode != 0:
                    log("%s failed (exit %d): %s" % (j.name, j.proc.returncode, (j.err or "").strip()[-500:]))
                else:
                    log("done %s in %.0f s (%d records)" % (j.name, time.time() - j.t0, len(recs)))
                results.append((j, recs))
        if time.time() > deadline:
            for j in running:
                j.proc.kill()
            raise SystemExit("bench: timed out after %d s" % timeout_s)
    return results


def parse_records(text):
    recs = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                recs.append(json.loads(line))
            except ValueError:
                log("unparsable record: " + line[:200])
    return recs


# ------------------------------------------------------------------ server runs
FRAME_RE = re.compile(r"frame (\d+)/(\d+) azimuth ([-\d.]+): ([\d.]+) ms \(nodes ([\d.]+), render max ([\d.]+), "
                      r"merge max ([\d.]+), warp ([\d.]+)(?:, (?:tree|swap))?\)")
PID_RE = re.compile(r"registered node (\d+) \(pid (\d+)")


def server_run(bins, vol, raw, size, nodes, frames, warmup, tfpath, workdir, keep_png):
    """One spsw-server --spawn run; returns (per-frame dicts, node peak RSS KiB list, server KiB) or None."""
    rot = 360.0 / frames            # the measured frames cover one rotation evenly
    outdir = os.path.join(workdir, "frames")
    shutil.rmtree(outdir, ignore_errors=True)
    os.makedirs(outdir)
    # --insecure: no CURVE (loopback only), as when BENCH.md's figures were
    # measured; a default --spawn run encrypts (about +2 ms per 512^2 frame)
    base = [bins["server"], "--spawn", "--insecure", "--nodes", str(nodes), "--bind", "tcp://127.0.0.1:0",
            "--volume", raw["path"], "--dims", ",".join(map(str, raw["dims"])), "--dtype", "u8",
            "--spacing", ",".join("%.9g" % s for s in raw["spacing"]),
            "--tf", tfpath, "--ert", "0.95", "--warp", "cpu", "--size", "%dx%d" % (size, size),
            "--elevation", "20", "--azimuth", "%.6g" % (-warmup * rot), "--frames", str(frames + warmup),
            "--rotate", "%.6g" % rot, "--timeout", "120", "--out", os.path.join(outdir, "f%04d.png")]
    # spsw-server --spawn starts the spsw-node next to its own binary: a copy
    # of the server sits next to the RSS wrapper, which runs the real node
    srvdir = os.path.join(workdir, "srv")
    rssdir = os.path.join(workdir, "rss")
    os.makedirs(srvdir, exist_ok=True)
    if not os.path.exists(os.path.join(srvdir, "spsw-server")):
        shutil.copy2(bins["server"], os.path.join(srvdir, "spsw-server"))
        shutil.copy2(bins["rsswrap"], os.path.join(srvdir, "spsw-node"))
    env = dict(os.environ, SPSW_BENCH_NODE=bins["node"], SPSW_BENCH_RSS_DIR=rssdir)
    base[0] = os.path.join(srvdir, "spsw-server")
    for extra in (["--up", "z"], []):
        cmd = base[:2] + extra + base[2:]
        lines, pids = [], {}
        shutil.rmtree(rssdir, ignore_errors=True)
        os.makedirs(rssdir)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)

        def reader():
            for line in proc.stderr:
                lines.append(line)
                m = PID_RE.search(line)
                if m:
                    pids[int(m.group(2))] = 0
        th = threading.Thread(target=reader, daemon=True)
        th.start()
        hwm, srv_hwm = {}, 0
        t0 = time.time()
        while proc.poll() is None:
            for pid in list(pids):
                k = vm_hwm_kib(pid)
                if k is not None:
                    hwm[pid] = max(hwm.get(pid, 0), k)
            k = vm_hwm_kib(proc.pid)
            if k is not None:
                srv_hwm = max(srv_hwm, k)
            if time.time() - t0 > 600:
                proc.kill()
                log("spsw-server run timed out")
                break
            time.sleep(0.05)
        th.join(5)
        if proc.returncode == 2 and extra and any("unknown option" in l for l in lines):
            continue   # an older spsw-server without --up
        if proc.returncode != 0:
            log("spsw-server %s n=%d %d: exit %s: %s" % (vol, nodes, size, proc.returncode, "".join(lines[-3:]).strip()))
            return None
        fr = []
        for line in lines:
            m = FRAME_RE.search(line)
            if m:
                fr.append({"frame": int(m.group(1)), "total": float(m.group(4)), "nodes": float(m.group(5)),
                           "render_max": float(m.group(6)), "merge_max": float(m.group(7)),
                           "warp": float(m.group(8))})
        fr = [f for f in fr if f["frame"] > warmup]
        if len(fr) != frames:
            log("spsw-server %s n=%d: parsed %d of %d frames" % (vol, nodes, len(fr), frames))
            return None
        if keep_png:
            src = os.path.join(outdir, "f%04d.png" % warmup)
            if os.path.exists(src):
                shutil.copy(src, keep_png)
        shutil.rmtree(outdir, ignore_errors=True)
        # the kernel's peak RSS of every node process, written by the wrapper
        node_kib = []
        for _ in range(50):
            files = os.listdir(rssdir)
            if len(files) >= nodes:
                break
            time.sleep(0.1)
        for name in os.listdir(rssdir):
            try:
                with open(os.path.join(rssdir, name)) as f:
                    pid, kib, _st = f.read().split()
                node_kib.append(int(kib))
            except (OSError, ValueError):
                pass
        if len(node_kib) != nodes:
            log("spsw-server %s n=%d: peak RSS of %d of %d nodes" % (vol, nodes, len(node_kib), nodes))
        sampled = [hwm[p] for p in hwm if hwm[p] > 0]
        return fr, node_kib, srv_hwm, sampled
    return None


def server_records(bins, plan, machine_rec, workdir, imgdir, tfpath, vols_raw):
    recs = []
    for vol in plan["server_volumes"]:
        raw = vols_raw.get(vol)
        if raw is None:
            continue
        for size in plan["server_sizes"]:
            for n in plan["server_nodes"]:
                keep = None
                if n == plan["server_nodes"][-1] and size == plan["server_sizes"][-1]:
                    keep = os.path.join(imgdir, "server_%s_n%d_%d.png" % (vol.replace(":", "-"), n, size))
                t0 = time.time()
                res = server_run(bins, vol, raw, size, n, plan["server_frames"], plan["server_warmup"],
                                 tfpath, workdir, keep)
                if res is None:
                    continue
                fr, node_kib, srv_kib, sampled = res
                log("spsw-server %s n=%d %dx%d: median %.1f ms (%.0f s)" %
                    (vol, n, size, size, stat([f["total"] for f in fr])["median"], time.time() - t0))
                common = {"method": "shearwarp", "volume": vol, "dims": raw["dims"], "image": size,
                          "nodes": n, "threads": 1, "unit": "ms", "views": len(fr), "rotation_views": len(fr),
                          "warmup": plan["server_warmup"], "ert": 0.95,
                          "how": "spsw-server --spawn with %d spsw-node processes on this machine, tcp loopback, "
                                 "CPU warp; the server's per-frame time (camera sent -> warped)" % n}
                for key, metric in (("total", "frame_wall_server"), ("nodes", "frame_nodes_wall_server"),
                                    ("render_max", "render_slowest_node_server"),
                                    ("merge_max", "merge_slowest_node_server"), ("warp", "warp_server")):
                    r = dict(common, experiment="fig8", metric=metric)
                    r.update(stat([f[key] for f in fr]))
                    recs.append(r)
                if node_kib:
                    r = dict(common, experiment="memory", metric="node_peak_rss", unit="MiB",
                             how="peak RSS of each spsw-node process (the kernel's high-water mark, "
                                 "ru_maxrss from wait4 = VmHWM); median/min/max over the %d node processes"
                                 % len(node_kib))
                    r.update(stat([k / 1024.0 for k in node_kib]))
                    recs.append(r)
                if len(sampled) == n:
                    r = dict(common, experiment="memory", metric="node_vmhwm_sampled", unit="MiB",
                             how="VmHWM from /proc/PID/status of each spsw-node, sampled every 50 ms while "
                                 "it ran (a cross-check: may miss growth in the last 50 ms)")
                    r.update(stat([k / 1024.0 for k in sampled]))
                    recs.append(r)
                if srv_kib:
                    r = dict(common, experiment="memory", metric="server_peak_rss", unit="MiB",
                             how="VmHWM of the spsw-server process (holds the whole volume)")
                    r.update(stat([srv_kib / 1024.0]))
                    recs.append(r)
    return recs


# ------------------------------------------------------------------ tables
def fmt(v):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if v >= 100:
        return "%.0f" % v
    if v >= 10:
        return "%.1f" % v
    if v >= 1:
        return "%.2f" % v
    return "%.3f" % v


def cell(r):
    if r is None:
        return "–"
    return "%s [%s–%s]" % (fmt(r["median"]), fmt(r["min"]), fmt(r["max"]))


class Index:
    def __init__(self, recs):
        self.d = {}
        for r in recs:
            self.d[(r["experiment"], r["method"], r["volume"], r["image"], r["nodes"], r["metric"])] = r

    def get(self, exp, method, vol, image, nodes, metric):
        return self.d.get((exp, method, vol, image, nodes, metric))


def ratio(a, b):
    if a is None or b is None or not b["median"]:
        return None
    return a["median"] / b["median"]


def model(tm, tx, tset, n):
    """The paper's bound T_Np <= (Np - 1) ((Tm + Tx) / Np + Tset)."""
    return (n - 1) * ((tm + tx) / n + tset)


def machine_lines(machine, mode, elapsed):
    return ["# spsw benchmark results (%s run)" % mode, "",
            "Machine: **%s**, %s cores, %s RAM; compiler: %s (%s); Linux %s; libzmq %s; VolPack (libvolpack1-dev) "
            "%s; spsw git %s; run %s UTC, %.0f s, load average %.2f at the start." %
            (machine["cpu"], machine["cores"], machine["memory"], machine["compiler"], machine["cflags"],
             machine["kernel"], machine["libzmq"] or "?", machine["volpack"] or "?", machine["git"] or "?",
             machine["date_utc"], elapsed, machine["loadavg_start"]), ""]


def tables(recs, machine, plan, mode, elapsed, plots_note):
    ix = Index(recs)
    L = machine_lines(machine, mode, elapsed)
    L.append("Cells are `median [min–max]` over the measured frames (views spread over a %d-view rotation, after "
             "warm-up frames); times in ms. Every ratio divides two medians measured in this run." % plan["views"])
    L.append("")
    vols = []
    for r in recs:
        if r["experiment"] == "fig8" and r["volume"] not in vols:
            vols.append(r["volume"])
    # --- headline
    head_vol = next((v for v in vols if v.startswith("cube256")), None)
    big = max(plan["sizes"])
    if head_vol:
        L.append("## Headline: ray casting / shear-warp at %d² on %s" % (big, head_vol))
        L.append("")
        L.append("Critical path per frame (thread CPU time; see Fig. 8 below), and the same ratio from wall-clock "
                 "times.")
        L.append("")
        L.append("| nodes | shear-warp critical path | ray casting critical path | ray casting / shear-warp | "
                 "same, wall clock |")
        L.append("|---:|---:|---:|---:|---:|")
        for n in plan["nodes"]:
            sw = ix.get("fig8", "shearwarp", head_vol, big, n, "frame_critical_path_cpu")
            rc = ix.get("fig8", "raycast", head_vol, big, n, "frame_critical_path_cpu")
            rw = ratio(ix.get("fig8", "raycast", head_vol, big, n, "frame_critical_path"),
                       ix.get("fig8", "shearwarp", head_vol, big, n, "frame_critical_path"))
            rt = ratio(rc, sw)
            L.append("| %d | %s | %s | %s | %s |" % (n, cell(sw), cell(rc), ("**%.2f×**" % rt) if rt else "–",
                                                     ("%.2f×" % rw) if rw else "–"))
        L.append("")
    # --- fig 8
    L.append("## Fig. 8: frame time including compositing")
    L.append("")
    L.append("*Critical path* (what a cluster with one core per node would see): the slowest box's render plus the "
             "merges along the kd tree (finish(node) = max(finish(children)) + merge), plus the warp "
             "(shear-warp, CPU) or the conversion of the screen image (ray casting); every box rendered and every "
             "merge timed in one process, one thread, network transfer not included (see Fig. 9). The main "
             "columns add up *thread CPU times* (CLOCK_THREAD_CPUTIME_ID: the time the harness thread really "
             "ran, so time slices lost to other processes on this shared machine do not count); the *wall* "
             "columns add up wall-clock times of the same renders and merges. "
             "*Server wall* is the wall time of a frame through `spsw-server --spawn` with real `spsw-node` "
             "processes, all on this %s-core machine (so with more than %s nodes they share the cores); "
             "spsw-server renders by shear-warp only, so ray casting has no wall-time column." %
             (machine["cores"], machine["cores"]))
    L.append("")
    for v in vols:
        r0 = next(r for r in recs if r["volume"] == v and r["experiment"] == "fig8")
        L.append("### %s (%s)" % (v, "×".join(map(str, r0["dims"]))))
        L.append("")
        L.append("| screen | nodes | SW critical path | RC critical path | RC / SW | SW speed-up vs 1 node | "
                 "SW critical path, wall | RC critical path, wall | SW server wall |")
        L.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for s in plan["sizes"]:
            sw1 = ix.get("fig8", "shearwarp", v, s, plan["nodes"][0], "frame_critical_path_cpu")
            for n in plan["nodes"]:
                sw = ix.get("fig8", "shearwarp", v, s, n, "frame_critical_path_cpu")
                rc = ix.get("fig8", "raycast", v, s, n, "frame_critical_path_cpu")
                sww = ix.get("fig8", "shearwarp", v, s, n, "frame_critical_path")
                rcw = ix.get("fig8", "raycast", v, s, n, "frame_critical_path")
                wall = ix.get("fig8", "shearwarp", v, s, n, "frame_wall_server")
                rt, sp = ratio(rc, sw), ratio(sw1, sw)
                L.append("| %d² | %d | %s | %s | %s | %s | %s | %s | %s |" % (
                    s, n, cell(sw), cell(rc), ("%.2f×" % rt) if rt else "–", ("%.2f×" % sp) if sp else "–",
                    cell(sww), cell(rcw), cell(wall)))
        L.append("")
    # server-only volumes at sizes not in fig8 are in the table above when present
    # --- fig 9
    L.append("## Fig. 9: compositing time vs nodes")
    L.append("")
    L.append("Measured: the compositing part of the critical path alone (leaves start at 0): each merge timed, "
             "and each merge's incoming partial image sent for real through a ZeroMQ tcp loopback socket pair "
             "in the harness (transfer timed send → received). Shear-warp composites base-plane footprints, "
             "ray casting screen-space footprints. Model: T ≈ (Np−1)((Tm+Tx)/Np + Tset) with Tm (merge of two "
             "full images), Tx (transfer of one full image, the small-message time subtracted) and Tset (half a "
             "1-byte round trip) measured separately in the same run.")
    L.append("")
    for v in vols:
        tset = ix.get("fig9", "zmq", v, 0, 2, "Tset_small_message_half_round_trip")
        L.append("### %s" % v)
        L.append("")
        if tset:
            L.append("Tset = %s ms." % cell(tset))
            L.append("")
        L.append("| method | image | Tm (full image) | Tm, the reference loop | Tx (full image) |")
        L.append("|---|---|---:|---:|---:|")
        swm = next((r for r in recs if r["experiment"] == "fig9" and r["volume"] == v and r["method"] == "shearwarp"
                    and r["metric"] == "Tm_merge_full_image"), None)
        swx = next((r for r in recs if r["experiment"] == "fig9" and r["volume"] == v and r["method"] == "shearwarp"
                    and r["metric"] == "Tx_transfer_full_image"), None)
        swr = next((r for r in recs if r["experiment"] == "fig9" and r["volume"] == v and r["method"] == "shearwarp"
                    and r["metric"] == "Tm_reference_merge_full_image"), None)
        if swm:
            L.append("| shear-warp | base plane %d×%d (view 0) | %s | %s | %s |" % (
                swm["pixels"][0], swm["pixels"][1], cell(swm), cell(swr), cell(swx)))
        for s in plan["sizes"]:
            tm = ix.get("fig9", "raycast", v, s, 2, "Tm_merge_full_image")
            tx = ix.get("fig9", "raycast", v, s, 2, "Tx_transfer_full_image")
            tr = ix.get("fig9", "raycast", v, s, 2, "Tm_reference_merge_full_image")
            if tm:
                L.append("| ray casting | screen %d² | %s | %s | %s |" % (s, cell(tm), cell(tr), cell(tx)))
        L.append("")
        L.append("Tm, the reference loop: the same full-image over by the plain scalar loops spsw_composite_over "
                 "ran when the compositing targets were set (the library's merge is vectorised since): the "
                 "machine's yardstick, for bounds scaled by the run's Tm.")
        L.append("")
        L.append("Dense: each merge's image sent as w×h×16 bytes and merged by spsw_composite_over (the path "
                 "before protocol 3). Sparse: the nodes' path now — the image sparse-encoded reading only the "
                 "accumulator's active rect (spsw_plane_encode_sparse_active), sent, received as a message and "
                 "merged straight from its bytes (spsw_plane_merge_sparse_extent, which grows the receiver's "
                 "active rect); "
                 "its result is checked bit for bit against the dense merge in every frame. Bytes: all merges' "
                 "images of one frame. *Tree → server*: that sparse tree plus its last hop (the root's image "
                 "encoded, sent, placed by the server: spsw_plane_place_sparse). *Swap → server*: binary swap in "
                 "the same frames "
                 "(spsw_partition_swap_schedule: folds, log2 rounds of half-region trades, each stage as long as "
                 "its slowest process, then the pieces gathered: the server places them one after the other in "
                 "their order of arrival), "
                 "with the loopback transfers; its image is checked bit for bit against the tree's. Both as "
                 "if every node had a core of its own (the harness runs them one after the other).")
        L.append("")
        L.append("| nodes | SW merges | SW merges + transfers | SW sparse + transfers | SW tree → server "
                 "| SW swap → server | SW bytes dense → sparse (swap) "
                 "| SW model | RC %d² merges | RC %d² merges + transfers | RC sparse + transfers | RC tree → server "
                 "| RC swap → server | RC bytes dense → sparse (swap) | RC %d² model |" % (big, big, big))
        L.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        rtm = ix.get("fig9", "raycast", v, big, 2, "Tm_merge_full_image")
        rtx = ix.get("fig9", "raycast", v, big, 2, "Tx_transfer_full_image")
        for n in plan["nodes"]:
            a = ix.get("fig9", "shearwarp", v, big, n, "composite_tree")
            b = ix.get("fig9", "shearwarp", v, big, n, "composite_tree_with_loopback_transfers")
            c = ix.get("fig9", "raycast", v, big, n, "composite_tree")
            d = ix.get("fig9", "raycast", v, big, n, "composite_tree_with_loopback_transfers")
            bs = ix.get("fig9", "shearwarp", v, big, n, "composite_tree_sparse_with_loopback_transfers")
            ds = ix.get("fig9", "raycast", v, big, n, "composite_tree_sparse_with_loopback_transfers")
            def nbytes(meth):
                bd = ix.get("fig9", meth, v, big, n, "image_bytes_dense")
                bsp = ix.get("fig9", meth, v, big, n, "image_bytes_sparse")
                bsw = ix.get("fig9", meth, v, big, n, "image_bytes_swap_sparse")
                if not bd or not bsp or not bd["median"]:
                    return "—"
                return "%.0f → %.0f KiB (%.0f%%; swap %s KiB)" % (
                    bd["median"] / 1024, bsp["median"] / 1024, 100.0 * bsp["median"] / bd["median"],
                    "%.0f" % (bsw["median"] / 1024) if bsw else "—")
            # binary swap beside the tree, both to the server (the gather, the root's last hop)
            tsw = ix.get("fig9", "shearwarp", v, big, n, "composite_tree_sparse_to_server_with_loopback_transfers")
            ssw = ix.get("fig9", "shearwarp", v, big, n, "composite_swap_sparse_with_loopback_transfers")
            trc = ix.get("fig9", "raycast", v, big, n, "composite_tree_sparse_to_server_with_loopback_transfers")
            src = ix.get("fig9", "raycast", v, big, n, "composite_swap_sparse_with_loopback_transfers")
            ms = model(swm["median"], swx["median"], tset["median"], n) if (swm and swx and tset) else None
            mr = model(rtm["median"], rtx["median"], tset["median"], n) if (rtm and rtx and tset) else None
            L.append("| %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                n, cell(a), cell(b), cell(bs), cell(tsw), cell(ssw), nbytes("shearwarp"), fmt(ms), cell(c), cell(d),
                cell(ds), cell(trc), cell(src), nbytes("raycast"), fmt(mr)))
        L.append("")
    # --- volpack
    vp = [r for r in recs if r["experiment"] == "volpack"]
    if vp:
        L.append("## spsw vs VolPack")
        L.append("")
        L.append("One thread each, parallel projection, the same data and image size, VolPack's example transfer "
                 "function on both sides (opacity = density ramp 0→1 over 0..24 × gradient-magnitude ramp 0→1 over "
                 "5..20), its material and light, early ray termination at 0.95 on both sides (VolPack also drops "
                 "voxels below opacity 0.05, its VP_MIN_VOXEL_OPACITY). The two sides render the same view one "
                 "after the other, frame by frame. "
                 "*Per frame*: VolPack's fastest path (classified, run-length-encoded volume: vpShadeTable + "
                 "vpRenderClassifiedVolume) vs spsw_render_image (1 box, CPU warp). *Per simulation step* (new "
                 "data each step): VolPack must compute normals and classify (vpClassifyScalars) before rendering; "
                 "spsw points its volume at the new array and renders.")
        L.append("")
        L.append("Cells are thread CPU times (median [min–max]); the *wall* columns give the same ratio from "
                 "wall-clock times.")
        L.append("")
        L.append("| volume | image | per frame: VolPack | per frame: spsw | spsw / VolPack | wall | per step: VolPack "
                 "(of which classify) | per step: spsw | spsw / VolPack | wall |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        seen = []
        for r in vp:
            key = (r["volume"], r["image"])
            if key in seen:
                continue
            seen.append(key)
            v, s = key
            vf = ix.get("volpack", "volpack", v, s, 1, "frame_cpu")
            sf = ix.get("volpack", "spsw", v, s, 1, "frame_cpu")
            vs = ix.get("volpack", "volpack", v, s, 1, "step_cpu")
            vc = ix.get("volpack", "volpack", v, s, 1, "step_classify_part_cpu")
            ss = ix.get("volpack", "spsw", v, s, 1, "step_cpu")
            w1 = ratio(ix.get("volpack", "spsw", v, s, 1, "frame"), ix.get("volpack", "volpack", v, s, 1, "frame"))
            w2 = ratio(ix.get("volpack", "spsw", v, s, 1, "step"), ix.get("volpack", "volpack", v, s, 1, "step"))
            r1, r2 = ratio(sf, vf), ratio(ss, vs)
            L.append("| %s (%s) | %d² | %s | %s | %s | %s | %s (%s) | %s | %s | %s |" % (
                v, "×".join(map(str, r["dims"])), s, cell(vf), cell(sf), ("**%.2f×**" % r1) if r1 else "–",
                ("%.2f×" % w1) if w1 else "–", cell(vs), fmt(vc["median"]) if vc else "–", cell(ss),
                ("**%.2f×**" % r2) if r2 else "–", ("%.2f×" % w2) if w2 else "–"))
        L.append("")
        L.append("### spsw's shear-warp: threads, perspective, preprocessed-box memory")
        L.append("")
        L.append("From the same runs (each VolPack job runs alone on the machine). *Threads*: the per-frame "
                 "render of the table above, with 1 thread and with 2 alternating frame by frame (two renderers, each with "
                 "its preprocessed boxes warm), wall clock (thread scaling). *Perspective*: the same orbit with a "
                 "30° perspective camera against the parallel one, alternating frame by frame, one thread, thread "
                 "CPU time. *Cache*: what the renderer keeps after the rotation (one entry per principal axis "
                 "seen: runs of the cells that can contribute and their corner voxels' value and gradient), in "
                 "MiB, in bytes per kept voxel, and the kept voxels as a share of the volume's.")
        L.append("")
        L.append("| volume | image | 1 thread (wall) | 2 threads (wall) | speed-up | parallel | perspective | "
                 "perspective / parallel | cache MiB | bytes / kept voxel | kept voxels / volume voxels |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for v, s in seen:
            t1 = ix.get("volpack", "spsw", v, s, 1, "frame_wall_1thread")
            t2 = ix.get("volpack", "spsw", v, s, 1, "frame_wall_2threads")
            pa = ix.get("volpack", "spsw", v, s, 1, "frame_parallel_cpu")
            pe = ix.get("volpack", "spsw", v, s, 1, "frame_perspective_cpu")
            cb = ix.get("volpack", "spsw", v, s, 1, "cache_bytes")
            cv = ix.get("volpack", "spsw", v, s, 1, "cache_voxels")
            sp, pp = ratio(t1, t2), ratio(pe, pa)
            nvox = (cb or {}).get("volume_voxels")
            L.append("| %s | %d² | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                v, s, cell(t1), cell(t2), ("**%.2f×**" % sp) if sp else "–", cell(pa), cell(pe),
                ("**%.2f×**" % pp) if pp else "–", fmt(cb["median"] / 2**20) if cb else "–",
                fmt(cb["median"] / cv["median"]) if (cb and cv and cv["median"]) else "–",
                ("%.1f %%" % (100.0 * cv["median"] / nvox)) if (cv and nvox) else "–"))
        L.append("")
    # --- memory
    mem = [r for r in recs if r["experiment"] == "memory"]
    L.append("## Memory: peak RSS per node process")
    L.append("")
    if mem:
        L.append("Peak resident set size of every real `spsw-node` process in the server runs at the largest "
                 "screen: the kernel's high-water mark (ru_maxrss from wait4, the figure /proc/PID/status calls "
                 "VmHWM), collected by a small wrapper that `spsw-server --spawn` starts in place of spsw-node and "
                 "that runs the real node as its child. Cells are median [min–max] over the node processes, MiB. "
                 "The server process (VmHWM sampled from /proc) holds the whole volume.")
        L.append("")
        L.append("| volume | nodes | node peak RSS | cross-check: VmHWM sampled from /proc | server peak RSS |")
        L.append("|---|---:|---:|---:|---:|")
        ss = max(plan["server_sizes"])
        for v in plan["server_volumes"]:
            for n in plan["server_nodes"]:
                a = ix.get("memory", "shearwarp", v, ss, n, "node_peak_rss")
                c = ix.get("memory", "shearwarp", v, ss, n, "node_vmhwm_sampled")
                b = ix.get("memory", "shearwarp", v, ss, n, "server_peak_rss")
                if a or b:
                    L.append("| %s | %d | %s | %s | %s |" % (v, n, cell(a), cell(c), fmt(b["median"]) if b else "–"))
        L.append("")
    else:
        L.append("Not measured in this run: spsw-server / spsw-node were not available (see the log).")
        L.append("")
    if any(r["experiment"] == "startup" for r in recs):
        L.extend(bigdata.tables(recs, mode, machine.get("bigdata", {})))
    L.append("Plots: %s" % plots_note)
    L.append("")
    return "\n".join(L)


# ------------------------------------------------------------------ plots
def ensure_matplotlib():
    try:
        import matplotlib  # noqa: F401
        return True
    except ImportError:
        pass
    log("installing matplotlib from PyPI")
    for extra in ([], ["--break-system-packages"]):
        rc = subprocess.run([sys.executable, "-m", "pip", "install", "-q"] + extra + ["matplotlib"],
                            capture_output=True, text=True, timeout=600)
        if rc.returncode == 0:
            break
    try:
        import matplotlib  # noqa: F401
        return True
    except ImportError:
        return False


def plots(recs, plan, outdir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ix = Index(recs)
    vols = []
    for r in recs:
        if r["experiment"] == "fig8" and r["volume"] not in vols:
            vols.append(r["volume"])
    files = []
    nodes = plan["nodes"]
    # fig 8
    fig, axes = plt.subplots(1, len(vols), figsize=(5.2 * len(vols), 4.4), squeeze=False)
    for ax, v in zip(axes[0], vols):
        for s, col in zip(plan["sizes"], ("tab:blue", "tab:orange", "tab:green", "tab:red")):
            for meth, ls, mk, lab in (("shearwarp", "-", "o", "shear-warp"), ("raycast", "--", "s", "ray casting")):
                pts = [(n, ix.get("fig8", meth, v, s, n, "frame_critical_path_cpu")) for n in nodes]
                pts = [(n, r["median"]) for n, r in pts if r]
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, marker=mk, color=col,
                            label="%s %d² (critical path, CPU time)" % (lab, s))
            pts = [(n, ix.get("fig8", "shearwarp", v, s, n, "frame_wall_server")) for n in nodes]
            pts = [(n, r["median"]) for n, r in pts if r]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], ":", marker="^", color=col,
                        label="shear-warp %d² (server wall, %s cores)" % (s, os.cpu_count()))
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xticks(nodes)
        ax.set_xticklabels([str(n) for n in nodes])
        ax.set_xlabel("nodes")
        ax.set_ylabel("frame time incl. compositing (ms)")
        ax.set_title(v)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=5.5)
    fig.tight_layout()
    p = os.path.join(outdir, "fig8.png")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    files.append(p)
    # fig 9
    big = max(plan["sizes"])
    fig, axes = plt.subplots(1, len(vols), figsize=(5.2 * len(vols), 4.4), squeeze=False)
    for ax, v in zip(axes[0], vols):
        tset = ix.get("fig9", "zmq", v, 0, 2, "Tset_small_message_half_round_trip")
        swm = next((r for r in recs if r["experiment"] == "fig9" and r["volume"] == v and r["method"] == "shearwarp"
                    and r["metric"] == "Tm_merge_full_image"), None)
        swx = next((r for r in recs if r["experiment"] == "fig9" and r["volume"] == v and r["method"] == "shearwarp"
                    and r["metric"] == "Tx_transfer_full_image"), None)
        rtm = ix.get("fig9", "raycast", v, big, 2, "Tm_merge_full_image")
        rtx = ix.get("fig9", "raycast", v, big, 2, "Tx_transfer_full_image")
        for meth, col, tm, tx, lab in (("shearwarp", "tab:blue", swm, swx, "shear-warp (base plane)"),
                                       ("raycast", "tab:red", rtm, rtx, "ray casting (screen %d²)" % big)):
            for metric, ls, what in (("composite_tree_with_loopback_transfers", "-", "merges + transfers"),
                                     ("composite_tree", "--", "merges only")):
                pts = [(n, ix.get("fig9", meth, v, big, n, metric)) for n in nodes]
                pts = [(n, r["median"]) for n, r in pts if r]
                if pts:
                    ax.plot([q[0] for q in pts], [q[1] for q in pts], ls, marker="o", color=col,
                            label="%s: %s" % (lab, what))
            if tm and tx and tset:
                ax.plot(nodes, [model(tm["median"], tx["median"], tset["median"], n) for n in nodes], ":",
                        color=col, label="%s: model" % lab)
        ax.set_xscale("log", base=2)
        ax.set_xticks(nodes)
        ax.set_xticklabels([str(n) for n in nodes])
        ax.set_xlabel("nodes")
        ax.set_ylabel("compositing time (ms)")
        ax.set_title(v)
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    p = os.path.join(outdir, "fig9.png")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    files.append(p)
    # volpack
    vp = [r for r in recs if r["experiment"] == "volpack" and r["metric"] in ("frame_cpu", "step_cpu")]
    if vp:
        keys = []
        for r in vp:
            k = (r["volume"], r["image"], r["metric"])
            if k not in keys:
                keys.append(k)
        fig, ax = plt.subplots(figsize=(7, 4))
        xs = range(len(keys))
        for off, meth, col in ((-0.2, "volpack", "tab:gray"), (0.2, "spsw", "tab:blue")):
            vals = [(ix.get("volpack", meth, k[0], k[1], 1, k[2]) or {"median": 0})["median"] for k in keys]
            ax.bar([x + off for x in xs], vals, 0.4, label=meth, color=col)
        ax.set_xticks(list(xs))
        ax.set_xticklabels(["%s %d²\nper %s" % (k[0], k[1], k[2].replace("_cpu", "")) for k in keys], fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel("thread CPU time, ms (median)")
        ax.legend()
        ax.grid(True, axis="y", alpha=0.3)
        fig.tight_layout()
        p = os.path.join(outdir, "volpack.png")
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    mem = [r for r in recs if r["experiment"] == "memory" and r["metric"] == "node_peak_rss"]
    if mem:
        ss = max(plan["server_sizes"])
        fig, ax = plt.subplots(figsize=(6, 4))
        for v in plan["server_volumes"]:
            pts = [(n, ix.get("memory", "shearwarp", v, ss, n, "node_peak_rss")) for n in plan["server_nodes"]]
            pts = [(n, r) for n, r in pts if r]
            if pts:
                ax.errorbar([q[0] for q in pts], [q[1]["median"] for q in pts],
                            yerr=[[q[1]["median"] - q[1]["min"] for q in pts], [q[1]["max"] - q[1]["median"] for q in pts]],
                            marker="o", capsize=3, label=v)
        ax.set_xscale("log", base=2)
        ax.set_xticks(plan["server_nodes"])
        ax.set_xticklabels([str(n) for n in plan["server_nodes"]])
        ax.set_xlabel("nodes")
        ax.set_ylabel("peak RSS per node process (MiB)")
        ax.legend()
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        p = os.path.join(outdir, "memory.png")
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    return files


# ------------------------------------------------------------------ checks
def check(recs, md, expect):
    """The smoke test: every record well formed, the tables present."""
    errs = []
    if not recs:
        errs.append("no records")
    for i, r in enumerate(recs):
        for k in REQUIRED:
            if k not in r:
                errs.append("record %d lacks %s: %s" % (i, k, r))
        if errs:
            break
        if r["experiment"] not in EXPERIMENTS:
            errs.append("record %d: unknown experiment %r" % (i, r["experiment"]))
        for k in ("median", "min", "max"):
            if not isinstance(r[k], (int, float)) or not math.isfinite(r[k]) or r[k] < 0:
                errs.append("record %d: %s = %r" % (i, k, r[k]))
        if not (r["min"] <= r["median"] <= r["max"]):
            errs.append("record %d: not min <= median <= max: %r" % (i, r))
        if not isinstance(r["repeats"], int) or r["repeats"] < 1:
            errs.append("record %d: repeats %r" % (i, r["repeats"]))
        if not (isinstance(r["dims"], list) and len(r["dims"]) == 3 and all(d >= 1 for d in r["dims"])):
            errs.append("record %d: dims %r" % (i, r["dims"]))
        if r["unit"] not in ("ms", "MiB", "bytes", "voxels", "ratio"):
            errs.append("record %d: unit %r" % (i, r["unit"]))
        if r["nodes"] < 1 or r["threads"] < 1:
            errs.append("record %d: nodes/threads %r" % (i, r))
    have = set((r["experiment"], r["method"]) for r in recs) | set((r["experiment"], r["metric"]) for r in recs)
    for e in expect:
        if e not in have:
            errs.append("no %s/%s records" % e)
    # a frame cannot be shorter than its slowest box, nor the serial sum
    ix = Index(recs)
    for r in recs:
        if r["experiment"] == "fig8" and r["metric"] == "frame_critical_path":
            sl = ix.get("fig8", r["method"], r["volume"], r["image"], r["nodes"], "render_slowest_box")
            if sl is None or sl["min"] > r["max"] + 1e-9:
                errs.append("critical path below the slowest box: %r" % r)
    if any(r["experiment"] == "volpack" for r in recs):
        for m in ("frame_wall_2threads", "frame_perspective_cpu", "cache_bytes"):
            if not any(r["experiment"] == "volpack" and r["metric"] == m for r in recs):
                errs.append("no volpack/%s records" % m)
        if "### spsw's shear-warp: threads" not in md:
            errs.append("results.md lacks the threads/perspective/cache table")
    if any(r["experiment"] == "startup" for r in recs):
        for h in ("## Start-up: spawn to first frame", "## Memory: the read path"):
            if h not in md:
                errs.append("results.md lacks %r" % h)
    for h in ("## Fig. 8", "## Fig. 9", "Machine:"):
        if h not in md:
            errs.append("results.md lacks %r" % h)
    return errs


# ------------------------------------------------------------------ main
def write_outputs(recs, machine, plan, mode, out, no_plots):
    plots_note = "skipped (--no-plots)"
    if not no_plots and mode not in ("smoke", "large"):
        if ensure_matplotlib():
            try:
                files = plots(recs, plan, out)
                plots_note = ", ".join("`%s`" % os.path.relpath(p, out) for p in files)
            except Exception as e:  # a plot must not lose the tables
                plots_note = "failed (%s: %s); the tables above are complete" % (type(e).__name__, e)
        else:
            plots_note = "skipped: matplotlib could not be installed; the tables above are complete"
    elif mode == "smoke":
        plots_note = "not drawn in the smoke run"
    if mode == "large":
        md = "\n".join(machine_lines(machine, mode, machine.get("elapsed_s", 0)) +
                       bigdata.tables(recs, mode, machine.get("bigdata", {})))
    else:
        md = tables(recs, machine, plan, mode, machine.get("elapsed_s", 0), plots_note)
    with open(os.path.join(out, "results.md"), "w") as f:
        f.write(md + "\n")
    return md


def tables_only(a, plan):
    out = os.path.abspath(a.out or os.path.join(os.path.abspath(a.build), "bench"))
    with open(os.path.join(out, "results.json")) as f:
        recs = json.load(f)
    with open(os.path.join(out, "machine.json")) as f:
        machine = json.load(f)
    mode = machine.get("mode", "full")
    write_outputs(recs, machine, dict(PLANS.get(mode, {})), mode, out, a.no_plots)
    log("rewrote %s/results.md from %d records" % (out, len(recs)))
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build", help="build directory (binaries in BUILD/bin)")
    ap.add_argument("--out", default=None, help="output directory (default BUILD/bench)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small volumes, few frames: a smoke run")
    g.add_argument("--smoke", action="store_true", help="tiny run and a check of the records (make bench-smoke)")
    g.add_argument("--large", action="store_true",
                   help="only the big-data runs of issue 20 (1024^3 and 2048^3 files; make bench-large)")
    ap.add_argument("--jobs", type=int, default=None, help="in-process harnesses run at once (default 2)")
    ap.add_argument("--den", default=DEN, help="brainsmall.den")
    ap.add_argument("--no-server", action="store_true", help="skip the spsw-server runs")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--tables-only", action="store_true",
                    help="measure nothing: rewrite results.md and the plots from OUT/results.json and machine.json")
    a = ap.parse_args()
    mode = "smoke" if a.smoke else "quick" if a.quick else "large" if a.large else "full"
    plan = dict(PLANS.get(mode, PLANS["smoke"]))
    if mode == "large":   # the big-data runs alone
        plan.update(fig8_volumes=[], volpack=[], server_volumes=[])
    if a.tables_only:
        return tables_only(a, plan)
    if a.jobs:
        plan["jobs"] = a.jobs
    build = os.path.abspath(a.build)
    out = os.path.abspath(a.out or os.path.join(build, "bench"))
    imgdir = os.path.join(out, "img")
    work = os.path.join(out, "work")
    shutil.rmtree(imgdir, ignore_errors=True)   # the images of this run only
    for d in (out, imgdir, work):
        os.makedirs(d, exist_ok=True)
    bins = {k: os.path.join(build, "bin", v) for k, v in
            (("bench", "spsw-bench"), ("volpack", "spsw-bench-volpack"), ("server", "spsw-server"),
             ("node", "spsw-node"), ("rsswrap", "spsw-bench-rsswrap"), ("synth", "spsw-synth"))}
    if not os.access(bins["bench"], os.X_OK):
        raise SystemExit("bench: %s is missing: run `make bench`" % bins["bench"])
    if not os.path.exists(a.den) and mode != "large":
        if not a.smoke:
            raise SystemExit("bench: %s is missing (Debian package libvolpack1-dev)" % a.den)
        log("%s is missing: the smoke run uses a synthetic volume only" % a.den)
        plan.update(fig8_volumes=["cube256:8"], volpack=[], server_volumes=["cube256:8"])
    t_start = time.time()
    machine = machine_info()
    log("%s run on %s (%s cores), %s" % (mode, machine["cpu"], machine["cores"], machine["compiler"]))

    # in-process harnesses, `jobs` at a time, each single-threaded
    jobs = []
    for v in plan["fig8_volumes"]:
        jobs.append(Job("fig8 %s" % v, [
            bins["bench"], "fig8", "--volume", v, "--den", a.den,
            "--sizes", ",".join(map(str, plan["sizes"])), "--nodes", ",".join(map(str, plan["nodes"])),
            "--views", str(plan["views"]), "--frames", str(plan["frames"]), "--rc-frames", str(plan["rc_frames"]),
            "--warmup", str(plan["warmup"]), "--step", "1.0", "--images", imgdir]))
    have_vp = os.access(bins["volpack"], os.X_OK) and bool(plan["volpack"])
    vp_jobs = []
    if have_vp:
        for v, s in plan["volpack"]:
            vp_jobs.append(Job("volpack %s" % v, [
                bins["volpack"], "--volume", v, "--den", a.den, "--size", str(s), "--views", str(plan["views"]),
                "--frames", str(plan["vp_frames"]), "--steps", str(plan["vp_steps"]),
                "--warmup", str(plan["warmup"]), "--images", imgdir]))
    else:
        log("spsw-bench-volpack not built (VolPack missing): the VolPack comparison is skipped")
    recs = []
    for j, r in run_pool(jobs, plan["jobs"], 3600):
        recs.extend(r)
    # the VolPack jobs measure 2-thread scaling too: one at a time, alone
    for j, r in run_pool(vp_jobs, 1, 3600):
        recs.extend(r)

    # real processes: spsw-server --spawn with spsw-node, alone on the machine
    have_srv = (not a.no_server) and all(os.access(bins[k], os.X_OK) for k in ("server", "node", "rsswrap"))
    if have_srv:
        tfpath = os.path.join(work, "volpack-example.tf")
        with open(tfpath, "w") as f:
            f.write("# VolPack's example classification (classifyvolume.c), written by bench/run.py\n"
                    "range 0 255\nentries 256\npoint 0 1 1 1 0\npoint 24 1 1 1 1\npoint 255 1 1 1 1\n"
                    "gradient 5 20\n")
        vols_raw = {}
        for v in plan["server_volumes"]:
            path = os.path.join(work, v.replace(":", "-") + ".raw")
            p = subprocess.run([bins["bench"], "writevol", "--volume", v, "--den", a.den, "--out", path],
                               capture_output=True, text=True)
            if p.returncode == 0:
                vols_raw[v] = json.loads(p.stdout.strip().splitlines()[-1])
            else:
                log("cannot write %s: %s" % (v, p.stderr.strip()))
        recs.extend(server_records(bins, plan, machine, work, imgdir, tfpath, vols_raw))
        if os.access(bins["synth"], os.X_OK):
            big, machine["bigdata"] = bigdata.records(bins, mode, work, tfpath)
            recs.extend(big)
        else:
            log("spsw-synth not built: no start-up table in this run")
        for v in vols_raw.values():
            try:
                os.remove(v["path"])
            except OSError:
                pass
    else:
        log("spsw-server/spsw-node not available: no wall-time or memory figures in this run")

    elapsed = time.time() - t_start
    machine["loadavg_end"] = os.getloadavg()[0]
    machine["elapsed_s"] = round(elapsed, 1)
    machine["mode"] = mode
    mrec = {k: machine[k] for k in ("cpu", "cores", "compiler", "date_utc")}
    for r in recs:
        r["machine"] = mrec
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(recs, f, indent=1)
    with open(os.path.join(out, "machine.json"), "w") as f:
        json.dump(machine, f, indent=1)

    md = write_outputs(recs, machine, plan, mode, out, a.no_plots)
    shutil.rmtree(work, ignore_errors=True)
    log("%d records in %s/results.json, tables in results.md (%.0f s)" % (len(recs), out, elapsed))
    if a.smoke:
        expect = [("fig8", "shearwarp"), ("fig8", "raycast"), ("fig9", "shearwarp"), ("fig9", "raycast")]
        if have_vp:
            expect += [("volpack", "volpack"), ("volpack", "spsw")]
        if have_srv:
            expect += [("fig8", "frame_wall_server"), ("memory", "node_peak_rss"), ("startup", "startup_wall"),
                       ("memory", "server_peak_rss_dist")]
        errs = check(recs, md, expect)
        errs += ["read and push frames differ: %s" % k
                 for k, same in machine.get("bigdata", {}).get("frames_equal", {}).items() if not same]
        if errs:
            for e in errs[:20]:
                print("bench-smoke: FAIL: " + e)
            return 1
        print("bench-smoke: %d records checked (%s)" % (len(recs), ", ".join("%s/%s" % e for e in expect)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
