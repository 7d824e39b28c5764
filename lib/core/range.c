/* Value ranges: the finite minimum and maximum of a volume, robust
 * percentiles of its finite values by a two-level histogram (O(n) time in
 * three passes, bounded memory), and the default range of a transfer
 * function built on them. */
#include <float.h>
#include <math.h>
#include <string.h>

#include "internal.h"
#include "../common/common.h"

#define NB 4096   /* bins per level */
#define LEVELS 3  /* at most: 4096^3 key steps resolve any double exactly but for 2^28 ulps */

/* A double's bits as an unsigned key of the same order (-inf < ... < -0 <
 * +0 < ... < +inf): bins of keys are bins of ulps, logarithmic in the value,
 * so a far outlier (1e30 among values in [0, 1]) does not swallow the
 * resolution where the data are. */
static uint64_t key_of(double s)
{
    uint64_t u;
    memcpy(&u, &s, sizeof u);
    return (u >> 63) ? ~u : u | (1ULL << 63);
}

/* One target: the key range [a, b] still searched, the count of values
 * below it, the rank wanted (1-based), and this level's bins. */
typedef struct target {
    uint64_t a, b, width;
    uint64_t before, rank;
    uint64_t count[NB];
    double vmin[NB], vmax[NB];
} target_t;

static void target_level(target_t *t)
{
    const uint64_t span = t->b - t->a; /* keys - 1 */
    t->width = span / NB + 1;
    memset(t->count, 0, sizeof t->count);
    for (int i = 0; i < NB; i++) {
        t->vmin[i] = DBL_MAX;
        t->vmax[i] = -DBL_MAX;
    }
}

/* After a pass: narrow [a, b] to the bin holding the rank. */
static int target_narrow(target_t *t)
{
    uint64_t c = t->before;
    int i = 0;
    for (; i < NB - 1; i++) {
        if (c + t->count[i] >= t->rank) break;
        c += t->count[i];
    }
    t->before = c;
    t->a += (uint64_t)i * t->width;
    uint64_t top = t->a + (t->width - 1);
    if (top < t->a || top > t->b) top = t->b; /* the last bin may be short */
    t->b = top;
    return i;
}

/* The finite minimum and maximum of v's values (NaN and +-inf skipped);
 * returns how many values are finite. */
static uint64_t finite_range(const spsw_volume_t *v, double *mn, double *mx)
{
    double lo = DBL_MAX, hi = -DBL_MAX;
    uint64_t n = 0;
    for (int z = 0; z < v->dims[2]; z++)
        for (int y = 0; y < v->dims[1]; y++) {
            const unsigned char *row = v->data + (ptrdiff_t)y * v->strides[1] + (ptrdiff_t)z * v->strides[2];
            for (int x = 0; x < v->dims[0]; x++) {
                const double s = spsw__load_d(v->dtype, row + (ptrdiff_t)x * v->strides[0]);
                if (!(s >= -DBL_MAX && s <= DBL_MAX)) continue; /* NaN, +-inf */
                n++;
                if (s < lo) lo = s;
                if (s > hi) hi = s;
            }
        }
    *mn = lo;
    *mx = hi;
    return n;
}

SPSW_API int spsw_volume_minmax(const spsw_volume_t *v, double *vmin, double *vmax)
{
    if (!v || !vmin || !vmax) return SPSW_EINVAL;
    double lo, hi;
    if (finite_range(v, &lo, &hi) == 0) {
        *vmin = *vmax = NAN;
        return SPSW_ERANGE;
    }
    *vmin = lo;
    *vmax = hi;
    return SPSW_OK;
}

