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

/* ---- spsw_box_pieces: a box rendered from an array with a thin halo */

static long long vox(const spsw_box_t *b)
{
    long long v = 1;
    for (int k = 0; k < 3; k++) v *= b->hi[k] > b->lo[k] ? b->hi[k] - b->lo[k] : 0;
    return v;
}

/* The pieces tile owned, the interior (last, when there is one) has its
 * ghost range in the array, every rim is at most 1 below / 2 above thick. */
static int check_pieces(const int dom[3], const spsw_box_t *owned, const spsw_box_t *array, spsw_box_t *pc)
{
    int n = -1;
    assert_int_equal(spsw_box_pieces(owned, array, dom, pc, &n), 0);
    assert_true(n >= 1 && n <= SPSW_BOX_PIECES_MAX);
    long long sum = 0;
    for (int i = 0; i < n; i++) {
        assert_true(box_inside(&pc[i], owned));
        sum += vox(&pc[i]);
        for (int j = 0; j < i; j++) assert_false(box_meets(&pc[i], &pc[j]));
    }
    assert_int_equal(sum, vox(owned));
    for (int i = 0; i < n; i++) {
        spsw_box_t g;
        spsw_box_ghost(&pc[i], dom, &g);
        int in = 1;
        for (int k = 0; k < 3; k++)
            if (g.lo[k] < array->lo[k] || g.hi[k] > array->hi[k]) in = 0;
        if (in) {
            assert_int_equal(i, n - 1); /* only the interior needs nothing */
        } else {
            int thin = 0; /* a rim: thin along some axis, against an owned face */
            for (int k = 0; k < 3; k++)
                if ((pc[i].lo[k] == owned->lo[k] && pc[i].hi[k] - pc[i].lo[k] <= 1) ||
                    (pc[i].hi[k] == owned->hi[k] && pc[i].hi[k] - pc[i].lo[k] <= 2))
                    thin = 1;
            assert_true(thin);
        }
    }
    /* an array holding the whole ghost range: one piece, the box itself */
    spsw_box_t g;
    spsw_box_ghost(owned, dom, &g);
    int all = 1;
    for (int k = 0; k < 3; k++)
        if (g.lo[k] < array->lo[k] || g.hi[k] > array->hi[k]) all = 0;
    if (all) assert_true(n == 1 && memcmp(&pc[0], owned, sizeof *owned) == 0);
    return n;
}

static void test_pieces_tile(void **state)
{
    (void)state;
    const int dom[3] = {20, 17, 13};
    unsigned seed = 7;
    for (int t = 0; t < 400; t++) {
        spsw_box_t o, a, pc[SPSW_BOX_PIECES_MAX];
        for (int k = 0; k < 3; k++) {
            seed = seed * 1103515245u + 12345u;
            int lo = (int)((seed >> 8) % (unsigned)dom[k]);
            seed = seed * 1103515245u + 12345u;
            int hi = lo + 1 + (int)((seed >> 8) % (unsigned)(dom[k] - lo));
            o.lo[k] = lo;
            o.hi[k] = hi;
            seed = seed * 1103515245u + 12345u;
            a.lo[k] = lo - (int)((seed >> 8) % 3);
            a.hi[k] = hi + (int)((seed >> 12) % 3);
        }
        int n = check_pieces(dom, &o, &a, pc);
        /* an order for every view is a permutation */
        for (int proj = 0; proj < 2; proj++) {
            spsw_camera_t cam;
            spsw_factor_t f;
            const double sp[3] = {1, 1, 1};
            assert_int_equal(spsw_camera_orbit(&cam, dom, sp, 37.0 * t, 11.0 * t - 60, 0, proj ? 40 : 0, 32, 32), 0);
            assert_int_equal(spsw_factor_compute(&f, &cam, dom, sp), 0);
            int ord[SPSW_BOX_PIECES_MAX], seen[SPSW_BOX_PIECES_MAX] = {0};
            assert_int_equal(spsw_box_pieces_order(pc, n, &f, ord), 0);
            for (int i = 0; i < n; i++) {
                assert_true(ord[i] >= 0 && ord[i] < n);
                seen[ord[i]]++;
            }
            for (int i = 0; i < n; i++) assert_int_equal(seen[i], 1);
        }
    }
    /* halo 0 inside the domain: 6 rims of 1 (below) and 2 (above) and the interior */
    spsw_box_t o = {{4, 4, 4}, {12, 11, 10}}, pc[SPSW_BOX_PIECES_MAX];
    assert_int_equal(check_pieces(dom, &o, &o, pc), 7);
    spsw_box_t x0 = {{4, 4, 4}, {5, 11, 10}}, x1 = {{10, 4, 4}, {12, 11, 10}}, in = {{5, 5, 5}, {10, 9, 8}};
    assert_memory_equal(&pc[0], &x0, sizeof x0);
    assert_memory_equal(&pc[1], &x1, sizeof x1);
    assert_memory_equal(&pc[6], &in, sizeof in);
    /* errors */
    int n;
    spsw_box_t small = {{5, 5, 5}, {6, 6, 6}};
    assert_int_equal(spsw_box_pieces(&o, &small, dom, pc, &n), SPSW_EINVAL);
    assert_int_equal(n, 0);
    assert_int_equal(spsw_box_pieces(NULL, &o, dom, pc, &n), SPSW_EINVAL);
    spsw_box_t out = {{15, 0, 0}, {21, 5, 5}};
    assert_int_equal(spsw_box_pieces(&out, &out, dom, pc, &n), SPSW_EINVAL);
    spsw_factor_t f;
    memset(&f, 0, sizeof f);
    int ord[SPSW_BOX_PIECES_MAX];
    assert_int_equal(spsw_box_pieces_order(pc, 0, &f, ord), SPSW_EINVAL);
    assert_int_equal(spsw_box_pieces_order(pc, SPSW_BOX_PIECES_MAX + 1, &f, ord), SPSW_EINVAL);
    spsw_box_t pin[5] = {{{0, 0, 0}, {2, 1, 1}}, {{2, 0, 0}, {3, 2, 1}}, {{1, 2, 0}, {3, 3, 1}},
                         {{0, 1, 0}, {1, 3, 1}}, {{1, 1, 0}, {2, 2, 1}}}; /* a pinwheel: no cut separates it */
    assert_int_equal(spsw_box_pieces_order(pin, 5, &f, ord), SPSW_EINVAL);
}

