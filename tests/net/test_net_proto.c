/* cmocka: the wire protocol codec — header checks, every message's round
 * trip, and hostile input (truncation, bad fields, random bytes). */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "net.h"
#include "proto.h"

static spsw_net_limits_t lim(void)
{
    spsw_net_limits_t l;
    spsw_net_limits_default(&l);
    return l;
}

static void test_header_roundtrip(void **st)
{
    (void)st;
    uint8_t b[SPSW__HDR_SIZE + 8];
    spsw__hdr_t h = {SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_DONE, 77, 5, 8}, g;
    spsw__hdr_write(b, &h);
    assert_memory_equal(b, "SPSW", 4); /* magic reads "SPSW" on the wire */
    assert_int_equal(spsw__hdr_parse(b, sizeof b, 1 << 20, &g), SPSW__OK);
    assert_int_equal(g.type, SPSW__MSG_DONE);
    assert_int_equal(g.frame, 77);
    assert_int_equal(g.sender, 5);
    assert_int_equal(g.length, 8);
}

static void test_header_rejects(void **st)
{
    (void)st;
    uint8_t b[64];
    spsw__hdr_t h = {SPSW__MAGIC, SPSW_PROTOCOL_VERSION, SPSW__MSG_READY, 0, 0, 0}, g;
    for (size_t n = 0; n < SPSW__HDR_SIZE; n++) {
        spsw__hdr_write(b, &h);
        assert_int_equal(spsw__hdr_parse(b, n, 1 << 20, &g), SPSW__R_SHORT);
    }
    spsw__hdr_t bad = h;
    bad.magic = 0x12345678;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_MAGIC);
    bad = h;
    bad.version = SPSW_PROTOCOL_VERSION + 1;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_VERSION);
    bad = h;
    bad.type = 0;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_TYPE);
    bad.type = SPSW__MSG_TYPE_MAX + 1;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_TYPE);
    bad = h;
    bad.length = UINT64_MAX;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_OVERSIZE);
    bad.length = (1 << 20); /* header + length exceeds the bound by the header size */
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE, 1 << 20, &g), SPSW__R_OVERSIZE);
    bad.length = 10; /* declares 10, carries 4 */
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE + 4, 1 << 20, &g), SPSW__R_LENGTH);
    bad.length = 4;
    spsw__hdr_write(b, &bad);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE + 10, 1 << 20, &g), SPSW__R_LENGTH);
    assert_int_equal(spsw__hdr_parse(b, SPSW__HDR_SIZE + 4, 1 << 20, &g), SPSW__OK);
}

/* Every strict prefix of a valid message's payload must be refused by its
 * decoder, and so must the payload with a trailing byte. */
typedef int (*dec_fn)(const uint8_t *pl, size_t n);

static void check_prefixes(const spsw__wbuf_t *w, dec_fn dec)
{
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(w->p, w->len, 1 << 28, &h), SPSW__OK);
    const uint8_t *pl = w->p + SPSW__HDR_SIZE;
    size_t n = w->len - SPSW__HDR_SIZE;
    assert_int_equal(dec(pl, n), SPSW__OK);
    for (size_t k = 0; k < n; k++) {
        /* copy so ASan sees reads past the prefix */
        uint8_t *c = malloc(k ? k : 1);
        memcpy(c, pl, k);
        assert_int_not_equal(dec(c, k), SPSW__OK);
        free(c);
    }
    uint8_t *c = malloc(n + 1);
    memcpy(c, pl, n);
    c[n] = 0;
    assert_int_not_equal(dec(c, n + 1), SPSW__OK);
    free(c);
}

static int dec_reg(const uint8_t *pl, size_t n)
{
    spsw__msg_register_t m;
    return spsw__dec_register(pl, n, &m);
}

