/* Options shared by spsw-render and spsw-server. */
#include "cli_common.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

void spsw_cli_defaults(spsw_cli_t *c)
{
    memset(c, 0, sizeof *c);
    c->width = c->height = 512;
    c->parts = 1;
    c->azimuth = 30;
    c->elevation = 20;
    c->ert = 1.0f;
    c->method = SPSW_SHEARWARP;
    c->step = 0.5f;
    c->threads = 0; /* every processor */
    c->background[3] = 1.0f;
    c->up_axis = SPSW_AXIS_POS_Z;
    c->zoom = 1.0;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || end == s || *end || !isfinite(v)) return -1;
    *out = v;
    return 0;
}

static int parse_int(const char *s, int *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < -2147483647L || v > 2147483647L) return -1;
    *out = (int)v;
    return 0;
}

static int parse_list(const char *s, double *v, int min_n, int max_n)
{
    int n = 0;
    const char *p = s;
    while (n < max_n) {
        char *end;
        errno = 0;
        v[n] = strtod(p, &end);
        if (errno || end == p || !isfinite(v[n])) return -1;
        n++;
        if (*end == 0) break;
        if (*end != ',' && *end != 'x') return -1;
        p = end + 1;
    }
    if (*p && n == max_n && strchr(p, ',')) return -1;
    return n >= min_n ? n : -1;
}

int spsw_cli_parse_common(spsw_cli_t *c, int argc, char **argv, int *i)
{
    const char *o = argv[*i];
    static const char *with_value[] = {"--volume", "--synthetic", "--dims", "--dtype", "--header-bytes",
                                       "--spacing", "--size", "--parts", "--azimuth", "--elevation",
                                       "--distance", "--perspective", "--ert", "--tf", "--out",
                                       "--method", "--step", "--warp", "--threads", "--background", "--up", "--zoom", NULL};
    int needs = 0;
    for (int k = 0; with_value[k]; k++)
        if (!strcmp(o, with_value[k])) needs = 1;
    if (!needs) {
        if (!strcmp(o, "--stats")) { c->stats = 1; return 1; }
        if (!strcmp(o, "--stats-json")) { c->stats = 2; return 1; }
        if (!strcmp(o, "--no-shading")) { c->no_shading = 1; return 1; }
        return 0;
    }
    if (*i + 1 >= argc) {
        fprintf(stderr, "error: option %s needs a value\n", o);
        return -1;
    }
    const char *v = argv[++*i];
    double d, l[4];
    int n;
    if (!strcmp(o, "--volume")) c->volume_path = v;
    else if (!strcmp(o, "--synthetic")) c->synthetic = v;
    else if (!strcmp(o, "--tf")) c->tf_path = v;
    else if (!strcmp(o, "--out")) c->out = v;
    else if (!strcmp(o, "--dims")) {
        if (parse_list(v, l, 3, 3) != 3 || l[0] < 2 || l[1] < 2 || l[2] < 2 || l[0] > 65536 || l[1] > 65536 || l[2] > 65536)
            goto bad;
        for (int k = 0; k < 3; k++) c->read_opts.dims[k] = (int)l[k];
    } else if (!strcmp(o, "--dtype")) {
        if (!strcmp(v, "u8")) c->read_opts.dtype = SPSW_U8;
        else if (!strcmp(v, "u16")) c->read_opts.dtype = SPSW_U16;
        else if (!strcmp(v, "f32")) c->read_opts.dtype = SPSW_F32;
        else goto bad;
    } else if (!strcmp(o, "--header-bytes")) {
        if (parse_int(v, &n) || n < 0) goto bad;
        c->read_opts.header_bytes = (size_t)n;
    } else if (!strcmp(o, "--spacing")) {
        if (parse_list(v, l, 3, 3) != 3 || !(l[0] > 0 && l[1] > 0 && l[2] > 0)) goto bad;
        for (int k = 0; k < 3; k++) c->read_opts.spacing[k] = l[k];
    } else if (!strcmp(o, "--size")) {
        if (parse_list(v, l, 2, 2) != 2 || l[0] < 1 || l[1] < 1 || l[0] > 16384 || l[1] > 16384 ||
            l[0] != floor(l[0]) || l[1] != floor(l[1]))
            goto bad;
        c->width = (int)l[0];
        c->height = (int)l[1];
    } else if (!strcmp(o, "--parts")) {
        if (parse_int(v, &n) || n < 1 || n > 4096) goto bad;
        c->parts = n;
    } else if (!strcmp(o, "--azimuth")) {
        if (parse_double(v, &c->azimuth)) goto bad;
    } else if (!strcmp(o, "--elevation")) {
        if (parse_double(v, &c->elevation)) goto bad;
    } else if (!strcmp(o, "--distance")) {
        if (parse_double(v, &d) || d < 0) goto bad;
        c->distance = d;
    } else if (!strcmp(o, "--perspective")) {
        if (parse_double(v, &d) || !(d > 0 && d < 170)) goto bad;
        c->fov = d;
    } else if (!strcmp(o, "--ert")) {
        if (parse_double(v, &d) || !(d > 0 && d <= 1)) goto bad;
        c->ert = (float)d;
    } else if (!strcmp(o, "--method")) {
        if (!strcmp(v, "shearwarp")) c->method = SPSW_SHEARWARP;
        else if (!strcmp(v, "raycast")) c->method = SPSW_RAYCAST;
        else goto bad;
    } else if (!strcmp(o, "--step")) {
        if (parse_double(v, &d) || !(d >= 0.01 && d <= 16)) goto bad;
        c->step = (float)d;
    } else if (!strcmp(o, "--warp")) {
        if (strcmp(v, "gl") && strcmp(v, "cpu")) goto bad;
        c->warp = v;
    } else if (!strcmp(o, "--zoom")) {
        if (parse_double(v, &d) || !(d > 0.01 && d < 100)) goto bad;
        c->zoom = d;
    } else if (!strcmp(o, "--up")) {
        static const char *ax[] = {"x", "y", "z", "-x", "-y", "-z"};
        int found = -1;
        for (int k = 0; k < 6; k++)
            if (!strcmp(v, ax[k]) || (v[0] == '+' && !strcmp(v + 1, ax[k]))) found = k;
        if (found < 0) goto bad;
        c->up_axis = found;
    } else if (!strcmp(o, "--threads")) {
        if (parse_int(v, &n) || n < 0 || n > 256) goto bad;
        c->threads = n;
    } else if (!strcmp(o, "--background")) {
        n = parse_list(v, l, 3, 4);
        if (n < 3) goto bad;
        for (int k = 0; k < n; k++)
            if (!(l[k] >= 0 && l[k] <= 1)) goto bad;
        for (int k = 0; k < 3; k++) c->background[k] = (float)l[k];
        c->background[3] = n == 4 ? (float)l[3] : 1.0f;
    }
    return 1;
bad:
    fprintf(stderr, "error: bad value '%s' for %s (see --help)\n", v, o);
    return -1;
}

