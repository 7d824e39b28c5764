/* Core API: error paths, readers, partition, BSP order, over, opacity. */
#include <errno.h>
#include <unistd.h>

#include "testutil.h"

/* ------------------------------------------------------------ errors */
static void test_strerror(void **state)
{
    (void)state;
    for (int c = 0; c >= SPSW__ERR_LAST - 3; c--) {
        assert_non_null(spsw_strerror(c));
        assert_non_null(spsw_errname(c));
    }
    assert_string_equal(spsw_errname(SPSW_ENOMEM), "SPSW_ENOMEM");
    assert_string_equal(spsw_strerror(12345), "unknown error");
    assert_int_equal(spsw_version_number(), SPSW_VERSION_NUMBER);
    char v[32];
    snprintf(v, sizeof v, "%d.%d.%d", SPSW_VERSION_MAJOR, SPSW_VERSION_MINOR, SPSW_VERSION_PATCH);
    assert_string_equal(spsw_version_string(), v);
    assert_string_equal(SPSW_VERSION_STRING, v);
}

static void test_volume_errors(void **state)
{
    (void)state;
    uint8_t data[4 * 4 * 4] = {0};
    spsw_volume_t *v = (spsw_volume_t *)1;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    assert_int_equal(spsw_volume_create(NULL, &d, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_volume_create(&v, NULL, NULL), SPSW_EINVAL);
    assert_null(v);
    d.dtype = SPSW_U8;
    d.dims[0] = d.dims[1] = d.dims[2] = 4;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL); /* no data */
    d.data = data;
    d.dtype = 0;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL); /* bad dtype */
    d.dtype = (spsw_dtype_t)(SPSW_F64 + 1);
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL); /* bad dtype */
    d.dtype = SPSW_U8;
    d.dims[1] = 0;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL); /* zero dim */
    d.dims[1] = 1;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL); /* domain < 2 */
    d.dims[1] = 4;
    d.dims[2] = 1 << 30;
    d.dims[0] = 1 << 30;
    d.dims[1] = 1 << 30;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_ERANGE); /* size overflow */
    d.dims[0] = d.dims[1] = d.dims[2] = 4;
    d.strides[0] = 1; /* y, z strides 0 with dims > 1 */
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL);
    d.strides[0] = 0;
    d.domain[0] = d.domain[1] = d.domain[2] = 8;
    d.offset[0] = 5; /* 5 + 4 > 8 */
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_EINVAL);
    d.offset[0] = 4;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_OK);
    assert_int_equal(spsw_volume_set_data(v, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_volume_set_data(v, data), SPSW_OK);
    spsw_volume_destroy(v);
    d.copy = 1;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), SPSW_OK);
    assert_int_equal(spsw_volume_set_data(v, data), SPSW_ESTATE);
    spsw_volume_destroy(v);
    spsw_volume_destroy(NULL);
    assert_int_equal(spsw_volume_synthetic(&v, "nonsense", 10, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_volume_synthetic(&v, "sphere:1", 0, NULL), SPSW_ERANGE);
    assert_int_equal(spsw_volume_synthetic(&v, "sphere:x", 0, NULL), SPSW_EINVAL);
}

/* a failing allocator: ENOMEM returned, nothing leaked (ASan checks) */
typedef struct { int left; } budget_t;
static void *budget_alloc(void *o, size_t n)
{
    budget_t *b = o;
    if (b->left-- <= 0) return NULL;
    return malloc(n);
}
static void budget_free(void *o, void *p) { (void)o; free(p); }

static void test_enomem(void **state)
{
    (void)state;
    /* budgets from 0 up to past the last allocation of the whole sequence,
     * so every step, spsw_render_image included, runs out once (every
     * single allocation of spsw_render_image: test_oracles.c) */
    int render_enomem = 0, render_ok = 0;
    for (int k = 0; k < 60; k++) {
        budget_t b = {k};
        spsw_allocator_t a = {budget_alloc, budget_free, &b};
        spsw_volume_t *v = NULL;
        int rc = spsw_volume_synthetic(&v, "sphere:16", 0, &a);
        if (rc == SPSW_OK) {
            spsw_partition_t *p = NULL;
            int dom[3] = {16, 16, 16};
            int rc2 = spsw_partition_create(&p, dom, 5, &a);
            assert_true(rc2 == SPSW_OK || rc2 == SPSW_ENOMEM);
            spsw_renderer_t *r = NULL;
            int rc3 = spsw_renderer_create(&r, &a);
            assert_true(rc3 == SPSW_OK || rc3 == SPSW_ENOMEM);
            spsw_tf_t *tf = NULL;
            int rc4 = spsw_tf_create_default(&tf, 0, 255, &a);
            assert_true(rc4 == SPSW_OK || rc4 == SPSW_ENOMEM);
            if (r && tf && p) {
                spsw_renderer_set_tf(r, tf);
                spsw_camera_t cam;
                spsw_camera_orbit(&cam, dom, NULL, 10, 10, 0, 0, 32, 32);
                spsw_render_opts_t o;
                spsw_render_opts_default(&o);
                o.parts = 3;
                uint8_t img[32 * 32 * 4];
                int rc5 = spsw_render_image(r, v, &cam, &o, img, 32 * 4, NULL);
                assert_true(rc5 == SPSW_OK || rc5 == SPSW_ENOMEM);
                render_enomem += rc5 == SPSW_ENOMEM;
                render_ok += rc5 == SPSW_OK;
            }
            spsw_tf_destroy(tf);
            spsw_renderer_destroy(r);
            spsw_partition_destroy(p);
            spsw_volume_destroy(v);
        } else {
            assert_int_equal(rc, SPSW_ENOMEM);
            assert_null(v);
        }
    }
    assert_true(render_enomem > 0); /* the budget reached the render's allocations */
    assert_true(render_ok > 0);     /* and the last budgets were enough */
}

