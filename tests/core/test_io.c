/* Volume readers: NIfTI-1/-2/Analyze and VTK XML ImageData (.vti), written
 * here byte by byte (gzip and zlib streams with stored deflate blocks, so
 * the test needs no zlib itself), read back and compared exactly; and
 * hostile or truncated headers, which must fail cleanly before allocating. */
#include "testutil.h"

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

/* ---------------------------------------------------------------- bytes */
typedef struct { unsigned char *p; size_t n, cap; } buf_t;

static void bput(buf_t *b, const void *d, size_t n)
{
    if (b->n + n + 1 > b->cap) { /* one more byte: always NUL-terminated */
        b->cap = (b->n + n) * 2 + 64;
        b->p = realloc(b->p, b->cap);
        assert_non_null(b->p);
    }
    memcpy(b->p + b->n, d, n);
    b->n += n;
    b->p[b->n] = 0;
}
static void bstr(buf_t *b, const char *s) { bput(b, s, strlen(s)); }

static void put(unsigned char *h, size_t off, const void *v, size_t n, int big)
{
    const unsigned char *s = v;
    uint16_t one = 1;
    int host_big = *(unsigned char *)&one == 0;
    for (size_t i = 0; i < n; i++) h[off + i] = s[(big != host_big) ? n - 1 - i : i];
}
static void p16(unsigned char *h, size_t o, int16_t v, int big) { put(h, o, &v, 2, big); }
static void p32(unsigned char *h, size_t o, int32_t v, int big) { put(h, o, &v, 4, big); }
static void p64(unsigned char *h, size_t o, int64_t v, int big) { put(h, o, &v, 8, big); }
static void pf32(unsigned char *h, size_t o, float v, int big) { put(h, o, &v, 4, big); }
static void pf64(unsigned char *h, size_t o, double v, int big) { put(h, o, &v, 8, big); }

static uint32_t crc32_of(const unsigned char *d, size_t n)
{
    uint32_t c = 0xffffffffu;
    for (size_t i = 0; i < n; i++) {
        c ^= d[i];
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return ~c;
}

/* Deflate stream of stored blocks. */
static void deflate_stored(buf_t *o, const unsigned char *d, size_t n)
{
    size_t pos = 0;
    do {
        size_t k = n - pos > 65535 ? 65535 : n - pos;
        unsigned char h[5] = {(unsigned char)(pos + k == n), (unsigned char)k, (unsigned char)(k >> 8),
                              (unsigned char)~k, (unsigned char)(~k >> 8)};
        bput(o, h, 5);
        bput(o, d + pos, k);
        pos += k;
    } while (pos < n);
}

static void gzip_stored(buf_t *o, const unsigned char *d, size_t n)
{
    static const unsigned char h[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3};
    bput(o, h, 10);
    deflate_stored(o, d, n);
    unsigned char t[8];
    uint32_t c = crc32_of(d, n), s = (uint32_t)n;
    for (int i = 0; i < 4; i++) {
        t[i] = (unsigned char)(c >> 8 * i);
        t[4 + i] = (unsigned char)(s >> 8 * i);
    }
    bput(o, t, 8);
}

static void zlib_stored(buf_t *o, const unsigned char *d, size_t n)
{
    static const unsigned char h[2] = {0x78, 0x01};
    bput(o, h, 2);
    deflate_stored(o, d, n);
    uint32_t a = 1, b = 0;
    for (size_t i = 0; i < n; i++) {
        a = (a + d[i]) % 65521u;
        b = (b + a) % 65521u;
    }
    uint32_t ad = b << 16 | a;
    unsigned char t[4] = {(unsigned char)(ad >> 24), (unsigned char)(ad >> 16), (unsigned char)(ad >> 8),
                          (unsigned char)ad};
    bput(o, t, 4);
}

static void base64(buf_t *o, const unsigned char *d, size_t n)
{
    static const char *A = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    for (size_t i = 0; i < n; i += 3) {
        uint32_t w = (uint32_t)d[i] << 16 | (i + 1 < n ? (uint32_t)d[i + 1] << 8 : 0) |
                     (i + 2 < n ? d[i + 2] : 0);
        char c[4] = {A[w >> 18 & 63], A[w >> 12 & 63], i + 1 < n ? A[w >> 6 & 63] : '=',
                     i + 2 < n ? A[w & 63] : '='};
        bput(o, c, 4);
    }
}

/* ---------------------------------------------------------------- NIfTI */
typedef struct nii {
    int version, big, pair;
    int64_t dim[8];
    int datatype, bitpix;
    double pixdim[8];
    double vox_offset, slope, inter;
    int qform, sform;
    double qb, qc, qd, qx, qy, qz;
    double srow[3][4];
} nii_t;

static size_t nii_header(const nii_t *n, unsigned char *h)
{
    int b = n->big;
    if (n->version == 1) {
        memset(h, 0, 352);
        p32(h, 0, 348, b);
        for (int i = 0; i < 8; i++) p16(h, 40 + 2 * i, (int16_t)n->dim[i], b);
        p16(h, 70, (int16_t)n->datatype, b);
        p16(h, 72, (int16_t)n->bitpix, b);
        for (int i = 0; i < 8; i++) pf32(h, 76 + 4 * i, (float)n->pixdim[i], b);
        pf32(h, 108, (float)n->vox_offset, b);
        pf32(h, 112, (float)n->slope, b);
        pf32(h, 116, (float)n->inter, b);
        p16(h, 252, (int16_t)n->qform, b);
        p16(h, 254, (int16_t)n->sform, b);
        pf32(h, 256, (float)n->qb, b); pf32(h, 260, (float)n->qc, b); pf32(h, 264, (float)n->qd, b);
        pf32(h, 268, (float)n->qx, b); pf32(h, 272, (float)n->qy, b); pf32(h, 276, (float)n->qz, b);
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++) pf32(h, 280 + 16 * r + 4 * c, (float)n->srow[r][c], b);
        memcpy(h + 344, n->pair ? "ni1" : "n+1", 4);
        return 352;
    }
    memset(h, 0, 544);
    p32(h, 0, 540, b);
    memcpy(h + 4, n->pair ? "ni2\0\r\n\032\n" : "n+2\0\r\n\032\n", 8);
    p16(h, 12, (int16_t)n->datatype, b);
    p16(h, 14, (int16_t)n->bitpix, b);
    for (int i = 0; i < 8; i++) p64(h, 16 + 8 * i, n->dim[i], b);
    for (int i = 0; i < 8; i++) pf64(h, 104 + 8 * i, n->pixdim[i], b);
    p64(h, 168, (int64_t)n->vox_offset, b);
    pf64(h, 176, n->slope, b);
    pf64(h, 184, n->inter, b);
    p32(h, 344, n->qform, b);
    p32(h, 348, n->sform, b);
    pf64(h, 352, n->qb, b); pf64(h, 360, n->qc, b); pf64(h, 368, n->qd, b);
    pf64(h, 376, n->qx, b); pf64(h, 384, n->qy, b); pf64(h, 392, n->qz, b);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++) pf64(h, 400 + 32 * r + 8 * c, n->srow[r][c], b);
    return 544;
}

