/* Sparse (active-pixel) images: lossless round trip, the merge from the
 * encoding equals the plane merge in every mode and order, sizes, hostile
 * encodings refused without a write, and the paper's tree composited from
 * sparse images equals spsw_composite_tree. */
#include "testutil.h"

static uint32_t rng = 12345;
static float frand(void)
{
    rng = rng * 1103515245u + 12345u;
    return (float)((rng >> 8) & 0xffff) / 65536.0f;
}

/* A plane with transparent stretches and premultiplied pixels. */
static void fill(spsw_plane_t *p, float density)
{
    for (int y = 0; y < p->h; y++)
        for (int x = 0; x < p->w; x++) {
            float *q = p->rgba + (size_t)y * p->stride + 4 * (size_t)x;
            if (frand() < density) {
                const float a = frand();
                q[0] = a * frand();
                q[1] = a * frand();
                q[2] = a * frand();
                q[3] = a;
            } else {
                q[0] = q[1] = q[2] = q[3] = 0;
            }
        }
}

static uint8_t *encode(const spsw_plane_t *p, size_t *len)
{
    const size_t cap = spsw_plane_sparse_bound(p->w, p->h);
    assert_true(cap > 0);
    uint8_t *b = malloc(cap);
    assert_int_equal(spsw_plane_encode_sparse(p, b, cap, len), 0);
    assert_true(*len <= cap);
    return b;
}

static void test_round_trip_and_sizes(void **state)
{
    (void)state;
    const float dens[] = {0, 0.02f, 0.3f, 0.5f, 1.0f};
    for (int di = 0; di < 5; di++) {
        spsw_rect_t r = {7, 3, 37, 11};
        spsw_plane_t p, q;
        assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&q, &r, NULL), 0);
        fill(&p, dens[di]);
        size_t len, act;
        uint8_t *b = encode(&p, &len);
        assert_int_equal(spsw_plane_sparse_check(&(spsw_rect_t){7, 3, 37, 11}, b, len, &act), 0);
        size_t want_act = 0;
        for (size_t i = 0; i < 4 * (size_t)37 * 11; i += 4)
            want_act += p.rgba[i] != 0 || p.rgba[i + 1] != 0 || p.rgba[i + 2] != 0 || p.rgba[i + 3] != 0;
        assert_int_equal(act, want_act);
        if (dens[di] == 0) assert_int_equal(len, 4 * 11);            /* 4 bytes a row */
        if (dens[di] == 1.0f) assert_true(len <= 16 * 37 * 11 + 12 * 11);
        assert_int_equal(spsw_plane_merge_sparse(&q, &r, b, len, 0, SPSW_MODE_COMPOSITE), 0);
        assert_memory_equal(p.rgba, q.rgba, sizeof(float) * 4 * 37 * 11);
        printf("density %.2f: %zu bytes sparse, %d dense\n", (double)dens[di], len, 16 * 37 * 11);
        free(b);
        spsw_plane_free(&p, NULL);
        spsw_plane_free(&q, NULL);
    }
    /* the bound: a checkerboard row is the worst case */
    spsw_rect_t r = {0, 0, 9, 2};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    for (int x = 0; x < 9; x += 2) p.rgba[4 * x + 3] = p.rgba[4 * (9 + x) + 3] = 0.5f;
    size_t len;
    uint8_t *b = encode(&p, &len);
    assert_int_equal(len, spsw_plane_sparse_bound(9, 2) - 2 * 16 * 4); /* 5 runs of 1 of the 9 pixels */
    uint8_t small[8];
    assert_int_equal(spsw_plane_encode_sparse(&p, small, sizeof small, &len), SPSW_ERANGE);
    free(b);
    spsw_plane_free(&p, NULL);
    assert_int_equal(spsw_plane_sparse_bound(-1, 3), 0);
    assert_int_equal(spsw_plane_sparse_bound(INT32_MAX, INT32_MAX), 0); /* overflows 64 bits: 0 */
    assert_int_equal(spsw_plane_sparse_bound(3, 0), 0);
}

