/* Volume readers (.den, NRRD, raw; dispatch to NIfTI and .vti), the helpers
 * they share, and procedural volumes. */
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef SPSW_HAVE_ZLIB
#include <zlib.h>
#endif

#include "internal.h"
#include "io_internal.h"

#define MAX_AXIS SPSW__MAX_AXIS

static void swap_bytes(void *buf, size_t n, size_t elem)
{
    unsigned char *p = buf;
    if (elem == 1) return;
    for (size_t i = 0; i < n; i++, p += elem)
        for (size_t a = 0, b = elem - 1; a < b; a++, b--) {
            unsigned char t = p[a];
            p[a] = p[b];
            p[b] = t;
        }
}

int spsw__read_make_owned(spsw_volume_t **out, spsw_dtype_t dt, const int dims[3], const double sp[3],
                          void *buf)
{
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = dt;
    d.data = buf;
    for (int i = 0; i < 3; i++) {
        d.dims[i] = dims[i];
        d.spacing[i] = sp ? sp[i] : 1.0;
    }
    int rc = spsw_volume_create(out, &d, NULL);
    if (rc < 0) {
        free(buf);
        return rc;
    }
    (*out)->owned = buf; /* buffer from malloc: volumes made here use the default allocator */
    return SPSW_OK;
}

#define make_owned spsw__read_make_owned

static int check_dims(const int dims[3], size_t elem, size_t *bytes, char *err, size_t errlen)
{
    size_t n = elem;
    for (int i = 0; i < 3; i++) {
        if (dims[i] < 2 || dims[i] > MAX_AXIS) {
            spsw__seterr(err, errlen, "volume size %d on axis %d out of range 2..%d", dims[i], i,
                         MAX_AXIS);
            return SPSW_EFORMAT;
        }
        if (spsw__mul_size(n, (size_t)dims[i], &n)) return SPSW_ERANGE;
    }
    *bytes = n;
    return SPSW_OK;
}

int spsw__read_check_dims(const int dims[3], size_t elem, size_t *bytes, const char *path,
                          char *err, size_t errlen)
{
    size_t n = elem;
    for (int i = 0; i < 3; i++) {
        if (dims[i] < 2 || dims[i] > MAX_AXIS) {
            spsw__seterr(err, errlen, "%s: volume size %d on axis %d out of range 2..%d", path,
                         dims[i], i, MAX_AXIS);
            return SPSW_EFORMAT;
        }
        if (spsw__mul_size(n, (size_t)dims[i], &n)) {
            spsw__seterr(err, errlen, "%s: volume %dx%dx%d too large", path, dims[0], dims[1],
                         dims[2]);
            return SPSW_ERANGE;
        }
    }
    *bytes = n;
    return SPSW_OK;
}

int spsw__read_check_cap(uint64_t need, uint64_t cap, const char *path, const char *what,
                         char *err, size_t errlen)
{
    if (need <= cap) return SPSW_OK;
    spsw__seterr(err, errlen, "%s: truncated: header announces %llu bytes of %s but the file can "
                 "hold at most %llu", path, (unsigned long long)need, what, (unsigned long long)cap);
    return SPSW_ETRUNC;
}

int spsw__read_check_max(size_t stored, const spsw_read_opts_t *o, const char *path, char *err,
                         size_t errlen)
{
    if (o && o->max_bytes && stored > o->max_bytes) {
        spsw__seterr(err, errlen, "%s: volume needs %zu bytes, over the limit of %zu (max_bytes)",
                     path, stored, o->max_bytes);
        return SPSW_ERANGE;
    }
    return SPSW_OK;
}

int spsw__open_error(const char *path, char *err, size_t errlen)
{
    if (errno == ENOENT) spsw__seterr(err, errlen, "%s: not found", path);
    else spsw__seterr(err, errlen, "%s: cannot open: %s", path, strerror(errno));
    return SPSW_EIO;
}

/* ---------------------------------------------------------------- file types */
SPSW_API const char *spsw_file_type_name(spsw_file_type_t t)
{
    static const char *names[] = {"none", "uint8", "int8", "uint16", "int16", "uint32", "int32",
                                  "uint64", "int64", "float32", "float64"};
    if ((int)t < 0 || (int)t > (int)SPSW_FT_F64) return "none";
    return names[t];
}

size_t spsw__file_type_size(spsw_file_type_t t)
{
    switch (t) {
    case SPSW_FT_U8: case SPSW_FT_I8: return 1;
    case SPSW_FT_U16: case SPSW_FT_I16: return 2;
    case SPSW_FT_U32: case SPSW_FT_I32: case SPSW_FT_F32: return 4;
    case SPSW_FT_U64: case SPSW_FT_I64: case SPSW_FT_F64: return 8;
    default: return 0;
    }
}

spsw_dtype_t spsw__native_dtype(spsw_file_type_t t)
{
    switch (t) {
    case SPSW_FT_U8: return SPSW_U8;
    case SPSW_FT_I8: return SPSW_I8;
    case SPSW_FT_U16: return SPSW_U16;
    case SPSW_FT_I16: return SPSW_I16;
    case SPSW_FT_U32: return SPSW_U32;
    case SPSW_FT_I32: return SPSW_I32;
    case SPSW_FT_F32: return SPSW_F32;
    case SPSW_FT_F64: return SPSW_F64;
    default: return (spsw_dtype_t)0; /* 64-bit integers, none */
    }
}

spsw_file_type_t spsw__dtype_file_type(spsw_dtype_t dt)
{
    switch (dt) {
    case SPSW_U8: return SPSW_FT_U8;
    case SPSW_I8: return SPSW_FT_I8;
    case SPSW_U16: return SPSW_FT_U16;
    case SPSW_I16: return SPSW_FT_I16;
    case SPSW_U32: return SPSW_FT_U32;
    case SPSW_I32: return SPSW_FT_I32;
    case SPSW_F32: return SPSW_FT_F32;
    case SPSW_F64: return SPSW_FT_F64;
    default: return SPSW_FT_NONE;
    }
}

