/* Shear-warp rendering of one box into its footprint of the global base
 * plane, and the renderer object.
 *
 * The kernel works in two passes over a box, for the view's principal axis:
 *
 *  1. Preprocess (once per volume generation x transfer-function generation
 *     x box x axis, kept in the renderer's cache; or per slab of slices each
 *     frame when the cache limit does not allow keeping it): for every slice
 *     and every row of cells, the runs of cells that can give a sample a
 *     non-zero opacity, and for the corner voxels of those cells their value
 *     and central-difference gradient, packed in the order the frame reads
 *     them.  A cell is left out only when none of its samples can have
 *     opacity: its corner values span a range of the transfer function whose
 *     entries are all transparent (bilinear interpolation stays inside the
 *     range), or, under a gradient-magnitude ramp, every corner's |g| is at
 *     or below the ramp's start (norm convexity).  So skipping changes no
 *     pixel.
 *  2. Render: slices front to back; per base-plane row, only the pixels
 *     that fall on a kept cell are visited, and with early ray termination
 *     pixels that became opaque are jumped over by path-compressed links
 *     (Lacroute's opaque-pixel skipping).  Rows are dealt to the renderer's
 *     threads in chunks; every pixel is computed from its global (u, v,
 *     slice) alone, so the image does not depend on the box split, the
 *     thread count, the cache or the slab size.
 */
#include <float.h>
#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__SSE2__) && defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define SW_HAVE_AVX2 1     /* sample8, compiled for AVX2 by attribute, run where the CPU has it */
#include <immintrin.h>
#else
#define SW_HAVE_AVX2 0
#endif

#define SW_CHUNK 16        /* base-plane rows per unit of render work */
#define SW_MAX_ENTRIES 64  /* (box, axis) entries a renderer keeps */

int spsw__sw_lanes = 8;    /* internal.h: the widest samples at once: 8 (AVX2 where the CPU has it, else 4), 4, 1 (tests compare them) */

#if SW_HAVE_AVX2
#define SW_AVX2 __attribute__((target("avx2")))
/* The AVX2 code (sample8, the build's eight- and 32-byte loops): where the
 * CPU has it and spsw__sw_lanes allows. */
static int sw_wide(void)
{
    return spsw__sw_lanes >= 8 && __builtin_cpu_supports("avx2");
}
#endif

/* ------------------------------------------------------------ data layout */
typedef struct {
    int32_t c0, c1;        /* cells [c0, c1] (global index along i) */
    uint32_t o0, o1;       /* voxel c0 of voxel row j and of row j + 1 in the segment's vox */
} sw_run_t;

typedef struct {           /* what one building thread appended */
    sw_run_t *runs;
    size_t nruns, cap_runs;
    unsigned char *vox;    /* a record a voxel: value, gradient along x, y, z (index space),
                              as 4 floats, or for u8 data as 4 int16 (value, 2 x gradient:
                              exact, since u8 central differences are multiples of 0.5) */
    size_t nvox, cap_vox;  /* records */
} sw_seg_t;

typedef struct {
    /* key */
    unsigned long long vol_serial, tf_serial;
    spsw_box_t box;
    int axis;
    int ss;                    /* supersampling factor S: layers are 1/S voxel apart */
    unsigned long last_use;
    /* geometry */
    int ia, ja;
    int ci0, ci1, cj0, cj1;    /* cells held along i and j (inclusive) */
    int kb0, kb1;              /* the box's layers [kb0, kb1) (layer kk at index kk / S) */
    int k0, k1;                /* layers held now [k0, k1) */
    int ncj;
    int rec;                   /* bytes a voxel record: 8 (int16, u8 data: S v and 2 S g, exact
                                  integers, also on interpolated layers) or 16 (float) */
    uint32_t *rowstart;        /* per held slice: ncj + 1 run indices into its segment */
    uint16_t *slice_seg;       /* per held slice: its segment */
    size_t cap_rows, cap_slices;
    sw_seg_t *seg;
    int nseg;
    size_t bytes;
} sw_slab_t;

typedef struct {
    size_t cap;
    void *mem;
} sw_buf_t;

struct spsw__swcache {
    sw_slab_t *e[SW_MAX_ENTRIES];
    int n;
    sw_slab_t *work;           /* slab mode's slab, reused */
    unsigned long tick;
    unsigned long builds, hits, slabbed;
    unsigned long long nofit_vol, nofit_tf; /* a key known not to fit */
    spsw_box_t nofit_box;
    int nofit_axis, nofit_ss;
    struct {                   /* keys rendered once by slabs: a second frame builds */
        unsigned long long vol, tf;
        spsw_box_t box;
        int axis;
    } seen[SW_MAX_ENTRIES];
    int nseen;
    unsigned long slabs_skipped; /* slabs behind opaque pixels, never preprocessed */
    unsigned long long u8_tf;  /* the transfer function u8_first was made for (0: none) */
    uint16_t u8_first[256];
    int u8_iv, u8_a, u8_b;     /* u8_first is an interval's: a cell passes iff mn <= b and mx >= a */
    sw_buf_t scr[SPSW__MAX_THREADS]; /* preprocessing scratch per thread */
    sw_buf_t chunk[SPSW__MAX_THREADS]; /* a chunk of slices in slice order (build_chunk) */
    sw_buf_t win;              /* slab mode: a window of slices in slice order (render_by_slabs) */
    sw_buf_t skip;             /* opaque-pixel links */
    sw_buf_t fold;             /* folded opacity table */
};

/* ------------------------------------------------------------ renderer */
static void make_log_tab(float *t)
{
    for (int i = 0; i <= SPSW__LOG_N; i++) {
        double a = (double)i / SPSW__LOG_N;
        t[i] = a >= 1.0 ? -1e30f : (float)log1p(-a);
    }
    t[SPSW__LOG_N + 1] = t[SPSW__LOG_N];
}

SPSW_API int spsw_renderer_create(spsw_renderer_t **out, const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    spsw_renderer_t *r = spsw__calloc(alloc, 1, sizeof *r);
    *out = r;
    if (!r) return SPSW_ENOMEM;
    spsw__alloc_copy(&r->alloc, alloc);
    r->sw = spsw__calloc(alloc, 1, sizeof *r->sw);
    if (!r->sw) {
        spsw__free(alloc, r);
        *out = NULL;
        return SPSW_ENOMEM;
    }
    spsw_shading_default(&r->shading);
    r->ert = 1.0f;
    r->threads = 1;
    r->cache_limit = SPSW_CACHE_DEFAULT_BYTES;
    r->pow_shininess = NAN;
    r->corr_e = NAN;
    make_log_tab(r->log_tab);
    return SPSW_OK;
}

static void slab_free(const spsw_allocator_t *a, sw_slab_t *s)
{
    if (!s) return;
    for (int i = 0; i < s->nseg; i++) {
        spsw__free(a, s->seg[i].runs);
        spsw__free(a, s->seg[i].vox);
    }
    spsw__free(a, s->seg);
    spsw__free(a, s->rowstart);
    spsw__free(a, s->slice_seg);
    spsw__free(a, s);
}


SPSW_API void spsw_renderer_destroy(spsw_renderer_t *r)
{
    if (!r) return;
    spsw_allocator_t a = r->alloc;
    spsw__pool_destroy(r->pool);
    spsw__swcache_t *c = r->sw;
    for (int i = 0; i < c->n; i++) slab_free(&a, c->e[i]);
    slab_free(&a, c->work);
    for (int t = 0; t < SPSW__MAX_THREADS; t++) {
        spsw__free(&a, c->scr[t].mem);
        spsw__free(&a, c->chunk[t].mem);
    }
    spsw__free(&a, c->win.mem);
    spsw__free(&a, c->skip.mem);
    spsw__free(&a, c->fold.mem);
    spsw__free(&a, c);
    spsw__renderer_free_scratch(r);
    spsw__free(&a, r);
}

SPSW_API int spsw_renderer_set_tf(spsw_renderer_t *r, const spsw_tf_t *tf)
{
    if (!r || !tf) return SPSW_EINVAL;
    r->tf = tf;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_set_shading(spsw_renderer_t *r, const spsw_shading_t *s)
{
    if (!r || !s) return SPSW_EINVAL;
    if (s->enabled) {
        if (s->n_lights < 1 || s->n_lights > SPSW_MAX_LIGHTS) return SPSW_EINVAL;
        if (!(s->ambient >= 0 && s->diffuse >= 0 && s->specular >= 0 && s->shininess >= 0))
            return SPSW_EINVAL;
    }
    r->shading = *s;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_set_ert(spsw_renderer_t *r, float t)
{
    if (!r || !(t > 0.0f && t <= 1.0f)) return SPSW_EINVAL;
    r->ert = t;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_set_threads(spsw_renderer_t *r, int n)
{
    if (!r || n < 0 || n > SPSW__MAX_THREADS) return SPSW_EINVAL;
    if (n == 0) n = spsw__cpu_count();
    if (n != r->threads) {
        spsw__pool_destroy(r->pool);
        r->pool = NULL;
    }
    r->threads = n;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_get_threads(const spsw_renderer_t *r)
{
    return r ? r->threads : 0;
}

SPSW_API int spsw_renderer_set_exact(spsw_renderer_t *r, int exact)
{
    if (!r) return SPSW_EINVAL;
    r->exact = exact != 0;
    return SPSW_OK;
}

static void cache_drop(spsw_renderer_t *r, int i)
{
    spsw__swcache_t *c = r->sw;
    slab_free(&r->alloc, c->e[i]);
    c->e[i] = c->e[--c->n];
}

static size_t cache_bytes(const spsw__swcache_t *c)
{
    size_t b = 0;
    for (int i = 0; i < c->n; i++) b += c->e[i]->bytes;
    return b;
}

SPSW_API int spsw_renderer_set_cache_limit(spsw_renderer_t *r, size_t bytes)
{
    if (!r) return SPSW_EINVAL;
    r->cache_limit = bytes;
    spsw__swcache_t *c = r->sw;
    while (c->n > 0 && cache_bytes(c) > bytes) {
        int lru = 0;
        for (int i = 1; i < c->n; i++)
            if (c->e[i]->last_use < c->e[lru]->last_use) lru = i;
        cache_drop(r, lru);
    }
    c->nofit_vol = 0;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_get_cache_info(const spsw_renderer_t *r, spsw_cache_info_t *out)
{
    if (!r || !out) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    const spsw__swcache_t *c = r->sw;
    for (int i = 0; i < c->n; i++) {
        out->bytes += c->e[i]->bytes;
        for (int s = 0; s < c->e[i]->nseg; s++) {
            out->voxels += c->e[i]->seg[s].nvox;
            out->runs += c->e[i]->seg[s].nruns;
        }
    }
    out->entries = c->n;
    out->builds = c->builds;
    out->hits = c->hits;
    out->slabbed = c->slabbed;
    out->slabs_skipped = c->slabs_skipped;
    return SPSW_OK;
}

SPSW_API const char *spsw_renderer_errmsg(const spsw_renderer_t *r)
{
    return r ? r->errmsg : "";
}

void spsw__renderer_run(spsw_renderer_t *r, int nt, void (*fn)(void *arg, int t, int nt), void *arg)
{
    if (nt > r->threads) nt = r->threads;
    if (nt > 1 && !r->pool) {
        /* no pool (or no threads could be started): run the shares here */
        if (spsw__pool_create(&r->pool, r->threads, &r->alloc) < 0) r->pool = NULL;
    }
    spsw__pool_run(nt > 1 ? r->pool : NULL, nt, fn, arg);
}

/* Grow a scratch buffer to at least n bytes (contents not kept). */
static void *buf_need(const spsw_allocator_t *a, sw_buf_t *b, size_t n)
{
    if (b->cap >= n && b->mem) return b->mem;
    spsw__free(a, b->mem);
    b->cap = 0;
    b->mem = spsw__alloc(a, n ? n : 1);
    if (b->mem) b->cap = n;
    return b->mem;
}

/* ------------------------------------------------------------ layers */
/* With supersampling S the kernel samples layers kk at index position kk / S
 * along the principal axis: voxel slices (kk a multiple of S) and the
 * layers interpolated between slices kk / S and kk / S + 1.  A box [lo, hi)
 * owns layers [lo S, hi S), and at the domain's far end only those up to
 * its last slice (n - 1) S: nothing is sampled beyond the volume. */
static void box_layers(int lo, int hi, int n, int ss, int *l0, int *l1)
{
    *l0 = lo * ss;
    *l1 = hi >= n ? (n - 1) * ss + 1 : hi * ss;
}

static inline double layer_z(int kk, int ss)
{
    return (double)kk / ss; /* exact for S = 1 */
}

/* ------------------------------------------------------------ per sample */
typedef struct {
    spsw__classify_t cls;
    const int *nz;         /* transfer function: nonzero-opacity prefix counts */
    int need_grad;
    int exact;
    float gb2;             /* squared gradient-magnitude activity bound (< 0: none) */
    float e_const;         /* parallel: opacity exponent (1 when folded) */
    spsw__luts_t lut;       /* tables of the per-sample arithmetic */
    const uint16_t *u8_first; /* u8 data: [mn] = least mx with range_opaque(mn, mx), 256: none */
    int u8_iv, u8_a, u8_b;    /* u8_first as the interval test (u8_iv: it is one) */
    spsw__clip_t clip;     /* the frame's clip planes in index space (clip.n = 0: none) */
    int batch;             /* samples four at a time (sample4): not exact, spsw__sw_lanes > 1, SSE2 */
    int wide;              /* and eight at a time (sample8): spsw__sw_lanes >= 8, the CPU has AVX2 */
} sw_cls_t;

/* Bilinear sample of the four corner records, classified and shaded. */
static inline float sample(const sw_cls_t *C, const float *p00, const float *p10, const float *p01,
                           const float *p11, float fx, float fy, float e, float out[4])
{
    const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
    const float val = w00 * p00[0] + w10 * p10[0] + w01 * p01[0] + w11 * p11[0];
    spsw__tfpos_t pos;
    const float a = spsw__tf_alpha(&C->cls, val, &pos);
    if (a <= 0.0f) return 0.0f;
    float g[3];
    for (int c = 0; c < 3; c++) g[c] = w00 * p00[1 + c] + w10 * p10[1 + c] + w01 * p01[1 + c] + w11 * p11[1 + c];
    return spsw__shade(&C->cls, &pos, a, g, e, out, C->exact ? NULL : &C->lut);
}

#if defined(__SSE2__)
/* ---- four samples at once ----
 * render_row hands the samples of up to four pixels of a row to sample4,
 * which classifies and shades them in the lanes of SSE registers: the
 * arithmetic of sample() and spsw__shade() lane by lane, the same
 * operations in the same order (no FMA: C11 without fp-contract, SSE2
 * only), so the planes are bit-identical to the scalar code, which exact
 * mode keeps.  Branches become masks: a sample's many outcomes (transparent,
 * under the ramp, partly ramped, corrected) no longer cost mispredictions,
 * and four independent dependency chains run side by side. */
#define SW_LANES 4
/* A batch is 16 samples, classified as independent chains back to back
 * (four sample4 or two sample8): one chain (table reads, square root,
 * division, the exp polynomial) leaves the core waiting, several keep it
 * busy. */
#define SW_BATCH (4 * SW_LANES)

typedef struct {
    int n;
    float *px[SW_BATCH];
    int lu[SW_BATCH];          /* plane-relative pixel (opaque-pixel links) */
    float e[SW_BATCH];         /* opacity exponent */
    __m128 vg[SW_BATCH];       /* interpolated (value, gradient) */
} sw_batch_t;

static inline __m128 sel4(__m128 m, __m128 a, __m128 b)
{
    return _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b));
}

static inline __m128i seli4(__m128i m, __m128i a, __m128i b)
{
    return _mm_or_si128(_mm_and_si128(m, a), _mm_andnot_si128(m, b));
}

/* The lanes of ic (each in [0, n]) as four table entries t[ic], and the
 * entries after them: four scalar loads into a register, never a store
 * and reload of the lanes (narrow stores do not forward to a wide load). */
static inline void gather4(const float *t, __m128i ic, __m128 *t0, __m128 *t1)
{
    const int i0 = _mm_cvtsi128_si32(ic), i1 = _mm_cvtsi128_si32(_mm_shuffle_epi32(ic, 1));
    const int i2 = _mm_cvtsi128_si32(_mm_shuffle_epi32(ic, 2)), i3 = _mm_cvtsi128_si32(_mm_shuffle_epi32(ic, 3));
    *t0 = _mm_setr_ps(t[i0], t[i1], t[i2], t[i3]);
    *t1 = _mm_setr_ps(t[i0 + 1], t[i1 + 1], t[i2 + 1], t[i3 + 1]);
}

/* spsw__lerp01 on each lane (t has n + 2 entries; a lane below 0 or NaN
 * reads t[0], for lanes whose result is not used). */
static inline __m128 lerp01_4(const float *t, int n, __m128 x)
{
    const __m128 fx = _mm_mul_ps(x, _mm_set1_ps((float)n));
    const __m128i iv = _mm_cvttps_epi32(fx);
    const __m128i top = _mm_cmpgt_epi32(iv, _mm_set1_epi32(n - 1));
    const __m128i ic = _mm_andnot_si128(_mm_cmplt_epi32(iv, _mm_setzero_si128()), seli4(top, _mm_set1_epi32(n), iv));
    __m128 t0, t1;
    gather4(t, ic, &t0, &t1);
    const __m128 r = _mm_add_ps(t0, _mm_mul_ps(_mm_sub_ps(fx, _mm_cvtepi32_ps(iv)), _mm_sub_ps(t1, t0)));
    return sel4(_mm_castsi128_ps(top), _mm_set1_ps(t[n]), r);
}

/* spsw__exp_neg on each lane. */
static inline __m128 exp_neg4(__m128 x)
{
    const __m128 t = _mm_mul_ps(x, _mm_set1_ps(1.44269504f));
    const __m128i n = _mm_cvttps_epi32(_mm_sub_ps(t, _mm_set1_ps(0.5f)));
    const __m128 f = _mm_mul_ps(_mm_sub_ps(t, _mm_cvtepi32_ps(n)), _mm_set1_ps(0.693147181f));
    __m128 p = _mm_add_ps(_mm_set1_ps(1.0f / 120), _mm_mul_ps(f, _mm_set1_ps(1.0f / 720)));
    p = _mm_add_ps(_mm_set1_ps(1.0f / 24), _mm_mul_ps(f, p));
    p = _mm_add_ps(_mm_set1_ps(1.0f / 6), _mm_mul_ps(f, p));
    p = _mm_add_ps(_mm_set1_ps(0.5f), _mm_mul_ps(f, p));
    p = _mm_add_ps(_mm_set1_ps(1.0f), _mm_mul_ps(f, p));
    p = _mm_add_ps(_mm_set1_ps(1.0f), _mm_mul_ps(f, p));
    const __m128 sc = _mm_castsi128_ps(_mm_slli_epi32(_mm_add_epi32(n, _mm_set1_epi32(127)), 23));
    return _mm_and_ps(_mm_cmpgt_ps(x, _mm_set1_ps(-87.0f)), _mm_mul_ps(p, sc));
}

/* spsw__corr_alpha on each lane (a in [0, 1], e finite). */
static inline __m128 corr_alpha4(const float *lt, __m128 a, __m128 e)
{
    const __m128 one = _mm_set1_ps(1.0f);
    const __m128 fa = _mm_mul_ps(a, _mm_set1_ps((float)SPSW__LOG_N));
    const __m128i iv = _mm_cvttps_epi32(fa);
    const __m128i big = _mm_cmpgt_epi32(iv, _mm_set1_epi32(SPSW__LOG_N - 2)); /* i >= LOG_N - 1: log1pf */
    const __m128i ic = _mm_andnot_si128(big, _mm_andnot_si128(_mm_cmplt_epi32(iv, _mm_setzero_si128()), iv));
    __m128 t0, t1;
    gather4(lt, ic, &t0, &t1);
    __m128 L = _mm_add_ps(t0, _mm_mul_ps(_mm_sub_ps(fa, _mm_cvtepi32_ps(iv)), _mm_sub_ps(t1, t0)));
    const int nb = _mm_movemask_ps(_mm_castsi128_ps(big));
    if (nb) { /* near a = 1: rare */
        float av[SW_LANES], Lv[SW_LANES];
        _mm_storeu_ps(av, a);
        _mm_storeu_ps(Lv, L);
        for (int l = 0; l < SW_LANES; l++)
            if (nb >> l & 1) Lv[l] = log1pf(-av[l]);
        L = _mm_loadu_ps(Lv);
    }
    const __m128 r = _mm_sub_ps(one, exp_neg4(_mm_mul_ps(e, L)));
    return sel4(_mm_cmpge_ps(a, one), one, r);
}

/* Classify and shade four samples, (value, gradient) vg[l] with opacity
 * exponent e[l] (every lane holds one: unused lanes a copy of lane 0);
 * smp[l] is lane l's premultiplied rgba.  Returns the lanes to composite
 * (bit l: sample() would have returned > 0). */
static inline int sample4(const sw_cls_t *C, const __m128 *vg, const float *el, __m128 smp[SW_LANES])
{
    const spsw__classify_t *c = &C->cls;
    const __m128 zero = _mm_setzero_ps(), one = _mm_set1_ps(1.0f);
    __m128 V = vg[0], G0 = vg[1], G1 = vg[2], G2 = vg[3];
    _MM_TRANSPOSE4_PS(V, G0, G1, G2);
    /* spsw__tf_alpha */
    const int last = c->entries - 1;
    const __m128 fi = _mm_mul_ps(_mm_sub_ps(V, _mm_set1_ps(c->vmin)), _mm_set1_ps(c->scale));
    const __m128 mpos = _mm_cmpgt_ps(fi, zero);
    const __m128 mhi = _mm_and_ps(mpos, _mm_cmpge_ps(fi, _mm_set1_ps((float)last)));
    const __m128 mmid = _mm_andnot_ps(mhi, mpos);
    __m128i iv = _mm_cvttps_epi32(fi);
    __m128 fr = _mm_sub_ps(fi, _mm_cvtepi32_ps(iv));
    const __m128i lastm1 = _mm_set1_epi32(last - 1);
    const __m128i fix = _mm_cmpgt_epi32(iv, lastm1); /* a mid lane's i >= last (never, but as the scalar) */
    iv = seli4(fix, lastm1, iv);
    fr = sel4(_mm_castsi128_ps(fix), one, fr);
    iv = seli4(_mm_castps_si128(mmid), iv, seli4(_mm_castps_si128(mhi), lastm1, _mm_setzero_si128()));
    fr = sel4(mmid, fr, _mm_and_ps(mhi, one));
    const __m128 none = _mm_or_ps(_mm_andnot_ps(mpos, _mm_cmpnge_ps(V, _mm_set1_ps(-FLT_MAX))),
                                  _mm_and_ps(mhi, _mm_cmpgt_ps(V, _mm_set1_ps(FLT_MAX))));
    int ii[SW_LANES];
    _mm_storeu_si128((__m128i *)ii, iv);
    const ptrdiff_t as = c->astride;
    const float *p0 = c->atab + (ptrdiff_t)ii[0] * as, *p1 = c->atab + (ptrdiff_t)ii[1] * as;
    const float *p2 = c->atab + (ptrdiff_t)ii[2] * as, *p3 = c->atab + (ptrdiff_t)ii[3] * as;
    const __m128 A0 = _mm_setr_ps(p0[0], p1[0], p2[0], p3[0]);
    const __m128 A1 = _mm_setr_ps(p0[as], p1[as], p2[as], p3[as]);
    __m128 A = _mm_andnot_ps(none, _mm_add_ps(A0, _mm_mul_ps(fr, _mm_sub_ps(A1, A0))));
    __m128 act = _mm_cmpgt_ps(A, zero);
    if (!_mm_movemask_ps(act)) return 0;
    /* spsw__shade */
    __m128 col[SW_LANES];
    {
        float frs[SW_LANES];
        _mm_storeu_ps(frs, fr);
        for (int l = 0; l < SW_LANES; l++) {
            const float *t0 = c->table + 4 * (ptrdiff_t)ii[l];
            const __m128 r0 = _mm_loadu_ps(t0);
            col[l] = _mm_add_ps(r0, _mm_mul_ps(_mm_set1_ps(frs[l]), _mm_sub_ps(_mm_loadu_ps(t0 + 4), r0)));
        }
    }
    __m128 R = col[0], Gc = col[1], B = col[2], Araw = col[3];
    _MM_TRANSPOSE4_PS(R, Gc, B, Araw);
    const __m128 gw0 = _mm_mul_ps(G0, _mm_set1_ps(c->inv_spacing[0]));
    const __m128 gw1 = _mm_mul_ps(G1, _mm_set1_ps(c->inv_spacing[1]));
    const __m128 gw2 = _mm_mul_ps(G2, _mm_set1_ps(c->inv_spacing[2]));
    const __m128 gm2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(gw0, gw0), _mm_mul_ps(gw1, gw1)), _mm_mul_ps(gw2, gw2));
    __m128 E = _mm_setr_ps(el[0], el[1], el[2], el[3]);
    if (c->grad_ramp) {
        act = _mm_and_ps(act, _mm_cmpgt_ps(gm2, _mm_set1_ps(C->lut.gb2)));
        if (!_mm_movemask_ps(act)) return 0;
    }
    const __m128 gm = _mm_sqrt_ps(gm2);
    if (c->grad_ramp) {
        const __m128 m = _mm_mul_ps(_mm_sub_ps(gm, _mm_set1_ps(c->g_lo)), _mm_set1_ps(c->g_inv));
        act = _mm_and_ps(act, _mm_cmpgt_ps(m, zero));
        const __m128 mlt = _mm_cmplt_ps(m, one);
        if (c->folded) {
            A = sel4(mlt, Araw, A);
            E = sel4(mlt, _mm_set1_ps(c->fold_e), E);
        }
        A = sel4(mlt, _mm_mul_ps(A, m), A);
        act = _mm_and_ps(act, _mm_cmpnle_ps(A, zero));
        if (!_mm_movemask_ps(act)) return 0;
    }
    A = sel4(_mm_cmpgt_ps(A, one), one, A);
    /* opacity correction 1 - (1 - a)^e where e != 1: the view's table for
     * e = fold_e, else log table and exp */
    const __m128 corr = _mm_and_ps(act, _mm_cmpneq_ps(E, one));
    if (_mm_movemask_ps(corr)) {
        __m128 bytab = _mm_setzero_ps();
        if (C->lut.corr_tab) bytab = _mm_and_ps(corr, _mm_cmpeq_ps(E, _mm_set1_ps(c->fold_e)));
        const __m128 bylog = _mm_andnot_ps(bytab, corr);
        __m128 Ac = A;
        if (_mm_movemask_ps(bytab)) Ac = sel4(bytab, lerp01_4(C->lut.corr_tab, SPSW__CORR_N, A), Ac);
        if (_mm_movemask_ps(bylog)) Ac = sel4(bylog, corr_alpha4(C->lut.log_tab, A, E), Ac);
        A = Ac;
    }
    if (c->shade) {
        const __m128 ka = _mm_set1_ps(c->ka), kd = _mm_set1_ps(c->kd), ks = _mm_set1_ps(c->ks);
        const __m128 mdir = _mm_and_ps(_mm_cmpgt_ps(gm, _mm_set1_ps(1e-6f)), _mm_cmple_ps(gm, _mm_set1_ps(FLT_MAX)));
        const __m128 absm = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
        __m128 cr = ka, cg = ka, cb = ka, sr = zero, sg = zero, sb = zero;
        if (_mm_movemask_ps(_mm_and_ps(act, mdir))) {
            const __m128 inv = _mm_div_ps(one, gm);
            const __m128 n0 = _mm_mul_ps(gw0, inv), n1 = _mm_mul_ps(gw1, inv), n2 = _mm_mul_ps(gw2, inv);
            for (int l = 0; l < c->n_lights; l++) {
                const __m128 d = _mm_and_ps(absm, _mm_add_ps(_mm_add_ps(_mm_mul_ps(n0, _mm_set1_ps(c->L[l][0])),
                                                                        _mm_mul_ps(n1, _mm_set1_ps(c->L[l][1]))),
                                                             _mm_mul_ps(n2, _mm_set1_ps(c->L[l][2]))));
                __m128 sp = zero;
                if (c->ks > 0.0f) {
                    __m128 h = _mm_and_ps(absm, _mm_add_ps(_mm_add_ps(_mm_mul_ps(n0, _mm_set1_ps(c->Hv[l][0])),
                                                                      _mm_mul_ps(n1, _mm_set1_ps(c->Hv[l][1]))),
                                                           _mm_mul_ps(n2, _mm_set1_ps(c->Hv[l][2]))));
                    h = _mm_and_ps(mdir, h); /* lanes without a direction: any index, left out below */
                    sp = _mm_mul_ps(lerp01_4(C->lut.pow_tab, SPSW__POW_N, h), ks);
                }
                const __m128 kdd = _mm_mul_ps(kd, d);
                cr = _mm_add_ps(cr, _mm_mul_ps(kdd, _mm_set1_ps(c->Lc[l][0])));
                cg = _mm_add_ps(cg, _mm_mul_ps(kdd, _mm_set1_ps(c->Lc[l][1])));
                cb = _mm_add_ps(cb, _mm_mul_ps(kdd, _mm_set1_ps(c->Lc[l][2])));
                sr = _mm_add_ps(sr, _mm_mul_ps(sp, _mm_set1_ps(c->Lc[l][0])));
                sg = _mm_add_ps(sg, _mm_mul_ps(sp, _mm_set1_ps(c->Lc[l][1])));
                sb = _mm_add_ps(sb, _mm_mul_ps(sp, _mm_set1_ps(c->Lc[l][2])));
            }
            cr = sel4(mdir, cr, ka);
            cg = sel4(mdir, cg, ka);
            cb = sel4(mdir, cb, ka);
            sr = _mm_and_ps(mdir, sr);
            sg = _mm_and_ps(mdir, sg);
            sb = _mm_and_ps(mdir, sb);
        }
        R = _mm_add_ps(_mm_mul_ps(R, cr), sr);
        Gc = _mm_add_ps(_mm_mul_ps(Gc, cg), sg);
        B = _mm_add_ps(_mm_mul_ps(B, cb), sb);
        R = sel4(_mm_cmpgt_ps(R, one), one, R);
        Gc = sel4(_mm_cmpgt_ps(Gc, one), one, Gc);
        B = sel4(_mm_cmpgt_ps(B, one), one, B);
    }
    act = _mm_and_ps(act, _mm_cmpgt_ps(A, zero));
    smp[0] = _mm_mul_ps(R, A);
    smp[1] = _mm_mul_ps(Gc, A);
    smp[2] = _mm_mul_ps(B, A);
    smp[3] = A;
    _MM_TRANSPOSE4_PS(smp[0], smp[1], smp[2], smp[3]);
    return _mm_movemask_ps(act);
}

#if SW_HAVE_AVX2
/* ---- eight samples at once, where the CPU has AVX2 ----
 * sample4's arithmetic in 256-bit registers: the same operations in the
 * same order lane by lane (AVX2 without FMA; C11 contracts nothing), so the
 * planes stay bit-identical to the scalar code.  Compiled for AVX2 by
 * attribute and called only when the CPU reports it (sw_wide). */
SW_AVX2 static inline __m256 sel8(__m256 m, __m256 a, __m256 b)
{
    return _mm256_or_ps(_mm256_and_ps(m, a), _mm256_andnot_ps(m, b));
}

SW_AVX2 static inline __m256i seli8(__m256i m, __m256i a, __m256i b)
{
    return _mm256_or_si256(_mm256_and_si256(m, a), _mm256_andnot_si256(m, b));
}

/* t[ic] and t[ic + 1] of each lane (gather8: scalar loads; a wide store
 * of the indices forwards to the narrow loads that read them back). */
SW_AVX2 static inline void gather8(const float *t, __m256i ic, __m256 *t0, __m256 *t1)
{
    int i[8];
    _mm256_storeu_si256((__m256i *)(void *)i, ic);
    *t0 = _mm256_setr_ps(t[i[0]], t[i[1]], t[i[2]], t[i[3]], t[i[4]], t[i[5]], t[i[6]], t[i[7]]);
    *t1 = _mm256_setr_ps(t[i[0] + 1], t[i[1] + 1], t[i[2] + 1], t[i[3] + 1], t[i[4] + 1], t[i[5] + 1], t[i[6] + 1],
                         t[i[7] + 1]);
}

SW_AVX2 static inline __m256 lerp01_8(const float *t, int n, __m256 x)
{
    const __m256 fx = _mm256_mul_ps(x, _mm256_set1_ps((float)n));
    const __m256i iv = _mm256_cvttps_epi32(fx);
    const __m256i top = _mm256_cmpgt_epi32(iv, _mm256_set1_epi32(n - 1));
    const __m256i ic = _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), iv),
                                           seli8(top, _mm256_set1_epi32(n), iv));
    __m256 t0, t1;
    gather8(t, ic, &t0, &t1);
    const __m256 r = _mm256_add_ps(t0, _mm256_mul_ps(_mm256_sub_ps(fx, _mm256_cvtepi32_ps(iv)), _mm256_sub_ps(t1, t0)));
    return sel8(_mm256_castsi256_ps(top), _mm256_set1_ps(t[n]), r);
}

