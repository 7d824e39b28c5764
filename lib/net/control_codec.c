/* The codecs of the control channel's messages 22..25 (control.h,
 * docs/PROTOCOL.md "Control channel"): pure functions, no sockets, so that
 * the fuzz target (tests/fuzz/fuzz_control.c) needs only proto.c. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "control.h"

const char *spsw__ctl_msg_name(int type)
{
    switch (type) {
    case SPSW__MSG_CTL_SET: return "CTL_SET";
    case SPSW__MSG_CTL_GET: return "CTL_GET";
    case SPSW__MSG_CTL_FRAME: return "CTL_FRAME";
    case SPSW__MSG_CTL_REPLY: return "CTL_REPLY";
    default: return "?";
    }
}

int spsw__ctl_hdr_parse(const void *buf, size_t n, size_t max_msg, spsw__hdr_t *h)
{
    int r = spsw__hdr_parse(buf, n, max_msg, h);
    if (r != SPSW__R_TYPE) return r == SPSW__OK ? SPSW__R_TYPE : r; /* types 1..MAX are not control */
    if (h->type < SPSW__MSG_CTL_FIRST || h->type > SPSW__MSG_CTL_LAST) return SPSW__R_TYPE;
    if (h->length > (uint64_t)max_msg || h->length > (uint64_t)max_msg - SPSW__HDR_SIZE) return SPSW__R_OVERSIZE;
    if (h->length != (uint64_t)(n - SPSW__HDR_SIZE)) return SPSW__R_LENGTH;
    return SPSW__OK;
}

size_t spsw__ctl_set_max_bytes(int max_tf_entries)
{
    return SPSW__HDR_SIZE + 8 + (16 * 8 + 1 + 8 + 8 + 4 + 4) + 1 + (4 + 8 + 8) +
           (size_t)(max_tf_entries > 0 ? max_tf_entries : 0) * 16;
}

void spsw__ctl_enc_set(spsw__wbuf_t *w, uint32_t id, const spsw_control_request_t *r)
{
    spsw__msg_begin(w, SPSW__MSG_CTL_SET, id, SPSW__SENDER_NONE);
    spsw__put_u32(w, r->flags);
    spsw__put_u32(w, r->serial);
    if (r->flags & SPSW_CONTROL_CAMERA) {
        for (int i = 0; i < 16; i++) spsw__put_f64(w, r->camera.view[i]);
        spsw__put_u8(w, (uint8_t)r->camera.projection);
        spsw__put_f64(w, r->camera.fov_deg);
        spsw__put_f64(w, r->camera.ortho_height);
        spsw__put_i32(w, r->camera.width);
        spsw__put_i32(w, r->camera.height);
    }
    if (r->flags & SPSW_CONTROL_MODE) spsw__put_u8(w, (uint8_t)r->mode);
    if (r->flags & SPSW_CONTROL_TF) {
        spsw__put_u32(w, (uint32_t)r->tf_entries);
        spsw__put_f64(w, r->tf_vmin);
        spsw__put_f64(w, r->tf_vmax);
        for (int i = 0; r->tf_table && i < r->tf_entries * 4; i++) spsw__put_f32(w, r->tf_table[i]);
    }
    spsw__msg_finish(w);
}

/* A f64 read raw, so that a non-finite value gets its own message. */
static double raw_f64(spsw__rbuf_t *r)
{
    uint64_t u = spsw__get_u64(r);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}
