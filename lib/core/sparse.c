/* Sparse (active-pixel) encoding of partial images, merged straight from
 * the encoding.
 *
 * Layout, little endian: per row of the plane, u32 nruns, then per run
 * u32 start (pixel offset in the row), u32 count, then count x 4 f32
 * pixels.  A pixel is active when any of its four floats is not +0.0 (so
 * the encoding is lossless: a decoded plane has the same bits).  Runs are
 * maximal, so two runs of a row are separated by at least one inactive
 * pixel and a row has at most ceil(w / 2) of them.  The decoder checks the
 * whole buffer (every count against the row, the order of the runs, the
 * length) before it writes a pixel, so a hostile encoding changes nothing.
 */
#include <string.h>

#include "internal.h"

static inline void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static inline uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void put_floats(uint8_t *p, const float *f, size_t n)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    memcpy(p, f, n * sizeof(float));
#else
    for (size_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, &f[i], 4);
        put_u32(p + 4 * i, u);
    }
#endif
}

static inline void get_px(const uint8_t *p, float o[4])
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    memcpy(o, p, 4 * sizeof(float));
#else
    for (int i = 0; i < 4; i++) {
        uint32_t u = get_u32(p + 4 * i);
        memcpy(&o[i], &u, 4);
    }
#endif
}

static inline int px_active(const float *px)
{
    uint32_t u[4];
    memcpy(u, px, sizeof u);
    return (u[0] | u[1] | u[2] | u[3]) != 0;
}

/* The first pixel at or after x (before end) that is active, else end:
 * four pixels (64 bytes) a test while they are all transparent. */
static inline int skip_clear(const float *row, int x, int end)
{
    for (; x + 4 <= end; x += 4) {
        uint64_t u[8];
        memcpy(u, row + 4 * (size_t)x, sizeof u);
        if ((u[0] | u[1] | u[2] | u[3] | u[4] | u[5] | u[6] | u[7]) != 0) break;
    }
    while (x < end && !px_active(row + 4 * (size_t)x)) x++;
    return x;
}

/* The first pixel at or after x (before end) that is transparent, else end. */
static inline int skip_active(const float *row, int x, int end)
{
    for (; x + 4 <= end; x += 4) {
        uint64_t u[8];
        memcpy(u, row + 4 * (size_t)x, sizeof u);
        if (!((u[0] | u[1]) && (u[2] | u[3]) && (u[4] | u[5]) && (u[6] | u[7]))) break;
    }
    while (x < end && px_active(row + 4 * (size_t)x)) x++;
    return x;
}

SPSW_API size_t spsw_plane_sparse_bound(int w, int h)
{
    if (w < 0 || h < 0) return 0;
    /* per row: the run count, ceil(w/2) run headers, w pixels */
    const uint64_t row = 4 + 8 * (((uint64_t)w + 1) / 2) + 16 * (uint64_t)w;
    const uint64_t n = row * (uint64_t)h;
    if (h && n / (uint64_t)h != row) return 0;
    if (n > SIZE_MAX) return 0;
    return (size_t)n;
}

/* The rows and columns of p that `active` (global coordinates; NULL: all
 * of p) covers: [*y0, *y1) x [*x0, *x1) in p's pixel offsets, empty when
 * they do not meet. */
static void active_span(const spsw_plane_t *p, const spsw_rect_t *active, int *x0, int *x1, int *y0, int *y1)
{
    *x0 = *y0 = 0;
    *x1 = p->w;
    *y1 = p->h;
    if (!active) return;
    if (active->w <= 0 || active->h <= 0) {
        *x1 = *y1 = 0;
        return;
    }
    /* in 64-bit: the offsets of two valid rects may not fit an int */
    const int64_t ax0 = (int64_t)active->x - p->x, ay0 = (int64_t)active->y - p->y;
    const int64_t ax1 = ax0 + active->w, ay1 = ay0 + active->h;
    const int64_t cx0 = ax0 > 0 ? ax0 : 0, cy0 = ay0 > 0 ? ay0 : 0;
    const int64_t cx1 = ax1 < p->w ? ax1 : p->w, cy1 = ay1 < p->h ? ay1 : p->h;
    if (cx1 <= cx0 || cy1 <= cy0) {
        *x1 = *y1 = 0;
        return;
    }
    *x0 = (int)cx0;
    *x1 = (int)cx1;
    *y0 = (int)cy0;
    *y1 = (int)cy1;
}

