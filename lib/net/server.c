/* The spsw server: registration, assignment, block distribution, frames. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "net.h"
#include "insitu.h"

typedef struct snode {
    uint8_t id[256];
    size_t idlen;
    long pid;
    char host[64];
    char endpoint[SPSW__STR_MAX + 1];
    int ready;
    spsw_box_t owned, ghost;
    int target; /* -1: root (sends to the server) */
    int insitu;
    spsw__msg_register_t decl; /* in situ: what the node declared */
    uint32_t rendered_frame, done_frame;
    double render_ms, merge_ms;
} snode_t;

struct spsw_server {
    spsw_allocator_t alloc; /* all zero: malloc/free */
    spsw__net_t net;
    void *ctx;
    int own_ctx;
    void *sock;
    void *zap;
    char endpoint[256];
    int nnodes, nreg;
    snode_t *nodes;
    const spsw_volume_t *volume;
    int insitu;
    int domain[3];
    double spacing[3];
    int startup_timeout_ms, frame_timeout_ms, heartbeat_ms;
    spsw_partition_t *part;
    int kdn;
    uint8_t *front;
    int started, stopped;
    /* settings */
    float *tf_table;
    spsw_tf_info_t tf;
    uint32_t tf_serial, tf_sent;
    spsw_shading_t shading;
    float ert;
    spsw_warp_fn warp;
    void *warp_user;
    /* frames */
    uint32_t frame;
    spsw_plane_t base;
    size_t base_cap; /* floats allocated in base.rgba */
    int have_base;
    spsw_factor_t factor;
    spsw__server_hooks_t hk; /* in situ (lib/net/insitu.c) */
    char errmsg[1024];
    char node_failed[900]; /* start-up: a node reported ERROR */
};

static void *s_alloc(spsw_server_t *s, size_t n) { return spsw__alloc(&s->alloc, n); }
static void s_free(spsw_server_t *s, void *p) { spsw__free(&s->alloc, p); }

static int fail(spsw_server_t *s, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(spsw_server_t *s, int code, const char *fmt, ...)
{
    char tmp[sizeof s->errmsg];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    memcpy(s->errmsg, tmp, sizeof tmp);
    spsw__log(&s->net, SPSW_LOG_DEBUG, "%s", s->errmsg);
    return code;
}

SPSW_API void spsw_server_opts_default(spsw_server_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->bind = "tcp://127.0.0.1:*";
    o->nodes = 1;
    o->startup_timeout_ms = 60000;
    o->frame_timeout_ms = 5000;
    o->heartbeat_ms = 1000;
    spsw_net_limits_default(&o->limits);
    o->log_level = SPSW_LOG_INFO;
}

static const char *node_name(const spsw_server_t *s, int i, char *buf, size_t cap)
{
    const snode_t *nd = &s->nodes[i];
    snprintf(buf, cap, "node %d (pid %ld on %s, %s)", i, nd->pid, nd->host[0] ? nd->host : "?",
             nd->endpoint);
    return buf;
}

static int find_node(const spsw_server_t *s, const uint8_t *id, size_t idlen)
{
    for (int i = 0; i < s->nreg; i++)
        if (s->nodes[i].idlen == idlen && memcmp(s->nodes[i].id, id, idlen) == 0) return i;
    return -1;
}

static void peer_label(const spsw_server_t *s, const spsw__rx_t *rx, char *buf, size_t cap)
{
    int i = find_node(s, rx->id, rx->idlen);
    if (i >= 0) {
        snprintf(buf, cap, "node %d", i);
        return;
    }
    int k = snprintf(buf, cap, "unregistered peer 0x");
    for (size_t j = 0; j < rx->idlen && j < 8 && k + 3 < (int)cap; j++)
        k += snprintf(buf + k, cap - (size_t)k, "%02x", rx->id[j]);
}

SPSW_API int spsw_server_create(spsw_server_t **out, const spsw_server_opts_t *o, char *err,
                                size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !o) return SPSW_EINVAL;
    *out = NULL;
    spsw_net_limits_t lim;
    spsw__copy_limits(&lim, &o->limits);
    if (o->nodes < 1 || o->nodes > lim.max_nodes) {
        if (err) snprintf(err, errlen, "nodes must be 1..%d", lim.max_nodes);
        return SPSW_EINVAL;
    }
    spsw_server_t *s = spsw__calloc(o->alloc, 1, sizeof *s);
    if (!s) return SPSW_ENOMEM;
    spsw__alloc_copy(&s->alloc, o->alloc);
    s->net.log = o->log;
    s->net.log_user = o->log_user;
    s->net.log_level = o->log_level;
    s->net.lim = lim;
    s->net.curve = o->curve;
    snprintf(s->net.who, sizeof s->net.who, "server");
    s->nnodes = o->nodes;
    s->volume = o->volume;
    s->startup_timeout_ms = o->startup_timeout_ms;
    s->frame_timeout_ms = o->frame_timeout_ms > 0 ? o->frame_timeout_ms : 5000;
    s->heartbeat_ms = o->heartbeat_ms;
    s->ert = 1.0f;
    spsw_shading_default(&s->shading);
    s->nodes = spsw__calloc(&s->alloc, (size_t)s->nnodes, sizeof(snode_t));
    if (!s->nodes) {
        s_free(s, s);
        return SPSW_ENOMEM;
    }
    int rc = 0;
    if (s->volume) {
        spsw_volume_desc_t d;
        rc = spsw_volume_get_desc(s->volume, &d);
        if (rc == 0) {
            for (int i = 0; i < 3; i++) {
                s->domain[i] = d.domain[i] ? d.domain[i] : d.dims[i];
                s->spacing[i] = d.spacing[i] > 0 ? d.spacing[i] : 1.0;
                if (d.offset[i] != 0 || d.dims[i] != s->domain[i]) rc = SPSW_EINVAL;
            }
        }
        if (rc) {
            if (err) snprintf(err, errlen, "the server's volume must hold the whole domain");
            spsw_server_destroy(s);
            return SPSW_EINVAL;
        }
    } else {
        s->insitu = 1; /* the nodes declare their blocks */
    }
    if (o->zmq_context) {
        s->ctx = o->zmq_context;
    } else {
        s->ctx = zmq_ctx_new();
        s->own_ctx = 1;
        if (!s->ctx) {
            spsw_server_destroy(s);
            return SPSW_ENET;
        }
    }
    rc = spsw__zap_open(&s->net, s->ctx, &s->zap);
    if (rc) {
        if (err) snprintf(err, errlen, "CURVE set-up failed (keys must be 40-character Z85): %s",
                          spsw_strerror(rc));
        spsw_server_destroy(s);
        return rc;
    }
    s->sock = zmq_socket(s->ctx, ZMQ_ROUTER);
    if (!s->sock) {
        spsw_server_destroy(s);
        return SPSW_ENET;
    }
    int one = 1;
    zmq_setsockopt(s->sock, ZMQ_ROUTER_MANDATORY, &one, sizeof one);
    rc = spsw__sock_common(&s->net, s->sock, s->heartbeat_ms, 3 * s->heartbeat_ms);
    if (rc == 0) rc = spsw__sock_curve(&s->net, s->sock, 1);
    if (rc) {
        if (err) snprintf(err, errlen, "socket options: %s", spsw_strerror(rc));
        spsw_server_destroy(s);
        return rc;
    }
    char ep[256];
    if (spsw__endpoint_norm(o->bind ? o->bind : "tcp://127.0.0.1:*", ep, sizeof ep) != 0 ||
        zmq_bind(s->sock, ep) != 0) {
        if (err) snprintf(err, errlen, "cannot bind %s: %s", o->bind ? o->bind : "(null)",
                          zmq_strerror(zmq_errno()));
        spsw_server_destroy(s);
        return SPSW_ENET;
    }
    spsw__last_endpoint(s->sock, s->endpoint, sizeof s->endpoint);
    spsw__log(&s->net, SPSW_LOG_INFO, "listening on %s for %d nodes", s->endpoint, s->nnodes);
    *out = s;
    return 0;
}

