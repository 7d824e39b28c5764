/* Robust value ranges (lib/core/range.c): percentiles against a sort of the
 * same values for every dtype, far outliers, NaN/inf skipped, the default
 * range's rules (u8 0..255, flat volumes, min..max mode), the errors. */
#include "testutil.h"

#include <float.h>

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* nearest rank: the value with ceil(p/100 * n) values at or below it */
static double rank_value(const double *sorted, size_t n, double p)
{
    double r = ceil(p / 100.0 * (double)n);
    size_t k = r < 1 ? 1 : r > (double)n ? n : (size_t)r;
    return sorted[k - 1];
}

static spsw_volume_t *wrap(spsw_dtype_t t, const void *data, int nx, int ny, int nz)
{
    spsw_volume_desc_t d = {.dtype = t, .dims = {nx, ny, nz}, .data = data};
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    return v;
}

static void check_against_sort(const spsw_volume_t *v, const double *vals, size_t n, double lo_p, double hi_p,
                               double rel)
{
    double *s = malloc(n * sizeof *s);
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (isfinite(vals[i])) s[m++] = vals[i];
    qsort(s, m, sizeof *s, cmp_d);
    double want_lo = rank_value(s, m, lo_p), want_hi = rank_value(s, m, hi_p);
    double lo, hi;
    assert_int_equal(spsw_volume_percentiles(v, lo_p, hi_p, &lo, &hi), 0);
    /* lo <= the exact percentile <= hi, and close */
    if (!(lo <= want_lo && hi >= want_hi && want_lo - lo <= rel * fabs(want_lo) && hi - want_hi <= rel * fabs(want_hi)))
        fail_msg("percentiles %g, %g: got %.17g .. %.17g, want %.17g .. %.17g", lo_p, hi_p, lo, hi, want_lo, want_hi);
    free(s);
}

static void test_integers_exact(void **st)
{
    (void)st;
    /* 0..9999 once each in a scrambled order, plus two far outliers */
    enum { N = 10002 };
    static uint16_t u[N];
    static double dv[N];
    for (int i = 0; i < N - 2; i++) u[i] = (uint16_t)((i * 7919) % 10000);
    u[N - 2] = u[N - 1] = 65535;
    for (int i = 0; i < N; i++) dv[i] = u[i];
    spsw_volume_t *v = wrap(SPSW_U16, u, 2, 3, 1667);
    double lo, hi;
    assert_int_equal(spsw_volume_percentiles(v, 0.5, 99.5, &lo, &hi), 0);
    assert_true(lo == 50 && hi == 9951); /* ranks 51 and 9952 of 10002 */
    check_against_sort(v, dv, N, 0.5, 99.5, 0);
    check_against_sort(v, dv, N, 0, 100, 0);
    check_against_sort(v, dv, N, 25, 75, 0);
    check_against_sort(v, dv, N, 50, 50, 0);
    assert_int_equal(spsw_volume_percentiles(v, 0, 100, &lo, &hi), 0);
    assert_true(lo == 0 && hi == 65535);
    /* the default range is the percentiles, min..max on request */
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &lo, &hi), 0);
    assert_true(lo == 50 && hi == 9951);
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_MINMAX, &lo, &hi), 0);
    assert_true(lo == 0 && hi == 65535);
    spsw_volume_destroy(v);
}

