/* Region reading: the voxels of a box of a volume file, read by pread of
 * the contiguous x-runs the box covers (gzip streams: inflated
 * sequentially up to the box's last byte), and the header-only probe. */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>
#ifdef SPSW_HAVE_ZLIB
#include <zlib.h>
#endif

#include "internal.h"
#include "io_internal.h"

/* Scalars converted per step when the file type is not the stored dtype. */
#define CHUNK_ELEMS 65536u

/* Where the region's voxels are: spans of `span` contiguous scalars, one
 * per (y, z) row, per z slice when the box covers whole rows, or a single
 * span when it covers whole slices too.  Spans come in file order. */
typedef struct spans {
    size_t span, count;  /* scalars per span, number of spans */
    int mode;            /* 0 one span per row, 1 per slice, 2 one span */
    int nx, ny, nz;
} spans_t;

static void spans_init(spans_t *S, const spsw__layout_t *L, const spsw_box_t *b)
{
    S->nx = b->hi[0] - b->lo[0];
    S->ny = b->hi[1] - b->lo[1];
    S->nz = b->hi[2] - b->lo[2];
    if (S->nx == L->dims[0] && S->ny == L->dims[1]) {
        S->span = (size_t)S->nx * S->ny * S->nz;
        S->count = 1;
        S->mode = 2;
    } else if (S->nx == L->dims[0]) {
        S->span = (size_t)S->nx * S->ny;
        S->count = (size_t)S->nz;
        S->mode = 1;
    } else {
        S->span = (size_t)S->nx;
        S->count = (size_t)S->ny * S->nz;
        S->mode = 0;
    }
}

/* File offset (in scalars from voxel (0,0,0)) of span k. */
static uint64_t span_start(const spans_t *S, const spsw__layout_t *L, const spsw_box_t *b, size_t k)
{
    uint64_t y, z;
    if (S->mode == 2) {
        y = (uint64_t)b->lo[1];
        z = (uint64_t)b->lo[2];
    } else if (S->mode == 1) {
        y = (uint64_t)b->lo[1];
        z = (uint64_t)b->lo[2] + k;
    } else {
        y = (uint64_t)b->lo[1] + k % (size_t)S->ny;
        z = (uint64_t)b->lo[2] + k / (size_t)S->ny;
    }
    return (z * (uint64_t)L->dims[1] + y) * (uint64_t)L->dims[0] + (uint64_t)b->lo[0];
}

/* Bytes of data in order into the region, one piece at a time: raw
 * scalars of the file type into dst (converted to the stored dtype). */
typedef struct sink {
    const spsw__layout_t *L;
    spsw_dtype_t dt;
    size_t fe, de;       /* file and stored element sizes */
    unsigned char *dst;  /* next stored scalar */
    unsigned char *tmp;  /* CHUNK_ELEMS file scalars when converting */
} sink_t;

static int native(const sink_t *k)
{
    return !k->L->scaled && spsw__dtype_file_type(k->dt) == k->L->ft;
}

/* ---------------------------------------------------------------- plain */
static int pread_all(int fd, void *buf, size_t n, uint64_t off, const char *path, char *err,
                     size_t errlen)
{
    unsigned char *p = buf;
    while (n) {
        size_t want = n > (1u << 30) ? (1u << 30) : n;
        ssize_t got = pread(fd, p, want, (off_t)off);
        if (got < 0) {
            if (errno == EINTR) continue;
            spsw__seterr(err, errlen, "%s: read error: %s", path, strerror(errno));
            return SPSW_EIO;
        }
        if (got == 0) {
            spsw__seterr(err, errlen, "%s: truncated: the file ends at byte %llu", path,
                         (unsigned long long)off);
            return SPSW_ETRUNC;
        }
        p += got;
        off += (uint64_t)got;
        n -= (size_t)got;
    }
    return SPSW_OK;
}

/* Rows of a slice one pread each cost a system call per row: a box half
 * as wide as a 1024^3 volume is 262144 calls of 514 bytes.  Where the gap
 * between a slice's rows is small (at most 4 KiB, or 4 rows' data), one
 * call takes up to spsw__region_group_bytes of consecutive rows, gaps
 * included: data the sink takes as it is go straight to their place by
 * preadv (the gaps into one small scratch buffer), the others into a
 * staging buffer and are converted out of it. */
size_t spsw__region_group_bytes = (size_t)4 << 20;
#define GROUP_IOV 1024 /* iovecs a preadv (IOV_MAX on Linux) */
#define GAP_MAX 4096

