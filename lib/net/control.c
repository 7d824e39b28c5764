/* The control channel (spsw_control.h, docs/PROTOCOL.md "Control channel"):
 * the program's side (a ROUTER socket that answers requests only, never
 * waiting on a viewer) and the viewer's side (a DEALER socket).  The
 * codecs of messages 22..25 are in control_codec.c. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "control.h"
#include "net.h"

/* ---------------------------------------------------------------- program side */
typedef struct waiter {
    uint8_t id[SPSW__ID_MAX];
    size_t idlen;
    uint32_t req;
    uint64_t have;
    double deadline;
} waiter_t;

struct spsw_control {
    spsw__net_t net;
    void *ctx, *sock, *zap;
    char endpoint[SPSW__ENDPOINT_MAX];
    int max_side, max_tf, max_waiting;
    spsw__wbuf_t out;
    /* the newest published frame, rows packed */
    uint8_t *px;
    size_t px_cap;
    spsw_control_meta_t meta;
    uint64_t frames;
    /* the settings merged since the last poll, and the table handed out */
    spsw_control_request_t pend;
    float *tf_pend, *tf_out, *tf_scratch;
    waiter_t *wait;
    int nwait;
};

void spsw_control_opts_default(spsw_control_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->bind = "tcp://127.0.0.1:*";
    o->max_side = SPSW_CONTROL_MAX_SIDE;
    o->max_tf_entries = SPSW_CONTROL_MAX_TF_ENTRIES;
    o->max_waiting = 16;
    o->hwm = 8;
    o->log_level = SPSW_LOG_WARN;
}

/* The context and socket of either side: the server's ROUTER (unroutable
 * replies are errors, not silently dropped) or the client's DEALER (no
 * queueing before the connection is up), the common options and CURVE.
 * 0, SPSW_ENET (err may be empty: the caller names it) or CURVE's error. */
static int open_socket(spsw__net_t *net, void **ctx, void **sock, int server, char *err, size_t errlen)
{
    *ctx = zmq_ctx_new();
    if (!*ctx) return SPSW_ENET;
    *sock = zmq_socket(*ctx, server ? ZMQ_ROUTER : ZMQ_DEALER);
    if (!*sock) return SPSW_ENET;
    int one = 1;
    if (spsw__sock_common(net, *sock, 0, 0) != 0 ||
        zmq_setsockopt(*sock, server ? ZMQ_ROUTER_MANDATORY : ZMQ_IMMEDIATE, &one, sizeof one) != 0)
        return SPSW_ENET;
    int rc = spsw__sock_curve(net, *sock, server);
    if (rc) spsw__seterr(err, errlen, "control: CURVE %ssetup failed (%s)", server ? "" : "client ", spsw_strerror(rc));
    return rc;
}

static int bad_opts(char *err, size_t errlen, const char *what)
{
    spsw__seterr(err, errlen, "control: %s", what);
    return SPSW_EINVAL;
}

