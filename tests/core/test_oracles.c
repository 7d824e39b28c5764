/* Oracles that fail when the code is wrong (issue 12), all through the
 * public API:
 *   - opacity of a constant-density slab under perspective and uneven
 *     spacing, against the analytic 1 - (1 - a)^(L / d0) (d0 = 1 world unit);
 *   - the CPU warp against an independent reference warp written here;
 *   - an allocation-failure sweep over every allocation of spsw_render_image;
 *   - the worker-thread count leaves the ray caster's image unchanged too. */
#include "testutil.h"

/* ------------------------------------------------------------ slab opacity */

enum { SLAB_N = 41 }; /* odd: the centre (20, 20, 20) is a voxel */

typedef struct slab {
    float *data;
    spsw_volume_t *vol;
    spsw_tf_t *tf;
    spsw_renderer_t *r;
    double a0;
} slab_t;

static void slab_init(slab_t *s, const double spacing[3])
{
    const int n = SLAB_N;
    s->data = malloc(sizeof(float) * n * n * n);
    assert_non_null(s->data);
    for (int i = 0; i < n * n * n; i++) s->data[i] = 1.0f;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_F32;
    d.dims[0] = d.dims[1] = d.dims[2] = n;
    for (int k = 0; k < 3; k++) d.spacing[k] = spacing[k];
    d.data = s->data;
    assert_int_equal(spsw_volume_create(&s->vol, &d, NULL), 0);
    s->a0 = 0.02;
    assert_int_equal(spsw_tf_create(&s->tf, 256, 0, 2, NULL), 0);
    spsw_tf_point_t pt = {0, 1, 1, 1, (float)s->a0};
    assert_int_equal(spsw_tf_set_points(s->tf, &pt, 1), 0);
    assert_int_equal(spsw_renderer_create(&s->r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(s->r, s->tf), 0);
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    sh.enabled = 0;
    assert_int_equal(spsw_renderer_set_shading(s->r, &sh), 0);
}

static void slab_free(slab_t *s)
{
    spsw_renderer_destroy(s->r);
    spsw_tf_destroy(s->tf);
    spsw_volume_destroy(s->vol);
    free(s->data);
}

/* Opacity of the ray through the volume centre, and the world distance of
 * one of its samples.  method 0: shear-warp, 1 box; 1: shear-warp, 4 boxes;
 * 2: ray casting with step 0.5 voxel. */
static double slab_centre_alpha(slab_t *s, const double spacing[3], double az, double fov, int method,
                                double *sample_dist)
{
    const int n = SLAB_N, c = (SLAB_N - 1) / 2;
    int dom[3] = {n, n, n};
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, spacing, az, 0, 0, fov, 65, 65), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, spacing), 0);
    spsw_plane_t pl;
    const float step = 0.5f;
    tu_render_plane(s->r, s->vol, &f, method == 1 ? 4 : 1, method == 2, step, &pl);
    /* the centre ray's direction in index space, scaled to one unit of the axis
     * it crosses: shear-warp samples once per slice of the principal axis */
    double dx = sin(az * M_PI / 180.0) / spacing[0], dy = cos(az * M_PI / 180.0) / spacing[1];
    double A;
    if (method == 2) {
        A = pl.rgba[32 * pl.stride + 4 * 32 + 3]; /* screen pixel 32 of 65: the centre */
        /* step voxels of index-space length along the ray, in world units */
        double wx = dx * spacing[0], wy = dy * spacing[1];
        *sample_dist = step * sqrt(wx * wx + wy * wy) / sqrt(dx * dx + dy * dy);
    } else {
        double sc, tu, tv;
        spsw_factor_slice(&f, c, &sc, &tu, &tv);
        int u = (int)llround(sc * c + tu), v = (int)llround(sc * c + tv);
        A = pl.rgba[v * pl.stride + 4 * u + 3];
        /* one slice along the principal axis (y here: checked) */
        assert_int_equal(f.axis, 1);
        double wx = dx / dy * spacing[0], wy = spacing[1];
        *sample_dist = sqrt(wx * wx + wy * wy);
    }
    spsw_plane_free(&pl, NULL);
    return A;
}

