/* libFuzzer target of the transfer-function parser (spsw_tf_read,
 * docs/TF.md).  The input is written to a temporary .tf file.  Oracle: a
 * parsed TF has a finite range of finite width and every table entry in
 * [0, 1]; a refused one leaves no TF and a message. */
#include "fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_tmpfile(data, size, ".tf");
    spsw_tf_t *tf = NULL;
    char err[512];
    err[0] = 0;
    double lo = 0, hi = 255;
    if (size > 0 && data[0] == '#') { /* exercise caller-given ranges too */
        lo = -1e308;
        hi = 1e308;
    }
    int rc = spsw_tf_read(&tf, path, lo, hi, NULL, err, sizeof err);
    if (rc == SPSW_OK) {
        spsw_tf_info_t in;
        FUZZ_CHECK(tf != NULL && spsw_tf_get_info(tf, &in) == 0);
        FUZZ_CHECK(in.entries >= 2 && isfinite(in.vmin) && isfinite(in.vmax) && in.vmax > in.vmin);
        FUZZ_CHECK(isfinite(in.vmax - in.vmin));
        FUZZ_CHECK(isfinite(in.g_lo) && isfinite(in.g_hi) && in.g_lo >= 0);
        for (int i = 0; i < 4 * in.entries; i++) FUZZ_CHECK(in.table[i] >= 0.0f && in.table[i] <= 1.0f);
    } else {
        FUZZ_CHECK(rc < 0 && tf == NULL && err[0] != 0);
    }
    spsw_tf_destroy(tf);
    return 0;
}
