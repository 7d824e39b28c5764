/* The spsw wire protocol (docs/PROTOCOL.md): header and message codec.
 * Internal to libspsw-net (symbols spsw__*); pure functions, no sockets. */
#ifndef SPSW_NET_PROTO_H
#define SPSW_NET_PROTO_H

#include <stddef.h>
#include <stdint.h>
#include "spsw.h"

#define SPSW__MAGIC 0x57535053u /* bytes "SPSW" on the wire */
#define SPSW__HDR_SIZE 24
#define SPSW__SENDER_SERVER (-1)
#define SPSW__SENDER_NONE (-2)
#define SPSW__STR_MAX 255

enum spsw__msg_type {
    SPSW__MSG_REGISTER = 1, /* node -> server */
    SPSW__MSG_ASSIGN = 2,   /* server -> node */
    SPSW__MSG_BLOCK = 3,    /* server -> node: a chunk of the node's block */
    SPSW__MSG_READY = 4,    /* node -> server: block complete */
    SPSW__MSG_TF = 5,       /* server -> node */
    SPSW__MSG_FRAME = 6,    /* server -> node: camera and settings */
    SPSW__MSG_IMAGE = 7,    /* node -> node, root -> server: a partial image */
    SPSW__MSG_RENDERED = 8, /* node -> server: own box rendered */
    SPSW__MSG_DONE = 9,     /* node -> server: image passed on */
    SPSW__MSG_ERROR = 10,   /* node -> server */
    SPSW__MSG_STOP = 11,    /* server -> node */
    SPSW__MSG_PING = 12,    /* server -> node */
    /* in situ (docs/PROTOCOL.md "In-situ extension", lib/net/insitu.c) */
    SPSW__MSG_STEP = 13,    /* node -> server: step reached (+ value range) */
    SPSW__MSG_AT_STEP = 14, /* server -> node: render frame <frame> at this step */
    /* a cluster that heals (docs/PROTOCOL.md "Replacing a node") */
    SPSW__MSG_RETARGET = 15, /* server -> node: the node it sends to was replaced: its new endpoint */
    SPSW__MSG_PARTIAL = 16,  /* server -> node (in situ, --allow-partial): a rank is gone, send
                                your own box's image to the server from now on */
    /* data larger than one machine (docs/PROTOCOL.md "LOAD") */
    SPSW__MSG_LOAD = 17,     /* server -> node: read your ghost box from this file */
    /* in situ, halos thinner than the ghost range (docs/PROTOCOL.md "Halo exchange") */
    SPSW__MSG_HALO_PLAN = 18, /* server -> node: the slabs this rank receives and sends */
    SPSW__MSG_HALO = 19,      /* node -> node: one slab of a rendered step */
    /* binary-swap compositing (docs/PROTOCOL.md "Binary swap") */
    SPSW__MSG_SWAP_PLAN = 20,  /* server -> node, after ASSIGN: the node's swap rounds and partners */
    SPSW__MSG_SWAP_IMAGE = 21, /* node -> node (fold, rounds), node -> server (the final piece) */
    SPSW__MSG_TYPE_MAX = 21
};

const char *spsw__msg_name(int type);

typedef struct spsw__hdr {
    uint32_t magic;
    uint16_t version;
    uint16_t type;
    uint32_t frame;
    int32_t sender;
    uint64_t length; /* payload bytes after the header */
} spsw__hdr_t;

/* Why a message was refused (0 = accepted). */
enum spsw__reject {
    SPSW__OK = 0,
    SPSW__R_SHORT,      /* fewer bytes than a header */
    SPSW__R_MAGIC,
    SPSW__R_VERSION,
    SPSW__R_TYPE,
    SPSW__R_OVERSIZE,   /* declared length above the bound */
    SPSW__R_LENGTH,     /* declared length differs from the bytes received */
    SPSW__R_FIELDS      /* payload fields malformed or out of bounds */
};
const char *spsw__reject_name(int r);

void spsw__hdr_write(uint8_t out[SPSW__HDR_SIZE], const spsw__hdr_t *h);
/* Check the header of a received message of n bytes; max_msg bounds the total. */
int spsw__hdr_parse(const void *buf, size_t n, size_t max_msg, spsw__hdr_t *h);

/* ---- byte writer / reader (little endian) ---- */
typedef struct spsw__wbuf {
    uint8_t *p;
    size_t len, cap;
    int fixed;  /* p is caller memory of cap bytes: never grown */
    int err;    /* sticky: SPSW_ENOMEM or SPSW_ERANGE */
    const spsw_allocator_t *alloc;
} spsw__wbuf_t;

