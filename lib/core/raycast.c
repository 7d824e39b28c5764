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
} rc_job_t;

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

static void rc_thread(void *arg, int t, int nt)
{
    rc_job_t *J = arg;
    const spsw_factor_t *f = J->f;
    const spsw_camera_t *cam = &f->camera;
    const spsw_box_t *b = J->box;
    const spsw_volume_t *v = J->v;
    spsw_plane_t *out = J->out;
    const int persp = cam->projection == SPSW_PERSPECTIVE;
    const int y0 = out->y + (int)((long long)out->h * t / nt), y1 = out->y + (int)((long long)out->h * (t + 1) / nt);
    const double fl = persp ? 1.0 / tan(0.5 * cam->fov_deg * M_PI / 180.0) : 0.0;
    const double aspect = (double)cam->width / cam->height;
    const double hh = 0.5 * cam->ortho_height, hw = hh * aspect;
    double lo[3], hi[3];
    for (int d = 0; d < 3; d++) {
        lo[d] = b->lo[d];
        hi[d] = b->hi[d] >= f->domain[d] ? f->domain[d] - 1 : b->hi[d];
    }
    const float ert = J->cls.ert;
    const double step = J->step;
    for (int py = y0; py < y1; py++) {
        float *px = out->rgba + (size_t)(py - out->y) * out->stride;
        for (int pxi = out->x; pxi < out->x + out->w; pxi++, px += 4) {
            const double xn = 2.0 * (pxi + 0.5) / cam->width - 1.0, yn = 1.0 - 2.0 * (py + 0.5) / cam->height;
            double oe[4], de[4];
            if (persp) {
                oe[0] = oe[1] = oe[2] = 0; oe[3] = 1;
                de[0] = xn * aspect / fl; de[1] = yn / fl; de[2] = -1; de[3] = 0;
            } else {
                oe[0] = xn * hw; oe[1] = yn * hh; oe[2] = 0; oe[3] = 1;
                de[0] = 0; de[1] = 0; de[2] = -1; de[3] = 0;
            }
            double o[4], d[4];
            spsw__mat4_apply(J->Einv, oe, o);
            spsw__mat4_apply(J->Einv, de, d);
            double dn = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            for (int a = 0; a < 3; a++) d[a] /= dn;
            /* world length of one step */
            double wl = 0;
            for (int a = 0; a < 3; a++) wl += (d[a] * f->spacing[a]) * (d[a] * f->spacing[a]);
            const float e = (float)(step * sqrt(wl));
            double t0 = 0, t1 = INFINITY;
            int miss = 0;
            for (int a = 0; a < 3 && !miss; a++) {
                if (fabs(d[a]) < 1e-300) {
                    if (o[a] < lo[a] || o[a] > hi[a]) miss = 1;
                    continue;
                }
                double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
                if (ta > tb) { double q = ta; ta = tb; tb = q; }
                if (ta > t0) t0 = ta;
                if (tb < t1) t1 = tb;
            }
            if (miss || t1 < t0) continue;
            long long m0 = (long long)ceil(t0 / step) - 1, m1 = (long long)floor(t1 / step) + 1;
            if (m0 < 0) m0 = 0;
            for (long long m = m0; m <= m1; m++) {
                if (ert < 1.0f && px[3] >= ert) break;
                const double tm = (double)m * step;
                double p[3];
                int own = 1;
                for (int a = 0; a < 3; a++) {
                    p[a] = o[a] + tm * d[a];
                    if (p[a] < b->lo[a]) own = 0;
                    else if (b->hi[a] >= f->domain[a] ? p[a] > f->domain[a] - 1 : p[a] >= b->hi[a]) own = 0;
                }
                if (!own) continue;
                int c[3];
                float fr[3];
                for (int a = 0; a < 3; a++) {
                    int ci = (int)floor(p[a]);
                    if (ci < b->lo[a]) ci = b->lo[a];
                    if (ci > b->hi[a] - 1) ci = b->hi[a] - 1;
                    if (ci > f->domain[a] - 2) ci = f->domain[a] - 2;
                    if (ci < 0) ci = 0;
                    c[a] = ci;
                    fr[a] = (float)(p[a] - ci);
                }
                float w[8], val = 0;
                int g8[8][3];
                for (int q = 0; q < 8; q++) {
                    g8[q][0] = c[0] + (q & 1);
                    g8[q][1] = c[1] + ((q >> 1) & 1);
                    g8[q][2] = c[2] + ((q >> 2) & 1);
                    w[q] = ((q & 1) ? fr[0] : 1 - fr[0]) * ((q & 2) ? fr[1] : 1 - fr[1]) * ((q & 4) ? fr[2] : 1 - fr[2]);
                    val += w[q] * fetch(v, g8[q]);
                }
                spsw__tfpos_t pos;
                float al = spsw__tf_alpha(&J->cls, val, &pos);
                if (al <= 0.0f) continue;
                float g[3] = {0, 0, 0};
                if (J->need_grad)
                    for (int q = 0; q < 8; q++) {
                        float gq[3];
                        voxel_grad(v, g8[q], gq);
                        g[0] += w[q] * gq[0];
                        g[1] += w[q] * gq[1];
                        g[2] += w[q] * gq[2];
                    }
                float s[4];
                if (spsw__shade(&J->cls, &pos, al, g, e, s) <= 0.0f) continue;
                const float tr = 1.0f - px[3];
                px[0] += tr * s[0];
                px[1] += tr * s[1];
                px[2] += tr * s[2];
                px[3] += tr * s[3];
            }
        }
    }
}

