/* The spsw render node: register, receive the block, render and merge frames. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "net.h"
#include "insitu.h"

enum { ST_REGISTERED = 0, ST_ASSIGNED = 1, ST_READY = 2 };

/* What the server socket's monitor reports: (dis)connections, and a CURVE
 * handshake the server refused (libzmq >= 4.3), so that a node with the
 * wrong key says so instead of "the server is gone". */
#ifdef ZMQ_EVENT_HANDSHAKE_FAILED_AUTH
#define MON_AUTH_EVENTS (ZMQ_EVENT_HANDSHAKE_FAILED_AUTH | ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL)
#else
#define MON_AUTH_EVENTS 0
#endif
#define MON_EVENTS (ZMQ_EVENT_CONNECTED | ZMQ_EVENT_DISCONNECTED | MON_AUTH_EVENTS)

typedef struct pend {
    int valid;
    uint32_t frame;
    spsw_plane_t img;
} pend_t;

struct spsw_node {
    spsw_allocator_t alloc; /* all zero: malloc/free */
    spsw__net_t net;
    void *ctx;
    int own_ctx;
    void *srv, *peer, *out, *mon, *zap;
    char endpoint[256];
    char connect[256];
    int threads;
    int server_timeout_ms;
    double t_created;
    int connected_once, gone, stopped;
    int state;
    spsw__msg_assign_t as;
    uint8_t *block;
    uint64_t block_got;
    spsw_volume_t *vol;
    const spsw_volume_t *insitu; /* borrowed block (in situ), else NULL */
    spsw_box_t insitu_owned;
    spsw_renderer_t *r;
    spsw_tf_t *tf;
    uint32_t tf_serial;
    int have_tf;
    /* frame state */
    uint32_t frame;
    int busy;
    uint32_t step;
    spsw_factor_t f;
    spsw_plane_t acc;
    uint8_t *front; /* per kd node: which child is in front this frame */
    pend_t pend[SPSW__MAX_MERGES];
    double t_render_ms, t_merge0;
    spsw__wbuf_t w;
    char errmsg[512];
    /* in situ (lib/net/insitu.c): hooks, a held frame, send deadline */
    spsw__node_hooks_t hk;
    int held, send_ms;
    double send_until; /* absolute cap on send deadlines (0: none) */
    spsw_camera_t h_cam;
    float h_ert;
    spsw_shading_t h_shading;
    uint32_t h_tf_serial;
};

static const spsw_allocator_t *n_al(const spsw_node_t *n) { return spsw__alloc_or_null(&n->alloc); }
static void *n_alloc(spsw_node_t *n, size_t sz) { return spsw__alloc(&n->alloc, sz); }
static void n_free(spsw_node_t *n, void *p) { spsw__free(&n->alloc, p); }

