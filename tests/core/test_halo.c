/* The halo-exchange schedule (spsw_halo_schedule): checked voxel by voxel
 * against the definition.  Every voxel of a rank's ghost range that its
 * array lacks is covered by exactly one slab, sent by the rank that owns
 * it; nothing else is sent.  0-, 1-, 2-layer and uneven halos, kd and
 * declared (uneven) decompositions of 1..8 ranks, arrays reaching past the
 * domain edge, and the error paths. */
#include "testutil.h"

static int in_box(const spsw_box_t *b, int x, int y, int z)
{
    return x >= b->lo[0] && x < b->hi[0] && y >= b->lo[1] && y < b->hi[1] && z >= b->lo[2] && z < b->hi[2];
}

static int box_inside(const spsw_box_t *a, const spsw_box_t *b)
{
    for (int k = 0; k < 3; k++)
        if (a->lo[k] < b->lo[k] || a->hi[k] > b->hi[k] || a->lo[k] >= a->hi[k]) return 0;
    return 1;
}

static int box_meets(const spsw_box_t *a, const spsw_box_t *b)
{
    for (int k = 0; k < 3; k++)
        if (a->lo[k] >= b->hi[k] || b->lo[k] >= a->hi[k]) return 0;
    return 1;
}

/* The schedule of these boxes and arrays, checked; returns the slab count. */
static int check_schedule(const int dom[3], const spsw_box_t *owned, const spsw_box_t *array, int n)
{
    int count = -1;
    char err[256];
    assert_int_equal(spsw_halo_schedule(dom, owned, array, n, NULL, 0, &count, err, sizeof err), 0);
    assert_true(count >= 0);
    spsw_halo_slab_t *sl = calloc((size_t)count + 1, sizeof *sl);
    assert_non_null(sl);
    if (count > 0) { /* one short: ERANGE, and the count again */
        int c2 = -1;
        assert_int_equal(spsw_halo_schedule(dom, owned, array, n, sl, count - 1 > 0 ? count - 1 : 0, &c2, err,
                                            sizeof err),
                         count - 1 > 0 ? SPSW_ERANGE : SPSW_OK);
        assert_int_equal(c2, count);
    }
    int c3 = -1;
    assert_int_equal(spsw_halo_schedule(dom, owned, array, n, sl, count + 1, &c3, err, sizeof err), 0);
    assert_int_equal(c3, count);
    const spsw_box_t whole = {{0, 0, 0}, {dom[0], dom[1], dom[2]}};
    for (int i = 0; i < count; i++) {
        const spsw_halo_slab_t *s = &sl[i];
        assert_true(s->from >= 0 && s->from < n && s->to >= 0 && s->to < n && s->from != s->to);
        spsw_box_t ghost;
        spsw_box_ghost(&owned[s->to], dom, &ghost);
        /* nothing sent that is not missing: in the receiver's ghost range,
         * outside its array, inside the sender's owned box and the domain */
        assert_true(box_inside(&s->box, &ghost));
        assert_false(box_meets(&s->box, &array[s->to]));
        assert_true(box_inside(&s->box, &owned[s->from]));
        assert_true(box_inside(&s->box, &whole));
        if (i > 0) /* sorted by receiver, then sender */
            assert_true(sl[i - 1].to < s->to || (sl[i - 1].to == s->to && sl[i - 1].from <= s->from));
    }
    /* every missing voxel covered exactly once */
    for (int r = 0; r < n; r++) {
        spsw_box_t g;
        spsw_box_ghost(&owned[r], dom, &g);
        long long missing = 0;
        for (int z = g.lo[2]; z < g.hi[2]; z++)
            for (int y = g.lo[1]; y < g.hi[1]; y++)
                for (int x = g.lo[0]; x < g.hi[0]; x++) {
                    int cover = 0;
                    for (int i = 0; i < count; i++)
                        if (sl[i].to == r && in_box(&sl[i].box, x, y, z)) cover++;
                    const int lacks = !in_box(&array[r], x, y, z);
                    missing += lacks;
                    assert_int_equal(cover, lacks);
                }
        assert_int_equal(spsw_halo_voxels(sl, count, r, 0), missing);
    }
    long long sent = 0, got = 0;
    for (int r = 0; r < n; r++) {
        sent += spsw_halo_voxels(sl, count, r, 1);
        got += spsw_halo_voxels(sl, count, r, 0);
    }
    assert_true(sent == got);
    free(sl);
    return count;
}

