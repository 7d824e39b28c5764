/* Cross-file internals of the spsw core.  Not installed; symbols spsw__*. */
#ifndef SPSW_INTERNAL_H
#define SPSW_INTERNAL_H

#include <float.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include "spsw.h"
#include "../common/common.h"

#define SPSW__ERRMSG_LEN 256

struct spsw_volume {
    spsw_allocator_t alloc;
    spsw_dtype_t dtype;
    int dims[3], offset[3], domain[3];
    ptrdiff_t strides[3];
    const unsigned char *data;
    void *owned;           /* non-NULL when the volume owns its data */
    double spacing[3];
    unsigned long long serial; /* new for every data generation (create, set_data, touch) */
};

/* One scalar of a dtype at p, as float (f64, and i32/u32 beyond 2^24, are
 * rounded to the nearest float: the renderers compute in float32).  The
 * first three tests are the ones the kernels had before the other dtypes,
 * in the same order, so u8/u16/f32 loads cost what they did. */
static inline float spsw__load(spsw_dtype_t dt, const unsigned char *p)
{
    if (dt == SPSW_U8) return (float)*p;
    if (dt == SPSW_U16) { uint16_t s; memcpy(&s, p, 2); return (float)s; }
    if (dt == SPSW_F32) { float f; memcpy(&f, p, 4); return f; }
    switch (dt) {
    case SPSW_I16: { int16_t s; memcpy(&s, p, 2); return (float)s; }
    case SPSW_F64: { double d; memcpy(&d, p, 8); return (float)d; }
    case SPSW_I8: return (float)(int8_t)*p;
    case SPSW_I32: { int32_t s; memcpy(&s, p, 4); return (float)s; }
    case SPSW_U32: { uint32_t s; memcpy(&s, p, 4); return (float)s; }
    default: return 0.0f; /* no other dtype reaches a volume */
    }
}

/* One scalar of a dtype at p, exactly, as double (range scans). */
static inline double spsw__load_d(spsw_dtype_t dt, const unsigned char *p)
{
    switch (dt) {
    case SPSW_F64: { double d; memcpy(&d, p, 8); return d; }
    case SPSW_I32: { int32_t s; memcpy(&s, p, 4); return s; }
    case SPSW_U32: { uint32_t s; memcpy(&s, p, 4); return s; }
    default: return spsw__load(dt, p);
    }
}

/* Scalar at array-local index (no bounds checks). */
static inline float spsw__voxel(const spsw_volume_t *v, int x, int y, int z)
{
    const unsigned char *p = v->data + (ptrdiff_t)x * v->strides[0] + (ptrdiff_t)y * v->strides[1] +
                             (ptrdiff_t)z * v->strides[2];
    return spsw__load(v->dtype, p);
}

/* Does the volume's array hold the global region [lo, hi)? */
int spsw__volume_holds(const spsw_volume_t *v, const spsw_box_t *region);

struct spsw_tf {
    spsw_allocator_t alloc;
    int entries;
    double vmin, vmax;
    double g_lo, g_hi;
    float *table;          /* entries * 4: r, g, b, a */
    int *nz_prefix;        /* entries + 1: count of entries with opacity > 0 before each index */
    unsigned long long serial; /* new for every change of the table or the ramp */
};

/* Recount tf->nz_prefix and give the transfer function a new serial. */
void spsw__tf_changed(spsw_tf_t *tf);

/* Unique, never reused serial numbers (cache keys). */
unsigned long long spsw__next_serial(void);

/* Worker threads owned by a renderer (pool.c). */
#define SPSW__MAX_THREADS SPSW_MAX_THREADS
typedef struct spsw__pool spsw__pool_t;
int spsw__pool_create(spsw__pool_t **out, int nthreads, const spsw_allocator_t *alloc);
void spsw__pool_destroy(spsw__pool_t *p);
int spsw__pool_size(const spsw__pool_t *p);
/* fn(arg, t, n) for t = 0..n-1, n <= nt (fewer when workers could not be
 * started); share 0 runs on the calling thread.  Results must not depend on n. */
void spsw__pool_run(spsw__pool_t *p, int nt, void (*fn)(void *arg, int t, int nt), void *arg);
int spsw__cpu_count(void);