/* preadv of n iovecs (all of them, or an error as pread_all's). */
static int preadv_all(int fd, struct iovec *iov, int n, uint64_t off, const char *path, char *err, size_t errlen)
{
    while (n > 0) {
        ssize_t got = preadv(fd, iov, n, (off_t)off);
        if (got < 0) {
            if (errno == EINTR) continue;
            spsw__seterr(err, errlen, "%s: read error: %s", path, strerror(errno));
            return SPSW_EIO;
        }
        if (got == 0) {
            spsw__seterr(err, errlen, "%s: truncated: the file ends at byte %llu", path,
                         (unsigned long long)off);
            return SPSW_ETRUNC;
        }
        off += (uint64_t)got;
        while (n > 0 && (size_t)got >= iov->iov_len) { /* drop what is full, trim a partial one */
            got -= (ssize_t)iov->iov_len;
            iov++;
            n--;
        }
        if (n > 0) {
            iov->iov_base = (unsigned char *)iov->iov_base + got;
            iov->iov_len -= (size_t)got;
        }
    }
    return SPSW_OK;
}

/* m rows of the current slice, the first at file offset off, straight into
 * the sink by preadv (native data), then swapped in place if need be. */
static int rows_direct(int fd, sink_t *k, const spans_t *S, size_t row, size_t m, uint64_t off,
                       unsigned char *gapbuf, char *err, size_t errlen)
{
    const spsw__layout_t *L = k->L;
    const size_t sb = S->span * k->fe, gap = row - sb;
    struct iovec iov[GROUP_IOV];
    int n = 0;
    unsigned char *first = k->dst;
    for (size_t r = 0; r < m; r++) {
        iov[n].iov_base = k->dst;
        iov[n++].iov_len = sb;
        k->dst += sb;
        if (r + 1 < m && gap) {
            iov[n].iov_base = gapbuf;
            iov[n++].iov_len = gap;
        }
    }
    int rc = preadv_all(fd, iov, n, off, L->data_path, err, errlen);
    if (rc == SPSW_OK && L->swap) spsw__convert(first, k->dt, first, L->ft, S->span * m, L->swap, 0, 1, 0);
    return rc;
}

/* Rows [first, first + m) of the region's current slice out of stage
 * (rows `row` bytes apart) into the sink. */
static void take_rows(sink_t *k, const spans_t *S, const unsigned char *stage, size_t row, size_t m)
{
    const spsw__layout_t *L = k->L;
    const size_t sb = S->span * k->fe;
    for (size_t r = 0; r < m; r++) {
        const unsigned char *src = stage + r * row;
        if (native(k)) {
            memcpy(k->dst, src, sb);
            spsw__convert(k->dst, k->dt, k->dst, L->ft, S->span, L->swap, 0, 1, 0);
        } else {
            spsw__convert(k->dst, k->dt, src, L->ft, S->span, L->swap, L->scaled, L->slope, L->inter);
        }
        k->dst += S->span * k->de;
    }
}

static int read_plain(const spsw__layout_t *L, const spsw_box_t *b, sink_t *k, char *err, size_t errlen)
{
    int fd = open(L->data_path, O_RDONLY);
    if (fd < 0) return spsw__open_error(L->data_path, err, errlen);
    spans_t S;
    spans_init(&S, L, b);
    int rc = SPSW_OK;
    const size_t row = (size_t)L->dims[0] * k->fe, sb = S.span * k->fe, gap = row - sb;
    size_t group = 1; /* rows a call */
    unsigned char *stage = NULL;
    const int direct = native(k) && gap <= GAP_MAX; /* preadv into the sink: gaps into GAP_MAX bytes */
    if (S.mode == 0 && S.ny > 1 && (gap <= GAP_MAX || gap <= 4 * sb) && row <= spsw__region_group_bytes) {
        group = spsw__region_group_bytes / row;
        if (direct && group > GROUP_IOV / 2) group = GROUP_IOV / 2;
        if (group > (size_t)S.ny) group = (size_t)S.ny;
        if (group > 1) stage = malloc(direct ? GAP_MAX : (group - 1) * row + sb);
        if (!stage) group = 1; /* no memory for it: a row at a time */
    }
    for (size_t i = 0; i < S.count && rc == SPSW_OK; i++) {
        uint64_t off = L->data_off + span_start(&S, L, b, i) * k->fe;
        size_t m = group > 1 ? (size_t)S.ny - i % (size_t)S.ny : 1; /* rows left in this slice */
        if (m > group) m = group;
        if (m > 1) {
            if (direct) {
                rc = rows_direct(fd, k, &S, row, m, off, stage, err, errlen);
            } else {
                rc = pread_all(fd, stage, (m - 1) * row + sb, off, L->data_path, err, errlen);
                if (rc == SPSW_OK) take_rows(k, &S, stage, row, m);
            }
            i += m - 1;
            continue;
        }
        if (native(k)) {
            rc = pread_all(fd, k->dst, S.span * k->fe, off, L->data_path, err, errlen);
            if (rc == SPSW_OK) spsw__convert(k->dst, k->dt, k->dst, L->ft, S.span, L->swap, 0, 1, 0);
            k->dst += S.span * k->de;
            continue;
        }
        for (size_t done = 0; done < S.span && rc == SPSW_OK;) {
            size_t n = S.span - done > CHUNK_ELEMS ? CHUNK_ELEMS : S.span - done;
            rc = pread_all(fd, k->tmp, n * k->fe, off + done * k->fe, L->data_path, err, errlen);
            if (rc == SPSW_OK)
                spsw__convert(k->dst, k->dt, k->tmp, L->ft, n, L->swap, L->scaled, L->slope, L->inter);
            k->dst += n * k->de;
            done += n;
        }
    }
    free(stage);
    close(fd);
    return rc;
}

