/* insitu-stall-bound STALL_MS: a rank whose server stops reading, with the
 * queue between them really full (inproc, high-water mark 1, so no kernel
 * buffer absorbs anything).  The server thread renders one frame, then asks
 * for a frame ~600 steps ahead but gives up after 300 ms (its frame
 * timeout) and sleeps 2 s without reading.  The rank, stepping every
 * millisecond, reaches that step during the stall, renders it and must send
 * RENDERED, its image and DONE into the full queue: each send may wait at
 * most STALL_MS, and all sends of one call share that one budget.  Prints
 * "max_call_ms X dropped D frames F ... render_ms R", R being the longest
 * of 5 renders of the same block and view done here beforehand (the
 * render part of a rendering call), and exits 0 (1 on set-up errors).  With a large STALL_MS the same run shows the wait,
 * so the bound is what keeps the rank going. */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "spsw_net.h"

static const int DOM[3] = {16, 16, 16};

typedef struct srv {
    spsw_server_t *s;
    int rc, frame_rc;
    volatile int done;
} srv_t;

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static void *server_main(void *arg)
{
    srv_t *t = arg;
    t->rc = spsw_server_start(t->s);
    if (t->rc == 0) {
        spsw_tf_t *tf = NULL;
        spsw_tf_create_default(&tf, 0, 1, NULL);
        spsw_server_set_tf(t->s, tf);
        spsw_tf_destroy(tf);
        spsw_camera_t cam;
        double sp[3] = {1, 1, 1};
        spsw_camera_orbit(&cam, DOM, sp, 30, 20, 0, 0, 32, 32);
        static uint8_t px[32 * 32 * 4];
        spsw_server_step_info_t info;
        for (int tries = 0; tries < 10; tries++) { /* 2: skipped (a loaded machine), again */
            t->frame_rc = spsw_server_render_step(t->s, &cam, NULL, px, 32 * 4, 0, &info, NULL);
            if (t->frame_rc != 2) break;
        }
        /* a frame the rank reaches only after we gave up on it */
        int late = spsw_server_render_step(t->s, &cam, NULL, px, 32 * 4, info.step + 600, NULL, NULL);
        if (late >= 0) t->frame_rc = SPSW_ESTATE; /* should have timed out */
        sleep_ms(2000); /* the viewer stops reading */
        spsw_server_poll(t->s, 200);
    }
    t->done = 1;
    return NULL;
}

int main(int argc, char **argv)
{
    int stall = argc > 1 ? atoi(argv[1]) : 20;
    void *ctx = zmq_ctx_new();
    spsw_server_opts_t so;
    spsw_server_opts_default(&so);
    so.bind = "inproc://insitu-stall-bound";
    so.nodes = 1;
    so.zmq_context = ctx;
    so.limits.hwm = 1;
    so.startup_timeout_ms = 10000;
    so.frame_timeout_ms = 300;
    srv_t t = {0};
    char err[256];
    if (spsw_server_create(&t.s, &so, err, sizeof err) != 0 || spsw_server_insitu_enable(t.s, 0) != 0) {
        fprintf(stderr, "server: %s\n", err);
        return 1;
    }
    float *block = calloc(16 * 16 * 16, sizeof(float));
    for (int i = 0; i < 16 * 16 * 16; i++) block[i] = (float)(i % 7) / 7.0f;
    spsw_insitu_opts_t o;
    spsw_insitu_opts_default(&o);
    o.node.connect = so.bind;
    o.node.zmq_context = ctx;
    o.node.limits.hwm = 1;
    o.stall_ms = stall;
    o.report_range = 0;
    spsw_insitu_block_t b;
    memset(&b, 0, sizeof b);
    b.data = block;
    b.dtype = SPSW_F32;
    for (int k = 0; k < 3; k++) {
        b.owned_hi[k] = DOM[k];
        b.domain[k] = DOM[k];
    }
    spsw_insitu_t *in = NULL;
    if (spsw_insitu_create(&in, &o, &b, err, sizeof err) != 0) {
        fprintf(stderr, "rank: %s\n", err);
        return 1;
    }
    /* the render part of a rendering call: the same block, view and size */
    double render_ms = 0;
    {
        spsw_volume_desc_t vd;
        memset(&vd, 0, sizeof vd);
        vd.dtype = SPSW_F32;
        for (int k = 0; k < 3; k++) vd.dims[k] = DOM[k];
        vd.data = block;
        spsw_volume_t *vol = NULL;
        spsw_tf_t *tf = NULL;
        spsw_renderer_t *r = NULL;
        if (spsw_volume_create(&vol, &vd, NULL) || spsw_tf_create_default(&tf, 0, 1, NULL) ||
            spsw_renderer_create(&r, NULL) || spsw_renderer_set_tf(r, tf)) {
            fprintf(stderr, "render set-up failed\n");
            return 1;
        }
        spsw_camera_t cam;
        double sp[3] = {1, 1, 1};
        spsw_camera_orbit(&cam, DOM, sp, 30, 20, 0, 0, 32, 32);
        spsw_render_opts_t ro;
        spsw_render_opts_default(&ro);
        static uint8_t px[32 * 32 * 4];
        for (int i = 0; i < 5; i++) {
            struct timespec a, z;
            clock_gettime(CLOCK_MONOTONIC, &a);
            spsw_render_image(r, vol, &cam, &ro, px, 32 * 4, NULL);
            clock_gettime(CLOCK_MONOTONIC, &z);
            double ms = (z.tv_sec - a.tv_sec) * 1e3 + (z.tv_nsec - a.tv_nsec) * 1e-6;
            if (ms > render_ms) render_ms = ms;
        }
        spsw_renderer_destroy(r);
        spsw_tf_destroy(tf);
        spsw_volume_destroy(vol);
    }
    pthread_t th;
    pthread_create(&th, NULL, server_main, &t);
    uint64_t st = 0;
    int frames = 0;
    while (!t.done) {
        int rc = spsw_insitu_step(in, ++st, NULL);
        if (rc == SPSW_INSITU_RENDERED) frames++;
        if (rc < 0) break;
        sleep_ms(1);
    }
    pthread_join(th, NULL);
    spsw_insitu_stats_t is;
    spsw_insitu_get_stats(in, &is);
    printf("max_call_ms %.1f dropped %llu frames %d steps %llu server %s frame %s render_ms %.2f\n",
           is.max_call_ms, (unsigned long long)is.reports_dropped, frames, (unsigned long long)st,
           spsw_errname(t.rc), spsw_errname(t.frame_rc), render_ms);
    spsw_insitu_destroy(in);
    spsw_server_destroy(t.s);
    zmq_ctx_term(ctx);
    free(block);
    return t.rc == 0 && t.frame_rc == 0 ? 0 : 1;
}
