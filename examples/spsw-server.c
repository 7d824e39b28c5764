/* spsw-server: the paper's server over ZeroMQ (spsw_net.h).
 *
 *   spsw-server (--volume PATH | --synthetic NAME[:N]) --nodes N [--spawn]
 *               [--bind tcp://127.0.0.1:PORT] [--frames F --rotate DEG]
 *               --out PATTERN [view, transfer function, size, warp options]
 *
 * Waits for N spsw-node processes (or starts them itself with --spawn),
 * sends each its box, renders F frames (frame f at azimuth + f * DEG) and
 * writes them to PATTERN (printf-style frame number, e.g. frames/f%04d.png). */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "cli_common.h"
#include "spsw.h"
#include "spsw_net.h"
#ifdef SPSW_HAVE_GL
#include "spsw_gl.h"
#endif

typedef struct sopts {
    const char *bind;
    int nodes;
    int spawn;
    int frames;
    double rotate;
    double timeout_s, startup_s;
    double interval_s;
    int verbose, quiet;
    const char *raw_pattern;
    const char *curve_key, *curve_secret_file;
} sopts_t;

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-server: %s%s\n", level == SPSW_LOG_ERROR ? "error: " : "", line);
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: spsw-server (--volume PATH | --synthetic NAME[:N]) --nodes N [options] --out PATTERN\n"
            "Renders frames with N spsw-node processes (spatially partitioned shear-warp over ZeroMQ).\n\n"
            "Server options:\n"
            "  --bind EP              endpoint to bind (default tcp://127.0.0.1:0; port 0 or * = free port)\n"
            "  --nodes N              render nodes (default: --parts, else 1)\n"
            "  --spawn                start the N spsw-node processes next to this binary\n"
            "  --frames F             frames to render (default 1)\n"
            "  --rotate DEG           azimuth step between frames (default 10)\n"
            "  --out PATTERN          PNG path; one %%d (e.g. %%04d) is replaced by the frame number\n"
            "  --raw PATTERN          also write raw RGBA8 (width*height*4 bytes) per frame\n"
            "  --timeout SEC          deadline of one frame (default 5)\n"
            "  --interval SEC         pause between frames (default 0)\n"
            "  --startup-timeout SEC  registration and distribution deadline (default 60)\n"
            "  --curve-server-key K   Z85 public key of the cluster key pair (enables CURVE)\n"
            "  --curve-secret-file F  file with its Z85 secret key\n"
            "  --curve-keygen FILE    write a new cluster key pair's secret to FILE (mode 0600),\n"
            "                         print its public key on stdout, and exit\n"
            "  --verbose | --quiet\n\n");
    spsw_cli_print_common_help(f);
    fprintf(f, "  --help                 this text\n\n"
               "Exit status: 0 all frames written, 2 bad arguments or input, 1 failure (a node lost ...).\n");
}

/* Accept a pattern with at most one %[0][width]d conversion (and %%). */
static int check_pattern(const char *p, int *nconv)
{
    *nconv = 0;
    for (const char *s = p; *s; s++) {
        if (*s != '%') continue;
        s++;
        if (*s == '%') continue;
        while (*s >= '0' && *s <= '9') s++;
        if (*s != 'd') return -1;
        (*nconv)++;
    }
    return *nconv <= 1 ? 0 : -1;
}

static void format_name(char *out, size_t cap, const char *pattern, int frame)
{
    size_t k = 0;
    for (const char *s = pattern; *s && k + 1 < cap; s++) {
        if (*s != '%') {
            out[k++] = *s;
            continue;
        }
        s++;
        if (*s == '%') {
            out[k++] = '%';
            continue;
        }
        int zero = 0, width = 0;
        if (*s == '0') zero = 1;
        while (*s >= '0' && *s <= '9') width = width * 10 + (*s++ - '0');
        char num[32];
        snprintf(num, sizeof num, zero ? "%0*d" : "%*d", width > 20 ? 20 : width, frame);
        for (const char *n = num; *n && k + 1 < cap; n++) out[k++] = *n;
    }
    out[k] = '\0';
}


