/* VTK XML ImageData (.vti) reader: ascii, inline base64 ("binary") and
 * appended (raw or base64) data arrays, optionally compressed with
 * vtkZLibDataCompressor, UInt32 or UInt64 headers, either byte order.
 *
 * The file is mapped read-only and parsed in place: a small tag scanner
 * (no general XML parser) that never reads past the mapping. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef SPSW_HAVE_ZLIB
#include <zlib.h>
#endif

#include "io_internal.h"

#define MAX_PIECES 65536

typedef struct tag {
    const char *name;
    size_t nlen;
    const char *attrs, *aend; /* attribute text */
    const char *after;        /* first byte after '>' */
    int closing, selfclose;
} tag_t;

typedef struct arr {
    int present;
    spsw_file_type_t ft;
    int ncomp;
    int format;               /* 0 ascii, 1 binary (inline base64), 2 appended */
    uint64_t offset;          /* appended */
    const char *text, *tend;  /* inline content */
    char name[64];
} arr_t;

typedef struct piece {
    int ext[6];
    arr_t first, match;
} piece_t;

typedef struct vti {
    const char *path;
    const unsigned char *map;
    size_t size;
    int swap;                 /* file byte order differs from the host's */
    int hsize;                /* 4 or 8 */
    int zlib;
    int app_b64;              /* appended encoding base64 */
    const char *app, *app_end; /* appended data after '_' */
    char *err;
    size_t errlen;
} vti_t;

static int same(const char *s, size_t n, const char *lit)
{
    return strlen(lit) == n && !memcmp(s, lit, n);
}

