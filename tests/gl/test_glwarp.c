/*
 * test_glwarp.c — the OSMesa warp against a CPU warp, headless.
 *
 * Synthetic planes are checked against ref_warp, an independent double
 * precision implementation of the warp contract written here (inverse warp
 * of the pixel centre, bilinear with 0 outside the rect, premultiplied
 * "over" the background, round to nearest).  Real base planes of
 * brainsmall.den are checked against the core's spsw_warp_cpu (test_volume.c
 * style code at the end of this file).  Tolerance: 2 levels per channel;
 * every comparison prints its measured maximum.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "spsw.h"
#include "spsw_gl.h"

#define TOL 2

/* ------------------------------------------------------------------ helpers */

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

static int g_max_seen; /* largest difference over the whole run */

/* A synthetic premultiplied plane: smooth colour, varying alpha, a hard-edged
 * transparent hole and an opaque stripe; stride in floats (>= 4w). */
static float *make_plane(spsw_plane_t *p, int x, int y, int w, int h, size_t stride)
{
    float *px = calloc((size_t)h * stride + 1, sizeof(float));
    assert_non_null(px);
    for (int j = 0; j < h; j++) {
        for (int i = 0; i < w; i++) {
            float *q = px + (size_t)j * stride + 4 * (size_t)i;
            double fx = (i + 0.5) / w, fy = (j + 0.5) / h;
            double a = 0.15 + 0.85 * (0.5 + 0.5 * sin(7.0 * fx + 3.0 * fy));
            double r = 0.5 + 0.5 * cos(11.0 * fx);
            double g = 0.5 + 0.5 * sin(5.0 * fy + 1.0);
            double b = fx * fy;
            if (fabs(fx - 0.6) < 0.1 && fabs(fy - 0.4) < 0.15)
                a = 0.0; /* hole */
            if (fabs(fy - 0.75) < 0.05)
                a = 1.0, r = 1.0, g = 0.9, b = 0.1; /* stripe */
            q[0] = (float)(r * a);
            q[1] = (float)(g * a);
            q[2] = (float)(b * a);
            q[3] = (float)a;
        }
    }
    p->x = x;
    p->y = y;
    p->w = w;
    p->h = h;
    p->stride = stride;
    p->rgba = px;
    return px;
}

static double ref_fetch(const spsw_plane_t *p, int u, int v, int c)
{
    int lx = u - p->x, ly = v - p->y;
    if (lx < 0 || ly < 0 || lx >= p->w || ly >= p->h)
        return 0.0;
    return p->rgba[(size_t)ly * p->stride + 4 * (size_t)lx + (size_t)c];
}

static uint8_t ref_q(double x)
{
    x = x < 0 ? 0 : x > 1 ? 1 : x;
    return (uint8_t)(x * 255.0 + 0.5);
}

/* The warp contract, in double (see the header of this file). */
static void ref_warp(const double m[9], double cam_w, double cam_h, const spsw_plane_t *p,
                     const float bg[4], uint8_t *out, int width, int height, size_t stride)
{
    double det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
                 m[2] * (m[3] * m[7] - m[4] * m[6]);
    double inv[9] = {
        (m[4] * m[8] - m[5] * m[7]) / det, (m[2] * m[7] - m[1] * m[8]) / det,
        (m[1] * m[5] - m[2] * m[4]) / det, (m[5] * m[6] - m[3] * m[8]) / det,
        (m[0] * m[8] - m[2] * m[6]) / det, (m[2] * m[3] - m[0] * m[5]) / det,
        (m[3] * m[7] - m[4] * m[6]) / det, (m[1] * m[6] - m[0] * m[7]) / det,
        (m[0] * m[4] - m[1] * m[3]) / det,
    };
    double bgp[4] = { 0, 0, 0, 0 };
    if (bg) {
        for (int c = 0; c < 3; c++)
            bgp[c] = (double)bg[c] * bg[3];
        bgp[3] = bg[3];
    }
    for (int py = 0; py < height; py++) {
        for (int px = 0; px < width; px++) {
            double sx = (px + 0.5) * cam_w / width, sy = (py + 0.5) * cam_h / height;
            double uh = inv[0] * sx + inv[1] * sy + inv[2];
            double vh = inv[3] * sx + inv[4] * sy + inv[5];
            double wh = inv[6] * sx + inv[7] * sy + inv[8];
            double col[4] = { 0, 0, 0, 0 };
            if (wh != 0.0 && p->w > 0 && p->h > 0) {
                double u = uh / wh, v = vh / wh;
                if (u > p->x - 2 && u < p->x + p->w + 1 && v > p->y - 2 && v < p->y + p->h + 1) {
                    int u0 = (int)floor(u), v0 = (int)floor(v);
                    double fu = u - u0, fv = v - v0;
                    for (int c = 0; c < 4; c++)
                        col[c] = (1 - fv) * ((1 - fu) * ref_fetch(p, u0, v0, c) +
                                             fu * ref_fetch(p, u0 + 1, v0, c)) +
                                 fv * ((1 - fu) * ref_fetch(p, u0, v0 + 1, c) +
                                       fu * ref_fetch(p, u0 + 1, v0 + 1, c));
                }
            }
            uint8_t *o = out + (size_t)py * stride + 4 * (size_t)px;
            for (int c = 0; c < 4; c++)
                o[c] = ref_q(col[c] + (1.0 - col[3]) * bgp[c]);
        }
    }
}

/* Largest per-channel difference; also counts pixels that differ at all. */
static int max_diff(const uint8_t *a, const uint8_t *b, int width, int height, size_t stride,
                    long *ndiff, int *where)
{
    int m = 0;
    long n = 0;
    for (int y = 0; y < height; y++)
        for (int x = 0; x < width; x++)
            for (int c = 0; c < 4; c++) {
                size_t k = (size_t)y * stride + 4 * (size_t)x + (size_t)c;
                int d = abs((int)a[k] - (int)b[k]);
                if (d)
                    n++;
                if (d > m) {
                    m = d;
                    if (where)
                        where[0] = x, where[1] = y, where[2] = c;
                }
            }
    if (ndiff)
        *ndiff = n;
    return m;
}