void spsw__wbuf_init(spsw__wbuf_t *w, const spsw_allocator_t *a);
void spsw__wbuf_fixed(spsw__wbuf_t *w, void *mem, size_t cap);
void spsw__wbuf_free(spsw__wbuf_t *w);
void spsw__put_bytes(spsw__wbuf_t *w, const void *p, size_t n);
void spsw__put_u8(spsw__wbuf_t *w, uint8_t v);
void spsw__put_u16(spsw__wbuf_t *w, uint16_t v);
void spsw__put_u32(spsw__wbuf_t *w, uint32_t v);
void spsw__put_i32(spsw__wbuf_t *w, int32_t v);
void spsw__put_u64(spsw__wbuf_t *w, uint64_t v);
void spsw__put_f32(spsw__wbuf_t *w, float v);
void spsw__put_f64(spsw__wbuf_t *w, double v);
void spsw__put_str(spsw__wbuf_t *w, const char *s); /* u16 length + bytes, <= SPSW__STR_MAX */
void spsw__put_box(spsw__wbuf_t *w, const spsw_box_t *b);
/* Start a message: header with length 0, patched by spsw__msg_finish. */
void spsw__msg_begin(spsw__wbuf_t *w, int type, uint32_t frame, int32_t sender);
void spsw__msg_finish(spsw__wbuf_t *w);

typedef struct spsw__rbuf {
    const uint8_t *p;
    size_t len, off;
    int err; /* sticky: set when a read runs past the end or a field is bad */
} spsw__rbuf_t;

void spsw__rbuf_init(spsw__rbuf_t *r, const void *p, size_t n);
uint8_t spsw__get_u8(spsw__rbuf_t *r);
uint16_t spsw__get_u16(spsw__rbuf_t *r);
uint32_t spsw__get_u32(spsw__rbuf_t *r);
int32_t spsw__get_i32(spsw__rbuf_t *r);
uint64_t spsw__get_u64(spsw__rbuf_t *r);
float spsw__get_f32(spsw__rbuf_t *r);
double spsw__get_f64(spsw__rbuf_t *r); /* NaN/inf set err */
const uint8_t *spsw__get_bytes(spsw__rbuf_t *r, size_t n);
/* String into out (NUL-terminated); err when longer than cap-1 or SPSW__STR_MAX. */
void spsw__get_str(spsw__rbuf_t *r, char *out, size_t cap);
void spsw__get_box(spsw__rbuf_t *r, spsw_box_t *b);
size_t spsw__remaining(const spsw__rbuf_t *r);

/* Copy n floats little-endian <-> host. */
void spsw__floats_to_le(uint8_t *dst, const float *src, size_t n);
void spsw__floats_from_le(float *dst, const uint8_t *src, size_t n);

/* ---- messages ---- */
typedef struct spsw__msg_register {
    uint32_t pid;
    char host[64];
    char endpoint[SPSW__STR_MAX + 1];
    uint32_t flags; /* 0 (file mode) or SPSW__REG_INSITU */
    /* SPSW__REG_INSITU: the block the node already holds */
    spsw_box_t owned;      /* the box it owns */
    spsw_box_t array;      /* the global index range of its array (halo included) */
    int32_t domain[3];
    double spacing[3];
    uint8_t dtype;
    int32_t user_rank; /* with SPSW__REG_RANK, else -1 */
} spsw__msg_register_t;
#define SPSW__REG_INSITU 1u
#define SPSW__REG_RANK 4u /* an i32 user_rank (>= 0) follows the other fields */

#define SPSW__MAX_MERGES 64
typedef struct spsw__merge {
    int32_t kdnode;  /* internal kd node merged here (its front[] entry decides) */
    int32_t child;   /* its child[1]: the subtree whose image arrives */
    int32_t from;    /* node index that sends that image */
} spsw__merge_t;

typedef struct spsw__msg_assign {
    int32_t index, nnodes;
    int32_t domain[3];
    double spacing[3];
    spsw_box_t owned, ghost;
    uint8_t dtype;          /* spsw_dtype_t of the block that follows; 0: in situ, no block */
    uint64_t block_bytes;   /* bytes of the ghost box, packed */
    int32_t kdnodes;        /* nodes in the kd tree (front[] length of FRAME) */
    int32_t leaf;           /* this box's kd leaf */
    int32_t target;         /* node index to send the subtree image to, -1 = server */
    int32_t target_kdnode;  /* kd node the sent image represents */
    char target_endpoint[SPSW__STR_MAX + 1];
    uint32_t nmerge;
    spsw__merge_t merge[SPSW__MAX_MERGES];
    uint64_t session;       /* this start-up's token: every IMAGE carries it (never 0) */
    spsw_box_t target_box;  /* the box of subtree target_kdnode (contains owned): the node
                               accumulates its image over that box's footprint, in place */
} spsw__msg_assign_t;

