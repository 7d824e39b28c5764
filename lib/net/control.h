/* The control channel's messages (docs/PROTOCOL.md "Control channel"):
 * codecs, pure functions, no sockets.  Internal to libspsw-net. */
#ifndef SPSW_NET_CONTROL_H
#define SPSW_NET_CONTROL_H

#include <stddef.h>
#include <stdint.h>
#include "proto.h"
#include "spsw_control.h"

/* Message types 22..25 (the header of proto.h; the header's frame field is
 * the client's request id, echoed in the answer). */
enum {
    SPSW__MSG_CTL_SET = 22,   /* viewer -> program: settings for the next frame */
    SPSW__MSG_CTL_GET = 23,   /* viewer -> program: the newest frame, please */
    SPSW__MSG_CTL_FRAME = 24, /* program -> viewer: a frame (or none newer) */
    SPSW__MSG_CTL_REPLY = 25, /* program -> viewer: SET accepted / any request refused */
    SPSW__MSG_CTL_FIRST = 22,
    SPSW__MSG_CTL_LAST = 25
};
/* Largest GET wait the program honours, ms. */
#define SPSW__CTL_MAX_WAIT_MS 60000
/* Fixed bytes of a FRAME payload before the pixels. */
#define SPSW__CTL_FRAME_FIXED (8 + 8 + 8 + 4 + 4 + 5 * 8 + 2 * 8 + (16 * 8 + 1 + 8 + 8 + 4 + 4) + 4 + 4)

const char *spsw__ctl_msg_name(int type);

/* The header check of a control message: as spsw__hdr_parse, but the only
 * types are 22..25. */
int spsw__ctl_hdr_parse(const void *buf, size_t n, size_t max_msg, spsw__hdr_t *h);
/* The largest SET for a TF bound. */
size_t spsw__ctl_set_max_bytes(int max_tf_entries);

/* SET: u32 flags (SPSW_CONTROL_ALL bits), u32 serial; CAMERA: 16 f64 view,
 * u8 projection, f64 fov_deg, f64 ortho_height, i32 width, i32 height;
 * MODE: u8 mode; TF: u32 entries, f64 vmin, f64 vmax, entries x 4 f32.
 * Nothing after.  The decoder validates every field and says why not
 * (why: a sentence); table receives entries x 4 floats (cap max_tf*4). */
void spsw__ctl_enc_set(spsw__wbuf_t *w, uint32_t id, const spsw_control_request_t *r);
int spsw__ctl_dec_set(const uint8_t *pl, size_t n, int max_side, int max_tf, spsw_control_request_t *r,
                      float *table, char *why, size_t cap);
/* GET: u64 have (the newest frame the viewer holds, 0: none), u32 wait_ms (<= 60000). */
void spsw__ctl_enc_get(spsw__wbuf_t *w, uint32_t id, uint64_t have, uint32_t wait_ms);
int spsw__ctl_dec_get(const uint8_t *pl, size_t n, uint64_t *have, uint32_t *wait_ms);
/* FRAME: u64 frame, u64 step, f64 sim_time, u32 serial, u32 insitu (0/1),
 * f64 total/nodes/render/merge/warp ms, f64 vmin, f64 vmax, the camera
 * (as in SET; all zero before a frame), i32 width, i32 height, then width
 * x height x 4 bytes RGBA8.  width = height = 0:
 * no frame newer than the GET's `have` (the numbers are then those of the
 * newest, or 0). */
void spsw__ctl_enc_frame(spsw__wbuf_t *w, uint32_t id, const spsw_control_meta_t *m, const uint8_t *px);
int spsw__ctl_dec_frame(const uint8_t *pl, size_t n, int max_side, spsw_control_meta_t *m, const uint8_t **px);
/* REPLY: i32 code (0 accepted, else a negative SPSW_E*), u32 serial (the
 * SET's, 0 for other requests), str message (<= 255 bytes). */
void spsw__ctl_enc_reply(spsw__wbuf_t *w, uint32_t id, int32_t code, uint32_t serial, const char *msg);
int spsw__ctl_dec_reply(const uint8_t *pl, size_t n, int32_t *code, uint32_t *serial, char *msg, size_t cap);

#endif