SPSW_API int spsw_plane_encode_sparse_active(const spsw_plane_t *p, const spsw_rect_t *active, uint8_t *buf,
                                             size_t cap, size_t *len)
{
    if (!p || !len || (cap && !buf) || p->w < 0 || p->h < 0) return SPSW_EINVAL;
    if (p->w > 0 && p->h > 0 && (!p->rgba || p->stride < 4 * (size_t)p->w)) return SPSW_EINVAL;
    if (active && (active->w < 0 || active->h < 0)) return SPSW_EINVAL;
    int ax0, ax1, ay0, ay1;
    active_span(p, active, &ax0, &ax1, &ay0, &ay1);
    size_t n = 0;
    for (int y = 0; y < p->h; y++) {
        const size_t at = n;
        if (cap - n < 4 || n > cap) return SPSW_ERANGE;
        n += 4;
        uint32_t runs = 0;
        if (y >= ay0 && y < ay1) { /* rows outside the active rect have no runs */
            const float *row = p->rgba + (size_t)y * p->stride;
            int x = ax0;
            while (x < ax1) {
                x = skip_clear(row, x, ax1);
                if (x == ax1) break;
                const int x0 = x;
                x = skip_active(row, x, ax1);
                const size_t cnt = (size_t)(x - x0), bytes = 8 + 16 * cnt;
                if (cap - n < bytes) return SPSW_ERANGE;
                put_u32(buf + n, (uint32_t)x0);
                put_u32(buf + n + 4, (uint32_t)cnt);
                put_floats(buf + n + 8, row + 4 * (size_t)x0, 4 * cnt);
                n += bytes;
                runs++;
            }
        }
        put_u32(buf + at, runs);
    }
    *len = n;
    return SPSW_OK;
}

SPSW_API int spsw_plane_encode_sparse(const spsw_plane_t *p, uint8_t *buf, size_t cap, size_t *len)
{
    return spsw_plane_encode_sparse_active(p, NULL, buf, cap, len);
}

/* Walk the encoding's headers: SPSW_OK when it is well formed for a w x h
 * rect and exactly len bytes long; *active gets its pixel count. */
static int sparse_check(const uint8_t *buf, size_t len, int w, int h, size_t *nactive, int ext[4])
{
    size_t n = 0, act = 0;
    /* the active pixels' bounding box: columns [ext[0], ext[1]), rows [ext[2], ext[3]) */
    int ex0 = w, ex1 = 0, ey0 = h, ey1 = 0;
    const uint32_t max_runs = (uint32_t)(((uint64_t)w + 1) / 2);
    for (int y = 0; y < h; y++) {
        if (len - n < 4 || n > len) return SPSW_EFORMAT;
        const size_t row_at = n;
        const uint32_t runs = get_u32(buf + n);
        n += 4;
        if (runs > max_runs) return SPSW_EFORMAT;
        uint64_t end = 0; /* first pixel after the previous run */
        for (uint32_t r = 0; r < runs; r++) {
            if (len - n < 8) return SPSW_EFORMAT;
            const uint32_t x0 = get_u32(buf + n), cnt = get_u32(buf + n + 4);
            n += 8;
            if (cnt == 0 || x0 < end || (uint64_t)x0 + cnt > (uint64_t)w) return SPSW_EFORMAT;
            if ((len - n) / 16 < cnt) return SPSW_EFORMAT;
            n += 16 * (size_t)cnt;
            act += cnt;
            end = (uint64_t)x0 + cnt;
        }
        if (runs) { /* (runs in order: the first starts the row's, the last ends it) */
            const uint32_t first = get_u32(buf + row_at + 4);
            if ((int)first < ex0) ex0 = (int)first;
            if ((int)end > ex1) ex1 = (int)end;
            if (ey0 > y) ey0 = y;
            ey1 = y + 1;
        }
    }
    if (n != len) return SPSW_EFORMAT;
    if (nactive) *nactive = act;
    if (ext) {
        ext[0] = ex0;
        ext[1] = ex1;
        ext[2] = ey0;
        ext[3] = ey1;
    }
    return SPSW_OK;
}

SPSW_API int spsw_plane_sparse_check(const spsw_rect_t *rect, const uint8_t *buf, size_t len, size_t *active_px)
{
    if (!rect || (len && !buf) || rect->w < 0 || rect->h < 0) return SPSW_EINVAL;
    return sparse_check(buf, len, rect->w, rect->h, active_px, NULL);
}

