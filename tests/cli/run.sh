#!/bin/sh
# Command-line, install and ABI checks: bad input gives a clear message and
# exit status 2 (never a crash); every program parses the same way (--help,
# --version, --opt=value, "did you mean"); dtype spellings, the raw size
# check, output by extension, frame patterns; the README's C example is
# examples/minimal.c; the shared libraries export only spsw_ symbols and
# carry their SONAME; then tests/cli/install.sh (make install, pkg-config).
set -u
BUILD=${BUILD:-build}
R=$BUILD/bin/spsw-render
. tests/testdata.sh
B=$SPSW_BRAIN
T=$(mktemp -d /tmp/spsw-cli.XXXXXX)
trap 'rm -rf "$T"' EXIT
pass=0 fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }

# expect STATUS PATTERN -- command...: exit status and a message on stderr
expect() {
  want=$1; pat=$2; shift 3
  "$@" >"$T/out" 2>"$T/err"; got=$?
  if [ "$got" -ne "$want" ]; then bad "exit $got (want $want): $*"; sed 's/^/    /' "$T/err"; return; fi
  if [ -n "$pat" ] && ! grep -q -- "$pat" "$T/err"; then bad "no '$pat' in stderr of: $*"; sed 's/^/    /' "$T/err"; return; fi
  ok
}

expect 0 "" -- $R --help
expect 2 "unknown option" -- $R --synthetic sphere --frobnicate --out "$T/x.png"
expect 2 "exactly one of" -- $R --out "$T/x.png"
expect 2 "out FILE is required" -- $R --synthetic sphere
expect 2 "bad value" -- $R --synthetic sphere --size 0x10 --out "$T/x.png"
expect 2 "bad value" -- $R --synthetic sphere --size 10 --out "$T/x.png"
expect 2 "bad value" -- $R --synthetic sphere --parts -3 --out "$T/x.png"
expect 2 "bad value" -- $R --synthetic sphere --perspective 180 --out "$T/x.png"
expect 2 "bad value" -- $R --synthetic sphere --ert 0 --out "$T/x.png"
expect 2 "bad value" -- $R --synthetic sphere --method splat --out "$T/x.png"
expect 2 "needs a value" -- $R --synthetic
expect 2 "synthetic" -- $R --synthetic nothing:10 --out "$T/x.png"
expect 2 "cannot partition" -- $R --synthetic sphere:4 --parts 100 --out "$T/x.png"
expect 2 "cannot open" -- $R --volume /nonexistent.den --out "$T/x.png"
expect 2 "needs dims and a dtype" -- $R --volume /etc/hostname --out "$T/x.png"
printf 'garbage' > "$T/g.den"
expect 2 "truncated" -- $R --volume "$T/g.den" --out "$T/x.png"
if [ -z "$B" ]; then
  echo "SPSW-SKIPPED-RUNNER: cli-check real-data checks: brainsmall.den not found in \$SPSW_DATA_DIR, tests/data or /usr/share/doc/libvolpack1-dev/examples (run make setup)"
  case ${CI:-} in true|1) bad "CI=true: brainsmall.den is missing";; esac
fi
if [ -n "$B" ]; then
  head -c 100000 "$B" > "$T/t.den"
  expect 2 "truncated" -- $R --volume "$T/t.den" --out "$T/x.png"
  head -c 1000 "$B" | tail -c 938 > "$T/t.raw"
  expect 2 "truncated" -- $R --volume "$T/t.raw" --dims 128,128,84 --dtype u8 --out "$T/x.png"
  printf 'point 0 0 0\n' > "$T/bad.tf"
  expect 2 "bad.tf:1" -- $R --volume "$B" --tf "$T/bad.tf" --out "$T/x.png"
  expect 0 "stats:" -- $R --volume "$B" --size 64x64 --stats --warp cpu --out "$T/ok.png"
  expect 0 "render_ms" -- $R --volume "$B" --size 64x64 --stats-json --method raycast --out "$T/ok.png"
  expect 1 "cannot write" -- $R --volume "$B" --size 64x64 --warp cpu --out /nonexistent/dir/x.png
  printf 'NRRD0004\ntype: uint8\ndimension: 3\nsizes: 128 128 84\nencoding: raw\n\n' > "$T/h.nrrd"
  tail -c +63 "$B" >> "$T/h.nrrd"
  # the same voxels through the NRRD reader give the same image, byte for byte
  expect 0 "" -- $R --volume "$B" --size 64x64 --warp cpu --out "$T/den.png"
  expect 0 "" -- $R --volume "$T/h.nrrd" --size 64x64 --warp cpu --out "$T/n.png"
  if cmp -s "$T/n.png" "$T/den.png"; then ok; else bad "NRRD copy of brainsmall.den renders differently from the .den"; fi
  # and a different view really is a different image (the comparison can fail)
  expect 0 "" -- $R --volume "$T/h.nrrd" --size 64x64 --warp cpu --azimuth 40 --out "$T/n40.png"
  if cmp -s "$T/n40.png" "$T/den.png"; then bad "azimuth 40 renders the same bytes as azimuth 0"; else ok; fi
