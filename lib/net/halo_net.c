/* The in-situ halo exchange on spsw's own transport (docs/INSITU.md "Any
 * halo width", docs/PROTOCOL.md "Halo exchange").
 *
 * Server side: at start-up the core's spsw_halo_schedule of the declared
 * boxes and arrays; each rank involved gets its part in a HALO_PLAN after
 * its ASSIGN (nothing at all when every array holds its ghost range).
 *
 * Node side: the rank connects one DEALER to the peer inbox of every rank
 * it sends to.  At every step it renders, it sends its slabs (HALO, tagged
 * with the frame and the step) and waits, within the step's budget, for the
 * slabs it lacks; they land in buffers kept across steps.  The array is
 * never copied: a receiving rank renders its box in pieces
 * (spsw_box_pieces): the interior straight from its array, and each thin
 * rim (1 voxel below, 2 above at most) from a small volume of the rim's
 * ghost range, filled at every step from the array's layers next to it and
 * the received slabs; the pieces are composited in the view's order
 * (spsw_box_pieces_order) into the node's image.  The rims' bytes are
 * reported (spsw_insitu_stats_t.halo_stage_bytes).  A slab of another step
 * or frame is never used: past the budget the frame is skipped. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "node_internal.h"
#include "server_internal.h"

/* ======================================================================== */
/* Server side                                                               */
/* ======================================================================== */
static const char *box_s(const spsw_box_t *b, char *buf, size_t cap)
{
    snprintf(buf, cap, "[%d,%d)x[%d,%d)x[%d,%d)", b->lo[0], b->hi[0], b->lo[1], b->hi[1], b->lo[2], b->hi[2]);
    return buf;
}

/* The schedule of the declared boxes (allocated with the server's
 * allocator, *count slabs; NULL when there are none). */
static int srv_schedule(spsw_server_t *s, spsw_halo_slab_t **out, int *count)
{
    const int n = s->nnodes;
    *out = NULL;
    *count = 0;
    spsw_box_t *bx = spsw__srv_alloc(s, sizeof(spsw_box_t) * 2 * (size_t)n);
    if (!bx) return spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    for (int i = 0; i < n; i++) {
        bx[i] = s->nodes[i].decl.owned;
        bx[n + i] = s->nodes[i].decl.array;
    }
    char err[400] = "";
    int rc = spsw_halo_schedule(s->domain, bx, bx + n, n, NULL, 0, count, err, sizeof err);
    if (rc == 0 && *count > 0) {
        *out = spsw__srv_alloc(s, sizeof **out * (size_t)*count);
        rc = *out ? spsw_halo_schedule(s->domain, bx, bx + n, n, *out, *count, count, err, sizeof err) : SPSW_ENOMEM;
    }
    spsw__srv_free(s, bx);
    if (rc) {
        spsw__srv_free(s, *out);
        *out = NULL;
        return spsw__srv_fail(s, rc == SPSW_ENOMEM ? rc : SPSW_EDECOMP, "in-situ decomposition refused: %s",
                              err[0] ? err : spsw_strerror(rc));
    }
    return 0;
}

int spsw__srv_halo_check(spsw_server_t *s)
{
    spsw_halo_slab_t *sl;
    int count;
    int rc = srv_schedule(s, &sl, &count);
    if (rc || count == 0) return rc;
    const int r = sl[0].to;
    spsw__srv_free(s, sl);
    if (spsw__server_hook_user(s)) return 0; /* in-situ ranks: the layers are exchanged */
    /* a declaring server without step scheduling has no exchange */
    const spsw__msg_register_t *d = &s->nodes[r].decl;
    char nm[400], b1[96], b2[96], b3[96];
    spsw_box_t need;
    spsw_box_ghost(&d->owned, s->domain, &need);
    return spsw__srv_fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s: halo too thin: its array %s lacks part "
                          "of the ghost range %s (one voxel below, two above the owned box %s, clipped to the "
                          "domain); spsw_server_insitu_enable makes the ranks exchange the missing layers",
                          spsw__srv_node_name(s, r, nm, sizeof nm), box_s(&d->array, b1, sizeof b1),
                          box_s(&need, b2, sizeof b2), box_s(&d->owned, b3, sizeof b3));
}

