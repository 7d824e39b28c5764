/* Partial images and the premultiplied "over" operator. */
#include <string.h>

#include "internal.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

SPSW_API int spsw_plane_alloc(spsw_plane_t *p, const spsw_rect_t *r, const spsw_allocator_t *alloc)
{
    if (!p || !r || r->w < 0 || r->h < 0) return SPSW_EINVAL;
    memset(p, 0, sizeof *p);
    if (!spsw__rect_valid(r->x, r->y, r->w, r->h)) return SPSW_ERANGE; /* x + w beyond INT32_MAX */
    p->x = r->x;
    p->y = r->y;
    p->w = r->w;
    p->h = r->h;
    p->stride = 4 * (size_t)r->w;
    if (r->w == 0 || r->h == 0) return SPSW_OK;
    size_t n;
    if (spsw__mul_size(p->stride, (size_t)r->h, &n)) return SPSW_ERANGE;
    p->rgba = spsw__calloc(alloc, n, sizeof(float));
    if (!p->rgba) return SPSW_ENOMEM;
    return SPSW_OK;
}

SPSW_API void spsw_plane_free(spsw_plane_t *p, const spsw_allocator_t *alloc)
{
    if (!p) return;
    spsw__free(alloc, p->rgba);
    p->rgba = NULL;
}

SPSW_API void spsw_plane_clear(spsw_plane_t *p)
{
    if (!p || !p->rgba) return;
    for (int y = 0; y < p->h; y++) memset(p->rgba + (size_t)y * p->stride, 0, sizeof(float) * 4 * (size_t)p->w);
}

SPSW_API void spsw_rect_union(const spsw_rect_t *a, const spsw_rect_t *b, spsw_rect_t *out)
{
    if (!out) return;
    /* Invalid rects (corner beyond INT32_MAX) count as empty; a union whose
     * width or height does not fit an int is returned empty too: a plane
     * that should contain the inputs then does not, and the callers'
     * containment checks refuse them (SPSW_ERANGE), never wrap. */
    int ea = !a || a->w <= 0 || a->h <= 0 || !spsw__rect_valid(a->x, a->y, a->w, a->h);
    int eb = !b || b->w <= 0 || b->h <= 0 || !spsw__rect_valid(b->x, b->y, b->w, b->h);
    if (ea && eb) { *out = (spsw_rect_t){0, 0, 0, 0}; return; }
    if (ea) { *out = *b; return; }
    if (eb) { *out = *a; return; }
    int64_t x0 = a->x < b->x ? a->x : b->x, y0 = a->y < b->y ? a->y : b->y;
    int64_t ax1 = (int64_t)a->x + a->w, bx1 = (int64_t)b->x + b->w;
    int64_t ay1 = (int64_t)a->y + a->h, by1 = (int64_t)b->y + b->h;
    int64_t x1 = ax1 > bx1 ? ax1 : bx1, y1 = ay1 > by1 ? ay1 : by1;
    if (x1 - x0 > INT32_MAX || y1 - y0 > INT32_MAX) { *out = (spsw_rect_t){0, 0, 0, 0}; return; }
    *out = (spsw_rect_t){(int)x0, (int)y0, (int)(x1 - x0), (int)(y1 - y0)};
}

static int plane_ok(const spsw_plane_t *p)
{
    if (!p || !spsw__rect_valid(p->x, p->y, p->w, p->h)) return 0;
    if (p->w == 0 || p->h == 0) return 1;
    return p->rgba != NULL && p->stride >= 4 * (size_t)p->w;
}

static int contains(const spsw_plane_t *d, const spsw_plane_t *s)
{
    return spsw__rect_contains(d->x, d->y, d->w, d->h, s->x, s->y, s->w, s->h);
}

/* One row of a projection mode's merge: (value, samples) pixels. */
static void merge_row_project(float *d, const float *s, int n, spsw_mode_t mode)
{
    for (int x = 0; x < n; x++, s += 4, d += 4) {
        if (!(s[1] > 0.0f)) continue;               /* no samples behind src */
        if (mode == SPSW_MODE_AVERAGE || !(d[1] > 0.0f)) {
            d[0] = mode == SPSW_MODE_AVERAGE ? d[0] + s[0] : s[0];
        } else if (mode == SPSW_MODE_MIP ? s[0] > d[0] : s[0] < d[0]) {
            d[0] = s[0];
        }
        d[1] += s[1];
    }
}

#if defined(__SSE2__)
/* "over" on pixels held in registers: the scalar loops' operations, lane
 * by lane (t = 1 - alpha broadcast, one multiply, one add: no FMA in C11
 * without fp-contract), so the bits are the scalar code's. */
