/* A cluster that heals (file mode; docs/PROTOCOL.md, "Replacing a node"):
 * a node whose connection is gone leaves its slot vacant; a new node that
 * registers takes it and gets the slot's ASSIGN (same box, schedule and
 * session), its block and, before the next frame, the transfer function;
 * the nodes that send their images to it learn its new endpoint
 * (RETARGET).  Frames fail, naming the slot, while one is vacant. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server_internal.h"

void spsw__srv_vacate(spsw_server_t *s, int i, const char *why)
{
    snode_t *nd = &s->nodes[i];
    if (nd->vacant && !nd->assigning && !nd->fresh) return;
    char nm[400];
    spsw__srv_node_name(s, i, nm, sizeof nm);
    nd->vacant = 1;
    nd->fresh = nd->assigning = 0;
    nd->ready = 0;
    nd->idlen = 0; /* its connection is forgotten: nothing from it is taken any more */
    spsw__log(&s->net, SPSW_LOG_WARN, "%s is gone (%s): %s", nm, why,
              s->declared ? (s->allow_partial ? "its box is left out of the next frames (partial)"
                                              : "frames fail while it is gone (in situ: a rank cannot be replaced)")
                          : "its slot is open for a new node");
}

int spsw__srv_vacant_count(const spsw_server_t *s)
{
    int k = 0;
    for (int i = 0; i < s->nreg; i++) k += s->nodes[i].vacant && !s->nodes[i].fresh && !s->nodes[i].assigning;
    return k;
}

void spsw__srv_take_vacant(spsw_server_t *s, spsw__rx_t *rx, const char *from)
{
    spsw__msg_register_t m;
    int slot = -1;
    for (int i = 0; i < s->nreg && slot < 0; i++)
        if (s->nodes[i].vacant && !s->nodes[i].fresh && !s->nodes[i].assigning) slot = i;
    if (spsw__srv_find_node(s, rx->id, rx->idlen) >= 0) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "already registered");
        return;
    }
    if (slot < 0 || s->declared) {
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "no vacant node slot");
        spsw__srv_refuse(s, rx, "the server has started: all node slots are taken");
        return;
    }
    if (rx->idlen == 0 || rx->idlen > sizeof s->nodes[0].id || spsw__dec_register(rx->payload, rx->plen, &m) != 0) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad REGISTER");
        return;
    }
    if (m.flags & SPSW__REG_INSITU) {
        const char *why = "this server sends the volume (file mode): in-situ nodes are refused";
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, why);
        spsw__srv_refuse(s, rx, why);
        return;
    }
    if (!spsw__srv_endpoint_ok(s, rx, from, m.endpoint)) return;
    snode_t *nd = &s->nodes[slot];
    memcpy(nd->id, rx->id, rx->idlen);
    nd->idlen = rx->idlen;
    nd->pid = (long)m.pid;
    snprintf(nd->host, sizeof nd->host, "%s", m.host);
    snprintf(nd->endpoint, sizeof nd->endpoint, "%s", m.endpoint);
    nd->decl = m;
    nd->fresh = 1;
    char nm[400];
    spsw__log(&s->net, SPSW_LOG_INFO, "registered %s in a vacant slot", spsw__srv_node_name(s, slot, nm, sizeof nm));
}

SPSW_API int spsw_server_vacate(spsw_server_t *s, int i)
{
    if (!s || i < 0 || i >= s->nreg) return SPSW_EINVAL;
    if (!s->started) return spsw__srv_fail(s, SPSW_ESTATE, "server not started");
    spsw__srv_vacate(s, i, "vacated by the program");
    return 0;
}

SPSW_API int spsw_server_vacancies(spsw_server_t *s)
{
    if (!s) return SPSW_EINVAL;
    if (!s->started || s->stopped) return 0;
    /* a PING (ignored by nodes) cannot be sent to a node whose connection
     * is gone (ZMQ_ROUTER_MANDATORY): that finds the dead ones */
    uint8_t buf[SPSW__HDR_SIZE];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, buf, sizeof buf);
    spsw__enc_simple(&w, SPSW__MSG_PING, s->frame, SPSW__SENDER_SERVER);
    for (int i = 0; i < s->nreg; i++)
        if (!s->nodes[i].vacant && s->tp.send(&s->tp, s->nodes[i].id, s->nodes[i].idlen, buf, w.len,
                                              spsw__now_ms() + 50) == SPSW_ENODE)
            spsw__srv_vacate(s, i, "not connected");
    int k = 0;
    for (int i = 0; i < s->nreg; i++) k += s->nodes[i].vacant;
    return k;
}