/* Classification and shading shared by shear-warp and ray casting. */
typedef struct spsw__classify {
    const float *table;    /* rgba */
    const float *atab;     /* opacity per entry: table + 3 (stride 4) or a corrected copy (stride 1) */
    int astride;
    int entries;
    float lead_thresh;     /* values below this classify to exactly zero opacity (-inf: none) */
    float vmin, scale;     /* index = (value - vmin) * scale */
    int grad_ramp;         /* modulate opacity by gradient magnitude */
    int folded;            /* atab holds opacities corrected for the exponent fold_e */
    float fold_e;
    float g_lo, g_inv;
    int shade;
    float ka, kd, ks, shininess;
    int n_lights;
    float L[SPSW_MAX_LIGHTS][3];   /* unit, world space, towards the light */
    float Hv[SPSW_MAX_LIGHTS][3];  /* unit half vectors, world space */
    float Lc[SPSW_MAX_LIGHTS][3];
    float inv_spacing[3];  /* index-space gradient -> world-space gradient */
    float ert;             /* early ray termination threshold (>= 1: off) */
} spsw__classify_t;

/* Prepare classification for a factorised view.  0 or negative status. */
int spsw__classify_init(spsw__classify_t *c, const spsw_tf_t *tf, const spsw_shading_t *sh,
                        const spsw_factor_t *f, float ert);

/* Sample classification in two steps so that transparent samples cost only
 * a table lookup: spsw__tf_alpha() looks the scalar up (returns the table
 * opacity, 0 = nothing to add, and the lookup position), spsw__shade()
 * finishes with the index-space gradient g (data units per voxel) and the
 * opacity exponent e (sample distance / unit), writing premultiplied rgba
 * and returning the corrected opacity. */
typedef struct { int i; float fr; } spsw__tfpos_t;
/* Tables for spsw__shade (NULL: powf, expm1f and log1pf per sample). */
typedef struct spsw__luts {
    const float *pow_tab;  /* h^shininess for h in [0, 1]: SPSW__POW_N + 2 entries */
    const float *log_tab;  /* log(1 - a) for a in [0, 1]: SPSW__LOG_N + 2 */
    const float *corr_tab; /* 1 - (1 - a)^fold_e: SPSW__CORR_N + 2, or NULL */
    float gb2;             /* squared |g| at or below which the ramp gives 0 (< 0: none) */
} spsw__luts_t;
static inline float spsw__tf_alpha(const spsw__classify_t *c, float value, spsw__tfpos_t *pos);
static inline float spsw__shade(const spsw__classify_t *c, const spsw__tfpos_t *pos, float a,
                                const float g[3], float e, float out[4], const spsw__luts_t *lut);

/* When every sample of a call lies the same world distance e from the
 * next (parallel shear-warp; ray casting with isotropic spacing), fold the
 * opacity correction into a copy of the table: *buf (free it with
 * spsw__free) becomes c's opacity table and the exponent to pass per sample
 * is 1.  With a gradient ramp, spsw__shade corrects exactly the samples whose
 * opacity the ramp scales down (0 < m < 1) from the raw table. */
int spsw__classify_fold(spsw__classify_t *c, const spsw_tf_t *tf, double e,
                        const spsw_allocator_t *alloc, float **buf);
/* The same into a caller's buffer of tf->entries floats. */
void spsw__classify_fold_into(spsw__classify_t *c, const spsw_tf_t *tf, double e, float *buf);

/* The checks shared by spsw_render_box and spsw_raycast_box (raycast != 0):
 * arguments, a transfer function, the box's footprint (returned in fp: base
 * plane or screen), the volume fits the view's domain and holds the box's
 * ghost range, out is a valid plane containing fp.  Resets and sets the
 * renderer's message. */
int spsw__check_render(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                       const spsw_box_t *box, const spsw_plane_t *out, int raycast, spsw_rect_t *fp);

struct spsw_partition {
    spsw_allocator_t alloc;
    int domain[3];
    int n;                 /* boxes */
    int n_nodes;
    spsw_box_t *boxes;
    spsw_kdnode_t *nodes;
};

typedef struct spsw__swcache spsw__swcache_t; /* shearwarp.c */
/* Samples the shear-warp kernel classifies at once: 8 (the default: AVX2's
 * sample8 where the CPU has it, else as 4), 4 (SSE2: sample4) or 1 (the
 * scalar sample(), which exact mode always takes).  All give bit-identical
 * planes; a knob for tests, not an option. */
