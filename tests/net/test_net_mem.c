/* cmocka: the server's and the node's state machines on the in-memory
 * transports — no
 * sockets, no threads, no processes.  Scripted nodes answer what the server
 * sends (ASSIGN -> READY once the block is complete, FRAME -> RENDERED,
 * the root's IMAGE, DONE), and a fault is injected at every step of a
 * frame: a message dropped, duplicated, stale (an earlier frame's number),
 * or the step's messages reordered; a node killed; and at start-up a node
 * that never gets ready, reports an ERROR, or registers twice.  Each case
 * checks how the frame ends (which node is blamed) and that the next frame
 * succeeds.  Only the frame deadline of a case that must fail is waited
 * for (FRAME_MS). */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server_internal.h"
#include "node_internal.h"

#define NN 4          /* nodes */
#define FRAME_MS 60   /* frame deadline: only failing cases wait for it */
#define W 64
#define H 64

enum { K_RENDERED, K_IMAGE, K_DONE, K_N };
enum { F_NONE, F_DROP, F_DUP, F_STALE, F_REORDER, F_KILL, F_WRONG_KD };
static const char *const kind_name[K_N] = {"RENDERED", "IMAGE", "DONE"};

typedef struct {
    spsw__tp_mem_t mem;
    int n;
    struct {
        uint8_t id[2];
        int index, target, target_kdnode, ready_sent, dead, never_ready, error_at_start;
        int gone;        /* its connection is gone: every send fails with SPSW_ENODE */
        int tfs;         /* TF messages it got */
        char retarget[SPSW__STR_MAX + 1]; /* the endpoint of the last RETARGET it got */
        int leaf, partial; /* its kd leaf; PARTIAL received: it sends its own image to the server */
        uint64_t session;
        uint64_t block_bytes, block_got;
        uint8_t dtype;
        spsw_box_t ghost;
    } nd[NN];
    /* the fault of the next frame: node, kind, what */
    int f_node, f_kind, f_what;
    int frames_seen;
    /* binary swap (test_swap_frames): each node's SWAP_PLAN, the pieces sent */
    spsw__msg_swap_plan_t plan[NN];
    int have_plan[NN], pieces;
} rig_t;

enum { S_RECT = 100, S_TOKEN, S_DUP, S_STALE }; /* f_what of a swap frame's piece */
static void swap_answer(rig_t *r, int i, uint32_t fr, const spsw__msg_frame_t *fm);

static int node_of(rig_t *r, const uint8_t *id, size_t idlen)
{
    for (int i = 0; i < r->n; i++)
        if (idlen == 2 && memcmp(r->nd[i].id, id, 2) == 0) return i;
    return -1;
}

static void push(rig_t *r, int i, spsw__wbuf_t *w)
{
    assert_int_equal(w->err, 0);
    assert_int_equal(spsw__tp_mem_push(&r->mem, r->nd[i].id, 2, w->p, w->len), 0);
}

static void push_simple(rig_t *r, int i, int type, uint32_t fr)
{
    uint8_t b[SPSW__HDR_SIZE];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, b, sizeof b);
    spsw__enc_simple(&w, type, fr, r->nd[i].index);
    push(r, i, &w);
}

/* One answer of node i to FRAME fr, of a kind, in the fault's way. */
static void answer(rig_t *r, int i, int kind, uint32_t fr)
{
    int times = 1;
    if (r->f_node == i && r->f_kind == kind) {
        if (r->f_what == F_DROP) return;
        if (r->f_what == F_DUP) times = 2;
        if (r->f_what == F_STALE) fr = fr - 1;
    }
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    for (int t = 0; t < times; t++) {
        w.len = 0;
        if (kind == K_RENDERED) {
            spsw__enc_simple(&w, SPSW__MSG_RENDERED, fr, r->nd[i].index);
        } else if (kind == K_DONE) {
            spsw__enc_done(&w, fr, r->nd[i].index, 1.0, 0.5);
        } else {
            float px[16];
            for (int k = 0; k < 16; k++) px[k] = 1.0f;
            spsw_plane_t p = {2 * i, 0, 2, 2, 8, px};
            int kd = r->nd[i].partial ? r->nd[i].leaf : r->nd[i].target_kdnode;
            if (r->f_node == i && r->f_kind == kind && r->f_what == F_WRONG_KD) kd++; /* not its own box */
            spsw__enc_image_tok(&w, fr, r->nd[i].index, kd, r->nd[i].session, &p);
        }
        push(r, i, &w);
    }
    spsw__wbuf_free(&w);
}

static int on_send(void *user, const uint8_t *id, size_t idlen, const uint8_t *buf, size_t len)
{
    rig_t *r = user;
    int i = node_of(r, id, idlen);
    assert_true(i >= 0); /* the server sends only to registered nodes */
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(buf, len, (size_t)1 << 30, &h), SPSW__OK);
    assert_int_equal(h.sender, SPSW__SENDER_SERVER);
    const uint8_t *pl = buf + SPSW__HDR_SIZE;
    const size_t pn = len - SPSW__HDR_SIZE;
    if (r->nd[i].gone) return SPSW_ENODE;
    if (r->nd[i].dead) return 0; /* the message goes nowhere */
    spsw_net_limits_t lim;
    spsw_net_limits_default(&lim);
    if (h.type == SPSW__MSG_ASSIGN) {
        spsw__msg_assign_t a;
        assert_int_equal(spsw__dec_assign(pl, pn, &lim, &a), 0);
        r->nd[i].index = a.index;
        r->nd[i].target = a.target;
        r->nd[i].target_kdnode = a.target_kdnode;
        r->nd[i].block_bytes = a.block_bytes;
        r->nd[i].session = a.session;
        r->nd[i].dtype = a.dtype;
        r->nd[i].ghost = a.ghost;
        r->nd[i].leaf = a.leaf;
        if (a.dtype == 0 && !r->nd[i].error_at_start) { /* in situ: ready at once */
            push_simple(r, i, SPSW__MSG_READY, 0);
            r->nd[i].ready_sent = 1;
        }
        if (r->nd[i].error_at_start) {
            spsw__wbuf_t w;
            spsw__wbuf_init(&w, NULL);
            spsw__enc_error(&w, 0, a.index, SPSW_ENOMEM, "cannot hold the block");
            push(r, i, &w);
            spsw__wbuf_free(&w);
        }
    } else if (h.type == SPSW__MSG_BLOCK) {
        uint64_t off, total;
        const uint8_t *data;
        size_t n;
        assert_int_equal(spsw__dec_block(pl, pn, &off, &total, &data, &n), 0);
        assert_true(off == r->nd[i].block_got && total == r->nd[i].block_bytes); /* in order, whole */
        r->nd[i].block_got += n;
        if (r->nd[i].block_got == r->nd[i].block_bytes && !r->nd[i].never_ready && !r->nd[i].error_at_start) {
            push_simple(r, i, SPSW__MSG_READY, 0);
            r->nd[i].ready_sent = 1;
        }
    } else if (h.type == SPSW__MSG_TF) {
        r->nd[i].tfs++;
    } else if (h.type == SPSW__MSG_PARTIAL) {
        uint64_t ses;
        uint32_t gone;
        assert_int_equal(spsw__dec_partial(pl, pn, &lim, &ses, &gone), 0);
        assert_true(ses == r->nd[i].session);
        r->nd[i].partial = 1;
    } else if (h.type == SPSW__MSG_RETARGET) {
        spsw__msg_retarget_t m;
        assert_int_equal(spsw__dec_retarget(pl, pn, &lim, &m), 0);
        assert_int_equal(m.target, r->nd[i].target);
        assert_int_equal(m.target_kdnode, r->nd[i].target_kdnode);
        assert_true(m.session == r->nd[i].session);
        snprintf(r->nd[i].retarget, sizeof r->nd[i].retarget, "%s", m.endpoint);
    } else if (h.type == SPSW__MSG_SWAP_PLAN) {
        assert_int_equal(spsw__dec_swap_plan(pl, pn, &lim, &r->plan[i]), 0);
        assert_true(r->plan[i].session == r->nd[i].session);
        r->have_plan[i]++; /* (again after a replacement) */
    } else if (h.type == SPSW__MSG_FRAME) {
        r->frames_seen++;
        if (r->f_what == F_KILL && r->f_node == i) {
            r->nd[i].dead = 1;
            return 0;
        }
        spsw__msg_frame_t fm;
        assert_int_equal(spsw__dec_frame(pl, pn, &lim, &fm), 0);
        if (fm.compositing == SPSW_COMPOSITING_SWAP) {
            swap_answer(r, i, h.frame, &fm);
            return 0;
        }
        const int root = r->nd[i].target == -1 || r->nd[i].partial;
        if (r->f_what == F_REORDER && r->f_node == i) { /* DONE first, RENDERED last */
            answer(r, i, K_DONE, h.frame);
            if (root) answer(r, i, K_IMAGE, h.frame);
            answer(r, i, K_RENDERED, h.frame);
        } else {
            answer(r, i, K_RENDERED, h.frame);
            if (root) answer(r, i, K_IMAGE, h.frame);
            answer(r, i, K_DONE, h.frame);
        }
    }
    return 0;
}

