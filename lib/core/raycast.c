/* The comparison renderer: ray casting of one box into a screen-space
 * partial image (Levoy), with the same classification and ownership rule. */
#include <math.h>
#include <string.h>

#include "internal.h"

typedef struct {
    const spsw_volume_t *v;
    const spsw_factor_t *f;
    const spsw_box_t *box;
    spsw_plane_t *out;
    spsw__classify_t cls;
    int need_grad;
    double Einv[16];
    double step;
    /* empty-space skipping: the maximum voxel value of every brick of
     * RC_BRICK^3 cells of the box; a brick whose maximum is below the
     * transfer function's leading transparent range holds only zero-opacity
     * samples, so rays jump across it (on the same global sample grid) */
    float *bmax;
    int cl[3], ch[3], nb[3];
    ptrdiff_t corner[8];   /* byte offsets of a cell's 8 corners */
    float e_const;         /* opacity exponent of every sample (1: folded into the table) */
    float *atab;           /* pre-corrected opacity table (isotropic spacing, no gradient ramp) */
    spsw_mode_t mode;      /* composite, or a projection: march_project */
    spsw__clip_t clip;     /* clip planes in index space (n = 0: none) */
} rc_job_t;

#define RC_BRICK 4

static inline int clampi(int x, int lo, int hi) { return x < lo ? lo : (x > hi ? hi : x); }

static inline float fetch(const spsw_volume_t *v, const int g[3])
{
    return spsw__voxel(v, g[0] - v->offset[0], g[1] - v->offset[1], g[2] - v->offset[2]);
}

/* Index-space central-difference gradient at global voxel g. */
static void voxel_grad(const spsw_volume_t *v, const int g[3], float out[3])
{
    for (int a = 0; a < 3; a++) {
        int lo = v->offset[a], hi = v->offset[a] + v->dims[a] - 1;
        int p[3] = {g[0], g[1], g[2]}, m[3] = {g[0], g[1], g[2]};
        p[a] = clampi(g[a] + 1, lo, hi);
        m[a] = clampi(g[a] - 1, lo, hi);
        out[a] = 0.5f * (fetch(v, p) - fetch(v, m));
    }
}

/* The ray of screen pixel (pxi, py) in index space: origin o, unit direction
 * d; *e is the opacity exponent of one step along it. */
static void ray_of(const rc_job_t *J, const spsw__proj_t *rc, int pxi, int py, double o[4], double d[4], float *e)
{
    const spsw_factor_t *f = J->f;
    const spsw_camera_t *cam = &f->camera;
    const int persp = rc->persp;
    const double fl = rc->fl, aspect = rc->aspect, hh = rc->hh, hw = rc->hw;
    const double xn = 2.0 * (pxi + 0.5) / cam->width - 1.0, yn = 1.0 - 2.0 * (py + 0.5) / cam->height;
    double oe[4], de[4];
    if (persp) {
        oe[0] = oe[1] = oe[2] = 0; oe[3] = 1;
        de[0] = xn * aspect / fl; de[1] = yn / fl; de[2] = -1; de[3] = 0;
    } else {
        oe[0] = xn * hw; oe[1] = yn * hh; oe[2] = 0; oe[3] = 1;
        de[0] = 0; de[1] = 0; de[2] = -1; de[3] = 0;
    }
    spsw__mat4_apply(J->Einv, oe, o);
    spsw__mat4_apply(J->Einv, de, d);
    double dn = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int a = 0; a < 3; a++) d[a] /= dn;
    /* world length of one step */
    double wl = 0;
    for (int a = 0; a < 3; a++) wl += (d[a] * f->spacing[a]) * (d[a] * f->spacing[a]);
    *e = J->atab ? J->e_const : (float)(J->step * sqrt(wl));
}

/* The ray's parameter interval inside [lo, hi]; 0 when it misses. */
static int ray_clip(const double lo[3], const double hi[3], const double o[4], const double d[4], double *t0,
                    double *t1)
{
    *t0 = 0;
    *t1 = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (fabs(d[a]) < 1e-300) {
            if (o[a] < lo[a] || o[a] > hi[a]) return 0;
            continue;
        }
        double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
        if (ta > tb) { double q = ta; ta = tb; tb = q; }
        if (ta > *t0) *t0 = ta;
        if (tb < *t1) *t1 = tb;
    }
    return *t1 >= *t0;
}