int spsw_control_create(spsw_control_t **out, const spsw_control_opts_t *o, char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !o) return bad_opts(err, errlen, "NULL argument");
    *out = NULL;
    if (o->max_side < 16 || o->max_side > 16384) return bad_opts(err, errlen, "max_side must be in 16..16384");
    if (o->max_tf_entries < 2 || o->max_tf_entries > 65536)
        return bad_opts(err, errlen, "max_tf_entries must be in 2..65536");
    if (o->max_waiting < 1 || o->max_waiting > 256) return bad_opts(err, errlen, "max_waiting must be in 1..256");
    if (o->hwm < 1 || o->hwm > 1000) return bad_opts(err, errlen, "hwm must be in 1..1000");
    spsw_control_t *c = calloc(1, sizeof *c);
    if (!c) return SPSW_ENOMEM;
    c->max_side = o->max_side;
    c->max_tf = o->max_tf_entries;
    c->max_waiting = o->max_waiting;
    c->net.log = o->log;
    c->net.log_user = o->log_user;
    c->net.log_level = o->log_level;
    c->net.curve = o->curve;
    snprintf(c->net.who, sizeof c->net.who, "control");
    spsw_net_limits_default(&c->net.lim);
    c->net.lim.hwm = o->hwm;
    /* the transport's bound (ZMQ_MAXMSGSIZE: libzmq closes the connection
     * of a peer that sends more) sits above the largest valid SET, so that
     * a table or camera out of bounds gets an answer naming the field */
    c->net.lim.max_msg_bytes = spsw__ctl_set_max_bytes(c->max_tf) * 2;
    if (c->net.lim.max_msg_bytes < ((size_t)1 << 20)) c->net.lim.max_msg_bytes = (size_t)1 << 20;
    spsw__wbuf_init(&c->out, NULL);
    c->tf_pend = malloc((size_t)c->max_tf * 4 * sizeof(float));
    c->tf_out = malloc((size_t)c->max_tf * 4 * sizeof(float));
    c->tf_scratch = malloc((size_t)c->max_tf * 4 * sizeof(float));
    c->wait = calloc((size_t)c->max_waiting, sizeof *c->wait);
    int rc = SPSW_ENOMEM;
    if (!c->tf_pend || !c->tf_out || !c->tf_scratch || !c->wait) goto fail;
    rc = SPSW_ENET;
    char ep[SPSW__ENDPOINT_MAX];
    if (spsw__endpoint_norm(o->bind ? o->bind : "tcp://127.0.0.1:*", ep, sizeof ep) != 0) {
        rc = bad_opts(err, errlen, "bad endpoint");
        goto fail;
    }
    rc = open_socket(&c->net, &c->ctx, &c->sock, 1, err, errlen);
    if (rc) goto fail;
    rc = spsw__zap_open(&c->net, c->ctx, &c->zap);
    if (rc) goto fail;
    if (zmq_bind(c->sock, ep) != 0) {
        spsw__seterr(err, errlen, "control: cannot bind %s: %s", ep, zmq_strerror(zmq_errno()));
        rc = SPSW_ENET;
        goto fail;
    }
    if (spsw__last_endpoint(c->sock, c->endpoint, sizeof c->endpoint) != 0) goto fail;
    *out = c;
    return 0;
fail:
    if (err && errlen && !err[0]) spsw__seterr(err, errlen, "control: %s", spsw_strerror(rc));
    spsw_control_destroy(c);
    return rc;
}

void spsw_control_destroy(spsw_control_t *c)
{
    if (!c) return;
    if (c->zap) zmq_close(c->zap);
    if (c->sock) zmq_close(c->sock);
    if (c->ctx) zmq_ctx_term(c->ctx);
    spsw__wbuf_free(&c->out);
    free(c->px);
    free(c->tf_pend);
    free(c->tf_out);
    free(c->tf_scratch);
    free(c->wait);
    free(c);
}

const char *spsw_control_endpoint(const spsw_control_t *c)
{
    return c ? c->endpoint : "";
}

int spsw_control_get_stats(const spsw_control_t *c, spsw_net_stats_t *st)
{
    if (!c || !st) return SPSW_EINVAL;
    *st = c->net.stats;
    return 0;
}

/* Send what c->out holds to a viewer, never waiting: a full queue or a gone
 * peer loses it (counted). */
static void reply_out(spsw_control_t *c, const uint8_t *id, size_t idlen)
{
    if (c->out.err) {
        spsw__log(&c->net, SPSW_LOG_ERROR, "control: cannot encode an answer (%s)", spsw_strerror(c->out.err));
        c->out.err = 0;
        return;
    }
    if (zmq_send(c->sock, id, idlen, ZMQ_SNDMORE | ZMQ_DONTWAIT) < 0 ||
        zmq_send(c->sock, c->out.p, c->out.len, ZMQ_DONTWAIT) < 0) {
        c->net.stats.dropped++;
        c->net.stats.dropped_unexpected++;
        spsw__log(&c->net, SPSW_LOG_INFO, "control: an answer to a viewer was lost (%s)", zmq_strerror(zmq_errno()));
        return;
    }
    c->net.stats.msgs_out++;
    c->net.stats.bytes_out += c->out.len;
}

