#!/bin/sh
# make demo: render the real MRI head brainsmall.den through a real spsw-server
# and 4 spsw-node processes (ZeroMQ over loopback) into build/demo/.
set -eu
BUILD=${BUILD:-build}
. tests/testdata.sh   # SPSW_BRAIN: $SPSW_DATA_DIR, tests/data, then Debian's doc directory
DATA=$SPSW_BRAIN
OUT=$BUILD/demo
if [ -z "$DATA" ]; then
  echo "demo: brainsmall.den not found in \$SPSW_DATA_DIR, tests/data or /usr/share/doc/libvolpack1-dev/examples: run make setup (it fetches libvolpack1-dev's .deb if needed)" >&2
  exit 1
fi
mkdir -p "$OUT"
rm -f "$OUT"/frame_*.png
VIEW="--volume $DATA --up -y --elevation 10 --azimuth 0 --zoom 1.6 --size 512x512"
if [ -x "$BUILD/bin/spsw-server" ] && [ -x "$BUILD/bin/spsw-node" ]; then
  echo "demo: spsw-server --spawn --nodes 4: 36 frames of a rotation (10 degrees apart)"
  "$BUILD/bin/spsw-server" $VIEW --bind tcp://127.0.0.1:0 --nodes 4 --spawn \
      --frames 36 --rotate 10 --out "$OUT/frame_%04d.png" --quiet
  # the same view rendered in one process, for comparison
  "$BUILD/bin/spsw-render" $VIEW --parts 4 --out "$OUT/single_process.png"
else
  echo "demo: spsw-server was not built (libzmq missing?): rendering in one process with 4 parts"
  i=0
  while [ $i -lt 36 ]; do
    f=$(printf '%s/frame_%04d.png' "$OUT" $i)
    "$BUILD/bin/spsw-render" $VIEW --parts 4 --azimuth $((i * 10)) --out "$f"
    i=$((i + 1))
  done
fi
n=$(ls "$OUT"/frame_*.png | wc -l)
echo "demo: wrote $n frames to $OUT/ (frame_0000.png .. frame_0035.png; the face is frame_0000.png)"