fi
expect 2 "eye inside" -- $R --synthetic sphere:32 --perspective 60 --distance 5 --out "$T/x.png"

# ABI: every shared library exports only spsw_ symbols and carries its SONAME
for lib in libspsw libspsw-gl libspsw-net; do
  so=$BUILD/lib/$lib.so
  [ -e "$so" ] || continue   # the optional layers need OSMesa / libzmq
  extra=$(nm -D --defined-only "$so" | awk '{print $3}' | grep -v '^spsw_' | grep -v '^_' || true)
  if [ -n "$extra" ]; then bad "$lib.so exports non-spsw symbols: $extra"; else ok; fi
  if readelf -d "$so" | grep -q "SONAME.*$lib.so.0"; then ok; else bad "no SONAME $lib.so.0"; fi
done

# ---- the option parser, the same for every program (issue 13 / 17)
VERSION=$(sed -n 's/^#define SPSW_VERSION_\(MAJOR\|MINOR\|PATCH\) \([0-9]*\).*/\2/p' include/spsw.h | paste -sd.)
for b in spsw-render spsw-server spsw-node spsw-insitu-server spsw-grayscott; do
  X=$BUILD/bin/$b
  [ -x "$X" ] || continue
  expect 0 "" -- $X --help
  grep -q "^usage: $b " "$T/out" && grep -q -- "--version" "$T/out" && ok || bad "$b --help: no usage line or no --version"
  dups=$(sed -n 's/^  \(--[a-zA-Z0-9-]*\).*/\1/p' "$T/out" | sort | uniq -d)
  [ -z "$dups" ] && ok || bad "$b --help lists more than once: $dups"
  expect 0 "" -- $X --version
  grep -qx "$b $VERSION (libspsw $VERSION)" "$T/out" && ok || bad "$b --version says '$(cat "$T/out")', want '$b $VERSION (libspsw $VERSION)'"
  expect 2 "^$b: error: unknown option '--frobnicate' (see --help)" -- $X --frobnicate
  expect 2 "^$b: error: unexpected argument 'stray'" -- $X stray
  expect 2 "^$b: error: option '--version=1' takes no value" -- $X --version=1
done
expect 2 "did you mean --volume?" -- $R --volme x --out "$T/x.png"
expect 2 "did you mean --elevation?" -- $R --synthetic sphere --elevatoin 3 --out "$T/x.png"
expect 2 "ambiguous option '--st'" -- $R --st
expect 2 "option --size needs a value" -- $R --synthetic sphere --out "$T/x.png" --size
[ -x "$BUILD/bin/spsw-node" ] && expect 2 "did you mean --connect?" -- $BUILD/bin/spsw-node --conect tcp://127.0.0.1:1
[ -x "$BUILD/bin/spsw-node" ] && expect 2 "bad value '300' for --threads" -- $BUILD/bin/spsw-node --threads=300 --connect tcp://x:1
[ -x "$BUILD/bin/spsw-server" ] && expect 2 "did you mean --frames?" -- $BUILD/bin/spsw-server --synthetic sphere --farmes 2 --out "$T/x.png"
# --opt=value and --opt value give the same image
expect 0 "" -- $R --synthetic=sphere:24 --size=40x32 --azimuth=50 --warp=cpu --out="$T/eq1.png"
expect 0 "" -- $R --synthetic sphere:24 --size 40x32 --azimuth 50 --warp cpu --out "$T/eq2.png"
cmp -s "$T/eq1.png" "$T/eq2.png" && ok || bad "--opt=value renders differently from --opt value"
# one GL fallback policy, written in --help of the programs that warp
for b in spsw-render spsw-server; do
  [ -x "$BUILD/bin/$b" ] || continue
  "$BUILD/bin/$b" --help | grep -q "that frame is warped on the CPU" && ok || bad "$b --help does not state the GL fallback"
