/* The halo-exchange schedule of an in-situ decomposition (spsw.h, "Halo
 * exchange"): for every rank, the slabs of its ghost range that its array
 * lacks, each named with the rank that owns it.  A pure function of the
 * declared boxes: computed once at start-up, reused every step. */
#include <stdlib.h>

#include "internal.h"

static long long box_voxels(const spsw_box_t *b)
{
    long long v = 1;
    for (int k = 0; k < 3; k++) {
        if (b->hi[k] <= b->lo[k]) return 0;
        v *= (long long)(b->hi[k] - b->lo[k]);
    }
    return v;
}

SPSW_API int spsw_box_meet(const spsw_box_t *a, const spsw_box_t *b, spsw_box_t *out)
{
    if (!a || !b || !out) return 0;
    for (int k = 0; k < 3; k++) {
        out->lo[k] = a->lo[k] > b->lo[k] ? a->lo[k] : b->lo[k];
        out->hi[k] = a->hi[k] < b->hi[k] ? a->hi[k] : b->hi[k];
        if (out->lo[k] >= out->hi[k]) return 0;
    }
    return 1;
}

/* g minus a as at most 6 disjoint boxes (slabs cut axis by axis: below and
 * above a along x over all of g, then along y within a's x range, then
 * along z within a's x and y ranges).  Returns how many. */
static int box_minus(const spsw_box_t *g, const spsw_box_t *a, spsw_box_t out[6])
{
    spsw_box_t c;
    if (!spsw_box_meet(g, a, &c)) {
        out[0] = *g;
        return 1;
    }
    int n = 0;
    spsw_box_t rest = *g;
    for (int k = 0; k < 3; k++) {
        if (c.lo[k] > rest.lo[k]) {
            out[n] = rest;
            out[n++].hi[k] = c.lo[k];
        }
        if (c.hi[k] < rest.hi[k]) {
            out[n] = rest;
            out[n++].lo[k] = c.hi[k];
        }
        rest.lo[k] = c.lo[k];
        rest.hi[k] = c.hi[k];
    }
    return n;
}

static int slab_cmp(const void *pa, const void *pb)
{
    const spsw_halo_slab_t *a = pa, *b = pb;
    if (a->to != b->to) return a->to < b->to ? -1 : 1;
    if (a->from != b->from) return a->from < b->from ? -1 : 1;
    for (int k = 2; k >= 0; k--)
        if (a->box.lo[k] != b->box.lo[k]) return a->box.lo[k] < b->box.lo[k] ? -1 : 1;
    return 0;
}

#define BOXF "[%d,%d)x[%d,%d)x[%d,%d)"
#define BOXA(b) (b).lo[0], (b).hi[0], (b).lo[1], (b).hi[1], (b).lo[2], (b).hi[2]

static int check_args(const int domain[3], const spsw_box_t *owned, const spsw_box_t *array, int n, char *err,
                      size_t errlen)
{
    for (int k = 0; k < 3; k++)
        if (domain[k] < 1) {
            spsw__seterr(err, errlen, "domain[%d] = %d (>= 1 needed)", k, domain[k]);
            return SPSW_EINVAL;
        }
    for (int r = 0; r < n; r++)
        for (int k = 0; k < 3; k++) {
            if (owned[r].lo[k] < 0 || owned[r].hi[k] > domain[k] || owned[r].lo[k] >= owned[r].hi[k]) {
                spsw__seterr(err, errlen, "rank %d: owned box " BOXF " is empty or outside the domain %dx%dx%d", r,
                             BOXA(owned[r]), domain[0], domain[1], domain[2]);
                return SPSW_EINVAL;
            }
            if (array[r].lo[k] > owned[r].lo[k] || array[r].hi[k] < owned[r].hi[k]) {
                spsw__seterr(err, errlen, "rank %d: its array " BOXF " does not hold its owned box " BOXF, r,
                             BOXA(array[r]), BOXA(owned[r]));
                return SPSW_EINVAL;
            }
        }
    return SPSW_OK;
}