SW_AVX2 static inline __m256 exp_neg8(__m256 x)
{
    const __m256 t = _mm256_mul_ps(x, _mm256_set1_ps(1.44269504f));
    const __m256i n = _mm256_cvttps_epi32(_mm256_sub_ps(t, _mm256_set1_ps(0.5f)));
    const __m256 f = _mm256_mul_ps(_mm256_sub_ps(t, _mm256_cvtepi32_ps(n)), _mm256_set1_ps(0.693147181f));
    __m256 p = _mm256_add_ps(_mm256_set1_ps(1.0f / 120), _mm256_mul_ps(f, _mm256_set1_ps(1.0f / 720)));
    p = _mm256_add_ps(_mm256_set1_ps(1.0f / 24), _mm256_mul_ps(f, p));
    p = _mm256_add_ps(_mm256_set1_ps(1.0f / 6), _mm256_mul_ps(f, p));
    p = _mm256_add_ps(_mm256_set1_ps(0.5f), _mm256_mul_ps(f, p));
    p = _mm256_add_ps(_mm256_set1_ps(1.0f), _mm256_mul_ps(f, p));
    p = _mm256_add_ps(_mm256_set1_ps(1.0f), _mm256_mul_ps(f, p));
    const __m256 sc = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(n, _mm256_set1_epi32(127)), 23));
    return _mm256_and_ps(_mm256_cmp_ps(x, _mm256_set1_ps(-87.0f), _CMP_GT_OQ), _mm256_mul_ps(p, sc));
}

SW_AVX2 static inline __m256 corr_alpha8(const float *lt, __m256 a, __m256 e)
{
    const __m256 one = _mm256_set1_ps(1.0f);
    const __m256 fa = _mm256_mul_ps(a, _mm256_set1_ps((float)SPSW__LOG_N));
    const __m256i iv = _mm256_cvttps_epi32(fa);
    const __m256i big = _mm256_cmpgt_epi32(iv, _mm256_set1_epi32(SPSW__LOG_N - 2)); /* i >= LOG_N - 1: log1pf */
    const __m256i ic =
        _mm256_andnot_si256(big, _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), iv), iv));
    __m256 t0, t1;
    gather8(lt, ic, &t0, &t1);
    __m256 L = _mm256_add_ps(t0, _mm256_mul_ps(_mm256_sub_ps(fa, _mm256_cvtepi32_ps(iv)), _mm256_sub_ps(t1, t0)));
    const int nb = _mm256_movemask_ps(_mm256_castsi256_ps(big));
    if (nb) { /* near a = 1: rare */
        float av[8], Lv[8];
        _mm256_storeu_ps(av, a);
        _mm256_storeu_ps(Lv, L);
        for (int l = 0; l < 8; l++)
            if (nb >> l & 1) Lv[l] = log1pf(-av[l]);
        L = _mm256_loadu_ps(Lv);
    }
    const __m256 r = _mm256_sub_ps(one, exp_neg8(_mm256_mul_ps(e, L)));
    return sel8(_mm256_cmp_ps(a, one, _CMP_GE_OQ), one, r);
}

/* Four (value, gradient) registers of lanes 0-3 and four of lanes 4-7 as
 * four registers of eight lanes each (and back). */
SW_AVX2 static inline void soa8(const __m128 *v, __m256 o[4])
{
    __m128 a0 = v[0], a1 = v[1], a2 = v[2], a3 = v[3], b0 = v[4], b1 = v[5], b2 = v[6], b3 = v[7];
    _MM_TRANSPOSE4_PS(a0, a1, a2, a3);
    _MM_TRANSPOSE4_PS(b0, b1, b2, b3);
    o[0] = _mm256_set_m128(b0, a0);
    o[1] = _mm256_set_m128(b1, a1);
    o[2] = _mm256_set_m128(b2, a2);
    o[3] = _mm256_set_m128(b3, a3);
}

SW_AVX2 static inline void aos8(const __m256 o[4], __m128 *v)
{
    __m128 a0 = _mm256_castps256_ps128(o[0]), a1 = _mm256_castps256_ps128(o[1]);
    __m128 a2 = _mm256_castps256_ps128(o[2]), a3 = _mm256_castps256_ps128(o[3]);
    __m128 b0 = _mm256_extractf128_ps(o[0], 1), b1 = _mm256_extractf128_ps(o[1], 1);
    __m128 b2 = _mm256_extractf128_ps(o[2], 1), b3 = _mm256_extractf128_ps(o[3], 1);
    _MM_TRANSPOSE4_PS(a0, a1, a2, a3);
    _MM_TRANSPOSE4_PS(b0, b1, b2, b3);
    v[0] = a0;
    v[1] = a1;
    v[2] = a2;
    v[3] = a3;
    v[4] = b0;
    v[5] = b1;
    v[6] = b2;
    v[7] = b3;
}

/* sample4 for eight samples: vg[0..7], el[0..7]; smp[l] lane l's rgba. */
SW_AVX2 static int sample8(const sw_cls_t *C, const __m128 *vg, const float *el, __m128 smp[SW_BATCH])
{
    const spsw__classify_t *c = &C->cls;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    __m256 in[4];
    soa8(vg, in);
    const __m256 V = in[0], G0 = in[1], G1 = in[2], G2 = in[3];
    /* spsw__tf_alpha */
    const int last = c->entries - 1;
    const __m256 fi = _mm256_mul_ps(_mm256_sub_ps(V, _mm256_set1_ps(c->vmin)), _mm256_set1_ps(c->scale));
    const __m256 mpos = _mm256_cmp_ps(fi, zero, _CMP_GT_OQ);
    const __m256 mhi = _mm256_and_ps(mpos, _mm256_cmp_ps(fi, _mm256_set1_ps((float)last), _CMP_GE_OQ));
    const __m256 mmid = _mm256_andnot_ps(mhi, mpos);
    __m256i iv = _mm256_cvttps_epi32(fi);
    __m256 fr = _mm256_sub_ps(fi, _mm256_cvtepi32_ps(iv));
    const __m256i lastm1 = _mm256_set1_epi32(last - 1);
    const __m256i fix = _mm256_cmpgt_epi32(iv, lastm1);
    iv = seli8(fix, lastm1, iv);
    fr = sel8(_mm256_castsi256_ps(fix), one, fr);
    iv = seli8(_mm256_castps_si256(mmid), iv, seli8(_mm256_castps_si256(mhi), lastm1, _mm256_setzero_si256()));
    fr = sel8(mmid, fr, _mm256_and_ps(mhi, one));
    const __m256 none =
        _mm256_or_ps(_mm256_andnot_ps(mpos, _mm256_cmp_ps(V, _mm256_set1_ps(-FLT_MAX), _CMP_NGE_UQ)),
                     _mm256_and_ps(mhi, _mm256_cmp_ps(V, _mm256_set1_ps(FLT_MAX), _CMP_GT_OQ)));
    int ii[8];
    _mm256_storeu_si256((__m256i *)(void *)ii, iv);
    const ptrdiff_t as = c->astride;
    const float *p[8];
    for (int l = 0; l < 8; l++) p[l] = c->atab + (ptrdiff_t)ii[l] * as;
    const __m256 A0 = _mm256_setr_ps(p[0][0], p[1][0], p[2][0], p[3][0], p[4][0], p[5][0], p[6][0], p[7][0]);
    const __m256 A1 = _mm256_setr_ps(p[0][as], p[1][as], p[2][as], p[3][as], p[4][as], p[5][as], p[6][as], p[7][as]);
    __m256 A = _mm256_andnot_ps(none, _mm256_add_ps(A0, _mm256_mul_ps(fr, _mm256_sub_ps(A1, A0))));
    __m256 act = _mm256_cmp_ps(A, zero, _CMP_GT_OQ);
    if (!_mm256_movemask_ps(act)) return 0;
    /* spsw__shade */
    __m128 col[8];
    {
        float frs[8];
        _mm256_storeu_ps(frs, fr);
        for (int l = 0; l < 8; l++) {
            const float *t0 = c->table + 4 * (ptrdiff_t)ii[l];
            const __m128 r0 = _mm_loadu_ps(t0);
            col[l] = _mm_add_ps(r0, _mm_mul_ps(_mm_set1_ps(frs[l]), _mm_sub_ps(_mm_loadu_ps(t0 + 4), r0)));
        }
    }
    __m256 rgba[4];
    soa8(col, rgba);
    __m256 R = rgba[0], Gc = rgba[1], B = rgba[2];
    const __m256 Araw = rgba[3];
    const __m256 gw0 = _mm256_mul_ps(G0, _mm256_set1_ps(c->inv_spacing[0]));
    const __m256 gw1 = _mm256_mul_ps(G1, _mm256_set1_ps(c->inv_spacing[1]));
    const __m256 gw2 = _mm256_mul_ps(G2, _mm256_set1_ps(c->inv_spacing[2]));
    const __m256 gm2 =
        _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(gw0, gw0), _mm256_mul_ps(gw1, gw1)), _mm256_mul_ps(gw2, gw2));
    __m256 E = _mm256_loadu_ps(el);
    if (c->grad_ramp) {
        act = _mm256_and_ps(act, _mm256_cmp_ps(gm2, _mm256_set1_ps(C->lut.gb2), _CMP_GT_OQ));
        if (!_mm256_movemask_ps(act)) return 0;
    }
    const __m256 gm = _mm256_sqrt_ps(gm2);
    if (c->grad_ramp) {
        const __m256 m = _mm256_mul_ps(_mm256_sub_ps(gm, _mm256_set1_ps(c->g_lo)), _mm256_set1_ps(c->g_inv));
        act = _mm256_and_ps(act, _mm256_cmp_ps(m, zero, _CMP_GT_OQ));
        const __m256 mlt = _mm256_cmp_ps(m, one, _CMP_LT_OQ);
        if (c->folded) {
            A = sel8(mlt, Araw, A);
            E = sel8(mlt, _mm256_set1_ps(c->fold_e), E);
        }
        A = sel8(mlt, _mm256_mul_ps(A, m), A);
        act = _mm256_and_ps(act, _mm256_cmp_ps(A, zero, _CMP_NLE_UQ));
        if (!_mm256_movemask_ps(act)) return 0;
    }
    A = sel8(_mm256_cmp_ps(A, one, _CMP_GT_OQ), one, A);
    const __m256 corr = _mm256_and_ps(act, _mm256_cmp_ps(E, one, _CMP_NEQ_UQ));
    if (_mm256_movemask_ps(corr)) {
        __m256 bytab = _mm256_setzero_ps();
        if (C->lut.corr_tab) bytab = _mm256_and_ps(corr, _mm256_cmp_ps(E, _mm256_set1_ps(c->fold_e), _CMP_EQ_OQ));
        const __m256 bylog = _mm256_andnot_ps(bytab, corr);
        __m256 Ac = A;
        if (_mm256_movemask_ps(bytab)) Ac = sel8(bytab, lerp01_8(C->lut.corr_tab, SPSW__CORR_N, A), Ac);
        if (_mm256_movemask_ps(bylog)) Ac = sel8(bylog, corr_alpha8(C->lut.log_tab, A, E), Ac);
        A = Ac;
    }
    if (c->shade) {
        const __m256 ka = _mm256_set1_ps(c->ka), kd = _mm256_set1_ps(c->kd), ks = _mm256_set1_ps(c->ks);
        const __m256 mdir = _mm256_and_ps(_mm256_cmp_ps(gm, _mm256_set1_ps(1e-6f), _CMP_GT_OQ),
                                          _mm256_cmp_ps(gm, _mm256_set1_ps(FLT_MAX), _CMP_LE_OQ));
        const __m256 absm = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
        __m256 cr = ka, cg = ka, cb = ka, sr = zero, sg = zero, sb = zero;
        if (_mm256_movemask_ps(_mm256_and_ps(act, mdir))) {
            const __m256 inv = _mm256_div_ps(one, gm);
            const __m256 n0 = _mm256_mul_ps(gw0, inv), n1 = _mm256_mul_ps(gw1, inv), n2 = _mm256_mul_ps(gw2, inv);
            for (int l = 0; l < c->n_lights; l++) {
                const __m256 d = _mm256_and_ps(
                    absm, _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(n0, _mm256_set1_ps(c->L[l][0])),
                                                      _mm256_mul_ps(n1, _mm256_set1_ps(c->L[l][1]))),
                                        _mm256_mul_ps(n2, _mm256_set1_ps(c->L[l][2]))));
                __m256 sp = zero;
                if (c->ks > 0.0f) {
                    __m256 h = _mm256_and_ps(
                        absm, _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(n0, _mm256_set1_ps(c->Hv[l][0])),
                                                          _mm256_mul_ps(n1, _mm256_set1_ps(c->Hv[l][1]))),
                                            _mm256_mul_ps(n2, _mm256_set1_ps(c->Hv[l][2]))));
                    h = _mm256_and_ps(mdir, h);
                    sp = _mm256_mul_ps(lerp01_8(C->lut.pow_tab, SPSW__POW_N, h), ks);
                }
                const __m256 kdd = _mm256_mul_ps(kd, d);
                cr = _mm256_add_ps(cr, _mm256_mul_ps(kdd, _mm256_set1_ps(c->Lc[l][0])));
                cg = _mm256_add_ps(cg, _mm256_mul_ps(kdd, _mm256_set1_ps(c->Lc[l][1])));
                cb = _mm256_add_ps(cb, _mm256_mul_ps(kdd, _mm256_set1_ps(c->Lc[l][2])));
                sr = _mm256_add_ps(sr, _mm256_mul_ps(sp, _mm256_set1_ps(c->Lc[l][0])));
                sg = _mm256_add_ps(sg, _mm256_mul_ps(sp, _mm256_set1_ps(c->Lc[l][1])));
                sb = _mm256_add_ps(sb, _mm256_mul_ps(sp, _mm256_set1_ps(c->Lc[l][2])));
            }
            cr = sel8(mdir, cr, ka);
            cg = sel8(mdir, cg, ka);
            cb = sel8(mdir, cb, ka);
            sr = _mm256_and_ps(mdir, sr);
            sg = _mm256_and_ps(mdir, sg);
            sb = _mm256_and_ps(mdir, sb);
        }
        R = _mm256_add_ps(_mm256_mul_ps(R, cr), sr);
        Gc = _mm256_add_ps(_mm256_mul_ps(Gc, cg), sg);
        B = _mm256_add_ps(_mm256_mul_ps(B, cb), sb);
        R = sel8(_mm256_cmp_ps(R, one, _CMP_GT_OQ), one, R);
        Gc = sel8(_mm256_cmp_ps(Gc, one, _CMP_GT_OQ), one, Gc);
        B = sel8(_mm256_cmp_ps(B, one, _CMP_GT_OQ), one, B);
    }
    act = _mm256_and_ps(act, _mm256_cmp_ps(A, zero, _CMP_GT_OQ));
    const __m256 o[4] = {_mm256_mul_ps(R, A), _mm256_mul_ps(Gc, A), _mm256_mul_ps(B, A), A};
    aos8(o, smp);
    return _mm256_movemask_ps(act);
}
#endif /* SW_HAVE_AVX2 */