static int isws(int c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

/* Find the substring lit in [p, end); NULL if absent. */
static const char *find(const char *p, const char *end, const char *lit)
{
    size_t n = strlen(lit);
    while (p && (size_t)(end - p) >= n) {
        const char *q = memchr(p, lit[0], (size_t)(end - p) - n + 1);
        if (!q) return NULL;
        if (!memcmp(q, lit, n)) return q;
        p = q + 1;
    }
    return NULL;
}

/* Next element tag from *pp; 1 found, 0 end of input, -1 malformed. */
static int next_tag(const char **pp, const char *end, tag_t *t)
{
    const char *p = *pp;
    for (;;) {
        p = p < end ? memchr(p, '<', (size_t)(end - p)) : NULL;
        if (!p) return 0;
        if (end - p >= 2 && p[1] == '?') {
            const char *q = find(p + 2, end, "?>");
            if (!q) return -1;
            p = q + 2;
            continue;
        }
        if (end - p >= 4 && !memcmp(p, "<!--", 4)) {
            const char *q = find(p + 4, end, "-->");
            if (!q) return -1;
            p = q + 3;
            continue;
        }
        if (end - p >= 2 && p[1] == '!') {
            const char *q = memchr(p, '>', (size_t)(end - p));
            if (!q) return -1;
            p = q + 1;
            continue;
        }
        break;
    }
    memset(t, 0, sizeof *t);
    p++;
    if (p < end && *p == '/') {
        t->closing = 1;
        p++;
    }
    t->name = p;
    while (p < end && !isws((unsigned char)*p) && *p != '>' && *p != '/') p++;
    t->nlen = (size_t)(p - t->name);
    t->attrs = p;
    char quote = 0;
    while (p < end) {
        if (quote) {
            if (*p == quote) quote = 0;
        } else if (*p == '"' || *p == '\'') {
            quote = *p;
        } else if (*p == '>') {
            break;
        }
        p++;
    }
    if (p >= end || t->nlen == 0) return -1;
    t->aend = p;
    if (p > t->attrs && p[-1] == '/') {
        t->selfclose = 1;
        t->aend = p - 1;
    }
    t->after = p + 1;
    *pp = p + 1;
    return 1;
}

/* Attribute value of a tag into buf (NUL-terminated).  1 found, 0 absent,
 * -1 too long for buf. */
static int attr(const tag_t *t, const char *name, char *buf, size_t buflen)
{
    const char *p = t->attrs, *end = t->aend;
    while (p < end) {
        while (p < end && isws((unsigned char)*p)) p++;
        const char *n0 = p;
        while (p < end && *p != '=' && !isws((unsigned char)*p)) p++;
        size_t nl = (size_t)(p - n0);
        while (p < end && isws((unsigned char)*p)) p++;
        if (p >= end || *p != '=') return 0;
        p++;
        while (p < end && isws((unsigned char)*p)) p++;
        if (p >= end || (*p != '"' && *p != '\'')) return 0;
        char q = *p++;
        const char *v0 = p;
        while (p < end && *p != q) p++;
        if (p >= end) return 0;
        size_t vl = (size_t)(p - v0);
        p++;
        if (nl == strlen(name) && !memcmp(n0, name, nl)) {
            if (vl + 1 > buflen) return -1;
            memcpy(buf, v0, vl);
            buf[vl] = 0;
            return 1;
        }
    }
    return 0;
}

static int parse_doubles(const char *s, double *out, int n)
{
    for (int i = 0; i < n; i++) {
        char *e;
        errno = 0;
        out[i] = strtod(s, &e);
        if (e == s || errno == ERANGE || !isfinite(out[i])) return -1;
        s = e;
    }
    while (isws((unsigned char)*s)) s++;
    return *s ? -1 : 0;
}

static int parse_ints(const char *s, int *out, int n)
{
    for (int i = 0; i < n; i++) {
        char *e;
        errno = 0;
        long v = strtol(s, &e, 10);
        if (e == s || errno == ERANGE || v < INT_MIN / 2 || v > INT_MAX / 2) return -1;
        out[i] = (int)v;
        s = e;
    }
    while (isws((unsigned char)*s)) s++;
    return *s ? -1 : 0;
}

static spsw_file_type_t vtk_type(const char *t)
{
    static const struct { const char *n; spsw_file_type_t t; } map[] = {
        {"Int8", SPSW_FT_I8}, {"UInt8", SPSW_FT_U8}, {"Int16", SPSW_FT_I16},
        {"UInt16", SPSW_FT_U16}, {"Int32", SPSW_FT_I32}, {"UInt32", SPSW_FT_U32},
        {"Int64", SPSW_FT_I64}, {"UInt64", SPSW_FT_U64}, {"Float32", SPSW_FT_F32},
        {"Float64", SPSW_FT_F64}};
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
        if (!strcmp(t, map[i].n)) return map[i].t;
    return SPSW_FT_NONE;
}

/* ---------------------------------------------------------------- byte sources */
/* Raw bytes from memory, or base64 decoded on the fly (padding accepted in
 * the middle: VTK encodes header and data as separate base64 runs). */
typedef struct rd {
    const unsigned char *p, *end;
    int b64;
    unsigned char q[3];
    int qn, qi;
    int bad;                  /* invalid base64 character seen */
} rd_t;

static int b64val(int c)
{
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
}

/* Decode the next 4-character group into r->q; 0 when the text ends. */
static int b64_group(rd_t *r)
{
    int v[4], n = 0, pad = 0;
    while (n < 4) {
        while (r->p < r->end && isws(*r->p)) r->p++;
        if (r->p >= r->end || *r->p == '<') return 0;
        int c = *r->p++;
        if (c == '=') {
            if (n < 2) { r->bad = 1; return 0; }
            pad++;
            v[n++] = 0;
            continue;
        }
        if (pad) { r->bad = 1; return 0; }
        int x = b64val(c);
        if (x < 0) { r->bad = 1; return 0; }
        v[n++] = x;
    }
    uint32_t w = (uint32_t)v[0] << 18 | (uint32_t)v[1] << 12 | (uint32_t)v[2] << 6 | (uint32_t)v[3];
    r->q[0] = (unsigned char)(w >> 16);
    r->q[1] = (unsigned char)(w >> 8);
    r->q[2] = (unsigned char)w;
    r->qn = 3 - pad;
    r->qi = 0;
    return 1;
}

static size_t rd_read(rd_t *r, void *buf, size_t n)
{
    unsigned char *o = buf;
    if (!r->b64) {
        size_t avail = (size_t)(r->end - r->p);
        size_t k = n < avail ? n : avail;
        memcpy(o, r->p, k);
        r->p += k;
        return k;
    }
    size_t done = 0;
    while (done < n) {
        if (r->qi >= r->qn && !b64_group(r)) break;
        while (r->qi < r->qn && done < n) o[done++] = r->q[r->qi++];
    }
    return done;
}

/* Upper bound of the bytes still available. */
static uint64_t rd_cap(const rd_t *r)
{
    uint64_t left = (uint64_t)(r->end - r->p);
    return r->b64 ? left / 4 * 3 + 3 + (uint64_t)(r->qn - r->qi) : left;
}

static int rd_uint(vti_t *v, rd_t *r, uint64_t *out)
{
    unsigned char b[8];
    if (rd_read(r, b, (size_t)v->hsize) != (size_t)v->hsize) return -1;
    unsigned char c[8];
    for (int i = 0; i < v->hsize; i++) c[i] = v->swap ? b[v->hsize - 1 - i] : b[i];
    if (v->hsize == 4) {
        uint32_t x;
        memcpy(&x, c, 4);
        *out = x;
    } else {
        memcpy(out, c, 8);
    }
    return 0;
}

/* ---------------------------------------------------------------- decoding */
static int fail(vti_t *v, int rc, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(vti_t *v, int rc, const char *fmt, ...)
{
    char msg[240];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    spsw__seterr(v->err, v->errlen, "%s: %s", v->path, msg);
    return rc;
}

/* A short read from r while reading `what` of array a: invalid base64, or
 * the data ends. */
static int short_read(vti_t *v, const rd_t *r, const arr_t *a, const char *what)
{
    if (r->bad) return fail(v, SPSW_EFORMAT, "array %s: invalid base64", a->name);
    return fail(v, SPSW_ETRUNC, "array %s: truncated %s", a->name, what);
}

/* Uncompressed: the byte count, then need bytes into *raw (allocated). */
static int decode_plain(vti_t *v, rd_t *r, const arr_t *a, uint64_t need, void **raw)
{
    uint64_t len;
    if (rd_uint(v, r, &len) < 0) return short_read(v, r, a, "block header");
    if (len != need)
        return fail(v, len < need ? SPSW_ETRUNC : SPSW_EFORMAT,
                    "array %s: block header says %llu bytes, the extent needs %llu", a->name,
                    (unsigned long long)len, (unsigned long long)need);
    int rc = spsw__read_check_cap(need, rd_cap(r), v->path, "array data", v->err, v->errlen);
    if (rc < 0) return rc;
    void *buf = malloc(need ? (size_t)need : 1);
    if (!buf) return SPSW_ENOMEM;
    if (rd_read(r, buf, (size_t)need) != need) {
        free(buf);
        return short_read(v, r, a, "data");
    }
    *raw = buf;
    return SPSW_OK;
}

#ifdef SPSW_HAVE_ZLIB
/* vtkZLibDataCompressor's header: the block count nb, the block size bs
 * and the last block's size (0: a full one), which together must hold
 * exactly need bytes; then the nb compressed sizes into *cs (allocated),
 * their sum bounded by what the file holds and what it can inflate to. */
static int zlib_header(vti_t *v, rd_t *r, const arr_t *a, uint64_t need, uint64_t hdr[3], uint64_t **cs,
                       uint64_t *cmax)
{
    if (rd_uint(v, r, &hdr[0]) < 0 || rd_uint(v, r, &hdr[1]) < 0 || rd_uint(v, r, &hdr[2]) < 0)
        return short_read(v, r, a, "compression header");
    const uint64_t nb = hdr[0], bs = hdr[1], last = hdr[2];
    /* the block-size table must fit in the file */
    if (nb > rd_cap(r) / (uint64_t)v->hsize)
        return fail(v, SPSW_ETRUNC, "array %s: %llu compressed blocks cannot fit in the file",
                    a->name, (unsigned long long)nb);
    uint64_t total = 0;
    if (nb > 0) {
        uint64_t lb = last ? last : bs;
        if (bs == 0 || lb > bs || (nb - 1) > UINT64_MAX / bs)
            return fail(v, SPSW_EFORMAT, "array %s: bad compression header (block size %llu, last %llu)",
                        a->name, (unsigned long long)bs, (unsigned long long)last);
        total = (nb - 1) * bs + lb;
    }
    if (total != need)
        return fail(v, total < need ? SPSW_ETRUNC : SPSW_EFORMAT,
                    "array %s: compressed blocks hold %llu bytes, the extent needs %llu", a->name,
                    (unsigned long long)total, (unsigned long long)need);
    *cs = malloc(nb ? (size_t)nb * sizeof **cs : 1);
    if (!*cs) return SPSW_ENOMEM;
    uint64_t csum = 0;
    *cmax = 0;
    for (uint64_t i = 0; i < nb; i++) {
        if (rd_uint(v, r, &(*cs)[i]) < 0) return short_read(v, r, a, "compression header");
        csum += (*cs)[i];
        if ((*cs)[i] > *cmax) *cmax = (*cs)[i];
        if (csum > rd_cap(r)) break; /* reported below; also keeps csum from overflowing */
    }
    int rc = spsw__read_check_cap(csum, rd_cap(r), v->path, "compressed data", v->err, v->errlen);
    if (rc == SPSW_OK && need > csum * SPSW__INFLATE_RATIO + SPSW__INFLATE_SLACK)
        rc = fail(v, SPSW_EFORMAT, "array %s: %llu compressed bytes cannot hold %llu", a->name,
                  (unsigned long long)csum, (unsigned long long)need);
    return rc;
}

/* The nb blocks, each inflated to its place in buf. */
static int zlib_blocks(vti_t *v, rd_t *r, const arr_t *a, const uint64_t hdr[3], const uint64_t *cs,
                       unsigned char *buf, unsigned char *tmp)
{
    const uint64_t nb = hdr[0], bs = hdr[1], last = hdr[2];
    uint64_t pos = 0;
    for (uint64_t i = 0; i < nb; i++) {
        uint64_t want = (i + 1 < nb || !last) ? bs : last;
        if (rd_read(r, tmp, (size_t)cs[i]) != cs[i]) {
            char what[48];
            snprintf(what, sizeof what, "compressed block %llu", (unsigned long long)i);
            return short_read(v, r, a, what);
        }
        uLongf dl = (uLongf)want;
        int z = uncompress(buf + pos, &dl, tmp, (uLong)cs[i]);
        if (z != Z_OK || dl != want)
            return fail(v, SPSW_EFORMAT, "array %s: zlib block %llu does not decompress (%llu bytes)",
                        a->name, (unsigned long long)i, (unsigned long long)dl);
        pos += want;
    }
    return SPSW_OK;
}
#endif

/* zlib-compressed: the header and its size table, then the blocks. */
static int decode_zlib(vti_t *v, rd_t *r, const arr_t *a, uint64_t need, void **raw)
{
#ifdef SPSW_HAVE_ZLIB
    uint64_t hdr[3], *cs = NULL, cmax = 0;
    int rc = zlib_header(v, r, a, need, hdr, &cs, &cmax);
    unsigned char *buf = NULL, *tmp = NULL;
    if (rc == SPSW_OK) {
        buf = malloc(need ? (size_t)need : 1);
        tmp = malloc(cmax ? (size_t)cmax : 1);
        if (!buf || !tmp) rc = SPSW_ENOMEM;
    }
    if (rc == SPSW_OK) rc = zlib_blocks(v, r, a, hdr, cs, buf, tmp);
    free(tmp);
    free(cs);
    if (rc < 0) {
        free(buf);
        return rc;
    }
    *raw = buf;
    return SPSW_OK;
#else
    (void)r; (void)raw; (void)need;
    return fail(v, SPSW_EUNSUPPORTED, "array %s: zlib-compressed data needs spsw built with zlib",
                a->name);
#endif
}

/* Binary array (header + data, maybe compressed) of n values of elem bytes
 * from r into raw (allocated here): the header's block table and the
 * blocks' bounds are checked where they are read, against what the file
 * can hold. */
static int decode_binary(vti_t *v, rd_t *r, const arr_t *a, size_t n, size_t elem, void **raw)
{
    uint64_t need = (uint64_t)n * elem;
    return v->zlib ? decode_zlib(v, r, a, need, raw) : decode_plain(v, r, a, need, raw);
}

/* Store a parsed value in host order as file type ft, clamped to its range. */
static void put_ft(unsigned char *p, spsw_file_type_t ft, double x)
{
#define CLAMP(T, lo, hi)                                                                       \
    do {                                                                                       \
        T t_ = x != x ? (T)0 : x <= (double)(lo) ? (T)(lo) : x >= (double)(hi) ? (T)(hi) : (T)x; \
        memcpy(p, &t_, sizeof t_);                                                             \
    } while (0)
    switch (ft) {
    case SPSW_FT_U8: CLAMP(uint8_t, 0, UINT8_MAX); break;
    case SPSW_FT_I8: CLAMP(int8_t, INT8_MIN, INT8_MAX); break;
    case SPSW_FT_U16: CLAMP(uint16_t, 0, UINT16_MAX); break;
    case SPSW_FT_I16: CLAMP(int16_t, INT16_MIN, INT16_MAX); break;
    case SPSW_FT_U32: CLAMP(uint32_t, 0, UINT32_MAX); break;
    case SPSW_FT_I32: CLAMP(int32_t, INT32_MIN, INT32_MAX); break;
    /* 2^64 and 2^63 are exact doubles; stay strictly below them */
    case SPSW_FT_U64: CLAMP(uint64_t, 0, 18446744073709549568.0); break;
    case SPSW_FT_I64: CLAMP(int64_t, INT64_MIN, 9223372036854774784.0); break;
    case SPSW_FT_F32: { float f = (float)x; memcpy(p, &f, 4); break; }
    default: memcpy(p, &x, 8); break;
    }
#undef CLAMP
}

static int decode_ascii(vti_t *v, const arr_t *a, size_t n, size_t elem, void **raw)
{
    const char *p = a->text, *end = a->tend;
    /* every value takes at least one character and a separator */
    int rc = spsw__read_check_cap((uint64_t)n, (uint64_t)(end - p) / 2 + 1, v->path,
                                  "ascii values", v->err, v->errlen);
    if (rc < 0) return rc;
    unsigned char *buf = malloc(n ? n * elem : 1);
    if (!buf) return SPSW_ENOMEM;
    for (size_t i = 0; i < n; i++) {
        while (p < end && isws((unsigned char)*p)) p++;
        const char *t0 = p;
        while (p < end && !isws((unsigned char)*p)) p++;
        size_t tl = (size_t)(p - t0);
        char tok[80];
        if (tl == 0 || tl >= sizeof tok) {
            free(buf);
            if (tl == 0)
                return fail(v, SPSW_ETRUNC, "array %s: %llu ascii values, the extent needs %llu",
                            a->name, (unsigned long long)i, (unsigned long long)n);
            return fail(v, SPSW_EFORMAT, "array %s: ascii value %llu too long", a->name,
                        (unsigned long long)i);
        }
        memcpy(tok, t0, tl);
        tok[tl] = 0;
        char *e;
        double x = strtod(tok, &e);
        if (*e) {
            free(buf);
            return fail(v, SPSW_EFORMAT, "array %s: bad ascii value at index %llu", a->name,
                        (unsigned long long)i);
        }
        put_ft(buf + i * elem, a->ft, x);
    }
    *raw = buf;
    return SPSW_OK;
}

/* The raw values (host order when ascii, file order otherwise) of a piece. */
static int decode_array(vti_t *v, const arr_t *a, size_t n, void **raw, int *swap)
{
    size_t elem = spsw__file_type_size(a->ft);
    rd_t r;
    memset(&r, 0, sizeof r);
    *swap = v->swap;
    if (a->format == 0) {
        *swap = 0;
        return decode_ascii(v, a, n, elem, raw);
    }
    if (a->format == 1) {
        r.p = (const unsigned char *)a->text;
        r.end = (const unsigned char *)a->tend;
        r.b64 = 1;
    } else {
        if (!v->app)
            return fail(v, SPSW_EFORMAT, "array %s: format appended but no AppendedData",
                        a->name);
        if (a->offset > (uint64_t)(v->app_end - v->app))
            return fail(v, SPSW_ETRUNC, "array %s: offset %llu beyond the appended data (%llu bytes)",
                        a->name, (unsigned long long)a->offset,
                        (unsigned long long)(v->app_end - v->app));
        r.p = (const unsigned char *)v->app + a->offset;
        r.end = (const unsigned char *)v->app_end;
        r.b64 = v->app_b64;
    }
    return decode_binary(v, &r, a, n, elem, raw);
}

/* ---------------------------------------------------------------- reader */
static int read_array_attrs(vti_t *v, const tag_t *t, arr_t *a)
{
    char buf[128];
    memset(a, 0, sizeof *a);
    a->present = 1;
    a->ncomp = 1;
    int k = attr(t, "Name", a->name, sizeof a->name);
    if (k < 0) snprintf(a->name, sizeof a->name, "(long name)");
    if (attr(t, "type", buf, sizeof buf) != 1 || (a->ft = vtk_type(buf)) == SPSW_FT_NONE) {
        spsw__seterr(v->err, v->errlen, "%s: DataArray '%s': type '%s' not supported (Int8..UInt64, "
                     "Float32, Float64)", v->path, a->name, attr(t, "type", buf, sizeof buf) == 1 ? buf : "");
        return SPSW_EUNSUPPORTED;
    }
    if (attr(t, "NumberOfComponents", buf, sizeof buf) == 1) {
        int nc;
        if (parse_ints(buf, &nc, 1) < 0 || nc < 1) {
            spsw__seterr(v->err, v->errlen, "%s: DataArray '%s': bad NumberOfComponents", v->path, a->name);
            return SPSW_EFORMAT;
        }
        a->ncomp = nc;
    }
    if (attr(t, "format", buf, sizeof buf) != 1) snprintf(buf, sizeof buf, "ascii");
    if (!strcmp(buf, "ascii")) a->format = 0;
    else if (!strcmp(buf, "binary")) a->format = 1;
    else if (!strcmp(buf, "appended")) a->format = 2;
    else {
        spsw__seterr(v->err, v->errlen, "%s: DataArray '%s': format '%s' unknown", v->path, a->name, buf);
        return SPSW_EFORMAT;
    }
    if (a->format == 2) {
        char *e;
        if (attr(t, "offset", buf, sizeof buf) != 1 || buf[0] == '-' ||
            (errno = 0, a->offset = strtoull(buf, &e, 10), *e || e == buf || errno)) {
            spsw__seterr(v->err, v->errlen, "%s: DataArray '%s': appended without a valid offset",
                         v->path, a->name);
            return SPSW_EFORMAT;
        }
    }
    return SPSW_OK;
}

/* VTKFile: the type (ImageData only), byte order, header size, compressor. */
static int parse_vtkfile(vti_t *v, const tag_t *t)
{
    char buf[256];
    if (attr(t, "type", buf, sizeof buf) != 1 || strcmp(buf, "ImageData")) {
        spsw__seterr(v->err, v->errlen, "%s: VTKFile type '%s' is not ImageData", v->path,
                     attr(t, "type", buf, sizeof buf) == 1 ? buf : "");
        return SPSW_EUNSUPPORTED;
    }
    int big = attr(t, "byte_order", buf, sizeof buf) == 1 && !strcmp(buf, "BigEndian");
    v->swap = big != spsw__host_big_endian();
    v->hsize = 4;
    if (attr(t, "header_type", buf, sizeof buf) == 1) {
        if (!strcmp(buf, "UInt64")) v->hsize = 8;
        else if (strcmp(buf, "UInt32")) {
            spsw__seterr(v->err, v->errlen, "%s: header_type '%s' not supported (UInt32, UInt64)",
                         v->path, buf);
            return SPSW_EUNSUPPORTED;
        }
    }
    if (attr(t, "compressor", buf, sizeof buf) == 1 && buf[0]) {
        if (strcmp(buf, "vtkZLibDataCompressor")) {
            spsw__seterr(v->err, v->errlen, "%s: compressor '%s' not supported "
                         "(vtkZLibDataCompressor)", v->path, buf);
            return SPSW_EUNSUPPORTED;
        }
        v->zlib = 1;
    }
    return SPSW_OK;
}

/* An optional attribute of n numbers into d: 1 present, 0 absent, or a
 * status (bad value). */
static int attr_doubles(vti_t *v, const tag_t *t, const char *name, double *d, int n)
{
    char buf[256];
    if (attr(t, name, buf, sizeof buf) != 1) return 0;
    if (parse_doubles(buf, d, n) == 0) return 1;
    spsw__seterr(v->err, v->errlen, "%s: bad %s '%s'", v->path, name, buf);
    return SPSW_EFORMAT;
}

/* ImageData: WholeExtent, Origin, Spacing, Direction into info. */
static int parse_imagedata(vti_t *v, const tag_t *t, spsw_read_info_t *info)
{
    char buf[256];
    double d[9];
    if (attr(t, "WholeExtent", buf, sizeof buf) != 1 || parse_ints(buf, info->whole_extent, 6) < 0) {
        spsw__seterr(v->err, v->errlen, "%s: ImageData without a valid WholeExtent", v->path);
        return SPSW_EFORMAT;
    }
    int k = attr_doubles(v, t, "Origin", d, 3);
    if (k < 0) return k;
    if (k) memcpy(info->origin, d, 3 * sizeof d[0]);
    info->spacing[0] = info->spacing[1] = info->spacing[2] = 1.0;
    if ((k = attr_doubles(v, t, "Spacing", d, 3)) < 0) return k;
    if (k)
        for (int i = 0; i < 3; i++) info->spacing[i] = d[i] > 0 ? d[i] : (d[i] < 0 ? -d[i] : 1.0);
    if ((k = attr_doubles(v, t, "Direction", d, 9)) < 0) return k;
    if (k)
        for (int i = 0; i < 3; i++) /* column i: direction of axis i */
            for (int j = 0; j < 3; j++) info->axes[i][j] = d[3 * j + i];
    return SPSW_OK;
}

/* What the walk over the elements has seen so far. */
typedef struct walk {
    int seen_file, seen_image, in_piece, in_pd, cap;
    char scalars[64];     /* the current PointData's Scalars */
    const char *want;     /* opts->array, or NULL */
    piece_t *pc;          /* the current piece */
    piece_t *pieces;
    int npieces;
} walk_t;

/* Piece: a new entry in w->pieces with its Extent. */
static int parse_piece(vti_t *v, const tag_t *t, walk_t *w)
{
    char buf[256];
    if (w->npieces >= MAX_PIECES) {
        spsw__seterr(v->err, v->errlen, "%s: more than %d pieces", v->path, MAX_PIECES);
        return SPSW_EUNSUPPORTED;
    }
    if (w->npieces == w->cap) {
        int nc = w->cap ? 2 * w->cap : 4;
        piece_t *np = realloc(w->pieces, (size_t)nc * sizeof *np);
        if (!np) return SPSW_ENOMEM;
        w->pieces = np;
        w->cap = nc;
    }
    w->pc = &w->pieces[w->npieces++];
    memset(w->pc, 0, sizeof *w->pc);
    if (attr(t, "Extent", buf, sizeof buf) != 1 || parse_ints(buf, w->pc->ext, 6) < 0) {
        spsw__seterr(v->err, v->errlen, "%s: Piece without a valid Extent", v->path);
        return SPSW_EFORMAT;
    }
    w->in_piece = !t->selfclose;
    w->scalars[0] = 0;
    return SPSW_OK;
}

/* DataArray of the current piece's PointData: its first array, and the one
 * asked for (by name, else the PointData's Scalars). */
static int parse_dataarray(vti_t *v, const tag_t *t, const char *end, walk_t *w)
{
    arr_t a;
    int rc = read_array_attrs(v, t, &a);
    if (rc < 0) return rc;
    /* inline content (ascii or base64) holds no '<' */
    a.text = t->after;
    a.tend = t->selfclose ? t->after : memchr(t->after, '<', (size_t)(end - t->after));
    if (!a.tend) a.tend = end;
    if (!w->pc->first.present) w->pc->first = a;
    int is_match = w->want ? !strcmp(a.name, w->want) : (w->scalars[0] && !strcmp(a.name, w->scalars));
    if (is_match && !w->pc->match.present) w->pc->match = a;
    return SPSW_OK;
}

/* AppendedData: its encoding and where its bytes start (after '_'). */
static int parse_appended(vti_t *v, const tag_t *t, const char *end)
{
    char buf[256];
    v->app_b64 = attr(t, "encoding", buf, sizeof buf) == 1 && !strcmp(buf, "base64");
    if (!v->app_b64 && attr(t, "encoding", buf, sizeof buf) == 1 && strcmp(buf, "raw")) {
        spsw__seterr(v->err, v->errlen, "%s: AppendedData encoding '%s' unknown", v->path, buf);
        return SPSW_EFORMAT;
    }
    const char *q = t->after;
    while (q < end && isws((unsigned char)*q)) q++;
    if (q >= end || *q != '_') {
        spsw__seterr(v->err, v->errlen, "%s: AppendedData does not start with '_'", v->path);
        return SPSW_EFORMAT;
    }
    v->app = q + 1;
    v->app_end = end;
    if (v->app_b64) { /* base64 text ends at the closing tag */
        const char *c = memchr(v->app, '<', (size_t)(end - v->app));
        if (c) v->app_end = c;
    }
    return SPSW_OK;
}

/* One element of the walk: 1 go on, 0 stop (AppendedData, or an element
 * out of order), or a status. */
static int parse_element(vti_t *v, const tag_t *t, const char *end, spsw_read_info_t *info, walk_t *w)
{
    int rc = SPSW_OK;
    if (t->closing) {
        if (same(t->name, t->nlen, "Piece")) w->in_piece = 0;
        else if (same(t->name, t->nlen, "PointData")) w->in_pd = 0;
    } else if (same(t->name, t->nlen, "VTKFile")) {
        w->seen_file = 1;
        rc = parse_vtkfile(v, t);
    } else if (same(t->name, t->nlen, "ImageData")) {
        if (!w->seen_file) return 0;
        w->seen_image = 1;
        rc = parse_imagedata(v, t, info);
    } else if (same(t->name, t->nlen, "Piece")) {
        if (!w->seen_image) return 0;
        rc = parse_piece(v, t, w);
    } else if (same(t->name, t->nlen, "PointData") && w->in_piece) {
        w->in_pd = !t->selfclose;
        if (attr(t, "Scalars", w->scalars, sizeof w->scalars) != 1) w->scalars[0] = 0;
    } else if (same(t->name, t->nlen, "DataArray") && w->in_pd && w->pc) {
        rc = parse_dataarray(v, t, end, w);
    } else if (same(t->name, t->nlen, "AppendedData")) {
        rc = parse_appended(v, t, end);
        if (rc == SPSW_OK) return 0; /* raw bytes follow: no more tags to scan */
    }
    return rc < 0 ? rc : 1;
}

/* The XML walk: the elements of the file (VTKFile, ImageData, Piece,
 * PointData, DataArray, AppendedData) in order, into v, info and *pieces
 * (*npieces of them; malloc'ed, also on failure). */
static int parse(vti_t *v, const spsw_read_opts_t *o, spsw_read_info_t *info, piece_t **pieces,
                 int *npieces)
{
    const char *p = (const char *)v->map, *end = p + v->size;
    tag_t t;
    walk_t w;
    memset(&w, 0, sizeof w);
    w.want = o && o->array && o->array[0] ? o->array : NULL;
    int r = 0, rc = 1;
    while (rc == 1 && (r = next_tag(&p, end, &t)) == 1) rc = parse_element(v, &t, end, info, &w);
    *pieces = w.pieces;
    *npieces = w.npieces;
    if (rc < 0) return rc;
    if (rc == 1 && r < 0) {
        spsw__seterr(v->err, v->errlen, "%s: malformed XML (unterminated tag)", v->path);
        return SPSW_EFORMAT;
    }
    if (!w.seen_file) {
        spsw__seterr(v->err, v->errlen, "%s: not a VTK XML file (no VTKFile element)", v->path);
        return SPSW_EFORMAT;
    }
    if (!w.seen_image || w.npieces == 0) {
        spsw__seterr(v->err, v->errlen, "%s: no ImageData Piece", v->path);
        return SPSW_EFORMAT;
    }
    return SPSW_OK;
}

static int ext_dims(const int e[6], int d[3])
{
    for (int i = 0; i < 3; i++) {
        long n = (long)e[2 * i + 1] - e[2 * i] + 1;
        if (n < 1 || n > SPSW__MAX_AXIS) return -1;
        d[i] = (int)n;
    }
    return 0;
}

/* The file mapped read-only into v and parsed: info (axes the identity
 * unless Direction says otherwise), *pieces and *np.  vti_unload releases
 * what this took, whatever it returned. */
static int vti_load(vti_t *v, const char *path, const spsw_read_opts_t *o, spsw_read_info_t *info,
                    piece_t **pieces, int *np, char *err, size_t errlen)
{
    memset(v, 0, sizeof *v);
    v->path = path;
    v->err = err;
    v->errlen = errlen;
    *pieces = NULL;
    *np = 0;
    int fd = open(path, O_RDONLY);
    if (fd < 0) return spsw__open_error(path, err, errlen);
    struct stat st;
    int rc = SPSW_OK;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) rc = fail(v, SPSW_EIO, "not a regular file");
    else if (st.st_size == 0) rc = fail(v, SPSW_EFORMAT, "empty file");
    else if ((uint64_t)st.st_size > SIZE_MAX / 2) rc = SPSW_ERANGE;
    void *m = rc == SPSW_OK ? mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_PRIVATE, fd, 0) : MAP_FAILED;
    close(fd);
    if (rc < 0) return rc;
    if (m == MAP_FAILED) return fail(v, SPSW_EIO, "cannot map: %s", strerror(errno));
    v->map = m;
    v->size = (size_t)st.st_size;
    spsw__info_identity(info);
    return parse(v, o, info, pieces, np);
}

