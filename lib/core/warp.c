/* CPU warp of the base plane to the screen; screen-plane conversion. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "internal.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

static int invert3(const double m[9], double o[9])
{
    double a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5], g = m[6], h = m[7], i = m[8];
    double A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    double det = a * A + b * B + c * C;
    if (!(fabs(det) > 1e-300)) return -1;
    double id = 1.0 / det;
    o[0] = A * id; o[1] = -(b * i - c * h) * id; o[2] = (b * f - c * e) * id;
    o[3] = B * id; o[4] = (a * i - c * g) * id;  o[5] = -(a * f - c * d) * id;
    o[6] = C * id; o[7] = -(a * h - b * g) * id; o[8] = (a * e - b * d) * id;
    return 0;
}

static inline uint8_t to8(float x)
{
    if (!(x > 0.0f)) return 0;
    if (x >= 1.0f) return 255;
    return (uint8_t)(x * 255.0f + 0.5f);
}

static inline void texel(const spsw_plane_t *p, int x, int y, float out[4])
{
    if (x < 0 || y < 0 || x >= p->w || y >= p->h) {
        out[0] = out[1] = out[2] = out[3] = 0.0f;
        return;
    }
    memcpy(out, p->rgba + (size_t)y * p->stride + 4 * (size_t)x, sizeof(float) * 4);
}

typedef struct {
    const spsw_plane_t *base;
    double Hi[9];
    double sx, sy;
    float b0, b1, b2, b3;
    uint8_t bg8[4];
    uint8_t *rgba8;
    int width, height;
    size_t stride;
    int ncov;                               /* the domain's silhouette (0: no mask) */
    double cov[SPSW_COVERAGE_EDGES][3];
} warp_job_t;

/* The silhouette weight of global base-plane point (u, v): 0 outside the
 * domain's coverage, 1 from SPSW_COVERAGE_RAMP pixels inside it. */
static inline float cover_w(const warp_job_t *J, double u, double v)
{
    double m = 1.0;
    for (int e = 0; e < J->ncov; e++) {
        const double d = J->cov[e][0] * u + J->cov[e][1] * v + J->cov[e][2];
        if (d < m) m = d;
    }
    return m <= 0.0 ? 0.0f : (float)m;
}

#if defined(__GNUC__) || defined(__clang__)
/* Four channels at once with the compiler's vector extension (SSE on
 * x86-64, NEON on arm64, scalar code elsewhere); the same arithmetic as
 * the scalar path, lane by lane. */
typedef float v4f __attribute__((vector_size(16)));
typedef int32_t v4i __attribute__((vector_size(16)));

