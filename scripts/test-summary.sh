#!/bin/sh
# scripts/test-summary.sh LOGDIR: one total over every runner of `make test`.
#
# LOGDIR holds one log per runner (a cmocka binary, or a test hook: pytest,
# shell checks), each ending with "SPSW-RUNNER-EXIT: <status>".  Counts come
# from the runner's own summary line:
#   cmocka   "[  PASSED  ] N test(s)."  "[  FAILED  ] N test(s), listed below:"
#            "[  SKIPPED ] N test(s), listed below:"
#   pytest   "N passed, M failed, K skipped, E error(s) in 1.2s"
#   shell    "<name>: N passed, M failed"
# A runner without such a line counts as one test, passed or failed by its
# exit status; a runner that exits non-zero without counting a failure adds
# one failure (a crash, a timeout).  "SPSW-SKIPPED-RUNNER: <what>: <reason>"
# counts one skipped test (a layer or a check that could not run at all);
# "SPSW-SKIP: <test>: <reason>" (C tests) and pytest's -rs lines give the
# reasons.  Under CI=true every skip is a failure unless its reason matches a
# line of tests/optional-skips.txt (the set-up installs every dependency).
# The last line is "N passed, N failed, N skipped"; exit 1 on any failure.
set -u
dir=${1:?usage: test-summary.sh LOGDIR}
here=$(cd "$(dirname "$0")/.." && pwd)
optional=$here/tests/optional-skips.txt
ci=0
case ${CI:-} in true|1) ci=1 ;; esac
tmp=$(mktemp /tmp/spsw-summary.XXXXXX)
trap 'rm -f "$tmp"' EXIT

for log in "$dir"/*.log; do
  [ -f "$log" ] || continue
  awk -v name="$(basename "$log" .log)" '
    function num(s) { sub(/^[^0-9]*/, "", s); return s + 0 }
    /^\[  PASSED  \] [0-9]+ test/   { p += num($0); have = 1; next }
    /^\[  FAILED  \] [0-9]+ test/   { f += num($0); have = 1; next }
    /^\[  SKIPPED \] [0-9]+ test/   { s += num($0); have = 1; next }
    /^\[  FAILED  \] /              { print "FAILNAME\t" name ": " substr($0, 15); next }
    /^SPSW-SKIPPED-RUNNER: /        { rs += 1; print "SKIP\t" substr($0, 22); next }
    /^SPSW-SKIP: /                  { print "SKIP\t" name ": " substr($0, 12); next }
    /^SKIPPED \[[0-9]+\] /          { line = $0; sub(/^SKIPPED \[/, "", line); k = line + 0;
                                      sub(/^[0-9]+\] /, "", line);
                                      print "SKIP\t" name ": " line (k > 1 ? " (x" k ")" : ""); next }
    /^FAILED [^ ]/                  { print "FAILNAME\t" name ": " substr($0, 8); next }
    /^SPSW-RUNNER-EXIT: /           { rc = num($0); next }
    # pytest: "==== 3 passed, 1 skipped in 2.0s ====" or "3 passed in 2.0s"
    / in [0-9.]+s( \([0-9:]+\))?( =+)?$/ && /[0-9]+ (passed|failed|skipped|errors?|deselected|xfailed|xpassed)/ {
        n = split($0, w, /[ ,]+/)
        for (i = 2; i <= n; i++) {
          if (w[i] == "passed" || w[i] == "xfailed") p += w[i-1]
          else if (w[i] == "failed" || w[i] == "error" || w[i] == "errors" || w[i] == "xpassed") f += w[i-1]
          else if (w[i] == "skipped") s += w[i-1]
        }
        have = 1; next }
    # shell checks: "cli-check: 38 passed, 0 failed"
    /^[A-Za-z0-9_.-]+: [0-9]+ passed, [0-9]+ failed/ {
        n = split($0, w, /[ ,]+/); p += w[2]; f += w[4]; have = 1; next }
    END {
      if (!have) { if (rc != 0) f = 1; else if (rs == 0) p = 1 }  # a runner that only skipped passes nothing
      else if (rc != 0 && f == 0) { f = 1; print "FAILNAME\t" name ": exited " rc " with no failed test counted (crash or timeout?)" }
      if (!have && rc != 0) print "FAILNAME\t" name ": exited " rc
      print "COUNT\t" name "\t" p + 0 "\t" f + 0 "\t" s + rs + 0
    }' "$log" >> "$tmp"
done

P=0 F=0 S=0
printf '\n== summary (%s)\n' "$dir"
while IFS="$(printf '\t')" read -r kind a b c d; do
  [ "$kind" = COUNT ] || continue
  printf '  %-34s %4d passed %4d failed %4d skipped\n' "$a" "$b" "$c" "$d"
  P=$((P + b)); F=$((F + c)); S=$((S + d))
done < "$tmp"
if grep -q '^FAILNAME' "$tmp"; then
  echo "failures:"; grep '^FAILNAME' "$tmp" | cut -f2- | sed 's/^/  /'
fi
cifail=0
if grep -q '^SKIP' "$tmp"; then
  echo "skipped, with reasons:"
  grep '^SKIP' "$tmp" | cut -f2- | while IFS= read -r r; do
    tag=""
    if [ $ci -eq 1 ]; then
      if [ -f "$optional" ] && printf '%s\n' "$r" | grep -q -f "$optional" 2>/dev/null; then tag=" [optional]"
      else tag=" [CI=true: FAILURE]"; fi
    fi
    echo "  $r$tag"
  done
  if [ $ci -eq 1 ]; then
    if [ -f "$optional" ]; then
      cifail=$(grep '^SKIP' "$tmp" | cut -f2- | grep -v -c -f "$optional" || true)
    else
      cifail=$(grep -c '^SKIP' "$tmp")
    fi
  fi
fi
if [ "$cifail" -gt 0 ]; then
  echo "CI=true: $cifail skip(s) of tests whose dependencies the set-up installs count as failures"
  F=$((F + cifail))
fi
if [ $F -ne 0 ]; then echo "SOME TESTS FAILED"; else echo "ALL TESTS PASSED"; fi
echo "$P passed, $F failed, $S skipped"
[ $F -eq 0 ]
