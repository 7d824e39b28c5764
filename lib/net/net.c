/* Shared ZeroMQ helpers of libspsw-net: logging, drop accounting, socket
 * options, receiving with header checks, sending with a deadline. */
#include "net.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>
#include <time.h>

SPSW_API void spsw_net_limits_default(spsw_net_limits_t *l)
{
    if (!l) return;
    memset(l, 0, sizeof *l);
    l->max_msg_bytes = (size_t)256 << 20;
    l->max_volume_bytes = (size_t)2 << 30;
    l->chunk_bytes = (size_t)1 << 20;
    l->max_image_side = 16384;
    l->max_nodes = 1024;
    l->max_tf_entries = 65536;
    l->hwm = 16;
}

void spsw__copy_limits(spsw_net_limits_t *dst, const spsw_net_limits_t *src)
{
    spsw_net_limits_t d;
    spsw_net_limits_default(&d);
    *dst = *src;
    if (dst->max_msg_bytes < 4096) dst->max_msg_bytes = d.max_msg_bytes;
    if (dst->max_volume_bytes == 0) dst->max_volume_bytes = d.max_volume_bytes;
    if (dst->chunk_bytes == 0) dst->chunk_bytes = d.chunk_bytes;
    if (dst->chunk_bytes > dst->max_msg_bytes - 1024) dst->chunk_bytes = dst->max_msg_bytes - 1024;
    if (dst->max_image_side <= 0) dst->max_image_side = d.max_image_side;
    if (dst->max_nodes <= 0) dst->max_nodes = d.max_nodes;
    if (dst->max_tf_entries <= 0) dst->max_tf_entries = d.max_tf_entries;
    if (dst->hwm <= 0) dst->hwm = d.hwm;
}

void spsw__log(spsw__net_t *n, spsw_log_level_t level, const char *fmt, ...)
{
    if (!n->log || (int)level > n->log_level) return;
    char line[768];
    int k = snprintf(line, sizeof line, "%s: ", n->who);
    if (k < 0) k = 0;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line + k, sizeof line - (size_t)k, fmt, ap);
    va_end(ap);
    n->log(n->log_user, level, line);
}

void spsw__drop(spsw__net_t *n, int reason, const char *from, const spsw__hdr_t *h, const char *detail)
{
    const char *why;
    switch (reason) {
    case SPSW__R_VERSION: n->stats.dropped_version++; why = spsw__reject_name(reason); break;
    case SPSW__R_TYPE: n->stats.dropped_unknown++; why = spsw__reject_name(reason); break;
    case SPSW__R_OVERSIZE: n->stats.dropped_oversize++; why = spsw__reject_name(reason); break;
    case SPSW__DROP_STALE: n->stats.dropped_stale++; why = "stale frame"; break;
    case SPSW__DROP_UNEXPECTED: n->stats.dropped_unexpected++; why = "unexpected"; break;
    case SPSW__DROP_PARTS: n->stats.dropped_malformed++; why = "wrong number of message parts"; break;
    default: n->stats.dropped_malformed++; why = spsw__reject_name(reason); break;
    }
    n->stats.dropped++;
    if (h && reason != SPSW__R_SHORT && reason != SPSW__R_MAGIC && reason != SPSW__DROP_PARTS)
        spsw__log(n, SPSW_LOG_WARN,
                  "dropped message from %s: %s (type %u %s, version %u, frame %u, length %llu)%s%s",
                  from, why, (unsigned)h->type, spsw__msg_name(h->type), (unsigned)h->version,
                  (unsigned)h->frame, (unsigned long long)h->length, detail ? ": " : "",
                  detail ? detail : "");
    else
        spsw__log(n, SPSW_LOG_WARN, "dropped message from %s: %s%s%s", from, why, detail ? ": " : "",
                  detail ? detail : "");
}

static int setint(spsw__net_t *n, void *s, int opt, int v, const char *name)
{
    if (zmq_setsockopt(s, opt, &v, sizeof v) != 0) {
        spsw__log(n, SPSW_LOG_ERROR, "zmq_setsockopt(%s): %s", name, zmq_strerror(zmq_errno()));
        return SPSW_ENET;
    }
    return 0;
}

