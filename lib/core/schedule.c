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
