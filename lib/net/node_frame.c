/* The spsw render node's frames: FRAME, render the box, merge the peers'
 * images in the order of the schedule and the view, send the subtree's
 * image on (to the target node, or the final image to the server). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "node_internal.h"

void spsw__nd_plane_release(spsw_node_t *n, spsw_plane_t *p)
{
    n_free(n, p->rgba);
    memset(p, 0, sizeof *p);
}

/* The accumulator over rect r, its memory kept across frames (not cleared:
 * spsw_render_box / spsw_raycast_box clear the whole plane they render into). */
static int acc_fit(spsw_node_t *n, const spsw_rect_t *r)
{
    spsw_plane_t *p = &n->acc;
    const size_t need = r->w > 0 && r->h > 0 ? (size_t)r->w * (size_t)r->h * 4 : 0;
    if (need > n->acc_cap || !p->rgba) {
        n_free(n, p->rgba);
        p->rgba = NULL;
        n->acc_cap = 0;
        if (need) {
            p->rgba = n_alloc(n, need * sizeof(float));
            if (!p->rgba) return SPSW_ENOMEM;
            n->acc_cap = need;
        }
    }
    p->x = r->x;
    p->y = r->y;
    p->w = need ? r->w : 0;
    p->h = need ? r->h : 0;
    p->stride = 4 * (size_t)p->w;
    return 0;
}

int spsw__nd_plane_new(spsw_node_t *n, spsw_plane_t *p, const spsw_rect_t *r)
{
    memset(p, 0, sizeof *p);
    p->x = r->x;
    p->y = r->y;
    if (r->w <= 0 || r->h <= 0) return 0; /* empty */
    size_t nf = (size_t)r->w * (size_t)r->h * 4;
    p->rgba = n_alloc(n, nf * sizeof(float));
    if (!p->rgba) return SPSW_ENOMEM;
    memset(p->rgba, 0, nf * sizeof(float));
    p->w = r->w;
    p->h = r->h;
    p->stride = (size_t)r->w * 4;
    return 0;
}