static inline v4f ld4(const float *p)
{
    v4f v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline v4f texel4(const spsw_plane_t *p, int x, int y)
{
    if (x < 0 || y < 0 || x >= p->w || y >= p->h) return (v4f){0, 0, 0, 0};
    return ld4(p->rgba + (size_t)y * p->stride + 4 * (size_t)x);
}

/* The texel quad (x0, y0) .. (x0 + 1, y0 + 1); texels outside the plane
 * are transparent. */
static inline __attribute__((always_inline)) void quad4(const spsw_plane_t *p, int x0, int y0, v4f *t00, v4f *t10,
                                                        v4f *t01, v4f *t11)
{
    if (x0 >= 0 && y0 >= 0 && x0 + 1 < p->w && y0 + 1 < p->h) {
        const float *a = p->rgba + (size_t)y0 * p->stride + 4 * (size_t)x0, *b = a + p->stride;
        *t00 = ld4(a);
        *t10 = ld4(a + 4);
        *t01 = ld4(b);
        *t11 = ld4(b + 4);
    } else {
        *t00 = texel4(p, x0, y0);
        *t10 = texel4(p, x0 + 1, y0);
        *t01 = texel4(p, x0, y0 + 1);
        *t11 = texel4(p, x0 + 1, y0 + 1);
    }
}

/* Premultiplied colour c over the background, clamped to [0, 1], to 8
 * bits in o (one 32-bit store, byte order R, G, B, A). */
static inline __attribute__((always_inline)) void store8(const warp_job_t *J, v4f c, uint8_t *o)
{
    const v4f bg = {J->b0, J->b1, J->b2, J->b3};
    v4f x = c + (1.0f - c[3]) * bg;
    const v4f zero = {0, 0, 0, 0}, one = {1, 1, 1, 1};
    x = (v4f)((v4i)x & (x > zero));             /* !(x > 0) -> 0 (NaN too) */
    const v4i lt = x < one;
    x = (v4f)(((v4i)x & lt) | ((v4i)one & ~lt)); /* x >= 1 -> 1 */
    const v4i q = __builtin_convertvector(x * 255.0f + 0.5f, v4i);
#if defined(__SSE2__)
    /* q is in [0, 255]: the saturating packs keep it, four bytes in order */
    __m128i qi;
    memcpy(&qi, &q, sizeof qi);
    qi = _mm_packs_epi32(qi, qi);
    const int32_t w = _mm_cvtsi128_si32(_mm_packus_epi16(qi, qi));
    memcpy(o, &w, 4);
#else
    const uint32_t w = (uint32_t)q[0] | (uint32_t)q[1] << 8 | (uint32_t)q[2] << 16 | (uint32_t)q[3] << 24;
    uint8_t b4[4] = {(uint8_t)w, (uint8_t)(w >> 8), (uint8_t)(w >> 16), (uint8_t)(w >> 24)};
    memcpy(o, b4, 4);
#endif
}

/* Bilinear texel of the base plane at (u, v) relative to its origin, with
 * u, v > -1 and u < w, v < h, over the background, to 8 bits in o.
 * Texels outside the plane are transparent. */
static inline __attribute__((always_inline)) void warp_px(const warp_job_t *J, const spsw_plane_t *p, float u,
                                                          float v, float wgt, uint8_t *o)
{
    const int x0 = (int)(u + 1.0f) - 1, y0 = (int)(v + 1.0f) - 1;
    const float fx = u - (float)x0, fy = v - (float)y0;
    v4f t00, t10, t01, t11;
    quad4(p, x0, y0, &t00, &t10, &t01, &t11);
    if (t00[3] + t10[3] + t01[3] + t11[3] == 0.0f) { /* premultiplied: all four empty */
        memcpy(o, J->bg8, 4);
        return;
    }
    store8(J, wgt * ((1 - fy) * ((1 - fx) * t00 + fx * t10) + fy * ((1 - fx) * t01 + fx * t11)), o);
}

/* A texel quad kept while consecutive pixels fall into it (a magnified
 * base plane gives runs of them). */
typedef struct {
    int cx, cy, empty;
    v4f t00, t10, t01, t11;
} quad_cache_t;

static inline void quad_cache_init(quad_cache_t *q)
{
    q->cx = q->cy = INT32_MIN;
    q->empty = 1;
    q->t00 = q->t10 = q->t01 = q->t11 = (v4f){0, 0, 0, 0};
}

/* warp_px at weight 1 through the quad cache. */
static inline __attribute__((always_inline)) void warp_px_cached(const warp_job_t *J, const spsw_plane_t *p,
                                                                 quad_cache_t *q, float u, float v, uint8_t *o)
{
    const int x0 = (int)(u + 1.0f) - 1, y0 = (int)(v + 1.0f) - 1;
    if (x0 != q->cx || y0 != q->cy) {
        quad4(p, x0, y0, &q->t00, &q->t10, &q->t01, &q->t11);
        q->empty = q->t00[3] + q->t10[3] + q->t01[3] + q->t11[3] == 0.0f; /* premultiplied: all four empty */
        q->cx = x0;
        q->cy = y0;
    }
    if (q->empty) {
        memcpy(o, J->bg8, 4);
        return;
    }
    const float fx = u - (float)x0, fy = v - (float)y0;
    store8(J, (1 - fy) * ((1 - fx) * q->t00 + fx * q->t10) + fy * ((1 - fx) * q->t01 + fx * q->t11), o);
}

/* Pixels [a, b) of an affine row (u = u0 + px du, v = v0 + px dv, all inside
 * the plane's footprint, weight 1). */
static void warp_run(const warp_job_t *J, const spsw_plane_t *p, float u0, float v0, float du, float dv, int a,
                     int b, uint8_t *o)
{
    quad_cache_t q;
    quad_cache_init(&q);
    for (int px = a; px < b; px++, o += 4) warp_px_cached(J, p, &q, u0 + (float)px * du, v0 + (float)px * dv, o);
}
#define SPSW_WARP_RUN 1
#else
static inline void bilinear(const spsw_plane_t *p, float u, float v, float c[4])
{
    const int x0 = (int)(u + 1.0f) - 1, y0 = (int)(v + 1.0f) - 1;
    const float fx = u - (float)x0, fy = v - (float)y0;
    float t00[4], t10[4], t01[4], t11[4];
    texel(p, x0, y0, t00);
    texel(p, x0 + 1, y0, t10);
    texel(p, x0, y0 + 1, t01);
    texel(p, x0 + 1, y0 + 1, t11);
    for (int ch = 0; ch < 4; ch++)
        c[ch] = (1 - fy) * ((1 - fx) * t00[ch] + fx * t10[ch]) + fy * ((1 - fx) * t01[ch] + fx * t11[ch]);
}

static inline void warp_px(const warp_job_t *J, const spsw_plane_t *p, float u, float v, float wgt, uint8_t *o)
{
    float c[4];
    bilinear(p, u, v, c);
    for (int ch = 0; ch < 4; ch++) c[ch] *= wgt;
    const float t = 1.0f - c[3];
    o[0] = to8(c[0] + t * J->b0);
    o[1] = to8(c[1] + t * J->b1);
    o[2] = to8(c[2] + t * J->b2);
    o[3] = to8(c[3] + t * J->b3);
}
#endif

static inline void put(const warp_job_t *J, uint8_t *o, const float c[4])
{
    const float t = 1.0f - c[3];
    o[0] = to8(c[0] + t * J->b0);
    o[1] = to8(c[1] + t * J->b1);
    o[2] = to8(c[2] + t * J->b2);
    o[3] = to8(c[3] + t * J->b3);
}

/* Along an affine row (global base-plane point U0 + px dU, V0 + px dV) the
 * silhouette weight's support and its plateau are intervals (the coverage
 * is convex): narrow [*a, *b) to the pixels with weight > 0 and set
 * [*a1, *b1) to those at 1 (settled on cover_w itself at the ends). */
static void cover_span(const warp_job_t *J, double U0, double dU, double V0, double dV, int *a, int *b, int *a1,
                       int *b1)
{
    double lo0 = *a, hi0 = *b, lo1 = *a, hi1 = *b; /* real px: weight > 0 in (lo0, hi0), 1 in [lo1, hi1] */
    for (int e = 0; e < J->ncov; e++) {
        const double A = J->cov[e][0] * U0 + J->cov[e][1] * V0 + J->cov[e][2];
        const double B = J->cov[e][0] * dU + J->cov[e][1] * dV;
        if (B > 0) {
            lo0 = fmax(lo0, -A / B);
            lo1 = fmax(lo1, (1.0 - A) / B);
        } else if (B < 0) {
            hi0 = fmin(hi0, -A / B);
            hi1 = fmin(hi1, (1.0 - A) / B);
        } else {
            if (!(A > 0)) hi0 = lo0 - 1;
            if (!(A >= 1)) hi1 = lo1 - 1;
        }
    }
    const int A0 = *a, B0 = *b;
#define W(px) cover_w(J, U0 + (px) * dU, V0 + (px) * dV)
    int p0 = hi0 < lo0 ? B0 : (int)fmax(A0, fmin(B0, floor(lo0)));
    int p3 = hi0 < lo0 ? B0 : (int)fmax(A0, fmin(B0, ceil(hi0) + 1));
    while (p0 < p3 && !(W(p0) > 0.0f)) p0++;
    while (p3 > p0 && !(W(p3 - 1) > 0.0f)) p3--;
    int p1 = hi1 < lo1 ? p3 : (int)fmax(p0, fmin(p3, ceil(lo1)));
    int p2 = hi1 < lo1 ? p3 : (int)fmax(p1, fmin(p3, floor(hi1) + 1));
    while (p1 < p2 && W(p1) < 1.0f) p1++;
    while (p2 > p1 && W(p2 - 1) < 1.0f) p2--;
    if (p2 <= p1) p1 = p2 = p3; /* no plateau: the whole support fades */
#undef W
    *a = p0;
    *b = p3;
    *a1 = p1;
    *b1 = p2;
}

int spsw__warp_spans = 1; /* internal.h */

/* Pixel px of a perspective row (screen y Y): its point (u, v) on the
 * base plane, relative to the plane, by one division.  0 when it lies
 * outside the plane's texels (or w is 0). */
static inline int persp_uv(const warp_job_t *J, double Y, int px, double *u, double *v)
{
    const spsw_plane_t *base = J->base;
    const double *Hi = J->Hi;
    const double X = (px + 0.5) * J->sx;
    const double w = Hi[6] * X + Hi[7] * Y + Hi[8];
    if (!(w > 0 || w < 0)) return 0;
    const double iw = 1.0 / w;
    *u = (Hi[0] * X + Hi[1] * Y + Hi[2]) * iw - base->x;
    *v = (Hi[3] * X + Hi[4] * Y + Hi[5]) * iw - base->y;
    return *u > -1.0 && *v > -1.0 && *u < base->w && *v < base->h;
}

/* One pixel of a perspective row, the silhouette weight from cover_w
 * unless known (then 1).  Returns the weight (0 where nothing is drawn). */
static inline float persp_px(const warp_job_t *J, double Y, int px, int known, uint8_t *o)
{
    const spsw_plane_t *base = J->base;
    double u, v;
    float wgt = 0.0f;
    if (persp_uv(J, Y, px, &u, &v)) wgt = known || !J->ncov ? 1.0f : cover_w(J, u + base->x, v + base->y);
    if (wgt > 0.0f) warp_px(J, base, (float)u, (float)v, wgt, o);
    else memcpy(o, J->bg8, 4);
    return wgt;
}

/* Would pixel px of a perspective row be drawn?  persp_px's tests. */
static inline int persp_live(const warp_job_t *J, double Y, int px)
{
    double u, v;
    return persp_uv(J, Y, px, &u, &v) && cover_w(J, u + J->base->x, v + J->base->y) > 0.0f;
}

/* A perspective row.  A screen row is a straight line on the base plane
 * (the warp is projective) and the silhouette is convex, so while w keeps
 * its sign along the row the pixels at weight 1 form one interval: it is
 * found by walking in from both ends with cover_w (which those pixels
 * need anyway) up to the first pixel at weight 1, and the pixels between
 * take weight 1 without the edge tests.  The same pixels as cover_w per
 * pixel: a weight is the float of a double within rounding of 1 there. */
static void persp_row(const warp_job_t *J, double Y, uint8_t *o)
{
    const double *Hi = J->Hi;
    int W = J->width;
    const double wa = Hi[6] * (0.5 * J->sx) + Hi[7] * Y + Hi[8];
    const double wb = Hi[6] * ((W - 0.5) * J->sx) + Hi[7] * Y + Hi[8];
    if (!spsw__warp_spans || !J->ncov || !((wa > 0 && wb > 0) || (wa < 0 && wb < 0))) {
        for (int px = 0; px < W; px++) persp_px(J, Y, px, 0, o + 4 * (size_t)px);
        return;
    }
    /* The pixels with a weight > 0 inside the plane form an interval too:
     * times w (sign sg), every condition is linear in px.  Estimate it,
     * settle its ends on the per-pixel test, fill the rest with the
     * background without a division. */
    int a = 0, b = W;
    {
        const spsw_plane_t *base = J->base;
        const double sg = wa > 0 ? 1.0 : -1.0;
        const double nu0 = Hi[0] * 0.5 * J->sx + Hi[1] * Y + Hi[2], nu1 = Hi[0] * J->sx;
        const double nv0 = Hi[3] * 0.5 * J->sx + Hi[4] * Y + Hi[5], nv1 = Hi[3] * J->sx;
        const double d0 = Hi[6] * 0.5 * J->sx + Hi[7] * Y + Hi[8], d1 = Hi[6] * J->sx;
        double lo = -1.0, hi = (double)W; /* real px with every condition > 0 in (lo, hi) */
        /* alpha + beta px > 0, times sg */
        double al[4 + SPSW_COVERAGE_EDGES], be[4 + SPSW_COVERAGE_EDGES];
        int nc = 0;
        const double ux0 = base->x - 1.0, ux1 = (double)base->x + base->w;
        const double vy0 = base->y - 1.0, vy1 = (double)base->y + base->h;
        al[nc] = nu0 - ux0 * d0, be[nc++] = nu1 - ux0 * d1;   /* u > -1 */
        al[nc] = ux1 * d0 - nu0, be[nc++] = ux1 * d1 - nu1;   /* u < w */
        al[nc] = nv0 - vy0 * d0, be[nc++] = nv1 - vy0 * d1;   /* v > -1 */
        al[nc] = vy1 * d0 - nv0, be[nc++] = vy1 * d1 - nv1;   /* v < h */
        for (int e = 0; e < J->ncov; e++) {                    /* inside the silhouette */
            al[nc] = J->cov[e][0] * nu0 + J->cov[e][1] * nv0 + J->cov[e][2] * d0;
            be[nc++] = J->cov[e][0] * nu1 + J->cov[e][1] * nv1 + J->cov[e][2] * d1;
        }
        for (int c = 0; c < nc; c++) {
            const double A = sg * al[c], B = sg * be[c];
            if (B > 0) {
                if (-A / B > lo) lo = -A / B;
            } else if (B < 0) {
                if (-A / B < hi) hi = -A / B;
            } else if (!(A > 0)) {
                hi = lo;
            }
        }
        if (!(hi > lo)) {
            a = b = 0;
        } else {
            a = lo < 0 ? 0 : (lo > W ? W : (int)lo);
            b = hi > W - 1 ? W : (hi < 0 ? 0 : (int)hi + 1);
            if (a > b) a = b;
        }
        /* settle on the per-pixel test (a weight > 0 inside the plane) */
#define LIVE(p) (persp_live(J, Y, (p)))
        while (a > 0 && LIVE(a - 1)) a--;
        while (a < b && !LIVE(a)) a++;
        while (b < W && LIVE(b)) b++;
        while (b > a && !LIVE(b - 1)) b--;
#undef LIVE
        for (int px = 0; px < a; px++) memcpy(o + 4 * (size_t)px, J->bg8, 4);
        for (int px = b; px < W; px++) memcpy(o + 4 * (size_t)px, J->bg8, 4);
        if (a >= b) return;
        o += 4 * (size_t)a; /* the walks below are relative to a */
    }
    const int a0 = a;
    W = b - a0;
    b = W; /* [b, W) done */
    while (b > 0) {
        b--;
        if (persp_px(J, Y, a0 + b, 0, o + 4 * (size_t)b) >= 1.0f) break;
    }
    /* b: the last pixel at weight 1 (done), or 0 */
    int px = 0;
    for (; px < b; px++)
        if (persp_px(J, Y, a0 + px, 0, o + 4 * (size_t)px) >= 1.0f) break;
#ifdef SPSW_WARP_RUN
    /* (px, b): weight 1, through the quad cache (warp_px's arithmetic) */
    quad_cache_t q;
    quad_cache_init(&q);
    for (px++; px < b; px++) {
        uint8_t *op = o + 4 * (size_t)px;
        double u, v;
        if (persp_uv(J, Y, a0 + px, &u, &v)) warp_px_cached(J, J->base, &q, (float)u, (float)v, op);
        else memcpy(op, J->bg8, 4);
    }
#else
    for (px++; px < b; px++) persp_px(J, Y, a0 + px, 1, o + 4 * (size_t)px);
#endif
}

/* Rows [h * t / nt, h * (t + 1) / nt) of the screen.  Under a parallel
 * projection the warp is affine: base-plane coordinates are linear along a
 * screen row, so a row costs two multiply-adds a pixel and no division;
 * under perspective one division a pixel of the row's drawn interval
 * (persp_row). */
static void warp_rows(void *arg, int t, int nt)
{
    const warp_job_t *J = arg;
    const spsw_plane_t *base = J->base;
    const double *Hi = J->Hi;
    const int empty = base->w == 0 || base->h == 0;
    const int affine = Hi[6] == 0.0 && Hi[7] == 0.0;
    const float bw = (float)base->w, bh = (float)base->h;
    /* rows in chunks of 8 dealt round the shares, so the busy rows (the
     * volume's silhouette) spread over all of them */
    for (int py = 8 * t; py < J->height; py += (py & 7) == 7 ? 1 + 8 * (nt - 1) : 1) {
        uint8_t *o = J->rgba8 + (size_t)py * J->stride;
        const double Y = (py + 0.5) * J->sy;
        if (empty || (affine && !(Hi[8] > 0 || Hi[8] < 0))) {
            for (int px = 0; px < J->width; px++, o += 4) memcpy(o, J->bg8, 4);
            continue;
        }
        if (affine) {
            const double iw = 1.0 / Hi[8];
            const float u0 = (float)((Hi[0] * 0.5 * J->sx + Hi[1] * Y + Hi[2]) * iw - base->x);
            const float v0 = (float)((Hi[3] * 0.5 * J->sx + Hi[4] * Y + Hi[5]) * iw - base->y);
            const float du = (float)(Hi[0] * J->sx * iw), dv = (float)(Hi[3] * J->sx * iw);
            /* the pixels of the row inside the plane's footprint form one
             * interval (u and v are linear in px): find it, then no tests */
            int a = 0, b = J->width;
            double lo = 0.0, hi = (double)J->width;
            const double cu[2] = {-1.0, (double)bw}, cv[2] = {-1.0, (double)bh};
            for (int q = 0; q < 2; q++) {
                const double d = q ? dv : du, o0 = q ? v0 : u0, l0 = q ? cv[0] : cu[0], h0 = q ? cv[1] : cu[1];
                if (d > 0) {
                    if ((l0 - o0) / d > lo) lo = (l0 - o0) / d;
                    if ((h0 - o0) / d < hi) hi = (h0 - o0) / d;
                } else if (d < 0) {
                    if ((h0 - o0) / d > lo) lo = (h0 - o0) / d;
                    if ((l0 - o0) / d < hi) hi = (l0 - o0) / d;
                } else if (!(o0 > l0 && o0 < h0)) {
                    hi = lo; /* constant and outside */
                }
            }
#define INSIDE(p) (u0 + (float)(p) * du > -1.0f && v0 + (float)(p) * dv > -1.0f && \
                   u0 + (float)(p) * du < bw && v0 + (float)(p) * dv < bh)
            if (hi <= lo) {
                a = b = 0;
            } else {
                a = lo < 0 ? 0 : (lo > J->width ? J->width : (int)lo);
                b = hi > J->width ? J->width : (hi < 0 ? 0 : (int)hi + 1);
                /* settle the ends on the exact float test */
                while (a > 0 && INSIDE(a - 1)) a--;
                while (a < b && !INSIDE(a)) a++;
                if (b > J->width) b = J->width;
                while (b < J->width && INSIDE(b)) b++;
                while (b > a && !INSIDE(b - 1)) b--;
            }
#undef INSIDE
            uint32_t bgw;
            memcpy(&bgw, J->bg8, 4);
            /* the silhouette: [a, a1) and [b1, b) fade, [a1, b1) is inside */
            int a1 = a, b1 = b;
            const double U0 = (Hi[0] * 0.5 * J->sx + Hi[1] * Y + Hi[2]) * iw, dU = Hi[0] * J->sx * iw;
            const double V0 = (Hi[3] * 0.5 * J->sx + Hi[4] * Y + Hi[5]) * iw, dV = Hi[3] * J->sx * iw;
            if (J->ncov && a < b) cover_span(J, U0, dU, V0, dV, &a, &b, &a1, &b1);
            for (int px = 0; px < a; px++, o += 4) memcpy(o, &bgw, 4);
            for (int px = a; px < a1; px++, o += 4)
                warp_px(J, base, u0 + (float)px * du, v0 + (float)px * dv,
                        cover_w(J, U0 + px * dU, V0 + px * dV), o);
#ifdef SPSW_WARP_RUN
            warp_run(J, base, u0, v0, du, dv, a1, b1, o);
            o += 4 * (size_t)(b1 - a1);
#else
            for (int px = a1; px < b1; px++, o += 4)
                warp_px(J, base, u0 + (float)px * du, v0 + (float)px * dv, 1.0f, o);
#endif
            for (int px = b1; px < b; px++, o += 4)
                warp_px(J, base, u0 + (float)px * du, v0 + (float)px * dv,
                        cover_w(J, U0 + px * dU, V0 + px * dV), o);
            for (int px = b; px < J->width; px++, o += 4) memcpy(o, &bgw, 4);
        } else {
            persp_row(J, Y, o);
        }
    }
}