static int nfail(spsw_node_t *n, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int nfail(spsw_node_t *n, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    spsw__vsetmsg(n->errmsg, sizeof n->errmsg, fmt, ap);
    va_end(ap);
    spsw__log(&n->net, SPSW_LOG_ERROR, "%s", n->errmsg);
    return code;
}

SPSW_API void spsw_node_opts_default(spsw_node_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->listen = "tcp://127.0.0.1:*";
    o->threads = 1;
    o->server_timeout_ms = 10000;
    spsw_net_limits_default(&o->limits);
    o->log_level = SPSW_LOG_INFO;
}

static void plane_release(spsw_node_t *n, spsw_plane_t *p)
{
    n_free(n, p->rgba);
    memset(p, 0, sizeof *p);
}

static int plane_new(spsw_node_t *n, spsw_plane_t *p, const spsw_rect_t *r)
{
    memset(p, 0, sizeof *p);
    p->x = r->x;
    p->y = r->y;
    if (r->w <= 0 || r->h <= 0) return 0; /* empty */
    size_t nf = (size_t)r->w * (size_t)r->h * 4;
    p->rgba = n_alloc(n, nf * sizeof(float));
    if (!p->rgba) return SPSW_ENOMEM;
    memset(p->rgba, 0, nf * sizeof(float));
    p->w = r->w;
    p->h = r->h;
    p->stride = (size_t)r->w * 4;
    return 0;
}

SPSW_API void spsw_node_destroy(spsw_node_t *n)
{
    if (!n) return;
    /* Stop the monitor while its PAIR is still open and drained: libzmq's I/O
     * thread sends events with a blocking send under the monitor lock, so an
     * event aimed at a closed PAIR would block it forever (and deadlock the
     * stop below, leaving the node hung at exit). */
    if (n->mon) {
        zmq_msg_t m;
        zmq_msg_init(&m);
        while (zmq_msg_recv(&m, n->mon, ZMQ_DONTWAIT) >= 0) {}
        zmq_msg_close(&m);
    }
    if (n->srv && n->mon) zmq_socket_monitor(n->srv, NULL, 0);
    if (n->mon) {
        int zero = 0;
        zmq_setsockopt(n->mon, ZMQ_LINGER, &zero, sizeof zero);
        zmq_close(n->mon);
    }
    if (n->srv) zmq_close(n->srv);
    if (n->peer) zmq_close(n->peer);
    if (n->out) zmq_close(n->out);
    if (n->zap) zmq_close(n->zap);
    if (n->own_ctx && n->ctx) zmq_ctx_term(n->ctx);
    for (int i = 0; i < SPSW__MAX_MERGES; i++) plane_release(n, &n->pend[i].img);
    plane_release(n, &n->acc);
    spsw_renderer_destroy(n->r);
    spsw_tf_destroy(n->tf);
    spsw_volume_destroy(n->vol);
    n_free(n, n->block);
    n_free(n, n->front);
    spsw__wbuf_free(&n->w);
    n_free(n, n);
}

SPSW_API const char *spsw_node_endpoint(const spsw_node_t *n) { return n ? n->endpoint : ""; }
SPSW_API const char *spsw_node_errmsg(const spsw_node_t *n) { return n ? n->errmsg : ""; }
SPSW_API int spsw_node_index(const spsw_node_t *n) { return (n && n->state > ST_REGISTERED) ? n->as.index : -1; }
SPSW_API int spsw_node_get_stats(const spsw_node_t *n, spsw_net_stats_t *st)
{
    if (!n || !st) return SPSW_EINVAL;
    *st = n->net.stats;
    return 0;
}

static double send_deadline(const spsw_node_t *n)
{
    double d = spsw__now_ms() + n->send_ms;
    return n->send_until > 0 && n->send_until < d ? n->send_until : d;
}

static int send_srv(spsw_node_t *n, const void *buf, size_t len)
{
    return spsw__send(&n->net, n->srv, NULL, 0, buf, len, send_deadline(n));
}

static void send_error(spsw_node_t *n, uint32_t frame, int code, const char *msg)
{
    n->w.len = 0;
    spsw__enc_error(&n->w, frame, n->as.index, code, msg);
    if (!n->w.err) send_srv(n, n->w.p, n->w.len);
}

static int node_create(spsw_node_t **out, const spsw_node_opts_t *o, const spsw_volume_t *block,
                       const spsw_box_t *owned, char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !o || !o->connect) return SPSW_EINVAL;
    *out = NULL;
    spsw_volume_desc_t bd;
    if (block) {
        if (!owned || spsw_volume_get_desc(block, &bd) != 0) return SPSW_EINVAL;
        for (int i = 0; i < 3; i++)
            if (owned->lo[i] < bd.offset[i] || owned->hi[i] > bd.offset[i] + bd.dims[i] ||
                owned->lo[i] >= owned->hi[i]) {
                if (err) snprintf(err, errlen, "the owned box is not inside the attached array");
                return SPSW_EINVAL;
            }
    }
    if (strlen(o->connect) >= 256 || (o->listen && strlen(o->listen) >= 250)) return SPSW_EINVAL;
    spsw_node_t *n = spsw__calloc(o->alloc, 1, sizeof *n);
    if (!n) return SPSW_ENOMEM;
    spsw__alloc_copy(&n->alloc, o->alloc);
    spsw__wbuf_init(&n->w, n_al(n));
    n->net.log = o->log;
    n->net.log_user = o->log_user;
    n->net.log_level = o->log_level;
    spsw__copy_limits(&n->net.lim, &o->limits);
    n->net.curve = o->curve;
    snprintf(n->net.who, sizeof n->net.who, "node");
    n->threads = o->threads > 0 ? o->threads : 1;
    n->server_timeout_ms = o->server_timeout_ms;
    n->send_ms = 2000;
    n->t_created = spsw__now_ms();
    n->as.index = SPSW__SENDER_NONE;
    snprintf(n->connect, sizeof n->connect, "%s", o->connect);
    if (block) {
        n->insitu = block;
        n->insitu_owned = *owned;
    }
    int rc = 0;
    if (o->zmq_context) {
        n->ctx = o->zmq_context;
    } else {
        n->ctx = zmq_ctx_new();
        n->own_ctx = 1;
    }
    if (!n->ctx) rc = SPSW_ENET;
    if (!rc) {
        rc = spsw__zap_open(&n->net, n->ctx, &n->zap);
        if (rc && err) snprintf(err, errlen, "CURVE set-up failed (keys must be 40-character Z85)");
    }
    /* peer socket: where children send their images */
    if (!rc) n->peer = zmq_socket(n->ctx, ZMQ_ROUTER);
    if (!rc && !n->peer) rc = SPSW_ENET;
    if (!rc) rc = spsw__sock_common(&n->net, n->peer, 1000, 5000);
    if (!rc) rc = spsw__sock_curve(&n->net, n->peer, 1);
    char ep[256];
    if (!rc) {
        if (spsw__endpoint_norm(o->listen ? o->listen : "tcp://127.0.0.1:*", ep, sizeof ep) != 0 ||
            zmq_bind(n->peer, ep) != 0) {
            if (err) snprintf(err, errlen, "cannot bind %s: %s", o->listen ? o->listen : "(null)",
                              zmq_strerror(zmq_errno()));
            rc = SPSW_ENET;
        } else {
            spsw__last_endpoint(n->peer, n->endpoint, sizeof n->endpoint);
        }
    }
    /* server socket, with a monitor that tells when the server is gone */
    if (!rc) n->srv = zmq_socket(n->ctx, ZMQ_DEALER);
    if (!rc && !n->srv) rc = SPSW_ENET;
    int hb_timeout = n->server_timeout_ms > 0 ? n->server_timeout_ms : 0;
    if (!rc) rc = spsw__sock_common(&n->net, n->srv, hb_timeout ? 1000 : 0, hb_timeout);
    if (!rc) rc = spsw__sock_curve(&n->net, n->srv, 0);
    if (!rc && strncmp(o->connect, "inproc://", 9) != 0) {
        char mep[64];
        snprintf(mep, sizeof mep, "inproc://spsw-node-mon-%p", (void *)n);
        if (zmq_socket_monitor(n->srv, mep, MON_EVENTS) != 0) rc = SPSW_ENET;
        if (!rc) n->mon = zmq_socket(n->ctx, ZMQ_PAIR);
        if (!rc && (!n->mon || zmq_connect(n->mon, mep) != 0)) rc = SPSW_ENET;
    }
    if (!rc && zmq_connect(n->srv, o->connect) != 0) {
        if (err) snprintf(err, errlen, "cannot connect to %s: %s", o->connect, zmq_strerror(zmq_errno()));
        rc = SPSW_ENET;
    }
    if (!rc) {
        spsw__msg_register_t m;
        memset(&m, 0, sizeof m);
        m.pid = (uint32_t)getpid();
        if (gethostname(m.host, sizeof m.host - 1) != 0) snprintf(m.host, sizeof m.host, "?");
        m.host[sizeof m.host - 1] = '\0';
        for (char *c = m.host; *c; c++)
            if (*c < 0x20 || *c > 0x7e) *c = '?';
        snprintf(m.endpoint, sizeof m.endpoint, "%s", n->endpoint);
        if (block) {
            m.flags = SPSW__REG_INSITU;
            m.owned = *owned;
            for (int i = 0; i < 3; i++) {
                m.array.lo[i] = bd.offset[i];
                m.array.hi[i] = bd.offset[i] + bd.dims[i];
                m.domain[i] = bd.domain[i];
                m.spacing[i] = bd.spacing[i] > 0 ? bd.spacing[i] : 1.0;
            }
            m.dtype = (uint8_t)bd.dtype;
        }
        n->w.len = 0;
        spsw__enc_register(&n->w, &m);
        rc = n->w.err ? n->w.err : send_srv(n, n->w.p, n->w.len);
    }
    if (rc) {
        if (err && err[0] == '\0') snprintf(err, errlen, "node set-up failed: %s", spsw_strerror(rc));
        spsw_node_destroy(n);
        return rc;
    }
    spsw__log(&n->net, SPSW_LOG_INFO, "listening on %s, registering with %s", n->endpoint, o->connect);
    *out = n;
    return 0;
}

