/* The comparison ray caster: partition invariance, and image agreement with
 * shear-warp (the two methods render the same picture). */
#include "testutil.h"

#define BRAIN_MIN_PSNR 35.0 /* measured worst 36.98 dB; a one-pixel misregistration gives ~32 */
#define BRAIN_MAX_P99 24.0 /* measured worst 19 */
#define ML_MIN_PSNR 23.5 /* measured worst 25.36 dB */
#define ML_MAX_P99 90.0 /* measured worst 74 */

static const double VIEWS[][2] = {{0, 0}, {30, 20}, {45, 0}, {135, -35}, {250, 60}, {0, 90}};
static const int PARTS[] = {2, 3, 7, 8, 16};

static void invariance(spsw_volume_t *vol, const char *name)
{
    spsw_tf_t *tf = tu_default_tf(vol);
    spsw_renderer_t *r;
    spsw_renderer_create(&r, NULL);
    spsw_renderer_set_tf(r, tf);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    double worst = 0;
    int worst8 = 0, cases = 0;
    enum { S = 72 };
    uint8_t *a = malloc(S * S * 4), *b = malloc(S * S * 4);
    for (int proj = 0; proj < 2; proj++)
        for (int vi = 0; vi < 6; vi++) {
            if (tu_quick() && vi % 2) continue;
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, VIEWS[vi][0], VIEWS[vi][1], 0, proj ? 35 : 0, S, S), 0);
            spsw_factor_t f;
            assert_int_equal(spsw_factor_compute(&f, &cam, d.domain, d.spacing), 0);
            spsw_plane_t ref;
            tu_render_plane(r, vol, &f, 1, 1, 0.5f, &ref);
            assert_true(tu_plane_sum_alpha(&ref) > 1.0);
            spsw_plane_to_rgba8(&ref, NULL, a, S, S, S * 4);
            for (int pi = 0; pi < 5; pi++) {
                if (tu_quick() && pi % 2) continue;
                spsw_plane_t pn;
                tu_render_plane(r, vol, &f, PARTS[pi], 1, 0.5f, &pn);
                double m = tu_plane_maxdiff(&ref, &pn);
                spsw_plane_to_rgba8(&pn, NULL, b, S, S, S * 4);
                int m8 = tu_rgba_maxdiff(a, b, S * S * 4);
                if (m > worst) worst = m;
                if (m8 > worst8) worst8 = m8;
                cases++;
                if (m8 > 1) fprintf(stderr, "%s proj=%d view=%d N=%d: 8-bit diff %d (float %.3g)\n", name, proj, vi, PARTS[pi], m8, m);
                assert_true(m8 <= 1);
                spsw_plane_free(&pn, NULL);
            }
            spsw_plane_free(&ref, NULL);
        }
    printf("%s ray casting: %d cases, worst float difference %.3g, worst 8-bit difference %d\n", name, cases, worst, worst8);
    free(a);
    free(b);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
}

static void test_raycast_invariance(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 33, NULL), 0);
    invariance(v, "marschner-lobb 33^3");
    spsw_volume_destroy(v);
    v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    invariance(v, "brainsmall.den");
    spsw_volume_destroy(v);
}

/* Agreement of shear-warp and ray casting (step 0.5 voxel) at 512x512.
 * Figures measured when this test was written (see docs/QUALITY.md): PSNR of
 * the RGB channels and the 99th percentile of the per-pixel max-channel error. */
typedef struct { double psnr, p99; } agree_t;

