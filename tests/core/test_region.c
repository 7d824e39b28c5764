/* Region reading (spsw_volume_read_region, _into, spsw_volume_read_header): for
 * every format, every region read equals the same region cut out of the
 * full read (edges, single slices, rows, columns, the whole volume, random
 * boxes); truncated files, hostile headers and regions outside the volume
 * refused; opts->max_bytes bounds the region, not the volume.  Files are
 * written here byte by byte (gzip with stored deflate blocks). */
#include "testutil.h"
#include "io_internal.h" /* spsw__region_group_bytes */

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

typedef struct { unsigned char *p; size_t n, cap; } buf_t;

static void bput(buf_t *b, const void *d, size_t n)
{
    if (b->n + n + 1 > b->cap) {
        b->cap = (b->n + n) * 2 + 64;
        b->p = realloc(b->p, b->cap);
        assert_non_null(b->p);
    }
    memcpy(b->p + b->n, d, n);
    b->n += n;
    b->p[b->n] = 0;
}
static void bstr(buf_t *b, const char *s) { bput(b, s, strlen(s)); }

static void write_buf(const char *path, const buf_t *b, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(b->p, 1, n, f), n);
    fclose(f);
}

static uint32_t crc32_of(const unsigned char *d, size_t n)
{
    uint32_t c = 0xffffffffu;
    for (size_t i = 0; i < n; i++) {
        c ^= d[i];
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return ~c;
}

/* gzip member of stored deflate blocks (block size bs <= 65535). */
static void gzip_stored(buf_t *o, const unsigned char *d, size_t n, size_t bs)
{
    static const unsigned char h[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3};
    bput(o, h, 10);
    size_t pos = 0;
    do {
        size_t k = n - pos > bs ? bs : n - pos;
        unsigned char bh[5] = {(unsigned char)(pos + k == n), (unsigned char)k, (unsigned char)(k >> 8),
                               (unsigned char)~k, (unsigned char)(~k >> 8)};
        bput(o, bh, 5);
        bput(o, d + pos, k);
        pos += k;
    } while (pos < n);
    unsigned char t[8];
    uint32_t c = crc32_of(d, n), s = (uint32_t)n;
    for (int i = 0; i < 4; i++) {
        t[i] = (unsigned char)(c >> 8 * i);
        t[4 + i] = (unsigned char)(s >> 8 * i);
    }
    bput(o, t, 8);
}

static void put(unsigned char *h, size_t off, const void *v, size_t n, int big)
{
    const unsigned char *s = v;
    uint16_t one = 1;
    int host_big = *(unsigned char *)&one == 0;
    for (size_t i = 0; i < n; i++) h[off + i] = s[(big != host_big) ? n - 1 - i : i];
}

/* n scalars of size e: a pattern unique per byte position, in byte order big. */
static void pattern(buf_t *b, size_t n, int e, int big, int is_float)
{
    for (size_t i = 0; i < n; i++) {
        unsigned char v[8];
        if (is_float && e == 4) {
            float f = (float)((double)i * 0.37 - 11.0);
            put(v, 0, &f, 4, big);
        } else if (e == 2) {
            int16_t s = (int16_t)(i * 2654435761u >> 7);
            put(v, 0, &s, 2, big);
        } else {
            v[0] = (unsigned char)(i * 37u + 11u);
        }
        bput(b, v, (size_t)e);
    }
}

/* ---------------------------------------------------------------- compare */
/* The region read equals the region cut from the full read. */
static void check_region(const char *path, const spsw_read_opts_t *o, const spsw_volume_t *full,
                         const spsw_box_t *b)
{
    char err[512];
    spsw_volume_t *r = NULL;
    int rc = spsw_volume_read_region(&r, path, b, o, err, sizeof err);
    if (rc) fail_msg("%s [%d,%d)x[%d,%d)x[%d,%d): %s", path, b->lo[0], b->hi[0], b->lo[1], b->hi[1],
                     b->lo[2], b->hi[2], err);
    spsw_volume_desc_t df, dr;
    spsw_volume_get_desc(full, &df);
    spsw_volume_get_desc(r, &dr);
    assert_int_equal(dr.dtype, df.dtype);
    size_t n = spsw_dtype_size(df.dtype);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(dr.dims[i], b->hi[i] - b->lo[i]);
        assert_int_equal(dr.offset[i], b->lo[i]);
        assert_int_equal(dr.domain[i], df.dims[i]);
        assert_true(dr.spacing[i] == df.spacing[i]);
        n *= (size_t)dr.dims[i];
    }
    unsigned char *cut = malloc(n);
    assert_non_null(cut);
    assert_int_equal(spsw_volume_copy_region(full, b->lo, b->hi, cut, n), 0);
    assert_int_equal(memcmp(cut, dr.data, n), 0);
    /* the same into the caller's memory: exactly n bytes, nothing beyond */
    unsigned char *into = malloc(n + 16);
    assert_non_null(into);
    memset(into, 0xa5, n + 16);
    spsw_dtype_t dt = (spsw_dtype_t)0;
    rc = spsw_volume_read_region_into(path, b, o, into, n, &dt, err, sizeof err);
    if (rc) fail_msg("%s: into: %s", path, err);
    assert_int_equal(dt, df.dtype);
    assert_int_equal(memcmp(cut, into, n), 0);
    for (size_t i = n; i < n + 16; i++) assert_int_equal(into[i], 0xa5);
    assert_int_equal(spsw_volume_read_region_into(path, b, o, into, n - 1, &dt, err, sizeof err), SPSW_ERANGE);
    assert_non_null(strstr(err, "do not fit"));
    free(into);
    free(cut);
    spsw_volume_destroy(r);
}