done

# ---- dtype spellings, case-insensitive; a bad one lists the accepted names
head -c 4096 /dev/zero > "$T/u8.raw"; head -c 8192 /dev/zero > "$T/u16.raw"; head -c 16384 /dev/zero > "$T/f32.raw"
for t in u8:u8 uint8:u8 UINT8:u8 uchar:u8 byte:u8 u16:u16 uint16:u16 UInt16:u16 ushort:u16 \
         f32:f32 float32:f32 float:f32 FLOAT:f32 single:f32; do
  expect 0 "" -- $R --volume "$T/${t#*:}.raw" --dims 16,16,16 --dtype "${t%:*}" --size 16x16 --warp cpu --out "$T/d.png"
done
expect 2 "the types are u8|uint8" -- $R --volume "$T/u8.raw" --dims 16,16,16 --dtype int7 --out "$T/d.png"
$R --help | grep -q "f32|float32|float|single" && ok || bad "--help does not list the dtype spellings"

# ---- an all-NaN float volume: the cause named, not "invalid argument"
python3 -c "import struct,sys; sys.stdout.buffer.write(struct.pack('<f', float('nan')) * 512)" > "$T/nan.raw"
expect 2 "no finite value" -- $R --volume "$T/nan.raw" --dims 8,8,8 --dtype f32 --out "$T/nan.png"

# ---- raw size check: both sizes named; --allow-trailing accepts a longer file
head -c 4100 /dev/zero > "$T/long.raw"
expect 2 "is 4100 bytes, but --header-bytes 0 + 16x16x16 voxels x 1 bytes = 4096 bytes: extra bytes" -- \
  $R --volume "$T/long.raw" --dims 16,16,16 --dtype u8 --size 16x16 --out "$T/d.png"
expect 2 "allow-trailing" -- $R --volume "$T/long.raw" --dims 16,16,16 --dtype u8 --out "$T/d.png"
expect 0 "" -- $R --volume "$T/long.raw" --dims 16,16,16 --dtype u8 --allow-trailing --size 16x16 --warp cpu --out "$T/d.png"
expect 0 "" -- $R --volume "$T/long.raw" --dims 16,16,16 --dtype u8 --header-bytes 4 --size 16x16 --warp cpu --out "$T/d.png"
expect 2 "is 4096 bytes, but --header-bytes 0 + 16x16x16 voxels x 2 bytes = 8192 bytes: truncated" -- \
  $R --volume "$T/u8.raw" --dims 16,16,16 --dtype u16 --out "$T/d.png"

# ---- output by extension
for e in png PNG ppm pam raw; do
  expect 0 "" -- $R --synthetic sphere:24 --size 40x30 --warp cpu --out "$T/o.$e"
done
[ "$(head -c 8 "$T/o.png" | od -An -c | tr -d ' ')" = "211PNG\r\n032\n" ] && ok || bad ".png is not a PNG"
[ "$(head -n 3 "$T/o.ppm" | tr '\n' ' ')" = "P6 40 30 255 " ] && ok || bad ".ppm header: $(head -n 3 "$T/o.ppm")"
[ "$(wc -c < "$T/o.ppm")" -eq $((13 + 40 * 30 * 3)) ] && ok || bad ".ppm size $(wc -c < "$T/o.ppm")"
head -n 7 "$T/o.pam" | tr '\n' ' ' | grep -qx "P7 WIDTH 40 HEIGHT 30 DEPTH 4 MAXVAL 255 TUPLTYPE RGB_ALPHA ENDHDR " && ok || bad ".pam header"
[ "$(wc -c < "$T/o.raw")" -eq $((40 * 30 * 4)) ] && ok || bad ".raw is $(wc -c < "$T/o.raw") bytes, want 40*30*4"
# the .pam's pixels are the .raw's bytes (RGBA, top row first) and the .ppm's without alpha
tail -c $((40 * 30 * 4)) "$T/o.pam" | cmp -s - "$T/o.raw" && ok || bad ".pam pixels differ from .raw"
if command -v python3 >/dev/null 2>&1; then
  python3 -c 'import sys; r=open(sys.argv[1],"rb").read(); p=open(sys.argv[2],"rb").read()[13:]; sys.exit(0 if bytes(b for i,b in enumerate(r) if i%4!=3)==p else 1)' \
    "$T/o.raw" "$T/o.ppm" && ok || bad ".ppm pixels are not the .raw's RGB"
