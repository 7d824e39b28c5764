/*
 * spsw-bench-volpack: spsw side by side with VolPack (Lacroute's shear-warp
 * library), one thread each, parallel projection, the same data, the same
 * image size, the transfer function of VolPack's example on both sides
 * (density ramp 0->1 over 0..24 times gradient-magnitude ramp 0->1 over
 * 5..20), the example's material and light, early ray termination at 0.95.
 *
 *   spsw-bench-volpack --volume NAME [--den PATH] [--size 512] [--views 36]
 *                      [--frames 20] [--steps 20] [--warmup 2] [--images DIR]
 *
 * (a) per frame: VolPack's fastest path, a classified run-length-encoded
 *     volume (vpClassifyScalars once, then per frame vpShadeTable +
 *     vpRenderClassifiedVolume), against spsw_render_image (one box, CPU
 *     warp) -- for the same view, alternately, so both sides see the same
 *     machine conditions.
 * (b) per simulation step (new data every step, two different arrays
 *     alternating): VolPack must compute normals and classify
 *     (vpClassifyScalars) before it renders; spsw points its volume at the
 *     new array (spsw_volume_set_data) and renders.
 * One JSON record per line on stdout.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <volpack.h>

#include "common.h"
#include "spsw.h"

typedef struct {
    short normal;
    unsigned char density;
    unsigned char gradient;
} voxel_t;

#define F_NORMAL 0
#define F_DENSITY 1
#define F_GRADIENT 2

typedef struct {
    vpContext *vpc;
    voxel_t *vox;
    float dens_ramp[256];
    float grad_ramp[VP_GRAD_MAX + 1];
    float *shade_table;
    unsigned char *img;
    int dims[3], size;
    double half;   /* half the window, object units */
} vp_t;

static int vp_fail(vp_t *v, const char *what)
{
    fprintf(stderr, "spsw-bench-volpack: %s: %s\n", what, vpGetErrorString(vpGetError(v->vpc)));
    return -1;
}

