/* The spsw wire protocol: header checks and message codec (docs/PROTOCOL.md). */
#include "proto.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "spsw_net.h"
#include "../common/common.h"

const char *spsw__msg_name(int type)
{
    static const char *const names[] = {"?",     "REGISTER", "ASSIGN", "BLOCK", "READY",
                                        "TF",    "FRAME",    "IMAGE",  "RENDERED", "DONE",
                                        "ERROR", "STOP",     "PING",   "STEP", "AT_STEP",
                                        "RETARGET", "PARTIAL", "LOAD", "HALO_PLAN", "HALO",
                                        "SWAP_PLAN", "SWAP_IMAGE"};
    if (type < 1 || type > SPSW__MSG_TYPE_MAX) return "unknown";
    return names[type];
}

const char *spsw__reject_name(int r)
{
    switch (r) {
    case SPSW__OK: return "ok";
    case SPSW__R_SHORT: return "truncated header";
    case SPSW__R_MAGIC: return "bad magic";
    case SPSW__R_VERSION: return "wrong protocol version";
    case SPSW__R_TYPE: return "unknown message type";
    case SPSW__R_OVERSIZE: return "length above the configured bound";
    case SPSW__R_LENGTH: return "length does not match the bytes received";
    case SPSW__R_FIELDS: return "malformed payload";
    default: return "rejected";
    }
}

static void le16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void le32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}
static void le64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (uint8_t)(v >> (8 * i));
}
static uint16_t rd16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t rd64(const uint8_t *p)
{
    return (uint64_t)rd32(p) | ((uint64_t)rd32(p + 4) << 32);
}

void spsw__hdr_write(uint8_t out[SPSW__HDR_SIZE], const spsw__hdr_t *h)
{
    le32(out, h->magic);
    le16(out + 4, h->version);
    le16(out + 6, h->type);
    le32(out + 8, h->frame);
    le32(out + 12, (uint32_t)h->sender);
    le64(out + 16, h->length);
}

int spsw__hdr_parse(const void *buf, size_t n, size_t max_msg, spsw__hdr_t *h)
{
    const uint8_t *p = buf;
    memset(h, 0, sizeof *h);
    if (n < SPSW__HDR_SIZE) return SPSW__R_SHORT;
    h->magic = rd32(p);
    h->version = rd16(p + 4);
    h->type = rd16(p + 6);
    h->frame = rd32(p + 8);
    h->sender = (int32_t)rd32(p + 12);
    h->length = rd64(p + 16);
    if (h->magic != SPSW__MAGIC) return SPSW__R_MAGIC;
    if (h->version != SPSW_PROTOCOL_VERSION) return SPSW__R_VERSION;
    if (h->type < 1 || h->type > SPSW__MSG_TYPE_MAX) return SPSW__R_TYPE;
    if (h->length > (uint64_t)max_msg || h->length > (uint64_t)max_msg - SPSW__HDR_SIZE)
        return SPSW__R_OVERSIZE;
    if (h->length != (uint64_t)(n - SPSW__HDR_SIZE)) return SPSW__R_LENGTH;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- writer */
void spsw__wbuf_init(spsw__wbuf_t *w, const spsw_allocator_t *a)
{
    memset(w, 0, sizeof *w);
    w->alloc = a;
}

void spsw__wbuf_fixed(spsw__wbuf_t *w, void *mem, size_t cap)
{
    memset(w, 0, sizeof *w);
    w->p = mem;
    w->cap = cap;
    w->fixed = 1;
}

void spsw__wbuf_free(spsw__wbuf_t *w)
{
    if (!w->fixed) spsw__free(w->alloc, w->p);
    w->p = NULL;
    w->len = w->cap = 0;
}

static uint8_t *wbuf_room(spsw__wbuf_t *w, size_t n)
{
    if (w->err) return NULL;
    if (n > SIZE_MAX - w->len) { w->err = SPSW_ERANGE; return NULL; }
    if (w->len + n > w->cap) {
        if (w->fixed) { w->err = SPSW_ERANGE; return NULL; }
        size_t cap = w->cap ? w->cap : 256;
        while (cap < w->len + n) {
            if (cap > SIZE_MAX / 2) { w->err = SPSW_ERANGE; return NULL; }
            cap *= 2;
        }
        uint8_t *np = spsw__alloc(w->alloc, cap);
        if (!np) { w->err = SPSW_ENOMEM; return NULL; }
        if (w->p) memcpy(np, w->p, w->len);
        spsw__free(w->alloc, w->p);
        w->p = np;
        w->cap = cap;
    }
    uint8_t *r = w->p + w->len;
    w->len += n;
    return r;
}

void spsw__put_bytes(spsw__wbuf_t *w, const void *p, size_t n)
{
    uint8_t *d = wbuf_room(w, n);
    if (d && n) memcpy(d, p, n);
}
void spsw__put_u8(spsw__wbuf_t *w, uint8_t v) { spsw__put_bytes(w, &v, 1); }
void spsw__put_u16(spsw__wbuf_t *w, uint16_t v)
{
    uint8_t *d = wbuf_room(w, 2);
    if (d) le16(d, v);
}
void spsw__put_u32(spsw__wbuf_t *w, uint32_t v)
{
    uint8_t *d = wbuf_room(w, 4);
    if (d) le32(d, v);
}
void spsw__put_i32(spsw__wbuf_t *w, int32_t v) { spsw__put_u32(w, (uint32_t)v); }
void spsw__put_u64(spsw__wbuf_t *w, uint64_t v)
{
    uint8_t *d = wbuf_room(w, 8);
    if (d) le64(d, v);
}
void spsw__put_f32(spsw__wbuf_t *w, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4);
    spsw__put_u32(w, u);
}
void spsw__put_f64(spsw__wbuf_t *w, double v)
{
    uint64_t u;
    memcpy(&u, &v, 8);
    spsw__put_u64(w, u);
}
void spsw__put_str(spsw__wbuf_t *w, const char *s)
{
    size_t n = s ? strlen(s) : 0;
    if (n > SPSW__STR_MAX) { w->err = SPSW_ERANGE; return; }
    spsw__put_u16(w, (uint16_t)n);
    spsw__put_bytes(w, s, n);
}
void spsw__put_box(spsw__wbuf_t *w, const spsw_box_t *b)
{
    for (int i = 0; i < 3; i++) spsw__put_i32(w, b->lo[i]);
    for (int i = 0; i < 3; i++) spsw__put_i32(w, b->hi[i]);
}

