/*
 * spsw-mpi-render — the paper's pipeline on MPI ranks alone: no ZeroMQ, no
 * server.  Rank i renders box i of a partition into as many boxes as there
 * are ranks, the ranks composite along the kd tree by the core's schedule
 * (spsw_partition_schedule: who merges whose image, in which order),
 * sending sparse images (spsw_plane_encode_sparse) merged straight from
 * the message (spsw_plane_merge_sparse); the rank that holds the root's
 * image warps it and writes the picture.
 *
 *   mpirun -np 4 spsw-mpi-render --volume brainsmall.den --out head.png
 *
 * The path for clusters whose ranks cannot open TCP ports to each other.
 * Every rank reads the volume file (each renders only its box).  The image
 * equals spsw-render --parts N with the same options (tests/mpi/).
 */
#include <mpi.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli_common.h"

enum { M_OUT = 1, M_FRAMES, M_ROTATE, M_COMPOSITING };
#define TAG_IMAGE 71
#define TAG_FOLD 72
#define TAG_SWAP 73
#define TAG_GATHER 74

static const spsw_cli_opt_t mpi_opts[] = {
    SPSW_CLI_HEADING("Output:"),
    {"out", "FILE", M_OUT, SPSW_CLI_PATTERN_HELP},
    {"frames", "N", M_FRAMES, "render N frames, the camera turning by --rotate between them (default 1)"},
    {"rotate", "DEG", M_ROTATE, "azimuth step between frames in degrees (default 10)"},
    {"compositing", "tree|swap", M_COMPOSITING,
     "tree: the paper's binary tree (default); swap: binary swap, every rank\n"
     "compositing half of its region with a partner each round, the pieces\n"
     "gathered on rank 0 (spsw_partition_swap_schedule; the same image)"},
    SPSW_CLI_END};

typedef struct margs {
    spsw_cli_t *c;
    int frames;
    double rotate;
    int swap;
} margs_t;

static int handle_mpi_opt(void *user, int id, const char *v)
{
    margs_t *a = user;
    switch (id) {
    case M_OUT: a->c->out = v; return 0;
    case M_FRAMES: return spsw_cli_parse_int(v, 1, 100000, &a->frames);
    case M_ROTATE: return spsw_cli_parse_double(v, &a->rotate);
    case M_COMPOSITING:
        if (!strcmp(v, "tree")) a->swap = 0;
        else if (!strcmp(v, "swap")) a->swap = 1;
        else return -1;
        return 0;
    }
    return 1;
}

/* Everything a rank holds across frames. */
typedef struct rank {
    int rank, size;
    spsw_volume_t *vol;
    spsw_tf_t *tf;
    spsw_renderer_t *r;
    spsw_partition_t *part;
    spsw_schedule_t sched;
    spsw_swap_schedule_t swap;
    spsw_box_t box;
    spsw_plane_t own, acc;
    uint8_t *buf;
    size_t cap;
    double render_ms, merge_ms, wait_ms;
    unsigned long long sent_sparse, sent_dense;
} rank_t;

static int footprint(const spsw_cli_t *c, const spsw_factor_t *f, const spsw_box_t *b, spsw_rect_t *out)
{
    return c->method == SPSW_RAYCAST ? spsw_raycast_footprint(f, b, out) : spsw_box_footprint(f, b, out);
}

/* p gets the rect (zeroed), reusing its memory when large enough. */
static int plane_fit(spsw_plane_t *p, const spsw_rect_t *r)
{
    const size_t need = 4 * (size_t)r->w * (size_t)r->h, have = 4 * (size_t)p->w * (size_t)p->h;
    if (need > have || !p->rgba) {
        spsw_plane_free(p, NULL);
        return spsw_plane_alloc(p, r, NULL);
    }
    p->x = r->x;
    p->y = r->y;
    p->w = r->w;
    p->h = r->h;
    p->stride = 4 * (size_t)r->w;
    spsw_plane_clear(p);
    return 0;
}

static int need_buf(rank_t *k, size_t n)
{
    if (n <= k->cap) return 0;
    uint8_t *b = realloc(k->buf, n);
    if (!b) return -1;
    k->buf = b;
    k->cap = n;
    return 0;
}

/* Receive the image of subtree `child` from rank `from` and merge it into
 * acc (skip the merge when `drain`: this rank has failed already, but every
 * scheduled message is still received, so no sender blocks).  The message
 * is 4 int32 (its rect; w < 0: the sender failed) and the sparse encoding;
 * its size is bounded by what that subtree's footprint can take. */
