/* Cameras, the shear-warp factorisation of a view, and footprints. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

#define MAX_BASE_PIXELS (1LL << 28)
#define MAX_BASE_SIDE (1LL << 24) /* each side; off_u + W then fits an int with room */

static void cross3(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static double norm3(const double a[3]) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

static int sane_size(int w, int h) { return w >= 1 && h >= 1 && w <= 32768 && h <= 32768; }

SPSW_API int spsw_camera_lookat(spsw_camera_t *cam, const double eye[3], const double center[3],
                                const double up[3], double fov_deg, double ortho_height, int width,
                                int height)
{
    if (!cam || !eye || !center || !up || !sane_size(width, height)) return SPSW_EINVAL;
    for (int i = 0; i < 3; i++)
        if (!isfinite(eye[i]) || !isfinite(center[i]) || !isfinite(up[i])) return SPSW_EINVAL;
    double f[3] = {center[0] - eye[0], center[1] - eye[1], center[2] - eye[2]};
    double fn = norm3(f);
    if (fn < 1e-12) return SPSW_EINVAL;
    for (int i = 0; i < 3; i++) f[i] /= fn;
    double r[3], u[3];
    cross3(f, up, r);
    double rn = norm3(r);
    if (rn < 1e-9 * (norm3(up) + 1e-300)) return SPSW_EINVAL;
    for (int i = 0; i < 3; i++) r[i] /= rn;
    cross3(r, f, u);
    memset(cam, 0, sizeof *cam);
    double *V = cam->view;
    for (int i = 0; i < 3; i++) {
        V[i] = r[i];
        V[4 + i] = u[i];
        V[8 + i] = -f[i];
    }
    V[3] = -(r[0] * eye[0] + r[1] * eye[1] + r[2] * eye[2]);
    V[7] = -(u[0] * eye[0] + u[1] * eye[1] + u[2] * eye[2]);
    V[11] = (f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2]);
    V[15] = 1.0;
    cam->width = width;
    cam->height = height;
    if (fov_deg > 0) {
        if (!(fov_deg < 170.0)) return SPSW_EINVAL;
        cam->projection = SPSW_PERSPECTIVE;
        cam->fov_deg = fov_deg;
        cam->ortho_height = ortho_height > 0 ? ortho_height : 1.0;
    } else {
        if (!(ortho_height > 0) || !isfinite(ortho_height)) return SPSW_EINVAL;
        cam->projection = SPSW_PARALLEL;
        cam->ortho_height = ortho_height;
    }
    return SPSW_OK;
}

double spsw__bounding_radius(const int domain[3], const double sp[3])
{
    double r2 = 0;
    for (int d = 0; d < 3; d++) {
        double h = 0.5 * (domain[d] - 1) * (sp ? sp[d] : 1.0);
        r2 += h * h;
    }
    return sqrt(r2);
}

SPSW_API int spsw_camera_orbit_axis(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                                    int up_axis, double az, double el, double distance, double fov_deg,
                                    int width, int height)
{
    if (!cam || !domain || !isfinite(az) || !isfinite(el) || !isfinite(distance)) return SPSW_EINVAL;
    if (up_axis < 0 || up_axis > 5) return SPSW_EINVAL;
    for (int d = 0; d < 3; d++) {
        if (domain[d] < 2) return SPSW_EINVAL;
        if (spacing && !(spacing[d] > 0)) return SPSW_EINVAL;
    }
    if (fov_deg > 0 && !(fov_deg < 170.0)) return SPSW_EINVAL;
    /* a right-handed frame (c, b, a): a is up, az = 0 looks from -b towards +b */
    const int ax = up_axis % 3, neg = up_axis >= 3;
    const int bx = (ax + 2) % 3, cx = (ax + 1) % 3;
    double A[3] = {0, 0, 0}, Bv[3] = {0, 0, 0}, C[3] = {0, 0, 0};
    A[ax] = neg ? -1 : 1;
    Bv[bx] = 1;
    C[cx] = neg ? -1 : 1;
    double R = spsw__bounding_radius(domain, spacing);
    double a = az * M_PI / 180.0, e = el * M_PI / 180.0;
    double dl[3] = {sin(a) * cos(e), -cos(a) * cos(e), sin(e)};
    double ul[3] = {-sin(a) * sin(e), cos(a) * sin(e), cos(e)};
    double dir[3], up[3];
    for (int i = 0; i < 3; i++) {
        dir[i] = dl[0] * C[i] + dl[1] * Bv[i] + dl[2] * A[i];
        up[i] = ul[0] * C[i] + ul[1] * Bv[i] + ul[2] * A[i];
    }
    if (distance <= 0) distance = fov_deg > 0 ? 1.05 * R / sin(0.5 * fov_deg * M_PI / 180.0) : 3.0 * R;
    double eye[3] = {distance * dir[0], distance * dir[1], distance * dir[2]};
    double c[3] = {0, 0, 0};
    return spsw_camera_lookat(cam, eye, c, up, fov_deg, 2.1 * R, width, height);
}

