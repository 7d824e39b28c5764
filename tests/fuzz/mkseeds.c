/* Writes the seed corpus of the codec targets (tests/fuzz/corpus/proto_*,
 * insitu_step, factor) and their reproducers (tests/fuzz/repro/) with the
 * real encoders:  make fuzz-seeds.
 * Usage: mkseeds CORPUS_DIR REPRO_DIR. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "proto.h"
#include "spsw.h"

static const char *outdir;

static void put_file(const char *target, const char *name, const void *p, size_t n)
{
    char path[1024];
    if (mkdir(outdir, 0755) != 0 && errno != EEXIST) exit(1);
    snprintf(path, sizeof path, "%s/%s", outdir, target);
    if (mkdir(path, 0755) != 0 && errno != EEXIST) exit(1);
    snprintf(path, sizeof path, "%s/%s/%s", outdir, target, name);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(p, 1, n, f) != n) exit(1);
    fclose(f);
}

/* w holds one message: the payload to proto_<t>, the whole to proto_msg */
static void emit(const char *t, const char *name, spsw__wbuf_t *w)
{
    char tn[64], mn[128];
    if (w->err) exit(1);
    snprintf(tn, sizeof tn, "proto_%s", t);
    put_file(tn, name, w->p + SPSW__HDR_SIZE, w->len - SPSW__HDR_SIZE);
    snprintf(mn, sizeof mn, "%s-%s", t, name);
    put_file("proto_msg", mn, w->p, w->len);
    w->len = 0;
}

static void frame_of(spsw__msg_frame_t *m, const spsw_camera_t *c, int kd, uint8_t *front)
{
    memset(m, 0, sizeof *m);
    m->tf_serial = 1;
    m->cam = *c;
    m->ert = 0.95f;
    spsw_shading_default(&m->shading);
    m->kdnodes = kd;
    for (int i = 0; i < kd; i++) front[i] = (uint8_t)(i & 1);
    m->front = front;
}