static void arrays_with_halo(const spsw_box_t *owned, spsw_box_t *array, int n, const int lo[3], const int hi[3])
{
    for (int r = 0; r < n; r++)
        for (int k = 0; k < 3; k++) {
            array[r].lo[k] = owned[r].lo[k] - lo[k];
            array[r].hi[k] = owned[r].hi[k] + hi[k];
        }
}

/* kd decompositions of 1..8 ranks on uneven domains with uniform halos of
 * 0, 1 and 2 layers, and halos that differ by side: 2 layers (or 1 below
 * and 2 above) exchange nothing; 1 layer exchanges one layer above only. */
static void test_kd_uniform(void **state)
{
    (void)state;
    const int doms[][3] = {{30, 26, 34}, {7, 5, 9}, {16, 16, 16}, {3, 40, 2}};
    for (size_t d = 0; d < sizeof doms / sizeof doms[0]; d++)
        for (int n = 1; n <= 8; n++) {
            spsw_partition_t *p = NULL;
            if (spsw_partition_create(&p, doms[d], n, NULL) != 0) continue; /* n too large for the domain */
            spsw_box_t owned[8], array[8];
            for (int r = 0; r < n; r++) assert_int_equal(spsw_partition_box(p, r, &owned[r], NULL), 0);
            spsw_partition_destroy(p);
            for (int h = 0; h <= 3; h++) {
                const int lo[3] = {h, h, h}, hi[3] = {h, h, h};
                arrays_with_halo(owned, array, n, lo, hi);
                const int c = check_schedule(doms[d], owned, array, n);
                if (n == 1 || h >= 2) assert_int_equal(c, 0);
                else assert_true(c > 0);
            }
            const int l1[3] = {1, 1, 1}, h2[3] = {2, 2, 2}, h1[3] = {1, 1, 1}, z[3] = {0, 0, 0};
            arrays_with_halo(owned, array, n, l1, h2);
            assert_int_equal(check_schedule(doms[d], owned, array, n), 0);
            arrays_with_halo(owned, array, n, z, h2);
            check_schedule(doms[d], owned, array, n);
            arrays_with_halo(owned, array, n, l1, h1);
            const int c = check_schedule(doms[d], owned, array, n);
            /* a 1-layer halo lacks only the second layer above: every slab is
             * one voxel thick along an axis where it starts at owned.hi + 1 */
            spsw_halo_slab_t sl[8 * 8 * 6];
            int cc = 0;
            assert_int_equal(spsw_halo_schedule(doms[d], owned, array, n, sl, 8 * 8 * 6, &cc, NULL, 0), 0);
            assert_int_equal(cc, c);
            for (int i = 0; i < cc; i++) {
                int thin = 0;
                for (int k = 0; k < 3; k++)
                    thin |= sl[i].box.lo[k] == owned[sl[i].to].hi[k] + 1 && sl[i].box.hi[k] == sl[i].box.lo[k] + 1;
                assert_true(thin);
            }
        }
}

/* Random per-rank, per-side halo widths 0..3 (arrays past the domain edge
 * included), on declared uneven decompositions and kd ones. */
static void test_uneven(void **state)
{
    (void)state;
    unsigned seed = 12345u;
    const int dom[3] = {20, 16, 12};
    /* three uneven blocks: a tall one on the left, two stacked on the right */
    const spsw_box_t three[3] = {{{0, 0, 0}, {7, 16, 12}}, {{7, 0, 0}, {20, 5, 12}}, {{7, 5, 0}, {20, 16, 12}}};
    for (int trial = 0; trial < 40; trial++) {
        spsw_box_t owned[8], array[8];
        int n;
        if (trial % 2 == 0) {
            n = 3;
            memcpy(owned, three, sizeof three);
        } else {
            n = 1 + trial % 8;
            spsw_partition_t *p = NULL;
            assert_int_equal(spsw_partition_create(&p, dom, n, NULL), 0);
            for (int r = 0; r < n; r++) spsw_partition_box(p, r, &owned[r], NULL);
            spsw_partition_destroy(p);
        }
        for (int r = 0; r < n; r++)
            for (int k = 0; k < 3; k++) {
                seed = seed * 1103515245u + 12345u;
                array[r].lo[k] = owned[r].lo[k] - (int)((seed >> 16) % 4);
                seed = seed * 1103515245u + 12345u;
                array[r].hi[k] = owned[r].hi[k] + (int)((seed >> 16) % 4);
            }
        check_schedule(dom, owned, array, n);
    }
}

