/* The spsw server's frames: FRAME (and the transfer function when it
 * changed) to every node, RENDERED/DONE/IMAGE/ERROR back, blame when a
 * frame misses its deadline, the warp of the root's image. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server_internal.h"


static int cpu_warp(void *user, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                    uint8_t *rgba8, int w, int h, size_t stride)
{
    (void)user;
    return spsw_warp_cpu(f, base, bg, rgba8, w, h, stride);
}
/* s->base over rect r, cleared: 1, or 0 when r is empty (a 1x1
 * transparent plane then, so that every warp accepts it), or SPSW_ENOMEM. */
static int base_fit(spsw_server_t *s, const spsw_rect_t *r)
{
    size_t nf = (size_t)r->w * (size_t)r->h * 4;
    if (nf == 0) { /* nothing visible: a 1x1 transparent plane, so every warp accepts it */
        if (s->base_cap < 4) {
            float *p = spsw__srv_alloc(s, 4 * sizeof(float));
            if (!p) return SPSW_ENOMEM;
            spsw__srv_free(s, s->base.rgba);
            s->base.rgba = p;
            s->base_cap = 4;
        }
        memset(s->base.rgba, 0, 4 * sizeof(float));
        s->base.x = s->base.y = 0;
        s->base.w = s->base.h = 1;
        s->base.stride = 4;
        return 0;
    }
    if (nf > s->base_cap) { /* the old plane first: its pixels are not kept, so no two at once */
        spsw__srv_free(s, s->base.rgba);
        s->base.rgba = NULL;
        s->base_cap = 0;
        s->have_base = 0;
        float *p = spsw__srv_alloc(s, nf * sizeof(float));
        if (!p) return SPSW_ENOMEM;
        s->base.rgba = p;
        s->base_cap = nf;
    }
    s->base.x = r->x;
    s->base.y = r->y;
    s->base.w = r->w;
    s->base.h = r->h;
    s->base.stride = (size_t)r->w * 4;
    spsw_plane_clear(&s->base);
    return 1;
}

/* Take the final IMAGE of the frame into s->base. */
static int take_image(spsw_server_t *s, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_image_t m;
    if (spsw__dec_image(rx->payload, rx->plen, &s->net.lim, &m) != 0 || m.kdnode != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad final IMAGE");
        return 0;
    }
    if (m.token != s->session) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "final IMAGE without this session's token");
        return 0;
    }
    const spsw_rect_t *r = &m.rect;
    const int ray = s->method == SPSW_RAYCAST; /* a screen-space image */
    if (!spsw__rect_in_plane(r, ray ? s->factor.camera.width : s->factor.width,
                             ray ? s->factor.camera.height : s->factor.height)) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "final IMAGE outside the base plane");
        return 0;
    }
    int rc = base_fit(s, r);
    if (rc <= 0) return rc < 0 ? rc : 1; /* (empty: the 1x1 transparent plane) */
    /* into the cleared plane straight from the encoding (checked by the decoder) */
    if (spsw_plane_place_sparse(&s->base, r, m.enc, m.enc_len, s->mode) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "final IMAGE with a bad encoding");
        return 0;
    }
    return 1;
}
/* Binary swap from 4 nodes and 512 x 512 pixels on: there the harness
 * (one core per node) has it at 0.34-0.51x the tree's path to the server
 * (docs/BENCH.md); below, the gain is smaller and swap sends 1.2-2.4x the
 * bytes. */
int spsw__srv_auto_swap(int nnodes, double pixels)
{
    return nnodes >= 4 && pixels >= 512.0 * 512.0;
}

/* Binary swap: node i's final piece of the frame into s->base (over the
 * whole region, cleared when the frame was sent): from a node that ends
 * with a piece, once, exactly the rect its schedule leaves it.  1 taken, 0
 * dropped (counted), < 0 a status. */