/* ------------------------------------------------------------ readers */
static char tmpdir[256];

static int setup_tmp(void **state)
{
    (void)state;
    snprintf(tmpdir, sizeof tmpdir, "/tmp/spsw-test-XXXXXX");
    return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown_tmp(void **state)
{
    (void)state;
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    return system(cmd) == 0 ? 0 : -1;
}

static void write_file(const char *path, const void *d, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(d, 1, n, f), n);
    fclose(f);
}

static void test_den(void **state)
{
    (void)state;
    spsw_volume_t *v = tu_brain();
    if (!v) SPSW_TEST_SKIP(SPSW_NO_BRAIN_REASON);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    assert_int_equal(d.dims[0], 128);
    assert_int_equal(d.dims[1], 128);
    assert_int_equal(d.dims[2], 84);
    assert_int_equal(d.dtype, SPSW_U8);
    /* truncated copy: 62-byte header + 1000 bytes */
    FILE *f = fopen(td_brain_path(), "rb");
    unsigned char buf[1062];
    assert_int_equal(fread(buf, 1, sizeof buf, f), sizeof buf);
    fclose(f);
    char p[300], err[256];
    snprintf(p, sizeof p, "%s/t.den", tmpdir);
    write_file(p, buf, sizeof buf);
    spsw_volume_t *t = NULL;
    assert_int_equal(spsw_volume_read(&t, p, NULL, err, sizeof err), SPSW_ETRUNC);
    assert_non_null(strstr(err, "truncated"));
    write_file(p, buf, 30);
    assert_int_equal(spsw_volume_read(&t, p, NULL, err, sizeof err), SPSW_ETRUNC);
    buf[0] = 9;
    write_file(p, buf, sizeof buf);
    assert_int_equal(spsw_volume_read(&t, p, NULL, err, sizeof err), SPSW_EFORMAT);
    assert_int_equal(spsw_volume_read(&t, "/nonexistent/x.den", NULL, err, sizeof err), SPSW_EIO);
    assert_null(t);
    spsw_volume_destroy(v);
}

static void test_nrrd_raw(void **state)
{
    (void)state;
    enum { NX = 5, NY = 4, NZ = 3 };
    uint16_t data[NX * NY * NZ];
    for (int i = 0; i < NX * NY * NZ; i++) data[i] = (uint16_t)(i * 37);
    char p[300], q[300], err[256];
    spsw_volume_t *v = NULL;
    /* attached raw */
    snprintf(p, sizeof p, "%s/a.nrrd", tmpdir);
    {
        FILE *f = fopen(p, "wb");
        fprintf(f, "NRRD0004\n# comment\ntype: uint16\ndimension: 3\nsizes: %d %d %d\nendian: little\n"
                   "encoding: raw\nspacings: 1 2 0.5\n\n", NX, NY, NZ);
        fwrite(data, 2, NX * NY * NZ, f);
        fclose(f);
    }
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_OK);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    assert_int_equal(d.dtype, SPSW_U16);
    assert_int_equal(d.dims[0], NX);
    assert_true(d.spacing[1] == 2.0 && d.spacing[2] == 0.5);
    assert_memory_equal(d.data, data, sizeof data);
    spsw_volume_destroy(v);
    /* detached header + raw file */
    snprintf(p, sizeof p, "%s/b.nhdr", tmpdir);
    snprintf(q, sizeof q, "%s/b.raw", tmpdir);
    write_file(q, data, sizeof data);
    {
        FILE *f = fopen(p, "w");
        fprintf(f, "NRRD0004\ntype: ushort\ndimension: 3\nsizes: %d %d %d\nencoding: raw\ndata file: b.raw\n", NX, NY, NZ);
        fclose(f);
    }
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_OK);
    spsw_volume_get_desc(v, &d);
    assert_memory_equal(d.data, data, sizeof data);
    spsw_volume_destroy(v);
    /* raw with options, and truncated raw */
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.dims[0] = NX; o.dims[1] = NY; o.dims[2] = NZ;
    o.dtype = SPSW_U16;
    assert_int_equal(spsw_volume_read(&v, q, &o, err, sizeof err), SPSW_OK);
    spsw_volume_destroy(v);
    o.dims[2] = NZ + 1;
    assert_int_equal(spsw_volume_read(&v, q, &o, err, sizeof err), SPSW_ETRUNC);
    o.dtype = 0;
    assert_int_equal(spsw_volume_read(&v, q, &o, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_volume_read(&v, q, NULL, err, sizeof err), SPSW_EINVAL);
    /* malformed header, unsupported type and encoding */
    const char *bad[] = {"NRRD0004\ntype: uint16\ndimension: 2\nsizes: 5 4\nencoding: raw\n\n",
                         "NRRD0004\ntype: int64\ndimension: 3\nsizes: 5 4 3\nencoding: raw\n\n",
                         "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4 3\nencoding: bzip2\n\n",
                         "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 5 4\nencoding: raw\n\n",
                         "NRRD0004\nthis line is wrong\n\n", "P6\n"};
    const int want[] = {SPSW_EFORMAT, SPSW_EUNSUPPORTED, SPSW_EUNSUPPORTED, SPSW_EFORMAT, SPSW_EFORMAT, SPSW_EFORMAT};
    /* each message names the file and the actual problem (case 0: a 2-D
     * header; the reader reports its two sizes) */
    const char *says[] = {"sizes '5 4'", "'int64'", "'bzip2'", "sizes '5 4'", ":2: malformed", "magic"};
    for (int i = 0; i < 6; i++) {
        snprintf(p, sizeof p, "%s/bad%d.nrrd", tmpdir, i);
        write_file(p, bad[i], strlen(bad[i]));
        err[0] = 0;
        assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), want[i]);
        if (!strstr(err, p) || !strstr(err, says[i])) fail_msg("NRRD case %d: \"%s\" does not say \"%s\"", i, err, says[i]);
    }
    /* truncated attached data */
    snprintf(p, sizeof p, "%s/c.nrrd", tmpdir);
    {
        FILE *f = fopen(p, "wb");
        fprintf(f, "NRRD0004\ntype: uint16\ndimension: 3\nsizes: %d %d %d\nencoding: raw\n\n", NX, NY, NZ);
        fwrite(data, 2, 10, f);
        fclose(f);
    }
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_ETRUNC);
}