extern int spsw__sw_lanes;
/* The CPU warp's perspective rows by intervals (1, the default: the drawn
 * pixels and those at silhouette weight 1 found per row) or pixel by pixel
 * (0).  Bit-identical; a knob for tests. */
extern int spsw__warp_spans;

#define SPSW__POW_N 2048  /* specular power table: h in [0, 1] */
#define SPSW__LOG_N 4096  /* log(1 - a) table: a in [0, 1] */
#define SPSW__CORR_N 1024 /* 1 - (1 - a)^e for the view's e (parallel, gradient ramp) */

struct spsw_renderer {
    spsw_allocator_t alloc;
    const spsw_tf_t *tf;
    spsw_shading_t shading;
    float ert;
    int threads;           /* shares of a parallel section */
    int exact;             /* per-sample powf/expm1f/log1pf instead of tables */
    spsw_mode_t mode;      /* composite or a projection (project.c) */
    int has_crop;          /* crop box and clip planes (clip.c) */
    spsw_box_t crop;
    int nclip;
    double clip[SPSW_MAX_CLIP_PLANES][4];
    size_t cache_limit;    /* bytes of preprocessed boxes kept (0: none kept) */
    spsw__pool_t *pool;    /* threads - 1 workers, started when threads > 1 */
    spsw__swcache_t *sw;   /* shear-warp caches and scratch */
    void *scratch;         /* spsw_render_image's planes, reused */
    float pow_shininess;   /* what pow_tab holds (NAN: nothing) */
    float pow_tab[SPSW__POW_N + 2];
    float log_tab[SPSW__LOG_N + 2];
    float corr_e;          /* what corr_tab holds (NAN: nothing) */
    float corr_tab[SPSW__CORR_N + 2];
    char errmsg[SPSW__ERRMSG_LEN];
};

/* spsw_warp_cpu on the renderer's threads (r NULL: the calling thread). */
int spsw__warp(spsw_renderer_t *r, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
               uint8_t *rgba8, int width, int height, size_t stride);
/* The cells [*c0, *c1] a box [lo, hi) along an axis of n voxels samples
 * from (cell i: voxels i, i + 1); the domain's last sample, at n - 1, lies
 * in cell n - 2 at fraction 1.  The same clamp in every kernel keeps a
 * sample's cell independent of the box that takes it. */
static inline void spsw__cell_range(int lo, int hi, int n, int *c0, int *c1)
{
    *c0 = lo < n - 2 ? lo : n - 2;
    *c1 = hi - 1 < n - 2 ? hi - 1 : n - 2;
    if (*c1 < *c0) *c1 = *c0;
}

/* Projection modes (project.c): shear-warp of a box into (value, samples)
 * pixels (out cleared, footprint non-empty, arguments checked), and one
 * sample added to such a pixel (NaN and infinities left out). */
int spsw__project_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                      const spsw_box_t *box, spsw_plane_t *out);
void spsw__project_sample(float *px, float val, spsw_mode_t mode);
/* Clip planes of a frame in index space (clip.c): a sample at global index
 * position p is kept when c[i] . p + e[i] >= 0 for every plane i. */
typedef struct {
    int n;
    double c[SPSW_MAX_CLIP_PLANES][3], e[SPSW_MAX_CLIP_PLANES];
} spsw__clip_t;
void spsw__clip_prepare(const spsw_renderer_t *r, const spsw_factor_t *f, spsw__clip_t *c);
/* Narrow a row's pixels [*pa, *pb) of slice k (row coordinate y, pixel
 * u at i coordinate (u - tu) * inv_s) to the kept ones; 0 when none are. */
int spsw__clip_row(const spsw__clip_t *c, int ia, int ja, int ka, double tu, double inv_s, double y, double z,
                   int *pa, int *pb);
static inline int spsw__clip_keep(const spsw__clip_t *c, const double p[3])
{
    for (int i = 0; i < c->n; i++)
        if (!(c->c[i][0] * p[0] + c->c[i][1] * p[1] + c->c[i][2] * p[2] + c->e[i] >= 0)) return 0;
    return 1;
}
/* *out = box ∩ the renderer's crop; 0 when that is empty. */
int spsw__crop_box(const spsw_renderer_t *r, const spsw_box_t *box, spsw_box_t *out);
/* n pixels of s merged into d by the mode's rule (composite.c). */
void spsw__merge_run(float *d, const float *s, int n, int src_in_front, spsw_mode_t mode);
/* The composite merge of n pixels stored as little-endian f32 at p (any
 * alignment) into d; 0 when this build cannot (the caller copies first). */