static int count_nonbg(const uint8_t *img, int width, int height, size_t stride, const float bg[4])
{
    uint8_t bq[4] = { 0, 0, 0, 0 };
    if (bg)
        for (int c = 0; c < 4; c++)
            bq[c] = ref_q(c < 3 ? (double)bg[c] * bg[3] : bg[3]);
    int n = 0;
    for (int y = 0; y < height; y++)
        for (int x = 0; x < width; x++) {
            const uint8_t *q = img + (size_t)y * stride + 4 * (size_t)x;
            for (int c = 0; c < 4; c++)
                if (abs((int)q[c] - (int)bq[c]) > 1) { /* float vs double rounding of ties */
                    n++;
                    break;
                }
        }
    return n;
}

/* Warp p with m (to a cam_w x cam_h screen, shown at width x height) by GL,
 * by spsw_warp_cpu and by ref_warp; assert GL is within TOL of both. */
static int check_synthetic_cam(spsw_glwarp_t *g, const char *name, const double m[9],
                               const spsw_plane_t *p, const float bg[4], int cam_w, int cam_h,
                               int width, int height, size_t stride)
{
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    memcpy(f.warp, m, sizeof f.warp);
    f.camera.width = cam_w;
    f.camera.height = cam_h;
    size_t n = (size_t)height * stride;
    uint8_t *a = malloc(n), *b = malloc(n), *c = malloc(n);
    assert_non_null(a);
    assert_non_null(b);
    assert_non_null(c);
    memset(a, 0x33, n);
    memset(b, 0x33, n);
    memset(c, 0x33, n);
    double t0 = now_ms();
    int rc = spsw_glwarp_warp(g, &f, p, bg, a, width, height, stride);
    double t1 = now_ms();
    if (rc)
        print_message("glwarp error: %s\n", spsw_glwarp_errmsg(g));
    assert_int_equal(rc, 0);
    assert_int_equal(spsw_warp_cpu(&f, p, bg, c, width, height, stride), 0);
    double t2 = now_ms();
    ref_warp(m, cam_w, cam_h, p, bg, b, width, height, stride);
    long nd = 0;
    int where[3] = { 0, 0, 0 };
    int d = max_diff(a, c, width, height, stride, &nd, where);
    int dref = max_diff(a, b, width, height, stride, NULL, NULL);
    int covered = count_nonbg(c, width, height, stride, bg);
    print_message("  %-32s screen %4dx%-4d plane %4dx%-4d max diff %d vs cpu (%ld channels "
                  "differ), %d vs ref; %d px drawn; gl %.2f ms cpu %.2f ms\n",
                  name, width, height, p->w, p->h, d, nd, dref, covered, t1 - t0, t2 - t1);
    if (d > TOL)
        print_message("  worst at (%d,%d) channel %d: gl %d cpu %d\n", where[0], where[1],
                      where[2], a[(size_t)where[1] * stride + 4 * (size_t)where[0] + where[2]],
                      c[(size_t)where[1] * stride + 4 * (size_t)where[0] + where[2]]);
    if (d > g_max_seen)
        g_max_seen = d;
    assert_true(d <= TOL);
    assert_true(dref <= TOL);
    free(a);
    free(b);
    free(c);
    return d;
}

static int check_synthetic(spsw_glwarp_t *g, const char *name, const double m[9],
                           const spsw_plane_t *p, const float bg[4], int width, int height,
                           size_t stride)
{
    return check_synthetic_cam(g, name, m, p, bg, width, height, width, height, stride);
}

/* Affine matrix: screen = s * R(theta) * (u - cu, v - cv) + (cx, cy). */
static void affine(double m[9], double s, double theta_deg, double cu, double cv, double cx,
                   double cy)
{
    double t = theta_deg * M_PI / 180.0, c = cos(t) * s, sn = sin(t) * s;
    m[0] = c;
    m[1] = -sn;
    m[2] = cx - c * cu + sn * cv;
    m[3] = sn;
    m[4] = c;
    m[5] = cy - sn * cu - c * cv;
    m[6] = 0;
    m[7] = 0;
    m[8] = 1;
}

/* The affine rows over w = 1 + pu (u - cu) + pv (v - cv): (cu, cv) still maps
 * to (cx, cy), and the scale falls off along (pu, pv) as under perspective. */
static void projective(double m[9], double s, double theta_deg, double cu, double cv, double cx,
                       double cy, double pu, double pv)
{
    affine(m, s, theta_deg, cu, cv, cx, cy);
    m[6] = pu;
    m[7] = pv;
    m[8] = 1.0 - pu * cu - pv * cv;
}

/* -------------------------------------------------------------- fixtures */

static int setup_gl(void **state)
{
    spsw_glwarp_t *g = NULL;
    char err[256];
    int rc = spsw_glwarp_create(&g, NULL, err, sizeof err);
    if (rc) {
        print_message("spsw_glwarp_create: %s (%s)\n", err, spsw_strerror(rc));
        return -1;
    }
    *state = g;
    return 0;
}

static int teardown_gl(void **state)
{
    spsw_glwarp_destroy(*state);
    return 0;
}

/* ------------------------------------------------------------------ tests */

static void test_create_info(void **state)
{
    (void)state;
    spsw_glwarp_t *g = NULL;
    char err[256] = "x";
    assert_int_equal(spsw_glwarp_create(&g, NULL, err, sizeof err), 0);
    assert_non_null(g);
    assert_string_equal(err, "");
    assert_string_equal(spsw_glwarp_errmsg(g), "");
    spsw_glwarp_info_t info;
    assert_int_equal(spsw_glwarp_get_info(g, &info), 0);
    print_message("  GL: %s | %s | texture %s | max texture %d | max screen %d\n", info.renderer,
                  info.version, info.texture_format, info.max_texture_size, info.max_screen_size);
    assert_true(info.max_texture_size >= 64);
    assert_true(info.max_screen_size >= 64);
    assert_int_equal(spsw_glwarp_get_info(NULL, &info), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_get_info(g, NULL), SPSW_EINVAL);
    spsw_glwarp_destroy(g);
    spsw_glwarp_destroy(NULL);
    assert_non_null(spsw_glwarp_errmsg(NULL));

    /* Two live contexts used alternately on one thread. */
    spsw_glwarp_t *g1 = NULL, *g2 = NULL;
    assert_int_equal(spsw_glwarp_create(&g1, NULL, NULL, 0), 0);
    assert_int_equal(spsw_glwarp_create(&g2, NULL, NULL, 0), 0);
    spsw_plane_t p;
    float *px = make_plane(&p, 0, 0, 40, 30, 160);
    double m[9];
    affine(m, 1.3, 20, 20, 15, 32, 24);
    for (int k = 0; k < 2; k++) {
        check_synthetic(g1, "two contexts, first", m, &p, NULL, 64, 48, 256);
        check_synthetic(g2, "two contexts, second", m, &p, NULL, 50, 40, 200);
    }
    spsw_glwarp_destroy(g1);
    check_synthetic(g2, "after destroying the other", m, &p, NULL, 64, 48, 256);
    spsw_glwarp_destroy(g2);
    free(px);
}

