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
    /* an infinite screen height gave a singular (all-zero) warp */
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 0, 64, 64), 0);
    c.ortho_height = INFINITY;
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), SPSW_EINVAL);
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



/* Found while writing the reader fuzz targets: a NRRD "data file" naming a
 * device or FIFO (no size to bound by: /dev/zero fed a 4 GiB read) is
 * refused, and max_bytes caps the .den, NRRD and raw readers too. */
static void test_nrrd_data_file_and_max_bytes(void **state)
{
    (void)state;
    char err[256];
    spsw_volume_t *v = NULL;
    write_str(tpath("z.nrrd"), "NRRD0004\ntype: float\ndimension: 3\nsizes: 1024 1024 1024\n"
                               "encoding: raw\ndata file: /dev/zero\n\n");
    alarm(20);
    assert_int_equal(spsw_volume_read(&v, tpath("z.nrrd"), NULL, err, sizeof err), SPSW_EUNSUPPORTED);
    assert_non_null(strstr(err, "not a regular file"));
    alarm(0);
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.max_bytes = 7;
    write_str(tpath("m.nrrd"), "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n12345678");
    assert_int_equal(spsw_volume_read(&v, tpath("m.nrrd"), &o, err, sizeof err), SPSW_ERANGE);
    assert_non_null(strstr(err, "max_bytes"));
    o.max_bytes = 8;
    assert_int_equal(spsw_volume_read(&v, tpath("m.nrrd"), &o, err, sizeof err), 0);
    spsw_volume_destroy(v);
    unsigned char den[62 + 8];
    memset(den, 0, sizeof den);
    den[0] = 1;
    for (int i = 0; i < 3; i++) den[2 + 2 * (24 + i)] = 2;
    den[58] = 8;
    write_file(tpath("m.den"), den, sizeof den);
    o.max_bytes = 7;
    assert_int_equal(spsw_volume_read(&v, tpath("m.den"), &o, err, sizeof err), SPSW_ERANGE);
    o.max_bytes = 0;
    assert_int_equal(spsw_volume_read(&v, tpath("m.den"), &o, err, sizeof err), 0);
    spsw_volume_destroy(v);
    o.dims[0] = o.dims[1] = o.dims[2] = 2;
    o.dtype = SPSW_U8;
    o.max_bytes = 4;
    write_file(tpath("m.bin"), den, sizeof den);
    assert_int_equal(spsw_volume_read(&v, tpath("m.bin"), &o, err, sizeof err), SPSW_ERANGE);
    assert_null(v);
}

/* ---------------------------------------------------------------- geometry */
#define IMAX INT32_MAX
#define IMIN INT32_MIN

static void test_plane_alloc_edges(void **state)
{
    (void)state;
    spsw_plane_t p;
    const spsw_rect_t bad[] = {{IMAX, 0, 1, 1}, {0, IMAX, 1, 1}, {IMAX - 1, 0, 2, 1},
                               {0, IMAX - 2, 1, 3}, {1, 1, IMAX, 1}, {5, 0, IMAX, 1}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        int rc = spsw_plane_alloc(&p, &bad[i], NULL);
        if (rc != SPSW_ERANGE) fail_msg("rect %zu: rc %d", i, rc);
        assert_null(p.rgba);
    }
    const spsw_rect_t neg = {0, 0, -1, 1};
    assert_int_equal(spsw_plane_alloc(&p, &neg, NULL), SPSW_EINVAL);
    /* the last representable pixel, the first one, empty rects anywhere */
    const spsw_rect_t good[] = {{IMAX - 1, IMAX - 1, 1, 1}, {IMIN, IMIN, 1, 1}, {IMAX, IMAX, 0, 0},
                                {IMAX, 0, 0, 5}, {IMIN, 0, 2, 2}};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++) {
        assert_int_equal(spsw_plane_alloc(&p, &good[i], NULL), 0);
        spsw_plane_free(&p, NULL);
    }
}