static uint32_t lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

/* Edges, slices, rows, columns, the whole volume and random boxes. */
static void check_all_regions(const char *path, const spsw_read_opts_t *o)
{
    char err[512];
    spsw_volume_t *full = NULL;
    spsw_read_info_t fi, hi;
    if (spsw_volume_read_info(&full, path, o, &fi, err, sizeof err)) fail_msg("%s: %s", path, err);
    if (spsw_volume_read_header(path, o, &hi, err, sizeof err)) fail_msg("%s: %s", path, err);
    assert_string_equal(hi.format, fi.format);
    assert_int_equal(hi.dtype, fi.dtype);
    assert_int_equal(hi.file_type, fi.file_type);
    assert_int_equal(hi.scaled, fi.scaled);
    assert_true(hi.scl_slope == fi.scl_slope && hi.scl_inter == fi.scl_inter);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(hi.dims[i], fi.dims[i]);
        assert_true(hi.spacing[i] == fi.spacing[i]);
    }
    const int *D = fi.dims;
    spsw_box_t fixed[] = {
        {{0, 0, 0}, {D[0], D[1], D[2]}},                     /* whole */
        {{0, 0, 0}, {1, 1, 1}},                              /* first voxel */
        {{D[0] - 1, D[1] - 1, D[2] - 1}, {D[0], D[1], D[2]}}, /* last voxel */
        {{0, 0, 0}, {D[0], D[1], 1}},                        /* first slice */
        {{0, 0, D[2] - 1}, {D[0], D[1], D[2]}},              /* last slice */
        {{0, 0, 1}, {D[0], D[1], D[2] - 1}},                 /* whole slices */
        {{0, 1, 0}, {D[0], D[1] - 1, D[2]}},                 /* whole rows */
        {{0, D[1] - 1, 0}, {D[0], D[1], D[2]}},              /* last row of each slice */
        {{D[0] - 1, 0, 0}, {D[0], D[1], D[2]}},              /* last column */
        {{1, 0, 0}, {2, D[1], D[2]}},                        /* one x */
        {{1, 1, 1}, {D[0] - 1, D[1] - 1, D[2] - 1}},         /* interior */
        {{0, 0, 0}, {D[0] - 1, D[1], D[2]}},                 /* short rows */
    };
    for (size_t k = 0; k < sizeof fixed / sizeof fixed[0]; k++) check_region(path, o, full, &fixed[k]);
    uint32_t s = 777;
    for (int k = 0; k < 40; k++) {
        spsw_box_t b;
        for (int i = 0; i < 3; i++) {
            int a = (int)(lcg(&s) % (uint32_t)D[i]), c = (int)(lcg(&s) % (uint32_t)D[i]);
            b.lo[i] = a < c ? a : c;
            b.hi[i] = (a < c ? c : a) + 1;
        }
        check_region(path, o, full, &b);
    }
    spsw_volume_destroy(full);
}