void spsw__msg_begin(spsw__wbuf_t *w, int type, uint32_t frame, int32_t sender)
{
    spsw__hdr_t h = {SPSW__MAGIC, SPSW_PROTOCOL_VERSION, (uint16_t)type, frame, sender, 0};
    uint8_t *d = wbuf_room(w, SPSW__HDR_SIZE);
    if (d) spsw__hdr_write(d, &h);
}

void spsw__msg_finish(spsw__wbuf_t *w)
{
    if (w->err || w->len < SPSW__HDR_SIZE) return;
    le64(w->p + 16, (uint64_t)(w->len - SPSW__HDR_SIZE));
}

/* ---------------------------------------------------------------- reader */
void spsw__rbuf_init(spsw__rbuf_t *r, const void *p, size_t n)
{
    r->p = p;
    r->len = n;
    r->off = 0;
    r->err = 0;
}

const uint8_t *spsw__get_bytes(spsw__rbuf_t *r, size_t n)
{
    if (r->err || n > r->len - r->off) { r->err = 1; return NULL; }
    const uint8_t *p = r->p + r->off;
    r->off += n;
    return p;
}
uint8_t spsw__get_u8(spsw__rbuf_t *r)
{
    const uint8_t *p = spsw__get_bytes(r, 1);
    return p ? p[0] : 0;
}
uint16_t spsw__get_u16(spsw__rbuf_t *r)
{
    const uint8_t *p = spsw__get_bytes(r, 2);
    return p ? rd16(p) : 0;
}
uint32_t spsw__get_u32(spsw__rbuf_t *r)
{
    const uint8_t *p = spsw__get_bytes(r, 4);
    return p ? rd32(p) : 0;
}
int32_t spsw__get_i32(spsw__rbuf_t *r) { return (int32_t)spsw__get_u32(r); }
uint64_t spsw__get_u64(spsw__rbuf_t *r)
{
    const uint8_t *p = spsw__get_bytes(r, 8);
    return p ? rd64(p) : 0;
}
float spsw__get_f32(spsw__rbuf_t *r)
{
    uint32_t u = spsw__get_u32(r);
    float f;
    memcpy(&f, &u, 4);
    if (!isfinite(f)) { r->err = 1; return 0.0f; }
    return f;
}
double spsw__get_f64(spsw__rbuf_t *r)
{
    uint64_t u = spsw__get_u64(r);
    double d;
    memcpy(&d, &u, 8);
    if (!isfinite(d)) { r->err = 1; return 0.0; }
    return d;
}
void spsw__get_str(spsw__rbuf_t *r, char *out, size_t cap)
{
    uint16_t n = spsw__get_u16(r);
    out[0] = '\0';
    if (r->err) return;
    if (n > SPSW__STR_MAX || (size_t)n >= cap) { r->err = 1; return; }
    const uint8_t *p = spsw__get_bytes(r, n);
    if (!p) return;
    for (uint16_t i = 0; i < n; i++)
        if (p[i] < 0x20 || p[i] > 0x7e) { r->err = 1; return; } /* printable ASCII only */
    memcpy(out, p, n);
    out[n] = '\0';
}
void spsw__get_box(spsw__rbuf_t *r, spsw_box_t *b)
{
    for (int i = 0; i < 3; i++) b->lo[i] = spsw__get_i32(r);
    for (int i = 0; i < 3; i++) b->hi[i] = spsw__get_i32(r);
}
size_t spsw__remaining(const spsw__rbuf_t *r) { return r->err ? 0 : r->len - r->off; }

void spsw__floats_to_le(uint8_t *dst, const float *src, size_t n)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    memcpy(dst, src, n * sizeof(float));
#else
    for (size_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, &src[i], 4);
        le32(dst + 4 * i, u);
    }
#endif
}

void spsw__floats_from_le(float *dst, const uint8_t *src, size_t n)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    memcpy(dst, src, n * sizeof(float));
#else
    for (size_t i = 0; i < n; i++) {
        uint32_t u = rd32(src + 4 * i);
        memcpy(&dst[i], &u, 4);
    }
#endif
}

/* ---------------------------------------------------------------- messages */
void spsw__enc_register(spsw__wbuf_t *w, const spsw__msg_register_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_REGISTER, 0, SPSW__SENDER_NONE);
    spsw__put_u32(w, m->pid);
    spsw__put_str(w, m->host);
    spsw__put_str(w, m->endpoint);
    spsw__put_u32(w, m->flags);
    if (m->flags & SPSW__REG_INSITU) {
        spsw__put_box(w, &m->owned);
        spsw__put_box(w, &m->array);
        for (int i = 0; i < 3; i++) spsw__put_i32(w, m->domain[i]);
        for (int i = 0; i < 3; i++) spsw__put_f64(w, m->spacing[i]);
        spsw__put_u8(w, m->dtype);
    }
    if (m->flags & SPSW__REG_RANK) spsw__put_i32(w, m->user_rank);
    spsw__msg_finish(w);
}

static int box_ok(const spsw_box_t *b, const int32_t dom[3]);

int spsw__dec_register(const uint8_t *pl, size_t n, spsw__msg_register_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->pid = spsw__get_u32(&r);
    spsw__get_str(&r, m->host, sizeof m->host);
    spsw__get_str(&r, m->endpoint, sizeof m->endpoint);
    m->flags = spsw__get_u32(&r);
    if (r.err || (m->flags & ~(SPSW__REG_INSITU | SPSW__REG_RANK)) || m->endpoint[0] == '\0') return SPSW__R_FIELDS;
    if (m->flags & SPSW__REG_INSITU) {
        spsw__get_box(&r, &m->owned);
        spsw__get_box(&r, &m->array);
        for (int i = 0; i < 3; i++) m->domain[i] = spsw__get_i32(&r);
        for (int i = 0; i < 3; i++) m->spacing[i] = spsw__get_f64(&r);
        m->dtype = spsw__get_u8(&r);
        if (r.err || spsw_dtype_size((spsw_dtype_t)m->dtype) == 0) return SPSW__R_FIELDS;
        for (int i = 0; i < 3; i++) {
            if (m->domain[i] < 2 || m->domain[i] > (1 << 20) || !(m->spacing[i] > 0.0)) return SPSW__R_FIELDS;
            if (m->array.lo[i] > m->owned.lo[i] || m->array.hi[i] < m->owned.hi[i]) return SPSW__R_FIELDS;
        }
        if (!box_ok(&m->owned, m->domain) || !box_ok(&m->array, m->domain)) return SPSW__R_FIELDS;
    }
    m->user_rank = (m->flags & SPSW__REG_RANK) ? spsw__get_i32(&r) : -1;
    if (r.err || spsw__remaining(&r) != 0 || m->user_rank < -1 || (m->user_rank < 0 && (m->flags & SPSW__REG_RANK)))
        return SPSW__R_FIELDS;
    return SPSW__OK;
}

