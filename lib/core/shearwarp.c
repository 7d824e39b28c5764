/* Shear-warp rendering of one box into its footprint of the global base
 * plane, and the renderer object. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

SPSW_API int spsw_renderer_create(spsw_renderer_t **out, const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    spsw_renderer_t *r = spsw__calloc(alloc, 1, sizeof *r);
    *out = r;
    if (!r) return SPSW_ENOMEM;
    spsw__alloc_copy(&r->alloc, alloc);
    spsw_shading_default(&r->shading);
    r->ert = 1.0f;
    r->threads = 1;
    return SPSW_OK;
}

SPSW_API void spsw_renderer_destroy(spsw_renderer_t *r)
{
    if (!r) return;
    spsw_allocator_t a = r->alloc;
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
    if (!r || n < 1 || n > 256) return SPSW_EINVAL;
    r->threads = n;
    return SPSW_OK;
}

SPSW_API const char *spsw_renderer_errmsg(const spsw_renderer_t *r)
{
    return r ? r->errmsg : "";
}

/* ---------------------------------------------------------------- kernel */
#define SW_CHUNK 16 /* footprint rows per unit of work */
typedef struct {
    const spsw_volume_t *v;
    const spsw_factor_t *f;
    const spsw_box_t *box;
    spsw_plane_t *out;
    spsw__classify_t cls;
    int need_grad;
    float e_const;         /* parallel: opacity exponent of every sample (1 when pre-corrected) */
    float gb2;             /* squared gradient-magnitude activity threshold (< 0: none) */
    float *atab;           /* pre-corrected opacity table (parallel, no gradient ramp) */
    size_t scratch_floats;
    int scratch_rows;
    float **scratch;       /* per thread */
} sw_job_t;

/* Cell index for a sample coordinate along an in-slice axis: clamped to the
 * box's cells and the domain's. */
static inline int cell_of(double x, int lo, int hi, int n)
{
    int c = (int)floor(x);
    if (c < lo) c = lo;
    if (c > hi - 1) c = hi - 1;
    if (c > n - 2) c = n - 2;
    if (c < 0) c = 0;
    return c;
}


/* Fill the per-slice table of (value, gx, gy, gz) for voxels [i0,i1]x[j0,j1]
 * of slice k, and per voxel row the span [lo, hi] of "active" voxels (value
 * at or above the transfer function's leading transparent range; lo > hi:
 * none).  A cell whose four corners are all inactive interpolates a value in
 * that range, so its sample has exactly zero opacity and is skipped.
 * Gradients (central differences in index space, indices clamped to the
 * domain and, defensively, to the array) are computed only where a sample
 * can use them. */
