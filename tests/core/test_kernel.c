/* The shear-warp kernel's caches and tables: a kept (preprocessed) box,
 * slabs preprocessed per frame, any thread count and any cache limit give
 * the same pixels; a new data or transfer-function generation is never
 * rendered from an older one's preprocessed form; the tabulated
 * per-sample arithmetic stays within two 8-bit levels of the exact one. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "spsw.h"
#include "internal.h" /* spsw__sw_lanes */
#include "testutil.h"

/* VolPack's example classification (the benchmark's): opacity ramp 0..24 in
 * value times a gradient-magnitude ramp 5..20. */
static spsw_tf_t *ramp_tf(void)
{
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create(&tf, 256, 0.0, 255.0, NULL), 0);
    const spsw_tf_point_t p[] = {{0, 1, 1, 1, 0}, {24, 1, 1, 1, 1}, {255, 1, 1, 1, 1}};
    assert_int_equal(spsw_tf_set_points(tf, p, 3), 0);
    assert_int_equal(spsw_tf_set_gradient_ramp(tf, 5.0, 20.0), 0);
    return tf;
}

static void view(spsw_factor_t *f, const spsw_volume_t *v, double az, double el, int persp)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    spsw_camera_t cam;
    const double sp[3] = {1, 1, 1};
    assert_int_equal(spsw_camera_orbit(&cam, d.domain, sp, az, el, 0, persp ? 30 : 0, 96, 96), 0);
    assert_int_equal(spsw_factor_compute(f, &cam, d.domain, d.spacing), 0);
}

static spsw_renderer_t *renderer(const spsw_tf_t *tf, float ert, int threads, size_t limit)
{
    spsw_renderer_t *r = NULL;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    assert_int_equal(spsw_renderer_set_ert(r, ert), 0);
    assert_int_equal(spsw_renderer_set_threads(r, threads), 0);
    assert_int_equal(spsw_renderer_set_cache_limit(r, limit), 0);
    return r;
}

/* kept box == slabs == threads, bit for bit, for a volume and tf */
static void same_pixels(const spsw_volume_t *v, const spsw_tf_t *tf, const char *name)
{
    const double views[][2] = {{0, 0}, {35, 20}, {100, -40}, {200, 70}, {290, 10}};
    const int nv = tu_quick() ? 2 : 5;
    for (int persp = 0; persp < 2; persp++)
        for (int e = 0; e < 2; e++) {
            const float ert = e ? 0.95f : 1.0f;
            spsw_renderer_t *kept = renderer(tf, ert, 1, SPSW_CACHE_DEFAULT_BYTES);
            spsw_renderer_t *slab = renderer(tf, ert, 1, 0);
            spsw_renderer_t *tiny = renderer(tf, ert, 3, 4096);
            for (int q = 0; q < nv; q++) {
                spsw_factor_t f;
                view(&f, v, views[q][0], views[q][1], persp);
                for (int n = 1; n <= 3; n += 2) {
                    spsw_plane_t a, a2, b, c;
                    tu_render_plane(kept, v, &f, n, 0, 0, &a);  /* first frame: by slabs */
                    tu_render_plane(kept, v, &f, n, 0, 0, &a2); /* second: builds and keeps */
                    spsw_plane_free(&a2, NULL);
                    tu_render_plane(kept, v, &f, n, 0, 0, &a2); /* third: from the kept boxes */
                    tu_render_plane(slab, v, &f, n, 0, 0, &b);
                    tu_render_plane(tiny, v, &f, n, 0, 0, &c);
                    const double d1 = tu_plane_maxdiff(&a, &a2), d2 = tu_plane_maxdiff(&a, &b),
                                 d3 = tu_plane_maxdiff(&a, &c);
                    if (d1 != 0 || d2 != 0 || d3 != 0)
                        printf("%s view %d persp %d ert %.2f n %d: kept/again %g kept/slabs %g kept/3 threads %g\n",
                               name, q, persp, ert, n, d1, d2, d3);
                    assert_true(d1 == 0 && d2 == 0 && d3 == 0);
                    assert_true(tu_plane_sum_alpha(&a) > 1.0);
                    spsw_plane_free(&a, NULL);
                    spsw_plane_free(&a2, NULL);
                    spsw_plane_free(&b, NULL);
                    spsw_plane_free(&c, NULL);
                }
            }
            spsw_cache_info_t ki, si, ti;
            assert_int_equal(spsw_renderer_get_cache_info(kept, &ki), 0);
            assert_int_equal(spsw_renderer_get_cache_info(slab, &si), 0);
            assert_int_equal(spsw_renderer_get_cache_info(tiny, &ti), 0);
            /* keys are view-independent: a later view of the same axis hits at once */
            assert_true(ki.builds >= 1 && ki.slabbed >= 1 && ki.hits >= (unsigned long)nv * 4);
            assert_true(ki.builds + ki.hits + ki.slabbed == (unsigned long)nv * 12);
            assert_true(ki.bytes > 0 && ki.voxels > 0 && ki.runs > 0);
            assert_true(si.builds == 0 && si.hits == 0 && si.slabbed == (unsigned long)nv * 4 && si.bytes == 0);
            assert_true(ti.slabbed > 0 && ti.bytes <= 4096);
            spsw_renderer_destroy(kept);
            spsw_renderer_destroy(slab);
            spsw_renderer_destroy(tiny);
        }
}