void spsw__enc_assign(spsw__wbuf_t *w, const spsw__msg_assign_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_ASSIGN, 0, SPSW__SENDER_SERVER);
    spsw__put_i32(w, m->index);
    spsw__put_i32(w, m->nnodes);
    for (int i = 0; i < 3; i++) spsw__put_i32(w, m->domain[i]);
    for (int i = 0; i < 3; i++) spsw__put_f64(w, m->spacing[i]);
    spsw__put_box(w, &m->owned);
    spsw__put_box(w, &m->ghost);
    spsw__put_u8(w, m->dtype);
    spsw__put_u64(w, m->block_bytes);
    spsw__put_i32(w, m->kdnodes);
    spsw__put_i32(w, m->leaf);
    spsw__put_i32(w, m->target);
    spsw__put_i32(w, m->target_kdnode);
    spsw__put_str(w, m->target_endpoint);
    spsw__put_u32(w, m->nmerge);
    for (uint32_t i = 0; i < m->nmerge && i < SPSW__MAX_MERGES; i++) {
        spsw__put_i32(w, m->merge[i].kdnode);
        spsw__put_i32(w, m->merge[i].child);
        spsw__put_i32(w, m->merge[i].from);
    }
    spsw__put_u64(w, m->session);
    spsw__put_box(w, &m->target_box);
    spsw__msg_finish(w);
}

static int box_ok(const spsw_box_t *b, const int32_t dom[3])
{
    for (int i = 0; i < 3; i++)
        if (b->lo[i] < 0 || b->hi[i] > dom[i] || b->lo[i] >= b->hi[i]) return 0;
    return 1;
}

int spsw__dec_assign(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_assign_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->index = spsw__get_i32(&r);
    m->nnodes = spsw__get_i32(&r);
    for (int i = 0; i < 3; i++) m->domain[i] = spsw__get_i32(&r);
    for (int i = 0; i < 3; i++) m->spacing[i] = spsw__get_f64(&r);
    spsw__get_box(&r, &m->owned);
    spsw__get_box(&r, &m->ghost);
    m->dtype = spsw__get_u8(&r);
    m->block_bytes = spsw__get_u64(&r);
    m->kdnodes = spsw__get_i32(&r);
    m->leaf = spsw__get_i32(&r);
    m->target = spsw__get_i32(&r);
    m->target_kdnode = spsw__get_i32(&r);
    spsw__get_str(&r, m->target_endpoint, sizeof m->target_endpoint);
    m->nmerge = spsw__get_u32(&r);
    if (r.err || m->nmerge > SPSW__MAX_MERGES) return SPSW__R_FIELDS;
    for (uint32_t i = 0; i < m->nmerge; i++) {
        m->merge[i].kdnode = spsw__get_i32(&r);
        m->merge[i].child = spsw__get_i32(&r);
        m->merge[i].from = spsw__get_i32(&r);
    }
    m->session = spsw__get_u64(&r);
    spsw__get_box(&r, &m->target_box);
    if (r.err || spsw__remaining(&r) != 0 || m->session == 0) return SPSW__R_FIELDS;
    if (m->nnodes < 1 || m->nnodes > lim->max_nodes || m->index < 0 || m->index >= m->nnodes)
        return SPSW__R_FIELDS;
    if (m->kdnodes != 2 * m->nnodes - 1 || m->leaf < 0 || m->leaf >= m->kdnodes) return SPSW__R_FIELDS;
    for (int i = 0; i < 3; i++) {
        if (m->domain[i] < 2 || m->domain[i] > (1 << 20)) return SPSW__R_FIELDS;
        if (!(m->spacing[i] > 0.0)) return SPSW__R_FIELDS;
    }
    if (!box_ok(&m->owned, m->domain) || !box_ok(&m->ghost, m->domain) || !box_ok(&m->target_box, m->domain))
        return SPSW__R_FIELDS;
    for (int i = 0; i < 3; i++)
        if (m->ghost.lo[i] > m->owned.lo[i] || m->ghost.hi[i] < m->owned.hi[i] ||
            m->target_box.lo[i] > m->owned.lo[i] || m->target_box.hi[i] < m->owned.hi[i])
            return SPSW__R_FIELDS;
    if (m->dtype == 0) { /* in situ: the node holds its block */
        if (m->block_bytes != 0) return SPSW__R_FIELDS;
    } else {
        size_t es = spsw_dtype_size((spsw_dtype_t)m->dtype);
        if (es == 0) return SPSW__R_FIELDS;
        uint64_t bytes = es;
        for (int i = 0; i < 3; i++) bytes *= (uint64_t)(m->ghost.hi[i] - m->ghost.lo[i]);
        if (bytes != m->block_bytes || bytes > (uint64_t)lim->max_volume_bytes) return SPSW__R_FIELDS;
    }
    if (m->target < -1 || m->target >= m->nnodes || m->target == m->index) return SPSW__R_FIELDS;
    if (m->target >= 0 && m->target_endpoint[0] == '\0') return SPSW__R_FIELDS;
    if (m->target_kdnode < 0 || m->target_kdnode >= m->kdnodes) return SPSW__R_FIELDS;
    for (uint32_t i = 0; i < m->nmerge; i++) {
        if (m->merge[i].kdnode < 0 || m->merge[i].kdnode >= m->kdnodes) return SPSW__R_FIELDS;
        if (m->merge[i].child < 0 || m->merge[i].child >= m->kdnodes) return SPSW__R_FIELDS;
        if (m->merge[i].from < 0 || m->merge[i].from >= m->nnodes || m->merge[i].from == m->index)
            return SPSW__R_FIELDS;
    }
    return SPSW__OK;
}

int spsw__dec_block(const uint8_t *pl, size_t n, uint64_t *offset, uint64_t *total,
                    const uint8_t **data, size_t *len)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    *offset = spsw__get_u64(&r);
    *total = spsw__get_u64(&r);
    if (r.err) return SPSW__R_FIELDS;
    *len = spsw__remaining(&r);
    *data = spsw__get_bytes(&r, *len);
    if (r.err || *len == 0 || *offset > *total || *len > *total - *offset) return SPSW__R_FIELDS;
    return SPSW__OK;
}

