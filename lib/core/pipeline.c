/* The whole single-process pipeline: factor, partition, render every box,
 * composite along the kd tree in BSP order, warp. */
#include <string.h>
#include <time.h>

#include "internal.h"


/* Planes kept from call to call: one per box and the composited one. */
typedef struct {
    spsw_plane_t *planes;
    size_t *caps;          /* floats allocated behind each plane (last: final) */
    int n;
    spsw_plane_t final;
} pipe_scratch_t;

void spsw__renderer_free_scratch(spsw_renderer_t *r)
{
    pipe_scratch_t *s = r->scratch;
    if (!s) return;
    for (int i = 0; i < s->n; i++) spsw__free(&r->alloc, s->planes[i].rgba);
    spsw__free(&r->alloc, s->final.rgba);
    spsw__free(&r->alloc, s->planes);
    spsw__free(&r->alloc, s->caps);
    spsw__free(&r->alloc, s);
    r->scratch = NULL;
}

/* Give plane p the rect, reusing its memory when large enough. */
static int plane_fit(spsw_renderer_t *r, spsw_plane_t *p, size_t *cap, const spsw_rect_t *rc)
{
    size_t n;
    if (spsw__mul_size(4 * (size_t)rc->w, (size_t)rc->h, &n)) return SPSW_ERANGE;
    if (n > *cap || !p->rgba) {
        spsw__free(&r->alloc, p->rgba);
        p->rgba = NULL;
        *cap = 0;
        if (n > 0) {
            p->rgba = spsw__calloc(&r->alloc, n, sizeof(float));
            if (!p->rgba) return SPSW_ENOMEM;
            *cap = n;
        }
    }
    /* (not cleared: the renderers and the compositor clear what they write) */
    p->x = rc->x;
    p->y = rc->y;
    p->w = rc->w;
    p->h = rc->h;
    p->stride = 4 * (size_t)rc->w;
    return SPSW_OK;
}

static pipe_scratch_t *pipe_scratch(spsw_renderer_t *r, int n)
{
    pipe_scratch_t *s = r->scratch;
    if (s && s->n == n) return s;
    spsw__renderer_free_scratch(r);
    s = spsw__calloc(&r->alloc, 1, sizeof *s);
    if (!s) return NULL;
    r->scratch = s;
    s->planes = spsw__calloc(&r->alloc, (size_t)n, sizeof *s->planes);
    s->caps = spsw__calloc(&r->alloc, (size_t)n + 1, sizeof *s->caps);
    if (!s->planes || !s->caps) {
        spsw__renderer_free_scratch(r);
        return NULL;
    }
    s->n = n;
    return s;
}

SPSW_API void spsw_render_opts_default(spsw_render_opts_t *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->parts = 1;
    o->method = SPSW_SHEARWARP;
    o->step = 0.5f;
    o->background[3] = 1.0f;
    o->supersample = 1;
}

/* The arguments spsw_render_image accepts (message set otherwise). */
static int image_args(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_camera_t *cam,
                      const spsw_render_opts_t *o, const uint8_t *rgba8, size_t stride)
{
    if (!vol || !cam || !o || !rgba8) {
        spsw__renderer_error(r, "spsw_render_image: NULL argument");
        return SPSW_EINVAL;
    }
    if (o->method != SPSW_SHEARWARP && o->method != SPSW_RAYCAST) {
        spsw__renderer_error(r, "unknown method %d", (int)o->method);
        return SPSW_EINVAL;
    }
    if (o->supersample < 0 || o->supersample > SPSW_MAX_SUPERSAMPLE) {
        spsw__renderer_error(r, "supersample %d outside 1..%d", o->supersample, SPSW_MAX_SUPERSAMPLE);
        return SPSW_EINVAL;
    }
    if (stride < 4 * (size_t)(cam->width > 0 ? cam->width : 0)) {
        spsw__renderer_error(r, "stride %zu too small for width %d", stride, cam->width);
        return SPSW_EINVAL;
    }
    for (int d = 0; d < 3; d++)
        if (vol->offset[d] != 0 || vol->dims[d] != vol->domain[d]) {
            spsw__renderer_error(r, "spsw_render_image needs a whole volume (this one is a block)");
            return SPSW_EINVAL;
        }
    return SPSW_OK;
}

/* Every box of the partition into its plane (its footprint, kept buffers). */
static int render_boxes(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                        const spsw_partition_t *p, const spsw_render_opts_t *o, pipe_scratch_t *ps)
{
    const int ray = o->method == SPSW_RAYCAST;
    int rc = SPSW_OK;
    for (int i = 0; i < o->parts && rc == SPSW_OK; i++) {
        spsw_box_t b;
        spsw_rect_t fp;
        spsw_partition_box(p, i, &b, NULL);
        rc = ray ? spsw_raycast_footprint(f, &b, &fp) : spsw_box_footprint(f, &b, &fp);
        if (rc == SPSW_OK) rc = plane_fit(r, &ps->planes[i], &ps->caps[i], &fp);
        if (rc == SPSW_OK)
            rc = ray ? spsw_raycast_box(r, vol, f, &b, o->step, &ps->planes[i])
                     : spsw_render_box(r, vol, f, &b, &ps->planes[i]);
    }
    return rc;
}

