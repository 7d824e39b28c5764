/*
 * spsw-bench: the in-process measurements of the spsw benchmark (Fig. 8 and
 * Fig. 9 of the paper).  One JSON record per line on stdout; progress on
 * stderr.  Driven by bench/run.py (make bench).
 *
 *   spsw-bench fig8 --volume NAME [--den PATH] [--sizes 256,512,768]
 *              [--nodes 1,2,4,8,16] [--methods shearwarp,raycast]
 *              [--views 36] [--frames 20] [--rc-frames 20] [--warmup 2]
 *              [--step 1.0] [--images DIR]
 *   spsw-bench writevol --volume NAME [--den PATH] --out FILE.raw
 *              (writes the volume raw and prints one JSON line with dims,
 *              spacing, so spsw-server can read the same data)
 *   spsw-bench boxes X,Y,Z N
 *              (the voxels of each of the N ghost boxes spsw-server's
 *              partition gives a node: one JSON line)
 *
 * fig8, for each method and node count N: the volume is cut into N boxes
 * (spsw_partition_create, the server's partition); per frame every box is
 * rendered (spsw_render_box / spsw_raycast_box, one thread) and timed, the
 * partial images are merged along the kd tree (spsw_composite_over into the
 * union rect, each merge timed), and the frame's critical path is computed
 * on the tree: finish(leaf) = its render time, finish(node) = max(finish of
 * the children) + the merge; then the final image is warped (shear-warp,
 * spsw_warp_cpu) or converted (ray casting, spsw_plane_to_rgba8), timed.
 * Built with libzmq (BENCH_HAVE_ZMQ), every merge's incoming image is also
 * sent for real through a ZeroMQ tcp loopback socket pair and that transfer
 * timed; Tm, Tx, Tset of full images are measured for the Fig. 9 model.
 */
#include <errno.h>
#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common.h"
#include "spsw.h"

#ifdef BENCH_HAVE_ZMQ
#include <zmq.h>
#endif

#define MAXN 64
#define MAXS 8
static const float BG[4] = {0, 0, 0, 1};

typedef struct {
    float *buf;
    size_t cap; /* floats */
} gbuf_t;

static int gbuf_plane(gbuf_t *g, const spsw_rect_t *r, spsw_plane_t *p)
{
    size_t need = (size_t)(r->w > 0 ? r->w : 1) * (size_t)(r->h > 0 ? r->h : 1) * 4;
    if (need > g->cap) {
        float *nb = realloc(g->buf, need * sizeof(float));
        if (!nb) return SPSW_ENOMEM;
        memset(nb, 0, need * sizeof(float)); /* touch the pages outside the timings */
        g->buf = nb;
        g->cap = need;
    }
    p->x = r->x;
    p->y = r->y;
    p->w = r->w;
    p->h = r->h;
    p->stride = 4 * (size_t)(r->w > 0 ? r->w : 0);
    p->rgba = g->buf;
    return SPSW_OK;
}

/* ---------------------------------------------------------------- zmq */
typedef struct {
    void *ctx, *a, *b;        /* a -> b one way, and back for the ping */
    char *rbuf;
    size_t rcap;
    int ok;
#ifdef BENCH_HAVE_ZMQ
    zmq_msg_t msg;            /* the last message link_xfer received (its bytes merged from) */
    int have_msg;
    atomic_int zbusy;         /* libzmq holds the buffer link_xfer sent from */
#endif
} link_t;

#ifdef BENCH_HAVE_ZMQ
static void link_release(void *data, void *hint)
{
    (void)data;
    atomic_store(&((link_t *)hint)->zbusy, 0);
}
#endif

static void link_close(link_t *l)
{
#ifdef BENCH_HAVE_ZMQ
    if (l->have_msg) zmq_msg_close(&l->msg);
    if (l->a) zmq_close(l->a);
    if (l->b) zmq_close(l->b);
    if (l->ctx) zmq_ctx_term(l->ctx);
#endif
    free(l->rbuf);
    memset(l, 0, sizeof *l);
}