/* Composite the batch's samples over their pixels, mark the pixels that
 * became opaque (sk: links, NULL without ERT); returns how many did. */
static inline long batch_flush(const sw_cls_t *C, sw_batch_t *bt, int *sk, float ert)
{
    const int n = bt->n;
    const int W = C->wide ? 2 * SW_LANES : SW_LANES;
    const int top = (n + W - 1) / W * W; /* the lanes sampled */
    for (int l = n; l < top; l++) {
        const int from = l / W * W;
        bt->vg[l] = bt->vg[from];
        bt->e[l] = bt->e[from];
    }
    __m128 smp[SW_BATCH];
    int m = 0;
#if SW_HAVE_AVX2
    if (C->wide) for (int h = 0; h < top; h += 8) m |= sample8(C, bt->vg + h, bt->e + h, smp + h) << h;
    else
#endif
        for (int h = 0; h < top; h += SW_LANES) m |= sample4(C, bt->vg + h, bt->e + h, smp + h) << h;
    m &= (1 << n) - 1;
    long nop = 0;
    for (int l = 0; l < n; l++) {
        float *px = bt->px[l];
        if (m >> l & 1) {
            const __m128 p = _mm_loadu_ps(px);
            _mm_storeu_ps(px, _mm_add_ps(p, _mm_mul_ps(_mm_set1_ps(1.0f - px[3]), smp[l])));
        }
        if (sk && px[3] >= ert) {
            sk[bt->lu[l]] = bt->lu[l] + 1;
            nop++;
        }
    }
    bt->n = 0;
    return nop;
}

/* A corner record as (value, gradient) in a register (rec_load's scales). */
static inline __m128 rec_load4(const unsigned char *p, size_t rec, __m128 scl)
{
    if (rec == 8) {
        __m128i q = _mm_loadl_epi64((const __m128i *)(const void *)p);
        q = _mm_srai_epi32(_mm_unpacklo_epi16(q, q), 16);
        return _mm_mul_ps(_mm_cvtepi32_ps(q), scl);
    }
    return _mm_loadu_ps((const float *)(const void *)p);
}
#endif

/* Can a sample interpolated from corner values in [mn, mx] have opacity?
 * (Conservative: the range is widened against rounding of the bilinear
 * weights; NaN counts as "can".) */
static inline int range_opaque(const sw_cls_t *C, float mn, float mx)
{
    if (!(mn == mn) || !(mx == mx)) return 1;
    const spsw__classify_t *c = &C->cls;
    const float tol = 1e-5f * (fabsf(mn) + fabsf(mx));
    const float fa = (mn - tol - c->vmin) * c->scale, fb = (mx + tol - c->vmin) * c->scale;
    const int last = c->entries - 1;
    int lo, hi;
    if (!(fa > 0.0f)) lo = 0;
    else if (fa >= (float)last) lo = last - 1;
    else lo = (int)fa;
    if (!(fb > 0.0f)) hi = 0;
    else if (fb >= (float)last) hi = last;
    else hi = (int)fb + 1;
    if (hi > last) hi = last;
    return C->nz[hi + 1] - C->nz[lo] != 0;
}

/* ------------------------------------------------------------ preprocess */
typedef struct {
    atomic_int next;           /* next slice (or chunk) to build (index from k0) */
    atomic_size_t bytes;       /* bytes appended so far */
    atomic_int overflow, nomem;
} sw_sync_t;

typedef struct {
    const spsw_volume_t *v;
    const spsw_factor_t *f;
    sw_slab_t *S;
    const sw_cls_t *C;
    const spsw_allocator_t *alloc;
    spsw__swcache_t *cache;
    sw_sync_t *sy;
    size_t budget;             /* stop (overflow) above this */
    int chunk;                 /* > 0: layers per chunk, built from a copy in slice order (build_chunk) */
    const int *skip;           /* slab mode with ERT: opaque-pixel links at the slab's start */
    const spsw_plane_t *out;
} sw_build_t;

/* Next pixel at or after u (plane-relative) that is not opaque; reads only. */
static inline int skip_peek(const int *s, int u)
{
    while (s[u] != u) u = s[u];
    return u;
}

/* Keep only cells with a pixel that is not opaque yet (slab mode: those
 * pixels stay opaque, so a hidden cell's samples would never be taken). */
static void mask_hidden(const sw_build_t *B, int k, unsigned char *cell, unsigned char *vis)
{
    const sw_slab_t *S = B->S;
    const spsw_factor_t *f = B->f;
    const spsw_plane_t *out = B->out;
    const int nci = S->ci1 - S->ci0 + 1, ncj = S->ncj;
    const spsw_box_t *b = &S->box;
    double s, tu, tv;
    spsw__slice_xform(f, layer_z(k, S->ss), &s, &tu, &tv);
    int pa, pb, qa, qb;
    spsw__owned_pixels(b->lo[S->ia], b->hi[S->ia], f->domain[S->ia], s, tu, f->width, &pa, &pb);
    spsw__owned_pixels(b->lo[S->ja], b->hi[S->ja], f->domain[S->ja], s, tv, f->height, &qa, &qb);
    if (pa < out->x) pa = out->x;
    if (pb > out->x + out->w) pb = out->x + out->w;
    if (qa < out->y) qa = out->y;
    if (qb > out->y + out->h) qb = out->y + out->h;
    memset(vis, 0, (size_t)nci * ncj);
    const double inv_s = 1.0 / s;
    const size_t ss = (size_t)out->w + 1;
    for (int v = qa; v < qb; v++) {
        int j = (int)((v - tv) * inv_s);
        if (j < S->cj0) j = S->cj0;
        if (j > S->cj1) j = S->cj1;
        unsigned char *vr = vis + (size_t)(j - S->cj0) * nci;
        const int *sk = B->skip + (size_t)(v - out->y) * ss;
        if (inv_s <= 1.0) {
            /* a pixel further moves at most one cell: a run of pixels that
             * are not opaque covers the cells from its first pixel's to
             * its last's, each of them, as the walk pixel by pixel finds */
            for (int u = out->x + skip_peek(sk, pa - out->x); u < pb;) {
                int e = u + 1; /* after the run's last pixel */
#if defined(__SSE2__) && defined(__GNUC__)
                for (; e + 3 < pb; e += 4) { /* four links at a time */
                    const int le = e - out->x;
                    const int m = _mm_movemask_ps(_mm_castsi128_ps(
                        _mm_cmpeq_epi32(_mm_loadu_si128((const __m128i *)(const void *)(sk + le)),
                                        _mm_add_epi32(_mm_set1_epi32(le), _mm_setr_epi32(0, 1, 2, 3)))));
                    if (m != 0xf) {
                        e += __builtin_ctz(~(unsigned)m & 0xfu);
                        break;
                    }
                }
#endif
                while (e < pb && sk[e - out->x] == e - out->x) e++;
                const int ue = e - 1; /* the run's last pixel */
                int i0 = (int)((u - tu) * inv_s), i1 = (int)((ue - tu) * inv_s);
                if (i0 < S->ci0) i0 = S->ci0;
                if (i1 > S->ci1) i1 = S->ci1;
                if (i1 < S->ci0) i1 = S->ci0;
                if (i0 > S->ci1) i0 = S->ci1;
                memset(vr + (i0 - S->ci0), 1, (size_t)(i1 - i0 + 1));
                if (ue + 1 >= pb) break;
                u = out->x + skip_peek(sk, ue + 1 - out->x);
            }
            continue;
        }
        for (int u = out->x + skip_peek(sk, pa - out->x); u < pb; u = out->x + skip_peek(sk, u + 1 - out->x)) {
            int i = (int)((u - tu) * inv_s);
            if (i < S->ci0) i = S->ci0;
            if (i > S->ci1) i = S->ci1;
            vr[i - S->ci0] = 1;
        }
    }
    size_t q = 0;
#if defined(__SSE2__)
    for (; q + 16 <= (size_t)nci * ncj; q += 16) {
        __m128i *c = (__m128i *)(void *)(cell + q);
        _mm_storeu_si128(c, _mm_and_si128(_mm_loadu_si128(c), _mm_loadu_si128((const __m128i *)(const void *)(vis + q))));
    }
#endif
    for (; q < (size_t)nci * ncj; q++) cell[q] &= vis[q];
}

static int grow(const spsw_allocator_t *a, void **p, size_t *cap, size_t need, size_t elem, size_t *bytes)
{
    if (need <= *cap) return 0;
    size_t nc = *cap ? *cap : 256;
    while (nc < need) nc *= 2;
    void *q = spsw__alloc(a, nc * elem);
    if (!q) return -1;
    if (*p && *cap) memcpy(q, *p, *cap * elem);
    spsw__free(a, *p);
    *bytes += (nc - *cap) * elem;
    *p = q;
    *cap = nc;
    return 0;
}

/* o[x] = c[x] as floats, n of them. */
static void u8_to_float(const unsigned char *restrict c, int n, float *restrict o)
{
    int x = 0;
#if defined(__SSE2__)
    const __m128i z = _mm_setzero_si128();
    for (; x + 16 <= n; x += 16) {
        const __m128i b = _mm_loadu_si128((const __m128i *)(const void *)(c + x));
        const __m128i lo = _mm_unpacklo_epi8(b, z), hi = _mm_unpackhi_epi8(b, z);
        _mm_storeu_ps(o + x, _mm_cvtepi32_ps(_mm_unpacklo_epi16(lo, z)));
        _mm_storeu_ps(o + x + 4, _mm_cvtepi32_ps(_mm_unpackhi_epi16(lo, z)));
        _mm_storeu_ps(o + x + 8, _mm_cvtepi32_ps(_mm_unpacklo_epi16(hi, z)));
        _mm_storeu_ps(o + x + 12, _mm_cvtepi32_ps(_mm_unpackhi_epi16(hi, z)));
    }
#endif
    for (; x < n; x++) o[x] = (float)c[x];
}

/* Slice k's voxel values (the cells' corners) as floats, row by row: the
 * rows y with use[y] (NULL: all). */
static void slice_values(const sw_build_t *B, const unsigned char *base, int ni, int nj, float *V,
                         const unsigned char *use)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    const ptrdiff_t si = v->strides[S->ia], sj = v->strides[S->ja];
    const int oi = v->offset[S->ia], oj = v->offset[S->ja];
    const ptrdiff_t asi = si < 0 ? -si : si, ds = (ptrdiff_t)spsw_dtype_size(v->dtype);
    if (sj == ds && asi > 8 * ds) {
        /* the rows are strided, the columns contiguous: read in memory
         * order, column by column, each run of rows in use at once */
        const unsigned char *p0 = base + (ptrdiff_t)(S->cj0 - oj) * sj + (ptrdiff_t)(S->ci0 - oi) * si;
        for (int y0 = 0; y0 < nj;) {
            if (use && !use[y0]) {
                y0++;
                continue;
            }
            int y1 = y0 + 1;
            while (y1 < nj && (!use || use[y1])) y1++;
            int x = 0;
            if (v->dtype == SPSW_U8) /* four columns at a time: a row's four floats in one store */
                for (; x + 4 <= ni; x += 4) {
                    const unsigned char *c0 = p0 + (ptrdiff_t)x * si + (ptrdiff_t)y0 * sj;
                    const unsigned char *c1 = c0 + si, *c2 = c1 + si, *c3 = c2 + si;
                    float *o = V + (size_t)y0 * ni + x;
                    for (int y = 0; y < y1 - y0; y++, o += ni) {
                        o[0] = (float)c0[y];
                        o[1] = (float)c1[y];
                        o[2] = (float)c2[y];
                        o[3] = (float)c3[y];
                    }
                }
            for (; x < ni; x++) {
                const unsigned char *col = p0 + (ptrdiff_t)x * si + (ptrdiff_t)y0 * sj;
                float *o = V + (size_t)y0 * ni + x;
                if (v->dtype == SPSW_U8)
                    for (int y = 0; y < y1 - y0; y++) o[(size_t)y * ni] = (float)col[y];
                else
                    for (int y = 0; y < y1 - y0; y++) o[(size_t)y * ni] = spsw__load(v->dtype, col + (ptrdiff_t)y * sj);
            }
            y0 = y1;
        }
        return;
    }
    for (int y = 0; y < nj; y++) {
        if (use && !use[y]) continue;
        const unsigned char *row = base + (ptrdiff_t)(S->cj0 + y - oj) * sj + (ptrdiff_t)(S->ci0 - oi) * si;
        float *o = V + (size_t)y * ni;
        if (v->dtype == SPSW_U8 && si == 1)
            u8_to_float(row, ni, o);
        else
            for (int x = 0; x < ni; x++) o[x] = spsw__load(v->dtype, row + (ptrdiff_t)x * si);
    }
}

/* Elementwise lo = min(lo, c), hi = max(hi, c) over n bytes (SSE2 where
 * the target has it: compilers do not vectorise this loop at -O2). */
static void minmax_u8(const unsigned char *restrict c, int n, unsigned char *restrict lo, unsigned char *restrict hi)
{
    int y = 0;
#if defined(__SSE2__)
    for (; y + 16 <= n; y += 16) {
        const __m128i v = _mm_loadu_si128((const __m128i *)(const void *)(c + y));
        __m128i *l = (__m128i *)(void *)(lo + y), *h = (__m128i *)(void *)(hi + y);
        _mm_storeu_si128(l, _mm_min_epu8(_mm_loadu_si128(l), v));
        _mm_storeu_si128(h, _mm_max_epu8(_mm_loadu_si128(h), v));
    }
#endif
    for (; y < n; y++) {
        lo[y] = c[y] < lo[y] ? c[y] : lo[y];
        hi[y] = c[y] > hi[y] ? c[y] : hi[y];
    }
}

/* The least and greatest of n bytes. */
static void range_u8(const unsigned char *restrict c, int n, unsigned char *lo_out, unsigned char *hi_out)
{
    unsigned char lo = 255, hi = 0;
    int x = 0;
#if defined(__SSE2__)
    if (n >= 16) {
        __m128i l = _mm_set1_epi8((char)-1), h = _mm_setzero_si128();
        for (; x + 16 <= n; x += 16) {
            const __m128i v = _mm_loadu_si128((const __m128i *)(const void *)(c + x));
            l = _mm_min_epu8(l, v);
            h = _mm_max_epu8(h, v);
        }
        unsigned char l16[16], h16[16];
        _mm_storeu_si128((__m128i *)(void *)l16, l);
        _mm_storeu_si128((__m128i *)(void *)h16, h);
        for (int q = 0; q < 16; q++) {
            lo = l16[q] < lo ? l16[q] : lo;
            hi = h16[q] > hi ? h16[q] : hi;
        }
    }
#endif
    for (; x < n; x++) {
        lo = c[x] < lo ? c[x] : lo;
        hi = c[x] > hi ? c[x] : hi;
    }
    *lo_out = lo;
    *hi_out = hi;
}

/* The value ranges of slice base's voxel rows (the cells' corners, x from
 * ci0 to ci1 + 1), widened into rmn[y], rmx[y] (nj rows); *nan set when
 * one holds a NaN.  One pass without conversions, in memory order (rows
 * along x, or columns when the rows are strided): most of what an empty
 * region costs. */
static void slice_ranges(const sw_build_t *B, const unsigned char *base, int ni, int nj, float *rmn, float *rmx,
                         int *nan)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    const ptrdiff_t si = v->strides[S->ia], sj = v->strides[S->ja];
    const unsigned char *p0 =
        base + (ptrdiff_t)(S->cj0 - v->offset[S->ja]) * sj + (ptrdiff_t)(S->ci0 - v->offset[S->ia]) * si;
    if (v->dtype == SPSW_U8 && si == 1) {
        for (int y = 0; y < nj; y++) {
            unsigned char lo, hi;
            range_u8(p0 + (ptrdiff_t)y * sj, ni, &lo, &hi);
            rmn[y] = (float)lo < rmn[y] ? (float)lo : rmn[y];
            rmx[y] = (float)hi > rmx[y] ? (float)hi : rmx[y];
        }
        return;
    }
    if (v->dtype == SPSW_U8 && sj == 1 && nj <= 4096) {
        unsigned char lo[4096], hi[4096];
        memset(lo, 255, (size_t)nj);
        memset(hi, 0, (size_t)nj);
        for (int x = 0; x < ni; x++) minmax_u8(p0 + (ptrdiff_t)x * si, nj, lo, hi);
        for (int y = 0; y < nj; y++) {
            rmn[y] = (float)lo[y] < rmn[y] ? (float)lo[y] : rmn[y];
            rmx[y] = (float)hi[y] > rmx[y] ? (float)hi[y] : rmx[y];
        }
        return;
    }
    const spsw_dtype_t dt = v->dtype;
    const int by_col = sj != 0 && (sj < 0 ? -sj : sj) < (si < 0 ? -si : si);
    for (int a = 0; a < (by_col ? ni : nj); a++)
        for (int b = 0; b < (by_col ? nj : ni); b++) {
            const int x = by_col ? a : b, y = by_col ? b : a;
            const float q = spsw__load(dt, p0 + (ptrdiff_t)x * si + (ptrdiff_t)y * sj);
            if (!(q == q)) *nan = 1;
            rmn[y] = q < rmn[y] ? q : rmn[y];
            rmx[y] = q > rmx[y] ? q : rmx[y];
        }
}