/* ---------------------------------------------------------------- gzip */
#ifdef SPSW_HAVE_ZLIB
/* n inflated bytes into buf (NULL: skipped). */
static int gz_take(gzFile z, void *buf, uint64_t n, const char *path, char *err, size_t errlen)
{
    unsigned char scratch[65536];
    while (n) {
        uint64_t cap = buf ? (1u << 30) : sizeof scratch;
        unsigned want = (unsigned)(n < cap ? n : cap);
        int got = gzread(z, buf ? buf : scratch, want);
        if (got <= 0) {
            int zerr = 0;
            const char *msg = gzerror(z, &zerr);
            int bad = zerr < 0 && zerr != Z_BUF_ERROR;
            spsw__seterr(err, errlen, "%s: gzip data %s", path, bad ? msg : "truncated");
            return bad ? SPSW_EFORMAT : SPSW_ETRUNC;
        }
        if (buf) buf = (unsigned char *)buf + got;
        n -= (uint64_t)got;
    }
    return SPSW_OK;
}
#endif

static int read_gzip(const spsw__layout_t *L, const spsw_box_t *b, sink_t *k, char *err, size_t errlen)
{
#ifdef SPSW_HAVE_ZLIB
    int fd = open(L->data_path, O_RDONLY);
    if (fd < 0) return spsw__open_error(L->data_path, err, errlen);
    if (lseek(fd, (off_t)L->data_off, SEEK_SET) != (off_t)L->data_off) {
        close(fd);
        spsw__seterr(err, errlen, "%s: cannot seek to the gzip stream", L->data_path);
        return SPSW_EIO;
    }
    gzFile z = gzdopen(fd, "rb"); /* owns fd from here */
    if (!z) {
        close(fd);
        spsw__seterr(err, errlen, "%s: cannot open gzip stream", L->data_path);
        return SPSW_EIO;
    }
    gzbuffer(z, 1 << 16);
    spans_t S;
    spans_init(&S, L, b);
    uint64_t pos = 0; /* inflated bytes consumed */
    int rc = SPSW_OK;
    for (size_t i = 0; i < S.count && rc == SPSW_OK; i++) {
        uint64_t off = L->gz_skip + span_start(&S, L, b, i) * k->fe;
        rc = gz_take(z, NULL, off - pos, L->data_path, err, errlen);
        pos = off;
        for (size_t done = 0; done < S.span && rc == SPSW_OK;) {
            size_t n = native(k) ? S.span : (S.span - done > CHUNK_ELEMS ? CHUNK_ELEMS : S.span - done);
            void *into = native(k) ? (void *)k->dst : (void *)k->tmp;
            rc = gz_take(z, into, (uint64_t)n * k->fe, L->data_path, err, errlen);
            if (rc == SPSW_OK)
                spsw__convert(k->dst, k->dt, into, L->ft, n, L->swap, L->scaled, L->slope, L->inter);
            k->dst += n * k->de;
            pos += (uint64_t)n * k->fe;
            done += n;
        }
    }
    gzclose(z);
    return rc;
#else
    (void)b;
    (void)k;
    spsw__seterr(err, errlen, "%s: gzip data needs spsw built with zlib", L->data_path);
    return SPSW_EUNSUPPORTED;
#endif
}

/* ---------------------------------------------------------------- API */
SPSW_API int spsw_volume_read_header(const char *path, const spsw_read_opts_t *opts,
                                     spsw_read_info_t *info, char *err, size_t errlen)
{
    if (!path || !info) {
        if (err && errlen) err[0] = 0;
        spsw__seterr(err, errlen, "NULL argument");
        return SPSW_EINVAL;
    }
    spsw__layout_t *L = malloc(sizeof *L);
    if (!L) return SPSW_ENOMEM;
    int rc = spsw__read_layout(path, opts, L, info, err, errlen);
    free(L);
    return rc;
}

/* The layout of path and the sink for region (bounds checked; *bytes: the
 * region's stored bytes).  On success the caller frees *Lp. */