static void precompute(const sw_job_t *J, int k, int i0, int i1, int j0, int j1, float *tab,
                       int *span, int *spanb)
{
    const spsw_volume_t *v = J->v;
    const spsw_factor_t *f = J->f;
    const int ia = f->iaxis, ja = f->jaxis, ka = f->axis;
    const ptrdiff_t si = v->strides[ia], sj = v->strides[ja], sk = v->strides[ka];
    const int oi = v->offset[ia], oj = v->offset[ja], ok = v->offset[ka];
    const int li = oi, hi_i = oi + v->dims[ia] - 1, lj = oj, hj = oj + v->dims[ja] - 1;
    const int lk = ok, hk = ok + v->dims[ka] - 1;
    const spsw_dtype_t dt = v->dtype;
    const int w = i1 - i0 + 1, nrows = j1 - j0 + 1;
    const float lead = J->cls.lead_thresh;
    const int km = k > lk ? k - 1 : lk, kp = k < hk ? k + 1 : hk;
    for (int jj = j0; jj <= j1; jj++) {
        const unsigned char *row = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(k - ok) * sk;
        float *t = tab + (size_t)(jj - j0) * w * 4;
        int lo = i1 + 1, hi = i0 - 1;
        for (int ii = i0; ii <= i1; ii++, t += 4) {
            const float val = spsw__load(dt, row + (ptrdiff_t)(ii - oi) * si);
            t[0] = val;
            if (val >= lead) {
                if (ii < lo) lo = ii;
                hi = ii;
            }
        }
        span[2 * (jj - j0)] = lo;
        span[2 * (jj - j0) + 1] = hi;
    }
    if (!J->need_grad) return;
    for (int r = 0; r < nrows; r++) {
        /* cells of rows r-1 and r use this row's voxels: columns of the spans
         * of rows r-1 .. r+1, one more on each side */
        int lo = i1 + 1, hi = i0 - 1;
        for (int q = r - 1; q <= r + 1; q++) {
            if (q < 0 || q >= nrows) continue;
            if (span[2 * q] < lo) lo = span[2 * q];
            if (span[2 * q + 1] > hi) hi = span[2 * q + 1];
        }
        spanb[2 * r] = i1 + 1;
        spanb[2 * r + 1] = i0 - 1;
        if (lo > hi) continue;
        lo = lo - 1 < i0 ? i0 : lo - 1;
        hi = hi + 1 > i1 ? i1 : hi + 1;
        const int jj = j0 + r;
        const int jm = jj > lj ? jj - 1 : lj, jp = jj < hj ? jj + 1 : hj;
        const unsigned char *row = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(k - ok) * sk;
        const unsigned char *rjm = v->data + (ptrdiff_t)(jm - oj) * sj + (ptrdiff_t)(k - ok) * sk;
        const unsigned char *rjp = v->data + (ptrdiff_t)(jp - oj) * sj + (ptrdiff_t)(k - ok) * sk;
        const unsigned char *rkm = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(km - ok) * sk;
        const unsigned char *rkp = v->data + (ptrdiff_t)(jj - oj) * sj + (ptrdiff_t)(kp - ok) * sk;
        float *t = tab + ((size_t)r * w + (size_t)(lo - i0)) * 4;
        for (int ii = lo; ii <= hi; ii++, t += 4) {
            const ptrdiff_t o = (ptrdiff_t)(ii - oi) * si;
            const int im = ii > li ? ii - 1 : li, ip = ii < hi_i ? ii + 1 : hi_i;
            t[1 + ia] = 0.5f * (spsw__load(dt, row + (ptrdiff_t)(ip - oi) * si) - spsw__load(dt, row + (ptrdiff_t)(im - oi) * si));
            t[1 + ja] = 0.5f * (spsw__load(dt, rjp + o) - spsw__load(dt, rjm + o));
            t[1 + ka] = 0.5f * (spsw__load(dt, rkp + o) - spsw__load(dt, rkm + o));
            if (J->gb2 >= 0.0f) {
                /* gradient-magnitude activity: a cell whose corners all have
                 * |g| <= g_lo interpolates |g| <= g_lo (norm convexity), so its
                 * sample's opacity is exactly 0 */
                const float gx = t[1] * J->cls.inv_spacing[0], gy = t[2] * J->cls.inv_spacing[1],
                            gz = t[3] * J->cls.inv_spacing[2];
                if (gx * gx + gy * gy + gz * gz > J->gb2) {
                    if (ii < spanb[2 * r]) spanb[2 * r] = ii;
                    spanb[2 * r + 1] = ii;
                }
            }
        }
    }
}

