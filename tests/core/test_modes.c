/* Render modes (maximum / minimum intensity and average projection):
 * the merge rules, N boxes == 1 box for shear-warp and ray casting in every
 * mode, view and projection, shear-warp against the ray caster, and what
 * the modes mean (MIP >= average >= MinIP; a volume constant along the view
 * gives the same image in all three). */
#include "testutil.h"

static const spsw_mode_t PROJ_MODES[] = {SPSW_MODE_MIP, SPSW_MODE_MINIP, SPSW_MODE_AVERAGE};
#define NPROJ 3

typedef struct { double az, el; } view_t;
static const view_t VIEWS[] = {
    {0, 0}, {90, 0}, {0, 90}, {180, 0}, {45, 35.26439}, {30, 20}, {-62.5, 71.3}, {200, -15}, {135.2, -44.8},
};
static const int PARTS[] = {2, 3, 5, 8, 12};

static void test_names_and_errors(void **state)
{
    (void)state;
    spsw_mode_t m;
    for (int i = 0; i < SPSW_MODE_COUNT; i++) {
        assert_int_equal(spsw_mode_parse(spsw_mode_name((spsw_mode_t)i), &m), 0);
        assert_int_equal((int)m, i);
    }
    assert_int_equal(spsw_mode_parse("MIP", &m), 0);
    assert_int_equal(m, SPSW_MODE_MIP);
    assert_int_equal(spsw_mode_parse("mean", &m), 0);
    assert_int_equal(m, SPSW_MODE_AVERAGE);
    assert_int_equal(spsw_mode_parse("xray", &m), SPSW_EINVAL);
    assert_int_equal(spsw_mode_parse(NULL, &m), SPSW_EINVAL);
    assert_string_equal(spsw_mode_name((spsw_mode_t)9), "unknown");
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_get_mode(r), SPSW_MODE_COMPOSITE);
    assert_int_equal(spsw_renderer_set_mode(r, (spsw_mode_t)4), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_mode(r, (spsw_mode_t)-1), SPSW_EINVAL);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "mode"));
    assert_int_equal(spsw_renderer_get_mode(r), SPSW_MODE_COMPOSITE);
    assert_int_equal(spsw_renderer_set_mode(r, SPSW_MODE_MINIP), 0);
    assert_int_equal(spsw_renderer_get_mode(r), SPSW_MODE_MINIP);
    assert_int_equal(spsw_renderer_set_mode(NULL, SPSW_MODE_MIP), SPSW_EINVAL);
    spsw_renderer_destroy(r);
    spsw_plane_t a = {0, 0, 1, 1, 4, (float[4]){0}}, b = a;
    assert_int_equal(spsw_plane_merge_mode(&a, &b, 0, (spsw_mode_t)7), SPSW_EINVAL);
    assert_int_equal(spsw_plane_project_finish(&a, (spsw_mode_t)7, NULL), SPSW_EINVAL);
}

/* The merge of (value, samples) pixels: max / min / sum, counts add, a pixel
 * without samples takes nothing and gives nothing; order-independent. */
