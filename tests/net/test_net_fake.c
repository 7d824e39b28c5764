/* cmocka: fake peers speaking the wire protocol by hand (issue 12).
 *
 * Server side, fake nodes on raw DEALER sockets:
 *   - a spoofed sender field with a valid rect and a DONE is dropped (the
 *     frame fails by its deadline instead of completing with the spoof);
 *   - a valid current-frame IMAGE from a node that is not the tree's root
 *     is not taken as the final image;
 *   - a duplicate REGISTER and an extra node are dropped, frames go on;
 *   - a real final image above max_msg_bytes (ZMQ_MAXMSGSIZE) fails the
 *     frame cleanly;
 *   - STEP codec: every malformed STEP is dropped and counted, a valid one
 *     is taken (its value range shows in spsw_server_insitu_range).
 * Node side, a fake server on a raw ROUTER socket:
 *   - BLOCK offset/total checks: a wrong total, an out-of-order chunk and a
 *     chunk past the end are dropped; READY comes only once the block is
 *     complete in order;
 *   - AT_STEP codec: short, long and frame-0 AT_STEPs are dropped.
 * Waits are on events (a counter reaching a value, a message arriving)
 * under generous outer deadlines; the only timeouts that must expire are
 * the server's frame deadlines of the cases that must fail. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zmq.h>

#include "proto.h"
#include "spsw_net.h"

#define W 48
#define H 48
#define DEADLINE_MS 20000.0 /* outer deadline of every wait for an event */

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* ------------------------------------------------------------ fake nodes */
typedef struct fake {
    void *ctx, *s;
    int index;
    spsw__msg_assign_t a;
} fake_t;

/* One message (header parsed); -1 when none within ms. */
static int fake_recv(void *sock, spsw__hdr_t *h, uint8_t **pl, size_t *n, int ms)
{
    zmq_pollitem_t it = {sock, 0, ZMQ_POLLIN, 0};
    if (zmq_poll(&it, 1, ms) <= 0) return -1;
    zmq_msg_t m;
    zmq_msg_init(&m);
    assert_true(zmq_msg_recv(&m, sock, 0) >= 0);
    size_t len = zmq_msg_size(&m);
    assert_int_equal(spsw__hdr_parse(zmq_msg_data(&m), len, 1 << 28, h), SPSW__OK);
    *n = len - SPSW__HDR_SIZE;
    *pl = malloc(*n ? *n : 1);
    memcpy(*pl, (uint8_t *)zmq_msg_data(&m) + SPSW__HDR_SIZE, *n);
    zmq_msg_close(&m);
    if (h->type == SPSW__MSG_SWAP_PLAN) { /* (after ASSIGN with 2+ nodes: well formed, then skipped) */
        spsw_net_limits_t l;
        spsw_net_limits_default(&l);
        spsw__msg_swap_plan_t sp;
        assert_int_equal(spsw__dec_swap_plan(*pl, *n, &l, &sp), 0);
        free(*pl);
        return fake_recv(sock, h, pl, n, ms);
    }
    return h->type;
}

static void fake_send(fake_t *f, const spsw__wbuf_t *w) { assert_true(zmq_send(f->s, w->p, w->len, 0) >= 0); }

static void fake_connect(fake_t *f, const char *ep)
{
    memset(f, 0, sizeof *f);
    f->ctx = zmq_ctx_new();
    f->s = zmq_socket(f->ctx, ZMQ_DEALER);
    int linger = 0;
    zmq_setsockopt(f->s, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_connect(f->s, ep), 0);
}

static void fake_close(fake_t *f)
{
    zmq_close(f->s);
    zmq_ctx_term(f->ctx);
}

/* Register (file mode, or in situ with the whole 16^3 domain), take ASSIGN
 * and the BLOCKs, send READY. */
static void fake_join(fake_t *f, int insitu)
{
    spsw__msg_register_t m;
    memset(&m, 0, sizeof m);
    m.pid = 4242;
    snprintf(m.host, sizeof m.host, "fakehost");
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:9");
    if (insitu) {
        m.flags = SPSW__REG_INSITU;
        for (int d = 0; d < 3; d++) {
            m.owned.lo[d] = m.array.lo[d] = 0;
            m.owned.hi[d] = m.array.hi[d] = 16;
            m.domain[d] = 16;
            m.spacing[d] = 1;
        }
        m.dtype = SPSW_U8;
    }
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    fake_send(f, &w);
    spsw__hdr_t h;
    uint8_t *pl;
    size_t n;
    spsw_net_limits_t l;
    spsw_net_limits_default(&l);
    assert_int_equal(fake_recv(f->s, &h, &pl, &n, (int)DEADLINE_MS), SPSW__MSG_ASSIGN);
    assert_int_equal(spsw__dec_assign(pl, n, &l, &f->a), 0);
    free(pl);
    f->index = f->a.index;
    uint64_t got = 0;
    while (got < f->a.block_bytes) {
        assert_int_equal(fake_recv(f->s, &h, &pl, &n, (int)DEADLINE_MS), SPSW__MSG_BLOCK);
        got += n - 16;
        free(pl);
    }
    w.len = 0;
    spsw__enc_simple(&w, SPSW__MSG_READY, 0, f->index);
    fake_send(f, &w);
    spsw__wbuf_free(&w);
}