/* spsw_glwarp_create_alloc takes the object's memory from the allocator. */
typedef struct { int allocs, frees; } gl_counts_t;
static void *gl_count_alloc(void *o, size_t n) { ((gl_counts_t *)o)->allocs++; return malloc(n); }
static void gl_count_free(void *o, void *p) { if (p) ((gl_counts_t *)o)->frees++; free(p); }

static void test_create_alloc(void **state)
{
    (void)state;
    gl_counts_t c = { 0, 0 };
    spsw_allocator_t a = { gl_count_alloc, gl_count_free, &c };
    spsw_glwarp_t *g = NULL;
    char err[256] = "";
    int rc = spsw_glwarp_create_alloc(&g, NULL, &a, err, sizeof err);
    if (rc) fail_msg("create_alloc: %s", err);
    assert_true(c.allocs >= 1);
    spsw_glwarp_destroy(g);
    assert_int_equal(c.frees, c.allocs);
}

static void test_create_errors(void **state)
{
    (void)state;
    char err[256] = "";
    assert_int_equal(spsw_glwarp_create(NULL, NULL, err, sizeof err), SPSW_EINVAL);
    assert_non_null(strstr(err, "out is NULL")); /* names the problem, not just any text */
    spsw_glwarp_t *g = (spsw_glwarp_t *)&err;
    spsw_glwarp_opts_t o;
    memset(&o, 0, sizeof o);
    o.reserved[2] = 1;
    err[0] = 0;
    assert_int_equal(spsw_glwarp_create(&g, &o, err, sizeof err), SPSW_EINVAL);
    assert_null(g);
    assert_non_null(strstr(err, "reserved"));
    o.reserved[2] = 0;
    o.threads = 100000;
    assert_int_equal(spsw_glwarp_create(&g, &o, err, sizeof err), SPSW_EINVAL);
    assert_null(g);
    /* errlen 0 / err NULL are accepted */
    assert_int_equal(spsw_glwarp_create(&g, &o, NULL, 0), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_create(&g, &o, err, 0), SPSW_EINVAL);
}

static void test_warp_errors(void **state)
{
    spsw_glwarp_t *g = *state;
    spsw_plane_t p;
    float *px = make_plane(&p, 0, 0, 8, 8, 32);
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    double id[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
    memcpy(f.warp, id, sizeof id);
    uint8_t img[16 * 16 * 4];
    assert_int_equal(spsw_glwarp_warp(NULL, &f, &p, NULL, img, 16, 16, 64), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_warp(g, NULL, &p, NULL, img, 16, 16, 64), SPSW_EINVAL);
    assert_non_null(strstr(spsw_glwarp_errmsg(g), "NULL pointer"));
    assert_int_equal(spsw_glwarp_warp(g, &f, NULL, NULL, img, 16, 16, 64), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, NULL, 16, 16, 64), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 0, 16, 64), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 16, -1, 64), SPSW_EINVAL);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 16, 16, 63), SPSW_EINVAL);
    spsw_plane_t bad = p;
    bad.stride = 31;
    assert_int_equal(spsw_glwarp_warp(g, &f, &bad, NULL, img, 16, 16, 64), SPSW_EINVAL);
    bad = p;
    bad.rgba = NULL;
    assert_int_equal(spsw_glwarp_warp(g, &f, &bad, NULL, img, 16, 16, 64), SPSW_EINVAL);
    f.warp[0] = 0; /* singular: rows 0 and ... */
    f.warp[1] = 0;
    f.warp[2] = 0;
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 16, 16, 64), SPSW_EINVAL);
    assert_non_null(strstr(spsw_glwarp_errmsg(g), "singular"));
    memcpy(f.warp, id, sizeof id);
    f.warp[4] = NAN;
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 16, 16, 64), SPSW_EINVAL);
    /* still works afterwards, and the message is cleared */
    memcpy(f.warp, id, sizeof id);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 16, 16, 64), 0);
    assert_string_equal(spsw_glwarp_errmsg(g), "");
    free(px);
}

static void test_texture_limit(void **state)
{
    spsw_glwarp_t *g = *state;
    spsw_glwarp_info_t info;
    assert_int_equal(spsw_glwarp_get_info(g, &info), 0);
    int n = info.max_texture_size + 1;
    spsw_plane_t p = { 0, 0, n, 1, 4 * (size_t)n, calloc(4 * (size_t)n, sizeof(float)) };
    assert_non_null(p.rgba);
    for (int i = 0; i < n; i++)
        p.rgba[4 * i + 3] = p.rgba[4 * i] = (float)(i % 7) / 7.0f;
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    f.camera.width = f.camera.height = 8;
    /* squeezed so that all of it is on the screen: too large */
    f.warp[0] = 8.0 / n;
    f.warp[4] = f.warp[8] = 1;
    uint8_t img[8 * 8 * 4];
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 8, 8, 32), SPSW_ERANGE);
    print_message("  %s\n", spsw_glwarp_errmsg(g));
    assert_non_null(strstr(spsw_glwarp_errmsg(g), "texture limit"));
    /* the same plane at scale 1: only 8 + a few texels reach the screen and
     * are uploaded, so it works (and matches the CPU) */
    double id[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
    check_synthetic(g, "over the limit, mostly off-screen", id, &p, NULL, 8, 8, 32);
    p.w = 1; /* a tall one */
    p.h = n;
    p.stride = 4;
    f.warp[0] = 1;
    f.warp[4] = 8.0 / n;
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 8, 8, 32), SPSW_ERANGE);
    free(p.rgba);
    /* screen beyond the render-target limit */
    int sw = info.max_screen_size + 1;
    uint8_t *wide = malloc(4 * (size_t)sw);
    assert_non_null(wide);
    float one[4] = { 0, 0, 0, 0 };
    spsw_plane_t q = { 0, 0, 1, 1, 4, one };
    assert_int_equal(spsw_glwarp_warp(g, &f, &q, NULL, wide, sw, 1, 4 * (size_t)sw), SPSW_ERANGE);
    assert_non_null(strstr(spsw_glwarp_errmsg(g), "render-target limit"));
    free(wide);
    /* the context is still good */
    uint8_t small[4 * 4 * 4];
    assert_int_equal(spsw_glwarp_warp(g, &f, &q, NULL, small, 4, 4, 16), 0);
}