spsw_dtype_t spsw__stored_dtype(spsw_file_type_t t, int scaled)
{
    spsw_dtype_t dt = spsw__native_dtype(t);
    return scaled || dt == 0 ? SPSW_F32 : dt;
}

static double load_ft(spsw_file_type_t t, const unsigned char *p, int swap)
{
    unsigned char b[8];
    size_t e = spsw__file_type_size(t);
    for (size_t i = 0; i < e; i++) b[i] = swap ? p[e - 1 - i] : p[i];
    switch (t) {
    case SPSW_FT_U8: return b[0];
    case SPSW_FT_I8: return (int8_t)b[0];
    case SPSW_FT_U16: { uint16_t v; memcpy(&v, b, 2); return v; }
    case SPSW_FT_I16: { int16_t v; memcpy(&v, b, 2); return v; }
    case SPSW_FT_U32: { uint32_t v; memcpy(&v, b, 4); return v; }
    case SPSW_FT_I32: { int32_t v; memcpy(&v, b, 4); return v; }
    case SPSW_FT_U64: { uint64_t v; memcpy(&v, b, 8); return (double)v; }
    case SPSW_FT_I64: { int64_t v; memcpy(&v, b, 8); return (double)v; }
    case SPSW_FT_F32: { float v; memcpy(&v, b, 4); return v; }
    case SPSW_FT_F64: { double v; memcpy(&v, b, 8); return v; }
    default: return 0;
    }
}

void spsw__convert(void *dst, spsw_dtype_t dt, const void *src, spsw_file_type_t t, size_t n,
                   int swap, int scaled, double slope, double inter)
{
    const unsigned char *s = src;
    size_t e = spsw__file_type_size(t);
    if (!scaled && spsw__dtype_file_type(dt) == t) { /* native: the file's bytes in host order */
        if (dst != src) memcpy(dst, src, n * e);
        if (swap && e > 1) swap_bytes(dst, n, e);
        return;
    }
    float *d = dst;
    for (size_t i = 0; i < n; i++) {
        double v = load_ft(t, s + i * e, swap);
        if (scaled) v = v * slope + inter;
        d[i] = (float)v;
    }
}

int spsw__convert_owned(void *raw, size_t n, spsw_file_type_t t, int swap, int scaled,
                        double slope, double inter, void **out_buf, spsw_dtype_t *out_dt)
{
    spsw_dtype_t dt = spsw__stored_dtype(t, scaled);
    void *dst = raw;
    if (spsw__dtype_file_type(dt) != t) { /* converted to f32 */
        dst = malloc(n ? n * sizeof(float) : 1); /* n * 4 <= n * elem * 4: checked by the caller */
        if (!dst) {
            free(raw);
            return SPSW_ENOMEM;
        }
    }
    spsw__convert(dst, dt, raw, t, n, swap, scaled, slope, inter);
    if (dst != raw) free(raw);
    *out_buf = dst;
    *out_dt = dt;
    return SPSW_OK;
}

void spsw__info_identity(spsw_read_info_t *info)
{
    for (int i = 0; i < 3; i++) {
        info->origin[i] = 0;
        for (int k = 0; k < 3; k++) info->axes[i][k] = i == k ? 1.0 : 0.0;
    }
}

void spsw__info_axcodes(spsw_read_info_t *info)
{
    static const char pos[] = "RAS", neg[] = "LPI";
    for (int i = 0; i < 3; i++) {
        int best = 0;
        for (int k = 1; k < 3; k++)
            if (fabs(info->axes[i][k]) > fabs(info->axes[i][best])) best = k;
        info->axcodes[i] = info->axes[i][best] < 0 ? neg[best] : pos[best];
    }
    info->axcodes[3] = 0;
}

static int read_exact(FILE *f, void *buf, size_t n, const char *path, char *err, size_t errlen)
{
    size_t got = fread(buf, 1, n, f);
    if (got != n) {
        if (ferror(f)) {
            spsw__seterr(err, errlen, "%s: read error: %s", path, strerror(errno));
            return SPSW_EIO;
        }
        spsw__seterr(err, errlen, "%s: truncated: expected %zu data bytes, found %zu", path, n, got);
        return SPSW_ETRUNC;
    }
    return SPSW_OK;
}

/* fopen(path, "rb"), or NULL with "PATH: cannot open: REASON" in err. */
static FILE *open_rb(const char *path, char *err, size_t errlen)
{
    FILE *f = fopen(path, "rb");
    if (!f) spsw__seterr(err, errlen, "%s: cannot open: %s", path, strerror(errno));
    return f;
}

int spsw__host_big_endian(void)
{
    const uint16_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 0;
}

#define host_big_endian spsw__host_big_endian

/* Bytes left in f from its position (for bounding header sizes before
 * allocating); UINT64_MAX when unknown. */
static uint64_t file_left(FILE *f)
{
    struct stat st;
    long pos = ftell(f);
    if (pos < 0 || fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) return UINT64_MAX;
    return (uint64_t)st.st_size > (uint64_t)pos ? (uint64_t)st.st_size - (uint64_t)pos : 0;
}

/* The bytes voxel bytes at f's position, bounded by what the file holds
 * and opts->max_bytes before anything is allocated, into *buf (malloc'ed).
 * Closes f. */