typedef struct jarg {
    fake_t *f;
    const char *ep;
    int insitu;
} jarg_t;

static void *join_main(void *arg)
{
    jarg_t *j = arg;
    fake_connect(j->f, j->ep);
    fake_join(j->f, j->insitu);
    return NULL;
}

/* Start a server of `nodes` fake nodes (threads join while it starts). */
static const spsw_net_limits_t *rig_limits; /* NULL: defaults */
static spsw_server_t *fake_rig(fake_t *f, int nodes, int insitu, const spsw_volume_t *v, int frame_timeout_ms)
{
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    if (rig_limits) so.limits = *rig_limits;
    so.volume = insitu ? NULL : v;
    so.nodes = nodes;
    so.frame_timeout_ms = frame_timeout_ms;
    so.startup_timeout_ms = (int)DEADLINE_MS;
    spsw_server_t *srv;
    char err[256];
    assert_int_equal(spsw_server_create(&srv, &so, err, sizeof err), 0);
    if (insitu) assert_int_equal(spsw_server_insitu_enable(srv, 1), 0);
    pthread_t jt[4];
    jarg_t ja[4];
    for (int i = 0; i < nodes; i++) {
        ja[i] = (jarg_t){&f[i], spsw_server_endpoint(srv), insitu};
        assert_int_equal(pthread_create(&jt[i], NULL, join_main, &ja[i]), 0);
    }
    int rc = spsw_server_start(srv);
    for (int i = 0; i < nodes; i++) pthread_join(jt[i], NULL);
    if (rc) fprintf(stderr, "server start: %s\n", spsw_server_errmsg(srv));
    assert_int_equal(rc, 0);
    return srv;
}

typedef struct fwork {
    spsw_server_t *srv;
    spsw_camera_t cam;
    int rc;
    char msg[1024];
} fwork_t;

static void *frame_main(void *arg)
{
    fwork_t *w = arg;
    static uint8_t px[W * H * 4];
    w->rc = spsw_server_render_frame(w->srv, &w->cam, NULL, px, W * 4, NULL);
    snprintf(w->msg, sizeof w->msg, "%s", spsw_server_errmsg(w->srv));
    return NULL;
}

/* The next FRAME's id (TF skipped). */
static uint32_t fake_next_frame(fake_t *f)
{
    for (;;) {
        spsw__hdr_t h;
        uint8_t *pl;
        size_t n;
        int t = fake_recv(f->s, &h, &pl, &n, (int)DEADLINE_MS);
        if (t >= 0) free(pl);
        assert_true(t == SPSW__MSG_TF || t == SPSW__MSG_FRAME);
        if (t == SPSW__MSG_FRAME) return h.frame;
    }
}

/* A valid final image for the server: a 2x2 opaque patch at the corner of
 * the base plane. */
static void valid_image(spsw__wbuf_t *w, uint32_t fr, int32_t sender, int32_t kdnode, uint64_t token)
{
    spsw_rect_t r = {0, 0, 2, 2};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    for (int i = 0; i < 16; i++) p.rgba[i] = 1.0f;
    w->len = 0;
    spsw__enc_image_tok(w, fr, sender, kdnode, token, &p);
    spsw_plane_free(&p, NULL);
}

/* A valid final image and DONE of frame fr from fake node f (the root). */
static void answer_frame(fake_t *f, spsw__wbuf_t *w, uint32_t fr)
{
    valid_image(w, fr, f->index, f->a.target_kdnode, f->a.session);
    fake_send(f, w);
    w->len = 0;
    spsw__enc_done(w, fr, f->index, 1, 1);
    fake_send(f, w);
}

/* The data of every case: a 16^3 sphere and the default TF. */
static void sphere_and_tf(spsw_volume_t **v, spsw_tf_t **tf)
{
    assert_int_equal(spsw_volume_synthetic(v, "sphere", 16, NULL), 0);
    assert_int_equal(spsw_tf_create_default(tf, 0, 255, NULL), 0);
}

