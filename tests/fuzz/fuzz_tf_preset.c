/* libFuzzer target of the named transfer functions (spsw_tf_create_preset,
 * docs/TF.md "Colormaps and presets").  Input: NAME '\n' OPACITY-SPEC (no
 * newline: the name alone, NULL spec); a leading '#' asks for a range of
 * +-1e300 instead of 0..255.  Oracle: a built TF has every entry in [0, 1]
 * and a non-decreasing opacity (every shape rises); a refused one leaves no
 * TF and a message. */
#include "fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char buf[512];
    if (size >= sizeof buf) size = sizeof buf - 1;
    memcpy(buf, data, size);
    buf[size] = 0;
    double lo = 0, hi = 255;
    char *name = buf;
    if (name[0] == '#') {
        lo = -1e300;
        hi = 1e300;
        name++;
    }
    char *spec = strchr(name, '\n');
    if (spec) *spec++ = 0;
    spsw_tf_t *tf = (spsw_tf_t *)buf; /* must be reset */
    char err[512];
    err[0] = 0;
    int rc = spsw_tf_create_preset(&tf, name, spec, lo, hi, 64, NULL, err, sizeof err);
    if (rc == SPSW_OK) {
        spsw_tf_info_t in;
        FUZZ_CHECK(tf != NULL && spsw_tf_get_info(tf, &in) == 0 && in.entries == 64);
        for (int i = 0; i < 4 * in.entries; i++) FUZZ_CHECK(in.table[i] >= 0.0f && in.table[i] <= 1.0f);
        for (int e = 1; e < in.entries; e++) FUZZ_CHECK(in.table[4 * e + 3] >= in.table[4 * (e - 1) + 3]);
    } else {
        FUZZ_CHECK(rc < 0 && tf == NULL && err[0] != 0);
        spsw_tf_destroy(tf);
        tf = NULL;
    }
    spsw_tf_destroy(tf);
    return 0;
}