int spsw__warp(spsw_renderer_t *r, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
               uint8_t *rgba8, int width, int height, size_t stride)
{
    if (!f || !base || !rgba8 || width < 1 || height < 1 || stride < 4 * (size_t)width) return SPSW_EINVAL;
    if (!spsw__rect_valid(base->x, base->y, base->w, base->h) ||
        (base->w > 0 && base->h > 0 && (!base->rgba || base->stride < 4 * (size_t)base->w)))
        return SPSW_EINVAL;
    warp_job_t J;
    memset(&J, 0, sizeof J);
    if (invert3(f->warp, J.Hi) < 0) return SPSW_EINVAL;
    /* the warp maps the camera's screen; scale if the output size differs */
    J.sx = f->camera.width > 0 ? (double)f->camera.width / width : 1.0;
    J.sy = f->camera.height > 0 ? (double)f->camera.height / height : 1.0;
    J.b0 = bg ? bg[0] * bg[3] : 0;
    J.b1 = bg ? bg[1] * bg[3] : 0;
    J.b2 = bg ? bg[2] * bg[3] : 0;
    J.b3 = bg ? bg[3] : 0;
    const float zero[4] = {0, 0, 0, 0};
    put(&J, J.bg8, zero);
    J.ncov = spsw_factor_coverage(f, J.cov);
    J.base = base;
    J.rgba8 = rgba8;
    J.width = width;
    J.height = height;
    J.stride = stride;
    if (r) spsw__renderer_run(r, r->threads > height ? height : r->threads, warp_rows, &J);
    else warp_rows(&J, 0, 1);
    return SPSW_OK;
}