SPSW_API int spsw_camera_orbit(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                               double az, double el, double distance, double fov_deg, int width,
                               int height)
{
    return spsw_camera_orbit_axis(cam, domain, spacing, SPSW_AXIS_POS_Z, az, el, distance, fov_deg,
                                  width, height);
}

SPSW_API int spsw_camera_zoom(spsw_camera_t *cam, double factor)
{
    if (!cam || !(factor > 0) || !isfinite(factor)) return SPSW_EINVAL;
    if (cam->projection == SPSW_PERSPECTIVE) {
        double t = tan(0.5 * cam->fov_deg * M_PI / 180.0) / factor;
        double fov = 2.0 * atan(t) * 180.0 / M_PI;
        if (!(fov > 0 && fov < 170)) return SPSW_ERANGE;
        cam->fov_deg = fov;
    } else {
        cam->ortho_height /= factor;
    }
    return SPSW_OK;
}

/* ---------------------------------------------------------------- factor */
/* Where the slice at position z (index space along the principal axis; an
 * integer for a voxel slice, a fraction for a supersampling layer) lands on
 * the base plane: pixel = s * index + t.  The plane has S = supersample
 * pixels per voxel of the front slice; off_u/off_v are in voxels. */
void spsw__slice_xform(const spsw_factor_t *f, double z, double *s, double *tu, double *tv)
{
    const double S = f->supersample > 1 ? f->supersample : 1;
    if (f->camera.projection == SPSW_PARALLEL) {
        *s = S;
        *tu = S * (f->off_u + f->shear_u * z);
        *tv = S * (f->off_v + f->shear_v * z);
    } else {
        double ek = f->eye[f->axis];
        double sc = ((double)f->kfront - ek) / (z - ek);
        *s = S * sc;
        *tu = S * ((1.0 - sc) * f->eye[f->iaxis] + f->off_u);
        *tv = S * ((1.0 - sc) * f->eye[f->jaxis] + f->off_v);
    }
}

SPSW_API void spsw_factor_slice(const spsw_factor_t *f, int k, double *scale, double *tu, double *tv)
{
    double s = 1, a = 0, b = 0;
    if (f) spsw__slice_xform(f, (double)k, &s, &a, &b);
    if (scale) *scale = s;
    if (tu) *tu = a;
    if (tv) *tv = b;
}

/* Step 1, the axes: the object-to-eye matrix, the view direction and the
 * eye in voxel index space, and the principal axis k (largest component of
 * the direction, or of the eye-to-centre vector in perspective).  Fills
 * f->domain/spacing/obj2eye/dir/eye/axis/iaxis/jaxis. */