static void test_cache_slabs_threads_same(void **state)
{
    (void)state;
    spsw_volume_t *ml = NULL, *blobs = NULL;
    assert_int_equal(spsw_volume_synthetic(&ml, "marschner-lobb", 33, NULL), 0);
    assert_int_equal(spsw_volume_synthetic(&blobs, "blobs", 48, NULL), 0);
    spsw_tf_t *tml = tu_default_tf(ml), *tb = tu_default_tf(blobs), *tr = ramp_tf();
    same_pixels(ml, tml, "marschner-lobb");
    same_pixels(blobs, tb, "blobs");
    same_pixels(blobs, tr, "blobs, gradient ramp");
    spsw_volume_t *brain = tu_brain();
    if (brain) {
        same_pixels(brain, tr, "brainsmall, gradient ramp");
        spsw_volume_destroy(brain);
    }
    spsw_tf_destroy(tml);
    spsw_tf_destroy(tb);
    spsw_tf_destroy(tr);
    spsw_volume_destroy(ml);
    spsw_volume_destroy(blobs);
    if (!brain) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON); /* the synthetic volumes ran */
}

/* Modify the array in place, touch, render: the image is a fresh volume's. */
static void test_generations(void **state)
{
    (void)state;
    spsw_volume_t *src = NULL;
    assert_int_equal(spsw_volume_synthetic(&src, "blobs", 40, NULL), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(src, &d);
    const size_t n = (size_t)d.dims[0] * d.dims[1] * d.dims[2];
    uint8_t *arr = malloc(n), *arr2 = malloc(n);
    assert_non_null(arr);
    assert_non_null(arr2);
    memcpy(arr, d.data, n);
    spsw_volume_desc_t bd = d;
    bd.data = arr;
    bd.copy = 0;
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &bd, NULL), 0);
    spsw_tf_t *tf = ramp_tf();
    spsw_renderer_t *r = renderer(tf, 1.0f, 1, SPSW_CACHE_DEFAULT_BYTES);
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    sh.enabled = 1;
    assert_int_equal(spsw_renderer_set_shading(r, &sh), 0);
    spsw_factor_t f;
    view(&f, v, 30, 25, 0);
    spsw_plane_t p0, p1, ref;
    const unsigned long long g0 = spsw_volume_generation(v);
    tu_render_plane(r, v, &f, 2, 0, 0, &p0);
    /* the simulation writes its next step into the same array: shift by 3 voxels along x */
    for (size_t i = 0; i < n; i++) arr[i] = (i % (size_t)d.dims[0]) >= 3 ? ((const uint8_t *)d.data)[i - 3] : 0;
    assert_int_equal(spsw_volume_touch(v), 0);
    assert_true(spsw_volume_generation(v) != g0);
    tu_render_plane(r, v, &f, 2, 0, 0, &p1);
    /* a fresh volume and a fresh renderer on a copy of the new data */
    memcpy(arr2, arr, n);
    bd.data = arr2;
    spsw_volume_t *fresh = NULL;
    assert_int_equal(spsw_volume_create(&fresh, &bd, NULL), 0);
    spsw_renderer_t *r2 = renderer(tf, 1.0f, 1, SPSW_CACHE_DEFAULT_BYTES);
    assert_int_equal(spsw_renderer_set_shading(r2, &sh), 0);
    tu_render_plane(r2, fresh, &f, 2, 0, 0, &ref);
    assert_true(tu_plane_maxdiff(&p0, &p1) > 0.01);
    assert_true(tu_plane_maxdiff(&p1, &ref) == 0);
    spsw_plane_free(&p1, NULL);
    spsw_plane_free(&ref, NULL);
    /* set_data to another array starts a generation too */
    const unsigned long long g1 = spsw_volume_generation(v);
    assert_int_equal(spsw_volume_set_data(v, d.data), 0);
    assert_true(spsw_volume_generation(v) != g1);
    tu_render_plane(r, v, &f, 2, 0, 0, &p1);
    assert_true(tu_plane_maxdiff(&p0, &p1) == 0);
    spsw_plane_free(&p1, NULL);
    /* changing the transfer function in place: as a fresh renderer renders it */
    const spsw_tf_point_t p[] = {{0, 1, 0.5f, 0.2f, 0}, {60, 1, 0.5f, 0.2f, 0}, {120, 1, 1, 1, 0.6f}};
    assert_int_equal(spsw_tf_set_points(tf, p, 3), 0);
    tu_render_plane(r, v, &f, 2, 0, 0, &p1);
    spsw_renderer_t *r3 = renderer(tf, 1.0f, 1, SPSW_CACHE_DEFAULT_BYTES);
    assert_int_equal(spsw_renderer_set_shading(r3, &sh), 0);
    tu_render_plane(r3, v, &f, 2, 0, 0, &ref);
    assert_true(tu_plane_maxdiff(&p0, &p1) > 0.01);
    assert_true(tu_plane_maxdiff(&p1, &ref) == 0);
    spsw_cache_info_t ci;
    spsw_renderer_get_cache_info(r, &ci);
    assert_true(ci.builds + ci.slabbed >= 4);
    assert_int_equal(spsw_volume_touch(NULL), SPSW_EINVAL);
    assert_true(spsw_volume_generation(NULL) == 0);
    spsw_plane_free(&p0, NULL);
    spsw_plane_free(&p1, NULL);
    spsw_plane_free(&ref, NULL);
    spsw_renderer_destroy(r);
    spsw_renderer_destroy(r2);
    spsw_renderer_destroy(r3);
    spsw_volume_destroy(v);
    spsw_volume_destroy(fresh);
    spsw_volume_destroy(src);
    spsw_tf_destroy(tf);
    free(arr);
    free(arr2);
}

