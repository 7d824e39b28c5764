/* kd partition of a domain into boxes; the kd tree is the BSP tree and the
 * compositing tree. */
#include <stdio.h>
#include <string.h>

#include "internal.h"

static long long box_voxels(const spsw_box_t *b)
{
    return (long long)(b->hi[0] - b->lo[0]) * (b->hi[1] - b->lo[1]) * (b->hi[2] - b->lo[2]);
}

/* Voxels of a domain (each side >= 2): -1 when the product exceeds 2^62,
 * which keeps box_voxels of any box inside it, and sums of those up to the
 * total plus one more box, free of overflow. */
#define MAX_DOMAIN_VOXELS (1LL << 62)
static long long domain_voxels(const int domain[3])
{
    long long total = 1;
    for (int d = 0; d < 3; d++) {
        if (total > MAX_DOMAIN_VOXELS / domain[d]) return -1;
        total *= domain[d];
    }
    return total;
}

typedef struct {
    spsw_partition_t *p;
    int next_node, next_box;
} build_t;

static int kd_split(build_t *bt, spsw_box_t box, int n, int parent)
{
    spsw_partition_t *p = bt->p;
    int id = bt->next_node++;
    spsw_kdnode_t *nd = &p->nodes[id];
    nd->parent = parent;
    nd->first = bt->next_box;
    nd->count = n;
    if (n == 1) {
        nd->axis = -1;
        nd->cut = 0;
        nd->child[0] = nd->child[1] = -1;
        nd->box = bt->next_box;
        p->boxes[bt->next_box++] = box;
        return SPSW_OK;
    }
    int axis = 0;
    for (int d = 1; d < 3; d++)
        if (box.hi[d] - box.lo[d] > box.hi[axis] - box.lo[axis]) axis = d;
    int len = box.hi[axis] - box.lo[axis];
    if (len < 2) return SPSW_ERANGE;
    int nl = n / 2, nr = n - nl;
    int cut = box.lo[axis] + (int)(((long long)len * nl + n / 2) / n);
    if (cut <= box.lo[axis]) cut = box.lo[axis] + 1;
    if (cut >= box.hi[axis]) cut = box.hi[axis] - 1;
    spsw_box_t l = box, r = box;
    l.hi[axis] = cut;
    r.lo[axis] = cut;
    if (box_voxels(&l) < nl || box_voxels(&r) < nr) return SPSW_ERANGE;
    nd->axis = axis;
    nd->cut = cut;
    nd->box = -1;
    nd->child[0] = bt->next_node;
    int rc = kd_split(bt, l, nl, id);
    if (rc < 0) return rc;
    p->nodes[id].child[1] = bt->next_node;
    return kd_split(bt, r, nr, id);
}

static int alloc_partition(spsw_partition_t **out, const int domain[3], int n,
                           const spsw_allocator_t *alloc)
{
    spsw_partition_t *p = spsw__calloc(alloc, 1, sizeof *p);
    if (!p) return SPSW_ENOMEM;
    spsw__alloc_copy(&p->alloc, alloc);
    p->n = n;
    p->n_nodes = 2 * n - 1;
    memcpy(p->domain, domain, sizeof p->domain);
    p->boxes = spsw__calloc(alloc, (size_t)n, sizeof *p->boxes);
    p->nodes = spsw__calloc(alloc, (size_t)p->n_nodes, sizeof *p->nodes);
    if (!p->boxes || !p->nodes) {
        spsw_partition_destroy(p);
        return SPSW_ENOMEM;
    }
    *out = p;
    return SPSW_OK;
}

SPSW_API int spsw_partition_create_region(spsw_partition_t **out, const int domain[3],
                                          const spsw_box_t *region, int n,
                                          const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (!domain || !region || n < 1) return SPSW_EINVAL;
    for (int d = 0; d < 3; d++)
        if (domain[d] < 2 || region->lo[d] < 0 || region->hi[d] > domain[d] || region->lo[d] >= region->hi[d])
            return SPSW_EINVAL;
    if (domain_voxels(domain) < 0) return SPSW_ERANGE; /* then no box product overflows */
    long long total = box_voxels(region);
    if (total < 0 || n > total || n > (1 << 24)) return SPSW_ERANGE;
    spsw_partition_t *p;
    int rc = alloc_partition(&p, domain, n, alloc);
    if (rc < 0) return rc;
    build_t bt = {p, 0, 0};
    rc = kd_split(&bt, *region, n, -1);
    if (rc < 0) {
        spsw_partition_destroy(p);
        return rc;
    }
    *out = p;
    return SPSW_OK;
}

SPSW_API int spsw_partition_create(spsw_partition_t **out, const int domain[3], int n,
                                   const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (!domain) return SPSW_EINVAL;
    for (int d = 0; d < 3; d++)
        if (domain[d] < 2) return SPSW_EINVAL;
    if (domain_voxels(domain) < 0) return SPSW_ERANGE; /* (a product of ints overflowed here) */
    spsw_box_t whole = {{0, 0, 0}, {domain[0], domain[1], domain[2]}};
    return spsw_partition_create_region(out, domain, &whole, n, alloc);
}