static void test_every_dtype_against_a_sort(void **st)
{
    (void)st;
    enum { NX = 17, NY = 13, NZ = 11, NV = NX * NY * NZ };
    static const spsw_dtype_t types[] = {SPSW_U8, SPSW_I8, SPSW_U16, SPSW_I16, SPSW_U32, SPSW_I32, SPSW_F32, SPSW_F64};
    static unsigned char buf[NV * 8];
    static double vals[NV];
    unsigned seed = 12345;
    for (size_t t = 0; t < sizeof types / sizeof types[0]; t++) {
        for (int i = 0; i < NV; i++) {
            seed = seed * 1103515245u + 12345u;
            double r = (double)(seed >> 8) / (double)(1u << 24); /* [0, 1) */
            double x;
            switch (types[t]) {
            case SPSW_U8: { uint8_t q = (uint8_t)(r * 256); memcpy(buf + i, &q, 1); x = q; break; }
            case SPSW_I8: { int8_t q = (int8_t)(r * 256 - 128); memcpy(buf + i, &q, 1); x = q; break; }
            case SPSW_U16: { uint16_t q = (uint16_t)(r * r * 65535); memcpy(buf + 2 * i, &q, 2); x = q; break; }
            case SPSW_I16: { int16_t q = (int16_t)(r * 4000 - 1024); memcpy(buf + 2 * i, &q, 2); x = q; break; }
            case SPSW_U32: { uint32_t q = (uint32_t)(r * 4.2e9); memcpy(buf + 4 * i, &q, 4); x = q; break; }
            case SPSW_I32: { int32_t q = (int32_t)(r * 4e9 - 2e9); memcpy(buf + 4 * i, &q, 4); x = q; break; }
            case SPSW_F32: {
                float q = (float)(exp(20 * r) - 3);
                if (i % 97 == 0) q = NAN;
                if (i % 89 == 0) q = -INFINITY;
                memcpy(buf + 4 * i, &q, 4);
                x = q;
                break;
            }
            default: {
                double q = (r - 0.5) * 1e-3;
                if (i == 5) q = 1e300; /* far outliers both ways */
                if (i == 6) q = -1e300;
                if (i % 101 == 0) q = NAN;
                memcpy(buf + 8 * i, &q, 8);
                x = q;
                break;
            }
            }
            vals[i] = x;
        }
        spsw_volume_t *v = wrap(types[t], buf, NX, NY, NZ);
        const double ps[][2] = {{0.5, 99.5}, {0, 100}, {1, 99}, {10, 90}, {50, 50}, {0, 0}, {100, 100}};
        for (size_t k = 0; k < sizeof ps / sizeof ps[0]; k++) check_against_sort(v, vals, NV, ps[k][0], ps[k][1], 1e-7);
        spsw_volume_destroy(v);
    }
}

static void test_default_range_rules(void **st)
{
    (void)st;
    /* u8: 0..255 by default whatever the data; min..max on request */
    uint8_t b[64];
    for (int i = 0; i < 64; i++) b[i] = (uint8_t)(100 + i);
    spsw_volume_t *v = wrap(SPSW_U8, b, 4, 4, 4);
    double lo, hi;
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &lo, &hi), 0);
    assert_true(lo == 0 && hi == 255);
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_MINMAX, &lo, &hi), 0);
    assert_true(lo == 100 && hi == 163);
    assert_int_equal(spsw_volume_default_range(v, 7, &lo, &hi), SPSW_EINVAL);
    spsw_volume_destroy(v);
    /* mostly one value: the percentiles coincide, so min..max */
    float f[64];
    for (int i = 0; i < 64; i++) f[i] = 2.0f;
    f[10] = -1.0f;
    v = wrap(SPSW_F32, f, 4, 4, 4);
    assert_int_equal(spsw_volume_percentiles(v, 0.5, 99.5, &lo, &hi), 0);
    assert_true(lo == -1 && hi == 2); /* rank 1 of 64 is the minimum */
    f[10] = 2.0f;
    assert_int_equal(spsw_volume_percentiles(v, 0.5, 99.5, &lo, &hi), 0);
    assert_true(lo == 2 && hi == 2);
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &lo, &hi), 0);
    assert_true(lo == 2 && hi == 3); /* flat: widened */
    for (int i = 0; i < 64; i++) f[i] = 3e38f;
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &lo, &hi), 0);
    assert_true(hi > lo && isfinite(hi) && fabs(lo - 3e38) < 1e33);
    /* no finite value */
    for (int i = 0; i < 64; i++) f[i] = NAN;
    assert_int_equal(spsw_volume_percentiles(v, 0.5, 99.5, &lo, &hi), SPSW_ERANGE);
    assert_true(isnan(lo) && isnan(hi));
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_ROBUST, &lo, &hi), SPSW_ERANGE);
    assert_int_equal(spsw_volume_default_range(v, SPSW_RANGE_MINMAX, &lo, &hi), SPSW_ERANGE);
    /* bad arguments */
    assert_int_equal(spsw_volume_percentiles(v, 60, 40, &lo, &hi), SPSW_EINVAL);
    assert_int_equal(spsw_volume_percentiles(v, -1, 40, &lo, &hi), SPSW_EINVAL);
    assert_int_equal(spsw_volume_percentiles(v, 1, 101, &lo, &hi), SPSW_EINVAL);
    assert_int_equal(spsw_volume_percentiles(v, NAN, 50, &lo, &hi), SPSW_EINVAL);
    assert_int_equal(spsw_volume_percentiles(NULL, 1, 2, &lo, &hi), SPSW_EINVAL);
    assert_int_equal(spsw_volume_default_range(NULL, SPSW_RANGE_ROBUST, &lo, &hi), SPSW_EINVAL);
    spsw_volume_destroy(v);
}