static void send_stop(spsw_server_t *s)
{
    if (!s->sock || s->stopped) return;
    uint8_t buf[SPSW__HDR_SIZE];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, buf, sizeof buf);
    spsw__enc_simple(&w, SPSW__MSG_STOP, s->frame, SPSW__SENDER_SERVER);
    for (int i = 0; i < s->nreg; i++)
        spsw__send(&s->net, s->sock, s->nodes[i].id, s->nodes[i].idlen, buf, w.len,
                   spsw__now_ms() + 100);
    s->stopped = 1;
}

SPSW_API int spsw_server_stop(spsw_server_t *s)
{
    if (!s) return SPSW_EINVAL;
    send_stop(s);
    return 0;
}

SPSW_API void spsw_server_destroy(spsw_server_t *s)
{
    if (!s) return;
    send_stop(s);
    if (s->hk.destroy) s->hk.destroy(s->hk.user);
    if (s->sock) zmq_close(s->sock);
    if (s->zap) zmq_close(s->zap);
    if (s->own_ctx && s->ctx) zmq_ctx_term(s->ctx);
    spsw_partition_destroy(s->part);
    s_free(s, s->front);
    s_free(s, s->tf_table);
    s_free(s, s->base.rgba);
    s_free(s, s->nodes);
    s_free(s, s);
}

SPSW_API const char *spsw_server_endpoint(const spsw_server_t *s) { return s ? s->endpoint : ""; }
SPSW_API const char *spsw_server_errmsg(const spsw_server_t *s) { return s ? s->errmsg : ""; }

SPSW_API int spsw_server_get_stats(const spsw_server_t *s, spsw_net_stats_t *st)
{
    if (!s || !st) return SPSW_EINVAL;
    *st = s->net.stats;
    return 0;
}

SPSW_API int spsw_server_node_info(const spsw_server_t *s, int i, spsw_server_node_info_t *out)
{
    if (!s || !out || i < 0 || i >= s->nreg) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    out->index = i;
    out->pid = s->nodes[i].pid;
    snprintf(out->host, sizeof out->host, "%s", s->nodes[i].host);
    snprintf(out->endpoint, sizeof out->endpoint, "%s", s->nodes[i].endpoint);
    out->owned = s->nodes[i].owned;
    out->ghost = s->nodes[i].ghost;
    return 0;
}

/* Poll the socket for up to ms. 1 readable, 0 not, <0 error. */
static int wait_in(spsw_server_t *s, double ms)
{
    if (ms < 0) ms = 0;
    double end = spsw__now_ms() + ms;
    for (;;) {
        zmq_pollitem_t it[2] = {{s->sock, 0, ZMQ_POLLIN, 0}, {s->zap, 0, ZMQ_POLLIN, 0}};
        double left = end - spsw__now_ms();
        if (left < 0) left = 0;
        int rc = zmq_poll(it, s->zap ? 2 : 1, (long)(left + 0.999));
        if (rc < 0) return zmq_errno() == EINTR ? 0 : SPSW_ENET;
        if (s->zap && (it[1].revents & ZMQ_POLLIN)) spsw__zap_serve(&s->net, s->zap);
        if (it[0].revents & ZMQ_POLLIN) return 1;
        if (spsw__now_ms() >= end) return 0;
    }
}