/* Add node j to the plan's peer table (once). */
static int plan_peer(spsw_server_t *s, spsw__msg_halo_plan_t *m, int j)
{
    for (uint32_t k = 0; k < m->npeer; k++)
        if (m->peer[k].index == j) return 0;
    if (m->npeer >= SPSW__HALO_MAX_PEERS) return SPSW_ERANGE;
    spsw__halo_peer_t *p = &m->peer[m->npeer++];
    p->index = j;
    p->user_rank = (s->nodes[j].decl.flags & SPSW__REG_RANK) ? s->nodes[j].decl.user_rank : -1;
    snprintf(p->endpoint, sizeof p->endpoint, "%s", s->nodes[j].endpoint);
    return 0;
}

/* Node i's part of the schedule. */
static int plan_of(spsw_server_t *s, const spsw_halo_slab_t *sl, int count, int i, spsw__msg_halo_plan_t *m)
{
    memset(m, 0, sizeof *m);
    m->session = s->session;
    for (int k = 0; k < count; k++) {
        spsw__halo_ent_t *e;
        if (sl[k].to == i && m->nrecv < SPSW__HALO_MAX_SLABS) e = &m->recv[m->nrecv++];
        else if (sl[k].from == i && m->nsend < SPSW__HALO_MAX_SLABS) e = &m->send[m->nsend++];
        else if (sl[k].to == i || sl[k].from == i) return SPSW_ERANGE;
        else continue;
        e->box = sl[k].box;
        e->peer = sl[k].to == i ? sl[k].from : sl[k].to;
        if (plan_peer(s, m, e->peer)) return SPSW_ERANGE;
    }
    return 0;
}

int spsw__srv_halo_send(spsw_server_t *s, double deadline)
{
    spsw_halo_slab_t *sl;
    int count;
    int rc = srv_schedule(s, &sl, &count);
    if (rc || count == 0) return rc;
    spsw__msg_halo_plan_t *m = spsw__srv_alloc(s, sizeof *m);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, spsw__alloc_or_null(&s->alloc));
    if (!m) rc = spsw__srv_fail(s, SPSW_ENOMEM, "out of memory");
    long long total = 0;
    for (int i = 0; i < s->nnodes && rc == 0; i++) {
        char nm[400];
        if (plan_of(s, sl, count, i, m)) {
            rc = spsw__srv_fail(s, SPSW_EDECOMP, "in-situ decomposition refused: %s would exchange halo slabs with "
                                "more than %d ranks or in more than %d slabs", spsw__srv_node_name(s, i, nm, sizeof nm),
                                SPSW__HALO_MAX_PEERS, SPSW__HALO_MAX_SLABS);
            break;
        }
        if (m->nrecv + m->nsend == 0) continue;
        w.len = 0;
        spsw__enc_halo_plan(&w, m);
        if (w.err) {
            rc = spsw__srv_fail(s, w.err, "cannot encode HALO_PLAN");
            break;
        }
        rc = spsw__srv_send_to(s, i, w.p, w.len, deadline);
        const long long v = spsw_halo_voxels(sl, count, i, 0);
        total += v;
        spsw__log(&s->net, SPSW_LOG_INFO, "%s: halo exchange: receives %u slabs (%lld voxels) from %u ranks, "
                  "sends %u slabs (%lld voxels)", spsw__srv_node_name(s, i, nm, sizeof nm), (unsigned)m->nrecv, v,
                  (unsigned)m->npeer, (unsigned)m->nsend, spsw_halo_voxels(sl, count, i, 1));
    }
    if (rc == 0)
        spsw__log(&s->net, SPSW_LOG_INFO, "halo exchange: %d slabs, %lld voxels per rendered step in all", count, total);
    spsw__wbuf_free(&w);
    spsw__srv_free(s, m);
    spsw__srv_free(s, sl);
    return rc;
}

