/* Volumes: strided scalar arrays placed in a global domain. */
#include <stdlib.h>
#include <string.h>

#include "internal.h"

/* Byte range [lo, hi] addressed by a strided array; -1 on overflow. */
static int array_extent(const int dims[3], const ptrdiff_t strides[3], size_t elem, ptrdiff_t *lo,
                        ptrdiff_t *hi)
{
    ptrdiff_t a = 0, b = 0;
    for (int d = 0; d < 3; d++) {
        ptrdiff_t s = strides[d], n = dims[d] - 1;
        if (s != 0 && (n > PTRDIFF_MAX / (s < 0 ? -s : s))) return -1;
        ptrdiff_t span = s * n;
        if (span < 0) a += span;
        else b += span;
    }
    *lo = a;
    *hi = b + (ptrdiff_t)elem - 1;
    return 0;
}

SPSW_API int spsw_volume_create(spsw_volume_t **out, const spsw_volume_desc_t *desc,
                                const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (!desc || !desc->data) return SPSW_EINVAL;
    size_t elem = spsw_dtype_size(desc->dtype);
    if (elem == 0) return SPSW_EINVAL;
    int domain[3];
    int whole = desc->domain[0] == 0 && desc->domain[1] == 0 && desc->domain[2] == 0;
    for (int d = 0; d < 3; d++) {
        if (desc->dims[d] < 1) return SPSW_EINVAL;
        domain[d] = whole ? desc->dims[d] : desc->domain[d];
        if (whole && desc->offset[d] != 0) return SPSW_EINVAL;
        if (domain[d] < 2) return SPSW_EINVAL;
        if (desc->offset[d] < 0 || (long long)desc->offset[d] + desc->dims[d] > domain[d])
            return SPSW_EINVAL;
        if (desc->spacing[d] < 0.0 || desc->spacing[d] != desc->spacing[d]) return SPSW_EINVAL;
    }
    size_t total = elem;
    for (int d = 0; d < 3; d++)
        if (spsw__mul_size(total, (size_t)desc->dims[d], &total)) return SPSW_ERANGE;
    if (total > (size_t)PTRDIFF_MAX) return SPSW_ERANGE;
    ptrdiff_t strides[3];
    int packed = desc->strides[0] == 0 && desc->strides[1] == 0 && desc->strides[2] == 0;
    if (packed) {
        strides[0] = (ptrdiff_t)elem;
        strides[1] = strides[0] * desc->dims[0];
        strides[2] = strides[1] * desc->dims[1];
    } else {
        for (int d = 0; d < 3; d++) {
            strides[d] = desc->strides[d];
            if (strides[d] == 0 && desc->dims[d] > 1) return SPSW_EINVAL;
        }
        ptrdiff_t lo, hi;
        if (array_extent(desc->dims, strides, elem, &lo, &hi)) return SPSW_ERANGE;
        (void)lo;
        (void)hi;
    }
    spsw_volume_t *v = spsw__calloc(alloc, 1, sizeof *v);
    if (!v) return SPSW_ENOMEM;
    spsw__alloc_copy(&v->alloc, alloc);
    v->dtype = desc->dtype;
    for (int d = 0; d < 3; d++) {
        v->dims[d] = desc->dims[d];
        v->offset[d] = desc->offset[d];
        v->domain[d] = domain[d];
        v->spacing[d] = desc->spacing[d] > 0.0 ? desc->spacing[d] : 1.0;
        v->strides[d] = strides[d];
    }
    v->data = desc->data;
    if (desc->copy) {
        unsigned char *buf = spsw__alloc(alloc, total);
        if (!buf) {
            spsw__free(alloc, v);
            return SPSW_ENOMEM;
        }
        int lo[3], hi[3];
        for (int d = 0; d < 3; d++) { lo[d] = v->offset[d]; hi[d] = v->offset[d] + v->dims[d]; }
        spsw_volume_copy_region(v, lo, hi, buf, total);
        v->owned = buf;
        v->data = buf;
        v->strides[0] = (ptrdiff_t)elem;
        v->strides[1] = v->strides[0] * v->dims[0];
        v->strides[2] = v->strides[1] * v->dims[1];
    }
    v->serial = spsw__next_serial();
    *out = v;
    return SPSW_OK;
}

SPSW_API void spsw_volume_destroy(spsw_volume_t *v)
{
    if (!v) return;
    spsw_allocator_t a = v->alloc;
    spsw__free(&a, v->owned);
    spsw__free(&a, v);
}

SPSW_API int spsw_volume_set_data(spsw_volume_t *v, const void *data)
{
    if (!v || !data) return SPSW_EINVAL;
    if (v->owned) return SPSW_ESTATE;
    v->data = data;
    v->serial = spsw__next_serial();
    return SPSW_OK;
}

SPSW_API int spsw_volume_touch(spsw_volume_t *v)
{
    if (!v) return SPSW_EINVAL;
    v->serial = spsw__next_serial();
    return SPSW_OK;
}

SPSW_API unsigned long long spsw_volume_generation(const spsw_volume_t *v)
{
    return v ? v->serial : 0;
}

SPSW_API int spsw_volume_get_desc(const spsw_volume_t *v, spsw_volume_desc_t *out)
{
    if (!v || !out) return SPSW_EINVAL;
    memset(out, 0, sizeof *out);
    out->dtype = v->dtype;
    out->data = v->data;
    for (int d = 0; d < 3; d++) {
        out->dims[d] = v->dims[d];
        out->strides[d] = v->strides[d];
        out->offset[d] = v->offset[d];
        out->domain[d] = v->domain[d];
        out->spacing[d] = v->spacing[d];
    }
    return SPSW_OK;
}

int spsw__volume_holds(const spsw_volume_t *v, const spsw_box_t *r)
{
    for (int d = 0; d < 3; d++)
        if (r->lo[d] < v->offset[d] || r->hi[d] > v->offset[d] + v->dims[d]) return 0;
    return 1;
}

SPSW_API int spsw_volume_copy_region(const spsw_volume_t *v, const int lo[3], const int hi[3],
                                     void *dst, size_t dst_size)
{
    if (!v || !lo || !hi || !dst) return SPSW_EINVAL;
    spsw_box_t r;
    size_t elem = spsw_dtype_size(v->dtype), need = elem;
    for (int d = 0; d < 3; d++) {
        if (hi[d] <= lo[d]) return SPSW_EINVAL;
        r.lo[d] = lo[d];
        r.hi[d] = hi[d];
        if (spsw__mul_size(need, (size_t)(hi[d] - lo[d]), &need)) return SPSW_ERANGE;
    }
    if (!spsw__volume_holds(v, &r)) return SPSW_ERANGE;
    if (dst_size < need) return SPSW_ERANGE;
    unsigned char *o = dst;
    int nx = hi[0] - lo[0];
    for (int z = lo[2]; z < hi[2]; z++)
        for (int y = lo[1]; y < hi[1]; y++) {
            const unsigned char *row = v->data + (ptrdiff_t)(y - v->offset[1]) * v->strides[1] +
                                       (ptrdiff_t)(z - v->offset[2]) * v->strides[2] +
                                       (ptrdiff_t)(lo[0] - v->offset[0]) * v->strides[0];
            if (v->strides[0] == (ptrdiff_t)elem) {
                memcpy(o, row, (size_t)nx * elem);
                o += (size_t)nx * elem;
            } else {
                for (int x = 0; x < nx; x++) {
                    memcpy(o, row + (ptrdiff_t)x * v->strides[0], elem);
                    o += elem;
                }
            }
        }
    return SPSW_OK;
}
