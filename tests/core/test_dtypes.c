/* Every dtype renders like float32: a volume of each dtype whose values are
 * those of a float32 reference (the sphere, mapped into the dtype's range)
 * gives exactly the reference's image -- the renderers load each voxel as a
 * float, so once the loaded floats agree nothing else may differ -- through
 * 1 and N boxes, parallel and perspective, shear-warp and ray casting; the
 * partition invariance holds for each dtype with the bounds of
 * test_invariance / test_raycast.  Then the range scan (exact, in double,
 * non-finite values skipped), borrowed strided data against a copy, and
 * NaN/inf voxels (transparent, never in the image). */
#include "testutil.h"

#include <float.h>

#define N 40
#define S 64
#define NV ((size_t)N * N * N)

static const spsw_dtype_t DTYPES[] = {SPSW_U8, SPSW_I8, SPSW_U16, SPSW_I16, SPSW_U32, SPSW_I32, SPSW_F32, SPSW_F64};
#define NDT (sizeof DTYPES / sizeof DTYPES[0])

static const char *dt_name(spsw_dtype_t t)
{
    static const char *n[] = {"?", "u8", "u16", "f32", "i8", "i16", "i32", "u32", "f64"};
    return (int)t >= 1 && (int)t <= 8 ? n[t] : "?";
}

static uint8_t sphere[NV];

/* The value the test stores for sphere value s in dtype t (exact in double). */
static double mapped(spsw_dtype_t t, int s)
{
    switch (t) {
    case SPSW_U8: return s;
    case SPSW_I8: return s - 128;
    case SPSW_U16: return s * 257;
    case SPSW_I16: return (s - 128) * 129;
    case SPSW_U32: return s * 16777259.0;      /* up to 4.28e9: beyond 2^24, rounded on load */
    case SPSW_I32: return (s - 128) * 1000003.0;
    case SPSW_F32: return (double)(float)(s / 7.0);
    default: return s / 7.0 + 1e-12 * s;        /* f64: not a float, rounded on load */
    }
}

static void store(unsigned char *p, spsw_dtype_t t, double x)
{
    switch (t) {
    case SPSW_U8: *p = (uint8_t)x; break;
    case SPSW_I8: { int8_t v = (int8_t)x; memcpy(p, &v, 1); break; }
    case SPSW_U16: { uint16_t v = (uint16_t)x; memcpy(p, &v, 2); break; }
    case SPSW_I16: { int16_t v = (int16_t)x; memcpy(p, &v, 2); break; }
    case SPSW_U32: { uint32_t v = (uint32_t)x; memcpy(p, &v, 4); break; }
    case SPSW_I32: { int32_t v = (int32_t)x; memcpy(p, &v, 4); break; }
    case SPSW_F32: { float v = (float)x; memcpy(p, &v, 4); break; }
    default: memcpy(p, &x, 8); break;
    }
}

/* Packed array of the sphere in dtype t (malloc'ed). */
static unsigned char *make_data(spsw_dtype_t t)
{
    size_t e = spsw_dtype_size(t);
    unsigned char *d = malloc(NV * e);
    assert_non_null(d);
    for (size_t i = 0; i < NV; i++) store(d + i * e, t, mapped(t, sphere[i]));
    return d;
}

static spsw_volume_t *make_volume(spsw_dtype_t t, const void *data, int copy)
{
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = t;
    d.dims[0] = d.dims[1] = d.dims[2] = N;
    d.data = data;
    d.copy = copy;
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    return v;
}

/* The float32 reference of dtype t: each value as the renderer loads it. */
static float *make_ref(spsw_dtype_t t)
{
    float *f = malloc(NV * sizeof *f);
    assert_non_null(f);
    for (size_t i = 0; i < NV; i++) f[i] = (float)mapped(t, sphere[i]);
    return f;
}

static int setup(void **state)
{
    (void)state;
    spsw_volume_t *v = NULL;
    if (spsw_volume_synthetic(&v, "sphere", N, NULL) < 0) return -1;
    int lo[3] = {0, 0, 0}, hi[3] = {N, N, N};
    int rc = spsw_volume_copy_region(v, lo, hi, sphere, sizeof sphere);
    spsw_volume_destroy(v);
    return rc;
}

