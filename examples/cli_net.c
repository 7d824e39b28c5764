/* Security helpers of the networked programs (cli_net.h). */
#define _GNU_SOURCE
#include "cli_net.h"

#include <errno.h>
#include <stdio.h>
#include <fcntl.h>
#include <string.h>
#include <unistd.h>
#include <zmq.h>

#include "cli_common.h"

int spsw_cli_ep_local(const char *ep)
{
    if (!ep) return 0;
    if (strncmp(ep, "ipc://", 6) == 0 || strncmp(ep, "inproc://", 9) == 0) return 1;
    if (strncmp(ep, "tcp://", 6) != 0) return 0;
    const char *h = ep + 6;
    const char *semi = strchr(h, ';'); /* "src;dst" of a connect: the destination counts */
    if (semi) h = semi + 1;
    const char *colon = strrchr(h, ':');
    size_t n = colon ? (size_t)(colon - h) : strlen(h);
    if (n >= 4 && strncmp(h, "127.", 4) == 0) {
        for (size_t i = 4; i < n; i++)
            if (!((h[i] >= '0' && h[i] <= '9') || h[i] == '.')) return 0;
        return 1;
    }
    return (n == 5 && strncmp(h, "[::1]", 5) == 0) || (n == 9 && strncmp(h, "localhost", 9) == 0) ||
           (n == 2 && strncmp(h, "lo", 2) == 0);
}

int spsw_cli_have_curve(void) { return zmq_has("curve") != 0; }

void spsw_cli_insecure_refusal(const char *what, const char *ep)
{
    spsw_cli_error("%s %s goes beyond loopback and no CURVE keys are set: anyone who can "
                   "reach it could join the cluster or read its images; give --curve-server-key K and "
                   "--curve-secret-file F (make them with spsw-server --curve-keygen FILE), or pass "
                   "--insecure to run without authentication%s",
                   what, ep, spsw_cli_have_curve() ? "" : " (this libzmq has no CURVE: only --insecure works)");
}

int spsw_cli_keys_pipe(const char pub[41], const char sec[41])
{
    int p[2];
    if (pipe2(p, O_CLOEXEC) != 0) return -1;
    char buf[82];
    memcpy(buf, pub, 40);
    buf[40] = '\n';
    memcpy(buf + 41, sec, 40);
    buf[81] = '\n';
    ssize_t w = write(p[1], buf, sizeof buf);
    int saved = errno;
    memset(buf, 0, sizeof buf);
    close(p[1]);
    if (w != (ssize_t)sizeof buf) {
        close(p[0]);
        errno = w < 0 ? saved : EIO;
        return -1;
    }
    return p[0];
}

int spsw_cli_pass_fd(int fd)
{
    int fl = fcntl(fd, F_GETFD);
    return fl < 0 ? -1 : fcntl(fd, F_SETFD, fl & ~FD_CLOEXEC);
}

static int z85_key(const char *s)
{
    static const char z85[] = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";
    for (int i = 0; i < 40; i++)
        if (!s[i] || !strchr(z85, s[i])) return 0;
    return 1;
}

/* Up to cap - 1 bytes of fd (until its end) into buf, NUL-terminated; closes
 * fd.  Returns the count. */
static size_t read_all(int fd, char *buf, size_t cap)
{
    size_t got = 0;
    for (;;) {
        ssize_t r = read(fd, buf + got, cap - 1 - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += (size_t)r;
        if (got == cap - 1) break;
    }
    close(fd);
    buf[got] = '\0';
    return got;
}

int spsw_cli_keys_from_fd(int fd, char pub[41], char sec[41])
{
    char buf[128];
    if (fd < 0 || fcntl(fd, F_GETFD) < 0) return -1;
    size_t got = read_all(fd, buf, sizeof buf);
    int ok = got == 82 && buf[40] == '\n' && buf[81] == '\n' && z85_key(buf) && z85_key(buf + 41);
    if (ok) {
        memcpy(pub, buf, 40);
        pub[40] = '\0';
        memcpy(sec, buf + 41, 40);
        sec[40] = '\0';
    }
    memset(buf, 0, sizeof buf);
    return ok ? 0 : -1;
}

/* ------------------------------------------------------------ connection files */

int spsw_cli_write_connect_file(const char *path, const char *endpoint, const char *pub, const char *sec)
{
    char tmp[4096];
    if (snprintf(tmp, sizeof tmp, "%s.tmp", path) >= (int)sizeof tmp) return -1;
    unlink(tmp);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600); /* only this user may read the keys */
    if (fd < 0) return -1;
    char buf[4400];
    int n = pub ? snprintf(buf, sizeof buf, "%s\ncurve %s %s\n", endpoint, pub, sec)
                : snprintf(buf, sizeof buf, "%s\n", endpoint);
    int ok = n > 0 && (size_t)n < sizeof buf && write(fd, buf, (size_t)n) == n;
    memset(buf, 0, sizeof buf);
    if (close(fd) != 0) ok = 0;
    if (ok && rename(tmp, path) != 0) ok = 0;
    if (!ok) unlink(tmp);
    return ok ? 0 : -1;
}