/* Tables against powf/expm1f/log1pf: the 8-bit image moves by <= 2 levels. */
static int exact_vs_tables(const spsw_volume_t *v, const spsw_tf_t *tf, int persp, const char *name)
{
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    sh.enabled = 1;
    sh.ambient = 0.18f;
    sh.diffuse = 0.35f;
    sh.specular = 0.39f;
    sh.shininess = 10.0f;
    int worst = 0;
    spsw_renderer_t *a = renderer(tf, 0.95f, 1, SPSW_CACHE_DEFAULT_BYTES);
    spsw_renderer_t *b = renderer(tf, 0.95f, 1, SPSW_CACHE_DEFAULT_BYTES);
    assert_int_equal(spsw_renderer_set_shading(a, &sh), 0);
    assert_int_equal(spsw_renderer_set_shading(b, &sh), 0);
    assert_int_equal(spsw_renderer_set_exact(b, 1), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    const int W = 160;
    uint8_t *ia = malloc(4 * W * W), *ib = malloc(4 * W * W);
    assert_non_null(ia);
    assert_non_null(ib);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    for (int q = 0; q < (tu_quick() ? 2 : 6); q++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, q * 37.0, 20.0, 0, persp ? 30 : 0, W, W), 0);
        assert_int_equal(spsw_render_image(a, v, &cam, &o, ia, 4 * W, NULL), 0);
        assert_int_equal(spsw_render_image(b, v, &cam, &o, ib, 4 * W, NULL), 0);
        int m = tu_rgba_maxdiff(ia, ib, 4 * (size_t)W * W);
        if (m > worst) worst = m;
    }
    printf("%s, %s: tables vs exact, worst 8-bit difference %d\n", name, persp ? "perspective" : "parallel", worst);
    assert_true(worst <= 2);
    free(ia);
    free(ib);
    spsw_renderer_destroy(a);
    spsw_renderer_destroy(b);
    return worst;
}

