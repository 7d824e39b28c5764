/* The projection render modes (maximum / minimum intensity and average
 * projection): shear-warp of one box into (value, samples) pixels of the
 * global base plane, the renderer's mode, and the finishing lookup through
 * the transfer function.  The ray caster's projection march is in
 * raycast.c; the merges in composite.c.
 *
 * Sampling is the composite kernel's: slice k's sample for base-plane pixel
 * (u, v) is the bilinear interpolation at ((u - tu) / s, (v - tv) / s) of
 * the slice's voxels, and a box owns the samples of its slices
 * [lo_k, hi_k) at the pixels spsw__owned_pixels gives it — so every sample
 * of the volume is taken by exactly one box, at the same place, whatever
 * the partition.  No preprocessing is cached: a projection has to read
 * every voxel of the box once per frame anyway (no value can be skipped
 * without knowing the others), and a slice is read row by row.
 */
#include <math.h>
#include <string.h>
#include <strings.h>

#include "internal.h"

#define PJ_CHUNK 16 /* base-plane rows per unit of work */

SPSW_API int spsw_renderer_set_mode(spsw_renderer_t *r, spsw_mode_t mode)
{
    if (!r) return SPSW_EINVAL;
    if ((int)mode < 0 || (int)mode >= SPSW_MODE_COUNT) {
        spsw__renderer_error(r, "unknown render mode %d", (int)mode);
        return SPSW_EINVAL;
    }
    r->mode = mode;
    return SPSW_OK;
}

SPSW_API spsw_mode_t spsw_renderer_get_mode(const spsw_renderer_t *r)
{
    return r ? r->mode : SPSW_MODE_COMPOSITE;
}

SPSW_API const char *spsw_mode_name(spsw_mode_t mode)
{
    switch (mode) {
    case SPSW_MODE_COMPOSITE: return "composite";
    case SPSW_MODE_MIP: return "mip";
    case SPSW_MODE_MINIP: return "minip";
    case SPSW_MODE_AVERAGE: return "average";
    }
    return "unknown";
}

SPSW_API int spsw_mode_parse(const char *name, spsw_mode_t *out)
{
    static const struct { const char *name; spsw_mode_t m; } names[] = {
        {"composite", SPSW_MODE_COMPOSITE}, {"mip", SPSW_MODE_MIP}, {"max", SPSW_MODE_MIP},
        {"minip", SPSW_MODE_MINIP}, {"min", SPSW_MODE_MINIP}, {"average", SPSW_MODE_AVERAGE},
        {"mean", SPSW_MODE_AVERAGE},
    };
    if (!name || !out) return SPSW_EINVAL;
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (strcasecmp(name, names[i].name) == 0) {
            *out = names[i].m;
            return SPSW_OK;
        }
    return SPSW_EINVAL;
}

/* Add sample value val to pixel px = (value, samples). */
static inline void take(float *px, float val, spsw_mode_t mode)
{
    if (!(val >= -FLT_MAX && val <= FLT_MAX)) return; /* NaN or infinite: left out */
    if (mode == SPSW_MODE_AVERAGE) px[0] += val;
    else if (!(px[1] > 0.0f) || (mode == SPSW_MODE_MIP ? val > px[0] : val < px[0])) px[0] = val;
    px[1] += 1.0f;
}

void spsw__project_sample(float *px, float val, spsw_mode_t mode)
{
    take(px, val, mode);
}

typedef struct {
    const spsw_volume_t *v;
    const spsw_factor_t *f;
    const spsw_box_t *box;
    spsw_plane_t *out;
    spsw_mode_t mode;
    int ci0, ci1, cj0, cj1;  /* cells along i and j (as the composite kernel clamps them) */
    spsw__clip_t clip;
} pj_job_t;

/* Slice k's samples on base-plane row v, pixels [pa, pb). */
static void project_row(const pj_job_t *J, int k, double s, double tu, double tv, int pa, int pb, int v)
{
    const spsw_volume_t *vol = J->v;
    const spsw_factor_t *f = J->f;
    const int ia = f->iaxis, ja = f->jaxis, ka = f->axis;
    const double inv_s = 1.0 / s;
    const double y = (v - tv) * inv_s;
    if (J->clip.n && !spsw__clip_row(&J->clip, ia, ja, ka, tu, inv_s, y, k, &pa, &pb)) return;
    int j = (int)y;
    if (j < J->cj0) j = J->cj0;
    if (j > J->cj1) j = J->cj1;
    const float fy = (float)(y - j);
    const ptrdiff_t si = vol->strides[ia];
    const unsigned char *r0 = vol->data + (ptrdiff_t)(k - vol->offset[ka]) * vol->strides[ka] +
                              (ptrdiff_t)(j - vol->offset[ja]) * vol->strides[ja] -
                              (ptrdiff_t)vol->offset[ia] * si;
    const unsigned char *r1 = r0 + vol->strides[ja];
    const spsw_dtype_t dt = vol->dtype;
    float *px = J->out->rgba + (size_t)(v - J->out->y) * J->out->stride + 4 * (size_t)(pa - J->out->x);
    for (int u = pa; u < pb; u++, px += 4) {
        const double x = (u - tu) * inv_s;
        int i = (int)x;
        if (i < J->ci0) i = J->ci0;
        if (i > J->ci1) i = J->ci1;
        const float fx = (float)(x - i);
        const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
        const ptrdiff_t o = (ptrdiff_t)i * si;
        const float val = w00 * spsw__load(dt, r0 + o) + w10 * spsw__load(dt, r0 + o + si) +
                          w01 * spsw__load(dt, r1 + o) + w11 * spsw__load(dt, r1 + o + si);
        take(px, val, J->mode);
    }
}