/* Handle a REGISTER during start-up. */
static void on_register(spsw_server_t *s, spsw__rx_t *rx, const char *from)
{
    spsw__msg_register_t m;
    if (find_node(s, rx->id, rx->idlen) >= 0) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "already registered");
        return;
    }
    if (s->nreg >= s->nnodes) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "all nodes already registered");
        return;
    }
    if (rx->idlen > sizeof s->nodes[0].id || spsw__dec_register(rx->payload, rx->plen, &m) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad REGISTER");
        return;
    }
    if (((m.flags & SPSW__REG_INSITU) != 0) != (s->insitu != 0)) {
        const char *why = s->insitu ? "this server is in situ: nodes must declare their block "
                                      "(spsw_node_create_insitu)"
                                    : "this server sends the volume (file mode): in-situ nodes are refused";
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, why);
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
        spsw__enc_error(&w, 0, SPSW__SENDER_SERVER, SPSW_ESTATE, why);
        if (!w.err) spsw__send(&s->net, s->sock, rx->id, rx->idlen, w.p, w.len, spsw__now_ms() + 100);
        spsw__wbuf_free(&w);
        return;
    }
    if (strncmp(m.endpoint, "tcp://", 6) != 0 && strncmp(m.endpoint, "ipc://", 6) != 0 &&
        strncmp(m.endpoint, "inproc://", 9) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "REGISTER endpoint is not tcp/ipc/inproc");
        return;
    }
    snode_t *nd = &s->nodes[s->nreg];
    memcpy(nd->id, rx->id, rx->idlen);
    nd->idlen = rx->idlen;
    nd->pid = (long)m.pid;
    snprintf(nd->host, sizeof nd->host, "%s", m.host);
    snprintf(nd->endpoint, sizeof nd->endpoint, "%s", m.endpoint);
    nd->insitu = (m.flags & SPSW__REG_INSITU) != 0;
    nd->decl = m;
    s->nreg++;
    char nm[400];
    spsw__log(&s->net, SPSW_LOG_INFO, "registered %s (%d of %d)", node_name(s, s->nreg - 1, nm, sizeof nm),
              s->nreg, s->nnodes);
}

static int build_assign(spsw_server_t *s, int i, spsw__msg_assign_t *a)
{
    memset(a, 0, sizeof *a);
    a->index = i;
    a->nnodes = s->nnodes;
    for (int d = 0; d < 3; d++) {
        a->domain[d] = s->domain[d];
        a->spacing[d] = s->spacing[d];
    }
    int rc = spsw_partition_box(s->part, i, &a->owned, &a->ghost);
    if (rc) return rc;
    if (s->insitu) {
        a->dtype = 0;
        a->block_bytes = 0;
    } else {
        spsw_volume_desc_t vd;
        spsw_volume_get_desc(s->volume, &vd);
        a->dtype = (uint8_t)vd.dtype;
        uint64_t bytes = spsw_dtype_size(vd.dtype);
        for (int d = 0; d < 3; d++) bytes *= (uint64_t)(a->ghost.hi[d] - a->ghost.lo[d]);
        a->block_bytes = bytes;
    }
    a->kdnodes = s->kdn;
    /* the core computes the schedule; ASSIGN carries it */
    spsw_schedule_t sc;
    rc = spsw_partition_schedule(s->part, i, &sc);
    if (rc) return rc;
    if (sc.nmerge > SPSW__MAX_MERGES) return SPSW_ERANGE;
    a->leaf = sc.leaf;
    a->target = sc.target;
    a->target_kdnode = sc.target_kdnode;
    a->nmerge = (uint32_t)sc.nmerge;
    for (int m = 0; m < sc.nmerge; m++) {
        a->merge[m].kdnode = sc.merge[m].kdnode;
        a->merge[m].child = sc.merge[m].child;
        a->merge[m].from = sc.merge[m].from;
    }
    if (a->target >= 0)
        snprintf(a->target_endpoint, sizeof a->target_endpoint, "%s", s->nodes[a->target].endpoint);
    s->nodes[i].owned = a->owned;
    s->nodes[i].ghost = a->ghost;
    s->nodes[i].target = a->target;
    return 0;
}

static int send_to(spsw_server_t *s, int i, const void *buf, size_t len, double deadline)
{
    int rc = spsw__send(&s->net, s->sock, s->nodes[i].id, s->nodes[i].idlen, buf, len, deadline);
    if (rc) {
        char nm[400];
        node_name(s, i, nm, sizeof nm);
        if (rc == SPSW_ENODE) return fail(s, SPSW_ENODE, "%s is not connected (gone?)", nm);
        if (rc == SPSW_ETIMEOUT) return fail(s, SPSW_ETIMEOUT, "%s does not take messages (queue full)", nm);
        return fail(s, rc, "sending to %s failed", nm);
    }
    return 0;
}

