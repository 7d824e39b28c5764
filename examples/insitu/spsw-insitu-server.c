/* spsw-insitu-server: the server of an in-situ run (docs/INSITU.md).
 *
 *   spsw-insitu-server --nodes P [--bind tcp://127.0.0.1:PORT] --out frames/f%04d.png
 *                      [--frames F] [--every K] [--rotate DEG] [--range LO,HI]
 *                      [--control EP [--control-file FILE] [--sim-dt DT]]
 *                      [view, transfer-function and size options of spsw-render; --help]
 *
 * Waits for P in-situ nodes (simulation ranks using spsw_insitu_create),
 * builds the compositing tree from the boxes they declare (refusing a bad
 * decomposition with a message naming the ranks), then renders F frames of
 * the running simulation: frame f shows a step at least K steps after the
 * previous frame's (the first step all ranks can still reach: a slow server
 * skips steps, it never holds the simulation back).  Progress per frame on
 * stderr, e.g. "frame 3: step 140 ...".  Exit 0 when the frames are
 * written, or when the simulation ended first (with a message).
 *
 * --control EP (docs/INSITU.md "Watching it live"): a viewer (spsw-view
 * --insitu) sets the camera, transfer function and mode of the next frame
 * and fetches every finished frame with its step and simulation time.
 */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <zmq.h>

#include "cli_common.h"
#include "cli_net.h"
#include "spsw.h"
#include "spsw_net.h"

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-insitu-server: %s%s\n", level == SPSW_LOG_ERROR ? "error: " : "", line);
}


enum { I_BIND = 1, I_EPFILE, I_NODES, I_FRAMES, I_EVERY, I_ROTATE, I_RANGE, I_LEAD, I_TIMEOUT, I_STARTUP,
       I_STALL_AFTER, I_STALL_MS, I_CURVE_KEY, I_CURVE_SECRET, I_INSECURE, I_ALLOW_PARTIAL, I_OUT, I_QUIET,
       I_CONNECT_FILE, I_CONTROL, I_CONTROL_FILE, I_SIM_DT, I_COMPOSITING };

static const spsw_cli_opt_t insitu_opts[] = {
    SPSW_CLI_HEADING("In situ:"),
    {"nodes", "P", I_NODES, "simulation ranks (required)"},
    {"out", "PATTERN", I_OUT,
     SPSW_CLI_PATTERN_HELP},
    {"bind", "EP", I_BIND, "endpoint (default tcp://127.0.0.1:*; the bound one is printed)"},
    {"endpoint-file", "FILE", I_EPFILE, "also write the bound endpoint to FILE (for ranks without keys: --insecure)"},
    {"connect-file", "FILE", I_CONNECT_FILE,
     "write what the ranks need to attach to FILE (mode 0600): the endpoint and this\n"
     "run's CURVE keys; ranks read it with spsw-grayscott --connect-file FILE.  Without\n"
     "--curve-* keys the server makes a key pair for this run (secure by default):\n"
     "then --connect-file is required, or --insecure for ranks without authentication"},
    {"frames", "F", I_FRAMES, "frames to render (default 20; 0 with --control: until the simulation\n"
                              "ends or SIGINT/SIGTERM)"},
    {"control", "EP", I_CONTROL,
     "control channel for a viewer (spsw-view --insitu): e.g. tcp://127.0.0.1:* (a\n"
     "free port, printed as 'control EP' on stdout); default off.  CURVE with this\n"
     "run's keys unless --insecure; beyond loopback only with keys or --insecure"},
    {"control-file", "FILE", I_CONTROL_FILE,
     "write the control endpoint and keys to FILE (mode 0600; spsw-view --connect-file)"},
    {"sim-dt", "DT", I_SIM_DT, "simulation time of one step, for the viewer (default 1: time = step)"},
    {"every", "K", I_EVERY, "at least K simulation steps between frames (default 0)"},
    {"rotate", "DEG", I_ROTATE, "azimuth step per frame (default 0)"},
    {"range", "LO,HI", I_RANGE,
     "transfer-function range (default: the ranks' reported min/max,\n"
     "widened as the field evolves)"},
    {"lead", "L", I_LEAD, "schedule frames L report periods ahead (default 2)"},
    {"timeout", "SEC", I_TIMEOUT, "deadline of one frame (default 20)"},
    {"startup-timeout", "SEC", I_STARTUP, "registration deadline (default 60)"},
    {"stall-after", "F", I_STALL_AFTER, "test: after frame F stop reading for --stall-ms"},
    {"stall-ms", "MS", I_STALL_MS, "test: how long to stop reading"},
    {"curve-server-key", "K", I_CURVE_KEY, "CURVE public key (from spsw-server --curve-keygen)"},
    {"curve-secret-file", "F", I_CURVE_SECRET, "file with its secret key (the ranks need the same two)"},
    {"insecure", NULL, I_INSECURE, "no authentication: ranks attach without keys (warned beyond loopback)"},
    {"allow-partial", NULL, I_ALLOW_PARTIAL,
     "when a rank is gone, go on with the others: its frame fails, the\n"
     "next ones are partial (logged as such); default: the run ends"},
    {"compositing", "tree|swap|auto", I_COMPOSITING, SPSW_CLI_COMPOSITING_HELP},
    {"quiet", NULL, I_QUIET, "errors only"},
    SPSW_CLI_END};

