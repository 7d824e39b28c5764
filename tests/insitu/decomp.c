/* insitu-decomp CASE: declare an in-situ decomposition to a real server
 * (loopback) and report whether it is accepted.
 *
 * Cases: good (3 uneven blocks), gap, overlap, thin-low (a halo without
 * the voxel below the box), thin-high (one voxel above instead of two),
 * pinwheel (a tiling that is no kd tree), periodic (halos reaching out of
 * the domain, as a periodic simulation has: accepted).  Halos thinner than
 * the ghost range are accepted on a server with step scheduling (the ranks
 * exchange the missing layers): thin-low, thin-high, halo0 (4 uneven
 * blocks without any halo), halo1 (4 blocks with 1 layer each side);
 * thin-plain is thin-high on a server without spsw_server_insitu_enable:
 * refused ("halo too thin").  skew is thin-low with ranks that never reach the
 * same step (rank r steps 2k + r): every frame must be skipped (its halo
 * slabs are of another step), never rendered: exit 4.
 * Rank r registers with user rank 10 + r (its "MPI rank"), which every
 * message naming it must show.
 * Prints one line per rank ("rank R: box ... endpoint EP"), then
 * "server: <message>" and "rank R: <message>" for each refused rank.
 * The ranks hold a procedural field (two soft blobs, halos included, wrapped
 * periodically outside the domain); an accepted decomposition's frame must
 * equal spsw_render_image of the whole field (early ray termination off, so
 * the partition does not matter) within 1 level and must not be blank:
 * "image: max diff D, P% covered".
 * Exit 0 refused, 3 accepted, 1 something else went wrong. */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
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

/* The simulation's side while the server starts and renders: each rank
 * steps in its own thread, as ranks of a simulation do in their own
 * processes (a rank that renders waits for its neighbours' halo slabs of
 * the same step, which they send from their own step call). */
typedef struct stepper {
    spsw_insitu_t *in;
    volatile int *stop;
    int rendered, err;
    int skew; /* steps 2k + skew instead of k */
} stepper_t;

static void *step_rank(void *arg)
{
    stepper_t *t = arg;
    struct timespec ts = {0, 2000000};
    for (uint64_t st = 1; !*t->stop; st++) {
        int rc = spsw_insitu_step(t->in, t->skew >= 0 ? 2 * st + (uint64_t)t->skew : st, NULL);
        if (rc == SPSW_INSITU_RENDERED) t->rendered++;
        if (rc < 0) t->err = rc;
        nanosleep(&ts, NULL);
    }
    return NULL;
}

static double field(int x, int y, int z, const int dom[3])
{
    x = (x + dom[0]) % dom[0];
    y = (y + dom[1]) % dom[1];
    z = (z + dom[2]) % dom[2];
    double a = ((x - 8.0) * (x - 8.0) + (y - 7.0) * (y - 7.0) + (z - 5.0) * (z - 5.0)) / 20.0;
    double b = ((x - 15.0) * (x - 15.0) + (y - 10.0) * (y - 10.0) + (z - 7.0) * (z - 7.0)) / 8.0;
    double v = exp(-a) + 0.5 * exp(-b);
    return v > 1.0 ? 1.0 : v;
}

/* The frame rendered in one process from the whole field. */
static int reference(const int dom[3], const spsw_camera_t *cam, const float bg[4], uint8_t *px)
{
    size_t cells = (size_t)dom[0] * dom[1] * dom[2];
    float *all = malloc(cells * sizeof(float));
    if (!all) return -1;
    for (int z = 0; z < dom[2]; z++)
        for (int y = 0; y < dom[1]; y++)
            for (int x = 0; x < dom[0]; x++) all[((size_t)z * dom[1] + y) * dom[0] + x] = (float)field(x, y, z, dom);
    spsw_volume_desc_t vd;
    memset(&vd, 0, sizeof vd);
    vd.dtype = SPSW_F32;
    for (int k = 0; k < 3; k++) vd.dims[k] = dom[k];
    vd.data = all;
    spsw_volume_t *v = NULL;
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    int rc = spsw_volume_create(&v, &vd, NULL);
    if (!rc) rc = spsw_tf_create_default(&tf, 0, 1, NULL);
    if (!rc) rc = spsw_renderer_create(&r, NULL);
    if (!rc) rc = spsw_renderer_set_tf(r, tf);
    if (!rc) rc = spsw_renderer_set_ert(r, 1.0f);
    spsw_render_opts_t o;
    spsw_render_opts_default(&o);
    memcpy(o.background, bg, sizeof o.background);
    if (!rc) rc = spsw_render_image(r, v, cam, &o, px, (size_t)cam->width * 4, NULL);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
    free(all);
    return rc;
}

