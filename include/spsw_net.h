/*
 * spsw_net.h — the ZeroMQ transport of spsw: the paper's server and render
 * nodes as objects whose loops a program runs whole or drives step by step.
 *
 * OVERVIEW
 *   One server (camera, final image, warp) and N nodes (one box each).
 *   Nodes connect to the server's ROUTER socket and register with the
 *   endpoint on which they listen for their peers.  When N nodes are there,
 *   the server partitions the volume (spsw_partition_create), tells every
 *   node its box, its place in the compositing tree and its peers'
 *   endpoints, and in file mode sends every node its box with ghost voxels
 *   in chunks.  Per frame the server sends the camera and the render
 *   settings; every node renders its footprint, merges the partial images of
 *   its subtree peer to peer along the kd tree (front/back role per frame
 *   from the view), and the tree's root sends the final base plane to the
 *   server, which warps it.  The wire protocol is in docs/PROTOCOL.md.
 *
 *   This is the only public spsw header that includes <zmq.h>: a program
 *   may pass its own ZeroMQ context (opts.zmq_context) to share it.
 *
 * USAGE SKETCH (error checks omitted)
 *   server:
 *     spsw_server_opts_t so;  spsw_server_opts_default(&so);
 *     so.nodes = 4;  so.volume = vol;  so.bind = "tcp://127.0.0.1:*";
 *     spsw_server_t *s;       spsw_server_create(&s, &so);
 *     printf("%s\n", spsw_server_endpoint(s));      start the nodes ...
 *     spsw_server_start(s);                          register, distribute
 *     spsw_server_set_tf(s, tf);
 *     for (...) spsw_server_render_frame(s, &cam, bg, rgba8, stride, NULL);
 *     spsw_server_destroy(s);                        sends STOP to the nodes
 *   node:
 *     spsw_node_opts_t no;    spsw_node_opts_default(&no);
 *     no.connect = "tcp://127.0.0.1:5555";
 *     spsw_node_t *n;         spsw_node_create(&n, &no);
 *     spsw_node_run(n);       or: while ((rc = spsw_node_poll(n, 100)) == 0) {...}
 *     spsw_node_destroy(n);
 *
 * THREADS
 *   A server or node object is used by one thread at a time; distinct
 *   objects may live in distinct threads of one process (they may share a
 *   ZeroMQ context, which is thread-safe).  Nothing here starts threads
 *   except the renderer workers a node is asked for (opts.threads).
 *
 * ERRORS AND LOGGING
 *   Functions return 0 or a negative SPSW_E* code (spsw.h); the object keeps
 *   a message with the details (spsw_server_errmsg, spsw_node_errmsg).  The
 *   library never prints: every dropped message, registration, failure is
 *   reported through the optional log callback, one line each.
 */
#ifndef SPSW_NET_H
#define SPSW_NET_H

#include <stddef.h>
#include <stdint.h>
#include <zmq.h>
#include "spsw.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Version of the wire protocol (docs/PROTOCOL.md).  A message of another
 *  version is dropped. */
#define SPSW_PROTOCOL_VERSION 5

/* ------------------------------------------------------------------------ */
/* Logging, limits, counters                                                 */
/* ------------------------------------------------------------------------ */
typedef enum spsw_log_level {
    SPSW_LOG_ERROR = 0,
    SPSW_LOG_WARN = 1,
    SPSW_LOG_INFO = 2,
    SPSW_LOG_DEBUG = 3
} spsw_log_level_t;

/** Log callback: one line (no trailing newline), valid during the call. */
typedef void (*spsw_log_fn)(void *user, spsw_log_level_t level, const char *line);

