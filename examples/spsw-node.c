/* spsw-node: a render node of the spsw server (spsw_net.h).
 *
 *   spsw-node --connect tcp://HOST:PORT [--listen ENDPOINT] [--threads N]
 *             [--server-timeout SEC] [--quiet | --verbose]   (--help lists all)
 *
 * Registers with the server, receives its box, renders and merges frames
 * until the server says STOP (exit 0) or is gone (exit 1). */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli_common.h"
#include "cli_net.h"
#include "spsw_net.h"

static void log_stderr(void *user, spsw_log_level_t level, const char *line)
{
    (void)user;
    fprintf(stderr, "spsw-node[%ld]: %s%s\n", (long)getpid(), level == SPSW_LOG_ERROR ? "error: " : "",
            line);
}

static int online_cpus(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : (n > SPSW_CLI_MAX_THREADS ? SPSW_CLI_MAX_THREADS : (int)n);
}

enum { N_CONNECT = 1, N_LISTEN, N_THREADS, N_SERVER_TIMEOUT, N_CURVE_KEY, N_CURVE_SECRET, N_CURVE_FD, N_INSECURE,
       N_QUIET, N_VERBOSE };

static const spsw_cli_opt_t node_opts[] = {
    SPSW_CLI_HEADING("Node:"),
    {"connect", "EP", N_CONNECT, "the server's endpoint (required)"},
    {"listen", "EP", N_LISTEN, "where peers reach this node (default tcp://127.0.0.1:*)"},
    {"threads", "N", N_THREADS, "renderer threads, 0 = every processor (default 0)"},
    {"server-timeout", "SEC", N_SERVER_TIMEOUT,
     "the server counts as gone after SEC seconds of silence (default 10;\n0 = never)"},
    {"curve-server-key", "K", N_CURVE_KEY, "the server key pair's public key (Z85), enables CURVE"},
    {"curve-secret-file", "F", N_CURVE_SECRET, "file with the server key pair's secret key (Z85)"},
    {"curve-fd", "N", N_CURVE_FD,
     "read the key pair (two Z85 lines) from the inherited file descriptor N\n"
     "and close it (how spsw-server --spawn hands its nodes their keys)"},
    {"insecure", NULL, N_INSECURE,
     "allow --connect/--listen beyond loopback without CURVE (no\n"
     "authentication: anyone who reaches the ports can read the images)"},
    {"quiet", NULL, N_QUIET, "warnings and errors only"},
    {"verbose", NULL, N_VERBOSE, "debug messages"},
    SPSW_CLI_END};

typedef struct nargs {
    spsw_node_opts_t *o;
    int insecure, curve_fd;
    int key_file; /* --curve-server-key or --curve-secret-file given */
} nargs_t;

static int handle_node_opt(void *user, int id, const char *v)
{
    static char secret[41];
    nargs_t *a = user;
    spsw_node_opts_t *o = a->o;
    double s;
    switch (id) {
    case N_CONNECT: o->connect = v; return 0;
    case N_LISTEN: o->listen = v; return 0;
    case N_THREADS:
        if (spsw_cli_parse_int(v, 0, SPSW_CLI_MAX_THREADS, &o->threads)) return -1;
        if (o->threads == 0) o->threads = online_cpus();
        return 0;
    case N_SERVER_TIMEOUT:
        if (spsw_cli_parse_double(v, &s) || s < 0 || s > 1e6) return -1;
        o->server_timeout_ms = s > 0 ? (int)(s * 1000) : -1;
        return 0;
    case N_CURVE_KEY: o->curve.server_public = v; a->key_file = 1; return 0;
    case N_CURVE_FD: return spsw_cli_parse_int(v, 3, 65535, &a->curve_fd);
    case N_INSECURE: a->insecure = 1; return 0;
    case N_CURVE_SECRET:
        a->key_file = 1;
        if (spsw_cli_read_key(v, secret) != 0) {
            spsw_cli_error("cannot read a 40-character Z85 key from %s", v);
            return -2;
        }
        o->curve.server_secret = secret;
        return 0;
    case N_QUIET: o->log_level = SPSW_LOG_WARN; return 0;
    case N_VERBOSE: o->log_level = SPSW_LOG_DEBUG; return 0;
    }
    return -1;
}

int main(int argc, char **argv)
{
    spsw_node_opts_t o;
    spsw_node_opts_default(&o);
    o.threads = online_cpus();
    o.log = log_stderr;
    nargs_t na = {&o, 0, -1, 0};
    const spsw_cli_group_t groups[] = {{node_opts, handle_node_opt, &na}};
    const spsw_cli_prog_t prog = {
        "spsw-node", "--connect tcp://HOST:PORT [options]",
        "A render node of spsw-server: registers with the server, receives its box, renders and\n"
        "merges frames until the server says STOP.",
        "Exit status: 0 the server said STOP, 2 bad arguments, 1 the server is gone or another failure.",
        groups, 1};
    int pr = spsw_cli_parse(&prog, argc, argv);
    if (pr) return pr == SPSW_CLI_DONE ? 0 : pr;
    if (!o.connect) {
        spsw_cli_error("--connect EP is required (see --help)");
        return SPSW_CLI_EXIT_USAGE;
    }
    static char fd_pub[41], fd_sec[41];
    if (na.curve_fd >= 0) {
        if (na.key_file) {
            spsw_cli_error("--curve-fd and --curve-server-key/--curve-secret-file exclude each other");
            return SPSW_CLI_EXIT_USAGE;
        }
        if (spsw_cli_keys_from_fd(na.curve_fd, fd_pub, fd_sec) != 0) {
            spsw_cli_error("--curve-fd %d: no key pair (two 40-character Z85 lines) on that file descriptor",
                           na.curve_fd);
            return SPSW_CLI_EXIT_USAGE;
        }
        o.curve.server_public = fd_pub;
        o.curve.server_secret = fd_sec;
    }
    if ((o.curve.server_public == NULL) != (o.curve.server_secret == NULL)) {
        spsw_cli_error("CURVE needs both --curve-server-key and --curve-secret-file");
        return SPSW_CLI_EXIT_USAGE;
    }
    if (!o.curve.server_public) {
        const char *lep = o.listen ? o.listen : "tcp://127.0.0.1:*";
        const char *what = !spsw_cli_ep_local(o.connect) ? "--connect" : !spsw_cli_ep_local(lep) ? "--listen" : NULL;
        if (what && !na.insecure) {
            spsw_cli_insecure_refusal(what, what[2] == 'c' ? o.connect : lep);
            return SPSW_CLI_EXIT_USAGE;
        }
        if (what)
            fprintf(stderr, "spsw-node: warning: --insecure: no CURVE beyond loopback (%s %s): anyone who reaches "
                            "this node or its server can read the images\n", what, what[2] == 'c' ? o.connect : lep);
    }
    signal(SIGPIPE, SIG_IGN);
    spsw_node_t *n;
    char err[512];
    int rc = spsw_node_create(&n, &o, err, sizeof err);
    if (rc) {
        spsw_cli_error("%s (%s)", err, spsw_strerror(rc));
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