static int take_piece(spsw_server_t *s, const spsw__rx_t *rx, int i, const char *from)
{
    spsw__msg_image_t m;
    if (spsw__dec_swap_image(rx->payload, rx->plen, &s->net.lim, &m) != 0 || m.kdnode != SPSW__SWAP_PIECE) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad SWAP_IMAGE piece");
        return 0;
    }
    if (s->session != m.token) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "SWAP_IMAGE without this session's token");
        return 0;
    }
    const spsw_swap_schedule_t *sc = &s->swap[i];
    if (sc->fold_to >= 0 || s->piece_got[i]) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr,
                   s->piece_got[i] ? "a second piece of the frame" : "a node that folds has no piece");
        return 0;
    }
    spsw_rect_t want;
    spsw_swap_region(sc, &s->swap_whole, sc->nrounds, &want);
    if (want.w <= 0 || want.h <= 0) want.w = want.h = 0;
    if (memcmp(&want, &m.rect, sizeof want) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "SWAP_IMAGE piece of another rect than its schedule's");
        return 0;
    }
    /* pieces are disjoint: each lands on the cleared plane as a copy */
    if (want.w > 0 && spsw_plane_place_sparse(&s->base, &m.rect, m.enc, m.enc_len, s->mode) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "SWAP_IMAGE piece with a bad encoding");
        return 0;
    }
    s->piece_got[i] = 1;
    s->npieces++;
    return 1;
}

/* The schedule of a frame: the setting, AUTO resolved by the rule of
 * docs/BENCH.md ("tree vs swap"), SWAP only where the cluster can. */
static int frame_compositing(spsw_server_t *s)
{
    int c = s->compositing;
    if (c == SPSW_COMPOSITING_AUTO) {
        const int ray = s->method == SPSW_RAYCAST;
        const double px = ray ? (double)s->factor.camera.width * s->factor.camera.height
                              : (double)s->factor.width * s->factor.height;
        c = spsw__srv_auto_swap(s->nnodes, px) ? SPSW_COMPOSITING_SWAP : SPSW_COMPOSITING_TREE;
    }
    if (c == SPSW_COMPOSITING_SWAP && (!s->swap_ok || s->gather || s->nnodes < 2)) {
        if (!s->swap_warned && s->compositing == SPSW_COMPOSITING_SWAP && s->nnodes >= 2)
            spsw__log(&s->net, SPSW_LOG_WARN, "binary swap is not available on this cluster (%s): the tree composites",
                      s->gather ? "partial frames" : "no swap plan: a partition without one, or a node lost");
        s->swap_warned = 1;
        c = SPSW_COMPOSITING_TREE;
    }
    return c;
}

/* Binary swap: the whole region of the frame, s->base over it (cleared),
 * no piece yet. */
static int swap_begin(spsw_server_t *s)
{
    spsw_box_t whole;
    int rc = spsw_partition_subtree_box(s->part, 0, &whole);
    spsw_rect_t r = {0, 0, 0, 0};
    if (!rc) rc = s->method == SPSW_RAYCAST ? spsw_raycast_footprint(&s->factor, &whole, &r)
                                            : spsw_box_footprint(&s->factor, &whole, &r);
    if (rc) return rc;
    if (r.w <= 0 || r.h <= 0) r.w = r.h = 0;
    s->swap_whole = r;
    rc = base_fit(s, &r);
    if (rc < 0) return rc;
    memset(s->piece_got, 0, (size_t)s->nnodes);
    s->npieces = 0;
    s->pieces_want = 0;
    for (int i = 0; i < s->nnodes; i++) s->pieces_want += s->swap[i].fold_to < 0;
    return 0;
}

/* Step 1: factor the view, each kd node's front child, and send the frame
 * (the transfer function first when it changed). */