static void vti_unload(vti_t *v, piece_t *pieces)
{
    free(pieces);
    if (v->map) munmap((void *)v->map, v->size);
    v->map = NULL;
}

/* The dims of the extent read (ext: the whole extent, or the one piece's)
 * with the whole extent's checked too. */
static int vti_dims(vti_t *v, const spsw_read_info_t *info, const int ext[6], int dims[3])
{
    int wd[3];
    if (ext_dims(info->whole_extent, wd) < 0 || ext_dims(ext, dims) < 0)
        return fail(v, SPSW_EFORMAT, "extent out of range (1..%d points per axis)", SPSW__MAX_AXIS);
    return SPSW_OK;
}

/* The array piece i reads: the one asked for (opts->array, else the
 * PointData's Scalars), else without a name asked for its first; scalar. */
static int pick_array(vti_t *v, const piece_t *pc, int i, const spsw_read_opts_t *o, const arr_t **out)
{
    const int named = o && o->array && o->array[0];
    const arr_t *a = pc->match.present ? &pc->match : named ? NULL : &pc->first;
    if (!a || !a->present) {
        if (named) return fail(v, SPSW_EINVAL, "no point-data array named '%s'", o->array);
        return fail(v, SPSW_EFORMAT, "piece %d has no point-data array", i);
    }
    if (a->ncomp != 1)
        return fail(v, SPSW_EUNSUPPORTED, "array '%s' has %d components; only scalars (1) are supported",
                    a->name, a->ncomp);
    *out = a;
    return SPSW_OK;
}