static void test_register(void **st)
{
    (void)st;
    spsw__msg_register_t m, g;
    memset(&m, 0, sizeof m);
    m.pid = 1234;
    snprintf(m.host, sizeof m.host, "host-a");
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://127.0.0.1:5000");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_register(&w, &m);
    assert_int_equal(w.err, 0);
    assert_int_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    assert_int_equal(g.pid, 1234);
    assert_string_equal(g.host, "host-a");
    assert_string_equal(g.endpoint, "tcp://127.0.0.1:5000");
    check_prefixes(&w, dec_reg);
    /* a control character in a string is refused */
    w.len = 0;
    snprintf(m.host, sizeof m.host, "bad\nhost");
    spsw__enc_register(&w, &m);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    /* unknown flags are refused */
    w.len = 0;
    snprintf(m.host, sizeof m.host, "ok");
    m.flags = 2;
    spsw__enc_register(&w, &m);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    /* in situ: the declared block travels; inconsistent declarations are refused */
    m.flags = SPSW__REG_INSITU;
    m.owned = (spsw_box_t){{0, 0, 8}, {16, 16, 16}};
    m.array = (spsw_box_t){{0, 0, 7}, {16, 16, 16}};
    m.domain[0] = m.domain[1] = m.domain[2] = 16;
    m.spacing[0] = m.spacing[1] = m.spacing[2] = 0.5;
    m.dtype = SPSW_F32;
    w.len = 0;
    spsw__enc_register(&w, &m);
    assert_int_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    assert_memory_equal(&g.array, &m.array, sizeof m.array);
    assert_int_equal(g.dtype, SPSW_F32);
    check_prefixes(&w, dec_reg);
    spsw__msg_register_t b = m;
    b.array.lo[2] = 9; /* array does not hold the owned box */
    w.len = 0;
    spsw__enc_register(&w, &b);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    b = m;
    b.dtype = 0;
    w.len = 0;
    spsw__enc_register(&w, &b);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    b.dtype = SPSW_F64 + 1;
    w.len = 0;
    spsw__enc_register(&w, &b);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    for (int dt = SPSW_U8; dt <= SPSW_F64; dt++) { /* every native dtype is declared */
        b.dtype = (uint8_t)dt;
        w.len = 0;
        spsw__enc_register(&w, &b);
        assert_int_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
        assert_int_equal(g.dtype, dt);
    }
    b = m;
    b.owned.hi[0] = 17; /* outside the domain */
    w.len = 0;
    spsw__enc_register(&w, &b);
    assert_int_not_equal(spsw__dec_register(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    /* an over-long string cannot be encoded */
    w.len = 0;
    char longs[400];
    memset(longs, 'a', sizeof longs - 1);
    longs[sizeof longs - 1] = 0;
    spsw__put_str(&w, longs);
    assert_int_equal(w.err, SPSW_ERANGE);
    spsw__wbuf_free(&w);
}

static spsw__msg_assign_t good_assign(void)
{
    spsw__msg_assign_t a;
    memset(&a, 0, sizeof a);
    a.session = 0x0123456789abcdefull;
    a.index = 1;
    a.nnodes = 2;
    a.domain[0] = a.domain[1] = a.domain[2] = 32;
    a.spacing[0] = a.spacing[1] = a.spacing[2] = 1.0;
    a.owned = (spsw_box_t){{16, 0, 0}, {32, 32, 32}};
    a.ghost = (spsw_box_t){{15, 0, 0}, {32, 32, 32}};
    a.dtype = SPSW_U8;
    a.block_bytes = 17 * 32 * 32;
    a.kdnodes = 3;
    a.leaf = 2;
    a.target = 0;
    a.target_kdnode = 2;
    a.target_box = a.owned; /* a leaf that sends its own box */
    snprintf(a.target_endpoint, sizeof a.target_endpoint, "tcp://127.0.0.1:4000");
    return a;
}

static int dec_asg(const uint8_t *pl, size_t n)
{
    spsw__msg_assign_t m;
    spsw_net_limits_t l = lim();
    return spsw__dec_assign(pl, n, &l, &m);
}

static int assign_ok(const spsw__msg_assign_t *a, const spsw_net_limits_t *l)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_assign(&w, a);
    spsw__msg_assign_t g;
    int rc = spsw__dec_assign(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, l, &g);
    spsw__wbuf_free(&w);
    return rc;
}

static void test_assign(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    spsw__msg_assign_t a = good_assign(), g;
    a.nmerge = 0;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_assign(&w, &a);
    assert_int_equal(spsw__dec_assign(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g), 0);
    assert_int_equal(g.block_bytes, a.block_bytes);
    assert_true(g.session == a.session);
    assert_memory_equal(&g.target_box, &a.target_box, sizeof a.target_box);
    {   /* a session of 0 is no session: refused */
        spsw__msg_assign_t z = a;
        z.session = 0;
        spsw__wbuf_t wz;
        spsw__wbuf_init(&wz, NULL);
        spsw__enc_assign(&wz, &z);
        assert_int_equal(spsw__dec_assign(wz.p + SPSW__HDR_SIZE, wz.len - SPSW__HDR_SIZE, &l, &g), SPSW__R_FIELDS);
        spsw__wbuf_free(&wz);
    }
    assert_string_equal(g.target_endpoint, a.target_endpoint);
    check_prefixes(&w, dec_asg);
    spsw__wbuf_free(&w);
    /* root with one merge */
    a = good_assign();
    a.index = 0;
    a.owned = (spsw_box_t){{0, 0, 0}, {16, 32, 32}};
    a.ghost = (spsw_box_t){{0, 0, 0}, {18, 32, 32}};
    a.block_bytes = 18 * 32 * 32;
    a.leaf = 1;
    a.target = -1;
    a.target_kdnode = 0;
    a.target_box = (spsw_box_t){{0, 0, 0}, {32, 32, 32}}; /* the root: the whole domain */
    a.target_endpoint[0] = 0;
    a.nmerge = 1;
    a.merge[0] = (spsw__merge_t){0, 2, 1};
    assert_int_equal(assign_ok(&a, &l), 0);
    spsw__msg_assign_t b;
    b = a; b.block_bytes++;                      assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.ghost.lo[0] = 1;                    assert_int_not_equal(assign_ok(&b, &l), 0); /* ghost misses owned */
    b = a; b.owned.hi[1] = 33;                   assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.target_box.lo[0] = 1;               assert_int_not_equal(assign_ok(&b, &l), 0); /* misses owned */
    b = a; b.target_box.hi[2] = 33;              assert_int_not_equal(assign_ok(&b, &l), 0); /* past the domain */
    b = a; b.target_box.hi[0] = 16;              assert_int_equal(assign_ok(&b, &l), 0);     /* just the box */
    b = a; b.target = 0;                         assert_int_not_equal(assign_ok(&b, &l), 0); /* to itself */
    b = a; b.target = 5;                         assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.kdnodes = 7;                        assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.dtype = 9;                          assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.dtype = 0;                          assert_int_not_equal(assign_ok(&b, &l), 0); /* in situ needs 0 bytes */
    b = a; b.dtype = 0; b.block_bytes = 0;       assert_int_equal(assign_ok(&b, &l), 0);
    /* every native dtype travels, block_bytes = ghost voxels x its size */
    for (int dt = SPSW_U8; dt <= SPSW_F64; dt++) {
        b = a;
        b.dtype = (uint8_t)dt;
        b.block_bytes = 18 * 32 * 32 * (uint64_t)spsw_dtype_size((spsw_dtype_t)dt);
        assert_int_equal(assign_ok(&b, &l), 0);
        b.block_bytes = 18 * 32 * 32;
        if (dt != SPSW_U8 && dt != SPSW_I8) assert_int_not_equal(assign_ok(&b, &l), 0);
    }
    b = a; b.merge[0].from = 0;                  assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.merge[0].child = 3;                 assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.spacing[2] = -1;                    assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.spacing[1] = NAN;                   assert_int_not_equal(assign_ok(&b, &l), 0);
    b = a; b.nnodes = 5000;                      assert_int_not_equal(assign_ok(&b, &l), 0);
    /* the configured volume bound */
    spsw_net_limits_t small = l;
    small.max_volume_bytes = 1000;
    assert_int_not_equal(assign_ok(&a, &small), 0);
    /* nmerge above the array size is refused before reading */
    spsw__wbuf_init(&w, NULL);
    b = a;
    b.nmerge = 1;
    spsw__enc_assign(&w, &b);
    /* patch nmerge (the u32 before the merge list) to a huge count */
    size_t at = w.len - 12 - 4;
    w.p[at] = 0xff; w.p[at + 1] = 0xff; w.p[at + 2] = 0xff; w.p[at + 3] = 0x7f;
    assert_int_not_equal(spsw__dec_assign(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g), 0);
    spsw__wbuf_free(&w);
}

static void test_block(void **st)
{
    (void)st;
    uint8_t pl[16 + 4];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, pl, sizeof pl);
    spsw__put_u64(&w, 96);
    spsw__put_u64(&w, 100);
    spsw__put_u32(&w, 0xabcdef01);
    uint64_t off, total;
    const uint8_t *d;
    size_t n;
    assert_int_equal(spsw__dec_block(pl, sizeof pl, &off, &total, &d, &n), 0);
    assert_int_equal(off, 96);
    assert_int_equal(n, 4);
    /* past the end of the block */
    w.len = 0;
    spsw__put_u64(&w, 97);
    spsw__put_u64(&w, 100);
    assert_int_not_equal(spsw__dec_block(pl, sizeof pl, &off, &total, &d, &n), 0);
    /* offset beyond total, empty chunk */
    w.len = 0;
    spsw__put_u64(&w, UINT64_MAX);
    spsw__put_u64(&w, 100);
    assert_int_not_equal(spsw__dec_block(pl, sizeof pl, &off, &total, &d, &n), 0);
    assert_int_not_equal(spsw__dec_block(pl, 16, &off, &total, &d, &n), 0);
    assert_int_not_equal(spsw__dec_block(pl, 7, &off, &total, &d, &n), 0);
}

static spsw__msg_frame_t good_frame(uint8_t *front)
{
    spsw__msg_frame_t m;
    memset(&m, 0, sizeof m);
    int dom[3] = {32, 32, 32};
    spsw_camera_orbit(&m.cam, dom, NULL, 30, 20, 0, 0, 64, 48);
    m.tf_serial = 3;
    m.ert = 0.95f;
    m.mode = SPSW_MODE_AVERAGE;
    m.has_crop = 1;
    m.crop = (spsw_box_t){{1, 2, 3}, {10, 20, 30}};
    m.nclip = 2;
    m.method = SPSW_RAYCAST;
    m.step = 0.25f;
    m.supersample = 3;
    m.clip[0][0] = 1; m.clip[0][3] = -2.5;
    m.clip[1][2] = -1; m.clip[1][3] = 0.25;
    spsw_shading_default(&m.shading);
    m.kdnodes = 3;
    front[0] = 1;
    front[1] = front[2] = 0;
    m.front = front;
    return m;
}

static int dec_frm(const uint8_t *pl, size_t n)
{
    spsw__msg_frame_t m;
    spsw_net_limits_t l = lim();
    return spsw__dec_frame(pl, n, &l, &m);
}

static int frame_ok(const spsw__msg_frame_t *m)
{
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_frame(&w, 9, m);
    int rc = dec_frm(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE);
    spsw__wbuf_free(&w);
    return rc;
}

