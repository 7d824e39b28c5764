/* Transfer functions, shading parameters, sample classification set-up. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "internal.h"

#define TF_MAX_ENTRIES (1 << 20)

static char *trimnl(char *s)
{
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ')) s[--n] = 0;
    return s;
}

SPSW_API int spsw_tf_create(spsw_tf_t **out, int entries, double vmin, double vmax,
                            const spsw_allocator_t *alloc)
{
    if (!out) return SPSW_EINVAL;
    *out = NULL;
    if (entries < 2 || entries > TF_MAX_ENTRIES) return SPSW_ERANGE;
    if (!(vmax > vmin) || !isfinite(vmin) || !isfinite(vmax)) return SPSW_EINVAL;
    /* the width must be finite too (vmin = -1.7e308, vmax = 1.7e308
     * overflows), and so must the lookup scale (entries - 1) / width */
    if (!isfinite(vmax - vmin) || !isfinite((entries - 1) / (vmax - vmin))) return SPSW_ERANGE;
    spsw_tf_t *tf = spsw__calloc(alloc, 1, sizeof *tf);
    if (!tf) return SPSW_ENOMEM;
    tf->table = spsw__calloc(alloc, (size_t)entries * 4, sizeof(float));
    tf->nz_prefix = spsw__calloc(alloc, (size_t)entries + 1, sizeof(int));
    if (!tf->table || !tf->nz_prefix) {
        spsw__free(alloc, tf->table);
        spsw__free(alloc, tf->nz_prefix);
        spsw__free(alloc, tf);
        return SPSW_ENOMEM;
    }
    spsw__alloc_copy(&tf->alloc, alloc);
    tf->entries = entries;
    tf->vmin = vmin;
    tf->vmax = vmax;
    spsw__tf_changed(tf);
    *out = tf;
    return SPSW_OK;
}

void spsw__tf_changed(spsw_tf_t *tf)
{
    tf->nz_prefix[0] = 0;
    for (int e = 0; e < tf->entries; e++)
        tf->nz_prefix[e + 1] = tf->nz_prefix[e] + (tf->table[4 * e + 3] > 0.0f);
    tf->serial = spsw__next_serial();
}

SPSW_API void spsw_tf_destroy(spsw_tf_t *tf)
{
    if (!tf) return;
    spsw_allocator_t a = tf->alloc;
    spsw__free(&a, tf->table);
    spsw__free(&a, tf->nz_prefix);
    spsw__free(&a, tf);
}

SPSW_API int spsw_tf_set_points(spsw_tf_t *tf, const spsw_tf_point_t *p, int n)
{
    if (!tf || !p || n < 1) return SPSW_EINVAL;
    for (int i = 0; i < n; i++) {
        if (!isfinite(p[i].value)) return SPSW_EINVAL;
        if (i && p[i].value < p[i - 1].value) return SPSW_EINVAL;
        const float c[4] = {p[i].r, p[i].g, p[i].b, p[i].a};
        for (int k = 0; k < 4; k++)
            if (!(c[k] >= 0.0f && c[k] <= 1.0f)) return SPSW_ERANGE;
    }
    for (int e = 0; e < tf->entries; e++) {
        /* finite: spsw_tf_create refuses ranges whose width overflows */
        double v = tf->vmin + (tf->vmax - tf->vmin) * e / (tf->entries - 1);
        const spsw_tf_point_t *a = &p[0], *b = &p[0];
        double t = 0.0;
        if (!(v > p[0].value)) a = b = &p[0]; /* (NaN cannot happen; it would land here) */
        else if (v >= p[n - 1].value) a = b = &p[n - 1];
        else {
            int i = 1; /* n >= 2 here, and p[n - 1].value > v ends the scan */
            while (i < n - 1 && p[i].value < v) i++;
            a = &p[i - 1];
            b = &p[i];
            /* (v - a) / (b - a) in [0, 1]; with points at -1e308 and 1e308
             * the differences overflow: take them at half scale */
            double span = b->value - a->value;
            if (isfinite(span)) t = span > 0 ? (v - a->value) / span : 1.0;
            else t = (0.5 * v - 0.5 * a->value) / (0.5 * b->value - 0.5 * a->value);
            if (!(t >= 0.0)) t = 0.0;
            if (t > 1.0) t = 1.0;
        }
        float *o = tf->table + 4 * e;
        o[0] = (float)(a->r + t * (b->r - a->r));
        o[1] = (float)(a->g + t * (b->g - a->g));
        o[2] = (float)(a->b + t * (b->b - a->b));
        o[3] = (float)(a->a + t * (b->a - a->a));
    }
    spsw__tf_changed(tf);
    return SPSW_OK;
}

SPSW_API int spsw_tf_set_gradient_ramp(spsw_tf_t *tf, double g_lo, double g_hi)
{
    if (!tf || !isfinite(g_lo) || !isfinite(g_hi) || g_lo < 0) return SPSW_EINVAL;
    if (!(g_lo == 0 && g_hi == 0) && !(g_hi > g_lo)) return SPSW_EINVAL;
    tf->g_lo = g_lo;
    tf->g_hi = g_hi;
    spsw__tf_changed(tf);
    return SPSW_OK;
}

