/* spsw-render: render a volume to a PNG in one process. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli_common.h"
#include "spsw.h"
#ifdef SPSW_HAVE_GL
#include "spsw_gl.h"
#endif

#ifdef SPSW_HAVE_GL
/* The GL warp, falling back to the CPU warp for a frame it cannot do (a
 * visible base plane over the texture limit, a GL error). */
static int warp_gl_or_cpu(void *user, const spsw_factor_t *f, const spsw_plane_t *base, const float bg[4],
                          uint8_t *rgba8, int width, int height, size_t stride)
{
    int rc = spsw_glwarp_warp(user, f, base, bg, rgba8, width, height, stride);
    if (rc < 0) {
        fprintf(stderr, "warning: %s; this frame is warped on the CPU\n", spsw_glwarp_errmsg(user));
        rc = spsw_warp_cpu(f, base, bg, rgba8, width, height, stride);
    }
    return rc;
}
#endif

static void usage(FILE *f)
{
    fprintf(f,
            "usage: spsw-render (--volume PATH | --synthetic NAME[:N]) [options] --out FILE.png\n"
            "       spsw-render --info FILE [--array NAME]\n"
            "Renders a volume by spatially partitioned shear-warp (or ray casting) in one process.\n\n");
    spsw_cli_print_common_help(f);
    fprintf(f, "  --info FILE            print what the reader found (dims, types, spacing, orientation,\n"
               "                         value range, NaN count) and exit without rendering\n"
               "  --array NAME           .vti: the point-data array to read (default: active Scalars, else first)\n");
    fprintf(f, "  --help                 this text\n\nExit status: 0 success, 2 bad arguments or input, 1 rendering failure.\n");
}

static const char *dtype_name(spsw_dtype_t t)
{
    return t == SPSW_U8 ? "u8" : t == SPSW_U16 ? "u16" : t == SPSW_F32 ? "f32" : "?";
}

/* --info: what was read, without rendering.  Exit status 0, or 2 when the
 * file cannot be read. */
