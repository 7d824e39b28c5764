/* lib/common: allocation through an optional allocator (see common.h). */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "common.h"

void *spsw__alloc(const spsw_allocator_t *a, size_t size)
{
    if (size == 0) size = 1;
    if (a && a->alloc) return a->alloc(a->opaque, size);
    return malloc(size);
}

void *spsw__calloc(const spsw_allocator_t *a, size_t n, size_t size)
{
    size_t total;
    if (spsw__mul_size(n, size, &total)) return NULL;
    void *p = spsw__alloc(a, total);
    if (p) memset(p, 0, total);
    return p;
}

void spsw__free(const spsw_allocator_t *a, void *p)
{
    if (!p) return;
    if (a && a->alloc) {
        if (a->free) a->free(a->opaque, p);
        return;
    }
    free(p);
}

void spsw__alloc_copy(spsw_allocator_t *dst, const spsw_allocator_t *src)
{
    if (src && src->alloc) *dst = *src;
    else memset(dst, 0, sizeof *dst);
}

const spsw_allocator_t *spsw__alloc_or_null(const spsw_allocator_t *a)
{
    return a && a->alloc ? a : NULL;
}

int spsw__mul_size(size_t a, size_t b, size_t *out)
{
    if (a != 0 && b > SIZE_MAX / a) return -1;
    *out = a * b;
    return 0;
}

int spsw__add_size(size_t a, size_t b, size_t *out)
{
    if (b > SIZE_MAX - a) return -1;
    *out = a + b;
    return 0;
}