/* A packed copy of box b of the u8 volume src (global indices) as a volume
 * that holds only b: rendering outside it fails instead of reading more. */
static spsw_volume_t *cut_volume(const uint8_t *src, const int dom[3], const spsw_box_t *b, uint8_t **buf)
{
    const int nx = b->hi[0] - b->lo[0], ny = b->hi[1] - b->lo[1], nz = b->hi[2] - b->lo[2];
    *buf = malloc((size_t)nx * ny * nz);
    assert_non_null(*buf);
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            memcpy(*buf + ((size_t)z * ny + y) * nx,
                   src + ((size_t)(z + b->lo[2]) * dom[1] + (y + b->lo[1])) * dom[0] + b->lo[0], (size_t)nx);
    spsw_volume_desc_t d;
    memset(&d, 0, sizeof d);
    d.dtype = SPSW_U8;
    for (int k = 0; k < 3; k++) {
        d.dims[k] = b->hi[k] - b->lo[k];
        d.offset[k] = b->lo[k];
        d.domain[k] = dom[k];
    }
    d.data = *buf;
    spsw_volume_t *v = NULL;
    assert_int_equal(spsw_volume_create(&v, &d, NULL), 0);
    return v;
}

/* One box rendered whole against its pieces, each from a volume holding
 * only what it may read (the interior: the array; a rim: its ghost range),
 * composited in spsw_box_pieces_order: equal to float rounding. */
