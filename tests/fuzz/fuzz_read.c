/* libFuzzer targets of the volume readers, one per format, chosen with
 * -DFUZZ_EXT=".den" (".nrrd", ".nii", ".nii.gz", ".hdr", ".vti") or
 * -DFUZZ_RAW.  The readers take paths: the input is written to a temporary
 * file with that extension.  FUZZ_RAW: the first 8 bytes choose the raw
 * options (dims 2..33 each, dtype, header bytes, endianness), the rest is
 * the file.  max_bytes caps every read at 16 MiB (the fuzzer's memory).
 * Oracle: success gives a volume with dims in 2..65536, finite positive
 * spacing, a buffer as large as its dims say, info agreeing with it;
 * failure gives no volume and a message. */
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
    spsw_volume_destroy(v);
    return 0;
}