/* What info says of the array read (a, of the extent ext, dims), and its
 * spacing sp (opts->spacing where given, else the file's). */
static void vti_info(spsw_read_info_t *info, const spsw_read_opts_t *o, const arr_t *a, const int ext[6],
                     const int dims[3], double sp[3])
{
    for (int i = 0; i < 3; i++) sp[i] = o && o->spacing[i] > 0 ? o->spacing[i] : info->spacing[i];
    snprintf(info->array, sizeof info->array, "%s", a->name);
    memcpy(info->extent, ext, sizeof info->extent);
    spsw__info_plain(info, "vti", a->ft, spsw__stored_dtype(a->ft, 0), dims, sp);
    snprintf(info->orient_source, sizeof info->orient_source, "vti");
}

/* Each piece's array (*first: the first piece's), all of one type, each
 * piece inside ext. */
static int vti_choose(vti_t *v, const piece_t *pieces, int np, const spsw_read_opts_t *o, const int ext[6],
                      const arr_t **first)
{
    *first = NULL;
    for (int i = 0; i < np; i++) {
        const piece_t *pc = &pieces[i];
        const arr_t *a;
        int rc = pick_array(v, pc, i, o, &a);
        if (rc < 0) return rc;
        if (!*first) *first = a;
        else if (a->ft != (*first)->ft)
            return fail(v, SPSW_EFORMAT, "array '%s' changes type between pieces", a->name);
        for (int k = 0; k < 3; k++)
            if (pc->ext[2 * k] < ext[2 * k] || pc->ext[2 * k + 1] > ext[2 * k + 1] ||
                pc->ext[2 * k] > pc->ext[2 * k + 1])
                return fail(v, SPSW_EFORMAT, "piece %d extent outside WholeExtent", i);
    }
    return SPSW_OK;
}

