#!/bin/sh
# Install what spsw needs on Debian (when root), or say exactly what is missing.
# Idempotent and quiet when everything is present.
set -u
DEBS="build-essential pkg-config zlib1g-dev libcmocka-dev libzmq3-dev libosmesa6-dev libvolpack1-dev libopenmpi-dev openmpi-bin python3 python3-numpy python3-pytest"
missing=""
for p in $DEBS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing Debian packages:$missing"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null 2>&1 || echo "setup: apt-get update failed (continuing)"
    apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1 || {
      echo "setup: apt-get install failed for:$missing"; echo "setup: run: sudo apt-get install$missing"; exit 1; }
  elif command -v dpkg-query >/dev/null 2>&1; then
    echo "setup: missing Debian packages:$missing"
    echo "setup: run: sudo apt-get install$missing"
    exit 1
  else
    echo "setup: not a Debian system; install the equivalents of:$missing"
  fi
fi
# The python3 on PATH may not be Debian's (pyenv, venv): make sure it has numpy and pytest.
PY=${PYTHON:-python3}
if ! "$PY" -c "import numpy, pytest" >/dev/null 2>&1; then
  echo "setup: installing numpy and pytest for $("$PY" -c 'import sys; print(sys.executable)') from PyPI"
  "$PY" -m pip install -q numpy pytest >/dev/null 2>&1 || "$PY" -m pip install -q --break-system-packages numpy pytest >/dev/null 2>&1 || {
    echo "setup: could not install numpy/pytest; run: $PY -m pip install numpy pytest"; exit 1; }
fi
# brainsmall.den, the real data set of the tests and the demo (DESIGN.md 5):
# the package being installed is not enough, since minimal images exclude
# /usr/share/doc/* from dpkg (path-exclude); then fetch the package's .deb and
# extract the one file into tests/data/ (gitignored).  The tests and the demo
# look for it in $SPSW_DATA_DIR, then tests/data/, then the doc directory.
DOC_DEN=/usr/share/doc/libvolpack1-dev/examples/brainsmall.den
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DATA_DIR=${SPSW_DATA_DIR:-$ROOT/tests/data}
if [ ! -s "$DATA_DIR/brainsmall.den" ] && [ ! -s "$ROOT/tests/data/brainsmall.den" ] && [ ! -s "$DOC_DEN" ]; then
  echo "setup: $DOC_DEN is missing (dpkg path exclusions?): fetching it from libvolpack1-dev's .deb"
  tmp=$(mktemp -d /tmp/spsw-setup.XXXXXX)
  if (cd "$tmp" && apt-get download libvolpack1-dev >/dev/null 2>&1) && deb=$(ls "$tmp"/libvolpack1-dev_*.deb 2>/dev/null | head -n 1) &&
     [ -n "$deb" ] && dpkg-deb -x "$deb" "$tmp/x" && [ -s "$tmp/x$DOC_DEN" ]; then
    mkdir -p "$DATA_DIR" && cp "$tmp/x$DOC_DEN" "$DATA_DIR/brainsmall.den"
    echo "setup: brainsmall.den extracted into $DATA_DIR/"
  else
    echo "setup: ERROR: cannot obtain brainsmall.den (neither $DOC_DEN nor apt-get download libvolpack1-dev worked)"
    echo "setup: copy it by hand into $DATA_DIR/brainsmall.den (128x128x84 u8 + 62-byte header, 1376318 bytes)"
    rm -rf "$tmp"; exit 1
  fi
  rm -rf "$tmp"
fi
exit 0