typedef struct { double az, el; } view_t;
static const view_t VIEWS[] = {{30, 20}, {0, 0}, {200, -15}, {45, 35.26439}};
static const int PARTS[] = {1, 3, 8};

/* Bounds (the same as test_invariance and test_raycast): a dtype's image
 * equals its float32 reference's exactly (0); N boxes against 1 box:
 * shear-warp float difference <= 1e-5 and 8-bit <= 1, ray casting 8-bit <= 1. */
#define SW_FLOAT_BOUND 1e-5
#define RGBA8_BOUND 1

/* The u8 cell value test (a table per transfer function, and its two
 * compares when the table is one interval of values with opacity) keeps
 * exactly the cells the float test keeps: a smooth u8 field, whose cells
 * span narrow ranges of every value, renders as its float32 copy (==)
 * under a threshold, a window, two windows (not an interval: the table),
 * opacity at 0 only, at 255 only, and none at all. */
static void test_u8_value_tests_as_float32(void **state)
{
    (void)state;
    enum { M = 40 };
    unsigned char *u = malloc(M * M * M);
    float *fl = malloc(M * M * M * sizeof *fl);
    assert_true(u && fl);
    for (int z = 0; z < M; z++)
        for (int y = 0; y < M; y++)
            for (int x = 0; x < M; x++) {
                const double w = 127.5 + 127.5 * sin(x / 5.0) * cos(y / 7.0) * sin(z / 3.0 + 1.0);
                const size_t i = ((size_t)z * M + y) * M + x;
                u[i] = (unsigned char)lrint(w);
                fl[i] = (float)u[i];
            }
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dims[0] = d.dims[1] = d.dims[2] = M;
    d.dtype = SPSW_U8;
    d.data = u;
    spsw_volume_t *vu, *vf;
    assert_int_equal(spsw_volume_create(&vu, &d, NULL), 0);
    d.dtype = SPSW_F32;
    d.data = fl;
    assert_int_equal(spsw_volume_create(&vf, &d, NULL), 0);
    /* opacity points (value, alpha): up to 8 */
    static const double TFS[][8][2] = {
        {{0, 0}, {24, 0}, {40, 0.8}, {255, 0.8}},                               /* threshold */
        {{0, 0}, {60, 0}, {61, 0.5}, {119, 0.5}, {120, 0}, {255, 0}},             /* window */
        {{0, 0}, {30, 0}, {31, 0.6}, {50, 0}, {200, 0}, {201, 0.6}, {255, 0.6}}, /* two windows */
        {{0, 0.7}, {1, 0}, {255, 0}},                                           /* at 0 only */
        {{0, 0}, {254, 0}, {255, 0.9}},                                         /* at 255 only */
        {{0, 0}, {255, 0}},                                                     /* none */
    };
    static const int NP[] = {4, 6, 7, 3, 3, 2};
    for (size_t k = 0; k < sizeof NP / sizeof NP[0]; k++) {
        spsw_tf_point_t pts[8];
        for (int i = 0; i < NP[k]; i++)
            pts[i] = (spsw_tf_point_t){TFS[k][i][0], 1.0f, 0.8f, 0.6f, (float)TFS[k][i][1]};
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create(&tf, 256, 0, 255, NULL), 0);
        assert_int_equal(spsw_tf_set_points(tf, pts, NP[k]), 0);
        spsw_renderer_t *ru, *rf; /* one each: their kept boxes are compared too */
        assert_int_equal(spsw_renderer_create(&ru, NULL), 0);
        assert_int_equal(spsw_renderer_create(&rf, NULL), 0);
        assert_int_equal(spsw_renderer_set_tf(ru, tf), 0);
        assert_int_equal(spsw_renderer_set_tf(rf, tf), 0);
        for (size_t vi = 0; vi < sizeof VIEWS / sizeof VIEWS[0]; vi++)
            for (int pass = 0; pass < 3; pass++) { /* by slabs (ERT on, off), then from the kept box */
                const int ert = pass == 0;
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, d.dims, (double[3]){1, 1, 1}, VIEWS[vi].az, VIEWS[vi].el,
                                                   0, 0.0, S, S), 0);
                spsw_factor_t f;
                assert_int_equal(spsw_factor_compute(&f, &cam, d.dims, (double[3]){1, 1, 1}), 0);
                assert_int_equal(spsw_renderer_set_ert(ru, ert ? 0.95f : 1.0f), 0);
                assert_int_equal(spsw_renderer_set_ert(rf, ert ? 0.95f : 1.0f), 0);
                spsw_plane_t pu, pf;
                tu_render_plane(ru, vu, &f, 1, 0, 0.5f, &pu);
                tu_render_plane(rf, vf, &f, 1, 0, 0.5f, &pf);
                const double m = tu_plane_maxdiff(&pu, &pf);
                if (m != 0) fail_msg("transfer function %zu, view %zu, pass %d: u8 differs from float32 by %.3g", k, vi, pass, m);
                if (k < 5) assert_true(tu_plane_sum_alpha(&pu) > 0.0);
                else assert_true(tu_plane_sum_alpha(&pu) == 0.0);
                spsw_plane_free(&pu, NULL);
                spsw_plane_free(&pf, NULL);
                /* the same cells kept (a looser u8 test would keep more) */
                spsw_cache_info_t cu, cf;
                assert_int_equal(spsw_renderer_get_cache_info(ru, &cu), 0);
                assert_int_equal(spsw_renderer_get_cache_info(rf, &cf), 0);
                if (cu.voxels != cf.voxels || cu.runs != cf.runs)
                    fail_msg("transfer function %zu, view %zu: u8 keeps %zu voxels in %zu runs, float32 %zu in %zu", k,
                             vi, cu.voxels, cu.runs, cf.voxels, cf.runs);
                if (pass == 2 && k < 5) assert_true(cu.voxels > 0 && cu.hits > 0);
            }
        spsw_renderer_destroy(ru);
        spsw_renderer_destroy(rf);
        spsw_tf_destroy(tf);
    }
    spsw_volume_destroy(vu);
    spsw_volume_destroy(vf);
    free(u);
    free(fl);
}

