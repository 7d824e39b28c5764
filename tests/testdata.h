/* Where the tests find brainsmall.den, and how they skip: one helper for
 * every C test (core, gl).  Order: $SPSW_DATA_DIR/brainsmall.den,
 * tests/data/brainsmall.den (scripts/setup.sh extracts it there when dpkg's
 * path exclusions dropped /usr/share/doc), then Debian's doc directory.
 *
 * Skips: SPSW_TEST_SKIP(reason) prints "SPSW-SKIP: <test>: <reason>" (the
 * line `make test`'s summary lists) and skips; under CI=true it fails
 * instead, since everything a test needs is installed by the set-up.
 * Include after <cmocka.h>. */
#ifndef SPSW_TESTDATA_H
#define SPSW_TESTDATA_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define SPSW_DOC_BRAIN "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den"

/* The path of brainsmall.den, or NULL when it is nowhere. */
static inline const char *td_brain_path(void)
{
    static char buf[4096];
    const char *dir = getenv("SPSW_DATA_DIR");
    if (dir && *dir) {
        snprintf(buf, sizeof buf, "%s/brainsmall.den", dir);
        if (access(buf, R_OK) == 0) return buf;
    }
    if (access("tests/data/brainsmall.den", R_OK) == 0) return "tests/data/brainsmall.den";
    if (access(SPSW_DOC_BRAIN, R_OK) == 0) return SPSW_DOC_BRAIN;
    return NULL;
}

static inline int td_ci(void)
{
    const char *ci = getenv("CI");
    return ci && (strcmp(ci, "true") == 0 || strcmp(ci, "1") == 0);
}

#define SPSW_TEST_SKIP(reason)                                                             \
    do {                                                                                   \
        if (td_ci()) fail_msg("CI=true: %s must not skip: %s", __func__, (reason));       \
        printf("SPSW-SKIP: %s: %s\n", __func__, (reason));                               \
        fflush(stdout);                                                                    \
        skip();                                                                            \
    } while (0)

#define SPSW_NO_BRAIN_REASON                                                               \
    "brainsmall.den not found in $SPSW_DATA_DIR, tests/data or " SPSW_DOC_BRAIN            \
    " (run make setup)"

#endif