/* The merge from the encoding is the merge of the decoded plane. */
static void test_merge_equals_plane_merge(void **state)
{
    (void)state;
    const spsw_mode_t modes[] = {SPSW_MODE_COMPOSITE, SPSW_MODE_MIP, SPSW_MODE_MINIP, SPSW_MODE_AVERAGE};
    for (int mi = 0; mi < 4; mi++)
        for (int front = 0; front < 2; front++) {
            spsw_rect_t dr = {0, 0, 50, 20}, sr = {6, 4, 31, 13};
            spsw_plane_t d1, d2, s;
            assert_int_equal(spsw_plane_alloc(&d1, &dr, NULL), 0);
            assert_int_equal(spsw_plane_alloc(&d2, &dr, NULL), 0);
            assert_int_equal(spsw_plane_alloc(&s, &sr, NULL), 0);
            fill(&d1, 0.6f);
            memcpy(d2.rgba, d1.rgba, sizeof(float) * 4 * 50 * 20);
            fill(&s, 0.4f);
            if (modes[mi] != SPSW_MODE_COMPOSITE) /* (value, samples) pixels */
                for (size_t i = 0; i < 4 * (size_t)31 * 13; i += 4) s.rgba[i + 1] = s.rgba[i + 3] > 0 ? 2.0f : 0.0f;
            size_t len;
            uint8_t *b = encode(&s, &len);
            assert_int_equal(spsw_plane_merge_mode(&d1, &s, front, modes[mi]), 0);
            assert_int_equal(spsw_plane_merge_sparse(&d2, &sr, b, len, front, modes[mi]), 0);
            assert_memory_equal(d1.rgba, d2.rgba, sizeof(float) * 4 * 50 * 20);
            free(b);
            spsw_plane_free(&d1, NULL);
            spsw_plane_free(&d2, NULL);
            spsw_plane_free(&s, NULL);
        }
}

/* The over merge (plane and sparse, both orders) gives the bits of the
 * plain scalar loop: t = 1 - alpha, one multiply and one add per channel,
 * whatever the build vectorises; pixels with -0, subnormals, values above 1
 * and a NaN, runs starting at every offset of the encoding. */
static void ref_over(float *d, const float *s, int n, int front)
{
    for (int x = 0; x < n; x++, s += 4, d += 4) {
        const float t = 1.0f - (front ? s[3] : d[3]);
        for (int c = 0; c < 4; c++) d[c] = front ? s[c] + t * d[c] : d[c] + t * s[c];
    }
}