/* The int16 test volume: 4x3x2, slope 0.5, intercept -10, qform: 90 degrees
 * about z with qfac -1, so the axes point A, L, I. */
static nii_t nii_int16(void)
{
    nii_t n;
    memset(&n, 0, sizeof n);
    n.version = 1;
    n.dim[0] = 3; n.dim[1] = 4; n.dim[2] = 3; n.dim[3] = 2;
    for (int i = 4; i < 8; i++) n.dim[i] = 1;
    n.datatype = 4; n.bitpix = 16;
    n.pixdim[0] = -1; n.pixdim[1] = 1.5; n.pixdim[2] = 2; n.pixdim[3] = 2.5;
    n.vox_offset = 352; n.slope = 0.5; n.inter = -10;
    n.qform = 1;
    n.qd = sqrt(0.5);
    n.qx = 10; n.qy = -20; n.qz = 30;
    return n;
}

static int16_t i16_val(int i) { return (int16_t)(i * 37 - 300); }

static void make_int16_nii(buf_t *b, const nii_t *n)
{
    unsigned char h[544];
    size_t hl = nii_header(n, h);
    b->n = 0;
    bput(b, h, hl);
    for (int i = 0; i < 24; i++) {
        unsigned char v[2];
        p16(v, 0, i16_val(i), n->big);
        bput(b, v, 2);
    }
}

static void check_int16_volume(spsw_volume_t *v, const spsw_read_info_t *info)
{
    spsw_volume_desc_t d;
    assert_int_equal(spsw_volume_get_desc(v, &d), 0);
    assert_int_equal(d.dtype, SPSW_F32);
    assert_int_equal(d.dims[0], 4);
    assert_int_equal(d.dims[1], 3);
    assert_int_equal(d.dims[2], 2);
    assert_true(d.spacing[0] == 1.5 && d.spacing[1] == 2 && d.spacing[2] == 2.5);
    const float *f = d.data;
    for (int i = 0; i < 24; i++) assert_true(f[i] == (float)(i16_val(i) * 0.5 - 10));
    assert_int_equal(info->file_type, SPSW_FT_I16);
    assert_int_equal(info->dtype, SPSW_F32);
    assert_true(info->scaled);
    assert_true(info->scl_slope == 0.5 && info->scl_inter == -10);
    assert_string_equal(info->orient_source, "qform");
    assert_string_equal(info->axcodes, "ALI");
    assert_true(fabs(info->axes[0][1] - 1) < 1e-6 && fabs(info->axes[1][0] + 1) < 1e-6 &&
                fabs(info->axes[2][2] + 1) < 1e-6);
    assert_true(info->origin[0] == 10 && info->origin[1] == -20 && info->origin[2] == 30);
}

static void test_nifti1_int16_scaled_qform(void **state)
{
    (void)state;
    nii_t n = nii_int16();
    buf_t b = {0};
    for (int big = 0; big < 2; big++) {
        n.big = big;
        make_int16_nii(&b, &n);
        const char *p = tpath(big ? "be.nii" : "le.nii");
        write_file(p, b.p, b.n);
        spsw_volume_t *v = NULL;
        spsw_read_info_t info;
        char err[256];
        assert_int_equal(spsw_volume_read_info(&v, p, NULL, &info, err, sizeof err), 0);
        assert_string_equal(info.format, "nifti-1");
        check_int16_volume(v, &info);
        spsw_volume_destroy(v);
    }
    free(b.p);
}

static void test_nifti1_gz(void **state)
{
    (void)state;
    nii_t n = nii_int16();
    buf_t b = {0}, z = {0};
    make_int16_nii(&b, &n);
    gzip_stored(&z, b.p, b.n);
    const char *p = tpath("s.nii.gz");
    write_file(p, z.p, z.n);
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    int rc = spsw_volume_read_info(&v, p, NULL, &info, err, sizeof err);
    if (rc == SPSW_EUNSUPPORTED) {
        print_message("built without zlib: %s\n", err);
    } else {
        assert_int_equal(rc, 0);
        check_int16_volume(v, &info);
        spsw_volume_destroy(v);
        /* truncated gzip stream */
        write_file(p, z.p, z.n - 20);
        assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_ETRUNC);
        assert_null(v);
    }
    /* a missing .nii.gz is "not found", not a format complaint */
    assert_int_equal(spsw_volume_read(&v, tpath("missing.nii.gz"), NULL, err, sizeof err), SPSW_EIO);
    assert_non_null(strstr(err, "not found"));
    free(b.p);
    free(z.p);
}

static void test_nifti2_f64_sform(void **state)
{
    (void)state;
    nii_t n;
    memset(&n, 0, sizeof n);
    n.version = 2;
    n.big = 1;
    n.dim[0] = 4; n.dim[1] = 3; n.dim[2] = 2; n.dim[3] = 2; n.dim[4] = 3;
    for (int i = 5; i < 8; i++) n.dim[i] = 1;
    n.datatype = 64; n.bitpix = 64;
    n.pixdim[1] = 0.75; n.pixdim[2] = 0.75; n.pixdim[3] = 3;
    n.vox_offset = 544;
    n.sform = 2;
    n.qform = 1; /* the sform wins */
    n.srow[0][0] = -0.75; n.srow[1][1] = -0.75; n.srow[2][2] = 3;
    n.srow[0][3] = 5; n.srow[1][3] = 6; n.srow[2][3] = 7;
    unsigned char h[544];
    buf_t b = {0};
    bput(&b, h, nii_header(&n, h));
    for (int i = 0; i < 12 * 3; i++) { /* three volumes; only the first is read */
        unsigned char v[8];
        pf64(v, 0, i * 0.25 - 1.0 + (i == 5 ? NAN : 0), 1);
        bput(&b, v, 8);
    }
    const char *p = tpath("f64.nii");
    write_file(p, b.p, b.n);
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    assert_int_equal(spsw_volume_read_info(&v, p, NULL, &info, err, sizeof err), 0);
    assert_string_equal(info.format, "nifti-2");
    assert_int_equal(info.file_type, SPSW_FT_F64);
    assert_int_equal(info.dtype, SPSW_F64); /* kept: a native dtype */
    assert_false(info.scaled);
    assert_string_equal(info.orient_source, "sform");
    assert_string_equal(info.axcodes, "LPS");
    assert_int_equal(info.extra_volumes, 2);
    assert_true(info.origin[2] == 7);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    assert_int_equal(d.dtype, SPSW_F64);
    const double *f = d.data;
    for (int i = 0; i < 12; i++) {
        if (i == 5) assert_true(isnan(f[i]));
        else assert_true(f[i] == i * 0.25 - 1.0);
    }
    assert_true(d.spacing[2] == 3);
    spsw_volume_destroy(v);
    free(b.p);
}