/* ---- BSP over given boxes: recursive guillotine cuts ---- */
typedef struct {
    spsw_partition_t *p;
    const spsw_box_t *in;
    int *idx;              /* permutation buffer */
    int next_node;
    char *err;
    size_t errlen;
} gbuild_t;

static int guillotine(gbuild_t *g, int *ids, int n, spsw_box_t region, int parent, int *node_out)
{
    spsw_partition_t *p = g->p;
    int id = g->next_node++;
    spsw_kdnode_t *nd = &p->nodes[id];
    *node_out = id;
    nd->parent = parent;
    nd->count = n;
    if (n == 1) {
        nd->axis = -1;
        nd->child[0] = nd->child[1] = -1;
        nd->box = ids[0];
        nd->first = ids[0];
        return SPSW_OK;
    }
    /* try every axis and every box face as a cut that separates the set */
    for (int axis = 0; axis < 3; axis++) {
        for (int c = 0; c < n; c++) {
            int cut = g->in[ids[c]].lo[axis];
            if (cut <= region.lo[axis] || cut >= region.hi[axis]) continue;
            int ok = 1, nl = 0;
            for (int m = 0; m < n && ok; m++) {
                const spsw_box_t *b = &g->in[ids[m]];
                if (b->hi[axis] <= cut) nl++;
                else if (b->lo[axis] < cut) ok = 0;
            }
            if (!ok || nl == 0 || nl == n) continue;
            /* stable partition: left boxes first */
            int *tmp = g->idx, a = 0, b = nl;
            for (int m = 0; m < n; m++) {
                if (g->in[ids[m]].hi[axis] <= cut) tmp[a++] = ids[m];
                else tmp[b++] = ids[m];
            }
            memcpy(ids, tmp, sizeof(int) * (size_t)n);
            nd->axis = axis;
            nd->cut = cut;
            nd->box = -1;
            spsw_box_t l = region, r = region;
            l.hi[axis] = cut;
            r.lo[axis] = cut;
            int cl, cr;
            int rc = guillotine(g, ids, nl, l, id, &cl);
            if (rc < 0) return rc;
            rc = guillotine(g, ids + nl, n - nl, r, id, &cr);
            if (rc < 0) return rc;
            nd = &p->nodes[id];
            nd->child[0] = cl;
            nd->child[1] = cr;
            return SPSW_OK;
        }
    }
    spsw__seterr(g->err, g->errlen,
                 "boxes %d and %d (and %d others) admit no splitting plane: not a guillotine decomposition",
                 ids[0], ids[1], n - 2);
    return SPSW_EDECOMP;
}

SPSW_API int spsw_partition_from_boxes(spsw_partition_t **out, const int domain[3],
                                       const spsw_box_t *boxes, int n,
                                       const spsw_allocator_t *alloc, char *err, size_t errlen)
{
    if (err && errlen) err[0] = 0;
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (!domain || !boxes || n < 1 || n > 4096) return SPSW_EINVAL;
    long long sum = 0;
    for (int d = 0; d < 3; d++)
        if (domain[d] < 2) return SPSW_EINVAL;
    long long total = domain_voxels(domain);
    if (total < 0) {
        spsw__seterr(err, errlen, "domain %dx%dx%d has more than 2^62 voxels", domain[0], domain[1],
                     domain[2]);
        return SPSW_ERANGE;
    }
    for (int i = 0; i < n; i++) {
        const spsw_box_t *b = &boxes[i];
        for (int d = 0; d < 3; d++)
            if (b->lo[d] < 0 || b->hi[d] > domain[d] || b->lo[d] >= b->hi[d]) {
                spsw__seterr(err, errlen, "box %d [%d,%d)x[%d,%d)x[%d,%d) is empty or outside the domain %dx%dx%d",
                             i, b->lo[0], b->hi[0], b->lo[1], b->hi[1], b->lo[2], b->hi[2], domain[0],
                             domain[1], domain[2]);
                return SPSW_EDECOMP;
            }
        /* each box <= total <= 2^62; past the total (an overlap, reported
         * below) the sum stays at total + 1 instead of overflowing */
        long long bv = box_voxels(b);
        sum = bv > total - sum ? total + 1 : sum + bv;
    }
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) {
            int inter = 1;
            for (int d = 0; d < 3; d++)
                if (boxes[i].hi[d] <= boxes[j].lo[d] || boxes[j].hi[d] <= boxes[i].lo[d]) inter = 0;
            if (inter) {
                spsw__seterr(err, errlen, "boxes %d and %d overlap", i, j);
                return SPSW_EDECOMP;
            }
        }
    if (sum != total) {
        spsw__seterr(err, errlen, "the %d boxes cover %lld of %lld voxels: the decomposition has a gap",
                     n, sum, total);
        return SPSW_EDECOMP;
    }
    spsw_partition_t *p;
    int rc = alloc_partition(&p, domain, n, alloc);
    if (rc < 0) return rc;
    memcpy(p->boxes, boxes, sizeof *boxes * (size_t)n);
    int *ids = spsw__calloc(alloc, 2 * (size_t)n, sizeof(int));
    if (!ids) {
        spsw_partition_destroy(p);
        return SPSW_ENOMEM;
    }
    for (int i = 0; i < n; i++) ids[i] = i;
    gbuild_t g = {p, boxes, ids + n, 0, err, errlen};
    spsw_box_t whole = {{0, 0, 0}, {domain[0], domain[1], domain[2]}};
    int root;
    rc = guillotine(&g, ids, n, whole, -1, &root);
    /* first/count: position in the tree-order leaf list */
    if (rc == SPSW_OK) {
        int *pos = ids + n; /* reuse: ids[] now holds boxes in tree order */
        for (int i = 0; i < n; i++) pos[ids[i]] = i;
        for (int i = 0; i < p->n_nodes; i++) {
            spsw_kdnode_t *nd = &p->nodes[i];
            int m = i;
            while (p->nodes[m].axis >= 0) m = p->nodes[m].child[0];
            nd->first = pos[p->nodes[m].box];
        }
    }
    spsw__free(alloc, ids);
    if (rc < 0) {
        spsw_partition_destroy(p);
        return rc;
    }
    *out = p;
    return SPSW_OK;
}