static void test_over_bits_equal_scalar(void **state)
{
    (void)state;
    const float odd[] = {-0.0f, 1e-40f, 1.5f, 0.999999f, 3e-39f, NAN, 1.0f, -0.25f};
    for (int front = 0; front < 2; front++) {
        spsw_rect_t dr = {0, 0, 41, 9}, sr = {3, 1, 33, 7};
        spsw_plane_t d1, d2, d3, s;
        assert_int_equal(spsw_plane_alloc(&d1, &dr, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&d2, &dr, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&d3, &dr, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&s, &sr, NULL), 0);
        fill(&d1, 0.8f);
        fill(&s, 0.7f);
        for (int i = 0; i < 40; i++) {
            s.rgba[(size_t)(frand() * 4 * 33 * 7)] = odd[i % 8];
            d1.rgba[(size_t)(frand() * 4 * 41 * 9)] = odd[(i + 3) % 8];
        }
        memcpy(d2.rgba, d1.rgba, sizeof(float) * 4 * 41 * 9);
        memcpy(d3.rgba, d1.rgba, sizeof(float) * 4 * 41 * 9);
        for (int y = 0; y < 7; y++)
            ref_over(d1.rgba + (size_t)(y + 1) * d1.stride + 4 * 3, s.rgba + (size_t)y * s.stride, 33, front);
        assert_int_equal(spsw_plane_merge(&d2, &s, front), 0);
        assert_memory_equal(d1.rgba, d2.rgba, sizeof(float) * 4 * 41 * 9);
        size_t len;
        uint8_t *b = encode(&s, &len);
        for (int shift = 1; shift < 16; shift += 7) { /* the encoding at odd addresses */
            uint8_t *u = malloc(len + 16);
            memcpy(u + shift, b, len);
            spsw_plane_t e;
            assert_int_equal(spsw_plane_alloc(&e, &dr, NULL), 0);
            memcpy(e.rgba, d3.rgba, sizeof(float) * 4 * 41 * 9);
            assert_int_equal(spsw_plane_merge_sparse(&e, &sr, u + shift, len, front, SPSW_MODE_COMPOSITE), 0);
            /* the sparse merge leaves transparent source pixels alone: so
             * does the scalar loop up to NaN-free identities; compare where
             * the source was active, and elsewhere with the unmerged copy */
            for (int y = 0; y < 9; y++)
                for (int x = 0; x < 41; x++) {
                    const int in = y >= 1 && y < 8 && x >= 3 && x < 36;
                    const float *sp = in ? s.rgba + (size_t)(y - 1) * s.stride + 4 * (size_t)(x - 3) : NULL;
                    uint32_t su[4] = {0, 0, 0, 0};
                    if (sp) memcpy(su, sp, sizeof su);
                    const int act = sp && (su[0] | su[1] | su[2] | su[3]);
                    const float *want = (act ? d1.rgba : d3.rgba) + (size_t)y * d1.stride + 4 * (size_t)x;
                    assert_memory_equal(want, e.rgba + (size_t)y * e.stride + 4 * (size_t)x, 16);
                }
            spsw_plane_free(&e, NULL);
            free(u);
        }
        free(b);
        spsw_plane_free(&d1, NULL);
        spsw_plane_free(&d2, NULL);
        spsw_plane_free(&d3, NULL);
        spsw_plane_free(&s, NULL);
    }
}

static void put32(uint8_t *p, uint32_t v) { memcpy(p, &v, 4); } /* (the test host is little endian) */

/* Hostile encodings: refused, nothing written. */
static void test_hostile(void **state)
{
    (void)state;
    spsw_rect_t dr = {0, 0, 8, 2}, r = {0, 0, 8, 1};
    spsw_plane_t d;
    assert_int_equal(spsw_plane_alloc(&d, &dr, NULL), 0);
    for (int i = 0; i < 64; i++) d.rgba[i] = 0.25f;
    float keep[64];
    memcpy(keep, d.rgba, sizeof keep);
    uint8_t b[256];
    memset(b, 0, sizeof b);
    struct { const char *what; uint32_t hdr[6]; int nhdr; size_t len; } cases[] = {
        {"run past the row", {1, 6, 3}, 3, 12 + 48},
        {"zero count", {1, 2, 0}, 3, 12},
        {"too many runs", {5, 0, 1}, 3, 12 + 16},
        {"overlapping runs", {2, 0, 3, 2, 1}, 5, 0},
        {"truncated pixels", {1, 0, 3}, 3, 12 + 47},
        {"trailing bytes", {0}, 1, 5},
        {"count that wraps", {1, 1, 0xffffffffu}, 3, 12},
        {"truncated header", {1, 0}, 2, 8},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        memset(b, 0, sizeof b);
        for (int i = 0; i < cases[c].nhdr; i++) put32(b + 4 * i, cases[c].hdr[i]);
        size_t len = cases[c].len;
        if (c == 3) { /* run [0,3) then a run at 2: headers 1+2+16*3 bytes, then the second */
            put32(b, 2);
            put32(b + 4, 0);
            put32(b + 8, 3);
            put32(b + 12 + 48, 2);
            put32(b + 16 + 48, 1);
            len = 20 + 48 + 16;
        }
        const int rc = spsw_plane_merge_sparse(&d, &r, b, len, 1, SPSW_MODE_COMPOSITE);
        if (rc != SPSW_EFORMAT) fprintf(stderr, "%s: %d\n", cases[c].what, rc);
        assert_int_equal(rc, SPSW_EFORMAT);
        spsw_rect_t ext = {1, 2, 3, 4};
        assert_int_equal(spsw_plane_merge_sparse_extent(&d, &r, b, len, 0, SPSW_MODE_COMPOSITE, &ext), SPSW_EFORMAT);
        assert_int_equal(ext.w, 0);
        assert_int_equal(ext.h, 0);
        assert_int_equal(spsw_plane_place_sparse(&d, &r, b, len, SPSW_MODE_COMPOSITE), SPSW_EFORMAT);
        assert_int_equal(spsw_plane_sparse_check(&r, b, len, NULL), SPSW_EFORMAT);
        assert_memory_equal(d.rgba, keep, sizeof keep);
    }
    /* a well-formed image that the destination does not contain */
    put32(b, 0);
    assert_int_equal(spsw_plane_merge_sparse(&d, &(spsw_rect_t){4, 0, 8, 1}, b, 4, 0, SPSW_MODE_COMPOSITE),
                     SPSW_ERANGE);
    assert_int_equal(spsw_plane_merge_sparse(&d, &(spsw_rect_t){INT32_MAX, 0, 8, 1}, b, 4, 0, SPSW_MODE_COMPOSITE),
                     SPSW_EINVAL);
    assert_int_equal(spsw_plane_merge_sparse(&d, &r, b, 4, 0, (spsw_mode_t)9), SPSW_EINVAL);
    assert_memory_equal(d.rgba, keep, sizeof keep);
    spsw_plane_free(&d, NULL);
}