static void test_merge_rules(void **state)
{
    (void)state;
    /* pixels: (3, 2) vs (5, 1); (7, 1) vs empty; empty vs (-2, 4); empty vs empty */
    const float A[16] = {3, 2, 0, 0, 7, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    const float B[16] = {5, 1, 0, 0, 0, 0, 0, 0, -2, 4, 0, 0, 0, 0, 0, 0};
    const float want[3][8] = {{5, 3, 7, 1, -2, 4, 0, 0}, {3, 3, 7, 1, -2, 4, 0, 0}, {8, 3, 7, 1, -2, 4, 0, 0}};
    for (int mi = 0; mi < NPROJ; mi++)
        for (int order = 0; order < 2; order++) {
            float d[16], s[16];
            memcpy(d, order ? B : A, sizeof d);
            memcpy(s, order ? A : B, sizeof s);
            spsw_plane_t dp = {0, 0, 4, 1, 16, d}, sp = {0, 0, 4, 1, 16, s};
            assert_int_equal(spsw_plane_merge_mode(&dp, &sp, order, PROJ_MODES[mi]), 0);
            for (int p = 0; p < 4; p++) {
                assert_true(d[4 * p] == want[mi][2 * p]);
                assert_true(d[4 * p + 1] == want[mi][2 * p + 1]);
            }
        }
    /* composite stays the over operator */
    float d[4] = {0.5f, 0, 0, 0.5f}, s[4] = {0, 0.5f, 0, 0.5f};
    spsw_plane_t dp = {0, 0, 1, 1, 4, d}, sp = {0, 0, 1, 1, 4, s};
    assert_int_equal(spsw_plane_merge_mode(&dp, &sp, 1, SPSW_MODE_COMPOSITE), 0);
    assert_true(fabsf(d[0] - 0.25f) < 1e-7f && fabsf(d[1] - 0.5f) < 1e-7f && fabsf(d[3] - 0.75f) < 1e-7f);
    /* a src outside dst is refused, never written */
    spsw_plane_t off = {3, 0, 1, 1, 4, s};
    assert_int_equal(spsw_plane_merge_mode(&dp, &off, 0, SPSW_MODE_MIP), SPSW_ERANGE);
}

/* finish: the projected value through the table; no samples: transparent. */
static void test_finish(void **state)
{
    (void)state;
    spsw_tf_t *tf;
    char err[128];
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", "linear", 0, 100, 101, NULL, err, sizeof err), 0);
    float px[12] = {50, 1, 0, 0, 100, 4, 0, 0, 9, 0, 0, 0};
    spsw_plane_t p = {0, 0, 3, 1, 12, px};
    float avg[12];
    memcpy(avg, px, sizeof avg);
    spsw_plane_t pa = {0, 0, 3, 1, 12, avg};
    assert_int_equal(spsw_plane_project_finish(&p, SPSW_MODE_MIP, tf), 0);
    assert_int_equal(spsw_plane_project_finish(&pa, SPSW_MODE_AVERAGE, tf), 0);
    /* gray, linear opacity: value 50 -> colour 0.5, alpha 0.5: premultiplied 0.25 */
    assert_true(fabsf(px[3] - 0.5f) < 1e-5f && fabsf(px[0] - 0.25f) < 1e-5f);
    assert_true(fabsf(px[7] - 1.0f) < 1e-5f);            /* MIP 100: opaque white */
    assert_true(fabsf(avg[7] - 0.25f) < 1e-5f);          /* mean 100 / 4 = 25 */
    assert_true(px[8] == 0 && px[11] == 0 && avg[11] == 0); /* no samples */
    spsw_tf_destroy(tf);
}

/* Render the (value, samples) plane of n boxes; *samples: their total. */
static void raw_plane(spsw_renderer_t *r, const spsw_volume_t *v, const spsw_factor_t *f, int n, int ray,
                      spsw_plane_t *out, double *samples)
{
    tu_render_plane(r, v, f, n, ray, 0.5f, out);
    double s = 0;
    for (int y = 0; y < out->h; y++)
        for (int x = 0; x < out->w; x++) s += out->rgba[(size_t)y * out->stride + 4 * (size_t)x + 1];
    *samples = s;
}

/* The same, finished to RGBA. */
static void finished_plane(spsw_renderer_t *r, const spsw_volume_t *v, const spsw_factor_t *f, const spsw_tf_t *tf,
                           int n, int ray, spsw_plane_t *out, double *samples)
{
    raw_plane(r, v, f, n, ray, out, samples);
    assert_int_equal(spsw_plane_project_finish(out, spsw_renderer_get_mode(r), tf), 0);
}

/* Largest relative difference of the projected values; counts must match. */
static double raw_diff(const spsw_plane_t *a, const spsw_plane_t *b, double *spread)
{
    double m = 0, vmin = INFINITY, vmax = -INFINITY;
    for (int y = 0; y < a->h; y++)
        for (int x = 0; x < a->w; x++) {
            const float *p = a->rgba + (size_t)y * a->stride + 4 * (size_t)x;
            const float *q = b->rgba + (size_t)y * b->stride + 4 * (size_t)x;
            assert_true(p[1] == q[1]);
            if (!(p[1] > 0)) continue;
            const double d = fabs((double)p[0] - q[0]) / fmax(1.0, fabs((double)p[0]));
            if (d > m) m = d;
            const double val = p[0] / p[1];
            if (val < vmin) vmin = val;
            if (val > vmax) vmax = val;
        }
    *spread = vmax - vmin;
    return m;
}

static void check_invariance(spsw_volume_t *v, const char *name)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    double lo, hi;
    assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
    spsw_tf_t *tf;
    char err[128];
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", "linear", lo, hi, 0, NULL, err, sizeof err), 0);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    const int nviews = (int)(sizeof VIEWS / sizeof VIEWS[0]), nparts = (int)(sizeof PARTS / sizeof PARTS[0]);
    double worst = 0;
    int cases = 0;
    for (int mi = 0; mi < NPROJ; mi++) {
        assert_int_equal(spsw_renderer_set_mode(r, PROJ_MODES[mi]), 0);
        for (int ray = 0; ray < 2; ray++)
            for (int proj = 0; proj < 2; proj++)
                for (int vi = 0; vi < nviews; vi++) {
                    if ((tu_quick() || ray) && vi % 2) continue;
                    spsw_camera_t cam;
                    assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, VIEWS[vi].az, VIEWS[vi].el, 0,
                                                       proj ? 40.0 : 0.0, 72, 72), 0);
                    spsw_factor_t f;
                    assert_int_equal(spsw_factor_compute(&f, &cam, d.domain, d.spacing), 0);
                    spsw_plane_t ref, refc;
                    double s1, spread;
                    raw_plane(r, v, &f, 1, ray, &ref, &s1);
                    assert_true(s1 > 100); /* the rays took samples */
                    for (int pi = 0; pi < nparts; pi++) {
                        if ((tu_quick() || ray) && pi % 2) continue;
                        spsw_plane_t pn;
                        double sn;
                        raw_plane(r, v, &f, PARTS[pi], ray, &pn, &sn);
                        const double m = raw_diff(&ref, &pn, &spread);
                        assert_true(spread > 0); /* the projection is not flat */
                        /* and finished: the RGBA planes agree too */
                        refc = ref;
                        refc.rgba = malloc(sizeof(float) * refc.stride * (size_t)refc.h);
                        memcpy(refc.rgba, ref.rgba, sizeof(float) * refc.stride * (size_t)refc.h);
                        assert_int_equal(spsw_plane_project_finish(&refc, PROJ_MODES[mi], tf), 0);
                        assert_int_equal(spsw_plane_project_finish(&pn, PROJ_MODES[mi], tf), 0);
                        const double mc = tu_plane_maxdiff(&refc, &pn);
                        if (m > 1e-5 || mc > 1e-5 || sn != s1)
                            fprintf(stderr, "%s %s %s %s az=%g el=%g N=%d: value diff %.3g, rgba %.3g, samples %.0f vs %.0f\n",
                                    name, spsw_mode_name(PROJ_MODES[mi]), ray ? "raycast" : "shear-warp",
                                    proj ? "perspective" : "parallel", VIEWS[vi].az, VIEWS[vi].el, PARTS[pi], m,
                                    mc, sn, s1);
                        assert_true(sn == s1); /* every sample taken by exactly one box */
                        assert_true(m <= 1e-5);
                        assert_true(mc <= 1e-5);
                        if (m > worst) worst = m;
                        cases++;
                        free(refc.rgba);
                        spsw_plane_free(&pn, NULL);
                    }
                    spsw_plane_free(&ref, NULL);
                }
    }
    printf("%s: %d cases (mip, minip, average; shear-warp and ray casting), worst difference %.3g\n", name, cases,
           worst);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
}

