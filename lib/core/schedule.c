/* The compositing schedule: who merges which subtree's image with whom, in
 * which BSP order (see spsw.h, "The compositing schedule").  Pure functions
 * of the partition; the transport (lib/net) only executes them. */
#include "internal.h"

SPSW_API int spsw_partition_representative(const spsw_partition_t *p, int k)
{
    if (!p || k < 0 || k >= p->n_nodes) return SPSW_EINVAL;
    for (int steps = 0; steps <= p->n_nodes; steps++) {
        const spsw_kdnode_t *nd = &p->nodes[k];
        if (nd->child[0] < 0) return nd->box;
        k = nd->child[0];
    }
    return SPSW_EINVAL; /* not a tree */
}

SPSW_API int spsw_partition_subtree_box(const spsw_partition_t *p, int k, spsw_box_t *out)
{
    if (!p || !out || k < 0 || k >= p->n_nodes) return SPSW_EINVAL;
    spsw_box_t b = {{0, 0, 0}, {p->domain[0], p->domain[1], p->domain[2]}};
    /* walk up: every ancestor's cut bounds the subtree on one side */
    int c = k;
    for (int steps = 0; steps <= p->n_nodes && p->nodes[c].parent >= 0; steps++) {
        const int up = p->nodes[c].parent;
        const spsw_kdnode_t *pn = &p->nodes[up];
        const int a = pn->axis;
        if (pn->child[0] == c) {
            if (pn->cut < b.hi[a]) b.hi[a] = pn->cut;
        } else {
            if (pn->cut > b.lo[a]) b.lo[a] = pn->cut;
        }
        c = up;
    }
    *out = b;
    return SPSW_OK;
}

static int leaf_of(const spsw_partition_t *p, int box)
{
    for (int k = 0; k < p->n_nodes; k++)
        if (p->nodes[k].child[0] < 0 && p->nodes[k].box == box) return k;
    return -1;
}

SPSW_API int spsw_partition_schedule(const spsw_partition_t *p, int box, spsw_schedule_t *out)
{
    if (!p || !out || box < 0 || box >= p->n) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    out->box = box;
    out->leaf = leaf_of(p, box);
    out->target = -1;
    if (out->leaf < 0) return SPSW_EINVAL;
    int cur = out->leaf;
    for (int steps = 0; steps <= p->n_nodes; steps++) {
        const int up = p->nodes[cur].parent;
        if (up < 0) return SPSW_OK; /* the root's representative: final image */
        const spsw_kdnode_t *pn = &p->nodes[up];
        if (pn->child[0] != cur) { /* child[1]: send to the parent's representative */
            out->target = spsw_partition_representative(p, pn->child[0]);
            out->target_kdnode = cur;
            return out->target >= 0 ? SPSW_OK : SPSW_EINVAL;
        }
        if (out->nmerge >= SPSW_MAX_MERGES) return SPSW_ERANGE;
        spsw_merge_step_t *m = &out->merge[out->nmerge++];
        m->kdnode = up;
        m->child = pn->child[1];
        m->from = spsw_partition_representative(p, pn->child[1]);
        if (m->from < 0) return SPSW_EINVAL;
        cur = up;
    }
    return SPSW_EINVAL; /* not a tree */
}

/* ---- binary swap */
static int depth_of(const spsw_partition_t *p, int k)
{
    int d = 0;
    for (int steps = 0; steps <= p->n_nodes && p->nodes[k].parent >= 0; steps++) {
        k = p->nodes[k].parent;
        d++;
    }
    return d;
}

/* The virtual leaf of the perfect tree at depth vd under node k by the
 * child path of `from` below `top` (the partner's position). */
static int mirror(const spsw_partition_t *p, int from, int top, int other)
{
    int path[64], n = 0;
    for (int c = from; c != top && n < 64; c = p->nodes[c].parent) {
        const int up = p->nodes[c].parent;
        if (up < 0) return -1;
        path[n++] = p->nodes[up].child[0] == c ? 0 : 1;
    }
    /* path[n-1] is the step below top (the side), then down to `from` */
    int k = other;
    for (int i = n - 2; i >= 0; i--) {
        if (p->nodes[k].axis < 0) return -1;
        k = p->nodes[k].child[path[i]];
    }
    return k;
}