/* Handle one incoming message outside a frame (start-up): READY or drop. */
static void startup_msg(spsw_server_t *s, spsw__rx_t *rx, int *nready)
{
    char from[64];
    peer_label(s, rx, from, sizeof from);
    int i = find_node(s, rx->id, rx->idlen);
    if (rx->hdr.type == SPSW__MSG_REGISTER) {
        on_register(s, rx, from);
        return;
    }
    if (i < 0) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "not registered");
        return;
    }
    if (rx->hdr.sender != i) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "sender field does not match the connection");
        return;
    }
    if (s->hk.rx && s->hk.rx(s->hk.user, i, rx) == 1) return; /* in situ: STEP */
    if (rx->hdr.type == SPSW__MSG_READY && spsw__dec_empty(rx->payload, rx->plen) == 0 &&
        !s->nodes[i].ready) {
        s->nodes[i].ready = 1;
        (*nready)++;
        spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d ready", i);
        return;
    }
    if (rx->hdr.type == SPSW__MSG_ERROR) {
        int32_t code;
        char msg[SPSW__STR_MAX + 1];
        if (spsw__dec_error(rx->payload, rx->plen, &code, msg, sizeof msg) == 0) {
            char nm[400];
            node_name(s, i, nm, sizeof nm);
            snprintf(s->node_failed, sizeof s->node_failed, "%s failed: %s (%s)", nm, msg, spsw_errname(code));
            return;
        }
    }
    spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "during start-up");
}

static int box_cmp(const void *pa, const void *pb)
{
    const snode_t *a = pa, *b = pb;
    for (int d = 2; d >= 0; d--)
        if (a->decl.owned.lo[d] != b->decl.owned.lo[d]) return a->decl.owned.lo[d] < b->decl.owned.lo[d] ? -1 : 1;
    return 0;
}

static const char *box_str(const spsw_box_t *b, char *buf, size_t cap)
{
    snprintf(buf, cap, "[%d,%d)x[%d,%d)x[%d,%d)", b->lo[0], b->hi[0], b->lo[1], b->hi[1], b->lo[2], b->hi[2]);
    return buf;
}

/* Tell every registered node that start-up failed (they exit at once). */
static void refuse_all(spsw_server_t *s)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw__enc_error(&w, 0, SPSW__SENDER_SERVER, SPSW_EDECOMP, s->errmsg);
    for (int i = 0; i < s->nreg && !w.err; i++)
        spsw__send(&s->net, s->sock, s->nodes[i].id, s->nodes[i].idlen, w.p, w.len, spsw__now_ms() + 100);
    spsw__wbuf_free(&w);
}

/* In situ: build the tree from the declared boxes, check domain and halos. */
static int insitu_partition(spsw_server_t *s)
{
    char nm[400], nm2[400], b1[96], b2[96];
    qsort(s->nodes, (size_t)s->nnodes, sizeof(snode_t), box_cmp);
    const spsw__msg_register_t *d0 = &s->nodes[0].decl;
    for (int i = 1; i < s->nnodes; i++) {
        const spsw__msg_register_t *d = &s->nodes[i].decl;
        if (memcmp(d->domain, d0->domain, sizeof d->domain) != 0 || d->dtype != d0->dtype)
            return fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s declares a %dx%dx%d domain of dtype %d, "
                        "%s a %dx%dx%d domain of dtype %d", node_name(s, i, nm, sizeof nm), d->domain[0],
                        d->domain[1], d->domain[2], d->dtype, node_name(s, 0, nm2, sizeof nm2), d0->domain[0],
                        d0->domain[1], d0->domain[2], d0->dtype);
        for (int k = 0; k < 3; k++)
            if (d->spacing[k] != d0->spacing[k])
                return fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s and %s declare different spacings",
                            node_name(s, i, nm, sizeof nm), node_name(s, 0, nm2, sizeof nm2));
    }
    for (int k = 0; k < 3; k++) {
        s->domain[k] = d0->domain[k];
        s->spacing[k] = d0->spacing[k];
    }
    spsw_box_t *boxes = s_alloc(s, sizeof(spsw_box_t) * (size_t)s->nnodes);
    if (!boxes) return fail(s, SPSW_ENOMEM, "out of memory");
    for (int i = 0; i < s->nnodes; i++) boxes[i] = s->nodes[i].decl.owned;
    char perr[512] = "";
    int rc = spsw_partition_from_boxes(&s->part, s->domain, boxes, s->nnodes, spsw__alloc_or_null(&s->alloc),
                                       perr, sizeof perr);
    s_free(s, boxes);
    if (rc) {
        /* the core names boxes by index: give the node of each box */
        char map[600] = "";
        size_t k = 0;
        for (int i = 0; i < s->nnodes && k + 80 < sizeof map; i++) {
            int wr = snprintf(map + k, sizeof map - k, "%sbox %d = node %d (pid %ld) %s", i ? "; " : "", i, i,
                              s->nodes[i].pid, box_str(&s->nodes[i].decl.owned, b1, sizeof b1));
            if (wr > 0) k += (size_t)wr;
        }
        return fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s [%s]", perr[0] ? perr : spsw_strerror(rc),
                    map);
    }
    for (int i = 0; i < s->nnodes; i++) {
        const spsw__msg_register_t *d = &s->nodes[i].decl;
        spsw_box_t need;
        spsw_box_ghost(&d->owned, s->domain, &need);
        for (int k = 0; k < 3; k++)
            if (d->array.lo[k] > need.lo[k] || d->array.hi[k] < need.hi[k])
                return fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s: halo too thin: its array %s "
                            "lacks part of the ghost range %s (one voxel below, two above the owned box %s, "
                            "clipped to the domain)", node_name(s, i, nm, sizeof nm),
                            box_str(&d->array, b1, sizeof b1), box_str(&need, b2, sizeof b2),
                            box_str(&d->owned, nm2, sizeof nm2));
    }
    return 0;
}