static int factor_axes(spsw_factor_t *f, const spsw_camera_t *cam, const int domain[3], const double spacing[3])
{
    double M[16] = {0};
    for (int d = 0; d < 3; d++) {
        if (domain[d] < 2) return SPSW_EINVAL;
        f->domain[d] = domain[d];
        f->spacing[d] = spacing ? spacing[d] : 1.0;
        if (!(f->spacing[d] > 0) || !isfinite(f->spacing[d])) return SPSW_EINVAL;
        M[5 * d] = f->spacing[d];
        M[4 * d + 3] = -f->spacing[d] * 0.5 * (domain[d] - 1);
    }
    M[15] = 1.0;
    spsw__mat4_mul(cam->view, M, f->obj2eye);
    double Einv[16];
    if (spsw__mat4_invert(f->obj2eye, Einv) < 0) return SPSW_EINVAL;
    /* View direction (into the scene) and eye in voxel index space. */
    double d4[4] = {0, 0, -1, 0}, dobj[4], e4[4] = {0, 0, 0, 1}, eobj[4];
    spsw__mat4_apply(Einv, d4, dobj);
    spsw__mat4_apply(Einv, e4, eobj);
    for (int d = 0; d < 3; d++) {
        f->dir[d] = dobj[d];
        f->eye[d] = eobj[d];
    }
    const int persp = cam->projection == SPSW_PERSPECTIVE;
    double pd[3];
    for (int d = 0; d < 3; d++) pd[d] = persp ? 0.5 * (domain[d] - 1) - f->eye[d] : f->dir[d];
    int k = 0;
    for (int d = 1; d < 3; d++)
        if (fabs(pd[d]) > fabs(pd[k])) k = d;
    if (!(fabs(pd[k]) > 0)) return SPSW_EINVAL;
    f->axis = k;
    f->iaxis = (k + 1) % 3;
    f->jaxis = (k + 2) % 3;
    return SPSW_OK;
}

/* Step 2, the base plane: the shear (parallel) or the per-slice scale
 * (perspective), the front slice and direction, the extent of all slices
 * sheared onto the plane, and from it the plane's size and offsets. */
static int factor_base_plane(spsw_factor_t *f, int persp)
{
    const int k = f->axis;
    const int ni = f->domain[f->iaxis], nj = f->domain[f->jaxis], nk = f->domain[k];
    double umin, umax, vmin, vmax;
    if (!persp) {
        f->shear_u = -f->dir[f->iaxis] / f->dir[k];
        f->shear_v = -f->dir[f->jaxis] / f->dir[k];
        f->kfront = f->dir[k] > 0 ? 0 : nk - 1;
        f->kstep = f->dir[k] > 0 ? 1 : -1;
        double su = f->shear_u * (nk - 1), sv = f->shear_v * (nk - 1);
        umin = su < 0 ? su : 0;
        umax = (ni - 1) + (su > 0 ? su : 0);
        vmin = sv < 0 ? sv : 0;
        vmax = (nj - 1) + (sv > 0 ? sv : 0);
        double w2 = 0;
        for (int d = 0; d < 3; d++) {
            double c = f->spacing[d] * f->dir[d] / f->dir[k];
            w2 += c * c;
        }
        f->sample_dist = sqrt(w2);
    } else {
        double ek = f->eye[k];
        if (ek >= -1.0 && ek <= nk) return SPSW_EVIEW;
        f->kfront = ek < 0 ? 0 : nk - 1;
        f->kstep = ek < 0 ? 1 : -1;
        umin = vmin = INFINITY;
        umax = vmax = -INFINITY;
        const int ks[2] = {0, nk - 1};
        for (int a = 0; a < 2; a++) {
            double s = ((double)f->kfront - ek) / ((double)ks[a] - ek);
            for (int b = 0; b < 2; b++) {
                double u = s * (b ? ni - 1 : 0) + (1 - s) * f->eye[f->iaxis];
                double v = s * (b ? nj - 1 : 0) + (1 - s) * f->eye[f->jaxis];
                umin = fmin(umin, u);
                umax = fmax(umax, u);
                vmin = fmin(vmin, v);
                vmax = fmax(vmax, v);
            }
        }
        f->sample_dist = 0; /* per ray */
    }
    /* A view matrix with huge (finite) entries can make the eye, the shear
     * or the extent non-finite: refuse it before any float-to-int
     * conversion, and bound each side on its own (W * H alone lets a
     * -inf side through with a finite one). */
    if (!(isfinite(umin) && isfinite(umax) && isfinite(vmin) && isfinite(vmax)) ||
        !(isfinite(f->shear_u) && isfinite(f->shear_v) && isfinite(f->sample_dist)))
        return SPSW_ERANGE;
    for (int d = 0; d < 3; d++)
        if (!isfinite(f->eye[d]) || !isfinite(f->dir[d])) return SPSW_ERANGE;
    f->off_u = -floor(umin);
    f->off_v = -floor(vmin);
    const double S = f->supersample;
    double W = floor(S * (umax + f->off_u)) + 2, H = floor(S * (vmax + f->off_v)) + 2;
    if (!(W >= 2 && H >= 2 && W <= (double)MAX_BASE_SIDE && H <= (double)MAX_BASE_SIDE &&
          W * H <= (double)MAX_BASE_PIXELS))
        return SPSW_ERANGE;
    f->width = (int)W;
    f->height = (int)H;
    return SPSW_OK;
}

