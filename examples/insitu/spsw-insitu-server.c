/* spsw-insitu-server: the server of an in-situ run (docs/INSITU.md).
 *
 *   spsw-insitu-server --nodes P [--bind tcp://127.0.0.1:PORT] --out frames/f%04d.png
 *                      [--frames F] [--every K] [--rotate DEG] [--range LO,HI]
 *                      [view, transfer-function and size options of spsw-render]
 *
 * Waits for P in-situ nodes (simulation ranks using spsw_insitu_create),
 * builds the compositing tree from the boxes they declare (refusing a bad
 * decomposition with a message naming the ranks), then renders F frames of
 * the running simulation: frame f shows a step at least K steps after the
 * previous frame's (the first step all ranks can still reach: a slow server
 * skips steps, it never holds the simulation back).  Progress per frame on
 * stderr, e.g. "frame 3: step 140 ...".  Exit 0 when the frames are
 * written, or when the simulation ended first (with a message).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cli_common.h"
#include "spsw.h"
#include "spsw_net.h"

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-insitu-server: %s%s\n", level == SPSW_LOG_ERROR ? "error: " : "", line);
}


static void usage(FILE *f)
{
    fprintf(f,
            "usage: spsw-insitu-server --nodes P --out PATTERN [options]\n"
            "  --bind EP              endpoint (default tcp://127.0.0.1:*; the bound one is printed)\n"
            "  --endpoint-file FILE   also write the bound endpoint to FILE\n"
            "  --frames F             frames to render (default 20)\n"
            "  --every K              at least K simulation steps between frames (default 0)\n"
            "  --rotate DEG           azimuth step per frame (default 0)\n"
            "  --range LO,HI          transfer-function range (default: the ranks' reported min/max,\n"
            "                         widened as the field evolves)\n"
            "  --lead L               schedule frames L report periods ahead (default 2)\n"
            "  --timeout SEC          deadline of one frame (default 20)\n"
            "  --startup-timeout SEC  registration deadline (default 60)\n"
            "  --stall-after F --stall-ms MS  test: after frame F stop reading for MS ms\n"
            "  --curve-server-key K --curve-secret-file F  CURVE (keys from spsw-server --curve-keygen;\n"
            "                         the ranks need the same two)\n"
            "  --quiet\n");
    spsw_cli_print_common_help(f);
}

static void format_name(char *out, size_t cap, const char *pattern, int frame)
{
    if (strstr(pattern, "%")) {
        /* one integer conversion, e.g. %d or %04d */
        const char *p = strchr(pattern, '%');
        char fmt[32];
        size_t k = 0;
        fmt[k++] = '%';
        p++;
        while ((*p >= '0' && *p <= '9') && k < 20) fmt[k++] = *p++;
        fmt[k++] = 'd';
        fmt[k] = '\0';
        char num[32];
        snprintf(num, sizeof num, fmt, frame);
        size_t pre = (size_t)(strchr(pattern, '%') - pattern);
        snprintf(out, cap, "%.*s%s%s", (int)pre, pattern, num, *p == 'd' ? p + 1 : p);
    } else {
        snprintf(out, cap, "%s", pattern);
    }
}