int spsw__sock_common(spsw__net_t *n, void *sock, int heartbeat_ms, int heartbeat_timeout_ms)
{
    int rc = 0;
    rc |= setint(n, sock, ZMQ_LINGER, 200, "ZMQ_LINGER");
    rc |= setint(n, sock, ZMQ_SNDHWM, n->lim.hwm, "ZMQ_SNDHWM");
    rc |= setint(n, sock, ZMQ_RCVHWM, n->lim.hwm, "ZMQ_RCVHWM");
    int64_t mx = (int64_t)n->lim.max_msg_bytes;
    if (zmq_setsockopt(sock, ZMQ_MAXMSGSIZE, &mx, sizeof mx) != 0) rc = SPSW_ENET;
    if (heartbeat_ms > 0) {
        rc |= setint(n, sock, ZMQ_HEARTBEAT_IVL, heartbeat_ms, "ZMQ_HEARTBEAT_IVL");
        rc |= setint(n, sock, ZMQ_HEARTBEAT_TIMEOUT, heartbeat_timeout_ms > 0 ? heartbeat_timeout_ms
                                                                             : 3 * heartbeat_ms,
                     "ZMQ_HEARTBEAT_TIMEOUT");
    }
    return rc ? SPSW_ENET : 0;
}

int spsw__curve_on(const spsw__net_t *n)
{
    return n->curve.server_public != NULL || n->curve.server_secret != NULL;
}

int spsw__sock_curve(spsw__net_t *n, void *sock, int as_server)
{
    const spsw_net_curve_t *c = &n->curve;
    if (!spsw__curve_on(n)) return 0;
    if (!zmq_has("curve")) {
        spsw__log(n, SPSW_LOG_ERROR, "CURVE requested but libzmq lacks it");
        return SPSW_EUNSUPPORTED;
    }
    if (!c->server_public || strlen(c->server_public) != 40) return SPSW_EINVAL;
    if (as_server) {
        if (!c->server_secret || strlen(c->server_secret) != 40) return SPSW_EINVAL;
        int one = 1;
        if (zmq_setsockopt(sock, ZMQ_CURVE_SERVER, &one, sizeof one) != 0 ||
            zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, c->server_secret, 40) != 0 ||
            zmq_setsockopt(sock, ZMQ_ZAP_DOMAIN, "spsw", 4) != 0)
            return SPSW_ENET;
        return 0;
    }
    /* Clients present the client key pair, or the cluster key pair itself. */
    const char *pub = c->client_public ? c->client_public : c->server_public;
    const char *sec = c->client_public ? c->client_secret : c->server_secret;
    if (!sec || strlen(pub) != 40 || strlen(sec) != 40) return SPSW_EINVAL;
    if (zmq_setsockopt(sock, ZMQ_CURVE_SERVERKEY, c->server_public, 40) != 0 ||
        zmq_setsockopt(sock, ZMQ_CURVE_PUBLICKEY, pub, 40) != 0 ||
        zmq_setsockopt(sock, ZMQ_CURVE_SECRETKEY, sec, 40) != 0)
        return SPSW_ENET;
    return 0;
}

int spsw__zap_open(spsw__net_t *n, void *ctx, void **zap)
{
    *zap = NULL;
    if (!spsw__curve_on(n)) return 0;
    const char *allowed = n->curve.client_public ? n->curve.client_public : n->curve.server_public;
    if (!allowed || strlen(allowed) != 40 || !zmq_z85_decode(n->zap_key, allowed)) return SPSW_EINVAL;
    void *s = zmq_socket(ctx, ZMQ_REP);
    if (!s) return SPSW_ENET;
    int linger = 0;
    zmq_setsockopt(s, ZMQ_LINGER, &linger, sizeof linger);
    if (zmq_bind(s, "inproc://zeromq.zap.01") != 0) {
        int e = zmq_errno();
        zmq_close(s);
        if (e == EADDRINUSE) return 0; /* another spsw object of this context answers */
        return SPSW_ENET;
    }
    *zap = s;
    return 0;
}

/* Answer pending ZAP requests: accept CURVE clients with the allowed key. */
void spsw__zap_serve(spsw__net_t *n, void *zap)
{
    if (!zap) return;
    for (;;) {
        zmq_msg_t part[8];
        int np = 0, more = 1;
        while (more && np < 8) {
            zmq_msg_init(&part[np]);
            if (zmq_msg_recv(&part[np], zap, ZMQ_DONTWAIT) < 0) {
                zmq_msg_close(&part[np]);
                if (np == 0) return;
                break;
            }
            more = zmq_msg_more(&part[np]);
            np++;
        }
        while (more) { /* drain an over-long request */
            zmq_msg_t x;
            zmq_msg_init(&x);
            if (zmq_msg_recv(&x, zap, ZMQ_DONTWAIT) < 0) { zmq_msg_close(&x); break; }
            more = zmq_msg_more(&x);
            zmq_msg_close(&x);
        }
        /* version, request id, domain, address, identity, mechanism, credentials */
        int ok = np == 7 && zmq_msg_size(&part[5]) == 5 && memcmp(zmq_msg_data(&part[5]), "CURVE", 5) == 0 &&
                 zmq_msg_size(&part[6]) == 32 && memcmp(zmq_msg_data(&part[6]), n->zap_key, 32) == 0;
        char addr[64] = "?";
        if (np > 3) {
            size_t al = zmq_msg_size(&part[3]) < sizeof addr - 1 ? zmq_msg_size(&part[3]) : sizeof addr - 1;
            memcpy(addr, zmq_msg_data(&part[3]), al);
            addr[al] = '\0';
        }
        if (!ok) {
            n->stats.dropped++;
            n->stats.dropped_unexpected++;
            spsw__log(n, SPSW_LOG_WARN, "refused a connection from %s: CURVE client key not allowed", addr);
        }
        const char *status = ok ? "200" : "400";
        const char *text = ok ? "OK" : "client key not allowed";
        zmq_send(zap, "1.0", 3, ZMQ_SNDMORE);
        if (np > 1) zmq_send(zap, zmq_msg_data(&part[1]), zmq_msg_size(&part[1]), ZMQ_SNDMORE);
        else zmq_send(zap, "", 0, ZMQ_SNDMORE);
        zmq_send(zap, status, 3, ZMQ_SNDMORE);
        zmq_send(zap, text, strlen(text), ZMQ_SNDMORE);
        zmq_send(zap, "", 0, ZMQ_SNDMORE);
        zmq_send(zap, "", 0, 0);
        for (int i = 0; i < np; i++) zmq_msg_close(&part[i]);
    }
}

