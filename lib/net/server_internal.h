/* The spsw server's state, shared by its three files:
 *   server.c        the object: create/destroy, settings, the receive loop
 *   server_start.c  start-up: registration, partition, assignment, blocks
 *   server_frame.c  frames: FRAME out, images and DONEs in, blame, warp
 * Not installed; symbols spsw__srv_*. */
#ifndef SPSW_SERVER_INTERNAL_H
#define SPSW_SERVER_INTERNAL_H

#include "net.h"
#include "insitu.h"

typedef struct snode {
    uint8_t id[SPSW__ID_MAX];
    size_t idlen;
    long pid;
    char host[64];
    char endpoint[SPSW__STR_MAX + 1];
    int ready;
    spsw_box_t owned, ghost;
    int target; /* -1: root (sends to the server) */
    int declared; /* registered with its own box (an in-situ rank) */
    spsw__msg_register_t decl; /* what a declaring node declared */
    uint32_t rendered_frame, done_frame;
    double render_ms, merge_ms;
    /* a cluster that heals (server_heal.c): the slot's node is gone (no
     * connection: idlen 0); a new node registered in it (fresh), was sent
     * its ASSIGN and block (assigning); vacant until its READY */
    int vacant, fresh, assigning;
    int leaf; /* its box's kd leaf (partial frames: the image it sends) */
    /* distribution by file (server_start.c): LOAD sent, no answer yet;
     * its read failed under AUTO: push its block */
    int loading, want_push;
} snode_t;

struct spsw_server {
    spsw_allocator_t alloc; /* all zero: malloc/free */
    spsw__net_t net;
    void *ctx;
    int own_ctx;
    void *sock;
    void *zap;
    spsw__tp_t tp;  /* how the state machine talks: sock (+ zap), or memory in tests */
    char endpoint[SPSW__ENDPOINT_MAX];
    int nnodes, nreg;
    snode_t *nodes;
    const spsw_volume_t *volume;
    /* Where the boxes come from.  0: the server partitions its volume and
     * sends each node its block (file mode).  1: the nodes declare their
     * boxes and hold their data (in-situ ranks).  Step scheduling, the other
     * meaning of "in situ", lives in the hooks below (lib/net/insitu.c). */
    int declared;
    /* file mode by reading (spsw_server_opts_t.distribute READ/AUTO): the
     * file (vpath, vopts) and its stored dtype; volume is NULL then */
    int distribute;
    char *vpath;
    spsw_read_opts_t vopts;
    uint8_t file_dtype;
    int domain[3];
    double spacing[3];
    int startup_timeout_ms, frame_timeout_ms, heartbeat_ms;
    spsw_partition_t *part;
    int kdn;
    uint8_t *front;
    int started, stopped;
    uint64_t session; /* this start-up's token (ASSIGN), checked on every IMAGE */
    /* settings */
    float *tf_table;
    spsw_tf_info_t tf;
    spsw_tf_t *tf_obj;     /* a copy, for finishing projection-mode frames */
    uint32_t tf_serial, tf_sent;
    spsw_shading_t shading;
    float ert;
    spsw_mode_t mode;      /* render mode of the frames (spsw_server_set_mode) */
    spsw_method_t method;  /* shear-warp, or ray casting on the nodes (spsw_server_set_method) */
    float step;
    int supersample;       /* shear-warp S of the frames (spsw_server_set_supersample) */
    int has_crop, nclip;   /* crop box and clip planes of the frames */
    spsw_box_t crop;
    double clip[SPSW_MAX_CLIP_PLANES][4];
    spsw_warp_fn warp;
    void *warp_user;
    /* frames */
    uint32_t frame;
    spsw_plane_t base;
    size_t base_cap; /* floats allocated in base.rgba */
    int have_base;
    spsw_factor_t factor;
    spsw__server_hooks_t hk; /* step scheduling (lib/net/insitu.c) */
    /* partial frames (in situ, spsw_server_allow_partial; server_heal.c):
     * once a rank is gone every live node sends its own box's image here
     * (gather), composited by the server with the gone boxes empty */
    int allow_partial, gather;
    spsw_plane_t *gplanes; /* per node, this frame's image */
    uint8_t *ghave;
    int last_missing;      /* ranks missing from the last frame */
    /* binary swap (SWAP_PLANs at start-up, server_start.c; the pieces
     * gathered into base, server_frame.c) */
    int compositing;          /* spsw_compositing_t: the setting */
    int frame_comp, last_comp; /* this frame's schedule, the last finished one's (TREE / SWAP) */
    int swap_ok;              /* every node has its SWAP_PLAN and none was replaced since */
    int swap_warned;
    spsw_swap_schedule_t *swap; /* per node */
    spsw_rect_t swap_whole;   /* this frame's whole region (the root box's footprint) */
    uint8_t *piece_got;       /* per node: its piece of this frame taken */
    int npieces, pieces_want;
    char errmsg[1024];
    char node_failed[900]; /* start-up: a node reported ERROR */
};