/* ---------------------------------------------------------------- files */
#define NX 7
#define NY 5
#define NZ 6
#define NV (NX * NY * NZ)

static void make_den(const char *p, size_t cut, uint32_t len)
{
    buf_t b = {0};
    unsigned char h[62];
    memset(h, 0, sizeof h);
    h[0] = 1;
    int d[3] = {NX, NY, NZ};
    for (int i = 0; i < 3; i++) put(h, 50 + 2 * (size_t)i, &(uint16_t){(uint16_t)d[i]}, 2, 0);
    put(h, 58, &len, 4, 0);
    bput(&b, h, sizeof h);
    pattern(&b, NV, 1, 0, 0);
    write_buf(p, &b, b.n - cut);
    free(b.p);
}

static void make_nii(buf_t *b, int datatype, int bitpix, float slope, float inter, int e, int big)
{
    unsigned char h[352];
    memset(h, 0, sizeof h);
    put(h, 0, &(int32_t){348}, 4, big);
    int16_t dim[8] = {3, NX, NY, NZ, 1, 1, 1, 1};
    for (int i = 0; i < 8; i++) put(h, 40 + 2 * (size_t)i, &dim[i], 2, big);
    put(h, 70, &(int16_t){(int16_t)datatype}, 2, big);
    put(h, 72, &(int16_t){(int16_t)bitpix}, 2, big);
    float pix[8] = {1, 0.5f, 0.75f, 2.0f, 1, 1, 1, 1};
    for (int i = 0; i < 8; i++) put(h, 76 + 4 * (size_t)i, &pix[i], 4, big);
    put(h, 108, &(float){352}, 4, big);
    put(h, 112, &slope, 4, big);
    put(h, 116, &inter, 4, big);
    memcpy(h + 344, "n+1", 4);
    bput(b, h, sizeof h);
    pattern(b, NV, e, big, datatype == 16);
}

/* Rows of a slice read a group at a time (io_region.c): groups of 1, 2
 * and 3 rows, so every region crosses group and slice boundaries; u8,
 * big-endian i16 (swapped in place) and f32 by preadv into place, scaled
 * NIfTI int16 (stored as f32) through the staging buffer. */
static void test_row_groups(void **state)
{
    (void)state;
    const size_t keep = spsw__region_group_bytes;
    buf_t b8 = {0}, b16 = {0}, b32 = {0};
    pattern(&b8, NV, 1, 0, 0);
    write_buf(tpath("g8.raw"), &b8, b8.n);
    pattern(&b16, NV, 2, 1, 0);
    write_buf(tpath("g16.raw"), &b16, b16.n);
    pattern(&b32, NV, 4, 0, 1);
    write_buf(tpath("g32.raw"), &b32, b32.n);
    buf_t bs = {0};
    make_nii(&bs, 4, 16, 2.0f, -3.0f, 2, 0);
    write_buf(tpath("gs.nii"), &bs, bs.n);
    for (size_t rows = 1; rows <= 3; rows++) {
        spsw_read_opts_t o;
        memset(&o, 0, sizeof o);
        o.dims[0] = NX; o.dims[1] = NY; o.dims[2] = NZ;
        o.dtype = SPSW_U8;
        spsw__region_group_bytes = rows * NX;
        check_all_regions(tpath("g8.raw"), &o);
        o.dtype = SPSW_I16;
        o.big_endian = 1;
        spsw__region_group_bytes = rows * NX * 2;
        check_all_regions(tpath("g16.raw"), &o);
        o.dtype = SPSW_F32;
        o.big_endian = 0;
        spsw__region_group_bytes = rows * NX * 4 + 3; /* not a multiple of a row */
        check_all_regions(tpath("g32.raw"), &o);
        spsw__region_group_bytes = rows * NX * 2; /* int16 scaled: f32, out of the staging buffer */
        check_all_regions(tpath("gs.nii"), NULL);
    }
    spsw__region_group_bytes = keep;
    free(b8.p);
    free(b16.p);
    free(b32.p);
    free(bs.p);
}