fi
rm -f "$T/x.jpg"
expect 2 "cannot write '.jpg' images; the file name must end in .png, .ppm, .pam or .raw" -- \
  $R --synthetic sphere --out "$T/x.jpg" --stats
[ ! -e "$T/x.jpg" ] && [ ! -s "$T/err" -o -z "$(grep stats: "$T/err")" ] && ok || bad "--out x.jpg rendered or wrote something"
expect 2 "no extension" -- $R --synthetic sphere --out "$T/noext"
expect 1 "cannot write /nonexistent/dir/x.png: No such file or directory" -- $R --synthetic sphere:16 --size 16x16 --warp cpu --out /nonexistent/dir/x.png
mkdir -p "$T/ro" && chmod 555 "$T/ro"
if [ "$(id -u)" -ne 0 ]; then
  expect 1 "cannot write $T/ro/x.png: Permission denied" -- $R --synthetic sphere:16 --size 16x16 --warp cpu --out "$T/ro/x.png"
fi
mkdir -p "$T/dir.png"
expect 1 "cannot write $T/dir.png: Is a directory" -- $R --synthetic sphere:16 --size 16x16 --warp cpu --out "$T/dir.png"
chmod 755 "$T/ro"

# ---- frame patterns and image types of the servers
S=$BUILD/bin/spsw-server
if [ -x "$S" ]; then
  expect 2 "cannot write '.jpg' images" -- $S --synthetic sphere:16 --out "$T/f%d.jpg"
  expect 2 "one %d conversion" -- $S --synthetic sphere:16 --out "$T/f%d%d.png"
  expect 0 "" -- timeout 120 $S --synthetic sphere:24 --size 32x32 --warp cpu --nodes 2 --spawn --quiet \
    --frames 3 --out "$T/fr/f%03d.ppm" --raw "$T/fr/r%d.rgba"
  [ -s "$T/fr/f000.ppm" ] && [ -s "$T/fr/f002.ppm" ] && [ ! -e "$T/fr/f003.ppm" ] && ok || bad "server frames: $(ls "$T/fr" 2>&1)"
  [ "$(wc -c < "$T/fr/r1.rgba")" -eq $((32 * 32 * 4)) ] && ok || bad "--raw frame size"
  tail -c $((32 * 32 * 3)) "$T/fr/f001.ppm" > "$T/rgb1"
  python3 -c 'import sys; r=open(sys.argv[1],"rb").read(); p=open(sys.argv[2],"rb").read(); sys.exit(0 if bytes(b for i,b in enumerate(r) if i%4!=3)==p else 1)' \
    "$T/fr/r1.rgba" "$T/rgb1" && ok || bad "--raw frame 1 is not --out frame 1"
fi
# spsw-server --method raycast: the nodes ray-cast, the image is spsw-render's
if [ -x "$S" ]; then
  expect 0 "" -- timeout 120 $S --synthetic blobs:32 --size 32x32 --nodes 3 --spawn --quiet --method raycast \
    --mode mip --out "$T/srv-rc.raw"
  expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --parts 3 --method raycast --mode mip --out "$T/one-rc.raw"
  python3 - "$T/srv-rc.raw" "$T/one-rc.raw" <<'PY' && ok || bad "spsw-server --method raycast differs from spsw-render"