SPSW_API int spsw_node_create(spsw_node_t **out, const spsw_node_opts_t *o, char *err, size_t errlen)
{
    return node_create(out, o, NULL, NULL, err, errlen);
}

SPSW_API int spsw_node_create_insitu(spsw_node_t **out, const spsw_node_opts_t *o,
                                     const spsw_volume_t *block, const spsw_box_t *owned, char *err,
                                     size_t errlen)
{
    if (!block || !owned) return SPSW_EINVAL;
    return node_create(out, o, block, owned, err, errlen);
}

static int become_ready(spsw_node_t *n)
{
    int rc = spsw_renderer_create(&n->r, n_al(n));
    if (!rc) rc = spsw_renderer_set_threads(n->r, n->threads);
    /* a borrowed in-situ block may be rewritten in place at any time (its
     * owner need not tell): preprocess it every frame, keep nothing */
    if (!rc && n->insitu) rc = spsw_renderer_set_cache_limit(n->r, 0);
    if (rc) return nfail(n, rc, "cannot create the renderer: %s", spsw_strerror(rc));
    n->state = ST_READY;
    n->w.len = 0;
    spsw__enc_simple(&n->w, SPSW__MSG_READY, 0, n->as.index);
    rc = n->w.err ? n->w.err : send_srv(n, n->w.p, n->w.len);
    if (rc) return nfail(n, rc, "cannot send READY");
    return 0;
}

