/* libFuzzer target of the control channel's codecs (lib/net/control_codec.c,
 * docs/PROTOCOL.md "Control channel"): the header check and the decoders of
 * CTL_SET, CTL_GET, CTL_FRAME and CTL_REPLY.  First byte: 0 SET, 1 GET,
 * 2 FRAME, 3 REPLY, else a whole message through spsw__ctl_hdr_parse.
 * Oracle: an accepted payload holds what the decoder promises (finite,
 * in range, the sizes it declares) and re-encodes to the same bytes. */
#include "fuzz.h"

#include "control.h"

static float table[SPSW_CONTROL_MAX_TF_ENTRIES * 4];

static void same(spsw__wbuf_t *w, int type, const uint8_t *d, size_t n)
{
    spsw__hdr_t h;
    FUZZ_CHECK(w->err == 0);
    FUZZ_CHECK(spsw__ctl_hdr_parse(w->p, w->len, (size_t)1 << 28, &h) == SPSW__OK);
    FUZZ_CHECK(h.type == type);
    FUZZ_CHECK(w->len - SPSW__HDR_SIZE == n && memcmp(w->p + SPSW__HDR_SIZE, d, n) == 0);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    const uint8_t *d = data + 1;
    size_t n = size - 1;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    if (data[0] == 0) {
        spsw_control_request_t r;
        char why[200];
        if (spsw__ctl_dec_set(d, n, 4096, SPSW_CONTROL_MAX_TF_ENTRIES, &r, table, why, sizeof why) != SPSW__OK) {
            FUZZ_CHECK(why[0] != '\0'); /* a refusal always says why */
            return 0;
        }
        FUZZ_CHECK((r.flags & ~(uint32_t)SPSW_CONTROL_ALL) == 0);
        if (r.flags & SPSW_CONTROL_CAMERA) {
            for (int i = 0; i < 16; i++) FUZZ_CHECK(isfinite(r.camera.view[i]));
            FUZZ_CHECK(r.camera.width >= 16 && r.camera.width <= 4096);
            FUZZ_CHECK(r.camera.height >= 16 && r.camera.height <= 4096);
        }
        if (r.flags & SPSW_CONTROL_MODE) FUZZ_CHECK((int)r.mode >= 0 && (int)r.mode < SPSW_MODE_COUNT);
        if (r.flags & SPSW_CONTROL_TF) {
            FUZZ_CHECK(r.tf_entries >= 2 && r.tf_entries <= SPSW_CONTROL_MAX_TF_ENTRIES);
            for (int i = 0; i < r.tf_entries * 4; i++) FUZZ_CHECK(r.tf_table[i] >= 0 && r.tf_table[i] <= 1);
            FUZZ_CHECK((r.flags & SPSW_CONTROL_TF_PROGRAM_RANGE) || r.tf_vmin < r.tf_vmax);
        }
        spsw__ctl_enc_set(&w, 1, &r);
        same(&w, SPSW__MSG_CTL_SET, d, n);
    } else if (data[0] == 1) {
        uint64_t have;
        uint32_t wait;
        if (spsw__ctl_dec_get(d, n, &have, &wait) != SPSW__OK) return 0;
        FUZZ_CHECK(n == 12 && wait <= SPSW__CTL_MAX_WAIT_MS);
        spsw__ctl_enc_get(&w, 1, have, wait);
        same(&w, SPSW__MSG_CTL_GET, d, n);
    } else if (data[0] == 2) {
        spsw_control_meta_t m;
        const uint8_t *px;
        if (spsw__ctl_dec_frame(d, n, 4096, &m, &px) != SPSW__OK) return 0;
        if (px) {
            FUZZ_CHECK(m.width >= 1 && m.height >= 1 && m.width <= 4096 && m.height <= 4096);
            FUZZ_CHECK(n == SPSW__CTL_FRAME_FIXED + (size_t)m.width * (size_t)m.height * 4);
            FUZZ_CHECK(px >= d && px + (size_t)m.width * m.height * 4 == d + n);
        } else {
            FUZZ_CHECK(n == SPSW__CTL_FRAME_FIXED && m.width == 0 && m.height == 0);
        }
        spsw__ctl_enc_frame(&w, 1, &m, px);
        same(&w, SPSW__MSG_CTL_FRAME, d, n);
    } else if (data[0] == 3) {
        int32_t code;
        uint32_t serial;
        char msg[SPSW__STR_MAX + 1];
        if (spsw__ctl_dec_reply(d, n, &code, &serial, msg, sizeof msg) != SPSW__OK) return 0;
        FUZZ_CHECK(code <= 0 && strlen(msg) <= SPSW__STR_MAX);
        spsw__ctl_enc_reply(&w, 1, code, serial, msg);
        same(&w, SPSW__MSG_CTL_REPLY, d, n);
    } else {
        spsw__hdr_t h;
        if (spsw__ctl_hdr_parse(d, n, 1 << 20, &h) != SPSW__OK) return 0;
        FUZZ_CHECK(h.type >= SPSW__MSG_CTL_FIRST && h.type <= SPSW__MSG_CTL_LAST);
        FUZZ_CHECK(h.length == n - SPSW__HDR_SIZE);
    }
    spsw__wbuf_free(&w);
    return 0;
}
