/* insitu-decomp CASE: declare an in-situ decomposition to a real server
 * (loopback) and report whether it is accepted.
 *
 * Cases: good (3 uneven blocks), gap, overlap, thin-low (a halo without
 * the voxel below the box), thin-high (one voxel above instead of two),
 * pinwheel (a tiling that is no kd tree), periodic (halos reaching out of
 * the domain, as a periodic simulation has: accepted).
 * Prints one line per rank ("rank R: box ... endpoint EP"), then
 * "server: <message>" and "rank R: <message>" for each refused rank.
 * Exit 0 refused, 3 accepted, 1 something else went wrong. */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "spsw_net.h"

typedef struct decl {
    int lo[3], hi[3];
    int hlo[3], hhi[3];
} decl_t;

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

/* The simulation's side while the server starts and renders: step all ranks. */
typedef struct stepper {
    spsw_insitu_t **in;
    int n;
    volatile int stop;
    int rendered, err;
} stepper_t;

static void *step_ranks(void *arg)
{
    stepper_t *t = arg;
    struct timespec ts = {0, 2000000};
    for (uint64_t st = 1; !t->stop; st++) {
        for (int r = 0; r < t->n; r++) {
            int rc = spsw_insitu_step(t->in[r], st, NULL);
            if (rc == SPSW_INSITU_RENDERED) t->rendered++;
            if (rc < 0) t->err = rc;
        }
        nanosleep(&ts, NULL);
    }
    return NULL;
}