static inline __m128 over_front(__m128 s, __m128 d)
{
    const __m128 t = _mm_sub_ps(_mm_set1_ps(1.0f), _mm_shuffle_ps(s, s, _MM_SHUFFLE(3, 3, 3, 3)));
    return _mm_add_ps(s, _mm_mul_ps(t, d));
}

static inline __m128 over_back(__m128 s, __m128 d)
{
    const __m128 t = _mm_sub_ps(_mm_set1_ps(1.0f), _mm_shuffle_ps(d, d, _MM_SHUFFLE(3, 3, 3, 3)));
    return _mm_add_ps(d, _mm_mul_ps(t, s));
}

/* n pixels at s (any alignment: unaligned loads) over or under d. */
static void over_run(float *d, const void *s, int n, int src_in_front)
{
    const unsigned char *p = s;
    for (int x = 0; x < n; x++, p += 16, d += 4) {
        const __m128 sv = _mm_loadu_ps((const float *)(const void *)p), dv = _mm_loadu_ps(d);
        _mm_storeu_ps(d, src_in_front ? over_front(sv, dv) : over_back(sv, dv));
    }
}
#endif

int spsw__merge_bytes(float *d, const uint8_t *p, int n, int src_in_front)
{
#if defined(__SSE2__) && defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    over_run(d, p, n, src_in_front);
    return 1;
#else
    (void)d; (void)p; (void)n; (void)src_in_front;
    return 0;
#endif
}

/* One row of any mode's merge: n pixels of s into d. */
void spsw__merge_run(float *d, const float *s, int n, int src_in_front, spsw_mode_t mode)
{
    if (mode != SPSW_MODE_COMPOSITE) {
        merge_row_project(d, s, n, mode);
        return;
    }
#if defined(__SSE2__)
    over_run(d, s, n, src_in_front);
#else
    if (src_in_front) {
        for (int x = 0; x < n; x++, s += 4, d += 4) {
            const float t = 1.0f - s[3];
            d[0] = s[0] + t * d[0];
            d[1] = s[1] + t * d[1];
            d[2] = s[2] + t * d[2];
            d[3] = s[3] + t * d[3];
        }
    } else {
        for (int x = 0; x < n; x++, s += 4, d += 4) {
            const float t = 1.0f - d[3];
            d[0] += t * s[0];
            d[1] += t * s[1];
            d[2] += t * s[2];
            d[3] += t * s[3];
        }
    }
#endif
}

static int mode_ok(spsw_mode_t m)
{
    return m == SPSW_MODE_COMPOSITE || m == SPSW_MODE_MIP || m == SPSW_MODE_MINIP || m == SPSW_MODE_AVERAGE;
}

SPSW_API int spsw_plane_merge_mode(spsw_plane_t *dst, const spsw_plane_t *src, int src_in_front,
                                   spsw_mode_t mode)
{
    if (!mode_ok(mode)) return SPSW_EINVAL;
    if (!plane_ok(dst) || !plane_ok(src)) return SPSW_EINVAL;
    if (!contains(dst, src)) return SPSW_ERANGE;
    for (int y = 0; y < src->h; y++) {
        const float *s = src->rgba + (size_t)y * src->stride;
        /* offsets in 64-bit: src->x - dst->x may exceed INT32_MAX */
        float *d = dst->rgba + (size_t)((int64_t)y + src->y - dst->y) * dst->stride +
                   4 * (size_t)((int64_t)src->x - dst->x);
        spsw__merge_run(d, s, src->w, src_in_front, mode);
    }
    return SPSW_OK;
}

SPSW_API int spsw_plane_merge(spsw_plane_t *dst, const spsw_plane_t *src, int src_in_front)
{
    return spsw_plane_merge_mode(dst, src, src_in_front, SPSW_MODE_COMPOSITE);
}

static int same_rect(const spsw_plane_t *a, const spsw_plane_t *b)
{
    return a->x == b->x && a->y == b->y && a->w == b->w && a->h == b->h;
}

/* out = front over back (or their projection merge); see spsw_composite_over. */
static int over_mode(const spsw_plane_t *front, const spsw_plane_t *back, spsw_plane_t *out, spsw_mode_t mode)
{
    if (!plane_ok(front) || !plane_ok(back) || !plane_ok(out)) return SPSW_EINVAL;
    if (!contains(out, front) || !contains(out, back)) return SPSW_ERANGE;
    if (out->rgba && out->rgba == back->rgba) {
        if (!same_rect(out, back)) return SPSW_EINVAL;
        return spsw_plane_merge_mode(out, front, 1, mode);
    }
    if (out->rgba && out->rgba == front->rgba) {
        if (!same_rect(out, front)) return SPSW_EINVAL;
        return spsw_plane_merge_mode(out, back, 0, mode);
    }
    spsw_plane_clear(out);
    /* into a cleared plane: an exact copy (0 + (1 - 0) * back; or no samples yet) */
    int rc = spsw_plane_merge_mode(out, back, 0, mode);
    if (rc < 0) return rc;
    return spsw_plane_merge_mode(out, front, 1, mode);
}