#define B(x0, x1, y0, y1, z0, z1, h0, h1) {{x0, y0, z0}, {x1, y1, z1}, {h0, h0, h0}, {h1, h1, h1}}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: insitu-decomp good|gap|overlap|thin-low|thin-high|thin-plain|pinwheel|periodic|"
                        "halo0|halo1\n");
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
    } else if (!strcmp(c, "halo0") || !strcmp(c, "halo1")) {
        const int h = c[4] - '0';
        decl_t t[] = {B(0, 7, 0, 16, 0, 12, h, h), B(7, 20, 0, 5, 0, 12, h, h), B(7, 20, 5, 16, 0, 7, h, h),
                      B(7, 20, 5, 16, 7, 12, h, h)};
        n = 4;
        memcpy(d, t, sizeof t);
    } else if (!strcmp(c, "thin-low") || !strcmp(c, "thin-high") || !strcmp(c, "thin-plain") ||
               !strcmp(c, "skew")) {
        decl_t t[] = {B(0, 10, 0, 16, 0, 12, 1, 2), B(10, 20, 0, 16, 0, 12, 1, 2)};
        if (!strcmp(c, "thin-low") || !strcmp(c, "skew")) t[1].hlo[0] = 0; /* the second rank lacks x = 9 */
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
    if (!rc && strcmp(c, "thin-plain") != 0) rc = spsw_server_insitu_enable(s, 0);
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
        if (arr[r]) {
            int nx = d[r].hi[0] - d[r].lo[0] + d[r].hlo[0] + d[r].hhi[0];
            int ny = d[r].hi[1] - d[r].lo[1] + d[r].hlo[1] + d[r].hhi[1];
            int nz = d[r].hi[2] - d[r].lo[2] + d[r].hlo[2] + d[r].hhi[2];
            for (int z = 0; z < nz; z++)
                for (int y = 0; y < ny; y++)
                    for (int x = 0; x < nx; x++)
                        arr[r][((size_t)z * ny + y) * nx + x] =
                            (float)field(d[r].lo[0] - d[r].hlo[0] + x, d[r].lo[1] - d[r].hlo[1] + y,
                                         d[r].lo[2] - d[r].hlo[2] + z, domain);
        }
        spsw_insitu_opts_t o;
        spsw_insitu_opts_default(&o);
        o.node.connect = spsw_server_endpoint(s);
        o.node.server_timeout_ms = 10000;
        o.node.user_rank = 10 + r; /* the simulation's own rank numbers: not the server's node indices */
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
    volatile int stop = 0;
    stepper_t t[8];
    pthread_t th[8];
    int good = !strcmp(c, "good") || !strcmp(c, "periodic") || !strcmp(c, "thin-low") || !strcmp(c, "thin-high") ||
               !strcmp(c, "halo0") || !strcmp(c, "halo1") || !strcmp(c, "skew");
    const int skew = !strcmp(c, "skew");
    int started = 0;
    for (int r = 0; good && r < n; r++) {
        t[r] = (stepper_t){in[r], &stop, 0, 0, skew ? r : -1};
        if (pthread_create(&th[r], NULL, step_rank, &t[r]) != 0) break;
        started++;
    }
    rc = spsw_server_start(s);
    if (rc == 0) {
        /* one frame through the tree built from the declared boxes */
        spsw_tf_t *tf = NULL;
        spsw_tf_create_default(&tf, 0, 1, NULL);
        spsw_server_set_tf(s, tf);
        spsw_server_set_ert(s, 1.0f);
        spsw_tf_destroy(tf);
        const float bg[4] = {0, 0, 0, 1};
        spsw_camera_t cam;
        double sp[3] = {1, 1, 1};
        spsw_camera_orbit(&cam, domain, sp, 30, 20, 0, 0, 64, 64);
        static uint8_t px[64 * 64 * 4];
        spsw_server_step_info_t info;
        int fr = 2;
        for (int tries = 0; tries < (skew ? 4 : 10) && fr == 2; tries++) /* 2: skipped (a loaded machine), again */
            fr = spsw_server_render_step(s, &cam, bg, px, 64 * 4, 0, &info, NULL);
        printf("accepted; frame: %s, step %llu\n", fr == 0 ? "rendered" : spsw_server_errmsg(s),
               (unsigned long long)info.step);
        status = fr == 0 ? 3 : 1;
        if (skew) status = fr == 2 ? 4 : 1; /* skipped every time, never rendered */
        if (fr == 0 && !skew) {
            static uint8_t ref[64 * 64 * 4];
            if (reference(domain, &cam, bg, ref) != 0) {
                printf("reference render failed\n");
                status = 1;
            } else {
                int worst = 0;
                long covered = 0;
                for (int i = 0; i < 64 * 64; i++) {
                    int lit = 0;
                    for (int ch = 0; ch < 4; ch++) {
                        int df = abs((int)px[4 * i + ch] - (int)ref[4 * i + ch]);
                        if (df > worst) worst = df;
                        if (ch < 3 && ref[4 * i + ch] > 8) lit = 1;
                    }
                    covered += lit;
                }
                printf("image: max diff %d, %.1f%% covered\n", worst, 100.0 * covered / (64 * 64));
                if (worst > 1 || covered < 64 * 64 / 20) status = 1;
            }
        }
    }
    stop = 1;
    for (int r = 0; r < started; r++) {
        pthread_join(th[r], NULL);
        if (t[r].err) printf("rank %d failed: %s\n", r, spsw_errname(t[r].err));
        spsw_insitu_stats_t ist;
        if (spsw_insitu_get_stats(in[r], &ist) == 0 && ist.halo_stage_bytes)
            printf("rank %d: halo: %llu bytes sent, %llu received, %zu staged, %llu late\n", r,
                   (unsigned long long)ist.halo_bytes_sent, (unsigned long long)ist.halo_bytes_received,
                   ist.halo_stage_bytes, (unsigned long long)ist.halo_late);
    }
    if (good && started < n) status = 1;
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
