/* libFuzzer targets of the wire codec (lib/net/proto.c), one per decoder,
 * chosen at compile time with -DFUZZ_MSG=<name>:
 *   msg       a whole message: spsw__hdr_parse, then the decoder its type
 *             names (the way net.c dispatches)
 *   register assign block tf frame image done error retarget partial load
 *   halo_plan halo swap_plan swap_image
 *             the payload of one message type
 * Oracle: a payload a decoder accepts re-encodes (spsw__enc_*) to a
 * message whose header parses and whose payload decodes to the same
 * fields and is byte-identical to the input (the codec is canonical).
 * IMAGE also goes through spsw_plane_merge into a fixed plane (the core's
 * own rect checks must refuse what does not fit, never write outside). */
#include "fuzz.h"

#include "proto.h"
#include "spsw_net.h"

#define MSG_register 1
#define MSG_assign 2
#define MSG_block 3
#define MSG_tf 5
#define MSG_frame 6
#define MSG_image 7
#define MSG_done 9
#define MSG_error 10
#define MSG_retarget 15
#define MSG_partial 16
#define MSG_load 17
#define MSG_halo_plan 18
#define MSG_halo 19
#define MSG_swap_plan 20
#define MSG_swap_image 21
#define MSG_msg 100
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define WHICH CAT(MSG_, FUZZ_MSG)

static spsw_net_limits_t lim = {(size_t)256 << 20, (size_t)2 << 30, (size_t)1 << 20, 16384, 1024, 65536, 16};

/* w holds one whole message: parse its header, return its payload. */
static const uint8_t *reparse(const spsw__wbuf_t *w, int type, size_t *n)
{
    spsw__hdr_t h;
    FUZZ_CHECK(w->err == 0);
    FUZZ_CHECK(spsw__hdr_parse(w->p, w->len, lim.max_msg_bytes, &h) == SPSW__OK);
    FUZZ_CHECK(h.type == type);
    *n = w->len - SPSW__HDR_SIZE;
    return w->p + SPSW__HDR_SIZE;
}

static void same_bytes(const uint8_t *a, size_t na, const uint8_t *b, size_t nb)
{
    FUZZ_CHECK(na == nb);
    FUZZ_CHECK(na == 0 || memcmp(a, b, na) == 0);
}