static void test_rect_union_edges(void **state)
{
    (void)state;
    spsw_rect_t u;
    /* each valid, the union IMAX - IMIN wide: does not fit, returned empty */
    spsw_rect_t a = {IMAX - 1, 0, 1, 1}, b = {IMIN, 0, 1, 1};
    spsw_rect_union(&a, &b, &u);
    assert_true(u.w == 0 && u.h == 0);
    spsw_rect_t c = {0, IMIN, 1, 1}, d = {0, IMAX - 1, 1, 1};
    spsw_rect_union(&c, &d, &u);
    assert_true(u.w == 0 && u.h == 0);
    /* an invalid rect (x + w wraps) counts as empty */
    spsw_rect_t e = {IMAX, IMAX, 1, 1}, g = {0, 0, 2, 2};
    spsw_rect_union(&e, &g, &u);
    assert_true(u.x == 0 && u.y == 0 && u.w == 2 && u.h == 2);
    spsw_rect_union(&g, &e, &u);
    assert_true(u.x == 0 && u.y == 0 && u.w == 2 && u.h == 2);
    spsw_rect_union(&e, &e, &u);
    assert_true(u.w == 0 && u.h == 0);
    /* near the edges, still exact */
    spsw_rect_t h = {IMAX - 3, 0, 1, 1}, k = {IMAX - 1, 5, 1, 1};
    spsw_rect_union(&h, &k, &u);
    assert_true(u.x == IMAX - 3 && u.y == 0 && u.w == 3 && u.h == 6);
    spsw_rect_t m = {IMIN, IMIN, 1, 1}, q = {IMIN + 2, IMIN + 3, 1, 1};
    spsw_rect_union(&m, &q, &u);
    assert_true(u.x == IMIN && u.y == IMIN && u.w == 3 && u.h == 4);
    /* the widest union that fits */
    spsw_rect_t r0 = {0, 0, 1, 1}, r1 = {IMAX - 1, 0, 1, 1};
    spsw_rect_union(&r0, &r1, &u);
    assert_true(u.x == 0 && u.w == IMAX);
}

static void fill(spsw_plane_t *p, float v)
{
    for (int y = 0; y < p->h; y++)
        for (int x = 0; x < 4 * p->w; x++) p->rgba[(size_t)y * p->stride + x] = v;
}

/* The forged IMAGE of issue 14 defect 1 (x = y = INT32_MAX, w = h = 1)
 * reaches spsw_plane_merge: refused, never a wild write. */
static void test_merge_over_edges(void **state)
{
    (void)state;
    spsw_plane_t dst;
    const spsw_rect_t r = {0, 0, 4, 4};
    assert_int_equal(spsw_plane_alloc(&dst, &r, NULL), 0);
    float px[4] = {1, 1, 1, 1};
    spsw_plane_t s = {IMAX, IMAX, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&dst, &s, 1), SPSW_EINVAL);
    assert_int_equal(spsw_plane_merge(&s, &dst, 1), SPSW_EINVAL);
    s = (spsw_plane_t){IMIN, 0, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&dst, &s, 1), SPSW_ERANGE);
    s = (spsw_plane_t){IMAX - 1, 0, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&dst, &s, 0), SPSW_ERANGE);
    s = (spsw_plane_t){3, 3, 1, IMAX, 4, px};
    assert_int_equal(spsw_plane_merge(&dst, &s, 0), SPSW_EINVAL);
    s = (spsw_plane_t){3, 3, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&dst, &s, 1), 0);
    assert_true(dst.rgba[3 * dst.stride + 12] == 1.0f);
    /* a destination at the far edge: src - dst offsets exceed INT32_MAX */
    spsw_plane_t far;
    const spsw_rect_t fr = {IMAX - 4, IMAX - 4, 4, 4};
    assert_int_equal(spsw_plane_alloc(&far, &fr, NULL), 0);
    s = (spsw_plane_t){IMIN, IMIN, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&far, &s, 1), SPSW_ERANGE);
    s = (spsw_plane_t){IMAX - 1, IMAX - 1, 1, 1, 4, px};
    assert_int_equal(spsw_plane_merge(&far, &s, 1), 0);
    assert_true(far.rgba[3 * far.stride + 12 + 3] == 1.0f);
    /* composite_over with the same edges */
    spsw_plane_t out;
    assert_int_equal(spsw_plane_alloc(&out, &r, NULL), 0);
    fill(&dst, 0.25f);
    s = (spsw_plane_t){IMAX, 0, 1, 1, 4, px};
    assert_int_equal(spsw_composite_over(&s, &dst, &out), SPSW_EINVAL);
    assert_int_equal(spsw_composite_over(&dst, &s, &out), SPSW_EINVAL);
    s = (spsw_plane_t){IMIN, 0, 1, 1, 4, px};
    assert_int_equal(spsw_composite_over(&s, &dst, &out), SPSW_ERANGE);
    spsw_plane_t bad_out = {IMAX, 0, 4, 4, 16, out.rgba};
    assert_int_equal(spsw_composite_over(&dst, &dst, &bad_out), SPSW_EINVAL);
    assert_int_equal(spsw_composite_over(&dst, &dst, &out), 0);
    spsw_plane_free(&out, NULL);
    spsw_plane_free(&far, NULL);
    spsw_plane_free(&dst, NULL);
}