static int receive_merge(const spsw_cli_t *c, rank_t *k, const spsw_factor_t *f, const spsw_merge_step_t *m,
                         int drain)
{
    spsw_box_t sb;
    spsw_rect_t expect;
    if (spsw_partition_subtree_box(k->part, m->child, &sb) < 0 || footprint(c, f, &sb, &expect) < 0) return -1;
    const size_t bound = 16 + spsw_plane_sparse_bound(expect.w, expect.h);
    double t0 = spsw_cli_now_ms();
    MPI_Status st;
    MPI_Probe(m->from, TAG_IMAGE, MPI_COMM_WORLD, &st);
    int count;
    MPI_Get_count(&st, MPI_BYTE, &count);
    if (count < 16 || (size_t)count > bound || need_buf(k, (size_t)count) < 0) {
        spsw_cli_error("rank %d: image of %d bytes from rank %d (expected 16..%zu)", k->rank, count, m->from, bound);
        uint8_t none[16]; /* consume it (MPI_ERR_TRUNCATE, returned: see MPI_ERRORS_RETURN in main) */
        MPI_Recv(none, (int)sizeof none, MPI_BYTE, m->from, TAG_IMAGE, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        return -1;
    }
    MPI_Recv(k->buf, count, MPI_BYTE, m->from, TAG_IMAGE, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    double t1 = spsw_cli_now_ms();
    int32_t h[4];
    memcpy(h, k->buf, sizeof h);
    if (h[2] < 0) return -1; /* the sender failed and said so */
    if (drain) return -1;
    const spsw_rect_t rect = {h[0], h[1], h[2], h[3]};
    const int in_front = spsw_partition_front_child(k->part, m->kdnode, f) == 1;
    int rc = spsw_plane_merge_sparse(&k->acc, &rect, k->buf + 16, (size_t)count - 16, in_front,
                                     spsw_renderer_get_mode(k->r));
    if (rc < 0) {
        spsw_cli_error("rank %d: image from rank %d refused: %s", k->rank, m->from, spsw_strerror(rc));
        return -1;
    }
    k->wait_ms += t1 - t0;
    k->merge_ms += spsw_cli_now_ms() - t1;
    return 0;
}

/* Tell the target this subtree's image will not come (w = h = -1). */
static void send_failure(rank_t *k)
{
    const int32_t h[4] = {0, 0, -1, -1};
    MPI_Send(h, (int)sizeof h, MPI_BYTE, k->sched.target, TAG_IMAGE, MPI_COMM_WORLD);
}

static int send_image(rank_t *k)
{
    const spsw_plane_t *a = &k->acc;
    const size_t bound = 16 + spsw_plane_sparse_bound(a->w, a->h);
    if (need_buf(k, bound) < 0) {
        send_failure(k);
        return -1;
    }
    const int32_t h[4] = {a->x, a->y, a->w, a->h};
    memcpy(k->buf, h, sizeof h);
    size_t len = 0;
    if (spsw_plane_encode_sparse(a, k->buf + 16, k->cap - 16, &len) < 0 || len + 16 > (size_t)INT32_MAX) {
        send_failure(k);
        return -1;
    }
    MPI_Send(k->buf, (int)(len + 16), MPI_BYTE, k->sched.target, TAG_IMAGE, MPI_COMM_WORLD);
    k->sent_sparse += len + 16;
    k->sent_dense += 16 + 16ull * (size_t)a->w * (size_t)a->h;
    return 0;
}

/* Render this rank's box into acc (sized for the subtree it sends). */
static int render_own(const spsw_cli_t *c, rank_t *k, const spsw_factor_t *f)
{
    spsw_box_t tb;
    spsw_rect_t fa, fo;
    if (spsw_partition_subtree_box(k->part, k->sched.target_kdnode, &tb) < 0 || footprint(c, f, &tb, &fa) < 0 ||
        footprint(c, f, &k->box, &fo) < 0 || plane_fit(&k->acc, &fa) < 0 || plane_fit(&k->own, &fo) < 0)
        return -1;
    double t0 = spsw_cli_now_ms();
    int rc = c->method == SPSW_RAYCAST ? spsw_raycast_box(k->r, k->vol, f, &k->box, c->step, &k->own)
                                       : spsw_render_box(k->r, k->vol, f, &k->box, &k->own);
    if (rc < 0) {
        spsw_cli_error("rank %d: render failed: %s", k->rank, spsw_renderer_errmsg(k->r));
        return -1;
    }
    k->render_ms += spsw_cli_now_ms() - t0;
    return spsw_plane_merge_mode(&k->acc, &k->own, 0, spsw_renderer_get_mode(k->r)) < 0 ? -1 : 0;
}

/* The root's image: finish a projection, warp, write. */
static int write_final(const spsw_cli_t *c, rank_t *k, const spsw_factor_t *f, const char *path)
{
    spsw_plane_project_finish(&k->acc, spsw_renderer_get_mode(k->r), k->tf);
    uint8_t *px = malloc((size_t)c->width * c->height * 4);
    if (!px) return -1;
    const size_t stride = (size_t)c->width * 4;
    int rc = c->method == SPSW_RAYCAST ? spsw_plane_to_rgba8(&k->acc, c->background, px, c->width, c->height, stride)
                                       : spsw_warp_cpu(f, &k->acc, c->background, px, c->width, c->height, stride);
    if (rc == 0) rc = spsw_cli_write_image(path, px, c->width, c->height, stride);
    free(px);
    return rc < 0 ? -1 : 0;
}

/* The frame's factorisation (shear-warp: at --supersample). */
static int factor_of(const spsw_cli_t *c, const rank_t *k, const spsw_camera_t *cam, spsw_factor_t *f)
{
    spsw_volume_desc_t d;
    spsw_volume_get_desc(k->vol, &d);
    const int ss = c->method == SPSW_SHEARWARP ? c->supersample : 1;
    return spsw_factor_compute_supersampled(f, cam, d.domain, d.spacing, ss);
}

/* One frame on this rank; the final rank also warps and writes.  0 or -1.
 * A rank that fails still receives every scheduled image and tells its
 * target, so no rank waits for ever. */
static int frame(const spsw_cli_t *c, rank_t *k, const spsw_camera_t *cam, const char *path)
{
    spsw_factor_t f;
    int bad = factor_of(c, k, cam, &f) < 0;
    if (bad) spsw_cli_error("cannot factor the view");
    if (!bad) bad = render_own(c, k, &f) < 0;
    for (int i = 0; i < k->sched.nmerge; i++)
        if (receive_merge(c, k, &f, &k->sched.merge[i], bad) < 0) bad = 1;
    if (k->sched.target >= 0) {
        if (bad) {
            send_failure(k);
            return -1;
        }
        return send_image(k);
    }
    return bad ? -1 : write_final(c, k, &f, path);
}

/* ---- binary swap (--compositing swap) */

/* The part `r` of the accumulator (which covers `whole`) as a plane view. */
static spsw_plane_t view_of(const spsw_plane_t *acc, const spsw_rect_t *r)
{
    spsw_plane_t v = {r->x, r->y, r->w, r->h, acc->stride, NULL};
    if (r->w > 0 && r->h > 0)
        v.rgba = acc->rgba + (size_t)(r->y - acc->y) * acc->stride + 4 * (size_t)(r->x - acc->x);
    return v;
}

/* Encode part r of acc into k->buf: 16 bytes (the rect; w = -1 when `bad`)
 * then the encoding.  The message length, or -1. */
static long long encode_part(rank_t *k, const spsw_rect_t *r, int bad)
{
    const size_t bound = 16 + spsw_plane_sparse_bound(r->w, r->h);
    if (need_buf(k, bound) < 0) return -1;
    const int32_t h[4] = {r->x, r->y, bad ? -1 : r->w, bad ? -1 : r->h};
    memcpy(k->buf, h, sizeof h);
    if (bad) return 16;
    const spsw_plane_t v = view_of(&k->acc, r);
    size_t len = 0;
    if (spsw_plane_encode_sparse(&v, k->buf + 16, k->cap - 16, &len) < 0) return -1;
    k->sent_sparse += len + 16;
    k->sent_dense += 16 + 16ull * (size_t)r->w * (size_t)r->h;
    return (long long)(len + 16);
}

/* Merge a received part (16-byte rect, encoding) into acc; -1 if the peer
 * failed or the part is not the expected rect. */
static int merge_part(rank_t *k, const uint8_t *m, long long len, const spsw_rect_t *expect, int in_front)
{
    if (len < 16) return -1;
    int32_t h[4];
    memcpy(h, m, sizeof h);
    if (h[2] < 0) return -1;
    const spsw_rect_t r = {h[0], h[1], h[2], h[3]};
    if (memcmp(&r, expect, sizeof r)) return -1;
    return spsw_plane_merge_sparse(&k->acc, &r, m + 16, (size_t)(len - 16), in_front,
                                   spsw_renderer_get_mode(k->r)) < 0 ? -1 : 0;
}

/* One frame by binary swap; rank 0 gathers the pieces and writes. */
static int frame_swap(const spsw_cli_t *c, rank_t *k, const spsw_camera_t *cam, const char *path)
{
    const spsw_swap_schedule_t *s = &k->swap;
    if (s->nrounds < 0) {
        spsw_cli_error("--compositing swap needs a balanced kd tree (spsw_partition_create's)");
        return -1;
    }
    spsw_factor_t f;
    int bad = factor_of(c, k, cam, &f) < 0;
    spsw_box_t all;
    spsw_rect_t whole = {0, 0, 0, 0};
    if (!bad) bad = spsw_partition_subtree_box(k->part, 0, &all) < 0 || footprint(c, &f, &all, &whole) < 0 ||
                    plane_fit(&k->acc, &whole) < 0;
    if (!bad) {
        double t0 = spsw_cli_now_ms();
        int rc = c->method == SPSW_RAYCAST ? spsw_raycast_box(k->r, k->vol, &f, &k->box, c->step, &k->acc)
                                           : spsw_render_box(k->r, k->vol, &f, &k->box, &k->acc);
        if (rc < 0) {
            spsw_cli_error("rank %d: render failed: %s", k->rank, spsw_renderer_errmsg(k->r));
            bad = 1;
        }
        k->render_ms += spsw_cli_now_ms() - t0;
    }
    const double t1 = spsw_cli_now_ms();
    if (s->fold_to >= 0) { /* the whole image to the sibling; no further part */
        long long n = encode_part(k, &whole, bad);
        if (n < 0) n = encode_part(k, &whole, 1);
        MPI_Send(k->buf, (int)n, MPI_BYTE, s->fold_to, TAG_FOLD, MPI_COMM_WORLD);
        return bad ? -1 : 0;
    }
    uint8_t *rb = NULL;
    size_t rcap = 0;
    if (s->fold_from >= 0) {
        MPI_Status st;
        int count;
        MPI_Probe(s->fold_from, TAG_FOLD, MPI_COMM_WORLD, &st);
        MPI_Get_count(&st, MPI_BYTE, &count);
        rb = malloc(count > 0 ? (size_t)count : 1);
        rcap = count > 0 ? (size_t)count : 1;
        MPI_Recv(rb, count, MPI_BYTE, s->fold_from, TAG_FOLD, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        const int in_front = spsw_partition_front_child(k->part, s->fold_kdnode, &f) == 1;
        if (!bad && merge_part(k, rb, count, &whole, in_front) < 0) bad = 1;
    }
    for (int i = 0; i < s->nrounds; i++) {
        const spsw_swap_round_t *rd = &s->round[i];
        spsw_rect_t reg, mine, theirs;
        spsw_swap_region(s, &whole, i, &reg);
        spsw_rect_half(&reg, rd->keep, &mine);
        spsw_rect_half(&reg, 1 - rd->keep, &theirs);
        long long n = encode_part(k, &theirs, bad);
        if (n < 0) {
            bad = 1;
            n = encode_part(k, &theirs, 1);
        }
        /* sizes first, then the parts, both ways at once (no send waits on a send) */
        long long rn = 0;
        MPI_Sendrecv(&n, 1, MPI_LONG_LONG, rd->partner, TAG_SWAP, &rn, 1, MPI_LONG_LONG, rd->partner, TAG_SWAP,
                     MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        const size_t want = (size_t)(rn > 0 ? rn : 1);
        if (want > rcap) {
            uint8_t *nb = realloc(rb, want);
            if (!nb) {
                free(rb);
                return -1;
            }
            rb = nb;
            rcap = want;
        }
        MPI_Sendrecv(k->buf, (int)n, MPI_BYTE, rd->partner, TAG_SWAP, rb, (int)rn, MPI_BYTE, rd->partner, TAG_SWAP,
                     MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        const int in_front = spsw_partition_front_child(k->part, rd->kdnode, &f) == 1 - rd->keep;
        if (!bad && merge_part(k, rb, rn, &mine, in_front) < 0) bad = 1;
    }
    spsw_rect_t piece;
    spsw_swap_region(s, &whole, s->nrounds, &piece);
    int rc = bad ? -1 : 0;
    if (k->rank != 0) {
        long long n = encode_part(k, &piece, bad);
        if (n < 0) n = encode_part(k, &piece, 1);
        MPI_Send(k->buf, (int)n, MPI_BYTE, 0, TAG_GATHER, MPI_COMM_WORLD);
    } else {
        /* rank 0 (box 0: the leftmost leaf, never folded away): the pieces
         * are disjoint; each goes into the cleared final plane as a copy */
        spsw_plane_t fin;
        memset(&fin, 0, sizeof fin);
        if (spsw_plane_alloc(&fin, &whole, NULL) < 0) rc = -1;
        const spsw_plane_t mine = view_of(&k->acc, &piece);
        if (rc == 0 && !bad && piece.w > 0 && piece.h > 0) spsw_plane_merge(&fin, &mine, 0);
        for (int got = 1; got < s->pieces; got++) {
            MPI_Status st;
            int count;
            MPI_Probe(MPI_ANY_SOURCE, TAG_GATHER, MPI_COMM_WORLD, &st);
            MPI_Get_count(&st, MPI_BYTE, &count);
            const size_t want = (size_t)(count > 0 ? count : 1);
            if (want > rcap) {
                uint8_t *nb = realloc(rb, want);
                if (!nb) {
                    rc = -1;
                    break;
                }
                rb = nb;
                rcap = want;
            }
            MPI_Recv(rb, count, MPI_BYTE, st.MPI_SOURCE, TAG_GATHER, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
            int32_t h[4];
            if (count < 16) { rc = -1; continue; }
            memcpy(h, rb, sizeof h);
            const spsw_rect_t r = {h[0], h[1], h[2], h[3]};
            if (h[2] < 0 || spsw_plane_merge_sparse(&fin, &r, rb + 16, (size_t)count - 16, 0,
                                                    spsw_renderer_get_mode(k->r)) < 0)
                rc = -1;
        }
        k->merge_ms += spsw_cli_now_ms() - t1;
        if (rc == 0) {
            spsw_plane_t keep = k->acc;
            k->acc = fin;
            rc = write_final(c, k, &f, path);
            k->acc = keep;
        }
        spsw_plane_free(&fin, NULL);
    }
    free(rb);
    return rc;
}

static int setup(spsw_cli_t *c, rank_t *k)
{
    if (spsw_cli_load_volume(c, &k->vol) < 0 || spsw_cli_load_tf(c, k->vol, &k->tf) < 0) return -1;
    if (c->fit && spsw_volume_visible_box(k->vol, k->tf, &c->fit_box) == SPSW_ERANGE)
        spsw_cli_warning("--fit: the transfer function makes no voxel visible; framing the whole volume");
    if (spsw_renderer_create(&k->r, NULL) < 0) return -1;
    spsw_shading_t sh;
    spsw_cli_shading(c, &sh);
    spsw_renderer_set_tf(k->r, k->tf);
    spsw_renderer_set_shading(k->r, &sh);
    spsw_renderer_set_ert(k->r, c->ert);
    spsw_renderer_set_mode(k->r, c->mode);
    spsw_renderer_set_threads(k->r, c->threads);
    spsw_cli_apply_clip(c, k->r);
    spsw_volume_desc_t d;
    spsw_volume_get_desc(k->vol, &d);
    /* as spsw_render_image: the ranks' boxes tile the crop (or the domain) */
    spsw_box_t region = {{0, 0, 0}, {d.domain[0], d.domain[1], d.domain[2]}};
    if (c->has_crop)
        for (int a = 0; a < 3; a++) {
            if (c->crop.lo[a] > region.lo[a]) region.lo[a] = c->crop.lo[a];
            if (c->crop.hi[a] < region.hi[a]) region.hi[a] = c->crop.hi[a];
        }
    int rc = spsw_partition_create_region(&k->part, d.domain, &region, k->size, NULL);
    if (rc < 0) {
        spsw_cli_error("cannot partition the %s into %d boxes: %s", c->has_crop ? "crop" : "domain", k->size,
                       spsw_strerror(rc));
        return -1;
    }
    if (spsw_partition_box(k->part, k->rank, &k->box, NULL) < 0 ||
        spsw_partition_schedule(k->part, k->rank, &k->sched) < 0)
        return -1;
    if (spsw_partition_swap_schedule(k->part, k->rank, &k->swap) < 0) k->swap.nrounds = -1; /* tree only */
    return 0;
}

int main(int argc, char **argv)
{
    spsw_cli_t c;
    spsw_cli_defaults(&c);
    margs_t ma = {&c, 1, 10.0, 0};
    const spsw_cli_group_t groups[] = {{mpi_opts, handle_mpi_opt, &ma}, SPSW_CLI_VOLUME_GROUPS(&c)};
    const spsw_cli_prog_t prog = {
        "spsw-mpi-render",
        "(--volume PATH | --synthetic NAME[:N]) [options] --out FILE   (under mpirun -np N)",
        "Renders a volume on MPI ranks, one box each, and composites the partial\n"
        "images along the kd tree with MPI messages (sparse images); no ZeroMQ.",
        "--parts is the number of ranks; --warp is the CPU warp.\n"
        "Exit status: 0 success, 2 bad arguments or input, 1 rendering or writing failure.",
        groups, (int)(sizeof groups / sizeof groups[0])};
    if (spsw_cli_wants_info(argc, argv)) { /* --help / --version without mpirun */
        int pr = spsw_cli_parse(&prog, argc, argv);
        return pr == SPSW_CLI_DONE ? 0 : pr;
    }
    MPI_Init(&argc, &argv);
    /* a bad message is an error this program reports, not an abort */
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    rank_t k;
    memset(&k, 0, sizeof k);
    MPI_Comm_rank(MPI_COMM_WORLD, &k.rank);
    MPI_Comm_size(MPI_COMM_WORLD, &k.size);
    if (k.rank != 0) spsw_cli_set_quiet(1);
    int status = spsw_cli_parse(&prog, argc, argv);
    if (status == 0 && spsw_cli_validate(&c) < 0) status = SPSW_CLI_EXIT_USAGE;
    if (status == 0 && !c.out) {
        spsw_cli_error("--out FILE is required");
        status = SPSW_CLI_EXIT_USAGE;
    }
    int nconv = 0;
    if (status == 0 && (spsw_cli_check_image_path("--out", c.out) < 0 || spsw_cli_frame_pattern(c.out, &nconv) < 0))
        status = SPSW_CLI_EXIT_USAGE;
    if (status == 0 && ma.frames > 1 && nconv == 0) {
        spsw_cli_error("--frames %d needs a frame number in --out (e.g. frame%%03d.png)", ma.frames);
        status = SPSW_CLI_EXIT_USAGE;
    }
    int ok = status == 0 && setup(&c, &k) == 0, all_ok;
    MPI_Allreduce(&ok, &all_ok, 1, MPI_INT, MPI_LAND, MPI_COMM_WORLD);
    if (!all_ok) {
        if (status == 0) status = SPSW_CLI_EXIT_USAGE;
    } else {
        for (int fr = 0; fr < ma.frames && status == 0; fr++) {
            spsw_camera_t cam;
            char path[4096];
            if (spsw_cli_camera(&c, k.vol, c.azimuth + fr * ma.rotate, &cam) < 0 ||
                spsw_cli_frame_path(path, sizeof path, c.out, fr) < 0) {
                status = SPSW_CLI_EXIT_USAGE;
                break;
            }
            if ((ma.swap ? frame_swap(&c, &k, &cam, path) : frame(&c, &k, &cam, path)) < 0) status = 1;
        }
        double t[3] = {k.render_ms, k.merge_ms, k.wait_ms}, tmax[3];
        unsigned long long b[2] = {k.sent_sparse, k.sent_dense}, bsum[2];
        MPI_Reduce(t, tmax, 3, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
        MPI_Reduce(b, bsum, 2, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
        if (c.stats && k.rank == 0)
            fprintf(stderr,
                    "stats: ranks=%d frames=%d render=%.2fms merge=%.2fms wait=%.2fms (per frame, slowest rank) "
                    "bytes sent=%llu sparse, %llu dense (%.1f%%)\n",
                    k.size, ma.frames, tmax[0] / ma.frames, tmax[1] / ma.frames, tmax[2] / ma.frames, bsum[0],
                    bsum[1], bsum[1] ? 100.0 * (double)bsum[0] / (double)bsum[1] : 100.0);
    }
    int worst;
    MPI_Allreduce(&status, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    spsw_plane_free(&k.own, NULL);
    spsw_plane_free(&k.acc, NULL);
    free(k.buf);
    spsw_partition_destroy(k.part);
    spsw_renderer_destroy(k.r);
    spsw_tf_destroy(k.tf);
    spsw_volume_destroy(k.vol);
    MPI_Finalize();
    return worst;
}
