/* cmocka: the server's state machine on the in-memory transport — no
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

#define NN 4          /* nodes */
#define FRAME_MS 60   /* frame deadline: only failing cases wait for it */
#define W 64
#define H 64

enum { K_RENDERED, K_IMAGE, K_DONE, K_N };
enum { F_NONE, F_DROP, F_DUP, F_STALE, F_REORDER, F_KILL };
static const char *const kind_name[K_N] = {"RENDERED", "IMAGE", "DONE"};

typedef struct {
    spsw__tp_mem_t mem;
    int n;
    struct {
        uint8_t id[2];
        int index, target, target_kdnode, ready_sent, dead, never_ready, error_at_start;
        uint64_t block_bytes, block_got;
    } nd[NN];
    /* the fault of the next frame: node, kind, what */
    int f_node, f_kind, f_what;
    int frames_seen;
} rig_t;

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
            spsw_plane_t p = {0, 0, 2, 2, 8, px};
            spsw__enc_image(&w, fr, r->nd[i].index, r->nd[i].target_kdnode, &p);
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
    } else if (h.type == SPSW__MSG_FRAME) {
        r->frames_seen++;
        if (r->f_what == F_KILL && r->f_node == i) {
            r->nd[i].dead = 1;
            return 0;
        }
        const int root = r->nd[i].target == -1;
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
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    rig_t r;
    spsw_server_t *s = rig_up(&r, v, tf);
    register_all(&r, -1);
    assert_int_equal(spsw_server_start(s), 0);
    for (int i = 0; i < NN; i++) assert_int_equal(r.nd[i].block_got, r.nd[i].block_bytes);
    assert_true(root_of(&r) >= 0);
    for (int f = 0; f < 3; f++) frame(s, 0, NULL);
    assert_int_equal(r.frames_seen, 3 * NN);
    const spsw_plane_t *base;
    assert_int_equal(spsw_server_last_base(s, &base, NULL), 0);
    assert_int_equal(base->w, 2); /* the root's image */
    spsw_server_destroy(s);
    spsw__tp_mem_clear(&r.mem);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* Every message of a frame, from the root and from a leaf, dropped /
 * duplicated / stale, and every node's messages reordered. */
static void test_every_step(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    rig_t r;
    spsw_server_t *s = rig_up(&r, v, tf);
    register_all(&r, -1);
    assert_int_equal(spsw_server_start(s), 0);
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
    spsw_server_destroy(s);
    spsw__tp_mem_clear(&r.mem);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* A node that dies: that frame and every later one fail naming it. */
static void test_killed_node(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    rig_t r;
    spsw_server_t *s = rig_up(&r, v, tf);
    register_all(&r, -1);
    assert_int_equal(spsw_server_start(s), 0);
    frame(s, 0, NULL);
    const int k = (root_of(&r) + 2) % NN;
    r.f_node = k;
    r.f_what = F_KILL;
    char name[32];
    snprintf(name, sizeof name, "from node %d (pid %d", k, 1000 + k);
    frame(s, SPSW_ETIMEOUT, name);
    r.f_what = F_NONE;
    frame(s, SPSW_ETIMEOUT, name);
    spsw_server_destroy(s);
    spsw__tp_mem_clear(&r.mem);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* Start-up faults: a duplicate REGISTER is dropped and start-up goes on; a
 * node that never gets ready, or reports an ERROR, fails the start naming it. */
static void test_startup(void **st)
{
    (void)st;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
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
        spsw_server_destroy(s);
        spsw__tp_mem_clear(&r.mem);
    }
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frames),
        cmocka_unit_test(test_every_step),
        cmocka_unit_test(test_killed_node),
        cmocka_unit_test(test_startup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