/* The slabs of one missing piece of rank r: its intersections with the
 * other ranks' owned boxes, which must cover it exactly once.  Appends to
 * out (when there is room) and counts in *count. */
static int piece_slabs(const spsw_box_t *piece, int r, const spsw_box_t *owned, int n, spsw_halo_slab_t *out,
                       int cap, long long *count, char *err, size_t errlen)
{
    long long covered = 0;
    const long long first = *count;
    for (int j = 0; j < n; j++) {
        spsw_box_t m;
        if (j == r || !spsw_box_meet(piece, &owned[j], &m)) continue;
        /* exactly once: no two owners share a voxel of the piece */
        for (long long q = first; q < *count && q < cap; q++) {
            spsw_box_t x;
            if (spsw_box_meet(&out[q].box, &m, &x)) {
                spsw__seterr(err, errlen, "ranks %d and %d both own " BOXF ", which rank %d needs", out[q].from, j,
                             BOXA(x), r);
                return SPSW_EDECOMP;
            }
        }
        if (*count < cap) {
            out[*count].box = m;
            out[*count].from = j;
            out[*count].to = r;
        }
        (*count)++;
        covered += box_voxels(&m);
    }
    if (covered != box_voxels(piece)) {
        spsw__seterr(err, errlen, "rank %d needs " BOXF " (its ghost range beyond its array), but the other ranks own "
                     "%lld of its %lld voxels", r, BOXA(*piece), covered, box_voxels(piece));
        return SPSW_EDECOMP;
    }
    return SPSW_OK;
}

SPSW_API int spsw_halo_schedule(const int domain[3], const spsw_box_t *owned, const spsw_box_t *array, int n,
                                spsw_halo_slab_t *slabs, int cap, int *count, char *err, size_t errlen)
{
    if (err && errlen) err[0] = '\0';
    if (count) *count = 0;
    if (!domain || !owned || !array || !count || n < 1 || cap < 0 || (cap > 0 && !slabs)) return SPSW_EINVAL;
    int rc = check_args(domain, owned, array, n, err, errlen);
    if (rc) return rc;
    /* the overlap check reads back what was written: count past cap only
     * after a first pass that fits (a size query is the same walk) */
    spsw_halo_slab_t *out = slabs;
    long long total = 0;
    for (int r = 0; r < n; r++) {
        spsw_box_t ghost, pieces[6];
        spsw_box_ghost(&owned[r], domain, &ghost);
        const int np = box_minus(&ghost, &array[r], pieces);
        for (int p = 0; p < np; p++) {
            rc = piece_slabs(&pieces[p], r, owned, n, out, cap, &total, err, errlen);
            if (rc) return rc;
        }
        if (total > INT32_MAX) return SPSW_ERANGE;
    }
    *count = (int)total;
    if (total > cap) return cap == 0 ? SPSW_OK : SPSW_ERANGE;
    if (total > 1) qsort(out, (size_t)total, sizeof *out, slab_cmp);
    return SPSW_OK;
}

SPSW_API long long spsw_halo_voxels(const spsw_halo_slab_t *slabs, int count, int rank, int sent)
{
    if (!slabs || count < 0) return 0;
    long long v = 0;
    for (int i = 0; i < count; i++)
        if ((sent ? slabs[i].from : slabs[i].to) == rank) v += box_voxels(&slabs[i].box);
    return v;
}

/* ---- rendering a box from an array that lacks part of its ghost range */