void spsw__enc_tf(spsw__wbuf_t *w, uint32_t serial, const spsw_tf_info_t *tf)
{
    spsw__msg_begin(w, SPSW__MSG_TF, 0, SPSW__SENDER_SERVER);
    spsw__put_u32(w, serial);
    spsw__put_i32(w, tf->entries);
    spsw__put_f64(w, tf->vmin);
    spsw__put_f64(w, tf->vmax);
    spsw__put_f64(w, tf->g_lo);
    spsw__put_f64(w, tf->g_hi);
    if (tf->entries > 0) {
        size_t nf = (size_t)tf->entries * 4;
        uint8_t *d = wbuf_room(w, nf * 4);
        if (d) spsw__floats_to_le(d, tf->table, nf);
    }
    spsw__msg_finish(w);
}

int spsw__dec_tf(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_tf_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->serial = spsw__get_u32(&r);
    m->entries = spsw__get_i32(&r);
    m->vmin = spsw__get_f64(&r);
    m->vmax = spsw__get_f64(&r);
    m->g_lo = spsw__get_f64(&r);
    m->g_hi = spsw__get_f64(&r);
    if (r.err || m->entries < 2 || m->entries > lim->max_tf_entries || !(m->vmax > m->vmin) ||
        m->g_lo < 0 || m->g_hi < m->g_lo)
        return SPSW__R_FIELDS;
    if (spsw__remaining(&r) != (size_t)m->entries * 16) return SPSW__R_FIELDS;
    m->table_le = spsw__get_bytes(&r, (size_t)m->entries * 16);
    for (int i = 0; i < m->entries * 4; i++) {
        uint32_t u = rd32(m->table_le + 4 * i);
        float f;
        memcpy(&f, &u, 4);
        if (!(f >= 0.0f && f <= 1.0f)) return SPSW__R_FIELDS;
    }
    return r.err ? SPSW__R_FIELDS : SPSW__OK;
}

void spsw__enc_frame(spsw__wbuf_t *w, uint32_t frame, const spsw__msg_frame_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_FRAME, frame, SPSW__SENDER_SERVER);
    spsw__put_u32(w, m->tf_serial);
    for (int i = 0; i < 16; i++) spsw__put_f64(w, m->cam.view[i]);
    spsw__put_u8(w, (uint8_t)m->cam.projection);
    spsw__put_f64(w, m->cam.fov_deg);
    spsw__put_f64(w, m->cam.ortho_height);
    spsw__put_i32(w, m->cam.width);
    spsw__put_i32(w, m->cam.height);
    spsw__put_f32(w, m->ert);
    spsw__put_u8(w, m->mode);
    spsw__put_u8(w, m->has_crop);
    for (int d = 0; d < 3; d++) spsw__put_i32(w, m->crop.lo[d]);
    for (int d = 0; d < 3; d++) spsw__put_i32(w, m->crop.hi[d]);
    spsw__put_u8(w, m->nclip);
    for (int i = 0; i < m->nclip && i < SPSW_MAX_CLIP_PLANES; i++)
        for (int c = 0; c < 4; c++) spsw__put_f64(w, m->clip[i][c]);
    spsw__put_u8(w, m->method);
    spsw__put_f32(w, m->step);
    spsw__put_u8(w, m->supersample);
    spsw__put_u8(w, m->compositing);
    const spsw_shading_t *s = &m->shading;
    spsw__put_i32(w, s->enabled);
    spsw__put_f32(w, s->ambient);
    spsw__put_f32(w, s->diffuse);
    spsw__put_f32(w, s->specular);
    spsw__put_f32(w, s->shininess);
    spsw__put_i32(w, s->n_lights);
    for (int l = 0; l < SPSW_MAX_LIGHTS; l++) {
        for (int i = 0; i < 3; i++) spsw__put_f32(w, s->light_dir[l][i]);
        for (int i = 0; i < 3; i++) spsw__put_f32(w, s->light_color[l][i]);
    }
    spsw__put_i32(w, m->kdnodes);
    spsw__put_bytes(w, m->front, (size_t)(m->kdnodes > 0 ? m->kdnodes : 0));
    spsw__msg_finish(w);
}

int spsw__dec_frame(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_frame_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->tf_serial = spsw__get_u32(&r);
    for (int i = 0; i < 16; i++) m->cam.view[i] = spsw__get_f64(&r);
    uint8_t proj = spsw__get_u8(&r);
    m->cam.fov_deg = spsw__get_f64(&r);
    m->cam.ortho_height = spsw__get_f64(&r);
    m->cam.width = spsw__get_i32(&r);
    m->cam.height = spsw__get_i32(&r);
    m->ert = spsw__get_f32(&r);
    m->mode = spsw__get_u8(&r);
    m->has_crop = spsw__get_u8(&r);
    for (int d = 0; d < 3; d++) m->crop.lo[d] = spsw__get_i32(&r);
    for (int d = 0; d < 3; d++) m->crop.hi[d] = spsw__get_i32(&r);
    m->nclip = spsw__get_u8(&r);
    if (r.err || m->has_crop > 1 || m->nclip > SPSW_MAX_CLIP_PLANES) return SPSW__R_FIELDS;
    for (int d = 0; d < 3; d++)
        if (m->has_crop && m->crop.lo[d] >= m->crop.hi[d]) return SPSW__R_FIELDS;
    for (int i = 0; i < m->nclip; i++) {
        for (int c = 0; c < 4; c++) {
            m->clip[i][c] = spsw__get_f64(&r);
            if (!isfinite(m->clip[i][c])) return SPSW__R_FIELDS;
        }
        if (m->clip[i][0] == 0 && m->clip[i][1] == 0 && m->clip[i][2] == 0) return SPSW__R_FIELDS;
    }
    m->method = spsw__get_u8(&r);
    m->step = spsw__get_f32(&r);
    if (r.err || m->method > SPSW_RAYCAST) return SPSW__R_FIELDS;
    if (m->method == SPSW_RAYCAST && !(m->step >= 0.01f && m->step <= 16.0f)) return SPSW__R_FIELDS;
    m->supersample = spsw__get_u8(&r);
    if (r.err || m->supersample < 1 || m->supersample > SPSW_MAX_SUPERSAMPLE) return SPSW__R_FIELDS;
    m->compositing = spsw__get_u8(&r);
    if (r.err || m->compositing > SPSW_COMPOSITING_SWAP) return SPSW__R_FIELDS;
    spsw_shading_t *s = &m->shading;
    s->enabled = spsw__get_i32(&r);
    s->ambient = spsw__get_f32(&r);
    s->diffuse = spsw__get_f32(&r);
    s->specular = spsw__get_f32(&r);
    s->shininess = spsw__get_f32(&r);
    s->n_lights = spsw__get_i32(&r);
    for (int l = 0; l < SPSW_MAX_LIGHTS; l++) {
        for (int i = 0; i < 3; i++) s->light_dir[l][i] = spsw__get_f32(&r);
        for (int i = 0; i < 3; i++) s->light_color[l][i] = spsw__get_f32(&r);
    }
    m->kdnodes = spsw__get_i32(&r);
    if (r.err || proj > 1 || m->mode >= SPSW_MODE_COUNT) return SPSW__R_FIELDS;
    m->cam.projection = (spsw_projection_t)proj;
    if (m->cam.width < 1 || m->cam.height < 1 || m->cam.width > lim->max_image_side ||
        m->cam.height > lim->max_image_side)
        return SPSW__R_FIELDS;
    if (!(m->ert > 0.0f && m->ert <= 1.0f)) return SPSW__R_FIELDS;
    if (s->n_lights < 0 || s->n_lights > SPSW_MAX_LIGHTS) return SPSW__R_FIELDS;
    if (m->kdnodes < 1 || m->kdnodes > SPSW__MAX_KDNODES || spsw__remaining(&r) != (size_t)m->kdnodes)
        return SPSW__R_FIELDS;
    m->front = spsw__get_bytes(&r, (size_t)m->kdnodes);
    if (r.err) return SPSW__R_FIELDS;
    for (int i = 0; i < m->kdnodes; i++)
        if (m->front[i] > 1) return SPSW__R_FIELDS;
    return SPSW__OK;
}