static void test_nrrd_gzip(void **state)
{
    (void)state;
    char p[300], cmd[700], err[256];
    uint8_t data[6 * 5 * 4];
    for (int i = 0; i < (int)sizeof data; i++) data[i] = (uint8_t)(i * 7);
    snprintf(p, sizeof p, "%s/g.raw", tmpdir);
    write_file(p, data, sizeof data);
    snprintf(cmd, sizeof cmd, "cd %s && gzip -c g.raw > g.raw.gz && "
             "printf 'NRRD0004\\ntype: uint8\\ndimension: 3\\nsizes: 6 5 4\\nencoding: gzip\\n\\n' > g.nrrd && "
             "cat g.raw.gz >> g.nrrd && printf 'NRRD0004\\ntype: uint8\\ndimension: 3\\nsizes: 6 5 4\\n"
             "encoding: gz\\ndata file: g.raw.gz\\n' > h.nhdr", tmpdir);
    assert_int_equal(system(cmd), 0);
    spsw_volume_t *v = NULL;
    const char *names[] = {"g.nrrd", "h.nhdr"};
    for (int i = 0; i < 2; i++) {
        snprintf(p, sizeof p, "%s/%s", tmpdir, names[i]);
        int rc = spsw_volume_read(&v, p, NULL, err, sizeof err);
#ifndef SPSW_TEST_NO_ZLIB
        if (rc == SPSW_EUNSUPPORTED) SPSW_TEST_SKIP("built without zlib (install zlib1g-dev)");
        assert_int_equal(rc, SPSW_OK);
        spsw_volume_desc_t d;
        spsw_volume_get_desc(v, &d);
        assert_memory_equal(d.data, data, sizeof data);
        spsw_volume_destroy(v);
#endif
    }
    /* corrupted gzip stream */
    snprintf(cmd, sizeof cmd, "cd %s && head -c 40 g.raw.gz > bad.gz && printf 'NRRD0004\\ntype: uint8\\n"
             "dimension: 3\\nsizes: 6 5 4\\nencoding: gzip\\ndata file: bad.gz\\n' > bad.nhdr", tmpdir);
    assert_int_equal(system(cmd), 0);
    snprintf(p, sizeof p, "%s/bad.nhdr", tmpdir);
    int rc = spsw_volume_read(&v, p, NULL, err, sizeof err);
    assert_true(rc == SPSW_ETRUNC || rc == SPSW_EFORMAT);
}

