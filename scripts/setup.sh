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
exit 0