SPSW_API int spsw_tf_set_table(spsw_tf_t *tf, const float *rgba, int entries)
{
    if (!tf || !rgba || entries != tf->entries) return SPSW_EINVAL;
    for (int i = 0; i < 4 * entries; i++)
        if (!(rgba[i] >= 0.0f && rgba[i] <= 1.0f)) return SPSW_ERANGE;
    memcpy(tf->table, rgba, sizeof(float) * 4 * (size_t)entries);
    spsw__tf_changed(tf);
    return SPSW_OK;
}

SPSW_API int spsw_tf_get_info(const spsw_tf_t *tf, spsw_tf_info_t *out)
{
    if (!tf || !out) return SPSW_EINVAL;
    out->entries = tf->entries;
    out->vmin = tf->vmin;
    out->vmax = tf->vmax;
    out->g_lo = tf->g_lo;
    out->g_hi = tf->g_hi;
    out->table = tf->table;
    return SPSW_OK;
}

SPSW_API int spsw_tf_create_default(spsw_tf_t **out, double vmin, double vmax,
                                    const spsw_allocator_t *alloc)
{
    int rc = spsw_tf_create(out, 1024, vmin, vmax, alloc);
    if (rc < 0) return rc;
    /* On a normalised range: air and noise transparent, soft tissue a faint
     * warm haze, denser tissue (bone, white matter) opaque and pale. */
    static const double t[] = {0.0, 0.12, 0.20, 0.30, 0.45, 0.70, 1.0};
    static const float c[][4] = {{0.0f, 0.0f, 0.0f, 0.0f},     {0.80f, 0.45f, 0.35f, 0.0f},
                                 {0.85f, 0.55f, 0.45f, 0.03f}, {0.90f, 0.75f, 0.65f, 0.10f},
                                 {0.95f, 0.90f, 0.85f, 0.45f}, {1.0f, 1.0f, 0.95f, 0.85f},
                                 {1.0f, 1.0f, 1.0f, 1.0f}};
    spsw_tf_point_t p[7];
    for (int i = 0; i < 7; i++) {
        p[i].value = vmin + (vmax - vmin) * t[i];
        p[i].r = c[i][0];
        p[i].g = c[i][1];
        p[i].b = c[i][2];
        p[i].a = c[i][3];
    }
    return spsw_tf_set_points(*out, p, 7);
}

SPSW_API int spsw_tf_read(spsw_tf_t **out, const char *path, double vmin, double vmax,
                          const spsw_allocator_t *alloc, char *err, size_t errlen)
{
    if (!out || !path) return SPSW_EINVAL;
    *out = NULL;
    FILE *f = fopen(path, "r");
    if (!f) {
        spsw__seterr(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return SPSW_EIO;
    }
    enum { MAXP = 256 };
    spsw_tf_point_t pts[MAXP];
    int np = 0, entries = 1024, ln = 0, rc = SPSW_OK;
    double lo = vmin, hi = vmax, g0 = 0, g1 = 0;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        ln++;
        char *h = strchr(line, '#');
        if (h) *h = 0;
        char kw[32];
        int off = 0;
        if (sscanf(line, "%31s%n", kw, &off) != 1) continue;
        const char *rest = line + off;
        char extra[2];
        if (!strcmp(kw, "range")) {
            if (sscanf(rest, "%lf %lf %1s", &lo, &hi, extra) != 2) goto bad;
        } else if (!strcmp(kw, "entries")) {
            long en;
            if (sscanf(rest, "%ld %1s", &en, extra) != 1) goto bad;
            if (en < 2 || en > TF_MAX_ENTRIES) {
                spsw__seterr(err, errlen, "%s:%d: entries %ld outside 2..%d", path, ln, en,
                             TF_MAX_ENTRIES);
                rc = SPSW_ERANGE;
                break;
            }
            entries = (int)en;
        } else if (!strcmp(kw, "gradient")) {
            if (sscanf(rest, "%lf %lf %1s", &g0, &g1, extra) != 2) goto bad;
        } else if (!strcmp(kw, "point")) {
            if (np == MAXP) {
                spsw__seterr(err, errlen, "%s:%d: more than %d points", path, ln, MAXP);
                rc = SPSW_ERANGE;
                break;
            }
            spsw_tf_point_t *p = &pts[np];
            if (sscanf(rest, "%lf %f %f %f %f %1s", &p->value, &p->r, &p->g, &p->b, &p->a, extra) != 5)
                goto bad;
            np++;
        } else {
            goto bad;
        }
        continue;
    bad:
        spsw__seterr(err, errlen, "%s:%d: cannot parse '%s'", path, ln, trimnl(line));
        rc = SPSW_EFORMAT;
        break;
    }
    fclose(f);
    if (rc < 0) return rc;
    if (np == 0) {
        spsw__seterr(err, errlen, "%s: no 'point' lines", path);
        return SPSW_EFORMAT;
    }
    rc = spsw_tf_create(out, entries, lo, hi, alloc);
    if (rc == SPSW_OK) rc = spsw_tf_set_points(*out, pts, np);
    if (rc == SPSW_OK && (g0 != 0 || g1 != 0)) rc = spsw_tf_set_gradient_ramp(*out, g0, g1);
    if (rc < 0) {
        spsw__seterr(err, errlen, "%s: invalid transfer function (%s): check range, entries, "
                     "sorted points and values in [0,1]", path, spsw_strerror(rc));
        spsw_tf_destroy(*out);
        *out = NULL;
    }
    return rc;
}