/* ---------------------------------------------------------------- server messages */
static int on_assign(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_assign_t a;
    if (n->state != ST_REGISTERED) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "already assigned");
        return 0;
    }
    if (spsw__dec_assign(rx->payload, rx->plen, &n->net.lim, &a) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad ASSIGN");
        return 0;
    }
    if ((a.dtype == 0) != (n->insitu != NULL)) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr,
                   n->insitu ? "ASSIGN with a block for an in-situ node" : "ASSIGN without a block");
        return 0;
    }
    if (n->insitu && memcmp(&a.owned, &n->insitu_owned, sizeof a.owned) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "ASSIGN of another box than declared");
        return 0;
    }
    n->front = n_alloc(n, (size_t)a.kdnodes);
    n->block = n->insitu ? NULL : n_alloc(n, a.block_bytes ? (size_t)a.block_bytes : 1);
    if ((!n->block && !n->insitu) || !n->front) return nfail(n, SPSW_ENOMEM, "out of memory for a block of %llu bytes",
                                (unsigned long long)a.block_bytes);
    if (a.target >= 0) {
        n->out = zmq_socket(n->ctx, ZMQ_DEALER);
        if (!n->out || spsw__sock_common(&n->net, n->out, 0, 0) != 0 ||
            spsw__sock_curve(&n->net, n->out, 0) != 0 || zmq_connect(n->out, a.target_endpoint) != 0)
            return nfail(n, SPSW_ENET, "cannot connect to node %d at %s", a.target, a.target_endpoint);
    }
    n->as = a;
    n->block_got = 0;
    n->state = ST_ASSIGNED;
    snprintf(n->net.who, sizeof n->net.who, "node %d", a.index);
    spsw__log(&n->net, SPSW_LOG_INFO, "box [%d,%d)x[%d,%d)x[%d,%d) of %dx%dx%d, %u merges, sends to %s%s",
              a.owned.lo[0], a.owned.hi[0], a.owned.lo[1], a.owned.hi[1], a.owned.lo[2], a.owned.hi[2],
              a.domain[0], a.domain[1], a.domain[2], (unsigned)a.nmerge,
              a.target < 0 ? "the server" : "node ", a.target < 0 ? "" : a.target_endpoint);
    if (n->insitu) return become_ready(n);
    return 0;
}

static int on_block(spsw_node_t *n, const spsw__rx_t *rx)
{
    uint64_t off, total;
    const uint8_t *data;
    size_t len;
    if (n->state != ST_ASSIGNED) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "BLOCK when not receiving a block");
        return 0;
    }
    if (spsw__dec_block(rx->payload, rx->plen, &off, &total, &data, &len) != 0 ||
        total != n->as.block_bytes || off != n->block_got) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad BLOCK (offset/total)");
        return 0;
    }
    memcpy(n->block + off, data, len);
    n->block_got += len;
    if (n->block_got < total) return 0;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = (spsw_dtype_t)n->as.dtype;
    for (int i = 0; i < 3; i++) {
        d.dims[i] = n->as.ghost.hi[i] - n->as.ghost.lo[i];
        d.offset[i] = n->as.ghost.lo[i];
        d.domain[i] = n->as.domain[i];
        d.spacing[i] = n->as.spacing[i];
    }
    d.data = n->block;
    int rc = spsw_volume_create(&n->vol, &d, n_al(n));
    if (rc) return nfail(n, rc, "cannot wrap the received block: %s", spsw_strerror(rc));
    rc = become_ready(n);
    if (rc) return rc;
    spsw__log(&n->net, SPSW_LOG_DEBUG, "block of %llu bytes received", (unsigned long long)total);
    return 0;
}