#define B(x0, x1, y0, y1, z0, z1, h0, h1) {{x0, y0, z0}, {x1, y1, z1}, {h0, h0, h0}, {h1, h1, h1}}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: insitu-decomp good|gap|overlap|thin-low|thin-high|pinwheel|periodic\n");
        return 1;
    }
    const char *c = argv[1];
    int domain[3] = {20, 16, 12};
    decl_t d[8];
    int n = 0;
    if (!strcmp(c, "good")) {
        decl_t t[] = {B(0, 7, 0, 16, 0, 12, 1, 2), B(7, 20, 0, 9, 0, 12, 1, 2), B(7, 20, 9, 16, 0, 12, 1, 2)};
        n = 3;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "periodic")) {
        decl_t t[] = {B(0, 10, 0, 16, 0, 12, 2, 2), B(10, 20, 0, 16, 0, 12, 2, 2)};
        n = 2;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "gap")) {
        decl_t t[] = {B(0, 9, 0, 16, 0, 12, 1, 2), B(10, 20, 0, 16, 0, 12, 1, 2)};
        n = 2;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "overlap")) {
        decl_t t[] = {B(0, 8, 0, 16, 0, 12, 1, 2), B(8, 20, 0, 8, 0, 12, 1, 2), B(6, 20, 8, 16, 0, 12, 1, 2)};
        n = 3;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "thin-low") || !strcmp(c, "thin-high")) {
        decl_t t[] = {B(0, 10, 0, 16, 0, 12, 1, 2), B(10, 20, 0, 16, 0, 12, 1, 2)};
        if (!strcmp(c, "thin-low")) t[1].hlo[0] = 0; /* the second rank lacks x = 9 */
        else t[0].hhi[0] = 1;                       /* the first rank lacks x = 11 */
        n = 2;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "pinwheel")) {
        domain[0] = domain[1] = 12;
        domain[2] = 4;
        decl_t t[] = {B(0, 8, 0, 4, 0, 4, 1, 2), B(8, 12, 0, 8, 0, 4, 1, 2), B(4, 12, 8, 12, 0, 4, 1, 2),
                      B(0, 4, 4, 12, 0, 4, 1, 2), B(4, 8, 4, 8, 0, 4, 1, 2)};
        n = 5;
        memcpy(d, t, sizeof t);
    } else {
        fprintf(stderr, "unknown case %s\n", c);
        return 1;
    }
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.nodes = n;
    so.volume = NULL;
    so.startup_timeout_ms = 10000;
    spsw_server_t *s = NULL;
    char err[512];
    int rc = spsw_server_create(&s, &so, err, sizeof err);
    if (!rc) rc = spsw_server_insitu_enable(s, 0);
    if (rc) {
        fprintf(stderr, "server: %s\n", err);
        return 1;
    }
    spsw_insitu_t *in[8] = {0};
    float *arr[8] = {0};
    int status = 1;
    for (int r = 0; r < n; r++) {
        size_t cells = 1;
        for (int k = 0; k < 3; k++) cells *= (size_t)(d[r].hi[k] - d[r].lo[k] + d[r].hlo[k] + d[r].hhi[k]);
        arr[r] = calloc(cells, sizeof(float));
        spsw_insitu_opts_t o;
        spsw_insitu_opts_default(&o);
        o.node.connect = spsw_server_endpoint(s);
        o.node.server_timeout_ms = 10000;
        spsw_insitu_block_t b;
        memset(&b, 0, sizeof b);
        b.data = arr[r];
        b.dtype = SPSW_F32;
        for (int k = 0; k < 3; k++) {
            b.owned_lo[k] = d[r].lo[k];
            b.owned_hi[k] = d[r].hi[k];
            b.halo_lo[k] = d[r].hlo[k];
            b.halo_hi[k] = d[r].hhi[k];
            b.domain[k] = domain[k];
        }
        rc = arr[r] ? spsw_insitu_create(&in[r], &o, &b, err, sizeof err) : SPSW_ENOMEM;
        if (rc) {
            fprintf(stderr, "rank %d: %s\n", r, err);
            goto out;
        }
        printf("rank %d: box [%d,%d)x[%d,%d)x[%d,%d) endpoint %s\n", r, d[r].lo[0], d[r].hi[0], d[r].lo[1],
               d[r].hi[1], d[r].lo[2], d[r].hi[2], spsw_node_endpoint(spsw_insitu_node(in[r])));
    }
    stepper_t t = {in, n, 0, 0, 0};
    pthread_t th;
    int good = !strcmp(c, "good") || !strcmp(c, "periodic");
    if (good && pthread_create(&th, NULL, step_ranks, &t) != 0) goto out;
    rc = spsw_server_start(s);
    if (rc == 0) {
        /* one frame through the tree built from the declared boxes */
        spsw_tf_t *tf = NULL;
        spsw_tf_create_default(&tf, 0, 1, NULL);
        spsw_server_set_tf(s, tf);
        spsw_tf_destroy(tf);
        spsw_camera_t cam;
        double sp[3] = {1, 1, 1};
        spsw_camera_orbit(&cam, domain, sp, 30, 20, 0, 0, 64, 64);
        uint8_t px[64 * 64 * 4];
        spsw_server_step_info_t info;
        int fr = 2;
        for (int tries = 0; tries < 10 && fr == 2; tries++) /* 2: skipped (a loaded machine), again */
            fr = spsw_server_render_step(s, &cam, NULL, px, 64 * 4, 0, &info, NULL);
        printf("accepted; frame: %s, step %llu\n", fr == 0 ? "rendered" : spsw_server_errmsg(s),
               (unsigned long long)info.step);
        status = fr == 0 ? 3 : 1;
    }
    if (good) {
        t.stop = 1;
        pthread_join(th, NULL);
        if (t.err) printf("a rank failed: %s\n", spsw_errname(t.err));
    }
    if (rc == 0) goto out;
    printf("server: %s (%s)\n", spsw_server_errmsg(s), spsw_errname(rc));
    status = rc == SPSW_EDECOMP ? 0 : 1;
    /* every rank hears why (an ERROR at registration) */
    for (int r = 0; r < n; r++) {
        double end = now_ms() + 3000;
        int pr = 0;
        while (pr == 0 && now_ms() < end) pr = spsw_insitu_poll(in[r], 50);
        printf("rank %d: %s\n", r, pr < 0 ? spsw_node_errmsg(spsw_insitu_node(in[r])) : "(no refusal received)");
        if (pr >= 0) status = 1;
    }
out:
    fflush(stdout);
    for (int r = 0; r < n; r++) {
        spsw_insitu_destroy(in[r]);
        free(arr[r]);
    }
    spsw_server_destroy(s);
    return status;
}