/* Which cell rows of layer kk can pass the value test (live[y], ncj
 * bytes), and which voxel rows their corners need (use[y], nj bytes):
 * a cell row whose two voxel rows (of both slices around an interpolated
 * layer) span a value range of no opacity cannot pass.  The range is
 * widened by more than any cell's (range_opaque widens by 1e-5 of the
 * bounds' sum), so the test never drops a cell the per-cell test keeps.
 * Returns whether any cell row is live.  rmn, rmx: nj floats. */
static int live_rows(const sw_build_t *B, int kk, int ni, int nj, float *rmn, float *rmx, unsigned char *live,
                     unsigned char *use)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    const int ss = S->ss, k = kk / ss;
    const ptrdiff_t sk = v->strides[S->axis];
    const unsigned char *base = v->data + (ptrdiff_t)(k - v->offset[S->axis]) * sk;
    int nan = 0;
    if (nj < 2) return 0;
    for (int y = 0; y < nj; y++) {
        rmn[y] = INFINITY;
        rmx[y] = -INFINITY;
    }
    slice_ranges(B, base, ni, nj, rmn, rmx, &nan);
    if (kk % ss) slice_ranges(B, base + sk, ni, nj, rmn, rmx, &nan);
    const int ncj = nj - 1;
    int any = 0;
    memset(use, 0, (size_t)nj);
    for (int y = 0; y < ncj; y++) {
        const float a = rmn[y] < rmn[y + 1] ? rmn[y] : rmn[y + 1], b = rmx[y] > rmx[y + 1] ? rmx[y] : rmx[y + 1];
        const float m = fabsf(a) > fabsf(b) ? fabsf(a) : fabsf(b);
        const float d = 4e-5f * m + FLT_MIN;
        live[y] = (unsigned char)(nan || range_opaque(B->C, a - d, b + d));
        if (live[y]) use[y] = use[y + 1] = 1;
        any |= live[y];
    }
    return any;
}

/* u8 slice k's voxel at the slab's first cell (S = 1), *si and *sj its
 * strides along i and j; NULL unless one of them is 1. */
static const unsigned char *u8_slice(const sw_build_t *B, int k, ptrdiff_t *si, ptrdiff_t *sj)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    if (v->dtype != SPSW_U8 || S->ss != 1 || (v->strides[S->ia] != 1 && v->strides[S->ja] != 1)) return NULL;
    *si = v->strides[S->ia];
    *sj = v->strides[S->ja];
    return v->data + (ptrdiff_t)(k - v->offset[S->axis]) * v->strides[S->axis] +
           (ptrdiff_t)(S->cj0 - v->offset[S->ja]) * *sj + (ptrdiff_t)(S->ci0 - v->offset[S->ia]) * *si;
}

/* The least and greatest of a cell's four corner bytes: p[0], p[1] of one
 * voxel line and q[0], q[1] of the next. */
static inline void corner_range(const unsigned char *p, const unsigned char *q, int *mn, int *mx)
{
    const int a = p[0] < p[1] ? p[0] : p[1], b = q[0] < q[1] ? q[0] : q[1];
    const int c = p[0] > p[1] ? p[0] : p[1], d = q[0] > q[1] ? q[0] : q[1];
    *mn = a < b ? a : b;
    *mx = c > d ? c : d;
}

#if defined(__SSE2__)
/* The byte value test of sixteen cells along two voxel lines p and q
 * (corners p[k], p[k + 1], q[k], q[k + 1]): 1 where the cell passes, else
 * 0.  iv: the interval test (mx >= A and mn <= B, A and B broadcast);
 * otherwise the table T. */
static inline __m128i cells16(const unsigned char *p, const unsigned char *q, int iv, __m128i A, __m128i B,
                              const uint16_t *T)
{
    const __m128i a0 = _mm_loadu_si128((const __m128i *)(const void *)p),
                  a1 = _mm_loadu_si128((const __m128i *)(const void *)(p + 1)),
                  b0 = _mm_loadu_si128((const __m128i *)(const void *)q),
                  b1 = _mm_loadu_si128((const __m128i *)(const void *)(q + 1));
    const __m128i mn = _mm_min_epu8(_mm_min_epu8(a0, a1), _mm_min_epu8(b0, b1));
    const __m128i mx = _mm_max_epu8(_mm_max_epu8(a0, a1), _mm_max_epu8(b0, b1));
    if (iv)
        return _mm_and_si128(_mm_and_si128(_mm_cmpeq_epi8(_mm_max_epu8(mx, A), mx),
                                           _mm_cmpeq_epi8(_mm_min_epu8(mn, B), mn)),
                             _mm_set1_epi8(1));
    unsigned char l16[16], h16[16], r[16];
    _mm_storeu_si128((__m128i *)(void *)l16, mn);
    _mm_storeu_si128((__m128i *)(void *)h16, mx);
    for (int k = 0; k < 16; k++) r[k] = (unsigned char)(h16[k] >= T[l16[k]]);
    return _mm_loadu_si128((const __m128i *)(const void *)r);
}

/* Whether the interval test applies, and its bounds broadcast. */
static inline int cells16_setup(const sw_cls_t *C, __m128i *A, __m128i *B)
{
    const int iv = C->u8_iv && C->u8_a <= 255 && C->u8_b >= 0;
    *A = _mm_set1_epi8((char)(iv ? C->u8_a : 0));
    *B = _mm_set1_epi8((char)(iv ? C->u8_b : 0));
    return iv;
}
#endif

#if defined(__SSE2__)
/* dst[c * ds + r] = src[r * ss + c] for a 16 x 16 block of bytes: four
 * rounds of interleaving (bytes, pairs, quads, eights). */
static void transpose16(const unsigned char *src, ptrdiff_t ss, unsigned char *dst, ptrdiff_t ds)
{
    __m128i a[16], b[16];
    for (int r = 0; r < 16; r++) a[r] = _mm_loadu_si128((const __m128i *)(const void *)(src + r * ss));
    for (int r = 0; r < 8; r++) {
        b[2 * r] = _mm_unpacklo_epi8(a[2 * r], a[2 * r + 1]);
        b[2 * r + 1] = _mm_unpackhi_epi8(a[2 * r], a[2 * r + 1]);
    }
    for (int q = 0; q < 4; q++)
        for (int h = 0; h < 2; h++) {
            a[4 * q + 2 * h] = _mm_unpacklo_epi16(b[4 * q + h], b[4 * q + 2 + h]);
            a[4 * q + 2 * h + 1] = _mm_unpackhi_epi16(b[4 * q + h], b[4 * q + 2 + h]);
        }
    for (int q = 0; q < 2; q++)
        for (int h = 0; h < 4; h++) {
            b[8 * q + 2 * h] = _mm_unpacklo_epi32(a[8 * q + h], a[8 * q + 4 + h]);
            b[8 * q + 2 * h + 1] = _mm_unpackhi_epi32(a[8 * q + h], a[8 * q + 4 + h]);
        }
    for (int h = 0; h < 8; h++) {
        a[2 * h] = _mm_unpacklo_epi64(b[h], b[8 + h]);
        a[2 * h + 1] = _mm_unpackhi_epi64(b[h], b[8 + h]);
    }
    for (int c = 0; c < 16; c++) _mm_storeu_si128((__m128i *)(void *)(dst + c * ds), a[c]);
}

#if SW_HAVE_AVX2
/* transpose16 of the blocks at src and src + 16 side by side, one in each
 * half of 256-bit registers (the unpacks work within halves). */
SW_AVX2 static void transpose16x2(const unsigned char *src, ptrdiff_t ss, unsigned char *dst, ptrdiff_t ds)
{
    __m256i a[16], b[16];
    for (int r = 0; r < 16; r++) a[r] = _mm256_loadu_si256((const __m256i *)(const void *)(src + r * ss));
    for (int r = 0; r < 8; r++) {
        b[2 * r] = _mm256_unpacklo_epi8(a[2 * r], a[2 * r + 1]);
        b[2 * r + 1] = _mm256_unpackhi_epi8(a[2 * r], a[2 * r + 1]);
    }
    for (int q = 0; q < 4; q++)
        for (int h = 0; h < 2; h++) {
            a[4 * q + 2 * h] = _mm256_unpacklo_epi16(b[4 * q + h], b[4 * q + 2 + h]);
            a[4 * q + 2 * h + 1] = _mm256_unpackhi_epi16(b[4 * q + h], b[4 * q + 2 + h]);
        }
    for (int q = 0; q < 2; q++)
        for (int h = 0; h < 4; h++) {
            b[8 * q + 2 * h] = _mm256_unpacklo_epi32(a[8 * q + h], a[8 * q + 4 + h]);
            b[8 * q + 2 * h + 1] = _mm256_unpackhi_epi32(a[8 * q + h], a[8 * q + 4 + h]);
        }
    for (int h = 0; h < 8; h++) {
        a[2 * h] = _mm256_unpacklo_epi64(b[h], b[8 + h]);
        a[2 * h + 1] = _mm256_unpackhi_epi64(b[h], b[8 + h]);
    }
    for (int c = 0; c < 16; c++) {
        _mm_storeu_si128((__m128i *)(void *)(dst + c * ds), _mm256_castsi256_si128(a[c]));
        _mm_storeu_si128((__m128i *)(void *)(dst + (16 + c) * ds), _mm256_extracti128_si256(a[c], 1));
    }
}
#endif

/* n 16 x 16 blocks along the rows (block b at src + 16 b, to dst + 16 b ds),
 * two at a time where the CPU has AVX2. */
static void transpose16_run(const unsigned char *src, ptrdiff_t ss, unsigned char *dst, ptrdiff_t ds, int n)
{
    int b = 0;
#if SW_HAVE_AVX2
    if (sw_wide())
        for (; b + 2 <= n; b += 2) transpose16x2(src + 16 * b, ss, dst + 16 * b * ds, ds);
#endif
    for (; b < n; b++) transpose16(src + 16 * b, ss, dst + 16 * b * ds, ds);
}
#endif

/* The byte value test of n cells whose corners are p[k], p[k + 1], q[k],
 * q[k + 1] (two voxel rows or columns), into out; with live, a cell is
 * kept only where live[k] is set.  Returns whether any is kept. */
static int cells_span(const sw_cls_t *C, const unsigned char *p, const unsigned char *q, int n,
                      const unsigned char *live, unsigned char *out)
{
    const uint16_t *T = C->u8_first;
    int any = 0, k = 0;
#if defined(__SSE2__)
    __m128i A, Bv, acc = _mm_setzero_si128();
    const int iv = cells16_setup(C, &A, &Bv);
    for (; k + 16 <= n; k += 16) { /* reads p[k + 16] <= p[n]: inside the row or column */
        __m128i r = cells16(p + k, q + k, iv, A, Bv, T);
        if (live) r = _mm_and_si128(r, _mm_loadu_si128((const __m128i *)(const void *)(live + k)));
        _mm_storeu_si128((__m128i *)(void *)(out + k), r);
        acc = _mm_or_si128(acc, r);
    }
    any = _mm_movemask_epi8(_mm_cmpeq_epi8(acc, _mm_setzero_si128())) != 0xffff;
#endif
    for (; k < n; k++) {
        int mn, mx;
        corner_range(p + k, q + k, &mn, &mx);
        out[k] = (unsigned char)((!live || live[k]) && mx >= T[mn]);
        any |= out[k];
    }
    return any;
}

/* cells_by_bytes for slices contiguous along j (rows si apart): the cells
 * of a column at a time (sixteen a step) into the scratch colT (nci x ncj,
 * column after column), then transposed into the rows of cell. */
static int cells_by_columns(const sw_cls_t *C, const unsigned char *U, ptrdiff_t si, int nci, int ncj,
                            unsigned char *cell, const unsigned char *live, unsigned char *colT)
{
    int any = 0;
    for (int x = 0; x < nci; x++) {
        const unsigned char *c0 = U + (ptrdiff_t)x * si;
        any |= cells_span(C, c0, c0 + si, ncj, live, colT + (size_t)x * ncj);
    }
    for (int x0 = 0; x0 < nci; x0 += 16)
        for (int y0 = 0; y0 < ncj; y0 += 16) {
            const int x1 = x0 + 16 < nci ? x0 + 16 : nci, y1 = y0 + 16 < ncj ? y0 + 16 : ncj;
#if defined(__SSE2__)
            if (x1 - x0 == 16 && y1 - y0 == 16) {
                transpose16(colT + (size_t)x0 * ncj + y0, ncj, cell + (size_t)y0 * nci + x0, nci);
                continue;
            }
#endif
            for (int x = x0; x < x1; x++)
                for (int y = y0; y < y1; y++) cell[(size_t)y * nci + x] = colT[(size_t)x * ncj + y];
        }
    return any;
}

/* cells_by_value's u8 test on the slice's bytes (rows sj apart, ni = nci +
 * 1 voxels each): the same cells, sixteen at a time where SSE2 is. */
static int cells_by_bytes(const sw_cls_t *C, const unsigned char *U, ptrdiff_t sj, int nci, int ncj,
                          unsigned char *cell, const unsigned char *live)
{
    int any = 0;
    for (int y = 0; y < ncj; y++) {
        const unsigned char *r0 = U + (ptrdiff_t)y * sj;
        unsigned char *cr = cell + (size_t)y * nci;
        if (!live[y]) {
            memset(cr, 0, (size_t)nci);
            continue;
        }
        any |= cells_span(C, r0, r0 + sj, nci, NULL, cr);
    }
    return any;
}

/* The value test per cell: cell = 1 where a sample interpolated from its four
 * corners can have opacity (cell rows with live[y] only; the others are 0).
 * Returns whether any cell passed. */
static int cells_by_value(const sw_cls_t *C, const float *V, int ni, int nci, int ncj, unsigned char *cell,
                          const unsigned char *live)
{
    int any = 0;
    if (C->u8_first) {
        const uint16_t *T = C->u8_first;
        for (int y = 0; y < ncj; y++) {
            const float *r0 = V + (size_t)y * ni, *r1 = r0 + ni;
            unsigned char *cr = cell + (size_t)y * nci;
            if (!live[y]) {
                memset(cr, 0, (size_t)nci);
                continue;
            }
            int x = 0;
#if defined(__SSE2__)
            /* four cells at a time: their corners' least and greatest value
             * (truncated as below), then the table per cell, or the
             * interval's two compares (eight cells, no table) */
            int acc = 0;
            if (C->u8_iv) {
                const __m128i am1 = _mm_set1_epi32(C->u8_a - 1), bp1 = _mm_set1_epi32(C->u8_b + 1),
                              one = _mm_set1_epi8(1);
                for (; x + 8 <= nci; x += 8) {
                    __m128i m[2];
                    for (int h = 0; h < 2; h++) {
                        const float *a0 = r0 + x + 4 * h, *a1 = r1 + x + 4 * h;
                        const __m128i lo = _mm_cvttps_epi32(_mm_min_ps(_mm_min_ps(_mm_loadu_ps(a0), _mm_loadu_ps(a0 + 1)),
                                                                       _mm_min_ps(_mm_loadu_ps(a1), _mm_loadu_ps(a1 + 1))));
                        const __m128i hi = _mm_cvttps_epi32(_mm_max_ps(_mm_max_ps(_mm_loadu_ps(a0), _mm_loadu_ps(a0 + 1)),
                                                                       _mm_max_ps(_mm_loadu_ps(a1), _mm_loadu_ps(a1 + 1))));
                        m[h] = _mm_and_si128(_mm_cmpgt_epi32(hi, am1), _mm_cmplt_epi32(lo, bp1));
                    }
                    const __m128i p = _mm_packs_epi16(_mm_packs_epi32(m[0], m[1]), _mm_setzero_si128());
                    _mm_storel_epi64((__m128i *)(void *)(cr + x), _mm_and_si128(p, one));
                    acc |= _mm_movemask_epi8(p);
                }
            }
            for (; x + 4 <= nci; x += 4) {
                const __m128i a0 = _mm_cvttps_epi32(_mm_min_ps(_mm_min_ps(_mm_loadu_ps(r0 + x), _mm_loadu_ps(r0 + x + 1)),
                                                               _mm_min_ps(_mm_loadu_ps(r1 + x), _mm_loadu_ps(r1 + x + 1))));
                const __m128i b0 = _mm_cvttps_epi32(_mm_max_ps(_mm_max_ps(_mm_loadu_ps(r0 + x), _mm_loadu_ps(r0 + x + 1)),
                                                               _mm_max_ps(_mm_loadu_ps(r1 + x), _mm_loadu_ps(r1 + x + 1))));
                int mn4[4], mx4[4];
                _mm_storeu_si128((__m128i *)(void *)mn4, a0);
                _mm_storeu_si128((__m128i *)(void *)mx4, b0);
                for (int q = 0; q < 4; q++) {
                    cr[x + q] = (unsigned char)(mx4[q] >= T[mn4[q]]);
                    acc |= cr[x + q];
                }
            }
            any |= acc != 0;
#endif
            if (x >= nci) continue;
            int pmn = (int)(r0[x] < r1[x] ? r0[x] : r1[x]), pmx = (int)(r0[x] < r1[x] ? r1[x] : r0[x]);
            for (; x < nci; x++) {
                const int a = (int)r0[x + 1], b = (int)r1[x + 1];
                const int qmn = a < b ? a : b, qmx = a < b ? b : a;
                const int mn = pmn < qmn ? pmn : qmn, mx = pmx > qmx ? pmx : qmx;
                cr[x] = (unsigned char)(mx >= T[mn]);
                any |= cr[x];
                pmn = qmn;
                pmx = qmx;
            }
        }
        return any;
    }
    for (int y = 0; y < ncj; y++) {
        const float *r0 = V + (size_t)y * ni, *r1 = r0 + ni;
        unsigned char *cr = cell + (size_t)y * nci;
        if (!live[y]) {
            memset(cr, 0, (size_t)nci);
            continue;
        }
        float pmn = r0[0] < r1[0] ? r0[0] : r1[0], pmx = r0[0] < r1[0] ? r1[0] : r0[0];
        for (int x = 0; x < nci; x++) {
            const float a = r0[x + 1], b = r1[x + 1];
            const float qmn = a < b ? a : b, qmx = a < b ? b : a;
            const float mn = pmn < qmn ? pmn : qmn, mx = pmx > qmx ? pmx : qmx;
            cr[x] = (unsigned char)range_opaque(C, mn, mx);
            any |= cr[x];
            pmn = qmn;
            pmx = qmx;
        }
    }
    return any;
}

/* The rows a voxel row's central differences read: row y of slice k, its
 * neighbours along j and k (clamped at the volume's ends), and the clamp
 * bounds along i. */
typedef struct {
    const unsigned char *row, *rjm, *rjp, *rkm, *rkp;
    ptrdiff_t si;
    int oi, li, hi_i;
} sw_grows_t;

static void grad_rows(const sw_build_t *B, int k, int y, sw_grows_t *R)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    const int ia = S->ia, ja = S->ja, ka = S->axis;
    const ptrdiff_t sj = v->strides[ja], sk = v->strides[ka];
    const int oj = v->offset[ja], ok = v->offset[ka];
    const int lj = oj, hj = oj + v->dims[ja] - 1, lk = ok, hk = ok + v->dims[ka] - 1;
    const int km = k > lk ? k - 1 : lk, kp = k < hk ? k + 1 : hk;
    const unsigned char *base = v->data + (ptrdiff_t)(k - ok) * sk;
    const int jj = S->cj0 + y;
    const int jm = jj > lj ? jj - 1 : lj, jp = jj < hj ? jj + 1 : hj;
    R->si = v->strides[ia];
    R->oi = v->offset[ia];
    R->li = R->oi;
    R->hi_i = R->oi + v->dims[ia] - 1;
    R->row = base + (ptrdiff_t)(jj - oj) * sj;
    R->rjm = base + (ptrdiff_t)(jm - oj) * sj;
    R->rjp = base + (ptrdiff_t)(jp - oj) * sj;
    R->rkm = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(km - ok) * sk;
    R->rkp = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(kp - ok) * sk;
}

/* Voxels [x0, x1] with the clamps per voxel (every dtype). */
static void voxel_gradients_at(const sw_build_t *B, const sw_grows_t *R, float *g, int x0, int x1)
{
    const sw_slab_t *S = B->S;
    const int ia = S->ia, ja = S->ja, ka = S->axis;
    const spsw_dtype_t dt = B->v->dtype;
    const ptrdiff_t si = R->si;
    const int oi = R->oi;
    for (int x = x0; x <= x1; x++) {
        const int ii = S->ci0 + x;
        const ptrdiff_t o = (ptrdiff_t)(ii - oi) * si;
        const int im = ii > R->li ? ii - 1 : R->li, ip = ii < R->hi_i ? ii + 1 : R->hi_i;
        float di, dj, dk;
        if (dt == SPSW_U8) {
            di = 0.5f * ((float)R->row[(ptrdiff_t)(ip - oi) * si] - (float)R->row[(ptrdiff_t)(im - oi) * si]);
            dj = 0.5f * ((float)R->rjp[o] - (float)R->rjm[o]);
            dk = 0.5f * ((float)R->rkp[o] - (float)R->rkm[o]);
        } else {
            di = 0.5f * (spsw__load(dt, R->row + (ptrdiff_t)(ip - oi) * si) -
                         spsw__load(dt, R->row + (ptrdiff_t)(im - oi) * si));
            dj = 0.5f * (spsw__load(dt, R->rjp + o) - spsw__load(dt, R->rjm + o));
            dk = 0.5f * (spsw__load(dt, R->rkp + o) - spsw__load(dt, R->rkm + o));
        }
        float *gx = g + 3 * x;
        gx[ia] = di;
        gx[ja] = dj;
        gx[ka] = dk;
    }
}