static int read_voxels(FILE *f, size_t bytes, const char *path, const spsw_read_opts_t *o, void **buf, char *err,
                       size_t errlen)
{
    int rc = spsw__read_check_cap(bytes, file_left(f), path, "voxel data", err, errlen);
    if (rc == SPSW_OK) rc = spsw__read_check_max(bytes, o, path, err, errlen);
    if (rc == SPSW_OK) {
        *buf = malloc(bytes);
        if (!*buf) rc = SPSW_ENOMEM;
    }
    if (rc == SPSW_OK) rc = read_exact(f, *buf, bytes, path, err, errlen);
    fclose(f);
    if (rc < 0) {
        free(*buf);
        *buf = NULL;
    }
    return rc;
}

/* ---------------------------------------------------------------- .den */
/* The 62-byte VolPack header at f's position: dims and the voxel bytes
 * (checked against the header's length field).  f stays open. */
static int den_header(FILE *f, const char *path, int dims[3], size_t *bytes, char *err, size_t errlen)
{
    unsigned char h[62];
    size_t got = fread(h, 1, sizeof h, f);
    if (got != sizeof h) {
        spsw__seterr(err, errlen, "%s: truncated .den header (%zu of 62 bytes)", path, got);
        return got == 0 ? SPSW_EFORMAT : SPSW_ETRUNC;
    }
    if (!((h[0] == 1 && h[1] == 0) || (h[0] == 0 && h[1] == 1))) {
        spsw__seterr(err, errlen, "%s: not a VolPack .den file (bad version field)", path);
        return SPSW_EFORMAT;
    }
    /* little-endian view of the header: fields as written by the file's host
     * (voxels are bytes: nothing to swap) */
    int le = (h[0] == 1);
    for (int i = 0; i < 3; i++) {
        const unsigned char *p = h + 2 + 2 * (24 + i); /* map_len after 8 triples of shorts */
        dims[i] = le ? (p[0] | p[1] << 8) : (p[1] | p[0] << 8);
    }
    const unsigned char *q = h + 58;
    uint32_t len = le ? (uint32_t)(q[0] | q[1] << 8 | q[2] << 16 | (uint32_t)q[3] << 24)
                      : (uint32_t)(q[3] | q[2] << 8 | q[1] << 16 | (uint32_t)q[0] << 24);
    int rc = check_dims(dims, 1, bytes, err, errlen);
    if (rc == SPSW_OK && (size_t)len != *bytes) {
        spsw__seterr(err, errlen, "%s: inconsistent .den header: length %u but %dx%dx%d", path, len,
                     dims[0], dims[1], dims[2]);
        rc = SPSW_EFORMAT;
    }
    return rc;
}

static int read_den(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o, char *err,
                    size_t errlen)
{
    FILE *f = open_rb(path, err, errlen);
    if (!f) return SPSW_EIO;
    int dims[3];
    size_t bytes;
    int rc = den_header(f, path, dims, &bytes, err, errlen);
    if (rc < 0) {
        fclose(f);
        return rc;
    }
    void *buf = NULL;
    rc = read_voxels(f, bytes, path, o, &buf, err, errlen);
    if (rc < 0) return rc;
    return make_owned(out, SPSW_U8, dims, o ? o->spacing : NULL, buf);
}

/* ---------------------------------------------------------------- raw */
/* What the options say a raw file holds: element and voxel bytes
 * (SPSW_EINVAL without dims and a dtype, or for bad dims); then the file
 * opened into *f (at its start). */
static int raw_open(const char *path, const spsw_read_opts_t *o, size_t *elem, size_t *bytes, FILE **f,
                    char *err, size_t errlen)
{
    *f = NULL;
    *elem = o ? spsw_dtype_size(o->dtype) : 0;
    if (!*elem || o->dims[0] == 0) {
        spsw__seterr(err, errlen, "%s: not .den/.nrrd/.nhdr: a raw volume needs dims and a dtype (u8, i8, u16, i16, u32, i32, f32, f64)", path);
        return SPSW_EINVAL;
    }
    int rc = check_dims(o->dims, *elem, bytes, err, errlen);
    if (rc < 0) return rc == SPSW_EFORMAT ? SPSW_EINVAL : rc;
    *f = open_rb(path, err, errlen);
    return *f ? SPSW_OK : SPSW_EIO;
}

static int read_raw(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o, char *err,
                    size_t errlen)
{
    size_t elem, bytes;
    FILE *f;
    int rc = raw_open(path, o, &elem, &bytes, &f, err, errlen);
    if (rc < 0) return rc;
    if (o->header_bytes && fseek(f, (long)o->header_bytes, SEEK_SET) != 0) {
        fclose(f);
        spsw__seterr(err, errlen, "%s: cannot skip %zu header bytes", path, o->header_bytes);
        return SPSW_EIO;
    }
    void *buf = NULL;
    rc = read_voxels(f, bytes, path, o, &buf, err, errlen);
    if (rc < 0) return rc;
    if (o->big_endian != host_big_endian()) swap_bytes(buf, bytes / elem, elem);
    return make_owned(out, o->dtype, o->dims, o->spacing, buf);
}

/* ---------------------------------------------------------------- NRRD */
static char *trim(char *s)
{
    while (isspace((unsigned char)*s)) s++;
    size_t n = strlen(s);
    while (n && isspace((unsigned char)s[n - 1])) s[--n] = 0;
    return s;
}

