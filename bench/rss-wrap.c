/*
 * spsw-bench-rsswrap: stands in for spsw-node next to a copy of spsw-server
 * in the benchmark's work directory, so that `spsw-server --spawn` starts
 * it.  It runs the real node ($SPSW_BENCH_NODE) with the same arguments as
 * its child, waits for it and writes the child's peak resident set size
 * (wait4's ru_maxrss, the kernel's high-water mark, in KiB -- what
 * /proc/PID/status calls VmHWM) to $SPSW_BENCH_RSS_DIR/node-<pid>.txt.
 * SIGTERM/SIGINT/SIGHUP are passed on to the node.  Exit status: the node's.
 *
 *   spsw-bench-rsswrap --out FILE PROGRAM [ARGS...]
 * does the same for any program (the benchmark's spsw-server), writing
 * "PID KIB STATUS" to FILE; the environment is passed on unchanged.
 */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

static volatile sig_atomic_t child_pid = 0;

static void forward(int sig)
{
    if (child_pid > 0) kill((pid_t)child_pid, sig);
}

int main(int argc, char **argv)
{
    const char *node = getenv("SPSW_BENCH_NODE"), *dir = getenv("SPSW_BENCH_RSS_DIR"), *out = NULL;
    if (argc >= 4 && !strcmp(argv[1], "--out")) {
        out = argv[2];
        node = argv[3];
        argv += 3;
    } else if (!node || !dir) {
        fprintf(stderr, "spsw-bench-rsswrap: SPSW_BENCH_NODE and SPSW_BENCH_RSS_DIR must be set\n");
        return 127;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = forward;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
    pid_t pid = fork();
    if (pid < 0) {
        perror("spsw-bench-rsswrap: fork");
        return 127;
    }
    if (pid == 0) {
        argv[0] = (char *)node;
        execv(node, argv);
        fprintf(stderr, "spsw-bench-rsswrap: cannot run %s: %s\n", node, strerror(errno));
        _exit(127);
    }
    child_pid = pid;
    int status = 0;
    struct rusage ru;
    pid_t w;
    do {
        w = wait4(pid, &status, 0, &ru);
    } while (w < 0 && errno == EINTR);
    if (w < 0) return 127;
    char path[4096];
    if (out) snprintf(path, sizeof path, "%s", out);
    else snprintf(path, sizeof path, "%s/node-%ld.txt", dir, (long)pid);
    FILE *f = fopen(path, "w");
    if (f) {
        fprintf(f, "%ld %ld %d\n", (long)pid, (long)ru.ru_maxrss,
                WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status));
        fclose(f);
    }
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return 128 + WTERMSIG(status);
}