#if defined(__SSE2__)
/* Four bytes at p as floats. */
static inline __m128 u8x4(const unsigned char *p)
{
    int32_t w;
    memcpy(&w, p, sizeof w);
    const __m128i z = _mm_setzero_si128();
    return _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(w), z), z));
}

/* Four voxels' (x, y, z) vectors stored interleaved as g[0..11], and back. */
static inline void put_xyz4(float *g, __m128 X, __m128 Y, __m128 Z)
{
    const __m128 xy0 = _mm_unpacklo_ps(X, Y), xy1 = _mm_unpackhi_ps(X, Y); /* x0 y0 x1 y1, x2 y2 x3 y3 */
    const __m128 yz0 = _mm_unpacklo_ps(Y, Z), yz1 = _mm_unpackhi_ps(Y, Z); /* y0 z0 y1 z1, y2 z2 y3 z3 */
    _mm_storeu_ps(g, _mm_shuffle_ps(xy0, _mm_shuffle_ps(Z, X, _MM_SHUFFLE(1, 1, 0, 0)), _MM_SHUFFLE(2, 0, 1, 0)));
    _mm_storeu_ps(g + 4, _mm_shuffle_ps(yz0, xy1, _MM_SHUFFLE(1, 0, 3, 2)));
    _mm_storeu_ps(g + 8, _mm_shuffle_ps(_mm_shuffle_ps(Z, X, _MM_SHUFFLE(3, 3, 2, 2)), yz1, _MM_SHUFFLE(3, 2, 2, 0)));
}

static inline void get_xyz4(const float *g, __m128 v[3])
{
    const __m128 o0 = _mm_loadu_ps(g), o1 = _mm_loadu_ps(g + 4), o2 = _mm_loadu_ps(g + 8);
    v[0] = _mm_shuffle_ps(o0, _mm_shuffle_ps(o1, o2, _MM_SHUFFLE(1, 1, 2, 2)), _MM_SHUFFLE(2, 0, 3, 0));
    v[1] = _mm_shuffle_ps(_mm_shuffle_ps(o0, o1, _MM_SHUFFLE(0, 0, 1, 1)), _mm_shuffle_ps(o1, o2, _MM_SHUFFLE(2, 2, 3, 3)),
                          _MM_SHUFFLE(2, 0, 2, 0));
    v[2] = _mm_shuffle_ps(_mm_shuffle_ps(o0, o1, _MM_SHUFFLE(1, 1, 2, 2)), _mm_shuffle_ps(o2, o2, _MM_SHUFFLE(3, 3, 0, 0)),
                          _MM_SHUFFLE(2, 0, 2, 0));
}
#endif

#if SW_HAVE_AVX2
SW_AVX2 static inline __m256 u8x8(const unsigned char *p)
{
    return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)p)));
}

/* The ramp test of eight voxels whose gradient components along i, j, k
 * are gi, gj, gk (hk: inv_spacing along i, j, k and the bound; the scalar
 * sums in the same order): 0 / 1 flags into hot[0..7], voxels 0-3 from the
 * low half, 4-7 from the high one. */
SW_AVX2 static inline void ramp_flags8(__m256 gi, __m256 gj, __m256 gk, const float *hk, unsigned char *hot)
{
    const __m256 wi = _mm256_mul_ps(gi, _mm256_set1_ps(hk[0]));
    const __m256 wj = _mm256_mul_ps(gj, _mm256_set1_ps(hk[1]));
    const __m256 wk = _mm256_mul_ps(gk, _mm256_set1_ps(hk[2]));
    const __m256 m2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(wi, wi), _mm256_mul_ps(wj, wj)), _mm256_mul_ps(wk, wk));
    const __m256i f = _mm256_srli_epi32(_mm256_castps_si256(_mm256_cmp_ps(m2, _mm256_set1_ps(hk[3]), _CMP_GT_OQ)), 31);
    __m128i b = _mm_packs_epi32(_mm256_castsi256_si128(f), _mm256_extracti128_si256(f, 1));
    b = _mm_packus_epi16(b, b);
    _mm_storel_epi64((__m128i *)(void *)hot, b);
}

/* The u8 gradient loop of voxel_gradients eight voxels at a time (contiguous
 * rows, both x neighbours inside): the same operations; put_xyz4's
 * interleave in each half, the halves stored in order.  Returns the voxels
 * done (a multiple of 8, at most n). */
SW_AVX2 static int grad_u8x8(const unsigned char *r0, const unsigned char *pj0, const unsigned char *pj1,
                             const unsigned char *pk0, const unsigned char *pk1, float *g, int n, int ia, int ja,
                             int ka, unsigned char *hot, const float *hk)
{
    const __m256 h = _mm256_set1_ps(0.5f);
    int x = 0;
    for (; x + 8 <= n; x += 8, g += 24) {
        __m256 d[3];
        d[ia] = _mm256_mul_ps(h, _mm256_sub_ps(u8x8(r0 + x + 1), u8x8(r0 + x - 1)));
        d[ja] = _mm256_mul_ps(h, _mm256_sub_ps(u8x8(pj1 + x), u8x8(pj0 + x)));
        d[ka] = _mm256_mul_ps(h, _mm256_sub_ps(u8x8(pk1 + x), u8x8(pk0 + x)));
        const __m256 X = d[0], Y = d[1], Z = d[2];
        const __m256 xy0 = _mm256_unpacklo_ps(X, Y), xy1 = _mm256_unpackhi_ps(X, Y);
        const __m256 yz0 = _mm256_unpacklo_ps(Y, Z), yz1 = _mm256_unpackhi_ps(Y, Z);
        const __m256 o0 =
            _mm256_shuffle_ps(xy0, _mm256_shuffle_ps(Z, X, _MM_SHUFFLE(1, 1, 0, 0)), _MM_SHUFFLE(2, 0, 1, 0));
        const __m256 o1 = _mm256_shuffle_ps(yz0, xy1, _MM_SHUFFLE(1, 0, 3, 2));
        const __m256 o2 =
            _mm256_shuffle_ps(_mm256_shuffle_ps(Z, X, _MM_SHUFFLE(3, 3, 2, 2)), yz1, _MM_SHUFFLE(3, 2, 2, 0));
        _mm256_storeu_ps(g, _mm256_permute2f128_ps(o0, o1, 0x20));
        _mm256_storeu_ps(g + 8, _mm256_permute2f128_ps(o2, o0, 0x30));
        _mm256_storeu_ps(g + 16, _mm256_permute2f128_ps(o1, o2, 0x31));
        if (hot) ramp_flags8(d[ia], d[ja], d[ka], hk, hot + x); /* the registers just stored */
    }
    return x;
}
#endif

/* Central-difference gradients of voxels [x0, x1] of voxel row y of slice k
 * (data units per voxel, in axis order x, y, z) into g (indexed from 0).
 * With hot (hk: gradient_row's inv_spacing along i, j, k and ramp bound),
 * the ramp flags of the voxels [*ha, *hb) are set too (none: *ha = *hb). */
static void voxel_gradients_hot(const sw_build_t *B, int k, int y, float *g, int x0, int x1, unsigned char *hot,
                                const float *hk, int *ha, int *hb)
{
    if (hot) *ha = *hb = x0;
    const sw_slab_t *S = B->S;
    const int ia = S->ia, ja = S->ja, ka = S->axis;
    sw_grows_t R;
    grad_rows(B, k, y, &R);
    if (B->v->dtype == SPSW_U8) {
        /* the voxels with both x neighbours inside: no clamps, the same sums */
        const int xa = R.li + 1 - S->ci0 > x0 ? R.li + 1 - S->ci0 : x0;
        const int xb = R.hi_i - 1 - S->ci0 < x1 ? R.hi_i - 1 - S->ci0 : x1;
        if (xa <= xb) {
            const ptrdiff_t si = R.si, o0 = (ptrdiff_t)(S->ci0 + xa - R.oi) * si;
            const unsigned char *r0 = R.row + o0, *pj0 = R.rjm + o0, *pj1 = R.rjp + o0, *pk0 = R.rkm + o0,
                                *pk1 = R.rkp + o0;
            float *gx = g + 3 * xa;
            int x = xa;
#if defined(__SSE2__)
#if SW_HAVE_AVX2
            if (si == 1 && sw_wide()) {
                const int d = grad_u8x8(r0, pj0, pj1, pk0, pk1, gx, xb - x + 1, ia, ja, ka, hot ? hot + x : NULL, hk);
                if (hot) {
                    *ha = x;
                    *hb = x + d;
                }
                x += d;
                gx += 3 * d;
                r0 += d;
                pj0 += d;
                pj1 += d;
                pk0 += d;
                pk1 += d;
            }
#endif
            if (si == 1) { /* four voxels at a time, the same operations */
                const __m128 h = _mm_set1_ps(0.5f);
                for (; x + 3 <= xb; x += 4, gx += 12, r0 += 4, pj0 += 4, pj1 += 4, pk0 += 4, pk1 += 4) {
                    __m128 d[3];
                    d[ia] = _mm_mul_ps(h, _mm_sub_ps(u8x4(r0 + 1), u8x4(r0 - 1)));
                    d[ja] = _mm_mul_ps(h, _mm_sub_ps(u8x4(pj1), u8x4(pj0)));
                    d[ka] = _mm_mul_ps(h, _mm_sub_ps(u8x4(pk1), u8x4(pk0)));
                    put_xyz4(gx, d[0], d[1], d[2]);
                }
            }
#endif
            for (; x <= xb; x++, gx += 3, r0 += si, pj0 += si, pj1 += si, pk0 += si, pk1 += si) {
                gx[ia] = 0.5f * ((float)r0[si] - (float)r0[-si]);
                gx[ja] = 0.5f * ((float)*pj1 - (float)*pj0);
                gx[ka] = 0.5f * ((float)*pk1 - (float)*pk0);
            }
            if (x0 < xa) voxel_gradients_at(B, &R, g, x0, xa - 1);
            if (xb < x1) voxel_gradients_at(B, &R, g, xb + 1, x1);
            return;
        }
    }
    voxel_gradients_at(B, &R, g, x0, x1);
}

static void voxel_gradients(const sw_build_t *B, int k, int y, float *g, int x0, int x1)
{
    voxel_gradients_hot(B, k, y, g, x0, x1, NULL, NULL, NULL, NULL);
}

#if SW_HAVE_AVX2
/* gradient_row's ramp test eight voxels at a time from x (g: interleaved
 * gradients, get_xyz4's deinterleave in each half; the same sums): the
 * flags into hot; returns where it stopped. */
SW_AVX2 static int hot8(const float *g, unsigned char *hot, int x, int x1, int ia, int ja, int ka, const float *hk)
{
    for (; x + 7 <= x1; x += 8) {
        const float *p = g + 3 * x;
        const __m256 l0 = _mm256_loadu_ps(p), l1 = _mm256_loadu_ps(p + 8), l2 = _mm256_loadu_ps(p + 16);
        const __m256 o0 = _mm256_permute2f128_ps(l0, l1, 0x30), o1 = _mm256_permute2f128_ps(l0, l2, 0x21);
        const __m256 o2 = _mm256_permute2f128_ps(l1, l2, 0x30);
        __m256 c[3];
        c[0] = _mm256_shuffle_ps(o0, _mm256_shuffle_ps(o1, o2, _MM_SHUFFLE(1, 1, 2, 2)), _MM_SHUFFLE(2, 0, 3, 0));
        c[1] = _mm256_shuffle_ps(_mm256_shuffle_ps(o0, o1, _MM_SHUFFLE(0, 0, 1, 1)),
                                 _mm256_shuffle_ps(o1, o2, _MM_SHUFFLE(2, 2, 3, 3)), _MM_SHUFFLE(2, 0, 2, 0));
        c[2] = _mm256_shuffle_ps(_mm256_shuffle_ps(o0, o1, _MM_SHUFFLE(1, 1, 2, 2)),
                                 _mm256_shuffle_ps(o2, o2, _MM_SHUFFLE(3, 3, 0, 0)), _MM_SHUFFLE(2, 0, 2, 0));
        ramp_flags8(c[ia], c[ja], c[ka], hk, hot + x);
    }
    return x;
}
#endif

static void hot_flags(const float *g, unsigned char *hot, int x, int x1, int ia, int ja, int ka, const float *hk);

/* The gradients of voxels [x0, x1] of voxel row y of layer kk into g (a
 * voxel slice's, or interpolated between the two slices around the layer;
 * tmp: 3 (ni) floats), and hot[x] = |g| above the ramp's start (0 outside). */
static void gradient_row(const sw_build_t *B, int kk, int y, float *g, unsigned char *hot, float *tmp, int x0,
                         int x1)
{
    const sw_slab_t *S = B->S;
    const sw_cls_t *C = B->C;
    const int ia = S->ia, ja = S->ja, ka = S->axis, ss = S->ss;
    const int ni = S->ci1 - S->ci0 + 2;
    const float hk[4] = {C->cls.inv_spacing[ia], C->cls.inv_spacing[ja], C->cls.inv_spacing[ka], C->gb2};
    int ha = x0, hb = x0; /* flags set with the gradients (a voxel slice's) */
    if (kk % ss) {
        voxel_gradients(B, kk / ss, y, g, x0, x1);
        const float w = (float)(kk % ss) / (float)ss;
        voxel_gradients(B, kk / ss + 1, y, tmp, x0, x1);
        for (int q = 3 * x0; q < 3 * (x1 + 1); q++) g[q] += w * (tmp[q] - g[q]);
    } else {
        voxel_gradients_hot(B, kk / ss, y, g, x0, x1, hot, hk, &ha, &hb);
    }
    memset(hot, 0, (size_t)x0);
    memset(hot + x1 + 1, 0, (size_t)(ni - 1 - x1));
    hot_flags(g, hot, x0, ha - 1, ia, ja, ka, hk);
    hot_flags(g, hot, hb, x1, ia, ja, ka, hk);
}

/* The ramp flags of voxels [x, x1] from their gradients g. */
static void hot_flags(const float *g, unsigned char *hot, int x, int x1, int ia, int ja, int ka, const float *hk)
{
    const float isi = hk[0], isj = hk[1], isk = hk[2], gb2 = hk[3];
#if SW_HAVE_AVX2
    if (sw_wide()) x = hot8(g, hot, x, x1, ia, ja, ka, hk);
#endif
#if defined(__SSE2__)
    { /* four voxels at a time: the scalar sums in the same order */
        const __m128 vi = _mm_set1_ps(isi), vj = _mm_set1_ps(isj), vk = _mm_set1_ps(isk), vb = _mm_set1_ps(gb2);
        for (; x + 3 <= x1; x += 4) {
            __m128 c[3];
            get_xyz4(g + 3 * x, c);
            const __m128 wi = _mm_mul_ps(c[ia], vi), wj = _mm_mul_ps(c[ja], vj), wk = _mm_mul_ps(c[ka], vk);
            const __m128 m2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(wi, wi), _mm_mul_ps(wj, wj)), _mm_mul_ps(wk, wk));
            /* the four flags as bytes: lane l's bit to byte l */
            const uint32_t m = (uint32_t)_mm_movemask_ps(_mm_cmpgt_ps(m2, vb));
            const uint32_t bytes = ((m & 1u) | (m & 2u) << 7 | (m & 4u) << 14 | (m & 8u) << 21);
            const unsigned char hb[4] = {(unsigned char)bytes, (unsigned char)(bytes >> 8),
                                         (unsigned char)(bytes >> 16), (unsigned char)(bytes >> 24)};
            memcpy(hot + x, hb, 4);
        }
    }
#endif
    for (; x <= x1; x++) {
        const float *gx = g + 3 * x;
        const float wi = gx[ia] * isi, wj = gx[ja] * isj, wk = gx[ka] * isk;
        hot[x] = (unsigned char)(wi * wi + wj * wj + wk * wk > gb2);
    }
}

/* First and last byte of n that is nonzero ([*a, *b], widened), if any. */
static void nz_span(const unsigned char *c, int n, int *a, int *b)
{
    const unsigned char *f = memchr(c, 1, (size_t)n);
    if (!f) return;
    int l = (int)(f - c), h = n - 1;
#if defined(__SSE2__) && defined(__GNUC__)
    /* the last nonzero byte, 16 at a time from the end (c[l] stops it) */
    for (; h - 15 >= l; h -= 16) {
        const unsigned nz = ~(unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(
                                _mm_loadu_si128((const __m128i *)(const void *)(c + h - 15)), _mm_setzero_si128())) &
                            0xffffu;
        if (nz) {
            h = h - 15 + (31 - __builtin_clz(nz));
            break;
        }
    }
#endif
    while (!c[h]) h--;
    if (l < *a) *a = l;
    if (h > *b) *b = h;
}

/* The gradient test: gradients of the voxel rows that hold a corner of a
 * cell that passed (from the first such corner to the last, without
 * branches: cheaper than picking voxels), and cells whose four corners are
 * all at or below the ramp's start are dropped. */

#if defined(__SSE2__)
/* c[x] &= n0[x] | n0[x + 1] | n1[x] | n1[x + 1] for x in 0..15 (a cell
 * keeps its value test only where one of its corners needs it). */
static inline void need16(unsigned char *c, const unsigned char *n0, const unsigned char *n1)
{
    const __m128i a = _mm_or_si128(_mm_loadu_si128((const __m128i *)(const void *)n0),
                                   _mm_loadu_si128((const __m128i *)(const void *)(n0 + 1)));
    const __m128i b = _mm_or_si128(_mm_loadu_si128((const __m128i *)(const void *)n1),
                                   _mm_loadu_si128((const __m128i *)(const void *)(n1 + 1)));
    _mm_storeu_si128((__m128i *)(void *)c, _mm_and_si128(_mm_loadu_si128((const __m128i *)(const void *)c), _mm_or_si128(a, b)));
}
#endif
static void cells_by_gradient(const sw_build_t *B, int k, int ni, int nj, float *G, unsigned char *cell,
                              unsigned char *need, float *tmp, const unsigned char *live)
{
    const int nci = ni - 1, ncj = nj - 1;
    for (int y = 0; y < nj; y++) {
        int a = nci, b = -1; /* cells [a, b] of rows y - 1 and y: voxels [a, b + 1] */
        const int la = y > 0 && live[y - 1], lb = y < ncj && live[y];
        if (!la && !lb) continue; /* no cells around: its need row is never read */
        if (la) nz_span(cell + (size_t)(y - 1) * nci, nci, &a, &b);
        if (lb) nz_span(cell + (size_t)y * nci, nci, &a, &b);
        unsigned char *hot = need + (size_t)y * ni;
        if (b < a) memset(hot, 0, (size_t)ni);
        else gradient_row(B, k, y, G + (size_t)y * ni * 3, hot, tmp, a, b + 1);
    }
    if (B->C->gb2 >= 0.0f)
        for (int y = 0; y < ncj; y++) {
            if (!live[y]) continue; /* no cells */
            unsigned char *cr = cell + (size_t)y * nci;
            const unsigned char *n0 = need + (size_t)y * ni, *n1 = n0 + ni;
            int x = 0;
#if defined(__SSE2__)
            /* n0, n1 hold ni = nci + 1 bytes: x + 16 <= nci reads inside */
            for (; x + 16 <= nci; x += 16) need16(cr + x, n0 + x, n1 + x);
            if (x < nci && nci >= 16) { /* the tail as the last 16 bytes (and-ing again changes nothing) */
                need16(cr + nci - 16, n0 + nci - 16, n1 + nci - 16);
                x = nci;
            }
#endif
            for (; x < nci; x++) cr[x] &= (unsigned char)(n0[x] | n0[x + 1] | n1[x] | n1[x + 1]);
        }
}

/* lrintf without the call: the nearest integer, ties to even (SSE2's
 * conversion in the default rounding mode, as lrintf's). */
static inline int round_int(float x)
{
#if defined(__SSE2__)
    return _mm_cvtss_si32(_mm_set_ss(x));
#else
    return (int)lrintf(x);
#endif
}

/* Append voxels [x0, x1] of voxel row y (value and gradient) as records:
 * values from vr, or from the bytes ur (us apart). */
static void put_records(const sw_build_t *B, sw_seg_t *sg, const float *vr, const unsigned char *ur, ptrdiff_t us,
                        const float *gr, int x0, int x1)
{
    const int grad = B->C->need_grad;
    if (B->S->rec == 8) {
        /* u8 data: S v and 2 S g are integers on every layer (|.| <= 1020);
         * from the slice's bytes (S = 1, us apart) the value is the byte */
        const float sv = (float)B->S->ss, sg2 = 2.0f * (float)B->S->ss;
        int16_t *o = (int16_t *)(void *)(sg->vox + 8 * sg->nvox);
        int q = x0;
#if defined(__SSE2__)
        if (grad) { /* the four products in lanes, rounded as round_int does (|.| <= 1020: no saturation) */
            const __m128 scl = _mm_setr_ps(ur ? 1.0f : sv, sg2, sg2, sg2);
            for (; q <= x1; q++, o += 4) {
                const float val = ur ? (float)ur[(ptrdiff_t)q * us] : vr[q];
                const __m128 lo = _mm_castsi128_ps(_mm_loadl_epi64((const __m128i *)(const void *)(gr + 3 * q)));
                const __m128 g = _mm_shuffle_ps(lo, _mm_load_ss(gr + 3 * q + 2), _MM_SHUFFLE(1, 0, 1, 0));
                const __m128 vg = _mm_move_ss(_mm_castsi128_ps(_mm_slli_si128(_mm_castps_si128(g), 4)), _mm_set_ss(val));
                const __m128i r = _mm_cvtps_epi32(_mm_mul_ps(vg, scl));
                _mm_storel_epi64((__m128i *)(void *)o, _mm_packs_epi32(r, r));
            }
        }
#endif
        for (; q <= x1; q++, o += 4) {
            o[0] = ur ? (int16_t)ur[(ptrdiff_t)q * us] : (int16_t)round_int(sv * vr[q]);
            o[1] = grad ? (int16_t)round_int(sg2 * gr[3 * q]) : 0;
            o[2] = grad ? (int16_t)round_int(sg2 * gr[3 * q + 1]) : 0;
            o[3] = grad ? (int16_t)round_int(sg2 * gr[3 * q + 2]) : 0;
        }
    } else {
        float *o = (float *)(void *)(sg->vox + 16 * sg->nvox);
        for (int q = x0; q <= x1; q++, o += 4) {
            o[0] = vr[q];
            o[1] = grad ? gr[3 * q] : 0.0f;
            o[2] = grad ? gr[3 * q + 1] : 0.0f;
            o[3] = grad ? gr[3 * q + 2] : 0.0f;
        }
    }
    sg->nvox += (size_t)(x1 - x0 + 1);
}