static void test_invariance_marschner_lobb(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 33, NULL), 0);
    check_invariance(v, "marschner-lobb 33^3");
    spsw_volume_destroy(v);
}

static void test_invariance_brain(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    check_invariance(v, "brainsmall.den");
    spsw_volume_destroy(v);
}

static void render8(spsw_renderer_t *r, const spsw_volume_t *v, const spsw_camera_t *cam, spsw_method_t m, int parts,
                    uint8_t *img)
{
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.method = m;
    o.parts = parts;
    int rc = spsw_render_image(r, v, cam, &o, img, 4 * (size_t)cam->width, NULL);
    if (rc) fprintf(stderr, "%s\n", spsw_renderer_errmsg(r));
    assert_int_equal(rc, 0);
}

/* What the modes mean, through spsw_render_image: with a monotone table
 * (gray, linear opacity) every pixel of MIP >= average >= MinIP, in
 * shear-warp and in ray casting. */
static void test_meaning(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 48, NULL), 0);
    double lo, hi;
    assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
    spsw_tf_t *tf;
    char err[128];
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", "linear", lo, hi, 0, NULL, err, sizeof err), 0);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    int dom[3] = {48, 48, 48};
    const int W = 80;
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 30, 20, 0, 0, W, W), 0);
    const size_t n = (size_t)W * W * 4;
    uint8_t *img[NPROJ][2];
    for (int mi = 0; mi < NPROJ; mi++)
        for (int ray = 0; ray < 2; ray++) {
            img[mi][ray] = malloc(n);
            assert_int_equal(spsw_renderer_set_mode(r, PROJ_MODES[mi]), 0);
            render8(r, v, &cam, ray ? SPSW_RAYCAST : SPSW_SHEARWARP, 3, img[mi][ray]);
        }
    for (int ray = 0; ray < 2; ray++) {
        long mip_sum = 0, min_sum = 0;
        for (size_t i = 0; i < n; i += 4) {
            /* red channel over opaque black: monotone in the projected value */
            assert_true(img[0][ray][i] >= img[2][ray][i]);
            assert_true(img[2][ray][i] >= img[1][ray][i]);
            mip_sum += img[0][ray][i];
            min_sum += img[1][ray][i];
        }
        assert_true(mip_sum > min_sum + (long)(W * W)); /* they differ, on average by more than a level */
    }
    for (int mi = 0; mi < NPROJ; mi++) {
        free(img[mi][0]);
        free(img[mi][1]);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* PSNR of two 8-bit RGBA images (alpha left out: both are opaque). */
static double psnr(const uint8_t *a, const uint8_t *b, size_t n)
{
    double se = 0;
    for (size_t i = 0; i < n; i++) {
        if (i % 4 == 3) continue;
        const double d = (double)a[i] - b[i];
        se += d * d;
    }
    const double mse = se / (double)(n / 4 * 3);
    return mse > 0 ? 10 * log10(255.0 * 255.0 / mse) : 99.0;
}

/* Shear-warp against the ray caster in each projection mode, over views and
 * both projections.  The figures when this test was written are in
 * docs/QUALITY.md; the bounds sit below the worst measured. */
static void agree(spsw_volume_t *v, const char *name, const double min_psnr[NPROJ])
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    double lo, hi;
    assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
    spsw_tf_t *tf;
    char err[128];
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", "linear", lo, hi, 0, NULL, err, sizeof err), 0);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    const int W = 128;
    const size_t n = (size_t)W * W * 4;
    uint8_t *sw = malloc(n), *rc = malloc(n);
    static const double views[][2] = {{0, 0}, {30, 20}, {45, 35.26439}, {200, -15}};
    for (int mi = 0; mi < NPROJ; mi++) {
        assert_int_equal(spsw_renderer_set_mode(r, PROJ_MODES[mi]), 0);
        double worst = 99;
        for (int proj = 0; proj < 2; proj++)
            for (int vi = 0; vi < 4; vi++) {
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, views[vi][0], views[vi][1], 0,
                                                   proj ? 30.0 : 0.0, W, W), 0);
                render8(r, v, &cam, SPSW_SHEARWARP, 2, sw);
                render8(r, v, &cam, SPSW_RAYCAST, 2, rc);
                const double p = psnr(sw, rc, n);
                if (p < worst) worst = p;
            }
        printf("%s %s: shear-warp vs ray caster, worst PSNR %.2f dB\n", name, spsw_mode_name(PROJ_MODES[mi]), worst);
        assert_true(worst >= min_psnr[mi]);
    }
    free(sw);
    free(rc);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
}

