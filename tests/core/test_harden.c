/* Hostile inputs (issue 14): the reproducers of the defects found by the
 * fuzzing campaign, each of which failed on the code before its fix, and
 * the overflow edges of the core's rect, plane and footprint checks. */
#include "testutil.h"

#include <float.h>
#include <limits.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

static char tmpdir[256];

static const char *tpath(const char *name)
{
    static char buf[8][512];
    static int k;
    k = (k + 1) % 8;
    snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
    return buf[k];
}

static void write_file(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(data, 1, n, f), n);
    fclose(f);
}

static void write_str(const char *path, const char *s) { write_file(path, s, strlen(s)); }

static void assert_tf_sane(const spsw_tf_t *tf)
{
    spsw_tf_info_t in;
    assert_int_equal(spsw_tf_get_info(tf, &in), 0);
    assert_true(isfinite(in.vmin) && isfinite(in.vmax) && in.vmax > in.vmin);
    assert_true(isfinite(in.vmax - in.vmin));
    for (int i = 0; i < 4 * in.entries; i++) {
        if (!(in.table[i] >= 0.0f && in.table[i] <= 1.0f))
            fail_msg("table[%d] = %g not in [0,1]", i, (double)in.table[i]);
    }
}

/* ---------------------------------------------------------------- defect 4 */
/* A range whose width overflows (+-1.7e308) used to be accepted, giving NaN
 * sample positions; spsw_tf_set_points then read p[1] of a single point. */
static void test_tf_range_overflow(void **state)
{
    (void)state;
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create(&tf, 256, -1.7e308, 1.7e308, NULL), SPSW_ERANGE);
    assert_null(tf);
    assert_int_equal(spsw_tf_create(&tf, 256, -DBL_MAX, DBL_MAX, NULL), SPSW_ERANGE);
    /* a subnormal width: the lookup scale (entries - 1) / width overflows */
    assert_int_equal(spsw_tf_create(&tf, 1024, 0.0, 1e-320, NULL), SPSW_ERANGE);
    /* the widest accepted range still gives a finite table */
    assert_int_equal(spsw_tf_create(&tf, 256, -8e307, 8e307, NULL), 0);
    spsw_tf_point_t *one = malloc(sizeof *one); /* exactly one: ASan sees a p[1] read */
    assert_non_null(one);
    *one = (spsw_tf_point_t){0.0, 0.5f, 0.25f, 1.0f, 0.75f};
    assert_int_equal(spsw_tf_set_points(tf, one, 1), 0);
    assert_tf_sane(tf);
    free(one);
    spsw_tf_destroy(tf);
}

/* Points at the ends of the double range: differences overflow, the table
 * must stay finite and in [0, 1]. */
static void test_tf_extreme_points(void **state)
{
    (void)state;
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create(&tf, 64, -8e307, 8e307, NULL), 0);
    spsw_tf_point_t *p = malloc(3 * sizeof *p);
    assert_non_null(p);
    p[0] = (spsw_tf_point_t){-DBL_MAX, 0, 0, 0, 0};
    p[1] = (spsw_tf_point_t){DBL_MAX, 1, 1, 1, 1};
    assert_int_equal(spsw_tf_set_points(tf, p, 2), 0);
    assert_tf_sane(tf);
    spsw_tf_info_t in;
    spsw_tf_get_info(tf, &in);
    assert_true(in.table[3] < in.table[4 * 63 + 3]); /* still a ramp */
    p[0] = (spsw_tf_point_t){-DBL_MAX, 0, 0, 0, 0};
    p[1] = (spsw_tf_point_t){-DBL_MAX, 1, 0, 0, 1}; /* repeated value */
    p[2] = (spsw_tf_point_t){DBL_MAX, 0, 1, 0, 0.5f};
    assert_int_equal(spsw_tf_set_points(tf, p, 3), 0);
    assert_tf_sane(tf);
    free(p);
    spsw_tf_destroy(tf);
}

