/* cmocka: the control channel (lib/net/control.c) — the codecs of messages
 * 22..25 with hostile input (truncated, oversized, non-finite, unknown
 * fields), and the program's socket side: refused settings get an error
 * answer and change nothing, bad headers are counted drops, parked fetches
 * get the next published frame, and viewers that never read (or are gone)
 * lose answers instead of holding publish. */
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

#include "control.h"
#include "net.h"

static spsw_control_request_t good_req(float *table, int entries)
{
    spsw_control_request_t r;
    memset(&r, 0, sizeof r);
    r.flags = SPSW_CONTROL_CAMERA | SPSW_CONTROL_MODE | SPSW_CONTROL_TF;
    r.serial = 7;
    double eye[3] = {40, 30, 200}, ctr[3] = {16, 16, 16}, up[3] = {0, 1, 0};
    assert_int_equal(spsw_camera_lookat(&r.camera, eye, ctr, up, 30, 0, 64, 48), 0);
    r.mode = SPSW_MODE_MIP;
    r.tf_entries = entries;
    r.tf_vmin = 0;
    r.tf_vmax = 255;
    for (int i = 0; i < entries * 4; i++) table[i] = (float)(i % 97) / 96.0f;
    r.tf_table = table;
    return r;
}

/* Encode r, return the payload's decode status (why filled). */
static int dec(const spsw_control_request_t *r, spsw_control_request_t *out, float *tab, char *why)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__ctl_enc_set(&w, 1, r);
    assert_int_equal(w.err, 0);
    spsw__hdr_t h;
    assert_int_equal(spsw__ctl_hdr_parse(w.p, w.len, 1 << 22, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_CTL_SET);
    int rc = spsw__ctl_dec_set(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, 4096, 4096, out, tab, why, 200);
    spsw__wbuf_free(&w);
    return rc;
}

static void test_set_roundtrip(void **st)
{
    (void)st;
    static float t[256 * 4], o[4096 * 4];
    spsw_control_request_t r = good_req(t, 256), g;
    char why[200];
    assert_int_equal(dec(&r, &g, o, why), SPSW__OK);
    assert_int_equal(g.flags, r.flags);
    assert_int_equal(g.serial, 7);
    assert_memory_equal(g.camera.view, r.camera.view, sizeof r.camera.view);
    assert_int_equal(g.camera.width, 64);
    assert_int_equal(g.camera.height, 48);
    assert_int_equal(g.mode, SPSW_MODE_MIP);
    assert_int_equal(g.tf_entries, 256);
    assert_memory_equal(g.tf_table, t, sizeof t);
}

static void refused(spsw_control_request_t r, const char *needle)
{
    static float o[4096 * 4];
    spsw_control_request_t g;
    char why[200];
    assert_int_equal(dec(&r, &g, o, why), SPSW__R_FIELDS);
    if (!strstr(why, needle)) fail_msg("reason '%s' lacks '%s'", why, needle);
}

static void test_set_refusals(void **st)
{
    (void)st;
    static float t[4097 * 4];
    spsw_control_request_t r = good_req(t, 16);
    r.camera.view[3] = NAN;
    refused(r, "not finite");
    r = good_req(t, 16);
    r.camera.view[0] = INFINITY;
    refused(r, "not finite");
    r = good_req(t, 16);
    r.camera.fov_deg = NAN;
    refused(r, "not finite");
    r = good_req(t, 16);
    r.camera.view[0] = 2; /* a scale: not rigid */
    refused(r, "rigid");
    r = good_req(t, 16);
    r.camera.view[13] = 1;
    refused(r, "last row");
    r = good_req(t, 16);
    r.camera.width = 100000;
    refused(r, "image size");
    r = good_req(t, 16);
    r.camera.height = 8;
    refused(r, "image size");
    r = good_req(t, 16);
    r.camera.projection = (spsw_projection_t)7;
    refused(r, "projection");
    r = good_req(t, 16);
    r.camera.fov_deg = 179;
    refused(r, "fov_deg");
    r = good_req(t, 16);
    r.mode = (spsw_mode_t)9;
    refused(r, "mode");
    r = good_req(t, 4097);
    refused(r, "entries refused");
    r = good_req(t, 1);
    refused(r, "entries refused");
    r = good_req(t, 16);
    t[5] = 1.5f;
    refused(r, "not in [0, 1]");
    r = good_req(t, 16);
    t[5] = NAN;
    refused(r, "not in [0, 1]");
    t[5] = 0.5f;
    r = good_req(t, 16);
    r.tf_vmin = 3;
    r.tf_vmax = 3;
    refused(r, "vmin < vmax");
    r.flags |= SPSW_CONTROL_TF_PROGRAM_RANGE; /* the program's own range: accepted */
    static float o[4096 * 4];
    spsw_control_request_t g;
    char why[200];
    assert_int_equal(dec(&r, &g, o, why), SPSW__OK);
    r = good_req(t, 16);
    r.tf_vmax = INFINITY;
    refused(r, "range not finite");
    r = good_req(t, 16);
    r.flags |= 64u;
    refused(r, "unknown bits");
    r = good_req(t, 16);
    r.flags = SPSW_CONTROL_TF_PROGRAM_RANGE;
    refused(r, "without TF");
}