static void test_each_dtype_renders_as_float32(void **state)
{
    (void)state;
    double worst_inv = 0;
    int worst8 = 0, cases = 0;
    for (size_t k = 0; k < NDT; k++) {
        const spsw_dtype_t t = DTYPES[k];
        unsigned char *data = make_data(t);
        float *ref = make_ref(t);
        spsw_volume_t *v = make_volume(t, data, 0), *vr = make_volume(SPSW_F32, ref, 0);
        double lo, hi;
        assert_int_equal(spsw_volume_minmax(vr, &lo, &hi), 0);
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_default(&tf, lo, hi, NULL), 0);
        spsw_renderer_t *r;
        assert_int_equal(spsw_renderer_create(&r, NULL), 0);
        assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
        spsw_volume_desc_t d;
        spsw_volume_get_desc(v, &d);
        uint8_t *a8 = malloc(S * S * 4), *b8 = malloc(S * S * 4);
        for (int method = 0; method < 2; method++)
            for (int proj = 0; proj < 2; proj++)
                for (size_t vi = 0; vi < sizeof VIEWS / sizeof VIEWS[0]; vi++) {
                    spsw_camera_t cam;
                    assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, VIEWS[vi].az, VIEWS[vi].el, 0,
                                                       proj ? 40.0 : 0.0, S, S), 0);
                    spsw_factor_t f;
                    assert_int_equal(spsw_factor_compute(&f, &cam, d.domain, d.spacing), 0);
                    spsw_plane_t one;
                    for (size_t pi = 0; pi < sizeof PARTS / sizeof PARTS[0]; pi++) {
                        spsw_plane_t pd, pr;
                        tu_render_plane(r, v, &f, PARTS[pi], method, 0.5f, &pd);
                        tu_render_plane(r, vr, &f, PARTS[pi], method, 0.5f, &pr);
                        double m = tu_plane_maxdiff(&pd, &pr);
                        if (m != 0)
                            fail_msg("%s %s %s az=%g N=%d: differs from its float32 reference by %.3g", dt_name(t),
                                     method ? "raycast" : "shear-warp", proj ? "perspective" : "parallel",
                                     VIEWS[vi].az, PARTS[pi], m);
                        spsw_plane_free(&pr, NULL);
                        if (pi == 0) {
                            assert_true(tu_plane_sum_alpha(&pd) > 1.0);
                            one = pd;
                            continue;
                        }
                        double inv = tu_plane_maxdiff(&one, &pd);
                        spsw_plane_to_rgba8(&one, NULL, a8, S, S, S * 4);
                        spsw_plane_to_rgba8(&pd, NULL, b8, S, S, S * 4);
                        int m8 = tu_rgba_maxdiff(a8, b8, S * S * 4);
                        if (m8 > RGBA8_BOUND || (!method && inv > SW_FLOAT_BOUND))
                            fail_msg("%s %s %s az=%g: %d boxes vs 1: float %.3g, 8-bit %d", dt_name(t),
                                     method ? "raycast" : "shear-warp", proj ? "perspective" : "parallel",
                                     VIEWS[vi].az, PARTS[pi], inv, m8);
                        if (!method && inv > worst_inv) worst_inv = inv;
                        if (m8 > worst8) worst8 = m8;
                        cases++;
                        spsw_plane_free(&pd, NULL);
                    }
                    spsw_plane_free(&one, NULL);
                }
        free(a8);
        free(b8);
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(v);
        spsw_volume_destroy(vr);
        free(data);
        free(ref);
    }
    printf("dtypes: every image equal to its float32 reference; %d N-box cases, worst shear-warp float "
           "difference %.3g, worst 8-bit %d\n", cases, worst_inv, worst8);
}