static int on_tf(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_tf_t m;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "TF before the block is complete");
        return 0;
    }
    if (spsw__dec_tf(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad TF");
        return 0;
    }
    spsw_tf_t *tf = NULL;
    float *tab = n_alloc(n, (size_t)m.entries * 4 * sizeof(float));
    if (!tab) return nfail(n, SPSW_ENOMEM, "out of memory for a transfer function");
    spsw__floats_from_le(tab, m.table_le, (size_t)m.entries * 4);
    int rc = spsw_tf_create(&tf, m.entries, m.vmin, m.vmax, n_al(n));
    if (!rc) rc = spsw_tf_set_table(tf, tab, m.entries);
    if (!rc) rc = spsw_tf_set_gradient_ramp(tf, m.g_lo, m.g_hi);
    n_free(n, tab);
    if (!rc) rc = spsw_renderer_set_tf(n->r, tf);
    if (rc) {
        spsw_tf_destroy(tf);
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "TF refused by the core");
        return 0;
    }
    spsw_tf_destroy(n->tf);
    n->tf = tf;
    n->tf_serial = m.serial;
    n->have_tf = 1;
    return 0;
}

static void frame_fail(spsw_node_t *n, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void frame_fail(spsw_node_t *n, int code, const char *fmt, ...)
{
    char msg[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    spsw__log(&n->net, SPSW_LOG_ERROR, "frame %u: %s", (unsigned)n->frame, msg);
    send_error(n, n->frame, code, msg);
    n->busy = 0;
    n->held = 0;
    plane_release(n, &n->acc);
}

/* acc = merge of acc and in (in in front or behind), over the union rect. */
static int merge_into(spsw_node_t *n, spsw_plane_t *in, int in_front)
{
    spsw_plane_t *acc = &n->acc;
    if (in->w <= 0 || in->h <= 0) return 0;
    if (acc->w <= 0 || acc->h <= 0) {
        plane_release(n, acc);
        *acc = *in;
        memset(in, 0, sizeof *in);
        return 0;
    }
    spsw_rect_t ra = {acc->x, acc->y, acc->w, acc->h}, rb = {in->x, in->y, in->w, in->h}, u;
    spsw_rect_union(&ra, &rb, &u);
    spsw_plane_t out;
    int rc = plane_new(n, &out, &u);
    if (rc) return rc;
    rc = in_front ? spsw_composite_over(in, acc, &out) : spsw_composite_over(acc, in, &out);
    if (rc) {
        plane_release(n, &out);
        return rc;
    }
    plane_release(n, acc);
    *acc = out;
    return 0;
}

/* Merge pending images in schedule order; pass the result on when complete. */
static void progress(spsw_node_t *n)
{
    if (!n->busy || n->held) return; /* a held frame merges once rendered */
    while (n->step < n->as.nmerge) {
        pend_t *p = &n->pend[n->step];
        if (!p->valid || p->frame != n->frame) return;
        spsw_plane_t *in = &p->img;
        p->valid = 0;
        const spsw_rect_t ir = {in->x, in->y, in->w, in->h};
        if (!spsw__rect_in_plane(&ir, n->f.width, n->f.height)) {
            spsw__log(&n->net, SPSW_LOG_WARN, "dropped image of node %d for frame %u: outside the base plane",
                      n->as.merge[n->step].from, (unsigned)p->frame);
            n->net.stats.dropped++;
            n->net.stats.dropped_malformed++;
            plane_release(n, in);
            return;
        }
        int kd = n->as.merge[n->step].kdnode;
        /* Our accumulated image is always the child[0] subtree of kd. */
        int in_front = n->front[kd] == 1;
        int rc = merge_into(n, in, in_front);
        plane_release(n, in);
        if (rc) {
            frame_fail(n, rc, "merging the image of node %d failed: %s", n->as.merge[n->step].from,
                       spsw_strerror(rc));
            return;
        }
        n->step++;
    }
    /* complete: send on */
    n->w.len = 0;
    spsw__enc_image(&n->w, n->frame, n->as.index, n->as.target_kdnode, &n->acc);
    if (n->w.err) {
        frame_fail(n, n->w.err, "cannot encode the image");
        return;
    }
    int rc;
    if (n->as.target < 0) rc = send_srv(n, n->w.p, n->w.len);
    else rc = spsw__send(&n->net, n->out, NULL, 0, n->w.p, n->w.len, send_deadline(n));
    if (rc) {
        if (n->as.target >= 0)
            frame_fail(n, rc, "cannot send the image to node %d (%s)", n->as.target, n->as.target_endpoint);
        else
            frame_fail(n, rc, "cannot send the final image");
        return;
    }
    double merge_ms = spsw__now_ms() - n->t_merge0;
    n->w.len = 0;
    spsw__enc_done(&n->w, n->frame, n->as.index, n->t_render_ms, merge_ms);
    if (!n->w.err) send_srv(n, n->w.p, n->w.len);
    n->busy = 0;
    plane_release(n, &n->acc);
}

static int render_frame(spsw_node_t *n);
static int on_frame(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_frame_t m;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "FRAME before the block is complete");
        return 0;
    }
    if (rx->hdr.frame <= n->frame && n->frame != 0) {
        spsw__drop(&n->net, SPSW__DROP_STALE, "server", &rx->hdr, NULL);
        return 0;
    }
    if (spsw__dec_frame(rx->payload, rx->plen, &n->net.lim, &m) != 0 || m.kdnodes != n->as.kdnodes) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad FRAME");
        return 0;
    }
    if (n->busy)
        spsw__log(&n->net, SPSW_LOG_WARN, "frame %u abandoned (step %u of %u) for frame %u",
                  (unsigned)n->frame, (unsigned)n->step, (unsigned)n->as.nmerge, (unsigned)rx->hdr.frame);
    plane_release(n, &n->acc);
    n->frame = rx->hdr.frame;
    n->busy = 1;
    n->held = 0;
    n->step = 0;
    for (uint32_t i = 0; i < n->as.nmerge; i++)
        if (n->pend[i].valid && n->pend[i].frame != n->frame) {
            plane_release(n, &n->pend[i].img);
            n->pend[i].valid = 0;
        }
    memcpy(n->front, m.front, (size_t)m.kdnodes);
    n->h_cam = m.cam;
    n->h_ert = m.ert;
    n->h_shading = m.shading;
    n->h_tf_serial = m.tf_serial;
    if (n->hk.gate) { /* in situ: render at the simulation step the server named */
        char msg[256] = "";
        int g = n->hk.gate(n->hk.user, n->frame, msg, sizeof msg);
        if (g < 0) {
            frame_fail(n, g, "%s", msg);
            return 0;
        }
        if (g == 1) {
            n->held = 1;
            return 0;
        }
    }
    return render_frame(n);
}