static void test_tf(void **state)
{
    (void)state;
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create(&tf, 1, 0, 1, NULL), SPSW_ERANGE);
    assert_int_equal(spsw_tf_create(&tf, 256, 1, 1, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_tf_create(&tf, 256, 0, 100, NULL), SPSW_OK);
    spsw_tf_point_t pts[2] = {{0, 1, 0, 0, 0}, {100, 0, 0, 1, 1}};
    assert_int_equal(spsw_tf_set_points(tf, pts, 2), SPSW_OK);
    spsw_tf_info_t in;
    assert_int_equal(spsw_tf_get_info(tf, &in), SPSW_OK);
    assert_true(fabsf(in.table[4 * 255 + 3] - 1.0f) < 1e-6f);
    assert_true(fabsf(in.table[4 * 0 + 0] - 1.0f) < 1e-6f);
    spsw_tf_point_t unsorted[2] = {{50, 1, 0, 0, 0}, {10, 0, 0, 1, 1}};
    assert_int_equal(spsw_tf_set_points(tf, unsorted, 2), SPSW_EINVAL);
    spsw_tf_point_t big[1] = {{50, 2, 0, 0, 0}};
    assert_int_equal(spsw_tf_set_points(tf, big, 1), SPSW_ERANGE);
    assert_int_equal(spsw_tf_set_gradient_ramp(tf, 5, 2), SPSW_EINVAL);
    assert_int_equal(spsw_tf_set_gradient_ramp(tf, 5, 20), SPSW_OK);
    spsw_tf_destroy(tf);
    /* file format */
    char p[300], err[256];
    snprintf(p, sizeof p, "%s/t.tf", tmpdir);
    const char *good = "# test\nrange 0 255\nentries 512\npoint 0 0 0 0 0\npoint 128 1 0.5 0 0.5 # mid\npoint 255 1 1 1 1\ngradient 2 10\n";
    write_file(p, good, strlen(good));
    assert_int_equal(spsw_tf_read(&tf, p, 0, 1, NULL, err, sizeof err), SPSW_OK);
    spsw_tf_get_info(tf, &in);
    assert_int_equal(in.entries, 512);
    assert_true(in.vmax == 255 && in.g_hi == 10);
    spsw_tf_destroy(tf);
    const char *bads[] = {"point 0 0 0\n", "range 1\npoint 0 0 0 0 0\n", "colour 1 2 3\n", "# nothing\n",
                          "point 0 0 0 0 2\n"};
    const char *says[] = {":1: cannot parse 'point 0 0 0'", ":1: cannot parse 'range 1'", ":1: cannot parse 'colour",
                          "no 'point' lines", "[0,1]"};
    for (int i = 0; i < 5; i++) {
        write_file(p, bads[i], strlen(bads[i]));
        err[0] = 0;
        int rc = spsw_tf_read(&tf, p, 0, 255, NULL, err, sizeof err);
        assert_true(rc == SPSW_EFORMAT || rc == SPSW_ERANGE);
        assert_null(tf);
        if (!strstr(err, p) || !strstr(err, says[i])) fail_msg("tf case %d: \"%s\" does not say \"%s\"", i, err, says[i]);
    }
}

/* ------------------------------------------------------------ partition */
static void test_partition(void **state)
{
    (void)state;
    int dom[3] = {37, 20, 11};
    spsw_partition_t *p = NULL;
    assert_int_equal(spsw_partition_create(&p, dom, 0, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_partition_create(&p, dom, 37 * 20 * 11 + 1, NULL), SPSW_ERANGE);
    int small[3] = {2, 2, 2};
    assert_int_equal(spsw_partition_create(&p, small, 9, NULL), SPSW_ERANGE);
    assert_int_equal(spsw_partition_create(&p, small, 8, NULL), SPSW_OK);
    spsw_partition_destroy(p);
    const int ns[] = {1, 2, 3, 5, 7, 8, 12, 16, 31, 100};
    for (int t = 0; t < 10; t++) {
        int n = ns[t];
        assert_int_equal(spsw_partition_create(&p, dom, n, NULL), SPSW_OK);
        assert_int_equal(spsw_partition_count(p), n);
        assert_int_equal(spsw_partition_node_count(p), 2 * n - 1);
        /* boxes tile the domain: every voxel in exactly one box */
        static unsigned char cover[37 * 20 * 11];
        memset(cover, 0, sizeof cover);
        long long minv = 1LL << 60, maxv = 0;
        for (int i = 0; i < n; i++) {
            spsw_box_t b, g;
            assert_int_equal(spsw_partition_box(p, i, &b, &g), 0);
            long long vox = 1;
            for (int d = 0; d < 3; d++) {
                assert_true(b.lo[d] < b.hi[d]);
                assert_int_equal(g.lo[d], b.lo[d] ? b.lo[d] - 1 : 0);
                assert_int_equal(g.hi[d], b.hi[d] + 2 < dom[d] ? b.hi[d] + 2 : dom[d]);
                vox *= b.hi[d] - b.lo[d];
            }
            if (vox < minv) minv = vox;
            if (vox > maxv) maxv = vox;
            for (int z = b.lo[2]; z < b.hi[2]; z++)
                for (int y = b.lo[1]; y < b.hi[1]; y++)
                    for (int x = b.lo[0]; x < b.hi[0]; x++) cover[(z * 20 + y) * 37 + x]++;
        }
        for (size_t i = 0; i < sizeof cover; i++) assert_int_equal(cover[i], 1);
        if (n <= 16) assert_true((double)maxv / (double)minv < 1.6); /* balanced */
        /* tree: siblings adjacent, leaves in order */
        for (int i = 0; i < 2 * n - 1; i++) {
            spsw_kdnode_t nd;
            assert_int_equal(spsw_partition_node(p, i, &nd), 0);
            if (nd.axis >= 0) {
                spsw_kdnode_t a, b;
                spsw_partition_node(p, nd.child[0], &a);
                spsw_partition_node(p, nd.child[1], &b);
                assert_int_equal(a.first, nd.first);
                assert_int_equal(b.first, a.first + a.count);
                assert_int_equal(a.count + b.count, nd.count);
                assert_int_equal(a.count, nd.count / 2);
            } else {
                assert_int_equal(nd.count, 1);
                assert_int_equal(nd.box, nd.first);
            }
        }
        assert_int_equal(spsw_partition_node(p, 2 * n - 1, &(spsw_kdnode_t){0}), SPSW_EINVAL);
        spsw_partition_destroy(p);
    }
}

static void test_partition_from_boxes(void **state)
{
    (void)state;
    int dom[3] = {10, 8, 6};
    /* uneven 3 x 2 x 1 blocks, given in a scrambled order */
    spsw_box_t b[6];
    int xs[4] = {0, 2, 7, 10}, ys[3] = {0, 5, 8}, k = 0;
    for (int j = 1; j >= 0; j--)
        for (int i = 0; i < 3; i++) b[k++] = (spsw_box_t){{xs[i], ys[j], 0}, {xs[i + 1], ys[j + 1], 6}};
    spsw_partition_t *p = NULL;
    char err[256];
    assert_int_equal(spsw_partition_from_boxes(&p, dom, b, 6, NULL, err, sizeof err), SPSW_OK);
    for (int i = 0; i < 6; i++) {
        spsw_box_t o;
        spsw_partition_box(p, i, &o, NULL);
        assert_memory_equal(&o, &b[i], sizeof o);
    }
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 20, 30, 0, 0, 16, 16), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
    int order[6], seen[6] = {0};
    assert_int_equal(spsw_partition_order(p, &f, order), 0);
    for (int i = 0; i < 6; i++) seen[order[i]]++;
    for (int i = 0; i < 6; i++) assert_int_equal(seen[i], 1);
    spsw_partition_destroy(p);
    /* gap */
    spsw_box_t g = b[5];
    b[5].hi[0] -= 1;
    assert_int_equal(spsw_partition_from_boxes(&p, dom, b, 6, NULL, err, sizeof err), SPSW_EDECOMP);
    assert_non_null(strstr(err, "gap"));
    /* overlap */
    b[5] = g;
    b[4].hi[0] += 1;
    assert_int_equal(spsw_partition_from_boxes(&p, dom, b, 6, NULL, err, sizeof err), SPSW_EDECOMP);
    assert_non_null(strstr(err, "overlap"));
    assert_null(p);
    /* a pinwheel tiling has no guillotine cut */
    int d2[3] = {3, 3, 1 + 1};
    spsw_box_t pw[5] = {{{0, 0, 0}, {2, 1, 2}}, {{2, 0, 0}, {3, 2, 2}}, {{1, 2, 0}, {3, 3, 2}},
                        {{0, 1, 0}, {1, 3, 2}}, {{1, 1, 0}, {2, 2, 2}}};
    assert_int_equal(spsw_partition_from_boxes(&p, d2, pw, 5, NULL, err, sizeof err), SPSW_EDECOMP);
    assert_non_null(strstr(err, "guillotine"));
}