static void test_composite_tree_edges(void **state)
{
    (void)state;
    const int dom[3] = {16, 16, 16};
    spsw_partition_t *p = NULL;
    assert_int_equal(spsw_partition_create(&p, dom, 2, NULL), 0);
    spsw_camera_t c;
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 0, 32, 32), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    float px[4] = {0.5f, 0.5f, 0.5f, 0.5f};
    spsw_plane_t pl[2] = {{IMAX - 1, 0, 1, 1, 4, px}, {IMIN, 0, 1, 1, 4, px}};
    spsw_plane_t out;
    const spsw_rect_t r = {0, 0, 4, 4};
    assert_int_equal(spsw_plane_alloc(&out, &r, NULL), 0);
    /* the union of the two does not fit an int: refused */
    assert_int_equal(spsw_composite_tree(p, &f, pl, &out, NULL), SPSW_ERANGE);
    pl[0] = (spsw_plane_t){IMAX, 0, 1, 1, 4, px};
    assert_int_equal(spsw_composite_tree(p, &f, pl, &out, NULL), SPSW_EINVAL);
    pl[0] = (spsw_plane_t){0, 0, 1, 1, 4, px};
    pl[1] = (spsw_plane_t){3, 3, 1, 1, 4, px};
    assert_int_equal(spsw_composite_tree(p, &f, pl, &out, NULL), 0);
    spsw_plane_free(&out, NULL);
    spsw_partition_destroy(p);
}

static void test_footprint_edges(void **state)
{
    (void)state;
    const int dom[3] = {16, 16, 16};
    spsw_camera_t c;
    spsw_factor_t f;
    spsw_rect_t fp;
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 0, 32, 32), 0);
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    spsw_box_t b = {{0, 0, 0}, {IMAX, 16, 16}};
    assert_int_equal(spsw_box_footprint(&f, &b, &fp), SPSW_EINVAL);
    assert_int_equal(spsw_raycast_footprint(&f, &b, &fp), SPSW_EINVAL);
    b = (spsw_box_t){{IMIN, 0, 0}, {16, 16, 16}};
    assert_int_equal(spsw_box_footprint(&f, &b, &fp), SPSW_EINVAL);
    b = (spsw_box_t){{0, 0, 0}, {16, 16, 16}};
    assert_int_equal(spsw_box_footprint(&f, &b, &fp), 0);
    assert_true(fp.x >= 0 && fp.y >= 0 && fp.x + fp.w <= f.width && fp.y + fp.h <= f.height);
    /* a screen 1e-300 world units high: projected corners far beyond int */
    c.ortho_height = 1e-300;
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    assert_int_equal(spsw_raycast_footprint(&f, &b, &fp), 0);
    assert_true(fp.x >= 0 && fp.y >= 0 && fp.x + fp.w <= 32 && fp.y + fp.h <= 32);
    /* a huge ortho height: the box shrinks to a point */
    c.ortho_height = 1e300;
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    assert_int_equal(spsw_raycast_footprint(&f, &b, &fp), 0);
    assert_true(fp.x >= 0 && fp.y >= 0 && fp.x + fp.w <= 32 && fp.y + fp.h <= 32);
    /* ghost of a box ending at INT32_MAX (hi + 2 wrapped) */
    const int big[3] = {IMAX, IMAX, IMAX};
    spsw_box_t o = {{IMAX - 3, 0, 0}, {IMAX, 4, 4}}, g;
    spsw_box_ghost(&o, big, &g);
    assert_int_equal(g.lo[0], IMAX - 4);
    assert_int_equal(g.hi[0], IMAX);
    assert_int_equal(g.hi[1], 6);
}

