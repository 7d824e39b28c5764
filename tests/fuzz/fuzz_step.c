/* libFuzzer target of the in-situ STEP and AT_STEP payloads (docs/INSITU.md):
 * the decoders lib/net/insitu.c uses, spsw__dec_step and spsw__dec_at_step
 * (lib/net/proto.c).  First byte: 0 = AT_STEP, else STEP.  Oracle: an
 * accepted payload has the size and the values the decoder promises, and
 * re-encodes to the same bytes. */
#include "fuzz.h"

#include "proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    const uint8_t *d = data + 1;
    size_t n = size - 1;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    if (data[0] == 0) {
        uint64_t t;
        if (spsw__dec_at_step(d, n, &t) != SPSW__OK) return 0;
        FUZZ_CHECK(n == 8);
        spsw__enc_at_step(&w, 1, t);
    } else {
        spsw__msg_step_t m;
        if (spsw__dec_step(d, n, &m) != SPSW__OK) return 0;
        FUZZ_CHECK(n == 40 && m.every >= 1 && (m.flags & ~(uint32_t)SPSW__STEPF_ALL) == 0);
        FUZZ_CHECK(isfinite(m.t_ms) && isfinite(m.vmin) && isfinite(m.vmax));
        FUZZ_CHECK(!(m.flags & SPSW__STEPF_RANGE) || m.vmin <= m.vmax);
        spsw__enc_step(&w, 1, 0, &m);
    }
    spsw__hdr_t h;
    FUZZ_CHECK(w.err == 0);
    FUZZ_CHECK(spsw__hdr_parse(w.p, w.len, 4096, &h) == SPSW__OK);
    FUZZ_CHECK(h.type == (data[0] == 0 ? SPSW__MSG_AT_STEP : SPSW__MSG_STEP));
    FUZZ_CHECK(w.len - SPSW__HDR_SIZE == n && memcmp(w.p + SPSW__HDR_SIZE, d, n) == 0);
    spsw__wbuf_free(&w);
    return 0;
}