/* Node i's answer to a swap FRAME: RENDERED, its piece (the region its
 * plan leaves it, every float 0.1 (i + 1)) unless it folds, DONE; the
 * fault f_what (S_*) of node f_node bends the piece. */
static void swap_piece_rect(const rig_t *r, int i, const spsw_camera_t *cam, spsw_rect_t *out)
{
    const int dom[3] = {16, 16, 16};
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, cam, dom, NULL), 0);
    spsw_rect_t reg, h;
    assert_int_equal(spsw_box_footprint(&f, &r->plan[i].whole, &reg), 0);
    for (uint32_t k = 0; k < r->plan[i].nrounds; k++) {
        spsw_rect_half(&reg, r->plan[i].round[k].keep, &h);
        reg = h;
    }
    *out = reg;
}

static void swap_answer(rig_t *r, int i, uint32_t fr, const spsw__msg_frame_t *fm)
{
    assert_true(r->have_plan[i]);
    answer(r, i, K_RENDERED, fr);
    const int fault = r->f_node == i ? r->f_what : F_NONE;
    if (r->plan[i].fold_to < 0) {
        spsw_rect_t pr;
        swap_piece_rect(r, i, &fm->cam, &pr);
        if (fault == S_RECT) pr.w -= 1; /* not the rect its schedule leaves it */
        spsw_plane_t p;
        assert_int_equal(spsw_plane_alloc(&p, &pr, NULL), 0);
        for (size_t k = 0; k < (size_t)pr.w * pr.h * 4; k++) p.rgba[k] = 0.1f * (float)(i + 1);
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, NULL);
        spsw__enc_swap_image(&w, fault == S_STALE ? fr - 1 : fr, r->nd[i].index, SPSW__SWAP_PIECE,
                             fault == S_TOKEN ? r->nd[i].session + 1 : r->nd[i].session, &p);
        push(r, i, &w);
        r->pieces++;
        if (fault == S_DUP) push(r, i, &w);
        spsw__wbuf_free(&w);
        spsw_plane_free(&p, NULL);
    }
    answer(r, i, K_DONE, fr);
}

/* The sphere in dtype dt (values s, or s - 128 for i8), owned. */
static spsw_volume_t *sphere_as(spsw_dtype_t dt)
{
    spsw_volume_t *u8;
    assert_int_equal(spsw_volume_synthetic(&u8, "sphere", 16, NULL), 0);
    if (dt == SPSW_U8) return u8;
    enum { NV = 16 * 16 * 16 };
    uint8_t src[NV];
    int lo[3] = {0, 0, 0}, hi[3] = {16, 16, 16};
    assert_int_equal(spsw_volume_copy_region(u8, lo, hi, src, sizeof src), 0);
    spsw_volume_destroy(u8);
    const size_t e = spsw_dtype_size(dt);
    unsigned char *buf = malloc(NV * e);
    assert_non_null(buf);
    for (size_t i = 0; i < NV; i++) {
        unsigned char *q = buf + i * e;
        switch (dt) {
        case SPSW_I8: { int8_t x = (int8_t)(src[i] - 128); memcpy(q, &x, 1); break; }
        case SPSW_U16: { uint16_t x = src[i]; memcpy(q, &x, 2); break; }
        case SPSW_I16: { int16_t x = src[i]; memcpy(q, &x, 2); break; }
        case SPSW_U32: { uint32_t x = src[i]; memcpy(q, &x, 4); break; }
        case SPSW_I32: { int32_t x = src[i]; memcpy(q, &x, 4); break; }
        case SPSW_F32: { float x = src[i]; memcpy(q, &x, 4); break; }
        default: { double x = src[i]; memcpy(q, &x, 8); break; }
        }
    }
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = dt;
    d.dims[0] = d.dims[1] = d.dims[2] = 16;
    d.data = buf;
    d.copy = 1;
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    free(buf);
    return v;
}

static spsw_server_t *rig_up(rig_t *r, spsw_volume_t *v, spsw_tf_t *tf)
{
    memset(r, 0, sizeof *r);
    r->n = NN;
    r->f_node = -1;
    r->mem.on_send = on_send;
    r->mem.user = r;
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.volume = v;
    so.nodes = NN;
    so.frame_timeout_ms = FRAME_MS;
    so.startup_timeout_ms = 200;
    so.log_level = SPSW_LOG_ERROR;
    spsw_server_t *s = NULL;
    char err[256];
    assert_int_equal(spsw__server_create_mem(&s, &so, &r->mem, err, sizeof err), 0);
    assert_int_equal(spsw_server_set_tf(s, tf), 0);
    return s;
}

/* The data every server case renders: a 16^3 sphere and the default TF. */
static void sphere_and_tf(spsw_volume_t **v, spsw_tf_t **tf)
{
    assert_int_equal(spsw_volume_synthetic(v, "sphere", 16, NULL), 0);
    assert_int_equal(spsw_tf_create_default(tf, 0, 255, NULL), 0);
}

static void rig_down(rig_t *r, spsw_server_t *s)
{
    spsw_server_destroy(s);
    spsw__tp_mem_clear(&r->mem);
}

static void register_all(rig_t *r, int dup_of)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    for (int i = 0; i < r->n; i++) {
        r->nd[i].id[0] = 'N';
        r->nd[i].id[1] = (uint8_t)('0' + i);
        spsw__msg_register_t m;
        memset(&m, 0, sizeof m);
        m.pid = 1000 + i;
        snprintf(m.host, sizeof m.host, "mem");
        snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:%d", 2000 + i);
        w.len = 0;
        spsw__enc_register(&w, &m);
        push(r, i, &w);
        if (i == dup_of) push(r, i, &w);
    }
    spsw__wbuf_free(&w);
}

/* The sphere, its TF, the rig and its nodes registered and started: the
 * prologue of the frame cases; rig_finish is their epilogue. */
static spsw_server_t *rig_started(rig_t *r, spsw_volume_t **v, spsw_tf_t **tf)
{
    sphere_and_tf(v, tf);
    spsw_server_t *s = rig_up(r, *v, *tf);
    register_all(r, -1);
    assert_int_equal(spsw_server_start(s), 0);
    return s;
}

static void rig_finish(rig_t *r, spsw_server_t *s, spsw_volume_t *v, spsw_tf_t *tf)
{
    rig_down(r, s);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void frame(spsw_server_t *s, int want_rc, const char *want_msg)
{
    static uint8_t px[W * H * 4];
    spsw_camera_t cam;
    int dom[3] = {16, 16, 16};
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 30, 20, 0, 0, W, H), 0);
    int rc = spsw_server_render_frame(s, &cam, NULL, px, W * 4, NULL);
    if (rc != want_rc || (want_msg && !strstr(spsw_server_errmsg(s), want_msg)))
        fail_msg("frame: rc %d (want %d), message \"%s\" (want \"%s\")", rc, want_rc, spsw_server_errmsg(s),
                 want_msg ? want_msg : "");
}

static int root_of(const rig_t *r)
{
    for (int i = 0; i < r->n; i++)
        if (r->nd[i].target == -1) return i;
    return -1;
}

static void test_frames(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    for (int i = 0; i < NN; i++) assert_int_equal(r.nd[i].block_got, r.nd[i].block_bytes);
    assert_true(root_of(&r) >= 0);
    for (int f = 0; f < 3; f++) frame(s, 0, NULL);
    assert_int_equal(r.frames_seen, 3 * NN);
    const spsw_plane_t *base;
    assert_int_equal(spsw_server_last_base(s, &base, NULL), 0);
    assert_int_equal(base->w, 2); /* the root's image */
    rig_finish(&r, s, v, tf);
}

/* The server partitions a volume of any dtype: each ASSIGN names it and
 * the block is the ghost box times its size. */
