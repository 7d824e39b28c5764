/* lib/common, tested once for every library that compiles it in: the
 * allocation policy, overflow-checked sizes, the clock, message buffers. */
#include "testutil.h"
#include "../../lib/common/common.h"

typedef struct { int allocs, frees; } counts_t;
static void *c_alloc(void *o, size_t n) { ((counts_t *)o)->allocs++; return malloc(n); }
static void c_free(void *o, void *p) { if (p) ((counts_t *)o)->frees++; free(p); }

static char arena[4096];
static size_t arena_used;
static void *a_alloc(void *o, size_t n)
{
    (void)o;
    n = (n + 15) & ~(size_t)15;
    if (arena_used + n > sizeof arena) return NULL;
    void *p = arena + arena_used;
    arena_used += n;
    return p;
}

static void test_policy(void **st)
{
    (void)st;
    /* NULL and an all-zero allocator both mean malloc/free */
    spsw_allocator_t zero = {0};
    void *p = spsw__alloc(NULL, 0); /* size 0 still succeeds */
    assert_non_null(p);
    spsw__free(NULL, p);
    p = spsw__alloc(&zero, 8);
    assert_non_null(p);
    spsw__free(&zero, p);
    assert_null(spsw__alloc_or_null(&zero));
    assert_null(spsw__alloc_or_null(NULL));
    /* a counting allocator gets every allocation and free */
    counts_t c = {0, 0};
    spsw_allocator_t ca = {c_alloc, c_free, &c};
    unsigned char *q = spsw__calloc(&ca, 10, 10);
    assert_non_null(q);
    for (int i = 0; i < 100; i++) assert_int_equal(q[i], 0);
    spsw__free(&ca, q);
    spsw__free(&ca, NULL); /* no call for NULL */
    assert_int_equal(c.allocs, 1);
    assert_int_equal(c.frees, 1);
    assert_ptr_equal(spsw__alloc_or_null(&ca), &ca);
    spsw_allocator_t copy;
    spsw__alloc_copy(&copy, &ca);
    assert_memory_equal(&copy, &ca, sizeof ca);
    spsw__alloc_copy(&copy, NULL);
    assert_null(copy.alloc);
    /* alloc without free (an arena): spsw never frees, never calls free() */
    spsw_allocator_t ar = {a_alloc, NULL, NULL};
    arena_used = 0;
    void *r = spsw__alloc(&ar, 100);
    assert_true((char *)r >= arena && (char *)r < arena + sizeof arena);
    spsw__free(&ar, r); /* must not reach the C library's free */
    assert_null(spsw__alloc(&ar, sizeof arena)); /* failure is NULL */
    /* overflow-checked sizes */
    size_t out = 7;
    assert_null(spsw__calloc(&ca, SIZE_MAX / 2, 3));
    assert_int_equal(c.allocs, 1); /* refused before asking the allocator */
    assert_int_equal(spsw__mul_size(SIZE_MAX / 2, 3, &out), -1);
    assert_int_equal(spsw__mul_size(0, SIZE_MAX, &out), 0);
    assert_int_equal(out, 0);
    assert_int_equal(spsw__add_size(SIZE_MAX, 1, &out), -1);
    assert_int_equal(spsw__add_size(SIZE_MAX - 1, 1, &out), 0);
    assert_true(out == SIZE_MAX);
}

static void setmsg(char *buf, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    spsw__vsetmsg(buf, cap, fmt, ap);
    va_end(ap);
}

static void test_clock_and_messages(void **st)
{
    (void)st;
    double a = spsw__now_ms(), b = spsw__now_ms();
    assert_true(b >= a && a > 0);
    char buf[32] = "node 3 gone";
    setmsg(buf, sizeof buf, "frame %d: %s", 7, buf); /* arguments may point into buf */
    assert_string_equal(buf, "frame 7: node 3 gone");
    setmsg(buf, 8, "%s", "truncated message");
    assert_string_equal(buf, "truncat");
    spsw__seterr(NULL, 10, "x");
    char e[4] = "abc";
    spsw__seterr(e, 0, "x");
    assert_string_equal(e, "abc");
    spsw__seterr(e, sizeof e, "%d", 12345);
    assert_string_equal(e, "123");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_policy),
        cmocka_unit_test(test_clock_and_messages),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