/** Bounds on what a peer may make this process allocate or wait for. */
typedef struct spsw_net_limits {
    size_t max_msg_bytes;     /* largest message accepted (header included); also
                                 ZMQ_MAXMSGSIZE, so libzmq drops bigger frames.
                                 Default 256 MiB. */
    size_t max_volume_bytes;  /* largest block a node accepts (file mode); default 2 GiB */
    size_t chunk_bytes;       /* volume chunk size the server sends; default 1 MiB */
    int max_image_side;       /* largest base-plane / screen side in pixels; default 16384 */
    int max_nodes;            /* default 1024 */
    int max_tf_entries;       /* default 65536 */
    int hwm;                  /* ZMQ_SNDHWM/RCVHWM in messages (frames); default 16 */
} spsw_net_limits_t;

/** Fill the default limits. */
SPSW_API void spsw_net_limits_default(spsw_net_limits_t *l);

/** Message counters of a server or node (monotonic since creation). */
typedef struct spsw_net_stats {
    uint64_t msgs_in, msgs_out;
    uint64_t bytes_in, bytes_out;
    uint64_t dropped;            /* sum of the dropped_* counters */
    uint64_t dropped_malformed;  /* short header, bad magic, length mismatch, bad fields, extra parts */
    uint64_t dropped_version;    /* wrong protocol version */
    uint64_t dropped_unknown;    /* unknown message type */
    uint64_t dropped_oversize;   /* length above the configured bound */
    uint64_t dropped_stale;      /* for a frame that is not the current one */
    uint64_t dropped_unexpected; /* valid, but not expected now or from this sender */
} spsw_net_stats_t;

/** CURVE security (optional).  All keys are Z85 strings of 40 characters
 *  (zmq_curve_keypair; `spsw-server --curve-keygen FILE` makes a pair).
 *  The server and every node's peer inbox are CURVE servers with the
 *  cluster key pair (server_public, server_secret: nodes need both, since
 *  they serve their peers).  Clients present client_public/client_secret,
 *  or the cluster key pair itself when those are NULL; a ZAP handler in the
 *  object's ZeroMQ context accepts only that one client key, so a peer
 *  without the keys can neither connect nor read the traffic.  All NULL:
 *  plain TCP (loopback only by default).  Objects that share a ZeroMQ
 *  context must share one CURVE configuration (one ZAP handler per context). */
typedef struct spsw_net_curve {
    const char *server_public;   /* the cluster key pair ... */
    const char *server_secret;   /* ... (nodes need it to serve their peers) */
    const char *client_public;   /* the one client key pair allowed (NULL: the cluster pair) */
    const char *client_secret;
} spsw_net_curve_t;

/* ------------------------------------------------------------------------ */
/* Server                                                                    */
/* ------------------------------------------------------------------------ */
typedef struct spsw_server spsw_server_t;

typedef struct spsw_server_opts {
    const char *bind;             /* endpoint; default "tcp://127.0.0.1:*" (port * or 0:
                                     a free port, see spsw_server_endpoint) */
    int nodes;                    /* N >= 1 */
    const spsw_volume_t *volume;  /* file mode: borrowed until spsw_server_start
                                     returns; must hold the whole domain.  NULL: in
                                     situ (nodes from spsw_node_create_insitu) */
    int startup_timeout_ms;       /* registration + distribution; default 60000; <0 = forever */
    int frame_timeout_ms;         /* deadline of one frame; default 5000 */
    int heartbeat_ms;             /* ping idle nodes this often; default 1000 */
    spsw_net_limits_t limits;
    spsw_net_curve_t curve;
    spsw_log_fn log;              /* NULL: silent */
    void *log_user;
    spsw_log_level_t log_level;   /* lines up to this level; default SPSW_LOG_INFO */
    void *zmq_context;            /* NULL: the server creates and owns one */
    const spsw_allocator_t *alloc;
    /* How file mode distributes the volume (docs/PROTOCOL.md "LOAD").
     * SPSW_DISTRIBUTE_PUSH (0, the default): the server sends every node
     * its block out of `volume` (BLOCK).  READ and AUTO: the server reads
     * only the header of volume_path (spsw_volume_read_header; volume may
     * be NULL and is not used) and tells every node the path and the raw
     * description (read_opts: dims, dtype, header_bytes, big_endian; the
     * spacing given there overrides the file's); each node reads its own
     * ghost box (spsw_volume_read_region).  READ: a node that cannot read
     * the file fails the start-up (SPSW_ENODE, the error names the node).
     * AUTO: the server reads that node's ghost box from the file itself and
     * pushes it, and logs so.  Either way the server holds at most one
     * ghost box, never the volume; replaced nodes (spsw_server_replace_nodes
     * with vol NULL) get their block pushed from the file the same way. */
    const char *volume_path;          /* copied */
    const spsw_read_opts_t *read_opts; /* copied (array ignored); NULL = none */
    int distribute;                   /* spsw_distribute_t */
} spsw_server_opts_t;