/* BSP order: a permutation, and front to back along sample rays: for every
 * sample ray of the view, the boxes it crosses appear in order. */
static void test_bsp_order(void **state)
{
    (void)state;
    int dom[3] = {30, 24, 18};
    const double views[][2] = {{0, 0}, {37, 21}, {120, -40}, {200, 80}, {300, 10}, {45, 45}};
    for (int n = 1; n <= 13; n += 3)
        for (int proj = 0; proj < 2; proj++)
            for (int vi = 0; vi < 6; vi++) {
                spsw_partition_t *p;
                assert_int_equal(spsw_partition_create(&p, dom, n, NULL), 0);
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, views[vi][0], views[vi][1], 0, proj ? 50 : 0, 32, 32), 0);
                spsw_factor_t f;
                assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
                int order[16], rank[16], seen[16] = {0};
                assert_int_equal(spsw_partition_order(p, &f, order), 0);
                for (int i = 0; i < n; i++) {
                    seen[order[i]]++;
                    rank[order[i]] = i;
                }
                for (int i = 0; i < n; i++) assert_int_equal(seen[i], 1);
                /* march rays of base-plane pixels front to back through the slices */
                for (int u = 0; u < f.width; u += 3)
                    for (int v = 0; v < f.height; v += 3) {
                        int last = -1;
                        for (int s = 0; s < dom[f.axis]; s++) {
                            int k = f.kfront + s * f.kstep;
                            double sc, tu, tv;
                            spsw_factor_slice(&f, k, &sc, &tu, &tv);
                            double x[3];
                            x[f.axis] = k;
                            x[f.iaxis] = (u - tu) / sc;
                            x[f.jaxis] = (v - tv) / sc;
                            if (x[f.iaxis] < 0 || x[f.iaxis] > dom[f.iaxis] - 1 || x[f.jaxis] < 0 || x[f.jaxis] > dom[f.jaxis] - 1)
                                continue;
                            for (int bi = 0; bi < n; bi++) {
                                spsw_box_t b;
                                spsw_partition_box(p, bi, &b, NULL);
                                int in = 1;
                                for (int d = 0; d < 3; d++)
                                    if (x[d] < b.lo[d] || (b.hi[d] < dom[d] ? x[d] >= b.hi[d] : x[d] > dom[d] - 1)) in = 0;
                                if (in) {
                                    assert_true(rank[bi] >= last);
                                    last = rank[bi];
                                }
                            }
                        }
                    }
                spsw_partition_destroy(p);
            }
}

/* ------------------------------------------------------------ compositing */
static void fill_random(spsw_plane_t *p, unsigned *seed)
{
    for (int y = 0; y < p->h; y++)
        for (int x = 0; x < p->w; x++) {
            float *q = p->rgba + y * p->stride + 4 * x;
            *seed = *seed * 1103515245u + 12345u;
            float a = (float)((*seed >> 8) & 0xffff) / 65535.0f;
            for (int c = 0; c < 3; c++) {
                *seed = *seed * 1103515245u + 12345u;
                q[c] = a * (float)((*seed >> 8) & 0xffff) / 65535.0f;
            }
            q[3] = a;
        }
}

