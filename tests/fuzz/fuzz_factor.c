/* libFuzzer target of spsw_factor_compute on decoded cameras: the first 7
 * bytes choose the domain (2..513 per axis) and a spacing, the rest is a
 * FRAME payload decoded by spsw__dec_frame (lib/net/proto.c), as a node
 * does before factoring.  Oracle: a successful factorisation has a base
 * plane of 1..2^28 pixels, finite shear, offsets, eye, direction and warp;
 * every kd box footprint of a 1..8-way partition lies inside the base
 * plane (and allocates), every ray-cast footprint inside the screen, and
 * the BSP order is a permutation. */
#include "fuzz.h"

#include "proto.h"
#include "spsw_net.h"

static spsw_net_limits_t lim = {(size_t)256 << 20, (size_t)2 << 30, (size_t)1 << 20, 16384, 1024, 65536, 16};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 7) return 0;
    int dom[3];
    for (int i = 0; i < 3; i++) dom[i] = 2 + (data[2 * i] | (data[2 * i + 1] & 1) << 8);
    static const double sps[8] = {1, 0.5, 2, 1e-3, 1e3, 1e-300, 1e300, 0.7};
    double sp[3] = {sps[data[6] & 7], sps[(data[6] >> 3) & 7], 1.0};
    spsw__msg_frame_t m;
    if (spsw__dec_frame(data + 7, size - 7, &lim, &m) != SPSW__OK) return 0;
    spsw_factor_t f;
    int rc = spsw_factor_compute(&f, &m.cam, dom, sp);
    if (rc != SPSW_OK) {
        FUZZ_CHECK(rc == SPSW_EINVAL || rc == SPSW_ERANGE || rc == SPSW_EVIEW);
        return 0;
    }
    FUZZ_CHECK(f.width >= 1 && f.height >= 1 && (int64_t)f.width * f.height <= (1LL << 28));
    FUZZ_CHECK(f.axis >= 0 && f.axis < 3 && (f.kstep == 1 || f.kstep == -1));
    FUZZ_CHECK(isfinite(f.off_u) && isfinite(f.off_v) && isfinite(f.shear_u) && isfinite(f.shear_v));
    FUZZ_CHECK(isfinite(f.sample_dist));
    for (int i = 0; i < 9; i++) FUZZ_CHECK(isfinite(f.warp[i]));
    for (int i = 0; i < 3; i++) FUZZ_CHECK(isfinite(f.eye[i]) && isfinite(f.dir[i]));
    for (int k = 0; k < dom[f.axis]; k += dom[f.axis] - 1) {
        double s, tu, tv;
        spsw_factor_slice(&f, k, &s, &tu, &tv);
        FUZZ_CHECK(isfinite(s) && isfinite(tu) && isfinite(tv));
    }
    int n = 1 + (data[6] >> 6) + ((data[5] >> 1) & 4); /* 1..8 */
    spsw_partition_t *p = NULL;
    if (spsw_partition_create(&p, dom, n, NULL) != 0) return 0;
    int order[8];
    FUZZ_CHECK(spsw_partition_order(p, &f, order) == 0);
    int seen = 0;
    for (int i = 0; i < n; i++) {
        FUZZ_CHECK(order[i] >= 0 && order[i] < n && !(seen & (1 << order[i])));
        seen |= 1 << order[i];
        spsw_box_t b;
        spsw_rect_t fp;
        FUZZ_CHECK(spsw_partition_box(p, i, &b, NULL) == 0);
        FUZZ_CHECK(spsw_box_footprint(&f, &b, &fp) == 0);
        FUZZ_CHECK(fp.w >= 0 && fp.h >= 0);
        if (fp.w > 0) {
            FUZZ_CHECK(fp.x >= 0 && fp.y >= 0 && fp.x + fp.w <= f.width && fp.y + fp.h <= f.height);
            spsw_plane_t pl;
            FUZZ_CHECK(spsw_plane_alloc(&pl, &fp, NULL) == 0);
            spsw_plane_free(&pl, NULL);
        }
        FUZZ_CHECK(spsw_raycast_footprint(&f, &b, &fp) == 0);
        if (fp.w > 0)
            FUZZ_CHECK(fp.x >= 0 && fp.y >= 0 && fp.x + fp.w <= m.cam.width && fp.y + fp.h <= m.cam.height);
    }
    spsw_partition_destroy(p);
    return 0;
}