static void test_agreement(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 41, NULL), 0);
    agree(v, "marschner-lobb 41^3", (const double[NPROJ]){21.0, 23.0, 23.0}); /* measured 22.51, 24.39, 24.54 */
    spsw_volume_destroy(v);
    v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    agree(v, "brainsmall.den", (const double[NPROJ]){35.0, 60.0, 60.0}); /* measured 37.21, 99 (black), 66.58 */
    spsw_volume_destroy(v);
}

/* A volume constant along z viewed along z: every sample of a ray has the
 * same value, so MIP, MinIP and average give the same image; NaN voxels are
 * left out, and a column of NaN leaves its pixel transparent. */
static void test_constant_columns(void **state)
{
    (void)state;
    enum { N = 24 };
    float *data = malloc(sizeof(float) * N * N * N);
    for (int z = 0; z < N; z++)
        for (int y = 0; y < N; y++)
            for (int x = 0; x < N; x++) data[(z * N + y) * N + x] = (float)(x + 2 * y);
    for (int z = 0; z < N; z += 3) data[(z * N + 12) * N + 12] = NAN; /* NaN in some slices of one column */
    for (int z = 0; z < N; z++)
        for (int y = 0; y < 2; y++)
            for (int x = 0; x < 2; x++) data[(z * N + y) * N + x] = NAN; /* the corner column: all NaN */
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_F32;
    d.dims[0] = d.dims[1] = d.dims[2] = N;
    d.data = data;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    spsw_tf_t *tf;
    char err[128];
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", "linear", 0, 3 * N, 0, NULL, err, sizeof err), 0);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    int dom[3] = {N, N, N};
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 0, 90, 0, 0, 48, 48), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
    assert_int_equal(f.axis, 2);
    spsw_plane_t p[NPROJ];
    for (int mi = 0; mi < NPROJ; mi++) {
        assert_int_equal(spsw_renderer_set_mode(r, PROJ_MODES[mi]), 0);
        double s;
        finished_plane(r, v, &f, tf, 4, 0, &p[mi], &s);
    }
    assert_true(tu_plane_maxdiff(&p[0], &p[1]) == 0.0);
    assert_true(tu_plane_maxdiff(&p[0], &p[2]) <= 1e-5);
    /* the all-NaN corner stays transparent, the rest shows */
    assert_true(tu_plane_sum_alpha(&p[0]) > 1.0);
    int clear = 0;
    for (int y = 0; y < p[0].h; y++)
        for (int x = 0; x < p[0].w; x++) clear += p[0].rgba[(size_t)y * p[0].stride + 4 * (size_t)x + 3] == 0.0f;
    assert_true(clear > 0);
    for (int mi = 0; mi < NPROJ; mi++) spsw_plane_free(&p[mi], NULL);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
    free(data);
}