typedef struct spsw__msg_tf {
    uint32_t serial;
    int32_t entries;
    double vmin, vmax, g_lo, g_hi;
    const uint8_t *table_le; /* entries*4 f32 LE, points into the message */
} spsw__msg_tf_t;

#define SPSW__MAX_KDNODES 8192
typedef struct spsw__msg_frame {
    uint32_t tf_serial;
    spsw_camera_t cam;
    float ert;
    uint8_t mode;          /* spsw_mode_t (version 3) */
    uint8_t has_crop;      /* crop box and clip planes (version 3) */
    spsw_box_t crop;
    uint8_t nclip;
    double clip[SPSW_MAX_CLIP_PLANES][4];
    uint8_t method;        /* spsw_method_t: shear-warp or ray casting (version 3) */
    float step;            /* ray casting: step in voxels, [0.01, 16] */
    uint8_t supersample;   /* shear-warp: S, 1..SPSW_MAX_SUPERSAMPLE (version 4) */
    uint8_t compositing;   /* SPSW_COMPOSITING_TREE or _SWAP (version 5; never AUTO on the wire) */
    spsw_shading_t shading;
    int32_t kdnodes;
    const uint8_t *front; /* kdnodes bytes (0/1; leaves 0), points into the message */
} spsw__msg_frame_t;

typedef struct spsw__msg_image {
    int32_t kdnode;
    spsw_rect_t rect;
    uint64_t token;           /* the session of the ASSIGN the sender got */
    const uint8_t *enc;       /* the sparse encoding of the w x h pixels (spsw_plane_encode_sparse),
                                 checked, points into the message */
    size_t enc_len;
} spsw__msg_image_t;

/* SWAP_PLAN, server -> node, after ASSIGN (docs/PROTOCOL.md "Binary
 * swap"): the node's part of spsw_partition_swap_schedule.  u64 session
 * (nonzero, the ASSIGN's), i32 fold_to, i32 fold_from, i32 fold_kdnode
 * (-1 or a node index / kd node; fold_to and fold_from not both >= 0,
 * fold_kdnode >= 0 exactly when one is), box whole (the root subtree's box:
 * every node renders over its footprint), str fold_endpoint (fold_to's
 * inbox; empty unless fold_to >= 0), u32 nrounds (0 ..
 * SPSW__SWAP_MAX_ROUNDS; 0 when fold_to >= 0), then per round: i32 kdnode,
 * i32 partner, u8 keep (0/1), str endpoint.  The receiver checks indices
 * and the box against its own ASSIGN. */
typedef struct spsw_net_limits spsw_net_limits_t;
#define SPSW__SWAP_MAX_ROUNDS 16
typedef struct spsw__swap_round {
    int32_t kdnode, partner;
    uint8_t keep;
    char endpoint[SPSW__STR_MAX + 1];
} spsw__swap_round_t;
typedef struct spsw__msg_swap_plan {
    uint64_t session;
    int32_t fold_to, fold_from, fold_kdnode;
    spsw_box_t whole;
    char fold_endpoint[SPSW__STR_MAX + 1];
    uint32_t nrounds;
    spsw__swap_round_t round[SPSW__SWAP_MAX_ROUNDS];
} spsw__msg_swap_plan_t;
void spsw__enc_swap_plan(spsw__wbuf_t *w, const spsw__msg_swap_plan_t *m);
int spsw__dec_swap_plan(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_swap_plan_t *m);

/* SWAP_IMAGE (frame = the frame, sender = the node index): i32 stage
 * (SPSW__SWAP_FOLD: the folded leaf's whole image; 0 .. nrounds-1: the half
 * given away in that round; SPSW__SWAP_PIECE: the final piece, to the
 * server), then as IMAGE: rect, u64 token, the sparse encoding.  Decoded
 * into spsw__msg_image_t with kdnode holding the stage. */
#define SPSW__SWAP_FOLD (-1)
#define SPSW__SWAP_PIECE 1000
void spsw__enc_swap_image(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t stage, uint64_t token,
                          const spsw_plane_t *p);
/* The same bytes, reading only p's pixels inside `active` (every other one
 * must be transparent; NULL: all of p; spsw_plane_encode_sparse_active). */
void spsw__enc_swap_image_act(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t stage, uint64_t token,
                              const spsw_plane_t *p, const spsw_rect_t *active);
int spsw__dec_swap_image(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_image_t *m);

