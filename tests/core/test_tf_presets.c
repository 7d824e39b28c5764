/* Named colormaps, opacity presets and whole presets (spsw_tf_create_preset):
 * every name builds a valid table, the colormaps' end points are their
 * published definitions', the opacity shapes are right at known points, bad
 * names and specs are refused with a message that lists the forms, and a
 * render with a preset is the same from 1 box and from 3 boxes. */
#include "testutil.h"

static const float *table_of(const spsw_tf_t *tf, int *entries)
{
    spsw_tf_info_t i;
    assert_int_equal(spsw_tf_get_info(tf, &i), 0);
    *entries = i.entries;
    return i.table;
}

static int count(const char *const *names)
{
    int n = 0;
    while (names[n]) n++;
    return n;
}

/* every colormap and preset: a table in [0,1], opacity monotone for the
 * monotone specs; the colormaps' luminance (for the sequential ones)
 * non-decreasing */
static void test_every_name(void **state)
{
    (void)state;
    const char *const *cm = spsw_tf_colormap_names(), *const *pr = spsw_tf_preset_names();
    assert_int_equal(count(cm), 7);
    assert_int_equal(count(pr), 3);
    for (int set = 0; set < 2; set++) {
        const char *const *names = set ? pr : cm;
        for (int k = 0; names[k]; k++) {
            spsw_tf_t *tf = NULL;
            char err[512] = "";
            double lo = set && !strncmp(names[k], "ct-", 3) ? -1024 : 0, hi = lo ? 3071 : 255;
            int rc = spsw_tf_create_preset(&tf, names[k], NULL, lo, hi, 256, NULL, err, sizeof err);
            if (rc) fail_msg("%s: %s", names[k], err);
            int n;
            const float *t = table_of(tf, &n);
            assert_int_equal(n, 256);
            int nz = 0;
            for (int e = 0; e < n; e++) {
                for (int c = 0; c < 4; c++) assert_true(t[4 * e + c] >= 0.0f && t[4 * e + c] <= 1.0f);
                if (e) assert_true(t[4 * e + 3] >= t[4 * (e - 1) + 3]); /* every default opacity rises */
                nz += t[4 * e + 3] > 0;
            }
            assert_true(nz > 0);
            assert_true(t[4 * 255 + 3] > 0.1f);
            spsw_tf_destroy(tf);
        }
    }
    /* luminance rises through the sequential colormaps */
    static const char *seq[] = {"viridis", "magma", "inferno", "plasma", "gray", "bone"};
    for (int k = 0; k < 6; k++) {
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_preset(&tf, seq[k], "linear", 0, 1, 64, NULL, NULL, 0), 0);
        int n;
        const float *t = table_of(tf, &n);
        double prev = -1;
        for (int e = 0; e < n; e++) {
            double y = 0.2126 * t[4 * e] + 0.7152 * t[4 * e + 1] + 0.0722 * t[4 * e + 2];
            if (!(y >= prev - 1e-3)) fail_msg("%s: luminance falls at entry %d (%g < %g)", seq[k], e, y, prev);
            prev = y;
        }
        spsw_tf_destroy(tf);
    }
}

/* end points (and the middle of the symmetric ones) against the published
 * definitions: matplotlib's 256-entry tables, entries 0, 255 (and 128 for
 * cool-warm: its white-ish centre), to 4 decimals */
