/* cmocka: the halo exchange's messages (HALO_PLAN, HALO): round trips,
 * every strict prefix and a trailing byte refused, bad fields refused. */
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdlib.h>
#include <string.h>

#include "net.h"
#include "proto.h"

static spsw_net_limits_t L;

/* The payload of w is accepted at its own length only: every shorter
 * length and one more byte are refused (each length in a buffer of exactly
 * that size, so ASan sees a read past it). */
static void check_prefixes(const spsw__wbuf_t *w, int (*dec)(const uint8_t *, size_t))
{
    const size_t n = w->len - SPSW__HDR_SIZE;
    for (size_t len = 0; len <= n + 1; len++) {
        uint8_t *c = calloc(len + 1, 1);
        assert_non_null(c);
        memcpy(c, w->p + SPSW__HDR_SIZE, len <= n ? len : n);
        uint8_t *at = c + 1; /* len bytes end the allocation */
        memmove(at, c, len);
        if (len == n) assert_int_equal(dec(at, len), SPSW__OK);
        else assert_int_not_equal(dec(at, len), SPSW__OK);
        free(c);
    }
}

static int dec_plan(const uint8_t *pl, size_t n)
{
    spsw__msg_halo_plan_t *m = malloc(sizeof *m);
    int r = spsw__dec_halo_plan(pl, n, &L, m);
    free(m);
    return r;
}

static int dec_halo(const uint8_t *pl, size_t n)
{
    spsw__msg_halo_t m;
    return spsw__dec_halo(pl, n, &m);
}

static spsw__msg_halo_plan_t *a_plan(void)
{
    spsw__msg_halo_plan_t *m = calloc(1, sizeof *m);
    assert_non_null(m);
    m->session = 0x5e55ull;
    m->npeer = 2;
    m->peer[0].index = 3;
    m->peer[0].user_rank = 7;
    snprintf(m->peer[0].endpoint, sizeof m->peer[0].endpoint, "tcp://127.0.0.1:4000");
    m->peer[1].index = 1;
    m->peer[1].user_rank = -1;
    snprintf(m->peer[1].endpoint, sizeof m->peer[1].endpoint, "ipc:///tmp/r1");
    m->nrecv = 2;
    m->recv[0] = (spsw__halo_ent_t){{{9, 0, 0}, {10, 16, 12}}, 3};
    m->recv[1] = (spsw__halo_ent_t){{{0, 16, 0}, {9, 18, 12}}, 1};
    m->nsend = 1;
    m->send[0] = (spsw__halo_ent_t){{{10, 0, 0}, {12, 16, 12}}, 3};
    return m;
}

/* Encode m into w (cleared) and decode it back: the status. */
static int plan_rt(spsw__msg_halo_plan_t *m, spsw__wbuf_t *w, spsw__msg_halo_plan_t *g)
{
    w->len = 0;
    spsw__enc_halo_plan(w, m);
    if (w->err) return -1000;
    return spsw__dec_halo_plan(w->p + SPSW__HDR_SIZE, w->len - SPSW__HDR_SIZE, &L, g);
}

static void test_halo_plan(void **st)
{
    (void)st;
    spsw__msg_halo_plan_t *m = a_plan(), *g = malloc(sizeof *g);
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    assert_int_equal(plan_rt(m, &w, g), SPSW__OK);
    assert_memory_equal(m, g, sizeof *m);
    check_prefixes(&w, dec_plan);
    /* bad fields, one at a time */
    m->session = 0;
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->recv[1].peer = 5; /* not in the peer table */
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->peer[1].index = 3; /* a peer twice */
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->peer[1].index = L.max_nodes;
    m->recv[1].peer = L.max_nodes;
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->send[0].box.hi[2] = m->send[0].box.lo[2]; /* empty box */
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->recv[0].box.lo[0] = -1;
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    snprintf(m->peer[0].endpoint, sizeof m->peer[0].endpoint, "http://x");
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->peer[0].user_rank = -2;
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    free(m);
    m = a_plan();
    m->nrecv = m->nsend = 0; /* nothing to exchange: no plan is sent */
    assert_int_equal(plan_rt(m, &w, g), SPSW__R_FIELDS);
    m->nrecv = SPSW__HALO_MAX_SLABS + 1; /* the encoder refuses what the decoder would */
    assert_int_equal(plan_rt(m, &w, g), -1000);
    /* a count larger than what follows: refused before anything is read */
    free(m);
    m = a_plan();
    spsw__wbuf_free(&w);
    spsw__wbuf_init(&w, NULL);
    spsw__enc_halo_plan(&w, m);
    uint8_t *p = w.p + SPSW__HDR_SIZE + 8;
    p[0] = 0xff; /* npeer 255 */
    assert_int_equal(spsw__dec_halo_plan(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &L, g), SPSW__R_FIELDS);
    spsw__wbuf_free(&w);
    free(m);
    free(g);
}