/* Encoders append a whole message (header included) to w. */
void spsw__enc_register(spsw__wbuf_t *w, const spsw__msg_register_t *m);
void spsw__enc_assign(spsw__wbuf_t *w, const spsw__msg_assign_t *m);
void spsw__enc_tf(spsw__wbuf_t *w, uint32_t serial, const spsw_tf_info_t *tf);
void spsw__enc_frame(spsw__wbuf_t *w, uint32_t frame, const spsw__msg_frame_t *m);
/* Bytes of an IMAGE message for a plane of this rect. */
/* The largest IMAGE message of a rect (header + fields + sparse bound). */
int spsw__image_msg_size(const spsw_rect_t *r, size_t *out);
void spsw__enc_image(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode,
                     const spsw_plane_t *p);
/* The same with the session token (what nodes and the server accept). */
void spsw__enc_image_tok(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode, uint64_t token,
                        const spsw_plane_t *p);
/* The same bytes, reading only p's pixels inside `active` (as above). */
void spsw__enc_image_act(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t kdnode, uint64_t token,
                         const spsw_plane_t *p, const spsw_rect_t *active);
void spsw__enc_simple(spsw__wbuf_t *w, int type, uint32_t frame, int32_t sender);
void spsw__enc_done(spsw__wbuf_t *w, uint32_t frame, int32_t sender, double render_ms,
                    double merge_ms);
void spsw__enc_error(spsw__wbuf_t *w, uint32_t frame, int32_t sender, int32_t code, const char *msg);

/* In situ (docs/INSITU.md).  STEP, rank -> server, 40 bytes: u64 step, u32
 * every, u32 flags, f64 t_ms (the rank's monotonic clock when it reached the
 * step), f64 vmin, f64 vmax.  AT_STEP, server -> rank, 8 bytes: u64 step at
 * which to render the FRAME that follows (frame field != 0). */
enum {
    SPSW__STEPF_RANGE = 1u,    /* vmin/vmax valid */
    SPSW__STEPF_RENDERED = 2u, /* rendering frame <hdr.frame> at this step */
    SPSW__STEPF_MISSED = 4u,   /* frame <hdr.frame> refused: its step passed here */
    SPSW__STEPF_END = 8u,      /* the simulation ends */
    SPSW__STEPF_ALL = 15u
};
typedef struct spsw__msg_step {
    uint64_t step;
    uint32_t every, flags;
    double t_ms, vmin, vmax;
} spsw__msg_step_t;
void spsw__enc_step(spsw__wbuf_t *w, uint32_t frame, int32_t sender, const spsw__msg_step_t *m);
/* every >= 1, only known flags, finite values, vmin <= vmax when RANGE. */
int spsw__dec_step(const uint8_t *pl, size_t n, spsw__msg_step_t *m);
void spsw__enc_at_step(spsw__wbuf_t *w, uint32_t frame, uint64_t step);
int spsw__dec_at_step(const uint8_t *pl, size_t n, uint64_t *step);

typedef struct spsw_net_limits spsw_net_limits_t;
/* RETARGET, server -> node (docs/PROTOCOL.md "Replacing a node"): the node
 * this one sends its subtree's image to was replaced and listens at a new
 * endpoint.  i32 target (0 .. max_nodes-1), i32 target_kdnode (1 ..
 * SPSW__MAX_KDNODES-1: never the root, whose image goes to the server),
 * str endpoint (tcp://, ipc:// or inproc://), u64 session (nonzero, the
 * ASSIGN's).  The receiver also checks target and target_kdnode against
 * its own ASSIGN: the schedule never changes, only the address. */
typedef struct spsw__msg_retarget {
    int32_t target, target_kdnode;
    char endpoint[SPSW__STR_MAX + 1];
    uint64_t session;
} spsw__msg_retarget_t;
void spsw__enc_retarget(spsw__wbuf_t *w, uint32_t frame, const spsw__msg_retarget_t *m);
int spsw__dec_retarget(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_retarget_t *m);

/* PARTIAL, server -> node: u64 session (nonzero, the ASSIGN's), u32 gone
 * (1 .. max_nodes-1: how many ranks are gone, for the log). */
void spsw__enc_partial(spsw__wbuf_t *w, uint32_t frame, uint64_t session, uint32_t gone);
int spsw__dec_partial(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, uint64_t *session, uint32_t *gone);

