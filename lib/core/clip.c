/* Cropping and clip planes of a renderer (spsw_renderer_set_crop,
 * spsw_renderer_set_clip_planes), and the per-row / per-sample tests the
 * shear-warp, projection and ray-casting kernels share.
 *
 * A clip plane is kept in world coordinates and turned, per frame, into an
 * index-space linear function c . p + e (p the sample's global index
 * position).  Along a base-plane row of a slice only the i coordinate
 * x(u) = (u - tu) / s varies; x(u) computed as (u - tu) * inv_s is
 * monotone in u under IEEE rounding (a subtraction of a constant and a
 * product by a positive constant are), and so is c_i * x(u) + rest: the
 * kept pixels of a row are one interval, found by evaluating the very
 * predicate at pixels around its root.  Every box computes it from the
 * same global values, so a pixel's samples are kept or not whatever the
 * partition.
 */
#include <math.h>
#include <string.h>

#include "internal.h"

SPSW_API int spsw_renderer_set_crop(spsw_renderer_t *r, const spsw_box_t *crop)
{
    if (!r) return SPSW_EINVAL;
    if (!crop) {
        r->has_crop = 0;
        return SPSW_OK;
    }
    for (int d = 0; d < 3; d++)
        if (crop->lo[d] >= crop->hi[d]) {
            spsw__renderer_error(r, "crop box [%d,%d) on axis %d is empty", crop->lo[d], crop->hi[d], d);
            return SPSW_EINVAL;
        }
    r->crop = *crop;
    r->has_crop = 1;
    return SPSW_OK;
}

SPSW_API int spsw_renderer_set_clip_planes(spsw_renderer_t *r, const double planes[][4], int n)
{
    if (!r) return SPSW_EINVAL;
    if (n < 0 || n > SPSW_MAX_CLIP_PLANES || (n > 0 && !planes)) {
        spsw__renderer_error(r, "clip planes: %d outside 0..%d", n, SPSW_MAX_CLIP_PLANES);
        return SPSW_EINVAL;
    }
    for (int i = 0; i < n; i++) {
        for (int c = 0; c < 4; c++)
            if (!isfinite(planes[i][c])) {
                spsw__renderer_error(r, "clip plane %d has a non-finite coefficient", i);
                return SPSW_EINVAL;
            }
        if (planes[i][0] == 0 && planes[i][1] == 0 && planes[i][2] == 0) {
            spsw__renderer_error(r, "clip plane %d has a zero normal", i);
            return SPSW_EINVAL;
        }
    }
    for (int i = 0; i < n; i++) memcpy(r->clip[i], planes[i], sizeof r->clip[i]);
    r->nclip = n;
    return SPSW_OK;
}

int spsw__crop_box(const spsw_renderer_t *r, const spsw_box_t *box, spsw_box_t *out)
{
    *out = *box;
    if (!r->has_crop) return 1;
    for (int d = 0; d < 3; d++) {
        if (r->crop.lo[d] > out->lo[d]) out->lo[d] = r->crop.lo[d];
        if (r->crop.hi[d] < out->hi[d]) out->hi[d] = r->crop.hi[d];
        if (out->lo[d] >= out->hi[d]) return 0;
    }
    return 1;
}

void spsw__clip_prepare(const spsw_renderer_t *r, const spsw_factor_t *f, spsw__clip_t *c)
{
    c->n = r->nclip;
    for (int i = 0; i < c->n; i++) {
        double e = r->clip[i][3];
        for (int a = 0; a < 3; a++) {
            /* world = spacing * (index - (domain - 1) / 2) */
            c->c[i][a] = r->clip[i][a] * f->spacing[a];
            e -= c->c[i][a] * 0.5 * (f->domain[a] - 1);
        }
        c->e[i] = e;
    }
}

/* Keep pixel u of the row?  (The one predicate, for the search below.) */
static inline int keep_u(double ci, double rest, double tu, double inv_s, int u)
{
    return ci * ((u - tu) * inv_s) + rest >= 0;
}

int spsw__clip_row(const spsw__clip_t *c, int ia, int ja, int ka, double tu, double inv_s, double y, double z,
                   int *pa, int *pb)
{
    int a = *pa, b = *pb;
    for (int i = 0; i < c->n && a < b; i++) {
        const double ci = c->c[i][ia];
        const double rest = c->c[i][ja] * y + c->c[i][ka] * z + c->e[i];
        if (ci == 0) {
            if (!(rest >= 0)) return 0;
            continue;
        }
        /* the root x0 = -rest / ci, at pixel x0 * s + tu: a first guess */
        const double g = -rest / ci / inv_s + tu;
        int u = !(g > a) ? a : (g >= b ? b : (int)g);
        if (ci > 0) { /* kept: u >= first */
            while (u > a && keep_u(ci, rest, tu, inv_s, u - 1)) u--;
            while (u < b && !keep_u(ci, rest, tu, inv_s, u)) u++;
            a = u;
        } else {      /* kept: u < first dropped */
            while (u > a && !keep_u(ci, rest, tu, inv_s, u - 1)) u--;
            while (u < b && keep_u(ci, rest, tu, inv_s, u)) u++;
            b = u;
        }
    }
    *pa = a;
    *pb = b;
    return a < b;
}