/** File mode's distribution of the volume (spsw_server_opts_t.distribute). */
typedef enum spsw_distribute {
    SPSW_DISTRIBUTE_PUSH = 0, /* the server sends every block (BLOCK) */
    SPSW_DISTRIBUTE_READ = 1, /* every node reads its block from the file (LOAD) */
    SPSW_DISTRIBUTE_AUTO = 2  /* read, and push to the nodes that cannot */
} spsw_distribute_t;

SPSW_API void spsw_server_opts_default(spsw_server_opts_t *o);

/** Create a server and bind its socket.  Errors: SPSW_EINVAL, SPSW_ENET
 *  (bind failed; err names the endpoint), SPSW_ENOMEM.  err may be NULL. */
SPSW_API int spsw_server_create(spsw_server_t **out, const spsw_server_opts_t *o, char *err,
                                size_t errlen);
/** Send STOP to the nodes (if started) and free everything; NULL is a no-op. */
SPSW_API void spsw_server_destroy(spsw_server_t *s);

/** The bound endpoint with the real port ("tcp://127.0.0.1:40123"); owned by s. */
SPSW_API const char *spsw_server_endpoint(const spsw_server_t *s);

/**
 * Wait for opts.nodes nodes to register, assign boxes and the compositing
 * tree, send every node its block (file mode) and wait until all are ready.
 * Errors: SPSW_ETIMEOUT (err says how many registered / which node is not
 * ready), SPSW_ENODE, SPSW_ENET, SPSW_ESTATE (called twice).
 */
SPSW_API int spsw_server_start(spsw_server_t *s);

/** Transfer function for the next frames (copied; shipped before the next
 *  frame).  Shading and early ray termination likewise (NULL shading = default). */
SPSW_API int spsw_server_set_tf(spsw_server_t *s, const spsw_tf_t *tf);
SPSW_API int spsw_server_set_shading(spsw_server_t *s, const spsw_shading_t *sh);
SPSW_API int spsw_server_set_ert(spsw_server_t *s, float threshold);
/** Render mode of the following frames (spsw_mode_t; default composite):
 *  the nodes render and merge in that mode, the server finishes the
 *  projection through the transfer function before the warp.  SPSW_EINVAL
 *  for an unknown mode. */
SPSW_API int spsw_server_set_mode(spsw_server_t *s, spsw_mode_t mode);
/** Crop box and clip planes of the following frames, as
 *  spsw_renderer_set_crop / spsw_renderer_set_clip_planes (the nodes render
 *  their box ∩ crop; a node outside the crop sends an empty image).  The
 *  partition stays the one of start-up (the nodes hold their blocks). */
SPSW_API int spsw_server_set_crop(spsw_server_t *s, const spsw_box_t *crop);
/** Renderer of the following frames: SPSW_SHEARWARP (default) or
 *  SPSW_RAYCAST (the nodes ray-cast their boxes into screen-space images
 *  every `step` voxels, in [0.01, 16]; the server converts the final image
 *  without a warp), the paper's comparison through real processes. */