/* The same through the parser: success used to come with NaN entries. */
static void test_tf_read_range_overflow(void **state)
{
    (void)state;
    char err[256];
    spsw_tf_t *tf = NULL;
    write_str(tpath("a.tf"), "range -1.7e308 1.7e308\npoint 0 1 1 1 1\n");
    int rc = spsw_tf_read(&tf, tpath("a.tf"), 0, 1, NULL, err, sizeof err);
    if (rc == 0) {
        assert_tf_sane(tf); /* fails on the old code: NaN entries */
        spsw_tf_destroy(tf);
        fail_msg("a range of width inf was accepted");
    }
    assert_int_equal(rc, SPSW_ERANGE);
    assert_null(tf);
    assert_non_null(strstr(err, "a.tf"));
    write_str(tpath("b.tf"), "range 0 1\nentries 99999999999\npoint 0 1 1 1 1\n");
    assert_int_equal(spsw_tf_read(&tf, tpath("b.tf"), 0, 1, NULL, err, sizeof err), SPSW_ERANGE);
    assert_non_null(strstr(err, "entries"));
    write_str(tpath("c.tf"), "range 0 1\npoint -1.7e308 1 1 1 1\npoint 1.7e308 0 0 0 0\n");
    assert_int_equal(spsw_tf_read(&tf, tpath("c.tf"), 0, 1, NULL, err, sizeof err), 0);
    assert_tf_sane(tf);
    spsw_tf_destroy(tf);
}

/* ---------------------------------------------------------------- defect 5 */
/* "line skip: 9223372036854775807" looped forever at EOF (the alarm turns
 * a hang into a failed run). */
static void test_nrrd_huge_line_skip(void **state)
{
    (void)state;
    char err[256];
    spsw_volume_t *v = NULL;
    const char *hdr[] = {
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
        "line skip: 9223372036854775807\n\n12345678",
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n"
        "line skip: 9223372036854775807\n\n12345678",
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
        "line skip: 3\n\nab\ncd\n", /* fewer lines than skipped */
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
        "byte skip: 9223372036854775807\n\n12345678",
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n"
        "byte skip: 9223372036854775807\n\n12345678",
    };
    alarm(20);
    for (size_t i = 0; i < sizeof hdr / sizeof hdr[0]; i++) {
        write_str(tpath("s.nrrd"), hdr[i]);
        int rc = spsw_volume_read(&v, tpath("s.nrrd"), NULL, err, sizeof err);
        if (rc != SPSW_ETRUNC && rc != SPSW_EUNSUPPORTED)
            fail_msg("header %zu: rc %d (%s)", i, rc, err);
        assert_null(v);
    }
    /* out-of-range numbers are malformed, not wrapped */
    write_str(tpath("s.nrrd"), "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                               "line skip: 99999999999999999999999\n\n12345678");
    assert_int_equal(spsw_volume_read(&v, tpath("s.nrrd"), NULL, err, sizeof err), SPSW_EFORMAT);
    /* a real skip still works */
    write_str(tpath("s.nrrd"), "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                               "line skip: 2\nbyte skip: 1\n\nx\ny\nz12345678");
    assert_int_equal(spsw_volume_read(&v, tpath("s.nrrd"), NULL, err, sizeof err), 0);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    assert_int_equal(((const uint8_t *)d.data)[0], '1');
    assert_int_equal(((const uint8_t *)d.data)[7], '8');
    spsw_volume_destroy(v);
    alarm(0);
}

/* ---------------------------------------------------------------- defect 6 */
static void assert_factor_sane(const spsw_factor_t *f)
{
    assert_true(f->width >= 1 && f->height >= 1);
    assert_true((long long)f->width * f->height <= (1LL << 28));
    assert_true(isfinite(f->off_u) && isfinite(f->off_v));
    assert_true(isfinite(f->shear_u) && isfinite(f->shear_v) && isfinite(f->sample_dist));
    for (int i = 0; i < 9; i++) assert_true(isfinite(f->warp[i]));
    for (int i = 0; i < 3; i++) assert_true(isfinite(f->eye[i]) && isfinite(f->dir[i]));
}

/* A FRAME-like camera with all fields finite whose inverse view has a NaN
 * eye component: the old code returned success with height INT_MIN (found
 * by a random search over views with huge entries). */
static void test_factor_nonfinite_base_plane(void **state)
{
    (void)state;
    spsw_camera_t c;
    memset(&c, 0, sizeof c);
    const double v[16] = {1, 0, 0, 0, 0, 1.7e308, -1e-05, 0, -1e300, 0, 1, 1e300, 0, 0, 0, 1};
    memcpy(c.view, v, sizeof v);
    c.projection = SPSW_PERSPECTIVE;
    c.fov_deg = 30;
    c.ortho_height = 200;
    c.width = c.height = 64;
    const int dom[3] = {128, 128, 84};
    spsw_factor_t f;
    int rc = spsw_factor_compute(&f, &c, dom, NULL);
    if (rc == 0) fail_msg("accepted: base plane %dx%d", f.width, f.height);
    assert_int_equal(rc, SPSW_ERANGE);
    /* parallel, a view whose inverse has infinite direction components */
    const double w[16] = {0.5, 0, 0, 0, 1e300, 1, 0.5, -1e300, 1e300, 0, 1, 0, 1, 1e-200, -1e150, 1};
    memcpy(c.view, w, sizeof w);
    c.projection = SPSW_PARALLEL;
    rc = spsw_factor_compute(&f, &c, dom, NULL);
    if (rc == 0) assert_factor_sane(&f);
    else assert_true(rc == SPSW_ERANGE || rc == SPSW_EINVAL);
    /* tiny spacing: the eye in voxel space overflows */
    double sp[3] = {1e-300, 1e-300, 1e-300};
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 30, 64, 64), 0);
    c.view[3] = 1e300;
    rc = spsw_factor_compute(&f, &c, dom, sp);
    if (rc == 0) assert_factor_sane(&f);
    else assert_true(rc == SPSW_ERANGE || rc == SPSW_EINVAL || rc == SPSW_EVIEW);
}

