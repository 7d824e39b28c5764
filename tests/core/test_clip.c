/* Cropping and clip planes: N boxes == 1 box with a crop box and with
 * clip planes, for shear-warp and ray casting, composite and projection
 * modes, both projections; a crop renders what the partition box of the
 * same bounds renders; a clip plane at an integer index keeps the samples
 * the crop from that index keeps; errors. */
#include "testutil.h"

typedef struct { double az, el; } view_t;
static const view_t VIEWS[] = {{0, 0}, {90, 0}, {0, 90}, {30, 20}, {45, 35.26439}, {200, -15}, {-62.5, 71.3}};
static const int PARTS[] = {2, 3, 5, 8};
static const double PLANES[2][4] = {{0.6, -0.3, 0.74, 2.5}, {-0.2, 0.9, 0.1, 6.0}};

static void factor_of(const spsw_volume_t *v, double az, double el, int persp, int w, spsw_factor_t *f)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, az, el, 0, persp ? 40.0 : 0.0, w, w), 0);
    assert_int_equal(spsw_factor_compute(f, &cam, d.domain, d.spacing), 0);
}

/* N boxes against one, in the renderer's current crop, planes and mode. */
static double seams(spsw_renderer_t *r, const spsw_volume_t *v, const spsw_tf_t *tf, const char *what)
{
    double worst = 0;
    const int nv = (int)(sizeof VIEWS / sizeof VIEWS[0]), np = (int)(sizeof PARTS / sizeof PARTS[0]);
    const spsw_mode_t mode = spsw_renderer_get_mode(r);
    for (int ray = 0; ray < 2; ray++)
        for (int persp = 0; persp < 2; persp++)
            for (int vi = 0; vi < nv; vi++) {
                if ((ray || tu_quick()) && vi % 2) continue;
                spsw_factor_t f;
                factor_of(v, VIEWS[vi].az, VIEWS[vi].el, persp, 64, &f);
                spsw_plane_t ref;
                tu_render_plane(r, v, &f, 1, ray, 0.5f, &ref);
                assert_int_equal(spsw_plane_project_finish(&ref, mode, tf), 0);
                assert_true(tu_plane_sum_alpha(&ref) > 1.0);
                for (int pi = 0; pi < np; pi++) {
                    spsw_plane_t pn;
                    tu_render_plane(r, v, &f, PARTS[pi], ray, 0.5f, &pn);
                    assert_int_equal(spsw_plane_project_finish(&pn, mode, tf), 0);
                    const double m = tu_plane_maxdiff(&ref, &pn);
                    if (m > 1e-5)
                        fprintf(stderr, "%s %s %s %s az=%g el=%g N=%d: max diff %.3g\n", what, spsw_mode_name(mode),
                                ray ? "raycast" : "shear-warp", persp ? "perspective" : "parallel", VIEWS[vi].az,
                                VIEWS[vi].el, PARTS[pi], m);
                    assert_true(m <= 1e-5);
                    if (m > worst) worst = m;
                    spsw_plane_free(&pn, NULL);
                }
                spsw_plane_free(&ref, NULL);
            }
    return worst;
}

static spsw_renderer_t *renderer_for(const spsw_volume_t *v, spsw_tf_t **tf)
{
    *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, *tf), 0);
    return r;
}