/* World length of the centre ray inside the box (azimuth about world z,
 * elevation 0): the nearer of the y faces and the x faces. */
static double slab_path(const double spacing[3], double az)
{
    double t = az * M_PI / 180.0;
    double Y = (SLAB_N - 1) * spacing[1], X = (SLAB_N - 1) * spacing[0];
    double ly = Y / cos(t), lx = sin(t) > 1e-12 ? X / sin(t) : INFINITY;
    return ly < lx ? ly : lx;
}

/* The effective path length of an opacity A: ln(1 - A) / ln(1 - a0).  With
 * the correction right it is L within one sample distance (the samples at
 * both end faces); without it every sample counts d0 whatever its length.
 * The angles and spacings are chosen so that a missing correction is more
 * than 1.1 sample distances off in every case (the margin, 0.1 sample, is
 * for float rounding; see docs/QUALITY.md). */
static void slab_case(const double spacing[3], const double *angles, int na, double fov, const char *what)
{
    slab_t s;
    slab_init(&s, spacing);
    double worst = 0;
    int bad = 0, cases = 0;
    for (int m = 0; m < 3; m++)
        for (int ai = 0; ai < na; ai++) {
            double d;
            double A = slab_centre_alpha(&s, spacing, angles[ai], fov, m, &d);
            double L = slab_path(spacing, angles[ai]);
            assert_true(A > 0.0 && A < 1.0);
            double Lest = log1p(-A) / log1p(-s.a0);
            double err = fabs(Lest - L) / d;
            if (err > worst) worst = err;
            cases++;
            if (err > 1.1) {
                bad++;
                fprintf(stderr, "slab %s fov %g angle %g method %d: opacity %.5f (path %.3f) expected %.5f "
                        "(path %.3f, sample %.3f)\n", what, fov, angles[ai], m, A, Lest,
                        1 - pow(1 - s.a0, L), L, d);
            }
        }
    /* every case is checked before failing, so a mutation shows at which
     * angles and methods it is caught */
    printf("slab %s fov %g: worst path error %.3f samples (limit 1.1), %d of %d cases outside\n", what, fov,
           worst, bad, cases);
    assert_int_equal(bad, 0);
    slab_free(&s);
}

static void test_slab_perspective(void **state)
{
    (void)state;
    const double iso[3] = {1, 1, 1};
    const double angles[] = {20, 30, 40};
    slab_case(iso, angles, 3, 30, "isotropic");
    slab_case(iso, angles, 3, 0, "isotropic");
}

static void test_slab_uneven_spacing(void **state)
{
    (void)state;
    /* thin along the viewing axis y: even at 0 degrees a sample is 0.75 units */
    const double sp[3] = {1.25, 0.75, 1.0};
    const double angles[] = {0, 20, 30, 40};
    slab_case(sp, angles, 4, 0, "spacing 1.25,0.75,1");
    slab_case(sp, angles, 4, 30, "spacing 1.25,0.75,1");
}

/* ------------------------------------------------------ reference CPU warp */

/* Screen pixel (X, Y) (centre coordinates) back to base-plane (u, v) by
 * solving H (u, v, 1)^T ~ (X, Y, 1)^T as two linear equations. */
static int ref_unwarp(const double H[9], double X, double Y, double *u, double *v)
{
    double a = H[0] - X * H[6], b = H[1] - X * H[7], e = X * H[8] - H[2];
    double c = H[3] - Y * H[6], d = H[4] - Y * H[7], g = Y * H[8] - H[5];
    double det = a * d - b * c;
    if (fabs(det) < 1e-300) return -1;
    *u = (e * d - b * g) / det;
    *v = (a * g - e * c) / det;
    return 0;
}

/* Base-plane value at (u, v), bilinear between the texel centres at integer
 * positions, zero outside the plane. */