SPSW_API void spsw_shading_default(spsw_shading_t *s)
{
    if (!s) return;
    memset(s, 0, sizeof *s);
    s->enabled = 1;
    s->ambient = 0.25f;
    s->diffuse = 0.70f;
    s->specular = 0.25f;
    s->shininess = 20.0f;
    s->n_lights = 1;
    float l[3] = {-0.3f, 0.4f, 1.0f};
    float n = sqrtf(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]);
    for (int i = 0; i < 3; i++) {
        s->light_dir[0][i] = l[i] / n;
        s->light_color[0][i] = 1.0f;
    }
}

static void normalize3(double v[3])
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (n > 0) { v[0] /= n; v[1] /= n; v[2] /= n; }
}

int spsw__classify_init(spsw__classify_t *c, const spsw_tf_t *tf, const spsw_shading_t *sh,
                        const spsw_factor_t *f, float ert)
{
    memset(c, 0, sizeof *c);
    c->table = tf->table;
    c->atab = tf->table + 3;
    c->astride = 4;
    c->entries = tf->entries;
    c->vmin = (float)tf->vmin;
    c->scale = (float)((tf->entries - 1) / (tf->vmax - tf->vmin));
    /* Leading run of zero opacity: a lookup at index < first_nz - 1 interpolates
     * two zero entries.  Keep a margin of one entry against float rounding. */
    int first_nz = 0;
    while (first_nz < tf->entries && tf->table[4 * first_nz + 3] <= 0.0f) first_nz++;
    c->lead_thresh = first_nz >= 3 ? (float)(tf->vmin + (first_nz - 2) / (double)c->scale) : -INFINITY;
    c->grad_ramp = tf->g_hi > tf->g_lo;
    c->g_lo = (float)tf->g_lo;
    c->g_inv = c->grad_ramp ? (float)(1.0 / (tf->g_hi - tf->g_lo)) : 0.0f;
    c->ert = ert;
    for (int d = 0; d < 3; d++) c->inv_spacing[d] = (float)(1.0 / f->spacing[d]);
    c->shade = sh->enabled;
    if (!c->shade) return SPSW_OK;
    c->ka = sh->ambient;
    c->kd = sh->diffuse;
    c->ks = sh->specular;
    c->shininess = sh->shininess;
    c->n_lights = sh->n_lights < 1 ? 1 : (sh->n_lights > SPSW_MAX_LIGHTS ? SPSW_MAX_LIGHTS : sh->n_lights);
    /* Eye-space directions to world space: the transpose of the view rotation.
     * The view vector (towards the eye) is +z in eye space. */
    const double *V = f->camera.view;
    double vw[3] = {V[8], V[9], V[10]};
    normalize3(vw);
    for (int l = 0; l < c->n_lights; l++) {
        const float *e = sh->light_dir[l];
        double w[3];
        for (int i = 0; i < 3; i++) w[i] = V[0 + i] * e[0] + V[4 + i] * e[1] + V[8 + i] * e[2];
        normalize3(w);
        double h[3] = {w[0] + vw[0], w[1] + vw[1], w[2] + vw[2]};
        normalize3(h);
        for (int i = 0; i < 3; i++) {
            c->L[l][i] = (float)w[i];
            c->Hv[l][i] = (float)h[i];
            c->Lc[l][i] = sh->light_color[l][i];
        }
    }
    return SPSW_OK;
}

int spsw__classify_fold(spsw__classify_t *c, const spsw_tf_t *tf, double e,
                        const spsw_allocator_t *alloc, float **buf)
{
    *buf = NULL;
    float *t = spsw__alloc(alloc, sizeof(float) * (size_t)c->entries);
    if (!t) return SPSW_ENOMEM;
    spsw__classify_fold_into(c, tf, e, t);
    *buf = t;
    return SPSW_OK;
}

void spsw__classify_fold_into(spsw__classify_t *c, const spsw_tf_t *tf, double e, float *t)
{
    for (int i = 0; i < c->entries; i++) {
        double a = tf->table[4 * i + 3];
        t[i] = (float)(a >= 1.0 ? 1.0 : -expm1(e * log1p(-a)));
    }
    c->atab = t;
    c->astride = 1;
    c->folded = 1;
    c->fold_e = (float)e;
}