/* Every truncation of a valid SET, and a byte after it, is refused. */
static void test_set_truncated(void **st)
{
    (void)st;
    static float t[64 * 4], o[4096 * 4];
    spsw_control_request_t r = good_req(t, 64), g;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__ctl_enc_set(&w, 1, &r);
    spsw__put_u8(&w, 0);
    const uint8_t *pl = w.p + SPSW__HDR_SIZE;
    size_t full = w.len - SPSW__HDR_SIZE - 1;
    char why[200];
    for (size_t n = 0; n < full; n++) {
        uint8_t *copy = malloc(n ? n : 1); /* exact size: ASan sees a read past it */
        memcpy(copy, pl, n);
        assert_int_equal(spsw__ctl_dec_set(copy, n, 4096, 4096, &g, o, why, sizeof why), SPSW__R_FIELDS);
        assert_true(why[0] != '\0');
        free(copy);
    }
    assert_int_equal(spsw__ctl_dec_set(pl, full, 4096, 4096, &g, o, why, sizeof why), SPSW__OK);
    assert_int_equal(spsw__ctl_dec_set(pl, full + 1, 4096, 4096, &g, o, why, sizeof why), SPSW__R_FIELDS);
    assert_non_null(strstr(why, "after its fields"));
    spsw__wbuf_free(&w);
}

static void test_header_types(void **st)
{
    (void)st;
    uint8_t b[SPSW__HDR_SIZE + 12];
    spsw__hdr_t h = {SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_CTL_GET, 3, -2, 12}, g;
    spsw__hdr_write(b, &h);
    memset(b + SPSW__HDR_SIZE, 0, 12);
    assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b, 1024, &g), SPSW__OK);
    assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b - 1, 1024, &g), SPSW__R_LENGTH);
    assert_int_equal(spsw__ctl_hdr_parse(b, 10, 1024, &g), SPSW__R_SHORT);
    assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b, 30, &g), SPSW__R_OVERSIZE);
    for (int type = 0; type < 40; type++) {
        h.type = (uint16_t)type;
        spsw__hdr_write(b, &h);
        int want = type >= 22 && type <= 25 ? SPSW__OK : SPSW__R_TYPE;
        assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b, 1024, &g), want);
    }
    h.type = SPSW__MSG_CTL_SET;
    h.version = 1;
    spsw__hdr_write(b, &h);
    assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b, 1024, &g), SPSW__R_VERSION);
    h.version = SPSW_PROTOCOL_VERSION;
    h.length = UINT64_MAX;
    spsw__hdr_write(b, &h);
    assert_int_equal(spsw__ctl_hdr_parse(b, sizeof b, 1024, &g), SPSW__R_OVERSIZE);
}