/* Reading only an active rect gives the encoding of the whole plane
 * (content inside the rect, zeros outside; rects larger than the content,
 * reaching past the plane, or missing it when it is empty; a view with a
 * larger stride); the merge's extent is the content's bounding rect; the
 * placement on a cleared plane is the merge's result bit for bit (-0.0
 * included) in every mode. */
static void test_active_rect_extent_place(void **state)
{
    (void)state;
    const spsw_rect_t pr = {5, 9, 41, 23};
    spsw_plane_t big, p;
    spsw_rect_t br = {5, 9, 41 + 6, 23};
    assert_int_equal(spsw_plane_alloc(&big, &br, NULL), 0);
    p = big; /* a view: the first 41 columns of a 47-wide plane */
    p.w = pr.w;
    for (int it = 0; it < 200; it++) {
        spsw_plane_clear(&big);
        /* content inside a random sub-rect c (in global coordinates) */
        const int cx = (int)(frand() * pr.w), cy = (int)(frand() * pr.h);
        const int cw = (int)(frand() * (pr.w - cx + 1)), ch = (int)(frand() * (pr.h - cy + 1));
        const float dens = it % 5 == 0 ? 1.0f : frand();
        for (int y = cy; y < cy + ch; y++)
            for (int x = cx; x < cx + cw; x++) {
                float *q = p.rgba + (size_t)y * p.stride + 4 * (size_t)x;
                if (frand() < dens) {
                    const float a = frand();
                    q[0] = a * frand();
                    q[1] = it % 7 == 0 ? -0.0f : a * frand(); /* (active: -0.0 is not +0.0) */
                    q[2] = a * frand();
                    q[3] = a;
                }
            }
        /* the content's true bounding rect */
        int bx0 = pr.w, bx1 = 0, by0 = pr.h, by1 = 0;
        for (int y = 0; y < pr.h; y++)
            for (int x = 0; x < pr.w; x++) {
                uint32_t u[4];
                memcpy(u, p.rgba + (size_t)y * p.stride + 4 * (size_t)x, sizeof u);
                if (u[0] | u[1] | u[2] | u[3]) {
                    if (x < bx0) bx0 = x;
                    if (x + 1 > bx1) bx1 = x + 1;
                    if (y < by0) by0 = y;
                    if (y + 1 > by1) by1 = y + 1;
                }
            }
        size_t len, alen;
        uint8_t *want = encode(&p, &len);
        const size_t cap = spsw_plane_sparse_bound(p.w, p.h);
        uint8_t *got = malloc(cap);
        const int m = (int)(frand() * 4); /* a margin, possibly past the plane */
        const spsw_rect_t acts[] = {
            {pr.x + cx, pr.y + cy, cw, ch},
            {pr.x + cx - m, pr.y + cy - m, cw + 2 * m, ch + 2 * m},
            {pr.x - 100, pr.y - 100, 1000, 1000},
        };
        for (int a = 0; a < 3; a++) {
            memset(got, 0xa5, cap);
            assert_int_equal(spsw_plane_encode_sparse_active(&p, &acts[a], got, cap, &alen), 0);
            assert_int_equal(alen, len);
            assert_memory_equal(got, want, len);
        }
        if (bx1 <= bx0) { /* nothing: a rect that misses the plane, or an empty one, says so too */
            const spsw_rect_t off[] = {{0, 0, 5, 9}, {pr.x + 3, pr.y + 3, 0, 0}};
            for (int a = 0; a < 2; a++) {
                assert_int_equal(spsw_plane_encode_sparse_active(&p, &off[a], got, cap, &alen), 0);
                assert_int_equal(alen, len);
                assert_memory_equal(got, want, len);
            }
        }
        /* the extent, and the placement against the merge */
        spsw_plane_t d1, d2;
        assert_int_equal(spsw_plane_alloc(&d1, &pr, NULL), 0);
        assert_int_equal(spsw_plane_alloc(&d2, &pr, NULL), 0);
        for (int mode = 0; mode < SPSW_MODE_COUNT; mode++) {
            spsw_plane_clear(&d1);
            spsw_plane_clear(&d2);
            spsw_rect_t ext;
            assert_int_equal(spsw_plane_merge_sparse_extent(&d1, &pr, want, len, mode & 1, (spsw_mode_t)mode, &ext),
                             0);
            if (bx1 <= bx0) {
                assert_int_equal(ext.w, 0);
                assert_int_equal(ext.h, 0);
            } else {
                assert_int_equal(ext.x, pr.x + bx0);
                assert_int_equal(ext.y, pr.y + by0);
                assert_int_equal(ext.w, bx1 - bx0);
                assert_int_equal(ext.h, by1 - by0);
            }
            spsw_plane_clear(&d1);
            assert_int_equal(spsw_plane_merge_sparse(&d1, &pr, want, len, 0, (spsw_mode_t)mode), 0);
            assert_int_equal(spsw_plane_place_sparse(&d2, &pr, want, len, (spsw_mode_t)mode), 0);
            assert_memory_equal(d1.rgba, d2.rgba, sizeof(float) * 4 * (size_t)pr.w * pr.h);
        }
        spsw_plane_free(&d1, NULL);
        spsw_plane_free(&d2, NULL);
        free(want);
        free(got);
    }
    /* a negative active rect is refused; a too small buffer as before */
    size_t len;
    uint8_t tiny[8];
    assert_int_equal(spsw_plane_encode_sparse_active(&p, &(spsw_rect_t){0, 0, -1, 3}, tiny, sizeof tiny, &len),
                     SPSW_EINVAL);
    assert_int_equal(spsw_plane_encode_sparse_active(&p, NULL, tiny, sizeof tiny, &len), SPSW_ERANGE);
    spsw_plane_free(&big, NULL);
}