static void test_frame(void **st)
{
    (void)st;
    uint8_t front[3];
    spsw__msg_frame_t m = good_frame(front), g;
    spsw_net_limits_t l = lim();
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_frame(&w, 9, &m);
    assert_int_equal(spsw__dec_frame(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g), 0);
    assert_memory_equal(g.cam.view, m.cam.view, sizeof m.cam.view);
    assert_int_equal(g.cam.width, 64);
    assert_int_equal(g.cam.height, 48);
    assert_true(g.ert == m.ert);
    assert_int_equal(g.mode, SPSW_MODE_AVERAGE);
    assert_int_equal(g.has_crop, 1);
    assert_memory_equal(&g.crop, &m.crop, sizeof m.crop);
    assert_int_equal(g.nclip, 2);
    assert_int_equal(g.method, SPSW_RAYCAST);
    assert_true(g.step == 0.25f);
    assert_int_equal(g.supersample, 3);
    assert_memory_equal(g.clip, m.clip, 2 * sizeof m.clip[0]);
    assert_memory_equal(&g.shading, &m.shading, sizeof m.shading);
    assert_memory_equal(g.front, front, 3);
    check_prefixes(&w, dec_frm);
    spsw__wbuf_free(&w);
    spsw__msg_frame_t b;
    uint8_t f2[3] = {2, 0, 0};
    b = m; b.ert = 0;                  assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.ert = 1.5f;               assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.cam.width = 0;            assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.cam.height = 100000;      assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.cam.view[3] = NAN;        assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.cam.view[5] = INFINITY;   assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.shading.n_lights = 9;     assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.front = f2;               assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.cam.projection = (spsw_projection_t)7; assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.mode = SPSW_MODE_COUNT;   assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.mode = 255;               assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.has_crop = 2;             assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.crop.hi[1] = 2;           assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.has_crop = 0; b.crop.hi[1] = 2; assert_int_equal(frame_ok(&b), 0); /* no crop: not checked */
    b = m; b.nclip = 7;                assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.method = 2;               assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.step = 0;                 assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.supersample = 0;          assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.compositing = SPSW_COMPOSITING_SWAP; assert_int_equal(frame_ok(&b), 0);
    b = m; b.compositing = SPSW_COMPOSITING_AUTO; assert_int_not_equal(frame_ok(&b), 0); /* resolved by the server */
    b = m; b.compositing = 255;        assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.supersample = SPSW_MAX_SUPERSAMPLE + 1; assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.step = NAN;               assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.method = SPSW_SHEARWARP; b.step = 0; assert_int_equal(frame_ok(&b), 0); /* unused */
    b = m; b.clip[1][1] = NAN;         assert_int_not_equal(frame_ok(&b), 0);
    b = m; b.clip[0][0] = 0;           assert_int_not_equal(frame_ok(&b), 0);
}

static int dec_img(const uint8_t *pl, size_t n)
{
    spsw__msg_image_t m;
    spsw_net_limits_t l = lim();
    return spsw__dec_image(pl, n, &l, &m);
}

static void test_image(void **st)
{
    (void)st;
    spsw_rect_t r = {3, 4, 5, 2};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    for (int i = 0; i < 5 * 2 * 4; i++) p.rgba[i] = (float)i / 64.0f;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_image_tok(&w, 4, 2, 6, 0xfeedull, &p);
    size_t sz;
    assert_int_equal(spsw__image_msg_size(&r, &sz), 0);
    assert_true(w.len <= sz); /* the bound of the sparse encoding */
    assert_int_equal(w.len, SPSW__HDR_SIZE + 28 + 2 * (4 + 8 + 16 * 5)); /* each row one run of 5 */
    spsw__msg_image_t m;
    spsw_net_limits_t l = lim();
    assert_int_equal(spsw__dec_image(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &m), 0);
    assert_int_equal(m.kdnode, 6);
    assert_true(m.token == 0xfeedull);
    assert_memory_equal(&m.rect, &r, sizeof r);
    float back[40] = {0};
    spsw_plane_t bp = {3, 4, 5, 2, 20, back};
    assert_int_equal(spsw_plane_merge_sparse(&bp, &m.rect, m.enc, m.enc_len, 0, SPSW_MODE_COMPOSITE), 0);
    assert_memory_equal(back, p.rgba, sizeof back);
    check_prefixes(&w, dec_img);
    /* empty image */
    spsw__wbuf_free(&w);
    spsw_plane_t e;
    memset(&e, 0, sizeof e);
    spsw__wbuf_init(&w, NULL);
    spsw__enc_image(&w, 4, 2, 6, &e);
    assert_int_equal(spsw__dec_image(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &m), 0);
    assert_int_equal(m.rect.w, 0);
    assert_null(m.enc);
    /* a well-formed header with a hostile encoding: a run past its row, a
     * count that wraps, trailing bytes, a missing row: all refused */
    {
        const uint32_t encs[][6] = {{1, 4, 3, 0, 0, 0}, {1, 1, 0xffffffffu, 0, 0, 0}, {0, 0, 7, 0, 0, 0}, {0, 0, 0, 0, 0, 0}};
        const size_t lens[] = {12, 12, 12, 4};
        for (size_t c = 0; c < 4; c++) {
            spsw__wbuf_t q;
            spsw__wbuf_init(&q, NULL);
            spsw__msg_begin(&q, SPSW__MSG_IMAGE, 4, 2);
            spsw__put_i32(&q, 6);
            spsw__put_i32(&q, 3);
            spsw__put_i32(&q, 4);
            spsw__put_i32(&q, 5);
            spsw__put_i32(&q, c == 3 ? 2 : 1); /* h: case 3 has one row of two */
            spsw__put_u64(&q, 0xfeedull);
            for (size_t i = 0; i < lens[c] / 4; i++) spsw__put_u32(&q, encs[c][i]);
            spsw__msg_finish(&q);
            assert_int_equal(spsw__dec_image(q.p + SPSW__HDR_SIZE, q.len - SPSW__HDR_SIZE, &l, &m), SPSW__R_FIELDS);
            spsw__wbuf_free(&q);
        }
    }
    /* w = 0 with h > 0, negative and huge sizes */
    uint8_t pl[20];
    spsw__wbuf_t q;
    int bad[][5] = {{0, 0, 0, 0, 5}, {0, 0, 0, -1, -1}, {0, 0, 0, 100000, 1}, {-5, 0, 0, 1, 1}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        spsw__wbuf_fixed(&q, pl, sizeof pl);
        for (int k = 0; k < 5; k++) spsw__put_i32(&q, bad[i][k]);
        assert_int_not_equal(spsw__dec_image(pl, sizeof pl, &l, &m), 0);
    }
    /* a rect whose pixel count overflows 32-bit products, with a tiny body */
    spsw__wbuf_fixed(&q, pl, sizeof pl);
    int huge[5] = {0, 0, 0, 16384, 16384};
    for (int k = 0; k < 5; k++) spsw__put_i32(&q, huge[k]);
    assert_int_not_equal(spsw__dec_image(pl, sizeof pl, &l, &m), 0);
    spsw__wbuf_free(&w);
    spsw_plane_free(&p, NULL);
}

static int dec_tfm(const uint8_t *pl, size_t n)
{
    spsw__msg_tf_t m;
    spsw_net_limits_t l = lim();
    return spsw__dec_tf(pl, n, &l, &m);
}

static void test_tf(void **st)
{
    (void)st;
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create_default(&tf, 0, 255, NULL), 0);
    spsw_tf_info_t info;
    assert_int_equal(spsw_tf_get_info(tf, &info), 0);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_tf(&w, 7, &info);
    spsw__msg_tf_t m;
    spsw_net_limits_t l = lim();
    assert_int_equal(spsw__dec_tf(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &m), 0);
    assert_int_equal(m.serial, 7);
    assert_int_equal(m.entries, info.entries);
    float *t = malloc(sizeof(float) * 4 * (size_t)m.entries);
    spsw__floats_from_le(t, m.table_le, (size_t)m.entries * 4);
    assert_memory_equal(t, info.table, sizeof(float) * 4 * (size_t)m.entries);
    free(t);
    check_prefixes(&w, dec_tfm);
    /* a table value outside [0,1] */
    float *bad = (float *)(void *)(w.p + w.len - 4); /* last float, LE host */
    float keep = *bad;
    *bad = 2.0f;
    assert_int_not_equal(spsw__dec_tf(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &m), 0);
    *bad = keep;
    /* the entries bound */
    spsw_net_limits_t small = l;
    small.max_tf_entries = 16;
    assert_int_not_equal(spsw__dec_tf(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &small, &m), 0);
    spsw__wbuf_free(&w);
    spsw_tf_destroy(tf);
}

