"""Where the Python tests find brainsmall.den, and how they skip (the one
helper of every pytest suite; see tests/testdata.h for the C side).

Order: $SPSW_DATA_DIR/brainsmall.den, tests/data/brainsmall.den (extracted
there by scripts/setup.sh when dpkg dropped /usr/share/doc), then Debian's
doc directory.  need_skip(reason) skips, or fails under CI=true, where the
set-up must have installed everything a test needs."""
import os

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
DOC_BRAIN = "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den"
NO_BRAIN = ("brainsmall.den not found in $SPSW_DATA_DIR, tests/data or %s (run make setup)" % DOC_BRAIN)


def brain_path():
    cands = []
    if os.environ.get("SPSW_DATA_DIR"):
        cands.append(os.path.join(os.environ["SPSW_DATA_DIR"], "brainsmall.den"))
    cands += [os.path.join(ROOT, "tests", "data", "brainsmall.den"), DOC_BRAIN]
    for c in cands:
        if os.path.isfile(c) and os.access(c, os.R_OK):
            return c
    return None


def in_ci():
    return os.environ.get("CI", "") in ("true", "1")


def need_skip(reason):
    import pytest
    if in_ci():
        pytest.fail("CI=true: this test must not skip: %s" % reason)
    pytest.skip(reason)