/* ======================================================================== */
/* Node side                                                                 */
/* ======================================================================== */
typedef struct hrecv {
    spsw_box_t box;
    int from;
    uint8_t *buf;      /* the slab, packed x fastest (kept across steps) */
    size_t bytes;
    int have;
    uint32_t frame;    /* what buf holds */
    uint64_t step;
} hrecv_t;

/* One rim of the box: its ghost range as a packed volume. */
typedef struct hrim {
    spsw_box_t ghost;
    uint8_t *buf;
    spsw_volume_t *vol;
} hrim_t;

struct spsw__halo {
    spsw__msg_halo_plan_t *plan;
    hrecv_t *recv;
    void **sock;       /* per peer of the plan: a DEALER to its inbox when this rank sends to it */
    const spsw_volume_t *array;
    spsw_volume_desc_t ad; /* the array's description */
    size_t vs;         /* dtype size */
    spsw_box_t ghost;
    /* the box in pieces (when slabs are received): pc[interior] renders from
     * the array, the others from their rims */
    spsw_box_t pc[SPSW_BOX_PIECES_MAX];
    int npc, interior;
    hrim_t rim[SPSW_BOX_PIECES_MAX];
    size_t stage_bytes;    /* the rims' */
    spsw_plane_t img;      /* a piece's image before it is merged (kept across frames) */
    size_t img_cap;
    uint8_t *tmp;      /* one slab to send */
    size_t tmp_cap;
    spsw__wbuf_t w;
    uint64_t bytes_sent, bytes_recv;
};

static long long vox(const spsw_box_t *b)
{
    long long v = 1;
    for (int k = 0; k < 3; k++) v *= (long long)(b->hi[k] - b->lo[k]);
    return v;
}

static int inside(const spsw_box_t *a, const spsw_box_t *b)
{
    for (int k = 0; k < 3; k++)
        if (a->lo[k] < b->lo[k] || a->hi[k] > b->hi[k]) return 0;
    return 1;
}

/* Copy box b (global indices) from src to dst: each an array whose first
 * voxel is global index off[], with byte strides st[]. */
typedef struct view {
    uint8_t *p;
    const uint8_t *cp;
    int off[3];
    ptrdiff_t st[3];
} view_t;

static void copy_box(const view_t *dst, const view_t *src, const spsw_box_t *b, size_t vs)
{
    const int nx = b->hi[0] - b->lo[0];
    for (int z = b->lo[2]; z < b->hi[2]; z++)
        for (int y = b->lo[1]; y < b->hi[1]; y++) {
            uint8_t *d = dst->p + (ptrdiff_t)(b->lo[0] - dst->off[0]) * dst->st[0] +
                         (ptrdiff_t)(y - dst->off[1]) * dst->st[1] + (ptrdiff_t)(z - dst->off[2]) * dst->st[2];
            const uint8_t *s = src->cp + (ptrdiff_t)(b->lo[0] - src->off[0]) * src->st[0] +
                               (ptrdiff_t)(y - src->off[1]) * src->st[1] + (ptrdiff_t)(z - src->off[2]) * src->st[2];
            if (dst->st[0] == (ptrdiff_t)vs && src->st[0] == (ptrdiff_t)vs) {
                memcpy(d, s, (size_t)nx * vs);
                continue;
            }
            for (int x = 0; x < nx; x++) memcpy(d + x * dst->st[0], s + x * src->st[0], vs);
        }
}

