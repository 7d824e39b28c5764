/* Internals shared by the server and node of libspsw-net (symbols spsw__*). */
#ifndef SPSW_NET_INTERNAL_H
#define SPSW_NET_INTERNAL_H

#include <stdarg.h>
#include "../common/common.h"
#include "proto.h"
#include "spsw_net.h"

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
    if (r->w <= 0 || r->h <= 0) return r->w >= 0 && r->h >= 0;
    return r->x >= 0 && r->y >= 0 && (int64_t)r->x + r->w <= width && (int64_t)r->y + r->h <= height;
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
    uint8_t id[256];
    size_t idlen;
    zmq_msg_t body;
    int has_body;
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

/* Send a message (with a routing id first when id != NULL), retrying on a
 * full queue until deadline_ms (absolute, spsw__now_ms clock).  Returns 0,
 * SPSW_ENODE (EHOSTUNREACH: the peer is not connected), SPSW_ETIMEOUT or
 * SPSW_ENET. */
int spsw__send(spsw__net_t *n, void *sock, const uint8_t *id, size_t idlen, const void *buf,
               size_t len, double deadline_ms);

void spsw__copy_limits(spsw_net_limits_t *dst, const spsw_net_limits_t *src);

#endif