static double ref_texel(const spsw_plane_t *p, int x, int y, int ch)
{
    x -= p->x;
    y -= p->y;
    if (x < 0 || y < 0 || x >= p->w || y >= p->h) return 0.0;
    return p->rgba[(size_t)y * p->stride + 4 * (size_t)x + ch];
}

static double ref_sample(const spsw_plane_t *p, double u, double v, int ch)
{
    double x0 = floor(u), y0 = floor(v), fx = u - x0, fy = v - y0;
    int ix = (int)x0, iy = (int)y0;
    return (1 - fy) * ((1 - fx) * ref_texel(p, ix, iy, ch) + fx * ref_texel(p, ix + 1, iy, ch)) +
           fy * ((1 - fx) * ref_texel(p, ix, iy + 1, ch) + fx * ref_texel(p, ix + 1, iy + 1, ch));
}

/* The silhouette weight, written independently of spsw_factor_coverage: the
 * 8 corners of the domain's box of voxel centres on the base plane (from
 * spsw_factor_slice), every line through two of them with all the others
 * on its left is a hull edge (brute force instead of a hull algorithm), and
 * a point's weight is its distance inside all of them over the ramp,
 * clamped to [0, 1]. */
static double ref_cover(const spsw_factor_t *f, double u, double v)
{
    double p[8][2];
    for (int q = 0; q < 8; q++) {
        double s, tu, tv;
        spsw_factor_slice(f, (q & 4) ? f->domain[f->axis] - 1 : 0, &s, &tu, &tv);
        p[q][0] = s * ((q & 1) ? f->domain[f->iaxis] - 1 : 0) + tu;
        p[q][1] = s * ((q & 2) ? f->domain[f->jaxis] - 1 : 0) + tv;
    }
    double d = INFINITY;
    for (int a = 0; a < 8; a++)
        for (int b = 0; b < 8; b++) {
            const double ex = p[b][0] - p[a][0], ey = p[b][1] - p[a][1], len = sqrt(ex * ex + ey * ey);
            if (!(len > 1e-9)) continue;
            int edge = 1;
            for (int q = 0; q < 8 && edge; q++)
                if ((ex * (p[q][1] - p[a][1]) - ey * (p[q][0] - p[a][0])) / len < -1e-9) edge = 0;
            if (edge) d = fmin(d, (ex * (v - p[a][1]) - ey * (u - p[a][0])) / len);
        }
    const double w = d / SPSW_COVERAGE_RAMP;
    return w <= 0 ? 0 : w >= 1 ? 1 : w;
}

/* Warp with spsw_warp_cpu and compare every channel of every pixel with the
 * reference rounded to nearest: |out - 255 ref| <= 0.5 (+0.02 for float
 * interpolation), i.e. at most 1 level and never the other side of the
 * rounding boundary (truncation is off by up to 1 level at half the pixels). */
static void warp_case(const spsw_factor_t *f, const spsw_plane_t *base, const float *bg, int W, int H)
{
    uint8_t *img = malloc((size_t)W * H * 4);
    assert_non_null(img);
    assert_int_equal(spsw_warp_cpu(f, base, bg, img, W, H, (size_t)W * 4), 0);
    const double sx = (double)f->camera.width / W, sy = (double)f->camera.height / H;
    double worst = 0;
    long covered = 0;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            double u = 0, v = 0, c[4] = {0, 0, 0, 0};
            if (ref_unwarp(f->warp, (x + 0.5) * sx, (y + 0.5) * sy, &u, &v) == 0) {
                const double w = ref_cover(f, u, v); /* nothing beyond the volume's silhouette */
                for (int ch = 0; ch < 4; ch++) c[ch] = w * ref_sample(base, u, v, ch);
            }
            if (c[3] > 0) covered++;
            double t = 1 - c[3];
            double bgp[4] = {0, 0, 0, 0};
            if (bg) {
                bgp[0] = bg[0] * bg[3];
                bgp[1] = bg[1] * bg[3];
                bgp[2] = bg[2] * bg[3];
                bgp[3] = bg[3];
            }
            for (int ch = 0; ch < 4; ch++) {
                double want = c[ch] + t * bgp[ch];
                want = want < 0 ? 0 : want > 1 ? 1 : want;
                double got = img[((size_t)y * W + x) * 4 + ch];
                double err = fabs(got - 255.0 * want);
                if (err > worst) worst = err;
                if (err > 0.52)
                    fail_msg("warp pixel (%d,%d) ch %d: %g, reference %.4f (x255)", x, y, ch, got, 255.0 * want);
            }
        }
    assert_true(covered > W * H / 20); /* the plane really lands on the screen */
    printf("  warp %dx%d (%s): worst |out - 255 ref| %.3f (limit 0.52), %ld pixels covered\n", W, H,
           f->camera.projection == SPSW_PERSPECTIVE ? "perspective" : "parallel", worst, covered);
    free(img);
}