void spsw__camera_proj(const spsw_camera_t *cam, spsw__proj_t *p)
{
    p->persp = cam->projection == SPSW_PERSPECTIVE;
    p->fl = p->persp ? 1.0 / tan(0.5 * cam->fov_deg * M_PI / 180.0) : 0.0;
    p->aspect = (double)cam->width / cam->height;
    p->hh = 0.5 * cam->ortho_height;
    p->hw = p->hh * cam->width / cam->height;
}

/* Step 3, the warp: base plane (u, v, 1) -> object point -> eye -> screen,
 * one 3x3 matrix (affine in parallel, projective in perspective). */
static int factor_warp(spsw_factor_t *f, const spsw_camera_t *cam, int persp)
{
    const int k = f->axis;
    /* Warp: base plane (u, v, 1) -> object point -> eye -> screen. */
    double B[4][3] = {{0}};
    double kref = persp ? f->kfront : 0.0;
    B[f->iaxis][0] = 1.0 / f->supersample; /* S plane pixels a voxel */
    B[f->jaxis][1] = 1.0 / f->supersample;
    B[f->iaxis][2] = -f->off_u;
    B[f->jaxis][2] = -f->off_v;
    B[k][2] = kref;
    B[3][2] = 1.0;
    double EB[4][3];
    for (int r = 0; r < 4; r++)
        for (int c = 0; c < 3; c++) {
            double s = 0;
            for (int m = 0; m < 4; m++) s += f->obj2eye[4 * r + m] * B[m][c];
            EB[r][c] = s;
        }
    const double Ws = cam->width, Hs = cam->height;
    double ax, ay, wrow[3];
    spsw__proj_t pj;
    spsw__camera_proj(cam, &pj);
    if (!persp) {
        ax = Ws / (2 * pj.hw);
        ay = -Hs / (2 * pj.hh);
        wrow[0] = 0; wrow[1] = 0; wrow[2] = 1;
    } else {
        ax = (pj.fl * Hs / Ws) * Ws / 2;
        ay = -pj.fl * Hs / 2;
        for (int c = 0; c < 3; c++) wrow[c] = -EB[2][c];
    }
    for (int c = 0; c < 3; c++) {
        f->warp[c] = ax * EB[0][c] + 0.5 * Ws * wrow[c];
        f->warp[3 + c] = ay * EB[1][c] + 0.5 * Hs * wrow[c];
        f->warp[6 + c] = wrow[c];
    }
    for (int c = 0; c < 9; c++)
        if (!isfinite(f->warp[c])) return SPSW_ERANGE;
    for (int c = 0; c < 16; c++)
        if (!isfinite(f->obj2eye[c])) return SPSW_ERANGE;
    return SPSW_OK;
}

SPSW_API int spsw_factor_compute(spsw_factor_t *f, const spsw_camera_t *cam, const int domain[3],
                                 const double spacing[3])
{
    return spsw_factor_compute_supersampled(f, cam, domain, spacing, 1);
}

SPSW_API int spsw_factor_compute_supersampled(spsw_factor_t *f, const spsw_camera_t *cam, const int domain[3],
                                              const double spacing[3], int supersample)
{
    if (!f || !cam || !domain) return SPSW_EINVAL;
    if (supersample < 1 || supersample > SPSW_MAX_SUPERSAMPLE) return SPSW_EINVAL;
    if (!sane_size(cam->width, cam->height)) return SPSW_EINVAL;
    if (cam->projection != SPSW_PARALLEL && cam->projection != SPSW_PERSPECTIVE) return SPSW_EINVAL;
    if (cam->projection == SPSW_PERSPECTIVE && !(cam->fov_deg > 0 && cam->fov_deg < 170)) return SPSW_EINVAL;
    if (cam->projection == SPSW_PARALLEL && !(cam->ortho_height > 0 && isfinite(cam->ortho_height)))
        return SPSW_EINVAL; /* inf gave a zero (singular) warp */
    for (int i = 0; i < 16; i++)
        if (!isfinite(cam->view[i])) return SPSW_EINVAL;
    memset(f, 0, sizeof *f);
    f->camera = *cam;
    f->supersample = supersample;
    const int persp = cam->projection == SPSW_PERSPECTIVE;
    int rc = factor_axes(f, cam, domain, spacing);
    if (rc == SPSW_OK) rc = factor_base_plane(f, persp);
    if (rc == SPSW_OK) rc = factor_warp(f, cam, persp);
    return rc;
}