static int frame_send(spsw_server_t *s, const spsw_camera_t *cam, uint32_t fr, double deadline)
{
    const int ss = s->method == SPSW_SHEARWARP ? s->supersample : 1;
    int rc = spsw_factor_compute_supersampled(&s->factor, cam, s->domain, s->spacing, ss);
    if (rc) return spsw__srv_fail(s, rc, "cannot factor the camera: %s", spsw_strerror(rc));
    if (s->factor.width > s->net.lim.max_image_side || s->factor.height > s->net.lim.max_image_side)
        return spsw__srv_fail(s, SPSW_ERANGE, "frame %u: the base plane %dx%d (supersample %d) exceeds the "
                              "limit max_image_side %d", (unsigned)fr, s->factor.width, s->factor.height, ss,
                              s->net.lim.max_image_side);
    for (int k = 0; k < s->kdn; k++) {
        spsw_kdnode_t nd;
        spsw_partition_node(s->part, k, &nd);
        s->front[k] = nd.child[0] >= 0 ? (uint8_t)spsw_partition_front_child(s->part, k, &s->factor) : 0;
    }
    if (s->hk.pre_frame) { /* in situ: AT_STEP */
        rc = s->hk.pre_frame(s->hk.user, fr);
        if (rc) return spsw__srv_fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
    }
    if (s->allow_partial) { /* in situ: a rank gone, the others go on */
        rc = spsw__srv_partial_begin(s, fr, deadline);
        if (rc) return rc;
    }
    s->frame_comp = frame_compositing(s);
    if (s->frame_comp == SPSW_COMPOSITING_SWAP && (rc = swap_begin(s)) != 0)
        return spsw__srv_fail(s, rc, "frame %u: cannot set up the binary swap: %s", (unsigned)fr, spsw_strerror(rc));
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    if (s->tf_sent != s->tf_serial) {
        spsw__enc_tf(&w, s->tf_serial, &s->tf);
        for (int i = 0; i < s->nnodes && !w.err; i++) {
            if (s->gather && s->nodes[i].vacant) continue;
            rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
            if (rc) {
                spsw__wbuf_free(&w);
                return spsw__srv_fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
            }
        }
        s->tf_sent = s->tf_serial;
        w.len = 0;
    }
    spsw__msg_frame_t fm;
    memset(&fm, 0, sizeof fm);
    fm.tf_serial = s->tf_serial;
    fm.cam = *cam;
    fm.ert = s->ert;
    fm.mode = (uint8_t)s->mode;
    fm.method = (uint8_t)s->method;
    fm.step = s->step;
    fm.supersample = (uint8_t)ss;
    fm.compositing = (uint8_t)s->frame_comp;
    fm.has_crop = (uint8_t)s->has_crop;
    fm.crop = s->crop;
    fm.nclip = (uint8_t)s->nclip;
    memcpy(fm.clip, s->clip, sizeof fm.clip);
    fm.shading = s->shading;
    fm.kdnodes = s->kdn;
    fm.front = s->front;
    spsw__enc_frame(&w, fr, &fm);
    if (w.err) {
        spsw__wbuf_free(&w);
        return spsw__srv_fail(s, w.err, "cannot encode FRAME");
    }
    for (int i = 0; i < s->nnodes; i++) {
        if (s->gather && s->nodes[i].vacant) continue;
        rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
        if (rc) {
            spsw__wbuf_free(&w);
            s->tf_sent = 0; /* resend the tf next time: a node may have missed it */
            return spsw__srv_fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
        }
    }
    spsw__wbuf_free(&w);
    return 0;
}

/* Step 2: what comes back during the frame. */
typedef struct {
    uint32_t fr;
    int ndone, have_img;
    double t_img;
} frame_t;