/* Render the current frame's own box (settings in h_*), then merge. */
static int render_frame(spsw_node_t *n)
{
    n->held = 0;
    double t0 = spsw__now_ms();
    if (!n->have_tf || n->h_tf_serial != n->tf_serial) {
        frame_fail(n, SPSW_ESTATE, "transfer function %u not received", (unsigned)n->h_tf_serial);
        return 0;
    }
    int rc = spsw_factor_compute(&n->f, &n->h_cam, n->as.domain, n->as.spacing);
    if (rc) {
        frame_fail(n, rc, "cannot factor the camera: %s", spsw_strerror(rc));
        return 0;
    }
    spsw_renderer_set_ert(n->r, n->h_ert);
    spsw_renderer_set_shading(n->r, &n->h_shading);
    spsw_rect_t fp;
    rc = spsw_box_footprint(&n->f, &n->as.owned, &fp);
    if (!rc) rc = plane_new(n, &n->acc, &fp);
    if (!rc && n->acc.w > 0)
        rc = spsw_render_box(n->r, n->insitu ? n->insitu : n->vol, &n->f, &n->as.owned, &n->acc);
    if (rc) {
        frame_fail(n, rc, "render failed: %s %s", spsw_strerror(rc), spsw_renderer_errmsg(n->r));
        return 0;
    }
    double t1 = spsw__now_ms();
    n->t_render_ms = t1 - t0;
    n->t_merge0 = t1;
    n->w.len = 0;
    spsw__enc_simple(&n->w, SPSW__MSG_RENDERED, n->frame, n->as.index);
    if (!n->w.err) send_srv(n, n->w.p, n->w.len);
    progress(n);
    return 0;
}