/* mkdir -p of the directory part of path. */
static int make_parent_dirs(const char *path)
{
    char buf[PATH_MAX];
    snprintf(buf, sizeof buf, "%s", path);
    char *slash = strrchr(buf, '/');
    if (!slash || slash == buf) return 0;
    *slash = '\0';
    for (char *p = buf + 1; *p; p++) {
        if (*p != '/') continue;
        *p = '\0';
        if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
        *p = '/';
    }
    if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
    return 0;
}

/* Directory of this executable, for --spawn. */
static int self_dir(const char *argv0, char *out, size_t cap)
{
    char buf[PATH_MAX];
    ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
    if (n > 0) buf[n] = '\0';
    else snprintf(buf, sizeof buf, "%s", argv0);
    char *slash = strrchr(buf, '/');
    if (!slash) snprintf(out, cap, ".");
    else {
        *slash = '\0';
        snprintf(out, cap, "%s", buf[0] ? buf : "/");
    }
    return 0;
}

static pid_t spawn_node(const char *dir, const char *endpoint, int threads, const sopts_t *so,
                        const char *curve_secret_file)
{
    char exe[PATH_MAX + 32], th[16];
    snprintf(exe, sizeof exe, "%s/spsw-node", dir);
    snprintf(th, sizeof th, "%d", threads);
    pid_t pid = fork();
    if (pid != 0) return pid;
    const char *argv[16];
    int k = 0;
    argv[k++] = exe;
    argv[k++] = "--connect";
    argv[k++] = endpoint;
    argv[k++] = "--threads";
    argv[k++] = th;
    if (so->verbose) argv[k++] = "--verbose";
    else if (!so->quiet) argv[k++] = "--quiet";
    else argv[k++] = "--quiet";
    if (so->curve_key) {
        argv[k++] = "--curve-server-key";
        argv[k++] = so->curve_key;
        argv[k++] = "--curve-secret-file";
        argv[k++] = curve_secret_file;
    }
    argv[k] = NULL;
    execv(exe, (char *const *)argv);
    fprintf(stderr, "spsw-server: cannot run %s: %s\n", exe, strerror(errno));
    _exit(127);
}

