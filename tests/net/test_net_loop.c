/* cmocka: server and nodes in one process (node threads, loopback TCP):
 * images equal spsw_render_image with the same partition, camera and
 * transfer-function changes, a hung node, hostile messages, bounds. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zmq.h>

#include "proto.h"
#include "spsw_net.h"
#include "insitu.h" /* spsw__server_session */

#define W 64
#define H 64

typedef struct nthread {
    pthread_t th;
    spsw_node_t *node;
    atomic_int hang;   /* stop polling (a node that falls silent) */
    atomic_int quit;
    atomic_int parked; /* hang seen: the thread is out of spsw_node_poll */
    atomic_int done;   /* the thread has ended (result set) */
    int result;
} nthread_t;

/* Event waits, under a generous outer deadline (a loaded 2-core machine is
 * slow, never this slow): no fixed sleeps in this suite. */
#define WAIT_DEADLINE_MS 20000.0
static double mono_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}
static void nap(void)
{
    struct timespec ts = {0, 2 * 1000 * 1000};
    nanosleep(&ts, NULL);
}
/* Ask a node thread to stop polling and wait until it has. */
static void park(nthread_t *t)
{
    atomic_store(&t->hang, 1);
    double end = mono_ms() + WAIT_DEADLINE_MS;
    while (!atomic_load(&t->parked) && !atomic_load(&t->done)) {
        if (mono_ms() > end) fail_msg("node thread did not stop polling");
        nap();
    }
}
static void unpark(nthread_t *t)
{
    atomic_store(&t->parked, 0);
    atomic_store(&t->hang, 0);
}
/* After the server is gone: let a node thread end by itself (STOP), within
 * the deadline; then tell it to quit (nodes never assigned get no STOP). */
static void finish(nthread_t *t, int expect_stop)
{
    double end = mono_ms() + (expect_stop ? WAIT_DEADLINE_MS : 0.0);
    while (!atomic_load(&t->done) && mono_ms() < end) nap();
    atomic_store(&t->quit, 1);
    pthread_join(t->th, NULL);
}

static void *node_main(void *arg)
{
    nthread_t *t = arg;
    for (;;) {
        if (atomic_load(&t->quit)) { t->result = 2; break; }
        if (atomic_load(&t->hang)) {
            atomic_store(&t->parked, 1);
            struct timespec ts = {0, 2 * 1000 * 1000};
            nanosleep(&ts, NULL);
            continue;
        }
        int rc = spsw_node_poll(t->node, 20);
        if (rc != 0) { t->result = rc; break; }
    }
    atomic_store(&t->done, 1);
    return NULL;
}

typedef struct rig {
    spsw_volume_t *vol;
    spsw_tf_t *tf;
    spsw_server_t *srv;
    int n;
    nthread_t nt[8];
    char log[8192];
    size_t loglen;
    pthread_mutex_t mu;
} rig_t;

static void logcb(void *user, spsw_log_level_t level, const char *line)
{
    rig_t *r = user;
    (void)level;
    pthread_mutex_lock(&r->mu);
    int k = snprintf(r->log + r->loglen, sizeof r->log - r->loglen, "%s\n", line);
    if (k > 0 && (size_t)k < sizeof r->log - r->loglen) r->loglen += (size_t)k;
    pthread_mutex_unlock(&r->mu);
}

static const spsw_net_curve_t *rig_curve;

static void rig_up(rig_t *r, int n, const spsw_net_limits_t *node_limits, int expect_start_ok)
{
    memset(r, 0, sizeof *r);
    pthread_mutex_init(&r->mu, NULL);
    r->n = n;
    assert_int_equal(spsw_volume_synthetic(&r->vol, "sphere", 32, NULL), 0);
    assert_int_equal(spsw_tf_create_default(&r->tf, 0, 255, NULL), 0);
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.nodes = n;
    so.volume = r->vol;
    so.frame_timeout_ms = 1500;
    so.startup_timeout_ms = expect_start_ok ? 20000 : 1500;
    so.log = logcb;
    so.log_user = r;
    so.limits.chunk_bytes = 4096; /* many chunks per block */
    if (rig_curve) so.curve = *rig_curve;
    char err[256];
    assert_int_equal(spsw_server_create(&r->srv, &so, err, sizeof err), 0);
    for (int i = 0; i < n; i++) {
        spsw_node_opts_t no;
        spsw_node_opts_default(&no);
        no.connect = spsw_server_endpoint(r->srv);
        no.log = logcb;
        no.log_user = r;
        if (node_limits) no.limits = *node_limits;
        if (rig_curve) no.curve = *rig_curve;
        assert_int_equal(spsw_node_create(&r->nt[i].node, &no, err, sizeof err), 0);
        assert_true(strncmp(spsw_node_endpoint(r->nt[i].node), "tcp://127.0.0.1:", 16) == 0);
        assert_int_equal(pthread_create(&r->nt[i].th, NULL, node_main, &r->nt[i]), 0);
    }
    int rc = spsw_server_start(r->srv);
    if (expect_start_ok) {
        if (rc) fprintf(stderr, "start: %s\n%s", spsw_server_errmsg(r->srv), r->log);
        assert_int_equal(rc, 0);
        assert_int_equal(spsw_server_set_tf(r->srv, r->tf), 0);
    } else {
        assert_int_equal(rc, SPSW_ETIMEOUT);
    }
}