static int link_open(link_t *l)
{
    memset(l, 0, sizeof *l);
#ifdef BENCH_HAVE_ZMQ
    l->ctx = zmq_ctx_new();
    if (!l->ctx) return -1;
    l->a = zmq_socket(l->ctx, ZMQ_PAIR);
    l->b = zmq_socket(l->ctx, ZMQ_PAIR);
    if (!l->a || !l->b) goto fail;
    int linger = 0, tmo = 10000;
    zmq_setsockopt(l->a, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(l->b, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(l->a, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    zmq_setsockopt(l->b, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    zmq_setsockopt(l->a, ZMQ_SNDTIMEO, &tmo, sizeof tmo);
    zmq_setsockopt(l->b, ZMQ_SNDTIMEO, &tmo, sizeof tmo);
    if (zmq_bind(l->b, "tcp://127.0.0.1:*") != 0) goto fail;
    char ep[256];
    size_t epl = sizeof ep;
    if (zmq_getsockopt(l->b, ZMQ_LAST_ENDPOINT, ep, &epl) != 0) goto fail;
    if (zmq_connect(l->a, ep) != 0) goto fail;
    /* wait for the connection: one ping */
    char c = 1;
    if (zmq_send(l->a, &c, 1, 0) != 1 || zmq_recv(l->b, &c, 1, 0) != 1) goto fail;
    l->ok = 1;
    return 0;
fail:
    fprintf(stderr, "spsw-bench: zmq loopback set-up failed: %s\n", zmq_strerror(zmq_errno()));
    link_close(l);
    return -1;
#else
    return -1;
#endif
}

/* One-way time of a message of n bytes from a to b (both in this thread:
 * libzmq's I/O threads carry it over TCP), ms; <0 on failure. */
static double link_send(link_t *l, const void *data, size_t n)
{
#ifdef BENCH_HAVE_ZMQ
    if (!l->ok) return -1;
    if (n > l->rcap) {
        char *nb = realloc(l->rbuf, n ? n : 1);
        if (!nb) return -1;
        memset(nb, 0, n);
        l->rbuf = nb;
        l->rcap = n;
    }
    double t0 = bench_now_ms();
    if (zmq_send(l->a, data, n, 0) != (int)n) return -1;
    int got = zmq_recv(l->b, l->rbuf, l->rcap, 0);
    double t1 = bench_now_ms();
    if (got != (int)n) return -1;
    return t1 - t0;
#else
    (void)l; (void)data; (void)n;
    return -1;
#endif
}

/* The same, received as a message (as the nodes receive): *got points at
 * its bytes until the next call (the receiver merges from there, no copy). */
static double link_xfer(link_t *l, const void *data, size_t n, const uint8_t **got)
{
#ifdef BENCH_HAVE_ZMQ
    if (!l->ok) return -1;
    if (l->have_msg) zmq_msg_close(&l->msg);
    l->have_msg = 0;
    zmq_msg_init(&l->msg);
    l->have_msg = 1;
    /* sent from the encoding without a copy, as the nodes send their images
     * (lib/net/net.c, spsw__send_zc): libzmq lets the buffer go by a callback */
    zmq_msg_t sm;
    atomic_store(&l->zbusy, 1);
    if (zmq_msg_init_data(&sm, (void *)data, n, link_release, l) != 0) {
        atomic_store(&l->zbusy, 0);
        return -1;
    }
    double t0 = bench_now_ms();
    if (zmq_msg_send(&sm, l->a, 0) != (int)n) {
        zmq_msg_close(&sm);
        return -1;
    }
    int rc = zmq_msg_recv(&l->msg, l->b, 0);
    double t1 = bench_now_ms();
    /* the caller encodes into the buffer next: wait until libzmq is done */
    for (int k = 0; atomic_load(&l->zbusy) && k < 100000; k++) {
        const struct timespec us = {0, 10000};
        nanosleep(&us, NULL);
    }
    if (rc != (int)n || atomic_load(&l->zbusy)) return -1;
    *got = zmq_msg_data(&l->msg);
    return t1 - t0;
#else
    (void)l; (void)data; (void)n; (void)got;
    return -1;
#endif
}

/* Half a small-message round trip, ms. */
static double link_ping(link_t *l)
{
#ifdef BENCH_HAVE_ZMQ
    char c = 7, d;
    double t0 = bench_now_ms();
    if (zmq_send(l->a, &c, 1, 0) != 1 || zmq_recv(l->b, &d, 1, 0) != 1) return -1;
    if (zmq_send(l->b, &d, 1, 0) != 1 || zmq_recv(l->a, &c, 1, 0) != 1) return -1;
    return 0.5 * (bench_now_ms() - t0);
#else
    (void)l;
    return -1;
#endif
}

/* ---------------------------------------------------------------- tree */
typedef struct {
    const spsw_partition_t *p;
    const spsw_factor_t *f;
    spsw_kdnode_t nodes[2 * MAXN];
    int nn;
    spsw_plane_t leaf[MAXN];
    gbuf_t leafbuf[MAXN];
    spsw_plane_t res[2 * MAXN];  /* result plane of each node (leaf: its plane) */
    gbuf_t nodebuf[2 * MAXN];
    double merge_ms[2 * MAXN], tx_ms[2 * MAXN], merge_cpu[2 * MAXN];
    /* the nodes' path since protocol 3: encode sparse, send, merge from the encoding */
    double sp_ms[2 * MAXN], sp_tx_ms[2 * MAXN], sp_enc_ms[2 * MAXN]; /* encode + merge, transfer; encode */
    double sp_keep_ms[2 * MAXN];          /* a copy of the message (a node keeps an image that comes early) */
    uint8_t *keep;                        /* its buffer */
    size_t keep_cap;
    double hop_keep_ms;                   /* the same for the last hop() */
    double bytes_dense, bytes_sparse;     /* per frame, every merge's image */
    uint8_t *enc;                         /* the encoding buffer */
    size_t enc_cap;
    spsw_plane_t spres[2 * MAXN];         /* the sparse path's result planes (checked against res) */
    spsw_rect_t spact[MAXN];              /* each one's active rect: nothing outside it but zeros */
    gbuf_t spbuf[2 * MAXN];
    double render_ms[MAXN], render_cpu[MAXN];
    link_t *link;
    /* binary swap in the same frame (swap_sim): a plane over the whole
     * region per box, the gathered image, a second encoding buffer */
    gbuf_t swbuf[MAXN], finbuf;
    spsw_plane_t swp[MAXN], fin;
    spsw_rect_t swact[MAXN];            /* the active rect of each swp */
    uint8_t *enc2;
    size_t enc2_cap;
    double sw_ms, sw_tx_ms, sw_bytes;   /* its critical path (with the transfers), bytes sent */
    double tsrv_ms, tsrv_tx_ms;         /* the tree's last hop: the root's image to the server */
} tree_t;

/* The nodes' compositing since protocol 3, in the same frame as the dense
 * tree: every box's process renders into one accumulator over the
 * footprint of the subtree it sends (spsw_partition_schedule's
 * target_kdnode; here: its rendered image copied in, untimed); at each kd
 * node the representative of child[1] sparse-encodes its accumulator
 * (timed), sends it (timed, when the link is up), and the representative
 * of child[0] merges it in place, straight from the encoding (timed).
 * Returns the representative box of `node`. */
static int sparse_rec(tree_t *t, int node)
{
    const spsw_kdnode_t *nd = &t->nodes[node];
    t->sp_ms[node] = t->sp_tx_ms[node] = t->sp_enc_ms[node] = t->sp_keep_ms[node] = 0;
    if (nd->axis < 0) return nd->box;
    const int r0 = sparse_rec(t, nd->child[0]), r1 = sparse_rec(t, nd->child[1]);
    if (r0 < 0 || r1 < 0) return -1;
    spsw_plane_t *acc = &t->spres[r0];
    const spsw_plane_t *in = &t->spres[r1];
    const size_t cap = spsw_plane_sparse_bound(in->w, in->h);
    if (cap > t->enc_cap) {
        uint8_t *b = realloc(t->enc, cap);
        if (!b) return -1;
        memset(b, 0, cap); /* touch the pages outside the timings */
        t->enc = b;
        t->enc_cap = cap;
    }
    const int in_front = spsw_partition_front_child(t->p, node, t->f) == 1;
    double t0 = bench_now_ms();
    size_t len = 0;
    if (spsw_plane_encode_sparse_active(in, &t->spact[r1], t->enc, cap, &len) < 0) return -1;
    double t1 = bench_now_ms();
    const uint8_t *got = t->enc; /* merged from what arrived */
    if (t->link && t->link->ok) {
        double tx = link_xfer(t->link, t->enc, len, &got);
        t->sp_tx_ms[node] = tx < 0 ? NAN : tx;
        if (tx < 0) got = t->enc;
    }
    double t2 = bench_now_ms();
    const spsw_rect_t ir = {in->x, in->y, in->w, in->h};
    spsw_rect_t ext;
    if (spsw_plane_merge_sparse_extent(acc, &ir, got, len, in_front, SPSW_MODE_COMPOSITE, &ext) < 0) return -1;
    spsw_rect_union(&t->spact[r0], &ext, &t->spact[r0]);
    t->sp_ms[node] = (t1 - t0) + (bench_now_ms() - t2);
    t->sp_enc_ms[node] = t1 - t0;
    /* what keeping it costs, when it arrives before the receiver's turn */
    if (len > t->keep_cap) {
        uint8_t *b = realloc(t->keep, len);
        if (!b) return -1;
        memset(b, 0, len);
        t->keep = b;
        t->keep_cap = len;
    }
    double t3 = bench_now_ms();
    if (len) memcpy(t->keep, got, len);
    t->sp_keep_ms[node] = bench_now_ms() - t3;
    t->hop_keep_ms = 0;
    t->bytes_sparse += (double)len;
    t->bytes_dense += 16.0 * in->w * in->h;
    return r0;
}

/* The sparse, in-place pass over the frame's boxes; its final image must be
 * the dense tree's (t->res[0]) bit for bit, else the bench fails. */
static int tree_sparse(tree_t *t, int ray, int n)
{
    for (int i = 0; i < n; i++) {
        spsw_schedule_t sc;
        spsw_box_t tb;
        spsw_rect_t fp;
        if (spsw_partition_schedule(t->p, i, &sc) < 0 || spsw_partition_subtree_box(t->p, sc.target_kdnode, &tb) < 0)
            return SPSW_EINVAL;
        int rc = ray ? spsw_raycast_footprint(t->f, &tb, &fp) : spsw_box_footprint(t->f, &tb, &fp);
        if (rc == 0) rc = gbuf_plane(&t->spbuf[i], &fp, &t->spres[i]);
        if (rc < 0) return rc;
        spsw_plane_clear(&t->spres[i]);
        if (t->leaf[i].w > 0 && (rc = spsw_plane_merge(&t->spres[i], &t->leaf[i], 0)) < 0) return rc;
        /* what the node knows: it rendered its own box's footprint, nothing else */
        t->spact[i] = (spsw_rect_t){t->leaf[i].x, t->leaf[i].y, t->leaf[i].w, t->leaf[i].h};
    }
    const int root = sparse_rec(t, 0);
    if (root < 0) return SPSW_ENOMEM;
    const spsw_plane_t *d = &t->res[0], *s = &t->spres[root];
    for (int y = 0; y < s->h; y++)
        for (int x = 0; x < s->w; x++) {
            const float *q = s->rgba + (size_t)y * s->stride + 4 * (size_t)x;
            const int dx = s->x + x - d->x, dy = s->y + y - d->y;
            const int inside = dx >= 0 && dy >= 0 && dx < d->w && dy < d->h;
            static const float zero[4] = {0, 0, 0, 0};
            const float *p = inside ? d->rgba + (size_t)dy * d->stride + 4 * (size_t)dx : zero;
            if (memcmp(p, q, 16)) {
                fprintf(stderr, "spsw-bench: the sparse in-place tree differs from the dense one\n");
                return SPSW_EFORMAT;
            }
        }
    return 0;
}

static int enc_room(uint8_t **b, size_t *cap, size_t need)
{
    if (need <= *cap) return 0;
    uint8_t *nb = realloc(*b, need ? need : 1);
    if (!nb) return -1;
    memset(nb, 0, need); /* touch the pages outside the timings */
    *b = nb;
    *cap = need;
    return 0;
}

/* The part r of plane p (which holds r) as a view. */
static spsw_plane_t part_of(const spsw_plane_t *p, const spsw_rect_t *r)
{
    spsw_plane_t v = {r->x, r->y, 0, 0, p->stride, NULL};
    if (r->w > 0 && r->h > 0) {
        v.w = r->w;
        v.h = r->h;
        v.rgba = p->rgba + (size_t)(r->y - p->y) * p->stride + 4 * (size_t)(r->x - p->x);
    }
    return v;
}

/* One sparse hop: encode part `from` of plane src (timed; reading only its
 * active rect sact), send it (timed when the link is up), merge it into dst
 * (timed; dact, when not NULL, grows by what arrived; NULL: dst is the
 * server's cleared plane, the image placed on it as the server does).  *enc_ms, *tx_ms,
 * *merge_ms; the bytes sent added to t->sw_bytes when count. */
static int hop(tree_t *t, uint8_t **buf, size_t *cap, const spsw_plane_t *src, const spsw_rect_t *sact,
               const spsw_rect_t *from, spsw_plane_t *dst, spsw_rect_t *dact, int in_front, double *enc_ms,
               double *tx_ms, double *merge_ms, int count)
{
    *enc_ms = *tx_ms = *merge_ms = 0;
    if (from->w <= 0 || from->h <= 0) return 0;
    const spsw_plane_t v = part_of(src, from);
    const size_t bound = spsw_plane_sparse_bound(v.w, v.h);
    if (enc_room(buf, cap, bound) < 0) return -1;
    size_t len = 0;
    double t0 = bench_now_ms();
    if (spsw_plane_encode_sparse_active(&v, sact, *buf, bound, &len) < 0) return -1;
    *enc_ms = bench_now_ms() - t0;
    const uint8_t *got = *buf; /* merged from what arrived */
    if (t->link && t->link->ok) {
        double tx = link_xfer(t->link, *buf, len, &got);
        *tx_ms = tx < 0 ? NAN : tx;
        if (tx < 0) got = *buf;
    }
    t0 = bench_now_ms();
    spsw_rect_t ext = {0, 0, 0, 0};
    /* dact NULL: the server, placing the image on its cleared plane */
    if ((dact ? spsw_plane_merge_sparse_extent(dst, from, got, len, in_front, SPSW_MODE_COMPOSITE, &ext)
              : spsw_plane_place_sparse(dst, from, got, len, SPSW_MODE_COMPOSITE)) < 0)
        return -1;
    *merge_ms = bench_now_ms() - t0;
    if (dact) spsw_rect_union(dact, &ext, dact);
    /* what keeping it costs, when it arrives before the receiver's turn */
    if (enc_room(&t->keep, &t->keep_cap, len) < 0) return -1;
    t0 = bench_now_ms();
    if (len) memcpy(t->keep, got, len);
    t->hop_keep_ms = bench_now_ms() - t0;
    if (count) t->sw_bytes += (double)len;
    return 0;
}

/* When a single server that merges n images in their order of arrival
 * (image i arrives at at[i] and takes m[i]) is done. */
static double serve_in_order(const double *at, const double *m, int n)
{
    int ord[MAXN];
    for (int i = 0; i < n; i++) ord[i] = i;
    for (int i = 1; i < n; i++) /* (insertion sort by arrival) */
        for (int j = i; j > 0 && at[ord[j]] < at[ord[j - 1]]; j--) {
            const int k = ord[j];
            ord[j] = ord[j - 1];
            ord[j - 1] = k;
        }
    double done = 0;
    for (int i = 0; i < n; i++) done = (at[ord[i]] > done ? at[ord[i]] : done) + m[ord[i]];
    return done;
}

/* Binary swap in the same frame, the way the nodes do it since protocol 5
 * (spsw_partition_swap_schedule; lib/net/node_frame.c): every box's process
 * holds a plane over the whole region (its rendered image copied in,
 * untimed: the nodes render straight into it), and a clock of its own (0
 * after the render): the folds (a deepest pair's child[1] leaf sends its
 * whole image), then each round, every process encodes the half it gives
 * away, sends it, and merges its partner's into the half it keeps once
 * that has arrived (its partner's clock + encode + transfer); no barrier
 * between rounds, as on the nodes; last the gather: every piece encoded
 * and sent to the server, which places them one after the other as they
 * arrive (serve_in_order).  The gathered image
 * must be the dense tree's bit for bit.  Also times the tree's last hop
 * (the root's image to the server), which composite_tree_sparse leaves out. */
static int swap_sim(tree_t *t, int ray, int n)
{
    spsw_box_t whole;
    spsw_rect_t W;
    t->sw_ms = t->sw_tx_ms = t->sw_bytes = 0;
    if (n < 2) return 0;
    int rc = spsw_partition_subtree_box(t->p, 0, &whole);
    if (rc == 0) rc = ray ? spsw_raycast_footprint(t->f, &whole, &W) : spsw_box_footprint(t->f, &whole, &W);
    if (rc < 0) return rc;
    if (W.w <= 0 || W.h <= 0) return 0;
    spsw_swap_schedule_t sc[MAXN];
    for (int i = 0; i < n; i++) {
        if ((rc = spsw_partition_swap_schedule(t->p, i, &sc[i])) < 0) return rc;
        if ((rc = gbuf_plane(&t->swbuf[i], &W, &t->swp[i])) < 0) return rc;
        spsw_plane_clear(&t->swp[i]);
        if (t->leaf[i].w > 0 && (rc = spsw_plane_merge(&t->swp[i], &t->leaf[i], 0)) < 0) return rc;
        t->swact[i] = (spsw_rect_t){t->leaf[i].x, t->leaf[i].y, t->leaf[i].w, t->leaf[i].h};
    }
    double e, x, m;
    /* each process's clock (leaves at 0), without and with the transfers:
     * a process encodes and sends what it gives away, then merges what it
     * receives once it has arrived (swap_progress in lib/net/node_frame.c);
     * no process waits for any other than the one it receives from */
    double ck[MAXN], ck_tx[MAXN];
    for (int i = 0; i < n; i++) ck[i] = ck_tx[i] = 0;
    /* folds */
    for (int i = 0; i < n; i++) {
        if (sc[i].fold_from < 0) continue;
        const int in_front = spsw_partition_front_child(t->p, sc[i].fold_kdnode, t->f) == 1;
        const int ff = sc[i].fold_from;
        if (hop(t, &t->enc, &t->enc_cap, &t->swp[ff], &t->swact[ff], &W, &t->swp[i], &t->swact[i], in_front, &e,
                &x, &m, 1) < 0)
            return SPSW_ENOMEM;
        ck[i] = (ck[i] > ck[ff] + e ? ck[i] : ck[ff] + e) + m;
        ck_tx[i] = (ck_tx[i] > ck_tx[ff] + e + x ? ck_tx[i] : ck_tx[ff] + e + x) + m;
    }
    /* rounds: a pair (i, p) trades its halves */
    int rounds = -1, lead = -1;
    for (int i = 0; i < n; i++)
        if (sc[i].fold_to < 0) {
            if (rounds >= 0 && sc[i].nrounds != rounds) return SPSW_EINVAL;
            rounds = sc[i].nrounds;
            if (lead < 0) lead = i;
        }
    spsw_rect_t reg[MAXN];
    for (int i = 0; i < n; i++) reg[i] = W;
    for (int r = 0; r < rounds; r++) {
        for (int i = 0; i < n; i++) {
            const int p = sc[i].fold_to < 0 ? sc[i].round[r].partner : -1;
            if (p < 0 || p < i) continue; /* each pair once, from its lower box */
            const spsw_swap_round_t *ri = &sc[i].round[r], *rp = &sc[p].round[r];
            spsw_rect_t mi, ti, mp, tp;
            spsw_rect_half(&reg[i], ri->keep, &mi);
            spsw_rect_half(&reg[i], 1 - ri->keep, &ti);
            spsw_rect_half(&reg[p], rp->keep, &mp);
            spsw_rect_half(&reg[p], 1 - rp->keep, &tp);
            if (memcmp(&mi, &tp, sizeof mi) || memcmp(&mp, &ti, sizeof mp)) return SPSW_EINVAL;
            const int fc = spsw_partition_front_child(t->p, ri->kdnode, t->f);
            double ei, xi, mi_ms, ep, xp, mp_ms;
            /* p's half into i, then i's half into p: disjoint parts of the two planes */
            /* (each side's active rect read before either grows: the halves are disjoint) */
            const spsw_rect_t ai = t->swact[i], ap = t->swact[p];
            double ki, kp; /* keeping the image i (p) receives */
            if (hop(t, &t->enc, &t->enc_cap, &t->swp[p], &ap, &mi, &t->swp[i], &t->swact[i], fc == 1 - ri->keep,
                    &ep, &xp, &mi_ms, 1) < 0)
                return SPSW_ENOMEM;
            ki = t->hop_keep_ms;
            if (hop(t, &t->enc2, &t->enc2_cap, &t->swp[i], &ai, &mp, &t->swp[p], &t->swact[p], fc == 1 - rp->keep,
                    &ei, &xi, &mp_ms, 1) < 0)
                return SPSW_ENOMEM;
            kp = t->hop_keep_ms;
            /* each merges once its own half is sent and the partner's has
             * arrived; one that arrived before this round began (the
             * receiver still in an earlier stage) was copied then */
            const double ci = ck[i], cp = ck[p], ti_ = ck_tx[i], tp_ = ck_tx[p];
            ck[i] = (ci + ei > cp + ep ? ci + ei : cp + ep) + mi_ms + (cp + ep < ci ? ki : 0);
            ck[p] = (cp + ep > ci + ei ? cp + ep : ci + ei) + mp_ms + (ci + ei < cp ? kp : 0);
            ck_tx[i] = (ti_ + ei > tp_ + ep + xp ? ti_ + ei : tp_ + ep + xp) + mi_ms + (tp_ + ep + xp < ti_ ? ki : 0);
            ck_tx[p] = (tp_ + ep > ti_ + ei + xi ? tp_ + ep : ti_ + ei + xi) + mp_ms + (ti_ + ei + xi < tp_ ? kp : 0);
            reg[i] = mi;
            reg[p] = mp;
        }
    }
    /* gather at the server */
    if ((rc = gbuf_plane(&t->finbuf, &W, &t->fin)) < 0) return rc;
    spsw_plane_clear(&t->fin);
    /* the server merges each piece as it arrives (lib/net/server_frame.c),
     * one after the other: in the order of their arrival (the process's
     * clock + its encode, + the transfer), each starting when it has
     * arrived and the one before is placed */
    double arr[MAXN], arr_tx[MAXN], mrg[MAXN];
    int np = 0;
    for (int i = 0; i < n; i++) {
        if (sc[i].fold_to >= 0) continue;
        if (hop(t, &t->enc, &t->enc_cap, &t->swp[i], &t->swact[i], &reg[i], &t->fin, NULL, 0, &e, &x, &m, 1) < 0)
            return SPSW_ENOMEM;
        arr[np] = ck[i] + e;
        arr_tx[np] = ck_tx[i] + e + x;
        mrg[np++] = m;
    }
    t->sw_ms = serve_in_order(arr, mrg, np);
    t->sw_tx_ms = serve_in_order(arr_tx, mrg, np);
    /* the same image as the dense tree's */
    const spsw_plane_t *d = &t->res[0];
    for (int y = 0; y < W.h; y++)
        for (int xx = 0; xx < W.w; xx++) {
            const float *q = t->fin.rgba + (size_t)y * t->fin.stride + 4 * (size_t)xx;
            const int dx = W.x + xx - d->x, dy = W.y + y - d->y;
            static const float zero[4] = {0, 0, 0, 0};
            const float *pp = dx >= 0 && dy >= 0 && dx < d->w && dy < d->h ? d->rgba + (size_t)dy * d->stride + 4 * (size_t)dx
                                                                             : zero;
            if (memcmp(pp, q, 16)) {
                fprintf(stderr, "spsw-bench: the binary swap's image differs from the tree's\n");
                return SPSW_EFORMAT;
            }
        }
    /* the tree's last hop: the root's accumulator to the server */
    int root = -1;
    for (int i = 0; i < n && root < 0; i++) {
        spsw_schedule_t ts;
        if (spsw_partition_schedule(t->p, i, &ts) == 0 && ts.target < 0) root = i;
    }
    if (root < 0) return SPSW_EINVAL;
    const spsw_plane_t *ra = &t->spres[root];
    const spsw_rect_t rr = {ra->x, ra->y, ra->w, ra->h};
    if ((rc = gbuf_plane(&t->finbuf, &rr, &t->fin)) < 0) return rc;
    spsw_plane_clear(&t->fin);
    const double keep = t->sw_bytes;
    if (hop(t, &t->enc, &t->enc_cap, ra, &t->spact[root], &rr, &t->fin, NULL, 0, &e, &x, &m, 0) < 0)
        return SPSW_ENOMEM;
    t->sw_bytes = keep;
    t->tsrv_ms = e + m;
    t->tsrv_tx_ms = e + x + m;
    return 0;
}

/* Merge the subtree of `node` (timing every merge); result in t->res[node]. */
static int tree_merge(tree_t *t, int node)
{
    const spsw_kdnode_t *nd = &t->nodes[node];
    t->merge_ms[node] = 0;
    t->merge_cpu[node] = 0;
    t->tx_ms[node] = 0;
    if (nd->axis < 0) {
        t->res[node] = t->leaf[nd->box];
        return 0;
    }
    int rc = tree_merge(t, nd->child[0]);
    if (rc == 0) rc = tree_merge(t, nd->child[1]);
    if (rc < 0) return rc;
    int fc = spsw_partition_front_child(t->p, node, t->f);
    const spsw_plane_t *a = &t->res[nd->child[fc]], *b = &t->res[nd->child[1 - fc]];
    spsw_rect_t ra = {a->x, a->y, a->w, a->h}, rb = {b->x, b->y, b->w, b->h}, u;
    spsw_rect_union(&ra, &rb, &u);
    rc = gbuf_plane(&t->nodebuf[node], &u, &t->res[node]);
    if (rc < 0) return rc;
    if (t->link && t->link->ok) {
        /* the second child's image travels to the first child's node */
        const spsw_plane_t *s = &t->res[nd->child[1]];
        size_t bytes = (size_t)s->w * s->h * 4 * sizeof(float);
        double tx = link_send(t->link, s->rgba, bytes);
        t->tx_ms[node] = tx < 0 ? NAN : tx;
    }
    double c0 = bench_cpu_ms(), t0 = bench_now_ms();
    rc = spsw_composite_over(a, b, &t->res[node]);
    t->merge_ms[node] = bench_now_ms() - t0;
    t->merge_cpu[node] = bench_cpu_ms() - c0;
    return rc;
}

/* Critical path below `node`: leaves start at their render time (or 0 when
 * leaves0), each internal node adds its merge (and transfer when with_tx).
 * cpu: thread CPU times instead of wall times (transfers are wall times).
 * *chain gets the merge(+tx) time along the path that sets the maximum. */
static double tree_crit(const tree_t *t, int node, int leaves0, int with_tx, int cpu, double *chain)
{
    const spsw_kdnode_t *nd = &t->nodes[node];
    if (nd->axis < 0) {
        *chain = 0;
        return leaves0 ? 0 : cpu ? t->render_cpu[nd->box] : t->render_ms[nd->box];
    }
    double c0, c1;
    double f0 = tree_crit(t, nd->child[0], leaves0, with_tx, cpu, &c0);
    double f1 = tree_crit(t, nd->child[1], leaves0, with_tx, cpu, &c1);
    double step = (cpu ? t->merge_cpu[node] : t->merge_ms[node]) + (with_tx ? t->tx_ms[node] : 0);
    if (f0 >= f1) {
        *chain = c0 + step;
        return f0 + step;
    }
    *chain = c1 + step;
    return f1 + step;
}

/* The compositing critical path of the sparse path (leaves at 0): at each
 * kd node child[1]'s encode (plus the transfer when with_tx), then the
 * merge once child[0]'s subtree is done as well. */
static double tree_crit_sparse(const tree_t *t, int node, int with_tx)
{
    const spsw_kdnode_t *nd = &t->nodes[node];
    if (nd->axis < 0) return 0;
    double f0 = tree_crit_sparse(t, nd->child[0], with_tx), f1 = tree_crit_sparse(t, nd->child[1], with_tx);
    /* child[1]'s image arrives after its encode (and transfer); child[0]'s
     * representative merges it once its own subtree is done too, having
     * copied it on arrival when that came first (the node keeps it) */
    const double enc = t->sp_enc_ms[node], arrive = f1 + enc + (with_tx ? t->sp_tx_ms[node] : 0);
    return (f0 > arrive ? f0 + t->sp_keep_ms[node] : arrive) + (t->sp_ms[node] - enc);
}

/* ---------------------------------------------------------------- options */
typedef struct {
    const char *volume, *den, *images, *out;
    int sizes[MAXS], nsizes;
    int nodes[16], nnodes;
    int do_sw, do_rc;
    int views, frames, rc_frames, warmup;
    double step;
} opts_t;

static void usage(void)
{
    fprintf(stderr, "usage: spsw-bench fig8 --volume NAME [--den PATH] [--sizes 256,512,768] "
                    "[--nodes 1,2,4,8,16]\n"
                    "                  [--methods shearwarp,raycast] [--views 36] [--frames 20] "
                    "[--rc-frames 20]\n"
                    "                  [--warmup 2] [--step 1.0] [--images DIR]\n"
                    "       spsw-bench writevol --volume NAME [--den PATH] --out FILE.raw\n"
                    "       spsw-bench boxes X,Y,Z N\n");
}

static int parse(int argc, char **argv, opts_t *o)
{
    memset(o, 0, sizeof *o);
    o->den = "/usr/share/doc/libvolpack1-dev/examples/brainsmall.den";
    o->sizes[0] = 256; o->sizes[1] = 512; o->sizes[2] = 768; o->nsizes = 3;
    int dn[5] = {1, 2, 4, 8, 16};
    memcpy(o->nodes, dn, sizeof dn);
    o->nnodes = 5;
    o->do_sw = o->do_rc = 1;
    o->views = 36;
    o->frames = 20;
    o->rc_frames = -1;
    o->warmup = 2;
    o->step = 1.0;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) { fprintf(stderr, "spsw-bench: %s needs a value\n", a); return -1; }
        i++;
        if (!strcmp(a, "--volume")) o->volume = v;
        else if (!strcmp(a, "--den")) o->den = v;
        else if (!strcmp(a, "--images")) o->images = v;
        else if (!strcmp(a, "--out")) o->out = v;
        else if (!strcmp(a, "--sizes")) { if ((o->nsizes = bench_parse_ints(v, o->sizes, MAXS)) < 1) return -1; }
        else if (!strcmp(a, "--nodes")) {
            if ((o->nnodes = bench_parse_ints(v, o->nodes, 16)) < 1) return -1;
            for (int k = 0; k < o->nnodes; k++) if (o->nodes[k] > MAXN) return -1;
        } else if (!strcmp(a, "--methods")) {
            o->do_sw = strstr(v, "shearwarp") != NULL;
            o->do_rc = strstr(v, "raycast") != NULL;
            if (!o->do_sw && !o->do_rc) return -1;
        } else if (!strcmp(a, "--views")) o->views = atoi(v);
        else if (!strcmp(a, "--frames")) o->frames = atoi(v);
        else if (!strcmp(a, "--rc-frames")) o->rc_frames = atoi(v);
        else if (!strcmp(a, "--warmup")) o->warmup = atoi(v);
        else if (!strcmp(a, "--step")) o->step = atof(v);
        else { fprintf(stderr, "spsw-bench: unknown option %s\n", a); return -1; }
    }
    if (o->rc_frames < 0) o->rc_frames = o->frames;
    if (!o->volume || o->views < 1 || o->frames < 1 || o->rc_frames < 1 || o->warmup < 0 ||
        !(o->step > 0)) return -1;
    return 0;
}

/* ---------------------------------------------------------------- fig8 */
typedef struct {
    double *crit, *crit_tx, *rmax, *rsum, *chain, *warp, *comp, *comp_tx;
    double *crit_cpu, *rmax_cpu, *rsum_cpu, *warp_cpu, *comp_cpu;
    double *comp_sp, *comp_sp_tx, *bytes_dense, *bytes_sparse; /* the sparse path */
    double *sw, *sw_tx, *sw_bytes, *tsrv, *tsrv_tx;              /* binary swap; the tree's hop to the server */
} series_t;

static int series_alloc(series_t *s, int n)
{
    double **f[] = {&s->crit, &s->crit_tx, &s->rmax, &s->rsum, &s->chain, &s->warp, &s->comp, &s->comp_tx,
                    &s->crit_cpu, &s->rmax_cpu, &s->rsum_cpu, &s->warp_cpu, &s->comp_cpu,
                    &s->comp_sp, &s->comp_sp_tx, &s->bytes_dense, &s->bytes_sparse,
                    &s->sw, &s->sw_tx, &s->sw_bytes, &s->tsrv, &s->tsrv_tx};
    for (size_t i = 0; i < sizeof f / sizeof f[0]; i++) {
        *f[i] = calloc((size_t)n, sizeof(double));
        if (!*f[i]) return -1;
    }
    return 0;
}

static void series_free(series_t *s)
{
    free(s->crit); free(s->crit_tx); free(s->rmax); free(s->rsum);
    free(s->chain); free(s->warp); free(s->comp); free(s->comp_tx);
    free(s->crit_cpu); free(s->rmax_cpu); free(s->rsum_cpu); free(s->warp_cpu); free(s->comp_cpu);
    free(s->comp_sp); free(s->comp_sp_tx); free(s->bytes_dense); free(s->bytes_sparse);
    free(s->sw); free(s->sw_tx); free(s->sw_bytes); free(s->tsrv); free(s->tsrv_tx);
}

typedef struct {
    const char *method, *volume;
    int dims[3];
    const char *views_note;
} ctx_t;

static void emit(const ctx_t *c, const char *exp, int image, int nodes, const char *metric,
                 const char *unit, double *v, int n, const char *extra)
{
    bench_rec_t r = {exp, c->method, c->volume, {c->dims[0], c->dims[1], c->dims[2]}, image, nodes, 1,
                     metric, unit, extra};
    bench_stat_t s;
    /* drop NaN samples (failed transfers) rather than report them */
    int m = 0;
    for (int i = 0; i < n; i++) if (!isnan(v[i])) v[m++] = v[i];
    if (m == 0) return;
    bench_stat(v, m, &s);
    bench_emit(stdout, &r, &s);
}

/* Render the boxes of one frame and merge them; fills t's timings. */
static int frame_nodes(tree_t *t, spsw_renderer_t *r, const spsw_volume_t *vol, const spsw_factor_t *f,
                       int ray, double step, int n)
{
    t->f = f;
    t->bytes_dense = t->bytes_sparse = 0;
    for (int i = 0; i < n; i++) {
        spsw_box_t b;
        spsw_rect_t fp;
        spsw_partition_box(t->p, i, &b, NULL);
        int rc = ray ? spsw_raycast_footprint(f, &b, &fp) : spsw_box_footprint(f, &b, &fp);
        if (rc < 0) return rc;
        rc = gbuf_plane(&t->leafbuf[i], &fp, &t->leaf[i]);
        if (rc < 0) return rc;
        double c0 = bench_cpu_ms(), t0 = bench_now_ms();
        rc = ray ? spsw_raycast_box(r, vol, f, &b, (float)step, &t->leaf[i])
                 : spsw_render_box(r, vol, f, &b, &t->leaf[i]);
        t->render_ms[i] = bench_now_ms() - t0;
        t->render_cpu[i] = bench_cpu_ms() - c0;
        if (rc < 0) {
            fprintf(stderr, "spsw-bench: render failed: %s\n", spsw_renderer_errmsg(r));
            return rc;
        }
    }
    int rc = tree_merge(t, 0);
    if (rc >= 0) rc = tree_sparse(t, ray, n);
    return rc < 0 ? rc : swap_sim(t, ray, n);
}

static void frame_stats(const tree_t *t, int n, series_t *s, int k)
{
    double chain, dummy;
    s->crit[k] = tree_crit(t, 0, 0, 0, 0, &chain);
    s->chain[k] = chain;
    s->crit_tx[k] = t->link && t->link->ok ? tree_crit(t, 0, 0, 1, 0, &dummy) : NAN;
    s->comp[k] = tree_crit(t, 0, 1, 0, 0, &dummy);
    s->comp_tx[k] = t->link && t->link->ok ? tree_crit(t, 0, 1, 1, 0, &dummy) : NAN;
    s->crit_cpu[k] = tree_crit(t, 0, 0, 0, 1, &dummy);
    s->comp_cpu[k] = tree_crit(t, 0, 1, 0, 1, &dummy);
    s->comp_sp[k] = tree_crit_sparse(t, 0, 0);
    s->comp_sp_tx[k] = t->link && t->link->ok ? tree_crit_sparse(t, 0, 1) : NAN;
    s->bytes_dense[k] = t->bytes_dense;
    s->bytes_sparse[k] = t->bytes_sparse;
    s->sw[k] = t->sw_ms;
    s->sw_tx[k] = t->link && t->link->ok ? t->sw_tx_ms : NAN;
    s->sw_bytes[k] = t->sw_bytes;
    s->tsrv[k] = t->tsrv_ms;
    s->tsrv_tx[k] = t->link && t->link->ok ? t->tsrv_tx_ms : NAN;
    double mx = 0, sum = 0, mxc = 0, sumc = 0;
    for (int i = 0; i < n; i++) {
        if (t->render_ms[i] > mx) mx = t->render_ms[i];
        sum += t->render_ms[i];
        if (t->render_cpu[i] > mxc) mxc = t->render_cpu[i];
        sumc += t->render_cpu[i];
    }
    s->rmax[k] = mx;
    s->rsum[k] = sum;
    s->rmax_cpu[k] = mxc;
    s->rsum_cpu[k] = sumc;
}

static void emit_series(const ctx_t *c, int image, int n, series_t *s, int frames, const char *extra)
{
    double *tmp = malloc((size_t)frames * sizeof *tmp);
    if (!tmp) return;
    /* frame time = critical path + warp */
    for (int k = 0; k < frames; k++) tmp[k] = s->crit[k] + s->warp[k];
    emit(c, "fig8", image, n, "frame_critical_path", "ms", tmp, frames, extra);
    int have_tx = !isnan(s->crit_tx[0]);
    if (have_tx) {
        for (int k = 0; k < frames; k++) tmp[k] = s->crit_tx[k] + s->warp[k];
        emit(c, "fig8", image, n, "frame_critical_path_with_loopback_transfers", "ms", tmp, frames, extra);
    }
    for (int k = 0; k < frames; k++) tmp[k] = s->crit_cpu[k] + s->warp_cpu[k];
    emit(c, "fig8", image, n, "frame_critical_path_cpu", "ms", tmp, frames, extra);
    memcpy(tmp, s->rmax_cpu, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "render_slowest_box_cpu", "ms", tmp, frames, extra);
    memcpy(tmp, s->rsum_cpu, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "render_all_boxes_serial_cpu", "ms", tmp, frames, extra);
    memcpy(tmp, s->comp_cpu, (size_t)frames * sizeof *tmp);
    emit(c, "fig9", image, n, "composite_tree_cpu", "ms", tmp, frames, extra);
    memcpy(tmp, s->rmax, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "render_slowest_box", "ms", tmp, frames, extra);
    memcpy(tmp, s->rsum, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "render_all_boxes_serial", "ms", tmp, frames, extra);
    memcpy(tmp, s->chain, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "composite_chain_on_critical_path", "ms", tmp, frames, extra);
    memcpy(tmp, s->warp, (size_t)frames * sizeof *tmp);
    emit(c, "fig8", image, n, "warp", "ms", tmp, frames, extra);
    memcpy(tmp, s->comp, (size_t)frames * sizeof *tmp);
    emit(c, "fig9", image, n, "composite_tree", "ms", tmp, frames, extra);
    if (have_tx) {
        memcpy(tmp, s->comp_tx, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "composite_tree_with_loopback_transfers", "ms", tmp, frames, extra);
        memcpy(tmp, s->comp_sp_tx, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "composite_tree_sparse_with_loopback_transfers", "ms", tmp, frames, extra);
    }
    memcpy(tmp, s->comp_sp, (size_t)frames * sizeof *tmp);
    emit(c, "fig9", image, n, "composite_tree_sparse", "ms", tmp, frames, extra);
    if (n > 1) {
        /* binary swap (its figure includes the gather at the server), and the
         * tree's path with its last hop to the server, for the comparison */
        memcpy(tmp, s->sw, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "composite_swap_sparse", "ms", tmp, frames, extra);
        for (int k = 0; k < frames; k++) tmp[k] = s->comp_sp[k] + s->tsrv[k];
        emit(c, "fig9", image, n, "composite_tree_sparse_to_server", "ms", tmp, frames, extra);
        if (have_tx) {
            memcpy(tmp, s->sw_tx, (size_t)frames * sizeof *tmp);
            emit(c, "fig9", image, n, "composite_swap_sparse_with_loopback_transfers", "ms", tmp, frames, extra);
            for (int k = 0; k < frames; k++) tmp[k] = s->comp_sp_tx[k] + s->tsrv_tx[k];
            emit(c, "fig9", image, n, "composite_tree_sparse_to_server_with_loopback_transfers", "ms", tmp, frames,
                 extra);
        }
        memcpy(tmp, s->sw_bytes, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "image_bytes_swap_sparse", "bytes", tmp, frames, extra);
        memcpy(tmp, s->bytes_dense, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "image_bytes_dense", "bytes", tmp, frames, extra);
        memcpy(tmp, s->bytes_sparse, (size_t)frames * sizeof *tmp);
        emit(c, "fig9", image, n, "image_bytes_sparse", "bytes", tmp, frames, extra);
    }
    free(tmp);
}

/* The machine's yardstick for Tm: the full-image "over" as spsw_composite_over
 * ran it when the compositing targets were set (clear the output, merge the
 * back image, merge the front one; one plain per-channel loop each, scalar).
 * The library's own merge has since been vectorised, so Tm_merge_full_image
 * measures the code as well as the machine; bounds scaled "by the same run's
 * Tm" take this one (docs/BENCH.md, Fig. 9). */
static void ref_over_full(const spsw_plane_t *front, const spsw_plane_t *back, spsw_plane_t *o)
{
    for (int y = 0; y < o->h; y++) memset(o->rgba + (size_t)y * o->stride, 0, sizeof(float) * 4 * (size_t)o->w);
    for (int y = 0; y < o->h; y++) {
        float *d = o->rgba + (size_t)y * o->stride;
        const float *s = back->rgba + (size_t)y * back->stride;
        for (int x = 0; x < o->w; x++, s += 4, d += 4) {
            const float t = 1.0f - d[3];
            d[0] += t * s[0];
            d[1] += t * s[1];
            d[2] += t * s[2];
            d[3] += t * s[3];
        }
    }
    for (int y = 0; y < o->h; y++) {
        float *d = o->rgba + (size_t)y * o->stride;
        const float *s = front->rgba + (size_t)y * front->stride;
        for (int x = 0; x < o->w; x++, s += 4, d += 4) {
            const float t = 1.0f - s[3];
            d[0] = s[0] + t * d[0];
            d[1] = s[1] + t * d[1];
            d[2] = s[2] + t * d[2];
            d[3] = s[3] + t * d[3];
        }
    }
}

/* Tm, Tx of a full w x h image, and Tset, for the Fig. 9 model. */
static void model_inputs(const ctx_t *c, link_t *link, int image, int w, int h, int reps)
{
    spsw_rect_t r = {0, 0, w, h};
    spsw_plane_t a, b, o;
    if (spsw_plane_alloc(&a, &r, NULL) < 0) return;
    if (spsw_plane_alloc(&b, &r, NULL) < 0) { spsw_plane_free(&a, NULL); return; }
    if (spsw_plane_alloc(&o, &r, NULL) < 0) { spsw_plane_free(&a, NULL); spsw_plane_free(&b, NULL); return; }
    for (size_t i = 0; i < (size_t)w * h; i++) {
        float al = (float)((i * 37) % 101) / 100.0f, bl = (float)((i * 11) % 97) / 96.0f;
        a.rgba[4 * i + 0] = a.rgba[4 * i + 1] = a.rgba[4 * i + 2] = 0.8f * al;
        a.rgba[4 * i + 3] = al;
        b.rgba[4 * i + 0] = b.rgba[4 * i + 1] = b.rgba[4 * i + 2] = 0.7f * bl;
        b.rgba[4 * i + 3] = bl;
    }
    double *v = calloc((size_t)reps, sizeof *v);
    char extra[128];
    snprintf(extra, sizeof extra, "\"pixels\": [%d, %d]", w, h);
    if (v) {
        /* the library's over, then the reference loop */
        for (int which = 0; which < 2; which++) {
            for (int k = -1; k < reps; k++) { /* (k = -1: warm) */
                double t0 = bench_now_ms();
                if (which == 0) spsw_composite_over(&a, &b, &o);
                else ref_over_full(&a, &b, &o);
                if (k >= 0) v[k] = bench_now_ms() - t0;
            }
            emit(c, "fig9", image, 2, which ? "Tm_reference_merge_full_image" : "Tm_merge_full_image", "ms", v, reps,
                 extra);
        }
        if (link && link->ok) {
            size_t bytes = (size_t)w * h * 16;
            double ping[64];
            for (int k = 0; k < 64; k++) ping[k] = link_ping(link);
            bench_stat_t ps;
            bench_stat(ping, 64, &ps);
            link_send(link, a.rgba, bytes); /* warm */
            int ok = 1;
            for (int k = 0; k < reps && ok; k++) {
                double tx = link_send(link, a.rgba, bytes);
                if (tx < 0) ok = 0;
                v[k] = tx - ps.median;
                if (v[k] < 0) v[k] = 0;
            }
            if (ok) {
                snprintf(extra, sizeof extra, "\"pixels\": [%d, %d], \"bytes\": %zu, \"transport\": \"zmq tcp loopback\"",
                         w, h, bytes);
                emit(c, "fig9", image, 2, "Tx_transfer_full_image", "ms", v, reps, extra);
            }
        }
    }
    free(v);
    spsw_plane_free(&a, NULL);
    spsw_plane_free(&b, NULL);
    spsw_plane_free(&o, NULL);
}

static void emit_tset(const ctx_t *c, link_t *link, int reps)
{
    if (!link || !link->ok) return;
    double *v = calloc((size_t)reps, sizeof *v);
    if (!v) return;
    for (int k = 0; k < 16; k++) link_ping(link);
    for (int k = 0; k < reps; k++) v[k] = link_ping(link);
    emit(c, "fig9", 0, 2, "Tset_small_message_half_round_trip", "ms", v, reps,
         "\"bytes\": 1, \"transport\": \"zmq tcp loopback\"");
    free(v);
}

static void save_image(const opts_t *o, const ctx_t *c, int n, int s, const uint8_t *px)
{
    if (!o->images) return;
    char path[1024];
    snprintf(path, sizeof path, "%s/fig8_%s_%s_n%d_%d.png", o->images, c->volume, c->method, n, s);
    for (char *p = path + strlen(o->images) + 1; *p; p++)
        if (*p == ':') *p = '-';
    spsw_write_png(path, px, s, s, 4 * (size_t)s);
}

static int run_fig8(const opts_t *o)
{
    char err[512] = "";
    spsw_volume_t *vol = NULL;
    spsw_tf_t *tf = NULL;
    spsw_renderer_t *r = NULL;
    uint8_t *px = NULL;
    tree_t *t = calloc(1, sizeof *t);
    link_t link;
    memset(&link, 0, sizeof link);
    int rc = bench_volume(&vol, o->volume, o->den, err, sizeof err);
    if (rc < 0) { fprintf(stderr, "spsw-bench: %s\n", err); free(t); return 2; }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    int maxs = 0;
    for (int i = 0; i < o->nsizes; i++) if (o->sizes[i] > maxs) maxs = o->sizes[i];
    px = malloc((size_t)maxs * maxs * 4);
    if (!t || !px || bench_tf(&tf) < 0 || spsw_renderer_create(&r, NULL) < 0) { rc = SPSW_ENOMEM; goto out; }
    spsw_shading_t sh;
    bench_shading(&sh);
    spsw_renderer_set_tf(r, tf);
    spsw_renderer_set_shading(r, &sh);
    spsw_renderer_set_ert(r, BENCH_ERT);
    spsw_renderer_set_threads(r, 1);
    const int have_link = link_open(&link) == 0;
    t->link = have_link ? &link : NULL;
    ctx_t c = {"", o->volume, {d.dims[0], d.dims[1], d.dims[2]}, NULL};
    /* strip the ":S" of quick volumes from the name in the records? keep it: dims say the size */
    fprintf(stderr, "spsw-bench: %s %dx%dx%d, zmq loopback %s\n", o->volume, d.dims[0], d.dims[1], d.dims[2],
            have_link ? "on" : "off");

    /* Fig. 9 model inputs: Tset; Tm/Tx for full base planes and full screens */
    c.method = "zmq";
    emit_tset(&c, t->link, 200);
    {
        spsw_camera_t cam;
        spsw_factor_t f;
        bench_camera(&cam, vol, 0, o->views, o->sizes[0], o->sizes[0]);
        if (spsw_factor_compute(&f, &cam, d.domain, d.spacing) == 0 && o->do_sw) {
            c.method = "shearwarp";
            model_inputs(&c, t->link, 0, f.width, f.height, 20);
        }
        if (o->do_rc) {
            c.method = "raycast";
            for (int si = 0; si < o->nsizes; si++)
                model_inputs(&c, t->link, o->sizes[si], o->sizes[si], o->sizes[si], 20);
        }
    }

    /* node counts outer, methods inner: both sides of a ratio are measured
     * close together in time */
    for (int ni = 0; ni < o->nnodes && rc >= 0; ni++) {
        for (int m = 0; m < 2 && rc >= 0; m++) {
            const int ray = m == 1;
            if ((ray && !o->do_rc) || (!ray && !o->do_sw)) continue;
            c.method = ray ? "raycast" : "shearwarp";
            const int frames = ray ? o->rc_frames : o->frames;
            const int n = o->nodes[ni];
            spsw_partition_t *p = NULL;
            rc = spsw_partition_create(&p, d.domain, n, NULL);
            if (rc < 0) { fprintf(stderr, "spsw-bench: cannot partition into %d: %s\n", n, spsw_strerror(rc)); break; }
            t->p = p;
            t->nn = spsw_partition_node_count(p);
            for (int k = 0; k < t->nn; k++) spsw_partition_node(p, k, &t->nodes[k]);
            series_t ser[MAXS];
            memset(ser, 0, sizeof ser);
            for (int si = 0; si < o->nsizes; si++)
                if (series_alloc(&ser[si], frames) < 0) rc = SPSW_ENOMEM;
            double tstart = bench_now_ms();
            if (!ray) {
                /* The base plane and every node's work do not depend on the
                 * screen size: render and merge once per view, warp per screen. */
                for (int k = -o->warmup; k < frames && rc >= 0; k++) {
                    int view = k < 0 ? bench_view_index(frames + k, frames, o->views) : bench_view_index(k, frames, o->views);
                    spsw_camera_t cam;
                    spsw_factor_t f, fs;
                    bench_camera(&cam, vol, view, o->views, o->sizes[0], o->sizes[0]);
                    rc = spsw_factor_compute(&f, &cam, d.domain, d.spacing);
                    if (rc == 0) rc = frame_nodes(t, r, vol, &f, 0, o->step, n);
                    for (int si = 0; si < o->nsizes && rc >= 0; si++) {
                        const int S = o->sizes[si];
                        bench_camera(&cam, vol, view, o->views, S, S);
                        rc = spsw_factor_compute(&fs, &cam, d.domain, d.spacing);
                        if (rc < 0) break;
                        if (fs.width != f.width || fs.height != f.height || fs.shear_u != f.shear_u ||
                            fs.shear_v != f.shear_v || fs.off_u != f.off_u || fs.off_v != f.off_v) {
                            fprintf(stderr, "spsw-bench: base plane depends on the screen size; "
                                            "cannot share the node work\n");
                            rc = SPSW_EINVAL;
                            break;
                        }
                        double c0 = bench_cpu_ms(), t0 = bench_now_ms();
                        rc = spsw_warp_cpu(&fs, &t->res[0], BG, px, S, S, 4 * (size_t)S);
                        double w = bench_now_ms() - t0, wc = bench_cpu_ms() - c0;
                        if (k >= 0) {
                            frame_stats(t, n, &ser[si], k);
                            ser[si].warp[k] = w;
                            ser[si].warp_cpu[k] = wc;
                        }
                        if (k == 0 && (ni == 0 || ni == o->nnodes - 1) && si == o->nsizes - 1) save_image(o, &c, n, S, px);
                    }
                }
            } else {
                for (int si = 0; si < o->nsizes && rc >= 0; si++) {
                    const int S = o->sizes[si];
                    for (int k = -o->warmup; k < frames && rc >= 0; k++) {
                        int view = k < 0 ? bench_view_index(frames + k, frames, o->views) : bench_view_index(k, frames, o->views);
                        spsw_camera_t cam;
                        spsw_factor_t f;
                        bench_camera(&cam, vol, view, o->views, S, S);
                        rc = spsw_factor_compute(&f, &cam, d.domain, d.spacing);
                        if (rc == 0) rc = frame_nodes(t, r, vol, &f, 1, o->step, n);
                        if (rc < 0) break;
                        double c0 = bench_cpu_ms(), t0 = bench_now_ms();
                        rc = spsw_plane_to_rgba8(&t->res[0], BG, px, S, S, 4 * (size_t)S);
                        double w = bench_now_ms() - t0, wc = bench_cpu_ms() - c0;
                        if (k >= 0) {
                            frame_stats(t, n, &ser[si], k);
                            ser[si].warp[k] = w;
                            ser[si].warp_cpu[k] = wc;
                        }
                        if (k == 0 && (ni == 0 || ni == o->nnodes - 1) && si == o->nsizes - 1) save_image(o, &c, n, S, px);
                    }
                }
            }
            if (rc >= 0) {
                for (int si = 0; si < o->nsizes; si++) {
                    char extra[256];
                    int l = snprintf(extra, sizeof extra,
                                     "\"views\": %d, \"rotation_views\": %d, \"warmup\": %d, \"ert\": %.2f",
                                     frames < o->views ? frames : o->views, o->views, o->warmup,
                                     (double)BENCH_ERT);
                    if (ray && l > 0 && (size_t)l < sizeof extra)
                        snprintf(extra + l, sizeof extra - (size_t)l, ", \"step\": %.3g", o->step);
                    emit_series(&c, o->sizes[si], n, &ser[si], frames, extra);
                }
                fprintf(stderr, "spsw-bench: %s %s n=%d: %d frames in %.1f s\n", o->volume, c.method, n, frames,
                        (bench_now_ms() - tstart) / 1000.0);
            }
            for (int si = 0; si < o->nsizes; si++) series_free(&ser[si]);
            spsw_partition_destroy(p);
            t->p = NULL;
        }
    }
out:
    if (rc < 0) fprintf(stderr, "spsw-bench: failed: %s\n", spsw_strerror(rc));
    link_close(&link);
    if (t) {
        for (int i = 0; i < MAXN; i++) free(t->leafbuf[i].buf);
        for (int i = 0; i < 2 * MAXN; i++) free(t->nodebuf[i].buf);
        for (int i = 0; i < 2 * MAXN; i++) free(t->spbuf[i].buf);
        free(t->enc);
        free(t->enc2);
        free(t->keep);
        for (int i = 0; i < MAXN; i++) free(t->swbuf[i].buf);
        free(t->finbuf.buf);
        free(t);
    }
    free(px);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
    return rc < 0 ? 1 : 0;
}

static int run_writevol(const opts_t *o)
{
    char err[512] = "";
    spsw_volume_t *vol = NULL;
    if (!o->out) { usage(); return 2; }
    int rc = bench_volume(&vol, o->volume, o->den, err, sizeof err);
    if (rc < 0) { fprintf(stderr, "spsw-bench: %s\n", err); return 2; }
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    size_t bytes = (size_t)d.dims[0] * d.dims[1] * d.dims[2] * spsw_dtype_size(d.dtype);
    FILE *f = fopen(o->out, "wb");
    int ok = f && fwrite(d.data, 1, bytes, f) == bytes;
    if (f && fclose(f) != 0) ok = 0;
    if (!ok) fprintf(stderr, "spsw-bench: cannot write %s: %s\n", o->out, strerror(errno));
    else
        printf("{\"volume\": \"%s\", \"path\": \"%s\", \"dims\": [%d, %d, %d], \"dtype\": \"u8\", "
               "\"spacing\": [%.9g, %.9g, %.9g]}\n",
               o->volume, o->out, d.dims[0], d.dims[1], d.dims[2], d.spacing[0], d.spacing[1], d.spacing[2]);
    spsw_volume_destroy(vol);
    return ok ? 0 : 1;
}

/* spsw-bench boxes X,Y,Z N: the ghost box of each box of the server's
 * partition (spsw_partition_create), i.e. what each node holds. */
static int run_boxes(int argc, char **argv)
{
    int dims[3], n;
    if (argc != 4 || bench_parse_ints(argv[2], dims, 3) != 3 || (n = atoi(argv[3])) < 1) {
        usage();
        return 2;
    }
    spsw_partition_t *p = NULL;
    int rc = spsw_partition_create(&p, dims, n, NULL);
    if (rc < 0) {
        fprintf(stderr, "spsw-bench: cannot partition %dx%dx%d into %d: %s\n", dims[0], dims[1], dims[2], n,
                spsw_strerror(rc));
        return 2;
    }
    printf("{\"dims\": [%d, %d, %d], \"nodes\": %d, \"ghost_voxels\": [", dims[0], dims[1], dims[2], n);
    for (int i = 0; i < n; i++) {
        spsw_box_t owned, ghost;
        spsw_partition_box(p, i, &owned, &ghost);
        printf("%s%llu", i ? ", " : "", (unsigned long long)(ghost.hi[0] - ghost.lo[0]) *
                                            (unsigned long long)(ghost.hi[1] - ghost.lo[1]) *
                                            (unsigned long long)(ghost.hi[2] - ghost.lo[2]));
    }
    printf("]}\n");
    spsw_partition_destroy(p);
    return 0;
}

int main(int argc, char **argv)
{
    opts_t o;
    if (argc >= 2 && !strcmp(argv[1], "boxes")) return run_boxes(argc, argv);
    if (argc < 2 || parse(argc, argv, &o) < 0) {
        usage();
        return 2;
    }
    if (!strcmp(argv[1], "fig8")) return run_fig8(&o);
    if (!strcmp(argv[1], "writevol")) return run_writevol(&o);
    usage();
    return 2;
}
