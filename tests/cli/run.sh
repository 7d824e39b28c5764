#!/bin/sh
# Command-line, install and ABI checks of the core: bad input gives a clear
# message and exit status 2 (never a crash); the shared library exports only
# spsw_ symbols and carries its SONAME; make install + pkg-config work.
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

# install into a prefix, build the README example with pkg-config, run it
if make --no-print-directory -s install PREFIX="$T/prefix" >"$T/inst.log" 2>&1; then
  ok
  PKG_CONFIG_PATH="$T/prefix/lib/pkgconfig" cc -std=c11 examples/minimal.c -o "$T/minimal" \
      $(PKG_CONFIG_PATH="$T/prefix/lib/pkgconfig" pkg-config --cflags --libs spsw) -Wl,-rpath,"$T/prefix/lib" \
      && ok || bad "README example does not build against the installed library"
  if [ -n "$B" ] && [ -x "$T/minimal" ]; then (cd "$T" && ./minimal "$B") && [ -s "$T/head.png" ] && ok || bad "installed example did not render"; fi
  make --no-print-directory -s uninstall PREFIX="$T/prefix" >/dev/null 2>&1
  left=$(find "$T/prefix" -type f | wc -l)
  [ "$left" -eq 0 ] && ok || bad "uninstall left $left files"
else
  bad "make install failed"; cat "$T/inst.log"
fi
echo "cli-check: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