SPSW_API int spsw_volume_percentiles(const spsw_volume_t *v, double lo_pct, double hi_pct, double *lo,
                                     double *hi)
{
    if (!v || !lo || !hi || !(lo_pct >= 0 && lo_pct <= hi_pct && hi_pct <= 100)) return SPSW_EINVAL;
    /* pass 0: the finite minimum, maximum and count */
    double mn, mx;
    const uint64_t n = finite_range(v, &mn, &mx);
    if (n == 0) {
        *lo = *hi = NAN;
        return SPSW_ERANGE;
    }
    if (!(mx > mn)) {
        *lo = *hi = mn;
        return SPSW_OK;
    }
    target_t *T = spsw__calloc(&v->alloc, 2, sizeof *T);
    if (!T) return SPSW_ENOMEM;
    const double pct[2] = {lo_pct, hi_pct};
    for (int i = 0; i < 2; i++) {
        /* nearest rank: the value with ceil(p * n) values at or below it */
        double r = ceil(pct[i] / 100.0 * (double)n);
        T[i].rank = r < 1 ? 1 : r > (double)n ? n : (uint64_t)r;
        T[i].a = key_of(mn);
        T[i].b = key_of(mx);
        T[i].before = 0;
    }
    int bin[2] = {0, 0};
    for (int level = 0; level < LEVELS; level++) {
        for (int i = 0; i < 2; i++) target_level(&T[i]);
        for (int z = 0; z < v->dims[2]; z++)
            for (int y = 0; y < v->dims[1]; y++) {
                const unsigned char *row =
                    v->data + (ptrdiff_t)y * v->strides[1] + (ptrdiff_t)z * v->strides[2];
                for (int x = 0; x < v->dims[0]; x++) {
                    const double s = spsw__load_d(v->dtype, row + (ptrdiff_t)x * v->strides[0]);
                    if (!(s >= -DBL_MAX && s <= DBL_MAX)) continue; /* NaN, +-inf */
                    const uint64_t k = key_of(s);
                    for (int i = 0; i < 2; i++) {
                        target_t *t = &T[i];
                        if (k < t->a || k > t->b) continue;
                        const int b = (int)((k - t->a) / t->width);
                        t->count[b]++;
                        if (s < t->vmin[b]) t->vmin[b] = s;
                        if (s > t->vmax[b]) t->vmax[b] = s;
                    }
                }
            }
        int exact = 1;
        for (int i = 0; i < 2; i++) {
            bin[i] = target_narrow(&T[i]);
            /* done when the bin holds one value (one key, or all its values equal) */
            exact &= T[i].width == 1 || T[i].vmin[bin[i]] == T[i].vmax[bin[i]];
        }
        if (exact) break;
    }
    /* the low end: the smallest value of the bin holding its rank; the high
     * end: the largest of its bin (so the range holds the exact percentiles
     * and is made of values the data has) */
    *lo = T[0].vmin[bin[0]];
    *hi = T[1].vmax[bin[1]];
    if (*lo > *hi) *lo = *hi; /* both ranks in one bin */
    spsw__free(&v->alloc, T);
    return SPSW_OK;
}

SPSW_API int spsw_volume_default_range(const spsw_volume_t *v, spsw_range_mode_t mode, double *lo, double *hi)
{
    if (!v || !lo || !hi) return SPSW_EINVAL;
    if (mode != SPSW_RANGE_ROBUST && mode != SPSW_RANGE_MINMAX) return SPSW_EINVAL;
    if (mode == SPSW_RANGE_ROBUST && v->dtype == SPSW_U8) {
        *lo = 0;
        *hi = 255;
        return SPSW_OK;
    }
    double a, b;
    int rc = mode == SPSW_RANGE_ROBUST
                 ? spsw_volume_percentiles(v, SPSW_RANGE_LO_PCT, SPSW_RANGE_HI_PCT, &a, &b)
                 : spsw_volume_minmax(v, &a, &b);
    if (rc < 0) {
        *lo = *hi = NAN;
        return rc;
    }
    /* percentiles that coincide (most voxels one value): the whole range */
    if (!(b > a) && mode == SPSW_RANGE_ROBUST && (rc = spsw_volume_minmax(v, &a, &b)) < 0) return rc;
    if (!(b > a)) { /* a flat volume: one unit (or a millionth of the value) above */
        const double w = fmax(1.0, fabs(a) * 1e-6);
        b = a + w;
        if (!isfinite(b)) {
            b = a;
            a = b - w;
        }
    }
    *lo = a;
    *hi = b;
    return SPSW_OK;
}