/* Trilinear gradient at a sample in cell c (weights w, corner base): interior
 * cells by fixed offsets, cells at the array's border with indices clamped
 * as in voxel_grad. */
static void sample_grad(const rc_job_t *J, const unsigned char *base, const int c[3], const float w[8], float g[3])
{
    const spsw_volume_t *v = J->v;
    const spsw_dtype_t dt = v->dtype;
    int inner = 1;
    for (int a = 0; a < 3; a++)
        if (c[a] - 1 < v->offset[a] || c[a] + 2 > v->offset[a] + v->dims[a] - 1) inner = 0;
    if (inner) {
        for (int q = 0; q < 8; q++) {
            const unsigned char *pq = base + J->corner[q];
            const float wq = 0.5f * w[q];
            g[0] += wq * (spsw__load(dt, pq + v->strides[0]) - spsw__load(dt, pq - v->strides[0]));
            g[1] += wq * (spsw__load(dt, pq + v->strides[1]) - spsw__load(dt, pq - v->strides[1]));
            g[2] += wq * (spsw__load(dt, pq + v->strides[2]) - spsw__load(dt, pq - v->strides[2]));
        }
        return;
    }
    for (int q = 0; q < 8; q++) {
        const int gq3[3] = {c[0] + (q & 1), c[1] + ((q >> 1) & 1), c[2] + ((q >> 2) & 1)};
        float gq[3];
        voxel_grad(v, gq3, gq);
        g[0] += w[q] * gq[0];
        g[1] += w[q] * gq[1];
        g[2] += w[q] * gq[2];
    }
}

/* Is brick-skipping on and the sample's brick transparent?  Then *m becomes
 * the last step that might still round into the brick. */
static int skip_brick(const rc_job_t *J, const int c[3], const double o[4], const double d[4], long long *m)
{
    if (!J->bmax) return 0;
    int bi[3];
    for (int a = 0; a < 3; a++) bi[a] = (c[a] - J->cl[a]) / RC_BRICK;
    if (J->bmax[((size_t)bi[2] * J->nb[1] + bi[1]) * J->nb[0] + bi[0]] >= J->cls.lead_thresh) return 0;
    double texit = INFINITY;
    for (int a = 0; a < 3; a++) {
        const double c0 = J->cl[a] + bi[a] * RC_BRICK, c1 = c0 + RC_BRICK;
        if (d[a] > 0) texit = fmin(texit, (c1 - o[a]) / d[a]);
        else if (d[a] < 0) texit = fmin(texit, (c0 - o[a]) / d[a]);
    }
    /* resume at the last sample that might still round into this brick:
     * nothing non-transparent is skipped */
    long long mn = (long long)floor(texit / J->step) - 1;
    if (mn > *m) *m = mn;
    return 1;
}

/* Sample m of the ray: its position p (index space); 0 when the box does
 * not own it or a clip plane removes it, else its cell c (clamped as the
 * box's cells are) and the fractions fr within it. */
static inline int sample_at(const rc_job_t *J, const double o[4], const double d[4], long long m, double p[3],
                            int c[3], float fr[3])
{
    const spsw_factor_t *f = J->f;
    const spsw_box_t *b = J->box;
    const double tm = (double)m * J->step;
    int own = 1;
    for (int a = 0; a < 3; a++) {
        p[a] = o[a] + tm * d[a];
        if (p[a] < b->lo[a]) own = 0;
        else if (b->hi[a] >= f->domain[a] ? p[a] > f->domain[a] - 1 : p[a] >= b->hi[a]) own = 0;
    }
    if (!own || (J->clip.n && !spsw__clip_keep(&J->clip, p))) return 0;
    for (int a = 0; a < 3; a++) {
        int ci = (int)floor(p[a]);
        if (ci < J->cl[a]) ci = J->cl[a];
        if (ci > J->ch[a]) ci = J->ch[a];
        c[a] = ci;
        fr[a] = (float)(p[a] - ci);
    }
    return 1;
}

/* The trilinear value in cell c at fractions fr; w gets the corner weights
 * and *base the cell's first corner. */