SPSW_API int spsw_render_image(spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_camera_t *cam,
                               const spsw_render_opts_t *o, uint8_t *rgba8, size_t stride,
                               spsw_stats_t *stats)
{
    if (!r) return SPSW_EINVAL;
    r->errmsg[0] = 0;
    int rc = image_args(r, vol, cam, o, rgba8, stride);
    if (rc < 0) return rc;
    spsw_stats_t st;
    memset(&st, 0, sizeof st);
    double t0 = spsw__now_ms();
    spsw_factor_t f;
    const int ss = o->method == SPSW_SHEARWARP && o->supersample > 1 ? o->supersample : 1;
    rc = spsw_factor_compute_supersampled(&f, cam, vol->domain, vol->spacing, ss);
    if (rc < 0) {
        spsw__renderer_error(r, "cannot factor the view: %s", spsw_strerror(rc));
        return rc;
    }
    double t1 = spsw__now_ms();
    st.factor_ms = t1 - t0;
    st.base_width = f.width;
    st.base_height = f.height;
    st.parts = o->parts;
    spsw_partition_t *p = NULL;
    /* the boxes tile the crop (the whole domain without one) */
    spsw_box_t region = {{0, 0, 0}, {vol->domain[0], vol->domain[1], vol->domain[2]}};
    if (!spsw__crop_box(r, &region, &region)) {
        spsw__renderer_error(r, "the crop box [%d,%d)x[%d,%d)x[%d,%d) is outside the %dx%dx%d domain",
                             r->crop.lo[0], r->crop.hi[0], r->crop.lo[1], r->crop.hi[1], r->crop.lo[2],
                             r->crop.hi[2], vol->domain[0], vol->domain[1], vol->domain[2]);
        return SPSW_ERANGE;
    }
    rc = spsw_partition_create_region(&p, vol->domain, &region, o->parts, &r->alloc);
    if (rc < 0) {
        spsw__renderer_error(r, "cannot partition %dx%dx%d into %d boxes: %s", vol->domain[0],
                             vol->domain[1], vol->domain[2], o->parts, spsw_strerror(rc));
        return rc;
    }
    const int n = o->parts;
    pipe_scratch_t *ps = pipe_scratch(r, n);
    if (!ps) {
        rc = SPSW_ENOMEM;
        goto done;
    }
    spsw_plane_t *planes = ps->planes;
    const int ray = o->method == SPSW_RAYCAST;
    rc = render_boxes(r, vol, &f, p, o, ps);
    if (rc < 0) goto done;
    double t2 = spsw__now_ms();
    st.render_ms = t2 - t1;
    spsw_rect_t all = {0, 0, 0, 0};
    for (int i = 0; i < n; i++) {
        spsw_rect_t ri = {planes[i].x, planes[i].y, planes[i].w, planes[i].h};
        spsw_rect_union(&all, &ri, &all);
    }
    spsw_plane_t *final = &planes[0];
    if (n > 1) {
        rc = plane_fit(r, &ps->final, &ps->caps[n], &all);
        if (rc == SPSW_OK) rc = spsw_composite_tree_mode(p, &f, planes, &ps->final, &r->alloc, r->mode);
        if (rc < 0) goto done;
        final = &ps->final;
    }
    /* a projection's (value, samples) pixels become RGBA before the warp */
    if (r->mode != SPSW_MODE_COMPOSITE) spsw_plane_project_finish(final, r->mode, r->tf);
    double t3 = spsw__now_ms();
    st.composite_ms = t3 - t2;
    if (ray) rc = spsw_plane_to_rgba8(final, o->background, rgba8, cam->width, cam->height, stride);
    else if (o->warp) rc = o->warp(o->warp_user, &f, final, o->background, rgba8, cam->width, cam->height, stride);
    else rc = spsw__warp(r, &f, final, o->background, rgba8, cam->width, cam->height, stride);
    if (rc < 0) spsw__renderer_error(r, "warp failed: %s", spsw_strerror(rc));
    double t4 = spsw__now_ms();
    st.warp_ms = t4 - t3;
    st.total_ms = t4 - t0;
done:
    if (rc < 0 && r->errmsg[0] == 0) spsw__renderer_error(r, "%s", spsw_strerror(rc));
    spsw_partition_destroy(p);
    if (stats) *stats = st;
    return rc;
}
