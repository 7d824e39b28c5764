/* spsw-render: render a volume to an image (PNG, PPM, PAM or raw) in one process. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli_common.h"
#include "spsw.h"

static const char *dtype_name(spsw_dtype_t t)
{
    switch (t) {
    case SPSW_U8: return "u8";
    case SPSW_I8: return "i8";
    case SPSW_U16: return "u16";
    case SPSW_I16: return "i16";
    case SPSW_U32: return "u32";
    case SPSW_I32: return "i32";
    case SPSW_F32: return "f32";
    case SPSW_F64: return "f64";
    default: return "?";
    }
}

/* Voxel i of a packed array of dtype t. */
static double value_at(spsw_dtype_t t, const void *data, size_t i)
{
    switch (t) {
    case SPSW_U8: return ((const uint8_t *)data)[i];
    case SPSW_I8: return ((const int8_t *)data)[i];
    case SPSW_U16: return ((const uint16_t *)data)[i];
    case SPSW_I16: return ((const int16_t *)data)[i];
    case SPSW_U32: return ((const uint32_t *)data)[i];
    case SPSW_I32: return ((const int32_t *)data)[i];
    case SPSW_F64: return ((const double *)data)[i];
    default: return ((const float *)data)[i];
    }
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
        spsw_cli_error("%s (%s)", err[0] ? err : path, spsw_strerror(rc));
        return SPSW_CLI_EXIT_USAGE;
    }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    size_t n = (size_t)d.dims[0] * d.dims[1] * d.dims[2], nans = 0, finite = 0;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) { /* volumes from files are packed */
        double v = value_at(d.dtype, d.data, i);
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
    double rlo, rhi;
    if (spsw_volume_default_range(vol, SPSW_RANGE_ROBUST, &rlo, &rhi) == 0)
        printf("tf range:    %.9g .. %.9g (--range robust, the default%s)\n", rlo, rhi,
               d.dtype == SPSW_U8 ? ": 8-bit data" : ": 0.5th..99.5th percentiles");
    printf("NaN count:   %zu\n", nans);
    spsw_volume_destroy(vol);
    return 0;
}

enum { R_INFO = 1, R_OUT };

static const spsw_cli_opt_t render_opts[] = {
    SPSW_CLI_HEADING("Output:"),
    {"out", "FILE", R_OUT,
     "output image, by extension: .png; .ppm (binary P6, RGB, alpha dropped);\n"
     ".pam (P7 RGB_ALPHA); .raw (RGBA 8-bit, width*height*4 bytes, no header,\n"
     "row-major, top row first); any other extension is an error"},
    {"info", "FILE", R_INFO,
     "print what the reader found (dims, types, spacing, orientation,\n"
     "value range, the default --range, NaN count) and exit without rendering"},
    SPSW_CLI_END};

typedef struct rargs {
    spsw_cli_t *c;
    const char *info;
} rargs_t;

static int handle_render_opt(void *user, int id, const char *v)
{
    rargs_t *a = user;
    if (id == R_INFO) a->info = v;
    else a->c->out = v;
    return 0;
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    rargs_t ra = {&c, NULL};
    const spsw_cli_group_t groups[] = {{render_opts, handle_render_opt, &ra}, SPSW_CLI_VOLUME_GROUPS(&c)};
    const spsw_cli_prog_t prog = {
        "spsw-render",
        "(--volume PATH | --synthetic NAME[:N]) [options] --out FILE\n--info FILE [--array NAME]",
        "Renders a volume by spatially partitioned shear-warp (or ray casting) in one process.",
        "Exit status: 0 success, 2 bad arguments or input, 1 rendering or writing failure.",
        groups, (int)(sizeof groups / sizeof groups[0])};
    int pr = spsw_cli_parse(&prog, argc, argv);
    if (pr) return pr == SPSW_CLI_DONE ? 0 : pr;
    if (ra.info) return print_info(ra.info, &c.read_opts);
    if (spsw_cli_validate(&c) < 0) return SPSW_CLI_EXIT_USAGE;
    if (!c.out) {
        spsw_cli_error("--out FILE is required (FILE.png, .ppm, .pam or .raw)");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (spsw_cli_check_image_path("--out", c.out) < 0) return SPSW_CLI_EXIT_USAGE;
    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    uint8_t *px = NULL;
    int status = SPSW_CLI_EXIT_USAGE;
    spsw_camera_t cam;
    if (spsw_cli_load_scene(&c, &vol, &tf, &cam) < 0) goto out;
    status = 1;
    if (spsw_renderer_create(&r, NULL) < 0) goto out;
    spsw_cli_setup_renderer(&c, r, tf);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    o.parts = c.parts;
    o.method = c.method;
    o.step = c.step;
    o.supersample = c.supersample;
    memcpy(o.background, c.background, sizeof o.background);
    spsw_cli_warp_t warp;
    spsw_cli_warp_open(&c, &warp);
    o.warp = warp.fn;
    o.warp_user = warp.user;
    px = malloc((size_t)c.width * c.height * 4);
    if (!px) {
        spsw_cli_error("out of memory");
        goto out_gl;
    }
    spsw_stats_t st;
    int rc = spsw_render_image(r, vol, &cam, &o, px, (size_t)c.width * 4, &st);
    if (rc < 0) {
        spsw_cli_error("rendering failed: %s (%s)", spsw_renderer_errmsg(r), spsw_strerror(rc));
        status = rc == SPSW_ERANGE || rc == SPSW_EVIEW || rc == SPSW_EINVAL ? SPSW_CLI_EXIT_USAGE : 1;
        goto out_gl;
    }
    if (c.stats) spsw_cli_print_stats(&c, &st, stderr);
    if (spsw_cli_write_image(c.out, px, c.width, c.height, (size_t)c.width * 4) < 0) goto out_gl;
    status = 0;
out_gl:
    spsw_cli_warp_close(&warp);
out:
    free(px);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return status;
}