void spsw__nd_frame_fail(spsw_node_t *n, int code, const char *fmt, ...)
{
    char msg[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    spsw__log(&n->net, SPSW_LOG_ERROR, "frame %u: %s", (unsigned)n->frame, msg);
    spsw__nd_send_error(n, n->frame, code, msg);
    n->busy = 0;
    n->held = 0; /* (acc's memory is kept for the next frame) */
}

/* acc = merge of acc and the sparse image p (in front or behind), straight
 * from its encoding.  acc grows to the union rect only when p reaches past
 * it (acc's pixels copied once); otherwise the merge is in place. */
static int merge_into(spsw_node_t *n, const pend_t *p, int in_front)
{
    spsw_plane_t *acc = &n->acc;
    const spsw_mode_t mode = n->h_mode;
    if (p->rect.w <= 0 || p->rect.h <= 0) return 0;
    spsw_rect_t ra = {acc->x, acc->y, acc->w, acc->h}, u;
    spsw_rect_union(&ra, &p->rect, &u);
    if (acc->w <= 0 || acc->h <= 0 || u.x != acc->x || u.y != acc->y || u.w != acc->w || u.h != acc->h) {
        spsw_plane_t out;
        int rc = spsw__nd_plane_new(n, &out, &u);
        if (!rc && acc->w > 0 && acc->h > 0) rc = spsw_plane_merge_mode(&out, acc, 0, mode); /* an exact copy */
        if (rc) {
            spsw__nd_plane_release(n, &out);
            return rc;
        }
        spsw__nd_plane_release(n, acc);
        *acc = out;
        n->acc_cap = (size_t)out.w * (size_t)out.h * 4;
    }
    /* a projection mode merges (value, samples) by max / min / sum; the
     * active rect grows by the image's active pixels */
    spsw_rect_t ext;
    int rc = spsw_plane_merge_sparse_extent(acc, &p->rect, p->data, p->len, in_front, mode, &ext);
    if (!rc) spsw_rect_union(&n->acc_act, &ext, &n->acc_act);
    return rc;
}

/* Merge pending images in schedule order; pass the result on when complete. */
static void progress(spsw_node_t *n)
{
    if (!n->busy || n->held) return; /* a held frame merges once rendered */
    while (n->step < n->as.nmerge) {
        pend_t *p = &n->pend[n->step];
        if (!p->valid || p->frame != n->frame) return;
        p->valid = 0;
        /* images live in the base plane, or on the screen when ray casting */
        const int pw = n->h_method == SPSW_RAYCAST ? n->f.camera.width : n->f.width;
        const int ph = n->h_method == SPSW_RAYCAST ? n->f.camera.height : n->f.height;
        if (!spsw__rect_in_plane(&p->rect, pw, ph)) {
            spsw__log(&n->net, SPSW_LOG_WARN, "dropped image of node %d for frame %u: outside the base plane",
                      n->as.merge[n->step].from, (unsigned)p->frame);
            n->net.stats.dropped++;
            n->net.stats.dropped_malformed++;
            return;
        }
        int kd = n->as.merge[n->step].kdnode;
        /* Our accumulated image is always the child[0] subtree of kd. */
        int in_front = n->front[kd] == 1;
        int rc = merge_into(n, p, in_front);
        if (rc) {
            spsw__nd_frame_fail(n, rc, "merging the image of node %d failed: %s", n->as.merge[n->step].from,
                       spsw_strerror(rc));
            return;
        }
        n->step++;
    }
    /* complete: send on (from the buffer encoded into) */
    spsw__zbuf_t *z;
    spsw__wbuf_t *w = spsw__nd_image_buf(n, &z);
    spsw__enc_image_act(w, n->frame, n->as.index, n->as.target_kdnode, n->as.session, &n->acc, &n->acc_act);
    if (w->err) {
        spsw__nd_frame_fail(n, w->err, "cannot encode the image");
        return;
    }
    int rc = spsw__nd_send_image(n, n->as.target < 0 ? SPSW__ND_SERVER : SPSW__ND_TARGET, z, w);
    if (rc) {
        if (n->as.target >= 0)
            spsw__nd_frame_fail(n, rc, "cannot send the image to node %d (%s)", n->as.target, n->as.target_endpoint);
        else
            spsw__nd_frame_fail(n, rc, "cannot send the final image");
        return;
    }
    double merge_ms = spsw__now_ms() - n->t_merge0;
    n->w.len = 0;
    spsw__enc_done(&n->w, n->frame, n->as.index, n->t_render_ms, merge_ms);
    if (!n->w.err) spsw__nd_send_srv(n, n->w.p, n->w.len);
    n->busy = 0; /* (acc's memory is kept for the next frame) */
}

/* ---------------------------------------------------------------- binary swap
 * (docs/PROTOCOL.md "Binary swap", the MPI version in examples/mpi/):
 * acc covers the whole region; the fold's image (whole) is merged first,
 * then round r sends the half given away and merges the partner's image of
 * the half kept; the piece left goes to the server. */

/* A rect as the wire carries it: empty ones as w = h = 0 at their corner. */
static spsw_rect_t wire_rect(const spsw_rect_t *r)
{
    spsw_rect_t o = *r;
    if (o.w <= 0 || o.h <= 0) o.w = o.h = 0;
    return o;
}

/* The part r (inside acc) of acc as a plane view. */
static spsw_plane_t acc_view(const spsw_plane_t *acc, const spsw_rect_t *r)
{
    spsw_plane_t v = {r->x, r->y, 0, 0, acc->stride, NULL};
    if (r->w > 0 && r->h > 0) {
        v.w = r->w;
        v.h = r->h;
        v.rgba = acc->rgba + (size_t)(r->y - acc->y) * acc->stride + 4 * (size_t)(r->x - acc->x);
    }
    return v;
}

/* The region held before round r (r = nrounds: the final piece). */
static void swap_region_at(const spsw_node_t *n, int r, spsw_rect_t *out)
{
    spsw_rect_t reg = n->swhole, h;
    for (int i = 0; i < r && i < (int)n->sw.nrounds; i++) {
        spsw_rect_half(&reg, n->sw.round[i].keep, &h);
        reg = h;
    }
    *out = reg;
}

/* Send part r of acc as SWAP_IMAGE of this stage on link k (-1: server). */
static int swap_send(spsw_node_t *n, int k, int32_t stage, const spsw_rect_t *r)
{
    const spsw_plane_t v = acc_view(&n->acc, r);
    spsw__zbuf_t *z;
    spsw__wbuf_t *w = spsw__nd_image_buf(n, &z);
    spsw__enc_swap_image_act(w, n->frame, n->as.index, stage, n->as.session, &v, &n->acc_act);
    if (w->err) return w->err;
    return spsw__nd_send_image(n, k < 0 ? SPSW__ND_SERVER : k, z, w);
}

/* Merge pending image p (expected over rect want) into acc; 1 merged, 0
 * not usable (dropped, counted: the frame waits for a right one), < 0 a
 * status. */
static int swap_merge(spsw_node_t *n, pend_t *p, const spsw_rect_t *want, int in_front, int from)
{
    p->valid = 0;
    const spsw_rect_t w = wire_rect(want);
    if (memcmp(&p->rect, &w, sizeof w) != 0) {
        spsw__log(&n->net, SPSW_LOG_WARN, "dropped swap image of node %d for frame %u: rect %dx%d+%d+%d, "
                  "expected %dx%d+%d+%d", from, (unsigned)p->frame, p->rect.w, p->rect.h, p->rect.x, p->rect.y,
                  w.w, w.h, w.x, w.y);
        n->net.stats.dropped++;
        n->net.stats.dropped_malformed++;
        return 0;
    }
    if (w.w == 0) return 1;
    spsw_rect_t ext;
    int rc = spsw_plane_merge_sparse_extent(&n->acc, &p->rect, p->data, p->len, in_front, n->h_mode, &ext);
    if (!rc) spsw_rect_union(&n->acc_act, &ext, &n->acc_act);
    return rc ? rc : 1;
}

static void swap_progress(spsw_node_t *n)
{
    if (!n->busy || n->held || !n->h_swap) return;
    const spsw__msg_swap_plan_t *sp = &n->sw;
    int rc;
    if (sp->fold_to >= 0) { /* the whole image to the sibling leaf; no further part */
        rc = swap_send(n, SPSW__SWAP_MAX_ROUNDS, SPSW__SWAP_FOLD, &n->swhole);
        if (rc) {
            spsw__nd_frame_fail(n, rc, "cannot send the fold image to node %d", sp->fold_to);
            return;
        }
    } else {
        if (n->sstage < 0) {
            pend_t *p = &n->spend[SPSW__SWAP_MAX_ROUNDS];
            if (!p->valid || p->frame != n->frame) return;
            rc = swap_merge(n, p, &n->swhole, n->front[sp->fold_kdnode] == 1, sp->fold_from);
            if (rc < 0) {
                spsw__nd_frame_fail(n, rc, "merging the fold image of node %d failed: %s", sp->fold_from,
                                    spsw_strerror(rc));
                return;
            }
            if (rc == 0) return;
            n->sstage = 0;
        }
        while (n->sstage < (int)sp->nrounds) {
            const spsw__swap_round_t *rd = &sp->round[n->sstage];
            spsw_rect_t reg, mine, theirs;
            swap_region_at(n, n->sstage, &reg);
            spsw_rect_half(&reg, rd->keep, &mine);
            spsw_rect_half(&reg, 1 - rd->keep, &theirs);
            if (!n->swap_sent) {
                rc = swap_send(n, n->sstage, n->sstage, &theirs);
                if (rc) {
                    spsw__nd_frame_fail(n, rc, "cannot send round %d's half to node %d", n->sstage, (int)rd->partner);
                    return;
                }
                n->swap_sent = 1;
            }
            pend_t *p = &n->spend[n->sstage];
            if (!p->valid || p->frame != n->frame) return;
            /* the partner's image is of the other child of rd->kdnode */
            rc = swap_merge(n, p, &mine, n->front[rd->kdnode] == 1 - rd->keep, (int)rd->partner);
            if (rc < 0) {
                spsw__nd_frame_fail(n, rc, "merging round %d's half of node %d failed: %s", n->sstage,
                                    (int)rd->partner, spsw_strerror(rc));
                return;
            }
            if (rc == 0) return;
            n->sstage++;
            n->swap_sent = 0;
        }
        spsw_rect_t piece;
        swap_region_at(n, (int)sp->nrounds, &piece);
        rc = swap_send(n, -1, SPSW__SWAP_PIECE, &piece);
        if (rc) {
            spsw__nd_frame_fail(n, rc, "cannot send the final piece");
            return;
        }
    }
    double merge_ms = spsw__now_ms() - n->t_merge0;
    n->w.len = 0;
    spsw__enc_done(&n->w, n->frame, n->as.index, n->t_render_ms, merge_ms);
    if (!n->w.err) spsw__nd_send_srv(n, n->w.p, n->w.len);
    n->busy = 0;
}

/* A partner's SWAP_IMAGE: this session's, from the node the plan names for
 * its stage, of the current frame (a stage not merged yet) or the next. */
/* Keep the checked encoding of image m (frame `frame`) in p, its buffer
 * kept across frames.  0, or -1 when out of memory (p then invalid). */
static int pend_keep(spsw_node_t *n, pend_t *p, const spsw__msg_image_t *m, uint32_t frame)
{
    p->valid = 0;
    if (m->enc_len > p->cap) {
        uint8_t *b = n_alloc(n, m->enc_len);
        if (!b) return -1;
        n_free(n, p->enc);
        p->enc = b;
        p->cap = m->enc_len;
    }
    if (m->enc_len) memcpy(p->enc, m->enc, m->enc_len);
    p->data = p->enc;
    p->len = m->enc_len;
    p->rect = m->rect;
    p->valid = 1;
    p->frame = frame;
    return 0;
}

/* The image m is the one the frame waits for now: lend its bytes to p and
 * let step() merge it straight from the message; when step() did not take
 * it (the frame waits for something else after all), keep a copy.  0, or
 * -1 when out of memory. */
static int pend_lend(spsw_node_t *n, pend_t *p, const spsw__msg_image_t *m, uint32_t frame,
                     void (*step)(spsw_node_t *))
{
    p->data = m->enc;
    p->len = m->enc_len;
    p->rect = m->rect;
    p->frame = frame;
    p->valid = 1;
    step(n);
    if (!p->valid || p->data != m->enc) return 0; /* merged (or dropped) */
    return pend_keep(n, p, m, frame);
}

int spsw__nd_on_swap_image(spsw_node_t *n, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_image_t m;
    const spsw__hdr_t *h = &rx->hdr;
    if (n->state != ST_READY || !n->have_swap) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "SWAP_IMAGE without a swap plan");
        return 0;
    }
    if (spsw__dec_swap_image(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, from, h, "bad SWAP_IMAGE");
        return 0;
    }
    if (m.token != n->as.session) {
        spsw__drop(&n->net, SPSW__R_FIELDS, from, h, "SWAP_IMAGE without this session's token");
        return 0;
    }
    const int stage = m.kdnode;
    int slot = -1;
    if (stage == SPSW__SWAP_FOLD && n->sw.fold_from >= 0 && h->sender == n->sw.fold_from) slot = SPSW__SWAP_MAX_ROUNDS;
    else if (stage >= 0 && stage < (int)n->sw.nrounds && n->sw.fold_to < 0 && h->sender == n->sw.round[stage].partner)
        slot = stage;
    if (slot < 0) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "not a swap image this node merges");
        return 0;
    }
    int cur_ok = h->frame == n->frame && n->busy && n->h_swap && stage >= n->sstage;
    int next_ok = h->frame == n->frame + 1;
    if (!cur_ok && !next_ok) {
        spsw__drop(&n->net, SPSW__DROP_STALE, from, h, NULL);
        return 0;
    }
    /* the stage the frame waits for: merged from the message */
    const int now = cur_ok && !n->held && (n->sstage < 0 ? slot == SPSW__SWAP_MAX_ROUNDS : slot == n->sstage);
    if (now) {
        if (pend_lend(n, &n->spend[slot], &m, h->frame, swap_progress) != 0)
            return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a swap image");
        return 0;
    }
    if (pend_keep(n, &n->spend[slot], &m, h->frame) != 0)
        return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a swap image");
    swap_progress(n);
    return 0;
}