static int frame_msg(spsw_server_t *s, spsw__rx_t *rx, int i, const char *from, void *ctx)
{
    frame_t *fs = ctx;
    const spsw__hdr_t *h = &rx->hdr;
    if (h->frame != fs->fr) {
        spsw__drop(&s->net, SPSW__DROP_STALE, from, h, NULL);
    } else if (h->type == SPSW__MSG_RENDERED && spsw__dec_empty(rx->payload, rx->plen) == 0) {
        s->nodes[i].rendered_frame = fs->fr;
    } else if (h->type == SPSW__MSG_DONE) {
        double rm, mm;
        if (spsw__dec_done(rx->payload, rx->plen, &rm, &mm) != 0) {
            spsw__drop(&s->net, SPSW__R_FIELDS, from, h, "bad DONE");
        } else if (s->nodes[i].done_frame != fs->fr) {
            s->nodes[i].done_frame = fs->fr;
            s->nodes[i].rendered_frame = fs->fr;
            s->nodes[i].render_ms = rm;
            s->nodes[i].merge_ms = mm;
            fs->ndone++;
        }
    } else if (h->type == SPSW__MSG_IMAGE && s->gather) {
        int t = spsw__srv_partial_image(s, rx, i, from);
        if (t < 0) return spsw__srv_fail(s, t, "frame %u: out of memory for a partial image", (unsigned)fs->fr);
        if (t > 0) fs->t_img = spsw__now_ms();
    } else if (h->type == SPSW__MSG_SWAP_IMAGE && s->frame_comp == SPSW_COMPOSITING_SWAP) {
        int t = take_piece(s, rx, i, from);
        if (t < 0) return spsw__srv_fail(s, t, "frame %u: taking a piece failed", (unsigned)fs->fr);
        if (t > 0 && s->npieces == s->pieces_want) fs->t_img = spsw__now_ms();
    } else if (h->type == SPSW__MSG_IMAGE && s->frame_comp == SPSW_COMPOSITING_SWAP) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, h, "an IMAGE during a binary-swap frame");
    } else if (h->type == SPSW__MSG_IMAGE && s->nodes[i].target == -1 && !fs->have_img) {
        int t = take_image(s, rx, from);
        if (t < 0) return spsw__srv_fail(s, t, "frame %u: out of memory for the base plane", (unsigned)fs->fr);
        if (t > 0) {
            fs->have_img = 1;
            fs->t_img = spsw__now_ms();
        }
    } else if (h->type == SPSW__MSG_ERROR) {
        int32_t code;
        char msg[SPSW__STR_MAX + 1];
        if (spsw__dec_error(rx->payload, rx->plen, &code, msg, sizeof msg) == 0) {
            char nm[400];
            spsw__srv_node_name(s, i, nm, sizeof nm);
            return spsw__srv_fail(s, SPSW_ENODE, "frame %u failed: %s: %s (%s)", (unsigned)fs->fr, nm, msg,
                                  spsw_errname(code));
        }
        spsw__drop(&s->net, SPSW__R_FIELDS, from, h, "bad ERROR");
    } else {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, h, "during a frame");
    }
    return 0;
}

static int frame_complete(spsw_server_t *s, void *ctx)
{
    const frame_t *fs = ctx;
    if (s->gather) return spsw__srv_partial_complete(s, fs->ndone);
    if (s->frame_comp == SPSW_COMPOSITING_SWAP) return s->npieces == s->pieces_want && fs->ndone == s->nnodes;
    return fs->have_img && fs->ndone == s->nnodes;
}

/* Step 3 (deadline passed): blame the nodes that did not render; else the
 * nodes that did not finish although every image they wait for was passed on. */
static int frame_blame(spsw_server_t *s, uint32_t fr)
{
    char list[900] = "";
    size_t k = 0;
    int nblame = 0;
    for (int pass = 0; pass < 2 && nblame == 0; pass++) {
        for (int i = 0; i < s->nnodes; i++) {
            snode_t *nd = &s->nodes[i];
            if (s->gather && nd->vacant) continue;
            int bad = pass == 0 ? nd->rendered_frame != fr : nd->done_frame != fr;
            if (!bad) continue;
            char nm[400];
            spsw__srv_node_name(s, i, nm, sizeof nm);
            int wr = snprintf(list + k, sizeof list - k, "%s%s", nblame ? ", " : "", nm);
            if (wr > 0 && (size_t)wr < sizeof list - k) k += (size_t)wr;
            nblame++;
        }
    }
    if (nblame == 0)
        snprintf(list, sizeof list, "%s", s->frame_comp == SPSW_COMPOSITING_SWAP ? "the nodes (a swap piece missing)"
                                                                             : "the root node (final image missing)");
    return spsw__srv_fail(s, SPSW_ETIMEOUT, "frame %u failed: no answer within %d ms from %s", (unsigned)fr,
                          s->frame_timeout_ms, list);
}

static void frame_stats(const spsw_server_t *s, const frame_t *fs, double t0, double t1, double t2,
                        spsw_server_frame_stats_t *st)
{
    memset(st, 0, sizeof *st);
    st->frame = fs->fr;
    st->total_ms = t2 - t0;
    st->nodes_ms = fs->t_img - t0;
    st->warp_ms = t2 - t1;
    for (int i = 0; i < s->nnodes; i++) {
        if (s->nodes[i].render_ms > st->render_max_ms) st->render_max_ms = s->nodes[i].render_ms;
        if (s->nodes[i].merge_ms > st->merge_max_ms) st->merge_max_ms = s->nodes[i].merge_ms;
    }
    st->base_width = s->factor.width;
    st->base_height = s->factor.height;
    st->final_rect.x = s->base.x;
    st->final_rect.y = s->base.y;
    st->final_rect.w = s->base.w;
    st->final_rect.h = s->base.h;
}

