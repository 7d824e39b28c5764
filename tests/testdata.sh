# Sourced by the shell checks and scripts/demo.sh: sets SPSW_BRAIN to the
# path of brainsmall.den ($SPSW_DATA_DIR, then tests/data, then Debian's doc
# directory), or to the empty string when it is nowhere.
SPSW_BRAIN=""
for _c in ${SPSW_DATA_DIR:+"$SPSW_DATA_DIR/brainsmall.den"} tests/data/brainsmall.den \
    /usr/share/doc/libvolpack1-dev/examples/brainsmall.den; do
  if [ -r "$_c" ]; then SPSW_BRAIN=$_c; break; fi
done
unset _c
case $SPSW_BRAIN in /*|"") ;; *) SPSW_BRAIN=$(pwd)/$SPSW_BRAIN ;; esac