/* ---- spsw_server_replace_nodes */
typedef struct {
    int nready;
} heal_t;

static int heal_msg(spsw_server_t *s, spsw__rx_t *rx, int i, const char *from, void *ctx)
{
    heal_t *h = ctx;
    snode_t *nd = &s->nodes[i];
    if (rx->hdr.type == SPSW__MSG_READY && nd->assigning && spsw__dec_empty(rx->payload, rx->plen) == 0) {
        nd->assigning = 0;
        nd->vacant = 0;
        nd->ready = 1;
        h->nready++;
        char nm[400];
        spsw__log(&s->net, SPSW_LOG_INFO, "%s ready in its slot", spsw__srv_node_name(s, i, nm, sizeof nm));
        return 0;
    }
    if (rx->hdr.type == SPSW__MSG_ERROR && (nd->assigning || nd->fresh)) {
        int32_t code;
        char msg[SPSW__STR_MAX + 1];
        if (spsw__dec_error(rx->payload, rx->plen, &code, msg, sizeof msg) == 0) {
            spsw__srv_vacate(s, i, msg); /* the replacement failed: the slot is open again */
            return 0;
        }
    }
    if (rx->hdr.frame != 0 && rx->hdr.frame <= s->frame) /* late answers of the failed frame */
        spsw__drop(&s->net, SPSW__DROP_STALE, from, &rx->hdr, NULL);
    else
        spsw__drop(&s->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "while replacing nodes");
    return 0;
}

static int heal_progress(spsw_server_t *s, void *ctx)
{
    (void)ctx;
    for (int i = 0; i < s->nreg; i++)
        if (s->nodes[i].fresh) return 1; /* someone to assign */
    for (int i = 0; i < s->nreg; i++)
        if (s->nodes[i].vacant) return 0;
    return 1; /* every slot is filled and ready */
}

/* Slot i's new node: its ASSIGN and block. */
static int assign_slot(spsw_server_t *s, int i, double deadline, const spsw__srv_phase_t *drain, uint8_t **blk,
                       size_t *blk_cap)
{
    snode_t *nd = &s->nodes[i];
    nd->fresh = 0;
    nd->assigning = 1;
    s->swap_ok = 0; /* the partners' SWAP_PLANs name the old endpoint: new plans once every slot is filled */
    spsw__msg_assign_t a;
    int rc = spsw__srv_build_assign(s, i, &a);
    if (rc) return spsw__srv_fail(s, rc, "cannot build the compositing schedule of node %d", i);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    spsw__enc_assign(&w, &a);
    rc = w.err ? spsw__srv_fail(s, w.err, "cannot encode ASSIGN") : spsw__srv_send_to(s, i, w.p, w.len, deadline);
    if (rc == 0 && !s->volume) {
        rc = spsw__srv_push_from_file(s, i, deadline, drain, &w); /* distribution by file */
    } else if (rc == 0) {
        size_t bytes = (size_t)a.block_bytes;
        if (bytes > *blk_cap) {
            spsw__srv_free(s, *blk);
            *blk = spsw__srv_alloc(s, bytes);
            *blk_cap = *blk ? bytes : 0;
        }
        if (!*blk) rc = spsw__srv_fail(s, SPSW_ENOMEM, "out of memory for a block of %zu bytes", bytes);
        if (rc == 0) rc = spsw_volume_copy_region(s->volume, a.ghost.lo, a.ghost.hi, *blk, bytes);
        if (rc == 0) rc = spsw__srv_send_block(s, i, *blk, bytes, deadline, drain, &w);
    }
    spsw__wbuf_free(&w);
    if (rc == SPSW_ENODE || rc == SPSW_ETIMEOUT) { /* the new node went as well: open the slot again */
        spsw__srv_vacate(s, i, "gone while its block was sent");
        rc = 0;
    }
    return rc;
}