/* ---------------------------------------------------------------- footprints */
void spsw__owned_pixels(int lo, int hi, int n, double s, double t, int limit, int *p0, int *p1)
{
    double a = ceil((double)lo * s + t);
    double b = hi >= n ? floor((double)(n - 1) * s + t) + 1.0 : ceil((double)hi * s + t);
    /* clamp to [0, limit] before the conversion (and NaN to 0) */
    if (!(a > 0)) a = 0;
    if (a > limit) a = limit;
    if (!(b < limit)) b = limit;
    if (!(b >= a)) b = a;
    *p0 = (int)a;
    *p1 = (int)b;
}

static int box_valid(const spsw_box_t *b, const int domain[3])
{
    for (int d = 0; d < 3; d++)
        if (b->lo[d] < 0 || b->hi[d] > domain[d] || b->lo[d] >= b->hi[d]) return 0;
    return 1;
}

SPSW_API int spsw_box_footprint(const spsw_factor_t *f, const spsw_box_t *box, spsw_rect_t *out)
{
    if (!f || !box || !out) return SPSW_EINVAL;
    if (!box_valid(box, f->domain)) return SPSW_EINVAL;
    const int i = f->iaxis, j = f->jaxis, k = f->axis;
    int u0 = f->width, u1 = 0, v0 = f->height, v1 = 0;
    /* the box's first and last layer (with supersampling S the last lies
     * 1/S before hi, or at the domain's last slice) */
    const int S = f->supersample > 1 ? f->supersample : 1;
    const double zs[2] = {box->lo[k], box->hi[k] >= f->domain[k] ? box->hi[k] - 1
                                                                  : (double)(box->hi[k] * S - 1) / S};
    for (int a = 0; a < 2; a++) {
        double s, tu, tv;
        int pa, pb, qa, qb;
        spsw__slice_xform(f, zs[a], &s, &tu, &tv);
        spsw__owned_pixels(box->lo[i], box->hi[i], f->domain[i], s, tu, f->width, &pa, &pb);
        spsw__owned_pixels(box->lo[j], box->hi[j], f->domain[j], s, tv, f->height, &qa, &qb);
        /* a layer's pixel ranges start and end monotonically with its
         * depth: the extreme layers bound every layer's, even when one of
         * their ranges is empty (a box thinner than a pixel there) */
        if (pa < u0) u0 = pa;
        if (pb > u1) u1 = pb;
        if (qa < v0) v0 = qa;
        if (qb > v1) v1 = qb;
    }
    if (u1 <= u0 || v1 <= v0) {
        *out = (spsw_rect_t){0, 0, 0, 0};
        return SPSW_OK;
    }
    *out = (spsw_rect_t){u0, v0, u1 - u0, v1 - v0};
    return SPSW_OK;
}

/* v clamped to [0, n] as an int; NaN gives nan_to. */
static int clamp_px(double v, int n, int nan_to)
{
    if (v != v) return nan_to;
    if (v <= 0) return 0;
    if (v >= n) return n;
    return (int)v;
}

