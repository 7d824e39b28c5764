/* Internals shared by the server and node of libspsw-net (symbols spsw__*). */
#ifndef SPSW_NET_INTERNAL_H
#define SPSW_NET_INTERNAL_H

#include <stdarg.h>
#include <stdatomic.h>
#include "../common/common.h"
#include "proto.h"
#include "spsw_net.h"

/* Bytes of an endpoint string, NUL included: the server's and the nodes'
 * own, what REGISTER carries, spsw_server_node_info_t.endpoint. */
#define SPSW__ENDPOINT_MAX 256
/* Bytes of a ZeroMQ routing id (libzmq allows 1..255). */
#define SPSW__ID_MAX 256

typedef struct spsw__net {
    spsw_log_fn log;
    void *log_user;
    int log_level;
    spsw_net_stats_t stats;
    spsw_net_limits_t lim;
    spsw_net_curve_t curve;
    char who[32]; /* "server", "node 3" */
    uint8_t zap_key[32]; /* the CURVE client public key allowed (binary) */
} spsw__net_t;

void spsw__log(spsw__net_t *n, spsw_log_level_t level, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Count a dropped message (reason: SPSW__R_* or -1 for stale, -2 unexpected)
 * and log one line naming the peer. */
#define SPSW__DROP_STALE (-1)
#define SPSW__DROP_UNEXPECTED (-2)
#define SPSW__DROP_PARTS (-3)
void spsw__drop(spsw__net_t *n, int reason, const char *from, const spsw__hdr_t *h, const char *detail);

/* Is a peer's rect empty, or inside the width x height base plane?  In
 * 64-bit arithmetic: a forged x = INT32_MAX, w = 1 must not wrap into range. */
static inline int spsw__rect_in_plane(const spsw_rect_t *r, int width, int height)
{
    return spsw__rect_valid(r->x, r->y, r->w, r->h) && spsw__rect_contains(0, 0, width, height, r->x, r->y, r->w, r->h);
}

/* Socket options common to every socket: linger, high-water marks, max
 * message size, heartbeats.  Returns 0 or SPSW_ENET. */
int spsw__sock_common(spsw__net_t *n, void *sock, int heartbeat_ms, int heartbeat_timeout_ms);
/* CURVE: act as a server (bind side) or client (connect side) if configured. */
int spsw__curve_on(const spsw__net_t *n);
int spsw__sock_curve(spsw__net_t *n, void *sock, int as_server);
/* The ZAP handler of a context (CURVE only; *zap stays NULL otherwise, or
 * when another object of the same context already serves ZAP). */
int spsw__zap_open(spsw__net_t *n, void *ctx, void **zap);
void spsw__zap_serve(spsw__net_t *n, void *zap);

/* Copy an endpoint, turning a trailing ":0" port into ":*". */
int spsw__endpoint_norm(const char *in, char *out, size_t cap);
/* The socket's ZMQ_LAST_ENDPOINT into out. */
int spsw__last_endpoint(void *sock, char *out, size_t cap);

/* A received message.  For ROUTER sockets id holds the peer's routing id. */
typedef struct spsw__rx {
    uint8_t id[SPSW__ID_MAX];
    size_t idlen;
    zmq_msg_t body;
    int has_body;
    uint8_t *mem;          /* in-memory transport: the message, malloc'ed */
    spsw__hdr_t hdr;
    const uint8_t *payload;
    size_t plen;
} spsw__rx_t;

/* Receive one message without waiting.  Returns 1 with a message whose header
 * passed the checks (release with spsw__rx_close), 0 when nothing usable
 * was there (bad messages are dropped and counted here), SPSW_ENET on a
 * socket error.  from names the peer in log lines. */
int spsw__recv(spsw__net_t *n, void *sock, int router, spsw__rx_t *rx, const char *from);
void spsw__rx_close(spsw__rx_t *rx);
/* The transport-independent half of a receive: count the len bytes at data,
 * check the header (limits, version, length), point rx->hdr/payload into
 * data.  1 usable, 0 dropped (counted, logged). */
int spsw__rx_take(spsw__net_t *n, spsw__rx_t *rx, const uint8_t *data, size_t len, const char *from);

/* Send a message (with a routing id first when id != NULL), retrying on a
 * full queue until deadline_ms (absolute, spsw__now_ms clock).  Returns 0,
 * SPSW_ENODE (EHOSTUNREACH: the peer is not connected), SPSW_ETIMEOUT or
 * SPSW_ENET. */
int spsw__send(spsw__net_t *n, void *sock, const uint8_t *id, size_t idlen, const void *buf,
               size_t len, double deadline_ms);

/* A send buffer handed to libzmq without a copy (zmq_msg_init_data): busy
 * from spsw__send_zc until libzmq lets the message go (its free callback,
 * in an I/O thread once the bytes are written to the socket, or in the
 * receiver's thread over inproc); only an idle one is written or freed.
 * The nodes encode their image messages into one and send from it. */
typedef struct spsw__zbuf {
    spsw__wbuf_t w;
    atomic_int busy;
} spsw__zbuf_t;

/* A new idle buffer (its memory grows as spsw__wbuf_t's), or NULL. */
spsw__zbuf_t *spsw__zbuf_new(const spsw_allocator_t *a);
static inline int spsw__zbuf_idle(spsw__zbuf_t *z) { return atomic_load(&z->busy) == 0; }
/* Free z (NULL: nothing) once idle, waiting at most wait_ms for libzmq to
 * let it go: 0, or -1 when it is still held: then z and its memory are
 * left to libzmq (whose callback still writes to z), never freed under a
 * message. */
int spsw__zbuf_free(spsw__zbuf_t *z, int wait_ms);
/* spsw__send without a routing id, of z's bytes, without copying them
 * (z busy until libzmq is done with them; on failure it is idle again). */
int spsw__send_zc(spsw__net_t *n, void *sock, spsw__zbuf_t *z, double deadline_ms);

void spsw__copy_limits(spsw_net_limits_t *dst, const spsw_net_limits_t *src);

/* A random, nonzero 64-bit token (/dev/urandom, else the clock and the
 * pid): the session a server hands its nodes in ASSIGN. */
uint64_t spsw__session_token(void);

/* ---- the transport seam of the server's state machine
 * The server talks to its peers only through these three calls: whole
 * protocol messages, each with the peer's routing id.  spsw__tp_zmq is the
 * ZeroMQ ROUTER socket (plus the ZAP handler it serves while waiting);
 * spsw__tp_mem (transport_mem.c) is an in-memory queue that the
 * deterministic tests drive (tests/net/test_net_mem.c). */
typedef struct spsw__tp {
    /* 1: a message is waiting; 0: none within ms (it waited that long); < 0: error */
    int (*wait)(struct spsw__tp *t, double ms);
    /* as spsw__recv on a ROUTER socket */
    int (*recv)(struct spsw__tp *t, spsw__rx_t *rx, const char *from);
    /* as spsw__send with a routing id */
    int (*send)(struct spsw__tp *t, const uint8_t *id, size_t idlen, const void *buf, size_t len,
                double deadline_ms);
    spsw__net_t *net;
    void *sock, *zap; /* spsw__tp_zmq */
    void *mem;        /* spsw__tp_mem */
} spsw__tp_t;

void spsw__tp_zmq(spsw__tp_t *t, spsw__net_t *n, void *sock, void *zap);

/* In-memory transport.  Messages the server sends go to on_send (which may
 * answer by pushing messages, drop them, or fail the send with a status);
 * messages pushed with spsw__tp_mem_push are what the server receives, in
 * order.  When the server waits on an empty queue, on_idle runs first (it
 * may push); if the queue stays empty the wait sleeps its whole time. */
typedef struct spsw__tp_mem {
    struct spsw__tp_mem_msg *q;
    size_t head, count, cap;
    int (*on_send)(void *user, const uint8_t *id, size_t idlen, const uint8_t *buf, size_t len);
    void (*on_idle)(void *user);
    void *user;
} spsw__tp_mem_t;

void spsw__tp_mem(spsw__tp_t *t, spsw__net_t *n, spsw__tp_mem_t *m);

/* ---- the transport seam of the node's state machine
 * A node talks to the server (SPSW__NT_SERVER), receives its peers' images
 * (SPSW__NT_PEERS), sends its subtree's image to its target node
 * (SPSW__NT_TARGET), and learns from its connection's monitor that the
 * server is gone or refused it (SPSW__NT_EVENTS).  The ZeroMQ version is in
 * node.c; spsw__ntp_mem_t is the in-memory one for the deterministic tests:
 * sends go to on_send, the test pushes what the node receives and the
 * monitor events (SPSW__NT_EV_*). */
enum { SPSW__NT_SERVER = 1, SPSW__NT_PEERS = 2, SPSW__NT_EVENTS = 4, SPSW__NT_TARGET = 8,
       SPSW__NT_SWAP = 16 /* a binary-swap partner (any: the test reads the message) */ };
enum { SPSW__NT_EV_NONE = 0, SPSW__NT_EV_CONNECTED, SPSW__NT_EV_GONE, SPSW__NT_EV_AUTH };
typedef struct spsw__ntp_mem {
    spsw__tp_mem_t srv, peers;  /* what the node receives (ids ignored) */
    int events[16];
    int nev;
    int (*on_send)(void *user, int to, const uint8_t *buf, size_t len);
    void *user;
    char target[SPSW__ENDPOINT_MAX]; /* where the node connected its target link */
} spsw__ntp_mem_t;
/* Queue a message for the node: from SPSW__NT_SERVER or SPSW__NT_PEERS. */
int spsw__ntp_mem_push(spsw__ntp_mem_t *m, int from, const void *buf, size_t len);
void spsw__ntp_mem_clear(spsw__ntp_mem_t *m);
/* The node's send on the in-memory transport: to on_send, counted when taken. */
int spsw__ntp_mem_send(spsw__ntp_mem_t *m, spsw__net_t *net, int to, const void *buf, size_t len);
/* Queue a message from peer id (copied).  0 or SPSW_ENOMEM. */
int spsw__tp_mem_push(spsw__tp_mem_t *m, const uint8_t *id, size_t idlen, const void *buf, size_t len);
void spsw__tp_mem_clear(spsw__tp_mem_t *m);
/* Take the next queued message as a receive would (header checks, drop
 * counting): 1, 0 (none, or the one taken was dropped). */
int spsw__tp_mem_pop(spsw__tp_mem_t *m, spsw__net_t *net, spsw__rx_t *rx, const char *from);

#endif