static void sw_thread(void *arg, int t, int nt)
{
    sw_job_t *J = arg;
    const spsw_factor_t *f = J->f;
    const spsw_box_t *b = J->box;
    spsw_plane_t *out = J->out;
    const int ia = f->iaxis, ja = f->jaxis, ka = f->axis;
    const int ni = f->domain[ia], nj = f->domain[ja];
    const int persp = f->camera.projection == SPSW_PERSPECTIVE;
    /* this thread's rows: chunks of SW_CHUNK footprint rows, dealt round robin
     * (results do not depend on the split: every pixel is independent) */
    const int nchunks = (out->h + SW_CHUNK - 1) / SW_CHUNK;
    if (t >= nchunks) return;
    float *tab = J->scratch[t];
    int *span = (int *)(tab + J->scratch_floats);
    int *spanb = span + 2 * (J->scratch_rows + 2);
    const float ert = J->cls.ert;
    const int use_ert = ert < 1.0f;
    const double ek = f->eye[ka];
    const double dk_world = persp ? ((double)f->kfront - ek) * f->spacing[ka] : 0.0;
    const double inv_dk = persp ? 1.0 / fabs((double)f->kfront - ek) : 0.0;
    const float e_par = J->e_const;
    const int k_first = f->kstep > 0 ? b->lo[ka] : b->hi[ka] - 1;
    const int nsl = b->hi[ka] - b->lo[ka];
    for (int n = 0; n < nsl; n++) {
        const int k = k_first + n * f->kstep;
        double s, tu, tv;
        spsw_factor_slice(f, k, &s, &tu, &tv);
        int pa, pb, qa, qb;
        spsw__owned_pixels(b->lo[ia], b->hi[ia], ni, s, tu, f->width, &pa, &pb);
        spsw__owned_pixels(b->lo[ja], b->hi[ja], nj, s, tv, f->height, &qa, &qb);
        if (pa < out->x) pa = out->x;
        if (pb > out->x + out->w) pb = out->x + out->w;
        if (pb <= pa || qb <= qa) continue;
        const int qa_slice = qa, qb_slice = qb;
        for (int ch = t; ch < nchunks; ch += nt) {
        const int vb0 = out->y + ch * SW_CHUNK, vb1 = vb0 + SW_CHUNK;
        qa = qa_slice < vb0 ? vb0 : qa_slice;
        qb = qb_slice > vb1 ? vb1 : qb_slice;
        if (qb <= qa) continue;
        const double inv_s = 1.0 / s;
        const int ic0 = cell_of((pa - tu) * inv_s, b->lo[ia], b->hi[ia], ni);
        const int ic1 = cell_of((pb - 1 - tu) * inv_s, b->lo[ia], b->hi[ia], ni);
        const int jc0 = cell_of((qa - tv) * inv_s, b->lo[ja], b->hi[ja], nj);
        const int jc1 = cell_of((qb - 1 - tv) * inv_s, b->lo[ja], b->hi[ja], nj);
        const int tw = ic1 - ic0 + 2;
        precompute(J, k, ic0, ic1 + 1, jc0, jc1 + 1, tab, span, spanb);
        for (int v = qa; v < qb; v++) {
            const double y = (v - tv) * inv_s;
            int j0 = cell_of(y, b->lo[ja], b->hi[ja], nj);
            if (j0 < jc0) j0 = jc0; /* rounding: stay inside the precomputed region */
            if (j0 > jc1) j0 = jc1;
            const int r = j0 - jc0;
            /* cells with an active corner in this pair of voxel rows */
            int clo = span[2 * r] < span[2 * r + 2] ? span[2 * r] : span[2 * r + 2];
            int chi = span[2 * r + 1] > span[2 * r + 3] ? span[2 * r + 1] : span[2 * r + 3];
            if (clo > chi) continue;
            clo -= 1;
            if (J->gb2 >= 0.0f) {
                const int blo = (spanb[2 * r] < spanb[2 * r + 2] ? spanb[2 * r] : spanb[2 * r + 2]) - 1;
                const int bhi = spanb[2 * r + 1] > spanb[2 * r + 3] ? spanb[2 * r + 1] : spanb[2 * r + 3];
                if (blo > clo) clo = blo;
                if (bhi < chi) chi = bhi;
                if (clo > chi) continue;
            }
            int ua = (int)floor(clo * s + tu), ub = (int)ceil((chi + 1) * s + tu) + 1;
            if (ua < pa) ua = pa;
            if (ub > pb) ub = pb;
            if (ua >= ub) continue;
            const float fy = (float)(y - j0);
            const float *r0 = tab + (size_t)r * tw * 4, *r1 = r0 + (size_t)tw * 4;
            float *px = out->rgba + (size_t)(v - out->y) * out->stride + 4 * (size_t)(ua - out->x);
            double x = (ua - tu) * inv_s;
            double dyw = 0;
            if (persp) dyw = (v - f->off_v - f->eye[ja]) * f->spacing[ja];
            for (int u = ua; u < ub; u++, px += 4, x += inv_s) {
                if (use_ert && px[3] >= ert) continue;
                /* x > -1, so truncation is floor where it matters; the region
                 * [ic0, ic1] holds cell_of of the row's exact end positions
                 * (within the box's and domain's cells), and the incremental x
                 * may round across a cell boundary at the row's ends */
                int i0 = (int)x;
                if (i0 < ic0) i0 = ic0;
                if (i0 > ic1) i0 = ic1;
                const float fx = (float)(x - i0);
                const float *c00 = r0 + 4 * (i0 - ic0), *c10 = c00 + 4;
                const float *c01 = r1 + 4 * (i0 - ic0), *c11 = c01 + 4;
                const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
                const float val = w00 * c00[0] + w10 * c10[0] + w01 * c01[0] + w11 * c11[0];
                spsw__tfpos_t pos;
                float a = spsw__tf_alpha(&J->cls, val, &pos);
                if (a <= 0.0f) continue;
                float g[3];
                for (int c = 0; c < 3; c++)
                    g[c] = w00 * c00[1 + c] + w10 * c10[1 + c] + w01 * c01[1 + c] + w11 * c11[1 + c];
                float e;
                if (persp) {
                    const double dxw = (u - f->off_u - f->eye[ia]) * f->spacing[ia];
                    e = (float)(sqrt(dxw * dxw + dyw * dyw + dk_world * dk_world) * inv_dk);
                } else {
                    e = e_par;
                }
                float smp[4];
                if (spsw__shade(&J->cls, &pos, a, g, e, smp) <= 0.0f) continue;
                const float tr = 1.0f - px[3];
                px[0] += tr * smp[0];
                px[1] += tr * smp[1];
                px[2] += tr * smp[2];
                px[3] += tr * smp[3];
            }
        }
        } /* chunks */
    }
}