static void test_nifti_pair_u8_u16(void **state)
{
    (void)state;
    nii_t n;
    memset(&n, 0, sizeof n);
    n.version = 1;
    n.pair = 1;
    n.dim[0] = 3; n.dim[1] = 2; n.dim[2] = 2; n.dim[3] = 2;
    n.pixdim[1] = n.pixdim[2] = n.pixdim[3] = 1;
    n.datatype = 2; n.bitpix = 8;
    unsigned char h[352], img[16];
    size_t hl = nii_header(&n, h);
    write_file(tpath("p.hdr"), h, hl);
    for (int i = 0; i < 8; i++) img[i] = (unsigned char)(i * 30);
    write_file(tpath("p.img"), img, 8);
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    for (int k = 0; k < 2; k++) { /* by the .hdr and by the .img */
        assert_int_equal(spsw_volume_read_info(&v, tpath(k ? "p.img" : "p.hdr"), NULL, &info, err,
                                               sizeof err), 0);
        spsw_volume_desc_t d;
        spsw_volume_get_desc(v, &d);
        assert_int_equal(d.dtype, SPSW_U8);
        assert_memory_equal(d.data, img, 8);
        assert_string_equal(info.orient_source, "pixdim");
        spsw_volume_destroy(v);
    }
    /* uint16 without scaling stays uint16; with slope 2 it becomes f32 */
    n.datatype = 512;
    n.bitpix = 16;
    for (int s = 0; s < 2; s++) {
        n.slope = s ? 2 : 0;
        hl = nii_header(&n, h);
        write_file(tpath("q.hdr"), h, hl);
        uint16_t u[8];
        for (int i = 0; i < 8; i++) u[i] = (uint16_t)(1000 * i + 1);
        write_file(tpath("q.img"), u, sizeof u);
        assert_int_equal(spsw_volume_read(&v, tpath("q.hdr"), NULL, err, sizeof err), 0);
        spsw_volume_desc_t d;
        spsw_volume_get_desc(v, &d);
        if (!s) {
            assert_int_equal(d.dtype, SPSW_U16);
            assert_memory_equal(d.data, u, sizeof u);
        } else {
            assert_int_equal(d.dtype, SPSW_F32);
            for (int i = 0; i < 8; i++) assert_true(((const float *)d.data)[i] == 2.0f * u[i]);
        }
        spsw_volume_destroy(v);
    }
    /* a .hdr whose .img is missing */
    unlink(tpath("q.img"));
    assert_int_equal(spsw_volume_read(&v, tpath("q.hdr"), NULL, err, sizeof err), SPSW_EIO);
    assert_non_null(strstr(err, "not found"));
}

static void test_nifti_hostile(void **state)
{
    (void)state;
    nii_t n = nii_int16();
    buf_t b = {0};
    make_int16_nii(&b, &n);
    const char *p = tpath("h.nii");
    spsw_volume_t *v = NULL;
    char err[256];
    struct { const char *what; int want; } cases[] = {
        {"huge dims", SPSW_ETRUNC},      {"dim0", SPSW_EFORMAT},       {"datatype", SPSW_EUNSUPPORTED},
        {"bitpix", SPSW_EFORMAT},        {"voxoff", SPSW_ETRUNC},      {"voxoff-in-hdr", SPSW_EFORMAT},
        {"neg dim", SPSW_EFORMAT},       {"2d", SPSW_EFORMAT},         {"sizeof", SPSW_EFORMAT},
        {"nan voxoff", SPSW_EFORMAT},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        nii_t m = n;
        switch (c) {
        case 0: m.dim[1] = m.dim[2] = m.dim[3] = 30000; break; /* 54 TB from a 400-byte file */
        case 1: m.dim[0] = 0; break;
        case 2: m.datatype = 128; break; /* RGB24 */
        case 3: m.bitpix = 8; break;
        case 4: m.vox_offset = 1e9; break;
        case 5: m.vox_offset = 100; break;
        case 6: m.dim[2] = -3; break;
        case 7: m.dim[3] = 1; break;
        default: break;
        }
        if (c == 9) m.vox_offset = NAN;
        buf_t x = {0};
        make_int16_nii(&x, &m);
        if (c == 8) x.p[0] = 99;
        write_file(p, x.p, x.n);
        int rc = spsw_volume_read(&v, p, NULL, err, sizeof err);
        if (rc != cases[c].want) print_message("%s: %d %s\n", cases[c].what, rc, err);
        assert_int_equal(rc, cases[c].want);
        assert_null(v);
        assert_true(err[0] != 0);
        free(x.p);
    }
    /* truncated header and truncated data */
    write_file(p, b.p, 100);
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_ETRUNC);
    write_file(p, b.p, b.n - 1);
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_ETRUNC);
    write_file(p, b.p, 0);
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_EFORMAT);
    /* max_bytes: 24 floats need 96 bytes */
    write_file(p, b.p, b.n);
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.max_bytes = 95;
    assert_int_equal(spsw_volume_read(&v, p, &o, err, sizeof err), SPSW_ERANGE);
    o.max_bytes = 96;
    assert_int_equal(spsw_volume_read(&v, p, &o, err, sizeof err), 0);
    spsw_volume_destroy(v);
    /* a .nii with the pair magic */
    n.pair = 1;
    make_int16_nii(&b, &n);
    write_file(p, b.p, b.n);
    assert_int_equal(spsw_volume_read(&v, p, NULL, err, sizeof err), SPSW_EFORMAT);
    /* huge dims in a gzip file: bounded by what the compressed bytes can expand to */
    nii_t m = nii_int16();
    m.dim[1] = m.dim[2] = m.dim[3] = 30000;
    make_int16_nii(&b, &m);
    buf_t z = {0};
    gzip_stored(&z, b.p, b.n);
    write_file(tpath("h.nii.gz"), z.p, z.n);
    int rc = spsw_volume_read(&v, tpath("h.nii.gz"), NULL, err, sizeof err);
    assert_true(rc == SPSW_ETRUNC || rc == SPSW_EUNSUPPORTED);
    free(z.p);
    free(b.p);
}

