/*
 * spsw_control.h — the control channel of libspsw-net (docs/PROTOCOL.md,
 * "Control channel"): a viewer attached to a running program (an in-situ
 * server, `spsw-server --serve`) sets the camera, transfer function and
 * mode of the next rendered frame and fetches the newest finished frame.
 *
 * The program owns a spsw_control_t (a ZeroMQ ROUTER socket on its own
 * context) and polls it between frames: spsw_control_poll hands over the
 * newest validated settings, spsw_control_publish keeps a copy of every
 * finished frame and answers the viewers waiting for one.  The object only
 * ever answers requests, with non-blocking sends on a bounded queue: a slow
 * or dead viewer loses its replies (counted), it never holds the renderer.
 *
 * A viewer uses spsw_control_client_t (a DEALER socket): set settings,
 * fetch the newest frame (optionally waiting for one newer than it has).
 *
 * Security as the rest of spsw_net.h: bind 127.0.0.1 by default; with
 * opts.curve set the socket is a CURVE server admitting only the one
 * client key (the cluster key pair itself when client_* are NULL).  A
 * program should refuse a non-loopback endpoint without keys unless told
 * otherwise (the CLI's --insecure).
 */
#ifndef SPSW_CONTROL_H
#define SPSW_CONTROL_H

#include <stddef.h>
#include <stdint.h>
#include "spsw.h"
#include "spsw_net.h"

