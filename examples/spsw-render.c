/* spsw-render: render a volume to a PNG in one process. */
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
            "Renders a volume by spatially partitioned shear-warp (or ray casting) in one process.\n\n");
    spsw_cli_print_common_help(f);
    fprintf(f, "  --help                 this text\n\nExit status: 0 success, 2 bad arguments or input, 1 rendering failure.\n");
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage(stdout);
            return 0;
        }
        int r = spsw_cli_parse_common(&c, argc, argv, &i);
        if (r < 0) return SPSW_CLI_EXIT_USAGE;
        if (r == 0) {
            fprintf(stderr, "error: unknown option '%s' (see --help)\n", argv[i]);
            return SPSW_CLI_EXIT_USAGE;
        }
    }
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
