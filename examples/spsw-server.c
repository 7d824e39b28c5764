/* spsw-server: the paper's server over ZeroMQ (spsw_net.h).
 *
 *   spsw-server (--volume PATH | --synthetic NAME[:N]) --nodes N [--spawn]
 *               [--bind tcp://127.0.0.1:PORT] [--frames F --rotate DEG]
 *               --out PATTERN [view, transfer function, size, warp options]
 *
 * Waits for N spsw-node processes (or starts them itself with --spawn),
 * sends each its box, renders F frames (frame f at azimuth + f * DEG) and
 * writes them to PATTERN (printf-style frame number, e.g. frames/f%04d.png).
 *
 * --serve --control EP: keeps the nodes and renders on request from the
 * control channel (spsw-view --connect; docs/VIEW.md) until SIGINT/SIGTERM
 * or a viewer's STOP. */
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
#include "cli_net.h"
#include "spsw.h"
#include "spsw_net.h"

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
    int insecure;
    int respawn;     /* --spawn: restarts per spawned node */
    double rejoin_s; /* without --spawn: wait for a hand-started replacement */
    const char *distribute; /* --distribute push|read|auto */
    int serve;              /* --serve: render on request from --control */
    const char *control, *control_file;
    int compositing;        /* --compositing: spsw_compositing_t */
} sopts_t;

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-server: %s%s\n", level == SPSW_LOG_ERROR ? "error: " : "", line);
}

enum { S_BIND = 1, S_NODES, S_SPAWN, S_FRAMES, S_ROTATE, S_OUT, S_RAW, S_TIMEOUT, S_INTERVAL, S_STARTUP,
       S_CURVE_KEY, S_CURVE_SECRET, S_KEYGEN, S_INSECURE, S_RESPAWN, S_REJOIN, S_VERBOSE, S_QUIET,
       S_DISTRIBUTE, S_SERVE, S_CONTROL, S_CONTROL_FILE, S_COMPOSITING };

static const spsw_cli_opt_t server_opts[] = {
    SPSW_CLI_HEADING("Server:"),
    {"bind", "EP", S_BIND, "endpoint to bind (default tcp://127.0.0.1:0; port 0 or * = free port)"},
    {"nodes", "N", S_NODES, "render nodes (default: --parts, else 1)"},
    {"spawn", NULL, S_SPAWN, "start the N spsw-node processes next to this binary"},
    {"respawn", "N", S_RESPAWN,
     "with --spawn: restart a node that dies, or stalls past the frame\n"
     "deadline (killed first), at most N times per node (default 3; 0: the\n"
     "run ends); the frame it was in fails and is rendered again"},
    {"rejoin", "SEC", S_REJOIN,
     "without --spawn: when a node is lost, wait up to SEC seconds for a\n"
     "node started by hand to take its slot (default 0: the run ends)"},
    {"frames", "F", S_FRAMES, "frames to render (default 1)"},
    {"rotate", "DEG", S_ROTATE, "azimuth step between frames (default 10)"},
    {"out", "PATTERN", S_OUT,
     SPSW_CLI_PATTERN_HELP ";\n"
     "missing directories are created"},
    {"raw", "PATTERN", S_RAW, "also write raw RGBA8 (width*height*4 bytes, top row first) per frame"},
    {"timeout", "SEC", S_TIMEOUT, "deadline of one frame (default 5)"},
    {"interval", "SEC", S_INTERVAL, "pause between frames (default 0)"},
    {"startup-timeout", "SEC", S_STARTUP, "registration and distribution deadline (default 60)"},
    {"curve-server-key", "K", S_CURVE_KEY, "Z85 public key of the cluster key pair (enables CURVE)"},
    {"curve-secret-file", "F", S_CURVE_SECRET, "file with its Z85 secret key"},
    {"curve-keygen", "FILE", S_KEYGEN,
     "write a new cluster key pair's secret to FILE (mode 0600),\n"
     "print its public key on stdout, and exit"},
    {"insecure", NULL, S_INSECURE,
     "no CURVE: allow --bind beyond loopback without keys, and spawn\n"
     "nodes without the ephemeral key pair (no authentication)"},
    {"distribute", "HOW", S_DISTRIBUTE,
     "push: the server reads the volume and sends each node its block; read: each node reads its own block "
     "from --volume (the same path must be readable on every node; the server reads only the header); "
     "auto (default): read, pushing the blocks of the nodes that cannot read the file"},
    {"serve", NULL, S_SERVE,
     "serve mode: instead of --frames, keep the nodes and render a frame whenever a\n"
     "viewer on --control asks (spsw-view --connect), until SIGINT/SIGTERM or a\n"
     "viewer's STOP; --out is not needed"},
    {"control", "EP", S_CONTROL,
     "control endpoint of --serve, e.g. tcp://127.0.0.1:* (a free port, printed as\n"
     "'control EP' on stdout); CURVE with the cluster or ephemeral keys when the\n"
     "server has them, else loopback only unless --insecure"},
    {"control-file", "FILE", S_CONTROL_FILE, "write the control endpoint (and keys) to FILE, mode 0600"},
    {"compositing", "tree|swap|auto", S_COMPOSITING, SPSW_CLI_COMPOSITING_HELP},
    {"verbose", NULL, S_VERBOSE, "log every message exchange"},
    {"quiet", NULL, S_QUIET, "warnings and errors only"},
    SPSW_CLI_END};