SPSW_API int spsw_server_set_method(spsw_server_t *s, spsw_method_t method, float step);
/** Shear-warp quality of the following frames: S = 1 (default) ..
 *  SPSW_MAX_SUPERSAMPLE (spsw_factor_compute_supersampled: S x S
 *  base-plane pixels a voxel, S samples a voxel along the principal axis);
 *  the nodes' base-plane images grow about S^2 times, and a frame whose base
 *  plane would exceed the limits' max_image_side fails naming both.  Ray
 *  casting ignores it.  Errors: SPSW_EINVAL. */
SPSW_API int spsw_server_set_supersample(spsw_server_t *s, int supersample);
SPSW_API int spsw_server_set_clip_planes(spsw_server_t *s, const double planes[][4], int n);
/** How the nodes composite (docs/PROTOCOL.md "Binary swap"). */
typedef enum spsw_compositing {
    SPSW_COMPOSITING_TREE = 0, /* the paper's binary tree: the root sends the final image (default) */
    SPSW_COMPOSITING_SWAP = 1, /* binary swap: all nodes composite at once, the server gathers the pieces */
    SPSW_COMPOSITING_AUTO = 2  /* per frame by image size and node count (docs/BENCH.md, "tree vs swap") */
} spsw_compositing_t;
/** Compositing schedule of the following frames.  Swap needs at least 2
 *  nodes, the balanced kd tree of spsw_partition_create (file mode; an
 *  in-situ partition built from declared boxes may not be one) and no
 *  partial frames; spsw_server_replace_nodes sends every node a new plan
 *  (the replacement's endpoint), so frames swap again after it.
 *  Otherwise a frame asked to swap uses the tree (a logged warning;
 *  spsw_server_last_compositing says which ran).  SPSW_EINVAL for another
 *  value. */
SPSW_API int spsw_server_set_compositing(spsw_server_t *s, spsw_compositing_t c);
/** The setting (what spsw_server_set_compositing set). */
SPSW_API spsw_compositing_t spsw_server_get_compositing(const spsw_server_t *s);
/** The schedule the last rendered frame used (TREE or SWAP; TREE before
 *  any frame), or a negative status for s NULL. */
SPSW_API int spsw_server_last_compositing(const spsw_server_t *s);
/** Warp function (NULL: spsw_warp_cpu); user is passed to it. */
SPSW_API int spsw_server_set_warp(spsw_server_t *s, spsw_warp_fn warp, void *user);

/** Timings of one frame, milliseconds. */
typedef struct spsw_server_frame_stats {
    uint32_t frame;            /* frame id */
    double total_ms;           /* camera sent -> warped */
    double nodes_ms;           /* camera sent -> final base plane received */
    double render_max_ms;      /* slowest node's render */
    double merge_max_ms;       /* slowest node's merging (waiting included) */
    double warp_ms;
    int base_width, base_height; /* global base plane */
    spsw_rect_t final_rect;    /* footprint of the final base plane */
} spsw_server_frame_stats_t;

/**
 * Render one frame: send cam and the settings to every node, receive the
 * composited base plane within opts.frame_timeout_ms, warp it over bg
 * (NULL: opaque black) into rgba8 (cam->height rows of stride bytes).
 * A node that is gone or does not answer in time makes the call fail with
 * SPSW_ENODE / SPSW_ETIMEOUT and an errmsg naming the node; the server
 * stays usable (a later frame is tried afresh).  st may be NULL.
 */
SPSW_API int spsw_server_render_frame(spsw_server_t *s, const spsw_camera_t *cam, const float bg[4],
                                      uint8_t *rgba8, size_t stride, spsw_server_frame_stats_t *st);

/** Between frames: answer CURVE handshakes and drop (count, log) whatever
 *  arrives, for timeout_ms (0: only what is there).  A program that pauses
 *  between frames should wait here rather than sleep. */