int spsw__merge_bytes(float *d, const uint8_t *p, int n, int src_in_front);
/* Release what spsw_render_image keeps in the renderer. */
void spsw__renderer_free_scratch(spsw_renderer_t *r);

/* Run fn on the renderer's threads (see spsw__pool_run). */
void spsw__renderer_run(spsw_renderer_t *r, int nt, void (*fn)(void *arg, int t, int nt), void *arg);

void spsw__renderer_error(spsw_renderer_t *r, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));

/* Base-plane pixel range of a box's owned samples along one in-slice axis
 * for a slice with the given scale and translation: [*p0, *p1). */
void spsw__owned_pixels(int lo, int hi, int n, double s, double t, int limit, int *p0, int *p1);
/* Scale and translation on the base plane of the slice or supersampling
 * layer at index position z along the principal axis (camera.c). */
void spsw__slice_xform(const spsw_factor_t *f, double z, double *s, double *tu, double *tv);

/* The camera's projection, written once (camera.c): eye space to
 * normalised screen [-1, 1]^2 is x = fl * e0 / (aspect * -e2), y = fl * e1 /
 * -e2 in perspective (fl = 1 / tan(fov / 2)), x = e0 / hw, y = e1 / hh in
 * parallel (hh = ortho_height / 2, hw = hh * width / height). */
typedef struct {
    int persp;
    double fl, aspect, hh, hw;
} spsw__proj_t;
void spsw__camera_proj(const spsw_camera_t *cam, spsw__proj_t *p);
/* Radius of the sphere around the domain's voxel centres, world units
 * (spacing NULL = 1): what the orbits and named views frame. */
double spsw__bounding_radius(const int domain[3], const double sp[3]);

/* Matrix helpers (row-major 4x4). */
void spsw__mat4_mul(const double a[16], const double b[16], double out[16]);
int spsw__mat4_invert(const double m[16], double out[16]);
void spsw__mat4_apply(const double m[16], const double p[4], double out[4]);


/* ------------------------------------------------------------------ */
#include <math.h>
static inline float spsw__tf_alpha(const spsw__classify_t *c, float value, spsw__tfpos_t *pos)
{
    float fi = (value - c->vmin) * c->scale;
    const int last = c->entries - 1;
    int i;
    float fr;
    if (!(fi > 0.0f)) {
        i = 0; fr = 0.0f;
        if (!(value >= -FLT_MAX)) { pos->i = 0; pos->fr = 0.0f; return 0.0f; } /* NaN, -inf: transparent */
    } else if (fi >= (float)last) {
        i = last - 1; fr = 1.0f;
        if (value > FLT_MAX) { pos->i = i; pos->fr = fr; return 0.0f; } /* +inf: transparent */
    }
    else { i = (int)fi; fr = fi - (float)i; if (i >= last) { i = last - 1; fr = 1.0f; } }
    pos->i = i;
    pos->fr = fr;
    const float *a0 = c->atab + (ptrdiff_t)i * c->astride;
    return a0[0] + fr * (a0[c->astride] - a0[0]);
}

/* exp(x) for x <= 0, relative error about 2e-7: 2^n by the exponent bits,
 * 2^f for f in [-0.5, 0.5] by a degree-6 polynomial. */
static inline float spsw__exp_neg(float x)
{
    if (!(x > -87.0f)) return 0.0f;
    const float t = x * 1.44269504f;
    const int n = (int)(t - 0.5f); /* t <= 0: rounds to nearest */
    const float f = (t - (float)n) * 0.693147181f;
    const float p = 1.0f + f * (1.0f + f * (0.5f + f * (1.0f / 6 + f * (1.0f / 24 + f * (1.0f / 120 + f * (1.0f / 720))))));
    union { float f; int32_t i; } sc;
    sc.i = (n + 127) << 23;
    return p * sc.f;
}

/* Linear interpolation in a table of n + 1 samples of [0, 1] (and a copy of
 * the last behind it); x in [0, 1]. */
static inline float spsw__lerp01(const float *t, int n, float x)
{
    const float fx = x * (float)n;
    const int i = (int)fx;
    if (i >= n) return t[n];
    return t[i] + (fx - (float)i) * (t[i + 1] - t[i]);
}