static void test_raw_den(void **state)
{
    (void)state;
    buf_t b = {0};
    bstr(&b, "0123456789abc"); /* 13 header bytes */
    pattern(&b, NV, 2, 1, 0);
    write_buf(tpath("r16.bin"), &b, b.n);
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.dims[0] = NX; o.dims[1] = NY; o.dims[2] = NZ;
    o.dtype = SPSW_I16;
    o.header_bytes = 13;
    o.big_endian = 1;
    o.spacing[0] = 1.5; o.spacing[1] = 1; o.spacing[2] = 2;
    check_all_regions(tpath("r16.bin"), &o);
    free(b.p);
    memset(&b, 0, sizeof b);
    pattern(&b, NV, 4, 0, 1);
    write_buf(tpath("r32.raw"), &b, b.n);
    memset(&o, 0, sizeof o);
    o.dims[0] = NX; o.dims[1] = NY; o.dims[2] = NZ;
    o.dtype = SPSW_F32;
    check_all_regions(tpath("r32.raw"), &o);
    /* truncated: refused from the header, before reading */
    write_buf(tpath("r32t.raw"), &b, b.n - 1);
    spsw_volume_t *v = NULL;
    char err[512];
    spsw_box_t one = {{0, 0, 0}, {1, 1, 1}};
    assert_int_equal(spsw_volume_read_region(&v, tpath("r32t.raw"), &one, &o, err, sizeof err), SPSW_ETRUNC);
    assert_null(v);
    free(b.p);
    make_den(tpath("v.den"), 0, NV);
    check_all_regions(tpath("v.den"), NULL);
    make_den(tpath("t.den"), 1, NV);
    assert_int_equal(spsw_volume_read_region(&v, tpath("t.den"), &one, NULL, err, sizeof err), SPSW_ETRUNC);
    make_den(tpath("bad.den"), 0, NV + 1);
    assert_int_equal(spsw_volume_read_region(&v, tpath("bad.den"), &one, NULL, err, sizeof err), SPSW_EFORMAT);
    assert_null(v);
}