static void test_small_messages(void **st)
{
    (void)st;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_done(&w, 3, 1, 1.5, 2.5);
    double a, b;
    assert_int_equal(spsw__dec_done(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &a, &b), 0);
    assert_true(a == 1.5 && b == 2.5);
    assert_int_not_equal(spsw__dec_done(w.p + SPSW__HDR_SIZE, 8, &a, &b), 0);
    w.len = 0;
    spsw__enc_error(&w, 3, 1, SPSW_ENOMEM, "no\tmemory");
    int32_t code;
    char msg[64];
    assert_int_equal(spsw__dec_error(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &code, msg, sizeof msg), 0);
    assert_int_equal(code, SPSW_ENOMEM);
    assert_string_equal(msg, "no?memory"); /* control characters replaced */
    char tiny[4];
    assert_int_not_equal(spsw__dec_error(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &code, tiny, sizeof tiny), 0);
    w.len = 0;
    spsw__enc_simple(&w, SPSW__MSG_STOP, 1, -1);
    assert_int_equal(w.len, SPSW__HDR_SIZE);
    assert_int_equal(spsw__dec_empty(w.p + SPSW__HDR_SIZE, 0), 0);
    assert_int_not_equal(spsw__dec_empty(w.p, 1), 0);
    spsw__wbuf_free(&w);
    assert_string_equal(spsw__msg_name(SPSW__MSG_IMAGE), "IMAGE");
    assert_string_equal(spsw__msg_name(400), "unknown");
}

/* Random payloads through every decoder: no crash, no read out of bounds
 * (ASan), and whatever a decoder accepts satisfies the bounds it promises,
 * with its pointers inside the payload.  Half the payloads are valid
 * messages with a few bytes changed, truncated or extended, so every
 * decoder accepts some of them (counted, and required). */
#define IN_BUF(q, len, p, n) ((const uint8_t *)(q) >= (p) && (const uint8_t *)(q) + (len) <= (p) + (n))
static void test_random_payloads(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    srand(12345);
    /* valid payloads to start from */
    spsw__wbuf_t seeds[8];
    for (int i = 0; i < 8; i++) spsw__wbuf_init(&seeds[i], NULL);
    spsw__msg_register_t rg;
    memset(&rg, 0, sizeof rg);
    rg.pid = 77;
    snprintf(rg.host, sizeof rg.host, "host");
    snprintf(rg.endpoint, sizeof rg.endpoint, "tcp://127.0.0.1:5555");
    spsw__enc_register(&seeds[0], &rg);
    spsw__msg_assign_t ga = good_assign();
    spsw__enc_assign(&seeds[1], &ga);
    spsw_tf_t *tf;
    assert_int_equal(spsw_tf_create(&tf, 8, 0, 1, NULL), 0);
    spsw_tf_info_t ti;
    assert_int_equal(spsw_tf_get_info(tf, &ti), 0);
    spsw__enc_tf(&seeds[2], 3, &ti);
    uint8_t front[3];
    spsw__msg_frame_t gf = good_frame(front);
    spsw__enc_frame(&seeds[3], 2, &gf);
    spsw_rect_t rr = {3, 4, 2, 3};
    spsw_plane_t pl;
    assert_int_equal(spsw_plane_alloc(&pl, &rr, NULL), 0);
    spsw__enc_image(&seeds[4], 2, 0, 1, &pl);
    spsw__msg_begin(&seeds[5], SPSW__MSG_BLOCK, 0, -1);
    spsw__put_u64(&seeds[5], 8);
    spsw__put_u64(&seeds[5], 40);
    for (int i = 0; i < 12; i++) spsw__put_u8(&seeds[5], (uint8_t)i);
    spsw__msg_finish(&seeds[5]);
    spsw__enc_done(&seeds[6], 2, 0, 1.5, 2.5);
    spsw__enc_error(&seeds[7], 2, 0, -3, "something broke");
    long acc[9] = {0};
    int n_iter = getenv("SPSW_TEST_QUICK") ? 4000 : 40000;
    for (int it = 0; it < n_iter; it++) {
        size_t n;
        uint8_t *p;
        if (it & 1) {
            const spsw__wbuf_t *sd = &seeds[(it / 2) % 8];
            size_t sn = sd->len - SPSW__HDR_SIZE;
            int how = rand() % 4;
            n = how == 1 ? (size_t)(rand() % (int)(sn + 1)) : how == 2 ? sn + 1 + (size_t)(rand() % 8) : sn;
            p = malloc(n ? n : 1);
            for (size_t i = 0; i < n; i++) p[i] = i < sn ? sd->p[SPSW__HDR_SIZE + i] : (uint8_t)rand();
            int k = how == 3 ? 1 + rand() % 3 : 0;
            for (int j = 0; j < k && n > 0; j++) p[(size_t)rand() % n] = (uint8_t)rand();
        } else {
            n = (size_t)(rand() % 300);
            p = malloc(n ? n : 1);
            for (size_t i = 0; i < n; i++) p[i] = (uint8_t)(rand() & 0xff);
            if (n >= 4 && (it & 2)) memset(p, 0, 4); /* small leading counts */
        }
        spsw__msg_register_t r;
        spsw__msg_assign_t a;
        spsw__msg_tf_t t;
        spsw__msg_frame_t f;
        spsw__msg_image_t im;
        uint64_t o, tot;
        const uint8_t *d;
        size_t dl;
        double x, y;
        int32_t c;
        char msg[64];
        spsw__hdr_t h;
        if (spsw__hdr_parse(p, n, 1 << 20, &h) == SPSW__OK) {
            acc[0]++;
            assert_true(n >= SPSW__HDR_SIZE && h.length == n - SPSW__HDR_SIZE);
            assert_true(h.type >= 1 && h.type <= SPSW__MSG_TYPE_MAX);
        }
        if (spsw__dec_register(p, n, &r) == 0) {
            acc[1]++;
            assert_true(memchr(r.host, 0, sizeof r.host) != NULL);
            assert_true(memchr(r.endpoint, 0, sizeof r.endpoint) != NULL);
        }
        if (spsw__dec_assign(p, n, &l, &a) == 0) {
            acc[2]++;
            assert_true(a.index >= 0 && a.index < a.nnodes && a.nnodes <= l.max_nodes);
            assert_true(a.nmerge <= SPSW__MAX_MERGES);
            assert_true(a.block_bytes <= l.max_volume_bytes);
            assert_true(memchr(a.target_endpoint, 0, sizeof a.target_endpoint) != NULL);
        }
        if (spsw__dec_tf(p, n, &l, &t) == 0) {
            acc[3]++;
            assert_true(t.entries >= 1 && t.entries <= l.max_tf_entries);
            assert_true(IN_BUF(t.table_le, (size_t)t.entries * 16, p, n));
            assert_true(t.table_le + (size_t)t.entries * 16 == p + n); /* nothing after the table */
        }
        if (spsw__dec_frame(p, n, &l, &f) == 0) {
            acc[4]++;
            assert_true(f.kdnodes >= 1 && f.kdnodes <= SPSW__MAX_KDNODES);
            assert_true(IN_BUF(f.front, (size_t)f.kdnodes, p, n));
            assert_true(f.front + f.kdnodes == p + n); /* nothing after front[] */
            for (int q = 0; q < f.kdnodes; q++) assert_true(f.front[q] <= 1);
            assert_true(f.cam.width >= 1 && f.cam.width <= l.max_image_side);
            assert_true(f.cam.height >= 1 && f.cam.height <= l.max_image_side);
        }
        if (spsw__dec_image(p, n, &l, &im) == 0) {
            acc[5]++;
            assert_true(im.rect.w >= 0 && im.rect.h >= 0);
            assert_true(im.rect.w <= l.max_image_side && im.rect.h <= l.max_image_side);
            if (im.rect.w > 0) {
                assert_true(IN_BUF(im.enc, im.enc_len, p, n));
                assert_true(im.enc + im.enc_len == p + n); /* the encoding ends the message */
                assert_true(im.enc_len >= 4 * (size_t)im.rect.h);
            }
            else assert_null(im.enc); /* an empty image has no pixels */
        }
        if (spsw__dec_block(p, n, &o, &tot, &d, &dl) == 0) {
            acc[6]++;
            assert_true(dl > 0 && o <= tot && dl <= tot - o);
            assert_true(IN_BUF(d, dl, p, n) && d + dl == p + n);
        }
        if (spsw__dec_done(p, n, &x, &y) == 0) acc[7]++;
        if (spsw__dec_error(p, n, &c, msg, sizeof msg) == 0) {
            acc[8]++;
            assert_true(memchr(msg, 0, sizeof msg) != NULL);
        }
        free(p);
    }
    printf("  accepted: header %ld register %ld assign %ld tf %ld frame %ld image %ld block %ld done %ld error %ld\n",
           acc[0], acc[1], acc[2], acc[3], acc[4], acc[5], acc[6], acc[7], acc[8]);
    for (int i = 1; i < 9; i++) assert_true(acc[i] > 0);
    spsw_plane_free(&pl, NULL);
    spsw_tf_destroy(tf);
    for (int i = 0; i < 8; i++) spsw__wbuf_free(&seeds[i]);
}

