/* The compositing schedule (spsw_partition_schedule & co.): structure, and
 * executing it box by box — as the nodes do, each merging only what the
 * schedule names — gives the image spsw_composite_tree gives, for every
 * view's BSP order, kd partitions of 1..24 boxes and box decompositions. */
#include "testutil.h"

/* A deterministic partial image per box: its footprint, pseudo-random
 * premultiplied pixels. */
static void fill_planes(const spsw_partition_t *p, const spsw_factor_t *f, spsw_plane_t *pl, unsigned seed)
{
    const int n = spsw_partition_count(p);
    for (int i = 0; i < n; i++) {
        spsw_box_t b;
        spsw_rect_t fp;
        assert_int_equal(spsw_partition_box(p, i, &b, NULL), 0);
        assert_int_equal(spsw_box_footprint(f, &b, &fp), 0);
        assert_int_equal(spsw_plane_alloc(&pl[i], &fp, NULL), 0);
        for (int y = 0; y < pl[i].h; y++)
            for (int x = 0; x < pl[i].w; x++) {
                float *px = pl[i].rgba + (size_t)y * pl[i].stride + 4 * (size_t)x;
                seed = seed * 1103515245u + 12345u;
                float a = (float)((seed >> 8) & 1023) / 1023.0f;
                for (int c = 0; c < 3; c++) {
                    seed = seed * 1103515245u + 12345u;
                    px[c] = a * (float)((seed >> 8) & 255) / 255.0f;
                }
                px[3] = a;
            }
    }
}

/* Run every box's schedule: a box's image is its own plane, merged with
 * what arrives, in schedule order; arrivals come from the boxes that the
 * schedule says send to it.  Returns the root representative's image. */
static void run_schedule(const spsw_partition_t *p, const spsw_factor_t *f, const spsw_plane_t *pl,
                         spsw_plane_t *result)
{
    const int n = spsw_partition_count(p);
    spsw_schedule_t *sc = calloc((size_t)n, sizeof *sc);
    spsw_plane_t *acc = calloc((size_t)n, sizeof *acc);
    int *done = calloc((size_t)n, sizeof *done);
    assert_non_null(sc);
    assert_non_null(acc);
    assert_non_null(done);
    int roots = 0, root = -1;
    for (int i = 0; i < n; i++) {
        assert_int_equal(spsw_partition_schedule(p, i, &sc[i]), 0);
        assert_int_equal(sc[i].box, i);
        spsw_rect_t r = {pl[i].x, pl[i].y, pl[i].w, pl[i].h};
        assert_int_equal(spsw_plane_alloc(&acc[i], &r, NULL), 0);
        assert_int_equal(spsw_plane_merge(&acc[i], &pl[i], 1), 0);
        if (sc[i].target < 0) {
            roots++;
            root = i;
            assert_int_equal(sc[i].target_kdnode, 0);
        }
    }
    assert_int_equal(roots, 1);
    /* each sender is named by exactly one merge of its target */
    for (int i = 0; i < n; i++) {
        if (sc[i].target < 0) continue;
        const spsw_schedule_t *t = &sc[sc[i].target];
        int named = 0;
        for (int m = 0; m < t->nmerge; m++)
            if (t->merge[m].from == i) {
                assert_int_equal(t->merge[m].child, sc[i].target_kdnode);
                named++;
            }
        assert_int_equal(named, 1);
    }
    /* execute: repeatedly let any box whose next sender is done merge */
    int *step = calloc((size_t)n, sizeof *step);
    assert_non_null(step);
    for (int progress = 1; progress;) {
        progress = 0;
        for (int i = 0; i < n; i++) {
            if (done[i]) continue;
            while (step[i] < sc[i].nmerge && done[sc[i].merge[step[i]].from]) {
                const spsw_merge_step_t *m = &sc[i].merge[step[i]];
                const spsw_plane_t *in = &acc[m->from];
                spsw_rect_t ra = {acc[i].x, acc[i].y, acc[i].w, acc[i].h}, rb = {in->x, in->y, in->w, in->h}, u;
                spsw_rect_union(&ra, &rb, &u);
                spsw_plane_t out;
                assert_int_equal(spsw_plane_alloc(&out, &u, NULL), 0);
                /* our image is always the child[0] subtree of m->kdnode */
                if (spsw_partition_front_child(p, m->kdnode, f) == 1)
                    assert_int_equal(spsw_composite_over(in, &acc[i], &out), 0);
                else
                    assert_int_equal(spsw_composite_over(&acc[i], in, &out), 0);
                spsw_plane_free(&acc[i], NULL);
                acc[i] = out;
                step[i]++;
                progress = 1;
            }
            if (step[i] == sc[i].nmerge) {
                done[i] = 1;
                progress = 1;
            }
        }
    }
    for (int i = 0; i < n; i++) assert_true(done[i]);
    *result = acc[root];
    for (int i = 0; i < n; i++)
        if (i != root) spsw_plane_free(&acc[i], NULL);
    free(step);
    free(done);
    free(acc);
    free(sc);
}