/* A frame of srv for frame_main: the sphere's usual view. */
static void frame_work(fwork_t *fw, spsw_server_t *srv)
{
    memset(fw, 0, sizeof *fw);
    fw->srv = srv;
    int dom[3] = {16, 16, 16};
    spsw_camera_orbit(&fw->cam, dom, NULL, 30, 20, 0, 0, W, H);
}

static void test_spoofed_sender_valid_rect(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    sphere_and_tf(&v, &tf);
    fake_t f;
    spsw_server_t *srv = fake_rig(&f, 1, 0, v, 1500);
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    fwork_t fw;
    frame_work(&fw, srv);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw_net_stats_t s0, s1;
    spsw_server_get_stats(srv, &s0);

    /* 1. a perfectly valid IMAGE and DONE, but with another node's sender
     *    field: both dropped, so the frame fails by its deadline */
    pthread_t ft;
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f);
    valid_image(&w, fr, f.index + 3, f.a.target_kdnode, f.a.session);
    fake_send(&f, &w);
    w.len = 0;
    spsw__enc_done(&w, fr, f.index + 3, 1, 1);
    fake_send(&f, &w);
    pthread_join(ft, NULL);
    if (fw.rc != SPSW_ETIMEOUT) fprintf(stderr, "spoofed sender: rc %d: %s\n", fw.rc, fw.msg);
    assert_int_equal(fw.rc, SPSW_ETIMEOUT);
    assert_non_null(strstr(fw.msg, "node 0 (pid 4242 on fakehost"));
    spsw_server_get_stats(srv, &s1);
    assert_true(s1.dropped_malformed >= s0.dropped_malformed + 2);

    /* 2. the same messages with the right sender complete the next frame, and
     *    the server's base plane is the fake's image (the oracle can pass) */
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    fr = fake_next_frame(&f);
    answer_frame(&f, &w, fr);
    pthread_join(ft, NULL);
    if (fw.rc != 0) fprintf(stderr, "valid sender: rc %d: %s\n", fw.rc, fw.msg);
    assert_int_equal(fw.rc, 0);
    const spsw_plane_t *base;
    assert_int_equal(spsw_server_last_base(srv, &base, NULL), 0);
    assert_int_equal(base->w, 2);
    assert_int_equal(base->h, 2);
    assert_true(base->rgba[3] == 1.0f);

    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* Issue 14, defect 2: a final IMAGE whose rect passes a 32-bit check only by
 * overflowing (x = INT32_MAX, w = 1) is dropped as malformed: the frame fails
 * by its deadline (no UB, no blank frame taken), the next frame succeeds. */
static void test_overflowing_rect(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    sphere_and_tf(&v, &tf);
    fake_t f;
    spsw_server_t *srv = fake_rig(&f, 1, 0, v, 1500);
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    fwork_t fw;
    frame_work(&fw, srv);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    /* the last: an in-range rect without this session's token (issue 14, defect 1: a local process
     * that never got an ASSIGN cannot pass an image off as the root's) */
    const int32_t forged[][2] = {{INT32_MAX, 0}, {0, INT32_MAX}, {INT32_MAX - 1, INT32_MAX - 1}, {0, 0}};
    for (size_t c = 0; c < sizeof forged / sizeof forged[0]; c++) {
        spsw_net_stats_t s0, s1;
        spsw_server_get_stats(srv, &s0);
        pthread_t ft;
        assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
        uint32_t fr = fake_next_frame(&f);
        float px[4] = {1, 1, 1, 1};
        spsw_plane_t p = {forged[c][0], forged[c][1], 2, 2, 8, NULL};
        float four[16];
        for (int i = 0; i < 16; i++) four[i] = px[i % 4];
        p.rgba = four;
        w.len = 0;
        const uint64_t tok = forged[c][0] == 0 && forged[c][1] == 0 ? f.a.session ^ 0x5a5a : f.a.session;
        spsw__enc_image_tok(&w, fr, f.index, f.a.target_kdnode, tok, &p);
        assert_int_equal(w.err, 0);
        fake_send(&f, &w);
        w.len = 0;
        spsw__enc_done(&w, fr, f.index, 1, 1);
        fake_send(&f, &w);
        pthread_join(ft, NULL);
        if (fw.rc != SPSW_ETIMEOUT) fprintf(stderr, "forged rect: rc %d: %s\n", fw.rc, fw.msg);
        assert_int_equal(fw.rc, SPSW_ETIMEOUT);
        assert_non_null(strstr(fw.msg, "final image missing"));
        spsw_server_get_stats(srv, &s1);
        assert_true(s1.dropped_malformed >= s0.dropped_malformed + 1);
    }
    /* a valid image completes the next frame */
    pthread_t ft;
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f);
    answer_frame(&f, &w, fr);
    pthread_join(ft, NULL);
    assert_int_equal(fw.rc, 0);
    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* Two fake nodes: only the root's (target -1) IMAGE is the final image. */
