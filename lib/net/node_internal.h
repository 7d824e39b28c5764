/* The spsw render node's state, shared by its three files:
 *   node.c        the object: create/destroy, the poll loop over the server,
 *                 peer and monitor sockets, dispatch of server messages
 *   node_start.c  start-up: ASSIGN, BLOCK, TF, READY
 *   node_frame.c  frames: FRAME, render, merge the peers' images in the
 *                 schedule's order, send on
 * Not installed; symbols spsw__nd_*. */
#ifndef SPSW_NODE_INTERNAL_H
#define SPSW_NODE_INTERNAL_H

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
    spsw_rect_t rect;      /* the image's rect */
    uint8_t *enc;          /* the kept copy of its sparse encoding (checked) */
    const uint8_t *data;   /* the encoding merged from: enc, or (borrowed) the received message
                            * while its handler runs (the image merged at once, never copied) */
    size_t len, cap;       /* bytes at data, allocated behind enc (kept across frames) */
} pend_t;

struct spsw_node {
    spsw_allocator_t alloc; /* all zero: malloc/free */
    spsw__net_t net;
    void *ctx;
    int own_ctx;
    void *srv, *peer, *out, *mon, *zap;
    spsw__ntp_mem_t *mem; /* the in-memory transport (tests), else NULL: the sockets above */
    char endpoint[SPSW__ENDPOINT_MAX];
    char connect[SPSW__ENDPOINT_MAX];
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
    spsw__halo_t *halo;          /* in situ with received slabs: renders its box in pieces (halo_net.c) */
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
    spsw_plane_t acc;      /* the image this node sends, over its target subtree's footprint */
    size_t acc_cap;        /* floats allocated behind acc (kept across frames) */
    spsw_rect_t acc_act;   /* acc's active rect: every pixel of acc outside it is transparent (what
                            * was rendered, grown by every merge); encoding reads only inside it */
    uint8_t *front; /* per kd node: which child is in front this frame */
    pend_t pend[SPSW__MAX_MERGES];
    double t_render_ms, t_merge0;
    spsw__wbuf_t w;
    spsw__zbuf_t *zb[2];  /* image messages: encoded into an idle one, sent from it without a copy */
    char errmsg[512];
    /* in situ (lib/net/insitu.c): hooks, a held frame, send deadline */
    spsw__node_hooks_t hk;
    int held, send_ms;
    double send_until; /* absolute cap on send deadlines (0: none) */
    spsw_camera_t h_cam;
    float h_ert;
    spsw_mode_t h_mode;
    spsw_method_t h_method;   /* shear-warp, or ray casting into screen-space images */
    float h_step;
    int h_ss;                 /* shear-warp supersampling S */
    int h_has_crop, h_nclip;  /* the held frame's crop and clip planes */
    spsw_box_t h_crop;
    double h_clip[SPSW_MAX_CLIP_PLANES][4];
    spsw_shading_t h_shading;
    uint32_t h_tf_serial;
    /* binary swap (SWAP_PLAN; node_frame.c): the plan, a link per partner
     * (swap_out[r] for round r, [SPSW__SWAP_MAX_ROUNDS] to fold_to), and
     * the frame's progress: stage -1 waits for the fold, r for round r's
     * half (sent already when swap_sent), nrounds: the piece goes out */
    int have_swap;
    spsw__msg_swap_plan_t sw;
    void *swap_out[SPSW__SWAP_MAX_ROUNDS + 1];
    int h_swap;               /* this frame composites by binary swap */
    int sstage, swap_sent;
    spsw_rect_t swhole;       /* this frame's whole region (acc's rect when rendered) */
    pend_t spend[SPSW__SWAP_MAX_ROUNDS + 1]; /* per round, [SPSW__SWAP_MAX_ROUNDS] the fold */
};

static inline const spsw_allocator_t *n_al(const spsw_node_t *n) { return spsw__alloc_or_null(&n->alloc); }
static inline void *n_alloc(spsw_node_t *n, size_t sz) { return spsw__alloc(&n->alloc, sz); }
static inline void n_free(spsw_node_t *n, void *p) { spsw__free(&n->alloc, p); }

/* node.c */
int spsw__nd_fail(spsw_node_t *n, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
double spsw__nd_send_deadline(const spsw_node_t *n);
int spsw__nd_send_srv(spsw_node_t *n, const void *buf, size_t len);
/* An image message's buffer: an idle zb (*z set: spsw__nd_send_image sends
 * from it without a copy), else n->w (*z NULL; also on the in-memory
 * transport).  Its length is 0. */
spsw__wbuf_t *spsw__nd_image_buf(spsw_node_t *n, spsw__zbuf_t **z);
/* Send the image message in w (from spsw__nd_image_buf) to the server
 * (link SPSW__ND_SERVER), the tree's target (SPSW__ND_TARGET) or swap link k. */
#define SPSW__ND_SERVER (-1)
#define SPSW__ND_TARGET (-2)
int spsw__nd_send_image(spsw_node_t *n, int link, spsw__zbuf_t *z, const spsw__wbuf_t *w);
/* The transport seam (ZeroMQ sockets, or n->mem): the subtree's image to the
 * target node, and the target link itself. */
int spsw__nd_send_target(spsw_node_t *n, const void *buf, size_t len);
int spsw__nd_connect_target(spsw_node_t *n, const char *endpoint);
/* A node on the in-memory transport m (tests: no sockets). */
int spsw__node_create_mem(spsw_node_t **out, const spsw_node_opts_t *o, const spsw_volume_t *block,
                          const spsw_box_t *owned, spsw__ntp_mem_t *m, char *err, size_t errlen);
void spsw__nd_send_error(spsw_node_t *n, uint32_t frame, int code, const char *msg);
/* node_start.c: handlers of the server's start-up messages (0 or < 0: stop) */
int spsw__nd_on_assign(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_on_block(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_on_load(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_on_tf(spsw_node_t *n, const spsw__rx_t *rx);
/* node_heal.c: RETARGET (the target node was replaced; 0 or < 0: stop) */
int spsw__nd_on_retarget(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_on_partial(spsw_node_t *n, const spsw__rx_t *rx);
/* node_start.c: SWAP_PLAN (0 or < 0: stop); the link of swap slot k
 * (round k, or SPSW__SWAP_MAX_ROUNDS: fold_to) and a send on it */
int spsw__nd_on_swap_plan(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_send_swap(spsw_node_t *n, int k, const void *buf, size_t len);
/* node_frame.c */
void spsw__nd_plane_release(spsw_node_t *n, spsw_plane_t *p);
int spsw__nd_plane_new(spsw_node_t *n, spsw_plane_t *p, const spsw_rect_t *r);
void spsw__nd_frame_fail(spsw_node_t *n, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
int spsw__nd_on_frame(spsw_node_t *n, const spsw__rx_t *rx);
int spsw__nd_render_frame(spsw_node_t *n);
int spsw__nd_on_peer_image(spsw_node_t *n, const spsw__rx_t *rx, const char *from);
int spsw__nd_on_swap_image(spsw_node_t *n, const spsw__rx_t *rx, const char *from);

#endif