typedef struct iargs {
    spsw_cli_t *c;
    const char *bind, *epfile, *curve_key, *curve_file, *connect_file, *control, *control_file;
    double sim_dt;
    int nodes, frames, lead, quiet, stall_after, stall_ms, fixed_range, every, insecure, allow_partial;
    double rotate, timeout_s, startup_s, rlo, rhi;
    int compositing; /* --compositing: spsw_compositing_t */
} iargs_t;

static int handle_insitu_opt(void *user, int id, const char *v)
{
    iargs_t *a = user;
    double d;
    switch (id) {
    case I_BIND: a->bind = v; return 0;
    case I_EPFILE: a->epfile = v; return 0;
    case I_CONNECT_FILE: a->connect_file = v; return 0;
    case I_CONTROL: a->control = v; return 0;
    case I_CONTROL_FILE: a->control_file = v; return 0;
    case I_SIM_DT:
        if (spsw_cli_parse_double(v, &d) || !(d > 0 && d < 1e30)) return -1;
        a->sim_dt = d;
        return 0;
    case I_OUT: a->c->out = v; return 0;
    case I_CURVE_KEY: a->curve_key = v; return 0;
    case I_CURVE_SECRET: a->curve_file = v; return 0;
    case I_QUIET: a->quiet = 1; return 0;
    case I_INSECURE: a->insecure = 1; return 0;
    case I_ALLOW_PARTIAL: a->allow_partial = 1; return 0;
    case I_COMPOSITING: return spsw_cli_parse_compositing(v, &a->compositing);
    case I_NODES: return spsw_cli_parse_int(v, 1, 100000, &a->nodes);
    case I_FRAMES: return spsw_cli_parse_int(v, 0, 100000000, &a->frames);
    case I_EVERY: return spsw_cli_parse_int(v, 0, 2147483647, &a->every);
    case I_LEAD: return spsw_cli_parse_int(v, 0, 64, &a->lead);
    case I_STALL_AFTER: return spsw_cli_parse_int(v, -1, 100000000, &a->stall_after);
    case I_STALL_MS: return spsw_cli_parse_int(v, 0, 3600000, &a->stall_ms);
    case I_ROTATE: return spsw_cli_parse_double(v, &a->rotate);
    case I_RANGE: {
        char tail;
        if (sscanf(v, "%lf,%lf%c", &a->rlo, &a->rhi, &tail) != 2 || !(a->rhi > a->rlo)) {
            spsw_cli_error("--range wants LO,HI with HI > LO, not '%s'", v);
            return -2;
        }
        a->fixed_range = 1;
        return 0;
    }
    }
    if (spsw_cli_parse_double(v, &d) || !(d > 0 && d < 1e6)) return -1;
    if (id == I_TIMEOUT) a->timeout_s = d;
    else a->startup_s = d;
    return 0;
}