int spsw__image_msg_size(const spsw_rect_t *r, size_t *out)
{
    if (r->w < 0 || r->h < 0) return SPSW_EINVAL;
    const size_t bound = spsw_plane_sparse_bound(r->w, r->h);
    if ((r->w && r->h && bound == 0) || bound > SIZE_MAX - 64) return SPSW_ERANGE;
    *out = SPSW__HDR_SIZE + 28 + bound;
    return 0;
}

void spsw__enc_image(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode,
                     const spsw_plane_t *p)
{
    spsw__enc_image_tok(w, frame, sender, kdnode, 0, p);
}

/* IMAGE (version 3): kdnode, rect, token, then the pixels sparse-encoded
 * straight into the buffer (room for the bound, then the unused tail given
 * back), reading only the pixels inside `active` (NULL: all; the caller
 * vouches that the others are transparent: the bytes are the same).
 * SWAP_IMAGE the same with the stage in kdnode's place. */
static void enc_img(spsw__wbuf_t *w, int type, uint32_t frame, int32_t sender, int32_t first, uint64_t token,
                    const spsw_plane_t *p, const spsw_rect_t *active)
{
    int pw = (p->w > 0 && p->h > 0) ? p->w : 0, ph = pw ? p->h : 0;
    spsw__msg_begin(w, type, frame, sender);
    spsw__put_i32(w, first);
    spsw__put_i32(w, p->x);
    spsw__put_i32(w, p->y);
    spsw__put_i32(w, pw);
    spsw__put_i32(w, ph);
    spsw__put_u64(w, token);
    const size_t bound = spsw_plane_sparse_bound(pw, ph);
    if (pw && !bound) {
        if (!w->err) w->err = SPSW_ERANGE;
    } else if (bound) {
        uint8_t *d = wbuf_room(w, bound);
        if (d) {
            const spsw_plane_t q = {p->x, p->y, pw, ph, p->stride, p->rgba};
            size_t used = 0;
            if (spsw_plane_encode_sparse_active(&q, active, d, bound, &used) < 0) w->err = SPSW_ERANGE;
            else w->len -= bound - used;
        }
    }
    spsw__msg_finish(w);
}

void spsw__enc_image_tok(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode, uint64_t token,
                         const spsw_plane_t *p)
{
    enc_img(w, SPSW__MSG_IMAGE, frame, sender, kdnode, token, p, NULL);
}

void spsw__enc_image_act(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode, uint64_t token,
                         const spsw_plane_t *p, const spsw_rect_t *active)
{
    enc_img(w, SPSW__MSG_IMAGE, frame, sender, kdnode, token, p, active);
}

void spsw__enc_swap_image(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t stage, uint64_t token,
                          const spsw_plane_t *p)
{
    enc_img(w, SPSW__MSG_SWAP_IMAGE, frame, sender, stage, token, p, NULL);
}

void spsw__enc_swap_image_act(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t stage, uint64_t token,
                              const spsw_plane_t *p, const spsw_rect_t *active)
{
    enc_img(w, SPSW__MSG_SWAP_IMAGE, frame, sender, stage, token, p, active);
}

/* The fields after the first i32 (kdnode or stage): rect, token, encoding. */
static int dec_img_rest(spsw__rbuf_t r, const spsw_net_limits_t *lim, spsw__msg_image_t *m)
{
    m->rect.x = spsw__get_i32(&r);
    m->rect.y = spsw__get_i32(&r);
    m->rect.w = spsw__get_i32(&r);
    m->rect.h = spsw__get_i32(&r);
    m->token = spsw__get_u64(&r);
    if (r.err) return SPSW__R_FIELDS;
    if (m->rect.w < 0 || m->rect.h < 0 || m->rect.w > lim->max_image_side ||
        m->rect.h > lim->max_image_side || (m->rect.w == 0) != (m->rect.h == 0))
        return SPSW__R_FIELDS;
    /* a base-plane rect: not negative, its far corner an int (64-bit check) */
    if (m->rect.w > 0 &&
        (m->rect.x < 0 || m->rect.y < 0 || !spsw__rect_valid(m->rect.x, m->rect.y, m->rect.w, m->rect.h)))
        return SPSW__R_FIELDS;
    /* the encoding: no longer than the rect can take, and well formed (every
     * run inside its row, in order, the length exact) */
    const size_t len = spsw__remaining(&r);
    if (len > spsw_plane_sparse_bound(m->rect.w, m->rect.h)) return SPSW__R_FIELDS;
    m->enc = len ? spsw__get_bytes(&r, len) : NULL;
    m->enc_len = len;
    if (r.err || spsw_plane_sparse_check(&m->rect, m->enc, len, NULL) != 0) return SPSW__R_FIELDS;
    return SPSW__OK;
}