static void test_endpoints(void **state)
{
    (void)state;
    static const struct { const char *name; float first[3], last[3]; } ref[] = {
        {"viridis", {0.267004f, 0.004874f, 0.329415f}, {0.993248f, 0.906157f, 0.143936f}},
        {"magma", {0.001462f, 0.000466f, 0.013866f}, {0.987053f, 0.991438f, 0.749504f}},
        {"inferno", {0.001462f, 0.000466f, 0.013866f}, {0.988362f, 0.998364f, 0.644924f}},
        {"plasma", {0.050383f, 0.029803f, 0.527975f}, {0.940015f, 0.975158f, 0.131326f}},
        {"gray", {0, 0, 0}, {1, 1, 1}},
        {"bone", {0, 0, 0}, {1, 1, 1}},
        {"cool-warm", {0.229806f, 0.298718f, 0.753683f}, {0.705673f, 0.015556f, 0.150233f}},
    };
    for (int k = 0; k < 7; k++) {
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_preset(&tf, ref[k].name, NULL, 10, 20, 0, NULL, NULL, 0), 0);
        int n;
        const float *t = table_of(tf, &n);
        assert_int_equal(n, 1024);
        for (int c = 0; c < 3; c++) {
            if (fabsf(t[c] - ref[k].first[c]) > 6e-5f || fabsf(t[4 * (n - 1) + c] - ref[k].last[c]) > 6e-5f)
                fail_msg("%s channel %d: ends %g %g, want %g %g", ref[k].name, c, t[c], t[4 * (n - 1) + c],
                         ref[k].first[c], ref[k].last[c]);
        }
        spsw_tf_destroy(tf);
    }
    /* bone is piecewise linear in its definition: its knots are exact, e.g.
     * green 0.319444 at t = 0.365079; gray is the identity */
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_preset(&tf, "gray", NULL, 0, 255, 256, NULL, NULL, 0), 0);
    int n;
    const float *t = table_of(tf, &n);
    for (int e = 0; e < n; e++) assert_float_equal(t[4 * e], e / 255.0, 1e-6);
    spsw_tf_destroy(tf);
    /* 0.365079 of the way: entry 365079 of 1000001 entries */
    assert_int_equal(spsw_tf_create_preset(&tf, "bone", NULL, 0, 1, 1000001, NULL, NULL, 0), 0);
    t = table_of(tf, &n);
    assert_float_equal(t[4 * 365079 + 1], 0.3194, 1e-4);
    assert_float_equal(t[4 * 365079 + 2], 0.4444, 1e-4);
    spsw_tf_destroy(tf);
}

static double alpha_at(const char *spec, double lo, double hi, double v)
{
    spsw_tf_t *tf;
    char err[512] = "";
    /* 1001 entries: entry e sits at lo + (hi - lo) * e / 1000 exactly enough */
    int rc = spsw_tf_create_preset(&tf, "gray", spec, lo, hi, 1001, NULL, err, sizeof err);
    if (rc) fail_msg("%s: %s", spec, err);
    int n;
    const float *t = table_of(tf, &n);
    int e = (int)lround((v - lo) / (hi - lo) * 1000);
    double a = t[4 * e + 3];
    spsw_tf_destroy(tf);
    return a;
}