int spsw__nd_on_frame(spsw_node_t *n, const spsw__rx_t *rx)
{
    spsw__msg_frame_t m;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "FRAME before the block is complete");
        return 0;
    }
    if (rx->hdr.frame <= n->frame && n->frame != 0) {
        spsw__drop(&n->net, SPSW__DROP_STALE, "server", &rx->hdr, NULL);
        return 0;
    }
    if (spsw__dec_frame(rx->payload, rx->plen, &n->net.lim, &m) != 0 || m.kdnodes != n->as.kdnodes) {
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad FRAME");
        return 0;
    }
    if (n->busy)
        spsw__log(&n->net, SPSW_LOG_WARN, "frame %u abandoned (step %u of %u) for frame %u",
                  (unsigned)n->frame, (unsigned)n->step, (unsigned)n->as.nmerge, (unsigned)rx->hdr.frame);
    n->frame = rx->hdr.frame;
    n->busy = 1;
    n->held = 0;
    n->step = 0;
    for (uint32_t i = 0; i < n->as.nmerge; i++)
        if (n->pend[i].valid && n->pend[i].frame != n->frame) n->pend[i].valid = 0;
    memcpy(n->front, m.front, (size_t)m.kdnodes);
    n->h_swap = m.compositing == SPSW_COMPOSITING_SWAP;
    n->sstage = n->h_swap && n->sw.fold_from >= 0 ? -1 : 0;
    n->swap_sent = 0;
    for (int i = 0; i <= SPSW__SWAP_MAX_ROUNDS; i++)
        if (n->spend[i].valid && n->spend[i].frame != n->frame) n->spend[i].valid = 0;
    if (n->h_swap && !n->have_swap) {
        spsw__nd_frame_fail(n, SPSW_ESTATE, "binary swap asked without a SWAP_PLAN");
        return 0;
    }
    n->h_cam = m.cam;
    n->h_ert = m.ert;
    n->h_mode = (spsw_mode_t)m.mode;
    n->h_method = (spsw_method_t)m.method;
    n->h_step = m.step;
    n->h_ss = m.supersample;
    n->h_has_crop = m.has_crop;
    n->h_crop = m.crop;
    n->h_nclip = m.nclip;
    memcpy(n->h_clip, m.clip, sizeof n->h_clip);
    n->h_shading = m.shading;
    n->h_tf_serial = m.tf_serial;
    if (n->hk.gate) { /* in situ: render at the simulation step the server named */
        char msg[256] = "";
        int g = n->hk.gate(n->hk.user, n->frame, msg, sizeof msg);
        if (g < 0) {
            spsw__nd_frame_fail(n, g, "%s", msg);
            return 0;
        }
        if (g == 1) {
            n->held = 1;
            return 0;
        }
    }
    return spsw__nd_render_frame(n);
}