static int nrrd_type(const char *t, spsw_dtype_t *dt)
{
    static const char *u8[] = {"uchar", "unsigned char", "uint8", "uint8_t", NULL};
    static const char *u16[] = {"ushort", "unsigned short", "unsigned short int", "uint16",
                                "uint16_t", NULL};
    static const char *f32[] = {"float", NULL};
    static const char *i8[] = {"signed char", "int8", "int8_t", NULL};
    static const char *i16[] = {"short", "short int", "signed short", "signed short int", "int16",
                                "int16_t", NULL};
    static const char *i32[] = {"int", "signed int", "int32", "int32_t", NULL};
    static const char *u32[] = {"uint", "unsigned int", "uint32", "uint32_t", NULL};
    static const char *f64[] = {"double", NULL};
    static const struct { const char **names; spsw_dtype_t dt; } tab[] = {
        {u8, SPSW_U8}, {u16, SPSW_U16}, {f32, SPSW_F32}, {i8, SPSW_I8},
        {i16, SPSW_I16}, {i32, SPSW_I32}, {u32, SPSW_U32}, {f64, SPSW_F64}};
    for (size_t k = 0; k < sizeof tab / sizeof tab[0]; k++)
        for (int i = 0; tab[k].names[i]; i++)
            if (!strcmp(t, tab[k].names[i])) { *dt = tab[k].dt; return 0; }
    return -1;
}

#define NRRD_PATH 4096 /* longest path of a detached header's data file */

/* What a NRRD header says (the fields spsw reads). */
typedef struct {
    spsw_dtype_t dt;
    int have_type, dim, dims[3], gzip, big;
    long long byte_skip, line_skip;
    double sp[3];
    char datafile[2048];
} nrrd_hdr_t;

/* One "key: value" line of the header into h.  0 or a status (err set). */
static int nrrd_field(const char *path, int ln, const char *key, const char *val, nrrd_hdr_t *h, char *err,
                      size_t errlen)
{
    int rc = SPSW_OK;
    if (!strcmp(key, "type")) {
        if (nrrd_type(val, &h->dt)) {
            rc = SPSW_EUNSUPPORTED;
            spsw__seterr(err, errlen, "%s: NRRD type '%s' not supported (uint8, int8, uint16, int16, uint32, int32, float, double)",
                         path, val);
            return rc;
        }
        h->have_type = 1;
    } else if (!strcmp(key, "dimension")) {
        h->dim = atoi(val);
    } else if (!strcmp(key, "sizes")) {
        if (sscanf(val, "%d %d %d", &h->dims[0], &h->dims[1], &h->dims[2]) != 3) {
            rc = SPSW_EFORMAT;
            spsw__seterr(err, errlen, "%s: bad sizes '%s'", path, val);
            return rc;
        }
    } else if (!strcmp(key, "encoding")) {
        if (!strcmp(val, "raw")) h->gzip = 0;
        else if (!strcmp(val, "gzip") || !strcmp(val, "gz")) h->gzip = 1;
        else {
            rc = SPSW_EUNSUPPORTED;
            spsw__seterr(err, errlen, "%s: NRRD encoding '%s' not supported (raw, gzip)", path,
                         val);
            return rc;
        }
    } else if (!strcmp(key, "endian")) {
        h->big = !strcmp(val, "big");
    } else if (!strcmp(key, "spacings")) {
        double a, b, c;
        if (sscanf(val, "%lf %lf %lf", &a, &b, &c) == 3 && a > 0 && b > 0 && c > 0) {
            h->sp[0] = a; h->sp[1] = b; h->sp[2] = c;
        }
    } else if (!strcmp(key, "space directions")) {
        double v[9];
        if (sscanf(val, " (%lf,%lf,%lf) (%lf,%lf,%lf) (%lf,%lf,%lf)", &v[0], &v[1], &v[2], &v[3],
                   &v[4], &v[5], &v[6], &v[7], &v[8]) == 9)
            for (int i = 0; i < 3; i++) {
                double n = sqrt(v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] +
                                v[3 * i + 2] * v[3 * i + 2]);
                if (n > 0) h->sp[i] = n;
            }
    } else if (!strcmp(key, "byte skip") || !strcmp(key, "line skip")) {
        /* bounded by the file size below; here only a valid number */
        char *end;
        errno = 0;
        long long v = strtoll(val, &end, 10);
        if (end == val || *end || errno == ERANGE) {
            rc = SPSW_EFORMAT;
            spsw__seterr(err, errlen, "%s:%d: bad %s '%s'", path, ln, key, val);
            return rc;
        }
        if (key[0] == 'b') h->byte_skip = v;
        else h->line_skip = v;
    } else if (!strcmp(key, "data file") || !strcmp(key, "datafile")) {
        if (strlen(val) >= sizeof h->datafile - 1) {
            rc = SPSW_EFORMAT;
            return rc;
        }
        strcpy(h->datafile, val);
    }
    return rc;
}

/* The header, from the line after the magic to the blank line that ends it. */
static int nrrd_header(FILE *f, const char *path, nrrd_hdr_t *h, char *err, size_t errlen)
{
    char line[4096];
    memset(h, 0, sizeof *h);
    h->sp[0] = h->sp[1] = h->sp[2] = 1;
    if (!fgets(line, sizeof line, f) || strncmp(line, "NRRD000", 7) != 0) {
        spsw__seterr(err, errlen, "%s: not a NRRD file (no NRRD000x magic)", path);
        return SPSW_EFORMAT;
    }
    int ln = 1;
    while (fgets(line, sizeof line, f)) {
        ln++;
        if (strchr(line, '\n') == NULL && !feof(f)) {
            spsw__seterr(err, errlen, "%s:%d: header line too long", path, ln);
            return SPSW_EFORMAT;
        }
        char *s = trim(line);
        if (*s == 0) break; /* end of header */
        if (*s == '#') continue;
        char *colon = strstr(s, ":=");
        if (colon) continue; /* key/value pairs: ignored */
        colon = strchr(s, ':');
        if (!colon) {
            spsw__seterr(err, errlen, "%s:%d: malformed header line", path, ln);
            return SPSW_EFORMAT;
        }
        *colon = 0;
        int rc = nrrd_field(path, ln, trim(s), trim(colon + 1), h, err, errlen);
        if (rc < 0) return rc;
    }
    if (!h->have_type || h->dim != 3) {
        spsw__seterr(err, errlen, "%s: NRRD header needs type and dimension: 3", path);
        return SPSW_EFORMAT;
    }
    if (h->byte_skip < 0 || h->line_skip < 0) {
        spsw__seterr(err, errlen, "%s: negative byte/line skip not supported", path);
        return SPSW_EUNSUPPORTED;
    }
    return SPSW_OK;
}