static void test_synthetic_views(void **state)
{
    spsw_glwarp_t *g = *state;
    spsw_plane_t p;
    float *px = make_plane(&p, 0, 0, 96, 80, 4 * 96);
    double m[9];
    const float bg[4] = { 0.1f, 0.2f, 0.3f, 1.0f };
    affine(m, 1.0, 0, 48, 40, 64, 64);
    check_synthetic(g, "identity-like", m, &p, bg, 128, 128, 512);
    affine(m, 1.0, 45, 48, 40, 64, 64);
    check_synthetic(g, "rotation 45", m, &p, bg, 128, 128, 512);
    affine(m, 2.7, 30, 48, 40, 128, 128);
    check_synthetic(g, "magnify 2.7 (plane smaller)", m, &p, bg, 256, 256, 1024);
    affine(m, 0.35, -60, 48, 40, 20, 16);
    check_synthetic(g, "minify 0.35 (plane larger)", m, &p, bg, 40, 32, 160);
    double sh[9] = { 1.0, 0.7, 3.0, 0.2, 1.1, -5.0, 0, 0, 1 };
    check_synthetic(g, "shear", sh, &p, bg, 200, 120, 800);
    projective(m, 1.5, 10, 48, 40, 100, 100, 0.004, 0.002);
    check_synthetic(g, "mild perspective", m, &p, bg, 200, 200, 800);
    projective(m, 1.5, 35, 48, 40, 100, 100, 0.015, -0.009);
    check_synthetic(g, "strong perspective", m, &p, bg, 200, 200, 800);
    projective(m, 2.0, 80, 48, 40, 100, 100, 0.0, 0.0235);
    check_synthetic(g, "grazing perspective", m, &p, bg, 200, 200, 800);
    /* the w = 0 line crosses the plane: both halves of the projective map */
    projective(m, 1.0, 0, 48, 40, 100, 100, 0.03, 0.0);
    check_synthetic(g, "horizon through the plane", m, &p, bg, 200, 200, 800);
    /* zoomed in: only a part of a large plane reaches the screen (the warp
     * uploads just that part); cuts pass near every screen edge */
    float *big = make_plane(&p, -40, 25, 700, 520, 4 * 700);
    affine(m, 3.1, 20, 300, 280, 100, 80);
    check_synthetic(g, "zoomed in, affine", m, &p, bg, 200, 160, 800);
    projective(m, 2.5, -35, 100, 400, 100, 80, 0.003, -0.002);
    check_synthetic(g, "zoomed in, perspective", m, &p, bg, 200, 160, 800);
    projective(m, 0.8, 10, 300, 300, 100, 80, 0.0, 0.012);
    check_synthetic(g, "zoomed in, horizon on screen", m, &p, bg, 200, 160, 800);
    affine(m, 1.0, 0, 300, 300, -2000, 80);
    check_synthetic(g, "plane entirely off-screen", m, &p, bg, 200, 160, 800);
    affine(m, 400.0, 33, 301.3, 299.6, 32, 32);
    check_synthetic(g, "magnified 400x", m, &p, bg, 64, 64, 256);
    projective(m, 150.0, -12, 123.4, 321.1, 32, 32, 0.05, 0.02);
    check_synthetic(g, "magnified 150x, perspective", m, &p, bg, 64, 64, 256);
    affine(m, 1.0 / 9.0, 5, 300, 300, 32, 32);
    check_synthetic(g, "minified 9x", m, &p, bg, 64, 64, 256);
    free(big);
    p.x = p.y = 0;
    p.w = 96;
    p.h = 80;
    p.stride = 4 * 96;
    p.rgba = px;
    /* every corner at w < 0: the same map with the opposite sign */
    affine(m, 1.3, 15, 48, 40, 64, 64);
    for (int i = 0; i < 9; i++)
        m[i] = -m[i];
    check_synthetic(g, "negated matrix", m, &p, bg, 128, 128, 512);
    free(px);
}