/* LOAD, server -> node, after ASSIGN instead of the BLOCKs (docs/PROTOCOL.md
 * "LOAD"): the node reads its ghost box from a file itself
 * (spsw_volume_read_region) and answers READY, or ERROR.  u64 session
 * (nonzero, the ASSIGN's), u32 flags (SPSW__LOAD_FALLBACK only: after an
 * ERROR the node stays assigned and takes its block in BLOCKs), raw-file
 * description: i32 dims[3] (all 0, or each 2..65536), u8 dtype (0 with
 * dims 0, else a valid spsw_dtype_t), u8 big_endian (0/1), u64
 * header_bytes (<= 2^48), then u16 length + the path's bytes (1 ..
 * SPSW__PATH_MAX, no NUL).  The node checks what it reads against its
 * ASSIGN (domain, dtype, spacing). */
#define SPSW__LOAD_FALLBACK 1u
#define SPSW__PATH_MAX 4095
typedef struct spsw__msg_load {
    uint64_t session;
    uint32_t flags;
    int32_t dims[3];
    uint8_t dtype, big_endian;
    uint64_t header_bytes;
    char path[SPSW__PATH_MAX + 1];
} spsw__msg_load_t;
void spsw__enc_load(spsw__wbuf_t *w, const spsw__msg_load_t *m);
int spsw__dec_load(const uint8_t *pl, size_t n, spsw__msg_load_t *m);

/* HALO_PLAN, server -> node, after ASSIGN (docs/PROTOCOL.md "Halo
 * exchange"): the rank's part of spsw_halo_schedule.  u64 session (nonzero,
 * the ASSIGN's), u32 npeer (1 .. SPSW__HALO_MAX_PEERS), then per peer: i32
 * index (0 .. max_nodes-1, no repeats), i32 user_rank (-1: none), str
 * endpoint (tcp/ipc/inproc); u32 nrecv, then nrecv x {box, i32 from}; u32
 * nsend, then nsend x {box, i32 to} (each 0 .. SPSW__HALO_MAX_SLABS, not
 * both 0; from/to name a peer of the table; boxes non-empty, 0 <= lo < hi
 * <= 2^30).  The receiver checks the boxes against its own ASSIGN. */
#define SPSW__HALO_MAX_PEERS 64
#define SPSW__HALO_MAX_SLABS 256
typedef struct spsw__halo_peer {
    int32_t index, user_rank;
    char endpoint[SPSW__STR_MAX + 1];
} spsw__halo_peer_t;
typedef struct spsw__halo_ent {
    spsw_box_t box;
    int32_t peer; /* node index: the sender (recv) or the receiver (send) */
} spsw__halo_ent_t;
typedef struct spsw__msg_halo_plan {
    uint64_t session;
    uint32_t npeer, nrecv, nsend;
    spsw__halo_peer_t peer[SPSW__HALO_MAX_PEERS];
    spsw__halo_ent_t recv[SPSW__HALO_MAX_SLABS], send[SPSW__HALO_MAX_SLABS];
} spsw__msg_halo_plan_t;
void spsw__enc_halo_plan(spsw__wbuf_t *w, const spsw__msg_halo_plan_t *m);
int spsw__dec_halo_plan(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_halo_plan_t *m);

/* HALO, node -> node (frame = the frame it is rendered for, sender = the
 * owner's node index): u64 session (nonzero), u64 step, box (non-empty,
 * 0 <= lo < hi <= 2^30), u8 dtype (a valid spsw_dtype_t), then the box's
 * voxels packed x fastest: exactly voxels x dtype size bytes. */
typedef struct spsw__msg_halo {
    uint64_t session, step;
    spsw_box_t box;
    uint8_t dtype;
    const uint8_t *data; /* decoded: into the payload */
    size_t len;
} spsw__msg_halo_t;
void spsw__enc_halo(spsw__wbuf_t *w, uint32_t frame, int32_t sender, const spsw__msg_halo_t *m);
int spsw__dec_halo(const uint8_t *pl, size_t n, spsw__msg_halo_t *m);

/* Decoders take the payload (after the header); return 0 or SPSW__R_FIELDS. */
int spsw__dec_register(const uint8_t *pl, size_t n, spsw__msg_register_t *m);
int spsw__dec_assign(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_assign_t *m);
int spsw__dec_block(const uint8_t *pl, size_t n, uint64_t *offset, uint64_t *total,
                    const uint8_t **data, size_t *len);
int spsw__dec_tf(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_tf_t *m);
int spsw__dec_frame(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_frame_t *m);
int spsw__dec_image(const uint8_t *pl, size_t n, const spsw_net_limits_t *lim, spsw__msg_image_t *m);
int spsw__dec_done(const uint8_t *pl, size_t n, double *render_ms, double *merge_ms);
int spsw__dec_error(const uint8_t *pl, size_t n, int32_t *code, char *msg, size_t cap);
int spsw__dec_empty(const uint8_t *pl, size_t n);

#endif