static void test_frames_dtypes(void **st)
{
    (void)st;
    const spsw_dtype_t dts[] = {SPSW_I16, SPSW_F64, SPSW_U32};
    for (size_t k = 0; k < sizeof dts / sizeof dts[0]; k++) {
        spsw_volume_t *v = sphere_as(dts[k]);
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
        rig_t r;
        spsw_server_t *s = rig_up(&r, v, tf);
        register_all(&r, -1);
        assert_int_equal(spsw_server_start(s), 0);
        for (int i = 0; i < NN; i++) {
            assert_int_equal(r.nd[i].dtype, dts[k]);
            uint64_t want = spsw_dtype_size(dts[k]);
            for (int d = 0; d < 3; d++) want *= (uint64_t)(r.nd[i].ghost.hi[d] - r.nd[i].ghost.lo[d]);
            assert_int_equal(r.nd[i].block_bytes, want);
            assert_int_equal(r.nd[i].block_got, want);
        }
        frame(s, 0, NULL);
        rig_down(&r, s);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(v);
    }
}

/* Every message of a frame, from the root and from a leaf, dropped /
 * duplicated / stale, and every node's messages reordered. */
static void test_every_step(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    const int root = root_of(&r), leaf = (root + 1) % NN;
    int cases = 0;
    for (int who = 0; who < 2; who++) {
        const int node = who == 0 ? root : leaf;
        char name[32];
        snprintf(name, sizeof name, "node %d (pid %d", node, 1000 + node);
        for (int kind = 0; kind < K_N; kind++) {
            if (kind == K_IMAGE && node != root) continue; /* only the root sends the server an image */
            for (int what = F_DROP; what <= F_STALE; what++) {
                r.f_node = node;
                r.f_kind = kind;
                r.f_what = what;
                int lost = what != F_DUP && kind != K_RENDERED; /* DONE implies RENDERED */
                const char *blame = !lost ? NULL : kind == K_IMAGE ? "the root node (final image missing)" : name;
                print_message("  %s of %s %s: %s\n", kind_name[kind], who ? "a leaf" : "the root",
                              what == F_DROP ? "dropped" : what == F_DUP ? "duplicated" : "stale",
                              lost ? "the frame fails" : "the frame completes");
                frame(s, lost ? SPSW_ETIMEOUT : 0, blame);
                r.f_what = F_NONE;
                frame(s, 0, NULL); /* and the next one is whole */
                cases++;
            }
        }
        r.f_node = node;
        r.f_what = F_REORDER;
        frame(s, 0, NULL);
        r.f_what = F_NONE;
        cases++;
    }
    assert_int_equal(cases, 3 * 3 + 2 * 3 + 2);
    spsw_net_stats_t ns;
    spsw_server_get_stats(s, &ns);
    assert_true(ns.dropped_stale >= 5); /* every stale answer was counted as such */
    rig_finish(&r, s, v, tf);
}

/* A node that dies: that frame and every later one fail naming it. */
static void test_killed_node(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    frame(s, 0, NULL);
    const int k = (root_of(&r) + 2) % NN;
    r.f_node = k;
    r.f_what = F_KILL;
    char name[32];
    snprintf(name, sizeof name, "from node %d (pid %d", k, 1000 + k);
    frame(s, SPSW_ETIMEOUT, name);
    r.f_what = F_NONE;
    frame(s, SPSW_ETIMEOUT, name);
    rig_finish(&r, s, v, tf);
}

/* In situ with partial frames: a rank whose connection is gone fails its
 * frame naming it; the next frame sends PARTIAL to the others (never to the
 * gone one), takes each live rank's own image (kd node = its leaf; one of
 * another subtree is dropped), composites them with the gone box empty and
 * says the frame lacks one rank; without partial frames every later frame
 * fails naming it. */
static void insitu_register_all(rig_t *r)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    for (int i = 0; i < r->n; i++) {
        r->nd[i].id[0] = 'I';
        r->nd[i].id[1] = (uint8_t)('0' + i);
        spsw__msg_register_t m;
        memset(&m, 0, sizeof m);
        m.pid = 1000 + i;
        snprintf(m.host, sizeof m.host, "mem");
        snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:%d", 2000 + i);
        m.flags = SPSW__REG_INSITU;
        for (int d = 0; d < 3; d++) {
            m.owned.lo[d] = 0;
            m.owned.hi[d] = 16;
            m.domain[d] = 16;
            m.spacing[d] = 1.0;
        }
        m.owned.lo[0] = 4 * i; /* slabs along x */
        m.owned.hi[0] = 4 * i + 4;
        for (int d = 0; d < 3; d++) {
            m.array.lo[d] = m.owned.lo[d] > 0 ? m.owned.lo[d] - 1 : 0;
            m.array.hi[d] = m.owned.hi[d] + 2 < 16 ? m.owned.hi[d] + 2 : 16;
        }
        m.dtype = SPSW_F32;
        w.len = 0;
        spsw__enc_register(&w, &m);
        push(r, i, &w);
    }
    spsw__wbuf_free(&w);
}

static void test_insitu_partial(void **st)
{
    (void)st;
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 1, NULL), 0);
    for (int allow = 0; allow < 2; allow++) {
        rig_t r;
        spsw_server_t *s = rig_up(&r, NULL, tf);
        if (allow) assert_int_equal(spsw_server_allow_partial(s, 1), 0);
        insitu_register_all(&r);
        assert_int_equal(spsw_server_start(s), 0);
        frame(s, 0, NULL);
        assert_int_equal(spsw_server_last_partial(s), 0);
        const int k = 2;
        r.nd[k].gone = 1;
        char name[48];
        snprintf(name, sizeof name, "node %d (pid %d", k, 1000 + k);
        frame(s, SPSW_ENODE, name);
        if (!allow) {
            frame(s, SPSW_ENODE, name); /* every later frame fails naming it */
            assert_int_equal(spsw_server_replace_nodes(s, NULL, 0), SPSW_EUNSUPPORTED);
            rig_down(&r, s);
            continue;
        }
        r.nd[k].gone = 0; /* nothing may be sent to it any more (its connection is forgotten) */
        r.nd[k].dead = 1;
        const int seen = r.frames_seen;
        frame(s, 0, NULL);
        assert_int_equal(r.frames_seen - seen, NN - 1);
        for (int i = 0; i < NN; i++) assert_int_equal(r.nd[i].partial, i != k);
        assert_int_equal(spsw_server_last_partial(s), 1);
        const spsw_plane_t *base;
        assert_int_equal(spsw_server_last_base(s, &base, NULL), 0);
        assert_int_equal(base->x, 0); /* the live ranks' rects 2i..2i+2, i != k */
        assert_int_equal(base->w, 2 * NN);
        /* an image of another subtree than the rank's own box is dropped: the frame waits for it */
        spsw_net_stats_t s0, s1;
        spsw_server_get_stats(s, &s0);
        r.f_node = (k + 1) % NN;
        r.f_kind = K_IMAGE;
        r.f_what = F_WRONG_KD;
        frame(s, SPSW_ETIMEOUT, NULL);
        spsw_server_get_stats(s, &s1);
        assert_true(s1.dropped_malformed > s0.dropped_malformed);
        r.f_what = F_NONE;
        frame(s, 0, NULL);
        rig_down(&r, s);
    }
    spsw_tf_destroy(tf);
}

/* spsw_server_frame_blamed: after a frame that missed its deadline because
 * node k never answered, exactly k is named; after a good frame, nobody. */
static void test_frame_blamed(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    frame(s, 0, NULL);
    for (int i = 0; i < NN; i++) assert_int_equal(spsw_server_frame_blamed(s, i), 0);
    const int k = (root_of(&r) + 1) % NN;
    r.f_node = k;
    r.f_what = F_KILL;
    frame(s, SPSW_ETIMEOUT, NULL);
    for (int i = 0; i < NN; i++) assert_int_equal(spsw_server_frame_blamed(s, i), i == k);
    assert_int_equal(spsw_server_frame_blamed(s, NN), SPSW_EINVAL);
    rig_finish(&r, s, v, tf);
}

/* A cluster that heals: a node whose connection is gone fails the frame
 * naming it and leaves its slot vacant (the next frame fails at once); a
 * new node that registers takes the slot, gets the slot's ASSIGN (same box
 * and session), its whole block, and the TF with the next frame; the node
 * that sends to it gets a RETARGET with its new endpoint; frames succeed. */