/* The same voxels in other memory layouts (x, y or z fastest; a negative
 * stride; u8 and f32) give the same pixels bit for bit: the preprocessing
 * reads slices in place, in memory order, or from a copy in slice order
 * (when the principal axis is the contiguous one), and none of that shows. */
/* One u8 volume in four memory layouts (and as float): the same planes,
 * whichever axis is contiguous, through the slab path (first frame of a
 * key: slices read in place, or through the window copy when the principal
 * axis is the contiguous one) and the build (in chunks). */
static void layouts_same(const spsw_volume_t *src)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(src, &d);
    assert_int_equal(d.dtype, SPSW_U8);
    const int nx = d.dims[0], ny = d.dims[1], nz = d.dims[2];
    const size_t n = (size_t)nx * ny * nz;
    const uint8_t *s8 = d.data;
    spsw_tf_t *tf = ramp_tf();
    spsw_renderer_t *r = renderer(tf, 1.0f, 2, SPSW_CACHE_DEFAULT_BYTES);
    for (int dt = 0; dt < 2; dt++) {
        const size_t ds = dt ? 4 : 1;
        /* layout L: fastest axis perm[L][0], then [1], then [2]; L = 3: x fastest, y reversed */
        static const int perm[4][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 1, 2}};
        spsw_volume_t *vol[4];
        unsigned char *buf[4];
        for (int L = 0; L < 4; L++) {
            ptrdiff_t st[3];
            size_t acc = ds;
            for (int q = 0; q < 3; q++) {
                st[perm[L][q]] = (ptrdiff_t)acc;
                acc *= (size_t)d.dims[perm[L][q]];
            }
            buf[L] = malloc(n * ds);
            assert_non_null(buf[L]);
            unsigned char *first = buf[L];
            if (L == 3) { /* y runs backwards in memory */
                first = buf[L] + (size_t)(ny - 1) * (size_t)st[1];
                st[1] = -st[1];
            }
            for (int z = 0; z < nz; z++)
                for (int y = 0; y < ny; y++)
                    for (int x = 0; x < nx; x++) {
                        const uint8_t v8 = s8[((size_t)z * ny + y) * nx + x];
                        unsigned char *o = first + x * st[0] + y * st[1] + z * st[2];
                        if (dt) {
                            const float fv = (float)v8;
                            memcpy(o, &fv, 4);
                        } else {
                            *o = v8;
                        }
                    }
            spsw_volume_desc_t e;
            memset(&e, 0, sizeof e);
            e.dtype = dt ? SPSW_F32 : SPSW_U8;
            memcpy(e.dims, d.dims, sizeof e.dims);
            memcpy(e.strides, st, sizeof st);
            memcpy(e.spacing, d.spacing, sizeof e.spacing);
            e.data = first;
            assert_int_equal(spsw_volume_create(&vol[L], &e, NULL), 0);
        }
        const double views[][2] = {{90, 0}, {270, 10}, {0, 0}, {35, 20}, {10, 80}, {100, -40}};
        for (int persp = 0; persp < 3; persp++)
            for (size_t q = 0; q < sizeof views / sizeof views[0]; q++) {
                spsw_factor_t f;
                view(&f, vol[0], views[q][0], views[q][1], persp == 1);
                if (persp == 2) { /* supersampled: interpolated layers read the next slice too */
                    const spsw_camera_t cam = f.camera;
                    assert_int_equal(spsw_factor_compute_supersampled(&f, &cam, d.dims, d.spacing, 2), 0);
                }
                spsw_plane_t ref;
                tu_render_plane(r, vol[0], &f, 2, 0, 0, &ref);
                assert_true(tu_plane_sum_alpha(&ref) > 1.0);
                for (int L = 1; L < 4; L++) {
                    spsw_plane_t p;
                    tu_render_plane(r, vol[L], &f, 2, 0, 0, &p);
                    const double m = tu_plane_maxdiff(&ref, &p);
                    if (m != 0) printf("dtype %d view %zu persp %d layout %d: max diff %g\n", dt, q, persp, L, m);
                    assert_true(m == 0);
                    spsw_plane_free(&p, NULL);
                }
                spsw_plane_free(&ref, NULL);
            }
        for (int L = 0; L < 4; L++) {
            spsw_volume_destroy(vol[L]);
            free(buf[L]);
        }
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
}