import sys
a, b = (open(p, "rb").read() for p in sys.argv[1:3])
sys.exit(0 if len(a) == len(b) and max(abs(x - y) for x, y in zip(a, b)) <= 1 else 1)
PY
fi
# the one GL fallback policy, in spsw-server too: a GL without shaders gives
# a warning and the CPU warp's image, not a failed frame
if [ -x "$S" ] && grep -q libOSMesa "$S"; then   # built with the GL warp (it loads OSMesa itself)
  expect 0 "OpenGL warp unavailable (.*); using the CPU warp" -- env MESA_GL_VERSION_OVERRIDE=1.4 timeout 120 \
    $S --synthetic sphere:24 --size 32x32 --nodes 1 --spawn --quiet --out "$T/gl14.png"
  expect 0 "" -- timeout 120 $S --synthetic sphere:24 --size 32x32 --nodes 1 --spawn --quiet --warp cpu --out "$T/cpu.png"
  cmp -s "$T/gl14.png" "$T/cpu.png" && ok || bad "spsw-server's GL fallback image is not the CPU warp's"
fi
I=$BUILD/bin/spsw-insitu-server
if [ -x "$I" ]; then
  expect 2 "cannot write '.gif' images" -- $I --nodes 2 --out "$T/f%d.gif"
  expect 2 "needs a frame number" -- $I --nodes 2 --frames 3 --out "$T/f.png"
  expect 2 "did you mean --nodes?" -- $I --ndoes 2 --out "$T/f%d.png"
fi

# ---- render modes (issue 17): every mode renders and differs from the
# others; a projection without a look is --colormap gray --opacity linear
for m in composite mip minip average; do
  $R --help | grep -q -- "$m" && ok || bad "--help does not name the mode $m"
  expect 0 "" -- $R --synthetic marschner-lobb:24 --size 32x32 --warp cpu --mode "$m" --parts 3 --out "$T/mode-$m.png"
done
cmp -s "$T/mode-mip.png" "$T/mode-average.png" && bad "mip and average render the same bytes" || ok
cmp -s "$T/mode-mip.png" "$T/mode-composite.png" && bad "mip and composite render the same bytes" || ok
expect 0 "" -- $R --synthetic marschner-lobb:24 --size 32x32 --warp cpu --mode=MAX --colormap gray --opacity linear --parts 3 --out "$T/mode-max.png"
cmp -s "$T/mode-mip.png" "$T/mode-max.png" && ok || bad "--mode mip is not --mode max with --colormap gray --opacity linear"
expect 0 "" -- $R --synthetic marschner-lobb:24 --size 32x32 --warp cpu --mode mip --method raycast --out "$T/mode-rc.png"
expect 2 "bad value 'xray' for --mode: the modes are composite, mip" -- $R --synthetic blobs:32 --mode xray --out "$T/x.png"

# ---- crop and clip planes (issue 17): N boxes == 1 box through the CLI,
# a crop changes the image, bad values are named
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --crop 4:30,0:16,2:32 --clip 0.5,0.2,-1,3 --parts 1 --out "$T/crop1.png"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --crop=4:30,0:16,2:32 --clip=0.5,0.2,-1,3 --parts 5 --out "$T/crop5.raw"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --crop 4:30,0:16,2:32 --clip 0.5,0.2,-1,3 --parts 1 --out "$T/crop1.raw"
python3 - "$T/crop1.raw" "$T/crop5.raw" <<'PY' && ok || bad "--crop/--clip: 5 boxes differ from 1 by more than a level"
import sys
a, b = (open(p, "rb").read() for p in sys.argv[1:3])
sys.exit(0 if len(a) == len(b) and max(abs(x - y) for x, y in zip(a, b)) <= 1 else 1)
PY
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --out "$T/nocrop.png"
cmp -s "$T/crop1.png" "$T/nocrop.png" && bad "--crop does not change the image" || ok
expect 2 "bad value '4:3,0:16,2:32' for --crop: give X0:X1,Y0:Y1,Z0:Z1" -- $R --synthetic blobs:32 --crop 4:3,0:16,2:32 --out "$T/x.png"
expect 2 "bad value '0:8,0:8' for --crop" -- $R --synthetic blobs:32 --crop 0:8,0:8 --out "$T/x.png"
expect 2 "the normal (A, B, C) is zero" -- $R --synthetic blobs:32 --clip 0,0,0,2 --out "$T/x.png"
expect 2 "bad value '1,2,3' for --clip: give A,B,C,D" -- $R --synthetic blobs:32 --clip 1,2,3 --out "$T/x.png"
expect 2 "more than 6 --clip planes" -- $R --synthetic blobs:32 --clip 1,0,0,0 --clip 1,0,0,0 --clip 1,0,0,0 --clip 1,0,0,0 --clip 1,0,0,0 --clip 1,0,0,0 --clip 1,0,0,0 --out "$T/x.png"
expect 2 "is outside the 32x32x32 domain" -- $R --synthetic blobs:32 --crop 40:50,0:8,0:8 --out "$T/x.png"