/* Shear-warp supersampled ss times against the ray caster at step, S x S pixels. */
static agree_t agreement_ss(spsw_renderer_t *r, const spsw_volume_t *vol, double az, double el, double fov, int S,
                            int ss, float step)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, az, el, 0, fov, S, S), 0);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    size_t n = (size_t)S * S * 4;
    uint8_t *a = malloc(n), *b = malloc(n);
    o.method = SPSW_SHEARWARP;
    o.supersample = ss;
    assert_int_equal(spsw_render_image(r, vol, &cam, &o, a, (size_t)S * 4, NULL), 0);
    o.method = SPSW_RAYCAST;
    o.step = step;
    assert_int_equal(spsw_render_image(r, vol, &cam, &o, b, (size_t)S * 4, NULL), 0);
    double se = 0;
    int hist[256] = {0};
    for (size_t p = 0; p < n; p += 4) {
        int m = 0;
        for (int c = 0; c < 3; c++) {
            int e = abs((int)a[p + c] - (int)b[p + c]);
            se += (double)e * e;
            if (e > m) m = e;
        }
        hist[m]++;
    }
    agree_t res;
    double mse = se / ((double)S * S * 3);
    res.psnr = mse > 0 ? 10 * log10(255.0 * 255.0 / mse) : 99.0;
    long long acc = 0, target = (long long)((double)S * S * 0.99);
    res.p99 = 255;
    for (int i = 0; i < 256; i++) {
        acc += hist[i];
        if (acc >= target) { res.p99 = i; break; }
    }
    free(a);
    free(b);
    return res;
}

static agree_t agreement(spsw_renderer_t *r, const spsw_volume_t *vol, double az, double el, double fov, int S)
{
    return agreement_ss(r, vol, az, el, fov, S, 1, 0.5f);
}

static void agree_volume(spsw_volume_t *v, spsw_tf_t *tf, const char *name, double min_psnr, double max_p99)
{
    spsw_renderer_t *r;
    spsw_renderer_create(&r, NULL);
    spsw_renderer_set_tf(r, tf);
    spsw_renderer_set_threads(r, 2);
    const int S = tu_quick() ? 128 : 512;
    const double views[][2] = {{30, 20}, {120, -30}, {45, 0}, {200, 70}};
    double worst_psnr = 1e9, worst_p99 = 0;
    for (int proj = 0; proj < 2; proj++)
        for (int vi = 0; vi < 4; vi++) {
            if (tu_quick() && vi) continue;
            agree_t g = agreement(r, v, views[vi][0], views[vi][1], proj ? 30 : 0, S);
            printf("%s %s az=%g el=%g: PSNR %.2f dB, p99 error %.0f levels\n", name,
                   proj ? "perspective" : "parallel", views[vi][0], views[vi][1], g.psnr, g.p99);
            if (g.psnr < worst_psnr) worst_psnr = g.psnr;
            if (g.p99 > worst_p99) worst_p99 = g.p99;
        }
    printf("%s: worst PSNR %.2f dB (threshold %.1f), worst p99 %.0f (threshold %.0f)\n", name, worst_psnr, min_psnr, worst_p99, max_p99);
    assert_true(worst_psnr >= min_psnr);
    assert_true(worst_p99 <= max_p99);
    spsw_renderer_destroy(r);
}