static void test_over(void **state)
{
    (void)state;
    unsigned seed = 7;
    spsw_plane_t a, b, c, ab, ab_c, bc, a_bc;
    spsw_rect_t ra = {0, 0, 10, 8}, rb = {5, 3, 9, 9}, rc = {-2, 6, 4, 4};
    assert_int_equal(spsw_plane_alloc(&a, &ra, NULL), 0);
    assert_int_equal(spsw_plane_alloc(&b, &rb, NULL), 0);
    assert_int_equal(spsw_plane_alloc(&c, &rc, NULL), 0);
    fill_random(&a, &seed);
    fill_random(&b, &seed);
    fill_random(&c, &seed);
    spsw_rect_t u1, u2, u3;
    spsw_rect_union(&ra, &rb, &u1);
    assert_true(u1.x == 0 && u1.y == 0 && u1.w == 14 && u1.h == 12);
    spsw_rect_union(&u1, &rc, &u2);
    spsw_rect_union(&rb, &rc, &u3);
    spsw_plane_alloc(&ab, &u1, NULL);
    spsw_plane_alloc(&ab_c, &u2, NULL);
    spsw_plane_alloc(&bc, &u3, NULL);
    spsw_plane_alloc(&a_bc, &u2, NULL);
    assert_int_equal(spsw_composite_over(&a, &b, &ab), 0);
    assert_int_equal(spsw_composite_over(&ab, &c, &ab_c), 0);
    assert_int_equal(spsw_composite_over(&b, &c, &bc), 0);
    assert_int_equal(spsw_composite_over(&a, &bc, &a_bc), 0);
    assert_true(tu_plane_maxdiff(&ab_c, &a_bc) < 1e-6);
    /* one pixel by hand: C = Cf + (1 - Af) Cb */
    float *fa = a.rgba + 3 * a.stride + 4 * 5, *fb = b.rgba + 0, *o = ab.rgba + 3 * ab.stride + 4 * 5;
    for (int ch = 0; ch < 4; ch++) assert_true(fabsf(o[ch] - (fa[ch] + (1 - fa[3]) * fb[ch])) < 1e-6f);
    /* in-place merge equals composite; too-small output is refused */
    spsw_plane_t small;
    assert_int_equal(spsw_plane_alloc(&small, &ra, NULL), 0);
    assert_int_equal(spsw_composite_over(&a, &b, &small), SPSW_ERANGE);
    assert_int_equal(spsw_plane_merge(&small, &b, 1), SPSW_ERANGE);
    assert_int_equal(spsw_composite_over(NULL, &b, &small), SPSW_EINVAL);
    spsw_plane_t *all[] = {&a, &b, &c, &ab, &ab_c, &bc, &a_bc, &small};
    for (int i = 0; i < 8; i++) spsw_plane_free(all[i], NULL);
}

/* A constant-density slab: along a ray crossing thickness T (world units)
 * at any angle, opacity is 1 - (1 - a)^(T / cos(theta)) (opacity correction). */
static void test_slab_opacity(void **state)
{
    (void)state;
    enum { N = 40 };
    const float a0 = 0.02f;
    tu_cube_t cube;
    tu_cube_open(&cube, N, a0);
    spsw_renderer_t *r = cube.r;
    const spsw_volume_t *v = cube.v;
    const double angles[] = {0, 20, 35, 40};
    for (int ss = 1; ss <= 3; ss++) /* shear-warp supersampled: S samples a voxel, corrected */
    for (int m = 0; m < 2; m++)
        for (int ai = 0; ai < 4; ai++) {
            const int ray = m == 1 && ai % 2;
            if (ray && ss > 1) continue;
            /* looking along -y rotated by the angle about z: the slab is the whole cube;
             * the ray through the centre crosses N-1 voxels of y at 1/cos(angle) length */
            spsw_camera_t cam;
            assert_int_equal(spsw_camera_orbit(&cam, cube.dims, NULL, angles[ai], 0, 0, 0, 65, 65), 0);
            spsw_factor_t f;
            assert_int_equal(spsw_factor_compute_supersampled(&f, &cam, cube.dims, NULL, ss), 0);
            spsw_plane_t pl;
            tu_render_plane(r, v, &f, m ? 4 : 1, ray, 0.25f, &pl);
            /* the centre ray */
            double A;
            if (m == 1 && ai % 2) {
                A = pl.rgba[32 * pl.stride + 4 * 32 + 3]; /* ray-cast screen plane: pixel 32 is the centre of 65 */
            } else {
                /* base-plane pixel of the volume centre */
                double c = (N - 1) / 2.0, s, tu, tv;
                spsw_factor_slice(&f, (int)c, &s, &tu, &tv);
                int u = (int)llround(c * s + tu), vv = (int)llround(c * s + tv);
                A = pl.rgba[vv * pl.stride + 4 * u + 3];
            }
            double ang = angles[ai] * M_PI / 180.0;
            double len = (N - 1) / cos(ang);
            double expect = 1 - pow(1 - a0, len);
            /* discrete sampling: the ray has one sample per slice (or per step) */
            double tol = 1 - pow(1 - a0, ray ? 0.25 : 1.0 / (ss * cos(ang))) + 1e-4;
            if (fabs(A - expect) > tol)
                fprintf(stderr, "slab angle %g method %d S %d: opacity %.5f expected %.5f\n", angles[ai], m, ss, A,
                        expect);
            assert_true(fabs(A - expect) <= tol);
            spsw_plane_free(&pl, NULL);
        }
    tu_cube_close(&cube);
}