SPSW_API int spsw_server_poll(spsw_server_t *s, int timeout_ms);

/** The last frame's composited base plane (server-owned, valid until the
 *  next frame) and its factorisation; SPSW_ESTATE before a frame. */
SPSW_API int spsw_server_last_base(const spsw_server_t *s, const spsw_plane_t **base,
                                   const spsw_factor_t **f);

/** Send STOP to every node (idempotent). */
SPSW_API int spsw_server_stop(spsw_server_t *s);

SPSW_API const char *spsw_server_errmsg(const spsw_server_t *s);
SPSW_API int spsw_server_get_stats(const spsw_server_t *s, spsw_net_stats_t *st);

/** Registration info of node i (after start): its pid, host and peer endpoint. */
typedef struct spsw_server_node_info {
    int index;
    long pid;
    char host[64];
    char endpoint[256];
    spsw_box_t owned, ghost;
} spsw_server_node_info_t;
SPSW_API int spsw_server_node_info(const spsw_server_t *s, int i, spsw_server_node_info_t *out);

/* A cluster that heals (file mode; docs/PROTOCOL.md, "Replacing a node").
 * A node whose connection is gone (a send to it fails: it died, or ZMTP
 * heartbeats timed it out) leaves its slot vacant; spsw_server_render_frame
 * then fails at once (SPSW_ENODE, naming the slot) until the slot is
 * filled.  A node that registers while a slot is vacant (started by hand,
 * or restarted by the program) takes it. */
/** Mark node i's slot vacant: the program knows its process is gone (it
 *  started it and saw it exit).  SPSW_ESTATE before start. */
SPSW_API int spsw_server_vacate(spsw_server_t *s, int i);
/** Find the nodes whose connection is gone (vacating their slots) and
 *  return the number of vacant slots (0 before start). */
SPSW_API int spsw_server_vacancies(spsw_server_t *s);
/**
 * Fill the vacant slots: wait up to timeout_ms (< 0: forever) for new nodes
 * to register, give each the slot's ASSIGN (the same box, schedule and
 * session token) and its block copied from vol, wait for its READY, tell
 * the nodes that send their images to a replaced node its new endpoint
 * (RETARGET), and send the transfer function again with the next frame.
 * vol is the volume the server started with (borrowed during the call;
 * the same domain); NULL for a server that distributes by file
 * (opts.distribute READ or AUTO): the server then reads the new node's
 * ghost box from the file and pushes it.  Returns 0 when no slot is vacant, SPSW_ETIMEOUT (the
 * message names the slots still vacant), SPSW_EUNSUPPORTED (in situ: a
 * rank's data cannot be resent), SPSW_ESTATE (not started), SPSW_EINVAL.
 */
SPSW_API int spsw_server_replace_nodes(spsw_server_t *s, const spsw_volume_t *vol, int timeout_ms);

/** After a frame that failed by its deadline: 1 when node i is one the
 *  frame waited for (the blame rule of docs/PROTOCOL.md: no RENDERED, or,
 *  when every node rendered, no DONE), else 0.  A program that started the
 *  node may kill and restart it (spsw-server --spawn does). */
SPSW_API int spsw_server_frame_blamed(const spsw_server_t *s, int i);

/** In situ: allow partial frames (default off).  When a rank is gone (its
 *  connection: a send to it fails), the frame it was in fails naming it;
 *  with partial frames on, the next frames are rendered by the other ranks
 *  (each then sends its own box's image to the server, which composites
 *  them with the gone boxes empty) and spsw_server_last_partial says how
 *  many ranks a frame lacks.  Off: every later frame fails naming the rank.
 *  SPSW_EUNSUPPORTED for a file-mode server (it replaces nodes instead). */
SPSW_API int spsw_server_allow_partial(spsw_server_t *s, int on);
/** Ranks missing from the last frame (0: it was whole). */
SPSW_API int spsw_server_last_partial(const spsw_server_t *s);