static void test_layouts_same(void **state)
{
    (void)state;
    spsw_volume_t *brain = tu_brain(), *odd = NULL;
    /* 37: slice rows not a multiple of the 16-byte blocks of the copies */
    assert_int_equal(spsw_volume_synthetic(&odd, "blobs", 37, NULL), 0);
    layouts_same(odd);
    if (brain) layouts_same(brain);
    spsw_volume_destroy(odd);
    spsw_volume_destroy(brain);
}

static void test_tables_within_two_levels(void **state)
{
    (void)state;
    spsw_volume_t *blobs = NULL;
    assert_int_equal(spsw_volume_synthetic(&blobs, "blobs", 64, NULL), 0);
    spsw_tf_t *tr = ramp_tf();
    for (int persp = 0; persp < 2; persp++) exact_vs_tables(blobs, tr, persp, "blobs 64");
    spsw_volume_t *brain = tu_brain();
    if (brain) {
        for (int persp = 0; persp < 2; persp++) exact_vs_tables(brain, tr, persp, "brainsmall");
        spsw_volume_destroy(brain);
    }
    spsw_tf_destroy(tr);
    spsw_volume_destroy(blobs);
    if (!brain) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON); /* the synthetic volume ran */
}

/* The eight-lane kernel (sample8, where the CPU has AVX2) and the four-lane
 * one (sample4) against one sample at a time: == . */
static void lanes_case(const spsw_volume_t *v, const spsw_tf_t *tf, const spsw_shading_t *sh, const char *name,
                       int *compared)
{
    const double views[][2] = {{20, 15}, {110, -35}, {250, 60}};
    const int nv = tu_quick() ? 2 : 3;
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    for (int persp = 0; persp < 2; persp++)
        for (int e = 0; e < 2; e++)
            for (int S = 1; S <= 2; S++)
                for (int q = 0; q < nv; q++) {
                    spsw_camera_t cam;
                    assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, views[q][0], views[q][1], 0,
                                                       persp ? 30 : 0, 80, 72), 0);
                    spsw_factor_t f;
                    assert_int_equal(spsw_factor_compute_supersampled(&f, &cam, d.domain, d.spacing, S), 0);
                    static const int lanes[3] = {8, 4, 1};
                    spsw_plane_t pl[3];
                    for (int k = 0; k < 3; k++) {
                        spsw__sw_lanes = lanes[k];
                        spsw_renderer_t *r = renderer(tf, e ? 0.95f : 1.0f, 1 + k % 2, SPSW_CACHE_DEFAULT_BYTES);
                        assert_int_equal(spsw_renderer_set_shading(r, sh), 0);
                        tu_render_plane(r, v, &f, 3, 0, 0, &pl[k]);
                        spsw_renderer_destroy(r);
                    }
                    spsw__sw_lanes = 8;
                    for (int k = 0; k < 2; k++) {
                        const double diff = tu_plane_maxdiff(&pl[k], &pl[2]);
                        if (diff != 0)
                            printf("%s persp %d ert %d S %d view %d: %d lanes vs 1 differ by %g\n", name, persp, e,
                                   S, q, lanes[k], diff);
                        assert_true(diff == 0);
                    }
                    assert_true(tu_plane_sum_alpha(&pl[0]) > 1.0);
                    for (int k = 0; k < 3; k++) spsw_plane_free(&pl[k], NULL);
                    (*compared)++;
                }
}