/* The nodes that send to a replaced node learn its new endpoint. */
static int retarget(spsw_server_t *s, const uint8_t *replaced, double deadline)
{
    int rc = 0;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    for (int j = 0; j < s->nreg && rc == 0; j++) {
        const int t = s->nodes[j].target;
        if (t < 0 || !replaced[t] || s->nodes[j].vacant) continue;
        spsw_schedule_t sc;
        rc = spsw_partition_schedule(s->part, j, &sc);
        if (rc) break;
        spsw__msg_retarget_t m;
        memset(&m, 0, sizeof m);
        m.target = t;
        m.target_kdnode = sc.target_kdnode;
        snprintf(m.endpoint, sizeof m.endpoint, "%s", s->nodes[t].endpoint);
        m.session = s->session;
        w.len = 0;
        spsw__enc_retarget(&w, 0, &m);
        rc = w.err ? spsw__srv_fail(s, w.err, "cannot encode RETARGET") : spsw__srv_send_to(s, j, w.p, w.len, deadline);
        if (rc == 0) spsw__log(&s->net, SPSW_LOG_DEBUG, "node %d: sends to node %d at %s now", j, t, m.endpoint);
        if (rc == SPSW_ENODE) rc = 0; /* node j went meanwhile: its slot is vacant, the next frame says so */
    }
    spsw__wbuf_free(&w);
    return rc;
}

SPSW_API int spsw_server_replace_nodes(spsw_server_t *s, const spsw_volume_t *vol, int timeout_ms)
{
    if (!s) return SPSW_EINVAL;
    if (!s->started || s->stopped) return spsw__srv_fail(s, SPSW_ESTATE, "server not started (or stopped)");
    if (s->declared)
        return spsw__srv_fail(s, SPSW_EUNSUPPORTED, "in-situ ranks cannot be replaced (their data is theirs)");
    spsw_volume_desc_t d;
    if (!vol && !s->vpath) return SPSW_EINVAL;
    if (vol && spsw_volume_get_desc(vol, &d) != 0) return SPSW_EINVAL;
    for (int k = 0; k < 3 && vol; k++)
        if (d.offset[k] != 0 || d.dims[k] != s->domain[k])
            return spsw__srv_fail(s, SPSW_EINVAL, "the volume to replace nodes from is not the one the server "
                                                  "started with (%dx%dx%d)", s->domain[0], s->domain[1], s->domain[2]);
    if (spsw_server_vacancies(s) == 0) return 0;
    const double t0 = spsw__now_ms();
    const double deadline = timeout_ms < 0 ? 1e300 : t0 + timeout_ms;
    uint8_t *replaced = spsw__calloc(&s->alloc, (size_t)s->nreg, 1);
    if (!replaced) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    for (int i = 0; i < s->nreg; i++) replaced[i] = (uint8_t)s->nodes[i].vacant;
    heal_t h = {0};
    const spsw__srv_phase_t ph = {"while replacing nodes", spsw__srv_take_vacant, heal_msg, heal_progress, &h};
    s->volume = vol; /* borrowed for this call (build_assign reads its dtype) */
    uint8_t *blk = NULL;
    size_t blk_cap = 0;
    int rc = 0;
    for (;;) {
        int pr = spsw__srv_pump(s, deadline, &ph);
        if (pr < 0) {
            rc = pr;
            break;
        }
        int assigned = 0;
        for (int i = 0; i < s->nreg && rc == 0; i++)
            if (s->nodes[i].fresh) {
                rc = assign_slot(s, i, deadline, &ph, &blk, &blk_cap);
                assigned = 1;
            }
        if (rc) break;
        int left = 0;
        for (int i = 0; i < s->nreg; i++) left += s->nodes[i].vacant;
        if (left == 0) break;
        if (!assigned && pr == 0) { /* the deadline */
            char list[600] = "";
            size_t k = 0;
            for (int i = 0; i < s->nreg; i++)
                if (s->nodes[i].vacant && k + 8 < sizeof list) {
                    int wr = snprintf(list + k, sizeof list - k, "%s%d", k ? ", " : "", i);
                    if (wr > 0) k += (size_t)wr;
                }
            rc = spsw__srv_fail(s, SPSW_ETIMEOUT, "%d node slot%s still vacant after %d ms (node %s)", left,
                                left == 1 ? "" : "s", timeout_ms, list);
            break;
        }
    }
    spsw__srv_free(s, blk);
    s->volume = NULL;
    if (rc == 0) rc = retarget(s, replaced, deadline);
    spsw__srv_free(s, replaced);
    if (rc == 0 && s->swap && s->nnodes >= 2) { /* binary swap: every node's plan again, with the new endpoints */
        rc = spsw__srv_swap_plans(s, deadline);
        if (rc == SPSW_ENODE || rc == SPSW_ETIMEOUT) { /* a node went meanwhile: the next frame says so */
            spsw__log(&s->net, SPSW_LOG_WARN, "binary swap is off until the next replacement: %s", s->errmsg);
            s->swap_ok = 0;
            rc = 0;
        }
    }
    if (rc) return rc;
    s->tf_sent = 0; /* the new nodes need it; the others take it again */
    spsw__log(&s->net, SPSW_LOG_INFO, "every node slot is filled again (%.0f ms)", spsw__now_ms() - t0);
    return 0;
}