static void send_reply(spsw_control_t *c, const uint8_t *id, size_t idlen, uint32_t req, int code, uint32_t serial,
                       const char *msg)
{
    c->out.len = 0;
    spsw__ctl_enc_reply(&c->out, req, code, serial, msg);
    reply_out(c, id, idlen);
}

static void send_frame(spsw_control_t *c, const uint8_t *id, size_t idlen, uint32_t req, int with_px)
{
    c->out.len = 0;
    spsw__ctl_enc_frame(&c->out, req, &c->meta, with_px && c->frames ? c->px : NULL);
    reply_out(c, id, idlen);
}

static void merge_set(spsw_control_t *c, const spsw_control_request_t *r)
{
    spsw_control_request_t *p = &c->pend;
    p->serial = r->serial;
    p->flags |= r->flags & (SPSW_CONTROL_CAMERA | SPSW_CONTROL_MODE | SPSW_CONTROL_TF | SPSW_CONTROL_STOP);
    if (r->flags & SPSW_CONTROL_CAMERA) p->camera = r->camera;
    if (r->flags & SPSW_CONTROL_MODE) p->mode = r->mode;
    if (r->flags & SPSW_CONTROL_TF) {
        p->flags = (p->flags & ~(uint32_t)SPSW_CONTROL_TF_PROGRAM_RANGE) | (r->flags & SPSW_CONTROL_TF_PROGRAM_RANGE);
        p->tf_entries = r->tf_entries;
        p->tf_vmin = r->tf_vmin;
        p->tf_vmax = r->tf_vmax;
        memcpy(c->tf_pend, r->tf_table, (size_t)r->tf_entries * 4 * sizeof(float));
    }
}