static void test_frame_get_reply_codecs(void **st)
{
    (void)st;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    uint8_t px[20 * 17 * 4];
    for (size_t i = 0; i < sizeof px; i++) px[i] = (uint8_t)(i * 7);
    spsw_control_meta_t m = {0}, g;
    m.frame = 5;
    m.step = 1234;
    m.sim_time = 12.5;
    m.serial = 9;
    m.insitu = 1;
    m.total_ms = 3;
    m.width = 20;
    m.height = 17;
    m.vmin = -1;
    m.vmax = 2;
    spsw__ctl_enc_frame(&w, 44, &m, px);
    spsw__hdr_t h;
    assert_int_equal(spsw__ctl_hdr_parse(w.p, w.len, 1 << 20, &h), SPSW__OK);
    assert_int_equal(h.frame, 44);
    const uint8_t *got;
    const uint8_t *pl = w.p + SPSW__HDR_SIZE;
    size_t n = w.len - SPSW__HDR_SIZE;
    assert_int_equal(spsw__ctl_dec_frame(pl, n, 4096, &g, &got), SPSW__OK);
    assert_int_equal(g.step, 1234);
    assert_true(g.sim_time == 12.5);
    assert_int_equal(g.width, 20);
    assert_memory_equal(got, px, sizeof px);
    for (size_t k = 0; k < n; k++) assert_int_equal(spsw__ctl_dec_frame(pl, k, 4096, &g, &got), SPSW__R_FIELDS);
    assert_int_equal(spsw__ctl_dec_frame(pl, n, 16, &g, &got), SPSW__R_FIELDS); /* side above the bound */
    /* no frame */
    w.len = 0;
    spsw__ctl_enc_frame(&w, 1, &m, NULL);
    assert_int_equal(spsw__ctl_dec_frame(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, 4096, &g, &got), SPSW__OK);
    assert_null(got);
    /* GET */
    w.len = 0;
    spsw__ctl_enc_get(&w, 2, 77, 100);
    uint64_t have;
    uint32_t wait;
    assert_int_equal(spsw__ctl_dec_get(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &have, &wait), SPSW__OK);
    assert_int_equal(have, 77);
    assert_int_equal(wait, 100);
    assert_int_equal(spsw__ctl_dec_get(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE - 1, &have, &wait), SPSW__R_FIELDS);
    w.len = 0;
    spsw__ctl_enc_get(&w, 2, 77, 60001);
    assert_int_equal(spsw__ctl_dec_get(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &have, &wait), SPSW__R_FIELDS);
    /* REPLY */
    w.len = 0;
    spsw__ctl_enc_reply(&w, 3, SPSW_EINVAL, 8, "camera view[3] is not finite");
    int32_t code;
    uint32_t serial;
    char msg[256];
    assert_int_equal(spsw__ctl_dec_reply(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &code, &serial, msg, sizeof msg),
                     SPSW__OK);
    assert_int_equal(code, SPSW_EINVAL);
    assert_int_equal(serial, 8);
    assert_string_equal(msg, "camera view[3] is not finite");
    spsw__wbuf_free(&w);
}

/* Random bytes into every decoder: refused or accepted, never a crash. */
static void test_random_payloads(void **st)
{
    (void)st;
    static float o[4096 * 4];
    srand(21);
    for (int it = 0; it < 20000; it++) {
        size_t n = (size_t)(rand() % 300);
        uint8_t *b = malloc(n ? n : 1);
        for (size_t i = 0; i < n; i++) b[i] = (uint8_t)rand();
        if (n >= 4 && (it & 1)) { b[0] = (uint8_t)(rand() & 31); b[1] = b[2] = b[3] = 0; } /* plausible flags */
        spsw_control_request_t r;
        spsw_control_meta_t m;
        const uint8_t *px;
        char why[200], msg[256];
        uint64_t have;
        uint32_t wait, serial;
        int32_t code;
        spsw__hdr_t h;
        spsw__ctl_dec_set(b, n, 4096, 4096, &r, o, why, sizeof why);
        spsw__ctl_dec_frame(b, n, 4096, &m, &px);
        spsw__ctl_dec_get(b, n, &have, &wait);
        spsw__ctl_dec_reply(b, n, &code, &serial, msg, sizeof msg);
        spsw__ctl_hdr_parse(b, n, 1 << 20, &h);
        free(b);
    }
}