SPSW_API int spsw_partition_swap_schedule(const spsw_partition_t *p, int box, spsw_swap_schedule_t *out)
{
    if (!p || !out || box < 0 || box >= p->n) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    out->box = box;
    out->fold_to = out->fold_from = -1;
    out->fold_kdnode = -1;
    /* leaves on at most two depths, the deeper ones in sibling pairs */
    int lo = 1 << 30, hi = -1;
    for (int k = 0; k < p->n_nodes; k++)
        if (p->nodes[k].axis < 0) {
            const int d = depth_of(p, k);
            if (d < lo) lo = d;
            if (d > hi) hi = d;
        }
    if (hi - lo > 1 || hi >= SPSW_MAX_MERGES) return SPSW_EINVAL;
    const int vd = lo == hi ? hi : hi - 1; /* depth of the perfect tree's leaves */
    if (hi > lo)
        for (int k = 0; k < p->n_nodes; k++)
            if (p->nodes[k].axis < 0 && depth_of(p, k) == hi) {
                const spsw_kdnode_t *pn = &p->nodes[p->nodes[k].parent];
                if (p->nodes[pn->child[0]].axis >= 0 || p->nodes[pn->child[1]].axis >= 0) return SPSW_EINVAL;
            }
    const int leaf = leaf_of(p, box);
    if (leaf < 0) return SPSW_EINVAL;
    int v = leaf;
    if (depth_of(p, leaf) > vd) { /* a deepest pair: fold */
        const int up = p->nodes[leaf].parent;
        const spsw_kdnode_t *pn = &p->nodes[up];
        if (pn->child[1] == leaf) {
            out->fold_to = p->nodes[pn->child[0]].box;
            out->fold_kdnode = up;
            return SPSW_OK; /* no part in the rounds */
        }
        out->fold_from = p->nodes[pn->child[1]].box;
        out->fold_kdnode = up;
        v = up;
    }
    /* rounds, bottom-up: at each ancestor the virtual leaf at the same place
     * in the other child */
    for (int c = v; p->nodes[c].parent >= 0;) {
        const int up = p->nodes[c].parent;
        const spsw_kdnode_t *pn = &p->nodes[up];
        const int side = pn->child[0] == c ? 0 : 1;
        const int w = mirror(p, v, up, pn->child[1 - side]);
        if (w < 0) return SPSW_EINVAL;
        const int partner = spsw_partition_representative(p, w);
        if (partner < 0 || out->nrounds >= SPSW_MAX_MERGES) return SPSW_EINVAL;
        spsw_swap_round_t *r = &out->round[out->nrounds++];
        r->kdnode = up;
        r->partner = partner;
        r->keep = side;
        c = up;
    }
    out->pieces = 1 << out->nrounds;
    return SPSW_OK;
}

SPSW_API void spsw_rect_half(const spsw_rect_t *r, int which, spsw_rect_t *out)
{
    if (!r || !out) return;
    *out = *r;
    if (r->w >= r->h) {
        const int a = r->w / 2;
        if (which) { out->x = r->x + a; out->w = r->w - a; }
        else out->w = a;
    } else {
        const int a = r->h / 2;
        if (which) { out->y = r->y + a; out->h = r->h - a; }
        else out->h = a;
    }
}

SPSW_API void spsw_swap_region(const spsw_swap_schedule_t *s, const spsw_rect_t *whole, int rounds, spsw_rect_t *out)
{
    if (!s || !whole || !out) return;
    spsw_rect_t r = *whole;
    for (int i = 0; i < rounds && i < s->nrounds; i++) {
        spsw_rect_t h;
        spsw_rect_half(&r, s->round[i].keep, &h);
        r = h;
    }
    *out = r;
}