/* 1 - (1 - a)^e: log(1 - a) from the table (exactly near a = 1), then exp. */
static inline float spsw__corr_alpha(const float *lt, float a, float e)
{
    if (a >= 1.0f) return 1.0f;
    const float fa = a * (float)SPSW__LOG_N;
    const int i = (int)fa;
    float L;
    if (i >= SPSW__LOG_N - 1) L = log1pf(-a);
    else L = lt[i] + (fa - (float)i) * (lt[i + 1] - lt[i]);
    return 1.0f - spsw__exp_neg(e * L);
}

static inline float spsw__shade(const spsw__classify_t *c, const spsw__tfpos_t *pos, float a,
                                const float g[3], float e, float out[4], const spsw__luts_t *lut)
{
    const float *t0 = c->table + 4 * pos->i, *t1 = t0 + 4;
    const float fr = pos->fr;
    const float gw0 = g[0] * c->inv_spacing[0], gw1 = g[1] * c->inv_spacing[1], gw2 = g[2] * c->inv_spacing[2];
    const float gm2 = gw0 * gw0 + gw1 * gw1 + gw2 * gw2;
    if (lut && c->grad_ramp && !(gm2 > lut->gb2)) return 0.0f; /* |g| <= g_lo: m <= 0, no sqrt */
    const float gm = sqrtf(gm2);
    if (c->grad_ramp) {
        float m = (gm - c->g_lo) * c->g_inv;
        if (!(m > 0.0f)) return 0.0f;
        if (m < 1.0f) {
            if (c->folded) {
                /* the folded table corrected a, not a * m: correct here */
                a = t0[3] + fr * (t1[3] - t0[3]);
                e = c->fold_e;
            }
            a *= m;
        } /* m >= 1: a as looked up (corrected already when folded) */
        if (a <= 0.0f) return 0.0f;
    }
    if (a > 1.0f) a = 1.0f;
    /* opacity correction for the sample distance: 1 - (1 - a)^e */
    if (e != 1.0f) {
        if (!lut) a = (a >= 1.0f) ? 1.0f : -expm1f(e * log1pf(-a));
        else if (lut->corr_tab && e == c->fold_e) a = spsw__lerp01(lut->corr_tab, SPSW__CORR_N, a);
        else a = spsw__corr_alpha(lut->log_tab, a, e);
    }
    float r = t0[0] + fr * (t1[0] - t0[0]);
    float gg = t0[1] + fr * (t1[1] - t0[1]);
    float b = t0[2] + fr * (t1[2] - t0[2]);
    if (c->shade) {
        float cr = c->ka, cg = c->ka, cb = c->ka, sr = 0.0f, sg = 0.0f, sb = 0.0f;
        /* an infinite or NaN gradient (next to a non-finite voxel) has no
         * direction: ambient only, as for a zero gradient */
        if (gm > 1e-6f && gm <= FLT_MAX) {
            const float inv = 1.0f / gm;
            const float n0 = gw0 * inv, n1 = gw1 * inv, n2 = gw2 * inv;
            for (int l = 0; l < c->n_lights; l++) {
                const float d = fabsf(n0 * c->L[l][0] + n1 * c->L[l][1] + n2 * c->L[l][2]);
                const float h = fabsf(n0 * c->Hv[l][0] + n1 * c->Hv[l][1] + n2 * c->Hv[l][2]);
                float sp = 0.0f;
                if (c->ks > 0.0f)
                    sp = (lut ? spsw__lerp01(lut->pow_tab, SPSW__POW_N, h) : powf(h, c->shininess)) * c->ks;
                cr += c->kd * d * c->Lc[l][0]; cg += c->kd * d * c->Lc[l][1]; cb += c->kd * d * c->Lc[l][2];
                sr += sp * c->Lc[l][0]; sg += sp * c->Lc[l][1]; sb += sp * c->Lc[l][2];
            }
        }
        r = r * cr + sr; gg = gg * cg + sg; b = b * cb + sb;
        if (r > 1.0f) r = 1.0f;
        if (gg > 1.0f) gg = 1.0f;
        if (b > 1.0f) b = 1.0f;
    }
    out[0] = r * a; out[1] = gg * a; out[2] = b * a; out[3] = a;
    return a;
}

/* Rect geometry in 64-bit: spsw__rect_valid / spsw__rect_contains are in
 * lib/common/common.h (the net layer checks peers' rects with them too). */

#endif