/* ---- the program's socket side */
static spsw_control_t *mk(int max_waiting)
{
    spsw_control_opts_t o;
    spsw_control_opts_default(&o);
    o.max_waiting = max_waiting;
    spsw_control_t *c = NULL;
    char err[256];
    assert_int_equal(spsw_control_create(&c, &o, err, sizeof err), 0);
    assert_non_null(strstr(spsw_control_endpoint(c), "tcp://127.0.0.1:"));
    return c;
}

static spsw_control_client_t *client(spsw_control_t *c)
{
    spsw_control_client_t *k = NULL;
    char err[256];
    assert_int_equal(spsw_control_client_create(&k, spsw_control_endpoint(c), NULL, err, sizeof err), 0);
    return k;
}

/* The client waits for its answer, which the program gives in its poll:
 * the program side polls from a helper thread here. */
typedef struct pump { spsw_control_t *c; volatile int stop; int got, failed; spsw_control_request_t last; float tab[4096 * 4]; } pump_t;
static void *pump_run(void *p)
{
    pump_t *u = p;
    while (!u->stop) {
        spsw_control_request_t r;
        int rc = spsw_control_poll(u->c, 20, &r);
        if (rc < 0) u->failed = 1; /* checked by the test's thread: cmocka asserts only there */
        if (rc == 1) {
            u->last = r;
            if (r.flags & SPSW_CONTROL_TF) memcpy(u->tab, r.tf_table, (size_t)r.tf_entries * 16);
            u->got++;
        }
    }
    return NULL;
}

static void test_socket_set_and_refuse(void **st)
{
    (void)st;
    spsw_control_t *c = mk(16);
    spsw_control_client_t *k = client(c);
    pump_t *u = calloc(1, sizeof *u);
    u->c = c;
    pthread_t th;
    pthread_create(&th, NULL, pump_run, u);
    static float t[32 * 4];
    spsw_control_request_t r = good_req(t, 32);
    assert_int_equal(spsw_control_client_set(k, &r, 10000), 0);
    /* a refused one: error answer with the reason, nothing applied */
    spsw_control_request_t bad = good_req(t, 32);
    bad.serial = 8;
    bad.camera.view[5] = NAN;
    assert_int_equal(spsw_control_client_set(k, &bad, 10000), SPSW_EINVAL);
    assert_non_null(strstr(spsw_control_client_errmsg(k), "not finite"));
    bad = good_req(t, 32);
    bad.camera.width = 20000;
    assert_int_equal(spsw_control_client_set(k, &bad, 10000), SPSW_EINVAL);
    assert_non_null(strstr(spsw_control_client_errmsg(k), "image size"));
    /* hostile raw messages: answered with a refusal or dropped, always counted */
    uint8_t raw[64], rep[512];
    size_t rlen = 0;
    memset(raw, 0xAB, sizeof raw);
    assert_true(spsw_control_client_raw(k, raw, 5, 300, rep, sizeof rep, &rlen) >= 0); /* short: dropped */
    spsw__hdr_t h = {SPSW__MAGIC, 99, SPSW__MSG_CTL_SET, 1, -2, 0};
    spsw__hdr_write(raw, &h);
    assert_int_equal(spsw_control_client_raw(k, raw, SPSW__HDR_SIZE, 10000, rep, sizeof rep, &rlen), 1);
    spsw__hdr_t g;
    assert_int_equal(spsw__ctl_hdr_parse(rep, rlen, 1 << 20, &g), SPSW__OK);
    assert_int_equal(g.type, SPSW__MSG_CTL_REPLY);
    h.version = SPSW_PROTOCOL_VERSION;
    h.length = 1u << 30; /* oversized declaration */
    spsw__hdr_write(raw, &h);
    assert_int_equal(spsw_control_client_raw(k, raw, SPSW__HDR_SIZE, 10000, rep, sizeof rep, &rlen), 1);
    h.length = 0;
    h.type = SPSW__MSG_FRAME; /* a cluster message on the control channel */
    spsw__hdr_write(raw, &h);
    assert_int_equal(spsw_control_client_raw(k, raw, SPSW__HDR_SIZE, 10000, rep, sizeof rep, &rlen), 1);
    h.type = SPSW__MSG_CTL_REPLY; /* an answer type sent as a request */
    spsw__hdr_write(raw, &h);
    assert_int_equal(spsw_control_client_raw(k, raw, SPSW__HDR_SIZE, 10000, rep, sizeof rep, &rlen), 1);
    /* the good one still works after all that */
    r.serial = 11;
    r.mode = SPSW_MODE_AVERAGE;
    assert_int_equal(spsw_control_client_set(k, &r, 10000), 0);
    u->stop = 1;
    pthread_join(th, NULL);
    assert_false(u->failed);
    assert_true(u->got >= 1);
    assert_int_equal(u->last.serial, 11);
    assert_int_equal(u->last.mode, SPSW_MODE_AVERAGE);
    assert_memory_equal(u->tab, t, sizeof t);
    spsw_net_stats_t s;
    assert_int_equal(spsw_control_get_stats(c, &s), 0);
    assert_true(s.dropped_malformed >= 2); /* two refused SETs, the short one */
    assert_true(s.dropped_version >= 1);
    assert_true(s.dropped_oversize >= 1);
    assert_true(s.dropped_unknown >= 1);
    assert_true(s.dropped_unexpected >= 1);
    free(u);
    spsw_control_client_destroy(k);
    spsw_control_destroy(c);
}