static void rig_down(rig_t *r)
{
    spsw_server_destroy(r->srv); /* STOP: node threads end with 1 */
    for (int i = 0; i < r->n; i++) {
        unpark(&r->nt[i]);
        /* a node that was assigned gets STOP and ends; others are told to quit */
        finish(&r->nt[i], spsw_node_index(r->nt[i].node) >= 0);
        spsw_node_destroy(r->nt[i].node);
    }
    spsw_tf_destroy(r->tf);
    spsw_volume_destroy(r->vol);
    pthread_mutex_destroy(&r->mu);
}

static int max_diff(const uint8_t *a, const uint8_t *b, size_t n)
{
    int m = 0;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a[i] - (int)b[i]);
        if (d > m) m = d;
    }
    return m;
}

static void reference(rig_t *r, const spsw_camera_t *cam, const spsw_tf_t *tf, int parts, uint8_t *out)
{
    spsw_renderer_t *rr;
    assert_int_equal(spsw_renderer_create(&rr, NULL), 0);
    spsw_renderer_set_tf(rr, tf);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = parts;
    assert_int_equal(spsw_render_image(rr, r->vol, cam, &o, out, W * 4, NULL), 0);
    spsw_renderer_destroy(rr);
}

/* reference() with an early-ray-termination threshold (per box, as the nodes do). */
static void reference_ert(rig_t *r, const spsw_camera_t *cam, int parts, float ert, uint8_t *out)
{
    spsw_renderer_t *rr;
    assert_int_equal(spsw_renderer_create(&rr, NULL), 0);
    spsw_renderer_set_tf(rr, r->tf);
    assert_int_equal(spsw_renderer_set_ert(rr, ert), 0);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = parts;
    assert_int_equal(spsw_render_image(rr, r->vol, cam, &o, out, W * 4, NULL), 0);
    spsw_renderer_destroy(rr);
}

static void camera(rig_t *r, double az, double fov, spsw_camera_t *cam)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(r->vol, &d);
    assert_int_equal(spsw_camera_orbit(cam, d.domain, d.spacing, az, 20, 0, fov, W, H), 0);
}

static int nonblank(const uint8_t *px)
{
    int n = 0;
    for (int i = 0; i < W * H; i++) n += px[4 * i] > 8 || px[4 * i + 1] > 8 || px[4 * i + 2] > 8;
    return n;
}

static void run_equal(int n)
{
    rig_t r;
    rig_up(&r, n, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4];
    for (int k = 0; k < 3; k++) {
        spsw_camera_t cam;
        camera(&r, 30 + 50 * k, k == 2 ? 40 : 0, &cam);
        spsw_server_frame_stats_t st;
        int rc = spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, &st);
        if (rc) fprintf(stderr, "%s\n%s", spsw_server_errmsg(r.srv), r.log);
        assert_int_equal(rc, 0);
        reference(&r, &cam, r.tf, n, b);
        assert_true(max_diff(a, b, sizeof a) <= 1);
        assert_true(nonblank(a) > 100);
        assert_int_equal(st.frame, (uint32_t)k + 1);
    }
    const spsw_plane_t *base;
    const spsw_factor_t *f;
    assert_int_equal(spsw_server_last_base(r.srv, &base, &f), 0);
    assert_true(base->w > 0 && base->w <= f->width);
    spsw_net_stats_t ns;
    spsw_server_get_stats(r.srv, &ns);
    assert_int_equal(ns.dropped, 0);
    rig_down(&r);
}

static void test_equal_1(void **st) { (void)st; run_equal(1); }
static void test_equal_3(void **st) { (void)st; run_equal(3); }
static void test_equal_4(void **st) { (void)st; run_equal(4); }

/* spsw_server_set_ert reaches the nodes: the frame equals the one-process
 * render with the same threshold per box, and differs from the one without
 * termination (else the threshold would not have been tested). */
static void test_server_ert(void **st)
{
    (void)st;
    rig_t r;
    rig_up(&r, 3, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4], off[W * H * 4];
    spsw_camera_t cam;
    camera(&r, 35, 0, &cam);
    assert_int_equal(spsw_server_set_ert(r.srv, 0.0f), SPSW_EINVAL);
    assert_int_equal(spsw_server_set_ert(r.srv, 1.5f), SPSW_EINVAL);
    assert_int_equal(spsw_server_set_ert(NULL, 0.5f), SPSW_EINVAL);
    assert_int_equal(spsw_server_set_ert(r.srv, 0.2f), 0);
    int rc = spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL);
    if (rc) fprintf(stderr, "%s\n%s", spsw_server_errmsg(r.srv), r.log);
    assert_int_equal(rc, 0);
    reference_ert(&r, &cam, 3, 0.2f, b);
    reference_ert(&r, &cam, 3, 1.0f, off);
    assert_true(max_diff(a, b, sizeof a) <= 1);
    assert_true(max_diff(off, b, sizeof b) > 4);
    /* and back to no termination */
    assert_int_equal(spsw_server_set_ert(r.srv, 1.0f), 0);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    assert_true(max_diff(a, off, sizeof a) <= 1);
    rig_down(&r);
}