/* ------------------------------------------------------------------------ */
/* Node                                                                      */
/* ------------------------------------------------------------------------ */
typedef struct spsw_node spsw_node_t;

typedef struct spsw_node_opts {
    const char *connect;          /* the server's endpoint (required) */
    const char *listen;           /* where peers reach this node; default
                                     "tcp://127.0.0.1:*" (a free port) */
    int threads;                  /* renderer threads, default 1 */
    int server_timeout_ms;        /* server silent this long (no ping) = gone; default 10000;
                                     also the registration deadline; <0 = forever */
    spsw_net_limits_t limits;
    spsw_net_curve_t curve;
    spsw_log_fn log;
    void *log_user;
    spsw_log_level_t log_level;
    void *zmq_context;            /* NULL: the node creates and owns one */
    const spsw_allocator_t *alloc;
    int user_rank;                /* in situ: the rank's own number (its MPI rank, or any
                                     integer >= 0 the code uses), shown in every message of
                                     the server and the peers that names this rank
                                     ("rank 3 (node 1, pid ...)"); -1 (default): none */
} spsw_node_opts_t;

SPSW_API void spsw_node_opts_default(spsw_node_opts_t *o);

/** Create a node: bind its peer socket, connect to the server and send
 *  REGISTER.  Errors: SPSW_EINVAL, SPSW_ENET (bind/connect), SPSW_ENOMEM. */
SPSW_API int spsw_node_create(spsw_node_t **out, const spsw_node_opts_t *o, char *err, size_t errlen);
/**
 * In situ: a node that renders a block the caller already holds (a
 * simulation rank's array with its halo), in place, without a copy.
 * block wraps the array (spsw_volume_create without copy, with offset =
 * the array's global start and domain = the global grid); owned is the box
 * the rank owns (no halo), inside the array.  The server must be in in-situ
 * mode (opts.volume NULL): it builds the compositing tree from the boxes
 * all nodes declare (spsw_partition_from_boxes) and refuses, naming the
 * nodes, a decomposition with a gap or overlap, and — unless the server is
 * in-situ enabled, whose spsw_insitu_create ranks exchange the missing
 * layers — a halo thinner than the ghost range ([lo-1, hi+1] of the owned
 * box, clipped to the domain).  A plain node like this one does not take
 * part in that exchange: its array must hold its ghost range.
 * block must outlive the node; a new time step is spsw_volume_set_data on
 * it between polls, or the same array rewritten in place (frames render
 * whatever it holds when their camera arrives: the node's renderer keeps no
 * preprocessed form of the block across frames).  Errors as spsw_node_create, SPSW_EINVAL (owned not inside block).
 */
SPSW_API int spsw_node_create_insitu(spsw_node_t **out, const spsw_node_opts_t *o,
                                     const spsw_volume_t *block, const spsw_box_t *owned, char *err,
                                     size_t errlen);
SPSW_API void spsw_node_destroy(spsw_node_t *n);

/** The bound peer endpoint with its real port; owned by n. */
SPSW_API const char *spsw_node_endpoint(const spsw_node_t *n);

/**
 * Handle what arrives within timeout_ms (0: only what is there; <0: block
 * until something happens): assignment, volume chunks, transfer function,
 * frames, peer images.  A frame is rendered and merged inside the call that
 * receives its camera; waiting for peers is done by later calls.
 * Returns 0 (keep polling), 1 (the server sent STOP: done), or a negative
 * error: SPSW_ENET when the server is gone (disconnected or silent for
 * server_timeout_ms), SPSW_ETIMEOUT when no assignment came in time.
 * Bad messages are dropped and counted, never returned as errors.
 */
SPSW_API int spsw_node_poll(spsw_node_t *n, int timeout_ms);

/** spsw_node_poll until STOP (returns 0) or an error. */
SPSW_API int spsw_node_run(spsw_node_t *n);