/* A packed view of box b at p. */
static view_t packed(uint8_t *p, const uint8_t *cp, const spsw_box_t *b, size_t vs)
{
    view_t v = {p, cp, {b->lo[0], b->lo[1], b->lo[2]}, {0, 0, 0}};
    v.st[0] = (ptrdiff_t)vs;
    v.st[1] = v.st[0] * (b->hi[0] - b->lo[0]);
    v.st[2] = v.st[1] * (b->hi[1] - b->lo[1]);
    return v;
}

/* The caller's array as a view (its desc's data is its first in-domain voxel). */
static view_t array_view(const spsw__halo_t *h)
{
    view_t v = {NULL, h->ad.data, {h->ad.offset[0], h->ad.offset[1], h->ad.offset[2]}, {0, 0, 0}};
    ptrdiff_t pk = (ptrdiff_t)h->vs;
    for (int k = 0; k < 3; k++) {
        v.st[k] = h->ad.strides[k] ? h->ad.strides[k] : pk;
        pk *= h->ad.dims[k];
    }
    return v;
}

static void array_box(const spsw__halo_t *h, spsw_box_t *b)
{
    for (int k = 0; k < 3; k++) {
        b->lo[k] = h->ad.offset[k];
        b->hi[k] = h->ad.offset[k] + h->ad.dims[k];
    }
}

const char *spsw__halo_peer_name(const spsw__halo_t *h, int index, char *buf, size_t cap)
{
    for (uint32_t k = 0; h && k < h->plan->npeer; k++)
        if (h->plan->peer[k].index == index && h->plan->peer[k].user_rank >= 0) {
            snprintf(buf, cap, "rank %d (node %d, %s)", h->plan->peer[k].user_rank, index, h->plan->peer[k].endpoint);
            return buf;
        }
    for (uint32_t k = 0; h && k < h->plan->npeer; k++)
        if (h->plan->peer[k].index == index) {
            snprintf(buf, cap, "node %d (%s)", index, h->plan->peer[k].endpoint);
            return buf;
        }
    snprintf(buf, cap, "node %d", index);
    return buf;
}

void spsw__halo_destroy(spsw__halo_t *h, spsw_node_t *n)
{
    if (!h) return;
    for (uint32_t k = 0; h->sock && k < h->plan->npeer; k++)
        if (h->sock[k]) {
            int zero = 0;
            zmq_setsockopt(h->sock[k], ZMQ_LINGER, &zero, sizeof zero);
            zmq_close(h->sock[k]);
        }
    for (uint32_t k = 0; h->recv && k < h->plan->nrecv; k++) n_free(n, h->recv[k].buf);
    for (int i = 0; i < h->npc; i++) {
        spsw_volume_destroy(h->rim[i].vol);
        n_free(n, h->rim[i].buf);
    }
    n_free(n, h->img.rgba);
    if (n && n->halo == h) n->halo = NULL;
    n_free(n, h->tmp);
    n_free(n, h->recv);
    n_free(n, h->sock);
    n_free(n, h->plan);
    spsw__wbuf_free(&h->w);
    n_free(n, h);
}

/* The plan checked against this rank's ASSIGN and array. */
static int plan_check(spsw_node_t *n, const spsw__halo_t *h, char *why, size_t cap)
{
    spsw_box_t ab, bb;
    char b1[96];
    array_box(h, &ab);
    for (uint32_t i = 0; i < h->plan->nrecv; i++) {
        const spsw_box_t *b = &h->plan->recv[i].box;
        if (!inside(b, &h->ghost) || spsw_box_meet(b, &ab, &bb)) {
            snprintf(why, cap, "slab %s to receive is outside the ghost range or inside the array", box_s(b, b1, sizeof b1));
            return SPSW_EPROTO;
        }
    }
    for (uint32_t i = 0; i < h->plan->nsend; i++)
        if (!inside(&h->plan->send[i].box, &n->as.owned)) {
            snprintf(why, cap, "slab %s to send is not inside the owned box", box_s(&h->plan->send[i].box, b1, sizeof b1));
            return SPSW_EPROTO;
        }
    return 0;
}