/* RETARGET (a replaced node's new endpoint): round trip; every field
 * bounded (target in 0..max_nodes-1, kd node 1..MAX_KDNODES-1, a
 * tcp/ipc/inproc endpoint, a nonzero session); every truncation and every
 * trailing byte refused; single-byte mutations decoded or refused, and an
 * accepted one is in bounds. */
/* LOAD (nodes read their blocks): round trip, every prefix refused, each
 * field's bound. */
static void test_load(void **st)
{
    (void)st;
    static spsw__msg_load_t m, g;
    memset(&m, 0, sizeof m);
    m.session = 0x0123456789abcdefull;
    m.flags = SPSW__LOAD_FALLBACK;
    m.dims[0] = 7; m.dims[1] = 5; m.dims[2] = 6;
    m.dtype = SPSW_I16;
    m.big_endian = 1;
    m.header_bytes = 13;
    snprintf(m.path, sizeof m.path, "data/v.raw");
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_load(&w, &m);
    assert_int_equal(w.err, 0);
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(w.p, w.len, 1 << 20, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_LOAD);
    assert_string_equal(spsw__msg_name(SPSW__MSG_LOAD), "LOAD");
    uint8_t *pl = w.p + SPSW__HDR_SIZE;
    const size_t n = w.len - SPSW__HDR_SIZE;
    assert_int_equal(n, 8 + 4 + 12 + 1 + 1 + 8 + 2 + strlen(m.path));
    assert_int_equal(spsw__dec_load(pl, n, &g), 0);
    assert_memory_equal(&g, &m, sizeof m);
    for (size_t k = 0; k < n; k++) assert_int_not_equal(spsw__dec_load(pl, k, &g), 0);
    /* field bounds: patch the encoded payload */
    struct { size_t off; uint8_t v; } bad[] = {
        {0, 0},          /* with the other session bytes zeroed below: session 0 */
        {8, 2},          /* unknown flag */
        {12, 1},         /* dims[0] = 1 (low byte; the others zero) */
        {24, 0},         /* dtype 0 with dims given */
        {24, 99},        /* no such dtype */
        {25, 2},         /* big_endian 2 */
        {n - 3, 0},      /* a NUL in the path */
    };
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        uint8_t *c = malloc(n);
        memcpy(c, pl, n);
        if (k == 0) memset(c, 0, 8);
        else if (k == 2) memset(c + 12, 0, 4);
        c[bad[k].off] = bad[k].v;
        assert_int_not_equal(spsw__dec_load(c, n, &g), 0);
        free(c);
    }
    /* not raw: dims, dtype, byte order and header all 0 */
    memset(&m.dims, 0, sizeof m.dims);
    m.dtype = 0;
    w.len = 0;
    spsw__enc_load(&w, &m);
    pl = w.p + SPSW__HDR_SIZE;
    assert_int_not_equal(spsw__dec_load(pl, w.len - SPSW__HDR_SIZE, &g), 0); /* big_endian/header left */
    m.big_endian = 0;
    m.header_bytes = 0;
    w.len = 0;
    spsw__enc_load(&w, &m);
    assert_int_equal(spsw__dec_load(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), 0);
    /* the path: empty and too long refused by the encoder */
    m.path[0] = 0;
    w.len = 0;
    spsw__enc_load(&w, &m);
    assert_int_not_equal(w.err, 0);
    spsw__wbuf_free(&w);
}

static void test_retarget(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    spsw__msg_retarget_t m, g;
    memset(&m, 0, sizeof m);
    m.target = 3;
    m.target_kdnode = 9;
    snprintf(m.endpoint, sizeof m.endpoint, "tcp://10.0.0.7:40123");
    m.session = 0x0123456789abcdefull;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_retarget(&w, 0, &m);
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(w.p, w.len, l.max_msg_bytes, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_RETARGET);
    assert_int_equal(h.sender, SPSW__SENDER_SERVER);
    assert_string_equal(spsw__msg_name(SPSW__MSG_RETARGET), "RETARGET");
    const uint8_t *pl = w.p + SPSW__HDR_SIZE;
    const size_t n = w.len - SPSW__HDR_SIZE;
    assert_int_equal(n, 4 + 4 + 2 + strlen(m.endpoint) + 8);
    assert_int_equal(spsw__dec_retarget(pl, n, &l, &g), 0);
    assert_memory_equal(&g, &m, sizeof m);
    for (size_t k = 0; k < n; k++) assert_int_not_equal(spsw__dec_retarget(pl, k, &l, &g), 0);
    uint8_t *longer = malloc(n + 1);
    memcpy(longer, pl, n);
    longer[n] = 0;
    assert_int_not_equal(spsw__dec_retarget(longer, n + 1, &l, &g), 0);
    free(longer);
    /* each bound, one field at a time */
    struct { int32_t target, kd; const char *ep; uint64_t session; int ok; } cases[] = {
        {0, 1, "tcp://127.0.0.1:1", 1, 1},
        {l.max_nodes - 1, SPSW__MAX_KDNODES - 1, "ipc:///tmp/n", 1, 1},
        {0, 1, "inproc://n", 1, 1},
        {-1, 1, "tcp://127.0.0.1:1", 1, 0},
        {l.max_nodes, 1, "tcp://127.0.0.1:1", 1, 0},
        {INT32_MIN, 1, "tcp://127.0.0.1:1", 1, 0},
        {0, 0, "tcp://127.0.0.1:1", 1, 0},          /* the root never has a target */
        {0, SPSW__MAX_KDNODES, "tcp://127.0.0.1:1", 1, 0},
        {0, INT32_MAX, "tcp://127.0.0.1:1", 1, 0},
        {0, 1, "", 1, 0},
        {0, 1, "udp://127.0.0.1:1", 1, 0},
        {0, 1, "tcp:/", 1, 0},
        {0, 1, "tcp://127.0.0.1:1", 0, 0},          /* no session */
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        spsw__msg_retarget_t b;
        memset(&b, 0, sizeof b);
        b.target = cases[c].target;
        b.target_kdnode = cases[c].kd;
        snprintf(b.endpoint, sizeof b.endpoint, "%s", cases[c].ep);
        b.session = cases[c].session;
        w.len = 0;
        spsw__enc_retarget(&w, 0, &b);
        int rc = spsw__dec_retarget(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g);
        if ((rc == 0) != cases[c].ok) fail_msg("case %zu: rc %d", c, rc);
    }
    /* a control character in the endpoint */
    w.len = 0;
    spsw__enc_retarget(&w, 0, &m);
    w.p[SPSW__HDR_SIZE + 10 + 3] = '\n';
    assert_int_not_equal(spsw__dec_retarget(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g), 0);
    /* mutations */
    w.len = 0;
    spsw__enc_retarget(&w, 0, &m);
    srand(4242);
    for (int it = 0; it < 20000; it++) {
        uint8_t buf[64];
        assert_true(n <= sizeof buf);
        memcpy(buf, pl, n);
        int k = 1 + rand() % 3;
        for (int j = 0; j < k; j++) buf[(size_t)rand() % n] = (uint8_t)rand();
        if (spsw__dec_retarget(buf, n, &l, &g) == 0) {
            assert_true(g.target >= 0 && g.target < l.max_nodes);
            assert_true(g.target_kdnode >= 1 && g.target_kdnode < SPSW__MAX_KDNODES && g.session != 0);
            assert_true(memchr(g.endpoint, 0, sizeof g.endpoint) != NULL);
        }
    }
    spsw__wbuf_free(&w);
}