static void test_lanes_as_scalar(void **state)
{
    (void)state;
    spsw_volume_t *ml = NULL, *blobs = NULL, *odd = NULL;
    assert_int_equal(spsw_volume_synthetic(&ml, "marschner-lobb", 33, NULL), 0);
    assert_int_equal(spsw_volume_synthetic(&blobs, "blobs", 48, NULL), 0);
    /* float data with NaN and infinities: the lanes that classify to nothing */
    spsw_volume_desc_t d;
    spsw_volume_get_desc(ml, &d);
    const size_t n = (size_t)d.dims[0] * d.dims[1] * d.dims[2];
    assert_int_equal(d.dtype, SPSW_F32);
    float *vals = malloc(n * sizeof *vals);
    assert_non_null(vals);
    memcpy(vals, d.data, n * sizeof *vals);
    for (size_t i = 0; i < n; i += 97) vals[i] = i % 3 == 0 ? NAN : i % 3 == 1 ? INFINITY : -INFINITY;
    spsw_volume_desc_t od = d;
    od.data = vals;
    od.copy = 1;
    assert_int_equal(spsw_volume_create(&odd, &od, NULL), 0);
    free(vals);
    spsw_tf_t *tml = tu_default_tf(ml), *tb = tu_default_tf(blobs), *tr = ramp_tf(), *tmr = tu_default_tf(ml);
    assert_int_equal(spsw_tf_set_gradient_ramp(tmr, 0.02, 0.3), 0);
    spsw_shading_t sh[3];
    spsw_shading_default(&sh[0]);
    sh[1] = sh[0];
    sh[1].n_lights = 2;
    sh[1].specular = 0.0f;
    sh[1].light_dir[1][0] = -0.5f;
    sh[1].light_dir[1][1] = 0.2f;
    sh[1].light_dir[1][2] = 0.8f;
    sh[1].light_color[1][0] = 0.3f;
    sh[1].light_color[1][1] = 0.5f;
    sh[1].light_color[1][2] = 0.9f;
    sh[2] = sh[0];
    sh[2].enabled = 0;
    int compared = 0;
    for (int k = 0; k < 3; k++) {
        lanes_case(ml, tml, &sh[k], "marschner-lobb", &compared);
        lanes_case(ml, tmr, &sh[k], "marschner-lobb, gradient ramp", &compared);
        lanes_case(odd, tmr, &sh[k], "marschner-lobb with NaN and infinities", &compared);
        lanes_case(blobs, tb, &sh[k], "blobs", &compared);
        lanes_case(blobs, tr, &sh[k], "blobs, gradient ramp", &compared);
    }
    spsw_volume_t *brain = tu_brain();
    if (brain) {
        lanes_case(brain, tr, &sh[0], "brainsmall, gradient ramp", &compared);
        spsw_volume_destroy(brain);
    }
    printf("4 lanes == 1 lane in %d planes\n", compared);
    spsw_tf_destroy(tml);
    spsw_tf_destroy(tb);
    spsw_tf_destroy(tr);
    spsw_tf_destroy(tmr);
    spsw_volume_destroy(ml);
    spsw_volume_destroy(blobs);
    spsw_volume_destroy(odd);
    if (!brain) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON); /* the synthetic volumes ran */
}

/* The CPU warp's perspective rows by intervals against pixel by pixel:
 * the same bytes, over fields of view, zooms, off-centre and tilted
 * views, eyes close to the volume, odd screen sizes and backgrounds. */