/* spsw_render_image: a u8 volume against its float32 copy (the u8 fast paths
 * of the kernel), and each dtype against its reference through the whole
 * pipeline. */
static void test_render_image_each_dtype(void **state)
{
    (void)state;
    uint8_t *a = malloc(S * S * 4), *b = malloc(S * S * 4);
    int worst_u8 = 0;
    for (size_t k = 0; k < NDT; k++) {
        const spsw_dtype_t t = DTYPES[k];
        unsigned char *data = make_data(t);
        float *ref = make_ref(t);
        spsw_volume_t *v = make_volume(t, data, 1), *vr = make_volume(SPSW_F32, ref, 0);
        free(data); /* v holds a copy */
        double lo, hi;
        assert_int_equal(spsw_volume_minmax(vr, &lo, &hi), 0);
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_default(&tf, lo, hi, NULL), 0);
        spsw_renderer_t *r;
        assert_int_equal(spsw_renderer_create(&r, NULL), 0);
        assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
        spsw_volume_desc_t d;
        spsw_volume_get_desc(v, &d);
        for (int method = 0; method < 2; method++) {
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, 30, 20, 0, 0, S, S), 0);
            spsw_render_opts_t o;
            spsw_render_opts_default(&o);
            o.parts = 4;
            o.method = method ? SPSW_RAYCAST : SPSW_SHEARWARP;
            assert_int_equal(spsw_render_image(r, v, &cam, &o, a, S * 4, NULL), 0);
            assert_int_equal(spsw_render_image(r, vr, &cam, &o, b, S * 4, NULL), 0);
            int m8 = tu_rgba_maxdiff(a, b, S * S * 4);
            if (t == SPSW_U8) {
                if (m8 > worst_u8) worst_u8 = m8;
                assert_true(m8 <= RGBA8_BOUND);
            } else if (m8 != 0) {
                fail_msg("%s %s: the image differs from the float32 reference by %d", dt_name(t),
                         method ? "raycast" : "shear-warp", m8);
            }
        }
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(v);
        spsw_volume_destroy(vr);
        free(ref);
    }
    printf("u8 against its float32 copy: worst 8-bit difference %d\n", worst_u8);
    free(a);
    free(b);
}