static int vp_setup(vp_t *v, const int dims[3], int size)
{
    memset(v, 0, sizeof *v);
    memcpy(v->dims, dims, sizeof v->dims);
    v->size = size;
    size_t n = (size_t)dims[0] * dims[1] * dims[2];
    v->vox = calloc(n, sizeof *v->vox);
    v->shade_table = calloc((size_t)(VP_NORM_MAX + 1) * 3, sizeof(float));
    v->img = calloc((size_t)size * size, 4);
    v->vpc = vpCreateContext();
    if (!v->vox || !v->shade_table || !v->img || !v->vpc) return -1;
    vpContext *c = v->vpc;
    if (vpSetVolumeSize(c, dims[0], dims[1], dims[2]) != VP_OK) return vp_fail(v, "vpSetVolumeSize");
    vpSetVoxelSize(c, sizeof(voxel_t), 3, 2, 2);
    vpSetVoxelField(c, F_NORMAL, sizeof(short), offsetof(voxel_t, normal), VP_NORM_MAX);
    vpSetVoxelField(c, F_DENSITY, 1, offsetof(voxel_t, density), 255);
    vpSetVoxelField(c, F_GRADIENT, 1, offsetof(voxel_t, gradient), VP_GRAD_MAX);
    if (vpSetRawVoxels(c, v->vox, (int)(n * sizeof(voxel_t)), sizeof(voxel_t), dims[0] * (int)sizeof(voxel_t),
                       dims[0] * dims[1] * (int)sizeof(voxel_t)) != VP_OK)
        return vp_fail(v, "vpSetRawVoxels");
    int dx[3] = {0, 24, 255};
    float dy[3] = {0.0f, 1.0f, 1.0f};
    vpRamp(v->dens_ramp, sizeof(float), 3, dx, dy);
    int gx[4] = {0, 5, 20, VP_GRAD_MAX};
    float gy[4] = {0.0f, 0.0f, 1.0f, 1.0f};
    vpRamp(v->grad_ramp, sizeof(float), 4, gx, gy);
    vpSetClassifierTable(c, 0, F_DENSITY, v->dens_ramp, sizeof v->dens_ramp);
    vpSetClassifierTable(c, 1, F_GRADIENT, v->grad_ramp, sizeof v->grad_ramp);
    vpSetd(c, VP_MIN_VOXEL_OPACITY, 0.05);
    if (vpSetLookupShader(c, 3, 1, F_NORMAL, v->shade_table, (VP_NORM_MAX + 1) * 3 * (int)sizeof(float), 0,
                          NULL, 0) != VP_OK)
        return vp_fail(v, "vpSetLookupShader");
    vpSetMaterial(c, VP_MATERIAL0, VP_AMBIENT, VP_BOTH_SIDES, 0.18, 0.18, 0.18);
    vpSetMaterial(c, VP_MATERIAL0, VP_DIFFUSE, VP_BOTH_SIDES, 0.35, 0.35, 0.35);
    vpSetMaterial(c, VP_MATERIAL0, VP_SPECULAR, VP_BOTH_SIDES, 0.39, 0.39, 0.39);
    vpSetMaterial(c, VP_MATERIAL0, VP_SHINYNESS, VP_BOTH_SIDES, 10.0, 0.0, 0.0);
    vpSetLight(c, VP_LIGHT0, VP_DIRECTION, 0.3, 0.3, 1.0);
    vpSetLight(c, VP_LIGHT0, VP_COLOR, 1.0, 1.0, 1.0);
    vpEnable(c, VP_LIGHT0, 1);
    vpSetd(c, VP_MAX_RAY_OPACITY, BENCH_ERT);
    /* the window frames the bounding sphere (VolPack scales the longest
     * side of the volume to 1) like spsw_camera_orbit does */
    int mx = dims[0];
    if (dims[1] > mx) mx = dims[1];
    if (dims[2] > mx) mx = dims[2];
    v->half = 0.5 * sqrt((double)dims[0] * dims[0] + (double)dims[1] * dims[1] + (double)dims[2] * dims[2]) / mx;
    vpCurrentMatrix(c, VP_PROJECT);
    vpIdentityMatrix(c);
    vpWindow(c, VP_PARALLEL, -v->half, v->half, -v->half, v->half, -v->half, v->half);
    vpCurrentMatrix(c, VP_MODEL);
    if (vpSetImage(c, v->img, size, size, size * 4, VP_RGBA) != VP_OK) return vp_fail(v, "vpSetImage");
    return 0;
}

static void vp_destroy(vp_t *v)
{
    if (v->vpc) vpDestroyContext(v->vpc);
    free(v->vox);
    free(v->shade_table);
    free(v->img);
}

/* Normals, gradients and the run-length-encoded classified volume from new data. */
static int vp_classify(vp_t *v, unsigned char *dens)
{
    size_t n = (size_t)v->dims[0] * v->dims[1] * v->dims[2];
    vpDestroyClassifiedVolume(v->vpc);
    if (vpClassifyScalars(v->vpc, dens, (int)n, F_DENSITY, F_GRADIENT, F_NORMAL) != VP_OK)
        return vp_fail(v, "vpClassifyScalars");
    return 0;
}

/* The model matrix of view `view` of the rotation: turn about the vertical
 * axis, then tilt 20 degrees (like spsw's orbit camera). */
static void vp_view(vp_t *v, int view, int nviews)
{
    vpContext *c = v->vpc;
    vpCurrentMatrix(c, VP_MODEL);
    vpIdentityMatrix(c);
    vpSeti(c, VP_CONCAT_MODE, VP_CONCAT_LEFT);
    vpRotate(c, VP_X_AXIS, -90.0);                 /* volume z up */
    vpRotate(c, VP_Y_AXIS, 360.0 * view / nviews);
    vpRotate(c, VP_X_AXIS, 20.0);
}

static int vp_frame(vp_t *v)
{
    if (vpShadeTable(v->vpc) != VP_OK) return vp_fail(v, "vpShadeTable");
    if (vpRenderClassifiedVolume(v->vpc) != VP_OK) return vp_fail(v, "vpRenderClassifiedVolume");
    return 0;
}

