/* insitu-rank EP R N: one in-situ rank as its own process (no MPI), for the
 * tests that kill a rank (tests/insitu/test_insitu.py).  Rank R of N holds
 * slab R along x of a 24 x 16 x 12 procedural field (two soft blobs, halo
 * 1 below and 2 above, periodic outside the domain), registers with the
 * in-situ server at EP and steps every 2 ms until the server says STOP
 * (exit 0) or is gone (exit 1).  Prints "rank R: pid P box ..." first. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "spsw_net.h"

static double field(int x, int y, int z, const int dom[3])
{
    x = (x % dom[0] + dom[0]) % dom[0];
    y = (y % dom[1] + dom[1]) % dom[1];
    z = (z % dom[2] + dom[2]) % dom[2];
    double a = ((x - 8.0) * (x - 8.0) + (y - 7.0) * (y - 7.0) + (z - 5.0) * (z - 5.0)) / 20.0;
    double b = ((x - 17.0) * (x - 17.0) + (y - 10.0) * (y - 10.0) + (z - 7.0) * (z - 7.0)) / 8.0;
    double v = exp(-a) + 0.5 * exp(-b);
    return v > 1.0 ? 1.0 : v;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: insitu-rank EP R N\n");
        return 2;
    }
    const int r = atoi(argv[2]), n = atoi(argv[3]);
    const int dom[3] = {24, 16, 12};
    if (n < 1 || n > 24 || r < 0 || r >= n) return 2;
    spsw_insitu_block_t b;
    memset(&b, 0, sizeof b);
    b.dtype = SPSW_F32;
    for (int k = 0; k < 3; k++) {
        b.owned_lo[k] = 0;
        b.owned_hi[k] = dom[k];
        b.halo_lo[k] = 1;
        b.halo_hi[k] = 2;
        b.domain[k] = dom[k];
    }
    b.owned_lo[0] = r * dom[0] / n;
    b.owned_hi[0] = (r + 1) * dom[0] / n;
    int a[3];
    for (int k = 0; k < 3; k++) a[k] = b.owned_hi[k] - b.owned_lo[k] + 3;
    float *arr = malloc(sizeof(float) * (size_t)a[0] * a[1] * a[2]);
    if (!arr) return 1;
    for (int z = 0; z < a[2]; z++)
        for (int y = 0; y < a[1]; y++)
            for (int x = 0; x < a[0]; x++)
                arr[((size_t)z * a[1] + y) * a[0] + x] =
                    (float)field(b.owned_lo[0] - 1 + x, b.owned_lo[1] - 1 + y, b.owned_lo[2] - 1 + z, dom);
    b.data = arr;
    spsw_insitu_opts_t o;
    spsw_insitu_opts_default(&o);
    o.node.connect = argv[1];
    o.node.server_timeout_ms = 10000;
    spsw_insitu_t *in = NULL;
    char err[512];
    int rc = spsw_insitu_create(&in, &o, &b, err, sizeof err);
    if (rc) {
        fprintf(stderr, "rank %d: %s\n", r, err);
        free(arr);
        return 1;
    }
    printf("rank %d: pid %ld box [%d,%d)\n", r, (long)getpid(), b.owned_lo[0], b.owned_hi[0]);
    fflush(stdout);
    struct timespec ts = {0, 2000000};
    int status = 0;
    for (uint64_t st = 1;; st++) {
        rc = spsw_insitu_step(in, st, NULL);
        if (rc == SPSW_INSITU_STOPPED) break;
        if (rc < 0) {
            fprintf(stderr, "rank %d: %s\n", r, spsw_node_errmsg(spsw_insitu_node(in)));
            status = 1;
            break;
        }
        nanosleep(&ts, NULL);
    }
    spsw_insitu_destroy(in);
    free(arr);
    return status;
}