typedef struct sargs {
    spsw_cli_t *c;
    sopts_t *so;
    const char *keygen;
} sargs_t;

static int handle_server_opt(void *user, int id, const char *v)
{
    sargs_t *a = user;
    sopts_t *so = a->so;
    double d;
    switch (id) {
    case S_BIND: so->bind = v; return 0;
    case S_NODES: return spsw_cli_parse_int(v, 1, 100000, &so->nodes);
    case S_SPAWN: so->spawn = 1; return 0;
    case S_FRAMES: return spsw_cli_parse_int(v, 1, 100000, &so->frames);
    case S_ROTATE: return spsw_cli_parse_double(v, &so->rotate);
    case S_OUT: a->c->out = v; return 0;
    case S_RAW: so->raw_pattern = v; return 0;
    case S_CURVE_KEY: so->curve_key = v; return 0;
    case S_CURVE_SECRET: so->curve_secret_file = v; return 0;
    case S_KEYGEN: a->keygen = v; return 0;
    case S_INSECURE: so->insecure = 1; return 0;
    case S_RESPAWN: return spsw_cli_parse_int(v, 0, 1000, &so->respawn);
    case S_VERBOSE: so->verbose = 1; return 0;
    case S_SERVE: so->serve = 1; return 0;
    case S_CONTROL: so->control = v; return 0;
    case S_CONTROL_FILE: so->control_file = v; return 0;
    case S_QUIET: so->quiet = 1; return 0;
    case S_COMPOSITING: return spsw_cli_parse_compositing(v, &so->compositing);
    case S_DISTRIBUTE:
        if (strcmp(v, "push") && strcmp(v, "read") && strcmp(v, "auto")) return -1;
        so->distribute = v;
        return 0;
    }
    if (spsw_cli_parse_double(v, &d)) return -1;
    if (id == S_REJOIN) {
        if (!(d >= 0 && d < 1e6)) return -1;
        so->rejoin_s = d;
        return 0;
    }
    if (id == S_INTERVAL) {
        if (!(d >= 0 && d < 3600)) return -1;
        so->interval_s = d;
        return 0;
    }
    if (!(d > 0 && d < 1e6)) return -1;
    if (id == S_TIMEOUT) so->timeout_s = d;
    else so->startup_s = d;
    return 0;
}