/* ---------------------------------------------------------------- .vti */
static const char *vti_head(int big, int u64, int zlib)
{
    static char s[400];
    snprintf(s, sizeof s,
             "<?xml version=\"1.0\"?>\n<!-- written by test_io -->\n"
             "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"%s\" header_type=\"%s\"%s>\n",
             big ? "BigEndian" : "LittleEndian", u64 ? "UInt64" : "UInt32",
             zlib ? " compressor=\"vtkZLibDataCompressor\"" : "");
    return s;
}

/* header (+ compression header) + data, as VTK lays out a binary array */
static void vti_block(buf_t *o, const void *data, size_t n, int big, int u64, int zlib, int nblocks)
{
    unsigned char h[8];
    size_t hs = u64 ? 8 : 4;
    if (!zlib) {
        if (u64) p64(h, 0, (int64_t)n, big); else p32(h, 0, (int32_t)n, big);
        bput(o, h, hs);
        bput(o, data, n);
        return;
    }
    size_t bs = (n + nblocks - 1) / nblocks, last = n - bs * (nblocks - 1);
    buf_t c[8] = {{0}};
    for (int i = 0; i < nblocks; i++)
        zlib_stored(&c[i], (const unsigned char *)data + bs * i, i + 1 < nblocks ? bs : last);
    size_t vals[3 + 8] = {(size_t)nblocks, bs, last == bs ? 0 : last};
    for (int i = 0; i < nblocks; i++) vals[3 + i] = c[i].n;
    for (int i = 0; i < 3 + nblocks; i++) {
        if (u64) p64(h, 0, (int64_t)vals[i], big); else p32(h, 0, (int32_t)vals[i], big);
        bput(o, h, hs);
    }
    for (int i = 0; i < nblocks; i++) {
        bput(o, c[i].p, c[i].n);
        free(c[i].p);
    }
}

#define VX 5
#define VY 4
#define VZ 3
#define VN (VX * VY * VZ)

static float vval(int i) { return (float)(i * 1.5 - 7.25); }

static int read_vti(const char *name, const buf_t *b, const spsw_read_opts_t *o, spsw_volume_t **v,
                    spsw_read_info_t *info, char *err)
{
    const char *p = tpath(name);
    write_file(p, b->p, b->n);
    return spsw_volume_read_info(v, p, o, info, err, 256);
}

static void check_vti_values(spsw_volume_t *v, spsw_dtype_t want, double scale, double off)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    assert_int_equal(d.dtype, want);
    assert_int_equal(d.dims[0], VX);
    assert_int_equal(d.dims[1], VY);
    assert_int_equal(d.dims[2], VZ);
    for (int i = 0; i < VN; i++) {
        double x = want == SPSW_F32 ? ((const float *)d.data)[i]
                 : want == SPSW_F64 ? ((const double *)d.data)[i]
                 : want == SPSW_U16 ? ((const uint16_t *)d.data)[i] : ((const uint8_t *)d.data)[i];
        double e = want == SPSW_F32 || want == SPSW_F64 ? (double)(float)(vval(i) * scale + off)
                                                        : (double)(i * 3 + 1);
        if (x != e) print_message("voxel %d: %g, want %g\n", i, x, e);
        assert_true(x == e);
    }
}

static void vti_image_open(buf_t *b, const char *piece_ext, const char *extra_arrays)
{
    bstr(b, "<ImageData WholeExtent=\"0 4 0 3 0 2\" Origin=\"1 2 3\" Spacing=\"0.5 1 2\" "
            "Direction=\"0 -1 0 1 0 0 0 0 1\">\n");
    char s[200];
    snprintf(s, sizeof s, "<Piece Extent=\"%s\">\n<PointData Scalars=\"density\">\n", piece_ext);
    bstr(b, s);
    if (extra_arrays) bstr(b, extra_arrays);
}

static void test_vti_ascii(void **state)
{
    (void)state;
    buf_t b = {0};
    bstr(&b, vti_head(0, 0, 0));
    vti_image_open(&b, "0 4 0 3 0 2",
                   "<DataArray type=\"Float32\" Name=\"other\" format=\"ascii\">1 2 3</DataArray>\n");
    bstr(&b, "<DataArray type=\"Float32\" Name=\"density\" format=\"ascii\" RangeMin=\"0\">\n");
    for (int i = 0; i < VN; i++) {
        char s[32];
        snprintf(s, sizeof s, "%.9g%s", (double)vval(i), i % 7 == 6 ? "\n" : " ");
        bstr(&b, s);
    }
    bstr(&b, "\n</DataArray>\n</PointData>\n<CellData></CellData>\n</Piece>\n</ImageData>\n</VTKFile>\n");
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    assert_int_equal(read_vti("a.vti", &b, NULL, &v, &info, err), 0);
    check_vti_values(v, SPSW_F32, 1, 0);
    assert_string_equal(info.format, "vti");
    assert_string_equal(info.array, "density"); /* the active Scalars, not the first */
    assert_true(info.spacing[0] == 0.5 && info.spacing[2] == 2 && info.origin[1] == 2);
    assert_true(info.axes[0][1] == 1 && info.axes[1][0] == -1); /* Direction's columns */
    spsw_volume_destroy(v);
    /* a named array that does not exist; a named array that does but is short */
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.array = "nope";
    assert_int_equal(read_vti("a.vti", &b, &o, &v, &info, err), SPSW_EINVAL);
    assert_non_null(strstr(err, "nope"));
    o.array = "other";
    assert_int_equal(read_vti("a.vti", &b, &o, &v, &info, err), SPSW_ETRUNC);
    free(b.p);
}