static void test_replace_node(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    frame(s, 0, NULL);
    /* a node that some other node sends to */
    int k = -1, sender = -1;
    for (int i = 0; i < NN && k < 0; i++)
        for (int j = 0; j < NN; j++)
            if (r.nd[j].target == i) {
                k = i;
                sender = j;
                break;
            }
    assert_true(k >= 0);
    const spsw_box_t ghost = r.nd[k].ghost;
    const uint64_t session = r.nd[k].session;
    r.nd[k].gone = 1;
    char name[48];
    snprintf(name, sizeof name, "node %d (pid %d", k, 1000 + k);
    frame(s, SPSW_ENODE, name);
    assert_int_equal(spsw_server_vacancies(s), 1);
    frame(s, SPSW_ENODE, "its slot is vacant");
    /* nobody comes: replace_nodes times out naming the slot */
    assert_int_equal(spsw_server_replace_nodes(s, v, 30), SPSW_ETIMEOUT);
    if (!strstr(spsw_server_errmsg(s), "still vacant")) fail_msg("%s", spsw_server_errmsg(s));
    /* a volume of another domain is refused */
    spsw_volume_t *other;
    assert_int_equal(spsw_volume_synthetic(&other, "sphere", 12, NULL), 0);
    assert_int_equal(spsw_server_replace_nodes(s, other, 30), SPSW_EINVAL);
    spsw_volume_destroy(other);
    /* the replacement: a new connection, a new endpoint */
    r.nd[k].id[0] = 'R';
    r.nd[k].gone = 0;
    r.nd[k].block_got = 0;
    r.nd[k].tfs = 0;
    r.nd[k].session = 0;
    memset(&r.nd[k].ghost, 0, sizeof r.nd[k].ghost);
    spsw__msg_register_t m;
    memset(&m, 0, sizeof m);
    m.pid = 2000 + k;
    snprintf(m.host, sizeof m.host, "mem");
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:%d", 3000 + k);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    push(&r, k, &w);
    spsw__wbuf_free(&w);
    for (int i = 0; i < NN; i++) r.nd[i].retarget[0] = '\0';
    assert_int_equal(spsw_server_replace_nodes(s, v, 500), 0);
    assert_int_equal(spsw_server_vacancies(s), 0);
    assert_memory_equal(&r.nd[k].ghost, &ghost, sizeof ghost); /* the same box */
    assert_true(r.nd[k].session == session);
    assert_int_equal(r.nd[k].block_got, r.nd[k].block_bytes);
    for (int i = 0; i < NN; i++) /* RETARGET exactly to the nodes that send to k */
        assert_int_equal(r.nd[i].retarget[0] != '\0', r.nd[i].target == k);
    assert_string_equal(r.nd[sender].retarget, m.endpoint);
    spsw_server_node_info_t ni;
    assert_int_equal(spsw_server_node_info(s, k, &ni), 0);
    assert_int_equal(ni.pid, 2000 + k);
    frame(s, 0, NULL);
    assert_int_equal(r.nd[k].tfs, 1); /* the TF came before its first frame */
    frame(s, 0, NULL);
    /* binary swap after the replacement: every node got a new SWAP_PLAN,
     * naming the replacement's endpoint where it is a partner */
    int named = 0;
    for (int i = 0; i < NN; i++) {
        assert_int_equal(r.have_plan[i], 2); /* start-up, then after the replacement (slot k: its new node) */
        for (uint32_t q = 0; q < r.plan[i].nrounds; q++)
            if (r.plan[i].round[q].partner == k) {
                assert_string_equal(r.plan[i].round[q].endpoint, m.endpoint);
                named++;
            }
    }
    assert_true(named >= 2); /* 4 nodes, 2 rounds: k is the partner of two */
    assert_int_equal(spsw_server_set_compositing(s, SPSW_COMPOSITING_SWAP), 0);
    frame(s, 0, NULL);
    assert_int_equal(spsw_server_last_compositing(s), SPSW_COMPOSITING_SWAP);
    assert_int_equal(spsw_server_set_compositing(s, SPSW_COMPOSITING_TREE), 0);
    /* no slot vacant: nothing to do */
    assert_int_equal(spsw_server_replace_nodes(s, v, 0), 0);
    rig_finish(&r, s, v, tf);
}

/* Start-up faults: a duplicate REGISTER is dropped and start-up goes on; a
 * node that never gets ready, or reports an ERROR, fails the start naming it. */
static void test_startup(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    sphere_and_tf(&v, &tf);
    for (int c = 0; c < 3; c++) {
        rig_t r;
        spsw_server_t *s = rig_up(&r, v, tf);
        if (c == 1) r.nd[2].never_ready = 1;
        if (c == 2) r.nd[1].error_at_start = 1;
        register_all(&r, c == 0 ? 1 : -1);
        int rc = spsw_server_start(s);
        const char *msg = spsw_server_errmsg(s);
        if (c == 0) {
            assert_int_equal(rc, 0);
            spsw_net_stats_t ns;
            spsw_server_get_stats(s, &ns);
            assert_int_equal(ns.dropped_unexpected, 1); /* the second REGISTER */
            frame(s, 0, NULL);
        } else if (c == 1) {
            assert_int_equal(rc, SPSW_ETIMEOUT);
            if (!strstr(msg, "not ready: node 2 (pid 1002")) fail_msg("%s", msg);
        } else {
            assert_int_equal(rc, SPSW_ENODE);
            if (!strstr(msg, "node 1 (pid 1001") || !strstr(msg, "cannot hold the block")) fail_msg("%s", msg);
        }
        rig_down(&r, s);
    }
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}


/* ================================================================ the node
 * A scripted server and peer: node 0 of a 2-box partition (the root: it
 * merges box 1's image) gets ASSIGN, its block, TF and FRAME; box 1's image
 * comes as a peer would send it.  The oracle: the node's final IMAGE is
 * the over of the two boxes' planes rendered here with the same renderer
 * settings, bit for bit. */
typedef struct {
    spsw__ntp_mem_t mem;
    int readys, rendered, dones, images, to_target;
    uint32_t last_frame;
    uint8_t *img;   /* the last IMAGE to the server (payload copy) */
    size_t img_len;
    int to_swap, pieces, errors; /* binary swap: halves to partners, pieces and ERRORs to the server */
    uint8_t *half, *piece;       /* the last of each (payload copies) */
    size_t half_len, piece_len;
} nrig_t;

static void keep_copy(uint8_t **dst, size_t *dlen, const uint8_t *buf, size_t len)
{
    free(*dst);
    *dlen = len - SPSW__HDR_SIZE;
    *dst = malloc(*dlen ? *dlen : 1);
    memcpy(*dst, buf + SPSW__HDR_SIZE, *dlen);
}

static int n_on_send(void *user, int to, const uint8_t *buf, size_t len)
{
    nrig_t *r = user;
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(buf, len, (size_t)1 << 30, &h), SPSW__OK);
    if (to == SPSW__NT_TARGET) {
        r->to_target++;
        return 0;
    }
    if (to == SPSW__NT_SWAP) {
        assert_int_equal(h.type, SPSW__MSG_SWAP_IMAGE);
        r->to_swap++;
        keep_copy(&r->half, &r->half_len, buf, len);
        return 0;
    }
    assert_int_equal(to, SPSW__NT_SERVER);
    r->last_frame = h.frame;
    if (h.type == SPSW__MSG_SWAP_IMAGE) {
        r->pieces++;
        keep_copy(&r->piece, &r->piece_len, buf, len);
    }
    if (h.type == SPSW__MSG_ERROR) r->errors++;
    if (h.type == SPSW__MSG_READY) r->readys++;
    if (h.type == SPSW__MSG_RENDERED) r->rendered++;
    if (h.type == SPSW__MSG_DONE) r->dones++;
    if (h.type == SPSW__MSG_IMAGE) {
        r->images++;
        free(r->img);
        r->img_len = len - SPSW__HDR_SIZE;
        r->img = malloc(r->img_len ? r->img_len : 1);
        memcpy(r->img, buf + SPSW__HDR_SIZE, r->img_len);
    }
    return 0;
}

typedef struct {
    spsw_volume_t *v;
    spsw_tf_t *tf;
    spsw_partition_t *p;
    spsw_factor_t f;
    spsw_camera_t cam;
    spsw_plane_t pl[2];   /* the boxes' planes, rendered here */
    spsw_node_t *node;
    nrig_t r;
} nworld_t;

static void npush(nworld_t *w, int from, spsw__wbuf_t *b)
{
    assert_int_equal(b->err, 0);
    assert_int_equal(spsw__ntp_mem_push(&w->r.mem, from, b->p, b->len), 0);
}

static void npoll(nworld_t *w)
{
    for (int i = 0; i < 8; i++) assert_true(spsw_node_poll(w->node, 0) >= 0);
}