static void test_edge_cases(void **state)
{
    spsw_glwarp_t *g = *state;
    spsw_plane_t p;
    double m[9];
    const float opaque[4] = { 0.9f, 0.5f, 0.2f, 1.0f };
    const float half[4] = { 0.2f, 0.8f, 1.0f, 0.4f };

    /* non-square plane and screen, partial plane away from the origin */
    float *px = make_plane(&p, 37, -12, 150, 23, 4 * 150);
    affine(m, 1.2, 25, 37 + 75, -12 + 11, 111, 35);
    check_synthetic(g, "non-square, partial at (37,-12)", m, &p, opaque, 223, 71, 4 * 223);
    free(px);

    /* a 1-pixel-wide and a 1-pixel-high footprint */
    px = make_plane(&p, 5, 3, 1, 60, 4);
    affine(m, 1.0, 0, 5, 33, 31.5, 40);
    check_synthetic(g, "1 pixel wide", m, &p, opaque, 64, 80, 256);
    affine(m, 3.3, 17, 5, 33, 32, 40);
    check_synthetic(g, "1 pixel wide, magnified", m, &p, half, 64, 80, 256);
    free(px);
    px = make_plane(&p, 0, 0, 70, 1, 280);
    affine(m, 1.0, 90, 35, 0, 20, 40);
    check_synthetic(g, "1 pixel high, turned 90", m, &p, NULL, 40, 80, 160);
    free(px);
    px = make_plane(&p, 0, 0, 1, 1, 4);
    px[0] = 0.3f, px[1] = 0.6f, px[2] = 0.1f, px[3] = 0.8f; /* (make_plane's hole) */
    affine(m, 4.0, 0, 0, 0, 8, 8);
    check_synthetic(g, "1x1 plane", m, &p, half, 16, 16, 64);
    free(px);

    /* plane much larger than the screen, and much smaller */
    px = make_plane(&p, 0, 0, 900, 700, 4 * 900);
    affine(m, 1.0, 12, 450, 350, 60, 50);
    check_synthetic(g, "plane larger than the screen", m, &p, opaque, 120, 100, 480);
    free(px);
    px = make_plane(&p, 0, 0, 6, 4, 24);
    affine(m, 1.0, 0, 3, 2, 150, 150);
    check_synthetic(g, "plane smaller than the screen", m, &p, opaque, 300, 300, 1200);
    free(px);

    /* output size differs from the camera's screen: shown scaled */
    px = make_plane(&p, 0, 0, 60, 45, 240);
    affine(m, 2.0, 15, 30, 22, 100, 75);
    check_synthetic_cam(g, "camera 200x150 shown at 90x70", m, &p, half, 200, 150, 90, 70, 360);
    check_synthetic_cam(g, "camera 200x150 shown at 333x250", m, &p, half, 200, 150, 333, 250,
                        4 * 333);
    free(px);

    /* odd strides on both sides (not multiples of 4 floats / 4 bytes) */
    px = make_plane(&p, 2, 2, 33, 41, 4 * 33 + 3);
    affine(m, 1.7, 33, 18, 22, 40, 37);
    check_synthetic(g, "odd strides", m, &p, half, 81, 75, 4 * 81 + 5);
    free(px);

    /* backgrounds: NULL (transparent), opaque, semi-transparent, white */
    px = make_plane(&p, 0, 0, 50, 50, 200);
    affine(m, 1.0, 20, 25, 25, 40, 40);
    const float white[4] = { 1, 1, 1, 1 };
    check_synthetic(g, "background NULL", m, &p, NULL, 80, 80, 320);
    check_synthetic(g, "background opaque", m, &p, opaque, 80, 80, 320);
    check_synthetic(g, "background alpha 0.4", m, &p, half, 80, 80, 320);
    check_synthetic(g, "background white", m, &p, white, 80, 80, 320);
    /* The background really is there: a corner pixel is the bg (+-1 for ties). */
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    memcpy(f.warp, m, sizeof m);
    f.camera.width = f.camera.height = 80;
    uint8_t img[80 * 80 * 4];
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, half, img, 80, 80, 320), 0);
    assert_true(abs(img[0] - ref_q(0.2 * 0.4)) <= 1);
    assert_true(abs(img[1] - ref_q(0.8 * 0.4)) <= 1);
    assert_true(abs(img[2] - ref_q(1.0 * 0.4)) <= 1);
    assert_true(abs(img[3] - ref_q(0.4)) <= 1);
    assert_int_equal(spsw_glwarp_warp(g, &f, &p, NULL, img, 80, 80, 320), 0);
    assert_int_equal(img[0] | img[1] | img[2] | img[3], 0);
    free(px);

    /* an empty plane gives the plain background */
    spsw_plane_t e = { 10, 10, 0, 0, 0, NULL };
    memset(img, 7, sizeof img);
    assert_int_equal(spsw_glwarp_warp(g, &f, &e, opaque, img, 80, 80, 320), 0);
    assert_int_equal(count_nonbg(img, 80, 80, 320, opaque), 0);
}

/* Sizes change from call to call on one context (render target and texture
 * reallocated), and the output must not depend on the history. */
static void test_resize(void **state)
{
    spsw_glwarp_t *g = *state;
    static const int sizes[][4] = {
        { 64, 64, 30, 30 }, { 300, 120, 30, 30 }, { 300, 120, 200, 17 },
        { 17, 300, 5, 90 }, { 64, 64, 30, 30 }, { 512, 512, 400, 380 },
        { 1, 1, 1, 1 },     { 64, 64, 30, 30 },
    };
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++) {
        spsw_plane_t p;
        float *px = make_plane(&p, 0, 0, sizes[i][2], sizes[i][3], 4 * (size_t)sizes[i][2]);
        double m[9];
        affine(m, (double)sizes[i][0] / sizes[i][2] * 0.8, 10.0 * (double)i, sizes[i][2] / 2.0,
               sizes[i][3] / 2.0, sizes[i][0] / 2.0, sizes[i][1] / 2.0);
        char name[64];
        snprintf(name, sizeof name, "resize step %zu", i);
        check_synthetic(g, name, m, &p, NULL, sizes[i][0], sizes[i][1], 4 * (size_t)sizes[i][0]);
        free(px);
    }
}

/* Distinct objects on distinct threads at the same time. */
typedef struct conc_arg {
    int seed, rc, worst;
} conc_arg_t;

static void *conc_main(void *p)
{
    conc_arg_t *a = p;
    spsw_glwarp_t *g = NULL;
    a->rc = spsw_glwarp_create(&g, NULL, NULL, 0);
    if (a->rc)
        return NULL;
    spsw_plane_t pl;
    float *px = make_plane(&pl, a->seed, -a->seed, 70 + a->seed, 50, 4 * (size_t)(70 + a->seed));
    uint8_t *x = malloc(160 * 120 * 4), *y = malloc(160 * 120 * 4);
    for (int i = 0; i < 25 && !a->rc && x && y; i++) {
        spsw_factor_t f;
        memset(&f, 0, sizeof f);
        projective(f.warp, 1.1 + 0.02 * i, 7.0 * i + a->seed, pl.x + 35, pl.y + 25, 80, 60,
                   0.0005 * i, -0.0003 * i);
        f.camera.width = 160;
        f.camera.height = 120;
        a->rc = spsw_glwarp_warp(g, &f, &pl, NULL, x, 160, 120, 640);
        if (!a->rc)
            a->rc = spsw_warp_cpu(&f, &pl, NULL, y, 160, 120, 640);
        int d = max_diff(x, y, 160, 120, 640, NULL, NULL);
        a->worst = d > a->worst ? d : a->worst;
    }
    if (!x || !y)
        a->rc = SPSW_ENOMEM;
    free(x);
    free(y);
    free(px);
    spsw_glwarp_destroy(g);
    return NULL;
}

static void test_concurrent(void **state)
{
    (void)state;
    pthread_t t[3];
    conc_arg_t a[3];
    for (int i = 0; i < 3; i++) {
        a[i].seed = 3 * i;
        a[i].rc = 0;
        a[i].worst = 0;
        assert_int_equal(pthread_create(&t[i], NULL, conc_main, &a[i]), 0);
    }
    for (int i = 0; i < 3; i++) {
        pthread_join(t[i], NULL);
        print_message("  thread %d: rc %d, max diff %d over 25 frames\n", i, a[i].rc, a[i].worst);
        assert_int_equal(a[i].rc, 0);
        assert_true(a[i].worst <= TOL);
        if (a[i].worst > g_max_seen)
            g_max_seen = a[i].worst;
    }
}

/* One object handed from thread to thread (a server warping from a worker):
 * create here, warp on another thread, then here again. */
typedef struct mig_arg {
    spsw_glwarp_t *g;
    const spsw_plane_t *p;
    const double *m;
    int rc, d;
} mig_arg_t;