/* One received message: 1 handled, 0 nothing there, < 0 socket error. */
static int take_one(spsw_control_t *c)
{
    zmq_msg_t idm, body;
    zmq_msg_init(&idm);
    if (zmq_msg_recv(&idm, c->sock, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&idm);
        return zmq_errno() == EAGAIN || zmq_errno() == EINTR ? 0 : SPSW_ENET;
    }
    uint8_t id[SPSW__ID_MAX];
    size_t idlen = zmq_msg_size(&idm) < sizeof id ? zmq_msg_size(&idm) : sizeof id;
    memcpy(id, zmq_msg_data(&idm), idlen);
    int more = zmq_msg_more(&idm);
    zmq_msg_close(&idm);
    if (!more) { /* a routing id without a body: cannot happen on a ROUTER */
        spsw__drop(&c->net, SPSW__DROP_PARTS, "viewer", NULL, NULL);
        return 1;
    }
    zmq_msg_init(&body);
    if (zmq_msg_recv(&body, c->sock, ZMQ_DONTWAIT) < 0) {
        zmq_msg_close(&body);
        return 1;
    }
    int extra = zmq_msg_more(&body);
    while (zmq_msg_more(&body)) { /* drain extra parts */
        zmq_msg_close(&body);
        zmq_msg_init(&body);
        if (zmq_msg_recv(&body, c->sock, ZMQ_DONTWAIT) < 0) break;
    }
    if (extra) {
        zmq_msg_close(&body);
        spsw__drop(&c->net, SPSW__DROP_PARTS, "viewer", NULL, NULL);
        send_reply(c, id, idlen, 0, SPSW_EPROTO, 0, "a control message is one part");
        return 1;
    }
    const uint8_t *data = zmq_msg_data(&body);
    size_t len = zmq_msg_size(&body);
    c->net.stats.msgs_in++;
    c->net.stats.bytes_in += len;
    spsw__hdr_t h;
    int r = spsw__ctl_hdr_parse(data, len, c->net.lim.max_msg_bytes, &h);
    if (r == SPSW__OK && h.type != SPSW__MSG_CTL_SET && h.type != SPSW__MSG_CTL_GET) r = SPSW__DROP_UNEXPECTED;
    if (r != SPSW__OK) {
        char d[96];
        snprintf(d, sizeof d, "%zu bytes on the control channel", len);
        spsw__drop(&c->net, r, "viewer", &h, d);
        /* answer a viewer that speaks the protocol, so that it sees why */
        if (r != SPSW__R_SHORT && r != SPSW__R_MAGIC) {
            char why[128];
            snprintf(why, sizeof why, "refused: %s (type %u)",
                     r == SPSW__DROP_UNEXPECTED ? "not a request" : spsw__reject_name(r), (unsigned)h.type);
            send_reply(c, id, idlen, h.frame, SPSW_EPROTO, 0, why);
        }
        zmq_msg_close(&body);
        return 1;
    }
    const uint8_t *pl = data + SPSW__HDR_SIZE;
    size_t plen = len - SPSW__HDR_SIZE;
    if (h.type == SPSW__MSG_CTL_SET) {
        spsw_control_request_t req;
        char why[200];
        if (spsw__ctl_dec_set(pl, plen, c->max_side, c->max_tf, &req, c->tf_scratch, why, sizeof why) != SPSW__OK) {
            spsw__drop(&c->net, SPSW__R_FIELDS, "viewer", &h, why);
            send_reply(c, id, idlen, h.frame, SPSW_EINVAL, req.serial, why);
        } else {
            merge_set(c, &req);
            send_reply(c, id, idlen, h.frame, 0, req.serial, "accepted: for the next frame");
        }
    } else {
        uint64_t have;
        uint32_t wait_ms;
        if (spsw__ctl_dec_get(pl, plen, &have, &wait_ms) != SPSW__OK) {
            spsw__drop(&c->net, SPSW__R_FIELDS, "viewer", &h, "GET: u64 have, u32 wait_ms <= 60000");
            send_reply(c, id, idlen, h.frame, SPSW_EINVAL, 0, "GET refused: u64 have, u32 wait_ms <= 60000");
        } else if (c->frames > have) {
            send_frame(c, id, idlen, h.frame, 1);
        } else if (wait_ms == 0) {
            send_frame(c, id, idlen, h.frame, 0);
        } else {
            /* park it; the same viewer replaces its older wait, a full table answers its oldest */
            int slot = -1;
            for (int i = 0; i < c->nwait; i++)
                if (c->wait[i].idlen == idlen && memcmp(c->wait[i].id, id, idlen) == 0) slot = i;
            if (slot < 0 && c->nwait == c->max_waiting) {
                send_frame(c, c->wait[0].id, c->wait[0].idlen, c->wait[0].req, 0);
                memmove(c->wait, c->wait + 1, (size_t)(c->nwait - 1) * sizeof *c->wait);
                c->nwait--;
            }
            if (slot < 0) slot = c->nwait++;
            waiter_t *w = &c->wait[slot];
            memcpy(w->id, id, idlen);
            w->idlen = idlen;
            w->req = h.frame;
            w->have = have;
            w->deadline = spsw__now_ms() + wait_ms;
        }
    }
    zmq_msg_close(&body);
    return 1;
}

static void expire_waits(spsw_control_t *c)
{
    double now = spsw__now_ms();
    int k = 0;
    for (int i = 0; i < c->nwait; i++) {
        if (c->wait[i].deadline <= now) send_frame(c, c->wait[i].id, c->wait[i].idlen, c->wait[i].req, 0);
        else c->wait[k++] = c->wait[i];
    }
    c->nwait = k;
}