/* Buffers, the staging volume, the sockets. */
static int plan_setup(spsw_node_t *n, spsw__halo_t *h, char *why, size_t cap)
{
    const spsw__msg_halo_plan_t *m = h->plan;
    h->recv = n_alloc(n, sizeof *h->recv * (m->nrecv ? m->nrecv : 1));
    h->sock = n_alloc(n, sizeof *h->sock * m->npeer);
    if (!h->recv || !h->sock) return SPSW_ENOMEM;
    memset(h->recv, 0, sizeof *h->recv * (m->nrecv ? m->nrecv : 1));
    memset(h->sock, 0, sizeof *h->sock * m->npeer);
    for (uint32_t i = 0; i < m->nrecv; i++) {
        hrecv_t *r = &h->recv[i];
        r->box = m->recv[i].box;
        r->from = m->recv[i].peer;
        r->bytes = (size_t)vox(&r->box) * h->vs; /* inside the ghost box: bounded by this rank's own box */
        r->buf = n_alloc(n, r->bytes);
        if (!r->buf) return SPSW_ENOMEM;
    }
    if (m->nrecv) {
        spsw_box_t ab;
        array_box(h, &ab);
        int rc = spsw_box_pieces(&n->as.owned, &ab, n->as.domain, h->pc, &h->npc);
        if (rc) return rc;
        h->interior = -1;
        for (int i = 0; i < h->npc; i++) {
            hrim_t *rm = &h->rim[i];
            spsw_box_ghost(&h->pc[i], n->as.domain, &rm->ghost);
            if (inside(&rm->ghost, &ab)) { /* (spsw_box_pieces: only the last) */
                h->interior = i;
                continue;
            }
            const size_t bytes = (size_t)vox(&rm->ghost) * h->vs;
            rm->buf = n_alloc(n, bytes);
            if (!rm->buf) return SPSW_ENOMEM;
            h->stage_bytes += bytes;
            spsw_volume_desc_t d;
            memset(&d, 0, sizeof d);
            d.dtype = h->ad.dtype;
            for (int k = 0; k < 3; k++) {
                d.dims[k] = rm->ghost.hi[k] - rm->ghost.lo[k];
                d.offset[k] = rm->ghost.lo[k];
                d.domain[k] = h->ad.domain[k];
                d.spacing[k] = h->ad.spacing[k];
            }
            d.data = rm->buf;
            rc = spsw_volume_create(&rm->vol, &d, n_al(n));
            if (rc) return rc;
        }
    }
    for (uint32_t i = 0; i < m->nsend; i++)
        for (uint32_t k = 0; k < m->npeer; k++) {
            if (m->peer[k].index != m->send[i].peer || h->sock[k]) continue;
            void *sk = zmq_socket(n->ctx, ZMQ_DEALER);
            h->sock[k] = sk;
            if (!sk || spsw__sock_common(&n->net, sk, 0, 0) != 0 || spsw__sock_curve(&n->net, sk, 0) != 0 ||
                zmq_connect(sk, m->peer[k].endpoint) != 0) {
                snprintf(why, cap, "cannot connect to %s", m->peer[k].endpoint);
                return SPSW_ENET;
            }
        }
    return 0;
}