/* A sweep over views with huge entries: success implies sane fields. */
static void test_factor_sweep(void **state)
{
    (void)state;
    static const double vals[] = {0, 1, -1, 0.5, 1e-5, -1e-5, 1e150, -1e150, 1e300, -1e300,
                                  1.7e308, -1.7e308, 1e-200, 3};
    const int nv = (int)(sizeof vals / sizeof vals[0]);
    const int dom[3] = {128, 128, 84};
    uint32_t s = 1;
    int ok = 0, n = tu_quick() ? 20000 : 200000;
    for (int it = 0; it < n; it++) {
        spsw_camera_t c;
        memset(&c, 0, sizeof c);
        for (int i = 0; i < 16; i++) {
            s = s * 1664525u + 1013904223u;
            uint32_t r = s >> 8;
            c.view[i] = r % 3 == 0 ? vals[(r / 3) % (uint32_t)nv] : (i % 5 == 0 ? 1 : 0);
        }
        s = s * 1664525u + 1013904223u;
        c.projection = (s >> 12) & 1 ? SPSW_PERSPECTIVE : SPSW_PARALLEL;
        c.fov_deg = 30;
        c.ortho_height = (s >> 16) % 4 == 0 ? 1e-300 : 200;
        c.width = c.height = 64;
        spsw_factor_t f;
        if (spsw_factor_compute(&f, &c, dom, NULL) == 0) {
            assert_factor_sane(&f);
            ok++;
        }
    }
    assert_true(ok > 0);
}

/* ---------------------------------------------------------------- defect 7 */
/* A 62-byte .den announcing 4 GiB and a 73-byte NRRD announcing 8 GiB must
 * fail as truncated without allocating: in a child whose address space is
 * capped at 1 GiB above its current size, a read that allocates first
 * fails with SPSW_ENOMEM instead.  (Not under ASan, which reserves terabytes
 * of address space; the sanitizer suite still checks the result code.) */
static int read_in_capped_child(const char *path, const spsw_read_opts_t *o)
{
#if defined(__SANITIZE_ADDRESS__)
    char err[256];
    spsw_volume_t *v = NULL;
    int rc = spsw_volume_read(&v, path, o, err, sizeof err);
    spsw_volume_destroy(v);
    return rc;
#else
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        struct rlimit rl;
        rl.rlim_cur = rl.rlim_max = (rlim_t)3 << 30; /* 3 GiB: far below 4-8 GiB */
        setrlimit(RLIMIT_AS, &rl);
        char err[256];
        spsw_volume_t *v = NULL;
        int rc = spsw_volume_read(&v, path, o, err, sizeof err);
        spsw_volume_destroy(v);
        _exit(-rc);
    }
    int st;
    assert_int_equal(waitpid(pid, &st, 0), pid);
    assert_true(WIFEXITED(st));
    return -WEXITSTATUS(st);
#endif
}