int spsw_control_poll(spsw_control_t *c, int timeout_ms, spsw_control_request_t *req)
{
    if (!c || !req) return SPSW_EINVAL;
    memset(req, 0, sizeof *req);
    double end = spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
    int got = 0;
    for (;;) {
        /* at most 256 messages a call: a flood cannot keep the program here */
        for (int i = 0; i < 256; i++) {
            spsw__zap_serve(&c->net, c->zap);
            int r = take_one(c);
            if (r < 0) return r;
            if (r == 0) break;
            got = 1;
        }
        expire_waits(c);
        double left = end - spsw__now_ms();
        if (got || c->pend.flags || left <= 0) break;
        zmq_pollitem_t it[2] = {{c->sock, 0, ZMQ_POLLIN, 0}, {c->zap, 0, ZMQ_POLLIN, 0}};
        double next = left;
        for (int i = 0; i < c->nwait; i++)
            if (c->wait[i].deadline - spsw__now_ms() < next) next = c->wait[i].deadline - spsw__now_ms();
        long ms = next < 1 ? 1 : (long)next;
        if (zmq_poll(it, c->zap ? 2 : 1, ms) < 0 && zmq_errno() != EINTR) return SPSW_ENET;
    }
    if (!c->pend.flags) return 0;
    *req = c->pend;
    if (req->flags & SPSW_CONTROL_TF) {
        memcpy(c->tf_out, c->tf_pend, (size_t)req->tf_entries * 4 * sizeof(float));
        req->tf_table = c->tf_out;
    }
    memset(&c->pend, 0, sizeof c->pend);
    return 1;
}

int spsw_control_publish(spsw_control_t *c, const uint8_t *rgba8, int width, int height, size_t stride,
                         spsw_control_meta_t *meta)
{
    if (!c || !rgba8 || !meta || width < 1 || height < 1 || width > c->max_side || height > c->max_side ||
        stride < (size_t)width * 4)
        return SPSW_EINVAL;
    size_t row = (size_t)width * 4, need = row * (size_t)height;
    if (need > c->px_cap) {
        uint8_t *p = realloc(c->px, need);
        if (!p) return SPSW_ENOMEM;
        c->px = p;
        c->px_cap = need;
    }
    for (int y = 0; y < height; y++) memcpy(c->px + row * (size_t)y, rgba8 + stride * (size_t)y, row);
    meta->frame = ++c->frames;
    meta->width = width;
    meta->height = height;
    c->meta = *meta;
    /* the parked fetches get this frame: one encoding, sent to each */
    if (c->nwait) {
        c->out.len = 0;
        spsw__ctl_enc_frame(&c->out, 0, &c->meta, c->px);
        if (c->out.err) { /* out of memory: the waiters stay parked (their waits expire) */
            c->out.err = 0;
            return SPSW_ENOMEM;
        }
        for (int i = 0; i < c->nwait; i++) {
            /* the request id of each waiter goes into the header's frame field */
            c->out.p[8] = (uint8_t)c->wait[i].req;
            c->out.p[9] = (uint8_t)(c->wait[i].req >> 8);
            c->out.p[10] = (uint8_t)(c->wait[i].req >> 16);
            c->out.p[11] = (uint8_t)(c->wait[i].req >> 24);
            reply_out(c, c->wait[i].id, c->wait[i].idlen);
        }
        c->nwait = 0;
    }
    return 0;
}

/* ---------------------------------------------------------------- viewer side */
struct spsw_control_client {
    spsw__net_t net;
    void *ctx, *sock;
    uint32_t next_id;
    spsw__wbuf_t out;
    zmq_msg_t last; /* the last FRAME received (pixels point into it) */
    int has_last;
    const uint8_t *px;
    char err[256];
};

int spsw_control_client_create(spsw_control_client_t **out, const char *endpoint, const spsw_net_curve_t *curve,
                               char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (!out || !endpoint) return bad_opts(err, errlen, "NULL argument");
    *out = NULL;
    if (strlen(endpoint) >= SPSW__ENDPOINT_MAX) return bad_opts(err, errlen, "endpoint too long");
    spsw_control_client_t *c = calloc(1, sizeof *c);
    if (!c) return SPSW_ENOMEM;
    if (curve && curve->server_public) c->net.curve = *curve;
    snprintf(c->net.who, sizeof c->net.who, "control client");
    c->net.log_level = SPSW_LOG_ERROR;
    spsw_net_limits_default(&c->net.lim);
    c->net.lim.max_msg_bytes = SPSW__HDR_SIZE + SPSW__CTL_FRAME_FIXED + (size_t)16384 * 16384 * 4;
    c->net.lim.hwm = 8;
    spsw__wbuf_init(&c->out, NULL);
    c->next_id = 1;
    int rc = open_socket(&c->net, &c->ctx, &c->sock, 0, err, errlen);
    if (rc) goto fail;
    rc = SPSW_ENET;
    if (zmq_connect(c->sock, endpoint) != 0) {
        spsw__seterr(err, errlen, "control: cannot connect to %s: %s", endpoint, zmq_strerror(zmq_errno()));
        goto fail;
    }
    *out = c;
    return 0;
fail:
    if (err && errlen && !err[0]) spsw__seterr(err, errlen, "control: %s", spsw_strerror(rc));
    spsw_control_client_destroy(c);
    return rc;
}