/* Threads do not change a projection. */
static void test_threads(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {40, 40, 40};
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 33, 21, 0, 30, 64, 64), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
    for (int mi = 0; mi < NPROJ; mi++)
        for (int ray = 0; ray < 2; ray++) {
            spsw_plane_t a, b;
            assert_int_equal(spsw_renderer_set_mode(r, PROJ_MODES[mi]), 0);
            assert_int_equal(spsw_renderer_set_threads(r, 1), 0);
            tu_render_plane(r, v, &f, 3, ray, 0.5f, &a);
            assert_int_equal(spsw_renderer_set_threads(r, 3), 0);
            tu_render_plane(r, v, &f, 3, ray, 0.5f, &b);
            assert_true(tu_plane_maxdiff(&a, &b) == 0.0);
            spsw_plane_free(&a, NULL);
            spsw_plane_free(&b, NULL);
        }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names_and_errors),
        cmocka_unit_test(test_merge_rules),
        cmocka_unit_test(test_finish),
        cmocka_unit_test(test_invariance_marschner_lobb),
        cmocka_unit_test(test_invariance_brain),
        cmocka_unit_test(test_meaning),
        cmocka_unit_test(test_agreement),
        cmocka_unit_test(test_constant_columns),
        cmocka_unit_test(test_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