/* PARTIAL (in situ, a rank gone): session nonzero, gone in 1..max_nodes-1,
 * exactly 12 bytes. */
static void test_partial(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_partial(&w, 0, 0x5e55ull, 2);
    assert_string_equal(spsw__msg_name(SPSW__MSG_PARTIAL), "PARTIAL");
    uint64_t ses;
    uint32_t gone;
    assert_int_equal(w.len, SPSW__HDR_SIZE + 12);
    assert_int_equal(spsw__dec_partial(w.p + SPSW__HDR_SIZE, 12, &l, &ses, &gone), 0);
    assert_true(ses == 0x5e55ull && gone == 2);
    for (size_t k = 0; k < 12; k++) assert_int_not_equal(spsw__dec_partial(w.p + SPSW__HDR_SIZE, k, &l, &ses, &gone), 0);
    const struct { uint64_t ses; uint32_t gone; int ok; } cases[] = {
        {1, 1, 1}, {1, (uint32_t)l.max_nodes - 1, 1}, {0, 1, 0}, {1, 0, 0}, {1, (uint32_t)l.max_nodes, 0},
        {1, UINT32_MAX, 0}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        w.len = 0;
        spsw__enc_partial(&w, 0, cases[c].ses, cases[c].gone);
        int rc = spsw__dec_partial(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &ses, &gone);
        if ((rc == 0) != cases[c].ok) fail_msg("case %zu: rc %d", c, rc);
    }
    uint8_t longer[13] = {0};
    memcpy(longer, w.p + SPSW__HDR_SIZE, 12);
    assert_int_not_equal(spsw__dec_partial(longer, 13, &l, &ses, &gone), 0);
    spsw__wbuf_free(&w);
}

/* Single-byte mutations of a valid FRAME and ASSIGN: decoded or refused, never out of bounds. */
static void test_mutations(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    uint8_t front[3];
    spsw__msg_frame_t m = good_frame(front);
    spsw__msg_assign_t a = good_assign();
    spsw__wbuf_t w[2];
    spsw__wbuf_init(&w[0], NULL);
    spsw__wbuf_init(&w[1], NULL);
    spsw__enc_frame(&w[0], 1, &m);
    spsw__enc_assign(&w[1], &a);
    for (int k = 0; k < 2; k++) {
        size_t n = w[k].len - SPSW__HDR_SIZE;
        for (size_t i = 0; i < n; i++)
            for (int v = 0; v < 256; v += 51) {
                uint8_t *c = malloc(n);
                memcpy(c, w[k].p + SPSW__HDR_SIZE, n);
                c[i] = (uint8_t)v;
                spsw__msg_frame_t f;
                spsw__msg_assign_t g;
                if (k == 0) {
                    if (spsw__dec_frame(c, n, &l, &f) == 0) {
                        assert_true(f.kdnodes >= 1 && f.cam.width >= 1);
                        for (int q = 0; q < f.kdnodes; q++) assert_true(f.front[q] <= 1);
                    }
                } else if (spsw__dec_assign(c, n, &l, &g) == 0) {
                    assert_true(g.index >= 0 && g.index < g.nnodes);
                    assert_true(g.nmerge <= SPSW__MAX_MERGES);
                    assert_true(g.block_bytes <= l.max_volume_bytes);
                }
                free(c);
            }
    }
    spsw__wbuf_free(&w[0]);
    spsw__wbuf_free(&w[1]);
}

static int fail_after;
static void *fa_alloc(void *o, size_t n)
{
    (void)o;
    if (fail_after-- <= 0) return NULL;
    return malloc(n);
}
static void fa_free(void *o, void *p)
{
    (void)o;
    free(p);
}

static void test_writer_errors(void **st)
{
    (void)st;
    uint8_t b[8];
    spsw__wbuf_t w;
    spsw__wbuf_fixed(&w, b, sizeof b);
    spsw__put_u64(&w, 1);
    assert_int_equal(w.err, 0);
    spsw__put_u8(&w, 1);
    assert_int_equal(w.err, SPSW_ERANGE); /* fixed buffer full */
    spsw_allocator_t al = {fa_alloc, fa_free, NULL};
    fail_after = 0;
    spsw__wbuf_init(&w, &al);
    spsw__enc_simple(&w, SPSW__MSG_READY, 0, 0);
    assert_int_equal(w.err, SPSW_ENOMEM);
    spsw__wbuf_free(&w);
    fail_after = 1; /* first block succeeds, growth fails */
    spsw__wbuf_init(&w, &al);
    uint8_t big[1000] = {0};
    spsw__put_bytes(&w, big, 100);
    assert_int_equal(w.err, 0);
    spsw__put_bytes(&w, big, sizeof big);
    assert_int_equal(w.err, SPSW_ENOMEM);
    spsw__wbuf_free(&w);
}

static void test_endpoint_norm(void **st)
{
    (void)st;
    char out[64];
    assert_int_equal(spsw__endpoint_norm("tcp://127.0.0.1:0", out, sizeof out), 0);
    assert_string_equal(out, "tcp://127.0.0.1:*");
    assert_int_equal(spsw__endpoint_norm("tcp://127.0.0.1:5000", out, sizeof out), 0);
    assert_string_equal(out, "tcp://127.0.0.1:5000");
    assert_int_not_equal(spsw__endpoint_norm("", out, sizeof out), 0);
    assert_int_not_equal(spsw__endpoint_norm("tcp://a-very-long-host-name-here:1", out, 8), 0);
}

/* The rect check of peer images (server: the final image; node: a merged
 * peer image) in 64-bit: a forged x = INT32_MAX, w = 1 must not wrap. */