static void test_vti_binary_inline(void **state)
{
    (void)state;
    int16_t s[VN];
    for (int i = 0; i < VN; i++) s[i] = (int16_t)(i * 3 + 1);
    for (int zl = 0; zl < 2; zl++)
        for (int big = 0; big < 2; big++) {
            int16_t w[VN];
            for (int i = 0; i < VN; i++) p16((unsigned char *)&w[i], 0, s[i], big);
            buf_t b = {0}, blk = {0};
            bstr(&b, vti_head(big, 0, zl));
            vti_image_open(&b, "0 4 0 3 0 2", NULL);
            bstr(&b, "<DataArray type=\"Int16\" Name=\"density\" format=\"binary\">\n  ");
            if (!zl) {
                vti_block(&blk, w, sizeof w, big, 0, 0, 1);
                base64(&b, blk.p, blk.n); /* header and data in one base64 run */
            } else {
                vti_block(&blk, w, sizeof w, big, 0, 1, 2);
                size_t hl = 4 * 5;        /* header and data encoded separately, as VTK does */
                base64(&b, blk.p, hl);
                base64(&b, blk.p + hl, blk.n - hl);
            }
            bstr(&b, "\n</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n");
            spsw_volume_t *v = NULL;
            spsw_read_info_t info;
            char err[256];
            int rc = read_vti("b.vti", &b, NULL, &v, &info, err);
            if (zl && rc == SPSW_EUNSUPPORTED) {
                print_message("built without zlib: %s\n", err);
            } else {
                if (rc) print_message("%s\n", err);
                assert_int_equal(rc, 0);
                assert_int_equal(info.file_type, SPSW_FT_I16);
                spsw_volume_desc_t d;
                spsw_volume_get_desc(v, &d);
                assert_int_equal(d.dtype, SPSW_I16); /* kept: a native dtype */
                for (int i = 0; i < VN; i++) assert_true(((const int16_t *)d.data)[i] == s[i]);
                spsw_volume_destroy(v);
                /* corrupt base64 */
                char *q = strstr((char *)b.p, "binary\">\n  ") + 14;
                *q = '!';
                assert_int_equal(read_vti("b.vti", &b, NULL, &v, &info, err), SPSW_EFORMAT);
            }
            free(b.p);
            free(blk.p);
        }
}

static void build_appended(buf_t *b, const char *type, const void *data, size_t n, int big, int u64,
                           int zl, int b64, int nblocks)
{
    buf_t blk = {0};
    bstr(b, vti_head(big, u64, zl));
    vti_image_open(b, "0 4 0 3 0 2", NULL);
    char s[200];
    snprintf(s, sizeof s, "<DataArray type=\"%s\" Name=\"density\" format=\"appended\" offset=\"0\"/>\n",
             type);
    bstr(b, s);
    bstr(b, "</PointData>\n</Piece>\n</ImageData>\n");
    bstr(b, b64 ? "<AppendedData encoding=\"base64\">\n   _" : "<AppendedData encoding=\"raw\">\n   _");
    vti_block(&blk, data, n, big, u64, zl, nblocks);
    if (b64) base64(b, blk.p, blk.n);
    else bput(b, blk.p, blk.n);
    bstr(b, "\n</AppendedData>\n</VTKFile>\n");
    free(blk.p);
}

static void test_vti_appended(void **state)
{
    (void)state;
    uint16_t u[VN];
    double f[VN];
    for (int i = 0; i < VN; i++) u[i] = (uint16_t)(i * 3 + 1);
    for (int i = 0; i < VN; i++) f[i] = vval(i);
    for (int zl = 0; zl < 2; zl++)
        for (int b64 = 0; b64 < 2; b64++)
            for (int u64 = 0; u64 < 2; u64++) {
                buf_t b = {0};
                spsw_volume_t *v = NULL;
                spsw_read_info_t info;
                char err[256];
                build_appended(&b, "UInt16", u, sizeof u, 0, u64, zl, b64, 3);
                int rc = read_vti("c.vti", &b, NULL, &v, &info, err);
                if (zl && rc == SPSW_EUNSUPPORTED) {
                    free(b.p);
                    continue;
                }
                if (rc) print_message("zl %d b64 %d u64 %d: %s\n", zl, b64, u64, err);
                assert_int_equal(rc, 0);
                check_vti_values(v, SPSW_U16, 0, 0);
                spsw_volume_destroy(v);
                /* truncated: cut the appended data in the middle */
                buf_t t = {0};
                bput(&t, b.p, b.n - 60);
                rc = read_vti("c.vti", &t, NULL, &v, &info, err);
                assert_true(rc == SPSW_ETRUNC || rc == SPSW_EFORMAT);
                assert_null(v);
                free(t.p);
                free(b.p);
                /* Float64, big endian */
                double be[VN];
                for (int i = 0; i < VN; i++) pf64((unsigned char *)&be[i], 0, f[i], 1);
                b = (buf_t){0};
                build_appended(&b, "Float64", be, sizeof be, 1, u64, zl, b64, 1);
                rc = read_vti("d.vti", &b, NULL, &v, &info, err);
                if (rc) print_message("f64 zl %d b64 %d u64 %d: %s\n", zl, b64, u64, err);
                assert_int_equal(rc, 0);
                check_vti_values(v, SPSW_F64, 1, 0);
                assert_int_equal(info.file_type, SPSW_FT_F64);
                spsw_volume_destroy(v);
                free(b.p);
            }
}

