/* The paper's seam claim made exact: with early ray termination off, the
 * image from N boxes equals the image from one box, for every N, view and
 * projection, up to float rounding. */
#include "testutil.h"

typedef struct { double az, el; } view_t;

/* the six principal directions, views at and near 45 degrees, oblique ones */
static const view_t VIEWS[] = {
    {0, 0}, {90, 0}, {180, 0}, {270, 0}, {0, 90}, {0, -90},
    {45, 0}, {44.9, 0.1}, {45, 35.26439}, {135.2, -44.8}, {30, 20}, {-62.5, 71.3}, {200, -15}, {10, 45},
};
static const int PARTS[] = {2, 3, 5, 7, 8, 12, 16};

/* At supersampling ss (1, 2, 3: the seam rule on the finer sample grid). */
static void check_volume_tf_ss(spsw_volume_t *vol, spsw_tf_t *tf, const char *name, int ss)
{
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    const int nviews = (int)(sizeof VIEWS / sizeof VIEWS[0]);
    const int nparts = (int)(sizeof PARTS / sizeof PARTS[0]);
    double worst = 0;
    int worst8 = 0, cases = 0;
    for (int proj = 0; proj < 2; proj++)
        for (int vi = 0; vi < nviews; vi++) {
            if (tu_quick() && vi % 3 != 0) continue;
            if (ss > 1 && (vi + ss) % 2) continue; /* supersampled: half the views each */
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, VIEWS[vi].az, VIEWS[vi].el, 0,
                                               proj ? 40.0 : 0.0, 96, 96), 0);
            spsw_factor_t f;
            assert_int_equal(spsw_factor_compute_supersampled(&f, &cam, d.domain, d.spacing, ss), 0);
            spsw_plane_t ref;
            tu_render_plane(r, vol, &f, 1, 0, 0, &ref);
            assert_true(tu_plane_sum_alpha(&ref) > 1.0); /* something is visible */
            uint8_t *img1 = malloc(96 * 96 * 4), *imgn = malloc(96 * 96 * 4);
            assert_int_equal(spsw_warp_cpu(&f, &ref, NULL, img1, 96, 96, 96 * 4), 0);
            for (int pi = 0; pi < nparts; pi++) {
                if (tu_quick() && pi % 2) continue;
                if (ss > 1 && pi % 2 != ss % 2) continue; /* and half the box counts */
                spsw_plane_t pn;
                tu_render_plane(r, vol, &f, PARTS[pi], 0, 0, &pn);
                double m = tu_plane_maxdiff(&ref, &pn);
                assert_int_equal(spsw_warp_cpu(&f, &pn, NULL, imgn, 96, 96, 96 * 4), 0);
                int m8 = tu_rgba_maxdiff(img1, imgn, 96 * 96 * 4);
                if (m > 1e-5 || m8 > 1)
                    fprintf(stderr, "%s S=%d %s az=%g el=%g N=%d: float max diff %.3g, 8-bit %d\n", name, ss,
                            proj ? "perspective" : "parallel", VIEWS[vi].az, VIEWS[vi].el, PARTS[pi], m, m8);
                assert_true(m <= 1e-5);
                assert_true(m8 <= 1);
                if (m > worst) worst = m;
                if (m8 > worst8) worst8 = m8;
                cases++;
                spsw_plane_free(&pn, NULL);
            }
            free(img1);
            free(imgn);
            spsw_plane_free(&ref, NULL);
        }
    printf("%s, supersample %d: %d cases, worst float difference %.3g, worst 8-bit difference %d\n", name, ss,
           cases, worst, worst8);
    spsw_renderer_destroy(r);
}

static void check_volume_tf(spsw_volume_t *vol, spsw_tf_t *tf, const char *name)
{
    for (int ss = 1; ss <= 3; ss++) check_volume_tf_ss(vol, tf, name, ss);
}

static void check_volume(spsw_volume_t *vol, const char *name)
{
    spsw_tf_t *tf = tu_default_tf(vol);
    check_volume_tf(vol, tf, name);
    spsw_tf_destroy(tf);
}

/* VolPack's example classification: opacity = density ramp (from value 0,
 * so no transparent leading range) times a gradient-magnitude ramp; the
 * gradient-magnitude skipping and the opacity folding of the ramp's samples
 * must keep the seams exact too. */
static void test_brain_gradient_ramp(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create(&tf, 256, 0, 255, NULL), 0);
    const spsw_tf_point_t pts[] = {{0, 1, 1, 1, 0}, {24, 1, 1, 1, 1}, {255, 1, 1, 1, 1}};
    assert_int_equal(spsw_tf_set_points(tf, pts, 3), 0);
    assert_int_equal(spsw_tf_set_gradient_ramp(tf, 5, 20), 0);
    check_volume_tf(v, tf, "brainsmall.den, density x gradient ramp");
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_marschner_lobb(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 41, NULL), 0);
    check_volume(v, "marschner-lobb 41^3");
    spsw_volume_destroy(v);
}

static void test_brain(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    check_volume(v, "brainsmall.den");
    spsw_volume_destroy(v);
}

/* Threads split base-plane rows: results must not depend on the count. */
static void test_threads_invariant(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 48, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {48, 48, 48};
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 33, 21, 0, 30, 64, 64), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
    spsw_plane_t a, b;
    tu_render_plane(r, v, &f, 3, 0, 0, &a);
    assert_int_equal(spsw_renderer_set_threads(r, 3), 0);
    tu_render_plane(r, v, &f, 3, 0, 0, &b);
    assert_true(tu_plane_maxdiff(&a, &b) == 0.0);
    spsw_plane_free(&a, NULL);
    spsw_plane_free(&b, NULL);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_marschner_lobb),
        cmocka_unit_test(test_brain),
        cmocka_unit_test(test_brain_gradient_ramp),
        cmocka_unit_test(test_threads_invariant),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