static void check_partition(const spsw_partition_t *p, const int domain[3])
{
    const int n = spsw_partition_count(p), nk = spsw_partition_node_count(p);
    /* subtree boxes: the root is the domain, a leaf is its box, an internal
     * node is its children's union cut at its plane */
    for (int k = 0; k < nk; k++) {
        spsw_kdnode_t nd;
        spsw_box_t sb;
        assert_int_equal(spsw_partition_node(p, k, &nd), 0);
        assert_int_equal(spsw_partition_subtree_box(p, k, &sb), 0);
        if (k == 0)
            for (int d = 0; d < 3; d++) {
                assert_int_equal(sb.lo[d], 0);
                assert_int_equal(sb.hi[d], domain[d]);
            }
        if (nd.child[0] < 0) {
            spsw_box_t b;
            assert_int_equal(spsw_partition_box(p, nd.box, &b, NULL), 0);
            assert_memory_equal(&b, &sb, sizeof b);
            assert_int_equal(spsw_partition_representative(p, k), nd.box);
        } else {
            spsw_box_t a, c;
            assert_int_equal(spsw_partition_subtree_box(p, nd.child[0], &a), 0);
            assert_int_equal(spsw_partition_subtree_box(p, nd.child[1], &c), 0);
            assert_int_equal(a.hi[nd.axis], nd.cut);
            assert_int_equal(c.lo[nd.axis], nd.cut);
            assert_int_equal(a.lo[nd.axis], sb.lo[nd.axis]);
            assert_int_equal(c.hi[nd.axis], sb.hi[nd.axis]);
            assert_int_equal(spsw_partition_representative(p, k), spsw_partition_representative(p, nd.child[0]));
        }
    }
    int merges = 0;
    for (int i = 0; i < n; i++) {
        spsw_schedule_t s;
        assert_int_equal(spsw_partition_schedule(p, i, &s), 0);
        merges += s.nmerge;
    }
    assert_int_equal(merges, n - 1); /* one merge per internal node */
    /* views: the executed schedule equals the tree composite */
    /* (azimuth, elevation, fov): principal axes x, y and z, both signs, both projections */
    const double views[][3] = {{20, 15, 0}, {110, -30, 0}, {200, 70, 0}, {290, -75, 30}, {45, 35, 40}, {160, 5, 25}};
    for (size_t v = 0; v < sizeof views / sizeof views[0]; v++) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, domain, NULL, views[v][0], views[v][1], 0, views[v][2], 64, 64), 0);
        spsw_factor_t f;
        double sp[3] = {1, 1, 1};
        assert_int_equal(spsw_factor_compute(&f, &cam, domain, sp), 0);
        spsw_plane_t *pl = calloc((size_t)n, sizeof *pl);
        assert_non_null(pl);
        fill_planes(p, &f, pl, 77u + (unsigned)v);
        spsw_rect_t all = {0, 0, f.width, f.height};
        spsw_plane_t ref, got;
        assert_int_equal(spsw_plane_alloc(&ref, &all, NULL), 0);
        assert_int_equal(spsw_composite_tree(p, &f, pl, &ref, NULL), 0);
        run_schedule(p, &f, pl, &got);
        double worst = 0;
        for (int y = 0; y < ref.h; y++)
            for (int x = 0; x < ref.w; x++)
                for (int c = 0; c < 4; c++) {
                    int gx = x - got.x, gy = y - got.y;
                    float g = (gx >= 0 && gy >= 0 && gx < got.w && gy < got.h)
                                  ? got.rgba[(size_t)gy * got.stride + 4 * (size_t)gx + c] : 0.0f;
                    double d = fabs((double)g - ref.rgba[(size_t)y * ref.stride + 4 * (size_t)x + c]);
                    if (d > worst) worst = d;
                }
        assert_true(worst <= 1e-6);
        spsw_plane_free(&ref, NULL);
        spsw_plane_free(&got, NULL);
        for (int i = 0; i < n; i++) spsw_plane_free(&pl[i], NULL);
        free(pl);
    }
}

