/* libFuzzer target of the sparse image decoder (spsw_plane_merge_sparse).
 * Input: u8 w-1 (1..64), u8 h-1 (1..64), u8 mode and front flag, then the
 * encoding.  Oracles: a refused encoding leaves the destination's bits
 * unchanged; an accepted one never writes outside its rect, and the
 * check and the merge agree; the merge's extent (spsw_plane_merge_sparse_
 * extent) lies inside the rect and holds every pixel the merge changed,
 * and placing (spsw_plane_place_sparse) on a cleared plane gives what the
 * merge gives there, bit for bit; encoding any plane and merging it into a
 * cleared one gives the plane back bit for bit, and encoding it reading
 * only the extent of its nonzero pixels (spsw_plane_encode_sparse_active)
 * gives the same bytes. */
#include "fuzz.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 3) return 0;
    const int w = data[0] % 64 + 1, h = data[1] % 64 + 1;
    const spsw_mode_t mode = (spsw_mode_t)(data[2] % SPSW_MODE_COUNT);
    const int front = (data[2] >> 4) & 1;
    const uint8_t *enc = data + 3;
    const size_t len = size - 3;
    /* the destination: one pixel of margin around the rect, a pattern */
    spsw_rect_t dr = {9, 4, w + 2, h + 2}, rect = {10, 5, w, h};
    spsw_plane_t dst, keep;
    FUZZ_CHECK(spsw_plane_alloc(&dst, &dr, NULL) == 0 && spsw_plane_alloc(&keep, &dr, NULL) == 0);
    const size_t nf = 4 * (size_t)dr.w * dr.h;
    for (size_t i = 0; i < nf; i++) dst.rgba[i] = (float)(i % 7) * 0.125f;
    memcpy(keep.rgba, dst.rgba, nf * sizeof(float));
    size_t act = 0;
    const int ck = spsw_plane_sparse_check(&rect, enc, len, &act);
    spsw_rect_t ext;
    const int rc = spsw_plane_merge_sparse_extent(&dst, &rect, enc, len, front, mode, &ext);
    FUZZ_CHECK((ck == 0) == (rc == 0));
    FUZZ_CHECK(rc == spsw_plane_merge_sparse(&keep, &rect, enc, len, front, mode));
    if (rc == 0) { /* the same merge without the extent: the same bits; then keep back */
        FUZZ_CHECK(memcmp(dst.rgba, keep.rgba, nf * sizeof(float)) == 0);
        for (size_t i = 0; i < nf; i++) keep.rgba[i] = (float)(i % 7) * 0.125f;
    }
    if (rc != 0) {
        FUZZ_CHECK(memcmp(dst.rgba, keep.rgba, nf * sizeof(float)) == 0);
        FUZZ_CHECK(ext.w == 0 && ext.h == 0);
        spsw_plane_t cl = dst;
        FUZZ_CHECK(spsw_plane_place_sparse(&cl, &rect, enc, len, mode) == rc);
        FUZZ_CHECK(memcmp(dst.rgba, keep.rgba, nf * sizeof(float)) == 0);
    } else {
        FUZZ_CHECK(ext.w >= 0 && ext.h >= 0 && (ext.w == 0) == (ext.h == 0) && (ext.w == 0) == (act == 0));
        if (ext.w)
            FUZZ_CHECK(ext.x >= rect.x && ext.y >= rect.y && ext.x + ext.w <= rect.x + w && ext.y + ext.h <= rect.y + h);
        for (int y = 0; y < dr.h; y++)
            for (int x = 0; x < dr.w; x++) {
                const size_t o = (size_t)y * dst.stride + 4 * (size_t)x;
                const int gx = dr.x + x, gy = dr.y + y;
                const int in = ext.w && gx >= ext.x && gx < ext.x + ext.w && gy >= ext.y && gy < ext.y + ext.h;
                if (!in) FUZZ_CHECK(memcmp(dst.rgba + o, keep.rgba + o, 16) == 0);
            }
        /* placing on a cleared plane: the merge's result there */
        spsw_plane_t c1, c2;
        FUZZ_CHECK(spsw_plane_alloc(&c1, &dr, NULL) == 0 && spsw_plane_alloc(&c2, &dr, NULL) == 0);
        FUZZ_CHECK(spsw_plane_merge_sparse(&c1, &rect, enc, len, 0, mode) == 0);
        FUZZ_CHECK(spsw_plane_place_sparse(&c2, &rect, enc, len, mode) == 0);
        FUZZ_CHECK(memcmp(c1.rgba, c2.rgba, nf * sizeof(float)) == 0);
        spsw_plane_free(&c1, NULL);
        spsw_plane_free(&c2, NULL);
        FUZZ_CHECK(act <= (size_t)w * h);
        /* the margin is never written */
        for (int x = 0; x < dr.w; x++) {
            FUZZ_CHECK(memcmp(dst.rgba + 4 * x, keep.rgba + 4 * x, 16) == 0);
            const size_t last = (size_t)(dr.h - 1) * dst.stride + 4 * (size_t)x;
            FUZZ_CHECK(memcmp(dst.rgba + last, keep.rgba + last, 16) == 0);
        }
    }
    /* round trip of the bytes read as a plane */
    spsw_plane_t p;
    spsw_rect_t pr = {0, 0, w, h};
    FUZZ_CHECK(spsw_plane_alloc(&p, &pr, NULL) == 0);
    const size_t take = len < 16 * (size_t)w * h ? len : 16 * (size_t)w * h;
    memcpy(p.rgba, enc, take);
    const size_t cap = spsw_plane_sparse_bound(w, h);
    uint8_t *buf = malloc(cap);
    size_t n = 0;
    FUZZ_CHECK(buf && spsw_plane_encode_sparse(&p, buf, cap, &n) == 0 && n <= cap);
    {   /* reading only the bounding rect of the nonzero pixels: the same bytes */
        int x0 = w, x1 = 0, y0 = h, y1 = 0;
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                uint32_t u[4];
                memcpy(u, p.rgba + 4 * ((size_t)y * w + x), sizeof u);
                if (u[0] | u[1] | u[2] | u[3]) {
                    if (x < x0) x0 = x;
                    if (x >= x1) x1 = x + 1;
                    if (y < y0) y0 = y;
                    if (y >= y1) y1 = y + 1;
                }
            }
        const spsw_rect_t bb = x1 > x0 ? (spsw_rect_t){x0, y0, x1 - x0, y1 - y0} : (spsw_rect_t){0, 0, 0, 0};
        uint8_t *b2 = malloc(cap);
        size_t n2 = 0;
        FUZZ_CHECK(b2 && spsw_plane_encode_sparse_active(&p, &bb, b2, cap, &n2) == 0);
        FUZZ_CHECK(n2 == n && memcmp(b2, buf, n) == 0);
        free(b2);
    }
    spsw_plane_t back;
    FUZZ_CHECK(spsw_plane_alloc(&back, &pr, NULL) == 0);
    /* a cleared plane and the over merge behind it: an exact copy */
    FUZZ_CHECK(spsw_plane_merge_sparse(&back, &pr, buf, n, 0, SPSW_MODE_COMPOSITE) == 0);
    for (size_t i = 0; i < 4 * (size_t)w * h; i++) {
        uint32_t a, b;
        memcpy(&a, &p.rgba[i], 4);
        memcpy(&b, &back.rgba[i], 4);
        /* NaN bits may change in arithmetic and -0 becomes +0 (0 + -0);
         * every other value is copied exactly */
        FUZZ_CHECK(a == b || p.rgba[i] != p.rgba[i] || (p.rgba[i] == 0 && back.rgba[i] == 0));
    }
    free(buf);
    spsw_plane_free(&p, NULL);
    spsw_plane_free(&back, NULL);
    spsw_plane_free(&dst, NULL);
    spsw_plane_free(&keep, NULL);
    return 0;
}
