/* PNG encoder (8-bit RGBA).  zlib-compressed when built with zlib; stored
 * deflate blocks otherwise. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef SPSW_HAVE_ZLIB
#include <zlib.h>
#endif

#include "internal.h"

typedef struct {
    uint8_t *p;
    size_t n, cap;
    int oom;
} buf_t;

static void put(buf_t *b, const void *d, size_t n)
{
    if (b->oom || n == 0) return;
    if (b->n + n > b->cap) {
        size_t c = b->cap ? b->cap : 4096;
        while (c < b->n + n) c *= 2;
        uint8_t *q = realloc(b->p, c);
        if (!q) { b->oom = 1; return; }
        b->p = q;
        b->cap = c;
    }
    memcpy(b->p + b->n, d, n);
    b->n += n;
}

static void put32(buf_t *b, uint32_t v)
{
    uint8_t q[4] = {(uint8_t)(v >> 24), (uint8_t)(v >> 16), (uint8_t)(v >> 8), (uint8_t)v};
    put(b, q, 4);
}

static uint32_t crc_update(const uint32_t *tab, uint32_t c, const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n; i++) c = tab[(c ^ p[i]) & 0xff] ^ (c >> 8);
    return c;
}

static void chunk(buf_t *b, const uint32_t *tab, const char *type, const uint8_t *d, size_t n)
{
    put32(b, (uint32_t)n);
    size_t start = b->n;
    put(b, type, 4);
    put(b, d, n);
    if (b->oom) return;
    uint32_t c = crc_update(tab, 0xffffffffu, b->p + start, n + 4);
    put32(b, c ^ 0xffffffffu);
}

SPSW_API int spsw_encode_png(const uint8_t *rgba8, int width, int height, size_t stride, uint8_t **out,
                             size_t *out_len)
{
    if (!rgba8 || !out || !out_len || width < 1 || height < 1 || width > 65535 || height > 65535 ||
        stride < 4 * (size_t)width)
        return SPSW_EINVAL;
    *out = NULL;
    *out_len = 0;
    uint32_t tab[256];
    for (uint32_t n = 0; n < 256; n++) {
        uint32_t c = n;
        for (int k = 0; k < 8; k++) c = c & 1 ? 0xedb88320u ^ (c >> 1) : c >> 1;
        tab[n] = c;
    }
    const size_t row = 4 * (size_t)width + 1, raw_n = row * (size_t)height;
    uint8_t *raw = malloc(raw_n);
    if (!raw) return SPSW_ENOMEM;
    for (int y = 0; y < height; y++) {
        uint8_t *r = raw + row * (size_t)y;
        const uint8_t *s = rgba8 + stride * (size_t)y;
        /* filter 1 (Sub): smaller files for smooth images */
        r[0] = 1;
        for (size_t i = 0; i < 4 * (size_t)width; i++) r[1 + i] = (uint8_t)(s[i] - (i >= 4 ? s[i - 4] : 0));
    }
    buf_t z = {0};
#ifdef SPSW_HAVE_ZLIB
    uLongf zn = compressBound((uLong)raw_n);
    z.p = malloc(zn);
    if (!z.p) { free(raw); return SPSW_ENOMEM; }
    if (compress2(z.p, &zn, raw, (uLong)raw_n, 6) != Z_OK) { free(raw); free(z.p); return SPSW_ENOMEM; }
    z.n = zn;
#else
    /* zlib stream of stored blocks */
    uint8_t hdr[2] = {0x78, 0x01};
    put(&z, hdr, 2);
    size_t pos = 0;
    while (pos < raw_n || raw_n == 0) {
        size_t n = raw_n - pos > 65535 ? 65535 : raw_n - pos;
        uint8_t bh[5] = {(uint8_t)(pos + n == raw_n), (uint8_t)n, (uint8_t)(n >> 8), (uint8_t)~n,
                         (uint8_t)(~n >> 8)};
        put(&z, bh, 5);
        put(&z, raw + pos, n);
        pos += n;
        if (raw_n == 0) break;
    }
    uint32_t s1 = 1, s2 = 0;
    for (size_t i = 0; i < raw_n; i++) {
        s1 = (s1 + raw[i]) % 65521u;
        s2 = (s2 + s1) % 65521u;
    }
    put32(&z, (s2 << 16) | s1);
#endif
    free(raw);
    if (z.oom) { free(z.p); return SPSW_ENOMEM; }
    buf_t b = {0};
    static const uint8_t sig[8] = {137, 80, 78, 71, 13, 10, 26, 10};
    put(&b, sig, 8);
    uint8_t ihdr[13] = {(uint8_t)(width >> 24), (uint8_t)(width >> 16), (uint8_t)(width >> 8), (uint8_t)width,
                        (uint8_t)(height >> 24), (uint8_t)(height >> 16), (uint8_t)(height >> 8), (uint8_t)height,
                        8, 6, 0, 0, 0};
    chunk(&b, tab, "IHDR", ihdr, 13);
    chunk(&b, tab, "IDAT", z.p, z.n);
    chunk(&b, tab, "IEND", NULL, 0);
    free(z.p);
    if (b.oom) { free(b.p); return SPSW_ENOMEM; }
    *out = b.p;
    *out_len = b.n;
    return SPSW_OK;
}

SPSW_API int spsw_write_png(const char *path, const uint8_t *rgba8, int width, int height, size_t stride)
{
    if (!path) return SPSW_EINVAL;
    uint8_t *png;
    size_t n;
    int rc = spsw_encode_png(rgba8, width, height, stride, &png, &n);
    if (rc < 0) return rc;
    FILE *f = fopen(path, "wb");
    if (!f) {
        int e = errno;
        free(png);
        errno = e; /* the caller's strerror names the cause */
        return SPSW_EIO;
    }
    size_t w = fwrite(png, 1, n, f);
    int e = w != n ? errno : 0;
    int cl = fclose(f);
    if (cl != 0 && !e) e = errno;
    free(png);
    if (w != n || cl != 0) {
        errno = e ? e : EIO;
        return SPSW_EIO;
    }
    return SPSW_OK;
}

SPSW_API void spsw_free(void *p) { free(p); }