# ---- colormaps and opacity presets (issue 17): every name renders, names
# and specs are checked when parsed, --tf FILE excludes them
CMAPS="viridis magma inferno plasma gray bone cool-warm"
for m in $CMAPS; do
  $R --help | grep -q -- "$m" && ok || bad "--help does not name the colormap $m"
  expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --colormap "$m" --opacity ramp:0.2,0.8 --out "$T/cm-$m.png"
done
cmp -s "$T/cm-viridis.png" "$T/cm-magma.png" && bad "viridis and magma render the same bytes" || ok
for p in ct-bone ct-soft-tissue mri; do
  expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --tf "preset:$p" --out "$T/pr-$p.png"
done
for o in linear sigmoid:0.5,0.1 ramp:0.1,0.4 step:0.3 'sigmoid:0.5,0.05*0.25'; do
  expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --colormap plasma --opacity "$o" --out "$T/op.png"
done
# --opacity alone colours gray; --tf preset:COLORMAP is --colormap COLORMAP
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --opacity step:0.3 --out "$T/g1.png"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --colormap=gray --opacity=step:0.3 --out "$T/g2.png"
cmp -s "$T/g1.png" "$T/g2.png" && ok || bad "--opacity alone is not --colormap gray"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --tf preset:viridis --opacity ramp:0.2,0.8 --out "$T/v2.png"
cmp -s "$T/v2.png" "$T/cm-viridis.png" && ok || bad "--tf preset:viridis differs from --colormap viridis"
# a preset's opacity is replaced by --opacity
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --tf preset:mri --opacity step:0.9 --out "$T/m2.png"
cmp -s "$T/m2.png" "$T/pr-mri.png" && bad "--opacity does not change --tf preset:mri" || ok
expect 2 "bad value 'jet' for --colormap: unknown colormap or preset 'jet': the colormaps are viridis, magma, inferno, plasma, gray, bone, cool-warm; the presets are ct-bone, ct-soft-tissue, mri" -- \
  $R --synthetic blobs:32 --colormap jet --out "$T/x.png"
expect 2 "bad value 'ct-lung' for --tf: unknown colormap or preset" -- $R --synthetic blobs:32 --tf preset:ct-lung --out "$T/x.png"
expect 2 "(the ramp needs LO < HI): the opacity specs are linear, sigmoid:CENTER,WIDTH, ramp:LO,HI, step:V" -- \
  $R --synthetic blobs:32 --opacity ramp:0.6,0.2 --out "$T/x.png"
