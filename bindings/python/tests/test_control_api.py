"""The ctypes side of the control channel (include/spsw_control.h): every
SPSW_API function of the header is declared in _cdefs.CONTROL_API exactly
as the header names them, and the struct mirrors have the C layout."""

import os
import re

import pytest

from conftest import REPO
from test_structs import _c_layout, _check, _zmq_cflags, cdefs

HEADER = os.path.join(REPO, "include", "spsw_control.h")


def test_control_api_covers_header():
    text = open(HEADER).read()
    names = set(re.findall(r"SPSW_API[^;(]*?\b(spsw_\w+)\s*\(", text))
    assert len(names) >= 10, names
    assert names == set(cdefs.CONTROL_API), (sorted(names - set(cdefs.CONTROL_API)),
                                             sorted(set(cdefs.CONTROL_API) - names))


def test_control_struct_layout(tmp_path):
    flags = _zmq_cflags()
    _check(_c_layout(tmp_path, cdefs.CONTROL_STRUCTS, ["spsw_control.h"], flags),
           cdefs.CONTROL_STRUCTS)


def test_control_flags_match_the_header():
    text = open(HEADER).read()
    for name in ("SPSW_CONTROL_CAMERA", "SPSW_CONTROL_TF", "SPSW_CONTROL_MODE", "SPSW_CONTROL_STOP",
                 "SPSW_CONTROL_TF_PROGRAM_RANGE"):
        m = re.search(r"\b%s = (\d+)u" % name, text)
        assert m and int(m.group(1)) == getattr(cdefs, name), name