int spsw_cli_read_connect_file(const char *path, char *endpoint, size_t eplen, char pub[41], char sec[41])
{
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return -1;
    char buf[4400];
    read_all(fd, buf, sizeof buf);
    int rc = -1;
    char *nl = strchr(buf, '\n');
    if (nl && (size_t)(nl - buf) < eplen && nl > buf) {
        memcpy(endpoint, buf, (size_t)(nl - buf));
        endpoint[nl - buf] = '\0';
        const char *rest = nl + 1;
        pub[0] = sec[0] = '\0';
        if (*rest == '\0') {
            rc = 0; /* no keys: a server run with --insecure (or without CURVE) */
        } else if (!strncmp(rest, "curve ", 6) && strlen(rest) == 6 + 40 + 1 + 40 + 1 && rest[46] == ' ' &&
                   rest[87] == '\n' && z85_key(rest + 6) && z85_key(rest + 47)) {
            memcpy(pub, rest + 6, 40);
            pub[40] = '\0';
            memcpy(sec, rest + 47, 40);
            sec[40] = '\0';
            rc = 0;
        }
    }
    memset(buf, 0, sizeof buf);
    return rc;
}

/* ------------------------------------------------------------ settings */
/* The settings of spsw_cli_setup_renderer through the server's setters:
 * alike in shape, but two APIs. */
void spsw_cli_setup_server(const spsw_cli_t *c, spsw_server_t *s, const spsw_tf_t *tf)
{
    spsw_shading_t sh;
    spsw_cli_shading(c, &sh);
    spsw_server_set_tf(s, tf);
    spsw_server_set_shading(s, &sh);
    spsw_server_set_ert(s, c->ert);
    spsw_server_set_mode(s, c->mode);
    spsw_server_set_method(s, c->method, c->step);
    spsw_server_set_supersample(s, c->supersample);
    spsw_server_set_crop(s, c->has_crop ? &c->crop : NULL);
    spsw_server_set_clip_planes(s, (const double(*)[4])c->clip, c->nclip);
}

/* ------------------------------------------------------------ control channel */
int spsw_cli_control_check(const char *ep, const char *pub, int insecure)
{
    if (pub || insecure || spsw_cli_ep_local(ep)) return 0;
    spsw_cli_error("--control %s is reachable from other machines: it needs CURVE keys (a secure run), "
                   "or --insecure to let anyone who reaches it drive the renderer and read the images",
                   ep);
    return SPSW_CLI_EXIT_USAGE;
}

int spsw_cli_control_open(const char *prog, const char *ep, const char *pub, const char *sec, int insecure,
                          const char *file, spsw_control_t **out)
{
    *out = NULL;
    if (spsw_cli_control_check(ep, pub, insecure)) return SPSW_CLI_EXIT_USAGE;
    if (!pub && !spsw_cli_ep_local(ep))
        fprintf(stderr, "%s: warning: --insecure: the control channel listens beyond loopback (%s) without "
                        "CURVE: anyone who can reach it can set the camera and read the images\n", prog, ep);
    spsw_control_opts_t o;
    spsw_control_opts_default(&o);
    o.bind = ep;
    o.curve.server_public = pub;
    o.curve.server_secret = sec;
    char err[512] = "";
    int rc = spsw_control_create(out, &o, err, sizeof err);
    if (rc) {
        spsw_cli_error("%s", err[0] ? err : spsw_strerror(rc));
        return 1;
    }
    printf("control %s\n", spsw_control_endpoint(*out));
    fflush(stdout);
    if (file && spsw_cli_write_connect_file(file, spsw_control_endpoint(*out), pub, pub ? sec : NULL) != 0) {
        spsw_cli_error("cannot write %s: %s", file, strerror(errno));
        spsw_control_destroy(*out);
        *out = NULL;
        return 1;
    }
    fprintf(stderr, "%s: control channel on %s (%s)\n", prog, spsw_control_endpoint(*out),
            pub ? "CURVE: a viewer needs the keys of --control-file" : "no CURVE");
    return 0;
}

int spsw_cli_control_tf(const spsw_control_request_t *r, const float *table, double lo, double hi, spsw_tf_t **out)
{
    *out = NULL;
    if (!(r->flags & SPSW_CONTROL_TF_PROGRAM_RANGE)) {
        lo = r->tf_vmin;
        hi = r->tf_vmax;
    }
    if (!(hi > lo)) hi = lo + 1e-6;
    int rc = spsw_tf_create(out, r->tf_entries, lo, hi, NULL);
    if (rc == 0) rc = spsw_tf_set_table(*out, table, r->tf_entries);
    if (rc) {
        spsw_tf_destroy(*out);
        *out = NULL;
    }
    return rc;
}

/* ------------------------------------------------------------ compositing */
int spsw_cli_parse_compositing(const char *v, int *out)
{
    if (!strcmp(v, "tree")) *out = SPSW_COMPOSITING_TREE;
    else if (!strcmp(v, "swap")) *out = SPSW_COMPOSITING_SWAP;
    else if (!strcmp(v, "auto")) *out = SPSW_COMPOSITING_AUTO;
    else return -1;
    return 0;
}

const char *spsw_cli_compositing_name(int c)
{
    return c == SPSW_COMPOSITING_SWAP ? "swap" : c == SPSW_COMPOSITING_AUTO ? "auto" : "tree";
}