static void test_opacity_shapes(void **state)
{
    (void)state;
    /* linear: the fraction of the range */
    assert_float_equal(alpha_at("linear", 0, 200, 0), 0.0, 1e-7);
    assert_float_equal(alpha_at("linear", 0, 200, 50), 0.25, 1e-6);
    assert_float_equal(alpha_at("linear", 0, 200, 200), 1.0, 1e-7);
    assert_float_equal(alpha_at("linear*0.5", 0, 200, 200), 0.5, 1e-7);
    /* sigmoid: 0.5 at the centre, 1/(1+e^-1) one width above, symmetric */
    assert_float_equal(alpha_at("sigmoid:0.5,0.1", -100, 100, 0), 0.5, 1e-6);
    assert_float_equal(alpha_at("sigmoid:0.5,0.1", -100, 100, 20), 1 / (1 + exp(-1.0)), 1e-6);
    assert_float_equal(alpha_at("sigmoid:0.5,0.1", -100, 100, -20), 1 / (1 + exp(1.0)), 1e-6);
    assert_float_equal(alpha_at("sigmoid:0.25,0.05*0.4", 0, 1, 0.25), 0.2, 1e-6);
    /* ramp: 0 up to LO, 1 from HI, linear between */
    assert_float_equal(alpha_at("ramp:0.2,0.6", 0, 1000, 100), 0.0, 0);
    assert_float_equal(alpha_at("ramp:0.2,0.6", 0, 1000, 200), 0.0, 1e-7);
    assert_float_equal(alpha_at("ramp:0.2,0.6", 0, 1000, 300), 0.25, 1e-6);
    assert_float_equal(alpha_at("ramp:0.2,0.6", 0, 1000, 600), 1.0, 1e-6);
    assert_float_equal(alpha_at("ramp:0.2,0.6", 0, 1000, 900), 1.0, 0);
    /* step: 0 below V, 1 from V on */
    assert_float_equal(alpha_at("step:0.3", 0, 10, 2.9), 0.0, 0);
    assert_float_equal(alpha_at("step:0.3", 0, 10, 3.0), 1.0, 0);
    assert_float_equal(alpha_at("step:0.3*0.25", 0, 10, 10), 0.25, 0);
    /* the CT presets are in Hounsfield units: ct-bone's ramp 200..1000 HU */
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_preset(&tf, "ct-bone", NULL, -1000, 2000, 3001, NULL, NULL, 0), 0);
    int n;
    const float *t = table_of(tf, &n);
    assert_float_equal(t[4 * 1200 + 3], 0.0, 1e-6);   /* 200 HU */
    assert_float_equal(t[4 * 1600 + 3], 0.5, 1e-6);   /* 600 HU */
    assert_float_equal(t[4 * 2000 + 3], 1.0, 1e-6);   /* 1000 HU */
    spsw_tf_destroy(tf);
    /* ... and its colours span bone over -500..1500 HU: black up to -500,
     * white from 1500 on, whatever the table's range */
    assert_int_equal(spsw_tf_create_preset(&tf, "ct-bone", NULL, -1000, 2000, 3001, NULL, NULL, 0), 0);
    t = table_of(tf, &n);
    for (int c = 0; c < 3; c++) {
        assert_float_equal(t[4 * 0 + c], 0.0, 0);      /* -1000 HU */
        assert_float_equal(t[4 * 500 + c], 0.0, 1e-6); /* -500 HU */
        assert_float_equal(t[4 * 2500 + c], 1.0, 1e-6); /* 1500 HU */
    }
    /* 500 HU: half-way along bone, whose red rises linearly to 0.652778 at 0.746032 */
    assert_float_equal(t[4 * 1500 + 0], 0.652778 * 0.5 / 0.746032, 1e-4);
    spsw_tf_destroy(tf);
    /* mri's colour is gray over the whole range */
    assert_int_equal(spsw_tf_create_preset(&tf, "mri", NULL, 0, 255, 256, NULL, NULL, 0), 0);
    t = table_of(tf, &n);
    assert_float_equal(t[4 * 51 + 1], 0.2, 1e-6);
    assert_float_equal(t[4 * 51 + 3], 0.15, 1e-6); /* ramp:0.1,0.5*0.6 at 0.2 */
    assert_float_equal(t[4 * 25 + 3], 0.0, 0);     /* below 0.1 */
    assert_float_equal(t[4 * 255 + 3], 0.6, 1e-6);
    spsw_tf_destroy(tf);
    /* an opacity given replaces the preset's */
    assert_int_equal(spsw_tf_create_preset(&tf, "ct-bone", "step:0.5", -1000, 2000, 3001, NULL, NULL, 0), 0);
    t = table_of(tf, &n);
    assert_float_equal(t[4 * 1499 + 3], 0.0, 0);
    assert_float_equal(t[4 * 1500 + 3], 1.0, 0);
    spsw_tf_destroy(tf);
}

static void expect_refused(const char *name, const char *spec, double lo, double hi, int entries, int want,
                           const char *msg)
{
    spsw_tf_t *tf = (spsw_tf_t *)&tf;
    char err[512] = "";
    int rc = spsw_tf_create_preset(&tf, name, spec, lo, hi, entries, NULL, err, sizeof err);
    if (rc != want) fail_msg("'%s' '%s': %d, want %d (%s)", name ? name : "(null)", spec ? spec : "(null)", rc,
                             want, err);
    assert_null(tf);
    if (msg && !strstr(err, msg)) fail_msg("'%s' '%s': no '%s' in '%s'", name, spec, msg, err);
}

static void test_refused(void **state)
{
    (void)state;
    const int E = SPSW_EINVAL;
    expect_refused("jet", NULL, 0, 1, 256, E,
                   "unknown colormap or preset 'jet': the colormaps are viridis, magma, inferno, plasma, gray, "
                   "bone, cool-warm; the presets are ct-bone, ct-soft-tissue, mri");
    expect_refused("", NULL, 0, 1, 256, E, "unknown colormap");
    expect_refused("Viridis", NULL, 0, 1, 256, E, "unknown colormap");
    expect_refused(NULL, NULL, 0, 1, 256, E, "no colormap");
    static const char *bad[] = {"", "lin", "linear:1", "sigmoid", "sigmoid:0.5", "sigmoid:0.5,0", "sigmoid:0.5,-1",
                                "sigmoid:0.5,2", "sigmoid:1.5,0.1", "sigmoid:0.5,0.1,3", "ramp:0.6,0.2",
                                "ramp:0.2,0.2", "ramp:-0.1,0.5", "ramp:0.1,nan", "ramp:0.1,inf", "step:",
                                "step:1.01", "step:0.5x", "step:0.5*0", "step:0.5*1.5", "step:0.5*", "linear*0.5*0.5",
                                "ramp:0.1,,0.2", "sigmoid:0.5,0.1 "};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
        expect_refused("viridis", bad[i], 0, 1, 256, E, "the opacity specs are linear, sigmoid:CENTER,WIDTH, ramp:LO,HI, step:V");
    expect_refused("viridis", "sigmoid:0.5,0", 0, 1, 256, E, "WIDTH");
    expect_refused("viridis", NULL, 1, 1, 256, E, "bad value range");
    expect_refused("viridis", NULL, 0, NAN, 256, E, "bad value range");
    expect_refused("viridis", NULL, -INFINITY, 0, 256, E, "bad value range");
    expect_refused("viridis", NULL, -1.7e308, 1.7e308, 256, E, "bad value range");
    expect_refused("viridis", NULL, 0, 1, 1, SPSW_ERANGE, "entries 1");
    expect_refused("viridis", NULL, 0, 1, -5, SPSW_ERANGE, "entries");
    expect_refused("mri", NULL, 0, 1, (1 << 20) + 1, SPSW_ERANGE, "entries");
    assert_int_equal(spsw_tf_create_preset(NULL, "viridis", NULL, 0, 1, 256, NULL, NULL, 0), SPSW_EINVAL);
    /* no err buffer is fine */
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_preset(&tf, "nope", NULL, 0, 1, 256, NULL, NULL, 0), SPSW_EINVAL);
}