/* ---- partial frames (in situ): a rank gone, the others' images composited here */
SPSW_API int spsw_server_allow_partial(spsw_server_t *s, int on)
{
    if (!s) return SPSW_EINVAL;
    if (!s->declared)
        return spsw__srv_fail(s, SPSW_EUNSUPPORTED, "partial frames are for in-situ servers (file mode replaces nodes)");
    s->allow_partial = on != 0;
    return 0;
}

SPSW_API int spsw_server_last_partial(const spsw_server_t *s)
{
    return s ? s->last_missing : SPSW_EINVAL;
}

void spsw__srv_partial_free(spsw_server_t *s)
{
    if (s->gplanes)
        for (int i = 0; i < s->nnodes; i++) spsw__srv_free(s, s->gplanes[i].rgba);
    spsw__srv_free(s, s->gplanes);
    spsw__srv_free(s, s->ghave);
    s->gplanes = NULL;
    s->ghave = NULL;
}

int spsw__srv_partial_begin(spsw_server_t *s, uint32_t fr, double deadline)
{
    int gone = 0;
    for (int i = 0; i < s->nreg; i++) gone += s->nodes[i].vacant;
    s->last_missing = 0;
    if (gone == 0) return 0;
    if (gone >= s->nnodes) return spsw__srv_fail(s, SPSW_ENODE, "frame %u: every rank is gone", (unsigned)fr);
    if (!s->gplanes) {
        s->gplanes = spsw__calloc(&s->alloc, (size_t)s->nnodes, sizeof *s->gplanes);
        s->ghave = spsw__calloc(&s->alloc, (size_t)s->nnodes, 1);
        if (!s->gplanes || !s->ghave) {
            spsw__srv_partial_free(s);
            return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
        }
    }
    if (!s->gather) { /* the tree has a hole: every live node sends its own image here */
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
        spsw__enc_partial(&w, 0, s->session, (uint32_t)gone);
        int rc = w.err;
        for (int i = 0; i < s->nnodes && rc == 0; i++)
            if (!s->nodes[i].vacant) rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
        spsw__wbuf_free(&w);
        if (rc) return spsw__srv_fail(s, rc, "frame %u: %s", (unsigned)fr, s->errmsg);
        s->gather = 1;
        spsw__log(&s->net, SPSW_LOG_WARN, "%d rank%s gone: frames are partial from frame %u on", gone,
                  gone == 1 ? "" : "s", (unsigned)fr);
    }
    memset(s->ghave, 0, (size_t)s->nnodes);
    s->last_missing = gone;
    return 0;
}