static void test_tf_change(void **st)
{
    (void)st;
    rig_t r;
    rig_up(&r, 2, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4];
    spsw_camera_t cam;
    camera(&r, 10, 0, &cam);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    spsw_tf_t *tf2;
    assert_int_equal(spsw_tf_create(&tf2, 256, 0, 255, NULL), 0);
    spsw_tf_point_t pts[2] = {{0, 1, 0, 0, 0}, {255, 0, 1, 0, 0.5f}};
    assert_int_equal(spsw_tf_set_points(tf2, pts, 2), 0);
    assert_int_equal(spsw_server_set_tf(r.srv, tf2), 0);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    reference(&r, &cam, tf2, 2, b);
    assert_true(max_diff(a, b, sizeof a) <= 1);
    reference(&r, &cam, r.tf, 2, b);
    assert_true(max_diff(a, b, sizeof a) > 10); /* the new tf did take effect */
    spsw_tf_destroy(tf2);
    rig_down(&r);
}

static void test_hung_node(void **st)
{
    (void)st;
    rig_t r;
    rig_up(&r, 3, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4];
    spsw_camera_t cam;
    camera(&r, 10, 0, &cam);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    int victim = spsw_node_index(r.nt[1].node);
    park(&r.nt[1]);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int rc = spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double ms = (t1.tv_sec - t0.tv_sec) * 1e3 + (t1.tv_nsec - t0.tv_nsec) * 1e-6;
    assert_int_equal(rc, SPSW_ETIMEOUT);
    char want[32];
    snprintf(want, sizeof want, "node %d (", victim);
    assert_non_null(strstr(spsw_server_errmsg(r.srv), want));
    /* it waited for its deadline (1500 ms), not less, and did not hang */
    assert_true(ms >= 1500 * 0.95);
    assert_true(ms < WAIT_DEADLINE_MS);
    /* the node wakes up: its stale messages are dropped, the next frame renders */
    unpark(&r.nt[1]);
    camera(&r, 70, 0, &cam);
    rc = spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL);
    if (rc) fprintf(stderr, "%s\n%s", spsw_server_errmsg(r.srv), r.log);
    assert_int_equal(rc, 0);
    reference(&r, &cam, r.tf, 3, b);
    assert_true(max_diff(a, b, sizeof a) <= 1);
    rig_down(&r);
}

static void send_raw(void *s, const void *p, size_t n)
{
    assert_true(zmq_send(s, p, n, 0) >= 0);
}

static void test_hostile(void **st)
{
    (void)st;
    rig_t r;
    rig_up(&r, 2, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4];
    spsw_camera_t cam;
    camera(&r, 10, 0, &cam);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    void *ctx = zmq_ctx_new();
    void *s1 = zmq_socket(ctx, ZMQ_DEALER), *s2 = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 1000;
    zmq_setsockopt(s1, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(s2, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_connect(s1, spsw_server_endpoint(r.srv)), 0);
    assert_int_equal(zmq_connect(s2, spsw_node_endpoint(r.nt[0].node)), 0);
    uint8_t m[64];
    memset(m, 0xaa, sizeof m);
    spsw__hdr_t h = {SPSW__MAGIC, 99, SPSW__MSG_IMAGE, 2, 1, 0};
    for (int k = 0; k < 2; k++) {
        void *s = k ? s2 : s1;
        send_raw(s, m, 5);                   /* truncated header */
        spsw__hdr_write(m, &h);
        send_raw(s, m, SPSW__HDR_SIZE);      /* wrong version */
        spsw__hdr_t o = h;
        o.version = SPSW_PROTOCOL_VERSION;
        o.length = (uint64_t)1 << 40;
        spsw__hdr_write(m, &o);
        send_raw(s, m, SPSW__HDR_SIZE + 8);  /* oversized length */
        o.length = 16;
        o.type = 77;
        spsw__hdr_write(m, &o);
        send_raw(s, m, SPSW__HDR_SIZE + 16); /* unknown type */
        o.type = SPSW__MSG_IMAGE;
        spsw__hdr_write(m, &o);
        send_raw(s, m, SPSW__HDR_SIZE + 16); /* malformed IMAGE */
    }
    /* a stale but well-formed image from "node 1" to node 0 */
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw_plane_t e;
    memset(&e, 0, sizeof e);
    spsw__enc_image_tok(&w, 1, 1, 2, spsw__server_session(r.srv), &e);
    send_raw(s2, w.p, w.len);
    spsw__wbuf_free(&w);
    /* wait until the server and the nodes have read (and dropped) it all */
    {
        double end = mono_ms() + WAIT_DEADLINE_MS;
        for (;;) {
            spsw_net_stats_t s0, n0;
            spsw_server_poll(r.srv, 5);
            spsw_server_get_stats(r.srv, &s0);
            uint64_t nd = 0, nst = 0;
            for (int i = 0; i < 2; i++) {
                spsw_node_get_stats(r.nt[i].node, &n0);
                nd += n0.dropped;
                nst += n0.dropped_stale + n0.dropped_unexpected;
            }
            if (s0.dropped >= 5 && s0.dropped_malformed >= 1 && s0.dropped_unexpected >= 1 && nd >= 6 && nst >= 1)
                break;
            if (mono_ms() > end) fail_msg("hostile messages not all dropped within the deadline");
        }
    }
    camera(&r, 40, 30, &cam);
    int rc = spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL);
    if (rc) fprintf(stderr, "%s\n%s", spsw_server_errmsg(r.srv), r.log);
    assert_int_equal(rc, 0);
    reference(&r, &cam, r.tf, 2, b);
    assert_true(max_diff(a, b, sizeof a) <= 1);
    spsw_net_stats_t ss, ns;
    spsw_server_get_stats(r.srv, &ss);
    assert_true(ss.dropped >= 5);
    assert_true(ss.dropped_version >= 1);
    assert_true(ss.dropped_oversize >= 1);
    assert_true(ss.dropped_unknown >= 1);
    assert_true(ss.dropped_malformed >= 1);  /* the truncated header */
    assert_true(ss.dropped_unexpected >= 1); /* the IMAGE from an unregistered peer */
    /* node 0 got its share; which thread holds index 0 does not matter, sum them */
    uint64_t dropped = 0, stale = 0;
    for (int i = 0; i < 2; i++) {
        spsw_node_get_stats(r.nt[i].node, &ns);
        dropped += ns.dropped;
        stale += ns.dropped_stale + ns.dropped_unexpected;
    }
    assert_true(dropped >= 6);
    assert_true(stale >= 1);
    pthread_mutex_lock(&r.mu);
    assert_non_null(strstr(r.log, "wrong protocol version"));
    assert_non_null(strstr(r.log, "truncated header"));
    pthread_mutex_unlock(&r.mu);
    zmq_close(s1);
    zmq_close(s2);
    zmq_ctx_term(ctx);
    rig_down(&r);
}