SPSW_API int spsw_server_start(spsw_server_t *s)
{
    if (!s) return SPSW_EINVAL;
    if (s->started) return fail(s, SPSW_ESTATE, "server already started");
    if (s->part)
        return fail(s, SPSW_ESTATE, "an earlier start failed after the assignment; destroy the server "
                                    "and create a new one");
    double t0 = spsw__now_ms();
    double deadline = s->startup_timeout_ms < 0 ? 1e300 : t0 + s->startup_timeout_ms;
    int nready = 0;
    /* 1. registration */
    while (s->nreg < s->nnodes) {
        double left = deadline - spsw__now_ms();
        if (left <= 0)
            return fail(s, SPSW_ETIMEOUT, "only %d of %d nodes registered within %d ms", s->nreg,
                        s->nnodes, s->startup_timeout_ms);
        int rc = wait_in(s, left > 500 ? 500 : left);
        if (rc < 0) return fail(s, rc, "poll failed");
        while (rc > 0) {
            spsw__rx_t rx;
            int g = spsw__recv(&s->net, s->sock, 1, &rx, "peer");
            if (g < 0) return fail(s, g, "receive failed");
            if (g == 0) {
                rc = wait_in(s, 0);
                if (rc < 0) return fail(s, rc, "poll failed");
                continue;
            }
            startup_msg(s, &rx, &nready);
            spsw__rx_close(&rx);
            rc = wait_in(s, 0);
        }
    }
    /* 2. partition and assignment */
    int rc;
    if (s->insitu) {
        rc = insitu_partition(s);
        if (rc) {
            refuse_all(s);
            return rc;
        }
    } else {
        rc = spsw_partition_create(&s->part, s->domain, s->nnodes, spsw__alloc_or_null(&s->alloc));
        if (rc)
            return fail(s, rc, "cannot partition %dx%dx%d into %d boxes: %s", s->domain[0], s->domain[1],
                        s->domain[2], s->nnodes, spsw_strerror(rc));
    }
    s->kdn = spsw_partition_node_count(s->part);
    s->front = s_alloc(s, (size_t)s->kdn);
    if (!s->front) return fail(s, SPSW_ENOMEM, "out of memory");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        spsw__msg_assign_t a;
        rc = build_assign(s, i, &a);
        if (rc) {
            fail(s, rc, "cannot build the compositing schedule of node %d", i);
            break;
        }
        w.len = 0;
        spsw__enc_assign(&w, &a);
        if (w.err) {
            rc = fail(s, w.err, "cannot encode ASSIGN");
            break;
        }
        rc = send_to(s, i, w.p, w.len, deadline);
        spsw__log(&s->net, SPSW_LOG_DEBUG,
                  "node %d: box [%d,%d)x[%d,%d)x[%d,%d), %u merges, sends to %d", i, a.owned.lo[0],
                  a.owned.hi[0], a.owned.lo[1], a.owned.hi[1], a.owned.lo[2], a.owned.hi[2],
                  (unsigned)a.nmerge, a.target);
    }
    /* 3. blocks, chunked */
    size_t chunk = s->net.lim.chunk_bytes;
    uint8_t *blk = NULL;
    size_t blk_cap = 0;
    for (int i = 0; i < s->nnodes && rc == 0 && !s->insitu; i++) {
        const spsw_box_t *g = &s->nodes[i].ghost;
        spsw_volume_desc_t vd;
        spsw_volume_get_desc(s->volume, &vd);
        size_t bytes = spsw_dtype_size(vd.dtype);
        for (int d = 0; d < 3; d++) bytes *= (size_t)(g->hi[d] - g->lo[d]);
        if (bytes > blk_cap) {
            s_free(s, blk);
            blk = s_alloc(s, bytes);
            blk_cap = blk ? bytes : 0;
            if (!blk) {
                rc = fail(s, SPSW_ENOMEM, "out of memory for a block of %zu bytes", bytes);
                break;
            }
        }
        rc = spsw_volume_copy_region(s->volume, g->lo, g->hi, blk, bytes);
        if (rc) {
            fail(s, rc, "cannot copy the block of node %d", i);
            break;
        }
        for (size_t off = 0; off < bytes && rc == 0; off += chunk) {
            size_t n = bytes - off < chunk ? bytes - off : chunk;
            w.len = 0;
            spsw__msg_begin(&w, SPSW__MSG_BLOCK, 0, SPSW__SENDER_SERVER);
            spsw__put_u64(&w, off);
            spsw__put_u64(&w, bytes);
            spsw__put_bytes(&w, blk + off, n);
            spsw__msg_finish(&w);
            if (w.err) {
                rc = fail(s, w.err, "cannot encode BLOCK");
                break;
            }
            rc = send_to(s, i, w.p, w.len, deadline);
            /* Take READYs (and drop junk) while sending, so no queue fills up. */
            while (rc == 0 && wait_in(s, 0) > 0) {
                spsw__rx_t rx;
                int gr = spsw__recv(&s->net, s->sock, 1, &rx, "peer");
                if (gr <= 0) break;
                startup_msg(s, &rx, &nready);
                spsw__rx_close(&rx);
            }
        }
    }
    s_free(s, blk);
    spsw__wbuf_free(&w);
    if (rc) return rc;
    if (s->node_failed[0]) return fail(s, SPSW_ENODE, "start-up failed: %s", s->node_failed);
    /* 4. wait until every node is ready */
    while (nready < s->nnodes) {
        if (s->node_failed[0]) return fail(s, SPSW_ENODE, "start-up failed: %s", s->node_failed);
        double left = deadline - spsw__now_ms();
        if (left <= 0) {
            char nm[400] = "?";
            for (int i = 0; i < s->nnodes; i++)
                if (!s->nodes[i].ready) {
                    node_name(s, i, nm, sizeof nm);
                    break;
                }
            return fail(s, SPSW_ETIMEOUT, "%d of %d nodes ready within %d ms; not ready: %s", nready,
                        s->nnodes, s->startup_timeout_ms, nm);
        }
        int pr = wait_in(s, left > 500 ? 500 : left);
        if (pr < 0) return fail(s, pr, "poll failed");
        while (pr > 0) {
            spsw__rx_t rx;
            int g = spsw__recv(&s->net, s->sock, 1, &rx, "peer");
            if (g <= 0) break;
            startup_msg(s, &rx, &nready);
            spsw__rx_close(&rx);
            pr = wait_in(s, 0);
        }
    }
    s->started = 1;
    s->volume = NULL; /* no longer needed */
    spsw__log(&s->net, SPSW_LOG_INFO, "%d nodes ready in %.0f ms", s->nnodes, spsw__now_ms() - t0);
    return 0;
}