static void test_seams(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    int brain = v != NULL;
    if (!v) assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    spsw_tf_t *tf;
    spsw_renderer_t *r = renderer_for(v, &tf);
    const spsw_box_t crop = {{d.domain[0] / 5, 3, d.domain[2] / 3}, {d.domain[0] - 7, d.domain[1] - 2, d.domain[2]}};
    const spsw_mode_t modes[2] = {SPSW_MODE_COMPOSITE, SPSW_MODE_MIP};
    for (int mi = 0; mi < 2; mi++) {
        assert_int_equal(spsw_renderer_set_mode(r, modes[mi]), 0);
        assert_int_equal(spsw_renderer_set_crop(r, &crop), 0);
        double w1 = seams(r, v, tf, "crop");
        assert_int_equal(spsw_renderer_set_crop(r, NULL), 0);
        assert_int_equal(spsw_renderer_set_clip_planes(r, PLANES, 2), 0);
        double w2 = seams(r, v, tf, "clip planes");
        assert_int_equal(spsw_renderer_set_crop(r, &crop), 0);
        double w3 = seams(r, v, tf, "crop and clip planes");
        assert_int_equal(spsw_renderer_set_crop(r, NULL), 0);
        assert_int_equal(spsw_renderer_set_clip_planes(r, NULL, 0), 0);
        printf("%s %s: worst differences crop %.3g, planes %.3g, both %.3g\n", brain ? "brainsmall" : "blobs",
               spsw_mode_name(modes[mi]), w1, w2, w3);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* The crop renders what the partition box with its bounds renders; a crop
 * outside a box leaves the box's plane empty. */
static void test_crop_is_the_box(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_tf_t *tf;
    spsw_renderer_t *r = renderer_for(v, &tf);
    const spsw_box_t crop = {{6, 0, 10}, {30, 40, 33}}, whole = {{0, 0, 0}, {40, 40, 40}};
    for (int ray = 0; ray < 2; ray++)
        for (int persp = 0; persp < 2; persp++) {
            spsw_factor_t f;
            factor_of(v, 30, 20, persp, 64, &f);
            spsw_rect_t fpw, fpc;
            if (ray) {
                assert_int_equal(spsw_raycast_footprint(&f, &whole, &fpw), 0);
                assert_int_equal(spsw_raycast_footprint(&f, &crop, &fpc), 0);
            } else {
                assert_int_equal(spsw_box_footprint(&f, &whole, &fpw), 0);
                assert_int_equal(spsw_box_footprint(&f, &crop, &fpc), 0);
            }
            spsw_plane_t a, b;
            assert_int_equal(spsw_plane_alloc(&a, &fpw, NULL), 0);
            assert_int_equal(spsw_plane_alloc(&b, &fpc, NULL), 0);
            assert_int_equal(spsw_renderer_set_crop(r, &crop), 0);
            assert_int_equal(ray ? spsw_raycast_box(r, v, &f, &whole, 0.5f, &a) : spsw_render_box(r, v, &f, &whole, &a), 0);
            assert_int_equal(spsw_renderer_set_crop(r, NULL), 0);
            assert_int_equal(ray ? spsw_raycast_box(r, v, &f, &crop, 0.5f, &b) : spsw_render_box(r, v, &f, &crop, &b), 0);
            spsw_plane_t full;
            assert_int_equal(spsw_plane_alloc(&full, &fpw, NULL), 0);
            assert_int_equal(spsw_plane_merge(&full, &b, 0), 0);
            assert_true(tu_plane_maxdiff(&a, &full) == 0.0);
            assert_true(tu_plane_sum_alpha(&a) > 1.0);
            /* a crop that misses the box */
            const spsw_box_t left = {{0, 0, 0}, {5, 40, 40}};
            assert_int_equal(spsw_renderer_set_crop(r, &(spsw_box_t){{10, 0, 0}, {40, 40, 40}}), 0);
            assert_int_equal(ray ? spsw_raycast_box(r, v, &f, &left, 0.5f, &a) : spsw_render_box(r, v, &f, &left, &a),
                             0);
            assert_true(tu_plane_sum_alpha(&a) == 0.0);
            assert_int_equal(spsw_renderer_set_crop(r, NULL), 0);
            spsw_plane_free(&a, NULL);
            spsw_plane_free(&b, NULL);
            spsw_plane_free(&full, NULL);
        }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* spsw_render_image partitions the crop: every box inside it, any parts. */
static void test_render_image_crop(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    int dom[3] = {40, 40, 40};
    const spsw_box_t crop = {{4, 8, 0}, {24, 40, 21}};
    spsw_partition_t *p;
    assert_int_equal(spsw_partition_create_region(&p, dom, &crop, 6, NULL), 0);
    long long vox = 0;
    for (int i = 0; i < 6; i++) {
        spsw_box_t b;
        spsw_partition_box(p, i, &b, NULL);
        for (int a = 0; a < 3; a++) assert_true(b.lo[a] >= crop.lo[a] && b.hi[a] <= crop.hi[a]);
        vox += (long long)(b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) * (b.hi[2] - b.lo[2]);
    }
    assert_int_equal(vox, 20 * 32 * 21);
    spsw_partition_destroy(p);
    spsw_tf_t *tf;
    spsw_renderer_t *r = renderer_for(v, &tf);
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 30, 20, 0, 30, 64, 64), 0);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    uint8_t *a = malloc(64 * 64 * 4), *b = malloc(64 * 64 * 4), *full = malloc(64 * 64 * 4);
    assert_int_equal(spsw_render_image(r, v, &cam, &o, full, 256, NULL), 0);
    assert_int_equal(spsw_renderer_set_crop(r, &crop), 0);
    for (int method = 0; method < 2; method++) {
        o.method = method ? SPSW_RAYCAST : SPSW_SHEARWARP;
        o.parts = 1;
        assert_int_equal(spsw_render_image(r, v, &cam, &o, a, 256, NULL), 0);
        o.parts = 7;
        assert_int_equal(spsw_render_image(r, v, &cam, &o, b, 256, NULL), 0);
        assert_true(tu_rgba_maxdiff(a, b, 64 * 64 * 4) <= 1);
    }
    assert_true(tu_rgba_maxdiff(a, full, 64 * 64 * 4) > 10); /* the crop shows */
    /* a crop outside the domain */
    assert_int_equal(spsw_renderer_set_crop(r, &(spsw_box_t){{50, 0, 0}, {60, 10, 10}}), 0);
    assert_int_equal(spsw_render_image(r, v, &cam, &o, a, 256, NULL), SPSW_ERANGE);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "outside"));
    free(a);
    free(b);
    free(full);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* A clip plane x >= 20 (index) keeps the samples the crop [20, n) keeps:
 * the images agree but for rounding at the boundary pixels. */