SPSW_API int spsw_raycast_footprint(const spsw_factor_t *f, const spsw_box_t *box, spsw_rect_t *out)
{
    if (!f || !box || !out) return SPSW_EINVAL;
    if (!box_valid(box, f->domain)) return SPSW_EINVAL;
    const spsw_camera_t *c = &f->camera;
    spsw__proj_t pj;
    spsw__camera_proj(c, &pj);
    double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
    int behind = 0;
    for (int m = 0; m < 8; m++) {
        double p[4], e[4];
        for (int d = 0; d < 3; d++) {
            int hi = box->hi[d] >= f->domain[d] ? f->domain[d] - 1 : box->hi[d];
            p[d] = (m >> d) & 1 ? hi : box->lo[d];
        }
        p[3] = 1;
        spsw__mat4_apply(f->obj2eye, p, e);
        double x, y;
        if (c->projection == SPSW_PERSPECTIVE) {
            if (e[2] > -1e-9) { behind = 1; break; }
            x = (pj.fl * c->height / c->width) * e[0] / -e[2];
            y = pj.fl * e[1] / -e[2];
        } else {
            x = e[0] / pj.hw;
            y = e[1] / pj.hh;
        }
        double px = (x + 1) * 0.5 * c->width, py = (1 - y) * 0.5 * c->height;
        xmin = fmin(xmin, px); xmax = fmax(xmax, px);
        ymin = fmin(ymin, py); ymax = fmax(ymax, py);
    }
    int x0, x1, y0, y1;
    if (behind) {
        x0 = 0; y0 = 0; x1 = c->width; y1 = c->height;
    } else {
        /* pixel p's ray passes through its centre p + 0.5 */
        /* clamped to the screen before the conversion: a far-off or
         * non-finite corner must not reach (int) */
        x0 = clamp_px(floor(xmin - 1.0), c->width, 0);
        x1 = clamp_px(ceil(xmax + 1.0), c->width, c->width);
        y0 = clamp_px(floor(ymin - 1.0), c->height, 0);
        y1 = clamp_px(ceil(ymax + 1.0), c->height, c->height);
    }
    if (x1 <= x0 || y1 <= y0) *out = (spsw_rect_t){0, 0, 0, 0};
    else *out = (spsw_rect_t){x0, y0, x1 - x0, y1 - y0};
    return SPSW_OK;
}

/* ---------------------------------------------------------------- coverage */
static double cross2(const double o[2], const double a[2], const double b[2])
{
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
}

static int cmp_pt(const void *pa, const void *pb)
{
    const double *a = pa, *b = pb;
    if (a[0] != b[0]) return a[0] < b[0] ? -1 : 1;
    if (a[1] != b[1]) return a[1] < b[1] ? -1 : 1;
    return 0;
}

SPSW_API int spsw_factor_coverage(const spsw_factor_t *f, double edges[SPSW_COVERAGE_EDGES][3])
{
    if (!f || !edges) return 0;
    for (int d = 0; d < 3; d++)
        if (f->domain[d] < 2) return 0; /* not a factorisation of a domain (a bare warp) */
    const int i = f->iaxis, j = f->jaxis, k = f->axis;
    double p[8][2];
    int n = 0;
    for (int a = 0; a < 2; a++) {
        double s, tu, tv;
        spsw__slice_xform(f, a ? f->domain[k] - 1 : 0, &s, &tu, &tv);
        for (int b = 0; b < 4; b++) {
            p[n][0] = s * ((b & 1) ? f->domain[i] - 1 : 0) + tu;
            p[n][1] = s * ((b & 2) ? f->domain[j] - 1 : 0) + tv;
            if (!isfinite(p[n][0]) || !isfinite(p[n][1])) return 0;
            n++;
        }
    }
    /* convex hull, counter-clockwise (Andrew's monotone chain), no collinear points */
    qsort(p, 8, sizeof p[0], cmp_pt);
    double h[16][2];
    int m = 0;
    for (int q = 0; q < 8; q++) {
        while (m >= 2 && cross2(h[m - 2], h[m - 1], p[q]) <= 0) m--;
        memcpy(h[m++], p[q], sizeof p[q]);
    }
    for (int q = 6, lo = m + 1; q >= 0; q--) {
        while (m >= lo && cross2(h[m - 2], h[m - 1], p[q]) <= 0) m--;
        memcpy(h[m++], p[q], sizeof p[q]);
    }
    m--; /* the last point is the first */
    if (m < 3 || m > SPSW_COVERAGE_EDGES) return 0;
    for (int e = 0; e < m; e++) {
        const double *a = h[e], *b = h[(e + 1) % m];
        const double dx = b[0] - a[0], dy = b[1] - a[1], len = sqrt(dx * dx + dy * dy);
        if (!(len > 0)) return 0;
        /* left of a -> b is inside: (dx (v - ay) - dy (u - ax)) / len, over the ramp */
        const double sc = 1.0 / (len * SPSW_COVERAGE_RAMP);
        edges[e][0] = -dy * sc;
        edges[e][1] = dx * sc;
        edges[e][2] = (dy * a[0] - dx * a[1]) * sc;
    }
    return m;
}