/* The paper's tree from sparse images (the schedule of the core, one
 * accumulator per box): spsw_composite_tree's result, bit for bit. */
static void test_schedule_with_sparse_images(void **state)
{
    (void)state;
    spsw_volume_t *v;
    assert_int_equal(spsw_volume_synthetic(&v, "blobs", 40, NULL), 0);
    spsw_tf_t *tf = tu_default_tf(v);
    spsw_renderer_t *r;
    assert_int_equal(spsw_renderer_create(&r, NULL), 0);
    spsw_renderer_set_tf(r, tf);
    int dom[3] = {40, 40, 40};
    for (int n = 2; n <= 7; n += 5) {
        spsw_camera_t cam;
        assert_int_equal(spsw_camera_orbit(&cam, dom, NULL, 30, 20, 0, 30, 64, 64), 0);
        spsw_factor_t f;
        assert_int_equal(spsw_factor_compute(&f, &cam, dom, NULL), 0);
        spsw_partition_t *p;
        assert_int_equal(spsw_partition_create(&p, dom, n, NULL), 0);
        spsw_plane_t *own = calloc((size_t)n, sizeof *own), *acc = calloc((size_t)n, sizeof *acc);
        for (int i = 0; i < n; i++) {
            spsw_box_t b;
            spsw_rect_t fp;
            spsw_partition_box(p, i, &b, NULL);
            assert_int_equal(spsw_box_footprint(&f, &b, &fp), 0);
            assert_int_equal(spsw_plane_alloc(&own[i], &fp, NULL), 0);
            assert_int_equal(spsw_render_box(r, v, &f, &b, &own[i]), 0);
        }
        spsw_plane_t ref;
        spsw_rect_t all = {0, 0, f.width, f.height};
        assert_int_equal(spsw_plane_alloc(&ref, &all, NULL), 0);
        assert_int_equal(spsw_composite_tree(p, &f, own, &ref, NULL), 0);
        /* every box: accumulator over its top subtree's footprint, own image
         * first, then the scheduled merges; the senders' images are sparse.
         * Boxes run in reverse tree order: a sender is always later in the
         * order than the box it sends to. */
        for (int i = n - 1; i >= 0; i--) {
            spsw_schedule_t s;
            assert_int_equal(spsw_partition_schedule(p, i, &s), 0);
            spsw_box_t sb;
            spsw_rect_t fp;
            assert_int_equal(spsw_partition_subtree_box(p, s.target_kdnode, &sb), 0);
            assert_int_equal(spsw_box_footprint(&f, &sb, &fp), 0);
            assert_int_equal(spsw_plane_alloc(&acc[i], &fp, NULL), 0);
            assert_int_equal(spsw_plane_merge(&acc[i], &own[i], 0), 0);
            for (int m = 0; m < s.nmerge; m++) {
                const int from = s.merge[m].from;
                size_t len;
                uint8_t *b = encode(&acc[from], &len);
                const int in_front = spsw_partition_front_child(p, s.merge[m].kdnode, &f) == 1;
                const spsw_rect_t rr = {acc[from].x, acc[from].y, acc[from].w, acc[from].h};
                assert_int_equal(spsw_plane_merge_sparse(&acc[i], &rr, b, len, in_front, SPSW_MODE_COMPOSITE), 0);
                free(b);
            }
        }
        spsw_plane_t fin;
        assert_int_equal(spsw_plane_alloc(&fin, &all, NULL), 0);
        assert_int_equal(spsw_plane_merge(&fin, &acc[0], 0), 0);
        assert_true(tu_plane_maxdiff(&ref, &fin) == 0.0);
        for (int i = 0; i < n; i++) {
            spsw_plane_free(&own[i], NULL);
            spsw_plane_free(&acc[i], NULL);
        }
        free(own);
        free(acc);
        spsw_plane_free(&ref, NULL);
        spsw_plane_free(&fin, NULL);
        spsw_partition_destroy(p);
    }
    spsw_renderer_destroy(r);
    spsw_tf_destroy(tf);
    spsw_volume_destroy(v);
}