static void test_vti_pieces_and_hostile(void **state)
{
    (void)state;
    /* two pieces (z 0..1 and 1..2, sharing the plane z = 1) fill the whole extent */
    buf_t b = {0};
    bstr(&b, vti_head(0, 0, 0));
    bstr(&b, "<ImageData WholeExtent=\"0 4 0 3 0 2\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n");
    for (int pc = 0; pc < 2; pc++) {
        bstr(&b, pc ? "<Piece Extent=\"0 4 0 3 1 2\"><PointData>\n"
                    : "<Piece Extent=\"0 4 0 3 0 1\"><PointData>\n");
        bstr(&b, "<DataArray type=\"UInt8\" Name=\"m\" format=\"ascii\">");
        for (int i = pc * VX * VY; i < pc * VX * VY + 2 * VX * VY; i++) {
            char s[16];
            snprintf(s, sizeof s, "%d ", i * 3 + 1);
            bstr(&b, s);
        }
        bstr(&b, "</DataArray></PointData></Piece>\n");
    }
    bstr(&b, "</ImageData></VTKFile>\n");
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    assert_int_equal(read_vti("e.vti", &b, NULL, &v, &info, err), 0);
    check_vti_values(v, SPSW_U8, 0, 0);
    spsw_volume_destroy(v);
    free(b.p);

    const char *bad[] = {
        /* huge extent, tiny file */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 60000 0 60000 0 60000\">"
        "<Piece Extent=\"0 60000 0 60000 0 60000\"><PointData><DataArray type=\"Float32\" Name=\"a\" "
        "format=\"ascii\">1 2 3</DataArray></PointData></Piece></ImageData></VTKFile>",
        /* not ImageData */
        "<VTKFile type=\"UnstructuredGrid\"></VTKFile>",
        /* no VTKFile */
        "<html></html>",
        /* unterminated tag */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"",
        /* three components */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 1\">"
        "<PointData><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">1</DataArray>"
        "</PointData></Piece></ImageData></VTKFile>",
        /* unknown type */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 1\">"
        "<PointData><DataArray type=\"Bit\" format=\"ascii\">1</DataArray></PointData></Piece></ImageData></VTKFile>",
        /* appended offset beyond the data */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 1\">"
        "<PointData><DataArray type=\"UInt8\" format=\"appended\" offset=\"99999\"/></PointData></Piece>"
        "</ImageData><AppendedData encoding=\"raw\">_abcd</AppendedData></VTKFile>",
        /* block header announcing more than the file holds */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 1\">"
        "<PointData><DataArray type=\"UInt8\" format=\"binary\">/////w==</DataArray></PointData></Piece>"
        "</ImageData></VTKFile>",
        /* piece outside the whole extent */
        "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 2\">"
        "<PointData><DataArray type=\"UInt8\" format=\"ascii\">1 2 3 4 5 6 7 8 9 10 11 12</DataArray>"
        "</PointData></Piece><Piece Extent=\"0 1 0 1 0 1\"></Piece></ImageData></VTKFile>",
        /* a compressed array announcing 2^32-1 blocks */
        "<VTKFile type=\"ImageData\" compressor=\"vtkZLibDataCompressor\"><ImageData WholeExtent=\"0 1 0 1 0 1\">"
        "<Piece Extent=\"0 1 0 1 0 1\"><PointData><DataArray type=\"UInt8\" format=\"binary\">"
        "/////wgAAAAIAAAA</DataArray></PointData></Piece></ImageData></VTKFile>",
        "",
    };
    const int want[] = {SPSW_ETRUNC, SPSW_EUNSUPPORTED, SPSW_EFORMAT, SPSW_EFORMAT, SPSW_EUNSUPPORTED,
                        SPSW_EUNSUPPORTED, SPSW_ETRUNC, SPSW_EFORMAT, SPSW_EFORMAT, SPSW_ETRUNC,
                        SPSW_EFORMAT};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        buf_t x = {0};
        bstr(&x, bad[i]);
        int rc = read_vti("bad.vti", &x, NULL, &v, &info, err);
        if (i == 9 && rc == SPSW_EUNSUPPORTED) rc = SPSW_ETRUNC; /* no zlib */
        if (rc != want[i]) print_message("case %zu: %d %s\n", i, rc, err);
        assert_int_equal(rc, want[i]);
        assert_null(v);
        assert_true(err[0]);
        free(x.p);
    }
    assert_int_equal(spsw_volume_read(&v, tpath("missing.vti"), NULL, err, sizeof err), SPSW_EIO);
    assert_non_null(strstr(err, "not found"));
}

/* Every prefix of a valid file fails cleanly (or, for the full file, reads). */
static void test_truncation_sweep(void **state)
{
    (void)state;
    nii_t n = nii_int16();
    buf_t a = {0}, c = {0};
    make_int16_nii(&a, &n);
    uint16_t u[VN];
    for (int i = 0; i < VN; i++) u[i] = (uint16_t)(i * 3 + 1);
    build_appended(&c, "UInt16", u, sizeof u, 0, 0, 1, 0, 2);
    const buf_t *files[2] = {&a, &c};
    const char *names[2] = {"t.nii", "t.vti"};
    for (int k = 0; k < 2; k++)
        for (size_t len = 0; len <= files[k]->n; len++) {
            buf_t x = {0};
            if (len) bput(&x, files[k]->p, len);
            else x.p = calloc(1, 1);
            spsw_volume_t *v = NULL;
            char err[256];
            write_file(tpath(names[k]), x.p, len);
            int rc = spsw_volume_read(&v, tpath(names[k]), NULL, err, sizeof err);
            if (len == files[k]->n) assert_true(rc == 0 || rc == SPSW_EUNSUPPORTED);
            else if (rc == 0) { /* only the XML tail after the data may be missing */
                assert_int_equal(k, 1);
                assert_true(len > files[k]->n - 40);
            } else {
                assert_true(rc == SPSW_ETRUNC || rc == SPSW_EFORMAT || rc == SPSW_EUNSUPPORTED);
                assert_null(v);
            }
            spsw_volume_destroy(v);
            free(x.p);
        }
    free(a.p);
    free(c.p);
}

/* The older readers bound their headers the same way. */
static void test_nrrd_den_raw_bounded(void **state)
{
    (void)state;
    spsw_volume_t *v = NULL;
    char err[256];
    const char *nrrd[2] = {"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 60000 60000 60000\n"
                           "encoding: raw\n\nabc",
                           "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 60000 60000 60000\n"
                           "encoding: gzip\n\nabc"};
    for (int i = 0; i < 2; i++) {
        write_file(tpath("h.nrrd"), nrrd[i], strlen(nrrd[i]));
        int rc = spsw_volume_read(&v, tpath("h.nrrd"), NULL, err, sizeof err);
        assert_true(rc == SPSW_ETRUNC || (i == 1 && rc == SPSW_EUNSUPPORTED));
        assert_null(v);
    }
    /* .den: 1000^3 voxels announced by a 62-byte file */
    unsigned char den[62];
    memset(den, 0, sizeof den);
    den[0] = 1;
    for (int i = 0; i < 3; i++) p16(den, 2 + 2 * (24 + i), 1000, 0);
    p32(den, 58, 1000000000, 0);
    write_file(tpath("h.den"), den, sizeof den);
    assert_int_equal(spsw_volume_read(&v, tpath("h.den"), NULL, err, sizeof err), SPSW_ETRUNC);
    /* raw: dims beyond the file */
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.dims[0] = o.dims[1] = o.dims[2] = 60000;
    o.dtype = SPSW_F32;
    write_file(tpath("h.bin"), den, sizeof den);
    assert_int_equal(spsw_volume_read(&v, tpath("h.bin"), &o, err, sizeof err), SPSW_ETRUNC);
    assert_non_null(strstr(err, "can hold at most 62"));
    assert_null(v);
}

static int setup(void **state)
{
    (void)state;
    const char *t = getenv("TMPDIR");
    snprintf(tmpdir, sizeof tmpdir, "%s/spsw-test-io-XXXXXX", t && *t ? t : "/tmp");
    return mkdtemp(tmpdir) ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    return system(cmd) == 0 ? 0 : -1;
}