SPSW_API void spsw_partition_destroy(spsw_partition_t *p)
{
    if (!p) return;
    spsw_allocator_t a = p->alloc;
    spsw__free(&a, p->boxes);
    spsw__free(&a, p->nodes);
    spsw__free(&a, p);
}

SPSW_API int spsw_partition_count(const spsw_partition_t *p) { return p ? p->n : SPSW_EINVAL; }
SPSW_API int spsw_partition_node_count(const spsw_partition_t *p) { return p ? p->n_nodes : SPSW_EINVAL; }

SPSW_API int spsw_partition_get_domain(const spsw_partition_t *p, int domain[3])
{
    if (!p || !domain) return SPSW_EINVAL;
    memcpy(domain, p->domain, sizeof p->domain);
    return SPSW_OK;
}

SPSW_API void spsw_box_ghost(const spsw_box_t *b, const int domain[3], spsw_box_t *g)
{
    for (int d = 0; d < 3; d++) {
        g->lo[d] = b->lo[d] > 0 ? b->lo[d] - 1 : 0;
        g->hi[d] = (long long)b->hi[d] + 2 < domain[d] ? b->hi[d] + 2 : domain[d]; /* voxel hi+1 inclusive */
    }
}

SPSW_API int spsw_partition_box(const spsw_partition_t *p, int i, spsw_box_t *owned, spsw_box_t *ghost)
{
    if (!p || i < 0 || i >= p->n) return SPSW_EINVAL;
    if (owned) *owned = p->boxes[i];
    if (ghost) spsw_box_ghost(&p->boxes[i], p->domain, ghost);
    return SPSW_OK;
}

SPSW_API int spsw_partition_node(const spsw_partition_t *p, int i, spsw_kdnode_t *out)
{
    if (!p || !out || i < 0 || i >= p->n_nodes) return SPSW_EINVAL;
    *out = p->nodes[i];
    return SPSW_OK;
}

SPSW_API int spsw_partition_front_child(const spsw_partition_t *p, int node, const spsw_factor_t *f)
{
    if (!p || !f || node < 0 || node >= p->n_nodes || p->nodes[node].axis < 0) return SPSW_EINVAL;
    const spsw_kdnode_t *nd = &p->nodes[node];
    if (f->camera.projection == SPSW_PERSPECTIVE)
        return f->eye[nd->axis] < (double)nd->cut ? 0 : 1;
    return f->dir[nd->axis] >= 0 ? 0 : 1;
}

static void order_rec(const spsw_partition_t *p, int node, const spsw_factor_t *f, int *order, int *n)
{
    const spsw_kdnode_t *nd = &p->nodes[node];
    if (nd->axis < 0) {
        order[(*n)++] = nd->box;
        return;
    }
    int fc = spsw_partition_front_child(p, node, f);
    order_rec(p, nd->child[fc], f, order, n);
    order_rec(p, nd->child[1 - fc], f, order, n);
}

SPSW_API int spsw_partition_order(const spsw_partition_t *p, const spsw_factor_t *f, int *order)
{
    if (!p || !f || !order) return SPSW_EINVAL;
    for (int d = 0; d < 3; d++)
        if (f->domain[d] != p->domain[d]) return SPSW_EINVAL;
    int n = 0;
    order_rec(p, 0, f, order, &n);
    return SPSW_OK;
}