static void test_image_from_wrong_peer(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    sphere_and_tf(&v, &tf);
    fake_t f[2];
    spsw_server_t *srv = fake_rig(f, 2, 0, v, 1500);
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    int root = f[0].a.target == -1 ? 0 : 1, leaf = 1 - root;
    assert_int_equal(f[root].a.target, -1);
    assert_int_equal(f[leaf].a.target, f[root].index);
    fwork_t fw;
    frame_work(&fw, srv);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw_net_stats_t s0, s1;
    spsw_server_get_stats(srv, &s0);

    /* the leaf sends a valid current-frame IMAGE to the server, both send DONE */
    pthread_t ft;
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f[0]);
    assert_int_equal(fake_next_frame(&f[1]), fr);
    valid_image(&w, fr, f[leaf].index, f[root].a.target_kdnode, f[root].a.session);
    fake_send(&f[leaf], &w);
    for (int i = 0; i < 2; i++) {
        w.len = 0;
        spsw__enc_done(&w, fr, f[i].index, 1, 1);
        fake_send(&f[i], &w);
    }
    pthread_join(ft, NULL);
    if (fw.rc != SPSW_ETIMEOUT) fprintf(stderr, "wrong peer: rc %d: %s\n", fw.rc, fw.msg);
    assert_int_equal(fw.rc, SPSW_ETIMEOUT);
    spsw_server_get_stats(srv, &s1);
    assert_true(s1.dropped_unexpected >= s0.dropped_unexpected + 1);

    /* the same image from the root completes the next frame */
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    fr = fake_next_frame(&f[0]);
    assert_int_equal(fake_next_frame(&f[1]), fr);
    valid_image(&w, fr, f[root].index, f[root].a.target_kdnode, f[root].a.session);
    fake_send(&f[root], &w);
    for (int i = 0; i < 2; i++) {
        w.len = 0;
        spsw__enc_done(&w, fr, f[i].index, 1, 1);
        fake_send(&f[i], &w);
    }
    pthread_join(ft, NULL);
    if (fw.rc != 0) fprintf(stderr, "root image: rc %d: %s\n", fw.rc, fw.msg);
    assert_int_equal(fw.rc, 0);

    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f[0]);
    fake_close(&f[1]);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* A second REGISTER from a registered node, and an extra node once all are
 * registered: both dropped as unexpected, no second ASSIGN, and frames go on. */
static void test_duplicate_and_extra_register(void **st)
{
    (void)st;
    spsw_volume_t *v;
    spsw_tf_t *tf;
    sphere_and_tf(&v, &tf);
    fake_t f, x;
    spsw_server_t *srv = fake_rig(&f, 1, 0, v, 5000);
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    spsw_net_stats_t s0, s1;
    spsw_server_get_stats(srv, &s0);
    spsw__msg_register_t m;
    memset(&m, 0, sizeof m);
    m.pid = 99;
    snprintf(m.host, sizeof m.host, "again");
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:9");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    fake_send(&f, &w); /* duplicate */
    fake_connect(&x, spsw_server_endpoint(srv));
    fake_send(&x, &w); /* extra */
    double end = now_ms() + DEADLINE_MS;
    do {
        spsw_server_poll(srv, 10);
        spsw_server_get_stats(srv, &s1);
        if (now_ms() > end) fail_msg("duplicate/extra REGISTER not dropped");
    } while (s1.dropped_unexpected < s0.dropped_unexpected + 2);
    spsw_server_node_info_t ni;
    assert_int_equal(spsw_server_node_info(srv, 0, &ni), 0);
    assert_int_equal(ni.pid, 4242); /* still the first registration */
    assert_string_equal(ni.host, "fakehost");
    /* the extra peer got nothing (no ASSIGN) while the registered node renders */
    fwork_t fw;
    frame_work(&fw, srv);
    pthread_t ft;
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f); /* the duplicate brought no second ASSIGN: FRAME comes next */
    answer_frame(&f, &w, fr);
    pthread_join(ft, NULL);
    assert_int_equal(fw.rc, 0);
    /* the extra peer got no ASSIGN: only an ERROR that says why (issue 14,
     * defect 3: a refused node is told, instead of waiting for its timeout) */
    spsw__hdr_t h;
    uint8_t *pl;
    size_t n;
    assert_int_equal(fake_recv(x.s, &h, &pl, &n, (int)DEADLINE_MS), SPSW__MSG_ERROR);
    int32_t code;
    char msg[SPSW__STR_MAX + 1];
    assert_int_equal(spsw__dec_error(pl, n, &code, msg, sizeof msg), 0);
    free(pl);
    assert_int_equal(code, SPSW_ESTATE);
    if (!strstr(msg, "slots")) fail_msg("refusal: %s", msg);
    assert_int_equal(fake_recv(x.s, &h, &pl, &n, 0), -1); /* and nothing else */
    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f);
    fake_close(&x);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* A real, valid final IMAGE larger than the server's max_msg_bytes (which
 * is also ZMQ_MAXMSGSIZE): libzmq drops the connection before allocating
 * it, so the frame fails by its deadline naming the node -- no crash, no
 * hang, no oversized allocation -- while the same node's small image had
 * completed the frame before. */