static int region_begin(const char *path, const struct spsw_box *region, const spsw_read_opts_t *opts,
                        spsw__layout_t **Lp, sink_t *k, size_t *bytes, char *err, size_t errlen)
{
    *Lp = NULL;
    spsw__layout_t *L = malloc(sizeof *L);
    if (!L) return SPSW_ENOMEM;
    int rc = spsw__read_layout(path, opts, L, NULL, err, errlen);
    if (rc < 0) {
        free(L);
        return rc;
    }
    for (int i = 0; i < 3; i++)
        if (region->lo[i] < 0 || region->lo[i] >= region->hi[i] || region->hi[i] > L->dims[i]) {
            spsw__seterr(err, errlen, "%s: region [%d,%d)x[%d,%d)x[%d,%d) is empty or outside the "
                         "volume's %dx%dx%d voxels", path, region->lo[0], region->hi[0],
                         region->lo[1], region->hi[1], region->lo[2], region->hi[2], L->dims[0],
                         L->dims[1], L->dims[2]);
            free(L);
            return SPSW_EINVAL;
        }
    memset(k, 0, sizeof *k);
    k->L = L;
    k->dt = spsw__stored_dtype(L->ft, L->scaled);
    k->fe = spsw__file_type_size(L->ft);
    k->de = spsw_dtype_size(k->dt);
    size_t n = (size_t)(region->hi[0] - region->lo[0]);
    if (spsw__mul_size(n, (size_t)(region->hi[1] - region->lo[1]), &n) ||
        spsw__mul_size(n, (size_t)(region->hi[2] - region->lo[2]), &n) ||
        spsw__mul_size(n, k->de, bytes)) {
        free(L);
        return SPSW_ERANGE;
    }
    *Lp = L;
    return SPSW_OK;
}

/* The region's voxels into k->dst. */
static int region_read(const spsw__layout_t *L, const struct spsw_box *region, sink_t *k, char *err,
                       size_t errlen)
{
    if (!native(k)) {
        k->tmp = malloc((size_t)CHUNK_ELEMS * k->fe);
        if (!k->tmp) return SPSW_ENOMEM;
    }
    int rc = L->gzip ? read_gzip(L, region, k, err, errlen) : read_plain(L, region, k, err, errlen);
    free(k->tmp);
    k->tmp = NULL;
    return rc;
}

SPSW_API int spsw_volume_read_region(spsw_volume_t **out, const char *path, const struct spsw_box *region,
                                     const spsw_read_opts_t *opts, char *err, size_t errlen)
{
    if (err && errlen) err[0] = 0;
    if (!out || !path || !region) {
        spsw__seterr(err, errlen, "NULL argument");
        return SPSW_EINVAL;
    }
    *out = NULL;
    spsw__layout_t *L;
    sink_t k;
    size_t bytes;
    int rc = region_begin(path, region, opts, &L, &k, &bytes, err, errlen);
    if (rc < 0) return rc;
    rc = spsw__read_check_max(bytes, opts, path, err, errlen);
    unsigned char *buf = rc == SPSW_OK ? malloc(bytes) : NULL;
    if (rc == SPSW_OK && !buf) rc = SPSW_ENOMEM;
    if (rc == SPSW_OK) {
        k.dst = buf;
        rc = region_read(L, region, &k, err, errlen);
    }
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = k.dt;
    d.data = buf;
    for (int i = 0; i < 3; i++) {
        d.dims[i] = region->hi[i] - region->lo[i];
        d.offset[i] = region->lo[i];
        d.domain[i] = L->dims[i];
        d.spacing[i] = L->sp[i];
    }
    free(L);
    if (rc == SPSW_OK) rc = spsw_volume_create(out, &d, NULL);
    if (rc < 0) {
        free(buf);
        *out = NULL;
        return rc;
    }
    (*out)->owned = buf; /* malloc'ed: the volume uses the default allocator */
    return SPSW_OK;
}

SPSW_API int spsw_volume_read_region_into(const char *path, const struct spsw_box *region,
                                          const spsw_read_opts_t *opts, void *dst, size_t cap,
                                          spsw_dtype_t *dtype, char *err, size_t errlen)
{
    if (err && errlen) err[0] = 0;
    if (!path || !region || !dst) {
        spsw__seterr(err, errlen, "NULL argument");
        return SPSW_EINVAL;
    }
    spsw__layout_t *L;
    sink_t k;
    size_t bytes;
    int rc = region_begin(path, region, opts, &L, &k, &bytes, err, errlen);
    if (rc < 0) return rc;
    if (dtype) *dtype = k.dt;
    if (bytes > cap) {
        spsw__seterr(err, errlen, "%s: the region's %zu bytes do not fit the buffer's %zu", path, bytes, cap);
        free(L);
        return SPSW_ERANGE;
    }
    k.dst = dst;
    rc = region_read(L, region, &k, err, errlen);
    free(L);
    return rc;
}