static void test_errors(void **state)
{
    (void)state;
    const int dom[3] = {10, 8, 6};
    spsw_box_t owned[2] = {{{0, 0, 0}, {5, 8, 6}}, {{5, 0, 0}, {10, 8, 6}}};
    spsw_box_t array[2] = {owned[0], owned[1]};
    spsw_halo_slab_t sl[16];
    int c = -1;
    char err[256];
    /* the plain two-rank case: each lacks the neighbour's layers */
    assert_int_equal(spsw_halo_schedule(dom, owned, array, 2, sl, 16, &c, err, sizeof err), 0);
    assert_int_equal(c, 2);
    assert_true(sl[0].to == 0 && sl[0].from == 1 && sl[0].box.lo[0] == 5 && sl[0].box.hi[0] == 7);
    assert_true(sl[1].to == 1 && sl[1].from == 0 && sl[1].box.lo[0] == 4 && sl[1].box.hi[0] == 5);
    assert_int_equal(spsw_halo_voxels(sl, c, 0, 0), 2 * 8 * 6);
    assert_int_equal(spsw_halo_voxels(sl, c, 0, 1), 1 * 8 * 6);
    assert_int_equal(spsw_halo_voxels(NULL, c, 0, 1), 0);
    assert_int_equal(spsw_halo_schedule(dom, owned, array, 2, sl, 1, &c, err, sizeof err), SPSW_ERANGE);
    assert_int_equal(c, 2);
    /* a gap: rank 1 owns less; rank 0's missing layers are not all owned */
    spsw_box_t gap[2] = {owned[0], {{6, 0, 0}, {10, 8, 6}}};
    spsw_box_t garr[2] = {gap[0], gap[1]};
    assert_int_equal(spsw_halo_schedule(dom, gap, garr, 2, sl, 16, &c, err, sizeof err), SPSW_EDECOMP);
    assert_non_null(strstr(err, "rank 0"));
    /* an overlap inside a needed piece */
    spsw_box_t ov[3] = {owned[0], {{5, 0, 0}, {10, 8, 6}}, {{5, 0, 0}, {7, 4, 6}}};
    spsw_box_t oarr[3] = {ov[0], ov[1], ov[2]};
    assert_int_equal(spsw_halo_schedule(dom, ov, oarr, 3, sl, 16, &c, err, sizeof err), SPSW_EDECOMP);
    assert_non_null(strstr(err, "both own"));
    /* arguments */
    assert_int_equal(spsw_halo_schedule(NULL, owned, array, 2, sl, 16, &c, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_halo_schedule(dom, owned, array, 0, sl, 16, &c, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_halo_schedule(dom, owned, array, 2, NULL, 16, &c, err, sizeof err), SPSW_EINVAL);
    assert_int_equal(spsw_halo_schedule(dom, owned, array, 2, sl, 16, NULL, err, sizeof err), SPSW_EINVAL);
    spsw_box_t small[2] = {{{1, 0, 0}, {5, 8, 6}}, array[1]};
    assert_int_equal(spsw_halo_schedule(dom, owned, small, 2, sl, 16, &c, err, sizeof err), SPSW_EINVAL);
    assert_non_null(strstr(err, "rank 0"));
    spsw_box_t outside[2] = {owned[0], {{5, 0, 0}, {11, 8, 6}}};
    assert_int_equal(spsw_halo_schedule(dom, outside, outside, 2, sl, 16, &c, err, sizeof err), SPSW_EINVAL);
    assert_non_null(strstr(err, "rank 1"));
    const int bad[3] = {10, 0, 6};
    assert_int_equal(spsw_halo_schedule(bad, owned, array, 2, sl, 16, &c, NULL, 0), SPSW_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kd_uniform),
        cmocka_unit_test(test_uneven),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