/* The encoding of plane p read pixel by pixel (the format's definition:
 * a pixel is active when any of its four floats has a bit set), against
 * which the encoder's block-wise scans are checked. */
static size_t ref_encode(const spsw_plane_t *p, uint8_t *b)
{
    size_t n = 0;
    for (int y = 0; y < p->h; y++) {
        const size_t at = n;
        uint32_t runs = 0;
        n += 4;
        const float *row = p->rgba + (size_t)y * p->stride;
        for (int x = 0; x < p->w;) {
            uint32_t u[4];
            memcpy(u, row + 4 * (size_t)x, 16);
            if (!(u[0] | u[1] | u[2] | u[3])) {
                x++;
                continue;
            }
            int e = x;
            for (; e < p->w; e++) {
                memcpy(u, row + 4 * (size_t)e, 16);
                if (!(u[0] | u[1] | u[2] | u[3])) break;
            }
            put32(b + n, (uint32_t)x);
            put32(b + n + 4, (uint32_t)(e - x));
            memcpy(b + n + 8, row + 4 * (size_t)x, 16 * (size_t)(e - x));
            n += 8 + 16 * (size_t)(e - x);
            runs++;
            x = e;
        }
        put32(b + at, runs);
    }
    return n;
}

/* Runs and gaps of every length from 1 to 9 at every offset of the
 * encoder's 4-pixel blocks, pixels with a single float set (each of the
 * four, -0.0 among them), inside and outside an active rect: the bytes are
 * the pixel-by-pixel encoding's. */