/* spsw_volume_read_alloc: the volume (object and data) in the allocator's
 * memory, the same voxels as spsw_volume_read, all of it given back. */
typedef struct { long allocs, frees; size_t bytes; } io_counts_t;
static void *io_alloc(void *o, size_t n) { io_counts_t *c = o; c->allocs++; c->bytes += n; return malloc(n); }
static void io_free(void *o, void *p) { if (p) ((io_counts_t *)o)->frees++; free(p); }

static void test_read_alloc(void **state)
{
    (void)state;
    const char *path = td_brain_path();
    if (!path) SPSW_TEST_SKIP("brainsmall.den not found");
    spsw_volume_t *a = NULL, *b = NULL;
    char err[256];
    assert_int_equal(spsw_volume_read(&a, path, NULL, err, sizeof err), 0);
    io_counts_t c = {0, 0, 0};
    spsw_allocator_t al = {io_alloc, io_free, &c};
    spsw_read_info_t info;
    assert_int_equal(spsw_volume_read_alloc(&b, path, NULL, &al, &info, err, sizeof err), 0);
    assert_string_equal(info.format, "den");
    spsw_volume_desc_t da, db;
    spsw_volume_get_desc(a, &da);
    spsw_volume_get_desc(b, &db);
    assert_memory_equal(da.dims, db.dims, sizeof da.dims);
    const size_t n = (size_t)da.dims[0] * da.dims[1] * da.dims[2];
    assert_true(c.bytes >= n); /* the voxels live in the allocator's memory */
    assert_memory_equal(da.data, db.data, n);
    spsw_volume_destroy(b);
    assert_int_equal(c.frees, c.allocs);
    /* a missing file: the same error, nothing allocated */
    c.allocs = c.frees = 0;
    assert_int_equal(spsw_volume_read_alloc(&b, "/nonexistent/x.den", NULL, &al, NULL, err, sizeof err), SPSW_EIO);
    assert_null(b);
    assert_int_equal(c.allocs, 0);
    spsw_volume_destroy(a);
}

/* Every native file type is kept as it is, in NIfTI (both byte orders,
 * with the identity scaling 1/0 too), NRRD and raw; a scaled one still
 * becomes f32; NIfTI's 64-bit integers become f32 (NRRD refuses them). */
typedef struct { int nifti; const char *nrrd; spsw_dtype_t dt; spsw_file_type_t ft; int bits; } native_t;
static const native_t NATIVE[] = {
    {2, "uchar", SPSW_U8, SPSW_FT_U8, 8},       {256, "signed char", SPSW_I8, SPSW_FT_I8, 8},
    {512, "ushort", SPSW_U16, SPSW_FT_U16, 16}, {4, "short", SPSW_I16, SPSW_FT_I16, 16},
    {768, "uint", SPSW_U32, SPSW_FT_U32, 32},   {8, "int", SPSW_I32, SPSW_FT_I32, 32},
    {16, "float", SPSW_F32, SPSW_FT_F32, 32},   {64, "double", SPSW_F64, SPSW_FT_F64, 64},
};

/* Value i of the test pattern in file type ft, as the double it is. */
static double native_val(spsw_file_type_t ft, int i)
{
    switch (ft) {
    case SPSW_FT_U8: return (i * 11) % 256;
    case SPSW_FT_I8: return (i * 11) % 256 - 128;
    case SPSW_FT_U16: return i * 2711;
    case SPSW_FT_I16: return i * 1373 - 32000;
    case SPSW_FT_U32: return 4000000000.0 - i * 123456789.0;
    case SPSW_FT_I32: return i * 98765431.0 - 2000000000.0;
    case SPSW_FT_F32: return (double)(float)(i * 0.37 - 4.1);
    default: return i * 0.1 - 1e-300 * i; /* not a float */
    }
}

static void put_native(unsigned char *p, spsw_file_type_t ft, double x, int big)
{
    switch (ft) {
    case SPSW_FT_U8: { uint8_t v = (uint8_t)x; put(p, 0, &v, 1, big); break; }
    case SPSW_FT_I8: { int8_t v = (int8_t)x; put(p, 0, &v, 1, big); break; }
    case SPSW_FT_U16: { uint16_t v = (uint16_t)x; put(p, 0, &v, 2, big); break; }
    case SPSW_FT_I16: { int16_t v = (int16_t)x; put(p, 0, &v, 2, big); break; }
    case SPSW_FT_U32: { uint32_t v = (uint32_t)x; put(p, 0, &v, 4, big); break; }
    case SPSW_FT_I32: { int32_t v = (int32_t)x; put(p, 0, &v, 4, big); break; }
    case SPSW_FT_F32: { float v = (float)x; put(p, 0, &v, 4, big); break; }
    default: put(p, 0, &x, 8, big); break;
    }
}

static double native_at(const spsw_volume_desc_t *d, int i)
{
    const unsigned char *p = (const unsigned char *)d->data + (size_t)i * spsw_dtype_size(d->dtype);
    switch (d->dtype) {
    case SPSW_U8: return *p;
    case SPSW_I8: return (int8_t)*p;
    case SPSW_U16: { uint16_t v; memcpy(&v, p, 2); return v; }
    case SPSW_I16: { int16_t v; memcpy(&v, p, 2); return v; }
    case SPSW_U32: { uint32_t v; memcpy(&v, p, 4); return v; }
    case SPSW_I32: { int32_t v; memcpy(&v, p, 4); return v; }
    case SPSW_F32: { float v; memcpy(&v, p, 4); return v; }
    default: { double v; memcpy(&v, p, 8); return v; }
    }
}

static void check_native(spsw_volume_t *v, const native_t *t, const char *what)
{
    spsw_volume_desc_t d;
    assert_int_equal(spsw_volume_get_desc(v, &d), 0);
    if (d.dtype != t->dt) fail_msg("%s %s: dtype %d, want %d", what, spsw_file_type_name(t->ft), d.dtype, t->dt);
    assert_int_equal(d.dims[0] * d.dims[1] * d.dims[2], 24);
    for (int i = 0; i < 24; i++)
        if (native_at(&d, i) != native_val(t->ft, i))
            fail_msg("%s %s voxel %d: %.17g, want %.17g", what, spsw_file_type_name(t->ft), i, native_at(&d, i),
                     native_val(t->ft, i));
}