int spsw__dec_image(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_image_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->kdnode = spsw__get_i32(&r);
    if (r.err || m->kdnode < 0 || m->kdnode >= SPSW__MAX_KDNODES) return SPSW__R_FIELDS;
    return dec_img_rest(r, lim, m);
}

int spsw__dec_swap_image(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_image_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    memset(m, 0, sizeof *m);
    m->kdnode = spsw__get_i32(&r);
    if (r.err || (m->kdnode != SPSW__SWAP_PIECE && (m->kdnode < SPSW__SWAP_FOLD || m->kdnode >= SPSW__SWAP_MAX_ROUNDS)))
        return SPSW__R_FIELDS;
    return dec_img_rest(r, lim, m);
}

void spsw__enc_simple(spsw__wbuf_t *w, int type, uint32_t frame, int32_t sender)
{
    spsw__msg_begin(w, type, frame, sender);
    spsw__msg_finish(w);
}

int spsw__dec_empty(const uint8_t *pl, size_t n)
{
    (void)pl;
    return n == 0 ? SPSW__OK : SPSW__R_FIELDS;
}

void spsw__enc_done(spsw__wbuf_t *w, uint32_t frame, int32_t sender, double render_ms, double merge_ms)
{
    spsw__msg_begin(w, SPSW__MSG_DONE, frame, sender);
    spsw__put_f64(w, render_ms);
    spsw__put_f64(w, merge_ms);
    spsw__msg_finish(w);
}

int spsw__dec_done(const uint8_t *pl, size_t n, double *render_ms, double *merge_ms)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    *render_ms = spsw__get_f64(&r);
    *merge_ms = spsw__get_f64(&r);
    if (r.err || spsw__remaining(&r) != 0) return SPSW__R_FIELDS;
    return SPSW__OK;
}

void spsw__enc_error(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t code, const char *msg)
{
    char buf[SPSW__STR_MAX + 1];
    size_t k = 0;
    for (const char *s = msg ? msg : ""; *s && k < SPSW__STR_MAX; s++)
        buf[k++] = (*s >= 0x20 && *s <= 0x7e) ? *s : '?';
    buf[k] = '\0';
    spsw__msg_begin(w, SPSW__MSG_ERROR, frame, sender);
    spsw__put_i32(w, code);
    spsw__put_str(w, buf);
    spsw__msg_finish(w);
}

int spsw__dec_error(const uint8_t *pl, size_t n, int32_t *code, char *msg, size_t cap)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    *code = spsw__get_i32(&r);
    spsw__get_str(&r, msg, cap);
    if (r.err || spsw__remaining(&r) != 0 || *code >= 0 || *code < -1000) return SPSW__R_FIELDS;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- in situ: STEP, AT_STEP */
void spsw__enc_step(spsw__wbuf_t *w, uint32_t frame, int32_t sender, const spsw__msg_step_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_STEP, frame, sender);
    spsw__put_u64(w, m->step);
    spsw__put_u32(w, m->every);
    spsw__put_u32(w, m->flags);
    spsw__put_f64(w, m->t_ms);
    spsw__put_f64(w, m->vmin);
    spsw__put_f64(w, m->vmax);
    spsw__msg_finish(w);
}

int spsw__dec_step(const uint8_t *pl, size_t n, spsw__msg_step_t *m)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    m->step = spsw__get_u64(&r);
    m->every = spsw__get_u32(&r);
    m->flags = spsw__get_u32(&r);
    m->t_ms = spsw__get_f64(&r);
    m->vmin = spsw__get_f64(&r);
    m->vmax = spsw__get_f64(&r);
    if (r.err || spsw__remaining(&r) != 0 || m->every < 1 || (m->flags & ~(uint32_t)SPSW__STEPF_ALL) ||
        ((m->flags & SPSW__STEPF_RANGE) && !(m->vmin <= m->vmax)))
        return SPSW__R_FIELDS;
    return SPSW__OK;
}

void spsw__enc_at_step(spsw__wbuf_t *w, uint32_t frame, uint64_t step)
{
    spsw__msg_begin(w, SPSW__MSG_AT_STEP, frame, SPSW__SENDER_SERVER);
    spsw__put_u64(w, step);
    spsw__msg_finish(w);
}

int spsw__dec_at_step(const uint8_t *pl, size_t n, uint64_t *step)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    *step = spsw__get_u64(&r);
    return r.err || spsw__remaining(&r) != 0 ? SPSW__R_FIELDS : SPSW__OK;
}

/* ---------------------------------------------------------------- RETARGET (a replaced node) */
static int endpoint_ok(const char *e)
{
    return strncmp(e, "tcp://", 6) == 0 || strncmp(e, "ipc://", 6) == 0 || strncmp(e, "inproc://", 9) == 0;
}

void spsw__enc_retarget(spsw__wbuf_t *w, uint32_t frame, const spsw__msg_retarget_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_RETARGET, frame, SPSW__SENDER_SERVER);
    spsw__put_i32(w, m->target);
    spsw__put_i32(w, m->target_kdnode);
    spsw__put_str(w, m->endpoint);
    spsw__put_u64(w, m->session);
    spsw__msg_finish(w);
}

int spsw__dec_retarget(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_retarget_t *m)
{
    spsw__rbuf_t r;
    memset(m, 0, sizeof *m);
    spsw__rbuf_init(&r, pl, n);
    m->target = spsw__get_i32(&r);
    m->target_kdnode = spsw__get_i32(&r);
    spsw__get_str(&r, m->endpoint, sizeof m->endpoint);
    m->session = spsw__get_u64(&r);
    if (r.err || spsw__remaining(&r) != 0) return SPSW__R_FIELDS;
    if (m->target < 0 || m->target >= lim->max_nodes) return SPSW__R_FIELDS;
    if (m->target_kdnode < 1 || m->target_kdnode >= SPSW__MAX_KDNODES) return SPSW__R_FIELDS;
    if (!endpoint_ok(m->endpoint) || m->session == 0) return SPSW__R_FIELDS;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- SWAP_PLAN (binary swap) */
void spsw__enc_swap_plan(spsw__wbuf_t *w, const spsw__msg_swap_plan_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_SWAP_PLAN, 0, SPSW__SENDER_SERVER);
    spsw__put_u64(w, m->session);
    spsw__put_i32(w, m->fold_to);
    spsw__put_i32(w, m->fold_from);
    spsw__put_i32(w, m->fold_kdnode);
    spsw__put_box(w, &m->whole);
    spsw__put_str(w, m->fold_endpoint);
    spsw__put_u32(w, m->nrounds);
    for (uint32_t i = 0; i < m->nrounds && i < SPSW__SWAP_MAX_ROUNDS; i++) {
        spsw__put_i32(w, m->round[i].kdnode);
        spsw__put_i32(w, m->round[i].partner);
        spsw__put_u8(w, m->round[i].keep);
        spsw__put_str(w, m->round[i].endpoint);
    }
    spsw__msg_finish(w);
}