static void test_volume_bound(void **st)
{
    (void)st;
    /* nodes that accept at most 1000 bytes refuse the ASSIGN of a 32^3 block:
     * the server's start-up fails with a clear error, nothing hangs */
    spsw_net_limits_t l;
    spsw_net_limits_default(&l);
    l.max_volume_bytes = 1000;
    rig_t r;
    rig_up(&r, 2, &l, 0);
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "not ready"));
    assert_int_equal(spsw_server_start(r.srv), SPSW_ESTATE); /* no second try on a half-started server */
    pthread_mutex_lock(&r.mu);
    assert_non_null(strstr(r.log, "bad ASSIGN"));
    pthread_mutex_unlock(&r.mu);
    rig_down(&r);
}

static void test_curve(void **st)
{
    (void)st;
    char pub[41], sec[41];
    assert_int_equal(zmq_curve_keypair(pub, sec), 0);
    spsw_net_curve_t c = {pub, sec, NULL, NULL};
    rig_curve = &c;
    rig_t r;
    rig_up(&r, 2, NULL, 1);
    uint8_t a[W * H * 4], b[W * H * 4];
    spsw_camera_t cam;
    camera(&r, 10, 0, &cam);
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, a, W * 4, NULL), 0);
    reference(&r, &cam, r.tf, 2, b);
    assert_true(max_diff(a, b, sizeof a) <= 1);
    /* a CURVE client with another key is refused by the server's ZAP handler */
    void *ctx = zmq_ctx_new();
    void *s1 = zmq_socket(ctx, ZMQ_DEALER);
    char p2[41], s2[41];
    zmq_curve_keypair(p2, s2);
    zmq_setsockopt(s1, ZMQ_CURVE_SERVERKEY, pub, 40);
    zmq_setsockopt(s1, ZMQ_CURVE_PUBLICKEY, p2, 40);
    zmq_setsockopt(s1, ZMQ_CURVE_SECRETKEY, s2, 40);
    int linger = 0;
    zmq_setsockopt(s1, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_connect(s1, spsw_server_endpoint(r.srv)), 0);
    zmq_send(s1, "x", 1, ZMQ_DONTWAIT);
    {
        double end = mono_ms() + WAIT_DEADLINE_MS;
        for (;;) {
            assert_int_equal(spsw_server_poll(r.srv, 20), 0);
            pthread_mutex_lock(&r.mu);
            int seen = strstr(r.log, "refused a connection") != NULL;
            pthread_mutex_unlock(&r.mu);
            if (seen) break;
            if (mono_ms() > end) fail_msg("the server's ZAP handler did not refuse the foreign key");
        }
    }
    zmq_close(s1);
    /* a plain (non-CURVE) client at a node's inbox is never heard: a
     * well-formed stale IMAGE from it is not even counted, while the same
     * message from a CURVE client with the cluster key is (dropped as stale) */
    spsw_node_t *nd = r.nt[0].node;
    spsw_net_stats_t n0, n1;
    spsw_node_get_stats(nd, &n0);
    void *plain = zmq_socket(ctx, ZMQ_DEALER), *cur = zmq_socket(ctx, ZMQ_DEALER);
    zmq_setsockopt(plain, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(cur, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(cur, ZMQ_CURVE_SERVERKEY, pub, 40);
    zmq_setsockopt(cur, ZMQ_CURVE_PUBLICKEY, pub, 40);
    zmq_setsockopt(cur, ZMQ_CURVE_SECRETKEY, sec, 40);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw_plane_t e;
    memset(&e, 0, sizeof e);
    spsw__enc_image(&w, 1, 1 - spsw_node_index(nd), 2, &e); /* frame 1: long past */
    assert_int_equal(zmq_connect(plain, spsw_node_endpoint(nd)), 0);
    zmq_send(plain, w.p, w.len, ZMQ_DONTWAIT);
    assert_int_equal(zmq_connect(cur, spsw_node_endpoint(nd)), 0);
    assert_true(zmq_send(cur, w.p, w.len, 0) >= 0);
    assert_true(zmq_send(cur, w.p, w.len, 0) >= 0);
    {
        double end = mono_ms() + WAIT_DEADLINE_MS;
        for (;;) {
            spsw_node_get_stats(nd, &n1);
            if (n1.dropped >= n0.dropped + 2) break;
            if (mono_ms() > end) fail_msg("the CURVE client's messages did not reach the node");
            nap();
        }
        /* a grace period: it can only let a broken build pass, never fail a good one */
        double grace = mono_ms() + 200;
        while (mono_ms() < grace) nap();
        spsw_node_get_stats(nd, &n1);
    }
    assert_int_equal(n1.dropped, n0.dropped + 2);
    spsw__wbuf_free(&w);
    zmq_close(plain);
    zmq_close(cur);
    zmq_ctx_term(ctx);
    /* bad keys are refused at creation */
    spsw_server_t *bad;
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.volume = r.vol;
    so.curve.server_public = "short";
    so.curve.server_secret = sec;
    char err[256];
    assert_int_equal(spsw_server_create(&bad, &so, err, sizeof err), SPSW_EINVAL);
    rig_down(&r);
    rig_curve = NULL;
}

/* ---- in situ: nodes render blocks they hold (slabs along z with a halo) */
typedef struct irig {
    spsw_server_t *srv;
    int n;
    nthread_t nt[4];
    spsw_volume_t *blk[4];
    uint8_t *mem[4];
    spsw_box_t owned[4];
    rig_t logs;
} irig_t;

static void slab(const spsw_volume_t *src, const spsw_box_t *arr, uint8_t *mem)
{
    size_t n = (size_t)(arr->hi[0] - arr->lo[0]) * (size_t)(arr->hi[1] - arr->lo[1]) * (size_t)(arr->hi[2] - arr->lo[2]);
    assert_int_equal(spsw_volume_copy_region(src, arr->lo, arr->hi, mem, n), 0);
}

/* cuts: z boundaries (n+1 values); halo: voxels of halo on each side;
 * overlap: make box 1 start one slice early */
static int irig_up(irig_t *r, const spsw_volume_t *src, int n, const int *cuts, int halo, int overlap)
{
    memset(r, 0, sizeof *r);
    pthread_mutex_init(&r->logs.mu, NULL);
    r->n = n;
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.nodes = n;
    so.volume = NULL;
    so.frame_timeout_ms = 1500;
    so.startup_timeout_ms = 10000;
    so.log = logcb;
    so.log_user = &r->logs;
    char err[256];
    assert_int_equal(spsw_server_create(&r->srv, &so, err, sizeof err), 0);
    spsw_volume_desc_t sd;
    spsw_volume_get_desc(src, &sd);
    for (int i = 0; i < n; i++) {
        spsw_box_t o = {{0, 0, cuts[i]}, {sd.dims[0], sd.dims[1], cuts[i + 1]}};
        if (overlap && i == 1) o.lo[2]--;
        spsw_box_t a = o;
        a.lo[2] = o.lo[2] - halo > 0 ? o.lo[2] - halo : 0;
        a.hi[2] = o.hi[2] + halo < sd.dims[2] ? o.hi[2] + halo : sd.dims[2];
        r->owned[i] = o;
        r->mem[i] = malloc((size_t)sd.dims[0] * sd.dims[1] * (a.hi[2] - a.lo[2]));
        slab(src, &a, r->mem[i]);
        spsw_volume_desc_t d;
        memset(&d, 0, sizeof d);
        d.dtype = SPSW_U8;
        d.dims[0] = sd.dims[0];
        d.dims[1] = sd.dims[1];
        d.dims[2] = a.hi[2] - a.lo[2];
        d.offset[2] = a.lo[2];
        memcpy(d.domain, sd.dims, sizeof d.domain);
        d.data = r->mem[i];
        assert_int_equal(spsw_volume_create(&r->blk[i], &d, NULL), 0);
        spsw_node_opts_t no;
        spsw_node_opts_default(&no);
        no.connect = spsw_server_endpoint(r->srv);
        no.log = logcb;
        no.log_user = &r->logs;
        assert_int_equal(spsw_node_create_insitu(&r->nt[i].node, &no, r->blk[i], &o, err, sizeof err), 0);
        assert_int_equal(pthread_create(&r->nt[i].th, NULL, node_main, &r->nt[i]), 0);
    }
    return spsw_server_start(r->srv);
}

static void irig_down(irig_t *r)
{
    spsw_server_destroy(r->srv);
    for (int i = 0; i < r->n; i++) {
        finish(&r->nt[i], spsw_node_index(r->nt[i].node) >= 0);
        spsw_node_destroy(r->nt[i].node);
        spsw_volume_destroy(r->blk[i]);
        free(r->mem[i]);
    }
    pthread_mutex_destroy(&r->logs.mu);
}

static void test_insitu(void **st)
{
    (void)st;
    spsw_volume_t *a, *b;
    assert_int_equal(spsw_volume_synthetic(&a, "sphere", 32, NULL), 0);
    assert_int_equal(spsw_volume_synthetic(&b, "blobs", 32, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    int cuts[4] = {0, 9, 20, 32}; /* uneven slabs */
    irig_t r;
    int rc = irig_up(&r, a, 3, cuts, 2, 0);
    if (rc) fprintf(stderr, "%s\n%s", spsw_server_errmsg(r.srv), r.logs.log);
    assert_int_equal(rc, 0);
    assert_int_equal(spsw_server_set_tf(r.srv, tf), 0);
    uint8_t px[W * H * 4], ref[W * H * 4];
    spsw_camera_t cam;
    spsw_volume_desc_t d;
    spsw_volume_get_desc(a, &d);
    spsw_camera_orbit(&cam, d.domain, d.spacing, 35, 25, 0, 0, W, H);
    rig_t fake; /* reference() only needs vol */
    fake.vol = a;
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, px, W * 4, NULL), 0);
    reference(&fake, &cam, tf, 1, ref);
    assert_true(max_diff(px, ref, sizeof px) <= 1);
    /* a new time step: every rank points its block at new data */
    uint8_t *mem2[3];
    for (int i = 0; i < 3; i++) park(&r.nt[i]); /* the node threads are out of spsw_node_poll */
    for (int i = 0; i < 3; i++) {
        spsw_volume_desc_t bd;
        spsw_volume_get_desc(r.blk[i], &bd);
        spsw_box_t arr = {{bd.offset[0], bd.offset[1], bd.offset[2]},
                          {bd.offset[0] + bd.dims[0], bd.offset[1] + bd.dims[1], bd.offset[2] + bd.dims[2]}};
        mem2[i] = malloc((size_t)bd.dims[0] * bd.dims[1] * bd.dims[2]);
        slab(b, &arr, mem2[i]);
        assert_int_equal(spsw_volume_set_data(r.blk[i], mem2[i]), 0);
        unpark(&r.nt[i]);
    }
    assert_int_equal(spsw_server_render_frame(r.srv, &cam, NULL, px, W * 4, NULL), 0);
    fake.vol = b;
    reference(&fake, &cam, tf, 1, ref);
    assert_true(max_diff(px, ref, sizeof px) <= 1);
    irig_down(&r);
    for (int i = 0; i < 3; i++) free(mem2[i]);
    /* a halo too thin: refused, naming the node; the nodes are told and stop */
    int cuts2[3] = {0, 16, 32};
    rc = irig_up(&r, a, 2, cuts2, 0, 0);
    if (rc != SPSW_EDECOMP || !strstr(spsw_server_errmsg(r.srv), "halo too thin"))
        fprintf(stderr, "rc %d: %s\n", rc, spsw_server_errmsg(r.srv));
    assert_int_equal(rc, SPSW_EDECOMP);
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "halo too thin"));
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "node 0 (pid"));
    for (int i = 0; i < 2; i++) {
        pthread_join(r.nt[i].th, NULL); /* ended by the server's refusal */
        assert_int_equal(r.nt[i].result, SPSW_EDECOMP);
        assert_non_null(strstr(spsw_node_errmsg(r.nt[i].node), "refused"));
        r.nt[i].th = pthread_self(); /* joined */
    }
    spsw_server_destroy(r.srv);
    for (int i = 0; i < 2; i++) {
        spsw_node_destroy(r.nt[i].node);
        spsw_volume_destroy(r.blk[i]);
        free(r.mem[i]);
    }
    pthread_mutex_destroy(&r.logs.mu);
    /* a gap (two slabs that stop at z = 20 of 32) */
    rc = irig_up(&r, a, 2, cuts, 2, 0);
    assert_int_equal(rc, SPSW_EDECOMP);
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "gap"));
    irig_down(&r);
    /* overlapping boxes: refused, naming boxes and nodes */
    rc = irig_up(&r, a, 3, cuts, 2, 1);
    assert_int_equal(rc, SPSW_EDECOMP);
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "decomposition refused"));
    assert_non_null(strstr(spsw_server_errmsg(r.srv), "box 1 = node 1 (pid"));
    irig_down(&r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(a);
    spsw_volume_destroy(b);
}