void spsw_control_client_destroy(spsw_control_client_t *c)
{
    if (!c) return;
    if (c->has_last) zmq_msg_close(&c->last);
    if (c->sock) zmq_close(c->sock);
    if (c->ctx) zmq_ctx_term(c->ctx);
    spsw__wbuf_free(&c->out);
    free(c);
}

const char *spsw_control_client_errmsg(const spsw_control_client_t *c)
{
    return c ? c->err : "";
}

const uint8_t *spsw_control_client_image(const spsw_control_client_t *c)
{
    return c ? c->px : NULL;
}

/* Send c->out (one part) by the deadline: a DEALER with IMMEDIATE queues
 * nothing until connected, so this waits for the connection. */
static int client_send(spsw_control_client_t *c, double deadline)
{
    if (c->out.err) return c->out.err;
    for (;;) {
        if (zmq_send(c->sock, c->out.p, c->out.len, ZMQ_DONTWAIT) >= 0) return 0;
        if (zmq_errno() != EAGAIN && zmq_errno() != EINTR) {
            snprintf(c->err, sizeof c->err, "send: %s", zmq_strerror(zmq_errno()));
            return SPSW_ENET;
        }
        double left = deadline - spsw__now_ms();
        if (left <= 0) {
            snprintf(c->err, sizeof c->err, "control: not connected (the program is not there, or refused the keys)");
            return SPSW_ETIMEOUT;
        }
        zmq_pollitem_t it = {c->sock, 0, ZMQ_POLLOUT, 0};
        zmq_poll(&it, 1, left < 20 ? (long)left + 1 : 20);
    }
}

/* Wait for the answer with request id `id` into msg (opened here on 1).
 * 1 got it, SPSW_ETIMEOUT, SPSW_ENET; answers to older requests are skipped. */