static void test_short_files_no_alloc(void **state)
{
    (void)state;
    /* .den: 1024 x 1024 x 4095 u8 = 4293918720 bytes, in 62 bytes */
    unsigned char den[62];
    memset(den, 0, sizeof den);
    den[0] = 1;
    const int d[3] = {1024, 1024, 4095};
    for (int i = 0; i < 3; i++) {
        den[2 + 2 * (24 + i)] = (unsigned char)(d[i] & 0xff);
        den[3 + 2 * (24 + i)] = (unsigned char)(d[i] >> 8);
    }
    uint32_t len = 1024u * 1024u * 4095u;
    for (int i = 0; i < 4; i++) den[58 + i] = (unsigned char)(len >> (8 * i));
    write_file(tpath("big.den"), den, sizeof den);
    assert_int_equal(read_in_capped_child(tpath("big.den"), NULL), SPSW_ETRUNC);
    /* NRRD, 73 bytes: 1024 x 1024 x 2048 float = 8 GiB */
    const char *nr = "NRRD0004\ntype: float\ndimension:   3\nsizes: 1024 1024 2048\nencoding: raw\n\n";
    assert_int_equal(strlen(nr), 73);
    write_str(tpath("big.nrrd"), nr);
    assert_int_equal(read_in_capped_child(tpath("big.nrrd"), NULL), SPSW_ETRUNC);
    /* gzip NRRD: bounded by the inflate ratio of the few bytes present */
    write_str(tpath("bigz.nrrd"),
              "NRRD0004\ntype: float\ndimension: 3\nsizes: 1024 1024 2048\nencoding: gzip\n\n"
              "\x1f\x8b\x08\x00\x00\x00\x00\x00");
    int rc = read_in_capped_child(tpath("bigz.nrrd"), NULL);
    assert_true(rc == SPSW_ETRUNC || rc == SPSW_EUNSUPPORTED);
    /* raw: options announcing 8 GiB for a 62-byte file */
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.dims[0] = 1024;
    o.dims[1] = 1024;
    o.dims[2] = 2048;
    o.dtype = SPSW_F32;
    write_file(tpath("big.raw"), den, sizeof den);
    assert_int_equal(read_in_capped_child(tpath("big.raw"), &o), SPSW_ETRUNC);
    /* NIfTI-1: 348-byte header + 4 bytes announcing 1024^2 x 2048 float */
    unsigned char nii[352];
    memset(nii, 0, sizeof nii);
    int32_t hs = 348;
    memcpy(nii, &hs, 4);
    int16_t dim[8] = {3, 1024, 1024, 2048, 1, 1, 1, 1};
    memcpy(nii + 40, dim, sizeof dim);
    int16_t dtc = 16, bp = 32; /* FLOAT32 */
    memcpy(nii + 70, &dtc, 2);
    memcpy(nii + 72, &bp, 2);
    float pix[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    memcpy(nii + 76, pix, sizeof pix);
    float vo = 352;
    memcpy(nii + 108, &vo, 4);
    memcpy(nii + 344, "n+1\0", 4);
    write_file(tpath("big.nii"), nii, sizeof nii);
    assert_int_equal(read_in_capped_child(tpath("big.nii"), NULL), SPSW_ETRUNC);
    /* .vti: an extent of 1024^2 x 2048 with a few ascii values */
    write_str(tpath("big.vti"),
              "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"0.1\">\n"
              "<ImageData WholeExtent=\"0 1023 0 1023 0 2047\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n"
              "<Piece Extent=\"0 1023 0 1023 0 2047\"><PointData Scalars=\"s\">\n"
              "<DataArray type=\"Float32\" Name=\"s\" format=\"ascii\">1 2 3 4</DataArray>\n"
              "</PointData></Piece></ImageData></VTKFile>\n");
    rc = read_in_capped_child(tpath("big.vti"), NULL);
    if (rc != SPSW_ETRUNC) fail_msg(".vti: rc %d", rc);
}

/* ---------------------------------------------------------------- fixture */
static int setup(void **state)
{
    (void)state;
    const char *t = getenv("TMPDIR");
    snprintf(tmpdir, sizeof tmpdir, "%s/spsw-test-harden-XXXXXX", t && *t ? t : "/tmp");
    return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    return system(cmd) == 0 ? 0 : -1;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tf_range_overflow),
        cmocka_unit_test(test_tf_extreme_points),
        cmocka_unit_test(test_tf_read_range_overflow),
        cmocka_unit_test(test_nrrd_huge_line_skip),
        cmocka_unit_test(test_factor_nonfinite_base_plane),
        cmocka_unit_test(test_factor_sweep),
        cmocka_unit_test(test_short_files_no_alloc),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