/* The range scan is exact per dtype (in double, not rounded to float), and
 * borrowed strided data (z reversed, x padded) renders and copies like the
 * packed array. */
static void test_minmax_strides_copy(void **state)
{
    (void)state;
    for (size_t k = 0; k < NDT; k++) {
        const spsw_dtype_t t = DTYPES[k];
        const size_t e = spsw_dtype_size(t);
        unsigned char *data = make_data(t);
        spsw_volume_t *v = make_volume(t, data, 0);
        double lo, hi, wlo = DBL_MAX, whi = -DBL_MAX;
        for (size_t i = 0; i < NV; i++) {
            double x = mapped(t, sphere[i]);
            if (x < wlo) wlo = x;
            if (x > whi) whi = x;
        }
        assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
        if (lo != wlo || hi != whi) fail_msg("%s: minmax %.17g..%.17g, want %.17g..%.17g", dt_name(t), lo, hi, wlo, whi);
        /* the same voxels, x padded by 3, z reversed: borrowed in place */
        const size_t px = N + 3, slice = px * N * e;
        unsigned char *pad = calloc((size_t)N * slice, 1);
        assert_non_null(pad);
        for (int z = 0; z < N; z++)
            for (int y = 0; y < N; y++)
                memcpy(pad + (size_t)(N - 1 - z) * slice + (size_t)y * px * e,
                       data + ((size_t)z * N + y) * N * e, (size_t)N * e);
        spsw_volume_desc_t d;
        memset(&d, 0, sizeof d);
        d.dtype = t;
        d.dims[0] = d.dims[1] = d.dims[2] = N;
        d.strides[0] = (ptrdiff_t)e;
        d.strides[1] = (ptrdiff_t)(px * e);
        d.strides[2] = -(ptrdiff_t)slice;
        d.data = pad + (size_t)(N - 1) * slice;
        spsw_volume_t *vs = NULL, *vc = NULL;
        assert_int_equal(spsw_volume_create(&vs, &d, NULL), 0);
        d.copy = 1;
        assert_int_equal(spsw_volume_create(&vc, &d, NULL), 0);
        unsigned char *back = malloc(NV * e);
        int rlo[3] = {0, 0, 0}, rhi[3] = {N, N, N};
        assert_int_equal(spsw_volume_copy_region(vs, rlo, rhi, back, NV * e), 0);
        assert_memory_equal(back, data, NV * e);
        assert_int_equal(spsw_volume_copy_region(vc, rlo, rhi, back, NV * e), 0);
        assert_memory_equal(back, data, NV * e);
        int slo[3] = {3, 5, 7}, shi[3] = {20, 9, 31};
        size_t sn = (size_t)17 * 4 * 24 * e;
        unsigned char *sub = malloc(sn);
        assert_int_equal(spsw_volume_copy_region(vs, slo, shi, sub, sn), 0);
        for (int z = 7; z < 31; z++)
            for (int y = 5; y < 9; y++)
                assert_memory_equal(sub + (((size_t)(z - 7) * 4 + (y - 5)) * 17) * e,
                                    data + (((size_t)z * N + y) * N + 3) * e, 17 * e);
        assert_int_equal(spsw_volume_copy_region(vs, slo, shi, sub, sn - 1), SPSW_ERANGE);
        free(sub);
        free(back);
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_default(&tf, lo, hi, NULL), 0);
        spsw_renderer_t *r;
        assert_int_equal(spsw_renderer_create(&r, NULL), 0);
        assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
        spsw_camera_t cam;
        int dom[3] = {N, N, N};
        double sp[3] = {1, 1, 1};
        assert_int_equal(spsw_camera_orbit(&cam, dom, sp, 120, -30, 0, 35, S, S), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, sp), 0);
        for (int method = 0; method < 2; method++) {
            spsw_plane_t p0, p1, p2;
            tu_render_plane(r, v, &f, 3, method, 0.5f, &p0);
            tu_render_plane(r, vs, &f, 3, method, 0.5f, &p1);
            tu_render_plane(r, vc, &f, 3, method, 0.5f, &p2);
            assert_true(tu_plane_maxdiff(&p0, &p1) == 0);
            assert_true(tu_plane_maxdiff(&p0, &p2) == 0);
            spsw_plane_free(&p0, NULL);
            spsw_plane_free(&p1, NULL);
            spsw_plane_free(&p2, NULL);
        }
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(vs);
        spsw_volume_destroy(vc);
        spsw_volume_destroy(v);
        free(pad);
        free(data);
    }
}

