#!/usr/bin/env python3
"""make mutation-check: do the tests catch what they claim?

Reads tests/mutations/mutations.txt, copies the tree (without build/ and
.git) to a scratch directory, builds it and runs every suite the list names
once unmutated (they must pass), then for each mutation: replaces its code
snippet (which must occur exactly once in its file), rebuilds, runs its
suites, restores the file.  A mutation is

  caught    a suite failed (or timed out)
  survived  every suite passed: a test is missing or too weak
  stale     its snippet is not in the file (any more): refresh the list
  ambiguous its snippet occurs more than once: make it longer
  broken    the mutated tree does not build: fix the mutation

Exit status 1 when a mutation survived, was ambiguous or broken; stale ones
only warn (they are expected after a rewrite of the code they target)
unless MUTATION_STRICT=1.  MUTATIONS=id,id,... runs a subset.  The table
goes to stdout and to build/mutation-check/result.md, suite logs to
build/mutation-check/<id>.log.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
LIST = os.path.join(ROOT, "tests", "mutations", "mutations.txt")
OUT = os.path.join(ROOT, "build", "mutation-check")
JOBS = os.environ.get("MUTATION_JOBS", "2")

# suite name -> shell command run in the scratch tree after `make all`
SUITES = {
    # every cmocka suite of tests/core (test_harden, test_kernel, ... included)
    "core": "for s in tests/core/test_*.c; do t=$(basename $s .c); "
            "echo \"== $t\"; SPSW_DATA_DIR=$PWD/tests/data timeout 900 build/tests/$t || exit 1; done",
    "cli": "make --no-print-directory cli-check",
    "net": "for s in tests/net/test_net_*.c; do t=$(basename $s .c); echo \"== $t\"; "
           "timeout 900 build/tests/$t || exit 1; done",
    "integration": "make --no-print-directory net-integration",
    "insitu": "make --no-print-directory insitu-test",
    "gl": "timeout 900 build/tests/gl/test_glwarp && make --no-print-directory gl-render-check",
    "python": "make --no-print-directory pytest",
    "presets": "timeout 300 build/tests/test_tf_presets",
}


def parse(path):
    """Blocks: '=== id', 'file: PATH', 'suites: a b', 'why: ...', then the
    snippet between '<<<' and '>>>' and its replacement up to the next '==='."""
    muts, cur, mode = [], None, None
    with open(path) as f:
        for raw in f:
            line = raw.rstrip("\n")
            if line.startswith("=== "):
                if cur:
                    muts.append(cur)
                cur = {"id": line[4:].strip(), "find": [], "repl": [], "why": "", "file": "", "suites": []}
                mode = "head"
                continue
            if cur is None:
                continue  # preamble comments
            if mode == "head":
                if line.startswith("file:"):
                    cur["file"] = line[5:].strip()
                elif line.startswith("suites:"):
                    cur["suites"] = line[7:].split()
                elif line.startswith("why:"):
                    cur["why"] = line[4:].strip()
                elif line == "<<<":
                    mode = "find"
            elif mode == "find":
                if line == ">>>":
                    mode = "repl"
                else:
                    cur["find"].append(line)
            elif mode == "repl":
                cur["repl"].append(line)
    if cur:
        muts.append(cur)
    for m in muts:
        while m["repl"] and m["repl"][-1] == "":
            m["repl"].pop()
        m["find"] = "\n".join(m["find"])
        m["repl"] = "\n".join(m["repl"])
        bad = [s for s in m["suites"] if s not in SUITES]
        if not m["file"] or not m["find"] or not m["suites"] or bad:
            sys.exit("mutation-check: %s: needs file:, suites: (known: %s) and a <<< snippet >>>"
                     % (m["id"], " ".join(SUITES)))
    return muts


def caught_by(log):
    """The first failing test named in a suite log (cmocka, pytest), or ''."""
    pats = [r"^\[  FAILED  \] (test_\w+)$", r"^FAILED (\S+)", r"^(\S+\.py:\d+): \w*Error",
            r"^FAIL: (.*)$"]
    try:
        text = open(log, errors="replace").read()
    except OSError:
        return ""
    for p in pats:
        m = re.search(p, text, re.M)
        if m:
            return m.group(1)
    return ""


def run(cmd, cwd, log, timeout=1800):
    t0 = time.time()
    with open(log, "a") as lf:
        lf.write("\n$ %s\n" % cmd)
        lf.flush()
        try:
            rc = subprocess.run(cmd, shell=True, cwd=cwd, stdout=lf, stderr=subprocess.STDOUT,
                                timeout=timeout, stdin=subprocess.DEVNULL).returncode
        except subprocess.TimeoutExpired:
            lf.write("\n(timeout after %d s)\n" % timeout)
            rc = 124
    return rc, time.time() - t0


def main():
    muts = parse(LIST)
    only = [s for s in os.environ.get("MUTATIONS", "").split(",") if s]
    if only:
        muts = [m for m in muts if m["id"] in only]
    os.makedirs(OUT, exist_ok=True)
    scratch = tempfile.mkdtemp(prefix="spsw-mutation.")
    try:
        print("mutation-check: %d mutations, scratch tree %s" % (len(muts), scratch), flush=True)
        subprocess.run("tar -C %s --exclude=./build --exclude=./.git -cf - . | tar -C %s -xf -" % (ROOT, scratch),
                       shell=True, check=True)
        data = os.path.join(ROOT, "tests", "data")
        if os.path.isdir(data) and not os.path.exists(os.path.join(scratch, "tests", "data")):
            shutil.copytree(data, os.path.join(scratch, "tests", "data"))
        base_log = os.path.join(OUT, "baseline.log")
        open(base_log, "w").close()
        rc, dt = run("make --no-print-directory -j%s all" % JOBS, scratch, base_log)
        if rc:
            sys.exit("mutation-check: the unmutated tree does not build (see %s)" % base_log)
        suites = sorted({s for m in muts for s in m["suites"]})
        for s in suites:
            rc, dt = run(SUITES[s], scratch, base_log)
            if rc:
                sys.exit("mutation-check: suite %s fails without any mutation (see %s)" % (s, base_log))
            print("  baseline %-12s passes (%.0f s)" % (s, dt), flush=True)
        rows = []
        for m in muts:
            path = os.path.join(scratch, m["file"])
            log = os.path.join(OUT, "%s.log" % m["id"])
            open(log, "w").close()
            t0 = time.time()
            try:
                with open(path) as f:
                    orig = f.read()
            except FileNotFoundError:
                orig = None
            n = orig.count(m["find"]) if orig is not None else 0
            if n == 0:
                res = "stale"
            elif n > 1:
                res = "ambiguous"
            else:
                with open(path, "w") as f:
                    f.write(orig.replace(m["find"], m["repl"], 1))
                try:
                    rc, _ = run("make --no-print-directory -j%s all" % JOBS, scratch, log)
                    if rc:
                        res = "broken"
                    else:
                        res = "survived"
                        for s in m["suites"]:
                            rc, _ = run(SUITES[s], scratch, log)
                            if rc:
                                res = "caught (%s)" % s
                                by = caught_by(log)
                                if by:
                                    res += ": " + by
                                break
                finally:
                    with open(path, "w") as f:
                        f.write(orig)
            dt = time.time() - t0
            rows.append((m, res, dt))
            print("  %-28s %-22s %-20s %4.0f s" % (m["id"], m["file"], res, dt), flush=True)
        counts = {}
        for _, res, _ in rows:
            k = res.split()[0]
            counts[k] = counts.get(k, 0) + 1
        lines = ["| mutation | file | suites | result |", "|---|---|---|---|"]
        for m, res, dt in rows:
            lines.append("| %s: %s | %s | %s | %s |" % (m["id"], m["why"], m["file"], " ".join(m["suites"]), res))
        total = ", ".join("%d %s" % (counts[k], k) for k in ("caught", "survived", "stale", "ambiguous", "broken")
                          if k in counts)
        lines.append("")
        lines.append("mutation-check: %d mutations: %s" % (len(rows), total))
        with open(os.path.join(OUT, "result.md"), "w") as f:
            f.write("\n".join(lines) + "\n")
        print("\n" + "\n".join(lines))
        bad = counts.get("survived", 0) + counts.get("ambiguous", 0) + counts.get("broken", 0)
        if counts.get("stale"):
            print("mutation-check: %d stale mutation(s): the code they target changed; refresh "
                  "tests/mutations/mutations.txt" % counts["stale"])
            if os.environ.get("MUTATION_STRICT") == "1":
                bad += counts["stale"]
        return 1 if bad else 0
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
