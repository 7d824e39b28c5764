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
    /* a projection mode merges (value, samples) by max / min / sum */
    return spsw_plane_merge_sparse(acc, &p->rect, p->enc, p->len, in_front, mode);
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
    /* complete: send on */
    n->w.len = 0;
    spsw__enc_image_tok(&n->w, n->frame, n->as.index, n->as.target_kdnode, n->as.session, &n->acc);
    if (n->w.err) {
        spsw__nd_frame_fail(n, n->w.err, "cannot encode the image");
        return;
    }
    int rc;
    if (n->as.target < 0) rc = spsw__nd_send_srv(n, n->w.p, n->w.len);
    else rc = spsw__nd_send_target(n, n->w.p, n->w.len);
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
    const spsw_box_t *tb = &n->as.target_box;
    rc = ray ? spsw_raycast_footprint(&n->f, tb, &fp) : spsw_box_footprint(&n->f, tb, &fp);
    if (!rc) rc = acc_fit(n, &fp);
    if (!rc && n->acc.w > 0)
        rc = n->halo ? spsw__halo_render(n->halo, n, ray, &n->acc) : ray ? spsw_raycast_box(n->r, n->insitu ? n->insitu : n->vol, &n->f, &n->as.owned, n->h_step, &n->acc)
                 : spsw_render_box(n->r, n->insitu ? n->insitu : n->vol, &n->f, &n->as.owned, &n->acc);
    if (rc) {
        spsw__nd_frame_fail(n, rc, "render failed: %s %s", spsw_strerror(rc), spsw_renderer_errmsg(n->r));
        return 0;
    }
    double t1 = spsw__now_ms();
    n->t_render_ms = t1 - t0;
    n->t_merge0 = t1;
    n->w.len = 0;
    spsw__enc_simple(&n->w, SPSW__MSG_RENDERED, n->frame, n->as.index);
    if (!n->w.err) spsw__nd_send_srv(n, n->w.p, n->w.len);
    progress(n);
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
    pend_t *p = &n->pend[k];
    p->valid = 0;
    if (m.enc_len > p->cap) { /* the buffer is kept across frames */
        uint8_t *b = n_alloc(n, m.enc_len);
        if (!b) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for a peer image");
        n_free(n, p->enc);
        p->enc = b;
        p->cap = m.enc_len;
    }
    if (m.enc_len) memcpy(p->enc, m.enc, m.enc_len);
    p->len = m.enc_len;
    p->rect = m.rect;
    p->valid = 1;
    p->frame = h->frame;
    progress(n);
    return 0;
}