static void fill_plane(spsw_plane_t *p, unsigned seed)
{
    /* smooth premultiplied colours with a random component, every alpha level */
    for (int y = 0; y < p->h; y++)
        for (int x = 0; x < p->w; x++) {
            seed = seed * 1103515245u + 12345u;
            float a = (float)((seed >> 8) & 0xffff) / 65535.0f;
            float *px = p->rgba + (size_t)y * p->stride + 4 * (size_t)x;
            px[3] = a;
            px[0] = a * (0.5f + 0.5f * sinf(0.37f * x));
            px[1] = a * (0.5f + 0.5f * cosf(0.23f * y));
            px[2] = a * (float)((seed >> 3) & 0xff) / 255.0f;
        }
}

static void test_warp_reference(void **state)
{
    (void)state;
    int dom[3] = {30, 40, 50};
    const double views[][3] = {{30, 20, 0}, {120, -35, 0}, {45, 35.26, 40}, {200, 60, 60}, {10, 80, 30}};
    const float bg[4] = {0.2f, 0.4f, 0.6f, 0.8f};
    for (size_t i = 0; i < sizeof views / sizeof views[0]; i++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, views[i][0], views[i][1], 0, views[i][2], 96, 80), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
        /* the whole base plane, and a partial one offset inside it */
        spsw_rect_t all = {0, 0, f.width, f.height};
        spsw_rect_t part = {f.width / 5, f.height / 3, f.width / 2, f.height / 2};
        spsw_plane_t a, b;
        assert_int_equal(spsw_plane_alloc(&a, &all, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&b, &part, NULL), 0);
        fill_plane(&a, 7u + (unsigned)i);
        fill_plane(&b, 99u + (unsigned)i);
        warp_case(&f, &a, NULL, 96, 80);
        warp_case(&f, &b, bg, 96, 80);
        warp_case(&f, &a, bg, 61, 47); /* output size differs from the camera's */
        spsw_plane_free(&a, NULL);
        spsw_plane_free(&b, NULL);
    }
}

/* ------------------------------------------ allocation failure, everywhere */

typedef struct counting {
    long calls;   /* allocations attempted */
    long fail_at; /* the call (0-based) that fails; -1: none */
    long live;    /* allocated and not yet freed */
} counting_t;

static void *counting_alloc(void *o, size_t n)
{
    counting_t *c = o; /* called from the renderer's worker threads too: atomics */
    long k = __atomic_fetch_add(&c->calls, 1, __ATOMIC_SEQ_CST);
    if (k == __atomic_load_n(&c->fail_at, __ATOMIC_SEQ_CST)) return NULL;
    void *p = malloc(n);
    if (p) __atomic_fetch_add(&c->live, 1, __ATOMIC_SEQ_CST);
    return p;
}

static void counting_free(void *o, void *p)
{
    counting_t *c = o;
    if (p) __atomic_fetch_sub(&c->live, 1, __ATOMIC_SEQ_CST);
    free(p);
}