/* No allocation beyond what the file could hold: the pieces' values must
 * be able to fill the nvox voxels, the file must be able to hold them, and
 * the stored volume must stay within opts->max_bytes. */
static int vti_bound(vti_t *v, const piece_t *pieces, int np, size_t nvox, spsw_file_type_t ft,
                     const spsw_read_opts_t *o)
{
    const size_t elem = spsw__file_type_size(ft);
    uint64_t sum = 0;
    for (int i = 0; i < np; i++) {
        int pd[3];
        ext_dims(pieces[i].ext, pd);
        sum += (uint64_t)pd[0] * pd[1] * pd[2];
    }
    uint64_t capv = v->zlib ? ((uint64_t)v->size * SPSW__INFLATE_RATIO + SPSW__INFLATE_SLACK) / elem
                            : (uint64_t)v->size;
    if (sum < nvox) return fail(v, SPSW_EFORMAT, "the pieces cannot cover the extent");
    int rc = spsw__read_check_cap((uint64_t)nvox * elem, capv * elem, v->path, "voxel data", v->err, v->errlen);
    if (rc < 0) return rc;
    return spsw__read_check_max(nvox * spsw_dtype_size(spsw__stored_dtype(ft, 0)), o, v->path, v->err,
                                v->errlen);
}

/* Every piece decoded, converted to the stored dtype and copied into its
 * place in whole (dims voxels of the extent ext). */