static int handle_server(spsw_node_t *n)
{
    for (;;) {
        spsw__rx_t rx;
        int g = spsw__recv(&n->net, n->srv, 0, &rx, "server");
        if (g < 0) return nfail(n, g, "receive from the server failed");
        if (g == 0) {
            int ev = 0;
            size_t sz = sizeof ev;
            if (zmq_getsockopt(n->srv, ZMQ_EVENTS, &ev, &sz) != 0 || !(ev & ZMQ_POLLIN)) return 0;
            continue;
        }
        int rc = 0;
        const spsw__hdr_t *h = &rx.hdr;
        if (h->sender != SPSW__SENDER_SERVER) {
            spsw__drop(&n->net, SPSW__R_FIELDS, "server", h, "sender is not the server");
        } else {
            switch (h->type) {
            case SPSW__MSG_ASSIGN: rc = on_assign(n, &rx); break;
            case SPSW__MSG_BLOCK: rc = on_block(n, &rx); break;
            case SPSW__MSG_TF: rc = on_tf(n, &rx); break;
            case SPSW__MSG_FRAME: rc = on_frame(n, &rx); break;
            case SPSW__MSG_STOP:
                if (spsw__dec_empty(rx.payload, rx.plen) == 0) {
                    n->stopped = 1;
                    spsw__log(&n->net, SPSW_LOG_INFO, "stop received");
                } else {
                    spsw__drop(&n->net, SPSW__R_FIELDS, "server", h, "bad STOP");
                }
                break;
            case SPSW__MSG_PING: break;
            case SPSW__MSG_AT_STEP: /* in situ only */
                if (!n->hk.rx || n->hk.rx(n->hk.user, &rx) != 1)
                    spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", h, "not an in-situ node");
                break;
            case SPSW__MSG_ERROR: {
                int32_t code;
                char msg[SPSW__STR_MAX + 1];
                if (spsw__dec_error(rx.payload, rx.plen, &code, msg, sizeof msg) == 0) {
                    if (n->state == ST_REGISTERED) { /* refused at registration */
                        spsw__rx_close(&rx);
                        n->gone = 1;
                        return nfail(n, code, "the server refused this node: %s", msg);
                    }
                    spsw__log(&n->net, SPSW_LOG_ERROR, "server says: %s", msg);
                } else
                    spsw__drop(&n->net, SPSW__R_FIELDS, "server", h, "bad ERROR");
                break;
            }
            default: spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", h, "not a server message"); break;
            }
        }
        spsw__rx_close(&rx);
        if (rc) return rc;
        if (n->stopped) return 0;
    }
}

static int on_peer_image(spsw_node_t *n, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_image_t m;
    const spsw__hdr_t *h = &rx->hdr;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "IMAGE before the block is complete");
        return 0;
    }
    if (spsw__dec_image(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, from, h, "bad IMAGE");
        return 0;
    }
    int k = -1;
    for (uint32_t i = 0; i < n->as.nmerge; i++)
        if (n->as.merge[i].child == m.kdnode && n->as.merge[i].from == h->sender) k = (int)i;
    if (k < 0) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "not an image this node merges");
        return 0;
    }
    /* Accept the current frame while it is in progress, or the next one
     * (a faster peer); anything else is stale. */
    int cur_ok = h->frame == n->frame && n->busy && (uint32_t)k >= n->step;
    int next_ok = h->frame == n->frame + 1;
    if (!cur_ok && !next_ok) {
        spsw__drop(&n->net, SPSW__DROP_STALE, from, h, NULL);
        return 0;
    }
    pend_t *p = &n->pend[k];
    plane_release(n, &p->img);
    p->valid = 0;
    int rc = plane_new(n, &p->img, &m.rect);
    if (rc) return nfail(n, rc, "out of memory for a peer image");
    if (p->img.w > 0) spsw__floats_from_le(p->img.rgba, m.pixels_le, (size_t)m.rect.w * m.rect.h * 4);
    p->valid = 1;
    p->frame = h->frame;
    progress(n);
    return 0;
}

static int handle_peer(spsw_node_t *n)
{
    for (;;) {
        spsw__rx_t rx;
        int g = spsw__recv(&n->net, n->peer, 1, &rx, "a peer");
        if (g < 0) return nfail(n, g, "receive from peers failed");
        if (g == 0) {
            int ev = 0;
            size_t sz = sizeof ev;
            if (zmq_getsockopt(n->peer, ZMQ_EVENTS, &ev, &sz) != 0 || !(ev & ZMQ_POLLIN)) return 0;
            continue;
        }
        char from[48];
        if (rx.hdr.sender >= 0 && rx.hdr.sender < n->as.nnodes) snprintf(from, sizeof from, "node %d", (int)rx.hdr.sender);
        else snprintf(from, sizeof from, "a peer");
        int rc = 0;
        if (rx.hdr.type == SPSW__MSG_IMAGE) rc = on_peer_image(n, &rx, from);
        else spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, &rx.hdr, "not a peer message");
        spsw__rx_close(&rx);
        if (rc) return rc;
    }
}