/* A strided view of a larger array renders exactly like its packed copy. */
static void test_strided_volume(void **state)
{
    (void)state;
    spsw_volume_t *src;
    assert_int_equal(spsw_volume_synthetic(&src, "blobs", 24, NULL), 0);
    spsw_volume_desc_t sd;
    spsw_volume_get_desc(src, &sd);
    /* embed in a halo'd, z-reversed, x-interleaved buffer */
    const int H = 2, NX = 24 + 2 * H, NY = 24 + 2 * H, NZ = 24 + 2 * H;
    uint8_t *big = calloc((size_t)NX * NY * NZ * 2, 1);
    for (int z = 0; z < 24; z++)
        for (int y = 0; y < 24; y++)
            for (int x = 0; x < 24; x++)
                big[(((size_t)(NZ - 1 - (z + H)) * NY + (y + H)) * NX + (x + H)) * 2] =
                    ((const uint8_t *)sd.data)[((size_t)z * 24 + y) * 24 + x];
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_U8;
    d.dims[0] = d.dims[1] = d.dims[2] = 24;
    d.strides[0] = 2;
    d.strides[1] = 2 * NX;
    d.strides[2] = -2 * NX * NY;
    d.data = big + (((size_t)(NZ - 1 - H) * NY + H) * NX + H) * 2;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(src);
    spsw_renderer_t *r;
    spsw_renderer_create(&r, NULL);
    spsw_renderer_set_tf(r, tf);
    spsw_camera_t cam;
    spsw_camera_orbit(&cam, d.dims, NULL, 25, 35, 0, 0, 48, 48);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = 3;
    uint8_t a[48 * 48 * 4], b[48 * 48 * 4];
    assert_int_equal(spsw_render_image(r, src, &cam, &o, a, 48 * 4, NULL), 0);
    assert_int_equal(spsw_render_image(r, v, &cam, &o, b, 48 * 4, NULL), 0);
    assert_memory_equal(a, b, sizeof a);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
    spsw_volume_destroy(src);
    free(big);
}

/* Every box rendered from a block that holds exactly its ghost range (as a
 * render node has it) equals the box rendered from the whole volume. */