static void sweep_case(const char *what, const char *synth, int parts, int threads, spsw_method_t method,
                       double fov)
{
    counting_t c = {0, -1, 0};
    spsw_allocator_t al = {counting_alloc, counting_free, &c};
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, synth, 24, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, d.domain, NULL, 33, 21, 0, fov, 40, 36), 0);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = parts;
    o.method = method;
    uint8_t good[40 * 36 * 4], img[40 * 36 * 4];
    /* A renderer keeps its threads, scratch and preprocessed boxes across
     * calls, so the allocations of a call are those of its first call on a
     * fresh renderer: count them, then fail each one once on a fresh
     * renderer; the same renderer must then render correctly, and free
     * everything when destroyed. */
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, &al), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    assert_int_equal(spsw_renderer_set_threads(r, threads), 0);
    const long c0 = c.calls;
    assert_int_equal(spsw_render_image(r, v, &cam, &o, good, 40 * 4, NULL), 0);
    const long n = c.calls - c0;
    assert_int_equal(spsw_render_image(r, v, &cam, &o, img, 40 * 4, NULL), 0);
    assert_memory_equal(img, good, sizeof img);
    spsw_renderer_destroy(r);
    assert_int_equal(c.live, 0);
    assert_true(n >= parts + 1); /* at least the planes array and one plane per box */
    for (long k = 0; k < n; k++) {
        assert_int_equal(spsw_renderer_create(&r, &al), 0);
        assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
        assert_int_equal(spsw_renderer_set_threads(r, threads), 0);
        c.fail_at = c.calls + k;
        memset(img, 0, sizeof img);
        int rc = spsw_render_image(r, v, &cam, &o, img, 40 * 4, NULL);
        /* SPSW_ENOMEM, or -- where the library has a fallback (worker threads
         * that cannot be started: their shares run on the calling thread) --
         * success with the same image */
        if (rc == SPSW_OK) {
            if (threads < 2 || memcmp(img, good, sizeof img) != 0)
                fail_msg("%s: allocation %ld of %ld failed, spsw_render_image returned 0 (%s)", what, k, n,
                         threads < 2 ? "no fallback without threads" : "with a different image");
        } else if (rc != SPSW_ENOMEM) {
            fail_msg("%s: allocation %ld of %ld failed, spsw_render_image returned %d (%s)", what, k, n, rc,
                     spsw_errname(rc));
        } else {
            assert_true(strlen(spsw_renderer_errmsg(r)) > 0);
        }
        c.fail_at = -1;
        memset(img, 0, sizeof img);
        assert_int_equal(spsw_render_image(r, v, &cam, &o, img, 40 * 4, NULL), 0);
        assert_memory_equal(img, good, sizeof img); /* nothing left half-done */
        spsw_renderer_destroy(r);
        if (c.live != 0) fail_msg("%s: allocation %ld failed: %ld allocation(s) leaked", what, k, c.live);
    }
    printf("  %s: %ld allocations, each failed once: SPSW_ENOMEM, no leak\n", what, n);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_render_image_enomem_sweep(void **state)
{
    (void)state;
    sweep_case("shear-warp, 1 box", "blobs", 1, 1, SPSW_SHEARWARP, 0);
    sweep_case("shear-warp, 5 boxes, 2 threads", "blobs", 5, 2, SPSW_SHEARWARP, 0);
    sweep_case("shear-warp perspective, 3 boxes", "marschner-lobb", 3, 1, SPSW_SHEARWARP, 40);
    sweep_case("ray casting, 3 boxes, 2 threads", "blobs", 3, 2, SPSW_RAYCAST, 0);
    sweep_case("ray casting perspective, 2 boxes", "sphere", 2, 1, SPSW_RAYCAST, 30);
}

/* --------------------------------------------- worker threads: ray caster */