static inline float sample_value(const rc_job_t *J, const int c[3], const float fr[3], float w[8],
                                 const unsigned char **base)
{
    const spsw_volume_t *v = J->v;
    const float w0 = 1 - fr[0], w1 = 1 - fr[1], w2 = 1 - fr[2];
    w[0] = w0 * w1 * w2;
    w[1] = fr[0] * w1 * w2;
    w[2] = w0 * fr[1] * w2;
    w[3] = fr[0] * fr[1] * w2;
    w[4] = w0 * w1 * fr[2];
    w[5] = fr[0] * w1 * fr[2];
    w[6] = w0 * fr[1] * fr[2];
    w[7] = fr[0] * fr[1] * fr[2];
    *base = v->data + (ptrdiff_t)(c[0] - v->offset[0]) * v->strides[0] +
            (ptrdiff_t)(c[1] - v->offset[1]) * v->strides[1] + (ptrdiff_t)(c[2] - v->offset[2]) * v->strides[2];
    float val = 0;
    for (int q = 0; q < 8; q++) val += w[q] * spsw__load(v->dtype, *base + J->corner[q]);
    return val;
}

/* March one ray over steps m0..m1, compositing the box's own samples into px. */
static void march(const rc_job_t *J, const double o[4], const double d[4], float e, long long m0, long long m1,
                  float *px)
{
    const float ert = J->cls.ert;
    for (long long m = m0; m <= m1; m++) {
        if (ert < 1.0f && px[3] >= ert) break;
        double p[3];
        int c[3];
        float fr[3], w[8];
        if (!sample_at(J, o, d, m, p, c, fr)) continue;
        if (skip_brick(J, c, o, d, &m)) continue;
        const unsigned char *base;
        const float val = sample_value(J, c, fr, w, &base);
        spsw__tfpos_t pos;
        float al = spsw__tf_alpha(&J->cls, val, &pos);
        if (al <= 0.0f) continue;
        float g[3] = {0, 0, 0};
        if (J->need_grad) sample_grad(J, base, c, w, g);
        float s[4];
        if (spsw__shade(&J->cls, &pos, al, g, e, s, NULL) <= 0.0f) continue;
        const float tr = 1.0f - px[3];
        px[0] += tr * s[0];
        px[1] += tr * s[1];
        px[2] += tr * s[2];
        px[3] += tr * s[3];
    }
}

/* A projection mode's march: the box's own samples over steps m0..m1 into
 * px = (value, samples); the same sample positions and ownership as march. */
static void march_project(const rc_job_t *J, const double o[4], const double d[4], long long m0, long long m1,
                          float *px)
{
    for (long long m = m0; m <= m1; m++) {
        double p[3];
        int c[3];
        float fr[3], w[8];
        if (!sample_at(J, o, d, m, p, c, fr)) continue;
        const unsigned char *base;
        spsw__project_sample(px, sample_value(J, c, fr, w, &base), J->mode);
    }
}

/* Rows [y0, y1) of the job's screen plane: share t of nt. */
static void rc_thread(void *arg, int t, int nt)
{
    rc_job_t *J = arg;
    const spsw_factor_t *f = J->f;
    const spsw_box_t *b = J->box;
    spsw_plane_t *out = J->out;
    const int y0 = out->y + (int)((long long)out->h * t / nt), y1 = out->y + (int)((long long)out->h * (t + 1) / nt);
    double lo[3], hi[3];
    for (int d = 0; d < 3; d++) {
        lo[d] = b->lo[d];
        hi[d] = b->hi[d] >= f->domain[d] ? f->domain[d] - 1 : b->hi[d];
    }
    spsw__proj_t rc; /* the camera's constants, once per thread */
    spsw__camera_proj(&f->camera, &rc);
    for (int py = y0; py < y1; py++) {
        float *px = out->rgba + (size_t)(py - out->y) * out->stride;
        for (int pxi = out->x; pxi < out->x + out->w; pxi++, px += 4) {
            double o[4], d[4], t0, t1;
            float e;
            ray_of(J, &rc, pxi, py, o, d, &e);
            if (!ray_clip(lo, hi, o, d, &t0, &t1)) continue;
            long long m0 = (long long)ceil(t0 / J->step) - 1, m1 = (long long)floor(t1 / J->step) + 1;
            if (m0 < 0) m0 = 0;
            if (J->mode == SPSW_MODE_COMPOSITE) march(J, o, d, e, m0, m1, px);
            else march_project(J, o, d, m0, m1, px);
        }
    }
}