static int client_wait(spsw_control_client_t *c, uint32_t id, int any, double deadline, zmq_msg_t *msg, spsw__hdr_t *h)
{
    for (;;) {
        double left = deadline - spsw__now_ms();
        if (left <= 0) {
            snprintf(c->err, sizeof c->err, "control: no answer in time");
            return SPSW_ETIMEOUT;
        }
        zmq_pollitem_t it = {c->sock, 0, ZMQ_POLLIN, 0};
        int n = zmq_poll(&it, 1, (long)left + 1);
        if (n < 0 && zmq_errno() != EINTR) return SPSW_ENET;
        if (n <= 0) continue;
        zmq_msg_init(msg);
        if (zmq_msg_recv(msg, c->sock, ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(msg);
            continue;
        }
        c->net.stats.msgs_in++;
        c->net.stats.bytes_in += zmq_msg_size(msg);
        int r = spsw__ctl_hdr_parse(zmq_msg_data(msg), zmq_msg_size(msg), c->net.lim.max_msg_bytes, h);
        if (r == SPSW__OK && (h->type == SPSW__MSG_CTL_FRAME || h->type == SPSW__MSG_CTL_REPLY) &&
            (any || h->frame == id))
            return 1;
        if (r != SPSW__OK) spsw__drop(&c->net, r, "control program", h, NULL);
        zmq_msg_close(msg); /* an answer to a request given up on, or junk */
    }
}

int spsw_control_client_set(spsw_control_client_t *c, const spsw_control_request_t *req, int timeout_ms)
{
    if (!c || !req || (req->flags & ~(uint32_t)SPSW_CONTROL_ALL) ||
        ((req->flags & SPSW_CONTROL_TF) && (!req->tf_table || req->tf_entries < 2 || req->tf_entries > 65536)))
        return SPSW_EINVAL;
    c->err[0] = '\0';
    double deadline = spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
    uint32_t id = c->next_id++;
    c->out.len = 0;
    spsw__ctl_enc_set(&c->out, id, req);
    int rc = client_send(c, deadline);
    if (rc) return rc;
    zmq_msg_t m;
    spsw__hdr_t h;
    rc = client_wait(c, id, 0, deadline, &m, &h);
    if (rc < 0) return rc;
    int32_t code;
    uint32_t serial;
    const uint8_t *d = zmq_msg_data(&m);
    if (h.type != SPSW__MSG_CTL_REPLY ||
        spsw__ctl_dec_reply(d + SPSW__HDR_SIZE, zmq_msg_size(&m) - SPSW__HDR_SIZE, &code, &serial, c->err,
                            sizeof c->err) != SPSW__OK) {
        snprintf(c->err, sizeof c->err, "control: malformed answer to SET");
        zmq_msg_close(&m);
        return SPSW_EPROTO;
    }
    zmq_msg_close(&m);
    return code;
}

int spsw_control_client_fetch(spsw_control_client_t *c, uint64_t have, int wait_ms, int timeout_ms,
                              spsw_control_meta_t *meta)
{
    if (!c || !meta || wait_ms < 0 || wait_ms > SPSW__CTL_MAX_WAIT_MS) return SPSW_EINVAL;
    c->err[0] = '\0';
    double deadline = spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
    uint32_t id = c->next_id++;
    c->out.len = 0;
    spsw__ctl_enc_get(&c->out, id, have, (uint32_t)wait_ms);
    int rc = client_send(c, deadline);
    if (rc) return rc;
    zmq_msg_t m;
    spsw__hdr_t h;
    rc = client_wait(c, id, 0, deadline, &m, &h);
    if (rc < 0) return rc;
    const uint8_t *d = zmq_msg_data(&m);
    size_t n = zmq_msg_size(&m) - SPSW__HDR_SIZE;
    if (h.type == SPSW__MSG_CTL_REPLY) {
        int32_t code;
        uint32_t serial;
        if (spsw__ctl_dec_reply(d + SPSW__HDR_SIZE, n, &code, &serial, c->err, sizeof c->err) != SPSW__OK ||
            code == 0)
            code = SPSW_EPROTO;
        zmq_msg_close(&m);
        return code;
    }
    const uint8_t *px;
    if (spsw__ctl_dec_frame(d + SPSW__HDR_SIZE, n, 16384, meta, &px) != SPSW__OK) {
        snprintf(c->err, sizeof c->err, "control: malformed FRAME");
        zmq_msg_close(&m);
        return SPSW_EPROTO;
    }
    if (!px) {
        zmq_msg_close(&m);
        return 0;
    }
    if (c->has_last) zmq_msg_close(&c->last);
    zmq_msg_init(&c->last);
    zmq_msg_move(&c->last, &m);
    zmq_msg_close(&m);
    c->has_last = 1;
    c->px = (const uint8_t *)zmq_msg_data(&c->last) + (px - d);
    return 1;
}

int spsw_control_client_raw(spsw_control_client_t *c, const void *msg, size_t n, int timeout_ms, void *reply,
                            size_t cap, size_t *len)
{
    if (!c || (!msg && n) || (!reply && cap)) return SPSW_EINVAL;
    double deadline = spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0);
    c->out.len = 0;
    spsw__put_bytes(&c->out, msg, n);
    int rc = client_send(c, deadline);
    if (rc) return rc;
    zmq_msg_t m;
    spsw__hdr_t h;
    rc = client_wait(c, 0, 1, deadline, &m, &h);
    if (rc == SPSW_ETIMEOUT) return 0;
    if (rc < 0) return rc;
    size_t got = zmq_msg_size(&m);
    if (len) *len = got;
    if (cap) memcpy(reply, zmq_msg_data(&m), got < cap ? got : cap);
    zmq_msg_close(&m);
    return 1;
}