static void test_threads_invariant_raycast(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {40, 40, 40};
    for (int persp = 0; persp < 2; persp++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 33, 21, 0, persp ? 35 : 0, 72, 64), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
        spsw_plane_t a, b;
        assert_int_equal(spsw_renderer_set_threads(r, 1), 0);
        tu_render_plane(r, v, &f, 3, 1, 0.5f, &a);
        assert_true(tu_plane_sum_alpha(&a) > 10.0); /* not an empty image */
        assert_int_equal(spsw_renderer_set_threads(r, 3), 0);
        tu_render_plane(r, v, &f, 3, 1, 0.5f, &b);
        assert_true(tu_plane_maxdiff(&a, &b) == 0.0);
        /* and the whole pipeline */
        spsw_render_opts_t o;
        spsw_render_opts_default(&o);
        o.parts = 3;
        o.method = SPSW_RAYCAST;
        uint8_t i1[72 * 64 * 4], i2[72 * 64 * 4];
        assert_int_equal(spsw_renderer_set_threads(r, 1), 0);
        assert_int_equal(spsw_render_image(r, v, &cam, &o, i1, 72 * 4, NULL), 0);
        assert_int_equal(spsw_renderer_set_threads(r, 2), 0);
        assert_int_equal(spsw_render_image(r, v, &cam, &o, i2, 72 * 4, NULL), 0);
        assert_memory_equal(i1, i2, sizeof i1);
        spsw_plane_free(&a, NULL);
        spsw_plane_free(&b, NULL);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* ------------------------------------- early ray termination, as specified */

/* With threshold t, a ray stops once its opacity reaches t: a pixel that
 * ends below t composited every sample (it equals the render without
 * termination); a pixel at or above t has at most the opacity it has
 * without termination.  And termination really happened somewhere. */
static void ert_case(spsw_renderer_t *r, const spsw_volume_t *v, const spsw_factor_t *f, int raycast, float t)
{
    spsw_plane_t off, on;
    assert_int_equal(spsw_renderer_set_ert(r, 1.0f), 0);
    tu_render_plane(r, v, f, 1, raycast, 0.5f, &off);
    assert_int_equal(spsw_renderer_set_ert(r, t), 0);
    tu_render_plane(r, v, f, 1, raycast, 0.5f, &on);
    long stopped = 0, below = 0;
    for (int y = 0; y < on.h; y++)
        for (int x = 0; x < on.w; x++) {
            const float *a = off.rgba + (size_t)y * off.stride + 4 * (size_t)x;
            const float *b = on.rgba + (size_t)y * on.stride + 4 * (size_t)x;
            if (b[3] < t - 1e-6f) {
                below++;
                for (int ch = 0; ch < 4; ch++)
                    if (fabsf(a[ch] - b[ch]) > 1e-6f)
                        fail_msg("%s ert %g: pixel (%d,%d) ended at opacity %g < threshold, without termination %g "
                                 "(channel %d: %g vs %g)", raycast ? "raycast" : "shear-warp", t, x, y, b[3], a[3], ch,
                                 b[ch], a[ch]);
            } else {
                assert_true(b[3] <= a[3] + 1e-5f);
                if (b[3] < a[3] - 1e-3f) stopped++;
            }
        }
    printf("  %s ert %.2f: %ld pixels stopped early, %ld below the threshold unchanged\n",
           raycast ? "ray casting" : "shear-warp", t, stopped, below);
    assert_true(stopped > 20 && below > 20);
    spsw_plane_free(&off, NULL);
    spsw_plane_free(&on, NULL);
    assert_int_equal(spsw_renderer_set_ert(r, 1.0f), 0);
}

static void test_early_ray_termination(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {40, 40, 40};
    for (int persp = 0; persp < 2; persp++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 27, 18, 0, persp ? 35 : 0, 64, 64), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
        for (int rc = 0; rc < 2; rc++) {
            ert_case(r, v, &f, rc, 0.5f);
            ert_case(r, v, &f, rc, 0.9f);
        }
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_slab_perspective),
        cmocka_unit_test(test_slab_uneven_spacing),
        cmocka_unit_test(test_warp_reference),
        cmocka_unit_test(test_render_image_enomem_sweep),
        cmocka_unit_test(test_threads_invariant_raycast),
        cmocka_unit_test(test_early_ray_termination),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