#ifdef __cplusplus
extern "C" {
#endif

/** What a SET request carries (spsw_control_request_t.flags). */
enum {
    SPSW_CONTROL_CAMERA = 1u,   /* camera (its width x height is the image size) */
    SPSW_CONTROL_TF = 2u,       /* transfer-function table */
    SPSW_CONTROL_MODE = 4u,     /* composite / MIP / MinIP / average */
    SPSW_CONTROL_STOP = 8u,     /* the viewer asks the program to end (serve mode) */
    SPSW_CONTROL_TF_PROGRAM_RANGE = 16u, /* with TF: the table spans the program's own
                                            value range (in situ: it changes), not tf_vmin..tf_vmax */
    SPSW_CONTROL_ALL = 31u
};

/** Default bounds of what a viewer may ask. */
#define SPSW_CONTROL_MAX_SIDE 4096
#define SPSW_CONTROL_MAX_TF_ENTRIES 4096

typedef struct spsw_control_opts {
    const char *bind;        /* default "tcp://127.0.0.1:*" (a free port: spsw_control_endpoint) */
    spsw_net_curve_t curve;  /* CURVE server keys; all NULL: plain */
    int max_side;            /* largest image side a viewer may ask, 16..16384; default 4096 */
    int max_tf_entries;      /* largest TF table, 2..65536; default 4096 */
    int max_waiting;         /* fetches parked waiting for a newer frame, 1..256; default 16 */
    int hwm;                 /* ZMQ send/receive high-water mark; default 8 */
    spsw_log_fn log;         /* optional, one line per refused message */
    void *log_user;
    int log_level;
} spsw_control_opts_t;

/** The newest settings a viewer sent (merged over the requests since the
 *  previous poll: the latest value of each field wins). */
typedef struct spsw_control_request {
    uint32_t flags;          /* SPSW_CONTROL_* of the fields set */
    uint32_t serial;         /* the viewer's serial of the newest request */
    spsw_camera_t camera;    /* CAMERA: validated (finite, rigid view, sizes 16..max_side) */
    spsw_mode_t mode;        /* MODE */
    int tf_entries;          /* TF: 2..max_tf_entries */
    double tf_vmin, tf_vmax; /* TF without TF_PROGRAM_RANGE: finite, vmin < vmax */
    const float *tf_table;   /* TF: entries x RGBA in [0, 1], owned by the control object,
                                valid until the next spsw_control_poll */
} spsw_control_request_t;

/** What a published frame says about itself. */
typedef struct spsw_control_meta {
    uint64_t frame;          /* set by spsw_control_publish: 1, 2, ... */
    uint64_t step;           /* in situ: the simulation step shown (0 otherwise) */
    double sim_time;         /* in situ: the simulation time of that step (0 otherwise) */
    uint32_t serial;         /* the settings serial the frame was rendered with (0: none yet) */
    uint32_t insitu;         /* 1: a frame of a running simulation */
    double total_ms, nodes_ms, render_ms, merge_ms, warp_ms; /* stage timings */
    double vmin, vmax;       /* the value range of the transfer function used */
    int width, height;       /* image size (RGBA8, top row first) */
    spsw_camera_t camera;    /* the camera of the frame (a viewer starts from it) */
} spsw_control_meta_t;

typedef struct spsw_control spsw_control_t;

SPSW_API void spsw_control_opts_default(spsw_control_opts_t *o);
/** Bind the control endpoint.  Errors: SPSW_EINVAL (options), SPSW_ENET
 *  (bind failed; err says why), SPSW_EUNSUPPORTED (CURVE without libzmq
 *  support), SPSW_ENOMEM. */
SPSW_API int spsw_control_create(spsw_control_t **out, const spsw_control_opts_t *o, char *err,
                                 size_t errlen);
SPSW_API void spsw_control_destroy(spsw_control_t *c);
/** The bound endpoint (a free port resolved). */
SPSW_API const char *spsw_control_endpoint(const spsw_control_t *c);
/**
 * Take what the viewers sent, waiting up to timeout_ms (0: only what is
 * there) for the first message: every SET is validated and answered
 * (accepted, or refused with a reason; nothing in it applied); fetches are
 * answered from the newest published frame, or parked until one newer
 * comes.  Returns 1 when *req holds settings that arrived since the
 * previous poll, 0 when none did, SPSW_ENET on a socket error.
 */
SPSW_API int spsw_control_poll(spsw_control_t *c, int timeout_ms, spsw_control_request_t *req);
/**
 * Keep a copy of a finished frame (width x height RGBA8 rows of stride
 * bytes) as the newest one and answer the parked fetches with it.  Never
 * waits: a viewer whose queue is full or who is gone loses the reply
 * (counted in stats.dropped_unexpected).  meta->frame is assigned here.
 * Errors: SPSW_EINVAL, SPSW_ENOMEM.
 */
SPSW_API int spsw_control_publish(spsw_control_t *c, const uint8_t *rgba8, int width, int height,
                                  size_t stride, spsw_control_meta_t *meta);
/** Message counters (dropped_* count refused or undeliverable messages). */
SPSW_API int spsw_control_get_stats(const spsw_control_t *c, spsw_net_stats_t *st);

/* ---- the viewer's side */
typedef struct spsw_control_client spsw_control_client_t;

/** Connect to a control endpoint; curve NULL (or its server_public NULL):
 *  plain, else CURVE client (the server's public key, and the client key
 *  pair or the cluster pair itself). */
SPSW_API int spsw_control_client_create(spsw_control_client_t **out, const char *endpoint,
                                        const spsw_net_curve_t *curve, char *err, size_t errlen);
SPSW_API void spsw_control_client_destroy(spsw_control_client_t *c);
/** Send settings (req->flags say which; tf_table read during the call) and
 *  wait up to timeout_ms for the answer.  0 accepted; the server's code
 *  (e.g. SPSW_EINVAL) with its reason in spsw_control_client_errmsg when
 *  refused; SPSW_ETIMEOUT; SPSW_EINVAL (bad arguments here). */
SPSW_API int spsw_control_client_set(spsw_control_client_t *c, const spsw_control_request_t *req,
                                     int timeout_ms);
/** Ask for a frame newer than `have` (0: any), letting the server wait up
 *  to wait_ms (0..60000) for one, and wait up to timeout_ms for the answer.
 *  1: a frame (meta filled, pixels from spsw_control_client_image); 0: none
 *  newer within wait_ms; SPSW_ETIMEOUT, SPSW_EPROTO (a malformed answer). */
SPSW_API int spsw_control_client_fetch(spsw_control_client_t *c, uint64_t have, int wait_ms,
                                       int timeout_ms, spsw_control_meta_t *meta);
/** The pixels of the last fetched frame (meta width x height x 4 bytes, rows
 *  packed), valid until the next fetch; NULL before one. */
SPSW_API const uint8_t *spsw_control_client_image(const spsw_control_client_t *c);
/** Send raw bytes as one message (tests: hostile input) and wait up to
 *  timeout_ms for any reply, copied into reply (at most cap bytes; *len its
 *  full size).  1 a reply, 0 none in time, < 0 error. */
SPSW_API int spsw_control_client_raw(spsw_control_client_t *c, const void *msg, size_t n, int timeout_ms,
                                     void *reply, size_t cap, size_t *len);
SPSW_API const char *spsw_control_client_errmsg(const spsw_control_client_t *c);

#ifdef __cplusplus
}
#endif
#endif /* SPSW_CONTROL_H */
