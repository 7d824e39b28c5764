/* spsw-node: a render node of the spsw server (spsw_net.h).
 *
 *   spsw-node --connect tcp://HOST:PORT [--listen ENDPOINT] [--threads N]
 *             [--server-timeout SEC] [--quiet | --verbose]
 *
 * Registers with the server, receives its box, renders and merges frames
 * until the server says STOP (exit 0) or is gone (exit 1). */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli_common.h"
#include "spsw_net.h"

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-node[%ld]: %s%s\n", (long)getpid(), level == SPSW_LOG_ERROR ? "error: " : "",
            line);
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: spsw-node --connect tcp://HOST:PORT [options]\n"
            "  --connect EP        the server's endpoint (required)\n"
            "  --listen EP         where peers reach this node (default tcp://127.0.0.1:*)\n"
            "  --threads N         renderer threads, 0 = every processor (default 0)\n"
            "  --server-timeout S  the server counts as gone after S seconds of silence (default 10)\n"
            "  --curve-server-key K  the server key pair's public key (Z85), enables CURVE\n"
            "  --curve-secret-file F file with the server key pair's secret key (Z85)\n"
            "  --quiet | --verbose\n");
}


static int online_cpus(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (n > 256 ? 256 : (int)n);
}

int main(int argc, char **argv)
{
    spsw_node_opts_t o;
    spsw_node_opts_default(&o);
    o.threads = online_cpus();
    o.log = log_stderr;
    static char secret[41];
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--quiet")) {
            o.log_level = SPSW_LOG_WARN;
        } else if (!strcmp(a, "--verbose")) {
            o.log_level = SPSW_LOG_DEBUG;
        } else if (v && !strcmp(a, "--connect")) {
            o.connect = v;
            i++;
        } else if (v && !strcmp(a, "--listen")) {
            o.listen = v;
            i++;
        } else if (v && !strcmp(a, "--threads")) {
            o.threads = atoi(v);
            if (o.threads == 0) o.threads = online_cpus();
            i++;
            if (o.threads < 1 || o.threads > 256) {
                fprintf(stderr, "spsw-node: --threads must be 0..256\n");
                return 2;
            }
        } else if (v && !strcmp(a, "--server-timeout")) {
            double s = atof(v);
            o.server_timeout_ms = s > 0 ? (int)(s * 1000) : -1;
            i++;
        } else if (v && !strcmp(a, "--curve-server-key")) {
            o.curve.server_public = v;
            i++;
        } else if (v && !strcmp(a, "--curve-secret-file")) {
            if (spsw_cli_read_key(v, secret) != 0) {
                fprintf(stderr, "spsw-node: cannot read a 40-character Z85 key from %s\n", v);
                return 2;
            }
            o.curve.server_secret = secret;
            i++;
        } else {
            fprintf(stderr, "spsw-node: unknown or incomplete option '%s'\n", a);
            usage(stderr);
            return 2;
        }
    }
    if (!o.connect) {
        fprintf(stderr, "spsw-node: --connect is required\n");
        usage(stderr);
        return 2;
    }
    if ((o.curve.server_public == NULL) != (o.curve.server_secret == NULL)) {
        fprintf(stderr, "spsw-node: CURVE needs both --curve-server-key and --curve-secret-file\n");
        return 2;
    }
    signal(SIGPIPE, SIG_IGN);
    spsw_node_t *n;
    char err[512];
    int rc = spsw_node_create(&n, &o, err, sizeof err);
    if (rc) {
        fprintf(stderr, "spsw-node: %s (%s)\n", err, spsw_strerror(rc));
        return 1;
    }
    rc = spsw_node_run(n);
    spsw_net_stats_t st;
    spsw_node_get_stats(n, &st);
    if (rc) fprintf(stderr, "spsw-node[%ld]: exiting: %s\n", (long)getpid(), spsw_node_errmsg(n));
    else if (o.log_level >= SPSW_LOG_INFO)
        fprintf(stderr, "spsw-node[%ld]: done (%llu messages in, %llu dropped)\n", (long)getpid(),
                (unsigned long long)st.msgs_in, (unsigned long long)st.dropped);
    spsw_node_destroy(n);
    return rc ? 1 : 0;
}