static float raw_f32(spsw__rbuf_t *r)
{
    uint32_t u = spsw__get_u32(r);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

#define WHY(...) do { snprintf(why, cap, __VA_ARGS__); return SPSW__R_FIELDS; } while (0)

int spsw__ctl_dec_set(const uint8_t *pl, size_t n, int max_side, int max_tf, spsw_control_request_t *r,
                      float *table, char *why, size_t cap)
{
    spsw__rbuf_t b;
    spsw__rbuf_init(&b, pl, n);
    memset(r, 0, sizeof *r);
    if (cap) why[0] = '\0';
    r->flags = spsw__get_u32(&b);
    r->serial = spsw__get_u32(&b);
    if (b.err) WHY("SET shorter than its flags and serial");
    if (r->flags & ~(uint32_t)SPSW_CONTROL_ALL) WHY("SET flags 0x%x: unknown bits", (unsigned)r->flags);
    if ((r->flags & SPSW_CONTROL_TF_PROGRAM_RANGE) && !(r->flags & SPSW_CONTROL_TF))
        WHY("SET flag TF_PROGRAM_RANGE without TF");
    if (r->flags & SPSW_CONTROL_CAMERA) {
        spsw_camera_t *c = &r->camera;
        for (int i = 0; i < 16; i++) c->view[i] = raw_f64(&b);
        uint8_t proj = spsw__get_u8(&b);
        c->fov_deg = raw_f64(&b);
        c->ortho_height = raw_f64(&b);
        c->width = spsw__get_i32(&b);
        c->height = spsw__get_i32(&b);
        if (b.err) WHY("SET camera truncated");
        for (int i = 0; i < 16; i++)
            if (!isfinite(c->view[i])) WHY("camera view[%d] is not finite", i);
        if (!isfinite(c->fov_deg) || !isfinite(c->ortho_height)) WHY("camera fov_deg / ortho_height not finite");
        if (proj > SPSW_PERSPECTIVE) WHY("camera projection %u: 0 parallel or 1 perspective", (unsigned)proj);
        c->projection = (spsw_projection_t)proj;
        /* rigid: orthonormal rotation rows (a mirror allowed), last row 0 0 0 1 */
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double d = 0;
                for (int k = 0; k < 3; k++) d += c->view[4 * i + k] * c->view[4 * j + k];
                if (fabs(d - (i == j)) > 1e-6) WHY("camera view is not a rigid transform");
            }
        if (c->view[12] != 0 || c->view[13] != 0 || c->view[14] != 0 || c->view[15] != 1)
            WHY("camera view's last row must be 0 0 0 1");
        for (int i = 0; i < 3; i++)
            if (fabs(c->view[4 * i + 3]) > 1e9) WHY("camera translation out of range (|t| > 1e9)");
        if (proj == SPSW_PERSPECTIVE && !(c->fov_deg > 0.01 && c->fov_deg < 170))
            WHY("camera fov_deg %g: perspective needs (0.01, 170)", c->fov_deg);
        if (proj == SPSW_PARALLEL && !(c->ortho_height > 1e-9 && c->ortho_height < 1e12))
            WHY("camera ortho_height %g: parallel needs (1e-9, 1e12)", c->ortho_height);
        if (c->width < 16 || c->height < 16 || c->width > max_side || c->height > max_side)
            WHY("image size %dx%d refused: each side must be in 16..%d", c->width, c->height, max_side);
    }
    if (r->flags & SPSW_CONTROL_MODE) {
        uint8_t m = spsw__get_u8(&b);
        if (b.err) WHY("SET mode truncated");
        if (m >= SPSW_MODE_COUNT) WHY("mode %u unknown (0 composite, 1 MIP, 2 MinIP, 3 average)", (unsigned)m);
        r->mode = (spsw_mode_t)m;
    }
    if (r->flags & SPSW_CONTROL_TF) {
        uint32_t e = spsw__get_u32(&b);
        r->tf_vmin = raw_f64(&b);
        r->tf_vmax = raw_f64(&b);
        if (b.err) WHY("SET transfer function truncated");
        if (e < 2 || e > (uint32_t)max_tf) WHY("transfer function of %u entries refused: 2..%d", (unsigned)e, max_tf);
        if (!isfinite(r->tf_vmin) || !isfinite(r->tf_vmax)) WHY("transfer-function range not finite");
        if (!(r->flags & SPSW_CONTROL_TF_PROGRAM_RANGE) && !(r->tf_vmax > r->tf_vmin))
            WHY("transfer-function range %g..%g: needs vmin < vmax", r->tf_vmin, r->tf_vmax);
        if (spsw__remaining(&b) < (size_t)e * 16) WHY("transfer-function table truncated (%u entries declared)", (unsigned)e);
        for (uint32_t i = 0; i < e * 4; i++) {
            float v = raw_f32(&b);
            if (!(v >= 0.0f && v <= 1.0f)) WHY("transfer-function table value %u not in [0, 1]", (unsigned)i);
            table[i] = v;
        }
        r->tf_entries = (int)e;
        r->tf_table = table;
    }
    if (b.err) WHY("SET truncated");
    if (spsw__remaining(&b) != 0) WHY("SET has %zu bytes after its fields", spsw__remaining(&b));
    return SPSW__OK;
}

void spsw__ctl_enc_get(spsw__wbuf_t *w, uint32_t id, uint64_t have, uint32_t wait_ms)
{
    spsw__msg_begin(w, SPSW__MSG_CTL_GET, id, SPSW__SENDER_NONE);
    spsw__put_u64(w, have);
    spsw__put_u32(w, wait_ms);
    spsw__msg_finish(w);
}

int spsw__ctl_dec_get(const uint8_t *pl, size_t n, uint64_t *have, uint32_t *wait_ms)
{
    spsw__rbuf_t b;
    spsw__rbuf_init(&b, pl, n);
    *have = spsw__get_u64(&b);
    *wait_ms = spsw__get_u32(&b);
    if (b.err || spsw__remaining(&b) != 0 || *wait_ms > SPSW__CTL_MAX_WAIT_MS) return SPSW__R_FIELDS;
    return SPSW__OK;
}