static int make_tf(const spsw_cli_t *c, double lo, double hi, spsw_tf_t **tf)
{
    if (!(hi > lo)) hi = lo + 1e-6;
    return spsw_cli_make_tf(c, lo, hi, tf);
}

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    iargs_t ia = {&c, "tcp://127.0.0.1:*", NULL, NULL, NULL, NULL, NULL, NULL, 1.0, 0, 20, 0, 0, -1, 0, 0, 0, 0, 0,
                  0, 20, 60, 0, 0, SPSW_COMPOSITING_TREE};
    const spsw_cli_group_t groups[] = {{insitu_opts, handle_insitu_opt, &ia},
                                       SPSW_CLI_COMMON_GROUP(spsw_cli_view_opts, &c),
                                       SPSW_CLI_COMMON_GROUP(spsw_cli_look_opts, &c),
                                       SPSW_CLI_COMMON_GROUP(spsw_cli_quality_opts, &c),
                                       SPSW_CLI_COMMON_GROUP(spsw_cli_crop_opts, &c)};
    const spsw_cli_prog_t prog = {
        "spsw-insitu-server", "--nodes P --out PATTERN [options]",
        "The server of an in-situ run (docs/INSITU.md): waits for P simulation ranks, builds the\n"
        "compositing tree from the boxes they declare and renders F frames of the running simulation.",
        "Exit status: 0 frames written (or the simulation ended first), 2 bad arguments, 1 failure.",
        groups, (int)(sizeof groups / sizeof groups[0])};
    int pr = spsw_cli_parse(&prog, argc, argv);
    if (pr) return pr == SPSW_CLI_DONE ? 0 : pr;
    const char *bind = ia.bind, *epfile = ia.epfile, *curve_key = ia.curve_key, *curve_file = ia.curve_file;
    char secret[41] = "";
    int nodes = ia.nodes, frames = ia.frames, lead = ia.lead, quiet = ia.quiet, stall_after = ia.stall_after;
    int stall_ms = ia.stall_ms, fixed_range = ia.fixed_range;
    long every = ia.every;
    double rotate = ia.rotate, timeout_s = ia.timeout_s, startup_s = ia.startup_s, rlo = ia.rlo, rhi = ia.rhi;
    int nconv;
    if (nodes < 1 || (!c.out && !ia.control)) {
        spsw_cli_error("--nodes P >= 1 and --out PATTERN (or --control EP) are required (see --help)");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (frames == 0 && !ia.control) {
        spsw_cli_error("--frames 0 (until the simulation ends) needs --control");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (ia.control_file && !ia.control) {
        spsw_cli_error("--control-file needs --control EP");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (!c.out) {
        nconv = 1; /* no files: the frames go to the viewer only */
    } else if (spsw_cli_frame_pattern(c.out, &nconv) < 0) {
        spsw_cli_error("--out pattern may hold one %%d conversion (e.g. %%04d) and %%%%");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (c.out && spsw_cli_check_image_path("--out", c.out) < 0) return SPSW_CLI_EXIT_USAGE;
    if (frames != 1 && nconv == 0) {
        spsw_cli_error("--frames %d needs a frame number in --out (e.g. frames/f%%04d.png)", frames);
        return SPSW_CLI_EXIT_USAGE;
    }
    if ((curve_key == NULL) != (curve_file == NULL) || (curve_file && spsw_cli_read_key(curve_file, secret) != 0)) {
        spsw_cli_error("CURVE needs --curve-server-key and a readable --curve-secret-file");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (!curve_key && !spsw_cli_ep_local(bind ? bind : "tcp://127.0.0.1:*")) {
        if (!ia.insecure) {
            spsw_cli_insecure_refusal("--bind", bind);
            return SPSW_CLI_EXIT_USAGE;
        }
        fprintf(stderr, "spsw-insitu-server: warning: --insecure: listening beyond loopback (%s) without CURVE: "
                        "anyone who can reach this port can register as a rank or read the images\n", bind);
    }
    /* secure by default: without keys and without --insecure, a key pair for
     * this run, handed to the ranks through the 0600 connection file */
    char eph_pub[41] = "", eph_sec[41] = "";
    if (!curve_key && !ia.insecure) {
        if (!spsw_cli_have_curve()) {
            fprintf(stderr, "spsw-insitu-server: warning: this libzmq has no CURVE: the ranks attach without "
                            "authentication\n");
        } else if (!ia.connect_file) {
            spsw_cli_error("the ranks need this run's keys: give --connect-file FILE (and start them with "
                           "spsw-grayscott --connect-file FILE), CURVE keys (--curve-server-key, "
                           "--curve-secret-file), or --insecure for ranks without authentication");
            return SPSW_CLI_EXIT_USAGE;
        } else if (zmq_curve_keypair(eph_pub, eph_sec) != 0) {
            spsw_cli_error("cannot make a CURVE key pair: %s", zmq_strerror(errno));
            return 1;
        } else {
            curve_key = eph_pub;
            memcpy(secret, eph_sec, sizeof eph_sec);
        }
    }
    if (ia.control && spsw_cli_control_check(ia.control, curve_key, ia.insecure)) return SPSW_CLI_EXIT_USAGE;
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
        spsw_cli_error("%s", err[0] ? err : spsw_strerror(rc));
        return 1;
    }
    printf("endpoint %s\n", spsw_server_endpoint(s));
    fflush(stdout);
    if (epfile) {
        char tmp[1100];
        snprintf(tmp, sizeof tmp, "%s.tmp", epfile);
        FILE *f = fopen(tmp, "w");
        if (!f || fprintf(f, "%s\n", spsw_server_endpoint(s)) < 0 || fclose(f) != 0 || rename(tmp, epfile) != 0) {
            spsw_cli_error("cannot write %s", epfile);
            spsw_server_destroy(s);
            return 1;
        }
    }
    if (ia.connect_file &&
        spsw_cli_write_connect_file(ia.connect_file, spsw_server_endpoint(s), curve_key ? curve_key : NULL,
                                    curve_key ? secret : NULL) != 0) {
        spsw_cli_error("cannot write %s: %s", ia.connect_file, strerror(errno));
        spsw_server_destroy(s);
        return 1;
    }
    spsw_control_t *ctl = NULL;
    if (ia.control) {
        int crc = spsw_cli_control_open("spsw-insitu-server", ia.control, curve_key, curve_key ? secret : NULL,
                                        ia.insecure, ia.control_file, &ctl);
        if (crc) {
            spsw_server_destroy(s);
            return crc;
        }
    }
    memset(eph_sec, 0, sizeof eph_sec);
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    rc = spsw_server_insitu_enable(s, lead);
    if (!rc && ia.allow_partial) rc = spsw_server_allow_partial(s, 1);
    if (!rc) rc = spsw_server_start(s);
    if (rc) {
        spsw_cli_error("%s", spsw_server_errmsg(s)[0] ? spsw_server_errmsg(s)
                                                                                   : spsw_strerror(rc));
        spsw_server_destroy(s);
        spsw_control_destroy(ctl);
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
        double end = spsw_cli_now_ms() + so.frame_timeout_ms;
        while (spsw_server_insitu_range(s, &lo, &hi) != 0) {
            if (spsw_cli_now_ms() > end) {
                spsw_cli_error("no value range reported within %.0f s", timeout_s);
                spsw_server_destroy(s);
                spsw_control_destroy(ctl);
                return 1;
            }
            spsw_server_poll(s, 20);
        }
    }
    spsw_tf_t *tf = NULL;
    if (make_tf(&c, lo, hi, &tf) < 0 || spsw_server_set_tf(s, tf) != 0) {
        spsw_tf_destroy(tf);
        spsw_server_destroy(s);
        spsw_control_destroy(ctl);
        return 1;
    }
    spsw_cli_setup_server(&c, s, tf); /* shading, ERT, mode, crop and clip planes from the options */
    spsw_server_set_compositing(s, (spsw_compositing_t)ia.compositing);
    size_t stride = (size_t)c.width * 4;
    int width = c.width, height = c.height;
    uint8_t *px = malloc(stride * (size_t)c.height);
    if (!px) {
        spsw_tf_destroy(tf);
        spsw_server_destroy(s);
        spsw_control_destroy(ctl);
        return 1;
    }
    /* what a viewer chose (--control): its camera, mode and table */
    int have_vcam = 0, have_vtf = 0;
    spsw_camera_t vcam;
    spsw_control_request_t vtf;
    float *vtab = NULL;
    uint32_t vserial = 0;
    double spacing[3] = {1, 1, 1};
    uint64_t min_step = 0;
    int f = 0, status = 0, skipped = 0, lost_frames = 0, partial_frames = 0;
    while ((frames == 0 || f < frames) && !stop_requested) {
        int tf_changed = 0;
        if (ctl) { /* the viewer's newest settings take effect at this step */
            spsw_control_request_t rq;
            if (spsw_control_poll(ctl, 0, &rq) == 1) {
                vserial = rq.serial;
                if (rq.flags & SPSW_CONTROL_CAMERA) {
                    vcam = rq.camera;
                    have_vcam = 1;
                }
                if (rq.flags & SPSW_CONTROL_MODE) spsw_server_set_mode(s, rq.mode);
                if (rq.flags & SPSW_CONTROL_TF) {
                    float *t = malloc((size_t)rq.tf_entries * 4 * sizeof *t);
                    if (t) {
                        memcpy(t, rq.tf_table, (size_t)rq.tf_entries * 4 * sizeof *t);
                        free(vtab);
                        vtab = t;
                        vtf = rq;
                        vtf.tf_table = NULL;
                        have_vtf = 1;
                        tf_changed = 1;
                    }
                }
                if (rq.flags & SPSW_CONTROL_STOP)
                    fprintf(stderr, "spsw-insitu-server: a viewer asked to stop: ignored (the simulation decides; "
                                    "SIGINT/SIGTERM end this server)\n");
            }
        }
        spsw_camera_t cam;
        if (have_vcam) {
            cam = vcam;
            rc = 0;
        } else {
            rc = spsw_camera_orbit_axis(&cam, domain, spacing, c.up_axis, c.azimuth + f * rotate, c.elevation,
                                        c.distance, c.fov, c.width, c.height);
            if (rc == 0 && c.zoom != 1.0) rc = spsw_camera_zoom(&cam, c.zoom);
        }
        if (rc == 0 && (cam.width != width || cam.height != height)) {
            uint8_t *p2 = realloc(px, (size_t)cam.width * 4 * (size_t)cam.height);
            if (!p2) rc = SPSW_ENOMEM;
            else {
                px = p2;
                width = cam.width;
                height = cam.height;
                stride = (size_t)width * 4;
            }
        }
        if (rc) {
            spsw_cli_error("camera: %s", spsw_strerror(rc));
            status = 1;
            break;
        }
        if (!fixed_range) { /* widen the range as the field evolves (never narrow: no flicker) */
            double a, b;
            if (spsw_server_insitu_range(s, &a, &b) == 0 && (a < lo || b > hi)) {
                lo = a < lo ? a : lo;
                hi = b > hi ? b : hi;
                tf_changed = 1;
            }
        }
        if (tf_changed) { /* the viewer's table (over the range in force), else the options' */
            spsw_tf_t *t2 = NULL;
            if (have_vtf ? spsw_cli_control_tf(&vtf, vtab, lo, hi, &t2) == 0 : make_tf(&c, lo, hi, &t2) == 0) {
                spsw_server_set_tf(s, t2);
                spsw_tf_destroy(tf);
                tf = t2;
            }
        }
        spsw_server_step_info_t info;
        spsw_server_frame_stats_t st;
        double t0 = spsw_cli_now_ms();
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
                spsw_cli_error("%d frames skipped in a row", skipped);
                status = 1;
                break;
            }
            continue;
        }
        if (rc < 0 && stop_requested) break;
        if (rc < 0) {
            spsw_cli_error("frame %d: %s", f,
                    spsw_server_errmsg(s)[0] ? spsw_server_errmsg(s) : spsw_strerror(rc));
            const int gone = spsw_server_vacancies(s);
            if (gone > 0 && ia.allow_partial && gone < nodes && ++lost_frames <= 3) {
                fprintf(stderr, "spsw-insitu-server: %d rank%s gone: going on with the others (--allow-partial)\n",
                        gone, gone == 1 ? "" : "s");
                continue; /* the same frame number again, partial */
            }
            if (gone > 0 && !ia.allow_partial)
                fprintf(stderr, "spsw-insitu-server: a rank is gone: ending the run (--allow-partial goes on "
                                "without it)\n");
            status = 1;
            break;
        }
        lost_frames = 0;
        const int missing = spsw_server_last_partial(s);
        skipped = 0;
        char path[1024] = "(viewer)";
        if (c.out && spsw_cli_frame_path(path, sizeof path, c.out, f) < 0) {
            spsw_cli_error("--out %s: the path of frame %d is too long", c.out, f);
            status = 1;
            break;
        }
        if (c.out && spsw_cli_write_image(path, px, width, height, stride) < 0) {
            status = 1;
            break;
        }
        if (ctl) {
            spsw_control_meta_t meta;
            memset(&meta, 0, sizeof meta);
            meta.step = info.step;
            meta.sim_time = (double)info.step * ia.sim_dt;
            meta.serial = vserial;
            meta.insitu = 1;
            meta.total_ms = st.total_ms;
            meta.nodes_ms = st.nodes_ms;
            meta.render_ms = st.render_max_ms;
            meta.merge_ms = st.merge_max_ms;
            meta.warp_ms = st.warp_ms;
            meta.vmin = lo;
            meta.vmax = hi;
            meta.camera = cam;
            spsw_control_publish(ctl, px, width, height, stride, &meta);
        }
        if (missing > 0) partial_frames++;
        if (!quiet || missing > 0)
            fprintf(stderr,
                    "spsw-insitu-server: frame %d: step %llu (reported %llu, lead %d) range %g..%g %.1f ms -> %s%s\n",
                    f, (unsigned long long)info.step, (unsigned long long)info.reported_step, info.lead, lo, hi,
                    spsw_cli_now_ms() - t0, path, missing > 0 ? " PARTIAL" : "");
        min_step = info.step + (uint64_t)(every > 0 ? every : 1);
        if (f == stall_after && stall_ms > 0) {
            if (!quiet) fprintf(stderr, "spsw-insitu-server: stalling %d ms (not reading)\n", stall_ms);
            usleep((useconds_t)stall_ms * 1000);
        }
        f++;
    }
    if (stop_requested) fprintf(stderr, "spsw-insitu-server: stopped by a signal after %d frames\n", f);
    if (status == 0)
        fprintf(stderr, "spsw-insitu-server: %d frames written (%s)%s\n", f, c.out ? c.out : "to the viewer",
                partial_frames ? ", some partial" : "");
    if (status == 0 && partial_frames)
        fprintf(stderr, "spsw-insitu-server: %d of them partial (a rank was gone)\n", partial_frames);
    free(px);
    free(vtab);
    spsw_tf_destroy(tf);
    spsw_control_destroy(ctl);
    spsw_server_destroy(s);
    return status;
}