static void test_frame_above_maxmsgsize(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 32, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create(&tf, 64, 0, 255, NULL), 0); /* a TF message well below the bound */
    spsw_tf_point_t pt[2] = {{0, 1, 1, 1, 0}, {255, 1, 1, 1, 0.5f}};
    assert_int_equal(spsw_tf_set_points(tf, pt, 2), 0);
    spsw_net_limits_t l;
    spsw_net_limits_default(&l);
    l.max_msg_bytes = 16384;
    rig_limits = &l;
    fake_t f;
    spsw_server_t *srv = fake_rig(&f, 1, 0, v, 1500);
    rig_limits = NULL;
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    fwork_t fw;
    memset(&fw, 0, sizeof fw);
    fw.srv = srv;
    int dom[3] = {32, 32, 32};
    spsw_camera_orbit(&fw.cam, dom, NULL, 30, 20, 0, 0, W, H);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    /* 1. a small image: the frame completes */
    pthread_t ft;
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f);
    answer_frame(&f, &w, fr);
    pthread_join(ft, NULL);
    if (fw.rc) fprintf(stderr, "small image: %s\n", fw.msg);
    assert_int_equal(fw.rc, 0);
    const spsw_plane_t *base;
    const spsw_factor_t *fac;
    assert_int_equal(spsw_server_last_base(srv, &base, &fac), 0);
    /* 2. a valid image of 34x34 pixels: 18.5 KB, above the 16 KiB bound */
    assert_true(fac->width >= 34 && fac->height >= 34);
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    fr = fake_next_frame(&f);
    spsw_rect_t r = {0, 0, 34, 34};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    for (int i = 0; i < 34 * 34 * 4; i++) p.rgba[i] = 0.5f;
    w.len = 0;
    spsw__enc_image_tok(&w, fr, f.index, f.a.target_kdnode, f.a.session, &p);
    assert_true(w.len > l.max_msg_bytes);
    fake_send(&f, &w);
    w.len = 0;
    spsw__enc_done(&w, fr, f.index, 1, 1);
    fake_send(&f, &w);
    pthread_join(ft, NULL);
    if (fw.rc != SPSW_ETIMEOUT) fprintf(stderr, "oversized image: rc %d: %s\n", fw.rc, fw.msg);
    assert_int_equal(fw.rc, SPSW_ETIMEOUT);
    assert_non_null(strstr(fw.msg, "node 0 (pid 4242 on fakehost"));
    spsw_plane_free(&p, NULL);
    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* STEP payload (lib/net/insitu.c, docs/PROTOCOL.md): u64 step, u32 every,
 * u32 flags, f64 t_ms, f64 vmin, f64 vmax; flag 1 = value range valid. */
static void enc_step(spsw__wbuf_t *w, int32_t sender, uint64_t step, uint32_t every, uint32_t flags, double vmin,
                     double vmax, int extra)
{
    w->len = 0;
    spsw__msg_begin(w, SPSW__MSG_STEP, 0, sender);
    spsw__put_u64(w, step);
    spsw__put_u32(w, every);
    spsw__put_u32(w, flags);
    if (extra >= 0) spsw__put_f64(w, 0.0);
    else spsw__put_u32(w, 0); /* 4 bytes short */
    spsw__put_f64(w, vmin);
    spsw__put_f64(w, vmax);
    for (int i = 0; i < extra; i++) spsw__put_u8(w, 0);
    spsw__msg_finish(w);
}