static int make_tf(const spsw_cli_t *c, double lo, double hi, spsw_tf_t **tf)
{
    if (!(hi > lo)) hi = lo + 1e-6;
    if (c->tf_path) {
        char err[512] = "";
        int rc = spsw_tf_read(tf, c->tf_path, lo, hi, NULL, err, sizeof err);
        if (rc < 0) fprintf(stderr, "spsw-insitu-server: error: %s\n", err[0] ? err : spsw_strerror(rc));
        return rc;
    }
    return spsw_tf_create_default(tf, lo, hi, NULL);
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    const char *bind = "tcp://127.0.0.1:*", *epfile = NULL, *curve_key = NULL, *curve_file = NULL;
    char secret[41] = "";
    int nodes = 0, frames = 20, lead = 0, quiet = 0, stall_after = -1, stall_ms = 0;
    long every = 0;
    double rotate = 0, timeout_s = 20, startup_s = 60, rlo = 0, rhi = 0;
    int fixed_range = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        }
        if (!strcmp(a, "--quiet")) {
            quiet = 1;
            continue;
        }
        int mine = 1;
        if (!strcmp(a, "--bind") && v) bind = v;
        else if (!strcmp(a, "--endpoint-file") && v) epfile = v;
        else if (!strcmp(a, "--nodes") && v) nodes = atoi(v);
        else if (!strcmp(a, "--frames") && v) frames = atoi(v);
        else if (!strcmp(a, "--every") && v) every = atol(v);
        else if (!strcmp(a, "--rotate") && v) rotate = atof(v);
        else if (!strcmp(a, "--lead") && v) lead = atoi(v);
        else if (!strcmp(a, "--timeout") && v) timeout_s = atof(v);
        else if (!strcmp(a, "--startup-timeout") && v) startup_s = atof(v);
        else if (!strcmp(a, "--stall-after") && v) stall_after = atoi(v);
        else if (!strcmp(a, "--stall-ms") && v) stall_ms = atoi(v);
        else if (!strcmp(a, "--curve-server-key") && v) curve_key = v;
        else if (!strcmp(a, "--curve-secret-file") && v) curve_file = v;
        else if (!strcmp(a, "--range") && v) {
            if (sscanf(v, "%lf,%lf", &rlo, &rhi) != 2 || !(rhi > rlo)) {
                fprintf(stderr, "spsw-insitu-server: error: --range wants LO,HI with HI > LO\n");
                return SPSW_CLI_EXIT_USAGE;
            }
            fixed_range = 1;
        } else
            mine = 0;
        if (mine) {
            i++;
            continue;
        }
        int r = spsw_cli_parse_common(&c, argc, argv, &i);
        if (r < 0) return SPSW_CLI_EXIT_USAGE;
        if (r == 0) {
            fprintf(stderr, "spsw-insitu-server: error: unknown option '%s' (see --help)\n", a);
            return SPSW_CLI_EXIT_USAGE;
        }
    }
    if (nodes < 1 || frames < 1 || every < 0 || lead < 0 || lead > 64 || !c.out) {
        fprintf(stderr, "spsw-insitu-server: error: --nodes P >= 1 and --out PATTERN are required "
                        "(--frames >= 1, --every >= 0, --lead 0..64)\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (c.volume_path || c.synthetic) {
        fprintf(stderr, "spsw-insitu-server: error: no volume in situ: the ranks hold the data\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    if ((curve_key == NULL) != (curve_file == NULL) || (curve_file && spsw_cli_read_key(curve_file, secret) != 0)) {
        fprintf(stderr, "spsw-insitu-server: error: CURVE needs --curve-server-key and a readable "
                        "--curve-secret-file\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    if (curve_key) {
        so.curve.server_public = curve_key;
        so.curve.server_secret = secret;
    }
    so.bind = bind;
    so.nodes = nodes;
    so.volume = NULL;
    so.frame_timeout_ms = (int)(timeout_s * 1000);
    so.startup_timeout_ms = (int)(startup_s * 1000);
    so.log = log_stderr;
    so.log_level = quiet ? SPSW_LOG_ERROR : SPSW_LOG_WARN;
    spsw_server_t *s = NULL;
    char err[512];
    int rc = spsw_server_create(&s, &so, err, sizeof err);
    if (rc) {
        fprintf(stderr, "spsw-insitu-server: error: %s\n", err[0] ? err : spsw_strerror(rc));
        return 1;
    }
    printf("endpoint %s\n", spsw_server_endpoint(s));
    fflush(stdout);
    if (epfile) {
        char tmp[1100];
        snprintf(tmp, sizeof tmp, "%s.tmp", epfile);
        FILE *f = fopen(tmp, "w");
        if (!f || fprintf(f, "%s\n", spsw_server_endpoint(s)) < 0 || fclose(f) != 0 || rename(tmp, epfile) != 0) {
            fprintf(stderr, "spsw-insitu-server: error: cannot write %s\n", epfile);
            spsw_server_destroy(s);
            return 1;
        }
    }
    rc = spsw_server_insitu_enable(s, lead);
    if (!rc) rc = spsw_server_start(s);
    if (rc) {
        fprintf(stderr, "spsw-insitu-server: error: %s\n", spsw_server_errmsg(s)[0] ? spsw_server_errmsg(s)
                                                                                   : spsw_strerror(rc));
        spsw_server_destroy(s);
        return 1;
    }
    int domain[3] = {0, 0, 0};
    for (int i = 0; i < nodes; i++) {
        spsw_server_node_info_t ni;
        if (spsw_server_node_info(s, i, &ni) == 0)
            for (int k = 0; k < 3; k++)
                if (ni.owned.hi[k] > domain[k]) domain[k] = ni.owned.hi[k];
        if (!quiet)
            fprintf(stderr, "spsw-insitu-server: rank block %d: [%d,%d)x[%d,%d)x[%d,%d) (pid %ld on %s)\n", i,
                    ni.owned.lo[0], ni.owned.hi[0], ni.owned.lo[1], ni.owned.hi[1], ni.owned.lo[2],
                    ni.owned.hi[2], ni.pid, ni.host);
    }
    /* the transfer function's range: fixed, or from the ranks' reports */
    double lo = rlo, hi = rhi;
    if (!fixed_range) {
        double end = now_ms() + so.frame_timeout_ms;
        while (spsw_server_insitu_range(s, &lo, &hi) != 0) {
            if (now_ms() > end) {
                fprintf(stderr, "spsw-insitu-server: error: no value range reported within %.0f s\n", timeout_s);
                spsw_server_destroy(s);
                return 1;
            }
            spsw_server_poll(s, 20);
        }
    }
    spsw_tf_t *tf = NULL;
    if (make_tf(&c, lo, hi, &tf) < 0 || spsw_server_set_tf(s, tf) != 0) {
        spsw_tf_destroy(tf);
        spsw_server_destroy(s);
        return 1;
    }
    spsw_shading_t sh;
    spsw_cli_shading(&c, &sh);
    spsw_server_set_shading(s, &sh);
    spsw_server_set_ert(s, c.ert);
    size_t stride = (size_t)c.width * 4;
    uint8_t *px = malloc(stride * (size_t)c.height);
    if (!px) {
        spsw_tf_destroy(tf);
        spsw_server_destroy(s);
        return 1;
    }
    double spacing[3] = {1, 1, 1};
    uint64_t min_step = 0;
    int f = 0, status = 0, skipped = 0;
    while (f < frames) {
        spsw_camera_t cam;
        rc = spsw_camera_orbit_axis(&cam, domain, spacing, c.up_axis, c.azimuth + f * rotate, c.elevation,
                                    c.distance, c.fov, c.width, c.height);
        if (rc == 0 && c.zoom != 1.0) rc = spsw_camera_zoom(&cam, c.zoom);
        if (rc) {
            fprintf(stderr, "spsw-insitu-server: error: camera: %s\n", spsw_strerror(rc));
            status = 1;
            break;
        }
        if (!fixed_range) { /* widen the range as the field evolves (never narrow: no flicker) */
            double a, b;
            if (spsw_server_insitu_range(s, &a, &b) == 0 && (a < lo || b > hi)) {
                lo = a < lo ? a : lo;
                hi = b > hi ? b : hi;
                spsw_tf_t *t2 = NULL;
                if (make_tf(&c, lo, hi, &t2) == 0) {
                    spsw_server_set_tf(s, t2);
                    spsw_tf_destroy(tf);
                    tf = t2;
                }
            }
        }
        spsw_server_step_info_t info;
        spsw_server_frame_stats_t st;
        double t0 = now_ms();
        rc = spsw_server_render_step(s, &cam, c.background, px, stride, min_step, &info, &st);
        if (rc == 1) {
            fprintf(stderr, "spsw-insitu-server: the simulation ended after %d of %d frames\n", f, frames);
            break;
        }
        if (rc == 2) {
            skipped++;
            if (!quiet)
                fprintf(stderr, "spsw-insitu-server: frame %d skipped: a rank had passed the step; lead now %d\n",
                        f, info.lead);
            if (skipped > 20) {
                fprintf(stderr, "spsw-insitu-server: error: %d frames skipped in a row\n", skipped);
                status = 1;
                break;
            }
            continue;
        }
        if (rc < 0) {
            fprintf(stderr, "spsw-insitu-server: error: frame %d: %s\n", f,
                    spsw_server_errmsg(s)[0] ? spsw_server_errmsg(s) : spsw_strerror(rc));
            status = 1;
            break;
        }
        skipped = 0;
        char path[1024];
        format_name(path, sizeof path, c.out, f);
        rc = spsw_write_png(path, px, c.width, c.height, stride);
        if (rc) {
            fprintf(stderr, "spsw-insitu-server: error: cannot write %s: %s\n", path, spsw_strerror(rc));
            status = 1;
            break;
        }
        if (!quiet)
            fprintf(stderr,
                    "spsw-insitu-server: frame %d: step %llu (reported %llu, lead %d) range %g..%g %.1f ms -> %s\n",
                    f, (unsigned long long)info.step, (unsigned long long)info.reported_step, info.lead, lo, hi,
                    now_ms() - t0, path);
        min_step = info.step + (uint64_t)(every > 0 ? every : 1);
        if (f == stall_after && stall_ms > 0) {
            if (!quiet) fprintf(stderr, "spsw-insitu-server: stalling %d ms (not reading)\n", stall_ms);
            usleep((useconds_t)stall_ms * 1000);
        }
        f++;
    }
    if (status == 0) fprintf(stderr, "spsw-insitu-server: %d frames written (%s)\n", f, c.out);
    free(px);
    spsw_tf_destroy(tf);
    spsw_server_destroy(s);
    return status;
}