int spsw__dec_swap_plan(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_swap_plan_t *m)
{
    spsw__rbuf_t r;
    memset(m, 0, sizeof *m);
    spsw__rbuf_init(&r, pl, n);
    m->session = spsw__get_u64(&r);
    m->fold_to = spsw__get_i32(&r);
    m->fold_from = spsw__get_i32(&r);
    m->fold_kdnode = spsw__get_i32(&r);
    spsw__get_box(&r, &m->whole);
    spsw__get_str(&r, m->fold_endpoint, sizeof m->fold_endpoint);
    m->nrounds = spsw__get_u32(&r);
    if (r.err || m->session == 0 || m->nrounds > SPSW__SWAP_MAX_ROUNDS) return SPSW__R_FIELDS;
    for (uint32_t i = 0; i < m->nrounds; i++) {
        m->round[i].kdnode = spsw__get_i32(&r);
        m->round[i].partner = spsw__get_i32(&r);
        m->round[i].keep = spsw__get_u8(&r);
        spsw__get_str(&r, m->round[i].endpoint, sizeof m->round[i].endpoint);
        if (r.err) return SPSW__R_FIELDS;
        if (m->round[i].kdnode < 0 || m->round[i].kdnode >= SPSW__MAX_KDNODES || m->round[i].partner < 0 ||
            m->round[i].partner >= lim->max_nodes || m->round[i].keep > 1 || !endpoint_ok(m->round[i].endpoint))
            return SPSW__R_FIELDS;
    }
    if (r.err || spsw__remaining(&r) != 0) return SPSW__R_FIELDS;
    if (m->fold_to < -1 || m->fold_to >= lim->max_nodes || m->fold_from < -1 || m->fold_from >= lim->max_nodes)
        return SPSW__R_FIELDS;
    if (m->fold_to >= 0 && m->fold_from >= 0) return SPSW__R_FIELDS;
    if ((m->fold_kdnode >= 0) != (m->fold_to >= 0 || m->fold_from >= 0) || m->fold_kdnode < -1 ||
        m->fold_kdnode >= SPSW__MAX_KDNODES)
        return SPSW__R_FIELDS;
    if (m->fold_to >= 0 ? (m->nrounds != 0 || !endpoint_ok(m->fold_endpoint)) : m->fold_endpoint[0] != '\0')
        return SPSW__R_FIELDS;
    for (int i = 0; i < 3; i++)
        if (m->whole.lo[i] < 0 || m->whole.lo[i] >= m->whole.hi[i] || m->whole.hi[i] > (1 << 20))
            return SPSW__R_FIELDS;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- PARTIAL (in situ, a rank gone) */
void spsw__enc_partial(spsw__wbuf_t *w, uint32_t frame, uint64_t session, uint32_t gone)
{
    spsw__msg_begin(w, SPSW__MSG_PARTIAL, frame, SPSW__SENDER_SERVER);
    spsw__put_u64(w, session);
    spsw__put_u32(w, gone);
    spsw__msg_finish(w);
}

int spsw__dec_partial(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, uint64_t *session, uint32_t *gone)
{
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    *session = spsw__get_u64(&r);
    *gone = spsw__get_u32(&r);
    if (r.err || spsw__remaining(&r) != 0) return SPSW__R_FIELDS;
    if (*session == 0 || *gone < 1 || *gone >= (uint32_t)lim->max_nodes) return SPSW__R_FIELDS;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- LOAD (nodes read their boxes) */
void spsw__enc_load(spsw__wbuf_t *w, const spsw__msg_load_t *m)
{
    size_t len = strnlen(m->path, sizeof m->path);
    spsw__msg_begin(w, SPSW__MSG_LOAD, 0, SPSW__SENDER_SERVER);
    spsw__put_u64(w, m->session);
    spsw__put_u32(w, m->flags);
    for (int i = 0; i < 3; i++) spsw__put_i32(w, m->dims[i]);
    spsw__put_u8(w, m->dtype);
    spsw__put_u8(w, m->big_endian);
    spsw__put_u64(w, m->header_bytes);
    if (len == 0 || len > SPSW__PATH_MAX) {
        if (!w->err) w->err = SPSW_ERANGE;
        return;
    }
    spsw__put_u16(w, (uint16_t)len);
    spsw__put_bytes(w, m->path, len);
    spsw__msg_finish(w);
}

int spsw__dec_load(const uint8_t *pl, size_t n, spsw__msg_load_t *m)
{
    spsw__rbuf_t r;
    memset(m, 0, sizeof *m);
    spsw__rbuf_init(&r, pl, n);
    m->session = spsw__get_u64(&r);
    m->flags = spsw__get_u32(&r);
    for (int i = 0; i < 3; i++) m->dims[i] = spsw__get_i32(&r);
    m->dtype = spsw__get_u8(&r);
    m->big_endian = spsw__get_u8(&r);
    m->header_bytes = spsw__get_u64(&r);
    uint16_t len = spsw__get_u16(&r);
    const uint8_t *p = r.err ? NULL : spsw__get_bytes(&r, len);
    if (r.err || !p || spsw__remaining(&r) != 0) return SPSW__R_FIELDS;
    if (m->session == 0 || (m->flags & ~SPSW__LOAD_FALLBACK) != 0 || m->big_endian > 1) return SPSW__R_FIELDS;
    if (m->header_bytes > ((uint64_t)1 << 48)) return SPSW__R_FIELDS;
    if (len == 0 || len > SPSW__PATH_MAX || memchr(p, 0, len)) return SPSW__R_FIELDS;
    int raw = m->dtype != 0;
    if (raw && spsw_dtype_size((spsw_dtype_t)m->dtype) == 0) return SPSW__R_FIELDS;
    for (int i = 0; i < 3; i++) {
        if (raw && (m->dims[i] < 2 || m->dims[i] > 65536)) return SPSW__R_FIELDS;
        if (!raw && m->dims[i] != 0) return SPSW__R_FIELDS;
    }
    if (!raw && (m->big_endian || m->header_bytes)) return SPSW__R_FIELDS;
    memcpy(m->path, p, len);
    m->path[len] = 0;
    return SPSW__OK;
}

/* ---------------------------------------------------------------- HALO_PLAN, HALO (in-situ halo exchange) */
#define HALO_COORD_MAX (1 << 30)
static int halo_box_ok(const spsw_box_t *b)
{
    for (int i = 0; i < 3; i++)
        if (b->lo[i] < 0 || b->lo[i] >= b->hi[i] || b->hi[i] > HALO_COORD_MAX) return 0;
    return 1;
}

static void put_halo_ents(spsw__wbuf_t *w, const spsw__halo_ent_t *e, uint32_t n)
{
    spsw__put_u32(w, n);
    for (uint32_t i = 0; i < n && i < SPSW__HALO_MAX_SLABS; i++) {
        spsw__put_box(w, &e[i].box);
        spsw__put_i32(w, e[i].peer);
    }
}

void spsw__enc_halo_plan(spsw__wbuf_t *w, const spsw__msg_halo_plan_t *m)
{
    if (m->npeer > SPSW__HALO_MAX_PEERS || m->nrecv > SPSW__HALO_MAX_SLABS || m->nsend > SPSW__HALO_MAX_SLABS) {
        if (!w->err) w->err = SPSW_ERANGE;
        return;
    }
    spsw__msg_begin(w, SPSW__MSG_HALO_PLAN, 0, SPSW__SENDER_SERVER);
    spsw__put_u64(w, m->session);
    spsw__put_u32(w, m->npeer);
    for (uint32_t i = 0; i < m->npeer; i++) {
        spsw__put_i32(w, m->peer[i].index);
        spsw__put_i32(w, m->peer[i].user_rank);
        spsw__put_str(w, m->peer[i].endpoint);
    }
    put_halo_ents(w, m->recv, m->nrecv);
    put_halo_ents(w, m->send, m->nsend);
    spsw__msg_finish(w);
}

/* n entries naming peers of the table; 0 or SPSW__R_FIELDS. */
static int get_halo_ents(spsw__rbuf_t *r, const spsw__msg_halo_plan_t *m, spsw__halo_ent_t *e, uint32_t *n)
{
    *n = spsw__get_u32(r);
    if (r->err || *n > SPSW__HALO_MAX_SLABS) return SPSW__R_FIELDS;
    for (uint32_t i = 0; i < *n; i++) {
        spsw__get_box(r, &e[i].box);
        e[i].peer = spsw__get_i32(r);
        if (r->err || !halo_box_ok(&e[i].box)) return SPSW__R_FIELDS;
        int known = 0;
        for (uint32_t j = 0; j < m->npeer; j++) known |= m->peer[j].index == e[i].peer;
        if (!known) return SPSW__R_FIELDS;
    }
    return SPSW__OK;
}

int spsw__dec_halo_plan(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_halo_plan_t *m)
{
    memset(m, 0, sizeof *m); /* all fields 0 whatever is refused */
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    m->session = spsw__get_u64(&r);
    m->npeer = spsw__get_u32(&r);
    if (r.err || m->session == 0 || m->npeer < 1 || m->npeer > SPSW__HALO_MAX_PEERS) return SPSW__R_FIELDS;
    for (uint32_t i = 0; i < m->npeer; i++) {
        spsw__halo_peer_t *p = &m->peer[i];
        p->index = spsw__get_i32(&r);
        p->user_rank = spsw__get_i32(&r);
        spsw__get_str(&r, p->endpoint, sizeof p->endpoint);
        if (r.err || p->index < 0 || p->index >= lim->max_nodes || p->user_rank < -1 || !endpoint_ok(p->endpoint))
            return SPSW__R_FIELDS;
        for (uint32_t j = 0; j < i; j++)
            if (m->peer[j].index == p->index) return SPSW__R_FIELDS;
    }
    if (get_halo_ents(&r, m, m->recv, &m->nrecv) || get_halo_ents(&r, m, m->send, &m->nsend)) return SPSW__R_FIELDS;
    if (spsw__remaining(&r) != 0 || m->nrecv + m->nsend == 0) return SPSW__R_FIELDS;
    return SPSW__OK;
}

int spsw__dec_halo(const uint8_t *pl, size_t n, spsw__msg_halo_t *m)
{
    memset(m, 0, sizeof *m); /* all fields 0 whatever is refused */
    spsw__rbuf_t r;
    spsw__rbuf_init(&r, pl, n);
    m->session = spsw__get_u64(&r);
    m->step = spsw__get_u64(&r);
    spsw__get_box(&r, &m->box);
    m->dtype = spsw__get_u8(&r);
    if (r.err || m->session == 0 || !halo_box_ok(&m->box)) return SPSW__R_FIELDS;
    const size_t ds = spsw_dtype_size((spsw_dtype_t)m->dtype);
    if (ds == 0) return SPSW__R_FIELDS;
    /* voxels x size against the bytes that came, without overflow */
    size_t left = spsw__remaining(&r) / ds;
    if (spsw__remaining(&r) % ds != 0) return SPSW__R_FIELDS;
    for (int i = 0; i < 3; i++) {
        const size_t e = (size_t)(m->box.hi[i] - m->box.lo[i]);
        if (left % e != 0) return SPSW__R_FIELDS;
        left /= e;
    }
    if (left != 1) return SPSW__R_FIELDS;
    m->len = spsw__remaining(&r);
    m->data = m->len ? spsw__get_bytes(&r, m->len) : NULL;
    return m->data ? SPSW__OK : SPSW__R_FIELDS;
}

void spsw__enc_halo(spsw__wbuf_t *w, uint32_t frame, int32_t sender, const spsw__msg_halo_t *m)
{
    spsw__msg_begin(w, SPSW__MSG_HALO, frame, sender);
    spsw__put_u64(w, m->session);
    spsw__put_u64(w, m->step);
    spsw__put_box(w, &m->box);
    spsw__put_u8(w, m->dtype);
    spsw__put_bytes(w, m->data, m->len);
    spsw__msg_finish(w);
}
