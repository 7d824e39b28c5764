/* Helpers shared by the core cmocka suites. */
#ifndef SPSW_TESTUTIL_H
#define SPSW_TESTUTIL_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "spsw.h"
#include "../testdata.h"

static inline int tu_quick(void) { return getenv("SPSW_TEST_QUICK") != NULL; }

static inline spsw_volume_t *tu_brain(void)
{
    spsw_volume_t *v = NULL;
    char err[256];
    const char *path = td_brain_path();
    if (!path) return NULL;
    /* present but unreadable is a failure, never a skip */
    if (spsw_volume_read(&v, path, NULL, err, sizeof err) < 0) fail_msg("%s: %s", path, err);
    return v;
}

static inline spsw_tf_t *tu_default_tf(const spsw_volume_t *v)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(v, &d);
    double lo = 0, hi = 255;
    if (d.dtype != SPSW_U8) spsw_volume_minmax(v, &lo, &hi);
    spsw_tf_t *tf = NULL;
    assert_int_equal(spsw_tf_create_default(&tf, lo, hi, NULL), 0);
    return tf;
}

/* Render the base plane of a view from n boxes (shear-warp) or the screen
 * plane (ray casting), composited along the kd tree.  The result plane covers
 * the whole base plane (or screen) so planes of different n compare pixelwise. */
static inline void tu_render_plane(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                                   int n, int raycast, float step, spsw_plane_t *out)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    spsw_partition_t *p = NULL;
    assert_int_equal(spsw_partition_create(&p, d.domain, n, NULL), 0);
    spsw_plane_t *pl = calloc((size_t)n, sizeof *pl);
    assert_non_null(pl);
    for (int i = 0; i < n; i++) {
        spsw_box_t b;
        spsw_rect_t fp;
        assert_int_equal(spsw_partition_box(p, i, &b, NULL), 0);
        if (raycast) assert_int_equal(spsw_raycast_footprint(f, &b, &fp), 0);
        else assert_int_equal(spsw_box_footprint(f, &b, &fp), 0);
        assert_int_equal(spsw_plane_alloc(&pl[i], &fp, NULL), 0);
        int rc = raycast ? spsw_raycast_box(r, vol, f, &b, step, &pl[i]) : spsw_render_box(r, vol, f, &b, &pl[i]);
        if (rc != 0) fprintf(stderr, "render failed: %s\n", spsw_renderer_errmsg(r));
        assert_int_equal(rc, 0);
    }
    spsw_rect_t all = raycast ? (spsw_rect_t){0, 0, f->camera.width, f->camera.height}
                              : (spsw_rect_t){0, 0, f->width, f->height};
    assert_int_equal(spsw_plane_alloc(out, &all, NULL), 0);
    assert_int_equal(spsw_composite_tree_mode(p, f, pl, out, NULL, spsw_renderer_get_mode(r)), 0);
    for (int i = 0; i < n; i++) spsw_plane_free(&pl[i], NULL);
    free(pl);
    spsw_partition_destroy(p);
}

static inline double tu_plane_maxdiff(const spsw_plane_t *a, const spsw_plane_t *b)
{
    assert_int_equal(a->w, b->w);
    assert_int_equal(a->h, b->h);
    double m = 0;
    for (int y = 0; y < a->h; y++)
        for (int x = 0; x < 4 * a->w; x++) {
            double d = fabs((double)a->rgba[y * a->stride + x] - (double)b->rgba[y * b->stride + x]);
            if (d > m) m = d;
        }
    return m;
}

static inline double tu_plane_sum_alpha(const spsw_plane_t *a)
{
    double s = 0;
    for (int y = 0; y < a->h; y++)
        for (int x = 0; x < a->w; x++) s += a->rgba[y * a->stride + 4 * x + 3];
    return s;
}

static inline int tu_rgba_maxdiff(const uint8_t *a, const uint8_t *b, size_t n)
{
    int m = 0;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a[i] - (int)b[i]);
        if (d > m) m = d;
    }
    return m;
}

/* A constant cube of value 1 (f32, n^3) under a flat transfer function of
 * opacity alpha over 0..2, and a renderer without shading: the volume of
 * the opacity and silhouette checks. */
typedef struct {
    float *data;
    int dims[3];
    spsw_volume_t *v;
    spsw_tf_t *tf;
    spsw_renderer_t *r;
} tu_cube_t;

static inline void tu_cube_open(tu_cube_t *c, int n, float alpha)
{
    c->data = malloc(sizeof(float) * (size_t)n * n * n);
    assert_non_null(c->data);
    for (size_t i = 0; i < (size_t)n * n * n; i++) c->data[i] = 1.0f;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_F32;
    d.dims[0] = d.dims[1] = d.dims[2] = n;
    d.data = c->data;
    c->dims[0] = c->dims[1] = c->dims[2] = n;
    assert_int_equal(spsw_volume_create(&c->v, &d, NULL), 0);
    assert_int_equal(spsw_tf_create(&c->tf, 256, 0, 2, NULL), 0);
    const spsw_tf_point_t pt = {0, 1, 1, 1, alpha};
    assert_int_equal(spsw_tf_set_points(c->tf, &pt, 1), 0);
    assert_int_equal(spsw_renderer_create(&c->r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(c->r, c->tf), 0);
    spsw_shading_t sh;
    spsw_shading_default(&sh);
    sh.enabled = 0;
    assert_int_equal(spsw_renderer_set_shading(c->r, &sh), 0);
}

static inline void tu_cube_close(tu_cube_t *c)
{
    spsw_renderer_destroy(c->r);
    spsw_tf_destroy(c->tf);
    spsw_volume_destroy(c->v);
    free(c->data);
}

#endif