static void reap_children(pid_t *pids, int n, double wait_ms)
{
    double t0 = spsw_cli_now_ms();
    int left = 0;
    for (;;) {
        left = 0;
        for (int i = 0; i < n; i++) {
            if (pids[i] <= 0) continue;
            int st;
            pid_t r = waitpid(pids[i], &st, WNOHANG);
            if (r == pids[i] || (r < 0 && errno == ECHILD)) pids[i] = 0;
            else left++;
        }
        if (!left || spsw_cli_now_ms() - t0 > wait_ms) break;
        struct timespec ts = {0, 20 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
    for (int i = 0; i < n; i++)
        if (pids[i] > 0) {
            kill(pids[i], SIGKILL);
            waitpid(pids[i], NULL, 0);
            pids[i] = 0;
        }
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    sopts_t so;
    memset(&so, 0, sizeof so);
    so.bind = "tcp://127.0.0.1:0";
    so.nodes = 0;
    so.frames = 1;
    so.rotate = 10;
    so.timeout_s = 5;
    so.startup_s = 60;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        }
        if (!strcmp(a, "--spawn")) { so.spawn = 1; continue; }
        if (v && !strcmp(a, "--curve-keygen")) {
            char pub[41], sec[41];
            if (zmq_curve_keypair(pub, sec) != 0) {
                fprintf(stderr, "error: cannot make a CURVE key pair: %s\n", zmq_strerror(zmq_errno()));
                return 1;
            }
            int fd = open(v, O_WRONLY | O_CREAT | O_TRUNC, 0600);
            FILE *kf = fd >= 0 ? fdopen(fd, "w") : NULL;
            if (!kf || fprintf(kf, "%s\n", sec) < 0 || fclose(kf) != 0) {
                fprintf(stderr, "error: cannot write %s: %s\n", v, strerror(errno));
                return 1;
            }
            printf("%s\n", pub);
            return 0;
        }
        if (!strcmp(a, "--verbose")) { so.verbose = 1; continue; }
        if (!strcmp(a, "--quiet")) { so.quiet = 1; continue; }
        if (v && !strcmp(a, "--bind")) { so.bind = v; i++; continue; }
        if (v && !strcmp(a, "--raw")) { so.raw_pattern = v; i++; continue; }
        if (v && !strcmp(a, "--curve-server-key")) { so.curve_key = v; i++; continue; }
        if (v && !strcmp(a, "--curve-secret-file")) { so.curve_secret_file = v; i++; continue; }
        if (v && (!strcmp(a, "--nodes") || !strcmp(a, "--frames"))) {
            char *end;
            long n = strtol(v, &end, 10);
            if (*end || n < 1 || n > 100000) {
                fprintf(stderr, "error: %s wants a positive integer, not '%s'\n", a, v);
                return SPSW_CLI_EXIT_USAGE;
            }
            if (!strcmp(a, "--nodes")) so.nodes = (int)n;
            else so.frames = (int)n;
            i++;
            continue;
        }
        if (v && (!strcmp(a, "--rotate") || !strcmp(a, "--timeout") || !strcmp(a, "--startup-timeout") ||
                  !strcmp(a, "--interval"))) {
            char *end;
            double d = strtod(v, &end);
            if (*end || d != d || (!strcmp(a, "--interval") && !(d >= 0 && d < 3600)) ||
                (strcmp(a, "--rotate") && strcmp(a, "--interval") && !(d > 0 && d < 1e6))) {
                fprintf(stderr, "error: bad value '%s' for %s\n", v, a);
                return SPSW_CLI_EXIT_USAGE;
            }
            if (!strcmp(a, "--rotate")) so.rotate = d;
            else if (!strcmp(a, "--timeout")) so.timeout_s = d;
            else if (!strcmp(a, "--interval")) so.interval_s = d;
            else so.startup_s = d;
            i++;
            continue;
        }
        int r = spsw_cli_parse_common(&c, argc, argv, &i);
        if (r < 0) return SPSW_CLI_EXIT_USAGE;
        if (r == 0) {
            fprintf(stderr, "error: unknown option '%s' (see --help)\n", a);
            return SPSW_CLI_EXIT_USAGE;
        }
    }
    if (spsw_cli_validate(&c) < 0) return SPSW_CLI_EXIT_USAGE;
    if (c.method != SPSW_SHEARWARP) {
        fprintf(stderr, "error: spsw-server renders by shear-warp only (--method shearwarp)\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (so.nodes == 0) so.nodes = c.parts > 0 ? c.parts : 1;
    if (!c.out) {
        fprintf(stderr, "error: --out PATTERN is required\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    int nconv, nconv_raw = 0;
    if (check_pattern(c.out, &nconv) < 0 || (so.raw_pattern && check_pattern(so.raw_pattern, &nconv_raw) < 0)) {
        fprintf(stderr, "error: --out/--raw pattern may hold one %%d conversion (e.g. %%04d) and %%%%\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (so.frames > 1 && (nconv == 0 || (so.raw_pattern && nconv_raw == 0))) {
        fprintf(stderr, "error: --frames %d needs a frame number in --out (e.g. frames/f%%04d.png)\n", so.frames);
        return SPSW_CLI_EXIT_USAGE;
    }
    static char secret[41];
    if ((so.curve_key == NULL) != (so.curve_secret_file == NULL) ||
        (so.curve_secret_file && spsw_cli_read_key(so.curve_secret_file, secret) != 0)) {
        fprintf(stderr, "error: CURVE needs --curve-server-key and a readable --curve-secret-file\n");
        return SPSW_CLI_EXIT_USAGE;
    }
    signal(SIGPIPE, SIG_IGN);

    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_server_t *srv = NULL;
    uint8_t *px = NULL;
    pid_t *pids = NULL;
    int status = SPSW_CLI_EXIT_USAGE;
    if (spsw_cli_load_volume(&c, &vol) < 0) goto out;
    if (spsw_cli_load_tf(&c, vol, &tf) < 0) goto out;
    spsw_camera_t cam;
    if (spsw_cli_camera(&c, vol, c.azimuth, &cam) < 0) goto out;
    status = 1;

    spsw_server_opts_t o;
    spsw_server_opts_default(&o);
    o.bind = so.bind;
    o.nodes = so.nodes;
    o.volume = vol;
    o.frame_timeout_ms = (int)(so.timeout_s * 1000);
    o.startup_timeout_ms = (int)(so.startup_s * 1000);
    o.log = log_stderr;
    o.log_level = so.verbose ? SPSW_LOG_DEBUG : so.quiet ? SPSW_LOG_WARN : SPSW_LOG_INFO;
    if (so.curve_key) {
        o.curve.server_public = so.curve_key;
        o.curve.server_secret = secret;
    }
    char err[512] = "";
    int rc = spsw_server_create(&srv, &o, err, sizeof err);
    if (rc < 0) {
        fprintf(stderr, "error: %s (%s)\n", err[0] ? err : "cannot create the server", spsw_strerror(rc));
        status = rc == SPSW_EINVAL ? SPSW_CLI_EXIT_USAGE : 1;
        goto out;
    }
    fprintf(stderr, "spsw-server: endpoint %s\n", spsw_server_endpoint(srv));
    if (!so.curve_key && strncmp(spsw_server_endpoint(srv), "tcp://127.", 10) != 0 &&
        strncmp(spsw_server_endpoint(srv), "ipc://", 6) != 0 && strncmp(spsw_server_endpoint(srv), "inproc://", 9) != 0)
        fprintf(stderr, "spsw-server: warning: listening beyond loopback without CURVE: anyone who can reach "
                        "this port can register as a node (see --curve-keygen)\n");
    if (so.spawn) {
        char dir[PATH_MAX];
        self_dir(argv[0], dir, sizeof dir);
        pids = calloc((size_t)so.nodes, sizeof *pids);
        if (!pids) goto out;
        for (int i = 0; i < so.nodes; i++) {
            pids[i] = spawn_node(dir, spsw_server_endpoint(srv), c.threads, &so, so.curve_secret_file);
            if (pids[i] < 0) {
                fprintf(stderr, "error: fork: %s\n", strerror(errno));
                goto out;
            }
        }
        fprintf(stderr, "spsw-server: spawned %d nodes from %s\n", so.nodes, dir);
    } else {
        fprintf(stderr, "spsw-server: waiting for %d nodes: spsw-node --connect %s\n", so.nodes,
                spsw_server_endpoint(srv));
    }
    rc = spsw_server_start(srv);
    if (rc < 0) {
        fprintf(stderr, "error: start-up failed: %s\n", spsw_server_errmsg(srv));
        goto out;
    }
    spsw_shading_t sh;
    spsw_cli_shading(&c, &sh);
    spsw_server_set_tf(srv, tf);
    spsw_server_set_shading(srv, &sh);
    spsw_server_set_ert(srv, c.ert);
#ifdef SPSW_HAVE_GL
    spsw_glwarp_t *gl = NULL;
    if (!c.warp || !strcmp(c.warp, "gl")) {
        char gerr[256] = "";
        spsw_glwarp_opts_t go;
        memset(&go, 0, sizeof go);
        go.threads = c.threads;
        if (spsw_glwarp_create(&gl, &go, gerr, sizeof gerr) < 0) {
            fprintf(stderr, "spsw-server: warning: OpenGL warp unavailable (%s); using the CPU warp\n", gerr);
            gl = NULL;
        } else {
            spsw_server_set_warp(srv, spsw_glwarp_warp, gl);
        }
    }
#else
    if (c.warp && !strcmp(c.warp, "gl"))
        fprintf(stderr, "spsw-server: warning: built without OSMesa; using the CPU warp\n");
#endif
    size_t stride = (size_t)c.width * 4;
    px = malloc(stride * (size_t)c.height);
    if (!px) {
        fprintf(stderr, "error: out of memory\n");
        goto out_gl;
    }
    for (int f = 0; f < so.frames; f++) {
        if (f > 0 && so.interval_s > 0 && spsw_server_poll(srv, (int)(so.interval_s * 1000)) < 0) {
            fprintf(stderr, "error: %s\n", spsw_server_errmsg(srv));
            goto out_gl;
        }
        double az = c.azimuth + f * so.rotate;
        if (spsw_cli_camera(&c, vol, az, &cam) < 0) goto out_gl;
        spsw_server_frame_stats_t st;
        rc = spsw_server_render_frame(srv, &cam, c.background, px, stride, &st);
        if (rc < 0) {
            fprintf(stderr, "error: %s\n", spsw_server_errmsg(srv));
            goto out_gl;
        }
        char name[PATH_MAX];
        format_name(name, sizeof name, c.out, f);
        if (f == 0 && make_parent_dirs(name) != 0) {
            fprintf(stderr, "error: cannot create the directory of %s: %s\n", name, strerror(errno));
            goto out_gl;
        }
        rc = spsw_write_png(name, px, c.width, c.height, stride);
        if (rc < 0) {
            fprintf(stderr, "error: cannot write %s: %s\n", name, spsw_strerror(rc));
            goto out_gl;
        }
        if (so.raw_pattern) {
            char rname[PATH_MAX];
            format_name(rname, sizeof rname, so.raw_pattern, f);
            FILE *fp = fopen(rname, "wb");
            int ok = fp && fwrite(px, 1, stride * (size_t)c.height, fp) == stride * (size_t)c.height;
            if (fp && fclose(fp) != 0) ok = 0;
            if (!ok) {
                fprintf(stderr, "error: cannot write %s\n", rname);
                goto out_gl;
            }
        }
        fprintf(stderr,
                "spsw-server: frame %d/%d azimuth %.1f: %.1f ms (nodes %.1f, render max %.1f, merge max %.1f, "
                "warp %.1f) base %dx%d -> %s\n",
                f + 1, so.frames, az, st.total_ms, st.nodes_ms, st.render_max_ms, st.merge_max_ms,
                st.warp_ms, st.base_width, st.base_height, name);
        if (c.stats) {
            spsw_net_stats_t ns;
            spsw_server_get_stats(srv, &ns);
            fprintf(stderr, "stats: frame=%d total=%.2fms nodes=%.2fms warp=%.2fms msgs_in=%llu dropped=%llu\n",
                    f, st.total_ms, st.nodes_ms, st.warp_ms, (unsigned long long)ns.msgs_in,
                    (unsigned long long)ns.dropped);
        }
    }
    status = 0;
out_gl:
    if (srv) {
        spsw_net_stats_t ns;
        spsw_server_get_stats(srv, &ns);
        if (ns.dropped)
            fprintf(stderr,
                    "spsw-server: dropped %llu bad messages (malformed %llu, version %llu, unknown %llu, "
                    "oversize %llu, stale %llu, unexpected %llu)\n",
                    (unsigned long long)ns.dropped, (unsigned long long)ns.dropped_malformed,
                    (unsigned long long)ns.dropped_version, (unsigned long long)ns.dropped_unknown,
                    (unsigned long long)ns.dropped_oversize, (unsigned long long)ns.dropped_stale,
                    (unsigned long long)ns.dropped_unexpected);
    }
#ifdef SPSW_HAVE_GL
    spsw_glwarp_destroy(gl);
#endif
out:
    spsw_server_destroy(srv); /* STOP to the nodes */
    if (pids) reap_children(pids, so.nodes, 3000);
    free(pids);
    free(px);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return status;
}
