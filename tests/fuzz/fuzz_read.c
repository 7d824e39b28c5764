/* libFuzzer targets of the volume readers, one per format, chosen with
 * -DFUZZ_EXT=".den" (".nrrd", ".nii", ".nii.gz", ".hdr", ".vti") or
 * -DFUZZ_RAW.  The readers take paths: the input is written to a temporary
 * file with that extension.  FUZZ_RAW: the first 8 bytes choose the raw
 * options (dims 2..33 each, dtype, header bytes, endianness), the rest is
 * the file.  max_bytes caps every read at 16 MiB (the fuzzer's memory).
 * Oracle: success gives a volume with dims in 2..65536, finite positive
 * spacing, a buffer as large as its dims say, info agreeing with it;
 * failure gives no volume and a message.  Region reading
 * (spsw_volume_read_region) of a box chosen from the input: after a
 * successful read it succeeds (.vti: or refuses the layout) with exactly
 * the voxels of that box of the full read; otherwise it may succeed (a
 * gzip stream cut after the box) or fail, never crash; when it succeeds,
 * spsw_volume_read_region_into gives the same voxels into exactly their
 * bytes. */
#include "fuzz.h"

#define CAP ((size_t)16 << 20)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.max_bytes = CAP;
#ifdef FUZZ_RAW
    if (size < 8) return 0;
    for (int i = 0; i < 3; i++) o.dims[i] = 2 + data[i] % 32;
    o.dtype = (spsw_dtype_t)(data[3] % 4); /* 0: invalid, must be refused */
    o.header_bytes = (size_t)(data[4] | data[5] << 8);
    o.big_endian = data[6] & 1;
    if (data[7] & 1) o.spacing[0] = o.spacing[1] = o.spacing[2] = 0.5;
    const char *path = fuzz_tmpfile(data + 8, size - 8, ".raw");
#else
    const char *path = fuzz_tmpfile(data, size, FUZZ_EXT);
#endif
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[512];
    err[0] = 0;
    int rc = spsw_volume_read_info(&v, path, &o, &info, err, sizeof err);
    if (rc == SPSW_OK) {
        fuzz_check_volume(v, &info, CAP);
        FUZZ_CHECK(info.format[0] != 0);
        for (int i = 0; i < 3; i++) FUZZ_CHECK(isfinite(info.spacing[i]) && info.spacing[i] > 0);
    } else {
        FUZZ_CHECK(rc < 0 && v == NULL);
        FUZZ_CHECK(strlen(err) < sizeof err);
    }
    /* a region: a box from the input's first bytes, inside the dims when known */
    int d[3] = {2, 2, 2};
    if (rc == SPSW_OK)
        for (int i = 0; i < 3; i++) d[i] = info.dims[i];
    spsw_box_t b;
    for (int i = 0; i < 3; i++) {
        unsigned a = size > (size_t)i ? data[i] : 0, c = size > (size_t)(i + 3) ? data[i + 3] : 1;
        int lo = (int)(a % (unsigned)d[i]), hi = (int)(c % (unsigned)d[i]);
        if (hi < lo) { int t = lo; lo = hi; hi = t; }
        b.lo[i] = lo;
        b.hi[i] = hi + 1;
    }
    spsw_volume_t *r = NULL;
    int rr = spsw_volume_read_region(&r, path, &b, &o, err, sizeof err);
    if (rr == SPSW_OK) {
        spsw_volume_desc_t dr;
        spsw_volume_get_desc(r, &dr);
        for (int i = 0; i < 3; i++)
            FUZZ_CHECK(dr.offset[i] == b.lo[i] && dr.dims[i] == b.hi[i] - b.lo[i] && dr.domain[i] >= dr.dims[i]);
        if (rc == SPSW_OK) {
            spsw_volume_desc_t df;
            spsw_volume_get_desc(v, &df);
            size_t n = spsw_dtype_size(df.dtype);
            for (int i = 0; i < 3; i++) n *= (size_t)dr.dims[i];
            FUZZ_CHECK(dr.dtype == df.dtype);
            unsigned char *cut = malloc(n);
            FUZZ_CHECK(cut != NULL);
            FUZZ_CHECK(spsw_volume_copy_region(v, b.lo, b.hi, cut, n) == SPSW_OK);
            FUZZ_CHECK(memcmp(cut, dr.data, n) == 0);
            free(cut);
        }
        /* into the caller's memory: the same voxels, nothing beyond */
        size_t n = spsw_dtype_size(dr.dtype);
        for (int i = 0; i < 3; i++) n *= (size_t)dr.dims[i];
        unsigned char *into = malloc(n + 8);
        FUZZ_CHECK(into != NULL);
        memset(into, 0x5a, n + 8);
        spsw_dtype_t dt = (spsw_dtype_t)0;
        FUZZ_CHECK(spsw_volume_read_region_into(path, &b, &o, into, n, &dt, err, sizeof err) == SPSW_OK);
        FUZZ_CHECK(dt == dr.dtype && memcmp(into, dr.data, n) == 0);
        for (size_t i = n; i < n + 8; i++) FUZZ_CHECK(into[i] == 0x5a);
        free(into);
    } else {
        FUZZ_CHECK(rr < 0 && r == NULL);
        FUZZ_CHECK(rc != SPSW_OK || rr == SPSW_EUNSUPPORTED);
    }
    spsw_volume_destroy(r);
    spsw_volume_destroy(v);
    return 0;
}
