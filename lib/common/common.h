/* lib/common: helpers every spsw library needs, written once.
 *
 * Compiled into each library (libspsw, libspsw-gl, libspsw-net) with hidden
 * visibility, so no library exports them and none depends on another's
 * internals.  Symbols are spsw__*.  Not installed. */
#ifndef SPSW_COMMON_H
#define SPSW_COMMON_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include "spsw.h"

/* ---- allocation: the one policy of every spsw object
 *
 * An object created with an allocator keeps a copy of it and takes all its
 * memory from it; NULL (or an allocator whose alloc is NULL) means
 * malloc/free.  alloc must return NULL on failure.  free may be NULL: the
 * memory is then the allocator owner's to release (an arena), and spsw
 * never frees it.  Sizes of 0 allocate 1 byte, so success is never NULL. */
void *spsw__alloc(const spsw_allocator_t *a, size_t size);
void *spsw__calloc(const spsw_allocator_t *a, size_t n, size_t size); /* overflow-checked */
void spsw__free(const spsw_allocator_t *a, void *p);
/* dst becomes src, or all zero (malloc/free) when src is NULL or has no alloc. */
void spsw__alloc_copy(spsw_allocator_t *dst, const spsw_allocator_t *src);
/* The allocator to pass on: a, or NULL when a means malloc/free. */
const spsw_allocator_t *spsw__alloc_or_null(const spsw_allocator_t *a);

/* Overflow-checked size arithmetic: 0 on success, -1 on overflow. */
int spsw__mul_size(size_t a, size_t b, size_t *out);
int spsw__add_size(size_t a, size_t b, size_t *out);

/* ---- clocks */
/* Monotonic milliseconds (CLOCK_MONOTONIC). */
double spsw__now_ms(void);
/* Sleep ms milliseconds (nothing for ms <= 0). */
void spsw__sleep_ms(double ms);

/* ---- error buffers */
/* snprintf into an optional caller's buffer (err NULL or errlen 0: nothing). */
void spsw__seterr(char *err, size_t errlen, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* vsnprintf into an object's own message buffer through a temporary, so the
 * arguments may point into buf itself ("frame 3: %s", buf). */
void spsw__vsetmsg(char *buf, size_t cap, const char *fmt, va_list ap);

/* ---- rect geometry */
/* Rect geometry in 64-bit (issue 14): a rect is valid when w, h >= 0 and
 * its far corner x + w, y + h is representable as an int (so x = INT32_MAX,
 * w = 1 is refused instead of wrapping).  Empty rects (w or h 0) are valid
 * wherever they sit. */
static inline int spsw__rect_valid(int x, int y, int w, int h)
{
    return w >= 0 && h >= 0 && (int64_t)x + w <= INT32_MAX && (int64_t)y + h <= INT32_MAX;
}
/* Does the rect (ox, oy, ow, oh) contain (x, y, w, h)?  Both valid; an empty
 * inner rect is contained anywhere. */
static inline int spsw__rect_contains(int ox, int oy, int ow, int oh, int x, int y, int w, int h)
{
    if (w == 0 || h == 0) return 1;
    return (int64_t)x >= ox && (int64_t)y >= oy && (int64_t)x + w <= (int64_t)ox + ow &&
           (int64_t)y + h <= (int64_t)oy + oh;
}

#endif