static void test_kd_partitions(void **state)
{
    (void)state;
    const int domain[3] = {40, 33, 27};
    for (int n = 1; n <= 24; n++) {
        spsw_partition_t *p = NULL;
        assert_int_equal(spsw_partition_create(&p, domain, n, NULL), 0);
        check_partition(p, domain);
        spsw_partition_destroy(p);
    }
}

/* Boxes of a 3x2x2 block decomposition, numbered in the caller's order
 * (x fastest: not the tree order, which cuts x first), through spsw_partition_from_boxes. */
static void test_declared_boxes(void **state)
{
    (void)state;
    const int domain[3] = {30, 20, 24};
    const int cx[4] = {0, 9, 21, 30}, cy[3] = {0, 12, 20}, cz[3] = {0, 10, 24};
    spsw_box_t boxes[12];
    int n = 0;
    for (int k = 0; k < 2; k++)
        for (int j = 0; j < 2; j++)
            for (int i = 0; i < 3; i++) {
                spsw_box_t b = {{cx[i], cy[j], cz[k]}, {cx[i + 1], cy[j + 1], cz[k + 1]}};
                boxes[n++] = b;
            }
    spsw_partition_t *p = NULL;
    char err[256];
    assert_int_equal(spsw_partition_from_boxes(&p, domain, boxes, n, NULL, err, sizeof err), 0);
    /* first/count as the header says: positions in the tree-order leaf list */
    int stack[64], top = 0, pos = 0, nonid = 0;
    stack[top++] = 0;
    while (top > 0) {
        spsw_kdnode_t nd;
        assert_int_equal(spsw_partition_node(p, stack[--top], &nd), 0);
        if (nd.child[0] < 0) {
            assert_int_equal(nd.first, pos);
            assert_int_equal(nd.count, 1);
            nonid += nd.box != pos;
            pos++;
        } else {
            spsw_kdnode_t a, c;
            assert_int_equal(spsw_partition_node(p, nd.child[0], &a), 0);
            assert_int_equal(spsw_partition_node(p, nd.child[1], &c), 0);
            assert_int_equal(a.first, nd.first);
            assert_int_equal(c.first, a.first + a.count);
            assert_int_equal(a.count + c.count, nd.count);
            stack[top++] = nd.child[1];
            stack[top++] = nd.child[0];
        }
    }
    assert_int_equal(pos, n);
    assert_true(nonid > 0); /* the caller's numbering is not the tree order here */
    check_partition(p, domain);
    spsw_partition_destroy(p);
}

static void test_errors(void **state)
{
    (void)state;
    const int domain[3] = {8, 8, 8};
    spsw_partition_t *p = NULL;
    assert_int_equal(spsw_partition_create(&p, domain, 4, NULL), 0);
    spsw_schedule_t s;
    spsw_box_t b;
    assert_int_equal(spsw_partition_schedule(NULL, 0, &s), SPSW_EINVAL);
    assert_int_equal(spsw_partition_schedule(p, 4, &s), SPSW_EINVAL);
    assert_int_equal(spsw_partition_schedule(p, -1, &s), SPSW_EINVAL);
    assert_int_equal(spsw_partition_schedule(p, 0, NULL), SPSW_EINVAL);
    assert_int_equal(spsw_partition_representative(p, spsw_partition_node_count(p)), SPSW_EINVAL);
    assert_int_equal(spsw_partition_representative(NULL, 0), SPSW_EINVAL);
    assert_int_equal(spsw_partition_subtree_box(p, -1, &b), SPSW_EINVAL);
    assert_int_equal(spsw_partition_subtree_box(p, 0, NULL), SPSW_EINVAL);
    spsw_partition_destroy(p);
}

/* Binary swap run in one process: every box over the whole region, the
 * folds, the rounds (each box merges its partner's image of the half it
 * keeps, in the kd node's order), the pieces gathered: the tree's image,
 * bit for bit, for 1..11 boxes, views and both projections; and the
 * regions tile the whole. */