/* Poll the server until its malformed-drop counter reaches want. */
static void wait_srv_malformed(spsw_server_t *srv, uint64_t want)
{
    spsw_net_stats_t s;
    double end = now_ms() + DEADLINE_MS;
    for (;;) {
        spsw_server_poll(srv, 10);
        spsw_server_get_stats(srv, &s);
        if (s.dropped_malformed >= want) break;
        if (now_ms() > end) fail_msg("server dropped %llu malformed messages, expected %llu",
                                     (unsigned long long)s.dropped_malformed, (unsigned long long)want);
    }
    assert_int_equal(s.dropped_malformed, want);
}

static void test_step_codec(void **st)
{
    (void)st;
    fake_t f;
    spsw_server_t *srv = fake_rig(&f, 1, 1, NULL, 2000);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    double lo, hi;
    assert_int_equal(spsw_server_insitu_range(srv, &lo, &hi), SPSW_ESTATE); /* no report yet */

    /* a valid report with a value range is taken */
    enc_step(&w, f.index, 10, 5, 1, 2.0, 7.0, 0);
    fake_send(&f, &w);
    double end = now_ms() + DEADLINE_MS;
    while (spsw_server_insitu_range(srv, &lo, &hi) != 0) {
        spsw_server_poll(srv, 10);
        if (now_ms() > end) fail_msg("a valid STEP was not taken");
    }
    assert_true(lo == 2.0 && hi == 7.0);

    spsw_net_stats_t s0;
    spsw_server_get_stats(srv, &s0);
    uint64_t want = s0.dropped_malformed;
    struct { uint64_t step; uint32_t every, flags; double vmin, vmax; int extra; const char *what; } bad[] = {
        {20, 5, 1, 0.0, 99.0, -1, "4 bytes short"},
        {20, 5, 1, 0.0, 99.0, 1, "one byte too many"},
        {20, 0, 1, 0.0, 99.0, 0, "every = 0"},
        {20, 5, 1u | 64u, 0.0, 99.0, 0, "unknown flag"},
        {20, 5, 1, 9.0, 3.0, 0, "vmin > vmax"},
        {20, 5, 1, NAN, 3.0, 0, "vmin NaN"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        enc_step(&w, f.index, bad[i].step, bad[i].every, bad[i].flags, bad[i].vmin, bad[i].vmax, bad[i].extra);
        fake_send(&f, &w);
        wait_srv_malformed(srv, ++want);
        /* none of them changed the reported range */
        assert_int_equal(spsw_server_insitu_range(srv, &lo, &hi), 0);
        if (!(lo == 2.0 && hi == 7.0)) fail_msg("bad STEP (%s) changed the range to %g..%g", bad[i].what, lo, hi);
    }
    /* and a valid one still is taken afterwards */
    enc_step(&w, f.index, 30, 5, 1, 1.0, 3.0, 0);
    fake_send(&f, &w);
    end = now_ms() + DEADLINE_MS;
    for (;;) {
        spsw_server_poll(srv, 10);
        assert_int_equal(spsw_server_insitu_range(srv, &lo, &hi), 0);
        if (lo == 1.0 && hi == 3.0) break;
        if (now_ms() > end) fail_msg("the valid STEP after the bad ones was not taken");
    }
    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    fake_close(&f);
}

/* ------------------------------------------------------------ fake server */
typedef struct fsrv {
    void *ctx, *s;
    char ep[128];
    uint8_t id[256];
    size_t idlen;
} fsrv_t;

static void fsrv_open(fsrv_t *fs)
{
    memset(fs, 0, sizeof *fs);
    fs->ctx = zmq_ctx_new();
    fs->s = zmq_socket(fs->ctx, ZMQ_ROUTER);
    int linger = 0;
    zmq_setsockopt(fs->s, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_bind(fs->s, "tcp://127.0.0.1:*"), 0);
    size_t n = sizeof fs->ep;
    assert_int_equal(zmq_getsockopt(fs->s, ZMQ_LAST_ENDPOINT, fs->ep, &n), 0);
}

static void fsrv_close(fsrv_t *fs)
{
    zmq_close(fs->s);
    zmq_ctx_term(fs->ctx);
}

/* Non-blocking: the next message from the node (its identity kept), or -1. */
static int fsrv_try_recv(fsrv_t *fs, spsw__hdr_t *h)
{
    zmq_msg_t id, m;
    zmq_msg_init(&id);
    if (zmq_msg_recv(&id, fs->s, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&id);
        return -1;
    }
    fs->idlen = zmq_msg_size(&id) < sizeof fs->id ? zmq_msg_size(&id) : sizeof fs->id;
    memcpy(fs->id, zmq_msg_data(&id), fs->idlen);
    zmq_msg_close(&id);
    zmq_msg_init(&m);
    assert_true(zmq_msg_recv(&m, fs->s, 0) >= 0);
    assert_int_equal(spsw__hdr_parse(zmq_msg_data(&m), zmq_msg_size(&m), 1 << 28, h), SPSW__OK);
    zmq_msg_close(&m);
    return h->type;
}

static void fsrv_send(fsrv_t *fs, const spsw__wbuf_t *w)
{
    assert_true(zmq_send(fs->s, fs->id, fs->idlen, ZMQ_SNDMORE) >= 0);
    assert_true(zmq_send(fs->s, w->p, w->len, 0) >= 0);
}

/* Drive the node (poll) until the fake server receives a message of `type`
 * (others are skipped); 1 if it came, 0 if `until` (a predicate on the node)
 * became true first. */
typedef int (*node_poll_fn)(void *node, int ms);
static int node_poll_plain(void *n, int ms) { return spsw_node_poll(n, ms); }
static int node_poll_insitu(void *in, int ms) { return spsw_insitu_poll(in, ms); }

static int pump_for(fsrv_t *fs, node_poll_fn poll, void *node, int type)
{
    double end = now_ms() + DEADLINE_MS;
    while (now_ms() < end) {
        int rc = poll(node, 5);
        if (rc < 0) fail_msg("node poll failed: %d (%s)", rc, spsw_strerror(rc));
        spsw__hdr_t h;
        int t;
        while ((t = fsrv_try_recv(fs, &h)) >= 0)
            if (t == type) return 1;
    }
    return 0;
}

/* Poll the node until its malformed-drop counter reaches want; fail if a
 * message of type `forbid` reaches the fake server meanwhile. */
static void pump_until_dropped(fsrv_t *fs, node_poll_fn poll, void *node, spsw_node_t *nd, uint64_t want, int forbid)
{
    double end = now_ms() + DEADLINE_MS;
    spsw_net_stats_t s;
    for (;;) {
        int rc = poll(node, 5);
        if (rc < 0) fail_msg("node poll failed: %d (%s)", rc, spsw_strerror(rc));
        spsw__hdr_t h;
        int t;
        while ((t = fsrv_try_recv(fs, &h)) >= 0)
            if (t == forbid) fail_msg("the node sent message type %d before the block was complete", t);
        spsw_node_get_stats(nd, &s);
        if (s.dropped_malformed >= want) break;
        if (now_ms() > end) fail_msg("node dropped %llu malformed messages, expected %llu",
                                     (unsigned long long)s.dropped_malformed, (unsigned long long)want);
    }
    assert_int_equal(s.dropped_malformed, want);
}

static void fill_assign(spsw__msg_assign_t *a, int insitu)
{
    memset(a, 0, sizeof *a);
    a->index = 0;
    a->nnodes = 1;
    a->session = 0x1234abcdull;
    for (int d = 0; d < 3; d++) {
        a->domain[d] = 8;
        a->spacing[d] = 1;
        a->owned.lo[d] = a->ghost.lo[d] = 0;
        a->owned.hi[d] = a->ghost.hi[d] = 8;
    }
    a->dtype = insitu ? 0 : SPSW_U8;
    a->block_bytes = insitu ? 0 : 512;
    a->kdnodes = 1;
    a->leaf = 0;
    a->target = -1;
    a->target_kdnode = 0;
    a->target_box = a->owned; /* one node: its box is the whole tree */
    a->nmerge = 0;
}

static void enc_block(spsw__wbuf_t *w, uint64_t off, uint64_t total, const uint8_t *data, size_t n)
{
    w->len = 0;
    spsw__msg_begin(w, SPSW__MSG_BLOCK, 0, SPSW__SENDER_SERVER);
    spsw__put_u64(w, off);
    spsw__put_u64(w, total);
    spsw__put_bytes(w, data, n);
    spsw__msg_finish(w);
}

static void test_node_block_checks(void **st)
{
    (void)st;
    fsrv_t fs;
    fsrv_open(&fs);
    spsw_node_opts_t no;
    spsw_node_opts_default(&no);
    no.connect = fs.ep;
    spsw_node_t *n;
    char err[256];
    assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), 0);
    assert_true(pump_for(&fs, node_poll_plain, n, SPSW__MSG_REGISTER));
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__msg_assign_t a;
    fill_assign(&a, 0);
    spsw__enc_assign(&w, &a);
    fsrv_send(&fs, &w);
    uint8_t blk[512];
    for (int i = 0; i < 512; i++) blk[i] = (uint8_t)(i * 7);
    spsw_net_stats_t s0;
    spsw_node_get_stats(n, &s0);
    uint64_t want = s0.dropped_malformed;

    /* a total that is not the assigned block size (a write past the block) */
    enc_block(&w, 256, 1024, blk, 256);
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_plain, n, n, ++want, SPSW__MSG_READY);
    /* the second half first: out of order */
    enc_block(&w, 256, 512, blk + 256, 256);
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_plain, n, n, ++want, SPSW__MSG_READY);
    /* the first half, in order: taken; then the first half again (offset 0
     * instead of 256): out of order */
    enc_block(&w, 0, 512, blk, 256);
    fsrv_send(&fs, &w);
    enc_block(&w, 0, 512, blk, 256);
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_plain, n, n, ++want, SPSW__MSG_READY);
    /* the second half completes the block: READY */
    enc_block(&w, 256, 512, blk + 256, 256);
    fsrv_send(&fs, &w);
    assert_true(pump_for(&fs, node_poll_plain, n, SPSW__MSG_READY));
    spsw_net_stats_t s1;
    spsw_node_get_stats(n, &s1);
    assert_int_equal(s1.dropped_malformed, want);

    spsw__wbuf_free(&w);
    spsw_node_destroy(n);
    fsrv_close(&fs);
}