static void test_pieces_render(void **state)
{
    (void)state;
    spsw_volume_t *vol = tu_brain();
    if (!vol) skip();
    spsw_volume_desc_t d;
    spsw_volume_get_desc(vol, &d);
    const uint8_t *src = d.data;
    spsw_tf_t *tf = tu_default_tf(vol);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    assert_int_equal(spsw_renderer_set_tf(r, tf), 0);
    spsw_partition_t *p;
    assert_int_equal(spsw_partition_create(&p, d.domain, 4, NULL), 0);
    static const double views[][2] = {{30, 20}, {0, 0}, {90, 0}, {0, 90}, {135.2, -44.8}, {-62.5, 71.3}, {200, -15}};
    const int halos[][2] = {{0, 0}, {1, 1}, {0, 1}, {2, 0}};
    double worst = 0;
    int cases = 0;
    for (int bi = 0; bi < 4; bi++)
        for (int hi = 0; hi < 4; hi++) {
            spsw_box_t own, arr, pc[SPSW_BOX_PIECES_MAX];
            assert_int_equal(spsw_partition_box(p, bi, &own, NULL), 0);
            for (int k = 0; k < 3; k++) {
                arr.lo[k] = own.lo[k] - halos[hi][0] > 0 ? own.lo[k] - halos[hi][0] : 0;
                arr.hi[k] = own.hi[k] + halos[hi][1] < d.domain[k] ? own.hi[k] + halos[hi][1] : d.domain[k];
            }
            int n = check_pieces(d.domain, &own, &arr, pc);
            uint8_t *bufs[SPSW_BOX_PIECES_MAX];
            spsw_volume_t *pv[SPSW_BOX_PIECES_MAX];
            for (int i = 0; i < n; i++) {
                spsw_box_t g;
                spsw_box_ghost(&pc[i], d.domain, &g);
                pv[i] = cut_volume(src, d.domain, i == n - 1 && n > 1 ? &arr : &g, &bufs[i]);
            }
            for (int ss = 1; ss <= 2; ss++)
                for (int proj = 0; proj < 2; proj++)
                    for (int ray = 0; ray < 2; ray++)
                        for (size_t vi = 0; vi < sizeof views / sizeof views[0]; vi++) {
                            if (tu_quick() && vi % 2) continue;
                            if (ray && ss > 1) continue;
                            spsw_camera_t cam;
                            spsw_factor_t f;
                            assert_int_equal(spsw_camera_orbit(&cam, d.domain, d.spacing, views[vi][0], views[vi][1],
                                                               0, proj ? 40 : 0, 64, 64), 0);
                            assert_int_equal(spsw_factor_compute_supersampled(&f, &cam, d.domain, d.spacing, ss), 0);
                            spsw_rect_t fp;
                            if (ray) assert_int_equal(spsw_raycast_footprint(&f, &own, &fp), 0);
                            else assert_int_equal(spsw_box_footprint(&f, &own, &fp), 0);
                            if (fp.w <= 0 || fp.h <= 0) continue;
                            spsw_plane_t ref, acc;
                            assert_int_equal(spsw_plane_alloc(&ref, &fp, NULL), 0);
                            assert_int_equal(spsw_plane_alloc(&acc, &fp, NULL), 0);
                            assert_int_equal(ray ? spsw_raycast_box(r, vol, &f, &own, 0.5f, &ref)
                                                 : spsw_render_box(r, vol, &f, &own, &ref), 0);
                            int ord[SPSW_BOX_PIECES_MAX];
                            assert_int_equal(spsw_box_pieces_order(pc, n, &f, ord), 0);
                            for (int i = 0; i < n; i++) {
                                const int q = ord[i];
                                spsw_rect_t pf;
                                if (ray) assert_int_equal(spsw_raycast_footprint(&f, &pc[q], &pf), 0);
                                else assert_int_equal(spsw_box_footprint(&f, &pc[q], &pf), 0);
                                if (pf.w <= 0 || pf.h <= 0) continue;
                                spsw_plane_t pl;
                                assert_int_equal(spsw_plane_alloc(&pl, &pf, NULL), 0);
                                int rc = ray ? spsw_raycast_box(r, pv[q], &f, &pc[q], 0.5f, &pl)
                                             : spsw_render_box(r, pv[q], &f, &pc[q], &pl);
                                if (rc) fail_msg("piece %d: %s", q, spsw_renderer_errmsg(r));
                                assert_int_equal(spsw_plane_merge(&acc, &pl, 0), 0); /* behind */
                                spsw_plane_free(&pl, NULL);
                            }
                            double m = tu_plane_maxdiff(&ref, &acc);
                            if (m > 1e-5)
                                fprintf(stderr, "box %d halo %d/%d S=%d %s %s view %zu: %d pieces, max diff %.3g\n",
                                        bi, halos[hi][0], halos[hi][1], ss, proj ? "persp" : "par",
                                        ray ? "raycast" : "shear-warp", vi, n, m);
                            assert_true(m <= 1e-5);
                            if (m > worst) worst = m;
                            cases++;
                            spsw_plane_free(&ref, NULL);
                            spsw_plane_free(&acc, NULL);
                        }
            for (int i = 0; i < n; i++) {
                spsw_volume_destroy(pv[i]);
                free(bufs[i]);
            }
        }
    printf("box pieces: %d cases, worst float difference %.3g\n", cases, worst);
    spsw_partition_destroy(p);
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(vol);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kd_uniform),
        cmocka_unit_test(test_uneven),
        cmocka_unit_test(test_errors),
        cmocka_unit_test(test_pieces_tile),
        cmocka_unit_test(test_pieces_render),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