static void test_binary_swap(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 36, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {36, 36, 36};
    const double views[][2] = {{30, 20}, {200, -35}, {90, 0}};
    for (int n = 1; n <= 11; n++)
        for (int vi = 0; vi < 3; vi++)
            for (int persp = 0; persp < 2; persp++) {
                spsw_camera_t cam;
                assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, views[vi][0], views[vi][1], 0,
                                                   persp ? 35.0 : 0.0, 64, 64), 0);
                spsw_factor_t f;
                assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
                spsw_partition_t *p;
                assert_int_equal(spsw_partition_create(&p, dom, n, NULL), 0);
                spsw_box_t all;
                spsw_rect_t whole;
                assert_int_equal(spsw_partition_subtree_box(p, 0, &all), 0);
                assert_int_equal(spsw_box_footprint(&f, &all, &whole), 0);
                spsw_plane_t *pl = calloc((size_t)n, sizeof *pl), *own = calloc((size_t)n, sizeof *own);
                spsw_swap_schedule_t *sc = calloc((size_t)n, sizeof *sc);
                for (int i = 0; i < n; i++) {
                    spsw_box_t b;
                    spsw_rect_t fp;
                    spsw_partition_box(p, i, &b, NULL);
                    assert_int_equal(spsw_box_footprint(&f, &b, &fp), 0);
                    assert_int_equal(spsw_plane_alloc(&own[i], &fp, NULL), 0);
                    assert_int_equal(spsw_render_box(r, v, &f, &b, &own[i]), 0);
                    assert_int_equal(spsw_plane_alloc(&pl[i], &whole, NULL), 0);
                    assert_int_equal(spsw_plane_merge(&pl[i], &own[i], 0), 0);
                    assert_int_equal(spsw_partition_swap_schedule(p, i, &sc[i]), 0);
                }
                spsw_plane_t ref;
                assert_int_equal(spsw_plane_alloc(&ref, &whole, NULL), 0);
                assert_int_equal(spsw_composite_tree(p, &f, own, &ref, NULL), 0);
                /* folds */
                int active = 0, rounds = -1;
                for (int i = 0; i < n; i++) {
                    if (sc[i].fold_to >= 0) {
                        assert_int_equal(sc[sc[i].fold_to].fold_from, i);
                        continue;
                    }
                    if (sc[i].fold_from >= 0) {
                        const int in_front = spsw_partition_front_child(p, sc[i].fold_kdnode, &f) == 1;
                        assert_int_equal(spsw_plane_merge(&pl[i], &pl[sc[i].fold_from], in_front), 0);
                    }
                    active++;
                    if (rounds < 0) rounds = sc[i].nrounds;
                    assert_int_equal(sc[i].nrounds, rounds);
                    assert_int_equal(sc[i].pieces, 1 << rounds);
                }
                assert_int_equal(active, 1 << rounds);
                /* rounds: each box merges the partner's image of its half */
                for (int k = 0; k < rounds; k++)
                    for (int i = 0; i < n; i++) {
                        if (sc[i].fold_to >= 0) continue;
                        const spsw_swap_round_t *rd = &sc[i].round[k];
                        const int j = rd->partner;
                        assert_true(j >= 0 && j < n && sc[j].fold_to < 0);
                        assert_int_equal(sc[j].round[k].partner, i);
                        assert_int_equal(sc[j].round[k].keep, 1 - rd->keep);
                        spsw_rect_t reg, regj, mine;
                        spsw_swap_region(&sc[i], &whole, k, &reg);
                        spsw_swap_region(&sc[j], &whole, k, &regj);
                        assert_memory_equal(&reg, &regj, sizeof reg);
                        spsw_rect_half(&reg, rd->keep, &mine);
                        if (mine.w <= 0 || mine.h <= 0) continue;
                        const size_t off = (size_t)(mine.y - whole.y) * pl[j].stride + 4 * (size_t)(mine.x - whole.x);
                        spsw_plane_t part = {mine.x, mine.y, mine.w, mine.h, pl[j].stride, pl[j].rgba + off};
                        const int in_front = spsw_partition_front_child(p, rd->kdnode, &f) == 1 - rd->keep;
                        assert_int_equal(spsw_plane_merge(&pl[i], &part, in_front), 0);
                    }
                /* gather: the final regions tile the whole */
                spsw_plane_t fin;
                assert_int_equal(spsw_plane_alloc(&fin, &whole, NULL), 0);
                long long area = 0;
                for (int i = 0; i < n; i++) {
                    if (sc[i].fold_to >= 0) continue;
                    spsw_rect_t reg;
                    spsw_swap_region(&sc[i], &whole, rounds, &reg);
                    area += (long long)reg.w * reg.h;
                    if (reg.w <= 0 || reg.h <= 0) continue;
                    const size_t off = (size_t)(reg.y - whole.y) * pl[i].stride + 4 * (size_t)(reg.x - whole.x);
                    spsw_plane_t part = {reg.x, reg.y, reg.w, reg.h, pl[i].stride, pl[i].rgba + off};
                    assert_int_equal(spsw_plane_merge(&fin, &part, 0), 0);
                }
                assert_int_equal(area, (long long)whole.w * whole.h);
                if (tu_plane_maxdiff(&ref, &fin) != 0.0)
                    fail_msg("binary swap differs from the tree: n=%d view %d persp %d", n, vi, persp);
                for (int i = 0; i < n; i++) {
                    spsw_plane_free(&pl[i], NULL);
                    spsw_plane_free(&own[i], NULL);
                }
                free(pl);
                free(own);
                free(sc);
                spsw_plane_free(&ref, NULL);
                spsw_plane_free(&fin, NULL);
                spsw_partition_destroy(p);
            }
    /* declared decompositions: the schedule exists exactly when the leaves
     * lie on at most two depths with the deeper ones in sibling pairs */
    const spsw_box_t slabs[4] = {{{0, 0, 0}, {4, 36, 36}}, {{4, 0, 0}, {8, 36, 36}}, {{8, 0, 0}, {12, 36, 36}},
                                 {{12, 0, 0}, {36, 36, 36}}};
    for (int nb = 2; nb <= 4; nb++) {
        spsw_box_t bx[4];
        memcpy(bx, slabs, sizeof bx);
        bx[nb - 1].hi[0] = 36;
        spsw_partition_t *q;
        char err[256];
        assert_int_equal(spsw_partition_from_boxes(&q, dom, bx, nb, NULL, err, sizeof err), 0);
        int lo = 99, hi = -1, pairs_ok = 1;
        for (int k = 0; k < spsw_partition_node_count(q); k++) {
            spsw_kdnode_t nd;
            spsw_partition_node(q, k, &nd);
            if (nd.axis >= 0) continue;
            int d = 0;
            for (spsw_kdnode_t c = nd; c.parent >= 0; d++) spsw_partition_node(q, c.parent, &c);
            if (d < lo) lo = d;
            if (d > hi) hi = d;
        }
        for (int k = 0; k < spsw_partition_node_count(q); k++) {
            spsw_kdnode_t nd, par, sib;
            spsw_partition_node(q, k, &nd);
            if (nd.axis >= 0 || nd.parent < 0) continue;
            int d = 0;
            for (spsw_kdnode_t c = nd; c.parent >= 0; d++) spsw_partition_node(q, c.parent, &c);
            if (d != hi || hi == lo) continue;
            spsw_partition_node(q, nd.parent, &par);
            spsw_partition_node(q, par.child[par.child[0] == k ? 1 : 0], &sib);
            if (sib.axis >= 0) pairs_ok = 0;
        }
        const int want = hi - lo <= 1 && pairs_ok ? SPSW_OK : SPSW_EINVAL;
        spsw_swap_schedule_t sq;
        for (int i = 0; i < nb; i++) assert_int_equal(spsw_partition_swap_schedule(q, i, &sq), want);
        spsw_partition_destroy(q);
    }
    spsw_swap_schedule_t s;
    assert_int_equal(spsw_partition_swap_schedule(NULL, 0, &s), SPSW_EINVAL);
    spsw_rect_t h, rr = {2, 3, 7, 4};
    spsw_rect_half(&rr, 0, &h);
    assert_true(h.x == 2 && h.w == 3 && h.h == 4);
    spsw_rect_half(&rr, 1, &h);
    assert_true(h.x == 5 && h.w == 4 && h.y == 3);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kd_partitions),
        cmocka_unit_test(test_declared_boxes),
        cmocka_unit_test(test_errors),
        cmocka_unit_test(test_binary_swap),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