SPSW_API int spsw_box_pieces(const spsw_box_t *owned, const spsw_box_t *array, const int domain[3],
                             spsw_box_t out[SPSW_BOX_PIECES_MAX], int *n)
{
    if (n) *n = 0;
    if (!owned || !array || !domain || !out || !n) return SPSW_EINVAL;
    for (int k = 0; k < 3; k++)
        if (domain[k] < 1 || owned->lo[k] < 0 || owned->hi[k] > domain[k] || owned->lo[k] >= owned->hi[k] ||
            array->lo[k] > owned->lo[k] || array->hi[k] < owned->hi[k])
            return SPSW_EINVAL;
    /* the interior: the largest sub-box whose ghost range (one below, two
     * above, clipped to the domain) lies in the array */
    spsw_box_t in;
    for (int k = 0; k < 3; k++) {
        const int lo = owned->lo[k], hi = owned->hi[k];
        in.lo[k] = lo == 0 || lo - 1 >= array->lo[k] ? lo : array->lo[k] + 1;
        const int ghi = hi + 2 < domain[k] ? hi + 2 : domain[k];
        in.hi[k] = ghi <= array->hi[k] ? hi : array->hi[k] - 2;
        if (in.lo[k] > hi) in.lo[k] = hi;
        if (in.hi[k] < in.lo[k]) in.hi[k] = in.lo[k];
    }
    /* the rims, cut axis by axis around it (a guillotine) */
    int m = 0;
    spsw_box_t rest = *owned;
    for (int k = 0; k < 3; k++) {
        if (in.lo[k] > rest.lo[k]) {
            out[m] = rest;
            out[m++].hi[k] = in.lo[k];
        }
        if (in.hi[k] < rest.hi[k]) {
            out[m] = rest;
            out[m++].lo[k] = in.hi[k];
        }
        rest.lo[k] = in.lo[k];
        rest.hi[k] = in.hi[k];
        if (rest.lo[k] >= rest.hi[k]) break; /* no interior: the rims so far tile the box */
    }
    if (box_voxels(&rest) > 0) out[m++] = rest;
    *n = m;
    return SPSW_OK;
}

/* Which side of the plane x_axis = cut is in front: 0 the low side (the
 * rule of spsw_partition_front_child, whose child 0 is the low side). */
static int low_in_front(const spsw_factor_t *f, int axis, int cut)
{
    if (f->camera.projection == SPSW_PERSPECTIVE) return f->eye[axis] < (double)cut;
    return f->dir[axis] >= 0;
}

/* order[] gets the pieces idx[0..n) front to back, by recursive cuts. */
static int order_rec(const spsw_box_t *pc, int *idx, int n, const spsw_factor_t *f, int *order, int *at)
{
    if (n == 1) {
        order[(*at)++] = idx[0];
        return SPSW_OK;
    }
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < n; c++) {
            /* a cut at a piece's lower face that no piece straddles */
            const int cut = pc[idx[c]].lo[k];
            int low = 0, ok = 1;
            for (int j = 0; j < n && ok; j++) {
                if (pc[idx[j]].hi[k] <= cut) low++;
                else if (pc[idx[j]].lo[k] < cut) ok = 0;
            }
            if (!ok || low == 0 || low == n) continue;
            int tmp[SPSW_BOX_PIECES_MAX], a = 0, b = low;
            for (int j = 0; j < n; j++) tmp[pc[idx[j]].hi[k] <= cut ? a++ : b++] = idx[j];
            const int front_low = low_in_front(f, k, cut);
            int rc = order_rec(pc, front_low ? tmp : tmp + low, front_low ? low : n - low, f, order, at);
            if (!rc) rc = order_rec(pc, front_low ? tmp + low : tmp, front_low ? n - low : low, f, order, at);
            return rc;
        }
    return SPSW_EINVAL; /* not a guillotine */
}

SPSW_API int spsw_box_pieces_order(const spsw_box_t *pieces, int n, const spsw_factor_t *f, int *order)
{
    if (!pieces || !f || !order || n < 1 || n > SPSW_BOX_PIECES_MAX) return SPSW_EINVAL;
    for (int i = 0; i < n; i++)
        if (box_voxels(&pieces[i]) <= 0) return SPSW_EINVAL;
    int idx[SPSW_BOX_PIECES_MAX], at = 0;
    for (int i = 0; i < n; i++) idx[i] = i;
    return order_rec(pieces, idx, n, f, order, &at);
}