static void test_strided_block(void **st)
{
    (void)st;
    /* a reversed, strided view sees exactly its own voxels */
    static int16_t big[8][9][10];
    static double vals[4 * 5 * 6];
    int n = 0;
    for (int z = 0; z < 8; z++)
        for (int y = 0; y < 9; y++)
            for (int x = 0; x < 10; x++) big[z][y][x] = (int16_t)(x * 100 + y * 10 + z - 3000 * (x == 0));
    spsw_volume_desc_t d = {.dtype = SPSW_I16, .dims = {6, 5, 4}, .data = &big[1][2][9],
                            .strides = {-2, (ptrdiff_t)sizeof big[0][0], (ptrdiff_t)sizeof big[0]},
                            .offset = {0, 0, 0}, .domain = {6, 5, 4}};
    for (int z = 0; z < 4; z++)
        for (int y = 0; y < 5; y++)
            for (int x = 0; x < 6; x++) vals[n++] = big[1 + z][2 + y][9 - x];
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    check_against_sort(v, vals, (size_t)n, 0.5, 99.5, 0);
    check_against_sort(v, vals, (size_t)n, 20, 70, 0);
    spsw_volume_destroy(v);
}

/* Out of memory: an allocator that fails is SPSW_ENOMEM, not a crash. */
static void *counted_alloc(void *o, size_t n)
{
    int *left = o;
    if ((*left)-- <= 0) return NULL;
    return malloc(n);
}
static void counted_free(void *o, void *p)
{
    (void)o;
    free(p);
}

static void test_enomem(void **st)
{
    (void)st;
    float f[27];
    for (int i = 0; i < 27; i++) f[i] = (float)i;
    int left = 2; /* the object and its copy of the data, then nothing */
    spsw_allocator_t a = {counted_alloc, counted_free, &left};
    spsw_volume_desc_t d = {.dtype = SPSW_F32, .dims = {3, 3, 3}, .data = f, .copy = 1};
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, &a), 0);
    left = 0;
    double lo, hi;
    assert_int_equal(spsw_volume_percentiles(v, 1, 99, &lo, &hi), SPSW_ENOMEM);
    left = 10;
    assert_int_equal(spsw_volume_percentiles(v, 1, 99, &lo, &hi), 0);
    assert_true(lo == 0 && hi == 26);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_integers_exact),
        cmocka_unit_test(test_every_dtype_against_a_sort),
        cmocka_unit_test(test_default_range_rules),
        cmocka_unit_test(test_strided_block),
        cmocka_unit_test(test_enomem),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