SPSW_API int spsw_server_set_tf(spsw_server_t *s, const spsw_tf_t *tf)
{
    if (!s || !tf) return SPSW_EINVAL;
    spsw_tf_info_t info;
    int rc = spsw_tf_get_info(tf, &info);
    if (rc) return rc;
    if (info.entries < 2 || info.entries > s->net.lim.max_tf_entries)
        return fail(s, SPSW_ERANGE, "transfer function of %d entries (limit %d)", info.entries,
                    s->net.lim.max_tf_entries);
    float *t = s_alloc(s, sizeof(float) * 4 * (size_t)info.entries);
    if (!t) return SPSW_ENOMEM;
    memcpy(t, info.table, sizeof(float) * 4 * (size_t)info.entries);
    s_free(s, s->tf_table);
    s->tf_table = t;
    s->tf = info;
    s->tf.table = t;
    s->tf_serial++;
    return 0;
}

SPSW_API int spsw_server_set_shading(spsw_server_t *s, const spsw_shading_t *sh)
{
    if (!s) return SPSW_EINVAL;
    if (sh) {
        if (sh->n_lights < 0 || sh->n_lights > SPSW_MAX_LIGHTS) return SPSW_EINVAL;
        s->shading = *sh;
    } else {
        spsw_shading_default(&s->shading);
    }
    return 0;
}

SPSW_API int spsw_server_set_ert(spsw_server_t *s, float threshold)
{
    if (!s || !(threshold > 0.0f && threshold <= 1.0f)) return SPSW_EINVAL;
    s->ert = threshold;
    return 0;
}

SPSW_API int spsw_server_set_warp(spsw_server_t *s, spsw_warp_fn warp, void *user)
{
    if (!s) return SPSW_EINVAL;
    s->warp = warp;
    s->warp_user = user;
    return 0;
}

SPSW_API int spsw_server_last_base(const spsw_server_t *s, const spsw_plane_t **base,
                                   const spsw_factor_t **f)
{
    if (!s) return SPSW_EINVAL;
    if (!s->have_base) return SPSW_ESTATE;
    if (base) *base = &s->base;
    if (f) *f = &s->factor;
    return 0;
}

static int cpu_warp(void *user, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                    uint8_t *rgba8, int w, int h, size_t stride)
{
    (void)user;
    return spsw_warp_cpu(f, base, bg, rgba8, w, h, stride);
}

/* Take the final IMAGE of the frame into s->base. */
static int take_image(spsw_server_t *s, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_image_t m;
    if (spsw__dec_image(rx->payload, rx->plen, &s->net.lim, &m) != 0 || m.kdnode != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad final IMAGE");
        return 0;
    }
    const spsw_rect_t *r = &m.rect;
    if (!spsw__rect_in_plane(r, s->factor.width, s->factor.height)) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "final IMAGE outside the base plane");
        return 0;
    }
    size_t nf = (size_t)r->w * (size_t)r->h * 4;
    if (nf == 0) { /* nothing visible: a 1x1 transparent plane, so every warp accepts it */
        if (s->base_cap < 4) {
            float *p = s_alloc(s, 4 * sizeof(float));
            if (!p) return SPSW_ENOMEM;
            s_free(s, s->base.rgba);
            s->base.rgba = p;
            s->base_cap = 4;
        }
        memset(s->base.rgba, 0, 4 * sizeof(float));
        s->base.x = s->base.y = 0;
        s->base.w = s->base.h = 1;
        s->base.stride = 4;
        return 1;
    }
    if (nf > s->base_cap) {
        float *p = s_alloc(s, nf * sizeof(float));
        if (!p) return SPSW_ENOMEM;
        s_free(s, s->base.rgba);
        s->base.rgba = p;
        s->base_cap = nf;
    }
    s->base.x = r->x;
    s->base.y = r->y;
    s->base.w = r->w;
    s->base.h = r->h;
    s->base.stride = (size_t)r->w * 4;
    if (nf) spsw__floats_from_le(s->base.rgba, m.pixels_le, nf);
    return 1;
}

