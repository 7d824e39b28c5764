/* Named views (orientation-aware cameras) and framing the visible part of a
 * volume (--fit).  Nothing here renders: these functions only produce
 * cameras and boxes that the rest of the core consumes. */
#include <ctype.h>
#include <float.h>
#include <math.h>
#include <string.h>
#include <strings.h>

#include "internal.h"

/* ---------------------------------------------------------------- names */

/* A named view: the side the eye is on and the screen's up direction, both
 * in the frame the name is written in (RAS+ for the anatomical names, the
 * volume's own world frame for the axis names). */
typedef struct view_def {
    const char *name;
    int anatomical;
    double side[3];
    double up[3];
} view_def_t;

static const view_def_t views[] = {
    {"anterior", 1, {0, 1, 0}, {0, 0, 1}},
    {"posterior", 1, {0, -1, 0}, {0, 0, 1}},
    {"left", 1, {-1, 0, 0}, {0, 0, 1}},
    {"right", 1, {1, 0, 0}, {0, 0, 1}},
    {"superior", 1, {0, 0, 1}, {0, 1, 0}},
    {"inferior", 1, {0, 0, -1}, {0, 1, 0}},
    {"+x", 0, {1, 0, 0}, {0, 0, 1}},
    {"-x", 0, {-1, 0, 0}, {0, 0, 1}},
    {"+y", 0, {0, 1, 0}, {0, 0, 1}},
    {"-y", 0, {0, -1, 0}, {0, 0, 1}},
    {"+z", 0, {0, 0, 1}, {0, 1, 0}},
    {"-z", 0, {0, 0, -1}, {0, 1, 0}},
};
#define NVIEWS ((int)(sizeof views / sizeof views[0]))

static const char *const view_names[NVIEWS + 1] = {
    "anterior", "posterior", "left", "right", "superior", "inferior",
    "+x", "-x", "+y", "-y", "+z", "-z", NULL};

SPSW_API const char *const *spsw_view_names(void) { return view_names; }

static const view_def_t *find_view(const char *name)
{
    if (!name) return NULL;
    char buf[16];
    size_t n = strlen(name);
    if (n == 0 || n >= sizeof buf) return NULL;
    /* "x" is "+x" */
    if (n == 1 && strchr("xyzXYZ", name[0])) {
        buf[0] = '+';
        buf[1] = name[0];
        buf[2] = 0;
        name = buf;
    }
    for (int k = 0; k < NVIEWS; k++)
        if (!strcasecmp(name, views[k].name)) return &views[k];
    return NULL;
}

SPSW_API int spsw_view_is_anatomical(const char *name)
{
    const view_def_t *v = find_view(name);
    return v ? v->anatomical : -1;
}

/* ---------------------------------------------------------------- frames */

static double det3(const double m[3][3])
{
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
           m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/* w solving A w = r, where A's column i is axes[i] (the world direction of
 * array axis i): the volume-frame vector that points along the RAS+ vector
 * r.  0, or -1 when A is singular or not finite. */
static int solve_axes(const double axes[3][3], const double r[3], double w[3])
{
    double A[3][3];
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < 3; i++) {
            if (!isfinite(axes[i][k])) return -1;
            A[k][i] = axes[i][k];
        }
    double d = det3(A);
    /* the columns are unit vectors for every reader; a tiny determinant means
     * two of them (nearly) coincide */
    if (!(fabs(d) > 1e-9)) return -1;
    for (int c = 0; c < 3; c++) {
        double M[3][3];
        memcpy(M, A, sizeof M);
        for (int k = 0; k < 3; k++) M[k][c] = r[k];
        w[c] = det3(M) / d;
    }
    return 0;
}

static int unit3(double v[3])
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 1e-12) || !isfinite(n)) return -1;
    for (int i = 0; i < 3; i++) v[i] /= n;
    return 0;
}