static void test_partition_edges(void **state)
{
    (void)state;
    spsw_partition_t *p = NULL;
    char err[256];
    /* (2^31 - 1)^3 voxels: the product overflowed a long long */
    const int big[3] = {IMAX, IMAX, IMAX};
    assert_int_equal(spsw_partition_create(&p, big, 2, NULL), SPSW_ERANGE);
    assert_null(p);
    spsw_box_t b[2] = {{{0, 0, 0}, {IMAX, IMAX, IMAX}}, {{0, 0, 0}, {IMAX, IMAX, IMAX}}};
    assert_int_equal(spsw_partition_from_boxes(&p, big, b, 2, NULL, err, sizeof err), SPSW_ERANGE);
    /* 2^62 voxels and overlapping boxes each that large: the sum must not wrap */
    const int dom[3] = {1 << 21, 1 << 21, 1 << 20};
    spsw_box_t w[4];
    for (int i = 0; i < 4; i++) w[i] = (spsw_box_t){{0, 0, 0}, {1 << 21, 1 << 21, 1 << 20}};
    int rc = spsw_partition_from_boxes(&p, dom, w, 4, NULL, err, sizeof err);
    assert_int_equal(rc, SPSW_EDECOMP);
    assert_non_null(strstr(err, "overlap"));
}

static void test_plane_to_rgba8_edges(void **state)
{
    (void)state;
    uint8_t o[4 * 4 * 4];
    float px[4] = {1, 1, 1, 1};
    const float bg[4] = {0, 0, 0, 1};
    spsw_plane_t s = {IMIN + 1, IMIN + 1, 1, 1, 4, px};
    assert_int_equal(spsw_plane_to_rgba8(&s, bg, o, 4, 4, 16), 0);
    assert_int_equal(o[0], 0); /* nothing of the plane on screen */
    assert_int_equal(o[3], 255);
    s = (spsw_plane_t){IMAX, 0, 1, 1, 4, px};
    assert_int_equal(spsw_plane_to_rgba8(&s, bg, o, 4, 4, 16), SPSW_EINVAL);
    s = (spsw_plane_t){2, 1, 1, 1, 4, px};
    assert_int_equal(spsw_plane_to_rgba8(&s, bg, o, 4, 4, 16), 0);
    assert_int_equal(o[16 + 8], 255);
    const int dom[3] = {16, 16, 16};
    spsw_camera_t c;
    spsw_factor_t f;
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 0, 4, 4), 0);
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    s = (spsw_plane_t){IMAX, IMAX, 1, 1, 4, px};
    assert_int_equal(spsw_warp_cpu(&f, &s, bg, o, 4, 4, 16), SPSW_EINVAL);
    s = (spsw_plane_t){IMIN, IMIN, 1, 1, 4, px};
    assert_int_equal(spsw_warp_cpu(&f, &s, bg, o, 4, 4, 16), 0);
}

static void test_render_box_plane_edges(void **state)
{
    (void)state;
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere", 16, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r = NULL;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    const int dom[3] = {16, 16, 16};
    spsw_camera_t c;
    spsw_factor_t f;
    assert_int_equal(spsw_camera_orbit(&c, dom, NULL, 30, 20, 0, 0, 32, 32), 0);
    assert_int_equal(spsw_factor_compute(&f, &c, dom, NULL), 0);
    spsw_box_t b = {{0, 0, 0}, {16, 16, 16}};
    float px[4] = {0};
    spsw_plane_t out = {IMAX, IMAX, 1, 1, 4, px};
    assert_int_equal(spsw_render_box(r, v, &f, &b, &out), SPSW_EINVAL);
    out = (spsw_plane_t){IMIN, IMIN, 1, 1, 4, px};
    assert_int_equal(spsw_render_box(r, v, &f, &b, &out), SPSW_ERANGE);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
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
        cmocka_unit_test(test_nrrd_data_file_and_max_bytes),
        cmocka_unit_test(test_plane_alloc_edges),
        cmocka_unit_test(test_rect_union_edges),
        cmocka_unit_test(test_merge_over_edges),
        cmocka_unit_test(test_composite_tree_edges),
        cmocka_unit_test(test_footprint_edges),
        cmocka_unit_test(test_partition_edges),
        cmocka_unit_test(test_plane_to_rgba8_edges),
        cmocka_unit_test(test_render_box_plane_edges),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