/* ---------------------------------------------------------------- non-finite */
static void fill_nonfinite(unsigned char *p, spsw_dtype_t t, size_t i)
{
    const double vals[3] = {NAN, INFINITY, -INFINITY};
    store(p, t, vals[i % 3]);
}

static void test_minmax_nonfinite(void **state)
{
    (void)state;
    for (int k = 0; k < 2; k++) {
        const spsw_dtype_t t = k ? SPSW_F64 : SPSW_F32;
        const size_t e = spsw_dtype_size(t), n = 4 * 4 * 4;
        unsigned char *buf = malloc(n * e);
        for (size_t i = 0; i < n; i++) fill_nonfinite(buf + i * e, t, i);
        spsw_volume_desc_t d;
        memset(&d, 0, sizeof d);
        d.dtype = t;
        d.dims[0] = d.dims[1] = d.dims[2] = 4;
        d.data = buf;
        spsw_volume_t *v = NULL;
        assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
        double lo = 0, hi = 0;
        assert_int_equal(spsw_volume_minmax(v, &lo, &hi), SPSW_ERANGE); /* no finite value */
        assert_true(isnan(lo) && isnan(hi));
        store(buf + 17 * e, t, 5.0);
        assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
        assert_true(lo == 5 && hi == 5);
        store(buf + 40 * e, t, -2.5);
        assert_int_equal(spsw_volume_minmax(v, &lo, &hi), 0);
        assert_true(lo == -2.5 && hi == 5);
        assert_int_equal(spsw_volume_minmax(v, NULL, &hi), SPSW_EINVAL);
        spsw_volume_destroy(v);
        free(buf);
    }
}

static void check_plane_finite(const spsw_plane_t *p)
{
    for (int y = 0; y < p->h; y++)
        for (int x = 0; x < 4 * p->w; x++) {
            float c = p->rgba[y * p->stride + x];
            if (!(c >= 0.0f && c <= 1.0f + 1e-6f)) fail_msg("pixel component %g at (%d, %d)", c, x / 4, y);
        }
}

/* NaN and +-inf voxels are transparent: a non-finite volume under a
 * transfer function that is opaque everywhere renders nothing at all (a
 * NaN classified as the table's first entry, as before, would show), and a
 * sphere with non-finite voxels scattered through it never puts NaN in an
 * image, never gains opacity anywhere (per pixel <= the clean sphere's),
 * and keeps the partition invariance. */