/* The first byte at or after x (before n) that is 0, else n. */
static inline int run_end(const unsigned char *c, int x, int n)
{
#if defined(__SSE2__) && defined(__GNUC__)
    for (; x + 16 <= n; x += 16) {
        const int m = _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_loadu_si128((const __m128i *)(const void *)(c + x)),
                                                       _mm_setzero_si128()));
        if (m) return x + __builtin_ctz((unsigned)m);
    }
#endif
    while (x < n && c[x]) x++;
    return x;
}

/* Voxel row y holds the corners of the kept cells of cell rows y - 1 and y
 * (or-ed into both, nci + 1 bytes): append its runs of voxels; cur gets
 * (first voxel, last voxel, record offset) per run.  Returns the number of
 * runs, or -1 (no memory). */
static int pack_voxel_row(sw_build_t *B, sw_seg_t *sg, const float *vr, const unsigned char *ur, ptrdiff_t us,
                          const float *gr, const unsigned char *both, int nci, int *cur, size_t *added)
{
    int ncur = 0, x = 0;
    while (x < nci) {
        const unsigned char *hit = memchr(both + x, 1, (size_t)(nci - x));
        if (!hit) break;
        x = (int)(hit - both);
        const int x1 = run_end(both, x + 1, nci) - 1; /* (both[nci] = 0) */
        /* voxels [x, x1 + 1] */
        const size_t cnt = (size_t)(x1 + 2 - x);
        if (grow(B->alloc, (void **)&sg->vox, &sg->cap_vox, sg->nvox + cnt, (size_t)B->S->rec, added) < 0)
            return -1;
        cur[3 * ncur] = x;
        cur[3 * ncur + 1] = x1 + 1;
        cur[3 * ncur + 2] = (int)sg->nvox;
        put_records(B, sg, vr, ur, us, gr, x, x1 + 1);
        ncur++;
        x = x1 + 2;
    }
    return ncur;
}

/* The runs of kept cells of cell row ca, their corners in the voxel runs of
 * the rows below (prev) and above (cur).  0 or -1 (no memory). */
static int pack_cell_row(sw_build_t *B, sw_seg_t *sg, const unsigned char *ca, int nci, const int *prev,
                         int nprev, const int *cur, int ncur, size_t *added)
{
    const sw_slab_t *S = B->S;
    int pa = 0, pb = 0, x = 0;
    while (x < nci) {
        if (!ca[x]) {
            const unsigned char *hit = memchr(ca + x, 1, (size_t)(nci - x));
            if (!hit) break;
            x = (int)(hit - ca);
        }
        const int x1 = run_end(ca, x + 1, nci) - 1;
        while (pa < nprev && prev[3 * pa + 1] < x) pa++;
        while (pb < ncur && cur[3 * pb + 1] < x) pb++;
        if (grow(B->alloc, (void **)&sg->runs, &sg->cap_runs, sg->nruns + 1, sizeof(sw_run_t), added) < 0)
            return -1;
        sw_run_t *rn = &sg->runs[sg->nruns++];
        rn->c0 = S->ci0 + x;
        rn->c1 = S->ci0 + x1;
        rn->o0 = (uint32_t)(prev[3 * pa + 2] + (x - prev[3 * pa]));
        rn->o1 = (uint32_t)(cur[3 * pb + 2] + (x - cur[3 * pb]));
        x = x1 + 1;
    }
    return 0;
}

/* o = a | b over n bytes. */
static void or_bytes(const unsigned char *restrict a, const unsigned char *restrict b, int n, unsigned char *restrict o)
{
    int q = 0;
#if defined(__SSE2__)
    for (; q + 16 <= n; q += 16)
        _mm_storeu_si128((__m128i *)(void *)(o + q), _mm_or_si128(_mm_loadu_si128((const __m128i *)(const void *)(a + q)),
                                                               _mm_loadu_si128((const __m128i *)(const void *)(b + q))));
#endif
    for (; q < n; q++) o[q] = a[q] | b[q];
}

/* Layer kk's corner values: slice kk / S's, or interpolated between it and
 * the next slice (tmp: nv floats). */
static void layer_values(const sw_build_t *B, int kk, int ni, int nj, float *V, float *tmp, const unsigned char *use)
{
    const spsw_volume_t *v = B->v;
    const sw_slab_t *S = B->S;
    const int ss = S->ss, k = kk / ss;
    const ptrdiff_t sk = v->strides[S->axis];
    const unsigned char *base = v->data + (ptrdiff_t)(k - v->offset[S->axis]) * sk;
    slice_values(B, base, ni, nj, V, use);
    if (kk % ss == 0) return;
    const float w = (float)(kk % ss) / (float)ss;
    slice_values(B, base + sk, ni, nj, tmp, use);
    for (int y = 0; y < nj; y++) {
        if (!use[y]) continue;
        float *vr = V + (size_t)y * ni;
        const float *tr = tmp + (size_t)y * ni;
        for (int x = 0; x < ni; x++) vr[x] += w * (tr[x] - vr[x]);
    }
}

/* Build layer k of the slab into segment sg: values, the value test, the
 * hidden-cell mask (slab mode), the gradient test, then the records and runs
 * of the kept cells.  Returns 0, -1 (no memory). */
static int build_slice(sw_build_t *B, int k, sw_seg_t *sg, unsigned char *scr, size_t *added, int *rows)
{
    const sw_slab_t *S = B->S;
    const int ni = S->ci1 - S->ci0 + 2, nj = S->cj1 - S->cj0 + 2; /* voxels */
    const int nci = ni - 1, ncj = nj - 1;
    const size_t nv = (size_t)ni * nj;
    float *V = (float *)scr;                       /* nv values */
    float *G = V + nv;                             /* 3 nv gradients */
    unsigned char *cell = (unsigned char *)(G + 3 * nv); /* nci * ncj: 1 value test passed, 2 kept */
    unsigned char *need = cell + (size_t)nci * ncj; /* nv */
    int *ivA = (int *)(((uintptr_t)(need + nv) + 15) & ~(uintptr_t)15); /* intervals of two voxel rows */
    int *ivB = ivA + 3 * (ni + 1);
    unsigned char *vis = (unsigned char *)(ivB + 3 * (ni + 1)); /* nci * ncj */
    float *rmn = (float *)(((uintptr_t)(vis + (size_t)nci * ncj) + 15) & ~(uintptr_t)15); /* nj */
    float *rmx = rmn + nj;                         /* nj */
    unsigned char *live = (unsigned char *)(rmx + nj); /* ncj */
    unsigned char *use = live + ncj;               /* nj */
    float *tmp = (float *)(((uintptr_t)(use + nj) + 15) & ~(uintptr_t)15); /* nv (layers) */
    /* the row test where it pays (*rows: 1 test, then 1 when it found most
     * rows live, 0 when not; 0 on entry: every row is live) */
    int any = 1;
    if (*rows) {
        any = live_rows(B, k, ni, nj, rmn, rmx, live, use);
        int nl = 0;
        for (int y = 0; y < ncj; y++) nl += live[y];
        *rows = nl * 8 >= ncj * 7;
    } else {
        memset(live, 1, (size_t)ncj);
        memset(use, 1, (size_t)nj);
    }
    /* u8 slices at S = 1 with rows contiguous: the value test and the
     * records read the bytes (no float copy of the slice) */
    ptrdiff_t usi = 0, usj = 0;
    const unsigned char *U = B->C->u8_first ? u8_slice(B, k, &usi, &usj) : NULL;
    if (any && U) {
        any = usi == 1 ? cells_by_bytes(B->C, U, usj, nci, ncj, cell, live)
                       : cells_by_columns(B->C, U, usi, nci, ncj, cell, live, vis);
    } else if (any) {
        layer_values(B, k, ni, nj, V, tmp, use);
        any = cells_by_value(B->C, V, ni, nci, ncj, cell, live);
    }
    if (any && B->skip) mask_hidden(B, k, cell, vis);
    if (!any) memset(cell, 0, (size_t)nci * ncj);
    else if (B->C->need_grad) cells_by_gradient(B, k, ni, nj, G, cell, need, tmp, live);
    /* pack: voxel row y holds the corners of the kept cells of rows y - 1 and y */
    int *prev = ivA, *cur = ivB, nprev = 0;
    uint32_t *rs = S->rowstart + (size_t)(k - S->k0) * (ncj + 1);
    for (int y = 0; y < nj; y++) {
        const unsigned char *ca = y > 0 ? cell + (size_t)(y - 1) * nci : NULL;
        const unsigned char *cb = y < ncj ? cell + (size_t)y * nci : NULL;
        /* a cell row that failed the row test has no cells (live: any = 0 clears them all) */
        const int la = ca && any && live[y - 1], lb = cb && any && live[y];
        int ncur = 0;
        if (la || lb) {
            /* cells of rows y - 1 and y, or-ed (into need, no longer used for this row) */
            unsigned char *both = need + (size_t)y * ni;
            if (la && lb) or_bytes(ca, cb, nci, both);
            else memcpy(both, la ? ca : cb, (size_t)nci);
            both[nci] = 0; /* sentinel */
            ncur = pack_voxel_row(B, sg, U ? NULL : V + (size_t)y * ni, U ? U + (ptrdiff_t)y * usj : NULL, usi,
                                  G + (size_t)y * ni * 3, both, nci, cur, added);
            if (ncur < 0) return -1;
        }
        if (y > 0) { /* runs of cell row y - 1: voxels in rows y - 1 (prev) and y (cur) */
            rs[y - 1] = (uint32_t)sg->nruns;
            if (la && pack_cell_row(B, sg, ca, nci, prev, nprev, cur, ncur, added) < 0) return -1;
        }
        int *t = prev;
        prev = cur;
        cur = t;
        nprev = ncur;
    }
    rs[ncj] = (uint32_t)sg->nruns;
    return 0;
}

static size_t build_scratch_bytes(const sw_slab_t *S)
{
    const size_t ni = (size_t)(S->ci1 - S->ci0 + 2), nj = (size_t)(S->cj1 - S->cj0 + 2);
    const size_t layer = S->ss > 1 ? ni * nj * sizeof(float) + 3 * ni * sizeof(float) + 16 : 0;
    const size_t rows = 2 * nj * sizeof(float) + 2 * nj + 16;
    return ni * nj * 16 + 2 * (ni - 1) * (nj - 1) + ni * nj + 16 + 2 * 3 * (ni + 1) * sizeof(int) + 64 + rows + layer;
}

/* Build layers [a, b) of the slab (indices from k0) into segment t. */
static void build_layers(sw_build_t *B, int t, int a, int b)
{
    sw_slab_t *S = B->S;
    sw_seg_t *sg = &S->seg[t];
    unsigned char *scr = B->cache->scr[t].mem;
    int dense = 0; /* slices since the row test found most rows live (it then rests 7 slices) */
    for (int n = a; n < b; n++) {
        if (atomic_load(&B->sy->overflow) || atomic_load(&B->sy->nomem)) return;
        size_t added = 0;
        int rows = dense == 0;
        if (build_slice(B, S->k0 + n, sg, scr, &added, &rows) < 0) {
            atomic_store(&B->sy->nomem, 1);
            return;
        }
        dense = dense > 0 ? (dense + 1) % 8 : rows; /* dense data: the test only costs */
        S->slice_seg[n] = (uint16_t)t;
        if (atomic_fetch_add(&B->sy->bytes, added) + added > B->budget) atomic_store(&B->sy->overflow, 1);
    }
}

/* The slices [s0, s1] of volume v (principal axis ka) copied into buf in
 * slice order (x of the slice fastest, then its y, then the slice) as a
 * volume cv over the same i and j ranges: read in the volume's memory
 * order, a run of s1 - s0 + 1 voxels at a time, instead of one voxel per
 * cache line when the principal axis is the volume's contiguous one.  Only
 * the rows [j0, j1) of the j axis (array indices) are copied: threads share
 * a copy by rows; cv is the whole copy's. */
static void chunk_copy(const spsw_volume_t *v, int ia, int ja, int ka, int s0, int s1, unsigned char *buf,
                       spsw_volume_t *cv, int j0, int j1)
{
    const size_t ds = spsw_dtype_size(v->dtype);
    const int ni = v->dims[ia], nj = v->dims[ja], ns = s1 - s0 + 1;
    *cv = *v;
    cv->owned = NULL;
    cv->data = buf;
    cv->offset[ka] = s0;
    cv->dims[ka] = ns;
    const unsigned char *src = v->data + (ptrdiff_t)(s0 - v->offset[ka]) * v->strides[ka];
    const int fa = v->strides[ia] == (ptrdiff_t)ds ? ia : v->strides[ja] == (ptrdiff_t)ds ? ja : -1;
#if defined(__SSE2__)
    if (fa == ja && ds == 1 && fa != ia) {
        /* bytes, the slice's j rows contiguous: each slice transposed into
         * i-contiguous order (16 x 16 register blocks, the edges one byte
         * at a time), so that the pass walks its rows in memory order */
        cv->strides[ia] = 1;
        cv->strides[ja] = (ptrdiff_t)ni;
        cv->strides[ka] = (ptrdiff_t)ni * nj;
        const ptrdiff_t si = v->strides[ia], sk = v->strides[ka];
        const int i16 = ni / 16 * 16, jb = j0 + (j1 - j0) / 16 * 16;
        for (int z = 0; z < ns; z++) {
            const unsigned char *sz = src + (ptrdiff_t)z * sk;
            unsigned char *dz = buf + (size_t)z * ni * nj;
            for (int i = 0; i < i16; i += 16)
                transpose16_run(sz + (ptrdiff_t)i * si + j0, si, dz + (size_t)j0 * ni + i, ni, (jb - j0) / 16);
            for (int i = 0; i < ni; i++) /* the edges */
                for (int j = i < i16 ? jb : j0; j < j1; j++) dz[(size_t)j * ni + i] = sz[(ptrdiff_t)i * si + j];
        }
        return;
    }
#endif
    if (fa >= 0) {
        /* an axis of the slice is contiguous: keep the slice's layout, the
         * slices one after the other; a row at a time (a j row, or the
         * part [j0, j1) of an i row) */
        const int sa = fa == ia ? ja : ia, nf = v->dims[fa], nsl = v->dims[sa];
        cv->strides[fa] = (ptrdiff_t)ds;
        cv->strides[sa] = (ptrdiff_t)(ds * (size_t)nf);
        cv->strides[ka] = (ptrdiff_t)(ds * (size_t)nf * (size_t)nsl);
        const int r0 = sa == ja ? j0 : 0, r1 = sa == ja ? j1 : nsl;
        const size_t c0 = sa == ja ? 0 : (size_t)j0, c1 = sa == ja ? (size_t)nf : (size_t)j1;
        for (int z = 0; z < ns; z++)
            for (int r = r0; r < r1; r++)
                memcpy(buf + ds * ((size_t)nf * ((size_t)z * nsl + r) + c0),
                       src + (ptrdiff_t)z * v->strides[ka] + (ptrdiff_t)r * v->strides[sa] + (ptrdiff_t)(ds * c0),
                       ds * (c1 - c0));
        return;
    }
    cv->strides[ia] = (ptrdiff_t)ds;
    cv->strides[ja] = (ptrdiff_t)(ds * (size_t)ni);
    cv->strides[ka] = (ptrdiff_t)(ds * (size_t)ni * (size_t)nj);
    const ptrdiff_t si = v->strides[ia], sj = v->strides[ja], sk = v->strides[ka];
    const ptrdiff_t di = cv->strides[ia], dj = cv->strides[ja], dk = cv->strides[ka];
    const int by_i = (si < 0 ? -si : si) > (sj < 0 ? -sj : sj); /* outer loop over the larger stride */
    const int nr = j1 - j0;
#if defined(__SSE2__)
    if (ds == 1 && sk == 1 && ni >= 16) {
        /* bytes, the principal axis contiguous: 16 x 16 blocks (16 voxels
         * of a slice row by 16 slices) transposed in registers, the rest
         * of each row and run one byte at a time */
        const int nb = ni / 16, nz = ns / 16 * 16;
        for (int a = 0; a < (by_i ? nb : nr); a++)
            for (int b = 0; b < (by_i ? nr : nb); b++) {
                const int x0 = 16 * (by_i ? a : b), y = j0 + (by_i ? b : a);
                const unsigned char *p = src + (ptrdiff_t)x0 * si + (ptrdiff_t)y * sj;
                unsigned char *q = buf + (ptrdiff_t)x0 + (ptrdiff_t)y * dj;
#if defined(__GNUC__)
                if (b + 4 < (by_i ? nr : nb)) { /* 16 rows a stride apart: the hardware does not follow */
                    const unsigned char *pf = p + 4 * (by_i ? sj : 16 * si);
                    for (int r = 0; r < 16; r++) {
                        __builtin_prefetch(pf + r * si);
                        __builtin_prefetch(pf + r * si + ns - 1);
                    }
                }
#endif
                transpose16_run(p, si, q, dk, nz / 16);
                for (int z = nz; z < ns; z++)
                    for (int x = 0; x < 16; x++) q[(ptrdiff_t)z * dk + x] = p[(ptrdiff_t)x * si + z];
            }
        for (int y = j0; y < j1; y++) /* the columns after the last block */
            for (int x = 16 * nb; x < ni; x++) {
                const unsigned char *p = src + (ptrdiff_t)x * si + (ptrdiff_t)y * sj;
                unsigned char *q = buf + (ptrdiff_t)x + (ptrdiff_t)y * dj;
                for (int z = 0; z < ns; z++) q[(ptrdiff_t)z * dk] = p[z];
            }
        return;
    }
#endif
    for (int a = 0; a < (by_i ? ni : nr); a++)
        for (int b = 0; b < (by_i ? nr : ni); b++) {
            const int x = by_i ? a : b, y = j0 + (by_i ? b : a);
            const unsigned char *p = src + (ptrdiff_t)x * si + (ptrdiff_t)y * sj;
            unsigned char *q = buf + (ptrdiff_t)x * di + (ptrdiff_t)y * dj;
#if defined(__GNUC__)
            if (b + 16 < (by_i ? nr : ni)) /* the hardware does not follow this stride */
                __builtin_prefetch(p + 16 * (by_i ? sj : si));
#endif
            if (ds == 1)
                for (int z = 0; z < ns; z++) q[(ptrdiff_t)z * dk] = p[(ptrdiff_t)z * sk];
            else
                for (int z = 0; z < ns; z++) memcpy(q + (ptrdiff_t)z * dk, p + (ptrdiff_t)z * sk, ds);
        }
}

/* The slices chunk_copy reads for layers [k0, k1) of S (their own, the next
 * one of an interpolated layer, and the gradients' neighbours), as far as
 * the volume has them: clamping at its ends is unchanged in a copy. */
static void chunk_slices(const spsw_volume_t *v, const sw_slab_t *S, int k0, int k1, int *s0, int *s1)
{
    const int ka = S->axis, ss = S->ss;
    const int lk = v->offset[ka], hk = v->offset[ka] + v->dims[ka] - 1;
    *s0 = k0 / ss - 1;
    *s1 = (k1 - 1) / ss + 2;
    if (*s0 < lk) *s0 = lk;
    if (*s1 > hk) *s1 = hk;
}

/* Bytes of a copy of slices [s0, s1] of v (whole slices of its array). */
static size_t chunk_bytes(const spsw_volume_t *v, const sw_slab_t *S, int s0, int s1)
{
    return spsw_dtype_size(v->dtype) * (size_t)v->dims[S->ia] * (size_t)v->dims[S->ja] * (size_t)(s1 - s0 + 1);
}

/* Chunk c of B->chunk layers: its slices (chunk_slices) copied in slice
 * order, then built from the copy. */
static void build_chunk(const sw_build_t *B, int t, int a, int b)
{
    const sw_slab_t *S = B->S;
    const spsw_volume_t *v = B->v;
    const int ka = S->axis;
    int s0, s1;
    chunk_slices(v, S, S->k0 + a, S->k0 + b, &s0, &s1);
    unsigned char *buf = buf_need(B->alloc, &B->cache->chunk[t], chunk_bytes(v, S, s0, s1));
    if (!buf) {
        atomic_store(&B->sy->nomem, 1);
        return;
    }
    spsw_volume_t cv;
    chunk_copy(v, S->ia, S->ja, ka, s0, s1, buf, &cv, 0, v->dims[S->ja]);
    sw_build_t Bc = *B;
    Bc.v = &cv;
    build_layers(&Bc, t, a, b);
}