/* Issue 14, defect 8: a node whose CURVE client key the server does not
 * allow stops with "authentication failed", not "the server is gone". */
static void test_curve_refused_node(void **st)
{
    (void)st;
    char pub[41], sec[41], p2[41], s2[41];
    assert_int_equal(zmq_curve_keypair(pub, sec), 0);
    assert_int_equal(zmq_curve_keypair(p2, s2), 0);
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.volume = v;
    so.curve.server_public = pub;
    so.curve.server_secret = sec;
    spsw_server_t *s;
    char err[256];
    assert_int_equal(spsw_server_create(&s, &so, err, sizeof err), 0);
    spsw_node_opts_t no;
    spsw_node_opts_default(&no);
    no.connect = spsw_server_endpoint(s);
    no.curve.server_public = pub;
    no.curve.server_secret = sec;
    no.curve.client_public = p2; /* a client pair this server does not allow */
    no.curve.client_secret = s2;
    spsw_node_t *n;
    assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), 0);
    int rc = 0;
    double end = mono_ms() + WAIT_DEADLINE_MS;
    while (rc == 0) {
        assert_int_equal(spsw_server_poll(s, 10), 0); /* serves the ZAP request */
        rc = spsw_node_poll(n, 10);
        if (mono_ms() > end) fail_msg("the refused node did not stop");
    }
    assert_int_equal(rc, SPSW_ENET);
    if (!strstr(spsw_node_errmsg(n), "authentication failed")) fail_msg("message: %s", spsw_node_errmsg(n));
    spsw_node_destroy(n);
    spsw_server_destroy(s);
    spsw_volume_destroy(v);
}