static int mig_frame(spsw_glwarp_t *g, const spsw_plane_t *p, const double *m, int *d)
{
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    memcpy(f.warp, m, sizeof f.warp);
    f.camera.width = f.camera.height = 96;
    uint8_t x[96 * 96 * 4], y[96 * 96 * 4];
    int rc = spsw_glwarp_warp(g, &f, p, NULL, x, 96, 96, 384);
    if (!rc)
        rc = spsw_warp_cpu(&f, p, NULL, y, 96, 96, 384);
    *d = max_diff(x, y, 96, 96, 384, NULL, NULL);
    return rc;
}

static void *mig_main(void *v)
{
    mig_arg_t *a = v;
    a->rc = mig_frame(a->g, a->p, a->m, &a->d);
    return NULL;
}

static void test_thread_migration(void **state)
{
    spsw_glwarp_t *g = *state;
    spsw_plane_t p;
    float *px = make_plane(&p, 0, 0, 64, 64, 256);
    double m[9];
    projective(m, 1.2, 30, 32, 32, 48, 48, 0.004, 0.001);
    int d = 0;
    assert_int_equal(mig_frame(g, &p, m, &d), 0);
    assert_true(d <= TOL);
    for (int k = 0; k < 3; k++) {
        mig_arg_t a = { g, &p, m, -1, 99 };
        pthread_t t;
        assert_int_equal(pthread_create(&t, NULL, mig_main, &a), 0);
        pthread_join(t, NULL);
        assert_int_equal(a.rc, 0);
        assert_true(a.d <= TOL);
        assert_int_equal(mig_frame(g, &p, m, &d), 0);
        assert_true(d <= TOL);
    }
    print_message("  created on the main thread, warped on 3 other threads and back: ok\n");
    free(px);
}

/* ------------------------------------------------- real volume, real factors */

#include "../testdata.h"

typedef struct vol_fixture {
    spsw_glwarp_t *g;
    spsw_volume_t *vol;
    spsw_tf_t *tf;
    spsw_renderer_t *r;
    int dims[3];
} vol_fixture_t;

static int setup_vol(void **state)
{
    vol_fixture_t *v = calloc(1, sizeof *v);
    if (!v)
        return -1;
    *state = v;
    char err[256] = "";
    const char *brain = td_brain_path();
    if (!brain)
        return 0; /* the tests skip (fail under CI=true) */
    if (spsw_glwarp_create(&v->g, NULL, err, sizeof err)) {
        print_message("spsw_glwarp_create: %s\n", err);
        return -1;
    }
    if (spsw_volume_read(&v->vol, brain, NULL, err, sizeof err)) {
        print_message("spsw_volume_read: %s\n", err);
        return -1;
    }
    spsw_volume_desc_t d;
    double lo, hi;
    if (spsw_volume_get_desc(v->vol, &d) || spsw_volume_minmax(v->vol, &lo, &hi) ||
        spsw_tf_create_default(&v->tf, lo, hi, NULL) || spsw_renderer_create(&v->r, NULL) ||
        spsw_renderer_set_tf(v->r, v->tf))
        return -1;
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    if (spsw_renderer_set_shading(v->r, &sh))
        return -1;
    memcpy(v->dims, d.dims, sizeof v->dims);
    return 0;
}

static int teardown_vol(void **state)
{
    vol_fixture_t *v = *state;
    if (!v)
        return 0;
    spsw_renderer_destroy(v->r);
    spsw_tf_destroy(v->tf);
    spsw_volume_destroy(v->vol);
    spsw_glwarp_destroy(v->g);
    free(v);
    return 0;
}

typedef struct view {
    double az, el, dist, fov;
} view_t;

/* Render `box` (NULL = the whole volume) for a view into its footprint and
 * warp it both ways; returns the maximum difference. */
static int check_view(vol_fixture_t *v, const char *label, const view_t *vw, int width,
                      int height, const spsw_box_t *box_in, const float bg[4])
{
    spsw_camera_t cam;
    spsw_factor_t f;
    assert_int_equal(spsw_camera_orbit(&cam, v->dims, NULL, vw->az, vw->el, vw->dist, vw->fov,
                                       width, height), 0);
    int rc = spsw_factor_compute(&f, &cam, v->dims, NULL);
    if (rc)
        print_message("factor az %g el %g dist %g fov %g: %s\n", vw->az, vw->el, vw->dist,
                      vw->fov, spsw_strerror(rc));
    assert_int_equal(rc, 0);
    spsw_box_t box = { { 0, 0, 0 }, { v->dims[0], v->dims[1], v->dims[2] } };
    if (box_in)
        box = *box_in;
    spsw_rect_t fp;
    assert_int_equal(spsw_box_footprint(&f, &box, &fp), 0);
    spsw_plane_t plane;
    assert_int_equal(spsw_plane_alloc(&plane, &fp, NULL), 0);
    double t0 = now_ms();
    rc = spsw_render_box(v->r, v->vol, &f, &box, &plane);
    if (rc)
        print_message("render: %s\n", spsw_renderer_errmsg(v->r));
    assert_int_equal(rc, 0);
    double t1 = now_ms();
    size_t stride = 4 * (size_t)width, n = stride * (size_t)height;
    uint8_t *a = malloc(n), *c = malloc(n);
    assert_non_null(a);
    assert_non_null(c);
    rc = spsw_glwarp_warp(v->g, &f, &plane, bg, a, width, height, stride);
    if (rc)
        print_message("glwarp: %s\n", spsw_glwarp_errmsg(v->g));
    assert_int_equal(rc, 0);
    double t2 = now_ms();
    assert_int_equal(spsw_warp_cpu(&f, &plane, bg, c, width, height, stride), 0);
    double t3 = now_ms();
    long nd = 0;
    int where[3] = { 0, 0, 0 };
    int d = max_diff(a, c, width, height, stride, &nd, where);
    int drawn = count_nonbg(c, width, height, stride, bg);
    print_message("  %-6s az %6.1f el %5.1f fov %5.1f dist %5.0f axis %d base %3dx%-3d "
                  "plane %3dx%-3d@(%d,%d): max diff %d (%ld ch differ), %5.1f%% drawn; "
                  "render %.0f ms, warp gl %.2f cpu %.2f ms\n",
                  label, vw->az, vw->el, vw->fov, vw->dist, f.axis, f.width, f.height, plane.w,
                  plane.h, plane.x, plane.y, d, nd, 100.0 * drawn / (width * height), t1 - t0,
                  t2 - t1, t3 - t2);
    if (d > TOL)
        print_message("  worst at (%d,%d) channel %d: gl %d cpu %d\n", where[0], where[1],
                      where[2], a[(size_t)where[1] * stride + 4 * (size_t)where[0] + where[2]],
                      c[(size_t)where[1] * stride + 4 * (size_t)where[0] + where[2]]);
    if (d > g_max_seen)
        g_max_seen = d;
    /* not a vacuous comparison: the head covers a good part of the screen */
    assert_true(drawn > width * height / 100);
    assert_true(d <= TOL);
    free(a);
    free(c);
    spsw_plane_free(&plane, NULL);
    return d;
}