static void build_thread(void *arg, int t, int nt)
{
    (void)nt;
    sw_build_t *B = arg;
    const sw_slab_t *S = B->S;
    const int nsl = S->k1 - S->k0, per = B->chunk > 0 ? B->chunk : 1;
    for (;;) {
        if (atomic_load(&B->sy->overflow) || atomic_load(&B->sy->nomem)) return;
        const int a = atomic_fetch_add(&B->sy->next, 1) * per;
        if (a >= nsl) return;
        const int b = a + per < nsl ? a + per : nsl;
        if (B->chunk > 0) build_chunk(B, t, a, b);
        else build_layers(B, t, a, b);
    }
}

/* Slices per chunk when the principal axis is the volume's contiguous one
 * (its slices then hold one voxel per cache line): enough to use the lines
 * a run reads, within SW_CHUNK_BYTES, at most most_n; 0: build in place. */
#define SW_CHUNK_BYTES ((size_t)8 << 20)
static int chunk_n(const spsw_volume_t *v, const sw_slab_t *S, size_t most_n)
{
    const ptrdiff_t ds = (ptrdiff_t)spsw_dtype_size(v->dtype);
    const ptrdiff_t sk = v->strides[S->axis] < 0 ? -v->strides[S->axis] : v->strides[S->axis];
    const ptrdiff_t si = v->strides[S->ia] < 0 ? -v->strides[S->ia] : v->strides[S->ia];
    const ptrdiff_t sj = v->strides[S->ja] < 0 ? -v->strides[S->ja] : v->strides[S->ja];
    /* the principal axis the contiguous one (a slice holds a voxel a cache
     * line), or the slices not contiguous planes (runs of a row, a stride
     * apart: the hardware does not follow); slices that are planes in
     * memory are read in place */
    const int across = sk <= 4 * ds && si > sk && sj > sk;
    const int rows = (v->strides[S->ia] == ds || v->strides[S->ja] == ds) && (sk < si || sk < sj);
    if (!across && !rows) return 0;
    const size_t slice = (size_t)ds * (size_t)v->dims[S->ia] * (size_t)v->dims[S->ja];
    size_t n = SW_CHUNK_BYTES / (slice ? slice : 1);
    if (n > most_n) n = most_n;
    if (n < 8) return 0; /* too large a slice to gain */
    return (int)n;
}

/* Layers per chunk of a build (per thread): half a cache line per run, and
 * chunks enough to share among threads. */
static int chunk_layers(const spsw_volume_t *v, const sw_slab_t *S)
{
    const int n = chunk_n(v, S, 32);
    return n ? (n - 3) * S->ss : 0;
}

static size_t seg_bytes(const sw_seg_t *s, int rec)
{
    return s->cap_runs * sizeof(sw_run_t) + s->cap_vox * (size_t)rec;
}

/* Prepare slab S for the box and axis, layers [k0, k1), nseg segments;
 * keeps the buffers S already has.  0 or -1 (no memory). */
static int slab_setup(const spsw_allocator_t *a, sw_slab_t *S, const spsw_factor_t *f, const spsw_box_t *b,
                      int k0, int k1, int nseg, spsw_dtype_t dt)
{
    const int ss = f->supersample > 1 ? f->supersample : 1;
    const int rec = dt == SPSW_U8 ? 8 : 16;
    if (rec != S->rec) {
        /* record size changes: the voxel buffers' capacities are in records */
        for (int i = 0; i < S->nseg; i++) {
            spsw__free(a, S->seg[i].vox);
            S->seg[i].vox = NULL;
            S->seg[i].cap_vox = 0;
        }
        S->rec = rec;
    }
    const int ia = f->iaxis, ja = f->jaxis, ka = f->axis;
    S->box = *b;
    S->axis = ka;
    S->ia = ia;
    S->ja = ja;
    const int ni = f->domain[ia], nj = f->domain[ja];
    spsw__cell_range(b->lo[ia], b->hi[ia], ni, &S->ci0, &S->ci1);
    spsw__cell_range(b->lo[ja], b->hi[ja], nj, &S->cj0, &S->cj1);
    S->ncj = S->cj1 - S->cj0 + 1;
    S->ss = ss;
    box_layers(b->lo[ka], b->hi[ka], f->domain[ka], ss, &S->kb0, &S->kb1);
    S->k0 = k0;
    S->k1 = k1;
    const size_t nsl = (size_t)(k1 - k0), nrows = nsl * (size_t)(S->ncj + 1);
    if (nrows > S->cap_rows) {
        spsw__free(a, S->rowstart);
        S->cap_rows = 0;
        S->rowstart = spsw__calloc(a, nrows, sizeof(uint32_t));
        if (!S->rowstart) return -1;
        S->cap_rows = nrows;
    }
    if (nsl > S->cap_slices) {
        spsw__free(a, S->slice_seg);
        S->cap_slices = 0;
        S->slice_seg = spsw__calloc(a, nsl, sizeof(uint16_t));
        if (!S->slice_seg) return -1;
        S->cap_slices = nsl;
    }
    if (nseg > S->nseg) {
        sw_seg_t *ns = spsw__calloc(a, (size_t)nseg, sizeof *ns);
        if (!ns) return -1;
        if (S->seg) memcpy(ns, S->seg, sizeof *ns * (size_t)S->nseg);
        spsw__free(a, S->seg);
        S->seg = ns;
        S->nseg = nseg;
    }
    for (int i = 0; i < S->nseg; i++) S->seg[i].nruns = S->seg[i].nvox = 0;
    return 0;
}

/* Preprocess slices [k0, k1) of S on the renderer's threads.  Returns 0,
 * 1 (over budget), or SPSW_ENOMEM. */
static int slab_build(spsw_renderer_t *r, sw_slab_t *S, const spsw_volume_t *v, const spsw_factor_t *f,
                      const sw_cls_t *C, size_t budget, const int *skip, const spsw_plane_t *out)
{
    spsw__swcache_t *c = r->sw;
    int nt = r->threads;
    if (nt > S->k1 - S->k0) nt = S->k1 - S->k0;
    if (nt < 1) nt = 1;
    const size_t sb = build_scratch_bytes(S);
    for (int t = 0; t < nt; t++)
        if (!buf_need(&r->alloc, &c->scr[t], sb)) return SPSW_ENOMEM;
    sw_build_t B;
    memset(&B, 0, sizeof B);
    B.v = v;
    B.f = f;
    B.S = S;
    B.C = C;
    B.alloc = &r->alloc;
    B.cache = c;
    B.budget = budget;
    B.skip = skip;
    B.out = out;
    sw_sync_t sy;
    B.sy = &sy;
    B.chunk = chunk_layers(v, S);
    size_t held = 0;
    for (int i = 0; i < S->nseg; i++) held += seg_bytes(&S->seg[i], S->rec);
    held += S->cap_rows * sizeof(uint32_t) + S->cap_slices * sizeof(uint16_t);
    atomic_init(&sy.next, 0);
    atomic_init(&sy.bytes, held);
    atomic_init(&sy.overflow, held > budget);
    atomic_init(&sy.nomem, 0);
    spsw__renderer_run(r, nt, build_thread, &B);
    S->bytes = atomic_load(&sy.bytes);
    if (atomic_load(&sy.nomem)) return SPSW_ENOMEM;
    if (atomic_load(&sy.overflow)) return 1;
    return 0;
}

/* ------------------------------------------------------------ render */
typedef struct {
    const spsw_factor_t *f;
    const sw_slab_t *S;
    spsw_plane_t *out;
    const sw_cls_t *C;
    int *skip;             /* (out->w + 1) per row, or NULL without ERT */
    int init_skip;
    long opaque[SPSW__MAX_THREADS]; /* pixels each share saw become opaque */
} sw_render_t;

/* A voxel record as 4 floats (int16 records: value sv q0, gradient sg q;
 * sv = 1 / S, sg = 1 / 2S, exact for S = 1). */
static inline void rec_load(const unsigned char *p, size_t rec, float sv, float sg, float o[4])
{
    if (rec == 8) {
        int16_t q[4];
        memcpy(q, p, sizeof q);
        o[0] = (float)q[0] * sv;
        o[1] = sg * (float)q[1];
        o[2] = sg * (float)q[2];
        o[3] = sg * (float)q[3];
    } else {
        memcpy(o, p, 4 * sizeof(float));
    }
}

static inline int skip_find(int *s, int u)
{
    while (s[u] != u) {
        s[u] = s[s[u]];
        u = s[u];
    }
    return u;
}

/* First pixel u >= lo with (u - tu) * inv_s >= X (at most hi). */
static inline int first_at(double X, double s, double tu, double inv_s, int lo, int hi)
{
    const double e = X * s + tu; /* the loops below settle the exact pixel */
    int u = e <= lo ? lo : (e >= hi ? hi : (int)e);
    while (u > lo && (u - 1 - tu) * inv_s >= X) u--;
    while (u < hi && (u - tu) * inv_s < X) u++;
    return u;
}

/* One slice's placement on the base plane and its preprocessed cells. */
typedef struct {
    double s, tu, tv, inv_s;   /* scale and translation of the slice */
    int pa, pb, qa, qb;        /* its owned pixels [pa, pb) x [qa, qb), inside the plane */
    int k;                     /* the layer */
    double z;                  /* its index position along the principal axis */
    const uint32_t *rs;        /* first run of each cell row (ncj + 1) */
    const sw_run_t *runs;
    const unsigned char *vox;  /* corner records */
} sw_slice_t;

/* The cell of run rn pixel u falls in (clamped to the run) and its fraction. */
static inline int pixel_cell(int u, double tu, double inv_s, const sw_run_t *rn, float *fx)
{
    const double x = (u - tu) * inv_s;
    int i = (int)x;
    if (i < rn->c0) i = rn->c0;
    if (i > rn->c1) i = rn->c1;
    *fx = (float)(x - i);
    return i;
}

/* Perspective: the opacity exponent of pixel u's ray (its world length per
 * layer over the front slice's; dyw, dkw, inv_dk are the row's). */
static inline float ray_e(const spsw_factor_t *f, int ia, double inv_ss, double dyw, double dkw, double inv_dk, int u)
{
    const double dxw = (u * inv_ss - f->off_u - f->eye[ia]) * f->spacing[ia];
    return (float)(sqrt(dxw * dxw + dyw * dyw + dkw * dkw) * inv_dk);
}

/* The next pixel after u that is not opaque (links sk of a row starting at x0). */
static inline int next_pixel(int *sk, int x0, int u)
{
    const int lu = u - x0;
    return sk[lu + 1] == lu + 1 ? u + 1 : x0 + skip_find(sk, lu + 1);
}

/* Composite slice sl into base-plane row v: walk the row's runs of cells
 * and the row's non-opaque pixels together (a run whose pixels are all
 * opaque costs an integer compare).  Returns the pixels that became opaque.
 * Long on purpose: it is the kernel's innermost work, one loop nest whose
 * run walk and skip-link walk share the pixel cursor u; split, a dozen
 * values would cross a call per run. */
static inline long render_row(const sw_render_t *R, const sw_slice_t *sl, int v)
{
    const spsw_factor_t *f = R->f;
    const sw_slab_t *S = R->S;
    const sw_cls_t *C = R->C;
    spsw_plane_t *out = R->out;
    const int ia = S->ia, ja = S->ja, ka = S->axis;
    const int persp = f->camera.projection == SPSW_PERSPECTIVE;
    const float ert = C->cls.ert;
    const int use_ert = R->skip != NULL;
    const size_t rec = (size_t)S->rec;
    const float rsv = 1.0f / (float)S->ss, rsg = 0.5f / (float)S->ss; /* int16 records' scales */
    const double s = sl->s, tu = sl->tu, tv = sl->tv, inv_s = sl->inv_s;
    int pa = sl->pa, pb = sl->pb;
    long nopaque = 0;
    const double y = (v - tv) * inv_s;
    if (C->clip.n && !spsw__clip_row(&C->clip, ia, ja, ka, tu, inv_s, y, sl->z, &pa, &pb)) return 0;
    int j = (int)y;
    if (j < S->cj0) j = S->cj0;
    if (j > S->cj1) j = S->cj1;
    const uint32_t r0 = sl->rs[j - S->cj0], r1 = sl->rs[j - S->cj0 + 1];
    if (r0 == r1) return 0;
    const float fy = (float)(y - j);
    float *prow = out->rgba + (size_t)(v - out->y) * out->stride;
    int *sk = use_ert ? R->skip + (size_t)(v - out->y) * ((size_t)out->w + 1) : NULL;
    double dyw = 0, dk_world = 0, inv_dk = 0;
    const double inv_ss = 1.0 / f->supersample; /* plane pixels to voxels of the front slice */
    if (persp) {
        /* the ray's world length per layer: its direction (from the eye to
         * the pixel on the front slice) per unit index along the axis, over S */
        const double ek = f->eye[ka];
        dyw = (v * inv_ss - f->off_v - f->eye[ja]) * f->spacing[ja];
        dk_world = ((double)f->kfront - ek) * f->spacing[ka];
        inv_dk = 1.0 / fabs((double)f->kfront - ek) * inv_ss;
    }
    int u = pa;
    if (use_ert) {
        u = out->x + skip_find(sk, pa - out->x);
        if (u >= pb) return 0;
    }
#if defined(__SSE2__)
    const int batch = C->batch;
    const __m128 scl = _mm_setr_ps(rsv, rsg, rsg, rsg);
    sw_batch_t bt;
    bt.n = 0;
    float wfx[2] = {NAN, NAN}; /* the fractions W[0], W[1] were made for */
    __m128 W[2][4];
    int wnext = 0;             /* the slot a new fraction takes */
#endif
    for (uint32_t q = r0; q < r1 && u < pb; q++) {
        const sw_run_t *rn = &sl->runs[q];
        if (use_ert && rn->c1 < S->ci1) {
            int cu = (int)((u - tu) * inv_s);
            if (cu < S->ci0) cu = S->ci0;
            if (rn->c1 < cu) continue; /* every pixel of this run is behind u */
        }
        int ua = rn->c0 <= S->ci0 ? pa : first_at(rn->c0, s, tu, inv_s, pa, pb);
        const int ub = rn->c1 >= S->ci1 ? pb : first_at(rn->c1 + 1, s, tu, inv_s, pa, pb);
        if (ua < u) ua = u;
        if (ua >= ub) continue;
        const unsigned char *b0 = sl->vox + rec * rn->o0, *b1 = sl->vox + rec * rn->o1;
        u = ua;
        if (use_ert) u = out->x + skip_find(sk, ua - out->x);
        float c00[4], c10[4], c01[4], c11[4];
        int li = rn->c0 - 1; /* the cell whose corners c00..c11 hold (magnified: several pixels a cell) */
#if defined(__SSE2__)
        if (batch) {
            /* the samples go to sample4 four at a time; a pixel that turns
             * opaque is marked when its batch is composited, which changes
             * no pixel this row visits (the walk only moves right of it) */
            __m128 q00 = _mm_setzero_ps(), q10 = q00, q01 = q00, q11 = q00;
            li = rn->c0 - 2; /* nothing loaded (i >= c0: never li + 1) */
            while (u < ub) {
                float fx;
                const int i = pixel_cell(u, tu, inv_s, rn, &fx);
                if (i != li) {
                    const size_t oi = rec * (size_t)(i - rn->c0);
                    if (i == li + 1) { /* the next cell: its left corners are this one's right */
                        q00 = q10;
                        q01 = q11;
                    } else {
                        q00 = rec_load4(b0 + oi, rec, scl);
                        q01 = rec_load4(b1 + oi, rec, scl);
                    }
                    q10 = rec_load4(b0 + oi + rec, rec, scl);
                    q11 = rec_load4(b1 + oi + rec, rec, scl);
                    li = i;
                }
                const float e = persp ? ray_e(f, ia, inv_ss, dyw, dk_world, inv_dk, u) : C->e_const;
                /* the weights of the last two fractions are kept: an
                 * unmagnified parallel row has one fraction throughout, a
                 * row supersampled twice two that alternate */
                int ws = 0;
                if (!(fx == wfx[0])) {
                    ws = 1;
                    if (!(fx == wfx[1])) {
                        ws = wnext;
                        wnext ^= 1;
                        wfx[ws] = fx;
                        W[ws][0] = _mm_set1_ps((1 - fx) * (1 - fy));
                        W[ws][1] = _mm_set1_ps(fx * (1 - fy));
                        W[ws][2] = _mm_set1_ps((1 - fx) * fy);
                        W[ws][3] = _mm_set1_ps(fx * fy);
                    }
                }
                const int l = bt.n;
                bt.vg[l] = _mm_add_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(W[ws][0], q00), _mm_mul_ps(W[ws][1], q10)),
                                                 _mm_mul_ps(W[ws][2], q01)),
                                      _mm_mul_ps(W[ws][3], q11));
                bt.px[l] = prow + 4 * (size_t)(u - out->x);
                bt.lu[l] = u - out->x;
                bt.e[l] = e;
                if (++bt.n == SW_BATCH) nopaque += batch_flush(C, &bt, sk, ert);
                u = use_ert ? next_pixel(sk, out->x, u) : u + 1;
            }
            if (!use_ert) u = pa;
            continue;
        }
#endif
        while (u < ub) {
            float *px = prow + 4 * (size_t)(u - out->x);
            float fx;
            const int i = pixel_cell(u, tu, inv_s, rn, &fx);
            if (i != li) {
                const size_t oi = rec * (size_t)(i - rn->c0);
                rec_load(b0 + oi, rec, rsv, rsg, c00);
                rec_load(b0 + oi + rec, rec, rsv, rsg, c10);
                rec_load(b1 + oi, rec, rsv, rsg, c01);
                rec_load(b1 + oi + rec, rec, rsv, rsg, c11);
                li = i;
            }
            const float e = persp ? ray_e(f, ia, inv_ss, dyw, dk_world, inv_dk, u) : C->e_const;
            float smp[4];
            if (sample(C, c00, c10, c01, c11, fx, fy, e, smp) > 0.0f) {
                const float tr = 1.0f - px[3];
                px[0] += tr * smp[0];
                px[1] += tr * smp[1];
                px[2] += tr * smp[2];
                px[3] += tr * smp[3];
            }
            if (use_ert) {
                const int lu = u - out->x;
                if (px[3] >= ert) {
                    sk[lu] = lu + 1;
                    nopaque++;
                }
                u = next_pixel(sk, out->x, u);
            } else {
                u++;
            }
        }
        if (!use_ert) u = pa; /* without links every run starts from its own first pixel */
    }
#if defined(__SSE2__)
    if (bt.n) nopaque += batch_flush(C, &bt, sk, ert);
#endif
    return nopaque;
}

/* Where slice k lands on the plane; 0 when none of its owned pixels do. */
static int slice_at(const sw_render_t *R, int k, sw_slice_t *sl)
{
    const spsw_factor_t *f = R->f;
    const sw_slab_t *S = R->S;
    const spsw_plane_t *out = R->out;
    const spsw_box_t *b = &S->box;
    const int ia = S->ia, ja = S->ja;
    sl->z = layer_z(k, S->ss);
    spsw__slice_xform(f, sl->z, &sl->s, &sl->tu, &sl->tv);
    sl->k = k;
    spsw__owned_pixels(b->lo[ia], b->hi[ia], f->domain[ia], sl->s, sl->tu, f->width, &sl->pa, &sl->pb);
    spsw__owned_pixels(b->lo[ja], b->hi[ja], f->domain[ja], sl->s, sl->tv, f->height, &sl->qa, &sl->qb);
    if (sl->pa < out->x) sl->pa = out->x;
    if (sl->pb > out->x + out->w) sl->pb = out->x + out->w;
    if (sl->qa < out->y) sl->qa = out->y;
    if (sl->qb > out->y + out->h) sl->qb = out->y + out->h;
    if (sl->pb <= sl->pa || sl->qb <= sl->qa) return 0;
    sl->inv_s = 1.0 / sl->s;
    const sw_seg_t *sg = &S->seg[S->slice_seg[k - S->k0]];
    sl->rs = S->rowstart + (size_t)(k - S->k0) * (S->ncj + 1);
    sl->runs = sg->runs;
    sl->vox = sg->vox;
    return 1;
}

/* Share t of nt: the slab's slices front to back over this share's chunks
 * of base-plane rows (chunks t, t + nt, ...), so no two threads touch a pixel. */
static void render_thread(void *arg, int t, int nt)
{
    sw_render_t *R = arg;
    const spsw_factor_t *f = R->f;
    const sw_slab_t *S = R->S;
    spsw_plane_t *out = R->out;
    const int nchunks = (out->h + SW_CHUNK - 1) / SW_CHUNK;
    if (t >= nchunks) return;
    if (R->skip && R->init_skip)
        for (int ch = t; ch < nchunks; ch += nt)
            for (int v = ch * SW_CHUNK; v < out->h && v < (ch + 1) * SW_CHUNK; v++) {
                int *s = R->skip + (size_t)v * ((size_t)out->w + 1);
                for (int u = 0; u <= out->w; u++) s[u] = u;
            }
    const int nsl = S->k1 - S->k0;
    long nopaque = 0;
    for (int n = 0; n < nsl; n++) {
        const int k = f->kstep > 0 ? S->k0 + n : S->k1 - 1 - n;
        sw_slice_t sl;
        if (!slice_at(R, k, &sl)) continue;
        for (int ch = t; ch < nchunks; ch += nt) {
            const int vb0 = out->y + ch * SW_CHUNK, vb1 = vb0 + SW_CHUNK;
            const int v0 = sl.qa < vb0 ? vb0 : sl.qa, v1 = sl.qb > vb1 ? vb1 : sl.qb;
            for (int v = v0; v < v1; v++) nopaque += render_row(R, &sl, v);
        }
    }
    R->opaque[t] = nopaque;
}