/* An in-situ node at a file-mode server, and a file-mode node at an in-situ
 * server: each is refused with an ERROR and stops at once. */
static void test_mode_mismatch(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    for (int insitu_server = 0; insitu_server < 2; insitu_server++) {
        spsw_server_opts_t so;
        spsw_server_opts_default(&so);
        so.volume = insitu_server ? NULL : v;
        so.startup_timeout_ms = 3000; /* expires (nobody acceptable); long enough that the refused node registered */
        spsw_server_t *s;
        char err[256];
        assert_int_equal(spsw_server_create(&s, &so, err, sizeof err), 0);
        spsw_node_opts_t no;
        spsw_node_opts_default(&no);
        no.connect = spsw_server_endpoint(s);
        spsw_node_t *n;
        spsw_box_t owned = {{0, 0, 0}, {16, 16, 16}};
        if (insitu_server) assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), 0);
        else assert_int_equal(spsw_node_create_insitu(&n, &no, v, &owned, err, sizeof err), 0);
        assert_int_equal(spsw_server_start(s), SPSW_ETIMEOUT); /* nobody acceptable registered */
        int rc;
        while ((rc = spsw_node_poll(n, 100)) == 0) {}
        assert_int_equal(rc, SPSW_ESTATE);
        assert_non_null(strstr(spsw_node_errmsg(n), "refused"));
        spsw_net_stats_t ns;
        spsw_server_get_stats(s, &ns);
        assert_true(ns.dropped_unexpected >= 1);
        spsw_node_destroy(n);
        spsw_server_destroy(s);
    }
    spsw_volume_destroy(v);
}

