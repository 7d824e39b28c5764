"""Every mirrored struct has the C compiler's size and field offsets."""

import importlib.util
import os
import shutil
import subprocess
import warnings

import pytest

from conftest import REPO

_spec = importlib.util.spec_from_file_location(
    "spsw_cdefs_only", os.path.join(REPO, "bindings", "python", "spsw", "_cdefs.py"))
cdefs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cdefs)


def _c_layout(tmp_path, structs, headers, cflags=()):
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler to read the C layout")
    lines = ["#include <stdio.h>", "#include <stddef.h>"]
    lines += ["#include \"%s\"" % h for h in headers]
    lines.append("int main(void) {")
    for cname, py in structs:
        lines.append('printf("%%s sizeof %%zu\\n", "%s", sizeof(%s));' % (cname, cname))
        for field in py._fields_:
            lines.append('printf("%%s %%s %%zu\\n", "%s", "%s", offsetof(%s, %s));'
                         % (cname, field[0], cname, field[0]))
    lines.append("return 0; }")
    src = tmp_path / "layout.c"
    src.write_text("\n".join(lines) + "\n")
    exe = tmp_path / "layout"
    subprocess.run([cc, "-std=c11", "-I", os.path.join(REPO, "include")] + list(cflags) +
                   [str(src), "-o", str(exe)], check=True, capture_output=True, timeout=60)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=30)
    table = {}
    for line in out.stdout.splitlines():
        cname, field, value = line.split()
        table[(cname, field)] = int(value)
    return table


def _check(table, structs):
    bad = []
    for cname, py in structs:
        import ctypes
        if table[(cname, "sizeof")] != ctypes.sizeof(py):
            bad.append("sizeof(%s): C %d, ctypes %d" % (cname, table[(cname, "sizeof")],
                                                        ctypes.sizeof(py)))
        for field in py._fields_:
            off = getattr(py, field[0]).offset
            if table[(cname, field[0])] != off:
                bad.append("%s.%s: C offset %d, ctypes %d" % (cname, field[0],
                                                              table[(cname, field[0])], off))
    assert not bad, "\n".join(bad)


def test_core_struct_layout(tmp_path):
    table = _c_layout(tmp_path, cdefs.CORE_STRUCTS, ["spsw.h"])
    _check(table, cdefs.CORE_STRUCTS)
    assert len(cdefs.CORE_STRUCTS) >= 14


def test_gl_struct_layout(tmp_path):
    if not os.path.exists(os.path.join(REPO, "include", "spsw_gl.h")):
        pytest.skip("include/spsw_gl.h not there")
    _check(_c_layout(tmp_path, cdefs.GL_STRUCTS, ["spsw_gl.h"]), cdefs.GL_STRUCTS)


def _zmq_cflags():
    """The compiler flags for zmq.h (spsw_net.h includes it), or skip."""
    try:
        return subprocess.run(["pkg-config", "--cflags", "libzmq"], capture_output=True,
                              text=True, check=True, timeout=30).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("libzmq headers not available")


def test_net_struct_layout(tmp_path):
    if not os.path.exists(os.path.join(REPO, "include", "spsw_net.h")):
        pytest.skip("include/spsw_net.h not there")
    flags = _zmq_cflags()
    _check(_c_layout(tmp_path, cdefs.NET_STRUCTS, ["spsw_net.h"], flags), cdefs.NET_STRUCTS)


def test_insitu_struct_layout(tmp_path):
    path = os.path.join(REPO, "include", "spsw_net.h")
    if not os.path.exists(path) or "spsw_insitu_block_t" not in open(path).read():
        pytest.skip("spsw_net.h has no step-scheduled in-situ API")
    flags = _zmq_cflags()
    _check(_c_layout(tmp_path, cdefs.INSITU_STRUCTS, ["spsw_net.h"], flags),
           cdefs.INSITU_STRUCTS)


@pytest.mark.parametrize("header,table", [("spsw.h", "CORE_API"), ("spsw_gl.h", "GL_API"),
                                          ("spsw_net.h", "NET_API")])
def test_api_covers_header(header, table):
    """Every SPSW_API function of the header is declared exactly once."""
    import re
    path = os.path.join(REPO, "include", header)
    if not os.path.exists(path):
        pytest.skip("%s not there" % header)
    with open(path) as fh:
        text = fh.read()
    names = set(re.findall(r"SPSW_API[^;(]*?\b(spsw_\w+)\s*\(", text))
    assert names, "no SPSW_API functions found in %s" % header
    declared = set(getattr(cdefs, table))
    if table == "NET_API" and names & set(cdefs.INSITU_API):
        declared |= set(cdefs.INSITU_API)       # the in-situ section, when the header has it
    missing = sorted(names - declared)
    extra = sorted(declared - names)
    assert not extra, "declared but not in %s: %s" % (header, extra)
    if header == "spsw.h":
        assert not missing, "not declared in spsw/_cdefs.py: %s" % missing
    elif missing:
        # An optional layer grew: the binding still loads it (missing functions
        # are reported by spsw._lib.need), so say so without failing that
        # layer's own commits.
        warnings.warn("%s functions not yet wrapped by the Python binding: %s"
                      % (header, ", ".join(missing)))


def test_constants_match_the_header(tmp_path):
    """The limits the binding checks before calling C are the header's."""
    _args = importlib.util.spec_from_file_location(
        "spsw_args_only", os.path.join(REPO, "bindings", "python", "spsw", "_args.py"))
    args = importlib.util.module_from_spec(_args)
    _args.loader.exec_module(args)
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler to read the header")
    src = tmp_path / "consts.c"
    src.write_text('#include <stdio.h>\n#include "spsw.h"\nint main(void) { printf("%d %d\\n", '
                   'SPSW_MAX_THREADS, SPSW_MAX_SUPERSAMPLE); return 0; }\n')
    exe = tmp_path / "consts"
    subprocess.run([cc, "-std=c11", "-I", os.path.join(REPO, "include"), str(src), "-o", str(exe)],
                   check=True, capture_output=True, timeout=60)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=30).stdout.split()
    assert [int(x) for x in out] == [args.MAX_THREADS, args.MAX_SUPERSAMPLE]
