#!/bin/sh
# What the spsw-view tests need beyond scripts/setup.sh (docs/VIEW.md):
# aiohttp and Pillow (the viewer), selenium (the browser test) from PyPI for
# the python3 on PATH, and Debian's chromium + chromium-driver (when root).
# .ci/run calls it before `make test`, so that CI runs the browser test; on
# a developer's machine the tests skip, with the reason, without them.
# Idempotent and quiet when everything is present.
set -u
PY=${PYTHON:-python3}
if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup-view: installing Debian packages: chromium chromium-driver"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null 2>&1 || echo "setup-view: apt-get update failed (continuing)"
    apt-get install -y -qq --no-install-recommends chromium chromium-driver >/dev/null 2>&1 || {
      echo "setup-view: apt-get install chromium chromium-driver failed"; exit 1; }
  else
    echo "setup-view: missing chromium/chromedriver; run: sudo apt-get install chromium chromium-driver"
    exit 1
  fi
fi
if ! "$PY" -c "import aiohttp, PIL, selenium" >/dev/null 2>&1; then
  echo "setup-view: installing aiohttp pillow selenium for $("$PY" -c 'import sys; print(sys.executable)') from PyPI"
  "$PY" -m pip install -q aiohttp pillow selenium >/dev/null 2>&1 ||
    "$PY" -m pip install -q --break-system-packages aiohttp pillow selenium >/dev/null 2>&1 || {
      echo "setup-view: could not install them; run: $PY -m pip install aiohttp pillow selenium"; exit 1; }
fi
exit 0