int spsw_cli_validate(const spsw_cli_t *c)
{
    if (!c->volume_path == !c->synthetic) {
        fprintf(stderr, "error: give exactly one of --volume PATH or --synthetic NAME[:N]\n");
        return -1;
    }
    return 0;
}

void spsw_cli_print_common_help(FILE *f)
{
    fprintf(f,
            "Volume:\n"
            "  --volume PATH          .den (VolPack), .nrrd/.nhdr (raw or gzip), or raw with --dims/--dtype\n"
            "  --dims X,Y,Z           raw volume size\n"
            "  --dtype u8|u16|f32     raw scalar type (little endian)\n"
            "  --header-bytes B       raw: bytes to skip before the data\n"
            "  --spacing X,Y,Z        voxel spacing (default from the file, else 1,1,1)\n"
            "  --synthetic NAME[:N]   marschner-lobb (f32, default 41^3), sphere (u8, 64^3), blobs (u8, 128^3)\n"
            "View:\n"
            "  --size WxH             screen size (default 512x512)\n"
            "  --azimuth DEG          orbit azimuth around +z (default 30; 0 looks from -y)\n"
            "  --elevation DEG        orbit elevation (default 20)\n"
            "  --up x|y|z|-x|-y|-z    world axis that points up on screen (default z; brainsmall.den: -y)\n"
            "  --distance D           eye distance from the centre, world units (default: fit)\n"
            "  --perspective FOV_DEG  perspective projection with this vertical field of view (default parallel)\n"
            "  --zoom Z               magnify by Z about the screen centre (default 1: the bounding sphere fits)\n"
            "Rendering:\n"
            "  --method shearwarp|raycast   renderer (default shearwarp)\n"
            "  --step S               ray-casting step in voxels (default 0.5)\n"
            "  --parts N              partition into N boxes, rendered separately and composited (default 1)\n"
            "  --ert T                early ray termination threshold in (0,1]; 1 = off (default)\n"
            "  --tf FILE              transfer function file (see docs/TF.md); default suits 8-bit MRI/CT\n"
            "  --no-shading           emission-absorption only\n"
            "  --threads N            worker threads per renderer, 0 = every processor (default 0)\n"
            "  --warp gl|cpu          warp by OpenGL texture mapping (OSMesa) or on the CPU (default gl if built)\n"
            "  --background R,G,B[,A] background colour in [0,1] (default 0,0,0,1)\n"
            "Output:\n"
            "  --out FILE.png         output image\n"
            "  --stats                stage timings on stderr; --stats-json as one JSON object\n");
}