static void cross(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* The frame of a view given by the side the eye is on and the screen's up,
 * both in the RAS+ frame when `anatomical` (mapped through axes, NULL = the
 * identity), else in the volume's frame.  See spsw_view_frame. */
static int frame_of(const double side[3], const double upv[3], int anatomical, const double axes[3][3],
                    double eye_dir[3], double up[3], double right[3])
{
    /* the screen's right in the name's frame: (view direction) x up, the
     * view direction being -side */
    const double f[3] = {-side[0], -side[1], -side[2]};
    double r[3];
    cross(f, upv, r);
    if (anatomical && axes) {
        if (solve_axes(axes, side, eye_dir) < 0 || solve_axes(axes, upv, up) < 0 || solve_axes(axes, r, right) < 0)
            return SPSW_EINVAL;
    } else {
        memcpy(eye_dir, side, 3 * sizeof *side);
        memcpy(up, upv, 3 * sizeof *upv);
        memcpy(right, r, sizeof r);
    }
    if (unit3(eye_dir) < 0) return SPSW_EINVAL;
    /* up made perpendicular to the view (an oblique or sheared orientation
     * leaves them slightly off) */
    double d = dot(up, eye_dir);
    for (int i = 0; i < 3; i++) up[i] -= d * eye_dir[i];
    if (unit3(up) < 0) return SPSW_EINVAL;
    /* right: perpendicular to both, on the side the orientation maps the
     * name's right to: (view direction) x up for a right-handed orientation,
     * the opposite for a left-handed one (a mirror) */
    const double fd[3] = {-eye_dir[0], -eye_dir[1], -eye_dir[2]};
    double rr[3];
    cross(fd, up, rr);
    const double s = dot(rr, right) < 0 ? -1.0 : 1.0;
    for (int i = 0; i < 3; i++) right[i] = s * rr[i];
    return SPSW_OK;
}

SPSW_API int spsw_view_frame(const char *name, const double axes[3][3], double eye_dir[3], double up[3],
                             double right[3])
{
    if (!eye_dir || !up || !right) return SPSW_EINVAL;
    const view_def_t *v = find_view(name);
    if (!v) return SPSW_EINVAL;
    return frame_of(v->side, v->up, v->anatomical, axes, eye_dir, up, right);
}

static int check_view_args(const spsw_camera_t *cam, const int domain[3], const double spacing[3],
                           double distance, double fov_deg)
{
    if (!cam || !domain || !isfinite(distance)) return SPSW_EINVAL;
    for (int d = 0; d < 3; d++) {
        if (domain[d] < 2) return SPSW_EINVAL;
        if (spacing && !(spacing[d] > 0 && isfinite(spacing[d]))) return SPSW_EINVAL;
    }
    if (fov_deg > 0 && !(fov_deg < 170.0)) return SPSW_EINVAL;
    return SPSW_OK;
}

/* The camera of a frame (spsw_view_frame's vectors), at the distances and
 * screen height of spsw_camera_orbit_axis. */
static int camera_of_frame(spsw_camera_t *cam, const double dir[3], const double up[3], const double right[3],
                           const int domain[3], const double spacing[3], double distance, double fov_deg,
                           int width, int height)
{
    double R = spsw__bounding_radius(domain, spacing);
    if (distance <= 0) distance = fov_deg > 0 ? 1.05 * R / sin(0.5 * fov_deg * M_PI / 180.0) : 3.0 * R;
    double eye[3] = {distance * dir[0], distance * dir[1], distance * dir[2]};
    const double c[3] = {0, 0, 0};
    int rc = spsw_camera_lookat(cam, eye, c, up, fov_deg, 2.1 * R, width, height);
    if (rc < 0) return rc;
    /* a left-handed orientation: the array is the mirror image of the
     * anatomy, so the screen's x is mirrored too (row 0 of the view becomes
     * `right`, the opposite of what look-at made) */
    if (dot(cam->view, right) < 0)
        for (int i = 0; i < 4; i++) cam->view[i] = -cam->view[i] + 0.0;
    return SPSW_OK;
}

SPSW_API int spsw_camera_view(spsw_camera_t *cam, const char *name, const double axes[3][3],
                              const int domain[3], const double spacing[3], double distance,
                              double fov_deg, int width, int height)
{
    int rc = check_view_args(cam, domain, spacing, distance, fov_deg);
    if (rc < 0) return rc;
    double dir[3], up[3], right[3];
    if ((rc = spsw_view_frame(name, axes, dir, up, right)) < 0) return rc;
    return camera_of_frame(cam, dir, up, right, domain, spacing, distance, fov_deg, width, height);
}

SPSW_API int spsw_camera_orbit_superior(spsw_camera_t *cam, const double axes[3][3], const int domain[3],
                                        const double spacing[3], double azimuth, double elevation,
                                        double distance, double fov_deg, int width, int height)
{
    int rc = check_view_args(cam, domain, spacing, distance, fov_deg);
    if (rc < 0) return rc;
    if (!isfinite(azimuth) || !isfinite(elevation)) return SPSW_EINVAL;
    /* spsw_camera_orbit_axis's frame (c, b, a) in RAS+: a = superior, the
     * eye at azimuth 0 on -b = anterior, c = b x a = left */
    static const double C[3] = {-1, 0, 0}, B[3] = {0, -1, 0}, A[3] = {0, 0, 1};
    const double a = azimuth * M_PI / 180.0, e = elevation * M_PI / 180.0;
    const double dl[3] = {sin(a) * cos(e), -cos(a) * cos(e), sin(e)};
    const double ul[3] = {-sin(a) * sin(e), cos(a) * sin(e), cos(e)};
    double side[3], upv[3];
    for (int i = 0; i < 3; i++) {
        side[i] = dl[0] * C[i] + dl[1] * B[i] + dl[2] * A[i];
        upv[i] = ul[0] * C[i] + ul[1] * B[i] + ul[2] * A[i];
    }
    double dir[3], up[3], right[3];
    if ((rc = frame_of(side, upv, 1, axes, dir, up, right)) < 0) return rc;
    return camera_of_frame(cam, dir, up, right, domain, spacing, distance, fov_deg, width, height);
}

/* ---------------------------------------------------------------- fit */

SPSW_API int spsw_volume_visible_box(const spsw_volume_t *v, const spsw_tf_t *tf, spsw_box_t *box)
{
    if (!v || !tf || !box) return SPSW_EINVAL;
    const int last = tf->entries - 1;
    const float vmin = (float)tf->vmin;
    const float scale = (float)((tf->entries - 1) / (tf->vmax - tf->vmin));
    const float *tab = tf->table;
    int lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {-1, -1, -1};
    for (int z = 0; z < v->dims[2]; z++)
        for (int y = 0; y < v->dims[1]; y++) {
            const unsigned char *row = v->data + (ptrdiff_t)y * v->strides[1] + (ptrdiff_t)z * v->strides[2];
            int x0 = -1, x1 = -1;
            for (int x = 0; x < v->dims[0]; x++) {
                const float s = spsw__load(v->dtype, row + (ptrdiff_t)x * v->strides[0]);
                if (!(s >= -FLT_MAX && s <= FLT_MAX)) continue; /* NaN, +-inf: transparent */
                /* the table lookup of spsw__tf_alpha */
                float fi = (s - vmin) * scale, fr;
                int i;
                if (!(fi > 0.0f)) { i = 0; fr = 0.0f; }
                else if (fi >= (float)last) { i = last - 1; fr = 1.0f; }
                else {
                    i = (int)fi;
                    fr = fi - (float)i;
                    if (i >= last) { i = last - 1; fr = 1.0f; }
                }
                const float a0 = tab[4 * i + 3], a1 = tab[4 * (i + 1) + 3];
                if (!(a0 + fr * (a1 - a0) > 0.0f)) continue;
                if (x0 < 0) x0 = x;
                x1 = x;
            }
            if (x0 < 0) continue;
            const int g[3] = {x0, y, z}, h[3] = {x1, y, z};
            for (int d = 0; d < 3; d++) {
                if (g[d] < lo[d]) lo[d] = g[d];
                if (h[d] > hi[d]) hi[d] = h[d];
            }
        }
    if (hi[0] < 0) {
        for (int d = 0; d < 3; d++) {
            box->lo[d] = v->offset[d];
            box->hi[d] = v->offset[d] + v->dims[d];
        }
        return SPSW_ERANGE;
    }
    for (int d = 0; d < 3; d++) {
        box->lo[d] = v->offset[d] + lo[d];
        box->hi[d] = v->offset[d] + hi[d] + 1;
    }
    return SPSW_OK;
}

/* The box's corners, in world units around the domain's centre: lo, hi per
 * axis.  EINVAL for a bad domain, spacing or box. */
static int fit_bounds(const int domain[3], const double spacing[3], const spsw_box_t *box, double lo[3],
                      double hi[3])
{
    for (int d = 0; d < 3; d++) {
        if (domain[d] < 2) return SPSW_EINVAL;
        if (box->hi[d] <= box->lo[d]) return SPSW_EINVAL;
        double sp = spacing ? spacing[d] : 1.0;
        if (!(sp > 0 && isfinite(sp))) return SPSW_EINVAL;
        /* two voxels around the box's voxels: a sample interpolated within
         * one voxel of a visible voxel may be visible, and the warp's
         * bilinear reconstruction spreads a base-plane pixel over one more
         * (at most one voxel beyond the domain) */
        if (box->hi[d] < 1 || box->lo[d] > domain[d] - 1) return SPSW_EINVAL; /* outside the domain */
        double a = fmax(box->lo[d] - 2.0, -1.0), b = fmin(box->hi[d] + 1.0, (double)domain[d]);
        const double c = 0.5 * (domain[d] - 1);
        lo[d] = sp * (a - c);
        hi[d] = sp * (b - c);
    }
    return SPSW_OK;
}

/* Parallel: centre the corners' eye-space extent and fit the height. */
static int fit_parallel(spsw_camera_t *cam, const double P[8][3], double aspect, double margin)
{
    double x0 = DBL_MAX, x1 = -DBL_MAX, y0 = DBL_MAX, y1 = -DBL_MAX;
    for (int k = 0; k < 8; k++) {
        x0 = fmin(x0, P[k][0]); x1 = fmax(x1, P[k][0]);
        y0 = fmin(y0, P[k][1]); y1 = fmax(y1, P[k][1]);
    }
    double h = fmax(y1 - y0, (x1 - x0) / aspect) * (1.0 + margin);
    if (!(h > 0) || !isfinite(h)) return SPSW_ERANGE;
    cam->view[3] -= 0.5 * (x0 + x1);
    cam->view[7] -= 0.5 * (y0 + y1);
    cam->ortho_height = h;
    return SPSW_OK;
}

/* The range [q0, q1] of the corners' projections (p - s) / z on axis ax
 * with the eye moved by s along it. */
static void proj_range(const double P[8][3], int ax, double s, double *q0, double *q1)
{
    *q0 = DBL_MAX;
    *q1 = -DBL_MAX;
    for (int k = 0; k < 8; k++) {
        const double q = (P[k][ax] - s) / -P[k][2];
        *q0 = fmin(*q0, q);
        *q1 = fmax(*q1, q);
    }
}

/* Perspective: move the eye sideways (it keeps its depth, so it stays
 * outside the domain's bounding sphere) until the corners' projections
 * are centred on each screen axis, then narrow (or widen) the field of
 * view to them. */
static int fit_perspective(spsw_camera_t *cam, const double P[8][3], double aspect, double margin)
{
    for (int k = 0; k < 8; k++)
        if (!(-P[k][2] > 1e-9)) return SPSW_EVIEW; /* a corner at or behind the eye */
    double shift[2], half[2];
    for (int ax = 0; ax < 2; ax++) {
        /* g(s) = max + min of (p - s) / z over the corners falls with s from
         * >= 0 at the smallest p to <= 0 at the largest: bisect for 0 */
        double a = DBL_MAX, b = -DBL_MAX, q0, q1;
        for (int k = 0; k < 8; k++) {
            a = fmin(a, P[k][ax]);
            b = fmax(b, P[k][ax]);
        }
        for (int it = 0; it < 100 && b - a > 1e-12 * (fabs(a) + fabs(b) + 1e-300); it++) {
            const double m = 0.5 * (a + b);
            proj_range(P, ax, m, &q0, &q1);
            if (q0 + q1 > 0) a = m;
            else b = m;
        }
        shift[ax] = 0.5 * (a + b);
        proj_range(P, ax, shift[ax], &q0, &q1);
        half[ax] = 0.5 * (q1 - q0);
    }
    const double t = fmax(half[1], half[0] / aspect);
    double fov = 2.0 * atan(t * (1.0 + margin)) * 180.0 / M_PI;
    if (!(fov > 1e-6 && fov < 170.0)) return SPSW_ERANGE;
    cam->view[3] -= shift[0];
    cam->view[7] -= shift[1];
    cam->fov_deg = fov;
    return SPSW_OK;
}

SPSW_API int spsw_camera_fit_box(spsw_camera_t *cam, const int domain[3], const double spacing[3],
                                 const spsw_box_t *box, double margin)
{
    if (!cam || !domain || !box || !(margin >= 0 && margin <= 10)) return SPSW_EINVAL;
    if (cam->width < 1 || cam->height < 1) return SPSW_EINVAL;
    double lo[3], hi[3];
    int rc = fit_bounds(domain, spacing, box, lo, hi);
    if (rc < 0) return rc;
    /* the eight corners in eye space */
    double P[8][3];
    const double *V = cam->view;
    for (int k = 0; k < 8; k++) {
        const double w[3] = {(k & 1) ? hi[0] : lo[0], (k & 2) ? hi[1] : lo[1], (k & 4) ? hi[2] : lo[2]};
        for (int r = 0; r < 3; r++) P[k][r] = V[4 * r] * w[0] + V[4 * r + 1] * w[1] + V[4 * r + 2] * w[2] + V[4 * r + 3];
    }
    const double aspect = (double)cam->width / cam->height;
    if (cam->projection == SPSW_PARALLEL) return fit_parallel(cam, (const double(*)[3])P, aspect, margin);
    return fit_perspective(cam, (const double(*)[3])P, aspect, margin);
}