/* Render the slab's slices; returns how many pixels became opaque. */
static long slab_render(spsw_renderer_t *r, const sw_slab_t *S, const spsw_factor_t *f, spsw_plane_t *out,
                        const sw_cls_t *C, int *skip, int init_skip)
{
    sw_render_t R;
    memset(&R, 0, sizeof R);
    R.f = f;
    R.S = S;
    R.out = out;
    R.C = C;
    R.skip = skip;
    R.init_skip = init_skip;
    int nt = r->threads;
    const int nchunks = (out->h + SW_CHUNK - 1) / SW_CHUNK;
    if (nt > nchunks) nt = nchunks;
    spsw__renderer_run(r, nt, render_thread, &R);
    long n = 0;
    for (int t = 0; t < nt && t < SPSW__MAX_THREADS; t++) n += R.opaque[t];
    return n;
}

/* Are all the pixels layers [k0, k1) of the box can touch opaque already?
 * (The footprint of the voxel slices around the layers holds theirs.) */
static int slab_hidden(const spsw_factor_t *f, const spsw_box_t *box, int k0, int k1, const spsw_plane_t *out,
                       int *skip)
{
    spsw_box_t sb = *box;
    const int S = f->supersample;
    sb.lo[f->axis] = k0 / S;
    sb.hi[f->axis] = (k1 - 1) / S + 1 + ((k1 - 1) % S != 0);
    if (sb.hi[f->axis] > f->domain[f->axis]) sb.hi[f->axis] = f->domain[f->axis];
    spsw_rect_t fp;
    if (spsw_box_footprint(f, &sb, &fp) < 0 || fp.w == 0) return 1;
    const size_t ss = (size_t)out->w + 1;
    const int x0 = fp.x - out->x, x1 = fp.x + fp.w - out->x;
    if (x0 < 0 || x1 > out->w || fp.y < out->y || fp.y + fp.h > out->y + out->h) return 0;
    for (int v = fp.y; v < fp.y + fp.h; v++)
        if (skip_find(skip + (size_t)(v - out->y) * ss, x0) < x1) return 0;
    return 1;
}

/* ------------------------------------------------------------ entry */
static int key_match(const sw_slab_t *e, const spsw_volume_t *v, const spsw_tf_t *tf, const spsw_box_t *b,
                     int axis, int ss)
{
    return e->vol_serial == v->serial && e->tf_serial == tf->serial && e->axis == axis && e->ss == ss &&
           !memcmp(&e->box, b, sizeof *b);
}

static void prepare_tables(spsw_renderer_t *r)
{
    const float sh = r->shading.shininess;
    if (r->pow_shininess == sh) return;
    for (int i = 0; i <= SPSW__POW_N; i++) r->pow_tab[i] = powf((float)i / SPSW__POW_N, sh);
    r->pow_tab[SPSW__POW_N + 1] = r->pow_tab[SPSW__POW_N];
    r->pow_shininess = sh;
}

/* The frame's classification: transfer function, shading, the opacity table
 * folded for the view's sample distance (parallel), the per-view opacity
 * correction table (gradient ramp), the shading tables. */
static int frame_classify(spsw_renderer_t *r, const spsw_factor_t *f, sw_cls_t *C)
{
    spsw__swcache_t *c = r->sw;
    memset(C, 0, sizeof *C);
    int rc = spsw__classify_init(&C->cls, r->tf, &r->shading, f, r->ert);
    if (rc < 0) return rc;
    C->nz = r->tf->nz_prefix;
    C->need_grad = C->cls.shade || C->cls.grad_ramp;
    C->exact = r->exact;
#if defined(__SSE2__)
    C->batch = !r->exact && spsw__sw_lanes > 1;
#if SW_HAVE_AVX2
    C->wide = C->batch && sw_wide();
#else
    C->wide = 0;
#endif
#endif
    C->gb2 = -1.0f;
    if (C->cls.grad_ramp && C->cls.g_lo > 0.0f) {
        const float gb = C->cls.g_lo * (1.0f - 1e-4f); /* margin against rounding */
        C->gb2 = gb * gb;
    }
    prepare_tables(r);
    C->lut.pow_tab = r->pow_tab;
    C->lut.log_tab = r->log_tab;
    C->lut.gb2 = C->gb2;
    const double dist = f->sample_dist / f->supersample; /* between layers */
    C->e_const = (float)dist;
    spsw__clip_prepare(r, f, &C->clip);
    if (f->camera.projection != SPSW_PARALLEL) return SPSW_OK;
    float *fold = buf_need(&r->alloc, &c->fold, sizeof(float) * (size_t)r->tf->entries);
    if (!fold) {
        spsw__renderer_error(r, "out of memory for the opacity table");
        return SPSW_ENOMEM;
    }
    spsw__classify_fold_into(&C->cls, r->tf, dist, fold);
    C->e_const = 1.0f;
    if (C->cls.grad_ramp) {
        const float e = C->cls.fold_e;
        if (!(r->corr_e == e)) {
            /* per view (e follows the view): float math, 1025 entries */
            for (int i = 0; i <= SPSW__CORR_N; i++) {
                const float x = (float)i / SPSW__CORR_N;
                r->corr_tab[i] = x >= 1.0f ? 1.0f : -expm1f(e * log1pf(-x));
            }
            r->corr_tab[SPSW__CORR_N + 1] = 1.0f;
            r->corr_e = e;
        }
        C->lut.corr_tab = r->corr_tab;
    }
    return SPSW_OK;
}

/* Whether the table is that of one interval [a, b] of values with opacity
 * (the usual transfer function: a ramp up from a threshold, or a window):
 * T[mn] = max(mn, a) for mn <= b and none above, so mx >= T[mn] exactly
 * when mn <= b and mx >= a (mx >= mn).  No opacity at all: b = -1. */
static void u8_interval(spsw__swcache_t *c)
{
    const uint16_t *T = c->u8_first;
    const int a = T[0];
    int b = -1;
    c->u8_iv = 0;
    for (int mn = 0; mn < 256 && T[mn] <= 255; mn++) {
        if (T[mn] != (mn > a ? mn : a)) return;
        b = mn;
    }
    for (int mn = b + 1; mn < 256; mn++)
        if (T[mn] <= 255) return;
    c->u8_iv = 1;
    c->u8_a = a;
    c->u8_b = b;
}

/* u8 data: range_opaque(mn, mx) is monotone in mx, so the least opaque mx
 * per mn is a table, built once per transfer-function generation. */
static void u8_table(spsw__swcache_t *c, const spsw_tf_t *tf, sw_cls_t *C)
{
    if (c->u8_tf != tf->serial) {
        for (int mn = 0; mn < 256; mn++) {
            int mx = mn;
            while (mx < 256 && !range_opaque(C, (float)mn, (float)mx)) mx++;
            c->u8_first[mn] = (uint16_t)mx;
        }
        c->u8_tf = tf->serial;
        u8_interval(c);
    }
    C->u8_first = c->u8_first;
    C->u8_iv = c->u8_iv;
    C->u8_a = c->u8_a;
    C->u8_b = c->u8_b;
}

/* Has this key (data and TF generation, box, axis) been rendered before?
 * Records it when not. */
static int seen_before(spsw__swcache_t *c, const spsw_volume_t *vol, const spsw_tf_t *tf, const spsw_box_t *box,
                       int ka)
{
    for (int i = 0; i < c->nseen; i++)
        if (c->seen[i].vol == vol->serial && c->seen[i].tf == tf->serial && c->seen[i].axis == ka &&
            !memcmp(&c->seen[i].box, box, sizeof *box))
            return 1;
    const int at = c->nseen < SW_MAX_ENTRIES ? c->nseen++ : (int)(c->tick % SW_MAX_ENTRIES);
    c->seen[at].vol = vol->serial;
    c->seen[at].tf = tf->serial;
    c->seen[at].axis = ka;
    c->seen[at].box = *box;
    return 0;
}

/* Buffers for a new entry: those of the least recently used entry of this
 * box and axis, or of any entry when the table is full, or new ones.  The
 * entry leaves the table; *others is what the rest of the table holds. */
static sw_slab_t *entry_for(spsw_renderer_t *r, const spsw_box_t *box, int ka, size_t *others)
{
    spsw__swcache_t *c = r->sw;
    *others = cache_bytes(c);
    int reuse = -1;
    for (int i = 0; i < c->n; i++)
        if (c->e[i]->axis == ka && !memcmp(&c->e[i]->box, box, sizeof *box) &&
            (reuse < 0 || c->e[i]->last_use < c->e[reuse]->last_use))
            reuse = i;
    if (reuse < 0 && c->n == SW_MAX_ENTRIES) {
        reuse = 0;
        for (int i = 1; i < c->n; i++)
            if (c->e[i]->last_use < c->e[reuse]->last_use) reuse = i;
    }
    if (reuse < 0) return spsw__calloc(&r->alloc, 1, sizeof(sw_slab_t));
    sw_slab_t *S = c->e[reuse];
    *others -= S->bytes;
    c->e[reuse] = c->e[--c->n];
    return S;
}

/* Preprocess the whole box, keep it, render from it.  1: rendered; 0: it does
 * not fit the cache limit even alone (remembered: render by slabs); < 0: error. */
static int build_and_render(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                            const spsw_box_t *box, const sw_cls_t *C, int *skip, spsw_plane_t *out)
{
    spsw__swcache_t *c = r->sw;
    const int ka = f->axis;
    size_t others;
    sw_slab_t *S = entry_for(r, box, ka, &others);
    if (!S) return SPSW_ENOMEM;
    int rc;
    for (;;) {
        int l0, l1;
        box_layers(box->lo[ka], box->hi[ka], f->domain[ka], f->supersample, &l0, &l1);
        if (slab_setup(&r->alloc, S, f, box, l0, l1, r->threads, vol->dtype) < 0) {
            slab_free(&r->alloc, S);
            spsw__renderer_error(r, "out of memory for the preprocessed box");
            return SPSW_ENOMEM;
        }
        const size_t budget = r->cache_limit > others ? r->cache_limit - others : 0;
        rc = slab_build(r, S, vol, f, C, budget, NULL, out);
        if (rc != 1 || c->n == 0) break;
        /* over the limit with others kept: make room (least recently used first) and retry */
        int lru = 0;
        for (int i = 1; i < c->n; i++)
            if (c->e[i]->last_use < c->e[lru]->last_use) lru = i;
        others -= c->e[lru]->bytes;
        cache_drop(r, lru);
    }
    if (rc == 0) {
        S->vol_serial = vol->serial;
        S->tf_serial = r->tf->serial;
        S->last_use = c->tick;
        c->e[c->n++] = S;
        c->builds++;
        slab_render(r, S, f, out, C, skip, 1);
        return 1;
    }
    slab_free(&r->alloc, S);
    if (rc < 0) {
        spsw__renderer_error(r, "out of memory while preprocessing the box");
        return rc;
    }
    c->nofit_vol = vol->serial;
    c->nofit_tf = r->tf->serial;
    c->nofit_axis = ka;
    c->nofit_ss = f->supersample;
    c->nofit_box = *box;
    return 0;
}

typedef struct {
    const spsw_volume_t *v;
    const sw_slab_t *S;
    int s0, s1;
    unsigned char *buf;
    spsw_volume_t cv;
} sw_window_t;

static void window_thread(void *arg, int t, int nt)
{
    sw_window_t *w = arg;
    const int nj = w->v->dims[w->S->ja];
    spsw_volume_t cv;
    chunk_copy(w->v, w->S->ia, w->S->ja, w->S->axis, w->s0, w->s1, w->buf, &cv, (int)((long)nj * t / nt),
               (int)((long)nj * (t + 1) / nt));
    if (t == 0) w->cv = cv;
}

/* Slices [s0, s1] of v copied in slice order into the cache's window (the
 * renderer's threads share the rows); *cv: the copy as a volume. */
static int window_copy(spsw_renderer_t *r, const spsw_volume_t *v, const sw_slab_t *S, int s0, int s1,
                       spsw_volume_t *cv)
{
    sw_window_t w = {.v = v, .S = S, .s0 = s0, .s1 = s1};
    w.buf = buf_need(&r->alloc, &r->sw->win, chunk_bytes(v, S, s0, s1));
    if (!w.buf) return SPSW_ENOMEM;
    int nt = r->threads;
    if (nt > v->dims[S->ja]) nt = v->dims[S->ja];
    spsw__renderer_run(r, nt > 0 ? nt : 1, window_thread, &w);
    *cv = w.cv;
    return SPSW_OK;
}

/* Slab mode: preprocess and render a few slices at a time, front to back;
 * slabs whose pixels are all opaque already are skipped. */
static int render_by_slabs(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                           const spsw_box_t *box, const spsw_rect_t *fp, const sw_cls_t *C, int *skip,
                           spsw_plane_t *out)
{
    spsw__swcache_t *c = r->sw;
    c->slabbed++;
    if (!c->work) {
        c->work = spsw__calloc(&r->alloc, 1, sizeof *c->work);
        if (!c->work) return SPSW_ENOMEM;
    }
    const int ka = f->axis;
    const int slab = r->threads * 2 > 4 ? r->threads * 2 : 4;
    int kb0, kb1;
    box_layers(box->lo[ka], box->hi[ka], f->domain[ka], f->supersample, &kb0, &kb1);
    const int nsl = kb1 - kb0;
    long opaque = 0;
    const long fp_px = (long)fp->w * fp->h;
    int wn = -1, wlo = 0, whi = -1; /* the window: slices per copy (0: none), slices [wlo, whi] */
    spsw_volume_t wv;
    for (int n0 = 0; n0 < nsl; n0 += slab) {
        const int n1 = n0 + slab < nsl ? n0 + slab : nsl;
        const int k0 = f->kstep > 0 ? kb0 + n0 : kb1 - n1, k1 = f->kstep > 0 ? kb0 + n1 : kb1 - n0;
        if (skip && n0 > 0 && slab_hidden(f, box, k0, k1, out, skip)) {
            c->slabs_skipped++;
            continue;
        }
        sw_slab_t *W = c->work;
        if (slab_setup(&r->alloc, W, f, box, k0, k1, r->threads, vol->dtype) < 0) {
            spsw__renderer_error(r, "out of memory for a slab of slices");
            return SPSW_ENOMEM;
        }
        if (wn < 0) wn = chunk_n(vol, W, 64); /* a cache line per run */
        /* a slab's few layers would read each cache line of a contiguous
         * principal axis for a few bytes: the slabs read a copy of a
         * window of slices in slice order, made when a slab leaves it */
        const spsw_volume_t *src = vol;
        if (wn) {
            int s0, s1;
            chunk_slices(vol, W, k0, k1, &s0, &s1);
            if (s0 < wlo || s1 > whi) {
                const int lk = vol->offset[ka], hk = lk + vol->dims[ka] - 1;
                const int n = wn > s1 - s0 + 1 ? wn : s1 - s0 + 1;
                wlo = f->kstep > 0 ? s0 : s1 - n + 1;
                if (wlo < lk) wlo = lk;
                whi = wlo + n - 1 > hk ? hk : wlo + n - 1;
                if (window_copy(r, vol, W, wlo, whi, &wv) < 0) {
                    spsw__renderer_error(r, "out of memory for a window of slices");
                    return SPSW_ENOMEM;
                }
            }
            src = &wv;
        }
        /* hidden cells are worth looking for once a quarter of the footprint is opaque */
        int rc = slab_build(r, W, src, f, C, SIZE_MAX, skip && 4 * opaque >= fp_px ? skip : NULL, out);
        if (rc < 0) {
            spsw__renderer_error(r, "out of memory while preprocessing a slab");
            return rc;
        }
        opaque += slab_render(r, W, f, out, C, skip, n0 == 0);
    }
    return SPSW_OK;
}

static void clear_rows(void *arg, int t, int nt)
{
    spsw_plane_t *p = arg;
    const int y0 = (int)((long long)p->h * t / nt), y1 = (int)((long long)p->h * (t + 1) / nt);
    for (int y = y0; y < y1; y++) memset(p->rgba + (size_t)y * p->stride, 0, 4 * sizeof(float) * (size_t)p->w);
}

/* spsw_plane_clear on the renderer's threads when the plane is large. */
static void plane_clear(spsw_renderer_t *r, spsw_plane_t *p)
{
    const size_t bytes = (size_t)p->h * (size_t)p->w * 4 * sizeof(float);
    if (r->threads > 1 && bytes >= ((size_t)1 << 20)) spsw__renderer_run(r, r->threads, clear_rows, p);
    else spsw_plane_clear(p);
}

SPSW_API int spsw_render_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                             const spsw_box_t *whole, spsw_plane_t *out)
{
    spsw_rect_t fp;
    int rc = spsw__check_render(r, vol, f, whole, out, 0, &fp);
    if (rc < 0) return rc;
    plane_clear(r, out);
    spsw_box_t cropped; /* the box's part inside the crop: what it renders */
    if (!spsw__crop_box(r, whole, &cropped)) return SPSW_OK;
    const spsw_box_t *box = &cropped;
    if (r->has_crop && spsw_box_footprint(f, box, &fp) < 0) return SPSW_OK;
    if (fp.w == 0) return SPSW_OK;
    if (r->mode != SPSW_MODE_COMPOSITE) return spsw__project_box(r, vol, f, box, out);
    spsw__swcache_t *c = r->sw;
    sw_cls_t C;
    rc = frame_classify(r, f, &C);
    if (rc < 0) return rc;
    int *skip = NULL;
    if (r->ert < 1.0f) {
        skip = buf_need(&r->alloc, &c->skip, sizeof(int) * ((size_t)out->w + 1) * (size_t)out->h);
        if (!skip) {
            spsw__renderer_error(r, "out of memory for %d x %d opaque-pixel links", out->w + 1, out->h);
            return SPSW_ENOMEM;
        }
    }
    const int ka = f->axis;
    c->tick++;
    for (int i = 0; i < c->n; i++) /* a kept entry? */
        if (key_match(c->e[i], vol, r->tf, box, ka, f->supersample)) {
            c->e[i]->last_use = c->tick;
            c->hits++;
            slab_render(r, c->e[i], f, out, &C, skip, 1);
            return SPSW_OK;
        }
    if (vol->dtype == SPSW_U8 && f->supersample == 1) u8_table(c, r->tf, &C); /* layers: not integers */
    /* The first frame of a key goes by slabs (front to back, and slabs whose
     * pixels are all opaque are never preprocessed): a simulation that renders
     * each step once pays only for what its frame needs.  A second frame of
     * the same key builds the box and keeps it. */
    const int seen = seen_before(c, vol, r->tf, box, ka);
    const int known_nofit = c->nofit_vol == vol->serial && c->nofit_tf == r->tf->serial &&
                            c->nofit_axis == ka && c->nofit_ss == f->supersample &&
                            !memcmp(&c->nofit_box, box, sizeof *box);
    if (r->cache_limit > 0 && !known_nofit && seen) {
        rc = build_and_render(r, vol, f, box, &C, skip, out);
        if (rc != 0) return rc < 0 ? rc : SPSW_OK;
    }
    return render_by_slabs(r, vol, f, box, &fp, &C, skip, out);
}

int spsw__check_render(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                       const spsw_box_t *box, const spsw_plane_t *out, int raycast, spsw_rect_t *fp)
{
    const char *fn = raycast ? "spsw_raycast_box" : "spsw_render_box";
    if (!r) return SPSW_EINVAL;
    r->errmsg[0] = 0;
    if (!vol || !f || !box || !out || !fp) {
        spsw__renderer_error(r, "%s: NULL argument", fn);
        return SPSW_EINVAL;
    }
    if (!r->tf) {
        spsw__renderer_error(r, "%s: no transfer function set", fn);
        return SPSW_ESTATE;
    }
    int rc = raycast ? spsw_raycast_footprint(f, box, fp) : spsw_box_footprint(f, box, fp);
    if (rc < 0) {
        spsw__renderer_error(r, "box [%d,%d)x[%d,%d)x[%d,%d) is empty or outside the domain",
                             box->lo[0], box->hi[0], box->lo[1], box->hi[1], box->lo[2], box->hi[2]);
        return rc;
    }
    for (int d = 0; d < 3; d++)
        if (vol->domain[d] != f->domain[d]) {
            spsw__renderer_error(r, "volume domain %dx%dx%d differs from the view's %dx%dx%d",
                                 vol->domain[0], vol->domain[1], vol->domain[2], f->domain[0],
                                 f->domain[1], f->domain[2]);
            return SPSW_EINVAL;
        }
    if (!spsw__rect_valid(out->x, out->y, out->w, out->h) ||
        (out->w > 0 && out->h > 0 && (!out->rgba || out->stride < 4 * (size_t)out->w))) {
        spsw__renderer_error(r, "output plane has no pixels or a bad stride");
        return SPSW_EINVAL;
    }
    if (fp->w > 0 && !spsw__rect_contains(out->x, out->y, out->w, out->h, fp->x, fp->y, fp->w, fp->h)) {
        spsw__renderer_error(r, "output plane %dx%d+%d+%d does not contain the footprint %dx%d+%d+%d",
                             out->w, out->h, out->x, out->y, fp->w, fp->h, fp->x, fp->y);
        return SPSW_ERANGE;
    }
    spsw_box_t ghost;
    spsw_box_ghost(box, f->domain, &ghost);
    if (!spsw__volume_holds(vol, &ghost)) {
        spsw__renderer_error(r, "volume array [%d,%d)x[%d,%d)x[%d,%d) lacks the box's ghost range "
                             "[%d,%d)x[%d,%d)x[%d,%d)", vol->offset[0], vol->offset[0] + vol->dims[0],
                             vol->offset[1], vol->offset[1] + vol->dims[1], vol->offset[2],
                             vol->offset[2] + vol->dims[2], ghost.lo[0], ghost.hi[0], ghost.lo[1],
                             ghost.hi[1], ghost.lo[2], ghost.hi[2]);
        return SPSW_ERANGE;
    }
    return SPSW_OK;
}