/* Render the current frame's own box (settings in h_*), then merge. */
int spsw__nd_render_frame(spsw_node_t *n)
{
    n->held = 0;
    double t0 = spsw__now_ms();
    if (!n->have_tf || n->h_tf_serial != n->tf_serial) {
        spsw__nd_frame_fail(n, SPSW_ESTATE, "transfer function %u not received", (unsigned)n->h_tf_serial);
        return 0;
    }
    int rc = spsw_factor_compute_supersampled(&n->f, &n->h_cam, n->as.domain, n->as.spacing,
                                              n->h_ss > 0 ? n->h_ss : 1);
    if (rc) {
        spsw__nd_frame_fail(n, rc, "cannot factor the camera: %s", spsw_strerror(rc));
        return 0;
    }
    spsw_renderer_set_ert(n->r, n->h_ert);
    spsw_renderer_set_mode(n->r, n->h_mode);
    spsw_renderer_set_crop(n->r, n->h_has_crop ? &n->h_crop : NULL);
    spsw_renderer_set_clip_planes(n->r, (const double(*)[4])n->h_clip, n->h_nclip);
    spsw_renderer_set_shading(n->r, &n->h_shading);
    /* one buffer for the frame: the footprint of the subtree this node sends,
     * rendered into, merged into in place, sent from */
    spsw_rect_t fp;
    const int ray = n->h_method == SPSW_RAYCAST;
    /* (binary swap: every node renders over the whole region's footprint) */
    const spsw_box_t *tb = n->h_swap ? &n->sw.whole : &n->as.target_box;
    rc = ray ? spsw_raycast_footprint(&n->f, tb, &fp) : spsw_box_footprint(&n->f, tb, &fp);
    if (!rc) rc = acc_fit(n, &fp);
    if (!rc && n->acc.w > 0)
        rc = n->halo ? spsw__halo_render(n->halo, n, ray, &n->acc) : ray ? spsw_raycast_box(n->r, n->insitu ? n->insitu : n->vol, &n->f, &n->as.owned, n->h_step, &n->acc)
                 : spsw_render_box(n->r, n->insitu ? n->insitu : n->vol, &n->f, &n->as.owned, &n->acc);
    if (rc) {
        spsw__nd_frame_fail(n, rc, "render failed: %s %s", spsw_strerror(rc), spsw_renderer_errmsg(n->r));
        return 0;
    }
    /* What the render can have written: the footprint of the owned box (the
     * renderers clear the plane and write inside the box's footprint only);
     * with halo pieces, all of acc. */
    n->acc_act = (spsw_rect_t){n->acc.x, n->acc.y, n->acc.w, n->acc.h};
    if (!n->halo && n->acc.w > 0) {
        spsw_rect_t own;
        const int frc = ray ? spsw_raycast_footprint(&n->f, &n->as.owned, &own)
                            : spsw_box_footprint(&n->f, &n->as.owned, &own);
        if (frc == 0) n->acc_act = own;
    }
    double t1 = spsw__now_ms();
    n->t_render_ms = t1 - t0;
    n->t_merge0 = t1;
    n->w.len = 0;
    spsw__enc_simple(&n->w, SPSW__MSG_RENDERED, n->frame, n->as.index);
    if (!n->w.err) spsw__nd_send_srv(n, n->w.p, n->w.len);
    if (n->h_swap) {
        n->swhole = (spsw_rect_t){n->acc.x, n->acc.y, n->acc.w, n->acc.h};
        swap_progress(n);
    } else {
        progress(n);
    }
    return 0;
}