/* out of memory: the table's allocation fails, ENOMEM, nothing leaks */
static int fail_after;
static void *cnt_alloc(void *u, size_t n)
{
    (void)u;
    if (fail_after-- <= 0) return NULL;
    return malloc(n);
}
static void cnt_free(void *u, void *p)
{
    (void)u;
    free(p);
}

static void test_nomem(void **state)
{
    (void)state;
    spsw_allocator_t a = {cnt_alloc, cnt_free, NULL};
    for (int k = 0; k < 3; k++) {
        fail_after = k;
        spsw_tf_t *tf;
        assert_int_equal(spsw_tf_create_preset(&tf, "magma", NULL, 0, 1, 256, &a, NULL, 0), SPSW_ENOMEM);
        assert_null(tf);
    }
    fail_after = 100;
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_preset(&tf, "magma", NULL, 0, 1, 256, &a, NULL, 0), 0);
    spsw_tf_destroy(tf);
}

/* the invariance property with a preset: 1 box and 3 boxes, early ray
 * termination off, give the same 8-bit image */
static void test_render_invariance(void **state)
{
    (void)state;
    static const char *cases[][2] = {{"viridis", "sigmoid:0.5,0.1*0.5"}, {"cool-warm", "ramp:0.2,0.7"},
                                     {"mri", NULL}, {"inferno", "step:0.4*0.3"}};
    spsw_volume_t *vol;
    assert_int_equal(spsw_volume_synthetic(&vol, "blobs", 48, NULL), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    for (int k = 0; k < 4; k++) {
        spsw_tf_t *tf;
        char err[512] = "";
        if (spsw_tf_create_preset(&tf, cases[k][0], cases[k][1], 0, 255, 256, NULL, err, sizeof err))
            fail_msg("%s", err);
        spsw_renderer_t *r;
        assert_int_equal(spsw_renderer_create(&r, NULL), 0);
        assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, 30 + 40 * k, 20, 0, 0, 80, 64), 0);
        uint8_t *img[2];
        for (int j = 0; j < 2; j++) {
            spsw_render_opts_t o;
            spsw_render_opts_default(&o);
            o.parts = j ? 3 : 1;
            img[j] = malloc(80 * 64 * 4);
            assert_non_null(img[j]);
            assert_int_equal(spsw_render_image(r, vol, &cam, &o, img[j], 80 * 4, NULL), 0);
        }
        long lit = 0;
        for (int i = 0; i < 80 * 64; i++) lit += img[0][4 * i] + img[0][4 * i + 1] + img[0][4 * i + 2] > 0;
        assert_true(lit > 200); /* the preset shows something */
        int m = tu_rgba_maxdiff(img[0], img[1], 80 * 64 * 4);
        if (m) fail_msg("%s %s: 1 box and 3 boxes differ by %d levels", cases[k][0],
                        cases[k][1] ? cases[k][1] : "", m);
        free(img[0]);
        free(img[1]);
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
    }
    spsw_volume_destroy(vol);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_name),  cmocka_unit_test(test_endpoints),
        cmocka_unit_test(test_opacity_shapes), cmocka_unit_test(test_refused),
        cmocka_unit_test(test_nomem),       cmocka_unit_test(test_render_invariance),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
