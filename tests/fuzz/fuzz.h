/* Shared helpers of the libFuzzer targets (tests/fuzz/, docs/QUALITY.md).
 * Each target defines LLVMFuzzerTestOneInput; built with clang
 * -fsanitize=fuzzer by `make fuzz`, or with any C compiler and replay.c
 * (which feeds it the corpus and reproducer files) by `make test`. */
#ifndef SPSW_FUZZ_H
#define SPSW_FUZZ_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "spsw.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* An oracle failure: name it and abort (libFuzzer saves the input; the
 * replay run fails). */
#define FUZZ_CHECK(c)                                                                   \
    do {                                                                                \
        if (!(c)) {                                                                     \
            fprintf(stderr, "fuzz oracle failed: %s (%s:%d)\n", #c, __FILE__, __LINE__); \
            abort();                                                                    \
        }                                                                               \
    } while (0)

/* Write the input to a per-process temporary file whose name ends in ext
 * (the readers dispatch on it); returns its path.  The directory is made
 * once, under $TMPDIR, and holds only this file. */
static char fuzz_dir_[256], fuzz_path_[300];
static inline void fuzz_cleanup_(void)
{
    unlink(fuzz_path_);
    rmdir(fuzz_dir_);
}
static inline const char *fuzz_tmpfile(const uint8_t *data, size_t size, const char *ext)
{
    char *dir = fuzz_dir_, *path = fuzz_path_;
    if (!dir[0]) {
        const char *t = getenv("TMPDIR");
        snprintf(fuzz_dir_, sizeof fuzz_dir_, "%s/spsw-fuzz-XXXXXX", t && *t ? t : "/tmp");
        if (!mkdtemp(dir)) abort();
        snprintf(fuzz_path_, sizeof fuzz_path_, "%s/in%s", dir, ext);
        atexit(fuzz_cleanup_);
    }
    FILE *f = fopen(path, "wb");
    if (!f) abort();
    if (size && fwrite(data, 1, size, f) != size) abort();
    fclose(f);
    return path;
}

/* A successful read: a volume with sane dims and spacing, its info agreeing. */
static inline void fuzz_check_volume(const spsw_volume_t *v, const spsw_read_info_t *in, size_t cap)
{
    spsw_volume_desc_t d;
    FUZZ_CHECK(v != NULL);
    FUZZ_CHECK(spsw_volume_get_desc(v, &d) == 0);
    size_t n = spsw_dtype_size(d.dtype);
    FUZZ_CHECK(n > 0 && d.data != NULL);
    for (int i = 0; i < 3; i++) {
        FUZZ_CHECK(d.dims[i] >= 2 && d.dims[i] <= 65536);
        FUZZ_CHECK(isfinite(d.spacing[i]) && d.spacing[i] > 0);
        n *= (size_t)d.dims[i];
        if (in) FUZZ_CHECK(in->dims[i] == d.dims[i]);
    }
    FUZZ_CHECK(n <= cap);
    /* touch the first and the last byte (ASan: the buffer is that large) */
    volatile uint8_t a = ((const uint8_t *)d.data)[0];
    volatile uint8_t b = ((const uint8_t *)d.data)[n - 1];
    (void)a;
    (void)b;
    /* a range exists unless a float volume has no finite value (SPSW_ERANGE) */
    double lo, hi;
    const int mm = spsw_volume_minmax(v, &lo, &hi);
    FUZZ_CHECK(mm == 0 || ((d.dtype == SPSW_F32 || d.dtype == SPSW_F64) && mm == SPSW_ERANGE));
    FUZZ_CHECK(mm != 0 || (isfinite(lo) && isfinite(hi) && lo <= hi));
    /* the robust default range exists exactly when the range does: finite,
     * ordered, and inside min..max unless the volume is flat (then widened) */
    double rlo, rhi;
    const int dr = spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &rlo, &rhi);
    FUZZ_CHECK(dr == mm);
    FUZZ_CHECK(dr != 0 || (isfinite(rlo) && isfinite(rhi) && rlo < rhi));
    FUZZ_CHECK(dr != 0 || d.dtype == SPSW_U8 || !(hi > lo) || (rlo >= lo && rhi <= hi));
}

#endif