SPSW_API int spsw_raycast_box(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                              const spsw_box_t *box, float step, spsw_plane_t *out)
{
    if (!r) return SPSW_EINVAL;
    r->errmsg[0] = 0;
    if (!vol || !f || !box || !out) {
        spsw__renderer_error(r, "spsw_raycast_box: NULL argument");
        return SPSW_EINVAL;
    }
    if (!(step >= 0.01f && step <= 16.0f)) {
        spsw__renderer_error(r, "ray step %g outside [0.01, 16] voxels", (double)step);
        return SPSW_EINVAL;
    }
    if (!r->tf) {
        spsw__renderer_error(r, "spsw_raycast_box: no transfer function set");
        return SPSW_ESTATE;
    }
    for (int d = 0; d < 3; d++)
        if (vol->domain[d] != f->domain[d]) {
            spsw__renderer_error(r, "volume domain differs from the view's");
            return SPSW_EINVAL;
        }
    spsw_rect_t fp;
    int rc = spsw_raycast_footprint(f, box, &fp);
    if (rc < 0) {
        spsw__renderer_error(r, "box is empty or outside the domain");
        return rc;
    }
    if (out->w < 0 || out->h < 0 || (out->w > 0 && out->h > 0 && (!out->rgba || out->stride < 4 * (size_t)out->w)))
        return SPSW_EINVAL;
    if (fp.w > 0 && (fp.x < out->x || fp.y < out->y || fp.x + fp.w > out->x + out->w || fp.y + fp.h > out->y + out->h)) {
        spsw__renderer_error(r, "output plane does not contain the box's screen footprint");
        return SPSW_ERANGE;
    }
    spsw_box_t ghost;
    spsw_box_ghost(box, f->domain, &ghost);
    if (!spsw__volume_holds(vol, &ghost)) {
        spsw__renderer_error(r, "volume array lacks the box's ghost range");
        return SPSW_ERANGE;
    }
    spsw_plane_clear(out);
    if (out->w == 0 || out->h == 0) return SPSW_OK;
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
    int nt = r->threads > out->h ? out->h : r->threads;
    return spsw__parallel(nt, rc_thread, &J);
}