static void save_png(const char *dir, const char *name, const char *vol, int size, const unsigned char *rgba)
{
    if (!dir) return;
    char path[1024];
    snprintf(path, sizeof path, "%s/volpack_%s_%s_%d.png", dir, vol, name, size);
    for (char *p = path + strlen(dir) + 1; *p; p++)
        if (*p == ':') *p = '-';
    /* show over opaque black */
    uint8_t *tmp = malloc((size_t)size * size * 4);
    if (!tmp) return;
    for (size_t i = 0; i < (size_t)size * size; i++) {
        memcpy(tmp + 4 * i, rgba + 4 * i, 3);
        tmp[4 * i + 3] = 255;
    }
    spsw_write_png(path, tmp, size, size, 4 * (size_t)size);
    free(tmp);
}

static void emit(const char *method, const char *vol, const int dims[3], int size, const char *metric, double *v,
                 int n, const char *extra)
{
    bench_rec_t r = {"volpack", method, vol, {dims[0], dims[1], dims[2]}, size, 1, 1, metric, "ms", extra};
    bench_stat_t s;
    bench_stat(v, n, &s);
    bench_emit(stdout, &r, &s);
}

static void emit_t(const char *method, const char *vol, const int dims[3], int size, int threads, const char *metric,
                   const char *unit, double *v, int n, const char *extra)
{
    bench_rec_t r = {"volpack", method, vol, {dims[0], dims[1], dims[2]}, size, 1, threads, metric, unit, extra};
    bench_stat_t s;
    bench_stat(v, n, &s);
    bench_emit(stdout, &r, &s);
}