/* --curve-keygen FILE: exit status. */
static int curve_keygen(const char *path)
{
    char pub[41], sec[41];
    if (zmq_curve_keypair(pub, sec) != 0) {
        spsw_cli_error("cannot make a CURVE key pair: %s", zmq_strerror(zmq_errno()));
        return 1;
    }
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    FILE *kf = fd >= 0 ? fdopen(fd, "w") : NULL;
    if (!kf || fprintf(kf, "%s\n", sec) < 0 || fclose(kf) != 0) {
        spsw_cli_error("cannot write %s: %s", path, strerror(errno));
        return 1;
    }
    printf("%s\n", pub);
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

/* The key pair the spawned nodes get (the cluster pair given, or an
 * ephemeral one), or both NULL: no CURVE. */
typedef struct keys {
    const char *pub, *sec;
} keys_t;

/* Start one spsw-node.  Its keys go through a pipe inherited as
 * --curve-fd N (docs/PROTOCOL.md, "Security"): never on its command line
 * or in its environment, and no other child inherits that pipe. */
static pid_t spawn_node(const char *dir, const char *endpoint, int threads, const sopts_t *so, const keys_t *k)
{
    char exe[PATH_MAX + 32], th[16], fdarg[16];
    snprintf(exe, sizeof exe, "%s/spsw-node", dir);
    snprintf(th, sizeof th, "%d", threads);
    int kfd = -1;
    if (k->pub) {
        kfd = spsw_cli_keys_pipe(k->pub, k->sec);
        if (kfd < 0) return -1;
        snprintf(fdarg, sizeof fdarg, "%d", kfd);
    }
    pid_t pid = fork();
    if (pid != 0) {
        if (kfd >= 0) close(kfd);
        return pid;
    }
    if (kfd >= 0 && spsw_cli_pass_fd(kfd) != 0) _exit(127);
    const char *argv[16];
    int n = 0;
    argv[n++] = exe;
    argv[n++] = "--connect";
    argv[n++] = endpoint;
    argv[n++] = "--threads";
    argv[n++] = th;
    argv[n++] = so->verbose ? "--verbose" : "--quiet";
    if (kfd >= 0) {
        argv[n++] = "--curve-fd";
        argv[n++] = fdarg;
    }
    argv[n] = NULL;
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

/* What healing needs: the spawned children, their restarts, how to start one. */
typedef struct heal {
    spsw_server_t *srv;
    const spsw_volume_t *vol;
    const sopts_t *so;
    const keys_t *keys;
    const char *dir;
    int threads;
    pid_t *pids;
    int *restarts;
} heal_t;

/* Node slot of a spawned child's pid, or -1 (it never registered). */
static int slot_of(spsw_server_t *srv, int n, pid_t pid)
{
    for (int i = 0; i < n; i++) {
        spsw_server_node_info_t ni;
        if (spsw_server_node_info(srv, i, &ni) == 0 && ni.pid == (long)pid) return i;
    }
    return -1;
}

/* After a failed frame: restart the spawned nodes that died, or that the
 * frame waited for past its deadline (killed first), at most --respawn
 * times each; or wait for hand-started ones (--rejoin); and fill their
 * slots.  1: frames can go on; 0: the run ends (the failure was not a lost
 * node, or no restart is left, or nobody came). */
static int heal(heal_t *h, int frame_rc)
{
    const sopts_t *so = h->so;
    if (so->spawn) {
        /* who the frame blames, before any slot is vacated (a vacated dead
         * node would shift the blame onto the nodes that waited for it) */
        unsigned char *blamed = calloc((size_t)so->nodes, 1);
        if (!blamed) {
            spsw_cli_error("out of memory");
            return 0;
        }
        for (int k = 0; k < so->nodes; k++) {
            const int slot = h->pids[k] > 0 ? slot_of(h->srv, so->nodes, h->pids[k]) : -1;
            blamed[k] = slot >= 0 && spsw_server_frame_blamed(h->srv, slot) == 1;
        }
        for (int k = 0; k < so->nodes; k++) {
            if (h->pids[k] <= 0) continue;
            int st;
            pid_t w = waitpid(h->pids[k], &st, WNOHANG);
            const int slot = slot_of(h->srv, so->nodes, h->pids[k]);
            if (w == 0 && frame_rc == SPSW_ETIMEOUT && slot >= 0 && blamed[k]) {
                if (h->restarts[k] >= so->respawn) continue; /* the run ends with the frame's error */
                fprintf(stderr, "spsw-server: node %d (pid %ld) stalled past the frame deadline: killing it\n", slot,
                        (long)h->pids[k]);
                kill(h->pids[k], SIGKILL); /* also ends a stopped process */
                w = waitpid(h->pids[k], &st, 0);
            }
            if (w != h->pids[k]) continue;
            const pid_t dead = h->pids[k];
            h->pids[k] = 0;
            if (slot < 0) continue; /* never had a slot (a replacement that came too late) */
            spsw_server_vacate(h->srv, slot);
            if (h->restarts[k] >= so->respawn) {
                spsw_cli_error("node %d (pid %ld) died%s; not restarted (--respawn %d)", slot, (long)dead,
                               so->respawn ? " again" : "", so->respawn);
                free(blamed);
                return 0;
            }
            h->pids[k] = spawn_node(h->dir, spsw_server_endpoint(h->srv), h->threads, so, h->keys);
            if (h->pids[k] < 0) {
                spsw_cli_error("fork: %s", strerror(errno));
                h->pids[k] = 0;
                free(blamed);
                return 0;
            }
            h->restarts[k]++;
            fprintf(stderr, "spsw-server: node %d (pid %ld) died (%s %d): restarting it (restart %d of %d)\n", slot,
                    (long)dead, WIFSIGNALED(st) ? "signal" : "exit status", WIFSIGNALED(st) ? WTERMSIG(st) : WEXITSTATUS(st),
                    h->restarts[k], so->respawn);
        }
        free(blamed);
    }
    int vac = spsw_server_vacancies(h->srv);
    if (vac <= 0) return 0; /* every node is there: not a lost node */
    double wait_s = so->spawn ? so->startup_s : so->rejoin_s;
    if (!so->spawn && so->rejoin_s <= 0) return 0;
    if (!so->spawn)
        fprintf(stderr, "spsw-server: %d node slot%s vacant: waiting up to %.0f s for spsw-node --connect %s\n", vac,
                vac == 1 ? "" : "s", wait_s, spsw_server_endpoint(h->srv));
    double t0 = spsw_cli_now_ms();
    if (spsw_server_replace_nodes(h->srv, h->vol, (int)(wait_s * 1000)) < 0) {
        spsw_cli_error("%s", spsw_server_errmsg(h->srv));
        return 0;
    }
    fprintf(stderr, "spsw-server: %d node slot%s filled in %.0f ms; frames resume\n", vac, vac == 1 ? "" : "s",
            spsw_cli_now_ms() - t0);
    return 1;
}

/* --distribute: SPSW_DISTRIBUTE_* for this run, or -1 (an error, said).
 * read/auto need a file whose header tells everything the server needs:
 * with --fit, or the default value range of data other than u8, the
 * server needs the voxels, so auto pushes and read refuses. */
static int choose_distribute(const spsw_cli_t *c, const sopts_t *so, spsw_read_info_t *info)
{
    const char *d = so->distribute ? so->distribute : "auto";
    if (!strcmp(d, "push")) return SPSW_DISTRIBUTE_PUSH;
    const int want = !strcmp(d, "read") ? SPSW_DISTRIBUTE_READ : SPSW_DISTRIBUTE_AUTO;
    char why[700] = "";
    char err[512] = "";
    if (c->synthetic) {
        snprintf(why, sizeof why, "--synthetic has no file to read");
    } else if (c->fit) {
        snprintf(why, sizeof why, "--fit needs the voxels at the server");
    } else {
        if (spsw_cli_check_raw(c) < 0) return -1;
        int rc = spsw_volume_read_header(c->volume_path, &c->read_opts, info, err, sizeof err);
        if (rc < 0) snprintf(why, sizeof why, "%s", err[0] ? err : spsw_strerror(rc));
        else if (!c->range_fixed && !(info->dtype == SPSW_U8 && c->range_mode == SPSW_RANGE_ROBUST))
            snprintf(why, sizeof why, "the default value range of %s data needs the voxels at the server (give "
                     "--range LO,HI)", spsw_file_type_name(info->file_type));
    }
    if (!why[0]) return want;
    if (want == SPSW_DISTRIBUTE_READ) {
        spsw_cli_error("--distribute read: %s", why);
        return -1;
    }
    fprintf(stderr, "spsw-server: --distribute auto: pushing the blocks (%s)\n", why);
    return SPSW_DISTRIBUTE_PUSH;
}

/* The scene when the nodes read the volume: the header's dims, spacing and
 * orientation in a one-voxel stand-in volume (what the camera needs), the
 * transfer function over --range or 0..255 (u8). */
static int header_scene(spsw_cli_t *c, const spsw_read_info_t *info, spsw_volume_t **vol, spsw_tf_t **tf,
                        spsw_camera_t *cam)
{
    static const uint8_t one[8];
    c->info = *info;
    c->have_info = 1;
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = info->dtype;
    d.dims[0] = d.dims[1] = d.dims[2] = 1;
    d.data = one;
    for (int i = 0; i < 3; i++) {
        d.domain[i] = info->dims[i];
        d.spacing[i] = info->spacing[i];
    }
    d.copy = 1;
    int rc = spsw_volume_create(vol, &d, NULL);
    if (rc < 0) {
        spsw_cli_error("%s: %s", c->volume_path, spsw_strerror(rc));
        return rc;
    }
    rc = spsw_cli_make_tf(c, c->range_fixed ? c->range_lo : 0.0, c->range_fixed ? c->range_hi : 255.0, tf);
    if (rc >= 0) rc = spsw_cli_camera(c, *vol, c->azimuth, cam);
    return rc;
}

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

/* --serve: a frame whenever a viewer's settings arrive (and one at the
 * start), published on the control channel; 0 when stopped by a signal or
 * a viewer, 1 on a failure. */
static int serve(spsw_cli_t *c, spsw_server_t *srv, spsw_control_t *ctl, spsw_tf_t **tf, spsw_camera_t cam,
                 heal_t *h, int quiet)
{
    spsw_tf_info_t ti;
    spsw_tf_get_info(*tf, &ti);
    const double lo = ti.vmin, hi = ti.vmax; /* the program's range of a viewer's table */
    int width = 0, height = 0, dirty = 1, frames = 0;
    uint8_t *px = NULL;
    uint32_t serial = 0;
    int status = 0;
    while (!stop_requested) {
        spsw_control_request_t rq;
        int pr = spsw_control_poll(ctl, dirty ? 0 : 100, &rq);
        if (pr < 0) {
            spsw_cli_error("control channel: %s", spsw_strerror(pr));
            status = 1;
            break;
        }
        if (pr == 1) {
            if (rq.flags & SPSW_CONTROL_STOP) {
                fprintf(stderr, "spsw-server: a viewer asked to stop\n");
                break;
            }
            serial = rq.serial;
            if (rq.flags & SPSW_CONTROL_CAMERA) cam = rq.camera;
            if (rq.flags & SPSW_CONTROL_MODE) spsw_server_set_mode(srv, rq.mode);
            if (rq.flags & SPSW_CONTROL_TF) {
                spsw_tf_t *t2 = NULL;
                if (spsw_cli_control_tf(&rq, rq.tf_table, lo, hi, &t2) == 0 && spsw_server_set_tf(srv, t2) == 0) {
                    spsw_tf_destroy(*tf);
                    *tf = t2;
                } else {
                    spsw_tf_destroy(t2);
                }
            }
            dirty = 1;
        }
        if (spsw_server_poll(srv, 0) < 0) {
            spsw_cli_error("%s", spsw_server_errmsg(srv));
            status = 1;
            break;
        }
        if (!dirty) continue;
        if (cam.width != width || cam.height != height) {
            uint8_t *p2 = realloc(px, (size_t)cam.width * 4 * (size_t)cam.height);
            if (!p2) {
                spsw_cli_error("out of memory");
                status = 1;
                break;
            }
            px = p2;
            width = cam.width;
            height = cam.height;
        }
        spsw_server_frame_stats_t st;
        int rc = spsw_server_render_frame(srv, &cam, c->background, px, (size_t)width * 4, &st);
        if (rc < 0) {
            spsw_cli_error("%s", spsw_server_errmsg(srv));
            if (stop_requested) break;
            if (!heal(h, rc)) {
                status = 1;
                break;
            }
            continue; /* the same settings again, with every slot filled */
        }
        spsw_control_meta_t meta;
        memset(&meta, 0, sizeof meta);
        meta.serial = serial;
        meta.total_ms = st.total_ms;
        meta.nodes_ms = st.nodes_ms;
        meta.render_ms = st.render_max_ms;
        meta.merge_ms = st.merge_max_ms;
        meta.warp_ms = st.warp_ms;
        spsw_tf_get_info(*tf, &ti);
        meta.vmin = ti.vmin;
        meta.vmax = ti.vmax;
        meta.camera = cam;
        spsw_control_publish(ctl, px, width, height, (size_t)width * 4, &meta);
        frames++;
        if (!quiet)
            fprintf(stderr, "spsw-server: served frame %llu (settings %u): %.1f ms (nodes %.1f, warp %.1f)\n",
                    (unsigned long long)meta.frame, (unsigned)serial, st.total_ms, st.nodes_ms, st.warp_ms);
        dirty = 0;
    }
    if (stop_requested) fprintf(stderr, "spsw-server: stopped by a signal after %d served frames\n", frames);
    free(px);
    return status;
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
    so.respawn = 3;
    sargs_t sa = {&c, &so, NULL};
    const spsw_cli_group_t groups[] = {{server_opts, handle_server_opt, &sa}, SPSW_CLI_VOLUME_GROUPS(&c)};
    const spsw_cli_prog_t prog = {
        "spsw-server",
        "(--volume PATH | --synthetic NAME[:N]) --nodes N [options] --out PATTERN\n--curve-keygen FILE",
        "Renders frames with N spsw-node processes (spatially partitioned shear-warp over ZeroMQ).\n"
        "--method raycast has the nodes ray-cast their boxes (the paper's comparison);\n"
        "--parts is the default of --nodes; --threads goes to spawned nodes.",
        "Exit status: 0 all frames written, 2 bad arguments or input, 1 failure (a node lost ...).",
        groups, (int)(sizeof groups / sizeof groups[0])};
    int pr = spsw_cli_parse(&prog, argc, argv);
    if (pr) return pr == SPSW_CLI_DONE ? 0 : pr;
    if (sa.keygen) return curve_keygen(sa.keygen);
    if (spsw_cli_validate(&c) < 0) return SPSW_CLI_EXIT_USAGE;
    if (so.nodes == 0) so.nodes = c.parts > 0 ? c.parts : 1;
    if (so.serve != (so.control != NULL) || (so.control_file && !so.control)) {
        spsw_cli_error("--serve and --control EP go together (--control-file needs them)");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (!c.out && !so.serve) {
        spsw_cli_error("--out PATTERN is required");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (so.serve && (c.out || so.raw_pattern)) {
        spsw_cli_error("--serve renders for the viewer only: leave out --out and --raw");
        return SPSW_CLI_EXIT_USAGE;
    }
    int nconv = 1, nconv_raw = 0;
    if (so.serve) {
        /* no files */
    } else if (spsw_cli_frame_pattern(c.out, &nconv) < 0 ||
        (so.raw_pattern && spsw_cli_frame_pattern(so.raw_pattern, &nconv_raw) < 0)) {
        spsw_cli_error("--out/--raw pattern may hold one %%d conversion (e.g. %%04d) and %%%%");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (c.out && spsw_cli_check_image_path("--out", c.out) < 0) return SPSW_CLI_EXIT_USAGE;
    if (so.frames > 1 && (nconv == 0 || (so.raw_pattern && nconv_raw == 0))) {
        spsw_cli_error("--frames %d needs a frame number in --out (e.g. frames/f%%04d.png)", so.frames);
        return SPSW_CLI_EXIT_USAGE;
    }
    static char secret[41];
    if ((so.curve_key == NULL) != (so.curve_secret_file == NULL) ||
        (so.curve_secret_file && spsw_cli_read_key(so.curve_secret_file, secret) != 0)) {
        spsw_cli_error("CURVE needs --curve-server-key and a readable --curve-secret-file");
        return SPSW_CLI_EXIT_USAGE;
    }
    /* Secure by default: the cluster key pair given, else (--spawn) an
     * ephemeral one for this run; without either, only loopback unless
     * --insecure. */
    static char eph_pub[41], eph_sec[41];
    keys_t keys = {NULL, NULL};
    if (so.curve_key && so.insecure) {
        spsw_cli_error("--insecure and --curve-server-key exclude each other");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (so.curve_key) {
        keys.pub = so.curve_key;
        keys.sec = secret;
    } else if (so.spawn && !so.insecure) {
        if (!spsw_cli_have_curve()) {
            fprintf(stderr, "spsw-server: warning: this libzmq is built without CURVE: the spawned nodes are not "
                            "authenticated (only the session token guards their images)\n");
        } else if (zmq_curve_keypair(eph_pub, eph_sec) != 0) {
            spsw_cli_error("cannot make an ephemeral CURVE key pair: %s", zmq_strerror(zmq_errno()));
            return 1;
        } else {
            keys.pub = eph_pub;
            keys.sec = eph_sec;
        }
    }
    if (!keys.pub && !spsw_cli_ep_local(so.bind)) {
        if (!so.insecure) {
            spsw_cli_insecure_refusal("--bind", so.bind);
            return SPSW_CLI_EXIT_USAGE;
        }
        fprintf(stderr, "spsw-server: warning: --insecure: listening beyond loopback (%s) without CURVE: anyone "
                        "who can reach this port can register as a node or read the images\n", so.bind);
    }
    if (so.serve && spsw_cli_control_check(so.control, keys.pub, so.insecure)) return SPSW_CLI_EXIT_USAGE;
    signal(SIGPIPE, SIG_IGN);
    spsw_control_t *ctl = NULL;

    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_server_t *srv = NULL;
    uint8_t *px = NULL;
    pid_t *pids = NULL;
    int *restarts = NULL;
    spsw_cli_warp_t warp = {NULL, NULL, NULL};
    int status = SPSW_CLI_EXIT_USAGE;
    spsw_camera_t cam;
    spsw_read_info_t vinfo;
    memset(&vinfo, 0, sizeof vinfo);
    const int dist = choose_distribute(&c, &so, &vinfo);
    if (dist < 0) goto out;
    if (dist == SPSW_DISTRIBUTE_PUSH ? spsw_cli_load_scene(&c, &vol, &tf, &cam) < 0
                                     : header_scene(&c, &vinfo, &vol, &tf, &cam) < 0)
        goto out;
    status = 1;

    spsw_server_opts_t o;
    spsw_server_opts_default(&o);
    o.bind = so.bind;
    o.nodes = so.nodes;
    o.volume = dist == SPSW_DISTRIBUTE_PUSH ? vol : NULL;
    o.distribute = dist;
    o.volume_path = c.volume_path;
    o.read_opts = &c.read_opts;
    o.frame_timeout_ms = (int)(so.timeout_s * 1000);
    o.startup_timeout_ms = (int)(so.startup_s * 1000);
    o.log = log_stderr;
    o.log_level = so.verbose ? SPSW_LOG_DEBUG : so.quiet ? SPSW_LOG_WARN : SPSW_LOG_INFO;
    o.curve.server_public = keys.pub;
    o.curve.server_secret = keys.sec;
    char err[512] = "";
    int rc = spsw_server_create(&srv, &o, err, sizeof err);
    if (rc < 0) {
        spsw_cli_error("%s (%s)", err[0] ? err : "cannot create the server", spsw_strerror(rc));
        status = rc == SPSW_EINVAL ? SPSW_CLI_EXIT_USAGE : 1;
        goto out;
    }
    fprintf(stderr, "spsw-server: endpoint %s (%s)\n", spsw_server_endpoint(srv),
            keys.pub == eph_pub ? "CURVE, an ephemeral key pair for the spawned nodes"
            : keys.pub          ? "CURVE, the cluster key pair"
                                : "no CURVE");
    char dir[PATH_MAX];
    self_dir(argv[0], dir, sizeof dir);
    restarts = calloc((size_t)so.nodes, sizeof *restarts);
    if (!restarts) goto out;
    if (so.spawn) {
        pids = calloc((size_t)so.nodes, sizeof *pids);
        if (!pids) goto out;
        for (int i = 0; i < so.nodes; i++) {
            pids[i] = spawn_node(dir, spsw_server_endpoint(srv), c.threads, &so, &keys);
            if (pids[i] < 0) {
                spsw_cli_error("fork: %s", strerror(errno));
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
        spsw_cli_error("start-up failed: %s", spsw_server_errmsg(srv));
        goto out;
    }
    spsw_cli_setup_server(&c, srv, tf);
    spsw_server_set_compositing(srv, (spsw_compositing_t)so.compositing);
    spsw_cli_warp_open(&c, &warp);
    if (warp.fn) spsw_server_set_warp(srv, warp.fn, warp.user);
    if (so.serve) {
        int crc = spsw_cli_control_open("spsw-server", so.control, keys.pub, keys.sec, so.insecure, so.control_file,
                                        &ctl);
        if (crc) {
            status = crc;
            goto out_gl;
        }
        struct sigaction sig;
        memset(&sig, 0, sizeof sig);
        sig.sa_handler = on_signal;
        sigaction(SIGINT, &sig, NULL);
        sigaction(SIGTERM, &sig, NULL);
        if (spsw_cli_camera(&c, vol, c.azimuth, &cam) < 0) goto out_gl;
        heal_t h = {srv, dist == SPSW_DISTRIBUTE_PUSH ? vol : NULL, &so, &keys, dir, c.threads, pids, restarts};
        status = serve(&c, srv, ctl, &tf, cam, &h, so.quiet);
        goto out_gl;
    }
    size_t stride = (size_t)c.width * 4;
    px = malloc(stride * (size_t)c.height);
    if (!px) {
        spsw_cli_error("out of memory");
        goto out_gl;
    }
    for (int f = 0; f < so.frames; f++) {
        if (f > 0 && so.interval_s > 0 && spsw_server_poll(srv, (int)(so.interval_s * 1000)) < 0) {
            spsw_cli_error("%s", spsw_server_errmsg(srv));
            goto out_gl;
        }
        double az = c.azimuth + f * so.rotate;
        if (spsw_cli_camera(&c, vol, az, &cam) < 0) goto out_gl;
        spsw_server_frame_stats_t st;
        rc = spsw_server_render_frame(srv, &cam, c.background, px, stride, &st);
        if (rc < 0) {
            spsw_cli_error("%s", spsw_server_errmsg(srv));
            heal_t h = {srv, dist == SPSW_DISTRIBUTE_PUSH ? vol : NULL, &so, &keys, dir, c.threads, pids, restarts};
            if (!heal(&h, rc)) goto out_gl;
            f--; /* the failed frame again, with every slot filled */
            continue;
        }
        char name[PATH_MAX];
        if (spsw_cli_frame_path(name, sizeof name, c.out, f) < 0) {
            spsw_cli_error("--out %s: the path of frame %d is too long", c.out, f);
            goto out_gl;
        }
        if (f == 0 && spsw_cli_make_parent_dirs(name) != 0) {
            spsw_cli_error("cannot create the directory of %s: %s", name, strerror(errno));
            goto out_gl;
        }
        if (spsw_cli_write_image(name, px, c.width, c.height, stride) < 0) goto out_gl;
        if (so.raw_pattern) {
            char rname[PATH_MAX];
            if (spsw_cli_frame_path(rname, sizeof rname, so.raw_pattern, f) < 0) {
                spsw_cli_error("--raw %s: the path of frame %d is too long", so.raw_pattern, f);
                goto out_gl;
            }
            if (spsw_cli_write_raw(rname, px, c.width, c.height, stride) < 0) goto out_gl;
        }
        fprintf(stderr,
                "spsw-server: frame %d/%d azimuth %.1f: %.1f ms (nodes %.1f, render max %.1f, merge max %.1f, "
                "warp %.1f, %s) base %dx%d -> %s\n",
                f + 1, so.frames, az, st.total_ms, st.nodes_ms, st.render_max_ms, st.merge_max_ms,
                st.warp_ms, spsw_cli_compositing_name(spsw_server_last_compositing(srv)), st.base_width,
                st.base_height, name);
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
out:
    spsw_control_destroy(ctl);
    spsw_cli_warp_close(&warp);
    spsw_server_destroy(srv); /* STOP to the nodes */
    if (pids) reap_children(pids, so.nodes, 3000);
    free(pids);
    free(restarts);
    free(px);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return status;
}