int spsw__halo_on_plan(spsw__halo_t **out, spsw_node_t *n, const spsw_volume_t *array, const spsw__rx_t *rx)
{
    char why[300] = "";
    if (*out || n->state != ST_READY || !n->insitu) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, "server", &rx->hdr, "HALO_PLAN when not a fresh in-situ rank");
        return 0;
    }
    if (n->mem) return spsw__nd_fail(n, SPSW_EUNSUPPORTED, "the halo exchange needs the ZeroMQ transport");
    spsw__halo_t *h = n_alloc(n, sizeof *h);
    if (!h) return spsw__nd_fail(n, SPSW_ENOMEM, "out of memory for the halo exchange");
    memset(h, 0, sizeof *h);
    spsw__wbuf_init(&h->w, n_al(n));
    h->plan = n_alloc(n, sizeof *h->plan);
    int rc = h->plan ? 0 : SPSW_ENOMEM;
    if (!rc && (spsw__dec_halo_plan(rx->payload, rx->plen, &n->net.lim, h->plan) != 0 ||
                h->plan->session != n->as.session)) {
        spsw__halo_destroy(h, n);
        spsw__drop(&n->net, SPSW__R_FIELDS, "server", &rx->hdr, "bad HALO_PLAN");
        return 0;
    }
    h->array = array;
    if (!rc) rc = spsw_volume_get_desc(array, &h->ad);
    h->vs = spsw_dtype_size(h->ad.dtype);
    spsw_box_ghost(&n->as.owned, n->as.domain, &h->ghost);
    if (!rc) rc = plan_check(n, h, why, sizeof why);
    if (!rc) rc = plan_setup(n, h, why, sizeof why);
    if (rc) {
        spsw__halo_destroy(h, n);
        rc = spsw__nd_fail(n, rc, "halo exchange refused: %s", why[0] ? why : spsw_strerror(rc));
        spsw__nd_send_error(n, 0, rc, n->errmsg); /* start-up fails at the server, naming this rank */
        return rc;
    }
    if (h->npc) n->halo = h; /* frames render the box in pieces */
    spsw__log(&n->net, SPSW_LOG_INFO, "halo exchange: receives %u slabs, sends %u; %d pieces, rims of %zu bytes",
              (unsigned)h->plan->nrecv, (unsigned)h->plan->nsend, h->npc, h->stage_bytes);
    *out = h;
    return 0;
}

int spsw__halo_on_msg(spsw__halo_t *h, spsw_node_t *n, const spsw__rx_t *rx, const char *from)
{
    spsw__msg_halo_t m;
    if (!h) {
        spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "HALO without a halo plan");
        return 0;
    }
    if (spsw__dec_halo(rx->payload, rx->plen, &m) != 0 || m.session != n->as.session || m.dtype != (uint8_t)h->ad.dtype) {
        spsw__drop(&n->net, SPSW__R_FIELDS, from, &rx->hdr, "bad HALO");
        return 0;
    }
    for (uint32_t i = 0; i < h->plan->nrecv; i++) {
        hrecv_t *r = &h->recv[i];
        if (r->from != rx->hdr.sender || memcmp(&r->box, &m.box, sizeof m.box) != 0 || m.len != r->bytes) continue;
        memcpy(r->buf, m.data, m.len);
        r->have = 1;
        r->frame = rx->hdr.frame;
        r->step = m.step;
        h->bytes_recv += m.len;
        return 0;
    }
    spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, &rx->hdr, "not a slab this rank receives");
    return 0;
}

static int halo_send(spsw__halo_t *h, spsw_node_t *n, uint64_t step)
{
    const view_t av = array_view(h);
    for (uint32_t i = 0; i < h->plan->nsend; i++) {
        const spsw__halo_ent_t *e = &h->plan->send[i];
        const size_t bytes = (size_t)vox(&e->box) * h->vs;
        if (bytes > h->tmp_cap) {
            n_free(n, h->tmp);
            h->tmp = n_alloc(n, bytes);
            h->tmp_cap = h->tmp ? bytes : 0;
            if (!h->tmp) return SPSW_ENOMEM;
        }
        const view_t dv = packed(h->tmp, h->tmp, &e->box, h->vs);
        copy_box(&dv, &av, &e->box, h->vs);
        const spsw__msg_halo_t hm = {n->as.session, step, e->box, (uint8_t)h->ad.dtype, h->tmp, bytes};
        h->w.len = 0;
        spsw__enc_halo(&h->w, n->frame, n->as.index, &hm);
        if (h->w.err) return h->w.err;
        void *sk = NULL;
        for (uint32_t k = 0; k < h->plan->npeer; k++)
            if (h->plan->peer[k].index == e->peer) sk = h->sock[k];
        int rc = sk ? spsw__send(&n->net, sk, NULL, 0, h->w.p, h->w.len, spsw__nd_send_deadline(n)) : SPSW_ENET;
        if (rc) { /* the receiver's frame is skipped; this rank's may still render */
            char nm[300];
            spsw__log(&n->net, SPSW_LOG_WARN, "frame %u: halo slab for %s not sent: %s", (unsigned)n->frame,
                      spsw__halo_peer_name(h, e->peer, nm, sizeof nm), spsw_strerror(rc));
            continue;
        }
        h->bytes_sent += bytes;
    }
    return 0;
}