static void test_rect_in_plane(void **st)
{
    (void)st;
    const spsw_rect_t ok[] = {{0, 0, 0, 0}, {0, 0, 64, 48}, {63, 47, 1, 1}, {10, 5, 20, 30}};
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) assert_true(spsw__rect_in_plane(&ok[i], 64, 48));
    const spsw_rect_t bad[] = {{INT32_MAX, 0, 1, 1}, {0, INT32_MAX, 1, 1}, {INT32_MAX, INT32_MAX, 1, 1},
                               {1, 0, INT32_MAX, 1}, {0, 1, 1, INT32_MAX}, {-1, 0, 2, 2},
                               {0, INT32_MIN, 1, 1}, {INT32_MIN, 0, 1, 1}, {0, 0, 65, 1},
                               {0, 0, 1, 49}, {64, 0, 1, 1}, {0, 0, -1, 1}, {0, 0, 1, -1}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) assert_false(spsw__rect_in_plane(&bad[i], 64, 48));
    /* and the IMAGE decoder refuses a rect whose far corner is not an int, or a negative corner */
    spsw_net_limits_t lim;
    spsw_net_limits_default(&lim);
    const int32_t corners[][2] = {{INT32_MAX, 0}, {0, INT32_MAX - 1}, {-1, 0}, {0, -5}, {INT32_MAX - 2, 0}};
    for (size_t i = 0; i < sizeof corners / sizeof corners[0]; i++) {
        float px[16] = {0};
        spsw_plane_t p = {corners[i][0], corners[i][1], 2, 2, 8, px};
        spsw__wbuf_t w;
        spsw__wbuf_init(&w, NULL);
        spsw__enc_image(&w, 3, 1, 0, &p);
        assert_int_equal(w.err, 0);
        spsw__msg_image_t m;
        int want = corners[i][0] == INT32_MAX - 2 ? SPSW__OK : SPSW__R_FIELDS; /* INT32_MAX - 2 + 2 still fits */
        assert_int_equal(spsw__dec_image(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &lim, &m), want);
        spsw__wbuf_free(&w);
    }
}

/* SWAP_PLAN: exact length, every bound one field at a time, mutations. */
static spsw__msg_swap_plan_t good_plan(void)
{
    spsw__msg_swap_plan_t m;
    memset(&m, 0, sizeof m);
    m.session = 0x1122334455667788ull;
    m.fold_to = -1;
    m.fold_from = 4;
    m.fold_kdnode = 7;
    for (int d = 0; d < 3; d++) {
        m.whole.lo[d] = 0;
        m.whole.hi[d] = 32 + d;
    }
    m.nrounds = 2;
    for (int r = 0; r < 2; r++) {
        m.round[r].kdnode = 3 - 2 * r;
        m.round[r].partner = 1 + r;
        m.round[r].keep = (uint8_t)r;
        snprintf(m.round[r].endpoint, sizeof m.round[r].endpoint, "tcp://127.0.0.1:%d", 4000 + r);
    }
    return m;
}

static int plan_ok(const spsw__msg_swap_plan_t *m)
{
    spsw_net_limits_t l = lim();
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_swap_plan(&w, m);
    spsw__msg_swap_plan_t g;
    int rc = w.err ? -1 : spsw__dec_swap_plan(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &g);
    spsw__wbuf_free(&w);
    return rc;
}

static void test_swap_plan(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    spsw__msg_swap_plan_t m = good_plan(), g, b;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_swap_plan(&w, &m);
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(w.p, w.len, l.max_msg_bytes, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_SWAP_PLAN);
    assert_string_equal(spsw__msg_name(SPSW__MSG_SWAP_PLAN), "SWAP_PLAN");
    assert_string_equal(spsw__msg_name(SPSW__MSG_SWAP_IMAGE), "SWAP_IMAGE");
    const uint8_t *pl = w.p + SPSW__HDR_SIZE;
    const size_t n = w.len - SPSW__HDR_SIZE;
    assert_int_equal(spsw__dec_swap_plan(pl, n, &l, &g), 0);
    assert_memory_equal(&g, &m, sizeof m);
    for (size_t k = 0; k < n; k++) assert_int_not_equal(spsw__dec_swap_plan(pl, k, &l, &g), 0);
    uint8_t *longer = malloc(n + 1);
    memcpy(longer, pl, n);
    longer[n] = 0;
    assert_int_not_equal(spsw__dec_swap_plan(longer, n + 1, &l, &g), 0);
    free(longer);
    b = m; b.session = 0;                          assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.fold_from = -1; b.fold_kdnode = -1;  assert_int_equal(plan_ok(&b), 0);
    b = m; b.fold_from = -1;                       assert_int_not_equal(plan_ok(&b), 0); /* kd node without a fold */
    b = m; b.fold_kdnode = -1;                     assert_int_not_equal(plan_ok(&b), 0); /* fold without a kd node */
    b = m; b.fold_kdnode = SPSW__MAX_KDNODES;      assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.fold_from = l.max_nodes;              assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.fold_from = -2;                       assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.fold_to = 3;                          assert_int_not_equal(plan_ok(&b), 0); /* both folds */
    b = m; b.fold_from = -1; b.fold_to = 3;        assert_int_not_equal(plan_ok(&b), 0); /* rounds and no endpoint */
    b = m; b.fold_from = -1; b.fold_to = 3; b.nrounds = 0;
    assert_int_not_equal(plan_ok(&b), 0); /* still no endpoint */
    snprintf(b.fold_endpoint, sizeof b.fold_endpoint, "tcp://127.0.0.1:9"); assert_int_equal(plan_ok(&b), 0);
    b.nrounds = 1;                                 assert_int_not_equal(plan_ok(&b), 0); /* a folded node has no rounds */
    b = m; snprintf(b.fold_endpoint, sizeof b.fold_endpoint, "tcp://127.0.0.1:9");
    assert_int_not_equal(plan_ok(&b), 0); /* an endpoint without fold_to */
    b = m; b.nrounds = SPSW__SWAP_MAX_ROUNDS + 1;  assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[1].keep = 2;                    assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[0].partner = -1;                assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[0].partner = l.max_nodes;       assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[1].kdnode = -1;                 assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[1].kdnode = SPSW__MAX_KDNODES;  assert_int_not_equal(plan_ok(&b), 0);
    b = m; snprintf(b.round[0].endpoint, sizeof b.round[0].endpoint, "udp://x"); assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.round[0].endpoint[0] = '\0';          assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.whole.lo[1] = b.whole.hi[1];          assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.whole.lo[0] = -1;                     assert_int_not_equal(plan_ok(&b), 0);
    b = m; b.whole.hi[2] = (1 << 20) + 1;          assert_int_not_equal(plan_ok(&b), 0);
    /* mutations: whatever decodes keeps every bound */
    srand(2020);
    for (int it = 0; it < 20000; it++) {
        uint8_t buf[256];
        assert_true(n <= sizeof buf);
        memcpy(buf, pl, n);
        int k = 1 + rand() % 3;
        for (int j = 0; j < k; j++) buf[(size_t)rand() % n] = (uint8_t)rand();
        if (spsw__dec_swap_plan(buf, n, &l, &g) == 0) {
            assert_true(g.session != 0 && g.nrounds <= SPSW__SWAP_MAX_ROUNDS);
            assert_true(g.fold_to >= -1 && g.fold_to < l.max_nodes && g.fold_from >= -1 && g.fold_from < l.max_nodes);
            for (uint32_t r = 0; r < g.nrounds; r++)
                assert_true(g.round[r].partner >= 0 && g.round[r].partner < l.max_nodes && g.round[r].keep <= 1 &&
                            g.round[r].kdnode >= 0 && g.round[r].kdnode < SPSW__MAX_KDNODES);
        }
    }
    spsw__wbuf_free(&w);
}