/** Node index assigned by the server (-1 before assignment). */
SPSW_API int spsw_node_index(const spsw_node_t *n);
SPSW_API const char *spsw_node_errmsg(const spsw_node_t *n);
SPSW_API int spsw_node_get_stats(const spsw_node_t *n, spsw_net_stats_t *st);

/* ------------------------------------------------------------------------ */
/* In situ: a simulation rank renders its block in place (docs/INSITU.md)    */
/* ------------------------------------------------------------------------ */
/** A rank's block as the simulation holds it.  The array spans the global
 *  index range [owned_lo - halo_lo, owned_hi + halo_hi) on each axis; what
 *  lies outside the domain (periodic or boundary halos) is never read.  The
 *  renderer needs the ghost range of the owned box (one voxel below, two
 *  above, clipped to the domain, DESIGN.md 3).  Any halo is accepted, 0
 *  included (data then points at the first owned voxel, strides those of
 *  the code's own array): what the array lacks of the ghost range is
 *  exchanged between the ranks at every rendered step (spsw_halo_schedule,
 *  computed once at start-up; docs/INSITU.md "Any halo width").  The array
 *  is never copied: a rank that receives renders its box in pieces
 *  (spsw_box_pieces), the interior straight from the array and the thin
 *  rims next to the missing layers from small buffers of their ghost
 *  ranges (spsw_insitu_stats_t.halo_stage_bytes); a slab of the frame's step that
 *  does not come within stall_ms skips the frame, never renders it with
 *  layers of another step.  The rank's name in messages: o.node.user_rank. */
typedef struct spsw_insitu_block {
    const void *data;             /* the array's first voxel (global index owned_lo - halo_lo) */
    spsw_dtype_t dtype;
    ptrdiff_t strides[3];         /* bytes between neighbours along x, y, z; 0 = packed */
    int owned_lo[3], owned_hi[3]; /* the box the rank owns, global, half-open */
    int halo_lo[3], halo_hi[3];   /* halo widths below / above the box, per axis (>= 0) */
    int domain[3];                /* global grid */
    double spacing[3];            /* world size of a voxel; 0 = 1 */
} spsw_insitu_block_t;

typedef struct spsw_insitu_opts {
    spsw_node_opts_t node;        /* connect (required), listen, threads, limits, log, ... */
    int every;                    /* K >= 1: the rank reports every K steps and frames are
                                     scheduled on multiples of K; default 1 */
    int stall_ms;                 /* longest wait for one network send inside a call; a full
                                     queue drops the message instead; default 50 */
    int report_range;             /* send the block's min/max with each report; default 1 */
} spsw_insitu_opts_t;

typedef struct spsw_insitu spsw_insitu_t;

SPSW_API void spsw_insitu_opts_default(spsw_insitu_opts_t *o);
/** Wrap the block (no copy) and register with the server as an in-situ node.
 *  Errors: SPSW_EINVAL (err says what), as spsw_node_create otherwise. */
SPSW_API int spsw_insitu_create(spsw_insitu_t **out, const spsw_insitu_opts_t *o,
                                const spsw_insitu_block_t *b, char *err, size_t errlen);
/** Tell the server the simulation ends (best effort, bounded) and free. */
SPSW_API void spsw_insitu_destroy(spsw_insitu_t *in);

#define SPSW_INSITU_RENDERED 1 /* spsw_insitu_step rendered this step for a frame */
#define SPSW_INSITU_STOPPED 2  /* the server sent STOP: nothing more is rendered */
/**
 * Call once per time step on every rank, with the same step numbers on all
 * ranks (increasing), after the block (halo included) holds step `step`.
 * data: the array of this step (same layout), or NULL for the same pointer
 * (written in place).  Either way the step is a new data generation
 * (spsw_volume_touch): nothing preprocessed for an earlier step is used.
 * The data must not change until the next call.  Renders the block when a
 * frame was scheduled for this step (the first step >= the server's AT_STEP),
 * handles messages and merges without waiting for peers, and never waits on
 * the network longer than stall_ms per send.  Returns 0,
 * SPSW_INSITU_RENDERED, SPSW_INSITU_STOPPED, or a negative error.  A call
 * that rendered returns RENDERED even when STOP arrived during it; STOPPED
 * is sticky and every later call returns it
 * (SPSW_ENET: the server is gone; the simulation may go on without it).
 */