/* ---- a hand-driven fake node speaking the protocol over a raw DEALER */
typedef struct fake {
    void *ctx, *s;
    int index;
} fake_t;

static int fake_recv(fake_t *f, spsw__hdr_t *h, uint8_t **pl, size_t *n, int ms)
{
    zmq_pollitem_t it = {f->s, 0, ZMQ_POLLIN, 0};
    if (zmq_poll(&it, 1, ms) <= 0) return -1;
    zmq_msg_t m;
    zmq_msg_init(&m);
    assert_true(zmq_msg_recv(&m, f->s, 0) >= 0);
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
        return fake_recv(f, h, pl, n, ms);
    }
    return h->type;
}

static void fake_send(fake_t *f, const spsw__wbuf_t *w) { assert_true(zmq_send(f->s, w->p, w->len, 0) >= 0); }

/* Register and take ASSIGN + BLOCKs until READY; returns the assignment. */
static void fake_join(fake_t *f, const char *ep, spsw__msg_assign_t *a)
{
    f->ctx = zmq_ctx_new();
    f->s = zmq_socket(f->ctx, ZMQ_DEALER);
    int linger = 0;
    zmq_setsockopt(f->s, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_connect(f->s, ep), 0);
    spsw__msg_register_t m;
    memset(&m, 0, sizeof m);
    m.pid = 1;
    snprintf(m.host, sizeof m.host, "fake");
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:9");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    fake_send(f, &w);
    spsw__hdr_t h;
    uint8_t *pl;
    size_t n;
    spsw_net_limits_t l;
    spsw_net_limits_default(&l);
    assert_int_equal(fake_recv(f, &h, &pl, &n, 5000), SPSW__MSG_ASSIGN);
    assert_int_equal(spsw__dec_assign(pl, n, &l, a), 0);
    free(pl);
    f->index = a->index;
    uint64_t got = 0;
    while (got < a->block_bytes) {
        assert_int_equal(fake_recv(f, &h, &pl, &n, 5000), SPSW__MSG_BLOCK);
        got += n - 16;
        free(pl);
    }
    w.len = 0;
    spsw__enc_simple(&w, SPSW__MSG_READY, 0, f->index);
    fake_send(f, &w);
    spsw__wbuf_free(&w);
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
    uint8_t px[W * H * 4];
    w->rc = spsw_server_render_frame(w->srv, &w->cam, NULL, px, W * 4, NULL);
    snprintf(w->msg, sizeof w->msg, "%s", spsw_server_errmsg(w->srv));
    return NULL;
}

typedef struct jarg {
    fake_t *f;
    const char *ep;
    spsw__msg_assign_t *a;
} jarg_t;

static void *join_main(void *arg)
{
    jarg_t *j = arg;
    fake_join(j->f, j->ep, j->a);
    return NULL;
}

/* Wait for the next FRAME (skipping TF); returns its frame id. */
static uint32_t fake_next_frame(fake_t *f)
{
    for (;;) {
        spsw__hdr_t h;
        uint8_t *pl;
        size_t n;
        int t = fake_recv(f, &h, &pl, &n, 5000);
        free(pl);
        assert_true(t == SPSW__MSG_TF || t == SPSW__MSG_FRAME);
        if (t == SPSW__MSG_FRAME) return h.frame;
    }
}