int main(int argc, char **argv)
{
    const char *volname = NULL, *den = "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den", *images = NULL;
    int size = 512, views = 36, frames = 20, steps = 20, warmup = 2;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) { fprintf(stderr, "spsw-bench-volpack: %s needs a value\n", a); return 2; }
        i++;
        if (!strcmp(a, "--volume")) volname = v;
        else if (!strcmp(a, "--den")) den = v;
        else if (!strcmp(a, "--images")) images = v;
        else if (!strcmp(a, "--size")) size = atoi(v);
        else if (!strcmp(a, "--views")) views = atoi(v);
        else if (!strcmp(a, "--frames")) frames = atoi(v);
        else if (!strcmp(a, "--steps")) steps = atoi(v);
        else if (!strcmp(a, "--warmup")) warmup = atoi(v);
        else { fprintf(stderr, "spsw-bench-volpack: unknown option %s\n", a); return 2; }
    }
    if (!volname || size < 16 || size > 4096 || views < 1 || frames < 1 || steps < 1 || warmup < 0) {
        fprintf(stderr, "usage: spsw-bench-volpack --volume NAME [--den PATH] [--size 512] [--views 36] "
                        "[--frames 20] [--steps 20] [--warmup 2] [--images DIR]\n");
        return 2;
    }
    char err[512] = "";
    spsw_volume_t *src = NULL, *vol = NULL;
    int rc = bench_volume(&src, volname, den, err, sizeof err);
    if (rc < 0) { fprintf(stderr, "spsw-bench-volpack: %s\n", err); return 2; }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(src, &d);
    const size_t n = (size_t)d.dims[0] * d.dims[1] * d.dims[2];
    /* two time steps: the data, and the data moved by one voxel along x */
    unsigned char *stepA = malloc(n), *stepB = malloc(n);
    double *tv = calloc((size_t)(frames > steps ? frames : steps), sizeof *tv);
    double *ts = calloc((size_t)(frames > steps ? frames : steps), sizeof *ts);
    double *tc = calloc((size_t)steps, sizeof *tc);
    const int nmax = frames > steps ? frames : steps;
    double *cv = calloc((size_t)nmax, sizeof *cv), *cs = calloc((size_t)nmax, sizeof *cs);
    double *cc2 = calloc((size_t)nmax, sizeof *cc2);
    uint8_t *px = malloc((size_t)size * size * 4);
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    vp_t vp;
    memset(&vp, 0, sizeof vp);
    int status = 1;
    if (!stepA || !stepB || !tv || !ts || !tc || !cv || !cs || !cc2 || !px) goto out;
    memcpy(stepA, d.data, n);
    for (size_t i = 0; i < n; i++) stepB[i] = (i % (size_t)d.dims[0]) ? stepA[i - 1] : stepA[i];
    spsw_volume_desc_t bd = d;
    bd.data = stepA;
    bd.copy = 0;
    if (spsw_volume_create(&vol, &bd, NULL) < 0) goto out;
    if (bench_tf(&tf) < 0 || spsw_renderer_create(&r, NULL) < 0) goto out;
    spsw_shading_t sh;
    bench_shading(&sh);
    spsw_renderer_set_tf(r, tf);
    spsw_renderer_set_shading(r, &sh);
    spsw_renderer_set_ert(r, BENCH_ERT);
    spsw_renderer_set_threads(r, 1);
    spsw_render_opts_t ro;
    spsw_render_opts_default(&ro);
    ro.parts = 1;
    ro.method = SPSW_SHEARWARP;
    if (vp_setup(&vp, d.dims, size) < 0) goto out;
    fprintf(stderr, "spsw-bench-volpack: %s %dx%dx%d, %dx%d image\n", volname, d.dims[0], d.dims[1], d.dims[2],
            size, size);

    /* (a) per frame */
    double t0 = bench_now_ms();
    if (vp_classify(&vp, stepA) < 0) goto out;
    double classify_once = bench_now_ms() - t0;
    for (int k = -warmup; k < frames; k++) {
        int view = bench_view_index(k < 0 ? frames + k : k, frames, views);
        vp_view(&vp, view, views);
        double ac = bench_cpu_ms(), a = bench_now_ms();
        if (vp_frame(&vp) < 0) goto out;
        double b = bench_now_ms(), bc = bench_cpu_ms();
        spsw_camera_t cam;
        if (bench_camera(&cam, vol, view, views, size, size) < 0) goto out;
        double cc = bench_cpu_ms(), c = bench_now_ms();
        if (spsw_render_image(r, vol, &cam, &ro, px, 4 * (size_t)size, NULL) < 0) {
            fprintf(stderr, "spsw-bench-volpack: spsw: %s\n", spsw_renderer_errmsg(r));
            goto out;
        }
        double e = bench_now_ms(), ec = bench_cpu_ms();
        if (k >= 0) {
            tv[k] = b - a;
            ts[k] = e - c;
            cv[k] = bc - ac;
            cs[k] = ec - cc;
        }
        if (k == 0) {
            save_png(images, "volpack", volname, size, vp.img);
            save_png(images, "spsw", volname, size, px);
        }
    }
    char extra[256];
    snprintf(extra, sizeof extra,
             "\"views\": %d, \"rotation_views\": %d, \"warmup\": %d, \"ert\": %.2f, \"path\": "
             "\"classified RLE volume: vpShadeTable + vpRenderClassifiedVolume\", \"classify_once_ms\": %.3f",
             frames < views ? frames : views, views, warmup, (double)BENCH_ERT, classify_once);
    emit("volpack", volname, d.dims, size, "frame", tv, frames, extra);
    emit("volpack", volname, d.dims, size, "frame_cpu", cv, frames, extra);
    snprintf(extra, sizeof extra,
             "\"views\": %d, \"rotation_views\": %d, \"warmup\": %d, \"ert\": %.2f, \"path\": "
             "\"spsw_render_image, 1 box, CPU warp\"",
             frames < views ? frames : views, views, warmup, (double)BENCH_ERT);
    emit("spsw", volname, d.dims, size, "frame", ts, frames, extra);
    emit("spsw", volname, d.dims, size, "frame_cpu", cs, frames, extra);

    /* what the renderer keeps for this volume after the rotation (all principal axes seen) */
    {
        spsw_cache_info_t ci;
        spsw_renderer_get_cache_info(r, &ci);
        double b = (double)ci.bytes, vx = (double)ci.voxels, per = ci.voxels ? b / vx : 0.0;
        snprintf(extra, sizeof extra, "\"entries\": %d, \"runs\": %zu, \"volume_voxels\": %zu, \"builds\": %lu, "
                 "\"hits\": %lu, \"how\": \"spsw_renderer_get_cache_info after the per-frame rotation\"",
                 ci.entries, ci.runs, n, ci.builds, ci.hits);
        emit_t("spsw", volname, d.dims, size, 1, "cache_bytes", "bytes", &b, 1, extra);
        emit_t("spsw", volname, d.dims, size, 1, "cache_voxels", "voxels", &vx, 1, extra);
        emit_t("spsw", volname, d.dims, size, 1, "cache_bytes_per_kept_voxel", "bytes", &per, 1, extra);
    }

    /* (a2) the same frames with 2 threads (wall clock: thread scaling), and
     * (a3) perspective (30 degrees, the same orbit), one thread, CPU time */
    {
        spsw_renderer_t *r2 = NULL;
        if (spsw_renderer_create(&r2, NULL) < 0) goto out;
        spsw_renderer_set_tf(r2, tf);
        spsw_renderer_set_shading(r2, &sh);
        spsw_renderer_set_ert(r2, BENCH_ERT);
        spsw_renderer_set_threads(r2, 2);
        double *t1 = calloc((size_t)frames, sizeof *t1), *t2 = calloc((size_t)frames, sizeof *t2);
        double *tp = calloc((size_t)frames, sizeof *tp), *tq = calloc((size_t)frames, sizeof *tq);
        int ok = t1 && t2 && tp && tq;
        /* threads: each view with one thread, then with two, frame by frame
         * (so a change of the machine's load hits both sides alike; each
         * renderer's preprocessed boxes warm in its cache, as a viewer's are) */
        for (int k = -warmup; ok && k < frames; k++) {
            int view = bench_view_index(k < 0 ? frames + k : k, frames, views);
            spsw_camera_t cam;
            if (bench_camera(&cam, vol, view, views, size, size) < 0) { ok = 0; break; }
            for (int pass = 0; ok && pass < 2; pass++) {
                double a = bench_now_ms();
                ok = spsw_render_image(pass ? r2 : r, vol, &cam, &ro, px, 4 * (size_t)size, NULL) == 0;
                double b = bench_now_ms();
                if (k >= 0) (pass ? t2 : t1)[k] = b - a;
            }
        }
        for (int k = -warmup; ok && k < frames; k++) {
            int view = bench_view_index(k < 0 ? frames + k : k, frames, views);
            spsw_camera_t cam, pc;
            if (bench_camera(&cam, vol, view, views, size, size) < 0) { ok = 0; break; }
            spsw_volume_desc_t vd;
            spsw_volume_get_desc(vol, &vd);
            if (spsw_camera_orbit(&pc, vd.domain, vd.spacing, 360.0 * view / views, 20.0, 0.0, 30.0, size, size) < 0) {
                ok = 0;
                break;
            }
            double pc0 = bench_cpu_ms();
            ok = spsw_render_image(r, vol, &pc, &ro, px, 4 * (size_t)size, NULL) == 0;
            double pc1 = bench_cpu_ms(), qc0 = bench_cpu_ms();
            ok = ok && spsw_render_image(r, vol, &cam, &ro, px, 4 * (size_t)size, NULL) == 0;
            double qc1 = bench_cpu_ms();
            if (k >= 0) {
                tp[k] = pc1 - pc0;
                tq[k] = qc1 - qc0;
            }
            if (k == 0) save_png(images, "spsw-perspective", volname, size, px);
        }
        if (ok) {
            snprintf(extra, sizeof extra, "\"views\": %d, \"warmup\": %d, \"ert\": %.2f, \"how\": \"wall clock, "
                     "1 thread and 2 threads alternating frame by frame (separate renderers)\"", frames < views ? frames : views, warmup,
                     (double)BENCH_ERT);
            emit_t("spsw", volname, d.dims, size, 1, "frame_wall_1thread", "ms", t1, frames, extra);
            emit_t("spsw", volname, d.dims, size, 2, "frame_wall_2threads", "ms", t2, frames, extra);
            snprintf(extra, sizeof extra, "\"views\": %d, \"warmup\": %d, \"ert\": %.2f, \"fov_deg\": 30, "
                     "\"how\": \"thread CPU time, perspective and parallel alternating frame by frame\"",
                     frames < views ? frames : views, warmup, (double)BENCH_ERT);
            emit_t("spsw", volname, d.dims, size, 1, "frame_perspective_cpu", "ms", tp, frames, extra);
            emit_t("spsw", volname, d.dims, size, 1, "frame_parallel_cpu", "ms", tq, frames, extra);
        }
        free(t1);
        free(t2);
        free(tp);
        free(tq);
        spsw_renderer_destroy(r2);
        if (!ok) goto out;
    }

    /* (b) per simulation step: new data each step */
    for (int k = -warmup; k < steps; k++) {
        int view = bench_view_index(k < 0 ? steps + k : k, steps, views);
        unsigned char *data = ((k + warmup) % 2) ? stepB : stepA;
        vp_view(&vp, view, views);
        double ac = bench_cpu_ms(), a = bench_now_ms();
        if (vp_classify(&vp, data) < 0) goto out;
        double a2 = bench_now_ms(), a2c = bench_cpu_ms();
        if (vp_frame(&vp) < 0) goto out;
        double b = bench_now_ms(), bc = bench_cpu_ms();
        spsw_camera_t cam;
        if (bench_camera(&cam, vol, view, views, size, size) < 0) goto out;
        double cc = bench_cpu_ms(), c = bench_now_ms();
        if (spsw_volume_set_data(vol, data) < 0 ||
            spsw_render_image(r, vol, &cam, &ro, px, 4 * (size_t)size, NULL) < 0) {
            fprintf(stderr, "spsw-bench-volpack: spsw: %s\n", spsw_renderer_errmsg(r));
            goto out;
        }
        double e = bench_now_ms(), ec = bench_cpu_ms();
        if (k >= 0) {
            tv[k] = b - a;
            tc[k] = a2 - a;
            cc2[k] = a2c - ac;
            ts[k] = e - c;
            cv[k] = bc - ac;
            cs[k] = ec - cc;
        }
    }
    snprintf(extra, sizeof extra,
             "\"views\": %d, \"rotation_views\": %d, \"warmup\": %d, \"ert\": %.2f, \"path\": "
             "\"vpClassifyScalars (normals + classification + RLE) + vpShadeTable + vpRenderClassifiedVolume\"",
             steps < views ? steps : views, views, warmup, (double)BENCH_ERT);
    emit("volpack", volname, d.dims, size, "step", tv, steps, extra);
    emit("volpack", volname, d.dims, size, "step_cpu", cv, steps, extra);
    emit("volpack", volname, d.dims, size, "step_classify_part", tc, steps, extra);
    emit("volpack", volname, d.dims, size, "step_classify_part_cpu", cc2, steps, extra);
    snprintf(extra, sizeof extra,
             "\"views\": %d, \"rotation_views\": %d, \"warmup\": %d, \"ert\": %.2f, \"path\": "
             "\"spsw_volume_set_data + spsw_render_image, 1 box, CPU warp\"",
             steps < views ? steps : views, views, warmup, (double)BENCH_ERT);
    emit("spsw", volname, d.dims, size, "step", ts, steps, extra);
    emit("spsw", volname, d.dims, size, "step_cpu", cs, steps, extra);
    status = 0;
out:
    vp_destroy(&vp);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    spsw_volume_destroy(src);
    free(stepA);
    free(stepB);
    free(tv);
    free(ts);
    free(tc);
    free(cv);
    free(cs);
    free(cc2);
    free(px);
    return status;
}