/* The first slab still missing for (frame, step), or -1. */
static int missing(const spsw__halo_t *h, uint32_t frame, uint64_t step)
{
    for (uint32_t i = 0; i < h->plan->nrecv; i++)
        if (!h->recv[i].have || h->recv[i].frame != frame || h->recv[i].step != step) return (int)i;
    return -1;
}

/* What the peer inbox holds now: slabs, and images of this frame, the
 * tree's or binary swap's (kept for after the render: the frame counts as
 * held meanwhile). */
static int drain_peers(spsw__halo_t *h, spsw_node_t *n)
{
    const int held = n->held;
    n->held = 1;
    int rc = 0;
    for (;;) {
        spsw__rx_t rx;
        int g = spsw__recv(&n->net, n->peer, 1, &rx, "a peer");
        if (g < 0) {
            rc = spsw__nd_fail(n, g, "receive from peers failed");
            break;
        }
        if (g == 0) {
            int ev = 0;
            size_t sz = sizeof ev;
            if (zmq_getsockopt(n->peer, ZMQ_EVENTS, &ev, &sz) != 0 || !(ev & ZMQ_POLLIN)) break;
            continue;
        }
        char from[48];
        snprintf(from, sizeof from, "node %d", (int)rx.hdr.sender);
        if (rx.hdr.type == SPSW__MSG_HALO) rc = spsw__halo_on_msg(h, n, &rx, from);
        else if (rx.hdr.type == SPSW__MSG_IMAGE) rc = spsw__nd_on_peer_image(n, &rx, from);
        else if (rx.hdr.type == SPSW__MSG_SWAP_IMAGE) rc = spsw__nd_on_swap_image(n, &rx, from);
        else spsw__drop(&n->net, SPSW__DROP_UNEXPECTED, from, &rx.hdr, "not a peer message");
        spsw__rx_close(&rx);
        if (rc) break;
    }
    n->held = held;
    return rc;
}

