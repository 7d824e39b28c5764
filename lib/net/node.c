/* The spsw render node: the object, its poll loop, and the dispatch of the
 * server's messages (see node_internal.h for the other files). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "node_internal.h"

int spsw__nd_fail(spsw_node_t *n, int code, const char *fmt, ...)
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
    o->user_rank = -1;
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
    for (int i = 0; i <= SPSW__SWAP_MAX_ROUNDS; i++)
        if (n->swap_out[i]) zmq_close(n->swap_out[i]);
    if (n->zap) zmq_close(n->zap);
    if (n->own_ctx && n->ctx) zmq_ctx_term(n->ctx);
    for (int i = 0; i < SPSW__MAX_MERGES; i++) n_free(n, n->pend[i].enc);
    for (int i = 0; i <= SPSW__SWAP_MAX_ROUNDS; i++) n_free(n, n->spend[i].enc);
    spsw__nd_plane_release(n, &n->acc);
    spsw_renderer_destroy(n->r);
    spsw_tf_destroy(n->tf);
    spsw_volume_destroy(n->vol);
    n_free(n, n->block);
    n_free(n, n->front);
    spsw__wbuf_free(&n->w);
    /* (with its own context, terminated above, libzmq holds no message;
     * in a caller's context one may still be queued for a while) */
    for (int i = 0; i < 2; i++)
        if (spsw__zbuf_free(n->zb[i], n->own_ctx ? 0 : 2000) != 0)
            spsw__log(&n->net, SPSW_LOG_WARN, "an image message is still queued in the caller's ZeroMQ context: "
                      "its buffer is left to it");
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

double spsw__nd_send_deadline(const spsw_node_t *n)
{
    double d = spsw__now_ms() + n->send_ms;
    return n->send_until > 0 && n->send_until < d ? n->send_until : d;
}

/* ---------------------------------------------------------------- the transport seam */

int spsw__nd_send_srv(spsw_node_t *n, const void *buf, size_t len)
{
    if (n->mem) return spsw__ntp_mem_send(n->mem, &n->net, SPSW__NT_SERVER, buf, len);
    return spsw__send(&n->net, n->srv, NULL, 0, buf, len, spsw__nd_send_deadline(n));
}

spsw__wbuf_t *spsw__nd_image_buf(spsw_node_t *n, spsw__zbuf_t **z)
{
    *z = NULL;
    for (int i = 0; i < 2 && !n->mem; i++)
        if (n->zb[i] && spsw__zbuf_idle(n->zb[i])) {
            *z = n->zb[i];
            (*z)->w.len = 0;
            (*z)->w.err = 0;
            return &(*z)->w;
        }
    n->w.len = 0;
    return &n->w;
}

int spsw__nd_send_image(spsw_node_t *n, int link, spsw__zbuf_t *z, const spsw__wbuf_t *w)
{
    void *sock = NULL;
    if (z && !n->mem) {
        if (link == SPSW__ND_SERVER) sock = n->srv;
        else if (link == SPSW__ND_TARGET) sock = n->out;
        else if (link >= 0 && link <= SPSW__SWAP_MAX_ROUNDS) sock = n->swap_out[link];
    }
    if (sock && &z->w == w) return spsw__send_zc(&n->net, sock, z, spsw__nd_send_deadline(n));
    if (link == SPSW__ND_SERVER) return spsw__nd_send_srv(n, w->p, w->len);
    if (link == SPSW__ND_TARGET) return spsw__nd_send_target(n, w->p, w->len);
    return spsw__nd_send_swap(n, link, w->p, w->len);
}

int spsw__nd_send_target(spsw_node_t *n, const void *buf, size_t len)
{
    if (n->mem) return spsw__ntp_mem_send(n->mem, &n->net, SPSW__NT_TARGET, buf, len);
    return spsw__send(&n->net, n->out, NULL, 0, buf, len, spsw__nd_send_deadline(n));
}