static int handle_monitor(spsw_node_t *n)
{
    for (;;) {
        zmq_msg_t a, b;
        zmq_msg_init(&a);
        if (zmq_msg_recv(&a, n->mon, ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(&a);
            return 0;
        }
        uint16_t ev = 0;
        if (zmq_msg_size(&a) >= 2) memcpy(&ev, zmq_msg_data(&a), 2);
        int more = zmq_msg_more(&a);
        zmq_msg_close(&a);
        if (more) {
            zmq_msg_init(&b);
            zmq_msg_recv(&b, n->mon, 0);
            zmq_msg_close(&b);
        }
        if (ev == ZMQ_EVENT_CONNECTED) n->connected_once = 1;
        if (MON_AUTH_EVENTS && (ev & MON_AUTH_EVENTS)) {
            n->gone = 1;
            return nfail(n, SPSW_ENET, "authentication failed: the server at %s refused this node's CURVE "
                                       "handshake (it needs the cluster key pair, or the client pair the "
                                       "server allows)", n->connect);
        }
        if (ev == ZMQ_EVENT_DISCONNECTED && n->connected_once) {
            n->gone = 1;
            return nfail(n, SPSW_ENET, "the server at %s is gone (disconnected)", n->connect);
        }
    }
}

SPSW_API int spsw_node_poll(spsw_node_t *n, int timeout_ms)
{
    if (!n) return SPSW_EINVAL;
    if (n->stopped) return 1;
    if (n->gone) return SPSW_ENET;
    zmq_pollitem_t it[4] = {{n->srv, 0, ZMQ_POLLIN, 0}, {n->peer, 0, ZMQ_POLLIN, 0},
                            {n->mon, 0, ZMQ_POLLIN, 0}, {n->zap, 0, ZMQ_POLLIN, 0}};
    int nit = n->mon ? 3 : 2;
    if (n->zap) {
        if (nit == 2) it[2] = it[3];
        nit++;
    }
    long to = timeout_ms;
    if (n->state == ST_REGISTERED && n->server_timeout_ms >= 0) {
        double left = n->t_created + n->server_timeout_ms - spsw__now_ms();
        if (left <= 0)
            return nfail(n, SPSW_ETIMEOUT, "no assignment from %s within %d ms", n->connect,
                         n->server_timeout_ms);
        if (to < 0 || to > (long)left + 1) to = (long)left + 1;
    }
    int pr = zmq_poll(it, nit, to);
    if (pr < 0) {
        if (zmq_errno() == EINTR) return 0;
        return nfail(n, SPSW_ENET, "poll failed: %s", zmq_strerror(zmq_errno()));
    }
    int rc = 0;
    if (n->zap) spsw__zap_serve(&n->net, n->zap);
    if (it[0].revents & ZMQ_POLLIN) rc = handle_server(n);
    if (!rc && !n->stopped && (it[1].revents & ZMQ_POLLIN)) rc = handle_peer(n);
    if (!rc && !n->stopped && n->mon && (it[2].revents & ZMQ_POLLIN)) {
        /* Take what the server sent before it went away (a STOP) first. */
        rc = handle_server(n);
        if (!rc && !n->stopped) rc = handle_monitor(n);
    }
    if (rc) {
        /* tell the server why this node stops (best effort) */
        if (!n->gone) send_error(n, n->frame, rc, n->errmsg);
        return rc;
    }
    return n->stopped ? 1 : 0;
}

SPSW_API int spsw_node_run(spsw_node_t *n)
{
    if (!n) return SPSW_EINVAL;
    for (;;) {
        int rc = spsw_node_poll(n, 1000);
        if (rc == 1) return 0;
        if (rc < 0) return rc;
    }
}

/* ---------------------------------------------------------------- in-situ hooks (insitu.h) */
void spsw__node_set_hooks(spsw_node_t *n, const spsw__node_hooks_t *h)
{
    if (h) n->hk = *h;
    else memset(&n->hk, 0, sizeof n->hk);
}
void spsw__node_set_send_timeout(spsw_node_t *n, int ms) { n->send_ms = ms > 0 ? ms : 0; }
void spsw__node_set_send_until(spsw_node_t *n, double until_ms) { n->send_until = until_ms; }
int spsw__node_held(const spsw_node_t *n, uint32_t *frame)
{
    if (!n->held || !n->busy) return 0;
    if (frame) *frame = n->frame;
    return 1;
}
int spsw__node_render_held(spsw_node_t *n)
{
    if (!n->held || !n->busy) return 0;
    return render_frame(n);
}
void spsw__node_fail_held(spsw_node_t *n, int code, const char *msg)
{
    if (n->held && n->busy) frame_fail(n, code, "%s", msg);
}
int spsw__node_ready(const spsw_node_t *n) { return n->state == ST_READY && !n->gone && !n->stopped; }
int spsw__node_send_server(spsw_node_t *n, const void *buf, size_t len) { return send_srv(n, buf, len); }
spsw__net_t *spsw__node_net(spsw_node_t *n) { return &n->net; }