static const view_t k_views[] = {
    { 0, 0, 0, 0 },    { 30, 20, 0, 0 },   { 45, 0, 0, 0 },   { 45, 35.26, 0, 0 },
    { 90, 10, 0, 0 },  { 135, -30, 0, 0 }, { 200, 60, 0, 0 }, { 315, 45, 0, 0 },
    { 44.9, 0.2, 0, 0 }, { 10, 89, 0, 0 },
};

static void test_volume_parallel(void **state)
{
    vol_fixture_t *v = *state;
    if (!v->vol)
        SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    const float bg[4] = { 0.05f, 0.1f, 0.2f, 1.0f };
    int worst = 0;
    for (size_t i = 0; i < sizeof k_views / sizeof k_views[0]; i++) {
        int d = check_view(v, "par", &k_views[i], 256, 256, NULL, bg);
        worst = d > worst ? d : worst;
    }
    print_message("  parallel: %zu views, largest difference %d level(s)\n",
                  sizeof k_views / sizeof k_views[0], worst);
}

static void test_volume_perspective(void **state)
{
    vol_fixture_t *v = *state;
    if (!v->vol)
        SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    const float bg[4] = { 0.05f, 0.1f, 0.2f, 1.0f };
    int worst = 0;
    for (size_t i = 0; i < sizeof k_views / sizeof k_views[0]; i++) {
        view_t vw = k_views[i];
        vw.fov = 40;
        int d = check_view(v, "persp", &vw, 256, 256, NULL, bg);
        worst = d > worst ? d : worst;
    }
    /* near-degenerate: wide angle from close by, at and around 45 degrees
     * (principal-axis switch) and at grazing elevation */
    static const view_t hard[] = {
        { 0, 0, 70, 100 },   { 0, 0, 66, 140 },     { 45, 0, 100, 100 },  { 44.5, 1, 95, 110 },
        { 45, 35.26, 120, 100 }, { 30, 80, 50, 120 }, { 60, 44.8, 90, 110 }, { 170, -60, 60, 130 },
    };
    for (size_t i = 0; i < sizeof hard / sizeof hard[0]; i++) {
        int d = check_view(v, "wide", &hard[i], 256, 256, NULL, bg);
        worst = d > worst ? d : worst;
    }
    print_message("  perspective: %zu views, largest difference %d level(s)\n",
                  sizeof k_views / sizeof k_views[0] + sizeof hard / sizeof hard[0], worst);
}

/* Non-square screens, partial planes of a sub-box, transparent background. */
/* The silhouette mask (spsw_factor_coverage): a constant cube under a
 * linear transfer function fills its base plane up to the box, so without
 * the mask in the shader the GL image would keep the one-pixel rim the CPU
 * warp removes (up to 178 levels apart); with it they agree within TOL. */
static void test_volume_silhouette(void **state)
{
    spsw_glwarp_t *g = *state;
    enum { N = 24 };
    float *data = malloc(sizeof(float) * N * N * N);
    assert_non_null(data);
    for (int i = 0; i < N * N * N; i++)
        data[i] = 1.0f;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_F32;
    d.dims[0] = d.dims[1] = d.dims[2] = N;
    d.data = data;
    vol_fixture_t v;
    memset(&v, 0, sizeof v);
    v.g = g;
    memcpy(v.dims, d.dims, sizeof v.dims);
    assert_int_equal(spsw_volume_create(&v.vol, &d, NULL), 0);
    assert_int_equal(spsw_tf_create(&v.tf, 256, 0, 2, NULL), 0);
    const spsw_tf_point_t pt = { 0, 1, 1, 1, 0.05f };
    assert_int_equal(spsw_tf_set_points(v.tf, &pt, 1), 0);
    assert_int_equal(spsw_renderer_create(&v.r, NULL), 0);
    spsw_renderer_set_tf(v.r, v.tf);
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    sh.enabled = 0;
    spsw_renderer_set_shading(v.r, &sh);
    const view_t views[] = { { 0, 0, 0, 0 }, { 30, 20, 0, 0 }, { 200, -35, 0, 0 }, { 30, 20, 0, 35 },
                             { 0, 0, 0, 40 } };
    const float bg[4] = { 0.1f, 0.2f, 0.3f, 1.0f };
    for (size_t i = 0; i < sizeof views / sizeof views[0]; i++)
        check_view(&v, "cube", &views[i], 160, 128, NULL, bg);
    spsw_renderer_destroy(v.r);
    spsw_tf_destroy(v.tf);
    spsw_volume_destroy(v.vol);
    free(data);
}

static void test_volume_partial(void **state)
{
    vol_fixture_t *v = *state;
    if (!v->vol)
        SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    spsw_box_t half = { { v->dims[0] / 2, 0, 0 }, { v->dims[0], v->dims[1], v->dims[2] } };
    spsw_box_t corner = { { 0, v->dims[1] / 3, v->dims[2] / 2 },
                          { v->dims[0] / 2, v->dims[1], v->dims[2] } };
    const view_t a = { 30, 20, 0, 0 }, b = { 120, -25, 0, 35 };
    check_view(v, "half", &a, 320, 200, &half, NULL);
    check_view(v, "half", &b, 200, 320, &half, NULL);
    check_view(v, "corner", &a, 300, 300, &corner, NULL);
    check_view(v, "corner", &b, 160, 90, &corner, NULL);
    const view_t big = { 45, 30, 0, 30 };
    check_view(v, "big", &big, 1024, 768, NULL, NULL);
}

/* --------------------------------------------------- llvmpipe thread count */

static int count_llvmpipe_threads(void)
{
    DIR *d = opendir("/proc/self/task");
    if (!d)
        return -1;
    struct dirent *e;
    int n = 0;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.')
            continue;
        char path[300], comm[64] = "";
        snprintf(path, sizeof path, "/proc/self/task/%s/comm", e->d_name);
        FILE *f = fopen(path, "r");
        if (!f)
            continue;
        if (fgets(comm, sizeof comm, f) && !strncmp(comm, "llvmpipe", 8))
            n++;
        fclose(f);
    }
    closedir(d);
    return n;
}