int spsw__nd_on_peer_image(spsw_node_t *n, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_image_t m;
    const spsw__hdr_t *h = &rx->hdr;
    if (n->state != ST_READY) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "IMAGE before the block is complete");
        return 0;
    }
    if (spsw__dec_image(rx->payload, rx->plen, &n->net.lim, &m) != 0) {
        spsw__drop(&n->net, SPSW__R_FIELDS, from, h, "bad IMAGE");
        return 0;
    }
    if (m.token != n->as.session) { /* not from a peer of this start-up */
        spsw__drop(&n->net, SPSW__R_FIELDS, from, h, "IMAGE without this session's token");
        return 0;
    }
    int k = -1;
    for (uint32_t i = 0; i < n->as.nmerge; i++)
        if (n->as.merge[i].child == m.kdnode && n->as.merge[i].from == h->sender) k = (int)i;
    if (k < 0) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, h, "not an image this node merges");
        return 0;
    }
    /* Accept the current frame while it is in progress, or the next one
     * (a faster peer); anything else is stale. */
    int cur_ok = h->frame == n->frame && n->busy && (uint32_t)k >= n->step;
    int next_ok = h->frame == n->frame + 1;
    if (!cur_ok && !next_ok) {
        spsw__drop(&n->net, SPSW__DROP_STALE, from, h, NULL);
        return 0;
    }
    if (cur_ok && !n->held && (uint32_t)k == n->step) { /* the step the frame waits for: from the message */
        if (pend_lend(n, &n->pend[k], &m, h->frame, progress) != 0)
            return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a peer image");
        return 0;
    }
    if (pend_keep(n, &n->pend[k], &m, h->frame) != 0)
        return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a peer image");
    progress(n);
    return 0;
}