static int vti_assemble(vti_t *v, const piece_t *pieces, int np, spsw_file_type_t ft, const int ext[6],
                        const int dims[3], void *whole)
{
    const size_t se = spsw_dtype_size(spsw__stored_dtype(ft, 0));
    for (int i = 0; i < np; i++) {
        const piece_t *pc = &pieces[i];
        const arr_t *a = pc->match.present ? &pc->match : &pc->first;
        int pd[3];
        ext_dims(pc->ext, pd);
        size_t pn = (size_t)pd[0] * pd[1] * pd[2];
        void *raw = NULL, *conv = NULL;
        int swap;
        spsw_dtype_t dt;
        int rc = decode_array(v, a, pn, &raw, &swap);
        if (rc == SPSW_OK) rc = spsw__convert_owned(raw, pn, ft, swap, 0, 1.0, 0.0, &conv, &dt);
        if (rc < 0) return rc;
        size_t row = (size_t)pd[0] * se;
        for (int z = 0; z < pd[2]; z++)
            for (int y = 0; y < pd[1]; y++) {
                size_t gx = (size_t)(pc->ext[0] - ext[0]), gy = (size_t)(pc->ext[2] - ext[2] + y),
                       gz = (size_t)(pc->ext[4] - ext[4] + z);
                memcpy((unsigned char *)whole + ((gz * dims[1] + gy) * dims[0] + gx) * se,
                       (unsigned char *)conv + ((size_t)z * pd[1] + y) * row, row);
            }
        free(conv);
    }
    return SPSW_OK;
}