/* cnt pixels of the encoding at p onto transparent pixels d: what the
 * "over" merge gives there (0 + (1 - 0) * s = s + 0: -0 becomes +0, as in
 * the merge), without reading d. */
static void place_run(float *d, const uint8_t *p, size_t cnt)
{
    for (size_t q = 0; q < 4 * cnt; q++) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
        float v;
        memcpy(&v, p + 4 * q, sizeof v);
#else
        const uint32_t u = get_u32(p + 4 * q);
        float v;
        memcpy(&v, &u, sizeof v);
#endif
        d[q] = v + 0.0f;
    }
}

/* place: dst is transparent under the image (spsw_plane_place_sparse). */
static int merge_sparse(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf, size_t len,
                        int src_in_front, spsw_mode_t mode, spsw_rect_t *extent, int place)
{
    if (extent) *extent = (spsw_rect_t){0, 0, 0, 0};
    if (!dst || !rect || (len && !buf) || rect->w < 0 || rect->h < 0) return SPSW_EINVAL;
    if ((int)mode < 0 || (int)mode >= SPSW_MODE_COUNT) return SPSW_EINVAL;
    if (!spsw__rect_valid(dst->x, dst->y, dst->w, dst->h) || !spsw__rect_valid(rect->x, rect->y, rect->w, rect->h))
        return SPSW_EINVAL;
    if (dst->w > 0 && dst->h > 0 && (!dst->rgba || dst->stride < 4 * (size_t)dst->w)) return SPSW_EINVAL;
    int ext[4];
    int rc = sparse_check(buf, len, rect->w, rect->h, NULL, ext);
    if (rc < 0) return rc;
    if (rect->w == 0 || rect->h == 0) return SPSW_OK;
    if (!spsw__rect_contains(dst->x, dst->y, dst->w, dst->h, rect->x, rect->y, rect->w, rect->h))
        return SPSW_ERANGE;
    /* (inside rect, which is valid: the sums fit an int) */
    if (extent && ext[1] > ext[0] && ext[3] > ext[2])
        *extent = (spsw_rect_t){rect->x + ext[0], rect->y + ext[2], ext[1] - ext[0], ext[3] - ext[2]};
    size_t n = 0;
    for (int y = 0; y < rect->h; y++) {
        const uint32_t runs = get_u32(buf + n);
        n += 4;
        float *drow = dst->rgba + (size_t)((int64_t)y + rect->y - dst->y) * dst->stride +
                      4 * (size_t)((int64_t)rect->x - dst->x);
        for (uint32_t r = 0; r < runs; r++) {
            const uint32_t x0 = get_u32(buf + n), cnt = get_u32(buf + n + 4);
            n += 8;
            if (place) {
                place_run(drow + 4 * (size_t)x0, buf + n, cnt);
                n += 16 * (size_t)cnt;
                continue;
            }
            if (mode == SPSW_MODE_COMPOSITE && spsw__merge_bytes(drow + 4 * (size_t)x0, buf + n, (int)cnt, src_in_front)) {
                n += 16 * (size_t)cnt;
                continue;
            }
            /* through a small aligned buffer: the encoding has no alignment */
            for (uint32_t i = 0; i < cnt;) {
                float s[4 * 64];
                const uint32_t k = cnt - i < 64 ? cnt - i : 64;
                for (uint32_t q = 0; q < k; q++) get_px(buf + n + 16 * (size_t)q, s + 4 * q);
                spsw__merge_run(drow + 4 * ((size_t)x0 + i), s, (int)k, src_in_front, mode);
                n += 16 * (size_t)k;
                i += k;
            }
        }
    }
    return SPSW_OK;
}

SPSW_API int spsw_plane_merge_sparse_extent(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf,
                                            size_t len, int src_in_front, spsw_mode_t mode, spsw_rect_t *extent)
{
    return merge_sparse(dst, rect, buf, len, src_in_front, mode, extent, 0);
}

SPSW_API int spsw_plane_merge_sparse(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf, size_t len,
                                     int src_in_front, spsw_mode_t mode)
{
    return merge_sparse(dst, rect, buf, len, src_in_front, mode, NULL, 0);
}

SPSW_API int spsw_plane_place_sparse(spsw_plane_t *dst, const spsw_rect_t *rect, const uint8_t *buf, size_t len,
                                     spsw_mode_t mode)
{
    /* (a projection mode's merge onto empty pixels is its own: merged) */
    return merge_sparse(dst, rect, buf, len, 0, mode, NULL, mode == SPSW_MODE_COMPOSITE);
}
