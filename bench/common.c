/* Shared pieces of the benchmark harnesses; see common.h. */
#include "common.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

double bench_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double bench_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

void bench_stat(double *v, int n, bench_stat_t *out)
{
    memset(out, 0, sizeof *out);
    out->n = n;
    if (n <= 0) return;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    out->min = v[0];
    out->max = v[n - 1];
    out->median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void bench_emit(FILE *out, const bench_rec_t *r, const bench_stat_t *s)
{
    fprintf(out,
            "{\"experiment\": \"%s\", \"method\": \"%s\", \"volume\": \"%s\", \"dims\": [%d, %d, %d], "
            "\"image\": %d, \"nodes\": %d, \"threads\": %d, \"metric\": \"%s\", \"unit\": \"%s\", "
            "\"median\": %.6g, \"min\": %.6g, \"max\": %.6g, \"repeats\": %d%s%s}\n",
            r->experiment, r->method, r->volume, r->dims[0], r->dims[1], r->dims[2], r->image, r->nodes,
            r->threads, r->metric, r->unit, s->median, s->min, s->max, s->n, r->extra ? ", " : "",
            r->extra ? r->extra : "");
    fflush(out);
}

int bench_parse_ints(const char *s, int *out, int max)
{
    int n = 0;
    while (s && *s) {
        char *end;
        long v = strtol(s, &end, 10);
        if (end == s || v < 1 || v > 1 << 20 || n >= max) return -1;
        out[n++] = (int)v;
        s = end;
        if (*s == ',') s++;
        else if (*s) return -1;
    }
    return n;
}

/* ---------------------------------------------------------------- volumes */
/* Linear resampling of a packed u8 volume to new dims (separable, so each
 * output voxel is the trilinear interpolant at the mapped position). */
static uint8_t *resample_u8(const uint8_t *src, const int sd[3], const int nd[3])
{
    uint8_t *dst = malloc((size_t)nd[0] * nd[1] * nd[2]);
    if (!dst) return NULL;
    const size_t sx = 1, sy = (size_t)sd[0], sz = (size_t)sd[0] * sd[1];
    for (int z = 0; z < nd[2]; z++) {
        double pz = nd[2] > 1 ? (double)z * (sd[2] - 1) / (nd[2] - 1) : 0;
        int z0 = (int)pz;
        if (z0 > sd[2] - 2) z0 = sd[2] > 1 ? sd[2] - 2 : 0;
        double fz = sd[2] > 1 ? pz - z0 : 0;
        for (int y = 0; y < nd[1]; y++) {
            double py = nd[1] > 1 ? (double)y * (sd[1] - 1) / (nd[1] - 1) : 0;
            int y0 = (int)py;
            if (y0 > sd[1] - 2) y0 = sd[1] > 1 ? sd[1] - 2 : 0;
            double fy = sd[1] > 1 ? py - y0 : 0;
            for (int x = 0; x < nd[0]; x++) {
                double px = nd[0] > 1 ? (double)x * (sd[0] - 1) / (nd[0] - 1) : 0;
                int x0 = (int)px;
                if (x0 > sd[0] - 2) x0 = sd[0] > 1 ? sd[0] - 2 : 0;
                double fx = sd[0] > 1 ? px - x0 : 0;
                const uint8_t *p = src + x0 * sx + y0 * sy + z0 * sz;
                double c00 = p[0] + fx * (p[sx] - p[0]);
                double c10 = p[sy] + fx * (p[sy + sx] - p[sy]);
                double c01 = p[sz] + fx * (p[sz + sx] - p[sz]);
                double c11 = p[sz + sy] + fx * (p[sz + sy + sx] - p[sz + sy]);
                double c0 = c00 + fy * (c10 - c00), c1 = c01 + fy * (c11 - c01);
                double v = c0 + fz * (c1 - c0);
                dst[x + (size_t)y * nd[0] + (size_t)z * nd[0] * nd[1]] = (uint8_t)(v + 0.5);
            }
        }
    }
    return dst;
}

/* ---- the procedural neuron: a soma and branching, tapering dendrites */
typedef struct {
    float a[3], b[3], ra, rb;
} seg_t;

typedef struct {
    seg_t *s;
    int n, cap;
    uint64_t rng;
    int dims[3];
    float unit; /* voxels per reference voxel (1 at full size) */
} tree_t;

static double rnd(tree_t *t) /* [0, 1) */
{
    t->rng = t->rng * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(t->rng >> 11) * (1.0 / 9007199254740992.0);
}

static void normalize3(double d[3])
{
    double n = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (n < 1e-12) { d[0] = 1; d[1] = d[2] = 0; return; }
    for (int i = 0; i < 3; i++) d[i] /= n;
}

static void grow(tree_t *t, const double start[3], const double dir0[3], double r, int depth)
{
    double p[3] = {start[0], start[1], start[2]}, d[3] = {dir0[0], dir0[1], dir0[2]};
    for (int step = 0; step < 40 && r >= 0.9 * t->unit && t->n < t->cap; step++) {
        double len = (10.0 + 8.0 * rnd(t)) * t->unit;
        for (int i = 0; i < 3; i++) d[i] += 0.45 * (rnd(t) - 0.5);
        normalize3(d);
        double q[3];
        int out = 0;
        for (int i = 0; i < 3; i++) {
            q[i] = p[i] + len * d[i];
            if (q[i] < 2 || q[i] > t->dims[i] - 3) out = 1;
        }
        if (out) break;
        double r2 = r * 0.93;
        seg_t *s = &t->s[t->n++];
        for (int i = 0; i < 3; i++) { s->a[i] = (float)p[i]; s->b[i] = (float)q[i]; }
        s->ra = (float)r;
        s->rb = (float)r2;
        memcpy(p, q, sizeof p);
        r = r2;
        if (depth < 6 && rnd(t) < 0.22) {
            double nd[3];
            for (int i = 0; i < 3; i++) nd[i] = d[i] + 1.2 * (rnd(t) - 0.5);
            normalize3(nd);
            grow(t, p, nd, r * 0.8, depth + 1);
        }
    }
}

static void splat(uint8_t *v, const int dims[3], const seg_t *s)
{
    const float edge = 1.5f; /* half width of the soft edge, voxels */
    int lo[3], hi[3];
    float r = s->ra > s->rb ? s->ra : s->rb;
    for (int i = 0; i < 3; i++) {
        float mn = s->a[i] < s->b[i] ? s->a[i] : s->b[i], mx = s->a[i] < s->b[i] ? s->b[i] : s->a[i];
        lo[i] = (int)floorf(mn - r - edge);
        hi[i] = (int)ceilf(mx + r + edge);
        if (lo[i] < 0) lo[i] = 0;
        if (hi[i] > dims[i] - 1) hi[i] = dims[i] - 1;
    }
    float ab[3], ab2 = 0;
    for (int i = 0; i < 3; i++) { ab[i] = s->b[i] - s->a[i]; ab2 += ab[i] * ab[i]; }
    for (int z = lo[2]; z <= hi[2]; z++)
        for (int y = lo[1]; y <= hi[1]; y++)
            for (int x = lo[0]; x <= hi[0]; x++) {
                float ap[3] = {x - s->a[0], y - s->a[1], z - s->a[2]};
                float tt = ab2 > 0 ? (ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / ab2 : 0;
                if (tt < 0) tt = 0;
                if (tt > 1) tt = 1;
                float dx = ap[0] - tt * ab[0], dy = ap[1] - tt * ab[1], dz = ap[2] - tt * ab[2];
                float dist = sqrtf(dx * dx + dy * dy + dz * dz) - (s->ra + tt * (s->rb - s->ra));
                float w = 0.5f - dist / (2 * edge);
                if (w <= 0) continue;
                if (w > 1) w = 1;
                /* a little structure inside: denser core */
                float core = dist < -1.0f ? 1.0f : 0.85f;
                int val = (int)(230.0f * w * core + 0.5f);
                uint8_t *p = v + x + (size_t)y * dims[0] + (size_t)z * dims[0] * dims[1];
                if (val > *p) *p = (uint8_t)val;
            }
}

static uint8_t *make_neuron(const int dims[3])
{
    uint8_t *v = calloc((size_t)dims[0] * dims[1] * dims[2], 1);
    tree_t t;
    memset(&t, 0, sizeof t);
    t.cap = 4000;
    t.s = malloc((size_t)t.cap * sizeof *t.s);
    if (!v || !t.s) { free(v); free(t.s); return NULL; }
    t.rng = 0x5eed5eedULL;
    memcpy(t.dims, dims, sizeof t.dims);
    t.unit = (float)(dims[2] / 197.0);
    double c[3] = {0.45 * dims[0], 0.5 * dims[1], 0.5 * dims[2]};
    double soma_r = 14.0 * t.unit;
    for (int k = 0; k < 9; k++) {
        double d[3] = {rnd(&t) - 0.5, rnd(&t) - 0.5, 0.6 * (rnd(&t) - 0.5)};
        normalize3(d);
        double st[3];
        for (int i = 0; i < 3; i++) st[i] = c[i] + 0.8 * soma_r * d[i];
        grow(&t, st, d, (3.0 + 2.5 * rnd(&t)) * t.unit, 0);
    }
    /* the soma: a short fat capsule */
    seg_t soma = {{(float)c[0] - (float)soma_r * 0.3f, (float)c[1], (float)c[2]},
                  {(float)c[0] + (float)soma_r * 0.3f, (float)c[1], (float)c[2]}, (float)soma_r,
                  (float)soma_r};
    splat(v, dims, &soma);
    for (int i = 0; i < t.n; i++) splat(v, dims, &t.s[i]);
    free(t.s);
    return v;
}

int bench_volume(spsw_volume_t **out, const char *name, const char *den_path, char *err, size_t errlen)
{
    *out = NULL;
    char base[64];
    int div = 1;
    const char *colon = strchr(name, ':');
    size_t bl = colon ? (size_t)(colon - name) : strlen(name);
    if (bl >= sizeof base) bl = sizeof base - 1;
    memcpy(base, name, bl);
    base[bl] = 0;
    if (colon) div = atoi(colon + 1);
    if (div < 1 || div > 16) {
        snprintf(err, errlen, "bad size divisor in '%s'", name);
        return SPSW_EINVAL;
    }
    int rc;
    if (!strcmp(base, "cube256")) {
        rc = spsw_volume_synthetic(out, "blobs", 256 / div, NULL);
        if (rc < 0) snprintf(err, errlen, "blobs:%d: %s", 256 / div, spsw_strerror(rc));
        return rc;
    }
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_U8;
    d.copy = 1;
    uint8_t *buf = NULL;
    if (!strcmp(base, "neuron")) {
        int nd[3] = {386 / div, 258 / div, 197 / div};
        buf = make_neuron(nd);
        if (!buf) return SPSW_ENOMEM;
        memcpy(d.dims, nd, sizeof nd);
        for (int i = 0; i < 3; i++) d.spacing[i] = 1.0;
    } else if (!strcmp(base, "head") || !strcmp(base, "brainsmall")) {
        spsw_volume_t *src;
        FILE *probe = fopen(den_path, "rb");
        if (!probe) {
            snprintf(err, errlen, "cannot open %s (Debian package libvolpack1-dev ships it)", den_path);
            return SPSW_EIO;
        }
        fclose(probe);
        rc = spsw_volume_read(&src, den_path, NULL, err, errlen);
        if (rc < 0) return rc;
        spsw_volume_desc_t sd;
        spsw_volume_get_desc(src, &sd);
        int nd[3] = {sd.dims[0], sd.dims[1], sd.dims[2]};
        if (!strcmp(base, "head")) nd[2] = 120;
        for (int i = 0; i < 3; i++) {
            nd[i] /= div;
            if (nd[i] < 4) nd[i] = 4;
        }
        buf = resample_u8(sd.data, sd.dims, nd);
        for (int i = 0; i < 3; i++)
            d.spacing[i] = sd.spacing[i] * (sd.dims[i] - 1) / (double)(nd[i] - 1);
        spsw_volume_destroy(src);
        if (!buf) return SPSW_ENOMEM;
        memcpy(d.dims, nd, sizeof nd);
    } else {
        snprintf(err, errlen, "unknown benchmark volume '%s' (head, neuron, cube256, brainsmall)", base);
        return SPSW_EINVAL;
    }
    d.data = buf;
    rc = spsw_volume_create(out, &d, NULL);
    free(buf);
    if (rc < 0) snprintf(err, errlen, "cannot create volume: %s", spsw_strerror(rc));
    return rc;
}

/* ---------------------------------------------------------------- look */
int bench_tf(spsw_tf_t **out)
{
    int rc = spsw_tf_create(out, 256, 0.0, 255.0, NULL);
    if (rc < 0) return rc;
    const spsw_tf_point_t pts[3] = {{0, 1, 1, 1, 0}, {24, 1, 1, 1, 1}, {255, 1, 1, 1, 1}};
    rc = spsw_tf_set_points(*out, pts, 3);
    if (rc == 0) rc = spsw_tf_set_gradient_ramp(*out, 5.0, 20.0);
    if (rc < 0) {
        spsw_tf_destroy(*out);
        *out = NULL;
    }
    return rc;
}

void bench_shading(spsw_shading_t *s)
{
    spsw_shading_default(s);
    s->enabled = 1;
    s->ambient = 0.18f;
    s->diffuse = 0.35f;
    s->specular = 0.39f;
    s->shininess = 10.0f;
    s->n_lights = 1;
    double l[3] = {0.3, 0.3, 1.0};
    normalize3(l);
    for (int i = 0; i < 3; i++) {
        s->light_dir[0][i] = (float)l[i];
        s->light_color[0][i] = 1.0f;
    }
}

int bench_camera(spsw_camera_t *cam, const spsw_volume_t *vol, int v, int nviews, int w, int h)
{
    spsw_volume_desc_t d;
    int rc = spsw_volume_get_desc(vol, &d);
    if (rc < 0) return rc;
    return spsw_camera_orbit(cam, d.domain, d.spacing, 360.0 * v / nviews, 20.0, 0.0, 0.0, w, h);
}

int bench_view_index(int i, int frames, int nviews)
{
    if (frames >= nviews) return i % nviews;
    return (int)((long long)i * nviews / frames);
}