int spsw__srv_partial_image(spsw_server_t *s, const spsw__rx_t *rx, int i, const char *from)
{
    spsw__msg_image_t m;
    if (spsw__dec_image(rx->payload, rx->plen, &s->net.lim, &m) != 0 || m.kdnode != s->nodes[i].leaf) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "bad partial IMAGE (not the node's own box)");
        return 0;
    }
    if (m.token != s->session) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "partial IMAGE without this session's token");
        return 0;
    }
    const int ray = s->method == SPSW_RAYCAST; /* screen-space images */
    if (!spsw__rect_in_plane(&m.rect, ray ? s->factor.camera.width : s->factor.width,
                             ray ? s->factor.camera.height : s->factor.height) || s->ghave[i]) {
        spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "partial IMAGE outside the base plane, or twice");
        return 0;
    }
    spsw_plane_t *p = &s->gplanes[i];
    spsw__srv_free(s, p->rgba);
    memset(p, 0, sizeof *p);
    p->x = m.rect.x;
    p->y = m.rect.y;
    const size_t nf = (size_t)m.rect.w * (size_t)m.rect.h * 4;
    if (nf) {
        p->rgba = spsw__srv_alloc(s, nf * sizeof(float));
        if (!p->rgba) return SPSW_ENOMEM;
        p->w = m.rect.w;
        p->h = m.rect.h;
        p->stride = (size_t)m.rect.w * 4;
        spsw_plane_clear(p);
        /* straight from the encoding (checked by the decoder) into the cleared plane */
        if (spsw_plane_merge_sparse(p, &m.rect, m.enc, m.enc_len, 0, s->mode) != 0) {
            spsw__srv_free(s, p->rgba);
            memset(p, 0, sizeof *p);
            spsw__drop(&s->net, SPSW__R_FIELDS, from, &rx->hdr, "partial IMAGE with a bad encoding");
            return 0;
        }
    }
    s->ghave[i] = 1;
    return 1;
}

int spsw__srv_partial_complete(const spsw_server_t *s, int ndone)
{
    int live = 0;
    for (int i = 0; i < s->nnodes; i++) {
        if (s->nodes[i].vacant) continue;
        if (!s->ghave[i]) return 0;
        live++;
    }
    return ndone >= live;
}

/* The live boxes' images (the gone ones empty) along the kd tree in the
 * view's order, into s->base. */
int spsw__srv_partial_finish(spsw_server_t *s)
{
    spsw_rect_t u = {0, 0, 0, 0};
    int any = 0;
    for (int i = 0; i < s->nnodes; i++) {
        spsw_plane_t *p = &s->gplanes[i];
        if (s->nodes[i].vacant) { /* gone: empty */
            spsw__srv_free(s, p->rgba);
            memset(p, 0, sizeof *p);
        }
        if (p->w <= 0 || p->h <= 0) continue;
        const spsw_rect_t r = {p->x, p->y, p->w, p->h};
        if (any) spsw_rect_union(&u, &r, &u);
        else u = r;
        any = 1;
    }
    if (!any) u = (spsw_rect_t){0, 0, 1, 1}; /* nothing visible: a 1x1 transparent plane */
    const size_t nf = (size_t)u.w * (size_t)u.h * 4;
    if (nf > s->base_cap) {
        float *q = spsw__srv_alloc(s, nf * sizeof(float));
        if (!q) return SPSW_ENOMEM;
        spsw__srv_free(s, s->base.rgba);
        s->base.rgba = q;
        s->base_cap = nf;
    }
    s->base.x = u.x;
    s->base.y = u.y;
    s->base.w = u.w;
    s->base.h = u.h;
    s->base.stride = (size_t)u.w * 4;
    memset(s->base.rgba, 0, nf * sizeof(float));
    return spsw_composite_tree_mode(s->part, &s->factor, s->gplanes, &s->base, spsw__alloc_or_null(&s->alloc),
                                    s->mode);
}

/* ---- whom the last frame waited for */
SPSW_API int spsw_server_frame_blamed(const spsw_server_t *s, int i)
{
    if (!s || i < 0 || i >= s->nreg) return SPSW_EINVAL;
    if (s->frame == 0 || s->nodes[i].vacant) return 0;
    int all_rendered = 1;
    for (int j = 0; j < s->nreg; j++)
        if (!s->nodes[j].vacant && s->nodes[j].rendered_frame != s->frame) all_rendered = 0;
    const snode_t *nd = &s->nodes[i];
    return all_rendered ? nd->done_frame != s->frame : nd->rendered_frame != s->frame;
}