SPSW_API int spsw_server_render_frame(spsw_server_t *s, const spsw_camera_t *cam, const float bg[4],
                                      uint8_t *rgba8, size_t stride, spsw_server_frame_stats_t *st)
{
    if (!s || !cam || !rgba8) return SPSW_EINVAL;
    if (!s->started) return fail(s, SPSW_ESTATE, "server not started");
    if (s->stopped) return fail(s, SPSW_ESTATE, "server stopped");
    if (!s->tf_table) return fail(s, SPSW_ESTATE, "no transfer function set");
    if (cam->width < 1 || cam->height < 1 || cam->width > s->net.lim.max_image_side ||
        cam->height > s->net.lim.max_image_side)
        return fail(s, SPSW_ERANGE, "image size %dx%d outside 1..%d", cam->width, cam->height,
                    s->net.lim.max_image_side);
    if (stride < (size_t)cam->width * 4) return SPSW_EINVAL;
    double t0 = spsw__now_ms();
    s->have_base = 0;
    int rc = spsw_factor_compute(&s->factor, cam, s->domain, s->spacing);
    if (rc) return fail(s, rc, "cannot factor the camera: %s", spsw_strerror(rc));
    for (int k = 0; k < s->kdn; k++) {
        spsw_kdnode_t nd;
        spsw_partition_node(s->part, k, &nd);
        s->front[k] = nd.child[0] >= 0 ? (uint8_t)spsw_partition_front_child(s->part, k, &s->factor) : 0;
    }
    uint32_t fr = ++s->frame;
    double deadline = t0 + s->frame_timeout_ms;
    if (s->hk.pre_frame) { /* in situ: AT_STEP */
        rc = s->hk.pre_frame(s->hk.user, fr);
        if (rc) return fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
    }
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    if (s->tf_sent != s->tf_serial) {
        spsw__enc_tf(&w, s->tf_serial, &s->tf);
        for (int i = 0; i < s->nnodes && !w.err; i++) {
            rc = send_to(s, i, w.p, w.len, deadline);
            if (rc) {
                spsw__wbuf_free(&w);
                return fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
            }
        }
        s->tf_sent = s->tf_serial;
        w.len = 0;
    }
    spsw__msg_frame_t fm;
    memset(&fm, 0, sizeof fm);
    fm.tf_serial = s->tf_serial;
    fm.cam = *cam;
    fm.ert = s->ert;
    fm.shading = s->shading;
    fm.kdnodes = s->kdn;
    fm.front = s->front;
    spsw__enc_frame(&w, fr, &fm);
    if (w.err) {
        spsw__wbuf_free(&w);
        return fail(s, w.err, "cannot encode FRAME");
    }
    for (int i = 0; i < s->nnodes; i++) {
        rc = send_to(s, i, w.p, w.len, deadline);
        if (rc) {
            spsw__wbuf_free(&w);
            s->tf_sent = 0; /* resend the tf next time: a node may have missed it */
            return fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
        }
    }
    spsw__wbuf_free(&w);
    int ndone = 0, have_img = 0;
    double t_img = 0;
    while (!(have_img && ndone == s->nnodes)) {
        double left = deadline - spsw__now_ms();
        if (left <= 0) break;
        int pr = wait_in(s, left);
        if (pr < 0) return fail(s, pr, "poll failed");
        while (pr > 0) {
            spsw__rx_t rx;
            int g = spsw__recv(&s->net, s->sock, 1, &rx, "peer");
            if (g < 0) return fail(s, g, "receive failed");
            if (g == 0) {
                pr = wait_in(s, 0);
                continue;
            }
            char from[64];
            peer_label(s, &rx, from, sizeof from);
            int i = find_node(s, rx.id, rx.idlen);
            const spsw__hdr_t *h = &rx.hdr;
            if (i < 0) {
                spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, h, "not a registered node");
            } else if (h->sender != i) {
                spsw__drop(&s->net, SPSW__R_FIELDS, from, h, "sender field does not match the connection");
            } else if (s->hk.rx && s->hk.rx(s->hk.user, i, &rx) == 1) {
                /* in situ: STEP, consumed */
            } else if (h->frame != fr) {
                spsw__drop(&s->net, SPSW__DROP_STALE, from, h, NULL);
            } else if (h->type == SPSW__MSG_RENDERED && spsw__dec_empty(rx.payload, rx.plen) == 0) {
                s->nodes[i].rendered_frame = fr;
            } else if (h->type == SPSW__MSG_DONE) {
                double rm, mm;
                if (spsw__dec_done(rx.payload, rx.plen, &rm, &mm) != 0) {
                    spsw__drop(&s->net, SPSW__R_FIELDS, from, h, "bad DONE");
                } else if (s->nodes[i].done_frame != fr) {
                    s->nodes[i].done_frame = fr;
                    s->nodes[i].rendered_frame = fr;
                    s->nodes[i].render_ms = rm;
                    s->nodes[i].merge_ms = mm;
                    ndone++;
                }
            } else if (h->type == SPSW__MSG_IMAGE && s->nodes[i].target == -1 && !have_img) {
                int t = take_image(s, &rx, from);
                if (t < 0) {
                    spsw__rx_close(&rx);
                    return fail(s, t, "frame %u: out of memory for the base plane", (unsigned)fr);
                }
                if (t > 0) {
                    have_img = 1;
                    t_img = spsw__now_ms();
                }
            } else if (h->type == SPSW__MSG_ERROR) {
                int32_t code;
                char msg[SPSW__STR_MAX + 1];
                if (spsw__dec_error(rx.payload, rx.plen, &code, msg, sizeof msg) == 0) {
                    char nm[400];
                    node_name(s, i, nm, sizeof nm);
                    spsw__rx_close(&rx);
                    return fail(s, SPSW_ENODE, "frame %u failed: %s: %s (%s)", (unsigned)fr, nm, msg,
                                spsw_errname(code));
                }
                spsw__drop(&s->net, SPSW__R_FIELDS, from, h, "bad ERROR");
            } else {
                spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, h, "during a frame");
            }
            spsw__rx_close(&rx);
            pr = wait_in(s, 0);
        }
    }
    if (!(have_img && ndone == s->nnodes)) {
        /* Blame: nodes that did not render; else nodes that did not finish
         * although every image they wait for has been passed on. */
        char list[900] = "";
        size_t k = 0;
        int nblame = 0;
        for (int pass = 0; pass < 2 && nblame == 0; pass++) {
            for (int i = 0; i < s->nnodes; i++) {
                snode_t *nd = &s->nodes[i];
                int bad = pass == 0 ? nd->rendered_frame != fr : nd->done_frame != fr;
                if (!bad) continue;
                char nm[400];
                node_name(s, i, nm, sizeof nm);
                int wr = snprintf(list + k, sizeof list - k, "%s%s", nblame ? ", " : "", nm);
                if (wr > 0 && (size_t)wr < sizeof list - k) k += (size_t)wr;
                nblame++;
            }
        }
        if (nblame == 0) snprintf(list, sizeof list, "the root node (final image missing)");
        return fail(s, SPSW_ETIMEOUT, "frame %u failed: no answer within %d ms from %s", (unsigned)fr,
                    s->frame_timeout_ms, list);
    }
    double t1 = spsw__now_ms();
    static const float black[4] = {0, 0, 0, 1};
    if (!bg) bg = black;
    spsw_warp_fn wf = s->warp ? s->warp : cpu_warp;
    rc = wf(s->warp ? s->warp_user : NULL, &s->factor, &s->base, bg, rgba8, cam->width, cam->height,
            stride);
    if (rc) return fail(s, rc, "frame %u: warp failed: %s", (unsigned)fr, spsw_strerror(rc));
    s->have_base = 1;
    double t2 = spsw__now_ms();
    if (st) {
        memset(st, 0, sizeof *st);
        st->frame = fr;
        st->total_ms = t2 - t0;
        st->nodes_ms = t_img - t0;
        st->warp_ms = t2 - t1;
        for (int i = 0; i < s->nnodes; i++) {
            if (s->nodes[i].render_ms > st->render_max_ms) st->render_max_ms = s->nodes[i].render_ms;
            if (s->nodes[i].merge_ms > st->merge_max_ms) st->merge_max_ms = s->nodes[i].merge_ms;
        }
        st->base_width = s->factor.width;
        st->base_height = s->factor.height;
        st->final_rect.x = s->base.x;
        st->final_rect.y = s->base.y;
        st->final_rect.w = s->base.w;
        st->final_rect.h = s->base.h;
    }
    return 0;
}