int spsw__endpoint_norm(const char *in, char *out, size_t cap)
{
    size_t n = strlen(in);
    if (n == 0 || n + 1 > cap) return SPSW_EINVAL;
    memcpy(out, in, n + 1);
    if (n >= 2 && strcmp(out + n - 2, ":0") == 0) out[n - 1] = '*';
    return 0;
}

int spsw__last_endpoint(void *sock, char *out, size_t cap)
{
    size_t len = cap;
    if (zmq_getsockopt(sock, ZMQ_LAST_ENDPOINT, out, &len) != 0) return SPSW_ENET;
    out[cap - 1] = '\0';
    return 0;
}

static void drain_parts(void *sock)
{
    int more = 1;
    size_t sz = sizeof more;
    while (zmq_getsockopt(sock, ZMQ_RCVMORE, &more, &sz) == 0 && more) {
        zmq_msg_t m;
        zmq_msg_init(&m);
        if (zmq_msg_recv(&m, sock, ZMQ_DONTWAIT) < 0) {
            zmq_msg_close(&m);
            break;
        }
        zmq_msg_close(&m);
        sz = sizeof more;
    }
}

int spsw__recv(spsw__net_t *n, void *sock, int router, spsw__rx_t *rx, const char *from)
{
    memset(rx, 0, sizeof *rx);
    if (router) {
        zmq_msg_t id;
        zmq_msg_init(&id);
        if (zmq_msg_recv(&id, sock, ZMQ_DONTWAIT) < 0) {
            int e = zmq_errno();
            zmq_msg_close(&id);
            return (e == EAGAIN || e == EINTR) ? 0 : SPSW_ENET;
        }
        size_t il = zmq_msg_size(&id);
        if (il > sizeof rx->id) il = sizeof rx->id;
        memcpy(rx->id, zmq_msg_data(&id), il);
        rx->idlen = il;
        int more = zmq_msg_more(&id);
        zmq_msg_close(&id);
        if (!more) {
            spsw__drop(n, SPSW__DROP_PARTS, from, NULL, "routing id without body");
            return 0;
        }
    }
    zmq_msg_init(&rx->body);
    if (zmq_msg_recv(&rx->body, sock, ZMQ_DONTWAIT) < 0) {
        int e = zmq_errno();
        zmq_msg_close(&rx->body);
        return (e == EAGAIN || e == EINTR) ? 0 : SPSW_ENET;
    }
    rx->has_body = 1;
    if (zmq_msg_more(&rx->body)) {
        n->stats.msgs_in++;
        n->stats.bytes_in += zmq_msg_size(&rx->body);
        drain_parts(sock);
        spsw__drop(n, SPSW__DROP_PARTS, from, NULL, "more than one body part");
        spsw__rx_close(rx);
        return 0;
    }
    if (!spsw__rx_take(n, rx, zmq_msg_data(&rx->body), zmq_msg_size(&rx->body), from)) {
        spsw__rx_close(rx);
        return 0;
    }
    return 1;
}

int spsw__rx_take(spsw__net_t *n, spsw__rx_t *rx, const uint8_t *data, size_t len, const char *from)
{
    n->stats.msgs_in++;
    n->stats.bytes_in += len;
    int r = spsw__hdr_parse(data, len, n->lim.max_msg_bytes, &rx->hdr);
    if (r != SPSW__OK) {
        char d[64];
        snprintf(d, sizeof d, "%zu bytes received", len);
        spsw__drop(n, r, from, &rx->hdr, d);
        return 0;
    }
    rx->payload = data + SPSW__HDR_SIZE;
    rx->plen = len - SPSW__HDR_SIZE;
    return 1;
}