SPSW_API int spsw_composite_over(const spsw_plane_t *front, const spsw_plane_t *back, spsw_plane_t *out)
{
    return over_mode(front, back, out, SPSW_MODE_COMPOSITE);
}

typedef struct {
    const spsw_partition_t *p;
    const spsw_factor_t *f;
    const spsw_plane_t *planes;
    const spsw_allocator_t *alloc;
    spsw_mode_t mode;
} tree_t;

static void subtree_rect(const tree_t *t, int node, spsw_rect_t *r)
{
    const spsw_kdnode_t *nd = &t->p->nodes[node];
    if (nd->axis < 0) {
        const spsw_plane_t *pl = &t->planes[nd->box];
        *r = (spsw_rect_t){pl->x, pl->y, pl->w, pl->h};
        return;
    }
    spsw_rect_t a, b;
    subtree_rect(t, nd->child[0], &a);
    subtree_rect(t, nd->child[1], &b);
    spsw_rect_union(&a, &b, r);
}

/* Composite the subtree into a plane; *owned says whether it must be freed. */
static int tree_rec(const tree_t *t, int node, spsw_plane_t *res, int *owned)
{
    const spsw_kdnode_t *nd = &t->p->nodes[node];
    if (nd->axis < 0) {
        *res = t->planes[nd->box];
        *owned = 0;
        return SPSW_OK;
    }
    int fc = spsw_partition_front_child(t->p, node, t->f);
    spsw_plane_t a, b;
    int oa = 0, ob = 0;
    int rc = tree_rec(t, nd->child[fc], &a, &oa);
    if (rc == SPSW_OK) rc = tree_rec(t, nd->child[1 - fc], &b, &ob);
    if (rc == SPSW_OK) {
        spsw_rect_t ra = {a.x, a.y, a.w, a.h}, rb = {b.x, b.y, b.w, b.h}, u;
        spsw_rect_union(&ra, &rb, &u);
        if (oa && same_rect(&a, &(spsw_plane_t){u.x, u.y, u.w, u.h, 0, 0})) {
            rc = spsw_plane_merge_mode(&a, &b, 0, t->mode);
            *res = a; *owned = 1; oa = 0;
        } else if (ob && same_rect(&b, &(spsw_plane_t){u.x, u.y, u.w, u.h, 0, 0})) {
            rc = spsw_plane_merge_mode(&b, &a, 1, t->mode);
            *res = b; *owned = 1; ob = 0;
        } else {
            rc = spsw_plane_alloc(res, &u, t->alloc);
            if (rc == SPSW_OK) {
                rc = over_mode(&a, &b, res, t->mode);
                *owned = 1;
                if (rc < 0) { spsw_plane_free(res, t->alloc); *owned = 0; }
            }
        }
    }
    if (oa) spsw_plane_free(&a, t->alloc);
    if (ob) spsw_plane_free(&b, t->alloc);
    return rc;
}

SPSW_API int spsw_composite_tree_mode(const spsw_partition_t *p, const spsw_factor_t *f,
                                      const spsw_plane_t *planes, spsw_plane_t *out,
                                      const spsw_allocator_t *alloc, spsw_mode_t mode)
{
    if (!p || !f || !planes || !plane_ok(out) || !mode_ok(mode)) return SPSW_EINVAL;
    for (int i = 0; i < p->n; i++)
        if (!plane_ok(&planes[i])) return SPSW_EINVAL;
    tree_t t = {p, f, planes, alloc, mode};
    spsw_rect_t all;
    subtree_rect(&t, 0, &all);
    spsw_plane_t whole = {all.x, all.y, all.w, all.h, 0, NULL};
    if (!contains(out, &whole)) return SPSW_ERANGE;
    spsw_plane_t res;
    int owned = 0;
    int rc = tree_rec(&t, 0, &res, &owned);
    if (rc < 0) return rc;
    spsw_plane_clear(out);
    rc = spsw_plane_merge_mode(out, &res, 0, mode);
    if (owned) spsw_plane_free(&res, alloc);
    return rc;
}

SPSW_API int spsw_composite_tree(const spsw_partition_t *p, const spsw_factor_t *f,
                                 const spsw_plane_t *planes, spsw_plane_t *out,
                                 const spsw_allocator_t *alloc)
{
    return spsw_composite_tree_mode(p, f, planes, out, alloc, SPSW_MODE_COMPOSITE);
}