/* A detached header: close *f, open the data file it names (a regular file
 * only: a FIFO or a device could block the reader or feed it without end)
 * into *f, its path into dpath. */
static int nrrd_open_data(const char *path, const nrrd_hdr_t *h, FILE **f, char *dpath, size_t cap, char *err,
                          size_t errlen)
{
    fclose(*f);
    *f = NULL;
    if (!strcmp(h->datafile, "LIST") || strchr(h->datafile, '%')) {
        spsw__seterr(err, errlen, "%s: multi-file NRRD data not supported", path);
        return SPSW_EUNSUPPORTED;
    }
    if (h->datafile[0] == '/') snprintf(dpath, cap, "%s", h->datafile);
    else {
        const char *slash = strrchr(path, '/');
        int dl = slash ? (int)(slash - path + 1) : 0;
        snprintf(dpath, cap, "%.*s%s", dl, path, h->datafile);
    }
    struct stat dst;
    if (stat(dpath, &dst) == 0 && !S_ISREG(dst.st_mode)) {
        spsw__seterr(err, errlen, "%s: data file %s is not a regular file", path, dpath);
        return SPSW_EUNSUPPORTED;
    }
    *f = fopen(dpath, "rb");
    if (!*f) {
        spsw__seterr(err, errlen, "%s: cannot open data file %s: %s", path, dpath, strerror(errno));
        return SPSW_EIO;
    }
    return SPSW_OK;
}

/* A NRRD file opened for its data (the common start of read_nrrd and
 * layout_nrrd): the header, the voxel bytes (checked), and the file that
 * holds the data (a detached header's data file), positioned after the
 * header.  f is NULL when it could not be opened; src names it. */
typedef struct nrrd_file {
    nrrd_hdr_t h;
    FILE *f;
    const char *src;
    size_t bytes, elem;
    char dpath[NRRD_PATH];
} nrrd_file_t;

static int nrrd_open(const char *path, nrrd_file_t *n, char *err, size_t errlen)
{
    memset(n, 0, sizeof *n);
    n->src = path;
    n->f = open_rb(path, err, errlen);
    if (!n->f) return SPSW_EIO;
    int rc = nrrd_header(n->f, path, &n->h, err, errlen);
    n->elem = spsw_dtype_size(n->h.dt);
    if (rc == SPSW_OK) rc = check_dims(n->h.dims, n->elem, &n->bytes, err, errlen);
    if (rc == SPSW_OK && n->h.datafile[0]) {
        rc = nrrd_open_data(path, &n->h, &n->f, n->dpath, sizeof n->dpath, err, errlen);
        n->src = n->dpath;
    }
    return rc;
}

/* Skip the header's line and byte skips, then check that the data (bytes;
 * gzip: what the rest of the file can inflate to) is there.  Every skipped
 * line takes at least one byte, every skipped byte one: a skip beyond what
 * the file holds is a truncated file, found before reading or allocating. */
static int nrrd_skip(FILE *f, const char *src, const nrrd_hdr_t *h, size_t bytes, const spsw_read_opts_t *o,
                     char *err, size_t errlen)
{
    uint64_t left = file_left(f);
    if ((uint64_t)h->line_skip > left) {
        spsw__seterr(err, errlen, "%s: truncated: line skip %lld but %llu bytes left", src, h->line_skip,
                     (unsigned long long)left);
        return SPSW_ETRUNC;
    }
    for (long long i = 0; i < h->line_skip; i++) {
        int c;
        while ((c = fgetc(f)) != EOF && c != '\n') {}
        if (c == EOF) {
            spsw__seterr(err, errlen, "%s: truncated: the file ends within line skip %lld", src, h->line_skip);
            return SPSW_ETRUNC;
        }
    }
    if (!h->gzip && h->byte_skip) {
        left = file_left(f);
        if ((uint64_t)h->byte_skip > left) {
            spsw__seterr(err, errlen, "%s: truncated: byte skip %lld but %llu bytes left", src, h->byte_skip,
                         (unsigned long long)left);
            return SPSW_ETRUNC;
        }
        if (fseeko(f, (off_t)h->byte_skip, SEEK_CUR) != 0) {
            spsw__seterr(err, errlen, "%s: cannot skip %lld bytes", src, h->byte_skip);
            return SPSW_EIO;
        }
    }
    left = file_left(f);
    if (h->gzip && left != UINT64_MAX)
        left = left > (UINT64_MAX - SPSW__INFLATE_SLACK) / SPSW__INFLATE_RATIO
                   ? UINT64_MAX : left * SPSW__INFLATE_RATIO + SPSW__INFLATE_SLACK;
    uint64_t need = bytes;
    if (h->gzip) need = (uint64_t)h->byte_skip > UINT64_MAX - need ? UINT64_MAX : need + (uint64_t)h->byte_skip;
    int rc = spsw__read_check_cap(need, left, src, "voxel data", err, errlen);
    if (rc == SPSW_OK) rc = spsw__read_check_max(bytes, o, src, err, errlen);
    return rc;
}

/* The gzip-encoded data from f's position (after the byte skip of the
 * inflated stream) into buf; closes f. */
