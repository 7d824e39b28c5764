#!/bin/sh
# man/help2man.sh PROGRAM > PROGRAM.1: the man page of one spsw program,
# made from its --help and --version (whose text comes from the option
# tables in examples/, so the page cannot drift from the program).
# The --help layout it reads (examples/cli_common.c, spsw_cli_print_help):
#   usage: NAME ARGS            synopsis lines ("       NAME ARGS" continue it)
#   text ...                    description, up to a blank line
#   Heading:                    a group of options
#     --opt ARG   help          an option; help continues on lines indented 25
#   (blank line) text ...       closing notes (exit status)
set -eu
prog=${1:?usage: help2man.sh PROGRAM}
name=$(basename "$prog")
version=$("$prog" --version | awk 'NR == 1 { print $2 }')
"$prog" --help | awk -v name="$name" -v version="$version" '
function esc(s) { gsub(/\\/, "\\e", s); gsub(/-/, "\\-", s); if (s ~ /^[.\047]/) s = "\\&" s; return s }
BEGIN { state = "synopsis"; up = toupper(name)
        printf ".TH %s 1 \"\" \"spsw %s\" \"spsw manual\"\n", up, version }
state == "synopsis" {
  if ($0 ~ /^usage: / || $0 ~ "^       " name " ") {
    line = $0; sub(/^(usage:)? +/, "", line); sub("^" name " ?", "", line); syn[++nsyn] = line; next }
  state = "about"
}
state == "about" {
  if ($0 == "") {
    print ".SH NAME"; printf "%s \\- %s\n", name, esc(about1)
    print ".SH SYNOPSIS"
    for (i = 1; i <= nsyn; i++) { printf ".B %s\n%s\n", name, esc(syn[i]); if (i < nsyn) print ".br" }
    print ".SH DESCRIPTION"
    for (i = 1; i <= nabout; i++) print esc(ab[i])
    print ".SH OPTIONS"
    state = "options"; next }
  ab[++nabout] = $0; if (nabout == 1) { about1 = $0; sub(/[.:]$/, "", about1) }
  next
}
state == "options" {
  if ($0 == "") { state = "notes"; print ".SH NOTES"; next }
  if ($0 ~ /^[^ ].*:$/) { h = $0; sub(/:$/, "", h); printf ".SS %s\n", esc(h); next }
  if ($0 ~ /^  --/) {
    line = substr($0, 3)
    if (length($0) > 25 && substr($0, 24, 2) == "  ") { opt = substr($0, 3, 21); text = substr($0, 26) }
    else { opt = line; text = "" }
    sub(/ +$/, "", opt)
    n = split(opt, w, " ")
    printf ".TP\n.B %s", esc(w[1]); if (n > 1) { rest = substr(opt, length(w[1]) + 2); printf " \\fI%s\\fR", esc(rest) }
    printf "\n"
    if (text != "") print esc(text)
    next }
  if ($0 ~ /^                         /) { t = $0; sub(/^ +/, "", t); print esc(t); next }
  print esc($0); next
}
state == "notes" { if ($0 != "") print esc($0); else print ".PP" }
END { print ".SH SEE ALSO"
      print "The spsw README and docs/ (CLI.md, FORMATS.md, TF.md, PROTOCOL.md, INSITU.md); spsw\\-render(1), spsw\\-server(1), spsw\\-node(1)." }
'