SPSW_API int spsw_render_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                             const spsw_box_t *box, spsw_plane_t *out)
{
    spsw_rect_t fp;
    int rc = spsw__check_render(r, vol, f, box, out, 0, &fp);
    if (rc < 0) return rc;
    spsw_plane_clear(out);
    if (fp.w == 0) return SPSW_OK;
    sw_job_t J;
    memset(&J, 0, sizeof J);
    J.v = vol;
    J.f = f;
    J.box = box;
    J.out = out;
    rc = spsw__classify_init(&J.cls, r->tf, &r->shading, f, r->ert);
    if (rc < 0) return rc;
    J.need_grad = J.cls.shade || J.cls.grad_ramp;
    int nt = r->threads;
    if (nt > (fp.h + SW_CHUNK - 1) / SW_CHUNK) nt = (fp.h + SW_CHUNK - 1) / SW_CHUNK;
    /* scratch: one slice of the box plus a margin (scale <= 1 so a band never
     * needs more voxel rows than the box has) */
    const int bi = box->hi[f->iaxis] - box->lo[f->iaxis] + 3, bj = box->hi[f->jaxis] - box->lo[f->jaxis] + 3;
    J.scratch_floats = (size_t)bi * (size_t)bj * 4;
    J.scratch_rows = bj;
    const size_t scratch_bytes = J.scratch_floats * sizeof(float) + (size_t)(bj + 2) * 4 * sizeof(int);
    J.gb2 = -1.0f;
    if (J.cls.grad_ramp && J.cls.g_lo > 0.0f) {
        const float gb = J.cls.g_lo * (1.0f - 1e-4f); /* margin against rounding */
        J.gb2 = gb * gb;
    }
    /* Parallel projection: every sample is one slice spacing apart. */
    J.e_const = (float)f->sample_dist;
    if (f->camera.projection == SPSW_PARALLEL) {
        rc = spsw__classify_fold(&J.cls, r->tf, f->sample_dist, &r->alloc, &J.atab);
        if (rc < 0) return rc;
        if (J.atab) J.e_const = 1.0f;
    }
    float *scr[256];
    J.scratch = scr;
    for (int t = 0; t < nt; t++) {
        scr[t] = spsw__alloc(&r->alloc, scratch_bytes);
        if (!scr[t]) {
            for (int q = 0; q < t; q++) spsw__free(&r->alloc, scr[q]);
            spsw__free(&r->alloc, J.atab);
            spsw__renderer_error(r, "out of memory for %zu bytes of slice scratch", J.scratch_floats * 4);
            return SPSW_ENOMEM;
        }
        if (!J.need_grad) memset(scr[t], 0, J.scratch_floats * sizeof(float));
    }
    rc = spsw__parallel(nt, sw_thread, &J);
    for (int t = 0; t < nt; t++) spsw__free(&r->alloc, scr[t]);
    spsw__free(&r->alloc, J.atab);
    return rc;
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
    if (out->w < 0 || out->h < 0 ||
        (out->w > 0 && out->h > 0 && (!out->rgba || out->stride < 4 * (size_t)out->w))) {
        spsw__renderer_error(r, "output plane has no pixels or a bad stride");
        return SPSW_EINVAL;
    }
    if (fp->w > 0 && (fp->x < out->x || fp->y < out->y || fp->x + fp->w > out->x + out->w ||
                      fp->y + fp->h > out->y + out->h)) {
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