static void test_agreement_brain(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    spsw_tf_t *tf = tu_default_tf(v);
    agree_volume(v, tf, "brainsmall.den", BRAIN_MIN_PSNR, BRAIN_MAX_P99);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_agreement_ml(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 41, NULL), 0);
    /* the classic rendering of the test signal: a soft iso-surface at 0.5 */
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create(&tf, 1024, 0.0, 1.0, NULL), 0);
    const spsw_tf_point_t pts[] = {{0.40, 1, 0.9f, 0.8f, 0}, {0.5, 1, 0.9f, 0.8f, 0.5f}, {0.6, 1, 0.9f, 0.8f, 0}};
    assert_int_equal(spsw_tf_set_points(tf, pts, 3), 0);
    agree_volume(v, tf, "marschner-lobb 41^3", ML_MIN_PSNR, ML_MAX_P99);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* Supersampling (docs/QUALITY.md): with S = 2 the shear-warp of
 * Marschner-Lobb under a gradient-magnitude ramp (opacity follows |g|, so
 * the layers' interpolated gradients matter) comes much closer to a fine
 * ray cast (step 0.25) than with S = 1.  Measured at 256^2: S = 1 29.3 and
 * 26.2 dB, S = 2 38.7 and 36.0 dB; layer gradients left at the slice below
 * give 30.9 and 28.0 dB. */
static void test_supersample_agreement(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 41, NULL), 0);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create(&tf, 1024, 0.0, 1.0, NULL), 0);
    const spsw_tf_point_t pts[] = {{0.0, 1, 0.9f, 0.8f, 0.6f}, {1.0, 1, 0.9f, 0.8f, 0.6f}};
    assert_int_equal(spsw_tf_set_points(tf, pts, 2), 0);
    assert_int_equal(spsw_tf_set_gradient_ramp(tf, 0.0, 0.5), 0);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    const double views[2][2] = {{30, 20}, {120, -30}};
    for (int i = 0; i < 2; i++) {
        agree_t a1 = agreement_ss(r, v, views[i][0], views[i][1], 0, 256, 1, 0.25f);
        agree_t a2 = agreement_ss(r, v, views[i][0], views[i][1], 0, 256, 2, 0.25f);
        printf("supersample: view %g/%g: S=1 %.2f dB, S=2 %.2f dB\n", views[i][0], views[i][1], a1.psnr, a2.psnr);
        assert_true(a2.psnr >= 34.0);
        assert_true(a2.psnr >= a1.psnr + 6.0);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* The rim (docs/QUALITY.md): a constant cube under a linear transfer
 * function, no shading.  The shear-warp image may not reach beyond the
 * ray caster's silhouette (before the warps masked by the coverage, the
 * bilinear reconstruction put about one base-plane pixel of the last voxel
 * layer outside it: 2 screen pixels a side here, up to 178 levels), at S =
 * 1 and 2, both projections, axis and oblique views. */
static void test_silhouette_rim(void **state)
{
    (void)state;
    enum { N = 32, W = 128 };
    tu_cube_t cube;
    tu_cube_open(&cube, N, 0.05f);
    spsw_renderer_t *r = cube.r;
    const spsw_volume_t *v = cube.v;
    uint8_t *a = malloc(W * W * 4), *b = malloc(W * W * 4);
    const double views[3][2] = {{0, 0}, {30, 20}, {200, -35}};
    for (int vi = 0; vi < 3; vi++)
        for (int persp = 0; persp < 2; persp++)
            for (int ss = 1; ss <= 2; ss++) {
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, cube.dims, NULL, views[vi][0], views[vi][1], 0,
                                                   persp ? 35.0 : 0.0, W, W), 0);
                spsw_render_opts_t o;
                spsw_render_opts_default(&o);
                o.supersample = ss;
                assert_int_equal(spsw_render_image(r, v, &cam, &o, a, W * 4, NULL), 0);
                o.method = SPSW_RAYCAST;
                o.step = 0.25f;
                assert_int_equal(spsw_render_image(r, v, &cam, &o, b, W * 4, NULL), 0);
                /* outside the ray caster's silhouette the shear-warp may show only
                 * what a grazing ray gathers (a path shorter than the ray caster's
                 * step, which it can miss): a few levels, never the last layer */
                long outside = 0, inside = 0;
                int brightest = 0;
                for (int q = 0; q < W * W; q++) {
                    if (b[4 * q] == 0 && a[4 * q] != 0) {
                        outside++;
                        if (a[4 * q] > brightest) brightest = a[4 * q];
                    }
                    if (b[4 * q] != 0) inside++;
                }
                printf("rim: view %g/%g %s S=%d: %ld shear-warp pixels outside the ray caster's %ld, "
                       "brightest %d\n", views[vi][0], views[vi][1], persp ? "perspective" : "parallel", ss,
                       outside, inside, brightest);
                assert_true(inside > W * W / 8);
                /* measured: at most 36 pixels (0.5 %), at most 9 levels -- rays a ray cast at
                 * step 0.01 gives 1-2 levels, the rest is the reconstruction's blur; without
                 * the mask 576 pixels (12 %) up to 178 levels */
                assert_true(brightest <= 16);
                assert_true(outside * 100 <= inside);
            }
    free(a);
    free(b);
    tu_cube_close(&cube);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_raycast_invariance),
        cmocka_unit_test(test_agreement_brain),
        cmocka_unit_test(test_agreement_ml),
        cmocka_unit_test(test_supersample_agreement),
        cmocka_unit_test(test_silhouette_rim),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
