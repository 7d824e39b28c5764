/* Hooks of the in-situ layer (lib/net/insitu.c) into the server and node
 * objects of libspsw-net.  Internal (symbols spsw__*); see docs/INSITU.md. */
#ifndef SPSW_NET_INSITU_H
#define SPSW_NET_INSITU_H

#include "net.h"

/* ---- node ---- */
typedef struct spsw__node_hooks {
    void *user;
    /* A server message of a type node.c does not handle (STEP, AT_STEP):
     * return 1 when consumed, 0 to let node.c drop it. */
    int (*rx)(void *user, const spsw__rx_t *rx);
    /* A valid FRAME arrived: return 0 to render it now, 1 to hold it (render
     * later with spsw__node_render_held), or a negative SPSW_E* code to fail
     * the frame with the message written to msg. */
    int (*gate)(void *user, uint32_t frame, char *msg, size_t cap);
    /* A peer message of a type node.c does not handle (HALO): taken or
     * dropped by the hook; 0, or a negative status that stops the node. */
    int (*peer)(void *user, const spsw__rx_t *rx, const char *from);
} spsw__node_hooks_t;

void spsw__node_set_hooks(spsw_node_t *n, const spsw__node_hooks_t *h);
/* Deadline of one send to the server or the parent (default 2000 ms). */
void spsw__node_set_send_timeout(spsw_node_t *n, int ms);
/* Absolute cap (spsw__now_ms clock) on every send deadline; 0 removes it. */
void spsw__node_set_send_until(spsw_node_t *n, double until_ms);
/* 1 and *frame when a frame is held. */
int spsw__node_held(const spsw_node_t *n, uint32_t *frame);
/* Render the held frame now (no-op when none is held). */
int spsw__node_render_held(spsw_node_t *n);
/* Fail the held frame (an ERROR with code and msg goes to the server). */
void spsw__node_fail_held(spsw_node_t *n, int code, const char *msg);
/* 1 once the node has its assignment and is ready for frames. */
int spsw__node_ready(const spsw_node_t *n);
/* Send a message to the server within the send timeout. */
int spsw__node_send_server(spsw_node_t *n, const void *buf, size_t len);
spsw__net_t *spsw__node_net(spsw_node_t *n);

/* ---- server ---- */
typedef struct spsw__server_hooks {
    void *user;
    /* A message from registered node i (sender checked) of a type the server
     * does not handle: 1 consumed, 0 let server.c drop it.  Called at start-up,
     * during frames (before the stale-frame check) and in spsw_server_poll. */
    int (*rx)(void *user, int node, const spsw__rx_t *rx);
    /* Frame `frame` is about to go out (before TF and FRAME): may send to the
     * nodes; a negative return fails the frame. */
    int (*pre_frame)(void *user, uint32_t frame);
    /* spsw_server_destroy: free user. */
    void (*destroy)(void *user);
} spsw__server_hooks_t;

void spsw__server_set_hooks(spsw_server_t *s, const spsw__server_hooks_t *h);
int spsw__server_send_node(spsw_server_t *s, int i, const void *buf, size_t len, double deadline_ms);
int spsw__server_nnodes(const spsw_server_t *s);
const spsw_allocator_t *spsw__server_alloc(const spsw_server_t *s);
/* The session token of the server's start-up (0 before it). */
uint64_t spsw__server_session(const spsw_server_t *s);
void *spsw__server_hook_user(const spsw_server_t *s);
int spsw__server_frame_timeout(const spsw_server_t *s);
int spsw__server_started(const spsw_server_t *s);
/* 0 when node i's slot is vacant (its rank is gone: --allow-partial). */
int spsw__server_node_live(const spsw_server_t *s, int i);
spsw__net_t *spsw__server_net(spsw_server_t *s);

/* ---- the halo exchange (lib/net/halo_net.c) ---- */
/* Server, start-up of declared boxes: after the partition, refuse a thin
 * halo unless the server schedules steps (in-situ enabled: the ranks
 * exchange); after the ASSIGNs, send each rank involved its HALO_PLAN.
 * 0 or a status (message set). */
int spsw__srv_halo_check(spsw_server_t *s);
int spsw__srv_halo_send(spsw_server_t *s, double deadline);
/* Node: the exchange state of an in-situ rank (NULL: none). */
typedef struct spsw__halo spsw__halo_t;
/* HALO_PLAN: set *h up (sockets to the ranks it sends to; buffers; the
 * staging volume the node renders from when it receives).  array is the
 * rank's own array.  0, or < 0: the node fails. */
int spsw__halo_on_plan(spsw__halo_t **h, spsw_node_t *n, const spsw_volume_t *array, const spsw__rx_t *rx);
/* A HALO from a peer: stored (tagged with its frame and step) or dropped. */
int spsw__halo_on_msg(spsw__halo_t *h, spsw_node_t *n, const spsw__rx_t *rx, const char *from);
/* Before rendering the current frame at `step`: send this rank's slabs,
 * wait until `until` (spsw__now_ms clock) for the missing ones of this
 * frame and step, stage them.  0, or < 0 with msg (the frame is skipped). */
int spsw__halo_exchange(spsw__halo_t *h, spsw_node_t *n, uint64_t step, double until, char *msg, size_t cap);
/* Render the node's box of the frame in n->f into acc: its pieces in the
 * view's order, the interior from the array, the rims from their volumes. */
int spsw__halo_render(spsw__halo_t *h, spsw_node_t *n, int ray, spsw_plane_t *acc);
void spsw__halo_destroy(spsw__halo_t *h, spsw_node_t *n);
void spsw__halo_stats(const spsw__halo_t *h, uint64_t *sent, uint64_t *recv, size_t *stage);
/* "rank 3 (node 2, tcp://...)" for a peer of the plan. */
const char *spsw__halo_peer_name(const spsw__halo_t *h, int index, char *buf, size_t cap);

#endif