void spsw__rx_close(spsw__rx_t *rx)
{
    if (rx->has_body) zmq_msg_close(&rx->body);
    rx->has_body = 0;
    spsw__free(NULL, rx->mem);
    rx->mem = NULL;
}

int spsw__send(spsw__net_t *n, void *sock, const uint8_t *id, size_t idlen, const void *buf,
               size_t len, double deadline_ms)
{
    int id_sent = 0; /* once the routing id is queued, only the body may follow */
    for (;;) {
        int rc = 0;
        if (id && !id_sent) {
            rc = zmq_send(sock, id, idlen, ZMQ_SNDMORE | ZMQ_DONTWAIT);
            if (rc >= 0) id_sent = 1;
        }
        if (rc >= 0) {
            /* after a routing id the body goes without DONTWAIT: a ROUTER
             * never blocks, and a half-sent message must not stay queued */
            rc = zmq_send(sock, buf, len, id_sent ? 0 : ZMQ_DONTWAIT);
            if (rc >= 0) {
                n->stats.msgs_out++;
                n->stats.bytes_out += len;
                return 0;
            }
        }
        int e = zmq_errno();
        if (e == EHOSTUNREACH) return SPSW_ENODE;
        if (e != EAGAIN && e != EINTR) {
            spsw__log(n, SPSW_LOG_ERROR, "send failed: %s", zmq_strerror(e));
            return SPSW_ENET;
        }
        if (spsw__now_ms() >= deadline_ms) return SPSW_ETIMEOUT;
        /* Queue full: wait for room (ROUTER reports POLLOUT per any peer, so
         * poll briefly and retry). */
        zmq_pollitem_t it = {sock, 0, ZMQ_POLLOUT, 0};
        zmq_poll(&it, 1, 2);
    }
}

spsw__zbuf_t *spsw__zbuf_new(const spsw_allocator_t *a)
{
    spsw__zbuf_t *z = spsw__alloc(a, sizeof *z);
    if (!z) return NULL;
    spsw__wbuf_init(&z->w, a);
    atomic_init(&z->busy, 0);
    return z;
}

int spsw__zbuf_free(spsw__zbuf_t *z, int wait_ms)
{
    if (!z) return 0;
    for (int waited = 0; !spsw__zbuf_idle(z); waited++) {
        if (waited >= wait_ms) return -1; /* (left to libzmq) */
        const struct timespec ms = {0, 1000000};
        nanosleep(&ms, NULL);
    }
    const spsw_allocator_t *a = z->w.alloc;
    spsw__wbuf_free(&z->w);
    spsw__free(a, z);
    return 0;
}

/* libzmq is done with the message's bytes (any thread) */
static void zbuf_release(void *data, void *hint)
{
    (void)data;
    atomic_store(&((spsw__zbuf_t *)hint)->busy, 0);
}

int spsw__send_zc(spsw__net_t *n, void *sock, spsw__zbuf_t *z, double deadline_ms)
{
    if (!spsw__zbuf_idle(z) || z->w.err || !z->w.p) return SPSW_EINVAL;
    zmq_msg_t m;
    atomic_store(&z->busy, 1);
    if (zmq_msg_init_data(&m, z->w.p, z->w.len, zbuf_release, z) != 0) {
        atomic_store(&z->busy, 0);
        return SPSW_ENOMEM;
    }
    for (;;) {
        if (zmq_msg_send(&m, sock, ZMQ_DONTWAIT) >= 0) { /* (the message is libzmq's now) */
            n->stats.msgs_out++;
            n->stats.bytes_out += z->w.len;
            return 0;
        }
        int e = zmq_errno(), rc = 0;
        if (e == EHOSTUNREACH) rc = SPSW_ENODE;
        else if (e != EAGAIN && e != EINTR) {
            spsw__log(n, SPSW_LOG_ERROR, "send failed: %s", zmq_strerror(e));
            rc = SPSW_ENET;
        } else if (spsw__now_ms() >= deadline_ms) rc = SPSW_ETIMEOUT;
        if (rc) {
            zmq_msg_close(&m); /* (calls zbuf_release: idle again) */
            return rc;
        }
        zmq_pollitem_t it = {sock, 0, ZMQ_POLLOUT, 0};
        zmq_poll(&it, 1, 2);
    }
}

uint64_t spsw__session_token(void)
{
    uint64_t t = 0;
    FILE *f = fopen("/dev/urandom", "rb");
    if (f) {
        if (fread(&t, sizeof t, 1, f) != 1) t = 0;
        fclose(f);
    }
    if (t == 0) { /* no entropy source: still unique per process and start-up */
        double ms = spsw__now_ms();
        memcpy(&t, &ms, sizeof t);
        t ^= (uint64_t)getpid() << 32;
    }
    return t ? t : 1;
}