static void enc_at_step(spsw__wbuf_t *w, uint32_t frame, uint64_t step, int extra, int shrt)
{
    w->len = 0;
    spsw__msg_begin(w, SPSW__MSG_AT_STEP, frame, SPSW__SENDER_SERVER);
    if (shrt) spsw__put_u32(w, (uint32_t)step);
    else spsw__put_u64(w, step);
    for (int i = 0; i < extra; i++) spsw__put_u8(w, 0);
    spsw__msg_finish(w);
}

static void test_at_step_codec(void **st)
{
    (void)st;
    fsrv_t fs;
    fsrv_open(&fs);
    static uint8_t data[8 * 8 * 8];
    spsw_insitu_opts_t io;
    spsw_insitu_opts_default(&io);
    io.node.connect = fs.ep;
    spsw_insitu_block_t b;
    memset(&b, 0, sizeof b);
    b.data = data;
    b.dtype = SPSW_U8;
    for (int d = 0; d < 3; d++) {
        b.owned_lo[d] = 0;
        b.owned_hi[d] = 8;
        b.domain[d] = 8;
    }
    spsw_insitu_t *in;
    char err[256];
    int rc = spsw_insitu_create(&in, &io, &b, err, sizeof err);
    if (rc) fprintf(stderr, "spsw_insitu_create: %s\n", err);
    assert_int_equal(rc, 0);
    spsw_node_t *n = spsw_insitu_node(in);
    assert_true(pump_for(&fs, node_poll_insitu, in, SPSW__MSG_REGISTER));
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__msg_assign_t a;
    fill_assign(&a, 1);
    spsw__enc_assign(&w, &a);
    fsrv_send(&fs, &w);
    assert_true(pump_for(&fs, node_poll_insitu, in, SPSW__MSG_READY));
    spsw_net_stats_t s0;
    spsw_node_get_stats(n, &s0);
    uint64_t want = s0.dropped_malformed;
    enc_at_step(&w, 5, 100, 0, 1); /* 4 bytes instead of 8 */
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_insitu, in, n, ++want, -1);
    enc_at_step(&w, 5, 100, 3, 0); /* trailing bytes */
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_insitu, in, n, ++want, -1);
    enc_at_step(&w, 0, 100, 0, 0); /* frame 0 is never a frame */
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_insitu, in, n, ++want, -1);
    /* a valid AT_STEP is not dropped: the counter stays (checked after a
     * later bad one arrives, so no fixed wait is needed) */
    enc_at_step(&w, 6, 100, 0, 0);
    fsrv_send(&fs, &w);
    enc_at_step(&w, 0, 100, 0, 0);
    fsrv_send(&fs, &w);
    pump_until_dropped(&fs, node_poll_insitu, in, n, ++want, -1);

    spsw__wbuf_free(&w);
    spsw_insitu_destroy(in);
    fsrv_close(&fs);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_spoofed_sender_valid_rect),
        cmocka_unit_test(test_overflowing_rect),
        cmocka_unit_test(test_image_from_wrong_peer),
        cmocka_unit_test(test_duplicate_and_extra_register),
        cmocka_unit_test(test_frame_above_maxmsgsize),
        cmocka_unit_test(test_step_codec),
        cmocka_unit_test(test_node_block_checks),
        cmocka_unit_test(test_at_step_codec),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
