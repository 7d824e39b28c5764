#!/bin/sh
# make install into a temporary prefix, then, with nothing in the
# environment (env -i: no LD_LIBRARY_PATH, no SPSW_*, no PKG_CONFIG_PATH at
# run time): every built program, library, pkg-config file and man page is
# there; the README's C example and one small program per library (core,
# gl, net) build with pkg-config against the prefix and run; the installed
# programs run, spsw-server --spawn starting the installed spsw-node; make
# uninstall removes everything.  Prints "cli-install: N passed, M failed".
set -u
BUILD=${BUILD:-build}
. tests/testdata.sh
B=$SPSW_BRAIN
T=$(mktemp -d /tmp/spsw-install.XXXXXX)
trap 'rm -rf "$T"' EXIT
P=$T/prefix
pass=0 fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }
clean_env() { env -i PATH=/usr/bin:/bin HOME="$T" "$@"; }

if ! make --no-print-directory -s install PREFIX="$P" >"$T/inst.log" 2>&1; then
  bad "make install PREFIX=$P failed"; cat "$T/inst.log"
  echo "cli-install: $pass passed, $fail failed"; exit 1
fi
ok

# every program that was built: installed, runs with no environment, has a man page
for b in spsw-render spsw-server spsw-node spsw-insitu-server spsw-grayscott; do
  [ -x "$BUILD/bin/$b" ] || continue
  if [ -x "$P/bin/$b" ]; then ok; else bad "$b was built but not installed"; continue; fi
  v=$(clean_env "$P/bin/$b" --version 2>&1) && echo "$v" | grep -q "^$b [0-9]" && ok || bad "$P/bin/$b --version: $v"
  if ldd "$P/bin/$b" | grep -q "not found"; then bad "$b: $(ldd "$P/bin/$b" | grep 'not found')"; else ok; fi
  m=$P/share/man/man1/$b.1
  if [ -s "$m" ] && grep -q "^\.TH $(echo "$b" | tr a-z A-Z) 1" "$m" && grep -q '^\.SH OPTIONS' "$m"; then ok
  else bad "no man page $m"; fi
  # the page lists every option of --help exactly once
  for o in $("$BUILD/bin/$b" --help | sed -n 's/^  --\([a-zA-Z0-9-]*\).*/\1/p'); do
    n=$(grep -c "^\.B \\\\-\\\\-$(echo "$o" | sed 's/-/\\\\-/g')\( \|$\)" "$m")
    [ "$n" -eq 1 ] || { bad "$m: --$o appears $n times"; break; }
  done && ok
  if command -v man >/dev/null 2>&1; then
    MANWIDTH=80 man -l "$m" >/dev/null 2>"$T/man.err" && ok || { bad "man -l $m: $(cat "$T/man.err")"; }
  fi
done

# every built library: shared (with SONAME links), static, pkg-config file
pcs=spsw
for l in spsw spsw-gl spsw-net; do
  [ -e "$BUILD/lib/lib$l.so" ] || continue
  for f in "lib$l.so" "lib$l.so.0" "lib$l.a" "pkgconfig/$l.pc"; do
    [ -e "$P/lib/$f" ] && ok || bad "$P/lib/$f missing"
  done
  [ "$l" = spsw ] || pcs="$pcs $l"
done
for l in spsw-gl spsw-net; do
  [ -e "$P/lib/lib$l.so" ] || continue
  readelf -d "$P/lib/lib$l.so" | grep -q 'RUNPATH.*\$ORIGIN' && ok || bad "lib$l.so has no RUNPATH \$ORIGIN"
done

# build with pkg-config against the prefix, run with no environment
pc() { PKG_CONFIG_PATH="$P/lib/pkgconfig" pkg-config "$@"; }
build() { # OUT SRC PKG
  if cc -std=c11 -Wall -Wextra -Werror "$2" -o "$1" $(pc --cflags --libs "$3") 2>"$T/cc.err"; then ok
  else bad "$2 does not build with pkg-config $3: $(cat "$T/cc.err")"; return 1; fi
}
# the README's C example: the first ```c block under "The C API"
awk '/^## The C API/ { s = 1 } s && /^```c$/ { c = 1; next } c && /^```$/ { exit } c' README.md > "$T/readme.c"
if cmp -s "$T/readme.c" examples/minimal.c; then ok
else bad "README's C example differs from examples/minimal.c:"; diff "$T/readme.c" examples/minimal.c | head -20; fi
if build "$T/readme" "$T/readme.c" spsw && [ -n "$B" ]; then
  (cd "$T" && clean_env ./readme "$B") && [ -s "$T/head.png" ] && ok || bad "the README example did not render"
fi
for l in $pcs; do
  src=tests/cli/pc_$(echo "$l" | sed 's/^spsw-//; s/^spsw$/core/').c
  if build "$T/pc_$l" "$src" "$l"; then
    out=$(clean_env "$T/pc_$l" 2>&1) && ok || bad "$src built against the prefix does not run: $out"
    case "$(readelf -d "$T/pc_$l")" in *"lib$l.so.0"*) ok ;; *) bad "pc_$l does not use the shared lib$l" ;; esac
  fi
done

# the installed programs render, and spsw-server --spawn finds the installed spsw-node
clean_env "$P/bin/spsw-render" --synthetic sphere:32 --size 48x48 --warp cpu --out "$T/r.pam" 2>"$T/err" \
  && [ "$(head -c 2 "$T/r.pam")" = P7 ] && ok || bad "installed spsw-render: $(cat "$T/err")"
if [ -x "$P/bin/spsw-server" ]; then
  clean_env timeout 120 "$P/bin/spsw-server" --synthetic sphere:32 --size 48x48 --warp cpu --nodes 2 --spawn \
    --quiet --out "$T/s.png" 2>"$T/err" && [ -s "$T/s.png" ] && ok || bad "installed spsw-server --spawn: $(cat "$T/err")"
fi

make --no-print-directory -s uninstall PREFIX="$P" >/dev/null 2>&1
left=$(find "$P" -type f -o -type l | wc -l)
[ "$left" -eq 0 ] && ok || bad "uninstall left $left files: $(find "$P" -type f -o -type l | head -5)"
echo "cli-install: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