SPSW_API int spsw_insitu_step(spsw_insitu_t *in, uint64_t step, const void *data);
/** Handle messages for up to timeout_ms without a new step (optional, e.g.
 *  while the simulation waits in MPI).  Same returns as spsw_insitu_step. */
SPSW_API int spsw_insitu_poll(spsw_insitu_t *in, int timeout_ms);

typedef struct spsw_insitu_stats {
    uint64_t steps;               /* spsw_insitu_step calls */
    uint64_t frames_rendered;     /* steps rendered for a frame */
    uint64_t frames_missed;       /* frames refused: their step had passed here */
    uint64_t reports_sent, reports_dropped; /* STEP reports (dropped: queue full) */
    double max_call_ms;           /* longest spsw_insitu_step call (rendering included) */
    /* the halo exchange (a halo thinner than the ghost range; 0 otherwise) */
    uint64_t halo_bytes_sent;     /* slab bytes sent to the neighbours (payload) */
    uint64_t halo_bytes_received; /* slab bytes received */
    uint64_t halo_late;           /* frames skipped: a slab of the step did not come in time */
    size_t halo_stage_bytes;      /* the rims' buffers a receiving rank renders its box's edges from */
} spsw_insitu_stats_t;
SPSW_API int spsw_insitu_get_stats(const spsw_insitu_t *in, spsw_insitu_stats_t *st);
SPSW_API spsw_node_t *spsw_insitu_node(spsw_insitu_t *in);

/** Server side.  Call after spsw_server_create with opts.volume NULL and
 *  before spsw_server_start.  lead: how many report periods ahead of the
 *  newest reported step a frame is scheduled (0: default 2); it doubles
 *  (up to 64) after a frame is skipped because a rank had passed its step. */
SPSW_API int spsw_server_insitu_enable(spsw_server_t *s, int lead);

typedef struct spsw_server_step_info {
    uint64_t step;                /* the simulation step the frame shows */
    uint64_t reported_step;       /* newest step all ranks had reported at scheduling */
    int lead;                     /* report periods of lead now in use */
    uint64_t skipped;             /* frames skipped so far (a rank had passed the step) */
    int have_range;               /* vmin/vmax: union of the ranks' latest reports */
    double vmin, vmax;
} spsw_server_step_info_t;

/**
 * In situ: render a frame of the running simulation at the first step >=
 * max(min_step, newest reported step + lead * K) that all ranks reach; all
 * ranks render that same step.  Waits up to opts.frame_timeout_ms for the
 * first reports and for the frame.  Returns 0 (frame in rgba8, info->step),
 * 1 (the simulation ended: a rank said so; no frame), 2 (frame skipped: a
 * rank had already passed the step; the lead was raised; try again), or a
 * negative error as spsw_server_render_frame.  info and st may be NULL.
 */
SPSW_API int spsw_server_render_step(spsw_server_t *s, const spsw_camera_t *cam, const float bg[4],
                                     uint8_t *rgba8, size_t stride, uint64_t min_step,
                                     spsw_server_step_info_t *info, spsw_server_frame_stats_t *st);
/** Union of the ranks' latest reported value ranges (SPSW_ESTATE: none yet). */
SPSW_API int spsw_server_insitu_range(const spsw_server_t *s, double *vmin, double *vmax);

#ifdef __cplusplus
}
#endif
#endif /* SPSW_NET_H */