static void test_fake_node(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.volume = v;
    so.nodes = 1;
    so.frame_timeout_ms = 2000; /* expires in case 2; generous for the frames that must complete */
    spsw_server_t *srv;
    char err[256];
    assert_int_equal(spsw_server_create(&srv, &so, err, sizeof err), 0);
    fake_t f;
    spsw__msg_assign_t a;
    jarg_t ja = {&f, spsw_server_endpoint(srv), &a};
    pthread_t jt;
    assert_int_equal(pthread_create(&jt, NULL, join_main, &ja), 0);
    assert_int_equal(spsw_server_start(srv), 0);
    pthread_join(jt, NULL);
    assert_int_equal(a.target, -1);
    assert_int_equal(spsw_server_set_tf(srv, tf), 0);
    fwork_t fw;
    memset(&fw, 0, sizeof fw);
    fw.srv = srv;
    int dom[3] = {16, 16, 16};
    spsw_camera_orbit(&fw.cam, dom, NULL, 30, 20, 0, 0, W, H);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    pthread_t ft;

    /* 1. the node reports an ERROR: the frame fails at once, quoting it */
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr = fake_next_frame(&f);
    spsw__enc_error(&w, fr, f.index, SPSW_ENOMEM, "fake node out of memory");
    fake_send(&f, &w);
    pthread_join(ft, NULL);
    assert_int_equal(fw.rc, SPSW_ENODE);
    assert_non_null(strstr(fw.msg, "node 0 (pid 1 on fake"));
    assert_non_null(strstr(fw.msg, "fake node out of memory"));

    /* 2. a spoofed sender field and an image outside the base plane are
     *    dropped; without a valid image the frame fails by its deadline */
    spsw_net_stats_t s0, s1;
    spsw_server_get_stats(srv, &s0);
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    fr = fake_next_frame(&f);
    spsw_rect_t r = {1000, 0, 2, 2}; /* the base plane of a 16^3 volume is far smaller */
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    w.len = 0;
    spsw__enc_image_tok(&w, fr, 5, 0, a.session, &p); /* sender 5: not this connection's node */
    fake_send(&f, &w);
    w.len = 0;
    spsw__enc_image_tok(&w, fr, f.index, 0, a.session, &p); /* outside the base plane */
    fake_send(&f, &w);
    w.len = 0;
    spsw__enc_simple(&w, SPSW__MSG_RENDERED, fr, f.index);
    fake_send(&f, &w);
    pthread_join(ft, NULL);
    assert_int_equal(fw.rc, SPSW_ETIMEOUT);
    assert_non_null(strstr(fw.msg, "node 0 (pid 1"));
    spsw_server_get_stats(srv, &s1);
    assert_true(s1.dropped_malformed >= s0.dropped_malformed + 2);

    /* 3. late messages of the failed frame are stale; a proper (empty)
     *    final image with DONE completes the next frame */
    assert_int_equal(pthread_create(&ft, NULL, frame_main, &fw), 0);
    uint32_t fr2 = fake_next_frame(&f);
    w.len = 0;
    spsw__enc_done(&w, fr, f.index, 1, 1); /* for the old frame */
    fake_send(&f, &w);
    spsw_plane_t e;
    memset(&e, 0, sizeof e);
    w.len = 0;
    spsw__enc_image_tok(&w, fr2, f.index, 0, a.session, &e);
    fake_send(&f, &w);
    w.len = 0;
    spsw__enc_done(&w, fr2, f.index, 1, 1);
    fake_send(&f, &w);
    pthread_join(ft, NULL);
    assert_int_equal(fw.rc, 0);
    spsw_server_get_stats(srv, &s0);
    assert_true(s0.dropped_stale >= s1.dropped_stale + 1);
    const spsw_plane_t *base;
    assert_int_equal(spsw_server_last_base(srv, &base, NULL), 0);
    assert_int_equal(base->w, 1); /* nothing visible: a 1x1 transparent plane */

    spsw_plane_free(&p, NULL);
    spsw__wbuf_free(&w);
    spsw_server_destroy(srv);
    zmq_close(f.s);
    zmq_ctx_term(f.ctx);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_api_errors(void **st)
{
    (void)st;
    spsw_server_t *s;
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    char err[256];
    assert_int_equal(spsw_server_create(NULL, &so, err, sizeof err), SPSW_EINVAL);
    so.nodes = 0;
    assert_int_equal(spsw_server_create(&s, &so, err, sizeof err), SPSW_EINVAL);
    so.nodes = 1;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    so.volume = v;
    so.bind = "tcp://not-an-address:x";
    assert_int_equal(spsw_server_create(&s, &so, err, sizeof err), SPSW_ENET);
    assert_non_null(strstr(err, "cannot bind"));
    so.bind = NULL;
    assert_int_equal(spsw_server_create(&s, &so, err, sizeof err), 0);
    uint8_t px[16];
    spsw_camera_t cam;
    int dom[3] = {16, 16, 16};
    spsw_camera_orbit(&cam, dom, NULL, 0, 0, 0, 0, 2, 2);
    assert_int_equal(spsw_server_render_frame(s, &cam, NULL, px, 8, NULL), SPSW_ESTATE);
    const spsw_plane_t *b;
    assert_int_equal(spsw_server_last_base(s, &b, NULL), SPSW_ESTATE);
    spsw_server_destroy(s);
    spsw_server_destroy(NULL);
    spsw_volume_destroy(v);
    spsw_node_t *n;
    spsw_node_opts_t no;
    spsw_node_opts_default(&no);
    assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), SPSW_EINVAL); /* no connect */
    no.connect = "tcp://127.0.0.1:1";
    no.listen = "tcp://bad address";
    assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), SPSW_ENET);
    /* no server: registration times out */
    no.listen = NULL;
    no.server_timeout_ms = 300;
    assert_int_equal(spsw_node_create(&n, &no, err, sizeof err), 0);
    assert_int_equal(spsw_node_index(n), -1);
    int rc;
    while ((rc = spsw_node_poll(n, 100)) == 0) {}
    assert_int_equal(rc, SPSW_ETIMEOUT);
    spsw_node_destroy(n);
    spsw_node_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_api_errors), cmocka_unit_test(test_equal_1),
        cmocka_unit_test(test_equal_3),    cmocka_unit_test(test_equal_4),
        cmocka_unit_test(test_tf_change),  cmocka_unit_test(test_hung_node),
        cmocka_unit_test(test_server_ert),
        cmocka_unit_test(test_hostile),    cmocka_unit_test(test_volume_bound),
        cmocka_unit_test(test_curve),      cmocka_unit_test(test_curve_refused_node),
        cmocka_unit_test(test_insitu),
        cmocka_unit_test(test_mode_mismatch), cmocka_unit_test(test_fake_node),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