static void test_perspective_warp_spans(void **state)
{
    (void)state;
    spsw_volume_t *ml = NULL;
    assert_int_equal(spsw_volume_synthetic(&ml, "marschner-lobb", 33, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(ml);
    spsw_renderer_t *r = renderer(tf, 0.95f, 2, SPSW_CACHE_DEFAULT_BYTES);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(ml, &d);
    const struct { double az, el, dist, fov, zoom; int w, h; } cs[] = {
        {20, 15, 0, 30, 1.0, 96, 96},    {110, -35, 0, 60, 1.6, 120, 72}, {250, 60, 0, 100, 0.6, 64, 101},
        {45, 35.26, 0, 40, 3.0, 97, 89}, {0, 0, 60, 90, 1.0, 80, 80},     {300, 80, 45, 120, 2.2, 111, 67},
        {180, -89, 0, 20, 5.0, 72, 72},  {90, 5, 38, 150, 1.0, 90, 60},
    };
    const int n = (int)(sizeof cs / sizeof cs[0]);
    int compared = 0;
    size_t drawn = 0;
    for (int c = 0; c < n; c++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, cs[c].az, cs[c].el, cs[c].dist, cs[c].fov,
                                           cs[c].w, cs[c].h), 0);
        if (cs[c].zoom != 1.0) assert_int_equal(spsw_camera_zoom(&cam, cs[c].zoom), 0);
        spsw_render_opts_t ro;
        spsw_render_opts_default(&ro);
        ro.parts = 1 + c % 3;
        const float bgs[2][4] = {{0, 0, 0, 0}, {0.2f, 0.4f, 0.9f, 1}};
        memcpy(ro.background, bgs[c & 1], sizeof ro.background);
        const size_t sz = (size_t)cs[c].w * cs[c].h * 4;
        uint8_t *img[2] = {malloc(sz), malloc(sz)};
        assert_non_null(img[0]);
        assert_non_null(img[1]);
        for (int k = 0; k < 2; k++) {
            spsw__warp_spans = !k;
            const int rc = spsw_render_image(r, ml, &cam, &ro, img[k], 4 * (size_t)cs[c].w, NULL);
            if (rc != 0) printf("case %d: %s\n", c, spsw_renderer_errmsg(r));
            assert_int_equal(rc, 0);
        }
        spsw__warp_spans = 1;
        size_t differ = 0;
        for (size_t i = 0; i < sz; i++) differ += img[0][i] != img[1][i];
        for (size_t i = 0; i < sz; i += 4) drawn += memcmp(img[0] + i, img[0], 4) != 0;
        if (differ) printf("perspective case %d: %zu bytes differ between spans and pixels\n", c, differ);
        assert_true(differ == 0);
        free(img[0]);
        free(img[1]);
        compared++;
    }
    printf("perspective warp: spans == pixels in %d views (%zu pixels not the corner's colour)\n", compared, drawn);
    assert_true(drawn > 1000);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(ml);
}

static void test_api_errors(void **state)
{
    (void)state;
    assert_int_equal(spsw_renderer_set_cache_limit(NULL, 0), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_get_cache_info(NULL, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_exact(NULL, 1), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_get_threads(NULL), 0);
    spsw_renderer_t *r = NULL;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_get_cache_info(r, NULL), SPSW_EINVAL);
    spsw_cache_info_t ci;
    assert_int_equal(spsw_renderer_get_cache_info(r, &ci), 0);
    assert_true(ci.entries == 0 && ci.bytes == 0 && ci.builds == 0);
    assert_int_equal(spsw_renderer_get_threads(r), 1);
    spsw_renderer_destroy(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_api_errors),
        cmocka_unit_test(test_cache_slabs_threads_same),
        cmocka_unit_test(test_generations),
        cmocka_unit_test(test_layouts_same),
        cmocka_unit_test(test_tables_within_two_levels),
        cmocka_unit_test(test_lanes_as_scalar),
        cmocka_unit_test(test_perspective_warp_spans),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