static inline void *spsw__srv_alloc(spsw_server_t *s, size_t n) { return spsw__alloc(&s->alloc, n); }
static inline void spsw__srv_free(spsw_server_t *s, void *p) { spsw__free(&s->alloc, p); }

/* Set the server's message (also logged at debug level); returns code. */
int spsw__srv_fail(spsw_server_t *s, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* "node 3 (pid 42 on host, tcp://...)" */
const char *spsw__srv_node_name(const spsw_server_t *s, int i, char *buf, size_t cap);
/* Tell a peer that is not (and will not be) a node why (ERROR, best effort). */
void spsw__srv_refuse(spsw_server_t *s, const spsw__rx_t *rx, const char *why);
/* A REGISTER's endpoint is tcp://, ipc:// or inproc:// (1); else the
 * message is dropped as a bad field (0). */
int spsw__srv_endpoint_ok(spsw_server_t *s, const spsw__rx_t *rx, const char *from, const char *endpoint);
/* Registered node of a connection id, or -1. */
int spsw__srv_find_node(const spsw_server_t *s, const uint8_t *id, size_t idlen);
/* Send to node i by its deadline; fails (with the message set) naming it. */
int spsw__srv_send_to(spsw_server_t *s, int i, const void *buf, size_t len, double deadline);

/* ---- the one receive loop
 * Every message goes through the same checks before a phase sees it: the
 * peer is registered (else only a phase's on_register may take a
 * REGISTER), its header's sender field matches the connection, and the
 * in-situ hooks may consume it (STEP).  Then the phase's on_msg decides;
 * it returns 0 to go on or a negative status to end the loop (with the
 * server's message set). */
typedef struct spsw__srv_phase {
    const char *name;  /* "during start-up", "during a frame", "between frames": for drops */
    void (*on_register)(spsw_server_t *s, spsw__rx_t *rx, const char *from); /* NULL: REGISTER dropped */
    int (*on_msg)(spsw_server_t *s, spsw__rx_t *rx, int node, const char *from, void *ctx);
    int (*done)(spsw_server_t *s, void *ctx); /* NULL: run until the deadline */
    void *ctx;
} spsw__srv_phase_t;

/* Start-up's pieces that replacing a node reuses (server_start.c): node i's
 * ASSIGN, and its block in chunks (drain: the phase that takes what
 * arrives between chunks). */
int spsw__srv_build_assign(spsw_server_t *s, int i, spsw__msg_assign_t *a);
int spsw__srv_send_block(spsw_server_t *s, int i, const uint8_t *blk, size_t bytes, double deadline,
                         const spsw__srv_phase_t *drain, spsw__wbuf_t *w);

/* ---- a cluster that heals (server_heal.c, docs/PROTOCOL.md "Replacing a node") */
/* Slot i's node is gone: forget its connection, frames fail until it is refilled. */
void spsw__srv_vacate(spsw_server_t *s, int i, const char *why);
int spsw__srv_vacant_count(const spsw_server_t *s);
/* A REGISTER once started: into the lowest vacant slot, else refused. */
void spsw__srv_take_vacant(spsw_server_t *s, spsw__rx_t *rx, const char *from);

/* Partial frames (in situ): before a frame, switch the live nodes to
 * gather (PARTIAL) once a slot is vacant; during it, take a live node's
 * own image; is it complete; composite into s->base; free. */
int spsw__srv_partial_begin(spsw_server_t *s, uint32_t fr, double deadline);
int spsw__srv_partial_image(spsw_server_t *s, const spsw__rx_t *rx, int i, const char *from);
int spsw__srv_partial_complete(const spsw_server_t *s, int ndone);
int spsw__srv_partial_finish(spsw_server_t *s);
void spsw__srv_partial_free(spsw_server_t *s);

/* Binary swap: each node's schedule and its SWAP_PLAN (server_start.c);
 * s->swap_ok says whether frames may swap. */
int spsw__srv_swap_plans(spsw_server_t *s, double deadline);
/* AUTO's rule (docs/BENCH.md, "tree vs swap"): swap for this node count and
 * image size (pixels of the base plane, or of the screen when ray casting)? */
int spsw__srv_auto_swap(int nnodes, double pixels);

/* A server on the in-memory transport m (tests: no sockets). */
int spsw__server_create_mem(spsw_server_t **out, const spsw_server_opts_t *o, spsw__tp_mem_t *m, char *err,
                            size_t errlen);

/* Receive and dispatch until done (returns 1), the deadline (0; messages
 * already queued are still taken), or an error (< 0, message set). */
int spsw__srv_pump(spsw_server_t *s, double deadline_ms, const spsw__srv_phase_t *ph);

/* Node i's ghost box read from the server's file (distribution by file)
 * and pushed in BLOCKs (the server holds that one box for the call).
 * 0 or a status (errmsg set). */
int spsw__srv_push_from_file(spsw_server_t *s, int i, double deadline, const spsw__srv_phase_t *drain,
                             spsw__wbuf_t *w);

#endif