/* The whole file: load, the extent read (one piece smaller than
 * WholeExtent, a parallel writer's piece: just it), the arrays chosen,
 * bounded, assembled. */
int spsw__read_vti(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o,
                   spsw_read_info_t *info, char *err, size_t errlen)
{
    vti_t v;
    piece_t *pieces;
    int np, dims[3];
    int rc = vti_load(&v, path, o, info, &pieces, &np, err, errlen);
    const int *ext = np == 1 ? pieces[0].ext : info->whole_extent;
    const arr_t *a0 = NULL;
    size_t nvox = 0;
    void *whole = NULL;
    if (rc == SPSW_OK) rc = vti_dims(&v, info, ext, dims);
    if (rc == SPSW_OK) rc = vti_choose(&v, pieces, np, o, ext, &a0);
    spsw_file_type_t ft = a0 ? a0->ft : SPSW_FT_NONE;
    if (rc == SPSW_OK) rc = spsw__read_check_dims(dims, 1, &nvox, path, err, errlen);
    if (rc == SPSW_OK) rc = vti_bound(&v, pieces, np, nvox, ft, o);
    if (rc == SPSW_OK && !(whole = calloc(nvox, spsw_dtype_size(spsw__stored_dtype(ft, 0))))) rc = SPSW_ENOMEM;
    if (rc == SPSW_OK) rc = vti_assemble(&v, pieces, np, ft, ext, dims, whole);
    double sp[3];
    if (rc == SPSW_OK) vti_info(info, o, a0, ext, dims, sp);
    else if (a0) snprintf(info->array, sizeof info->array, "%s", a0->name);
    vti_unload(&v, pieces);
    if (rc < 0) {
        free(whole);
        return rc;
    }
    return spsw__read_make_owned(out, spsw__stored_dtype(ft, 0), dims, sp, whole);
}