static int nrrd_read_gzip(FILE *f, const char *src, long long byte_skip, void *buf, size_t bytes, char *err,
                          size_t errlen)
{
    int rc = SPSW_OK;
#ifdef SPSW_HAVE_ZLIB
    long pos = ftell(f);
    FILE *g = fopen(src, "rb");
    fclose(f);
    gzFile z = NULL;
    if (g && fseek(g, pos, SEEK_SET) == 0) z = gzdopen(dup(fileno(g)), "rb");
    if (g) fclose(g);
    if (!z) {
        rc = SPSW_EIO;
        spsw__seterr(err, errlen, "%s: cannot open gzip stream", src);
    } else {
        if (byte_skip && gzseek(z, (z_off_t)byte_skip, SEEK_SET) != (z_off_t)byte_skip) {
            gzclose(z);
            z = NULL;
            rc = SPSW_ETRUNC;
            spsw__seterr(err, errlen, "%s: gzip data ends within byte skip %lld", src, byte_skip);
        }
    }
    if (z) {
        size_t done = 0;
        while (done < bytes) {
            unsigned chunk = (bytes - done) > (1u << 30) ? (1u << 30) : (unsigned)(bytes - done);
            int n = gzread(z, (char *)buf + done, chunk);
            if (n <= 0) break;
            done += (size_t)n;
        }
        int zerr = 0;
        const char *zmsg = gzerror(z, &zerr);
        if (done != bytes) {
            rc = zerr < 0 ? SPSW_EFORMAT : SPSW_ETRUNC;
            spsw__seterr(err, errlen, "%s: gzip data %s: got %zu of %zu bytes", src,
                         zerr < 0 ? zmsg : "truncated", done, bytes);
        }
        gzclose(z);
    }
#else
    (void)byte_skip;
    (void)buf;
    (void)bytes;
    fclose(f);
    rc = SPSW_EUNSUPPORTED;
    spsw__seterr(err, errlen, "%s: gzip NRRD needs spsw built with zlib", src);
#endif
    return rc;
}

/* A NRRD file (attached or detached header, raw or gzip): header, data
 * file, skips, then the voxels. */
static int read_nrrd(spsw_volume_t **out, const char *path, const spsw_read_opts_t *o, char *err,
                     size_t errlen)
{
    nrrd_file_t n;
    int rc = nrrd_open(path, &n, err, errlen);
    if (rc == SPSW_OK) rc = nrrd_skip(n.f, n.src, &n.h, n.bytes, o, err, errlen);
    void *buf = rc == SPSW_OK ? malloc(n.bytes) : NULL;
    if (rc == SPSW_OK && !buf) rc = SPSW_ENOMEM;
    if (rc < 0) {
        if (n.f) fclose(n.f);
        return rc;
    }
    if (!n.h.gzip) {
        rc = read_exact(n.f, buf, n.bytes, n.src, err, errlen);
        fclose(n.f);
    } else {
        rc = nrrd_read_gzip(n.f, n.src, n.h.byte_skip, buf, n.bytes, err, errlen);
    }
    if (rc < 0) {
        free(buf);
        return rc;
    }
    if (n.elem > 1 && n.h.big != host_big_endian()) swap_bytes(buf, n.bytes / n.elem, n.elem);
    if (o && o->spacing[0] > 0) memcpy(n.h.sp, o->spacing, sizeof n.h.sp);
    return make_owned(out, n.h.dt, n.h.dims, n.h.sp, buf);
}

static int ends_with(const char *s, const char *suf)
{
    size_t a = strlen(s), b = strlen(suf);
    if (a < b) return 0;
    for (size_t i = 0; i < b; i++)
        if (tolower((unsigned char)s[a - b + i]) != suf[i]) return 0;
    return 1;
}

/* Does path name a NIfTI/Analyze file?  ".img" only when no raw options
 * are given (a raw .img with --dims stays raw). */
static int is_nifti_path(const char *path, const spsw_read_opts_t *o)
{
    if (ends_with(path, ".nii") || ends_with(path, ".nii.gz") || ends_with(path, ".hdr") ||
        ends_with(path, ".hdr.gz"))
        return 1;
    if (ends_with(path, ".img") || ends_with(path, ".img.gz")) return !o || o->dims[0] == 0;
    return 0;
}

typedef enum { FMT_RAW, FMT_DEN, FMT_NRRD, FMT_NIFTI, FMT_VTI } file_format_t;

/* The reader of path, by its extension (the full readers and the layouts
 * choose alike); anything else is raw. */
static file_format_t path_format(const char *path, const spsw_read_opts_t *o)
{
    if (ends_with(path, ".den")) return FMT_DEN;
    if (ends_with(path, ".nrrd") || ends_with(path, ".nhdr")) return FMT_NRRD;
    if (is_nifti_path(path, o)) return FMT_NIFTI;
    if (ends_with(path, ".vti")) return FMT_VTI;
    return FMT_RAW;
}

void spsw__info_plain(spsw_read_info_t *info, const char *format, spsw_file_type_t ft, spsw_dtype_t dt,
                      const int dims[3], const double sp[3])
{
    snprintf(info->format, sizeof info->format, "%s", format);
    info->file_type = ft;
    info->dtype = dt;
    for (int i = 0; i < 3; i++) {
        info->dims[i] = dims[i];
        info->spacing[i] = sp[i];
    }
    info->scl_slope = 1.0;
}

/* info of a format without orientation (.den, raw, NRRD): identity axes. */
static void info_unoriented(spsw_read_info_t *info, const char *format, spsw_file_type_t ft, spsw_dtype_t dt,
                            const int dims[3], const double sp[3])
{
    spsw__info_plain(info, format, ft, dt, dims, sp);
    spsw__info_identity(info);
    snprintf(info->orient_source, sizeof info->orient_source, "none");
}

/* ---------------------------------------------------------------- layouts */
/* The layouts of .den, raw and NRRD files for region reading: the same
 * header checks as read_den, read_raw and read_nrrd, then the data's
 * position instead of the data. */
