/* Replays files through a fuzz target without libFuzzer (make test):
 *   replay NAME PATH...   each PATH a file or a directory of files
 * Prints "fuzz-NAME: N passed, 0 failed" (counted by scripts/test-summary.sh);
 * an oracle failure aborts in the target, after the file's name is printed. */
#include <dirent.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static long count;
static const char *current;

static void on_alarm(int sig)
{
    (void)sig;
    static const char msg[] = "replay: timeout (a hang) on ";
    (void)!write(2, msg, sizeof msg - 1);
    if (current) (void)!write(2, current, strlen(current));
    (void)!write(2, "\n", 1);
    _exit(2);
}

static int run_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "replay: cannot open %s\n", path);
        return -1;
    }
    uint8_t *buf = NULL;
    size_t n = 0, cap = 0;
    for (;;) {
        if (n == cap) {
            cap = cap ? 2 * cap : 4096;
            uint8_t *nb = realloc(buf, cap);
            if (!nb) abort();
            buf = nb;
        }
        size_t k = fread(buf + n, 1, cap - n, f);
        n += k;
        if (k == 0) break;
    }
    fclose(f);
    current = path;
    alarm(10);
    /* a copy of exactly n bytes, as libFuzzer passes it (ASan sees over-reads) */
    uint8_t *exact = malloc(n ? n : 1);
    if (!exact) abort();
    memcpy(exact, buf, n);
    free(buf);
    LLVMFuzzerTestOneInput(exact, n);
    free(exact);
    alarm(0);
    count++;
    return 0;
}

static int cmp(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

static int run_path(const char *path)
{
    struct stat st;
    if (stat(path, &st) != 0) return 0; /* an absent reproducer folder: nothing to replay */
    if (!S_ISDIR(st.st_mode)) return run_file(path);
    DIR *d = opendir(path);
    if (!d) return -1;
    char **names = NULL;
    size_t nn = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        names = realloc(names, (nn + 1) * sizeof *names);
        if (!names) abort();
        size_t l = strlen(path) + strlen(e->d_name) + 2;
        names[nn] = malloc(l);
        snprintf(names[nn++], l, "%s/%s", path, e->d_name);
    }
    closedir(d);
    qsort(names, nn, sizeof *names, cmp);
    int rc = 0;
    for (size_t i = 0; i < nn; i++) {
        if (run_file(names[i]) < 0) rc = -1;
        free(names[i]);
    }
    free(names);
    return rc;
}

int main(int argc, char **argv)
{
    signal(SIGALRM, on_alarm);
    int bad = 0;
    const char *name;
    if (argc >= 2) {
        name = argv[1];
        for (int i = 2; i < argc; i++)
            if (run_path(argv[i]) < 0) bad++;
    } else {
#ifdef FUZZ_REPLAY_DIRS
        /* no arguments: the target's corpus and reproducers, built in */
        name = FUZZ_REPLAY_NAME;
        char dirs[] = FUZZ_REPLAY_DIRS;
        for (char *s = strtok(dirs, ":"); s; s = strtok(NULL, ":"))
            if (run_path(s) < 0) bad++;
#else
        fprintf(stderr, "usage: %s NAME PATH...\n", argv[0]);
        return 2;
#endif
    }
    printf("fuzz-%s: %ld passed, %d failed\n", name, count, bad);
    return bad ? 1 : 0;
}