/* Share t of nt: chunks t, t + nt, ... of the plane's rows, every slice of
 * the box front to back (the order matters only to the float sums). */
static void project_thread(void *arg, int t, int nt)
{
    const pj_job_t *J = arg;
    const spsw_factor_t *f = J->f;
    const spsw_box_t *b = J->box;
    const spsw_plane_t *out = J->out;
    const int ia = f->iaxis, ja = f->jaxis, ka = f->axis;
    const int nchunks = (out->h + PJ_CHUNK - 1) / PJ_CHUNK;
    for (int n = 0; n < b->hi[ka] - b->lo[ka]; n++) {
        const int k = f->kstep > 0 ? b->lo[ka] + n : b->hi[ka] - 1 - n;
        double s, tu, tv;
        int pa, pb, qa, qb;
        spsw_factor_slice(f, k, &s, &tu, &tv);
        spsw__owned_pixels(b->lo[ia], b->hi[ia], f->domain[ia], s, tu, f->width, &pa, &pb);
        spsw__owned_pixels(b->lo[ja], b->hi[ja], f->domain[ja], s, tv, f->height, &qa, &qb);
        if (pa < out->x) pa = out->x;
        if (pb > out->x + out->w) pb = out->x + out->w;
        if (qa < out->y) qa = out->y;
        if (qb > out->y + out->h) qb = out->y + out->h;
        if (pb <= pa || qb <= qa) continue;
        for (int ch = t; ch < nchunks; ch += nt) {
            const int vb0 = out->y + ch * PJ_CHUNK, vb1 = vb0 + PJ_CHUNK;
            const int v0 = qa < vb0 ? vb0 : qa, v1 = qb > vb1 ? vb1 : qb;
            for (int v = v0; v < v1; v++) project_row(J, k, s, tu, tv, pa, pb, v);
        }
    }
}

int spsw__project_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                      const spsw_box_t *box, spsw_plane_t *out)
{
    pj_job_t J;
    memset(&J, 0, sizeof J);
    J.v = vol;
    J.f = f;
    J.box = box;
    J.out = out;
    J.mode = r->mode;
    spsw__clip_prepare(r, f, &J.clip);
    /* the composite kernel's cells */
    spsw__cell_range(box->lo[f->iaxis], box->hi[f->iaxis], f->domain[f->iaxis], &J.ci0, &J.ci1);
    spsw__cell_range(box->lo[f->jaxis], box->hi[f->jaxis], f->domain[f->jaxis], &J.cj0, &J.cj1);
    int nt = r->threads;
    const int nchunks = (out->h + PJ_CHUNK - 1) / PJ_CHUNK;
    if (nt > nchunks) nt = nchunks;
    if (nt < 1) nt = 1;
    spsw__renderer_run(r, nt, project_thread, &J);
    return SPSW_OK;
}

SPSW_API int spsw_plane_project_finish(spsw_plane_t *p, spsw_mode_t mode, const spsw_tf_t *tf)
{
    if (!p || !tf || (int)mode < 0 || (int)mode >= SPSW_MODE_COUNT) return SPSW_EINVAL;
    if (p->w < 0 || p->h < 0 || (p->w > 0 && p->h > 0 && (!p->rgba || p->stride < 4 * (size_t)p->w)))
        return SPSW_EINVAL;
    if (mode == SPSW_MODE_COMPOSITE) return SPSW_OK;
    const int last = tf->entries - 1;
    const double scale = last / (tf->vmax - tf->vmin);
    for (int y = 0; y < p->h; y++) {
        float *px = p->rgba + (size_t)y * p->stride;
        for (int x = 0; x < p->w; x++, px += 4) {
            const float n = px[1];
            if (!(n > 0.0f)) {
                px[0] = px[1] = px[2] = px[3] = 0.0f;
                continue;
            }
            const double val = mode == SPSW_MODE_AVERAGE ? (double)px[0] / n : (double)px[0];
            const double fi = (val - tf->vmin) * scale;
            int i;
            float fr;
            if (!(fi > 0.0)) { i = 0; fr = 0.0f; }
            else if (fi >= last) { i = last - 1; fr = 1.0f; }
            else { i = (int)fi; fr = (float)(fi - i); if (i >= last) { i = last - 1; fr = 1.0f; } }
            const float *t0 = tf->table + 4 * (size_t)i, *t1 = t0 + 4;
            float a = t0[3] + fr * (t1[3] - t0[3]);
            if (a < 0.0f) a = 0.0f;
            if (a > 1.0f) a = 1.0f;
            px[0] = (t0[0] + fr * (t1[0] - t0[0])) * a;
            px[1] = (t0[1] + fr * (t1[1] - t0[1])) * a;
            px[2] = (t0[2] + fr * (t1[2] - t0[2])) * a;
            px[3] = a;
        }
    }
    return SPSW_OK;
}