#define NSESSION 0x5e5510e5ull

static void peer_image_tok(nworld_t *w, uint32_t fr, int32_t sender, const spsw_plane_t *p, uint64_t tok)
{
    spsw_schedule_t sc;
    assert_int_equal(spsw_partition_schedule(w->p, 0, &sc), 0);
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_image_tok(&b, fr, sender, sc.merge[0].child, tok, p);
    npush(w, SPSW__NT_PEERS, &b);
    spsw__wbuf_free(&b);
}

static void peer_image(nworld_t *w, uint32_t fr, int32_t sender, const spsw_plane_t *p)
{
    peer_image_tok(w, fr, sender, p, NSESSION);
}

static void frame_msg_c(nworld_t *w, uint32_t fr, int comp);
static void frame_msg(nworld_t *w, uint32_t fr) { frame_msg_c(w, fr, SPSW_COMPOSITING_TREE); }
static void frame_msg_c(nworld_t *w, uint32_t fr, int comp)
{
    spsw__msg_frame_t fm;
    memset(&fm, 0, sizeof fm);
    const int nk = spsw_partition_node_count(w->p);
    uint8_t front[16] = {0};
    for (int k = 0; k < nk; k++) {
        spsw_kdnode_t nd;
        spsw_partition_node(w->p, k, &nd);
        front[k] = nd.child[0] >= 0 ? (uint8_t)spsw_partition_front_child(w->p, k, &w->f) : 0;
    }
    fm.tf_serial = 1;
    fm.cam = w->cam;
    fm.ert = 1.0f;
    fm.supersample = 1;
    fm.compositing = (uint8_t)comp;
    spsw_shading_default(&fm.shading);
    fm.kdnodes = nk;
    fm.front = front;
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_frame(&b, fr, &fm);
    npush(w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
}

/* The node's final image of the last frame equals front over back of the
 * two planes (in the view's order), exactly. */
static void check_final(nworld_t *w)
{
    spsw_net_limits_t lim;
    spsw_net_limits_default(&lim);
    spsw__msg_image_t m;
    assert_non_null(w->r.img);
    assert_int_equal(spsw__dec_image(w->r.img, w->r.img_len, &lim, &m), 0);
    spsw_rect_t a = {w->pl[0].x, w->pl[0].y, w->pl[0].w, w->pl[0].h}, c = {w->pl[1].x, w->pl[1].y, w->pl[1].w, w->pl[1].h}, u;
    spsw_rect_union(&a, &c, &u);
    spsw_plane_t ref;
    assert_int_equal(spsw_plane_alloc(&ref, &u, NULL), 0);
    int f1 = spsw_partition_front_child(w->p, 0, &w->f) == 1; /* box 1 (child 1) in front? */
    assert_int_equal(f1 ? spsw_composite_over(&w->pl[1], &w->pl[0], &ref) : spsw_composite_over(&w->pl[0], &w->pl[1], &ref), 0);
    assert_memory_equal(&m.rect, &u, sizeof u);
    spsw_plane_t got;
    assert_int_equal(spsw_plane_alloc(&got, &u, NULL), 0);
    assert_int_equal(spsw_plane_merge_sparse(&got, &u, m.enc, m.enc_len, 0, SPSW_MODE_COMPOSITE), 0);
    for (size_t i = 0; i < (size_t)u.w * u.h * 4; i++)
        if (got.rgba[i] != ref.rgba[i]) fail_msg("final image differs at float %zu: %g vs %g", i, got.rgba[i], ref.rgba[i]);
    spsw_plane_free(&got, NULL);
    spsw_plane_free(&ref, NULL);
}

static void nworld_up_dt(nworld_t *w, spsw_dtype_t dt)
{
    memset(w, 0, sizeof *w);
    w->v = sphere_as(dt);
    if (dt == SPSW_I8) assert_int_equal(spsw_tf_create_default(&w->tf, -128, 127, NULL), 0);
    else assert_int_equal(spsw_tf_create_default(&w->tf, 0, 255, NULL), 0);
    int dom[3] = {16, 16, 16};
    assert_int_equal(spsw_partition_create(&w->p, dom, 2, NULL), 0);
    assert_int_equal(spsw_camera_orbit(&w->cam, dom, NULL, 30, 20, 0, 0, W, H), 0);
    assert_int_equal(spsw_factor_compute(&w->f, &w->cam, dom, NULL), 0);
    spsw_renderer_t *rr;
    assert_int_equal(spsw_renderer_create(&rr, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(rr, w->tf), 0);
    for (int i = 0; i < 2; i++) {
        spsw_box_t b;
        spsw_rect_t fp;
        spsw_partition_box(w->p, i, &b, NULL);
        assert_int_equal(spsw_box_footprint(&w->f, &b, &fp), 0);
        assert_int_equal(spsw_plane_alloc(&w->pl[i], &fp, NULL), 0);
        assert_int_equal(spsw_render_box(rr, w->v, &w->f, &b, &w->pl[i]), 0);
    }
    spsw_renderer_destroy(rr);
    w->r.mem.on_send = n_on_send;
    w->r.mem.user = &w->r;
    spsw_node_opts_t no;
    spsw_node_opts_default(&no);
    no.connect = "tcp://127.0.0.1:9";
    no.log_level = SPSW_LOG_ERROR;
    char err[256];
    assert_int_equal(spsw__node_create_mem(&w->node, &no, NULL, NULL, &w->r.mem, err, sizeof err), 0);
    /* ASSIGN: box 0 with its schedule, then its block in two chunks */
    spsw__msg_assign_t a;
    memset(&a, 0, sizeof a);
    spsw_schedule_t sc;
    assert_int_equal(spsw_partition_schedule(w->p, 0, &sc), 0);
    assert_int_equal(sc.target, -1);
    assert_int_equal(sc.nmerge, 1);
    a.index = 0;
    a.nnodes = 2;
    for (int d = 0; d < 3; d++) {
        a.domain[d] = 16;
        a.spacing[d] = 1.0;
    }
    spsw_partition_box(w->p, 0, &a.owned, &a.ghost);
    assert_int_equal(spsw_partition_subtree_box(w->p, sc.target_kdnode, &a.target_box), 0);
    a.dtype = (uint8_t)dt;
    size_t bytes = spsw_dtype_size(dt);
    for (int d = 0; d < 3; d++) bytes *= (size_t)(a.ghost.hi[d] - a.ghost.lo[d]);
    a.block_bytes = bytes;
    a.kdnodes = spsw_partition_node_count(w->p);
    a.leaf = sc.leaf;
    a.target = -1;
    a.nmerge = 1;
    a.merge[0].kdnode = sc.merge[0].kdnode;
    a.merge[0].child = sc.merge[0].child;
    a.merge[0].from = sc.merge[0].from;
    a.session = NSESSION;
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_assign(&b, &a);
    npush(w, SPSW__NT_SERVER, &b);
    uint8_t *blk = malloc(bytes);
    assert_int_equal(spsw_volume_copy_region(w->v, a.ghost.lo, a.ghost.hi, blk, bytes), 0);
    const size_t half = bytes / 2;
    for (int c = 0; c < 2; c++) {
        b.len = 0;
        spsw__msg_begin(&b, SPSW__MSG_BLOCK, 0, SPSW__SENDER_SERVER);
        spsw__put_u64(&b, c ? half : 0);
        spsw__put_u64(&b, bytes);
        spsw__put_bytes(&b, blk + (c ? half : 0), c ? bytes - half : half);
        spsw__msg_finish(&b);
        npush(w, SPSW__NT_SERVER, &b);
    }
    free(blk);
    spsw_tf_info_t ti;
    assert_int_equal(spsw_tf_get_info(w->tf, &ti), 0);
    b.len = 0;
    spsw__enc_tf(&b, 1, &ti);
    npush(w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
    npoll(w);
    assert_int_equal(w->r.readys, 1);
    assert_int_equal(spsw_node_index(w->node), 0);
}

static void nworld_up(nworld_t *w) { nworld_up_dt(w, SPSW_U8); }

static void nworld_down(nworld_t *w)
{
    spsw_node_destroy(w->node);
    spsw__ntp_mem_clear(&w->r.mem);
    free(w->r.img);
    free(w->r.half);
    free(w->r.piece);
    for (int i = 0; i < 2; i++) spsw_plane_free(&w->pl[i], NULL);
    spsw_partition_destroy(w->p);
    spsw_tf_destroy(w->tf);
    spsw_volume_destroy(w->v);
}

/* A node takes every dtype: the ASSIGN names it, the block carries it, and
 * the final image is exactly the over of the two boxes rendered here. */
static void test_node_dtypes(void **st)
{
    (void)st;
    const spsw_dtype_t dts[] = {SPSW_I8, SPSW_U16, SPSW_I16, SPSW_U32, SPSW_I32, SPSW_F32, SPSW_F64};
    for (size_t k = 0; k < sizeof dts / sizeof dts[0]; k++) {
        nworld_t w;
        nworld_up_dt(&w, dts[k]);
        assert_true(w.pl[0].w > 0);
        frame_msg(&w, 1);
        npoll(&w);
        assert_int_equal(w.r.rendered, 1);
        peer_image(&w, 1, 1, &w.pl[1]);
        npoll(&w);
        assert_int_equal(w.r.images, 1);
        assert_int_equal(w.r.dones, 1);
        check_final(&w);
        nworld_down(&w);
    }
}

static void test_node_frames(void **st)
{
    (void)st;
    nworld_t w;
    nworld_up(&w);
    spsw_net_stats_t s0, s1;
    /* 1. in order: FRAME, the peer's image: the final image is exact */
    frame_msg(&w, 1);
    npoll(&w);
    assert_int_equal(w.r.rendered, 1);
    assert_int_equal(w.r.images, 0); /* waits for box 1 */
    peer_image(&w, 1, 1, &w.pl[1]);
    npoll(&w);
    assert_int_equal(w.r.images, 1);
    assert_int_equal(w.r.dones, 1);
    check_final(&w);
    /* 2. the same image again (duplicate): dropped as stale, nothing sent */
    spsw_node_get_stats(w.node, &s0);
    peer_image(&w, 1, 1, &w.pl[1]);
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped_stale, s0.dropped_stale + 1);
    assert_int_equal(w.r.images, 1);
    /* 3. the peer is faster: frame 2's image before frame 2's FRAME is kept */
    peer_image(&w, 2, 1, &w.pl[1]);
    npoll(&w);
    assert_int_equal(w.r.images, 1);
    frame_msg(&w, 2);
    npoll(&w);
    assert_int_equal(w.r.images, 2);
    check_final(&w);
    /* 4. frame 3: a stale image (frame 2), one from a node the schedule does
     * not name, one with a rect past INT32_MAX and one without this
     * session's token are all dropped; the
     * frame waits, and completes with the right one */
    frame_msg(&w, 3);
    npoll(&w);
    spsw_node_get_stats(w.node, &s0);
    peer_image(&w, 2, 1, &w.pl[1]);
    peer_image(&w, 3, 5, &w.pl[1]);
    spsw_plane_t forged = w.pl[1];
    forged.x = INT32_MAX;
    peer_image(&w, 3, 1, &forged);
    peer_image_tok(&w, 3, 1, &w.pl[1], NSESSION + 1); /* not this session's token */
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(w.r.images, 2);
    assert_int_equal(s1.dropped, s0.dropped + 4);
    peer_image(&w, 3, 1, &w.pl[1]);
    npoll(&w);
    assert_int_equal(w.r.images, 3);
    assert_int_equal(w.r.last_frame, 3);
    check_final(&w);
    /* 5. a new FRAME while one waits abandons it: frame 5's image completes 5 */
    frame_msg(&w, 4);
    npoll(&w);
    frame_msg(&w, 5);
    npoll(&w);
    peer_image(&w, 5, 1, &w.pl[1]);
    npoll(&w);
    assert_int_equal(w.r.images, 4);
    assert_int_equal(w.r.last_frame, 5);
    check_final(&w);
    /* 6. STOP ends the node's loop */
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_simple(&b, SPSW__MSG_STOP, 5, SPSW__SENDER_SERVER);
    npush(&w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
    assert_int_equal(spsw_node_poll(w.node, 0), 1);
    nworld_down(&w);
}

/* RETARGET: a non-root node reconnects its target link to the replaced
 * node's new endpoint; one for another target, kd node or session, or
 * before ASSIGN, is dropped and changes nothing. */
static void retarget_msg(nworld_t *w, int32_t target, int32_t kd, const char *ep, uint64_t session)
{
    spsw__msg_retarget_t m;
    memset(&m, 0, sizeof m);
    m.target = target;
    m.target_kdnode = kd;
    snprintf(m.endpoint, sizeof m.endpoint, "%s", ep);
    m.session = session;
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_retarget(&b, 0, &m);
    npush(w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
}

static void test_node_retarget(void **st)
{
    (void)st;
    nworld_t w;
    memset(&w, 0, sizeof w);
    int dom[3] = {16, 16, 16};
    assert_int_equal(spsw_partition_create(&w.p, dom, 2, NULL), 0);
    w.r.mem.on_send = n_on_send;
    w.r.mem.user = &w.r;
    spsw_node_opts_t no;
    spsw_node_opts_default(&no);
    no.connect = "tcp://127.0.0.1:9";
    no.log_level = SPSW_LOG_ERROR;
    char err[256];
    assert_int_equal(spsw__node_create_mem(&w.node, &no, NULL, NULL, &w.r.mem, err, sizeof err), 0);
    spsw_net_stats_t s0, s1;
    retarget_msg(&w, 0, 2, "tcp://127.0.0.1:4000", NSESSION); /* before ASSIGN */
    npoll(&w);
    spsw_node_get_stats(w.node, &s0);
    assert_int_equal(s0.dropped_unexpected, 1);
    /* ASSIGN of box 1: it sends to node 0 */
    spsw_schedule_t sc;
    assert_int_equal(spsw_partition_schedule(w.p, 1, &sc), 0);
    assert_int_equal(sc.target, 0);
    spsw__msg_assign_t a;
    memset(&a, 0, sizeof a);
    a.index = 1;
    a.nnodes = 2;
    for (int d = 0; d < 3; d++) {
        a.domain[d] = 16;
        a.spacing[d] = 1.0;
    }
    spsw_partition_box(w.p, 1, &a.owned, &a.ghost);
    assert_int_equal(spsw_partition_subtree_box(w.p, sc.target_kdnode, &a.target_box), 0);
    a.dtype = SPSW_U8;
    a.block_bytes = 1;
    for (int d = 0; d < 3; d++) a.block_bytes *= (uint64_t)(a.ghost.hi[d] - a.ghost.lo[d]);
    a.kdnodes = spsw_partition_node_count(w.p);
    a.leaf = sc.leaf;
    a.target = sc.target;
    a.target_kdnode = sc.target_kdnode;
    snprintf(a.target_endpoint, sizeof a.target_endpoint, "tcp://127.0.0.1:2000");
    a.nmerge = (uint32_t)sc.nmerge;
    a.session = NSESSION;
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_assign(&b, &a);
    npush(&w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
    npoll(&w);
    assert_int_equal(spsw_node_index(w.node), 1);
    assert_string_equal(w.r.mem.target, "tcp://127.0.0.1:2000");
    spsw_node_get_stats(w.node, &s0);
    retarget_msg(&w, 1, sc.target_kdnode, "tcp://127.0.0.1:4001", NSESSION);     /* another target */
    retarget_msg(&w, 0, sc.target_kdnode + 1, "tcp://127.0.0.1:4002", NSESSION); /* another kd node */
    retarget_msg(&w, 0, sc.target_kdnode, "tcp://127.0.0.1:4003", NSESSION + 1); /* another session */
    retarget_msg(&w, 0, sc.target_kdnode, "udp://127.0.0.1:4004", NSESSION);     /* malformed */
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped, s0.dropped + 4);
    assert_string_equal(w.r.mem.target, "tcp://127.0.0.1:2000");
    retarget_msg(&w, 0, sc.target_kdnode, "tcp://127.0.0.1:4005", NSESSION);
    npoll(&w);
    assert_string_equal(w.r.mem.target, "tcp://127.0.0.1:4005");
    spsw_node_get_stats(w.node, &s0);
    assert_int_equal(s0.dropped, s1.dropped);
    spsw_node_destroy(w.node);
    spsw__ntp_mem_clear(&w.r.mem);
    free(w.r.img);
    spsw_partition_destroy(w.p);
}

/* PARTIAL (in situ, a rank gone): the node merges nothing any more and
 * sends its own box's image (kd node = its leaf) straight to the server;
 * one of another session is dropped and changes nothing. */
static void test_node_partial(void **st)
{
    (void)st;
    nworld_t w;
    nworld_up(&w);
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_partial(&b, 0, NSESSION + 1, 1); /* another session */
    npush(&w, SPSW__NT_SERVER, &b);
    npoll(&w);
    frame_msg(&w, 1);
    npoll(&w);
    assert_int_equal(w.r.images, 0); /* still waits for box 1 */
    b.len = 0;
    spsw__enc_partial(&b, 0, NSESSION, 1);
    npush(&w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
    frame_msg(&w, 2);
    npoll(&w);
    assert_int_equal(w.r.images, 1); /* no wait: its own image went to the server */
    assert_int_equal(w.r.dones, 1);
    spsw_net_limits_t lim;
    spsw_net_limits_default(&lim);
    spsw__msg_image_t m;
    assert_int_equal(spsw__dec_image(w.r.img, w.r.img_len, &lim, &m), 0);
    spsw_schedule_t sc;
    assert_int_equal(spsw_partition_schedule(w.p, 0, &sc), 0);
    assert_int_equal(m.kdnode, sc.leaf);
    const spsw_rect_t r0 = {w.pl[0].x, w.pl[0].y, w.pl[0].w, w.pl[0].h};
    assert_memory_equal(&m.rect, &r0, sizeof r0); /* box 0 alone */
    spsw_net_stats_t s0;
    spsw_node_get_stats(w.node, &s0);
    peer_image(&w, 2, 1, &w.pl[1]); /* a peer's image: not merged any more */
    npoll(&w);
    spsw_net_stats_t s1;
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped, s0.dropped + 1);
    assert_int_equal(w.r.images, 1);
    nworld_down(&w);
}

/* The connection's monitor: the server gone after it was there, and a
 * refused CURVE handshake, each end the node with its own message. */
static void test_node_events(void **st)
{
    (void)st;
    for (int c = 0; c < 2; c++) {
        nworld_t w;
        nworld_up(&w);
        w.r.mem.events[w.r.mem.nev++] = SPSW__NT_EV_CONNECTED;
        w.r.mem.events[w.r.mem.nev++] = c ? SPSW__NT_EV_AUTH : SPSW__NT_EV_GONE;
        int rc = spsw_node_poll(w.node, 0);
        assert_int_equal(rc, SPSW_ENET);
        const char *msg = spsw_node_errmsg(w.node);
        if (!strstr(msg, c ? "authentication failed" : "is gone")) fail_msg("%s", msg);
        nworld_down(&w);
    }
}


/* ================================================================ binary swap at the node
 * Node 0 of the 2-box world: one round with box 1.  Its SWAP_PLAN is
 * checked against its ASSIGN; under a swap FRAME it renders over the whole
 * region, sends the half it gives away (exactly its own box's pixels
 * there), and merges box 1's image of the half it keeps: the piece it
 * sends the server is the over of the two boxes there, bit for bit.  Every
 * hostile SWAP_IMAGE is a counted drop. */
static void swap_plan_msg(nworld_t *w, const spsw_swap_schedule_t *sc, uint64_t session, int32_t partner,
                          const spsw_box_t *whole)
{
    spsw__msg_swap_plan_t m;
    memset(&m, 0, sizeof m);
    m.session = session;
    m.fold_to = m.fold_from = m.fold_kdnode = -1;
    m.whole = *whole;
    m.nrounds = (uint32_t)sc->nrounds;
    for (int r = 0; r < sc->nrounds; r++) {
        m.round[r].kdnode = sc->round[r].kdnode;
        m.round[r].partner = partner;
        m.round[r].keep = (uint8_t)sc->round[r].keep;
        snprintf(m.round[r].endpoint, sizeof m.round[r].endpoint, "tcp://127.0.0.1:7");
    }
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_swap_plan(&b, &m);
    npush(w, SPSW__NT_SERVER, &b);
    spsw__wbuf_free(&b);
}

static spsw_plane_t view_of(const spsw_plane_t *p, const spsw_rect_t *r)
{
    spsw_plane_t v = {r->x, r->y, r->w, r->h, p->stride,
                      p->rgba + (size_t)(r->y - p->y) * p->stride + 4 * (size_t)(r->x - p->x)};
    return v;
}

static void swap_image(nworld_t *w, uint32_t fr, int32_t sender, int32_t stage, uint64_t tok, const spsw_plane_t *p)
{
    spsw__wbuf_t b;
    spsw__wbuf_init(&b, NULL);
    spsw__enc_swap_image(&b, fr, sender, stage, tok, p);
    npush(w, SPSW__NT_PEERS, &b);
    spsw__wbuf_free(&b);
}

/* The pixels of message payload (SWAP_IMAGE) equal plane ref over rect r. */
static void check_swap_payload(const uint8_t *pl, size_t n, int32_t stage, const spsw_rect_t *r, const spsw_plane_t *ref)
{
    spsw_net_limits_t lim;
    spsw_net_limits_default(&lim);
    spsw__msg_image_t m;
    assert_int_equal(spsw__dec_swap_image(pl, n, &lim, &m), 0);
    assert_int_equal(m.kdnode, stage);
    assert_int_equal(m.token, NSESSION);
    assert_memory_equal(&m.rect, r, sizeof *r);
    spsw_plane_t got;
    assert_int_equal(spsw_plane_alloc(&got, r, NULL), 0);
    assert_int_equal(spsw_plane_merge_sparse(&got, r, m.enc, m.enc_len, 0, SPSW_MODE_COMPOSITE), 0);
    for (int y = 0; y < r->h; y++)
        for (int x = 0; x < 4 * r->w; x++) {
            const float a = got.rgba[(size_t)y * got.stride + (size_t)x];
            const float e = ref->rgba[(size_t)(y + r->y - ref->y) * ref->stride + 4 * (size_t)(r->x - ref->x) + (size_t)x];
            if (a != e) fail_msg("swap image differs at row %d float %d: %g vs %g", y, x, a, e);
        }
    spsw_plane_free(&got, NULL);
}

static void test_node_swap(void **st)
{
    (void)st;
    nworld_t w;
    nworld_up(&w);
    spsw_swap_schedule_t sc;
    assert_int_equal(spsw_partition_swap_schedule(w.p, 0, &sc), 0);
    assert_int_equal(sc.nrounds, 1);
    assert_int_equal(sc.round[0].partner, 1);
    spsw_box_t whole, b0, b1;
    assert_int_equal(spsw_partition_subtree_box(w.p, 0, &whole), 0);
    spsw_partition_box(w.p, 0, &b0, NULL);
    spsw_partition_box(w.p, 1, &b1, NULL);
    /* the oracle: both boxes over the whole region, and their over */
    spsw_rect_t WR;
    assert_int_equal(spsw_box_footprint(&w.f, &whole, &WR), 0);
    spsw_plane_t A, B, O;
    assert_int_equal(spsw_plane_alloc(&A, &WR, NULL), 0);
    assert_int_equal(spsw_plane_alloc(&B, &WR, NULL), 0);
    assert_int_equal(spsw_plane_alloc(&O, &WR, NULL), 0);
    spsw_renderer_t *rr;
    assert_int_equal(spsw_renderer_create(&rr, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(rr, w.tf), 0);
    assert_int_equal(spsw_render_box(rr, w.v, &w.f, &b0, &A), 0);
    assert_int_equal(spsw_render_box(rr, w.v, &w.f, &b1, &B), 0);
    spsw_renderer_destroy(rr);
    const int f1 = spsw_partition_front_child(w.p, 0, &w.f) == 1;
    assert_int_equal(f1 ? spsw_composite_over(&B, &A, &O) : spsw_composite_over(&A, &B, &O), 0);
    spsw_rect_t mine, theirs;
    spsw_rect_half(&WR, sc.round[0].keep, &mine);
    spsw_rect_half(&WR, 1 - sc.round[0].keep, &theirs);
    assert_true(mine.w > 0 && theirs.w > 0);
    spsw_net_stats_t s0, s1;

    /* 1. a swap FRAME before any plan fails the frame (ERROR), no hang */
    frame_msg_c(&w, 1, SPSW_COMPOSITING_SWAP);
    npoll(&w);
    assert_int_equal(w.r.errors, 1);
    assert_int_equal(w.r.to_swap, 0);
    /* 2. hostile plans are dropped: another session, the node itself as
     *    partner, a partner outside the cluster, a region without its box */
    spsw_node_get_stats(w.node, &s0);
    swap_plan_msg(&w, &sc, NSESSION + 1, 1, &whole);
    swap_plan_msg(&w, &sc, NSESSION, 0, &whole);
    swap_plan_msg(&w, &sc, NSESSION, 2, &whole);
    spsw_box_t small = b1;
    swap_plan_msg(&w, &sc, NSESSION, 1, &small);
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped, s0.dropped + 4);
    frame_msg_c(&w, 2, SPSW_COMPOSITING_SWAP);
    npoll(&w);
    assert_int_equal(w.r.errors, 2); /* still no plan */
    /* 3. the right plan; a second one (after a replacement) replaces it;
     *    a bad one later is dropped and the plan stays */
    swap_plan_msg(&w, &sc, NSESSION, 1, &whole);
    npoll(&w);
    spsw_node_get_stats(w.node, &s0);
    swap_plan_msg(&w, &sc, NSESSION, 1, &whole);
    swap_plan_msg(&w, &sc, NSESSION, 0, &whole);
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped, s0.dropped + 1);
    /* 4. frame 3: the half given away is box 0's pixels, exactly */
    frame_msg_c(&w, 3, SPSW_COMPOSITING_SWAP);
    npoll(&w);
    assert_int_equal(w.r.to_swap, 1);
    assert_int_equal(w.r.pieces, 0);
    check_swap_payload(w.r.half, w.r.half_len, 0, &theirs, &A);
    /* 5. hostile images: wrong token, a sender the plan does not name, a
     *    stage not in the plan, the fold and the piece stage, the other
     *    half's rect, a stale frame: all dropped, the frame waits */
    const spsw_plane_t bm = view_of(&B, &mine), bt = view_of(&B, &theirs);
    spsw_node_get_stats(w.node, &s0);
    swap_image(&w, 3, 1, 0, NSESSION + 1, &bm);
    swap_image(&w, 3, 5, 0, NSESSION, &bm);
    swap_image(&w, 3, 1, 1, NSESSION, &bm);
    swap_image(&w, 3, 1, SPSW__SWAP_FOLD, NSESSION, &bm);
    swap_image(&w, 3, 1, SPSW__SWAP_PIECE, NSESSION, &bm);
    swap_image(&w, 3, 1, 0, NSESSION, &bt);
    swap_image(&w, 2, 1, 0, NSESSION, &bm);
    npoll(&w);
    spsw_node_get_stats(w.node, &s1);
    assert_int_equal(s1.dropped, s0.dropped + 7);
    assert_int_equal(w.r.pieces, 0);
    /* 6. the right one: the piece is the over of both boxes, exactly */
    swap_image(&w, 3, 1, 0, NSESSION, &bm);
    npoll(&w);
    assert_int_equal(w.r.pieces, 1);
    assert_int_equal(w.r.last_frame, 3);
    check_swap_payload(w.r.piece, w.r.piece_len, SPSW__SWAP_PIECE, &mine, &O);
    /* 7. the partner is faster: frame 4's half before frame 4's FRAME */
    swap_image(&w, 4, 1, 0, NSESSION, &bm);
    npoll(&w);
    frame_msg_c(&w, 4, SPSW_COMPOSITING_SWAP);
    npoll(&w);
    assert_int_equal(w.r.pieces, 2);
    check_swap_payload(w.r.piece, w.r.piece_len, SPSW__SWAP_PIECE, &mine, &O);
    /* 8. a tree frame after swap frames still merges the tree way */
    frame_msg(&w, 5);
    npoll(&w);
    peer_image(&w, 5, 1, &w.pl[1]);
    npoll(&w);
    assert_int_equal(w.r.images, 1);
    check_final(&w);
    spsw_plane_free(&A, NULL);
    spsw_plane_free(&B, NULL);
    spsw_plane_free(&O, NULL);
    nworld_down(&w);
}

/* Binary swap at the server: each node gets one SWAP_PLAN; a swap frame
 * completes with every piece placed where its schedule says; a piece of
 * another rect, without the session's token, of an older frame, twice, or
 * from a node that folds is a counted drop (and a missing piece fails the
 * frame by its deadline, blaming the pieces); auto and one node fall back
 * as documented. */
static void test_swap_frames(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    rig_t r;
    spsw_server_t *s = rig_started(&r, &v, &tf);
    for (int i = 0; i < NN; i++) {
        assert_int_equal(r.have_plan[i], 1);
        assert_int_equal(r.plan[i].nrounds, 2); /* 4 nodes: no fold */
        assert_int_equal(r.plan[i].fold_to, -1);
    }
    assert_int_equal(spsw_server_last_compositing(s), SPSW_COMPOSITING_TREE);
    assert_int_equal(spsw_server_set_compositing(s, (spsw_compositing_t)7), SPSW_EINVAL);
    assert_int_equal(spsw_server_set_compositing(s, SPSW_COMPOSITING_SWAP), 0);
    assert_int_equal(spsw_server_get_compositing(s), SPSW_COMPOSITING_SWAP);
    /* 1. a clean swap frame: the pieces tile the region */
    frame(s, 0, NULL);
    assert_int_equal(spsw_server_last_compositing(s), SPSW_COMPOSITING_SWAP);
    assert_int_equal(r.pieces, NN);
    spsw_camera_t cam;
    int dom[3] = {16, 16, 16};
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 30, 20, 0, 0, W, H), 0);
    const spsw_plane_t *base;
    assert_int_equal(spsw_server_last_base(s, &base, NULL), 0);
    long covered = 0;
    for (int i = 0; i < NN; i++) {
        spsw_rect_t pr;
        swap_piece_rect(&r, i, &cam, &pr);
        for (int y = pr.y; y < pr.y + pr.h; y++)
            for (int x = pr.x; x < pr.x + pr.w; x++) {
                assert_true(x >= base->x && y >= base->y && x < base->x + base->w && y < base->y + base->h);
                const float *q = base->rgba + (size_t)(y - base->y) * base->stride + 4 * (size_t)(x - base->x);
                /* (the server finishes nothing in composite mode: the pieces as sent) */
                if (q[0] != 0.1f * (float)(i + 1)) fail_msg("piece of node %d wrong at (%d, %d): %g", i, x, y, q[0]);
                covered++;
            }
    }
    assert_int_equal(covered, (long)base->w * base->h); /* the pieces tile the whole region */
    /* 2. hostile pieces: each dropped and counted; the frame fails by its
     *    deadline naming the missing piece, and the next one works again */
    const int faults[] = {S_RECT, S_TOKEN, S_STALE};
    for (size_t k = 0; k < sizeof faults / sizeof faults[0]; k++) {
        spsw_net_stats_t s0, s1;
        spsw_server_get_stats(s, &s0);
        r.f_node = 2;
        r.f_what = faults[k];
        frame(s, SPSW_ETIMEOUT, "swap piece missing");
        spsw_server_get_stats(s, &s1);
        assert_int_equal(s1.dropped, s0.dropped + 1);
        r.f_node = -1;
        r.f_what = F_NONE;
        frame(s, 0, NULL);
    }
    /* 3. a duplicate piece is dropped, the frame completes */
    {
        spsw_net_stats_t s0, s1;
        spsw_server_get_stats(s, &s0);
        r.f_node = 1;
        r.f_what = S_DUP;
        frame(s, 0, NULL);
        spsw_server_get_stats(s, &s1);
        assert_int_equal(s1.dropped_unexpected, s0.dropped_unexpected + 1);
        r.f_node = -1;
        r.f_what = F_NONE;
    }
    /* 4. auto on this small base plane picks the tree */
    assert_int_equal(spsw_server_set_compositing(s, SPSW_COMPOSITING_AUTO), 0);
    frame(s, 0, NULL);
    assert_int_equal(spsw_server_last_compositing(s), SPSW_COMPOSITING_TREE);
    rig_finish(&r, s, v, tf);
    /* the rule's corners */
    assert_true(spsw__srv_auto_swap(4, 512.0 * 512.0));
    assert_false(spsw__srv_auto_swap(3, 1e7));
    assert_false(spsw__srv_auto_swap(16, 511.0 * 512.0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frames),
        cmocka_unit_test(test_frames_dtypes),
        cmocka_unit_test(test_every_step),
        cmocka_unit_test(test_killed_node),
        cmocka_unit_test(test_startup),
        cmocka_unit_test(test_replace_node),
        cmocka_unit_test(test_frame_blamed),
        cmocka_unit_test(test_insitu_partial),
        cmocka_unit_test(test_node_frames),
        cmocka_unit_test(test_node_dtypes),
        cmocka_unit_test(test_node_events),
        cmocka_unit_test(test_node_retarget),
        cmocka_unit_test(test_node_partial),
        cmocka_unit_test(test_node_swap),
        cmocka_unit_test(test_swap_frames),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
