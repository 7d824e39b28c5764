/* The transport seam of the server (net.h, spsw__tp_t): the ZeroMQ ROUTER
 * socket, and an in-memory queue for deterministic tests of the state
 * machine without sockets, threads or processes. */
#include <errno.h>
#include <string.h>

#include "net.h"

/* ---------------------------------------------------------------- ZeroMQ */
static int tpz_wait(spsw__tp_t *t, double ms)
{
    if (ms < 0) ms = 0;
    const double end = spsw__now_ms() + ms;
    for (;;) {
        zmq_pollitem_t it[2] = {{t->sock, 0, ZMQ_POLLIN, 0}, {t->zap, 0, ZMQ_POLLIN, 0}};
        double left = end - spsw__now_ms();
        if (left < 0) left = 0;
        int rc = zmq_poll(it, t->zap ? 2 : 1, (long)(left + 0.999));
        if (rc < 0) return zmq_errno() == EINTR ? 0 : SPSW_ENET;
        if (t->zap && (it[1].revents & ZMQ_POLLIN)) spsw__zap_serve(t->net, t->zap); /* CURVE handshakes */
        if (it[0].revents & ZMQ_POLLIN) return 1;
        if (spsw__now_ms() >= end) return 0;
    }
}

static int tpz_recv(spsw__tp_t *t, spsw__rx_t *rx, const char *from)
{
    return spsw__recv(t->net, t->sock, 1, rx, from);
}

static int tpz_send(spsw__tp_t *t, const uint8_t *id, size_t idlen, const void *buf, size_t len, double deadline)
{
    return spsw__send(t->net, t->sock, id, idlen, buf, len, deadline);
}

/* A transport of the three operations on n (the rest zeroed). */
static void tp_init(spsw__tp_t *t, spsw__net_t *n, int (*wait)(spsw__tp_t *, double),
                    int (*recv)(spsw__tp_t *, spsw__rx_t *, const char *),
                    int (*send)(spsw__tp_t *, const uint8_t *, size_t, const void *, size_t, double))
{
    memset(t, 0, sizeof *t);
    t->wait = wait;
    t->recv = recv;
    t->send = send;
    t->net = n;
}

void spsw__tp_zmq(spsw__tp_t *t, spsw__net_t *n, void *sock, void *zap)
{
    tp_init(t, n, tpz_wait, tpz_recv, tpz_send);
    t->sock = sock;
    t->zap = zap;
}

/* ---------------------------------------------------------------- in memory */
struct spsw__tp_mem_msg {
    uint8_t id[SPSW__ID_MAX];
    size_t idlen;
    uint8_t *buf;
    size_t len;
};

int spsw__tp_mem_push(spsw__tp_mem_t *m, const uint8_t *id, size_t idlen, const void *buf, size_t len)
{
    if (idlen > sizeof m->q[0].id) return SPSW_EINVAL;
    if (m->count == m->cap) {
        size_t cap = m->cap ? 2 * m->cap : 16;
        struct spsw__tp_mem_msg *q = spsw__calloc(NULL, cap, sizeof *q);
        if (!q) return SPSW_ENOMEM;
        for (size_t i = 0; i < m->count; i++) q[i] = m->q[(m->head + i) % m->cap];
        spsw__free(NULL, m->q);
        m->q = q;
        m->cap = cap;
        m->head = 0;
    }
    struct spsw__tp_mem_msg *e = &m->q[(m->head + m->count) % m->cap];
    e->buf = spsw__alloc(NULL, len);
    if (!e->buf) return SPSW_ENOMEM;
    memcpy(e->buf, buf, len);
    e->len = len;
    memcpy(e->id, id, idlen);
    e->idlen = idlen;
    m->count++;
    return 0;
}

void spsw__tp_mem_clear(spsw__tp_mem_t *m)
{
    for (size_t i = 0; i < m->count; i++) spsw__free(NULL, m->q[(m->head + i) % m->cap].buf);
    spsw__free(NULL, m->q);
    m->q = NULL;
    m->head = m->count = m->cap = 0;
}

/* A send taken (rc 0) counts as sent, as spsw__send counts it. */
static int count_out(spsw__net_t *net, int rc, size_t len)
{
    if (rc == 0) {
        net->stats.msgs_out++;
        net->stats.bytes_out += len;
    }
    return rc;
}

static int mem_wait(spsw__tp_t *t, double ms)
{
    spsw__tp_mem_t *m = t->mem;
    if (m->count == 0 && m->on_idle) m->on_idle(m->user);
    if (m->count > 0) return 1;
    spsw__sleep_ms(ms); /* nobody will answer: the wait takes its whole time, as a socket's would */
    return 0;
}

static int mem_recv(spsw__tp_t *t, spsw__rx_t *rx, const char *from)
{
    return spsw__tp_mem_pop(t->mem, t->net, rx, from);
}

int spsw__tp_mem_pop(spsw__tp_mem_t *m, spsw__net_t *net, spsw__rx_t *rx, const char *from)
{
    memset(rx, 0, sizeof *rx);
    if (m->count == 0) return 0;
    struct spsw__tp_mem_msg e = m->q[m->head];
    m->head = (m->head + 1) % m->cap;
    m->count--;
    memcpy(rx->id, e.id, e.idlen);
    rx->idlen = e.idlen;
    rx->mem = e.buf; /* released by spsw__rx_close */
    if (!spsw__rx_take(net, rx, e.buf, e.len, from)) {
        spsw__rx_close(rx);
        return 0;
    }
    return 1;
}

static int mem_send(spsw__tp_t *t, const uint8_t *id, size_t idlen, const void *buf, size_t len, double deadline)
{
    (void)deadline;
    spsw__tp_mem_t *m = t->mem;
    return count_out(t->net, m->on_send ? m->on_send(m->user, id, idlen, buf, len) : 0, len);
}

void spsw__tp_mem(spsw__tp_t *t, spsw__net_t *n, spsw__tp_mem_t *m)
{
    tp_init(t, n, mem_wait, mem_recv, mem_send);
    t->mem = m;
}

/* ---------------------------------------------------------------- node, in memory */
int spsw__ntp_mem_push(spsw__ntp_mem_t *m, int from, const void *buf, size_t len)
{
    const uint8_t id[1] = {0};
    return spsw__tp_mem_push(from == SPSW__NT_SERVER ? &m->srv : &m->peers, id, sizeof id, buf, len);
}

int spsw__ntp_mem_send(spsw__ntp_mem_t *m, spsw__net_t *net, int to, const void *buf, size_t len)
{
    return count_out(net, m->on_send ? m->on_send(m->user, to, buf, len) : 0, len);
}

void spsw__ntp_mem_clear(spsw__ntp_mem_t *m)
{
    spsw__tp_mem_clear(&m->srv);
    spsw__tp_mem_clear(&m->peers);
    m->nev = 0;
}