/* Child mode: create a GL warp with `threads`, exit with the thread count. */
static int thread_probe(int threads)
{
    spsw_glwarp_opts_t o;
    memset(&o, 0, sizeof o);
    o.threads = threads;
    spsw_glwarp_t *g = NULL;
    char err[256];
    if (spsw_glwarp_create(&g, &o, err, sizeof err)) {
        fprintf(stderr, "probe: %s\n", err);
        return 200;
    }
    int n = count_llvmpipe_threads();
    spsw_glwarp_destroy(g);
    return n < 0 ? 201 : n;
}

/* Run this binary again as `test_glwarp MODE ARG` with an extra environment
 * variable (NULL = none); its stdout goes to out.  Returns the exit status,
 * fails the test after 30 s. */
static int run_child(const char *mode, const char *arg, const char *env, char *out, size_t outlen)
{
    int fds[2];
    assert_int_equal(pipe(fds), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        close(fds[0]);
        dup2(fds[1], 1);
        unsetenv("LP_NUM_THREADS"); /* only what the case asks for */
        if (env) {
            char buf[128];
            snprintf(buf, sizeof buf, "%s", env);
            char *eq = strchr(buf, '=');
            if (eq) {
                *eq = 0;
                setenv(buf, eq + 1, 1);
            }
        }
        execl("/proc/self/exe", "test_glwarp", mode, arg, (char *)NULL);
        _exit(202);
    }
    close(fds[1]);
    size_t got = 0;
    int status = 0, done = 0;
    for (int i = 0; i < 3000 && !done; i++) { /* 30 s */
        pid_t r = waitpid(pid, &status, WNOHANG);
        if (r == pid)
            done = 1;
        else {
            struct timespec ts = { 0, 10 * 1000 * 1000 };
            nanosleep(&ts, NULL);
        }
    }
    if (!done) {
        kill(pid, SIGKILL);
        waitpid(pid, &status, 0);
        close(fds[0]);
        fail_msg("child %s %s timed out", mode, arg);
    }
    ssize_t k;
    while (out && got + 1 < outlen && (k = read(fds[0], out + got, outlen - 1 - got)) > 0)
        got += (size_t)k;
    if (out && outlen)
        out[got] = 0;
    close(fds[0]);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/* The caller sets LP_NUM_THREADS (the library never does); env NULL: unset. */
static int run_probe(int threads, const char *env)
{
    char arg[16];
    snprintf(arg, sizeof arg, "%d", threads);
    return run_child("--thread-probe", arg, env, NULL, 0);
}

/* Child mode: create with default options, print the message, exit with -rc. */
static int create_probe(void)
{
    spsw_glwarp_t *g = NULL;
    char err[256] = "";
    int rc = spsw_glwarp_create(&g, NULL, err, sizeof err);
    printf("%s", err);
    spsw_glwarp_destroy(g);
    return -rc;
}

/* A GL too old for the warp (Mesa's version override stands in for a
 * machine whose OSMesa lacks GL 2): create fails with SPSW_ENOGL and a
 * message a server can print before falling back to the CPU warp. */
static void test_create_no_gl2(void **state)
{
    (void)state;
    char out[512];
    int st = run_child("--create-probe", "", "MESA_GL_VERSION_OVERRIDE=1.4", out, sizeof out);
    print_message("  GL 1.4: exit %d, message \"%s\"\n", st, out);
    assert_int_equal(st, -SPSW_ENOGL);
    assert_non_null(strstr(out, "GL warp"));
    assert_non_null(strstr(out, "GL 2.0"));
    st = run_child("--create-probe", "", NULL, out, sizeof out);
    assert_int_equal(st, 0);
}

static void test_threads(void **state)
{
    (void)state;
    static const int asks[][2] = { { 1, 1 }, { 3, 3 }, { -1, 0 } };
    for (size_t i = 0; i < sizeof asks / sizeof asks[0]; i++) {
        char env[32];
        snprintf(env, sizeof env, "LP_NUM_THREADS=%d", asks[i][1]);
        int n = run_probe(asks[i][0], env);
        print_message("  %s, opts.threads = %d -> %d llvmpipe threads\n", env, asks[i][0], n);
        assert_int_equal(n, asks[i][1]);
    }
    /* the library does not set it: a count the environment does not say is refused */
    assert_int_equal(run_probe(3, NULL), 200);
    assert_int_equal(run_probe(3, "LP_NUM_THREADS=2"), 200);
    assert_int_equal(run_probe(0, "LP_NUM_THREADS=2"), 2); /* 0: the environment's */
}

int main(int argc, char **argv)
{
    if (argc == 3 && !strcmp(argv[1], "--thread-probe"))
        return thread_probe(atoi(argv[2]));
    if (argc == 3 && !strcmp(argv[1], "--create-probe"))
        return create_probe();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create_info),
        cmocka_unit_test(test_create_errors),
        cmocka_unit_test(test_create_alloc),
        cmocka_unit_test_setup_teardown(test_warp_errors, setup_gl, teardown_gl),
        cmocka_unit_test_setup_teardown(test_texture_limit, setup_gl, teardown_gl),
        cmocka_unit_test_setup_teardown(test_synthetic_views, setup_gl, teardown_gl),
        cmocka_unit_test_setup_teardown(test_edge_cases, setup_gl, teardown_gl),
        cmocka_unit_test_setup_teardown(test_resize, setup_gl, teardown_gl),
        cmocka_unit_test_setup_teardown(test_volume_parallel, setup_vol, teardown_vol),
        cmocka_unit_test_setup_teardown(test_volume_perspective, setup_vol, teardown_vol),
        cmocka_unit_test_setup_teardown(test_volume_partial, setup_vol, teardown_vol),
        cmocka_unit_test_setup_teardown(test_volume_silhouette, setup_gl, teardown_gl),
        cmocka_unit_test(test_concurrent),
        cmocka_unit_test_setup_teardown(test_thread_migration, setup_gl, teardown_gl),
        cmocka_unit_test(test_create_no_gl2),
        cmocka_unit_test(test_threads),
    };
    int rc = cmocka_run_group_tests_name("glwarp", tests, NULL, NULL);
    printf("glwarp: largest GL-vs-CPU difference over all comparisons: %d level(s)\n", g_max_seen);
    return rc;
}