/* SWAP_IMAGE: the stage's bounds; otherwise IMAGE's checks (rect, encoding). */
static void test_swap_image(void **st)
{
    (void)st;
    spsw_net_limits_t l = lim();
    spsw_rect_t r = {3, 5, 6, 4};
    spsw_plane_t p;
    assert_int_equal(spsw_plane_alloc(&p, &r, NULL), 0);
    for (int i = 0; i < 6 * 4 * 4; i += 3) p.rgba[i] = 0.25f;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    const int32_t stages[] = {SPSW__SWAP_FOLD, 0, SPSW__SWAP_MAX_ROUNDS - 1, SPSW__SWAP_PIECE,
                              -2, SPSW__SWAP_MAX_ROUNDS, SPSW__SWAP_PIECE - 1, SPSW__SWAP_PIECE + 1, INT32_MIN};
    for (size_t c = 0; c < sizeof stages / sizeof stages[0]; c++) {
        w.len = 0;
        spsw__enc_swap_image(&w, 4, 1, stages[c], 77, &p);
        spsw__msg_image_t m;
        int rc = spsw__dec_swap_image(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &l, &m);
        if ((rc == 0) != (c < 4)) fail_msg("stage %d: rc %d", (int)stages[c], rc);
        if (rc == 0) {
            assert_int_equal(m.kdnode, stages[c]);
            assert_int_equal(m.token, 77);
            assert_memory_equal(&m.rect, &r, sizeof r);
            spsw_plane_t q;
            assert_int_equal(spsw_plane_alloc(&q, &r, NULL), 0);
            assert_int_equal(spsw_plane_merge_sparse(&q, &r, m.enc, m.enc_len, 0, SPSW_MODE_COMPOSITE), 0);
            assert_memory_equal(q.rgba, p.rgba, sizeof(float) * 6 * 4 * 4);
            spsw_plane_free(&q, NULL);
        }
    }
    w.len = 0;
    spsw__enc_swap_image(&w, 4, 1, 0, 77, &p);
    const uint8_t *pl = w.p + SPSW__HDR_SIZE;
    const size_t n = w.len - SPSW__HDR_SIZE;
    spsw__msg_image_t m;
    for (size_t k = 0; k < 28; k++) assert_int_not_equal(spsw__dec_swap_image(pl, k, &l, &m), 0);
    /* a hostile rect or encoding: every byte mutated, nothing decodes past the rect */
    srand(77);
    for (int it = 0; it < 20000; it++) {
        uint8_t buf[1024];
        assert_true(n <= sizeof buf);
        memcpy(buf, pl, n);
        int k = 1 + rand() % 3;
        for (int j = 0; j < k; j++) buf[(size_t)rand() % n] = (uint8_t)rand();
        if (spsw__dec_swap_image(buf, n, &l, &m) == 0) {
            assert_true(m.kdnode == SPSW__SWAP_PIECE || (m.kdnode >= SPSW__SWAP_FOLD && m.kdnode < SPSW__SWAP_MAX_ROUNDS));
            assert_true(m.rect.w >= 0 && m.rect.h >= 0 && m.rect.w <= l.max_image_side);
            assert_true(m.enc_len <= spsw_plane_sparse_bound(m.rect.w, m.rect.h));
        }
    }
    spsw_plane_free(&p, NULL);
    spsw__wbuf_free(&w);
}

/* Zero-copy image sends (spsw__send_zc): the bytes arrive as written, the
 * buffer is busy until libzmq lets it go and idle again after; a send that
 * fails (no peer before the deadline) leaves it idle; freeing waits. */
static void test_zero_copy_send(void **st)
{
    (void)st;
    spsw__net_t n;
    memset(&n, 0, sizeof n);
    spsw_net_limits_default(&n.lim);
    void *ctx = zmq_ctx_new();
    void *a = zmq_socket(ctx, ZMQ_DEALER), *b = zmq_socket(ctx, ZMQ_ROUTER), *lone = zmq_socket(ctx, ZMQ_DEALER);
    assert_non_null(a);
    assert_non_null(b);
    assert_non_null(lone);
    int zero = 0, tmo = 5000;
    zmq_setsockopt(a, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(b, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(lone, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(b, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    assert_int_equal(zmq_bind(b, "tcp://127.0.0.1:*"), 0);
    char ep[256];
    assert_int_equal(spsw__last_endpoint(b, ep, sizeof ep), 0);
    assert_int_equal(zmq_connect(a, ep), 0);
    spsw__zbuf_t *z = spsw__zbuf_new(NULL);
    assert_non_null(z);
    assert_true(spsw__zbuf_idle(z));
    const size_t sizes[] = {40, 9000, 700000};
    for (int k = 0; k < 3; k++) {
        z->w.len = 0;
        for (size_t i = 0; i < sizes[k]; i++) spsw__put_u8(&z->w, (uint8_t)(i * 7 + (size_t)k));
        assert_int_equal(z->w.err, 0);
        assert_int_equal(spsw__send_zc(&n, a, z, spsw__now_ms() + 5000), 0);
        zmq_msg_t id, m;
        zmq_msg_init(&id);
        zmq_msg_init(&m);
        assert_true(zmq_msg_recv(&id, b, 0) >= 0);
        assert_int_equal(zmq_msg_recv(&m, b, 0), (int)sizes[k]);
        const uint8_t *d = zmq_msg_data(&m);
        for (size_t i = 0; i < sizes[k]; i++)
            if (d[i] != (uint8_t)(i * 7 + (size_t)k)) fail_msg("byte %zu of message %d", i, k);
        zmq_msg_close(&id);
        zmq_msg_close(&m);
        for (int w = 0; w < 5000 && !spsw__zbuf_idle(z); w++) {
            const struct timespec ms = {0, 1000000};
            nanosleep(&ms, NULL);
        }
        assert_true(spsw__zbuf_idle(z));
    }
    /* over inproc the receiver gets the buffer itself: busy (not written,
     * not sent again) until it closes the message */
    void *pa = zmq_socket(ctx, ZMQ_PAIR), *pb = zmq_socket(ctx, ZMQ_PAIR);
    zmq_setsockopt(pa, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(pb, ZMQ_LINGER, &zero, sizeof zero);
    zmq_setsockopt(pb, ZMQ_RCVTIMEO, &tmo, sizeof tmo);
    assert_int_equal(zmq_bind(pb, "inproc://zc-test"), 0);
    assert_int_equal(zmq_connect(pa, "inproc://zc-test"), 0);
    assert_int_equal(spsw__send_zc(&n, pa, z, spsw__now_ms() + 5000), 0);
    assert_false(spsw__zbuf_idle(z));
    assert_int_equal(spsw__send_zc(&n, pa, z, spsw__now_ms() + 5000), SPSW_EINVAL);
    zmq_msg_t pm;
    zmq_msg_init(&pm);
    assert_int_equal(zmq_msg_recv(&pm, pb, 0), (int)z->w.len);
    assert_ptr_equal(zmq_msg_data(&pm), z->w.p); /* (no copy) */
    assert_false(spsw__zbuf_idle(z));
    assert_int_equal(spsw__zbuf_free(z, 5), -1); /* still held: not freed */
    zmq_msg_close(&pm);
    assert_true(spsw__zbuf_idle(z));
    zmq_close(pa);
    zmq_close(pb);
    /* a socket without a peer: times out, the buffer idle again */
    assert_int_equal(spsw__send_zc(&n, lone, z, spsw__now_ms() + 20), SPSW_ETIMEOUT);
    assert_true(spsw__zbuf_idle(z));
    assert_int_equal(n.stats.msgs_out, 4);
    assert_int_equal(spsw__zbuf_free(z, 0), 0);
    assert_int_equal(spsw__zbuf_free(NULL, 0), 0);
    zmq_close(a);
    zmq_close(b);
    zmq_close(lone);
    zmq_ctx_term(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_header_roundtrip), cmocka_unit_test(test_header_rejects),
        cmocka_unit_test(test_register),         cmocka_unit_test(test_assign),
        cmocka_unit_test(test_block),            cmocka_unit_test(test_frame),
        cmocka_unit_test(test_image),            cmocka_unit_test(test_tf),
        cmocka_unit_test(test_small_messages),   cmocka_unit_test(test_random_payloads),
        cmocka_unit_test(test_mutations),        cmocka_unit_test(test_writer_errors),
        cmocka_unit_test(test_endpoint_norm),    cmocka_unit_test(test_rect_in_plane),
        cmocka_unit_test(test_retarget),         cmocka_unit_test(test_partial),
        cmocka_unit_test(test_load),
        cmocka_unit_test(test_swap_plan),        cmocka_unit_test(test_swap_image),
        cmocka_unit_test(test_zero_copy_send),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