static void layout_init(spsw__layout_t *L, const char *format, const char *data_path)
{
    memset(L, 0, sizeof *L);
    snprintf(L->format, sizeof L->format, "%s", format);
    snprintf(L->data_path, sizeof L->data_path, "%s", data_path);
    L->slope = 1.0;
    for (int i = 0; i < 3; i++) L->sp[i] = 1.0;
}

static int layout_den(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L, char *err,
                      size_t errlen)
{
    FILE *f = open_rb(path, err, errlen);
    if (!f) return SPSW_EIO;
    layout_init(L, "den", path);
    size_t bytes;
    int rc = den_header(f, path, L->dims, &bytes, err, errlen);
    if (rc == SPSW_OK) rc = spsw__read_check_cap(bytes, file_left(f), path, "voxel data", err, errlen);
    fclose(f);
    L->ft = SPSW_FT_U8;
    L->data_off = 62;
    if (o && o->spacing[0] > 0) memcpy(L->sp, o->spacing, sizeof L->sp);
    return rc;
}

static int layout_raw(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L, char *err,
                      size_t errlen)
{
    size_t elem, bytes;
    FILE *f;
    int rc = raw_open(path, o, &elem, &bytes, &f, err, errlen);
    if (rc < 0) return rc;
    uint64_t left = file_left(f);
    fclose(f);
    if (left == UINT64_MAX) {
        spsw__seterr(err, errlen, "%s: not a regular file", path);
        return SPSW_EIO;
    }
    uint64_t hb = o->header_bytes;
    rc = spsw__read_check_cap(bytes, left > hb ? left - hb : 0, path, "voxel data", err, errlen);
    if (rc < 0) return rc;
    layout_init(L, "raw", path);
    L->ft = spsw__dtype_file_type(o->dtype);
    L->swap = elem > 1 && o->big_endian != host_big_endian();
    L->data_off = hb;
    memcpy(L->dims, o->dims, sizeof L->dims);
    for (int i = 0; i < 3; i++) L->sp[i] = o->spacing[i] > 0 ? o->spacing[i] : 1.0;
    return SPSW_OK;
}

static int layout_nrrd(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L, char *err,
                       size_t errlen)
{
    nrrd_file_t n;
    int rc = nrrd_open(path, &n, err, errlen);
    if (rc == SPSW_OK && file_left(n.f) == UINT64_MAX) {
        spsw__seterr(err, errlen, "%s: not a regular file", n.src);
        rc = SPSW_EIO;
    }
    if (rc == SPSW_OK) rc = nrrd_skip(n.f, n.src, &n.h, n.bytes, NULL, err, errlen);
    long pos = rc == SPSW_OK ? ftell(n.f) : -1;
    if (rc == SPSW_OK && pos < 0) {
        spsw__seterr(err, errlen, "%s: cannot tell the data offset", n.src);
        rc = SPSW_EIO;
    }
    if (n.f) fclose(n.f);
    if (rc < 0) return rc;
#ifndef SPSW_HAVE_ZLIB
    if (n.h.gzip) {
        spsw__seterr(err, errlen, "%s: gzip NRRD needs spsw built with zlib", n.src);
        return SPSW_EUNSUPPORTED;
    }
#endif
    layout_init(L, "nrrd", n.src);
    L->ft = spsw__dtype_file_type(n.h.dt);
    L->swap = n.elem > 1 && n.h.big != host_big_endian();
    L->gzip = n.h.gzip;
    L->data_off = (uint64_t)pos;
    L->gz_skip = n.h.gzip ? (uint64_t)n.h.byte_skip : 0;
    memcpy(L->dims, n.h.dims, sizeof L->dims);
    memcpy(L->sp, n.h.sp, sizeof L->sp);
    if (o && o->spacing[0] > 0) memcpy(L->sp, o->spacing, sizeof L->sp);
    return SPSW_OK;
}

int spsw__read_layout(const char *path, const spsw_read_opts_t *o, spsw__layout_t *L,
                      spsw_read_info_t *info, char *err, size_t errlen)
{
    spsw_read_info_t scratch;
    if (!info) info = &scratch;
    memset(info, 0, sizeof *info);
    if (err && errlen) err[0] = 0;
    if (!path || !L) {
        spsw__seterr(err, errlen, "NULL argument");
        return SPSW_EINVAL;
    }
    int rc;
    switch (path_format(path, o)) {
    case FMT_NIFTI: return spsw__nifti_layout(path, o, L, info, err, errlen);
    case FMT_VTI: return spsw__vti_layout(path, o, L, info, err, errlen);
    case FMT_DEN: rc = layout_den(path, o, L, err, errlen); break;
    case FMT_NRRD: rc = layout_nrrd(path, o, L, err, errlen); break;
    default: rc = layout_raw(path, o, L, err, errlen); break;
    }
    if (rc < 0) return rc;
    info_unoriented(info, L->format, L->ft, spsw__stored_dtype(L->ft, 0), L->dims, L->sp);
    return SPSW_OK;
}

SPSW_API int spsw_volume_read_info(spsw_volume_t **out, const char *path,
                                   const spsw_read_opts_t *opts, spsw_read_info_t *info,
                                   char *err, size_t errlen)
{
    spsw_read_info_t scratch;
    if (err && errlen) err[0] = 0;
    if (!info) info = &scratch;
    memset(info, 0, sizeof *info);
    if (!out || !path) {
        spsw__seterr(err, errlen, "NULL argument");
        return SPSW_EINVAL;
    }
    *out = NULL;
    int rc;
    const char *fmt;
    switch (path_format(path, opts)) {
    case FMT_NIFTI: return spsw__read_nifti(out, path, opts, info, err, errlen);
    case FMT_VTI: return spsw__read_vti(out, path, opts, info, err, errlen);
    case FMT_DEN:
        rc = read_den(out, path, opts, err, errlen);
        fmt = "den";
        break;
    case FMT_NRRD:
        rc = read_nrrd(out, path, opts, err, errlen);
        fmt = "nrrd";
        break;
    default:
        rc = read_raw(out, path, opts, err, errlen);
        fmt = "raw";
        break;
    }
    if (rc == SPSW_OK)
        info_unoriented(info, fmt, spsw__dtype_file_type((*out)->dtype), (*out)->dtype, (*out)->dims,
                        (*out)->spacing);
    return rc;
}

