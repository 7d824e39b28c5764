/* libFuzzer target of the in-situ STEP and AT_STEP payloads (docs/INSITU.md,
 * lib/net/insitu.c).  First byte: 0 = AT_STEP (u64 step), else STEP
 * (u64 step, u32 every, u32 flags, f64 t_ms, f64 vmin, f64 vmax).
 *
 * lib/net/insitu.c decodes both inline in its receive hooks (srv_rx,
 * node_rx), which need a live server or node; until they are split out as
 * spsw__dec_step / spsw__dec_at_step this target decodes the payloads with
 * the same spsw__rbuf calls and acceptance rule, and checks that an
 * accepted payload re-encodes (spsw__put_*, the order of enc_step) to the
 * same bytes and that the accepted values are in range. */
#include "fuzz.h"

#include "proto.h"

#define STEPF_RANGE 1u
#define STEPF_ALL 15u

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    const uint8_t *d = data + 1;
    size_t n = size - 1;
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, d, n);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    if (data[0] == 0) {
        uint64_t t = spsw__get_u64(&r);
        if (r.err || spsw__remaining(&r) != 0) return 0;
        FUZZ_CHECK(n == 8);
        spsw__msg_begin(&w, SPSW__MSG_AT_STEP, 1, SPSW__SENDER_SERVER);
        spsw__put_u64(&w, t);
    } else {
        uint64_t step = spsw__get_u64(&r);
        uint32_t every = spsw__get_u32(&r), flags = spsw__get_u32(&r);
        double tn = spsw__get_f64(&r), vmin = spsw__get_f64(&r), vmax = spsw__get_f64(&r);
        if (r.err || spsw__remaining(&r) != 0 || every < 1 || (flags & ~STEPF_ALL) ||
            ((flags & STEPF_RANGE) && !(vmin <= vmax)))
            return 0;
        FUZZ_CHECK(n == 40 && isfinite(tn) && isfinite(vmin) && isfinite(vmax));
        spsw__msg_begin(&w, SPSW__MSG_STEP, 1, 0);
        spsw__put_u64(&w, step);
        spsw__put_u32(&w, every);
        spsw__put_u32(&w, flags);
        spsw__put_f64(&w, tn);
        spsw__put_f64(&w, vmin);
        spsw__put_f64(&w, vmax);
    }
    spsw__msg_finish(&w);
    spsw__hdr_t h;
    FUZZ_CHECK(w.err == 0);
    FUZZ_CHECK(spsw__hdr_parse(w.p, w.len, 4096, &h) == SPSW__OK);
    FUZZ_CHECK(h.type == (data[0] == 0 ? SPSW__MSG_AT_STEP : SPSW__MSG_STEP));
    FUZZ_CHECK(w.len - SPSW__HDR_SIZE == n && memcmp(w.p + SPSW__HDR_SIZE, d, n) == 0);
    spsw__wbuf_free(&w);
    return 0;
}