int main(int argc, char **argv)
{
    if (argc != 3) return 2;
    outdir = argv[1];
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);

    spsw__msg_register_t rg;
    memset(&rg, 0, sizeof rg);
    rg.pid = 1234;
    strcpy(rg.host, "node-a");
    strcpy(rg.endpoint, "tcp://127.0.0.1:5601");
    spsw__enc_register(&w, &rg);
    emit("register", "file", &w);
    rg.flags = SPSW__REG_INSITU;
    rg.owned = (spsw_box_t){{0, 0, 0}, {32, 64, 64}};
    rg.array = (spsw_box_t){{0, 0, 0}, {33, 64, 64}};
    for (int i = 0; i < 3; i++) { rg.domain[i] = 64; rg.spacing[i] = 1.0; }
    rg.dtype = SPSW_F32;
    spsw__enc_register(&w, &rg);
    emit("register", "insitu", &w);
    rg.flags |= SPSW__REG_RANK; /* an MPI rank */
    rg.user_rank = 5;
    spsw__enc_register(&w, &rg);
    emit("register", "insitu-rank", &w);

    spsw__msg_assign_t as;
    memset(&as, 0, sizeof as);
    as.session = 0x5e551011ull;
    as.index = 1;
    as.nnodes = 2;
    for (int i = 0; i < 3; i++) { as.domain[i] = 16; as.spacing[i] = 1.0; }
    as.owned = (spsw_box_t){{8, 0, 0}, {16, 16, 16}};
    as.ghost = (spsw_box_t){{7, 0, 0}, {16, 16, 16}};
    as.dtype = SPSW_U8;
    as.block_bytes = 9 * 16 * 16;
    as.kdnodes = 3;
    as.leaf = 2;
    as.target = 0;
    as.target_kdnode = 2;
    as.target_box = as.owned;
    strcpy(as.target_endpoint, "tcp://127.0.0.1:5602");
    spsw__enc_assign(&w, &as);
    emit("assign", "leaf", &w);
    as.index = 0;
    as.owned = (spsw_box_t){{0, 0, 0}, {8, 16, 16}};
    as.ghost = (spsw_box_t){{0, 0, 0}, {10, 16, 16}};
    as.block_bytes = 10 * 16 * 16;
    as.leaf = 1;
    as.target = -1;
    as.target_kdnode = 0;
    as.target_box = (spsw_box_t){{0, 0, 0}, {16, 16, 16}}; /* the root: the whole domain */
    as.target_endpoint[0] = 0;
    as.nmerge = 1;
    as.merge[0] = (spsw__merge_t){0, 2, 1};
    spsw__enc_assign(&w, &as);
    emit("assign", "root", &w);
    as.dtype = 0;
    as.block_bytes = 0;
    spsw__enc_assign(&w, &as);
    emit("assign", "insitu", &w);

    uint8_t blk[16 + 40];
    memset(blk, 0, sizeof blk);
    blk[8] = 40; /* offset 0, total 40 */
    for (int i = 0; i < 40; i++) blk[16 + i] = (uint8_t)i;
    spsw__msg_begin(&w, SPSW__MSG_BLOCK, 0, SPSW__SENDER_SERVER);
    spsw__put_bytes(&w, blk, sizeof blk);
    spsw__msg_finish(&w);
    emit("block", "whole", &w);

    spsw_tf_t *tf = NULL;
    spsw_tf_info_t ti;
    if (spsw_tf_create(&tf, 4, 0, 255, NULL) != 0) return 1;
    spsw_tf_point_t pt[2] = {{0, 0, 0, 0, 0}, {255, 1, 0.5f, 0.25f, 1}};
    spsw_tf_set_points(tf, pt, 2);
    spsw_tf_get_info(tf, &ti);
    spsw__enc_tf(&w, 1, &ti);
    emit("tf", "ramp4", &w);
    ti.g_lo = 1;
    ti.g_hi = 10;
    spsw__enc_tf(&w, 2, &ti);
    emit("tf", "gradient", &w);
    spsw_tf_destroy(tf);

    const int dom[3] = {64, 64, 40};
    spsw_camera_t c;
    uint8_t front[7];
    spsw__msg_frame_t fm;
    const double views[][3] = {{30, 20, 0}, {0, 0, 0}, {90, 45, 0}, {200, -30, 0}, {45, 89, 0}};
    for (int v = 0; v < 5; v++) {
        for (int persp = 0; persp < 2; persp++) {
            spsw_camera_orbit(&c, dom, NULL, views[v][0], views[v][1], views[v][2], persp ? 30 : 0, 48, 32);
            frame_of(&fm, &c, v & 1 ? 7 : 3, front);
            spsw__enc_frame(&w, 1, &fm);
            char name[64];
            snprintf(name, sizeof name, "view%d-%s", v, persp ? "persp" : "par");
            /* factor: 7 bytes of domain and spacing choice, then the payload */
            uint8_t pre[7] = {62, 0, 62, 0, 38, 0, (uint8_t)(v << 6)};
            size_t n = 7 + w.len - SPSW__HDR_SIZE;
            uint8_t *buf = malloc(n);
            memcpy(buf, pre, 7);
            memcpy(buf + 7, w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
            put_file("factor", name, buf, n);
            free(buf);
            if (v < 2) emit("frame", name, &w);
            w.len = 0;
        }
    }

    float px[2 * 3 * 4];
    for (int i = 0; i < 24; i++) px[i] = (float)(i % 4) / 4.0f;
    spsw_plane_t pl = {-8, 16, 2, 3, 8, px};
    pl.x = 8; /* a base-plane rect is never negative */
    spsw__enc_image_tok(&w, 1, 1, 2, 0x5e551011ull, &pl);
    emit("image", "2x3", &w);
    pl = (spsw_plane_t){40, 70, 0, 0, 0, NULL};
    spsw__enc_image_tok(&w, 1, 1, 0, 0x5e551011ull, &pl);
    emit("image", "empty", &w);

    pl = (spsw_plane_t){8, 16, 2, 3, 8, px};
    spsw__enc_swap_image(&w, 1, 1, 0, 0x5e551011ull, &pl);
    emit("swap_image", "round0-2x3", &w);
    spsw__enc_swap_image(&w, 1, 1, SPSW__SWAP_PIECE, 0x5e551011ull, &pl);
    emit("swap_image", "piece-2x3", &w);
    pl = (spsw_plane_t){40, 70, 0, 0, 0, NULL};
    spsw__enc_swap_image(&w, 1, 1, SPSW__SWAP_FOLD, 0x5e551011ull, &pl);
    emit("swap_image", "fold-empty", &w);
    {
        spsw__msg_swap_plan_t sp;
        memset(&sp, 0, sizeof sp);
        sp.session = 0x5e551011ull;
        sp.fold_to = -1;
        sp.fold_from = 5;
        sp.fold_kdnode = 9;
        for (int k = 0; k < 3; k++) sp.whole.hi[k] = 64;
        sp.nrounds = 2;
        for (int r = 0; r < 2; r++) {
            sp.round[r].kdnode = 3 - 2 * r;
            sp.round[r].partner = 1 + 2 * r;
            sp.round[r].keep = (uint8_t)r;
            snprintf(sp.round[r].endpoint, sizeof sp.round[r].endpoint, "tcp://127.0.0.1:%d", 40100 + r);
        }
        spsw__enc_swap_plan(&w, &sp);
        emit("swap_plan", "rounds", &w);
        memset(&sp, 0, sizeof sp);
        sp.session = 0x5e551011ull;
        sp.fold_to = 0;
        sp.fold_from = -1;
        sp.fold_kdnode = 4;
        for (int k = 0; k < 3; k++) sp.whole.hi[k] = 64;
        snprintf(sp.fold_endpoint, sizeof sp.fold_endpoint, "ipc:///tmp/spsw-node-0");
        spsw__enc_swap_plan(&w, &sp);
        emit("swap_plan", "fold", &w);
    }

    spsw__enc_done(&w, 1, 0, 12.5, 3.25);
    emit("done", "times", &w);
    spsw__enc_error(&w, 1, 0, SPSW_ERANGE, "volume array lacks the box's ghost range");
    emit("error", "range", &w);
    spsw__msg_retarget_t rt;
    memset(&rt, 0, sizeof rt);
    rt.target = 2;
    rt.target_kdnode = 4;
    snprintf(rt.endpoint, sizeof rt.endpoint, "tcp://127.0.0.1:40123");
    rt.session = 0x5e551011ull;
    spsw__enc_retarget(&w, 0, &rt);
    emit("retarget", "tcp", &w);
    snprintf(rt.endpoint, sizeof rt.endpoint, "ipc:///tmp/spsw-node-7");
    rt.target = 0;
    rt.target_kdnode = 1;
    spsw__enc_retarget(&w, 0, &rt);
    emit("retarget", "ipc", &w);
    spsw__enc_partial(&w, 0, 0x5e551011ull, 1);
    emit("partial", "one", &w);
    spsw__msg_load_t ld;
    memset(&ld, 0, sizeof ld);
    ld.session = 0x5e551011ull;
    ld.flags = SPSW__LOAD_FALLBACK;
    snprintf(ld.path, sizeof ld.path, "/data/brain.nrrd");
    spsw__enc_load(&w, &ld);
    emit("load", "nrrd", &w);
    ld.flags = 0;
    ld.dims[0] = 128;
    ld.dims[1] = 128;
    ld.dims[2] = 84;
    ld.dtype = SPSW_U16;
    ld.big_endian = 1;
    ld.header_bytes = 100;
    snprintf(ld.path, sizeof ld.path, "relative/volume.raw");
    spsw__enc_load(&w, &ld);
    emit("load", "raw", &w);
    /* the halo exchange: rank 1 of a 2x1x1 decomposition without halo */
    spsw__msg_halo_plan_t *hp = calloc(1, sizeof *hp);
    if (!hp) return 1;
    hp->session = 0x5e551011ull;
    hp->npeer = 1;
    hp->peer[0].index = 0;
    hp->peer[0].user_rank = 0;
    snprintf(hp->peer[0].endpoint, sizeof hp->peer[0].endpoint, "tcp://127.0.0.1:40123");
    hp->nrecv = hp->nsend = 1;
    const spsw_box_t below = {{9, 0, 0}, {10, 16, 12}}, own = {{10, 0, 0}, {12, 16, 12}};
    hp->recv[0].box = below;
    hp->send[0].box = own;
    spsw__enc_halo_plan(&w, hp);
    emit("halo_plan", "two", &w);
    hp->nrecv = 0;
    hp->peer[0].user_rank = -1;
    spsw__enc_halo_plan(&w, hp);
    emit("halo_plan", "send-only", &w);
    free(hp);
    float slab[2 * 3] = {0, 0.5f, 1, 0.25f, 0.75f, 0.125f};
    spsw__msg_halo_t hm = {0x5e551011ull, 1200, {{10, 4, 7}, {12, 7, 8}}, SPSW_F32, (const uint8_t *)slab, sizeof slab};
    spsw__enc_halo(&w, 3, 1, &hm);
    emit("halo", "f32", &w);
    spsw__enc_simple(&w, SPSW__MSG_READY, 0, 0);
    put_file("proto_msg", "ready", w.p, w.len);
    w.len = 0;
    spsw__enc_simple(&w, SPSW__MSG_STOP, 0, SPSW__SENDER_SERVER);
    put_file("proto_msg", "stop", w.p, w.len);
    w.len = 0;

    /* in situ: a tag byte (0 AT_STEP, 1 STEP) then the payload */
    uint8_t at[9] = {0, 100, 0, 0, 0, 0, 0, 0, 0};
    put_file("insitu_step", "at_step", at, sizeof at);
    spsw__msg_begin(&w, SPSW__MSG_STEP, 1, 0);
    spsw__put_u64(&w, 100);
    spsw__put_u32(&w, 10);
    spsw__put_u32(&w, 3);
    spsw__put_f64(&w, 1234.5);
    spsw__put_f64(&w, 0.0);
    spsw__put_f64(&w, 0.45);
    spsw__msg_finish(&w);
    uint8_t st[41];
    st[0] = 1;
    memcpy(st + 1, w.p + SPSW__HDR_SIZE, 40);
    put_file("insitu_step", "step_range", st, sizeof st);
    st[1 + 12] = 8; /* flags: END */
    put_file("insitu_step", "step_end", st, sizeof st);

    w.len = 0;
    /* ---- reproducers (issue 14) */
    outdir = argv[2];
    /* defect 6: a FRAME with finite fields whose factorisation gave a base
     * plane of height INT_MIN (domain 128 x 128 x 84, spacing 1) */
    memset(&c, 0, sizeof c);
    const double bad[16] = {1, 0, 0, 0, 0, 1.7e308, -1e-05, 0, -1e300, 0, 1, 1e300, 0, 0, 0, 1};
    memcpy(c.view, bad, sizeof bad);
    c.projection = SPSW_PERSPECTIVE;
    c.fov_deg = 30;
    c.ortho_height = 200;
    c.width = c.height = 64;
    frame_of(&fm, &c, 3, front);
    spsw__enc_frame(&w, 1, &fm);
    {
        uint8_t pre[7] = {126, 0, 126, 0, 82, 0, 0};
        size_t n = 7 + w.len - SPSW__HDR_SIZE;
        uint8_t *buf = malloc(n);
        memcpy(buf, pre, 7);
        memcpy(buf + 7, w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
        put_file("factor", "int-min-base-plane", buf, n);
        free(buf);
    }
    w.len = 0;
    /* defect 1 at the core: IMAGE at x = y = INT32_MAX, 1 x 1 (x + w wraps) */
    float one[4] = {1, 1, 1, 1};
    pl = (spsw_plane_t){INT32_MAX, INT32_MAX, 1, 1, 4, one};
    spsw__enc_image_tok(&w, 1, 1, 1, 0x5e551011ull, &pl);
    put_file("proto_image", "rect-int32-max", w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
    put_file("proto_msg", "image-rect-int32-max", w.p, w.len);
    w.len = 0;
    pl = (spsw_plane_t){INT32_MIN, 0, 1, 1, 4, one};
    spsw__enc_image_tok(&w, 1, 1, 1, 0x5e551011ull, &pl);
    put_file("proto_image", "rect-int32-min", w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
    w.len = 0;
    /* defect 4 through the wire: a TF range of width inf */
    if (spsw_tf_create(&tf, 4, 0, 1, NULL) != 0) return 1;
    spsw_tf_get_info(tf, &ti);
    ti.vmin = -1.7e308;
    ti.vmax = 1.7e308;
    spsw__enc_tf(&w, 3, &ti);
    put_file("proto_tf", "range-overflow", w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
    w.len = 0;
    spsw_tf_destroy(tf);
    spsw__wbuf_free(&w);
    return 0;
}