static void rt_register(const uint8_t *d, size_t n)
{
    spsw__msg_register_t m, m2;
    if (spsw__dec_register(d, n, &m) != SPSW__OK) return;
    FUZZ_CHECK(m.endpoint[0] != 0 && strlen(m.host) < sizeof m.host);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_REGISTER, &n2);
    FUZZ_CHECK(spsw__dec_register(p2, n2, &m2) == SPSW__OK);
    FUZZ_CHECK(memcmp(&m, &m2, sizeof m) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

static void rt_assign(const uint8_t *d, size_t n)
{
    spsw__msg_assign_t m, m2;
    if (spsw__dec_assign(d, n, &lim, &m) != SPSW__OK) return;
    FUZZ_CHECK(m.nnodes >= 1 && m.index >= 0 && m.index < m.nnodes && m.nmerge <= SPSW__MAX_MERGES);
    for (int i = 0; i < 3; i++) {
        FUZZ_CHECK(m.ghost.lo[i] >= 0 && m.ghost.hi[i] <= m.domain[i] && m.ghost.lo[i] < m.ghost.hi[i]);
        FUZZ_CHECK(isfinite(m.spacing[i]) && m.spacing[i] > 0);
    }
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_assign(&w, &m);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_ASSIGN, &n2);
    FUZZ_CHECK(spsw__dec_assign(p2, n2, &lim, &m2) == SPSW__OK);
    FUZZ_CHECK(memcmp(&m, &m2, sizeof m) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

static void rt_block(const uint8_t *d, size_t n)
{
    uint64_t off, total;
    const uint8_t *data;
    size_t len;
    if (spsw__dec_block(d, n, &off, &total, &data, &len) != SPSW__OK) return;
    FUZZ_CHECK(len > 0 && off <= total && len <= total - off);
    FUZZ_CHECK(data >= d && data + len == d + n);
}

static void rt_tf(const uint8_t *d, size_t n)
{
    spsw__msg_tf_t m, m2;
    if (spsw__dec_tf(d, n, &lim, &m) != SPSW__OK) return;
    FUZZ_CHECK(m.entries >= 2 && m.entries <= lim.max_tf_entries && m.vmax > m.vmin);
    float *tab = malloc((size_t)m.entries * 16);
    FUZZ_CHECK(tab != NULL);
    spsw__floats_from_le(tab, m.table_le, (size_t)m.entries * 4);
    /* what a node does with it: the core must accept it or refuse it cleanly,
     * and an accepted one is finite */
    spsw_tf_t *tf = NULL;
    int rc = spsw_tf_create(&tf, m.entries, m.vmin, m.vmax, NULL);
    if (rc == 0) {
        FUZZ_CHECK(spsw_tf_set_table(tf, tab, m.entries) == 0);
        if (m.g_lo != 0 || m.g_hi != 0) (void)spsw_tf_set_gradient_ramp(tf, m.g_lo, m.g_hi);
        spsw_tf_info_t in;
        FUZZ_CHECK(spsw_tf_get_info(tf, &in) == 0);
        FUZZ_CHECK(isfinite(in.vmax - in.vmin));
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, NULL);
        in.g_lo = m.g_lo;
        in.g_hi = m.g_hi;
        spsw__enc_tf(&w, m.serial, &in);
        size_t n2;
        const uint8_t *p2 = reparse(&w, SPSW__MSG_TF, &n2);
        FUZZ_CHECK(spsw__dec_tf(p2, n2, &lim, &m2) == SPSW__OK);
        FUZZ_CHECK(m2.serial == m.serial && m2.entries == m.entries && m2.vmin == m.vmin &&
                   m2.vmax == m.vmax && m2.g_lo == m.g_lo && m2.g_hi == m.g_hi);
        same_bytes(d, n, p2, n2);
        spsw__wbuf_free(&w);
        spsw_tf_destroy(tf);
    } else {
        FUZZ_CHECK(rc == SPSW_ERANGE || rc == SPSW_EINVAL);
    }
    free(tab);
}

static void rt_frame(const uint8_t *d, size_t n)
{
    spsw__msg_frame_t m, m2;
    if (spsw__dec_frame(d, n, &lim, &m) != SPSW__OK) return;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_frame(&w, 7, &m);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_FRAME, &n2);
    FUZZ_CHECK(spsw__dec_frame(p2, n2, &lim, &m2) == SPSW__OK);
    FUZZ_CHECK(memcmp(&m.cam, &m2.cam, sizeof m.cam) == 0);
    FUZZ_CHECK(memcmp(&m.shading, &m2.shading, sizeof m.shading) == 0);
    FUZZ_CHECK(m.kdnodes == m2.kdnodes && m.ert == m2.ert && m.tf_serial == m2.tf_serial);
    same_bytes(m.front, (size_t)m.kdnodes, m2.front, (size_t)m2.kdnodes);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

typedef void (*img_enc_fn)(spsw__wbuf_t *, uint32_t, int32_t, int32_t, uint64_t, const spsw_plane_t *);
typedef int (*img_dec_fn)(const uint8_t *, size_t, const spsw_net_limits_t *, spsw__msg_image_t *);
typedef void (*img_enc_act_fn)(spsw__wbuf_t *, uint32_t, int32_t, int32_t, uint64_t, const spsw_plane_t *,
                               const spsw_rect_t *);

/* The oracle IMAGE and SWAP_IMAGE share: the checked encoding of m (n
 * payload bytes) merges into a cleared plane over its rect (*src, its
 * pixels the caller's to free); re-encoded (enc, message type) it decodes
 * (dec) to the same stage, rect and token, no longer, and to the same
 * pixels (a non-canonical encoding, e.g. a run of zero pixels, may shrink);
 * encoded reading only the merge's extent (enca) it is the same message. */
static void image_round_trip(const spsw__msg_image_t *m, size_t n, int type, img_enc_fn enc, img_enc_act_fn enca,
                             img_dec_fn dec, spsw_plane_t *src)
{
    memset(src, 0, sizeof *src);
    src->x = m->rect.x;
    src->y = m->rect.y;
    src->w = m->rect.w;
    src->h = m->rect.h;
    src->stride = 4 * (size_t)m->rect.w;
    size_t np = (size_t)m->rect.w * (size_t)m->rect.h * 4;
    src->rgba = calloc(np ? np : 1, sizeof(float));
    FUZZ_CHECK(src->rgba != NULL);
    spsw_rect_t ext;
    FUZZ_CHECK(spsw_plane_merge_sparse_extent(src, &m->rect, m->enc, m->enc_len, 0, SPSW_MODE_COMPOSITE, &ext) == 0);
    spsw__wbuf_t w, wa;
    spsw__wbuf_init(&w, NULL);
    spsw__wbuf_init(&wa, NULL);
    enc(&w, 3, 1, m->kdnode, m->token, src);
    enca(&wa, 3, 1, m->kdnode, m->token, src, &ext);
    FUZZ_CHECK(w.err == wa.err && w.len == wa.len && (!w.len || memcmp(w.p, wa.p, w.len) == 0));
    spsw__wbuf_free(&wa);
    size_t n2;
    const uint8_t *p2 = reparse(&w, type, &n2);
    spsw__msg_image_t m2;
    FUZZ_CHECK(dec(p2, n2, &lim, &m2) == SPSW__OK);
    FUZZ_CHECK(m2.kdnode == m->kdnode && memcmp(&m2.rect, &m->rect, sizeof m->rect) == 0 && m2.token == m->token);
    FUZZ_CHECK(n2 <= n);
    float *again = calloc(np ? np : 1, sizeof(float));
    FUZZ_CHECK(again != NULL);
    spsw_plane_t ag = *src;
    ag.rgba = again;
    FUZZ_CHECK(spsw_plane_merge_sparse(&ag, &m->rect, m2.enc, m2.enc_len, 0, SPSW_MODE_COMPOSITE) == 0);
    for (size_t i = 0; i < np; i++)
        FUZZ_CHECK(again[i] == src->rgba[i] || (again[i] != again[i] && src->rgba[i] != src->rgba[i]));
    free(again);
    spsw__wbuf_free(&w);
}

static void rt_image(const uint8_t *d, size_t n)
{
    spsw__msg_image_t m;
    if (spsw__dec_image(d, n, &lim, &m) != SPSW__OK) return;
    spsw_plane_t src;
    image_round_trip(&m, n, SPSW__MSG_IMAGE, spsw__enc_image_tok, spsw__enc_image_act, spsw__dec_image, &src);
    /* into a 64 x 64 plane at (-8, 16): merge succeeds exactly when the
     * rect fits (64-bit arithmetic here), else it is refused */
    spsw_plane_t dst;
    const spsw_rect_t dr = {-8, 16, 64, 64};
    FUZZ_CHECK(spsw_plane_alloc(&dst, &dr, NULL) == 0);
    int fits = m.rect.w == 0 ||
               ((int64_t)m.rect.x >= dr.x && (int64_t)m.rect.y >= dr.y &&
                (int64_t)m.rect.x + m.rect.w <= (int64_t)dr.x + dr.w &&
                (int64_t)m.rect.y + m.rect.h <= (int64_t)dr.y + dr.h);
    int rc = spsw_plane_merge(&dst, &src, m.kdnode & 1);
    if (fits) FUZZ_CHECK(rc == 0);
    else FUZZ_CHECK(rc == SPSW_ERANGE || rc == SPSW_EINVAL);
    spsw_plane_free(&dst, NULL);
    free(src.rgba);
}

static void rt_done(const uint8_t *d, size_t n)
{
    double a, b, a2, b2;
    if (spsw__dec_done(d, n, &a, &b) != SPSW__OK) return;
    FUZZ_CHECK(isfinite(a) && isfinite(b));
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_done(&w, 1, 0, a, b);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_DONE, &n2);
    FUZZ_CHECK(spsw__dec_done(p2, n2, &a2, &b2) == SPSW__OK);
    FUZZ_CHECK(memcmp(&a, &a2, sizeof a) == 0 && memcmp(&b, &b2, sizeof b) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

static void rt_error(const uint8_t *d, size_t n)
{
    int32_t code, code2;
    char msg[SPSW__STR_MAX + 1], msg2[SPSW__STR_MAX + 1];
    if (spsw__dec_error(d, n, &code, msg, sizeof msg) != SPSW__OK) return;
    FUZZ_CHECK(code < 0 && strlen(msg) <= SPSW__STR_MAX);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_error(&w, 1, 0, code, msg);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_ERROR, &n2);
    FUZZ_CHECK(spsw__dec_error(p2, n2, &code2, msg2, sizeof msg2) == SPSW__OK);
    FUZZ_CHECK(code == code2 && strcmp(msg, msg2) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

/* RETARGET (a replaced node's new endpoint): bounded fields, canonical. */
static void rt_retarget(const uint8_t *d, size_t n)
{
    spsw__msg_retarget_t m, m2;
    if (spsw__dec_retarget(d, n, &lim, &m) != SPSW__OK) return;
    FUZZ_CHECK(m.target >= 0 && m.target < lim.max_nodes);
    FUZZ_CHECK(m.target_kdnode >= 1 && m.target_kdnode < SPSW__MAX_KDNODES && m.session != 0);
    FUZZ_CHECK(strncmp(m.endpoint, "tcp://", 6) == 0 || strncmp(m.endpoint, "ipc://", 6) == 0 ||
               strncmp(m.endpoint, "inproc://", 9) == 0);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_retarget(&w, 0, &m);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_RETARGET, &n2);
    FUZZ_CHECK(spsw__dec_retarget(p2, n2, &lim, &m2) == SPSW__OK);
    FUZZ_CHECK(memcmp(&m, &m2, sizeof m) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

/* PARTIAL (in situ, a rank gone): bounded, canonical. */
static void rt_partial(const uint8_t *d, size_t n)
{
    uint64_t ses, ses2;
    uint32_t gone, gone2;
    if (spsw__dec_partial(d, n, &lim, &ses, &gone) != SPSW__OK) return;
    FUZZ_CHECK(ses != 0 && gone >= 1 && gone < (uint32_t)lim.max_nodes);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_partial(&w, 0, ses, gone);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_PARTIAL, &n2);
    FUZZ_CHECK(spsw__dec_partial(p2, n2, &lim, &ses2, &gone2) == SPSW__OK && ses2 == ses && gone2 == gone);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

/* LOAD (nodes read their blocks): bounded fields, a path without NUL, canonical. */
static void rt_load(const uint8_t *d, size_t n)
{
    spsw__msg_load_t *m = malloc(sizeof *m), *m2 = malloc(sizeof *m2);
    FUZZ_CHECK(m && m2);
    if (spsw__dec_load(d, n, m) == SPSW__OK) {
        size_t len = strlen(m->path);
        FUZZ_CHECK(len >= 1 && len <= SPSW__PATH_MAX && m->session != 0);
        FUZZ_CHECK((m->flags & ~SPSW__LOAD_FALLBACK) == 0 && m->big_endian <= 1);
        FUZZ_CHECK(m->dtype == 0 ? (m->dims[0] | m->dims[1] | m->dims[2]) == 0 && m->header_bytes == 0
                                 : spsw_dtype_size((spsw_dtype_t)m->dtype) != 0);
        for (int i = 0; i < 3 && m->dtype; i++) FUZZ_CHECK(m->dims[i] >= 2 && m->dims[i] <= 65536);
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, NULL);
        spsw__enc_load(&w, m);
        size_t n2;
        const uint8_t *p2 = reparse(&w, SPSW__MSG_LOAD, &n2);
        FUZZ_CHECK(spsw__dec_load(p2, n2, m2) == SPSW__OK);
        FUZZ_CHECK(memcmp(m, m2, sizeof *m) == 0);
        same_bytes(d, n, p2, n2);
        spsw__wbuf_free(&w);
    }
    free(m);
    free(m2);
}

/* HALO_PLAN (in situ, the halo schedule): bounded counts, entries naming
 * peers of the table, canonical. */
static void rt_halo_plan(const uint8_t *d, size_t n)
{
    /* two plans: decoded, and decoded again from its re-encoding */
    spsw__msg_halo_plan_t *m = calloc(2, sizeof *m);
    FUZZ_CHECK(m != NULL);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    const int ok = spsw__dec_halo_plan(d, n, &lim, &m[0]) == SPSW__OK;
    for (uint32_t i = 0; ok && i < m[0].nrecv + m[0].nsend; i++) {
        const spsw__halo_ent_t *e = i < m[0].nrecv ? &m[0].recv[i] : &m[0].send[i - m[0].nrecv];
        int known = 0;
        for (uint32_t j = 0; j < m[0].npeer; j++) known |= m[0].peer[j].index == e->peer;
        FUZZ_CHECK(known);
        for (int k = 0; k < 3; k++) FUZZ_CHECK(e->box.lo[k] >= 0 && e->box.lo[k] < e->box.hi[k]);
    }
    if (ok) {
        FUZZ_CHECK(m[0].session != 0 && m[0].npeer >= 1 && m[0].npeer <= SPSW__HALO_MAX_PEERS);
        FUZZ_CHECK(m[0].nrecv + m[0].nsend > 0 && m[0].nrecv <= SPSW__HALO_MAX_SLABS &&
                   m[0].nsend <= SPSW__HALO_MAX_SLABS);
        spsw__enc_halo_plan(&w, &m[0]);
        size_t n2;
        const uint8_t *p2 = reparse(&w, SPSW__MSG_HALO_PLAN, &n2);
        FUZZ_CHECK(spsw__dec_halo_plan(p2, n2, &lim, &m[1]) == SPSW__OK && memcmp(&m[0], &m[1], sizeof *m) == 0);
        same_bytes(d, n, p2, n2);
    }
    spsw__wbuf_free(&w);
    free(m);
}

/* HALO (a slab): its bytes are exactly the box's voxels, canonical. */
static void rt_halo(const uint8_t *d, size_t n)
{
    spsw__msg_halo_t m, m2;
    if (spsw__dec_halo(d, n, &m) != SPSW__OK) return;
    const size_t ds = spsw_dtype_size((spsw_dtype_t)m.dtype);
    FUZZ_CHECK(ds != 0 && m.session != 0);
    size_t v = ds;
    for (int k = 0; k < 3; k++) {
        FUZZ_CHECK(m.box.lo[k] >= 0 && m.box.lo[k] < m.box.hi[k]);
        v *= (size_t)(m.box.hi[k] - m.box.lo[k]);
        FUZZ_CHECK(v <= n);
    }
    FUZZ_CHECK(v == m.len && m.data >= d && m.data + m.len == d + n);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_halo(&w, 1, 0, &m);
    size_t n2;
    const uint8_t *p2 = reparse(&w, SPSW__MSG_HALO, &n2);
    FUZZ_CHECK(spsw__dec_halo(p2, n2, &m2) == SPSW__OK);
    FUZZ_CHECK(m2.session == m.session && m2.step == m.step && m2.dtype == m.dtype && m2.len == m.len);
    FUZZ_CHECK(memcmp(&m2.box, &m.box, sizeof m.box) == 0);
    same_bytes(d, n, p2, n2);
    spsw__wbuf_free(&w);
}

/* SWAP_PLAN (binary swap): bounded fields, a fold xor rounds, canonical. */
static void rt_swap_plan(const uint8_t *d, size_t n)
{
    spsw__msg_swap_plan_t *m = calloc(2, sizeof *m);
    FUZZ_CHECK(m != NULL);
    if (spsw__dec_swap_plan(d, n, &lim, &m[0]) == SPSW__OK) {
        const spsw__msg_swap_plan_t *a = &m[0];
        FUZZ_CHECK(a->session != 0 && a->nrounds <= SPSW__SWAP_MAX_ROUNDS);
        FUZZ_CHECK(a->fold_to >= -1 && a->fold_to < lim.max_nodes && a->fold_from >= -1 && a->fold_from < lim.max_nodes);
        FUZZ_CHECK(!(a->fold_to >= 0 && a->fold_from >= 0) && (a->fold_to < 0 || a->nrounds == 0));
        for (uint32_t r = 0; r < a->nrounds; r++)
            FUZZ_CHECK(a->round[r].partner >= 0 && a->round[r].partner < lim.max_nodes && a->round[r].keep <= 1 &&
                       a->round[r].kdnode >= 0 && a->round[r].kdnode < SPSW__MAX_KDNODES);
        for (int k = 0; k < 3; k++) FUZZ_CHECK(a->whole.lo[k] >= 0 && a->whole.lo[k] < a->whole.hi[k]);
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, NULL);
        spsw__enc_swap_plan(&w, a);
        size_t n2;
        const uint8_t *p2 = reparse(&w, SPSW__MSG_SWAP_PLAN, &n2);
        FUZZ_CHECK(spsw__dec_swap_plan(p2, n2, &lim, &m[1]) == SPSW__OK && memcmp(&m[0], &m[1], sizeof *m) == 0);
        same_bytes(d, n, p2, n2);
        spsw__wbuf_free(&w);
    }
    free(m);
}

/* SWAP_IMAGE (a half or a piece): the stage bounded, then IMAGE's oracle:
 * the checked encoding merges into its rect, and re-encodes to the same pixels. */
static void rt_swap_image(const uint8_t *d, size_t n)
{
    spsw__msg_image_t m;
    if (spsw__dec_swap_image(d, n, &lim, &m) != SPSW__OK) return;
    FUZZ_CHECK(m.kdnode == SPSW__SWAP_PIECE || (m.kdnode >= SPSW__SWAP_FOLD && m.kdnode < SPSW__SWAP_MAX_ROUNDS));
    spsw_plane_t src;
    image_round_trip(&m, n, SPSW__MSG_SWAP_IMAGE, spsw__enc_swap_image, spsw__enc_swap_image_act, spsw__dec_swap_image,
                     &src);
    free(src.rgba);
}

static void dispatch(int type, const uint8_t *d, size_t n)
{
    switch (type) {
    case SPSW__MSG_REGISTER: rt_register(d, n); break;
    case SPSW__MSG_ASSIGN: rt_assign(d, n); break;
    case SPSW__MSG_BLOCK: rt_block(d, n); break;
    case SPSW__MSG_TF: rt_tf(d, n); break;
    case SPSW__MSG_FRAME: rt_frame(d, n); break;
    case SPSW__MSG_IMAGE: rt_image(d, n); break;
    case SPSW__MSG_DONE: rt_done(d, n); break;
    case SPSW__MSG_ERROR: rt_error(d, n); break;
    case SPSW__MSG_RETARGET: rt_retarget(d, n); break;
    case SPSW__MSG_PARTIAL: rt_partial(d, n); break;
    case SPSW__MSG_LOAD: rt_load(d, n); break;
    case SPSW__MSG_HALO_PLAN: rt_halo_plan(d, n); break;
    case SPSW__MSG_HALO: rt_halo(d, n); break;
    case SPSW__MSG_SWAP_PLAN: rt_swap_plan(d, n); break;
    case SPSW__MSG_SWAP_IMAGE: rt_swap_image(d, n); break;
    default: (void)spsw__dec_empty(d, n); break;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
#if WHICH == MSG_msg
    spsw__hdr_t h;
    /* a small bound too, so that OVERSIZE is reachable */
    size_t max = size > 0 && (data[0] & 1) ? 4096 : lim.max_msg_bytes;
    int r = spsw__hdr_parse(data, size, max, &h);
    if (r != SPSW__OK) return 0;
    FUZZ_CHECK(h.length == size - SPSW__HDR_SIZE && h.type >= 1 && h.type <= SPSW__MSG_TYPE_MAX);
    uint8_t hb[SPSW__HDR_SIZE];
    spsw__hdr_write(hb, &h);
    FUZZ_CHECK(memcmp(hb, data, SPSW__HDR_SIZE) == 0);
    dispatch(h.type, data + SPSW__HDR_SIZE, size - SPSW__HDR_SIZE);
#else
    dispatch(WHICH, data, size);
#endif
    return 0;
}