static void test_parked_fetch_and_newest(void **st)
{
    (void)st;
    spsw_control_t *c = mk(16);
    void *ctx = zmq_ctx_new(), *d = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0;
    zmq_setsockopt(d, ZMQ_LINGER, &linger, sizeof linger);
    assert_int_equal(zmq_connect(d, spsw_control_endpoint(c)), 0);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__ctl_enc_get(&w, 5, 0, 20000); /* nothing published yet: parked */
    assert_true(zmq_send(d, w.p, w.len, 0) >= 0);
    spsw_control_request_t r;
    for (int i = 0; i < 200; i++) assert_int_equal(spsw_control_poll(c, 10, &r), 0);
    uint8_t px[32 * 16 * 4];
    memset(px, 9, sizeof px);
    spsw_control_meta_t m = {0};
    m.step = 42;
    m.sim_time = 4.2;
    m.insitu = 1;
    assert_int_equal(spsw_control_publish(c, px, 32, 16, 32 * 4, &m), 0);
    assert_int_equal(m.frame, 1);
    uint8_t buf[4096];
    int n = zmq_recv(d, buf, sizeof buf, 0);
    assert_true(n > SPSW__HDR_SIZE);
    spsw__hdr_t h;
    assert_int_equal(spsw__ctl_hdr_parse(buf, (size_t)n, 1 << 20, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_CTL_FRAME);
    assert_int_equal(h.frame, 5); /* the request id */
    spsw_control_meta_t g;
    const uint8_t *gp;
    assert_int_equal(spsw__ctl_dec_frame(buf + SPSW__HDR_SIZE, (size_t)n - SPSW__HDR_SIZE, 4096, &g, &gp), SPSW__OK);
    assert_int_equal(g.frame, 1);
    assert_int_equal(g.step, 42);
    assert_memory_equal(gp, px, sizeof px);
    /* the client API: have = 1 and wait 0 -> none newer; have 0 -> frame 1 */
    spsw_control_client_t *k = client(c);
    pump_t *u = calloc(1, sizeof *u);
    u->c = c;
    pthread_t th;
    pthread_create(&th, NULL, pump_run, u);
    assert_int_equal(spsw_control_client_fetch(k, 1, 0, 10000, &g), 0);
    assert_int_equal(spsw_control_client_fetch(k, 0, 0, 10000, &g), 1);
    assert_int_equal(g.frame, 1);
    assert_int_equal(g.width, 32);
    assert_memory_equal(spsw_control_client_image(k), px, sizeof px);
    /* a fetch that waits, expired by its wait: none newer */
    assert_int_equal(spsw_control_client_fetch(k, 1, 50, 10000, &g), 0);
    u->stop = 1;
    pthread_join(th, NULL);
    assert_false(u->failed);
    free(u);
    spsw_control_client_destroy(k);
    spsw__wbuf_free(&w);
    zmq_close(d);
    zmq_ctx_term(ctx);
    spsw_control_destroy(c);
}

/* Viewers that never read, and one that is gone: publish and poll go on;
 * the answers that do not fit are counted as lost. */
static void test_dead_and_slow_viewers(void **st)
{
    (void)st;
    spsw_control_t *c = mk(4);
    enum { W = 1024, H = 1024 };
    uint8_t *px = calloc((size_t)W * H, 4);
    spsw_control_meta_t m = {0};
    assert_int_equal(spsw_control_publish(c, px, W, H, (size_t)W * 4, &m), 0);
    void *ctx = zmq_ctx_new();
    void *slow = zmq_socket(ctx, ZMQ_DEALER);
    int linger = 0, one = 1;
    zmq_setsockopt(slow, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(slow, ZMQ_RCVHWM, &one, sizeof one);
    assert_int_equal(zmq_connect(slow, spsw_control_endpoint(c)), 0);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__ctl_enc_get(&w, 1, 0, 0);
    /* 200 requests for a 4 MiB frame, never read */
    int sent = 0;
    for (int i = 0; i < 200; i++) {
        if (zmq_send(slow, w.p, w.len, ZMQ_DONTWAIT) >= 0) sent++;
        spsw_control_request_t r;
        assert_int_equal(spsw_control_poll(c, 5, &r), 0);
    }
    assert_true(sent > 8);
    /* gone viewers that had parked fetches */
    for (int v = 0; v < 3; v++) {
        spsw_control_client_t *k = client(c);
        uint8_t rep[64];
        size_t rl;
        w.len = 0;
        spsw__ctl_enc_get(&w, 1, 1000, 60000);
        assert_int_equal(spsw_control_client_raw(k, w.p, w.len, 500, rep, sizeof rep, &rl), 0); /* parked: no answer */
        for (int i = 0; i < 20; i++) {
            spsw_control_request_t r;
            assert_true(spsw_control_poll(c, 5, &r) >= 0);
        }
        spsw_control_client_destroy(k);
    }
    for (int f = 0; f < 30; f++) {
        assert_int_equal(spsw_control_publish(c, px, W, H, (size_t)W * 4, &m), 0);
        spsw_control_request_t r;
        assert_true(spsw_control_poll(c, 0, &r) >= 0);
    }
    spsw_net_stats_t s;
    spsw_control_get_stats(c, &s);
    assert_true(s.dropped_unexpected >= 1); /* answers lost, not waited for */
    assert_int_equal(m.frame, 31);
    free(px);
    spsw__wbuf_free(&w);
    zmq_close(slow);
    zmq_ctx_term(ctx);
    spsw_control_destroy(c);
}

static void test_create_refusals(void **st)
{
    (void)st;
    spsw_control_opts_t o;
    spsw_control_opts_default(&o);
    spsw_control_t *c = NULL;
    char err[256];
    o.max_side = 3;
    assert_int_equal(spsw_control_create(&c, &o, err, sizeof err), SPSW_EINVAL);
    assert_null(c);
    spsw_control_opts_default(&o);
    o.bind = "tcp://256.1.1.1:5";
    assert_int_equal(spsw_control_create(&c, &o, err, sizeof err), SPSW_ENET);
    assert_non_null(strstr(err, "cannot bind"));
    spsw_control_opts_default(&o);
    c = mk(4);
    uint8_t px[64];
    spsw_control_meta_t m = {0};
    assert_int_equal(spsw_control_publish(c, px, 0, 4, 16, &m), SPSW_EINVAL);
    assert_int_equal(spsw_control_publish(c, px, 4, 4, 8, &m), SPSW_EINVAL); /* stride < width * 4 */
    assert_int_equal(spsw_control_publish(c, px, 5000, 4, 20000, &m), SPSW_EINVAL);
    spsw_control_destroy(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_set_roundtrip),          cmocka_unit_test(test_set_refusals),
        cmocka_unit_test(test_set_truncated),          cmocka_unit_test(test_header_types),
        cmocka_unit_test(test_frame_get_reply_codecs), cmocka_unit_test(test_random_payloads),
        cmocka_unit_test(test_socket_set_and_refuse),  cmocka_unit_test(test_parked_fetch_and_newest),
        cmocka_unit_test(test_dead_and_slow_viewers),  cmocka_unit_test(test_create_refusals),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