SPSW_API int spsw_warp_cpu(const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                           uint8_t *rgba8, int width, int height, size_t stride)
{
    return spsw__warp(NULL, f, base, bg, rgba8, width, height, stride);
}

SPSW_API int spsw_plane_to_rgba8(const spsw_plane_t *s, const float bg[4], uint8_t *rgba8, int width,
                                 int height, size_t stride)
{
    if (!s || !rgba8 || width < 1 || height < 1 || stride < 4 * (size_t)width) return SPSW_EINVAL;
    if (!spsw__rect_valid(s->x, s->y, s->w, s->h) ||
        (s->w > 0 && s->h > 0 && (!s->rgba || s->stride < 4 * (size_t)s->w)))
        return SPSW_EINVAL;
    const float b0 = bg ? bg[0] * bg[3] : 0, b1 = bg ? bg[1] * bg[3] : 0, b2 = bg ? bg[2] * bg[3] : 0,
                b3 = bg ? bg[3] : 0;
    for (int py = 0; py < height; py++) {
        uint8_t *o = rgba8 + (size_t)py * stride;
        for (int px = 0; px < width; px++, o += 4) {
            float c[4];
            /* px - s->x in 64-bit: s->x may be near INT32_MIN */
            const int64_t tx = (int64_t)px - s->x, ty = (int64_t)py - s->y;
            if (tx < 0 || ty < 0 || tx >= s->w || ty >= s->h) c[0] = c[1] = c[2] = c[3] = 0.0f;
            else texel(s, (int)tx, (int)ty, c);
            const float t = 1.0f - c[3];
            o[0] = to8(c[0] + t * b0);
            o[1] = to8(c[1] + t * b1);
            o[2] = to8(c[2] + t * b2);
            o[3] = to8(c[3] + t * b3);
        }
    }
    return SPSW_OK;
}