SPSW_API int spsw_server_render_frame(spsw_server_t *s, const spsw_camera_t *cam, const float bg[4],
                                      uint8_t *rgba8, size_t stride, spsw_server_frame_stats_t *st)
{
    if (!s || !cam || !rgba8) return SPSW_EINVAL;
    if (!s->started) return spsw__srv_fail(s, SPSW_ESTATE, "server not started");
    if (s->stopped) return spsw__srv_fail(s, SPSW_ESTATE, "server stopped");
    if (!s->tf_table) return spsw__srv_fail(s, SPSW_ESTATE, "no transfer function set");
    if (cam->width < 1 || cam->height < 1 || cam->width > s->net.lim.max_image_side ||
        cam->height > s->net.lim.max_image_side)
        return spsw__srv_fail(s, SPSW_ERANGE, "image size %dx%d outside 1..%d", cam->width, cam->height,
                              s->net.lim.max_image_side);
    if (stride < (size_t)cam->width * 4) return SPSW_EINVAL;
    const double t0 = spsw__now_ms();
    s->have_base = 0;
    frame_t fs = {++s->frame, 0, 0, 0};
    const double deadline = t0 + s->frame_timeout_ms;
    int rc = frame_send(s, cam, fs.fr, deadline);
    if (rc) return rc;
    const spsw__srv_phase_t ph = {"during a frame", NULL, frame_msg, frame_complete, &fs};
    rc = spsw__srv_pump(s, deadline, &ph);
    if (rc < 0) return rc;
    if (rc == 0) return frame_blame(s, fs.fr);
    if (s->gather && (rc = spsw__srv_partial_finish(s)) != 0)
        return spsw__srv_fail(s, rc, "frame %u: compositing the partial images failed: %s", (unsigned)fs.fr,
                              spsw_strerror(rc));
    const double t1 = spsw__now_ms();
    /* a projection's (value, samples) base plane becomes RGBA for the warp */
    if (s->mode != SPSW_MODE_COMPOSITE) spsw_plane_project_finish(&s->base, s->mode, s->tf_obj);
    static const float black[4] = {0, 0, 0, 1};
    if (!bg) bg = black;
    if (s->method == SPSW_RAYCAST) { /* the screen image: no warp */
        rc = spsw_plane_to_rgba8(&s->base, bg, rgba8, cam->width, cam->height, stride);
    } else {
        spsw_warp_fn wf = s->warp ? s->warp : cpu_warp;
        rc = wf(s->warp ? s->warp_user : NULL, &s->factor, &s->base, bg, rgba8, cam->width, cam->height, stride);
    }
    if (rc) return spsw__srv_fail(s, rc, "frame %u: warp failed: %s", (unsigned)fs.fr, spsw_strerror(rc));
    s->have_base = 1;
    s->last_comp = s->frame_comp;
    if (st) frame_stats(s, &fs, t0, t1, spsw__now_ms(), st);
    return 0;
}

/* Between frames: late answers of earlier frames are stale, anything else
 * unexpected (in-situ STEPs are taken by the hooks in the receive loop). */
static int between_msg(spsw_server_t *s, spsw__rx_t *rx, int i, const char *from, void *ctx)
{
    (void)i;
    (void)ctx;
    if (rx->hdr.frame != 0 && rx->hdr.frame <= s->frame)
        spsw__drop(&s->net, SPSW__DROP_STALE, from, &rx->hdr, NULL);
    else
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "between frames");
    return 0;
}

SPSW_API int spsw_server_poll(spsw_server_t *s, int timeout_ms)
{
    if (!s) return SPSW_EINVAL;
    const spsw__srv_phase_t ph = {"between frames", NULL, between_msg, NULL, NULL};
    int rc = spsw__srv_pump(s, spsw__now_ms() + (timeout_ms > 0 ? timeout_ms : 0), &ph);
    return rc < 0 ? rc : 0;
}