int spsw__nd_connect_target(spsw_node_t *n, const char *endpoint)
{
    if (n->mem) {
        snprintf(n->mem->target, sizeof n->mem->target, "%s", endpoint);
        return 0;
    }
    if (n->out) { /* a new address for the target (RETARGET): what is queued for the old one goes */
        int zero = 0;
        zmq_setsockopt(n->out, ZMQ_LINGER, &zero, sizeof zero);
        zmq_close(n->out);
        n->out = NULL;
    }
    n->out = zmq_socket(n->ctx, ZMQ_DEALER);
    if (!n->out || spsw__sock_common(&n->net, n->out, 0, 0) != 0 || spsw__sock_curve(&n->net, n->out, 0) != 0 ||
        zmq_connect(n->out, endpoint) != 0)
        return SPSW_ENET;
    return 0;
}

int spsw__nd_send_swap(spsw_node_t *n, int k, const void *buf, size_t len)
{
    if (n->mem) return spsw__ntp_mem_send(n->mem, &n->net, SPSW__NT_SWAP, buf, len);
    if (k < 0 || k > SPSW__SWAP_MAX_ROUNDS || !n->swap_out[k]) return SPSW_ESTATE;
    return spsw__send(&n->net, n->swap_out[k], NULL, 0, buf, len, spsw__nd_send_deadline(n));
}

/* The next usable message from the server or the peers: 1; 0 when none is
 * left (dropped ones are skipped); < 0 on a socket error. */
static int nt_recv(spsw_node_t *n, int from, spsw__rx_t *rx)
{
    const char *label = from == SPSW__NT_SERVER ? "server" : "a peer";
    if (n->mem) {
        spsw__tp_mem_t *q = from == SPSW__NT_SERVER ? &n->mem->srv : &n->mem->peers;
        while (q->count > 0)
            if (spsw__tp_mem_pop(q, &n->net, rx, label) == 1) return 1;
        return 0;
    }
    void *sock = from == SPSW__NT_SERVER ? n->srv : n->peer;
    for (;;) {
        int g = spsw__recv(&n->net, sock, from == SPSW__NT_PEERS, rx, label);
        if (g != 0) return g;
        int ev = 0;
        size_t sz = sizeof ev;
        if (zmq_getsockopt(sock, ZMQ_EVENTS, &ev, &sz) != 0 || !(ev & ZMQ_POLLIN)) return 0;
    }
}