int spsw__halo_exchange(spsw__halo_t *h, spsw_node_t *n, uint64_t step, double until, char *msg, size_t cap)
{
    if (!h) return 0;
    /* the array of this step (a simulation hands a new pointer every step) */
    int rc = spsw_volume_get_desc(h->array, &h->ad);
    if (!rc) rc = halo_send(h, n, step);
    if (rc) {
        snprintf(msg, cap, "halo exchange: %s", spsw_strerror(rc));
        return rc;
    }
    int k;
    while ((k = missing(h, n->frame, step)) >= 0) {
        rc = drain_peers(h, n);
        if (rc) {
            snprintf(msg, cap, "halo exchange: %s", n->errmsg);
            return rc;
        }
        if (missing(h, n->frame, step) < 0) break;
        const double left = until - spsw__now_ms();
        if (left <= 0) {
            char nm[300], b1[96];
            snprintf(msg, cap, "in situ: frame %u skipped: the halo slab %s of step %llu from %s did not arrive "
                     "within the step's budget (stall_ms)", (unsigned)n->frame, box_s(&h->recv[k].box, b1, sizeof b1),
                     (unsigned long long)step, spsw__halo_peer_name(h, h->recv[k].from, nm, sizeof nm));
            return SPSW_ETIMEOUT;
        }
        zmq_pollitem_t it[2] = {{n->peer, 0, ZMQ_POLLIN, 0}, {n->zap, 0, ZMQ_POLLIN, 0}};
        long ms = (long)left + 1;
        if (zmq_poll(it, n->zap ? 2 : 1, ms > 20 ? 20 : ms) < 0 && zmq_errno() != EINTR) {
            snprintf(msg, cap, "halo exchange: poll failed: %s", zmq_strerror(zmq_errno()));
            return SPSW_ENET;
        }
        if (n->zap) spsw__zap_serve(&n->net, n->zap); /* a neighbour's CURVE handshake */
    }
    /* the rims: the array's layers next to them, then the slabs */
    spsw_box_t ab, part;
    array_box(h, &ab);
    const view_t av = array_view(h);
    for (int i = 0; i < h->npc; i++) {
        hrim_t *rm = &h->rim[i];
        if (!rm->vol) continue;
        const view_t sv = packed(rm->buf, rm->buf, &rm->ghost, h->vs);
        if (spsw_box_meet(&ab, &rm->ghost, &part)) copy_box(&sv, &av, &part, h->vs);
        for (uint32_t j = 0; j < h->plan->nrecv; j++) {
            const view_t rv = packed(h->recv[j].buf, h->recv[j].buf, &h->recv[j].box, h->vs);
            if (spsw_box_meet(&h->recv[j].box, &rm->ghost, &part)) copy_box(&sv, &rv, &part, h->vs);
        }
        rc = spsw_volume_touch(rm->vol);
        if (rc) return rc;
    }
    return 0;
}

int spsw__halo_render(spsw__halo_t *h, spsw_node_t *n, int ray, spsw_plane_t *acc)
{
    int ord[SPSW_BOX_PIECES_MAX];
    int rc = spsw_box_pieces_order(h->pc, h->npc, &n->f, ord);
    for (int q = 0; q < h->npc && !rc; q++) {
        const int i = ord[q];
        const spsw_volume_t *v = i == h->interior ? h->array : h->rim[i].vol;
        const spsw_box_t *b = &h->pc[i];
        spsw_plane_t *dst = acc; /* the front piece straight into the image (cleared by the render) */
        if (q > 0) {             /* the others over their footprints, then merged behind */
            spsw_rect_t fp;
            rc = ray ? spsw_raycast_footprint(&n->f, b, &fp) : spsw_box_footprint(&n->f, b, &fp);
            if (rc || fp.w <= 0 || fp.h <= 0) continue;
            const size_t need = (size_t)fp.w * (size_t)fp.h * 4;
            if (need > h->img_cap) {
                n_free(n, h->img.rgba);
                h->img.rgba = n_alloc(n, need * sizeof(float));
                h->img_cap = h->img.rgba ? need : 0;
                if (!h->img.rgba) return SPSW_ENOMEM;
            }
            h->img.x = fp.x;
            h->img.y = fp.y;
            h->img.w = fp.w;
            h->img.h = fp.h;
            h->img.stride = 4 * (size_t)fp.w;
            dst = &h->img;
        }
        rc = ray ? spsw_raycast_box(n->r, v, &n->f, b, n->h_step, dst) : spsw_render_box(n->r, v, &n->f, b, dst);
        if (!rc && dst != acc) rc = spsw_plane_merge_mode(acc, dst, 0, n->h_mode);
    }
    return rc;
}

void spsw__halo_stats(const spsw__halo_t *h, uint64_t *sent, uint64_t *recv, size_t *stage)
{
    *sent = h ? h->bytes_sent : 0;
    *recv = h ? h->bytes_recv : 0;
    *stage = h ? h->stage_bytes : 0;
}