SPSW_API int spsw_raycast_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                              const spsw_box_t *whole, float step, spsw_plane_t *out)
{
    spsw_rect_t fp;
    int rc = spsw__check_render(r, vol, f, whole, out, 1, &fp);
    if (rc < 0) return rc;
    if (!(step >= 0.01f && step <= 16.0f)) {
        spsw__renderer_error(r, "ray step %g outside [0.01, 16] voxels", (double)step);
        return SPSW_EINVAL;
    }
    spsw_plane_clear(out);
    if (out->w == 0 || out->h == 0) return SPSW_OK;
    spsw_box_t cropped; /* the box's part inside the crop: what it renders */
    if (!spsw__crop_box(r, whole, &cropped)) return SPSW_OK;
    const spsw_box_t *box = &cropped;
    rc_job_t J;
    memset(&J, 0, sizeof J);
    J.v = vol;
    J.f = f;
    J.box = box;
    J.out = out;
    J.step = step;
    rc = spsw__classify_init(&J.cls, r->tf, &r->shading, f, r->ert);
    if (rc < 0) return rc;
    J.need_grad = J.cls.shade || J.cls.grad_ramp;
    if (spsw__mat4_invert(f->obj2eye, J.Einv) < 0) return SPSW_EINVAL;
    for (int a = 0; a < 3; a++) {
        spsw__cell_range(box->lo[a], box->hi[a], f->domain[a], &J.cl[a], &J.ch[a]);
        J.nb[a] = (J.ch[a] - J.cl[a]) / RC_BRICK + 1;
    }
    J.mode = r->mode;
    spsw__clip_prepare(r, f, &J.clip);
    if (J.mode == SPSW_MODE_COMPOSITE && isfinite(J.cls.lead_thresh)) {
        J.bmax = spsw__alloc(&r->alloc, sizeof(float) * (size_t)J.nb[0] * J.nb[1] * J.nb[2]);
        if (!J.bmax) return SPSW_ENOMEM;
        for (int bz = 0; bz < J.nb[2]; bz++)
            for (int by = 0; by < J.nb[1]; by++)
                for (int bx = 0; bx < J.nb[0]; bx++) {
                    const int bb[3] = {bx, by, bz};
                    int g0[3], g1[3];
                    for (int a = 0; a < 3; a++) {
                        g0[a] = J.cl[a] + bb[a] * RC_BRICK;
                        g1[a] = g0[a] + RC_BRICK; /* last cell + 1 = its far corner voxel */
                        if (g1[a] > J.ch[a] + 1) g1[a] = J.ch[a] + 1;
                    }
                    float mx = -INFINITY;
                    for (int z = g0[2]; z <= g1[2]; z++)
                        for (int y = g0[1]; y <= g1[1]; y++)
                            for (int x = g0[0]; x <= g1[0]; x++) {
                                const int g[3] = {x, y, z};
                                float val = fetch(vol, g);
                                if (val > mx) mx = val;
                            }
                    J.bmax[((size_t)bz * J.nb[1] + by) * J.nb[0] + bx] = mx;
                }
    }
    for (int q = 0; q < 8; q++)
        J.corner[q] = (q & 1) * vol->strides[0] + ((q >> 1) & 1) * vol->strides[1] + ((q >> 2) & 1) * vol->strides[2];
    /* isotropic spacing: every step has the same world length */
    if (J.mode == SPSW_MODE_COMPOSITE && f->spacing[0] == f->spacing[1] && f->spacing[1] == f->spacing[2]) {
        rc = spsw__classify_fold(&J.cls, r->tf, step * f->spacing[0], &r->alloc, &J.atab);
        if (rc < 0) {
            spsw__free(&r->alloc, J.bmax);
            return rc;
        }
        if (J.atab) J.e_const = 1.0f;
    }
    int nt = r->threads > out->h ? out->h : r->threads;
    spsw__renderer_run(r, nt, rc_thread, &J);
    spsw__free(&r->alloc, J.bmax);
    spsw__free(&r->alloc, J.atab);
    return rc;
}