int spsw_cli_load_volume(const spsw_cli_t *c, spsw_volume_t **vol)
{
    int rc;
    if (c->synthetic) {
        rc = spsw_volume_synthetic(vol, c->synthetic, 0, NULL);
        if (rc < 0)
            fprintf(stderr, "error: --synthetic %s: %s (names: marschner-lobb, sphere, blobs; N in 2..2048)\n",
                    c->synthetic, spsw_strerror(rc));
        return rc;
    }
    char err[512] = "";
    rc = spsw_volume_read(vol, c->volume_path, &c->read_opts, err, sizeof err);
    if (rc < 0) fprintf(stderr, "error: %s\n", err[0] ? err : spsw_strerror(rc));
    return rc;
}

int spsw_cli_load_tf(const spsw_cli_t *c, const spsw_volume_t *vol, spsw_tf_t **tf)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    double lo = 0, hi = 255;
    if (d.dtype != SPSW_U8) {
        spsw_volume_minmax(vol, &lo, &hi);
        if (!(hi > lo)) hi = lo + 1;
    }
    int rc;
    if (c->tf_path) {
        char err[512] = "";
        rc = spsw_tf_read(tf, c->tf_path, lo, hi, NULL, err, sizeof err);
        if (rc < 0) fprintf(stderr, "error: %s\n", err[0] ? err : spsw_strerror(rc));
    } else {
        rc = spsw_tf_create_default(tf, lo, hi, NULL);
        if (rc < 0) fprintf(stderr, "error: default transfer function: %s\n", spsw_strerror(rc));
    }
    return rc;
}

void spsw_cli_shading(const spsw_cli_t *c, spsw_shading_t *s)
{
    spsw_shading_default(s);
    if (c->no_shading) s->enabled = 0;
}

int spsw_cli_camera(const spsw_cli_t *c, const spsw_volume_t *vol, double azimuth, spsw_camera_t *cam)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    int rc = spsw_camera_orbit_axis(cam, d.domain, d.spacing, c->up_axis, azimuth, c->elevation,
                                    c->distance, c->fov, c->width, c->height);
    if (rc == 0 && c->zoom != 1.0) rc = spsw_camera_zoom(cam, c->zoom);
    if (rc < 0) fprintf(stderr, "error: camera: %s\n", spsw_strerror(rc));
    return rc;
}

void spsw_cli_print_stats(const spsw_cli_t *c, const spsw_stats_t *st, FILE *f)
{
    if (c->stats == 2)
        fprintf(f,
                "{\"method\":\"%s\",\"parts\":%d,\"size\":[%d,%d],\"base_plane\":[%d,%d],"
                "\"factor_ms\":%.3f,\"render_ms\":%.3f,\"composite_ms\":%.3f,\"warp_ms\":%.3f,"
                "\"total_ms\":%.3f}\n",
                c->method == SPSW_RAYCAST ? "raycast" : "shearwarp", st->parts, c->width, c->height,
                st->base_width, st->base_height, st->factor_ms, st->render_ms, st->composite_ms,
                st->warp_ms, st->total_ms);
    else
        fprintf(f,
                "stats: method=%s parts=%d size=%dx%d base=%dx%d factor=%.2fms render=%.2fms "
                "composite=%.2fms warp=%.2fms total=%.2fms\n",
                c->method == SPSW_RAYCAST ? "raycast" : "shearwarp", st->parts, c->width, c->height,
                st->base_width, st->base_height, st->factor_ms, st->render_ms, st->composite_ms,
                st->warp_ms, st->total_ms);
}

double spsw_cli_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

int spsw_cli_read_key(const char *path, char out[41])
{
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    char buf[128] = "";
    int ok = fgets(buf, sizeof buf, f) != NULL;
    fclose(f);
    if (!ok) return -1;
    buf[strcspn(buf, "\r\n ")] = '\0';
    if (strlen(buf) != 40) return -1;
    memcpy(out, buf, 41);
    return 0;
}