static int print_info(const char *path, const spsw_read_opts_t *ro)
{
    spsw_volume_t *vol = NULL;
    spsw_read_info_t in;
    char err[512];
    int rc = spsw_volume_read_info(&vol, path, ro, &in, err, sizeof err);
    if (rc < 0) {
        fprintf(stderr, "error: %s (%s)\n", err[0] ? err : path, spsw_strerror(rc));
        return SPSW_CLI_EXIT_USAGE;
    }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    size_t n = (size_t)d.dims[0] * d.dims[1] * d.dims[2], nans = 0, finite = 0;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) { /* volumes from files are packed */
        double v = d.dtype == SPSW_U8 ? ((const uint8_t *)d.data)[i]
                 : d.dtype == SPSW_U16 ? ((const uint16_t *)d.data)[i] : ((const float *)d.data)[i];
        if (isnan(v)) { nans++; continue; }
        if (isinf(v)) continue;
        finite++;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
    }
    printf("file:        %s\n", path);
    printf("format:      %s\n", in.format);
    printf("dims:        %d x %d x %d (x, y, z; %zu voxels)\n", in.dims[0], in.dims[1], in.dims[2], n);
    printf("dtype:       %s in the file, %s in the volume\n", spsw_file_type_name(in.file_type),
           dtype_name(in.dtype));
    if (in.scaled) printf("scaling:     value = %.9g * stored + %.9g (scl_slope, scl_inter)\n", in.scl_slope, in.scl_inter);
    else printf("scaling:     none\n");
    printf("spacing:     %g %g %g\n", in.spacing[0], in.spacing[1], in.spacing[2]);
    if (!strcmp(in.format, "nifti-1") || !strcmp(in.format, "nifti-2") || !strcmp(in.format, "analyze"))
        printf("orientation: from %s (qform_code %d, sform_code %d)%s%s\n", in.orient_source,
               in.qform_code, in.sform_code, in.axcodes[0] ? ", RAS+ axis codes " : "", in.axcodes);
    else
        printf("orientation: from %s\n", in.orient_source);
    static const char *axn[3] = {"x (i)", "y (j)", "z (k)"};
    for (int i = 0; i < 3; i++)
        printf("  axis %s -> %c (%.4f %.4f %.4f)\n", axn[i], in.axcodes[0] ? in.axcodes[i] : '-',
               in.axes[i][0] + 0.0, in.axes[i][1] + 0.0, in.axes[i][2] + 0.0); /* no -0 */
    printf("origin:      %g %g %g\n", in.origin[0], in.origin[1], in.origin[2]);
    if (in.extra_volumes) printf("volumes:     %d more in the file (only the first is read)\n", in.extra_volumes);
    if (!strcmp(in.format, "vti")) {
        const int *w = in.whole_extent, *e = in.extent;
        printf("array:       %s\n", in.array);
        printf("extent:      %d %d %d %d %d %d (WholeExtent %d %d %d %d %d %d)\n", e[0], e[1], e[2], e[3],
               e[4], e[5], w[0], w[1], w[2], w[3], w[4], w[5]);
    }
    if (finite) printf("value range: %.9g .. %.9g\n", lo, hi);
    else printf("value range: (no finite values)\n");
    printf("NaN count:   %zu\n", nans);
    spsw_volume_destroy(vol);
    return 0;
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    const char *info = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage(stdout);
            return 0;
        }
        if ((!strcmp(argv[i], "--info") || !strcmp(argv[i], "--array"))) {
            if (i + 1 >= argc) {
                fprintf(stderr, "error: %s needs a value (see --help)\n", argv[i]);
                return SPSW_CLI_EXIT_USAGE;
            }
            if (!strcmp(argv[i], "--info")) info = argv[++i];
            else c.read_opts.array = argv[++i];
            continue;
        }
        int r = spsw_cli_parse_common(&c, argc, argv, &i);
        if (r < 0) return SPSW_CLI_EXIT_USAGE;
        if (r == 0) {
            fprintf(stderr, "error: unknown option '%s' (see --help)\n", argv[i]);
            return SPSW_CLI_EXIT_USAGE;
        }
    }
    if (info) return print_info(info, &c.read_opts);
    if (spsw_cli_validate(&c) < 0) return SPSW_CLI_EXIT_USAGE;
    if (!c.out) {
        fprintf(stderr, "error: --out FILE.png is required\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    uint8_t *px = NULL;
    int status = SPSW_CLI_EXIT_USAGE;
    if (spsw_cli_load_volume(&c, &vol) < 0) goto out;
    if (spsw_cli_load_tf(&c, vol, &tf) < 0) goto out;
    spsw_camera_t cam;
    if (spsw_cli_camera(&c, vol, c.azimuth, &cam) < 0) goto out;
    status = 1;
    if (spsw_renderer_create(&r, NULL) < 0) goto out;
    spsw_shading_t sh;
    spsw_cli_shading(&c, &sh);
    spsw_renderer_set_tf(r, tf);
    spsw_renderer_set_shading(r, &sh);
    spsw_renderer_set_ert(r, c.ert);
    spsw_renderer_set_threads(r, c.threads);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = c.parts;
    o.method = c.method;
    o.step = c.step;
    memcpy(o.background, c.background, sizeof o.background);
#ifdef SPSW_HAVE_GL
    spsw_glwarp_t *gl = NULL;
    if (c.method == SPSW_SHEARWARP && (!c.warp || !strcmp(c.warp, "gl"))) {
        char err[256] = "";
        spsw_glwarp_opts_t go;
        memset(&go, 0, sizeof go);
        go.threads = c.threads;
        if (spsw_glwarp_create(&gl, &go, err, sizeof err) < 0) {
            fprintf(stderr, "warning: OpenGL warp unavailable (%s); using the CPU warp\n", err);
            gl = NULL;
        } else {
            o.warp = warp_gl_or_cpu;
            o.warp_user = gl;
        }
    }
#else
    if (c.warp && !strcmp(c.warp, "gl"))
        fprintf(stderr, "warning: built without OSMesa; using the CPU warp\n");
#endif
    px = malloc((size_t)c.width * c.height * 4);
    if (!px) {
        fprintf(stderr, "error: out of memory\n");
        goto out_gl;
    }
    spsw_stats_t st;
    int rc = spsw_render_image(r, vol, &cam, &o, px, (size_t)c.width * 4, &st);
    if (rc < 0) {
        fprintf(stderr, "error: rendering failed: %s (%s)\n", spsw_renderer_errmsg(r), spsw_strerror(rc));
        status = rc == SPSW_ERANGE || rc == SPSW_EVIEW || rc == SPSW_EINVAL ? SPSW_CLI_EXIT_USAGE : 1;
        goto out_gl;
    }
    if (c.stats) spsw_cli_print_stats(&c, &st, stderr);
    rc = spsw_write_png(c.out, px, c.width, c.height, (size_t)c.width * 4);
    if (rc < 0) {
        fprintf(stderr, "error: cannot write %s: %s\n", c.out, spsw_strerror(rc));
        goto out_gl;
    }
    status = 0;
out_gl:
#ifdef SPSW_HAVE_GL
    spsw_glwarp_destroy(gl);
#endif
out:
    free(px);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return status;
}