static void test_nrrd(void **state)
{
    (void)state;
    char hdr[512];
    /* attached, big-endian int16, a line skip and a byte skip */
    buf_t b = {0};
    snprintf(hdr, sizeof hdr, "NRRD0004\ntype: short\ndimension: 3\nsizes: %d %d %d\nendian: big\n"
             "encoding: raw\nspacings: 0.5 1 2\nline skip: 2\nbyte skip: 3\n\nskip me\nand me\nxyz", NX, NY, NZ);
    bstr(&b, hdr);
    pattern(&b, NV, 2, 1, 0);
    write_buf(tpath("a.nrrd"), &b, b.n);
    check_all_regions(tpath("a.nrrd"), NULL);
    spsw_volume_t *v = NULL;
    char err[512];
    spsw_box_t last = {{NX - 1, NY - 1, NZ - 1}, {NX, NY, NZ}};
    write_buf(tpath("at.nrrd"), &b, b.n - 1);
    assert_int_equal(spsw_volume_read_region(&v, tpath("at.nrrd"), &last, NULL, err, sizeof err), SPSW_ETRUNC);
    free(b.p);
    /* detached float, line and byte skips in the data file */
    memset(&b, 0, sizeof b);
    bstr(&b, "line one\nline two\n12345");
    pattern(&b, NV, 4, 0, 1);
    write_buf(tpath("d.raw"), &b, b.n);
    free(b.p);
    memset(&b, 0, sizeof b);
    snprintf(hdr, sizeof hdr, "NRRD0004\ntype: float\ndimension: 3\nsizes: %d %d %d\nendian: little\n"
             "encoding: raw\ndata file: d.raw\nline skip: 2\nbyte skip: 5\n\n", NX, NY, NZ);
    bstr(&b, hdr);
    write_buf(tpath("d.nhdr"), &b, b.n);
    check_all_regions(tpath("d.nhdr"), NULL);
    free(b.p);
    /* gzip, attached, byte skip inside the inflated stream; small blocks */
    buf_t raw = {0};
    bstr(&raw, "abcd");
    pattern(&raw, NV, 2, 0, 0);
    memset(&b, 0, sizeof b);
    snprintf(hdr, sizeof hdr, "NRRD0004\ntype: ushort\ndimension: 3\nsizes: %d %d %d\nendian: little\n"
             "encoding: gzip\nbyte skip: 4\n\n", NX, NY, NZ);
    bstr(&b, hdr);
    gzip_stored(&b, raw.p, raw.n, 37);
    write_buf(tpath("g.nrrd"), &b, b.n);
    spsw_volume_t *full = NULL;
    if (spsw_volume_read(&full, tpath("g.nrrd"), NULL, err, sizeof err) == SPSW_EUNSUPPORTED) {
        /* built without zlib: the region reader says so too */
        assert_int_equal(spsw_volume_read_region(&v, tpath("g.nrrd"), &last, NULL, err, sizeof err),
                         SPSW_EUNSUPPORTED);
    } else {
        spsw_volume_destroy(full);
        check_all_regions(tpath("g.nrrd"), NULL);
        /* cut in the middle of the stream: the far end is refused, the start still reads */
        write_buf(tpath("gt.nrrd"), &b, b.n - 200);
        int rc = spsw_volume_read_region(&v, tpath("gt.nrrd"), &last, NULL, err, sizeof err);
        assert_true(rc == SPSW_ETRUNC || rc == SPSW_EFORMAT);
        assert_null(v);
    }
    free(b.p);
    free(raw.p);
    /* hostile: sizes far beyond the file */
    memset(&b, 0, sizeof b);
    bstr(&b, "NRRD0004\ntype: float\ndimension: 3\nsizes: 60000 60000 60000\nencoding: raw\n\n0123");
    write_buf(tpath("h.nrrd"), &b, b.n);
    spsw_box_t one = {{0, 0, 0}, {1, 1, 1}};
    assert_int_equal(spsw_volume_read_region(&v, tpath("h.nrrd"), &one, NULL, err, sizeof err), SPSW_ETRUNC);
    free(b.p);
    memset(&b, 0, sizeof b);
    bstr(&b, "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\nbyte skip: 999999\n\n0123");
    write_buf(tpath("h2.nrrd"), &b, b.n);
    assert_int_equal(spsw_volume_read_region(&v, tpath("h2.nrrd"), &one, NULL, err, sizeof err), SPSW_ETRUNC);
    free(b.p);
    memset(&b, 0, sizeof b);
    bstr(&b, "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: /dev/zero\n\n");
    write_buf(tpath("h3.nhdr"), &b, b.n);
    assert_int_equal(spsw_volume_read_region(&v, tpath("h3.nhdr"), &one, NULL, err, sizeof err), SPSW_EUNSUPPORTED);
    assert_null(v);
    free(b.p);
}

static void test_nifti(void **state)
{
    (void)state;
    buf_t b = {0};
    make_nii(&b, 4, 16, 2.0f, -3.0f, 2, 0); /* int16, scaled: f32 */
    write_buf(tpath("s.nii"), &b, b.n);
    check_all_regions(tpath("s.nii"), NULL);
    spsw_volume_t *v = NULL;
    char err[512];
    spsw_box_t one = {{0, 0, 0}, {1, 1, 1}};
    write_buf(tpath("st.nii"), &b, b.n - 2);
    assert_int_equal(spsw_volume_read_region(&v, tpath("st.nii"), &one, NULL, err, sizeof err), SPSW_ETRUNC);
    buf_t z = {0};
    gzip_stored(&z, b.p, b.n, 100);
    write_buf(tpath("s.nii.gz"), &z, z.n);
    spsw_volume_t *full = NULL;
    if (spsw_volume_read(&full, tpath("s.nii.gz"), NULL, err, sizeof err) == 0) {
        spsw_volume_destroy(full);
        check_all_regions(tpath("s.nii.gz"), NULL);
    }
    free(z.p);
    free(b.p);
    memset(&b, 0, sizeof b);
    make_nii(&b, 16, 32, 0.0f, 0.0f, 4, 1); /* big-endian float32, unscaled */
    write_buf(tpath("f.nii"), &b, b.n);
    check_all_regions(tpath("f.nii"), NULL);
    free(b.p);
    memset(&b, 0, sizeof b);
    make_nii(&b, 2, 8, 1.0f, 0.0f, 1, 0); /* uint8, slope 1: unscaled */
    write_buf(tpath("u.nii"), &b, b.n);
    check_all_regions(tpath("u.nii"), NULL);
    /* hostile: bitpix that does not match */
    put(b.p, 72, &(int16_t){16}, 2, 0);
    write_buf(tpath("hb.nii"), &b, b.n);
    assert_int_equal(spsw_volume_read_region(&v, tpath("hb.nii"), &one, NULL, err, sizeof err), SPSW_EFORMAT);
    assert_null(v);
    free(b.p);
}