static void test_plane_matches_crop(void **state)
{
    (void)state;
    enum { N = 40 };
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", N, NULL), 0);
    spsw_tf_t *tf;
    spsw_renderer_t *r = renderer_for(v, &tf);
    const double plane[1][4] = {{1, 0, 0, -(20 - (N - 1) / 2.0)}}; /* world x >= 20 - 19.5 */
    const spsw_box_t crop = {{20, 0, 0}, {N, N, N}};
    for (int ray = 0; ray < 2; ray++) {
        spsw_factor_t f;
        factor_of(v, 30, 20, 0, 64, &f);
        spsw_plane_t a, b, none;
        assert_int_equal(spsw_renderer_set_clip_planes(r, plane, 1), 0);
        tu_render_plane(r, v, &f, 3, ray, 0.5f, &a);
        assert_int_equal(spsw_renderer_set_clip_planes(r, NULL, 0), 0);
        tu_render_plane(r, v, &f, 1, ray, 0.5f, &none);
        assert_int_equal(spsw_renderer_set_crop(r, &crop), 0);
        tu_render_plane(r, v, &f, 3, ray, 0.5f, &b);
        assert_int_equal(spsw_renderer_set_crop(r, NULL), 0);
        int differ = 0, total = a.w * a.h;
        for (int y = 0; y < a.h; y++)
            for (int x = 0; x < 4 * a.w; x += 4) {
                const float *p = a.rgba + (size_t)y * a.stride + x, *q = b.rgba + (size_t)y * b.stride + x;
                if (fabsf(p[3] - q[3]) > 1e-5f) differ++;
            }
        printf("%s: plane x >= 20 vs crop [20, %d): %d of %d pixels differ\n", ray ? "raycast" : "shear-warp", N,
               differ, total);
        assert_true(differ * 100 < total);
        assert_true(tu_plane_maxdiff(&a, &none) > 0.05); /* and it does cut */
        spsw_plane_free(&a, NULL);
        spsw_plane_free(&b, NULL);
        spsw_plane_free(&none, NULL);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* MIP of a clipped volume is pixelwise at most the MIP of the whole. */
static void test_clip_mip_bound(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "marschner-lobb", 33, NULL), 0);
    spsw_tf_t *tf;
    spsw_renderer_t *r = renderer_for(v, &tf);
    assert_int_equal(spsw_renderer_set_mode(r, SPSW_MODE_MIP), 0);
    spsw_factor_t f;
    factor_of(v, 30, 20, 1, 64, &f);
    spsw_plane_t all, cut;
    tu_render_plane(r, v, &f, 4, 0, 0, &all);
    assert_int_equal(spsw_renderer_set_clip_planes(r, PLANES, 1), 0);
    tu_render_plane(r, v, &f, 4, 0, 0, &cut);
    int lower = 0;
    for (int y = 0; y < all.h; y++)
        for (int x = 0; x < 4 * all.w; x += 4) {
            const float *p = all.rgba + (size_t)y * all.stride + x, *q = cut.rgba + (size_t)y * cut.stride + x;
            assert_true(q[1] <= p[1]);                  /* fewer samples */
            if (q[1] > 0) assert_true(q[0] <= p[0]);    /* a smaller maximum */
            lower += q[1] < p[1];
        }
    assert_true(lower > 100);
    spsw_plane_free(&all, NULL);
    spsw_plane_free(&cut, NULL);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

static void test_errors(void **state)
{
    (void)state;
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    double pl[7][4] = {{1, 0, 0, 0}};
    assert_int_equal(spsw_renderer_set_clip_planes(r, pl, 7), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_clip_planes(r, pl, -1), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_clip_planes(r, NULL, 1), SPSW_EINVAL);
    pl[0][3] = NAN;
    assert_int_equal(spsw_renderer_set_clip_planes(r, pl, 1), SPSW_EINVAL);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "non-finite"));
    pl[0][0] = 0;
    pl[0][3] = 1;
    assert_int_equal(spsw_renderer_set_clip_planes(r, pl, 1), SPSW_EINVAL);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "zero normal"));
    assert_int_equal(spsw_renderer_set_crop(r, &(spsw_box_t){{5, 0, 0}, {5, 9, 9}}), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_crop(NULL, NULL), SPSW_EINVAL);
    int dom[3] = {10, 10, 10};
    spsw_partition_t *p;
    assert_int_equal(spsw_partition_create_region(&p, dom, &(spsw_box_t){{0, 0, 0}, {11, 10, 10}}, 2, NULL),
                     SPSW_EINVAL);
    assert_int_equal(spsw_partition_create_region(&p, dom, &(spsw_box_t){{0, 0, 0}, {1, 1, 2}}, 3, NULL),
                     SPSW_ERANGE);
    assert_null(p);
    spsw_renderer_destroy(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_errors),
        cmocka_unit_test(test_crop_is_the_box),
        cmocka_unit_test(test_render_image_crop),
        cmocka_unit_test(test_plane_matches_crop),
        cmocka_unit_test(test_clip_mip_bound),
        cmocka_unit_test(test_seams),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