static void test_native_types_kept(void **state)
{
    (void)state;
    for (size_t k = 0; k < sizeof NATIVE / sizeof NATIVE[0]; k++) {
        const native_t *t = &NATIVE[k];
        const size_t e = (size_t)t->bits / 8;
        for (int big = 0; big < 2; big++) {
            /* NIfTI-1, unscaled (slope 0) and with the identity scaling (1, 0) */
            for (int ident = 0; ident < 2; ident++) {
                nii_t n = nii_int16();
                n.big = big;
                n.datatype = t->nifti;
                n.bitpix = t->bits;
                n.slope = ident ? 1 : 0;
                n.inter = 0;
                unsigned char h[544], vb[8];
                buf_t b = {0};
                bput(&b, h, nii_header(&n, h));
                for (int i = 0; i < 24; i++) {
                    put_native(vb, t->ft, native_val(t->ft, i), big);
                    bput(&b, vb, e);
                }
                const char *p = tpath("native.nii");
                write_file(p, b.p, b.n);
                free(b.p);
                spsw_volume_t *v = NULL;
                spsw_read_info_t info;
                char err[256];
                int rc = spsw_volume_read_info(&v, p, NULL, &info, err, sizeof err);
                if (rc) fail_msg("%s: %s", spsw_file_type_name(t->ft), err);
                check_native(v, t, "nifti");
                assert_int_equal(info.file_type, t->ft);
                assert_int_equal(info.dtype, t->dt);
                assert_false(info.scaled);
                spsw_volume_destroy(v);
            }
            /* NRRD, attached header */
            {
                char hdr[256];
                snprintf(hdr, sizeof hdr, "NRRD0004\ntype: %s\ndimension: 3\nsizes: 4 3 2\nendian: %s\nencoding: raw\n\n",
                         t->nrrd, big ? "big" : "little");
                buf_t b = {0};
                bstr(&b, hdr);
                unsigned char vb[8];
                for (int i = 0; i < 24; i++) {
                    put_native(vb, t->ft, native_val(t->ft, i), big);
                    bput(&b, vb, e);
                }
                const char *p = tpath("native.nrrd");
                write_file(p, b.p, b.n);
                free(b.p);
                spsw_volume_t *v = NULL;
                char err[256];
                int rc = spsw_volume_read(&v, p, NULL, err, sizeof err);
                if (rc) fail_msg("%s: %s", t->nrrd, err);
                check_native(v, t, "nrrd");
                spsw_volume_destroy(v);
            }
            /* raw with the dtype in the options */
            {
                buf_t b = {0};
                unsigned char vb[8];
                for (int i = 0; i < 24; i++) {
                    put_native(vb, t->ft, native_val(t->ft, i), big);
                    bput(&b, vb, e);
                }
                const char *p = tpath("native.raw");
                write_file(p, b.p, b.n);
                free(b.p);
                spsw_read_opts_t o;
                memset(&o, 0, sizeof o);
                o.dims[0] = 4; o.dims[1] = 3; o.dims[2] = 2;
                o.dtype = t->dt;
                o.big_endian = big;
                spsw_volume_t *v = NULL;
                spsw_read_info_t info;
                char err[256];
                int rc = spsw_volume_read_info(&v, p, &o, &info, err, sizeof err);
                if (rc) fail_msg("raw %s: %s", spsw_file_type_name(t->ft), err);
                check_native(v, t, "raw");
                assert_int_equal(info.file_type, t->ft);
                spsw_volume_destroy(v);
            }
        }
    }
    /* a scaled int32 NIfTI becomes f32 (slope applied in double, rounded once) */
    nii_t n = nii_int16();
    n.datatype = 8;
    n.bitpix = 32;
    n.slope = 0.25;
    n.inter = 3;
    unsigned char h[544], vb[8];
    buf_t b = {0};
    bput(&b, h, nii_header(&n, h));
    for (int i = 0; i < 24; i++) {
        put_native(vb, SPSW_FT_I32, native_val(SPSW_FT_I32, i), 0);
        bput(&b, vb, 4);
    }
    const char *p = tpath("scaled32.nii");
    write_file(p, b.p, b.n);
    free(b.p);
    spsw_volume_t *v = NULL;
    spsw_read_info_t info;
    char err[256];
    assert_int_equal(spsw_volume_read_info(&v, p, NULL, &info, err, sizeof err), 0);
    assert_int_equal(info.dtype, SPSW_F32);
    assert_true(info.scaled);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    for (int i = 0; i < 24; i++)
        assert_true(((const float *)d.data)[i] == (float)(native_val(SPSW_FT_I32, i) * 0.25 + 3));
    spsw_volume_destroy(v);
    /* int64 is no native dtype: f32 from NIfTI, refused by NRRD */
    n = nii_int16();
    n.datatype = 1024;
    n.bitpix = 64;
    n.slope = 0;
    b = (buf_t){0};
    bput(&b, h, nii_header(&n, h));
    for (int i = 0; i < 24; i++) {
        int64_t q = (int64_t)i * 3 - 40;
        put(vb, 0, &q, 8, 0);
        bput(&b, vb, 8);
    }
    write_file(tpath("i64.nii"), b.p, b.n);
    free(b.p);
    assert_int_equal(spsw_volume_read_info(&v, tpath("i64.nii"), NULL, &info, err, sizeof err), 0);
    assert_int_equal(info.dtype, SPSW_F32);
    assert_int_equal(info.file_type, SPSW_FT_I64);
    spsw_volume_get_desc(v, &d);
    for (int i = 0; i < 24; i++) assert_true(((const float *)d.data)[i] == (float)(i * 3 - 40));
    spsw_volume_destroy(v);
    const char *hdr = "NRRD0004\ntype: int64\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n\n";
    write_file(tpath("i64.nrrd"), hdr, strlen(hdr));
    assert_int_equal(spsw_volume_read(&v, tpath("i64.nrrd"), NULL, err, sizeof err), SPSW_EUNSUPPORTED);
    assert_non_null(strstr(err, "int64"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_nifti1_int16_scaled_qform),
        cmocka_unit_test(test_nifti1_gz),
        cmocka_unit_test(test_nifti2_f64_sform),
        cmocka_unit_test(test_nifti_pair_u8_u16),
        cmocka_unit_test(test_nifti_hostile),
        cmocka_unit_test(test_vti_ascii),
        cmocka_unit_test(test_vti_binary_inline),
        cmocka_unit_test(test_vti_appended),
        cmocka_unit_test(test_vti_pieces_and_hostile),
        cmocka_unit_test(test_truncation_sweep),
        cmocka_unit_test(test_nrrd_den_raw_bounded),
        cmocka_unit_test(test_read_alloc),
        cmocka_unit_test(test_native_types_kept),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