/* .vti: one piece of raw appended data (UInt32 little-endian int16;
 * UInt64 big-endian float32 with an offset into the appended block and a
 * second array before it); a wrong block header refused. */
static void make_vti(const char *p, int big, int h64, int bad_len, size_t cut)
{
    buf_t b = {0};
    char hdr[1024];
    int e = big ? 4 : 2;
    size_t bytes = (size_t)NV * (size_t)e;
    size_t off = big ? 16 : 0; /* the float array after a 16-byte other one (u64 header + 8 bytes) */
    snprintf(hdr, sizeof hdr,
             "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"%s\" "
             "header_type=\"%s\">\n<ImageData WholeExtent=\"0 %d 0 %d 0 %d\" Origin=\"1 2 3\" "
             "Spacing=\"0.5 1 2\">\n<Piece Extent=\"0 %d 0 %d 0 %d\">\n<PointData Scalars=\"v\">\n"
             "%s<DataArray type=\"%s\" Name=\"v\" format=\"appended\" offset=\"%zu\"/>\n"
             "</PointData>\n</Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n_",
             big ? "BigEndian" : "LittleEndian", h64 ? "UInt64" : "UInt32", NX - 1, NY - 1, NZ - 1, NX - 1,
             NY - 1, NZ - 1, big ? "<DataArray type=\"UInt8\" Name=\"other\" format=\"appended\" offset=\"0\"/>\n" : "",
             big ? "Float32" : "Int16", off);
    bstr(&b, hdr);
    if (big) {
        unsigned char o8[16];
        memset(o8, 0, sizeof o8);
        put(o8, 0, &(uint64_t){8}, 8, big);
        bput(&b, o8, 16);
    }
    uint64_t len = bytes + (bad_len ? 1 : 0);
    unsigned char lh[8];
    if (h64) put(lh, 0, &len, 8, big);
    else put(lh, 0, &(uint32_t){(uint32_t)len}, 4, big);
    bput(&b, lh, h64 ? 8 : 4);
    pattern(&b, NV, e, big, big);
    bstr(&b, "\n</AppendedData>\n</VTKFile>\n");
    write_buf(p, &b, b.n - cut);
    free(b.p);
}

static void test_vti(void **state)
{
    (void)state;
    make_vti(tpath("a.vti"), 0, 0, 0, 0);
    check_all_regions(tpath("a.vti"), NULL);
    make_vti(tpath("b.vti"), 1, 1, 0, 0);
    check_all_regions(tpath("b.vti"), NULL);
    spsw_volume_t *v = NULL;
    char err[512];
    spsw_box_t one = {{0, 0, 0}, {1, 1, 1}};
    make_vti(tpath("bad.vti"), 0, 0, 1, 0);
    assert_int_equal(spsw_volume_read_region(&v, tpath("bad.vti"), &one, NULL, err, sizeof err), SPSW_EFORMAT);
    make_vti(tpath("cut.vti"), 0, 0, 0, 40); /* the tail and 10 bytes of data gone */
    assert_int_equal(spsw_volume_read_region(&v, tpath("cut.vti"), &one, NULL, err, sizeof err), SPSW_ETRUNC);
    assert_null(v);
}