static void test_block_scan_equals_pixel_scan(void **state)
{
    (void)state;
    const spsw_rect_t r = {3, 5, 61, 40};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    const size_t cap = spsw_plane_sparse_bound(r.w, r.h);
    uint8_t *want = malloc(cap), *got = malloc(cap);
    assert_non_null(want);
    assert_non_null(got);
    for (int pass = 0; pass < 24; pass++) {
        memset(p.rgba, 0, sizeof(float) * 4 * (size_t)r.w * (size_t)r.h);
        for (int y = 0; y < r.h; y++) {
            float *row = p.rgba + (size_t)y * p.stride;
            int x = (y + pass) % 5; /* the first run's offset */
            const int on = 1 + (y + pass) % 9, off = 1 + (y * 7 + pass * 3) % 9;
            while (x < r.w) {
                for (int k = 0; k < on && x < r.w; k++, x++) {
                    const int which = (x + y + pass) % 5; /* 0..3: that float only; 4: all */
                    if (which == 4) {
                        row[4 * x] = row[4 * x + 1] = row[4 * x + 2] = 0.25f;
                        row[4 * x + 3] = 0.5f;
                    } else {
                        row[4 * x + which] = (pass & 1) ? -0.0f : 1e-30f * (float)(k + 1);
                    }
                }
                x += off;
            }
        }
        const size_t wl = ref_encode(&p, want);
        size_t len = 0;
        assert_int_equal(spsw_plane_encode_sparse(&p, got, cap, &len), 0);
        assert_int_equal(len, wl);
        assert_memory_equal(got, want, wl);
        /* through an active rect: the pixels outside it cleared first */
        const spsw_rect_t act = {r.x + pass % 7, r.y + 2, r.w - pass % 7 - 3, r.h - 5};
        for (int y = 0; y < r.h; y++)
            for (int x = 0; x < r.w; x++)
                if (x + r.x < act.x || x + r.x >= act.x + act.w || y + r.y < act.y || y + r.y >= act.y + act.h)
                    memset(p.rgba + (size_t)y * p.stride + 4 * (size_t)x, 0, 16);
        const size_t wl2 = ref_encode(&p, want);
        assert_int_equal(spsw_plane_encode_sparse_active(&p, &act, got, cap, &len), 0);
        assert_int_equal(len, wl2);
        assert_memory_equal(got, want, wl2);
    }
    free(want);
    free(got);
    spsw_plane_free(&p, NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip_and_sizes),
        cmocka_unit_test(test_merge_equals_plane_merge),
        cmocka_unit_test(test_over_bits_equal_scalar),
        cmocka_unit_test(test_hostile),
        cmocka_unit_test(test_schedule_with_sparse_images),
        cmocka_unit_test(test_active_rect_extent_place),
        cmocka_unit_test(test_block_scan_equals_pixel_scan),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