static void put_meta(spsw__wbuf_t *w, const spsw_control_meta_t *m, int width, int height)
{
    spsw__put_u64(w, m->frame);
    spsw__put_u64(w, m->step);
    spsw__put_f64(w, m->sim_time);
    spsw__put_u32(w, m->serial);
    spsw__put_u32(w, m->insitu ? 1u : 0u);
    spsw__put_f64(w, m->total_ms);
    spsw__put_f64(w, m->nodes_ms);
    spsw__put_f64(w, m->render_ms);
    spsw__put_f64(w, m->merge_ms);
    spsw__put_f64(w, m->warp_ms);
    spsw__put_f64(w, m->vmin);
    spsw__put_f64(w, m->vmax);
    for (int i = 0; i < 16; i++) spsw__put_f64(w, m->camera.view[i]);
    spsw__put_u8(w, (uint8_t)m->camera.projection);
    spsw__put_f64(w, m->camera.fov_deg);
    spsw__put_f64(w, m->camera.ortho_height);
    spsw__put_i32(w, m->camera.width);
    spsw__put_i32(w, m->camera.height);
    spsw__put_i32(w, width);
    spsw__put_i32(w, height);
}

void spsw__ctl_enc_frame(spsw__wbuf_t *w, uint32_t id, const spsw_control_meta_t *m, const uint8_t *px)
{
    spsw__msg_begin(w, SPSW__MSG_CTL_FRAME, id, SPSW__SENDER_SERVER);
    int wd = px ? m->width : 0, ht = px ? m->height : 0;
    put_meta(w, m, wd, ht);
    if (px) spsw__put_bytes(w, px, (size_t)wd * (size_t)ht * 4);
    spsw__msg_finish(w);
}

int spsw__ctl_dec_frame(const uint8_t *pl, size_t n, int max_side, spsw_control_meta_t *m, const uint8_t **px)
{
    spsw__rbuf_t b;
    spsw__rbuf_init(&b, pl, n);
    memset(m, 0, sizeof *m);
    *px = NULL;
    m->frame = spsw__get_u64(&b);
    m->step = spsw__get_u64(&b);
    m->sim_time = spsw__get_f64(&b);
    m->serial = spsw__get_u32(&b);
    m->insitu = spsw__get_u32(&b);
    m->total_ms = spsw__get_f64(&b);
    m->nodes_ms = spsw__get_f64(&b);
    m->render_ms = spsw__get_f64(&b);
    m->merge_ms = spsw__get_f64(&b);
    m->warp_ms = spsw__get_f64(&b);
    m->vmin = spsw__get_f64(&b);
    m->vmax = spsw__get_f64(&b);
    for (int i = 0; i < 16; i++) m->camera.view[i] = spsw__get_f64(&b);
    uint8_t proj = spsw__get_u8(&b);
    m->camera.projection = proj ? SPSW_PERSPECTIVE : SPSW_PARALLEL;
    m->camera.fov_deg = spsw__get_f64(&b);
    m->camera.ortho_height = spsw__get_f64(&b);
    m->camera.width = spsw__get_i32(&b);
    m->camera.height = spsw__get_i32(&b);
    m->width = spsw__get_i32(&b);
    m->height = spsw__get_i32(&b);
    if (b.err || m->insitu > 1 || proj > 1) return SPSW__R_FIELDS;
    if (m->width == 0 && m->height == 0) return spsw__remaining(&b) == 0 ? SPSW__OK : SPSW__R_FIELDS;
    if (m->width < 1 || m->height < 1 || m->width > max_side || m->height > max_side) return SPSW__R_FIELDS;
    size_t bytes = (size_t)m->width * (size_t)m->height * 4;
    if (spsw__remaining(&b) != bytes) return SPSW__R_FIELDS;
    *px = spsw__get_bytes(&b, bytes);
    return b.err ? SPSW__R_FIELDS : SPSW__OK;
}

void spsw__ctl_enc_reply(spsw__wbuf_t *w, uint32_t id, int32_t code, uint32_t serial, const char *msg)
{
    char m[SPSW__STR_MAX + 1];
    snprintf(m, sizeof m, "%s", msg ? msg : "");
    spsw__msg_begin(w, SPSW__MSG_CTL_REPLY, id, SPSW__SENDER_SERVER);
    spsw__put_i32(w, code);
    spsw__put_u32(w, serial);
    spsw__put_str(w, m);
    spsw__msg_finish(w);
}

int spsw__ctl_dec_reply(const uint8_t *pl, size_t n, int32_t *code, uint32_t *serial, char *msg, size_t cap)
{
    spsw__rbuf_t b;
    spsw__rbuf_init(&b, pl, n);
    *code = spsw__get_i32(&b);
    *serial = spsw__get_u32(&b);
    spsw__get_str(&b, msg, cap);
    if (b.err || spsw__remaining(&b) != 0 || *code > 0 || *code < -1000) return SPSW__R_FIELDS;
    return SPSW__OK;
}