SPSW_API int spsw_server_poll(spsw_server_t *s, int timeout_ms)
{
    if (!s) return SPSW_EINVAL;
    double end = spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
    for (;;) {
        double left = end - spsw__now_ms();
        int pr = wait_in(s, left > 0 ? left : 0);
        if (pr < 0) return fail(s, pr, "poll failed");
        while (pr > 0) {
            spsw__rx_t rx;
            int g = spsw__recv(&s->net, s->sock, 1, &rx, "peer");
            if (g < 0) return fail(s, g, "receive failed");
            if (g > 0) {
                char from[64];
                peer_label(s, &rx, from, sizeof from);
                int i = find_node(s, rx.id, rx.idlen);
                if (i >= 0 && rx.hdr.sender == i && s->hk.rx && s->hk.rx(s->hk.user, i, &rx) == 1) {
                    /* in situ: STEP, consumed */
                } else if (i >= 0 && rx.hdr.sender == i && rx.hdr.frame != 0 && rx.hdr.frame <= s->frame)
                    spsw__drop(&s->net, SPSW__DROP_STALE, from, &rx.hdr, NULL);
                else
                    spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx.hdr, "between frames");
                spsw__rx_close(&rx);
            }
            pr = wait_in(s, 0);
            if (pr < 0) return fail(s, pr, "poll failed");
        }
        if (spsw__now_ms() >= end) return 0;
    }
}

/* ---------------------------------------------------------------- in-situ hooks (insitu.h) */
void spsw__server_set_hooks(spsw_server_t *s, const spsw__server_hooks_t *h)
{
    if (s->hk.destroy && (!h || h->user != s->hk.user)) s->hk.destroy(s->hk.user);
    if (h) s->hk = *h;
    else memset(&s->hk, 0, sizeof s->hk);
}
int spsw__server_send_node(spsw_server_t *s, int i, const void *buf, size_t len, double deadline_ms)
{
    if (i < 0 || i >= s->nreg) return SPSW_EINVAL;
    return send_to(s, i, buf, len, deadline_ms);
}
int spsw__server_nnodes(const spsw_server_t *s) { return s->nnodes; }
const spsw_allocator_t *spsw__server_alloc(const spsw_server_t *s) { return &s->alloc; }
void *spsw__server_hook_user(const spsw_server_t *s) { return s->hk.user; }
int spsw__server_frame_timeout(const spsw_server_t *s) { return s->frame_timeout_ms; }
int spsw__server_started(const spsw_server_t *s) { return s->started && !s->stopped; }
spsw__net_t *spsw__server_net(spsw_server_t *s) { return &s->net; }