static void test_bounds(void **state)
{
    (void)state;
    make_den(tpath("b.den"), 0, NV);
    spsw_volume_t *v = NULL;
    char err[512];
    spsw_box_t bad[] = {
        {{0, 0, 0}, {NX + 1, NY, NZ}}, {{-1, 0, 0}, {1, 1, 1}}, {{2, 0, 0}, {2, 1, 1}},
        {{0, 0, 3}, {1, 1, 2}},        {{0, 0, NZ}, {1, 1, NZ + 1}},
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        assert_int_equal(spsw_volume_read_region(&v, tpath("b.den"), &bad[k], NULL, err, sizeof err), SPSW_EINVAL);
        assert_null(v);
        unsigned char mem[NV];
        assert_int_equal(spsw_volume_read_region_into(tpath("b.den"), &bad[k], NULL, mem, sizeof mem, NULL, err,
                                                      sizeof err), SPSW_EINVAL);
        assert_non_null(strstr(err, "outside"));
    }
    assert_int_equal(spsw_volume_read_region(NULL, tpath("b.den"), &bad[0], NULL, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_volume_read_region(&v, tpath("b.den"), NULL, NULL, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_volume_read_region(&v, tpath("missing.den"), &bad[0], NULL, err, sizeof err), SPSW_EIO);
    spsw_box_t first = {{0, 0, 0}, {1, 1, 1}};
    assert_int_equal(spsw_volume_read_region_into(tpath("b.den"), &first, NULL, NULL, 1, NULL, err, sizeof err),
                     SPSW_EINVAL);
    /* max_bytes bounds the region: the whole volume is over it, a slice is not */
    spsw_read_opts_t o;
    memset(&o, 0, sizeof o);
    o.max_bytes = NX * NY;
    assert_int_equal(spsw_volume_read(&v, tpath("b.den"), &o, err, sizeof err), SPSW_ERANGE);
    spsw_box_t slice = {{0, 0, 2}, {NX, NY, 3}}, two = {{0, 0, 2}, {NX, NY, 4}};
    assert_int_equal(spsw_volume_read_region(&v, tpath("b.den"), &slice, &o, err, sizeof err), 0);
    spsw_volume_destroy(v);
    v = NULL;
    assert_int_equal(spsw_volume_read_region(&v, tpath("b.den"), &two, &o, err, sizeof err), SPSW_ERANGE);
    assert_null(v);
    assert_non_null(strstr(err, "max_bytes"));
    /* .vti with inline (base64) data: not supported, clearly */
    FILE *f = fopen(tpath("x.vti"), "wb");
    assert_non_null(f);
    fprintf(f, "<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece Extent=\"0 1 0 1 0 1\">"
            "<PointData><DataArray type=\"UInt8\" Name=\"a\" format=\"binary\">CAAAAAECAwQFBgcI</DataArray>"
            "</PointData></Piece></ImageData></VTKFile>");
    fclose(f);
    spsw_volume_t *full = NULL;
    assert_int_equal(spsw_volume_read(&full, tpath("x.vti"), NULL, err, sizeof err), 0); /* a valid file */
    spsw_volume_destroy(full);
    spsw_box_t two8 = {{0, 0, 0}, {2, 2, 1}};
    assert_int_equal(spsw_volume_read_region(&v, tpath("x.vti"), &two8, NULL, err, sizeof err), SPSW_EUNSUPPORTED);
    assert_non_null(strstr(err, "raw appended"));
    spsw_read_info_t info;
    assert_int_equal(spsw_volume_read_header(tpath("x.vti"), NULL, &info, err, sizeof err), SPSW_EUNSUPPORTED);
    assert_int_equal(spsw_volume_read_header(NULL, NULL, &info, err, sizeof err), SPSW_EINVAL);
}

static int setup(void **state)
{
    (void)state;
    const char *t = getenv("TMPDIR");
    snprintf(tmpdir, sizeof tmpdir, "%s/spsw-test-region-XXXXXX", t && *t ? t : "/tmp");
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
        cmocka_unit_test(test_raw_den),
        cmocka_unit_test(test_row_groups),
        cmocka_unit_test(test_nrrd),
        cmocka_unit_test(test_nifti),
        cmocka_unit_test(test_vti),
        cmocka_unit_test(test_bounds),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