SPSW_API int spsw_volume_read(spsw_volume_t **out, const char *path, const spsw_read_opts_t *opts,
                              char *err, size_t errlen)
{
    return spsw_volume_read_info(out, path, opts, NULL, err, errlen);
}

SPSW_API int spsw_volume_read_alloc(spsw_volume_t **out, const char *path, const spsw_read_opts_t *opts,
                                    const spsw_allocator_t *alloc, spsw_read_info_t *info, char *err,
                                    size_t errlen)
{
    if (!spsw__alloc_or_null(alloc)) return spsw_volume_read_info(out, path, opts, info, err, errlen);
    if (out) *out = NULL;
    spsw_volume_t *tmp = NULL;
    int rc = spsw_volume_read_info(&tmp, path, opts, info, err, errlen);
    if (rc) return rc;
    /* the reader's buffers are malloc'ed: move the volume into alloc's memory */
    spsw_volume_desc_t d;
    spsw_volume_get_desc(tmp, &d);
    d.copy = 1;
    rc = spsw_volume_create(out, &d, alloc);
    spsw_volume_destroy(tmp);
    if (rc) spsw__seterr(err, errlen, "%s: cannot copy the volume into the allocator's memory: %s", path,
                         spsw_strerror(rc));
    return rc;
}

/* ---------------------------------------------------------------- synthetic */
static float ml_value(double x, double y, double z)
{
    const double fm = 6.0, alpha = 0.25;
    double r = sqrt(x * x + y * y);
    double rho = cos(2.0 * M_PI * fm * cos(M_PI * r / 2.0));
    return (float)((1.0 - sin(M_PI * z / 2.0) + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha)));
}

static double smooth01(double e0, double e1, double x)
{
    double t = (x - e0) / (e1 - e0);
    t = t < 0 ? 0 : (t > 1 ? 1 : t);
    return t * t * (3 - 2 * t);
}

SPSW_API int spsw_volume_synthetic(spsw_volume_t **out, const char *name, int n,
                                   const spsw_allocator_t *alloc)
{
    if (!out || !name) return SPSW_EINVAL;
    *out = NULL;
    char base[64];
    const char *colon = strchr(name, ':');
    size_t bl = colon ? (size_t)(colon - name) : strlen(name);
    if (bl >= sizeof base) return SPSW_EINVAL;
    memcpy(base, name, bl);
    base[bl] = 0;
    if (colon) {
        char *end;
        long v = strtol(colon + 1, &end, 10);
        if (*end || end == colon + 1) return SPSW_EINVAL;
        if (v < 2 || v > 2048) return SPSW_ERANGE;
        n = (int)v;
    }
    int kind = !strcmp(base, "marschner-lobb") ? 0 : !strcmp(base, "sphere") ? 1 : !strcmp(base, "blobs") ? 2 : -1;
    if (kind < 0) return SPSW_EINVAL;
    if (n <= 0) n = kind == 0 ? 41 : kind == 1 ? 64 : 128;
    if (n < 2 || n > 2048) return SPSW_ERANGE;
    spsw_dtype_t dt = kind == 0 ? SPSW_F32 : SPSW_U8;
    size_t elem = spsw_dtype_size(dt), total;
    if (spsw__mul_size((size_t)n * (size_t)n, (size_t)n * elem, &total)) return SPSW_ERANGE;
    void *buf = spsw__alloc(alloc, total);
    if (!buf) return SPSW_ENOMEM;
    double c[8][4];
    if (kind == 2) {
        uint32_t s = 12345u;
        for (int b = 0; b < 8; b++)
            for (int a = 0; a < 4; a++) {
                s = s * 1664525u + 1013904223u;
                c[b][a] = (double)(s >> 8) / (double)(1u << 24);
            }
    }
    double h = 2.0 / (n - 1);
    for (int z = 0; z < n; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++) {
                double px = -1 + h * x, py = -1 + h * y, pz = -1 + h * z;
                size_t i = ((size_t)z * n + y) * n + x;
                if (kind == 0) {
                    ((float *)buf)[i] = ml_value(px, py, pz);
                } else if (kind == 1) {
                    double r = sqrt(px * px + py * py + pz * pz);
                    double v = 150.0 * (1.0 - smooth01(0.6, 0.8, r)) + 100.0 * (1.0 - smooth01(0.2, 0.35, r));
                    ((uint8_t *)buf)[i] = (uint8_t)(v > 255 ? 255 : v);
                } else {
                    double v = 0;
                    for (int b = 0; b < 8; b++) {
                        double dx = px - (c[b][0] * 1.2 - 0.6), dy = py - (c[b][1] * 1.2 - 0.6),
                               dz = pz - (c[b][2] * 1.2 - 0.6), w = 0.08 + 0.15 * c[b][3];
                        v += exp(-(dx * dx + dy * dy + dz * dz) / (2 * w * w));
                    }
                    v = 255.0 * (v > 1 ? 1 : v);
                    ((uint8_t *)buf)[i] = (uint8_t)v;
                }
            }
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = dt;
    d.data = buf;
    d.dims[0] = d.dims[1] = d.dims[2] = n;
    int rc = spsw_volume_create(out, &d, alloc);
    if (rc < 0) {
        spsw__free(alloc, buf);
        return rc;
    }
    (*out)->owned = buf;
    return SPSW_OK;
}