expect 2 "bad value 'sigmoid:50,10' for --opacity: .*fractions of the range in \[0, 1\]" -- $R --synthetic blobs:32 --opacity sigmoid:50,10 --out "$T/x.png"
expect 2 "bad value 'step:0.5\*2' for --opacity" -- $R --synthetic blobs:32 --opacity 'step:0.5*2' --out "$T/x.png"
expect 2 "--tf FILE gives colours and opacity itself: drop --colormap" -- $R --synthetic blobs:32 --colormap magma --tf /etc/hostname --out "$T/x.png"
expect 2 "--tf FILE gives colours and opacity itself: drop --opacity" -- $R --synthetic blobs:32 --tf /etc/hostname --opacity linear --out "$T/x.png"
expect 2 "give --tf preset:NAME or --colormap, not both" -- $R --synthetic blobs:32 --tf preset:mri --colormap bone --out "$T/x.png"
# the committed strips of docs/TF.md are what `make tf-strips` draws now
if [ -x "$BUILD/bin/spsw-tf-strips" ]; then
  mkdir -p "$T/strips"
  "$BUILD/bin/spsw-tf-strips" "$T/strips" > "$T/strips.list" && ok || bad "spsw-tf-strips failed"
  for f in "$T"/strips/*.png; do
    cmp -s "$f" "docs/img/${f##*/}" && ok || bad "docs/img/${f##*/} is not what make tf-strips draws (run make tf-strips)"
  done
  [ "$(ls "$T"/strips | wc -l)" -eq 15 ] && ok || bad "spsw-tf-strips wrote $(ls "$T"/strips | wc -l) strips, want 15"
fi
# the servers share the options: 2 nodes give spsw-render --parts 2's image
if [ -x "$S" ]; then
  expect 0 "" -- timeout 120 $S --synthetic blobs:32 --size 48x48 --warp cpu --nodes 2 --spawn --quiet \
    --colormap magma --opacity sigmoid:0.4,0.1 --out "$T/srv-cm.png"
  expect 0 "" -- $R --synthetic blobs:32 --size 48x48 --warp cpu --parts 2 --colormap magma --opacity sigmoid:0.4,0.1 --out "$T/ren-cm.png"
  cmp -s "$T/srv-cm.png" "$T/ren-cm.png" && ok || bad "spsw-server --colormap renders differently from spsw-render --parts 2"
  expect 2 "bad value 'nope' for --tf" -- $S --synthetic blobs:32 --tf preset:nope --out "$T/x.png"
fi
[ -x "$I" ] && expect 2 "bad value 'jet' for --colormap" -- $I --nodes 2 --colormap jet --out "$T/f%d.png"

# ---- named views and --fit (issue 16): names checked when parsed, --view
# excludes the orbit options, anatomical names need a NIfTI orientation
expect 2 "bad value 'front' for --view: the views are anterior, posterior, left, right, superior, inferior, +x, -x, +y, -y, +z, -z" -- \
  $R --synthetic sphere:16 --view front --out "$T/x.png"
expect 2 "--view +x sets the direction and the up axis itself: drop --azimuth (or --view)" -- \
  $R --synthetic sphere:16 --azimuth 10 --view +x --out "$T/x.png"
expect 2 "--view -z sets the direction and the up axis itself: drop --up (or --view)" -- \
  $R --synthetic sphere:16 --view -z --up y --out "$T/x.png"
expect 2 "--view anterior needs the volume's anatomical orientation" -- $R --synthetic sphere:16 --view anterior --out "$T/x.png"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --view -y --out "$T/vy.png"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --azimuth 0 --elevation 0 --out "$T/az0.png"
cmp -s "$T/vy.png" "$T/az0.png" && ok || bad "--view -y is not --azimuth 0 --elevation 0"
expect 0 "" -- $R --synthetic blobs:32 --size 32x32 --warp cpu --view +z --fit --zoom 1.2 --out "$T/fit.png"
# the server shares them: 2 nodes from a named view, fitted, give spsw-render --parts 2's image
if [ -x "$S" ]; then
  expect 0 "" -- timeout 120 $S --synthetic blobs:32 --size 48x48 --warp cpu --nodes 2 --spawn --quiet \
    --view -x --fit --range minmax --out "$T/srv-view.png"
  expect 0 "" -- $R --synthetic blobs:32 --size 48x48 --warp cpu --parts 2 --view -x --fit --range minmax --out "$T/ren-view.png"
  cmp -s "$T/srv-view.png" "$T/ren-view.png" && ok || bad "spsw-server --view -x --fit renders differently from spsw-render --parts 2"
fi
expect 2 "--up superior needs the volume's anatomical orientation" -- $R --synthetic sphere:16 --up superior --out "$T/x.png"
[ -x "$I" ] && expect 2 "--up superior needs a volume file's orientation" -- $I --nodes 2 --up superior --out "$T/f%d.png"
printf 'point 0 1 1 1 0\n' > "$T/clear.tf"
expect 0 "no voxel visible" -- $R --synthetic sphere:16 --size 32x32 --warp cpu --fit --tf "$T/clear.tf" --out "$T/x.png"

# ---- the README's C example is examples/minimal.c, byte for byte
awk '/^## The C API/ { s = 1 } s && /^```c$/ { c = 1; next } c && /^```$/ { exit } c' README.md > "$T/readme.c"
if [ -s "$T/readme.c" ] && cmp -s "$T/readme.c" examples/minimal.c; then ok
else bad "README's C example differs from examples/minimal.c:"; diff "$T/readme.c" examples/minimal.c | head -20; fi

echo "cli-check: $pass passed, $fail failed"
# make install, pkg-config and programs run from the prefix with no environment
sh tests/cli/install.sh; inst=$?
[ "$fail" -eq 0 ] && [ "$inst" -eq 0 ]