static void test_halo_slab(void **st)
{
    (void)st;
    float v[2 * 3 * 1];
    for (int i = 0; i < 6; i++) v[i] = 0.5f * (float)i;
    spsw__msg_halo_t m = {0x5e55ull, 77, {{4, 5, 6}, {6, 8, 7}}, SPSW_F32, (const uint8_t *)v, sizeof v}, g;
    spsw__wbuf_t w;
    spsw__wbuf_init(&w, NULL);
    spsw__enc_halo(&w, 9, 2, &m);
    assert_int_equal(w.err, 0);
    spsw__hdr_t h;
    assert_int_equal(spsw__hdr_parse(w.p, w.len, 1 << 20, &h), SPSW__OK);
    assert_int_equal(h.type, SPSW__MSG_HALO);
    assert_int_equal(h.frame, 9);
    assert_int_equal(h.sender, 2);
    assert_int_equal(spsw__dec_halo(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), SPSW__OK);
    assert_true(g.session == m.session && g.step == 77 && g.dtype == SPSW_F32 && g.len == sizeof v);
    assert_memory_equal(&g.box, &m.box, sizeof m.box);
    assert_memory_equal(g.data, v, sizeof v);
    check_prefixes(&w, dec_halo);
    /* the bytes must be exactly the box's voxels: one voxel short or long */
    const spsw__msg_halo_t bad[] = {
        {0x5e55ull, 77, {{4, 5, 6}, {6, 8, 7}}, SPSW_F32, (const uint8_t *)v, sizeof v - 4},
        {0x5e55ull, 77, {{4, 5, 6}, {6, 8, 8}}, SPSW_F32, (const uint8_t *)v, sizeof v},
        {0x5e55ull, 77, {{4, 5, 6}, {6, 8, 7}}, SPSW_U16, (const uint8_t *)v, sizeof v},
        {0x5e55ull, 77, {{4, 5, 6}, {6, 8, 7}}, 99, (const uint8_t *)v, sizeof v},
        {0, 77, {{4, 5, 6}, {6, 8, 7}}, SPSW_F32, (const uint8_t *)v, sizeof v},
        {0x5e55ull, 77, {{4, 5, 6}, {4, 8, 7}}, SPSW_F32, (const uint8_t *)v, 0},
        {0x5e55ull, 77, {{-1, 5, 6}, {1, 8, 7}}, SPSW_F32, (const uint8_t *)v, sizeof v},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        w.len = 0;
        spsw__enc_halo(&w, 9, 2, &bad[i]);
        assert_int_equal(spsw__dec_halo(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), SPSW__R_FIELDS);
    }
    /* a box whose voxel count overflows size_t products: refused, no read */
    const spsw__msg_halo_t huge = {0x5e55ull, 1, {{0, 0, 0}, {1 << 30, 1 << 30, 1 << 30}}, SPSW_F64,
                                   (const uint8_t *)v, sizeof v};
    w.len = 0;
    spsw__enc_halo(&w, 9, 2, &huge);
    assert_int_equal(spsw__dec_halo(w.p + SPSW__HDR_SIZE, w.len - SPSW__HDR_SIZE, &g), SPSW__R_FIELDS);
    spsw__wbuf_free(&w);
}

int main(void)
{
    spsw_net_limits_default(&L);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_halo_plan),
        cmocka_unit_test(test_halo_slab),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