/* The next monitor event (SPSW__NT_EV_*), SPSW__NT_EV_NONE when none. */
static int nt_event(spsw_node_t *n)
{
    if (n->mem) {
        if (n->mem->nev == 0) return SPSW__NT_EV_NONE;
        const int e = n->mem->events[0];
        memmove(n->mem->events, n->mem->events + 1, sizeof(int) * (size_t)(--n->mem->nev));
        return e;
    }
    for (;;) {
        zmq_msg_t a, b;
        zmq_msg_init(&a);
        if (zmq_msg_recv(&a, n->mon, ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(&a);
            return SPSW__NT_EV_NONE;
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
        if (ev == ZMQ_EVENT_CONNECTED) return SPSW__NT_EV_CONNECTED;
        if (MON_AUTH_EVENTS && (ev & MON_AUTH_EVENTS)) return SPSW__NT_EV_AUTH;
        if (ev == ZMQ_EVENT_DISCONNECTED) return SPSW__NT_EV_GONE;
    }
}

/* Which of server, peers and events have something within ms (SPSW__NT_*
 * bits); 0 for none, < 0 on error.  Serves CURVE's ZAP requests. */
static int nt_poll(spsw_node_t *n, long ms)
{
    if (n->mem) {
        int r = (n->mem->srv.count ? SPSW__NT_SERVER : 0) | (n->mem->peers.count ? SPSW__NT_PEERS : 0) |
                (n->mem->nev ? SPSW__NT_EVENTS : 0);
        if (!r) spsw__sleep_ms((double)ms);
        return r;
    }
    zmq_pollitem_t it[4] = {{n->srv, 0, ZMQ_POLLIN, 0}, {n->peer, 0, ZMQ_POLLIN, 0},
                            {n->mon, 0, ZMQ_POLLIN, 0}, {n->zap, 0, ZMQ_POLLIN, 0}};
    int nit = n->mon ? 3 : 2;
    if (n->zap) {
        if (nit == 2) it[2] = it[3];
        nit++;
    }
    int pr = zmq_poll(it, nit, ms);
    if (pr < 0) return zmq_errno() == EINTR ? 0 : SPSW_ENET;
    if (n->zap) spsw__zap_serve(&n->net, n->zap);
    return ((it[0].revents & ZMQ_POLLIN) ? SPSW__NT_SERVER : 0) | ((it[1].revents & ZMQ_POLLIN) ? SPSW__NT_PEERS : 0) |
           ((n->mon && (it[2].revents & ZMQ_POLLIN)) ? SPSW__NT_EVENTS : 0);
}

void spsw__nd_send_error(spsw_node_t *n, uint32_t frame, int code, const char *msg)
{
    n->w.len = 0;
    spsw__enc_error(&n->w, frame, n->as.index, code, msg);
    if (!n->w.err) spsw__nd_send_srv(n, n->w.p, n->w.len);
}

/* The node's sockets: the peer inbox (ROUTER, bound: where children send
 * their images), the server connection (DEALER) with a monitor that tells
 * when the server is gone or refused the CURVE handshake, ZAP for CURVE. */
static int node_sockets(spsw_node_t *n, const spsw_node_opts_t *o, char *err, size_t errlen)
{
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
    char ep[SPSW__ENDPOINT_MAX];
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
    return rc;
}

/* REGISTER: who this node is, where its inbox is, and (in situ) the box it
 * owns and the array it holds. */
static int node_register(spsw_node_t *n, const spsw_volume_desc_t *bd, const spsw_box_t *owned, int user_rank)
{
    spsw__msg_register_t m;
    memset(&m, 0, sizeof m);
    m.flags = user_rank >= 0 ? SPSW__REG_RANK : 0; /* in situ: the rank's own number */
    m.user_rank = user_rank;
    m.pid = (uint32_t)getpid();
    if (gethostname(m.host, sizeof m.host - 1) != 0) snprintf(m.host, sizeof m.host, "?");
    m.host[sizeof m.host - 1] = '\0';
    for (char *c = m.host; *c; c++)
        if (*c < 0x20 || *c > 0x7e) *c = '?';
    snprintf(m.endpoint, sizeof m.endpoint, "%s", n->endpoint);
    if (owned) {
        m.flags |= SPSW__REG_INSITU;
        m.owned = *owned;
        for (int i = 0; i < 3; i++) {
            m.array.lo[i] = bd->offset[i];
            m.array.hi[i] = bd->offset[i] + bd->dims[i];
            m.domain[i] = bd->domain[i];
            m.spacing[i] = bd->spacing[i] > 0 ? bd->spacing[i] : 1.0;
        }
        m.dtype = (uint8_t)bd->dtype;
    }
    n->w.len = 0;
    spsw__enc_register(&n->w, &m);
    return n->w.err ? n->w.err : spsw__nd_send_srv(n, n->w.p, n->w.len);
}

static int node_create(spsw_node_t **out, const spsw_node_opts_t *o, const spsw_volume_t *block,
                       const spsw_box_t *owned, spsw__ntp_mem_t *mem, char *err, size_t errlen)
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
    if (strlen(o->connect) >= SPSW__ENDPOINT_MAX || (o->listen && strlen(o->listen) >= SPSW__ENDPOINT_MAX - 6))
        return SPSW_EINVAL;
    spsw_node_t *n = spsw__calloc(o->alloc, 1, sizeof *n);
    if (!n) return SPSW_ENOMEM;
    spsw__alloc_copy(&n->alloc, o->alloc);
    spsw__wbuf_init(&n->w, n_al(n));
    for (int i = 0; i < 2; i++) n->zb[i] = spsw__zbuf_new(n_al(n)); /* (NULL: images sent by copy) */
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
    if (mem) {
        n->mem = mem;
        snprintf(n->endpoint, sizeof n->endpoint, "tcp://127.0.0.1:1"); /* what REGISTER carries */
    } else {
        rc = node_sockets(n, o, err, errlen);
    }
    if (!rc) rc = node_register(n, block ? &bd : NULL, block ? owned : NULL, o->user_rank);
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
    return node_create(out, o, NULL, NULL, NULL, err, errlen);
}

SPSW_API int spsw_node_create_insitu(spsw_node_t **out, const spsw_node_opts_t *o,
                                     const spsw_volume_t *block, const spsw_box_t *owned, char *err,
                                     size_t errlen)
{
    if (!block || !owned) return SPSW_EINVAL;
    return node_create(out, o, block, owned, NULL, err, errlen);
}

int spsw__node_create_mem(spsw_node_t **out, const spsw_node_opts_t *o, const spsw_volume_t *block,
                          const spsw_box_t *owned, spsw__ntp_mem_t *m, char *err, size_t errlen)
{
    if (!m) return SPSW_EINVAL;
    return node_create(out, o, block, owned, m, err, errlen);
}

static int handle_server(spsw_node_t *n)
{
    for (;;) {
        spsw__rx_t rx;
        int g = nt_recv(n, SPSW__NT_SERVER, &rx);
        if (g < 0) return spsw__nd_fail(n, g, "receive from the server failed");
        if (g == 0) return 0;
        int rc = 0;
        const spsw__hdr_t *h = &rx.hdr;
        if (h->sender != SPSW__SENDER_SERVER) {
            spsw__drop(&n->net, SPSW__R_FIELDS, "server", h, "sender is not the server");
        } else {
            switch (h->type) {
            case SPSW__MSG_ASSIGN: rc = spsw__nd_on_assign(n, &rx); break;
            case SPSW__MSG_BLOCK: rc = spsw__nd_on_block(n, &rx); break;
            case SPSW__MSG_LOAD: rc = spsw__nd_on_load(n, &rx); break;
            case SPSW__MSG_TF: rc = spsw__nd_on_tf(n, &rx); break;
            case SPSW__MSG_FRAME: rc = spsw__nd_on_frame(n, &rx); break;
            case SPSW__MSG_STOP:
                if (spsw__dec_empty(rx.payload, rx.plen) == 0) {
                    n->stopped = 1;
                    spsw__log(&n->net, SPSW_LOG_INFO, "stop received");
                } else {
                    spsw__drop(&n->net, SPSW__R_FIELDS, "server", h, "bad STOP");
                }
                break;
            case SPSW__MSG_PING: break;
            case SPSW__MSG_RETARGET: rc = spsw__nd_on_retarget(n, &rx); break;
            case SPSW__MSG_SWAP_PLAN: rc = spsw__nd_on_swap_plan(n, &rx); break;
            case SPSW__MSG_PARTIAL: rc = spsw__nd_on_partial(n, &rx); break;
            case SPSW__MSG_AT_STEP: case SPSW__MSG_HALO_PLAN: /* in situ only */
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
                        return spsw__nd_fail(n, code, "the server refused this node: %s", msg);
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

static int handle_peer(spsw_node_t *n)
{
    for (;;) {
        spsw__rx_t rx;
        int g = nt_recv(n, SPSW__NT_PEERS, &rx);
        if (g < 0) return spsw__nd_fail(n, g, "receive from peers failed");
        if (g == 0) return 0;
        char from[48];
        if (rx.hdr.sender >= 0 && rx.hdr.sender < n->as.nnodes) snprintf(from, sizeof from, "node %d", (int)rx.hdr.sender);
        else snprintf(from, sizeof from, "a peer");
        int rc = 0;
        if (rx.hdr.type == SPSW__MSG_IMAGE) rc = spsw__nd_on_peer_image(n, &rx, from);
        else if (rx.hdr.type == SPSW__MSG_SWAP_IMAGE) rc = spsw__nd_on_swap_image(n, &rx, from);
        else if (n->hk.peer) rc = n->hk.peer(n->hk.user, &rx, from); /* in situ: HALO */
        else spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, &rx.hdr, "not a peer message");
        spsw__rx_close(&rx);
        if (rc) return rc;
    }
}

static int handle_monitor(spsw_node_t *n)
{
    for (;;) {
        const int ev = nt_event(n);
        if (ev == SPSW__NT_EV_NONE) return 0;
        if (ev == SPSW__NT_EV_CONNECTED) n->connected_once = 1;
        if (ev == SPSW__NT_EV_AUTH) {
            n->gone = 1;
            return spsw__nd_fail(n, SPSW_ENET, "authentication failed: the server at %s refused this node's CURVE "
                                               "handshake (it needs the cluster key pair, or the client pair the "
                                               "server allows)", n->connect);
        }
        if (ev == SPSW__NT_EV_GONE && n->connected_once && n->state == ST_REGISTERED && n->net.stats.msgs_in == 0) {
            /* dropped before a single message came: the ZMTP handshake failed
             * (a CURVE server closes on a client without CURVE, or the reverse) */
            n->gone = 1;
            return spsw__nd_fail(n, SPSW_ENET, "authentication failed: the server at %s closed the connection during "
                                               "the handshake (a server with CURVE refuses a node without its keys; "
                                               "--spawn clusters use an ephemeral key pair only their own nodes get)",
                                 n->connect);
        }
        if (ev == SPSW__NT_EV_GONE && n->connected_once) {
            n->gone = 1;
            return spsw__nd_fail(n, SPSW_ENET, "the server at %s is gone (disconnected)", n->connect);
        }
    }
}

SPSW_API int spsw_node_poll(spsw_node_t *n, int timeout_ms)
{
    if (!n) return SPSW_EINVAL;
    if (n->stopped) return 1;
    if (n->gone) return SPSW_ENET;
    long to = timeout_ms;
    if (n->state == ST_REGISTERED && n->server_timeout_ms >= 0) {
        double left = n->t_created + n->server_timeout_ms - spsw__now_ms();
        if (left <= 0)
            return spsw__nd_fail(n, SPSW_ETIMEOUT, "no assignment from %s within %d ms", n->connect,
                         n->server_timeout_ms);
        if (to < 0 || to > (long)left + 1) to = (long)left + 1;
    }
    int pr = nt_poll(n, to);
    if (pr < 0) return spsw__nd_fail(n, SPSW_ENET, "poll failed: %s", zmq_strerror(zmq_errno()));
    int rc = 0;
    if (pr & SPSW__NT_SERVER) rc = handle_server(n);
    if (!rc && !n->stopped && (pr & SPSW__NT_PEERS)) rc = handle_peer(n);
    if (!rc && !n->stopped && (pr & SPSW__NT_EVENTS)) {
        /* Take what the server sent before it went away (a STOP) first. */
        rc = handle_server(n);
        if (!rc && !n->stopped) rc = handle_monitor(n);
    }
    if (rc) {
        /* tell the server why this node stops (best effort) */
        if (!n->gone) spsw__nd_send_error(n, n->frame, rc, n->errmsg);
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
    return spsw__nd_render_frame(n);
}
void spsw__node_fail_held(spsw_node_t *n, int code, const char *msg)
{
    if (n->held && n->busy) spsw__nd_frame_fail(n, code, "%s", msg);
}
int spsw__node_ready(const spsw_node_t *n) { return n->state == ST_READY && !n->gone && !n->stopped; }
int spsw__node_send_server(spsw_node_t *n, const void *buf, size_t len) { return spsw__nd_send_srv(n, buf, len); }
spsw__net_t *spsw__node_net(spsw_node_t *n) { return &n->net; }