/* Where the one array's raw appended bytes start in the file (*start),
 * after its block header, which must announce need bytes the file holds. */
static int vti_raw_start(vti_t *v, const arr_t *a, uint64_t need, uint64_t *start)
{
    uint64_t avail = (uint64_t)(v->app_end - v->app);
    if (a->offset > avail || avail - a->offset < (uint64_t)v->hsize)
        return fail(v, SPSW_ETRUNC, "array %s: offset %llu beyond the appended data (%llu bytes)", a->name,
                    (unsigned long long)a->offset, (unsigned long long)avail);
    unsigned char hb[8];
    memcpy(hb, v->app + a->offset, (size_t)v->hsize);
    uint64_t len = 0;
    for (int i = 0; i < v->hsize; i++) {
        int k = spsw__host_big_endian() != v->swap ? i : v->hsize - 1 - i; /* file order: big first if big */
        len = len << 8 | hb[k];
    }
    *start = (uint64_t)(v->app - (const char *)v->map) + a->offset + (uint64_t)v->hsize;
    if (len != need)
        return fail(v, len < need ? SPSW_ETRUNC : SPSW_EFORMAT,
                    "array %s: block header says %llu bytes, the extent needs %llu", a->name,
                    (unsigned long long)len, (unsigned long long)need);
    return spsw__read_check_cap(need, (uint64_t)v->size - *start, v->path, "voxel data", v->err, v->errlen);
}

/* The layout of a .vti for region reading: one piece whose array is raw
 * appended data, uncompressed (anything else: SPSW_EUNSUPPORTED, read the
 * file whole).  The same header checks as spsw__read_vti, and info as it
 * fills it. */
int spsw__vti_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L, spsw_read_info_t *info,
                     char *err, size_t errlen)
{
    vti_t v;
    piece_t *pieces;
    int np, dims[3];
    int rc = vti_load(&v, path, o, info, &pieces, &np, err, errlen);
    const arr_t *a = NULL;
    if (rc == SPSW_OK && np != 1)
        rc = fail(&v, SPSW_EUNSUPPORTED, "region reading of a .vti needs a single piece (%d here): read the "
                  "file whole", np);
    if (rc == SPSW_OK) rc = vti_dims(&v, info, pieces[0].ext, dims);
    if (rc == SPSW_OK) rc = pick_array(&v, &pieces[0], 0, o, &a);
    if (rc == SPSW_OK && (a->format != 2 || v.app_b64 || v.zlib || !v.app))
        rc = fail(&v, SPSW_EUNSUPPORTED, "region reading of a .vti needs raw appended data without "
                  "compression (array '%s' is not): read the file whole", a->name);
    size_t nvox = 0;
    uint64_t start = 0;
    if (rc == SPSW_OK) rc = spsw__read_check_dims(dims, 1, &nvox, path, err, errlen);
    if (rc == SPSW_OK) rc = vti_raw_start(&v, a, (uint64_t)nvox * spsw__file_type_size(a->ft), &start);
    if (rc == SPSW_OK) {
        memset(L, 0, sizeof *L);
        snprintf(L->format, sizeof L->format, "vti");
        snprintf(L->data_path, sizeof L->data_path, "%s", path);
        L->data_off = start;
        L->ft = a->ft;
        L->swap = v.swap && spsw__file_type_size(a->ft) > 1;
        L->slope = 1.0;
        memcpy(L->dims, dims, sizeof dims);
        vti_info(info, o, a, pieces[0].ext, dims, L->sp);
    }
    vti_unload(&v, pieces);
    return rc;
}