static void test_block_volumes(void **state)
{
    (void)state;
    spsw_volume_t *whole;
    assert_int_equal(spsw_volume_synthetic(&whole, "blobs", 30, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(whole);
    spsw_renderer_t *r;
    spsw_renderer_create(&r, NULL);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {30, 30, 30};
    spsw_partition_t *p;
    assert_int_equal(spsw_partition_create(&p, dom, 7, NULL), 0);
    const double views[][3] = {{20, 30, 0}, {200, -50, 0}, {110, 10, 40}};
    for (int vi = 0; vi < 3; vi++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, views[vi][0], views[vi][1], 0, views[vi][2], 40, 40), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
        for (int i = 0; i < 7; i++) {
            spsw_box_t b, g;
            spsw_partition_box(p, i, &b, &g);
            size_t n = (size_t)(g.hi[0] - g.lo[0]) * (g.hi[1] - g.lo[1]) * (g.hi[2] - g.lo[2]);
            uint8_t *blk = malloc(n);
            assert_int_equal(spsw_volume_copy_region(whole, g.lo, g.hi, blk, n), 0);
            assert_int_equal(spsw_volume_copy_region(whole, g.lo, g.hi, blk, n - 1), SPSW_ERANGE);
            spsw_volume_desc_t d;
            memset(&d, 0, sizeof d);
            d.dtype = SPSW_U8;
            d.data = blk;
            for (int a = 0; a < 3; a++) {
                d.dims[a] = g.hi[a] - g.lo[a];
                d.offset[a] = g.lo[a];
                d.domain[a] = dom[a];
            }
            spsw_volume_t *bv;
            assert_int_equal(spsw_volume_create(&bv, &d, NULL), 0);
            spsw_rect_t fp;
            spsw_box_footprint(&f, &b, &fp);
            spsw_plane_t p1, p2;
            spsw_plane_alloc(&p1, &fp, NULL);
            spsw_plane_alloc(&p2, &fp, NULL);
            assert_int_equal(spsw_render_box(r, whole, &f, &b, &p1), 0);
            assert_int_equal(spsw_render_box(r, bv, &f, &b, &p2), 0);
            if (fp.w > 0) assert_true(tu_plane_maxdiff(&p1, &p2) == 0.0);
            spsw_raycast_footprint(&f, &b, &fp);
            spsw_plane_free(&p1, NULL);
            spsw_plane_free(&p2, NULL);
            spsw_plane_alloc(&p1, &fp, NULL);
            spsw_plane_alloc(&p2, &fp, NULL);
            assert_int_equal(spsw_raycast_box(r, whole, &f, &b, 0.5f, &p1), 0);
            assert_int_equal(spsw_raycast_box(r, bv, &f, &b, 0.5f, &p2), 0);
            if (fp.w > 0) assert_true(tu_plane_maxdiff(&p1, &p2) == 0.0);
            spsw_plane_free(&p1, NULL);
            spsw_plane_free(&p2, NULL);
            spsw_volume_destroy(bv);
            free(blk);
        }
    }
    spsw_partition_destroy(p);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(whole);
}

static void test_render_errors(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "sphere:16", 0, NULL), 0);
    int dom[3] = {16, 16, 16};
    spsw_renderer_t *r;
    spsw_renderer_create(&r, NULL);
    spsw_camera_t cam;
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 0, 0, 0, 0, 0, 16), SPSW_EINVAL);
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 0, 0, 0, 175, 16, 16), SPSW_EINVAL);
    double eye[3] = {0, 0, 5}, ctr[3] = {0, 0, 0}, up[3] = {0, 0, 1};
    assert_int_equal(spsw_camera_lookat(&cam, eye, ctr, up, 0, 10, 16, 16), SPSW_EINVAL); /* up parallel */
    assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 10, 10, 0, 0, 16, 16), 0);
    spsw_factor_t f;
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
    spsw_box_t b = {{0, 0, 0}, {16, 16, 16}};
    spsw_rect_t fp;
    spsw_box_footprint(&f, &b, &fp);
    spsw_plane_t pl;
    spsw_plane_alloc(&pl, &fp, NULL);
    assert_int_equal(spsw_render_box(r, v, &f, &b, &pl), SPSW_ESTATE); /* no tf */
    assert_non_null(strstr(spsw_renderer_errmsg(r), "no transfer function"));
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_set_tf(r, tf);
    spsw_box_t bad = {{0, 0, 0}, {17, 16, 16}};
    assert_int_equal(spsw_render_box(r, v, &f, &bad, &pl), SPSW_EINVAL);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "[0,17)"));
    spsw_plane_t tiny = pl;
    tiny.w = fp.w - 1;
    assert_int_equal(spsw_render_box(r, v, &f, &b, &tiny), SPSW_ERANGE);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "does not contain the footprint"));
    assert_int_equal(spsw_raycast_box(r, v, &f, &b, 0.0f, &pl), SPSW_EINVAL);
    assert_non_null(strstr(spsw_renderer_errmsg(r), "step 0"));
    assert_int_equal(spsw_renderer_set_ert(r, 0.0f), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_ert(r, 1.5f), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_threads(r, -1), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_threads(r, 257), SPSW_EINVAL);
    assert_int_equal(spsw_renderer_set_threads(r, 0), SPSW_OK); /* every online processor */
    assert_true(spsw_renderer_get_threads(r) >= 1);
    assert_int_equal(spsw_renderer_set_threads(r, 1), SPSW_OK);
    /* a block volume lacking its ghost voxels */
    uint8_t blk[8 * 16 * 16] = {0};
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_U8;
    d.dims[0] = 8; d.dims[1] = 16; d.dims[2] = 16;
    d.domain[0] = d.domain[1] = d.domain[2] = 16;
    d.data = blk;
    spsw_volume_t *bv;
    assert_int_equal(spsw_volume_create(&bv, &d, NULL), 0);
    spsw_box_t left = {{0, 0, 0}, {8, 16, 16}};
    spsw_box_footprint(&f, &left, &fp);
    spsw_plane_t lp;
    spsw_plane_alloc(&lp, &fp, NULL);
    assert_int_equal(spsw_render_box(r, bv, &f, &left, &lp), SPSW_ERANGE); /* needs x = 8, 9 */
    assert_non_null(strstr(spsw_renderer_errmsg(r), "ghost"));
    /* perspective eye inside the volume */
    double e2[3] = {0.5, 0.5, 0.5}, c2[3] = {0, 30, 0};
    assert_int_equal(spsw_camera_lookat(&cam, e2, c2, up, 60, 0, 16, 16), 0);
    assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), SPSW_EVIEW);
    spsw_volume_destroy(bv);
    spsw_plane_free(&lp, NULL);
    spsw_plane_free(&pl, NULL);
    spsw_tf_destroy(tf);
    spsw_renderer_destroy(r);
    spsw_volume_destroy(v);
}

static void test_png(void **state)
{
    (void)state;
    uint8_t img[3 * 2 * 4];
    for (int i = 0; i < 24; i++) img[i] = (uint8_t)(i * 10);
    uint8_t *png;
    size_t n;
    assert_int_equal(spsw_encode_png(img, 3, 2, 12, &png, &n), 0);
    assert_true(n > 57);
    assert_memory_equal(png, "\x89PNG\r\n\x1a\n", 8);
    spsw_free(png);
    spsw_free(NULL);
    assert_int_equal(spsw_encode_png(img, 0, 2, 12, &png, &n), SPSW_EINVAL);
    errno = 0;
    assert_int_equal(spsw_write_png("/nonexistent/dir/x.png", img, 3, 2, 12), SPSW_EIO);
    assert_int_equal(errno, ENOENT); /* the cause survives for strerror */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_strerror),
        cmocka_unit_test(test_volume_errors),
        cmocka_unit_test(test_enomem),
        cmocka_unit_test(test_den),
        cmocka_unit_test(test_nrrd_raw),
        cmocka_unit_test(test_nrrd_gzip),
        cmocka_unit_test(test_tf),
        cmocka_unit_test(test_partition),
        cmocka_unit_test(test_partition_from_boxes),
        cmocka_unit_test(test_bsp_order),
        cmocka_unit_test(test_over),
        cmocka_unit_test(test_slab_opacity),
        cmocka_unit_test(test_strided_volume),
        cmocka_unit_test(test_block_volumes),
        cmocka_unit_test(test_render_errors),
        cmocka_unit_test(test_png),
    };
    return cmocka_run_group_tests(tests, setup_tmp, teardown_tmp);
}