static void test_nonfinite_transparent(void **state)
{
    (void)state;
    spsw_tf_t *opaque;
    assert_int_equal(spsw_tf_create(&opaque, 256, 0, 1, NULL), 0);
    const spsw_tf_point_t pts[2] = {{0, 1, 1, 1, 0.5f}, {1, 1, 0.5f, 0, 0.5f}};
    assert_int_equal(spsw_tf_set_points(opaque, pts, 2), 0);
    for (int k = 0; k < 2; k++) {
        const spsw_dtype_t t = k ? SPSW_F64 : SPSW_F32;
        const size_t e = spsw_dtype_size(t);
        unsigned char *bad = malloc(NV * e), *clean = make_data(t), *spr = make_data(t);
        for (size_t i = 0; i < NV; i++) fill_nonfinite(bad + i * e, t, i);
        for (size_t i = 0; i < NV; i += 13) fill_nonfinite(spr + i * e, t, i / 13);
        spsw_volume_t *vb = make_volume(t, bad, 0), *vc = make_volume(t, clean, 0), *vs = make_volume(t, spr, 0);
        double lo, hi;
        assert_int_equal(spsw_volume_minmax(vc, &lo, &hi), 0);
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_default(&tf, lo, hi, NULL), 0);
        spsw_renderer_t *r;
        assert_int_equal(spsw_renderer_create(&r, NULL), 0);
        int dom[3] = {N, N, N};
        double sp[3] = {1, 1, 1};
        for (int method = 0; method < 2; method++)
            for (int proj = 0; proj < 2; proj++) {
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, dom, sp, 30, 20, 0, proj ? 40 : 0, S, S), 0);
                spsw_factor_t f;
                assert_int_equal(spsw_factor_compute(&f, &cam, dom, sp), 0);
                spsw_plane_t p;
                assert_int_equal(spsw_renderer_set_tf(r, opaque), 0);
                for (int n = 1; n <= 4; n += 3) {
                    tu_render_plane(r, vb, &f, n, method, 0.5f, &p);
                    if (tu_plane_sum_alpha(&p) != 0)
                        fail_msg("%s %s: a volume of NaN and inf is visible (alpha sum %g)", dt_name(t),
                                 method ? "raycast" : "shear-warp", tu_plane_sum_alpha(&p));
                    check_plane_finite(&p);
                    spsw_plane_free(&p, NULL);
                }
                assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
                spsw_plane_t pc, p1, pn;
                tu_render_plane(r, vc, &f, 1, method, 0.5f, &pc);
                tu_render_plane(r, vs, &f, 1, method, 0.5f, &p1);
                tu_render_plane(r, vs, &f, 5, method, 0.5f, &pn);
                check_plane_finite(&p1);
                check_plane_finite(&pn);
                assert_true(tu_plane_sum_alpha(&p1) > 1.0);
                for (int y = 0; y < pc.h; y++)
                    for (int x = 0; x < pc.w; x++) {
                        float ac = pc.rgba[y * pc.stride + 4 * x + 3], as = p1.rgba[y * p1.stride + 4 * x + 3];
                        if (as > ac + 1e-6f) fail_msg("(%d, %d): alpha %g with NaN voxels, %g without", x, y, as, ac);
                    }
                if (!method && tu_plane_maxdiff(&p1, &pn) > SW_FLOAT_BOUND)
                    fail_msg("%s shear-warp: NaN voxels break the partition invariance (%.3g)", dt_name(t),
                             tu_plane_maxdiff(&p1, &pn));
                uint8_t *a8 = malloc(S * S * 4), *b8 = malloc(S * S * 4);
                spsw_plane_to_rgba8(&p1, NULL, a8, S, S, S * 4);
                spsw_plane_to_rgba8(&pn, NULL, b8, S, S, S * 4);
                assert_true(tu_rgba_maxdiff(a8, b8, S * S * 4) <= RGBA8_BOUND);
                free(a8);
                free(b8);
                spsw_plane_free(&pc, NULL);
                spsw_plane_free(&p1, NULL);
                spsw_plane_free(&pn, NULL);
            }
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(vb);
        spsw_volume_destroy(vc);
        spsw_volume_destroy(vs);
        free(bad);
        free(clean);
        free(spr);
    }
    spsw_tf_destroy(opaque);
}

/* Unknown dtypes are refused wherever a dtype enters. */
static void test_dtype_sizes(void **state)
{
    (void)state;
    const size_t want[] = {0, 1, 2, 4, 1, 2, 4, 4, 8, 0};
    for (int t = 0; t <= 9; t++) assert_int_equal(spsw_dtype_size((spsw_dtype_t)t), want[t]);
    assert_int_equal(spsw_dtype_size((spsw_dtype_t)-1), 0);
    assert_int_equal(spsw_dtype_size((spsw_dtype_t)255), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_dtype_sizes),
        cmocka_unit_test(test_each_dtype_renders_as_float32),
        cmocka_unit_test(test_u8_value_tests_as_float32),
        cmocka_unit_test(test_render_image_each_dtype),
        cmocka_unit_test(test_minmax_strides_copy),
        cmocka_unit_test(test_minmax_nonfinite),
        cmocka_unit_test(test_nonfinite_transparent),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
